"""The sim-to-real report: a real D435 recording's figures beside the emulator's, DRM against heuristics,
and every costmap method on the recording (``glaresim validate``).

What the report holds, per recording (``report.json`` keys in brackets):

- Sensor level [``sensor``]: hole rate, spike rate, RMSE and median |D - D*| / D* of the raw depth, per
  surface type and per reference-depth range bin, computed with ``glaresim.real.stats`` (so through
  ``glaresim.metrics``) against the recording's reference D* (``glaresim.real.with_reference``).
  Surface types (``surface_masks``): 'all'; 'transparent' (ClearGrasp's ``object_mask``, or emulator
  material class 4 glass); 'mirror' (emulator class 3); 'other' (the rest). The emulator's frames of
  comparable scenes [``synthetic``] get the same figures the same way.
- Reliability [``auprc``, ``f1``...]: the POSITIVE class is UNRELIABLE pixels (target 1 - R*_binary,
  paper eq. 2), each method scored by 1 - R; ``auprc[m]`` / ``f1[m]`` count the pixels that have depth
  and a reference (does the method find the wrong depths the sensor did report?), ``auprc_all[m]`` /
  ``f1_all[m]`` every pixel with a reference (holes are positives that any validity test finds). F1 at the
  costmap gate: predicted unreliable when R <= tau_R. Methods: 'drm' (DRM-Net), 'validity' (R = 1 where
  depth is valid) and 'local_variance' (``glaresim.drm.local_depth_variance_reliability``). Average
  precision comes from ``glaresim.drm.evaluate.PRHistogram`` (scores quantised to 1/4096), pooled over
  the recording's frames and, in ``report['overall']``, over all recordings; ``reliability_by_surface``
  repeats the figures inside each surface type (ClearGrasp 'transparent': the corrupted glass pixels).
- Costmap [``costmap``]: every method of ``glaresim.costmap`` on the recording, with FOR / FSR against the
  map the same costmap code builds from the reference depth (``naive`` on frames whose depth is D*).
  Pose convention (``PoseConvention``): recordings with their own poses keep them; otherwise
  ``--camera-height``/``--pitch`` give a robot-mounted pose (world z up from the floor); otherwise the
  dominant plane of the reference depth is taken as the floor (ClearGrasp: the table top, camera ~0.4-0.5 m
  above it pitched ~40 deg down, so the obstacle band [0.1, 2] m catches objects standing on the table)
  when it faces the camera's up direction; when none of these holds the costmap is skipped and the
  report says why. Independent views (ClearGrasp) are separate maps; a short static sequence is looped
  to ``PoseConvention.min_frames`` frames so eq. (1) can reach T_on (1 - 0.85^n >= 0.7 needs n >= 8).
"""

from __future__ import annotations

import dataclasses
import hashlib
import html
import json
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from glaresim.config import CostmapConfig
from glaresim.errors import ConfigError
from glaresim.frame import Frame, Intrinsics
from glaresim.labels import LabelConfig
from glaresim.real.reference import ReferenceConfig, with_reference
from glaresim.real.source import open_recording
from glaresim.real.stats import frame_stats, pool

__all__ = [
    "DEFAULT_SYNTHETIC_SCENES",
    "RANGE_EDGES_M",
    "RELIABILITY_METHODS",
    "SURFACE_TYPES",
    "PoseConvention",
    "ReliabilityAccumulator",
    "SensorAccumulator",
    "SyntheticConfig",
    "ValidateConfig",
    "drm_source",
    "floor_pose",
    "heuristic_reliability",
    "json_ready",
    "load_recording",
    "recording_name",
    "subsample_frame",
    "surface_masks",
    "synthetic_frames",
    "validate_recordings",
]

SURFACE_TYPES = ("all", "transparent", "mirror", "other")
"""Surface types the report compares (see ``surface_masks``)."""

RANGE_EDGES_M = (0.17, 0.5, 1.0, 2.0, 4.0, 10.0)
"""Edges of the reference-depth bins of the error-vs-range figures, metres (Table II range 0.17-10 m)."""

RELIABILITY_METHODS = ("drm", "validity", "local_variance")
"""Reliability methods scored (JSON keys)."""

DEFAULT_SYNTHETIC_SCENES = ("builtin:glass_pane", "builtin:mirror_floor", "builtin:wall_1m")
"""Emulator scenes rendered beside every recording: glass before a wall, a polished floor, a matte wall."""

_GLASS, _MIRROR = 4, 3
"""Material class ids (docs/contracts.md: 3 mirror, 4 glass)."""

_REL_ERROR_EDGES = np.geomspace(1e-4, 10.0, 401)
"""Bins of |D - D*| / D* for pooled medians (1.2 % wide; values below 1e-4 fall in the first bin)."""


# -- surface types and sensor figures -----------------------------------------------------------------------
def surface_masks(frame: Frame) -> dict[str, np.ndarray]:
    """(H, W) bool masks of the surface types present in ``frame`` (empty ones left out).

    Emulated frames (``extras['material_id']``): 'transparent' = glass (class 4), 'mirror' = class 3,
    'other' = every other hit surface. Real frames: ``extras['object_mask']`` (ClearGrasp's transparent
    objects) is 'transparent'; other boolean extras keep their names; 'other' = outside all of them.
    'all' is every pixel.
    """
    h, w = frame.shape
    masks: dict[str, np.ndarray] = {"all": np.ones((h, w), dtype=bool)}
    material = frame.extras.get("material_id")
    if material is not None and material.ndim == 2 and material.dtype.kind in "iu":
        masks["transparent"] = material == _GLASS
        masks["mirror"] = material == _MIRROR
        masks["other"] = (material > 0) & (material != _GLASS) & (material != _MIRROR)
    else:
        union = np.zeros((h, w), dtype=bool)
        for name, value in sorted(frame.extras.items()):
            if value.dtype == np.bool_ and value.ndim == 2:
                masks["transparent" if name == "object_mask" else name] = value
                union |= value
        if union.any():
            masks["other"] = ~union
    return {k: v for k, v in masks.items() if v.any()}


def _range_label(lo: float, hi: float) -> str:
    return f"{lo:g}-{hi:g}"


