"""Numba kernels of ``NativeRefinement.apply``: the element-wise arithmetic of its features fused per pixel.

Private: ``glaresim.drm.refine`` documents the features. Each kernel does, in float32 and in the same order,
the operations that the NumPy sequence it replaces did (no fastmath, so no fused multiply-adds or
reassociation): the refined R is the same to the bit. The logarithms, the exponential and the box filters
stay with NumPy and OpenCV, whose results these kernels would not reproduce exactly. Arrays are flat (N,)
views of C-contiguous (H, W) frames; the loops are branch-free so that they vectorise. Single-threaded: with
``prange`` rows the refinement at 848x480 took 5.3 ms in one run and 12.2 ms in two others on 2 cores (the
box filters between the kernels have OpenCV's own threads); serial, 6.4-6.6 ms in three.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def prepare(r_drm, depth_m, valid, eps_logit, v_out, x_out, ratio_out):
    """Validity, the argument of ln D and that of logit R_drm.

    ``valid`` (bool) is where the caller keeps the pixel; of those, the depth counts where it is > 0 and
    finite. Writes ``v_out`` = 1 / 0 (float32) there, ``x_out`` = D there else 1, and ``ratio_out`` =
    (r + eps) / (1 - r + eps) with r = R_drm clipped to [0, 1] (NaN stays NaN, as ``np.clip``).
    """
    one = np.float32(1.0)
    zero = np.float32(0.0)
    inf = np.float32(np.inf)
    for i in range(valid.shape[0]):
        d = np.float32(depth_m[i])
        d = d if valid[i] else zero
        ok = (d > zero) & (d < inf)  # d > 0 and finite (NaN fails both)
        v_out[i] = one if ok else zero
        x_out[i] = d if ok else one
        r = np.float32(r_drm[i])
        r = zero if r < zero else r
        r = one if r > one else r
        ratio_out[i] = (r + eps_logit) / ((one - r) + eps_logit)


@njit(cache=True)
def residual_argument(log_d, v, box_log_d, box_v, scale, eps, out):
    """ln's argument of one residual feature: |(box(ln D) - ln D) / max(box(v) - v, 1) - ln D| x keep x scale
    + eps, keep = 1 where the pixel and at least one other pixel of its window are valid (else 0)."""
    one = np.float32(1.0)
    half = np.float32(0.5)
    zero = np.float32(0.0)
    for i in range(v.shape[0]):
        vv = v[i]
        ld = log_d[i]
        others = box_v[i] - vv
        keep = vv * (one if others > half else zero)
        others = one if others < one else others
        r = box_log_d[i] - ld
        r = r / others
        r = r - ld
        r = abs(r)
        r = r * keep
        r = r * scale
        out[i] = r + eps


@njit(cache=True)
def weighted_start(bias, weight, term, z_out):
    """z = bias + weight x term (the first feature), float32."""
    for i in range(term.shape[0]):
        z_out[i] = bias + weight * term[i]


@njit(cache=True)
def weighted_add(weight, term, z):
    """z += weight x term (float32, in place)."""
    for i in range(term.shape[0]):
        z[i] = z[i] + weight * term[i]


@njit(cache=True)
def add_log_depth_and_negate(weight, log_d, log_floor, z):
    """z <- -clip(z + weight x max(ln D, floor), -60, 60) in place (the last feature, then the exponent)."""
    lo = np.float32(-60.0)
    hi = np.float32(60.0)
    for i in range(z.shape[0]):
        ld = log_d[i]
        t = z[i] + weight * (ld if ld > log_floor else log_floor)
        t = lo if t < lo else t
        t = hi if t > hi else t
        z[i] = -t


@njit(cache=True)
def sigmoid_where(valid, exp_neg_z, out):
    """1 / (1 + exp(-z)) where ``valid``, else 0 (float32)."""
    one = np.float32(1.0)
    zero = np.float32(0.0)
    for i in range(valid.shape[0]):
        s = one / (one + exp_neg_z[i])
        out[i] = s if valid[i] else zero


@njit(cache=True, inline="always")
def _bin(x, lo, inv_width, top):
    """A feature value's table bin as float32: clip((x - lo) x inv_width, 0, top), NaN to 0 (floor it to get
    the bin; ``refine._table_bins_of`` is the NumPy twin)."""
    t = (x - lo) * inv_width
    t = t if t > np.float32(0.0) else np.float32(0.0)  # NaN fails the test: bin 0
    return t if t < top else top


@njit(cache=True)
def add_tables(feats, lo, inv_width, pairs, tables, z):
    """z += sum over pairs (p, q) of tables[k, bin_p * bins + bin_q], bin_f = clip(floor((f - lo_f) x
    inv_width_f), 0, bins - 1) (NaN to bin 0); ``feats`` (F, N) float32, ``tables`` (P, bins x bins).

    The bins first, one feature at a time (a branch-free loop that vectorises), then the table terms pair by
    pair in pair order (each table, bins x bins floats, stays in the L1 cache; per pixel with all pairs in
    the inner loop took 2.5x as long)."""
    n_feat, n = feats.shape
    bins = np.int64(np.sqrt(tables.shape[1]) + 0.5)
    top = np.float32(bins - 1)
    b = np.zeros((n_feat, n), np.uint8)  # bins <= 256 (NativeRefinement checks)
    for f in range(n_feat):
        lo_f, inv_f = lo[f], inv_width[f]
        row, out = feats[f], b[f]
        for i in range(n):
            out[i] = np.uint8(_bin(row[i], lo_f, inv_f, top))
    for k in range(pairs.shape[0]):
        bp, bq, table = b[pairs[k, 0]], b[pairs[k, 1]], tables[k]
        for i in range(n):
            z[i] = z[i] + table[np.int64(bp[i]) * bins + np.int64(bq[i])]


@njit(cache=True)
def add_dense_table(feats, lo, inv_width, features, table, bins, z):
    """z += table[index], index the C-order position of (bin_f for f in ``features``) in a bins ** k table
    (``refine._dense_table``: the pair tables summed into one); bins as in ``add_tables``."""
    n = z.shape[0]
    top = np.float32(bins - 1)
    index = np.zeros(n, np.int32)
    for j in range(features.shape[0]):
        f = features[j]
        lo_f, inv_f = lo[f], inv_width[f]
        row = feats[f]
        for i in range(n):
            index[i] = index[i] * np.int32(bins) + np.int32(_bin(row[i], lo_f, inv_f, top))
    for i in range(n):
        z[i] = z[i] + table[index[i]]
