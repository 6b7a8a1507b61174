"""Grid lattice, occupancy from points and Nav2 inflation costs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from glaresim.config import CostmapConfig
from glaresim.grid import INSCRIBED, LETHAL, UNKNOWN, GridSpec, inflate, inflation_cost, occupancy_from_points


def test_centred_window_is_on_one_lattice() -> None:
    a = GridSpec.centred((0.0, 0.0))
    b = GridSpec.centred((0.37, -1.12))
    assert a.shape == (240, 240)
    assert a.origin_xy_m == pytest.approx((-6.0, -6.0))
    di, dj = a.offset_to(b)
    assert (di, dj) == (7, -23)
    np.testing.assert_allclose(np.asarray(b.origin_xy_m) - np.asarray(a.origin_xy_m), [di * 0.05, dj * 0.05], atol=1e-9)


def test_occupancy_band_and_cells() -> None:
    spec = GridSpec((0.0, 0.0), (10, 10), 0.05)
    pts = np.array([
        [0.12, 0.26, 0.5],   # in band -> cell (2, 5)
        [0.30, 0.30, 0.05],  # below band
        [0.30, 0.30, 2.2],   # above band
        [0.01, 0.49, 2.0],   # on the upper edge -> cell (0, 9)
        [0.60, 0.10, 1.0],   # outside the grid
    ])
    occ = occupancy_from_points(pts, spec)
    assert sorted(map(tuple, np.argwhere(occ))) == [(0, 9), (2, 5)]


@pytest.mark.parametrize("d_m", [0.0, 0.05, 0.22, 0.25, 0.3, 0.4, 0.5, 0.55, 0.56])
def test_inflation_cost_is_nav2_formula(d_m: float) -> None:
    c = CostmapConfig()
    got = int(inflation_cost(np.array([d_m]), c)[0])
    if d_m == 0:
        want = 254
    elif d_m <= 0.22:
        want = 253
    elif d_m <= 0.55:
        want = int(252 * math.exp(-10.0 * (d_m - 0.22)))
    else:
        want = 0
    assert got == want


def test_inflate_single_obstacle() -> None:
    occ = np.zeros((41, 41), bool)
    occ[20, 20] = True
    cost = inflate(occ, 0.05)
    assert cost[20, 20] == LETHAL
    assert cost[20, 24] == INSCRIBED  # 0.20 m
    assert cost[20, 25] == int(252 * math.exp(-10 * (0.25 - 0.22)))
    assert cost[20, 31] == int(252 * math.exp(-10 * (0.55 - 0.22)))  # 11 cells = 0.55 m: still inflated
    assert cost[20, 32] == 0
    assert cost[27, 27] == int(252 * math.exp(-10 * (math.hypot(7, 7) * 0.05 - 0.22)))
    assert cost[28, 28] == 0  # hypot(8, 8) = 11.3 cells: beyond Nav2's 11-cell reach


def test_inflate_keeps_unknown() -> None:
    occ = np.zeros((5, 30), bool)
    occ[2, 0] = True
    unknown = np.zeros_like(occ)
    unknown[:, 20:] = True
    unknown[2, 1] = True
    cost = inflate(occ, 0.05, unknown=unknown)
    assert cost[2, 1] == INSCRIBED  # within reach of the obstacle: cost wins over unknown
    assert (cost[:, 20:] == UNKNOWN).all()


def test_take_window_moves_cells_by_the_lattice_offset() -> None:
    from glaresim.grid import take_window

    a = np.arange(12).reshape(3, 4)
    np.testing.assert_array_equal(take_window(a, 1, 2, (3, 3), fill=-1),
                                  [[6, 7, -1], [10, 11, -1], [-1, -1, -1]])
    np.testing.assert_array_equal(take_window(a, -1, 0, (2, 4), fill=0), [[0, 0, 0, 0], [0, 1, 2, 3]])
    assert not take_window(a > 5, 5, 5, (2, 2), fill=False).any()
