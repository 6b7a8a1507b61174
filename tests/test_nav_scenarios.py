"""Navigation scenarios: the obstacle is where the ground truth says, the blind control collides with it, the
ground-truth map drives round it, the statistics and the pictures of the trials."""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # until pyproject's package list includes pipeline*
    sys.path.insert(0, str(REPO))

from glaresim.costmap.output import legend_panel  # noqa: E402
from glaresim.errors import ConfigError  # noqa: E402
from glaresim.scene import build, gt_occupancy, load_spec, scene_grid  # noqa: E402
from pipeline.config import load_config  # noqa: E402
from pipeline.nav import nav_config, run_nav_trial, scenario_config  # noqa: E402
from pipeline.scenarios import (  # noqa: E402
    SCENARIO_KINDS,
    ScenarioConfig,
    blind_path,
    build_scenario,
    footprint_collision,
    lane_endpoints,
)
from pipeline.tables import aggregate, nav_checks, render_tables, too_easy_levels, wilson_ci  # noqa: E402
from pipeline.trial_picture import TRIAL_LEGEND  # noqa: E402

FULL = load_config("full")
NAV = nav_config(FULL)
CFG = scenario_config(FULL)  # start 1.5 m, goal 5 m further, obstacle at 60 %


def _occupied_at(occ: np.ndarray, grid, x: float, y: float) -> bool:
    ij = grid.cell_of(np.array([[x, y]]))[0]
    return bool(occ[ij[0], ij[1]])


@pytest.mark.parametrize("seed", [10000, 10001, 10002, 10003])
def test_obstacle_lies_on_the_straight_line_and_in_the_ground_truth(seed):
    scene, sc = build_scenario("L2", seed, CFG, NAV)
    base = build(load_spec("corridor_L2"), seed)
    assert sc.kind == SCENARIO_KINDS[seed % 4]  # the kinds in turn: box, pillar, glass_gap, narrowing
    (x0, y0, _), (x1, y1) = sc.start, sc.goal_xy_m
    assert (x0, x1) == (1.5, 6.5) and sc.block_x_m == pytest.approx(1.5 + 0.6 * 5.0)
    y_line = y0 + (sc.block_x_m - x0) / (x1 - x0) * (y1 - y0)  # the straight start-goal line at the obstacle
    grid = scene_grid(scene)
    occ, occ_base = gt_occupancy(scene, grid), gt_occupancy(base, grid)
    assert _occupied_at(occ, grid, sc.block_x_m, y_line)  # the ground truth has the obstacle on the line ...
    assert not _occupied_at(occ_base, grid, sc.block_x_m, y_line)  # ... which the corridor alone leaves free
    # the obstacle's own vertices cover the line point (an exact footprint, not a rasterised one)
    covers = []
    for name in sc.obstacle_names:
        v = np.asarray(scene.mesh(name).mesh.vertices)
        lo, hi = v[:, :2].min(axis=0), v[:, :2].max(axis=0)
        np.testing.assert_allclose(sc.obstacle_bounds_xy_m[sc.obstacle_names.index(name)], [*lo, *hi], atol=1e-6)
        covers.append(lo[0] - 1e-9 <= sc.block_x_m <= hi[0] + 1e-9 and lo[1] <= y_line <= hi[1])
    assert any(covers)
    if sc.gap_y_m is not None:  # the gap itself is free floor, at least 0.8 m wide, beside the line
        g0, g1 = sc.gap_y_m
        assert g1 - g0 >= 0.8 - 1e-9 and not g0 <= y_line <= g1
        assert not _occupied_at(occ, grid, sc.block_x_m, 0.5 * (g0 + g1))
    glass = gt_occupancy(scene, grid, classes=("glass",))
    assert _occupied_at(glass, grid, sc.block_x_m, y_line) == (sc.kind == "glass_gap")
    # the base scene is left alone: with_meshes returned a new one
    assert len(scene.meshes) == len(base.meshes) + len(sc.obstacle_names) - len(sc.cleared)
    assert not any(m.name.startswith("scenario_") for m in base.meshes)


def test_scenarios_are_deterministic_and_lamps_hang_over_the_way():
    a_scene, a = build_scenario("L1", 10002, CFG, NAV)
    b_scene, b = build_scenario("L1", 10002, CFG, NAV)
    assert a == b
    for name in a.obstacle_names:
        np.testing.assert_array_equal(a_scene.mesh(name).mesh.vertices, b_scene.mesh(name).mesh.vertices)
    (x0, y0, _), (x1, y1) = a.start, a.goal_xy_m
    assert len(a.lamps_overhead_x_m) >= 1
    for x_lamp in a.lamps_overhead_x_m:  # the straight line passes under each listed panel
        k = [m for m in a_scene.meshes if m.name.startswith("lamp_")
             and abs(np.asarray(m.mesh.vertices)[:, 0].mean() - x_lamp) < 1e-3]
        v = np.asarray(k[0].mesh.vertices)
        y_line = y0 + (x_lamp - x0) / (x1 - x0) * (y1 - y0)
        assert v[:, 1].min() <= y_line <= v[:, 1].max() and x0 <= x_lamp <= x1
    assert a_scene.mesh("floor").material.class_name == "glossy"  # L1: semi-gloss floor (reflections)
    l2, _ = build_scenario("L2", 10002, CFG, NAV)
    assert l2.mesh("floor").material.class_name == "mirror"


