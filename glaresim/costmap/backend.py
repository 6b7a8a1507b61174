"""Map backends and cost layers: the seams ``Fuser`` composes a method's evidence with.

- A map backend (``MapBackend``) integrates (frame, depth, weights) and gives Nav2 costs and the map sets
  on its rolling window. ``LocalCostmap`` (the 2D occupancy grid, 'grid') is the first; ``BACKENDS`` maps
  names to factories ``(config, confirm_frames=, stride=) -> MapBackend``, and a second backend is a class
  plus an entry (``register_backend``).
- A cost layer (``CostLayer``) adds its own marks on the backend's window; the Fuser merges every layer's
  costs into the backend's by max, as Nav2's master grid does with ``updateWithMax`` (a layer's
  NO_INFORMATION, 255, leaves the master cell alone; a master cell with no information takes the layer's).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from glaresim.config import CostmapConfig
from glaresim.costmap.layer import LocalCostmap
from glaresim.costmap.tsdf import TsdfCostmap
from glaresim.errors import ConfigError
from glaresim.frame import Frame
from glaresim.grid import UNKNOWN, GridSpec

__all__ = ["BACKENDS", "CostLayer", "MapBackend", "make_backend", "merge_max", "register_backend"]


@runtime_checkable
class MapBackend(Protocol):
    """What ``Fuser`` and its callers use of a map (``LocalCostmap``'s public surface).

    Attributes:
        spec: the current window (None before the first frame).
        prob: (X, Y) float32 occupancy probability p(g) on ``spec``.
        known: (X, Y) bool cells observed at least once.
        occupied: (X, Y) bool hysteresis state (lethal before inflation).
    """

    spec: GridSpec | None

    @property
    def prob(self) -> np.ndarray: ...

    @property
    def known(self) -> np.ndarray: ...

    @property
    def occupied(self) -> np.ndarray: ...

    def update_frame(self, frame: Frame, reliability: np.ndarray | None = None,
                     depth_m: np.ndarray | None = None) -> object:
        """Integrate one frame: ``depth_m`` (H, W) float32 metres overrides the frame's depth; ``reliability``
        (H, W) float32 weights w in [0, 1] (None = 1), gated at tau_R. Recentres on the camera first."""
        ...

    def costs(self) -> np.ndarray:
        """(X, Y) uint8 Nav2 costs on ``spec`` (254 lethal, 253 inscribed, 255 unknown)."""
        ...

    def recenter(self, centre_xy_m: tuple[float, float]) -> GridSpec:
        """Move the window to the lattice-snapped square around ``centre_xy_m``; returns the new spec."""
        ...

    def step_forgetting(self, timestamp_s: float | None) -> float:
        """lambda for a frame at ``timestamp_s``; records the time."""
        ...


@runtime_checkable
class CostLayer(Protocol):
    """A layer beside the backend: its own marks on the backend's window, merged by max."""

    def update(self, frame: Frame, depth_m: np.ndarray, weights: np.ndarray | None, spec: GridSpec) -> None:
        """Take one frame's evidence (the method's depth and weights) on the backend's window ``spec``."""
        ...

    def costs(self, spec: GridSpec) -> np.ndarray:
        """(X, Y) uint8 costs on ``spec``; 255 = no information (leaves the backend's cell as it is)."""
        ...


BackendFactory = Callable[..., MapBackend]

BACKENDS: dict[str, BackendFactory] = {"grid": LocalCostmap, "tsdf": TsdfCostmap}
"""Map backends by name (``CostmapConfig.backend``): factories ``(config, confirm_frames=, stride=)``; 'tsdf' is
the nvblox-style TSDF (``glaresim.costmap.tsdf``)."""


def register_backend(name: str, factory: BackendFactory, *, replace: bool = False) -> BackendFactory:
    """Add a backend factory to ``BACKENDS``. Raises ConfigError if ``name`` is taken (unless ``replace``)."""
    if name in BACKENDS and not replace and BACKENDS[name] is not factory:
        msg = f"map backend {name!r} is already registered"
        raise ConfigError(msg, key="backend")
    BACKENDS[name] = factory
    return factory


def make_backend(name: str, config: CostmapConfig, confirm_frames: int, stride: int) -> MapBackend:
    """The backend ``name`` for ``config``. Raises ConfigError for an unknown name."""
    factory = BACKENDS.get(name)
    if factory is None:
        msg = f"unknown map backend {name!r}; choose one of {', '.join(BACKENDS)}"
        raise ConfigError(msg, key="backend")
    return factory(config, confirm_frames=confirm_frames, stride=stride)


def merge_max(master: np.ndarray, layer: np.ndarray) -> np.ndarray:
    """Nav2's ``updateWithMax``: (X, Y) uint8 master costs with a layer's merged in (a new array).

    A layer cell of 255 (no information) leaves the master cell; a master cell of 255 takes the layer's;
    elsewhere the larger cost wins.
    """
    if master.shape != layer.shape:
        msg = f"a cost layer must match the map's shape {master.shape}, got {layer.shape}"
        raise ConfigError(msg, key="layers")
    take = (layer != UNKNOWN) & ((master == UNKNOWN) | (layer > master))
    return np.where(take, layer, master).astype(np.uint8)
