"""drm-glass in the reproduction (issue 42 part 3): the ``glass`` field, the planner's ``nav_allow_unknown``, the
extra glass_gap scenarios, cache keys of the committed configs, and a tiny run with the oracle glass source."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from glaresim.errors import ConfigError, ModelError
from glaresim.grid import LETHAL, UNKNOWN, GridSpec
from glaresim.nav import NavConfig, plan_path
from pipeline.config import GLASS_GAP_SEED_BASE, load_config

REPO = Path(__file__).resolve().parents[1]
COMMITTED = REPO / "pipeline" / "configs" / "reproduce-rev5.json"
NEW_FIELDS = ("glass", "nav_allow_unknown", "glass_gap_scenarios", "rgb_direct")


def _write(tmp_path: Path, data: dict, name: str = "c.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def test_glass_config_round_trip(tmp_path):
    data = {"glass": "gt", "nav_allow_unknown": False, "glass_gap_scenarios": {"L2": 3, "L1": 2}}
    config = load_config("tiny", _write(tmp_path, data))
    # drm-glass joins right after drm, in the costmap stage and in the trials (before the controls)
    assert config.methods == ("naive", "gating", "drm")
    assert config.methods_run == ("naive", "gating", "drm", "drm-glass")
    assert config.nav_methods_run == ("naive", "drm", "drm-glass", "none", "gt")
    assert config.glass_gap_scenarios == (("L1", 2), ("L2", 3))  # in levels' order
    assert config.glass_gap_counts == {"L1": 2, "L2": 3}
    d = config.to_dict()
    assert d["glass"] == "gt" and d["nav_allow_unknown"] is False and d["glass_gap_scenarios"] == {"L1": 2, "L2": 3}
    again = load_config("tiny", _write(tmp_path, d, "again.json"))
    assert again == config
    # a method list that names drm-glass already is left as it is
    named = dataclasses.replace(config, methods=("drm-glass", "naive"))
    assert named.methods_run == ("drm-glass", "naive")
    # no glass source: the old lists, and the new fields are not written (configs before them read back equal)
    plain = load_config("tiny")
    assert plain.methods_run == plain.methods and plain.nav_methods_run == plain.nav_methods
    assert not set(NEW_FIELDS) & set(plain.to_dict())
    assert plain.glass_gap_counts == {}


def test_glass_config_errors(tmp_path):
    bad = _write(tmp_path, {"glass": "oracle"})
    with pytest.raises(ConfigError, match="unknown glass source 'oracle'") as err:
        load_config("tiny", bad)
    assert err.value.key == "glass" and err.value.path == bad and str(bad) in str(err.value)
    with pytest.raises(ConfigError, match=r"\['drm-glass'\] need a glass source") as err:
        load_config("tiny", methods=["naive", "drm-glass"])
    assert err.value.key == "glass"
    with pytest.raises(ConfigError, match="glass_gap_scenarios must map levels") as err:
        load_config("tiny", glass_gap_scenarios={"L3": 10})
    assert err.value.key == "glass_gap_scenarios"
    with pytest.raises(ConfigError, match="glass_gap_scenarios"):
        load_config("tiny", glass_gap_scenarios={"L1": -1})
    with pytest.raises(ConfigError, match="nav_allow_unknown must be true or false") as err:
        load_config("tiny", nav_allow_unknown="no")
    assert err.value.key == "nav_allow_unknown"


def test_missing_glass_weights_name_the_path(tmp_path):
    from pipeline.fuse import glass_source
    from pipeline.run import glass_key

    missing = tmp_path / "nowhere" / "glass.safetensors"
    config = load_config("tiny", glass=str(missing))
    for fn in (glass_key, glass_source):
        with pytest.raises(ModelError, match="glass-head weights not found") as err:
            fn(config)
        assert err.value.path == missing and str(missing) in str(err.value) and err.value.key == "glass"
    head = load_config("tiny", glass="head")
    if not (REPO / "models" / "glass.safetensors").is_file():  # not shipped yet: the default path is named
        with pytest.raises(ModelError, match=r"models/glass\.safetensors"):
            glass_key(head)
    assert glass_key(load_config("tiny", glass="gt")) == "gt" and glass_key(load_config("tiny")) is None


def test_glass_key_is_the_weight_files_hash(tmp_path):
    import hashlib

    from pipeline.run import glass_key

    path = tmp_path / "g.safetensors"
    path.write_bytes(b"not checked here: the key is the file's bytes")
    assert glass_key(load_config("tiny", glass=str(path))) == "glass:" + hashlib.sha256(path.read_bytes()).hexdigest()


def _old_fuse_key(config, spec, seed, rk):
    """fuse_key as it was before the glass field (4d515e1): the methods list, no glass key."""
    from pipeline.fuse import FUSE_VERSION
    from pipeline.render import preset_fingerprint, render_config
    from pipeline.stages import content_hash

    return content_hash("fuse", render_config(config), preset_fingerprint(config), spec, seed, list(config.methods),
                        config.costmap_stride, rk, config.costmap_config(), FUSE_VERSION)


# The trials' keys of the committed config (pipeline/configs/reproduce-rev5.json, level L2, seed 10000, reliability
# key 'drm:abc'), computed before the glass field existed (ff49299) with EMULATOR_REVISION 6 and PIPELINE_VERSION 3,
# which the test pins, so a later version bump does not make it fail; a change of nav_key_fields, SCENARIO_VERSION,
# TRIAL_VERSION, the preset or CostmapConfig does (as it should: they invalidate the committed trials' caches).
_REV5_NAV_KEYS_L2 = {
    "naive": "4b218893dd83022d8be59c7f463397151e11679b336fababd424990c7123ce6d",
    "drm": "5efacc2f6a833deebd4732873bf4f64f0d4f30cce1cbdf53c12f923b0297a04d",
}


def test_committed_configs_keep_their_cache_keys(monkeypatch):
    import glaresim.jobs
    import pipeline.stages
    from pipeline.fuse import fuse_key
    from pipeline.nav import _method_key, nav_key_fields

    recorded = json.loads((REPO / "pipeline" / "results" / "results.json").read_text())["meta"]["config"]
    for preset, path in (("full", COMMITTED), ("full", None), ("quick", None), ("tiny", None)):
        config = load_config(preset, path)
        assert not set(NEW_FIELDS) & set(config.to_dict())
        assert config.methods_run == config.methods and config.nav_methods_run == config.nav_methods
        for level in config.levels:
            spec = config.spec_of(level)
            assert fuse_key(config, spec, 10000, "drm:abc") == _old_fuse_key(config, spec, 10000, "drm:abc")
    # the committed results' config, field for field, with its command's --nav-trials 10 (the default is 20 since
    # issue 43; the trials' keys do not hold the count)
    rev5 = load_config("full", COMMITTED, nav_trials_per_level=10)
    assert rev5.to_dict() == recorded
    monkeypatch.setattr(glaresim.jobs, "EMULATOR_REVISION", 6)
    monkeypatch.setattr(pipeline.stages, "PIPELINE_VERSION", 3)
    sub = nav_key_fields(rev5)
    for method, key in _REV5_NAV_KEYS_L2.items():
        assert _method_key("L2", 10000, method, sub, "drm:abc") == key, method


def test_glass_source_enters_only_the_keys_of_drm_glass():
    from pipeline.fuse import fuse_key
    from pipeline.nav import _method_key, nav_key_fields

    plain = load_config("tiny")
    gt = load_config("tiny", glass="gt")
    spec = plain.spec_of("L2")
    fuse = {fuse_key(plain, spec, 10000, "oracle"), fuse_key(gt, spec, 10000, "oracle", "gt"),
            fuse_key(gt, spec, 10000, "oracle", "glass:00")}
    assert len(fuse) == 3  # a sequence file with drm-glass rows is not one without, nor one of another head
    sub = nav_key_fields(gt)
    assert sub == nav_key_fields(plain)
    for method in ("naive", "drm", "none", "gt"):  # the other methods' trials are reused
        assert _method_key("L2", 10000, method, sub, "oracle", "gt") == _method_key("L2", 10000, method, sub, "oracle")
    assert (_method_key("L2", 10000, "drm-glass", sub, "oracle", "gt")
            != _method_key("L2", 10000, "drm-glass", sub, "oracle", "glass:00"))
    # the planner setting: every trial's key, and only when it is not the old default
    strict = nav_key_fields(load_config("tiny", nav_allow_unknown=False))
    assert strict == sub | {"allow_unknown": False}


def test_rgb_direct_reaches_every_render_and_the_keys_only_when_set():
    from glaresim.render.colour_isp import DIRECT_MODES
    from pipeline.config import _RGB_DIRECT_MODES
    from pipeline.fuse import fuse_key
    from pipeline.nav import nav_key_fields
    from pipeline.render import emulator_settings

    assert _RGB_DIRECT_MODES == DIRECT_MODES
    plain, lamp = load_config("tiny"), load_config("tiny", rgb_direct="lamp_pass")
    assert "rgb_direct" not in plain.to_dict() and lamp.to_dict()["rgb_direct"] == "lamp_pass"
    assert emulator_settings(plain, 64, 40, 1).rgb_camera.direct == "path"
    assert emulator_settings(lamp, 64, 40, 1).rgb_camera.direct == "lamp_pass"
    assert nav_key_fields(lamp) == nav_key_fields(plain) | {"rgb_direct": "lamp_pass"}
    spec = plain.spec_of("L2")
    assert fuse_key(plain, spec, 10000, "oracle") != fuse_key(lamp, spec, 10000, "oracle")
    with pytest.raises(ConfigError, match="rgb_direct must be one of"):
        load_config("tiny", rgb_direct="raytraced")


def _unknown_corridor(free_gap: bool) -> tuple[np.ndarray, GridSpec]:
    """A 40 x 40 grid of free cells cut by a lethal wall at rows 18-21 (along x), crossed by a corridor of unknown
    cells at columns 18-21, and (``free_gap``) a free gap at columns 2-5."""
    spec = GridSpec((0.0, 0.0), (40, 40), 0.05)
    costs = np.zeros(spec.shape, np.uint8)
    costs[18:22, :] = LETHAL
    costs[18:22, 18:22] = UNKNOWN
    if free_gap:
        costs[18:22, 2:6] = 0
    return costs, spec


def test_allow_unknown_false_refuses_unknown_cells():
    from pipeline.nav import nav_config

    start, goal = (0.2, 1.0), (1.8, 1.0)  # (x, y): row 4 -> row 36, both at column 20
    for free_gap in (False, True):
        costs, spec = _unknown_corridor(free_gap)
        through = plan_path(costs, spec, start, goal, NavConfig(allow_unknown=True))
        assert through is not None
        ij = spec.cell_of(through)
        assert (costs[ij[:, 0], ij[:, 1]] == UNKNOWN).any()  # straight across the unknown corridor
        refused = plan_path(costs, spec, start, goal, NavConfig(allow_unknown=False))
        if not free_gap:
            assert refused is None  # the only way is unknown
        else:
            ij = spec.cell_of(refused)
            cells = costs[ij[:, 0], ij[:, 1]]
            assert not (cells == UNKNOWN).any() and not (cells == LETHAL).any()
            assert ij[:, 1].min() <= 5  # round through the free gap at columns 2-5
    assert nav_config(load_config("tiny")).allow_unknown is True  # Nav2's allow_unknown: true, as before
    assert nav_config(load_config("tiny", nav_allow_unknown=False)).allow_unknown is False


def test_aggregate_by_kind_counts_each_kinds_trials():
    from pipeline.tables import aggregate_by_kind

    def trial(kind: str, ok: bool) -> dict:
        run = {"success": ok, "reason": "goal" if ok else "collision", "estop": False, "stops_per_10m": 0.0,
               "PLR": 1.0 if ok else float("nan"), "detour": False, "time_to_goal_s": 10.0 if ok else float("nan")}
        return {"scenario": {"kind": kind}, "methods": {"drm": run}}

    nav = {"L1": [trial("box", True), trial("glass_gap", False), trial("glass_gap", True), trial("glass_gap", False)]}
    by_kind = aggregate_by_kind(nav)
    assert set(by_kind["L1"]) == {"box", "glass_gap"}
    g = by_kind["L1"]["glass_gap"]["drm"]
    assert (g["nav_trials"], g["successes"], g["collisions"]) == (3, 1, 2)
    assert g["success_rate"] == pytest.approx(1 / 3)
    assert by_kind["L1"]["box"]["drm"]["successes"] == 1


@pytest.mark.slow
def test_reproduce_tiny_with_the_glass_oracle(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(REPO))
    import pipeline

    config = load_config("tiny", levels=["L2"], sequences_per_level=1, methods=["naive", "drm"],
                         nav_methods=["drm", "none"], reliability="oracle", glass="gt",
                         glass_gap_scenarios={"L2": 1})
    out = tmp_path / "run"
    result = pipeline.reproduce(config, out)
    rows = result["L2"]
    assert list(rows) == ["naive", "drm", "drm-glass", "none"]
    for method in ("naive", "drm", "drm-glass"):
        for metric in ("FOR", "FSR", "OR", "OR_glass", "OR_other"):
            assert f"{metric}_ci95" in rows[method] and rows[method][f"{metric}_n"] <= 1, (method, metric)
        assert 0.0 <= rows[method]["FOR"] <= 1.0
    meta = result["meta"]
    assert meta["glass"].startswith("oracle") and meta["glass_key"] == "gt"
    assert meta["methods"] == ["naive", "drm", "drm-glass"]
    assert meta["nav"]["allow_unknown"] is True
    # one regular trial (seed 10000) and one extra glass_gap scenario per driven method
    extra = meta["glass_gap_seeds"].get("L2", [])
    skipped = meta["glass_gap_skipped"].get("L2", [])
    assert len(extra) == 1 and extra[0] == GLASS_GAP_SEED_BASE + len(skipped)
    assert rows["drm-glass"]["nav_trials"] == rows["drm"]["nav_trials"] == 2
    assert meta["nav_by_kind"]["L2"]["glass_gap"]["drm-glass"]["nav_trials"] == 1
    assert meta["nav_by_kind"]["L2"]["glass_gap"]["none"]["collisions"] == 1  # the scenario blocks a blind robot
    tables = (out / "tables.md").read_text()
    # the oracle's rows say so (issue 43: never presented as a learned head's); the per-kind table's rows too
    assert "| L2 | DRM+RGF+glass (oracle glass) |" in tables and "per obstacle kind" in tables
    assert "| L2 | DRM+RGF+glass |" not in tables and "| L2 | glass_gap | DRM+RGF+glass (oracle glass) |" in tables
    assert rows["drm-glass"]["glass_source"] == "gt"
    assert rows["drm-glass"]["by_kind"]["glass_gap"]["success_rate_n"] == 1
    readme = (out / "README.md").read_text()
    assert "allow_unknown: true" in readme and "glass source of DRM+RGF+glass" in readme
    assert json.loads((out / "results.json").read_text())["meta"]["nav"]["allow_unknown"] is True


def test_glass_nav_config_asks_for_issue_42s_trials():
    config = load_config("full", REPO / "pipeline" / "configs" / "glass-nav.json")
    assert config.glass == "head" and config.nav_allow_unknown is True and config.description
    assert {"naive", "drm", "drm-glass"} <= set(config.nav_methods_run)
    assert all(config.glass_gap_counts.get(lv, 0) >= 10 for lv in ("L1", "L2"))
    # the regular scenarios are the other kinds, each at least 4 times per level (seeds cycle through the kinds)
    from pipeline.scenarios import scenario_kind

    kinds = [scenario_kind(config.seed_base + k, config.nav_scenario_kinds) for k in range(config.nav_trials_per_level)]
    assert set(kinds) == {"box", "pillar", "narrowing"} and min(kinds.count(k) for k in set(kinds)) >= 4


def test_reproduce_cli_glass_errors(tmp_path, monkeypatch, capsys):
    from glaresim.cli import main

    monkeypatch.syspath_prepend(str(REPO))
    base = ["reproduce", "--out", str(tmp_path / "o"), "--tiny", "--reliability", "oracle"]
    assert main([*base, "--glass", "oracle"]) == 2
    assert "unknown glass source 'oracle'" in capsys.readouterr().err
    missing = tmp_path / "missing-glass.safetensors"
    assert main([*base, "--glass", str(missing)]) == 2
    err = capsys.readouterr().err
    assert str(missing) in err and "glass-head weights not found" in err
    assert not (tmp_path / "o" / "cache" / "renders").exists()  # refused before anything was rendered
