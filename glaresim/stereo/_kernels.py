"""Numba kernels of the D4-style matcher: census, cost volume, SGM paths, winner selection with rejection tests.

Private: ``glaresim.stereo.matcher`` checks inputs and documents units. Layout: images (H, W) int32,
cost volume (H, W, D) uint8 with D contiguous (index k = disparity - shift), aggregated scores (H, W, D)
uint16. No Python loop runs per pixel; the kernels are ``@njit(parallel=True, cache=True)`` over rows or
column chunks.

Speed rule, measured on the 2-core AVX-512 machine: LLVM's vector loop body runs only when a loop's trip
count reaches the vector width times its interleave factor, 64 float32 or int32 lanes here. A 56-float dot
product took 36 ns, a 64-float one 3 ns. Loops meant to vectorise therefore run 64 lanes (``_BLOCK``) or the
padded disparity depth (a multiple of 16, 128 for the 126-disparity window), and fastmath reductions sit in
a function compiled with fastmath (an ``inline="always"`` callee takes its caller's flags).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange, types
from numba.extending import intrinsic

_BIG = 1 << 28
"""Larger than any aggregated score (initial value of minimum searches)."""

RM_SCALE = 16
"""Fixed-point scale of the Robbins-Monro median (integer steps keep its loop short)."""

_BLOCK = 64
"""Pixels per block of ``select``'s transposed scans (one int32 vector lane each). LLVM vectorises a lane loop
only when its trip count fills the vector width times its interleave (4 x 16 int32 lanes on AVX-512); with
16 lanes the scans ran as scalar code, 1.6x slower."""

_KEY_BITS = 12
"""Disparity bits of a right-reference winner key (score << _KEY_BITS) | k: k < 4096 = the largest window."""

_KEY_SCORE_MAX = (1 << (31 - _KEY_BITS)) - 1
"""Scores are clamped to this in a key (int32); real scores are uint16, so a clamped key marks a padding lane."""

_KEY_NONE = np.int32(0x7FFFFFFF)
"""Key of a right column without any candidate (above every real or padding key)."""

_PAD16 = 16383
"""Padding of the int16 SGM path buffers (above any path cost, and _PAD16 + MAX_PENALTY fits int16)."""

MAX_PENALTY = 4096
"""Largest SGM penalty (emulator units) the int16 paths and the uint16 path sum hold:
4 paths * (255 + 4096) < 65536 and 2 * 4096 + 255 + _PAD16 < 32768."""

INVALID_COST = 255
"""Cost of a candidate whose match would fall outside the right image (never wins)."""

# Reject codes, mirrored by matcher.RejectReason (numba cannot read an IntEnum).
_ACCEPTED = 0
_NO_CANDIDATE = 1
_LOW_TEXTURE = 2
_SCORE_MIN = 3
_SCORE_MAX = 4
_WINDOW_EDGE = 5
_SECOND_PEAK = 6
_NEIGHBOR = 7
_MEDIAN = 8
_LEFT_RIGHT = 9


@intrinsic
def _popcount64(typingctx, x):
    """Number of set bits of a uint64 (LLVM ctpop: one POPCNT instruction)."""
    sig = types.uint64(types.uint64)

    def codegen(context, builder, signature, args):
        return builder.ctpop(args[0])

    return sig, codegen


@njit(parallel=True, cache=True)
def census_transform(padded, half_w, half_h, texture_level, with_texture):
    """Census descriptors and texture counts of an edge-padded int32 image.

    ``padded`` is the (H, W) image padded by (half_h, half_w) with its edge values. Bit j of the descriptor
    is 1 where neighbour j (raster order of the (2 half_h + 1) x (2 half_w + 1) window, centre skipped) is
    brighter than the centre; bits 0..63 in ``lo``, 64..79 in ``hi``.

    Returns:
        lo, hi: (H, W) uint64 descriptor words.
        tex_count: (H, W) int32, window pixels with |I(q) - I(p)| > texture_level (zeros unless with_texture).
    """
    h = padded.shape[0] - 2 * half_h
    w = padded.shape[1] - 2 * half_w
    lo = np.zeros((h, w), np.uint64)
    hi = np.zeros((h, w), np.uint64)
    tex_count = np.zeros((h, w), np.int32)
    for y in prange(h):
        centre = padded[y + half_h, half_w : half_w + w]
        lo_row = lo[y]
        hi_row = hi[y]
        bit = 0
        for dy in range(2 * half_h + 1):
            for dx in range(2 * half_w + 1):
                if dy == half_h and dx == half_w:
                    continue
                nb = padded[y + dy, dx : dx + w]
                if bit < 64:
                    sh = np.uint64(bit)
                    for x in range(w):
                        lo_row[x] |= np.uint64(nb[x] > centre[x]) << sh
                else:
                    sh = np.uint64(bit - 64)
                    for x in range(w):
                        hi_row[x] |= np.uint64(nb[x] > centre[x]) << sh
                if with_texture:
                    for x in range(w):
                        tex_count[y, x] += np.int32(abs(nb[x] - centre[x]) > texture_level)
                bit += 1
    return lo, hi, tex_count


@njit(parallel=True, cache=True)
def cost_volume(lo_l, hi_l, lo_r, hi_r, img_l, img_r, lut_census, lut_ad, shift, nd, cost):
    """Blended census/AD matching cost into ``cost`` (H, W, ndp) uint8 for k < nd; INVALID_COST where
    x - (shift + k) < 0 and in the padding cells k >= nd.

    cost = lut_census[Hamming(census_L(x), census_R(x - d))] + lut_ad[|I_L(x) - I_R(x - d)|]. The right
    row is read reversed (index w - 1 - xr rises with k) so that the disparity loop runs over contiguous
    memory and vectorises (vector popcount, gathers from the int32 LUTs).
    """
    h, w = img_l.shape
    ndp = cost.shape[2]
    for y in prange(h):
        rev_lo = lo_r[y, ::-1].copy()
        rev_hi = hi_r[y, ::-1].copy()
        rev_img = img_r[y, ::-1].copy()
        ham = np.zeros(ndp, np.uint32)
        ad = np.zeros(ndp, np.uint32)
        for x in range(w):
            a = lo_l[y, x]
            b = hi_l[y, x]
            il = img_l[y, x]
            out = cost[y, x]
            kmax = min(nd - 1, x - shift)
            # Views starting at xr = x - shift, reversed: element k is xr - k. Indexing them with the loop
            # variable alone (no wrap-around test on a negative index) lets the first loop vectorise
            # (vector popcount); the LUT gathers of the second stay scalar, with unsigned indices.
            j0 = w - 1 - x + shift
            seg_lo = rev_lo[j0 : j0 + kmax + 1]
            seg_hi = rev_hi[j0 : j0 + kmax + 1]
            seg_img = rev_img[j0 : j0 + kmax + 1]
            for k in range(kmax + 1):
                ham[k] = np.uint32(_popcount64(a ^ seg_lo[k]) + _popcount64(b ^ seg_hi[k]))
                ad[k] = np.uint32(abs(il - seg_img[k]))
            for k in range(kmax + 1):
                out[k] = np.uint8(lut_census[ham[k]] + lut_ad[ad[k]])
            for k in range(max(kmax + 1, 0), ndp):
                out[k] = INVALID_COST


@njit(cache=True, inline="always")
def _path_step(cost_px, prev, cur, p1, p2, acc_px, first, minprev, nd):
    """One SGM recursion step (Hirschmüller 2008, eq. 13) at one pixel, in int16 (16 lanes per vector).

    cur[k] = C[k] + min(prev[k], prev[k-1] + P1, prev[k+1] + P1, min(prev) + P2) - min(prev); prev/cur are
    padded by one _PAD16 cell on each side of the nd valid cells, ``minprev`` = min(prev) over them. The
    result is added into acc_px (or written when ``first``); returns min(cur) over the valid cells, the next
    step's ``minprev`` (fused here: no separate pass over prev).

    The loop runs over the padded depth ndp = cost_px.shape[0] >= nd (a multiple of 16, so it has no
    scalar remainder); cells nd..ndp-1 are scratch: their cost is INVALID_COST, their cur values are
    excluded from the min and reset to _PAD16 afterwards, so the valid cells see exactly the unpadded
    recursion. Path costs stay below 255 + P2, so int16 holds them for P2 <= MAX_PENALTY.
    """
    ndp = cost_px.shape[0]
    jump = np.int16(minprev + p2)
    mn = np.int16(_PAD16)
    if first:
        for k in range(ndp):
            v = min(min(prev[k + 1], jump), np.int16(min(prev[k], prev[k + 2]) + p1))
            c = np.int16(np.int16(cost_px[k]) + v - minprev)
            cur[k + 1] = c
            acc_px[k] = np.uint16(c)
            mn = min(mn, c if k < nd else np.int16(_PAD16))
    else:
        for k in range(ndp):
            v = min(min(prev[k + 1], jump), np.int16(min(prev[k], prev[k + 2]) + p1))
            c = np.int16(np.int16(cost_px[k]) + v - minprev)
            cur[k + 1] = c
            acc_px[k] += np.uint16(c)
            mn = min(mn, c if k < nd else np.int16(_PAD16))
    for k in range(nd + 1, ndp + 1):
        cur[k] = _PAD16
    return mn


@njit(parallel=True, cache=True)
def aggregate_horizontal(cost, p1, p2, acc, nd):
    """Left-to-right and right-to-left SGM paths; writes their sum into acc (H, W, ndp) uint16.

    p1, p2: int16 penalties (0 <= p1 <= p2 <= MAX_PENALTY); nd: valid disparities (<= ndp, see _path_step).
    """
    h, w, ndp = cost.shape
    for y in prange(h):
        prev = np.full(ndp + 2, _PAD16, np.int16)
        cur = np.full(ndp + 2, _PAD16, np.int16)
        for k in range(nd):
            prev[k + 1] = 0
        minprev = np.int16(0)
        for x in range(w):
            minprev = _path_step(cost[y, x], prev, cur, p1, p2, acc[y, x], True, minprev, nd)
            prev, cur = cur, prev
        for k in range(nd):
            prev[k + 1] = 0
        minprev = np.int16(0)
        for x in range(w - 1, -1, -1):
            minprev = _path_step(cost[y, x], prev, cur, p1, p2, acc[y, x], False, minprev, nd)
            prev, cur = cur, prev


@njit(parallel=True, cache=True)
def aggregate_vertical(cost, p1, p2, acc, nd):
    """Top-to-bottom and bottom-to-top SGM paths; adds them into acc (H, W, ndp) uint16.

    Columns are split into chunks, one task each, walked row by row so that memory is read in runs. A chunk
    of 4 columns keeps its scores (480 x 4 x 256 B at 848x480) in L2 between the two directions, which
    16 columns did not: the pass took 0.75-0.9x the time.
    """
    h, w, ndp = cost.shape
    chunk = 4
    n_chunks = (w + chunk - 1) // chunk
    for c in prange(n_chunks):
        x0 = c * chunk
        nx = min(w, x0 + chunk) - x0
        prev = np.full((nx, ndp + 2), _PAD16, np.int16)
        cur = np.full((nx, ndp + 2), _PAD16, np.int16)
        minprev = np.zeros(nx, np.int16)
        for direction in range(2):
            for i in range(nx):
                for k in range(nd):
                    prev[i, k + 1] = 0
                minprev[i] = 0
            for step in range(h):
                y = step if direction == 0 else h - 1 - step
                for i in range(nx):
                    minprev[i] = _path_step(
                        cost[y, x0 + i], prev[i], cur[i], p1, p2, acc[y, x0 + i], False, minprev[i], nd
                    )
                prev, cur = cur, prev


@njit(cache=True, inline="always")
def _subpixel(sm, s0, sp):
    """Sub-pixel offset in [-0.5, 0.5] of a minimum s0 between neighbours sm (d - 1) and sp (d + 1).

    Equiangular (symmetric V) fit, suited to census/AD costs that grow linearly with the shift:
    offset = (sm - sp) / (2 (max(sm, sp) - s0)).
    """
    den = 2.0 * (max(sm, sp) - s0)
    if den <= 0.0:
        return 0.0
    return (sm - sp) / den


LK_STACK = 8
"""Rows per column of the stacked images of ``_refine_row`` (the 7-row window and one zero row)."""


@njit(cache=True, inline="always")
def _window_correlations(grad, other, y0, y1, xa, n, shift):
    """X(s) and X(s + 1) of _refine_row's docstring for the n-column window starting at column xa."""
    x1 = x2 = np.float32(0.0)
    base = xa + shift
    for yy in range(y0, y1 + 1):
        rg = grad[yy]
        ro = other[yy]
        for i in range(n):
            g = rg[xa + i]
            x1 += g * ro[base + i]
            x2 += g * ro[base + i + 1]
    return x1, x2


