"""The D435 emulator: scene + pose -> the Frame a RealSense D435 would give (paper Sec. IV-C physics).

One frame is made the way the camera makes it:
1. The left and right IR views (a rectified pair, right camera at +baseline along the left camera's x
   axis): the projector's dots from the deterministic pass (``glaresim.render.projector_pass``: fixed
   sub-pixel rays, Mitsuba's ray tracer and BSDFs, the pattern looked up exactly, mirror and glass paths
   followed; ``ProjectorConfig.mode='path'`` puts Mitsuba's ``projector`` emitter in the path tracer
   instead), plus the scene's own emitters (lamps, windows, ambient IR) seen by all-pass imagers (visible
   + 850 nm) through the deterministic lamp pass (``glaresim.render.lamp_pass``; ``ambient_mode='path'``
   path traces them with Mitsuba at ``spp`` instead).
2. The IR imagers turn radiance into 10-bit counts (auto-exposure on the left view's mean, shot and read
   noise, saturation), each view digitised on its own raw grid and resampled onto the rectified one as the
   D4 rectifies: ``glaresim.render.ir_sensor``.
3. The D4 matcher (``glaresim.stereo.match``) computes disparity from that pair; depth = fx B / d, rounded
   to the camera's millimetres. Holes and spikes come only from the rendering and the matching.
4. The exact pass (``glaresim.render.gt.cast_ground_truth``) gives z-depth D*, normals and shape ids; the
   labels (paper eqs. 2-3) compare the measured depth with it.
5. The RGB camera (its own intrinsics, ``rgb_offset_m`` beside the left IR) is rendered with the 'rgb'
   variant and aligned to the depth pixels through the exact depth.
6. Optionally (``reference_renders`` > 0) the temporally filtered reference of paper Fig. 2a: the per-pixel
   median of N more measurements of the pose (steps 1-3) with their own seeds (``Emulator.temporal_reference``).

Frames: left-IR optical frame (x right, y down, z forward); the world frame is x forward, y left, z up.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from glaresim.config import SensorConfig
from glaresim.errors import ConfigError, RenderError, SceneError
from glaresim.frame import Frame, Intrinsics, check_pose
from glaresim.labels import TEMPORAL_REFERENCE_KEY, LabelConfig, compute_labels, temporal_median_reference
from glaresim.render.ir_sensor import (
    AE_SETPOINT_12BIT,
    AE_SETPOINT_REVISION2,
    RECTIFY_OFFSETS_PX,
    IRSensorConfig,
    blur,
    despeckle,
    digitize,
    digitize_rectified,
    exposure_e_per_radiance,
)
from glaresim.render.lamp_pass import LampPassConfig, lamp_radiance, lamp_tracer, split_occluders
from glaresim.render.pattern import REFERENCE_MATCHED, PatternConfig, pattern_for
from glaresim.render.projector_pass import (
    ProjectorPassConfig,
    projector_tracer,
    subpixel_side,
    trace_views,
)
from glaresim.render.scene_dict import clean_scene_dict, material_classes_from_dict, mitsuba_to_world

__all__ = [
    "AE_SETPOINT_12BIT",
    "DEFAULT_RGB_MAX_DEPTH",
    "DEFAULT_RGB_SPP",
    "DEFAULT_RGB_WIDTH",
    "RECTIFY_OFFSETS_PX",
    "Emulator",
    "EmulatorConfig",
    "ProjectorConfig",
    "SceneSource",
    "auto_spp",
    "emulate",
    "resolve_scene",
    "revision2_config",
    "revision3_config",
    "revision4_config",
    "with_resolution",
]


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
    """Longest light path of the RGB camera; None: ``DEFAULT_RGB_MAX_DEPTH`` (revision 5; revision 4 and
    earlier used ``max_depth``). 3 keeps the lamps, their mirror images in a polished floor and one diffuse
    bounce; what it drops (two bounces and more) only darkens DRM-Net's RGB input a little."""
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

    def pattern_config(self) -> PatternConfig:
        """The projector pattern in use (the sensor's dot count and field unless one is given)."""
        if self.projector.pattern is not None:
            return self.projector.pattern
        return PatternConfig(dots=self.sensor.projector_dots, fov_deg=tuple(self.sensor.projector_fov_deg))


_REFERENCE_PIXELS = 848 * 480
DEFAULT_RGB_SPP = 4
"""RGB samples per pixel when ``EmulatorConfig.rgb_spp`` is None (the RGB only feeds DRM-Net's input)."""
DEFAULT_RGB_WIDTH = 320
"""Widest the RGB camera is rendered when ``EmulatorConfig.rgb_width`` is None: DRM-Net's input width
(revision 5; revision 4 rendered it at most 424 wide, the width of DRM-Net v3.1's training frames)."""
DEFAULT_RGB_MAX_DEPTH = 3
"""The RGB camera's longest light path when ``EmulatorConfig.rgb_max_depth`` is None (revision 5; revision
4 used ``max_depth``, 5)."""


