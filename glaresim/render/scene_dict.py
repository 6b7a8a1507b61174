"""Mitsuba scene dicts for the emulator: clean a user's dict, add the D435's cameras and projector.

A scene dict holds shapes and emitters in the world frame (x forward, y left, z up, floor z = 0); its keys
are the shape ids. ``to_world`` values may be (4, 4) numpy arrays or Mitsuba transforms. The emulator
drops any sensor or integrator it finds and adds its own.

Thin glass: Mitsuba's path tracers cannot connect a point light (the projector) through a specular
surface, so a wall behind a ``thindielectric`` pane would get no dots although the real pane passes ~92 %
of the 850 nm light. We therefore render a ``thindielectric`` as a ``mask`` (null BSDF with the pane's
reflectance as opacity) over a perfect mirror, which the ``volpath`` integrator's shadow rays cross with
transmission 1 - R: the same straight-through transmission and mirror reflection, with the Fresnel
reflectance at normal incidence R = 2 R0 / (1 + R0), R0 = ((n1 - n2) / (n1 + n2))^2, at every angle.
Solid glass (``dielectric``, ``roughdielectric``: cups, bottles, vases, spheres) keeps its refraction by
default (``solid_glass='refract'``), and so casts a projector shadow and reads as holes: the deterministic
projector and lamp passes cannot connect the projector through a refracting surface. With
``solid_glass='thin'`` (``EmulatorConfig.ir_solid_glass``; the emulator asks for it in the IR scene only, the
colour camera keeps the refraction) it is rendered like thin glass, a ``mask`` over a mirror, so the IR views
see the scene straight behind it, as a real D435 often does (valid depth, but of what is behind the glass).
The opacity of such a mask is the single-interface reflectance R0 at normal incidence, not the slab's
2 R0 / (1 + R0): every face of a solid body's mesh is one air-glass interface (a ray through a sphere crosses
two, through a thin-walled cup four), whereas a ``thindielectric`` face stands for a whole slab. Two R0 masks
in a row pass (1 - R0)^2 = 0.920 at n = 1.5, within 0.2 % of a slab's (1 - R0) / (1 + R0) = 0.921; the slab's
value per face would count each interface twice (0.848). ``roughdielectric`` loses its roughness.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from glaresim.errors import ConfigError
from glaresim.frame import MATERIAL_CLASSES

__all__ = [
    "INTEGRATOR_TYPES",
    "MATERIAL_CLASSES",
    "SENSOR_TYPES",
    "SHAPE_TYPES",
    "SOLID_GLASS_MODES",
    "clean_scene_dict",
    "material_class_of_bsdf",
    "material_classes_from_dict",
    "mitsuba_to_world",
    "solid_glass_mask_mesh",
    "solid_glass_reflectance",
    "thin_glass_reflectance",
]


SENSOR_TYPES = frozenset({"perspective", "thinlens", "orthographic", "radiancemeter", "irradiancemeter", "batch"})
"""Plugin types the emulator drops from a user's dict (it brings its own cameras)."""
INTEGRATOR_TYPES = frozenset({
    "path", "volpath", "volpathmis", "direct", "aov", "prb", "prb_basic", "prbvolpath", "depth", "moment",
    "stokes", "ptracer", "direct_projective", "prb_projective", "path_projective",
})
"""Integrator plugin types the emulator drops (it brings its own)."""
SHAPE_TYPES = frozenset({
    "obj", "ply", "serialized", "rectangle", "cube", "sphere", "cylinder", "disk", "mesh", "shapegroup",
    "instance", "bsplinecurve", "linearcurve", "sdfgrid", "ellipsoids", "ellipsoidsmesh",
})
"""Plugin types that are shapes (their keys are the shape ids)."""
SOLID_GLASS_MODES = ("refract", "thin")
"""How ``clean_scene_dict`` renders solid glass (``dielectric``, ``roughdielectric``): 'refract' as it is,
'thin' as a shadow-transmissive mask of one interface's reflectance (module docstring)."""

_MIRROR_ROUGHNESS = 0.05  # near-mirror: roughness <= 0.05 (docs/contracts.md, DESIGN glare levels)
_GLASS = frozenset({"dielectric", "thindielectric", "roughdielectric"})
_WRAPPERS = frozenset({"twosided", "bumpmap", "normalmap", "polarizer", "retarder", "circular"})
_BSDF_TYPES = _GLASS | _WRAPPERS | frozenset({
    "ref", "mask", "diffuse", "roughdiffuse", "conductor", "roughconductor", "plastic", "roughplastic",
    "principled", "principledthin", "blendbsdf", "null", "hair", "measured", "pplastic",
})


def mitsuba_to_world(T_world_from_camera: np.ndarray) -> np.ndarray:
    """(4, 4) ``to_world`` of a Mitsuba camera/projector at an optical-frame pose (Mitsuba's +x is left)."""
    return np.asarray(T_world_from_camera, dtype=np.float64) @ np.diag([-1.0, -1.0, 1.0, 1.0])


