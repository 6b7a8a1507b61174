"""The colour camera's deterministic lamp pass (``ColourCameraConfig.direct`` 'lamp_pass',
glaresim.render.colour_direct): a lamp-lit wall against its analytic radiance, thin glass followed, a sharp
albedo edge kept sharp with the coarse denoised indirect light on it, determinism, the config and its hash."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from glaresim.dataset.format import jsonable
from glaresim.errors import ConfigError
from glaresim.render.colour_direct import ColourDirectConfig
from glaresim.render.colour_isp import ColourCameraConfig

_W, _H = 160, 96
_WALL_X_M = 2.0
_LAMP = {"centre_m": (1.0, 0.0, 1.8), "half_m": 0.02, "radiance": 4000.0}
"""A small square lamp facing the wall (+x), above the colour camera's field: (0.04 m)^2 at 1.1-1.3 m."""
_ALBEDO = (0.8, 0.2)
"""The wall's albedo left (y > 0) and right (y < 0) of its edge at y = _EDGE_Y_M."""
_EDGE_Y_M = -0.013
"""Off the pixel centres, so the edge falls inside a pixel."""


def _rect(centre: tuple[float, float, float], R: np.ndarray, half_a: float, half_b: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R @ np.diag([half_a, half_b, 1.0])
    T[:3, 3] = centre
    return T


_FACING_MINUS_X = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])  # local z -> world -x
_FACING_PLUS_X = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # local z -> world +x


def _matte(albedo: float) -> dict:
    return {"type": "diffuse", "reflectance": {"type": "rgb", "value": [albedo] * 3}}


