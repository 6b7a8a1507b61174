"""The D435 colour imager's signal path: linear scene radiance in, the camera's 8-bit sRGB out.

What a colour camera does between the light on its sensor and the bytes it sends, in order:

1. auto exposure (``auto_exposure``): one gain on the radiance, chosen so the finished frame's mean 8-bit
   level is ``ColourISPConfig.exposure_set_point`` (computed on the noise-free image, as a camera's AE loop
   settles on the scene, not on one frame's noise);
2. the sensor (``sensor_noise``): the exposed radiance is a fraction of the full well; each photosite
   counts Poisson photo-electrons (shot noise) plus Gaussian read noise, ``full_well_e`` (the electrons at
   the white level) and ``read_noise_e`` electrons;
3. auto white balance (``white_balance_gains``): grey-world gains on R and B so the channel means match G,
   ``white_balance_strength`` of the way, each gain capped at ``white_balance_max_gain``;
4. gamma (``encode_srgb8``): the sRGB transfer curve (IEC 61966-2-1), then ``tone_gamma`` as an extra power
   (1 = plain sRGB), rounded to 8 bits.

``ColourCameraConfig`` says how the linear image is made (samples, the denoiser) and holds the
``ColourISPConfig``; ``EmulatorConfig.rgb_camera`` selects it (``glaresim.render.colour_camera``). Every
number of the signal path can be drawn per frame for domain randomisation: ``ColourISPConfig.randomise``
names the fields, ``RANDOMISATION_RANGES`` holds their documented ranges, ``randomised`` draws them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from types import MappingProxyType

import numpy as np

from glaresim.errors import ConfigError
from glaresim.render.colour_direct import ColourDirectConfig

__all__ = [
    "DENOISERS",
    "DENOISE_QUALITIES",
    "DIRECT_MODES",
    "RANDOMISATION_RANGES",
    "WHITE_BALANCE_MODES",
    "ColourCameraConfig",
    "ColourISPConfig",
    "auto_exposure",
    "develop",
    "encode_srgb8",
    "randomised",
    "sensor_noise",
    "white_balance_gains",
]

WHITE_BALANCE_MODES = ("grey_world", "none")
"""``ColourISPConfig.white_balance`` values: 'grey_world' (channel means made equal) or 'none' (unit gains)."""

DENOISERS = ("oidn", "none")
"""``ColourCameraConfig.denoiser`` values: 'oidn' (Intel Open Image Denoise, ``pyoidn``, with the first hit's
albedo and normal buffers) or 'none' (the path-traced estimate as it comes)."""

DIRECT_MODES = ("path", "lamp_pass")
"""``ColourCameraConfig.direct`` values: 'path' (revision 6: all light path traced at ``spp``, then denoised) or
'lamp_pass' (the lamps' direct light from a deterministic pass, the rest from a coarse one-path-per-pixel
estimate, denoised: ``glaresim.render.colour_direct``)."""

DENOISE_QUALITIES = ("fast", "balanced", "high")
"""``ColourCameraConfig.denoise_quality`` values: OIDN's filter qualities."""


