"""The deterministic projector pass against Mitsuba's own ``projector`` emitter (path traced at high spp)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from glaresim.config import SensorConfig
from glaresim.render.emulator import Emulator, EmulatorConfig, ProjectorConfig
from glaresim.render.mitsuba_scene import translate
from glaresim.render.projector_pass import ProjectorPassConfig, projector_radiance, subpixel_side


def _pair(scene: str, spp: int, max_depth: int = 5, bounces: int = 3, width: int = 160, height: int = 96):
    """(Mitsuba path-traced radiance, analytic radiance) of the left view at the scene's first pose."""
    # the scene's other light path traced too: the lamp pass needs the analytic projector
    cfg = EmulatorConfig(sensor=replace(SensorConfig(), width=width, height=height), spp=spp, render_rgb=False,
                         max_depth=max_depth, projector=ProjectorConfig(mode="path"), ambient_mode="path")
    em = Emulator(scene, cfg)
    _, loaded = em._load("mono")
    T = em.default_pose()
    T_proj = T @ translate(cfg.sensor.projector_offset_m)
    em._place(loaded, {"d435_left": T, "d435_right": T @ translate((cfg.sensor.baseline_m, 0, 0)),
                       "d435_projector": T_proj})
    reference = em._render(loaded, 0, spp, 7)[..., 0]
    loaded.params["d435_projector.scale"] = 0.0  # the same scene, projector off: the pass adds the dots
    loaded.params.update()
    pattern, hfov = em._pattern()
    analytic = projector_radiance(loaded.scene, em.intrinsics, T, T_proj, pattern, hfov, cfg.projector.power,
                                  ProjectorPassConfig(subpixel=4, max_bounces=bounces))
    return reference, analytic


def test_matte_wall_matches_mitsuba_projector_emitter():
    reference, analytic = _pair("builtin:wall", 512)
    assert analytic.mean() == pytest.approx(reference.mean(), rel=0.01)
    # the same dots at the same places: only the reference's Monte Carlo noise differs
    assert np.corrcoef(reference.ravel(), analytic.ravel())[0, 1] > 0.99


def test_glass_pane_transmission_matches_mitsuba():
    reference, analytic = _pair("builtin:glass_pane", 512)
    h, w = reference.shape
    centre = (slice(h // 2 - 12, h // 2 + 12), slice(w // 2 - 16, w // 2 + 16))  # the wall seen through the pane
    assert analytic[centre].mean() == pytest.approx(reference[centre].mean(), rel=0.02)
    assert np.corrcoef(reference.ravel(), analytic.ravel())[0, 1] > 0.99


def test_mirror_floor_direct_and_reflected_light():
    # direct light only (Mitsuba max_depth 2 = camera -> surface -> projector): rough plastic highlights too
    reference, analytic = _pair("builtin:mirror_floor", 512, max_depth=2, bounces=0)
    assert analytic.mean() == pytest.approx(reference.mean(), rel=0.01)
    # one reflection: the floor pixels show the wall's dots mirrored; their light matches the path tracer's
    reference, analytic = _pair("builtin:mirror_floor", 512, max_depth=3, bounces=1)
    floor = slice(reference.shape[0] // 2, None)
    assert analytic[floor].mean() == pytest.approx(reference[floor].mean(), rel=0.03)


def test_deterministic_and_shifted_by_the_disparity():
    cfg = EmulatorConfig(sensor=replace(SensorConfig(), width=212, height=120), render_rgb=False)
    em = Emulator("builtin:wall", cfg)
    _, loaded = em._load("mono")
    T = em.default_pose()
    T_proj = T @ translate(cfg.sensor.projector_offset_m)
    pattern, hfov = em._pattern()
    left = projector_radiance(loaded.scene, em.intrinsics, T, T_proj, pattern, hfov, 1.0)
    again = projector_radiance(loaded.scene, em.intrinsics, T, T_proj, pattern, hfov, 1.0)
    right = projector_radiance(loaded.scene, em.intrinsics, T @ translate((cfg.sensor.baseline_m, 0, 0)), T_proj,
                               pattern, hfov, 1.0)
    assert np.array_equal(left, again)
    # the wall at 2 m: the right view is the left one shifted left by fx B / Z
    expected = em.intrinsics.fx_px * cfg.sensor.baseline_m / 2.0
    band = slice(20, 100)
    shifts = np.arange(0, 12)
    errs = [np.abs(left[band, 30 + s:180 + s] - right[band, 30:180]).mean() for s in shifts]
    assert shifts[int(np.argmin(errs))] == round(expected)


def test_subpixel_side():
    assert subpixel_side(0.90) == 1  # 848x480: 0.12 deg dots, fx 430 px
    assert subpixel_side(0.45) == 2  # 424x240
    assert subpixel_side(0.225) == 4  # 212x120
    assert subpixel_side(0.05) == 4 and subpixel_side(0.0) == 1


@pytest.mark.parametrize("mode", ["analytic", "path"])
def test_both_projector_modes_measure_the_wall(mode: str):
    cfg = EmulatorConfig(sensor=replace(SensorConfig(), width=212, height=120), spp=16, render_rgb=False,
                         projector=ProjectorConfig(mode=mode), ambient_mode="path")
    frame = Emulator("builtin:wall", cfg).frame(seed=3)
    h, w = frame.depth_m.shape
    centre = frame.depth_m[h // 10 : -h // 10, w // 5 : -w // 10]  # right of the left invalid band
    valid = centre > 0
    assert valid.mean() > 0.9
    assert np.median(centre[valid]) == pytest.approx(2.0, rel=0.02)


def test_unknown_projector_mode_is_an_error():
    from glaresim.errors import ConfigError

    with pytest.raises(ConfigError, match="'analytic' or 'path'"):
        ProjectorConfig(mode="raytraced")
