"""libLLVM discovery order (with fake library folders) and Mitsuba variant selection."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from glaresim.render.backend import find_libllvm, llvm_version, setup_mitsuba


def _lib(folder: Path, name: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / name
    p.write_bytes(b"\x7fELF fake")
    return p


@pytest.mark.parametrize(
    ("name", "version"),
    [
        ("libLLVM-19.so", (19,)),
        ("libLLVM-19.so.1", (19,)),
        ("libLLVM-14.0.6.so.1", (14, 0, 6)),
        ("libLLVM.so.23.1", (23, 1)),
        ("libLLVM.so", None),
        ("libLTO.so.23.1", None),
        ("libLLVM.18.1.dylib", (18, 1)),
    ],
)
def test_version_from_name(name: str, version: tuple | None) -> None:
    assert llvm_version(name) == version


def test_env_var_wins_over_venv_and_system(tmp_path: Path) -> None:
    explicit = _lib(tmp_path / "custom", "libLLVM-17.so")
    _lib(tmp_path / "venv" / "lib", "libLLVM.so.23.1")
    _lib(tmp_path / "sys", "libLLVM-19.so")
    choice = find_libllvm({"DRJIT_LIBLLVM_PATH": str(explicit)}, [tmp_path / "venv"], [tmp_path / "sys"])
    assert (choice.path, choice.source, choice.version) == (explicit, "DRJIT_LIBLLVM_PATH", (17,))


def test_venv_before_system(tmp_path: Path) -> None:
    venv = _lib(tmp_path / "venv" / "lib", "libLLVM.so.20.1")
    _lib(tmp_path / "sys", "libLLVM-23.so")
    choice = find_libllvm({}, [tmp_path / "venv"], [tmp_path / "sys"])
    assert (choice.path, choice.source) == (venv, "environment")


def test_system_newest_usable_and_llvm14_refused(tmp_path: Path) -> None:
    _lib(tmp_path / "sys", "libLLVM-14.so.1")
    _lib(tmp_path / "sys", "libLLVM-15.so")
    v18 = _lib(tmp_path / "sys" / "llvm-18" / "lib", "libLLVM-18.so")
    v16 = _lib(tmp_path / "sys", "libLLVM-16.so.1")
    choice = find_libllvm({}, [tmp_path / "empty-venv"], [tmp_path / "sys"])
    assert (choice.path, choice.source) == (v18, "system")
    assert v16.exists()


def test_only_llvm14_gives_none_with_reasons(tmp_path: Path) -> None:
    old = _lib(tmp_path / "sys", "libLLVM-14.so.1")
    choice = find_libllvm({"DRJIT_LIBLLVM_PATH": str(old)}, [tmp_path / "venv"], [tmp_path / "sys"])
    assert choice.path is None and choice.source == "none"
    reasons = dict(choice.rejected)
    assert "LLVM 14 < 16" in reasons[str(old)]
    assert "no usable libLLVM" in choice.describe()


def test_env_var_to_missing_file_falls_through(tmp_path: Path) -> None:
    venv = _lib(tmp_path / "venv" / "lib", "libLLVM-19.so")
    choice = find_libllvm({"DRJIT_LIBLLVM_PATH": str(tmp_path / "nope.so")}, [tmp_path / "venv"], [])
    assert choice.path == venv
    assert (str(tmp_path / "nope.so"), "does not exist") in choice.rejected


def test_symlinked_unversioned_name_resolves(tmp_path: Path) -> None:
    real = _lib(tmp_path / "venv" / "lib", "libLLVM.so.21.1")
    (tmp_path / "sys").mkdir()
    link = tmp_path / "sys" / "libLLVM.so"
    link.symlink_to(real)
    choice = find_libllvm({"DRJIT_LIBLLVM_PATH": str(link)}, [], [])
    assert choice.path == link and choice.version == (21, 1)


def test_setup_mitsuba_picks_a_variant() -> None:
    setup = setup_mitsuba("mono")
    assert setup.variant in ("llvm_ad_mono", "scalar_rgb", "scalar_mono")
    assert setup.fast == setup.variant.startswith("llvm")
    assert setup.mi.variant() == setup.variant


def test_mitsuba_exact_depth_of_fronto_parallel_wall() -> None:
    """A wall 2.0 m ahead: exact z-depth at the image centre within 1 mm."""
    from glaresim.frame import Intrinsics
    from glaresim.render.gt import cast_ground_truth, shape_ids

    mi = setup_mitsuba("mono").mi
    wall_x_m = 2.0
    scene = mi.load_dict({
        "type": "scene",
        "wall": {
            "type": "rectangle",
            "to_world": mi.ScalarTransform4f().translate([wall_x_m, 0, 1]).rotate([0, 1, 0], -90).scale(4),
        },
    })
    intr = Intrinsics.from_hfov(64, 48, 87.0)
    T = np.eye(4)
    T[:3, :3] = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]
    T[:3, 3] = [0.0, 0.0, 1.0]
    gt = cast_ground_truth(scene, intr, T)
    # cx = 31.5: the four centre pixels straddle the axis; a fronto-parallel wall has one z everywhere.
    assert abs(float(gt.depth_m[24, 32]) - wall_x_m) < 1e-3
    np.testing.assert_allclose(gt.depth_m, wall_x_m, atol=1e-3)
    np.testing.assert_allclose(gt.normals_cam[24, 32], [0, 0, -1], atol=1e-5)
    assert shape_ids(scene) == ["wall"] and (gt.shape_index == 0).all()


def test_only_system_llvm14_falls_back_to_scalar_without_crash(tmp_path: Path) -> None:
    """In a fresh process where discovery sees only LLVM 14, Mitsuba renders with scalar and warns once."""
    import subprocess
    import sys

    script = tmp_path / "only14.py"
    fake = _lib(tmp_path / "sys", "libLLVM-14.so.1")
    script.write_text(
        "import warnings, functools\n"
        "import glaresim.render.backend as b\n"
        f"b.find_libllvm = functools.partial(b.find_libllvm, prefixes=[], system_dirs=[{str(fake.parent)!r}])\n"
        "with warnings.catch_warnings(record=True) as w:\n"
        "    warnings.simplefilter('always')\n"
        "    s = b.setup_mitsuba('mono')\n"
        "import os, drjit as dr\n"
        "assert 'no-usable-libLLVM' in os.environ['DRJIT_LIBLLVM_PATH']\n"
        "assert not dr.has_backend(dr.JitBackend.LLVM)\n"
        "mi = s.mi\n"
        "scene = mi.load_dict({'type': 'scene', 'r': {'type': 'rectangle'}})\n"
        "si = scene.ray_intersect(mi.Ray3f([0, 0, -2], [0, 0, 1]))\n"
        "print(s.variant, s.fast, len(w), round(float(si.t), 4))\n"
        "print(w[0].message)\n"
    )
    env = {k: v for k, v in __import__("os").environ.items() if k != "DRJIT_LIBLLVM_PATH"}
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    first, second = out.stdout.splitlines()[:2]
    assert first == "scalar_rgb False 1 2.0"
    assert "karellen-llvm-core" in second and "libllvm19" in second


_FAULTS_SCRIPT = """
import resource
import numpy as np
from glaresim.allocator import tune_allocator

