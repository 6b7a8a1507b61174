"""Metrics on hand-made arrays with answers worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from glaresim.labels import compute_labels
from glaresim.metrics import (
    auprc,
    f1_score,
    false_obstacle_rate,
    free_space_recall,
    hole_rate,
    rmse_m,
    spike_rate,
)


def test_hole_rate_counts_invalid_and_out_of_range():
    depth = np.array([[0.0, 0.1, 1.0, 2.0], [11.0, 3.0, 5.0, np.nan]], np.float32)
    # invalid: 0, 0.1 (< 0.17), 11 (> 10), NaN -> 4 of 8
    assert hole_rate(depth) == 0.5
    mask = np.array([[True, True, True, True], [False, False, False, False]])
    assert hole_rate(depth, mask) == 0.5
    assert hole_rate(depth, ~mask) == 0.5


def test_spike_rate_and_rmse_match_labels():
    ref = np.array([[1.0, 2.0, 4.0, 5.0, 3.0]], np.float32)
    depth = np.array([[1.02, 2.5, 4.0, 0.0, 3.05]], np.float32)
    # delta_s = max(0.02 d, 0.03): 0.03, 0.04, 0.08, -, 0.06 -> spikes: 2.5 only (0.05 < 0.06 at 3 m)
    assert spike_rate(depth, ref) == pytest.approx(1 / 4)
    labels = compute_labels(depth, ref)
    assert spike_rate(depth, ref) == labels.spike.sum() / (~labels.hole).sum()
    want = math.sqrt((0.02**2 + 0.5**2 + 0.0 + 0.05**2) / 4)
    assert rmse_m(depth, ref) == pytest.approx(want, rel=1e-5)
    no_ref = ref.copy()
    no_ref[0, 1] = 0.0  # a pixel without reference counts in neither
    assert spike_rate(depth, no_ref) == 0.0
    assert math.isnan(rmse_m(np.zeros((2, 2), np.float32), np.ones((2, 2), np.float32)))


def test_auprc_is_stepwise_average_precision():
    score = np.array([0.9, 0.8, 0.7, 0.6, 0.5, 0.4])
    target = np.array([1, 0, 1, 1, 0, 0])
    # ranks: P@1 = 1 (R 1/3), P@3 = 2/3 (R 2/3), P@4 = 3/4 (R 1) -> AP = (1 + 2/3 + 3/4) / 3
    assert auprc(score, target) == pytest.approx((1 + 2 / 3 + 3 / 4) / 3)
    # 'unreliable': positives are target 0, scored by 1 - R: order 0.4, 0.5, 0.6, 0.7...
    # ranks of negatives of `target` in ascending score: 0.4 (pos), 0.5 (pos), 0.6, 0.7, 0.8 (pos)
    assert auprc(score, target, positive="unreliable") == pytest.approx((1 + 1 + 3 / 5) / 3)
    # ties: one threshold for tied scores
    tied = np.array([0.5, 0.5, 0.5, 0.5])
    assert auprc(tied, np.array([1, 0, 1, 0])) == pytest.approx(0.5)
    assert math.isnan(auprc(score, np.zeros(6)))
    with pytest.raises(ValueError, match="positive must be"):
        auprc(score, target, positive="good")


def test_f1_of_thresholded_reliability():
    r = np.array([0.9, 0.8, 0.2, 0.6, 0.1])
    t = np.array([1, 0, 1, 1, 0])
    # predicted reliable (> 0.5): 0, 1, 3 -> TP 2, FP 1, FN 1 -> 4 / 6
    assert f1_score(r, t) == pytest.approx(4 / 6)
    # unreliable positives: pred R <= 0.5 -> 2, 4; true unreliable 1, 4 -> TP 1, FP 1, FN 1 -> 2 / 4
    assert f1_score(r, t, positive="unreliable") == pytest.approx(0.5)


def test_for_and_fsr_with_unknown_cells():
    free_gt = np.array([[1, 1, 1, 1], [1, 0, 0, 1]], bool)  # 6 free cells
    occ_hat = np.array([[1, 0, 0, 0], [0, 1, 0, 0]], bool)  # one false obstacle on free ground
    free_hat = np.array([[0, 1, 1, 0], [1, 0, 1, 0]], bool)  # the two right-column cells are unknown
    assert false_obstacle_rate(occ_hat, free_gt) == pytest.approx(1 / 6)
    assert free_space_recall(free_hat, free_gt) == pytest.approx(3 / 6)
    mask = np.array([[1, 1, 0, 0], [1, 1, 0, 0]], bool)
    assert false_obstacle_rate(occ_hat, free_gt, mask) == pytest.approx(1 / 3)
    assert math.isnan(free_space_recall(free_hat, np.zeros_like(free_gt)))
    with pytest.raises(ValueError, match="one shape"):
        false_obstacle_rate(occ_hat, free_gt[:, :2])
