"""Exact ground-truth pass: one ray per pixel centre through Mitsuba's ray tracer.

Gives z-depth (not ray distance), camera-frame normals and the index of the shape hit, with no sampling
noise. The scene is in the world frame (x forward, y left, z up); rays leave the camera's optical frame
(x right, y down, z forward) through ``T_world_from_camera``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from glaresim.frame import Intrinsics, check_pose

__all__ = ["GroundTruth", "cast_ground_truth", "material_ids", "shape_ids"]


@dataclass(frozen=True)
class GroundTruth:
    """Exact per-pixel geometry of a view.

    Attributes:
        depth_m: (H, W) float32 z-depth in metres, 0 where the ray hits nothing.
        normals_cam: (H, W, 3) float32 unit normals in the optical frame facing the camera, 0 on a miss.
        shape_index: (H, W) int32 index into ``mi_scene.shapes()``, -1 on a miss.
    """

    depth_m: np.ndarray
    normals_cam: np.ndarray
    shape_index: np.ndarray


def shape_ids(mi_scene: Any) -> list[str]:
    """Ids of the scene's shapes in ``shape_index`` order."""
    return [s.id() for s in mi_scene.shapes()]


def material_ids(shape_index: np.ndarray, ids: list[str], material_classes: Mapping[str, int]) -> np.ndarray:
    """(H, W) int32 material class of each pixel (``glaresim.frame.MATERIAL_CLASSES``) from the exact pass's
    ``shape_index`` (-1 = miss: class 0) and the shapes' ``ids``; a shape missing from ``material_classes`` is
    matte (1)."""
    lut = np.array([material_classes.get(i, 1) for i in ids] + [0], dtype=np.int32)
    return lut[shape_index]  # shape_index -1 (miss) picks the trailing 0


def cast_ground_truth(mi_scene: Any, intrinsics: Intrinsics, T_world_from_camera: np.ndarray) -> GroundTruth:
    """Trace one ray through each pixel centre of ``intrinsics`` from the pose.

    Args:
        mi_scene: a loaded ``mitsuba.Scene`` (any variant; vectorised variants are much faster).
        T_world_from_camera: (4, 4) pose of the optical frame.
    """
    import drjit as dr
    import mitsuba as mi

    T = check_pose(T_world_from_camera)
    rays_cam = intrinsics.ray_directions().reshape(-1, 3).astype(np.float64)  # z = 1
    norm = np.linalg.norm(rays_cam, axis=1)
    dirs_world = (rays_cam / norm[:, None]) @ T[:3, :3].T
    origin = T[:3, 3]
    n = dirs_world.shape[0]
    h, w = intrinsics.shape

    if mi.variant().startswith("scalar"):
        t = np.full(n, np.inf)
        nrm = np.zeros((n, 3))
        idx = np.full(n, -1, dtype=np.int32)
        shapes = list(mi_scene.shapes())
        for k in range(n):
            si = mi_scene.ray_intersect(mi.Ray3f(mi.Point3f(*origin), mi.Vector3f(*dirs_world[k])))
            if si.is_valid():
                t[k] = si.t
                nrm[k] = np.array(si.n)
                idx[k] = next((i for i, s in enumerate(shapes) if s == si.shape), -1)
    else:
        o = mi.Point3f(*[np.full(n, v, dtype=np.float32) for v in origin])
        d = mi.Vector3f(*[dirs_world[:, c].astype(np.float32) for c in range(3)])
        si = mi_scene.ray_intersect(mi.Ray3f(o, d))
        valid_dr, ptr_dr = si.is_valid(), dr.reinterpret_array(mi.UInt32, si.shape)
        dr.eval(si.t, si.n, valid_dr, ptr_dr)  # one kernel launch for every output
        valid = np.array(valid_dr, dtype=bool)
        t = np.where(valid, np.array(si.t, dtype=np.float64), np.inf)
        nrm = np.array(si.n, dtype=np.float64).reshape(3, -1).T  # drjit gives (3, n)
        ptr = np.array(ptr_dr)
        shapes = mi_scene.shapes()
        lut = {int(np.array(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(s)))[0]): i for i, s in enumerate(shapes)}
        idx = _map_ids(ptr, lut)
        idx[~valid] = -1

    hit = np.isfinite(t)
    depth = np.where(hit, t / norm, 0.0)  # ray distance -> z-depth along the optical axis
    n_cam = nrm @ T[:3, :3]  # world -> camera: R^T n, written row-wise
    facing = np.sum(n_cam * (rays_cam / norm[:, None]), axis=1) > 0
    n_cam[facing] *= -1.0
    n_cam[~hit] = 0.0
    return GroundTruth(
        depth.reshape(h, w).astype(np.float32),
        n_cam.reshape(h, w, 3).astype(np.float32),
        idx.reshape(h, w),
    )


def _map_ids(ptr: np.ndarray, lut: dict[int, int]) -> np.ndarray:
    keys = np.array(sorted(lut), dtype=np.int64)
    vals = np.array([lut[k] for k in keys], dtype=np.int32)
    pos = np.clip(np.searchsorted(keys, ptr.astype(np.int64)), 0, len(keys) - 1)
    return np.where(keys[pos] == ptr, vals[pos], -1).astype(np.int32)
