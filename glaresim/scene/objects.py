"""Tables and the things on them: glass vessels (cups, bottles, vases), chrome cans and bowls, boxes, books,
mugs and fruit (world frame, metres).

A glass vessel is a closed, thin-walled shell of revolution (outer wall, rim, inner wall and a thicker
base; ``GLASS_WALL_M`` / ``GLASS_BASE_M``), watertight, of solid glass (``Material.solid``: Mitsuba's
refracting ``dielectric``, whatever the renderer's thin-glass mode): as a real cup or bottle, it refracts
the table and the dots behind it, which is why the real D435 loses 29-77 % of the depth inside the glass
of the ClearGrasp frames (``tests/test_emulate_physics.py``). Every vessel has material class 'glass'
(4); chrome objects are near-mirror coats (class 3: specular 1, roughness <= 0.04).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import trimesh

from glaresim.scene.geometry import box_mesh, concat_meshes, cylinder_mesh
from glaresim.scene.materials import Material
from glaresim.scene.model import SceneMesh
from glaresim.scene.spec import ClutterSpec

__all__ = [
    "GLASS_BASE_M",
    "GLASS_KINDS",
    "GLASS_WALL_M",
    "VESSEL_SECTIONS",
    "furnished_table",
    "object_meshes",
    "table_meshes",
    "vessel_mesh",
    "vessel_profile",
]

GLASS_KINDS = ("cup", "bottle", "vase")
"""Object kinds made of glass (material class 4)."""

GLASS_WALL_M = 0.0025
"""Wall thickness of glass vessels."""

GLASS_BASE_M = 0.006
"""Thickness of a glass vessel's base."""

VESSEL_SECTIONS = 32
"""Facets around a vessel's axis."""

_FOOTPRINT_MARGIN_M = 0.01
"""Gap kept between two objects' footprint circles and between an object and the table's edge."""


def vessel_profile(kind: str, rng: np.random.Generator) -> list[tuple[float, float]]:
    """(z, radius) rings of a vessel from its base up, metres: a tumbler, a bottle with shoulder and neck,
    or a vase that swells and narrows."""
    if kind == "cup":
        r, h = float(rng.uniform(0.03, 0.045)), float(rng.uniform(0.08, 0.14))
        return [(0.0, r * float(rng.uniform(0.75, 1.0))), (h, r)]
    if kind == "bottle":
        r, h = float(rng.uniform(0.03, 0.045)), float(rng.uniform(0.1, 0.2))
        neck_r, shoulder = float(rng.uniform(0.011, 0.016)), float(rng.uniform(0.025, 0.05))
        return [(0.0, r), (h, r), (h + shoulder, neck_r), (h + shoulder + float(rng.uniform(0.03, 0.07)), neck_r)]
    r, h = float(rng.uniform(0.04, 0.07)), float(rng.uniform(0.15, 0.3))
    return [(0.0, 0.7 * r), (0.4 * h, r), (h, float(rng.uniform(0.45, 0.8)) * r)]


def vessel_mesh(profile: list[tuple[float, float]], wall_m: float = GLASS_WALL_M, base_m: float = GLASS_BASE_M,
                sections: int = VESSEL_SECTIONS) -> trimesh.Trimesh:
    """A watertight, open-topped shell of revolution about z (base centre at the origin), metres.

    Args:
        profile: (z, outer radius) rings from the base (z = 0) up; the inner wall lies ``wall_m`` inside,
            down to the base's top at ``base_m``.
    """
    outer = [(r, z) for z, r in profile]
    zs, rs = [z for z, _ in profile], [r for _, r in profile]
    # the inner wall: wall_m inside the outer one, its lowest ring on the base's top (radius taken there)
    inner = [(max((r if z >= base_m else float(np.interp(base_m, zs, rs))) - wall_m, 1e-3), max(z, base_m))
             for z, r in profile][::-1]
    section = np.array([(0.0, 0.0), *outer, *inner, (0.0, base_m)], np.float64)
    shell = trimesh.creation.revolve(section, sections=sections)
    return trimesh.Trimesh(np.asarray(shell.vertices, np.float64), np.asarray(shell.faces, np.int64), process=False)


def _pose(x: float, y: float, z: float, yaw: float, lying: bool, lift: float) -> np.ndarray:
    """(4, 4) local -> world of an object standing at (x, y, z) turned by yaw, or lying on its side (its
    axis along the yaw direction, lifted by ``lift`` so that it rests on z)."""
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    if lying:  # local z (the axis) -> world x of the yaw frame; local x -> world -z
        R = R @ np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = (x, y, z + (lift if lying else 0.0))
    return T


