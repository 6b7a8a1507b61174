"""A wheel that works on its own: built from the sources, installed into a fresh environment outside the
checkout, it runs ``glaresim demo`` with the scene specs and DRM weights it carries.

The fresh environment is a ``venv`` without pip whose only view of the checkout's environment is a ``.pth``
line naming the site-packages of the interpreter running the tests, for the heavy third-party dependencies
(torch, Mitsuba...; installing them again would need the network), plus ``DRJIT_LIBLLVM_PATH`` naming the
libLLVM this environment renders with (it sits in the environment's ``lib/``, which the fresh one lacks).
The ``.pth`` line is a plain path, so the checkout's editable-install hooks in that folder are not run;
``PYTHONPATH`` is cleared and the working directory is a temporary folder, so nothing of the checkout can
be imported or read.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "setup.py", "README.md", "glaresim", "pipeline", "scenes", "models")

pytestmark = pytest.mark.slow


def _run(args: list[str], cwd: Path, env: dict[str, str] | None = None, timeout: float = 900) -> str:
    proc = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{' '.join(args)} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The wheel, built from a copy of the sources (a build in place would leave build/ and egg-info)."""
    src = tmp_path_factory.mktemp("src")
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.ckpt"))
        else:
            shutil.copy2(path, src / name)
    out = tmp_path_factory.mktemp("wheel")
    # No build isolation: setuptools comes from this environment (an isolated build would need the network).
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index", "-w", str(out),
          str(src)], cwd=src)
    (whl,) = out.glob("glaresim-*.whl")
    return whl


def test_wheel_carries_scenes_models_and_every_package(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    scenes = {p.name for p in (ROOT / "scenes").glob("*.yaml")}
    assert scenes and {f"glaresim/_shipped/scenes/{s}" for s in scenes} <= names
    assert {"glaresim/_shipped/models/drm.safetensors", "glaresim/_shipped/models/MODEL_CARD.md"} <= names
    packages = {str(p.parent.relative_to(ROOT)) + "/__init__.py" for pkg in ("glaresim", "pipeline")
                for p in (ROOT / pkg).rglob("__init__.py")}
    assert packages <= names, sorted(packages - names)


def test_installed_wheel_runs_the_demo_outside_the_checkout(wheel: Path, tmp_path: Path) -> None:
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=tmp_path)
    python = venv / "bin" / "python"
    # Install into the bare venv before it can see this environment, so pip finds no glaresim to replace.
    _run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--no-index", str(wheel)],
         cwd=tmp_path)
    site = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                     cwd=tmp_path).strip())
    (site / "_third_party_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    # libLLVM is a third-party native library like torch's: the one this environment renders with.
    from glaresim.render.backend import find_libllvm

    llvm = find_libllvm()
    if llvm.path is not None:
        env["DRJIT_LIBLLVM_PATH"] = str(llvm.path)
    run_dir = tmp_path / "elsewhere"
    run_dir.mkdir()

    where = json.loads(_run([str(python), "-c", (
        "import json, glaresim, glaresim.drm, glaresim.scene as s\n"
        "print(json.dumps([glaresim.__file__, str(s.SCENES_DIR), str(glaresim.drm.default_model_path()),"
        " sorted(s.list_specs())]))")], cwd=run_dir, env=env))
    for path in where[:3]:
        assert Path(path).is_relative_to(site), f"{path} is not from the installed wheel in {site}"
    assert "corridor_L2" in where[3]

    out = tmp_path / "demo"
    _run([str(venv / "bin" / "glaresim"), "demo", "--frames", "1", "--width", "212", "--height", "120",
          "--out", str(out)], cwd=run_dir, env=env)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scene"] == "corridor_L2" and summary["frames"] == 1
    assert "drm" in summary["methods"], summary.get("drm")  # the shipped weights were found and loaded
    assert not any(run_dir.iterdir()), "the demo wrote into its working directory"
