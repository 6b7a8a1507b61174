"""Costmap and sensor stage: every method over every held-out sequence, scored against exact geometry.

Per sequence and method (one cached JSON per sequence):

- map level (paper eqs. (5)-(6)): FOR and FSR of the map after the sequence's last frame, over the local
  12 m window's cells in F_gt, where F_gt = cells of the scene's free space observed from the sequence's
  poses, minus the inflated ground-truth obstacles (glaresim.scene.ground_truth, same grid and inflation
  as the evaluated maps); beside them obstacle recall OR (and OR_glass, glass cells only, OR_other, the
  others) of the visible ground-truth obstacle cells in the window (glaresim.metrics.obstacle_recall): FOR
  and FSR alone crown a map that marks nothing;
- sensor level, per frame then averaged over the sequence's frames, against the exact rendered depth D*:
  ``raw``: the sensor's depth as it left the emulated D435 (HR = invalid or out-of-range pixels / all; SR =
  valid pixels with |D - D*| > delta_s(D*) / valid pixels; RMSE over valid pixels); ``evidence``: the depth
  the method let into the map, its filtered depth with gated pixels (w <= tau_R) removed, a gated pixel
  counting as a hole. Gating cannot fill holes: HR of the evidence is never below the raw HR of an
  unfiltered method; only the raw figures describe the sensor.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from glaresim.config import CostmapConfig
from glaresim.frame import Frame
from pipeline.config import GLASS_HEAD, GLASS_ORACLE, ReproConfig
from pipeline.stages import Progress, cached_json, content_hash

__all__ = ["FUSE_METRICS", "evaluate_sequence", "fuse_stage", "glass_source", "ground_truth_for",
           "reliability_source"]

FUSE_METRICS = ("FOR", "FSR", "OR", "OR_glass", "OR_other", "HR_raw", "SR_raw", "RMSE_raw_m", "HR_evidence",
                "SR_evidence", "RMSE_evidence_m")
"""Per-sequence figures of each method."""

FUSE_VERSION = 2
"""Part of each sequence's cache key: 2 = the rows carry OR_other (obstacle recall of the non-glass cells)."""

_ROW_KEYS = {"HR_raw": "raw_hr", "SR_raw": "raw_sr", "RMSE_raw_m": "raw_rmse_m", "HR_evidence": "evidence_hr",
             "SR_evidence": "evidence_sr", "RMSE_evidence_m": "evidence_rmse_m"}


