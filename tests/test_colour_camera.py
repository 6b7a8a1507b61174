"""The colour camera model (glaresim.render.colour_isp, glaresim.render.colour_camera; issue 41 item 1).

The signal path's steps against hand-computed values; the emulated stream against a converged render of the
same frame (PSNR), its sharpness at the reference's edges, its exposure, and the depth, IR and labels that
must not change with it.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from glaresim.dataset.format import jsonable
from glaresim.errors import ConfigError
from glaresim.render.colour_isp import (
    RANDOMISATION_RANGES,
    ColourCameraConfig,
    ColourISPConfig,
    auto_exposure,
    develop,
    encode_srgb8,
    randomised,
    sensor_noise,
    white_balance_gains,
)

# -- the signal path ------------------------------------------------------------------------------------------


def test_encode_srgb8_known_values() -> None:
    # IEC 61966-2-1: 0.5 -> 1.055 * 0.5^(1/2.4) - 0.055 = 0.7354 -> 187.5 -> 188; 0.002 (linear toe) ->
    # 12.92 * 0.002 * 255 = 6.59 -> 7; above 1 clips to 255
    linear = np.array([[[0.0, 0.5, 0.002], [1.0, 2.0, -1.0]]], dtype=np.float32)
    np.testing.assert_array_equal(encode_srgb8(linear), [[[0, 188, 7], [255, 255, 0]]])
    # tone_gamma 2: sqrt of the encoded value, 0.7354^0.5 * 255 = 218.7 -> 219
    assert encode_srgb8(np.full((1, 1, 3), 0.5, np.float32), tone_gamma=2.0)[0, 0, 0] == 219


def test_white_balance_gains_grey_world() -> None:
    img = np.ones((4, 4, 3), np.float32) * np.array([0.2, 0.1, 0.05], np.float32)
    full = ColourISPConfig(white_balance_strength=1.0)
    np.testing.assert_allclose(white_balance_gains(img, full), [0.5, 1.0, 2.0], rtol=1e-6)
    # the default keeps a fifth of the cast (in log): 0.5 ** 0.8, 2 ** 0.8
    np.testing.assert_allclose(white_balance_gains(img, ColourISPConfig()), [0.5 ** 0.8, 1.0, 2.0 ** 0.8], rtol=1e-6)
    half = ColourISPConfig(white_balance_strength=0.5)
    np.testing.assert_allclose(white_balance_gains(img, half), [0.5 ** 0.5, 1.0, 2.0 ** 0.5], rtol=1e-6)
    blue_poor = np.ones((4, 4, 3), np.float32) * np.array([0.1, 0.1, 0.001], np.float32)
    np.testing.assert_allclose(white_balance_gains(blue_poor, full), [1.0, 1.0, 4.0])  # capped
    np.testing.assert_array_equal(white_balance_gains(img, ColourISPConfig(white_balance="none")), [1, 1, 1])


def test_auto_exposure_reaches_the_set_point() -> None:
    # a flat grey frame: the least gain that makes it read 115, where the sRGB curve reaches 114.5 (rounding):
    # linear ((114.5/255 + 0.055)/1.055)^2.4
    target = ((114.5 / 255.0 + 0.055) / 1.055) ** 2.4
    flat = np.full((8, 8, 3), 0.01, np.float32)
    gain = auto_exposure(flat, ColourISPConfig(exposure_set_point=115.0))
    assert gain * 0.01 == pytest.approx(target, rel=2e-3)
    # a frame half black, half lit: the mean over the frame is the set point (within the 8-bit rounding)
    rng = np.random.default_rng(3)
    scene = (rng.uniform(0.0, 0.02, (40, 60, 3)) * (np.arange(60) >= 30)[None, :, None]).astype(np.float32)
    config = ColourISPConfig(exposure_set_point=90.0)
    wb = white_balance_gains(scene, config)
    out = develop(scene, config, None, (auto_exposure(scene, config, wb, stride=1), wb))
    assert float(out.mean()) == pytest.approx(90.0, abs=0.05)
    # develop measures on every 2nd row and column: within the sampling error of this random frame
    assert float(develop(scene, config, None).mean()) == pytest.approx(90.0, abs=2.0)
    # black stays black: the gain stops at its cap
    assert auto_exposure(np.zeros((4, 4, 3), np.float32), config) == pytest.approx(config.exposure_max_gain)


def test_sensor_noise_is_shot_plus_read_noise() -> None:
    # 0.1 of a 6000 e- well: 600 e-, variance 600 (Poisson) + 3^2 (read) -> sigma sqrt(609) / 6000
    config = ColourISPConfig(full_well_e=6000.0, read_noise_e=3.0)
    exposed = np.full((300, 300, 3), 0.1, np.float32)
    out = sensor_noise(exposed, config, np.random.default_rng(0))
    assert float(out.mean()) == pytest.approx(0.1, rel=1e-3)
    assert float(out.std()) == pytest.approx(np.sqrt(609.0) / 6000.0, rel=0.01)
    quiet = sensor_noise(exposed, replace(config, read_noise_e=0.0, full_well_e=24000.0), np.random.default_rng(0))
    assert float(quiet.std()) == pytest.approx(np.sqrt(2400.0) / 24000.0, rel=0.01)  # 4x the well: half the noise


def test_randomised_draws_within_the_ranges_by_seed() -> None:
    config = ColourISPConfig(randomise=tuple(RANDOMISATION_RANGES))
    a = randomised(config, np.random.default_rng(11))
    b = randomised(config, np.random.default_rng(11))
    c = randomised(config, np.random.default_rng(12))
    assert a == b and a != c and a.randomise == ()
    for name, (lo, hi) in RANDOMISATION_RANGES.items():
        assert lo <= getattr(a, name) <= hi, name
    plain = ColourISPConfig()
    assert randomised(plain, np.random.default_rng(0)) is plain
    with pytest.raises(ConfigError, match="draw the randomised fields"):
        develop(np.ones((3, 3, 3), np.float32), config, None)


@pytest.mark.parametrize(("kwargs", "key", "match"), [
    ({"white_balance": "auto"}, "rgb_camera.isp.white_balance", "must be one of"),
    ({"full_well_e": 0.0}, "rgb_camera.isp.full_well_e", "must be > 0"),
    ({"exposure_set_point": 300.0}, "rgb_camera.isp.exposure_set_point", r"must be in \(0, 255\)"),
    ({"read_noise_e": -1.0}, "rgb_camera.isp.read_noise_e", "must be >= 0"),
    ({"white_balance_strength": 1.5}, "rgb_camera.isp.white_balance_strength", r"must be in \[0, 1\]"),
    ({"randomise": ("spp",)}, "rgb_camera.isp.randomise", "have no range"),
])
def test_isp_config_errors(kwargs: dict, key: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match) as info:
        ColourISPConfig(**kwargs)
    assert info.value.key == key


def test_camera_config_errors_and_hash() -> None:
    with pytest.raises(ConfigError, match="denoiser must be one of") as info:
        ColourCameraConfig(denoiser="nlm")
    assert info.value.key == "rgb_camera.denoiser"
    with pytest.raises(ConfigError, match="denoise_quality"):
        ColourCameraConfig(denoise_quality="best")
    with pytest.raises(ConfigError, match="float image of shape"):
        develop(np.ones((3, 3), np.float32), ColourISPConfig(), None)
    from glaresim.render.emulator import EmulatorConfig

    # revision 6's default is written into config hashes; revision 5's None is left out, so its hashes stay
    assert jsonable(EmulatorConfig())["rgb_camera"]["denoiser"] == "oidn"
    assert "rgb_camera" not in jsonable(EmulatorConfig(rgb_camera=None))
    for name, bad in (("max_depth", 1), ("rr_depth", 0), ("spp", 2.5)):
        with pytest.raises(ConfigError, match=f"ColourCameraConfig.{name} must be an integer") as info:
            ColourCameraConfig(**{name: bad})
        assert info.value.key == f"rgb_camera.{name}"


# -- the emulated stream --------------------------------------------------------------------------------------

_W, _H = 160, 96
_REFERENCE_RENDERS = 52
"""Renders of the stream's own sample count (6 spp) averaged into the converged reference (312 spp), in two
halves whose difference measures its own remaining noise. One sample count for every render: Mitsuba
compiles a kernel per count."""


@pytest.fixture(scope="module")
def corridor_renders() -> dict[str, np.ndarray]:
    """corridor_L1's colour camera at 160x96 (rendered 160x91): the stream's linear estimate denoised, that
    raw estimate, the 'lamp_pass' mode's linear image, and the converged reference with its two halves, all
    developed alike (the reference's exposure and white balance, no sensor noise)."""
    from glaresim.render.colour_camera import denoise, guide_buffers
    from glaresim.render.colour_direct import ColourDirectConfig, colour_lamp_pass
    from glaresim.render.emulator import Emulator, EmulatorConfig, with_resolution
    from glaresim.render.mitsuba_scene import translate

    config = with_resolution(EmulatorConfig(), _W, _H)  # revision 6: the colour camera model is the default
    em = Emulator("corridor_L1", config)
    assert em.rgb_spp == config.rgb_camera.spp == 6
    _, loaded = em._load("rgb")
    em._place(loaded, {"d435_rgb": em.default_pose() @ translate(config.sensor.rgb_offset_m)})
    renders = [em._render(loaded, 0, em.rgb_spp, 1000 + k)[..., :3] for k in range(_REFERENCE_RENDERS)]
    half = len(renders) // 2
    halves = [np.mean(renders[:half], axis=0), np.mean(renders[half:], axis=0)]
    reference = 0.5 * (halves[0] + halves[1])
    raw = np.ascontiguousarray(em._render(loaded, 0, em.rgb_spp, 5)[..., :3])
    albedo, normal = guide_buffers(loaded, em.rgb_spp, 5)
    denoised = denoise(raw, albedo, normal, config.rgb_camera.denoise_quality)
    # ColourCameraConfig.direct 'lamp_pass' (glaresim.render.colour_direct) of the same frame
    lamp_pass = colour_lamp_pass(loaded, em.rgb_intrinsics, em.default_pose() @ translate(config.sensor.rgb_offset_m),
                                 5, ColourDirectConfig())
    isp = config.rgb_camera.isp
    wb = white_balance_gains(reference, isp)
    exposure = (auto_exposure(reference, isp, wb), wb)
    images = {"reference": reference, "half_a": halves[0], "half_b": halves[1], "raw": raw, "denoised": denoised,
              "lamp_pass": lamp_pass}
    return {name: develop(np.ascontiguousarray(img, dtype=np.float32), isp, None, exposure).astype(np.float64)
            for name, img in images.items()}


def _psnr(mse: float) -> float:
    return float(10.0 * np.log10(255.0 ** 2 / mse))


def test_denoised_stream_against_the_converged_reference(corridor_renders: dict[str, np.ndarray]) -> None:
    """PSNR against the converged frame: the MSE against the reference less the reference's own noise (its
    mean of two halves has a quarter of their squared difference). At 424x240 the stream (5 spp denoised)
    reads 35.7-35.8 dB on corridor_L1 against a 1024-spp reference, 33.0-33.2 on corridor_L2
    (docs/emulator-revisions.md); at this small size the denoiser has fewer pixels per feature."""
    r = corridor_renders
    own = float(np.mean((r["half_a"] - r["half_b"]) ** 2)) / 4.0
    assert _psnr(own) > 34.0  # the reference's own noise: it costs the MSE little, and is subtracted
    denoised = _psnr(float(np.mean((r["denoised"] - r["reference"]) ** 2)) - own)
    raw = _psnr(float(np.mean((r["raw"] - r["reference"]) ** 2)) - own)
    assert raw < 24.0  # measured 20.4 (5 spp as they come), denoised 33.4, the reference's own noise 37.2
    assert denoised >= 32.0
    assert denoised - raw > 9.0


def test_a_sharp_edge_stays_sharp(corridor_renders: dict[str, np.ndarray]) -> None:
    """At the reference's strongest edges (top 2 % of the green channel's gradient: door frames, tile joints,
    wall corners) the denoised stream keeps more of the gradient than the reference itself blurred by a
    0.75-px Gaussian. At 424x240 (1024-spp reference) it keeps 0.81 on corridor_L1 (a 0.5-px blur 0.87, 1 px
    0.58) and 0.87 on corridor_L2 (0.90, 0.67); 16 spp keep 0.89 on corridor_L1. At this small size the
    denoiser is softer."""
    import cv2

    def grad(img: np.ndarray) -> np.ndarray:
        g = img[..., 1].astype(np.float32)
        return np.hypot(cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3), cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3))

    ref = grad(corridor_renders["reference"])
    edges = ref >= np.quantile(ref, 0.98)
    out = corridor_renders["denoised"]
    kept = float(grad(out)[edges].sum() / ref[edges].sum())
    def kept_by_blur(sigma_px: float) -> float:
        blurred = cv2.GaussianBlur(corridor_renders["reference"].astype(np.float32), (0, 0), sigma_px)
        return float(grad(blurred)[edges].sum() / ref[edges].sum())

    assert kept >= kept_by_blur(0.75)  # measured 0.706; the reference blurred by 0.7 px keeps 0.714, by 1 px 0.558
    assert kept_by_blur(1.0) < kept - 0.1  # a 1-pixel blur fails it (0.56)
    # ColourCameraConfig.direct 'lamp_pass': the direct light is not denoised, the indirect is multiplied by
    # the full-resolution albedo. Here it keeps 0.586, less than the denoised stream (0.678), more than a 1-px
    # blur (0.558); at 424x240 0.82 on corridor_L1 and 0.87 on L2, as the denoised stream (0.82, 0.87)
    lamp_kept = float(grad(corridor_renders["lamp_pass"])[edges].sum() / ref[edges].sum())
    assert lamp_kept > kept_by_blur(1.0)


