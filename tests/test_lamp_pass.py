"""The deterministic lamp pass (``glaresim.render.lamp_pass``) against Mitsuba's path tracer and geometry.

Known answers: a matte floor and wall under one ceiling lamp, whose direct light the path tracer gives at
high spp (max_depth 2: direct light only); a box that shadows part of the floor; a polished floor that
shows the lamp at its mirror position. Renders are 96x64, so the file takes a few seconds.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from glaresim.config import SensorConfig
from glaresim.frame import Intrinsics, robot_camera_pose
from glaresim.render.builtin_scenes import rectangle_to_world

pytestmark = pytest.mark.slow

W, H = 96, 64
LAMP_RADIANCE = 8.0
LAMP_Z_M = 2.5


def _lamp(mi, x_m: float = 2.0) -> dict:
    T = rectangle_to_world((x_m, 0.0, LAMP_Z_M), "+z", 0.3, 0.3)
    T[:3, 2] *= -1.0  # face down
    T[:3, 1] *= -1.0  # keep the frame right-handed
    return {"type": "rectangle", "to_world": mi.ScalarTransform4f(T),
            "emitter": {"type": "area", "radiance": {"type": "uniform", "value": LAMP_RADIANCE}},
            "bsdf": {"type": "diffuse", "reflectance": {"type": "uniform", "value": 0.0}}}


def _scene(mi, floor_bsdf: dict, box: bool = False) -> dict:
    shapes = {
        "type": "scene",
        "floor": {"type": "rectangle", "bsdf": floor_bsdf,
                  "to_world": mi.ScalarTransform4f(rectangle_to_world((2.0, 0.0, 0.0), "+z", 5.0, 3.0))},
        "wall": {"type": "rectangle",
                 "to_world": mi.ScalarTransform4f(rectangle_to_world((5.0, 0.0, 1.5), "-x", 1.5, 3.0)),
                 "bsdf": {"type": "diffuse", "reflectance": {"type": "uniform", "value": 0.6}}},
        "lamp": _lamp(mi),
    }
    if box:
        shapes["box"] = {"type": "cube", "to_world": mi.ScalarTransform4f(
            np.array([[0.35, 0, 0, 2.0], [0, 0.35, 0, 0.0], [0, 0, 0.35, 1.0], [0, 0, 0, 1.0]])),
            "bsdf": {"type": "diffuse", "reflectance": {"type": "uniform", "value": 0.5}}}
    return shapes


@pytest.fixture(scope="module")
def mi():
    from glaresim.render.mitsuba_scene import use_variant

    return use_variant("mono")


def _pose() -> np.ndarray:
    return robot_camera_pose(-2.0, 0.0, 0.6, 15.0)


def _intrinsics() -> Intrinsics:
    s = SensorConfig(width=W, height=H)
    return Intrinsics.from_hfov(W, H, s.hfov_deg)


def _path_traced(mi, scene_dict: dict, spp: int = 1024) -> np.ndarray:
    """Mitsuba's path tracer, direct light only (max_depth 2), at the same pose and intrinsics."""
    from glaresim.render.mitsuba_scene import sensor_dict
    from glaresim.render.scene_dict import mitsuba_to_world

    intr = _intrinsics()
    d = dict(scene_dict)
    d["integrator"] = {"type": "path", "max_depth": 2}
    d["cam"] = sensor_dict(mi, intr, spp, "luminance", (0.0, 0.0, 0.0))
    d["cam"]["to_world"] = mi.ScalarTransform4f(mitsuba_to_world(_pose()))
    scene = mi.load_dict(d)
    return np.array(mi.render(scene, spp=spp, seed=1), dtype=np.float64)[..., 0]


def _lamp_pass(mi, scene_dict: dict, samples: int = 4) -> np.ndarray:
    from glaresim.render.lamp_pass import LampPassConfig, lamp_radiance

    return lamp_radiance(mi.load_dict(scene_dict), _intrinsics(), _pose(), LampPassConfig(samples=samples))


