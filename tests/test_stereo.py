"""Tests of the D4-style matcher against pairs whose disparity is known by construction."""

from __future__ import annotations

import dataclasses
import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from glaresim.errors import ConfigError
from glaresim.stereo import (
    PRESETS,
    Preset,
    RejectReason,
    depth_m_to_mm,
    disparity_to_depth_m,
    get_preset,
    load_preset,
    match,
)
from glaresim.stereo.synthetic import DotTexture, planar_pair, quantize

PRESET_DIR = Path(__file__).resolve().parents[2] / "shared" / "data" / "realsense-presets"
FX_848_PX = 430.14  # a real D435 unit at 848x480 (../shared/DESIGN.md)
BASELINE_M = 0.050
CENSUS_MARGIN = 6  # census radius 4 + a couple of pixels: columns/rows this close to an edge are not scored


def _pair(width, height, disparity_a_px, disparity_b=0.0, *, seed=0, gain=70.0, noise=2.0, density=0.15):
    """uint8 left/right images of a random-dot plane with disparity a + b x (8-bit, read noise)."""
    rng = np.random.default_rng(seed)
    extent = width / (1.0 - min(disparity_b, 0.0)) + abs(disparity_a_px) + 2 * width * abs(disparity_b) + 20
    tex = DotTexture(extent, height, density, 0.9, rng)
    left, right = planar_pair(tex, width, height, disparity_a_px, disparity_b)
    return quantize(left, gain, 20.0, noise, rng), quantize(right, gain, 20.0, noise, rng)


def _interior(shape, first_col):
    h, w = shape
    return np.s_[CENSUS_MARGIN : h - CENSUS_MARGIN, first_col : w - CENSUS_MARGIN]


def test_constant_fractional_disparity_is_recovered_subpixel():
    d_true = 23.4
    left, right = _pair(212, 120, d_true, seed=1)
    res = match(left, right)
    assert res.disparity_px.shape == (120, 212) and res.disparity_px.dtype == np.float32
    assert res.reject_reason.dtype == np.uint8
    inner = _interior(left.shape, int(d_true) + CENSUS_MARGIN)
    err = np.abs(res.disparity_px[inner] - d_true)
    good = res.valid[inner] & (err < 0.1)
    assert good.mean() >= 0.98, f"only {good.mean():.3f} of interior pixels within 0.1 px"
    np.testing.assert_array_equal(res.disparity_px == 0, ~res.valid)


def test_full_resolution_848x480():
    d_true = 30.3
    left, right = _pair(848, 480, d_true, seed=2)
    res = match(left, right)
    inner = _interior(left.shape, int(d_true) + CENSUS_MARGIN)
    good = res.valid[inner] & (np.abs(res.disparity_px[inner] - d_true) < 0.1)
    assert good.mean() >= 0.98


def test_slanted_plane_rms_below_0p15_px():
    a, b = 12.0, 0.06  # d(x) = 12 + 0.06 x: 12 px at the left edge, 24.7 px at the right
    left, right = _pair(212, 120, a, b, seed=3)
    res = match(left, right)
    cols = np.arange(212)
    truth = np.broadcast_to(a + b * cols, left.shape)
    inner = _interior(left.shape, 20)
    valid = res.valid[inner]
    assert valid.mean() >= 0.95
    rms = np.sqrt(np.mean((res.disparity_px[inner][valid] - truth[inner][valid]) ** 2))
    assert rms < 0.15, f"RMS {rms:.3f} px"


def test_textureless_pair_is_holes():
    flat = np.full((120, 212), 100, np.uint8)
    res = match(flat, flat.copy())
    assert (~res.valid).mean() >= 0.95
    # a flat 10-bit pair too, with a little read noise: no unique match anywhere
    rng = np.random.default_rng(4)
    noisy_l = np.clip(400 + rng.normal(0, 1.0, (120, 212)), 0, 1023).astype(np.uint16)
    noisy_r = np.clip(400 + rng.normal(0, 1.0, (120, 212)), 0, 1023).astype(np.uint16)
    res = match(noisy_l, noisy_r)
    assert (~res.valid).mean() >= 0.95


