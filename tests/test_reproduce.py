"""`glaresim reproduce --tiny`: the whole stage chain runs, its outputs parse, and reruns reuse the caches."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow

METRICS = ("FOR", "FSR", "HR_raw", "SR_raw", "RMSE_raw_m", "HR_evidence", "SR_evidence", "RMSE_evidence_m")
NAV_METRICS = ("stops_per_10m", "success_rate", "PLR", "detour_rate", "time_to_goal_s", "collision_rate",
               "timeout_rate", "estop_rate")


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    from glaresim.cli import main

    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_reproduce_tiny_end_to_end(tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(REPO))  # until pyproject's package list includes pipeline*
    out = tmp_path / "run"
    rc, stdout, stderr = _run(["reproduce", "--out", str(out), "--tiny", "--reliability", "oracle"], capsys)
    assert rc == 0, stderr
    for name in ("results.json", "tables.md", "fig3.png", "fig4.png", "README.md"):
        assert (out / name).is_file(), name
    for png in ("fig3.png", "fig4.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    results = json.loads((out / "results.json").read_text())
    for level in ("L0", "L1", "L2"):
        for method in ("naive", "gating", "drm"):
            row = results[level][method]
            for m in METRICS:  # SR / RMSE are undefined (n < 2) where a tiny frame has no valid pixel
                assert f"{m}_ci95" in row and 0 <= row[f"{m}_n"] <= 2, (level, method, m)
            for m in ("FOR", "FSR", "HR_raw", "HR_evidence"):
                assert row[f"{m}_n"] == 2, (level, method, m)
            for key in ("FOR", "FSR", "HR_raw"):
                assert 0.0 <= row[key] <= 1.0
        for method in ("naive", "drm", "none", "gt"):  # the driven methods and the two controls
            for m in NAV_METRICS:
                assert m in results[level][method], (level, method, m)
            row = results[level][method]
            assert row["successes"] + row["collisions"] + row["timeouts"] == row["nav_trials"] == 1
        # the scenario has an obstacle in the way: the map that marks nothing hits it, the ground truth goes round
        assert results[level]["none"]["collisions"] == 1 and results[level]["gt"]["successes"] == 1
        picture = out / "nav" / f"{level}_s10000.png"
        assert picture.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"(nav/{level}_s10000.png)" in (out / "README.md").read_text()
        # same raw input for every method; the evidence after the gate cannot have fewer holes than the input
        assert results[level]["gating"]["HR_raw"] == results[level]["naive"]["HR_raw"]
        assert results[level]["drm"]["HR_evidence"] >= results[level]["drm"]["HR_raw"] - 1e-12
    meta = results["meta"]
    assert meta["reliability"].startswith("oracle")
    assert meta["seeds"] == [10000, 10001] and meta["nav_seeds"] == [10000]
    assert meta["nav_too_easy_levels"] == []
    from glaresim.jobs import EMULATOR_REVISION

    assert meta["emulator_revision"] == EMULATOR_REVISION  # tables say which emulator made them
    assert f"emulator revision {EMULATOR_REVISION}" in (out / "README.md").read_text()
    assert meta["runtime"]["resolution"] == [64, 40] and meta["runtime"]["total_ms"] > 0
    assert math.isclose(meta["runtime"]["total_ms"], meta["runtime"]["drm_ms"] + meta["runtime"]["rgf_costmap_ms"])
    tables = (out / "tables.md").read_text()
    for title in ("Table IV analog", "Table V analog", "Table VI analog", "Table VII analog"):
        assert title in tables
    assert "evidence after DRM gating" in tables and "raw sensor depth" in tables
    readme = (out / "README.md").read_text()
    assert "glaresim reproduce --out" in readme and "--tiny" in readme and "wall time" in readme
    assert "Table V analog" in stdout

    # rerun: every stage is reused from the caches, the results are the same
    rc, _, stderr2 = _run(["reproduce", "--out", str(out), "--tiny", "--reliability", "oracle"], capsys)
    assert rc == 0
    assert "0 frames rendered" in stderr2 and "cached" in stderr2 and ": drove " not in stderr2
    again = json.loads((out / "results.json").read_text())
    assert again["L2"]["drm"] == results["L2"]["drm"]

    # DRM-Net weights instead of the oracle: renders reused, the drm rows recomputed with the model
    from glaresim.drm import DRMNet, save_model

    weights = save_model(tmp_path / "drm.safetensors", DRMNet())
    nav_cache = out / "cache" / "nav"
    stamps = {p.name: p.stat().st_mtime_ns for p in nav_cache.glob("L*_s10000_*.json")}
    rc, _, stderr3 = _run(["reproduce", "--out", str(out), "--tiny", "--model", str(weights)], capsys)
    assert rc == 0, stderr3
    assert "0 frames rendered" in stderr3
    # only the drm trials are driven again (the other methods do not read R), the pictures still show every method
    nav_lines = [line for line in stderr3.splitlines() if line.startswith("[nav] ") and " trial seed " in line]
    assert len(nav_lines) == 3 and all(": drove drm (" in line for line in nav_lines), nav_lines
    changed = {name for name, t in stamps.items() if (nav_cache / name).stat().st_mtime_ns != t}
    assert len(stamps) == 3 * 4 and changed == {f"{lv}_s10000_drm.json" for lv in ("L0", "L1", "L2")}
    import cv2

    picture = cv2.imread(str(out / "nav" / "L2_s10000.png"))
    from glaresim.costmap.output import _SEPARATOR_BGR

    tiles = 4 * 64  # a 64 px row per nav method, 4 time steps of 64 px; the legend in a margin to the right
    assert picture.shape[0] >= tiles and picture.shape[1] > tiles
    assert (picture[:20, tiles] == _SEPARATOR_BGR).all() and not (picture[:20, tiles - 1] == _SEPARATOR_BGR).all()
    model_run = json.loads((out / "results.json").read_text())
    assert model_run["meta"]["reliability"].startswith("DRM-Net weights")
    assert model_run["meta"]["reliability_key"].startswith("drm:")
    assert model_run["L2"]["naive"]["FOR"] == results["L2"]["naive"]["FOR"]  # baselines do not depend on R


def test_reproduce_errors(tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(REPO))
    missing = tmp_path / "none.safetensors"
    rc, _, err = _run(["reproduce", "--out", str(tmp_path / "o"), "--tiny", "--model", str(missing)], capsys)
    assert rc == 2 and "none.safetensors" in err and "DRM weights not found" in err
    with pytest.raises(SystemExit) as exc:  # refused by its argument parser (glaresim.cliargs.size)
        _run(["reproduce", "--out", str(tmp_path / "o"), "--tiny", "--resolution", "64by40"], capsys)
    assert exc.value.code == 2
    assert "argument --resolution: expected a size WxH like 424x240, got '64by40'" in capsys.readouterr().err
    assert sys.modules.get("pipeline") is not None


def test_runtime_figures_are_timed_in_interleaved_rounds() -> None:
    # Table VII's overhead is a ratio of figures timed at different moments; a drift of the machine's speed
    # between them would move it, so each round calls every function once.
    from pipeline.runtime import _interleaved_median_ms

    calls: list[str] = []
    ms = _interleaved_median_ms({"a": lambda: calls.append("a"), "b": lambda: calls.append("b")}, repeats=3)
    assert calls == ["a", "b"] + ["a", "b"] * 3  # one warm-up call each, then the rounds
    assert set(ms) == {"a", "b"} and all(v >= 0.0 for v in ms.values())


def test_reproduce_toy_holds_every_key_issue_43_checks(tmp_path, monkeypatch, capsys):
    """A toy run of the v4 chain (both maps, the glass oracle, the Table IV stage) writes every results.json key
    that issue 43's acceptance reads: success_rate_n, drm-glass rows, by_kind, vs_drm.success_p, tsdf with L0-L2,
    table4 rows per level; the oracle's rows are labelled as the oracle."""
    monkeypatch.syspath_prepend(str(REPO))
    toy = tmp_path / "toy.json"
    toy.write_text(json.dumps({"sequences_per_level": 1, "nav_levels": ["L2"], "nav_time_limit_s": 4.0,
                               "extra_maps": ["tsdf"], "extra_map_nav_methods": ["naive", "drm"]}))
    out = tmp_path / "run"
    rc, _, stderr = _run(["reproduce", "--out", str(out), "--tiny", "--reliability", "oracle", "--glass", "gt",
                          "--config", str(toy)], capsys)
    assert rc == 0, stderr
    results = json.loads((out / "results.json").read_text())
    from glaresim.costmap import PAPER_METHOD
    from pipeline.config import GLASS_METHODS
    from pipeline.scenarios import SCENARIO_KINDS

    glass_method = GLASS_METHODS[0]
    nav_methods = results["meta"]["nav_methods"]
    assert glass_method in nav_methods and nav_methods.index(glass_method) == nav_methods.index(PAPER_METHOD) + 1
    for method in nav_methods:
        row = results["L2"][method]
        assert row["success_rate_n"] == 1, method
        assert set(row["by_kind"]) == set(SCENARIO_KINDS)
        assert row["by_kind"]["box"]["success_rate_n"] == 1  # seed 10000 is a box; the others drove none
        assert all(row["by_kind"][k]["success_rate_n"] == 0 for k in SCENARIO_KINDS if k != "box")
        if method != PAPER_METHOD:
            vs = row["vs_drm"]
            assert 0.0 <= vs["success_p"] <= 1.0 and vs["success_n"] == 1
            assert "stops_per_10m_p" in vs
        else:
            assert "vs_drm" not in row
    for level in ("L0", "L1", "L2"):
        assert results[level][glass_method]["glass_source"] == "gt"
        assert "for_diff" in results[level]["naive"]["vs_drm"] and "for_diff_ci95" in results[level]["naive"]["vs_drm"]
        for method in results["meta"]["methods"]:
            for metric in ("FOR", "FSR", "OR", "OR_other", "OR_glass"):
                assert f"{metric}_ci95" in results["tsdf"][level][method], (level, method, metric)
        for row in ("raw", "evidence"):
            t4 = results["table4"][level][row]
            assert t4["HR_n"] == 1 and 0.0 <= t4["HR"] <= 1.0 and 0.0 <= t4["HR_whole"] <= 1.0
            assert 0.0 < t4["pixels_share"] <= 1.0
    assert set(results["tsdf"]["L2"]) >= {"naive", PAPER_METHOD, glass_method}
    assert results["tsdf"]["L2"][glass_method]["nav_trials"] == 1 and results["tsdf"]["L2"]["naive"]["vs_drm"]
    meta = results["meta"]
    assert meta["maps"] == ["grid", "tsdf"] and meta["table4"]["resolution"] == [64, 40]
    assert meta["frames"]["sequences"] == 3 * 1 * 2 and meta["frames"]["table4"] == 3 * 1 * 2
    # one render of the sequences serves both maps; the Table IV sequences are their own folder
    renders = sorted(p.name[0] for p in (out / "cache" / "renders").iterdir())
    assert renders == ["s", "t"] and not (out / "cache" / "tsdf" / "renders").exists()
    assert len(list((out / "cache" / "tsdf" / "costmap").glob("L*_s10000.json"))) == 3
    readme = (out / "README.md").read_text()
    assert readme.index("significant at 0.05") < readme.index("- command:")  # the README opens with the table
    assert "DRM+RGF+glass (oracle glass)" in readme and "Map backend 'tsdf'" in readme
    assert "the project's ruling" in readme and "cost of this run" in readme
    # the acceptance lines say what a toy run misses (1 trial, not 20) and what it has
    assert meta["acceptance"][0].startswith("every method has success_rate_n >= 20 at every level: NOT met")
    assert meta["acceptance"][1:] == ["drm-glass rows: met (L0, L1, L2)", "by_kind and vs_drm.success_p present: met",
                                      "tsdf holds L0-L2: met"]
    assert "Issue 43's acceptance and targets" in readme
