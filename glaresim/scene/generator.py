"""Spec + seed -> a :class:`Scene`: trimesh geometry with material tags, lights and a camera trajectory.

World frame: x along the corridor (forward), y left, z up, floor at z = 0. The corridor's inner faces are
x in [0, length], y in [-width / 2, width / 2], z in [0, height]. The trajectory holds
``T_world_from_camera`` of the left-IR optical frame (x right, y down, z forward).

Every random draw comes from ``numpy.random.default_rng([seed, stream])`` with one stream per concern
(dimensions, materials, path, glass, obstacles, lamps, sun, jitter), so the same spec and seed give the
same bytes and a change in one section does not reshuffle the others.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh
from scipy import ndimage

from glaresim.errors import SceneError
from glaresim.frame import MATERIAL_CLASSES, robot_camera_pose
from glaresim.scene.spec import (
    LAMP_IR_RATIO,
    GlassSpec,
    ObstacleSpec,
    SceneSpec,
    Span,
    SurfaceSpec,
    load_spec,
)
from glaresim.scene.texture import TextureSpec

__all__ = [
    "MATERIAL_CLASSES",
    "MIRROR_ROUGHNESS_MAX",
    "TEXTURE_DEFAULTS",
    "Light",
    "Material",
    "Scene",
    "SceneMesh",
    "build",
    "robot_camera_pose",
]


MIRROR_ROUGHNESS_MAX = 0.05
"""A specular surface with roughness (GGX alpha) at or below this counts as a near-mirror."""

_OFF_AXIS_M = (0.137, 0.071)
"""(y, z) offset of the test layouts' wall and pane centres from the optical axis (see _build_test_layout)."""

_KIND_NAMES = {"box": "box", "cylinder": "pillar", "chair": "chair"}
"""Shape-id prefix of each obstacle type (ids are ``<prefix>_<index>``, the index counting all obstacles)."""

_STREAMS = {"dims": 0, "materials": 1, "path": 2, "glass": 3, "obstacles": 4, "lamps": 5, "sun": 6, "jitter": 7,
            "openings": 8, "camera": 9, "texture": 10}

TEXTURE_DEFAULTS: dict[str, dict[str, dict[str, tuple[float, float] | str | float]]] = {
    "L0": {"floor": {"kind": "tiles", "contrast": (0.25, 0.4), "tile_m": (0.3, 0.6)},
           "walls": {"kind": "grain", "contrast": (0.15, 0.3)},
           "obstacle": {"kind": "grain", "contrast": (0.2, 0.35)}},
    "L1": {"floor": {"kind": "tiles", "contrast": (0.2, 0.35), "tile_m": (0.3, 0.6)},
           "walls": {"kind": "grain", "contrast": (0.15, 0.3)},
           "obstacle": {"kind": "grain", "contrast": (0.2, 0.35)}},
    "L2": {"floor": {"kind": "tiles", "contrast": (0.15, 0.3), "tile_m": (0.4, 0.8)},
           "walls": {"kind": "grain", "contrast": (0.15, 0.3)},
           "obstacle": {"kind": "grain", "contrast": (0.2, 0.35)}},
}
"""Procedural textures of the corridor scenes per glare level and role ('floor', 'walls' also for the
ceiling, 'obstacle'): kind and [lo, hi] ranges drawn per seed (glaresim.scene.texture). Real floors show
tiles, grout and grain (polished L2 floors a little less: the coat hides part of the base), walls paint or
plaster grain."""