def thin_glass_reflectance(int_ior: float = 1.5046, ext_ior: float = 1.000277) -> float:
    """Reflectance of a thin slab at normal incidence with its inter-reflections, 2 R0 / (1 + R0)."""
    r0 = ((int_ior - ext_ior) / (int_ior + ext_ior)) ** 2
    return 2.0 * r0 / (1.0 + r0)


def solid_glass_reflectance(int_ior: float = 1.5046, ext_ior: float = 1.000277) -> float:
    """Reflectance of one air-glass interface at normal incidence, R0 = ((n1 - n2) / (n1 + n2))^2: the opacity
    of each face of solid glass under ``solid_glass='thin'`` (module docstring)."""
    return ((int_ior - ext_ior) / (int_ior + ext_ior)) ** 2


def _ior(value: Any, default: float) -> float:
    # a named index ('bk7', 'water') falls back to the default (Mitsuba's 'bk7' and 'air')
    return float(value) if isinstance(value, (int, float)) else default


def _mask(reflectance: float) -> dict[str, Any]:
    """Null BSDF with ``reflectance`` as opacity over a perfect mirror (Mitsuba's default ``conductor``)."""
    r = float(reflectance)
    return {"type": "mask", "opacity": {"type": "rgb", "value": [r, r, r]}, "bsdf": {"type": "conductor"}}


_SOLID_GLASS_CLASSES = frozenset({"SmoothDielectric", "RoughDielectric"})
"""Mitsuba class names of loaded ``dielectric`` and ``roughdielectric`` BSDFs (a mesh made in memory, as
``glaresim.render.scene_export`` makes a generated scene's vessels, holds its BSDF loaded)."""


def solid_glass_mask_mesh(mesh: Any, mi: Any) -> Any | None:
    """A copy of a loaded ``mi.Mesh`` of solid glass with its BSDF swapped for the thin-glass mask; None when the
    mesh is not solid glass. The mesh itself is left as it is: a scene's cached dict shares it with every
    emulator of that scene, 'refract' ones too."""
    bsdf = mesh.bsdf()
    if bsdf is None or bsdf.class_name() not in _SOLID_GLASS_CLASSES or mesh.emitter() is not None:
        return None
    eta = float(np.ravel(np.array(mi.traverse(bsdf)["eta"]))[0])  # int_ior / ext_ior
    props = mi.Properties()
    props["bsdf"] = mi.load_dict(_mask(solid_glass_reflectance(eta, 1.0)))
    normals, texcoords = mesh.has_vertex_normals(), mesh.has_vertex_texcoords()
    copy = mi.Mesh(mesh.id(), mesh.vertex_count(), mesh.face_count(), props=props, has_vertex_normals=normals,
                   has_vertex_texcoords=texcoords)
    params = mi.traverse(copy)
    params["vertex_positions"] = type(mesh.vertex_positions_buffer())(mesh.vertex_positions_buffer())
    params["faces"] = type(mesh.faces_buffer())(mesh.faces_buffer())
    if normals:
        params["vertex_normals"] = type(mesh.vertex_normals_buffer())(mesh.vertex_normals_buffer())
    if texcoords:
        params["vertex_texcoords"] = type(mesh.vertex_texcoords_buffer())(mesh.vertex_texcoords_buffer())
    params.update()
    copy.set_id(mesh.id())  # '' until a scene holds it: loading sets the dict key as the id
    return copy


def _convert(value: Any, mi: Any, stats: dict[str, int], solid_glass: str) -> Any:
    if solid_glass == "thin" and isinstance(value, mi.Mesh):
        copy = solid_glass_mask_mesh(value, mi)
        if copy is not None:
            stats["thin_glass"] += 1
            return copy
        return value
    if isinstance(value, Mapping):
        kind = value.get("type")
        if kind == "thindielectric":
            stats["thin_glass"] += 1
            return _mask(thin_glass_reflectance(_ior(value.get("int_ior"), 1.5046),
                                                _ior(value.get("ext_ior"), 1.000277)))
        if solid_glass == "thin" and kind in ("dielectric", "roughdielectric"):
            stats["thin_glass"] += 1
            return _mask(solid_glass_reflectance(_ior(value.get("int_ior"), 1.5046),
                                                 _ior(value.get("ext_ior"), 1.000277)))
        out = {}
        for key, item in value.items():
            if key == "to_world":
                out[key] = _transform(item, mi)
            else:
                out[key] = _convert(item, mi, stats, solid_glass)
        return out
    if isinstance(value, list):
        return [_convert(v, mi, stats, solid_glass) for v in value]
    return value


