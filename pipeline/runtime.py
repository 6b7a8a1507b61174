"""Runtime stage (Table VII analog): DRM latency, costmap update, total, FPS and overhead on this CPU.

One emulated frame of the held-out L2 corridor at ``runtime_width`` x ``runtime_height`` (848x480 by
default, the paper's resolution) is rendered once; then the three figures below are timed in
``runtime_repeats`` interleaved rounds (one call of each per round, after one warm-up call each) and
reported as their medians, so that a drift of the machine's speed (1.3x within a day on the 2-core CPU)
moves all three alike and the overhead ratio stays comparable:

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

__all__ = ["interleaved_samples_ms", "measure_runtime", "runtime_stage"]


RUNTIME_VERSION = 2
"""Part of the runtime stage's cache key: 2 = the figures timed in interleaved rounds (1: one after another)."""


def interleaved_samples_ms(fns: dict[str, Callable[[], object]], repeats: int,
                           warmup: int = 1) -> dict[str, list[float]]:
    """Wall time in ms of every call of each of ``fns``, called once each per round for ``repeats`` rounds
    after ``warmup`` calls each (numba / onnxruntime first-call costs): a drift of the machine's speed
    moves all of them alike. Also used by benchmarks/bench_drm.py."""
    for fn in fns.values():
        for _ in range(warmup):
            fn()
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append((time.perf_counter() - t0) * 1e3)
    return times


def _interleaved_median_ms(fns: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    """Median of ``interleaved_samples_ms`` per function, after one warm-up call each."""
    return {name: float(np.median(t)) for name, t in interleaved_samples_ms(fns, repeats).items()}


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

    # The projection's cost grows with the valid pixels; time it on the exact rendered depth (all pixels
    # valid: the upper bound a clean frame costs), as the emulated frame's holes would flatter it.
    dense = dataclasses.replace(frame, depth_m=np.asarray(frame.depth_gt_m, dtype=np.float32))
    ones = np.ones(frame.shape, dtype=np.float32)

    def update(method: str) -> Callable[[], None]:
        fuser = Fuser(method, config.costmap_config(), reliability=lambda _f: ones)  # R = 1 for a method reading R

        def once() -> None:
            fuser.step(dense)
            fuser.costs()

        return once

    ms = _interleaved_median_ms({"drm": lambda: drm(frame), "naive": update("naive"), "rgf": update("drm")},
                                config.runtime_repeats)
    drm_ms, base_ms, rgf_ms = ms["drm"], ms["naive"], ms["rgf"]
    total = drm_ms + rgf_ms
    return {
        "resolution": [config.runtime_width, config.runtime_height], "repeats": config.runtime_repeats,
        "drm_backend": getattr(drm, "backend", "?"), "drm_weights": weights,
        "baseline_costmap_ms": base_ms, "baseline_total_ms": base_ms, "baseline_fps": 1e3 / base_ms,
        "drm_ms": drm_ms, "rgf_costmap_ms": rgf_ms, "total_ms": total, "fps": 1e3 / total,
        "overhead": (total - base_ms) / base_ms,
        "cpu": platform.processor() or platform.machine(),
        "emulated_valid_depth_fraction": float(np.mean(frame.depth_m > 0)),
        "costmap_depth": "exact rendered depth (every pixel valid), R = 1", "map": config.map,
        "timing": f"median of {config.runtime_repeats} interleaved rounds (DRM, naive update, RGF update)",
    }


def runtime_stage(config: ReproConfig, out: Path, reliability_key: str) -> dict:
    """``measure_runtime``, cached in ``runtime/runtime.json`` (timings of a previous run are reused)."""
    fields = ("preset", "runtime_width", "runtime_height", "runtime_spp", "runtime_repeats", "seed_base", "levels")
    from pipeline.render import preset_fingerprint

    backend = {} if config.map == "grid" else {"map": config.map}  # the grid's key as before the field existed
    key = content_hash("runtime", {f: getattr(config, f) for f in fields} | {"preset": preset_fingerprint(config)}
                       | backend, reliability_key, RUNTIME_VERSION)
    res, _ = cached_json(Path(out) / "runtime" / "runtime.json", key,
                         lambda: measure_runtime(config, config.model_path))
    return res
