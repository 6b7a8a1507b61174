"""DRM-Net: Table I counts, input normalisation, weight files, ONNX vs torch, inference on Frames, evaluation."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math

import numpy as np
import pytest
import torch
from torch.utils.flop_counter import FlopCounterMode

from glaresim.drm import (
    DRMConfig,
    DRMNet,
    InputNorm,
    Reliability,
    evaluate_reliability,
    export_onnx,
    load_model,
    local_depth_residual_reliability,
    local_depth_variance_reliability,
    onnx_bytes,
    prepare_input,
    save_model,
    to_native,
)
from glaresim.drm import weights as weights_mod
from glaresim.drm.evaluate import PRHistogram
from glaresim.drm.model import block_parameter_counts
from glaresim.errors import ModelError
from glaresim.frame import Frame, Intrinsics
from glaresim.metrics import auprc

TABLE_I = {"Stem": 720, "Enc1-4": 22_864, "Dec0-3": 38_336, "Head": 16}
TABLE_I_TOTAL = 61_936
TABLE_I_GMAC = 0.344


def _randomised_model(seed: int = 0, config: DRMConfig | None = None) -> DRMNet:
    """A DRMNet with random weights and non-trivial batch-norm statistics, in eval mode."""
    torch.manual_seed(seed)
    model = DRMNet(config)
    for m in model.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.normal_(0.0, 0.3)
            m.running_var.uniform_(0.5, 2.0)
            m.weight.data.uniform_(0.5, 1.5)
            m.bias.data.normal_(0.0, 0.2)
    return model.eval()


def _frame(h: int, w: int, seed: int = 0, rgb: bool = True) -> Frame:
    """A plane at 2 m with a 1.5 m box and a block of holes, plus random colour."""
    rng = np.random.default_rng(seed)
    depth = np.full((h, w), 2.0, dtype=np.float32)
    depth[h // 4:h // 2, w // 4:w // 2] = 1.5
    depth[h // 2:h // 2 + 8, w // 2:w // 2 + 8] = 0.0
    intr = Intrinsics.from_hfov(w, h, 87.0)
    colour = rng.integers(0, 256, (h, w, 3), dtype=np.uint8) if rgb else None
    return Frame(depth_m=depth, intrinsics=intr, rgb=colour)


# ------------------------------------------------------------------------------------- Table I counts


def _expected_weights() -> dict[str, int]:
    """Conv weights of the layout, by hand: conv3x3 5->16; DW3x3 + PW per block; concat skips; 1x1 head."""
    enc = [16, 32, 64, 96, 128]
    enc_w = sum(c_in * 9 + c_in * c_out for c_in, c_out in itertools.pairwise(enc))
    dec_in = [128, 96, 64, 32]
    skips = [96, 64, 32, 16]
    dec_out = [96, 64, 32, 16]
    dec_w = sum((a + s) * 9 + (a + s) * o for a, s, o in zip(dec_in, skips, dec_out, strict=True))
    return {"Stem": 5 * 16 * 9, "Enc1-4": enc_w, "Dec0-3": dec_w, "Head": 16}


def test_parameter_counts_against_table_i() -> None:
    model = DRMNet()
    counts = block_parameter_counts(model)
    expected = _expected_weights()
    print("\nblock    Table I   ours (conv weights)   ours deployed (BN folded into biases)")
    for block, table in TABLE_I.items():
        print(f"{block:<7} {table:>8} {counts[block]['weights']:>12} {counts[block]['deployed']:>22}")
    deployed = sum(c["deployed"] for c in counts.values())
    trainable = sum(p.numel() for p in model.parameters())
    print(f"total   {TABLE_I_TOTAL:>8} {sum(c['weights'] for c in counts.values()):>12} {deployed:>22}"
          f"   (trainable incl. BN affine: {trainable})")
    for block in TABLE_I:
        assert counts[block]["weights"] == expected[block]
    # the plain reading of Table I reproduces the stem, encoder and head exactly
    assert counts["Stem"]["weights"] == TABLE_I["Stem"]
    assert counts["Enc1-4"]["weights"] == TABLE_I["Enc1-4"]
    assert counts["Head"]["weights"] == TABLE_I["Head"]
    # deployed network: conv weights + one bias per conv output that has a bias or a batch norm
    assert deployed == 63_936 + 16 + (32 + 64 + 96 + 128) + (96 + 64 + 32 + 16) + 1
    assert abs(deployed - TABLE_I_TOTAL) / TABLE_I_TOTAL < 0.05
    assert trainable == 63_936 + 2 * (16 + 320 + 208) + 1


def _expected_macs() -> int:
    """Multiply-accumulates at 240x320 from the layout (each conv: weights x output pixels)."""
    px = {1: 240 * 320, 2: 120 * 160, 4: 60 * 80, 8: 30 * 40, 16: 15 * 20}
    enc = [16, 32, 64, 96, 128]
    macs = 5 * 16 * 9 * px[1] + 16 * px[1]  # stem, head
    for i, (c_in, c_out) in enumerate(itertools.pairwise(enc)):
        macs += (c_in * 9 + c_in * c_out) * px[2 ** (i + 1)]
    for (a, s, o), stride in zip([(128, 96, 96), (96, 64, 64), (64, 32, 32), (32, 16, 16)], [8, 4, 2, 1],
                                 strict=True):
        macs += ((a + s) * 9 + (a + s) * o) * px[stride]
    return macs


def test_mac_count_at_320x240() -> None:
    model = DRMNet().eval()
    with FlopCounterMode(display=False) as counter, torch.no_grad():
        model(torch.zeros(1, 5, 240, 320))
    macs = counter.get_total_flops() / 2
    print(f"\nMACs at 320x240: measured {macs / 1e9:.4f} G, layout {_expected_macs() / 1e9:.4f} G, "
          f"Table I {TABLE_I_GMAC} G")
    assert macs == _expected_macs()
    assert abs(macs / 1e9 - TABLE_I_GMAC) / TABLE_I_GMAC < 0.10


# ---------------------------------------------------------------------------------- input normalisation


def test_prepare_input_channels_known_values() -> None:
    norm = InputNorm()
    rgb = torch.full((1, 3, 240, 320), 0.5)
    rgb[:, 0] = 0.75
    depth = torch.full((1, 1, 240, 320), 5.0)
    depth[..., :10, :] = 0.0  # hole
    depth[..., 10:20, :] = 12.0  # beyond 10 m: invalid
    depth[..., 20:30, :] = 0.1  # below 0.17 m: invalid
    delta = torch.full((1, 1, 240, 320), 0.5)
    x = prepare_input(rgb, depth, delta)
    assert x.shape == (1, 5, 240, 320) and x.dtype == torch.float32
    torch.testing.assert_close(x[0, 0], torch.full((240, 320), 1.0))  # (0.75 - 0.5) / 0.25
    torch.testing.assert_close(x[0, 1], torch.zeros(240, 320))
    assert torch.all(x[0, 3, :30] == 0.0)
    expected_depth = norm.valid_offset + (1 - norm.valid_offset) * 5.0 / 10.0  # 0.6
    torch.testing.assert_close(x[0, 3, 30:], torch.full((210, 320), expected_depth))
    torch.testing.assert_close(x[0, 4], torch.full((240, 320), math.tanh(1.0)))
    # the smallest valid depth still reads well above the invalid 0
    near = prepare_input(rgb, torch.full((1, 1, 240, 320), 0.17), delta)
    assert float(near[0, 3].min()) >= norm.valid_offset


def test_prepare_input_resizes_without_blending_holes() -> None:
    depth = np.full((480, 848), 3.0, dtype=np.float32)
    depth[:, :424] = 0.0  # left half has no depth
    x = prepare_input(torch.rand(3, 480, 848), torch.from_numpy(depth)[None], torch.zeros(1, 480, 848))
    assert x.shape == (1, 5, 240, 320)
    values = np.unique(x[0, 3].numpy())
    assert values.size == 2 and values[0] == 0.0  # nearest sampling: no 1.5 m halfway depths
    assert values[1] == pytest.approx(0.2 + 0.8 * 0.3)
    assert np.all(x[0, 3, :, :150].numpy() == 0.0) and np.all(x[0, 3, :, 170:].numpy() > 0.0)


def test_prepare_input_rejects_bad_shapes() -> None:
    with pytest.raises(ValueError, match=r"rgb must have shape \(3, H, W\)"):
        prepare_input(torch.rand(4, 10, 10), torch.rand(1, 10, 10), torch.rand(1, 10, 10))
    with pytest.raises(ValueError, match="must agree in N, H and W"):
        prepare_input(torch.rand(3, 10, 10), torch.rand(1, 10, 12), torch.rand(1, 10, 10))
    with pytest.raises(ValueError, match="divisible by 16"):
        DRMNet()(torch.zeros(1, 5, 100, 100))


# ------------------------------------------------------------------------------------ inference on frames


@pytest.mark.parametrize(("h", "w"), [(240, 320), (480, 848)])
def test_reliability_shapes_and_range(h: int, w: int) -> None:
    rel = Reliability(model=_randomised_model(), backend="torch")
    frame = _frame(h, w)
    r = rel(frame)
    assert r.shape == (h, w) and r.dtype == np.float32
    assert float(r.min()) >= 0.0 and float(r.max()) <= 1.0
    assert np.all(r[~frame.valid] == 0.0)  # eqs. (2)-(3): no depth, reliability 0
    assert float(r[frame.valid].min()) > 0.0


def test_reliability_uses_previous_frame_and_handles_missing_rgb() -> None:
    rel = Reliability(model=_randomised_model(), backend="torch")
    frame = _frame(240, 320)
    moved = Frame(depth_m=frame.depth_m + np.where(frame.valid, 0.5, 0.0).astype(np.float32),
                  intrinsics=frame.intrinsics, rgb=frame.rgb)
    assert not np.allclose(rel(frame, previous=moved), rel(frame))
    # previous == current gives |delta| = 0, the same as no previous frame
    np.testing.assert_array_equal(rel(frame, previous=frame), rel(frame))
    no_rgb = _frame(240, 320, rgb=False)
    black = Frame(depth_m=no_rgb.depth_m, intrinsics=no_rgb.intrinsics, rgb=np.zeros((240, 320, 3), np.uint8))
    np.testing.assert_array_equal(rel(no_rgb), rel(black))
    with pytest.raises(ValueError, match="previous frame has shape"):
        rel(frame, previous=_frame(480, 848))


def test_reliability_ignores_a_previous_frame_from_too_long_ago() -> None:
    rel = Reliability(model=_randomised_model(), backend="torch")  # max_previous_gap_s 0.07 by default
    frame = dataclasses.replace(_frame(240, 320), timestamp_s=10.0)
    shifted = frame.depth_m + np.where(frame.valid, 0.5, 0.0).astype(np.float32)
    alone = rel(frame)
    for stamp, used in ((10.0 - 1 / 30, True), (10.0 - 2 / 30, True), (10.0 - 12 / 30, False), (10.5, False)):
        prev = dataclasses.replace(frame, depth_m=shifted, timestamp_s=stamp)
        assert np.allclose(rel(frame, previous=prev), alone) != used, stamp
    always = Reliability(model=_randomised_model(), backend="torch", max_previous_gap_s=None)
    prev = dataclasses.replace(frame, depth_m=shifted, timestamp_s=0.0)
    assert not np.allclose(always(frame, previous=prev), alone)


def test_onnxruntime_matches_torch_within_1e4() -> None:
    model = _randomised_model(seed=3)
    frame = _frame(480, 848, seed=1)
    prev = _frame(480, 848, seed=2)
    r_torch = Reliability(model=model, backend="torch")(frame, prev)
    r_ort = Reliability(model=model, backend="onnxruntime")(frame, prev)
    assert r_torch.std() > 1e-3  # a non-trivial map
    np.testing.assert_allclose(r_ort, r_torch, atol=1e-4, rtol=0)
    x = torch.rand(2, 5, 240, 320) * 2 - 0.5
    ort_out = Reliability(model=model, backend="onnxruntime").predict_input(x)
    with torch.no_grad():
        torch.testing.assert_close(ort_out, model(x), atol=1e-4, rtol=0)


def test_onnx_export_is_deterministic_and_checked_against_weights(tmp_path) -> None:
    model = _randomised_model(seed=4)
    assert onnx_bytes(model) == onnx_bytes(model)
    onnx_file = export_onnx(model, tmp_path / "drm.onnx")
    assert onnx_file.read_bytes() == onnx_bytes(model)
    frame = _frame(240, 320)
    from_file = Reliability(model=model, backend="onnxruntime", onnx_path=onnx_file)(frame)
    np.testing.assert_allclose(from_file, Reliability(model=model, backend="torch")(frame), atol=1e-4, rtol=0)
    with pytest.raises(ModelError, match="not exported from these weights"):
        Reliability(model=_randomised_model(seed=5), backend="onnxruntime", onnx_path=onnx_file)
    (tmp_path / "bad.onnx").write_bytes(b"\x08\x07garbage")
    with pytest.raises(ModelError, match=r"bad\.onnx: cannot read the ONNX file"):
        Reliability(model=model, backend="onnxruntime", onnx_path=tmp_path / "bad.onnx")
    with pytest.raises(ModelError, match="unknown DRM backend 'tensorrt'"):
        Reliability(model=model, backend="tensorrt")


def test_int8_precision_is_close_to_float_on_a_synthetic_frame() -> None:
    """The shipped weights quantised at load time (``int8_onnx_bytes``, toy calibration) against float.

    Tolerances, on valid pixels of the test frame: the network's R at 320x240 within 0.01 in the mean and
    0.05 at the 99th percentile (measured 0.002 / 0.02); the whole call (refinement and the isotonic
    calibration, whose steep steps amplify single pixels: max 0.58 measured) within 0.01 in the mean and
    0.1 at the 99th percentile (measured 0.003 / 0.04). On held-out frames AUPRC moved by <= 0.0011.
    """
    from glaresim.drm.infer import frame_input

    f32 = Reliability(backend="onnxruntime")
    i8 = Reliability(backend="onnxruntime", precision="int8")
    assert i8.precision == "int8" and f32.precision == "float"
    frame = _frame(240, 320)
    c = f32.model.config
    x = torch.from_numpy(frame_input(frame, None, c.norm, c.input_hw))
    net = (i8.predict_input(x) - f32.predict_input(x)).abs()[0, 0].numpy()[frame.valid]
    assert float(net.mean()) < 0.01 and float(np.quantile(net, 0.99)) < 0.05
    r32, r8 = f32(frame), i8(frame)
    assert np.all(r8[~frame.valid] == 0.0) and float(r8.min()) >= 0.0 and float(r8.max()) <= 1.0
    whole = np.abs(r8 - r32)[frame.valid]
    assert float(whole.mean()) < 0.01 and float(np.quantile(whole, 0.99)) < 0.1


def test_unknown_or_unsupported_precision_is_a_model_error(tmp_path) -> None:
    model = _randomised_model(seed=6)
    with pytest.raises(ModelError, match=r"key 'precision': unknown DRM precision 'fp16'; choose one of float, int8"):
        Reliability(model=model, precision="fp16")
    with pytest.raises(ModelError, match=r"key 'precision': precision 'int8' runs on onnxruntime only"):
        Reliability(model=model, backend="torch", precision="int8")
    onnx_file = export_onnx(model, tmp_path / "drm.onnx")
    with pytest.raises(ModelError, match=r"key 'precision': .* an onnx_path file runs as it is"):
        Reliability(model=model, backend="onnxruntime", onnx_path=onnx_file, precision="int8")


# ----------------------------------------------------------------------------------------- weight files


def test_weights_round_trip(tmp_path) -> None:
    model = _randomised_model(seed=6)
    path = save_model(tmp_path / "w.safetensors", model, info={"steps": 7})
    loaded, info = load_model(path)
    x = torch.rand(1, 5, 240, 320)
    with torch.no_grad():
        torch.testing.assert_close(loaded(x), model(x), atol=0, rtol=0)
    assert info.info == {"steps": 7} and info.config == model.config and len(info.sha256) == 64
    assert not loaded.training
    raw = path.read_bytes()  # safetensors: u64 header length, JSON header, raw tensor bytes (no pickle)
    header = json.loads(raw[8:8 + int.from_bytes(raw[:8], "little")])
    assert header["__metadata__"]["format"] == "glaresim-drm-v1"
    assert header["stem.conv.weight"] == {"dtype": "F32", "shape": [16, 5, 3, 3],
                                          "data_offsets": header["stem.conv.weight"]["data_offsets"]}
    a = Reliability(path, backend="torch")(_frame(240, 320))
    np.testing.assert_array_equal(a, Reliability(model=model, backend="torch")(_frame(240, 320)))


def test_weight_file_errors_name_the_file_and_problem(tmp_path, monkeypatch) -> None:
    path = save_model(tmp_path / "w.safetensors", _randomised_model(seed=7))
    raw = path.read_bytes()
    with pytest.raises(ModelError, match=r"nope\.safetensors: DRM weight file does not exist"):
        load_model(tmp_path / "nope.safetensors")
    (tmp_path / "trunc.safetensors").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ModelError, match=r"trunc\.safetensors: .*(truncated|corrupt)"):
        load_model(tmp_path / "trunc.safetensors")
    (tmp_path / "tiny.safetensors").write_bytes(raw[:5])
    with pytest.raises(ModelError, match=r"tiny\.safetensors: not a safetensors file: only 5 bytes"):
        load_model(tmp_path / "tiny.safetensors")
    flipped = bytearray(raw)
    flipped[-100] ^= 0xFF  # one byte of tensor data
    (tmp_path / "flip.safetensors").write_bytes(bytes(flipped))
    with pytest.raises(ModelError, match=r"flip\.safetensors: key 'tensors_sha256': .* the file is corrupt"):
        load_model(tmp_path / "flip.safetensors")
    header = bytearray(raw)
    header[8] = ord("#")  # first byte of the JSON header
    (tmp_path / "head.safetensors").write_bytes(bytes(header))
    with pytest.raises(ModelError, match=r"head\.safetensors: corrupt safetensors header"):
        load_model(tmp_path / "head.safetensors")
    other = save_model(tmp_path / "other.safetensors", DRMNet(DRMConfig(decoder_channels=(96, 64, 32, 8))))
    meta_swapped = weights_mod.read_tensors(other)[0]
    weights_mod.write_tensors(tmp_path / "misfit.safetensors", meta_swapped,
                              weights_mod.read_tensors(path)[1] | {"tensors_sha256": ""})
    with pytest.raises(ModelError, match=r"misfit\.safetensors: key '.*': weights do not fit DRMNet: shape"):
        load_model(tmp_path / "misfit.safetensors")
    missing = tmp_path / "models" / "drm.safetensors"
    monkeypatch.setattr(weights_mod, "default_model_path", lambda: missing)
    with pytest.raises(ModelError, match="no shipped DRM weights yet"):
        Reliability()


# ------------------------------------------------------------------------------------------- evaluation


def test_pr_histogram_matches_metrics_auprc() -> None:
    rng = np.random.default_rng(0)
    labels = rng.random(5000) < 0.2
    r = np.clip(np.where(labels, 0.3, 0.7) + rng.normal(0, 0.25, 5000), 0, 1)
    r = np.round(r * 4096) / 4096  # on bin edges: the histogram is exact
    r = np.minimum(r, 4095 / 4096)
    hist = PRHistogram()
    hist.add(1.0 - r, labels, r <= 0.3)
    expected = auprc(r, (~labels).astype(np.float32), positive="unreliable")
    assert hist.average_precision() == pytest.approx(expected, abs=1e-9)
    # hand-checked case: scores 0.9 (pos), 0.8 (neg), 0.7 (pos), 0.6 (neg) -> AP = 1/2 * 1 + 1/2 * 2/3
    small = PRHistogram(bins=10)
    small.add(np.array([0.95, 0.85, 0.75, 0.65]), np.array([True, False, True, False]),
              np.array([True, True, False, False]))
    assert small.average_precision() == pytest.approx(0.5 + 0.5 * 2 / 3)
    assert small.f1() == pytest.approx(2 * 1 / (2 * 1 + 1 + 1))


def test_local_depth_variance_baseline_on_a_plane_with_a_spike() -> None:
    depth = torch.full((1, 1, 20, 20), 2.0)
    depth[..., 10, 10] = 3.0  # a spike
    depth[..., 0, 0] = 0.0
    r = local_depth_variance_reliability(depth)
    assert float(r[0, 0, 0, 0]) == 0.0
    assert float(r[0, 0, 18, 2]) == pytest.approx(1.0)  # flat window
    # the 5x5 window around the spike: 24 samples at 2 m, one at 3 m
    mean = (24 * 2.0 + 3.0) / 25
    std = math.sqrt((24 * 4.0 + 9.0) / 25 - mean**2)
    s = std / mean
    assert float(r[0, 0, 10, 10]) == pytest.approx(1 - s / (s + 0.02), rel=1e-5)


def test_local_depth_residual_baseline_on_planes_with_a_spike() -> None:
    depth = torch.full((1, 1, 30, 30), 2.0)
    depth[..., 15, 15] = 3.0  # a spike, 50 % too far
    depth[..., 0, 0] = 0.0  # a hole
    r = local_depth_residual_reliability(depth)
    assert float(r[0, 0, 0, 0]) == 0.0
    assert float(r[0, 0, 25, 3]) == pytest.approx(1.0)  # flat window, spike out of reach
    res = math.log(1.5)  # the spike's own residual: its 120 neighbours all read 2 m
    assert float(r[0, 0, 15, 15]) == pytest.approx(1 - res / (res + 0.02), rel=1e-5)
    near = math.log(1.5) / 120  # a neighbour's reference holds the spike once among 120 pixels
    assert float(r[0, 0, 15, 16]) == pytest.approx(1 - near / (near + 0.02), rel=1e-5)
    # a tilted plane (depth rising 1 % per column) is not penalised, the spike on it is
    cols = torch.arange(30, dtype=torch.float32)
    tilted = (2.0 * 1.01**cols).expand(1, 1, 30, 30).clone()
    tilted[..., 15, 15] *= 1.05
    rt = local_depth_residual_reliability(tilted)
    assert float(rt[0, 0, 5:25, 5:10].min()) > 0.99
    assert float(rt[0, 0, 15, 15]) < 0.35
    lone = torch.zeros((1, 1, 12, 12))
    lone[..., 6, 6] = 1.0  # valid, with no valid neighbour to compare with
    assert float(local_depth_residual_reliability(lone)[0, 0, 6, 6]) == 1.0
    with pytest.raises(ValueError, match="odd"):
        local_depth_residual_reliability(depth, window_px=4)


def test_realisation_frequency_oracle_known_counts() -> None:
    from glaresim.drm.evaluate import realisation_frequency_reliability

    # 4 realisations of 3 pixels: always reliable; unreliable in 2 of 4; valid only in realisation 0
    unreliable = np.array([[0, 1, 0], [0, 1, 0], [0, 0, 0], [0, 0, 0]], bool)[:, None, :]
    valid = np.array([[1, 1, 1], [1, 1, 0], [1, 1, 0], [1, 1, 0]], bool)[:, None, :]
    r = realisation_frequency_reliability(unreliable, valid, prior=0.0)
    assert r.shape == (4, 1, 3)
    np.testing.assert_allclose(r[:, 0, 0], 1.0)
    # leave one out: realisation 0 sees the others' 1 bad of 3, realisation 2 sees 2 bad of 3
    np.testing.assert_allclose(r[:, 0, 1], [2 / 3, 2 / 3, 1 / 3, 1 / 3])
    # realisation 0 has no other valid one to learn from; the others see realisation 0 reliable
    np.testing.assert_allclose(r[:, 0, 2], [0.5, 1.0, 1.0, 1.0])
    smoothed = realisation_frequency_reliability(unreliable, valid, prior=1.0)
    assert smoothed[0, 0, 1] == pytest.approx((2 + 1) / (3 + 2))
    assert smoothed[0, 0, 2] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="K >= 2"):
        realisation_frequency_reliability(unreliable[:1], valid[:1])


def test_evaluate_reliability_oracle_and_baselines() -> None:
    from glaresim.drm.toy import ToyGlareDataset

    items = [ToyGlareDataset(3, 40, 48, n_scenes=3, seed=0)[i] for i in range(3)]
    report = evaluate_reliability(items, lambda it: it["reliability_binary"][None])
    for level in ("L0", "L1", "L2", "all"):
        assert report[level]["drm"]["auprc_all"] == pytest.approx(1.0)
        assert report[level]["drm"]["f1_all"] == pytest.approx(1.0)
    allr = report["all"]
    assert allr["drm"]["auprc_valid"] == pytest.approx(1.0)
    # validity cannot rank pixels that have depth: its AP there is the positive rate
    assert allr["validity"]["auprc_valid"] == pytest.approx(allr["unreliable_rate_valid"])
    assert allr["validity"]["f1_valid"] == 0.0
    assert allr["frames"] == 3 and report["L1"]["frames"] == 1


def test_to_native_masks_invalid_depth() -> None:
    r = torch.full((1, 1, 240, 320), 0.8)
    depth = torch.full((1, 1, 480, 848), 2.0)
    depth[..., 100, 200] = 0.0
    out = to_native(r, depth)
    assert out.shape == (1, 1, 480, 848)
    assert float(out[0, 0, 100, 200]) == 0.0
    torch.testing.assert_close(out[0, 0, 0], torch.full((848,), 0.8))


def test_inference_input_matches_the_dataset_items() -> None:
    """A native 848x480 frame gives the network the same input as the dataset's 320x240 training item."""
    from glaresim.dataset.torch_dataset import frame_to_item
    from glaresim.labels import compute_labels

    frame = _frame(480, 848, seed=9)
    labelled = Frame(depth_m=frame.depth_m, intrinsics=frame.intrinsics, rgb=frame.rgb,
                     labels=compute_labels(frame.depth_m, np.full(frame.shape, 2.0, np.float32)))
    item = frame_to_item(labelled, None, (320, 240), frame_id="f")
    native = prepare_input(torch.from_numpy(frame.rgb.transpose(2, 0, 1).astype(np.float32) / 255.0),
                           torch.from_numpy(frame.depth_m)[None], torch.zeros(1, 480, 848))
    small = prepare_input(item["rgb"], item["depth_m"], item["delta_depth_m"])
    torch.testing.assert_close(native, small, atol=1e-6, rtol=0)


