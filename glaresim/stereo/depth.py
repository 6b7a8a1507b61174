"""Disparity to depth, and depth to the camera's uint16 millimetres."""

from __future__ import annotations

import numpy as np

from glaresim.errors import ConfigError

__all__ = ["depth_m_to_mm", "disparity_to_depth_m"]


def disparity_to_depth_m(
    disparity_px: np.ndarray, fx_px: float, baseline_m: float, depth_min_m: float, depth_max_m: float
) -> np.ndarray:
    """z-depth of a rectified pair's disparity: z = fx * B / d, 0 outside [depth_min_m, depth_max_m].

    Args:
        disparity_px: (H, W) disparity in pixels, 0 (or negative, NaN) = invalid.
        fx_px: focal length of the rectified pair, pixels.
        baseline_m: stereo baseline, metres.
        depth_min_m, depth_max_m: the depth clamp (D4 depthClampMin/Max); depths outside read 0.

    Returns:
        (H, W) float32 depth in metres, 0 = invalid.
    """
    if not (fx_px > 0 and baseline_m > 0):
        msg = f"fx_px and baseline_m must be positive, got {fx_px}, {baseline_m}"
        raise ConfigError(msg, key="fx_px" if not fx_px > 0 else "baseline_m")
    if not 0 <= depth_min_m <= depth_max_m:
        msg = f"need 0 <= depth_min_m <= depth_max_m, got {depth_min_m}, {depth_max_m}"
        raise ConfigError(msg, key="depth_min_m")
    d = np.asarray(disparity_px, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0)
    depth = np.zeros(d.shape, np.float64)
    depth[valid] = fx_px * baseline_m / d[valid]
    depth[(depth < depth_min_m) | (depth > depth_max_m)] = 0.0
    return depth.astype(np.float32)


def depth_m_to_mm(depth_m: np.ndarray) -> np.ndarray:
    """(H, W) depth in metres -> uint16 millimetres (rounded); 0 where invalid, NaN or beyond 65.535 m."""
    mm = np.rint(np.nan_to_num(np.asarray(depth_m, dtype=np.float64), nan=0.0) * 1000.0)
    mm[(mm < 0) | (mm > np.iinfo(np.uint16).max)] = 0
    return mm.astype(np.uint16)