@dataclass(frozen=True)
class ColourISPConfig:
    """The colour imager's exposure, sensor and processing (module docstring: the order they apply in)."""

    exposure_set_point: float = 115.0
    """Mean 8-bit level (over R, G, B and the whole frame) that auto exposure aims at. The three real D435
    colour frames of ../shared/data/real/cleargrasp-d435 read 99-131 at 320x240."""
    exposure_max_gain: float = 1.0e4
    """Largest gain auto exposure may apply (a black frame stays black instead of amplifying nothing)."""
    full_well_e: float = 2500.0
    """Photo-electrons of a photosite at the white level (a linear value of 1 after exposure): sets the shot
    noise, sigma = sqrt(electrons). A small-pixel colour CMOS sensor (the D435's OV2740 has 1.4 um pixels)
    holds some 4000-8000 at unity gain; indoors its AE runs an analog gain of 2-3, which leaves 1500-4000 at
    the white level. 2500 gives corridor frames the real D435 frames' Immerkaer sigma (1.3-2.0 at
    320x240); 6000 gave 1.0."""
    read_noise_e: float = 3.0
    """Read noise of a photosite, electrons rms (Gaussian); 2-5 e- on such sensors at unity gain."""
    white_balance: str = "grey_world"
    """Auto white balance: 'grey_world' (gains so the mean R and B equal the mean G) or 'none'."""
    white_balance_strength: float = 0.8
    """Fraction of the grey-world correction applied (geometric: gain ** strength); 1 = full, 0 = none. A
    camera's white balance corrects the light's colour, not the scene's: full grey world made every
    frame's channel means equal, where the real ClearGrasp D435 frames read R/G 0.56-1.17 and B/G 0.90-1.14
    of their means; 0.8 keeps a fifth of a scene's cast (in log), lamps' colour temperature included."""
    white_balance_max_gain: float = 4.0
    """Cap on each white-balance gain and its inverse (a monochrome scene is not pushed to grey)."""
    tone_gamma: float = 1.0
    """Extra power on the sRGB-encoded value, v ** (1 / tone_gamma): 1 = the plain sRGB curve, > 1 brighter
    mid-tones (a camera's tone curve), < 1 darker."""
    randomise: tuple[str, ...] = ()
    """Fields drawn per frame from ``RANDOMISATION_RANGES`` (uniformly, from the frame's colour seed) instead
    of the values above; () = none (every frame uses the values above)."""

    def __post_init__(self) -> None:
        positive = ("exposure_set_point", "exposure_max_gain", "full_well_e", "white_balance_max_gain",
                    "tone_gamma")
        for name in positive:
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"ColourISPConfig.{name} must be > 0, got {value!r}", key=f"rgb_camera.isp.{name}")
        if not 0 < self.exposure_set_point < 255:
            raise ConfigError(f"ColourISPConfig.exposure_set_point must be in (0, 255), got "
                              f"{self.exposure_set_point!r}", key="rgb_camera.isp.exposure_set_point")
        if not (np.isfinite(self.read_noise_e) and self.read_noise_e >= 0):
            raise ConfigError(f"ColourISPConfig.read_noise_e must be >= 0, got {self.read_noise_e!r}",
                              key="rgb_camera.isp.read_noise_e")
        if self.white_balance not in WHITE_BALANCE_MODES:
            raise ConfigError(f"ColourISPConfig.white_balance must be one of {WHITE_BALANCE_MODES}, got "
                              f"{self.white_balance!r}", key="rgb_camera.isp.white_balance")
        if not 0 <= self.white_balance_strength <= 1:
            raise ConfigError(f"ColourISPConfig.white_balance_strength must be in [0, 1], got "
                              f"{self.white_balance_strength!r}", key="rgb_camera.isp.white_balance_strength")
        unknown = [name for name in self.randomise if name not in RANDOMISATION_RANGES]
        if unknown:
            raise ConfigError(f"ColourISPConfig.randomise names {unknown}, which have no range: known "
                              f"{sorted(RANDOMISATION_RANGES)}", key="rgb_camera.isp.randomise")


RANDOMISATION_RANGES: Mapping[str, tuple[float, float]] = MappingProxyType({
    "exposure_set_point": (80.0, 150.0),
    "full_well_e": (1500.0, 8000.0),
    "read_noise_e": (1.5, 6.0),
    "white_balance_strength": (0.6, 1.0),
    "tone_gamma": (0.85, 1.2),
})
"""{field: (low, high)} that ``ColourISPConfig.randomise`` draws from, uniformly: set points around the real
frames' 99-131, the white-level electrons and read noise of small-pixel colour CMOS sensors at unity to
3x gain, partial white balance (a residual cast) and tone curves a little either side of plain sRGB."""


