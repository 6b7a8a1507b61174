"""Jobs with the real producer (scene build + D435 emulator), tiny renders: determinism and content."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from glaresim.dataset import DRMDataset, open_dataset, verify_dataset
from glaresim.dataset.format import SHARDS_DIR, file_sha256
from glaresim.errors import SceneError
from glaresim.jobs import emulator_config, render_dataset, render_frame

W, H, SPP = 106, 60, 1
pytestmark = pytest.mark.slow


def _exr_payloads(root: Path) -> dict[str, str]:
    return {p.name: file_sha256(p)[0] for p in sorted((root / SHARDS_DIR).rglob("*.exr"))}


def test_emulated_frames_same_bytes_in_process_and_two_workers(tmp_path: Path) -> None:
    cfg = emulator_config(W, H, SPP)
    a = render_dataset(["corridor_L2"], tmp_path / "inproc", 3, cfg, seed=3, shard_size=1, workers=0,
                       progress="off")
    b = render_dataset(["corridor_L2"], tmp_path / "pool2", 3, cfg, seed=3, shard_size=1, workers=2,
                       progress="off")
    assert a.rendered == b.rendered == 3
    ref = _exr_payloads(tmp_path / "inproc")
    assert len(ref) == 3
    assert _exr_payloads(tmp_path / "pool2") == ref
    assert verify_dataset(tmp_path / "pool2").ok

    ds = open_dataset(tmp_path / "pool2")
    rec = ds.record("corridor_L2_s3_000001")
    assert (rec.glare_level, rec.width, rec.height, len(rec.spec_hash)) == ("L2", W, H, 64)
    # what the dataset returns is exactly what the producer makes for (spec, seed, index, config)
    direct = render_frame("corridor_L2", 3, 1, cfg)
    back = ds["corridor_L2_s3_000001"]
    np.testing.assert_array_equal(back.depth_m, direct.depth_m)
    np.testing.assert_array_equal(back.depth_gt_m, direct.depth_gt_m)
    np.testing.assert_array_equal(back.rgb, direct.rgb)
    np.testing.assert_array_equal(back.ir_left, direct.ir_left)
    np.testing.assert_array_equal(back.extras["material_id"], direct.extras["material_id"])
    np.testing.assert_array_equal(back.T_world_from_camera, direct.T_world_from_camera)
    assert back.timestamp_s == direct.timestamp_s

    item = DRMDataset(ds)[1]
    assert item["rgb"].shape == (3, 240, 320) and item["depth_m"].shape == (1, 240, 320)
    assert item["glare_level"] == "L2" and item["frame_id"] == "corridor_L2_s3_000001"


def test_plane_scene_ground_truth_is_the_wall(tmp_path: Path) -> None:
    render_dataset(["plane"], tmp_path / "ds", 1, emulator_config(W, H, SPP), workers=0, progress="off")
    frame = open_dataset(tmp_path / "ds")["plane_s0_000000"]
    # scenes/plane.yaml: a matte wall 2.0 m ahead of the optical centre along world x (the plane x = x_cam + 2):
    # the ray of a pixel (z = 1 in the camera frame) hits it at z-depth t = 2.0 / (world x of that ray)
    T = frame.T_world_from_camera
    dirs = frame.intrinsics.ray_directions().astype(np.float64) @ T[:3, :3].T
    t = 2.0 / dirs[..., 0]
    seen = frame.depth_gt_m > 0
    assert seen[H // 2 - 5: H // 2 + 5, W // 2 - 5: W // 2 + 5].all()  # around the optical axis: the wall
    assert seen.mean() > 0.5
    np.testing.assert_allclose(frame.depth_gt_m[seen], t[seen], rtol=1e-4)
    assert frame.extras["normals_cam"].shape == (H, W, 3)
    with pytest.raises(SceneError, match=r"scene trajectory \(seed 0\) has 1 poses, fewer than the 2 that --frames 2"):
        render_dataset(["plane"], tmp_path / "ds2", 2, emulator_config(W, H, SPP), workers=0, progress="off")
