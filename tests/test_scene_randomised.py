"""Domain-randomised scenes (scenes/randomised.yaml) and the tabletop family (scenes/tabletop.yaml): same seed,
same bytes; spec errors name file and key; exact ground truth (GT cells of a table of known size, glass
pixels at material id 4 in the exact pass); what each randomised section draws."""

from __future__ import annotations

import math

import numpy as np
import pytest

from glaresim.errors import SceneError
from glaresim.frame import MATERIAL_CLASSES, Intrinsics
from glaresim.grid import GridSpec
from glaresim.scene import GLARE_LEVELS, build, gt_occupancy, load_spec
from glaresim.scene.lighting import blackbody_tint
from glaresim.scene.objects import GLASS_KINDS, vessel_mesh
from glaresim.scene.texture import TextureSpec, albedo_modulation

W, H = 160, 96


def _fingerprint(scene) -> list:
    out = [scene.glare_level, repr(scene.params)]
    for m in scene.meshes:
        out += [m.name, np.asarray(m.mesh.vertices).tobytes(), np.asarray(m.mesh.faces).tobytes(), repr(m.material)]
    out += [np.asarray(T).tobytes() for T in scene.trajectory]
    out += [repr(li) for li in scene.lights]
    return out


@pytest.mark.parametrize("name", ["randomised", "tabletop"])
def test_same_seed_same_bytes(name):
    a, b = build(name, 5), build(name, 5)
    assert _fingerprint(a) == _fingerprint(b)
    assert _fingerprint(a) != _fingerprint(build(name, 6))


def test_sections_left_out_draw_nothing():
    # a corridor spec with the randomised sections present but empty builds the scene it built without them
    plain = build("corridor_L1", 2)
    empty = build("corridor_L1", 2, {"decor.posters": 0, "decor.doors": 0, "random_openings.count": 0,
                                      "clutter.tables": 0})
    assert _fingerprint(plain)[2:] == _fingerprint(empty)[2:]  # params aside (the raw spec differs)


def _write(tmp_path, text):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize(("text", "key"), [
    ("clutter: {tabels: 2}\n", "clutter.tabels"),
    ("layout: tabletop\ntabletop: {top: {colour: [0.1, 0.2, 0.3]}}\n", "tabletop.top.colour"),
    ("decor: {posters: 2, pictures: 1}\n", "decor.pictures"),
    ("random_openings: {count: 1, glass: true}\n", "random_openings.glass"),
])
def test_unknown_key_names_file_and_key(tmp_path, text, key):
    p = _write(tmp_path, text)
    with pytest.raises(SceneError) as err:
        load_spec(p)
    assert err.value.path == p and err.value.key == key
    assert str(err.value).startswith(f"{p}: key '{key}': unknown key; allowed keys")


def test_bad_randomised_values(tmp_path):
    with pytest.raises(SceneError, match="expected a string \\(one of none, grain, tiles, wood, carpet\\)") as err:
        load_spec(_write(tmp_path, "floor: {textures: [marble]}\n"))
    assert err.value.key == "floor.textures[0]"
    with pytest.raises(SceneError, match=r"glare_level .* or glare_levels, not both") as err:
        load_spec(_write(tmp_path, "glare_level: L1\nglare_levels: [L0, L2]\n"))
    assert err.value.key == "glare_levels"
    with pytest.raises(SceneError, match="one of cup, bottle, vase") as err:
        load_spec(_write(tmp_path, "clutter: {kinds: [teapot]}\n"))
    assert err.value.key == "clutter.kinds[0]"


def test_glare_level_drawn_per_seed_fills_the_floor():
    levels = {}
    for seed in range(12):
        scene = build("randomised", seed)
        floor = scene.mesh("floor").material
        preset = GLARE_LEVELS[scene.glare_level]["floor"]
        spec_lo = preset["specular"] if not isinstance(preset["specular"], list) else preset["specular"][0]
        spec_hi = preset["specular"] if not isinstance(preset["specular"], list) else preset["specular"][1]
        assert spec_lo <= floor.specular <= spec_hi
        assert preset["roughness"][0] <= floor.roughness <= preset["roughness"][1]
        levels[scene.glare_level] = floor.class_name
    # every level shows up in 12 seeds; L0 floors are matte, L2 floors near-mirrors
    assert levels.keys() == {"L0", "L1", "L2"}
    assert levels["L0"] == "matte" and levels["L1"] == "glossy" and levels["L2"] == "mirror"


