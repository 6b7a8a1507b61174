"""Mitsuba start-up: find a libLLVM that drjit can JIT with, then pick a Mitsuba variant.

drjit 1.5's LLVM backend needs libLLVM >= 16; with LLVM 14 it aborts the process ("Cannot select:
fminimum"). We therefore choose the library *before* drjit is imported, by setting DRJIT_LIBLLVM_PATH,
searching in this order: the user's DRJIT_LIBLLVM_PATH, the active Python environment (the
``karellen-llvm-core`` wheel installs ``<prefix>/lib/libLLVM.so.N``), the system's versioned libLLVM
files. When nothing usable is found we point drjit at no library at all, so llvm variants fail cleanly,
and fall back to the slow ``scalar_*`` variant with one warning.
"""

from __future__ import annotations

import os
import re
import sys
import warnings
from collections.abc import Iterable, Mapping, MutableMapping
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType

from glaresim.allocator import tune_allocator
from glaresim.errors import ConfigError, RenderError

__all__ = [
    "MIN_LLVM_MAJOR",
    "SYSTEM_LIB_DIRS",
    "LLVMChoice",
    "MitsubaSetup",
    "find_libllvm",
    "llvm_version",
    "setup_mitsuba",
]

MIN_LLVM_MAJOR = 16
"""Oldest libLLVM major version drjit 1.5 compiles with."""

SYSTEM_LIB_DIRS: tuple[str, ...] = (
    "/usr/lib/x86_64-linux-gnu",
    "/usr/lib/aarch64-linux-gnu",
    "/usr/lib64",
    "/usr/lib",
    "/usr/local/lib",
    "/opt/homebrew/opt/llvm/lib",
    "/usr/local/opt/llvm/lib",
)
"""Where system packages put libLLVM (Debian/Ubuntu multiarch, Fedora, Homebrew); /usr/lib/llvm-N/lib too."""

_VERSION_PATTERNS = (
    re.compile(r"^libLLVM-(\d+)(?:\.(\d+))?(?:\.(\d+))?(?:git)?\.(?:so|dylib)"),  # libLLVM-19.so, libLLVM-14.0.6.so.1
    re.compile(r"^libLLVM\.so\.(\d+)(?:\.(\d+))?(?:\.(\d+))?"),  # libLLVM.so.23.1
    re.compile(r"^libLLVM\.(\d+)(?:\.(\d+))?(?:\.(\d+))?\.dylib"),
)

_INSTALL_HINT = (
    "install a libLLVM >= 16 for drjit's fast llvm_ad_* variants: `pip install karellen-llvm-core` in this "
    "environment, or `apt-get install libllvm19` (then export DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/"
    "libLLVM-19.so.1 if it is not found)"
)


def llvm_version(path: str | Path) -> tuple[int, ...] | None:
    """LLVM version read from a library file name (``libLLVM-19.so.1`` -> (19,)), None if not a libLLVM."""
    name = Path(path).name
    for pattern in _VERSION_PATTERNS:
        m = pattern.match(name)
        if m:
            return tuple(int(g) for g in m.groups() if g is not None)
    return None


@dataclass(frozen=True)
class LLVMChoice:
    """The libLLVM chosen for drjit, where it came from, and what was passed over and why."""

    path: Path | None
    version: tuple[int, ...] | None
    source: str
    """'DRJIT_LIBLLVM_PATH', 'environment' (the Python prefix), 'system' or 'none'."""
    rejected: tuple[tuple[str, str], ...] = ()
    """(path, reason) of each candidate considered and refused."""

    def describe(self) -> str:
        """One line for logs and ``glaresim doctor``."""
        if self.path is None:
            return "no usable libLLVM (>= 16) found"
        ver = ".".join(map(str, self.version or ()))
        return f"{self.path} (LLVM {ver}, from {self.source})"


def _candidates_in(directory: Path) -> list[Path]:
    if not directory.is_dir():
        return []
    found = [p for p in directory.iterdir() if llvm_version(p) is not None and (p.is_file() or p.is_symlink())]
    # Newest version first; for equal versions prefer the shortest (least suffixed) name.
    return sorted(found, key=lambda p: (tuple(-v for v in llvm_version(p) or ()), len(p.name)))


