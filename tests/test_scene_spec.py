"""Scene spec: shipped specs load, errors name file + key + problem, overrides, glare-level ranges, CLI."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from glaresim.cli import main
from glaresim.errors import SceneError
from glaresim.scene import GLARE_LEVELS, MATERIAL_CLASSES, build, list_specs, load_spec

REQUIRED = {"corridor_L0", "corridor_L1", "corridor_L2", "glass_partition", "sunlit_atrium", "plane",
            "mirror_floor", "glass_pane"}


def test_shipped_specs_load():
    names = set(list_specs())
    assert REQUIRED <= names
    for name in names:
        spec = load_spec(name)
        assert spec.name == name
        assert spec.path is not None and spec.path.name == f"{name}.yaml"


def _write(tmp_path: Path, text: str, name: str = "foo.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_bad_value_names_file_key_and_problem(tmp_path):
    p = _write(tmp_path, "floor: {roughness: shiny}\n")
    with pytest.raises(SceneError) as err:
        load_spec(p)
    assert str(err.value) == (f"{p}: key 'floor.roughness': expected a number in [0, 1] (or a [low, high] range "
                              "in it), got 'shiny'")
    assert err.value.path == p and err.value.key == "floor.roughness"


@pytest.mark.parametrize(("text", "key", "fragment"), [
    ("floor: {rougness: 0.1}\n", "floor.rougness",
     "unknown key; allowed keys in 'floor': base_color, ir_reflectance, specular, roughness"),
    ("lamp: {kind: led}\n", "lamp", "unknown key; allowed keys: name, description, layout"),
    ("corridor: {width_m: 0.1}\n", "corridor.width_m", "expected a number in [0.8, 30], got 0.1"),
    ("corridor: {length_m: [30, 10]}\n", "corridor.length_m", "got [30, 10]"),
    ("layout: tunnel\n", "layout",
     "expected a string (one of corridor, plane, mirror_floor, glass_pane, tabletop), got 'tunnel'"),
    ("obstacles: [{type: box}, {type: sofa}]\n", "obstacles[1].type", "one of box, cylinder, chair"),
    ("floor: {base_color: [0.5, 0.5]}\n", "floor.base_color", "expected a list of 3 numbers in [0, 1]"),
    ("camera: {frames: 2.5}\n", "camera.frames", "expected an integer in [1, 100000], got 2.5"),
    ("corridor: {end_walls: 1}\n", "corridor.end_walls", "expected true or false, got 1"),
    ("glare_level: L3\n", "glare_level", "expected a string (one of L0, L1, L2) or null, got 'L3'"),
])
def test_validation_errors(tmp_path, text, key, fragment):
    p = _write(tmp_path, text)
    with pytest.raises(SceneError) as err:
        load_spec(p)
    assert err.value.key == key
    assert fragment in str(err.value)
    assert str(err.value).startswith(f"{p}: key {key!r}: ")


def test_corrupt_yaml_byte(tmp_path):
    good = load_spec("plane").path.read_bytes()
    bad = bytearray(good)
    bad[bad.index(b"{")] = ord("[")  # an unbalanced bracket
    p = tmp_path / "broken.yaml"
    p.write_bytes(bytes(bad))
    with pytest.raises(SceneError, match=r"broken\.yaml: invalid YAML at line \d+, column \d+"):
        load_spec(p)


def test_unknown_name_lists_shipped():
    with pytest.raises(SceneError, match="no shipped scene named 'nope' \\(shipped: corridor_L0, "):
        load_spec("nope")


def test_overrides_by_bare_and_dotted_name():
    scene = build("plane", 0, overrides={"wall_distance_m": 3.1})
    wall = scene.mesh("wall").mesh
    cam_x = scene.trajectory[0][0, 3]
    assert wall.vertices[:, 0].min() - cam_x == pytest.approx(3.1, abs=1e-12)
    scene = build("mirror_floor", 0, overrides={"floor.roughness": 0.005})
    assert scene.mesh("floor").material.roughness == 0.005
    with pytest.raises(SceneError, match=r"cannot resolve override key \(it matches .*corridor\.height_m"):
        build("plane", 0, overrides={"height_m": 2.0})
    with pytest.raises(SceneError, match=r"key 'target\.wall_distance_m': expected a number in \[0\.05, 100\]"):
        build("plane", 0, overrides={"wall_distance_m": -1})


def test_test_layouts_geometry():
    mf = build("mirror_floor", 0)
    T = mf.trajectory[0]
    assert T[2, 3] == pytest.approx(0.35)
    assert math.degrees(math.asin(-T[2, 2])) == pytest.approx(10.0)  # optical z pitched 10 deg down
    floor = mf.mesh("floor").material
    assert floor.roughness <= 0.02 and floor.class_name == "mirror"
    assert mf.mesh("wall").mesh.vertices[:, 0].min() - T[0, 3] == pytest.approx(2.5)
    gp = build("glass_pane", 0)
    wall_x = gp.mesh("wall").mesh.vertices[:, 0].min()
    pane_back = gp.mesh("glass_pane").mesh.vertices[:, 0].max()
    assert wall_x - pane_back == pytest.approx(0.5)
    assert gp.material_classes == {"wall": MATERIAL_CLASSES["matte"], "glass_pane": MATERIAL_CLASSES["glass"]}


@pytest.mark.parametrize("level", ["L0", "L1", "L2"])
def test_glare_level_floor_ranges(level):
    lo, hi = GLARE_LEVELS[level]["floor"]["roughness"]
    expected_class = {"L0": "matte", "L1": "glossy", "L2": "mirror"}[level]
    roughness = []
    for seed in range(4):
        floor = build(f"corridor_{level}", seed).mesh("floor").material
        assert lo <= floor.roughness <= hi
        assert floor.class_name == expected_class
        roughness.append(floor.roughness)
    assert len(set(roughness)) == 4  # drawn per seed
    if level == "L2":
        assert hi <= 0.05


def test_l1_has_some_glass():
    for seed in range(3):
        classes = list(build("corridor_L1", seed).material_classes.values())
        assert classes.count(MATERIAL_CLASSES["glass"]) >= 1


def test_l2_has_glass_and_bright_light():
    for seed in range(3):
        scene = build("corridor_L2", seed)
        classes = list(scene.material_classes.values())
        assert classes.count(MATERIAL_CLASSES["glass"]) >= 1
        assert any(li.kind == "directional" for li in scene.lights)
        assert scene.params["lamps"]["kind"] == "halogen"


def test_cli_scene_list_and_show(tmp_path, capsys):
    assert main(["scene", "list"]) == 0
    out = capsys.readouterr().out
    for name in REQUIRED:
        assert name in out
    png = tmp_path / "gp.png"
    assert main(["scene", "show", "glass_pane", "--seed", "1", "--out", str(png), "--set", "wall_distance_m=3"]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import cv2

    img = cv2.imread(str(png))
    assert img.shape[0] > 300 and img.shape[1] > 300
    assert np.unique(img.reshape(-1, 3), axis=0).shape[0] > 10  # more than a blank canvas
    assert main(["scene", "show", "plane", "--set", "floor.roughness=shiny", "--out", str(png)]) == 2
    assert "key 'floor.roughness': expected a number in [0, 1]" in capsys.readouterr().err
