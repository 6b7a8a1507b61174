"""Native refinement of DRM's R (glaresim.drm.refine): residual maths, the fit, weight files, Reliability."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from glaresim.drm import DRMNet, Reliability, load_model, save_model
from glaresim.drm.evaluate import PRHistogram, evaluate_reliability
from glaresim.drm.refine import (
    NativeRefinement,
    _dense_table,
    _feature_terms,
    _table_bins_of,
    fit_refinement,
    local_log_residual,
    refinement_features,
)
from glaresim.drm.weights import read_tensors, set_refinement, write_tensors
from glaresim.errors import ModelError
from glaresim.frame import Frame, Intrinsics


def _noisy_plane(seed: int, h: int = 48, w: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """A slanted wall, 1.5 m at the left edge to 3 m at the right, with 0.2 % noise, 4 % holes and 5 % of
    pixels 6 % too far (so depth alone cannot tell them); returns depth, is_off."""
    rng = np.random.default_rng(seed)
    depth = np.linspace(1.5, 3.0, w)[None, :] * (1.0 + 0.002 * rng.standard_normal((h, w)))
    off = rng.random((h, w)) < 0.05
    depth[off] *= 1.06
    depth[rng.random((h, w)) < 0.04] = 0.0
    return depth.astype(np.float32), off & (depth > 0)


def test_native_residual_is_the_relative_error_against_the_neighbours() -> None:
    plane = np.full((20, 20), 3.0, np.float32)
    assert float(np.abs(local_log_residual(plane, 5)).max()) < 1e-12  # exactly flat: nothing to see
    plane[10, 10] = 3.3
    res = local_log_residual(plane, 5)
    assert res[10, 10] == pytest.approx(math.log(1.1))
    assert res[10, 11] == pytest.approx(math.log(1.1) / 24)  # the spike is one of its 24 neighbours
    plane[0:3, 0:3] = 0.0
    lone = np.zeros((9, 9), np.float32)
    lone[4, 4] = 2.0
    assert local_log_residual(lone, 5)[4, 4] == 0.0  # nothing to compare with
    assert local_log_residual(plane, 5)[1, 1] == 0.0  # a hole
    with pytest.raises(ValueError, match="odd"):
        local_log_residual(plane, 6)


def test_identity_refinement_keeps_r_and_zeroes_holes() -> None:
    depth, _ = _noisy_plane(1)
    r = np.random.default_rng(1).uniform(0.05, 0.95, depth.shape).astype(np.float32)
    r[depth == 0] = 0.0
    ident = NativeRefinement(windows_px=(5,), bias=0.0, drm_weight=1.0, residual_weights=(0.0,))
    out = ident.apply(r, depth)
    assert out.dtype == np.float32 and out.shape == depth.shape
    np.testing.assert_allclose(out[depth > 0], r[depth > 0], atol=2e-4)  # logit epsilon only
    assert (out[depth == 0] == 0).all()
    feats = refinement_features(r, depth, (5, 11))
    assert feats.shape == (*depth.shape, 4) and np.isfinite(feats).all()
    with pytest.raises(ValueError, match="one residual weight per window"):
        NativeRefinement(windows_px=(5, 11), residual_weights=(0.0,))
    with pytest.raises(ValueError, match="finite"):
        NativeRefinement(windows_px=(5,), residual_weights=(float("nan"),))
    with pytest.raises(ValueError, match="of one shape"):
        ident.apply(r[:10], depth)


def _items(seeds: range) -> list[dict]:
    items = []
    for s in seeds:
        depth, off = _noisy_plane(s)
        valid = depth > 0
        soft = np.where(valid, np.where(off, 0.05, 0.9), 0.0).astype(np.float32)
        items.append({
            "rgb": torch.zeros(3, *depth.shape), "depth_m": torch.from_numpy(depth)[None],
            "delta_depth_m": torch.zeros(1, *depth.shape), "valid": torch.from_numpy(valid.astype(np.float32))[None],
            "reliability_soft": torch.from_numpy(soft)[None],
            "reliability_binary": torch.from_numpy((valid & ~off).astype(np.float32))[None], "glare_level": "L1",
        })
    return items


def _apply_numpy(ref: NativeRefinement, r_drm: np.ndarray, depth_m: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """``apply`` as NumPy operations on whole frames: the float32 features, weighted and summed in order."""
    z = np.full(r_drm.shape, ref.bias, dtype=np.float32)
    terms = list(_feature_terms(r_drm, np.where(valid, depth_m, 0.0), ref.windows_px, np.float32))
    for weight, term in zip(ref.weights[:-1], terms[:-1], strict=True):
        z += np.float32(weight) * term
    if ref.table_bins:  # the pair tables come before the log-depth term, as in the kernels
        for term in _table_terms(ref, terms, dense=_dense_table(ref) is not None):
            z += term
    z += np.float32(ref.weights[-1]) * terms[-1]
    return np.where(valid, 1.0 / (1.0 + np.exp(-np.clip(z, -60.0, 60.0))), 0.0).astype(np.float32)


def _table_terms(ref: NativeRefinement, terms: list[np.ndarray], dense: bool) -> list[np.ndarray]:
    """The pair tables' logit terms, to be added to z in order: one per pair, or the one lookup in the dense
    table they are summed into (``_dense_table``)."""
    lo, hi = (np.array([r[k] for r in ref.table_ranges], np.float32) for k in (0, 1))
    b = _table_bins_of(np.stack(terms, axis=-1).reshape(-1, len(terms)), lo, hi, ref.table_bins)
    if dense:
        features, table = _dense_table(ref)
        index = np.ravel_multi_index(tuple(b[:, f] for f in features), (ref.table_bins,) * len(features))
        return [table[index].reshape(terms[0].shape)]
    return [np.asarray(table, np.float32)[b[:, p] * ref.table_bins + b[:, q]].reshape(terms[0].shape)
            for (p, q), table in zip(ref.table_pairs, ref.tables, strict=True)]


def _tabled(windows: tuple[int, ...] = (5, 11, 21), bins: int = 4, seed: int = 0, **weights: float) -> NativeRefinement:
    """A refinement with random pair tables over every pair of its features."""
    rng = np.random.default_rng(seed)
    n = 2 + len(windows)
    pairs = tuple((p, q) for p in range(n) for q in range(p + 1, n))
    residual = weights.pop("residual_weights", (-0.1,) * len(windows))
    return NativeRefinement(windows_px=windows, residual_weights=residual,
                            table_bins=bins, table_ranges=((-6.0, 6.0), *((-4.0, 5.0),) * len(windows), (-1.0, 2.0)),
                            table_pairs=pairs, tables=tuple(tuple(rng.normal(0, 0.5, bins * bins)) for _ in pairs),
                            **weights)


@pytest.mark.parametrize("case", ["float32", "nan_inf_and_r_outside_0_1", "float64", "tables", "tables_pairwise"])
def test_fused_apply_gives_the_numpy_sequence_bit_for_bit(case: str) -> None:
    """The fused kernels do the same float32 operations in the same order as the whole-frame NumPy steps."""
    rng = np.random.default_rng(3)
    h, w = 60, 90
    depth = rng.uniform(0.3, 8.0, (h, w)).astype(np.float32)
    depth[rng.random((h, w)) < 0.1] = 0.0
    r = rng.uniform(0.0, 1.0, (h, w)).astype(np.float32)
    if case == "nan_inf_and_r_outside_0_1":
        depth[rng.random((h, w)) < 0.02] = np.nan
        depth[rng.random((h, w)) < 0.02] = np.inf
        r = (1.4 * r - 0.2).astype(np.float32)
        r[0, :5] = np.nan
    if case == "float64":
        depth, r = depth.astype(np.float64), r.astype(np.float64)
    ref = NativeRefinement(windows_px=(5, 11, 21), bias=-0.4, drm_weight=0.32,
                           residual_weights=(-0.1, -0.24, -0.33), log_depth_weight=-0.05)
    if case.startswith("tables"):
        # 4 bins over 5 features fit one dense table (1024 cells); 16 bins (16 ** 5 cells) go pair by pair
        ref = _tabled(bins=4 if case == "tables" else 16, bias=-0.4, drm_weight=0.32,
                      residual_weights=(-0.1, -0.24, -0.33), log_depth_weight=-0.05)
        assert (_dense_table(ref) is None) == (case == "tables_pairwise")
        if case == "tables":  # the dense table holds the pair tables' sum (to float32 rounding)
            terms = list(_feature_terms(r, np.where(np.isfinite(depth), depth, 0.0), ref.windows_px, np.float32))
            np.testing.assert_allclose(_table_terms(ref, terms, dense=True)[0],
                                       np.sum(_table_terms(ref, terms, dense=False), axis=0), atol=1e-5)
        assert not np.array_equal(ref.apply(r, depth), replace(ref, table_bins=0, table_ranges=(), table_pairs=(),
                                                               tables=()).apply(r, depth))
    for valid in ((np.nan_to_num(depth) > 0) & (r > 0), np.nan_to_num(depth) > 1.0):
        fused = ref.apply(r, depth, valid)
        assert fused.dtype == np.float32
        np.testing.assert_array_equal(fused, _apply_numpy(ref, r, depth, valid))
        assert 0.0 < fused[valid & np.isfinite(depth) & np.isfinite(r)].min() and fused[~valid].max() == 0.0
    with pytest.raises(ValueError, match=r"valid must be \(H, W\) like r_drm \(60, 90\), got \(60, 89\)"):
        ref.apply(r, depth, np.ones((h, w - 1), bool))


def test_fit_learns_that_a_pixel_off_its_neighbours_is_unreliable() -> None:
    """DRM here knows nothing (R = 0.5 everywhere); the fit must find the residual and recover the spikes."""
    def blind(it: dict) -> torch.Tensor:
        return 0.5 * it["valid"][None]

    ref = fit_refinement(_items(range(6)), blind, (5, 11), pixels_per_frame=2000, provenance={"data": "toy"})
    assert ref.fit["frames"] == 6 and ref.fit["pixels"] == 6 * 2000 and ref.fit["data"] == "toy"
    assert ref.residual_weights[0] + ref.residual_weights[1] < -0.5  # larger residual -> lower R
    test = _items(range(100, 103))
    report = evaluate_reliability(
        test, lambda it: torch.from_numpy(ref.apply(blind(it)[0, 0].numpy(), it["depth_m"][0].numpy()))[None, None],
        baselines=False)
    assert report["L1"]["drm"]["auprc_valid"] > 0.95
    r = ref.apply(blind(test[0])[0, 0].numpy(), test[0]["depth_m"][0].numpy())
    off = (test[0]["reliability_binary"][0] < 0.5).numpy() & (r > 0)
    assert np.median(r[off]) < 0.5 < np.median(r[~off & (r > 0)])  # R itself moves, not only its ranking
    hist = PRHistogram()
    for it in test:
        hist.add(np.full(int(it["valid"].sum()), 0.5), (it["reliability_binary"][0] < 0.5).numpy()[
            it["valid"][0].numpy() > 0], np.zeros(int(it["valid"].sum()), bool))
    assert hist.average_precision() < 0.1  # the blind score is at the 5 % base rate
    with pytest.raises(ValueError, match="soft"):
        fit_refinement(_items(range(1)), blind, target="hard")


def test_refinement_lives_in_the_weight_file_without_touching_the_tensors(tmp_path) -> None:
    torch.manual_seed(0)
    path = save_model(tmp_path / "w.safetensors", DRMNet(), {"steps": 3})
    _, before = load_model(path)
    assert before.refinement is None
    ref = NativeRefinement(windows_px=(5, 11), bias=0.5, drm_weight=0.3, residual_weights=(-0.1, -0.2),
                           log_depth_weight=-0.1, fit={"frames": 2})
    set_refinement(path, ref)
    _, after = load_model(path)
    assert after.refinement == ref and after.info == {"steps": 3}
    tensors_before = read_tensors(path)[1]["tensors_sha256"]
    assert tensors_before == read_tensors(set_refinement(path, None, tmp_path / "plain.safetensors"))[1][
        "tensors_sha256"]
    assert load_model(tmp_path / "plain.safetensors")[1].refinement is None
    tensors, meta = read_tensors(path)
    meta = {k: v for k, v in meta.items() if k != "tensors_sha256"}
    write_tensors(tmp_path / "bad.safetensors", tensors, {**meta, "refinement": json.dumps({"bias": 1.0})})
    with pytest.raises(ModelError, match=r"bad\.safetensors.*malformed native refinement"):
        load_model(tmp_path / "bad.safetensors")


def test_reliability_applies_the_refinement_on_both_backends(tmp_path) -> None:
    torch.manual_seed(0)
    path = save_model(tmp_path / "w.safetensors", DRMNet(), {})
    ref = NativeRefinement(windows_px=(5,), bias=0.2, drm_weight=0.5, residual_weights=(-0.4,), log_depth_weight=0.1)
    set_refinement(path, ref)
    depth, _ = _noisy_plane(3, 96, 128)
    frame = Frame(depth_m=depth, intrinsics=Intrinsics(100.0, 100.0, 63.5, 47.5, 128, 96),
                  rgb=np.full((96, 128, 3), 128, np.uint8))
    plain = Reliability(path, backend="torch", refine=False)(frame)
    refined = Reliability(path, backend="torch")(frame)
    np.testing.assert_allclose(refined, ref.apply(plain, depth, depth > 0), atol=1e-6)
    assert not np.allclose(refined, plain) and (refined[depth == 0] == 0).all()
    rel = Reliability(path, backend="torch")
    batch = rel.predict(torch.full((1, 3, 96, 128), 128 / 255), torch.from_numpy(depth)[None, None],
                        torch.zeros(1, 1, 96, 128))
    np.testing.assert_allclose(batch[0, 0].numpy(), refined, atol=1e-5)
    custom = NativeRefinement(windows_px=(5,), bias=0.0, drm_weight=1.0, residual_weights=(0.0,))
    np.testing.assert_allclose(Reliability(path, backend="torch", refine=custom)(frame), plain, atol=2e-4)
    pytest.importorskip("onnxruntime")
    np.testing.assert_allclose(Reliability(path, backend="onnxruntime")(frame), refined, atol=1e-4)


def test_auto_refines_only_frames_of_the_size_it_was_fitted_at(tmp_path) -> None:
    torch.manual_seed(0)
    path = save_model(tmp_path / "w.safetensors", DRMNet(), {})
    ref = NativeRefinement(windows_px=(5,), bias=0.2, drm_weight=0.5, residual_weights=(-0.4,),
                           fit={"native_size": [128, 96]})
    set_refinement(path, ref)

    def frame(w: int, h: int) -> Frame:
        depth, _ = _noisy_plane(4, h, w)
        return Frame(depth_m=depth, intrinsics=Intrinsics(100.0, 100.0, (w - 1) / 2, (h - 1) / 2, w, h))

    auto, never, always = (Reliability(path, backend="torch", refine=m) for m in ("auto", False, True))
    assert auto.refines(96, 128) and not auto.refines(120, 160) and always.refines(120, 160)
    fitted, other = frame(128, 96), frame(160, 120)
    assert not np.allclose(auto(fitted), never(fitted))
    np.testing.assert_array_equal(auto(other), never(other))  # another size: the network alone
    assert not np.allclose(always(other), never(other))
    with pytest.raises(ModelError, match="refine must be"):
        Reliability(path, backend="torch", refine="sometimes")


def test_scaled_refinement_keeps_each_window_s_field_of_view(tmp_path) -> None:
    """Fitted at 424 px wide with windows 5 / 11 / 21: at 848 px the same angles are 10 / 22 / 42 px, odd sizes
    11 / 23 / 43 (an even product rounds up); at 212 px 2.5 / 5.5 / 10.5 px, i.e. 3 / 5 / 11; weights stay."""
    ref = NativeRefinement(windows_px=(5, 11, 21), bias=0.1, drm_weight=0.7, residual_weights=(-0.1, -0.2, -0.3),
                           fit={"native_size": [424, 240]})
    wide = ref.scaled_to_width(848)
    assert wide.windows_px == (11, 23, 43) and wide.residual_weights == ref.residual_weights
    assert wide.fit["scaled_from_width"] == 424 and wide.fit["native_size"] == [424, 240]
    assert ref.scaled_to_width(212).windows_px == (3, 5, 11)
    assert ref.scaled_to_width(424) is ref
    assert NativeRefinement(windows_px=(5,), residual_weights=(0.0,)).scaled_to_width(848).windows_px == (5,)
    torch.manual_seed(0)
    path = save_model(tmp_path / "w.safetensors", DRMNet(), {})
    set_refinement(path, ref)
    depth, _ = _noisy_plane(4, 192, 256)
    f = Frame(depth_m=depth, intrinsics=Intrinsics(100.0, 100.0, 127.5, 95.5, 256, 192))
    scaled = Reliability(path, backend="torch", refine="scaled")
    assert scaled.refines(192, 256)
    np.testing.assert_allclose(scaled(f), ref.scaled_to_width(256).apply(
        Reliability(path, backend="torch", refine=False)(f), depth), atol=1e-6)
    assert not np.allclose(scaled(f), Reliability(path, backend="torch", refine=True)(f))  # other windows


def test_pair_tables_learn_what_the_logistic_cannot() -> None:
    """Near (1.5 m) a pixel 6 % off its neighbours is wrong; far (3 m) every pixel is 3 % noisy and right: the
    residual's meaning flips with range, which one linear logit cannot say and a (residual, depth) table can."""
    def items(seeds: range) -> list[dict]:
        out = []
        for s in seeds:
            rng = np.random.default_rng(s)
            h, w = 48, 64
            depth = np.where(np.arange(w) < w // 2, 1.5, 3.0)[None, :] * np.ones((h, 1))
            far = depth > 2.0
            depth = depth * (1.0 + np.where(far, 0.03, 0.002) * rng.standard_normal((h, w)))
            off = (rng.random((h, w)) < 0.1) & ~far
            depth[off] *= 1.06
            depth = depth.astype(np.float32)
            valid = np.ones((h, w), bool)
            out.append({"depth_m": torch.from_numpy(depth)[None], "valid": torch.ones(1, h, w),
                        "reliability_soft": torch.from_numpy(np.where(off, 0.05, 0.95).astype(np.float32))[None],
                        "reliability_binary": torch.from_numpy((valid & ~off).astype(np.float32))[None],
                        "rgb": torch.zeros(3, h, w), "delta_depth_m": torch.zeros(1, h, w), "glare_level": "L1"})
        return out

    def blind(it: dict) -> torch.Tensor:
        return 0.5 * it["valid"][None]

    train, test = items(range(8)), items(range(100, 103))
    plain = fit_refinement(train, blind, (5,), pixels_per_frame=3000)
    tabled = fit_refinement(train, blind, (5,), pixels_per_frame=3000, table_bins=8)
    # by default the tables leave the network's R (feature 0) alone: (residual, ln D) is the one pair
    assert tabled.table_bins == 8 and tabled.table_pairs == ((1, 2),) and len(tabled.tables[0]) == 64
    every = fit_refinement(train, blind, (5,), pixels_per_frame=3000, table_bins=8, table_features=(0, 1, 2))
    assert every.table_pairs == ((0, 1), (0, 2), (1, 2))
    assert tabled.bias == plain.bias and tabled.residual_weights == plain.residual_weights  # the offset
    again = fit_refinement(train, blind, (5,), pixels_per_frame=3000, table_bins=8)
    assert again == tabled  # seeded

    def ap(ref: NativeRefinement) -> float:
        return evaluate_reliability(test, lambda it: torch.from_numpy(
            ref.apply(blind(it)[0, 0].numpy(), it["depth_m"][0].numpy()))[None, None],
            baselines=False)["L1"]["drm"]["auprc_valid"]

    assert ap(tabled) > 0.95 and ap(plain) < 0.6, (ap(tabled), ap(plain))  # measured: 0.99 and 0.43
    with pytest.raises(ValueError, match="table_bins must be 0"):
        fit_refinement(train, blind, (5,), table_bins=1)
    with pytest.raises(ValueError, match=r"table_features must name at least two of the features 0-2, got \[1, 3\]"):
        fit_refinement(train, blind, (5,), table_bins=8, table_features=(1, 3))


def test_tabled_refinement_round_trips_and_checks_its_tables(tmp_path) -> None:
    ref = _tabled(windows=(5, 11), bins=3, bias=0.2)
    back = NativeRefinement.from_dict(json.loads(json.dumps(ref.to_dict())))
    assert back == ref
    plain = NativeRefinement(windows_px=(5,), residual_weights=(-0.4,))
    assert "tables" not in plain.to_dict() and NativeRefinement.from_dict(plain.to_dict()) == plain
    torch.manual_seed(0)
    path = save_model(tmp_path / "w.safetensors", DRMNet(), {})
    set_refinement(path, ref)
    assert load_model(path)[1].refinement == ref
    good = ref.to_dict()
    for change, match in (({"table_bins": 1}, "0 or 2-256"), ({"table_bins": 300}, "0 or 2-256"),
                          ({"table_ranges": good["table_ranges"][:-1]}, "must be 4 finite"),
                          ({"table_ranges": [[1.0, 0.0]] * 4}, "lo < hi"),
                          ({"tables": good["tables"][:-1]}, "one table per pair"),
                          ({"table_pairs": [[1, 0]] * len(good["table_pairs"])}, "0 <= p < q < 4"),
                          ({"tables": [[0.0] * 8] * len(good["tables"])}, "9 finite values"),
                          ({"table_bins": 0}, "but table_bins 0")):
        with pytest.raises(ValueError, match=match):
            NativeRefinement.from_dict({**good, **change})
