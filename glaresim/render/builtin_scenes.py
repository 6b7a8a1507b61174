"""Small scenes of known geometry for the emulator's ground-truth tests and the CLI (``'builtin:<name>'``).

World frame: x forward, y left, z up, floor z = 0. Each scene is Scene-like (``mitsuba_dict(mode)``,
``trajectory``, ``material_classes``), so the emulator treats it as it treats ``glaresim.scene.Scene``.
``to_world`` values are (4, 4) numpy arrays (the emulator converts them for the active Mitsuba variant).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from glaresim.errors import ConfigError, SceneError
from glaresim.frame import MATERIAL_CLASSES, robot_camera_pose

__all__ = [
    "BUILTIN_SCENES",
    "BuiltinScene",
    "builtin_scene",
    "glass_objects_scene",
    "glass_pane_scene",
    "mirror_floor_scene",
    "rectangle_to_world",
    "wall_scene",
]

CAMERA_HEIGHT_M = 0.35
"""Camera height of the robot-mounted scenes (the paper's platform carries the D435 low)."""


def rectangle_to_world(centre_m: tuple[float, float, float], normal: str, half_a_m: float,
                       half_b_m: float) -> np.ndarray:
    """(4, 4) to_world of Mitsuba's rectangle ([-1, 1]^2 in xy, normal +z) placed in the world.

    Args:
        normal: the side the rectangle faces: '-x' (a wall ahead, facing the camera), '+z' (a floor).
        half_a_m, half_b_m: half extents: for '-x' along world z and y; for '+z' along world x and y.
    """
    if normal == "-x":
        # local x -> world z, local y -> world y, local z (normal) -> world -x
        R = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    elif normal == "+z":
        R = np.eye(3)
    else:
        raise ConfigError(f"normal must be '-x' or '+z', got {normal!r}", key="normal")
    T = np.eye(4)
    T[:3, :3] = R @ np.diag([half_a_m, half_b_m, 1.0])
    T[:3, 3] = centre_m
    return T


def _matte(albedo: float) -> dict[str, Any]:
    return {"type": "diffuse", "reflectance": {"type": "rgb", "value": [albedo] * 3}}


@dataclass(frozen=True)
class BuiltinScene:
    """A fixed test scene: its Mitsuba shapes, material classes and one camera pose."""

    name: str
    shapes: dict[str, dict[str, Any]]
    material_classes: dict[str, int]
    trajectory: list[np.ndarray]
    glare_level: str | None = None
    geometry: dict[str, float] = field(default_factory=dict)
    """The numbers a test needs to compute ground truth (distances, heights, in metres)."""

    @property
    def timestamps_s(self) -> list[float]:
        """One timestamp per pose, 1/30 s apart."""
        return [i / 30.0 for i in range(len(self.trajectory))]

    def mitsuba_dict(self, mode: str = "mono") -> dict[str, Any]:
        """Shapes only (the same reflectances in 'mono' and 'rgb'); no sensor, integrator or emitter."""
        if mode not in ("mono", "rgb"):
            raise ConfigError(f"mode must be 'mono' or 'rgb', got {mode!r}", key="mode")
        return {key: dict(value) for key, value in self.shapes.items()}


def wall_scene(distance_m: float = 2.0, albedo: float = 0.7) -> BuiltinScene:
    """A matte wall at ``distance_m`` facing a level camera (fronto-parallel: D* = distance_m everywhere)."""
    half = max(3.0, 3.0 * distance_m)
    shapes = {"wall": {"type": "rectangle", "to_world": rectangle_to_world((distance_m, 0.0, 1.0), "-x", half, half),
                       "bsdf": _matte(albedo)}}
    pose = robot_camera_pose(0.0, 0.0, 1.0, 0.0)
    return BuiltinScene(f"wall_{distance_m:g}m", shapes, {"wall": MATERIAL_CLASSES["matte"]}, [pose], "L0",
                        {"wall_x_m": distance_m, "camera_height_m": 1.0})


def mirror_floor_scene(wall_x_m: float = 2.5, roughness: float = 0.01, pitch_down_deg: float = 10.0,
                       camera_height_m: float = CAMERA_HEIGHT_M) -> BuiltinScene:
    """A near-mirror floor (polished: rough plastic, alpha ``roughness``) before a matte wall ``wall_x_m`` ahead.

    The floor's clear coat mirrors the wall's projector dots (Fresnel-strong at the grazing angles a low
    camera sees the floor at); its dark diffuse base carries the dots that land on the floor itself.
    """
    shapes = {
        "floor": {"type": "rectangle", "to_world": rectangle_to_world((wall_x_m / 2, 0.0, 0.0), "+z", wall_x_m / 2,
                                                                        4.0),
                  "bsdf": {"type": "roughplastic", "alpha": roughness, "distribution": "ggx",
                           "diffuse_reflectance": {"type": "rgb", "value": [0.02] * 3},
                           "nonlinear": False, "int_ior": 1.5}},
        "wall": {"type": "rectangle", "to_world": rectangle_to_world((wall_x_m, 0.0, 2.0), "-x", 2.0, 4.0),
                 "bsdf": _matte(0.7)},
    }
    classes = {"floor": MATERIAL_CLASSES["mirror"] if roughness <= 0.05 else MATERIAL_CLASSES["glossy"],
               "wall": MATERIAL_CLASSES["matte"]}
    pose = robot_camera_pose(0.0, 0.0, camera_height_m, pitch_down_deg)
    return BuiltinScene("mirror_floor", shapes, classes, [pose], "L2",
                        {"wall_x_m": wall_x_m, "camera_height_m": camera_height_m, "floor_z_m": 0.0})


def glass_pane_scene(pane_x_m: float = 1.0, wall_x_m: float = 1.5, half_size_m: float = 0.35) -> BuiltinScene:
    """A thin glass pane (``thindielectric``) ``pane_x_m`` ahead of a level camera, a matte wall behind it."""
    height = 1.0
    shapes = {
        "pane": {"type": "rectangle", "to_world": rectangle_to_world((pane_x_m, 0.0, height), "-x", half_size_m,
                                                                       half_size_m),
                 "bsdf": {"type": "thindielectric", "int_ior": 1.5046, "ext_ior": 1.000277}},
        "wall": {"type": "rectangle", "to_world": rectangle_to_world((wall_x_m, 0.0, height), "-x", 3.0, 3.0),
                 "bsdf": _matte(0.7)},
    }
    classes = {"pane": MATERIAL_CLASSES["glass"], "wall": MATERIAL_CLASSES["matte"]}
    pose = robot_camera_pose(0.0, 0.0, height, 0.0)
    return BuiltinScene("glass_pane", shapes, classes, [pose], "L2",
                        {"pane_x_m": pane_x_m, "wall_x_m": wall_x_m, "camera_height_m": height})


def glass_objects_scene(camera_height_m: float = 0.45, pitch_down_deg: float = 40.0) -> BuiltinScene:
    """Solid glass objects on a table (ClearGrasp-like): three refracting spheres (``dielectric``, n 1.5,
    radius 5-7 cm) and a short glass cylinder-like stack, 0.5-0.7 m ahead of a camera ``camera_height_m``
    above the table top (z = 0) pitched ``pitch_down_deg`` down; a matte wall 1.2 m ahead.

    Curved, solid glass refracts the dots and the room behind it and reflects a little of both: unlike a
    thin pane, what is seen through it lies nowhere near the straight line of sight.
    """
    glass = {"type": "dielectric", "int_ior": 1.5, "ext_ior": 1.000277}
    shapes: dict[str, dict[str, Any]] = {
        "table": {"type": "rectangle", "to_world": rectangle_to_world((0.8, 0.0, 0.0), "+z", 1.0, 1.0),
                  "bsdf": _matte(0.5)},
        "wall": {"type": "rectangle", "to_world": rectangle_to_world((1.2, 0.0, 0.5), "-x", 1.0, 1.5),
                 "bsdf": _matte(0.7)},
    }
    objects = ((0.55, -0.12, 0.06), (0.62, 0.05, 0.07), (0.50, 0.16, 0.05), (0.70, -0.02, 0.045))
    for k, (x, y, r) in enumerate(objects):
        shapes[f"glass_{k}"] = {"type": "sphere", "center": [x, y, r], "radius": r, "bsdf": dict(glass)}
    classes = {name: MATERIAL_CLASSES["glass"] for name in shapes if name.startswith("glass_")}
    classes.update({"table": MATERIAL_CLASSES["matte"], "wall": MATERIAL_CLASSES["matte"]})
    pose = robot_camera_pose(0.0, 0.0, camera_height_m, pitch_down_deg)
    return BuiltinScene("glass_objects", shapes, classes, [pose], "L2",
                        {"camera_height_m": camera_height_m, "pitch_down_deg": pitch_down_deg})


BUILTIN_SCENES: dict[str, Callable[[], BuiltinScene]] = {
    "glass_objects": glass_objects_scene,
    "glass_pane": glass_pane_scene,
    "mirror_floor": mirror_floor_scene,
    "wall": wall_scene,
    "wall_1m": lambda: wall_scene(1.0),
}
"""Built-in scenes by name (``glaresim emulate builtin:<name>``)."""


def builtin_scene(name: str) -> BuiltinScene:
    """The built-in scene called ``name`` (SceneError listing the known names otherwise)."""
    factory = BUILTIN_SCENES.get(name)
    if factory is None:
        raise SceneError(f"unknown built-in scene {name!r}; known: {', '.join(sorted(BUILTIN_SCENES))}",
                         key=name)
    return factory()

