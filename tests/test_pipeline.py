"""Unit tests of the reproduction pipeline's parts (statistics, config, caching, sequences, nav adapter)."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # until pyproject's package list includes pipeline*
    sys.path.insert(0, str(REPO))

from glaresim.errors import ConfigError, SceneError  # noqa: E402
from pipeline.config import EVAL_SEED_BASE, TRAINING_SEEDS, load_config  # noqa: E402
from pipeline.render import sequence_pose_indices  # noqa: E402
from pipeline.stages import cached_json, content_hash  # noqa: E402
from pipeline.tables import aggregate, mean_ci, render_tables, wilson_ci  # noqa: E402


def test_mean_ci_floor_clips_only_the_low_end():
    values = [0.0] * 8 + [10.0, 16.7]  # stops per 10 m: mostly none, two bad trials
    m, lo, hi, n = mean_ci(values)
    assert lo < 0 and n == 10
    assert mean_ci(values, floor=0.0) == (m, 0.0, hi, n)
    assert mean_ci([4.0, 5.0, 6.0], floor=0.0) == mean_ci([4.0, 5.0, 6.0])  # above the floor: unchanged


def test_mean_ci_matches_hand_computed_t_interval():
    m, lo, hi, n = mean_ci([1.0, 2.0, 3.0, float("nan")])
    # s = 1, n = 3, t_{0.975, 2} = 4.302652729749464
    half = 4.302652729749464 / math.sqrt(3.0)
    assert n == 3
    np.testing.assert_allclose([m, lo, hi], [2.0, 2.0 - half, 2.0 + half], rtol=1e-10)
    m1, lo1, hi1, n1 = mean_ci([0.5])
    assert (m1, n1) == (0.5, 1) and math.isnan(lo1) and math.isnan(hi1)


def test_wilson_interval_known_value():
    # 8 of 10: Wilson 95 % interval (0.4902, 0.9433) (textbook value)
    p, lo, hi, n = wilson_ci(8, 10)
    assert (p, n) == (0.8, 10)
    np.testing.assert_allclose([lo, hi], [0.4902, 0.9433], atol=5e-5)
    assert wilson_ci(0, 0)[3] == 0


def test_eval_seeds_are_disjoint_from_training_seeds():
    cfg = load_config("full")
    seeds = range(cfg.seed_base, cfg.seed_base + cfg.sequences_per_level)
    assert cfg.seed_base == EVAL_SEED_BASE
    assert not set(seeds) & set(TRAINING_SEEDS)
    assert cfg.sequences_per_level >= 20  # the paper's N >= 20
    with pytest.raises(ConfigError, match="overlaps the training seeds"):
        load_config("full", seed_base=5)


def test_config_file_errors_name_the_file(tmp_path):
    good = tmp_path / "c.json"
    good.write_text('{"sequences_per_level": 4, "levels": ["L2"]}')
    cfg = load_config("quick", good, frames_per_sequence=5)
    assert (cfg.sequences_per_level, cfg.levels, cfg.frames_per_sequence) == (4, ("L2",), 5)
    bad = tmp_path / "bad.json"
    bad.write_text('{"sequences_per_level": 4,')
    with pytest.raises(ConfigError, match=r"bad\.json: cannot read the reproduction config"):
        load_config("quick", bad)
    unknown = tmp_path / "unknown.json"
    unknown.write_text('{"sequence": 4}')
    with pytest.raises(ConfigError, match=r"unknown\.json: key 'sequence': unknown field"):
        load_config("quick", unknown)
    with pytest.raises(ConfigError, match="unknown method"):
        load_config("quick", methods=["naive", "tsdf"])


def test_nav_levels_are_a_subset_of_the_levels(tmp_path):
    assert load_config("quick").nav_levels_run == ("L0", "L1", "L2")
    path = tmp_path / "nav.json"
    path.write_text('{"nav_levels": ["L2", "L0"]}')
    assert load_config("quick", path).nav_levels_run == ("L0", "L2")  # in the levels' order
    with pytest.raises(ConfigError, match=r"key 'nav_levels': nav_levels must be a non-empty subset of levels"):
        load_config("quick", levels=["L0", "L1"], nav_levels=["L2"])
    with pytest.raises(ConfigError, match="nav_levels"):
        load_config("quick", nav_levels=[])


def test_sequence_pose_indices_deterministic_and_in_range():
    a = sequence_pose_indices(1000, 10003, 20, 6)
    b = sequence_pose_indices(1000, 10003, 20, 6)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(np.diff(a), 6)
    assert a[0] >= 0 and a[-1] < 1000
    starts = {int(sequence_pose_indices(1000, s, 20, 6)[0]) for s in range(10000, 10020)}
    assert len(starts) > 10  # sequences start at different places along the corridor
    np.testing.assert_array_equal(sequence_pose_indices(58, 1, 20, 3), np.arange(20) * 3 + 0)  # span 57 fits
    with pytest.raises(SceneError, match="too few for 20 frames"):
        sequence_pose_indices(57, 1, 20, 3)


def test_cached_json_reuses_only_matching_hash(tmp_path):
    path = tmp_path / "x.json"
    calls = []

    def compute():
        calls.append(1)
        return {"value": len(calls)}

    key = content_hash("a", {"n": 1})
    r1, reused1 = cached_json(path, key, compute)
    r2, reused2 = cached_json(path, key, compute)
    assert (r1["value"], reused1, r2["value"], reused2) == (1, False, 1, True)
    r3, reused3 = cached_json(path, content_hash("a", {"n": 2}), compute)
    assert (r3["value"], reused3) == (2, False)
    path.write_bytes(path.read_bytes()[:-5])  # a truncated file is recomputed, not trusted
    r4, reused4 = cached_json(path, content_hash("a", {"n": 2}), compute)
    assert (r4["value"], reused4) == (3, False)


def test_aggregate_and_tables_from_known_rows():
    seq = [{"methods": {"naive": {"FOR": f, "FSR": 1 - f, "HR_raw": 0.1, "SR_raw": 0.05, "RMSE_raw_m": 0.2,
                                  "HR_evidence": 0.1, "SR_evidence": 0.05, "RMSE_evidence_m": 0.2}}}
           for f in (0.1, 0.3)]
    runs = [{"methods": {"naive": {"success": s, "stops_per_10m": st, "PLR": plr, "detour": plr > 1.2,
                                   "time_to_goal_s": t}}}
            for s, st, plr, t in ((True, 2.0, 1.1, 10.0), (True, 4.0, 1.5, 14.0), (False, 6.0, float("nan"),
                                                                                  float("nan")))]
    res = aggregate({"L2": seq}, {"L2": runs})
    row = res["L2"]["naive"]
    assert row["FOR"] == pytest.approx(0.2) and row["FOR_n"] == 2
    assert row["FOR_ci95"][0] == 0.0  # a rate's interval is clipped to [0, 1]
    assert row["stops_per_10m"] == pytest.approx(4.0)
    assert row["success_rate"] == pytest.approx(2 / 3)
    assert row["PLR"] == pytest.approx(1.3) and row["PLR_n"] == 2  # successful trials only
    assert row["detour_rate"] == pytest.approx(0.5)
    assert row["time_to_goal_s"] == pytest.approx(12.0)
    md = render_tables(res, {})
    assert "| L2 | Naive fusion | 0.200" in md and "0.432" in md  # ours beside the paper's


def test_nav_adapter_drives_around_a_known_box():
    """The robot, sensing exact depth of an analytic corridor, reaches a goal behind a box without collision."""
    from glaresim.costmap import Fuser
    from glaresim.costmap.synthetic import CorridorSpec, corridor_depth, corridor_ground_truth
    from glaresim.frame import Frame, Intrinsics, robot_camera_pose
    from glaresim.nav import RobotState, run_trial
    from pipeline.nav import FuserCostmap, _collision_test

    spec = CorridorSpec()
    intr = Intrinsics.from_hfov(106, 60, 89.2)
    grid, occupied, _ = corridor_ground_truth(spec)
    collides = _collision_test(SimpleNamespace(grid=grid, occupied=occupied))

    def sense(state):
        T = robot_camera_pose(state.x_m, state.y_m, spec.camera_height_m, spec.pitch_down_deg,
                              math.degrees(state.yaw_rad))
        depth, _, _ = corridor_depth(intr, T, spec)
        return Frame(depth_m=depth, intrinsics=intr, T_world_from_camera=T, timestamp_s=0.0)

    from pipeline.config import load_config
    from pipeline.nav import nav_config

    ncfg = nav_config(load_config("full", nav_control_dt_s=0.2))
    box_y = 0.5 * (spec.box_min_m[1] + spec.box_max_m[1])  # start and goal in line with the box
    costmap = FuserCostmap(Fuser("naive", stride=1))
    # start 3.6 m before the box: eq. (1) with lambda 0.85 needs 8 frames (1.6 s here) to insert it
    res = run_trial(RobotState(1.0, box_y, 0.0), (6.0, box_y), sense, costmap, collides, ncfg)
    assert res.success, res.reason
    path = res.path_xy_m
    # every driven point keeps the footprint (0.22 m) off the box's footprint
    dx = np.maximum(np.maximum(spec.box_min_m[0] - path[:, 0], path[:, 0] - spec.box_max_m[0]), 0)
    dy = np.maximum(np.maximum(spec.box_min_m[1] - path[:, 1], path[:, 1] - spec.box_max_m[1]), 0)
    assert np.hypot(dx, dy).min() >= 0.22 - 0.05
    assert res.distance_m > 5.0  # it went around, not through
    assert len(costmap.update_ms) > 0
    assert collides(4.8, box_y) and not collides(3.0, -0.3)  # the box itself; free floor 0.7 m off the wall


def test_reference_length_stops_at_goal_tolerance():
    from pipeline.nav import _length_to_tolerance

    straight = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    assert _length_to_tolerance(straight, (3.0, 0.0), 0.3) == pytest.approx(2.7)
    bent = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]])  # 3 m, then 4 m up to the goal
    assert _length_to_tolerance(bent, (3.0, 4.0), 0.5) == pytest.approx(6.5)
    assert _length_to_tolerance(straight, (3.0, 0.0), 5.0) == pytest.approx(3.0)  # starts inside: whole path


def test_claims_check_reports_margins():
    from pipeline.tables import claims_check

    res = {"L2": {"naive": {"FOR": 0.2, "FSR": 0.8, "OR": 0.6}, "drm": {"FOR": 0.05, "FSR": 0.9, "OR": 0.58}},
           "L1": {"median": {"FOR": 0.01, "FSR": 0.95, "OR": 0.7}, "drm": {"FOR": 0.02, "FSR": 0.96, "OR": 0.7}}}
    lines = claims_check(res)
    assert "FOR 0.050 (paper 0.056), FSR 0.900 (paper 0.897), OR 0.580: met" in lines[0]
    assert any("L2: DRM+RGF vs Naive fusion" in c and "(-0.150)" in c and "beats it" in c for c in lines)
    assert any("L1: DRM+RGF vs Spatial median" in c and "(+0.010)" in c and "NOT beat it (FOR higher)" in c
               for c in lines)
    worse = claims_check({"L2": {"drm": {"FOR": 0.1, "FSR": 0.5, "OR": 0.5}, "naive": {"FOR": 0.1, "FSR": 0.4,
                                                                                       "OR": 0.5}}})
    assert "NOT met (FOR 0.044 above 0.056; FSR 0.397 below 0.897)" in worse[0]
    assert "ties it on FOR" in worse[1]
    # a map that marks nothing wins FOR and FSR; obstacle recall makes it lose
    blind = claims_check({"L2": {"drm": {"FOR": 0.0, "FSR": 1.0, "OR": 0.0},
                                 "naive": {"FOR": 0.05, "FSR": 0.95, "OR": 0.5}}})
    assert "NOT met (OR 0.000 below naive fusion's 0.500 - 0.05)" in blind[0]
    assert "does NOT beat it (OR lower by more than 0.05)" in blind[1]
    # where the rows know the glass, a miss says what OR the other cells give (a note: the verdict stands)
    glass = claims_check({"L2": {"drm": {"FOR": 0.05, "FSR": 0.95, "OR": 0.80, "OR_other": 0.94},
                                 "naive": {"FOR": 0.25, "FSR": 0.75, "OR": 0.87, "OR_other": 0.97}}})
    assert "NOT met (OR 0.800 below naive fusion's 0.870 - 0.05; without glass cells OR 0.940 vs 0.970)" in glass[0]
    assert "does NOT beat it (OR lower by more than 0.05; without glass cells OR 0.940 vs 0.970)" in glass[1]
    # without OR figures no claim is met
    assert "NOT beat it (OR" in claims_check({"L0": {"drm": {"FOR": 0.0, "FSR": 1.0},
                                                      "naive": {"FOR": 0.1, "FSR": 0.9}}})[0]


def test_readme_says_when_navigation_was_not_run(tmp_path):
    import dataclasses

    from pipeline.config import PRESETS
    from pipeline.report import write_readme

    def readme(trials: int) -> str:
        config = dataclasses.replace(PRESETS["tiny"], nav_trials_per_level=trials)
        meta = {"command": "glaresim reproduce", "machine": {"cpu": "x", "cores": 2, "os": "y", "python": "3.11"},
                "config": config.to_dict(), "seeds": [10000], "wall_time_s": 1.0}
        write_readme(tmp_path / "README.md", meta, "")
        return (tmp_path / "README.md").read_text()

    assert "navigation not run" in readme(0)
    assert "navigation not run" not in readme(1)


def test_stage_keys_change_with_the_fusion_defaults(monkeypatch):
    """The costmap and nav caches must not reuse results made under other CostmapConfig defaults."""
    import dataclasses

    import glaresim.config
    import pipeline.config
    import pipeline.fuse
    from pipeline.config import PRESETS
    from pipeline.nav import _method_key, nav_key_fields

    config = PRESETS["tiny"]

    def keys() -> tuple[str, str]:
        fuse = pipeline.fuse.fuse_key(config, "corridor_L2", 10000, "oracle")
        nav = _method_key("L2", 10000, "naive", nav_key_fields(config), "oracle")
        return fuse, nav

    before = keys()
    assert keys() == before  # deterministic
    other = dataclasses.replace(glaresim.config.CostmapConfig(), tau_r=0.2)
    monkeypatch.setattr(pipeline.fuse, "CostmapConfig", lambda: other)
    monkeypatch.setattr(glaresim.config, "CostmapConfig", lambda: other)
    # the stages take the run's CostmapConfig from ReproConfig.costmap_config (the defaults on its map backend)
    monkeypatch.setattr(pipeline.config, "CostmapConfig", lambda **kw: dataclasses.replace(other, **kw))
    after = keys()
    assert after[0] != before[0] and after[1] != before[1]


# --- issue 43: trials, paired statistics, per-kind outcomes, both maps, Table IV, resume ---------------------------

def test_default_trials_are_twenty_per_level_balanced_over_the_four_kinds():
    from pipeline.scenarios import SCENARIO_KINDS, scenario_kind

    cfg = load_config("full")
    assert cfg.nav_trials_per_level == 20
    kinds = [scenario_kind(cfg.seed_base + k, cfg.nav_scenario_kinds) for k in range(cfg.nav_trials_per_level)]
    assert {k: kinds.count(k) for k in SCENARIO_KINDS} == dict.fromkeys(SCENARIO_KINDS, 5)


def test_extra_maps_and_table4_fields():
    from glaresim.costmap import PAPER_METHOD
    from pipeline.config import GLASS_METHODS

    cfg = load_config("tiny", extra_maps=["tsdf"], glass="gt")
    tsdf = cfg.on_map("tsdf")
    assert (tsdf.map, tsdf.extra_maps) == ("tsdf", ())
    assert tsdf.nav_methods_run == ("naive", "gating", PAPER_METHOD, *GLASS_METHODS)  # drm-glass right after drm
    assert tsdf.costmap_config().backend == "tsdf" and cfg.costmap_config().backend == "grid"
    assert "extra_maps" in cfg.to_dict() and "extra_maps" not in load_config("tiny").to_dict()
    with pytest.raises(ConfigError, match="key 'extra_maps': extra_maps must name backends"):
        load_config("tiny", extra_maps=["grid"])  # the main map itself
    with pytest.raises(ConfigError, match="extra_maps"):
        load_config("tiny", extra_maps=["voxels"])
    with pytest.raises(ConfigError, match="key 'table4_frames': table4_frames must be >= 1"):
        load_config("tiny", table4_frames=0)
    with pytest.raises(ConfigError, match="table4_sequences must be >= 0"):
        load_config("tiny", table4_sequences=-1)
    with pytest.raises(ConfigError, match="need a glass source"):
        load_config("tiny", extra_map_nav_methods=list(GLASS_METHODS))
    full = load_config("full")
    assert (full.table4_width, full.table4_height, full.table4_range_m) == (848, 480, 5.0)
    assert full.table4_sequences >= 20 and full.table4_reference_renders >= 3


def test_reproduce_v4_config_asks_for_issue_43s_run():
    from glaresim.costmap import METHODS, PAPER_METHOD
    from pipeline.config import GLASS_METHODS, NAV_CONTROLS

    cfg = load_config("full", REPO / "pipeline" / "configs" / "reproduce-v4.json")
    assert cfg.description and cfg.glass is not None
    assert cfg.nav_trials_per_level >= 20 and cfg.nav_trials_per_level % len(cfg.nav_scenario_kinds) == 0
    assert set(cfg.nav_methods_run) == set(METHODS) | set(NAV_CONTROLS)  # every method, both controls
    assert cfg.extra_maps == ("tsdf",)
    assert {"naive", "gating", PAPER_METHOD, *GLASS_METHODS} <= set(cfg.on_map("tsdf").nav_methods_run)
    assert (cfg.table4_width, cfg.table4_height) == (848, 480) and cfg.table4_sequences >= 20
    assert cfg.levels == ("L0", "L1", "L2") and cfg.nav_levels_run == cfg.levels


def _trial(kind: str, results: dict[str, tuple[bool, float]]) -> dict:
    return {"scenario": {"kind": kind}, "methods": {
        m: {"success": ok, "reason": "goal" if ok else "collision", "estop": stops > 0, "stops_per_10m": stops,
            "PLR": 1.0 if ok else float("nan"), "detour": False, "time_to_goal_s": 10.0 if ok else float("nan")}
        for m, (ok, stops) in results.items()}}


def test_aggregate_adds_paired_tests_and_per_kind_rates():
    from pipeline.scenarios import SCENARIO_KINDS
    from pipeline.tables import significance_table

    # six scenarios: DRM+RGF succeeds in all, naive fusion in none (b = 6, c = 0: p = 2 * 0.5**6)
    kinds = ["box", "pillar", "glass_gap", "narrowing", "box", "pillar"]
    trials = [_trial(k, {"drm": (True, 0.0), "naive": (False, 2.0 + i)}) for i, k in enumerate(kinds)]
    seqs = [{"methods": {"drm": {"FOR": 0.1, "FSR": 0.9}, "naive": {"FOR": 0.1 + d, "FSR": 0.9}}}
            for d in (0.1, 0.2, 0.3, 0.2, 0.2)]
    res = aggregate({"L2": seqs}, {"L2": trials})
    naive, drm = res["L2"]["naive"], res["L2"]["drm"]
    assert "vs_drm" not in drm
    vs = naive["vs_drm"]
    assert (vs["success_b"], vs["success_c"], vs["success_n"]) == (6, 0, 6)
    assert vs["success_p"] == pytest.approx(2 * 0.5**6)
    assert vs["stops_per_10m_p"] == pytest.approx(2 / 64)  # six positive differences, exact Wilcoxon
    assert vs["for_diff"] == pytest.approx(0.2) and vs["for_diff_n"] == 5 and vs["for_diff_ci95"][0] > 0
    assert vs["fsr_diff"] == 0.0 and vs["fsr_diff_ci95"] == [0.0, 0.0]
    assert set(naive["by_kind"]) == set(SCENARIO_KINDS)
    assert naive["by_kind"]["box"]["success_rate_n"] == 2 and drm["by_kind"]["box"]["success_rate"] == 1.0
    assert drm["by_kind"]["glass_gap"]["success_rate_n"] == 1 and naive["by_kind"]["narrowing"]["successes"] == 0
    md = "\n".join(significance_table(res))
    assert "| main | L2 | Naive fusion | 0.0312 **yes** | 0.0312 **yes** | +0.200 [" in md
    assert "+0.000 [+0.000, +0.000] no" in md  # FSR: the same in every sequence


def test_oracle_glass_rows_are_labelled_as_the_oracle():
    from pipeline.config import GLASS_METHODS
    from pipeline.run import _label_glass_rows
    from pipeline.tables import method_label

    g = GLASS_METHODS[0]
    results = {"L2": {g: {"FOR": 0.1}, "naive": {"FOR": 0.2}}, "tsdf": {"L2": {g: {"FOR": 0.1}}}}
    _label_glass_rows(results, load_config("tiny", glass="gt", extra_maps=["tsdf"]))
    assert results["L2"][g]["glass_source"] == results["tsdf"]["L2"][g]["glass_source"] == "gt"
    assert "glass_source" not in results["L2"]["naive"]
    assert method_label(g, results["L2"][g]) == "DRM+RGF+glass (oracle glass)"
    assert method_label(g, {"glass_source": "head"}) == "DRM+RGF+glass (glass head head)"
    assert method_label("naive", results["L2"]["naive"]) == "Naive fusion"


def test_table4_frame_figures_from_known_depth():
    from pipeline.sensor import frame_figures
    from pipeline.tables import aggregate_table4

    fx, b = 43.0, 0.05  # band at 2 m: fx B / 2 = 1.075 px -> columns 0, 1 out
    gt = np.full((2, 10), 2.0, np.float32)
    gt[1] = 8.0  # beyond 5 m: not counted by the ruling
    ref = gt.copy()
    ref[0, 9] = 0.0  # no temporal reference at one pixel
    depth = gt.copy()
    depth[0, 2] = 0.0  # a hole among the 8 pixels of row 0
    depth[0, 3] = 3.0  # a spike (1 m off at 2 m)
    depth[0, 8] = 2.5  # a spike against both references
    depth[:, 0] = 0.0  # the band's holes: whole-frame only
    f = frame_figures(depth, gt, ref, fx, b, 5.0)
    assert f["pixels_share"] == pytest.approx(8 / 20) and f["reference_share"] == pytest.approx(7 / 8)
    assert f["HR"] == pytest.approx(1 / 8)
    assert f["SR"] == pytest.approx(2 / 6)  # valid with a reference: columns 3..8 (6), spikes at 3 and 8
    assert f["SR_exact"] == pytest.approx(2 / 7)  # valid: columns 3..9
    assert f["RMSE_exact_m"] == pytest.approx(math.sqrt((1.0**2 + 0.5**2) / 7))
    assert f["HR_whole"] == pytest.approx(3 / 20)  # columns 0 of both rows and the hole at (0, 2)
    seqs = [{"frames": 2, "rows": {"raw": f, "evidence": f}}, {"frames": 2, "rows": {"raw": f, "evidence": f}}]
    agg = aggregate_table4({"L2": seqs})
    assert agg["L2"]["raw"]["HR"] == pytest.approx(1 / 8) and agg["L2"]["raw"]["HR_n"] == 2
    assert agg["L2"]["raw"]["HR_ci95"] == [pytest.approx(1 / 8)] * 2 and agg["L2"]["evidence"]["frames"] == 4


def test_a_stage_interrupted_midway_resumes_without_redoing_finished_units(tmp_path, monkeypatch):
    """The costmap and Table IV stages store each (level, seed) unit as soon as it is done: a run killed in the
    middle of a stage recomputes only the units it had not finished."""
    import pipeline.fuse as fuse
    import pipeline.render as render
    import pipeline.sensor as sensor

    cfg = load_config("tiny", levels=["L0", "L2"], sequences_per_level=2, table4_sequences=2)
    folders = {cfg.seed_base + k: tmp_path / f"renders-{k}" for k in range(2)}
    calls: list[tuple[str, int]] = []
    stop_at = [3]

    def fake_load(folder, spec):
        return [SimpleNamespace(spec=spec, folder=folder)]

    def unit(name):
        def compute(frames, *args, **kwargs):
            calls.append((name, frames[0].spec))
            if len(calls) == stop_at[0]:
                raise KeyboardInterrupt  # the run is killed while computing its third unit
            return {"naive": {"FOR": 0.5}} if name == "fuse" else {"raw": {"HR": 0.5}}
        return compute

    monkeypatch.setattr(render, "load_sequence", fake_load)
    monkeypatch.setattr(fuse, "evaluate_sequence", unit("fuse"))
    monkeypatch.setattr(sensor, "evaluate_table4_sequence", unit("table4"))
    for name, run in (("fuse", lambda: fuse.fuse_stage(cfg, folders, tmp_path, None, "oracle")),
                      ("table4", lambda: sensor.sensor_stage(cfg, folders, tmp_path, None, "oracle"))):
        calls.clear()
        stop_at[0] = 3
        with pytest.raises(KeyboardInterrupt):
            run()
        assert len(calls) == 3
        calls.clear()
        stop_at[0] = 0
        results = run()
        assert len(calls) == 2, (name, calls)  # the third unit (interrupted) and the fourth; the first two reused
        assert sum(len(v) for v in results.values()) == 4
        calls.clear()
        run()
        assert calls == []  # all four stored now


def test_acceptance_and_targets_lines_say_what_is_missing_and_by_how_much():
    from pipeline.config import GLASS_METHODS
    from pipeline.tables import acceptance_check, targets_check

    g = GLASS_METHODS[0]
    kinds = ["box", "pillar", "glass_gap", "narrowing"] * 5
    # L2: drm-glass fails 4 of the 5 glass_gap trials (16/20 = 80 % overall); naive fusion succeeds nowhere
    trials = [_trial(k, {"drm": (True, 0.0), g: (not (k == "glass_gap" and i < 16), 0.0), "naive": (False, 1.0)})
              for i, k in enumerate(kinds)]
    seqs = [{"methods": {"drm": {"OR_other": 0.90}, "naive": {"OR_other": 0.97}, g: {"OR_other": 0.9}}}] * 5
    res = aggregate({"L2": seqs}, {"L2": trials})
    lines = acceptance_check(res, ("tsdf",))
    assert lines[0].startswith("every method has success_rate_n >= 20 at every level: NOT met (L0: no trials")
    assert lines[1] == "drm-glass rows: met (L2)" and lines[2] == "by_kind and vs_drm.success_p present: met"
    gating = {**res, "L2": {**res["L2"], "gating": {"FOR": 0.2}}}  # in the map tables, never driven
    assert "L2 gating not driven" in acceptance_check(gating)[0]
    assert lines[3] == "tsdf holds L0-L2: NOT met (holds [])"
    targets = targets_check(res)
    assert targets[0] == "L2: OR_other DRM+RGF 0.900 >= naive fusion's 0.970 - 0.05: NOT met (by 0.020)"
    assert targets[1].endswith("80.0 % of 20 trials >= 85 % (paper 91.4 %): NOT met (by 5.0 points)")
    assert targets[2].endswith("success in glass_gap trials 20.0 % of 5 >= 80 %: NOT met (by 60.0 points)")
    full = {lv: res["L2"] for lv in ("L0", "L1", "L2")} | {"tsdf": {lv: {} for lv in ("L0", "L1", "L2")}}
    assert acceptance_check(full, ("tsdf",))[0].endswith(": met") and acceptance_check(full, ("tsdf",))[3].endswith(
        ": met")
