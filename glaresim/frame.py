"""The core types every part shares: camera ``Intrinsics``, per-pixel ``Labels`` and the ``Frame``.

Conventions (../shared/DESIGN.md): camera optical frame x right, y down, z forward (REP 103); pixel (u, v)
has its centre at integer coordinates (OpenCV); depth is z-depth in metres, float32, 0 = invalid; poses
are 4x4 ``T_world_from_camera`` with the world frame x forward, y left, z up.

A ``Frame`` comes from the emulator or a real reader alike; DRM, the costmap and the metrics consume it
without knowing which.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from glaresim.config import TOL

__all__ = ["MATERIAL_CLASSES", "Frame", "Intrinsics", "Labels", "check_pose", "robot_camera_pose", "sanitize_depth"]

MATERIAL_CLASSES: dict[str, int] = {"none": 0, "matte": 1, "glossy": 2, "mirror": 3, "glass": 4, "emitter": 5}
"""Shared material-class ids of ``Frame.extras['material_id']`` (docs/contracts.md): 0 none/miss, 1 matte,
2 glossy, 3 mirror, 4 glass, 5 emitter."""


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of an image of ``width`` x ``height`` pixels (no distortion)."""

    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    width: int
    height: int

    def __post_init__(self) -> None:
        for name in ("fx_px", "fy_px", "cx_px", "cy_px"):
            value = getattr(self, name)
            if not math.isfinite(value):
                msg = f"Intrinsics.{name} must be finite, got {value}"
                raise ValueError(msg)
        if self.fx_px <= 0 or self.fy_px <= 0:
            msg = f"Intrinsics focal lengths must be positive, got fx_px={self.fx_px}, fy_px={self.fy_px}"
            raise ValueError(msg)
        if int(self.width) != self.width or int(self.height) != self.height or self.width <= 0 or self.height <= 0:
            msg = f"Intrinsics width/height must be positive integers, got {self.width}x{self.height}"
            raise ValueError(msg)

    @classmethod
    def from_hfov(cls, width: int, height: int, hfov_deg: float) -> Intrinsics:
        """Square-pixel intrinsics with the principal point at the image centre."""
        fx = 0.5 * width / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(fx, fx, (width - 1) / 2.0, (height - 1) / 2.0, width, height)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 camera matrix."""
        return np.array(
            [[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]], dtype=np.float64
        )

    @property
    def hfov_deg(self) -> float:
        """Horizontal field of view in degrees."""
        return 2.0 * math.degrees(math.atan(0.5 * self.width / self.fx_px))

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape (height, width)."""
        return (self.height, self.width)

    def scaled(self, width: int, height: int) -> Intrinsics:
        """The same camera at another resolution (pixel-centre convention kept)."""
        sx, sy = width / self.width, height / self.height
        return Intrinsics(
            self.fx_px * sx, self.fy_px * sy, (self.cx_px + 0.5) * sx - 0.5, (self.cy_px + 0.5) * sy - 0.5,
            width, height,
        )

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """Project camera-frame points to pixels.

        Args:
            points_cam: (n, 3) float, metres, optical frame; z must be > 0.
        Returns:
            (n, 2) float64 pixel coordinates (u, v).
        """
        points_cam = np.asarray(points_cam, dtype=np.float64)
        if points_cam.ndim != 2 or points_cam.shape[1] != 3:
            msg = f"points_cam must have shape (n, 3), got {points_cam.shape}"
            raise ValueError(msg)
        z = points_cam[:, 2]
        if np.any(z <= 0):
            msg = "points_cam must lie in front of the camera (z > 0)"
            raise ValueError(msg)
        u = self.fx_px * points_cam[:, 0] / z + self.cx_px
        v = self.fy_px * points_cam[:, 1] / z + self.cy_px
        return np.stack([u, v], axis=1)

    def backproject(self, uv_px: np.ndarray, depth_m: np.ndarray) -> np.ndarray:
        """Back-project pixels with z-depth to camera-frame points.

        Args:
            uv_px: (n, 2) float pixel coordinates (u, v).
            depth_m: (n,) float z-depth in metres.
        Returns:
            (n, 3) float64 points in the optical frame, metres.
        """
        uv_px = np.asarray(uv_px, dtype=np.float64)
        depth_m = np.asarray(depth_m, dtype=np.float64)
        if uv_px.ndim != 2 or uv_px.shape[1] != 2:
            msg = f"uv_px must have shape (n, 2), got {uv_px.shape}"
            raise ValueError(msg)
        if depth_m.shape != (uv_px.shape[0],):
            msg = f"depth_m must have shape ({uv_px.shape[0]},), got {depth_m.shape}"
            raise ValueError(msg)
        x = (uv_px[:, 0] - self.cx_px) / self.fx_px * depth_m
        y = (uv_px[:, 1] - self.cy_px) / self.fy_px * depth_m
        return np.stack([x, y, depth_m], axis=1)

    def backproject_image(self, depth_m: np.ndarray) -> np.ndarray:
        """Back-project a whole depth image.

        Args:
            depth_m: (H, W) float z-depth in metres, 0 = invalid.
        Returns:
            (H, W, 3) float32 optical-frame points; invalid pixels give (0, 0, 0).
        """
        depth_m = np.asarray(depth_m)
        if depth_m.shape != self.shape:
            msg = f"depth_m must have shape {self.shape}, got {depth_m.shape}"
            raise ValueError(msg)
        u = (np.arange(self.width, dtype=np.float32) - np.float32(self.cx_px)) / np.float32(self.fx_px)
        v = (np.arange(self.height, dtype=np.float32) - np.float32(self.cy_px)) / np.float32(self.fy_px)
        z = depth_m.astype(np.float32, copy=False)
        return np.stack([u[None, :] * z, v[:, None] * z, z], axis=-1)

    def ray_directions(self) -> np.ndarray:
        """(H, W, 3) float32 rays through pixel centres with z = 1 (multiply by z-depth to get points)."""
        return self.backproject_image(np.ones(self.shape, dtype=np.float32))


