"""numba kernels of the TSDF map backend (``glaresim.costmap.tsdf``): projective integration, decay, 2-D slice.

The volume is dense, (n, n, nz) float32 TSDF and weight, stored as a ring buffer in x and y: local column
(i, j) of the window lives at storage (i + si0) mod n, (j + sj0) mod n, so scrolling the window by whole
cells moves no voxel (``TsdfCostmap.recenter`` clears the storage rows that enter). z holds only the layers
of the height band, since the 2-D slice reads nothing else and each voxel's update depends only on its own
position and its pixel (projective integration: voxels never interact).

The integration follows nvblox's ``UpdateTsdfVoxelFunctor`` (../shared/NVBLOX.md): every voxel in the
view is projected into the depth image, looks up one pixel (nearest or floor), and with m the pixel's
depth, z the voxel's camera z and d = m - z:

1. m invalid (0, NaN, below ``depth_min_m``): nothing;
2. d < -tau: nothing (occluded);
3. a gated pixel (R <= tau_R): nothing ('skip'), or only carving: nothing while d < +tau ('carve', nvblox's
   masked-pixel rule);
4. else w = weight(m, z, tau) (x R when the reliability weights), D <- (d w + D W) / (w + W) clipped to
   +-tau (Open3D's convention instead clips d first), W <- min(W + w, max_weight).

A voxel whose weight w is 0 is not touched (nvblox's inverse-square weight is 0 at d = -tau).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["GATED", "PIXEL", "WEIGHTING", "decay_volume", "integrate_frame", "slice_columns", "weight_of"]

WEIGHTING = {
    "constant": 0,
    "constant_dropoff": 1,
    "inverse_square": 2,
    "inverse_square_dropoff": 3,
    "inverse_square_tsdf_distance_penalty": 4,
    "linear_with_max": 5,
}
"""nvblox's weighting modes by name (``TsdfConfig.weighting``)."""

PIXEL = {"nearest": 0, "floor": 1}
"""Pixel lookup of a projected voxel: nvblox's nearest pixel, or Open3D's floor (``TsdfConfig.pixel``)."""

GATED = {"skip": 0, "carve": 1}
"""What a gated pixel (R <= tau_R) does (``TsdfConfig.gated``)."""

_Z_MIN_M = 1e-6
"""nvblox rejects voxels with camera z below this (behind or at the camera)."""


@njit(cache=True)
def weight_of(mode, m, z, tau):
    """nvblox's measurement weight of a voxel at camera z for a pixel depth m (truncation tau)."""
    d = m - z
    if mode == 0:  # constant
        return 1.0
    if mode == 1 or mode == 3:  # constant_dropoff, or the dropoff factor of inverse_square_dropoff
        if z <= m:
            drop = 1.0
        elif -d > tau:
            drop = 0.0
        else:
            drop = (tau + d) / tau
        if mode == 1:
            return drop
    if mode == 5:  # linear_with_max
        return 1.0 if z <= 1.0 else 1.0 / z
    # inverse_square and its variants
    if z <= 0.01:
        inv = 1.0
    elif -d >= tau:
        inv = 0.0
    else:
        inv = 1.0 / (z * z)
    if mode == 3:
        return inv * drop
    if mode == 4:  # inverse_square_tsdf_distance_penalty (the RealSense example's)
        return inv * (0.1 if abs(d) >= tau else 1.0)
    return inv


@njit(cache=True)
def _interval(a, b, lo, hi):
    """Intersect [lo, hi] with {k : a + b k >= 0}."""
    if b > 0.0:
        lo = max(lo, -a / b)
    elif b < 0.0:
        hi = min(hi, -a / b)
    elif a < 0.0:
        hi = lo - 1.0
    return lo, hi


