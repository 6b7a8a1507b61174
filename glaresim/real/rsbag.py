"""librealsense ``.bag`` recordings (realsense-viewer, ``rs-record``): rosbag v1 with librealsense's layout.

Layout (librealsense's ros file format, v3), for device D, sensor S and stream <name>_<index>:
- ``/device_D/sensor_S/<Stream>/image/data`` sensor_msgs/Image (depth ``mono16`` in depth units, colour
  ``rgb8``..., IR ``mono8``), ``.../image/metadata`` diagnostic_msgs/KeyValue per frame;
- ``/device_D/sensor_S/<Stream>/info/camera_info`` sensor_msgs/CameraInfo (intrinsics), ``.../info``
  realsense_msgs/StreamInfo (fps, encoding; its type is registered from the bag's own definition);
- ``/device_D/sensor_S/<Stream>/tf/<ref>`` geometry_msgs/Transform: the extrinsics from the reference
  stream (the depth stream) to this stream, p_stream = R p_ref + t (the depth stream's is the identity;
  librealsense's ``device::get_extrinsics`` fetches them from the pin stream to the stream, and its
  ros_file_format ``rot2quat`` turns the column-major rs2 rotation into the quaternion of R);
- ``/device_D/sensor_S/option/Depth Units/value`` and ``.../Stereo Baseline/value`` std_msgs/Float32
  (metres per unit; millimetres); ``/device_D/info`` KeyValue (name, serial number, firmware).
Depth frames are yielded with the nearest colour and IR frames (within a tolerance), colour resampled
onto the depth pixels with the recorded extrinsics (``glaresim.real.align``).
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Literal

import numpy as np

from glaresim.errors import ReaderError
from glaresim.frame import Frame, Intrinsics
from glaresim.real.align import INTERPOLATIONS, align_color_to_depth
from glaresim.real.bag import BagFile, BagMessage
from glaresim.real.base import BagBackedSource, extrinsics_option
from glaresim.real.messages import (
    check_size,
    decode_depth,
    decode_image,
    decode_rgb,
    intrinsics_from_camera_info,
    matrix_from_transform,
)
from glaresim.real.sync import Stamped, pair_nearest

__all__ = ["RealSenseBagReader", "is_realsense_bag"]

_IMAGE_TOPIC = re.compile(r"^/device_(?P<device>\d+)/sensor_(?P<sensor>\d+)/(?P<stream>[A-Za-z]+_\d+)/image/data$")
_DEFAULT_TOLERANCE_S = 0.05
"""Pairing tolerance when the recording states no frame rate, seconds."""


def is_realsense_bag(topics: dict[str, str]) -> bool:
    """True when a rosbag v1's topics follow librealsense's layout (``/file_version`` + device image topics)."""
    return "/file_version" in topics and any(_IMAGE_TOPIC.match(t) for t in topics)


class RealSenseBagReader(BagBackedSource):
    """Frames of a librealsense ``.bag`` recording; a context manager that streams.

    Args:
        path: the ``.bag`` file.
        depth_stream: the depth stream's name in the topics (librealsense: ``Depth_0``).
        color_stream: the colour stream (``Color_0``), 'auto' (``Color_0`` when recorded) or None (no rgb).
        infrared: attach ``Infrared_1``/``Infrared_2`` frames as ``ir_left``/``ir_right`` when recorded.
        depth_units_m: metres per depth unit; None reads the recording's ``Depth Units`` option.
        sync_tolerance_s: largest |t_colour - t_depth| (and IR) to pair frames, seconds; None = one frame
            period of the depth stream (from its StreamInfo fps), else 0.05 s.
        interpolation: colour sampling in the alignment, 'nearest' or 'bilinear'.
        stamp: 'header' (the frame's capture time, librealsense's frame timestamp) or 'bag' (record time).
        T_color_from_depth: (4, 4) override of the recorded depth-to-colour extrinsics.
    """

    format_name = "realsense-bag"

    def __init__(
        self,
        path: str | Path,
        *,
        depth_stream: str = "Depth_0",
        color_stream: str | None = "auto",
        infrared: bool = True,
        depth_units_m: float | None = None,
        sync_tolerance_s: float | None = None,
        interpolation: Literal["nearest", "bilinear"] = "bilinear",
        stamp: Literal["header", "bag"] = "header",
        T_color_from_depth: np.ndarray | None = None,
    ) -> None:
        self.path = Path(path)
        if interpolation not in INTERPOLATIONS:
            msg = f"interpolation must be one of {INTERPOLATIONS}, got {interpolation!r}."
            raise ReaderError(msg, path=self.path, key="interpolation")
        if stamp not in ("header", "bag"):
            msg = f"stamp must be 'header' or 'bag', got {stamp!r}."
            raise ReaderError(msg, path=self.path, key="stamp")
        self.depth_stream = depth_stream
        self.color_stream = color_stream
        self.infrared = infrared
        self.interpolation = interpolation
        self.stamp = stamp
        self._depth_units_option = depth_units_m
        self._tolerance_option = sync_tolerance_s
        self._extrinsics_option = extrinsics_option(T_color_from_depth)
        self._bag = BagFile(self.path)
        self.streams: dict[str, str] = {}
        """Stream role ('depth', 'rgb', 'ir_left', 'ir_right') -> image topic, filled by ``open``."""
        self.intrinsics: dict[str, Intrinsics] = {}
        """Stream role -> intrinsics from its camera_info."""
        self.depth_units_m = 0.0
        self.baseline_m: float | None = None
        self.fps: float | None = None
        self.T_color_from_depth: np.ndarray | None = None
        self.device_info: dict[str, str] = {}
        self.sync_tolerance_s = 0.0

    def _read_static(self) -> None:
        topics = self._bag.topics
        images = {m["stream"]: (t, m["device"], m["sensor"]) for t in topics if (m := _IMAGE_TOPIC.match(t))}
        if self.depth_stream not in images:
            recorded = ", ".join(sorted(images)) or "none"
            msg = f"No {self.depth_stream} image topic in this librealsense bag (streams recorded: {recorded})."
            raise ReaderError(msg, path=self.path, key=f"/device_0/sensor_0/{self.depth_stream}/image/data")
        roles = {"depth": self.depth_stream}
        color = "Color_0" if self.color_stream == "auto" else self.color_stream
        if color is not None and (color in images or self.color_stream != "auto"):
            if color not in images:
                msg = f"No {color} image topic in this librealsense bag (streams: {', '.join(sorted(images))})."
                raise ReaderError(msg, path=self.path, key=f"{color}/image/data")
            roles["rgb"] = color
        if self.infrared:
            for role, name in (("ir_left", "Infrared_1"), ("ir_right", "Infrared_2")):
                if name in images:
                    roles[role] = name
        self.streams = {role: images[name][0] for role, name in roles.items()}

        for role, topic in self.streams.items():
            info_topic = topic.replace("/image/data", "/info/camera_info")
            message = self._bag.first(info_topic)
            if message is None:
                msg = f"Missing camera_info of the {roles[role]} stream (no intrinsics)."
                raise ReaderError(msg, path=self.path, key=info_topic)
            self.intrinsics[role] = intrinsics_from_camera_info(message.msg, path=self.path, topic=info_topic)

        _, device, sensor = images[self.depth_stream]
        units_topic = f"/device_{device}/sensor_{sensor}/option/Depth Units/value"
        if self._depth_units_option is not None:
            self.depth_units_m = float(self._depth_units_option)
        else:
            message = self._bag.first(units_topic)
            if message is None:
                msg = "Missing the Depth Units option (pass depth_units_m= to set it)."
                raise ReaderError(msg, path=self.path, key=units_topic)
            self.depth_units_m = float(message.msg.data)
        if not self.depth_units_m > 0:
            msg = f"Depth units must be positive, got {self.depth_units_m} m."
            raise ReaderError(msg, path=self.path, key=units_topic)
        baseline = self._bag.first(f"/device_{device}/sensor_{sensor}/option/Stereo Baseline/value")
        self.baseline_m = None if baseline is None else float(baseline.msg.data) * 1e-3  # option is in mm
        info = self._bag.first(self.streams["depth"].replace("/image/data", "/info"))
        fps = getattr(info.msg, "fps", 0) if info is not None else 0
        self.fps = float(fps) if fps else None
        if self._tolerance_option is not None:
            self.sync_tolerance_s = float(self._tolerance_option)
        else:
            self.sync_tolerance_s = 1.0 / self.fps if self.fps else _DEFAULT_TOLERANCE_S
        self.device_info = {
            str(m.msg.key): str(m.msg.value) for m in self._bag.all([f"/device_{device}/info"]) if hasattr(m.msg, "key")
        }
        if "rgb" in self.streams:
            self.T_color_from_depth = self._extrinsics_option
            if self.T_color_from_depth is None:
                t_depth = self._stream_from_reference(topics, self.streams["depth"])
                t_color = self._stream_from_reference(topics, self.streams["rgb"])
                self.T_color_from_depth = t_color @ np.linalg.inv(t_depth)

    def _stream_from_reference(self, topics: dict[str, str], image_topic: str) -> np.ndarray:
        prefix = image_topic.replace("/image/data", "/tf/")
        tf_topics = sorted(t for t in topics if t.startswith(prefix))
        if not tf_topics:
            msg = "Missing the stream's extrinsics (needed to align colour to depth; pass T_color_from_depth=)."
            raise ReaderError(msg, path=self.path, key=f"{prefix}0")
        message = self._bag.first(tf_topics[0])
        if message is None or not hasattr(message.msg, "rotation"):
            msg = "Extrinsics topic has no geometry_msgs/Transform message."
            raise ReaderError(msg, path=self.path, key=tf_topics[0])
        try:
            return matrix_from_transform(message.msg.translation, message.msg.rotation)
        except ValueError as err:
            msg = f"Extrinsics are not a rigid transform: {err}."
            raise ReaderError(msg, path=self.path, key=tf_topics[0]) from err

    # -- frames ----------------------------------------------------------------------------------
    def __len__(self) -> int:
        """Number of depth frames in the recording."""
        return self._bag.message_count(self.streams["depth"])

    def _stamped(self) -> Iterator[Stamped]:
        role_of = {topic: role for role, topic in self.streams.items()}
        for message in self._bag.messages(self.streams.values()):
            yield Stamped(role_of[message.topic], self._stamp_ns(message), message)

    def frames(self) -> Iterator[Frame]:
        """Depth frames in order, each with its nearest colour/IR frames (streaming).

        Raises:
            ReaderError: damaged data, an unsupported encoding or an image whose size differs from its
                camera info (names the topic and the frame index).
        """
        secondaries = [role for role in self.streams if role != "depth"]
        tolerance_ns = round(self.sync_tolerance_s * 1e9)
        for depth_item, matches in pair_nearest(self._stamped(), "depth", secondaries, tolerance_ns):
            yield self._frame(depth_item, matches)

    def _frame(self, depth_item: Stamped, matches: dict[str, Stamped | None]) -> Frame:
        message: BagMessage = depth_item.payload
        topic, index = message.topic, message.index
        intr = self.intrinsics["depth"]
        depth_m = decode_depth(message.msg, units_m=self.depth_units_m, path=self.path, topic=topic, frame=index)
        check_size(depth_m, intr, path=self.path, topic=topic, frame=index, what="Depth")
        meta: dict[str, Any] = {
            "source": str(self.path),
            "format": self.format_name,
            "topic": topic,
            "frame_index": index,
            "stamp_ns": depth_item.stamp_ns,
            "depth_units_m": self.depth_units_m,
            "baseline_m": self.baseline_m,
            "device": dict(self.device_info),
        }
        images: dict[str, np.ndarray | None] = {"rgb": None, "ir_left": None, "ir_right": None}
        for role, item in matches.items():
            if item is None:
                meta[f"{role}_topic"] = None
                continue
            other: BagMessage = item.payload
            where = {"path": self.path, "topic": other.topic, "frame": other.index}
            if role == "rgb":
                rgb = decode_rgb(other.msg, **where)
                check_size(rgb, self.intrinsics["rgb"], what="Colour", **where)
                images["rgb"] = align_color_to_depth(
                    rgb, self.intrinsics["rgb"], depth_m, intr, self.T_color_from_depth, self.interpolation
                )
            else:
                ir = decode_image(other.msg, **where)
                if ir.ndim != 2 or ir.dtype not in (np.uint8, np.uint16):
                    msg = f"Infrared image must be mono8 or mono16, got {other.msg.encoding!r}."
                    raise ReaderError(msg, path=self.path, key=other.topic, frame=other.index)
                check_size(ir, intr, what="Infrared", **where)
                images[role] = ir
            meta[f"{role}_topic"] = other.topic
            meta[f"{role}_frame_index"] = other.index
            meta[f"{role}_dt_s"] = (item.stamp_ns - depth_item.stamp_ns) * 1e-9
        return Frame(
            depth_m=depth_m,
            intrinsics=intr,
            T_world_from_camera=np.eye(4),
            timestamp_s=depth_item.stamp_ns * 1e-9,
            rgb=images["rgb"],
            ir_left=images["ir_left"],
            ir_right=images["ir_right"],
            meta=meta,
        )
