"""Placing obstacles in the corridor without overlaps: footprints as 2-D convex hulls and their distances."""

from __future__ import annotations

import math

import numpy as np
import trimesh

__all__ = ["Placer", "convex_hull_2d", "polygon_distance"]


class Placer:
    """Footprint bookkeeping on a 5 cm mask of the corridor, for rejection sampling of obstacles."""

    res = 0.05

    def __init__(self, length: float, width: float) -> None:
        self.nx, self.ny = math.ceil(length / self.res), math.ceil(width / self.res)
        self.x0, self.y0 = 0.0, -width / 2
        self.taken = np.zeros((self.nx, self.ny), bool)
        xs = self.x0 + (np.arange(self.nx) + 0.5) * self.res
        ys = self.y0 + (np.arange(self.ny) + 0.5) * self.res
        self.X, self.Y = np.meshgrid(xs, ys, indexing="ij")

    def footprint(self, mesh: trimesh.Trimesh, margin_m: float) -> np.ndarray:
        """Cells whose centre lies within margin_m (+ half a cell diagonal) of the mesh's convex 2-D hull."""
        pts = np.asarray(mesh.vertices)[:, :2]
        hull = convex_hull_2d(pts)
        reach = margin_m + self.res * 0.7072
        out = np.zeros(self.X.shape, bool)
        i0 = max(int((pts[:, 0].min() - reach - self.x0) / self.res) - 1, 0)
        i1 = min(int((pts[:, 0].max() + reach - self.x0) / self.res) + 2, self.nx)
        j0 = max(int((pts[:, 1].min() - reach - self.y0) / self.res) - 1, 0)
        j1 = min(int((pts[:, 1].max() + reach - self.y0) / self.res) + 2, self.ny)
        if i0 >= i1 or j0 >= j1:
            return out
        X, Y = self.X[i0:i1, j0:j1], self.Y[i0:i1, j0:j1]
        out[i0:i1, j0:j1] = polygon_distance(X.ravel(), Y.ravel(), hull).reshape(X.shape) <= reach
        return out

    def fits(self, mesh: trimesh.Trimesh, margin_m: float, wall_margin_m: float, width: float) -> bool:
        pts = np.asarray(mesh.vertices)
        if np.any(np.abs(pts[:, 1]) > width / 2 - wall_margin_m) or pts[:, 0].min() < 0.3:
            return False
        if pts[:, 0].max() > self.nx * self.res - 0.3:
            return False
        return not np.any(self.footprint(mesh, margin_m) & self.taken)

    def take(self, mesh: trimesh.Trimesh, margin_m: float = 0.0) -> None:
        self.taken |= self.footprint(mesh, margin_m)


def convex_hull_2d(pts: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (k, 2) of (n, 2) points (Andrew's monotone chain)."""
    p = np.unique(np.round(pts, 12), axis=0)
    if len(p) < 3:
        return p

    def cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[np.ndarray] = []
    for q in p:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    upper: list[np.ndarray] = []
    for q in p[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    return np.array(lower[:-1] + upper[:-1])


def polygon_distance(x: np.ndarray, y: np.ndarray, hull: np.ndarray) -> np.ndarray:
    """Distance (n,) of points to a convex CCW polygon (k, 2); 0 inside."""
    pts = np.stack([x, y], axis=1)
    k = len(hull)
    inside = np.ones(len(pts), bool)
    dist = np.full(len(pts), np.inf)
    for i in range(k):
        a, b = hull[i], hull[(i + 1) % k]
        ab = b - a
        ap = pts - a
        inside &= (ab[0] * ap[:, 1] - ab[1] * ap[:, 0]) >= 0
        t = np.clip((ap @ ab) / max(float(ab @ ab), 1e-18), 0.0, 1.0)
        dist = np.minimum(dist, np.linalg.norm(ap - t[:, None] * ab, axis=1))
    return np.where(inside, 0.0, dist)
