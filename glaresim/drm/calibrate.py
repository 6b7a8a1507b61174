"""Calibrated DRM reliability: R as the probability that a pixel is reliable (paper eq. 2).

RGF's update (``glaresim.costmap``) reads R_t as P(pixel reliable), the binary target of eq. (2): valid
depth within 2 % of the truth. DRM-Net is trained on the soft target (eq. 3) and its native refinement
on a logistic fit, so the final R ranks pixels well but need not be that probability. A
``ReliabilityCalibration`` is a monotone non-decreasing map R -> P(reliable | R), fitted by isotonic
regression (pool-adjacent-violators, PAV) on valid pixels of frames the network was not trained on,
stored in the weight file (``glaresim.drm.weights.set_calibration``) and applied by ``Reliability``
after the refinement. Being monotone it keeps the order of pixels, so AUPRC moves only where PAV pools
pixels to one value.

How well R is calibrated is measured by the expected calibration error over equal-width bins of R,

    ECE = sum_b (n_b / n) |mean R in b - share of reliable pixels in b|,

and shown as a reliability diagram (observed share against mean R per bin; the diagonal is perfect).
Both count valid pixels only: where the depth is invalid R = 0 by construction and the target is 0.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from glaresim.dataset.provenance import dataset_record
from glaresim.errors import ConfigError

__all__ = [
    "ECE_BINS",
    "FIT_BINS",
    "ReliabilityCalibration",
    "ReliabilityHistogram",
    "WeightFileCalibration",
    "calibrate_directory",
    "calibrate_weight_file",
    "expected_calibration_error",
    "fit_calibration",
    "plot_calibration_fit",
    "plot_reliability_diagram",
    "reliability_diagram",
]

ECE_BINS = 15
"""Equal-width bins of R for the ECE and the reliability diagram (a common choice in the literature)."""
FIT_BINS = 1000
"""Quantile bins the pixels are pooled into before PAV (millions of pixels, about 1000 distinct R levels)."""
_KNOT_TOL = 1e-12
"""A knot this close to the line through its neighbours carries no information and is dropped."""


def _as_knots(values: Any, key: str) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in np.asarray(values, dtype=np.float64).reshape(-1))
    except (TypeError, ValueError) as err:
        msg = f"calibration key {key!r} must be a list of numbers ({err})"
        raise ConfigError(msg, key=key) from err
    if np.ndim(values) != 1:
        msg = f"calibration key {key!r} must be a flat list of numbers, got shape {np.shape(values)}"
        raise ConfigError(msg, key=key)
    return out


LUT_SIZE = 65536
"""Steps of the lookup table ``ReliabilityCalibration.apply`` reads (R quantised to 1 / 65536; 256 KiB)."""


@dataclass(frozen=True)
class ReliabilityCalibration:
    """Monotone map from the final R to P(reliable), piecewise linear between knots (module docstring).

    Below ``x[0]`` and above ``x[-1]`` the end values hold (``np.interp``); R = 0 (invalid depth) stays 0.
    """

    x: tuple[float, ...]
    """Knot positions in R, strictly increasing, in [0, 1]."""
    y: tuple[float, ...]
    """P(reliable) at the knots, non-decreasing, in [0, 1]."""
    fit: Mapping[str, Any] = field(default_factory=dict)
    """Provenance of the fit: frames, pixels, target, ECE before/after, diagrams, data sets, scenes."""
    by_width: Mapping[int, ReliabilityCalibration] = field(default_factory=dict)
    """Maps fitted on frames of one width in pixels (``glaresim drm calibrate --per-width``), used instead
    of this one for frames of exactly that width: R after the size-scaled refinement is not equally
    confident at every size (the map fitted at 424x240 leaves an ECE of 0.067 at 848x480). The shipped
    weights have none: at 848x480 RGF's tau_R gate did better on the uncalibrated R (models/card-notes.md)."""

    def __post_init__(self) -> None:
        x, y = _as_knots(self.x, "x"), _as_knots(self.y, "y")
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "y", y)
        if not x or len(x) != len(y):
            msg = f"calibration needs as many 'y' as 'x' knots, at least one; got {len(x)} and {len(y)}"
            raise ConfigError(msg, key="y")
        xa, ya = np.asarray(x), np.asarray(y)
        for key, a in (("x", xa), ("y", ya)):
            if not (np.isfinite(a).all() and (a >= 0.0).all() and (a <= 1.0).all()):
                msg = f"calibration key {key!r} must hold finite numbers in [0, 1], got {a.tolist()}"
                raise ConfigError(msg, key=key)
        if (np.diff(xa) <= 0).any():
            msg = f"calibration key 'x' must increase strictly, got {xa.tolist()}"
            raise ConfigError(msg, key="x")
        if (np.diff(ya) < 0).any():
            msg = f"calibration key 'y' must not decrease (the map is monotone), got {ya.tolist()}"
            raise ConfigError(msg, key="y")
        if not isinstance(self.fit, Mapping):
            msg = f"calibration key 'fit' must be a dict, got {type(self.fit).__name__}"
            raise ConfigError(msg, key="fit")
        if not isinstance(self.by_width, Mapping):
            msg = f"calibration key 'by_width' must be a dict, got {type(self.by_width).__name__}"
            raise ConfigError(msg, key="by_width")
        by_width = {}
        for width, cal in self.by_width.items():
            try:
                w = int(width)
            except (TypeError, ValueError):
                w = 0
            if w < 1 or str(w) != str(width).strip():
                msg = f"calibration key 'by_width' needs widths in pixels (integers >= 1), got {width!r}"
                raise ConfigError(msg, key="by_width")
            if not isinstance(cal, ReliabilityCalibration) or cal.by_width:
                msg = f"calibration 'by_width' entry {w} must be a calibration without maps of its own"
                raise ConfigError(msg, key="by_width")
            by_width[w] = cal
        object.__setattr__(self, "by_width", dict(sorted(by_width.items())))
        # the map sampled at LUT_SIZE + 1 points of [0, 1]: on a 848x480 frame np.interp took 5.4 ms and the
        # table 3.0 ms (both under load), and the two differ by at most the map's rise over 1 / (2 LUT_SIZE) of R
        lut = np.interp(np.linspace(0.0, 1.0, LUT_SIZE + 1), xa, ya).astype(np.float32)
        lut[0] = 0.0  # R = 0 is invalid depth (R in (0, 0.5 / LUT_SIZE) rounds here too: negligible)
        object.__setattr__(self, "_lut", lut)

    def for_width(self, width_px: int) -> ReliabilityCalibration:
        """The map for frames ``width_px`` wide: its own map if ``by_width`` has one, else this one."""
        return self.by_width.get(int(width_px), self)

    def with_width(self, width_px: int, calibration: ReliabilityCalibration) -> ReliabilityCalibration:
        """A copy whose frames ``width_px`` wide use ``calibration`` (its own ``by_width`` is dropped)."""
        own = ReliabilityCalibration(x=calibration.x, y=calibration.y, fit=calibration.fit)
        return replace(self, by_width={**dict(self.by_width), int(width_px): own})

    def apply(self, r: np.ndarray) -> np.ndarray:
        """Calibrated R of any shape, float32 in [0, 1]; pixels with R <= 0 or NaN (invalid depth) stay 0.

        This map for every size; ``apply_native`` picks the map of a frame's width."""
        scaled = np.asarray(r, dtype=np.float32) * np.float32(LUT_SIZE)
        scaled += np.float32(0.5)
        np.fmax(scaled, 0.0, out=scaled)  # fmax/fmin turn NaN into the bound: NaN -> 0
        np.fmin(scaled, LUT_SIZE, out=scaled)
        return self._lut[scaled.astype(np.int32)]

    def apply_native(self, r: np.ndarray) -> np.ndarray:
        """``apply`` with the map of R's width (its last axis): ``for_width(r.shape[-1])``."""
        r = np.asarray(r)
        return self.for_width(r.shape[-1]).apply(r)

    def apply_exact(self, r: np.ndarray) -> np.ndarray:
        """``apply`` by exact interpolation between the knots (slower; for checks)."""
        r = np.asarray(r)
        out = np.interp(r, self.x, self.y).astype(np.float32)
        out[~(r > 0)] = 0.0  # also NaN
        return out

    def to_dict(self) -> dict:
        """JSON-serialisable form (stored in a weight file's ``calibration`` metadata)."""
        d = {"x": list(self.x), "y": list(self.y), "fit": dict(self.fit)}
        if self.by_width:  # absent when empty: files written before per-width maps stay byte-identical
            d["by_width"] = {str(w): cal.to_dict() for w, cal in self.by_width.items()}
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ReliabilityCalibration:
        """Inverse of ``to_dict``; raises ConfigError (a ValueError) naming the missing or bad key."""
        if not isinstance(d, Mapping):
            msg = f"calibration must be a JSON object with 'x' and 'y' knots, got {type(d).__name__}"
            raise ConfigError(msg)
        for key in ("x", "y"):
            if key not in d:
                msg = f"calibration has no {key!r} knots"
                raise ConfigError(msg, key=key)
        by_width = d.get("by_width") or {}
        if not isinstance(by_width, Mapping):
            msg = f"calibration key 'by_width' must be a JSON object, got {type(by_width).__name__}"
            raise ConfigError(msg, key="by_width")
        return cls(x=d["x"], y=d["y"], fit=d.get("fit") or {},
                   by_width={w: cls.from_dict(c) for w, c in by_width.items()})