class SensorAccumulator:
    """Pools sensor figures over frames: per surface type and per (surface type, reference range bin).

    Args:
        range_edges_m: edges of the D* bins, metres.
        config: the label thresholds (HR/SR definitions of ``glaresim.metrics``).
    """

    def __init__(self, range_edges_m: Sequence[float] = RANGE_EDGES_M, config: LabelConfig = LabelConfig()) -> None:
        self.edges = tuple(float(e) for e in range_edges_m)
        self.config = config
        self._stats: dict[str, list] = {}
        self._hist: dict[str, np.ndarray] = {}
        self.frames = 0

    def add(self, frame: Frame) -> None:
        """Count one frame with a reference depth (``depth_gt_m``)."""
        if frame.depth_gt_m is None:
            msg = f"frame {frame.meta.get('frame_index', '?')} has no reference depth; see with_reference"
            raise ValueError(msg)
        ref = frame.depth_gt_m
        sets: dict[str, np.ndarray] = {}
        for surface, mask in surface_masks(frame).items():
            sets[surface] = mask
            for lo, hi in zip(self.edges[:-1], self.edges[1:], strict=True):
                sets[f"{surface}@{_range_label(lo, hi)}"] = mask & (ref >= lo) & (ref < hi)
        stats = frame_stats(dataclasses.replace(frame, extras=sets), self.config)
        valid = (frame.depth_m >= self.config.depth_min_m) & (frame.depth_m <= self.config.depth_max_m)
        rel = np.abs(frame.depth_m.astype(np.float64) - ref) / np.maximum(ref, 1e-9)
        for key, value in stats.masks.items():
            self._stats.setdefault(key, []).append(value)
            compared = sets[key] & valid & (ref > 0)
            counts, _ = np.histogram(np.clip(rel[compared], _REL_ERROR_EDGES[0], _REL_ERROR_EDGES[-1]),
                                     _REL_ERROR_EDGES)
            self._hist[key] = self._hist.get(key, 0) + counts
        self.frames += 1

    def _figures(self, key: str) -> dict[str, float]:
        items = self._stats[key]
        out = pool(items)
        out["compared"] = float(sum(s.compared for s in items))
        out["median_abs_rel_error"] = _hist_median(self._hist[key])
        return out

    def result(self) -> dict[str, Any]:
        """{'frames', 'by_surface': {surface: figures}, 'by_range': {surface: [figures + 'range_m']}}.

        Figures: pixels, hole_rate, spike_rate, rmse_m, reference_coverage (``stats.pool``), compared
        (valid pixels with a reference) and median_abs_rel_error (median |D - D*| / D*, NaN when none).
        """
        by_surface: dict[str, Any] = {}
        by_range: dict[str, list] = {}
        for key in self._stats:
            if "@" in key:
                continue
            by_surface[key] = self._figures(key)
            rows = []
            for lo, hi in zip(self.edges[:-1], self.edges[1:], strict=True):
                row = self._figures(f"{key}@{_range_label(lo, hi)}")
                row["range_m"] = [lo, hi]
                rows.append(row)
            by_range[key] = rows
        return {"frames": self.frames, "by_surface": by_surface, "by_range": by_range}


def _hist_median(counts: np.ndarray | int) -> float:
    counts = np.asarray(counts)
    total = counts.sum() if counts.ndim else 0
    if not total:
        return math.nan
    cum = np.cumsum(counts)
    k = int(np.searchsorted(cum, total / 2.0))
    below = cum[k - 1] if k > 0 else 0
    frac = (total / 2.0 - below) / counts[k] if counts[k] else 0.0
    lo, hi = _REL_ERROR_EDGES[k], _REL_ERROR_EDGES[k + 1]
    return float(lo * (hi / lo) ** frac)  # geometric interpolation inside the log-spaced bin


# -- reliability ------------------------------------------------------------------------------------------
def heuristic_reliability(frame: Frame) -> dict[str, np.ndarray]:
    """The heuristic reliability scores of a labelled frame, (H, W) float32 in [0, 1] each.

    'validity': 1 where the depth is valid (``not labels.hole``), else 0; 'local_variance':
    ``glaresim.drm.local_depth_variance_reliability`` of the valid depth (5x5 window).
    """
    import torch

    from glaresim.drm.evaluate import local_depth_variance_reliability

    if frame.labels is None:
        msg = f"frame {frame.meta.get('frame_index', '?')} has no labels; see with_reference"
        raise ValueError(msg)
    valid = ~frame.labels.hole
    depth = np.where(valid, frame.depth_m, np.float32(0.0)).astype(np.float32)
    with torch.inference_mode():
        lv = local_depth_variance_reliability(torch.from_numpy(depth)[None, None])[0, 0].numpy()
    return {"validity": valid.astype(np.float32), "local_variance": np.ascontiguousarray(lv, dtype=np.float32)}


