"""Reference depth D* for real data: temporal median (static and pose-compensated) and recorded references."""

from __future__ import annotations

import numpy as np
import pytest

from glaresim.errors import ReaderError
from glaresim.frame import Frame, Intrinsics
from glaresim.labels import compute_labels
from glaresim.real import (
    ReferenceConfig,
    frame_stats,
    label_frame,
    reproject_depth,
    temporal_reference,
    with_reference,
)
from glaresim.real.stats import pool

SMALL = Intrinsics(50.0, 50.0, 15.5, 11.5, 32, 24)
CAM = Intrinsics(50.0, 50.0, 31.5, 23.5, 64, 48)
SPIKE = (slice(5, 10), slice(5, 10))
HOLE = (slice(15, 20), slice(20, 25))
SPARSE = (slice(0, 3), slice(0, 5))  # valid in only 2 of 7 frames
FLICKER = (slice(20, 24), slice(0, 4))  # 2.0 / 2.2 / 2.4 m from frame to frame


def static_frames() -> list[Frame]:
    frames = []
    for k in range(7):
        depth = np.full(SMALL.shape, 2.0, np.float32)
        if k == 3:
            depth[SPIKE] += 0.5  # a transient spike
            depth[HOLE] = 0.0
        if k not in (2, 4):
            depth[SPARSE] = 0.0
        depth[FLICKER] = 2.0 + 0.2 * (k % 3)
        frames.append(Frame(depth, SMALL, timestamp_s=0.1 * k, meta={"frame_index": k}))
    return frames


def test_static_temporal_median() -> None:
    frames = static_frames()
    ref = temporal_reference(frames, 3, ReferenceConfig(radius=3))
    expected = np.full(SMALL.shape, 2.0, np.float32)
    expected[SPARSE] = 0.0  # 2 samples < min_observations 3: unknown
    expected[FLICKER] = 0.0  # median 2.2 m, MAD 0.2 m > 3 % of 2.2 m: inconsistent, unknown
    np.testing.assert_array_equal(ref, expected)  # the spike and hole of frame 3 are gone
    loose = temporal_reference(frames, 3, ReferenceConfig(radius=3, max_spread_rel=0.1))
    assert loose[FLICKER].tolist() == np.full((4, 4), np.float32(2.2)).tolist()


def test_with_reference_streams_windows_and_labels() -> None:
    frames = static_frames()
    out = list(with_reference(iter(frames), mode="temporal", config=ReferenceConfig(radius=3)))
    assert [f.meta["frame_index"] for f in out] == list(range(7))
    assert [f.meta["reference_window"] for f in out] == [4, 5, 6, 7, 6, 5, 4]  # truncated at the ends
    assert all(f.meta["reference"] == "temporal-median" and f.meta["reference_mode"] == "static" for f in out)
    frame = out[3]
    expected = compute_labels(frame.depth_m, frame.depth_gt_m)  # exactly the synthetic labels' definition
    np.testing.assert_array_equal(frame.labels.spike, expected.spike)
    np.testing.assert_array_equal(frame.labels.reliability_soft, expected.reliability_soft)
    assert frame.labels.spike[SPIKE].all() and frame.labels.spike.sum() == 25
    assert frame.labels.hole[HOLE].all() and frame.labels.hole.sum() == 25 + 15  # + the sparse corner
    assert frame.labels.reliability_binary[FLICKER].sum() == 0  # no reference: not a target
    # window of radius 1 on 3 frames: every frame still gets a reference
    assert len(list(with_reference(frames[:3], mode="temporal", config=ReferenceConfig(radius=1)))) == 3


def card_depth(center: np.ndarray) -> np.ndarray:
    """Exact z-depth of a 0.6 m card at z = 1.5 m before a wall at z = 3 m, camera at ``center`` (no rotation)."""
    v, u = np.mgrid[0 : CAM.height, 0 : CAM.width].astype(float)
    dx, dy = (u - CAM.cx_px) / CAM.fx_px, (v - CAM.cy_px) / CAM.fy_px
    z_card = 1.5 - center[2]
    x, y = center[0] + dx * z_card, center[1] + dy * z_card
    on_card = (np.abs(x) <= 0.3) & (np.abs(y) <= 0.3)
    return np.where(on_card, z_card, 3.0 - center[2]).astype(np.float32)


def moving_frames() -> list[Frame]:
    frames = []
    for k in range(7):
        center = np.array([0.04 * k, 0.0, 0.02 * k])
        T = np.eye(4)
        T[:3, 3] = center
        depth = card_depth(center)
        if k != 3:
            depth[30:34, 40:44] += 0.4  # transient spikes in the neighbours
        frames.append(Frame(depth, CAM, T_world_from_camera=T, timestamp_s=0.1 * k))
    return frames


