"""ROS 1 / ROS 2 (.db3, .mcap) bags written with rosbags in tmp_path, read back as Frames; their errors."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from real_helpers import (
    COLOR_INTR,
    COLOR_STAMPS_NS,
    DEPTH_INTR,
    DEPTH_STAMPS_NS,
    HOLE,
    IMAGE,
    T_COLOR_FROM_DEPTH,
    Builder,
    Msg,
    color_rgb,
    depth_mm,
    expected_color_uv,
    scene,
    write_bag,
)

from glaresim.errors import ReaderError
from glaresim.real import RosBagReader, detect_format, open_recording


def check_depth(frames: list, *, hole_value: float = 0.0) -> None:
    assert len(frames) == 3
    for i, frame in enumerate(frames):
        assert frame.depth_m.dtype == np.float32 and frame.shape == DEPTH_INTR.shape
        expected = np.full(DEPTH_INTR.shape, np.float32(2000) * np.float32(0.001), np.float32)
        expected[HOLE] = hole_value
        np.testing.assert_allclose(frame.depth_m, expected, rtol=1e-6)
        assert frame.intrinsics == DEPTH_INTR
        np.testing.assert_array_equal(frame.T_world_from_camera, np.eye(4))
        assert frame.meta["stamp_ns"] == DEPTH_STAMPS_NS[i]
        assert frame.timestamp_s == pytest.approx(DEPTH_STAMPS_NS[i] * 1e-9, abs=1e-12)
        assert frame.meta["frame_index"] == i
    assert frames[2].rgb is None and frames[2].meta["rgb_topic"] is None


def test_ros1_aligned_depth_round_trip(tmp_path: Path) -> None:
    msgs = scene(True, depth_topic="/camera/aligned_depth_to_color/image_raw", color_topic="/camera/color/image_raw",
                 color_intr=DEPTH_INTR)
    path = write_bag(tmp_path / "aligned.bag", "ros1", msgs)
    assert detect_format(path) == "ros1"
    with open_recording(path) as source:
        assert len(source) == 3 and source.extrinsics_source == "aligned"
        frames = list(source)
    check_depth(frames)
    for frame, stamp in zip(frames[:2], COLOR_STAMPS_NS, strict=True):
        np.testing.assert_array_equal(frame.rgb, color_rgb())  # aligned topic: pixel for pixel
        assert frame.meta["rgb_dt_s"] == pytest.approx((stamp - frame.meta["stamp_ns"]) * 1e-9)
        assert frame.meta["source"] == str(path) and frame.meta["topic"] == "/camera/aligned_depth_to_color/image_raw"


def test_ros2_db3_float_depth_tf_static_alignment(tmp_path: Path) -> None:
    msgs = scene(False, depth_topic="/camera/camera/depth/image_rect_raw", color_topic="/camera/camera/color/image_raw",
                 depth_encoding="32FC1", extrinsics="tf_static")
    path = write_bag(tmp_path / "bag_db3", "db3", msgs)
    assert detect_format(path) == "ros2"
    with open_recording(path, interpolation="bilinear") as source:
        assert source.extrinsics_source == "/tf_static"
        np.testing.assert_allclose(source.T_color_from_depth, T_COLOR_FROM_DEPTH, atol=1e-9)
        frames = list(source)
    check_depth(frames)  # NaN holes read 0
    u, v = expected_color_uv(T_COLOR_FROM_DEPTH)
    inside = (u >= -0.5) & (u < COLOR_INTR.width - 0.5) & (v >= -0.5) & (v < COLOR_INTR.height - 0.5)
    inside[HOLE] = False
    rgb = frames[0].rgb
    assert 0.5 < inside.mean() < 0.95  # the colour camera sees part of the wall only: both cases tested
    np.testing.assert_array_equal(rgb[..., 2], np.where(inside, 200, 0))
    # bilinear sampling of R = u + 50 reproduces the projected coordinate up to rounding (clamped at edges)
    uc = np.clip(u, 0, COLOR_INTR.width - 1)
    assert np.max(np.abs(rgb[..., 0][inside] - (uc[inside] + 50))) <= 0.5 + 1e-6
    vc = np.clip(v, 0, COLOR_INTR.height - 1)
    assert np.max(np.abs(rgb[..., 1][inside] - (vc[inside] + 50))) <= 0.5 + 1e-6


def test_ros2_mcap_bgr_bigendian_extrinsics_topic(tmp_path: Path) -> None:
    msgs = scene(False, depth_topic="/camera/camera/depth/image_rect_raw", color_topic="/camera/camera/color/image_raw",
                 color_encoding="bgr8", extrinsics="topic", bigendian=True)
    path = write_bag(tmp_path / "bag_mcap", "mcap", msgs)
    assert path.suffix == ".mcap" and detect_format(path) == "ros2"
    with RosBagReader(path, interpolation="nearest") as source:
        assert source.extrinsics_source == "/camera/camera/extrinsics/depth_to_color"
        np.testing.assert_allclose(source.T_color_from_depth, T_COLOR_FROM_DEPTH, atol=1e-12)
        frames = list(source)
    check_depth(frames)
    u, v = expected_color_uv(T_COLOR_FROM_DEPTH)
    inside = (u >= -0.5) & (u < COLOR_INTR.width - 0.5) & (v >= -0.5) & (v < COLOR_INTR.height - 0.5)
    inside[HOLE] = False
    rgb = frames[1].rgb
    np.testing.assert_array_equal(rgb[..., 2], np.where(inside, 200, 0))  # bgr8 decoded as RGB
    np.testing.assert_array_equal(rgb[..., 0][inside], np.floor(u[inside] + 0.5) + 50)  # nearest pixel centre
    np.testing.assert_array_equal(rgb[..., 1][inside], np.floor(v[inside] + 0.5) + 50)


def test_topic_options_and_no_rgb(tmp_path: Path) -> None:
    msgs = scene(True, depth_topic="/robot/depth/image", color_topic=None)
    path = write_bag(tmp_path / "custom.bag", "ros1", msgs)
    with open_recording(path, depth_topic="/robot/depth/image", depth_units_m=0.0005) as source:
        frames = list(source)
    np.testing.assert_allclose(frames[0].depth_m[0, 0], 1.0, rtol=1e-6)  # 2000 units x 0.5 mm
    assert all(f.rgb is None for f in frames)


# -- errors -----------------------------------------------------------------------------------------------
def test_truncated_bags_name_the_file(tmp_path: Path) -> None:
    msgs = scene(True, depth_topic="/camera/depth/image_rect_raw", color_topic=None)
    path = write_bag(tmp_path / "t.bag", "ros1", msgs)
    data = path.read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(ReaderError, match=r"cut\.bag: Could not open the ROS 1 bag") as info:
        open_recording(cut).open()
    assert info.value.path == cut
    with pytest.raises(ReaderError, match=r"cut\.bag: Could not open the ROS 1 bag \(AnyReaderError: Bag index"):
        RosBagReader(cut).open()
    mcap = write_bag(tmp_path / "m", "mcap", scene(False, depth_topic="/camera/depth/image_rect_raw", color_topic=None))
    cut2 = tmp_path / "cut.mcap"
    cut2.write_bytes(mcap.read_bytes()[:2000])
    with pytest.raises(ReaderError, match=r"cut\.mcap: Could not (open|read) the (ROS 2 )?bag"):
        with open_recording(cut2) as source:
            list(source)


def test_one_corrupted_byte(tmp_path: Path) -> None:
    msgs = scene(True, depth_topic="/camera/depth/image_rect_raw", color_topic=None)
    path = write_bag(tmp_path / "t.bag", "ros1", msgs)
    data = path.read_bytes()
    # the op code of the second depth image's record (records: camera_info, image 0, image 1, image 2)
    offsets = [m.start() for m in re.finditer(b"op=\x02", data)]
    assert len(offsets) == 4
    bad = bytearray(data)
    bad[offsets[2] + 3] = 0x07
    path.write_bytes(bytes(bad))
    with RosBagReader(path) as source:
        frames = source.frames()
        assert next(frames).meta["frame_index"] == 0  # streaming: what precedes the damage is read
        with pytest.raises(ReaderError, match=r"t\.bag: Could not read the bag after message 0 of "
                           r"'/camera/depth/image_rect_raw' \(AssertionError: a record does not match"):
            next(frames)
    # one byte of the encoding string: 16UC1 -> 16UC9
    bad = bytearray(data)
    at = data.find(b"16UC1")
    bad[at + 4] = ord("9")
    path.write_bytes(bytes(bad))
    with pytest.raises(ReaderError, match=r"frame 0: Depth image has encoding '16UC9'; expected one of 16UC1"):
        with RosBagReader(path) as source:
            list(source)


def test_missing_depth_topic(tmp_path: Path) -> None:
    path = write_bag(tmp_path / "x.bag", "ros1", scene(True, depth_topic="/other/depth/image", color_topic=None))
    with pytest.raises(ReaderError, match=r"x\.bag: key '/camera/camera/depth/image_rect_raw': No depth topic found"):
        open_recording(path).open()
    with pytest.raises(ReaderError, match=r"key '/nope': Topic not in the bag \(image topics: /other/depth/image\)"):
        open_recording(path, depth_topic="/nope").open()


def test_missing_camera_info(tmp_path: Path) -> None:
    msgs = [m for m in scene(True, depth_topic="/camera/depth/image_rect_raw", color_topic=None)
            if not m.topic.endswith("camera_info")]
    path = write_bag(tmp_path / "noinfo.bag", "ros1", msgs)
    with pytest.raises(ReaderError, match=r"key '/camera/depth/camera_info': Missing the camera_info"):
        open_recording(path).open()


def test_wrong_depth_and_colour_encodings(tmp_path: Path) -> None:
    msgs = scene(False, depth_topic="/camera/depth/image_rect_raw", color_topic=None)
    b = Builder(False)
    msgs[1] = Msg(msgs[1].topic, IMAGE, msgs[1].time_ns, b.image(depth_mm().astype(np.uint8), "mono8", 1))
    path = write_bag(tmp_path / "enc", "db3", msgs)
    pattern = r"key '/camera/depth/image_rect_raw': frame 0: Depth image has encoding 'mono8'"
    with pytest.raises(ReaderError, match=pattern):
        with open_recording(path) as source:
            list(source)
    msgs = scene(False, depth_topic="/camera/depth/image_rect_raw", color_topic="/camera/color/image_raw",
                 color_encoding="rgb8", extrinsics="topic")
    bad = next(i for i, m in enumerate(msgs) if m.topic == "/camera/color/image_raw")
    msgs[bad] = Msg(msgs[bad].topic, IMAGE, msgs[bad].time_ns, b.image(depth_mm(), "16UC1", COLOR_STAMPS_NS[0]))
    path = write_bag(tmp_path / "enc2", "db3", msgs)
    with pytest.raises(ReaderError, match=r"key '/camera/color/image_raw': frame 0: Colour image has encoding '16UC1'"):
        with open_recording(path) as source:
            list(source)


def test_size_mismatches(tmp_path: Path) -> None:
    b = Builder(True)
    msgs = scene(True, depth_topic="/camera/depth/image_rect_raw", color_topic=None)
    small = depth_mm()[:30]
    msgs[2] = Msg(msgs[2].topic, IMAGE, msgs[2].time_ns, b.image(small, "16UC1", DEPTH_STAMPS_NS[1]))
    path = write_bag(tmp_path / "size.bag", "ros1", msgs)
    with pytest.raises(ReaderError, match=r"frame 1: Depth image is 80x30 but its camera info says 80x60"):
        with open_recording(path) as source:
            list(source)
    msgs = scene(True, depth_topic="/camera/depth/image_rect_raw", color_topic=None)
    img = b.image(depth_mm(), "16UC1", DEPTH_STAMPS_NS[0])
    img.data = img.data[:-7]  # a truncated data field
    msgs[1] = Msg(msgs[1].topic, IMAGE, msgs[1].time_ns, img)
    path = write_bag(tmp_path / "data.bag", "ros1", msgs)
    with pytest.raises(ReaderError, match=r"frame 0: Image data has 9593 bytes, expected step x height = 160 x 60"):
        with open_recording(path) as source:
            list(source)
    msgs[1] = Msg(msgs[1].topic, IMAGE, msgs[1].time_ns, b.image(depth_mm(), "16UC1", 0, step=100))
    path = write_bag(tmp_path / "step.bag", "ros1", msgs)
    with pytest.raises(ReaderError, match=r"frame 0: Image step 100 bytes is shorter than a row"):
        with open_recording(path) as source:
            list(source)


def test_colour_without_extrinsics(tmp_path: Path) -> None:
    msgs = scene(False, depth_topic="/camera/depth/image_rect_raw", color_topic="/camera/color/image_raw")
    path = write_bag(tmp_path / "noext", "db3", msgs)
    with pytest.raises(ReaderError, match=r"key '/camera/color/image_raw': No depth-to-colour extrinsics"):
        open_recording(path).open()
    assert RosBagReader(path).format_name == "ros2" and RosBagReader(tmp_path / "x.bag").format_name == "ros1"
    with open_recording(path, T_color_from_depth=T_COLOR_FROM_DEPTH) as source:  # the fix the message names
        assert source.extrinsics_source == "option" and next(iter(source)).rgb is not None
    with open_recording(path, rgb_topic=None) as source:
        assert next(iter(source)).rgb is None


def test_detect_format_errors(tmp_path: Path) -> None:
    with pytest.raises(ReaderError, match=r"missing\.bag: Recording does not exist"):
        detect_format(tmp_path / "missing.bag")
    fake = tmp_path / "fake.bag"
    fake.write_bytes(b"#ROSBAG V1.2\nxxxx")
    with pytest.raises(ReaderError, match=r"fake\.bag: Not a rosbag v1 file"):
        detect_format(fake)
    other = tmp_path / "x.txt"
    other.write_text("x")
    with pytest.raises(ReaderError, match=r"Unrecognised recording file type '\.txt'"):
        detect_format(other)
    with pytest.raises(ReaderError, match=r"Unrecognised recording folder"):
        detect_format(tmp_path)
    msgs = scene(True, depth_topic="/camera/depth/image_rect_raw", color_topic=None)
    path = write_bag(tmp_path / "ok.bag", "ros1", msgs)
    with pytest.raises(ReaderError, match=r"key 'options': Bad option for the ros1 reader"):
        open_recording(path, depth_factor=5000)
    with pytest.raises(ReaderError, match=r"key 'format': Unknown recording format 'hdf5'"):
        open_recording(path, format="hdf5")
