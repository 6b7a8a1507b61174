"""The README's first job, end to end on a shipped scene: emulate a D435 driving into the L2 corridor,
estimate reliability with the shipped DRM-Net, and build costmaps with naive fusion and with DRM+RGF.

Every step is the project's real one: ``glaresim.scene`` builds ``corridor_L2`` (seed 0), the emulator
renders the IR pair and matches it, ``glaresim.drm.Reliability`` gives R, ``glaresim.costmap`` fuses the
frames, and FOR/FSR with obstacle recall (OR) beside them are measured against the scene's geometry-based
ground truth.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from glaresim.config import CostmapConfig
from glaresim.frame import Frame, robot_camera_pose
from glaresim.jsonutil import finite_or_none as _finite  # JSON has no NaN: figures with nothing to divide by are null

__all__ = ["DemoResult", "robot_camera_pose", "run_demo"]

DEMO_SCENE = "corridor_L2"
DEMO_SEED = 0


def _occupied_on(gt, spec) -> np.ndarray | None:
    """The ground truth's occupancy on the map's window ``spec``, or None without ground truth on its lattice."""
    from glaresim.grid import take_window

    if gt is None or not np.isclose(gt.grid.resolution_m, spec.resolution_m):
        return None
    di, dj = gt.grid.offset_to(spec)
    return take_window(np.asarray(gt.occupied, bool), di, dj, spec.shape, fill=False)


def _mean(values: list[float]) -> float | None:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else None


@dataclass(frozen=True)
class DemoResult:
    """What the demo computed and where it wrote it."""

    frames: list[Frame]
    summary: dict
    out_dir: Path


def run_demo(out_dir: Path, width: int = 424, height: int = 240, frames: int = 8, stride: int = 6,
             spp: int | None = None, model: str | Path | None = None, map_backend: str = "grid",
             glass: Callable | None = None) -> DemoResult:
    """Emulate ``frames`` frames along corridor_L2's trajectory (every ``stride``-th pose), fuse them into the
    map backend ``map_backend`` (``CostmapConfig.backend``: 'grid' or 'tsdf'; ``summary['map']`` says which).
    With a glass source ``glass`` (a callable Frame -> ``glaresim.costmap.GlassEstimate``: the oracle
    ``glass_from_ground_truth`` or a ``glaresim.drm.glass.GlassHead``) and DRM weights, 'drm-glass' runs too
    (``costmap_drm-glass.png``); ``summary['glass']`` says which source, or why it was skipped.

    Writes ``side_by_side.png`` (IR | measured depth | exact depth | error of the last frame),
    ``costmap_naive.png``, ``costmap_drm.png`` (when DRM weights exist; each the final map with the ground
    truth's obstacle cells it does not mark, the camera's path and the robot's footprint, a legend and a 1 m
    scale bar: ``glaresim.costmap.output.run_picture``), ``scene.png`` (top view with the ground truth) and
    ``summary.json``.
    """
    import cv2

    from glaresim.costmap import BACKENDS, METHODS, fuse_frames
    from glaresim.costmap.output import run_picture
    from glaresim.errors import ConfigError, ModelError
    from glaresim.metrics import hole_rate, rmse_m, spike_rate
    from glaresim.render.emulator import Emulator, EmulatorConfig, with_resolution
    from glaresim.render.outputs import side_by_side
    from glaresim.scene import build, load_spec
    from glaresim.sources import scene_ground_truth

    if map_backend not in BACKENDS:  # before any rendering
        msg = f"unknown map backend {map_backend!r}; choose one of {', '.join(BACKENDS)}"
        raise ConfigError(msg, key="map")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    scene = build(load_spec(DEMO_SCENE), DEMO_SEED)
    config = with_resolution(EmulatorConfig(), width, height)
    if spp is not None:
        config = replace(config, spp=spp)
    emulator = Emulator(scene, config, scene_seed=DEMO_SEED)
    poses = [k * stride for k in range(frames)]
    seq = [emulator.frame(scene.trajectory[i], seed=DEMO_SEED, frame_index=i, timestamp_s=scene.timestamps_s[i])
           for i in poses]
    render_s = time.perf_counter() - t0

    cmap = CostmapConfig(backend=map_backend)
    gt = scene_ground_truth(seq, cmap)
    summary: dict = {
        "scene": DEMO_SCENE, "seed": DEMO_SEED, "glare_level": scene.glare_level, "width": width,
        "height": height, "frames": frames, "trajectory_poses": poses, "map": map_backend,
        "render_seconds": round(render_s, 2),
        "emulator": {k: seq[0].meta[k] for k in ("variant", "spp", "preset") if k in seq[0].meta},
        # Raw sensor figures of the emulated depth against the exact depth (paper Sec. IV metrics).
        "hole_rate": _mean([hole_rate(f.depth_m) for f in seq]),
        "spike_rate": _mean([spike_rate(f.depth_m, f.depth_gt_m) for f in seq]),
        "rmse_m": _mean([rmse_m(f.depth_m, f.depth_gt_m) for f in seq]),
        "methods": {},
    }
    try:
        from glaresim.drm import Reliability

        reliability = Reliability(model)
    except ModelError as err:
        reliability = None
        summary["drm"] = f"skipped: {err}"
    methods = ["naive", "gating"] + (["drm"] if reliability is not None else [])
    if glass is None:
        summary["glass"] = "skipped: no glass source (--glass gt|PATH, or models/glass.safetensors)"
    else:
        summary["glass"] = getattr(glass, "__name__", type(glass).__name__)
        if reliability is not None:
            methods += [m for m, cls in METHODS.items() if cls.needs_glass]
    path_xy_m = np.array([f.T_world_from_camera[:2, 3] for f in seq], float)
    for method in methods:
        # reliability and glass: used by the methods that need them
        result = fuse_frames(seq, method, cmap, reliability=reliability, gt=gt, glass=glass)
        last = result.rows[-1]
        summary["methods"][method] = {"FOR": _finite(last.get("for")), "FSR": _finite(last.get("fsr")),
                                      "OR": _finite(last.get("or")), "OR_glass": _finite(last.get("or_glass")),
                                      "OR_other": _finite(last.get("or_other")),
                                      "lethal_cells": int((result.costs == 254).sum()),
                                      "visible_obstacle_cells": last.get("gt_visible_cells")}
        picture = run_picture(result.costs, result.spec, 2, occupied=_occupied_on(gt, result.spec),
                              path_xy_m=path_xy_m, robot_radius_m=cmap.inscribed_radius_m)
        cv2.imwrite(str(out_dir / f"costmap_{method}.png"), picture)
    cv2.imwrite(str(out_dir / "side_by_side.png"), side_by_side(seq[-1]))
    try:
        from glaresim.scene.topdown import render_topdown

        render_topdown(scene, out_dir / "scene.png")
    except ImportError:  # matplotlib is a dependency; keep the demo going without the picture if it breaks
        pass
    summary["seconds"] = round(time.perf_counter() - t0, 2)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return DemoResult(seq, summary, out_dir)
