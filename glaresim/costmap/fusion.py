"""Frames in, a local costmap out, for every method the paper compares (one shared CostmapConfig).

Methods (``METHODS``), all with the same projection, clearing, eq. (1) update, hysteresis and inflation:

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
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from glaresim.config import CostmapConfig
from glaresim.costmap.filters import RealSenseFilters, match_reliability, median_depth, validity_weights
from glaresim.costmap.layer import LocalCostmap
from glaresim.errors import ConfigError
from glaresim.frame import Frame
from glaresim.grid import LETHAL, GridSpec, GroundTruthMap

__all__ = ["METHODS", "BaselineConfig", "FuseResult", "Fuser", "fuse_frames"]

METHODS = ("drm", "naive", "gating", "median", "temporal", "rs-filters")

ReliabilitySource = Callable[..., np.ndarray]


@dataclass(frozen=True)
class BaselineConfig:
    """Settings of the heuristic baselines (everything else comes from the shared CostmapConfig)."""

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
        method: one of ``METHODS``.
        config: the shared costmap configuration.
        reliability: for 'drm': a callable Frame -> (H, W) float32 R in [0, 1]; if it takes a ``previous``
            keyword it is given the previous frame too (DRM-Net's |D_t - D_{t-1}| input).
        baseline: settings of the heuristic baselines.
        stride: pixel stride of the projection (see ``LocalCostmap``).
    """

    def __init__(self, method: str, config: CostmapConfig = CostmapConfig(),
                 reliability: ReliabilitySource | None = None, baseline: BaselineConfig = BaselineConfig(),
                 stride: int = 2) -> None:
        if method not in METHODS:
            msg = f"unknown method {method!r}; choose one of {', '.join(METHODS)}"
            raise ConfigError(msg, key="method")
        if method == "drm" and reliability is None:
            msg = "method 'drm' needs a reliability source (a callable Frame -> (H, W) R in [0, 1])"
            raise ConfigError(msg, key="reliability")
        self.method = method
        self.config = config
        self.baseline = baseline
        self.reliability = reliability
        self._wants_previous = reliability is not None and _accepts_previous(reliability)
        confirm = baseline.temporal_frames if method == "temporal" else (
            config.confirm_frames if method == "drm" else 1)
        self.map = LocalCostmap(config, confirm_frames=confirm, stride=stride)
        self._rs: RealSenseFilters | None = None
        self._previous: Frame | None = None
        self.last_depth_m: np.ndarray | None = None
        """Depth the last step integrated (after the method's filter)."""
        self.last_weights: np.ndarray | None = None
        """Weights w of the last step (None = 1 everywhere)."""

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
        t0 = time.perf_counter()
        depth, rel = frame.depth_m, None
        rel_ms = filt_ms = 0.0
        if self.method == "drm":
            source = self.reliability
            rel = (source(frame, previous=self._previous) if self._wants_previous else source(frame))
            rel = np.asarray(rel, dtype=np.float32)
            if rel.shape != frame.shape or not np.all(np.isfinite(rel)) or rel.min() < 0 or rel.max() > 1:
                msg = f"reliability source returned {rel.shape} values outside [0, 1]; expected {frame.shape} in [0, 1]"
                raise ConfigError(msg, key="reliability", frame=frame.meta.get("frame_index"))
            c = self.config
            if c.match_noise_px is not None:
                rel = match_reliability(rel, depth, frame.intrinsics.fx_px, c.stereo_baseline_m, c.match_noise_px)
            rel_ms = (time.perf_counter() - t0) * 1e3
        elif self.method == "median":
            depth = median_depth(depth, self.baseline.median_size_px)
            filt_ms = (time.perf_counter() - t0) * 1e3
        elif self.method == "gating":
            b = self.baseline
            rel = validity_weights(depth, b.gating_depth_min_m, b.gating_depth_max_m, b.gating_hole_margin_px)
            filt_ms = (time.perf_counter() - t0) * 1e3
        elif self.method == "rs-filters":
            if self._rs is None:
                self._rs = RealSenseFilters(frame.intrinsics)
            depth = self._rs(depth, frame.timestamp_s)
            filt_ms = (time.perf_counter() - t0) * 1e3
        t1 = time.perf_counter()
        self.map.update_frame(frame, reliability=rel, depth_m=depth)
        t2 = time.perf_counter()
        self._previous = frame
        self.last_depth_m, self.last_weights = depth, rel
        return {"reliability_ms": rel_ms, "filter_ms": filt_ms, "update_ms": (t2 - t1) * 1e3}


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


def _accepts_previous(fn: Callable) -> bool:
    try:
        return "previous" in inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False


def fuse_frames(frames: Iterable[Frame], method: str, config: CostmapConfig = CostmapConfig(),
                reliability: ReliabilitySource | None = None, gt: GroundTruthMap | None = None, *,
                baseline: BaselineConfig = BaselineConfig(), stride: int = 2,
                snapshot_every: int = 0) -> FuseResult:
    """Run one method over a sequence of frames.

    Args:
        frames: in time order (poses in one world frame).
        method: one of ``METHODS``.
        reliability: the reliability source for 'drm'.
        gt: ground truth; adds per-frame ``for`` / ``fsr`` (paper eqs. (5)-(6), glaresim.metrics) over the
            window's cells that the ground truth covers, and obstacle recall ``or`` / ``or_glass`` of the
            visible obstacle cells in the window (``glaresim.metrics.obstacle_recall``).
        snapshot_every: keep the costs every n frames (0 = only the last).
    """
    from glaresim.metrics import false_obstacle_rate, free_space_recall, map_sets, obstacle_recall

    fuser = Fuser(method, config, reliability, baseline, stride)
    rows: list[dict] = []
    snapshots: list[tuple[int, GridSpec, np.ndarray]] = []
    costs = None
    index = -1
    for index, frame in enumerate(frames):
        timing = fuser.step(frame)
        t0 = time.perf_counter()
        costs = fuser.map.costs()
        timing["costs_ms"] = (time.perf_counter() - t0) * 1e3
        row = {"frame": index, "timestamp_s": frame.timestamp_s, **timing}
        if gt is not None:
            _, free_gt = gt.sets(fuser.map.spec, config)
            occ_hat, free_hat = map_sets(costs)
            row["for"] = false_obstacle_rate(occ_hat, free_gt)
            row["fsr"] = free_space_recall(free_hat, free_gt)
            row["gt_free_cells"] = int(free_gt.sum())
            lethal = costs == LETHAL
            row["lethal_cells"] = int(lethal.sum())
            vis, vis_glass = gt.recall_sets(fuser.map.spec)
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
            snapshots.append((index, fuser.map.spec, costs.copy()))
    if costs is None:
        msg = "fuse_frames got no frames"
        raise ConfigError(msg, key="frames")
    if not snapshots or snapshots[-1][0] != index:
        snapshots.append((index, fuser.map.spec, costs.copy()))
    m = fuser.map
    return FuseResult(method, m.spec, costs, m.prob.copy(), m.known.copy(), m.occupied.copy(), rows, snapshots)
