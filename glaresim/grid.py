"""2-D grids in the world frame and Nav2's cost conventions, shared by ground truth and costmaps.

Grid frame (../shared/DESIGN.md): cell (i, j) is (row along world x, column along world y); cell (0, 0)
has its lower corner at ``origin_xy_m``. Nav2 cost values: 0 free, 1..252 inflated, 253 inscribed,
254 lethal, 255 unknown.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from glaresim.config import CostmapConfig
from glaresim.errors import ConfigError

__all__ = [
    "FREE",
    "INSCRIBED",
    "LETHAL",
    "MAX_NON_OBSTACLE",
    "UNKNOWN",
    "GridSpec",
    "GroundTruthMap",
    "inflate",
    "inflation_cost",
    "occupancy_from_points",
    "take_window",
]

FREE = 0
MAX_NON_OBSTACLE = 252
INSCRIBED = 253
LETHAL = 254
UNKNOWN = 255

_DIST_TOL_M = 1e-9
"""Distances are products of cell counts and resolution: 11 * 0.05 must count as 0.55 m."""


@dataclass(frozen=True)
class GridSpec:
    """A square-celled grid: ``shape`` = (cells along x, cells along y), lower corner at ``origin_xy_m``."""

    origin_xy_m: tuple[float, float]
    shape: tuple[int, int]
    resolution_m: float = 0.05

    def __post_init__(self) -> None:
        if self.resolution_m <= 0:
            msg = f"GridSpec resolution_m must be positive, got {self.resolution_m}"
            raise ConfigError(msg, key="resolution_m")
        if len(self.shape) != 2 or min(self.shape) <= 0:
            msg = f"GridSpec shape must be two positive ints, got {self.shape}"
            raise ConfigError(msg, key="shape")

    @classmethod
    def centred(cls, centre_xy_m: tuple[float, float], config: CostmapConfig = CostmapConfig()) -> GridSpec:
        """The local ``size_m`` x ``size_m`` window around ``centre_xy_m``, snapped to whole cells.

        Snapping keeps every window on one global lattice, so scrolling moves cells by whole indices.
        """
        n = config.cells
        res = config.resolution_m
        ox = math.floor(centre_xy_m[0] / res - n / 2) * res
        oy = math.floor(centre_xy_m[1] / res - n / 2) * res
        return cls((ox, oy), (n, n), res)

    @classmethod
    def covering(cls, min_xy_m: tuple[float, float], max_xy_m: tuple[float, float], resolution_m: float = 0.05,
                 margin_m: float = 0.0) -> GridSpec:
        """The lattice-aligned grid covering the box [min_xy_m, max_xy_m] plus ``margin_m``."""
        lo = [math.floor((v - margin_m) / resolution_m) for v in min_xy_m]
        hi = [math.ceil((v + margin_m) / resolution_m) for v in max_xy_m]
        return cls((lo[0] * resolution_m, lo[1] * resolution_m), (hi[0] - lo[0], hi[1] - lo[1]), resolution_m)

    def cell_of(self, xy_m: np.ndarray) -> np.ndarray:
        """(n, 2) int64 cell indices (i, j) of world (x, y) points; may lie outside the grid."""
        xy_m = np.asarray(xy_m, dtype=np.float64)
        return np.floor((xy_m - np.asarray(self.origin_xy_m)) / self.resolution_m).astype(np.int64)

    def inside(self, ij: np.ndarray) -> np.ndarray:
        """(n,) bool: which (n, 2) cell indices fall inside the grid."""
        ij = np.asarray(ij)
        return (ij[:, 0] >= 0) & (ij[:, 0] < self.shape[0]) & (ij[:, 1] >= 0) & (ij[:, 1] < self.shape[1])

    def centres_xy_m(self) -> tuple[np.ndarray, np.ndarray]:
        """World x of each row's centre (shape[0],) and world y of each column's centre (shape[1],)."""
        xs = self.origin_xy_m[0] + (np.arange(self.shape[0]) + 0.5) * self.resolution_m
        ys = self.origin_xy_m[1] + (np.arange(self.shape[1]) + 0.5) * self.resolution_m
        return xs, ys

    def offset_to(self, other: GridSpec) -> tuple[int, int]:
        """Whole-cell index offset of ``other``'s origin relative to this grid's (same lattice)."""
        d = (np.asarray(other.origin_xy_m) - np.asarray(self.origin_xy_m)) / self.resolution_m
        return round(float(d[0])), round(float(d[1]))


def take_window(a: np.ndarray, di: int, dj: int, shape: tuple[int, int], fill: float | bool = 0) -> np.ndarray:
    """``out[i, j] = a[i + di, j + dj]`` where that index exists in ``a``, else ``fill``.

    Moves a grid onto a window of the same lattice (``GridSpec.offset_to`` gives (di, dj)): scrolling a
    local map, cropping ground truth to it.

    Args:
        a: (X, Y[, ...]) array on the source grid.
        shape: (X', Y') of the window.
    """
    out = np.full((*shape, *a.shape[2:]), fill, dtype=a.dtype)
    i0, j0 = max(di, 0), max(dj, 0)
    i1, j1 = min(di + shape[0], a.shape[0]), min(dj + shape[1], a.shape[1])
    if i0 < i1 and j0 < j1:
        out[i0 - di:i1 - di, j0 - dj:j1 - dj] = a[i0:i1, j0:j1]
    return out


def occupancy_from_points(
    points_world_m: np.ndarray, spec: GridSpec, config: CostmapConfig = CostmapConfig()
) -> np.ndarray:
    """Cells whose column holds at least one point inside the height band.

    Args:
        points_world_m: (n, 3) float world-frame points, metres (z up, floor at z = 0).
    Returns:
        spec.shape bool occupancy.
    """
    pts = np.asarray(points_world_m)
    if pts.ndim != 2 or pts.shape[1] != 3:
        msg = f"points_world_m must have shape (n, 3), got {pts.shape}"
        raise ValueError(msg)
    band = (pts[:, 2] >= config.z_min_m) & (pts[:, 2] <= config.z_max_m)
    ij = spec.cell_of(pts[band, :2])
    ij = ij[spec.inside(ij)]
    occ = np.zeros(spec.shape, dtype=bool)
    occ[ij[:, 0], ij[:, 1]] = True
    return occ


def inflation_cost(distance_m: np.ndarray, config: CostmapConfig = CostmapConfig()) -> np.ndarray:
    """Nav2's InflationLayer::computeCost as a function of distance to the nearest obstacle cell.

    254 at distance 0, 253 within the inscribed radius, int(252 exp(-k (d - r_in))) out to the inflation
    radius, 0 beyond.
    """
    d = np.asarray(distance_m, dtype=np.float64)
    cost = ((INSCRIBED - 1) * np.exp(-config.cost_scaling_factor * (d - config.inscribed_radius_m))).astype(np.int64)
    cost = np.where(d <= config.inscribed_radius_m, INSCRIBED, cost)
    cost = np.where(d == 0, LETHAL, cost)
    cost = np.where(d > config.inflation_radius_m + _DIST_TOL_M, FREE, cost)
    return cost.astype(np.uint8)


def inflate(occupied: np.ndarray, resolution_m: float = 0.05, config: CostmapConfig = CostmapConfig(),
            unknown: np.ndarray | None = None) -> np.ndarray:
    """Nav2 costs of a binary occupancy grid.

    Distances are Euclidean between cell centres (Nav2 propagates cell distances the same way), cut at
    ``ceil(inflation_radius / resolution)`` cells as Nav2's ``cellDistance`` does.

    Args:
        occupied: (X, Y) bool, True = obstacle.
        unknown: optional (X, Y) bool; unknown cells that are not within reach of an obstacle stay 255.
    Returns:
        (X, Y) uint8 Nav2 costs.
    """
    occupied = np.asarray(occupied, dtype=bool)
    if occupied.ndim != 2:
        msg = f"occupied must have shape (X, Y), got {occupied.shape}"
        raise ValueError(msg)
    if not occupied.any():
        cost = np.zeros(occupied.shape, dtype=np.uint8)
    else:
        dist_cells = ndimage.distance_transform_edt(~occupied)
        reach_cells = math.ceil(config.inflation_radius_m / resolution_m - 1e-9)
        cost = inflation_cost(dist_cells * resolution_m, config)
        cost[dist_cells > reach_cells] = FREE
    if unknown is not None:
        cost = np.where(np.asarray(unknown, dtype=bool) & (cost == FREE), UNKNOWN, cost).astype(np.uint8)
    return cost


@dataclass(frozen=True, eq=False)
class GroundTruthMap:
    """Ground truth on a grid (paper Sec. "Geometry-Based Ground-Truth"): from a scene's exact geometry
    (``glaresim.scene.ground_truth``) or a reference depth map (``glaresim.sim2real``); the one type the
    costmap metrics take.

    Attributes:
        grid: the grid (cell (i, j) = (row along x, column along y); the evaluated maps' lattice).
        occupied: grid.shape bool O_gt, cells whose column meets geometry in the height band (not inflated).
        observed: grid.shape bool cells some pose sees: the region FOR and FSR count (None = every cell).
        visible: grid.shape bool O_vis, the obstacle cells some pose sees (obstacle recall's denominator;
            None = no obstacle recall).
        glass: grid.shape bool obstacle cells of glass (None = not known).
        costs: grid.shape uint8 Nav2 costs of ``occupied`` (default: ``inflate(occupied)`` with the default
            CostmapConfig; pass them when obstacles outside the grid matter).
    """

    grid: GridSpec
    occupied: np.ndarray
    observed: np.ndarray | None = None
    visible: np.ndarray | None = None
    glass: np.ndarray | None = None
    costs: np.ndarray | None = None

    def __post_init__(self) -> None:
        shape = tuple(self.grid.shape)
        for name in ("occupied", "observed", "visible", "glass", "costs"):
            value = getattr(self, name)
            if value is not None and np.shape(value) != shape:
                msg = f"GroundTruthMap.{name} must have shape {shape}, got {np.shape(value)}"
                raise ConfigError(msg, key=name)
        object.__setattr__(self, "occupied", np.asarray(self.occupied, dtype=bool))
        if self.costs is None:
            object.__setattr__(self, "costs", inflate(self.occupied, self.grid.resolution_m))
        object.__setattr__(self, "_cache", {})

    @property
    def free(self) -> np.ndarray:
        """grid.shape bool F_gt of the scene: observed and not occupied (not shrunk by the inflation)."""
        observed = np.ones(self.grid.shape, bool) if self.observed is None else np.asarray(self.observed, bool)
        return observed & ~self.occupied

    def crop(self, window: GridSpec) -> GroundTruthMap:
        """The same maps in a window on the same lattice (cells outside this map: free, unobserved, cost 0)."""
        di, dj = self.grid.offset_to(window)

        def take(a: np.ndarray | None, fill: int | bool) -> np.ndarray | None:
            return None if a is None else take_window(np.asarray(a), di, dj, window.shape, fill)

        observed = take(np.ones(self.grid.shape, bool) if self.observed is None else self.observed, False)
        return GroundTruthMap(window, take(self.occupied, False), observed, take(self.visible, False),
                              take(self.glass, False), take(self.costs, 0))

    def sets(self, local: GridSpec, config: CostmapConfig = CostmapConfig()) -> tuple[np.ndarray, np.ndarray]:
        """(O_gt, F_gt) on the ``local`` window, as the paper's FOR / FSR count them: O_gt = cost >= 253 after
        Nav2 inflation of ``occupied`` (the evaluated maps' inflation); F_gt = the rest, inside ``observed``;
        cells outside this ground truth's grid are in neither."""
        cache = self.__dict__["_cache"]
        key = (config.inflation_radius_m, config.inscribed_radius_m, config.cost_scaling_factor)
        if key not in cache:
            occ_g = inflate(self.occupied, self.grid.resolution_m, config) >= INSCRIBED
            region = np.ones(self.grid.shape, bool) if self.observed is None else np.asarray(self.observed, bool)
            cache[key] = (occ_g, region & ~occ_g)
        occ_g, free_g = cache[key]
        di, dj = self.grid.offset_to(local)
        return (take_window(occ_g, di, dj, local.shape, False), take_window(free_g, di, dj, local.shape, False))

    def recall_sets(self, local: GridSpec) -> tuple[np.ndarray | None, np.ndarray | None]:
        """(O_vis, O_vis of glass) on the ``local`` window (None where this ground truth has no such set)."""
        if self.visible is None:
            return None, None
        di, dj = self.grid.offset_to(local)
        vis = take_window(np.asarray(self.visible, bool), di, dj, local.shape, False)
        if self.glass is None:
            return vis, None
        return vis, vis & take_window(np.asarray(self.glass, bool), di, dj, local.shape, False)