def _wall_scene(pane: bool = False) -> dict:
    """Two matte wall halves meeting at y = _EDGE_Y_M, x = _WALL_X_M, lit by _LAMP; optionally a thin glass
    pane at x = 1.6 in front of the lower right of the view (out of the lamp's light to the visible wall)."""
    left_half = 2.0
    scene = {
        "type": "scene",
        "wall_left": {"type": "rectangle", "bsdf": _matte(_ALBEDO[0]),
                      "to_world": _rect((_WALL_X_M, _EDGE_Y_M + left_half, 1.0), _FACING_MINUS_X, 2.0, left_half)},
        "wall_right": {"type": "rectangle", "bsdf": _matte(_ALBEDO[1]),
                       "to_world": _rect((_WALL_X_M, _EDGE_Y_M - left_half, 1.0), _FACING_MINUS_X, 2.0, left_half)},
        "lamp": {"type": "rectangle", "bsdf": _matte(0.0),
                 "to_world": _rect(_LAMP["centre_m"], _FACING_PLUS_X, _LAMP["half_m"], _LAMP["half_m"]),
                 "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [_LAMP["radiance"]] * 3}}},
    }
    if pane:
        scene["pane"] = {"type": "rectangle", "to_world": _rect((1.6, -0.15, 1.0), _FACING_MINUS_X, 0.12, 0.1),
                         "bsdf": {"type": "thindielectric", "int_ior": 1.5046, "ext_ior": 1.000277}}
    return scene


def _render(scene: dict, seed: int = 0, ambient: float = 0.0, **direct: object) -> tuple[np.ndarray, object]:
    """(linear (h, w, 3) of the lamp pass, the emulator) for the colour camera at a level pose 1 m high."""
    from glaresim.frame import robot_camera_pose
    from glaresim.render.colour_direct import colour_lamp_pass
    from glaresim.render.emulator import Emulator, EmulatorConfig, with_resolution
    from glaresim.render.mitsuba_scene import translate

    camera = ColourCameraConfig(direct="lamp_pass", direct_pass=ColourDirectConfig(**direct))
    config = replace(with_resolution(EmulatorConfig(), _W, _H), rgb_camera=camera, rgb_ambient_radiance=ambient)
    em = Emulator(scene, config)
    _, loaded = em._load("rgb")
    T = robot_camera_pose(0.0, 0.0, 1.0, 0.0) @ translate(config.sensor.rgb_offset_m)
    linear = colour_lamp_pass(loaded, em.rgb_intrinsics, T, seed, camera.direct_pass)
    return linear, (em, T)


def _wall_points(em: object, T: np.ndarray, du: float = 0.0) -> np.ndarray:
    """(h, w, 3) world points where the colour camera's rays through the pixel centres shifted by ``du``
    pixels along the rows meet the wall plane x = _WALL_X_M."""
    intr = em.rgb_intrinsics
    v, u = np.mgrid[0:intr.height, 0:intr.width].astype(np.float64)
    d = np.stack([(u + du - intr.cx_px) / intr.fx_px, (v - intr.cy_px) / intr.fy_px, np.ones_like(u)], -1) @ T[:3, :3].T
    t = (_WALL_X_M - T[0, 3]) / d[..., 0]
    return T[:3, 3] + t[..., None] * d


def _edge_pixels(em: object, T: np.ndarray) -> np.ndarray:
    """(h, w) bool: the pixels whose footprint the wall's albedo edge crosses (its left and right borders on
    either side of y = _EDGE_Y_M)."""
    left, right = (_wall_points(em, T, du)[..., 1] > _EDGE_Y_M for du in (-0.5, 0.5))
    return left != right


def _analytic_radiance(p: np.ndarray, n: int = 40) -> np.ndarray:
    """(h, w) radiance leaving the wall at points p towards the camera from the square lamp alone:
    albedo / pi x L x the integral of cos_lamp cos_wall / r^2 over the lamp's area, by an n x n midpoint rule
    (converged: n = 20 and 40 agree to 1e-6; the point formula L A cos cos / r^2 is 0.6 % off at the nearest
    wall points)."""
    cx, cy, cz = _LAMP["centre_m"]
    half = _LAMP["half_m"]
    t = ((np.arange(n) + 0.5) / n * 2.0 - 1.0) * half
    e = np.zeros(p.shape[:2])
    for dy in t:
        for dz in t:
            v = p - np.array([cx, cy + dy, cz + dz])
            r2 = np.sum(v * v, axis=-1)
            # lamp normal +x, wall normal -x: both cosines are v_x / r
            e += (v[..., 0] ** 2 / r2) / r2
    e *= (2.0 * half / n) ** 2 * _LAMP["radiance"]
    albedo = np.where(p[..., 1] > _EDGE_Y_M, _ALBEDO[0], _ALBEDO[1])
    return albedo / np.pi * e


def test_a_lamp_lit_wall_reads_its_analytic_radiance() -> None:
    linear, (em, T) = _render(_wall_scene(), lamp_samples=3)
    expected = _analytic_radiance(_wall_points(em, T))
    # nothing else lights the wall (no environment, a black lamp body): the indirect light is 0, and the
    # direct light is the lamp's, to the quadrature's accuracy (3 x 3 points on a lamp 3 % of its distance:
    # measured within 6e-5); the pixels the albedo edge crosses read their average albedo, between the sides
    edge = _edge_pixels(em, T)
    assert edge.any(axis=1).all() and edge.sum() == edge.shape[0]  # one pixel per row
    other = np.where(_wall_points(em, T)[..., 1] > _EDGE_Y_M, _ALBEDO[1] / _ALBEDO[0], _ALBEDO[0] / _ALBEDO[1])
    for c in range(3):
        np.testing.assert_allclose(linear[..., c][~edge], expected[~edge], rtol=5e-4)
        lo, hi = np.minimum(expected, expected * other)[edge], np.maximum(expected, expected * other)[edge]
        assert np.all((linear[..., c][edge] >= lo * 0.999) & (linear[..., c][edge] <= hi * 1.001))
    assert 0.5 < float(expected.max()) and float(expected.min()) > 0.01  # the figure is not trivially 0


def test_thin_glass_passes_its_transmission() -> None:
    """Seen through a thin pane, the wall reads the pane's null transmission of the same radiance (the mirrored
    part meets nothing lit): the camera ray is followed through the mask, as the IR passes do."""
    from glaresim.render.scene_dict import thin_glass_reflectance

    clear, _ = _render(_wall_scene())
    behind, _ = _render(_wall_scene(pane=True))
    ratio = behind[..., 1] / clear[..., 1]
    through = np.abs(ratio - 1.0) > 1e-3
    assert 200 < through.sum() < 0.5 * through.size  # the pane covers part of the view
    inner = through.copy()
    for axis in (0, 1):
        inner &= np.roll(through, 1, axis) & np.roll(through, -1, axis)
    np.testing.assert_allclose(ratio[inner], 1.0 - thin_glass_reflectance(), rtol=1e-3)


def test_solid_glass_casts_its_fresnel_shadow_or_a_black_one() -> None:
    """A glass slab (solid ``dielectric``, 4 cm thick) between the lamp and the wall, out of the camera's view:
    'transmit' (the default) lights its shadow with two faces' transmission, 'opaque' leaves it black as the
    path tracer does without caustics."""
    from glaresim.render.scene_dict import solid_glass_reflectance

    def with_slab() -> dict:
        scene = _wall_scene()
        # x 1.20-1.24, y +-0.1, z 1.6-1.75: above the view (the camera sees z < 1.46 at x 1.2); its shadow falls
        # on the visible wall at z ~ 0.9-1.55
        scene["slab"] = {"type": "cube", "bsdf": {"type": "dielectric", "int_ior": 1.5046, "ext_ior": 1.000277},
                         "to_world": _rect((1.22, 0.0, 1.675), np.eye(3), 0.02, 0.1) @ np.diag([1.0, 1.0, 0.075, 1.0])}
        return scene

    clear, _ = _render(_wall_scene())
    shadowed = {mode: _render(with_slab(), glass_shadows=mode)[0] for mode in ("transmit", "opaque")}
    ratio = shadowed["transmit"][..., 1] / clear[..., 1]
    two_faces = (1.0 - solid_glass_reflectance()) ** 2  # 0.921
    # every lamp point's shadow ray crosses both faces (the umbra), some of them (the penumbra) or none; the
    # slab's mirrored light adds at most 4e-4 (the indirect paths' caustic)
    assert np.all((ratio > two_faces * 0.999) & (ratio < 1.001))
    umbra = ratio < two_faces + 0.01
    assert 500 < umbra.sum() < 0.5 * umbra.size
    np.testing.assert_allclose(ratio[umbra], two_faces, rtol=1e-3)
    assert np.all(shadowed["opaque"][..., 1][umbra] < 1e-3 * clear[..., 1][umbra])  # the caustic's trace alone
    outside = ~(np.abs(ratio - 1.0) > 1e-3)
    np.testing.assert_allclose(shadowed["opaque"][..., 1][outside], clear[..., 1][outside], rtol=1e-3)
    with pytest.raises(ConfigError, match="glass_shadows"):
        ColourDirectConfig(glass_shadows="soft")


def test_a_sharp_edge_stays_sharp_under_the_denoised_indirect_light() -> None:
    """With a uniform environment the wall also gets indirect light (from the coarse grid, denoised by OIDN
    and upsampled); the albedo edge still goes from one side's level to the other's within one pixel, and
    that level ratio is the albedo ratio (the indirect light carries no texture of its own)."""
    linear, (em, T) = _render(_wall_scene(), ambient=0.5)
    direct_only, _ = _render(_wall_scene())
    g = linear[..., 1].astype(np.float64)
    indirect = g - direct_only[..., 1]
    assert float(np.median(indirect / g)) > 0.2  # the environment's light is a good part of the level
    edge = _edge_pixels(em, T)
    x = _wall_points(em, T)[..., 1]
    for row in range(_H // 4, 3 * _H // 4, 8):
        e = int(np.nonzero(edge[row])[0][0])
        # the edge's own pixel holds both sides (the box filter's average); the pixels on either side of it
        # already read their side's level, the same as one further out (within 2 %): no blur across the edge
        assert g[row, e - 1] == pytest.approx(g[row, e - 2], rel=0.02)
        assert g[row, e + 1] == pytest.approx(g[row, e + 2], rel=0.02)
        bright, dark = (g[row, e - 1], g[row, e + 1]) if x[row, e - 1] > _EDGE_Y_M else (g[row, e + 1], g[row, e - 1])
        assert bright / dark == pytest.approx(_ALBEDO[0] / _ALBEDO[1], rel=0.05)
        assert min(bright, dark) <= g[row, e] <= max(bright, dark)


def test_same_seed_same_bytes_and_only_the_indirect_light_moves_with_it() -> None:
    from glaresim.render.emulator import Emulator, EmulatorConfig, with_resolution

    camera = ColourCameraConfig(direct="lamp_pass")
    em = Emulator("corridor_L1", replace(with_resolution(EmulatorConfig(), 64, 40), rgb_camera=camera))
    a, b, c = (em.frame(seed=s) for s in (4, 4, 5))
    np.testing.assert_array_equal(a.rgb, b.rgb)
    assert not np.array_equal(a.rgb, c.rgb)
    valid = a.rgb.any(axis=-1)
    assert float(a.rgb[valid].mean()) == pytest.approx(camera.isp.exposure_set_point, abs=8.0)
    base = Emulator("corridor_L1", with_resolution(EmulatorConfig(), 64, 40)).frame(seed=4)
    for name in ("depth_m", "ir_left", "ir_right", "depth_gt_m"):  # only the colour changes with the mode
        np.testing.assert_array_equal(getattr(a, name), getattr(base, name), err_msg=name)


def test_config_errors_and_hashes() -> None:
    from glaresim.render.emulator import EmulatorConfig

    with pytest.raises(ConfigError, match="direct must be one of") as info:
        ColourCameraConfig(direct="analytic")
    assert info.value.key == "rgb_camera.direct"
    for name, bad in (("subpixel", 0), ("indirect_scale", 1.5), ("glossy_samples", 0), ("max_bounces", -1)):
        with pytest.raises(ConfigError, match=f"ColourDirectConfig.{name} must be an integer") as info:
            ColourDirectConfig(**{name: bad})
        assert info.value.key == f"rgb_camera.direct_pass.{name}"
    with pytest.raises(ConfigError, match="direct_pass must be a ColourDirectConfig"):
        ColourCameraConfig(direct_pass={"subpixel": 2})
    # left out of config hashes at their defaults (revision 6's hashes stay), written out otherwise
    default = jsonable(EmulatorConfig())["rgb_camera"]
    assert "direct" not in default and "direct_pass" not in default
    chosen = jsonable(EmulatorConfig(rgb_camera=ColourCameraConfig(direct="lamp_pass",
                                                                   direct_pass=ColourDirectConfig(subpixel=2))))
    assert chosen["rgb_camera"]["direct"] == "lamp_pass"
    assert chosen["rgb_camera"]["direct_pass"]["subpixel"] == 2


def test_config_round_trips_through_json(tmp_path) -> None:
    from glaresim.render.emulator import EmulatorConfig
    from glaresim.sim2real import load_emulator_config, save_emulator_config

    config = EmulatorConfig(rgb_camera=ColourCameraConfig(direct="lamp_pass",
                                                          direct_pass=ColourDirectConfig(indirect_scale=3)))
    save_emulator_config(config, tmp_path / "emulator.json")
    assert load_emulator_config(tmp_path / "emulator.json") == config
