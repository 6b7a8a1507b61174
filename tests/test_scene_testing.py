"""glaresim.testing: known frames cached on disk by parameters, and the pytest plugin's fixtures."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from importlib.metadata import entry_points
from pathlib import Path

import numpy as np
import pytest

from glaresim.errors import DatasetError
from glaresim.frame import Frame, Intrinsics, Labels
from glaresim.testing import default_cache_dir, known_frame, known_ground_truth, load_frame, save_frame
from glaresim.testing.known import CACHE_ENV


class CountingRender:
    """A stand-in renderer: the depth of an exact plane at the scene's wall distance, counting its calls."""

    def __init__(self) -> None:
        self.calls = 0

    def __call__(self, scene, pose, width, height, seed) -> Frame:
        self.calls += 1
        intr = Intrinsics.from_hfov(width, height, 87.0)
        d = np.float32(scene.params["wall_distance_m"])
        depth = np.full((height, width), d, np.float32)
        rng = np.random.default_rng(seed)
        ir = rng.integers(0, 255, (height, width), dtype=np.uint8)
        labels = Labels(np.zeros((height, width), bool), np.zeros((height, width), bool),
                        np.ones((height, width), np.float32), np.ones((height, width), np.float32))
        return Frame(depth, intr, pose, 0.0, ir_left=ir, ir_right=ir, depth_gt_m=depth, labels=labels,
                     extras={"material_id": np.ones((height, width), np.int32)}, meta={"scene": scene.name})


class CorridorRender(CountingRender):
    """The stand-in renderer for scenes without a wall distance (depth 1 m everywhere)."""

    def __call__(self, scene, pose, width, height, seed) -> Frame:
        scene.params.setdefault("wall_distance_m", 1.0)
        return super().__call__(scene, pose, width, height, seed)


def test_cache_renders_once_per_parameter_set(tmp_path):
    render = CountingRender()
    a = known_frame("plane", wall_distance_m=2.5, width=64, cache_dir=tmp_path, render=render)
    assert render.calls == 1
    assert a.shape == (36, 64)  # height = width * 480 / 848
    np.testing.assert_array_equal(a.depth_gt_m, 2.5)
    b = known_frame("plane", wall_distance_m=2.5, width=64, cache_dir=tmp_path, render=render)
    assert render.calls == 1  # served from disk
    for name in ("depth_m", "depth_gt_m", "ir_left", "ir_right", "T_world_from_camera"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(a.labels.reliability_soft, b.labels.reliability_soft)
    np.testing.assert_array_equal(a.extras["material_id"], b.extras["material_id"])
    assert b.meta["known_frame"]["overrides"] == {"wall_distance_m": 2.5}
    assert b.intrinsics == a.intrinsics
    c = known_frame("corridor_L0", width=32, frame_index=30, cache_dir=tmp_path, render=CorridorRender())
    assert c.timestamp_s == pytest.approx(1.0)  # pose 30 at 30 fps
    assert c.meta["frame_index"] == 30
    # any changed parameter is a new entry
    known_frame("plane", wall_distance_m=3.0, width=64, cache_dir=tmp_path, render=render)
    known_frame("plane", wall_distance_m=2.5, width=64, seed=1, cache_dir=tmp_path, render=render)
    known_frame("plane", wall_distance_m=2.5, width=80, cache_dir=tmp_path, render=render)
    assert render.calls == 4
    assert len(list(tmp_path.glob("plane-*.npz"))) == 4
    known_frame("plane", wall_distance_m=2.5, width=64, cache_dir=tmp_path, render=render, refresh=True)
    assert render.calls == 5


def test_corrupt_cache_entry_is_rendered_again(tmp_path):
    render = CountingRender()
    known_frame("plane", width=48, cache_dir=tmp_path, render=render)
    (entry,) = tmp_path.glob("*.npz")
    data = bytearray(entry.read_bytes())
    data[len(data) // 2] ^= 0xFF
    data = data[: len(data) - 40]  # truncated, as a killed writer would leave it without the atomic rename
    entry.write_bytes(bytes(data))
    with pytest.raises(DatasetError, match=f"{entry.name}: cannot read the cached frame"):
        load_frame(entry)
    with pytest.warns(RuntimeWarning, match="re-rendering a bad cache entry"):
        frame = known_frame("plane", width=48, cache_dir=tmp_path, render=render)
    assert render.calls == 2
    np.testing.assert_array_equal(frame.depth_gt_m, 2.0)
    load_frame(entry)  # rewritten whole


def test_save_load_roundtrip_without_optional_fields(tmp_path):
    intr = Intrinsics.from_hfov(8, 6, 80.0)
    f = Frame(np.arange(48, dtype=np.float32).reshape(6, 8), intr, meta={"scene": "x", "k": [1, 2]})
    g = load_frame(save_frame(f, tmp_path / "f.npz"))
    np.testing.assert_array_equal(f.depth_m, g.depth_m)
    assert g.rgb is None and g.labels is None and g.depth_gt_m is None
    assert dict(g.meta) == {"scene": "x", "k": [1, 2]}


def test_default_cache_dir_follows_env(monkeypatch, tmp_path):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "c"))
    assert default_cache_dir() == tmp_path / "c" / "known_frames"
    monkeypatch.delenv(CACHE_ENV)
    assert default_cache_dir() == Path.home() / ".cache" / "glaresim" / "known_frames"


