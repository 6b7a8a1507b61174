"""The emulator's settings and its older revisions: ``EmulatorConfig``, ``ProjectorConfig``, the defaults that
fill their None fields, and ``REVISION_OVERRIDES`` / ``revision_config`` (revisions 3, 4 and 5 as data).

``EmulatorConfig`` and ``ProjectorConfig`` say ``glaresim.render.emulator`` as their module, their public home
(they are re-exported there): every dataset manifest and pipeline cache holds config hashes whose
``__type__`` entries name that module (``glaresim.dataset.format.jsonable``), so the classes keep the name they
had before the emulator was split. For the same reason this module does not postpone its annotations:
``typing.get_type_hints`` (``glaresim.sim2real.calibrate`` reads configs from JSON with it) then finds them
already evaluated instead of looking their names up in ``glaresim.render.emulator``.

What the config hashes leave out: a field declared with ``metadata={"jsonable_omit_default": True}`` is left out
of the canonical JSON while it holds its default. Every field added to these configs after datasets were first
hashed carries it, so that adding an option that changes nothing at its default keeps every existing hash
(the emulator revision in the job hash, ``glaresim.jobs.EMULATOR_REVISION``, separates frames that do
change). The fields that were there before keep being hashed at any value: leaving them out at their
default would change every hash already written. ``rgb_camera``, whose default changed in revision 6, is left
out at its old default, None (``metadata={"jsonable_omit_value": None}``), so revision 5's configs hash as
they did.
"""

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, is_dataclass, replace
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np

from glaresim.config import SensorConfig
from glaresim.errors import ConfigError
from glaresim.labels import LabelConfig
from glaresim.render.colour_isp import ColourCameraConfig
from glaresim.render.ir_sensor import IRSensorConfig
from glaresim.render.lamp_pass import LampPassConfig
from glaresim.render.pattern import REFERENCE_MATCHED, PatternConfig
from glaresim.render.projector_pass import ProjectorPassConfig
from glaresim.render.scene_dict import SOLID_GLASS_MODES

__all__ = [
    "CURRENT_REVISION",
    "DEFAULT_RGB_MAX_DEPTH",
    "DEFAULT_RGB_SPP",
    "DEFAULT_RGB_WIDTH",
    "REVISION_OVERRIDES",
    "SOLID_GLASS_EXTRA_BOUNCES",
    "EmulatorConfig",
    "FromField",
    "ProjectorConfig",
    "auto_spp",
    "ir_continuations",
    "revision_config",
    "with_projector",
    "with_resolution",
]

_PUBLIC_MODULE = "glaresim.render.emulator"
"""The module the config classes name as theirs (see the module docstring)."""


@dataclass(frozen=True)
class ProjectorConfig:
    """The IR dot projector (one VCSEL behind a diffractive element, 850 nm)."""

    enabled: bool = True
    """Projector on (the D435 emitter_enabled option)."""
    power: float = 1.0
    """Peak irradiance of a dot on a surface 1 m away facing the projector, rendered units (falls as 1/z^2)."""
    pattern: PatternConfig | None = REFERENCE_MATCHED
    """The dot pattern: by default (revision 3) a generated one with the public D435-like reference's
    density and dot size (``glaresim.render.pattern.REFERENCE_MATCHED``); None (revision 2): generated with the
    sensor's ``projector_dots`` and ``projector_fov_deg`` at the default dot size."""
    mode: str = "analytic"
    """'analytic': the deterministic projector pass (``glaresim.render.projector_pass``: fixed sub-pixel
    samples, no Monte Carlo noise on the dots; ambient light still path traced); 'path': Mitsuba's
    ``projector`` emitter inside the path tracer (noisy at low spp, but includes the projector's light
    after diffuse bounces and mirror caustics)."""
    sampling: ProjectorPassConfig = field(default_factory=ProjectorPassConfig)
    """Sub-pixel and lobe samples of the analytic pass."""

    def __post_init__(self) -> None:
        if self.mode not in ("analytic", "path"):
            raise ConfigError(f"ProjectorConfig.mode must be 'analytic' or 'path', got {self.mode!r}",
                              key="projector.mode")


