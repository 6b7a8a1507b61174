"""The glass layer of the costmap: where a frame's first surface is glass, and the marks it leaves.

A glass source is any callable ``Frame -> GlassEstimate`` (the glass head of ``glaresim.drm.glass`` is one;
``glass_from_ground_truth`` is the oracle). The camera sees through a pane, so every depth method clears
the pane's cells with the rays that pass through it; the glass layer puts the estimated surface back.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from glaresim.config import CostmapConfig
from glaresim.errors import ConfigError
from glaresim.frame import MATERIAL_CLASSES, Frame
from glaresim.grid import FREE, UNKNOWN, GridSpec, take_window

__all__ = ["GLASS_CLASS", "GlassEstimate", "GlassLayer", "GlassSource", "checked_estimate", "glass_from_ground_truth"]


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


GLASS_CLASS = MATERIAL_CLASSES["glass"]
"""``Frame.extras['material_id']`` of glass (docs/contracts.md's material classes)."""

_NO_GATE = -1.0
"""Gate of the marking pass: every pixel it is given counts. The glass pixels are chosen before (p >= tau_glass,
the others get depth 0), and the kernel's own gate (w > tau, strict) would drop a pixel at p = tau_glass."""


def glass_from_ground_truth(frame: Frame) -> GlassEstimate:
    """The oracle glass source: p = 1 where ``extras['material_id']`` is glass (4), 0 elsewhere; the surface at
    ``depth_gt_m`` there (the exact pass hits the pane itself), 0 elsewhere. An upper bound for tests and a
    control.

    Raises:
        ConfigError: the frame has no ``material_id`` (key 'material_id') or no ``depth_gt_m`` (key
            'depth_gt_m'), or either is not of the depth's shape; naming the frame.
    """
    index = frame.meta.get("frame_index")
    material = frame.extras.get("material_id")
    if material is None:
        msg = "the ground-truth glass source needs the frame's extras['material_id'] (an emulated frame has it)"
        raise ConfigError(msg, key="material_id", frame=index)
    if frame.depth_gt_m is None:
        msg = "the ground-truth glass source needs the frame's exact depth depth_gt_m"
        raise ConfigError(msg, key="depth_gt_m", frame=index)
    material = np.asarray(material)
    for key, value in (("material_id", material), ("depth_gt_m", frame.depth_gt_m)):
        if value.shape != frame.shape:
            msg = f"{key} has shape {value.shape}, the depth {frame.shape}"
            raise ConfigError(msg, key=key, frame=index)
    glass = material == GLASS_CLASS
    return GlassEstimate(glass.astype(np.float32),
                         np.where(glass, frame.depth_gt_m, 0.0).astype(np.float32))


def checked_estimate(source: GlassSource, frame: Frame) -> GlassEstimate:
    """``source(frame)``, checked to be a GlassEstimate of the frame's (H, W). Raises ConfigError (key 'glass')."""
    estimate = source(frame)
    index = frame.meta.get("frame_index")
    if not isinstance(estimate, GlassEstimate):
        msg = f"a glass source must return a GlassEstimate, got {type(estimate).__name__}"
        raise ConfigError(msg, key="glass", frame=index)
    if estimate.p_glass.shape != frame.shape:
        msg = f"the glass source returned {estimate.p_glass.shape} maps for a {frame.shape} frame"
        raise ConfigError(msg, key="glass", frame=index)
    return estimate


class GlassLayer:
    """A cost layer of glass surfaces (``glaresim.costmap.backend.CostLayer``): its own occupancy p(g) on the
    backend's window, marked by the glass pixels' surface points and cleared by the other pixels' rays.

    Per frame (``update``), with the frame's ``GlassEstimate`` from ``source``:

    - the glass pixels (p_glass >= ``tau_glass``) back-projected at ``surface_depth_m``; the points in the
      height band and the mark range (``CostmapConfig``'s, as the backend's obstacle points) mark their cell
      with RGF's update p <- lambda p + (1 - lambda) w, w = the mean p_glass of the cell's points (paper eq. (1),
      obs = 1);
    - the cells a non-glass pixel's ray crosses in free space before its hit (the backend's clearing rules:
      the method's depth and weights, gated at tau_R, floor returns not clearing their end cell) take the
      same update with obs = 0, p <- lambda p: a later view that sees free space where a mark was clears it;
    - marks win over clearing within one frame (as in the backend); lambda is the frame's
      (``CostmapConfig.step_forgetting``, from the timestamps), hysteresis t_on / t_off as the backend's.

    The arithmetic is the backend's numba kernels (``kernels.accumulate_frame`` twice: the glass surface
    points, then the clearing rays; ``raytrace_ends``; ``update_cells`` with rule 'eq1', no confirmation).
    Marks are kept in world cells: each update moves the layer onto the backend's window ``spec`` (same
    lattice, ``take_window``), as the backend's own recentring does.

    Costs: the occupied cells lethal (254) with the backend's Nav2 inflation (``layer.inflate_cropped``), 255
    (no information) everywhere else, so the layer never lowers nor clears a backend cell (``merge_max``).

    Args:
        source: the glass source (a callable Frame -> GlassEstimate); called once per ``update``.
        config: the shared costmap configuration (band, ranges, tau_R, lambda, t_on / t_off, inflation).
        tau_glass: a pixel is glass where p_glass >= tau_glass.
        stride: use every ``stride``-th pixel in u and v (1: every glass pixel marks).
    """

    def __init__(self, source: GlassSource, config: CostmapConfig = CostmapConfig(), tau_glass: float = 0.5,
                 stride: int = 1) -> None:
        if not callable(source):
            msg = f"a glass source must be a callable Frame -> GlassEstimate, got {type(source).__name__}"
            raise ConfigError(msg, key="glass")
        if not 0.0 < float(tau_glass) <= 1.0:
            msg = f"tau_glass must be in (0, 1], got {tau_glass}"
            raise ConfigError(msg, key="tau_glass")
        if int(stride) < 1:
            msg = f"stride must be >= 1, got {stride}"
            raise ConfigError(msg, key="stride")
        self.source = source
        self.config = config
        self.tau_glass = float(tau_glass)
        self.stride = int(stride)
        self.spec: GridSpec | None = None
        """The window of ``prob`` / ``occupied`` (the backend's at the last update)."""
        self.prob = np.zeros((0, 0), dtype=np.float32)
        """(X, Y) float32 p(g) of glass on ``spec``."""
        self.known = np.zeros((0, 0), dtype=bool)
        self.occupied = np.zeros((0, 0), dtype=bool)
        """(X, Y) bool hysteresis state: the lethal cells before inflation."""
        self._streak = np.zeros((0, 0), dtype=np.int32)
        self._last_timestamp_s: float | None = None
        self._ones: np.ndarray | None = None

    def _follow(self, spec: GridSpec) -> None:
        """Move the state onto ``spec`` (same lattice): cells in both keep their state, new cells start at 0."""
        if self.spec is None:
            self.prob = np.zeros(spec.shape, dtype=np.float32)
            self.known = np.zeros(spec.shape, dtype=bool)
            self.occupied = np.zeros(spec.shape, dtype=bool)
            self._streak = np.zeros(spec.shape, dtype=np.int32)
        elif spec != self.spec:
            if not np.isclose(spec.resolution_m, self.spec.resolution_m):
                msg = f"the map's resolution changed from {self.spec.resolution_m} to {spec.resolution_m} m"
                raise ConfigError(msg, key="spec")
            di, dj = self.spec.offset_to(spec)
            self.prob = take_window(self.prob, di, dj, spec.shape)
            self.known = take_window(self.known, di, dj, spec.shape, fill=False)
            self.occupied = take_window(self.occupied, di, dj, spec.shape, fill=False)
            self._streak = take_window(self._streak, di, dj, spec.shape)
        self.spec = spec

    def _lambda(self, timestamp_s: float) -> float:
        """lambda for this frame's time step (``CostmapConfig.step_forgetting``), as the backend's."""
        dt = None
        if self._last_timestamp_s is not None and math.isfinite(timestamp_s):
            dt = float(timestamp_s) - self._last_timestamp_s
        if math.isfinite(timestamp_s):
            self._last_timestamp_s = float(timestamp_s)
        return self.config.step_forgetting(dt)

    def update(self, frame: Frame, depth_m: np.ndarray, weights: np.ndarray | None, spec: GridSpec) -> None:
        """Mark this frame's glass surface points and clear along its other rays, on the backend's ``spec``.

        Args:
            frame: the frame (pose, intrinsics, timestamp; the glass source reads it).
            depth_m: (H, W) float32 the method's depth, metres, 0 = invalid (its clearing rays).
            weights: (H, W) float32 the method's w in [0, 1], gated at tau_R, or None = 1.
            spec: the backend's window after this frame.
        """
        from glaresim.costmap import kernels
        from glaresim.costmap.layer import frame_arrays, update_inputs

        estimate = checked_estimate(self.source, frame)
        depth_m, rel, use_rel, self._ones = update_inputs(depth_m, frame.intrinsics, weights, self._ones)
        glass = estimate.p_glass >= np.float32(self.tau_glass)
        self._follow(spec)
        shape = spec.shape
        intr, T, grid, params = frame_arrays(frame.intrinsics, frame.T_world_from_camera, spec, self.config)
        mark_params = params.copy()
        mark_params[6] = _NO_GATE
        mark_sum = np.zeros(shape, dtype=np.float64)
        mark_cnt = np.zeros(shape, dtype=np.int32)
        ends = np.zeros(shape, dtype=np.uint8)
        end_w = np.zeros(shape, dtype=np.float32)
        surface = np.where(glass, estimate.surface_depth_m, np.float32(0.0)).astype(np.float32)
        # the glass surface points: their marks (their rays' ends are recomputed by the clearing pass below)
        kernels.accumulate_frame(surface, estimate.p_glass, True, intr, T, grid, mark_params, self.stride,
                                 mark_sum, mark_cnt, ends, end_w)
        # the clearing rays of the non-glass pixels (their own obstacle points are the backend's, not ours)
        clear_depth = np.where(glass, np.float32(0.0), depth_m).astype(np.float32)
        other_sum = np.zeros(shape, dtype=np.float64)
        other_cnt = np.zeros(shape, dtype=np.int32)
        ci, cj = kernels.accumulate_frame(clear_depth, rel, use_rel, intr, T, grid, params, self.stride,
                                          other_sum, other_cnt, ends, end_w)
        free = np.zeros(shape, dtype=bool)
        free_w = np.zeros(shape, dtype=np.float32)
        kernels.raytrace_ends(ends, end_w, ci, cj, free, free_w)
        c = self.config
        kernels.update_cells(mark_sum, mark_cnt, free, free_w, self.prob, self.known, self.occupied, self._streak,
                             self._lambda(frame.timestamp_s), kernels.RULES["eq1"], 1, c.t_on, c.t_off)

    def costs(self, spec: GridSpec) -> np.ndarray:
        """(X, Y) uint8 on ``spec``: the glass cells 254, inflated as the backend's (253 / 252...), 255 elsewhere."""
        from glaresim.costmap.layer import inflate_cropped

        if self.spec is None:
            return np.full(spec.shape, UNKNOWN, dtype=np.uint8)
        occupied = self.occupied
        if spec != self.spec:
            di, dj = self.spec.offset_to(spec)
            occupied = take_window(occupied, di, dj, spec.shape, fill=False)
        cost = inflate_cropped(occupied, np.ones(spec.shape, dtype=bool), self.config)
        cost[cost == FREE] = UNKNOWN
        return cost
