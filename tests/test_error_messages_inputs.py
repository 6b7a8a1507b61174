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
from glaresim.real import ReferenceConfig, with_reference
from glaresim.real.sync import pair_nearest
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


# -- drm: the weight file's calibration, refinement and config, evaluation options, DRMDataset ----------------------
def _drm(name: str):
    pytest.importorskip("torch")
    import importlib

    return importlib.import_module(f"glaresim.drm.{name}")


ONE_KNOT = {"x": [0.1], "y": [0.5]}
CALIBRATION_CASES = [
    ({"x": [[0.1]], "y": [0.5]}, "x", "calibration key 'x' must be a flat list of numbers, got shape (1, 1)"),
    ({"x": ["a"], "y": [0.5]}, "x", "calibration key 'x' must be a list of numbers (could not convert string to "
                                    "float: 'a')"),
    ({"x": [0.1, 0.5], "y": [0.5]}, "y", "calibration needs as many 'y' as 'x' knots, at least one; got 2 and 1"),
    ({"x": [0.1, 1.5], "y": [0.5, 0.6]}, "x", "calibration key 'x' must hold finite numbers in [0, 1], got "
                                              "[0.1, 1.5]"),
    ({"x": [0.5, 0.1], "y": [0.5, 0.6]}, "x", "calibration key 'x' must increase strictly, got [0.5, 0.1]"),
    ({"x": [0.1, 0.5], "y": [0.9, 0.2]}, "y", "calibration key 'y' must not decrease (the map is monotone), got "
                                              "[0.9, 0.2]"),
    ({"x": [0.1], "y": [0.5], "fit": [1]}, "fit", "calibration key 'fit' must be a dict, got list"),
    ({"x": [0.1], "y": [0.5], "by_width": [1]}, "by_width", "calibration key 'by_width' must be a JSON object, "
                                                            "got list"),
    ({"x": [0.1], "y": [0.5], "by_width": {"wide": {"x": [0.1], "y": [0.5]}}}, "by_width",
     "calibration key 'by_width' needs widths in pixels (integers >= 1), got 'wide'"),
    ({"x": [0.1], "y": [0.5], "by_width": {"424": {**ONE_KNOT, "by_width": {"8": ONE_KNOT}}}},
     "by_width", "calibration 'by_width' entry 424 must be a calibration without maps of its own"),
    ({"x": [0.1]}, "y", "calibration has no 'y' knots"),
]


@pytest.mark.parametrize(("data", "key", "message"), CALIBRATION_CASES)
def test_calibration_from_dict_names_the_key(data: dict, key: str, message: str) -> None:
    calibrate = _drm("calibrate")
    with pytest.raises(ConfigError, match=rf"^key '{key}': {re.escape(message)}$") as info:
        calibrate.ReliabilityCalibration.from_dict(data)
    assert info.value.key == key


def test_calibration_that_is_not_an_object_and_its_arguments() -> None:
    calibrate = _drm("calibrate")
    with pytest.raises(ConfigError, match=r"^calibration must be a JSON object with 'x' and 'y' knots, got list$"):
        calibrate.ReliabilityCalibration.from_dict([0.1])
    with pytest.raises(ConfigError, match=r"^key 'by_width': calibration key 'by_width' must be a dict, got list$"):
        calibrate.ReliabilityCalibration(x=(0.1,), y=(0.5,), by_width=[1])
    with pytest.raises(ConfigError, match=r"^key 'bins': bins must be >= 1, got 0$"):
        calibrate.ReliabilityHistogram(0)
    r = np.full(4, 0.5)
    with pytest.raises(ConfigError, match=r"^key 'max_knots': max_knots must be >= 2 and fit_bins >= 1, got 1 and 10$"):
        calibrate.fit_calibration(r, r, max_knots=1, fit_bins=10)
    with pytest.raises(ConfigError, match=r"^key 'fit_bins': max_knots must be >= 2 and fit_bins >= 1, got 4 and 0$"):
        calibrate.fit_calibration(r, r, max_knots=4, fit_bins=0)


