"""What the emulator renders: ``SceneSource`` (Mitsuba dicts per mode, shape classes, poses, provenance) and
``resolve_scene``, which turns whatever ``emulate`` accepts into one."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from glaresim.errors import SceneError
from glaresim.render.ir_sensor import IRSensorConfig
from glaresim.render.scene_dict import material_classes_from_dict

__all__ = ["SceneSource", "resolve_scene"]


@dataclass(frozen=True)
class SceneSource:
    """A scene as the emulator sees it: Mitsuba dicts per mode, shape classes, default poses, provenance."""

    name: str
    ir_dict: Mapping[str, Any]
    """Shapes and emitters for the IR views ('mono' mode: 850 nm reflectances)."""
    rgb_dict: Mapping[str, Any]
    """Shapes and emitters for the RGB camera ('rgb' mode)."""
    material_classes: Mapping[str, int]
    """{shape id: material class id} (glaresim.scene.MATERIAL_CLASSES)."""
    trajectory: Sequence[np.ndarray] = ()
    """(4, 4) T_world_from_camera poses of the left-IR optical frame; the first is the default pose."""
    timestamps_s: Sequence[float] = ()
    glare_level: str | None = None


def resolve_scene(scene: Any, seed: int = 0, visible_response: float | None = None) -> SceneSource:
    """Turn what ``emulate`` accepts into a ``SceneSource``.

    Accepts a Mitsuba scene dict (world frame), a Scene or UserScene (``glaresim.render.mitsuba_dict``), an
    object with its own ``mitsuba_dict(mode)``, a built-in test scene name ``'builtin:<name>'``
    (``glaresim.render.builtin_scenes``), or a shipped scene name / spec file path
    (``glaresim.scene.load_spec`` + ``build``). ``visible_response``: the IR imagers' visible response
    relative to 850 nm, applied to a generated scene's lights in the IR dict (see ``mitsuba_dict``; None:
    ``IRSensorConfig``'s default, what ``Emulator`` uses unless configured otherwise).
    """
    if visible_response is None:
        visible_response = IRSensorConfig().visible_response
    if isinstance(scene, SceneSource):
        return scene
    if isinstance(scene, Mapping):
        d = dict(scene)
        return SceneSource("mitsuba_dict", d, d, material_classes_from_dict(d))
    if hasattr(scene, "mitsuba_dict") or hasattr(scene, "meshes"):
        from glaresim.render.scene_export import mitsuba_dict

        ir = mitsuba_dict(scene, "mono", visible_response=visible_response)
        rgb = mitsuba_dict(scene, "rgb")
        classes = dict(material_classes_from_dict(ir))
        classes.update(dict(getattr(scene, "material_classes", {}) or {}))
        return SceneSource(
            str(getattr(scene, "name", type(scene).__name__)), ir, rgb, classes,
            [np.asarray(T, dtype=np.float64) for T in (getattr(scene, "trajectory", None) or ())],
            [float(t) for t in (getattr(scene, "timestamps_s", None) or ())],
            getattr(scene, "glare_level", None),
        )
    if isinstance(scene, (str, Path)):
        text = str(scene)
        if text.startswith("builtin:"):
            from glaresim.render.builtin_scenes import builtin_scene

            return resolve_scene(builtin_scene(text[len("builtin:"):]), seed, visible_response)
        try:
            from glaresim.scene import build, load_spec
        except ImportError as err:
            msg = (f"cannot load scene {text!r}: the scene package (glaresim.scene) is not available ({err}); "
                   "use a Mitsuba dict or a built-in test scene 'builtin:<name>'")
            raise SceneError(msg, path=text) from err
        return resolve_scene(build(load_spec(scene), seed), seed, visible_response)
    msg = f"scene must be a Mitsuba dict, a Scene, a scene name or a spec path, got {type(scene).__name__}"
    raise SceneError(msg)
