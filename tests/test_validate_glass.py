"""The validate report's glass block (issue 42 item 4): a fake glass head with known outputs on a ClearGrasp-layout
folder made here (answers from its geometry) and on the shared real ClearGrasp frames (answers computed here from
the files), the figure, the HTML and the CLI's --glass."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from test_validate import HOLES, SHARED, SPIKE_ROWS, SPIKE_SCALE, scene_depth, write_grasp

from glaresim.costmap.glass import GlassEstimate
from glaresim.frame import Frame
from glaresim.sim2real import SyntheticConfig, ValidateConfig, validate_recordings

QUICK = ValidateConfig(synthetic=SyntheticConfig(scenes=()), colour=False, methods=("naive",))
"""No emulator scenes, no colour statistics, one costmap method: the glass block is what is tested."""


def hole_head(frame: Frame) -> GlassEstimate:
    """A fake glass head: P(glass) 0.75 where the camera has no depth, 0.25 elsewhere (both on the 1/4096 grid of
    the report's histograms); surface depth 0.5 m at the holes, the camera's depth elsewhere."""
    hole = frame.depth_m <= 0
    p = np.where(hole, 0.75, 0.25).astype(np.float32)
    return GlassEstimate(p, np.where(hole, 0.5, frame.depth_m).astype(np.float32))


def exact_head(frame: Frame) -> GlassEstimate:
    """A fake glass head that knows the answers: P = the mask, surface depth = the reference."""
    return GlassEstimate(frame.extras["object_mask"].astype(np.float32), frame.depth_gt_m.copy())


def two_level_ap(mask: np.ndarray, top: np.ndarray) -> float:
    """Average precision of a score with two values (``top`` pixels above the rest), from the counts."""
    n, n_pos, n_top = mask.size, mask.sum(), top.sum()
    tp_top = (mask & top).sum()
    return float(tp_top / n_pos * (tp_top / n_top) + (n_pos - tp_top) / n_pos * (n_pos / n))


def test_glass_block_on_a_made_cleargrasp_view(tmp_path: Path) -> None:
    grasp = write_grasp(tmp_path / "grasp")
    report = validate_recordings([grasp], tmp_path / "report", None, QUICK, glass=exact_head,
                                 glass_info={"path": "exact"})
    g = report["recordings"]["grasp"]["glass"]
    n_mask = SPIKE_ROWS[0].stop - SPIKE_ROWS[0].start
    n_mask *= SPIKE_ROWS[1].stop - SPIKE_ROWS[1].start
    assert g["pixels"] == n_mask == 144 and g["frames"] == 1
    assert g["base_rate"] == pytest.approx(144 / (48 * 64))
    assert g["auprc"] == pytest.approx(1.0)
    assert g["surface_mae_m"] == pytest.approx(0.0, abs=1e-9)
    # the camera reads 30 % short inside the mask (the spike rows do not meet the hole rows)
    true = scene_depth()
    assert g["raw_pixels"] == 144
    assert g["raw_mae_m"] == pytest.approx((1 - SPIKE_SCALE) * float(true[SPIKE_ROWS].mean()), rel=2e-3)
    assert report["overall"]["glass"] == {k: v for k, v in g.items() if k != "figure"}
    assert report["glass_model"] == {"path": "exact"}
    png = tmp_path / "report" / g["figure"]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and g["figure"] in report["figures"]["grasp"]
    page = (tmp_path / "report" / "index.html").read_text()
    assert page.count("<h3>Glass head") == 2 and g["figure"] in page
    # strict JSON on disk, the same figures
    on_disk = json.loads((tmp_path / "report" / "report.json").read_text())
    assert on_disk["recordings"]["grasp"]["glass"]["raw_mae_m"] == pytest.approx(g["raw_mae_m"])
    # the holes are outside the mask: the hole head's P ranks none of the mask first
    hole = validate_recordings([grasp], tmp_path / "hole", None, QUICK, glass=hole_head)
    h = hole["recordings"]["grasp"]["glass"]
    mask = np.zeros((48, 64), bool)
    mask[SPIKE_ROWS] = True
    top = np.zeros((48, 64), bool)
    top[HOLES] = True
    assert h["auprc"] == pytest.approx(two_level_ap(mask, top)) == pytest.approx(144 / (48 * 64))
    assert h["surface_mae_m"] == pytest.approx(h["raw_mae_m"])  # the head passes the camera's depth through
    assert h["surface_mae_at_raw_m"] == pytest.approx(h["raw_mae_m"])
    # without a glass source: no glass keys
    plain = validate_recordings([grasp], tmp_path / "plain", None, QUICK)
    assert "glass" not in plain["recordings"]["grasp"] and "glass" not in plain["overall"]
    assert "glass_model" not in plain


def test_glass_block_on_the_shared_cleargrasp_frames(tmp_path: Path) -> None:
    grasp = SHARED / "cleargrasp-d435"
    if not grasp.is_dir():
        pytest.skip(f"shared real data absent ({grasp})")
    from glaresim.real import open_recording

    config = ValidateConfig(synthetic=SyntheticConfig(scenes=()), colour=False, methods=("naive",), subsample=4)
    report = validate_recordings([grasp], tmp_path / "report", None, config, glass=hole_head)
    g = report["recordings"]["cleargrasp-d435"]["glass"]
    # by hand from the files, every 4th pixel as --subsample 4 reads them
    masks, tops, surf_err, raw_err = [], [], [], []
    with open_recording(grasp) as src:
        for f in src:
            d, ref, mask = f.depth_m[::4, ::4], f.depth_gt_m[::4, ::4], f.extras["object_mask"][::4, ::4]
            hole = d <= 0
            masks.append(mask)
            tops.append(hole)
            known = mask & (ref > 0)
            surf_err.append(np.abs(np.where(hole, 0.5, d) - ref)[known])
            raw_err.append(np.abs(d - ref)[known & ~hole])
    mask, top = np.concatenate([m.ravel() for m in masks]), np.concatenate([t.ravel() for t in tops])
    assert g["frames"] == len(masks) == 3
    assert g["pixels"] == int(mask.sum()) > 0
    assert g["base_rate"] == pytest.approx(mask.mean())
    assert g["auprc"] == pytest.approx(two_level_ap(mask, top))
    assert g["auprc"] > 1.5 * g["base_rate"]  # glass pixels are more often holes than the rest
    assert g["surface_mae_m"] == pytest.approx(float(np.concatenate(surf_err).mean()), rel=1e-6)
    assert g["raw_mae_m"] == pytest.approx(float(np.concatenate(raw_err).mean()), rel=1e-6)
    assert g["raw_pixels"] == sum(e.size for e in raw_err)
    assert g["surface_mae_at_raw_m"] == pytest.approx(g["raw_mae_m"], rel=1e-6)  # the head passes the depth
    assert not math.isnan(report["overall"]["glass"]["auprc"])


def test_validate_cli_glass_option(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    import torch

    from glaresim.cli import main
    from glaresim.drm.glass import GlassNet, save_glass

    torch.manual_seed(0)
    weights = save_glass(tmp_path / "glass.safetensors", GlassNet(), {"note": "random init"})
    grasp = write_grasp(tmp_path / "grasp")
    out = tmp_path / "report"
    code = main(["validate", str(grasp), "--out", str(out), "--no-drm", "--glass", str(weights), "--backend",
                 "torch", "--synthetic", "builtin:wall_1m", "--synthetic-frames", "1", "--synthetic-size", "106x60",
                 "--methods", "naive"])
    assert code == 0, capsys.readouterr().err
    assert "glass: AUPRC" in capsys.readouterr().out
    report = json.loads((out / "report.json").read_text())
    g = report["recordings"]["grasp"]["glass"]
    assert g["pixels"] == 144 and 0.0 <= g["auprc"] <= 1.0 and g["surface_pixels"] == 144
    assert report["glass_model"]["path"] == str(weights)
    code = main(["validate", str(grasp), "--out", str(tmp_path / "none"), "--no-drm", "--no-glass",
                 "--synthetic", "builtin:wall_1m", "--synthetic-frames", "1", "--synthetic-size", "106x60",
                 "--methods", "naive"])
    assert code == 0 and "glass" not in json.loads((tmp_path / "none" / "report.json").read_text())["overall"]