def test_left_edge_band_is_as_wide_as_the_disparity():
    d_true = 40.3
    left, right = _pair(212, 120, d_true, seed=5)
    res = match(left, right)
    rows = np.s_[CENSUS_MARGIN:-CENSUS_MARGIN]
    valid_per_col = res.valid[rows].mean(axis=0)
    assert valid_per_col[: int(d_true) - 3].max() < 0.1
    assert valid_per_col[int(d_true) + CENSUS_MARGIN : 200].min() > 0.9
    band = int(np.argmax(valid_per_col > 0.5))
    assert abs(band - d_true) <= 4, f"band {band} px for a disparity of {d_true} px"
    assert (res.reject_reason[rows, :30] == RejectReason.ACCEPTED).mean() < 0.05


def test_too_close_gives_holes_and_disparity_shift_recovers_it():
    # A plane at 0.15 m in front of a 848-px-wide D435 (fx 430.14 px): d = fx B / z = 143.4 px > 125 px.
    z_m = 0.15
    d_true = FX_848_PX * BASELINE_M / z_m
    left, right = _pair(848, 64, d_true, seed=6)
    inner = _interior(left.shape, int(d_true) + CENSUS_MARGIN)

    res = match(left, right, PRESETS["default"], num_disparities=126)
    assert res.disparity_range_px == (0, 125)
    # mostly holes; the rest are wrong matches inside the window (measured: 12 % with this pair)
    assert res.valid[inner].mean() < 0.15, "beyond the window must be mostly holes"

    shifted = dataclasses.replace(PRESETS["default"], disparity_shift=30)
    res = match(left, right, shifted, num_disparities=126)
    assert res.disparity_range_px == (30, 155)
    good = res.valid[inner] & (np.abs(res.disparity_px[inner] - d_true) < 0.1)
    assert good.mean() >= 0.95
    depth = disparity_to_depth_m(res.disparity_px, FX_848_PX, BASELINE_M, 0.0, 10.0)
    np.testing.assert_allclose(np.median(depth[inner][res.valid[inner]]), z_m, rtol=1e-3)
    # the window starts at the shift: columns x < 30 have no candidate at all
    assert (res.reject_reason[:, :30] == RejectReason.NO_CANDIDATE).all()


def _square_scene(seed=7):
    """Background plane at d 10 px, a 60x60 px foreground square at d 30 px, columns 100..159, rows 30..89."""
    w, h, d_bg, d_fg, x0, x1, y0, y1 = 212, 120, 10.0, 30.0, 100, 160, 30, 90
    rng = np.random.default_rng(seed)
    bg = DotTexture(w + 40, h, 0.15, 0.9, rng)
    fg = DotTexture(w + 40, h, 0.15, 0.9, rng)
    xs = np.arange(w, dtype=np.float64)
    ys = np.arange(h, dtype=np.float64)
    in_rows = (ys >= y0) & (ys < y1)
    left = bg.render(xs, ys)
    left_fg = fg.render(xs, ys)
    box_l = in_rows[:, None] & ((xs >= x0) & (xs < x1))[None, :]
    left[box_l] = left_fg[box_l]
    right = bg.render(xs + d_bg, ys)
    right_fg = fg.render(xs + d_fg, ys)
    box_r = in_rows[:, None] & ((xs + d_fg >= x0) & (xs + d_fg < x1))[None, :]
    right[box_r] = right_fg[box_r]
    truth = np.where(box_l, d_fg, d_bg)
    left_u8 = quantize(left, 70.0, 20.0, 2.0, rng)
    right_u8 = quantize(right, 70.0, 20.0, 2.0, rng)
    # left background pixels whose right-image match is hidden by the square: x - d_bg in [x0 - d_fg, x1 - d_fg)
    occluded = in_rows[:, None] & ((xs >= x0 - (d_fg - d_bg)) & (xs < x0))[None, :]
    return left_u8, right_u8, truth, occluded