@njit(cache=True)
def integrate_frame(depth_m, rel, use_rel, intr, T_cw, params, modes, si0, sj0, tsdf, weight, stamp, col_seen,
                    frame_id):
    """Integrate one depth image into the volume, projectively, in place.

    Args:
        depth_m: (H, W) float32 z-depth, metres, 0 = invalid.
        rel: (H, W) float32 reliability R in [0, 1] (read only when ``use_rel``).
        intr: (4,) float64 fx_px, fy_px, cx_px, cy_px.
        T_cw: (4, 4) float64 camera-from-world.
        params: (9,) float64 ox_m, oy_m (window origin), voxel_m, z0_m (world z of layer 0's sample), sample
            offset (0.5: voxel centres, 0: lattice points), tau_m, max_integration_distance_m (inf = none),
            max_weight (inf = no cap), and (10,) tau_r (as float32), depth_min_m.
        modes: (5,) int64 weighting (``WEIGHTING``), pixel (``PIXEL``), gated (``GATED``), weight_by_r (0/1),
            clip_measurement (0: nvblox clips the fused value, 1: Open3D clips d first).
        si0, sj0: storage offsets of local column (0, 0).
        tsdf, weight: (n, n, nz) float32 volume, in/out.
        stamp: (n, n, nz) int32, out: ``frame_id`` where a voxel was updated.
        col_seen: (n, n) int32, out: ``frame_id`` where a column had an updated voxel.
    Returns:
        number of voxel updates.
    """
    nx, ny, nz = tsdf.shape
    h, w = depth_m.shape
    fx, fy, cx, cy = intr[0], intr[1], intr[2], intr[3]
    ox, oy, res, z0, off = params[0], params[1], params[2], params[3], params[4]
    tau, max_dist, max_w, tau_r, d_min = params[5], params[6], params[7], params[8], params[9]
    mode, pixel, gated, by_r, clip_meas = modes[0], modes[1], modes[2], modes[3], modes[4]
    if pixel == 0:  # nearest: pixel centres at integers, the image spans [-0.5, W - 0.5)
        u_lo, u_hi, v_lo, v_hi = -0.5, w - 0.5, -0.5, h - 0.5
    else:  # floor (Open3D): 0 <= u <= W - 1
        u_lo, u_hi, v_lo, v_hi = 0.0, w - 1.0, 0.0, h - 1.0
    gul, guh = (u_lo - cx) / fx, (u_hi - cx) / fx
    gvl, gvh = (v_lo - cy) / fy, (v_hi - cy) / fy
    r00, r01, r02, t0 = T_cw[0, 0], T_cw[0, 1], T_cw[0, 2], T_cw[0, 3]
    r10, r11, r12, t1 = T_cw[1, 0], T_cw[1, 1], T_cw[1, 2], T_cw[1, 3]
    r20, r21, r22, t2 = T_cw[2, 0], T_cw[2, 1], T_cw[2, 2], T_cw[2, 3]
    bx, by, bz = r02 * res, r12 * res, r22 * res  # camera-frame step of one layer up
    top = nz - 1.0
    count = 0
    for i in range(nx):
        x = ox + (i + off) * res
        si = i + si0
        if si >= nx:
            si -= nx
        for j in range(ny):
            y = oy + (j + off) * res
            ax = r00 * x + r01 * y + r02 * z0 + t0
            ay = r10 * x + r11 * y + r12 * z0 + t1
            az = r20 * x + r21 * y + r22 * z0 + t2
            # The layers k whose camera point can be in the view: each bound is linear in k (z > 0).
            lo, hi = _interval(az - _Z_MIN_M, bz, 0.0, top)
            if max_dist < math.inf:
                lo, hi = _interval(max_dist - az, -bz, lo, hi)
            lo, hi = _interval(ax - gul * az, bx - gul * bz, lo, hi)
            lo, hi = _interval(guh * az - ax, guh * bz - bx, lo, hi)
            lo, hi = _interval(ay - gvl * az, by - gvl * bz, lo, hi)
            lo, hi = _interval(gvh * az - ay, gvh * bz - by, lo, hi)
            if not lo <= hi:
                continue
            ka = max(math.floor(lo) - 1, 0)  # one layer of slack: the exact tests follow
            kb = min(math.ceil(hi) + 1, nz - 1)
            sj = j + sj0
            if sj >= ny:
                sj -= ny
            for k in range(ka, kb + 1):
                zc = az + k * bz
                if not zc >= _Z_MIN_M or zc > max_dist:
                    continue
                u = fx * (ax + k * bx) / zc + cx
                v = fy * (ay + k * by) / zc + cy
                if pixel == 0:
                    if not (u >= u_lo and u < u_hi and v >= v_lo and v < v_hi):
                        continue
                    ui = min(math.floor(u + 0.5), w - 1)
                    vi = min(math.floor(v + 0.5), h - 1)
                else:
                    if not (u >= u_lo and u <= u_hi and v >= v_lo and v <= v_hi):
                        continue
                    ui = int(u)
                    vi = int(v)
                m = np.float64(depth_m[vi, ui])
                if not (m > 0.0 and m >= d_min):
                    continue  # a hole: nothing (nvblox rule 1)
                d = m - zc
                if d < -tau:
                    continue  # occluded (rule 2)
                wgt = weight_of(mode, m, zc, tau)
                if use_rel:
                    r = np.float64(rel[vi, ui])
                    if not r > tau_r:
                        if gated == 0 or d < tau:
                            continue  # gated: nothing, or only carving (nvblox's masked pixel, rule 3)
                    elif by_r:
                        wgt *= r  # RGF: nvblox's weight x R
                if not wgt > 0.0:
                    continue
                w_old = np.float64(weight[si, sj, k])
                dm = min(d, tau) if clip_meas else d
                fused = (dm * wgt + np.float64(tsdf[si, sj, k]) * w_old) / (wgt + w_old)
                tsdf[si, sj, k] = min(max(fused, -tau), tau)
                weight[si, sj, k] = min(w_old + wgt, max_w)
                stamp[si, sj, k] = frame_id
                col_seen[si, sj] = frame_id
                count += 1
    return count