@pytest.mark.parametrize(("fields", "key", "message"), [
    ({"windows_px": (5, 4)}, "windows_px", "NativeRefinement.windows_px must be odd sizes >= 3, got (5, 4)"),
    ({"residual_weights": (0.0,)}, "residual_weights",
     "NativeRefinement needs one residual weight per window, got 1 for 3 windows"),
    ({"table_pairs": ((0, 1),)}, "table_bins",
     "NativeRefinement has table_ranges, table_pairs or tables but table_bins 0"),
    ({"table_bins": 300}, "table_bins", "NativeRefinement.table_bins must be 0 or 2-256, got 300"),
    ({"table_bins": 2, "table_ranges": ((0.0, 1.0),)}, "table_ranges",
     "NativeRefinement.table_ranges must be 5 finite (lo, hi) with lo < hi, got ((0.0, 1.0),)"),
    ({"table_bins": 2, "table_ranges": ((0.0, 1.0),) * 5}, "tables",
     "NativeRefinement needs one table per pair, at least one; got 0 tables for 0 pairs"),
    ({"table_bins": 2, "table_ranges": ((0.0, 1.0),) * 5, "table_pairs": ((1, 1),), "tables": ((0.0,) * 4,)},
     "table_pairs", "NativeRefinement.table_pairs must be (p, q) with 0 <= p < q < 5, got (1, 1)"),
    ({"table_bins": 2, "table_ranges": ((0.0, 1.0),) * 5, "table_pairs": ((0, 1),), "tables": ((0.0,) * 3,)},
     "tables", "NativeRefinement tables must hold 4 finite values each"),
], ids=["windows", "residual weights", "tables without bins", "bins", "ranges", "no pairs", "pair", "table size"])
def test_native_refinement_fields(fields: dict, key: str, message: str) -> None:
    refine = _drm("refine")
    with pytest.raises(ConfigError, match=rf"^key '{key}': {re.escape(message)}$"):
        refine.NativeRefinement(**fields)


def test_native_refinement_weights_must_be_finite() -> None:
    refine = _drm("refine")
    with pytest.raises(ConfigError, match=r"^NativeRefinement weights must be finite, got \[nan, 1\.0, 0\.0, "):
        refine.NativeRefinement(bias=float("nan"))


@pytest.mark.parametrize(("fields", "key", "message"), [
    ({"decoder_channels": (96, 64)}, "decoder_channels",
     "DRMConfig needs one decoder block per encoder block, got 4 encoder and 2 decoder channels"),
    ({"input_hw": (240, 330)}, "input_hw", "DRMConfig.input_hw must be two positive multiples of 16, got (240, 330)"),
    ({"in_channels": 4}, "in_channels", "DRMConfig.in_channels must be 5 (RGB, depth, |delta depth|), got 4"),
])
def test_drm_config_fields(fields: dict, key: str, message: str) -> None:
    model = _drm("model")
    with pytest.raises(ConfigError, match=rf"^key '{key}': {re.escape(message)}$"):
        model.DRMConfig(**fields)


def test_evaluation_options() -> None:
    evaluate = _drm("evaluate")
    with pytest.raises(ConfigError, match=r"^key 'prior': prior must be >= 0, got -1\.0$"):
        evaluate.realisation_frequency_reliability(np.zeros((2, 2, 2), bool), np.ones((2, 2, 2), bool), prior=-1.0)
    with pytest.raises(ConfigError, match=r"^key 'depth_bands_m': depth_bands_m must increase, got \[2\.0, 1\.0\]$"):
        evaluate.evaluate_reliability([], lambda item: item, depth_bands_m=[2.0, 1.0])


def test_drm_dataset_size(tmp_path) -> None:
    pytest.importorskip("torch")
    from jobs_helpers import plane_dataset

    from glaresim.dataset import DRMDataset

    root = plane_dataset(tmp_path / "d", scenes=("plane",), frames=1)
    with pytest.raises(ConfigError, match=r"^key 'size': size must be \(width, height\) with positive entries, "
                                          r"got \(32, 0\)$"):
        DRMDataset(root, size=(32, 0))