class ReliabilityAccumulator:
    """AUPRC / F1 of reliability maps against R*, pooled over frames (positive class: UNRELIABLE).

    Args:
        methods: method names (JSON keys).
        tau: the costmap gate tau_R: a pixel is predicted unreliable when R <= tau (Table II: 0.3).
    """

    def __init__(self, methods: Sequence[str] = RELIABILITY_METHODS, tau: float = 0.3) -> None:
        from glaresim.drm.evaluate import PRHistogram

        self.methods = tuple(methods)
        self.tau = float(tau)
        self._hist = {m: {"valid": PRHistogram(), "all": PRHistogram()} for m in self.methods}
        self.frames = 0

    def add(self, frame: Frame, scores: Mapping[str, np.ndarray], mask: np.ndarray | None = None) -> None:
        """Count one labelled frame; ``scores[m]`` is method m's (H, W) R in [0, 1].

        Only pixels with a reference (D* > 0) count (without one there is no target), and only those in
        ``mask`` ((H, W) bool, e.g. a surface type) when one is given.
        """
        if frame.labels is None or frame.depth_gt_m is None:
            msg = f"frame {frame.meta.get('frame_index', '?')} has no labels; see with_reference"
            raise ValueError(msg)
        has_ref = frame.depth_gt_m > 0
        if mask is not None:
            has_ref = has_ref & mask
        unreliable = (frame.labels.reliability_binary < 0.5)[has_ref]  # positives: 1 - R*_binary (eq. 2)
        valid = (~frame.labels.hole)[has_ref]
        for m in self.methods:
            r = np.asarray(scores[m], dtype=np.float64)
            if r.shape != frame.shape:
                msg = f"reliability {m!r} has shape {r.shape}, frame has {frame.shape}"
                raise ValueError(msg)
            r = r[has_ref]
            score = 1.0 - r  # score of "unreliable"
            gated = r <= np.float32(self.tau)
            self._hist[m]["all"].add(score, unreliable, gated)
            self._hist[m]["valid"].add(score[valid], unreliable[valid], gated[valid])
        self.frames += 1

    def result(self) -> dict[str, Any]:
        """{'auprc': {m: AP over valid pixels}, 'auprc_all': {m: AP over all}, 'f1', 'f1_all', base rates...}."""
        first = self._hist[self.methods[0]]
        return {
            "positive_class": "unreliable",
            "frames": self.frames,
            "tau": self.tau,
            "pixels_valid": first["valid"].n,
            "pixels_all": first["all"].n,
            "unreliable_rate": first["valid"].positive_rate,
            "unreliable_rate_all": first["all"].positive_rate,
            "auprc": {m: self._hist[m]["valid"].average_precision() for m in self.methods},
            "auprc_all": {m: self._hist[m]["all"].average_precision() for m in self.methods},
            "f1": {m: self._hist[m]["valid"].f1() for m in self.methods},
            "f1_all": {m: self._hist[m]["all"].f1() for m in self.methods},
        }


# -- poses and costmaps -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class PoseConvention:
    """How recordings without poses of their own get a ``T_world_from_camera`` for the costmap."""

    camera_height_m: float | None = None
    """Camera height above the floor, metres (with ``pitch_down_deg``: a fixed robot-mounted pose)."""
    pitch_down_deg: float | None = None
    """Downward pitch of the optical axis, degrees (with ``camera_height_m``)."""
    plane_inlier_m: float = 0.01
    """Floor-plane fit: a point within this distance of the plane is an inlier, metres."""
    plane_iterations: int = 200
    """Floor-plane fit: RANSAC hypotheses (seeded)."""
    min_inlier_share: float = 0.2
    """Floor-plane fit: the plane must hold at least this share of the valid points."""
    min_up_alignment: float = 0.5
    """Floor-plane fit: the plane normal must have a cosine >= this with the image's up (-y) direction."""
    min_frames: int = 10
    """Short static sequences are looped to this many frames (eq. (1) needs >= 8 to pass T_on 0.7)."""

    def __post_init__(self) -> None:
        if (self.camera_height_m is None) != (self.pitch_down_deg is None):
            msg = "give both camera_height_m and pitch_down_deg, or neither"
            raise ConfigError(msg, key="camera_height_m")
        if self.min_frames < 1 or self.plane_iterations < 1:
            msg = "PoseConvention min_frames and plane_iterations must be >= 1"
            raise ConfigError(msg, key="min_frames")


def floor_pose(depth_m: np.ndarray, intrinsics: Intrinsics, convention: PoseConvention = PoseConvention(),
               seed: int = 0) -> tuple[np.ndarray | None, dict[str, Any]]:
    """T_world_from_camera that puts the dominant plane of ``depth_m`` at z = 0 (world z up, x forward).

    The plane n . p + d = 0 (camera frame, n towards the camera, d = camera height) is fitted by RANSAC
    on every 4th pixel; world z = n, world x = the optical axis projected onto the plane, camera at
    (0, 0, d). The plane is accepted as a floor only when it holds ``min_inlier_share`` of the points and
    n . (0, -1, 0) >= ``min_up_alignment`` (it lies below the image centre, as a floor or table does).

    Returns:
        (pose or None, info): info has 'camera_height_m', 'pitch_down_deg', 'inlier_share', 'up_alignment'
        or 'reason' when no floor was found.
    """
    pts = intrinsics.backproject_image(np.asarray(depth_m, dtype=np.float32))[::4, ::4].reshape(-1, 3)
    pts = pts[pts[:, 2] > 0].astype(np.float64)
    if len(pts) < 3:
        return None, {"reason": "fewer than 3 valid depth points"}
    rng = np.random.default_rng(seed)
    best: tuple[int, np.ndarray, float] | None = None
    for _ in range(convention.plane_iterations):
        s = pts[rng.choice(len(pts), 3, replace=False)]
        n = np.cross(s[1] - s[0], s[2] - s[0])
        norm = np.linalg.norm(n)
        if norm < 1e-12:
            continue
        n = n / norm
        d = -float(n @ s[0])
        count = int(np.count_nonzero(np.abs(pts @ n + d) < convention.plane_inlier_m))
        if best is None or count > best[0]:
            best = (count, n, d)
    if best is None:
        return None, {"reason": "degenerate depth points"}
    count, n, d = best
    inliers = np.abs(pts @ n + d) < convention.plane_inlier_m
    centroid = pts[inliers].mean(axis=0)  # refine: least-squares plane through the inliers
    n = np.linalg.svd(pts[inliers] - centroid, full_matrices=False)[2][2]
    d = -float(n @ centroid)
    if d < 0:  # orient n towards the camera (origin on the +n side)
        n, d = -n, -d
    share = count / len(pts)
    up = float(-n[1])
    info = {"inlier_share": share, "up_alignment": up, "camera_height_m": d}
    if share < convention.min_inlier_share or up < convention.min_up_alignment:
        info["reason"] = (f"dominant plane holds {share:.0%} of the points with up-alignment {up:.2f} "
                          f"(need >= {convention.min_inlier_share:.0%} and >= {convention.min_up_alignment})")
        return None, info
    z_c = np.array([0.0, 0.0, 1.0])
    x_w = z_c - (z_c @ n) * n
    x_w /= np.linalg.norm(x_w)
    y_w = np.cross(n, x_w)
    T = np.eye(4)
    T[:3, :3] = np.stack([x_w, y_w, n])  # rows: world axes in camera coordinates -> R_world_from_camera
    T[:3, 3] = (0.0, 0.0, d)
    info["pitch_down_deg"] = math.degrees(math.asin(float(np.clip(-(z_c @ n), -1.0, 1.0))))
    return T, info


