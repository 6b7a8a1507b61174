"""The rolling local costmap: occupancy p(g) updated by paper eq. (1), hysteresis, Nav2 inflation.

One ``LocalCostmap`` holds the state of one method's map: p (float32), known, the hysteresis state and
the K-frame confirmation streak, on a ``size_m`` x ``size_m`` window that follows the robot. Windows snap
to one global lattice (``GridSpec.centred``), so scrolling moves cells by whole indices and cells that
stay in the window keep their state; cells that enter it start unknown (p = 0).

lambda is defined per ``CostmapConfig.forgetting_period_s`` (1/30 s) and applied as lambda**(dt / period)
with dt from the frames' timestamps (``CostmapConfig.step_forgetting``), so the map does not depend on
the frame rate.

Cells not observed in a frame keep p (no decay): Algorithm 1 line 2 sets p_t = p_{t-1} and updates only
observed cells, and a decay would erase obstacles that leave the D435's ~87 deg view while they are still
inside the 12 m window (Nav2's obstacle layer also keeps marks until a ray clears them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from glaresim.config import CostmapConfig
from glaresim.costmap import kernels
from glaresim.errors import ConfigError
from glaresim.frame import Frame, Intrinsics, check_pose
from glaresim.grid import FREE, UNKNOWN, GridSpec, inflate, take_window

__all__ = ["FrameEvidence", "LocalCostmap", "frame_arrays", "inflate_cropped"]


@dataclass(frozen=True)
class FrameEvidence:
    """What one frame contributed (views into the map's work buffers; valid until the next update).

    Attributes:
        mark_sum: (X, Y) float64 sum of w over gated-in obstacle points per cell.
        mark_cnt: (X, Y) int32 number of those points.
        free: (X, Y) bool cells crossed by a clearing ray (of a gated-in pixel).
        camera_cell: (i, j) of the camera, (-1, -1) when nothing was cleared.
        free_w: (X, Y) float32 clearing weight: the largest R of the rays crossing each cell.
    """

    mark_sum: np.ndarray
    mark_cnt: np.ndarray
    free: np.ndarray
    camera_cell: tuple[int, int]
    free_w: np.ndarray


def frame_arrays(intrinsics: Intrinsics, T_world_from_camera: np.ndarray, spec: GridSpec,
                 config: CostmapConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The small float64 parameter vectors the kernels take: intr (4,), T (4, 4), grid (3,), params (7,)."""
    intr = np.array([intrinsics.fx_px, intrinsics.fy_px, intrinsics.cx_px, intrinsics.cy_px], dtype=np.float64)
    T = np.ascontiguousarray(check_pose(T_world_from_camera), dtype=np.float64)
    grid = np.array([spec.origin_xy_m[0], spec.origin_xy_m[1], spec.resolution_m], dtype=np.float64)
    params = np.array([config.z_min_m, config.z_max_m, config.mark_range_m, config.clear_range_m,
                       config.depth_min_m, config.depth_max_m,
                       # R maps are float32: gate at float32(tau_R), so R = tau_R in float32 is gated too
                       float(np.float32(config.tau_r))], dtype=np.float64)
    return intr, T, grid, params


def update_inputs(depth_m: np.ndarray, intrinsics: Intrinsics, reliability: np.ndarray | None,
                  ones: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, bool, np.ndarray | None]:
    """A map backend's checked ``update`` inputs: (depth_m (H, W) float32, R (H, W) float32, whether R was
    given, the cached ones to keep). ``ones``: a backend's cached (H, W) ones, reused as R when none is given.

    Raises:
        ConfigError: depth_m's shape is not the intrinsics' (key 'depth_m'), or R's is not the depth's
            (key 'reliability').
    """
    depth_m = np.ascontiguousarray(depth_m, dtype=np.float32)
    if depth_m.shape != intrinsics.shape:
        msg = f"depth_m must have shape {intrinsics.shape}, got {depth_m.shape}"
        raise ConfigError(msg, key="depth_m")
    if reliability is None:
        if ones is None or ones.shape != depth_m.shape:
            ones = np.ones(depth_m.shape, dtype=np.float32)
        return depth_m, ones, False, ones
    rel = np.ascontiguousarray(reliability, dtype=np.float32)
    if rel.shape != depth_m.shape:
        msg = f"reliability must have shape {depth_m.shape}, got {rel.shape}"
        raise ConfigError(msg, key="reliability")
    return depth_m, rel, True, ones


class LocalCostmap:
    """A rolling local occupancy map updated frame by frame (paper eq. (1) + hysteresis + inflation).

    Args:
        config: the shared costmap configuration (Tables II/III).
        confirm_frames: K consecutive frames of obstacle evidence before a cell is updated
            (default ``config.confirm_frames``).
        stride: use every ``stride``-th pixel in u and v (default 2: a 0.05 m cell spans >= 4.3 px at the
            5 m mark range for the D435's fx = 430 px, so a 2 px stride still puts >= 2 samples on every
            visible cell, at a quarter of the per-pixel work; rays are deduplicated by end cell anyway).
    """

    def __init__(self, config: CostmapConfig = CostmapConfig(), confirm_frames: int | None = None,
                 stride: int = 2) -> None:
        self.config = config
        self.confirm_frames = int(config.confirm_frames if confirm_frames is None else confirm_frames)
        if self.confirm_frames < 1:
            msg = f"confirm_frames must be >= 1, got {self.confirm_frames}"
            raise ConfigError(msg, key="confirm_frames")
        if stride < 1:
            msg = f"stride must be >= 1, got {stride}"
            raise ConfigError(msg, key="stride")
        self.stride = int(stride)
        self.spec: GridSpec | None = None
        n = config.cells
        shape = (n, n)
        self.prob = np.zeros(shape, dtype=np.float32)
        self.known = np.zeros(shape, dtype=bool)
        self.occupied = np.zeros(shape, dtype=bool)
        self.streak = np.zeros(shape, dtype=np.int32)
        self._mark_sum = np.zeros(shape, dtype=np.float64)
        self._mark_cnt = np.zeros(shape, dtype=np.int32)
        self._ends = np.zeros(shape, dtype=np.uint8)
        self._end_w = np.zeros(shape, dtype=np.float32)
        self._free = np.zeros(shape, dtype=bool)
        self._free_w = np.zeros(shape, dtype=np.float32)
        self._ones: np.ndarray | None = None
        self.last_timestamp_s: float | None = None
        """Timestamp of the last integrated frame (for the time step of the next one)."""

    def recenter(self, centre_xy_m: tuple[float, float]) -> GridSpec:
        """Move the window to the lattice-snapped square around ``centre_xy_m``; keep overlapping cells."""
        new = GridSpec.centred((float(centre_xy_m[0]), float(centre_xy_m[1])), self.config)
        if self.spec is None:
            self.spec = new
            return new
        di, dj = self.spec.offset_to(new)
        if di or dj:
            for name in ("prob", "known", "occupied", "streak"):
                setattr(self, name, take_window(getattr(self, name), di, dj, getattr(self, name).shape))
        self.spec = new
        return new

    def step_forgetting(self, timestamp_s: float | None) -> float:
        """lambda for a frame at ``timestamp_s`` (None: one forgetting period after the last); records it."""
        dt = None
        if timestamp_s is not None and self.last_timestamp_s is not None:
            dt = float(timestamp_s) - self.last_timestamp_s
        if timestamp_s is not None and math.isfinite(timestamp_s):
            self.last_timestamp_s = float(timestamp_s)
        return self.config.step_forgetting(dt)

    def update(self, depth_m: np.ndarray, intrinsics: Intrinsics, T_world_from_camera: np.ndarray,
               reliability: np.ndarray | None = None, *, follow: bool = True,
               timestamp_s: float | None = None) -> FrameEvidence:
        """Integrate one depth image.

        Args:
            depth_m: (H, W) float32 z-depth, metres, 0 = invalid.
            T_world_from_camera: (4, 4) pose of the depth optical frame.
            reliability: (H, W) float32 R in [0, 1] used as w (``CostmapConfig.update_rule``) and gated at
                tau_R (a gated pixel neither marks nor clears); None = w 1.
            follow: recentre the window on the camera's (x, y) first.
            timestamp_s: the frame's time, seconds; the step from the previous frame's sets lambda
                (None = one forgetting period).
        """
        depth_m, rel, use_rel, self._ones = update_inputs(depth_m, intrinsics, reliability, self._ones)
        T = check_pose(T_world_from_camera)
        if follow or self.spec is None:
            self.recenter((T[0, 3], T[1, 3]))
        intr, T64, grid, params = frame_arrays(intrinsics, T, self.spec, self.config)
        ci, cj = kernels.accumulate_frame(depth_m, rel, use_rel, intr, T64, grid, params, self.stride,
                                          self._mark_sum, self._mark_cnt, self._ends, self._end_w)
        kernels.raytrace_ends(self._ends, self._end_w, ci, cj, self._free, self._free_w)
        c = self.config
        lam = self.step_forgetting(timestamp_s)
        kernels.update_cells(self._mark_sum, self._mark_cnt, self._free, self._free_w, self.prob, self.known,
                             self.occupied, self.streak, lam, kernels.RULES[c.update_rule], self.confirm_frames,
                             c.t_on, c.t_off)
        return FrameEvidence(self._mark_sum, self._mark_cnt, self._free, (int(ci), int(cj)), self._free_w)

    def update_frame(self, frame: Frame, reliability: np.ndarray | None = None, depth_m: np.ndarray | None = None,
                     *, follow: bool = True) -> FrameEvidence:
        """``update`` from a Frame (``depth_m`` overrides the frame's depth, e.g. a filtered copy; the frame's
        timestamp sets the time step)."""
        return self.update(frame.depth_m if depth_m is None else depth_m, frame.intrinsics,
                           frame.T_world_from_camera, reliability, follow=follow, timestamp_s=frame.timestamp_s)

    def costs(self) -> np.ndarray:
        """(X, Y) uint8 Nav2 costs: hysteresis state inflated (254/253/252 exp(-k (d - r_in))), 255 unknown."""
        return inflate_cropped(self.occupied, self.known, self.config)


def inflate_cropped(occupied: np.ndarray, known: np.ndarray, config: CostmapConfig) -> np.ndarray:
    """``grid.inflate(occupied, unknown=~known)`` computed on the bounding box of the obstacles only.

    Every cell outside the box grown by the inflation reach is farther than the inflation radius from
    every obstacle, so its cost is 0 (or 255 if unknown) and the result equals the full-grid one.
    """
    cost = np.where(known, np.uint8(FREE), np.uint8(UNKNOWN))
    rows = np.flatnonzero(occupied.any(axis=1))
    if rows.size == 0:
        return cost
    cols = np.flatnonzero(occupied.any(axis=0))
    reach = math.ceil(config.inflation_radius_m / config.resolution_m - 1e-9) + 1
    i0, i1 = max(rows[0] - reach, 0), min(rows[-1] + reach + 1, occupied.shape[0])
    j0, j1 = max(cols[0] - reach, 0), min(cols[-1] + reach + 1, occupied.shape[1])
    cost[i0:i1, j0:j1] = inflate(occupied[i0:i1, j0:j1], config.resolution_m, config,
                                 unknown=~known[i0:i1, j0:j1])
    return cost


