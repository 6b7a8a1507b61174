"""The TSDF map backend wherever a user meets it: ``CostmapConfig.tsdf``, ``--map`` on glaresim fuse, demo,
validate and reproduce, and the pipeline's ``map`` key, each at tiny sizes and, where a figure is asserted,
against geometry computed here."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from glaresim.cli import main
from glaresim.config import TSDF_WEIGHTINGS, CostmapConfig, TsdfConfig
from glaresim.errors import ConfigError
from glaresim.frame import Intrinsics, robot_camera_pose

REPO = Path(__file__).resolve().parents[1]
SHARED_BAG = REPO.parent / "shared" / "data" / "real" / "librealsense-d435-bag" / "single_depth_color_640x480.bag"

WALL_X_M = 2.01
"""The known wall's plane x = WALL_X_M (inside the cell [2.00, 2.05) of the 0.05 m lattice)."""
CAMERA_HEIGHT_M = 0.5
PITCH_DEG = 10.0


# -- the config --------------------------------------------------------------------------------------------
def test_tsdf_config_lives_in_the_core_and_leaves_hashes_alone() -> None:
    import glaresim.costmap as costmap
    from glaresim.costmap import _tsdf_kernels as tk
    from glaresim.costmap.tsdf import TsdfCostmap
    from glaresim.dataset.format import canonical_json, jsonable

    assert costmap.TsdfConfig is TsdfConfig  # the old import path gives the same class
    assert TSDF_WEIGHTINGS == tuple(tk.WEIGHTING)
    assert "tsdf" not in jsonable(CostmapConfig()) and "backend" not in jsonable(CostmapConfig())
    skip = CostmapConfig(backend="tsdf", tsdf=TsdfConfig(gated="skip"))
    assert jsonable(skip)["tsdf"]["gated"] == "skip" and jsonable(skip)["backend"] == "tsdf"
    assert canonical_json(skip) != canonical_json(CostmapConfig(backend="tsdf"))
    assert TsdfCostmap(skip).tsdf_config.gated == "skip"  # the backend reads CostmapConfig.tsdf
    assert TsdfCostmap(skip, tsdf=TsdfConfig(gated="carve")).tsdf_config.gated == "carve"  # an argument wins
    with pytest.raises(ConfigError, match=r"TsdfConfig\.gated must be one of skip, carve") as err:
        TsdfConfig(gated="ignore")
    assert err.value.key == "gated"


def test_map_choices_are_the_backend_registry(monkeypatch: pytest.MonkeyPatch) -> None:
    from glaresim import cli
    from glaresim.costmap import BACKENDS

    assert cli._MAP_CHOICES == tuple(BACKENDS)
    with pytest.raises(SystemExit) as exit_info:
        main(["fuse", "synthetic:corridor", "--method", "naive", "--out", "x", "--map", "voxels"])
    assert exit_info.value.code == 2


