"""Users' own buildings: a mesh file (OBJ/PLY/GLB/... through trimesh) with a material map, or a Mitsuba XML.

Both give a :class:`UserScene`, which the emulator renders like a generated Scene (through
``glaresim.render.mitsuba_dict``) and whose ``meshes`` feed the exact ground truth
(``glaresim.scene.ground_truth``). Reading a Mitsuba XML needs Mitsuba, so ``load_user_xml`` lives in
``glaresim.render.user_xml``.
Coordinates must end up in glaresim's world frame (x forward, y left, z up, floor at z = 0, metres): pass
``up_axis='y'`` for Y-up files (glTF/GLB always are) and ``scale`` for files in other units.

Material map for meshes: ``{pattern: material}`` where ``pattern`` is an fnmatch pattern matched against
the node name, the geometry name and the file's material name, first match wins, and ``material`` is a
class name ('matte', 'glossy', 'mirror', 'glass', 'emitter') or a mapping of :class:`Material` fields
(``{"specular": 1.0, "roughness": 0.02, "base_color": [0.3, 0.3, 0.3]}``).
"""

from __future__ import annotations

import fnmatch
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from glaresim.errors import SceneError
from glaresim.frame import check_pose
from glaresim.scene.materials import Material
from glaresim.scene.model import Light, SceneMesh

__all__ = ["MATERIAL_PRESETS", "UserScene", "load_user_mesh", "material_from", "trajectory_from"]

MATERIAL_PRESETS: dict[str, dict[str, Any]] = {
    "matte": {"kind": "surface", "base_color": (0.6, 0.6, 0.6), "ir_reflectance": 0.6, "specular": 0.0},
    "glossy": {"kind": "surface", "base_color": (0.4, 0.4, 0.4), "ir_reflectance": 0.4, "specular": 0.6,
               "roughness": 0.15},
    "mirror": {"kind": "surface", "base_color": (0.2, 0.2, 0.2), "ir_reflectance": 0.2, "specular": 1.0,
               "roughness": 0.01},
    "glass": {"kind": "glass", "base_color": (1.0, 1.0, 1.0), "ir_reflectance": 1.0, "specular": 1.0,
              "roughness": 0.0, "ior": 1.5},
    "emitter": {"kind": "emitter", "base_color": (0.8, 0.8, 0.8), "ir_reflectance": 0.8,
                "radiance_rgb": (5.0, 5.0, 5.0), "radiance_ir": 5.0},
}
"""What a bare class name in a material map stands for."""

def material_from(name: str, value: str | Mapping[str, Any], path: Path | None = None) -> Material:
    """A Material from a class name or a mapping of Material fields (see the module docstring)."""
    allowed = {f.name for f in fields(Material)} - {"name"}
    if isinstance(value, str):
        if value not in MATERIAL_PRESETS:
            raise SceneError(f"unknown material class {value!r} (one of {', '.join(MATERIAL_PRESETS)})", path=path,
                             key=name)
        return Material(name, **MATERIAL_PRESETS[value])
    if not isinstance(value, Mapping):
        raise SceneError(f"a material must be a class name or a mapping, got {value!r}", path=path, key=name)
    unknown = sorted(set(value) - allowed)
    if unknown:
        raise SceneError(f"unknown material key {unknown[0]!r}; allowed: {', '.join(sorted(allowed))}", path=path,
                         key=name)
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in value.items()}
    return Material(name, **kw)


@dataclass(eq=False)
class UserScene:
    """A user's scene: meshes for ground truth, Mitsuba objects for rendering, an optional trajectory."""

    name: str
    meshes: list[SceneMesh]
    lights: list[Light] = field(default_factory=list)
    trajectory: list[np.ndarray] = field(default_factory=list)
    timestamps_s: list[float] = field(default_factory=list)
    glare_level: str | None = None
    xml_path: Path | None = None
    """The Mitsuba XML rendered as is (None for mesh files: rendered from ``meshes``); see
    ``glaresim.render.user_xml``."""
    class_overrides: dict[str, int] = field(default_factory=dict)
    """Material classes read from the XML's BSDFs, by shape id."""
    approximated: list[str] = field(default_factory=list)
    """Shape ids whose ground-truth geometry is their bounding box (analytic shapes other than spheres)."""
    bounds_xy_m: tuple[tuple[float, float], tuple[float, float]] | None = None
    _mitsuba_cache: dict[Any, dict] = field(default_factory=dict, repr=False)

    @property
    def material_classes(self) -> dict[str, int]:
        """{shape id: material-class id}."""
        out = {m.name: m.material.class_id for m in self.meshes}
        out.update(self.class_overrides)
        return out


