"""pytest plugin: glaresim's known frames as fixtures (entry point ``pytest11``: ``glaresim``).

Fixtures (session-scoped factories):

- ``glaresim_cache_dir``: where known frames are cached: ``--glaresim-cache DIR``, else the
  ``glaresim_cache`` ini value, else ``$GLARESIM_CACHE`` / ``~/.cache/glaresim`` (``known_frames``).
- ``glaresim_known_frame``: ``glaresim_known_frame("mirror_floor", wall_distance_m=2.5, width=424)`` ->
  Frame (see glaresim.testing.known_frame), cached in ``glaresim_cache_dir``.
- ``glaresim_known_ground_truth``: ``glaresim_known_ground_truth("mirror_floor")`` -> GroundTruthMap.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

__all__ = [
    "glaresim_cache_dir",
    "glaresim_known_frame",
    "glaresim_known_ground_truth",
    "pytest_addoption",
]


def pytest_addoption(parser: pytest.Parser) -> None:
    """``--glaresim-cache DIR`` and the ``glaresim_cache`` ini key."""
    group = parser.getgroup("glaresim")
    group.addoption("--glaresim-cache", default=None, metavar="DIR",
                    help="cache folder for glaresim known frames (default: $GLARESIM_CACHE or ~/.cache/glaresim)")
    parser.addini("glaresim_cache", "cache folder for glaresim known frames", default="")


@pytest.fixture(scope="session")
def glaresim_cache_dir(request: pytest.FixtureRequest) -> Path:
    """The known-frame cache folder for this session."""
    from glaresim.testing.known import default_cache_dir

    option = request.config.getoption("--glaresim-cache")
    ini = request.config.getini("glaresim_cache")
    if option:
        return Path(option).expanduser()
    if ini:
        return (Path(str(request.config.rootpath)) / str(ini)).expanduser()
    return default_cache_dir()


@pytest.fixture(scope="session")
def glaresim_known_frame(glaresim_cache_dir: Path) -> Callable[..., Any]:
    """Factory: ``(scene, **params) -> Frame`` rendered once per parameter set (see known_frame)."""
    from glaresim.testing.known import known_frame

    return functools.partial(known_frame, cache_dir=glaresim_cache_dir)


@pytest.fixture(scope="session")
def glaresim_known_ground_truth() -> Callable[..., Any]:
    """Factory: ``(scene, **params) -> GroundTruthMap`` at the known frame's pose."""
    from glaresim.testing.known import known_ground_truth

    return known_ground_truth