_PAIRED_TRACE_MAX_RAYS = 848 * 480
"""Camera rays per view up to which the lamp and projector passes trace both views in one batch
(``trace_views``; the same images either way). Measured against a trace per view, same run: 0.53x the
time at 32x24 (corridor_L2), 0.72x at 212x120, 0.82-0.92x at 424x240 (L1/L2; L0 0.61x) and 0.96-0.97x at
848x480 (L1/L2) with ``glaresim.allocator.tune_allocator``'s malloc settings; under glibc's defaults the
848x480 batch took 1.28-1.34x (its buffers, above the 32 MB mmap threshold, were fresh pages every time)."""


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


@dataclass(frozen=True)
class SceneSource:
    """A scene as the emulator sees it: Mitsuba dicts per mode, shape classes, default poses, provenance."""

    name: str
    ir_dict: Mapping[str, Any]
    """Shapes and emitters for the IR views ('mono' mode: 850 nm reflectances)."""
    rgb_dict: Mapping[str, Any]
    """Shapes and emitters for the RGB camera ('rgb' mode)."""
    material_classes: Mapping[str, int]
    """{shape id: material class id} (glaresim.scene.MATERIAL_CLASSES)."""
    trajectory: Sequence[np.ndarray] = ()
    """(4, 4) T_world_from_camera poses of the left-IR optical frame; the first is the default pose."""
    timestamps_s: Sequence[float] = ()
    glare_level: str | None = None


def resolve_scene(scene: Any, seed: int = 0, visible_response: float | None = None) -> SceneSource:
    """Turn what ``emulate`` accepts into a ``SceneSource``.

    Accepts a Mitsuba scene dict (world frame), a Scene or UserScene (``glaresim.render.mitsuba_dict``), an
    object with its own ``mitsuba_dict(mode)``, a built-in test scene name ``'builtin:<name>'``
    (``glaresim.render.builtin_scenes``), or a shipped scene name / spec file path
    (``glaresim.scene.load_spec`` + ``build``). ``visible_response``: the IR imagers' visible response
    relative to 850 nm, applied to a generated scene's lights in the IR dict (see ``mitsuba_dict``; None:
    ``IRSensorConfig``'s default, what ``Emulator`` uses unless configured otherwise).
    """
    if visible_response is None:
        visible_response = IRSensorConfig().visible_response
    if isinstance(scene, SceneSource):
        return scene
    if isinstance(scene, Mapping):
        d = dict(scene)
        return SceneSource("mitsuba_dict", d, d, material_classes_from_dict(d))
    if hasattr(scene, "mitsuba_dict") or hasattr(scene, "meshes"):
        from glaresim.render.scene_export import mitsuba_dict

        ir = mitsuba_dict(scene, "mono", visible_response=visible_response)
        rgb = mitsuba_dict(scene, "rgb")
        classes = dict(material_classes_from_dict(ir))
        classes.update(dict(getattr(scene, "material_classes", {}) or {}))
        return SceneSource(
            str(getattr(scene, "name", type(scene).__name__)), ir, rgb, classes,
            [np.asarray(T, dtype=np.float64) for T in (getattr(scene, "trajectory", None) or ())],
            [float(t) for t in (getattr(scene, "timestamps_s", None) or ())],
            getattr(scene, "glare_level", None),
        )
    if isinstance(scene, (str, Path)):
        text = str(scene)
        if text.startswith("builtin:"):
            from glaresim.render.builtin_scenes import builtin_scene

            return resolve_scene(builtin_scene(text[len("builtin:"):]), seed, visible_response)
        try:
            from glaresim.scene import build, load_spec
        except ImportError as err:
            msg = (f"cannot load scene {text!r}: the scene package (glaresim.scene) is not available ({err}); "
                   "use a Mitsuba dict or a built-in test scene 'builtin:<name>'")
            raise SceneError(msg, path=text) from err
        return resolve_scene(build(load_spec(scene), seed), seed, visible_response)
    msg = f"scene must be a Mitsuba dict, a Scene, a scene name or a spec path, got {type(scene).__name__}"
    raise SceneError(msg)


_SETUPS: dict[str, Any] = {}


def _use_variant(mode: str) -> Any:
    """Activate the 'mono' or 'rgb' Mitsuba variant (set up once per process); returns ``mi``.

    Switching reloads Mitsuba's Python modules (~0.1-0.3 s), so frames switch only to load a scene; the
    renders call the loaded scene's own integrator, which works whatever variant is active.
    """
    setup = _SETUPS.get(mode)
    if setup is None:
        from glaresim.render.backend import setup_mitsuba

        setup = setup_mitsuba(mode)
        _SETUPS[mode] = setup
    mi = setup.mi
    if mi.variant() != setup.variant:
        mi.set_variant(setup.variant)
    return mi


def _variant_module(mode: str) -> Any:
    """The compiled module of the mode's variant (``mitsuba.llvm_ad_mono`` ...): its classes, no switch."""
    setup = _SETUPS.get(mode)
    if setup is None:
        _use_variant(mode)
        setup = _SETUPS[mode]
    return getattr(setup.mi, setup.variant)


