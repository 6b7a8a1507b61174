"""glaresim.metrics.navigation_range_mask: Table IV's pixels by issue 43's ruling, from geometry."""

from __future__ import annotations

import numpy as np
import pytest

from glaresim.metrics import hole_rate, navigation_range_mask


def test_mask_drops_the_left_band_and_far_or_missing_pixels():
    fx, b = 430.0, 0.050
    gt = np.full((4, 40), 2.0, np.float32)  # band: fx B / 2 m = 10.75 px -> columns 0..10 unseen by the right imager
    gt[1] = 6.0  # beyond the 5 m range
    gt[2, 20:] = 0.0  # a miss
    gt[3] = 1.0  # band 21.5 px -> columns 0..21
    mask = navigation_range_mask(gt, fx, b, range_m=5.0)
    np.testing.assert_array_equal(np.flatnonzero(mask[0]), np.arange(11, 40))
    assert not mask[1].any()
    np.testing.assert_array_equal(np.flatnonzero(mask[2]), np.arange(11, 20))
    np.testing.assert_array_equal(np.flatnonzero(mask[3]), np.arange(22, 40))
    # a 5 m pixel is inside (<=), the band then fx B / 5 = 4.3 px
    edge = navigation_range_mask(np.full((1, 8), 5.0), fx, b, range_m=5.0)
    np.testing.assert_array_equal(np.flatnonzero(edge[0]), np.arange(5, 8))
    # HR over the mask: holes in the band do not count
    depth = gt.copy()
    depth[0, :11] = 0.0  # the band's holes
    depth[0, 30:35] = 0.0  # five real holes among the 29 pixels of row 0
    assert hole_rate(depth[:1], mask[:1]) == pytest.approx(5 / 29)


def test_mask_input_errors():
    with pytest.raises(ValueError, match=r"depth_gt_m must have shape \(H, W\), got \(3,\)"):
        navigation_range_mask(np.ones(3), 430.0, 0.05)
    with pytest.raises(ValueError, match="must be > 0"):
        navigation_range_mask(np.ones((2, 2)), 430.0, 0.0)
    nan = navigation_range_mask(np.array([[np.nan, 3.0]]), 1.0, 0.05)  # NaN depth is no surface
    np.testing.assert_array_equal(nan, [[False, True]])
