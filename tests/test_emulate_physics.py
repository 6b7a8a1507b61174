"""Known-ground-truth tests of the D435 emulator: holes and spikes must come out of rendering + matching.

Every expected number is computed here from the scene geometry (wall distances, floor height, the D435's
fx and baseline). Renders are shared per module; the matcher is glaresim.stereo.match.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from glaresim.config import SensorConfig
from glaresim.render.builtin_scenes import glass_pane_scene, mirror_floor_scene, wall_scene
from glaresim.render.emulator import Emulator, EmulatorConfig, ProjectorConfig

pytestmark = pytest.mark.slow

SMALL = SensorConfig(width=424, height=240)


def _config(sensor: SensorConfig = SMALL, **kw) -> EmulatorConfig:
    return EmulatorConfig(sensor=sensor, render_rgb=False, **kw)


def _central(a: np.ndarray) -> np.ndarray:
    h, w = a.shape[:2]
    return a[h // 10: h - h // 10, w // 10: w - w // 10]


@pytest.fixture(scope="module")
def walls():
    """Matte fronto-parallel walls at 1 m and 2 m, projector on (424x240)."""
    return {d: Emulator(wall_scene(d), _config()).frame(seed=3) for d in (1.0, 2.0)}


def test_wall_exact_depth_is_the_distance(walls):
    for distance, frame in walls.items():
        np.testing.assert_allclose(frame.depth_gt_m, distance, rtol=1e-5)


def test_wall_holes_central(walls):
    for distance, frame in walls.items():
        hole_rate = float(_central(frame.labels.hole).mean())
        assert hole_rate <= 0.02, f"wall at {distance} m: {hole_rate:.3%} holes in the central 80 %"


def test_wall_rms_error_within_intel_spec_and_grows_with_range(walls):
    err = {}
    for distance, frame in walls.items():
        d, gt = _central(frame.depth_m), _central(frame.depth_gt_m)
        e = (d - gt)[d > 0]
        err[distance] = (float(np.sqrt(np.mean(e**2))), float(np.median(np.abs(e))))
    rms_2m = err[2.0][0]
    assert rms_2m <= 0.02 * 2.0, f"RMS error at 2 m is {rms_2m:.4f} m (> 2 % of 2 m)"
    # Depth noise grows with range (dz = z^2 / (fx B) dd): the typical error at 2 m exceeds the one at 1 m.
    assert err[2.0][1] > err[1.0][1], f"median |error| 1 m {err[1.0][1]:.4f} m, 2 m {err[2.0][1]:.4f} m"


def test_wall_left_invalid_band_is_the_true_disparity(walls):
    """The first valid column is fx B / Z (the left image's columns whose match lies left of the right image),
    or where the dots begin if later: the wall is lit only by the dots, and the projector's field (86 deg) is
    narrower than the camera's (89 deg) on the far side of its 29 mm offset, so the leftmost columns are black
    and cannot match (2 m, 424x240: ~13 columns, against fx B / Z = 5.4)."""
    for distance, frame in walls.items():
        fx = frame.intrinsics.fx_px
        band_px = fx * 0.050 / distance
        h = frame.shape[0]
        rows = slice(h // 4, 3 * h // 4)
        ir_cols = frame.ir_left[rows].astype(np.float64).mean(axis=0)
        lit_px = int(np.argmax(ir_cols > 0.2 * np.median(ir_cols)))  # the first column the dots light
        valid_cols = (frame.depth_m[rows] > 0).mean(axis=0)
        first = int(np.argmax(valid_cols > 0.5))  # first column valid on most rows
        limit = max(band_px, lit_px) + 6
        assert band_px - 2 <= first <= limit, (f"{distance} m: band {first} px, fx*B/Z = {band_px:.1f} px, "
                                               f"first lit column {lit_px}")
        assert first < 0.5 * 126, "the band must not be the whole disparity window"


def test_wall_closer_than_min_z_is_holes():
    # every match is false here (the true disparity, 1.43x the window, lies beyond it); what rejects them is
    # mostly the second-peak test (glaresim.stereo.matcher docstring: ASIC_SCORE_UNIT). At 848x480 / 0.12 m,
    # with ~4x fewer dots per census window, 14 % of the pixels still pass: not tested there.
    sensor = SMALL
    fx = sensor.fx_px
    min_z_m = fx * sensor.baseline_m / 126  # largest disparity of the 126-px window
    frame = Emulator(wall_scene(0.7 * min_z_m), _config()).frame(seed=1)
    hole_rate = float(frame.labels.hole.mean())
    assert hole_rate >= 0.95, f"wall at {0.7 * min_z_m:.3f} m (MinZ {min_z_m:.3f} m): only {hole_rate:.1%} holes"


def test_wall_without_projector_is_holes():
    config = _config(projector=ProjectorConfig(enabled=False), ambient_ir_radiance=0.0)
    frame = Emulator(wall_scene(2.0), config).frame(seed=2)
    hole_rate = float(frame.labels.hole.mean())
    assert hole_rate >= 0.80, f"projector off: only {hole_rate:.1%} holes"


# -- near-mirror floor --------------------------------------------------------------------------------------
def _mirror_config() -> EmulatorConfig:
    """The ``mirror`` fixture's emulator: 848x480, IR kept at 10 bits for re-matching."""
    return _config(SensorConfig(), ir_output_bits=10)


@pytest.fixture(scope="module")
def mirror():
    """Polished floor (roughness 0.01; at 0.02 only ~46 % of the spikes land within 5 % of the mirror
    image), matte wall 2.5 m ahead, camera 0.35 m high pitched 10 deg down, 848x480 (the virtual depth
    needs the full disparity resolution); IR kept at 10 bits for re-matching."""
    scene = mirror_floor_scene(wall_x_m=2.5, roughness=0.01, pitch_down_deg=10.0, camera_height_m=0.35)
    return scene, Emulator(scene, _mirror_config()).frame(seed=5)


def _virtual_depth_m(frame, wall_x_m: float) -> np.ndarray:
    """z-depth of the wall's mirror image through the floor z = 0, per pixel (0 where no such image)."""
    T = frame.T_world_from_camera
    rays = frame.intrinsics.ray_directions().reshape(-1, 3).astype(np.float64)  # z = 1 (z-depth units)
    d_world = rays @ T[:3, :3].T
    cam = T[:3, 3]
    # Reflection in z = 0 keeps the x travel: the unfolded ray reaches x = wall_x_m at the same parameter.
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = -cam[2] / d_world[:, 2]
        t_wall = (wall_x_m - cam[0]) / d_world[:, 0]
    z_mirror = cam[2] + t_wall * d_world[:, 2]  # height of the unfolded point: below the floor
    ok = (t_floor > 0) & (t_wall > t_floor) & (z_mirror < 0) & (-z_mirror < 4.0)
    return np.where(ok, t_wall, 0.0).reshape(frame.shape)  # ray z-component is 1: t is z-depth


def test_mirror_floor_holes_and_spikes(mirror):
    scene, frame = mirror
    ids = frame.meta["shape_ids"]
    floor = frame.extras["material_id"] == 3
    assert floor.mean() > 0.2, "the floor must cover part of the view"
    assert "floor" in ids
    bad = frame.labels.hole[floor] | frame.labels.spike[floor]
    assert bad.mean() >= 0.30, f"floor pixels: holes + spikes {bad.mean():.1%}"

    virtual = _virtual_depth_m(frame, scene.geometry["wall_x_m"])
    spikes = frame.labels.spike & floor
    assert spikes.sum() > 100
    at_virtual = spikes & (virtual > 0) & (np.abs(frame.depth_m - virtual) <= 0.05 * virtual)
    share = at_virtual.sum() / spikes.sum()
    assert share >= 0.5, f"only {share:.1%} of {spikes.sum()} floor spikes read the wall's mirror image"


def test_high_accuracy_preset_is_stricter_on_the_mirror_floor(mirror):
    from glaresim.labels import compute_labels
    from glaresim.stereo import PRESETS, disparity_to_depth_m, match

    _, frame = mirror
    s = SensorConfig()
    emulator = _mirror_config()  # match as the fixture's emulator did: its cost rounding and census bits
    counts = {}
    for name in ("default", "high_accuracy"):
        result = match(frame.ir_left, frame.ir_right, PRESETS[name], num_disparities=126,
                       cost_rounding=emulator.cost_rounding, census_bit=emulator.census_bit)
        depth = disparity_to_depth_m(result.disparity_px, frame.intrinsics.fx_px, s.baseline_m, s.depth_min_m,
                                     s.depth_max_m)
        labels = compute_labels(depth, frame.depth_gt_m)
        counts[name] = (int((~labels.hole).sum()), int(labels.spike.sum()))
    # the emulator's own match (10-bit IR) is the Default preset's
    assert counts["default"][0] == int((frame.depth_m > 0).sum())
    assert counts["high_accuracy"][0] < counts["default"][0], counts
    assert counts["high_accuracy"][1] < counts["default"][1], counts


# -- thin glass pane ----------------------------------------------------------------------------------------
def test_glass_pane_reads_the_wall_behind():
    scene = glass_pane_scene(pane_x_m=1.0, wall_x_m=1.5)
    frame = Emulator(scene, _config()).frame(seed=4)
    pane = frame.extras["material_id"] == 4
    assert pane.sum() > 500
    np.testing.assert_allclose(frame.depth_gt_m[pane], 1.0, rtol=1e-4)  # D* is the pane (first surface)
    valid = pane & (frame.depth_m > 0)
    assert valid.sum() > 0.3 * pane.sum(), "the wall's dots show through the pane: most pane pixels get depth"
    d = frame.depth_m[valid]
    reads_wall = np.abs(d - 1.5) < np.abs(d - 1.0)
    assert reads_wall.mean() >= 0.9, f"only {reads_wall.mean():.1%} of valid pane pixels read the wall"


def test_min_z_formula_matches_design():
    # MinZ at 848x480 ~ fx * B / 126 ~ 0.17 m (DESIGN): the geometry the MinZ test relies on.
    s = SensorConfig()
    assert math.isclose(s.fx_px * s.baseline_m / 126, 0.17, rel_tol=0.03)
    assert dataclasses.replace(s, width=424, height=240).fx_px == pytest.approx(s.fx_px / 2)


# -- solid, curved glass (ClearGrasp-like) ------------------------------------------------------------------
def test_glass_objects_lose_depth_like_the_real_cleargrasp_glass():
    # ClearGrasp's real D435 frames (../shared/data/real/cleargrasp-d435) have 29-77 % holes inside their
    # glass masks (54 % pooled): refracting curved glass shows the dots and the table displaced, so the
    # pair does not match there. A thin pane at normal incidence, by contrast, passes the wall's dots.
    from glaresim.render.builtin_scenes import glass_objects_scene

    frame = Emulator(glass_objects_scene(), _config()).frame(seed=4)
    glass = frame.extras["material_id"] == 4
    assert glass.sum() > 1000, "the glass objects must cover part of the view"
    hole_rate = float(frame.labels.hole[glass].mean())
    assert 0.29 <= hole_rate <= 0.77, f"glass objects: {hole_rate:.1%} holes (real ClearGrasp frames 29-77 %)"
    pane = Emulator(glass_pane_scene(pane_x_m=1.0, wall_x_m=1.5), _config()).frame(seed=4)
    pane_holes = float(pane.labels.hole[pane.extras["material_id"] == 4].mean())
    assert hole_rate >= pane_holes + 0.2, f"objects {hole_rate:.1%} vs thin pane {pane_holes:.1%}"
