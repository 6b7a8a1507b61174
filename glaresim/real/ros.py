"""ROS 1 (``.bag``) and ROS 2 (``.db3``, ``.mcap``, bag folders) recordings of sensor_msgs/Image depth.

Topics default to what realsense-ros publishes (ROS 2 wrapper 4.x: ``/camera/camera/...``; older and ROS 1:
``/camera/...``); the first one present is used, or name them. Depth encodings 16UC1/mono16 (depth units,
default 1 mm) and 32FC1 (metres); colour rgb8/bgr8/rgba8/bgra8. Intrinsics come from each image topic's
sibling ``camera_info``. Colour on a separate camera is resampled onto the depth pixels with the
depth-to-colour extrinsics, taken from (in order) the ``T_color_from_depth`` option, realsense-ros's
``extrinsics/depth_to_color`` topic, or ``/tf_static`` between the two images' frame ids. Depth already
aligned to colour (``aligned_depth_to_color``) pairs pixel for pixel with the colour image.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from glaresim.errors import ReaderError
from glaresim.frame import Frame, Intrinsics, check_pose
from glaresim.real.align import INTERPOLATIONS, align_color_to_depth
from glaresim.real.bag import BagFile, BagMessage
from glaresim.real.base import BagBackedSource, extrinsics_option
from glaresim.real.messages import (
    check_size,
    decode_depth,
    decode_rgb,
    intrinsics_from_camera_info,
    matrix_from_transform,
)
from glaresim.real.sync import Stamped, pair_nearest

__all__ = [
    "DEPTH_TOPICS",
    "EXTRINSICS_TOPICS",
    "RGB_TOPICS",
    "RosBagReader",
    "camera_info_topic",
]

DEPTH_TOPICS = (
    "/camera/camera/depth/image_rect_raw",
    "/camera/depth/image_rect_raw",
    "/camera/camera/aligned_depth_to_color/image_raw",
    "/camera/aligned_depth_to_color/image_raw",
)
"""Depth topics tried in order when none is named (realsense-ros 4.x first, then the older names)."""

RGB_TOPICS = ("/camera/camera/color/image_raw", "/camera/color/image_raw")
"""Colour topics tried in order when rgb_topic is 'auto'."""

EXTRINSICS_TOPICS = ("/camera/camera/extrinsics/depth_to_color", "/camera/extrinsics/depth_to_color")
"""realsense-ros depth-to-colour extrinsics topics (realsense2_camera_msgs/Extrinsics) tried in order."""

_EXTRINSICS_MSG = {"realsense2_camera_msgs/msg/Extrinsics": "float64[9] rotation\nfloat64[3] translation\n"}
"""realsense-ros 4.x's Extrinsics definition (rotation column-major), for ROS 2 bags that store no types."""


def camera_info_topic(image_topic: str) -> str:
    """The CameraInfo topic beside an image topic (``/a/b/image_raw`` -> ``/a/b/camera_info``)."""
    return image_topic.rsplit("/", 1)[0] + "/camera_info"