def _flat(r: np.ndarray, reliable: np.ndarray, weights: np.ndarray | None) -> tuple[np.ndarray, ...]:
    """(r, target, weights) as flat float64 arrays of one length, checked."""
    r = np.asarray(r, dtype=np.float64).reshape(-1)
    y = np.asarray(reliable, dtype=np.float64).reshape(-1)
    w = np.ones_like(r) if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)
    if not r.size == y.size == w.size:
        msg = f"r, reliable and weights must have one size, got {r.size}, {y.size} and {w.size}"
        raise ValueError(msg)
    if not (np.isfinite(r).all() and (r >= 0).all() and (r <= 1).all()):
        msg = "r must hold finite values in [0, 1]"
        raise ValueError(msg)
    if not (np.isfinite(y).all() and (y >= 0).all() and (y <= 1).all()):
        msg = "reliable must be the eq. 2 target (0/1) or a soft target in [0, 1]"
        raise ValueError(msg)
    if not (np.isfinite(w).all() and (w >= 0).all()):
        msg = "weights must be finite and >= 0"
        raise ValueError(msg)
    return r, y, w


class ReliabilityHistogram:
    """Streaming sums per equal-width R bin (count, sum R, sum target) for the ECE and the diagram.

    Bin b holds b / bins <= R < (b + 1) / bins; the last also R = 1. Feed valid pixels only.
    """

    def __init__(self, bins: int = ECE_BINS) -> None:
        if int(bins) < 1:
            msg = f"bins must be >= 1, got {bins}"
            raise ConfigError(msg, key="bins")
        self.bins = int(bins)
        self.count = np.zeros(self.bins)
        self.sum_r = np.zeros(self.bins)
        self.sum_reliable = np.zeros(self.bins)

    def add(self, r: np.ndarray, reliable: np.ndarray, weights: np.ndarray | None = None) -> None:
        """Add pixels: R in [0, 1], target (0/1 or soft) and optional weights, arrays of one size."""
        r, y, w = _flat(r, reliable, weights)
        idx = np.minimum((r * self.bins).astype(np.int64), self.bins - 1)
        self.count += np.bincount(idx, w, minlength=self.bins)
        self.sum_r += np.bincount(idx, w * r, minlength=self.bins)
        self.sum_reliable += np.bincount(idx, w * y, minlength=self.bins)

    @property
    def n(self) -> float:
        """Pixels (total weight) added."""
        return float(self.count.sum())

    def ece(self) -> float:
        """Expected calibration error, sum_b (n_b / n) |mean R_b - observed_b|; NaN without pixels."""
        if self.n <= 0:
            return float("nan")
        return float(np.abs(self.sum_r - self.sum_reliable).sum() / self.n)

    def rows(self) -> list[dict]:
        """One dict per bin: ``lo``, ``hi``, ``count``, ``mean_predicted`` and ``observed_frequency``
        (None for an empty bin)."""
        out = []
        for b in range(self.bins):
            c = float(self.count[b])
            out.append({
                "lo": b / self.bins, "hi": (b + 1) / self.bins, "count": c,
                "mean_predicted": float(self.sum_r[b] / c) if c > 0 else None,
                "observed_frequency": float(self.sum_reliable[b] / c) if c > 0 else None,
            })
        return out


