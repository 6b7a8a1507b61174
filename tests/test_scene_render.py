"""Mitsuba export (cached dicts, in-memory meshes, exact depth) and users' own scenes through the emulator."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from glaresim.errors import SceneError
from glaresim.frame import Intrinsics
from glaresim.render import load_user_xml, mitsuba_dict
from glaresim.render.scene_export import effective_sheet_ior
from glaresim.scene import (
    MATERIAL_CLASSES,
    build,
    gt_occupancy,
    load_user_mesh,
    robot_camera_pose,
)

W, H = 161, 91  # odd: one pixel centre on the optical axis


@pytest.fixture(scope="module")
def mi():
    from glaresim.render.backend import setup_mitsuba

    return setup_mitsuba("mono").mi


def _cast(mi, d, T):
    from glaresim.render.gt import cast_ground_truth, shape_ids

    scene = mi.load_dict(d)
    gt = cast_ground_truth(scene, Intrinsics.from_hfov(W, H, 87.0), T)
    return gt, shape_ids(scene)


def test_mitsuba_dict_cached_and_exact(mi):
    scene = build("mirror_floor", 0)
    d1 = mitsuba_dict(scene, "mono")
    d2 = mitsuba_dict(scene, "mono")
    assert d1 is not d2 and d1.keys() == d2.keys()
    assert all(d1[k] is d2[k] for k in d1)  # the Mitsuba objects are built once
    assert d1["type"] == "scene"
    assert set(d1) - {"type"} == set(scene.material_classes)
    d1["sensor_added_by_caller"] = {"type": "perspective"}
    assert "sensor_added_by_caller" not in mitsuba_dict(scene, "mono")
    # exact depth: the centre ray (10 deg down from 0.35 m) meets the floor at z-depth 0.35 / sin(10 deg)
    d = mitsuba_dict(scene, "mono")
    gt, ids = _cast(mi, d, scene.trajectory[0])
    assert gt.depth_m[H // 2, W // 2] == pytest.approx(0.35 / math.sin(math.radians(10.0)), rel=1e-5)
    assert ids[gt.shape_index[H // 2, W // 2]] == "floor"
    # top row: the wall at 2.5 m ahead (pitched camera: z-depth = 2.5 / cos(angle to the axis) * cos(...))
    top = gt.shape_index[0, W // 2]
    assert ids[top] == "wall"


def test_plane_depth_is_wall_distance_everywhere(mi):
    scene = build("plane", 0, overrides={"wall_distance_m": 1.7})
    gt, _ = _cast(mi, mitsuba_dict(scene, "mono"), scene.trajectory[0])
    assert (gt.depth_m > 0).all()
    np.testing.assert_allclose(gt.depth_m, 1.7, rtol=2e-6)


def test_mono_and_rgb_materials(mi):
    scene = build("corridor_L2", 0)
    mono = mitsuba_dict(scene, "mono")
    from glaresim.render.scene_export import bsdf_dict

    floor = scene.mesh("floor").material
    b_mono, b_rgb = bsdf_dict(floor, "mono"), bsdf_dict(floor, "rgb")
    assert b_mono["type"] == "roughplastic" and b_mono["alpha"] == floor.roughness
    assert b_mono["diffuse_reflectance"] == {"type": "uniform", "value": floor.ir_reflectance}
    assert b_rgb["diffuse_reflectance"] == {"type": "rgb", "value": list(floor.base_color)}
    glass = next(m for m in scene.meshes if m.material.kind == "glass")
    assert mono[glass.name]["type"] == "cube" and mono[glass.name]["bsdf"]["type"] == "thindielectric"
    assert "sun" in mono and mono["sun"]["type"] == "directional"
    # halogen lamps: strong IR (ratio 1.5), so the mono panel radiance exceeds a tenth of the visible one
    lamp = scene.mesh("lamp_0").material
    assert lamp.radiance_ir == pytest.approx(1.5 * scene.params["lamps"]["intensity"])
    # with its door and window closed the corridor is closed: every ray hits something
    closed = build("corridor_L2", 0, overrides={"openings": [], "windows": []})
    gt, _ = _cast(mi, mitsuba_dict(closed, "mono"), closed.trajectory[0])
    assert (gt.depth_m > 0).all()
    gt, _ = _cast(mi, mono, scene.trajectory[0])
    assert 0.9 < (gt.depth_m > 0).mean() < 1.0  # the open door and window show the void outside


def test_effective_sheet_ior_passes_one_pane():
    n = 1.5
    r0 = ((n - 1) / (n + 1)) ** 2
    pane_t = 1 - 2 * r0 / (1 + r0)
    ns = effective_sheet_ior(n)
    r0s = ((ns - 1) / (ns + 1)) ** 2
    sheet_t = 1 - 2 * r0s / (1 + r0s)
    assert sheet_t**2 == pytest.approx(pane_t, rel=1e-12)
    assert 1.0 < ns < n


@pytest.fixture(scope="module")
def emulator_small():
    emu = pytest.importorskip("glaresim.render.emulator")
    return emu


def _small_config(emu):
    return emu.with_resolution(emu.EmulatorConfig(render_rgb=False), W, H)


def test_user_obj_renders_through_emulator(tmp_path, emulator_small):
    s = trimesh.Scene()
    s.add_geometry(trimesh.creation.box(bounds=[[2.0, -3.0, 0.0], [2.2, 3.0, 2.5]]), node_name="wall", geom_name="wall")
    s.add_geometry(trimesh.creation.box(bounds=[[1.2, 0.4, 0.0], [1.5, 0.9, 0.6]]), node_name="crate",
                   geom_name="crate")
    s.add_geometry(trimesh.Trimesh([[-1, -3, 0], [2, -3, 0], [2, 3, 0], [-1, 3, 0]], [[0, 1, 2], [0, 2, 3]]),
                   node_name="floor_tiles", geom_name="floor_tiles")
    path = tmp_path / "building.obj"
    s.export(path)
    user = load_user_mesh(path, materials={"floor*": {"specular": 1.0, "roughness": 0.02}, "crate": "glossy"})
    assert user.material_classes == {"crate": MATERIAL_CLASSES["glossy"], "floor_tiles": MATERIAL_CLASSES["mirror"],
                                     "wall": MATERIAL_CLASSES["matte"]}
    pose = robot_camera_pose(0.0, 0.0, 1.0, 0.0)
    frame = emulator_small.emulate(user, pose, _small_config(emulator_small))
    # exact depth at the centre: the wall face at x = 2.0
    assert frame.depth_gt_m[H // 2, W // 2] == pytest.approx(2.0, rel=1e-5)
    assert frame.extras["material_id"][H // 2, W // 2] == MATERIAL_CLASSES["matte"]
    assert frame.extras["material_id"][-1, W // 2] == MATERIAL_CLASSES["mirror"]
    valid = frame.depth_m[H // 2 - 5:H // 2 + 5, W // 2 - 5:W // 2 + 5]
    assert np.median(valid[valid > 0]) == pytest.approx(2.0, rel=0.03)
    # ground truth from the same file: the crate's footprint
    grid_occ = gt_occupancy(user)
    assert grid_occ.sum() > 0


def test_user_xml_renders_through_emulator(tmp_path, emulator_small):
    xml = tmp_path / "room.xml"
    xml.write_text("""<scene version="3.0.0">
  <bsdf type="diffuse" id="white"><rgb name="reflectance" value="0.7"/></bsdf>
  <shape type="rectangle" id="back_wall">
    <transform name="to_world"><rotate y="1" angle="-90"/><scale x="3" y="3"/><translate x="2.5" z="1"/></transform>
    <ref id="white"/>
  </shape>
  <shape type="sphere" id="ball">
    <point name="center" x="1.5" y="1.2" z="0.3"/><float name="radius" value="0.2"/>
    <bsdf type="roughplastic"><float name="alpha" value="0.02"/></bsdf>
  </shape>
  <shape type="cube" id="pane">
    <transform name="to_world"><scale x="0.003" y="0.5" z="0.5"/><translate x="1.0" y="-1.4" z="0.5"/></transform>
    <bsdf type="dielectric"/>
  </shape>
  <sensor type="perspective"><film type="hdrfilm"><integer name="width" value="8"/></film></sensor>
