"""Intrinsics round trips and Frame validation errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from glaresim.config import CostmapConfig, SensorConfig
from glaresim.frame import Frame, Intrinsics, Labels, check_pose, sanitize_depth


@pytest.fixture
def intr() -> Intrinsics:
    return Intrinsics(430.14, 430.14, 423.5, 239.5, 848, 480)


def test_backproject_then_project_returns_pixel(intr: Intrinsics) -> None:
    rng = np.random.default_rng(0)
    uv = rng.uniform([0, 0], [848, 480], size=(1000, 2))
    depth = rng.uniform(0.17, 10.0, size=1000)
    back = intr.project(intr.backproject(uv, depth))
    np.testing.assert_allclose(back, uv, atol=1e-4)


def test_project_known_point(intr: Intrinsics) -> None:
    # A point 1 m right, 0.5 m down, 2 m ahead: u = fx * 0.5 + cx, v = fy * 0.25 + cy.
    uv = intr.project(np.array([[1.0, 0.5, 2.0]]))
    np.testing.assert_allclose(uv, [[430.14 * 0.5 + 423.5, 430.14 * 0.25 + 239.5]])


def test_backproject_image_matches_pointwise(intr: Intrinsics) -> None:
    depth = np.full(intr.shape, 2.0, dtype=np.float32)
    pts = intr.backproject_image(depth)
    assert pts.shape == (480, 848, 3)
    expected = intr.backproject(np.array([[10.0, 20.0]]), np.array([2.0]))[0]
    np.testing.assert_allclose(pts[20, 10], expected, rtol=1e-6)


def test_sensor_default_focal_matches_real_unit() -> None:
    assert SensorConfig().fx_px == pytest.approx(430.14, abs=1e-6)
    assert SensorConfig().depth_min_m == pytest.approx(430.14 * 0.050 / 126, abs=0.002)


def test_scaled_and_hfov(intr: Intrinsics) -> None:
    half = intr.scaled(424, 240)
    assert half.fx_px == pytest.approx(215.07)
    assert half.cx_px == pytest.approx(211.5)
    assert half.hfov_deg == pytest.approx(intr.hfov_deg)
    assert Intrinsics.from_hfov(160, 96, 90.0).fx_px == pytest.approx(80.0)


def test_costmap_defaults_are_tables_ii_iii() -> None:
    c = CostmapConfig()
    assert (c.resolution_m, c.z_min_m, c.z_max_m, c.inflation_radius_m, c.mark_range_m) == (0.05, 0.1, 2.0, 0.55, 5.0)
    assert (c.t_on, c.t_off, c.forgetting, c.cells) == (0.7, 0.5, 0.85, 240)
    # RGF's gate reads R as a correct-match probability (match_noise_px) at 0.55; the paper's literal update
    # (eq. (1) per frame, tau_R 0.3 on the raw R) stays available by name
    assert (c.update_rule, c.tau_r, c.match_noise_px) == ("gate", 0.55, 0.13)
    p = CostmapConfig.paper()
    assert (p.update_rule, p.tau_r, p.match_noise_px, p.forgetting_period_s) == ("eq1", 0.3, None, None)
    assert (p.resolution_m, p.t_on, p.forgetting) == (c.resolution_m, c.t_on, c.forgetting)
    assert CostmapConfig.paper(tau_r=0.2).tau_r == 0.2


def _frame(**kw):
    intr = Intrinsics.from_hfov(8, 6, 90.0)
    args = {"depth_m": np.ones((6, 8), np.float32), "intrinsics": intr}
    args.update(kw)
    return Frame(**args)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"depth_m": np.ones((6, 7), np.float32)}, r"Frame.depth_m must have shape \(6, 8\), got \(6, 7\)"),
        ({"depth_m": np.ones((6, 8), np.float64)}, r"Frame.depth_m must have dtype float32, got float64"),
        ({"depth_m": np.full((6, 8), np.nan, np.float32)}, r"Frame.depth_m contains NaN or inf"),
        ({"depth_m": np.full((6, 8), -1.0, np.float32)}, r"Frame.depth_m has negative values"),
        ({"rgb": np.zeros((6, 8, 3), np.float32)}, r"Frame.rgb must have dtype uint8"),
        ({"rgb": np.zeros((6, 8), np.uint8)}, r"Frame.rgb must have shape \(6, 8, 3\)"),
        ({"ir_left": np.zeros((6, 8), np.int32)}, r"Frame.ir_left must have dtype uint8/uint16"),
        ({"T_world_from_camera": np.eye(3)}, r"Frame.T_world_from_camera must have shape \(4, 4\)"),
        ({"T_world_from_camera": np.diag([2.0, 1, 1, 1])}, r"Frame.T_world_from_camera is not rigid"),
        ({"T_world_from_camera": np.diag([-1.0, 1, 1, 1])}, r"Frame.T_world_from_camera is not rigid"),
        ({"timestamp_s": math.inf}, r"Frame.timestamp_s must be finite"),
        ({"extras": {"normals_cam": np.zeros((5, 8, 3), np.float32)}}, r"Frame.extras\['normals_cam'\] must have"),
    ],
)
def test_frame_validation_names_field(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        _frame(**kwargs)


def test_frame_points_world_uses_pose() -> None:
    T = np.eye(4)
    T[:3, 3] = [1.0, 2.0, 3.0]
    f = _frame(T_world_from_camera=T)
    pts = f.points_world()
    np.testing.assert_allclose(pts[..., 2], 4.0)  # z-depth 1 m along the camera z, shifted by 3 m


def test_labels_validation() -> None:
    z = np.zeros((4, 4), bool)
    with pytest.raises(ValueError, match=r"Labels.reliability_soft must have dtype float32"):
        Labels(z, z, z.astype(np.float32), z.astype(np.float64))


def test_check_pose_rejects_bad_last_row() -> None:
    T = np.eye(4)
    T[3, 0] = 1.0
    with pytest.raises(ValueError, match="last row"):
        check_pose(T)


def test_sanitize_depth_converts_units_and_nan() -> None:
    raw = np.array([[1000, 0], [2500, 65535]], dtype=np.uint16)
    np.testing.assert_allclose(sanitize_depth(raw, units_m=0.001), [[1.0, 0.0], [2.5, 65.535]], rtol=1e-6)
    d = sanitize_depth(np.array([[np.nan, 1.0], [-2.0, np.inf]], dtype=np.float32))
    np.testing.assert_array_equal(d, [[0.0, 1.0], [0.0, 0.0]])
