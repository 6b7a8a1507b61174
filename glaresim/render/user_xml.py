"""A user's Mitsuba 3 XML scene as a ``UserScene``: rendered as is, its geometry read back for ground truth.

Reading the file needs Mitsuba, which is why this is rendering and not part of ``glaresim.scene``
(geometry only): the UserScene it returns carries ``xml_path``, and :func:`xml_mitsuba_dict` gives the
file's own shapes and emitters.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from glaresim.errors import SceneError
from glaresim.frame import MATERIAL_CLASSES
from glaresim.render.backend import setup_mitsuba
from glaresim.scene.materials import MIRROR_ROUGHNESS_MAX
from glaresim.scene.model import Light, SceneMesh
from glaresim.scene.user import UserScene, material_from, trajectory_from

__all__ = ["load_user_xml", "xml_mitsuba_dict"]

_BSDF_CLASSES = {
    "SmoothDiffuse": "matte", "RoughDiffuse": "matte", "Diffuse": "matte",
    "SmoothDielectric": "glass", "RoughDielectric": "glass", "ThinDielectric": "glass",
    "SmoothConductor": "mirror", "SmoothPlastic": "mirror",
}


def xml_mitsuba_dict(scene: UserScene, mode: str) -> dict:
    """Mitsuba dict (``'type': 'scene'`` included) of an XML scene's own shapes and emitters, cached per mode.

    Its sensors and integrator are dropped; in 'mono' mode Mitsuba turns the file's RGB values into
    luminance, which stands in for the 850 nm values.
    """
    mi = setup_mitsuba(mode).mi
    key = (mode, mi.variant())
    if key not in scene._mitsuba_cache:
        loaded = _load_xml(mi, scene.xml_path)
        d: dict[str, Any] = {"type": "scene"}
        for s in loaded.shapes():
            d[s.id()] = s
        for k, e in enumerate(e for e in loaded.emitters() if not _is_area(e)):
            d[e.id() or f"emitter_{k}"] = e
        scene._mitsuba_cache[key] = d
    return dict(scene._mitsuba_cache[key])


def _is_area(emitter: Any) -> bool:
    return str(emitter).split("[")[0].strip() == "AreaLight"


def _load_xml(mi: Any, path: Path) -> Any:
    try:
        return mi.load_file(str(path))
    except Exception as err:  # Mitsuba raises RuntimeError with its own parser message
        raise SceneError(f"Mitsuba cannot load the scene: {str(err).strip().splitlines()[-1]}", path=path) from err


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
    mi = setup_mitsuba("mono").mi
    loaded = _load_xml(mi, path)
    meshes: list[SceneMesh] = []
    classes: dict[str, int] = {}
    approximated: list[str] = []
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
    traj, stamps = trajectory_from(poses, fps)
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