def test_numpy_frame_path_equals_the_torch_functions() -> None:
    from glaresim.drm.infer import frame_input, frame_tensors, native_reliability

    frame, prev = _frame(480, 848, seed=11), _frame(480, 848, seed=12)
    norm = InputNorm()
    x_np = frame_input(frame, prev, norm, (240, 320))
    x_t = prepare_input(*frame_tensors(frame, prev), norm)
    with pytest.raises(ValueError, match=r"previous depth must have shape \(480, 848\), got \(96, 160\)"):
        frame_input(frame, _frame(96, 160, seed=1), norm, (240, 320))
    np.testing.assert_allclose(x_np, x_t.numpy(), atol=1e-6, rtol=0)
    r = torch.rand(1, 1, 240, 320)
    d = torch.from_numpy(frame.depth_m)[None, None]
    # OpenCV's float bilinear weights are a little coarser than torch's: agree to 5e-5 (R is in [0, 1])
    np.testing.assert_allclose(native_reliability(r[0, 0].numpy(), frame.depth_m, norm),
                               to_native(r, d, norm)[0, 0].numpy(), atol=5e-5, rtol=0)


def test_model_without_temporal_input_sees_zero_difference(tmp_path) -> None:
    from glaresim.drm.infer import frame_input, frame_tensors

    norm = InputNorm(temporal=False)
    frame, prev = _frame(240, 320, seed=3), _frame(240, 320, seed=4)
    prev = Frame(depth_m=prev.depth_m + np.float32(0.3) * (prev.depth_m > 0), intrinsics=prev.intrinsics)
    assert np.all(frame_input(frame, prev, norm, (240, 320))[0, 4] == 0.0)
    x_t = prepare_input(*frame_tensors(frame, prev), norm)
    assert torch.all(x_t[0, 4] == 0.0)
    assert float(prepare_input(*frame_tensors(frame, prev), InputNorm())[0, 4].max()) > 0.1
    # the switch travels with the weights; files without it (v0) read as temporal=True
    model = DRMNet(DRMConfig(norm=norm))
    path = save_model(tmp_path / "m.safetensors", model)
    assert load_model(path)[0].config.norm.temporal is False
    d = DRMConfig().to_dict()
    d["norm"].pop("temporal")
    assert DRMConfig.from_dict(d).norm.temporal is True


