"""numba kernels of one costmap update: bin points per cell, clear along rays, apply eq. (1), hysteresis.

The same arithmetic, in the same order, lives in plain numpy in ``glaresim.costmap.reference``; a test
checks that both give the same map. Every kernel works in place on preallocated buffers so that a frame
allocates nothing of grid or image size.

Per-pixel classification (camera centre c, world point x of pixel u, float64 throughout):

- depth 0 (a hole), NaN or below ``depth_min_m``: no evidence at all (a hole can hide an obstacle
  anywhere along its ray: glass, glare-saturated IR, a textureless box; clearing it would erase them).
- the clearing segment runs from c towards x and stops at the first of: x itself; the floor plane z = 0
  (a return below the floor is a mirror image, the ray cannot have passed the floor); the top of the
  height band (obstacles stand on the floor, so a ray above the band says nothing about the band); the
  clear range (horizontal distance from c).
- a point with ``depth_max_m`` >= depth, z in [z_min, z_max] and horizontal range <= mark range is an
  obstacle point: its cell is its ray's end cell and is not cleared by its own ray; it adds its
  reliability R(u) to the cell's evidence when R(u) > tau_R (the gate).
- a floor return (a point below the band, its ray ending at the point or where it meets the floor) clears
  the cells before its end cell, not the end cell: a thin obstacle (a glass pane, a wall's base) may share
  that cell with the floor in front of it, and a cell that is truly free is crossed by the rays to farther
  floor anyway.
- every other ray (beyond the mark range, beyond the depth range, above the band) clears its end cell as
  well.
- a gated pixel (R(u) <= tau_R) clears nothing either: its depth cannot vouch for the cells in front of it
  (a glass pane read as the wall behind it would otherwise erase the glass; a mirror-floor reflection read
  beyond a wall would erase the wall). The cells a ray clears carry its R as clearing weight (the largest
  over the rays that cross a cell).
- within one frame, obstacle evidence in a cell wins over rays that cross or end in it (Nav2's obstacle
  layer also clears first and marks after).

Rays are deduplicated by end cell (one traversal per distinct (end cell, inclusive) pair, from the
camera's cell), so the clearing cost scales with the number of distinct cells seen, not with pixels.
Traversal: integer Bresenham-style stepping along the major axis with
``minor_k = minor_0 + sign * ((2 k |d_minor| + D) // (2 D))`` (D = major length), so numba and numpy
visit exactly the same cells.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["RULES", "accumulate_frame", "raytrace_ends", "update_cells"]

RULES = {"rate": 0, "eq1": 1, "gate": 2}
"""Update rules of ``update_cells`` by name (``CostmapConfig.update_rule``)."""

END_EXCLUSIVE = np.uint8(1)
"""Bit in ``ends``: a ray ends in this cell; clear the cells before it."""
END_INCLUSIVE = np.uint8(2)
"""Bit in ``ends``: a ray ends in this cell; clear it too."""


@njit(cache=True)
def accumulate_frame(depth_m, rel, use_rel, intr, T, grid, params, stride, mark_sum, mark_cnt, ends, end_w):
    """Bin one depth image into per-cell evidence and ray end cells.

    Args:
        depth_m: (H, W) float32 z-depth, metres, 0 = invalid.
        rel: (H, W) float32 reliability R in [0, 1] (read only when ``use_rel``).
        use_rel: False gives every point w = 1 (naive fusion).
        intr: (4,) float64 fx_px, fy_px, cx_px, cy_px.
        T: (4, 4) float64 T_world_from_camera.
        grid: (3,) float64 origin_x_m, origin_y_m, resolution_m.
        params: (7,) float64 z_min_m, z_max_m, mark_range_m, clear_range_m, depth_min_m, depth_max_m, tau_r.
        stride: use every ``stride``-th pixel in u and v.
        mark_sum: (X, Y) float64, out: sum of w over the gated-in obstacle points per cell (zeroed here).
        mark_cnt: (X, Y) int32, out: number of those points per cell.
        ends: (X, Y) uint8, out: END_EXCLUSIVE / END_INCLUSIVE bits of ray end cells.
        end_w: (X, Y) float32, out: the largest w of the rays ending in each cell (gated rays end nowhere).
    Returns:
        (i, j) of the camera's cell, or (-1, -1) when the camera is outside the grid or outside the
        band [0, z_max] (then nothing is cleared).
    """
    nx, ny = mark_sum.shape
    mark_sum[:, :] = 0.0
    mark_cnt[:, :] = 0
    ends[:, :] = 0
    end_w[:, :] = 0.0
    fx, fy, cx, cy = intr[0], intr[1], intr[2], intr[3]
    ox, oy, res = grid[0], grid[1], grid[2]
    z_min, z_max, mark_r, clear_r = params[0], params[1], params[2], params[3]
    d_min, d_max, tau = params[4], params[5], params[6]
    c_x, c_y, c_z = T[0, 3], T[1, 3], T[2, 3]
    r00, r10, r20 = T[0, 0], T[1, 0], T[2, 0]
    ci = math.floor((c_x - ox) / res)
    cj = math.floor((c_y - oy) / res)
    can_clear = 0 <= ci < nx and 0 <= cj < ny and 0.0 <= c_z <= z_max
    # Clip box for clearing segments: a hair inside the grid so the end cell is a valid index.
    lo_x, hi_x = ox, ox + nx * res * (1.0 - 1e-12)
    lo_y, hi_y = oy, oy + ny * res * (1.0 - 1e-12)
    inv_res = 1.0 / res
    mark_r2 = mark_r * mark_r
    clear_r2 = clear_r * clear_r
    # Run-length buffers: neighbouring pixels mostly share a cell, so writes go out once per run.
    run_i, run_j, run_sum, run_cnt = -1, -1, 0.0, 0
    end_i, end_j, end_bits, end_wgt = -1, -1, np.uint8(0), -1.0
    h, w = depth_m.shape
    xn_of_u = np.zeros(w, dtype=np.float64)
    for u in range(w):
        xn_of_u[u] = (u - cx) / fx
    for v in range(0, h, stride):
        yn = (v - cy) / fy
        # World direction of the pixel ray (z_cam = 1) is a_v + xn * R[:, 0].
        ax = T[0, 1] * yn + T[0, 2]
        ay = T[1, 1] * yn + T[1, 2]
        az = T[2, 1] * yn + T[2, 2]
        for u in range(0, w, stride):
            d = np.float64(depth_m[v, u])
            if not d >= d_min:
                continue  # hole, NaN or too close: no evidence
            xn = xn_of_u[u]
            dx = (ax + xn * r00) * d
            dy = (ay + xn * r10) * d
            wz = (az + xn * r20) * d + c_z
            wx = dx + c_x
            wy = dy + c_y
            r2 = dx * dx + dy * dy
            wgt = np.float64(rel[v, u]) if use_rel else 1.0
            if not wgt > tau:
                continue  # the gate: R <= tau_R gives no evidence, neither obstacle nor free
            is_mark = d <= d_max and z_min <= wz <= z_max and r2 <= mark_r2
            if is_mark:
                fi = (wx - ox) * inv_res
                fj = (wy - oy) * inv_res
                if 0.0 <= fi < nx and 0.0 <= fj < ny:  # same test as 0 <= floor(f) < n
                    mi = int(fi)
                    mj = int(fj)
                    if mi != run_i or mj != run_j:
                        if run_cnt > 0:
                            mark_sum[run_i, run_j] += run_sum
                            mark_cnt[run_i, run_j] += run_cnt
                        run_i, run_j, run_sum, run_cnt = mi, mj, 0.0, 0
                    run_sum += wgt
                    run_cnt += 1
            if not can_clear:
                continue
            t = 1.0
            if wz < 0.0 and c_z > 0.0:
                t = min(t, c_z / (c_z - wz))
            t_ground = t
            if wz > z_max and c_z < z_max:
                t = min(t, (z_max - c_z) / (wz - c_z))
            if r2 > clear_r2:
                t = min(t, clear_r / math.sqrt(r2))
            # Clip to the grid box (the camera is inside it).
            ex = c_x + t * dx
            ey = c_y + t * dy
            if ex < lo_x:
                t = min(t, (lo_x - c_x) / dx)
            elif ex > hi_x:
                t = min(t, (hi_x - c_x) / dx)
            if ey < lo_y:
                t = min(t, (lo_y - c_y) / dy)
            elif ey > hi_y:
                t = min(t, (hi_y - c_y) / dy)
            ex = c_x + t * dx
            ey = c_y + t * dy
            # ex, ey lie in the box up to rounding: truncation then clamping equals floor then clamping.
            ei = min(max(int((ex - ox) * inv_res), 0), nx - 1)
            ej = min(max(int((ey - oy) * inv_res), 0), ny - 1)
            # A floor return vouches for the floor up to its foot, not for the rest of the cell it lands in
            # (a glass pane or a wall may stand in that cell: only rays that pass the cell clear it).
            floor_end = wz < z_min and t == t_ground
            bits = END_EXCLUSIVE if ((is_mark and t == 1.0) or floor_end) else END_INCLUSIVE
            if ei != end_i or ej != end_j or bits != end_bits or wgt != end_wgt:
                ends[ei, ej] |= bits
                if wgt > end_w[ei, ej]:
                    end_w[ei, ej] = wgt
                end_i, end_j, end_bits, end_wgt = ei, ej, bits, wgt
    if run_cnt > 0:
        mark_sum[run_i, run_j] += run_sum
        mark_cnt[run_i, run_j] += run_cnt
    if not can_clear:
        return -1, -1
    return ci, cj


@njit(cache=True)
def raytrace_ends(ends, end_w, ci, cj, free, free_w):
    """Mark ``free`` along the line from the camera cell (ci, cj) to every end cell in ``ends``.

    Args:
        ends: (X, Y) uint8 end-cell bits from ``accumulate_frame``.
        end_w: (X, Y) float32 largest w of the rays ending in each cell.
        free: (X, Y) bool, out: cells crossed by at least one ray this frame (zeroed here).
        free_w: (X, Y) float32, out: the largest w of the rays crossing each cell (zeroed here).
    """
    nx, ny = ends.shape
    free[:, :] = False
    free_w[:, :] = 0.0
    if ci < 0:
        return
    for ei in range(nx):
        for ej in range(ny):
            bits = ends[ei, ej]
            if bits == 0:
                continue
            di = ei - ci
            dj = ej - cj
            adi = abs(di)
            adj = abs(dj)
            si = 1 if di >= 0 else -1
            sj = 1 if dj >= 0 else -1
            n = max(adi, adj)
            last = n if (bits & END_INCLUSIVE) else n - 1
            wgt = end_w[ei, ej]
            for k in range(last + 1):
                if n == 0:
                    i, j = ci, cj
                elif adi >= adj:
                    i = ci + si * k
                    j = cj + sj * ((2 * k * adj + n) // (2 * n))
                else:
                    j = cj + sj * k
                    i = ci + si * ((2 * k * adi + n) // (2 * n))
                free[i, j] = True
                if wgt > free_w[i, j]:
                    free_w[i, j] = wgt


@njit(cache=True)
def update_cells(mark_sum, mark_cnt, free, free_w, prob, known, occupied, streak, lam, rule, confirm_frames,
                 t_on, t_off):
    """Apply the occupancy update per cell, the K-frame confirmation and hysteresis, in place.

    Per cell g: with obstacle evidence (mark_cnt > 0) obs = 1 and w = mark_sum / mark_cnt (the mean R of
    its gated-in points); the streak of consecutive frames with evidence grows, and the update is applied
    once the streak reaches ``confirm_frames`` (before that the evidence is withheld and p is kept). Seen
    free (crossed by a ray, no evidence): obs = 0, w = free_w, and the streak resets. Not observed: p and
    streak kept. ``lam`` is lambda for this frame's time step (``CostmapConfig.step_forgetting``).

    Rules (``RULES``): 'rate' (0): p <- obs + (p - obs) lam**w (w scales the time constant, so reliable
    evidence converges to obs at eq. (1)'s rate and weak evidence moves p little); 'eq1' (1): the paper's
    eq. (1) literally, p <- lam p + (1 - lam) w obs (a cell converges to the mean R of its points); 'gate' (2):
    w = 1 for every gated-in point and ray, then eq. (1). With w = 1 all three are eq. (1).

    Args:
        free_w: (X, Y) float32 clearing weight (largest R of the rays crossing the cell).
        prob: (X, Y) float32 p(g), in/out.
        known: (X, Y) bool, in/out: observed at least once.
        occupied: (X, Y) bool, in/out: hysteresis state.
        streak: (X, Y) int32, in/out: consecutive frames with obstacle evidence.
    """
    nx, ny = prob.shape
    lam32 = np.float32(lam)
    one = np.float32(1.0)
    log_lam = math.log(max(lam, 1e-30))
    for i in range(nx):
        for j in range(ny):
            cnt = mark_cnt[i, j]
            if cnt > 0:
                streak[i, j] += 1
                known[i, j] = True
                if streak[i, j] >= confirm_frames:
                    w = np.float32(mark_sum[i, j] / cnt)
                    if rule == 1:
                        prob[i, j] = lam32 * prob[i, j] + (one - lam32) * w  # paper eq. (1), obs = 1
                    elif rule == 2 or w >= one:
                        prob[i, j] = lam32 * prob[i, j] + (one - lam32)  # eq. (1), w = 1
                    else:
                        keep = np.float32(math.exp(w * log_lam))
                        prob[i, j] = one - (one - prob[i, j]) * keep
            elif free[i, j]:
                streak[i, j] = 0
                known[i, j] = True
                w = free_w[i, j]
                if rule == 0 and w < one:
                    prob[i, j] = prob[i, j] * np.float32(math.exp(w * log_lam))
                else:
                    prob[i, j] = lam32 * prob[i, j]  # paper eq. (1), obs = 0
            else:
                continue  # not observed this frame: p kept (no decay)
            p = prob[i, j]
            if occupied[i, j]:
                occupied[i, j] = p >= t_off  # hysteresis: stays on until p < T_off
            else:
                occupied[i, j] = p >= t_on  # turns on at p >= T_on