def test_palette_and_texture_kinds_drawn():
    kinds, colours = set(), set()
    palette = {tuple(c) for c in load_spec("randomised").floor.colors}
    for seed in range(10):
        floor = build("randomised", seed).mesh("floor").material
        kinds.add(floor.texture.kind)
        colours.add(floor.base_color)
        # within +-15 % (color_jitter) of one palette entry, channel by channel
        assert any(np.all(np.abs(np.array(floor.base_color) - c) <= 0.15 * np.array(c) + 1e-9) for c in palette)
        assert floor.ir_reflectance == pytest.approx(float(np.mean(floor.base_color)))
    assert len(kinds) >= 3 and len(colours) == 10


def test_wood_texture_planks_and_joints():
    # no grain, no plank offsets: 1 on the planks, grout_albedo on the joints. Texels are 5 mm; the joints
    # (2 cm wide, at v = 0, 0.2, ..., 1.0 m) cover the texel centres within 1 cm of them: 2 + 4 x 4 + 2 rows.
    m = albedo_modulation(TextureSpec(kind="wood", contrast=0.0, tile_contrast=0.0, tile_m=0.2, period_m=1.0,
                                      grout_m=0.02, grout_albedo=0.5, size=200))
    assert np.all(m == m[:, :1])  # planks run along u
    rows = m[:, 0]
    assert np.count_nonzero(rows == np.float32(0.5)) == 20
    assert np.count_nonzero(rows == np.float32(1.0)) == 180
    carpet = albedo_modulation(TextureSpec(kind="carpet", contrast=0.3, seed=1, size=256, period_m=1.0))
    assert 0.25 <= float(carpet.std()) <= 0.4 and abs(float(carpet.mean()) - 1.0) < 0.05


def test_lamps_count_and_colour_temperature():
    np.testing.assert_allclose(blackbody_tint(6500.0), (1.0, 1.0, 1.0), rtol=1e-12)
    r, g, b = blackbody_tint(2700.0)
    assert r == 1.0 and 0.5 < g < 0.8 and 0.2 < b < g  # warm white
    assert blackbody_tint(10000.0)[2] == 1.0  # blue white
    scene = build("randomised", 4, {"lamps.count": 4, "lamps.color_temperature_k": 3000.0})
    lamps = [li for li in scene.lights if li.name.startswith("lamp_")]
    assert len(lamps) == 4 and scene.params["lamps"]["count"] == 4
    tint = np.array(lamps[0].rgb) / max(lamps[0].rgb)
    np.testing.assert_allclose(tint, blackbody_tint(3000.0), rtol=1e-12)
    xs = sorted(float(scene.mesh(li.mesh).mesh.vertices[:, 0].mean()) for li in lamps)
    np.testing.assert_allclose(np.diff(xs), scene.params["length_m"] / 4, rtol=1e-9)  # evenly spaced


def test_glass_walls_doors_and_clutter_materials():
    found = {"glass_wall": 0, "glass_door": 0}
    for seed in range(8):
        scene = build("randomised", seed)
        height, hw = scene.params["height_m"], scene.params["width_m"] / 2
        panes = [m for m in scene.meshes if m.name.startswith("pane_")]
        glazed = [o for o in scene.params.get("random_openings", []) if o["glass"]]
        assert len(panes) == len(glazed)
        for pane, o in zip(panes, glazed, strict=True):
            found[o["kind"]] += 1
            assert pane.material.class_id == MATERIAL_CLASSES["glass"]
            lo, hi = pane.mesh.bounds
            # in the wall's plane (its middle, 10 mm thick), across the whole opening, from the floor
            y_mid = (1.0 if o["side"] == "left" else -1.0) * (hw + 0.05)
            assert (lo[1] + hi[1]) / 2 == pytest.approx(y_mid) and hi[1] - lo[1] == pytest.approx(0.01)
            assert hi[0] - lo[0] == pytest.approx(o["width_m"]) and lo[2] == 0.0
            assert hi[2] == pytest.approx(height if o["kind"] == "glass_wall" else o["top_m"])
        for table in scene.params.get("tables", []):
            for obj in table["objects"]:
                cls = scene.mesh(obj["name"]).material.class_name
                want = "glass" if obj["kind"] in GLASS_KINDS else ("mirror" if obj["kind"].startswith("chrome")
                                                                   else cls)
                assert cls == want
    assert found["glass_wall"] >= 1 and found["glass_door"] >= 1


