"""A Scene as a Mitsuba 3 scene dict: in-memory meshes, BSDFs and emitters, cached per (scene, mode).

``mitsuba_dict(scene, mode, glass)`` is the entry point (a generated ``Scene``, a ``UserScene`` from a mesh
file or a Mitsuba XML, or any object with its own ``mitsuba_dict(mode)`` such as the built-in test scenes).
The scene package holds geometry only; turning it into Mitsuba objects is rendering, so it lives here.

Meshes become ``mi.Mesh`` objects whose vertex and face buffers are written in one go through
``mi.traverse`` (no per-triangle Python, no temporary files); glass slabs that are exact boxes become
``cube`` dicts (same geometry) so that the emulator can rewrite their thin-glass BSDF. Materials map to Mitsuba plugins:

- a surface with specular 0 -> ``diffuse``; with a coat -> ``roughplastic`` (GGX, ``alpha`` = roughness,
  ``specular_reflectance`` = specular weight) or the smooth ``plastic`` when roughness < 1e-3;
- glass -> ``thindielectric`` on each face of the slab (default, ``glass='thin'``), with an effective index
  chosen so that the two faces together pass what one pane of the material's ior passes at normal
  incidence (see :func:`effective_sheet_ior`): the emulator renders thin glass so that the projector's
  dots cross it, as they do on a real pane; ``glass='solid'`` gives a refracting ``dielectric`` instead
  (exact optics, but a path tracer's shadow rays cannot cross it, so no dots reach what is behind it);
- an emitter -> ``area`` light on a diffuse panel;
- a directional light -> ``directional``; an environment -> ``constant``.

'mono' mode uses the 850 nm values (``ir_reflectance``, ``radiance_ir``, ``ir``), 'rgb' the visible ones.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from glaresim.errors import ConfigError, RenderError
from glaresim.scene.texture import albedo_modulation

if TYPE_CHECKING:
    from glaresim.scene.generator import Light, Material, Scene

__all__ = ["GLASS_MODES", "LUMINANCE_RGB", "bsdf_dict", "effective_sheet_ior", "emitter_dict", "imager_radiance",
           "mitsuba_dict", "mitsuba_mesh", "planar_texcoords", "scene_to_mitsuba"]

GLASS_MODES = ("thin", "solid")
"""How glass slabs are exported (see the module docstring)."""


def effective_sheet_ior(ior: float) -> float:
    """Index n_s such that two thin sheets of n_s in series transmit what one pane of ``ior`` transmits.

    A pane's reflectance with its inter-reflections is R = 2 R0 / (1 + R0), R0 = ((n - 1) / (n + 1))^2;
    two sheets transmit T_s^2 (inter-reflections between them neglected), so T_s = sqrt(1 - R).
    """
    r0 = ((ior - 1.0) / (ior + 1.0)) ** 2
    t_sheet = np.sqrt(1.0 - 2.0 * r0 / (1.0 + r0))
    r_sheet = 1.0 - t_sheet
    r0_sheet = r_sheet / (2.0 - r_sheet)
    q = np.sqrt(r0_sheet)
    return float((1.0 + q) / (1.0 - q))


LUMINANCE_RGB = (0.2126, 0.7152, 0.0722)
"""Rec. 709 luminance weights of linear RGB (the visible band's brightness of an emitter)."""


def _spectrum(mode: str, rgb: tuple[float, float, float], ir: float) -> dict:
    if mode == "mono":
        return {"type": "uniform", "value": float(ir)}
    return {"type": "rgb", "value": [float(v) for v in rgb]}


def imager_radiance(rgb: tuple[float, float, float], ir: float, visible_response: float) -> float:
    """What an all-pass IR imager sees of a light: ``ir`` + ``visible_response`` x luminance(``rgb``).

    The D435's stereo imagers have no IR-pass filter (Intel, librealsense issue 1999: "the IR imagers are
    all pass"): they see the visible band as well as 850 nm, weighted by their quantum efficiency relative
    to 850 nm (``IRSensorConfig.visible_response``). One band is rendered: surfaces keep their 850 nm
    reflectance for the visible part too (painted walls and floors differ little between the two).
    """
    lum = sum(w * float(v) for w, v in zip(LUMINANCE_RGB, rgb, strict=True))
    return float(ir) + float(visible_response) * lum


def _light_spectrum(mode: str, rgb: tuple[float, float, float], ir: float, visible_response: float) -> dict:
    if mode == "mono":
        return {"type": "uniform", "value": imager_radiance(rgb, ir, visible_response)}
    return _spectrum(mode, rgb, ir)


def _albedo(mode: str, material: Material, mi: Any) -> dict:
    """The diffuse albedo: uniform, or a repeating bitmap of albedo x texture modulation (metric UVs)."""
    if mi is None or not material.texture.enabled:
        return _spectrum(mode, material.base_color, material.ir_reflectance)
    m = albedo_modulation(material.texture)
    if mode == "mono":
        data = np.clip(m * np.float32(material.ir_reflectance), 0.0, 1.0)[..., None]
    else:
        data = np.clip(m[..., None] * np.asarray(material.base_color, np.float32), 0.0, 1.0)
    return {"type": "bitmap", "bitmap": mi.Bitmap(np.ascontiguousarray(data, dtype=np.float32)), "raw": True,
            "wrap_mode": "repeat", "filter_type": "bilinear"}


def planar_texcoords(vertices_m: np.ndarray, faces: np.ndarray, period_m: float) -> tuple[np.ndarray, np.ndarray,
                                                                                             np.ndarray]:
    """Unshared vertices, faces and metric UVs: each face projected on the world plane it faces most.

    A face whose normal is mostly along z takes (u, v) = (x, y) / period, along x (y, z), along y (x, z),
    so one texel is the same number of millimetres on every surface (box mapping).

    Returns:
        ((3F, 3) vertices, (F, 3) faces = arange, (3F, 2) float32 UVs).
    """
    v = np.asarray(vertices_m, dtype=np.float64)[np.asarray(faces, dtype=np.int64)]  # (F, 3, 3)
    n = np.abs(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]))
    axis = np.argmax(n, axis=1)  # 0: faces x, 1: faces y, 2: faces z
    uv_axes = np.array([[1, 2], [0, 2], [0, 1]])[axis]  # (F, 2)
    uv = np.take_along_axis(v, np.repeat(uv_axes[:, None, :], 3, axis=1), axis=2) / period_m  # (F, 3, 2)
    nf = len(v)
    return v.reshape(-1, 3), np.arange(3 * nf).reshape(nf, 3), uv.reshape(-1, 2).astype(np.float32)


