"""Frames in, a local costmap out, for every registered method (one shared CostmapConfig).

``Fuser`` composes three parts (STYLE.md, Nav2's layered costmap): a method (``glaresim.costmap.methods``:
the frame -> (depth, weights) step, registered in ``METHODS``), a map backend
(``glaresim.costmap.backend``: integrates them and gives Nav2 costs; 'grid' = ``LocalCostmap``) and the cost
layers the method or the caller adds, merged into the backend's costs by max. Every method shares the
projection, clearing, eq. (1) update, hysteresis and inflation of the backend:

- ``naive``: w = 1 for every valid point (paper: naive fusion).
- ``gating``: validity/range gating: w = 1 inside a trusted range and away from holes, else 0.
- ``median``: spatial median filter on depth, then naive.
- ``temporal``: temporal outlier rejection: a cell's obstacle evidence enters eq. (1) only after K
  consecutive frames with evidence (``BaselineConfig.temporal_frames``), w = 1.
- ``rs-filters``: librealsense's spatial + temporal filters with their defaults, in the depth domain
  (pyrealsense2 when it imports, else the bit-exact port in ``filters``), then naive.
- ``drm``: RGF: w = R(u) from a reliability source (as a correct-match probability when
  ``CostmapConfig.match_noise_px`` is set: ``match_reliability``), gate tau_R, optional K confirmation
  (``CostmapConfig.confirm_frames``).
- ``drm-glass``: ``drm`` plus the glass layer (``glaresim.costmap.glass.GlassLayer``): the pixels a glass source
  calls glass give the backend no depth, and the layer marks their surface points (a glass source is needed).
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from glaresim.config import CostmapConfig
from glaresim.costmap.backend import CostLayer, MapBackend, make_backend, merge_max
from glaresim.costmap.glass import GlassSource
from glaresim.costmap.methods import METHODS, BaselineConfig, DepthMethod, ReliabilitySource, get_method
from glaresim.errors import ConfigError
from glaresim.frame import Frame
from glaresim.grid import LETHAL, GridSpec, GroundTruthMap

__all__ = ["METHODS", "BaselineConfig", "FuseResult", "Fuser", "fuse_frames"]


@dataclass
class FuseResult:
    """What ``fuse_frames`` produced.

    Attributes:
        method: the method name.
        spec: the final window.
        costs: (X, Y) uint8 final Nav2 costs.
        prob, known, occupied: final p(g) float32, observed-ever and hysteresis state, (X, Y).
        rows: one dict per frame: frame index, timestamp, timings in ms; ``for`` / ``fsr`` when ground truth
            was given, and ``or`` (obstacle recall) / ``or_glass`` when it has visible obstacle cells
            (``gt_visible_cells`` / ``gt_visible_glass_cells`` count them, ``lethal_cells`` the map's),
            with ``or_other`` the recall of the visible cells that are not glass where it knows the glass;
            when the frame has a reference depth, ``raw_hr`` / ``raw_sr`` / ``raw_rmse_m`` of the sensor
            depth and ``evidence_hr`` / ``evidence_sr`` / ``evidence_rmse_m`` of the evidence that reached
            the map (the method's filtered depth with gated pixels, w <= tau_R, removed: a gated pixel
            counts as a hole there). Gating cannot fill holes: only the raw figures describe the sensor.
        snapshots: (frame index, spec, costs) every ``snapshot_every`` frames, for pictures of the map over time.
    """

    method: str
    spec: GridSpec
    costs: np.ndarray
    prob: np.ndarray
    known: np.ndarray
    occupied: np.ndarray
    rows: list[dict] = field(default_factory=list)
    snapshots: list[tuple[int, GridSpec, np.ndarray]] = field(default_factory=list)


class Fuser:
    """One method's online costmap: ``step(frame)`` per frame (the online loop of Algorithm 1).

    Args:
        method: a name in ``METHODS``.
        config: the shared costmap configuration.
        reliability: the reliability source (a callable Frame -> (H, W) float32 R in [0, 1]; if it takes a
            ``previous`` keyword it is given the previous frame too), handed to a method that
            ``needs_reliability`` and ignored by the others.
        baseline: settings of the heuristic baselines (each method reads its ``Params`` from it).
        stride: pixel stride of the projection (see ``LocalCostmap``).
        params: the method's own ``Params`` instead of the ones read from ``baseline``.
        backend: a name in ``glaresim.costmap.backend.BACKENDS`` (None = ``config.backend``, 'grid' by default).
        layers: cost layers added after the method's own (``DepthMethod.layers``), merged by max.
        glass: the glass source (a callable Frame -> ``glaresim.costmap.glass.GlassEstimate``), handed to a method
            that ``needs_glass`` ('drm-glass') and ignored by the others.

    Attributes:
        method: the method's name; ``depth_method`` the method object; ``backend`` the map (``map`` is
            the same object); ``layers`` the cost layers.
    """

    def __init__(self, method: str, config: CostmapConfig = CostmapConfig(),
                 reliability: ReliabilitySource | None = None, baseline: BaselineConfig = BaselineConfig(),
                 stride: int = 2, *, params: object | None = None, backend: str | None = None,
                 layers: Sequence[CostLayer] = (), glass: GlassSource | None = None) -> None:
        cls = get_method(method)
        self.method = cls.name
        self.config = config
        params = cls.params_from(baseline) if params is None else params
        # the glass source only to a method that reads one: a method class without the argument keeps working
        extra = {"glass": glass} if cls.needs_glass else {}
        self.depth_method: DepthMethod = cls(config, params, reliability, **extra)
        name = backend if backend is not None else config.backend
        self.backend: MapBackend = make_backend(name, config, self.depth_method.confirm_frames(), stride)
        self.layers: list[CostLayer] = [*self.depth_method.layers(), *layers]
        self._previous: Frame | None = None
        self.last_depth_m: np.ndarray | None = None
        """Depth the last step integrated (after the method's filter)."""
        self.last_weights: np.ndarray | None = None
        """Weights w of the last step (None = 1 everywhere)."""

    @property
    def map(self) -> MapBackend:
        """The map backend (the name callers used before backends had a protocol)."""
        return self.backend

    @property
    def spec(self) -> GridSpec | None:
        """The backend's current window."""
        return self.backend.spec

    def costs(self) -> np.ndarray:
        """(X, Y) uint8 Nav2 costs: the backend's, with every layer's merged in by max (``merge_max``)."""
        costs = self.backend.costs()
        for layer in self.layers:
            costs = merge_max(costs, layer.costs(self.backend.spec))
        return costs

    def evidence_depth_m(self) -> np.ndarray:
        """(H, W) float32: the last step's depth with gated pixels (w <= tau_R) set to 0: what reached the map."""
        if self.last_depth_m is None:
            msg = "no frame integrated yet"
            raise ConfigError(msg, key="frames")
        if self.last_weights is None:
            return self.last_depth_m
        gated = self.last_weights <= np.float32(self.config.tau_r)
        return np.where(gated, np.float32(0.0), self.last_depth_m).astype(np.float32)

    def step(self, frame: Frame) -> dict:
        """Integrate one frame; returns timings in ms (``reliability_ms``, ``filter_ms``, ``update_ms``)."""
        timing = {"reliability_ms": 0.0, "filter_ms": 0.0}
        t0 = time.perf_counter()
        depth, weights = self.depth_method.prepare(frame, self._previous)
        t1 = time.perf_counter()
        key = self.depth_method.timing_key
        if key is not None:
            timing[key] = (t1 - t0) * 1e3
        self.backend.update_frame(frame, reliability=weights, depth_m=depth)
        for layer in self.layers:
            layer.update(frame, depth, weights, self.backend.spec)
        t2 = time.perf_counter()
        self._previous = frame
        self.last_depth_m, self.last_weights = depth, weights
        return {**timing, "update_ms": (t2 - t1) * 1e3}


def _sensor_rows(frame: Frame, evidence_m: np.ndarray) -> dict:
    """HR / SR / RMSE of the raw depth and, separately, of the evidence that reached the map."""
    from glaresim.metrics import hole_rate, rmse_m, spike_rate

    ref = frame.depth_gt_m
    return {
        "raw_hr": hole_rate(frame.depth_m), "raw_sr": spike_rate(frame.depth_m, ref),
        "raw_rmse_m": rmse_m(frame.depth_m, ref),
        "evidence_hr": hole_rate(evidence_m), "evidence_sr": spike_rate(evidence_m, ref),
        "evidence_rmse_m": rmse_m(evidence_m, ref),
    }


def fuse_frames(frames: Iterable[Frame], method: str, config: CostmapConfig = CostmapConfig(),
                reliability: ReliabilitySource | None = None, gt: GroundTruthMap | None = None, *,
                baseline: BaselineConfig = BaselineConfig(), stride: int = 2,
                snapshot_every: int = 0, glass: GlassSource | None = None) -> FuseResult:
    """Run one method over a sequence of frames.

    Args:
        frames: in time order (poses in one world frame).
        method: a name in ``METHODS``.
        reliability: the reliability source of a method that needs one (ignored by the others).
        gt: ground truth; adds per-frame ``for`` / ``fsr`` (paper eqs. (5)-(6), glaresim.metrics) over the
            window's cells that the ground truth covers, and obstacle recall ``or`` / ``or_glass`` of the
            visible obstacle cells in the window (``glaresim.metrics.obstacle_recall``).
        snapshot_every: keep the costs every n frames (0 = only the last).
        glass: the glass source of a method that needs one ('drm-glass'; ignored by the others).
    """
    from glaresim.metrics import false_obstacle_rate, free_space_recall, map_sets, obstacle_recall

    fuser = Fuser(method, config, reliability, baseline, stride, glass=glass)
    rows: list[dict] = []
    snapshots: list[tuple[int, GridSpec, np.ndarray]] = []
    costs = None
    index = -1
    for index, frame in enumerate(frames):
        timing = fuser.step(frame)
        t0 = time.perf_counter()
        costs = fuser.costs()
        timing["costs_ms"] = (time.perf_counter() - t0) * 1e3
        row = {"frame": index, "timestamp_s": frame.timestamp_s, **timing}
        if gt is not None:
            spec = fuser.spec
            _, free_gt = gt.sets(spec, config)
            occ_hat, free_hat = map_sets(costs)
            row["for"] = false_obstacle_rate(occ_hat, free_gt)
            row["fsr"] = free_space_recall(free_hat, free_gt)
            row["gt_free_cells"] = int(free_gt.sum())
            lethal = costs == LETHAL
            row["lethal_cells"] = int(lethal.sum())
            vis, vis_glass = gt.recall_sets(spec)
            if vis is not None:
                row["or"] = obstacle_recall(lethal, vis)
                row["gt_visible_cells"] = int(vis.sum())
            if vis_glass is not None:
                row["or_glass"] = obstacle_recall(lethal, vis_glass)
                row["gt_visible_glass_cells"] = int(vis_glass.sum())
                row["or_other"] = obstacle_recall(lethal, vis & ~vis_glass)  # vis_glass is a subset of vis
        if frame.depth_gt_m is not None:
            row.update(_sensor_rows(frame, fuser.evidence_depth_m()))
        rows.append(row)
        if snapshot_every and index % snapshot_every == 0:
            snapshots.append((index, fuser.spec, costs.copy()))
    if costs is None:
        msg = "fuse_frames got no frames"
        raise ConfigError(msg, key="frames")
    if not snapshots or snapshots[-1][0] != index:
        snapshots.append((index, fuser.spec, costs.copy()))
    m = fuser.backend
    return FuseResult(method, m.spec, costs, m.prob.copy(), m.known.copy(), m.occupied.copy(), rows, snapshots)