@dataclass(frozen=True)
class EmulatorConfig:
    """Everything the emulator needs besides the scene and the pose."""

    sensor: SensorConfig = field(default_factory=SensorConfig)
    """Geometry of the D435 (resolution, field of view, baseline, RGB and projector offsets, depth range)."""
    preset: str = "default"
    """D4 preset: a name in ``glaresim.stereo.PRESETS`` ('default', 'high_accuracy') or a JSON file path."""
    num_disparities: int = 126
    """Disparity search window of the matcher (126 on the ASIC)."""
    cost_rounding: str = field(default="up", metadata={"jsonable_omit_default": True})
    """Quantisation of the matcher's cost terms: 'up' (a zero score then means identical windows;
    ``glaresim.stereo.matcher.cost_luts``) or 'nearest' (revision 2)."""
    census_bit: str = field(default="darker", metadata={"jsonable_omit_default": True})
    """The matcher's census comparison: 'darker' (Zabih & Woodfill's, which keeps saturated dots matchable;
    ``glaresim.stereo.matcher.CENSUS_BITS``) or 'brighter' (revision 2)."""
    spp: int | None = None
    """IR samples per pixel of the path-traced light (the scene's emitters; with ``projector.mode='path'``
    the dots too); None: ``auto_spp`` (4 at 848x480, the same samples per view at other sizes, <= 64).
    Scenes without emitters skip the path tracer in the default analytic mode."""
    ambient_mode: str = field(default="analytic", metadata={"jsonable_omit_default": True})
    """How the scene's own emitters (lamps, sun, sky) reach the IR views: 'analytic' (revision 3's default:
    the deterministic lamp pass ``glaresim.render.lamp_pass``, direct light with fixed samples, mirrors and
    glass followed, no diffuse inter-reflection; needs the analytic projector) or 'path' (revision 2:
    Mitsuba's path tracer at ``spp``, all bounces, Monte Carlo noise independent between the views)."""
    lamp_pass: LampPassConfig = field(default_factory=LampPassConfig)
    """Sampling of the analytic lamp pass."""
    rgb_spp: int | None = None
    """RGB samples per pixel; None: ``DEFAULT_RGB_SPP`` (the RGB only feeds DRM-Net's input)."""
    rgb_width: int | None = field(default=None, metadata={"jsonable_omit_default": True})
    """Width in pixels the RGB camera is rendered at (its height in proportion, its field of view unchanged);
    None: the depth's width up to ``DEFAULT_RGB_WIDTH`` (320 since revision 5, 424 in revision 4; revision 3
    rendered it at the depth's width). The image is then aligned to the depth pixels as always (bilinear), so
    ``Frame.rgb`` keeps the depth's size. DRM-Net sees RGB at 320x240, so the default renders what it
    sees (``benchmarks/bench_emulate.py --rgb-width``); ask for the depth's width to get the
    full-resolution RGB."""
    max_depth: int = 5
    """Longest light path (Mitsuba max_depth) of the path-traced IR views (``ambient_mode='path'``, or
    ``projector.mode='path'``): 3 already shows dots mirrored by a floor; 5 adds two more."""
    rgb_max_depth: int | None = field(default=None, metadata={"jsonable_omit_default": True})
    """Longest light path of the RGB camera; None: ``rgb_camera.max_depth`` (8, revision 6), or
    ``DEFAULT_RGB_MAX_DEPTH`` where ``rgb_camera`` is None (revision 5; revision 4 and earlier used
    ``max_depth``). 3 keeps the lamps, their mirror images in a polished floor and one diffuse
    bounce; what it drops (two bounces and more) only darkens DRM-Net's RGB input a little."""
    rgb_camera: ColourCameraConfig | None = field(default_factory=ColourCameraConfig,
                                                  metadata={"jsonable_omit_value": None})
    """The colour imager model (``glaresim.render.colour_isp``; revision 6's default): a ``ColourCameraConfig``
    denoises the path-traced estimate (Intel Open Image Denoise with albedo and normal buffers) and develops
    it like the D435's RGB imager: auto exposure to a mean set point, shot and read noise, partial grey-world
    white balance, sRGB gamma. None (revision 5) sRGB-encodes the ``rgb_spp`` path-traced estimate at a fixed
    exposure, without sensor noise (4 spp: a signal-to-noise ratio near 4, mean level ~60).
    docs/emulator-revisions.md has the figures of both."""
    psf_in_film: bool = False
    """Apply the IR lens PSF as the film's reconstruction filter (samples splat into neighbours) instead of
    blurring the rendered image afterwards."""
    projector: ProjectorConfig = field(default_factory=ProjectorConfig)
    """The dot projector."""
    ir: IRSensorConfig = field(default_factory=IRSensorConfig)
    """Exposure, gain and noise of the IR imagers."""
    ambient_ir_radiance: float = 0.0
    """Radiance of a uniform IR environment (daylight through windows, lamps: put emitters in the scene)."""
    rgb_ambient_radiance: float = 1.0
    """Radiance of a uniform visible environment added to the scene's own emitters for the RGB camera."""
    render_rgb: bool = True
    """Render the RGB camera (False: Frame.rgb is None, saves about a third of the time)."""
    ir_output_bits: int = 8
    """Bit depth of Frame.ir_left/ir_right: 8 (Y8, uint8; the matcher still sees ``ir.bits``) or 10."""
    labels: LabelConfig = field(default_factory=LabelConfig)
    """Hole/spike thresholds and reliability target scales (paper eqs. 2-3)."""
    reference_renders: int = field(default=0, metadata={"jsonable_omit_default": True})
    """> 0: ``frame()`` also makes the temporally filtered reference (median of this many more measurements of
    the pose, ``Emulator.temporal_reference``) into ``Frame.extras['depth_ref_temporal_m']``; costs that many
    extra IR renders and matches. 0 (default) leaves it out (and out of config hashes, so jobs and caches made
    before the field existed keep theirs)."""
    ir_solid_glass: str = field(default="refract", metadata={"jsonable_omit_default": True})
    """Solid glass (Mitsuba ``dielectric`` / ``roughdielectric``: the tabletop's cups, bottles and vases) in the
    IR views: 'refract' (default) keeps its refraction, which the deterministic projector and lamp passes
    cannot connect the projector through, so the glass is dark and gets no dots (its depth is a hole or the
    matcher's fill from the surfaces around it); 'thin' renders it there like thin glass
    (``glaresim.render.scene_dict``: a mask of one interface's reflectance R0 over a mirror) and lets the
    deterministic passes follow ``SOLID_GLASS_EXTRA_BOUNCES`` more interfaces, so the IR views see straight
    through it and the pair matches the scene behind it: valid depth that is wrong, as on many real D435
    glass pixels. The exact pass still reports the glass as the first surface; the colour camera keeps the
    refraction. Left out of config hashes at 'refract' (docs/emulator-revisions.md has the figures)."""

    def __post_init__(self) -> None:
        if self.spp is not None and self.spp < 1:
            raise ConfigError(f"EmulatorConfig.spp must be >= 1, got {self.spp}", key="spp")
        if self.rgb_spp is not None and self.rgb_spp < 1:
            raise ConfigError(f"EmulatorConfig.rgb_spp must be >= 1, got {self.rgb_spp}", key="rgb_spp")
        if self.rgb_width is not None and not (isinstance(self.rgb_width, (int, np.integer)) and self.rgb_width >= 8):
            raise ConfigError(f"EmulatorConfig.rgb_width must be an integer >= 8 or None, got {self.rgb_width!r}",
                              key="rgb_width")
        from glaresim.stereo.matcher import CENSUS_BITS, COST_ROUNDINGS

        if self.cost_rounding not in COST_ROUNDINGS:
            raise ConfigError(f"EmulatorConfig.cost_rounding must be one of {COST_ROUNDINGS}, got "
                              f"{self.cost_rounding!r}", key="cost_rounding")
        if self.census_bit not in CENSUS_BITS:
            raise ConfigError(f"EmulatorConfig.census_bit must be one of {CENSUS_BITS}, got {self.census_bit!r}",
                              key="census_bit")
        if self.ambient_mode not in ("path", "analytic"):
            raise ConfigError(f"EmulatorConfig.ambient_mode must be 'path' or 'analytic', got {self.ambient_mode!r}",
                              key="ambient_mode")
        if self.ambient_mode == "analytic" and self.projector.mode != "analytic":
            raise ConfigError("EmulatorConfig.ambient_mode 'analytic' needs ProjectorConfig.mode 'analytic'",
                              key="ambient_mode")
        if self.max_depth < 2:
            raise ConfigError(f"EmulatorConfig.max_depth must be >= 2 (direct light), got {self.max_depth}",
                              key="max_depth")
        if self.rgb_max_depth is not None and not (isinstance(self.rgb_max_depth, (int, np.integer))
                                                   and self.rgb_max_depth >= 2):
            raise ConfigError("EmulatorConfig.rgb_max_depth must be an integer >= 2 (direct light) or None, "
                              f"got {self.rgb_max_depth!r}", key="rgb_max_depth")
        if self.num_disparities < 3:
            raise ConfigError(f"EmulatorConfig.num_disparities must be >= 3, got {self.num_disparities}",
                              key="num_disparities")
        if self.ir_output_bits not in (8, 10) or self.ir_output_bits > self.ir.bits:
            raise ConfigError(f"EmulatorConfig.ir_output_bits must be 8 or 10 and <= ir.bits, got "
                              f"{self.ir_output_bits}", key="ir_output_bits")
        if self.ambient_ir_radiance < 0 or self.rgb_ambient_radiance < 0 or self.projector.power < 0:
            raise ConfigError("EmulatorConfig radiances and projector power must be >= 0", key="ambient_ir_radiance")
        if not isinstance(self.reference_renders, (int, np.integer)) or self.reference_renders < 0:
            raise ConfigError(f"EmulatorConfig.reference_renders must be an integer >= 0, got "
                              f"{self.reference_renders!r}", key="reference_renders")
        if self.ir_solid_glass not in SOLID_GLASS_MODES:
            raise ConfigError(f"EmulatorConfig.ir_solid_glass must be one of {SOLID_GLASS_MODES}, got "
                              f"{self.ir_solid_glass!r}", key="ir_solid_glass")

    def pattern_config(self) -> PatternConfig:
        """The projector pattern in use (the sensor's dot count and field unless one is given)."""
        if self.projector.pattern is not None:
            return self.projector.pattern
        return PatternConfig(dots=self.sensor.projector_dots, fov_deg=tuple(self.sensor.projector_fov_deg))


