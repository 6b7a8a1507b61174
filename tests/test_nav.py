"""Planner, emergency stop and the closed loop on hand-made cost grids with known answers."""

from __future__ import annotations

import itertools
import math

import numpy as np

from glaresim.frame import Frame, Intrinsics
from glaresim.grid import LETHAL, GridSpec, inflate
from glaresim.nav import (
    NavConfig,
    RobotState,
    estop_triggered,
    path_length_m,
    plan_path,
    run_trial,
    shortcut_path,
)

SPEC = GridSpec((-1.0, -1.5), (160, 60), 0.05)  # 8 m along x, 3 m along y


def _corridor(blob_at_x_m: float | None = None) -> np.ndarray:
    occ = np.zeros(SPEC.shape, bool)
    occ[:, 0] = occ[:, -1] = True  # side walls at y = -1.5 and y = +1.5
    if blob_at_x_m is not None:
        i = SPEC.cell_of(np.array([[blob_at_x_m, 0.0]]))[0, 0]
        occ[i - 2:i + 2, 20:40] = True  # a 1 m wide obstacle across the middle
    return occ


def test_straight_path_in_empty_corridor() -> None:
    costs = inflate(_corridor(), SPEC.resolution_m)
    path = plan_path(costs, SPEC, (0.0, 0.0), (5.0, 0.0))
    assert path is not None
    assert abs(path_length_m(path) - 5.0) < 0.1
    assert np.abs(path[:, 1]).max() < 0.06


def test_path_goes_around_blob_and_none_when_blocked() -> None:
    costs = inflate(_corridor(2.5), SPEC.resolution_m)
    path = plan_path(costs, SPEC, (0.0, 0.0), (5.0, 0.0))
    assert path is not None and path_length_m(path) > 5.3
    # The free gaps beside the blob are 0.5 m each: narrower than 2 x 0.22 m + cells -> still passable;
    # a full-width wall is not.
    occ = _corridor()
    occ[70:72, :] = True
    assert plan_path(inflate(occ, SPEC.resolution_m), SPEC, (0.0, 0.0), (5.0, 0.0)) is None


def test_shortcut_path_is_the_taut_way_round_a_wall_end() -> None:
    # A wall from y = -1.5 to y = 0.5 at x = 2.5 m: the shortest way from (0, 0) to (5, 0) passes its inflated
    # end (inscribed radius 0.22 m + half-cell rounding) at y ~ 0.75; the taut polyline is two straight legs.
    occ = _corridor()
    i = SPEC.cell_of(np.array([[2.5, 0.0]]))[0, 0]
    occ[i - 1:i + 1, :40] = True  # y < 0.5
    costs = inflate(occ, SPEC.resolution_m)
    path = plan_path(costs, SPEC, (0.0, 0.0), (5.0, 0.0), NavConfig(cost_weight=0.0))
    taut = shortcut_path(path, costs, SPEC)
    corner_y = 0.5 + 0.22
    two_legs = 2 * math.hypot(2.5, corner_y)
    assert path_length_m(taut) < path_length_m(path) - 0.05  # the staircase is longer
    assert two_legs - 0.02 < path_length_m(taut) < two_legs + 0.15
    assert np.allclose(taut[0], path[0]) and np.allclose(taut[-1], path[-1])
    # every leg stays clear of the inscribed zone
    for a, b in itertools.pairwise(taut):
        pts = a + np.linspace(0, 1, 200)[:, None] * (b - a)
        ij = SPEC.cell_of(pts)
        assert (costs[ij[:, 0], ij[:, 1]] < 253).all()
    # in an empty corridor the straight line survives: two points
    free_costs = inflate(_corridor(), SPEC.resolution_m)
    straight = shortcut_path(plan_path(free_costs, SPEC, (0.0, 0.0), (5.0, 0.3)), free_costs, SPEC)
    assert len(straight) == 2 and abs(path_length_m(straight) - math.hypot(5.0, 0.3)) < 0.08


def test_estop_corridor_geometry() -> None:
    costs = np.zeros(SPEC.shape, np.uint8)
    cfg = NavConfig()
    state = RobotState(0.0, 0.0, 0.0)
    i = SPEC.cell_of(np.array([[0.6, 0.0]]))[0]
    costs[i[0], i[1]] = LETHAL  # 0.6 m ahead: within r + stopping distance = 0.67 m
    assert estop_triggered(costs, SPEC, state, cfg)
    assert not estop_triggered(costs, SPEC, RobotState(0.0, 0.0, math.pi), cfg)  # behind
    assert not estop_triggered(costs, SPEC, RobotState(0.0, 0.5, 0.0), cfg)  # 0.5 m to the side