def bsdf_dict(material: Material, mode: str, glass: str = "thin", mi: Any = None) -> dict:
    """The Mitsuba BSDF dict of a material in 'mono' (850 nm) or 'rgb' mode.

    With ``mi`` (the mitsuba module, variant set), a textured material's diffuse albedo is a bitmap (the
    mesh then needs metric UVs, :func:`planar_texcoords`); without it, the uniform mean albedo.
    """
    if material.kind == "glass":
        if glass == "thin" and not getattr(material, "solid", False):  # solid: curved vessels always refract
            return {"type": "thindielectric", "int_ior": effective_sheet_ior(material.ior), "ext_ior": 1.0}
        return {"type": "dielectric", "int_ior": float(material.ior), "ext_ior": 1.0}
    diffuse = _albedo(mode, material, mi) if material.kind != "emitter" else _spectrum(
        mode, material.base_color, material.ir_reflectance)
    if material.kind == "emitter" or material.specular <= 0.0:
        return {"type": "diffuse", "reflectance": diffuse}
    spec = {"type": "uniform", "value": float(material.specular)}
    if material.roughness < 1e-3:
        return {"type": "plastic", "diffuse_reflectance": diffuse, "specular_reflectance": spec,
                "int_ior": float(material.ior)}
    return {"type": "roughplastic", "distribution": "ggx", "alpha": float(material.roughness),
            "diffuse_reflectance": diffuse, "specular_reflectance": spec, "int_ior": float(material.ior)}


def emitter_dict(light: Light, mode: str, visible_response: float = 0.0) -> dict:
    """The Mitsuba emitter dict of a directional or environment light ('mono': see :func:`imager_radiance`)."""
    value = _light_spectrum(mode, light.rgb, light.ir, visible_response)
    if light.kind == "directional":
        return {"type": "directional", "direction": list(light.direction), "irradiance": value}
    if light.kind == "environment":
        return {"type": "constant", "radiance": value}
    msg = f"light {light.name!r} of kind {light.kind!r} is not a standalone emitter"
    raise RenderError(msg, key=light.name)


def mitsuba_mesh(mi: Any, name: str, vertices_m: np.ndarray, faces: np.ndarray, bsdf: Any = None,
                 emitter: Any = None, texcoords: np.ndarray | None = None) -> Any:
    """An in-memory ``mi.Mesh`` from (V, 3) float vertices and (F, 3) int faces (flat shading).

    Args:
        mi: the mitsuba module with a variant set.
        bsdf, emitter: loaded Mitsuba objects (or dicts) attached to the mesh.
        texcoords: optional (V, 2) UVs per vertex.
    """
    v = np.ascontiguousarray(vertices_m, dtype=np.float32)
    f = np.ascontiguousarray(faces, dtype=np.uint32)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        msg = f"mesh {name!r}: vertices must be (V, 3) and faces (F, 3), got {v.shape} and {f.shape}"
        raise RenderError(msg, key=name)
    if len(f) and (f.max() >= len(v)):
        msg = f"mesh {name!r}: a face refers to vertex {int(f.max())} of {len(v)}"
        raise RenderError(msg, key=name)
    props = mi.Properties()
    if bsdf is not None:
        props["bsdf"] = mi.load_dict(bsdf) if isinstance(bsdf, dict) else bsdf
    if emitter is not None:
        props["emitter"] = mi.load_dict(emitter) if isinstance(emitter, dict) else emitter
    uv = None if texcoords is None else np.ascontiguousarray(texcoords, dtype=np.float32)
    if uv is not None and uv.shape != (len(v), 2):
        msg = f"mesh {name!r}: texcoords must be ({len(v)}, 2), got {uv.shape}"
        raise RenderError(msg, key=name)
    mesh = mi.Mesh(name, len(v), len(f), props=props, has_vertex_normals=False, has_vertex_texcoords=uv is not None)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(v.ravel())
    if uv is not None:
        params["vertex_texcoords"] = mi.Float(uv.ravel())
    params["faces"] = mi.UInt32(f.ravel())
    params.update()
    return mesh


