"""glaresim.emulate / Emulator / the `glaresim emulate` CLI: inputs accepted, Frame contents, seeds, files."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

import glaresim
from glaresim.cli import main
from glaresim.config import SensorConfig
from glaresim.errors import ConfigError, SceneError
from glaresim.frame import Frame
from glaresim.render.builtin_scenes import rectangle_to_world, wall_scene
from glaresim.render.emulator import Emulator, EmulatorConfig, auto_spp
from glaresim.render.outputs import parse_pose
from glaresim.render.scene_dict import material_classes_from_dict

TINY = SensorConfig(width=160, height=96)


def _dict_scene() -> dict:
    """A raw Mitsuba dict: matte wall 1.5 m ahead, a glossy box in front of it, numpy to_world values."""
    box = np.eye(4)
    box[:3, :3] *= 0.15
    box[:3, 3] = (1.0, 0.0, 1.0)
    return {
        "wall": {"type": "rectangle", "to_world": rectangle_to_world((1.5, 0.0, 1.0), "-x", 3.0, 3.0),
                 "bsdf": {"type": "diffuse"}},
        "box": {"type": "cube", "to_world": box, "bsdf": {"type": "roughconductor", "alpha": 0.2}},
        "cam": {"type": "perspective"},  # dropped: the emulator brings its own cameras
    }


@pytest.fixture(scope="module")
def dict_frame() -> Frame:
    pose = wall_scene(1.5).trajectory[0]
    return glaresim.emulate(_dict_scene(), pose, EmulatorConfig(sensor=TINY), seed=7)


def test_emulate_returns_a_full_frame(dict_frame):
    f = dict_frame
    assert isinstance(f, Frame)
    assert f.shape == (96, 160)
    assert f.rgb.shape == (96, 160, 3) and f.rgb.dtype == np.uint8
    assert f.ir_left.dtype == np.uint8 and f.ir_right.dtype == np.uint8
    assert f.extras["normals_cam"].shape == (96, 160, 3)
    assert f.extras["material_id"].dtype == np.int32
    assert f.labels.hole.shape == (96, 160)
    # exact depth: the box front face at x = 0.85 m in the centre, the wall at 1.5 m at the corner
    assert f.depth_gt_m[48, 80] == pytest.approx(0.85, abs=1e-4)
    assert f.depth_gt_m[5, 5] == pytest.approx(1.5, abs=1e-4)
    assert f.extras["material_id"][48, 80] == 2 and f.extras["material_id"][5, 5] == 1  # glossy box, matte wall
    np.testing.assert_allclose(f.extras["normals_cam"][5, 5], [0.0, 0.0, -1.0], atol=1e-4)
    assert f.labels.hole.mean() < 0.5, "projector dots give depth on most of a matte scene"


def test_rgb_is_aligned_and_black_outside_the_colour_field(dict_frame):
    rgb = dict_frame.rgb
    # depth HFOV ~89 deg, RGB HFOV 69 deg: the outer columns have no colour, the centre has
    assert rgb[:, :8].max() == 0 and rgb[:, -8:].max() == 0
    assert rgb[40:56, 70:90].mean() > 20


def test_same_seed_same_bytes_other_seed_other_noise():
    em = Emulator(wall_scene(1.0), EmulatorConfig(sensor=TINY, render_rgb=False))
    a, b, c = em.frame(seed=1), em.frame(seed=1), em.frame(seed=2)
    assert np.array_equal(a.ir_left, b.ir_left) and np.array_equal(a.depth_m, b.depth_m)
    assert not np.array_equal(a.ir_left, c.ir_left)
    assert a.rgb is None


def test_rgb_off_per_frame_leaves_depth_and_ir_bytes_unchanged(dict_frame):
    """pipeline.nav renders the RGB camera only for DRM+RGF: the other methods must see the same depth."""
    pose = wall_scene(1.5).trajectory[0]
    em = Emulator(_dict_scene(), EmulatorConfig(sensor=TINY))
    plain = em.frame(pose, seed=7, rgb=False)
    assert plain.rgb is None
    for name in ("depth_m", "ir_left", "ir_right", "depth_gt_m"):
        assert getattr(plain, name).tobytes() == getattr(dict_frame, name).tobytes(), name
    assert np.array_equal(plain.labels.hole, dict_frame.labels.hole)
    assert np.array_equal(em.frame(pose, seed=7, rgb=True).rgb, dict_frame.rgb)


def test_rgb_rendered_smaller_keeps_the_frame_size_and_the_depth_bytes(dict_frame):
    """EmulatorConfig.rgb_width renders the RGB camera smaller, then aligns it to the depth pixels as always."""
    pose = wall_scene(1.5).trajectory[0]
    small = Emulator(_dict_scene(), EmulatorConfig(sensor=TINY, rgb_width=64)).frame(pose, seed=7)
    assert small.rgb.shape == (96, 160, 3) and small.rgb.dtype == np.uint8
    assert small.meta["rgb_intrinsics"][0] == pytest.approx(dict_frame.meta["rgb_intrinsics"][0] * 64 / 160)
    for name in ("depth_m", "ir_left", "ir_right", "depth_gt_m"):
        assert getattr(small, name).tobytes() == getattr(dict_frame, name).tobytes(), name
    assert small.rgb[:, :8].max() == 0 and small.rgb[:, -8:].max() == 0  # the same colour field
    # the same picture, blurred: inside the colour field (mean ~134 grey levels) 7.0 levels apart on average,
    # 3.5 after both are reduced to 40x24 as DRM-Net would (another noise seed alone: 5.6 and 1.6)
    diff = np.abs(small.rgb.astype(int) - dict_frame.rgb.astype(int))[:, 24:136]
    reduced = [cv2.resize(f.rgb, (40, 24), interpolation=cv2.INTER_AREA).astype(int) for f in (small, dict_frame)]
    assert diff.mean() < 10.0 and np.abs(reduced[0] - reduced[1])[:, 6:34].mean() < 5.0
    assert not np.array_equal(small.rgb, dict_frame.rgb)
    with pytest.raises(ConfigError, match=r"rgb_width must be an integer >= 8 or None, got 4"):
        EmulatorConfig(rgb_width=4)


def test_rgb_spp_is_the_sample_count_asked_for(dict_frame):
    """Mitsuba's stratified sampler rounds a count that is not a power of 4 (2 -> 4, with only a log warning):
    such counts take the multi-jittered sampler, so rgb_spp=2 renders 2 samples; the depth bytes stay."""
    from glaresim.jobs import emulator_config, with_rgb_spp
    from glaresim.render.mitsuba_scene import sampler_dict

    assert [sampler_dict(n)["type"] for n in (1, 2, 4, 8, 16, 64)] == [
        "stratified", "multijitter", "stratified", "multijitter", "stratified", "stratified"]
    assert sampler_dict(2)["sample_count"] == 2
    pose = wall_scene(1.5).trajectory[0]
    two = Emulator(_dict_scene(), EmulatorConfig(sensor=TINY, rgb_spp=2)).frame(pose, seed=7)
    four = Emulator(_dict_scene(), EmulatorConfig(sensor=TINY, rgb_spp=4)).frame(pose, seed=7)
    assert not np.array_equal(two.rgb, four.rgb)
    assert np.abs(two.rgb.astype(int) - four.rgb.astype(int))[:, 24:136].mean() < 15.0  # the same picture
    for name in ("depth_m", "ir_left", "ir_right"):
        assert getattr(two, name).tobytes() == getattr(four, name).tobytes(), name
    assert with_rgb_spp(emulator_config(64, 40), 2).rgb_spp == 2
    assert with_rgb_spp(emulator_config(64, 40), None).rgb_spp is None
    with pytest.raises(ConfigError, match=r"rgb_spp must be >= 1, got 0"):
        with_rgb_spp(emulator_config(64, 40), 0)


def test_scene_errors():
    with pytest.raises(ConfigError, match="no trajectory: pass a pose"):
        glaresim.emulate(_dict_scene(), None, EmulatorConfig(sensor=TINY))
    with pytest.raises(SceneError, match="unknown built-in scene 'nope'"):
        glaresim.emulate("builtin:nope")
    with pytest.raises(SceneError, match="scene must be a Mitsuba dict"):
        glaresim.emulate(42)
    with pytest.raises(ConfigError, match="spp must be >= 1"):
        EmulatorConfig(spp=0)


def test_material_classes_from_dict():
    d = {
        "a": {"type": "rectangle", "bsdf": {"type": "twosided", "bsdf": {"type": "diffuse"}}},
        "b": {"type": "rectangle", "bsdf": {"type": "roughconductor", "alpha": 0.02}},
        "c": {"type": "sphere", "bsdf": {"type": "thindielectric"}},
        "d": {"type": "disk", "emitter": {"type": "area"}},
        "e": {"type": "cube", "bsdf": {"type": "roughplastic", "alpha": 0.2}},
        "light": {"type": "constant"},
    }
    assert material_classes_from_dict(d) == {"a": 1, "b": 3, "c": 4, "d": 5, "e": 2}


def test_auto_spp_keeps_samples_per_view():
    assert auto_spp(848, 480) == 4
    assert auto_spp(424, 240) == 16
    assert auto_spp(212, 120) == 64
    with pytest.raises(ConfigError, match="image size must be positive"):
        auto_spp(0, 120)


def test_parse_pose():
    T = parse_pose("0,0,0.35,10")
    assert T[2, 3] == pytest.approx(0.35)
    np.testing.assert_allclose(parse_pose(",".join(map(str, np.eye(4).ravel()))), np.eye(4))
    with pytest.raises(ConfigError, match="16 numbers or x,y,height"):
        parse_pose("1,2")
    with pytest.raises(ConfigError, match="not rigid"):
        parse_pose(",".join(["2"] * 12 + ["0", "0", "0", "1"]))


def test_cli_emulate_writes_outputs(tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["emulate", "builtin:wall_1m", "--width", "160", "--height", "96", "--out", str(out),
               "--preset", "high_accuracy"])
    assert rc == 0
    for name in ("depth.png", "depth_gt.exr", "ir_left.png", "ir_right.png", "rgb.png", "side_by_side.png",
                 "summary.json", "hole.png", "spike.png"):
        assert (out / name).is_file(), name
    summary = json.loads((out / "summary.json").read_text())
    assert 0.0 <= summary["hole_rate"] <= 1.0 and 0.0 <= summary["spike_rate"] <= 1.0
    assert summary["rmse_m"] < 0.1  # a matte wall at 1 m
    assert summary["meta"]["preset"] == "high_accuracy"
    import cv2

    depth_mm = cv2.imread(str(out / "depth.png"), cv2.IMREAD_UNCHANGED)
    assert depth_mm.dtype == np.uint16
    assert np.median(depth_mm[depth_mm > 0]) == pytest.approx(1000, abs=20)
    assert "hole_rate:" in capsys.readouterr().out


def test_cli_emulate_bad_pose_is_one_line_error(tmp_path, capsys):
    rc = main(["emulate", "builtin:wall", "--pose", "1,2,3", "--out", str(tmp_path / "o")])
    assert rc == 2
    assert "key 'pose'" in capsys.readouterr().err
