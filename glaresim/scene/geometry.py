"""Trimesh builders of the generator (world frame, metres): boxes, quads, walls with openings, rooms behind
doors, chairs, pillars and glass slabs."""

from __future__ import annotations

import math

import numpy as np
import trimesh

from glaresim.errors import SceneError
from glaresim.scene.materials import Material
from glaresim.scene.model import SceneMesh
from glaresim.scene.spec import GlassSpec, ObstacleSpec

__all__ = [
    "ROOM_DEPTH_M",
    "box_mesh",
    "chair_mesh",
    "concat_meshes",
    "cube_transform",
    "cylinder_mesh",
    "glass_slab",
    "obstacle_mesh",
    "quad_mesh",
    "room_behind",
    "wall_with_holes",
]


def box_mesh(name: str, lo: tuple[float, float, float], hi: tuple[float, float, float], yaw_rad: float = 0.0,
             about_xy: tuple[float, float] | None = None) -> trimesh.Trimesh:
    """Axis-aligned box [lo, hi] (metres), optionally turned by yaw about ``about_xy`` (default its centre)."""
    lo_a, hi_a = np.asarray(lo, float), np.asarray(hi, float)
    ext = hi_a - lo_a
    if np.any(ext <= 0):
        raise SceneError(f"box has a non-positive extent {ext.tolist()}", key=name)
    centre = (lo_a + hi_a) / 2
    T = np.eye(4)
    T[:3, 3] = centre
    box = trimesh.creation.box(extents=ext, transform=T)
    if yaw_rad:
        pivot = np.array([*(about_xy if about_xy is not None else centre[:2]), 0.0])
        R = trimesh.transformations.rotation_matrix(yaw_rad, [0, 0, 1], pivot)
        box.apply_transform(R)
    return box


def quad_mesh(corners: np.ndarray) -> trimesh.Trimesh:
    """Two triangles over 4 corners (4, 3) given counter-clockwise as seen from the front side."""
    return trimesh.Trimesh(np.asarray(corners, float), np.array([[0, 1, 2], [0, 2, 3]]), process=False)