def test_lamp_pass_stream_against_the_converged_reference(corridor_renders: dict[str, np.ndarray]) -> None:
    """ColourCameraConfig.direct 'lamp_pass' (deterministic direct light, one coarse indirect path per 2 x 2
    pixel, denoised, ColourDirectConfig()) against the same converged path-traced frame, as the denoised stream
    above. At 424x240 (1024-spp references) it reads 33.8-33.9 dB on corridor_L1 (the path-traced stream 37.3-37.4)
    and 31.3-31.4 on corridor_L2 (34.8-35.0); here, at 160x96, 30.8 (the path-traced stream 33.4)."""
    r = corridor_renders
    own = float(np.mean((r["half_a"] - r["half_b"]) ** 2)) / 4.0
    lamp = _psnr(float(np.mean((r["lamp_pass"] - r["reference"]) ** 2)) - own)
    raw = _psnr(float(np.mean((r["raw"] - r["reference"]) ** 2)) - own)
    assert lamp >= 30.0  # measured 30.84
    assert lamp - raw > 9.0  # raw 6 spp: 19.5


@pytest.mark.parametrize("scene", ["corridor_L2", "glass_partition"])
def test_colour_model_keeps_depth_ir_and_labels(scene: str) -> None:
    """Only Frame.rgb changes with the colour camera model: depth, IR, labels and extras keep their bytes;
    the colour's valid pixels sit at the exposure set point."""
    from glaresim.render.emulator import Emulator, EmulatorConfig, with_resolution

    base = with_resolution(EmulatorConfig(), _W, _H)
    old = Emulator(scene, base).frame(seed=3)
    new = Emulator(scene, replace(base, rgb_camera=ColourCameraConfig())).frame(seed=3)
    for name in ("depth_m", "depth_gt_m", "ir_left", "ir_right"):
        np.testing.assert_array_equal(getattr(new, name), getattr(old, name), err_msg=name)
    np.testing.assert_array_equal(new.labels.reliability_soft, old.labels.reliability_soft)
    np.testing.assert_array_equal(new.labels.hole, old.labels.hole)
    for key in ("material_id", "normals_cam", "disparity_px"):
        np.testing.assert_array_equal(new.extras[key], old.extras[key], err_msg=key)
    valid = new.rgb.any(axis=-1)
    assert new.rgb.shape == old.rgb.shape and 0.3 < valid.mean() < 0.9  # the colour field inside the depth's
    # aligned to the depth pixels (bilinear) from the developed image: its mean within a few levels of 115
    assert float(new.rgb[valid].mean()) == pytest.approx(ColourISPConfig().exposure_set_point, abs=6.0)