# -- real and sim2real: reader options, frames without the reference they need ---------------------------------
def _real_frame(meta: dict, shape: tuple[int, int] = (4, 5)):
    from glaresim.frame import Frame, Intrinsics

    h, w = shape
    return Frame(np.full(shape, 2.0, np.float32), Intrinsics(10.0, 10.0, w / 2, h / 2, w, h), meta=meta)


REC = {"source": "/data/rec.bag", "frame_index": 7}


@pytest.mark.parametrize(("make", "key", "message"), [
    (lambda: ReferenceConfig(radius=-1), "radius",
     "ReferenceConfig needs radius >= 0, min_observations >= 1, max_spread_rel > 0, got -1, 3, 0.03"),
    (lambda: ReferenceConfig(min_observations=0), "min_observations",
     "ReferenceConfig needs radius >= 0, min_observations >= 1, max_spread_rel > 0, got 5, 0, 0.03"),
    (lambda: ReferenceConfig(max_spread_rel=0.0), "max_spread_rel",
     "ReferenceConfig needs radius >= 0, min_observations >= 1, max_spread_rel > 0, got 5, 3, 0.0"),
    (lambda: list(with_reference([], mode="opaque")), "mode",
     "mode must be 'auto', 'recording' or 'temporal', got 'opaque'"),
    (lambda: list(pair_nearest([], "depth", ["rgb"], -1)), "tolerance_ns", "tolerance_ns must be >= 0, got -1"),
], ids=["radius", "observations", "spread", "mode", "tolerance"])
def test_real_options(make, key: str, message: str) -> None:
    cls, pattern = _config_error(key, message)
    with pytest.raises(cls, match=pattern):
        make()


def test_align_interpolation() -> None:
    from glaresim.frame import Intrinsics
    from glaresim.real import align_color_to_depth

    intr = Intrinsics(10.0, 10.0, 2.5, 2.0, 5, 4)
    cls, pattern = _config_error("interpolation", "interpolation must be one of ('nearest', 'bilinear'), got 'cubic'")
    with pytest.raises(cls, match=pattern):
        align_color_to_depth(np.zeros((4, 5, 3), np.uint8), intr, np.ones((4, 5), np.float32), intr, np.eye(4),
                             interpolation="cubic")


def test_frames_without_a_reference_name_the_recording_and_the_frame() -> None:
    from glaresim.errors import ReaderError
    from glaresim.real import frame_stats, temporal_reference
    from glaresim.sim2real.sensor import SensorAccumulator

    where = r"^/data/rec\.bag: frame 7: "
    with pytest.raises(ReaderError, match=where + re.escape("the frame has no reference depth of the recording "
                                                            "(depth_gt_m), which mode 'recording' needs") + "$"):
        list(with_reference([_real_frame(REC)], mode="recording"))
    with pytest.raises(ReaderError, match=where + re.escape("the frame has no reference depth (depth_gt_m); see "
                                                            "with_reference") + "$") as info:
        frame_stats(_real_frame(REC))
    assert (str(info.value.path), info.value.frame) == ("/data/rec.bag", 7)
    with pytest.raises(ReaderError, match=where + "the frame has no reference depth; see with_reference$"):
        SensorAccumulator().add(_real_frame(REC))
    window = [_real_frame(REC), _real_frame({"source": "/data/rec.bag", "frame_index": 8}, shape=(4, 6))]
    with pytest.raises(ReaderError, match=r"^/data/rec\.bag: frame 8: depth of shape \(4, 6\) at window position 1 "
                                          r"does not match frame t's \(4, 5\)$"):
        temporal_reference(window, 0, ReferenceConfig(use_poses=False))
    # a frame without source or index still says what is wrong
    with pytest.raises(ReaderError, match=r"^the frame has no reference depth \(depth_gt_m\); see with_reference$"):
        frame_stats(_real_frame({}))


