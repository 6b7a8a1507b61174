"""Sensor-, reliability- and map-level metrics (paper Sec. "Metrics", eqs. (5)-(6)).

All functions take numpy arrays and an optional boolean ``mask`` of the same shape selecting the pixels
or cells that count; they return Python floats (NaN when the denominator is empty).

Conventions:
- Sensor level: a pixel is *valid* when its depth lies in the trusted range [depth_min_m, depth_max_m]
  (glaresim.labels.LabelConfig, Table II), so HR counts holes and out-of-range depths together. SR and
  RMSE use the valid pixels that have a reference (D* > 0); SR's threshold is
  ``glaresim.labels.spike_threshold_m`` so SR equals the fraction of ``Labels.spike`` pixels.
- Reliability: AUPRC is the step-wise average precision AP = sum_n (R_n - R_{n-1}) P_n over the distinct
  score thresholds (as sklearn's ``average_precision_score``); ``positive='reliable'`` scores the reliable
  class (target 1) by R, ``positive='unreliable'`` scores the unreliable class (target 0) by 1 - R.
- Colour level (``immerkaer_sigma``, ``colour_stats``): the noise of a colour image as Immerkaer (1996)
  estimates it from one image, and its mean 8-bit level, measured at DRM-Net's 320x240 input (cv2
  INTER_AREA) so that emulated and real frames of any size are compared on the pixels the network sees.
- Map level: predicted occupied / free sets O_hat, F_hat; unknown predicted cells are in neither, so
  they lower FSR and do not raise FOR. FOR and FSR count only ground-truth free cells, so a map that marks
  nothing wins both: obstacle recall OR = |O_hat ∩ O_vis| / |O_vis| goes beside them, where O_vis is the
  ground-truth obstacle cells some pose of the sequence sees (the visible boundary in the height band,
  ``glaresim.scene.ground_truth.visible_cells``) and O_hat the map's lethal cells (cost 254, the
  obstacle cells themselves, not their inflation), with a visible cell counted as recalled when a lethal
  cell lies within ``tolerance_cells`` (default 1, the 8-neighbourhood) of it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from glaresim.errors import ConfigError
from glaresim.grid import INSCRIBED
from glaresim.labels import LabelConfig, spike_threshold_m

__all__ = [
    "BINS",
    "COLOUR_STATS_SIZE",
    "ColourStats",
    "PRHistogram",
    "auprc",
    "average_precision_from_counts",
    "colour_stats",
    "f1_score",
    "false_obstacle_rate",
    "free_space_recall",
    "hole_rate",
    "immerkaer_sigma",
    "map_sets",
    "navigation_range_mask",
    "obstacle_recall",
    "rmse_m",
    "spike_rate",
]


def _mask(shape: tuple[int, ...], mask: np.ndarray | None) -> np.ndarray:
    if mask is None:
        return np.ones(shape, dtype=bool)
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != shape:
        msg = f"mask must have shape {shape}, got {mask.shape}"
        raise ValueError(msg)
    return mask


def _same_shape(**arrays: np.ndarray) -> tuple[int, ...]:
    shapes = {name: np.shape(a) for name, a in arrays.items()}
    first = next(iter(shapes.values()))
    if any(s != first for s in shapes.values()):
        msg = "arrays must have one shape, got " + ", ".join(f"{k} {v}" for k, v in shapes.items())
        raise ValueError(msg)
    return first


def _ratio(num: int | float, den: int | float) -> float:
    return float(num) / float(den) if den else float("nan")


def _valid(depth_m: np.ndarray, config: LabelConfig) -> np.ndarray:
    d = np.nan_to_num(np.asarray(depth_m, dtype=np.float64), nan=0.0)
    return (d >= config.depth_min_m) & (d <= config.depth_max_m)


def hole_rate(depth_m: np.ndarray, mask: np.ndarray | None = None, config: LabelConfig = LabelConfig()) -> float:
    """HR: invalid or out-of-range pixels / all pixels (in ``mask``).

    Args:
        depth_m: (H, W) measured z-depth, metres, 0 = invalid.
    """
    m = _mask(np.shape(depth_m), mask)
    return _ratio(np.count_nonzero(~_valid(depth_m, config) & m), np.count_nonzero(m))


def spike_rate(depth_m: np.ndarray, depth_ref_m: np.ndarray, mask: np.ndarray | None = None,
               config: LabelConfig = LabelConfig()) -> float:
    """SR: valid pixels with |D - D*| > delta_s(D*) / valid pixels with a reference.

    Args:
        depth_m: (H, W) measured depth, metres, 0 = invalid.
        depth_ref_m: (H, W) reference depth D*, metres, 0 = unknown.
    """
    shape = _same_shape(depth_m=depth_m, depth_ref_m=depth_ref_m)
    d = np.asarray(depth_m, dtype=np.float32)
    ref = np.asarray(depth_ref_m, dtype=np.float32)
    base = _valid(d, config) & (ref > 0) & _mask(shape, mask)
    err = np.abs(d - ref)
    spikes = base & (err > spike_threshold_m(ref, config))
    return _ratio(np.count_nonzero(spikes), np.count_nonzero(base))


def rmse_m(depth_m: np.ndarray, depth_ref_m: np.ndarray, mask: np.ndarray | None = None,
           config: LabelConfig = LabelConfig()) -> float:
    """Depth RMSE in metres over valid pixels with a reference: sqrt(mean((D - D*)^2))."""
    shape = _same_shape(depth_m=depth_m, depth_ref_m=depth_ref_m)
    d = np.asarray(depth_m, dtype=np.float64)
    ref = np.asarray(depth_ref_m, dtype=np.float64)
    base = _valid(d, config) & (ref > 0) & _mask(shape, mask)
    if not base.any():
        return float("nan")
    return float(np.sqrt(np.mean((d[base] - ref[base]) ** 2)))


def navigation_range_mask(depth_gt_m: np.ndarray, fx_px: float, baseline_m: float, range_m: float = 5.0) -> np.ndarray:
    """Table IV's pixels by the project's ruling (issue 43): the scene lies within ``range_m`` (the costmap's mark
    range) and outside the left band that the right imager cannot see.

    A pixel at column u whose surface is at depth D* matches at u - fx B / D* in the right image, so columns
    u < fx B / D* (the left band, ~14 px at 3 m for 848 px) have no match by geometry, not by glare.

    Args:
        depth_gt_m: (H, W) exact rendered depth D*, metres, 0 = nothing (a miss).
        fx_px: focal length of the depth (left IR) camera, pixels.
        baseline_m: stereo baseline B, metres (the D435's 0.050).
        range_m: the range limit, metres.

    Returns:
        (H, W) bool: 0 < D* <= range_m and u >= fx B / D*.
    """
    gt = np.asarray(depth_gt_m, dtype=np.float64)
    if gt.ndim != 2:
        msg = f"depth_gt_m must have shape (H, W), got {gt.shape}"
        raise ValueError(msg)
    if not (fx_px > 0 and baseline_m > 0 and range_m > 0):
        msg = f"fx_px, baseline_m and range_m must be > 0, got {fx_px}, {baseline_m}, {range_m}"
        raise ValueError(msg)
    gt = np.nan_to_num(gt, nan=0.0)
    inside = (gt > 0) & (gt <= range_m)
    band_px = np.where(inside, fx_px * baseline_m / np.where(inside, gt, 1.0), np.inf)
    cols = np.arange(gt.shape[1], dtype=np.float64)[None, :]
    return inside & (cols >= band_px)


def _scores_targets(reliability: np.ndarray, target: np.ndarray, mask: np.ndarray | None,
                    positive: str) -> tuple[np.ndarray, np.ndarray]:
    shape = _same_shape(reliability=reliability, target=target)
    m = _mask(shape, mask)
    r = np.asarray(reliability, dtype=np.float64)[m]
    t = np.asarray(target)[m] > 0.5
    if positive == "reliable":
        return r, t
    if positive == "unreliable":
        return 1.0 - r, ~t
    msg = f"positive must be 'reliable' or 'unreliable', got {positive!r}"
    raise ConfigError(msg, key="positive")


def auprc(reliability: np.ndarray, target: np.ndarray, mask: np.ndarray | None = None,
          positive: str = "reliable") -> float:
    """Area under the precision-recall curve as step-wise average precision (sklearn's definition).

    Args:
        reliability: (H, W) predicted R in [0, 1].
        target: (H, W) binary target R* (1 = reliable; values > 0.5 count as 1).
        positive: 'reliable' (class R* = 1 scored by R) or 'unreliable' (class R* = 0 scored by 1 - R).
    Returns:
        AP in [0, 1]; NaN when there is no positive.
    """
    score, pos = _scores_targets(reliability, target, mask, positive)
    values, inverse = np.unique(score, return_inverse=True)  # distinct thresholds, ascending
    n_pos = np.bincount(inverse, weights=pos, minlength=values.size)
    n_neg = np.bincount(inverse, minlength=values.size) - n_pos
    return average_precision_from_counts(n_pos[::-1], n_neg[::-1])


def average_precision_from_counts(pos: np.ndarray, neg: np.ndarray) -> float:
    """Step-wise AP from positive / negative counts per threshold, highest score first (the one AP formula
    behind ``auprc`` and ``PRHistogram``): AP = sum_n (R_n - R_{n-1}) P_n. NaN without positives."""
    pos = np.asarray(pos, dtype=np.float64)
    n_pos = pos.sum()
    if n_pos == 0:
        return float("nan")
    tp = np.cumsum(pos)
    fp = np.cumsum(np.asarray(neg, dtype=np.float64))
    precision = tp / (tp + fp)
    recall = tp / n_pos
    return float(np.sum(np.diff(np.r_[0.0, recall]) * precision))


def f1_score(reliability: np.ndarray, target: np.ndarray, threshold: float = 0.5, mask: np.ndarray | None = None,
             positive: str = "reliable") -> float:
    """F1 of the prediction ``R > threshold`` (reliable) against the binary target.

    With ``positive='unreliable'`` the positive prediction is ``R <= threshold`` and the positive class
    R* = 0. Returns 2 TP / (2 TP + FP + FN), NaN when there are no positives in either.
    """
    score, pos = _scores_targets(reliability, target, mask, positive)
    pred = score > threshold if positive == "reliable" else score >= 1.0 - threshold
    tp = np.count_nonzero(pred & pos)
    fp = np.count_nonzero(pred & ~pos)
    fn = np.count_nonzero(~pred & pos)
    return _ratio(2 * tp, 2 * tp + fp + fn)


def false_obstacle_rate(occupied_pred: np.ndarray, free_gt: np.ndarray, mask: np.ndarray | None = None) -> float:
    """FOR = |O_hat ∩ F_gt| / |F_gt| (paper eq. (5)).

    Args:
        occupied_pred: (X, Y) bool O_hat.
        free_gt: (X, Y) bool F_gt.
    """
    shape = _same_shape(occupied_pred=occupied_pred, free_gt=free_gt)
    f = np.asarray(free_gt, dtype=bool) & _mask(shape, mask)
    return _ratio(np.count_nonzero(np.asarray(occupied_pred, dtype=bool) & f), np.count_nonzero(f))


def free_space_recall(free_pred: np.ndarray, free_gt: np.ndarray, mask: np.ndarray | None = None) -> float:
    """FSR = |F_hat ∩ F_gt| / |F_gt| (paper eq. (6)); unknown predicted cells are not in F_hat."""
    shape = _same_shape(free_pred=free_pred, free_gt=free_gt)
    f = np.asarray(free_gt, dtype=bool) & _mask(shape, mask)
    return _ratio(np.count_nonzero(np.asarray(free_pred, dtype=bool) & f), np.count_nonzero(f))


def obstacle_recall(occupied_pred: np.ndarray, visible_gt: np.ndarray, mask: np.ndarray | None = None,
                    tolerance_cells: int = 1) -> float:
    """OR = |O_hat ∩ O_vis| / |O_vis|, a visible cell counting when O_hat has a cell within the tolerance.

    Args:
        occupied_pred: (X, Y) bool O_hat: the map's obstacle cells (lethal, not inflated).
        visible_gt: (X, Y) bool O_vis: ground-truth obstacle cells that some pose sees.
        tolerance_cells: Chebyshev distance in cells at which a mark still counts (0 = the same cell).
    Returns:
        OR in [0, 1]; NaN when no obstacle cell is visible.
    """
    shape = _same_shape(occupied_pred=occupied_pred, visible_gt=visible_gt)
    if tolerance_cells < 0:
        msg = f"tolerance_cells must be >= 0, got {tolerance_cells}"
        raise ConfigError(msg, key="tolerance_cells")
    vis = np.asarray(visible_gt, dtype=bool) & _mask(shape, mask)
    occ = np.asarray(occupied_pred, dtype=bool)
    if tolerance_cells:
        from scipy import ndimage

        occ = ndimage.maximum_filter(occ, size=2 * tolerance_cells + 1, mode="constant", cval=False)
    return _ratio(np.count_nonzero(occ & vis), np.count_nonzero(vis))


def map_sets(costs: np.ndarray, occupied_cost: int = INSCRIBED) -> tuple[np.ndarray, np.ndarray]:
    """Predicted (O_hat, F_hat) of a Nav2 cost grid.

    O_hat = cost in [occupied_cost, 254] (default 253: the robot centre would collide); F_hat = known
    cells (cost != 255) with cost < occupied_cost. Unknown cells far from obstacles are in neither.
    """
    costs = np.asarray(costs)
    occ = (costs >= occupied_cost) & (costs != 255)
    free = costs < occupied_cost
    return occ, free


BINS = 4096
"""Score histogram bins on [0, 1] of ``PRHistogram`` (scores are quantised to 1/4096 for AUPRC)."""


@dataclass
class PRHistogram:
    """Histograms of scores in [0, 1] for positives and negatives; AP and F1 from them."""

    bins: int = BINS
    """Number of bins on [0, 1]."""
    pos: np.ndarray = field(default=None)  # type: ignore[assignment]
    """(bins,) int64 counts of positive pixels per score bin."""
    neg: np.ndarray = field(default=None)  # type: ignore[assignment]
    """(bins,) int64 counts of negative pixels per score bin."""
    tp: int = 0
    """Exact true positives of the ``predicted`` masks passed to ``add``."""
    fp: int = 0
    """Exact false positives of the ``predicted`` masks."""
    fn: int = 0
    """Exact false negatives of the ``predicted`` masks."""

    def __post_init__(self) -> None:
        if self.pos is None:
            self.pos = np.zeros(self.bins, dtype=np.int64)
        if self.neg is None:
            self.neg = np.zeros(self.bins, dtype=np.int64)

    def add(self, scores: np.ndarray, positives: np.ndarray, predicted: np.ndarray | None = None) -> None:
        """Count ``scores`` ((n,) in [0, 1], clipped) with their ``positives`` ((n,) bool) labels.

        ``predicted`` ((n,) bool, optional) is a hard decision counted exactly for ``f1``.
        """
        idx = np.clip((np.asarray(scores, dtype=np.float64) * self.bins).astype(np.int64), 0, self.bins - 1)
        positives = np.asarray(positives, dtype=bool)
        self.pos += np.bincount(idx[positives], minlength=self.bins)
        self.neg += np.bincount(idx[~positives], minlength=self.bins)
        if predicted is not None:
            predicted = np.asarray(predicted, dtype=bool)
            self.tp += int(np.count_nonzero(predicted & positives))
            self.fp += int(np.count_nonzero(predicted & ~positives))
            self.fn += int(np.count_nonzero(~predicted & positives))

    @property
    def n(self) -> int:
        """Pixels counted."""
        return int(self.pos.sum() + self.neg.sum())

    @property
    def positive_rate(self) -> float:
        """Share of positives (the AP of a constant score)."""
        return float(self.pos.sum() / self.n) if self.n else float("nan")

    def average_precision(self) -> float:
        """Step-wise AP with one threshold per bin (bin scores descending); NaN without positives."""
        keep = (self.pos + self.neg) > 0
        return average_precision_from_counts(self.pos[keep][::-1], self.neg[keep][::-1])

    def f1(self) -> float:
        """F1 = 2 TP / (2 TP + FP + FN) of the ``predicted`` masks; NaN when nothing was counted."""
        denom = 2 * self.tp + self.fp + self.fn
        return 2.0 * self.tp / denom if denom else float("nan")


# -- colour statistics -----------------------------------------------------------------------------------
COLOUR_STATS_SIZE = (320, 240)
"""(width, height) at which ``colour_stats`` measures: DRM-Net's RGB input (glaresim.drm.prepare_input)."""

_IMMERKAER_ROW = np.array([1.0, -2.0, 1.0])
"""Immerkaer's mask N = [[1,-2,1],[-2,4,-2],[1,-2,1]] is the outer product of this row with itself (the
difference of two Laplacians: it cancels every image f(x) + g(y) + a x y, so smooth structure adds little)."""


def immerkaer_sigma(gray: np.ndarray, valid: np.ndarray | None = None) -> float:
    """Standard deviation of additive white noise in ``gray``, estimated from the one image (Immerkaer 1996,
    "Fast noise variance estimation", CVIU 64(2)).

    sigma = sqrt(pi/2) / (6 (W - 2)(H - 2)) * sum_interior |I * N| with N the 3x3 mask
    [[1, -2, 1], [-2, 4, -2], [1, -2, 1]] (Immerkaer eq. 11; sum N^2 = 36, so |I * N| of Gaussian noise has
    mean 6 sigma sqrt(2/pi)).

    Args:
        gray: (H, W) uint8 or float image, H, W >= 3; units are the input's (8-bit levels for uint8).
        valid: optional (H, W) bool; only pixels whose whole 3x3 neighbourhood is valid count, and the
            sum is divided by their number instead of (W - 2)(H - 2) (e.g. the holes of colour aligned to
            depth). None: every pixel.
    Returns:
        sigma in the input's units; NaN when no pixel counts.
    Raises:
        ConfigError: ``gray`` is not 2-D, smaller than 3x3, of another dtype, or ``valid`` has another shape.
    """
    gray = np.asarray(gray)
    if gray.ndim != 2 or gray.shape[0] < 3 or gray.shape[1] < 3:
        msg = f"gray must have shape (H, W) with H, W >= 3, got {gray.shape}"
        raise ConfigError(msg, key="gray")
    if gray.dtype != np.uint8 and gray.dtype.kind != "f":
        msg = f"gray must be uint8 or float, got {gray.dtype} of shape {gray.shape}"
        raise ConfigError(msg, key="gray")
    img = gray.astype(np.float64)
    r = _IMMERKAER_ROW
    rows = r[0] * img[:-2] + r[1] * img[1:-1] + r[2] * img[2:]  # vertical second difference
    response = np.abs(r[0] * rows[:, :-2] + r[1] * rows[:, 1:-1] + r[2] * rows[:, 2:])  # (H-2, W-2)
    if valid is None:
        count = response.size
        total = float(response.sum())
    else:
        valid = np.asarray(valid, dtype=bool)
        if valid.shape != gray.shape:
            msg = f"valid must have the image's shape {gray.shape}, got {valid.shape}"
            raise ConfigError(msg, key="valid")
        inside = np.ones(response.shape, dtype=bool)
        for dy in range(3):
            for dx in range(3):
                inside &= valid[dy:dy + response.shape[0], dx:dx + response.shape[1]]
        count = int(np.count_nonzero(inside))
        total = float(response[inside].sum())
    if not count:
        return float("nan")
    return float(np.sqrt(np.pi / 2.0) * total / (6.0 * count))  # Immerkaer eq. (11)


@dataclass(frozen=True)
class ColourStats:
    """Noise and exposure of one colour image at DRM-Net's input size (``colour_stats``)."""

    immerkaer_sigma: float
    """Immerkaer noise sigma of the green channel at 320x240, 8-bit levels (NaN when no pixel counts)."""
    mean_level: float
    """Mean 8-bit level over the three channels at 320x240 (valid pixels), 0-255."""
    mean_rgb: tuple[float, float, float]
    """Mean 8-bit level per channel (R, G, B) at 320x240: far apart on a coloured scene, equal on grey."""
    pixels: int
    """Pixels at 320x240 that the mean counts."""


def colour_stats(rgb: np.ndarray, valid: np.ndarray | None = None,
                 size: tuple[int, int] = COLOUR_STATS_SIZE) -> ColourStats:
    """Immerkaer sigma (green channel) and mean level of ``rgb`` after resizing to ``size`` with cv2.INTER_AREA.

    Args:
        rgb: (H, W, 3) uint8, R, G, B.
        valid: optional (H, W) bool of the pixels that hold colour (e.g. ``rgb.any(-1)`` for colour aligned to
            depth, 0 where there is none). A resized pixel counts when all its source pixels are valid (area
            fraction 1); Immerkaer's sum needs its whole 3x3 neighbourhood so. None: every pixel.
        size: (width, height) to measure at (default 320x240, DRM-Net's input).
    Raises:
        ConfigError: ``rgb`` is not (H, W, 3) uint8 or ``valid`` has another shape.
    """
    import cv2

    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        msg = f"rgb must be uint8 of shape (H, W, 3), got {rgb.dtype} of shape {rgb.shape}"
        raise ConfigError(msg, key="rgb")
    w, h = int(size[0]), int(size[1])
    small = cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA)
    keep = None
    if valid is not None:
        valid = np.asarray(valid, dtype=bool)
        if valid.shape != rgb.shape[:2]:
            msg = f"valid must have the image's shape {rgb.shape[:2]}, got {valid.shape}"
            raise ConfigError(msg, key="valid")
        keep = cv2.resize(valid.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA) >= 1.0 - 1e-6
    sel = small.reshape(-1, 3) if keep is None else small[keep]
    pixels = int(sel.shape[0])
    mean_rgb = tuple(float(v) for v in sel.mean(axis=0)) if pixels else (float("nan"),) * 3
    return ColourStats(
        immerkaer_sigma=immerkaer_sigma(small[:, :, 1], keep),
        mean_level=float(sel.mean()) if pixels else float("nan"),
        mean_rgb=mean_rgb,  # type: ignore[arg-type]
        pixels=pixels,
    )