def test_known_ground_truth_of_plane():
    gt = known_ground_truth("plane", wall_distance_m=2.0)
    assert gt.grid.shape == (240, 240)
    xs, _ = gt.grid.centres_xy_m()
    rows = np.flatnonzero(gt.occupied.any(axis=1))
    # the wall's front face at x = 2.0 m lies on a grid line: its first occupied row starts there
    assert xs[rows.min()] == pytest.approx(2.025)
    assert gt.free.any() and not (gt.free & gt.occupied).any()


def test_known_frame_with_the_real_emulator(tmp_path):
    pytest.importorskip("glaresim.render.emulator")
    a = known_frame("plane", wall_distance_m=1.5, width=106, cache_dir=tmp_path)
    assert a.depth_gt_m.shape == (60, 106)
    np.testing.assert_allclose(a.depth_gt_m, 1.5, rtol=1e-5)
    valid = a.depth_m[a.depth_m > 0]
    assert valid.size > 0.3 * a.depth_m.size
    assert np.median(valid) == pytest.approx(1.5, rel=0.03)
    b = known_frame("plane", wall_distance_m=1.5, width=106, cache_dir=tmp_path)
    np.testing.assert_array_equal(a.depth_m, b.depth_m)
    assert len(list(tmp_path.glob("*.npz"))) == 1


def test_pytest_plugin_fixtures(tmp_path):
    test_file = tmp_path / "test_uses_fixtures.py"
    test_file.write_text(textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_scene_testing import CountingRender

        RENDER = CountingRender()

        def test_frame(glaresim_known_frame, glaresim_cache_dir):
            f = glaresim_known_frame("plane", wall_distance_m=1.25, width=32, render=RENDER)
            assert float(f.depth_gt_m[0, 0]) == 1.25
            assert list(glaresim_cache_dir.glob("plane-*.npz"))

        def test_frame_again(glaresim_known_frame):
            glaresim_known_frame("plane", wall_distance_m=1.25, width=32, render=RENDER)
            assert RENDER.calls == 1

        def test_gt(glaresim_known_ground_truth):
            assert glaresim_known_ground_truth("plane").occupied.any()
    """))
    cache = tmp_path / "cache"
    env = dict(os.environ)
    env.pop(CACHE_ENV, None)
    # once installed, the pytest11 entry point loads the plugin; before that, load it by name
    installed = any(ep.value == "glaresim.testing.plugin" for ep in entry_points(group="pytest11"))
    load = [] if installed else ["-p", "glaresim.testing.plugin"]
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", *load, "--glaresim-cache", str(cache),
         "-p", "no:cacheprovider", str(test_file)],
        capture_output=True, text=True, cwd=tmp_path, env=env, timeout=300,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "3 passed" in proc.stdout
    assert len(list(cache.glob("plane-*.npz"))) == 1
