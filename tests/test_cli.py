"""The CLI's shared behaviour: doctor's report and exit status, errors as one line."""

from __future__ import annotations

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