@njit(cache=True)
def decay_volume(tsdf, weight, stamp, col_seen, spare_id, factor, threshold):
    """nvblox's TSDF decay, in place: W <- factor W for voxels the last view (``spare_id``) did not update;
    a voxel whose weight falls below ``threshold`` is freed (W = 0, D = 0: unknown again). Columns never
    updated since they entered the window (``col_seen`` 0) hold no weight and are skipped.

    Returns:
        number of voxels freed.
    """
    nx, ny, nz = weight.shape
    freed = 0
    f32 = np.float32(factor)
    th = np.float32(threshold)
    for i in range(nx):
        for j in range(ny):
            if col_seen[i, j] == 0:
                continue
            for k in range(nz):
                wv = weight[i, j, k]
                if wv > 0.0 and stamp[i, j, k] != spare_id:
                    wv = wv * f32
                    if wv < th:
                        weight[i, j, k] = 0.0
                        tsdf[i, j, k] = 0.0
                        freed += 1
                    else:
                        weight[i, j, k] = wv
    return freed


@njit(cache=True)
def slice_columns(tsdf, weight, min_weight, site_m, inside_rule, col_seen, frame_id, every, slice_m, known, site,
                  streak, confirm, occupied):
    """The 2-D slice (nvblox's 2-D ESDF input), in place, for the columns updated in ``frame_id`` (all when
    ``every``).

    Columns never updated since they entered the window (``col_seen`` 0) are skipped. Per column: the
    minimum TSDF over the band's voxels with W >= ``min_weight`` (``known`` when there is
    one); a site where that minimum D <= 0 and |D| <= ``site_m`` (any D <= 0 when ``inside_rule``).
    ``streak`` counts the consecutive frames in which an updated column was a site, and ``occupied`` =
    site and streak >= ``confirm`` (the temporal baseline's K-frame confirmation; 1 = site).
    Arrays are in storage order: slice_m (n, n) float32 (NaN = unknown), known / site / occupied bool,
    streak int32.
    """
    nx, ny, nz = weight.shape
    mw = np.float32(min_weight)
    for i in range(nx):
        for j in range(ny):
            seen_now = col_seen[i, j] == frame_id
            if not (seen_now or (every and col_seen[i, j] != 0)):
                continue  # unchanged (never-updated columns stay unknown)
            mn = np.float32(np.inf)
            obs = False
            for k in range(nz):
                if weight[i, j, k] >= mw:
                    obs = True
                    if tsdf[i, j, k] < mn:
                        mn = tsdf[i, j, k]
            is_site = obs and mn <= 0.0 and (inside_rule or -mn <= site_m)
            known[i, j] = obs
            slice_m[i, j] = mn if obs else np.float32(np.nan)
            site[i, j] = is_site
            if not is_site:
                streak[i, j] = 0
            elif seen_now:
                streak[i, j] += 1
            occupied[i, j] = is_site and streak[i, j] >= confirm