def test_lr_check_rejects_occluded_pixels():
    left, right, truth, occluded = _square_scene()
    rows = np.s_[36:84]  # rows of the square away from its top and bottom edges
    band = np.zeros_like(occluded)
    band[rows] = occluded[rows]
    band[:, :84] = False  # keep 4 px off the band's left edge (census window straddles it)
    res = match(left, right)
    assert (~res.valid[band]).mean() >= 0.9
    # the LR test on its own: with the peak-shape tests off (Default's second-peak test already rejects most
    # occluded pixels), turning LR off too lets some occluded pixels through with a wrong disparity, and the
    # LR test removes them
    peaks_off = dataclasses.replace(PRESETS["default"], second_peak_thresh=0.0, neighbor_thresh=0.0,
                                    median_thresh=0.0)
    with_lr = match(left, right, peaks_off)
    no_lr = match(left, right, dataclasses.replace(peaks_off, lr_agree_thresh=1e6))
    caught = band & no_lr.valid
    assert caught.sum() >= 0.05 * band.sum()
    assert (np.abs(no_lr.disparity_px[caught] - truth[caught]) > 1.0).mean() > 0.5
    assert (with_lr.reject_reason[caught] == RejectReason.LEFT_RIGHT).mean() >= 0.9
    # away from the occlusion both surfaces are recovered
    visible = np.zeros_like(occluded)
    visible[rows, 110:150] = True  # the square
    visible[rows, 20:70] = True  # background left of the occlusion
    err = np.abs(res.disparity_px - truth)
    assert (res.valid[visible] & (err[visible] < 0.2)).mean() >= 0.95


def test_high_accuracy_rejects_more_on_a_hard_pair():
    d_true = 20.3
    left, right = _pair(212, 120, d_true, seed=8, gain=14.0, noise=3.0, density=0.08)
    inner = _interior(left.shape, int(d_true) + CENSUS_MARGIN)
    res_d = match(left, right, PRESETS["default"])
    res_h = match(left, right, PRESETS["high_accuracy"])
    valid_d = res_d.valid[inner]
    valid_h = res_h.valid[inner]
    assert valid_h.mean() < valid_d.mean() - 0.05
    spikes_d = (valid_d & (np.abs(res_d.disparity_px[inner] - d_true) > 1.0)).sum() / max(valid_d.sum(), 1)
    spikes_h = (valid_h & (np.abs(res_h.disparity_px[inner] - d_true) > 1.0)).sum() / max(valid_h.sum(), 1)
    assert spikes_h <= spikes_d


def test_reject_reasons_name_the_failing_test():
    flat = np.full((60, 80), 100, np.uint8)
    # every cost is 0: the best score 0 fails scoreThreshA
    assert (match(flat, flat).reject_reason[:, 10:] == RejectReason.SCORE_MIN).all()
    # a texture test (count > 0) runs first
    textured = dataclasses.replace(PRESETS["high_accuracy"], texture_count_thresh=1)
    assert (match(flat, flat, textured).reject_reason[:, 10:] == RejectReason.LOW_TEXTURE).all()
    left, right = _pair(160, 96, 15.3, seed=11)
    capped = match(left, right, dataclasses.replace(PRESETS["default"], score_thresh_b=0.0))
    reasons = capped.reject_reason[:, 20:]
    assert np.isin(reasons, [RejectReason.SCORE_MIN, RejectReason.SCORE_MAX]).all()  # a best of 0 fails A first
    assert (reasons == RejectReason.SCORE_MAX).mean() > 0.9
    counted = match(left, right, dataclasses.replace(PRESETS["default"], texture_count_thresh=81))
    assert (counted.reject_reason[:, 20:] == RejectReason.LOW_TEXTURE).all()  # 80 neighbours at most


def test_texture_test_counts_pixels_above_the_difference_threshold():
    # columns 0..79: the dots scaled to 0.03 (255 * 0.03 < 8 grey levels of contrast); 80..159: full contrast
    left, right = _pair(160, 96, 12.4, seed=13)
    left[:, :80] = np.round(left[:, :80] * 0.03 + 100).astype(np.uint8)
    right[:, :80] = np.round(right[:, :80] * 0.03 + 100).astype(np.uint8)
    preset = dataclasses.replace(PRESETS["default"], texture_difference_thresh=10 * 4 * 64, texture_count_thresh=4)
    res = match(left, right, preset)
    # |I(q) - I(p)| > 10 grey levels (8-bit) in at least 4 window pixels: never in the faint half
    assert (res.reject_reason[8:-8, 20:74] == RejectReason.LOW_TEXTURE).all()
    assert (res.reject_reason[8:-8, 90:-8] == RejectReason.LOW_TEXTURE).mean() < 0.1
    # with textureCountThreshold 0 the difference threshold alone does nothing (as in every shipped preset)
    off = match(left, right, dataclasses.replace(preset, texture_count_thresh=0))
    assert not (off.reject_reason == RejectReason.LOW_TEXTURE).any()