def randomised(config: ColourISPConfig, rng: np.random.Generator) -> ColourISPConfig:
    """``config`` with each field named in ``config.randomise`` drawn uniformly from its
    ``RANDOMISATION_RANGES`` entry (in the order of the dataclass's fields, so a seed gives one draw)."""
    if not config.randomise:
        return config
    drawn = {f.name: float(rng.uniform(*RANDOMISATION_RANGES[f.name])) for f in fields(config)
             if f.name in config.randomise}
    return replace(config, **drawn, randomise=())


@dataclass(frozen=True)
class ColourCameraConfig:
    """The colour camera model (``EmulatorConfig.rgb_camera``): how its linear image is made, and its signal
    path."""

    spp: int = 6
    """Samples per pixel of the path-traced estimate the denoiser sees, where ``EmulatorConfig.rgb_spp`` is
    None (an explicit ``rgb_spp`` wins; the colour sensor is made with that count:
    ``glaresim.render.mitsuba_scene.sampler_dict``). Against a 1024-spp render at 424x240, denoised (with
    paths of 3 segments): corridor_L1 / L2 35.7-35.8 / 33.0-33.2 dB PSNR at 5 spp (multi-jittered, which Mitsuba
    rounds up to 2 x 3 = 6 samples with a log warning, hence 6 here), 33.5-33.8 / 31.2-31.8 at 3, 31.8-32.0 /
    30.6 at 4 (Mitsuba's stratified sampler, which a power of 4 gets), 37.3-37.5 / 34.7-34.9 at 16 in twice
    the time of 5."""
    max_depth: int = 8
    """Longest light path (Mitsuba max_depth) of the colour render where ``EmulatorConfig.rgb_max_depth`` is
    None. Solid glass (a glass on a table: two interfaces before the scene behind it, then the light) needs 8:
    at 3 (revision 5) its pixels read 18-22 of 255 on tabletop seed 0 against 117-121 around them, at 5
    34-39, at 8 72-84, as a real clear glass shows what lies behind it a little darker."""
    rr_depth: int = 2
    """Path depth from which Mitsuba's Russian roulette may end a path (its default is 5): paths past the
    first diffuse bounce carry little light, and ending them early pays for ``max_depth`` 8 (corridor_L2 at
    424x240: the whole frame 0.95-1.17 s against 1.19-1.56 s with roulette from 5, and 0.68-0.97 s at
    ``max_depth`` 3; the extra noise goes to the denoiser)."""
    denoiser: str = "oidn"
    """'oidn': the path-traced estimate denoised by Intel Open Image Denoise with the first hit's albedo and
    shading-normal buffers (Mitsuba's ``aov`` integrator, the same samples); 'none': the estimate as it
    comes."""
    denoise_quality: str = "fast"
    """OIDN's filter quality ('fast', 'balanced', 'high'); on corridor_L1 'high' is no better (-0.2 to 0 dB
    at 4 spp, sharper edges neither) and takes 2x the time of 'fast'."""
    isp: ColourISPConfig = field(default_factory=ColourISPConfig)
    """Exposure, sensor noise, white balance and gamma."""
    direct: str = field(default="path", metadata={"jsonable_omit_default": True})
    """How the linear image is made (``DIRECT_MODES``): 'path' (revision 6) path traces every light at ``spp``
    with ``max_depth`` segments and denoises the estimate; 'lamp_pass' takes the lamps' direct light from a
    deterministic pass and only the indirect light from one coarse random path per pixel, denoised
    (``glaresim.render.colour_direct``, sampled by ``direct_pass``; ``spp``, ``max_depth`` and ``rr_depth``
    are then unused). Left out of config hashes at its default. At 424x240 against 1024-spp references
    (2026-12-25, own noise subtracted, 'path' / 'lamp_pass' as it was then: ``max_bounces`` 5, glass shadows
    opaque as the reference's): corridor_L0 38.2 / 34.7 dB, L1 37.4 / 33.8, L2 34.9 / 31.3 (its polished
    floor's lamp highlights from fixed lamp points), tabletop 37.5 / 34.8 (since then the lamp pass lets the
    lamps' light through solid glass, ``ColourDirectConfig.glass_shadows``, which a path-traced reference
    lit by small lamps cannot: its glass shadows are black, so it no longer measures the lamp pass there);
    Immerkaer sigma (1.57-1.79 against 1.20-1.55) and mean level (114.6-114.9) within issue 41's bounds in
    both. Not faster: with each configuration alone in its process (load average 3.4-5.2 on 2 cores) its colour
    part took 1.2-2.3x 'path''s (corridor_L2 3.53 / 3.05 s against 1.80 / 1.50 s, tabletop 2.01 against
    1.02 s). The deterministic pass evaluates every lamp at 4 points at every hit and glossy continuation,
    where the path tracer samples one."""
    direct_pass: ColourDirectConfig = field(default=ColourDirectConfig(), metadata={"jsonable_omit_default": True})
    """Sampling of the 'lamp_pass' mode (unused by 'path'); left out of config hashes at its default."""

    def __post_init__(self) -> None:
        for name, low in (("spp", 1), ("max_depth", 2), ("rr_depth", 1)):
            value = getattr(self, name)
            if not (isinstance(value, (int, np.integer)) and value >= low):
                raise ConfigError(f"ColourCameraConfig.{name} must be an integer >= {low}, got {value!r}",
                                  key=f"rgb_camera.{name}")
        if self.direct not in DIRECT_MODES:
            raise ConfigError(f"ColourCameraConfig.direct must be one of {DIRECT_MODES}, got {self.direct!r}",
                              key="rgb_camera.direct")
        if not isinstance(self.direct_pass, ColourDirectConfig):
            raise ConfigError(f"ColourCameraConfig.direct_pass must be a ColourDirectConfig, got "
                              f"{type(self.direct_pass).__name__}", key="rgb_camera.direct_pass")
        if self.denoiser not in DENOISERS:
            raise ConfigError(f"ColourCameraConfig.denoiser must be one of {DENOISERS}, got {self.denoiser!r}",
                              key="rgb_camera.denoiser")
        if self.denoise_quality not in DENOISE_QUALITIES:
            raise ConfigError(f"ColourCameraConfig.denoise_quality must be one of {DENOISE_QUALITIES}, got "
                              f"{self.denoise_quality!r}", key="rgb_camera.denoise_quality")



