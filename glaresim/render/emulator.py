"""The D435 emulator: scene + pose -> the Frame a RealSense D435 would give (paper Sec. IV-C physics).

One frame is made the way the camera makes it; each step has a module of its own:
1. The left and right IR views' radiance (``glaresim.render.light_sources``): the projector's dots from the
   deterministic pass (``glaresim.render.projector_pass``: fixed sub-pixel rays, Mitsuba's ray tracer and
   BSDFs, the pattern looked up exactly, mirror and glass paths followed; ``ProjectorConfig.mode='path'`` puts
   Mitsuba's ``projector`` emitter in the path tracer instead), plus the scene's own emitters (lamps, windows,
   ambient IR) seen by all-pass imagers (visible + 850 nm) through the deterministic lamp pass
   (``glaresim.render.lamp_pass``; ``ambient_mode='path'`` path traces them with Mitsuba at ``spp``).
2. The IR pair (``glaresim.render.ir_pair``): the imagers turn radiance into 10-bit counts (auto-exposure on
   the left view's mean, shot and read noise, saturation), each view digitised on its own raw grid and
   resampled onto the rectified one as the D4 rectifies (``glaresim.render.ir_sensor``); the D4 matcher
   (``glaresim.stereo.match``) computes disparity from that pair; depth = fx B / d, rounded to the camera's
   millimetres. Holes and spikes come only from the rendering and the matching.
3. The exact pass (``glaresim.render.gt``) gives z-depth D*, normals, shape ids and material classes; the
   labels (paper eqs. 2-3) compare the measured depth with it.
4. The colour camera (``glaresim.render.colour_camera``: its own intrinsics, ``rgb_offset_m`` beside the left
   IR) is rendered with the 'rgb' variant and aligned to the depth pixels through the exact depth.
5. Optionally (``reference_renders`` > 0) the temporally filtered reference of paper Fig. 2a: the per-pixel
   median of N more measurements of the pose (steps 1-2) with their own seeds (``Emulator.temporal_reference``).

The settings and the older revisions are in ``glaresim.render.emulator_config`` (re-exported here, the
classes' public home); the Mitsuba scenes in ``glaresim.render.mitsuba_scene``; what a scene argument may be
in ``glaresim.render.scene_source``.

Frames: left-IR optical frame (x right, y down, z forward); the world frame is x forward, y left, z up.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from glaresim.errors import ConfigError
from glaresim.frame import Frame, Intrinsics, check_pose
from glaresim.labels import TEMPORAL_REFERENCE_KEY, compute_labels, temporal_median_reference
from glaresim.render.colour_camera import colour_image, rgb_intrinsics
from glaresim.render.emulator_config import (
    CURRENT_REVISION,
    DEFAULT_RGB_MAX_DEPTH,
    DEFAULT_RGB_SPP,
    DEFAULT_RGB_WIDTH,
    REVISION_OVERRIDES,
    EmulatorConfig,
    ProjectorConfig,
    auto_spp,
    revision_config,
    with_projector,
    with_resolution,
)
from glaresim.render.ir_pair import Measurement, frame_seeds, measure, output_counts, reference_seeds
from glaresim.render.ir_sensor import AE_SETPOINT_12BIT, RECTIFY_OFFSETS_PX
from glaresim.render.lamp_pass import split_occluders
from glaresim.render.light_sources import dot_mode, ir_radiance, radiance_is_deterministic
from glaresim.render.mitsuba_scene import (
    LoadedScene,
    is_vectorised,
    load_scene,
    mitsuba_module,
    place,
    render_sensor,
    sensor_dict,
    translate,
    use_variant,
)
from glaresim.render.pattern import pattern_for
from glaresim.render.scene_dict import mitsuba_to_world
from glaresim.render.scene_source import SceneSource, resolve_scene

__all__ = [
    "AE_SETPOINT_12BIT",
    "CURRENT_REVISION",
    "DEFAULT_RGB_MAX_DEPTH",
    "DEFAULT_RGB_SPP",
    "DEFAULT_RGB_WIDTH",
    "RECTIFY_OFFSETS_PX",
    "REVISION_OVERRIDES",
    "Emulator",
    "EmulatorConfig",
    "ProjectorConfig",
    "SceneSource",
    "auto_spp",
    "emulate",
    "resolve_scene",
    "revision_config",
    "with_projector",
    "with_resolution",
]

# the names benchmarks/bench_lamp_pass.py imports here, so its --check runs against older trees too
_translate = translate
_use_variant = use_variant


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
        self.rgb_intrinsics = rgb_intrinsics(s, self.config.rgb_width)
        self.spp = self.config.spp or auto_spp(s.width, s.height)
        camera = self.config.rgb_camera
        self.rgb_spp = self.config.rgb_spp or (camera.spp if camera is not None else DEFAULT_RGB_SPP)
        self.rgb_max_depth = self.config.rgb_max_depth or (camera.max_depth if camera is not None
                                                           else DEFAULT_RGB_MAX_DEPTH)
        self.rgb_rr_depth = camera.rr_depth if camera is not None else None
        from glaresim.stereo import get_preset

        self.preset = get_preset(self.config.preset)
        self._loaded: dict[str, LoadedScene] = {}
        self._pattern_cache: tuple[np.ndarray, float] | None = None

    # -- Mitsuba scenes -------------------------------------------------------------------------------------
    def _load(self, mode: str) -> tuple[Any, LoadedScene]:
        """``(mi, the loaded scene)`` of a mode ('mono': the IR views, 'rgb': the colour camera), loaded once
        with the emulator's sensors, its path-traced projector (dots not from the analytic pass) and ambient
        light."""
        loaded = self._loaded.get(mode)
        if loaded is not None:
            return mitsuba_module(mode), loaded
        mi = use_variant(mode)
        cfg, s = self.config, self.config.sensor
        emitters: dict[str, dict[str, Any]] = {}
        if mode == "mono":
            psf = math.radians(cfg.ir.psf_sigma_deg) * self.intrinsics.fx_px if cfg.psf_in_film else 0.0
            sensors = {"d435_left": sensor_dict(mi, self.intrinsics, self.spp, "luminance", (0.0, 0.0, 0.0), psf),
                       "d435_right": sensor_dict(mi, self.intrinsics, self.spp, "luminance", (s.baseline_m, 0.0, 0.0),
                                                 psf)}
            if dot_mode(self) == "path":
                pattern, hfov = pattern_for(cfg.pattern_config())
                emitters["d435_projector"] = {
                    "type": "projector", "fov": hfov, "scale": cfg.projector.power,
                    "irradiance": {"type": "bitmap", "bitmap": mi.Bitmap(pattern), "raw": True,
                                   "filter_type": "bilinear", "wrap_mode": "clamp"},
                    "to_world": mi.ScalarTransform4f(mitsuba_to_world(np.eye(4))),
                }
            # the analytic lamp pass adds the uniform IR environment itself (deterministic, see lamp_pass)
            ambient = cfg.ambient_ir_radiance if cfg.ambient_mode == "path" else 0.0
        else:
            sensors = {"d435_rgb": sensor_dict(mi, self.rgb_intrinsics, self.rgb_spp, "rgb", s.rgb_offset_m)}
            ambient = cfg.rgb_ambient_radiance
        if ambient > 0:
            emitters["d435_ambient"] = {"type": "constant", "radiance": {"type": "rgb", "value": [ambient] * 3}}
        source = self.source.ir_dict if mode == "mono" else self.source.rgb_dict
        loaded = load_scene(mi, mode, source, self.source.name, cfg.max_depth if mode == "mono" else self.rgb_max_depth,
                            sensors, emitters, rr_depth=None if mode == "mono" else self.rgb_rr_depth,
                            solid_glass=cfg.ir_solid_glass if mode == "mono" else "refract")
        self._loaded[mode] = loaded
        return mi, loaded

    def _place(self, loaded: LoadedScene, poses: Mapping[str, np.ndarray]) -> None:
        place(loaded, poses)

    def _render(self, loaded: LoadedScene, sensor_index: int, spp: int, seed: int) -> np.ndarray:
        """(H, W, C) float32 image of one sensor (``glaresim.render.mitsuba_scene.render_sensor``): every path
        traced image goes through here (``benchmarks/bench_emulate.py`` times it)."""
        return render_sensor(loaded, sensor_index, spp, seed)

    @staticmethod
    def _vectorised() -> bool:
        """The IR scene's Mitsuba variant is a vectorised one (llvm/cuda), as the deterministic passes need."""
        return is_vectorised("mono")

    def _ir_radiance(self, mono: LoadedScene, T: np.ndarray, seeds: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """(H, W) float32 radiance of the left and right IR views at T (``glaresim.render.light_sources``)."""
        return ir_radiance(self, mono, T, seeds)

    @staticmethod
    def _occluders(mono: LoadedScene) -> Any:
        """The loaded IR scene's ``split_occluders``, split on first use (``LoadedScene.occluders`` keeps False
        where the scene cannot be split); None: shadow rays trace the whole scene."""
        if mono.occluders is None:
            mono.occluders = split_occluders(mono.scene) or False
        return mono.occluders or None

    def _pattern(self) -> tuple[np.ndarray, float]:
        if self._pattern_cache is None:
            self._pattern_cache = pattern_for(self.config.pattern_config())
        return self._pattern_cache

    def _mono_at(self, T: np.ndarray) -> LoadedScene:
        """The IR scene, loaded, its variant active, sensors (and path-traced projector) placed at pose T."""
        s = self.config.sensor
        _, mono = self._load("mono")
        use_variant("mono")  # the exact pass builds rays with the active variant's types
        poses = {"d435_left": T, "d435_right": T @ translate((s.baseline_m, 0.0, 0.0))}
        if mono.projector_key is not None:
            poses[mono.projector_key] = T @ translate(s.projector_offset_m)
        self._place(mono, poses)
        return mono

    def _measure(self, mono: LoadedScene, T: np.ndarray, seeds: Sequence[int],
                 radiance: tuple[np.ndarray, np.ndarray] | None = None) -> Measurement:
        """Radiance -> IR pair -> match -> depth_m at pose T (``mono`` placed there by ``_mono_at``;
        ``glaresim.render.ir_pair.measure``).

        ``seeds``: the left and right path-tracer seeds and the sensor-noise seed; ``radiance``: the pair's
        radiance when already rendered (deterministic passes), else rendered here.
        """
        rad_left, rad_right = radiance if radiance is not None else self._ir_radiance(mono, T, list(seeds))
        return measure(self.config, self.intrinsics, self.preset, rad_left, rad_right, seeds[2])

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
        if not radiance_is_deterministic(self, mono):
            radiance = None
        elif radiance is None:
            # deterministic passes: one render, independent sensor noise per measurement (same bytes as
            # re-rendering)
            radiance = self._ir_radiance(mono, T, [0, 0])
        return np.stack([self._measure(mono, T, reference_seeds(seed, frame_index, k), radiance).depth_m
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
        from glaresim.render.gt import cast_ground_truth, material_ids, shape_ids

        cfg, s = self.config, self.config.sensor
        T = check_pose(self.default_pose() if pose is None else pose, "pose")
        seeds = frame_seeds(seed, frame_index, 4)

        rgb_scene = self._load("rgb")[1] if (cfg.render_rgb if rgb is None else rgb) else None
        mono = self._mono_at(T)
        radiance = self._ir_radiance(mono, T, seeds[:3])
        depth_m, ir_left, ir_right, exposure, result = self._measure(mono, T, seeds[:3], radiance)
        gt = cast_ground_truth(mono.scene, self.intrinsics, T)
        ids = shape_ids(mono.scene)
        rgb_srgb8 = None if rgb_scene is None else colour_image(self, rgb_scene, T, seeds[3], gt.depth_m)
        labels = compute_labels(depth_m, gt.depth_m, cfg.labels)

        meta = {
            "scene": self.source.name, "seed": int(seed), "frame_index": int(frame_index),
            "glare_level": self.source.glare_level, "source": "glaresim.emulate", "preset": str(cfg.preset),
            "spp": self.spp, "ir_exposure_e_per_radiance": exposure, "shape_ids": ids,
            "rgb_intrinsics": [self.rgb_intrinsics.fx_px, self.rgb_intrinsics.fy_px, self.rgb_intrinsics.cx_px,
                               self.rgb_intrinsics.cy_px],
        }
        extras = {"normals_cam": gt.normals_cam,
                  "material_id": material_ids(gt.shape_index, ids, self.source.material_classes),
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
            rgb=rgb_srgb8, ir_left=output_counts(ir_left, cfg), ir_right=output_counts(ir_right, cfg),
            depth_gt_m=gt.depth_m, labels=labels, extras=extras, meta=meta,
        )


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