def test_evaluate_by_depth_band_separates_range_from_what_a_score_finds() -> None:
    """Near pixels 10 % unreliable, far ones 90 %: a score that only knows depth ranks well over all ranges
    but has the band's base rate as AP within each band; an oracle has 1 in every band."""
    rng = np.random.default_rng(0)
    h, w = 40, 50
    depth = np.where(np.arange(w)[None, :] < w // 2, 1.5, 5.0).repeat(h, 0).astype(np.float32)
    bad = np.where(depth < 2, rng.random((h, w)) < 0.1, rng.random((h, w)) < 0.9)
    item = {
        "depth_m": torch.from_numpy(depth)[None], "valid": torch.ones(1, h, w),
        "reliability_binary": torch.from_numpy((~bad).astype(np.float32))[None],
        "rgb": torch.zeros(3, h, w), "delta_depth_m": torch.zeros(1, h, w), "glare_level": "L1",
    }
    by_range = evaluate_reliability([item], lambda it: (1.0 - it["depth_m"] / 10.0)[None], baselines=False)
    oracle = evaluate_reliability([item], lambda it: it["reliability_binary"][None], baselines=False)
    bands = by_range["L1"]["by_depth"]
    assert set(bands) == {"0-2m", "4-6m"}  # bands without pixels are left out
    assert bands["0-2m"]["valid_pixels"] == h * w // 2
    assert bands["0-2m"]["unreliable_rate_valid"] == pytest.approx(bad[depth < 2].mean())
    for name, band in bands.items():
        assert band["drm"]["auprc_valid"] == pytest.approx(band["unreliable_rate_valid"]), name
        assert oracle["L1"]["by_depth"][name]["drm"]["auprc_valid"] == pytest.approx(1.0)
    assert by_range["L1"]["drm"]["auprc_valid"] > 0.8  # ranking by range alone scores high over all bands
    with pytest.raises(ValueError, match="increase"):
        evaluate_reliability([item], lambda it: it["valid"][None], depth_bands_m=(0.0, 3.0, 2.0))
