"""glaresim.metrics.immerkaer_sigma / colour_stats against images of known noise (issue 41 item 4)."""

from __future__ import annotations

import numpy as np
import pytest

from glaresim.errors import ConfigError
from glaresim.metrics import COLOUR_STATS_SIZE, colour_stats, immerkaer_sigma

REL_TOL = 0.03
"""Immerkaer's estimate of Gaussian noise on ~10^5 pixels: its relative standard error is ~0.3 %, so 3 % is
ten of them (and leaves room for the 8-bit quantisation, which adds 1/12 level^2 of variance)."""


def _smooth(h: int, w: int) -> np.ndarray:
    """An image Immerkaer's mask cancels exactly: f(x) + g(y) + a x y (no x^2 y^2 terms)."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    return 120.0 + 40.0 * np.sin(x / 17.0) + 30.0 * np.cos(y / 23.0) + 2e-3 * (x - w / 2) * (y - h / 2)


def test_constant_image_gives_zero() -> None:
    assert immerkaer_sigma(np.full((50, 60), 77, dtype=np.uint8)) == 0.0
    assert immerkaer_sigma(_smooth(40, 50)) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("sigma", [1.5, 5.0, 12.0])
def test_gaussian_noise_on_flat_and_smooth_images(sigma: float) -> None:
    rng = np.random.default_rng(7)
    noise = rng.normal(0.0, sigma, (240, 320))
    assert immerkaer_sigma(100.0 + noise) == pytest.approx(sigma, rel=REL_TOL)
    assert immerkaer_sigma(_smooth(240, 320) + noise) == pytest.approx(sigma, rel=REL_TOL)
    # 8-bit: the quantisation's variance 1/12 adds to the noise's
    u8 = np.clip(np.rint(_smooth(240, 320) + noise), 0, 255).astype(np.uint8)
    assert immerkaer_sigma(u8) == pytest.approx(np.sqrt(sigma**2 + 1 / 12), rel=REL_TOL)


def test_hand_computed_value() -> None:
    # one 1 in a 3x3 image of zeros: the single interior response is N's centre 4, so
    # sigma = sqrt(pi/2) * 4 / (6 * 1 * 1)
    img = np.zeros((3, 3))
    img[1, 1] = 1.0
    assert immerkaer_sigma(img) == pytest.approx(np.sqrt(np.pi / 2) * 4 / 6)
    img = np.zeros((3, 3))
    img[0, 0] = 2.0  # a corner weight of N is 1
    assert immerkaer_sigma(img) == pytest.approx(np.sqrt(np.pi / 2) * 2 / 6)


def test_valid_mask_ignores_holes() -> None:
    rng = np.random.default_rng(3)
    img = 100.0 + rng.normal(0.0, 4.0, (200, 300))
    valid = rng.random(img.shape) > 0.05  # scattered holes, as in colour aligned to depth
    valid[50:120, 80:200] = False  # and a large one
    img[~valid] = 0.0  # filled with black, as align_color_to_depth does
    assert immerkaer_sigma(img) > 3 * 4.0  # the holes' edges dominate without the mask
    assert immerkaer_sigma(img, valid) == pytest.approx(4.0, rel=REL_TOL)
    assert np.isnan(immerkaer_sigma(img, np.zeros(img.shape, dtype=bool)))


def test_colour_stats_at_drm_input_size() -> None:
    # 640x480 -> 320x240 with INTER_AREA averages 2x2 blocks: independent noise of sigma s becomes s / 2
    rng = np.random.default_rng(11)
    h, w = 480, 640
    base = np.array([60.0, 130.0, 200.0])
    rgb = np.clip(np.rint(base + rng.normal(0.0, 8.0, (h, w, 3))), 0, 255).astype(np.uint8)
    s = colour_stats(rgb)
    assert s.pixels == COLOUR_STATS_SIZE[0] * COLOUR_STATS_SIZE[1]
    assert s.immerkaer_sigma == pytest.approx(np.sqrt(8.0**2 + 1 / 12) / 2, rel=REL_TOL)
    # cv2's exact 2x INTER_AREA on uint8 rounds (sum + 2) >> 2: sums mod 4 of 0, 1, 2, 3 err by 0, -1/4, +1/2,
    # +1/4, so the mean rises by 1/8 level
    assert s.mean_level == pytest.approx(130.0 + 1 / 8, abs=0.05)
    np.testing.assert_allclose(s.mean_rgb, base + 1 / 8, atol=0.05)
    # an image already at 320x240 is measured as it is
    assert colour_stats(rgb[::2, ::2]).immerkaer_sigma == pytest.approx(np.sqrt(8.0**2 + 1 / 12), rel=REL_TOL)


def test_colour_stats_valid_mask() -> None:
    rng = np.random.default_rng(5)
    rgb = np.clip(np.rint(90.0 + rng.normal(0.0, 3.0, (240, 320, 3))), 0, 255).astype(np.uint8)
    valid = np.ones((240, 320), dtype=bool)
    valid[:, :160] = False
    rgb[~valid] = 0
    s = colour_stats(rgb, valid)
    assert s.pixels == 160 * 240
    assert s.mean_level == pytest.approx(90.0, abs=0.1)
    assert s.immerkaer_sigma == pytest.approx(np.sqrt(9.0 + 1 / 12), rel=REL_TOL)
    assert colour_stats(rgb).mean_level == pytest.approx(45.0, abs=0.1)


@pytest.mark.parametrize(("bad", "shape_text"), [
    (np.zeros((10,)), r"\(10,\)"),
    (np.zeros((2, 40)), r"\(2, 40\)"),
    (np.zeros((10, 10, 3)), r"\(10, 10, 3\)"),
    (np.zeros((10, 10), dtype=np.int32), r"int32 of shape \(10, 10\)"),
])
def test_immerkaer_errors_name_the_shape(bad: np.ndarray, shape_text: str) -> None:
    with pytest.raises(ConfigError, match=shape_text) as info:
        immerkaer_sigma(bad)
    assert info.value.key == "gray"


def test_colour_stats_errors_name_the_shape() -> None:
    with pytest.raises(ConfigError, match=r"rgb must be uint8 of shape \(H, W, 3\), got uint8 of shape \(8, 8\)"):
        colour_stats(np.zeros((8, 8), dtype=np.uint8))
    with pytest.raises(ConfigError, match=r"got float64 of shape \(8, 8, 3\)"):
        colour_stats(np.zeros((8, 8, 3)))
    with pytest.raises(ConfigError, match=r"valid must have the image's shape \(8, 8\), got \(4, 4\)") as info:
        colour_stats(np.zeros((8, 8, 3), dtype=np.uint8), np.ones((4, 4), dtype=bool))
    assert info.value.key == "valid"
    with pytest.raises(ConfigError, match=r"valid must have the image's shape \(8, 8\), got \(8, 9\)"):
        immerkaer_sigma(np.zeros((8, 8)), np.ones((8, 9), dtype=bool))
