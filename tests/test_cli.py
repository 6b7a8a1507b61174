"""The CLI's shared behaviour: doctor's report and exit status, errors as one line, --version, the examples of
every --help, the argument parsers (glaresim.cliargs) and the library functions the commands call."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import pytest

import glaresim.doctor as doctor
from glaresim.cli import main


def test_doctor_reports_variant_and_llvm(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["doctor"]) == 0
    rows = {}
    for line in capsys.readouterr().out.splitlines():
        name, _, value = line[3:].partition("  ")
        rows[name.strip()] = value.strip()
    for name in ("python", "mitsuba", "drjit", "torch", "OpenEXR", "cv2", "mitsuba variant", "libLLVM", "cpu threads"):
        assert name in rows, name
    assert rows["mitsuba variant"].startswith(("llvm_ad_mono", "scalar"))


def test_doctor_leaves_mitsuba_usable_for_renders_in_the_same_process() -> None:
    """doctor imports every package to report its version; drjit must not be the first of them, or it loads
    the system's libLLVM (not the one ``setup_mitsuba`` steers it to) and a later render in the process
    aborts. A fresh interpreter without DRJIT_LIBLLVM_PATH: doctor, then a 160x96 wall frame (mostly filled)."""
    import os
    import subprocess
    import sys

    code = (
        "from dataclasses import replace\n"
        "import glaresim\n"
        "from glaresim.cli import main\n"
        "from glaresim.config import SensorConfig\n"
        "from glaresim.render.emulator import EmulatorConfig\n"
        "assert main(['doctor']) == 0\n"
        "cfg = EmulatorConfig(sensor=replace(SensorConfig(), width=160, height=96), render_rgb=False)\n"
        "frame = glaresim.emulate('builtin:wall', None, cfg)\n"
        "print('valid', float((frame.depth_m > 0).mean()))\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "DRJIT_LIBLLVM_PATH"}
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    assert float(result.stdout.split("valid")[-1]) > 0.5


def test_doctor_fails_when_required_package_missing(monkeypatch: pytest.MonkeyPatch,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(doctor, "_PACKAGES", (("no_such_pkg_xyz", "no-such-pkg-xyz", True),))
    assert main(["doctor"]) == 1
    captured = capsys.readouterr()
    assert "missing: pip install no-such-pkg-xyz" in captured.out
    assert "1 required item(s) missing: no_such_pkg_xyz" in captured.err


def test_unknown_command_is_usage_error() -> None:
    with pytest.raises(SystemExit) as exc:
        main(["no-such-command"])
    assert exc.value.code == 2


# -- --version and the examples of every sub-command's --help ----------------------------------------------
def test_version_prints_the_package_version(capsys: pytest.CaptureFixture[str]) -> None:
    import importlib.metadata
    import re

    import glaresim

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    pyproject = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text()  # no tomllib on 3.10
    version = re.search(r'^\[project\]\n(?:.*\n)*?version = "([^"]+)"', pyproject, flags=re.M).group(1)
    assert glaresim.__version__ == version == importlib.metadata.version("glaresim")
    assert capsys.readouterr().out == f"glaresim {version}\n"


def _sub_parsers(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()) -> dict[tuple[str, ...], Any]:
    """{('drm', 'refine'): its parser, ...} over every sub-command, nested ones included."""
    found = {}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                found[(*path, name)] = sub
                found.update(_sub_parsers(sub, (*path, name)))
    return found


# the sub-command names are a contract (scripts and other tools call them): none disappears unnoticed
SUB_COMMANDS = {
    ("doctor",), ("demo",), ("render",), ("dataset",), ("dataset", "verify"), ("dataset", "stats"), ("emulate",),
    ("scene",), ("scene", "list"), ("scene", "show"), ("fuse",), ("train",), ("drm",), ("drm", "export"),
    ("drm", "eval"), ("drm", "refine"), ("drm", "calibrate"), ("drm", "info"), ("drm", "card"), ("drm", "glass-train"),
    ("drm", "glass-eval"), ("reproduce",),
    ("validate",), ("calibrate",),
}


def test_every_sub_command_help_ends_with_examples_that_parse(capsys: pytest.CaptureFixture[str]) -> None:
    """Each sub-command's --help (nested ones like `drm refine` too) has an Example naming it, and every
    example is a command line the parser accepts, reaching that sub-command."""
    import shlex

    from glaresim.cli import build_parser

    subs = _sub_parsers(build_parser())
    assert set(subs) >= SUB_COMMANDS
    for path, sub in subs.items():
        with pytest.raises(SystemExit) as exc:
            main([*path, "--help"])
        assert exc.value.code == 0
        help_text = capsys.readouterr().out
        command = "glaresim " + " ".join(path)
        _, label, examples = help_text.partition("\nExample")
        assert label, f"{command} --help has no Example"
        lines = [line.strip() for line in examples.splitlines()[1:] if line.strip()]
        assert lines, command
        for line in lines:
            assert line == command or line.startswith(command + " "), (command, line)
            words = shlex.split(line)[1:]
            args = build_parser().parse_args(words)
            leaf = subs[tuple(words[:len(path) + 1])] if (*words[:len(path) + 1],) in subs else sub
            assert args.func is leaf.get_default("func") is not None, line


# -- the argument parsers (glaresim.cliargs) ---------------------------------------------------------------
def test_argument_parsers_give_known_values() -> None:
    from glaresim import cliargs

    assert cliargs.size("424x240") == (424, 240) and cliargs.size("212X120").width == 212
    assert str(cliargs.size("212X120")) == "212x120"
    assert cliargs.seed_list("3") == [3] and cliargs.seed_list("0-4") == [0, 1, 2, 3, 4]
    assert cliargs.seed_list("0,4,7") == [0, 4, 7] and cliargs.seed_list("0-2,9") == [0, 1, 2, 9]
    assert cliargs.int_list("5,11,21") == (5, 11, 21) and cliargs.int_list("5,,11,") == (5, 11)
    assert cliargs.float_list("1,0.5,2") == (1.0, 0.5, 2.0)
    assert cliargs.name_list("naive, gating,drm") == ("naive", "gating", "drm")
    assert cliargs.positive_int("3") == 3
    assert cliargs.knob("projector.power=0.5,1,2") == ("projector.power", (0.5, 1.0, 2.0))
    assert cliargs.knob(" ir.read_noise_e =") == ("ir.read_noise_e", ())


@pytest.mark.parametrize(("parser", "text", "message"), [
    ("size", "64", "expected a size WxH like 424x240, got '64'"),
    ("size", "0x240", "expected a size WxH of positive integers, got '0x240'"),
    ("size", "4x2x1", "expected a size WxH like 424x240, got '4x2x1'"),
    ("seed_list", "a-b", "expected seeds like 3, 0-9 or 0,4,7, got 'a-b'"),
    ("int_list", "5,x", "expected comma-separated integers, got '5,x'"),
    ("int_list", ",", "expected at least one integer, got ','"),
    ("float_list", "1,x,1", "expected comma-separated numbers, got '1,x,1'"),
    ("float_list", "", "expected at least one number, got ''"),
    ("name_list", " , ", "expected comma-separated names, got ' , '"),
    ("positive_int", "0", "expected an integer >= 1, got '0'"),
    ("positive_int", "1.5", "expected an integer >= 1, got '1.5'"),
    ("knob", "projector.power", "expected NAME=V1,V2,... like projector.power=0.5,1,2, got 'projector.power'"),
    ("knob", "=1,2", "expected NAME=V1,V2,... like projector.power=0.5,1,2, got '=1,2'"),
    ("knob", "projector.power=a", "expected NAME=V1,V2,... like projector.power=0.5,1,2, got 'projector.power=a'"),
])
def test_argument_parsers_refuse_with_the_form_they_expect(parser: str, text: str, message: str) -> None:
    from glaresim import cliargs

    with pytest.raises(argparse.ArgumentTypeError) as exc:
        getattr(cliargs, parser)(text)
    assert str(exc.value) == message


def test_a_refused_value_is_a_usage_error_naming_the_flag(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["calibrate", "--table-iv", "L2", "--out", "x", "--size", "424"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: glaresim calibrate")
    assert "glaresim calibrate: error: argument --size: expected a size WxH like 424x240, got '424'" in err


def test_choices_spelt_out_in_the_cli_are_the_librarys() -> None:
    from glaresim import cli
    from glaresim.drm.infer import BACKENDS, REFINE_MODES

    assert cli._REFINE_CHOICES == tuple(REFINE_MODES) and cli._BACKEND_CHOICES == BACKENDS
    assert REFINE_MODES["always"] is True and REFINE_MODES["never"] is False


def test_train_without_a_dataset_is_a_config_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train"]) == 2
    assert capsys.readouterr().err == ("glaresim: error: key 'dataset': glaresim train needs a DATASET folder "
                                       "(or --plot LOG)\n")


# -- the library functions the commands call -----------------------------------------------------------------
def test_with_projector_matches_the_lamps_to_the_projector() -> None:
    """`glaresim emulate --projector-mode path`: Mitsuba's projector emitter is in the path tracer, so the lamps
    are path traced too; the config equals the one built field by field."""
    import dataclasses

    from glaresim.render.emulator import EmulatorConfig, ProjectorConfig, with_projector

    base = EmulatorConfig()
    for mode, enabled, ambient in (("analytic", True, "analytic"), ("path", True, "path"), ("path", False, "path")):
        config = with_projector(base, mode, enabled=enabled)
        assert config == dataclasses.replace(base, projector=ProjectorConfig(enabled=enabled, mode=mode),
                                             ambient_mode=ambient)


def test_without_temporal_is_the_paper_network_without_delta_depth() -> None:
    from glaresim.drm.model import DRMConfig, InputNorm
    from glaresim.drm.train import TrainConfig, without_temporal

    config = without_temporal(TrainConfig(epochs=3))
    assert config.model == DRMConfig(norm=InputNorm(temporal=False)) and config.epochs == 3
    assert TrainConfig().model.norm.temporal is True


@pytest.mark.parametrize(("kwargs", "key", "message"), [
    ({"windows_px": (5, 4)}, "windows", "window_px must be an odd number >= 3, got 4"),
    ({"table_bins": 1}, "tables", "table_bins must be 0 (no tables) or 2-256, got 1"),
    ({"table_bins": 4, "table_features": (1,)}, "table_features",
     "table_features must name at least two of the features 0-4, got [1]"),
    ({"target": "hard"}, "target", "target must be 'soft' or 'binary', got 'hard'"),
    ({}, "datasets", "fit_refinement got no valid pixels"),
])
def test_refinement_errors_carry_the_key_of_the_argument(kwargs: dict, key: str, message: str) -> None:
    """`glaresim drm refine` reports the key the library's error carries (it guessed it from the text before)."""
    from glaresim.drm.refine import fit_refinement
    from glaresim.errors import ConfigError

    with pytest.raises(ConfigError) as exc:
        fit_refinement(iter(()), lambda item: item, **{"windows_px": (5, 11, 21), **kwargs})
    assert exc.value.key == key and exc.value.msg == message
    assert isinstance(exc.value, ValueError)  # callers catching ValueError keep working


