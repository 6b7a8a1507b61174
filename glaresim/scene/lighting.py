"""Lights of the corridor scenes: ceiling lamps, the sun through windows and the sky panels outside them."""

from __future__ import annotations

from typing import Any

import numpy as np

from glaresim.errors import SceneError
from glaresim.scene.geometry import quad_mesh
from glaresim.scene.materials import Material
from glaresim.scene.model import Light, SceneMesh
from glaresim.scene.spec import LAMP_IR_RATIO, SceneSpec
from glaresim.scene.streams import stream_rng

__all__ = ["lamp_lights", "sky_panels", "sun_lights"]


def lamp_lights(spec: SceneSpec, seed: int, length: float, height: float, meshes: list[SceneMesh],
                params: dict[str, Any]) -> list[Light]:
    """Ceiling lamps along the corridor (meshes appended to ``meshes``) as area lights."""
    lamp = spec.lamps
    if lamp is None:
        return []
    rl = stream_rng(seed, "lamps")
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
        meshes.append(SceneMesh(name, quad_mesh(corners), mat))
        lights.append(Light(name, "area", rgb, intensity * ratio, mesh=name))
        x += spacing
        i += 1
    params["lamps"] = {"kind": lamp.kind, "count": i, "spacing_m": spacing, "intensity": intensity, "ir_ratio": ratio}
    return lights


def sun_lights(spec: SceneSpec, seed: int, params: dict[str, Any]) -> list[Light]:
    """The sun of the spec as a directional light (none without one)."""
    lights = []
    if spec.sun is not None:
        rs = stream_rng(seed, "sun")
        d = np.asarray(spec.sun.direction, float)
        if np.linalg.norm(d) < 1e-6:
            raise SceneError("sun direction must not be zero", key="sun.direction")
        d = d / np.linalg.norm(d)
        e, e_ir = spec.sun.irradiance.sample(rs), spec.sun.ir_irradiance.sample(rs)
        lights.append(Light("sun", "directional", (e, 0.95 * e, 0.9 * e), e_ir, direction=tuple(float(v) for v in d)))
        params["sun"] = {"irradiance": e, "ir_irradiance": e_ir}
    return lights


def sky_panels(spec: SceneSpec, windows: list[dict[str, Any]], half_width: float, thickness: float,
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
        meshes.append(SceneMesh(name, quad_mesh(corners), mat, obstacle=False))
        lights.append(Light(name, "area", rgb, s, mesh=name))
    return lights
