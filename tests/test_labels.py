"""Reliability targets and hole/spike masks on hand-made depth (paper eqs. 2-3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from glaresim.labels import LabelConfig, compute_labels


def test_labels_known_values() -> None:
    ref = np.full((1, 6), 2.0, np.float32)
    depth = np.array([[2.0, 2.03, 2.05, 0.0, 12.0, 2.5]], np.float32)
    lab = compute_labels(depth, ref)
    np.testing.assert_array_equal(lab.hole, [[False, False, False, True, True, False]])
    # delta_s = max(0.02 * 2, 0.03) = 0.04 m: 2.05 and 2.5 are spikes, 2.03 is not.
    np.testing.assert_array_equal(lab.spike, [[False, False, True, False, False, True]])
    # eps = 0.04 m: |err| < eps is reliable.
    np.testing.assert_array_equal(lab.reliability_binary, [[1, 1, 0, 0, 0, 0]])
    sigma = 0.04
    expected = [1.0, math.exp(-0.03 / sigma), math.exp(-0.05 / sigma), 0.0, 0.0, math.exp(-0.5 / sigma)]
    np.testing.assert_allclose(lab.reliability_soft[0], expected, rtol=1e-4, atol=1e-6)


def test_no_reference_means_no_spike_and_not_reliable() -> None:
    lab = compute_labels(np.array([[1.0]], np.float32), np.array([[0.0]], np.float32))
    assert not lab.spike[0, 0] and not lab.hole[0, 0]
    assert lab.reliability_binary[0, 0] == 0 and lab.reliability_soft[0, 0] == 0


def test_spike_floor_at_short_range() -> None:
    cfg = LabelConfig(spike_floor_m=0.05)
    lab = compute_labels(np.array([[0.54]], np.float32), np.array([[0.5]], np.float32), cfg)
    assert not lab.spike[0, 0]


def test_shape_mismatch_is_an_error() -> None:
    with pytest.raises(ValueError, match=r"one shape, got \(2, 2\) and \(2, 3\)"):
        compute_labels(np.zeros((2, 2)), np.zeros((2, 3)))
