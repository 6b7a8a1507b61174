"""Users' own buildings: a mesh file (OBJ/PLY/GLB/... through trimesh) with a material map, or a Mitsuba XML.

Both give a :class:`UserScene`, which the emulator renders like a generated Scene (it has
``mitsuba_dict(mode)``) and whose ``meshes`` feed the exact ground truth (``glaresim.scene.ground_truth``).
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
from glaresim.scene.generator import MIRROR_ROUGHNESS_MAX, Light, Material, SceneMesh

__all__ = ["MATERIAL_PRESETS", "UserScene", "load_user_mesh", "load_user_xml", "material_from"]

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

_BSDF_CLASSES = {
    "SmoothDiffuse": "matte", "RoughDiffuse": "matte", "Diffuse": "matte",
    "SmoothDielectric": "glass", "RoughDielectric": "glass", "ThinDielectric": "glass",
    "SmoothConductor": "mirror", "SmoothPlastic": "mirror",
}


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
    """The Mitsuba XML rendered as is (None for mesh files: rendered from ``meshes``)."""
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

    def mitsuba_dict(self, mode: str = "mono", glass: str = "thin") -> dict:
        """Mitsuba dict (``'type': 'scene'`` included) of the shapes and emitters; cached per mode.

        For an XML scene these are the file's own shapes and emitters (its sensors and integrator are
        dropped); in 'mono' mode Mitsuba turns the file's RGB values into luminance, which stands in for
        the 850 nm values. ``glass`` applies to mesh files only (an XML keeps its own BSDFs).
        """
        if self.xml_path is None:
            from glaresim.scene.mitsuba_export import scene_to_mitsuba

            return scene_to_mitsuba(self, mode, glass)
        from glaresim.render.backend import setup_mitsuba

        mi = setup_mitsuba(mode).mi
        key = (mode, mi.variant())
        if key not in self._mitsuba_cache:
            loaded = _load_xml(mi, self.xml_path)
            d: dict[str, Any] = {"type": "scene"}
            for s in loaded.shapes():
                d[s.id()] = s
            for k, e in enumerate(e for e in loaded.emitters() if not _is_area(e)):
                d[e.id() or f"emitter_{k}"] = e
            self._mitsuba_cache[key] = d
        return dict(self._mitsuba_cache[key])


def _is_area(emitter: Any) -> bool:
    return str(emitter).split("[")[0].strip() == "AreaLight"


def _load_xml(mi: Any, path: Path) -> Any:
    try:
        return mi.load_file(str(path))
    except Exception as err:  # Mitsuba raises RuntimeError with its own parser message
        raise SceneError(f"Mitsuba cannot load the scene: {str(err).strip().splitlines()[-1]}", path=path) from err


def _poses(poses: Sequence[np.ndarray] | None, fps: float) -> tuple[list[np.ndarray], list[float]]:
    out = [check_pose(T) for T in (poses or [])]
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
    traj, stamps = _poses(poses, fps)
    return UserScene(name or path.stem, meshes, lights, traj, stamps)


def load_user_xml(path: str | Path, poses: Sequence[np.ndarray] | None = None, fps: float = 30.0,
                  name: str | None = None) -> UserScene:
    """Load a Mitsuba 3 XML scene as a UserScene (rendered as is; geometry read back for ground truth).

    Material classes come from each shape's BSDF (diffuse -> matte, dielectrics -> glass, smooth conductor
    or plastic -> mirror, rough ones by their alpha against MIRROR_ROUGHNESS_MAX, emitters -> emitter).
    Spheres are tessellated for the ground truth; other analytic shapes use their bounding box (listed in
    ``approximated``).
    """
    path = Path(path)
    if not path.is_file():
        raise SceneError("Mitsuba XML file not found", path=path)
    from glaresim.render.backend import setup_mitsuba

    mi = setup_mitsuba("mono").mi
    loaded = _load_xml(mi, path)
    meshes: list[SceneMesh] = []
    classes: dict[str, int] = {}
    approximated: list[str] = []
    from glaresim.scene.generator import MATERIAL_CLASSES

    for k, s in enumerate(loaded.shapes()):
        sid = s.id() or f"shape_{k}"
        if s.is_mesh():
            v = np.array(s.vertex_positions_buffer(), dtype=np.float64).reshape(-1, 3)
            f = np.array(s.faces_buffer(), dtype=np.int64).reshape(-1, 3)
            mesh = trimesh.Trimesh(v, f, process=False)
        else:
            kind = str(s).split("[")[0].strip()
            params = mi.traverse(s)
            if kind == "Sphere" and "to_world" in params:
                T = np.array(params["to_world"].matrix, dtype=np.float64).reshape(4, 4)
                mesh = trimesh.creation.icosphere(subdivisions=3)
                mesh.apply_transform(T)
            else:
                bb = s.bbox()
                lo, hi = np.array(bb.min, dtype=np.float64), np.array(bb.max, dtype=np.float64)
                hi = np.maximum(hi, lo + 1e-4)
                mesh = trimesh.creation.box(bounds=np.stack([lo, hi]))
                approximated.append(sid)
            mesh = trimesh.Trimesh(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64),
                                   process=False)
        cls = _xml_class(mi, s)
        classes[sid] = MATERIAL_CLASSES[cls]
        meshes.append(SceneMesh(sid, mesh, material_from(sid, cls, path)))
    lights = [Light(m.name, "area", (0.0, 0.0, 0.0), 0.0, mesh=m.name) for m in meshes if classes[m.name] == 5]
    traj, stamps = _poses(poses, fps)
    return UserScene(name or path.stem, meshes, lights, traj, stamps, xml_path=path, class_overrides=classes,
                     approximated=approximated)


def _xml_class(mi: Any, shape: Any) -> str:
    if shape.emitter() is not None:
        return "emitter"
    bsdf = shape.bsdf()
    if bsdf is None:
        return "matte"
    kind = str(bsdf).split("[")[0].strip()
    if kind in _BSDF_CLASSES:
        return _BSDF_CLASSES[kind]
    params = mi.traverse(bsdf)
    alpha_keys = [k for k in params.keys() if k.split(".")[-1] in ("alpha", "roughness", "alpha_u")]
    if alpha_keys:
        alpha = float(np.min(np.array(params[alpha_keys[0]])))
        return "mirror" if alpha <= MIRROR_ROUGHNESS_MAX else "glossy"
    return "glossy" if "Conductor" in kind or "Plastic" in kind or "Principled" in kind else "matte"