</scene>
""")
    user = load_user_xml(xml)
    assert user.material_classes == {"back_wall": MATERIAL_CLASSES["matte"], "ball": MATERIAL_CLASSES["mirror"],
                                     "pane": MATERIAL_CLASSES["glass"]}
    pose = robot_camera_pose(0.0, 0.0, 1.0, 0.0)
    frame = emulator_small.emulate(user, pose, _small_config(emulator_small))
    assert frame.depth_gt_m[H // 2, W // 2] == pytest.approx(2.5, rel=1e-5)
    assert frame.extras["material_id"][H // 2, W // 2] == MATERIAL_CLASSES["matte"]
    # the sphere is tessellated for the ground truth: its footprint covers its 0.2 m radius disc
    ball = next(m for m in user.meshes if m.name == "ball")
    lo, hi = ball.mesh.bounds
    np.testing.assert_allclose(lo, [1.3, 1.0, 0.1], atol=1e-6)
    np.testing.assert_allclose(hi, [1.7, 1.4, 0.5], atol=1e-6)
    assert user.approximated == []


def test_user_scene_errors(tmp_path):
    with pytest.raises(SceneError, match="mesh file not found"):
        load_user_mesh(tmp_path / "missing.obj")
    empty = tmp_path / "empty.obj"
    empty.write_text("# nothing\n")
    with pytest.raises(SceneError, match=r"empty\.obj: the file holds no triangle geometry"):
        load_user_mesh(empty)
    box = tmp_path / "box.ply"
    trimesh.creation.box().export(box)
    with pytest.raises(SceneError, match="unknown material class 'shiny'"):
        load_user_mesh(box, default_material="shiny")
    with pytest.raises(SceneError, match="unknown material key 'colour'"):
        load_user_mesh(box, default_material={"colour": [1, 0, 0]})
    xml = tmp_path / "bad.xml"
    xml.write_text('<scene version="3.0.0"><shape type="rectangle" id="a"></shape>\n')  # unclosed <scene>
    with pytest.raises(SceneError, match=r"bad\.xml: Mitsuba cannot load the scene"):
        load_user_xml(xml)


def test_y_up_and_scale(tmp_path):
    # a glTF-style Y-up box in centimetres: 100 cm along file y = 1 m up in the world
    box = trimesh.creation.box(bounds=[[0, 0, -50], [20, 100, 50]])
    path = tmp_path / "yup.glb"
    box.export(path)
    user = load_user_mesh(path, up_axis="y", scale=0.01)
    lo, hi = user.meshes[0].mesh.bounds
    np.testing.assert_allclose(lo, [0.0, -0.5, 0.0], atol=1e-9)
    np.testing.assert_allclose(hi, [0.2, 0.5, 1.0], atol=1e-9)
