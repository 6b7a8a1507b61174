"""Sensor-level figures of the sim-to-real report: surface-type masks and pooled HR/SR/RMSE/median error
per surface type and reference-depth range (``glaresim.real.stats`` underneath)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from glaresim.errors import ReaderError
from glaresim.frame import Frame
from glaresim.labels import LabelConfig
from glaresim.real.stats import frame_stats, pool

__all__ = ["RANGE_EDGES_M", "SURFACE_TYPES", "SensorAccumulator", "range_label", "surface_masks"]

SURFACE_TYPES = ("all", "transparent", "mirror", "other")
"""Surface types the report compares (see ``surface_masks``)."""

RANGE_EDGES_M = (0.17, 0.5, 1.0, 2.0, 4.0, 10.0)
"""Edges of the reference-depth bins of the error-vs-range figures, metres (Table II range 0.17-10 m)."""

_GLASS, _MIRROR = 4, 3
"""Material class ids (docs/contracts.md: 3 mirror, 4 glass)."""

_REL_ERROR_EDGES = np.geomspace(1e-4, 10.0, 401)
"""Bins of |D - D*| / D* for pooled medians (1.2 % wide; values below 1e-4 fall in the first bin)."""


# -- surface types and sensor figures -----------------------------------------------------------------------
def surface_masks(frame: Frame) -> dict[str, np.ndarray]:
    """(H, W) bool masks of the surface types present in ``frame`` (empty ones left out).

    Emulated frames (``extras['material_id']``): 'transparent' = glass (class 4), 'mirror' = class 3,
    'other' = every other hit surface. Real frames: ``extras['object_mask']`` (ClearGrasp's transparent
    objects) is 'transparent'; other boolean extras keep their names; 'other' = outside all of them.
    'all' is every pixel.
    """
    h, w = frame.shape
    masks: dict[str, np.ndarray] = {"all": np.ones((h, w), dtype=bool)}
    material = frame.extras.get("material_id")
    if material is not None and material.ndim == 2 and material.dtype.kind in "iu":
        masks["transparent"] = material == _GLASS
        masks["mirror"] = material == _MIRROR
        masks["other"] = (material > 0) & (material != _GLASS) & (material != _MIRROR)
    else:
        union = np.zeros((h, w), dtype=bool)
        for name, value in sorted(frame.extras.items()):
            if value.dtype == np.bool_ and value.ndim == 2:
                masks["transparent" if name == "object_mask" else name] = value
                union |= value
        if union.any():
            masks["other"] = ~union
    return {k: v for k, v in masks.items() if v.any()}


def range_label(lo: float, hi: float) -> str:
    """The key of a reference-depth bin [lo, hi) metres, e.g. '0.5-1'."""
    return f"{lo:g}-{hi:g}"


class SensorAccumulator:
    """Pools sensor figures over frames: per surface type and per (surface type, reference range bin).

    Args:
        range_edges_m: edges of the D* bins, metres.
        config: the label thresholds (HR/SR definitions of ``glaresim.metrics``).
    """

    def __init__(self, range_edges_m: Sequence[float] = RANGE_EDGES_M, config: LabelConfig = LabelConfig()) -> None:
        self.edges = tuple(float(e) for e in range_edges_m)
        self.config = config
        self._stats: dict[str, list] = {}
        self._hist: dict[str, np.ndarray] = {}
        self.frames = 0

    def add(self, frame: Frame) -> None:
        """Count one frame with a reference depth (``depth_gt_m``)."""
        if frame.depth_gt_m is None:
            msg = "the frame has no reference depth; see with_reference"
            raise ReaderError(msg, path=frame.meta.get("source"), frame=frame.meta.get("frame_index"))
        ref = frame.depth_gt_m
        sets: dict[str, np.ndarray] = {}
        for surface, mask in surface_masks(frame).items():
            sets[surface] = mask
            for lo, hi in zip(self.edges[:-1], self.edges[1:], strict=True):
                sets[f"{surface}@{range_label(lo, hi)}"] = mask & (ref >= lo) & (ref < hi)
        stats = frame_stats(dataclasses.replace(frame, extras=sets), self.config)
        valid = (frame.depth_m >= self.config.depth_min_m) & (frame.depth_m <= self.config.depth_max_m)
        rel = np.abs(frame.depth_m.astype(np.float64) - ref) / np.maximum(ref, 1e-9)
        for key, value in stats.masks.items():
            self._stats.setdefault(key, []).append(value)
            compared = sets[key] & valid & (ref > 0)
            counts, _ = np.histogram(np.clip(rel[compared], _REL_ERROR_EDGES[0], _REL_ERROR_EDGES[-1]),
                                     _REL_ERROR_EDGES)
            self._hist[key] = self._hist.get(key, 0) + counts
        self.frames += 1

    def _figures(self, key: str) -> dict[str, float]:
        items = self._stats[key]
        out = pool(items)
        out["compared"] = float(sum(s.compared for s in items))
        out["median_abs_rel_error"] = _hist_median(self._hist[key])
        return out

    def result(self) -> dict[str, Any]:
        """{'frames', 'by_surface': {surface: figures}, 'by_range': {surface: [figures + 'range_m']}}.

        Figures: pixels, hole_rate, spike_rate, rmse_m, reference_coverage (``stats.pool``), compared
        (valid pixels with a reference) and median_abs_rel_error (median |D - D*| / D*, NaN when none).
        """
        by_surface: dict[str, Any] = {}
        by_range: dict[str, list] = {}
        for key in self._stats:
            if "@" in key:
                continue
            by_surface[key] = self._figures(key)
            rows = []
            for lo, hi in zip(self.edges[:-1], self.edges[1:], strict=True):
                row = self._figures(f"{key}@{range_label(lo, hi)}")
                row["range_m"] = [lo, hi]
                rows.append(row)
            by_range[key] = rows
        return {"frames": self.frames, "by_surface": by_surface, "by_range": by_range}


def _hist_median(counts: np.ndarray | int) -> float:
    counts = np.asarray(counts)
    total = counts.sum() if counts.ndim else 0
    if not total:
        return math.nan
    cum = np.cumsum(counts)
    k = int(np.searchsorted(cum, total / 2.0))
    below = cum[k - 1] if k > 0 else 0
    frac = (total / 2.0 - below) / counts[k] if counts[k] else 0.0
    lo, hi = _REL_ERROR_EDGES[k], _REL_ERROR_EDGES[k + 1]
    return float(lo * (hi / lo) ** frac)  # geometric interpolation inside the log-spaced bin
