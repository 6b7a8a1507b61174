"""Known-answer tests of the costmap update: projection, clearing, eq. (1), hysteresis, inflation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from glaresim.config import CostmapConfig
from glaresim.costmap import LocalCostmap, NumpyCostmap, inflate_cropped, kernels
from glaresim.costmap.synthetic import NoisyReliability, corridor_frames
from glaresim.frame import Intrinsics, robot_camera_pose
from glaresim.grid import GridSpec, inflate

CFG = CostmapConfig()
INTR = Intrinsics.from_hfov(160, 96, 87.0)
WALL_X = 2.025  # a cell centre on the 0.05 m lattice, so no point sits on a cell edge
CAM_Z = 0.35


def _scene_depth(wall_x: float | None, pitch_deg: float = 0.0,
                 intr: Intrinsics = INTR) -> tuple[np.ndarray, np.ndarray]:
    """z-depth of a floor (z = 0) and an optional wall x = wall_x seen from robot_camera_pose(0, 0, 0.35, pitch)."""
    T = robot_camera_pose(0.0, 0.0, CAM_Z, pitch_deg)
    d = intr.ray_directions().astype(np.float64) @ T[:3, :3].T  # z_cam = 1: t is z-depth
    with np.errstate(divide="ignore"):
        t_floor = np.where(d[..., 2] < 0, -CAM_Z / d[..., 2], np.inf)
        t_wall = np.where(d[..., 0] > 0, (wall_x - 0.0) / d[..., 0], np.inf) if wall_x is not None else np.inf
    t = np.minimum(t_floor, t_wall)
    return np.where(np.isfinite(t), t, 0.0).astype(np.float32), T


def _cell_centres(spec: GridSpec) -> tuple[np.ndarray, np.ndarray]:
    xs, ys = spec.centres_xy_m()
    return np.meshgrid(xs, ys, indexing="ij")


def test_single_wall_frame_marks_exactly_the_wall_and_clears_in_front():
    depth, T = _scene_depth(WALL_X)
    m = LocalCostmap(CFG, stride=1)
    ev = m.update(depth, INTR, T)
    spec = m.spec
    i_wall = math.floor((WALL_X - spec.origin_xy_m[0]) / spec.resolution_m)
    # Visible wall segment: y between the outermost pixel-centre rays at x = WALL_X (y = -x_cam).
    y_lo = -(INTR.width - 1 - INTR.cx_px) / INTR.fx_px * WALL_X
    y_hi = (INTR.cx_px - 0) / INTR.fx_px * WALL_X
    _, ys = spec.centres_xy_m()
    y0 = ys - spec.resolution_m / 2
    cols = np.flatnonzero((y0 + spec.resolution_m > y_lo) & (y0 <= y_hi))
    expected = np.zeros(spec.shape, bool)
    expected[i_wall, cols] = True
    np.testing.assert_array_equal(ev.mark_cnt > 0, expected)
    free = ev.free  # wall cells may be crossed too (wall-base returns below the band); evidence wins there
    np.testing.assert_allclose(m.prob[expected], 1 - CFG.forgetting, rtol=1e-6)
    assert float(m.prob[~expected].max()) == 0.0
    X, Y = _cell_centres(spec)
    assert not free[X > WALL_X + spec.resolution_m / 2].any(), "nothing behind the wall may be cleared"
    # Cells well inside the visible wedge in front of the wall are free. Floor is visible from
    # CAM_Z / tan(vertical half-FOV) ahead; rays to the wall cross the nearer cells anyway.
    half = math.atan(INTR.cx_px / INTR.fx_px)
    margin = 2 * spec.resolution_m
    inside = (X > 0.1) & (X < WALL_X - spec.resolution_m) & (np.abs(Y) < X * math.tan(half) - margin)
    assert inside.sum() > 500
    assert free[inside].all()
    for _ in range(7):  # 1 - 0.85^8 = 0.727 >= T_on
        m.update(depth, INTR, T)
    np.testing.assert_array_equal(m.occupied, expected)


def test_zero_weights_give_no_evidence_at_all():
    depth, T = _scene_depth(WALL_X)
    m = LocalCostmap(CFG, stride=1)
    for _ in range(15):
        ev = m.update(depth, INTR, T, reliability=np.zeros(depth.shape, np.float32))
    assert ev.mark_cnt.sum() == 0
    assert not m.occupied.any() and not m.known.any()
    assert float(m.prob.max()) == 0.0
    assert ev.free.sum() == 0  # a gated pixel cannot vouch for the cells in front of it either
    # Gate: R exactly tau_R gives no evidence; just above does, of both kinds.
    ev = m.update(depth, INTR, T, reliability=np.full(depth.shape, CFG.tau_r, np.float32))
    assert ev.mark_cnt.sum() == 0 and ev.free.sum() == 0
    above = np.nextafter(np.float32(CFG.tau_r), 1)
    ev = m.update(depth, INTR, T, reliability=np.full(depth.shape, above, np.float32))
    assert ev.mark_cnt.sum() > 0 and ev.free.sum() > 500
    np.testing.assert_array_equal(ev.free_w[ev.free], above)


@pytest.mark.parametrize("w", [1.0, 0.8, 0.6])
def test_repeated_observations_follow_the_rate_rule(w):
    """'rate': p_n = 1 - lambda^(n w): w = 1 is eq. (1); any w > tau_R converges to 1, w sets the speed."""
    depth, T = _scene_depth(WALL_X)
    m = LocalCostmap(CostmapConfig(update_rule="rate"), stride=1)
    rel = np.full(depth.shape, w, np.float32)
    lam = CFG.forgetting
    for n in range(1, 25):
        ev = m.update(depth, INTR, T, reliability=None if w == 1.0 else rel)
        wall = ev.mark_cnt > 0
        want = 1 - lam ** (n * w)
        np.testing.assert_allclose(m.prob[wall], want, rtol=2e-6)
        assert m.occupied[wall].all() == (want >= CFG.t_on)
    assert m.occupied[wall].all()  # 1 - 0.85^14.4 = 0.90 even at w = 0.6 (just above tau_R 0.55)


@pytest.mark.parametrize("w", [1.0, 0.8])
def test_repeated_observations_follow_eq1_literally(w):
    """'eq1' (the paper's literal eq. (1)): p_n = w (1 - lambda^n), so a cell never exceeds w."""
    cfg = CostmapConfig(update_rule="eq1")
    depth, T = _scene_depth(WALL_X)
    m = LocalCostmap(cfg, stride=1)
    rel = np.full(depth.shape, w, np.float32)
    lam = cfg.forgetting
    for n in range(1, 13):
        ev = m.update(depth, INTR, T, reliability=None if w == 1.0 else rel)
        wall = ev.mark_cnt > 0
        np.testing.assert_allclose(m.prob[wall], np.float32(w) * (1 - lam**n), rtol=2e-6)
        # hysteresis turn-on exactly when w (1 - lambda^n) >= T_on
        assert m.occupied[wall].all() == (w * (1 - lam**n) >= cfg.t_on)


def test_gate_rule_updates_unweighted():
    cfg = CostmapConfig(update_rule="gate")
    depth, T = _scene_depth(WALL_X)
    m = LocalCostmap(cfg, stride=1)
    for n in range(1, 6):
        ev = m.update(depth, INTR, T, reliability=np.full(depth.shape, 0.4, np.float32))
        np.testing.assert_allclose(m.prob[ev.mark_cnt > 0], 1 - cfg.forgetting**n, rtol=2e-6)


def test_forgetting_follows_time_not_frames():
    cfg = CostmapConfig()
    assert cfg.step_forgetting(None) == cfg.forgetting
    assert cfg.step_forgetting(1 / 30) == pytest.approx(0.85)
    assert cfg.step_forgetting(0.1) == pytest.approx(0.85**3)
    assert cfg.step_forgetting(5.0) == pytest.approx(0.85**6)  # capped at max_gap_s = 0.2 s
    assert cfg.step_forgetting(0.0) == cfg.step_forgetting(-1.0) == cfg.step_forgetting(float("nan")) == 0.85
    assert CostmapConfig(forgetting_period_s=None).step_forgetting(0.5) == 0.85  # per frame (literal)
    # a wall seen at 10 Hz for 0.6 s ends where one seen at 30 Hz does
    depth, T = _scene_depth(WALL_X)
    rel = np.full(depth.shape, 0.7, np.float32)
    probs = []
    for hz in (30, 10, 5):
        m = LocalCostmap(cfg, stride=1)
        for k in range(round(0.6 * hz) + 1):
            ev = m.update(depth, INTR, T, reliability=rel, timestamp_s=k / hz)
        probs.append(m.prob[ev.mark_cnt > 0])
    np.testing.assert_allclose(probs[1], probs[0], rtol=1e-5)
    np.testing.assert_allclose(probs[2], probs[0], rtol=1e-5)


def test_hysteresis_keeps_a_cell_on_between_t_off_and_t_on():
    shape = (1, 1)
    prob, known, occ = np.zeros(shape, np.float32), np.zeros(shape, bool), np.zeros(shape, bool)
    streak = np.zeros(shape, np.int32)
    hit = (np.ones(shape), np.ones(shape, np.int32), np.zeros(shape, bool), np.zeros(shape, np.float32))
    seen_free = (np.zeros(shape), np.zeros(shape, np.int32), np.ones(shape, bool), np.ones(shape, np.float32))
    lam = CFG.forgetting

    def step(evidence):
        kernels.update_cells(*evidence, prob, known, occ, streak, lam, kernels.RULES["rate"], 1, CFG.t_on,
                             CFG.t_off)
        return float(prob[0, 0]), bool(occ[0, 0])

    trace = [step(hit) for _ in range(8)]
    assert [o for _, o in trace] == [p >= 0.7 for p, _ in trace]
    assert trace[-1][1] and trace[-2][0] < 0.7  # turned on at frame 8
    p, on = step(seen_free)  # 0.727 * 0.85 = 0.618: between T_off and T_on, stays on
    assert CFG.t_off <= p < CFG.t_on and on
    p, on = step(seen_free)  # 0.525: still on
    assert CFG.t_off <= p < CFG.t_on and on
    p, on = step(seen_free)  # 0.446 < T_off: off
    assert p < CFG.t_off and not on
    p, on = step(hit)  # 0.529: between the thresholds again, stays off
    assert CFG.t_off <= p < CFG.t_on and not on
    np.testing.assert_allclose(p, ((1 - lam**8) * lam**3) * lam + (1 - lam), rtol=1e-6)


def test_unobserved_cells_keep_their_probability():
    depth, T = _scene_depth(WALL_X)
    m = LocalCostmap(CFG, stride=1)
    for _ in range(3):
        m.update(depth, INTR, T)
    before = m.prob.copy()
    m.update(np.zeros_like(depth), INTR, T)  # all holes: nothing observed
    np.testing.assert_array_equal(m.prob, before)


def test_confirmation_withholds_evidence_for_k_minus_one_frames():
    depth, T = _scene_depth(WALL_X)
    m = LocalCostmap(CFG, confirm_frames=3, stride=1)
    for n in range(1, 6):
        ev = m.update(depth, INTR, T)
        wall = ev.mark_cnt > 0
        expected = 0.0 if n < 3 else 1 - CFG.forgetting ** (n - 2)
        np.testing.assert_allclose(m.prob[wall], expected, rtol=2e-6, atol=1e-7)


def test_floor_rays_clear_to_their_end_and_mirror_spikes_stop_at_the_floor():
    intr = Intrinsics.from_hfov(160, 96, 87.0)
    floor, T = _scene_depth(None, pitch_deg=20.0, intr=intr)
    m = LocalCostmap(CFG, stride=1)
    ev_floor = m.update(floor, intr, T)
    assert ev_floor.mark_cnt.sum() == 0
    spec = m.spec
    X, _ = _cell_centres(spec)
    far_floor_m = float(floor[floor > 0].max())  # z-depth; the world x of a floor point is at most that
    free_floor = ev_floor.free.copy()
    assert free_floor.sum() > 300
    # Mirror spikes: every floor depth doubled (virtual surface below the floor).
    m2 = LocalCostmap(CFG, stride=1)
    ev_spike = m2.update(floor * 2.0, intr, T)
    assert ev_spike.mark_cnt.sum() == 0
    assert not ev_spike.free[X > far_floor_m + spec.resolution_m].any()
    # the floor crossing of each spike ray is the true floor point, so the cleared cells agree
    diff = np.count_nonzero(ev_spike.free ^ free_floor)
    assert diff <= 0.02 * free_floor.sum()


def test_holes_give_no_evidence_and_out_of_range_rays_clear_to_the_clear_range():
    depth = np.zeros(INTR.shape, np.float32)
    T = robot_camera_pose(0.0, 0.0, CAM_Z, 0.0)
    m = LocalCostmap(CFG, stride=1)
    ev = m.update(depth, INTR, T)
    assert ev.mark_cnt.sum() == 0 and not ev.free.any()
    # One horizontal ray (the principal row, centre column) reading 12 m: beyond the 10 m depth range.
    v, u = int(INTR.cy_px), round(INTR.cx_px)
    row_ray = INTR.ray_directions()[v, u]
    depth[v, u] = 12.0
    ev = m.update(depth, INTR, T)
    assert ev.mark_cnt.sum() == 0
    free_x = m.spec.centres_xy_m()[0][np.nonzero(ev.free)[0]]
    reach = CFG.clear_range_m * 1.0 / math.hypot(1.0, row_ray[0]) * 1.0
    assert free_x.max() == pytest.approx(math.floor(reach / 0.05) * 0.05 + 0.025, abs=0.051)
    assert free_x.max() <= CFG.clear_range_m + 0.05


def test_point_clears_in_front_but_not_its_own_cell_and_gated_point_clears_nothing():
    full, T = _scene_depth(WALL_X)
    v, u = int(INTR.cy_px), round(INTR.cx_px)  # a pixel seeing the wall at camera height
    depth = np.zeros_like(full)
    depth[v, u] = full[v, u]
    m = LocalCostmap(CFG, stride=1)
    ev = m.update(depth, INTR, T, reliability=np.zeros(depth.shape, np.float32))
    assert ev.mark_cnt.sum() == 0 and not ev.free.any()
    ev = m.update(depth, INTR, T, reliability=np.full(depth.shape, 0.9, np.float32))
    spec = m.spec
    i_wall = math.floor((WALL_X - spec.origin_xy_m[0]) / spec.resolution_m)
    ci, cj = ev.camera_cell
    assert ev.mark_cnt.sum() == 1
    ii, jj = np.nonzero(ev.free)
    np.testing.assert_array_equal(np.sort(ii), np.arange(ci, i_wall))  # camera cell .. the cell before the wall
    assert set(jj.tolist()) <= {cj - 1, cj}
    np.testing.assert_allclose(ev.free_w[ii, jj], 0.9)


def test_window_scrolls_without_losing_cells_that_stay():
    depth, T = _scene_depth(WALL_X)
    m = LocalCostmap(CFG, stride=1)
    for _ in range(8):
        m.update(depth, INTR, T)
    occ_world = {tuple(np.round(xy, 6)) for xy in _occupied_xy(m)}
    m.recenter((1.0, -0.5))  # 20 cells along x, -10 along y
    assert {tuple(np.round(xy, 6)) for xy in _occupied_xy(m)} == occ_world
    # cells that entered the window are unknown
    assert not m.known[-20:, :].any() and not m.known[:, :10].any()
    m.recenter((7.5, 0.0))  # wall now behind the window's lower edge (x from 1.5)
    assert {tuple(np.round(xy, 6)) for xy in _occupied_xy(m)} == occ_world
    m.recenter((9.0, 0.0))  # window starts at x = 3.0: the wall left it
    assert not m.occupied.any()


def _occupied_xy(m: LocalCostmap) -> np.ndarray:
    xs, ys = m.spec.centres_xy_m()
    i, j = np.nonzero(m.occupied)
    return np.stack([xs[i], ys[j]], 1)


def test_inflation_costs_match_nav2_formula_at_sampled_distances():
    occ = np.zeros((41, 41), bool)
    occ[20, 20] = True
    known = np.ones_like(occ)
    costs = inflate_cropped(occ, known, CFG)
    res, r_in, r_inf, k = CFG.resolution_m, CFG.inscribed_radius_m, CFG.inflation_radius_m, CFG.cost_scaling_factor
    for di, dj in [(0, 0), (1, 0), (3, 3), (4, 0), (5, 0), (4, 3), (6, 0), (7, 2), (8, 0), (10, 0), (11, 0), (12, 0),
                   (8, 8), (0, 9)]:
        d = res * math.hypot(di, dj)
        if d == 0:
            want = 254
        elif d <= r_in:
            want = 253
        elif d <= r_inf:
            want = int(252 * math.exp(-k * (d - r_in)))
        else:
            want = 0
        assert costs[20 + di, 20 + dj] == want, (di, dj, d)
    # cropping to the obstacles' box changes nothing
    rng = np.random.default_rng(3)
    occ = rng.random((120, 120)) < 0.002
    known = rng.random((120, 120)) < 0.7
    np.testing.assert_array_equal(inflate_cropped(occ, known, CFG), inflate(occ, 0.05, CFG, unknown=~known))


def test_numba_update_equals_numpy_reference():
    frames = corridor_frames(10, Intrinsics.from_hfov(212, 120, 89.0), seed=1)
    rel = NoisyReliability(0.2, seed=2)
    a, b = LocalCostmap(CFG, stride=1), NumpyCostmap(CFG, stride=1)
    a2, b2 = LocalCostmap(CFG, confirm_frames=2, stride=2), NumpyCostmap(CFG, confirm_frames=2, stride=2)
    for f in frames:
        r = rel(f)
        for x, y, rr in ((a, b, r), (a2, b2, None)):
            ex = x.update_frame(f, reliability=rr)
            ey = y.update_frame(f, reliability=rr)
            np.testing.assert_array_equal(ex.mark_cnt, ey.mark_cnt)
            np.testing.assert_allclose(ex.mark_sum, ey.mark_sum, rtol=1e-12)
            np.testing.assert_array_equal(ex.free, ey.free)
            np.testing.assert_allclose(x.prob, y.prob, rtol=1e-6, atol=1e-7)
            np.testing.assert_array_equal(x.known, y.known)
            np.testing.assert_array_equal(x.occupied, y.occupied)
    assert a.occupied.any() and a2.occupied.any()
    np.testing.assert_array_equal(a.costs(), b.costs())


def test_update_rejects_bad_shapes():
    m = LocalCostmap(CFG)
    depth, T = _scene_depth(WALL_X)
    with pytest.raises(ValueError, match="depth_m must have shape"):
        m.update(depth[:10], INTR, T)
    with pytest.raises(ValueError, match="reliability must have shape"):
        m.update(depth, INTR, T, reliability=np.ones((3, 3), np.float32))
    with pytest.raises(ValueError, match="stride"):
        LocalCostmap(CFG, stride=0)


def test_match_reliability_divides_out_the_range_share_of_correct_matches():
    from math import erf, sqrt

    from glaresim.costmap import match_reliability

    fx, b, sigma = 215.0, 0.05, 0.13
    depth = np.array([[0.0, 0.5, 2.0, 4.5]], np.float32)
    share = [1.0] + [erf(0.02 * fx * b / (sqrt(2) * sigma * d)) for d in (0.5, 2.0, 4.5)]
    assert 0.58 < share[2] < 0.60 and 0.28 < share[3] < 0.30  # the figures the docstring quotes
    rel = np.array([[0.6, 0.5, 0.5, 0.29]], np.float32)
    out = match_reliability(rel, depth, fx, b, sigma)
    np.testing.assert_allclose(out[0, :3], [0.6, 0.5 / share[1], 0.5 / share[2]], rtol=1e-5)
    assert out[0, 3] == 1.0  # 0.29 / 0.287 > 1: capped; a correct far-wall pixel passes tau_R
    np.testing.assert_array_equal(match_reliability(np.zeros_like(rel), depth, fx, b, sigma), 0.0)
    with pytest.raises(ValueError, match="same"):
        match_reliability(rel, depth[:, :2], fx, b, sigma)
    with pytest.raises(ValueError, match="positive"):
        match_reliability(rel, depth, fx, b, 0.0)


def test_match_noise_lets_rgf_mark_a_far_wall_its_raw_reliability_gates():
    from glaresim.costmap import Fuser
    from glaresim.frame import Frame

    wall_x = 4.525
    depth, T = _scene_depth(wall_x)
    rel = np.full(depth.shape, 0.25, np.float32)  # what a calibrated R gives correct pixels at 4.5 m (160 px)
    frames = [Frame(depth, INTR, T, timestamp_s=0.1 * k) for k in range(4)]
    marked = {}
    for noise in (None, 0.13):
        f = Fuser("drm", CostmapConfig(update_rule="gate", match_noise_px=noise), reliability=lambda fr: rel, stride=1)
        for fr in frames:
            f.step(fr)
        i_wall = math.floor((wall_x - f.map.spec.origin_xy_m[0]) / f.map.spec.resolution_m)
        marked[noise] = int(f.map.occupied[i_wall].sum())
    assert marked[None] == 0  # R 0.25 <= tau_R: gated, the wall never enters the map
    assert marked[0.13] > 20  # as a correct-match probability: the visible wall segment is marked