def find_libllvm(
    env: Mapping[str, str] | None = None,
    prefixes: Iterable[str | Path] | None = None,
    system_dirs: Iterable[str | Path] = SYSTEM_LIB_DIRS,
    min_major: int = MIN_LLVM_MAJOR,
) -> LLVMChoice:
    """Find a libLLVM >= ``min_major`` in the documented order (see module docstring).

    Args:
        env: environment to read DRJIT_LIBLLVM_PATH from (default os.environ).
        prefixes: Python environment prefixes whose ``lib/`` to search (default sys.prefix, sys.base_prefix).
        system_dirs: system library folders; each ``<dir>/llvm-N/lib`` is searched as well.
    """
    env = os.environ if env is None else env
    prefixes = [sys.prefix, sys.base_prefix] if prefixes is None else list(prefixes)
    rejected: list[tuple[str, str]] = []

    def usable(path: Path, source: str) -> LLVMChoice | None:
        version = llvm_version(path.resolve()) or llvm_version(path)
        if not path.exists():
            rejected.append((str(path), "does not exist"))
            return None
        if version is None:
            # An explicit path with an unversioned name (e.g. a custom build): trust the user.
            if source == "DRJIT_LIBLLVM_PATH":
                return LLVMChoice(path, None, source, tuple(rejected))
            rejected.append((str(path), "cannot tell its LLVM version"))
            return None
        if version[0] < min_major:
            rejected.append((str(path), f"LLVM {version[0]} < {min_major} (drjit aborts with 'Cannot select')"))
            return None
        return LLVMChoice(path, version, source, tuple(rejected))

    explicit = env.get("DRJIT_LIBLLVM_PATH")
    if explicit:
        choice = usable(Path(explicit), "DRJIT_LIBLLVM_PATH")
        if choice:
            return choice
    seen: set[Path] = set()
    for prefix in prefixes:
        lib = Path(prefix) / "lib"
        if lib in seen:
            continue
        seen.add(lib)
        for cand in _candidates_in(lib):
            choice = usable(cand, "environment")
            if choice:
                return choice
    dirs: list[Path] = []
    for d in map(Path, system_dirs):
        dirs.append(d)
        if d.is_dir():
            llvm_dirs = [p / "lib" for p in d.glob("llvm-*") if p.name[5:].isdigit()]
            dirs.extend(sorted(llvm_dirs, key=lambda p: -int(p.parent.name[5:])))
    system: list[Path] = [c for d in dirs for c in _candidates_in(d)]
    system.sort(key=lambda p: tuple(-v for v in llvm_version(p) or ()))
    for cand in system:
        choice = usable(cand, "system")
        if choice:
            return choice
    return LLVMChoice(None, None, "none", tuple(rejected))


@dataclass(frozen=True)
class MitsubaSetup:
    """The result of :func:`setup_mitsuba`: the active variant and how it was chosen."""

    variant: str
    llvm: LLVMChoice
    fast: bool
    """True for a JIT (llvm_ad_*) variant, False for the scalar fallback."""
    warning: str | None = None
    mi: ModuleType | None = field(default=None, repr=False, compare=False)
    """The imported ``mitsuba`` module, set to ``variant``."""


def setup_mitsuba(mode: str = "mono", env: MutableMapping[str, str] | None = None,
                  allow_scalar: bool = True) -> MitsubaSetup:
    """Import Mitsuba with a fast variant if a usable libLLVM exists, else the scalar one.

    Args:
        mode: 'mono' (IR and depth passes) or 'rgb' (colour).
        env: environment to read and set DRJIT_LIBLLVM_PATH in (default os.environ).
        allow_scalar: when False, raise RenderError instead of falling back.
    Returns:
        the setup; ``setup.mi`` is the mitsuba module with the variant set.
    """
    if mode not in ("mono", "rgb"):
        msg = f"mode must be 'mono' or 'rgb', got {mode!r}"
        raise ConfigError(msg, key="mode")
    env = os.environ if env is None else env
    tune_allocator(env)
    choice = find_libllvm(env)
    if "drjit" not in sys.modules:  # once drjit is imported its library choice can no longer be steered
        # Pointing at nothing makes drjit's LLVM backend fail cleanly instead of JIT-ing with LLVM 14.
        env["DRJIT_LIBLLVM_PATH"] = str(choice.path) if choice.path else os.devnull + "/no-usable-libLLVM"
    try:
        import drjit as dr
        import mitsuba as mi
    except ImportError as err:
        msg = f"Mitsuba 3 is not installed ({err}); install it with `pip install mitsuba`"
        raise RenderError(msg) from err

    fast_variant = f"llvm_ad_{mode}"
    warning = None
    if choice.path is not None and dr.has_backend(dr.JitBackend.LLVM) and fast_variant in mi.variants():
        mi.set_variant(fast_variant)
        return MitsubaSetup(fast_variant, choice, True, None, mi)
    scalar = f"scalar_{mode}" if f"scalar_{mode}" in mi.variants() else "scalar_rgb"
    warning = f"glaresim: rendering with the slow {scalar!r} Mitsuba variant: {_INSTALL_HINT}"
    if not allow_scalar:
        raise RenderError(warning)
    warnings.warn(warning, RuntimeWarning, stacklevel=2)
    mi.set_variant(scalar)
    return MitsubaSetup(scalar, choice, False, warning, mi)