def concat_meshes(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """One unprocessed mesh of several (float64 vertices, int64 faces)."""
    out = trimesh.util.concatenate(meshes)
    return trimesh.Trimesh(np.asarray(out.vertices, np.float64), np.asarray(out.faces, np.int64), process=False)


def wall_with_holes(name: str, along: str, fixed_lo: float, fixed_hi: float, start: float, stop: float,
                    height: float, holes: list[tuple[float, float, float, float]]) -> trimesh.Trimesh:
    """A wall slab with rectangular holes, as boxes.

    Args:
        along: 'x' (a side wall: spans x in [start, stop], y in [fixed_lo, fixed_hi]) or 'y' (an end wall).
        holes: (centre, width, bottom_z, top_z) along the wall.
    """
    holes = sorted(holes)
    pieces: list[trimesh.Trimesh] = []

    def slab(a: float, b: float, z0: float, z1: float) -> None:
        if b - a <= 1e-9 or z1 - z0 <= 1e-9:
            return
        if along == "x":
            pieces.append(box_mesh(name, (a, fixed_lo, z0), (b, fixed_hi, z1)))
        else:
            pieces.append(box_mesh(name, (fixed_lo, a, z0), (fixed_hi, b, z1)))

    cursor = start
    for centre, width, z0, z1 in holes:
        a, b = centre - width / 2, centre + width / 2
        if a < cursor - 1e-9 or b > stop + 1e-9:
            raise SceneError(f"opening at {centre:g} m (width {width:g} m) overlaps another opening or leaves the "
                             f"wall [{start:g}, {stop:g}] m", key=name)
        slab(cursor, a, 0.0, height)
        slab(a, b, 0.0, min(z0, height))
        slab(a, b, max(z1, 0.0), height)
        cursor = b
    slab(cursor, stop, 0.0, height)
    return concat_meshes(pieces)


ROOM_DEPTH_M = 2.0
"""Depth of the room behind each door (its width is the door's plus 1 m on each side)."""


def room_behind(side: str, centre: float, door_w: float, hw: float, t: float, length: float,
                height: float) -> trimesh.Trimesh:
    """Back wall, two side walls, floor and ceiling of a room behind a door (all in one mesh)."""
    a, b = centre - door_w / 2 - 1.0, centre + door_w / 2 + 1.0  # along the wall
    n0, n1 = (hw, hw + t + ROOM_DEPTH_M) if side != "end" else (length, length + t + ROOM_DEPTH_M)  # outward
    parts = []
    if side == "end":
        parts.append(box_mesh("room", (n1, a - t, 0.0), (n1 + t, b + t, height)))
        parts.append(box_mesh("room", (n0 + t, a - t, 0.0), (n1, a, height)))
        parts.append(box_mesh("room", (n0 + t, b, 0.0), (n1, b + t, height)))
        floor = np.array([[n0, a, 0], [n1, a, 0], [n1, b, 0], [n0, b, 0]])
    else:
        sgn = 1.0 if side == "left" else -1.0
        lo_y, hi_y = sorted((sgn * n1, sgn * (n1 + t)))
        parts.append(box_mesh("room", (a - t, lo_y, 0.0), (b + t, hi_y, height)))
        y_in, y_out = sorted((sgn * (n0 + t), sgn * n1))
        parts.append(box_mesh("room", (a - t, y_in, 0.0), (a, y_out, height)))
        parts.append(box_mesh("room", (b, y_in, 0.0), (b + t, y_out, height)))
        y0, y1 = sorted((sgn * n0, sgn * n1))
        floor = np.array([[a, y0, 0], [b, y0, 0], [b, y1, 0], [a, y1, 0]])
    ceiling = floor[::-1].copy()
    ceiling[:, 2] = height
    parts += [quad_mesh(floor), quad_mesh(ceiling)]
    return concat_meshes(parts)


def chair_mesh(name: str, x: float, y: float, yaw: float, depth: float, width: float, seat_h: float) -> trimesh.Trimesh:
    """A chair at (x, y) turned by ``yaw`` (radians): a seat of ``depth`` x ``width`` at ``seat_h`` on four legs,
    and a back."""
    leg = 0.035
    parts = [box_mesh(name, (x - depth / 2, y - width / 2, seat_h - 0.04), (x + depth / 2, y + width / 2, seat_h))]
    for sx in (-1, 1):
        for sy in (-1, 1):
            cx, cy = x + sx * (depth / 2 - leg / 2), y + sy * (width / 2 - leg / 2)
            parts.append(box_mesh(name, (cx - leg / 2, cy - leg / 2, 0.0), (cx + leg / 2, cy + leg / 2, seat_h - 0.04)))
    back_lo, back_hi = (x - depth / 2, y - width / 2, seat_h), (x - depth / 2 + 0.04, y + width / 2, seat_h + 0.45)
    parts.append(box_mesh(name, back_lo, back_hi))
    out = concat_meshes(parts)
    if yaw:
        out.apply_transform(trimesh.transformations.rotation_matrix(yaw, [0, 0, 1], [x, y, 0.0]))
    return out


def obstacle_mesh(o: ObstacleSpec, name: str, rng: np.random.Generator, ceiling_m: float) -> trimesh.Trimesh:
    """The mesh of an obstacle spec ('box', 'cylinder' or 'chair'), its position and size drawn from ``rng``."""
    x, y, yaw = o.x_m.sample(rng), o.y_m.sample(rng), math.radians(o.yaw_deg.sample(rng))
    if o.type == "box":
        sx, sy, sz = o.size_m
        return box_mesh(name, (x - sx / 2, y - sy / 2, 0.0), (x + sx / 2, y + sy / 2, sz), yaw)
    if o.type == "cylinder":
        r, h = o.radius_m.sample(rng), min(o.height_m.sample(rng), ceiling_m)
        return cylinder_mesh(r, h, x, y)
    return chair_mesh(name, x, y, yaw, *o.size_m)


def cylinder_mesh(radius: float, height: float, x: float, y: float, sections: int = 32) -> trimesh.Trimesh:
    """An upright cylinder standing on the floor at (x, y), metres."""
    T = np.eye(4)
    T[:3, 3] = (x, y, height / 2)
    c = trimesh.creation.cylinder(radius=radius, height=height, sections=sections, transform=T)
    return trimesh.Trimesh(np.asarray(c.vertices, np.float64), np.asarray(c.faces, np.int64), process=False)


def cube_transform(lo: tuple[float, float, float], hi: tuple[float, float, float], yaw_rad: float = 0.0) -> np.ndarray:
    """(4, 4) map of the cube [-1, 1]^3 onto the box [lo, hi] turned by yaw about its centre."""
    lo_a, hi_a = np.asarray(lo, float), np.asarray(hi, float)
    T = np.diag([*((hi_a - lo_a) / 2), 1.0])
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    R = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    T = R @ T
    T[:3, 3] = (lo_a + hi_a) / 2
    return T


def glass_slab(name: str, g: GlassSpec, rng: np.random.Generator) -> tuple[SceneMesh, dict]:
    """A glass slab of the spec (position, size, ior and yaw drawn from ``rng``) and its drawn parameters."""
    x, y = g.x_m.sample(rng), g.y_m.sample(rng)
    length, height, thick = g.length_m.sample(rng), g.height_m.sample(rng), g.thickness_m.sample(rng)
    ior, yaw = g.ior.sample(rng), g.yaw_deg.sample(rng)
    lo, hi = (x - length / 2, y - thick / 2, 0.0), (x + length / 2, y + thick / 2, height)
    mesh = box_mesh(name, lo, hi, math.radians(yaw))
    params = {"x_m": x, "y_m": y, "length_m": length, "height_m": height, "thickness_m": thick, "ior": ior,
              "yaw_deg": yaw}
    material = Material(name, "glass", (1.0, 1.0, 1.0), 1.0, 1.0, 0.0, ior)
    return SceneMesh(name, mesh, material, cube_to_world=cube_transform(lo, hi, math.radians(yaw))), params
