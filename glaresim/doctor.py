"""``glaresim doctor``: what is installed, which Mitsuba variant and libLLVM were chosen."""

from __future__ import annotations

import importlib
import os
import platform
import sys
from dataclasses import dataclass

__all__ = ["Check", "run_checks"]

# (import name, pip name, required)
_PACKAGES: tuple[tuple[str, str, bool], ...] = (
    ("numpy", "numpy", True),
    ("mitsuba", "mitsuba", True),
    ("drjit", "drjit", True),
    ("torch", "torch==2.13.0 (CPU wheel; see constraints.txt)", True),
    ("OpenEXR", "OpenEXR", True),
    ("cv2", "opencv-python-headless", True),
    ("trimesh", "trimesh", True),
    ("numba", "numba", True),
    ("scipy", "scipy", True),
    ("yaml", "PyYAML", True),
    ("onnxruntime", "onnxruntime", True),
    ("rosbags", "rosbags", True),
    ("ray", "ray (optional: glaresim[cluster])", False),
    ("pyrealsense2", "pyrealsense2 (optional: glaresim[rs])", False),
)


@dataclass(frozen=True)
class Check:
    """One line of the doctor's report."""

    name: str
    value: str
    ok: bool
    required: bool = True


def _version(module: object) -> str:
    return str(getattr(module, "__version__", None) or getattr(module, "VERSION", None) or "installed")


def run_checks() -> list[Check]:
    """Collect the report: versions, threads, Mitsuba variant and libLLVM (imports Mitsuba)."""
    # Mitsuba first: drjit picks its libLLVM when first imported, so the version loop below must not be
    # the first import (it would load the system's LLVM 14, and later renders in the process abort)
    mitsuba_checks = _mitsuba_checks()
    checks = [Check("python", f"{platform.python_version()} ({sys.executable})", sys.version_info >= (3, 10))]
    for mod_name, pip_name, required in _PACKAGES:
        try:
            mod = importlib.import_module(mod_name)
        except Exception as err:
            checks.append(Check(mod_name, f"missing: pip install {pip_name} ({type(err).__name__})", False, required))
        else:
            checks.append(Check(mod_name, _version(mod), True, required))
    checks.append(Check("cpu threads", str(os.cpu_count()), True))
    try:
        import torch

        checks.append(Check("torch threads", str(torch.get_num_threads()), True))
    except ImportError:
        pass
    return checks + mitsuba_checks


def _mitsuba_checks() -> list[Check]:
    """The libLLVM and Mitsuba variant lines (``setup_mitsuba``, which steers drjit to a usable libLLVM)."""
    try:
        from glaresim.render.backend import setup_mitsuba

        setup = setup_mitsuba("mono")
    except Exception as err:
        return [Check("mitsuba variant", f"unavailable: {err}", False)]
    return [Check("libLLVM", setup.llvm.describe(), setup.llvm.path is not None, required=False),
            Check("mitsuba variant", setup.variant + ("" if setup.fast else " (slow fallback)"), True)]