@dataclass(frozen=True)
class Material:
    """A surface's optical parameters in the visible (RGB) and at 850 nm (IR).

    ``kind`` is 'surface' (diffuse base + optional specular coat), 'glass' (a dielectric) or 'emitter'
    (a lamp panel).
    """

    name: str
    kind: str = "surface"
    base_color: tuple[float, float, float] = (0.5, 0.5, 0.5)
    """Visible diffuse albedo, linear RGB."""
    ir_reflectance: float = 0.5
    """Diffuse albedo at 850 nm."""
    specular: float = 0.0
    """Weight of the specular coat in [0, 1]."""
    roughness: float = 0.5
    """GGX alpha of the coat."""
    ior: float = 1.5
    """Index of refraction (glass, and the coat's dielectric)."""
    radiance_rgb: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Emitted visible radiance (emitters)."""
    radiance_ir: float = 0.0
    """Emitted 850 nm radiance (emitters)."""
    texture: TextureSpec = field(default_factory=TextureSpec)
    """Procedural albedo texture multiplied onto the diffuse base (both IR and RGB); kind 'none' = uniform."""

    @property
    def class_name(self) -> str:
        """'matte', 'glossy', 'mirror', 'glass' or 'emitter' (see MATERIAL_CLASSES)."""
        if self.kind == "emitter":
            return "emitter"
        if self.kind == "glass":
            return "glass"
        if self.specular > 0.0:
            return "mirror" if self.roughness <= MIRROR_ROUGHNESS_MAX else "glossy"
        return "matte"

    @property
    def class_id(self) -> int:
        """Shared material-class id."""
        return MATERIAL_CLASSES[self.class_name]


@dataclass(frozen=True, eq=False)
class SceneMesh:
    """One shape: a triangle mesh in the world frame (metres) and its material."""

    name: str
    mesh: trimesh.Trimesh
    material: Material
    obstacle: bool = True
    """Counts for the ground-truth occupancy (False for e.g. the sky panels outside windows)."""
    cube_to_world: np.ndarray | None = None
    """(4, 4) transform of Mitsuba's cube [-1, 1]^3 onto this mesh when it is exactly a box (glass slabs:
    exported as a ``cube`` dict so that the emulator can treat thin glass), else None."""


@dataclass(frozen=True)
class Light:
    """A light source.

    ``kind`` 'area' names the emitting mesh in ``mesh``; 'directional' has ``direction`` (world, the way
    the light travels) and irradiance.
    """

    name: str
    kind: str
    rgb: tuple[float, float, float]
    """Visible radiance ('area', 'environment') or irradiance ('directional')."""
    ir: float
    """850 nm radiance or irradiance."""
    direction: tuple[float, float, float] | None = None
    mesh: str | None = None


@dataclass(eq=False)
class Scene:
    """A built scene: geometry, lights, trajectory and provenance. Render it via ``glaresim.render.mitsuba_dict``."""

    name: str
    glare_level: str | None
    meshes: list[SceneMesh]
    lights: list[Light]
    trajectory: list[np.ndarray]
    """(4, 4) float64 T_world_from_camera of the left-IR optical frame, one per frame."""
    timestamps_s: list[float]
    """Time of each pose in seconds (k / fps)."""
    seed: int | None = None
    spec: SceneSpec | None = None
    params: dict[str, Any] = field(default_factory=dict)
    """The values drawn from the spec's ranges (JSON-serialisable), for provenance."""
    bounds_xy_m: tuple[tuple[float, float], tuple[float, float]] | None = None
    """((x_min, y_min), (x_max, y_max)) of the region the ground-truth grid covers; None = the meshes'."""
    _mitsuba_cache: dict[Any, dict] = field(default_factory=dict, repr=False)

    @property
    def material_classes(self) -> dict[str, int]:
        """{shape id: material-class id} (ids in MATERIAL_CLASSES)."""
        return {m.name: m.material.class_id for m in self.meshes}

    def mesh(self, name: str) -> SceneMesh:
        """The mesh called ``name``."""
        for m in self.meshes:
            if m.name == name:
                return m
        raise SceneError(f"no mesh named {name!r} (meshes: {', '.join(m.name for m in self.meshes)})", key=name)

    def metadata(self) -> dict[str, Any]:
        """JSON-serialisable provenance: name, seed, glare level and drawn parameters."""
        return {"scene": self.name, "seed": self.seed, "glare_level": self.glare_level, "params": dict(self.params)}


# --------------------------------------------------------------------------------------------- geometry


