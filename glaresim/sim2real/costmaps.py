"""The costmap section of the sim-to-real report: camera poses of recordings without them (the pose
convention, a floor-plane fit) and every costmap method on a recording against its reference-depth map."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from glaresim.config import CostmapConfig
from glaresim.errors import ConfigError
from glaresim.frame import Frame, Intrinsics
from glaresim.sim2real.inputs import safe_name
from glaresim.sim2real.reliability import ReliabilitySource

if TYPE_CHECKING:
    from glaresim.sim2real.validate import ValidateConfig

__all__ = ["PoseConvention", "floor_pose", "recording_costmaps"]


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


def recording_costmaps(frames: list[Frame], format_name: str, drm: ReliabilitySource | None, config: ValidateConfig,
              out: Path, name: str) -> dict[str, Any]:
    """Every method's map per sequence, FOR / FSR against the reference-depth map, PNGs in ``out``."""
    import cv2

    from glaresim.costmap import GroundTruthMap, costs_picture, fuse_frames, get_method, map_sets

    methods = tuple(m for m in config.methods if drm is not None or not get_method(m).needs_reliability)
    no_glass = [m for m in methods if get_method(m).needs_glass]  # validate has no glass source: skip them
    methods = tuple(m for m in methods if m not in no_glass)
    result: dict[str, Any] = {"methods": list(methods), "map": config.costmap.backend, "sequences": []}
    if no_glass:
        result["skipped_methods"] = {m: "needs a glass source; glaresim validate has none" for m in no_glass}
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
            res = fuse_frames(posed, m, config.costmap, reliability=drm, gt=gt)
            occ, free = map_sets(res.costs)
            last = res.rows[-1]
            rows[m] = {"for": last["for"], "fsr": last["fsr"], "occupied_cells": int(occ.sum()),
                       "free_cells": int(free.sum()), "unknown_cells": int((res.costs == 255).sum())}
            pics[m] = costs_picture(res.costs, 1)
        entry["methods"] = rows
        png = f"{safe_name(name)}-costmap-{k}.png"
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
    """Crop each method's top view to the reference map's known box (+ margin) and tile them, labelled, with the
    costs' legend and a 1 m scale bar in a margin to the right (glaresim.costmap.output.with_legend)."""
    import cv2

    from glaresim.costmap.output import with_legend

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
    return with_legend(np.concatenate(tiles, axis=1), spec.resolution_m, scale)