class RosBagReader(BagBackedSource):
    """Frames of a ROS 1 or ROS 2 bag; a context manager that streams.

    Args:
        path: a ``.bag``, ``.db3`` or ``.mcap`` file or a rosbag2 folder.
        depth_topic: the depth image topic; None tries ``DEPTH_TOPICS``.
        rgb_topic: the colour image topic, 'auto' (first of ``RGB_TOPICS`` present) or None (no rgb).
        depth_info_topic, rgb_info_topic: CameraInfo topics; None = the image topic's sibling camera_info.
        depth_units_m: metres per unit of 16-bit depth (realsense-ros publishes millimetres).
        sync_tolerance_s: largest |t_colour - t_depth| to pair frames, seconds.
        interpolation: colour sampling in the alignment, 'nearest' or 'bilinear'.
        stamp: 'header' (capture time, falling back to receive time when zero) or 'bag' (receive time).
        T_color_from_depth: (4, 4) depth-to-colour extrinsics (p_color = R p_depth + t); None reads them
            from the bag.
        extrinsics_topic: realsense-ros Extrinsics topic; None tries ``EXTRINSICS_TOPICS``.
    """

    format_name = "ros"
    """'ros1' or 'ros2' once constructed (from the path)."""

    def __init__(
        self,
        path: str | Path,
        *,
        depth_topic: str | None = None,
        rgb_topic: str | None = "auto",
        depth_info_topic: str | None = None,
        rgb_info_topic: str | None = None,
        depth_units_m: float = 0.001,
        sync_tolerance_s: float = 0.05,
        interpolation: Literal["nearest", "bilinear"] = "bilinear",
        stamp: Literal["header", "bag"] = "header",
        T_color_from_depth: np.ndarray | None = None,
        extrinsics_topic: str | None = None,
    ) -> None:
        self.path = Path(path)
        self.format_name = "ros1" if self.path.suffix == ".bag" else "ros2"
        if interpolation not in INTERPOLATIONS:
            msg = f"interpolation must be one of {INTERPOLATIONS}, got {interpolation!r}."
            raise ReaderError(msg, path=self.path, key="interpolation")
        if stamp not in ("header", "bag"):
            msg = f"stamp must be 'header' or 'bag', got {stamp!r}."
            raise ReaderError(msg, path=self.path, key="stamp")
        if not depth_units_m > 0:
            msg = f"depth_units_m must be positive, got {depth_units_m}."
            raise ReaderError(msg, path=self.path, key="depth_units_m")
        self._options = {
            "depth_topic": depth_topic,
            "rgb_topic": rgb_topic,
            "depth_info_topic": depth_info_topic,
            "rgb_info_topic": rgb_info_topic,
            "extrinsics_topic": extrinsics_topic,
        }
        self.depth_units_m = float(depth_units_m)
        self.sync_tolerance_s = float(sync_tolerance_s)
        self.interpolation = interpolation
        self.stamp = stamp
        self._extrinsics_option = extrinsics_option(T_color_from_depth)
        self._bag = BagFile(self.path, extra_types=_EXTRINSICS_MSG)
        self.depth_topic = ""
        self.rgb_topic: str | None = None
        self.intrinsics: dict[str, Intrinsics] = {}
        """'depth' (and 'rgb') -> intrinsics from camera_info, filled by ``open``."""
        self.T_color_from_depth: np.ndarray | None = None
        self.extrinsics_source: str | None = None
        """Where the extrinsics came from: 'option', the Extrinsics topic, 'tf_static' or 'aligned'."""

    def _pick(self, name: str, candidates: Sequence[str], topics: dict[str, str]) -> str | None:
        chosen = self._options[name]
        if chosen is not None and chosen != "auto":
            if chosen not in topics:
                msg = f"Topic not in the bag (image topics: {', '.join(self._image_topics(topics)) or 'none'})."
                raise ReaderError(msg, path=self.path, key=chosen)
            return chosen
        return next((t for t in candidates if t in topics), None)

    @staticmethod
    def _image_topics(topics: dict[str, str]) -> list[str]:
        return sorted(t for t, typ in topics.items() if typ.endswith("/Image"))

    def _read_static(self) -> None:
        topics = self._bag.topics
        depth = self._pick("depth_topic", DEPTH_TOPICS, topics)
        if depth is None:
            msg = (
                f"No depth topic found (tried {', '.join(DEPTH_TOPICS)}; image topics in the bag: "
                f"{', '.join(self._image_topics(topics)) or 'none'}); pass depth_topic=."
            )
            raise ReaderError(msg, path=self.path, key=DEPTH_TOPICS[0])
        self.depth_topic = depth
        self.rgb_topic = None if self._options["rgb_topic"] is None else self._pick("rgb_topic", RGB_TOPICS, topics)
        for role, topic in (("depth", self.depth_topic), ("rgb", self.rgb_topic)):
            if topic is None:
                continue
            if not topics[topic].endswith("/Image"):
                msg = f"Topic has type {topics[topic]}, expected sensor_msgs/Image."
                raise ReaderError(msg, path=self.path, key=topic)
            info_topic = self._options[f"{role}_info_topic"] or camera_info_topic(topic)
            message = self._bag.first(info_topic)
            if message is None:
                msg = f"Missing the camera_info of {topic} (no intrinsics); pass {role}_info_topic=."
                raise ReaderError(msg, path=self.path, key=info_topic)
            self.intrinsics[role] = intrinsics_from_camera_info(message.msg, path=self.path, topic=info_topic)
        if self.rgb_topic is not None:
            self.T_color_from_depth, self.extrinsics_source = self._extrinsics(topics)

    def _extrinsics(self, topics: dict[str, str]) -> tuple[np.ndarray, str]:
        if self._extrinsics_option is not None:
            return self._extrinsics_option, "option"
        if "aligned_depth_to_color" in self.depth_topic:
            return np.eye(4), "aligned"
        candidates = [self._options["extrinsics_topic"]] if self._options["extrinsics_topic"] else EXTRINSICS_TOPICS
        for topic in candidates:
            message = self._bag.first(topic) if topic in topics else None
            if message is not None:
                rotation = np.asarray(message.msg.rotation, dtype=np.float64).reshape(3, 3).T  # column-major
                T = np.eye(4)
                T[:3, :3] = rotation
                T[:3, 3] = np.asarray(message.msg.translation, dtype=np.float64)
                try:
                    return check_pose(T, "depth_to_color extrinsics"), topic
                except ValueError as err:
                    raise ReaderError(str(err), path=self.path, key=topic) from err
        depth_frame = self._frame_id(self.depth_topic)
        color_frame = self._frame_id(self.rgb_topic or "")
        if "/tf_static" in topics and depth_frame and color_frame:
            edges = []
            for message in self._bag.all(["/tf_static"]):
                for tf in message.msg.transforms:
                    try:
                        T = matrix_from_transform(tf.transform.translation, tf.transform.rotation)
                    except ValueError as err:
                        msg = f"The transform {tf.header.frame_id!r} -> {tf.child_frame_id!r} is not rigid: {err}."
                        raise ReaderError(msg, path=self.path, key="/tf_static", frame=message.index) from err
                    edges.append((str(tf.header.frame_id), str(tf.child_frame_id), T))
            found = _lookup(edges, target=color_frame, source=depth_frame)
            if found is not None:
                return found, "/tf_static"
        aligned = [t for t in DEPTH_TOPICS if "aligned_depth_to_color" in t and t in topics]
        hint = f", depth_topic={aligned[0]!r}" if aligned else ""
        msg = (
            f"No depth-to-colour extrinsics for {self.rgb_topic} (no {' or '.join(candidates)} topic and no "
            f"/tf_static path from {depth_frame!r} to {color_frame!r}); pass T_color_from_depth={hint} "
            "or rgb_topic=None."
        )
        raise ReaderError(msg, path=self.path, key=self.rgb_topic)

    def _frame_id(self, topic: str) -> str:
        message = self._bag.first(topic)
        header = getattr(message.msg, "header", None) if message is not None else None
        return str(header.frame_id) if header is not None else ""

    def __len__(self) -> int:
        """Number of depth frames in the recording."""
        return self._bag.message_count(self.depth_topic)

    def frames(self) -> Iterator[Frame]:
        """Depth frames in order, each with the nearest colour frame within the tolerance (streaming).

        Raises:
            ReaderError: damaged data, a wrong encoding or an image whose size differs from its camera info
                (names the topic and the frame index).
        """
        roles = {self.depth_topic: "depth"}
        if self.rgb_topic is not None:
            roles[self.rgb_topic] = "rgb"
        items = (Stamped(roles[m.topic], self._stamp_ns(m), m) for m in self._bag.messages(roles))
        secondaries = ["rgb"] if self.rgb_topic is not None else []
        tolerance_ns = round(self.sync_tolerance_s * 1e9)
        for depth_item, matches in pair_nearest(items, "depth", secondaries, tolerance_ns):
            yield self._frame(depth_item, matches.get("rgb"))

    def _frame(self, depth_item: Stamped, rgb_item: Stamped | None) -> Frame:
        message: BagMessage = depth_item.payload
        where = {"path": self.path, "topic": message.topic, "frame": message.index}
        intr = self.intrinsics["depth"]
        depth_m = decode_depth(message.msg, units_m=self.depth_units_m, **where)
        check_size(depth_m, intr, what="Depth", **where)
        meta: dict[str, Any] = {
            "source": str(self.path),
            "format": self.format_name,
            "topic": message.topic,
            "frame_index": message.index,
            "stamp_ns": depth_item.stamp_ns,
            "encoding": str(message.msg.encoding),
            "depth_units_m": 1.0 if str(message.msg.encoding) == "32FC1" else self.depth_units_m,
            "rgb_topic": None,
        }
        rgb_aligned = None
        if rgb_item is not None:
            other: BagMessage = rgb_item.payload
            owhere = {"path": self.path, "topic": other.topic, "frame": other.index}
            rgb = decode_rgb(other.msg, **owhere)
            check_size(rgb, self.intrinsics["rgb"], what="Colour", **owhere)
            same_camera = self.intrinsics["rgb"] == intr and np.allclose(self.T_color_from_depth, np.eye(4))
            if same_camera:
                rgb_aligned = rgb
            else:
                rgb_aligned = align_color_to_depth(
                    rgb, self.intrinsics["rgb"], depth_m, intr, self.T_color_from_depth, self.interpolation
                )
            meta.update(
                rgb_topic=other.topic,
                rgb_frame_index=other.index,
                rgb_dt_s=(rgb_item.stamp_ns - depth_item.stamp_ns) * 1e-9,
                extrinsics_source=self.extrinsics_source,
            )
        return Frame(
            depth_m=depth_m,
            intrinsics=intr,
            T_world_from_camera=np.eye(4),
            timestamp_s=depth_item.stamp_ns * 1e-9,
            rgb=rgb_aligned,
            meta=meta,
        )


def _lookup(edges: list[tuple[str, str, np.ndarray]], *, target: str, source: str) -> np.ndarray | None:
    """T_target_from_source through a tree of (parent, child, T_parent_from_child) edges, or None."""
    neighbours: dict[str, list[tuple[str, np.ndarray]]] = {}
    for parent, child, T_parent_from_child in edges:
        neighbours.setdefault(child, []).append((parent, T_parent_from_child))
        neighbours.setdefault(parent, []).append((child, np.linalg.inv(T_parent_from_child)))
    known = {source: np.eye(4)}
    queue = deque([source])
    while queue:
        node = queue.popleft()
        if node == target:
            return known[node]
        for other, T_other_from_node in neighbours.get(node, []):
            if other not in known:
                known[other] = T_other_from_node @ known[node]
                queue.append(other)
    return None
