"""The temporally filtered reference depth (paper Fig. 2a) beside the exact D*: the median function on
hand-made stacks, the emulator's reference on a wall of known distance, its seeds, the emulate CLI, and
datasets that store it (EXR channel, checks, ``dataset stats``)."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from jobs_helpers import TEMPORAL_OFFSET_M, PlaneConfig, temporal_plane_frame

from glaresim import metrics
from glaresim.cli import main
from glaresim.config import SensorConfig
from glaresim.dataset import open_dataset, read_frame_exr, write_frame_exr
from glaresim.dataset.format import jsonable
from glaresim.dataset.stats import dataset_stats, write_stats
from glaresim.errors import ConfigError, DatasetError
from glaresim.jobs import emulator_config, render_dataset, render_frame, with_reference_renders
from glaresim.jobs.runner import job_config_hash
from glaresim.labels import TEMPORAL_REFERENCE_KEY, LabelConfig, temporal_median_reference
from glaresim.render.builtin_scenes import wall_scene
from glaresim.render.emulator import Emulator, EmulatorConfig

NAN = np.nan


# ------------------------------------------------------------------------------------------ the median


def test_median_uses_valid_samples_only() -> None:
    # one pixel per column; 5 samples each. Invalid: 0, NaN, inf, below 0.17 m, above 10 m.
    stack = np.array([
        [1.0, 2.0, 0.0, 3.0, 4.0],
        [9.0, NAN, 0.0, 0.1, 4.2],
        [1.2, 2.2, 0.0, 3.2, 12.0],
        [1.1, np.inf, 5.0, 3.1, 4.1],
        [0.0, 2.1, 0.0, 3.3, 4.3],
    ], np.float32)[:, None, :]
    ref = temporal_median_reference(stack)
    assert ref.shape == (1, 5) and ref.dtype == np.float32
    # col 0: valid 1.0, 9.0, 1.2, 1.1 -> median 1.15; col 1: 2.0, 2.2, 2.1 -> 2.1; col 2: one valid of 5 < 3 -> 0;
    # col 3: 3.0, 3.2, 3.1, 3.3 (0.1 m is below the range) -> 3.15; col 4: 4.0, 4.2, 4.1, 4.3 -> 4.15
    np.testing.assert_allclose(ref[0], [1.15, 2.1, 0.0, 3.15, 4.15], rtol=1e-6)


def test_coverage_rule_is_ceil_of_the_fraction() -> None:
    n = 4
    stack = np.zeros((n, 1, 5), np.float32)
    for col, valid in enumerate(range(5)):  # column c has c valid samples, all 2.0 m
        stack[:valid, 0, col] = 2.0
    np.testing.assert_array_equal(temporal_median_reference(stack)[0], [0, 0, 2, 2, 2])  # ceil(0.5 * 4) = 2
    np.testing.assert_array_equal(temporal_median_reference(stack, 1.0)[0], [0, 0, 0, 0, 2])
    np.testing.assert_array_equal(temporal_median_reference(stack, 0.0)[0], [0, 2, 2, 2, 2])  # still >= 1 sample
    np.testing.assert_array_equal(temporal_median_reference(stack, 0.51)[0], [0, 0, 0, 2, 2])  # ceil(2.04) = 3
    ten = np.zeros((10, 1, 2), np.float32)
    ten[:3, 0, 0] = 2.0  # 3 of 10: exactly 0.3 * 10 (3.0000000000000004 in floating point)
    ten[:2, 0, 1] = 2.0
    np.testing.assert_array_equal(temporal_median_reference(ten, 0.3)[0], [2, 0])


def test_one_render_and_range_from_the_config() -> None:
    one = np.array([[[0.0, 0.5, 2.0, NAN]]], np.float32)
    np.testing.assert_array_equal(temporal_median_reference(one)[0], [0.0, 0.5, 2.0, 0.0])
    narrow = LabelConfig(depth_min_m=1.0, depth_max_m=3.0)
    np.testing.assert_array_equal(temporal_median_reference(one, config=narrow)[0], [0.0, 0.0, 2.0, 0.0])


@pytest.mark.parametrize("shape", [(4, 5), (2, 3, 4, 5), (0, 4, 5)])
def test_bad_shapes_name_the_shape(shape: tuple[int, ...]) -> None:
    with pytest.raises(ValueError, match=r"depths_m .*got shape " + re.escape(str(shape))):
        temporal_median_reference(np.zeros(shape, np.float32))


def test_bad_fraction_is_refused() -> None:
    with pytest.raises(ValueError, match=r"min_valid_fraction must be in \[0, 1\], got 1.5"):
        temporal_median_reference(np.ones((2, 3, 3), np.float32), 1.5)


# ------------------------------------------------------------------------------------------ configs


def test_reference_renders_is_validated_and_hash_neutral_at_zero() -> None:
    with pytest.raises(ConfigError, match="reference_renders must be an integer >= 0, got -1"):
        EmulatorConfig(reference_renders=-1)
    base = emulator_config(64, 48)
    assert "reference_renders" not in jsonable(base)  # so jobs made before the option keep their hash
    with_ref = emulator_config(64, 48, reference_renders=3)
    assert with_ref.reference_renders == 3 and jsonable(with_ref)["reference_renders"] == 3
    producer = "glaresim.jobs:render_frame"
    assert job_config_hash(with_ref, producer) != job_config_hash(base, producer)
    assert with_reference_renders(base, 0) is base
    with pytest.raises(ConfigError, match="PlaneConfig has none"):
        with_reference_renders(PlaneConfig(), 2)


# ------------------------------------------------------------------------------------------ datasets


def _temporal_dataset(root: Path) -> Path:
    render_dataset(["plane", "gloss"], root, 3, PlaneConfig(noise_m=0.0), seed=1, shard_size=2, workers=0,
                   producer="jobs_helpers:temporal_plane_frame", progress="off")
    return root


def test_stats_against_the_temporal_reference_known_answers(tmp_path: Path) -> None:
    root = _temporal_dataset(tmp_path / "ds")
    cfg = PlaneConfig()
    pixels = cfg.width * cfg.height
    holes = (cfg.height // 4) * (cfg.width // 4)
    valid = pixels - holes
    with_ref = valid - 24  # the unknown 4 x 6 patch is never a hole
    stats = dataset_stats(root)
    for s in stats.levels.values():
        assert s.frames == s.frames_temporal == 3
        # exact figures unchanged: the +0.5 m patch is a spike against D*
        assert s.spike_rate == pytest.approx(24 / valid)
        assert s.hole_rate_temporal == pytest.approx(holes / pixels) == s.hole_rate
        # against the temporal reference: the spike patch is in it, the offset patch is off by 0.2 m
        assert s.spike_rate_temporal == pytest.approx(24 / with_ref)
        assert s.rmse_m_temporal == pytest.approx(math.sqrt(24 * TEMPORAL_OFFSET_M**2 / with_ref), rel=1e-5)
        assert s.reference_coverage_temporal == pytest.approx(1 - 24 / pixels)
    summary = json.loads((write_stats(stats, tmp_path / "stats")[-1]).read_text())
    assert summary["L1"]["spike_rate_temporal"] == pytest.approx(24 / with_ref)
    assert {"hole_rate_temporal", "rmse_m_temporal", "frames_temporal"} <= set(summary["L0"])
    table = stats.table()
    assert "SR_t %" in table[0] and f"{100 * 24 / with_ref:7.2f}" in table[1]


def test_stats_without_the_reference_have_no_temporal_keys(tmp_path: Path) -> None:
    root = tmp_path / "plain"
    render_dataset(["plane"], root, 1, PlaneConfig(noise_m=0.0), seed=1, workers=0,
                   producer="jobs_helpers:plane_frame", progress="off")
    stats = dataset_stats(root)
    summary = json.loads((write_stats(stats, tmp_path / "stats")[-1]).read_text())
    assert not [k for k in summary["L0"] if k.endswith("_temporal")]
    assert "SR_t" not in stats.table()[0]


def test_reference_channel_round_trips_and_bad_data_names_the_file(tmp_path: Path) -> None:
    import OpenEXR

    frame = temporal_plane_frame("plane", 0, 2, PlaneConfig())
    path = tmp_path / "f.exr"
    write_frame_exr(path, frame)
    back = read_frame_exr(path)
    np.testing.assert_array_equal(back.extras[TEMPORAL_REFERENCE_KEY], frame.extras[TEMPORAL_REFERENCE_KEY])
    assert back.extras[TEMPORAL_REFERENCE_KEY].dtype == np.float32

    bad = dataclasses.replace(frame, extras={**frame.extras, TEMPORAL_REFERENCE_KEY: np.full(frame.shape, NAN,
                                                                                             np.float32)})
    with pytest.raises(DatasetError, match=r"bad\.exr.*depth_ref_temporal_m.*NaN, inf or negative"):
        write_frame_exr(tmp_path / "bad.exr", bad)

    def rewrite(name: str, change) -> Path:
        exr = OpenEXR.File(str(path), separate_channels=True)
        channels = {k: np.array(c.pixels) for k, c in exr.channels().items()}
        change(channels)
        header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage,
                  "glaresim.frame": exr.header()["glaresim.frame"]}
        out = tmp_path / name
        OpenEXR.File(header, channels).write(str(out))
        return out

    negative = rewrite("negative.exr", lambda ch: ch["extras.depth_ref_temporal_m"].__setitem__((0, 0), -1.0))
    with pytest.raises(DatasetError, match=r"negative\.exr.*1 NaN, inf or negative pixels"):
        read_frame_exr(negative)
    missing = rewrite("missing.exr", lambda ch: ch.pop("extras.depth_ref_temporal_m"))
    with pytest.raises(DatasetError, match=r"missing\.exr.*channel 'extras\.depth_ref_temporal_m' is missing"):
        read_frame_exr(missing)


# --------------------------------------------------------------------------------- the emulator (renders)

WALL_M = 2.0


def _central(a: np.ndarray) -> np.ndarray:
    h, w = a.shape[-2:]
    return a[..., h // 10: h - h // 10, w // 10: w - w // 10]


@pytest.mark.slow
def test_wall_reference_is_the_distance() -> None:
    sensor = SensorConfig(width=424, height=240)
    frame = Emulator(wall_scene(WALL_M), EmulatorConfig(sensor=sensor, render_rgb=False,
                                                        reference_renders=5)).frame(seed=3)
    ref = frame.extras[TEMPORAL_REFERENCE_KEY]
    assert ref.shape == frame.shape and ref.dtype == np.float32
    assert frame.meta["temporal_reference_renders"] == 5
    c = _central(ref)
    assert (c > 0).mean() >= 0.95
    assert abs(float(np.median(c[c > 0])) - WALL_M) <= 0.01 * WALL_M  # no bias beyond 1 %
    # The median removes the render-to-render noise, not the matcher's fixed sub-pixel error (the dots are
    # the same every render): 1 % of 2 m is 0.054 px of disparity at 424x240 (fx 215 px), where the
    # reference holds it on 72 % of the central pixels (96 % at 848x480). The same disparity error, 1 % at
    # 848x480, is 2 % here (dz = z^2 / (fx B) dd).
    tol_m = 0.01 * WALL_M * (848 / sensor.width)
    within = float((np.abs(c - WALL_M) <= tol_m).mean())
    assert within >= 0.90, f"{within:.1%} of the central pixels within {tol_m * 100:.0f} cm of {WALL_M} m"
    sr_exact = metrics.spike_rate(frame.depth_m, frame.depth_gt_m)
    sr_temporal = metrics.spike_rate(frame.depth_m, ref)
    assert sr_temporal <= sr_exact + 0.005, (sr_temporal, sr_exact)


@pytest.mark.slow
def test_reference_is_deterministic_and_has_its_own_seeds() -> None:
    def make(renders: int):
        config = EmulatorConfig(sensor=SensorConfig(width=160, height=96), render_rgb=False,
                                reference_renders=renders)
        return Emulator(wall_scene(1.5), config)

    a, b = make(2).frame(seed=5, frame_index=1), make(2).frame(seed=5, frame_index=1)
    assert a.extras[TEMPORAL_REFERENCE_KEY].tobytes() == b.extras[TEMPORAL_REFERENCE_KEY].tobytes()
    plain_em = make(0)
    plain = plain_em.frame(seed=5, frame_index=1)
    assert TEMPORAL_REFERENCE_KEY not in plain.extras and "temporal_reference_renders" not in plain.meta
    # the reference leaves the frame's own measurement alone
    assert plain.depth_m.tobytes() == a.depth_m.tobytes() and plain.ir_left.tobytes() == a.ir_left.tobytes()
    # one render's reference is one measurement, with seeds that are not the frame's
    one = plain_em.temporal_reference(renders=1, seed=5, frame_index=1)
    assert one.tobytes() == plain_em.temporal_reference(renders=1, seed=5, frame_index=1).tobytes()
    assert (one != plain.depth_m).mean() > 0.01
    assert (one != plain_em.temporal_reference(renders=1, seed=5, frame_index=2)).mean() > 0.01
    with pytest.raises(ConfigError, match="renders >= 1, got 0"):
        plain_em.temporal_reference(renders=0)
    # the measurements are the reference's inputs: the first is the one-render reference, their median the
    # reference, and each is a new noise realisation
    many = plain_em.measurements(renders=3, seed=5, frame_index=1)
    assert many.shape == (3, *plain.shape) and many.dtype == np.float32
    assert many[0].tobytes() == one.tobytes()
    ref3 = plain_em.temporal_reference(renders=3, seed=5, frame_index=1)
    assert temporal_median_reference(many).tobytes() == ref3.tobytes()
    assert (many[1] != many[2]).mean() > 0.01
    with pytest.raises(ConfigError, match="renders >= 1, got 0"):
        plain_em.measurements(renders=0)


@pytest.mark.slow
def test_emulate_cli_writes_the_temporal_reference(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "emu"
    assert main(["emulate", "builtin:wall", "--width", "160", "--height", "96", "--out", str(out),
                 "--reference-renders", "2"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    temporal = summary["temporal_reference"]
    assert set(temporal) == {"renders", "hole_rate", "spike_rate", "rmse_m", "reference_coverage"}
    assert temporal["renders"] == 2 and 0.5 < temporal["reference_coverage"] <= 1.0
    assert temporal["hole_rate"] == pytest.approx(summary["hole_rate"])  # HR does not depend on the reference
    for key in ("hole_rate", "spike_rate", "rmse_m", "by_material"):  # the exact-reference keys stay
        assert key in summary
    import OpenEXR

    z = np.asarray(OpenEXR.File(str(out / "depth_ref_temporal.exr")).channels()["Z"].pixels)
    assert z.shape == (96, 160) and float((z > 0).mean()) == pytest.approx(temporal["reference_coverage"])
    printed = capsys.readouterr().out
    assert "against the temporal reference (2 renders" in printed and printed.count("spike_rate:") == 2


@pytest.mark.slow
def test_render_job_stores_the_reference_and_stats_report_it(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    assert main(["render", "plane", "--frames", "1", "--out", str(root), "--width", "106", "--height", "60",
                 "--spp", "1", "--reference-renders", "2", "--workers", "0", "--progress", "off"]) == 0
    ds = open_dataset(root)
    assert ds.info["config"]["reference_renders"] == 2
    frame = ds[0]
    ref = frame.extras[TEMPORAL_REFERENCE_KEY]
    direct = render_frame("plane", 0, 0, emulator_config(106, 60, 1, reference_renders=2))
    np.testing.assert_array_equal(ref, direct.extras[TEMPORAL_REFERENCE_KEY])  # float32 channel: exact
    assert main(["dataset", "stats", str(root)]) == 0
    summary = json.loads((root / "stats" / "stats.json").read_text())
    level = summary[next(iter(summary))]
    assert level["frames_temporal"] == 1
    assert level["spike_rate_temporal"] == pytest.approx(metrics.spike_rate(frame.depth_m, ref))
    assert level["rmse_m_temporal"] == pytest.approx(metrics.rmse_m(frame.depth_m, ref), rel=1e-6)
    assert level["reference_coverage_temporal"] == pytest.approx(float((ref > 0).mean()))
