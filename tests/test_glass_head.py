"""The glass head (glaresim.drm.glass, issue 42): inputs, the in-fill, torch against ONNX, a 2-step training on a
rendered toy dataset, the evaluation's figures against hand computations, and its errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from glaresim.costmap.glass import GlassEstimate
from glaresim.drm.glass import (
    GLASS_CLASS,
    GlassAccumulator,
    GlassConfig,
    GlassHead,
    GlassNet,
    evaluate_glass,
    fill_depth_m,
    glass_input,
    glass_loss,
    glass_targets,
    load_glass,
)
from glaresim.drm.model import InputNorm
from glaresim.errors import ConfigError, DatasetError, ModelError
from glaresim.frame import Frame, Intrinsics
from glaresim.labels import compute_labels

W, H = 64, 40
WALL_M, PANE_M = 3.0, 1.5
"""The toy scene: a wall at 3 m seen through a pane at 1.5 m (columns 16-39, rows 8-27)."""


def glass_toy_frame(spec: str, seed: int, frame_index: int, config: object) -> Frame:
    """A frame producer for ``glaresim.jobs.render_dataset``: the exact depth stops at the pane (material 4),
    the measured depth reads the wall behind it, or nothing in a strip of holes."""
    from glaresim.jobs import frame_seed

    rng = np.random.default_rng(frame_seed(seed, frame_index))
    gt = np.full((H, W), WALL_M, np.float32)
    material = np.ones((H, W), np.int32)
    x0 = 16 + frame_index % 4
    gt[8:28, x0:x0 + 24] = PANE_M
    material[8:28, x0:x0 + 24] = GLASS_CLASS
    depth = (np.full((H, W), WALL_M) + rng.normal(0.0, 0.005, (H, W))).astype(np.float32)
    depth[12:16, x0 + 4:x0 + 12] = 0.0
    rgb = rng.integers(60, 120, (H, W, 3), dtype=np.uint8)
    rgb[material == GLASS_CLASS] += 60
    return Frame(depth_m=depth, intrinsics=Intrinsics.from_hfov(W, H, 87.0), T_world_from_camera=np.eye(4),
                 timestamp_s=frame_index / 30.0, rgb=rgb, depth_gt_m=gt, labels=compute_labels(depth, gt),
                 extras={"material_id": material},
                 meta={"scene": spec, "glare_level": "L1" if "b" in spec else "L0", "source": "tests.glass"})


@pytest.fixture(scope="module")
def toy_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from glaresim.jobs import render_dataset

    root = tmp_path_factory.mktemp("glass") / "toy"
    render_dataset(["pane_a", "pane_b"], root, 2, {"sensor": {"width": W, "height": H}}, seed=[0, 1], workers=0,
                   producer="test_glass_head:glass_toy_frame", progress="off")
    return root


def _random_head(backend: str) -> GlassHead:
    torch.manual_seed(0)
    net = GlassNet()
    with torch.no_grad():  # non-trivial batch-norm statistics, so the folding is exercised
        for m in net.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-0.2, 0.2)
                m.running_var.uniform_(0.5, 2.0)
                m.weight.uniform_(0.5, 1.5)
    return GlassHead(model=net, backend=backend)


def test_estimate_shapes_and_onnx_equals_torch() -> None:
    frame = glass_toy_frame("pane_a", 0, 0, None)
    est = {b: _random_head(b)(frame) for b in ("torch", "onnxruntime")}
    for e in est.values():
        assert isinstance(e, GlassEstimate)
        assert e.p_glass.shape == e.surface_depth_m.shape == (H, W)
        assert e.p_glass.dtype == e.surface_depth_m.dtype == np.float32
        assert 0.0 <= e.p_glass.min() and e.p_glass.max() <= 1.0
        assert e.surface_depth_m.min() > 0.0  # surface_min_p 0: an estimate everywhere
    np.testing.assert_allclose(est["onnxruntime"].p_glass, est["torch"].p_glass, atol=1e-5)
    np.testing.assert_allclose(est["onnxruntime"].surface_depth_m, est["torch"].surface_depth_m, rtol=1e-5)
    gated = GlassHead(model=_random_head("torch").model, backend="torch", surface_min_p=1.0)(frame)
    assert not gated.surface_depth_m[gated.p_glass < 1.0].any()


def test_network_size_and_output_resolution() -> None:
    net = GlassNet()
    assert sum(p.numel() for p in net.parameters()) == 15266
    with torch.no_grad():
        logit, r = net.eval()(torch.zeros(2, 5, 240, 320))
    assert logit.shape == r.shape == (2, 1, 120, 160)  # the strided stem: outputs at 160x120
    assert float(r.abs().max()) <= GlassConfig().max_log_residual
    with pytest.raises(ConfigError, match=r"shape \(N, 5, H, W\)"):
        net(torch.zeros(1, 4, 240, 320))
    with pytest.raises(ConfigError, match="divisible by 16"):
        net(torch.zeros(1, 5, 240, 312))


def test_glass_input_channels_by_hand() -> None:
    norm = InputNorm(temporal=False)
    rgb = np.full((2, 3, 3), 0.75, np.float32)
    depth = np.array([[5.0, 0.0, 12.0], [0.17, 10.0, 0.1]], np.float32)
    x = glass_input(rgb, depth, norm)
    np.testing.assert_allclose(x[:3], 1.0)  # (0.75 - 0.5) / 0.25
    np.testing.assert_allclose(x[3], [[0.6, 0.0, 0.0], [0.2 + 0.8 * 0.017, 1.0, 0.0]], rtol=1e-6)
    np.testing.assert_array_equal(x[4], [[1, 0, 0], [1, 1, 0]])
    with pytest.raises(ConfigError, match="same H, W"):
        glass_input(rgb, depth[:, :2], norm)


def test_fill_depth_by_hand() -> None:
    norm = InputNorm(temporal=False)
    depth = np.full((20, 30), 2.0, np.float32)
    depth[5:15, 10:20] = 0.0
    np.testing.assert_allclose(fill_depth_m(depth, norm, (5, 31)), 2.0, rtol=1e-6)  # holes take the frame's 2 m
    split = np.where(np.arange(30) < 15, 1.0, 4.0).astype(np.float32)[None].repeat(20, 0)
    fill = fill_depth_m(split, norm, (3,))
    assert fill[0, 14] == pytest.approx(np.exp((2 * np.log(1.0) + np.log(4.0)) / 3), rel=1e-5)  # geometric mean
    np.testing.assert_array_equal(fill_depth_m(np.zeros((4, 4), np.float32), norm, (3,)), 1.0)


def test_loss_is_zero_depth_term_at_the_truth() -> None:
    glass = torch.zeros(1, 1, 4, 4)
    glass[..., :2] = 1.0
    gt = torch.full((1, 1, 4, 4), 1.5)
    fill = torch.full((1, 1, 4, 4), 3.0)
    r = torch.full((1, 1, 4, 4), float(np.log(0.5)))
    logit = torch.where(glass > 0, 20.0, -20.0)
    loss, terms = glass_loss(logit, r, fill, glass, gt)
    assert float(loss) == pytest.approx(0.0, abs=1e-5)
    assert terms["depth_l1"] == pytest.approx(0.0, abs=1e-6)
    assert terms["bce"] == pytest.approx(0.0, abs=1e-6)
    assert terms["dice"] == pytest.approx(0.0, abs=1e-6)
    _, off = glass_loss(logit, r + 0.25, fill, glass, gt)
    assert off["depth_l1"] == pytest.approx(0.25, rel=1e-5)


def test_depth_gt_is_the_pane_not_what_is_behind_it() -> None:
    """On a rendered glass_partition frame (160x96, seed 3) the exact depth at glass pixels (material 4) is the
    pane's, not what the camera reads there: the camera's depth lies behind it (the room through the pane) at
    75 % of the 951 glass pixels with a depth, by 0.88 m in the median, and within 5 cm of it at 2 % (the rest:
    mismatches in front of the pane); on the opaque pixels 67 % agree within 5 %."""
    from glaresim.render.emulator import Emulator, EmulatorConfig, with_resolution

    frame = Emulator("glass_partition", with_resolution(EmulatorConfig(), 160, 96)).frame(seed=3)
    glass, gt = glass_targets(frame)
    seen = glass & (frame.depth_m > 0) & (gt > 0)
    assert seen.sum() > 500
    behind = frame.depth_m[seen] - gt[seen]
    assert (behind > 0.05).mean() > 0.7
    assert np.median(behind) > 0.5
    assert (np.abs(behind) < 0.05).mean() < 0.05
    opaque = ~glass & (frame.depth_m > 0) & (gt > 0)
    assert (np.abs(frame.depth_m[opaque] - gt[opaque]) < 0.05 * gt[opaque]).mean() > 0.5  # measured 0.67


def test_accumulator_by_hand() -> None:
    p = np.array([[0.9, 0.8, 0.6, 0.2]], np.float32)
    mask = np.array([[True, False, True, False]])
    surface = np.array([[1.1, 5.0, 0.0, 5.0]], np.float32)  # no estimate at the third pixel
    ref = np.array([[1.0, 2.0, 2.0, 2.0]], np.float32)
    raw = np.array([[3.0, 2.0, 2.5, 2.0]], np.float32)
    acc = GlassAccumulator()
    acc.add(GlassEstimate(p, surface), mask, ref, raw)
    r = acc.result()
    # ranked 0.9 (glass), 0.8, 0.6 (glass), 0.2: AP = 0.5 * 1 + 0.5 * 2/3
    assert r["auprc"] == pytest.approx(0.5 + 0.5 * 2 / 3)
    assert r["base_rate"] == 0.5 and r["pixels"] == 2
    assert r["surface_mae_m"] == pytest.approx(0.1, rel=1e-5) and r["surface_pixels"] == 1
    assert r["raw_mae_m"] == pytest.approx((2.0 + 0.5) / 2) and r["raw_pixels"] == 2
    assert r["surface_mae_at_raw_m"] == pytest.approx(0.1, rel=1e-5)  # the one pixel with both
    with pytest.raises(ConfigError, match="one \\(H, W\\)"):
        acc.add(GlassEstimate(p, surface), mask[:, :3], ref, raw)


def test_evaluate_glass_with_a_hand_made_prediction() -> None:
    """A fake head that says 0.75 on the pane's left half, 0.5 on its right half and 0.25 elsewhere, with the
    pane's depth + 0.1 m: AP = share of the left half at precision 1, the rest at the pane's overall precision."""
    frames = [glass_toy_frame("pane_a", 0, 0, None), glass_toy_frame("pane_b", 0, 1, None)]

    def head(frame: Frame) -> GlassEstimate:
        glass = frame.extras["material_id"] == GLASS_CLASS
        cols = np.arange(W)[None].repeat(H, 0)
        x0 = int(np.argmax(glass.any(axis=0)))
        p = np.where(glass & (cols < x0 + 12), 0.75, np.where(glass, 0.5, 0.25)).astype(np.float32)
        return GlassEstimate(p, np.where(glass, PANE_M + 0.1, 0.0).astype(np.float32))

    report = evaluate_glass(((f, None) for f in frames), head)
    assert set(report) == {"all", "L0", "L1"}
    for key in ("all", "L0", "L1"):
        r = report[key]
        assert r["auprc"] == pytest.approx(1.0)  # the pane's pixels all rank above the rest
        assert r["base_rate"] == pytest.approx(20 * 24 / (H * W))
        assert r["surface_mae_m"] == pytest.approx(0.1, rel=1e-5)
        # the camera reads the wall behind the pane (3 m, noise 5 mm): |3 - 1.5| = 1.5 m
        assert r["raw_mae_m"] == pytest.approx(WALL_M - PANE_M, abs=0.002)
        assert r["raw_pixels"] == r["pixels"] - 32 * (r["frames"])  # the 4 x 8 hole strip has no depth


def test_targets_of_a_real_frame_are_refused() -> None:
    frame = glass_toy_frame("pane_a", 0, 0, None)
    real = Frame(depth_m=frame.depth_m, intrinsics=frame.intrinsics, depth_gt_m=frame.depth_gt_m,
                 extras={"object_mask": frame.extras["material_id"] == GLASS_CLASS}, meta={"frame_index": 7})
    with pytest.raises(DatasetError, match="no extras\\['material_id'\\]") as info:
        glass_targets(real)
    assert info.value.key == "material_id" and info.value.frame == 7
    bad = Frame(depth_m=frame.depth_m, intrinsics=frame.intrinsics, depth_gt_m=frame.depth_gt_m,
                extras={"material_id": frame.extras["material_id"][..., None]})
    with pytest.raises(DatasetError, match=r"material_id has shape \(40, 64, 1\), the depth \(40, 64\)"):
        glass_targets(bad, frame_id="f3")


def test_train_two_steps_writes_loadable_weights(toy_dataset: Path, tmp_path: Path) -> None:
    from glaresim import cli

    out = tmp_path / "glass.safetensors"
    assert cli.main(["drm", "glass-train", str(toy_dataset), "--out", str(out), "--epochs", "1",
                     "--batch-size", "2", "--max-steps", "2", "--val-fraction", "0.5", "--seed", "3"]) == 0
    model, info = load_glass(out)
    assert info.info["steps"] == 2 and info.info["train_config"]["seed"] == 3
    assert info.info["dataset"].startswith("glaresim render pane_a pane_b --frames 2 --seed 0-1")
    # 2 specs x 2 seeds = 4 scene instances of 2 frames; one instance per glare level held out
    assert info.info["val_frames"] == 4 and info.info["metrics"]["frames"] == 4
    # validation scores at the network's 160x120 output: the pane nearest-sampled up from 64x40 (24 columns
    # become 60 or 61 of 160)
    assert info.info["metrics"]["base_rate"] == pytest.approx(20 * 24 / (H * W), abs=0.002)
    assert info.info["train_scenes"] and info.info["val_scenes"]
    again = tmp_path / "again.safetensors"
    from glaresim.drm.glass import train_glass

    train_glass([toy_dataset], again, 1, 2, 3, 2, val_fraction=0.5, progress="none")
    a, b = load_glass(again)[0].state_dict(), model.state_dict()
    for key in a:  # the same seed, the same weights
        torch.testing.assert_close(a[key], b[key], rtol=0, atol=0)
    report_path = tmp_path / "eval.json"
    assert cli.main(["drm", "glass-eval", str(toy_dataset), "--model", str(out), "--out", str(report_path)]) == 0
    report = json.loads(report_path.read_text())
    assert set(report["levels"]) == {"all", "L0", "L1"} and report["levels"]["all"]["frames"] == 8
    assert report["levels"]["all"]["base_rate"] == pytest.approx(20 * 24 / (H * W))
    head = GlassHead.load(out)
    assert head(glass_toy_frame("pane_a", 0, 0, None)).p_glass.shape == (H, W)


def test_resumed_training_gives_the_uninterrupted_weights(toy_dataset: Path, tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    import glaresim.drm.glass as glass_mod

    kwargs = {"val_fraction": 0.5, "progress": "none"}
    whole = glass_mod.train_glass([toy_dataset], tmp_path / "whole.safetensors", 2, 2, 5, **kwargs)
    assert whole.steps == 4  # 4 training frames, batches of 2, 2 epochs
    save = glass_mod._save_glass_checkpoint

    def save_then_stop(path, model, opt, epoch, *args):
        save(path, model, opt, epoch, *args)
        if epoch == 1:
            raise KeyboardInterrupt  # killed after the first epoch's checkpoint

    monkeypatch.setattr(glass_mod, "_save_glass_checkpoint", save_then_stop)
    out = tmp_path / "resumed.safetensors"
    with pytest.raises(KeyboardInterrupt):
        glass_mod.train_glass([toy_dataset], out, 2, 2, 5, **kwargs)
    assert not out.exists() and (tmp_path / "resumed.safetensors.ckpt" / "last.safetensors").is_file()
    monkeypatch.setattr(glass_mod, "_save_glass_checkpoint", save)
    resumed = glass_mod.train_glass([toy_dataset], out, 2, 2, 5, **kwargs)
    assert resumed.steps == 4 and [h["epoch"] for h in resumed.history] == [0, 1]
    for key, value in whole.model.state_dict().items():
        torch.testing.assert_close(resumed.model.state_dict()[key], value, rtol=0, atol=0)
    with pytest.raises(ConfigError, match=r"checkpoint was trained with lr=0\.002") as info:
        glass_mod.train_glass([toy_dataset], out, 3, 2, 5, lr=1e-3, **kwargs)
    assert info.value.key == "lr"


def test_weight_file_errors(tmp_path: Path) -> None:
    from glaresim.drm import DRMNet, save_model

    drm = save_model(tmp_path / "drm.safetensors", DRMNet())
    with pytest.raises(ModelError, match="not a glass-head weight file"):
        load_glass(drm)
    with pytest.raises(ModelError, match="does not exist"):
        load_glass(tmp_path / "missing.safetensors")
    with pytest.raises(ModelError, match="unknown glass-head backend"):
        GlassHead(model=GlassNet(), backend="tpu")
