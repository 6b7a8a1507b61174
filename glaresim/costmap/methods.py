"""The costmap methods: what turns a frame into (depth, per-pixel weights) before the map integrates it.

A method is a ``DepthMethod`` subclass registered in ``METHODS`` (name -> class), the one list the CLI's
``--method`` choices, ``glaresim validate``, the pipeline's configs and tables, and the docs read. A class
says what it needs (``needs_reliability``, ``needs_rgb``, ``needs_previous``), carries its own frozen
``Params`` dataclass and implements ``prepare(frame, previous) -> (depth_m, weights)``; callers ask it what
it needs instead of testing its name. Adding a method is a class and ``register_method``:

    @register_method
    class Halves(DepthMethod):
        name, label = "halves", "Every weight 0.5"

        def prepare(self, frame, previous):
            return frame.depth_m, np.full(frame.shape, 0.5, np.float32)

The paper's methods, in table order: 'naive', 'gating', 'median', 'temporal', 'rs-filters', 'drm'; then
'drm-glass' (issue 42): DRM+RGF with the glass layer (``glaresim.costmap.glass``), which needs a glass source.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from glaresim.config import CostmapConfig
from glaresim.errors import ConfigError
from glaresim.frame import Frame

__all__ = [
    "METHODS",
    "PAPER_METHOD",
    "BaselineConfig",
    "DRMGlassMethod",
    "DRMMethod",
    "DepthMethod",
    "GatingMethod",
    "GatingParams",
    "GlassParams",
    "MedianMethod",
    "MedianParams",
    "NaiveMethod",
    "NoParams",
    "RealSenseFiltersMethod",
    "ReliabilitySource",
    "TemporalMethod",
    "TemporalParams",
    "get_method",
    "register_method",
    "unregister_method",
]

ReliabilitySource = Callable[..., np.ndarray]
"""A callable Frame -> (H, W) float32 R in [0, 1]; if it takes a ``previous`` keyword it gets the previous
frame too (DRM-Net's |D_t - D_{t-1}| input)."""


@dataclass(frozen=True)
class BaselineConfig:
    """Settings of the heuristic baselines in one place (each method reads its part into its ``Params``)."""

    median_size_px: int = 5
    """Side of the spatial median window, pixels."""
    gating_depth_min_m: float = 0.3
    """Validity gating: shortest trusted depth (the D435's recommended working range starts at ~0.3 m)."""
    gating_depth_max_m: float = 4.0
    """Validity gating: longest trusted depth (D435 depth error grows with z^2; ~2 % at 2 m)."""
    gating_hole_margin_px: int = 2
    """Validity gating: distrust pixels within this many pixels of a hole."""
    temporal_frames: int = 3
    """Temporal rejection: K consecutive frames of evidence before a cell is updated."""


@dataclass(frozen=True)
class NoParams:
    """Parameters of a method that has none (everything comes from the shared CostmapConfig)."""


class DepthMethod:
    """One costmap method, per ``Fuser``: the protocol every entry of ``METHODS`` follows.

    Class attributes (what callers ask instead of testing the name):
        name: the registry key ('naive', 'drm', ...).
        label: the tables' label ('Naive fusion', 'DRM+RGF', ...).
        needs_reliability: ``prepare`` calls a reliability source (a Fuser without one raises ConfigError);
            callers that have none skip the method.
        needs_rgb: the method (its reliability source) reads ``Frame.rgb``; other frames may be rendered
            without the RGB camera.
        needs_previous: ``prepare`` uses the previous frame (None for the first one).
        needs_glass: the method reads a glass source (a callable Frame -> ``glaresim.costmap.glass.GlassEstimate``;
            a Fuser without one raises ConfigError); callers that have none skip the method.
        timing_key: the row key ``prepare``'s time is reported under ('filter_ms', 'reliability_ms'; None =
            not timed, reported as 0).
        Params: the method's own frozen params dataclass.

    Args:
        config: the shared costmap configuration.
        params: an instance of ``Params`` (None = ``Params()``).
        reliability: the reliability source of a method that needs one, else ignored.
        glass: the glass source of a method that needs one, else ignored (keyword; ``Fuser`` passes it only to
            a method that ``needs_glass``, so a subclass without the argument keeps working).
    """

    name: ClassVar[str] = ""
    label: ClassVar[str] = ""
    needs_reliability: ClassVar[bool] = False
    needs_rgb: ClassVar[bool] = False
    needs_previous: ClassVar[bool] = False
    needs_glass: ClassVar[bool] = False
    timing_key: ClassVar[str | None] = "filter_ms"
    Params: ClassVar[type] = NoParams

    def __init__(self, config: CostmapConfig = CostmapConfig(), params: Any = None,
                 reliability: ReliabilitySource | None = None, *, glass: Callable | None = None) -> None:
        params = self.Params() if params is None else params
        if not isinstance(params, self.Params):
            msg = f"method {self.name!r} takes {self.Params.__name__} params, got {type(params).__name__}"
            raise ConfigError(msg, key="params")
        if self.needs_reliability and reliability is None:
            msg = f"method {self.name!r} needs a reliability source (a callable Frame -> (H, W) R in [0, 1])"
            raise ConfigError(msg, key="reliability")
        if self.needs_glass and glass is None:
            msg = (f"method {self.name!r} needs a glass source (a callable Frame -> GlassEstimate: "
                   "glaresim.costmap.glass.glass_from_ground_truth, or glaresim.drm.glass.GlassHead)")
            raise ConfigError(msg, key="glass")
        self.config = config
        self.params = params
        self.reliability = reliability if self.needs_reliability else None
        self.glass = glass if self.needs_glass else None

    @classmethod
    def params_from(cls, baseline: BaselineConfig) -> Any:
        """This method's ``Params`` from the shared ``BaselineConfig`` (default: ``Params()``)."""
        return cls.Params()

    def confirm_frames(self) -> int:
        """K consecutive frames of obstacle evidence before the map updates a cell (1 = at once)."""
        return 1

    def layers(self) -> list:
        """Cost layers the method adds beside the map backend (``glaresim.costmap.backend.CostLayer``)."""
        return []

    def prepare(self, frame: Frame, previous: Frame | None) -> tuple[np.ndarray, np.ndarray | None]:
        """(depth_m (H, W) float32 metres, 0 = invalid; weights (H, W) float32 in [0, 1] or None = 1).

        Weights are the map's w: gated at tau_R, used by ``CostmapConfig.update_rule``.
        """
        raise NotImplementedError


METHODS: dict[str, type[DepthMethod]] = {}
"""Registered methods, name -> class, in table order; ``list(METHODS)`` gives the names."""

PAPER_METHOD = "drm"
"""The paper's method (DRM+RGF): the one the tables' claims compare every other method with."""


def register_method(cls: type[DepthMethod], *, replace: bool = False) -> type[DepthMethod]:
    """Add a ``DepthMethod`` subclass to ``METHODS`` under ``cls.name`` (usable as a class decorator).

    Raises:
        ConfigError: not a DepthMethod subclass, no name or label, or the name is taken (unless ``replace``).
    """
    if not (isinstance(cls, type) and issubclass(cls, DepthMethod)):
        msg = f"a costmap method must be a DepthMethod subclass, got {cls!r}"
        raise ConfigError(msg, key="method")
    if not cls.name or not cls.label:
        msg = f"costmap method class {cls.__name__} needs a non-empty name and label"
        raise ConfigError(msg, key="method")
    if cls.name in METHODS and not replace and METHODS[cls.name] is not cls:
        msg = f"costmap method {cls.name!r} is already registered ({METHODS[cls.name].__name__})"
        raise ConfigError(msg, key="method")
    METHODS[cls.name] = cls
    return cls


def unregister_method(name: str) -> type[DepthMethod]:
    """Remove a method from ``METHODS``; returns its class. Raises ConfigError for an unknown name."""
    cls = get_method(name)
    del METHODS[name]
    return cls


def get_method(name: str) -> type[DepthMethod]:
    """The class registered as ``name``. Raises ConfigError naming the registered ones."""
    try:
        return METHODS[name]
    except (KeyError, TypeError):
        msg = f"unknown method {name!r}; choose one of {', '.join(METHODS)}"
        raise ConfigError(msg, key="method") from None


@register_method
class NaiveMethod(DepthMethod):
    """Naive fusion (paper): every valid point with w = 1."""

    name, label = "naive", "Naive fusion"
    timing_key = None

    def prepare(self, frame: Frame, previous: Frame | None) -> tuple[np.ndarray, np.ndarray | None]:
        return frame.depth_m, None


@dataclass(frozen=True)
class GatingParams:
    """Validity/range gating (``BaselineConfig``'s gating fields)."""

    depth_min_m: float = 0.3
    """Shortest trusted depth, metres."""
    depth_max_m: float = 4.0
    """Longest trusted depth, metres."""
    hole_margin_px: int = 2
    """Distrust pixels within this many pixels of a hole (0 = off)."""


@register_method
class GatingMethod(DepthMethod):
    """Validity/range gating: w = 1 inside a trusted range and away from holes, else 0."""

    name, label = "gating", "Validity/range gating"
    Params = GatingParams

    @classmethod
    def params_from(cls, baseline: BaselineConfig) -> GatingParams:
        return GatingParams(baseline.gating_depth_min_m, baseline.gating_depth_max_m, baseline.gating_hole_margin_px)

    def prepare(self, frame: Frame, previous: Frame | None) -> tuple[np.ndarray, np.ndarray | None]:
        from glaresim.costmap.filters import validity_weights

        p = self.params
        return frame.depth_m, validity_weights(frame.depth_m, p.depth_min_m, p.depth_max_m, p.hole_margin_px)


@dataclass(frozen=True)
class MedianParams:
    """Spatial median filter."""

    size_px: int = 5
    """Side of the median window, pixels (odd)."""


@register_method
class MedianMethod(DepthMethod):
    """Spatial median filter on depth (``filters.median_depth``), then naive."""

    name, label = "median", "Spatial median"
    Params = MedianParams

    @classmethod
    def params_from(cls, baseline: BaselineConfig) -> MedianParams:
        return MedianParams(baseline.median_size_px)

    def prepare(self, frame: Frame, previous: Frame | None) -> tuple[np.ndarray, np.ndarray | None]:
        from glaresim.costmap.filters import median_depth

        return median_depth(frame.depth_m, self.params.size_px), None


@dataclass(frozen=True)
class TemporalParams:
    """Temporal outlier rejection."""

    frames: int = 3
    """K consecutive frames of evidence before a cell enters eq. (1)."""


@register_method
class TemporalMethod(DepthMethod):
    """Temporal outlier rejection: a cell's evidence enters eq. (1) after K consecutive frames, w = 1."""

    name, label = "temporal", "Temporal rejection"
    timing_key = None
    Params = TemporalParams

    @classmethod
    def params_from(cls, baseline: BaselineConfig) -> TemporalParams:
        return TemporalParams(baseline.temporal_frames)

    def confirm_frames(self) -> int:
        return self.params.frames

    def prepare(self, frame: Frame, previous: Frame | None) -> tuple[np.ndarray, np.ndarray | None]:
        return frame.depth_m, None


@register_method
class RealSenseFiltersMethod(DepthMethod):
    """librealsense's spatial + temporal filters with their defaults (pyrealsense2 when it imports, else
    the bit-exact port in ``filters``), in the depth domain, then naive. Keeps the filters' state."""

    name, label = "rs-filters", "librealsense filters"

    def __init__(self, config: CostmapConfig = CostmapConfig(), params: Any = None,
                 reliability: ReliabilitySource | None = None) -> None:
        super().__init__(config, params, reliability)
        self._rs = None

    def prepare(self, frame: Frame, previous: Frame | None) -> tuple[np.ndarray, np.ndarray | None]:
        if self._rs is None:
            from glaresim.costmap.filters import RealSenseFilters

            self._rs = RealSenseFilters(frame.intrinsics)
        return self._rs(frame.depth_m, frame.timestamp_s), None


@register_method
class DRMMethod(DepthMethod):
    """RGF: w = R(u) from a reliability source (as a correct-match probability when
    ``CostmapConfig.match_noise_px`` is set: ``filters.match_reliability``), gate tau_R, K confirmation
    (``CostmapConfig.confirm_frames``)."""

    name, label = "drm", "DRM+RGF"
    needs_reliability = needs_rgb = needs_previous = True
    timing_key = "reliability_ms"

    def __init__(self, config: CostmapConfig = CostmapConfig(), params: Any = None,
                 reliability: ReliabilitySource | None = None, *, glass: Callable | None = None) -> None:
        super().__init__(config, params, reliability, glass=glass)
        self._wants_previous = _accepts_previous(reliability)

    def confirm_frames(self) -> int:
        return self.config.confirm_frames

    def prepare(self, frame: Frame, previous: Frame | None) -> tuple[np.ndarray, np.ndarray | None]:
        source = self.reliability
        rel = source(frame, previous=previous) if self._wants_previous else source(frame)
        rel = np.asarray(rel, dtype=np.float32)
        if rel.shape != frame.shape or not np.all(np.isfinite(rel)) or rel.min() < 0 or rel.max() > 1:
            msg = f"reliability source returned {rel.shape} values outside [0, 1]; expected {frame.shape} in [0, 1]"
            raise ConfigError(msg, key="reliability", frame=frame.meta.get("frame_index"))
        c = self.config
        if c.match_noise_px is not None:
            from glaresim.costmap.filters import match_reliability

            rel = match_reliability(rel, frame.depth_m, frame.intrinsics.fx_px, c.stereo_baseline_m, c.match_noise_px)
        return frame.depth_m, rel


@dataclass(frozen=True)
class GlassParams:
    """The glass layer of 'drm-glass'."""

    tau_glass: float = 0.5
    """A pixel is glass where the source's p_glass >= tau_glass."""


@register_method
class DRMGlassMethod(DRMMethod):
    """DRM+RGF plus the glass layer (issue 42): the camera sees through a pane and its rays would clear the pane's
    cells, so the pixels whose first surface the glass source calls glass (p_glass >= ``tau_glass``) give the
    backend no depth (their rays neither mark nor clear: the cells at and behind the pane keep what they had;
    the cells in front are cleared by the neighbouring non-glass rays), and a ``GlassLayer`` marks the
    estimated glass surface points, merged into the backend's costs by max.

    The glass source is called once per frame, in ``prepare``; the layer reads the same estimate through
    ``estimate`` (the method keeps the last frame's), so layer and method agree and a network runs once.
    """

    name, label = "drm-glass", "DRM+RGF+glass"
    needs_glass = True
    Params = GlassParams

    def __init__(self, config: CostmapConfig = CostmapConfig(), params: Any = None,
                 reliability: ReliabilitySource | None = None, *, glass: Callable | None = None) -> None:
        super().__init__(config, params, reliability, glass=glass)
        from glaresim.costmap.glass import GlassLayer

        self._last: tuple[Frame, Any] | None = None
        self.glass_layer = GlassLayer(self.estimate, config, self.params.tau_glass)

    def estimate(self, frame: Frame) -> Any:
        """The frame's ``GlassEstimate`` (the glass source's, computed once per frame and kept)."""
        if self._last is None or self._last[0] is not frame:
            from glaresim.costmap.glass import checked_estimate

            self._last = (frame, checked_estimate(self.glass, frame))
        return self._last[1]

    def layers(self) -> list:
        return [self.glass_layer]

    def prepare(self, frame: Frame, previous: Frame | None) -> tuple[np.ndarray, np.ndarray | None]:
        depth, rel = super().prepare(frame, previous)
        glass = self.estimate(frame).p_glass >= np.float32(self.params.tau_glass)
        return np.where(glass, np.float32(0.0), depth).astype(np.float32), rel


def _accepts_previous(fn: Callable | None) -> bool:
    if fn is None:
        return False
    try:
        return "previous" in inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False