@pytest.mark.parametrize(
    ("field", "values"),
    [
        ("second_peak_thresh", (0, 325, 900)),
        ("neighbor_thresh", (0, 108, 600)),
        ("median_thresh", (0, 500, 1200)),
        ("texture_count_thresh", (0, 20, 60)),
        ("score_thresh_a", (0, 200, 600)),
        ("score_thresh_b", (4095, 1200, 500)),  # lower B, more holes
        ("lr_agree_thresh", (64, 24, 4)),  # lower LR threshold, more holes
    ],
)
def test_each_threshold_moves_holes_in_the_documented_direction(field, values):
    left, right = _pair(160, 96, 14.6, seed=12, gain=18.0, noise=3.0, density=0.08)
    valid = [match(left, right, dataclasses.replace(PRESETS["default"], **{field: v})).valid for v in values]
    for looser, stricter in itertools.pairwise(valid):
        assert not (stricter & ~looser).any(), "a stricter threshold must not accept a rejected pixel"
    assert valid[-1].sum() < valid[0].sum()


def test_10bit_input_matches_uint8_input():
    left, right = _pair(160, 96, 15.6, seed=9)
    res8 = match(left, right)
    res10 = match(left.astype(np.uint16) * 4, right.astype(np.uint16) * 4)
    np.testing.assert_array_equal(res8.reject_reason, res10.reject_reason)
    np.testing.assert_array_equal(res8.disparity_px, res10.disparity_px)


def test_match_rejects_bad_inputs():
    a = np.zeros((20, 30), np.uint8)
    with pytest.raises(ValueError, match="one shape"):
        match(a, np.zeros((20, 31), np.uint8))
    with pytest.raises(ValueError, match="uint8 or uint16"):
        match(a.astype(np.float32), a.astype(np.float32))
    with pytest.raises(ValueError, match="10-bit"):
        match(np.full((20, 30), 4000, np.uint16), np.zeros((20, 30), np.uint16))
    with pytest.raises(ValueError, match="num_disparities"):
        match(a, a, num_disparities=2)


def test_short_range_census_window_9x3():
    if not PRESET_DIR.is_dir():
        pytest.skip(f"shared presets not found at {PRESET_DIR}")
    preset = load_preset(PRESET_DIR / "ShortRangePreset.json")
    assert (preset.census_width, preset.census_height) == (9, 3)
    d_true = 18.7
    left, right = _pair(212, 120, d_true, seed=10)
    res = match(left, right, preset)
    inner = _interior(left.shape, int(d_true) + CENSUS_MARGIN)
    good = res.valid[inner] & (np.abs(res.disparity_px[inner] - d_true) < 0.1)
    # ShortRange's scoreThreshA rejects ~7 % of this pair (flat score patches) and its peak tests ~3 %
    assert res.valid[inner].mean() >= 0.85
    assert good.sum() >= 0.98 * res.valid[inner].sum()


# --- presets -------------------------------------------------------------------------------------------


def _shared(name):
    path = PRESET_DIR / name
    if not path.is_file():
        pytest.skip(f"shared preset file not found: {path}")
    return path


