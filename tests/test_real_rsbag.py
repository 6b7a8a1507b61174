"""librealsense .bag files: the shared real D435 recording, and librealsense-layout bags written in tmp_path."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from real_helpers import (
    COLOR_INTR,
    DEPTH_INTR,
    HOLE,
    IMAGE,
    T_COLOR_FROM_DEPTH,
    Builder,
    C,
    D,
    Msg,
    expected_color_uv,
    rs_messages,
    write_bag,
)

from glaresim.errors import ReaderError
from glaresim.labels import compute_labels
from glaresim.real import RealSenseBagReader, detect_format, open_recording

SHARED_BAG = (
    Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "librealsense-d435-bag"
    / "single_depth_color_640x480.bag"
)


def shared_bag() -> Path:
    if not SHARED_BAG.is_file():
        pytest.skip(f"shared librealsense bag not found at {SHARED_BAG} (needs ../shared/data/real)")
    return SHARED_BAG


def test_shared_librealsense_bag_reads_as_its_readme_states() -> None:
    path = shared_bag()
    assert detect_format(path) == "realsense-bag"
    with open_recording(path) as source:
        assert isinstance(source, RealSenseBagReader)
        assert len(source) == 2
        assert source.depth_units_m == pytest.approx(0.001, rel=1e-6)
        assert source.baseline_m == pytest.approx(0.05017, abs=5e-6)
        intr = source.intrinsics["depth"]
        assert (intr.width, intr.height) == (640, 480)
        assert intr.fx_px == pytest.approx(390.43, abs=0.005) and intr.fy_px == pytest.approx(390.43, abs=0.005)
        assert intr.cx_px == pytest.approx(331.39, abs=0.005) and intr.cy_px == pytest.approx(242.19, abs=0.005)
        assert source.intrinsics["rgb"].shape == (480, 640)
        assert source._bag.message_count(source.streams["rgb"]) == 1  # one colour frame
        # depth-to-colour extrinsics: ~14.3 mm along +x (DESIGN.md's real unit), a small rotation
        T = source.T_color_from_depth
        assert np.linalg.norm(T[:3, 3]) == pytest.approx(0.01433, abs=5e-5) and T[0, 3] > 0.014
        assert source.device_info["Name"] == "Intel RealSense D435"
        frames = list(source)
    assert len(frames) == 2
    for i, frame in enumerate(frames):
        assert frame.shape == (480, 640) and frame.depth_m.dtype == np.float32
        hole = float(np.mean(frame.depth_m == 0))
        assert hole == pytest.approx(0.067, abs=0.0005)  # README: 6.7 % per depth frame
        labels_hole = compute_labels(frame.depth_m, frame.depth_m).hole.mean()
        assert labels_hole == pytest.approx(hole, abs=0.002)  # HR as the metrics define it (range 0.17-10 m)
        assert frame.meta["frame_index"] == i and frame.meta["topic"] == f"{D}/Depth_0/image/data"
        assert json.loads(json.dumps(frame.meta))["source"] == str(path)  # provenance is JSON-serialisable
    assert frames[0].timestamp_s == pytest.approx(360.815089) and frames[1].timestamp_s == pytest.approx(360.981765)
    # the single colour frame (t = 360.713523 s) lies within one frame period (1/6 s) of the first depth frame only
    assert frames[0].rgb is not None and frames[1].rgb is None
    assert frames[0].meta["rgb_dt_s"] == pytest.approx(-0.101566, abs=1e-6)
    # colour lands where depth exists and the colour camera (narrower field) sees it
    has_rgb = frames[0].rgb.any(axis=-1)
    assert not np.any(has_rgb & (frames[0].depth_m == 0))
    assert 0.3 < has_rgb.mean() < 0.5  # ~ (613/390)^-2 of the depth field, minus holes


def test_truncated_shared_bag(tmp_path: Path) -> None:
    cut = tmp_path / "cut.bag"
    cut.write_bytes(shared_bag().read_bytes()[:600_000])
    with pytest.raises(ReaderError, match=r"cut\.bag: Could not open the ROS 1 bag"):
        RealSenseBagReader(cut).open()


def test_librealsense_layout_round_trip(tmp_path: Path) -> None:
    path = write_bag(tmp_path / "rs.bag", "ros1", rs_messages())
    assert detect_format(path) == "realsense-bag"
    with open_recording(path, interpolation="nearest") as source:
        assert source.depth_units_m == pytest.approx(0.0005)
        assert source.sync_tolerance_s == pytest.approx(0.05)  # no StreamInfo fps recorded
        np.testing.assert_allclose(source.T_color_from_depth, T_COLOR_FROM_DEPTH, atol=1e-7)
        frames = list(source)
    assert len(frames) == 2
    expected = np.full(DEPTH_INTR.shape, 2.0, np.float32)
    expected[HOLE] = 0
    for k, frame in enumerate(frames):
        np.testing.assert_allclose(frame.depth_m, expected, rtol=1e-6)  # units from the recording
        np.testing.assert_array_equal(frame.ir_left, np.full(DEPTH_INTR.shape, 40 + k, np.uint8))
        assert frame.ir_right is None and frame.rgb is not None  # colour 30 ms / 3.3 ms away: both within 50 ms
        assert frame.meta["baseline_m"] == pytest.approx(0.05) and frame.meta["device"]["Name"] == "Test D435"
    u, v = expected_color_uv(T_COLOR_FROM_DEPTH)
    inside = (u >= -0.5) & (u < COLOR_INTR.width - 0.5) & (v >= -0.5) & (v < COLOR_INTR.height - 0.5)
    inside[HOLE] = False
    np.testing.assert_array_equal(frames[1].rgb[..., 2], np.where(inside, 200, 0))
    np.testing.assert_array_equal(frames[1].rgb[..., 0][inside], np.floor(u[inside] + 0.5) + 50)


@pytest.mark.parametrize(
    ("drop", "pattern"),
    [
        ((f"{D}/Depth_0",), r"key '/device_0/sensor_0/Depth_0/image/data': No Depth_0 image topic in this"),
        ((f"{D}/option/Depth Units",), r"key '/device_0/sensor_0/option/Depth Units/value': Missing the Depth Units"),
        ((f"{D}/Depth_0/info/camera_info",), r"key '/device_0/sensor_0/Depth_0/info/camera_info': Missing camera_info"),
        ((f"{C}/Color_0/tf",), r"key '/device_0/sensor_1/Color_0/tf/0': Missing the stream's extrinsics"),
    ],
)
def test_librealsense_missing_topics(tmp_path: Path, drop: tuple[str, ...], pattern: str) -> None:
    path = write_bag(tmp_path / "rs.bag", "ros1", rs_messages(drop=drop))
    with pytest.raises(ReaderError, match=r"rs\.bag: " + pattern):
        RealSenseBagReader(path).open()


def test_librealsense_options_fix_missing_topics(tmp_path: Path) -> None:
    path = write_bag(tmp_path / "rs.bag", "ros1", rs_messages(drop=(f"{D}/option/Depth Units", f"{C}/Color_0/tf")))
    with RealSenseBagReader(path, depth_units_m=0.00025, T_color_from_depth=np.eye(4), infrared=False) as source:
        frame = next(iter(source))
    assert frame.depth_m[0, 0] == pytest.approx(1.0) and frame.ir_left is None
    with RealSenseBagReader(path, depth_units_m=0.001, color_stream=None) as source:
        assert next(iter(source)).rgb is None


def test_librealsense_bad_ir_encoding(tmp_path: Path) -> None:
    msgs = rs_messages()
    b = Builder(True)
    i = next(i for i, m in enumerate(msgs) if m.topic.endswith("Infrared_1/image/data"))
    yuv = b.image(np.zeros((60, 80, 2), np.uint8), "yuv422", 5_000_001_000)
    msgs[i] = Msg(msgs[i].topic, IMAGE, msgs[i].time_ns, yuv)
    path = write_bag(tmp_path / "rs.bag", "ros1", msgs)
    with pytest.raises(ReaderError, match=r"Infrared_1/image/data': frame 0: Unsupported image encoding 'yuv422'"):
        with RealSenseBagReader(path) as source:
            list(source)
