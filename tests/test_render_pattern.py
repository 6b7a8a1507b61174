"""The projector pattern (generated, loaded, measured), its projection geometry, and the IR imager model."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from glaresim.errors import ConfigError
from glaresim.render.ir_sensor import IRSensorConfig, blur, digitize, digitize_rectified, exposure_e_per_radiance
from glaresim.render.pattern import (
    REFERENCE_MATCHED,
    PatternConfig,
    generate_pattern,
    load_pattern,
    pattern_statistics,
    solid_angle_sr,
)

REFERENCE = Path(__file__).resolve().parents[2] / "shared" / "data" / "d435-pattern" / "d435_pattern_1070.png"


def test_generated_pattern_count_field_and_spacing():
    cfg = PatternConfig()
    image = generate_pattern(cfg)
    stats = pattern_statistics(image, cfg.fov_deg[0], threshold=0.3)
    assert image.dtype == np.float32 and 0.0 <= image.min() and image.max() <= 1.0
    # aspect of the pinhole field 86 x 57 deg
    assert image.shape[1] / image.shape[0] == pytest.approx(math.tan(math.radians(43)) / math.tan(math.radians(28.5)),
                                                            rel=0.01)
    assert abs(stats.dots - cfg.dots) <= 0.01 * cfg.dots  # every dot separate (Poisson-disc spacing)
    assert stats.solid_angle_sr == pytest.approx(solid_angle_sr(86.0, 57.0), rel=0.01)
    assert np.array_equal(image, generate_pattern(cfg))  # fixed seed, same bytes
    assert not np.array_equal(image, generate_pattern(PatternConfig(seed=1)))


def test_solid_angle_of_a_hemisphere_and_small_field():
    assert solid_angle_sr(179.999, 179.999) == pytest.approx(2 * math.pi, rel=1e-3)
    a = math.radians(2.0)
    assert solid_angle_sr(2.0, 2.0) == pytest.approx(a * a, rel=1e-3)


def test_pattern_statistics_against_the_public_reference():
    if not REFERENCE.is_file():
        pytest.skip(f"reference pattern not found at {REFERENCE} (../shared/data is not laid out here)")
    ref = pattern_statistics(load_pattern(REFERENCE), 102.0)
    assert 6200 <= ref.dots <= 6400  # README: 6,292 dots at threshold 100
    ours = pattern_statistics(generate_pattern(), 86.0)
    # same kind of pattern: density and nearest-neighbour spacing within a factor 2 / 1.5 of SAPIEN's
    assert 0.5 <= ours.dots_per_sr / ref.dots_per_sr <= 2.0
    assert 1 / 1.5 <= ours.nn_spacing_deg / ref.nn_spacing_deg <= 1.5
    # our dots are sharper (they must survive a 9x9 census at 848x480: ~2-3 px across)
    assert ours.dot_radius_deg < ref.dot_radius_deg
    assert 0.5 * 89.2 / 848 <= ours.dot_radius_deg <= 2.0 * 89.2 / 848


def test_reference_matched_pattern_is_within_ten_percent_of_the_reference():
    if not REFERENCE.is_file():
        pytest.skip(f"reference pattern not found at {REFERENCE} (../shared/data is not laid out here)")
    ref = pattern_statistics(load_pattern(REFERENCE), 102.0)
    ours = pattern_statistics(generate_pattern(REFERENCE_MATCHED), REFERENCE_MATCHED.hfov_deg)
    # issue 18's tolerance: density, dot size and spacing each within 10 % of the reference's
    for name in ("dots_per_sr", "dot_radius_deg", "nn_spacing_deg"):
        ratio = getattr(ours, name) / getattr(ref, name)
        assert abs(ratio - 1.0) <= 0.10, f"{name}: ours {getattr(ours, name):.4g}, reference {getattr(ref, name):.4g}"


def test_load_pattern_rgba_and_errors(tmp_path):
    import cv2

    rgba = np.zeros((20, 30, 4), np.uint8)
    rgba[..., 3] = 255
    rgba[5, 7, :3] = 200
    path = tmp_path / "p.png"
    cv2.imwrite(str(path), rgba)
    image = load_pattern(path)
    assert image.shape == (20, 30) and image[5, 7] == pytest.approx(200 / 255, abs=1e-6) and image[0, 0] == 0
    bad = tmp_path / "bad.png"
    data = bytearray(path.read_bytes())
    data[:8] = b"notapng!"
    bad.write_bytes(bytes(data))
    with pytest.raises(ConfigError, match=r"bad\.png: key 'pattern\.path': cannot decode"):
        load_pattern(bad)
    with pytest.raises(ConfigError, match="does not exist"):
        load_pattern(tmp_path / "missing.png")
    with pytest.raises(ConfigError, match="dots must be positive"):
        PatternConfig(dots=0)


def test_projector_throws_a_pattern_pixel_where_pinhole_geometry_says():
    """One dot in a user pattern lands on the wall at the pixel the pinhole model predicts (incl. parallax)."""
    import cv2

    from glaresim.config import SensorConfig
    from glaresim.render.builtin_scenes import wall_scene
    from glaresim.render.emulator import Emulator, EmulatorConfig, ProjectorConfig

    pattern = np.zeros((100, 200), np.uint8)
    pattern[18:23, 148:153] = 255  # centre (150, 20)
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        file = Path(tmp) / "one_dot.png"
        cv2.imwrite(str(file), pattern)
        sensor = SensorConfig(width=320, height=180)
        cfg = EmulatorConfig(sensor=sensor, render_rgb=False, ir=IRSensorConfig(psf_sigma_deg=0.0),
                             projector=ProjectorConfig(pattern=PatternConfig(path=str(file), path_hfov_deg=60.0)))
        frame = Emulator(wall_scene(2.0), cfg).frame(seed=0)
    ys, xs = np.nonzero(frame.ir_left > frame.ir_left.max() * 0.5)
    f_p = 100 / math.tan(math.radians(30.0))
    tx, ty = (150 - 99.5) / f_p, (20 - 49.5) / f_p  # pattern pixel centre -> tangent of the ray
    x_wall, y_wall = 0.029 + 2.0 * tx, 2.0 * ty  # projector 29 mm right of the left camera
    fx = sensor.fx_px
    assert xs.mean() == pytest.approx(fx * x_wall / 2.0 + (sensor.width - 1) / 2, abs=0.7)
    assert ys.mean() == pytest.approx(fx * y_wall / 2.0 + (sensor.height - 1) / 2, abs=0.7)


# -- IR imager ------------------------------------------------------------------------------------------------
def test_digitize_shot_noise_saturation_and_seed():
    cfg = IRSensorConfig(bits=10, full_well_e=8000.0, read_noise_e=0.0)
    radiance = np.full((200, 200), 1.0)
    counts = digitize(radiance, 2000.0, np.random.default_rng(0), cfg).astype(np.float64)
    dn_per_e = 1023 / 8000.0
    assert counts.mean() == pytest.approx(2000 * dn_per_e, rel=0.01)
    # Poisson: variance of electrons = mean (quantisation adds 1/12 DN^2)
    assert counts.var() == pytest.approx(2000 * dn_per_e**2 + 1 / 12, rel=0.08)
    assert digitize(radiance, 1e6, np.random.default_rng(0), cfg).max() == 1023  # full well / ADC clip
    assert digitize(radiance, 1e6, np.random.default_rng(0), IRSensorConfig(bits=8)).dtype == np.uint8
    a = digitize(radiance, 500.0, np.random.default_rng(3), cfg)
    assert np.array_equal(a, digitize(radiance, 500.0, np.random.default_rng(3), cfg))


def test_digitize_rectified_keeps_the_geometry_and_mixes_raw_pixels():
    """A blurred dot digitised on a raw grid 0.4 / 0.3 px off and resampled back: same centroid (within 0.05 px),
    same mean, lower per-pixel noise (each rectified pixel mixes up to 4 raw ones), clipped plateaus no
    longer flat."""
    y, x = np.mgrid[0:64, 0:64].astype(np.float64)
    dot = np.exp(-((x - 31.3) ** 2 + (y - 30.6) ** 2) / (2 * 3.0**2))
    cfg = IRSensorConfig(bits=10, full_well_e=8000.0, read_noise_e=0.0)
    rng = np.random.default_rng(0)
    plain = digitize(dot, 4000.0, rng, cfg).astype(np.float64)
    rect = digitize_rectified(dot, 4000.0, np.random.default_rng(0), cfg, (0.4, 0.3)).astype(np.float64)
    assert digitize_rectified(dot, 4000.0, rng, cfg, (0.4, 0.3)).dtype == np.uint16

    def centroid(img):
        return (img * x).sum() / img.sum(), (img * y).sum() / img.sum()

    assert centroid(rect) == pytest.approx(centroid(plain), abs=0.05)
    assert rect.mean() == pytest.approx(plain.mean(), rel=0.01)
    flat = np.full((200, 200), 1.0)
    v_plain = digitize(flat, 2000.0, np.random.default_rng(1), cfg).astype(np.float64).var()
    v_rect = digitize_rectified(flat, 2000.0, np.random.default_rng(1), cfg, (0.4, 0.3)).astype(np.float64).var()
    assert 0.2 * v_plain < v_rect < 0.8 * v_plain
    hot = digitize_rectified(dot, 40000.0, np.random.default_rng(2), cfg, (0.4, 0.3))
    raw_hot = digitize(dot, 40000.0, np.random.default_rng(2), cfg)
    assert (hot == 1023).sum() < (raw_hot == 1023).sum()  # the plateau's rim is interpolated
    with pytest.raises(ConfigError, match="rectify_offsets_px must be 4 sub-pixel offsets"):
        IRSensorConfig(rectify_offsets_px=(0.3, 0.2, 1.5, 0.0))


def test_read_noise_on_a_dark_frame():
    cfg = IRSensorConfig(bits=10, read_noise_e=40.0, full_well_e=1023.0)  # 1 DN per electron
    counts = digitize(np.zeros((300, 300)), 1.0, np.random.default_rng(1), cfg).astype(np.float64)
    # clipped at 0: half the pixels read 0, the other half is a half-normal with RMS sigma
    pos = counts[counts > 0]
    assert 0.4 <= (counts > 0).mean() <= 0.6
    assert np.sqrt(np.mean(pos**2)) == pytest.approx(40.0, rel=0.05)


def test_auto_exposure_and_blur():
    cfg = IRSensorConfig(ae_metering="percentile", ae_percentile=100.0, ae_target=0.5, full_well_e=8000.0)
    radiance = np.zeros((10, 10))
    radiance[3, 3] = 2.0
    assert exposure_e_per_radiance(radiance, cfg) == pytest.approx(2000.0)
    assert exposure_e_per_radiance(np.zeros((4, 4)), cfg) == cfg.exposure_max_e
    assert exposure_e_per_radiance(radiance, IRSensorConfig(auto_exposure=False)) == IRSensorConfig().exposure_e
    b = blur(radiance, 1.0)
    assert b.sum() == pytest.approx(2.0, rel=1e-3) and b[3, 3] < 2.0


def test_mean_auto_exposure_settles_on_the_setpoint_with_clipping():
    cfg = IRSensorConfig(ae_metering="mean", ae_mean_setpoint=0.4, full_well_e=8000.0)
    flat = np.full((8, 8), 0.5)
    assert exposure_e_per_radiance(flat, cfg) == pytest.approx(0.4 * 8000.0 / 0.5)  # mean 0.5 -> 3200 e
    # A lamp covering 1/8 of the view at 1000x the room: a percentile meter would expose for the lamp;
    # the mean meter exposes the room so that (7/8 room + 1/8 clipped lamp) averages to the setpoint.
    scene = np.full((8, 8), 0.5)
    scene[0] = 500.0
    e = exposure_e_per_radiance(scene, cfg)
    clipped_mean_e = np.minimum(scene * e, 8000.0).mean()
    assert clipped_mean_e == pytest.approx(0.4 * 8000.0, rel=0.02)
    assert 0.5 * e == pytest.approx((0.4 - 1 / 8) * 8000.0 / (7 / 8), rel=0.03)  # the room's electrons
    pct = IRSensorConfig(ae_metering="percentile", ae_percentile=99.5, ae_target=0.6)
    assert exposure_e_per_radiance(scene, pct) < e / 100
    with pytest.raises(ConfigError, match="ae_metering must be"):
        IRSensorConfig(ae_metering="spot")
    with pytest.raises(ConfigError, match="bits must be 8 or 10"):
        IRSensorConfig(bits=12)
