"""The glass layer and 'drm-glass' (issue 42 part 2) on a hand-built pane: the camera sees through it.

The scene (world frame, floor z = 0): a glass pane at x = 2.02 m, |y| <= 0.4 m, 0 <= z <= 2 m, in front of a
wall at x = 4.02 m. The measured depth reads the wall (or the floor) through the pane, ``material_id`` is 4 on
the pane's pixels and ``depth_gt_m`` the pane's depth there: the symptom every depth method drives into.
Planes sit mid-cell (0.05 m cells), so each one occupies one row of cells.
"""

from __future__ import annotations

import numpy as np
import pytest

from glaresim.config import CostmapConfig
from glaresim.costmap import Fuser, GlassEstimate, GlassLayer, fuse_frames, glass_from_ground_truth
from glaresim.errors import ConfigError
from glaresim.frame import Frame, Intrinsics, robot_camera_pose
from glaresim.grid import LETHAL, UNKNOWN, GridSpec, GroundTruthMap

PANE_X_M, WALL_X_M, PANE_HALF_M, PANE_TOP_M = 2.02, 4.02, 0.4, 2.0
INTR = Intrinsics.from_hfov(160, 96, 87.0)
DT_S = 0.1


def ones(frame: Frame) -> np.ndarray:
    """R = 1: every pixel passes the gate, so what differs is the glass alone."""
    return np.ones(frame.shape, np.float32)


