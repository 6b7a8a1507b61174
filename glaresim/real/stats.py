"""Sensor-level figures of real frames against their reference depth (the data side of a sim-to-real report).

Per frame, over the whole image and inside each boolean mask of ``Frame.extras`` (e.g. ClearGrasp's
``object_mask``): HR, SR and RMSE by ``glaresim.metrics`` (so they mean what they mean for synthetic
frames), the signed median error D - D* (glass reads the background: positive), and the share of pixels
with a reference. Counts are kept so figures pool over frames through their denominators, as
``glaresim.dataset.stats`` pools synthetic ones.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from glaresim import metrics
from glaresim.errors import ReaderError
from glaresim.frame import Frame
from glaresim.labels import LabelConfig, spike_threshold_m

__all__ = ["FrameStats", "SensorStats", "frame_stats", "pool", "recording_stats"]


@dataclass(frozen=True)
class SensorStats:
    """Figures of one pixel set (a frame or a mask in it)."""

    pixels: int
    """Pixels in the set."""
    holes: int
    """Invalid or out-of-range pixels (HR numerator)."""
    compared: int
    """Valid pixels with a reference D* > 0 (SR and RMSE denominator)."""
    spikes: int
    """Compared pixels with |D - D*| > delta_s(D*) (SR numerator)."""
    sq_error_sum_m2: float
    """Sum of (D - D*)^2 over the compared pixels, m^2."""
    reference_pixels: int
    """Pixels with a reference D* > 0."""
    hole_rate: float
    """HR = holes / pixels (glaresim.metrics.hole_rate); NaN for an empty set."""
    spike_rate: float
    """SR = spikes / compared (glaresim.metrics.spike_rate); NaN when nothing is compared."""
    rmse_m: float
    """RMSE over the compared pixels, metres (glaresim.metrics.rmse_m)."""
    median_error_m: float
    """Signed median of D - D* over the compared pixels, metres (NaN when none)."""

    @property
    def reference_coverage(self) -> float:
        """Share of the pixels with a reference."""
        return self.reference_pixels / self.pixels if self.pixels else math.nan


@dataclass(frozen=True)
class FrameStats:
    """Figures of one labelled frame."""

    frame_index: int | None
    """``meta['frame_index']`` of the frame."""
    reference: str | None
    """``meta['reference']``: which D* ('opaque', 'temporal-median', ...)."""
    overall: SensorStats
    """Whole image."""
    masks: dict[str, SensorStats] = field(default_factory=dict)
    """Per boolean mask of ``Frame.extras``, by name."""

    def to_json(self) -> dict[str, Any]:
        """A JSON-serialisable dict (NaN stays NaN: use ``json.dumps(..., allow_nan=True)``)."""
        return asdict(self)


def _sensor_stats(depth_m: np.ndarray, ref_m: np.ndarray, mask: np.ndarray | None, config: LabelConfig) -> SensorStats:
    sel = np.ones(depth_m.shape, bool) if mask is None else mask
    valid = (depth_m >= config.depth_min_m) & (depth_m <= config.depth_max_m)
    compared = sel & valid & (ref_m > 0)
    err = depth_m.astype(np.float64) - ref_m.astype(np.float64)
    spikes = compared & (np.abs(err) > spike_threshold_m(ref_m, config))
    return SensorStats(
        pixels=int(sel.sum()),
        holes=int((sel & ~valid).sum()),
        compared=int(compared.sum()),
        spikes=int(spikes.sum()),
        sq_error_sum_m2=float(np.sum(err[compared] ** 2)),
        reference_pixels=int((sel & (ref_m > 0)).sum()),
        hole_rate=metrics.hole_rate(depth_m, mask, config),
        spike_rate=metrics.spike_rate(depth_m, ref_m, mask, config),
        rmse_m=metrics.rmse_m(depth_m, ref_m, mask, config),
        median_error_m=float(np.median(err[compared])) if compared.any() else math.nan,
    )


def frame_stats(frame: Frame, config: LabelConfig = LabelConfig()) -> FrameStats:
    """Figures of a frame with a reference depth (``depth_gt_m``; see ``glaresim.real.with_reference``).

    Raises:
        ReaderError: the frame has no ``depth_gt_m`` (naming its source and frame index).
    """
    if frame.depth_gt_m is None:
        msg = "the frame has no reference depth (depth_gt_m); see with_reference"
        raise ReaderError(msg, path=frame.meta.get("source"), frame=frame.meta.get("frame_index"))
    masks = {
        name: _sensor_stats(frame.depth_m, frame.depth_gt_m, value, config)
        for name, value in sorted(frame.extras.items())
        if value.dtype == np.bool_ and value.ndim == 2
    }
    index = frame.meta.get("frame_index")
    return FrameStats(
        frame_index=int(index) if index is not None else None,
        reference=frame.meta.get("reference"),
        overall=_sensor_stats(frame.depth_m, frame.depth_gt_m, None, config),
        masks=masks,
    )


def recording_stats(frames: Iterable[Frame], config: LabelConfig = LabelConfig()) -> Iterator[FrameStats]:
    """``frame_stats`` of each frame, streaming."""
    for frame in frames:
        yield frame_stats(frame, config)


def pool(stats: Iterable[SensorStats]) -> dict[str, float]:
    """HR, SR and RMSE pooled over several pixel sets through their denominators.

    Returns:
        {'pixels', 'hole_rate', 'spike_rate', 'rmse_m', 'reference_coverage'} (NaN where a denominator is 0).
    """
    items = list(stats)
    pixels = sum(s.pixels for s in items)
    holes = sum(s.holes for s in items)
    compared = sum(s.compared for s in items)
    spikes = sum(s.spikes for s in items)
    sq = sum(s.sq_error_sum_m2 for s in items)
    ref = sum(s.reference_pixels for s in items)
    return {
        "pixels": float(pixels),
        "hole_rate": holes / pixels if pixels else math.nan,
        "spike_rate": spikes / compared if compared else math.nan,
        "rmse_m": math.sqrt(sq / compared) if compared else math.nan,
        "reference_coverage": ref / pixels if pixels else math.nan,
    }
