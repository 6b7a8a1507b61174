"""The TSDF map backend (glaresim.costmap.tsdf): Open3D reference, known geometry, RGF, scrolling, errors.

Depth images here are exact z-depths of planes, computed in the test by ray-plane intersection.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from glaresim.config import CostmapConfig
from glaresim.costmap.tsdf import TsdfConfig, TsdfCostmap
from glaresim.errors import ConfigError
from glaresim.frame import Intrinsics, robot_camera_pose

INTR = Intrinsics.from_hfov(160, 96, 87.0)

# Open3D's conventions (../shared/NVBLOX.md): unit weight, no cap, lattice points, floor pixel, d clipped first.
OPEN3D_LIKE = TsdfConfig(weighting="constant", max_weight=None, sample="lattice", pixel="floor", clip="measurement",
                         max_integration_distance_m=math.inf, decay_factor=1.0, min_weight=0.0)

TSDF_ATOL = 1e-5
"""Tolerance on Open3D's normalised TSDF (float32 arithmetic on both sides)."""


def plane_depth(intr: Intrinsics, T: np.ndarray, planes: list[tuple[np.ndarray, float]]) -> np.ndarray:
    """(H, W) float32 z-depth of the nearest of the planes n . p = c (world frame) in front of the camera."""
    rays = intr.ray_directions().reshape(-1, 3).astype(np.float64) @ T[:3, :3].T  # world direction at z_cam = 1
    c = T[:3, 3]
    best = np.full(rays.shape[0], np.inf)
    for n, off in planes:
        n = np.asarray(n, dtype=np.float64)
        denom = rays @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (off - n @ c) / denom
        best = np.where((t > 1e-9) & (t < best), t, best)
    return np.where(np.isfinite(best), best, 0.0).reshape(intr.shape).astype(np.float32)


FLOOR = (np.array([0.0, 0.0, 1.0]), 0.0)


def wall_x(x_m: float) -> tuple[np.ndarray, float]:
    return np.array([1.0, 0.0, 0.0]), x_m


def wall_y(y_m: float) -> tuple[np.ndarray, float]:
    return np.array([0.0, 1.0, 0.0]), y_m


# --- reference: Open3D's VoxelBlockGrid -----------------------------------------------------------------