def expected_calibration_error(r: np.ndarray, reliable: np.ndarray, bins: int = ECE_BINS,
                               weights: np.ndarray | None = None) -> float:
    """ECE of R against the target over ``bins`` equal-width bins, weighted by pixel count.

    Args:
        r: R in [0, 1] of valid pixels, any shape.
        reliable: the eq. 2 target (1 reliable, 0 not) or a soft target in [0, 1], same size.
        bins: number of equal-width bins on [0, 1].
        weights: optional per-pixel weights, same size.
    Returns:
        ECE in [0, 1]; NaN without pixels.
    """
    hist = ReliabilityHistogram(bins)
    hist.add(r, reliable, weights)
    return hist.ece()


def reliability_diagram(r: np.ndarray, reliable: np.ndarray, bins: int = ECE_BINS,
                        weights: np.ndarray | None = None) -> list[dict]:
    """Rows of the reliability diagram (``ReliabilityHistogram.rows``) of R against the target."""
    hist = ReliabilityHistogram(bins)
    hist.add(r, reliable, weights)
    return hist.rows()


def _pav(y: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pool-adjacent-violators: the non-decreasing fit of ``y`` (weights ``w``); (block values, block
    start indices). Equal neighbours are pooled too (fewer knots, the same fit)."""
    vals: list[float] = []
    wts: list[float] = []
    starts: list[int] = []
    for i, (yi, wi) in enumerate(zip(y.tolist(), w.tolist(), strict=True)):
        vals.append(yi)
        wts.append(wi)
        starts.append(i)
        while len(vals) > 1 and vals[-2] >= vals[-1]:
            wv = wts[-2] + wts[-1]
            vals[-2] = (vals[-2] * wts[-2] + vals[-1] * wts[-1]) / wv
            wts[-2] = wv
            del vals[-1], wts[-1], starts[-1]
    return np.asarray(vals), np.asarray(starts, dtype=np.int64)


def _removal_costs(kx: np.ndarray, ky: np.ndarray, bx: np.ndarray, cum_w: np.ndarray) -> np.ndarray:
    """Cost of dropping each interior knot: its distance from the line through its neighbours times the
    pixel weight between those neighbours (about the weighted change of the map)."""
    x0, x1, x2 = kx[:-2], kx[1:-1], kx[2:]
    y0, y1, y2 = ky[:-2], ky[1:-1], ky[2:]
    line = y0 + (y2 - y0) * (x1 - x0) / (x2 - x0)
    between = cum_w[np.searchsorted(bx, x2, side="right")] - cum_w[np.searchsorted(bx, x0, side="left")]
    return np.abs(y1 - line) * between


def _reduce_knots(kx: np.ndarray, ky: np.ndarray, bx: np.ndarray, bw: np.ndarray,
                  max_knots: int) -> tuple[np.ndarray, np.ndarray]:
    """Drop knots on the line through their neighbours, then the cheapest ones until ``max_knots`` remain
    (a subset of a monotone sequence stays monotone)."""
    cum_w = np.r_[0.0, np.cumsum(bw)]
    if len(kx) > 2:
        x0, x1, x2 = kx[:-2], kx[1:-1], kx[2:]
        y0, y2 = ky[:-2], ky[2:]
        line_dev = np.abs(ky[1:-1] - (y0 + (y2 - y0) * (x1 - x0) / (x2 - x0)))
        keep = np.r_[True, line_dev > _KNOT_TOL, True]
        kx, ky = kx[keep], ky[keep]
    while len(kx) > max_knots:
        drop = 1 + int(np.argmin(_removal_costs(kx, ky, bx, cum_w)))
        kx, ky = np.delete(kx, drop), np.delete(ky, drop)
    return kx, ky


def fit_calibration(
    r: np.ndarray,
    reliable: np.ndarray,
    weights: np.ndarray | None = None,
    max_knots: int = 64,
    *,
    fit_bins: int = FIT_BINS,
    provenance: Mapping[str, Any] | None = None,
) -> ReliabilityCalibration:
    """Isotonic (PAV) calibration of R against the reliability target on valid pixels.

    Pixels are pooled into ``fit_bins`` quantile bins of R (ties never split), PAV runs on the bin means,
    each pooled block gives a knot at its first and last bin's mean R, and the knots are thinned to
    ``max_knots`` by dropping those whose removal changes the map least over the pixels.

    Args:
        r: R in [0, 1] (the final R, after the refinement), any shape; pixels with R <= 0 are taken as
            invalid depth and left out (``apply`` keeps them at 0).
        reliable: the eq. 2 target (1 reliable, 0 unreliable) or a soft target in [0, 1], same size.
        weights: optional per-pixel weights, same size.
        max_knots: most knots kept (>= 2).
        fit_bins: quantile bins before PAV.
        provenance: extra fields for ``fit`` (frames, data sets...).
    Returns:
        The calibration; ``fit`` holds ``pixels``, ``ece_before`` / ``ece_after`` and ``diagram_before`` /
        ``diagram_after`` (``ECE_BINS`` bins, on these pixels: in-sample), ``knots`` and ``fit_bins``.
    Raises:
        ValueError: no valid pixel, bad values or sizes.
        ConfigError (a ValueError): ``max_knots`` < 2 or ``fit_bins`` < 1 (key 'max_knots' / 'fit_bins').
    """
    if int(max_knots) < 2 or int(fit_bins) < 1:
        msg = f"max_knots must be >= 2 and fit_bins >= 1, got {max_knots} and {fit_bins}"
        raise ConfigError(msg, key="max_knots" if int(max_knots) < 2 else "fit_bins")
    r, y, w = _flat(r, reliable, weights)
    keep = (r > 0) & (w > 0)
    r, y, w = r[keep], y[keep], w[keep]
    if r.size == 0:
        msg = "fit_calibration got no valid pixels (R > 0 with weight > 0)"
        raise ValueError(msg)
    edges = np.unique(np.quantile(r, np.linspace(0.0, 1.0, int(fit_bins) + 1)[1:-1]))
    idx = np.searchsorted(edges, r, side="right")  # bin k: edges[k-1] <= r < edges[k]
    n_bins = len(edges) + 1
    bw = np.bincount(idx, w, minlength=n_bins)
    bx = np.bincount(idx, w * r, minlength=n_bins)
    by = np.bincount(idx, w * y, minlength=n_bins)
    full = bw > 0
    bw, bx, by = bw[full], bx[full] / bw[full], by[full] / bw[full]
    values, starts = _pav(by, bw)
    ends = np.r_[starts[1:] - 1, len(bx) - 1]
    kx = np.column_stack([bx[starts], bx[ends]]).reshape(-1)
    ky = np.repeat(values, 2)
    single = np.column_stack([np.ones(len(starts), bool), ends > starts]).reshape(-1)
    kx, ky = _reduce_knots(kx[single], ky[single], bx, bw, int(max_knots))
    cal = ReliabilityCalibration(x=np.clip(kx, 0.0, 1.0), y=np.clip(ky, 0.0, 1.0))
    before, after = ReliabilityHistogram(), ReliabilityHistogram()
    before.add(r, y, w)
    after.add(cal.apply(r), y, w)
    fit = {"pixels": int(r.size), "ece_before": before.ece(), "ece_after": after.ece(),
           "diagram_before": before.rows(), "diagram_after": after.rows(), "knots": len(cal.x),
           "fit_bins": int(fit_bins), **dict(provenance or {})}
    return replace(cal, fit=fit)


def _evenly(n: int, k: int | None) -> list[int]:
    """``k`` indices spread evenly over range(n) (all of them if k is None or >= n)."""
    if k is None or k >= n:
        return list(range(n))
    return sorted({int(i) for i in np.linspace(0, n - 1, max(int(k), 1)).round()})


def calibrate_directory(
    model_path: str | Path | None,
    dataset_dirs: Sequence[str | Path],
    *,
    frames: int | None = None,
    target: str = "binary",
    pixels_per_frame: int = 20000,
    seed: int = 0,
    max_knots: int = 64,
    backend: str = "auto",
    skip_train_scenes: bool = True,
) -> ReliabilityCalibration:
    """Fit a ``ReliabilityCalibration`` of a weight file's final R on data set folders at native size.

    R is what ``Reliability(model_path)`` gives without a calibration: the network, upsampled, then the
    weight file's refinement (``Reliability``'s default ``refine='scaled'``; ``fit['after_refinement']``: True
    when it applied to every frame, False when not, None without one). Frames of scenes the weights were trained
    on (their ``info['train_scenes']``, ``spec/seedN``) are skipped, so passing the training folder fits on
    its validation split; a separate held-out folder is used whole.

    Args:
        model_path: DRM weights (None: the shipped ones).
        dataset_dirs: folders readable by ``glaresim.dataset.DRMDataset``.
        frames: use at most this many frames, spread evenly over the selection (None: all).
        target: 'binary' (eq. 2, default: R becomes P(reliable)) or 'soft' (eq. 3).
        pixels_per_frame: valid pixels sampled per frame (uniformly, seeded).
        seed: pixel sampling seed.
        max_knots: most knots of the map.
        backend: ``Reliability`` backend.
        skip_train_scenes: leave out frames of the weights' training scenes (False: use every frame).
    Raises:
        DatasetError: a folder is missing or corrupt.
        ConfigError: no folder, an unknown target, bad counts, or no frame left after skipping training scenes.
        ModelError: the weight file is missing or corrupt.
    """
    import torch

    from glaresim.dataset import DRMDataset
    from glaresim.drm.infer import Reliability
    from glaresim.errors import ConfigError

    if target not in ("binary", "soft"):
        msg = f"target must be 'binary' or 'soft', got {target!r}"
        raise ConfigError(msg, key="target")
    if not dataset_dirs:
        msg = "no dataset folder given"
        raise ConfigError(msg, key="datasets")
    if pixels_per_frame < 1 or (frames is not None and frames < 1):
        msg = f"pixels_per_frame and frames must be >= 1, got {pixels_per_frame} and {frames}"
        raise ConfigError(msg, key="frames")
    rel = Reliability(model_path, backend=backend, calibrate=False)
    train_scenes = set(rel.info.info.get("train_scenes") or []) if skip_train_scenes and rel.info else set()
    sets = [DRMDataset(d, size=None) for d in dataset_dirs]
    picked, skipped = [], 0
    for ds in sets:
        for i, rec in enumerate(ds.reader.records):
            scene = f"{rec.scene}/seed{rec.seed}"
            if scene in train_scenes:
                skipped += 1
            else:
                picked.append((ds, i, scene))
    if not picked:
        msg = (f"all {skipped} frames belong to scenes the weights were trained on; pass the validation "
               "split's folder or a held-out data set")
        raise ConfigError(msg, key="datasets")
    picked = [picked[k] for k in _evenly(len(picked), frames)]
    rng = np.random.default_rng(seed)
    key = "reliability_binary" if target == "binary" else "reliability_soft"
    rs, ys, sizes, refined = [], [], set(), set()
    for ds, i, _ in picked:
        item = ds[i]
        with torch.inference_mode():
            r = rel.predict(item["rgb"][None], item["depth_m"][None], item["delta_depth_m"][None])[0, 0].numpy()
        valid = (item["valid"][0].numpy() > 0) & (r > 0)
        y = item[key][0].numpy()[valid]
        h, w = r.shape
        sizes.add((w, h))
        refined.add(rel.refines(h, w))
        if y.size == 0:
            continue
        pick = rng.choice(y.size, size=min(y.size, pixels_per_frame), replace=False)
        rs.append(r[valid][pick])
        ys.append(y[pick])
    if not rs:
        msg = f"no valid pixels in the {len(picked)} frames picked"
        raise ConfigError(msg, key="datasets")
    try:
        return fit_calibration(np.concatenate(rs), np.concatenate(ys), max_knots=max_knots, provenance={
            "frames": len(rs), "target": target, "datasets": [dataset_record(d) for d in dataset_dirs],
            "scenes": sorted({s for _, _, s in picked}), "skipped_train_frames": skipped,
            "pixels_per_frame": int(pixels_per_frame), "seed": int(seed),
            "native_sizes": sorted([list(s) for s in sizes]),
            "after_refinement": None if rel.refinement is None else sorted(refined) == [True],
        })
    except ValueError as err:
        raise ConfigError(str(err), key="datasets") from err


@dataclass(frozen=True)
class WeightFileCalibration:
    """What ``calibrate_weight_file`` fitted and what to store in the weight file."""

    fitted: ReliabilityCalibration
    """The map fitted on the data (its ``fit``: frames, pixels, ECE and diagrams before and after)."""
    stored: ReliabilityCalibration
    """The calibration to store: ``fitted``, or for a per-width fit the file's general one with ``fitted`` as
    the map of ``width``."""
    width: int | None = None
    """The frames' width of a per-width fit; None for a general map."""