def test_card_inputs_name_the_file_they_cannot_read(tmp_path: Path) -> None:
    import json

    from glaresim.drm.card import LATENCY_SCHEMA, read_card_inputs
    from glaresim.errors import ConfigError

    report, notes, latency = tmp_path / "eval.json", tmp_path / "notes.md", tmp_path / "latency.json"
    report.write_text('{"all": {}}')
    notes.write_text("## Notes\n")
    latency.write_text(json.dumps({"schema": LATENCY_SCHEMA, "sections": []}))
    inputs = read_card_inputs(report, notes, latency)
    assert inputs == ({"all": {}}, "## Notes\n", {"schema": LATENCY_SCHEMA, "sections": []})
    assert read_card_inputs() == (None, None, None)
    with pytest.raises(ConfigError, match=r"cannot read missing\.md \(") as exc:
        read_card_inputs(notes_path=tmp_path / "missing.md")
    assert exc.value.path == tmp_path / "missing.md"
    latency.write_text('{"schema": "other"}')
    with pytest.raises(ConfigError, match=r"latency\.json is not a benchmarks/bench_drm\.py --json report") as exc:
        read_card_inputs(latency_path=latency)
    assert exc.value.path == latency


def test_eval_report_table_and_json(tmp_path: Path) -> None:
    import json

    from glaresim.drm.evaluate import report_table, write_report

    def scores(v: float) -> dict[str, float]:
        return {"auprc_valid": v, "auprc_all": v / 2, "f1_valid": v / 4}

    level = {"frames": 3, "unreliable_rate_valid": 0.125, "drm": {**scores(0.8), "ece_valid": 0.0123},
             "validity": scores(0.4)}
    report = {"L2": level, "all": level, "_meta": {"scenes": None}}
    header, l2, every = report_table(report)
    assert header.split() == ["level", "frames", "unrel%", "drm", "AUPRCv/AUPRCa/F1v", "validity",
                              "AUPRCv/AUPRCa/F1v", "drm", "ECE"]
    assert l2.split() == ["L2", "3", "12.50", "0.800", "0.400", "0.200", "0.400", "0.200", "0.100", "0.0123"]
    assert every.split()[0] == "all"
    out = write_report(report, tmp_path / "sub" / "eval.json")
    assert out.read_text() == json.dumps(report, indent=2, sort_keys=True) + "\n"


def test_cli_module_parses_and_calls_only() -> None:
    """What issue 44 took out of cli.py stays out: no array or tensor code, no error caught to be reworded
    (drm refine once guessed an error's key from its message), and --help does not import torch."""
    import ast
    import subprocess
    import sys

    import glaresim.cli

    tree = ast.parse(Path(glaresim.cli.__file__).read_text(encoding="utf-8"))
    imported = {alias.name.split(".")[0] for node in ast.walk(tree) if isinstance(node, ast.Import)
                for alias in node.names}
    imported |= {(node.module or "").split(".")[0] for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    assert not imported & {"numpy", "torch", "cv2", "scipy", "mitsuba"}, imported
    caught = {ast.unparse(node.type) for node in ast.walk(tree) if isinstance(node, ast.ExceptHandler)}
    assert caught == {"ImportError", "GlaresimError"}, caught  # the pipeline package's absence; main's one line
    code = "import sys; from glaresim.cli import build_parser; build_parser(); print('torch' in sys.modules)"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.stdout.strip() == "False", result.stderr[-2000:]