def _has_own_poses(frames: Sequence[Frame]) -> bool:
    return any(not np.allclose(f.T_world_from_camera, np.eye(4)) for f in frames)


def _sequences(frames: Sequence[Frame], format_name: str) -> list[list[Frame]]:
    """Independent views (ClearGrasp) are one map each; other recordings are one sequence."""
    if format_name == "cleargrasp":
        return [[f] for f in frames]
    return [list(frames)]


def _posed_sequence(seq: list[Frame], convention: PoseConvention, seed: int) -> tuple[list[Frame] | None, dict]:
    """The sequence with costmap poses (looped to min_frames when static), or None and the reason."""
    if _has_own_poses(seq):
        return seq, {"pose": "recording"}
    if convention.camera_height_m is not None:
        from glaresim.frame import robot_camera_pose

        T = robot_camera_pose(0.0, 0.0, convention.camera_height_m, convention.pitch_down_deg or 0.0)
        info: dict[str, Any] = {"pose": "option", "camera_height_m": convention.camera_height_m,
                                "pitch_down_deg": convention.pitch_down_deg}
    else:
        first = seq[0]
        depth = first.depth_gt_m if first.depth_gt_m is not None and first.depth_gt_m.any() else first.depth_m
        T, fit = floor_pose(depth, first.intrinsics, convention, seed)
        info = {"pose": "floor-plane fit", **fit}
        if T is None:
            return None, info
    n = max(len(seq), convention.min_frames)
    looped = [dataclasses.replace(seq[k % len(seq)], T_world_from_camera=T, timestamp_s=k / 30.0) for k in range(n)]
    info["frames_used"] = n
    info["looped"] = n > len(seq)
    return looped, info


# -- synthetic frames -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SyntheticConfig:
    """The emulator frames rendered beside the recordings."""

    scenes: tuple[str, ...] = DEFAULT_SYNTHETIC_SCENES
    """Scenes (``glaresim.emulate`` names: 'builtin:<name>', shipped names, spec paths)."""
    frames: int = 2
    """Frames per scene (seeds 0..frames-1 at the scene's first pose)."""
    width: int = 424
    """Emulated width, pixels (half the D435's 848: at 212 px the disparity step alone makes 1 m depth
    errors > 2 %)."""
    height: int = 240
    """Emulated height, pixels."""
    spp: int = 4
    """IR samples per pixel."""


def synthetic_frames(scene: str, config: Any, frames: int, cache_dir: Path | None = None) -> list[Frame]:
    """``frames`` emulated frames of ``scene`` (seeds 0..frames-1), cached as .npz in ``cache_dir``.

    Args:
        config: an ``EmulatorConfig``; the cache key is a hash of the scene, the config and the seed.
    """
    from glaresim.dataset.format import canonical_json
    from glaresim.frame import Labels
    from glaresim.render.emulator import Emulator

    key = hashlib.sha256(canonical_json({"scene": scene, "config": config}).encode()).hexdigest()[:16]
    out: list[Frame] = []
    emulator = None
    for seed in range(frames):
        path = None if cache_dir is None else cache_dir / f"{_safe(scene)}-{key}-{seed}.npz"
        if path is not None and path.is_file():
            with np.load(path) as z:
                intr = Intrinsics(*[float(v) for v in z["intrinsics"][:4]], int(z["intrinsics"][4]),
                                  int(z["intrinsics"][5]))
                labels = Labels(z["hole"], z["spike"], z["reliability_binary"], z["reliability_soft"])
                out.append(Frame(z["depth_m"], intr, z["T"], depth_gt_m=z["depth_gt_m"], labels=labels,
                                 extras={"material_id": z["material_id"]},
                                 meta={"scene": scene, "seed": seed, "source": "glaresim.emulate (cached)"}))
            continue
        if emulator is None:
            emulator = Emulator(scene, config)
        f = emulator.frame(seed=seed, frame_index=seed)
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            i = f.intrinsics
            tmp = path.with_name(path.name + ".tmp.npz")
            np.savez_compressed(tmp, depth_m=f.depth_m, depth_gt_m=f.depth_gt_m, T=f.T_world_from_camera,
                                material_id=f.extras["material_id"], hole=f.labels.hole, spike=f.labels.spike,
                                reliability_binary=f.labels.reliability_binary,
                                reliability_soft=f.labels.reliability_soft,
                                intrinsics=np.array([i.fx_px, i.fy_px, i.cx_px, i.cy_px, i.width, i.height]))
            tmp.replace(path)
        out.append(f)
    return out


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)


# -- recordings -------------------------------------------------------------------------------------------
def recording_name(path: str | Path) -> str:
    """The report's name of a recording: its file or folder name."""
    return Path(path).name


def subsample_frame(frame: Frame, step: int) -> Frame:
    """Every ``step``-th pixel of every image of ``frame`` (pixel (i, j) <- (step i, step j)), intrinsics to match."""
    if step == 1:
        return frame
    i = frame.intrinsics
    h, w = len(range(0, i.height, step)), len(range(0, i.width, step))
    intr = Intrinsics(i.fx_px / step, i.fy_px / step, i.cx_px / step, i.cy_px / step, w, h)

    def sub(a: np.ndarray | None) -> np.ndarray | None:
        return None if a is None else np.ascontiguousarray(a[::step, ::step])

    return dataclasses.replace(
        frame, depth_m=sub(frame.depth_m), intrinsics=intr, rgb=sub(frame.rgb), ir_left=sub(frame.ir_left),
        ir_right=sub(frame.ir_right), depth_gt_m=sub(frame.depth_gt_m), labels=None,
        extras={k: sub(v) for k, v in frame.extras.items()},
    )


