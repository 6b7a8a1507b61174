"""Runtime stage (Table VII analog): DRM latency, costmap update, total, FPS and overhead on this CPU.

One emulated frame of the held-out L2 corridor at ``runtime_width`` x ``runtime_height`` (848x480 by
default, the paper's resolution) is rendered once; then, each timed ``runtime_repeats`` times after one
warm-up and reported as the median:

- DRM latency: ``glaresim.drm.Reliability`` on the frame (320x240 network input, output upsampled to the
  frame), with the configured weights; when none are shipped yet, an untrained DRM-Net of the paper's
  architecture (latency does not depend on weight values; the table says which);
- costmap update: one ``Fuser.step`` + ``costs()`` (projection, ray clearing, eq. (1), hysteresis,
  inflation) with the costmap's default 2-pixel stride on the frame's exact rendered depth (every pixel
  valid, so the emulator's holes do not flatter the figure); baseline = naive fusion, ours = RGF (R = 1:
  every point weighted and tested against the gate);
- total = DRM + costmap update; FPS = 1000 / total; overhead = (total - baseline) / baseline.

The paper's baseline is nvblox TSDF fusion on a Jetson Orin Nano; ours is this package's naive costmap on
this machine's CPU, so only the ratios are comparable.
"""

from __future__ import annotations

import dataclasses
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from pipeline.config import ReproConfig
from pipeline.stages import cached_json, content_hash

__all__ = ["measure_runtime", "runtime_stage"]


def _median_ms(fn: Callable[[], object], repeats: int) -> float:
    fn()  # warm-up (numba / torch first-call costs)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(times))


def measure_runtime(config: ReproConfig, model_path: str | None) -> dict:
    """The Table VII figures (see the module docstring), in ms / FPS / fraction."""
    from glaresim.costmap import Fuser
    from glaresim.drm import DRMNet, Reliability
    from glaresim.errors import ModelError
    from glaresim.jobs import frame_seed
    from glaresim.render.emulator import Emulator
    from glaresim.scene import build, load_spec
    from pipeline.render import emulator_settings

    seed = config.seed_base
    scene = build(load_spec("corridor_L2" if "L2" in config.levels else config.spec_of(config.levels[-1])), seed)
    emulator = Emulator(scene, emulator_settings(config, config.runtime_width, config.runtime_height,
                                                 config.runtime_spp), scene_seed=seed)
    k = len(scene.trajectory) // 3
    frame = emulator.frame(scene.trajectory[k], seed=frame_seed(seed, k), frame_index=0)
    try:
        drm = Reliability(model_path)
        weights = f"DRM-Net weights {model_path or 'models/drm.safetensors (shipped)'}"
    except ModelError as err:
        drm = Reliability(model=DRMNet())
        weights = f"untrained DRM-Net of the paper's architecture (no weights: {err.msg})"
    drm_ms = _median_ms(lambda: drm(frame), config.runtime_repeats)

    # The projection's cost grows with the valid pixels; time it on the exact rendered depth (all pixels
    # valid: the upper bound a clean frame costs), as the emulated frame's holes would flatter it.
    dense = dataclasses.replace(frame, depth_m=np.asarray(frame.depth_gt_m, dtype=np.float32))
    ones = np.ones(frame.shape, dtype=np.float32)

    def update_ms(method: str) -> float:
        fuser = Fuser(method, reliability=(lambda _f: ones) if method == "drm" else None)

        def once() -> None:
            fuser.step(dense)
            fuser.map.costs()

        return _median_ms(once, config.runtime_repeats)

    base_ms = update_ms("naive")
    rgf_ms = update_ms("drm")
    total = drm_ms + rgf_ms
    return {
        "resolution": [config.runtime_width, config.runtime_height], "repeats": config.runtime_repeats,
        "drm_backend": getattr(drm, "backend", "?"), "drm_weights": weights,
        "baseline_costmap_ms": base_ms, "baseline_total_ms": base_ms, "baseline_fps": 1e3 / base_ms,
        "drm_ms": drm_ms, "rgf_costmap_ms": rgf_ms, "total_ms": total, "fps": 1e3 / total,
        "overhead": (total - base_ms) / base_ms,
        "cpu": platform.processor() or platform.machine(),
        "emulated_valid_depth_fraction": float(np.mean(frame.depth_m > 0)),
        "costmap_depth": "exact rendered depth (every pixel valid), R = 1",
    }


def runtime_stage(config: ReproConfig, out: Path, reliability_key: str) -> dict:
    """``measure_runtime``, cached in ``runtime/runtime.json`` (timings of a previous run are reused)."""
    fields = ("preset", "runtime_width", "runtime_height", "runtime_spp", "runtime_repeats", "seed_base", "levels")
    from pipeline.render import preset_fingerprint

    key = content_hash("runtime", {f: getattr(config, f) for f in fields} | {"preset": preset_fingerprint(config)},
                       reliability_key)
    res, _ = cached_json(Path(out) / "runtime" / "runtime.json", key,
                         lambda: measure_runtime(config, config.model_path))
    return res