def test_shared_presets_load_with_their_values():
    default = load_preset(_shared("DefaultPreset_D435.json"))
    builtin = PRESETS["default"]
    for f in dataclasses.fields(Preset):
        if f.name not in ("name", "extra", "unknown_keys"):
            assert getattr(default, f.name) == getattr(builtin, f.name), f.name
    assert default.extra["controls-laserstate"] == "on"
    assert default.unknown_keys == ()

    ha = load_preset(_shared("HighResHighAccuracyPreset.json"))
    assert ha.name == "HighResHighAccuracyPreset"
    depth_control = (
        "score_thresh_a",
        "score_thresh_b",
        "median_thresh",
        "second_peak_thresh",
        "neighbor_thresh",
        "lr_agree_thresh",
        "texture_difference_thresh",
        "texture_count_thresh",
        "median_plus_increment",
        "median_minus_decrement",
    )
    assert [getattr(ha, k) for k in depth_control] == [4, 2893, 796, 647, 108, 10, 1722, 0, 2, 25]
    for k in depth_control:
        assert getattr(ha, k) == getattr(PRESETS["high_accuracy"], k), k
    assert (ha.lambda_census, ha.lambda_ad, ha.penalty_k1, ha.penalty_k2) == (6, 751, 155, 190)
    assert ha.extra["param-disableslorightcolor"] == 1

    hd = load_preset(_shared("HighResHighDensityPreset.json"))
    assert (hd.second_peak_thresh, hd.score_thresh_a, hd.score_thresh_b) == (222, 96, 1443)
    md = load_preset(_shared("HighResMidDensityPreset.json"))
    assert (md.median_thresh, md.lr_agree_thresh) == (1021, 19)
    sr = load_preset(_shared("ShortRangePreset.json"))
    assert sr.lambda_ad == 2000.0 and sr.texture_difference_thresh == 500
    for p in (ha, hd, md, sr):
        assert p.unknown_keys == ()
        assert "param-usersm" in p.extra


def test_unknown_keys_are_kept_and_reported(tmp_path):
    path = tmp_path / "custom.json"
    path.write_text(json.dumps({"param-secondpeakdelta": "400", "param-frobnicate": 3, "aux-param-x": "y"}))
    preset = load_preset(path)
    assert preset.second_peak_thresh == 400
    assert preset.unknown_keys == ("aux-param-x", "param-frobnicate")
    assert preset.extra == {"param-frobnicate": 3, "aux-param-x": "y"}
    assert preset.neighbor_thresh == PRESETS["default"].neighbor_thresh  # the rest from the defaults
    nested = tmp_path / "nested.json"
    nested.write_text(json.dumps({"parameters": {"param-neighborthresh": 50}, "schema version": 1}))
    assert load_preset(nested).neighbor_thresh == 50


def test_malformed_values_raise_config_error_naming_the_key(tmp_path):
    src = _shared("DefaultPreset_D435.json").read_text()
    bad = tmp_path / "bad.json"
    bad.write_text(src.replace('"param-secondpeakdelta": "325"', '"param-secondpeakdelta": "32x5"'))
    with pytest.raises(ConfigError, match=r"bad\.json: key 'param-secondpeakdelta': expected a number") as err:
        load_preset(bad)
    assert err.value.key == "param-secondpeakdelta" and err.value.path == bad

    bad.write_text(json.dumps({"param-censususize": 8}))
    with pytest.raises(ConfigError, match="param-censususize") as err:
        load_preset(bad)
    assert err.value.key == "param-censususize"
    bad.write_text(json.dumps({"param-leftrightthreshold": -3}))
    with pytest.raises(ConfigError, match="param-leftrightthreshold"):
        load_preset(bad)
    bad.write_text(json.dumps({"aux-param-disparityshift": 2.5}))
    with pytest.raises(ConfigError, match=r"disparityshift.*integer"):
        load_preset(bad)
    # one corrupted byte breaks the JSON: the message names the file and the position
    raw = bytearray(src.encode())
    raw[raw.index(b":")] = ord("#")
    bad.write_bytes(bytes(raw))
    with pytest.raises(ConfigError, match=r"bad\.json: not valid JSON at line 2"):
        load_preset(bad)
    bad.write_text("[1, 2]")
    with pytest.raises(ConfigError, match="JSON object"):
        load_preset(bad)


def test_get_preset():
    assert get_preset("default") is PRESETS["default"]
    assert get_preset("High-Accuracy") is PRESETS["high_accuracy"]
    assert get_preset(PRESETS["default"]) is PRESETS["default"]
    with pytest.raises(ConfigError, match="unknown preset"):
        get_preset("medium_rare")
    with pytest.raises(ConfigError, match="does not exist"):
        get_preset("/nonexistent/preset.json")
    path = _shared("HighResHighAccuracyPreset.json")
    assert get_preset(path).second_peak_thresh == 647


def test_high_accuracy_is_stricter_than_default_on_every_depth_control():
    d, h = PRESETS["default"], PRESETS["high_accuracy"]
    for k in ("score_thresh_a", "median_thresh", "second_peak_thresh", "neighbor_thresh"):
        assert getattr(h, k) > getattr(d, k), k
    assert h.lr_agree_thresh < d.lr_agree_thresh