def _translate(offset_m: Sequence[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = offset_m
    return T


def _sensor_dict(mi: Any, intr: Intrinsics, spp: int, pixel_format: str, offset_m: Sequence[float],
                 psf_px: float = 0.0) -> dict[str, Any]:
    # Distinct start poses: Mitsuba merges plugins with identical properties into one object.
    return {
        "type": "perspective", "fov": intr.hfov_deg, "fov_axis": "x",
        "to_world": mi.ScalarTransform4f(mitsuba_to_world(_translate(offset_m))),
        "film": {"type": "hdrfilm", "width": intr.width, "height": intr.height, "pixel_format": pixel_format,
                 "rfilter": _rfilter(psf_px)},
        "sampler": _sampler_dict(spp),
    }


def _sampler_dict(spp: int) -> dict[str, Any]:
    """Mitsuba sampler of ``spp`` samples per pixel: ``stratified`` where spp is a power of 4 (1, 4, 16, ...),
    which it needs (it rounds any other count to one, 2 to 4, with only a log warning); ``multijitter``
    (correlated multi-jittered, any count) otherwise."""
    if spp >= 1 and 4 ** round(math.log(spp, 4)) == spp:
        return {"type": "stratified", "sample_count": spp}
    return {"type": "multijitter", "sample_count": spp}


def _rfilter(psf_px: float) -> dict[str, Any]:
    """Film reconstruction filter: the lens PSF convolved with the pixel's box (variance sigma^2 + 1/12 px^2).

    Splatting each sample through the PSF lets a pixel average the samples of its neighbours too, which is
    what keeps sub-pixel dots from turning into sampling noise at low spp; 0: a plain box (pixel area).
    """
    if psf_px <= 0:
        return {"type": "box"}
    return {"type": "gaussian", "stddev": math.sqrt(psf_px**2 + 1.0 / 12.0)}


@dataclass
class _Loaded:
    scene: Any
    params: Any
    sensor_keys: tuple[str, ...]
    projector_key: str | None
    module: Any
    """The variant's compiled module (ScalarTransform4f, UInt32 of the scene's variant)."""
    has_emitters: bool = True
    """The scene holds emitters (lamps, sun, ambient, the path-traced projector): render the path tracer."""
    occluders: Any = None
    """``glaresim.render.lamp_pass.split_occluders`` of the scene, made on the first lamp pass by
    ``Emulator._occluders`` (False: the scene cannot be split)."""


def _seeds(seed: int, frame_index: int, n: int) -> list[int]:
    return [int(s) for s in np.random.SeedSequence([seed, frame_index]).generate_state(n)]


_REFERENCE_STREAM = 0x7E3F
"""Tag that sets the temporal reference's seeds apart from the frame's (non-zero: SeedSequence pads short
entropy with zeros, so [seed, frame_index, 0, 0] could meet [seed, frame_index])."""


def _reference_seeds(seed: int, frame_index: int, k: int) -> list[int]:
    """Left, right and noise seeds of the temporal reference's k-th measurement."""
    return [int(s) for s in np.random.SeedSequence([seed, frame_index, _REFERENCE_STREAM, k]).generate_state(3)]


class _Measurement(NamedTuple):
    """What one IR render + match gives: depth (H, W) float32 metres, the 10-bit pair, AE, the match."""

    depth_m: np.ndarray
    ir_left: np.ndarray
    ir_right: np.ndarray
    exposure: float
    match: Any


class Emulator:
    """A D435 looking at one scene: loads the scene once per Mitsuba variant, then makes frames at poses.

    Args:
        scene: anything :func:`resolve_scene` accepts.
        config: the emulator settings.
        scene_seed: seed passed to the scene builder (shipped scenes / spec files).
    """

    def __init__(self, scene: Any, config: EmulatorConfig | None = None, scene_seed: int = 0) -> None:
        self.config = config if config is not None else EmulatorConfig()
        self.source = resolve_scene(scene, scene_seed, self.config.ir.visible_response)
        s = self.config.sensor
        self.intrinsics = Intrinsics.from_hfov(s.width, s.height, s.hfov_deg)
        rgb_w = int(self.config.rgb_width or min(s.width, DEFAULT_RGB_WIDTH))
        self.rgb_intrinsics = Intrinsics.from_hfov(rgb_w, max(1, round(s.height * rgb_w / s.width)), s.rgb_hfov_deg)
        self.spp = self.config.spp or auto_spp(s.width, s.height)
        self.rgb_spp = self.config.rgb_spp or DEFAULT_RGB_SPP
        self.rgb_max_depth = self.config.rgb_max_depth or DEFAULT_RGB_MAX_DEPTH
        from glaresim.stereo import get_preset

        self.preset = get_preset(self.config.preset)
        self._loaded: dict[str, _Loaded] = {}
        self._pattern_cache: tuple[np.ndarray, float] | None = None

    def _film_psf_px(self) -> float:
        """Lens PSF sigma in pixels when it is applied in the film (``psf_in_film``), else 0."""
        if not self.config.psf_in_film:
            return 0.0
        return math.radians(self.config.ir.psf_sigma_deg) * self.intrinsics.fx_px

    # -- Mitsuba scenes -------------------------------------------------------------------------------------
    def _load(self, mode: str) -> tuple[Any, _Loaded]:
        loaded = self._loaded.get(mode)
        if loaded is not None:
            return _SETUPS[mode].mi, loaded
        mi = _use_variant(mode)
        cfg = self.config
        source = self.source.ir_dict if mode == "mono" else self.source.rgb_dict
        scene_dict, thin_glass = clean_scene_dict(source, mi)
        taken = set(scene_dict)
        if taken & {"d435_left", "d435_right", "d435_rgb", "d435_projector", "d435_ambient"}:
            raise SceneError("scene dict uses a key reserved by the emulator ('d435_*')")
        max_depth = cfg.max_depth if mode == "mono" else self.rgb_max_depth
        scene_dict["integrator"] = {"type": "volpath" if thin_glass else "path", "max_depth": max_depth}
        projector_key = None
        if mode == "mono":
            psf = self._film_psf_px()
            scene_dict["d435_left"] = _sensor_dict(mi, self.intrinsics, self.spp, "luminance", (0.0, 0.0, 0.0), psf)
            scene_dict["d435_right"] = _sensor_dict(mi, self.intrinsics, self.spp, "luminance",
                                                    (self.config.sensor.baseline_m, 0.0, 0.0), psf)
            sensor_keys: tuple[str, ...] = ("d435_left", "d435_right")
            if cfg.projector.enabled and cfg.projector.power > 0 and not self._analytic_projector():
                pattern, hfov = pattern_for(cfg.pattern_config())
                projector_key = "d435_projector"
                scene_dict[projector_key] = {
                    "type": "projector", "fov": hfov, "scale": cfg.projector.power,
                    "irradiance": {"type": "bitmap", "bitmap": mi.Bitmap(pattern), "raw": True,
                                   "filter_type": "bilinear", "wrap_mode": "clamp"},
                    "to_world": mi.ScalarTransform4f(mitsuba_to_world(np.eye(4))),
                }
            # the analytic lamp pass adds the uniform IR environment itself (deterministic, see lamp_pass)
            ambient = cfg.ambient_ir_radiance if cfg.ambient_mode == "path" else 0.0
        else:
            scene_dict["d435_rgb"] = _sensor_dict(mi, self.rgb_intrinsics, self.rgb_spp, "rgb",
                                                  self.config.sensor.rgb_offset_m)
            sensor_keys = ("d435_rgb",)
            ambient = cfg.rgb_ambient_radiance
        if ambient > 0:
            scene_dict["d435_ambient"] = {"type": "constant", "radiance": {"type": "rgb", "value": [ambient] * 3}}
        try:
            mi_scene = mi.load_dict(scene_dict)
        except Exception as err:
            raise RenderError(f"Mitsuba could not load scene {self.source.name!r} ({mode}): {err}") from err
        loaded = _Loaded(mi_scene, mi.traverse(mi_scene), sensor_keys, projector_key, _variant_module(mode),
                         len(mi_scene.emitters()) > 0)
        self._loaded[mode] = loaded
        return mi, loaded

    def _place(self, loaded: _Loaded, poses: Mapping[str, np.ndarray]) -> None:
        for key, T in poses.items():
            loaded.params[f"{key}.to_world"] = loaded.module.ScalarTransform4f(mitsuba_to_world(T))
        loaded.params.update()

    def _render(self, loaded: _Loaded, sensor_index: int, spp: int, seed: int) -> np.ndarray:
        """(H, W, C) float32 image of one sensor; the seed goes in as an opaque UInt32 (no re-compile)."""
        import drjit as dr

        sensor = loaded.scene.sensors()[sensor_index]
        seed_u32 = dr.opaque(loaded.module.UInt32, seed) if hasattr(loaded.module, "UInt32") else seed
        image = loaded.scene.integrator().render(loaded.scene, sensor, seed=seed_u32, spp=spp, develop=True,
                                                 evaluate=True)
        return np.array(image, dtype=np.float32)

    def _analytic_projector(self) -> bool:
        """Dots from the analytic pass: asked for, and a vectorised variant (the pass needs one)."""
        p = self.config.projector
        return p.enabled and p.power > 0 and p.mode == "analytic" and self._vectorised()

    @staticmethod
    def _vectorised() -> bool:
        """The IR scene's Mitsuba variant is a vectorised one (llvm/cuda), as the deterministic passes need."""
        setup = _SETUPS.get("mono")
        return setup is None or not setup.variant.startswith("scalar")

    def _ir_radiance(self, mono: _Loaded, T: np.ndarray, seeds: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """(H, W) float32 radiance of the left and right IR views: the lamps' light (deterministic pass or path
        traced) + the analytic dots. Where both passes trace the same camera rays (848x480: one ray per
        pixel each), they share one trace (``trace_lights``); small views are traced as a pair in one batch
        (``trace_views``). The images are the same to the bit either way."""
        cfg, s = self.config, self.config.sensor
        views = (T, T @ _translate((s.baseline_m, 0.0, 0.0)))
        dots: Sequence[np.ndarray | None] = (None, None)
        deterministic_lamps = cfg.ambient_mode == "analytic" and self._vectorised()
        lamps = (lamp_tracer(mono.scene, cfg.lamp_pass, cfg.ambient_ir_radiance, self._occluders(mono))
                 if deterministic_lamps else None)  # None also where there is no lamp light (the image is 0)
        if self._analytic_projector():
            # the same for both views: the pattern, the projector's pose and its rays
            pattern, hfov = self._pattern()
            dot_px = math.radians(cfg.pattern_config().dot_sigma_deg) * self.intrinsics.fx_px
            T_proj = T @ _translate(s.projector_offset_m)
            rays = cfg.projector.sampling
            n = rays.subpixel or subpixel_side(dot_px)
            projector = projector_tracer(mono.scene, T_proj, pattern, hfov, cfg.projector.power)
            same_rays = replace(rays, subpixel=None) == replace(cfg.lamp_pass.rays, subpixel=None)
            if lamps is not None and n == cfg.lamp_pass.subpixel and same_rays:
                pair = self._trace_pair([lamps, projector], views, n, rays)
                return tuple((rad + dot).astype(np.float32) for rad, dot in pair)
            dots = [images[0] for images in self._trace_pair([projector], views, n, rays)]
        if deterministic_lamps:
            rads = ([np.zeros(self.intrinsics.shape, np.float32)] * 2 if lamps is None else
                    [images[0] for images in self._trace_pair([lamps], views, cfg.lamp_pass.subpixel,
                                                                cfg.lamp_pass.rays)])
        elif cfg.ambient_mode == "analytic":  # a scalar variant: lamp_radiance says why it cannot
            rads = [lamp_radiance(mono.scene, self.intrinsics, view, cfg.lamp_pass, cfg.ambient_ir_radiance,
                                  self._occluders(mono)) for view in views]
        elif not mono.has_emitters:
            rads = [np.zeros(self.intrinsics.shape, np.float32)] * 2
        else:
            rads = [self._render(mono, i, self.spp, seeds[i])[..., 0] for i in range(2)]
        left, right = ((rad if dot is None else rad + dot).astype(np.float32) for rad, dot in zip(rads, dots,
                                                                                                 strict=True))
        return left, right

    def _trace_pair(self, tracers: Sequence[Any], views: Sequence[np.ndarray], n: int,
                    rays: ProjectorPassConfig) -> list[list[np.ndarray]]:
        """``[view][tracer]`` images of the deterministic passes (``trace_views``): both views in one batch up
        to ``_PAIRED_TRACE_MAX_RAYS`` camera rays per view, one view at a time above (the same bits)."""
        if self.intrinsics.width * self.intrinsics.height * n * n <= _PAIRED_TRACE_MAX_RAYS:
            return trace_views(tracers, self.intrinsics, views, n, rays)
        return [trace_views(tracers, self.intrinsics, [view], n, rays)[0] for view in views]

    @staticmethod
    def _occluders(mono: _Loaded) -> Any:
        """The loaded IR scene's ``split_occluders``, split on first use (``_Loaded.occluders`` keeps False
        where the scene cannot be split); None: shadow rays trace the whole scene."""
        if mono.occluders is None:
            mono.occluders = split_occluders(mono.scene) or False
        return mono.occluders or None

    def _pattern(self) -> tuple[np.ndarray, float]:
        if self._pattern_cache is None:
            self._pattern_cache = pattern_for(self.config.pattern_config())
        return self._pattern_cache

    def _mono_at(self, T: np.ndarray) -> _Loaded:
        """The IR scene, loaded, its variant active, sensors (and path-traced projector) placed at pose T."""
        s = self.config.sensor
        self._load("mono")
        _use_variant("mono")  # the exact pass builds rays with the active variant's types
        mono = self._loaded["mono"]
        poses = {"d435_left": T, "d435_right": T @ _translate((s.baseline_m, 0.0, 0.0))}
        if mono.projector_key is not None:
            poses[mono.projector_key] = T @ _translate(s.projector_offset_m)
        self._place(mono, poses)
        return mono

    def _radiance_is_deterministic(self, mono: _Loaded) -> bool:
        """The IR radiance does not depend on the seeds: no path-traced light (analytic dots, and the
        analytic lamp pass or no emitters); only the sensor noise then differs between renders."""
        cfg = self.config
        dots_fixed = self._analytic_projector() or not (cfg.projector.enabled and cfg.projector.power > 0)
        return dots_fixed and (cfg.ambient_mode == "analytic" or not mono.has_emitters)

    def _measure(self, mono: _Loaded, T: np.ndarray, seeds: Sequence[int],
                 radiance: tuple[np.ndarray, np.ndarray] | None = None) -> _Measurement:
        """Radiance -> IR pair -> match -> depth_m at pose T (``mono`` placed there by ``_mono_at``).

        ``seeds``: the left and right path-tracer seeds and the sensor-noise seed; ``radiance``: the pair's
        radiance when already rendered (deterministic passes), else rendered here.
        """
        from glaresim.stereo import depth_m_to_mm, disparity_to_depth_m, match

        cfg, s = self.config, self.config.sensor
        rad_left, rad_right = radiance if radiance is not None else self._ir_radiance(mono, T, list(seeds))
        psf_px = 0.0 if cfg.psf_in_film else math.radians(cfg.ir.psf_sigma_deg) * self.intrinsics.fx_px
        # the AE meters the left view without Monte Carlo fireflies (IRSensorConfig.ae_despeckle)
        metered = blur(despeckle(rad_left), psf_px) if cfg.ir.ae_despeckle else None
        if psf_px > 0:
            rad_left, rad_right = blur(rad_left, psf_px), blur(rad_right, psf_px)
        rng = np.random.default_rng(seeds[2])
        exposure = exposure_e_per_radiance(rad_left if metered is None else metered, cfg.ir)
        if cfg.ir.rectify_offsets_px is None:
            ir_left = digitize(rad_left, exposure, rng, cfg.ir)
            ir_right = digitize(rad_right, exposure, rng, cfg.ir)
        else:
            off = cfg.ir.rectify_offsets_px
            ir_left = digitize_rectified(rad_left, exposure, rng, cfg.ir, off[:2])
            ir_right = digitize_rectified(rad_right, exposure, rng, cfg.ir, off[2:])
        result = match(ir_left, ir_right, self.preset, num_disparities=cfg.num_disparities,
                       cost_rounding=cfg.cost_rounding, census_bit=cfg.census_bit)
        depth = disparity_to_depth_m(result.disparity_px, self.intrinsics.fx_px, s.baseline_m, s.depth_min_m,
                                     s.depth_max_m)
        depth_m = (depth_m_to_mm(depth).astype(np.float32) * np.float32(s.depth_units_m)).astype(np.float32)
        return _Measurement(depth_m, ir_left, ir_right, exposure, result)

    def temporal_reference(self, pose: np.ndarray | None = None, renders: int = 5, seed: int = 0,
                           frame_index: int = 0) -> np.ndarray:
        """The temporally filtered reference depth at ``pose`` (paper Fig. 2a): the per-pixel median of
        ``renders`` measurements (IR render + match, no RGB, no exact pass), each with its own path-tracer
        and sensor-noise seeds from (seed, frame_index, k), none of them the seeds of ``frame(pose, seed,
        frame_index)``. What stays put over the renders (a mirror's virtual image) stays in it.

        Returns:
            (H, W) float32 metres, 0 where fewer than half the renders gave a valid depth
            (``glaresim.labels.temporal_median_reference``).
        """
        T = self._checked_pose(pose, renders, "temporal_reference", "reference_renders")
        return self._temporal_reference(T, renders, seed, frame_index)

    def _temporal_reference(self, T: np.ndarray, renders: int, seed: int, frame_index: int,
                            radiance: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """``temporal_reference`` at a checked pose; ``radiance``: the pair's radiance at T when the caller
        already rendered it (used only where it does not depend on the seeds)."""
        return temporal_median_reference(self._measurements(T, renders, seed, frame_index, radiance),
                                         config=self.config.labels)

    def measurements(self, pose: np.ndarray | None = None, renders: int = 5, seed: int = 0,
                     frame_index: int = 0) -> np.ndarray:
        """``renders`` independent depth measurements of one pose: the ones ``temporal_reference`` takes the
        median of (IR render + match, each with its own path-tracer and sensor-noise seeds from (seed,
        frame_index, k), none of them the seeds of ``frame(pose, seed, frame_index)``).

        What differs between them is what differs between two captures of a static scene by a still camera
        (with the deterministic lamp and projector passes of revision 3, the sensor noise alone), so a pixel's
        share of unreliable measurements estimates how predictable its label is (benchmarks/drm_ceiling.py).

        Returns:
            (renders, H, W) float32 metres, 0 = invalid.
        """
        T = self._checked_pose(pose, renders, "measurements", "renders")
        return self._measurements(T, renders, seed, frame_index)

    def _checked_pose(self, pose: np.ndarray | None, renders: Any, caller: str, key: str) -> np.ndarray:
        """The checked pose (default: the scene's first) of a call that takes ``renders`` measurements;
        ConfigError (naming ``caller`` and ``key``) unless renders is an int >= 1."""
        if isinstance(renders, bool) or not isinstance(renders, (int, np.integer)) or renders < 1:
            raise ConfigError(f"{caller} needs renders >= 1, got {renders!r}", key=key)
        return check_pose(self.default_pose() if pose is None else pose, "pose")

    def _measurements(self, T: np.ndarray, renders: int, seed: int, frame_index: int,
                      radiance: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        mono = self._mono_at(T)
        if not self._radiance_is_deterministic(mono):
            radiance = None
        elif radiance is None:
            # deterministic passes: one render, independent sensor noise per measurement (same bytes as
            # re-rendering)
            radiance = self._ir_radiance(mono, T, [0, 0])
        return np.stack([self._measure(mono, T, _reference_seeds(seed, frame_index, k), radiance).depth_m
                         for k in range(renders)])

    # -- one frame ------------------------------------------------------------------------------------------
    def default_pose(self) -> np.ndarray:
        """The scene's first trajectory pose; ConfigError when the scene has none."""
        if not self.source.trajectory:
            raise ConfigError(f"scene {self.source.name!r} has no trajectory: pass a pose "
                              "(4x4 T_world_from_camera of the left-IR optical frame)", key="pose")
        return np.asarray(self.source.trajectory[0], dtype=np.float64)

    def frame(self, pose: np.ndarray | None = None, seed: int = 0, frame_index: int = 0,
              timestamp_s: float | None = None, rgb: bool | None = None) -> Frame:
        """Emulate one D435 frame at ``pose`` (default: the scene's first pose).

        Args:
            pose: (4, 4) T_world_from_camera of the left-IR (depth) optical frame.
            seed: seeds the render samplers and the sensor noise (same seed, same bytes).
            frame_index: recorded in ``meta`` and mixed into the seeds.
            rgb: render the RGB camera (None: ``config.render_rgb``). Each render has its own seed, so
                depth, IR and labels are the same bytes either way; only ``Frame.rgb`` differs (None).

        With ``config.reference_renders`` > 0 the frame also carries the temporal reference in
        ``extras['depth_ref_temporal_m']`` (``temporal_reference``) and its render count in
        ``meta['temporal_reference_renders']``.
        """
        from glaresim.render.gt import cast_ground_truth, shape_ids

        cfg, s = self.config, self.config.sensor
        T = check_pose(self.default_pose() if pose is None else pose, "pose")
        seeds = _seeds(seed, frame_index, 4)

        rgb_scene = self._load("rgb")[1] if (cfg.render_rgb if rgb is None else rgb) else None
        mono = self._mono_at(T)
        radiance = self._ir_radiance(mono, T, seeds[:3])
        depth_m, ir_left, ir_right, exposure, result = self._measure(mono, T, seeds[:3], radiance)
        gt = cast_ground_truth(mono.scene, self.intrinsics, T)
        ids = shape_ids(mono.scene)

        rgb_srgb8 = None
        if rgb_scene is not None:
            self._place(rgb_scene, {"d435_rgb": T @ _translate(s.rgb_offset_m)})
            rgb_linear = self._render(rgb_scene, 0, self.rgb_spp, seeds[3])
            rgb_srgb8 = _align_rgb(_to_srgb8(rgb_linear), self.rgb_intrinsics, self.intrinsics, gt.depth_m,
                                   np.asarray(s.rgb_offset_m, dtype=np.float64))

        labels = compute_labels(depth_m, gt.depth_m, cfg.labels)

        lut = np.array([self.source.material_classes.get(i, 1) for i in ids] + [0], dtype=np.int32)
        material_id = lut[gt.shape_index]  # shape_index -1 (miss) picks the trailing 0
        shift = cfg.ir.bits - cfg.ir_output_bits
        out_dtype = np.uint8 if cfg.ir_output_bits == 8 else np.uint16
        meta = {
            "scene": self.source.name, "seed": int(seed), "frame_index": int(frame_index),
            "glare_level": self.source.glare_level, "source": "glaresim.emulate", "preset": str(cfg.preset),
            "spp": self.spp, "ir_exposure_e_per_radiance": exposure, "shape_ids": ids,
            "rgb_intrinsics": [self.rgb_intrinsics.fx_px, self.rgb_intrinsics.fy_px, self.rgb_intrinsics.cx_px,
                               self.rgb_intrinsics.cy_px],
        }
        extras = {"normals_cam": gt.normals_cam, "material_id": material_id,
                  "disparity_px": result.disparity_px.astype(np.float32), "reject_reason": result.reject_reason}
        if cfg.reference_renders > 0:
            extras[TEMPORAL_REFERENCE_KEY] = self._temporal_reference(T, cfg.reference_renders, seed, frame_index,
                                                                      radiance)
            meta["temporal_reference_renders"] = int(cfg.reference_renders)
        if timestamp_s is None:
            timestamp_s = (float(self.source.timestamps_s[frame_index])
                           if frame_index < len(self.source.timestamps_s) else frame_index / s.fps)
        return Frame(
            depth_m=depth_m, intrinsics=self.intrinsics, T_world_from_camera=T, timestamp_s=timestamp_s,
            rgb=rgb_srgb8, ir_left=(ir_left >> shift).astype(out_dtype), ir_right=(ir_right >> shift).astype(out_dtype),
            depth_gt_m=gt.depth_m, labels=labels, extras=extras, meta=meta,
        )


def _to_srgb8(linear: np.ndarray) -> np.ndarray:
    """(H, W, 3) linear RGB -> uint8 sRGB (clipped)."""
    x = np.clip(linear[..., :3], 0.0, 1.0)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return np.rint(srgb * 255.0).astype(np.uint8)


def _align_rgb(rgb: np.ndarray, rgb_intr: Intrinsics, depth_intr: Intrinsics, depth_m: np.ndarray,
               rgb_offset_m: np.ndarray, far_m: float = 100.0) -> np.ndarray:
    """Colour of each depth pixel: back-project with the exact depth, project into the RGB camera.

    The RGB camera's axes are parallel to the left IR's and its centre sits at ``rgb_offset_m`` (left-IR
    frame); pixels outside the RGB field read 0 (black), as in librealsense's colour-to-depth alignment.
    """
    import cv2

    z = np.where(depth_m > 0, depth_m, far_m).astype(np.float32)
    pts = depth_intr.backproject_image(z) - rgb_offset_m.astype(np.float32)
    u = rgb_intr.fx_px * pts[..., 0] / pts[..., 2] + rgb_intr.cx_px
    v = rgb_intr.fy_px * pts[..., 1] / pts[..., 2] + rgb_intr.cy_px
    return cv2.remap(rgb, u.astype(np.float32), v.astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def emulate(scene: Any, pose: np.ndarray | None = None, config: EmulatorConfig | None = None,
            seed: int = 0) -> Frame:
    """One emulated D435 frame (see the module docstring); for many frames reuse an :class:`Emulator`.

    Args:
        scene: a Mitsuba scene dict (shapes + emitters, world frame), a Scene, a shipped scene name or a spec
            path, or ``'builtin:<name>'``.
        pose: (4, 4) T_world_from_camera of the left-IR optical frame; default: the scene's first pose.
        config: emulator settings (default ``EmulatorConfig()``).
        seed: render and noise seed (and the scene builder's seed for names/spec paths).
    """
    return Emulator(scene, config, scene_seed=seed).frame(pose, seed=seed)


def with_resolution(config: EmulatorConfig, width: int, height: int) -> EmulatorConfig:
    """``config`` at another image size (same fields of view)."""
    return replace(config, sensor=replace(config.sensor, width=width, height=height))


def revision4_config(config: EmulatorConfig | None = None) -> EmulatorConfig:
    """``config`` (default ``EmulatorConfig()``) with revision 4's emulator: glossy continuations of the
    projector and lamp passes with 4 lobe samples rotated per pixel (``ProjectorPassConfig`` glossy_samples
    4, lobe_key 'pixel'), and the RGB camera, where ``rgb_width`` is None, rendered at the depth's width up
    to 424 and, where ``rgb_max_depth`` is None, with ``max_depth`` (5). Revision 5 changed only these
    (docs/emulator-revisions.md)."""
    base = config if config is not None else EmulatorConfig()

    def rays4(rays: ProjectorPassConfig) -> ProjectorPassConfig:
        return replace(rays, glossy_samples=4, lobe_key="pixel")

    return replace(base, rgb_width=base.rgb_width or min(base.sensor.width, 424),
                   rgb_max_depth=base.rgb_max_depth or base.max_depth,
                   projector=replace(base.projector, sampling=rays4(base.projector.sampling)),
                   lamp_pass=replace(base.lamp_pass, rays=rays4(base.lamp_pass.rays)))


def revision3_config(config: EmulatorConfig | None = None) -> EmulatorConfig:
    """``config`` (default ``EmulatorConfig()``) with revision 3's emulator: the lamp pass with 2 x 2 points
    per emitter and, where ``rgb_width`` is None, the RGB rendered at the depth's width (and with
    ``max_depth``, as revision 4). Revision 4 changed only the first two (for speed;
    docs/emulator-revisions.md); DRM-Net v3/v3.1 was trained on revision 3."""
    base = config if config is not None else EmulatorConfig()
    return revision4_config(replace(base, lamp_pass=replace(base.lamp_pass, samples=2),
                                    rgb_width=base.rgb_width or base.sensor.width))


def revision2_config(config: EmulatorConfig | None = None) -> EmulatorConfig:
    """``config`` (default ``EmulatorConfig()``) with revision 2's emulator, for comparisons and old datasets.

    Revision 2 had an 850 nm-only IR imager (``IRSensorConfig.visible_response`` 0) whose lamps were path
    traced (``ambient_mode='path'``) and metered at the 99.5th percentile, matcher costs rounded to nearest,
    census bits "neighbour brighter than the centre", both views digitised on the rectified grid, and the
    sensor's 5000-dot pattern. Frames it makes are not the current revision's: jobs still hash
    ``EMULATOR_REVISION``, so keep them out of newer datasets (docs/emulator-revisions.md has every
    revision's figures).
    """
    base = revision3_config(config)
    return replace(base, ambient_mode="path", projector=replace(base.projector, pattern=None),
                   ir=replace(base.ir, visible_response=0.0, ae_metering="percentile",
                              ae_mean_setpoint=AE_SETPOINT_REVISION2, rectify_offsets_px=None),
                   cost_rounding="nearest", census_bit="brighter")
