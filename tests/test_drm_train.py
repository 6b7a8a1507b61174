"""DRM-Net training: loss goes down, a toy problem is learnt, runs are deterministic and resume exactly."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from glaresim import cli
from glaresim.drm import DRMConfig, Reliability, TrainConfig, load_model, onnx_bytes, split_by_scene, train
from glaresim.drm.toy import MIRROR_RGB, ToyGlareDataset
from glaresim.drm.train import augment_item, hflip_item, pixel_loss
from glaresim.errors import ConfigError
from glaresim.frame import Intrinsics
from glaresim.metrics import auprc

# Small network inputs keep CPU training within the test budget; the layout is the paper's.
SMALL = DRMConfig(input_hw=(48, 64))
NO_AUG = {"hflip_p": 0.0, "brightness": 0.0, "contrast": 0.0, "gain": 0.0, "gamma": 0.0}


def test_a_few_steps_lower_the_loss_of_the_paper_network(tmp_path) -> None:
    data = ToyGlareDataset(2, 60, 80, n_scenes=2, seed=0)
    config = TrainConfig(epochs=3, batch_size=2, lr=1e-2, warmup_steps=0, lr_min_ratio=1.0, val_fraction=0.0,
                         **NO_AUG)
    result = train(data, None, config, tmp_path / "w.safetensors", progress="none")
    losses = [h["train_loss"] for h in result.history]  # one step per epoch on the same batch
    assert result.steps == 3
    assert losses[2] < losses[1] < losses[0]
    assert losses[2] < 0.95 * losses[0]
    model, info = load_model(tmp_path / "w.safetensors")
    assert model.config.input_hw == (240, 320)
    assert info.info["steps"] == 3 and len(info.info["history"]) == 3


def test_pixel_losses_have_their_closed_forms() -> None:
    pred = torch.tensor([[0.5, 0.9], [0.0, 0.2]])
    target = torch.tensor([[1.0, 1.0], [0.0, 0.5]])
    assert float(pixel_loss(pred, target, "l1")) == pytest.approx((0.5 + 0.1 + 0.0 + 0.3) / 4)
    bce = (np.log(2) - np.log(0.9) + 0.0 - 0.5 * np.log(0.2) - 0.5 * np.log(0.8)) / 4
    assert float(pixel_loss(pred, target, "bce")) == pytest.approx(bce, abs=1e-5)  # R = R* = 0 adds ~1e-6
    # Cross-entropy is minimised at R = the soft target itself; L1 anywhere between, at 0 or 1 for a mix.
    r = torch.linspace(0.01, 0.99, 99, requires_grad=False)
    t = torch.full_like(r, 0.3)
    per_r = [float(pixel_loss(x.reshape(1, 1), y.reshape(1, 1), "bce")) for x, y in zip(r, t, strict=True)]
    assert float(r[int(np.argmin(per_r))]) == pytest.approx(0.3, abs=0.011)


def test_cross_entropy_training_lowers_its_loss_and_is_logged(tmp_path) -> None:
    data = ToyGlareDataset(2, 60, 80, n_scenes=2, seed=0)
    config = TrainConfig(epochs=3, batch_size=2, lr=1e-2, warmup_steps=0, lr_min_ratio=1.0, val_fraction=0.0,
                         loss="bce", target="binary", **NO_AUG)
    result = train(data, None, config, tmp_path / "w.safetensors", progress="none")
    losses = [h["train_loss"] for h in result.history]
    assert losses[2] < losses[1] < losses[0]
    assert all(h["loss"] == "bce" for h in result.history)
    assert load_model(tmp_path / "w.safetensors")[1].info["train_config"]["loss"] == "bce"
    with pytest.raises(ConfigError, match="loss must be one of"):
        TrainConfig(loss="mse")


def test_toy_problem_reaches_auprc_095_on_unseen_frames(tmp_path) -> None:
    """Unreliable = a hole, or a mirror-coloured floor pixel whose depth is a spike: learnable from input."""
    train_set = ToyGlareDataset(16, 60, 80, n_scenes=6, seed=0)
    test_set = ToyGlareDataset(6, 60, 80, n_scenes=6, seed=1)
    config = TrainConfig(epochs=9, batch_size=4, lr=5e-3, warmup_steps=10, val_fraction=0.0, model=SMALL)
    result = train(train_set, None, config, tmp_path / "toy.safetensors", progress="none")
    rel = Reliability(model=result.model, backend="torch")
    r_all, t_all, v_all, mirror_all = [], [], [], []
    for i in range(len(test_set)):
        it = test_set[i]
        r = rel.predict(it["rgb"][None], it["depth_m"][None], it["delta_depth_m"][None])[0, 0].numpy()
        r_all.append(r)
        t_all.append(it["reliability_binary"][0].numpy())
        v_all.append(it["valid"][0].numpy() > 0)
        mirror_all.append(np.all(np.abs(it["rgb"].numpy() - np.array(MIRROR_RGB)[:, None, None]) < 0.1, axis=0))
    r, t, v = np.stack(r_all), np.stack(t_all), np.stack(v_all)
    spikes = v & (t < 0.5)
    assert spikes.sum() > 500 and np.mean(np.stack(mirror_all)[spikes]) > 0.95  # the toy's premise
    ap_valid = auprc(r, t, mask=v, positive="unreliable")
    ap_all = auprc(r, t, positive="unreliable")
    ap_validity = auprc(v.astype(np.float32), t, mask=v, positive="unreliable")
    print(f"\ntoy AUPRC (unreliable): valid pixels {ap_valid:.4f}, all pixels {ap_all:.4f}, "
          f"validity baseline on valid pixels {ap_validity:.4f}")
    assert ap_valid >= 0.95
    assert ap_all >= 0.95
    assert ap_validity < 0.2


def _run(tmp_path, name: str, config: TrainConfig, **kwargs):
    data = ToyGlareDataset(6, 40, 48, n_scenes=3, seed=2)
    val = ToyGlareDataset(3, 40, 48, n_scenes=3, seed=3)
    return train(data, val, config, tmp_path / name / "w.safetensors", progress="none", **kwargs)


def test_training_is_deterministic_and_resumes_exactly(tmp_path) -> None:
    config = TrainConfig(epochs=2, batch_size=3, lr=3e-3, warmup_steps=1, model=SMALL, seed=5)
    a = _run(tmp_path, "a", config)
    b = _run(tmp_path, "b", config)
    for key, value in a.model.state_dict().items():
        torch.testing.assert_close(b.model.state_dict()[key], value, atol=0, rtol=0)

    class Interrupt(Exception):
        pass

    def stop(record: dict) -> None:
        raise Interrupt

    with pytest.raises(Interrupt):
        _run(tmp_path, "c", config, on_epoch=stop)  # killed after epoch 0 was checkpointed
    log_c = tmp_path / "c" / "w.safetensors.log.jsonl"
    assert len(log_c.read_text().splitlines()) == 1
    c = _run(tmp_path, "c", config)  # resumes at epoch 1
    for key, value in a.model.state_dict().items():
        torch.testing.assert_close(c.model.state_dict()[key], value, atol=0, rtol=0)
    assert c.steps == a.steps == 4
    records = [json.loads(line) for line in log_c.read_text().splitlines()]
    assert [r["epoch"] for r in records] == [0, 1]
    assert {"train_loss", "val_loss", "val_auprc", "val_f1", "val_levels"} <= set(records[-1])
    assert onnx_bytes(a.model) == onnx_bytes(c.model)
    with pytest.raises(ConfigError, match="checkpoint was trained with seed=5"):
        _run(tmp_path, "c", replace(config, seed=6))


def test_plot_log_cli_writes_a_png(tmp_path) -> None:
    config = TrainConfig(epochs=1, batch_size=3, max_steps=1, model=SMALL)
    _run(tmp_path, "p", config)
    log = tmp_path / "p" / "w.safetensors.log.jsonl"
    assert cli.main(["train", "--plot", str(log), "--png", str(tmp_path / "curve.png")]) == 0
    assert (tmp_path / "curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert cli.main(["drm", "export", "--model", str(tmp_path / "p" / "w.safetensors"),
                     "--out", str(tmp_path / "x.onnx")]) == 0
    model, _ = load_model(tmp_path / "p" / "w.safetensors")
    assert (tmp_path / "x.onnx").read_bytes() == onnx_bytes(model)
    (tmp_path / "bad.jsonl").write_text('{"epoch": 0}\nnot json\n')
    assert cli.main(["train", "--plot", str(tmp_path / "bad.jsonl")]) == 2


def test_split_by_scene_never_shares_a_scene() -> None:
    data = ToyGlareDataset(30, 8, 8, n_scenes=9, seed=0)
    train_set, val_set = split_by_scene(data, val_fraction=0.34, seed=1)
    tr = {data.item_scenes[i] for i in train_set.indices}
    va = {data.item_scenes[i] for i in val_set.indices}
    assert not tr & va and len(tr | va) == 9
    assert len(train_set) + len(val_set) == 30
    assert {data[i]["glare_level"] for i in val_set.indices} == {"L0", "L1", "L2"}  # one scene per level
    assert split_by_scene(data, 0.34, seed=1)[1].indices == val_set.indices
    with pytest.raises(ConfigError, match="cannot split by scene: the data set has 1 scene"):
        split_by_scene(ToyGlareDataset(3, 8, 8, n_scenes=1), 0.2)


def test_split_of_a_rendered_dataset_is_by_scene_instance() -> None:
    """Seeds of one spec are different scenes: each level keeps training scenes and gives validation ones."""
    from types import SimpleNamespace

    records = [SimpleNamespace(scene=f"corridor_{lv}", seed=sd, glare_level=lv)
               for lv in ("L0", "L1", "L2") for sd in range(4) for _ in range(5)]
    class _Data(torch.utils.data.Dataset):
        reader = SimpleNamespace(records=records)

        def __len__(self) -> int:
            return len(records)

    train_set, val_set = split_by_scene(_Data(), val_fraction=0.25, seed=0)
    key = [(r.scene, r.seed) for r in records]
    tr, va = {key[i] for i in train_set.indices}, {key[i] for i in val_set.indices}
    assert not tr & va and len(va) == 3  # one seed per level held out
    assert {s for s, _ in tr} == {s for s, _ in va} == {"corridor_L0", "corridor_L1", "corridor_L2"}


def test_flip_keeps_pixels_paired_and_fixes_intrinsics() -> None:
    item = ToyGlareDataset(1, 20, 30, n_scenes=1, seed=0)[0]
    item["intrinsics"] = Intrinsics(100.0, 100.0, 10.0, 9.5, 30, 20)
    flipped = hflip_item(item)
    for key in ("rgb", "depth_m", "delta_depth_m", "reliability_soft", "reliability_binary", "valid"):
        torch.testing.assert_close(flipped[key][..., 0], item[key][..., -1])
    assert flipped["intrinsics"].cx_px == 30 - 1 - 10.0
    gen = torch.Generator().manual_seed(0)
    aug = augment_item(item, TrainConfig(hflip_p=0.0), gen)
    torch.testing.assert_close(aug["depth_m"], item["depth_m"], atol=0, rtol=0)  # geometry untouched
    assert not torch.equal(aug["rgb"], item["rgb"]) and float(aug["rgb"].min()) >= 0.0


def test_train_and_eval_cli_on_a_rendered_dataset_folder(tmp_path, capsys) -> None:
    """``glaresim train DATASET`` and ``glaresim drm eval`` on a real dataset folder (analytic producer)."""
    from jobs_helpers import plane_dataset, train_tiny

    data = plane_dataset(tmp_path / "ds", frames=4)
    out = train_tiny([data], tmp_path / "w.safetensors")
    _, info = load_model(out)
    assert len(info.info["train_scenes"]) == 1 and len(info.info["val_scenes"]) == 1
    assert set(info.info["train_scenes"]) | set(info.info["val_scenes"]) == {"plane/seed0", "gloss/seed0"}
    assert info.info["frames"] == 8 and info.info["steps"] == 1
    report_path = tmp_path / "eval.json"
    assert cli.main(["drm", "eval", str(data), "--model", str(out), "--scenes", "gloss",
                     "--out", str(report_path)]) == 0
    report = json.loads(report_path.read_text())
    assert report["_meta"]["scenes"] == ["gloss"] and report["all"]["frames"] == 4
    assert set(report) == {"L1", "all", "_meta"}
    for method in ("drm", "validity", "depth_variance", "depth_residual"):
        assert 0.0 <= report["all"][method]["auprc_valid"] <= 1.0
    assert "drm_network" not in report["all"] and report["_meta"]["refinement"] is None
    assert report["_meta"]["precision"] == "float"
    assert cli.main(["drm", "eval", str(data), "--model", str(out), "--scenes", "gloss", "--precision", "int8",
                     "--out", str(tmp_path / "eval8.json")]) == 0
    report8 = json.loads((tmp_path / "eval8.json").read_text())
    assert report8["_meta"]["precision"] == "int8" and 0.0 <= report8["all"]["drm"]["auprc_valid"] <= 1.0
    refined = tmp_path / "wr.safetensors"
    assert cli.main(["drm", "refine", str(data), "--model", str(out), "--out", str(refined), "--windows", "5,11",
                     "--pixels-per-frame", "500"]) == 0
    assert "fitted on 8 frames, 4000 pixels" in capsys.readouterr().out
    assert load_model(refined)[1].refinement.windows_px == (5, 11) and load_model(out)[1].refinement is None
    assert cli.main(["drm", "eval", str(data), "--model", str(refined), "--out", str(tmp_path / "r.json")]) == 0
    refined_report = json.loads((tmp_path / "r.json").read_text())
    assert 0.0 <= refined_report["all"]["drm_network"]["auprc_valid"] <= 1.0
    assert refined_report["_meta"]["refinement"]["windows_px"] == [5, 11]
    assert cli.main(["drm", "refine", str(data), "--model", str(out), "--windows", "4"]) == 2
    assert "window_px must be an odd number" in capsys.readouterr().err
    tabled = tmp_path / "wt.safetensors"
    assert cli.main(["drm", "refine", str(data), "--model", str(out), "--out", str(tabled), "--windows", "5,11",
                     "--pixels-per-frame", "500", "--tables", "4", "--table-features", "1,2,3"]) == 0
    assert "; 3 pair tables of 4x4" in capsys.readouterr().out
    assert load_model(tabled)[1].refinement.table_pairs == ((1, 2), (1, 3), (2, 3))
    assert cli.main(["drm", "refine", str(data), "--model", str(out), "--tables", "1"]) == 2
    assert "key 'tables': table_bins must be 0 (no tables) or 2-256, got 1" in capsys.readouterr().err
    assert cli.main(["drm", "info", "--model", str(out)]) == 0
    assert "Enc1-4  weights  22864" in capsys.readouterr().out
    card = tmp_path / "MODEL_CARD.md"
    notes = tmp_path / "notes.md"
    notes.write_text("## How this version was made\n\nglaresim render plane gloss ...\n")
    assert cli.main(["drm", "card", "--model", str(out), "--eval", str(report_path), "--notes", str(notes),
                     "--out", str(card)]) == 0
    text = card.read_text()
    assert text.endswith("## How this version was made\n\nglaresim render plane gloss ...\n")
    assert cli.main(["drm", "card", "--model", str(out), "--notes", str(tmp_path / "none.md"), "--out",
                     str(card)]) == 2
    assert "none.md: cannot read none.md" in capsys.readouterr().err
    assert f"sha256 `{info.sha256}`" in text and "| Enc1-4 | 22,864 | 22,864 | 23,184 |" in text
    assert "validation scenes (held out by scene)" in text and "| L1 | 4 |" in text
    assert "| level | depth band | pixels |" in text and set(report["L1"]["by_depth"]) <= {
        "0-2m", "2-3m", "3-4m", "4-6m", ">=6m"}


def test_two_dataset_folders_pool_and_init_fine_tunes_from_weights(tmp_path, capsys) -> None:
    """``glaresim train A B --init W``: frames of both folders, split by scene; lr 0 keeps W's weights
    (the learnt parameters; batch-norm running statistics still move in training mode)."""
    from jobs_helpers import plane_dataset, train_tiny

    a, b = plane_dataset(tmp_path / "a", ("plane",), 2), plane_dataset(tmp_path / "b", ("gloss",), 2)
    first = train_tiny([a, b], tmp_path / "first.safetensors", "--cache")
    first_model, first_info = load_model(first)
    assert first_info.info["frames"] == 4 and len(first_info.info["dataset"]) == 2
    assert set(first_info.info["train_scenes"]) | set(first_info.info["val_scenes"]) == {"plane/seed0", "gloss/seed0"}
    tuned = train_tiny([a, b], tmp_path / "tuned.safetensors", "--lr", "0", "--init", str(first))
    tuned_model, tuned_info = load_model(tuned)
    assert tuned_info.info["init_weights"]["sha256"] == first_info.sha256
    tuned_params = dict(tuned_model.named_parameters())
    for key, ref in first_model.named_parameters():
        assert torch.equal(tuned_params[key], ref), key
    capsys.readouterr()
    assert cli.main(["train", str(a), "--out", str(tmp_path / "x.safetensors"), "--max-steps", "1",
                     "--val-fraction", "0", "--no-temporal", "--init", str(first)]) == 2
    err = capsys.readouterr().err
    assert "another model config" in err and str(first) in err


def test_cached_items_are_read_once_and_equal_fresh_reads(tmp_path) -> None:
    from jobs_helpers import plane_dataset

    from glaresim.dataset import DRMDataset

    plane_dataset(tmp_path / "d", ("plane",), 2)
    cached, fresh = DRMDataset(tmp_path / "d", cache=True), DRMDataset(tmp_path / "d")
    first = cached[1]
    assert cached[1] is first and fresh[1] is not fresh[1]
    for key in ("rgb", "depth_m", "reliability_soft", "valid"):
        assert torch.equal(first[key], fresh[1][key])
    augmented = augment_item(first, TrainConfig(hflip_p=1.0), torch.Generator().manual_seed(0))
    assert not torch.equal(augmented["depth_m"], first["depth_m"])  # flipped copy, cache untouched
    assert torch.equal(cached[1]["depth_m"], fresh[1]["depth_m"])