def pane_frames(n: int, pane: bool = True, x0_m: float = 0.0, step_m: float = 0.1, k0: int = 0) -> list[Frame]:
    """n frames of a camera (0.5 m high, pitched 10 deg down) driving along +x towards the pane."""
    rays = INTR.ray_directions().astype(np.float64)  # z = 1: t is the z-depth
    frames = []
    for k in range(k0, k0 + n):
        T = robot_camera_pose(x0_m + (k - k0) * step_m, 0.0, 0.5, 10.0)
        d = rays @ T[:3, :3].T
        c = T[:3, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            t_floor = np.where(d[..., 2] < 0, -c[2] / d[..., 2], np.inf)
            t_wall = np.where(d[..., 0] > 0, (WALL_X_M - c[0]) / d[..., 0], np.inf)
            t_pane = np.where(d[..., 0] > 0, (PANE_X_M - c[0]) / d[..., 0], np.inf)
        behind = np.minimum(t_floor, t_wall)
        hit = c + d * np.where(np.isfinite(t_pane), t_pane, 0.0)[..., None]
        on_pane = (pane & np.isfinite(t_pane) & (t_pane < behind) & (np.abs(hit[..., 1]) <= PANE_HALF_M)
                   & (hit[..., 2] >= 0.0) & (hit[..., 2] <= PANE_TOP_M))
        depth = np.where(np.isfinite(behind), behind, 0.0).astype(np.float32)  # sees through the pane
        exact = np.where(on_pane, t_pane, depth).astype(np.float32)
        material = np.where(on_pane, 4, np.where(depth > 0, 1, 0)).astype(np.int32)
        frames.append(Frame(depth_m=depth, intrinsics=INTR, T_world_from_camera=T, timestamp_s=k * DT_S,
                            depth_gt_m=exact, extras={"material_id": material}, meta={"frame_index": k}))
    return frames


GRID = GridSpec.covering((-2.0, -4.0), (6.0, 4.0), 0.05)


def cells(x_m: float, half_m: float) -> np.ndarray:
    """GRID.shape bool: the row of cells holding x = x_m, the columns with centres within |y| <= half_m."""
    _, ys = GRID.centres_xy_m()
    i = int(np.floor((x_m - GRID.origin_xy_m[0]) / GRID.resolution_m))
    out = np.zeros(GRID.shape, bool)
    out[i, np.abs(ys) <= half_m] = True
    return out


PANE = cells(PANE_X_M, PANE_HALF_M)
"""The pane's 16 cells (centres at |y| <= 0.375)."""
WALL = cells(WALL_X_M, 4.0)
BEHIND = np.zeros(GRID.shape, bool)
"""Cells between pane and wall, straight behind the pane (only rays through the glass reach them)."""
_xs, _ys = GRID.centres_xy_m()
BEHIND[np.ix_((_xs > PANE_X_M + 0.1) & (_xs < PANE_X_M + 0.6), np.abs(_ys) <= 0.2)] = True
# O_vis: the pane, and the wall where it is seen beside the pane (|y| > 1 m) within the view (|y| < 3 m)
GT = GroundTruthMap(GRID, PANE | WALL, None, PANE | (WALL & (np.abs(_ys) > 1.0) & (np.abs(_ys) < 3.0)), PANE)


def on_grid(costs: np.ndarray, spec: GridSpec) -> np.ndarray:
    """A map's costs on GRID (255 outside its window)."""
    from glaresim.grid import take_window

    di, dj = spec.offset_to(GRID)
    return take_window(costs, di, dj, GRID.shape, UNKNOWN)


def lambdas(n: int, config: CostmapConfig = CostmapConfig()) -> list[float]:
    """lambda of each of n frames DT_S apart (the first counts one forgetting period)."""
    return [config.step_forgetting(None)] + [config.step_forgetting(DT_S)] * (n - 1)


# --- the estimate and the oracle -----------------------------------------------------------------------


def test_ground_truth_source_is_material_4_at_the_exact_depth():
    frame = pane_frames(1)[0]
    est = glass_from_ground_truth(frame)
    glass = frame.extras["material_id"] == 4
    assert glass.sum() > 500  # the pane fills a good part of the view
    np.testing.assert_array_equal(est.p_glass, glass.astype(np.float32))
    np.testing.assert_array_equal(est.surface_depth_m[glass], frame.depth_gt_m[glass])
    assert not est.surface_depth_m[~glass].any()
    # through the pane the sensor reads what is behind it: the floor beyond or the wall 2 m farther
    assert (frame.depth_m[glass] > est.surface_depth_m[glass]).all()


def test_ground_truth_source_names_what_the_frame_lacks():
    frame = pane_frames(1, k0=7)[0]
    no_material = Frame(frame.depth_m, frame.intrinsics, frame.T_world_from_camera, depth_gt_m=frame.depth_gt_m,
                        meta=frame.meta)
    with pytest.raises(ConfigError, match=r"key 'material_id': frame 7: .*needs the frame's extras\['material_id'\]") \
            as err:
        glass_from_ground_truth(no_material)
    assert err.value.frame == 7
    no_exact = Frame(frame.depth_m, frame.intrinsics, frame.T_world_from_camera, extras=frame.extras, meta=frame.meta)
    with pytest.raises(ConfigError, match=r"key 'depth_gt_m': frame 7: .*exact depth"):
        glass_from_ground_truth(no_exact)


@pytest.mark.parametrize(("p", "d", "message"), [
    (np.zeros((2, 3)), np.zeros((2, 3), np.float32), r"p_glass must be a 2-D float32 array \(H, W\), got float64"),
    (np.zeros(3, np.float32), np.zeros(3, np.float32), r"p_glass must be a 2-D float32 array .* got float32 \(3,\)"),
    (np.zeros((2, 3), np.float32), np.zeros((3, 2), np.float32), r"p_glass \(2, 3\) and surface_depth_m \(3, 2\)"),
    (np.full((2, 3), 1.5, np.float32), np.zeros((2, 3), np.float32), r"p_glass must lie in \[0, 1\], got \[1.5, 1.5\]"),
    (np.zeros((2, 3), np.float32), np.full((2, 3), -1, np.float32), r"surface_depth_m must be >= 0 .* minimum of -1"),
    (np.full((2, 3), np.nan, np.float32), np.zeros((2, 3), np.float32), r"p_glass has non-finite values"),
    (np.zeros((2, 3), np.float32), [[0.0]], r"surface_depth_m must be a 2-D float32 array \(H, W\), got list"),
])
def test_glass_estimate_rejects_bad_maps(p, d, message):
    with pytest.raises(ConfigError, match=message) as err:
        GlassEstimate(p, d)
    assert err.value.key == "glass"


def test_a_missing_or_bad_glass_source_is_a_clear_error():
    frames = pane_frames(1, k0=3)
    with pytest.raises(ConfigError, match=r"key 'glass': method 'drm-glass' needs a glass source"):
        Fuser("drm-glass", reliability=ones)
    with pytest.raises(ConfigError, match="needs a glass source"):
        fuse_frames(frames, "drm-glass", reliability=ones)
    with pytest.raises(ConfigError, match="needs a reliability source"):
        Fuser("drm-glass", glass=glass_from_ground_truth)
    small = GlassEstimate(np.zeros((4, 4), np.float32), np.zeros((4, 4), np.float32))
    with pytest.raises(ConfigError, match=r"frame 3: the glass source returned \(4, 4\) maps for a \(96, 160\) frame"):
        Fuser("drm-glass", reliability=ones, glass=lambda f: small).step(frames[0])
    with pytest.raises(ConfigError, match="a glass source must return a GlassEstimate, got ndarray"):
        Fuser("drm-glass", reliability=ones, glass=lambda f: np.zeros(f.shape, np.float32)).step(frames[0])
    with pytest.raises(ConfigError, match=r"tau_glass must be in \(0, 1\], got 0"):
        GlassLayer(glass_from_ground_truth, tau_glass=0.0)
    # the methods that do not read glass ignore the argument
    assert Fuser("naive", glass=glass_from_ground_truth).depth_method.glass is None


# --- the pane ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("backend", ["grid", "tsdf"])
def test_drm_clears_the_pane_and_drm_glass_marks_it(backend):
    frames = pane_frames(5)
    config = CostmapConfig(backend=backend)
    drm = fuse_frames(frames, "drm", config, reliability=ones, gt=GT)
    glass = fuse_frames(frames, "drm-glass", config, reliability=ones, gt=GT, glass=glass_from_ground_truth)
    c_drm, c_glass = on_grid(drm.costs, drm.spec), on_grid(glass.costs, glass.spec)
    # drm: the rays through the pane cross its cells, so they are free and the cells behind it known free
    assert (c_drm[PANE] == 0).all()
    assert (c_drm[BEHIND] == 0).all()
    assert drm.rows[-1]["or_glass"] == 0.0
    # drm-glass: every pane cell lethal; the cells behind it are neither cleared nor marked by the glass rays
    assert (c_glass[PANE] == LETHAL).all()
    assert glass.rows[-1]["or_glass"] == 1.0
    assert glass.rows[-1]["gt_visible_glass_cells"] == 16
    backend_behind = on_grid(glass.known, glass.spec)  # the backend's own map: never observed behind the pane
    assert not backend_behind[BEHIND].any()
    assert (c_glass[BEHIND] >= 1).all()  # unknown or inflated by the pane, never free
    # the wall beside the pane is marked by both alike
    assert glass.rows[-1]["or_other"] == drm.rows[-1]["or_other"] == 1.0
    assert glass.rows[-1]["for"] <= drm.rows[-1]["for"] + 0.01


def test_the_glass_mark_follows_eq1_in_world_cells_and_clears_when_the_pane_is_gone():
    """p of a pane cell after n frames is 1 - prod(lambda) (eq. (1), w = p_glass = 1), across 4 window moves;
    then frames without the pane, whose rays cross its cells, take it down by lambda per frame."""
    config = CostmapConfig()
    fuser = Fuser("drm-glass", config, reliability=ones, glass=glass_from_ground_truth)
    layer = fuser.layers[0]
    assert isinstance(layer, GlassLayer)
    assert (layer.costs(GRID) == UNKNOWN).all()  # before any frame: no information
    origins = set()
    for frame in pane_frames(5):
        fuser.step(frame)
        assert layer.spec == fuser.spec
        origins.add(layer.spec.origin_xy_m)
    assert len(origins) == 5  # 0.1 m a frame: the window moves 2 cells each time

    def centre() -> tuple[int, int]:  # the pane's middle cell on the layer's current window
        return tuple(layer.spec.cell_of(np.array([[PANE_X_M, 0.0]]))[0])

    lam = lambdas(10, config)
    p_marked = 1.0 - np.prod(lam[:5])
    np.testing.assert_allclose(layer.prob[centre()], p_marked, rtol=1e-5)
    assert layer.occupied[centre()]
    assert (on_grid(fuser.costs(), fuser.spec)[PANE] == LETHAL).all()
    # the pane is removed; the robot drives on: its rays to the wall cross the pane's cells
    without = pane_frames(5, pane=False, x0_m=0.5, k0=5)
    fuser.step(without[0])
    np.testing.assert_allclose(layer.prob[centre()], p_marked * lam[5], rtol=1e-5)
    assert layer.occupied[centre()]  # 0.88 * 0.61 = 0.54: hysteresis keeps it until p < t_off 0.5
    fuser.step(without[1])
    assert not layer.occupied[centre()]  # 0.33
    for frame in without[2:]:
        fuser.step(frame)
    np.testing.assert_allclose(layer.prob[centre()], p_marked * np.prod(lam[5:]), rtol=1e-5)
    costs = on_grid(fuser.costs(), fuser.spec)
    assert (costs[PANE] == 0).all()  # seen free again, by the backend and the layer alike


def test_without_glass_in_view_drm_glass_is_drm_byte_for_byte():
    frames = pane_frames(4, pane=False)
    drm = fuse_frames(frames, "drm", reliability=ones)
    glass = fuse_frames(frames, "drm-glass", reliability=ones, glass=glass_from_ground_truth)
    np.testing.assert_array_equal(glass.costs, drm.costs)
    np.testing.assert_array_equal(glass.prob, drm.prob)


def test_the_layer_never_lowers_the_backend():
    """Where the layer has no mark its costs are 255, so the merged map is the backend's; where it marks, the
    merged cost is the larger of the two."""
    frames = pane_frames(5)
    fuser = Fuser("drm-glass", reliability=ones, glass=glass_from_ground_truth)
    for frame in frames:
        fuser.step(frame)
    backend, layer = fuser.backend.costs(), fuser.layers[0].costs(fuser.spec)
    merged = fuser.costs()
    none = layer == UNKNOWN
    assert none.mean() > 0.9 and (~none).sum() > 16  # the pane and its inflation only
    np.testing.assert_array_equal(merged[none], backend[none])
    both = ~none & (backend != UNKNOWN)
    np.testing.assert_array_equal(merged[both], np.maximum(backend[both], layer[both]))
    np.testing.assert_array_equal(merged[~none & (backend == UNKNOWN)], layer[~none & (backend == UNKNOWN)])


def test_pixels_below_tau_glass_are_not_glass():
    """p_glass 0.4 < tau_glass 0.5 everywhere on the pane: drm-glass is drm there (the pane is cleared)."""
    frames = pane_frames(4)

    def weak(frame: Frame) -> GlassEstimate:
        est = glass_from_ground_truth(frame)
        return GlassEstimate(est.p_glass * np.float32(0.4), est.surface_depth_m)

    drm = fuse_frames(frames, "drm", reliability=ones)
    glass = fuse_frames(frames, "drm-glass", reliability=ones, glass=weak)
    np.testing.assert_array_equal(glass.costs, drm.costs)


# --- the command line --------------------------------------------------------------------------------------


def test_fuse_cli_needs_a_glass_source_for_drm_glass(tmp_path, monkeypatch, capsys):
    from glaresim import shipped
    from glaresim.cli import main

    monkeypatch.setattr(shipped, "shipped_dir", lambda name: tmp_path / "no-models")  # no shipped glass head
    args = ["fuse", "synthetic:corridor", "--method", "drm-glass", "--oracle", "--out", str(tmp_path / "out")]
    assert main(args) == 2
    assert "models/glass.safetensors does not exist: pass --glass gt" in capsys.readouterr().err
    # the scripted corridor has no material classes: the oracle says so, naming the frame
    assert main([*args, "--glass", "gt"]) == 2
    assert "key 'material_id': frame 0: the ground-truth glass source needs" in capsys.readouterr().err
    # the other methods ignore --glass
    assert main(["fuse", "synthetic:corridor", "--method", "naive", "--glass", "gt", "--out", str(tmp_path / "n")]) == 0