def _nanmean(values: list[float]) -> float:
    """Mean of the finite values; NaN when there are none (a frame without valid pixels has no SR/RMSE)."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def reliability_source(config: ReproConfig) -> tuple[Callable | None, str]:
    """(R source of the methods that read one, e.g. 'drm'; description for the tables).

    'oracle' is R = the frame's soft target R* (paper eq. (3), from the exact depth): an upper bound.
    'drm' loads DRM-Net (``config.model_path`` or the shipped weights; ModelError if missing).
    """
    if config.reliability == "oracle":
        def oracle(frame: Frame) -> np.ndarray:
            if frame.labels is None:
                from glaresim.errors import ConfigError

                raise ConfigError("the oracle reliability needs frames with labels (R*)", key="reliability",
                                  frame=frame.meta.get("frame_index"))
            return np.asarray(frame.labels.reliability_soft, dtype=np.float32)

        return oracle, "oracle: R = soft target R* from the exact rendered depth (paper eq. (3)); an upper bound"
    from glaresim.drm import Reliability

    source = Reliability(config.model_path)
    info = getattr(source, "info", None)
    where = config.model_path or "shipped models/drm.safetensors"
    sha = getattr(info, "sha256", None) if info is not None else None
    ref = source.refinement
    refined = ("" if ref is None else
               (f", native refinement fitted at {ref.fit.get('native_size') or 'any'} size, windows scaled to "
                  "the frame (refine='scaled')"))
    return source, f"DRM-Net weights {where}" + (f" (sha256 {sha[:12]})" if isinstance(sha, str) else "") + refined


def glass_path(config: ReproConfig) -> Path | None:
    """The glass-head weight file ``config.glass`` names ('head': models/glass.safetensors); None for 'gt' or no
    source."""
    if config.glass is None or config.glass == GLASS_ORACLE:
        return None
    if config.glass == GLASS_HEAD:
        from glaresim.shipped import shipped_glass_head  # torch-free

        return shipped_glass_head()
    return Path(config.glass)


def glass_source(config: ReproConfig) -> tuple[Callable | None, str | None]:
    """(glass source of the methods that need one, e.g. 'drm-glass'; description for results.json), (None, None)
    without ``config.glass``.

    'gt' is the oracle ``glaresim.costmap.glass_from_ground_truth`` (material_id 4 at the exact depth); a weight
    file (or 'head': models/glass.safetensors) loads ``glaresim.drm.glass.GlassHead``.

    Raises:
        ModelError: the weight file does not exist (naming it).
    """
    if config.glass is None:
        return None, None
    if config.glass == GLASS_ORACLE:
        from glaresim.costmap import glass_from_ground_truth

        return glass_from_ground_truth, "oracle: material_id 4 at the exact rendered depth (glass_from_ground_truth)"
    path = glass_path(config)
    if not path.is_file():
        from glaresim.errors import ModelError

        raise ModelError("glass-head weights not found (train them with glaresim drm glass-train, or set glass to "
                         "'gt' for the oracle)", path=path, key="glass")
    from glaresim.drm.glass import GlassHead  # lazily: torch, only when a head is asked for
    from glaresim.drm.weights import file_sha256

    return GlassHead.load(path), f"glass head {config.glass} (sha256 {file_sha256(path)[:12]})"


def ground_truth_for(spec: str, seed: int, poses: list[np.ndarray], intrinsics):
    """The ``glaresim.grid.GroundTruthMap`` of a scene seen from ``poses`` (O_gt, observed cells, O_vis, glass)."""
    from glaresim.scene import build, ground_truth, load_spec

    scene = build(load_spec(spec), int(seed))
    return ground_truth(scene, poses=poses, intrinsics=intrinsics)


def evaluate_sequence(frames: list[Frame], spec: str, seed: int, methods: tuple[str, ...],
                      reliability: Callable | None, stride: int = 1,
                      costmap: CostmapConfig = CostmapConfig(), glass: Callable | None = None) -> dict:
    """All methods over one sequence: {method: {metric: value}} (see the module docstring); ``costmap`` is the
    shared costmap configuration (its ``backend`` the map every method is fused into); ``glass`` the glass source
    of the methods that need one ('drm-glass'; ignored by the others)."""
    from glaresim.costmap import fuse_frames

    gt_map = ground_truth_for(spec, seed, [f.T_world_from_camera for f in frames], frames[0].intrinsics)
    out: dict[str, dict[str, float]] = {}
    for method in methods:
        res = fuse_frames(frames, method, costmap, reliability=reliability, gt=gt_map, stride=stride, glass=glass)
        last = res.rows[-1]
        row = {"FOR": float(last["for"]), "FSR": float(last["fsr"]), "OR": float(last.get("or", float("nan"))),
               "OR_glass": float(last.get("or_glass", float("nan"))),
               "OR_other": float(last.get("or_other", float("nan"))), "gt_free_cells": int(last["gt_free_cells"]),
               "gt_visible_cells": int(last.get("gt_visible_cells", 0)),
               "gt_visible_glass_cells": int(last.get("gt_visible_glass_cells", 0)),
               "lethal_cells": int(last["lethal_cells"])}
        for name, key in _ROW_KEYS.items():
            row[name] = _nanmean([r[key] for r in res.rows])
        row["update_ms"] = float(np.mean([r["update_ms"] + r["costs_ms"] for r in res.rows]))
        row["filter_ms"] = float(np.mean([r["filter_ms"] + r["reliability_ms"] for r in res.rows]))
        out[method] = row
    return out


def fuse_key(config: ReproConfig, spec: str, seed: int, reliability_key: str, glass_key: str | None = None) -> str:
    """Cache key of one sequence's costmap results. The run's ``CostmapConfig`` is part of it: a change of the
    fusion defaults (tau_R, the update rule) or of the map backend must not reuse maps made with the old ones
    (at the 'grid' backend it hashes as ``CostmapConfig()`` did). ``glass_key`` (pipeline.run.glass_key: 'gt' or
    the head's sha256) is added only when the run has a glass source, so the keys without one are unchanged."""
    from pipeline.render import preset_fingerprint, render_config

    glass = () if glass_key is None else (glass_key,)
    return content_hash("fuse", render_config(config), preset_fingerprint(config), spec, seed,
                        list(config.methods_run), config.costmap_stride, reliability_key, config.costmap_config(),
                        FUSE_VERSION, *glass)


def fuse_stage(config: ReproConfig, folders: dict[int, Path], out: Path, reliability: Callable | None,
               reliability_key: str, log: Callable[[str], None] | None = None, glass: Callable | None = None,
               glass_key: str | None = None, stage: str = "costmap") -> dict[str, list[dict]]:
    """Evaluate every (level, seed) sequence; returns {level: [per-sequence result]} (cached per sequence).
    ``glass`` / ``glass_key``: the glass source of 'drm-glass' and what identifies it (both None without one);
    ``stage``: the label of the progress lines (e.g. 'tsdf costmap' for an extra map backend)."""
    from pipeline.render import load_sequence

    results: dict[str, list[dict]] = {lv: [] for lv in config.levels}
    progress = Progress(stage, len(config.levels) * len(folders), log)
    for seed, folder in folders.items():
        for level in config.levels:
            spec = config.spec_of(level)
            key = fuse_key(config, spec, seed, reliability_key, glass_key)
            progress.start_item()

            def compute(spec: str = spec, seed: int = seed, folder: Path = folder) -> dict:
                frames = load_sequence(folder, spec)
                return {"level": spec[-2:], "seed": seed, "frames": len(frames),
                        "methods": evaluate_sequence(frames, spec, seed, config.methods_run, reliability,
                                                     config.costmap_stride, config.costmap_config(), glass)}

            res, reused = cached_json(out / "costmap" / f"{level}_s{seed}.json", key, compute)
            results[level].append(res)
            progress.finish_item(f"{level} seed {seed}", reused)
    return results
