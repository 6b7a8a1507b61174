"""Ground truth from the exact geometry: occupancy O_gt, observable free space F_gt and the inflated map.

Occupancy (paper Sec. "Geometry-Based Ground-Truth Costmap"; DESIGN "Scenes and ground truth"): a cell is
occupied when the scene's geometry inside the height band [z_min_m, z_max_m] has a footprint that meets
the cell. Each triangle is clipped to the band (Sutherland-Hodgman against two planes), projected to the
floor, and tested against every candidate cell with the separating-axis theorem, so the result is exact
(no point sampling). Boundary rule: the footprint is pushed ``TOUCH_M`` (1 um) into the solid, against each
face's horizontal normal, and must meet the open cell; a box face lying exactly on a grid line therefore
marks the cell on the box's side only, and a 0.40 m box aligned to the lattice marks exactly 8 x 8 cells.
Watertight bodies are solids: the cells inside a pillar's outline are occupied too (checked by a parity
test of the cell centre against the body). Glass is geometry like any other: it is an obstacle.

Free space F_gt: cells that are not occupied and that some pose of the trajectory observes. A pose observes
a cell when the cell's centre on the floor lies inside the camera's image and within ``clear_range_m``
horizontally, and the straight line to it on the grid crosses no occupied cell (obstacles, glass included,
are opaque; a fan of rays, half a cell apart at clear_range_m, walks the grid cell by cell).

Visible obstacles O_vis (the denominator of obstacle recall, ``glaresim.metrics.obstacle_recall``): the
occupied cells that some pose sees: the first occupied cell the same fan of rays meets, within
``mark_range_m`` horizontally, whose vertical extent in the height band (the cell centre from z_min_m to
z_max_m) projects into the image. That is the obstacles' visible boundary, not the inside of walls or
what stands behind them. Glass cells: ``gt_occupancy(..., classes=("glass",))``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np
from scipy import ndimage

from glaresim.config import CostmapConfig, SensorConfig
from glaresim.frame import Intrinsics, check_pose
from glaresim.grid import GridSpec, GroundTruthMap, inflate

__all__ = [
    "TOUCH_M",
    "GroundTruthMap",
    "free_space",
    "ground_truth",
    "gt_occupancy",
    "local_ground_truth",
    "observed_cells",
    "rasterize_triangles",
    "scene_grid",
    "visible_cells",
]

TOUCH_M = 1e-6
"""How far footprints are pushed into the solid before the open-cell test (see module docstring)."""

_EPS_M = 1e-9
"""Contact tolerance of the open-cell test: absorbs float rounding of cell edges (<< TOUCH_M)."""


@numba.njit(cache=True)
def _clip(poly: np.ndarray, n: int, z: float, keep_above: bool, out: np.ndarray) -> int:
    """Clip a polygon (n vertices in poly[:n]) against the plane z = const; returns the new count."""
    m = 0
    for i in range(n):
        a = poly[i]
        b = poly[(i + 1) % n]
        da = a[2] - z if keep_above else z - a[2]
        db = b[2] - z if keep_above else z - b[2]
        if da >= 0.0:
            out[m, 0] = a[0]
            out[m, 1] = a[1]
            out[m, 2] = a[2]
            m += 1
        if (da >= 0.0) != (db >= 0.0):
            t = da / (da - db)
            out[m, 0] = a[0] + t * (b[0] - a[0])
            out[m, 1] = a[1] + t * (b[1] - a[1])
            out[m, 2] = z
            m += 1
    return m


@numba.njit(cache=True)
def _rasterize(tris: np.ndarray, normals: np.ndarray, z_min: float, z_max: float, ox: float, oy: float,
               res: float, nx: int, ny: int, touch: float, eps: float, occ: np.ndarray) -> None:
    poly = np.zeros((8, 3))
    tmp = np.zeros((8, 3))
    axes = np.zeros((8 + 2, 2))
    for t in range(tris.shape[0]):
        zlo = min(tris[t, 0, 2], tris[t, 1, 2], tris[t, 2, 2])
        zhi = max(tris[t, 0, 2], tris[t, 1, 2], tris[t, 2, 2])
        if zhi < z_min or zlo > z_max:
            continue
        for k in range(3):
            for c in range(3):
                poly[k, c] = tris[t, k, c]
        n = 3
        if zlo < z_min:
            n = _clip(poly, n, z_min, True, tmp)
            for k in range(n):
                for c in range(3):
                    poly[k, c] = tmp[k, c]
        if n > 0 and zhi > z_max:
            n = _clip(poly, n, z_max, False, tmp)
            for k in range(n):
                for c in range(3):
                    poly[k, c] = tmp[k, c]
        if n == 0:
            continue
        # push the footprint into the solid (against the horizontal part of the outward normal)
        hx, hy = normals[t, 0], normals[t, 1]
        hn = math.sqrt(hx * hx + hy * hy)
        px = -touch * hx / hn if hn > 1e-12 else 0.0
        py = -touch * hy / hn if hn > 1e-12 else 0.0
        xmin = 1e300
        xmax = -1e300
        ymin = 1e300
        ymax = -1e300
        for k in range(n):
            poly[k, 0] += px
            poly[k, 1] += py
            xmin = min(xmin, poly[k, 0])
            xmax = max(xmax, poly[k, 0])
            ymin = min(ymin, poly[k, 1])
            ymax = max(ymax, poly[k, 1])
        i0 = max(math.floor((xmin - ox) / res) - 1, 0)
        i1 = min(math.floor((xmax - ox) / res) + 1, nx - 1)
        j0 = max(math.floor((ymin - oy) / res) - 1, 0)
        j1 = min(math.floor((ymax - oy) / res) + 1, ny - 1)
        if i0 > i1 or j0 > j1:
            continue
        # separating axes: the polygon's edge normals (the cell's axes x, y are handled by the bbox test)
        na = 0
        for k in range(n):
            ex = poly[(k + 1) % n, 0] - poly[k, 0]
            ey = poly[(k + 1) % n, 1] - poly[k, 1]
            el = math.sqrt(ex * ex + ey * ey)
            if el > 1e-12:
                axes[na, 0] = -ey / el
                axes[na, 1] = ex / el
                na += 1
        for i in range(i0, i1 + 1):
            cx0 = ox + i * res
            cx1 = cx0 + res
            if xmax <= cx0 + eps or xmin >= cx1 - eps:
                continue
            for j in range(j0, j1 + 1):
                if occ[i, j]:
                    continue
                cy0 = oy + j * res
                cy1 = cy0 + res
                if ymax <= cy0 + eps or ymin >= cy1 - eps:
                    continue
                separated = False
                for a in range(na):
                    ax, ay = axes[a, 0], axes[a, 1]
                    pmin = 1e300
                    pmax = -1e300
                    for k in range(n):
                        p = poly[k, 0] * ax + poly[k, 1] * ay
                        pmin = min(pmin, p)
                        pmax = max(pmax, p)
                    c0 = cx0 * ax + cy0 * ay
                    c1 = cx1 * ax + cy0 * ay
                    c2 = cx1 * ax + cy1 * ay
                    c3 = cx0 * ax + cy1 * ay
                    rmin = min(min(c0, c1), min(c2, c3))
                    rmax = max(max(c0, c1), max(c2, c3))
                    if pmax <= rmin + eps or pmin >= rmax - eps:
                        separated = True
                        break
                if not separated:
                    occ[i, j] = True


def rasterize_triangles(triangles_m: np.ndarray, face_normals: np.ndarray, grid: GridSpec,
                        config: CostmapConfig = CostmapConfig(), out: np.ndarray | None = None) -> np.ndarray:
    """Cells met by the footprint of triangles clipped to the height band (exact; see module docstring).

    Args:
        triangles_m: (n, 3, 3) float world-frame triangles, metres.
        face_normals: (n, 3) float outward unit normals.
        out: optional grid.shape bool array to OR the result into.
    Returns:
        grid.shape bool occupancy.
    """
    tris = np.ascontiguousarray(triangles_m, dtype=np.float64)
    if tris.ndim != 3 or tris.shape[1:] != (3, 3):
        msg = f"triangles_m must have shape (n, 3, 3), got {tris.shape}"
        raise ValueError(msg)
    normals = np.ascontiguousarray(face_normals, dtype=np.float64)
    if normals.shape != (tris.shape[0], 3):
        msg = f"face_normals must have shape ({tris.shape[0]}, 3), got {normals.shape}"
        raise ValueError(msg)
    occ = np.zeros(grid.shape, dtype=bool) if out is None else out
    if tris.shape[0]:
        _rasterize(tris, normals, float(config.z_min_m), float(config.z_max_m), float(grid.origin_xy_m[0]),
                   float(grid.origin_xy_m[1]), float(grid.resolution_m), int(grid.shape[0]), int(grid.shape[1]),
                   TOUCH_M, _EPS_M, occ)
    return occ


def scene_grid(scene, config: CostmapConfig = CostmapConfig(), margin_m: float = 0.5) -> GridSpec:
    """The lattice-aligned grid covering the scene (its ``bounds_xy_m``, else its meshes) plus a margin."""
    if getattr(scene, "bounds_xy_m", None) is not None:
        lo, hi = scene.bounds_xy_m
    else:
        pts = np.concatenate([np.asarray(m.mesh.vertices)[:, :2] for m in scene.meshes])
        lo, hi = tuple(pts.min(axis=0)), tuple(pts.max(axis=0))
    return GridSpec.covering(tuple(lo), tuple(hi), config.resolution_m, margin_m)


def gt_occupancy(scene, grid: GridSpec | None = None, config: CostmapConfig = CostmapConfig(),
                 solids: bool = True, classes: Sequence[str] | None = None) -> np.ndarray:
    """O_gt: grid.shape bool, True where the scene's geometry in the height band meets the cell.

    Watertight bodies are solids (``solids=True``): the cells inside their footprint count too, not only
    those their faces cross.

    Args:
        scene: anything with ``meshes`` (objects with a trimesh ``mesh``), e.g. a Scene or a UserScene.
        grid: the grid (default: :func:`scene_grid`).
        classes: only meshes of these material classes (``Material.class_name``, e.g. ('glass',)); None = all.
    """
    grid = grid if grid is not None else scene_grid(scene, config)
    occ = np.zeros(grid.shape, dtype=bool)
    for m in scene.meshes:
        mesh = m.mesh
        if len(mesh.faces) == 0 or not getattr(m, "obstacle", True):
            continue
        if classes is not None and getattr(getattr(m, "material", None), "class_name", None) not in classes:
            continue
        rasterize_triangles(np.asarray(mesh.triangles), np.asarray(mesh.face_normals), grid, config, out=occ)
        if solids:
            _fill_solids(mesh, grid, config, occ)
    return occ


_PARITY_JITTER_M = (1.234567e-7, 2.345678e-7)
"""Offset of the inside test's vertical ray, so that it never runs exactly along a shared triangle edge."""