def trajectory_from(poses: Sequence[np.ndarray] | None, fps: float) -> tuple[list[np.ndarray], list[float]]:
    """Checked (4, 4) poses and their timestamps k / fps (s) for a user scene; SceneError (key 'poses', frame
    = the pose's index) for one that is not a rigid transform."""
    out = []
    for k, T in enumerate(poses or []):
        try:
            out.append(check_pose(np.asarray(T, dtype=np.float64)))
        except ValueError as err:
            raise SceneError(str(err), key="poses", frame=k) from err
    return out, [k / fps for k in range(len(out))]


def _to_world(up_axis: str, scale: float, path: Path) -> np.ndarray:
    if up_axis == "z":
        R = np.eye(4)
    elif up_axis == "y":  # Y-up (x right, y up, -z forward) -> z up: rotate +90 deg about x
        R = trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0])
    else:
        raise SceneError(f"up_axis must be 'z' or 'y', got {up_axis!r}", path=path, key="up_axis")
    if not scale > 0:
        raise SceneError(f"scale must be positive, got {scale!r}", path=path, key="scale")
    S = np.diag([scale, scale, scale, 1.0])
    return R @ S


def load_user_mesh(path: str | Path, materials: Mapping[str, str | Mapping[str, Any]] | None = None,
                   default_material: str | Mapping[str, Any] = "matte", up_axis: str = "z", scale: float = 1.0,
                   poses: Sequence[np.ndarray] | None = None, fps: float = 30.0, name: str | None = None) -> UserScene:
    """Load a mesh file (anything trimesh reads: OBJ, PLY, GLB, STL, OFF...) as a UserScene.

    Args:
        materials: {fnmatch pattern: material} (see the module docstring); unmatched parts get
            ``default_material``.
        up_axis: 'z' (the file is already z-up) or 'y' (Y-up, e.g. glTF).
        scale: metres per file unit.
        poses: optional (4, 4) T_world_from_camera trajectory.
    Raises:
        SceneError: unreadable file, empty geometry, a bad material entry.
    """
    path = Path(path)
    if not path.is_file():
        raise SceneError("mesh file not found", path=path)
    try:
        # OBJ: one part per `o` object (trimesh merges them by material otherwise)
        kwargs = {"split_objects": True, "group_material": False} if path.suffix.lower() == ".obj" else {}
        loaded = trimesh.load(str(path), force="scene", process=False, **kwargs)
    except Exception as err:  # trimesh raises many kinds (ValueError, KeyError, struct.error...)
        raise SceneError(f"trimesh cannot read the mesh ({type(err).__name__}: {err})", path=path) from err
    to_world = _to_world(up_axis, scale, path)
    materials = dict(materials or {})
    meshes: list[SceneMesh] = []
    used: set[str] = set()
    for node in sorted(loaded.graph.nodes_geometry):
        transform, geom_name = loaded.graph[node]
        geom = loaded.geometry[geom_name]
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue
        mat_name = getattr(getattr(geom.visual, "material", None), "name", None) or ""
        shape_id = node if node not in used else f"{node}_{len(used)}"
        used.add(shape_id)
        choice: str | Mapping[str, Any] = default_material
        for pattern, value in materials.items():
            if any(fnmatch.fnmatchcase(s, pattern) for s in (node, geom_name, mat_name) if s):
                choice = value
                break
        vertices = trimesh.transform_points(np.asarray(geom.vertices, np.float64), to_world @ transform)
        mesh = trimesh.Trimesh(vertices, np.asarray(geom.faces, np.int64), process=False)
        meshes.append(SceneMesh(shape_id, mesh, material_from(shape_id, choice, path)))
    if not meshes:
        raise SceneError("the file holds no triangle geometry", path=path)
    lights = [Light(m.name, "area", m.material.radiance_rgb, m.material.radiance_ir, mesh=m.name)
              for m in meshes if m.material.kind == "emitter"]
    traj, stamps = trajectory_from(poses, fps)
    return UserScene(name or path.stem, meshes, lights, traj, stamps)