@njit(cache=True, inline="always")
def _stack_columns(image, y, half_h, out):
    """out[c * LK_STACK + r] = image[y - half_h + r, c] for the rows r <= 2 half_h inside the image.

    ``out`` comes zero-filled: rows outside the image and slot r = LK_STACK - 1 stay 0, so a 7 x 7 window at
    column c0 is the contiguous run out[c0 * LK_STACK : (c0 + 8) * LK_STACK] of 8 columns, the last masked
    out by the caller.
    """
    h, w = image.shape
    for r in range(2 * half_h + 1):
        yy = y - half_h + r
        if 0 <= yy < h:
            row = image[yy]
            for c in range(w):
                out[c * LK_STACK + r] = row[c]


@njit(cache=True, inline="always")
def _dot64(a, b, mask):
    """sum(a * b * mask) over 64 float32 (a trip count LLVM vectorises completely, in a fastmath caller)."""
    s = np.float32(0.0)
    for q in range(64):
        s += a[q] * b[q] * mask[q]
    return s


@njit(cache=True, fastmath=True)
def _refine_row(ref, other, grad, den_img, gref_img, y, d0_row, active, direction, half_w, half_h, iters, out):
    """Inverse-compositional Lucas-Kanade refinement of the disparities d0_row of the active pixels of row y.

    The match of reference column x sits at x - direction * d in ``other`` (+1: left reference, -1: right).
    Minimises sum_window (ref(q + delta) - other(q - direction d))^2 over delta with the fixed reference
    gradient ``grad`` (central differences) and linearly interpolated samples of ``other``; each iteration
    sets d <- d + direction * delta. With one interpolation fraction f for the whole window, the update
    needs only den = sum grad^2 and sum grad ref (window sums ``den_img``, ``gref_img``) and the
    correlations X(s) = sum_q grad(q) other(q + s) at two consecutive integer shifts. out[x] is d0 unchanged
    when the window leaves the image, has no gradient, or d moves more than 1 px; inactive pixels are not
    written. ``out`` may be ``d0_row`` (each pixel reads its d0 before writing).

    The 7 x 7 window (the shipped SUBPIXEL_HALF_WINDOW) reads X from column-stacked copies of the window's
    rows as one 64-float dot product; other windows sum row by row.
    """
    h, w = ref.shape
    n = 2 * half_w + 1
    y0 = max(y - half_h, 0)
    y1 = min(y + half_h, h - 1)
    stacked = half_w == 3 and half_h == 3 and iters > 0
    if stacked:
        g_stack = np.zeros((w + 2) * LK_STACK, np.float32)
        o_stack = np.zeros((w + 2) * LK_STACK, np.float32)
        _stack_columns(grad, y, half_h, g_stack)
        _stack_columns(other, y, half_h, o_stack)
        mask = np.ones(64, np.float32)
        mask[n * LK_STACK :] = 0.0
    else:
        g_stack = o_stack = mask = np.zeros(0, np.float32)
    for x in range(w):
        if not active[x]:
            continue
        d0 = d0_row[x]
        out[x] = d0
        xa = x - half_w
        if xa < 1 or x + half_w > w - 2:
            continue
        den = den_img[y, x]
        if den <= 1e-6:
            continue
        g_ref = gref_img[y, x]
        d = d0
        s_cached = -(1 << 30)
        x1 = x2 = np.float32(0.0)
        ok = True
        for _ in range(iters):
            pos = x - direction * d
            i0 = int(np.floor(pos))
            if i0 - half_w - 1 < 0 or i0 + half_w + 2 > w - 1:
                ok = False
                break
            shift = i0 - x
            if shift != s_cached:
                if stacked:
                    ga = g_stack[xa * LK_STACK : xa * LK_STACK + 64]
                    ob = (xa + shift) * LK_STACK
                    x1 = _dot64(ga, o_stack[ob : ob + 64], mask)
                    x2 = _dot64(ga, o_stack[ob + LK_STACK : ob + LK_STACK + 64], mask)
                else:
                    x1, x2 = _window_correlations(grad, other, y0, y1, xa, n, shift)
                s_cached = shift
            f = pos - i0
            num = (1.0 - f) * x1 + f * x2 - g_ref
            d += direction * (num / den)
            if abs(d - d0) > 1.0:
                ok = False
                break
        if ok:
            out[x] = d


