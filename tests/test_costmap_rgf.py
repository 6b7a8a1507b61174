"""RGF that keeps the real obstacles: obstacle recall, frame-rate-independent fusion, clearing you can trust."""

from __future__ import annotations

import numpy as np
import pytest

from glaresim.config import CostmapConfig
from glaresim.costmap import LocalCostmap, fuse_frames
from glaresim.costmap.synthetic import CorridorSpec, NoisyReliability, corridor_frames
from glaresim.frame import Intrinsics, robot_camera_pose
from glaresim.grid import LETHAL, GridSpec
from glaresim.metrics import obstacle_recall
from glaresim.scene import build
from glaresim.scene.ground_truth import ground_truth, gt_occupancy, visible_cells

INTR = Intrinsics.from_hfov(212, 120, 89.2)


# --- obstacle recall on hand-made grids ------------------------------------------------------------------------


def test_obstacle_recall_known_answers():
    vis = np.zeros((10, 10), bool)
    vis[5, 2:8] = True  # six visible wall cells
    marked = np.zeros_like(vis)
    assert obstacle_recall(marked, vis) == 0.0  # a map that marks nothing recalls nothing
    marked[5, 2:5] = True
    assert obstacle_recall(marked, vis, tolerance_cells=0) == 0.5
    shifted = np.zeros_like(vis)
    shifted[6, 2:8] = True  # one cell off: counts within the default tolerance of one cell, not at 0
    assert obstacle_recall(shifted, vis) == 1.0
    assert obstacle_recall(shifted, vis, tolerance_cells=0) == 0.0
    far = np.zeros_like(vis)
    far[8, :] = True  # three cells off: not a recall
    assert obstacle_recall(far, vis) == 0.0
    assert np.isnan(obstacle_recall(marked, np.zeros_like(vis)))
    mask = np.zeros_like(vis)
    mask[:, :5] = True
    assert obstacle_recall(marked, vis, mask=mask, tolerance_cells=0) == 1.0
    with pytest.raises(ValueError, match="tolerance_cells must be >= 0"):
        obstacle_recall(marked, vis, tolerance_cells=-1)
    with pytest.raises(ValueError, match="one shape"):
        obstacle_recall(marked[:3], vis)


def test_visible_cells_see_the_boundary_not_what_is_behind_or_inside():
    grid = GridSpec((0.0, -3.0), (120, 120), 0.05)  # x 0..6 m, y -3..3 m
    occ = np.zeros(grid.shape, bool)
    occ[60:64, 40:80] = True  # a 0.2 m thick wall at x 3.0-3.2 m, y -1..1 m
    occ[80:84, 56:64] = True  # a box behind it at x 4.0-4.2 m
    occ[40:44, 110:114] = True  # a box at x 2 m, y 2.5 m: outside the ~45 deg half field of view
    occ[110:114, 0:120] = True  # a wall at x 5.5 m: beyond the 5 m mark range
    T = robot_camera_pose(0.5, 0.0, 0.35, 0.0)
    seen, vis = visible_cells(occ, grid, [T], INTR)
    assert vis[60, 40:80].all()  # the wall's face
    assert not vis[61:64, 42:78].any()  # not its inside
    assert not vis[80:84, 56:64].any()  # not the box it hides
    assert not vis[40:44, 110:114].any()  # not outside the field of view
    assert not vis[110:114].any()  # not beyond the mark range
    assert not (seen & occ).any() and seen[30, 60]
    assert not vis[~occ].any()


# --- frame-rate independence ------------------------------------------------------------------------------------


def _occupied_by_time(frames, method, config, reliability) -> dict[float, np.ndarray]:
    res = fuse_frames(frames, method, config, reliability=reliability, snapshot_every=1)
    return {round(frames[i].timestamp_s, 3): costs == LETHAL for i, _, costs in res.snapshots}