# --- depth ---------------------------------------------------------------------------------------------


def test_disparity_to_depth_and_clamp():
    fx, b = FX_848_PX, BASELINE_M
    disp = np.array([[0.0, 126.0, 21.507, 2.0], [np.nan, -3.0, 430.14, 1.0]], np.float32)
    depth = disparity_to_depth_m(disp, fx, b, depth_min_m=0.17, depth_max_m=10.0)
    assert depth.dtype == np.float32 and depth.shape == disp.shape
    expected = np.array([[0.0, fx * b / 126.0, fx * b / 21.507, fx * b / 2.0], [0.0, 0.0, 0.0, 0.0]])
    expected[expected > 10.0] = 0.0  # 10.75 m at d = 2 is beyond the clamp; d = 430.14 gives 0.05 m < 0.17
    np.testing.assert_allclose(depth, expected, rtol=1e-6)
    assert depth[0, 1] == pytest.approx(0.1707, abs=1e-4)  # MinZ at 848x480 ~ fx B / 126
    mm = depth_m_to_mm(depth)
    assert mm.dtype == np.uint16
    np.testing.assert_array_equal(mm[0, :3], [0, 171, 1000])
    np.testing.assert_array_equal(depth_m_to_mm(np.array([np.nan, 70.0, 1.0004])), [0, 0, 1000])
    lo, hi = Preset(depth_clamp_min=200, depth_clamp_max=4000).depth_clamp_m
    assert (lo, hi) == pytest.approx((0.2, 4.0))
    with pytest.raises(ValueError):
        disparity_to_depth_m(disp, -1.0, b, 0.1, 1.0)


def test_cost_rounding_up_charges_every_difference():
    from glaresim.stereo.matcher import cost_luts

    census_near, ad_near = cost_luts(PRESETS["default"], 80, "nearest")
    census_up, ad_up = cost_luts(PRESETS["default"], 80, "up")
    assert ad_near[0] == ad_up[0] == 0 and census_near[0] == census_up[0] == 0
    assert ad_near[3] == 0  # lambdaAD 800: 3 grey levels round to nothing
    assert (ad_up[1:] >= 1).all() and (census_up[1:] >= 1).all()
    assert (ad_up.astype(int) - ad_near <= 1).all() and (ad_up >= ad_near).all()
    with pytest.raises(ValueError, match="cost rounding must be one of"):
        cost_luts(PRESETS["default"], 80, "down")


def test_cost_rounding_up_keeps_dark_dot_matches_that_nearest_scores_zero():
    """Dots on a black background (a dark wall lit by the projector, 10-bit, shot + read noise) at an integer
    disparity: both views agree within a few grey levels, which 'nearest' prices at 0, so the winner's score
    is 0 and SCORE_MIN rejects it although the window is textured."""
    rng = np.random.default_rng(0)
    width, height, disparity = 320, 160, 7.0
    tex = DotTexture(width + 40, height, 0.02, 1.5, rng)
    left, right = planar_pair(tex, width, height, disparity)

    def expose(img):
        electrons = rng.poisson(np.clip(img * 1500.0, 0, None)) + rng.normal(0.0, 4.0, img.shape)
        return np.clip(np.rint(np.clip(electrons, 0, 8000) * 1023 / 8000), 0, 1023).astype(np.uint16)

    ir_l, ir_r = expose(left), expose(right)
    sl = np.s_[10 : height - 10, 30 : width - 10]
    out = {}
    for rounding in ("nearest", "up"):
        res = match(ir_l, ir_r, num_disparities=64, cost_rounding=rounding)
        ok = res.disparity_px[sl] > 0
        out[rounding] = ((res.reject_reason[sl] == RejectReason.SCORE_MIN).mean(), ok.mean(),
                         (np.abs(res.disparity_px[sl][ok] - disparity) > 1).mean())
    (zero_n, fill_n, bad_n), (zero_u, fill_u, bad_u) = out["nearest"], out["up"]
    assert zero_n > 0.05  # measured 0.107
    assert zero_u < 0.3 * zero_n  # measured 0.025
    assert fill_u > fill_n + 0.05  # 0.863 -> 0.945
    assert bad_u <= bad_n + 0.002  # the kept matches are right (0.0020 -> 0.0019 beyond 1 px)