def test_vessel_is_a_closed_thin_shell():
    profile = [(0.0, 0.03), (0.1, 0.04)]
    mesh = vessel_mesh(profile, wall_m=0.002, base_m=0.005)
    assert mesh.is_watertight and mesh.is_volume
    # the glass volume of a frustum shell: outer frustum minus the inner one above the base
    def frustum(r0, r1, h):
        return math.pi * h * (r0 * r0 + r0 * r1 + r1 * r1) / 3
    r_in_base = 0.028 + (0.038 - 0.028) * 0.005 / 0.1
    expected = frustum(0.03, 0.04, 0.1) - frustum(r_in_base, 0.038, 0.095)
    n = 32  # the polygon's area is n/(2 pi) sin(2 pi / n) of the circle's
    assert mesh.volume == pytest.approx(expected * n / (2 * math.pi) * math.sin(2 * math.pi / n), rel=0.02)


def test_tabletop_camera_looks_at_the_objects():
    for seed in range(4):
        scene = build("tabletop", seed)
        cam = scene.params["camera"]
        target = np.array(scene.params["table"]["centre_xyz"])
        assert 0.5 <= cam["view_distance_m"] <= 1.0 and 25 <= cam["pitch_down_deg"] <= 55
        assert len(scene.trajectory) == 60
        for T in scene.trajectory:
            ray = target - T[:3, 3]
            d = float(np.linalg.norm(ray))
            assert d == pytest.approx(cam["view_distance_m"], abs=0.02)
            np.testing.assert_allclose(ray / d, T[:3, 2], atol=0.02)  # the optical axis points at it
        for obj in scene.params["table"]["objects"]:  # every object 0.3-1.3 m from the first pose
            dist = math.dist(scene.trajectory[0][:3, 3], (obj["x_m"], obj["y_m"], target[2]))
            assert 0.3 <= dist <= 1.3


def test_table_of_known_size_marks_its_cells():
    # a 0.80 x 0.60 m table top with its edges on grid lines (x 0.6-1.4, y -0.3-0.3): exactly 16 x 12 cells of
    # 5 cm, the objects on it inside them; nothing else occupied within 10 cm of the table
    over = {"tabletop.x_m": 1.0, "tabletop.y_m": 0.0, "tabletop.length_m": 0.8, "tabletop.width_m": 0.6,
            "tabletop.wall_gap_m": 0.5, "tabletop.side_wall_prob": 0.0}
    for seed in (0, 1):
        scene = build("tabletop", seed, over)
        assert scene.params["table"]["objects"]
        grid = GridSpec((0.5, -0.4), (20, 16), 0.05)
        occ = gt_occupancy(scene, grid)
        want = np.zeros(grid.shape, bool)
        want[2:18, 2:14] = True
        np.testing.assert_array_equal(occ, want)


