"""Per-pixel labels of measured depth against a reference depth D* (paper eqs. 2-3, Sec. IV metrics).

In simulation D* is the exact rendered depth; on real data a temporally filtered multi-frame reference or
an opaque-scene reference. The same functions serve both, so targets and metrics mean the same thing.
``temporal_median_reference`` makes the paper's temporally filtered reference (Fig. 2a) from N measurements
of one pose; the emulator stores it in ``Frame.extras[TEMPORAL_REFERENCE_KEY]`` beside the exact D*.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from glaresim.errors import ConfigError
from glaresim.frame import Labels

__all__ = [
    "TEMPORAL_REFERENCE_KEY",
    "LabelConfig",
    "compute_labels",
    "error_scale_m",
    "spike_threshold_m",
    "temporal_median_reference",
]

TEMPORAL_REFERENCE_KEY = "depth_ref_temporal_m"
"""``Frame.extras`` name of the temporally filtered reference depth (metres, 0 = unknown), beside the exact
``Frame.depth_gt_m``; datasets store it as the EXR channel ``extras.depth_ref_temporal_m``."""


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


def temporal_median_reference(depths_m: np.ndarray, min_valid_fraction: float = 0.5,
                              config: LabelConfig = LabelConfig()) -> np.ndarray:
    """The temporally filtered reference depth: per pixel the median of N measurements of one pose.

    A sample is valid when it is finite and in [depth_min_m, depth_max_m] (the range that makes a pixel a
    non-hole in ``compute_labels``); holes (0), NaN, inf and out-of-range depths are ignored. A pixel gets
    the median of its valid samples (the mean of the two middle ones for an even count) when at least
    ceil(min_valid_fraction * N) of its N samples (and at least one) are valid, else 0 (unknown).

    Args:
        depths_m: (N, H, W) float measured z-depth, metres, 0 or NaN = invalid; N >= 1 renders of one pose
            with independent noise.
        min_valid_fraction: share of the N samples, in [0, 1], that must be valid for a reference.
        config: the valid depth range (``depth_min_m``, ``depth_max_m``).
    Returns:
        (H, W) float32 reference depth, metres, 0 = unknown.
    Raises:
        ValueError: ``depths_m`` is not (N, H, W) with N >= 1.
        ConfigError (a ValueError): ``min_valid_fraction`` is outside [0, 1] (key 'min_valid_fraction').
    """
    stack = np.asarray(depths_m, dtype=np.float32)
    if stack.ndim != 3:
        msg = f"depths_m must be (N, H, W) (N depth maps of one pose), got shape {stack.shape}"
        raise ValueError(msg)
    n = stack.shape[0]
    if n < 1:
        msg = f"depths_m needs at least one depth map (N >= 1), got shape {stack.shape}"
        raise ValueError(msg)
    if not 0.0 <= float(min_valid_fraction) <= 1.0:
        msg = f"min_valid_fraction must be in [0, 1], got {min_valid_fraction}"
        raise ConfigError(msg, key="min_valid_fraction")
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(stack) & (stack >= config.depth_min_m) & (stack <= config.depth_max_m)
    count = valid.sum(axis=0)
    need = max(1, math.ceil(round(float(min_valid_fraction) * n, 9)))  # round: 0.3 * 10 is 3.0000000000000004
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN pixels: masked out just below
        median = np.nanmedian(np.where(valid, stack, np.nan), axis=0)
    return np.where(count >= need, median, 0.0).astype(np.float32)