def _transformed(mesh: trimesh.Trimesh, T: np.ndarray) -> trimesh.Trimesh:
    v = np.asarray(mesh.vertices, np.float64) @ T[:3, :3].T + T[:3, 3]
    return trimesh.Trimesh(v, np.asarray(mesh.faces, np.int64), process=False)


def _footprint_radius(kind: str, profile: list[tuple[float, float]] | None, size: tuple[float, ...]) -> float:
    if profile is not None:
        return max(r for _, r in profile)
    if kind in ("box", "book"):
        return float(np.hypot(size[0], size[1]) / 2)
    return float(size[0])  # the radius of cans, bowls, mugs and balls


def _draw_object(kind: str, rng: np.random.Generator) -> dict[str, Any]:
    """The drawn shape of one object (no position yet): a profile for vessels, sizes for the rest."""
    if kind in GLASS_KINDS:
        return {"profile": vessel_profile(kind, rng)}
    if kind == "chrome_can":
        return {"size": (float(rng.uniform(0.03, 0.04)), float(rng.uniform(0.08, 0.13)))}
    if kind == "chrome_bowl":
        return {"size": (float(rng.uniform(0.06, 0.1)), float(rng.uniform(0.04, 0.07)))}
    if kind == "box":
        return {"size": tuple(float(v) for v in rng.uniform([0.08, 0.06, 0.04], [0.25, 0.18, 0.15]))}
    if kind == "book":
        return {"size": tuple(float(v) for v in rng.uniform([0.15, 0.2, 0.015], [0.24, 0.3, 0.05]))}
    if kind == "mug":
        return {"size": (float(rng.uniform(0.038, 0.05)), float(rng.uniform(0.08, 0.11)))}
    return {"size": (float(rng.uniform(0.03, 0.05)),)}  # ball


def object_meshes(name: str, kind: str, shape: dict[str, Any], x: float, y: float, z: float, yaw: float,
                  lying: bool, rng: np.random.Generator, ior: float) -> list[SceneMesh]:
    """The meshes of one object standing (or lying) on the plane z at (x, y), turned by ``yaw`` radians.

    Returns one SceneMesh, ``name``.
    """
    if kind in GLASS_KINDS:
        profile = shape["profile"]
        lift = max(r for _, r in profile)
        mesh = _transformed(vessel_mesh(profile), _pose(x, y, z, yaw, lying, lift))
        return [SceneMesh(name, mesh, Material(name, "glass", (1.0, 1.0, 1.0), 1.0, 1.0, 0.0, ior, solid=True))]
    size = shape["size"]
    if kind in ("chrome_can", "chrome_bowl", "mug"):
        r, h = size
        local = cylinder_mesh(r, h, 0.0, 0.0, sections=24)
        if kind == "chrome_bowl":  # a bowl's frustum: 60 % of the rim's radius at the foot
            vtx = np.asarray(local.vertices, np.float64).copy()
            vtx[:, :2] *= (0.6 + 0.4 * vtx[:, 2:3] / h)
            local = trimesh.Trimesh(vtx, np.asarray(local.faces, np.int64), process=False)
        mesh = _transformed(local, _pose(x, y, z, yaw, lying and kind == "chrome_can", r))
        if kind == "mug":
            colour = tuple(float(v) for v in rng.uniform(0.1, 0.8, 3))
            mat = Material(name, "surface", colour, float(np.mean(colour)), float(rng.uniform(0.3, 0.6)),
                           float(rng.uniform(0.08, 0.2)))
        else:
            grey = float(rng.uniform(0.03, 0.1))
            mat = Material(name, "surface", (grey, grey, grey), grey, 1.0, float(rng.uniform(0.005, 0.04)))
        return [SceneMesh(name, mesh, mat)]
    if kind == "ball":
        local = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
        mesh = trimesh.Trimesh(np.asarray(local.vertices, np.float64) + np.array([x, y, z + size[0]]),
                               np.asarray(local.faces, np.int64), process=False)
        colour = [(0.45, 0.6, 0.08), (0.7, 0.08, 0.05), (0.85, 0.4, 0.05)][int(rng.integers(3))]
        mat = Material(name, "surface", colour, float(np.mean(colour)), 0.3, float(rng.uniform(0.15, 0.3)))
        return [SceneMesh(name, mesh, mat)]
    sx, sy, sz = size
    mesh = box_mesh(name, (x - sx / 2, y - sy / 2, z), (x + sx / 2, y + sy / 2, z + sz), yaw)
    colour = tuple(float(v) for v in rng.uniform(0.05, 0.85, 3))
    gloss = 0.0 if kind == "box" else float(rng.uniform(0.0, 0.4))
    mat = Material(name, "surface", colour, float(np.mean(colour)), gloss, float(rng.uniform(0.15, 0.5)))
    return [SceneMesh(name, mesh, mat)]