def test_glass_pixels_are_material_4_in_the_exact_pass():
    from glaresim.render import mitsuba_dict
    from glaresim.render.backend import setup_mitsuba
    from glaresim.render.gt import cast_ground_truth, material_ids, shape_ids
    from glaresim.render.mitsuba_scene import load_scene

    mi = setup_mitsuba("mono").mi
    scene = build("tabletop", 3)  # two glass things lie on the table, a bottle and a vase stand in full view
    loaded = load_scene(mi, "mono", mitsuba_dict(scene, "mono"), scene.name, 4, {}, {})
    intr = Intrinsics.from_hfov(W, H, 87.0)
    T = scene.trajectory[0]
    gt = cast_ground_truth(loaded.scene, intr, T)
    ids = shape_ids(loaded.scene)
    mat = material_ids(gt.shape_index, ids, scene.material_classes)
    names = np.array([*ids, ""])[gt.shape_index]
    T_cam = np.linalg.inv(T)

    def pixels(points: np.ndarray) -> np.ndarray:
        return intr.project((points @ T_cam[:3, :3].T) + T_cam[:3, 3])

    def in_view(bounds: np.ndarray) -> bool:  # all 8 corners of the box project into the image
        corners = np.array([[bounds[i][0], bounds[j][1], bounds[k][2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
        uv = pixels(corners)
        return bool(np.all((uv >= 0) & (uv <= (W - 1, H - 1))))

    glass_objects = [o for o in scene.params["table"]["objects"] if o["kind"] in GLASS_KINDS and not o["lying"]
                     and in_view(scene.mesh(o["name"]).mesh.bounds)]
    assert len(glass_objects) >= 2
    for obj in glass_objects:
        on = names == obj["name"]
        assert on.sum() > 20 and np.all(mat[on] == MATERIAL_CLASSES["glass"])
        # a point 4 mm inside the outer wall on the camera's side, half-way up: the ray to it meets the glass
        lo, hi = scene.mesh(obj["name"]).mesh.bounds
        centre = np.array([obj["x_m"], obj["y_m"], (lo[2] + hi[2]) / 2])
        towards = T[:3, 3] - centre
        towards[2] = 0.0
        p = centre + (np.linalg.norm(hi[:2] - lo[:2]) / (2 * math.sqrt(2)) - 0.004) * towards / np.linalg.norm(towards)
        u, v = pixels(p[None])[0]
        assert names[round(v), round(u)] == obj["name"]
    assert set(names[mat == MATERIAL_CLASSES["glass"]]) == {o["name"] for o in scene.params["table"]["objects"]
                                                           if o["kind"] in GLASS_KINDS} & set(names.ravel())


def test_decor_keeps_clear_of_openings_and_each_other():
    seen = 0
    for seed in range(6):
        scene = build("randomised", seed)
        panels = scene.params.get("decor", [])
        seen += len(panels)
        holes = [(o["side"], o["x_m"], o["width_m"]) for o in scene.params.get("random_openings", [])]
        for k, p in enumerate(panels):
            a, b = p["x_m"] - p["width_m"] / 2, p["x_m"] + p["width_m"] / 2
            for side, x, w in holes:  # 20 cm of wall between a panel and an opening
                if side == p["side"]:
                    assert b + 0.2 <= x - w / 2 or a - 0.2 >= x + w / 2, (seed, p, x, w)
            for q in panels[k + 1:]:
                if q["side"] == p["side"] and min(p["z1_m"], q["z1_m"]) > max(p["z0_m"], q["z0_m"]):
                    assert b + 0.2 <= q["x_m"] - q["width_m"] / 2 or a - 0.2 >= q["x_m"] + q["width_m"] / 2
            lo, hi = scene.mesh(p["name"]).mesh.bounds
            assert lo[2] == pytest.approx(p["z0_m"]) and hi[2] == pytest.approx(p["z1_m"])
    assert seen >= 10


def test_spec_at_level_names_the_key():
    from glaresim.scene.spec import spec_at_level

    spec = load_spec("randomised")
    assert spec_at_level(spec, "L2").glare_level == "L2"
    with pytest.raises(SceneError, match="not one of the spec's glare_levels") as err:
        spec_at_level(load_spec("tabletop").with_overrides({"glare_levels": ["L0"]}), "L1")
    assert err.value.key == "glare_levels"


def test_daylight_windows_hang_on_the_walls_facing_in_and_leave_the_rest_alone():
    """tabletop_daylight: 1-2 emitting windows on the room's inner wall faces, facing into the room, within the
    wall and below the ceiling; not obstacles; the table, objects, lamps and camera are tabletop's own draws."""
    for seed in range(6):
        day, plain = build("tabletop_daylight", seed), build("tabletop", seed)
        wins = [m for m in day.meshes if m.name.startswith("window_")]
        assert 1 <= len(wins) <= 2 and len(wins) == len(day.params["windows"])
        room = day.params["room"]
        centre = np.array([(room["x_front_m"] + room["x_back_m"]) / 2, (room["y_lo_m"] + room["y_hi_m"]) / 2])
        for m, info in zip(wins, day.params["windows"], strict=True):
            assert not m.obstacle and m.material.kind == "emitter" and m.material.radiance_ir > 0
            assert 10 <= info["radiance"] <= 40
            v = np.asarray(m.mesh.vertices)
            assert v[:, 2].min() >= 0.7 - 1e-9 and v[:, 2].max() <= room["height_m"] - 0.1 + 1e-9
            assert np.all(v[:, 0] >= room["x_front_m"] - 1e-9) and np.all(v[:, 0] <= room["x_back_m"] + 1e-9)
            assert np.all(v[:, 1] >= room["y_lo_m"] - 1e-9) and np.all(v[:, 1] <= room["y_hi_m"] + 1e-9)
            fixed = {"back": (0, room["x_back_m"]), "front": (0, room["x_front_m"]),
                     "left": (1, room["y_hi_m"]), "right": (1, room["y_lo_m"])}[info["wall"]]
            np.testing.assert_allclose(v[:, fixed[0]], fixed[1], atol=0.006)  # on the wall's inner face
            normal = np.asarray(m.mesh.face_normals)[0]
            assert np.dot(normal[:2], centre - v[0, :2]) > 0  # emitting into the room
        same = [n for n in ("table", "camera", "lamps") if day.params.get(n) != plain.params.get(n)]
        assert same == []
        assert [np.asarray(T).tobytes() for T in day.trajectory] == [np.asarray(T).tobytes() for T in plain.trajectory]
    assert "windows" not in build("tabletop", 0).params  # the plain family has none