def faults_of_a_frame_like_pattern():
    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for size in (1 << 19, 5 << 20, 1 << 22, 3 << 20, 1 << 21) * 4:  # float64 arrays of 1.3-40 MB
        a, b = np.ones(size), np.ones(size // 3)
        a.sum(), b.sum()
        del a, b
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0

faults_of_a_frame_like_pattern()
before = faults_of_a_frame_like_pattern()
tuned = tune_allocator({})
faults_of_a_frame_like_pattern()
print(before, tuned, faults_of_a_frame_like_pattern())
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="mallopt tuning is glibc's (Linux) only")
def test_tuned_allocator_reuses_freed_large_blocks_instead_of_faulting_them_in() -> None:
    """Arrays of 1.3-40 MB allocated and freed in turn, twice over, as a frame's buffers are: with glibc's
    defaults each round page-faults thousands of pages in again (6,878 when written: fresh mappings, a
    trimmed heap); after ``tune_allocator`` the freed blocks are reused (0). In a child process, so the
    allocator starts from glibc's defaults."""
    from glaresim.allocator import tune_allocator

    out = subprocess.run([sys.executable, "-c", _FAULTS_SCRIPT], capture_output=True, text=True, check=True)
    before, tuned, after = out.stdout.split()
    assert tuned == "True"
    assert int(before) > 2_000
    assert int(after) < 200
    assert tune_allocator({"GLARESIM_MALLOC_TUNING": "0"}) is False