def _check_image(linear: np.ndarray, name: str = "linear") -> np.ndarray:
    linear = np.asarray(linear)
    if linear.ndim != 3 or linear.shape[2] != 3 or linear.dtype.kind != "f":
        raise ConfigError(f"{name} must be a float image of shape (H, W, 3), got {linear.dtype} of shape "
                          f"{linear.shape}", key=name)
    return linear


def encode_srgb8(linear: np.ndarray, tone_gamma: float = 1.0) -> np.ndarray:
    """(H, W, 3) linear RGB (1 = white) -> uint8: the sRGB curve (IEC 61966-2-1: 12.92 x below 0.0031308,
    else 1.055 x^(1/2.4) - 0.055), then ``v ** (1 / tone_gamma)``, clipped to [0, 1] and rounded."""
    x = np.clip(linear, 0.0, 1.0)
    v = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    if tone_gamma != 1.0:
        v = np.power(v, 1.0 / tone_gamma)
    return np.rint(v * 255.0).astype(np.uint8)


def white_balance_gains(linear: np.ndarray, config: ColourISPConfig) -> np.ndarray:
    """(3,) float64 gains on R, G, B: grey world (mean of G over the mean of each channel) raised to
    ``white_balance_strength``, each within [1 / max_gain, max_gain]; ones for 'none' or a black image."""
    linear = _check_image(linear)
    if config.white_balance == "none":
        return np.ones(3)
    means = linear.reshape(-1, 3).mean(axis=0, dtype=np.float64)
    if not np.all(means > 0):
        return np.ones(3)
    gains = (means[1] / means) ** config.white_balance_strength
    return np.clip(gains, 1.0 / config.white_balance_max_gain, config.white_balance_max_gain)