@pytest.mark.parametrize(("glare", "method"), [(False, "naive"), (True, "drm")])
def test_same_scene_at_30_10_5_hz_gives_the_same_map(glare, method):
    """A static camera for 2 s: at every common timestamp (every 0.2 s) the occupied sets of the 30, 10 and
    5 Hz maps differ in at most 10 % of their union, and at the end in at most 5 %. The per-frame lambda of the
    literal eq. (1) fails this at once (5 frames at 5 Hz are 1 s, at 30 Hz 0.17 s)."""
    frames = corridor_frames(61, INTR, CorridorSpec(step_m=0.0, start_x_m=1.0), seed=0, glare=glare)
    rel = NoisyReliability(0.15, seed=1) if method == "drm" else None

    def worst(config: CostmapConfig) -> tuple[float, float]:
        maps = {hz: _occupied_by_time(frames[:: 30 // hz], method, config, rel) for hz in (30, 10, 5)}
        out = []
        for t in sorted(maps[5]):
            a = maps[30][t]
            for hz in (10, 5):
                b = maps[hz][t]
                out.append(np.count_nonzero(a ^ b) / max(np.count_nonzero(a | b), 1))
        return max(out), max(out[-2:])

    worst_any, worst_end = worst(CostmapConfig())
    assert worst_any <= 0.10 and worst_end <= 0.05, (worst_any, worst_end)
    assert maps_nonempty(frames, method, rel)
    literal_any, _ = worst(CostmapConfig(forgetting_period_s=None))
    assert literal_any > 0.5  # the test can fail: per-frame lambda depends on the frame rate


def maps_nonempty(frames, method, rel) -> bool:
    return bool(fuse_frames(frames, method, reliability=rel).occupied.sum() > 200)


# --- clearing you can trust: glass read as the wall behind it ---------------------------------------------------


def _ray_depth(scene, T: np.ndarray, intr: Intrinsics, skip_glass: bool) -> np.ndarray:
    """Exact z-depth (H, W) float32 of the scene's meshes (glass skipped or not); 0 = no hit."""
    tris = [m.mesh.triangles for m in scene.meshes
            if not (skip_glass and m.material.class_name == "glass") and m.material.class_name != "emitter"]
    tri = np.concatenate(tris).astype(np.float64)
    rays = intr.ray_directions().reshape(-1, 3).astype(np.float64) @ T[:3, :3].T  # z_cam = 1: t is z-depth
    o = T[:3, 3]
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    best = np.full(rays.shape[0], np.inf)
    for k in range(0, rays.shape[0], 2048):  # Moller-Trumbore, rays x triangles
        d = rays[k:k + 2048, None, :]
        p = np.cross(d, e2[None])
        det = np.einsum("rtk,tk->rt", p, e1)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            s = o - v0
            u = np.einsum("rtk,tk->rt", p, s) * inv
            q = np.cross(s, e1)
            v = np.einsum("rk,tk->rt", d[:, 0], q) * inv
            t = np.einsum("tk,tk->t", e2, q)[None] * inv
        hit = (np.abs(det) > 1e-12) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-6)
        best[k:k + 2048] = np.where(hit, t, np.inf).min(axis=1)
    return np.where(np.isfinite(best), best, 0.0).reshape(intr.shape).astype(np.float32)


@pytest.mark.parametrize(("spec", "pose_index"), [("glass_pane", 0), ("glass_partition", 200)])
def test_low_reliability_rays_through_glass_do_not_clear_it(spec, pose_index):
    """Reliable frames mark the glass; then the glass reads as the wall behind it (what the emulator's clean
    transmission gives) with R = 0.1 where that happens (DRM's verdict on those pixels). Those rays must
    change nothing: the map equals one where those pixels were holes. Naive fusion, which trusts them,
    clears the glass."""
    scene = build(spec, 0)
    T = np.asarray(scene.trajectory[min(pose_index, len(scene.trajectory) - 1)])
    opaque = _ray_depth(scene, T, INTR, skip_glass=False)
    through = _ray_depth(scene, T, INTR, skip_glass=True)
    behind = (through > opaque + 0.05) | ((through == 0) & (opaque > 0))
    assert behind.mean() > 0.02, "the pose must see some glass"
    gt = ground_truth(scene, poses=[T], intrinsics=INTR)
    second = {
        "rgf": (through, np.where(behind, 0.1, 0.9).astype(np.float32)),
        "holes": (np.where(behind, 0.0, through).astype(np.float32), np.full(opaque.shape, 0.9, np.float32)),
        "naive": (through, None),
    }
    maps, recall = {}, {}
    for label, (depth, rel) in second.items():
        m = LocalCostmap(CostmapConfig(), stride=1)
        for k in range(10):
            m.update(opaque, INTR, T, reliability=np.full(opaque.shape, 0.9, np.float32), timestamp_s=k / 30)
        _, glass = gt.recall_sets(m.spec)
        assert glass.sum() > 10
        assert obstacle_recall(m.costs() == LETHAL, glass) > 0.9
        for k in range(10, 40):
            m.update(depth, INTR, T, reliability=rel, timestamp_s=k / 30)
        maps[label] = m
        recall[label] = obstacle_recall(m.costs() == LETHAL, glass)
    np.testing.assert_array_equal(maps["rgf"].prob, maps["holes"].prob)
    np.testing.assert_array_equal(maps["rgf"].occupied, maps["holes"].occupied)
    assert recall["rgf"] >= 0.6, recall
    assert recall["naive"] <= recall["rgf"] - 0.4, recall


def test_glass_cells_of_the_ground_truth():
    scene = build("glass_pane", 0)
    glass = gt_occupancy(scene, classes=("glass",))
    occ = gt_occupancy(scene)
    assert glass.any() and (glass <= occ).all() and (occ & ~glass).any()


def test_or_other_is_the_recall_of_the_visible_cells_that_are_not_glass():
    """glass_partition: exact depth marks both the panes and the walls; the same pose read through the panes
    (the wall behind, as clean glass gives) keeps the walls and loses the panes. ``or_other`` follows the walls
    only, and OR is the cell-weighted mean of ``or_glass`` and ``or_other``."""
    from glaresim.frame import Frame

    scene = build("glass_partition", 0)
    T = np.asarray(scene.trajectory[min(200, len(scene.trajectory) - 1)])
    gt = ground_truth(scene, poses=[T], intrinsics=INTR)
    rows = {}
    for label, skip in (("exact", False), ("through", True)):
        depth = _ray_depth(scene, T, INTR, skip_glass=skip)
        frames = [Frame(depth_m=depth, intrinsics=INTR, T_world_from_camera=T, timestamp_s=k / 30) for k in range(12)]
        rows[label] = fuse_frames(frames, "naive", gt=gt, stride=1).rows[-1]
    for row in rows.values():
        n_vis, n_glass = row["gt_visible_cells"], row["gt_visible_glass_cells"]
        assert 10 < n_glass < n_vis
        recalled = row["or_glass"] * n_glass + row["or_other"] * (n_vis - n_glass)
        assert row["or"] * n_vis == pytest.approx(recalled)
    assert rows["exact"]["or_glass"] > 0.9 and rows["exact"]["or_other"] > 0.9, rows["exact"]
    assert rows["through"]["or_glass"] < 0.2, rows["through"]
    assert rows["through"]["or_other"] >= rows["exact"]["or_other"] - 0.05, rows