@njit(parallel=True, cache=True)
def select(
    acc,
    nd,
    shift,
    ref_l,
    ref_r,
    grad_l,
    grad_r,
    den_l,
    den_r,
    gref_l,
    gref_r,
    tex_count,
    tex_count_thr,
    score_a,
    score_b,
    second_peak,
    neighbor,
    median_thr,
    rm_inc,
    rm_dec,
    lr_max_px,
    lk_half_w,
    lk_half_h,
    lk_iters,
):
    """Winners, DepthControl tests, sub-pixel refinement and the left-right check, one image row per task.

    ``acc`` (H, W, ndp) holds the aggregated scores of the nd <= ndp disparities; thresholds are in acc
    units; ref_*/grad_* are (H, W) float32 images and their x gradients, den_* and gref_* the Lucas-Kanade
    window sums of grad^2 and grad * ref. The right-reference winner of right column xr is the min over k
    of acc[y, xr + shift + k, k], gathered in the same blocks.

    Returns:
        disparity: (H, W) float32 px, 0 where rejected.
        reason: (H, W) uint8 reject codes (0 = accepted).
        score: (H, W) float32 best aggregated score (acc units), 0 without candidates.
    """
    h, w, ndp = acc.shape
    disparity = np.zeros((h, w), np.float32)
    reason = np.zeros((h, w), np.uint8)
    score = np.zeros((h, w), np.float32)
    # int32 throughout: scores are uint16; the median stays within [-rm_dec_q, 65535 * RM_SCALE + rm_inc_q]
    rm_inc_q = np.int32(round(rm_inc * RM_SCALE))
    rm_dec_q = np.int32(round(rm_dec * RM_SCALE))
    big = np.int32(_BIG)
    key_bits = np.int32(_KEY_BITS)
    key_score_max = np.int32(_KEY_SCORE_MAX)
    nb_max = _BLOCK
    for y in prange(h):
        row = acc[y]
        # right-reference winner keys, indexed by right column (nb_max spare cells for the last block's lanes)
        r_key = np.full(w + nb_max, _KEY_NONE, np.int32)
        best_row = np.zeros(w, np.int32)
        kbest_row = np.zeros(w, np.int32)
        med_row = np.zeros(w, np.int32)
        second_row = np.zeros(w, np.int32)
        sm_row = np.zeros(w, np.int32)
        sp_row = np.zeros(w, np.int32)
        blk = np.zeros((max(nd + 1, ndp), nb_max), np.int32)
        # per-lane state in one 1-D array at constant offsets (best, winner k, median, kmax, second peak):
        # separate arrays would need run-time alias checks that stop LLVM from vectorising the lane loops
        st = np.zeros(5 * nb_max, np.int32)
        o_k, o_med, o_kmax, o_sec = nb_max, 2 * nb_max, 3 * nb_max, 4 * nb_max
        # Blocks of _BLOCK pixels, their scores transposed to (disparity, pixel) so that every scan below
        # runs across pixels (vector lanes) with the disparity loop outside: the Robbins-Monro median is a
        # serial chain along d, which per pixel would be latency-bound.
        for x0 in range(0, w, nb_max):
            nb = min(nb_max, w - x0)
            for j in range(nb):  # pixel-major: each pixel's scores are read in one contiguous run
                px = row[x0 + j]
                for k in range(ndp):  # the padded depth (cells >= nd are scratch rows of blk)
                    blk[k, j] = px[k]
            for j in range(nb, nb_max):
                for k in range(nd):
                    blk[k, j] = big
            for j in range(nb_max):
                blk[nd, j] = big
                st[o_kmax + j] = min(nd - 1, x0 + j - shift)
                st[j] = blk[0, j]
                st[o_k + j] = 0
                st[o_med + j] = blk[0, j] * RM_SCALE
            # Scan: winner (first minimum), Robbins-Monro median (fixed point, RM_SCALE per acc unit, run
            # over the disparity stream k = 0..kmax from m = S(0)) and the right-reference winners. Right
            # column xr = x - shift - k is, for fixed k, contiguous in the pixel lane; the key
            # (min(S, _KEY_SCORE_MAX) << _KEY_BITS) | k makes one min() keep the lowest score and, on ties, the
            # smallest k, as a scan in x order does. Fused into this loop, the keys' read-modify-write of
            # overlapping windows costs nothing extra; on its own it stalled on store forwarding.
            for k in range(nd):
                brow = blk[k]
                k32 = np.int32(k)
                base = x0 - shift - k
                if base >= 0:
                    rk = r_key[base : base + nb_max]
                    for j in range(nb_max):
                        rk[j] = min(rk[j], (min(brow[j], key_score_max) << key_bits) | k32)
                else:
                    for j in range(-base, nb_max):
                        r_key[base + j] = min(r_key[base + j], (min(brow[j], key_score_max) << key_bits) | k32)
                if k == 0:
                    continue
                for j in range(nb_max):
                    v = brow[j]
                    ok = k <= st[o_kmax + j]
                    bb = st[j]
                    better = ok & (v < bb)
                    st[o_k + j] = k32 if better else st[o_k + j]
                    st[j] = v if better else bb
                    m = st[o_med + j]
                    step = rm_inc_q * np.int32(v * RM_SCALE > m) - rm_dec_q * np.int32(v * RM_SCALE < m)
                    st[o_med + j] = m + step if ok else m
            # second peak: the lowest local minimum of S farther than 1 px from the winner (window ends
            # count when they are below their one neighbour)
            for j in range(nb_max):
                lm0 = (st[o_k + j] > 1) & (blk[0, j] <= blk[1, j])
                st[o_sec + j] = blk[0, j] if lm0 else big
            for k in range(1, nd):
                brow = blk[k]
                blo = blk[k - 1]
                bhi = blk[k + 1]
                for j in range(nb_max):
                    v = brow[j]
                    km = st[o_kmax + j]
                    b = st[o_k + j]
                    lm = (v <= blo[j]) & (((k < km) & (v <= bhi[j])) | (k == km))
                    cand = lm & (k <= km) & ((k < b - 1) | (k > b + 1))
                    st[o_sec + j] = min(st[o_sec + j], v if cand else big)
            for j in range(nb):
                x = x0 + j
                b = st[o_k + j]
                best_row[x] = st[j]
                kbest_row[x] = b
                med_row[x] = st[o_med + j]
                second_row[x] = st[o_sec + j]
                if 0 < b < st[o_kmax + j]:
                    sm_row[x] = blk[b - 1, j]
                    sp_row[x] = blk[b + 1, j]
        # The DepthControl tests, in order.
        for x in range(w):
            kmax = min(nd - 1, x - shift)
            if kmax < 0:
                reason[y, x] = _NO_CANDIDATE
                continue
            best = best_row[x]
            kbest = kbest_row[x]
            med = med_row[x]
            score[y, x] = best
            if tex_count[y, x] < tex_count_thr:
                reason[y, x] = _LOW_TEXTURE
                continue
            if best < score_a:
                reason[y, x] = _SCORE_MIN
                continue
            if best > score_b:
                reason[y, x] = _SCORE_MAX
                continue
            if kbest == 0 or kbest == kmax:
                reason[y, x] = _WINDOW_EDGE
                continue
            second = second_row[x]
            if second < big and second - best < second_peak:
                reason[y, x] = _SECOND_PEAK
                continue
            sm = np.float64(sm_row[x])
            sp = np.float64(sp_row[x])
            if sm + sp - 2.0 * best < neighbor:
                reason[y, x] = _NEIGHBOR
                continue
            if med - best * RM_SCALE < median_thr * RM_SCALE:
                reason[y, x] = _MEDIAN
                continue
            disparity[y, x] = shift + kbest + _subpixel(sm, np.float64(best), sp)
        # right-reference sub-pixel disparities (equiangular; Lucas-Kanade refined below)
        d_right = np.full(w, -1.0, np.float64)
        for xr in range(w):
            key = r_key[xr]
            if key >> key_bits >= key_score_max:  # no candidate, or only padding lanes
                continue
            k = np.int64(key & ((1 << _KEY_BITS) - 1))
            r_best = np.int64(key >> key_bits)
            kmax_r = min(nd - 1, w - 1 - xr - shift)
            off = 0.0
            if 0 < k < kmax_r:
                sm = np.float64(row[xr + shift + k - 1, k - 1])
                sp = np.float64(row[xr + shift + k + 1, k + 1])
                off = _subpixel(sm, np.float64(r_best), sp)
            d_right[xr] = shift + k + off
        accepted = np.zeros(w, np.bool_)
        d_left = np.zeros(w, np.float64)
        for x in range(w):
            if reason[y, x] == _ACCEPTED:
                accepted[x] = True
                d_left[x] = disparity[y, x]
        _refine_row(ref_l, ref_r, grad_l, den_l, gref_l, y, d_left, accepted, 1, lk_half_w, lk_half_h, lk_iters, d_left)
        d_right_lk = np.zeros(w, np.float64)
        _refine_row(
            ref_r, ref_l, grad_r, den_r, gref_r, y, d_right, d_right >= 0.0, -1, lk_half_w, lk_half_h, lk_iters,
            d_right_lk,
        )
        # Left-right check. A right column counts as matched by its equiangular disparity until a left pixel
        # has used it and by its refined one after (the order of an on-demand refinement, kept exactly).
        used = np.zeros(w, np.bool_)
        for x in range(w):
            if not accepted[x]:
                continue
            d = d_left[x]
            xr = int(np.floor(x - d + 0.5))
            if xr < 0 or xr >= w or (d_right_lk[xr] if used[xr] else d_right[xr]) < 0.0:
                reason[y, x] = _LEFT_RIGHT
                disparity[y, x] = 0.0
                continue
            used[xr] = True
            if abs(d - d_right_lk[xr]) > lr_max_px:
                reason[y, x] = _LEFT_RIGHT
                disparity[y, x] = 0.0
                continue
            disparity[y, x] = d
    return disparity, reason, score