def load_recording(path: str | Path, reference: ReferenceConfig = ReferenceConfig(),
                   format: str | None = None, subsample: int = 1) -> tuple[list[Frame], dict[str, Any]]:
    """All frames of a recording with reference depth and labels (``with_reference`` mode 'auto').

    A recording with fewer frames than ``reference.min_observations`` gets min_observations lowered to
    its frame count (reported in the info) so that a temporal reference exists at all.

    Returns:
        (frames, info): info has 'path', 'format', 'frames', 'shape', 'reference' kinds,
        'reference_min_observations'.
    """
    path = Path(path)
    with open_recording(path, format=format) as source:
        fmt = source.format_name if hasattr(source, "format_name") else str(format)
        raw = [subsample_frame(f, subsample) for f in source]
    if not raw:
        from glaresim.errors import ReaderError

        raise ReaderError("The recording has no depth frames.", path=path)
    ref_cfg = reference
    if len(raw) < reference.min_observations:
        ref_cfg = dataclasses.replace(reference, min_observations=len(raw))
    frames = list(with_reference(raw, "auto", ref_cfg))
    info = {
        "path": str(path), "format": fmt, "frames": len(frames), "shape": list(frames[0].shape),
        "reference": sorted({str(f.meta.get("reference")) for f in frames}),
        "reference_min_observations": ref_cfg.min_observations,
        "rgb": all(f.rgb is not None for f in frames),
    }
    return frames, info


# -- the report -------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ValidateConfig:
    """Everything ``validate`` needs besides the recordings and the model."""

    synthetic: SyntheticConfig = field(default_factory=SyntheticConfig)
    """The emulator frames beside the recordings."""
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    """Temporal reference of recordings without their own."""
    labels: LabelConfig = field(default_factory=LabelConfig)
    """Hole/spike thresholds and reliability targets."""
    costmap: CostmapConfig = field(default_factory=CostmapConfig)
    """The shared costmap configuration."""
    pose: PoseConvention = field(default_factory=PoseConvention)
    """Pose convention of recordings without poses."""
    methods: tuple[str, ...] = ("naive", "gating", "median", "temporal", "rs-filters", "drm")
    """Costmap methods to run."""
    tau: float = 0.3
    """Gate tau_R for F1 (Table II)."""
    seed: int = 0
    """Seed of the floor-plane fit."""
    subsample: int = 1
    """Use every n-th pixel of the recordings in u and v (1 = full resolution; 2-4 for a quick look:
    per-pixel rates stay unbiased, the costmap sees fewer points)."""

    def __post_init__(self) -> None:
        if self.subsample < 1:
            msg = f"ValidateConfig.subsample must be >= 1, got {self.subsample}"
            raise ConfigError(msg, key="subsample")


ReliabilitySource = Callable[..., np.ndarray]


class _Memo:
    """A reliability source that computes each (depth image, previous depth image) pair once.

    The costmap loops short static sequences (the same depth arrays again) and the AUPRC pass has already
    scored every frame, so DRM runs once per real frame. Keys are the arrays' identities; the arrays are
    kept alive with the results so an identity is never reused.
    """

    def __init__(self, source: ReliabilitySource) -> None:
        self.source = source
        self._cache: dict[tuple[int, int | None], tuple[np.ndarray, np.ndarray | None, np.ndarray]] = {}

    def __call__(self, frame: Frame, previous: Frame | None = None) -> np.ndarray:
        prev = None if previous is None or previous.depth_m is frame.depth_m else previous.depth_m
        key = (id(frame.depth_m), None if prev is None else id(prev))
        hit = self._cache.get(key)
        if hit is None:
            r = self.source(frame, previous=previous if prev is not None else None)
            hit = (frame.depth_m, prev, np.asarray(r, dtype=np.float32))
            self._cache[key] = hit
        return hit[2]


def _scores(frame: Frame, previous: Frame | None, drm: ReliabilitySource | None) -> dict[str, np.ndarray]:
    scores = heuristic_reliability(frame)
    if drm is not None:
        scores["drm"] = drm(frame, previous=previous)
    return scores


def drm_source(model_path: str | Path | None = None, backend: str = "auto",
               refine: bool | str = "auto") -> tuple[ReliabilitySource, dict]:
    """``glaresim.drm.Reliability`` of a weight file (None = the shipped one) and what to report about it.

    ``refine``: ``Reliability``'s ``refine`` ('auto': the weight file's native refinement,
    ``glaresim.drm.refine``, only on frames of the size it was fitted at; True: always; False: never); the
    report's ``model.refinement`` holds its windows and fit (None: the network's R alone) and
    ``model.refinement_mode`` the mode.

    Raises:
        ModelError: the file is missing (the shipped one too: train it first) or corrupt.
    """
    from glaresim.drm.infer import Reliability

    rel = Reliability(model_path, backend=backend, refine=refine)
    info = {"path": str(rel.info.path) if rel.info else None, "sha256": rel.info.sha256 if rel.info else None,
            "backend": rel.backend, "trained_on": (rel.info.info.get("train_scenes") if rel.info else None),
            "refinement": (None if rel.refinement is None else
                           {"windows_px": list(rel.refinement.windows_px), "fit": dict(rel.refinement.fit)}),
            "refinement_mode": refine}
    return rel, info