def test_matte_direct_light_matches_the_path_tracer(mi):
    scene = _scene(mi, {"type": "diffuse", "reflectance": {"type": "uniform", "value": 0.4}})
    ours = _lamp_pass(mi, scene)
    ref = _path_traced(mi, scene)
    lit = ref > 0.05 * ref.max()
    assert lit.mean() > 0.5
    # the images agree pixel for pixel up to the path tracer's own noise (1024 spp) and the fixed 4x4
    # lamp samples: mean within 3 %, 90 % of the pixels within 10 %
    ratio = ours[lit].mean() / ref[lit].mean()
    assert abs(ratio - 1.0) <= 0.03, f"lamp pass / path tracer = {ratio:.3f}"
    rel = np.abs(ours[lit] - ref[lit]) / ref[lit]
    assert np.percentile(rel, 90) <= 0.10, f"p90 relative difference {np.percentile(rel, 90):.3f}"


def test_lamp_pass_is_noise_free_and_identical_per_call(mi):
    scene = _scene(mi, {"type": "diffuse", "reflectance": {"type": "uniform", "value": 0.4}})
    a, b = _lamp_pass(mi, scene), _lamp_pass(mi, scene)
    np.testing.assert_array_equal(a, b)


def test_box_shadows_the_floor_below_it(mi):
    matte = {"type": "diffuse", "reflectance": {"type": "uniform", "value": 0.4}}
    lit = _lamp_pass(mi, _scene(mi, matte))
    shadowed = _lamp_pass(mi, _scene(mi, matte, box=True))
    ref = _path_traced(mi, _scene(mi, matte, box=True), spp=256)
    # where the path tracer says the box darkens the floor, the lamp pass does too, by the same amount
    from glaresim.render.gt import cast_ground_truth, shape_ids

    scene_box = mi.load_dict(_scene(mi, matte, box=True))
    gt = cast_ground_truth(scene_box, _intrinsics(), _pose())
    ids = shape_ids(scene_box)
    floor = gt.shape_index == ids.index("floor")
    dark = floor & (ref < 0.5 * _path_traced(mi, _scene(mi, matte), spp=256))
    assert dark.sum() >= 20, "the box must cast a visible shadow on the floor"
    assert np.median(shadowed[dark] / np.maximum(lit[dark], 1e-9)) <= 0.5
    assert abs(shadowed[dark].mean() / ref[dark].mean() - 1.0) <= 0.15


def test_polished_floor_shows_the_lamp_at_its_mirror_position(mi):
    plastic = {"type": "plastic", "diffuse_reflectance": {"type": "uniform", "value": 0.2},
               "specular_reflectance": {"type": "uniform", "value": 1.0}, "int_ior": 1.5}
    img = _lamp_pass(mi, _scene(mi, plastic))
    # the lamp's centre (2, 0, 2.5) mirrored in z = 0 is (2, 0, -2.5): project it into the camera
    T = _pose()
    p_cam = np.linalg.inv(T) @ np.array([2.0, 0.0, -LAMP_Z_M, 1.0])
    intr = _intrinsics()
    u = intr.fx_px * p_cam[0] / p_cam[2] + intr.cx_px
    v = intr.fy_px * p_cam[1] / p_cam[2] + intr.cy_px
    assert 0 <= u < W and 0 <= v < H, "the mirror image must be in view"
    at = img[round(v), round(u)]
    # the mirror image of the lamp: its radiance times the coat's Fresnel reflectance (>= 4 %), far above
    # the diffusely lit floor around it
    assert at >= 0.03 * LAMP_RADIANCE, f"mirror image of the lamp reads {at:.3f}"
    assert at >= 5.0 * np.median(img), f"mirror image {at:.3f} vs median {np.median(img):.3f}"


def test_emulator_frames_with_analytic_lamps_do_not_depend_on_the_render_seed(mi):
    from glaresim.render.emulator import Emulator, EmulatorConfig

    config = EmulatorConfig(sensor=SensorConfig(width=W, height=H), render_rgb=False)
    em = Emulator(_scene(mi, {"type": "diffuse", "reflectance": {"type": "uniform", "value": 0.4}}), config)
    T = _pose()
    em.frame(T, seed=0)
    mono = em._loaded["mono"]
    left_a, right_a = em._ir_radiance(mono, T, [1, 2, 3, 4])
    left_b, right_b = em._ir_radiance(mono, T, [5, 6, 7, 8])
    np.testing.assert_array_equal(left_a, left_b)
    np.testing.assert_array_equal(right_a, right_b)


