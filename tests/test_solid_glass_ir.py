"""``EmulatorConfig.ir_solid_glass``: solid glass in the IR views refracting ('refract', the default, the same
bytes as before the option) or rendered as thin glass ('thin'), so that the pair reads the scene behind it.

The frames are tabletop (scene seed 0) at its first pose, 160x96: a cup and three bottles, 409 glass pixels.
What 'behind the glass' is comes from geometry here: the exact pass of the same scene without its glass shapes.
"""

from __future__ import annotations

import hashlib
from dataclasses import replace

import numpy as np
import pytest

from glaresim.dataset.format import jsonable
from glaresim.errors import ConfigError
from glaresim.frame import Frame
from glaresim.render.emulator import Emulator, EmulatorConfig, with_resolution
from glaresim.render.emulator_config import SOLID_GLASS_EXTRA_BOUNCES, ir_continuations
from glaresim.render.gt import cast_ground_truth
from glaresim.render.mitsuba_scene import use_variant
from glaresim.render.scene_dict import clean_scene_dict, solid_glass_reflectance, thin_glass_reflectance

GLASS = 4
REFRACT_FRAME_SHA256 = "21d810d9d681185e92959ae131519a92614a2239597adb73ca1805557db1ec68"
"""``_frame_sha256`` of tabletop seed 0, pose 0, 160x96, ``EmulatorConfig()`` (revision 6, RGB included), made
by the code before ``ir_solid_glass`` existed (commit 9fb3a22) on the project's machine (Mitsuba 3.9.1,
llvm_ad_mono): the default must keep every array's bytes."""


def _frame_sha256(frame: Frame) -> str:
    """sha256 over every array of a frame (name, dtype, shape and bytes of each, in a fixed order)."""
    arrays = {"depth_m": frame.depth_m, "depth_gt_m": frame.depth_gt_m, "rgb": frame.rgb,
              "ir_left": frame.ir_left, "ir_right": frame.ir_right,
              **{f"labels.{k}": getattr(frame.labels, k) for k in ("hole", "spike", "reliability_binary",
                                                                    "reliability_soft")},
              **{f"extras.{k}": v for k, v in sorted(frame.extras.items())}}
    h = hashlib.sha256()
    for name, a in arrays.items():
        assert a is not None, name
        a = np.ascontiguousarray(a)
        h.update(name.encode())
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def frames() -> dict[str, Frame]:
    base = with_resolution(EmulatorConfig(), 160, 96)
    return {mode: Emulator("tabletop", replace(base, ir_solid_glass=mode), scene_seed=0).frame(seed=0)
            for mode in ("refract", "thin")}


@pytest.fixture(scope="module")
def surface_behind_m(frames: dict[str, Frame]) -> np.ndarray:
    """(H, W) z-depth of the first surface that is not glass along each pixel's ray (0: none)."""
    em = Emulator("tabletop", with_resolution(EmulatorConfig(render_rgb=False), 160, 96), scene_seed=0)
    mi = use_variant("mono")
    scene_dict, _ = clean_scene_dict(em.source.ir_dict, mi)
    glass_ids = {k for k, c in em.source.material_classes.items() if c == GLASS}
    assert glass_ids, "tabletop seed 0 has glass objects"
    without_glass = mi.load_dict({k: v for k, v in scene_dict.items() if k not in glass_ids}, optimize=False)
    return cast_ground_truth(without_glass, em.intrinsics, frames["refract"].T_world_from_camera).depth_m


def _glass_figures(frame: Frame, behind_m: np.ndarray) -> dict[str, float]:
    glass = frame.extras["material_id"] == GLASS
    valid = glass & (frame.depth_m > 0)
    n = valid.sum()
    at_behind = valid & (behind_m > 0) & (np.abs(frame.depth_m - behind_m) <= np.maximum(0.02, 0.03 * behind_m))
    return {"valid": valid.sum() / glass.sum(),
            "further": (valid & (frame.depth_m > frame.depth_gt_m + 0.02)).sum() / n,
            "at_behind": at_behind.sum() / n,
            "unreliable": (frame.labels.reliability_binary[valid] == 0).sum() / n,
            "ir_ratio": frame.ir_left[glass].mean() / frame.ir_left[~glass].mean()}


def test_default_keeps_the_bytes_of_the_code_before_the_option(frames: dict[str, Frame]) -> None:
    assert _frame_sha256(frames["refract"]) == REFRACT_FRAME_SHA256


def test_default_is_left_out_of_config_hashes() -> None:
    assert "ir_solid_glass" not in jsonable(EmulatorConfig())
    assert jsonable(EmulatorConfig(ir_solid_glass="thin"))["ir_solid_glass"] == "thin"


def test_unknown_mode_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="ir_solid_glass must be one of") as err:
        EmulatorConfig(ir_solid_glass="solid")
    assert err.value.key == "ir_solid_glass"
    with pytest.raises(ConfigError, match="solid glass mode") as err:
        clean_scene_dict({}, use_variant("mono"), "none")
    assert err.value.key == "ir_solid_glass"


def test_thin_follows_two_more_interfaces_in_the_deterministic_passes() -> None:
    config = EmulatorConfig()
    assert ir_continuations(config, config.projector.sampling) is config.projector.sampling
    thin = replace(config, ir_solid_glass="thin")
    assert ir_continuations(thin, thin.lamp_pass.rays).max_bounces == (thin.lamp_pass.rays.max_bounces
                                                                       + SOLID_GLASS_EXTRA_BOUNCES)


