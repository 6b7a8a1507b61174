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