def auto_exposure(linear: np.ndarray, config: ColourISPConfig, wb_gains: np.ndarray | None = None,
                  stride: int = 2) -> float:
    """The gain on ``linear`` whose white-balanced, encoded frame has mean 8-bit level
    ``config.exposure_set_point`` (without noise), by bisection on log2(gain) (the mean is monotone in the
    gain); measured on every ``stride``-th row and column. Capped at ``exposure_max_gain``; a frame that
    cannot reach the set point (black) gets the cap."""
    linear = _check_image(linear)
    wb = np.ones(3) if wb_gains is None else np.asarray(wb_gains, dtype=np.float64)
    sample = (linear[::stride, ::stride] * wb).astype(np.float32)
    lo, hi = -24.0, float(np.log2(config.exposure_max_gain))

    def mean_level(log_gain: float) -> float:
        return float(encode_srgb8(sample * np.float32(2.0 ** log_gain), config.tone_gamma).mean())

    if mean_level(hi) <= config.exposure_set_point:
        return float(2.0 ** hi)
    for _ in range(32):  # 2^-32 of the bracket: far below one 8-bit level
        mid = 0.5 * (lo + hi)
        if mean_level(mid) < config.exposure_set_point:
            lo = mid
        else:
            hi = mid
    return float(2.0 ** (0.5 * (lo + hi)))


def sensor_noise(exposed: np.ndarray, config: ColourISPConfig, rng: np.random.Generator) -> np.ndarray:
    """(H, W, 3) float32: ``exposed`` (linear, 1 = full well) read out by the sensor: Poisson(full_well x)
    photo-electrons plus N(0, read_noise_e^2), divided by the full well again (each channel and pixel
    independent). Negative radiance reads as 0 electrons."""
    exposed = _check_image(exposed, "exposed")
    electrons = np.clip(exposed, 0.0, None).astype(np.float64) * config.full_well_e
    counts = rng.poisson(electrons).astype(np.float64)
    if config.read_noise_e > 0:
        counts += rng.normal(0.0, config.read_noise_e, size=counts.shape)
    return (counts / config.full_well_e).astype(np.float32)


def develop(linear: np.ndarray, config: ColourISPConfig, rng: np.random.Generator | None,
            exposure: tuple[float, np.ndarray] | None = None) -> np.ndarray:
    """(H, W, 3) linear radiance -> (H, W, 3) uint8 sRGB through the whole signal path (module docstring).

    Args:
        linear: (H, W, 3) float, the camera's linear image (any scale: auto exposure sets it).
        config: the signal path; fields named in ``config.randomise`` must be drawn first (``randomised``).
        rng: the sensor noise's generator; None: no sensor noise (a noise-free frame, e.g. a reference).
        exposure: (gain, (3,) white-balance gains) to use instead of measuring them on ``linear`` (to develop
            two renders of one frame alike).
    """
    linear = _check_image(linear)
    if config.randomise:
        raise ConfigError(f"develop: draw the randomised fields {list(config.randomise)} first (randomised)",
                          key="rgb_camera.isp.randomise")
    if exposure is None:
        wb = white_balance_gains(linear, config)
        gain = auto_exposure(linear, config, wb)
    else:
        gain, wb = float(exposure[0]), np.asarray(exposure[1], dtype=np.float64)
    exposed = linear.astype(np.float32) * np.float32(gain)
    if rng is not None:
        exposed = sensor_noise(exposed, config, rng)
    return encode_srgb8(exposed * wb.astype(np.float32), config.tone_gamma)
