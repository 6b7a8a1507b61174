"""The glass layer of the costmap: where a frame's first surface is glass, and the marks it leaves.

A glass source is any callable ``Frame -> GlassEstimate`` (the glass head of ``glaresim.drm.glass`` is one;
``glass_from_ground_truth`` is the oracle). The camera sees through a pane, so every depth method clears
the pane's cells with the rays that pass through it; the glass layer puts the estimated surface back.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from glaresim.errors import ConfigError
from glaresim.frame import Frame

__all__ = ["GlassEstimate", "GlassSource"]


@dataclass(frozen=True)
class GlassEstimate:
    """Where a frame's first surface is glass: p_glass (H, W) float32 in [0, 1]; surface_depth_m (H, W) float32,
    the glass surface's depth along the optical axis in metres, 0 where there is no estimate."""

    p_glass: np.ndarray
    surface_depth_m: np.ndarray

    def __post_init__(self) -> None:
        for name in ("p_glass", "surface_depth_m"):
            value = getattr(self, name)
            if not isinstance(value, np.ndarray) or value.ndim != 2 or value.dtype != np.float32:
                got = f"{value.dtype} {value.shape}" if isinstance(value, np.ndarray) else type(value).__name__
                msg = f"GlassEstimate.{name} must be a 2-D float32 array (H, W), got {got}"
                raise ConfigError(msg, key="glass")
            if not np.all(np.isfinite(value)):
                msg = f"GlassEstimate.{name} has non-finite values"
                raise ConfigError(msg, key="glass")
        if self.p_glass.shape != self.surface_depth_m.shape:
            msg = (f"GlassEstimate.p_glass {self.p_glass.shape} and surface_depth_m {self.surface_depth_m.shape} "
                   "must have the same shape")
            raise ConfigError(msg, key="glass")
        if self.p_glass.size and (self.p_glass.min() < 0 or self.p_glass.max() > 1):
            msg = (f"GlassEstimate.p_glass must lie in [0, 1], got [{float(self.p_glass.min()):.3g}, "
                   f"{float(self.p_glass.max()):.3g}]")
            raise ConfigError(msg, key="glass")
        if self.surface_depth_m.size and self.surface_depth_m.min() < 0:
            msg = (f"GlassEstimate.surface_depth_m must be >= 0 (0 = no estimate), got a minimum of "
                   f"{float(self.surface_depth_m.min()):.3g}")
            raise ConfigError(msg, key="glass")


GlassSource = Callable[[Frame], GlassEstimate]
"""A callable Frame -> GlassEstimate of the same (H, W) as the frame's depth."""
