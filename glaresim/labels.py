"""Per-pixel labels of measured depth against a reference depth D* (paper eqs. 2-3, Sec. IV metrics).

In simulation D* is the exact rendered depth; on real data a temporally filtered multi-frame reference or
an opaque-scene reference. The same functions serve both, so targets and metrics mean the same thing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from glaresim.frame import Labels

__all__ = ["LabelConfig", "compute_labels", "error_scale_m", "spike_threshold_m"]


@dataclass(frozen=True)
class LabelConfig:
    """Thresholds that turn depth errors into labels."""

    eps_rel: float = 0.02
    """eps(d) = eps_rel * d: binary target tolerance (paper eq. 2: 0.02 d)."""
    sigma_rel: float = 0.02
    """sigma(d) = max(sigma_rel * d, sigma_floor_m): soft target scale (paper eq. 3, scaled with range)."""
    sigma_floor_m: float = 0.005
    """Smallest sigma, metres (keeps targets finite at very short range)."""
    spike_rel: float = 0.02
    """delta_s(d) = max(spike_rel * d, spike_floor_m): a valid pixel with |D - D*| > delta_s is a spike."""
    spike_floor_m: float = 0.03
    """Smallest spike threshold, metres (a few cm, so sensor noise at short range is not a spike)."""
    depth_min_m: float = 0.17
    """Depths below this count as holes (out of range, Table II)."""
    depth_max_m: float = 10.0
    """Depths above this count as holes (out of range, Table II)."""


def spike_threshold_m(depth_ref_m: np.ndarray, config: LabelConfig = LabelConfig()) -> np.ndarray:
    """delta_s(D*) in metres, same shape as ``depth_ref_m``."""
    return np.maximum(config.spike_rel * depth_ref_m, config.spike_floor_m).astype(np.float32)


def error_scale_m(depth_ref_m: np.ndarray, config: LabelConfig = LabelConfig()) -> np.ndarray:
    """sigma(D*) of the soft target in metres, same shape as ``depth_ref_m``."""
    return np.maximum(config.sigma_rel * depth_ref_m, config.sigma_floor_m).astype(np.float32)


def compute_labels(depth_m: np.ndarray, depth_ref_m: np.ndarray, config: LabelConfig = LabelConfig()) -> Labels:
    """Hole and spike masks and reliability targets of a measured depth image.

    Args:
        depth_m: (H, W) float measured z-depth, metres, 0 = invalid.
        depth_ref_m: (H, W) float reference depth D*, metres, 0 = unknown (no reference: not a spike,
            target 0 when the pixel has no depth, otherwise treated as unreliable).
    Returns:
        Labels: ``hole`` = invalid or out of range; ``spike`` = valid and |D - D*| > delta_s(D*);
        ``reliability_binary`` = valid and |D - D*| < eps(D*) (eq. 2); ``reliability_soft`` =
        exp(-|D - D*| / sigma(D*)) where valid, else 0 (eq. 3).
    """
    depth_m = np.asarray(depth_m, dtype=np.float32)
    depth_ref_m = np.asarray(depth_ref_m, dtype=np.float32)
    if depth_m.ndim != 2 or depth_m.shape != depth_ref_m.shape:
        msg = f"depth_m and depth_ref_m must be (H, W) of one shape, got {depth_m.shape} and {depth_ref_m.shape}"
        raise ValueError(msg)
    finite = np.isfinite(depth_m)
    d = np.where(finite, depth_m, 0.0).astype(np.float32)
    ref = np.where(np.isfinite(depth_ref_m), depth_ref_m, 0.0).astype(np.float32)
    valid = (d >= config.depth_min_m) & (d <= config.depth_max_m)
    has_ref = ref > 0
    err = np.abs(d - ref)
    spike = valid & has_ref & (err > spike_threshold_m(ref, config))
    binary = valid & has_ref & (err < config.eps_rel * ref)  # paper eq. (2)
    soft = np.where(valid & has_ref, np.exp(-err / error_scale_m(ref, config)), 0.0)  # paper eq. (3)
    return Labels(
        hole=~valid,
        spike=spike,
        reliability_binary=binary.astype(np.float32),
        reliability_soft=soft.astype(np.float32),
    )
