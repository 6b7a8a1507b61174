"""Per-pixel loops of the alignment and the temporal reference, compiled with numba (``cache=True``).

Each kernel is the loop form of the numpy description in ``align.py`` / ``reference.py``; the public
functions there check shapes and dtypes and call these with plain arrays and floats.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["align_kernel", "median_mad_kernel", "zbuffer_kernel"]


@numba.njit(cache=True)
def align_kernel(
    depth_m: np.ndarray,  # (H, W) float32, 0 = invalid
    depth_k: np.ndarray,  # (4,) fx, fy, cx, cy of the depth image
    rotation: np.ndarray,  # (3, 3) float64, p_color = R p_depth + t
    translation: np.ndarray,  # (3,) float64, metres
    color_k: np.ndarray,  # (4,) fx, fy, cx, cy of the colour image
    rgb: np.ndarray,  # (Hc, Wc, 3) uint8
    bilinear: bool,
    out: np.ndarray,  # (H, W, 3) uint8, zeros on entry
) -> None:
    """Colour of each depth pixel (see ``glaresim.real.align.align_color_to_depth``)."""
    height, width = depth_m.shape
    hc, wc = rgb.shape[0], rgb.shape[1]
    for v in range(height):
        for u in range(width):
            z = np.float64(depth_m[v, u])
            if not (z > 0.0) or not np.isfinite(z):
                continue
            x = (u - depth_k[2]) / depth_k[0] * z
            y = (v - depth_k[3]) / depth_k[1] * z
            xc = rotation[0, 0] * x + rotation[0, 1] * y + rotation[0, 2] * z + translation[0]
            yc = rotation[1, 0] * x + rotation[1, 1] * y + rotation[1, 2] * z + translation[1]
            zc = rotation[2, 0] * x + rotation[2, 1] * y + rotation[2, 2] * z + translation[2]
            if zc <= 0.0:
                continue
            uc = color_k[0] * xc / zc + color_k[2]
            vc = color_k[1] * yc / zc + color_k[3]
            if uc < -0.5 or uc >= wc - 0.5 or vc < -0.5 or vc >= hc - 0.5:
                continue
            if not bilinear:
                col = min(max(int(np.floor(uc + 0.5)), 0), wc - 1)
                row = min(max(int(np.floor(vc + 0.5)), 0), hc - 1)
                for ch in range(3):
                    out[v, u, ch] = rgb[row, col, ch]
                continue
            ub = min(max(uc, 0.0), wc - 1.0)  # edge half-pixels clamp to the edge
            vb = min(max(vc, 0.0), hc - 1.0)
            u0 = min(int(np.floor(ub)), max(wc - 2, 0))
            v0 = min(int(np.floor(vb)), max(hc - 2, 0))
            u1, v1 = min(u0 + 1, wc - 1), min(v0 + 1, hc - 1)
            fu, fv = ub - u0, vb - v0
            for ch in range(3):
                top = rgb[v0, u0, ch] * (1.0 - fu) + rgb[v0, u1, ch] * fu
                bottom = rgb[v1, u0, ch] * (1.0 - fu) + rgb[v1, u1, ch] * fu
                value = np.rint(top * (1.0 - fv) + bottom * fv)
                out[v, u, ch] = np.uint8(min(max(value, 0.0), 255.0))


@numba.njit(cache=True)
def zbuffer_kernel(
    depth_m: np.ndarray,  # (H, W) float32 source depth, 0 = invalid
    source_k: np.ndarray,  # (4,) fx, fy, cx, cy of the source image
    T_target_from_source: np.ndarray,  # (4, 4) float64
    target_k: np.ndarray,  # (4,) fx, fy, cx, cy of the target image
    out: np.ndarray,  # (Ht, Wt) float32, zeros on entry; nearest surface wins
) -> None:
    """Forward warp with a z-buffer (see ``glaresim.real.reference.reproject_depth``)."""
    height, width = depth_m.shape
    ht, wt = out.shape
    T = T_target_from_source
    for v in range(height):
        for u in range(width):
            z = np.float64(depth_m[v, u])
            if not (z > 0.0) or not np.isfinite(z):
                continue
            x = (u - source_k[2]) / source_k[0] * z
            y = (v - source_k[3]) / source_k[1] * z
            xt = T[0, 0] * x + T[0, 1] * y + T[0, 2] * z + T[0, 3]
            yt = T[1, 0] * x + T[1, 1] * y + T[1, 2] * z + T[1, 3]
            zt = T[2, 0] * x + T[2, 1] * y + T[2, 2] * z + T[2, 3]
            if zt <= 0.0:
                continue
            col = int(np.floor(target_k[0] * xt / zt + target_k[2] + 0.5))
            row = int(np.floor(target_k[1] * yt / zt + target_k[3] + 0.5))
            if col < 0 or col >= wt or row < 0 or row >= ht:
                continue
            current = out[row, col]
            if current == 0.0 or zt < current:
                out[row, col] = np.float32(zt)


@numba.njit(cache=True)
def _sorted_median(values: np.ndarray, n: int) -> float:
    """Median of values[:n], sorting them in place (insertion sort: n is a window length, small)."""
    for i in range(1, n):
        key = values[i]
        j = i - 1
        while j >= 0 and values[j] > key:
            values[j + 1] = values[j]
            j -= 1
        values[j + 1] = key
    half = n // 2
    return values[half] if n % 2 == 1 else 0.5 * (values[half - 1] + values[half])


@numba.njit(cache=True)
def median_mad_kernel(
    stack: np.ndarray,  # (K, H, W) float32 samples, 0 = no sample
    min_observations: int,
    max_spread_rel: float,
    out: np.ndarray,  # (H, W) float32, zeros on entry
) -> None:
    """Per-pixel median of the non-zero samples; 0 where too few or their MAD > max_spread_rel * median."""
    k, height, width = stack.shape
    samples = np.zeros(k, dtype=np.float64)
    deviations = np.zeros(k, dtype=np.float64)
    for v in range(height):
        for u in range(width):
            n = 0
            for i in range(k):
                s = stack[i, v, u]
                if s > 0.0:
                    samples[n] = s
                    n += 1
            if n < min_observations or n == 0:
                continue
            median = _sorted_median(samples, n)
            for i in range(n):
                deviations[i] = abs(samples[i] - median)
            mad = _sorted_median(deviations, n)
            if mad <= max_spread_rel * median:
                out[v, u] = np.float32(median)