def calibrate_weight_file(model_path: str | Path | None, dataset_dirs: Sequence[str | Path], *,
                          per_width: bool = False, **options: Any) -> WeightFileCalibration:
    """``calibrate_directory(model_path, dataset_dirs, **options)``, as ``glaresim drm calibrate`` stores it:
    a general map, or with ``per_width`` a map for the frames' one width kept beside the file's general
    calibration (``ReliabilityCalibration.with_width``; a map of that width is replaced). Store ``stored``
    with ``glaresim.drm.weights.set_calibration``.

    Raises:
        ConfigError: as ``calibrate_directory``; ``per_width`` on a file without a general calibration (``path``
            = the weight file), checked before any fit, or on frames of several widths ('datasets').
        DatasetError, ModelError: as ``calibrate_directory``.
    """
    from glaresim.drm.weights import default_model_path, load_model
    from glaresim.errors import ConfigError

    general = None
    if per_width:
        general = load_model(model_path)[1].calibration
        if general is None:
            msg = "--per-width needs a general calibration in the weight file first (run without --per-width)"
            raise ConfigError(msg, path=model_path if model_path is not None else default_model_path())
    fitted = calibrate_directory(model_path, dataset_dirs, **options)
    if general is None:
        return WeightFileCalibration(fitted, fitted)
    widths = sorted({w for w, _ in fitted.fit["native_sizes"]})
    if len(widths) != 1:
        msg = f"--per-width needs frames of one width, got widths {widths}"
        raise ConfigError(msg, key="datasets")
    return WeightFileCalibration(fitted, general.with_width(widths[0], fitted), widths[0])


