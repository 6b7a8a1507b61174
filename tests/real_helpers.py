"""Small recordings written in tmp_path for the real-reader tests: ROS 1, ROS 2 .db3/.mcap, the librealsense
bag layout, TUM and ClearGrasp folders.

The bag scene is analytic: a fronto-parallel wall at ``WALL_M`` in front of the depth camera, with a square
hole. The colour camera sees a colour image whose red/green channels encode its own pixel coordinates
(R = u + 50, G = v + 50, B = 200), so alignment results can be checked against a hand projection
(``expected_color_uv``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import OpenEXR
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from scipy.spatial.transform import Rotation

from glaresim.frame import Intrinsics

WALL_M = 2.0
HOLE = (slice(10, 20), slice(30, 40))
"""Rows/cols of the depth image that read 0."""
DEPTH_INTR = Intrinsics(80.0, 80.0, 39.5, 29.5, 80, 60)
COLOR_INTR = Intrinsics(100.0, 101.0, 40.0, 31.0, 80, 60)
EXTRINSICS_MSG = "float64[9] rotation\nfloat64[3] translation\n"
EXTRINSICS_TYPE = "realsense2_camera_msgs/msg/Extrinsics"


def typestore(ros1: bool) -> Any:
    """The ROS 1 Noetic or ROS 2 Humble type store, with realsense2_camera_msgs/Extrinsics added."""
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg(EXTRINSICS_MSG, EXTRINSICS_TYPE))
    return store


def depth_mm() -> np.ndarray:
    """(60, 80) uint16 depth of the wall in mm with the hole."""
    depth = np.full(DEPTH_INTR.shape, round(WALL_M * 1000), np.uint16)
    depth[HOLE] = 0
    return depth


def color_rgb() -> np.ndarray:
    """(60, 80, 3) uint8 colour image: R = u + 50, G = v + 50, B = 200."""
    v, u = np.mgrid[0 : COLOR_INTR.height, 0 : COLOR_INTR.width]
    return np.stack([u + 50, v + 50, np.full_like(u, 200)], axis=-1).astype(np.uint8)


@dataclass
class Msg:
    """One message to write: topic, type, receive time (ns) and the message object."""

    topic: str
    msgtype: str
    time_ns: int
    msg: Any


class Builder:
    """Builds messages of one type store."""

    def __init__(self, ros1: bool) -> None:
        self.ros1 = ros1
        self.store = typestore(ros1)
        self.t = self.store.types

    def header(self, stamp_ns: int, frame_id: str = "") -> Any:
        time = self.t["builtin_interfaces/msg/Time"](sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
        if self.ros1:
            return self.t["std_msgs/msg/Header"](seq=0, stamp=time, frame_id=frame_id)
        return self.t["std_msgs/msg/Header"](stamp=time, frame_id=frame_id)

    def image(
        self, pixels: np.ndarray, encoding: str, stamp_ns: int, frame_id: str = "", step: int | None = None,
        bigendian: bool = False,
    ) -> Any:
        pixels = np.ascontiguousarray(pixels)
        if bigendian:
            pixels = pixels.astype(pixels.dtype.newbyteorder(">"))
        h, w = pixels.shape[:2]
        data = pixels.view(np.uint8).reshape(-1)
        return self.t["sensor_msgs/msg/Image"](
            header=self.header(stamp_ns, frame_id), height=h, width=w, encoding=encoding,
            is_bigendian=int(bigendian), step=step if step is not None else data.size // h, data=data,
        )

    def camera_info(self, intr: Intrinsics, stamp_ns: int = 0) -> Any:
        k = np.array([intr.fx_px, 0, intr.cx_px, 0, intr.fy_px, intr.cy_px, 0, 0, 1], np.float64)
        roi = self.t["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        fields = {"d": np.zeros(5), "k": k, "r": np.eye(3).reshape(-1), "p": np.zeros(12)}
        if self.ros1:
            fields = {key.upper(): value for key, value in fields.items()}
        return self.t["sensor_msgs/msg/CameraInfo"](
            header=self.header(stamp_ns), height=intr.height, width=intr.width, distortion_model="plumb_bob",
            binning_x=0, binning_y=0, roi=roi, **fields,
        )

    def transform(self, T: np.ndarray) -> Any:
        q = Rotation.from_matrix(T[:3, :3]).as_quat()
        vec = self.t["geometry_msgs/msg/Vector3"](x=T[0, 3], y=T[1, 3], z=T[2, 3])
        quat = self.t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])
        return self.t["geometry_msgs/msg/Transform"](translation=vec, rotation=quat)

    def tf_static(self, edges: Sequence[tuple[str, str, np.ndarray]]) -> Any:
        stamped = [
            self.t["geometry_msgs/msg/TransformStamped"](
                header=self.header(0, parent), child_frame_id=child, transform=self.transform(T)
            )
            for parent, child, T in edges
        ]
        return self.t["tf2_msgs/msg/TFMessage"](transforms=stamped)

    def extrinsics(self, T: np.ndarray) -> Any:
        return self.t[EXTRINSICS_TYPE](rotation=T[:3, :3].T.reshape(-1).copy(), translation=T[:3, 3].copy())

    def scalar(self, msgtype: str, value: Any) -> Any:
        return self.t[msgtype](data=value)


def write_bag(path: Path, kind: str, messages: Sequence[Msg]) -> Path:
    """Write ``messages`` as a ROS 1 bag ('ros1'), a ROS 2 sqlite3 ('db3') or mcap ('mcap') bag.

    Returns the path to open: the .bag file, the rosbag2 folder (db3) or the .mcap file.
    """
    store = typestore(kind == "ros1")
    ordered = sorted(messages, key=lambda m: m.time_ns)
    if kind == "ros1":
        with Writer1(path) as writer:
            conns: dict[str, Any] = {}
            for m in ordered:
                if m.topic not in conns:
                    conns[m.topic] = writer.add_connection(m.topic, m.msgtype, typestore=store)
                writer.write(conns[m.topic], m.time_ns, store.serialize_ros1(m.msg, m.msgtype))
        return path
    plugin = StoragePlugin.SQLITE3 if kind == "db3" else StoragePlugin.MCAP
    with Writer2(path, version=9, storage_plugin=plugin) as writer:
        conns = {}
        for m in ordered:
            if m.topic not in conns:
                conns[m.topic] = writer.add_connection(m.topic, m.msgtype, typestore=store)
            writer.write(conns[m.topic], m.time_ns, store.serialize_cdr(m.msg, m.msgtype))
    if kind == "db3":
        return path
    return next(path.glob("*.mcap"))


def rot_y(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    T = np.eye(4)
    T[:3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    return T


T_COLOR_FROM_DEPTH = rot_y(1.0)
T_COLOR_FROM_DEPTH[:3, 3] = [0.015, 0.001, -0.002]
T_LINK_FROM_DEPTH = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 0, 1]], float)  # optical -> link


def expected_color_uv(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Colour pixel (u, v) of every depth pixel of the wall, by hand."""
    v, u = np.mgrid[0 : DEPTH_INTR.height, 0 : DEPTH_INTR.width].astype(float)
    x = (u - DEPTH_INTR.cx_px) / DEPTH_INTR.fx_px * WALL_M
    y = (v - DEPTH_INTR.cy_px) / DEPTH_INTR.fy_px * WALL_M
    p = np.stack([x, y, np.full_like(u, WALL_M)], axis=-1)
    pc = p @ T[:3, :3].T + T[:3, 3]
    return (COLOR_INTR.fx_px * pc[..., 0] / pc[..., 2] + COLOR_INTR.cx_px,
            COLOR_INTR.fy_px * pc[..., 1] / pc[..., 2] + COLOR_INTR.cy_px)