def _transform(value: Any, mi: Any) -> Any:
    if isinstance(value, np.ndarray):
        return mi.ScalarTransform4f(np.asarray(value, dtype=np.float64))
    matrix = getattr(value, "matrix", None)
    if matrix is not None:
        return mi.ScalarTransform4f(np.array(matrix, dtype=np.float64).reshape(4, 4))
    return value


def clean_scene_dict(scene_dict: Mapping[str, Any], mi: Any,
                     solid_glass: str = "refract") -> tuple[dict[str, Any], bool]:
    """A copy of ``scene_dict`` without sensors and integrators, with transforms for the active variant.

    ``thindielectric`` BSDFs become shadow-transmissive masks (module docstring); so do ``dielectric`` and
    ``roughdielectric`` ones where ``solid_glass`` is 'thin' ('refract', the default, keeps them;
    ``SOLID_GLASS_MODES``; anything else: ConfigError, key 'ir_solid_glass').

    Returns:
        (dict with "type": "scene", whether glass was converted: then render with ``volpath``).
    """
    if solid_glass not in SOLID_GLASS_MODES:
        msg = f"solid glass mode must be one of {SOLID_GLASS_MODES}, got {solid_glass!r}"
        raise ConfigError(msg, key="ir_solid_glass")
    stats = {"thin_glass": 0}
    out: dict[str, Any] = {"type": "scene"}
    for key, value in scene_dict.items():
        if key == "type" or key == "integrator":
            continue
        if isinstance(value, Mapping) and (value.get("type") in SENSOR_TYPES or value.get("type") in INTEGRATOR_TYPES):
            continue
        out[key] = _convert(value, mi, stats, solid_glass)
    return out, stats["thin_glass"] > 0


def _roughness(bsdf: Mapping[str, Any], key: str = "alpha") -> float:
    value = bsdf.get(key, bsdf.get("alpha_u", 0.1))
    return float(value) if isinstance(value, (int, float)) else 0.1


def material_class_of_bsdf(bsdf: Mapping[str, Any] | None, refs: Mapping[str, Any] | None = None) -> int:
    """Material class id of a BSDF dict: 1 matte, 2 glossy, 3 mirror (roughness <= 0.05), 4 glass.

    Args:
        bsdf: the BSDF dict (None: Mitsuba's default diffuse).
        refs: top-level dict entries, to follow ``{"type": "ref", "id": ...}``.
    """
    if bsdf is None:
        return MATERIAL_CLASSES["matte"]
    kind = bsdf.get("type")
    if kind == "ref" and refs is not None and isinstance(refs.get(bsdf.get("id")), Mapping):
        return material_class_of_bsdf(refs[bsdf["id"]], refs)
    if kind in _WRAPPERS:
        inner = bsdf.get("bsdf") or next((v for v in bsdf.values() if isinstance(v, Mapping)), None)
        return material_class_of_bsdf(inner, refs)
    if kind == "mask":
        inner = bsdf.get("bsdf")
        return material_class_of_bsdf(inner, refs) if isinstance(inner, Mapping) else MATERIAL_CLASSES["matte"]
    if kind in _GLASS:
        return MATERIAL_CLASSES["glass"]
    if kind in ("conductor", "plastic"):
        return MATERIAL_CLASSES["mirror"]
    if kind in ("roughconductor", "roughplastic"):
        return MATERIAL_CLASSES["mirror"] if _roughness(bsdf) <= _MIRROR_ROUGHNESS else MATERIAL_CLASSES["glossy"]
    if kind == "principled":
        rough = bsdf.get("roughness", 0.5)
        rough = float(rough) if isinstance(rough, (int, float)) else 0.5
        if rough <= _MIRROR_ROUGHNESS:
            return MATERIAL_CLASSES["mirror"]
        return MATERIAL_CLASSES["glossy"]
    if kind in ("diffuse", "roughdiffuse"):
        return MATERIAL_CLASSES["matte"]
    return MATERIAL_CLASSES["glossy"]


def material_classes_from_dict(scene_dict: Mapping[str, Any]) -> dict[str, int]:
    """{shape id: material class id} for the top-level shapes of a Mitsuba scene dict.

    A shape with an ``area`` emitter is class 5 (emitter); otherwise its BSDF decides.
    """
    out: dict[str, int] = {}
    for key, value in scene_dict.items():
        if not isinstance(value, Mapping) or value.get("type") not in SHAPE_TYPES:
            continue
        emitter = value.get("emitter")
        if isinstance(emitter, Mapping) and emitter.get("type") == "area":
            out[key] = MATERIAL_CLASSES["emitter"]
            continue
        bsdf = value.get("bsdf")
        if not isinstance(bsdf, Mapping):  # a BSDF may sit under any key name
            bsdf = next((v for v in value.values() if isinstance(v, Mapping) and v.get("type") in _BSDF_TYPES), None)
        out[key] = material_class_of_bsdf(bsdf, scene_dict)
    return out
