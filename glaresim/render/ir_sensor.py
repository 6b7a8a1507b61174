"""The IR imager: rendered radiance -> electrons (exposure) -> shot + read noise -> gain -> n-bit counts.

Both IR imagers of the D435 share one exposure and gain (the left image sets it when auto-exposure is on),
so a pattern that saturates or vanishes in one does so in both. Everything random takes a
``numpy.random.Generator``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from glaresim.errors import ConfigError

__all__ = ["AE_SETPOINT_12BIT", "RECTIFY_OFFSETS_PX", "IRSensorConfig", "blur", "despeckle", "digitize",
           "digitize_rectified", "exposure_e_per_radiance"]


AE_SETPOINT_12BIT = 1536.0 / 4095.0
"""The D4 auto-exposure's mean-intensity set point as a fraction of full scale (revision 3's default):
librealsense's default for the D435's depth module (``default_430`` in src/ds/advanced_mode/presets.cpp, and
``aux-param-autoexposure-setpoint`` in DefaultPreset_D435.json) is 1536 on the set point's 0..4095 range
(1536 cannot be a 10-bit count). Revision 2 read the older D400 default 400 as a fraction of 1023 (0.391)."""


RECTIFY_OFFSETS_PX = (0.31, 0.17, 0.73, 0.58)
"""Revision 3's raw-grid offsets of the left and right imagers (``IRSensorConfig.rectify_offsets_px``). A real
unit's come from its calibration and vary across the image. Any two unequal sub-pixel phases remove the
integer-disparity alias (the two views are never digitised on one grid); the wall's RMS does depend on them,
2.1-3.2 mm at 1 m for the two sets measured (docs/emulator-revisions.md)."""


@dataclass(frozen=True)
class IRSensorConfig:
    """Exposure, gain and noise of the IR imagers (a global-shutter CMOS pair)."""

    bits: int = 10
    """ADC bit depth: 10 (the imager's, uint16; the matcher sees this) or 8 (uint8). Saturates at 2^bits - 1."""
    full_well_e: float = 8000.0
    """Electrons a pixel holds before it clips."""
    read_noise_e: float = 4.0
    """Read noise, electrons RMS (Gaussian)."""
    gain: float = 1.0
    """Analog gain: counts per electron are gain * (2^bits - 1) / full_well_e."""
    visible_response: float = field(default=1.0, metadata={"jsonable_omit_default": True})
    """Response to visible light relative to 850 nm. The D435's imagers are all-pass (no IR filter): lights
    of a generated scene reach the IR views as 850 nm radiance + visible_response x their visible luminance
    (``glaresim.render.scene_export.imager_radiance``). 1 since revision 3 (with the deterministic lamp pass,
    ``EmulatorConfig.ambient_mode='analytic'``); 0 is revision 2's 850 nm-only imager."""
    psf_sigma_deg: float = 0.12
    """Lens blur: Gaussian point-spread sigma in degrees (0.12 deg ~ 1.1 px at 848x480; 0 = none)."""
    auto_exposure: bool = True
    """Set the exposure from the left image (the D435 default) instead of ``exposure_e``."""
    ae_metering: str = "mean"
    """'mean': bring the image's mean to ``ae_mean_setpoint`` (the D4 ASIC's AE, librealsense
    ``aeControl.meanIntensitySetPoint``; the default since revision 3); 'percentile' (revision 2): bring
    ``ae_percentile`` to ``ae_target``, which meters the bright dots and lamps rather than the scene."""
    ae_mean_setpoint: float = AE_SETPOINT_12BIT
    """Mean-metering target as a fraction of full scale (``AE_SETPOINT_12BIT``; revision 2 used 400/1023)."""
    ae_despeckle: bool = True
    """Meter on the image with single-pixel outliers clipped (:func:`despeckle`): Monte Carlo fireflies are
    rendering noise, not light a real AE would see (at 4 spp they drove the 99.5th percentile up and the
    corridor image to a mean of 5.6/255)."""
    ae_percentile: float = 99.5
    """Percentile metering: this percentile of the left image's radiance (the bright dots)..."""
    ae_target: float = 0.6
    """... is brought to this fraction of full well."""
    exposure_e: float = 20000.0
    """Electrons per unit of rendered radiance when auto-exposure is off (and the AE starting point)."""
    exposure_max_e: float = 2.0e6
    """Longest exposure auto-exposure may choose, electrons per unit radiance (a dark scene stays dark)."""
    rectify_offsets_px: tuple[float, float, float, float] | None = field(
        default=RECTIFY_OFFSETS_PX, metadata={"jsonable_omit_default": True})
    """(left dx, dy, right dx, dy): where each imager's raw pixel grid sits against the rectified one, pixels.
    The D4 rectifies (and scales) the raw images before matching, so the noise, clipping and quantisation
    of each view happen on a grid offset from the other's, and the depth engine sees them interpolated
    (:func:`digitize_rectified`). None (revision 2): the views are digitised on the rectified grid itself, so a
    surface at an integer disparity gives pixel-aligned copies whose saturated dots score exactly 0."""

    def __post_init__(self) -> None:
        if self.bits not in (8, 10):
            raise ConfigError(f"IRSensorConfig.bits must be 8 or 10, got {self.bits}", key="ir.bits")
        for name in ("full_well_e", "gain", "exposure_e", "exposure_max_e"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"IRSensorConfig.{name} must be positive, got {getattr(self, name)}",
                                  key=f"ir.{name}")
        if self.visible_response < 0:
            raise ConfigError(f"IRSensorConfig.visible_response must be >= 0, got {self.visible_response}",
                              key="ir.visible_response")
        if self.read_noise_e < 0:
            raise ConfigError(f"IRSensorConfig.read_noise_e must be >= 0, got {self.read_noise_e}",
                              key="ir.read_noise_e")
        if self.ae_metering not in ("mean", "percentile"):
            raise ConfigError(f"IRSensorConfig.ae_metering must be 'mean' or 'percentile', got {self.ae_metering!r}",
                              key="ir.ae_metering")
        if self.rectify_offsets_px is not None and (
                len(self.rectify_offsets_px) != 4 or not all(abs(float(v)) < 1.0 for v in self.rectify_offsets_px)):
            raise ConfigError("IRSensorConfig.rectify_offsets_px must be 4 sub-pixel offsets (|v| < 1 px), got "
                              f"{self.rectify_offsets_px}", key="ir.rectify_offsets_px")
        if not 0.0 < self.ae_mean_setpoint <= 1.0:
            raise ConfigError(f"IRSensorConfig.ae_mean_setpoint must be in (0, 1], got {self.ae_mean_setpoint}",
                              key="ir.ae_mean_setpoint")
        if not 0.0 < self.ae_percentile <= 100.0 or not 0.0 < self.ae_target <= 1.0:
            raise ConfigError("IRSensorConfig needs 0 < ae_percentile <= 100 and 0 < ae_target <= 1",
                              key="ir.ae_target")

    @property
    def max_count(self) -> int:
        """Largest output value (saturation), 2^bits - 1."""
        return (1 << self.bits) - 1

    @property
    def dtype(self) -> type:
        """numpy dtype of the output images."""
        return np.uint8 if self.bits == 8 else np.uint16


def blur(radiance: np.ndarray, sigma_px: float) -> np.ndarray:
    """Lens point-spread: (H, W) radiance convolved with a Gaussian of ``sigma_px`` pixels (0: unchanged)."""
    if sigma_px <= 0:
        return np.asarray(radiance, dtype=np.float32)
    import cv2

    return cv2.GaussianBlur(np.asarray(radiance, dtype=np.float32), (0, 0), sigmaX=sigma_px, sigmaY=sigma_px,
                            borderType=cv2.BORDER_REPLICATE)


def despeckle(radiance: np.ndarray) -> np.ndarray:
    """(H, W) radiance with each pixel clipped to the largest of its 8 neighbours.

    A Monte Carlo firefly is one pixel far above all its neighbours and is brought down to them; anything
    covering two or more adjacent pixels (a dot, a lamp, a highlight) keeps its level. Apply before the lens
    blur, which would spread a firefly onto its neighbours.
    """
    import cv2

    x = np.asarray(radiance, dtype=np.float32)
    ring = np.ones((3, 3), np.uint8)
    ring[1, 1] = 0
    neighbours_max = cv2.dilate(x, ring, borderType=cv2.BORDER_REPLICATE)
    return np.minimum(x, neighbours_max)


def exposure_e_per_radiance(radiance_left: np.ndarray, config: IRSensorConfig = IRSensorConfig()) -> float:
    """Electrons per unit radiance: fixed, or auto-exposure metering the left image.

    Args:
        radiance_left: (H, W) float rendered radiance of the left view (arbitrary linear units).
    """
    if not config.auto_exposure:
        return float(config.exposure_e)
    radiance = np.nan_to_num(np.asarray(radiance_left, dtype=np.float64), nan=0.0, posinf=0.0)
    if config.ae_metering == "percentile":
        level = float(np.percentile(radiance, config.ae_percentile))
        target_e = config.ae_target * config.full_well_e
        if level <= 0.0:
            return float(config.exposure_max_e)
        return float(min(target_e / level, config.exposure_max_e))
    return _mean_exposure(radiance, config)


def _mean_exposure(radiance: np.ndarray, config: IRSensorConfig, iterations: int = 8) -> float:
    """Exposure whose *clipped* image mean is ``ae_mean_setpoint`` of full well (what a mean-seeking AE
    loop settles at: saturated pixels count at full scale). Fixed-point iteration e <- e * target / mean."""
    target_e = config.ae_mean_setpoint * config.full_well_e
    mean_rad = float(radiance.mean())
    if mean_rad <= 0.0:
        return float(config.exposure_max_e)
    exposure = min(target_e / mean_rad, config.exposure_max_e)
    for _ in range(iterations):
        mean_e = float(np.minimum(radiance * exposure, config.full_well_e).mean())
        if mean_e <= 0.0 or abs(mean_e - target_e) <= 0.01 * target_e:
            break
        exposure = min(exposure * target_e / mean_e, config.exposure_max_e)
    return float(exposure)


def digitize(radiance: np.ndarray, exposure_e: float, rng: np.random.Generator,
             config: IRSensorConfig = IRSensorConfig()) -> np.ndarray:
    """One IR image as the imager reads it out.

    electrons ~ Poisson(radiance * exposure_e) + Normal(0, read_noise_e), clipped to [0, full well];
    counts = round(electrons * gain * (2^bits - 1) / full_well_e), clipped to 2^bits - 1.

    Args:
        radiance: (H, W) float >= 0 rendered radiance.
        exposure_e: electrons per unit radiance (see :func:`exposure_e_per_radiance`).
        rng: the noise source (same generator state, same bytes).
    Returns:
        (H, W) uint8 (8 bits) or uint16 (10 bits) counts.
    """
    radiance = np.asarray(radiance, dtype=np.float64)
    if radiance.ndim != 2:
        msg = f"radiance must have shape (H, W), got {radiance.shape}"
        raise ConfigError(msg, key="radiance")
    mean_e = np.clip(np.nan_to_num(radiance, nan=0.0, posinf=0.0) * exposure_e, 0.0, 50.0 * config.full_well_e)
    electrons = rng.poisson(mean_e).astype(np.float64)  # shot noise
    if config.read_noise_e > 0:
        electrons += rng.normal(0.0, config.read_noise_e, size=electrons.shape)
    electrons = np.clip(electrons, 0.0, config.full_well_e)  # full well
    counts = np.rint(electrons * (config.gain * config.max_count / config.full_well_e))
    return np.clip(counts, 0, config.max_count).astype(config.dtype)  # ADC saturation


def _shift(image: np.ndarray, dx_px: float, dy_px: float) -> np.ndarray:
    """(H, W) float32 image resampled at (x + dx, y + dy): bilinear, edges reflected."""
    import cv2

    h, w = image.shape
    m = np.float32([[1.0, 0.0, dx_px], [0.0, 1.0, dy_px]])
    return cv2.warpAffine(np.asarray(image, np.float32), m, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_REFLECT)


def digitize_rectified(radiance: np.ndarray, exposure_e: float, rng: np.random.Generator,
                       config: IRSensorConfig, offset_px: tuple[float, float]) -> np.ndarray:
    """One IR view digitised on its raw grid, then resampled onto the rectified grid (bilinear), as the D4 does.

    The raw grid is the rectified one moved by ``offset_px`` (dx, dy); the radiance is sampled there,
    :func:`digitize` adds the noise, clipping and quantisation, and the counts are interpolated back and
    rounded. The geometry is unchanged; what changes is that each rectified pixel mixes up to 4 raw ones, at
    a phase that differs between the two views.

    Args:
        radiance: (H, W) float >= 0 rendered radiance on the rectified grid.
        offset_px: (dx, dy) of the raw grid, |.| < 1 px.
    Returns:
        (H, W) counts, dtype as :func:`digitize`.
    """
    dx, dy = (float(v) for v in offset_px)
    raw = digitize(_shift(np.nan_to_num(np.asarray(radiance, np.float32), nan=0.0, posinf=0.0), dx, dy),
                   exposure_e, rng, config)
    back = _shift(raw.astype(np.float32), -dx, -dy)
    return np.clip(np.rint(back), 0, config.max_count).astype(config.dtype)
