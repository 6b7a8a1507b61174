"""Calibration of emulator knobs to a recording's statistics (glaresim.sim2real.calibrate)."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pytest

from glaresim.cli import main
from glaresim.errors import ConfigError
from glaresim.render.emulator import Emulator, EmulatorConfig, ProjectorConfig, with_resolution
from glaresim.render.ir_sensor import IRSensorConfig
from glaresim.sim2real.calibrate import (
    CalibrationConfig,
    Knob,
    apply_knobs,
    calibrate,
    knob_value,
    load_emulator_config,
    save_emulator_config,
    sensor_statistics,
    statistics_distance,
)
from glaresim.stereo import Preset


def test_statistics_distance_known_answer() -> None:
    real = {"all": {"hole_rate": 0.3, "spike_rate": 0.1, "median_abs_rel_error": 0.02},
            "transparent": {"hole_rate": 0.5, "spike_rate": 0.4, "median_abs_rel_error": 0.05},
            "other": {"hole_rate": 0.2, "spike_rate": 0.0, "median_abs_rel_error": 0.01}}
    syn = {"all": {"hole_rate": 0.0, "spike_rate": 0.0, "median_abs_rel_error": 0.0},
           "transparent": {"hole_rate": 0.1, "spike_rate": 0.1, "median_abs_rel_error": float("nan")},
           "other": {"hole_rate": 0.2, "spike_rate": 0.1, "median_abs_rel_error": 0.01},
           "mirror": {"hole_rate": 0.9, "spike_rate": 0.9, "median_abs_rel_error": 0.9}}
    d, used = statistics_distance(real, syn, (1.0, 2.0, 1.0))
    assert used == ["other", "transparent"]  # the specific types both have; 'all' and 'mirror' left out
    assert d == pytest.approx(math.sqrt(0.4**2 + 2 * 0.3**2 + 2 * 0.1**2))  # NaN statistic skipped
    d_all, used_all = statistics_distance(real, syn, surfaces=("all",))
    assert used_all == ["all"] and d_all == pytest.approx(math.sqrt(0.09 + 0.01 + 0.0004))
    with pytest.raises(ConfigError, match="not in both"):
        statistics_distance(real, {"all": syn["all"]}, surfaces=("transparent",))


def test_knobs_apply_and_read() -> None:
    base = EmulatorConfig()
    cfg = apply_knobs(base, {"projector.power": 0.5, "ir.read_noise_e": 9.0, "preset.second_peak_thresh": 150.0,
                             "ambient_ir_radiance": 0.02})
    assert cfg.projector.power == 0.5 and cfg.ir.read_noise_e == 9.0 and cfg.ambient_ir_radiance == 0.02
    assert isinstance(cfg.preset, Preset) and cfg.preset.second_peak_thresh == 150.0
    assert knob_value(cfg, "preset.second_peak_thresh") == 150.0
    assert knob_value(base, "preset.second_peak_thresh") == 325.0  # the default preset's value
    with pytest.raises(ConfigError, match=r"unknown emulator knob 'ir\.nope'"):
        apply_knobs(base, {"ir.nope": 1.0})
    with pytest.raises(ConfigError, match="render_rgb"):
        apply_knobs(base, {"render_rgb": 1.0})  # a flag, not a number
    with pytest.raises(ConfigError, match=r"ir\.gain"):
        apply_knobs(base, {"ir.gain": -1.0})  # the config's own check, reported with the knob


def test_emulator_config_json_round_trip(tmp_path: Path) -> None:
    cfg = dataclasses.replace(
        with_resolution(EmulatorConfig(), 212, 120), spp=4, ambient_ir_radiance=0.01,
        projector=ProjectorConfig(power=0.6), ir=IRSensorConfig(read_noise_e=7.0),
    )
    cfg = apply_knobs(cfg, {"preset.second_peak_thresh": 210.0, "preset.lr_agree_thresh": 12.0})
    written = save_emulator_config(cfg, tmp_path / "fit" / "emulator_config.json")
    assert [p.name for p in written] == ["emulator_config.json", "emulator_config_preset.json"]
    loaded = load_emulator_config(written[0])
    assert loaded.sensor == cfg.sensor and loaded.projector == cfg.projector and loaded.ir == cfg.ir
    assert loaded.labels == cfg.labels and loaded.spp == 4 and loaded.ambient_ir_radiance == 0.01
    assert Path(loaded.preset) == written[1]  # resolved against the config's folder
    em = Emulator("builtin:wall", loaded)  # EmulatorConfig loads it: the preset file is read by the emulator
    assert em.preset.second_peak_thresh == 210.0 and em.preset.lr_agree_thresh == 12.0
    assert em.preset.penalty_k2 == cfg.preset.penalty_k2


def test_emulator_config_json_errors(tmp_path: Path) -> None:
    path = tmp_path / "c.json"
    save_emulator_config(EmulatorConfig(), path)
    data = json.loads(path.read_text())
    data["ir"]["read_noise"] = 3.0
    path.write_text(json.dumps(data))
    with pytest.raises(ConfigError, match=r"c\.json: key 'ir\.read_noise': unknown IRSensorConfig field"):
        load_emulator_config(path)
    data["ir"].pop("read_noise")
    data["ir"]["gain"] = -2.0
    path.write_text(json.dumps(data))
    with pytest.raises(ConfigError, match="gain must be positive"):
        load_emulator_config(path)
    raw = bytearray(path.read_bytes())
    raw[0] = ord("]")  # corrupt one byte
    path.write_bytes(bytes(raw))
    with pytest.raises(ConfigError, match=r"c\.json: emulator config is not valid JSON"):
        load_emulator_config(path)


def test_fit_moves_projector_power_toward_the_truth() -> None:
    """A "real" recording made by the emulator with the projector at half power (other seeds): the fit,
    started at full power, must move the power toward 0.5 and shrink the distance.

    At a fixed exposure: under the D4's mean auto-exposure a wall lit only by the dots is brought to the same
    mean whatever the power, so the power cancels out (1 m wall, 212x120: HR 7.2-7.8 % and SR 1.7-2.0 % for
    powers 0.25-2, within seed noise). At a fixed exposure on the 2 m wall, SR goes 0.32 / 0.27 / 0.24 / 0.23
    for powers 0.25 / 0.5 / 1 / 2 (fainter dots, noisier sub-pixel disparity), the same on two seeds."""
    size, ambient, truth = (212, 120), 0.005, 0.5
    fixed = IRSensorConfig(auto_exposure=False)
    real_cfg = dataclasses.replace(with_resolution(EmulatorConfig(), *size), spp=4, render_rgb=False,
                                   ambient_ir_radiance=ambient, projector=ProjectorConfig(power=truth), ir=fixed)
    em = Emulator("builtin:wall", real_cfg)
    real = sensor_statistics([em.frame(seed=100)])
    config = CalibrationConfig(knobs=(Knob("projector.power", (0.25, 0.5, 2.0)),), frames=1, width=size[0],
                               height=size[1], spp=4, ambient_ir_radiance=ambient, sweeps=1)
    base = dataclasses.replace(EmulatorConfig(ambient_ir_radiance=ambient), ir=fixed)
    result = calibrate(real, "builtin:wall", base, config=config)
    assert result.values_before == {"projector.power": 1.0}
    fitted = result.values_after["projector.power"]
    assert abs(math.log(fitted / truth)) < abs(math.log(1.0 / truth))
    assert result.distance_after < result.distance_before
    assert result.surfaces == ["other"]  # the wall is matte: the 'other' surface type on both sides
    assert result.config.projector.power == fitted and result.config.ambient_ir_radiance == ambient
    assert len(result.evaluations) == 4  # start + the 3 candidates: bounded
    # the distance is recomputed from the reported statistics
    d, _ = statistics_distance(real, result.synthetic_after)
    assert d == pytest.approx(result.distance_after)


def test_calibrate_cli_writes_a_loadable_config(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from test_validate import write_tum

    rec = write_tum(tmp_path / "tum_floor")
    out = tmp_path / "fit"
    code = main(["calibrate", str(rec), "--scene", "builtin:wall_1m", "--out", str(out), "--knob",
                 "ir.read_noise_e=4,40", "--frames", "1", "--size", "106x60", "--sweeps", "1"])
    assert code == 0, capsys.readouterr().err
    summary = json.loads((out / "calibration.json").read_text(), parse_constant=lambda c: pytest.fail(c))
    assert summary["distance_after"] <= summary["distance_before"]
    assert set(summary["values_after"]) == {"ir.read_noise_e"}
    assert summary["surfaces"] == ["all"]  # the TUM recording has no surface masks
    loaded = load_emulator_config(out / summary["config_file"])
    assert loaded.ir.read_noise_e == summary["values_after"]["ir.read_noise_e"]
    assert "distance on all" in capsys.readouterr().out


def test_table_iv_rows_are_the_papers() -> None:
    from glaresim.sim2real.calibrate import PAPER_TABLE_IV, table_iv_statistics

    assert PAPER_TABLE_IV["L0"] == {"hole_rate": 0.012, "spike_rate": 0.005}
    assert PAPER_TABLE_IV["L2"] == {"hole_rate": 0.452, "spike_rate": 0.276}
    stats = table_iv_statistics("L1")["all"]
    assert stats["hole_rate"] == 0.185 and stats["spike_rate"] == 0.094
    assert math.isnan(stats["median_abs_rel_error"])  # not in Table IV: left out of the distance
    with pytest.raises(ConfigError, match="Table IV has glare levels L0, L1, L2, got 'L3'"):
        table_iv_statistics("L3")


def test_calibrate_table_iv_writes_the_report(tmp_path: Path) -> None:
    from glaresim.sim2real.calibrate import calibrate_table_iv

    config = CalibrationConfig(knobs=(Knob("projector.power", (0.5,)),), frames=1, width=64, height=40, sweeps=1)
    result, written = calibrate_table_iv("L0", tmp_path, config, scene="builtin:wall_1m")
    report = json.loads((tmp_path / "calibration.json").read_text())
    assert report["table_iv"] == "L0" and report["scene"] == "builtin:wall_1m"
    assert report["real"]["all"]["hole_rate"] == 0.012
    assert result.distance_after <= result.distance_before
    assert {p.name for p in written} >= {"calibration.json", "emulator_config.json"}


def test_calibrate_cli_needs_recordings_or_table_iv(tmp_path: Path, capsys) -> None:
    assert main(["calibrate", "--out", str(tmp_path)]) == 2
    assert "needs either RECORDING paths or --table-iv LEVEL" in capsys.readouterr().err
    assert main(["calibrate", str(tmp_path), "--out", str(tmp_path)]) == 2
    assert "with recordings needs --scene" in capsys.readouterr().err
