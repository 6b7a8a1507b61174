"""The remaining documented reader errors, each from a small file made in tmp_path (one test per message)."""

from __future__ import annotations

import struct
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import OpenEXR
import pytest
from real_helpers import (
    IMAGE,
    Builder,
    Msg,
    rs_messages,
    scene,
    write_bag,
    write_cleargrasp,
    write_tum,
)

from glaresim.errors import ReaderError
from glaresim.frame import Intrinsics
from glaresim.real import (
    READERS,
    ClearGraspReader,
    FrameSource,
    RealSenseBagReader,
    RosBagReader,
    TumFolderReader,
    open_recording,
)
from glaresim.real.folders import read_depth_exr, read_intrinsics_yaml, read_rgb
from glaresim.real.messages import decode_image, intrinsics_from_camera_info


def ros1_bag(tmp_path: Path, name: str = "a.bag", **kwargs: object) -> Path:
    msgs = scene(True, depth_topic="/camera/depth/image_rect_raw", color_topic=None, **kwargs)
    return write_bag(tmp_path / name, "ros1", msgs)


def test_every_reader_is_a_frame_source(tmp_path: Path) -> None:
    path = ros1_bag(tmp_path)
    for cls in set(READERS.values()):
        assert isinstance(cls(path), FrameSource)


def test_message_that_does_not_deserialise(tmp_path: Path) -> None:
    path = ros1_bag(tmp_path)
    data = bytearray(path.read_bytes())
    at = data.find(b"16UC1")
    data[at - 4 : at] = struct.pack("<I", 0xFFFF)  # the encoding string's length prefix
    path.write_bytes(bytes(data))
    with pytest.raises(ReaderError, match=r"frame 0: Could not deserialise sensor_msgs/msg/Image \(AnyReaderError: "
                       r"Invalid string length 65535"):
        with RosBagReader(path) as source:
            list(source)


def test_bag_missing_or_not_open(tmp_path: Path) -> None:
    with pytest.raises(ReaderError, match=r"none\.bag: Recording does not exist"):
        RosBagReader(tmp_path / "none.bag").open()
    reader = RosBagReader(ros1_bag(tmp_path))
    with pytest.raises(ReaderError, match=r"Recording is not open \(use it as a context manager\)"):
        list(reader.frames())


def test_camera_info_problems() -> None:
    msg = SimpleNamespace(k=np.zeros(9), width=80, height=60)  # an uncalibrated camera publishes K = 0
    with pytest.raises(ReaderError, match=r"x\.bag: key '/ci': CameraInfo does not describe a pinhole camera"):
        intrinsics_from_camera_info(msg, path="x.bag", topic="/ci")
    with pytest.raises(ReaderError, match=r"key '/ci': CameraInfo K has 4 values, expected 9"):
        intrinsics_from_camera_info(SimpleNamespace(K=np.ones(4), width=1, height=1), path="x.bag", topic="/ci")


def test_image_without_pixels() -> None:
    msg = SimpleNamespace(encoding="mono8", height=0, width=3, step=3, is_bigendian=0, data=np.zeros(0, np.uint8))
    with pytest.raises(ReaderError, match=r"key '/i': frame 2: Image has no pixels \(3x0\)"):
        decode_image(msg, path="x.bag", topic="/i", frame=2)


def test_reader_options_are_checked(tmp_path: Path) -> None:
    path = ros1_bag(tmp_path)
    with pytest.raises(ReaderError, match=r"key 'interpolation': interpolation must be one of"):
        RosBagReader(path, interpolation="cubic")  # type: ignore[arg-type]
    with pytest.raises(ReaderError, match=r"key 'stamp': stamp must be 'header' or 'bag'"):
        RealSenseBagReader(path, stamp="wall")  # type: ignore[arg-type]
    with pytest.raises(ReaderError, match=r"key 'depth_units_m': depth_units_m must be positive"):
        RosBagReader(path, depth_units_m=0.0)
    with pytest.raises(ReaderError, match=r"key 'depth_factor': depth_factor must be positive"):
        TumFolderReader(tmp_path, depth_factor=-1)


def test_topic_of_the_wrong_type(tmp_path: Path) -> None:
    b = Builder(True)
    msgs = scene(True, depth_topic="/camera/depth/image_rect_raw", color_topic=None)
    msgs.append(Msg("/camera/color/image_raw", "std_msgs/msg/Float32", 3, b.scalar("std_msgs/msg/Float32", 1.0)))
    path = write_bag(tmp_path / "w.bag", "ros1", msgs)
    with pytest.raises(ReaderError, match=r"key '/camera/color/image_raw': Topic has type std_msgs/msg/Float32"):
        RosBagReader(path).open()


def test_librealsense_layout_errors(tmp_path: Path) -> None:
    path = write_bag(tmp_path / "rs.bag", "ros1", rs_messages(units=0.0))
    with pytest.raises(ReaderError, match=r"Depth Units/value': Depth units must be positive, got 0.0 m"):
        RealSenseBagReader(path).open()
    path = write_bag(tmp_path / "rs2.bag", "ros1", rs_messages())
    with pytest.raises(ReaderError, match=r"key 'Color_1/image/data': No Color_1 image topic in this librealsense bag"):
        RealSenseBagReader(path, color_stream="Color_1").open()
    msgs = rs_messages()
    b = Builder(True)
    i = next(i for i, m in enumerate(msgs) if m.topic.endswith("Infrared_1/image/data"))
    rgb_ir = b.image(np.zeros((60, 80, 3), np.uint8), "rgb8", 5_000_001_000)
    msgs[i] = Msg(msgs[i].topic, IMAGE, msgs[i].time_ns, rgb_ir)
    path = write_bag(tmp_path / "rs3.bag", "ros1", msgs)
    with pytest.raises(ReaderError, match=r"Infrared_1/image/data': frame 0: Infrared image must be mono8 or mono16"):
        with RealSenseBagReader(path) as source:
            list(source)