def check_pose(T: np.ndarray, name: str = "T_world_from_camera") -> np.ndarray:
    """Return ``T`` as a (4, 4) float64 rigid transform, or raise ValueError naming ``name``."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        msg = f"{name} must have shape (4, 4), got {T.shape}"
        raise ValueError(msg)
    if not np.all(np.isfinite(T)):
        msg = f"{name} contains NaN or inf"
        raise ValueError(msg)
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=TOL.rotation):
        msg = f"{name} last row must be [0, 0, 0, 1], got {T[3].tolist()}"
        raise ValueError(msg)
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=TOL.rotation) or abs(np.linalg.det(R) - 1.0) > TOL.rotation:
        msg = f"{name} is not rigid: its 3x3 block is not a rotation (R^T R != I or det != 1)"
        raise ValueError(msg)
    return T


def sanitize_depth(depth: np.ndarray, *, units_m: float = 1.0, name: str = "depth") -> np.ndarray:
    """Turn raw depth from a file or sensor into ``depth_m``: float32 metres, NaN/inf/negative -> 0.

    Args:
        depth: (H, W) array in units of ``units_m`` metres (e.g. uint16 with units_m 0.001).
    """
    depth = np.asarray(depth)
    if depth.ndim != 2:
        msg = f"{name} must have shape (H, W), got {depth.shape}"
        raise ValueError(msg)
    depth_m = depth.astype(np.float32) * np.float32(units_m)
    depth_m[~np.isfinite(depth_m) | (depth_m < 0)] = 0.0
    return depth_m


def _check_image(name: str, value: np.ndarray | None, shape: tuple[int, ...], dtypes: tuple[type, ...]) -> None:
    if value is None:
        return
    if not isinstance(value, np.ndarray):
        msg = f"Frame.{name} must be a numpy array, got {type(value).__name__}"
        raise ValueError(msg)
    if value.shape != shape:
        msg = f"Frame.{name} must have shape {shape}, got {value.shape}"
        raise ValueError(msg)
    if value.dtype.type not in dtypes:
        names = "/".join(np.dtype(d).name for d in dtypes)
        msg = f"Frame.{name} must have dtype {names}, got {value.dtype}"
        raise ValueError(msg)
    if value.dtype.kind == "f" and not np.all(np.isfinite(value)):
        msg = f"Frame.{name} contains NaN or inf (use 0 for invalid depth; see sanitize_depth)"
        raise ValueError(msg)


@dataclass(frozen=True)
class Labels:
    """Per-pixel labels of a measured depth image against a reference depth D* (paper eqs. 2-3).

    All arrays are (H, W): ``hole`` and ``spike`` bool; ``reliability_binary`` and ``reliability_soft``
    float32 in [0, 1].
    """

    hole: np.ndarray
    spike: np.ndarray
    reliability_binary: np.ndarray
    reliability_soft: np.ndarray

    def __post_init__(self) -> None:
        shape = self.hole.shape
        _check_labels_array("hole", self.hole, shape, np.bool_)
        _check_labels_array("spike", self.spike, shape, np.bool_)
        _check_labels_array("reliability_binary", self.reliability_binary, shape, np.float32)
        _check_labels_array("reliability_soft", self.reliability_soft, shape, np.float32)


def _check_labels_array(name: str, value: np.ndarray, shape: tuple[int, ...], dtype: type) -> None:
    if not isinstance(value, np.ndarray) or value.ndim != 2 or value.shape != shape:
        got = getattr(value, "shape", type(value).__name__)
        msg = f"Labels.{name} must have shape {shape}, got {got}"
        raise ValueError(msg)
    if value.dtype.type is not dtype:
        msg = f"Labels.{name} must have dtype {np.dtype(dtype).name}, got {value.dtype}"
        raise ValueError(msg)


@dataclass(frozen=True, eq=False)
class Frame:
    """One depth frame with what is known about it.

    Attributes:
        depth_m: (H, W) float32 z-depth in metres in the depth (left-IR) optical frame, 0 = invalid.
        intrinsics: of the depth image.
        T_world_from_camera: (4, 4) float64 pose of the depth optical frame in the world frame.
        timestamp_s: capture time in seconds.
        rgb: (H, W, 3) uint8 colour aligned to the depth pixels, or None.
        ir_left, ir_right: (H, W) uint8/uint16 IR images (left = depth frame), or None.
        depth_gt_m: (H, W) float32 reference depth D* (exact in simulation), 0 = unknown, or None.
        labels: per-pixel labels against ``depth_gt_m``, or None.
        extras: further (H, W[, C]) arrays by name (e.g. ``normals_cam``, ``material_id``).
        meta: provenance (scene, seed, glare level, source file...), JSON-serialisable.
    """

    depth_m: np.ndarray
    intrinsics: Intrinsics
    T_world_from_camera: np.ndarray = field(default_factory=lambda: np.eye(4))
    timestamp_s: float = 0.0
    rgb: np.ndarray | None = None
    ir_left: np.ndarray | None = None
    ir_right: np.ndarray | None = None
    depth_gt_m: np.ndarray | None = None
    labels: Labels | None = None
    extras: Mapping[str, np.ndarray] = field(default_factory=dict)
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.intrinsics, Intrinsics):
            msg = f"Frame.intrinsics must be an Intrinsics, got {type(self.intrinsics).__name__}"
            raise ValueError(msg)
        hw = self.intrinsics.shape
        _check_image("depth_m", self.depth_m, hw, (np.float32,))
        if np.any(self.depth_m < 0):
            msg = "Frame.depth_m has negative values (0 marks invalid depth)"
            raise ValueError(msg)
        pose = check_pose(self.T_world_from_camera, "Frame.T_world_from_camera")
        object.__setattr__(self, "T_world_from_camera", pose)
        if not math.isfinite(self.timestamp_s):
            msg = f"Frame.timestamp_s must be finite, got {self.timestamp_s}"
            raise ValueError(msg)
        _check_image("rgb", self.rgb, (*hw, 3), (np.uint8,))
        _check_image("ir_left", self.ir_left, hw, (np.uint8, np.uint16))
        _check_image("ir_right", self.ir_right, hw, (np.uint8, np.uint16))
        _check_image("depth_gt_m", self.depth_gt_m, hw, (np.float32,))
        if self.labels is not None:
            if not isinstance(self.labels, Labels):
                msg = f"Frame.labels must be a Labels, got {type(self.labels).__name__}"
                raise ValueError(msg)
            if self.labels.hole.shape != hw:
                msg = f"Frame.labels must have shape {hw}, got {self.labels.hole.shape}"
                raise ValueError(msg)
        for name, value in self.extras.items():
            if not isinstance(value, np.ndarray) or value.shape[:2] != hw:
                got = getattr(value, "shape", type(value).__name__)
                msg = f"Frame.extras[{name!r}] must have shape {hw} (+ channels), got {got}"
                raise ValueError(msg)

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the depth image."""
        return self.intrinsics.shape

    @property
    def valid(self) -> np.ndarray:
        """(H, W) bool: pixels with a depth measurement."""
        return self.depth_m > 0

    def points_world(self) -> np.ndarray:
        """(H, W, 3) float32 world-frame points of every pixel (invalid pixels map to the camera centre)."""
        pts = self.intrinsics.backproject_image(self.depth_m)
        T = self.T_world_from_camera.astype(np.float32)
        return pts @ T[:3, :3].T + T[:3, 3]


def robot_camera_pose(
    x_m: float, y_m: float, height_m: float, pitch_down_deg: float, yaw_deg: float = 0.0
) -> np.ndarray:
    """T_world_from_camera of an optical frame on a robot at (x, y) looking along yaw, pitched down.

    Returns:
        (4, 4) float64 pose.
    """
    # Optical axes in the world for yaw = pitch = 0: x_cam = -y_world, y_cam = -z_world, z_cam = +x_world.
    base = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    p = math.radians(pitch_down_deg)
    pitch = np.array([[math.cos(p), 0.0, math.sin(p)], [0.0, 1.0, 0.0], [-math.sin(p), 0.0, math.cos(p)]])
    y = math.radians(yaw_deg)
    yaw = np.array([[math.cos(y), -math.sin(y), 0.0], [math.sin(y), math.cos(y), 0.0], [0.0, 0.0, 1.0]])
    T = np.eye(4)
    T[:3, :3] = yaw @ pitch @ base
    T[:3, 3] = (x_m, y_m, height_m)
    return T