ProjectorConfig.__module__ = EmulatorConfig.__module__ = _PUBLIC_MODULE


_REFERENCE_PIXELS = 848 * 480
DEFAULT_RGB_SPP = 4
"""RGB samples per pixel when ``EmulatorConfig.rgb_spp`` is None (the RGB only feeds DRM-Net's input)."""
DEFAULT_RGB_WIDTH = 320
"""Widest the RGB camera is rendered when ``EmulatorConfig.rgb_width`` is None: DRM-Net's input width
(revision 5; revision 4 rendered it at most 424 wide, the width of DRM-Net v3.1's training frames)."""
DEFAULT_RGB_MAX_DEPTH = 3
"""The RGB camera's longest light path when ``EmulatorConfig.rgb_max_depth`` is None (revision 5; revision
4 used ``max_depth``, 5)."""



def auto_spp(width: int, height: int) -> int:
    """Default IR samples per pixel: a square number near 4 * 848 * 480 / (width * height), in [4, 64].

    The same samples per view at every size. Path-traced dots (``ProjectorConfig.mode='path'``) are smaller
    than a pixel below 848x480 (sigma 0.12 deg = 0.45 px at 424x240), so their noise is set by samples per
    *dot*: with 4 spp at 424x240 a wall at 1 m got 17 % holes instead of < 2 %. The analytic pass has no
    such noise; the lamps' and windows' light still does (corridor_L0 at 848x480, < 4 m: 12 % holes
    without the lamps' light, 18 % with it at 4 spp).
    """
    if width < 1 or height < 1:
        raise ConfigError(f"image size must be positive, got {width}x{height}", key="sensor.width")
    target = 4.0 * _REFERENCE_PIXELS / float(width * height)
    side = max(2, min(8, round(math.sqrt(target))))
    return side * side