def test_blind_path_collides_only_because_of_the_obstacle():
    scene, sc = build_scenario("L0", 10000, CFG, NAV)  # a box
    base = build(load_spec("corridor_L0"), 10000)
    start, goal = lane_endpoints(base, CFG.start_x_m, CFG.goal_distance_m)
    path = blind_path(start, goal, NAV)
    assert np.hypot(*(path[-1] - np.asarray(goal))) <= NAV.goal_tolerance_m  # in free space it gets there
    grid = scene_grid(scene)
    r = NAV.footprint_radius_m
    hit_base = footprint_collision(gt_occupancy(base, grid), grid, r)
    hit = footprint_collision(gt_occupancy(scene, grid), grid, r)
    assert not any(hit_base(x, y) for x, y in path)
    first = next(k for k, (x, y) in enumerate(path) if hit(x, y))
    np.testing.assert_allclose(path[first], sc.blind_collision_xy_m)
    x_lo, _, x_hi, _ = sc.obstacle_bounds_xy_m[0]
    assert x_lo - r - 0.25 <= path[first][0] <= x_hi  # it meets the box's front (one 0.2 m step at most early)


@pytest.mark.parametrize(("level", "seed"), [("L0", 10000), ("L2", 10002)])  # a box; a glass partition with a gap
def test_control_collides_and_ground_truth_map_goes_round(tmp_path, level, seed):
    config = dataclasses.replace(FULL, nav_picture_tile_px=64, nav_picture_columns=4)
    picture = tmp_path / f"{level}_s{seed}.png"
    res = run_nav_trial(level, seed, ("none", "gt"), config, None, picture)
    sc = res["scenario"]
    none, gt = res["methods"]["none"], res["methods"]["gt"]
    assert none["reason"] == "collision" and none["collision"] and not none["success"]
    assert none["emergency_stops"] == 0  # a map that marks nothing never stops: it drives into the obstacle
    np.testing.assert_allclose(none["path_xy_m"][-1], sc["blind_collision_xy_m"], atol=1e-4)
    assert gt["reason"] == "goal" and gt["success"] and not gt["collision"]
    p = np.asarray(gt["path_xy_m"])
    y_at = float(np.interp(sc["block_x_m"], p[:, 0], p[:, 1]))  # where the oracle crossed the obstacle's line
    if sc["gap_y_m"] is not None:
        g0, g1 = sc["gap_y_m"]
        assert g0 + 0.19 <= y_at <= g1 - 0.19  # through the gap, the footprint inside it
    else:
        _, b_lo, _, b_hi = sc["obstacle_bounds_xy_m"][0]
        assert (y_at >= b_hi + 0.19) if sc["detour_side"] > 0 else (y_at <= b_lo - 0.19)
    assert gt["distance_m"] > np.hypot(sc["goal"][0] - sc["start"][0], sc["goal"][1] - sc["start"][1]) - 0.31
    for m in ("none", "gt"):  # the same start for both: one paired scenario
        np.testing.assert_allclose(res["methods"][m]["path_xy_m"][0], sc["start"][:2], atol=1e-4)

    import cv2

    img = cv2.imread(str(picture))
    assert res["picture"] == picture.name
    legend_h = 6 + len(TRIAL_LEGEND) * 16 + 4 + 3 + 14 + 6  # legend_panel's rows, then the 1 m bar and its label
    legend_w = legend_panel(TRIAL_LEGEND, 0.05, 1.0).shape[1]  # the widest label's (any 1 m bar here is shorter)
    assert img.shape[:2] == (max(2 * 64, legend_h), 4 * 64 + legend_w)
    tiles = img[:2 * 64, :4 * 64]  # a row per method, a column per moment; the legend to their right
    missed = np.all(tiles == (235, 190, 120), axis=-1)  # ground-truth obstacles the map does not mark
    assert missed[:64].sum() > 50 and missed[64:].sum() == 0  # the control misses them; the oracle none


