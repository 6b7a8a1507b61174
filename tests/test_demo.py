"""The README's demo: a rendered room whose exact depth and grid match the room's geometry."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from glaresim.cli import main
from glaresim.demo import BOX_CENTRE_M, BOX_SIZE_M, WALL_X_M, robot_camera_pose
from glaresim.frame import Intrinsics


def test_demo_outputs_match_geometry(tmp_path: Path) -> None:
    assert main(["demo", "--out", str(tmp_path), "--width", "96", "--height", "64"]) == 0
    for name in ("image.png", "depth.png", "occupancy.png", "summary.json"):
        assert (tmp_path / name).stat().st_size > 0
    s = json.loads((tmp_path / "summary.json").read_text())
    # Camera 0.35 m high pitched 10 deg down: the centre pixel's ray meets the box front face (x = 1.3 m)
    # near height 0.35 - 1.3 tan(10 deg) = 0.12 m, inside the 0.4 m box.
    front_x = BOX_CENTRE_M[0] - BOX_SIZE_M / 2
    intr = Intrinsics.from_hfov(96, 64, 87.0)
    ray_cam = np.array([(48 - intr.cx_px) / intr.fx_px, (32 - intr.cy_px) / intr.fy_px, 1.0])
    ray_world = robot_camera_pose(0.0, 0.0, 0.35, 10.0)[:3, :3] @ ray_cam
    hit_z = 0.35 + ray_world[2] * front_x / ray_world[0]
    assert 0.0 < hit_z < BOX_SIZE_M
    assert s["depth_at_centre_m"] == pytest_approx(front_x / ray_world[0])  # z-depth: ray_cam has z = 1
    # The nearest occupied cell is the box's front face at x = 1.3 m (the cell [1.25, 1.30) or [1.30, 1.35)).
    assert 1.25 <= s["nearest_occupied_x_m"] <= 1.35
    assert s["occupied_cells"] > 0 and s["lethal_cells"] == s["occupied_cells"]


def pytest_approx(value: float):
    import pytest

    return pytest.approx(value, abs=1e-3)


def test_demo_grid_has_wall_row() -> None:
    from glaresim.demo import run_demo

    res = run_demo(Path("/tmp/glaresim-demo-test"), width=96, height=64, spp=1)
    xs, _ = res.grid.centres_xy_m()
    rows = np.unique(np.argwhere(res.occupied)[:, 0])
    assert np.isclose(xs[rows].max(), WALL_X_M + 0.025, atol=0.03)