SOLID_GLASS_EXTRA_BOUNCES = 2
"""Surface interactions the deterministic passes' camera rays follow beyond their ``max_bounces`` (3) where
``EmulatorConfig.ir_solid_glass`` is 'thin': a line of sight through a thin-walled vessel crosses four faces
(two walls) before what is behind it, a thin pane (a slab's two faces) the two that ``max_bounces`` 3 was set
for. Without them a cup stayed dark (tabletop seed 0 at 424x240: glass IR level 22 with max_bounces 3, 68 with
5, the rest of the view 97)."""


def ir_continuations(config: EmulatorConfig, rays: ProjectorPassConfig) -> ProjectorPassConfig:
    """The continuation settings ``rays`` (``config.projector.sampling`` or ``config.lamp_pass.rays``) as the
    IR views' deterministic passes use them: ``max_bounces`` + ``SOLID_GLASS_EXTRA_BOUNCES`` where
    ``config.ir_solid_glass`` is 'thin', ``rays`` itself otherwise."""
    if config.ir_solid_glass != "thin":
        return rays
    return replace(rays, max_bounces=rays.max_bounces + SOLID_GLASS_EXTRA_BOUNCES)


def with_resolution(config: EmulatorConfig, width: int, height: int) -> EmulatorConfig:
    """``config`` at another image size (same fields of view)."""
    return replace(config, sensor=replace(config.sensor, width=width, height=height))