def test_nav_stage_pairs_every_method_with_one_scenario(tmp_path, monkeypatch):
    import pipeline.nav as nav
    import pipeline.scenarios as scenarios

    calls = []
    real = scenarios.build_scenario

    def counting(level, seed, *args):
        calls.append((level, seed))
        return real(level, seed, *args)

    monkeypatch.setattr(scenarios, "build_scenario", counting)
    config = dataclasses.replace(FULL, levels=("L1",), nav_trials_per_level=2, nav_methods=("none", "gt"),
                                 nav_picture_tile_px=32, nav_picture_columns=2)
    out = nav.nav_stage(config, tmp_path, None, "oracle")
    assert calls == [("L1", 10000), ("L1", 10001)]  # one scenario per trial, held-out seeds, shared by methods
    assert [t["scenario"]["kind"] for t in out["L1"]] == ["box", "pillar"]
    assert all((tmp_path / "nav" / t["picture"]).is_file() for t in out["L1"])
    again = nav.nav_stage(config, tmp_path, None, "oracle")  # cached: the scenarios are not rebuilt
    assert len(calls) == 2 and again["L1"][0]["methods"] == out["L1"][0]["methods"]
    (tmp_path / "nav" / "L1_s10001.png").unlink()  # a missing picture is redrawn from its methods' inputs
    nav.nav_stage(config, tmp_path, None, "oracle")
    assert len(calls) == 2 and (tmp_path / "nav" / "L1_s10001.png").is_file()
    (tmp_path / "nav" / "L1_s10001_gt.npz").unlink()  # a result without its picture input is driven again, alone
    log: list[str] = []
    again = nav.nav_stage(config, tmp_path, None, "oracle", log.append)
    assert calls[-1] == ("L1", 10001) and len(calls) == 3 and again == out
    assert [line.split(": drove ")[1].split(" (")[0] for line in log if ": drove " in line] == ["gt"]


def test_wilson_interval_hand_values():
    np.testing.assert_allclose(wilson_ci(0, 10)[1:3], [0.0, 0.2775], atol=5e-5)
    np.testing.assert_allclose(wilson_ci(5, 10)[1:3], [0.2366, 0.7634], atol=5e-5)
    np.testing.assert_allclose(wilson_ci(10, 10)[1:3], [0.7225, 1.0], atol=5e-5)


def _runs(reasons: list[str], stops: list[int]) -> list[dict]:
    out = []
    for reason, n in zip(reasons, stops, strict=True):
        out.append({"success": reason == "goal", "reason": reason, "estop": n > 0, "emergency_stops": n,
                    "stops_per_10m": n * 10.0 / 4.0, "PLR": 1.1 if reason == "goal" else float("nan"),
                    "detour": False, "time_to_goal_s": 10.0 if reason == "goal" else float("nan")})
    return out


def test_aggregate_counts_outcomes_and_flags_too_easy_scenarios():
    methods = {"naive": _runs(["goal"] * 5 + ["collision"] * 3 + ["timeout"] * 2, [0, 1, 0, 0, 2, 0, 0, 0, 3, 1]),
               "none": _runs(["collision"] * 9 + ["goal"], [0] * 10),
               "gt": _runs(["goal"] * 10, [0] * 10)}
    trials = [{"methods": {m: runs[k] for m, runs in methods.items()}} for k in range(10)]
    res = aggregate({}, {"L2": trials})
    row = res["L2"]["naive"]
    assert (row["successes"], row["collisions"], row["timeouts"], row["estop_trials"], row["nav_trials"]) == (
        5, 3, 2, 4, 10)
    np.testing.assert_allclose(row["success_rate_ci95"], [0.2366, 0.7634], atol=5e-5)
    assert row["collision_rate"] == pytest.approx(0.3) and row["timeout_rate"] == pytest.approx(0.2)
    assert row["estop_rate"] == pytest.approx(0.4) and row["estop_rate_n"] == 10
    assert row["stops_per_10m"] == pytest.approx(0.7 * 2.5)  # 7 stops over 10 trials of 4 m
    assert too_easy_levels(res) == []
    lines = nav_checks(res)
    assert "L2: control (empty map) collided in 9 of 10 trials: the scenarios test obstacle detection" in lines
    assert "L2: oracle (ground-truth map) reached the goal in 10 of 10 trials" in lines
    md = render_tables(res, {})
    assert "| L2 | Naive fusion | 10 | 50.0 [23.7, 76.3] | 30.0 [10.8, 60.3] | 20.0 [5.7, 51.0] |" in md
    # a control that reaches the goal in half the trials means the obstacles are not in the way
    easy = [{"methods": {"none": r}} for r in _runs(["collision"] * 5 + ["goal"] * 5, [0] * 10)]
    res_easy = aggregate({}, {"L1": easy})
    assert too_easy_levels(res_easy) == ["L1"]
    assert "scenario set TOO EASY" in nav_checks(res_easy)[0] and "TOO EASY" in render_tables(res_easy, {})