IMAGE = "sensor_msgs/msg/Image"
INFO = "sensor_msgs/msg/CameraInfo"
D = "/device_0/sensor_0"
C = "/device_0/sensor_1"


DEPTH_STAMPS_NS = [1_000_000_000, 1_100_000_000, 1_200_000_000]
COLOR_STAMPS_NS = [1_004_000_000, 1_104_000_000]  # none within 0.05 s of the third depth frame


def scene(
    ros1: bool,
    *,
    depth_topic: str,
    color_topic: str | None,
    depth_encoding: str = "16UC1",
    color_encoding: str = "rgb8",
    extrinsics: str | None = None,
    color_intr=COLOR_INTR,
    bigendian: bool = False,
) -> list[Msg]:
    b = Builder(ros1)
    base = depth_topic.rsplit("/", 1)[0]
    msgs = [Msg(f"{base}/camera_info", INFO, 10, b.camera_info(DEPTH_INTR))]
    for stamp in DEPTH_STAMPS_NS:
        raw = depth_mm()
        if depth_encoding == "32FC1":
            pixels = raw.astype(np.float32) * np.float32(0.001)
            pixels[HOLE] = np.nan
        else:
            pixels = raw
        img = b.image(pixels, depth_encoding, stamp, "camera_depth_optical_frame", bigendian=bigendian)
        msgs.append(Msg(depth_topic, IMAGE, stamp + 2_000_000, img))
    if color_topic is not None:
        cbase = color_topic.rsplit("/", 1)[0]
        msgs.append(Msg(f"{cbase}/camera_info", INFO, 11, b.camera_info(color_intr)))
        rgb = color_rgb()
        pixels = rgb[:, :, ::-1] if color_encoding == "bgr8" else rgb
        for stamp in COLOR_STAMPS_NS:
            img = b.image(pixels, color_encoding, stamp, "camera_color_optical_frame")
            msgs.append(Msg(color_topic, IMAGE, stamp + 2_000_000, img))
    if extrinsics == "tf_static":
        edges = [
            ("camera_link", "camera_depth_optical_frame", T_LINK_FROM_DEPTH),
            ("camera_link", "camera_color_optical_frame", T_LINK_FROM_DEPTH @ np.linalg.inv(T_COLOR_FROM_DEPTH)),
        ]
        msgs.append(Msg("/tf_static", "tf2_msgs/msg/TFMessage", 5, b.tf_static(edges)))
    elif extrinsics == "topic":
        topic = "/camera/camera/extrinsics/depth_to_color"
        msgs.append(Msg(topic, EXTRINSICS_TYPE, 5, b.extrinsics(T_COLOR_FROM_DEPTH)))
    return msgs


