"""A plain numpy implementation of the same costmap update, as a reference for the numba kernels.

Same classification, same float64 arithmetic in the same order, same integer line traversal as
``glaresim.costmap.kernels``; a test checks that both give the same map, and the benchmark times both.
"""

from __future__ import annotations

import numpy as np

from glaresim.costmap.kernels import END_EXCLUSIVE, END_INCLUSIVE, RULES
from glaresim.costmap.layer import FrameEvidence, LocalCostmap, frame_arrays
from glaresim.frame import Intrinsics, check_pose

__all__ = ["NumpyCostmap", "evidence_numpy", "update_cells_numpy"]


def evidence_numpy(depth_m: np.ndarray, rel: np.ndarray | None, intr: np.ndarray, T: np.ndarray,
                   grid: np.ndarray, params: np.ndarray, shape: tuple[int, int],
                   stride: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[int, int], np.ndarray]:
    """Per-cell obstacle evidence and the cells cleared by rays, vectorised.

    Args: as ``kernels.accumulate_frame`` (``rel`` None = w 1).
    Returns:
        mark_sum (X, Y) float64, mark_cnt (X, Y) int32, free (X, Y) bool, camera cell (i, j), free_w (X, Y)
        float32 (largest R of the rays crossing each cell).
    """
    nx, ny = shape
    fx, fy, cx, cy = intr
    ox, oy, res = grid
    z_min, z_max, mark_r, clear_r, d_min, d_max, tau = params
    c_x, c_y, c_z = T[0, 3], T[1, 3], T[2, 3]
    h, w = depth_m.shape
    vs = np.arange(0, h, stride)
    us = np.arange(0, w, stride)
    d = depth_m[np.ix_(vs, us)].astype(np.float64)
    ok = d >= d_min
    if rel is not None:  # the gate: a pixel with R <= tau_R gives no evidence at all
        ok &= rel[np.ix_(vs, us)].astype(np.float64) > tau
    vv, uu = np.nonzero(ok)
    d = d[ok]
    yn = (vs[vv] - cy) / fy
    xn = (us[uu] - cx) / fx
    ax = T[0, 1] * yn + T[0, 2]
    ay = T[1, 1] * yn + T[1, 2]
    az = T[2, 1] * yn + T[2, 2]
    dx = (ax + xn * T[0, 0]) * d
    dy = (ay + xn * T[1, 0]) * d
    wz = (az + xn * T[2, 0]) * d + c_z
    wx, wy = dx + c_x, dy + c_y
    r2 = dx * dx + dy * dy
    inv_res = 1.0 / res
    is_mark = (d <= d_max) & (wz >= z_min) & (wz <= z_max) & (r2 <= mark_r * mark_r)

    mark_sum = np.zeros(shape, dtype=np.float64)
    mark_cnt = np.zeros(shape, dtype=np.int32)
    mi = np.floor((wx - ox) * inv_res).astype(np.int64)
    mj = np.floor((wy - oy) * inv_res).astype(np.int64)
    wgt = rel[np.ix_(vs, us)][ok].astype(np.float64) if rel is not None else np.ones_like(d)
    sel = is_mark & (mi >= 0) & (mi < nx) & (mj >= 0) & (mj < ny)
    flat = mi[sel] * ny + mj[sel]
    mark_sum.ravel()[:] = np.bincount(flat, weights=wgt[sel], minlength=nx * ny)
    mark_cnt.ravel()[:] = np.bincount(flat, minlength=nx * ny)

    free = np.zeros(shape, dtype=bool)
    free_w = np.zeros(shape, dtype=np.float32)
    ci, cj = int(np.floor((c_x - ox) / res)), int(np.floor((c_y - oy) / res))
    if not (0 <= ci < nx and 0 <= cj < ny and 0.0 <= c_z <= z_max):
        return mark_sum, mark_cnt, free, (-1, -1), free_w
    t = np.ones_like(d)
    if c_z > 0.0:
        below = wz < 0.0
        t[below] = np.minimum(t[below], c_z / (c_z - wz[below]))
    t_ground = t.copy()
    if c_z < z_max:
        above = wz > z_max
        t[above] = np.minimum(t[above], (z_max - c_z) / (wz[above] - c_z))
    far = r2 > clear_r * clear_r
    t[far] = np.minimum(t[far], clear_r / np.sqrt(r2[far]))
    lo_x, hi_x = ox, ox + nx * res * (1.0 - 1e-12)
    lo_y, hi_y = oy, oy + ny * res * (1.0 - 1e-12)
    ex, ey = c_x + t * dx, c_y + t * dy
    with np.errstate(divide="ignore", invalid="ignore"):
        for sel_out, bound, delta, c0 in ((ex < lo_x, lo_x, dx, c_x), (ex > hi_x, hi_x, dx, c_x),
                                          (ey < lo_y, lo_y, dy, c_y), (ey > hi_y, hi_y, dy, c_y)):
            t[sel_out] = np.minimum(t[sel_out], (bound - c0) / delta[sel_out])
    ex, ey = c_x + t * dx, c_y + t * dy
    ei = np.clip(np.floor((ex - ox) * inv_res).astype(np.int64), 0, nx - 1)
    ej = np.clip(np.floor((ey - oy) * inv_res).astype(np.int64), 0, ny - 1)
    floor_end = (wz < z_min) & (t == t_ground)
    bits = np.where((is_mark & (t == 1.0)) | floor_end, END_EXCLUSIVE, END_INCLUSIVE).astype(np.uint8)
    ends = np.zeros(nx * ny, dtype=np.uint8)
    np.bitwise_or.at(ends, ei * ny + ej, bits)
    end_w = np.zeros(nx * ny, dtype=np.float32)
    np.maximum.at(end_w, ei * ny + ej, wgt.astype(np.float32))
    cells = np.nonzero(ends)[0]
    ei, ej, b = cells // ny, cells % ny, ends[cells]
    di, dj = ei - ci, ej - cj
    adi, adj = np.abs(di), np.abs(dj)
    n = np.maximum(adi, adj)
    count = np.where((b & END_INCLUSIVE) != 0, n + 1, n)
    ray = np.repeat(np.arange(len(cells)), count)
    k = np.arange(ray.size) - np.repeat(np.cumsum(count) - count, count)
    nr, adir, adjr = n[ray], adi[ray], adj[ray]
    si, sj = np.where(di[ray] >= 0, 1, -1), np.where(dj[ray] >= 0, 1, -1)
    nsafe = np.maximum(nr, 1)
    major_i = adir >= adjr
    ii = np.where(major_i, ci + si * k, ci + si * ((2 * k * adir + nr) // (2 * nsafe)))
    jj = np.where(major_i, cj + sj * ((2 * k * adjr + nr) // (2 * nsafe)), cj + sj * k)
    free[ii, jj] = True
    np.maximum.at(free_w, (ii, jj), end_w[cells][ray])
    return mark_sum, mark_cnt, free, (ci, cj), free_w


def update_cells_numpy(mark_sum: np.ndarray, mark_cnt: np.ndarray, free: np.ndarray, free_w: np.ndarray,
                       prob: np.ndarray, known: np.ndarray, occupied: np.ndarray, streak: np.ndarray, lam: float,
                       rule: int, confirm_frames: int, t_on: float, t_off: float) -> None:
    """Vectorised ``kernels.update_cells`` (same rules, in place)."""
    lam32 = np.float32(lam)
    one = np.float32(1.0)
    log_lam = np.log(max(lam, 1e-30))
    hit = mark_cnt > 0
    seen_free = free & ~hit
    streak[hit] += 1
    streak[seen_free] = 0
    apply = hit & (streak >= confirm_frames)
    w = (mark_sum[apply] / mark_cnt[apply]).astype(np.float32)
    p = prob[apply]
    if rule == 1:
        prob[apply] = lam32 * p + (one - lam32) * w  # paper eq. (1), obs = 1
    else:
        full = lam32 * p + (one - lam32)  # eq. (1), w = 1
        if rule == 2:
            prob[apply] = full
        else:
            keep = np.exp(w.astype(np.float64) * log_lam).astype(np.float32)
            prob[apply] = np.where(w >= one, full, one - (one - p) * keep)
    pf, wf = prob[seen_free], free_w[seen_free]
    if rule == 0:
        keep = np.exp(wf.astype(np.float64) * log_lam).astype(np.float32)
        prob[seen_free] = np.where(wf < one, pf * keep, lam32 * pf)
    else:
        prob[seen_free] = lam32 * pf  # paper eq. (1), obs = 0
    observed = hit | seen_free
    known |= observed
    p = prob[observed]
    occupied[observed] = np.where(occupied[observed], p >= t_off, p >= t_on)  # hysteresis


class NumpyCostmap(LocalCostmap):
    """``LocalCostmap`` with the per-frame update done by the numpy reference instead of numba."""

    def update(self, depth_m: np.ndarray, intrinsics: Intrinsics, T_world_from_camera: np.ndarray,
               reliability: np.ndarray | None = None, *, follow: bool = True,
               timestamp_s: float | None = None) -> FrameEvidence:
        """Same contract as ``LocalCostmap.update``."""
        depth_m = np.asarray(depth_m, dtype=np.float32)
        T = check_pose(T_world_from_camera)
        if follow or self.spec is None:
            self.recenter((T[0, 3], T[1, 3]))
        intr, T64, grid, params = frame_arrays(intrinsics, T, self.spec, self.config)
        rel = None if reliability is None else np.asarray(reliability, dtype=np.float32)
        mark_sum, mark_cnt, free, cell, free_w = evidence_numpy(depth_m, rel, intr, T64, grid, params,
                                                                self.prob.shape, self.stride)
        c = self.config
        lam = self.step_forgetting(timestamp_s)
        update_cells_numpy(mark_sum, mark_cnt, free, free_w, self.prob, self.known, self.occupied, self.streak,
                           lam, RULES[c.update_rule], self.confirm_frames, c.t_on, c.t_off)
        return FrameEvidence(mark_sum, mark_cnt, free, cell, free_w)