def plot_calibration_fit(calibration: ReliabilityCalibration, path: str | Path) -> Path:
    """The reliability diagram of a fitted calibration's frames before and after it (from its ``fit``), as a
    PNG at ``path``; returns the path."""
    fit = calibration.fit
    return plot_reliability_diagram({"before": fit["diagram_before"], "after": fit["diagram_after"]}, path,
                                    title=f"calibration frames ({fit['frames']}), {fit['target']} target")


def plot_reliability_diagram(rows_by_label: Mapping[str, Sequence[Mapping[str, Any]]], path: str | Path,
                             title: str | None = None) -> Path:
    """Write a reliability diagram PNG: observed share of reliable pixels against mean R per bin for each
    label (top, with the diagonal), pixel count per bin (bottom, log scale). Returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(5.5, 6.5), sharex=True,
                                      gridspec_kw={"height_ratios": [3, 1]})
    top.plot([0, 1], [0, 1], color="0.6", linestyle="--", linewidth=1, label="perfect")
    for label, rows in rows_by_label.items():
        full = [row for row in rows if row.get("count") and row.get("mean_predicted") is not None]
        if not full:
            continue
        mean = [row["mean_predicted"] for row in full]
        line = top.plot(mean, [row["observed_frequency"] for row in full], marker="o", markersize=3,
                        label=str(label))[0]
        bottom.step([row["lo"] for row in rows] + [rows[-1]["hi"]],
                    [row["count"] or 0 for row in rows] + [rows[-1]["count"] or 0], where="post",
                    color=line.get_color())
    top.set_xlim(0.0, 1.0)
    top.set_ylim(0.0, 1.0)
    top.set_ylabel("observed share reliable (eq. 2)")
    top.legend(loc="upper left", fontsize=8)
    if title:
        top.set_title(title, fontsize=10)
    bottom.set_yscale("log")
    bottom.set_xlabel("R (mean per bin)")
    bottom.set_ylabel("pixels")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