def validate_recordings(
    recordings: Sequence[str | Path],
    out_dir: str | Path,
    drm: ReliabilitySource | None,
    config: ValidateConfig = ValidateConfig(),
    *,
    model_info: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Write the sim-to-real report (``index.html``, PNGs, ``report.json``) to ``out_dir``; return the report.

    ``report.json`` is strict JSON: figures without a denominator (NaN in the returned dict) are null.

    Args:
        recordings: files or folders (format detected by ``glaresim.real.detect_format``).
        out_dir: output folder (created; the emulator frames are cached in ``out_dir/synthetic_cache``).
        drm: the DRM reliability source (``glaresim.drm.Reliability``: ``(frame, previous=None) -> R``);
            None scores the heuristics only and runs no 'drm' costmap.
        model_info: what to record about the model (path, sha256).
    Raises:
        ReaderError: a recording cannot be read. ConfigError: bad options.
    """
    from glaresim.render.emulator import EmulatorConfig, with_resolution

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    methods = tuple(m for m in RELIABILITY_METHODS if m != "drm" or drm is not None)
    drm = None if drm is None else _Memo(drm)
    s = config.synthetic
    emu = dataclasses.replace(with_resolution(EmulatorConfig(), s.width, s.height), spp=s.spp, render_rgb=False,
                              labels=config.labels)
    synthetic: dict[str, Any] = {}
    for scene in s.scenes:
        acc = SensorAccumulator(config=config.labels)
        for f in synthetic_frames(scene, emu, s.frames, out / "synthetic_cache"):
            acc.add(f)
        synthetic[scene] = {**acc.result(), "width": s.width, "height": s.height, "spp": s.spp}

    overall = ReliabilityAccumulator(methods, config.tau)
    overall_by_surface: dict[str, ReliabilityAccumulator] = {}
    report_recs: dict[str, Any] = {}
    for path in recordings:
        name = _unique(recording_name(path), report_recs)
        frames, info = load_recording(path, config.reference, subsample=config.subsample)
        info["subsample"] = config.subsample
        sensor = SensorAccumulator(config=config.labels)
        rel = ReliabilityAccumulator(methods, config.tau)
        by_surface: dict[str, ReliabilityAccumulator] = {}
        independent = info["format"] == "cleargrasp"
        previous = None
        for f in frames:
            sensor.add(f)
            scores = _scores(f, None if independent else previous, drm)
            rel.add(f, scores)
            overall.add(f, scores)
            for surface, mask in surface_masks(f).items():
                if surface != "all":
                    for acc in (by_surface.setdefault(surface, ReliabilityAccumulator(methods, config.tau)),
                                overall_by_surface.setdefault(surface, ReliabilityAccumulator(methods, config.tau))):
                        acc.add(f, scores, mask)
            previous = f
        rec: dict[str, Any] = {**info, "sensor": sensor.result(), **rel.result(),
                               "reliability_by_surface": {k: v.result() for k, v in by_surface.items()}}
        rec["costmap"] = _costmaps(frames, info["format"], drm, config, out, name)
        rec["comparison"] = _comparison(rec["sensor"], synthetic)
        report_recs[name] = rec

    report = {
        "schema": "glaresim-validate-v1",
        "definitions": _DEFINITIONS,
        "model": dict(model_info or {}) if drm is not None else None,
        "synthetic": synthetic,
        "recordings": report_recs,
        "overall": {**overall.result(),
                    "reliability_by_surface": {k: v.result() for k, v in overall_by_surface.items()}},
    }
    report["figures"] = _write_figures(report, out)
    (out / "index.html").write_text(_html(report), encoding="utf-8")
    (out / "report.json").write_text(json.dumps(json_ready(report), indent=2, sort_keys=True, allow_nan=False) + "\n")
    return report


def _unique(name: str, taken: Mapping[str, Any]) -> str:
    k, base = 2, name
    while name in taken:
        name = f"{base}-{k}"
        k += 1
    return name


def _comparison(real: Mapping[str, Any], synthetic: Mapping[str, Any]) -> dict[str, Any]:
    """Real vs each synthetic scene on the surface types both have: [HR, SR, median |e|/d] side by side."""
    out: dict[str, Any] = {}
    keys = ("hole_rate", "spike_rate", "median_abs_rel_error")
    for scene, syn in synthetic.items():
        shared = sorted(set(real["by_surface"]) & set(syn["by_surface"]))
        out[scene] = {
            surface: {k: {"real": real["by_surface"][surface][k], "synthetic": syn["by_surface"][surface][k]}
                      for k in keys}
            for surface in shared
        }
    return out


def _costmaps(frames: list[Frame], format_name: str, drm: ReliabilitySource | None, config: ValidateConfig,
              out: Path, name: str) -> dict[str, Any]:
    """Every method's map per sequence, FOR / FSR against the reference-depth map, PNGs in ``out``."""
    import cv2

    from glaresim.costmap import GroundTruthMap, costs_picture, fuse_frames, map_sets

    methods = tuple(m for m in config.methods if m != "drm" or drm is not None)
    result: dict[str, Any] = {"methods": list(methods), "sequences": []}
    for k, seq in enumerate(_sequences(frames, format_name)):
        posed, info = _posed_sequence(seq, config.pose, config.seed)
        entry: dict[str, Any] = {"index": k, "frame_ids": [str(f.meta.get("frame_id", f.meta.get("frame_index")))
                                                           for f in seq], **info}
        if posed is None:
            entry["skipped"] = (f"no meaningful pose: {info.get('reason')}; pass --camera-height and --pitch to "
                                "map this recording")
            result["sequences"].append(entry)
            continue
        # the sensor rows of fuse_frames are not needed here: drop the reference from the frames fused
        ref_frames = [dataclasses.replace(f, depth_m=f.depth_gt_m, depth_gt_m=None, labels=None) for f in posed]
        posed = [dataclasses.replace(f, depth_gt_m=None, labels=None) for f in posed]
        ref = fuse_frames(ref_frames, "naive", config.costmap)
        gt = GroundTruthMap(ref.spec, ref.occupied, ref.known)
        occ_ref, free_ref = gt.sets(ref.spec, config.costmap)
        entry["reference_map"] = {"occupied_cells": int(occ_ref.sum()), "free_cells": int(free_ref.sum()),
                                  "known_cells": int(ref.known.sum())}
        pics = {"reference": costs_picture(ref.costs, 1)}
        rows: dict[str, Any] = {}
        for m in methods:
            res = fuse_frames(posed, m, config.costmap, reliability=drm if m == "drm" else None, gt=gt)
            occ, free = map_sets(res.costs)
            last = res.rows[-1]
            rows[m] = {"for": last["for"], "fsr": last["fsr"], "occupied_cells": int(occ.sum()),
                       "free_cells": int(free.sum()), "unknown_cells": int((res.costs == 255).sum())}
            pics[m] = costs_picture(res.costs, 1)
        entry["methods"] = rows
        png = f"{_safe(name)}-costmap-{k}.png"
        cv2.imwrite(str(out / png), _tile_pictures(pics, ref.spec, config.costmap))
        entry["figure"] = png
        result["sequences"].append(entry)
    result["for"] = {m: _mean([s["methods"][m]["for"] for s in result["sequences"] if "methods" in s])
                     for m in methods}
    result["fsr"] = {m: _mean([s["methods"][m]["fsr"] for s in result["sequences"] if "methods" in s])
                     for m in methods}
    return result


def _mean(values: Iterable[float]) -> float:
    v = [x for x in values if x == x]
    return float(np.mean(v)) if v else math.nan


def _tile_pictures(pics: Mapping[str, np.ndarray], spec: Any, config: CostmapConfig) -> np.ndarray:
    """Crop each method's top view to the reference map's known box (+ margin) and tile them, labelled."""
    import cv2

    first = next(iter(pics.values()))
    grey = np.all(first == 160, axis=-1)
    rows, cols = np.flatnonzero(~grey.all(axis=1)), np.flatnonzero(~grey.all(axis=0))
    margin = 10
    if rows.size:
        r0, r1 = max(rows[0] - margin, 0), min(rows[-1] + margin + 1, first.shape[0])
        c0, c1 = max(cols[0] - margin, 0), min(cols[-1] + margin + 1, first.shape[1])
    else:
        r0, r1, c0, c1 = 0, first.shape[0], 0, first.shape[1]
    scale = max(1, min(4, 240 // max(r1 - r0, c1 - c0, 1)))
    tiles = []
    for label, pic in pics.items():
        crop = np.ascontiguousarray(pic[r0:r1, c0:c1])
        crop = np.repeat(np.repeat(crop, scale, axis=0), scale, axis=1)
        canvas = np.full((crop.shape[0] + 18, max(crop.shape[1], 90), 3), 255, np.uint8)
        canvas[18:, :crop.shape[1]] = crop
        cv2.putText(canvas, label, (2, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
        tiles.append(canvas)
    h = max(t.shape[0] for t in tiles)
    tiles = [np.pad(t, ((0, h - t.shape[0]), (0, 4), (0, 0)), constant_values=255) for t in tiles]
    return np.concatenate(tiles, axis=1)


_DEFINITIONS = {
    "hole_rate": "invalid or out-of-range pixels / pixels (glaresim.metrics.hole_rate, range 0.17-10 m)",
    "spike_rate": "valid pixels with |D - D*| > max(0.02 D*, 0.03 m) / valid pixels with a reference D* > 0",
    "rmse_m": "RMSE of D - D* over valid pixels with a reference, metres",
    "median_abs_rel_error": "median of |D - D*| / D* over valid pixels with a reference (1.2 % bins)",
    "reference": "D*: the recording's own (ClearGrasp: opaque stand-ins) or the temporal multi-frame median",
    "surfaces": "transparent = ClearGrasp object_mask / emulator glass; mirror = emulator mirror class; "
                "other = the rest; all = every pixel",
    "by_range": "figures of the pixels whose reference D* lies in [lo, hi) metres",
    "auprc": "average precision of detecting UNRELIABLE pixels (positive = 1 - R*_binary, paper eq. 2; "
             "score 1 - R) over pixels with depth and a reference D* > 0",
    "auprc_all": "the same over every pixel with a reference (holes are positives)",
    "f1": "F1 of 'unreliable' predicted as R <= tau over pixels with depth and a reference; f1_all: all "
          "pixels with a reference",
    "unreliable_rate": "share of positives: the AUPRC of an uninformative score",
    "reliability_by_surface": "the same reliability figures inside each surface type (e.g. transparent: "
                              "does a method find the corrupted glass pixels?)",
    "methods": "drm = DRM-Net; validity = 1 where depth is valid; local_variance = "
               "glaresim.drm.local_depth_variance_reliability (5x5 relative std)",
    "costmap": "every method on the recording; FOR / FSR (paper eqs. 5-6) against the map the same "
               "costmap code builds from the reference depth D* (method naive): O_gt = its inflated "
               "occupied cells, F_gt = its other known cells; 'pose' says where the camera pose came from",
}


def json_ready(value: Any) -> Any:
    """A strict-JSON copy of report data: numpy -> Python, Paths -> str, NaN/inf -> None (null)."""
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None  # strict JSON: a figure without a denominator is null
    return value


# -- figures and HTML -------------------------------------------------------------------------------------
_STAT_KEYS = ("hole_rate", "spike_rate", "median_abs_rel_error")


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _write_figures(report: Mapping[str, Any], out: Path) -> dict[str, list[str]]:
    """PNG plots of the report's numbers (every plotted number is in report.json); returns file names."""
    plt = _plt()
    figures: dict[str, list[str]] = {}
    synthetic = report["synthetic"]
    for name, rec in report["recordings"].items():
        files: list[str] = []
        stem = _safe(name)
        # surfaces: real vs synthetic, per statistic
        fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
        sources = {"real": rec["sensor"]["by_surface"], **{sc: syn["by_surface"] for sc, syn in synthetic.items()}}
        surfaces = list(rec["sensor"]["by_surface"])
        width = 0.8 / max(len(sources), 1)
        for ax, key in zip(axes, _STAT_KEYS, strict=True):
            for k, (label, by) in enumerate(sources.items()):
                vals = [by[s][key] if s in by else np.nan for s in surfaces]
                ax.bar(np.arange(len(surfaces)) + k * width, vals, width, label=label)
            ax.set_xticks(np.arange(len(surfaces)) + 0.4 - width / 2, surfaces)
            ax.set_title(key)
        axes[0].legend(fontsize=7)
        fig.suptitle(f"{name}: real vs emulator by surface type")
        fig.tight_layout()
        files.append(f"{stem}-surfaces.png")
        fig.savefig(out / files[-1], dpi=80)
        plt.close(fig)
        # error vs range
        fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
        for ax, key in zip(axes, _STAT_KEYS, strict=True):
            for label, src, style in [("real", rec["sensor"], "-o"),
                                      *[(sc, syn, "--x") for sc, syn in synthetic.items()]]:
                for surface, rows in src["by_range"].items():
                    if surface not in surfaces:
                        continue
                    ax.plot(np.arange(len(rows)), [r[key] for r in rows], style, label=f"{label}:{surface}", ms=3)
            bins = rec["sensor"]["by_range"]["all"]
            ax.set_xticks(np.arange(len(bins)), [_range_label(*r["range_m"]) for r in bins], fontsize=7)
            ax.set_xlabel("reference depth D* bin (m)")
            ax.set_title(key)
        axes[0].legend(fontsize=6)
        fig.suptitle(f"{name}: figures vs range")
        fig.tight_layout()
        files.append(f"{stem}-range.png")
        fig.savefig(out / files[-1], dpi=80)
        plt.close(fig)
        files.append(f"{stem}-reliability.png")
        _reliability_plot(plt, rec, f"{name}: detecting unreliable pixels", out / files[-1])
        if any("figure" in s for s in rec["costmap"]["sequences"]):
            files += [s["figure"] for s in rec["costmap"]["sequences"] if "figure" in s]
        figures[name] = files
    _reliability_plot(plt, report["overall"], "all recordings: detecting unreliable pixels",
                      out / "overall-reliability.png")
    figures["overall"] = ["overall-reliability.png"]
    return figures


def _reliability_plot(plt: Any, block: Mapping[str, Any], title: str, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(6, 3.2))
    methods = list(block["auprc"])
    x = np.arange(len(methods))
    ax.bar(x - 0.2, [block["auprc"][m] for m in methods], 0.4, label="AUPRC (pixels with depth)")
    ax.bar(x + 0.2, [block["auprc_all"][m] for m in methods], 0.4, label="AUPRC (all pixels)")
    ax.axhline(block["unreliable_rate"], color="k", ls="--", lw=1, label="base rate (with depth)")
    ax.set_xticks(x, methods)
    ax.set_ylim(0, 1)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "nan" if v != v else f"{v:.4f}"
    return html.escape(str(v))


def _table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{_fmt(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _html(report: Mapping[str, Any]) -> str:
    """A self-contained page (inline CSS, relative image paths, no scripts)."""
    parts = ["<!DOCTYPE html><html><head><meta charset='utf-8'><title>glaresim sim-to-real report</title>",
             "<style>body{font-family:sans-serif;margin:2em;max-width:1300px}table{border-collapse:collapse;"
             "margin:.5em 0}td,th{border:1px solid #aaa;padding:2px 6px;font-size:13px;text-align:right}"
             "img{max-width:100%;display:block;margin:.5em 0}</style></head><body>",
             "<h1>glaresim sim-to-real report</h1>"]
    model = report.get("model")
    parts.append(f"<p>DRM model: {_fmt(model.get('path') if model else 'none (heuristics only)')}"
                 f"{' sha256 ' + _fmt(model.get('sha256', '')) if model else ''}</p>")
    parts.append("<h2>Definitions</h2><ul>" + "".join(
        f"<li><b>{html.escape(k)}</b>: {html.escape(v)}</li>" for k, v in report["definitions"].items()) + "</ul>")
    parts.append("<h2>Emulator scenes</h2>")
    parts.append(_table(["scene", "surface", "pixels", *_STAT_KEYS, "rmse_m"], [
        (sc, surf, int(f["pixels"]), *(f[k] for k in _STAT_KEYS), f["rmse_m"])
        for sc, syn in report["synthetic"].items() for surf, f in syn["by_surface"].items()]))
    rel_header = ["method", "auprc", "auprc_all", "f1", "f1_all"]
    for name, rec in report["recordings"].items():
        parts.append(f"<h2>{html.escape(name)}</h2><p>{_fmt(rec['format'])}, {rec['frames']} frames "
                     f"{rec['shape'][1]}x{rec['shape'][0]}, reference: {_fmt(', '.join(rec['reference']))}</p>")
        parts.append("<h3>Sensor</h3>")
        parts.append(_table(["surface", "pixels", *_STAT_KEYS, "rmse_m", "reference_coverage"], [
            (s, int(f["pixels"]), *(f[k] for k in _STAT_KEYS), f["rmse_m"], f["reference_coverage"])
            for s, f in rec["sensor"]["by_surface"].items()]))
        parts.append("<h3>Reliability (positive class: unreliable)</h3>")
        parts.append(f"<p>base rate: {_fmt(rec['unreliable_rate'])} (pixels with depth), "
                     f"{_fmt(rec['unreliable_rate_all'])} (all pixels with a reference)</p>")
        parts.append(_table(rel_header, [(m, rec["auprc"][m], rec["auprc_all"][m], rec["f1"][m], rec["f1_all"][m])
                                         for m in rec["auprc"]]))
        for surface, block in rec["reliability_by_surface"].items():
            parts.append(f"<p>inside '{html.escape(surface)}': base rate {_fmt(block['unreliable_rate'])} "
                         f"(with depth), {_fmt(block['unreliable_rate_all'])} (all)</p>")
            parts.append(_table(rel_header, [(m, block["auprc"][m], block["auprc_all"][m], block["f1"][m],
                                              block["f1_all"][m]) for m in block["auprc"]]))
        parts.append("<h3>Costmaps</h3>")
        for seq in rec["costmap"]["sequences"]:
            ids = ", ".join(seq["frame_ids"])
            if "skipped" in seq:
                parts.append(f"<p>frames {_fmt(ids)}: skipped: {_fmt(seq['skipped'])}</p>")
                continue
            parts.append(f"<p>frames {_fmt(ids)}: pose {_fmt(seq['pose'])}"
                         f" (camera height {_fmt(seq.get('camera_height_m'))} m, pitch "
                         f"{_fmt(seq.get('pitch_down_deg'))} deg), {seq['frames_used']} frames fused</p>")
            parts.append(_table(["method", "FOR", "FSR", "occupied", "free", "unknown"], [
                (m, r["for"], r["fsr"], r["occupied_cells"], r["free_cells"], r["unknown_cells"])
                for m, r in seq["methods"].items()]))
        for png in report["figures"].get(name, []):
            parts.append(f"<img src='{html.escape(png)}' alt='{html.escape(png)}'>")
    o = report["overall"]
    parts.append("<h2>All recordings pooled</h2>")
    parts.append(f"<p>base rate: {_fmt(o['unreliable_rate'])} (pixels with depth), "
                 f"{_fmt(o['unreliable_rate_all'])} (all)</p>")
    parts.append(_table(rel_header, [(m, o["auprc"][m], o["auprc_all"][m], o["f1"][m], o["f1_all"][m])
                                     for m in o["auprc"]]))
    for png in report["figures"].get("overall", []):
        parts.append(f"<img src='{html.escape(png)}' alt='{html.escape(png)}'>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
