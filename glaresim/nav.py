"""Closed-loop navigation on a costmap: grid planner, differential-drive robot, emergency stops.

World frame x forward, y left, z up; headings (yaw) in radians about +z. Costs follow Nav2 (0 free ...
253 inscribed, 254 lethal, 255 unknown) on a ``GridSpec`` whose cell (i, j) is (row along x, column along y).
The loop is sensor-agnostic: a ``sense`` callback returns the Frame seen at a camera pose and a costmap
object turns frames into costs, so the same trial runs every fusion method. Two costmaps take no evidence:
``EmptyCostmap`` marks nothing (a control that must collide where something stands in the way: collisions are
checked against the world, not the map) and ``StaticCostmap`` keeps fixed costs (e.g. the ground truth's).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from glaresim.config import CostmapConfig
from glaresim.frame import Frame
from glaresim.grid import INSCRIBED, LETHAL, UNKNOWN, GridSpec

__all__ = [
    "CostmapLike",
    "EmptyCostmap",
    "NavConfig",
    "NavResult",
    "RobotState",
    "StaticCostmap",
    "estop_triggered",
    "path_length_m",
    "plan_path",
    "pose_frame",
    "run_trial",
    "shortcut_path",
]


@dataclass(frozen=True)
class NavConfig:
    """Robot and planner settings for the closed-loop trials (paper Sec. V / Table VI analog)."""

    speed_mps: float = 0.5
    """Cruise speed of the differential-drive robot, m/s."""
    max_turn_rate_rps: float = 1.5
    """Largest yaw rate, rad/s."""
    control_dt_s: float = 0.2
    """Control (and sensing) period, seconds: one frame and one costmap update per step."""
    lookahead_m: float = 0.6
    """Pure-pursuit lookahead distance, metres."""
    stopping_distance_m: float = 0.45
    """An emergency stop fires when a lethal cell lies within this distance ahead of the footprint."""
    footprint_radius_m: float = 0.22
    """Robot radius (the costmap's inscribed radius)."""
    goal_tolerance_m: float = 0.3
    """Reaching within this distance of the goal ends a trial successfully."""
    time_limit_s: float = 120.0
    """A trial that has not reached the goal by then fails."""
    unknown_cost: int = 0
    """Planner cost of unknown (255) cells: 0 treats unknown as free (Nav2 allow_unknown)."""
    allow_unknown: bool = True
    """Nav2's ``allow_unknown``: True = A* may plan through unknown (255) cells, at ``unknown_cost``; False = they
    are impassable as lethal cells are (the robot's own cell excepted), and a goal in one has no path."""
    cost_weight: float = 3.0
    """Extra traversal cost per unit of normalised cell cost (c / 252), as NavFn's cost-aware planning."""
    stop_wait_s: float = 1.0
    """After an emergency stop the robot waits this long, then replans (a recovery behaviour)."""
    detour_ratio: float = 1.2
    """A successful trial whose path length ratio exceeds this counts as a detour."""


@dataclass
class RobotState:
    """Planar pose of the robot base: position (m) and yaw (rad)."""

    x_m: float
    y_m: float
    yaw_rad: float


class CostmapLike(Protocol):
    """What the trial needs of a costmap: fold in a frame, then give Nav2 costs on a grid."""

    def update(self, frame: Frame) -> None: ...

    def costs(self) -> tuple[np.ndarray, GridSpec]: ...


class EmptyCostmap:
    """A control that marks nothing: every cell of the window around the last frame's pose stays free (0).

    A robot planning on it drives the obstacle-free plan towards its goal whatever stands there; only the
    collision test against the ground truth stops it.
    """

    def __init__(self, config: CostmapConfig | None = None) -> None:
        self.config = config or CostmapConfig()
        self.spec: GridSpec | None = None

    def update(self, frame: Frame) -> None:
        """Move the window to the frame's camera position (no evidence is taken)."""
        T = frame.T_world_from_camera
        self.spec = GridSpec.centred((float(T[0, 3]), float(T[1, 3])), self.config)

    def costs(self) -> tuple[np.ndarray, GridSpec]:
        """(all-free uint8 costs, window)."""
        if self.spec is None:
            msg = "EmptyCostmap.costs before the first update"
            raise ValueError(msg)
        return np.zeros(self.spec.shape, np.uint8), self.spec


class StaticCostmap:
    """Fixed Nav2 costs that frames do not change, e.g. the ground truth's inflated map (an oracle)."""

    def __init__(self, costs: np.ndarray, spec: GridSpec) -> None:
        costs = np.asarray(costs, dtype=np.uint8)
        if costs.shape != tuple(spec.shape):
            msg = f"costs must have shape {tuple(spec.shape)}, got {costs.shape}"
            raise ValueError(msg)
        self._costs, self.spec = costs, spec

    def update(self, frame: Frame) -> None:
        """Nothing to fold in."""

    def costs(self) -> tuple[np.ndarray, GridSpec]:
        """(the fixed costs, their grid)."""
        return self._costs, self.spec


def pose_frame(state: RobotState, timestamp_s: float = 0.0) -> Frame:
    """A Frame that carries only the robot's pose (a 1 x 1 invalid depth image): what a costmap that takes
    no evidence (EmptyCostmap, StaticCostmap) needs from ``sense``, without rendering."""
    from glaresim.frame import Intrinsics, robot_camera_pose

    T = robot_camera_pose(state.x_m, state.y_m, 0.0, 0.0, math.degrees(state.yaw_rad))
    return Frame(np.zeros((1, 1), np.float32), Intrinsics.from_hfov(1, 1, 90.0), T_world_from_camera=T,
                 timestamp_s=timestamp_s)


_MOVES = [(di, dj, math.hypot(di, dj)) for di in (-1, 0, 1) for dj in (-1, 0, 1) if (di, dj) != (0, 0)]


def plan_path(costs: np.ndarray, spec: GridSpec, start_xy_m: tuple[float, float], goal_xy_m: tuple[float, float],
              config: NavConfig = NavConfig()) -> np.ndarray | None:
    """A* over 8-connected cells; cells costing >= 253 (inscribed or lethal) are impassable, unknown (255) ones too
    unless ``config.allow_unknown``.

    Args:
        costs: spec.shape uint8 Nav2 costs.
    Returns:
        (n, 2) float64 world (x, y) waypoints at cell centres from start to goal, or None if no path.
    """
    costs = np.asarray(costs)
    if costs.shape != tuple(spec.shape):
        msg = f"costs must have shape {tuple(spec.shape)}, got {costs.shape}"
        raise ValueError(msg)
    c = costs.astype(np.float64)
    c[costs == UNKNOWN] = config.unknown_cost
    blocked = (costs >= INSCRIBED) & ((costs != UNKNOWN) | (not config.allow_unknown))
    step_cost = 1.0 + config.cost_weight * np.clip(c, 0, 252) / 252.0
    start, goal = spec.cell_of(np.array([start_xy_m, goal_xy_m]))
    if not spec.inside(np.array([start, goal])).all():
        return None
    si, sj = int(start[0]), int(start[1])
    gi, gj = int(goal[0]), int(goal[1])
    blocked[si, sj] = False  # the robot's own cell is never an obstacle to leaving it
    if blocked[gi, gj]:
        return None
    nx, ny = spec.shape
    dist = np.full(spec.shape, np.inf)
    parent = np.full((*spec.shape, 2), -1, dtype=np.int64)
    dist[si, sj] = 0.0
    heap = [(math.hypot(gi - si, gj - sj), 0.0, si, sj)]
    while heap:
        _, d, i, j = heapq.heappop(heap)
        if (i, j) == (gi, gj):
            break
        if d > dist[i, j]:
            continue
        for di, dj, length in _MOVES:
            a, b = i + di, j + dj
            if 0 <= a < nx and 0 <= b < ny and not blocked[a, b]:
                nd = d + length * 0.5 * (step_cost[i, j] + step_cost[a, b])
                if nd < dist[a, b]:
                    dist[a, b] = nd
                    parent[a, b] = (i, j)
                    heapq.heappush(heap, (nd + math.hypot(gi - a, gj - b), nd, a, b))
    if not math.isfinite(dist[gi, gj]):
        return None
    cells = [(gi, gj)]
    while cells[-1] != (si, sj):
        cells.append(tuple(parent[cells[-1]]))
    ij = np.array(cells[::-1], dtype=np.float64)
    return np.asarray(spec.origin_xy_m) + (ij + 0.5) * spec.resolution_m


def _segment_free(free: np.ndarray, spec: GridSpec, a_xy_m: np.ndarray, b_xy_m: np.ndarray) -> bool:
    """True when every cell that the segment a-b crosses (sampled every quarter cell) is free in ``free``."""
    n = max(2, math.ceil(4.0 * np.linalg.norm(b_xy_m - a_xy_m) / spec.resolution_m) + 1)
    ij = spec.cell_of(a_xy_m + np.linspace(0.0, 1.0, n)[:, None] * (b_xy_m - a_xy_m))
    return bool(spec.inside(ij).all() and free[ij[:, 0], ij[:, 1]].all())


def shortcut_path(xy_m: np.ndarray, costs: np.ndarray, spec: GridSpec) -> np.ndarray:
    """The taut version of a grid path: greedy line-of-sight shortcuts through cells costing < 253.

    An 8-connected A* path is a staircase that is up to 8 % longer than the shortest way a robot that cuts corners
    drives; the shortcut path is the reference a path length ratio is measured against.

    Args:
        xy_m: (n, 2) world waypoints (plan_path's output), metres.
        costs: spec.shape uint8 Nav2 costs; unknown counts as free.
    Returns:
        (m, 2) waypoints, a subset of ``xy_m`` with the same first and last point.
    """
    xy_m = np.asarray(xy_m, dtype=np.float64)
    costs = np.asarray(costs)
    free = (costs < INSCRIBED) | (costs == UNKNOWN)
    keep, i = [0], 0
    while i < len(xy_m) - 1:
        j = len(xy_m) - 1
        while j > i + 1 and not _segment_free(free, spec, xy_m[i], xy_m[j]):
            j -= 1
        keep.append(j)
        i = j
    return xy_m[keep]


def path_length_m(xy_m: np.ndarray) -> float:
    """Length of a polyline of (n, 2) world points, metres."""
    xy_m = np.asarray(xy_m, dtype=np.float64)
    return float(np.sum(np.linalg.norm(np.diff(xy_m, axis=0), axis=1))) if len(xy_m) > 1 else 0.0


def estop_triggered(costs: np.ndarray, spec: GridSpec, state: RobotState, config: NavConfig = NavConfig()) -> bool:
    """True when a lethal (254) cell lies in the swept corridor ahead within the stopping distance.

    The corridor is the footprint's width (2 r) from the robot centre out to r + stopping distance.
    """
    lethal = np.argwhere(np.asarray(costs) == LETHAL)
    if len(lethal) == 0:
        return False
    xs, ys = spec.centres_xy_m()
    dx = xs[lethal[:, 0]] - state.x_m
    dy = ys[lethal[:, 1]] - state.y_m
    ahead = dx * math.cos(state.yaw_rad) + dy * math.sin(state.yaw_rad)
    side = -dx * math.sin(state.yaw_rad) + dy * math.cos(state.yaw_rad)
    reach = config.footprint_radius_m + config.stopping_distance_m
    return bool(np.any((ahead > 0) & (ahead <= reach) & (np.abs(side) <= config.footprint_radius_m)))


@dataclass
class NavResult:
    """One trial's outcome."""

    success: bool
    time_s: float
    path_xy_m: np.ndarray
    emergency_stops: int
    reason: str
    """'goal', 'timeout' or 'collision'."""
    extra: dict = field(default_factory=dict)

    @property
    def distance_m(self) -> float:
        """Distance driven, metres."""
        return path_length_m(self.path_xy_m)

    def stops_per_10m(self) -> float:
        """Emergency stops per 10 m driven."""
        return 10.0 * self.emergency_stops / max(self.distance_m, 1e-6)


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def run_trial(
    start: RobotState,
    goal_xy_m: tuple[float, float],
    sense: Callable[[RobotState], Frame],
    costmap: CostmapLike,
    collides: Callable[[float, float], bool],
    config: NavConfig = NavConfig(),
) -> NavResult:
    """Drive from ``start`` to ``goal_xy_m``: sense, update the costmap, replan, check e-stop, move.

    Args:
        sense: the frame the robot's camera sees at a base state (renders or reads it).
        costmap: folds each frame in; its costs drive planning and the emergency stop.
        collides: True when the footprint centred at (x, y) touches real geometry (ground truth).
    """
    state = RobotState(start.x_m, start.y_m, start.yaw_rad)
    trace = [(state.x_m, state.y_m)]
    t = 0.0
    stops = 0
    stopped_until = -1.0
    halted = False
    no_path_steps = 0
    while t < config.time_limit_s:
        if math.hypot(goal_xy_m[0] - state.x_m, goal_xy_m[1] - state.y_m) <= config.goal_tolerance_m:
            return NavResult(True, t, np.array(trace), stops, "goal", {"no_path_steps": no_path_steps})
        costmap.update(sense(state))
        costs, spec = costmap.costs()
        t += config.control_dt_s
        if t < stopped_until:
            continue
        path = plan_path(costs, spec, (state.x_m, state.y_m), goal_xy_m, config)
        if path is None:
            no_path_steps += 1
            continue  # stay put and re-sense: the map may clear (glare walls flicker)
        target = path[-1]
        for p in path:
            if math.hypot(p[0] - state.x_m, p[1] - state.y_m) >= config.lookahead_m:
                target = p
                break
        heading = math.atan2(target[1] - state.y_m, target[0] - state.x_m)
        err = _wrap(heading - state.yaw_rad)
        turn = max(-config.max_turn_rate_rps, min(config.max_turn_rate_rps, 2.0 * err))
        # Slow down for sharp turns so the robot follows the path it planned.
        v = config.speed_mps * max(0.0, math.cos(err)) if abs(err) < math.pi / 2 else 0.0
        if v > 0 and estop_triggered(costs, spec, state, config):
            # One stop per halt, not per control step; the robot may still turn in place towards its path
            # (Nav2's collision monitor stops forward motion only), which lets it leave the blocked heading.
            if not halted:
                stops += 1
                stopped_until = t + config.stop_wait_s
            halted = True
            v = 0.0
        elif v > 0:
            halted = False
        state.yaw_rad = _wrap(state.yaw_rad + turn * config.control_dt_s)
        state.x_m += v * math.cos(state.yaw_rad) * config.control_dt_s
        state.y_m += v * math.sin(state.yaw_rad) * config.control_dt_s
        trace.append((state.x_m, state.y_m))
        if collides(state.x_m, state.y_m):
            return NavResult(False, t, np.array(trace), stops, "collision", {"no_path_steps": no_path_steps})
    return NavResult(False, t, np.array(trace), stops, "timeout", {"no_path_steps": no_path_steps})