def test_census_darker_is_brighter_on_the_negated_pair():
    """'darker' bits are 'brighter' bits of the negated image; AD, texture and sub-pixel steps do not care."""
    rng = np.random.default_rng(2)
    left, right = planar_pair(DotTexture(200, 64, 0.03, 1.2, rng), 160, 64, 5.3)
    ir_l = np.clip(np.rint(left * 1400), 0, 1023).astype(np.uint16)  # dots clip at 1023
    ir_r = np.clip(np.rint(right * 1400), 0, 1023).astype(np.uint16)
    dark = match(ir_l, ir_r, num_disparities=32, cost_rounding="up", census_bit="darker")
    neg = match(1023 - ir_l, 1023 - ir_r, num_disparities=32, cost_rounding="up", census_bit="brighter")
    np.testing.assert_array_equal(dark.reject_reason, neg.reject_reason)
    np.testing.assert_allclose(dark.disparity_px, neg.disparity_px, atol=1e-5)
    bright = match(ir_l, ir_r, num_disparities=32, cost_rounding="up", census_bit="brighter")
    assert not np.array_equal(bright.reject_reason, dark.reject_reason)  # the saturated ties differ
    with pytest.raises(ValueError, match="census_bit must be one of"):
        match(ir_l, ir_r, num_disparities=32, census_bit="equal")


def _lk_reference(ref, other, grad, y, x, d0, direction, half_w, half_h, iters):
    """_refine_row's Lucas-Kanade iteration for one pixel, written out with numpy window sums (float64)."""
    h, w = ref.shape
    xa, n = x - half_w, 2 * half_w + 1
    if xa < 1 or x + half_w > w - 2:
        return d0
    rows = slice(max(y - half_h, 0), min(y + half_h, h - 1) + 1)
    g = grad[rows, xa : xa + n].astype(np.float64)
    den = np.sum(g * g)
    if den <= 1e-6:
        return d0
    g_ref = np.sum(g * ref[rows, xa : xa + n])
    d = d0
    for _ in range(iters):
        pos = x - direction * d
        i0 = int(np.floor(pos))
        if i0 - half_w - 1 < 0 or i0 + half_w + 2 > w - 1:
            return d0
        base = xa + i0 - x
        x1 = np.sum(g * other[rows, base : base + n])
        x2 = np.sum(g * other[rows, base + 1 : base + 1 + n])
        f = pos - i0
        d += direction * ((1.0 - f) * x1 + f * x2 - g_ref) / den
        if abs(d - d0) > 1.0:
            return d0
    return d


@pytest.mark.parametrize("half", [(3, 3), (2, 2), (3, 1)])
def test_lucas_kanade_row_refinement_matches_the_window_sums(half):
    """The 7x7 window's column-stacked 64-float dot products and the generic row sums give the reference
    iteration's disparities, and both refine a 3.3 px shift from its integer start to within 0.05 px."""
    from glaresim.stereo import _kernels
    from glaresim.stereo.matcher import _window_sum, _x_gradient

    half_w, half_h = half
    left, right = _pair(96, 40, 3.3, noise=0.0)
    ref_l, ref_r = left.astype(np.float32), right.astype(np.float32)
    grad_l = _x_gradient(ref_l)
    den_l = _window_sum(grad_l * grad_l, half_w, half_h)
    gref_l = _window_sum(grad_l * ref_l, half_w, half_h)
    w = left.shape[1]
    for y in (0, 1, 20, 39):  # the window clipped at the top and bottom rows, and whole
        d0 = np.full(w, 3.0)
        active = np.ones(w, np.bool_)
        active[::5] = False
        out = np.full(w, -7.0)
        _kernels._refine_row(ref_l, ref_r, grad_l, den_l, gref_l, y, d0, active, 1, half_w, half_h, 3, out)
        expected = np.array([_lk_reference(ref_l, ref_r, grad_l, y, x, 3.0, 1, half_w, half_h, 3) for x in range(w)])
        np.testing.assert_allclose(out[active], expected[active], atol=1e-4)
        assert np.all(out[~active] == -7.0)  # inactive pixels are not written
        interior = active.copy()
        interior[: half_w + 8] = interior[w - half_w - 2 :] = False
        assert np.median(np.abs(out[interior] - 3.3)) < 0.05