def test_solid_glass_becomes_a_mask_of_one_interface() -> None:
    mi = use_variant("mono")
    r0 = ((1.5 - 1.0) / (1.5 + 1.0)) ** 2  # 0.04
    assert solid_glass_reflectance(1.5, 1.0) == pytest.approx(r0)
    source = {"ball": {"type": "sphere", "bsdf": {"type": "dielectric", "int_ior": 1.5, "ext_ior": 1.0}},
              "rough": {"type": "sphere", "bsdf": {"type": "roughdielectric", "int_ior": 1.5, "ext_ior": 1.0}},
              "pane": {"type": "cube", "bsdf": {"type": "thindielectric", "int_ior": 1.5, "ext_ior": 1.0}}}
    kept, converted = clean_scene_dict(source, mi)
    assert converted  # the pane
    assert kept["ball"]["bsdf"]["type"] == "dielectric" and kept["rough"]["bsdf"]["type"] == "roughdielectric"
    thin, _ = clean_scene_dict(source, mi, "thin")
    for key in ("ball", "rough"):
        assert thin[key]["bsdf"]["type"] == "mask"
        np.testing.assert_allclose(thin[key]["bsdf"]["opacity"]["value"], [r0] * 3, rtol=1e-12)
    np.testing.assert_allclose(thin["pane"]["bsdf"]["opacity"]["value"], [2 * r0 / (1 + r0)] * 3, rtol=1e-12)
    assert thin_glass_reflectance(1.5, 1.0) == pytest.approx(2 * r0 / (1 + r0))


def test_a_loaded_glass_mesh_is_copied_with_the_mask_and_left_as_it_was() -> None:
    from glaresim.render.scene_export import mitsuba_mesh

    mi = use_variant("mono")
    vertices = np.array([[1.0, -0.1, 0.0], [1.0, 0.1, 0.0], [1.0, 0.0, 0.2]])
    mesh = mitsuba_mesh(mi, "cup", vertices, np.array([[0, 1, 2]]), {"type": "dielectric", "int_ior": 1.5,
                                                                      "ext_ior": 1.0})
    out, converted = clean_scene_dict({"cup": mesh}, mi, "thin")
    copy = out["cup"]
    assert converted and copy is not mesh
    assert mesh.bsdf().class_name() == "SmoothDielectric"
    assert copy.bsdf().class_name() == "MaskBSDF"
    np.testing.assert_allclose(np.array(mi.traverse(copy.bsdf())["opacity.value"]).ravel(), 0.04, rtol=1e-6)
    np.testing.assert_array_equal(np.array(copy.vertex_positions_buffer()), np.array(mesh.vertex_positions_buffer()))
    np.testing.assert_array_equal(np.array(copy.faces_buffer()), np.array(mesh.faces_buffer()))
    loaded = mi.load_dict(out, optimize=False)
    assert [shape.id() for shape in loaded.shapes()] == ["cup"]  # the exact pass's shape id, as before
    assert clean_scene_dict({"cup": mesh}, mi)[0]["cup"] is mesh  # 'refract': the same object


def test_thin_glass_reads_the_scene_behind_it(frames: dict[str, Frame], surface_behind_m: np.ndarray) -> None:
    refract = _glass_figures(frames["refract"], surface_behind_m)
    thin = _glass_figures(frames["thin"], surface_behind_m)
    # measured when this test was written: refract valid 0.978, further 0.618, at_behind 0.108, unreliable
    # 0.740, ir_ratio 0.138; thin valid 0.875, further 0.894, at_behind 0.332, unreliable 0.939, ir_ratio 0.718.
    # Refracting glass is dark (no dots through it) but most of its pixels still get a depth: the matcher
    # fills these narrow objects from the table around them, which is not the surface behind them.
    assert refract["ir_ratio"] < 0.25 and refract["at_behind"] < 0.2, refract
    assert thin["ir_ratio"] > 0.5, thin  # the dots and the table seen through the glass
    assert thin["valid"] > 0.7, thin
    assert thin["further"] > 0.8 and thin["further"] > refract["further"] + 0.15, (refract, thin)
    assert thin["unreliable"] > 0.85, thin  # spikes: the glass's depth_gt_m is its front surface
    assert thin["at_behind"] > 2 * refract["at_behind"] and thin["at_behind"] > refract["at_behind"] + 0.15, (
        refract, thin)


def test_the_exact_pass_and_the_colour_stream_do_not_change(frames: dict[str, Frame],
                                                            surface_behind_m: np.ndarray) -> None:
    refract, thin = frames["refract"], frames["thin"]
    np.testing.assert_array_equal(thin.depth_gt_m, refract.depth_gt_m)
    np.testing.assert_array_equal(thin.extras["material_id"], refract.extras["material_id"])
    np.testing.assert_array_equal(thin.extras["normals_cam"], refract.extras["normals_cam"])
    glass = thin.extras["material_id"] == GLASS
    assert glass.sum() > 300
    # the glass is the first surface: in front of what the glass-free scene shows there
    behind = surface_behind_m[glass]
    assert np.all((behind == 0) | (thin.depth_gt_m[glass] < behind - 1e-3))
    np.testing.assert_array_equal(thin.rgb, refract.rgb)
