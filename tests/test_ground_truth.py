"""Ground truth from exact geometry: known boxes, the height band, glass, free space, local windows."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh
from scipy import ndimage

from glaresim.config import CostmapConfig
from glaresim.grid import FREE, LETHAL, GridSpec
from glaresim.scene import (
    Material,
    SceneMesh,
    build,
    ground_truth,
    gt_occupancy,
    local_ground_truth,
    observed_cells,
    robot_camera_pose,
)

CFG = CostmapConfig()
GRID = GridSpec((0.0, -1.0), (60, 40), 0.05)
MATTE = Material("m")


def _scene(*meshes: trimesh.Trimesh) -> SimpleNamespace:
    return SimpleNamespace(meshes=[SceneMesh(f"m{i}", m, MATTE) for i, m in enumerate(meshes)])


def _box(lo, hi) -> trimesh.Trimesh:
    return trimesh.creation.box(bounds=np.array([lo, hi], dtype=float))


def _expected_cells(lo_xy, hi_xy, grid=GRID):
    """Rows/cols of the cells a closed box footprint [lo, hi] meets (open cells, box not on grid lines)."""
    i0 = math.floor((lo_xy[0] - grid.origin_xy_m[0]) / grid.resolution_m)
    i1 = math.floor((hi_xy[0] - grid.origin_xy_m[0]) / grid.resolution_m)
    j0 = math.floor((lo_xy[1] - grid.origin_xy_m[1]) / grid.resolution_m)
    j1 = math.floor((hi_xy[1] - grid.origin_xy_m[1]) / grid.resolution_m)
    return i0, i1, j0, j1


def _bbox(occ):
    ij = np.argwhere(occ)
    return ij[:, 0].min(), ij[:, 0].max(), ij[:, 1].min(), ij[:, 1].max()


def test_box_off_lattice_gives_exact_cells():
    lo, hi = (1.02, -0.33, 0.0), (1.43, 0.21, 0.8)
    occ = gt_occupancy(_scene(_box(lo, hi)), GRID, CFG)
    i0, i1, j0, j1 = _expected_cells(lo, hi)
    assert (i0, i1, j0, j1) == (20, 28, 13, 24)
    assert occ.sum() == (i1 - i0 + 1) * (j1 - j0 + 1) == 108
    assert _bbox(occ) == (i0, i1, j0, j1)


def test_box_on_lattice_marks_only_its_own_cells():
    # 0.40 m x 0.40 m box whose faces lie on grid lines: exactly 8 x 8 cells, none beside it
    occ = gt_occupancy(_scene(_box((1.0, -0.2, 0.0), (1.4, 0.2, 0.5))), GRID, CFG)
    assert occ.sum() == 64
    assert _bbox(occ) == (20, 27, 16, 23)


def test_tall_box_is_solid_not_a_ring():
    # walls of a 3 m tall box cross the band; its top is above it: the inside still counts (a solid)
    occ = gt_occupancy(_scene(_box((1.02, -0.33, 0.0), (1.43, 0.21, 3.0))), GRID, CFG)
    assert occ.sum() == 108
    ring = gt_occupancy(_scene(_box((1.02, -0.33, 0.0), (1.43, 0.21, 3.0))), GRID, CFG, solids=False)
    assert ring.sum() == 2 * 9 + 2 * 12 - 4  # only the outline when solids are off


def test_pillar_footprint_matches_disc():
    r, cx, cy = 0.31, 1.513, -0.087
    T = np.eye(4)
    T[:3, 3] = (cx, cy, 1.5)
    cyl = trimesh.creation.cylinder(radius=r, height=3.0, sections=256, transform=T)
    occ = gt_occupancy(_scene(cyl), GRID, CFG)
    xs, ys = GRID.centres_xy_m()
    d_centre = np.hypot(xs[:, None] - cx, ys[None, :] - cy)
    half_diag = GRID.resolution_m / math.sqrt(2)
    # cells whose centre is inside the (inscribed polygon of the) disc are occupied; cells further than
    # half a diagonal outside it are not
    inscribed = r * math.cos(math.pi / 256)
    assert occ[d_centre < inscribed].all()
    assert not occ[d_centre > r + half_diag].any()


def test_height_band_edges():
    ceiling = trimesh.Trimesh([[0, -1, 2.2], [3, -1, 2.2], [3, 1, 2.2], [0, 1, 2.2]], [[0, 1, 2], [0, 2, 3]])
    strip = _box((1.0, -0.5, 0.0), (1.1, 0.5, 0.05))  # a threshold strip, 5 cm high
    floor = trimesh.Trimesh([[0, -1, 0], [3, -1, 0], [3, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]])
    assert gt_occupancy(_scene(ceiling, strip, floor), GRID, CFG).sum() == 0
    # just inside the band at both ends: a sheet at exactly z_max, a box reaching exactly z_min
    top = trimesh.Trimesh([[1.02, -0.33, 2.0], [1.43, -0.33, 2.0], [1.43, 0.21, 2.0], [1.02, 0.21, 2.0]],
                          [[0, 1, 2], [0, 2, 3]])
    assert gt_occupancy(_scene(top), GRID, CFG).sum() == 108
    low = _box((1.02, -0.33, 0.0), (1.43, 0.21, 0.1))
    assert gt_occupancy(_scene(low), GRID, CFG).sum() == 108
    # a hanging box whose bottom is at 1.95 m still blocks
    hanging = _box((1.02, -0.33, 1.95), (1.43, 0.21, 2.5))
    assert gt_occupancy(_scene(hanging), GRID, CFG).sum() == 108


def test_slanted_triangle_clipped_to_band():
    # a ramp rising from z = 0 at x = 0 to z = 4 at x = 2: only x in [0.05, 1.0] is in [0.1, 2.0] m
    ramp = trimesh.Trimesh([[0.0, -0.26, 0.0], [2.0, -0.26, 4.0], [2.0, 0.26, 4.0], [0.0, 0.26, 0.0]],
                           [[0, 1, 2], [0, 2, 3]])
    occ = gt_occupancy(_scene(ramp), GRID, CFG, solids=False)
    rows = np.flatnonzero(occ.any(axis=1))
    assert rows.min() == 1 and rows.max() == 20  # x from 0.05 (row 1, closed) to 1.0 (row 20 begins at 1.0)
    cols = np.flatnonzero(occ.any(axis=0))
    assert (cols.min(), cols.max()) == _expected_cells((0, -0.26), (0, 0.26))[2:]


def test_glass_partition_is_an_obstacle():
    scene = build("glass_partition", 0)
    gt = ground_truth(scene, config=CFG)
    glass = scene.mesh("glass_0")  # spec: x 5.0, y 1.05, length 4.0, thickness 0.01, height 2.2
    assert glass.material.class_name == "glass"
    occ = gt_occupancy(SimpleNamespace(meshes=[glass]), gt.grid, CFG)
    i0, i1, j0, j1 = _expected_cells((3.0 + 1e-9, 1.045), (7.0 - 1e-9, 1.055), gt.grid)
    assert occ.sum() == (i1 - i0 + 1) * (j1 - j0 + 1) == 80 * 2
    assert gt.occupied[occ].all()
    assert (gt.costs[occ] == LETHAL).all()
    assert not gt.free[occ].any()


def test_trajectory_inside_corridor_and_clear_of_obstacles():
    for name in ("corridor_L0", "corridor_L1", "corridor_L2", "glass_partition", "sunlit_atrium"):
        for seed in (0, 1):
            scene = build(name, seed)
            occ = gt_occupancy(scene, None, CFG)
            from glaresim.scene import scene_grid

            grid = scene_grid(scene, CFG)
            xy = np.array([T[:2, 3] for T in scene.trajectory])
            length, width = scene.params["length_m"], scene.params["width_m"]
            assert (xy[:, 0] > 0).all() and (xy[:, 0] < length).all()
            assert (np.abs(xy[:, 1]) < width / 2).all()
            # distance from each pose to the nearest occupied cell, minus half a cell diagonal (conservative)
            _, (ii, jj) = ndimage.distance_transform_edt(~occ, return_indices=True)
            ij = grid.cell_of(xy)
            xs, ys = grid.centres_xy_m()
            nearest = np.stack([xs[ii[ij[:, 0], ij[:, 1]]], ys[jj[ij[:, 0], ij[:, 1]]]], axis=1)
            clearance = np.linalg.norm(xy - nearest, axis=1) - grid.resolution_m / math.sqrt(2)
            assert clearance.min() >= 0.3, (name, seed, clearance.min())


def test_free_space_is_what_the_camera_can_see():
    # a wall at x = 2 m (1 m tall box), camera at the origin 0.35 m high, level
    wall = _box((2.0, -3.0, 0.0), (2.1, 3.0, 1.0))
    grid = GridSpec((-1.0, -3.0), (80, 120), 0.05)
    occ = gt_occupancy(_scene(wall), grid, CFG)
    pose = robot_camera_pose(0.0, 0.0, 0.35, 0.0)
    seen = observed_cells(occ, grid, [pose])
    xs, _ = grid.centres_xy_m()

    def at(x, y):
        i, j = grid.cell_of(np.array([[x, y]]))[0]
        return bool(seen[i, j])

    # the D435 at 848x480 sees the floor from h / tan(vfov / 2) = 0.35 / (240 / fx) ahead
    fx = 430.14 * 1.0  # SensorConfig default fx at 848x480 (hfov from this fx)
    near_m = 0.35 * fx / 239.5
    assert at(1.5, 0.0) and at(near_m + 0.1, 0.0)
    assert not at(near_m - 0.1, 0.0)
    assert not at(-0.5, 0.0)  # behind the camera
    assert not at(2.5, 0.0)  # behind the wall
    assert not at(1.0, 1.6)  # outside the 87 deg field of view (atan(1.6 / 1.0) = 58 deg)
    assert at(1.5, 1.2)  # inside it (38.7 deg)
    assert not seen[occ].any()
    rows = np.flatnonzero(seen.any(axis=1))
    assert xs[rows].max() < 2.0


def test_local_window_matches_whole_scene():
    scene = build("corridor_L2", 3)
    whole = ground_truth(scene, config=CFG)
    pose = scene.trajectory[len(scene.trajectory) // 2]
    local = local_ground_truth(scene, pose, CFG, whole=whole)
    assert local.grid.shape == (240, 240)
    assert local.grid.resolution_m == 0.05
    crop = whole.crop(local.grid)
    np.testing.assert_array_equal(local.occupied, crop.occupied)
    np.testing.assert_array_equal(local.free, crop.free)
    # the whole-scene grid holds all geometry, so where the window overlaps it the inflation is the same
    di, dj = whole.grid.offset_to(local.grid)
    ii, jj = np.meshgrid(np.arange(240) + di, np.arange(240) + dj, indexing="ij")
    overlap = (ii >= 0) & (ii < whole.grid.shape[0]) & (jj >= 0) & (jj < whole.grid.shape[1])
    assert overlap.sum() > 10000
    np.testing.assert_array_equal(local.costs[overlap], crop.costs[overlap])
    assert local.occupied.sum() > 100 and local.free.sum() > 1000


def test_inflation_radius_is_the_costmaps():
    occ = gt_occupancy(_scene(_box((1.02, -0.33, 0.0), (1.43, 0.21, 0.8))), GRID, CFG)
    from glaresim.grid import inflate

    costs = inflate(occ, GRID.resolution_m, CFG)
    scene = SimpleNamespace(meshes=_scene(_box((1.02, -0.33, 0.0), (1.43, 0.21, 0.8))).meshes, trajectory=[],
                            bounds_xy_m=((0.0, -1.0), (3.0, 1.0)))
    gt = ground_truth(scene, GRID, CFG)
    np.testing.assert_array_equal(gt.costs, costs)
    dist = ndimage.distance_transform_edt(~occ) * GRID.resolution_m
    assert (gt.costs[dist > CFG.inflation_radius_m] == FREE).all()
    assert (gt.costs[(dist > 0) & (dist <= CFG.inflation_radius_m - 0.05)] > FREE).all()


@pytest.mark.parametrize("name", ["corridor_L0", "sunlit_atrium"])
def test_determinism(name):
    a, b, c = build(name, 7), build(name, 7), build(name, 8)
    assert [m.name for m in a.meshes] == [m.name for m in b.meshes]
    for ma, mb in zip(a.meshes, b.meshes, strict=True):
        assert ma.mesh.vertices.tobytes() == mb.mesh.vertices.tobytes()
        assert ma.mesh.faces.tobytes() == mb.mesh.faces.tobytes()
        assert ma.material == mb.material
    assert np.stack(a.trajectory).tobytes() == np.stack(b.trajectory).tobytes()
    assert a.timestamps_s == b.timestamps_s
    verts_a = b"".join(m.mesh.vertices.tobytes() for m in a.meshes)
    verts_c = b"".join(m.mesh.vertices.tobytes() for m in c.meshes)
    assert verts_a != verts_c
    poses_a, poses_c = np.stack(a.trajectory), np.stack(c.trajectory)
    assert poses_a.shape != poses_c.shape or poses_a.tobytes() != poses_c.tobytes()


def test_with_meshes_returns_a_new_scene_whose_ground_truth_has_the_edit():
    from glaresim.errors import SceneError

    scene = build("corridor_L0", 3)
    grid = GridSpec((1.0, -0.6), (40, 24), 0.05)
    before = gt_occupancy(scene, grid, CFG)
    box = SceneMesh("added_box", _box((1.4, -0.2, 0.0), (1.8, 0.2, 0.5)), MATTE)  # on the lattice: 8 x 8 cells
    edited = scene.with_meshes([box], params={"edit": 1})
    after = gt_occupancy(edited, grid, CFG)
    added = after & ~before
    assert added.sum() == 64 and _bbox(added) == (8, 15, 8, 15)
    assert "added_box" not in [m.name for m in scene.meshes] and "edit" not in scene.params  # unchanged
    assert edited.params["edit"] == 1 and edited._mitsuba_cache is not scene._mitsuba_cache
    clutter = next(m.name for m in scene.meshes if m.name.split("_")[0] in ("box", "pillar", "chair"))
    assert clutter not in [m.name for m in scene.with_meshes(remove=[clutter]).meshes]
    with pytest.raises(SceneError, match="already in the scene"):
        scene.with_meshes([SceneMesh("floor", box.mesh, MATTE)])
    with pytest.raises(SceneError, match="lights are attached"):
        scene.with_meshes(remove=["lamp_0"])
    with pytest.raises(SceneError, match="unknown mesh"):
        scene.with_meshes(remove=["nothing"])