def _open3d_integrate(o3d, frames, spec, layer0, nz, voxel_m, trunc_m):
    block = 8
    gi0 = round(spec.origin_xy_m[0] / voxel_m)
    gj0 = round(spec.origin_xy_m[1] / voxel_m)
    n = spec.shape[0]
    bx = np.arange(gi0 // block, (gi0 + n - 1) // block + 1)
    by = np.arange(gj0 // block, (gj0 + n - 1) // block + 1)
    bz = np.arange(layer0 // block, (layer0 + nz - 1) // block + 1)
    coords = np.stack(np.meshgrid(bx, by, bz, indexing="ij"), axis=-1).reshape(-1, 3).astype(np.int32)
    vbg = o3d.t.geometry.VoxelBlockGrid(("tsdf", "weight"), (o3d.core.float32, o3d.core.float32), ((1), (1)),
                                        float(voxel_m), block, int(coords.shape[0] + 16))
    keys = o3d.core.Tensor(coords)
    for depth, T in frames:
        extrinsic = o3d.core.Tensor(np.linalg.inv(T), dtype=o3d.core.float64)
        intrinsic = o3d.core.Tensor(INTR.K, dtype=o3d.core.float64)
        image = o3d.t.geometry.Image(o3d.core.Tensor(np.ascontiguousarray(depth)))
        vbg.integrate(keys, image, intrinsic, extrinsic, 1.0, 100.0, float(trunc_m / voxel_m))
    buf = vbg.hashmap().active_buf_indices()
    xyz, idx = vbg.voxel_coordinates_and_flattened_indices(buf)
    idx = idx.numpy()
    tsdf = vbg.attribute("tsdf").numpy().reshape(-1)[idx]
    weight = vbg.attribute("weight").numpy().reshape(-1)[idx]
    ijk = np.rint(xyz.numpy() / voxel_m).astype(np.int64) - np.array([gi0, gj0, layer0])
    inside = np.all((ijk >= 0) & (ijk < np.array([n, n, nz])), axis=1)
    o_tsdf = np.zeros((n, n, nz), np.float32)
    o_weight = np.zeros((n, n, nz), np.float32)
    o_tsdf[tuple(ijk[inside].T)] = tsdf[inside]
    o_weight[tuple(ijk[inside].T)] = weight[inside]
    return o_tsdf, o_weight


def _ambiguous(frames, xs, ys, zs, trunc_m, eps_px=1e-3, eps_m=1e-4):
    """Voxels whose float64 projection sits within eps of a floor boundary, the image edge or d = -trunc in
    some frame: there float32 (Open3D) and float64 (ours) may take different sides."""
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
    p = np.stack([X, Y, Z], axis=-1).reshape(-1, 3)
    amb = np.zeros(p.shape[0], dtype=bool)
    h, w = INTR.shape
    for depth, T in frames:
        q = (p - T[:3, 3]) @ T[:3, :3]
        z = q[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = INTR.fx_px * q[:, 0] / z + INTR.cx_px
            v = INTR.fy_px * q[:, 1] / z + INTR.cy_px
        inb = (z > 0) & (u >= -1) & (u <= w) & (v >= -1) & (v <= h)
        u, v = np.where(inb, u, 0.5), np.where(inb, v, 0.5)
        amb |= inb & ((np.abs(u - np.rint(u)) < eps_px) | (np.abs(v - np.rint(v)) < eps_px))
        ok = inb & (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)
        ui = np.clip(np.floor(u[ok]).astype(np.int64), 0, w - 1)
        vi = np.clip(np.floor(v[ok]).astype(np.int64), 0, h - 1)
        d = depth[vi, ui].astype(np.float64) - z[ok]
        amb[np.flatnonzero(ok)[np.abs(d + trunc_m) < eps_m]] = True
    return amb.reshape(X.shape)


def test_unweighted_integration_matches_open3d():
    o3d = pytest.importorskip("open3d", reason="open3d (the 'tsdf-ref' extra, package open3d-cpu) does not import")
    config = CostmapConfig(size_m=6.0, depth_min_m=1e-6)
    planes = [FLOOR, wall_x(3.02), wall_y(1.13), wall_y(-0.96), (np.array([0.6, 0.8, 0.0]), 2.1)]
    poses = [robot_camera_pose(0.0, 0.0, 0.8, 12.0), robot_camera_pose(0.31, 0.07, 0.8, 15.0, yaw_deg=9.0),
             robot_camera_pose(0.55, -0.12, 0.9, 8.0, yaw_deg=-14.0), robot_camera_pose(0.2, 0.1, 0.7, 20.0, 25.0)]
    frames = [(plane_depth(INTR, T, planes), T) for T in poses]
    m = TsdfCostmap(config, tsdf=OPEN3D_LIKE)
    m.recenter((0.0, 0.0))
    for depth, T in frames:
        m.update(depth, INTR, T, follow=False)
    ours_d, ours_w = m.volume()
    trunc = OPEN3D_LIKE.truncation_m
    o_d, o_w = _open3d_integrate(o3d, frames, m.spec, m.layer0, ours_d.shape[2], config.resolution_m, trunc)
    amb = _ambiguous(frames, *m.sample_points_m(), trunc)
    assert amb.mean() < 0.01  # the exclusion is a thin set
    clear = ~amb
    both = (ours_w > 0) & (o_w > 0) & clear
    assert both.sum() > 20_000  # several walls, the floor and free space in front of them, over four frames
    np.testing.assert_array_equal((ours_w > 0) & clear, (o_w > 0) & clear)  # the same voxels update
    np.testing.assert_allclose(ours_d[both] / trunc, o_d[both], rtol=0, atol=TSDF_ATOL)
    np.testing.assert_allclose(ours_w[both], o_w[both], rtol=0, atol=TSDF_ATOL)
    assert ours_w.max() == 4.0  # unit weight, no cap: a voxel seen by all four frames


# --- known geometry -------------------------------------------------------------------------------------


def _integrate(m: TsdfCostmap, poses, planes, *, dt_s=1.0 / 30.0, rel=None):
    for k, T in enumerate(poses):
        m.update(plane_depth(INTR, T, planes), INTR, T, rel, timestamp_s=k * dt_s)
    return m


def test_flat_wall_zero_crossing_within_1cm():
    wall = 2.63
    poses = [robot_camera_pose(0.05 * k, 0.02 * k, 0.9, 0.0, yaw_deg=20.0 - 4 * k) for k in range(5)]
    m = _integrate(TsdfCostmap(), poses, [FLOOR, wall_x(wall)])
    d, w = m.volume()
    xs, ys, zs = m.sample_points_m()
    found = 0
    for j in np.flatnonzero((ys > -0.6) & (ys < 0.6)):
        for k in np.flatnonzero((zs > 0.5) & (zs < 1.3)):
            col, wc = d[:, j, k], w[:, j, k]
            for i in range(len(xs) - 1):
                if wc[i] > 0 and wc[i + 1] > 0 and col[i] > 0 >= col[i + 1]:
                    x0 = xs[i] + col[i] / (col[i] - col[i + 1]) * (xs[i + 1] - xs[i])
                    assert abs(x0 - wall) <= 0.01, (j, k, x0)
                    found += 1
    assert found > 100
    occ = m.occupied
    i_behind = int(np.flatnonzero(xs > wall)[0])  # the first voxel centre behind the wall: D < 0
    j0 = int(np.argmin(np.abs(ys)))
    assert occ[i_behind, j0]
    assert not occ[:i_behind].any()  # nothing in front of the wall


def test_floor_never_enters_the_band():
    poses = [robot_camera_pose(0.1 * k, 0.0, 0.35, 25.0, yaw_deg=3.0 * k) for k in range(6)]
    m = _integrate(TsdfCostmap(), poses, [FLOOR])
    assert m.known.sum() > 500  # the floor carves the band above it
    assert not m.occupied.any()
    assert not (m.costs() == 254).any()
    d, w = m.volume()
    assert (d[w > 0] > 0).all()  # every observed band voxel lies in front of the floor


def _patch(depth: np.ndarray, value: float) -> np.ndarray:
    out = depth.copy()
    out[30:60, 60:100] = value
    return out


def _phantom_columns(m: TsdfCostmap, phantom_m: float) -> np.ndarray:
    """Columns within 0.2 m of the phantom's plane x = phantom_m (the camera looks along +x from x = 0)."""
    xs, _, _ = m.sample_points_m()
    sel = np.zeros(m.spec.shape, dtype=bool)
    sel[np.abs(xs - phantom_m) < 0.2] = True
    return sel


def _first_positive(d0, w0, d_carve, w_carve, tau):
    """Frames of carving until nvblox's running average D (clipped to +-tau) is > 0."""
    d, w = d0, w0
    for n in range(1, 100):
        d = min(max((d_carve * w_carve + d * w) / (w_carve + w), -tau), tau)
        w = min(w + w_carve, 5.0)
        if d > 0:
            return n
    raise AssertionError("never carved")


def test_phantom_is_carved_within_the_rule_frames():
    t = TsdfConfig()
    tau, phantom, wall = t.truncation_m, 1.5, 3.0
    T = robot_camera_pose(0.0, 0.0, 0.9, 0.0)
    true = plane_depth(INTR, T, [wall_x(wall)])
    m = TsdfCostmap()
    m.update(_patch(true, phantom), INTR, T, timestamp_s=0.0)
    sel = _phantom_columns(m, phantom)
    assert (m.occupied & sel).any()
    # The worst voxel: inside by almost tau (weight 1 / z^2), then carved by the true wall (d = wall - z >= tau:
    # weight 0.1 / z^2, nvblox's distance penalty); the voxel's z only scales both weights.
    z = phantom + tau
    n_rule = _first_positive(-tau, 1.0 / z**2, wall - z, 0.1 / z**2, tau)
    assert n_rule == 2
    for n in range(1, n_rule + 1):
        m.update(true, INTR, T, timestamp_s=n / 30.0)
    assert not (m.occupied & sel).any()


def test_phantom_decays_within_the_rule_frames():
    t = TsdfConfig()
    tau, phantom = t.truncation_m, 1.5
    T = robot_camera_pose(0.0, 0.0, 0.9, 0.0)
    empty = np.zeros(INTR.shape, np.float32)
    m = TsdfCostmap()
    m.update(_patch(empty, phantom), INTR, T, timestamp_s=0.0)
    sel = _phantom_columns(m, phantom)
    assert (m.occupied & sel).any()
    # Inside voxels have d in (-tau, 0]: z in [phantom, phantom + tau), weight 1 / z^2. Frames at 5 Hz: one
    # decay each, the first spared (the last view saw the phantom); a voxel stays observed while W >= min_weight.
    w_hi, w_lo = 1.0 / phantom**2, 1.0 / (phantom + tau) ** 2
    keep = 1 + math.floor(math.log(t.min_weight / w_lo) / math.log(t.decay_factor))  # all still observed
    gone = 1 + math.ceil(math.log(t.min_weight / w_hi) / math.log(t.decay_factor) + 1e-9)  # none left
    # Voxels in front of it (d in (0, tau)) weigh up to 1 / (phantom - tau)^2 and keep the columns known longer.
    unknown = 1 + math.ceil(math.log(t.min_weight / (phantom - tau) ** -2) / math.log(t.decay_factor) + 1e-9)
    assert 20 < keep < gone < unknown < 40
    for f in range(1, unknown + 1):
        m.update(empty, INTR, T, timestamp_s=f * t.decay_period_s)
        if f <= keep:
            assert (m.occupied & sel).any(), f
        if f == gone:
            assert not (m.occupied & sel).any()
    assert not (m.known & sel).any()  # decayed below min_weight: unknown again


def test_gated_pixels_skip_change_nothing():
    T = robot_camera_pose(0.0, 0.0, 0.9, 5.0)
    true = plane_depth(INTR, T, [FLOOR, wall_x(3.0)])
    seen = _patch(true, 1.5)  # a phantom the reliability gates out
    rel = np.ones(INTR.shape, np.float32)
    rel[30:60, 60:100] = 0.0
    a = TsdfCostmap(tsdf=TsdfConfig(gated="skip"))
    a.update(seen, INTR, T, rel, timestamp_s=0.0)
    b = TsdfCostmap()
    b.update(_patch(true, 0.0), INTR, T, timestamp_s=0.0)  # the same pixels as holes
    for x, y in zip(a.volume(), b.volume(), strict=True):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a.costs(), b.costs())


def test_gated_pixels_carve_only():
    T = robot_camera_pose(0.0, 0.0, 0.9, 5.0)
    true = plane_depth(INTR, T, [FLOOR, wall_x(3.0)])
    rel = np.ones(INTR.shape, np.float32)
    rel[30:60, 60:100] = 0.0
    tau = TsdfConfig().truncation_m
    a = TsdfCostmap(tsdf=TsdfConfig(gated="carve"))
    a.update(_patch(true, 1.5), INTR, T, rel, timestamp_s=0.0)
    b = TsdfCostmap()
    b.update(_patch(true, 0.0), INTR, T, timestamp_s=0.0)
    (da, wa), (db, wb) = a.volume(), b.volume()
    diff = (da != db) | (wa != wb)
    assert diff.sum() > 500  # the gated pixels carved the space in front of the phantom
    assert (wb[diff] == 0).all()  # only voxels the holes left alone ...
    np.testing.assert_array_equal(da[diff], np.float32(tau))  # ... and only as free space (d >= tau)
    assert not (a.occupied & ~b.occupied).any()


def test_weight_is_nvblox_weight_times_r():
    T = robot_camera_pose(0.0, 0.0, 0.9, 5.0)
    depth = plane_depth(INTR, T, [FLOOR, wall_x(2.5)])
    a, b = TsdfCostmap(), TsdfCostmap()
    a.update(depth, INTR, T, np.full(INTR.shape, 0.8, np.float32))
    b.update(depth, INTR, T)
    (da, wa), (db, wb) = a.volume(), b.volume()
    np.testing.assert_array_equal(wa > 0, wb > 0)
    np.testing.assert_allclose(da, db, atol=1e-7)  # one frame: D = clip(d) whatever the weight
    uncapped = (wb > 0) & (wb < 5.0)
    np.testing.assert_allclose(wa[uncapped], 0.8 * wb[uncapped], rtol=1e-6)
    # nvblox's inverse_square_tsdf_distance_penalty: 1 / z^2 within tau, 0.1 / z^2 beyond it (z: camera z)
    X, Y, Z = np.meshgrid(*a.sample_points_m(), indexing="ij")
    z = ((np.stack([X, Y, Z], axis=-1) - T[:3, 3]) @ T[:3, :3])[..., 2]
    tau = TsdfConfig().truncation_m
    near = uncapped & (np.abs(db) < tau - 1e-4)
    far = uncapped & (db >= tau)
    assert near.sum() > 1000 and far.sum() > 10_000
    np.testing.assert_allclose(wb[near] * z[near] ** 2, 1.0, rtol=1e-5)
    np.testing.assert_allclose(wb[far] * z[far] ** 2, 0.1, rtol=1e-5)


def test_scrolling_keeps_the_overlap():
    T = robot_camera_pose(0.0, 0.0, 0.9, 5.0)
    m = TsdfCostmap()
    m.update(plane_depth(INTR, T, [FLOOR, wall_x(3.0)]), INTR, T)
    d0, w0 = m.volume()
    occ0 = m.occupied
    spec0 = m.spec
    m.recenter((1.0, -0.55))
    di, dj = spec0.offset_to(m.spec)
    assert (di, dj) == (20, -11)
    d1, w1 = m.volume()
    np.testing.assert_array_equal(w1[: -di, -dj:], w0[di:, : dj])
    np.testing.assert_array_equal(d1[: -di, -dj:], d0[di:, : dj])
    np.testing.assert_array_equal(m.occupied[: -di, -dj:], occ0[di:, : dj])
    assert not w1[-di:].any() and not w1[:, : -dj].any()  # entering columns are unknown
    m.recenter((40.0, 0.0))  # farther than the window: everything is new
    assert not m.volume()[1].any() and not m.known.any()


def test_config_errors_name_the_key():
    with pytest.raises(ConfigError, match=r"TsdfConfig\.weighting must be one of") as err:
        TsdfConfig(weighting="bilinear")
    assert err.value.key == "weighting"
    with pytest.raises(ConfigError, match=r"TsdfConfig\.truncation_m must be positive, got 0"):
        TsdfConfig(truncation_m=0.0)
    with pytest.raises(ConfigError, match=r"decay_factor must be in \(0, 1\]"):
        TsdfConfig(decay_factor=1.5)


def test_every_method_runs_through_the_tsdf_backend():
    from glaresim.costmap import METHODS, Fuser, GlassEstimate, fuse_frames
    from glaresim.costmap.synthetic import corridor_frames, oracle_reliability

    intr = Intrinsics.from_hfov(106, 60, 87.0)
    frames = corridor_frames(4, intr, seed=0)
    config = CostmapConfig(backend="tsdf")
    direct = TsdfCostmap(config)
    for f in frames:
        direct.update_frame(f)
    def no_glass(frame):  # a glass source that sees none: drm-glass runs as drm
        return GlassEstimate(np.zeros(frame.shape, np.float32), np.zeros(frame.shape, np.float32))

    for method in METHODS:
        fuser = Fuser(method, config, oracle_reliability, glass=no_glass)
        assert isinstance(fuser.backend, TsdfCostmap)
        res = fuse_frames(frames, method, config, oracle_reliability, glass=no_glass)
        assert len(res.rows) == len(frames)
        assert res.occupied.any(), method  # the corridor's walls and box
        if method == "naive":  # w = 1 everywhere: the same map as integrating the frames directly
            np.testing.assert_array_equal(res.costs, direct.costs())
    assert Fuser("temporal", config).backend.confirm_frames == 3


def test_update_errors_name_the_array():
    m = TsdfCostmap()
    T = robot_camera_pose(0.0, 0.0, 0.9, 5.0)
    with pytest.raises(ConfigError, match=r"depth_m must have shape \(96, 160\), got \(96, 161\)"):
        m.update(np.zeros((96, 161), np.float32), INTR, T)
    msg = r"reliability must have shape \(96, 160\), got \(2, 2\)"
    with pytest.raises(ConfigError, match=msg) as err:
        m.update(np.zeros((96, 160), np.float32), INTR, T, np.ones((2, 2), np.float32))
    assert err.value.key == "reliability"
