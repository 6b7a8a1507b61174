"""Sensor stage (Table IV analog by the project's ruling, issue 43): hole and spike rates at the paper's 848x480.

Its own renders (``pipeline.render.render_table4_sequences``: ``table4_sequences`` held-out seeds per level,
``table4_frames`` frames each at ``table4_width`` x ``table4_height``, every frame with the temporally filtered
reference of ``table4_reference_renders`` more renders, paper Fig. 2a), apart from the costmap sequences, which
stay at 424x240 (DRM-Net's training domain). Per frame, for the raw sensor depth (identical input for every
method) and for DRM+RGF's evidence (the depth after its gate, a gated pixel counted as a hole; one
``glaresim.costmap.Fuser`` of PAPER_METHOD per sequence, in frame order):

- the ruling (``HR``, ``SR``, ``RMSE_m``): the pixels of ``glaresim.metrics.navigation_range_mask`` (exact depth D*
  within ``table4_range_m`` = the 5 m mark range, outside the left band u < fx B / D* that the right imager cannot
  see); HR = holes among them; SR and RMSE against the temporal reference D*_t (paper eqs. (2)-(3)), over their
  valid pixels where D*_t > 0;
- ``SR_exact``, ``RMSE_exact_m``: the same pixels against the exact depth D* (HR is the same figure);
- ``HR_whole``, ``SR_whole``, ``RMSE_whole_m``: every pixel against the exact depth (the table before issue 43).

The pixel set is chosen by the exact depth, so a surface the sensor always misses still counts as holes (a
temporal reference is 0 there, and choosing by it would hide them); ``reference_share`` says which share of the
pixels has a temporal reference. Frames are averaged per sequence, sequences give the intervals. One cached JSON
per (level, seed): ``<cache>/table4/<level>_s<seed>.json``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from glaresim.frame import Frame
from pipeline.config import ReproConfig
from pipeline.stages import Progress, cached_json, content_hash

__all__ = ["TABLE4_METRICS", "frame_figures", "sensor_stage"]

TABLE4_METRICS = ("HR", "SR", "RMSE_m", "SR_exact", "RMSE_exact_m", "HR_whole", "SR_whole", "RMSE_whole_m",
                  "pixels_share", "reference_share")
"""Per-frame figures of each row ('raw', 'evidence'), see the module docstring; ``pixels_share`` = the ruling's
pixels / all pixels, ``reference_share`` = of those, the share with a temporal reference."""

TABLE4_ROWS = ("raw", "evidence")
"""The rows: the sensor's depth, and DRM+RGF's evidence after the gate."""

TABLE4_VERSION = 1
"""Part of each sequence's cache key."""


def frame_figures(depth_m: np.ndarray, depth_gt_m: np.ndarray, depth_ref_m: np.ndarray, fx_px: float,
                  baseline_m: float, range_m: float) -> dict[str, float]:
    """TABLE4_METRICS of one depth image.

    Args:
        depth_m: (H, W) depth, metres, 0 = invalid (the sensor's, or the evidence with gated pixels 0).
        depth_gt_m: (H, W) exact rendered depth D*, metres.
        depth_ref_m: (H, W) temporally filtered reference D*_t, metres, 0 = none.
    """
    from glaresim.metrics import hole_rate, navigation_range_mask, rmse_m, spike_rate

    mask = navigation_range_mask(depth_gt_m, fx_px, baseline_m, range_m)
    n = int(mask.sum())
    return {"HR": hole_rate(depth_m, mask), "SR": spike_rate(depth_m, depth_ref_m, mask),
            "RMSE_m": rmse_m(depth_m, depth_ref_m, mask), "SR_exact": spike_rate(depth_m, depth_gt_m, mask),
            "RMSE_exact_m": rmse_m(depth_m, depth_gt_m, mask), "HR_whole": hole_rate(depth_m),
            "SR_whole": spike_rate(depth_m, depth_gt_m), "RMSE_whole_m": rmse_m(depth_m, depth_gt_m),
            "pixels_share": n / mask.size, "reference_share": float((mask & (depth_ref_m > 0)).sum()) / n if n else
            float("nan")}


def _nanmean(values: list[float]) -> float:
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def evaluate_table4_sequence(frames: list[Frame], reliability: Callable | None, config: ReproConfig,
                             baseline_m: float) -> dict[str, dict[str, float]]:
    """{row: {metric: mean over the frames}} of one sequence (the module docstring)."""
    from glaresim.costmap import PAPER_METHOD, Fuser
    from glaresim.errors import DatasetError
    from glaresim.labels import TEMPORAL_REFERENCE_KEY

    fuser = Fuser(PAPER_METHOD, config.costmap_config(), reliability)
    per: dict[str, list[dict]] = {r: [] for r in TABLE4_ROWS}
    for frame in frames:
        ref = frame.extras.get(TEMPORAL_REFERENCE_KEY)
        if ref is None or frame.depth_gt_m is None:
            msg = "a Table IV frame lacks its temporal reference or exact depth (render it with reference_renders > 0)"
            raise DatasetError(msg, key=TEMPORAL_REFERENCE_KEY, frame=frame.meta.get("frame_index"))
        fuser.step(frame)
        fx = frame.intrinsics.fx_px
        args = (frame.depth_gt_m, np.asarray(ref, np.float32), fx, baseline_m, config.table4_range_m)
        per["raw"].append(frame_figures(frame.depth_m, *args))
        per["evidence"].append(frame_figures(fuser.evidence_depth_m(), *args))
    return {r: {m: _nanmean([f[m] for f in rows]) for m in TABLE4_METRICS} for r, rows in per.items()}


def sensor_stage(config: ReproConfig, folders: dict[int, Path], out: Path, reliability: Callable | None,
                 reliability_key: str, log: Callable[[str], None] | None = None) -> dict[str, list[dict]]:
    """Every (level, seed) Table IV sequence; {level: [per-sequence result {'level', 'seed', 'frames', 'rows'}]},
    cached per sequence (the key: the render config, preset, spec, seed, reliability source, costmap config,
    range and TABLE4_VERSION)."""
    from pipeline.render import load_sequence, preset_fingerprint, table4_render_config

    rcfg = table4_render_config(config)
    baseline_m = float(rcfg.emulator.sensor.baseline_m)
    results: dict[str, list[dict]] = {lv: [] for lv in config.levels}
    progress = Progress("table4", len(config.levels) * len(folders), log)
    for seed, folder in folders.items():
        for level in config.levels:
            spec = config.spec_of(level)
            key = content_hash("table4", rcfg, preset_fingerprint(config), spec, seed, reliability_key,
                               config.costmap_config(), config.table4_range_m, baseline_m, TABLE4_VERSION)
            progress.start_item()

            def compute(spec: str = spec, seed: int = seed, folder: Path = folder, level: str = level) -> dict:
                frames = load_sequence(folder, spec)
                return {"level": level, "seed": seed, "frames": len(frames),
                        "rows": evaluate_table4_sequence(frames, reliability, config, baseline_m)}

            res, reused = cached_json(out / "table4" / f"{level}_s{seed}.json", key, compute)
            results[level].append(res)
            progress.finish_item(f"{level} seed {seed}", reused)
    return results
