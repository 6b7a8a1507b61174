"""Decoding of ROS messages (sensor_msgs/Image, CameraInfo, geometry_msgs/Transform) into numpy arrays.

The field names differ between the ROS 1 and ROS 2 type stores (``K``/``k``, ``D``/``d``); these helpers
accept both. Every failure raises ``ReaderError`` naming the file, the topic and the frame.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from glaresim.errors import ReaderError
from glaresim.frame import Intrinsics, sanitize_depth

__all__ = [
    "DEPTH_ENCODINGS",
    "IMAGE_ENCODINGS",
    "RGB_ENCODINGS",
    "check_size",
    "decode_depth",
    "decode_image",
    "decode_rgb",
    "intrinsics_from_camera_info",
    "matrix_from_transform",
    "stamp_ns",
]

IMAGE_ENCODINGS: dict[str, tuple[str, int]] = {
    "16UC1": ("u2", 1),
    "mono16": ("u2", 1),
    "32FC1": ("f4", 1),
    "mono8": ("u1", 1),
    "8UC1": ("u1", 1),
    "rgb8": ("u1", 3),
    "bgr8": ("u1", 3),
    "rgba8": ("u1", 4),
    "bgra8": ("u1", 4),
}
"""sensor_msgs/Image encodings we decode: name -> (numpy dtype code without byte order, channels)."""

DEPTH_ENCODINGS = ("16UC1", "mono16", "32FC1")
"""Depth encodings: 16-bit integers in depth units (realsense: 1 mm) or 32-bit float metres (REP 118)."""

RGB_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8")
"""Colour encodings turned into (H, W, 3) uint8 RGB."""


def stamp_ns(stamp: Any) -> int:
    """Integer nanoseconds of a ROS time (``sec`` and ``nanosec`` fields in both type stores)."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def decode_image(msg: Any, *, path: str | Path, topic: str, frame: int | None = None) -> np.ndarray:
    """The pixels of a sensor_msgs/Image in native byte order.

    Returns:
        (H, W) or (H, W, C) array of the encoding's dtype (see ``IMAGE_ENCODINGS``), a copy.
    Raises:
        ReaderError: unknown encoding, or ``data``/``step`` that do not fit ``height`` x ``width``.
    """
    encoding = str(msg.encoding)
    if encoding not in IMAGE_ENCODINGS:
        msg_ = f"Unsupported image encoding {encoding!r} (supported: {', '.join(IMAGE_ENCODINGS)})."
        raise ReaderError(msg_, path=path, key=topic, frame=frame)
    code, channels = IMAGE_ENCODINGS[encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    dtype = np.dtype(code).newbyteorder(">" if msg.is_bigendian else "<")
    row_bytes = width * channels * dtype.itemsize
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if height <= 0 or width <= 0:
        msg_ = f"Image has no pixels ({width}x{height})."
        raise ReaderError(msg_, path=path, key=topic, frame=frame)
    if step < row_bytes:
        msg_ = f"Image step {step} bytes is shorter than a row of {width} {encoding} pixels ({row_bytes} bytes)."
        raise ReaderError(msg_, path=path, key=topic, frame=frame)
    if data.size != step * height:
        msg_ = (
            f"Image data has {data.size} bytes, expected step x height = {step} x {height} = {step * height} "
            f"for {width}x{height} {encoding}."
        )
        raise ReaderError(msg_, path=path, key=topic, frame=frame)
    rows = data.reshape(height, step)[:, :row_bytes]
    pixels = np.ascontiguousarray(rows).view(dtype).reshape(height, width, channels)
    pixels = pixels.astype(dtype.newbyteorder("="), copy=True)
    return pixels[:, :, 0] if channels == 1 else pixels


def decode_depth(
    msg: Any, *, units_m: float, path: str | Path, topic: str, frame: int | None = None
) -> np.ndarray:
    """Depth in metres from a depth image message.

    Args:
        units_m: metres per unit of a 16-bit encoding (realsense depth units, usually 0.001); 32FC1 is
            taken as metres (REP 118).
    Returns:
        (H, W) float32 metres, 0 = invalid (NaN and inf become 0).
    """
    encoding = str(msg.encoding)
    if encoding not in DEPTH_ENCODINGS:
        msg_ = f"Depth image has encoding {encoding!r}; expected one of {', '.join(DEPTH_ENCODINGS)}."
        raise ReaderError(msg_, path=path, key=topic, frame=frame)
    raw = decode_image(msg, path=path, topic=topic, frame=frame)
    return sanitize_depth(raw, units_m=1.0 if encoding == "32FC1" else units_m)


def decode_rgb(msg: Any, *, path: str | Path, topic: str, frame: int | None = None) -> np.ndarray:
    """(H, W, 3) uint8 RGB from an rgb8/bgr8/rgba8/bgra8 image message."""
    encoding = str(msg.encoding)
    if encoding not in RGB_ENCODINGS:
        msg_ = f"Colour image has encoding {encoding!r}; expected one of {', '.join(RGB_ENCODINGS)}."
        raise ReaderError(msg_, path=path, key=topic, frame=frame)
    pixels = decode_image(msg, path=path, topic=topic, frame=frame)[:, :, :3]
    if encoding.startswith("bgr"):
        pixels = pixels[:, :, ::-1]
    return np.ascontiguousarray(pixels)


def intrinsics_from_camera_info(msg: Any, *, path: str | Path, topic: str) -> Intrinsics:
    """Pinhole ``Intrinsics`` from a sensor_msgs/CameraInfo (``K`` row-major 3x3; distortion ignored)."""
    k = getattr(msg, "k", None)
    if k is None:
        k = getattr(msg, "K", None)
    k = np.asarray(k if k is not None else [], dtype=np.float64).reshape(-1)
    if k.size != 9:
        msg_ = f"CameraInfo K has {k.size} values, expected 9."
        raise ReaderError(msg_, path=path, key=topic)
    try:
        return Intrinsics(float(k[0]), float(k[4]), float(k[2]), float(k[5]), int(msg.width), int(msg.height))
    except ValueError as err:
        msg_ = f"CameraInfo does not describe a pinhole camera: {err}."
        raise ReaderError(msg_, path=path, key=topic) from err


def matrix_from_transform(translation_m: Any, rotation_xyzw: Any) -> np.ndarray:
    """(4, 4) float64 rigid transform from a translation (x, y, z) and a quaternion (x, y, z, w).

    Both arguments may be geometry_msgs Vector3/Quaternion messages or sequences. The quaternion is
    normalised; a zero quaternion raises ValueError.
    """
    if hasattr(translation_m, "x"):
        translation_m = (translation_m.x, translation_m.y, translation_m.z)
    if hasattr(rotation_xyzw, "w"):
        rotation_xyzw = (rotation_xyzw.x, rotation_xyzw.y, rotation_xyzw.z, rotation_xyzw.w)
    x, y, z, w = (float(c) for c in rotation_xyzw)
    norm = np.sqrt(x * x + y * y + z * z + w * w)
    if not norm > 0 or not np.isfinite(norm):
        msg = f"quaternion (x, y, z, w) = {(x, y, z, w)} cannot be normalised"
        raise ValueError(msg)
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    T = np.eye(4)
    T[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    T[:3, 3] = [float(c) for c in translation_m]
    return T


def check_size(
    image: np.ndarray, intrinsics: Intrinsics, *, path: str | Path, topic: str, frame: int | None, what: str
) -> None:
    """Raise ReaderError when ``image`` is not ``intrinsics.width`` x ``intrinsics.height``."""
    if image.shape[:2] != intrinsics.shape:
        h, w = image.shape[:2]
        msg = (
            f"{what} image is {w}x{h} but its camera info says {intrinsics.width}x{intrinsics.height} "
            "(size mismatch)."
        )
        raise ReaderError(msg, path=path, key=topic, frame=frame)