def test_closed_loop_claim_compares_drm_with_naive_and_gating():
    naive = _runs(["goal"] * 3 + ["timeout"] * 7, [2] * 10)  # 5 stops / 10 m
    gating = _runs(["goal"] * 8 + ["collision"] * 2, [0] * 10)
    better = _runs(["goal"] * 8 + ["collision"] * 2, [0] * 9 + [1])  # 0.25 stops / 10 m
    worse = _runs(["goal"] * 7 + ["collision"] * 3, [0] * 10)

    def claim(drm: list[dict]) -> str:
        trials = [{"methods": {"naive": naive[k], "gating": gating[k], "drm": drm[k]}} for k in range(10)]
        return next(c for c in nav_checks(aggregate({}, {"L2": trials})) if "closed-loop claim" in c)

    assert claim(better) == ("L2: DRM+RGF reached the goal in 8/10 trials vs Naive fusion 3/10, Validity/range "
                             "gating 8/10; stops / 10 m 0.25 vs naive fusion's 5.00: closed-loop claim met")
    assert claim(worse).endswith("NOT met (fewer successes than validity/range gating)")
    many_stops = _runs(["goal"] * 8 + ["collision"] * 2, [3] * 10)  # 7.5 stops / 10 m
    assert claim(many_stops).endswith("NOT met (more stops / 10 m than naive fusion)")
    # without DRM+RGF's trials there is no claim to check
    assert not [c for c in nav_checks(aggregate({}, {"L2": [{"methods": {"naive": r}} for r in naive]}))
                if "claim" in c]


def test_config_defaults_and_validation():
    assert FULL.nav_trials_per_level == 20 and (FULL.nav_width, FULL.nav_height) == (424, 240)
    assert {"none", "gt"} <= set(FULL.nav_methods) and FULL.nav_scenario_kinds == SCENARIO_KINDS
    with pytest.raises(ConfigError, match="unknown method"):
        load_config("full", nav_methods=["naive", "blind"])
    with pytest.raises(ConfigError, match="nav_scenario_kinds"):
        load_config("full", nav_scenario_kinds=["wall"])
    with pytest.raises(ConfigError, match=r"nav_goal_distance_m must be in \[2, 5.5\]"):
        load_config("full", nav_goal_distance_m=1.0)
    with pytest.raises(ConfigError, match="at least 2 m"):
        ScenarioConfig(goal_distance_m=1.5)


def test_footprint_collision_known_distances():
    from glaresim.grid import GridSpec

    grid = GridSpec((0.0, 0.0), (40, 40), 0.05)
    occ = np.zeros(grid.shape, bool)
    occ[20, 20] = True  # cell centre (1.025, 1.025)
    hit = footprint_collision(occ, grid, 0.22)
    assert hit(1.025 + 0.15, 1.025)  # 3 cells: 0.15 < 0.22 - 0.025
    assert not hit(1.025 + 0.20, 1.025)  # 4 cells: 0.20 >= 0.195
    assert hit(-0.1, 1.0)  # off the grid
    assert not footprint_collision(np.zeros(grid.shape, bool), grid, 0.22)(1.0, 1.0)
    assert math.isclose(0.22 - 0.5 * grid.resolution_m, 0.195)


def test_only_drm_trials_render_the_rgb_camera(monkeypatch):
    """The RGB camera costs a sixth to a third of a nav frame and only DRM-Net reads it: the other methods' frames go
    without it (their depth is the same bytes, tests/test_emulate_api.py), DRM+RGF's always carry it."""
    from glaresim.render.emulator import Emulator

    class Enough(Exception):
        pass

    real_frame = Emulator.frame
    config = dataclasses.replace(FULL, nav_width=32, nav_height=24, nav_spp=1)
    for method in ("naive", "drm"):
        seen: list[tuple[str, bool]] = []

        def recording(self, *args, rgb=None, seen=seen, **kw):
            if len([k for k, _ in seen if k == "frame"]) == 3:
                raise Enough  # three control steps tell: the trial need not reach its end
            seen.append(("frame", bool(rgb)))
            return real_frame(self, *args, rgb=rgb, **kw)

        def reliability(frame, previous=None, seen=seen):
            seen.append(("drm input", frame.rgb is not None))
            return np.ones(frame.depth_m.shape, np.float32)

        monkeypatch.setattr(Emulator, "frame", recording)
        with pytest.raises(Enough):
            run_nav_trial("L0", 10000, (method,), config, reliability)
        wants = method == "drm"
        assert [has for kind, has in seen if kind == "frame"] == [wants] * 3, method
        if wants:  # every frame DRM-Net saw had its RGB
            assert [has for kind, has in seen if kind == "drm input"] == [True] * 3
