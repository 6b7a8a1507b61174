"""Native-resolution refinement of DRM's R: a logistic fusion with the depth map's own local residuals.

DRM-Net sees a 320x240 copy of the frame and its R is upsampled bilinearly (paper Sec. III-B), so a single
pixel whose depth is off by a few per cent, the commonest unreliable pixel away from mirrors, is blurred
away. The depth map shows such pixels itself: its log depth departs from that of its neighbours. On the
revision-2 held-out corridors that residual alone (an 11x11 window, ``local_depth_residual_reliability``)
scores a higher AUPRC than DRM-Net, while DRM-Net knows what the residual cannot (mirror and glass regions,
range, holes nearby); the two are complementary, so the refinement fuses them:

    R = sigmoid(bias + drm_weight * logit(R_drm) + sum_k residual_weights[k] * ln(r_k / 0.02 + 1e-4)
                + log_depth_weight * ln(max(D, 0.1 m)))

with r_k = |ln D - mean ln D of the other valid pixels in a window_k x window_k window| (a relative error)
at the native resolution, and R = 0 where the depth is invalid. The six numbers are fitted by logistic
regression on the soft target (eq. 3) of training frames (``fit_refinement``; ``glaresim drm refine``), so
R keeps the meaning DRM-Net was trained for, and are stored in the weight file next to the network.
Windows are in native pixels (the matcher's noise is correlated over its census window, a fixed pixel
size): refit at another depth resolution.

Optionally (``table_bins`` > 0, ``glaresim drm refine --tables``) the logit also gets one lookup table per
pair of features, added to the linear sum above:

    z += sum_{(p, q)} T_pq[bin(f_p), bin(f_q)],  bin(f) = clip(floor((f - lo) / (hi - lo) * bins), 0, bins - 1)

with [lo, hi] each feature's 0.5-99.5 % range on the fit's pixels. The tables are fitted after the
logistic, with its logit as a fixed offset (one boosting stage, ``_fit_tables``). They add what a linear
logit cannot say: on revision-3 frames the chance that a pixel with a given residual is wrong depends on
its range and on the residuals at the other scales (a residual of 2 % means little at 5 m, where the
matcher's noise is larger, and much at 1 m). By default only the depth map's own features get tables, not
logit R_drm: tables on the network's R fitted the emulator better and real glass worse. The model card's
figures say what they are worth (models/card-notes.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from glaresim.dataset.provenance import dataset_record
from glaresim.errors import ConfigError

__all__ = ["NativeRefinement", "fit_refinement", "local_log_residual", "refine_directory", "refinement_features",
           "scaled_window_px"]

RESIDUAL_SCALE = 0.02
"""Relative residual the features are measured in (the eq. 2 tolerance, 2 %)."""
_EPS_LOGIT = 1e-4
_EPS_RES = 1e-4
_DEPTH_FLOOR_M = 0.1


def scaled_window_px(window_px: int, from_width_px: int, to_width_px: int) -> int:
    """A window side of a frame ``from_width_px`` wide for a frame ``to_width_px`` wide, the same field of
    view: the nearest odd size (an even product rounding up), at least 3."""
    factor = float(to_width_px) / float(from_width_px)
    return max(3, 2 * math.floor(int(window_px) * factor / 2.0) + 1)


def _log_depth(depth_m: np.ndarray, dtype: type) -> tuple[np.ndarray, np.ndarray]:
    """(ln D where valid else 0, validity as 0/1) in ``dtype``; invalid = 0 or non-finite."""
    d = np.asarray(depth_m, dtype=dtype)
    v = d > 0  # NaN compares False; +inf is caught below
    v &= np.isfinite(d)
    log_d = np.log(np.where(v, d, 1.0))
    return log_d, v.astype(dtype)


def _residual(log_d: np.ndarray, v: np.ndarray, window_px: int) -> np.ndarray:
    """|ln D - mean ln D of the other valid pixels in the window|, 0 without such pixels (dtype of log_d)."""
    import cv2

    if window_px < 3 or window_px % 2 == 0:
        msg = f"window_px must be an odd number >= 3, got {window_px}"
        raise ValueError(msg)
    box = {"ddepth": -1, "ksize": (window_px, window_px), "normalize": False, "borderType": cv2.BORDER_CONSTANT}
    # in place: this runs three times per frame at the native resolution
    others = cv2.boxFilter(v, **box)
    others -= v
    keep = v * (others > 0.5)
    np.maximum(others, 1.0, out=others)
    r = cv2.boxFilter(log_d, **box)
    r -= log_d
    r /= others
    r -= log_d
    np.abs(r, out=r)
    r *= keep
    return r


def local_log_residual(depth_m: np.ndarray, window_px: int) -> np.ndarray:
    """|ln D - mean ln D over the other valid pixels of the window| per pixel, (H, W) float64.

    Args:
        depth_m: (H, W) z-depth, metres, 0 (or non-finite) = invalid.
        window_px: odd window side, native pixels.
    Returns:
        (H, W) float64 relative residual; 0 where the depth is invalid or no other pixel of the window
        is valid. Equals ``glaresim.drm.evaluate.local_depth_residual_reliability``'s r (zero padding).
    """
    return _residual(*_log_depth(depth_m, np.float64), window_px)


def _logit(r_drm: np.ndarray, dtype: type) -> np.ndarray:
    r = np.clip(np.asarray(r_drm, dtype=dtype), 0.0, 1.0)
    return np.log((r + _EPS_LOGIT) / (1.0 - r + _EPS_LOGIT))


def _feature_terms(r_drm: np.ndarray, depth_m: np.ndarray, windows_px: Sequence[int], dtype: type):
    """The features one at a time, in ``refinement_features`` order: logit R_drm, ln(r_k / 0.02 + 1e-4)
    per window, ln max(D, 0.1 m); ``dtype`` float64 for the fit, float32 for ``apply`` (3x faster)."""
    log_d, v = _log_depth(depth_m, dtype)
    yield _logit(r_drm, dtype)
    for window in windows_px:
        res = _residual(log_d, v, int(window))
        res *= dtype(1.0 / RESIDUAL_SCALE)
        res += dtype(_EPS_RES)
        yield np.log(res, out=res)
    yield np.maximum(log_d, dtype(np.log(_DEPTH_FLOOR_M)))


def refinement_features(r_drm: np.ndarray, depth_m: np.ndarray, windows_px: Sequence[int]) -> np.ndarray:
    """(H, W, 2 + len(windows_px)) float64 features: logit R_drm, ln(r_k / 0.02 + 1e-4) per window, ln D."""
    return np.stack(list(_feature_terms(r_drm, depth_m, windows_px, np.float64)), axis=-1)


@dataclass(frozen=True)
class NativeRefinement:
    """Fitted fusion of DRM's upsampled R with native log-depth residuals (module docstring)."""

    windows_px: tuple[int, ...] = (5, 11, 21)
    """Residual window sides, native pixels (odd)."""
    bias: float = 0.0
    """Logit offset."""
    drm_weight: float = 1.0
    """Weight of logit(R_drm) (1 and nothing else: R = R_drm)."""
    residual_weights: tuple[float, ...] = (0.0, 0.0, 0.0)
    """Weight of ln(r_k / 0.02 + 1e-4) per window (negative: a larger residual, a lower R)."""
    log_depth_weight: float = 0.0
    """Weight of ln(max(D, 0.1 m))."""
    table_bins: int = 0
    """Bins per feature of the pair tables (0: no tables, the logistic alone)."""
    table_ranges: tuple[tuple[float, float], ...] = ()
    """(lo, hi) of each feature, in ``refinement_features`` order, that its bins split evenly."""
    table_pairs: tuple[tuple[int, int], ...] = ()
    """Feature index pairs (p, q) with a table, p < q."""
    tables: tuple[tuple[float, ...], ...] = ()
    """Per pair, table_bins x table_bins logit terms, row-major: [bin(f_p) * table_bins + bin(f_q)]."""
    fit: Mapping[str, Any] = field(default_factory=dict)
    """Provenance of the fit: data, frames, pixels, target, native size."""

    def __post_init__(self) -> None:
        if not self.windows_px or any(int(w) < 3 or int(w) % 2 == 0 for w in self.windows_px):
            msg = f"NativeRefinement.windows_px must be odd sizes >= 3, got {self.windows_px}"
            raise ConfigError(msg, key="windows_px")
        if len(self.residual_weights) != len(self.windows_px):
            msg = (f"NativeRefinement needs one residual weight per window, got {len(self.residual_weights)} "
                   f"for {len(self.windows_px)} windows")
            raise ConfigError(msg, key="residual_weights")
        values = [self.bias, self.drm_weight, self.log_depth_weight, *self.residual_weights]
        if not all(np.isfinite(float(x)) for x in values):
            msg = f"NativeRefinement weights must be finite, got {values}"
            raise ConfigError(msg)
        self._check_tables()
        if self.table_bins:
            lo = np.array([r[0] for r in self.table_ranges], np.float32)
            hi = np.array([r[1] for r in self.table_ranges], np.float32)
            arrays = (lo, (np.float32(self.table_bins) / (hi - lo)).astype(np.float32),
                      np.array(self.table_pairs, np.int64).reshape(-1, 2), np.array(self.tables, np.float32))
            for a in arrays:
                a.setflags(write=False)
            object.__setattr__(self, "_table_arrays", arrays)
            object.__setattr__(self, "_dense_table", _dense_table(self))

    @property
    def n_features(self) -> int:
        """Number of features: logit R_drm, one residual per window, ln D."""
        return 2 + len(self.windows_px)

    def _check_tables(self) -> None:
        bins, n = int(self.table_bins), self.n_features
        if bins == 0:
            if self.table_ranges or self.table_pairs or self.tables:
                msg = "NativeRefinement has table_ranges, table_pairs or tables but table_bins 0"
                raise ConfigError(msg, key="table_bins")
            return
        if not 2 <= bins <= 256:  # the kernel keeps bins as uint8
            msg = f"NativeRefinement.table_bins must be 0 or 2-256, got {self.table_bins}"
            raise ConfigError(msg, key="table_bins")
        if len(self.table_ranges) != n or any(len(r) != 2 or not float(r[0]) < float(r[1])
                                              or not np.isfinite(np.asarray(r, float)).all()
                                              for r in self.table_ranges):
            msg = f"NativeRefinement.table_ranges must be {n} finite (lo, hi) with lo < hi, got {self.table_ranges}"
            raise ConfigError(msg, key="table_ranges")
        if len(self.tables) != len(self.table_pairs) or not self.table_pairs:
            msg = (f"NativeRefinement needs one table per pair, at least one; got {len(self.tables)} tables for "
                   f"{len(self.table_pairs)} pairs")
            raise ConfigError(msg, key="tables")
        for p, q in self.table_pairs:
            if not 0 <= int(p) < int(q) < n:
                msg = f"NativeRefinement.table_pairs must be (p, q) with 0 <= p < q < {n}, got {(p, q)}"
                raise ConfigError(msg, key="table_pairs")
        for t in self.tables:
            if len(t) != bins * bins or not np.isfinite(np.asarray(t, float)).all():
                raise ConfigError(f"NativeRefinement tables must hold {bins * bins} finite values each", key="tables")

    def scaled_to_width(self, width_px: int) -> NativeRefinement:
        """This refinement for frames ``width_px`` wide: windows scaled by width / the fit's native width (the
        nearest odd size, an even product rounding up, >= 3), weights unchanged, so a window covers the same
        field of view; itself when the fit recorded no native size or the width is the fit's."""
        size = self.fit.get("native_size")
        if not size or int(size[0]) == int(width_px):
            return self
        windows = tuple(scaled_window_px(w, size[0], width_px) for w in self.windows_px)
        return replace(self, windows_px=windows, fit={**self.fit, "scaled_from_width": int(size[0]),
                                                      "scaled_to_width": int(width_px)})

    @property
    def weights(self) -> np.ndarray:
        """Feature weights in ``refinement_features`` order (without the bias)."""
        return np.array([self.drm_weight, *self.residual_weights, self.log_depth_weight], dtype=np.float64)

    def apply(self, r_drm: np.ndarray, depth_m: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
        """Refined (H, W) float32 R in [0, 1] from DRM's native R and the native depth; 0 where invalid.

        Args:
            r_drm: (H, W) DRM R at the native resolution (``native_reliability``'s output).
            depth_m: (H, W) z-depth, metres, 0 = invalid.
            valid: (H, W) bool validity (default: depth > 0 and R_drm > 0, the pixels DRM kept).
        """
        r_drm = np.asarray(r_drm)
        depth_m = np.asarray(depth_m)
        if r_drm.shape != depth_m.shape or r_drm.ndim != 2:
            msg = f"r_drm and depth_m must be (H, W) of one shape, got {r_drm.shape} and {depth_m.shape}"
            raise ValueError(msg)
        if valid is None:
            valid = (np.nan_to_num(depth_m) > 0) & (r_drm > 0)
        valid = np.asarray(valid, dtype=bool)
        if valid.shape != r_drm.shape:
            msg = f"valid must be (H, W) like r_drm {r_drm.shape}, got {valid.shape}"
            raise ValueError(msg)
        return _apply_float32(self, r_drm, depth_m, valid)

    def to_dict(self) -> dict:
        """JSON-serialisable form (stored in a weight file's ``refinement`` metadata)."""
        d = asdict(self)
        d["windows_px"] = [int(w) for w in self.windows_px]
        d["residual_weights"] = [float(w) for w in self.residual_weights]
        d["fit"] = dict(self.fit)
        if not self.table_bins:  # a logistic alone keeps the six-number form older readers know
            for key in ("table_bins", "table_ranges", "table_pairs", "tables"):
                d.pop(key)
        else:
            d["table_ranges"] = [[float(a), float(b)] for a, b in self.table_ranges]
            d["table_pairs"] = [[int(a), int(b)] for a, b in self.table_pairs]
            d["tables"] = [[float(v) for v in t] for t in self.tables]
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> NativeRefinement:
        """Inverse of ``to_dict``; raises KeyError/TypeError/ValueError on a malformed dict."""
        return cls(
            windows_px=tuple(int(w) for w in d["windows_px"]),
            bias=float(d["bias"]),
            drm_weight=float(d["drm_weight"]),
            residual_weights=tuple(float(w) for w in d["residual_weights"]),
            log_depth_weight=float(d["log_depth_weight"]),
            table_bins=int(d.get("table_bins", 0)),
            table_ranges=tuple((float(a), float(b)) for a, b in d.get("table_ranges", ())),
            table_pairs=tuple((int(a), int(b)) for a, b in d.get("table_pairs", ())),
            tables=tuple(tuple(float(v) for v in t) for t in d.get("tables", ())),
            fit=dict(d.get("fit") or {}),
        )


def _apply_float32(ref: NativeRefinement, r_drm: np.ndarray, depth_m: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """``NativeRefinement.apply``: the fit's features in float32 (``_feature_terms``), weighted and summed in
    ``weights`` order, with their element-wise arithmetic fused per pixel (``_refine_kernels``): the same bits
    as the whole-frame NumPy sequence it replaced (about 70 passes), in 0.71x its time at 848x480 (6.4 against
    9.0 ms, median of 30 calls each in one process, 2 cores)."""
    import cv2

    from glaresim.drm import _refine_kernels as kernels

    f32 = np.float32
    shape = r_drm.shape
    n = r_drm.size

    def flat(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(a).reshape(n)

    valid = flat(valid)
    tabled = bool(ref.table_bins)
    # with tables every feature is kept (rows of ``feats``) for the table lookups; without, one buffer serves
    feats = np.zeros((ref.n_features if tabled else 1, n), f32)
    v, log_d, logit = np.zeros(n, f32), np.zeros(n, f32), feats[0]
    kernels.prepare(flat(r_drm), flat(depth_m), valid, f32(_EPS_LOGIT), v, log_d, logit)
    np.log(log_d, out=log_d)
    np.log(logit, out=logit)
    z = np.zeros(n, f32)
    kernels.weighted_start(f32(ref.bias), f32(ref.drm_weight), logit, z)
    for k, (window, weight) in enumerate(zip(ref.windows_px, ref.residual_weights, strict=True)):
        res = feats[1 + k] if tabled else logit  # without tables: logit's buffer, free now
        box = {"ddepth": -1, "ksize": (int(window), int(window)), "normalize": False,
               "borderType": cv2.BORDER_CONSTANT}
        kernels.residual_argument(log_d, v, flat(cv2.boxFilter(log_d.reshape(shape), **box)),
                                  flat(cv2.boxFilter(v.reshape(shape), **box)), f32(1.0 / RESIDUAL_SCALE),
                                  f32(_EPS_RES), res)
        np.log(res, out=res)
        kernels.weighted_add(f32(weight), res, z)
    if tabled:
        np.maximum(log_d, f32(np.log(_DEPTH_FLOOR_M)), out=feats[-1])
        if ref._dense_table is not None:
            kernels.add_dense_table(feats, *ref._table_arrays[:2], *ref._dense_table, np.int64(ref.table_bins), z)
        else:
            kernels.add_tables(feats, *ref._table_arrays, z)
    kernels.add_log_depth_and_negate(f32(ref.log_depth_weight), log_d, f32(np.log(_DEPTH_FLOOR_M)), z)
    np.exp(z, out=z)
    out = np.zeros(n, f32)
    kernels.sigmoid_where(valid, z, out)
    return out.reshape(shape)


def _logistic_fit(x: np.ndarray, y: np.ndarray, ridge: float = 1e-6, iters: int = 100) -> np.ndarray:
    """Newton-Raphson (IRLS) for sigmoid(w0 + x w) ~ y with y in [0, 1] (cross-entropy); returns w."""
    mu, sd = x.mean(0), x.std(0)
    sd = np.where(sd > 0, sd, 1.0)
    a = np.c_[np.ones(len(x)), (x - mu) / sd]
    w = np.zeros(a.shape[1])
    for _ in range(iters):
        p = 1.0 / (1.0 + np.exp(-np.clip(a @ w, -60.0, 60.0)))
        grad = a.T @ (p - y)
        hess = (a * (p * (1.0 - p))[:, None]).T @ a + ridge * len(x) * np.eye(len(w))
        step = np.linalg.solve(hess, grad)
        w -= step
        if np.abs(step).max() < 1e-9:
            break
    coef = w[1:] / sd
    return np.r_[w[0] - float(coef @ mu), coef]


DENSE_TABLE_MAX_CELLS = 1 << 16
"""Largest dense table (bins ** tabled features) the pair tables are summed into for ``apply`` (256 KB)."""


def _dense_table(ref: NativeRefinement) -> tuple[np.ndarray, np.ndarray] | None:
    """(tabled feature indices ascending (k,) int64, their pair tables summed in pair order into one
    float32 table over all k bins, C order) when it has at most ``DENSE_TABLE_MAX_CELLS`` cells, else None.

    One lookup per pixel instead of one per pair: 0.23-0.27x the time of the pair-by-pair kernel for the
    shipped 6 tables over 4 features at 848x480 (2026-12-24)."""
    features = sorted({int(i) for pair in ref.table_pairs for i in pair})
    bins, k = int(ref.table_bins), len(features)
    if bins**k > DENSE_TABLE_MAX_CELLS:
        return None
    axis = {f: i for i, f in enumerate(features)}
    dense = np.zeros((bins,) * k, np.float32)
    for (p, q), values in zip(ref.table_pairs, ref.tables, strict=True):
        shape = [1] * k
        shape[axis[int(p)]] = shape[axis[int(q)]] = bins
        dense = dense + np.asarray(values, np.float32).reshape(bins, bins).reshape(shape)
    out = (np.array(features, np.int64), np.ascontiguousarray(dense.ravel(), np.float32))
    for a in out:
        a.setflags(write=False)
    return out


TABLE_RANGE_QUANTILES = (0.005, 0.995)
"""Quantiles of each feature on the fit's pixels that bound its table bins."""


def _table_bins_of(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, bins: int) -> np.ndarray:
    """(N, F) int64 bin of each feature, as ``_refine_kernels.add_tables`` computes it (float32)."""
    f32 = np.float32
    inv = (f32(bins) / (hi.astype(f32) - lo.astype(f32))).astype(f32)
    t = (x.astype(f32) - lo.astype(f32)) * inv
    t = np.where(t > 0, t, f32(0.0))
    return np.minimum(t, f32(bins - 1)).astype(np.int64)


def _fit_tables(x: np.ndarray, y: np.ndarray, offset: np.ndarray, bins: int, features: Sequence[int], seed: int,
                epochs: int = 4, batch: int = 16384, lr: float = 0.03, min_steps: int = 400,
                ridge: float = 1e-4) -> tuple[tuple[tuple[float, float], ...], tuple[tuple[int, int], ...],
                                              tuple[tuple[float, ...], ...]]:
    """Pair tables over the pairs of ``features`` (indices into x's columns) on top of a fixed logit
    ``offset``: (ranges of every feature, pairs, tables), fitted by Adam (NumPy, so the
    same bits on any thread count: the gradient's scatter-add is ``np.bincount``) on the cross-entropy of
    sigmoid(offset + sum of table terms) against ``y`` in [0, 1], with a small L2 on the table values (empty
    cells stay 0); ``epochs`` passes, more when that is under ``min_steps`` steps (a small fit set)."""
    import itertools

    lo, hi = np.quantile(x, TABLE_RANGE_QUANTILES, axis=0)
    hi = np.where(hi > lo, hi, lo + 1e-3)
    pairs = tuple(itertools.combinations(sorted({int(f) for f in features}), 2))
    b = _table_bins_of(x, lo, hi, bins)
    cells = bins * bins
    index = np.stack([k * cells + b[:, p] * bins + b[:, q] for k, (p, q) in enumerate(pairs)], axis=1)
    values = np.zeros(len(pairs) * cells)
    m, v = np.zeros_like(values), np.zeros_like(values)
    beta1, beta2, eps = 0.9, 0.999, 1e-8
    rng = np.random.default_rng(seed)
    step = 0
    per_epoch = -(-len(y) // batch)
    for _ in range(max(epochs, -(-min_steps // per_epoch))):
        order = rng.permutation(len(y))
        for start in range(0, len(y), batch):
            pick = order[start:start + batch]
            idx = index[pick]
            logit = offset[pick] + values[idx].sum(axis=1)
            d_logit = (1.0 / (1.0 + np.exp(-np.clip(logit, -60.0, 60.0))) - y[pick]) / len(pick)
            grad = np.bincount(idx.ravel(), weights=np.repeat(d_logit, len(pairs)), minlength=values.size)
            grad += 2.0 * ridge * values / values.size
            step += 1
            m = beta1 * m + (1.0 - beta1) * grad
            v = beta2 * v + (1.0 - beta2) * grad * grad
            values -= lr * (m / (1.0 - beta1**step)) / (np.sqrt(v / (1.0 - beta2**step)) + eps)
    ranges = tuple((float(a), float(c)) for a, c in zip(lo, hi, strict=True))
    return ranges, pairs, tuple(tuple(float(t) for t in row) for row in values.reshape(len(pairs), cells))


def fit_refinement(
    items: Iterable[Mapping[str, Any]],
    predict: Callable[[Mapping[str, Any]], torch.Tensor],
    windows_px: Sequence[int] = (5, 11, 21),
    *,
    pixels_per_frame: int = 20000,
    target: str = "soft",
    seed: int = 0,
    table_bins: int = 0,
    table_features: Sequence[int] | None = None,
    provenance: Mapping[str, Any] | None = None,
) -> NativeRefinement:
    """Fit a ``NativeRefinement`` on dataset items at their native resolution.

    Args:
        items: ``glaresim.dataset`` torch items at native size (``rgb``, ``depth_m``, ``valid``,
            ``reliability_soft``, ``reliability_binary``), never the frames it will be judged on.
        predict: item -> (1, 1, H, W) DRM R at native resolution, unrefined.
        windows_px: residual windows (odd, native pixels).
        pixels_per_frame: valid pixels sampled per frame (uniformly, seeded).
        target: 'soft' (eq. 3, default: R keeps DRM-Net's meaning) or 'binary' (eq. 2).
        seed: pixel sampling seed (and the table fit's).
        table_bins: > 0: also fit pair tables with that many bins per feature (module docstring), after
            the logistic and with its logit held fixed; 0: the logistic alone.
        table_features: the features (``refinement_features`` indices) whose pairs get tables; None = all
            but logit R_drm (0), i.e. the residuals and ln D: tables on the network's R fitted the emulator
            better and real ClearGrasp glass worse (models/card-notes.md).
        provenance: extra fields for ``fit`` (data set paths...).
    Raises:
        ConfigError (a ValueError) with ``key`` naming the argument: an unknown target ('target'),
            table_bins outside 0 and 2-256 ('tables'), fewer than two table features or one out of range
            ('table_features'), a window that is not odd and >= 3 ('windows'), no valid pixels ('datasets').
    """
    if target not in ("soft", "binary"):
        msg = f"target must be 'soft' or 'binary', got {target!r}"
        raise ConfigError(msg, key="target")
    if not (table_bins == 0 or 2 <= table_bins <= 256):
        msg = f"table_bins must be 0 (no tables) or 2-256, got {table_bins}"
        raise ConfigError(msg, key="tables")
    for window_px in windows_px:
        if window_px < 3 or window_px % 2 == 0:
            msg = f"window_px must be an odd number >= 3, got {window_px}"
            raise ConfigError(msg, key="windows")
    n_feat = 2 + len(windows_px)
    features = tuple(range(1, n_feat)) if table_features is None else tuple(int(f) for f in table_features)
    if table_bins and (len(set(features)) < 2 or not all(0 <= f < n_feat for f in features)):
        msg = f"table_features must name at least two of the features 0-{n_feat - 1}, got {list(features)}"
        raise ConfigError(msg, key="table_features")
    rng = np.random.default_rng(seed)
    xs, ys = [], []
    frames, size = 0, None
    for item in items:
        with torch.inference_mode():
            r = predict(item)[0, 0].numpy()
        depth = item["depth_m"][0].numpy()
        valid = (item["valid"][0].numpy() > 0) & (r > 0)
        key = "reliability_soft" if target == "soft" else "reliability_binary"
        y = item[key][0].numpy()[valid].astype(np.float64)
        if y.size == 0:
            continue
        feats = refinement_features(r, np.where(valid, depth, 0.0), windows_px)[valid]
        pick = rng.choice(y.size, size=min(y.size, pixels_per_frame), replace=False)
        xs.append(feats[pick])
        ys.append(y[pick])
        frames += 1
        size = [int(depth.shape[1]), int(depth.shape[0])]
    if not xs:
        msg = "fit_refinement got no valid pixels"
        raise ConfigError(msg, key="datasets")
    x, y = np.concatenate(xs), np.concatenate(ys)
    w = _logistic_fit(x, y)
    n = len(windows_px)
    tables: dict[str, Any] = {}
    if table_bins:
        # the offset as apply computes it: float32 features, weighted and summed in order
        offset = np.full(len(y), np.float32(w[0]), np.float32)
        for k in range(x.shape[1]):
            offset += np.float32(w[1 + k]) * x[:, k].astype(np.float32)
        ranges, pairs, values = _fit_tables(x, y, offset, int(table_bins), features, seed)
        tables = {"table_bins": int(table_bins), "table_ranges": ranges, "table_pairs": pairs, "tables": values}
    return NativeRefinement(
        windows_px=tuple(int(k) for k in windows_px),
        bias=float(w[0]),
        drm_weight=float(w[1]),
        residual_weights=tuple(float(v) for v in w[2:2 + n]),
        log_depth_weight=float(w[2 + n]),
        **tables,
        fit={"frames": frames, "pixels": len(y), "target": target, "native_size": size, "seed": seed,
             **dict(provenance or {})},
    )


def refine_directory(
    model_path: str | Path | None,
    dataset_dirs: Sequence[str | Path],
    windows_px: Sequence[int] = (5, 11, 21),
    *,
    every: int = 1,
    pixels_per_frame: int = 20000,
    target: str = "soft",
    seed: int = 0,
    table_bins: int = 0,
    table_features: Sequence[int] | None = None,
) -> NativeRefinement:
    """Fit a ``NativeRefinement`` of a weight file's network on data set folders at native size
    (``glaresim drm refine``); store it with ``glaresim.drm.weights.set_refinement``.

    R_drm is the network's upsampled R alone (``Reliability(model_path, refine=False)``), whatever the file
    already holds. ``fit`` records the folders (resolved) and ``every`` beside ``fit_refinement``'s fields.

    Args:
        model_path: DRM weights (None: the shipped ones).
        dataset_dirs: folders readable by ``glaresim.dataset.DRMDataset`` of TRAINING frames (never the ones
            the result is judged on).
        windows_px, pixels_per_frame, target, seed, table_bins, table_features: as ``fit_refinement``.
        every: use every k-th frame of each folder.
    Raises:
        ConfigError: as ``fit_refinement``, no folder ('datasets'), or ``every`` / ``pixels_per_frame`` < 1.
        DatasetError: a folder is missing or corrupt.
        ModelError: the weight file is missing or corrupt.
    """
    from glaresim.dataset import DRMDataset
    from glaresim.drm.infer import Reliability

    if not dataset_dirs:
        msg = "no dataset folder given"
        raise ConfigError(msg, key="datasets")
    if every < 1 or pixels_per_frame < 1:
        msg = f"every and pixels_per_frame must be >= 1, got {every} and {pixels_per_frame}"
        raise ConfigError(msg, key="every")
    rel = Reliability(model_path, refine=False)
    sets = [DRMDataset(d, size=None) for d in dataset_dirs]
    items = (ds[i] for ds in sets for i in range(0, len(ds), every))

    def predict(item: Mapping[str, Any]) -> torch.Tensor:
        return rel.predict(item["rgb"][None], item["depth_m"][None], item["delta_depth_m"][None], refine=False)

    return fit_refinement(items, predict, windows_px, pixels_per_frame=pixels_per_frame, target=target, seed=seed,
                          table_bins=table_bins, table_features=table_features,
                          provenance={"datasets": [dataset_record(d) for d in dataset_dirs], "every": every})