def _box(name: str, lo: tuple[float, float, float], hi: tuple[float, float, float], yaw_rad: float = 0.0,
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


def _quad(corners: np.ndarray) -> trimesh.Trimesh:
    """Two triangles over 4 corners (4, 3) given counter-clockwise as seen from the front side."""
    return trimesh.Trimesh(np.asarray(corners, float), np.array([[0, 1, 2], [0, 2, 3]]), process=False)


def _concat(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    out = trimesh.util.concatenate(meshes)
    return trimesh.Trimesh(np.asarray(out.vertices, np.float64), np.asarray(out.faces, np.int64), process=False)


def _material(name: str, s: SurfaceSpec, rng: np.random.Generator,
              texture: TextureSpec = TextureSpec()) -> Material:
    spec_w = s.specular.sample(rng)
    rough = s.roughness.sample(rng)
    ir = s.ir_reflectance.sample(rng) if s.ir_reflectance is not None else float(np.mean(s.base_color))
    return Material(name, "surface", tuple(s.base_color), ir, spec_w, rough, texture=texture)


def _texture(level: str | None, role: str, rng: np.random.Generator) -> TextureSpec:
    """The texture of a corridor surface (TEXTURE_DEFAULTS; uniform for an unknown level)."""
    table = TEXTURE_DEFAULTS.get(level or "", {}).get(role)
    if table is None:
        return TextureSpec()
    kw: dict[str, Any] = {"seed": int(rng.integers(2**31))}
    for key, value in table.items():
        kw[key] = float(rng.uniform(*value)) if isinstance(value, tuple) else value
    return TextureSpec(**kw)


def _wall_with_holes(name: str, along: str, fixed_lo: float, fixed_hi: float, start: float, stop: float,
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
            pieces.append(_box(name, (a, fixed_lo, z0), (b, fixed_hi, z1)))
        else:
            pieces.append(_box(name, (fixed_lo, a, z0), (fixed_hi, b, z1)))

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
    return _concat(pieces)


ROOM_DEPTH_M = 2.0
"""Depth of the room behind each door (its width is the door's plus 1 m on each side)."""


def _room_behind(side: str, centre: float, door_w: float, hw: float, t: float, length: float,
                 height: float) -> trimesh.Trimesh:
    """Back wall, two side walls, floor and ceiling of a room behind a door (all in one mesh)."""
    a, b = centre - door_w / 2 - 1.0, centre + door_w / 2 + 1.0  # along the wall
    n0, n1 = (hw, hw + t + ROOM_DEPTH_M) if side != "end" else (length, length + t + ROOM_DEPTH_M)  # outward
    parts = []
    if side == "end":
        parts.append(_box("room", (n1, a - t, 0.0), (n1 + t, b + t, height)))
        parts.append(_box("room", (n0 + t, a - t, 0.0), (n1, a, height)))
        parts.append(_box("room", (n0 + t, b, 0.0), (n1, b + t, height)))
        floor = np.array([[n0, a, 0], [n1, a, 0], [n1, b, 0], [n0, b, 0]])
    else:
        sgn = 1.0 if side == "left" else -1.0
        lo_y, hi_y = sorted((sgn * n1, sgn * (n1 + t)))
        parts.append(_box("room", (a - t, lo_y, 0.0), (b + t, hi_y, height)))
        y_in, y_out = sorted((sgn * (n0 + t), sgn * n1))
        parts.append(_box("room", (a - t, y_in, 0.0), (a, y_out, height)))
        parts.append(_box("room", (b, y_in, 0.0), (b + t, y_out, height)))
        y0, y1 = sorted((sgn * n0, sgn * n1))
        floor = np.array([[a, y0, 0], [b, y0, 0], [b, y1, 0], [a, y1, 0]])
    ceiling = floor[::-1].copy()
    ceiling[:, 2] = height
    parts += [_quad(floor), _quad(ceiling)]
    return _concat(parts)


def _chair(name: str, x: float, y: float, yaw: float, depth: float, width: float, seat_h: float) -> trimesh.Trimesh:
    leg = 0.035
    parts = [_box(name, (x - depth / 2, y - width / 2, seat_h - 0.04), (x + depth / 2, y + width / 2, seat_h))]
    for sx in (-1, 1):
        for sy in (-1, 1):
            cx, cy = x + sx * (depth / 2 - leg / 2), y + sy * (width / 2 - leg / 2)
            parts.append(_box(name, (cx - leg / 2, cy - leg / 2, 0.0), (cx + leg / 2, cy + leg / 2, seat_h - 0.04)))
    back_lo, back_hi = (x - depth / 2, y - width / 2, seat_h), (x - depth / 2 + 0.04, y + width / 2, seat_h + 0.45)
    parts.append(_box(name, back_lo, back_hi))
    out = _concat(parts)
    if yaw:
        out.apply_transform(trimesh.transformations.rotation_matrix(yaw, [0, 0, 1], [x, y, 0.0]))
    return out


def _obstacle_mesh(o: ObstacleSpec, name: str, rng: np.random.Generator, ceiling_m: float) -> trimesh.Trimesh:
    x, y, yaw = o.x_m.sample(rng), o.y_m.sample(rng), math.radians(o.yaw_deg.sample(rng))
    if o.type == "box":
        sx, sy, sz = o.size_m
        return _box(name, (x - sx / 2, y - sy / 2, 0.0), (x + sx / 2, y + sy / 2, sz), yaw)
    if o.type == "cylinder":
        r, h = o.radius_m.sample(rng), min(o.height_m.sample(rng), ceiling_m)
        return _cylinder(r, h, x, y)
    return _chair(name, x, y, yaw, *o.size_m)


def _cylinder(radius: float, height: float, x: float, y: float, sections: int = 32) -> trimesh.Trimesh:
    T = np.eye(4)
    T[:3, 3] = (x, y, height / 2)
    c = trimesh.creation.cylinder(radius=radius, height=height, sections=sections, transform=T)
    return trimesh.Trimesh(np.asarray(c.vertices, np.float64), np.asarray(c.faces, np.int64), process=False)


def _cube_transform(lo: tuple[float, float, float], hi: tuple[float, float, float], yaw_rad: float = 0.0) -> np.ndarray:
    """(4, 4) map of the cube [-1, 1]^3 onto the box [lo, hi] turned by yaw about its centre."""
    lo_a, hi_a = np.asarray(lo, float), np.asarray(hi, float)
    T = np.diag([*((hi_a - lo_a) / 2), 1.0])
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    R = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    T = R @ T
    T[:3, 3] = (lo_a + hi_a) / 2
    return T


def _glass(name: str, g: GlassSpec, rng: np.random.Generator) -> tuple[SceneMesh, dict]:
    x, y = g.x_m.sample(rng), g.y_m.sample(rng)
    length, height, thick = g.length_m.sample(rng), g.height_m.sample(rng), g.thickness_m.sample(rng)
    ior, yaw = g.ior.sample(rng), g.yaw_deg.sample(rng)
    lo, hi = (x - length / 2, y - thick / 2, 0.0), (x + length / 2, y + thick / 2, height)
    mesh = _box(name, lo, hi, math.radians(yaw))
    params = {"x_m": x, "y_m": y, "length_m": length, "height_m": height, "thickness_m": thick, "ior": ior,
              "yaw_deg": yaw}
    material = Material(name, "glass", (1.0, 1.0, 1.0), 1.0, 1.0, 0.0, ior)
    return SceneMesh(name, mesh, material, cube_to_world=_cube_transform(lo, hi, math.radians(yaw))), params


# --------------------------------------------------------------------------------------------- placement


class _Placer:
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
        hull = _convex_hull_2d(pts)
        reach = margin_m + self.res * 0.7072
        out = np.zeros(self.X.shape, bool)
        i0 = max(int((pts[:, 0].min() - reach - self.x0) / self.res) - 1, 0)
        i1 = min(int((pts[:, 0].max() + reach - self.x0) / self.res) + 2, self.nx)
        j0 = max(int((pts[:, 1].min() - reach - self.y0) / self.res) - 1, 0)
        j1 = min(int((pts[:, 1].max() + reach - self.y0) / self.res) + 2, self.ny)
        if i0 >= i1 or j0 >= j1:
            return out
        X, Y = self.X[i0:i1, j0:j1], self.Y[i0:i1, j0:j1]
        out[i0:i1, j0:j1] = _polygon_distance(X.ravel(), Y.ravel(), hull).reshape(X.shape) <= reach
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


def _convex_hull_2d(pts: np.ndarray) -> np.ndarray:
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


def _polygon_distance(x: np.ndarray, y: np.ndarray, hull: np.ndarray) -> np.ndarray:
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


# --------------------------------------------------------------------------------------------- build


def _rng(seed: int, stream: str) -> np.random.Generator:
    return np.random.default_rng([int(seed), _STREAMS[stream]])


def build(spec: SceneSpec | str, seed: int = 0, overrides: dict[str, Any] | None = None) -> Scene:
    """Build a scene from a spec (or a shipped name / spec path) and a seed.

    Args:
        spec: a SceneSpec, a shipped name or a path to a spec file.
        seed: non-negative integer; the same spec and seed give byte-identical meshes and trajectory.
        overrides: spec keys to replace before building, e.g. ``{"wall_distance_m": 2.5}`` or
            ``{"floor.roughness": 0.01}`` (see SceneSpec.with_overrides).
    Raises:
        SceneError: a spec value that cannot be built (an opening off its wall, ...).
    """
    if not isinstance(spec, SceneSpec):
        spec = load_spec(spec)
    if overrides:
        spec = spec.with_overrides(overrides)
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise SceneError(f"seed must be a non-negative integer, got {seed!r}", path=spec.path)
    try:
        if spec.layout == "corridor":
            return _build_corridor(spec, int(seed))
        return _build_test_layout(spec, int(seed))
    except SceneError as err:
        if err.path is None and spec.path is not None:
            raise SceneError(err.msg, path=spec.path, key=err.key) from err
        raise


def _lane_centre(x: np.ndarray, amp: float, period: float, phase: float) -> np.ndarray:
    return amp * np.sin(2 * np.pi * np.asarray(x) / period + phase)


def _smooth_noise(rng: np.random.Generator, n: int, std: float, sigma_frames: float) -> np.ndarray:
    """(n,) zero-mean noise with standard deviation ~std, low-passed by a Gaussian of sigma_frames."""
    if std == 0.0 or n == 0:
        return np.zeros(n)
    white = rng.standard_normal(n)
    if sigma_frames <= 0.5:
        return std * white
    smooth = ndimage.gaussian_filter1d(white, sigma_frames, mode="reflect")
    gain = math.sqrt(1.0 / (2.0 * math.sqrt(math.pi) * sigma_frames))  # std of unit white noise after the filter
    return std * smooth / gain


def _build_corridor(spec: SceneSpec, seed: int) -> Scene:
    c = spec.corridor
    rd = _rng(seed, "dims")
    length, width, height = c.length_m.sample(rd), c.width_m.sample(rd), c.height_m.sample(rd)
    t = c.wall_thickness_m
    hw = width / 2
    rm = _rng(seed, "materials")
    rt = _rng(seed, "texture")
    lvl = spec.glare_level
    floor_mat = _material("floor", spec.floor, rm, _texture(lvl, "floor", rt))
    wall_mat = _material("walls", spec.walls, rm, _texture(lvl, "walls", rt))
    ceil_mat = _material("ceiling", spec.ceiling, rm, _texture(lvl, "walls", rt))
    params: dict[str, Any] = {"length_m": length, "width_m": width, "height_m": height,
                              "floor": {"specular": floor_mat.specular, "roughness": floor_mat.roughness,
                                        "ir_reflectance": floor_mat.ir_reflectance},
                              "textures": {m.name: {"kind": m.texture.kind, "contrast": m.texture.contrast,
                                                    "tile_m": m.texture.tile_m}
                                           for m in (floor_mat, wall_mat, ceil_mat)}}
    meshes: list[SceneMesh] = []
    x_lo, x_hi, y_lo, y_hi = -t, length + t, -hw - t, hw + t
    floor_corners = np.array([[x_lo, y_lo, 0], [x_hi, y_lo, 0], [x_hi, y_hi, 0], [x_lo, y_hi, 0]])
    meshes.append(SceneMesh("floor", _quad(floor_corners), floor_mat))
    if c.ceiling:
        meshes.append(SceneMesh("ceiling", _quad(np.array([[x_lo, y_lo, height], [x_lo, y_hi, height],
                                                           [x_hi, y_hi, height], [x_hi, y_lo, height]])), ceil_mat))

    # Openings: doors and windows cut the side and end walls.
    ro = _rng(seed, "openings")
    holes: dict[str, list[tuple[float, float, float, float]]] = {"left": [], "right": [], "end": []}
    for o in spec.openings:
        holes[o.side].append((o.x_m.sample(ro), o.width_m.sample(ro), 0.0, o.height_m.sample(ro)))
    windows = []
    for w in spec.windows:
        xc, ww, wh, sill = w.x_m.sample(ro), w.width_m.sample(ro), w.height_m.sample(ro), w.sill_m.sample(ro)
        holes[w.side].append((xc, ww, sill, sill + wh))
        windows.append({"side": w.side, "x_m": xc, "width_m": ww, "sill_m": sill, "top_m": sill + wh})
    params["windows"] = windows
    meshes.append(SceneMesh("wall_left", _wall_with_holes("wall_left", "x", hw, hw + t, -t, length + t, height,
                                                          holes["left"]), wall_mat))
    meshes.append(SceneMesh("wall_right", _wall_with_holes("wall_right", "x", -hw - t, -hw, -t, length + t, height,
                                                           holes["right"]), wall_mat))
    if c.end_walls:
        meshes.append(SceneMesh("wall_start", _box("wall_start", (-t, -hw, 0.0), (0.0, hw, height)), wall_mat))
        meshes.append(SceneMesh("wall_end", _wall_with_holes("wall_end", "y", length, length + t, -hw, hw, height,
                                                             holes["end"]), wall_mat))
    # A small room behind each door, so that a view through it ends on geometry as it would in a building.
    k = 0
    for side in ("left", "right", "end"):
        for centre, width_d, z0, _ in holes[side]:
            if z0 == 0.0:  # doors start at the floor; windows open onto the sky
                meshes.append(SceneMesh(f"room_{k}", _room_behind(side, centre, width_d, hw, t, length, height),
                                        wall_mat))
                k += 1

    # The free lane the robot drives along: a gentle S-curve kept clear of generated clutter.
    cam = spec.camera
    rp = _rng(seed, "path")
    lane_hw = cam.lane_half_width_m
    amp_max = max(0.0, hw - lane_hw - 0.05)
    amp = min(cam.wander_m.sample(rp), amp_max)
    period = float(rp.uniform(0.6, 1.2)) * length
    phase = float(rp.uniform(0.0, 2 * np.pi))
    params["path"] = {"amplitude_m": amp, "period_m": period, "phase_rad": phase}
    placer = _Placer(length, width)
    xs_lane = placer.X[:, 0]
    yc = _lane_centre(xs_lane, amp, period, phase)
    placer.taken |= np.abs(placer.Y - yc[:, None]) < lane_hw + 0.05

    # Glass: explicit partitions, then generated ones beside the lane.
    rg = _rng(seed, "glass")
    glass_params = []
    for i, g in enumerate(spec.glass_partitions):
        sm, gp = _glass(f"glass_{i}", g, rg)
        meshes.append(sm)
        placer.take(sm.mesh, 0.1)
        glass_params.append(gp)
    rgl = spec.random_glass
    n_glass = rgl.count.sample(rg)
    k = len(spec.glass_partitions)
    for _ in range(n_glass):
        for _attempt in range(50):
            glen = min(rgl.length_m.sample(rg), length - 1.0)
            gx = float(rg.uniform(0.5 + glen / 2, length - 0.5 - glen / 2)) if length - 1.0 > glen else length / 2
            side = 1.0 if rg.random() < 0.5 else -1.0
            lane_x = (xs_lane >= gx - glen / 2) & (xs_lane <= gx + glen / 2)
            edge = float(np.max(side * yc[lane_x])) if lane_x.any() else 0.0
            thick = rgl.thickness_m.sample(rg)
            gy = side * (edge + lane_hw + 0.12 + thick / 2)
            g = GlassSpec(x_m=Span(gx, gx), y_m=Span(gy, gy), length_m=Span(glen, glen), height_m=rgl.height_m,
                          thickness_m=Span(thick, thick), ior=rgl.ior)
            sm, gp = _glass(f"glass_{k}", g, rg)
            if placer.fits(sm.mesh, 0.05, 0.1, width):
                meshes.append(sm)
                placer.take(sm.mesh, 0.1)
                glass_params.append(gp)
                k += 1
                break
    params["glass"] = glass_params

    # Obstacles: explicit ones as given, generated ones beside the lane.
    rob = _rng(seed, "obstacles")
    for i, o in enumerate(spec.obstacles):
        name = f"{_KIND_NAMES[o.type]}_{i}"
        mat = _material(name, o.surface, rob, _texture(lvl, "obstacle", rt))
        mesh = _obstacle_mesh(o, name, rob, height)
        meshes.append(SceneMesh(name, mesh, mat))
        placer.take(mesh, 0.05)
    ro_spec = spec.random_obstacles
    n_obs = ro_spec.count.sample(rob)
    placed = 0
    k = len(spec.obstacles)
    for _ in range(n_obs):
        for _attempt in range(60):
            kind = ro_spec.types[int(rob.integers(len(ro_spec.types)))]
            x = float(rob.uniform(0.8, length - 0.8))
            y = float(rob.uniform(-hw + 0.1, hw - 0.1))
            yaw = float(rob.uniform(-np.pi, np.pi))
            name = f"{_KIND_NAMES[kind]}_{k}"
            if kind == "box":
                sx, sy = ro_spec.box_size_m.sample(rob), ro_spec.box_size_m.sample(rob)
                sz = ro_spec.box_height_m.sample(rob)
                mesh = _box(name, (x - sx / 2, y - sy / 2, 0.0), (x + sx / 2, y + sy / 2, sz), yaw)
                colour = tuple(float(v) for v in rob.uniform(0.2, 0.8, 3))
            elif kind == "cylinder":
                mesh = _cylinder(ro_spec.radius_m.sample(rob), height, x, y)
                colour = (0.7, 0.7, 0.68)
            else:
                mesh = _chair(name, x, y, yaw, 0.45, 0.45, 0.45)
                colour = tuple(float(v) for v in rob.uniform(0.1, 0.6, 3))
            if placer.fits(mesh, 0.05, 0.02, width):
                gloss = float(rob.uniform(0.0, 0.6))
                mat = Material(name, "surface", colour, float(np.mean(colour)), gloss, float(rob.uniform(0.1, 0.6)),
                               texture=_texture(lvl, "obstacle", rt))
                meshes.append(SceneMesh(name, mesh, mat))
                placer.take(mesh, 0.05)
                placed += 1
                k += 1
                break
    params["obstacles_placed"] = placed

    lights = _lamps(spec, seed, length, height, meshes, params)
    lights += _sun(spec, seed, params)
    lights += _sky_panels(spec, windows, hw, t, meshes)

    trajectory, stamps = _corridor_trajectory(spec, seed, length, amp, period, phase, params)
    solid = np.concatenate([np.asarray(m.mesh.vertices)[:, :2] for m in meshes if m.obstacle])
    bounds = (tuple(float(v) for v in solid.min(axis=0)), tuple(float(v) for v in solid.max(axis=0)))
    return Scene(spec.name, spec.glare_level, meshes, lights, trajectory, stamps, seed, spec, params, bounds)


def _lamps(spec: SceneSpec, seed: int, length: float, height: float, meshes: list[SceneMesh],
           params: dict[str, Any]) -> list[Light]:
    lamp = spec.lamps
    if lamp is None:
        return []
    rl = _rng(seed, "lamps")
    spacing = lamp.spacing_m.sample(rl)
    intensity = lamp.intensity.sample(rl)
    ratio = lamp.ir_ratio if lamp.ir_ratio is not None else LAMP_IR_RATIO[lamp.kind]
    tint = {"led": (1.0, 1.0, 1.0), "fluorescent": (0.95, 1.0, 1.0), "halogen": (1.0, 0.85, 0.65),
            "incandescent": (1.0, 0.75, 0.5)}[lamp.kind]
    rgb = tuple(intensity * v for v in tint)
    mat = Material("lamp", "emitter", (0.8, 0.8, 0.8), 0.8, 0.0, 1.0, radiance_rgb=rgb, radiance_ir=intensity * ratio)
    sx, sy = lamp.size_m
    z = height - 0.005  # just below the ceiling, facing down
    lights = []
    x = spacing / 2
    i = 0
    while x + sx / 2 < length - 0.1:
        name = f"lamp_{i}"
        x0, x1 = x - sx / 2, x + sx / 2
        corners = np.array([[x0, -sy / 2, z], [x0, sy / 2, z], [x1, sy / 2, z], [x1, -sy / 2, z]])
        meshes.append(SceneMesh(name, _quad(corners), mat))
        lights.append(Light(name, "area", rgb, intensity * ratio, mesh=name))
        x += spacing
        i += 1
    params["lamps"] = {"kind": lamp.kind, "count": i, "spacing_m": spacing, "intensity": intensity, "ir_ratio": ratio}
    return lights


def _sun(spec: SceneSpec, seed: int, params: dict[str, Any]) -> list[Light]:
    lights = []
    if spec.sun is not None:
        rs = _rng(seed, "sun")
        d = np.asarray(spec.sun.direction, float)
        if np.linalg.norm(d) < 1e-6:
            raise SceneError("sun direction must not be zero", key="sun.direction")
        d = d / np.linalg.norm(d)
        e, e_ir = spec.sun.irradiance.sample(rs), spec.sun.ir_irradiance.sample(rs)
        lights.append(Light("sun", "directional", (e, 0.95 * e, 0.9 * e), e_ir, direction=tuple(float(v) for v in d)))
        params["sun"] = {"irradiance": e, "ir_irradiance": e_ir}
    return lights


def _sky_panels(spec: SceneSpec, windows: list[dict[str, Any]], half_width: float, thickness: float,
                meshes: list[SceneMesh]) -> list[Light]:
    """An emitting panel 1 m outside each window, facing in: the bright sky seen through it.

    Panels rather than a uniform environment, so that the emulator stays free to add its own ambient
    environment (Mitsuba allows one per scene). They are not obstacles (outside the building).
    """
    if spec.sun is None or spec.sun.sky_radiance <= 0 or not windows:
        return []
    s = spec.sun.sky_radiance
    rgb = (0.8 * s, 0.9 * s, s)
    mat = Material("sky", "emitter", (0.0, 0.0, 0.0), 0.0, 0.0, 1.0, radiance_rgb=rgb, radiance_ir=s)
    lights = []
    for k, w in enumerate(windows):
        side = 1.0 if w["side"] == "left" else -1.0
        y = side * (half_width + thickness + 1.0)
        x0, x1 = w["x_m"] - w["width_m"] / 2 - 1.0, w["x_m"] + w["width_m"] / 2 + 1.0
        z0, z1 = max(w["sill_m"] - 1.0, 0.0), w["top_m"] + 1.5
        corners = np.array([[x0, y, z0], [x1, y, z0], [x1, y, z1], [x0, y, z1]])
        if side < 0:  # counter-clockwise seen from the corridor (normal toward -side)
            corners = corners[::-1]
        name = f"sky_{k}"
        meshes.append(SceneMesh(name, _quad(corners), mat, obstacle=False))
        lights.append(Light(name, "area", rgb, s, mesh=name))
    return lights


def _corridor_trajectory(spec: SceneSpec, seed: int, length: float, amp: float, period: float, phase: float,
                         params: dict[str, Any]) -> tuple[list[np.ndarray], list[float]]:
    cam = spec.camera
    rc = _rng(seed, "camera")
    h0, pitch0 = cam.mount_height_m.sample(rc), cam.pitch_down_deg.sample(rc)
    params["camera"] = {"mount_height_m": h0, "pitch_down_deg": pitch0}
    step = cam.speed_m_s / cam.fps
    x_stop = length - cam.stop_margin_m
    if cam.frames is not None:
        n = cam.frames
    else:
        if x_stop <= cam.start_x_m:
            raise SceneError(f"the corridor ({length:.2f} m) is too short for start_x_m + stop_margin_m",
                             key="camera.start_x_m")
        n = math.floor((x_stop - cam.start_x_m) / step) + 1
    x = cam.start_x_m + step * np.arange(n)
    if x[-1] > length - 0.3:
        raise SceneError(f"{n} frames at {cam.speed_m_s:g} m/s drive past the end wall", key="camera.frames")
    rj = _rng(seed, "jitter")
    sigma = 0.25 * cam.fps
    y = _lane_centre(x, amp, period, phase) + _smooth_noise(rj, n, cam.jitter_lateral_m, sigma)
    slope = amp * 2 * np.pi / period * np.cos(2 * np.pi * x / period + phase)
    yaw = np.degrees(np.arctan(slope)) + _smooth_noise(rj, n, cam.jitter_yaw_deg, sigma)
    z = h0 + _smooth_noise(rj, n, cam.jitter_height_m, sigma)
    pitch = pitch0 + _smooth_noise(rj, n, cam.jitter_pitch_deg, sigma)
    poses = [robot_camera_pose(float(x[i]), float(y[i]), float(z[i]), float(pitch[i]), float(yaw[i])) for i in range(n)]
    return poses, [k / cam.fps for k in range(n)]


def _build_test_layout(spec: SceneSpec, seed: int) -> Scene:
    """'plane', 'mirror_floor' and 'glass_pane': a matte wall ahead of the camera (and a floor / a pane)."""
    tg = spec.target
    cam = spec.camera
    rm = _rng(seed, "materials")
    wall_mat = _material("wall", spec.walls, rm)
    cx = cam.start_x_m
    rc = _rng(seed, "camera")
    h, pitch = cam.mount_height_m.sample(rc), cam.pitch_down_deg.sample(rc)
    has_floor = spec.layout == "mirror_floor" or tg.floor
    # on a floor, walls and panes stand on it; without one they are centred on the camera's height
    # Both are a little off-centre (_OFF_AXIS_M): a face's triangle diagonal through the principal point would
    # line up with a row of pixel rays, and Mitsuba's (non-watertight) ray-triangle test lets a few of those
    # slip through the shared edge.
    z0 = 0.0 if has_floor else h - tg.wall_height_m / 2 + _OFF_AXIS_M[1]
    pz0 = 0.0 if has_floor else h - tg.pane_height_m / 2 + _OFF_AXIS_M[1]
    wall_x = cx + tg.wall_distance_m
    hw = tg.wall_width_m / 2
    y0 = -hw + _OFF_AXIS_M[0]
    meshes = [SceneMesh("wall", _box("wall", (wall_x, y0, z0), (wall_x + 0.1, y0 + 2 * hw, z0 + tg.wall_height_m)),
                        wall_mat)]
    params: dict[str, Any] = {"wall_distance_m": tg.wall_distance_m, "wall_x_m": wall_x,
                              "camera": {"mount_height_m": h, "pitch_down_deg": pitch}}
    if has_floor:
        floor_mat = _material("floor", spec.floor, rm)
        if spec.layout == "mirror_floor" and floor_mat.class_name != "mirror":
            raise SceneError(f"'mirror_floor' needs a near-mirror floor (specular > 0, roughness <= "
                             f"{MIRROR_ROUGHNESS_MAX}), got specular {floor_mat.specular:g}, roughness "
                             f"{floor_mat.roughness:g}", key="floor.roughness")
        s = tg.floor_size_m / 2
        x0, x1 = cx - s, wall_x
        corners = np.array([[x0, -s, 0], [x1, -s, 0], [x1, s, 0], [x0, s, 0]])
        meshes.append(SceneMesh("floor", _quad(corners), floor_mat))
        params["floor"] = {"specular": floor_mat.specular, "roughness": floor_mat.roughness}
    if spec.layout == "glass_pane":
        back = wall_x - tg.pane_gap_m
        front = back - tg.pane_thickness_m
        if front <= cx + 0.05:
            raise SceneError(f"the pane ({front:.3f} m) would be behind or at the camera ({cx:.3f} m)",
                             key="target.pane_gap_m")
        ph = tg.pane_width_m / 2
        lo, hi = (front, -ph + _OFF_AXIS_M[0], pz0), (back, ph + _OFF_AXIS_M[0], pz0 + tg.pane_height_m)
        meshes.append(SceneMesh("glass_pane", _box("glass_pane", lo, hi),
                                Material("glass_pane", "glass", (1, 1, 1), 1.0, 1.0, 0.0, tg.pane_ior),
                                cube_to_world=_cube_transform(lo, hi)))
        params["pane_front_x_m"] = front
    n = cam.frames or 1
    step = cam.speed_m_s / cam.fps
    xs = cx + step * np.arange(n)
    poses = [robot_camera_pose(float(x), 0.0, h, pitch) for x in xs]
    lights = _sun(spec, seed, params)
    bounds = ((cx - 1.0, -min(hw, 4.0)), (wall_x + 0.2, min(hw, 4.0)))
    return Scene(spec.name, spec.glare_level, meshes, lights, poses, [k / cam.fps for k in range(n)], seed,
                 spec, params, bounds)