def with_projector(config: EmulatorConfig, mode: str = "analytic", enabled: bool = True) -> EmulatorConfig:
    """``config`` with the dot projector ``enabled`` (or off) in ``mode``, and the lamps to match:
    'analytic' (the deterministic projector and lamp passes) or 'path' (Mitsuba's projector emitter lives in
    the path tracer, so the lamps are path traced beside it: ``ambient_mode='path'``)."""
    return replace(config, projector=replace(config.projector, enabled=enabled, mode=mode),
                   ambient_mode="analytic" if mode == "analytic" else "path")


CURRENT_REVISION = 6
"""The emulator revision that ``EmulatorConfig()`` gives (``glaresim.jobs.EMULATOR_REVISION``)."""


class FromField(NamedTuple):
    """An override that applies only where the config leaves the field None: it takes the value of the config's
    field ``source`` (a dotted path), capped at ``at_most`` when that is given."""

    source: str
    at_most: int | None = None


_REVISION4: Mapping[str, Any] = MappingProxyType({
    # glossy continuations: 4 lobe samples rotated per pixel (revision 5: 2, hashed by the hit's world cell,
    # one microsurface for both views)
    "projector.sampling.glossy_samples": 4,
    "projector.sampling.lobe_key": "pixel",
    "lamp_pass.rays.glossy_samples": 4,
    "lamp_pass.rays.lobe_key": "pixel",
    # the RGB camera: at most 424 wide, with the IR views' longest path (revision 5: 320 wide, 3 segments)
    "rgb_width": FromField("sensor.width", at_most=424),
    "rgb_max_depth": FromField("max_depth"),
    "rgb_camera": None,
})

REVISION_OVERRIDES: Mapping[int, Mapping[str, Any]] = MappingProxyType({
    # revision 5: the RGB as Mitsuba's 4-spp estimate at a fixed exposure (revision 6: the colour imager model)
    5: MappingProxyType({"rgb_camera": None}),
    4: _REVISION4,
    # revision 4 made revision 3 faster: 1 x 1 lamp points instead of 2 x 2, the RGB capped at 424 wide
    3: MappingProxyType({**_REVISION4, "lamp_pass.samples": 2, "rgb_width": FromField("sensor.width")}),
})
"""{revision: {dotted config field: value}}: what ``revision_config`` sets to give an older revision's
emulator back, bit for bit, on top of the current defaults (docs/emulator-revisions.md has each revision's
figures). A ``FromField`` value applies only where the config leaves the field None, so a size asked for
explicitly is kept. Revision 3 is here because the shipped DRM-Net (v3/v3.1) was trained on its frames;
revision 2 was dropped (it last lived in commit 4d515e1: ``revision2_config`` there)."""


def revision_config(revision: int, base: EmulatorConfig | None = None) -> EmulatorConfig:
    """``base`` (default ``EmulatorConfig()``) with revision ``revision``'s emulator: ``REVISION_OVERRIDES``
    applied, or ``base`` itself for ``CURRENT_REVISION``.

    Frames made with an older revision are not the current one's: jobs still hash ``EMULATOR_REVISION``, so
    keep them out of newer datasets. ConfigError for a revision with no entry.
    """
    config = base if base is not None else EmulatorConfig()
    if revision == CURRENT_REVISION:
        return config
    overrides = REVISION_OVERRIDES.get(revision)
    if overrides is None:
        known = sorted([*REVISION_OVERRIDES, CURRENT_REVISION])
        msg = (f"emulator revision {revision!r} is not available: known revisions are {known} (revision 2 "
               "last lived in commit 4d515e1, see docs/emulator-revisions.md)")
        raise ConfigError(msg, key="revision")
    for path, value in overrides.items():
        if isinstance(value, FromField):
            if _get(config, path) is not None:
                continue
            value = _get(config, value.source) if value.at_most is None else min(_get(config, value.source),
                                                                                  value.at_most)
        config = _set(config, path, value, path)
    return config


def _get(config: Any, path: str) -> Any:
    for name in path.split("."):
        config = getattr(config, name)
    return config


def _set(config: Any, path: str, value: Any, override: str) -> Any:
    """``config`` with the field at dotted ``path`` (through nested frozen dataclasses) set to ``value``;
    ``override``: the whole path, for the error."""
    head, _, rest = path.partition(".")
    if not (is_dataclass(config) and head in {f.name for f in fields(config)}):
        msg = f"{type(config).__name__} has no field {head!r} (revision override {override!r})"
        raise ConfigError(msg, key=override)
    return replace(config, **{head: _set(getattr(config, head), rest, value, override) if rest else value})