def test_librealsense_bad_extrinsics(tmp_path: Path) -> None:
    msgs = rs_messages()
    b = Builder(True)
    i = next(i for i, m in enumerate(msgs) if m.topic == "/device_0/sensor_1/Color_0/tf/0")
    zero = b.t["geometry_msgs/msg/Transform"](
        translation=b.t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
        rotation=b.t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=0.0),
    )
    msgs[i] = Msg(msgs[i].topic, msgs[i].msgtype, 1, zero)
    path = write_bag(tmp_path / "rs.bag", "ros1", msgs)
    with pytest.raises(ReaderError, match=r"Color_0/tf/0': Extrinsics are not a rigid transform: quaternion"):
        RealSenseBagReader(path).open()
    msgs[i] = Msg(msgs[i].topic, "std_msgs/msg/Float32", 1, b.scalar("std_msgs/msg/Float32", 1.0))
    path = write_bag(tmp_path / "rs2.bag", "ros1", msgs)
    with pytest.raises(ReaderError, match=r"Color_0/tf/0': Extrinsics topic has no geometry_msgs/Transform message"):
        RealSenseBagReader(path).open()


def test_ros_extrinsics_topic_not_rigid(tmp_path: Path) -> None:
    msgs = scene(False, depth_topic="/camera/depth/image_rect_raw", color_topic="/camera/color/image_raw")
    b = Builder(False)
    bad = np.diag([1.0, 1.0, -1.0, 1.0])  # a reflection
    msgs.append(Msg("/camera/extrinsics/depth_to_color", "realsense2_camera_msgs/msg/Extrinsics", 5, b.extrinsics(bad)))
    path = write_bag(tmp_path / "ext", "db3", msgs)
    pattern = r"key '/camera/extrinsics/depth_to_color': depth_to_color extrinsics is not rigid"
    with pytest.raises(ReaderError, match=pattern):
        RosBagReader(path).open()
    with RosBagReader(next(path.glob("*.db3")), rgb_topic=None) as source:  # a bare .db3 file opens too
        assert len(list(source)) == 3


def test_folder_file_errors(tmp_path: Path) -> None:
    with pytest.raises(ReaderError, match=r"no\.exr: frame 4: Depth EXR is missing"):
        read_depth_exr(tmp_path / "no.exr", frame=4)
    with pytest.raises(ReaderError, match=r"no\.jpg: frame 1: Colour image is missing or cannot be decoded"):
        read_rgb(tmp_path / "no.jpg", frame=1)
    two = tmp_path / "two.exr"
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    OpenEXR.File(header, {"A": np.zeros((2, 2), np.float32), "B": np.zeros((2, 2), np.float32)}).write(str(two))
    with pytest.raises(ReaderError, match=r"two\.exr: Depth EXR has channels \['A', 'B'\]"):
        read_depth_exr(two)
    bad_yaml = tmp_path / "i.yaml"
    bad_yaml.write_text("fx: [1, 2\n")
    with pytest.raises(ReaderError, match=r"i\.yaml: Intrinsics file cannot be read \((ScannerError|ParserError)"):
        read_intrinsics_yaml(bad_yaml)
    bad_yaml.write_text("- 1\n- 2\n")
    with pytest.raises(ReaderError, match=r"i\.yaml: Intrinsics file must be a YAML mapping"):
        read_intrinsics_yaml(bad_yaml)
    bad_yaml.write_text("fx: -5\nfy: 5\ncx: 1\ncy: 1\nwidth: 4\nheight: 4\n")
    with pytest.raises(ReaderError, match=r"i\.yaml: Intrinsics are invalid: Intrinsics focal lengths must be"):
        read_intrinsics_yaml(bad_yaml)


def test_tum_list_errors(tmp_path: Path) -> None:
    write_tum(tmp_path / "s")
    gt = tmp_path / "s" / "groundtruth.txt"
    gt.write_text("100.05 0 0 0 0 0 0 x\n")
    with pytest.raises(ReaderError, match=r"groundtruth\.txt: groundtruth\.txt has a malformed pose"):
        TumFolderReader(tmp_path / "s").open()
    with pytest.raises(ReaderError, match=r"assoc\.txt: Associations file does not exist"):
        TumFolderReader(tmp_path / "s", associations="assoc.txt", poses=False).open()


def test_cleargrasp_errors(tmp_path: Path) -> None:
    root = tmp_path / "cg"
    write_cleargrasp(root)
    with pytest.raises(ReaderError, match=r"cg: Reader is not open"):
        list(ClearGraspReader(root).frames())
    (root / "000000001-mask.png").write_bytes(b"not a png")
    with pytest.raises(ReaderError, match=r"000000001-mask\.png: frame 0: Object mask cannot be decoded"):
        list(ClearGraspReader(root).__enter__())
    cv2.imwrite(str(root / "000000001-mask.png"), np.zeros((24, 32), np.uint8))
    (root / "000000001-transparent-rgb-img.jpg").unlink()
    with pytest.raises(ReaderError, match=r"transparent-rgb-img\.jpg: frame 0: Colour image is missing"):
        list(ClearGraspReader(root).__enter__())
    cv2.imwrite(str(root / "000000001-transparent-rgb-img.jpg"), np.zeros((24, 32, 3), np.uint8))
    with ClearGraspReader(root, intrinsics=Intrinsics(50, 50, 15.5, 11.5, 32, 24)) as source:
        assert len(list(source)) == 1
    assert open_recording(root).format_name == "cleargrasp"