def test_pipeline_map_key(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.syspath_prepend(str(REPO))
    import pipeline
    from pipeline.fuse import fuse_key

    grid, tsdf = pipeline.load_config("tiny"), pipeline.load_config("tiny", map="tsdf")
    assert "map" not in grid.to_dict() and tsdf.to_dict()["map"] == "tsdf"
    assert grid.costmap_config() == CostmapConfig() and tsdf.costmap_config().backend == "tsdf"
    assert fuse_key(grid, "corridor_L0", 10000, "r") != fuse_key(tsdf, "corridor_L0", 10000, "r")
    path = tmp_path / "c.json"
    path.write_text(json.dumps({"map": "tsdf"}))
    assert pipeline.load_config("tiny", path).map == "tsdf"
    path.write_text(json.dumps({"map": "octomap"}))
    with pytest.raises(ConfigError, match="unknown map backend 'octomap'") as err:
        pipeline.load_config("tiny", path)
    assert err.value.path == path


# -- glaresim fuse on a known wall -------------------------------------------------------------------------
def _wall_depth(intr: Intrinsics, T: np.ndarray) -> np.ndarray:
    """(H, W) float32 exact z-depth of the floor z = 0 and the wall x = WALL_X_M seen from pose ``T``."""
    u, v = np.meshgrid(np.arange(intr.width) + 0.0, np.arange(intr.height) + 0.0)
    rays = np.stack([(u - intr.cx_px) / intr.fx_px, (v - intr.cy_px) / intr.fy_px, np.ones_like(u)], -1)
    d = rays @ T[:3, :3].T  # world direction of the ray whose camera z is 1: the ray parameter is z-depth
    c = T[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_wall = np.where(d[..., 0] > 0, (WALL_X_M - c[0]) / d[..., 0], np.inf)
        t_floor = np.where(d[..., 2] < 0, -c[2] / d[..., 2], np.inf)
    return np.minimum(t_wall, t_floor).astype(np.float32)


def _write_tum_wall(folder: Path, frames: int = 4) -> Intrinsics:
    """A TUM RGB-D folder (depth PNGs at 5000 per metre, groundtruth.txt, intrinsics.yaml) of a camera
    driving towards the wall, 0.05 m and 0.2 s per frame, 160x96."""
    intr = Intrinsics.from_hfov(160, 96, 89.2)
    (folder / "depth").mkdir(parents=True)
    (folder / "intrinsics.yaml").write_text(
        f"fx: {intr.fx_px}\nfy: {intr.fy_px}\ncx: {intr.cx_px}\ncy: {intr.cy_px}\nwidth: 160\nheight: 96\n")
    depth_rows, pose_rows = [], []
    for k in range(frames):
        t = 1.0 + 0.2 * k
        T = robot_camera_pose(0.05 * k, 0.0, CAMERA_HEIGHT_M, PITCH_DEG)
        png = np.round(_wall_depth(intr, T) * 5000.0).clip(0, 65535).astype(np.uint16)
        cv2.imwrite(str(folder / "depth" / f"{k}.png"), png)
        depth_rows.append(f"{t:.6f} depth/{k}.png")
        q = Rotation.from_matrix(T[:3, :3]).as_quat()
        pose_rows.append(f"{t:.6f} " + " ".join(f"{x:.9f}" for x in (*T[:3, 3], *q)))
    (folder / "depth.txt").write_text("\n".join(depth_rows) + "\n")
    (folder / "groundtruth.txt").write_text("\n".join(pose_rows) + "\n")
    return intr


@pytest.mark.parametrize("map_name", ["tsdf", "grid"])
def test_fuse_map_marks_the_known_wall_at_its_distance(map_name: str, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    from glaresim.mapio import read_map

    intr = _write_tum_wall(tmp_path / "wall")
    out = tmp_path / "out"
    assert main(["fuse", str(tmp_path / "wall"), "--method", "naive", "--map", map_name, "--out", str(out)]) == 0
    assert f"map: {map_name}" in capsys.readouterr().out
    grid = read_map(out / "costmap_raw.yaml").to_grid()  # (X, Y) raw OccupancyGrid values: 100 = lethal (254)
    res = CostmapConfig().resolution_m
    x0, y0 = read_map(out / "costmap_raw.yaml").origin[:2]
    i, j = np.nonzero(grid == 100)
    assert len(i) > 0
    wall_cell = math.floor((WALL_X_M - x0) / res)  # the lattice cell the wall plane lies in
    # every lethal cell is the wall's: none in front of it (the floor never enters the band), none deeper than
    # the truncation behind it (the TSDF's 'inside' columns; the grid marks the wall's cell alone)
    tau_cells = 0 if map_name == "grid" else math.ceil(TsdfConfig().truncation_m / res)
    assert i.min() == wall_cell and i.max() <= wall_cell + tau_cells
    # the wall's cell row spans the view at the wall: |y| up to x tan(hfov / 2), the last frame's x = 0.15 m
    half_m = (WALL_X_M - 0.15) * intr.width / (2 * intr.fx_px)
    y_centres = y0 + (j[i == wall_cell] + 0.5) * res
    assert y_centres.min() < -0.8 * half_m and y_centres.max() > 0.8 * half_m
    assert len(y_centres) >= 0.8 * (2 * half_m / res)


# -- glaresim demo, validate, reproduce with --map tsdf ----------------------------------------------------
def test_demo_map_tsdf_reports_and_uses_the_tsdf(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from glaresim.costmap import fuse_frames
    from glaresim.demo import run_demo
    from glaresim.sources import scene_ground_truth

    demo = run_demo(tmp_path / "demo", width=80, height=48, frames=1, spp=1, map_backend="tsdf")
    summary = json.loads((tmp_path / "demo" / "summary.json").read_text())
    assert summary["map"] == "tsdf"
    cmap = CostmapConfig(backend="tsdf")
    res = fuse_frames(demo.frames, "naive", cmap, gt=scene_ground_truth(demo.frames, cmap))
    assert summary["methods"]["naive"]["lethal_cells"] == int((res.costs == 254).sum()) > 0
    assert summary["methods"]["naive"]["FOR"] == pytest.approx(res.rows[-1]["for"])
    with pytest.raises(ConfigError, match="unknown map backend 'octomap'"):
        run_demo(tmp_path / "bad", width=80, height=48, frames=1, map_backend="octomap")


def test_validate_shared_bag_map_tsdf(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    if not SHARED_BAG.is_file():
        pytest.skip(f"shared real data absent ({SHARED_BAG})")
    out = tmp_path / "report"
    code = main(["validate", str(SHARED_BAG), "--map", "tsdf", "--out", str(out), "--no-drm", "--subsample", "4",
                 "--camera-height", "0.5", "--pitch", "10", "--synthetic", "builtin:wall_1m",
                 "--synthetic-frames", "1", "--synthetic-size", "80x48", "--methods", "naive,gating"])
    assert code == 0, capsys.readouterr().err
    report = json.loads((out / "report.json").read_text())
    assert report["map"] == "tsdf"
    cm = report["recordings"][SHARED_BAG.name]["costmap"]
    assert cm["map"] == "tsdf" and cm["methods"] == ["naive", "gating"]
    seqs = [s for s in cm["sequences"] if "methods" in s]
    assert seqs  # with the pose given, the costmap runs (without one, the bag's view has no floor to fit)
    for s in seqs:
        assert s["reference_map"]["known_cells"] > 0
        for row in s["methods"].values():
            assert row["for"] is None or 0.0 <= row["for"] <= 1.0


def test_reproduce_map_tsdf_says_which_map(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.syspath_prepend(str(REPO))
    out = tmp_path / "run"
    config = tmp_path / "l0.json"  # one level, one sequence, no trials: the stage chain at its smallest
    config.write_text(json.dumps({"levels": ["L0"], "sequences_per_level": 1, "nav_trials_per_level": 0}))
    code = main(["reproduce", "--out", str(out), "--tiny", "--reliability", "oracle", "--map", "tsdf",
                 "--config", str(config)])
    assert code == 0, capsys.readouterr().err
    meta = json.loads((out / "results.json").read_text())["meta"]
    assert meta["map"] == "tsdf" and meta["config"]["map"] == "tsdf" and meta["runtime"]["map"] == "tsdf"
    assert "--map tsdf" in meta["command"]
    # the fuse stage's figures are the TSDF's: recompute one sequence from the run's cached render
    from pipeline.fuse import evaluate_sequence
    from pipeline.render import load_sequence

    cached = json.loads((out / "cache" / "costmap" / "L0_s10000.json").read_text())
    stored = cached["methods"]["naive"]
    frames = load_sequence(next((out / "cache" / "renders").glob("s10000_*")), "corridor_L0")
    for backend in ("tsdf", "grid"):
        row = evaluate_sequence(frames, "corridor_L0", 10000, ("naive",), None, 1,
                                CostmapConfig(backend=backend))["naive"]
        same = (row["lethal_cells"], row["FSR"]) == (stored["lethal_cells"], pytest.approx(stored["FSR"]))
        assert same == (backend == "tsdf"), (backend, row, stored)