def test_camera_config_round_trips_through_json(tmp_path: Path) -> None:
    """``glaresim calibrate``'s config files keep the model, its signal path and the fields it randomises."""
    from glaresim.render.emulator import EmulatorConfig
    from glaresim.sim2real import load_emulator_config, save_emulator_config

    isp = ColourISPConfig(full_well_e=4000.0, randomise=("tone_gamma", "read_noise_e"))
    config = EmulatorConfig(rgb_camera=ColourCameraConfig(spp=4, isp=isp))
    save_emulator_config(config, tmp_path / "emulator.json")
    assert load_emulator_config(tmp_path / "emulator.json") == config
    assert load_emulator_config(tmp_path / "emulator.json").rgb_camera.isp.randomise == ("tone_gamma", "read_noise_e")
    with pytest.raises(ConfigError, match="integer >= 1") as info:
        ColourCameraConfig(spp=0)
    assert info.value.key == "rgb_camera.spp"


def test_randomised_exposure_set_point_per_frame() -> None:
    """``randomise`` draws the signal path per frame from the colour seed: two seeds, two set points in
    80-150, each frame's colour field near its own; the same seed, the same bytes."""
    from glaresim.render.emulator import Emulator, EmulatorConfig, with_resolution

    isp = ColourISPConfig(randomise=("exposure_set_point",))
    em = Emulator("corridor_L1", replace(with_resolution(EmulatorConfig(), _W, _H),
                                         rgb_camera=ColourCameraConfig(isp=isp)))
    frames = [em.frame(seed=s) for s in (1, 2, 1)]
    means = [float(f.rgb[f.rgb.any(axis=-1)].mean()) for f in frames]
    lo, hi = RANDOMISATION_RANGES["exposure_set_point"]
    assert all(lo - 6.0 <= m <= hi + 6.0 for m in means), means
    assert abs(means[0] - means[1]) > 20.0, means  # measured 91.3 and 146.6
    np.testing.assert_array_equal(frames[0].rgb, frames[2].rgb)