class _StaticMap:
    def __init__(self, costs: np.ndarray) -> None:
        self._costs = costs
        self.updates = 0

    def update(self, frame: Frame) -> None:
        self.updates += 1

    def costs(self) -> tuple[np.ndarray, GridSpec]:
        return self._costs, SPEC


def _sense(state: RobotState) -> Frame:
    return Frame(np.zeros((2, 2), np.float32), Intrinsics.from_hfov(2, 2, 90.0))


def test_trial_reaches_goal_straight() -> None:
    m = _StaticMap(inflate(_corridor(), SPEC.resolution_m))
    res = run_trial(RobotState(0.0, 0.0, 0.0), (5.0, 0.0), _sense, m, lambda x, y: False)
    assert res.success and res.reason == "goal" and res.emergency_stops == 0
    assert 4.6 < res.distance_m < 5.2
    assert res.time_s < 5.0 / 0.5 + 2.0  # ~10 s at 0.5 m/s
    assert m.updates >= res.time_s / NavConfig().control_dt_s - 1


def test_trial_times_out_when_blocked() -> None:
    occ = _corridor()
    occ[70:72, :] = True
    res = run_trial(RobotState(0.0, 0.0, 0.0), (5.0, 0.0), _sense, _StaticMap(inflate(occ, 0.05)),
                    lambda x, y: False, NavConfig(time_limit_s=5.0))
    assert not res.success and res.reason == "timeout" and res.extra["no_path_steps"] > 0


class _PhantomAhead:
    """Empty corridor until the robot passes x = 0.4 m; then an obstacle appears 0.45 m ahead of it."""

    def __init__(self) -> None:
        self.empty = inflate(_corridor(), SPEC.resolution_m)
        self.blocked = inflate(_corridor(0.95), SPEC.resolution_m)
        self.seen = False

    def update(self, frame: Frame) -> None:
        self.seen |= frame.T_world_from_camera[0, 3] > 0.4

    def costs(self) -> tuple[np.ndarray, GridSpec]:
        return (self.blocked if self.seen else self.empty), SPEC


def _sense_pose(state: RobotState) -> Frame:
    T = np.eye(4)
    T[:2, 3] = state.x_m, state.y_m
    return Frame(np.zeros((2, 2), np.float32), Intrinsics.from_hfov(2, 2, 90.0), T_world_from_camera=T)


def test_estop_counts_one_stop_per_halt_and_robot_turns_free() -> None:
    """An obstacle appears inside the stopping distance: one halt, a turn in place, then a detour to the goal."""
    res = run_trial(RobotState(0.0, 0.0, 0.0), (3.0, 0.0), _sense_pose, _PhantomAhead(), lambda x, y: False,
                    NavConfig(time_limit_s=60.0))
    assert res.success, res.reason
    assert res.emergency_stops == 1
    assert np.abs(res.path_xy_m[:, 1]).max() > 0.5  # went round the 1 m wide obstacle


def test_empty_costmap_marks_nothing_around_the_robot_and_static_costmap_keeps_its_costs() -> None:
    from glaresim.nav import EmptyCostmap, StaticCostmap, pose_frame

    m = EmptyCostmap()
    m.update(pose_frame(RobotState(3.0, -0.4, 0.5)))
    costs, spec = m.costs()
    assert costs.shape == (240, 240) and not costs.any()
    assert spec == GridSpec.centred((3.0, -0.4))  # the 12 m window follows the robot
    frame = pose_frame(RobotState(3.0, -0.4, 0.5))
    np.testing.assert_allclose(frame.T_world_from_camera[:3, 3], [3.0, -0.4, 0.0])
    np.testing.assert_allclose(frame.T_world_from_camera[:2, 2], [math.cos(0.5), math.sin(0.5)])  # looks along yaw
    blocked = inflate(_corridor(2.5), SPEC.resolution_m)
    s = StaticCostmap(blocked, SPEC)
    s.update(frame)
    assert s.costs()[0] is not None and np.array_equal(s.costs()[0], blocked)
    # a robot on the empty map drives straight through the blob the static map goes round
    blind = run_trial(RobotState(0.0, 0.0, 0.0), (5.0, 0.0), pose_frame, EmptyCostmap(), lambda x, y: False)
    seeing = run_trial(RobotState(0.0, 0.0, 0.0), (5.0, 0.0), _sense, StaticCostmap(blocked, SPEC),
                       lambda x, y: False)
    assert blind.success and np.abs(blind.path_xy_m[:, 1]).max() < 0.06
    assert seeing.success and np.abs(seeing.path_xy_m[:, 1]).max() > 0.5