def _inside_vertical(points_xy: np.ndarray, z: float, tris: np.ndarray) -> np.ndarray:
    """(n,) bool: is each (x, y, z) inside the closed triangle soup (parity of crossings of a ray up +z)?"""
    px = points_xy[:, 0][:, None] + _PARITY_JITTER_M[0]
    py = points_xy[:, 1][:, None] + _PARITY_JITTER_M[1]
    a, b, c = tris[None, :, 0], tris[None, :, 1], tris[None, :, 2]
    det = (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (c[..., 0] - a[..., 0]) * (b[..., 1] - a[..., 1])
    ok = np.abs(det) > 1e-15  # vertical triangles are parallel to the ray
    safe = np.where(ok, det, 1.0)
    l1 = ((px - a[..., 0]) * (c[..., 1] - a[..., 1]) - (c[..., 0] - a[..., 0]) * (py - a[..., 1])) / safe
    l2 = ((b[..., 0] - a[..., 0]) * (py - a[..., 1]) - (px - a[..., 0]) * (b[..., 1] - a[..., 1])) / safe
    l0 = 1.0 - l1 - l2
    hit = ok & (l0 >= 0) & (l1 >= 0) & (l2 >= 0)
    zt = l0 * a[..., 2] + l1 * b[..., 2] + l2 * c[..., 2]
    return (np.sum(hit & (zt > z), axis=1) % 2) == 1


def _fill_solids(mesh, grid: GridSpec, config: CostmapConfig, occ: np.ndarray) -> None:
    """Mark the cells inside each watertight body's footprint (a pillar is a disc, not a ring).

    Candidates are the holes of the body's outline; each is kept only if its centre, at the middle of the
    body's part of the height band, lies inside the body (so a courtyard inside a ring stays free).
    """
    bodies = mesh.split(only_watertight=True) if not mesh.is_watertight else [mesh]
    for body in bodies:
        zlo, zhi = max(body.bounds[0, 2], config.z_min_m), min(body.bounds[1, 2], config.z_max_m)
        if zlo > zhi:
            continue
        # the whole body's footprint on the same lattice (not clipped to the grid: the outline must close)
        lo = grid.cell_of(body.bounds[None, 0, :2])[0] - 1
        hi = grid.cell_of(body.bounds[None, 1, :2])[0] + 2
        if np.any(hi <= 0) or np.any(lo >= np.asarray(grid.shape)) or np.any(hi - lo < 3):
            continue
        origin = (grid.origin_xy_m[0] + lo[0] * grid.resolution_m, grid.origin_xy_m[1] + lo[1] * grid.resolution_m)
        sub = GridSpec(origin, (int(hi[0] - lo[0]), int(hi[1] - lo[1])), grid.resolution_m)
        outline = rasterize_triangles(np.asarray(body.triangles), np.asarray(body.face_normals), sub, config)
        holes = ndimage.binary_fill_holes(outline) & ~outline
        if not holes.any():
            continue
        ij = np.argwhere(holes)
        xs, ys = sub.centres_xy_m()
        inside = _inside_vertical(np.stack([xs[ij[:, 0]], ys[ij[:, 1]]], axis=1), 0.5 * (zlo + zhi),
                                  np.asarray(body.triangles, dtype=np.float64))
        keep = ij[inside] + lo
        keep = keep[grid.inside(keep)]
        occ[keep[:, 0], keep[:, 1]] = True


@numba.njit(cache=True, inline="always")
def _in_image(px: float, py: float, pz: float, R: np.ndarray, fx: float, fy: float, cx: float, cy: float,
              w: int, h: int) -> bool:
    """Does the world offset (px, py, pz) from the camera centre project into the image? p_cam = R^T p."""
    xc = R[0, 0] * px + R[1, 0] * py + R[2, 0] * pz
    yc = R[0, 1] * px + R[1, 1] * py + R[2, 1] * pz
    zc = R[0, 2] * px + R[1, 2] * py + R[2, 2] * pz
    if zc <= 1e-6:
        return False
    u = fx * xc / zc + cx
    v = fy * yc / zc + cy
    return -0.5 <= u <= w - 0.5 and -0.5 <= v <= h - 0.5


@numba.njit(cache=True)
def _cast(occ: np.ndarray, ox: float, oy: float, res: float, cam_x: float, cam_y: float, cam_z: float,
          R: np.ndarray, fx: float, fy: float, cx: float, cy: float, w: int, h: int, yaw: float,
          half_fov: float, max_range: float, out: np.ndarray, z_lo: float, z_hi: float, mark_range: float,
          out_vis: np.ndarray) -> None:
    """Fan of 2-D rays from the camera; each walks the grid cell by cell (Amanatides-Woo) to the first
    occupied cell or max(max_range, mark_range), marking in ``out`` the free cells within max_range whose
    floor centre projects into the image and in ``out_vis`` the first occupied cell when it lies within
    mark_range and some point of its centre's vertical segment [z_lo, z_hi] projects into the image."""
    nx, ny = occ.shape
    step_a = 0.5 * res / max_range  # neighbouring rays are at most half a cell apart at max_range
    n_rays = int(2.0 * half_fov / step_a) + 1
    for r in range(n_rays):
        ang = yaw - half_fov + r * step_a
        dx = math.cos(ang)
        dy = math.sin(ang)
        gx = (cam_x - ox) / res
        gy = (cam_y - oy) / res
        i = math.floor(gx)
        j = math.floor(gy)
        si = 1 if dx > 0 else -1
        sj = 1 if dy > 0 else -1
        t_dx = abs(1.0 / dx) if abs(dx) > 1e-12 else 1e300
        t_dy = abs(1.0 / dy) if abs(dy) > 1e-12 else 1e300
        t_x = ((i + 1 - gx) if dx > 0 else (gx - i)) * t_dx
        t_y = ((j + 1 - gy) if dy > 0 else (gy - j)) * t_dy
        t_max = max(max_range, mark_range) / res
        t = 0.0
        while t <= t_max:
            if i < 0 or j < 0 or i >= nx or j >= ny:
                break
            if occ[i, j]:
                px = ox + (i + 0.5) * res - cam_x
                py = oy + (j + 0.5) * res - cam_y
                if px * px + py * py <= mark_range * mark_range:
                    for k in range(9):  # the cell centre's column in the band, 9 heights
                        if _in_image(px, py, z_lo + (z_hi - z_lo) * k / 8.0 - cam_z, R, fx, fy, cx, cy, w, h):
                            out_vis[i, j] = True
                            break
                break
            # the cell centre on the floor
            px = ox + (i + 0.5) * res - cam_x
            py = oy + (j + 0.5) * res - cam_y
            if px * px + py * py <= max_range * max_range and _in_image(px, py, -cam_z, R, fx, fy, cx, cy, w, h):
                out[i, j] = True
            if t_x < t_y:
                t = t_x
                t_x += t_dx
                i += si
            else:
                t = t_y
                t_y += t_dy
                j += sj


def visible_cells(occupied: np.ndarray, grid: GridSpec, poses: Sequence[np.ndarray],
                  intrinsics: Intrinsics | None = None,
                  config: CostmapConfig = CostmapConfig()) -> tuple[np.ndarray, np.ndarray]:
    """(observed free cells, visible obstacle cells O_vis), grid.shape bool each (see the module docstring).

    Args:
        occupied: grid.shape bool obstacles (opaque).
        poses: (4, 4) T_world_from_camera of the optical frame.
        intrinsics: the depth camera (default: the D435 of SensorConfig at 848x480).
    """
    occupied = np.ascontiguousarray(occupied, dtype=bool)
    if occupied.shape != tuple(grid.shape):
        msg = f"occupied must have shape {grid.shape}, got {occupied.shape}"
        raise ValueError(msg)
    if intrinsics is None:
        s = SensorConfig()
        intrinsics = Intrinsics.from_hfov(s.width, s.height, s.hfov_deg)
    out = np.zeros(grid.shape, dtype=bool)
    vis = np.zeros(grid.shape, dtype=bool)
    half_fov = math.radians(intrinsics.hfov_deg) / 2.0 + math.radians(1.0)
    for T in poses:
        T = check_pose(T)
        forward = T[:3, 2]
        yaw = math.atan2(forward[1], forward[0])
        _cast(occupied, float(grid.origin_xy_m[0]), float(grid.origin_xy_m[1]), float(grid.resolution_m),
              float(T[0, 3]), float(T[1, 3]), float(T[2, 3]), np.ascontiguousarray(T[:3, :3]),
              intrinsics.fx_px, intrinsics.fy_px, intrinsics.cx_px, intrinsics.cy_px, intrinsics.width,
              intrinsics.height, yaw, half_fov, float(config.clear_range_m), out, float(config.z_min_m),
              float(config.z_max_m), float(config.mark_range_m), vis)
    return out, vis


def observed_cells(occupied: np.ndarray, grid: GridSpec, poses: Sequence[np.ndarray],
                   intrinsics: Intrinsics | None = None, config: CostmapConfig = CostmapConfig()) -> np.ndarray:
    """grid.shape bool: free cells whose floor centre some pose sees (image, range and line of sight).

    Args: as :func:`visible_cells`.
    """
    return visible_cells(occupied, grid, poses, intrinsics, config)[0]


def free_space(occupied: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """F_gt = observed & ~occupied (paper eqs. 5-6 normalise by |F_gt|)."""
    return np.asarray(observed, bool) & ~np.asarray(occupied, bool)


def ground_truth(scene, grid: GridSpec | None = None, config: CostmapConfig = CostmapConfig(),
                 poses: Sequence[np.ndarray] | None = None, intrinsics: Intrinsics | None = None) -> GroundTruthMap:
    """O_gt, F_gt and O_vis (observed from ``poses``, default the scene's trajectory), glass cells, costs.

    Args:
        scene: a Scene (or anything with ``meshes`` and ``trajectory``).
        grid: default :func:`scene_grid` (the whole scene).
    """
    grid = grid if grid is not None else scene_grid(scene, config)
    occ = gt_occupancy(scene, grid, config)
    glass = gt_occupancy(scene, grid, config, classes=("glass",))
    poses = list(scene.trajectory) if poses is None else list(poses)
    if poses:
        observed, visible = visible_cells(occ, grid, poses, intrinsics, config)
    else:
        observed, visible = np.zeros(grid.shape, bool), np.zeros(grid.shape, bool)
    costs = inflate(occ, grid.resolution_m, config)
    return GroundTruthMap(grid, occ, observed, visible, glass, costs)


def local_ground_truth(scene, pose: np.ndarray, config: CostmapConfig = CostmapConfig(),
                       whole: GroundTruthMap | None = None) -> GroundTruthMap:
    """The robot's local size_m x size_m window (GridSpec.centred) at ``pose``.

    Occupancy and costs are computed exactly on the window; F_gt is the whole trajectory's observed free
    space cropped to it (pass ``whole`` to reuse a whole-scene result).
    """
    T = check_pose(pose)
    window = GridSpec.centred((float(T[0, 3]), float(T[1, 3])), config)
    # Inflation needs the obstacles within the inflation radius outside the window too.
    pad = math.ceil(config.inflation_radius_m / config.resolution_m) + 1
    res = window.resolution_m
    padded = GridSpec((window.origin_xy_m[0] - pad * res, window.origin_xy_m[1] - pad * res),
                      (window.shape[0] + 2 * pad, window.shape[1] + 2 * pad), window.resolution_m)
    occ_p = gt_occupancy(scene, padded, config)
    costs_p = inflate(occ_p, padded.resolution_m, config)
    occ = occ_p[pad:-pad, pad:-pad]
    costs = costs_p[pad:-pad, pad:-pad]
    if whole is None:
        whole = ground_truth(scene, config=config)
    cropped = whole.crop(window)
    observed = cropped.observed & ~occ
    return GroundTruthMap(window, occ, observed, cropped.visible, cropped.glass, costs)
