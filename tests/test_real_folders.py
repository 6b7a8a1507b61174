"""Folder readers: TUM-style folders written in tmp_path, and the shared ClearGrasp D435 frames."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from real_helpers import write_cleargrasp, write_exr, write_tum
from scipy.spatial.transform import Rotation

from glaresim.errors import ReaderError
from glaresim.frame import Intrinsics
from glaresim.real import (
    ClearGraspReader,
    TumFolderReader,
    detect_format,
    frame_stats,
    open_recording,
    with_reference,
)

CLEARGRASP = Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "cleargrasp-d435"
SMALL = Intrinsics(50.0, 50.0, 15.5, 11.5, 32, 24)


def test_tum_folder_depth_rgb_and_poses(tmp_path: Path) -> None:
    write_tum(tmp_path / "seq")
    assert detect_format(tmp_path / "seq") == "tum"
    with open_recording(tmp_path / "seq") as source:
        assert len(source) == 4 and source.intrinsics == SMALL
        frames = list(source)
        assert source.skipped_no_pose == 1  # t = 100.0 is before the first ground-truth pose
    assert [f.meta["frame_index"] for f in frames] == [1, 2, 3]
    for frame in frames:
        k = frame.meta["frame_index"]
        expected = np.full((24, 32), round(5000 * (1.0 + 0.1 * k)) / 5000, np.float32)
        expected[0, 0] = 0
        np.testing.assert_allclose(frame.depth_m, expected, rtol=1e-6)
        assert frame.timestamp_s == pytest.approx(100.0 + 0.1 * k)
        assert frame.rgb is not None and frame.rgb[0, 0].tolist() == [255, 0, k * 10]  # BGR file -> RGB
        assert frame.meta["rgb_dt_s"] == pytest.approx(0.01, abs=1e-9)
        # t = 100.1 k lies on a ground-truth sample (every 0.05 s): x = 0.1 k, yaw = k rad
        T = frame.T_world_from_camera
        np.testing.assert_allclose(T[:3, 3], [0.1 * k, 0, 1.5], atol=1e-4)
        np.testing.assert_allclose(T[:3, :3], Rotation.from_euler("z", 1.0 * k).as_matrix(), atol=1e-4)


def test_tum_pose_interpolation_and_factor(tmp_path: Path) -> None:
    write_tum(tmp_path / "s", n=3)
    # move the depth stamps by +0.025 s: halfway between two ground-truth samples
    lines = (tmp_path / "s" / "depth.txt").read_text().splitlines()
    shifted = [ln if ln.startswith("#") else f"{float(ln.split()[0]) + 0.025:.6f} {ln.split()[1]}" for ln in lines]
    (tmp_path / "s" / "depth.txt").write_text("\n".join(shifted) + "\n")
    with TumFolderReader(tmp_path / "s", depth_factor=1000.0) as source:
        frames = list(source)
    assert len(frames) == 2 and source.skipped_no_pose == 1  # t = 100.025 precedes the first pose
    frame = frames[0]  # t = 100.125: between samples at 100.10 and 100.15
    np.testing.assert_allclose(frame.T_world_from_camera[:3, 3], [0.125, 0, 1.5], atol=1e-4)
    yaw = Rotation.from_matrix(frame.T_world_from_camera[:3, :3]).as_euler("xyz")[2]
    assert yaw == pytest.approx(1.25, abs=1e-4)  # slerp of a rotation about one axis: linear in angle
    assert frame.depth_m[1, 1] == pytest.approx(5500 / 1000)  # RealSense-style factor 1000
    assert frame.rgb is not None and frame.meta["rgb_dt_s"] == pytest.approx(-0.015, abs=1e-9)


def test_tum_associations_and_no_poses(tmp_path: Path) -> None:
    write_tum(tmp_path / "s", rgb_offset_s=0.5, assoc=True, gt=False)  # too far for nearest-in-time pairing
    with TumFolderReader(tmp_path / "s") as source:
        frames = list(source)
    assert len(frames) == 4 and all(f.rgb is not None for f in frames)  # the associations file decides
    np.testing.assert_array_equal(frames[2].T_world_from_camera, np.eye(4))
    (tmp_path / "s" / "associations.txt").unlink()
    with TumFolderReader(tmp_path / "s") as source:
        assert all(f.rgb is None for f in source)  # 0.5 s > max_dt_s 0.02 s


def test_tum_errors(tmp_path: Path) -> None:
    write_tum(tmp_path / "s", gt=False)
    depth_dir = tmp_path / "s" / "depth"
    first = sorted(depth_dir.iterdir())[0]
    with pytest.raises(ReaderError, match=r"frame 0: Depth image is 32x24 but the intrinsics are 640x480"):
        with TumFolderReader(tmp_path / "s", intrinsics=Intrinsics(525, 525, 319.5, 239.5, 640, 480)) as source:
            list(source)
    cv2.imwrite(str(first), np.zeros((24, 32), np.uint8))  # 8-bit depth
    with pytest.raises(ReaderError, match=rf"{first.name}: frame 0: Depth PNG must be 16-bit single-channel"):
        list(TumFolderReader(tmp_path / "s").__enter__())
    first.write_bytes(b"\x89PNG\r\n\x1a\n broken")
    with pytest.raises(ReaderError, match=r"frame 0: Depth image is missing or cannot be decoded"):
        list(TumFolderReader(tmp_path / "s").__enter__())
    first.unlink()
    with pytest.raises(ReaderError, match=r"frame 0: Depth image is missing or cannot be decoded"):
        list(TumFolderReader(tmp_path / "s").__enter__())
    (tmp_path / "s" / "depth.txt").write_text("# ok\n100.0 depth/a.png\n100.1\n")
    with pytest.raises(ReaderError, match=r"depth\.txt: key 'line 3': Line 3 has 1 fields, expected 2"):
        TumFolderReader(tmp_path / "s").open()
    (tmp_path / "s" / "depth.txt").write_text("1e2x depth/a.png\n")
    with pytest.raises(ReaderError, match=r"key 'line 1': Timestamp '1e2x' is not a number of seconds"):
        TumFolderReader(tmp_path / "s").open()
    (tmp_path / "s" / "camera_intrinsics.yaml").write_text("fx: 50\nfy: 50\ncx: 15.5\nwidth: 32\nheight: 24\n")
    with pytest.raises(ReaderError, match=r"camera_intrinsics\.yaml: key 'cy': Intrinsics file needs a number"):
        TumFolderReader(tmp_path / "s").open()
    with pytest.raises(ReaderError, match=r"Not a TUM-style folder: depth\.txt is missing"):
        TumFolderReader(tmp_path).open()


# -- ClearGrasp ---------------------------------------------------------------------------------------------
def cleargrasp() -> Path:
    if not CLEARGRASP.is_dir():
        pytest.skip(f"shared ClearGrasp frames not found at {CLEARGRASP} (needs ../shared/data/real)")
    return CLEARGRASP


def test_shared_cleargrasp_frames_match_readme() -> None:
    path = cleargrasp()
    assert detect_format(path) == "cleargrasp"
    with open_recording(path) as source:
        assert source.intrinsics == Intrinsics(921.0, 921.0, 642.0, 359.0, 1280, 720)
        frames = list(with_reference(source))
    assert [f.meta["frame_id"] for f in frames] == ["000000080", "000000123", "000000130"]
    holes, mask_holes, medians, maxima = [], [], [], []
    for frame in frames:
        assert frame.meta["reference"] == "opaque" and frame.rgb.shape == (720, 1280, 3)
        mask = frame.extras["object_mask"]
        hole = frame.depth_m == 0
        holes.append(hole.mean())
        mask_holes.append(hole[mask].mean())
        glass = mask & ~hole & (frame.depth_gt_m > 0)
        diff = frame.depth_m[glass] - frame.depth_gt_m[glass]
        medians.append(np.median(diff))
        maxima.append(diff.max())
        np.testing.assert_array_equal(frame.labels.hole, ~((frame.depth_m >= 0.17) & (frame.depth_m <= 10)))
    # README: holes 13.6-27.3 % of the frames; 29-77 % inside the object masks; glass reads the background
    # behind it: median +1.1 to +4.8 cm, max +17 cm vs the opaque reference
    assert min(holes) == pytest.approx(0.136, abs=0.0005) and max(holes) == pytest.approx(0.273, abs=0.001)
    assert min(mask_holes) == pytest.approx(0.29, abs=0.005) and max(mask_holes) == pytest.approx(0.77, abs=0.005)
    assert min(medians) == pytest.approx(0.011, abs=0.0005) and max(medians) == pytest.approx(0.048, abs=0.0005)
    assert max(maxima) == pytest.approx(0.17, abs=0.005)
    # the same figures through glaresim.metrics (HR also counts depth outside 0.17-10 m: none here)
    stats = [frame_stats(f) for f in frames]
    np.testing.assert_allclose([s.overall.hole_rate for s in stats], holes, atol=1e-12)
    np.testing.assert_allclose([s.masks["object_mask"].hole_rate for s in stats], mask_holes, atol=1e-12)
    # where glass has depth, it mostly reads deeper than the real surface: spikes by the labels' definition
    frame = frames[0]
    glass = frame.extras["object_mask"] & (frame.depth_m > 0)
    assert frame.labels.spike[glass].mean() > 0.5


def test_cleargrasp_layout_round_trip_and_errors(tmp_path: Path) -> None:
    root = tmp_path / "cg"
    write_cleargrasp(root)
    with ClearGraspReader(root) as source:
        (frame,) = list(source)
    assert frame.intrinsics == SMALL
    assert frame.depth_m[0, 0] == pytest.approx(0.75, abs=1e-3) and frame.depth_m[6, 6] == 0
    assert frame.depth_gt_m[0, 0] == pytest.approx(0.7, abs=1e-3) and frame.extras["object_mask"].sum() == 64
    exr = root / "000000001-opaque-depth-img.exr"
    data = exr.read_bytes()
    exr.write_bytes(data[: len(data) // 2])
    with pytest.raises(ReaderError, match=r"opaque-depth-img\.exr: frame 0: Depth EXR cannot be read"):
        list(ClearGraspReader(root).__enter__())
    with ClearGraspReader(root, reference=False) as source:
        assert next(iter(source)).depth_gt_m is None
    write_exr(exr, np.zeros((12, 32), np.float32))
    with pytest.raises(ReaderError, match=r"frame 0: Opaque reference depth is 32x12 but the intrinsics are 32x24"):
        list(ClearGraspReader(root).__enter__())
    (root / "camera_intrinsics.yaml").unlink()
    with pytest.raises(ReaderError, match=r"camera_intrinsics\.yaml: camera_intrinsics\.yaml is missing"):
        ClearGraspReader(root).open()
    with pytest.raises(ReaderError, match=r"Not a ClearGrasp folder"):
        ClearGraspReader(tmp_path).open()