@pytest.mark.parametrize(("rgb", "ir", "response", "expected"), [
    ((1.0, 1.0, 1.0), 0.1, 0.0, 0.1),  # an 850 nm band-pass imager sees the lamp's IR only
    ((1.0, 1.0, 1.0), 0.1, 2.0, 2.1),  # all-pass: + response x luminance (white: luminance 1)
    ((0.0, 1.0, 0.0), 0.0, 1.0, 0.7152),  # Rec. 709 green weight
])
def test_imager_radiance_adds_the_visible_band(rgb, ir, response, expected):
    from glaresim.render.scene_export import imager_radiance

    assert imager_radiance(rgb, ir, response) == pytest.approx(expected, rel=1e-6)


def test_all_pass_configs_are_checked():
    from glaresim.errors import ConfigError
    from glaresim.render.emulator import EmulatorConfig, ProjectorConfig
    from glaresim.render.ir_sensor import IRSensorConfig

    with pytest.raises(ConfigError, match="visible_response must be >= 0"):
        IRSensorConfig(visible_response=-1.0)
    with pytest.raises(ConfigError, match="ambient_mode must be 'path' or 'analytic'"):
        EmulatorConfig(ambient_mode="baked")
    with pytest.raises(ConfigError, match=r"needs ProjectorConfig\.mode 'analytic'"):
        EmulatorConfig(ambient_mode="analytic", projector=ProjectorConfig(mode="path"))
    with pytest.raises(ConfigError, match="cost_rounding must be one of"):
        EmulatorConfig(cost_rounding="down")


def test_revision_6_is_the_default_and_revision_config_gives_revisions_5_4_and_3():
    from glaresim.jobs import EMULATOR_REVISION
    from glaresim.render.emulator import (
        CURRENT_REVISION,
        DEFAULT_RGB_MAX_DEPTH,
        DEFAULT_RGB_WIDTH,
        Emulator,
        EmulatorConfig,
        revision_config,
        with_resolution,
    )

    c = with_resolution(EmulatorConfig(), 848, 480)
    assert EMULATOR_REVISION == CURRENT_REVISION == 6
    assert revision_config(6, c) is c
    assert (c.lamp_pass.samples, c.rgb_width, c.rgb_max_depth, c.max_depth) == (1, None, None, 5)
    assert (DEFAULT_RGB_WIDTH, DEFAULT_RGB_MAX_DEPTH) == (320, 3)
    em = Emulator("builtin:wall", c)
    assert (em.rgb_intrinsics.shape, em.rgb_max_depth, em.rgb_rr_depth) == ((181, 320), 8, 2)
    r5 = revision_config(5, c)
    assert r5.rgb_camera is None and r5 == dataclasses.replace(c, rgb_camera=None)
    assert (Emulator("builtin:wall", r5).rgb_max_depth, Emulator("builtin:wall", r5).rgb_rr_depth) == (3, None)
    assert Emulator("builtin:wall", with_resolution(EmulatorConfig(), 212, 120)).rgb_intrinsics.shape == (120, 212)
    r4 = revision_config(4, c)
    assert (r4.lamp_pass.samples, r4.rgb_width, r4.rgb_max_depth) == (1, 424, 5)
    for rays in (r4.projector.sampling, r4.lamp_pass.rays):
        assert (rays.glossy_samples, rays.lobe_key) == (4, "pixel")
    assert (c.projector.sampling.glossy_samples, c.lamp_pass.rays.lobe_key) == (2, "world")
    assert Emulator("builtin:wall", r4).rgb_intrinsics.shape == (240, 424)
    assert revision_config(4, with_resolution(EmulatorConfig(), 212, 120)).rgb_width == 212
    r3 = revision_config(3, c)
    assert (r3.lamp_pass.samples, r3.rgb_width, r3.rgb_max_depth) == (2, 848, 5)
    assert Emulator("builtin:wall", r3).rgb_intrinsics.shape == (480, 848)
    assert revision_config(3, EmulatorConfig(rgb_width=320)).rgb_width == 320
    assert revision_config(4, EmulatorConfig(rgb_max_depth=4)).rgb_max_depth == 4
    from glaresim.errors import ConfigError

    with pytest.raises(ConfigError, match="rgb_max_depth must be an integer >= 2"):
        EmulatorConfig(rgb_max_depth=1)
    from glaresim.render.projector_pass import ProjectorPassConfig

    with pytest.raises(ConfigError, match="lobe_key must be one of"):
        ProjectorPassConfig(lobe_key="view")
    with pytest.raises(ConfigError, match="lobe_cell_m > 0"):
        ProjectorPassConfig(lobe_cell_m=0.0)