def table_meshes(name: str, x: float, y: float, length: float, width: float, height: float, yaw: float,
                 material: Material) -> SceneMesh:
    """A table: a 3 cm top of ``length`` (along its yaw) x ``width`` at ``height`` on four 4 cm legs, one mesh."""
    top_t, leg = 0.03, 0.04
    parts = [box_mesh(name, (x - length / 2, y - width / 2, height - top_t), (x + length / 2, y + width / 2, height))]
    for sx in (-1, 1):
        for sy in (-1, 1):
            cx, cy = x + sx * (length / 2 - leg), y + sy * (width / 2 - leg)
            lo, hi = (cx - leg / 2, cy - leg / 2, 0.0), (cx + leg / 2, cy + leg / 2, height - top_t)
            parts.append(box_mesh(name, lo, hi))
    mesh = concat_meshes(parts)
    if yaw:
        mesh.apply_transform(trimesh.transformations.rotation_matrix(yaw, [0, 0, 1], [x, y, 0.0]))
    return SceneMesh(name, mesh, material)


def furnished_table(prefix: str, x: float, y: float, length: float, width: float, height: float, yaw: float,
                    clutter: ClutterSpec, rng: np.random.Generator, material: Material,
                    centre_local: tuple[float, float] | None = None) -> tuple[list[SceneMesh], dict[str, Any]]:
    """A table (mesh ``prefix``) and objects on its top (``prefix``_o<k>), drawn from ``clutter``.

    Objects stand within a circle of ``clutter.spread_m`` around a point of the top (``centre_local``, in the
    table's frame, or drawn), their footprints kept apart and inside the top; an object that does not fit
    after 40 tries is left out.

    Returns:
        (meshes, params): params has the objects' kind, position, yaw, lying flag and footprint radius, and
        'centre_xyz' (world) of the objects' circle.
    """
    meshes = [table_meshes(prefix, x, y, length, width, height, yaw, material)]
    spread = clutter.spread_m.sample(rng)
    hx, hy = length / 2 - _FOOTPRINT_MARGIN_M, width / 2 - _FOOTPRINT_MARGIN_M
    if centre_local is None:
        centre_local = (float(rng.uniform(-max(hx - spread, 0.0), max(hx - spread, 0.0))),
                        float(rng.uniform(-max(hy - spread, 0.0), max(hy - spread, 0.0))))
    c, s = math.cos(yaw), math.sin(yaw)

    def world(lx: float, ly: float) -> tuple[float, float]:
        return x + c * lx - s * ly, y + s * lx + c * ly

    n = clutter.objects.sample(rng)
    placed: list[tuple[float, float, float]] = []  # local (x, y, footprint radius)
    objects = []
    for k in range(n):
        kind = clutter.kinds[int(rng.integers(len(clutter.kinds)))]
        shape = _draw_object(kind, rng)
        lying = kind in ("cup", "bottle", "chrome_can") and rng.random() < clutter.lying_prob
        ior = clutter.glass_ior.sample(rng)
        if lying:  # lying: the footprint is the length along the axis
            profile = shape.get("profile")
            reach = (profile[-1][0] if profile is not None else shape["size"][1]) / 2 + 0.02
            foot = max(_footprint_radius(kind, profile, shape.get("size", (0.0, 0.0))), reach)
        else:
            foot = _footprint_radius(kind, shape.get("profile"), shape.get("size", (0.0, 0.0)))
        for _attempt in range(40):
            rr, th = spread * math.sqrt(rng.random()), float(rng.uniform(0, 2 * math.pi))
            lx, ly = centre_local[0] + rr * math.cos(th), centre_local[1] + rr * math.sin(th)
            if abs(lx) + foot > hx or abs(ly) + foot > hy:
                continue
            if any(math.hypot(lx - px, ly - py) < foot + pr + _FOOTPRINT_MARGIN_M for px, py, pr in placed):
                continue
            yaw_o = float(rng.uniform(-math.pi, math.pi))
            wx, wy = world(lx, ly)
            name = f"{prefix}_o{k}"
            if lying:  # the lying object's middle, not its base, sits at the drawn point
                axis_len = (shape["profile"][-1][0] if "profile" in shape else shape["size"][1])
                wx -= math.cos(yaw_o) * axis_len / 2
                wy -= math.sin(yaw_o) * axis_len / 2
            meshes += object_meshes(name, kind, shape, wx, wy, height, yaw_o, lying, rng, ior)
            placed.append((lx, ly, foot))
            objects.append({"name": name, "kind": kind, "x_m": wx, "y_m": wy, "yaw_deg": math.degrees(yaw_o),
                            "lying": bool(lying), "footprint_m": foot})
            break
    cx, cy = world(*centre_local)
    return meshes, {"objects": objects, "centre_xyz": [cx, cy, height], "spread_m": spread}