def test_reproject_wall_into_a_moved_camera() -> None:
    wall = np.full(CAM.shape, 3.0, np.float32)
    target = np.eye(4)
    target[:3, 3] = [0.1, 0.0, 0.06]
    out = reproject_depth(wall, CAM, np.eye(4), target)
    covered = out > 0
    assert covered.mean() > 0.85
    np.testing.assert_allclose(out[covered], 2.94, atol=1e-5)
    # the camera moved right: the rightmost columns see wall the source camera never saw
    assert not covered[:, -1].any() and covered[:, 0].all()


def test_pose_compensated_reference_recovers_the_moving_scene() -> None:
    frames = moving_frames()
    truth = card_depth(np.array([0.12, 0.0, 0.06]))
    ref = temporal_reference(frames, 3, ReferenceConfig(radius=3))
    known = ref > 0
    assert known.mean() > 0.9
    assert np.mean(np.abs(ref[known] - truth[known]) < 1e-4) > 0.98
    # at the start of the recording the window is one-sided: frames 0-3 approach the wall 2 cm at a time
    truth0 = card_depth(np.zeros(3))
    posed = temporal_reference(frames, 0, ReferenceConfig(radius=3))
    assert np.mean((posed > 0) & (np.abs(posed - truth0) < 1e-4)) > 0.95
    static = temporal_reference(frames, 0, ReferenceConfig(radius=3, use_poses=False))
    assert not np.any((static > 0) & (np.abs(static - truth0) < 1e-4))  # in place, the median is biased everywhere
    out = list(with_reference(frames, config=ReferenceConfig(radius=3)))
    assert out[3].meta["reference_mode"] == "pose-compensated"
    np.testing.assert_array_equal(out[3].depth_gt_m, ref)


def test_recording_reference_is_used_when_present() -> None:
    depth = np.full(SMALL.shape, 1.0, np.float32)
    ref = np.full(SMALL.shape, 0.9, np.float32)
    frame = Frame(depth, SMALL, depth_gt_m=ref, meta={"reference": "opaque"})
    (out,) = list(with_reference([frame]))
    assert out.meta["reference"] == "opaque"
    assert out.labels.spike.all()  # 0.1 m > max(0.02 * 0.9, 0.03)
    with pytest.raises(ReaderError, match="has no reference"):
        list(with_reference([Frame(depth, SMALL)], mode="recording"))
    relabelled = label_frame(frame, depth, "self")
    assert relabelled.labels.reliability_binary.all() and relabelled.meta["reference"] == "self"


def test_frame_stats_hand_counted() -> None:
    intr = Intrinsics(10.0, 10.0, 2.0, 1.5, 5, 4)
    ref = np.full((4, 5), 2.0, np.float32)
    ref[3, 4] = 0.0  # no reference
    depth = np.full((4, 5), 2.0, np.float32)
    depth[0, 0] = 0.0  # hole
    depth[0, 1] = 12.0  # out of range: a hole too
    depth[1, 1] = 2.1  # spike (0.1 > 0.04)
    depth[1, 2] = 2.03  # not a spike (0.03 < 0.04)
    depth[3, 4] = 5.0  # valid, no reference: not compared
    mask = np.zeros((4, 5), bool)
    mask[1, :] = True
    frame = Frame(depth, intr, depth_gt_m=ref, extras={"object_mask": mask, "ids": np.zeros((4, 5), np.int32)},
                  meta={"frame_index": 7, "reference": "opaque"})
    stats = frame_stats(frame)
    o = stats.overall
    assert (o.pixels, o.holes, o.compared, o.spikes, o.reference_pixels) == (20, 2, 17, 1, 19)
    assert o.hole_rate == pytest.approx(0.1) and o.spike_rate == pytest.approx(1 / 17)
    assert o.rmse_m == pytest.approx(np.sqrt((0.1**2 + 0.03**2) / 17), rel=1e-5)
    assert o.median_error_m == 0.0
    assert list(stats.masks) == ["object_mask"]  # only boolean extras are masks
    m = stats.masks["object_mask"]
    assert (m.pixels, m.holes, m.compared, m.spikes) == (5, 0, 5, 1)
    assert m.median_error_m == pytest.approx(0.0) and m.rmse_m == pytest.approx(np.sqrt((0.01 + 0.0009) / 5), rel=1e-5)
    assert stats.frame_index == 7 and stats.to_json()["overall"]["holes"] == 2
    pooled = pool([o, m])
    assert pooled["hole_rate"] == pytest.approx(2 / 25) and pooled["spike_rate"] == pytest.approx(2 / 22)
    with pytest.raises(ReaderError, match="has no reference depth"):
        frame_stats(Frame(depth, intr))