def test_rgb_max_depth_reaches_the_rgb_integrator_only():
    """The RGB scene's path tracer takes ``rgb_max_depth``; the IR scene keeps ``max_depth``."""
    from glaresim.render.emulator import Emulator, EmulatorConfig, with_resolution

    em = Emulator("builtin:mirror_floor", with_resolution(EmulatorConfig(max_depth=6, rgb_max_depth=2), 32, 24))
    ir = em._load("mono")[1].scene.integrator()
    rgb = em._load("rgb")[1].scene.integrator()
    assert "max_depth = 6," in str(ir)
    assert "max_depth = 2," in str(rgb)


def test_revision_3_is_in_the_default_and_revision_2_is_gone():
    from glaresim.errors import ConfigError
    from glaresim.render.emulator import AE_SETPOINT_12BIT, RECTIFY_OFFSETS_PX, EmulatorConfig, revision_config
    from glaresim.render.pattern import REFERENCE_MATCHED

    c = EmulatorConfig()
    assert (c.ir.visible_response, c.ir.ae_metering, c.ambient_mode) == (1.0, "mean", "analytic")
    assert (c.cost_rounding, c.census_bit) == ("up", "darker")
    assert c.ir.ae_mean_setpoint == pytest.approx(1536 / 4095) == AE_SETPOINT_12BIT  # the D430 default
    assert c.projector.pattern == REFERENCE_MATCHED
    assert c.ir.rectify_offsets_px == RECTIFY_OFFSETS_PX
    with pytest.raises(ConfigError, match=r"emulator revision 2 is not available: known revisions are \[3, 4, 5, 6\] "
                       r"\(revision 2 last lived in commit 4d515e1"):
        revision_config(2, c)


def test_generated_lamps_emit_their_visible_luminance_in_the_ir_dict():
    from glaresim.render.scene_export import mitsuba_dict
    from glaresim.scene import build, load_spec

    scene = build(load_spec("corridor_L0"), 3)
    lamp = next(m for m in scene.meshes if m.material.kind == "emitter")
    mat = lamp.material
    import mitsuba as mi

    for response in (0.0, 1.0):
        d = mitsuba_dict(scene, "mono", visible_response=response)
        params = mi.traverse(d[lamp.name])
        key = next(k for k in params.keys() if k.endswith("radiance.value"))
        expected = mat.radiance_ir + response * sum(w * v for w, v in zip((0.2126, 0.7152, 0.0722),
                                                                          mat.radiance_rgb, strict=True))
        assert float(np.ravel(params[key])[0]) == pytest.approx(expected, rel=1e-5)


def test_emulate_cli_sees_the_lit_corridor_with_and_without_the_projector(tmp_path):
    """The all-pass imagers see corridor_L0 under its lamps (revision 2's 850 nm imager saw the dots on black:
    white LEDs emit 2 % in the IR); ``--no-projector`` gives the camera's passive IR image of the same room,
    metered to the same mean."""
    import cv2

    from glaresim.cli import main

    images = {}
    for flag in ((), ("--no-projector",)):
        out = tmp_path / ("passive" if flag else "active")
        assert main(["emulate", "corridor_L0", "--out", str(out), "--width", "160", "--height", "96",
                     "--seed", "3", *flag]) == 0
        images[bool(flag)] = cv2.imread(str(out / "ir_left.png"), cv2.IMREAD_UNCHANGED).astype(np.float64)
    active, passive = images[False], images[True]
    lit = passive > 8  # the room seen without the dots: most of the image, not a black frame
    assert lit.mean() > 0.5, lit.mean()
    # the same AE set point: the two images' means agree within a quarter
    assert abs(active.mean() - passive.mean()) < 0.25 * passive.mean(), (active.mean(), passive.mean())
    # the dots add high-frequency texture the passive image lacks
    import scipy.ndimage as ndi

    def texture(img):
        return float(np.abs(img - ndi.uniform_filter(img, 5)).mean())

    assert texture(active) > 1.5 * texture(passive), (texture(active), texture(passive))


