"""Reliability calibration (glaresim.drm.calibrate): ECE and diagram maths, the PAV fit, weight files,
Reliability, evaluation and the ``glaresim drm calibrate`` command."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from glaresim import cli
from glaresim.drm import DRMNet, Reliability, load_model, save_model
from glaresim.drm.calibrate import (
    LUT_SIZE,
    ReliabilityCalibration,
    ReliabilityHistogram,
    expected_calibration_error,
    fit_calibration,
    plot_reliability_diagram,
    reliability_diagram,
)
from glaresim.drm.evaluate import evaluate_reliability
from glaresim.drm.refine import NativeRefinement
from glaresim.drm.weights import read_tensors, set_calibration, set_refinement, write_tensors
from glaresim.errors import ModelError
from glaresim.frame import Frame, Intrinsics


def test_ece_and_diagram_on_a_hand_computed_example() -> None:
    r = np.array([0.1, 0.2, 0.3, 0.6, 0.9, 1.0])
    reliable = np.array([0, 0, 1, 1, 1, 0])
    # bin [0, 0.5): mean R 0.2, 1 of 3 reliable; bin [0.5, 1]: mean R 0.8333, 2 of 3 reliable (R = 1 included)
    assert expected_calibration_error(r, reliable, bins=2) == pytest.approx(0.15)
    rows = reliability_diagram(r, reliable, bins=2)
    assert [(row["lo"], row["hi"], row["count"]) for row in rows] == [(0.0, 0.5, 3.0), (0.5, 1.0, 3.0)]
    assert rows[0]["mean_predicted"] == pytest.approx(0.2) and rows[0]["observed_frequency"] == pytest.approx(1 / 3)
    assert rows[1]["mean_predicted"] == pytest.approx(2.5 / 3)
    assert rows[1]["observed_frequency"] == pytest.approx(2 / 3)
    empty = reliability_diagram(np.array([0.05, 0.95]), np.array([0.0, 1.0]), bins=4)
    assert [row["count"] for row in empty] == [1.0, 0.0, 0.0, 1.0] and empty[1]["mean_predicted"] is None
    # weights count as repeated pixels; a soft target is a mean
    assert expected_calibration_error([0.5, 0.5], [1.0, 0.0], weights=[3.0, 1.0], bins=1) == pytest.approx(0.25)
    assert expected_calibration_error([0.5], [0.7], bins=1) == pytest.approx(0.2)
    assert np.isnan(expected_calibration_error([], []))
    hist = ReliabilityHistogram(2)
    hist.add(r[:3], reliable[:3])
    hist.add(r[3:], reliable[3:])  # streaming = all at once
    assert hist.ece() == pytest.approx(0.15) and hist.n == 6
    with pytest.raises(ValueError, match="one size"):
        expected_calibration_error(r, reliable[:2])
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        expected_calibration_error(np.array([1.5]), np.array([1.0]))


def test_pav_on_four_pixels_pools_the_violator() -> None:
    """Targets 0, 1, 0, 1 at R 0.1..0.4: PAV pools the middle two to 0.5; knots at the block ends."""
    cal = fit_calibration(np.array([0.1, 0.2, 0.3, 0.4]), np.array([0.0, 1.0, 0.0, 1.0]))
    np.testing.assert_allclose(cal.x, [0.1, 0.2, 0.3, 0.4])
    np.testing.assert_allclose(cal.y, [0.0, 0.5, 0.5, 1.0])
    # apply reads a table of the map at 1 / LUT_SIZE steps: off by at most slope (5) x 0.5 / LUT_SIZE
    np.testing.assert_allclose(cal.apply(np.array([0.0, 0.05, 0.15, 0.25, 0.35, 0.9])),
                               [0.0, 0.0, 0.25, 0.5, 0.75, 1.0], atol=5 * 0.5 / LUT_SIZE + 1e-7)
    np.testing.assert_allclose(cal.apply_exact(np.array([0.0, 0.15, 0.35])), [0.0, 0.25, 0.75], atol=1e-7)
    assert cal.fit["pixels"] == 4 and cal.fit["knots"] == 4
    # invalid pixels (R = 0) are left out of the fit: adding many of them changes nothing
    same = fit_calibration(np.r_[np.zeros(100), 0.1, 0.2, 0.3, 0.4], np.r_[np.zeros(100), 0.0, 1.0, 0.0, 1.0])
    assert same.x == cal.x and same.y == cal.y
    with pytest.raises(ValueError, match="no valid pixels"):
        fit_calibration(np.zeros(5), np.zeros(5))
    with pytest.raises(ValueError, match="max_knots"):
        fit_calibration(np.array([0.5]), np.array([1.0]), max_knots=1)


def test_pav_calibrates_a_cubic_miscalibration() -> None:
    """True P(reliable | R) = R**3: raw ECE about 1/4 (the integral of R - R**3), calibrated < 0.02 on new
    pixels, and the map follows R**3."""
    rng = np.random.default_rng(7)
    r = rng.random(400_000)
    reliable = (rng.random(r.size) < r ** 3).astype(np.float64)
    cal = fit_calibration(r, reliable, max_knots=32)
    x, y = np.asarray(cal.x), np.asarray(cal.y)
    assert 2 <= len(x) <= 32 and (np.diff(x) > 0).all() and (np.diff(y) >= 0).all()
    assert x.min() >= 0 and x.max() <= 1 and y.min() >= 0 and y.max() <= 1
    r_new = rng.random(200_000)
    reliable_new = rng.random(r_new.size) < r_new ** 3
    raw = expected_calibration_error(r_new, reliable_new)
    calibrated = expected_calibration_error(cal.apply(r_new), reliable_new)
    print(f"\ncubic: ECE raw {raw:.4f}, calibrated {calibrated:.4f}, in-sample {cal.fit['ece_after']:.4f}")
    assert raw > 0.1 and raw == pytest.approx(0.25, abs=0.01)
    assert calibrated < 0.02
    assert cal.fit["ece_before"] > 0.1 and cal.fit["ece_after"] < 0.02
    grid = np.linspace(0.05, 1.0, 20)
    np.testing.assert_allclose(cal.apply(grid), grid ** 3, atol=0.05)
    assert len(cal.fit["diagram_after"]) == 15


def test_calibration_dict_validation_names_the_key() -> None:
    cal = ReliabilityCalibration(x=(0.2, 0.8), y=(0.1, 0.9), fit={"frames": 3})
    assert ReliabilityCalibration.from_dict(json.loads(json.dumps(cal.to_dict()))) == cal
    for bad, match in (
        ({"y": [0.1]}, "no 'x' knots"),
        ({"x": [0.1]}, "no 'y' knots"),
        ({"x": [0.5, 0.2], "y": [0.1, 0.2]}, "'x' must increase"),
        ({"x": [0.2, 0.5], "y": [0.9, 0.2]}, "'y' must not decrease"),
        ({"x": [0.2, 1.5], "y": [0.1, 0.2]}, r"'x' must hold finite numbers in \[0, 1\]"),
        ({"x": ["a"], "y": [0.1]}, "'x' must be a list of numbers"),
        ({"x": [0.1, 0.2], "y": [0.1]}, "as many 'y' as 'x'"),
        ({"x": [0.1], "y": [0.1], "fit": [1]}, "'fit' must be a dict"),
        ([0.1], "JSON object"),
    ):
        with pytest.raises(ValueError, match=match):
            ReliabilityCalibration.from_dict(bad)


def _plane_frame(h: int = 96, w: int = 128, seed: int = 3) -> Frame:
    rng = np.random.default_rng(seed)
    depth = (np.linspace(1.5, 3.0, w)[None, :] * (1.0 + 0.002 * rng.standard_normal((h, w)))).astype(np.float32)
    depth[rng.random((h, w)) < 0.05] = 0.0
    return Frame(depth_m=depth, intrinsics=Intrinsics(100.0, 100.0, (w - 1) / 2, (h - 1) / 2, w, h),
                 rgb=rng.integers(0, 256, (h, w, 3), dtype=np.uint8))


def test_calibration_lives_in_the_weight_file_and_reliability_applies_it_last(tmp_path) -> None:
    torch.manual_seed(0)
    path = save_model(tmp_path / "w.safetensors", DRMNet(), {"steps": 3})
    assert load_model(path)[1].calibration is None
    frame = _plane_frame()
    plain = Reliability(path, backend="torch")(frame)
    lo, hi = float(plain[plain > 0].min()), float(plain.max())
    cal = ReliabilityCalibration(x=(lo, (lo + hi) / 2, hi), y=(0.05, 0.3, 0.95), fit={"frames": 1})
    set_calibration(path, cal)
    _, info = load_model(path)
    assert info.calibration == cal and info.info == {"steps": 3}
    calibrated = Reliability(path, backend="torch")(frame)
    expected = np.where(plain > 0, np.interp(plain, cal.x, cal.y), 0.0)
    # apply reads the map from a table at LUT_SIZE steps of R; the steep map here (slope up to ~15) turns a
    # step, or a last-bit difference between two passes of the network, into up to ~2e-4
    tol = 5e-4
    np.testing.assert_allclose(calibrated, expected, atol=tol)
    assert calibrated.dtype == np.float32 and (calibrated[frame.depth_m == 0] == 0).all()
    assert not np.allclose(calibrated, plain) and float(calibrated.max()) == pytest.approx(0.95, abs=tol)
    np.testing.assert_array_equal(Reliability(path, backend="torch", calibrate=False)(frame), plain)
    rel = Reliability(path, backend="torch")
    batch = rel.predict(torch.from_numpy(frame.rgb.transpose(2, 0, 1).copy()).float()[None] / 255,
                        torch.from_numpy(frame.depth_m)[None, None], torch.zeros(1, 1, *frame.shape))
    # the batch path calibrates too (its R differs by ~1e-6, which may cross one step of the table)
    np.testing.assert_allclose(batch[0, 0].numpy(), calibrated, atol=tol)
    raw = rel.predict(torch.from_numpy(frame.rgb.transpose(2, 0, 1).copy()).float()[None] / 255,
                      torch.from_numpy(frame.depth_m)[None, None], torch.zeros(1, 1, *frame.shape), refine=False)
    np.testing.assert_allclose(raw[0, 0].numpy(), plain, atol=1e-5)  # refine=False: the network alone
    other = ReliabilityCalibration(x=(0.0, 1.0), y=(0.0, 0.5))
    np.testing.assert_allclose(Reliability(path, backend="torch", calibrate=other)(frame), 0.5 * plain,
                               atol=0.5 / LUT_SIZE + 1e-6)
    # with a refinement, the calibration comes after it; setting a refinement drops the calibration
    ref = NativeRefinement(windows_px=(5,), bias=0.2, drm_weight=0.5, residual_weights=(-0.4,))
    both = set_refinement(path, ref, tmp_path / "both.safetensors", keep_calibration=True)
    refined = Reliability(both, backend="torch", calibrate=False)(frame)
    np.testing.assert_allclose(Reliability(both, backend="torch")(frame), cal.apply(refined), atol=1e-7)
    assert load_model(set_refinement(path, ref, tmp_path / "dropped.safetensors"))[1].calibration is None
    assert load_model(set_calibration(path, None, tmp_path / "none.safetensors"))[1].calibration is None
    assert read_tensors(path)[1]["tensors_sha256"] == read_tensors(tmp_path / "none.safetensors")[1][
        "tensors_sha256"]
    with pytest.raises(ModelError, match="calibrate must be"):
        Reliability(path, backend="torch", calibrate="sometimes")
    pytest.importorskip("onnxruntime")
    # onnxruntime against torch: float noise, which may cross one step of the table
    np.testing.assert_allclose(Reliability(path, backend="onnxruntime")(frame), calibrated, atol=tol)


def test_bad_calibration_metadata_names_the_file(tmp_path) -> None:
    torch.manual_seed(0)
    path = save_model(tmp_path / "w.safetensors", DRMNet(), {})
    tensors, meta = read_tensors(path)
    meta = {k: v for k, v in meta.items() if k != "tensors_sha256"}
    for value, match in (("{not json", "malformed reliability calibration"),
                         (json.dumps({"x": [0.1, 0.5], "y": [0.9, 0.2]}), "'y' must not decrease"),
                         (json.dumps({"x": [0.1]}), "no 'y' knots")):
        write_tensors(tmp_path / "bad.safetensors", tensors, {**meta, "calibration": value})
        with pytest.raises(ModelError, match=rf"bad\.safetensors: key 'calibration': .*{match}"):
            load_model(tmp_path / "bad.safetensors")


def test_evaluation_reports_ece_of_drm_against_the_binary_target() -> None:
    from glaresim.drm.toy import ToyGlareDataset

    data = ToyGlareDataset(3, 40, 60, n_scenes=3, seed=2)
    items = [data[i] for i in range(len(data))]
    oracle = evaluate_reliability(items, lambda it: it["reliability_binary"][None], baselines=False)
    half = evaluate_reliability(items, lambda it: 0.5 * (it["valid"][None] > 0).float(), baselines=False)
    for level in ("L0", "L1", "L2", "all"):
        assert oracle[level]["drm"]["ece_valid"] == pytest.approx(0.0)
        # R = 0.5 everywhere: ECE = |0.5 - share of reliable valid pixels|
        assert half[level]["drm"]["ece_valid"] == pytest.approx(abs(0.5 - (1 - half[level]["unreliable_rate_valid"])))
        rows = half[level]["drm"]["reliability_diagram"]
        assert sum(row["count"] for row in rows) == half[level]["valid_pixels"]
    assert "ece_valid" not in evaluate_reliability(items[:1], lambda it: it["reliability_binary"][None])["all"][
        "validity"]


def test_reliability_diagram_png(tmp_path) -> None:
    rows = reliability_diagram(np.linspace(0.01, 1.0, 100), np.linspace(0.0, 1.0, 100) > 0.5)
    out = plot_reliability_diagram({"before": rows, "after": rows}, tmp_path / "d" / "diagram.png", title="t")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_calibrate_cli_fits_on_held_out_scenes_and_the_card_shows_ece(tmp_path, capsys) -> None:
    from jobs_helpers import plane_dataset, train_tiny

    data = plane_dataset(tmp_path / "ds")
    weights = train_tiny([data], tmp_path / "w.safetensors")
    _, info = load_model(weights)
    capsys.readouterr()
    png = tmp_path / "calibration.png"
    assert cli.main(["drm", "calibrate", str(weights), str(data), "--png", str(png)]) == 0
    out = capsys.readouterr().out
    assert "fitted on 3 frames" in out and "skipped 3 frames of training scenes" in out and "ECE" in out
    cal = load_model(weights)[1].calibration
    assert cal is not None and cal.fit["frames"] == 3 and cal.fit["target"] == "binary"
    assert cal.fit["scenes"] == info.info["val_scenes"] and cal.fit["ece_after"] <= cal.fit["ece_before"] + 1e-9
    assert png.read_bytes()[:4] == b"\x89PNG"
    from glaresim.drm.calibrate import calibrate_directory

    some = calibrate_directory(weights, [data], frames=2, target="soft", skip_train_scenes=False)
    assert some.fit["frames"] == 2 and some.fit["skipped_train_frames"] == 0 and some.fit["target"] == "soft"
    report_path, diagram = tmp_path / "eval.json", tmp_path / "models" / "diagram.png"
    assert cli.main(["drm", "eval", str(data), "--model", str(weights), "--out", str(report_path),
                     "--png", str(diagram)]) == 0
    report = json.loads(report_path.read_text())
    assert 0.0 <= report["all"]["drm"]["ece_valid"] <= 1.0 and "ece_valid" in report["all"]["drm_network"]
    assert report["_meta"]["calibration_frames_in_sample"] == 3 and diagram.is_file()
    card = tmp_path / "models" / "MODEL_CARD.md"
    assert cli.main(["drm", "card", "--model", str(weights), "--eval", str(report_path), "--out", str(card)]) == 0
    text = card.read_text()
    assert "## Reliability calibration" in text and "| level | DRM ECE | network alone ECE |" in text
    assert "](diagram.png)" in text and "partly in-sample" in text
    old = {lv: {k: v for k, v in r.items()} for lv, r in report.items()}
    for lv, r in old.items():  # a report written before calibration existed still makes a card
        if not lv.startswith("_"):
            r["drm"] = {k: v for k, v in r["drm"].items() if k not in ("ece_valid", "reliability_diagram")}
    (tmp_path / "old.json").write_text(json.dumps(old))
    assert cli.main(["drm", "card", "--model", str(weights), "--eval", str(tmp_path / "old.json"),
                     "--out", str(card)]) == 0
    assert "DRM ECE" not in card.read_text()
    capsys.readouterr()
    assert cli.main(["drm", "calibrate", str(weights), str(tmp_path / "missing")]) == 2
    assert "missing" in capsys.readouterr().err
    only_train = plane_dataset(tmp_path / "train_only", (info.info["train_scenes"][0].split("/")[0],), 2)
    assert cli.main(["drm", "calibrate", str(weights), str(only_train)]) == 2
    assert "scenes the weights were trained on" in capsys.readouterr().err
    assert cli.main(["drm", "refine", str(data), "--model", str(weights), "--windows", "5",
                     "--pixels-per-frame", "200"]) == 0
    assert "removed its calibration" in capsys.readouterr().out and load_model(weights)[1].calibration is None


def test_per_width_maps_replace_the_general_one_only_at_their_width(tmp_path) -> None:
    general = ReliabilityCalibration(x=(0.0, 1.0), y=(0.0, 0.5), fit={"frames": 2})
    at_128 = ReliabilityCalibration(x=(0.0, 1.0), y=(0.0, 0.9), fit={"frames": 1, "native_sizes": [[128, 96]]})
    cal = general.with_width(128, at_128)
    assert cal.for_width(128) == at_128 and cal.for_width(96) is cal and general.by_width == {}
    r = np.full((4, 128), 0.5, np.float32)
    np.testing.assert_allclose(cal.apply_native(r), 0.45, atol=1e-4)
    np.testing.assert_allclose(cal.apply_native(r[:, :96]), 0.25, atol=1e-4)
    np.testing.assert_allclose(cal.apply(r), 0.25, atol=1e-4)  # apply is the general map at any size
    d = json.loads(json.dumps(cal.to_dict()))
    assert ReliabilityCalibration.from_dict(d) == cal and list(d["by_width"]) == ["128"]
    assert "by_width" not in general.to_dict()  # files without per-width maps keep their old bytes
    for bad, match in (({**d, "by_width": {"wide": d["by_width"]["128"]}}, "widths in pixels"),
                       ({**d, "by_width": {"0": d["by_width"]["128"]}}, "widths in pixels"),
                       ({**d, "by_width": {"128": d}}, "without maps of its own"),
                       ({**d, "by_width": [1]}, "'by_width' must be a JSON object")):
        with pytest.raises(ValueError, match=match):
            ReliabilityCalibration.from_dict(bad)
    # Reliability picks the map of the frame's width
    torch.manual_seed(0)
    path = save_model(tmp_path / "w.safetensors", DRMNet(), {"steps": 1})
    set_calibration(path, cal)
    assert load_model(path)[1].calibration == cal
    for w, own in ((128, at_128), (96, general)):
        frame = _plane_frame(w=w)
        plain = Reliability(path, backend="torch", calibrate=False)(frame)
        np.testing.assert_allclose(Reliability(path, backend="torch")(frame), own.apply(plain), atol=1e-6)


def test_calibrate_cli_per_width_keeps_the_general_map(tmp_path, capsys) -> None:
    from jobs_helpers import plane_dataset, train_tiny

    data = plane_dataset(tmp_path / "ds")
    weights = train_tiny([data], tmp_path / "w.safetensors")
    capsys.readouterr()
    assert cli.main(["drm", "calibrate", str(weights), str(data), "--per-width"]) == 2
    assert "needs a general calibration" in capsys.readouterr().err
    assert cli.main(["drm", "calibrate", str(weights), str(data)]) == 0
    general = load_model(weights)[1].calibration
    assert cli.main(["drm", "calibrate", str(weights), str(data), "--per-width", "--max-knots", "3"]) == 0
    out = capsys.readouterr().out
    cal = load_model(weights)[1].calibration
    (width, own), = cal.by_width.items()
    assert f"frames {width} px wide use this map" in out and [width] == sorted({w for w, _ in own.fit["native_sizes"]})
    assert (cal.x, cal.y) == (general.x, general.y) and len(own.x) <= 3
    card = tmp_path / "MODEL_CARD.md"
    assert cli.main(["drm", "card", "--model", str(weights), "--out", str(card)]) == 0
    assert f"Frames {width} px wide use a map of their own" in card.read_text()
