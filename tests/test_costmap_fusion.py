"""fuse_frames on synthetic sequences: every method, ground-truth metrics, output files, CLI."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from glaresim.cli import main
from glaresim.config import CostmapConfig
from glaresim.costmap import (
    METHODS,
    GroundTruthMap,
    fuse_frames,
    map_sets,
    write_fuse_outputs,
)
from glaresim.costmap.synthetic import NoisyReliability, corridor_frames, corridor_ground_truth, oracle_reliability
from glaresim.errors import ConfigError
from glaresim.frame import Intrinsics
from glaresim.mapio import read_map

INTR = Intrinsics.from_hfov(212, 120, 89.2)
INTR_HALF = Intrinsics.from_hfov(424, 240, 89.2)  # half the D435's 848x480: the glare blocks keep their size


@pytest.fixture(scope="module")
def corridor():
    from glaresim.scene.ground_truth import observed_cells

    frames = corridor_frames(40, INTR_HALF, seed=0)
    grid, occ, interior = corridor_ground_truth()
    seen = observed_cells(occ, grid, [f.T_world_from_camera for f in frames], INTR_HALF)
    return frames, GroundTruthMap(grid, occ, interior & seen)


def test_drm_rgf_beats_every_baseline_on_the_glare_corridor(corridor):
    frames, gt = corridor
    rows = {}
    for method in ("naive", "gating", "median", "temporal", "rs-filters"):
        rows[method] = fuse_frames(frames, method, gt=gt).rows[-1]
    drm = fuse_frames(frames, "drm", reliability=NoisyReliability(0.15, seed=1), gt=gt).rows[-1]
    assert rows["naive"]["for"] > 0.01, "the corridor must produce phantom obstacles for naive fusion"
    for method, row in rows.items():
        assert drm["for"] < row["for"], method
        assert drm["fsr"] >= row["fsr"], method


def test_clean_corridor_has_no_false_obstacles_and_walls_are_found(corridor):
    _, gt = corridor
    frames = corridor_frames(40, INTR_HALF, seed=0, glare=False)
    result = fuse_frames(frames, "naive", gt=gt)
    assert result.rows[-1]["for"] == 0.0
    occ_gt, _ = gt.sets(result.spec)
    occ_hat, _ = map_sets(result.costs)
    seen = result.known & occ_gt
    # cells first seen in the last 7 frames cannot be on yet (1 - 0.85^n >= 0.7 needs n >= 8)
    assert np.count_nonzero(occ_hat & seen) >= 0.8 * np.count_nonzero(seen)


def test_outputs_round_trip_through_map_server_rules(corridor, tmp_path):
    frames, gt = corridor
    result = fuse_frames(frames[:12], "drm", reliability=oracle_reliability, gt=gt, snapshot_every=4)
    assert [s[0] for s in result.snapshots] == [0, 4, 8, 11]
    paths = write_fuse_outputs(result, tmp_path)
    assert {p.name for p in paths} >= {"costmap.png", "costmap.yaml", "costmap.pgm", "frames.csv", "timeline.png"}
    raw = read_map(tmp_path / "costmap_raw.yaml")
    from glaresim.mapio import occupancy_from_costs

    np.testing.assert_array_equal(raw.data, occupancy_from_costs(result.costs, result.spec).data)
    rows = list(csv.DictReader((tmp_path / "frames.csv").open()))
    assert len(rows) == 12 and {"for", "fsr", "update_ms"} <= set(rows[0])


def test_method_errors():
    frames = corridor_frames(1, INTR)
    with pytest.raises(ConfigError, match="unknown method 'tsdf'"):
        fuse_frames(frames, "tsdf")
    with pytest.raises(ConfigError, match="needs a reliability source"):
        fuse_frames(frames, "drm")
    with pytest.raises(ConfigError, match=r"outside \[0, 1\]"):
        fuse_frames(frames, "drm", reliability=lambda f: np.full(f.shape, 2.0, np.float32))
    with pytest.raises(ConfigError, match="no frames"):
        fuse_frames([], "naive")
    assert set(METHODS) == {"drm", "naive", "gating", "median", "temporal", "rs-filters", "drm-glass"}


def test_reliability_source_gets_the_previous_frame():
    frames = corridor_frames(3, INTR)
    seen = []

    def source(frame, previous=None):
        seen.append(None if previous is None else previous.meta["frame_index"])
        return np.ones(frame.shape, np.float32)

    fuse_frames(frames, "drm", reliability=source)
    assert seen == [None, 0, 1]


def test_cli_fuse_writes_outputs(tmp_path, capsys):
    assert main(["fuse", "synthetic:corridor-clean", "--method", "naive", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "FOR: 0.0000" in out
    assert (tmp_path / "costmap.yaml").is_file()
    assert main(["fuse", str(tmp_path / "nothing"), "--method", "naive", "--out", str(tmp_path)]) == 2
    assert "input does not exist" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["fuse", str(tmp_path / "empty"), "--method", "naive", "--out", str(tmp_path)]) == 2
    assert "Unrecognised recording folder" in capsys.readouterr().err
    cfg = CostmapConfig()
    assert cfg.cells == 240


def test_rows_report_raw_sensor_and_evidence_figures_separately():
    frames = corridor_frames(2, INTR, seed=4)
    # a reliability that gates exactly the labelled spikes: no spike reaches the map
    result = fuse_frames(frames, "drm", reliability=lambda f: (~f.labels.spike).astype(np.float32))
    row, f = result.rows[-1], frames[-1]
    valid = ~f.labels.hole
    assert row["raw_sr"] == pytest.approx(f.labels.spike.sum() / valid.sum())
    assert row["raw_sr"] > 0
    assert row["evidence_sr"] == 0.0
    assert row["evidence_hr"] == pytest.approx((f.labels.hole | f.labels.spike).mean())
    naive = fuse_frames(frames, "naive").rows[-1]
    assert naive["evidence_hr"] == naive["raw_hr"] and naive["evidence_sr"] == naive["raw_sr"]


def test_ground_truth_sets_inflate_like_the_maps_and_crop_to_the_window():
    from glaresim.grid import GridSpec

    spec = GridSpec((0.0, 0.0), (30, 30), 0.05)
    occ = np.zeros(spec.shape, bool)
    occ[15, 15] = True
    gt = GroundTruthMap(spec, occ)
    local = GridSpec((0.5, 0.25), (20, 40), 0.05)  # offset (10, 5) cells; extends past the gt grid in y
    o, f = gt.sets(local)
    # inscribed radius 0.22 m = 4.4 cells: O_gt is the disc of cells within 4.4 cells of (15, 15)
    ii, jj = np.nonzero(o)
    d = np.hypot(ii + 10 - 15, jj + 5 - 15)
    assert d.max() <= 4.4 and o.sum() == np.count_nonzero(np.hypot(*np.mgrid[-5:6, -5:6]) <= 4.4)
    assert not (o & f).any()
    assert not f[:, 25:].any() and not o[:, 25:].any()  # beyond the gt grid: in neither set
    assert f[:, :25].sum() == 20 * 25 - o.sum()
    costs = np.array([[0, 100, 252, 253, 254, 255]], np.uint8)
    occ_hat, free_hat = map_sets(costs)
    np.testing.assert_array_equal(occ_hat, [[False, False, False, True, True, False]])
    np.testing.assert_array_equal(free_hat, [[True, True, True, False, False, False]])
    with pytest.raises(ValueError, match="shape"):
        GroundTruthMap(spec, occ[:3])
