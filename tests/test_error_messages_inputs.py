"""The user-facing errors issue 44 turned from bare ``ValueError`` into the error root's classes, each matched.

What a user's config, argument, preset file, weight-file metadata or recording can trigger raises a
``glaresim.errors`` class that says where (``key``, ``path``, ``frame``); every one here is made to happen
with the one thing wrong and its whole message matched. ``ConfigError`` is also a ``ValueError``, so the
callers that caught ``ValueError`` before still do (checked once below).
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from glaresim.errors import ConfigError, GlaresimError
from glaresim.grid import GridSpec
from glaresim.labels import temporal_median_reference
from glaresim.metrics import auprc, obstacle_recall
from glaresim.stereo.depth import disparity_to_depth_m
from glaresim.stereo.matcher import cost_luts, match
from glaresim.stereo.preset import PRESETS, Preset, load_preset


def _config_error(key: str, message: str) -> tuple[type[ConfigError], str]:
    return ConfigError, rf"^key '{key}': {re.escape(message)}$"


# -- core: grid, labels, metrics -------------------------------------------------------------------------------
@pytest.mark.parametrize(("make", "key", "message"), [
    (lambda: GridSpec((0.0, 0.0), (4, 4), resolution_m=0.0), "resolution_m",
     "GridSpec resolution_m must be positive, got 0.0"),
    (lambda: GridSpec((0.0, 0.0), (4, 0)), "shape", "GridSpec shape must be two positive ints, got (4, 0)"),
    (lambda: temporal_median_reference(np.ones((3, 2, 2), np.float32), min_valid_fraction=1.5),
     "min_valid_fraction", "min_valid_fraction must be in [0, 1], got 1.5"),
    (lambda: auprc(np.ones((2, 2)), np.ones((2, 2)), positive="valid"), "positive",
     "positive must be 'reliable' or 'unreliable', got 'valid'"),
    (lambda: obstacle_recall(np.ones((2, 2), bool), np.ones((2, 2), bool), tolerance_cells=-1), "tolerance_cells",
     "tolerance_cells must be >= 0, got -1"),
], ids=["grid resolution", "grid shape", "temporal fraction", "auprc positive", "recall tolerance"])
def test_core_arguments(make, key: str, message: str) -> None:
    cls, pattern = _config_error(key, message)
    with pytest.raises(cls, match=pattern):
        make()


def test_a_config_error_is_still_a_value_error() -> None:
    with pytest.raises(ValueError, match="GridSpec resolution_m must be positive"):
        GridSpec((0.0, 0.0), (4, 4), resolution_m=-1.0)
    assert issubclass(ConfigError, GlaresimError)


# -- stereo: matcher options, depth conversion, presets ----------------------------------------------------------
IR = np.zeros((8, 16), np.uint8)


@pytest.mark.parametrize(("make", "key", "message"), [
    (lambda: cost_luts(PRESETS["default"], 24, rounding="down"), "cost_rounding",
     "cost rounding must be one of ('nearest', 'up'), got 'down'"),
    (lambda: match(IR, IR, num_disparities=2), "num_disparities",
     "num_disparities must be an integer in 3..4096, got 2"),
    (lambda: match(IR, IR, census_bit="equal"), "census_bit",
     "census_bit must be one of ('brighter', 'darker'), got 'equal'"),
    (lambda: disparity_to_depth_m(np.ones((2, 2)), 0.0, 0.05, 0.1, 10.0), "fx_px",
     "fx_px and baseline_m must be positive, got 0.0, 0.05"),
    (lambda: disparity_to_depth_m(np.ones((2, 2)), 400.0, -0.05, 0.1, 10.0), "baseline_m",
     "fx_px and baseline_m must be positive, got 400.0, -0.05"),
    (lambda: disparity_to_depth_m(np.ones((2, 2)), 400.0, 0.05, 11.0, 10.0), "depth_min_m",
     "need 0 <= depth_min_m <= depth_max_m, got 11.0, 10.0"),
], ids=["cost rounding", "num disparities", "census bit", "fx", "baseline", "depth range"])
def test_stereo_options(make, key: str, message: str) -> None:
    cls, pattern = _config_error(key, message)
    with pytest.raises(cls, match=pattern):
        make()


@pytest.mark.parametrize(("field", "value", "message"), [
    ("census_width", 4, "Preset.census_width must be odd and in 1..9, got 4"),
    ("median_thresh", -1.0, "Preset.median_thresh must be finite and >= 0, got -1.0"),
    ("lambda_ad", 0.0, "Preset lambdas must be > 0, got 26.0, 0.0"),
    ("penalty_k2", 20000.0, "Preset penalties must be <= 16383, got 60.0, 20000.0"),
    ("depth_units_um", 0, "Preset.depth_units_um must be > 0, got 0"),
])
def test_preset_fields(field: str, value: float, message: str) -> None:
    with pytest.raises(ConfigError, match=rf"^key '{field}': {re.escape(message)}$"):
        Preset(**{field: value})


def test_a_preset_file_names_the_file_and_its_json_key(tmp_path) -> None:
    path = tmp_path / "bad.json"
    path.write_text('{"param-censususize": "4"}', encoding="utf-8")
    msg = f"{path}: key 'param-censususize': invalid value '4': Preset.census_width must be odd and in 1..9, got 4"
    with pytest.raises(ConfigError, match=rf"^{re.escape(msg)}$"):
        load_preset(path)
