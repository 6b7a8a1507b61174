"""Dataset format, reader, verify, stats and the torch Dataset, on analytic plane frames."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from jobs_helpers import SPIKE_M, PlaneConfig, plane_depth_m, plane_frame

from glaresim.dataset import DRMDataset, open_dataset, read_frame_exr, verify_dataset, write_frame_exr
from glaresim.dataset.format import SHARDS_DIR, file_sha256
from glaresim.dataset.stats import dataset_stats, write_stats
from glaresim.errors import DatasetError
from glaresim.jobs import render_dataset

PRODUCER = "jobs_helpers:plane_frame"
HALF_REL = 2.0**-11  # float16 rounding: relative error <= 2^-11 for normal numbers
HALF_SUBNORMAL_ATOL = 2.0**-25  # half the float16 subnormal spacing (values below 6.1e-5)


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("ds") / "plane"
    render_dataset(["plane", "gloss"], root, 4, PlaneConfig(noise_m=0.0), seed=2, shard_size=3, workers=0,
                   producer=PRODUCER, progress="off")
    return root


def test_exr_round_trip_is_exact_where_documented(tmp_path: Path) -> None:
    frame = plane_frame("plane", 0, 3, PlaneConfig())
    path = tmp_path / "f.exr"
    write_frame_exr(path, frame)
    back = read_frame_exr(path)
    np.testing.assert_array_equal(back.depth_m, frame.depth_m)  # float32 channel: exact
    np.testing.assert_array_equal(back.depth_gt_m, frame.depth_gt_m)
    np.testing.assert_array_equal(back.rgb, frame.rgb)  # uint8 via half in [0, 1]: exact
    np.testing.assert_array_equal(back.ir_left, frame.ir_left)
    np.testing.assert_array_equal(back.ir_right, frame.ir_right)
    assert back.ir_left.dtype == np.uint8
    np.testing.assert_array_equal(back.labels.hole, frame.labels.hole)
    np.testing.assert_array_equal(back.labels.spike, frame.labels.spike)
    np.testing.assert_array_equal(back.labels.reliability_binary, frame.labels.reliability_binary)
    np.testing.assert_allclose(back.labels.reliability_soft, frame.labels.reliability_soft, rtol=HALF_REL,
                               atol=HALF_SUBNORMAL_ATOL)
    np.testing.assert_allclose(back.extras["normals_cam"], frame.extras["normals_cam"], rtol=HALF_REL)
    assert back.extras["material_id"].dtype == np.int32
    np.testing.assert_array_equal(back.extras["material_id"], frame.extras["material_id"])
    assert back.intrinsics == frame.intrinsics
    np.testing.assert_array_equal(back.T_world_from_camera, frame.T_world_from_camera)
    assert back.timestamp_s == frame.timestamp_s
    assert dict(back.meta) == dict(frame.meta)


def test_all_uint8_values_survive_half_storage(tmp_path: Path) -> None:
    frame = plane_frame("plane", 0, 0, PlaneConfig(width=16, height=16))
    values = np.arange(256, dtype=np.uint8).reshape(16, 16)
    frame = dataclasses.replace(frame, rgb=np.stack([values, values[::-1], values.T], -1),
                                ir_left=values, ir_right=values, extras={"score": values.astype(np.float32)})
    write_frame_exr(tmp_path / "v.exr", frame)
    back = read_frame_exr(tmp_path / "v.exr")
    np.testing.assert_array_equal(back.rgb, frame.rgb)
    np.testing.assert_array_equal(back.ir_left, values)
    np.testing.assert_array_equal(back.extras["score"], values.astype(np.float32))


def test_identical_frames_give_identical_bytes(tmp_path: Path) -> None:
    frame = plane_frame("plane", 4, 1, PlaneConfig())
    write_frame_exr(tmp_path / "a.exr", frame)
    write_frame_exr(tmp_path / "b.exr", plane_frame("plane", 4, 1, PlaneConfig()))
    assert (tmp_path / "a.exr").read_bytes() == (tmp_path / "b.exr").read_bytes()
    write_frame_exr(tmp_path / "c.exr", plane_frame("plane", 4, 2, PlaneConfig()))
    assert (tmp_path / "c.exr").read_bytes() != (tmp_path / "a.exr").read_bytes()


def test_reader_random_access(dataset_dir: Path) -> None:
    ds = open_dataset(dataset_dir)
    assert len(ds) == 8
    assert ds.frame_ids[:4] == [f"plane_s2_{i:06d}" for i in range(4)]
    rec = ds.record("gloss_s2_000002")
    assert (rec.frame_index, rec.seed, rec.glare_level, rec.scene) == (2, 2, "L1", "gloss")
    frame = ds["gloss_s2_000002"]
    np.testing.assert_allclose(frame.depth_gt_m, plane_depth_m(2), atol=1e-6)
    assert frame.T_world_from_camera[0, 3] == pytest.approx(0.10)
    np.testing.assert_allclose(rec.T_world_from_camera, frame.T_world_from_camera)
    assert rec.intrinsics["fx_px"] == pytest.approx(frame.intrinsics.fx_px)
    assert ds.previous("gloss_s2_000002") == "gloss_s2_000001"
    assert ds.previous("gloss_s2_000000") is None
    assert rec.sha256 == file_sha256(ds.path("gloss_s2_000002"))[0]
    with pytest.raises(DatasetError, match="frame nope: no such frame id"):
        ds.frame("nope")


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def test_truncated_exr_is_reported_and_raises(dataset_dir: Path, tmp_path: Path) -> None:
    root = _copy(dataset_dir, tmp_path / "ds")
    path = root / SHARDS_DIR / "plane_s2_000000" / "plane_s2_000001.exr"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    report = verify_dataset(root)
    assert not report.ok
    assert report.corrupt == [f"shards/plane_s2_000000/plane_s2_000001.exr (frame file is truncated: "
                              f"{len(data) // 2} bytes, the manifest says {len(data)})"]
    with pytest.raises(DatasetError, match=r"plane_s2_000001\.exr: frame plane_s2_000001: frame file is truncated"):
        open_dataset(root).frame("plane_s2_000001")
    with pytest.raises(DatasetError, match=r"plane_s2_000001\.exr: corrupt or truncated OpenEXR file"):
        read_frame_exr(path)  # without the manifest, the decoder still names the file


def test_bit_flip_is_reported_and_raises(dataset_dir: Path, tmp_path: Path) -> None:
    root = _copy(dataset_dir, tmp_path / "ds")
    path = root / SHARDS_DIR / "gloss_s2_000003" / "gloss_s2_000003.exr"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x10
    path.write_bytes(bytes(data))
    report = verify_dataset(root)
    assert len(report.corrupt) == 1 and "gloss_s2_000003.exr (frame file is corrupt: sha256" in report.corrupt[0]
    assert report.frames_ok == 7 and not report.missing and not report.extra
    with pytest.raises(DatasetError, match=r"gloss_s2_000003\.exr: frame gloss_s2_000003: frame file is corrupt"):
        open_dataset(root)["gloss_s2_000003"]
    proc = subprocess.run([sys.executable, "-m", "glaresim.cli", "dataset", "verify", str(root)],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 1
    assert "corrupt: shards/gloss_s2_000003/gloss_s2_000003.exr" in proc.stdout
    assert "7/8 frames ok, 0 missing, 1 corrupt, 0 extra" in proc.stdout


def test_verify_missing_and_extra(dataset_dir: Path, tmp_path: Path) -> None:
    assert verify_dataset(dataset_dir).ok
    root = _copy(dataset_dir, tmp_path / "ds")
    (root / SHARDS_DIR / "plane_s2_000003" / "plane_s2_000003.exr").unlink()
    (root / SHARDS_DIR / "gloss_s2_000000" / "stray.png").write_bytes(b"x")
    (root / "notes.txt").write_text("x")
    shutil.rmtree(root / SHARDS_DIR / "gloss_s2_000003")
    report = verify_dataset(root)
    assert report.missing == ["shards/plane_s2_000003/plane_s2_000003.exr (frame plane_s2_000003)",
                              "shards/gloss_s2_000003/ (shard folder, 1 frames)"]
    assert report.extra == ["shards/gloss_s2_000000/stray.png", "notes.txt"]
    assert report.frames_ok == 6 and report.frames_expected == 8


def test_manifest_damage_is_reported(dataset_dir: Path, tmp_path: Path) -> None:
    root = _copy(dataset_dir, tmp_path / "ds")
    manifest = root / SHARDS_DIR / "plane_s2_000000" / "manifest.jsonl"
    lines = manifest.read_text().splitlines()
    manifest.write_text(lines[0] + "\n" + lines[1][:40] + "\n")
    with pytest.raises(DatasetError, match=r"manifest\.jsonl: manifest line 2 is not a valid frame record"):
        open_dataset(root)
    report = verify_dataset(root)
    assert any("manifest.jsonl (manifest line 2 is not a valid frame record" in c for c in report.corrupt)


def test_not_a_dataset(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match=r"dataset\.json: not a glaresim dataset"):
        open_dataset(tmp_path)
    (tmp_path / "dataset.json").write_text(json.dumps({"format": "glaresim-dataset", "format_version": 99}))
    with pytest.raises(DatasetError, match="format_version 99 is not one this glaresim reads"):
        open_dataset(tmp_path)


def test_torch_items_shapes_dtypes_and_values(dataset_dir: Path) -> None:
    ds = DRMDataset(dataset_dir)
    item = ds[1]
    assert item["rgb"].shape == (3, 240, 320) and item["rgb"].dtype == torch.float32
    for key in ("depth_m", "delta_depth_m", "reliability_soft", "reliability_binary", "valid"):
        assert item[key].shape == (1, 240, 320), key
        assert item[key].dtype == torch.float32, key
    assert (item["scene"], item["glare_level"], item["frame_id"]) == ("plane", "L0", "plane_s2_000001")
    assert 0.0 <= float(item["rgb"].min()) and float(item["rgb"].max()) <= 1.0
    # nearest-neighbour upsampling never invents a depth: every value is 0, the wall or the wall + spike
    z = plane_depth_m(1)
    values = np.unique(item["depth_m"].numpy())
    np.testing.assert_allclose(values, [0.0, z, z + SPIKE_M], atol=1e-6)
    torch.testing.assert_close(item["valid"], (item["depth_m"] > 0).float())

    batch = torch.utils.data.default_collate([ds[0], ds[1]])
    assert batch["rgb"].shape == (2, 3, 240, 320) and batch["frame_id"] == ["plane_s2_000000", "plane_s2_000001"]


def test_torch_items_native_and_halved(dataset_dir: Path) -> None:
    reader = open_dataset(dataset_dir)
    native = DRMDataset(reader, size=None)
    f0, f1 = reader.frame(0), reader.frame(1)
    first, second = native[0], native[1]
    assert first["rgb"].shape == (3, 48, 64)
    assert float(first["delta_depth_m"].abs().max()) == 0.0  # no previous frame
    both = (f0.depth_m > 0) & (f1.depth_m > 0)
    delta = second["delta_depth_m"][0].numpy()
    # noise-free wall: consecutive frames differ by the 0.01 m step where both have depth, 0 elsewhere
    np.testing.assert_allclose(delta[both], plane_depth_m(1) - plane_depth_m(0), atol=1e-6)
    assert np.all(delta[~both] == 0.0)
    np.testing.assert_array_equal(second["valid"][0].numpy(), (~f1.labels.hole).astype(np.float32))

    half = DRMDataset(reader, size=(32, 24))[1]
    # area averaging by an integer factor is the mean of each 2x2 block
    blocks = f1.rgb.astype(np.float64).reshape(24, 2, 32, 2, 3).mean(axis=(1, 3)) / 255.0
    np.testing.assert_allclose(half["rgb"].numpy().transpose(1, 2, 0), blocks, atol=1e-5)
    np.testing.assert_array_equal(half["depth_m"][0].numpy(),
                                  cv2.resize(f1.depth_m, (32, 24), interpolation=cv2.INTER_NEAREST_EXACT))
    assert set(np.unique(half["depth_m"].numpy())) <= set(np.unique(f1.depth_m))


def test_stats_match_the_plane_geometry(dataset_dir: Path, tmp_path: Path) -> None:
    cfg = PlaneConfig()
    pixels = cfg.width * cfg.height
    holes = (cfg.height // 4) * (cfg.width // 4)  # the hole rectangle of jobs_helpers (never overlaps spikes)
    spikes = 4 * 6
    valid = pixels - holes
    stats = dataset_stats(dataset_dir)
    assert sorted(stats.levels) == ["L0", "L1"]
    for s in stats.levels.values():
        assert s.frames == 4
        assert s.hole_rate == pytest.approx(holes / pixels)
        assert s.spike_rate == pytest.approx(spikes / valid)
        assert s.rmse_m == pytest.approx(math.sqrt(spikes * SPIKE_M**2 / valid), rel=1e-5)
        assert s.reliable_share == pytest.approx((valid - spikes) / pixels)
        assert int(s.hist_error_vs_range.sum()) == 4 * valid
    written = write_stats(stats, tmp_path / "stats")
    assert [p.name for p in written] == ["error_vs_range_L0.png", "error_vs_range_L1.png", "stats.json"]
    assert written[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads(written[-1].read_text())
    assert summary["L1"]["frames"] == 4 and summary["L1"]["hole_rate"] == pytest.approx(holes / pixels)
    proc = subprocess.run([sys.executable, "-m", "glaresim.cli", "dataset", "stats", str(dataset_dir),
                           "--out", str(tmp_path / "cli")], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    assert f"L0           4 {100 * holes / pixels:7.2f}" in proc.stdout
