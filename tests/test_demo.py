"""The README's demo on tiny settings: outputs exist and its exact depth agrees with the scene's meshes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from glaresim.cli import main
from glaresim.demo import DEMO_SCENE, DEMO_SEED, run_demo
from glaresim.frame import robot_camera_pose


def test_robot_camera_pose_axes() -> None:
    T = robot_camera_pose(1.0, 2.0, 0.35, 0.0, 90.0)
    np.testing.assert_allclose(T[:3, 2], [0.0, 1.0, 0.0], atol=1e-12)  # optical z = world +y (yaw 90 deg)
    np.testing.assert_allclose(T[:3, 1], [0.0, 0.0, -1.0], atol=1e-12)  # optical y = down
    np.testing.assert_allclose(T[:3, 3], [1.0, 2.0, 0.35])


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("demo")
    return run_demo(out, width=106, height=60, frames=2, stride=30, spp=4)


def test_demo_writes_its_outputs(demo) -> None:
    for name in ("side_by_side.png", "costmap_naive.png", "costmap_gating.png", "scene.png", "summary.json"):
        assert (demo.out_dir / name).stat().st_size > 0, name
    s = json.loads((demo.out_dir / "summary.json").read_text())
    assert s["scene"] == DEMO_SCENE and s["glare_level"] == "L2" and s["trajectory_poses"] == [0, 30]
    assert 0.0 <= s["hole_rate"] <= 1.0
    for method in ("naive", "gating"):
        row = s["methods"][method]
        assert set(row) == {"FOR", "FSR", "OR", "OR_glass", "OR_other", "lethal_cells", "visible_obstacle_cells"}
        assert row["visible_obstacle_cells"] > 0  # the corridor's walls are in view: OR has a denominator
        assert row["OR"] is None or 0.0 <= row["OR"] <= 1.0


def test_demo_exact_depth_matches_the_scene_meshes(demo) -> None:
    """Rays cast with trimesh against the scene's own meshes give the frame's exact z-depth."""
    from glaresim.scene import build, load_spec

    scene = build(load_spec(DEMO_SCENE), DEMO_SEED)
    mesh = trimesh.util.concatenate([m.mesh for m in scene.meshes])
    frame = demo.frames[0]
    rng = np.random.default_rng(0)
    h, w = frame.shape
    uv = np.stack([rng.integers(5, w - 5, 40), rng.integers(5, h - 5, 40)], axis=1).astype(np.float64)
    rays_cam = frame.intrinsics.backproject(uv, np.ones(len(uv)))
    T = frame.T_world_from_camera
    dirs = rays_cam @ T[:3, :3].T
    origins = np.repeat(T[None, :3, 3], len(uv), axis=0)
    unit = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    first = dict(enumerate(_first_hits(origins, unit, mesh.triangles)))
    checked = 0
    for k, dist in first.items():
        if not np.isfinite(dist):
            continue
        z_expected = dist / np.linalg.norm(rays_cam[k])  # ray distance -> z-depth (rays_cam has z = 1)
        z = frame.depth_gt_m[int(uv[k, 1]), int(uv[k, 0])]
        if z > 0:
            assert abs(z - z_expected) < 1e-3 * max(1.0, z_expected), (uv[k], z, z_expected)
            checked += 1
    assert checked >= 30


def _first_hits(origins: np.ndarray, dirs: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """(n,) distance to the nearest triangle along each unit ray (Moller-Trumbore), inf on a miss."""
    v0, e1, e2 = tris[:, 0], tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]
    p = np.cross(dirs[:, None, :], e2[None])
    det = np.einsum("mj,nmj->nm", e1, p)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = origins[:, None, :] - v0[None]
    u = np.einsum("nmj,nmj->nm", s, p) * inv
    q = np.cross(s, e1[None])
    v = np.einsum("nj,nmj->nm", dirs, q) * inv
    t = np.einsum("mj,nmj->nm", e2, q) * inv
    hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-6)
    return np.where(hit, t, np.inf).min(axis=1)


def test_demo_cli_prints_summary(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--out", str(tmp_path), "--width", "64", "--height", "40", "--frames", "1",
                 "--spp", "1"]) == 0
    out = capsys.readouterr().out
    assert "hole_rate:" in out and "summary.json" in out
