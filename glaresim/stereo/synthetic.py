"""Synthetic rectified pairs with known disparity, for testing and benchmarking the matcher.

A texture is a sum of isotropic Gaussian dots (a random-dot pattern convolved with a Gaussian blur),
evaluated exactly at any sub-pixel coordinate, so a right image warped by a fractional disparity has no
interpolation error. This is a test texture, not the D435 projector pattern (that comes from the renderer).
"""

from __future__ import annotations

import numpy as np

__all__ = ["DotTexture", "planar_pair", "quantize"]


class DotTexture:
    """Random Gaussian dots on a plane: T(u, v) = base + sum_k a_k exp(-((u - u_k)^2 + (v - v_k)^2) / (2 s^2)).

    Args:
        width_px, height_px: extent of the texture plane, pixels (dots are placed a margin beyond it).
        density: dots per square pixel.
        sigma_px: Gaussian blur of each dot, pixels.
        rng: the random generator (same seed, same texture).
        base: background level; amplitudes are uniform in [0.5, 1].
    """

    def __init__(
        self,
        width_px: float,
        height_px: float,
        density: float,
        sigma_px: float,
        rng: np.random.Generator,
        base: float = 0.0,
    ) -> None:
        if width_px <= 0 or height_px <= 0 or density <= 0 or sigma_px <= 0:
            msg = f"DotTexture needs positive sizes, density, sigma; got {width_px}, {height_px}, {density}, {sigma_px}"
            raise ValueError(msg)
        margin = 4.0 * sigma_px
        area = (width_px + 2 * margin) * (height_px + 2 * margin)
        n = max(1, round(density * area))
        self.u_px = rng.uniform(-margin, width_px + margin, n)
        self.v_px = rng.uniform(-margin, height_px + margin, n)
        self.amplitude = rng.uniform(0.5, 1.0, n)
        self.sigma_px = float(sigma_px)
        self.base = float(base)

    def render(self, u_px: np.ndarray, v_px: np.ndarray, band_rows: int = 32) -> np.ndarray:
        """T at the grid (v_px[i], u_px[j]): (H,) row and (W,) column coordinates -> (H, W) float64."""
        u_px = np.asarray(u_px, np.float64)
        v_px = np.asarray(v_px, np.float64)
        out = np.full((v_px.size, u_px.size), self.base, np.float64)
        reach = 5.0 * self.sigma_px
        inv = -0.5 / self.sigma_px**2
        for start in range(0, v_px.size, band_rows):
            rows = v_px[start : start + band_rows]
            sel = (self.v_px >= rows.min() - reach) & (self.v_px <= rows.max() + reach)
            if not sel.any():
                continue
            gy = np.exp(inv * (rows[None, :] - self.v_px[sel, None]) ** 2) * self.amplitude[sel, None]
            gx = np.exp(inv * (u_px[None, :] - self.u_px[sel, None]) ** 2)
            out[start : start + band_rows] += gy.T @ gx
        return out


def planar_pair(
    texture: DotTexture, width: int, height: int, disparity_a_px: float, disparity_b: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Left and right images of a textured plane whose left-image disparity is d(x) = a + b x.

    The left pixel (x, y) sees texture point (x, y); the right pixel (xr, y) sees the point x with
    x - d(x) = xr, i.e. x = (xr + a) / (1 - b).

    Returns:
        (left, right): (height, width) float64 texture values.
    """
    if disparity_b >= 1.0:
        msg = f"disparity slope must be < 1, got {disparity_b}"
        raise ValueError(msg)
    xs = np.arange(width, dtype=np.float64)
    ys = np.arange(height, dtype=np.float64)
    left = texture.render(xs, ys)
    right = texture.render((xs + disparity_a_px) / (1.0 - disparity_b), ys)
    return left, right


def quantize(
    image: np.ndarray, gain: float, offset: float, noise_sigma: float, rng: np.random.Generator
) -> np.ndarray:
    """offset + gain * image + Gaussian read noise, rounded and clipped to uint8 grey levels."""
    out = offset + gain * np.asarray(image, np.float64) + rng.normal(0.0, noise_sigma, np.shape(image))
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)
