"""Colour aligned to depth pixels, as librealsense's ``rs.align(rs.stream.depth)`` gives it.

For each depth pixel with a measurement: back-project with the depth intrinsics, move the point into the
colour optical frame with the extrinsics, project with the colour intrinsics, and sample the colour image
there (nearest or bilinear). Pixels without depth, behind the colour camera or projecting outside the
colour image read 0. Like rs.align, no occlusion test is made (a colour pixel may serve a depth pixel
hidden from the colour camera). Distortion is not modelled (D435 depth streams have none; its colour
stream's is small).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from glaresim.errors import ConfigError
from glaresim.frame import Intrinsics, check_pose
from glaresim.real.kernels import align_kernel

__all__ = ["INTERPOLATIONS", "align_color_to_depth", "color_coordinates"]

INTERPOLATIONS = ("nearest", "bilinear")
"""Colour sampling methods."""


def color_coordinates(
    depth_m: np.ndarray,
    depth_intrinsics: Intrinsics,
    color_intrinsics: Intrinsics,
    T_color_from_depth: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Where each depth pixel lands in the colour image.

    Args:
        depth_m: (H, W) float z-depth in the depth optical frame, metres, 0 = invalid.
        depth_intrinsics: of the depth image (H x W).
        color_intrinsics: of the colour image.
        T_color_from_depth: (4, 4) rigid transform, p_color = R p_depth + t (librealsense's depth-to-colour
            extrinsics).
    Returns:
        uv_px: (H, W, 2) float64 colour pixel coordinates (u, v), 0 where not ``valid``.
        valid: (H, W) bool: the pixel has depth and its point lies in front of the colour camera
            (it may still project outside the colour image).
    """
    depth_m = np.asarray(depth_m)
    if depth_m.shape != depth_intrinsics.shape:
        msg = f"depth_m must have shape {depth_intrinsics.shape} (the depth intrinsics), got {depth_m.shape}"
        raise ValueError(msg)
    T = check_pose(T_color_from_depth, "T_color_from_depth")
    depth = np.where(np.isfinite(depth_m) & (depth_m > 0), depth_m, 0.0).astype(np.float64)
    v_px, u_px = np.mgrid[0 : depth_intrinsics.height, 0 : depth_intrinsics.width].astype(np.float64)
    x = (u_px - depth_intrinsics.cx_px) / depth_intrinsics.fx_px * depth
    y = (v_px - depth_intrinsics.cy_px) / depth_intrinsics.fy_px * depth
    points = np.stack([x, y, depth], axis=-1)  # float64 back-projection (Intrinsics.backproject_image is float32)
    points_c = points @ T[:3, :3].T + T[:3, 3]
    z = points_c[..., 2]
    valid = (depth > 0) & (z > 0)
    z_safe = np.where(valid, z, 1.0)
    u = color_intrinsics.fx_px * points_c[..., 0] / z_safe + color_intrinsics.cx_px
    v = color_intrinsics.fy_px * points_c[..., 1] / z_safe + color_intrinsics.cy_px
    uv = np.where(valid[..., None], np.stack([u, v], axis=-1), 0.0)
    return uv, valid


def align_color_to_depth(
    rgb: np.ndarray,
    color_intrinsics: Intrinsics,
    depth_m: np.ndarray,
    depth_intrinsics: Intrinsics,
    T_color_from_depth: np.ndarray,
    interpolation: Literal["nearest", "bilinear"] = "nearest",
) -> np.ndarray:
    """Resample a colour image onto the depth pixels.

    Args:
        rgb: (Hc, Wc, 3) uint8 colour image of ``color_intrinsics``.
        color_intrinsics: of the colour image.
        depth_m: (H, W) float z-depth, metres, 0 = invalid.
        depth_intrinsics: of the depth image.
        T_color_from_depth: (4, 4) depth-to-colour extrinsics (p_color = R p_depth + t).
        interpolation: 'nearest' (the colour pixel whose centre is nearest) or 'bilinear'.
    Returns:
        (H, W, 3) uint8 colour for each depth pixel; 0 where the depth pixel has no depth, lies behind
        the colour camera or projects outside the colour image (outside the pixel-centre rectangle widened
        by half a pixel).
    """
    rgb = np.asarray(rgb)
    if rgb.shape != (*color_intrinsics.shape, 3) or rgb.dtype != np.uint8:
        msg = f"rgb must be uint8 of shape {(*color_intrinsics.shape, 3)}, got {rgb.dtype} {rgb.shape}"
        raise ValueError(msg)
    if interpolation not in INTERPOLATIONS:
        msg = f"interpolation must be one of {INTERPOLATIONS}, got {interpolation!r}"
        raise ConfigError(msg, key="interpolation")
    depth_m = np.asarray(depth_m)
    if depth_m.shape != depth_intrinsics.shape:
        msg = f"depth_m must have shape {depth_intrinsics.shape} (the depth intrinsics), got {depth_m.shape}"
        raise ValueError(msg)
    T = check_pose(T_color_from_depth, "T_color_from_depth")
    out = np.zeros((*depth_intrinsics.shape, 3), dtype=np.uint8)
    align_kernel(
        np.ascontiguousarray(depth_m, dtype=np.float32),
        _k(depth_intrinsics),
        np.ascontiguousarray(T[:3, :3]),
        np.ascontiguousarray(T[:3, 3]),
        _k(color_intrinsics),
        np.ascontiguousarray(rgb),
        interpolation == "bilinear",
        out,
    )
    return out


def _k(intrinsics: Intrinsics) -> np.ndarray:
    """(4,) float64 fx, fy, cx, cy for the kernels."""
    return np.array([intrinsics.fx_px, intrinsics.fy_px, intrinsics.cx_px, intrinsics.cy_px], dtype=np.float64)
