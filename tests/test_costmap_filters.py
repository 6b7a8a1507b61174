"""Depth pre-filters of the baselines: median, validity gating, librealsense's spatial/temporal filters."""

from __future__ import annotations

import numpy as np
import pytest

from glaresim.costmap import RealSenseFilters, median_depth, realsense_available, validity_weights
from glaresim.costmap.filters import RsTemporalFilterZ16, rs_spatial_filter_z16
from glaresim.costmap.synthetic import corridor_frames
from glaresim.errors import ConfigError
from glaresim.frame import Intrinsics

needs_rs = pytest.mark.skipif(not realsense_available(), reason="pyrealsense2 not importable (extra 'rs' + libusb)")


def test_median_depth_removes_an_isolated_spike_and_keeps_holes():
    depth = np.full((9, 9), 2.0, np.float32)
    depth[4, 4] = 7.0
    depth[0, :3] = 0.0
    out = median_depth(depth, 5)
    assert out[4, 4] == 2.0
    assert (out[0, :3] == 0).all()
    np.testing.assert_array_equal(out[depth > 0][1:], 2.0)
    with pytest.raises(ValueError, match="odd"):
        median_depth(depth, 4)


def test_validity_weights_gate_range_and_hole_borders():
    depth = np.full((7, 7), 2.0, np.float32)
    depth[3, 3] = 0.0
    depth[0, 0] = 6.0
    w = validity_weights(depth, 0.3, 4.0, 1)
    assert w[0, 0] == 0 and w[3, 3] == 0 and w[2, 2] == 0 and w[4, 3] == 0
    assert w[1, 5] == 1 and w.sum() == 49 - 1 - 9


@needs_rs
def test_realsense_filters_smooth_a_noisy_plane_and_keep_holes():
    rng = np.random.default_rng(0)
    intr = Intrinsics.from_hfov(64, 48, 87.0)
    filt = RealSenseFilters(intr)
    for k in range(4):
        depth = (2.0 + rng.normal(0, 0.004, intr.shape)).astype(np.float32)
        depth[10:20, 10:20] = 0.0
        out = filt(depth, k / 30)
    assert out.shape == intr.shape and out.dtype == np.float32
    assert (out[12:18, 12:18] == 0).all()  # hole filling is off in both filters
    assert np.std(out[30:, 30:]) < 0.6 * np.std(depth[30:, 30:])
    np.testing.assert_allclose(np.median(out[30:, 30:]), 2.0, atol=0.003)


def test_rs_spatial_filter_known_row():
    # one row, one iteration: left->right blends 1010 with 1000 -> 1005 (0.5 * 1010 + 0.5 * 1000 + 0.5, truncated);
    # the hole stops the recursion; right->left blends pixel 0 with the new 1005 -> int(1002.5 + 0.5) = 1003
    row = np.array([[1000, 1010, 0, 1000, 1000]], np.uint16)
    np.testing.assert_array_equal(rs_spatial_filter_z16(row, iterations=1), [[1003, 1005, 0, 1000, 1000]])
    # an edge larger than delta (20 units) is preserved
    edge = np.array([[1000, 1000, 1100, 1100]], np.uint16)
    np.testing.assert_array_equal(rs_spatial_filter_z16(edge), edge)
    with pytest.raises(ValueError, match="uint16"):
        rs_spatial_filter_z16(row.astype(np.float32))


def test_rs_temporal_filter_known_sequence():
    f = RsTemporalFilterZ16()
    first = np.array([[1000, 1000, 1000]], np.uint16)
    np.testing.assert_array_equal(f(first), first)
    # 1010 agrees with 1000 (diff < 20): 0.4 * 1010 + 0.6 * 1000 = 1004; 1100 does not: kept; 0: a hole
    np.testing.assert_array_equal(f(np.array([[1010, 1100, 0]], np.uint16)), [[1004, 1100, 0]])
    # pixel 0 valid in 2 of the last 3 frames -> its hole is filled with the last value (persistence 3:
    # valid in 2 of the last 4); pixel 2 was valid once in the last 3 -> stays a hole
    np.testing.assert_array_equal(f(np.array([[0, 1100, 0]], np.uint16)), [[1004, 1100, 0]])


@needs_rs
@pytest.mark.parametrize("chain", [{"temporal": False}, {"spatial": False}, {}])
def test_builtin_port_equals_pyrealsense2_bit_for_bit(chain):
    intr = Intrinsics.from_hfov(160, 96, 89.2)
    frames = corridor_frames(6, intr, seed=3)  # glare holes and spikes exercise every branch
    ours = RealSenseFilters(intr, backend="builtin", **chain)
    real = RealSenseFilters(intr, backend="pyrealsense2", **chain)
    changed = 0
    for f in frames:
        z = np.clip(np.rint(f.depth_m.astype(np.float64) * 1000), 0, 65535).astype(np.uint16)
        a, b = ours.filter_z16(z, f.timestamp_s), real.filter_z16(z, f.timestamp_s)
        np.testing.assert_array_equal(a, b)
        changed += np.count_nonzero(a != z)
    assert changed > 1000


def test_realsense_filters_errors():
    intr = Intrinsics.from_hfov(32, 24, 87.0)
    with pytest.raises(ConfigError, match="unknown rs-filters backend"):
        RealSenseFilters(intr, backend="gpu")
    with pytest.raises(ConfigError, match="domain"):
        RealSenseFilters(intr, domain="xyz")
    with pytest.raises(ValueError, match="shape"):
        RealSenseFilters(intr, backend="builtin")(np.zeros((3, 3), np.float32))