def rs_messages(*, drop: tuple[str, ...] = (), units: float = 0.0005) -> list[Msg]:
    """A librealsense-layout bag: 2 depth (raw 4000 x 0.5 mm = 2 m), 1 colour, 2 IR frames, options, tf."""
    b = Builder(True)
    msgs = [
        Msg("/file_version", "std_msgs/msg/UInt32", 1, b.scalar("std_msgs/msg/UInt32", 3)),
        Msg("/device_0/info", "diagnostic_msgs/msg/KeyValue", 1,
            b.t["diagnostic_msgs/msg/KeyValue"](key="Name", value="Test D435")),
        Msg(f"{D}/Depth_0/info/camera_info", INFO, 1, b.camera_info(DEPTH_INTR)),
        Msg(f"{D}/Infrared_1/info/camera_info", INFO, 1, b.camera_info(DEPTH_INTR)),
        Msg(f"{C}/Color_0/info/camera_info", INFO, 1, b.camera_info(COLOR_INTR)),
        Msg(f"{D}/option/Depth Units/value", "std_msgs/msg/Float32", 1, b.scalar("std_msgs/msg/Float32", units)),
        Msg(f"{D}/option/Stereo Baseline/value", "std_msgs/msg/Float32", 1, b.scalar("std_msgs/msg/Float32", 50.0)),
        Msg(f"{D}/Depth_0/tf/0", "geometry_msgs/msg/Transform", 1, b.transform(np.eye(4))),
        Msg(f"{C}/Color_0/tf/0", "geometry_msgs/msg/Transform", 1, b.transform(T_COLOR_FROM_DEPTH)),
    ]
    for k, stamp in enumerate((5_000_000_000, 5_033_333_333)):
        msgs.append(Msg(f"{D}/Depth_0/image/data", IMAGE, 100 + k, b.image(depth_mm() * 2, "mono16", stamp, "0")))
        ir = np.full(DEPTH_INTR.shape, 40 + k, np.uint8)
        msgs.append(Msg(f"{D}/Infrared_1/image/data", IMAGE, 101 + k, b.image(ir, "mono8", stamp + 1000, "0")))
    msgs.append(Msg(f"{C}/Color_0/image/data", IMAGE, 103, b.image(color_rgb(), "rgb8", 5_030_000_000, "0")))
    return [m for m in msgs if not any(m.topic.startswith(prefix) for prefix in drop)]