def scene_to_mitsuba(scene: Scene, mode: str, glass: str = "thin", visible_response: float = 0.0) -> dict:
    """Cached Mitsuba dict of a Scene's meshes and lights (see :func:`mitsuba_dict`); a fresh top-level dict."""
    if mode not in ("mono", "rgb"):
        msg = f"mode must be 'mono' or 'rgb', got {mode!r}"
        raise ConfigError(msg, key="mode")
    if glass not in GLASS_MODES:
        msg = f"glass must be one of {GLASS_MODES}, got {glass!r}"
        raise ConfigError(msg, key="glass")
    from glaresim.render.backend import setup_mitsuba

    mi = setup_mitsuba(mode).mi
    key = (mode, mi.variant(), glass, float(visible_response) if mode == "mono" else 0.0)
    cached = scene._mitsuba_cache.get(key)
    if cached is None:
        cached = {"type": "scene"}
        for m in scene.meshes:
            mat = m.material
            emitter = None
            if mat.kind == "emitter":
                emitter = {"type": "area",
                           "radiance": _light_spectrum(mode, mat.radiance_rgb, mat.radiance_ir, visible_response)}
            cube = getattr(m, "cube_to_world", None)
            if mat.kind == "glass" and cube is not None:
                # a plain dict, so that the emulator can swap thin glass for its shadow-transmissive form
                cached[m.name] = {"type": "cube", "to_world": mi.ScalarTransform4f(np.asarray(cube, np.float64)),
                                  "bsdf": bsdf_dict(mat, mode, glass)}
                continue
            bsdf = bsdf_dict(mat, mode, glass, mi)
            if mat.kind == "surface" and mat.texture.enabled:
                verts, faces, uv = planar_texcoords(m.mesh.vertices, m.mesh.faces, mat.texture.effective_period_m)
                cached[m.name] = mitsuba_mesh(mi, m.name, verts, faces, bsdf, emitter, uv)
            else:
                cached[m.name] = mitsuba_mesh(mi, m.name, m.mesh.vertices, m.mesh.faces, bsdf, emitter)
        for light in scene.lights:
            if light.kind != "area":
                cached[light.name] = emitter_dict(light, mode, visible_response)
        scene._mitsuba_cache[key] = cached
    return dict(cached)


def mitsuba_dict(scene: Any, mode: str = "mono", glass: str = "thin", visible_response: float = 0.0) -> dict:
    """Mitsuba scene dict of the shapes and emitters (``'type': 'scene'`` included), world frame.

    No sensor and no integrator: the emulator adds those. Keys are shape ids (= mesh names); 'mono' gives
    850 nm reflectances and radiances, 'rgb' visible ones; ``glass`` 'thin' or 'solid' (see the module
    docstring). Built once per (mode, variant, glass) and cached on the scene; each call returns a new
    top-level dict sharing the cached Mitsuba objects, so a caller may add a sensor freely.

    A ``UserScene`` read from a Mitsuba XML gives the file's own shapes and emitters (its sensors and
    integrator are dropped; in 'mono' mode Mitsuba turns the file's RGB values into luminance, which stands
    in for the 850 nm values; ``glass`` does not apply). An object with its own ``mitsuba_dict(mode)``
    method (``glaresim.render.builtin_scenes``) is asked for it.

    ``visible_response``: the IR imagers' response to visible light relative to 850 nm; in 'mono' mode a
    generated Scene's lights then emit :func:`imager_radiance` (0: 850 nm only; the emulator passes
    ``IRSensorConfig.visible_response``).
    """
    own = getattr(scene, "mitsuba_dict", None)
    if callable(own):
        return own(mode)
    if getattr(scene, "xml_path", None) is not None:
        from glaresim.render.user_xml import xml_mitsuba_dict

        return xml_mitsuba_dict(scene, mode)
    return scene_to_mitsuba(scene, mode, glass, visible_response)