def test_reliability_of_a_frame_without_labels() -> None:
    pytest.importorskip("torch")
    from glaresim.errors import ReaderError
    from glaresim.sim2real.reliability import ReliabilityAccumulator, heuristic_reliability

    where = r"^/data/rec\.bag: frame 7: the frame has no labels; see with_reference$"
    with pytest.raises(ReaderError, match=where):
        heuristic_reliability(_real_frame(REC))
    with pytest.raises(ReaderError, match=where):
        ReliabilityAccumulator().add(_real_frame(REC), {})


def test_a_zero_quaternion_in_tf_static_names_the_bag_and_the_topic(tmp_path) -> None:
    pytest.importorskip("rosbags")
    from real_helpers import scene, write_bag

    from glaresim.errors import ReaderError
    from glaresim.real import open_recording

    msgs = scene(False, depth_topic="/camera/camera/depth/image_rect_raw", color_topic="/camera/camera/color/image_raw",
                 extrinsics="tf_static")
    (tf,) = [m for m in msgs if m.topic == "/tf_static"]
    rotation = tf.msg.transforms[1].transform.rotation  # camera_link -> camera_color_optical_frame
    rotation.x = rotation.y = rotation.z = rotation.w = 0.0
    path = write_bag(tmp_path / "bag_db3", "db3", msgs)
    msg = (f"{path}: key '/tf_static': frame 0: The transform 'camera_link' -> 'camera_color_optical_frame' is not "
           "rigid: quaternion (x, y, z, w) = (0.0, 0.0, 0.0, 0.0) cannot be normalised.")
    with pytest.raises(ReaderError, match=rf"^{re.escape(msg)}$"), open_recording(path):
        pass


def test_a_latency_report_that_is_not_one() -> None:
    card = _drm("card")
    msg = ("x.json is not a benchmarks/bench_drm.py --json report (schema 'glaresim.eval/1', expected "
           "'glaresim.bench_drm/1')")
    with pytest.raises(ConfigError, match=rf"^{re.escape(msg)}$"):
        card.check_latency_report({"schema": "glaresim.eval/1"}, "x.json")
    bad = {"schema": card.LATENCY_SCHEMA, "sections": [{"title": "Whole call", "rows": [{"name": "torch"}]}]}
    with pytest.raises(ConfigError, match=r"^x\.json: a row of section 'Whole call' lacks name/median_ms/p90_ms/"
                                          r"ratio$"):
        card.check_latency_report(bad, "x.json")


@pytest.mark.parametrize("reader", ["RosBagReader", "RealSenseBagReader"])
def test_a_non_rigid_extrinsics_option_is_a_config_error(tmp_path, reader: str) -> None:
    import glaresim.real

    reflection = np.diag([1.0, 1.0, -1.0, 1.0])
    msg = "T_color_from_depth is not rigid: its 3x3 block is not a rotation (R^T R != I or det != 1)"
    with pytest.raises(ConfigError, match=rf"^key 'T_color_from_depth': {re.escape(msg)}$"):
        getattr(glaresim.real, reader)(tmp_path / "rec.bag", T_color_from_depth=reflection)


def test_a_user_scene_pose_that_is_not_rigid_names_its_index(tmp_path) -> None:
    trimesh = pytest.importorskip("trimesh")
    from glaresim.errors import SceneError
    from glaresim.scene import load_user_mesh

    path = tmp_path / "wall.obj"
    trimesh.creation.box(bounds=[[2.0, -3.0, 0.0], [2.2, 3.0, 2.5]]).export(path)
    msg = "T_world_from_camera is not rigid: its 3x3 block is not a rotation (R^T R != I or det != 1)"
    with pytest.raises(SceneError, match=rf"^key 'poses': frame 1: {re.escape(msg)}$"):
        load_user_mesh(path, poses=[np.eye(4), np.diag([2.0, 1.0, 1.0, 1.0])])