def write_tum(root: Path, *, n: int = 4, rgb_offset_s: float = 0.01, assoc: bool = False, gt: bool = True) -> None:
    """n frames at t = 100 + 0.1 k s: depth raw = 5000 * (1 + 0.1 k) (TUM factor), rgb = k * 10."""
    (root / "depth").mkdir(parents=True)
    (root / "rgb").mkdir()
    depth_lines, rgb_lines, assoc_lines = ["# depth maps"], ["# color images"], []
    for k in range(n):
        t = 100.0 + 0.1 * k
        raw = np.full((24, 32), round(5000 * (1.0 + 0.1 * k)), np.uint16)
        raw[0, 0] = 0  # a hole
        cv2.imwrite(str(root / "depth" / f"{t:.6f}.png"), raw)
        cv2.imwrite(str(root / "rgb" / f"{t + rgb_offset_s:.6f}.png"), np.full((24, 32, 3), (k * 10, 0, 255), np.uint8))
        depth_lines.append(f"{t:.6f} depth/{t:.6f}.png")
        rgb_lines.append(f"{t + rgb_offset_s:.6f} rgb/{t + rgb_offset_s:.6f}.png")
        assoc_lines.append(f"{t + rgb_offset_s:.6f} rgb/{t + rgb_offset_s:.6f}.png {t:.6f} depth/{t:.6f}.png")
    (root / "depth.txt").write_text("\n".join(depth_lines) + "\n")
    (root / "rgb.txt").write_text("\n".join(rgb_lines) + "\n")
    if assoc:
        (root / "associations.txt").write_text("\n".join(assoc_lines) + "\n")
    if gt:
        # poses every 0.05 s from t = 100.05: x = t - 100 m, yaw = 10 (t - 100) rad; frame 0 (t = 100) is before
        rows = ["# timestamp tx ty tz qx qy qz qw"]
        for j in range(1, 2 * n):
            t = 100.0 + 0.05 * j
            q = Rotation.from_euler("z", 10 * (t - 100)).as_quat()
            rows.append(f"{t:.4f} {t - 100:.4f} 0 1.5 {q[0]:.9f} {q[1]:.9f} {q[2]:.9f} {q[3]:.9f}")
        (root / "groundtruth.txt").write_text("\n".join(rows) + "\n")
    (root / "camera_intrinsics.yaml").write_text("fx: 50\nfy: 50\ncx: 15.5\ncy: 11.5\nwidth: 32\nheight: 24\n")


def write_exr(path: Path, depth_m: np.ndarray) -> None:
    rgb = np.repeat(depth_m.astype(np.float16)[:, :, None], 3, axis=2)
    OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, {"RGB": rgb}).write(str(path))


def write_cleargrasp(root: Path) -> None:
    root.mkdir()
    depth = np.full((24, 32), 0.75, np.float32)
    depth[5:10, 5:10] = 0.0
    write_exr(root / "000000001-transparent-depth-img.exr", depth)
    write_exr(root / "000000001-opaque-depth-img.exr", np.full((24, 32), 0.7, np.float32))
    cv2.imwrite(str(root / "000000001-transparent-rgb-img.jpg"), np.zeros((24, 32, 3), np.uint8))
    mask = np.zeros((24, 32), np.uint8)
    mask[4:12, 4:12] = 255
    cv2.imwrite(str(root / "000000001-mask.png"), mask)
    (root / "camera_intrinsics.yaml").write_text("fx: 50\nfy: 50\ncx: 15.5\ncy: 11.5\nxres: 32\nyres: 24\n")