def _wall_interior(frame, distance_m: float) -> tuple[slice, slice]:
    """The central 80 % of a fronto-parallel wall frame right of its left invalid band (fx B / Z + 2 columns),
    as benchmarks/bench_fidelity.py measures fill."""
    import math

    h, w = frame.shape
    band = math.ceil(frame.intrinsics.fx_px * 0.05 / distance_m) + 2
    return slice(h // 10, h - h // 10), slice(max(w // 10, band), w - w // 10)


def test_census_darker_fills_the_dark_wall_whose_dots_saturate():
    """A matte wall at 2 m lit only by the dots: the AE brings the mean to the D430's set point, so ~19 % of
    the pixels (the dots' centres) clip. With 'brighter' census bits each of them has the all-zero descriptor,
    scores 0 against any other saturated pixel and is rejected (SCORE_MIN); Zabih & Woodfill's 'darker' bits
    keep the plateau's shape. Measured at 212x120: fill 0.894 -> 0.986, SCORE_MIN 0.060 -> 0.008."""
    from glaresim.errors import ConfigError
    from glaresim.render.builtin_scenes import wall_scene
    from glaresim.render.emulator import Emulator, EmulatorConfig, with_resolution
    from glaresim.stereo.matcher import RejectReason, match

    cfg = dataclasses.replace(with_resolution(EmulatorConfig(render_rgb=False), 212, 120), ir_output_bits=10)
    # digitised on the rectified grid itself, so that the dots' centres clip to exactly 1023 (the candidate's
    # rectification resample interpolates most of them below it: test_rectification_resample_...)
    cfg = dataclasses.replace(cfg, ir=dataclasses.replace(cfg.ir, rectify_offsets_px=None))
    frame = Emulator(wall_scene(2.0), cfg).frame(seed=3)
    fx = frame.intrinsics.fx_px
    sl = _wall_interior(frame, 2.0)
    assert (frame.ir_left[sl] == 1023).mean() > 0.1
    out = {}
    for census_bit in ("brighter", "darker"):
        res = match(frame.ir_left, frame.ir_right, cost_rounding="up", census_bit=census_bit)
        ok = res.reject_reason[sl] == RejectReason.ACCEPTED
        out[census_bit] = (ok.mean(), (res.reject_reason[sl] == RejectReason.SCORE_MIN).mean(),
                           (np.abs(res.disparity_px[sl][ok] - fx * 0.05 / 2.0) > 1).mean())
    (fill_b, zero_b, _), (fill_d, zero_d, bad_d) = out["brighter"], out["darker"]
    assert zero_b > 0.03 and zero_d < 0.3 * zero_b
    assert fill_d > 0.97 and fill_d > fill_b + 0.05
    assert bad_d < 0.002
    assert cfg.census_bit == "darker"  # what revision 3 matches with
    with pytest.raises(ConfigError, match="census_bit must be one of"):
        EmulatorConfig(census_bit="equal")


def test_rectification_resample_removes_the_integer_disparity_alias():
    """The dark wall at an integer disparity (3 px at 212x120): digitised on the rectified grid, the two views
    are pixel-aligned copies, their saturated dots score exactly 0 and SCORE_MIN rejects them (measured fill
    0.806, SCORE_MIN 0.194). Digitised on offset raw grids and resampled, as the D4's rectification does: fill
    0.989, SCORE_MIN 0.001. Half-way between integers (3.5 px) the resampling changes little (0.975 / 0.965)."""
    from glaresim.render.builtin_scenes import wall_scene
    from glaresim.render.emulator import RECTIFY_OFFSETS_PX, Emulator, EmulatorConfig, with_resolution
    from glaresim.stereo.matcher import RejectReason

    rect = with_resolution(EmulatorConfig(render_rgb=False), 212, 120)
    assert rect.ir.rectify_offsets_px == RECTIFY_OFFSETS_PX
    plain = dataclasses.replace(rect, ir=dataclasses.replace(rect.ir, rectify_offsets_px=None))
    fx = Emulator(wall_scene(2.0), rect).intrinsics.fx_px
    out = {}
    for disparity in (3.0, 3.5):
        for name, cfg in (("plain", plain), ("rect", rect)):
            distance_m = fx * 0.05 / disparity
            frame = Emulator(wall_scene(distance_m), cfg).frame(seed=3)
            r = frame.extras["reject_reason"][_wall_interior(frame, distance_m)]
            out[disparity, name] = ((r == RejectReason.ACCEPTED).mean(), (r == RejectReason.SCORE_MIN).mean())
    assert out[3.0, "plain"][1] > 0.1 and out[3.0, "plain"][0] < 0.9
    assert out[3.0, "rect"][1] < 0.02 and out[3.0, "rect"][0] > 0.97
    assert out[3.5, "rect"][0] > out[3.5, "plain"][0] - 0.03 and out[3.5, "rect"][0] > 0.94


def _loop_direct(tracer, si, weight):
    """The lamp pass's light as one kernel per (emitter, sample point): the Python loop that
    ``_LampTracer._emitter_sum``'s symbolic loop replaces, kept here as its reference."""
    from glaresim.render.projector_pass import _channel0

    dr, mi = tracer.dr, tracer.mi
    valid = si.is_valid()
    total = mi.Float(0.0)
    emitter = si.emitter(tracer.scene)
    is_emitter = valid & (emitter != None)  # noqa: E711 - drjit's per-lane null-pointer test
    total += dr.select(is_emitter, _channel0(emitter.eval(si, is_emitter)), 0.0)
    ctx, bsdf = mi.BSDFContext(), si.bsdf()
    if tracer.ambient > 0:
        total += tracer.ambient * _channel0(bsdf.eval_diffuse_reflectance(si, valid))
    dr.eval(total)
    for em in tracer.emitters:
        for u, v in tracer.points:
            ds, value = em.sample_direction(si, mi.Point2f(dr.opaque(mi.Float, u), dr.opaque(mi.Float, v)), valid)
            value = _channel0(value)
            active = valid & (ds.pdf > 0) & (value > 0)
            f = _channel0(bsdf.eval(ctx, si, si.to_local(ds.d), active))
            active &= f > 0
            vis = tracer._visible(si, ds, active)
            total += dr.select(active, f * value * vis, 0.0) * (1.0 / len(tracer.points))
            dr.eval(total)
    out = dr.select(valid, weight * total, 0.0)
    dr.eval(out)
    return out


def test_emitter_samples_in_one_kernel_give_the_python_loops_bits(mi):
    """corridor_L2 (seven lamps, a sky panel, the sun; glass, a polished floor) at 48x32, with a uniform
    environment: the pass that loops over the (emitter, sample) pairs inside one kernel gives the image of
    one kernel per pair bit for bit."""
    from glaresim.jobs import emulator_config
    from glaresim.render.emulator import Emulator
    from glaresim.render.lamp_pass import LampPassConfig, _LampTracer
    from glaresim.render.projector_pass import trace_camera
    from glaresim.scene import build, load_spec

    scene = build(load_spec("corridor_L2"), 3)
    em = Emulator(scene, emulator_config(48, 32, 1))
    T = np.asarray(scene.trajectory[0], dtype=np.float64)
    mono = em._mono_at(T).scene
    config = LampPassConfig()

    def render(tracer):
        return trace_camera(tracer, em.intrinsics, T, config.subpixel, config.rays)

    loop = _LampTracer(mono, config, 0.2)
    loop.direct = lambda si, weight: _loop_direct(loop, si, weight)
    reference = render(loop)
    assert len(loop.emitters) == 9 and (reference > 0).mean() > 0.9
    np.testing.assert_array_equal(render(_LampTracer(mono, config, 0.2)), reference)


def test_split_shadow_rays_give_the_one_kernel_bits(mi, monkeypatch):
    """corridor_L2 at 48x32 (glass, occluders, a polished floor): the pass that traces any-hit shadow rays
    first and the closest hit only where they are occluded (``_emitter_sum_split``, large batches) gives
    the one-kernel sum's image bit for bit, as does the glass test by shape pointer (``_is_null``) against
    the BSDF flags' per-lane call."""
    import glaresim.render.lamp_pass as lamp_pass
    from glaresim.jobs import emulator_config
    from glaresim.render.emulator import Emulator
    from glaresim.render.lamp_pass import LampPassConfig, _LampTracer
    from glaresim.render.projector_pass import trace_camera
    from glaresim.scene import build, load_spec

    scene = build(load_spec("corridor_L2"), 3)
    em = Emulator(scene, emulator_config(48, 32, 1))
    T = np.asarray(scene.trajectory[0], dtype=np.float64)
    mono = em._mono_at(T).scene
    config = LampPassConfig()

    def render(split: bool, by_flags: bool = False):
        monkeypatch.setattr(lamp_pass, "_SPLIT_MIN_LANES", 0 if split else 10**12)
        tracer = _LampTracer(mono, config, 0.2)
        assert tracer.null_shapes is not None and len(tracer.null_shapes) == 1
        if by_flags:
            tracer.null_shapes = None
        return trace_camera(tracer, em.intrinsics, T, config.subpixel, config.rays)

    reference = render(split=False, by_flags=True)
    assert (reference > 0).mean() > 0.9
    np.testing.assert_array_equal(render(split=False), reference)
    np.testing.assert_array_equal(render(split=True), reference)
    np.testing.assert_array_equal(render(split=True, by_flags=True), reference)


def test_opaque_and_glass_occluders_give_the_whole_scene_image(mi, monkeypatch):
    """corridor_L2 at 48x32 (a glass partition, boxes, a polished floor): shadow rays tested against the
    opaque shapes first and the glass alone after (``split_occluders``) give the image of shadow rays through
    the whole scene (at 848x480: at most 5 pixels of a view differ, at shape edges where the two
    acceleration structures disagree on a grazing ray); the shapes keep their ids."""
    import glaresim.render.lamp_pass as lamp_pass
    from glaresim.jobs import emulator_config
    from glaresim.render.emulator import Emulator
    from glaresim.render.lamp_pass import LampPassConfig, lamp_radiance, split_occluders
    from glaresim.scene import build, load_spec

    scene = build(load_spec("corridor_L2"), 3)
    em = Emulator(scene, emulator_config(48, 32, 1))
    T = np.asarray(scene.trajectory[0], dtype=np.float64)
    mono = em._mono_at(T).scene
    ids = [sh.id() for sh in mono.shapes()]
    occluders = split_occluders(mono)
    assert [sh.id() for sh in mono.shapes()] == ids
    assert occluders is not None and occluders.glass is not None
    assert len(occluders.opaque.shapes()) + len(occluders.glass.shapes()) == len(ids)
    monkeypatch.setattr(lamp_pass, "_SPLIT_MIN_LANES", 0)
    whole = lamp_radiance(mono, em.intrinsics, T, LampPassConfig(), 0.2)
    split = lamp_radiance(mono, em.intrinsics, T, LampPassConfig(), 0.2, occluders)
    assert (whole > 0).mean() > 0.9
    assert (split != whole).mean() <= 0.002
    np.testing.assert_allclose(split, whole, rtol=0.05)


def _corridor_lights(spec: str):
    """(emulator, first pose, a factory of fresh (lamp, projector) tracers at that pose, LampPassConfig()) of
    ``spec``'s scene (seed 3) at 64x40, the IR scene placed at the pose."""
    from glaresim.jobs import emulator_config
    from glaresim.render.emulator import Emulator
    from glaresim.render.lamp_pass import LampPassConfig, lamp_tracer
    from glaresim.render.mitsuba_scene import translate
    from glaresim.render.projector_pass import projector_tracer
    from glaresim.scene import build, load_spec

    scene = build(load_spec(spec), 3)
    em = Emulator(scene, emulator_config(64, 40, 1))
    T = np.asarray(scene.trajectory[0], dtype=np.float64)
    mono = em._mono_at(T).scene
    pattern, hfov = em._pattern()
    T_proj = T @ translate(em.config.sensor.projector_offset_m)
    config = LampPassConfig()

    def tracers():
        return (lamp_tracer(mono, config, 0.2),
                projector_tracer(mono, T_proj, pattern, hfov, em.config.projector.power))

    return em, T, tracers, config


def test_lights_sharing_camera_rays_give_each_pass_bits(mi):
    """corridor_L1 at 64x40: the lamp and projector passes traced together (``trace_lights``, one set of
    camera rays and continuations) give the images of their own traces bit for bit."""
    from glaresim.render.projector_pass import trace_camera, trace_lights

    em, T, tracers, config = _corridor_lights("corridor_L1")
    lamps, dots = trace_lights(tracers(), em.intrinsics, T, 1, config.rays)
    assert (lamps > 0).mean() > 0.9 and (dots > 0).mean() > 0.1
    np.testing.assert_array_equal(lamps, trace_camera(tracers()[0], em.intrinsics, T, 1, config.rays))
    np.testing.assert_array_equal(dots, trace_camera(tracers()[1], em.intrinsics, T, 1, config.rays))


@pytest.mark.parametrize("lobe_key", ["world", "pixel"])
def test_views_traced_in_one_batch_give_each_view_bits(mi, lobe_key):
    """corridor_L2 at 64x40 (a glossy floor: hashed lobe samples on every continuation): the stereo pair and a
    pose 1 m on traced in one batch (``trace_views``) give each view's own ``trace_lights`` images bit for
    bit, the continuations included, whether the lobe samples hash the hit's cell or the pixel (the view's,
    not the batch's)."""
    from dataclasses import replace

    from glaresim.render.mitsuba_scene import translate
    from glaresim.render.projector_pass import trace_lights, trace_views

    em, T, make_tracers, config = _corridor_lights("corridor_L2")
    rays = replace(config.rays, lobe_key=lobe_key)
    tracers = make_tracers()
    poses = [T, T @ translate((em.config.sensor.baseline_m, 0.0, 0.0)), T @ translate((0.0, 0.0, 1.0))]

    batch = trace_views(tracers, em.intrinsics, poses, 1, rays)
    assert len(batch) == 3
    for pose, images in zip(poses, batch, strict=True):
        for own, batched in zip(trace_lights(tracers, em.intrinsics, pose, 1, rays), images, strict=True):
            np.testing.assert_array_equal(batched, own)
    direct_only = trace_lights(tracers, em.intrinsics, poses[1], 1, replace(rays, max_bounces=0))
    assert (direct_only[0] != batch[1][0]).mean() > 0.05  # the floor's continuations are in the images


def test_world_lobe_cells_follow_the_point_not_the_view():
    """The 'world' lobe key: points of one cell share a key, whichever view's ray found them; a floor at
    z = 0 hit a little above or below by rounding stays in one cell (the grid's phase); neighbouring cells
    get different keys."""
    from glaresim.render.projector_pass import _world_cells

    rng = np.random.default_rng(0)
    centres = (rng.integers(-500, 500, (400, 3)) + 0.5 - 0.37) * 0.01  # cell centres of a 1 cm grid
    centres[:, 2] = 0.0  # on the floor plane
    jitter = rng.uniform(-0.004, 0.004, centres.shape)
    jitter[:, 2] = rng.choice([-1e-7, 1e-7], len(centres))
    a, b = _world_cells(centres, 0.01), _world_cells(centres + jitter, 0.01)
    np.testing.assert_array_equal(a, b)
    neighbours = _world_cells(centres + np.array([0.01, 0.0, 0.0]), 0.01)
    assert (neighbours != a).mean() > 0.99
    assert len(np.unique(a)) > 0.99 * len(np.unique(centres, axis=0))


def test_glossy_continuations_hash_the_hit_cell_by_default(mi, monkeypatch):
    """With the default 'world' key the lobe samples' rotations come from the hits' cells (both views sample
    one microsurface); with 'pixel' (revision 4) the cells are never asked for."""
    from dataclasses import replace

    from glaresim.render import projector_pass
    from glaresim.render.projector_pass import ProjectorPassConfig, trace_views

    assert (ProjectorPassConfig().lobe_key, ProjectorPassConfig().glossy_samples) == ("world", 2)
    calls = []
    real = projector_pass._world_cells

    def spy(p, cell_m):
        calls.append((len(p), cell_m))
        return real(p, cell_m)

    monkeypatch.setattr(projector_pass, "_world_cells", spy)
    em, T, make_tracers, config = _corridor_lights("corridor_L2")
    trace_views(make_tracers(), em.intrinsics, [T], 1, config.rays)
    assert calls and calls[0][1] == 0.01 and sum(n for n, _ in calls) > 0.2 * 64 * 40
    calls.clear()
    trace_views(make_tracers(), em.intrinsics, [T], 1, replace(config.rays, lobe_key="pixel"))
    assert calls == []
