"""Lights of the corridor scenes: ceiling lamps, the sun through windows and the sky panels outside them."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from glaresim.errors import SceneError
from glaresim.scene.geometry import quad_mesh
from glaresim.scene.materials import Material
from glaresim.scene.model import Light, SceneMesh
from glaresim.scene.spec import LAMP_IR_RATIO, SceneSpec
from glaresim.scene.streams import stream_rng

__all__ = ["LAMP_TINTS", "SKY_TINT", "blackbody_tint", "lamp_lights", "lamp_row", "sky_panel", "sky_panels",
           "sun_lights"]


LAMP_TINTS = {"led": (1.0, 1.0, 1.0), "fluorescent": (0.95, 1.0, 1.0), "halogen": (1.0, 0.85, 0.65),
              "incandescent": (1.0, 0.75, 0.5)}
"""Visible colour of each lamp kind (max channel 1) when the spec gives no colour temperature."""

_TINT_WAVELENGTHS_M = (610e-9, 550e-9, 465e-9)
"""Where the linear R, G, B primaries of blackbody_tint sample the spectrum (their dominant wavelengths)."""


def blackbody_tint(temperature_k: float) -> tuple[float, float, float]:
    """Linear RGB of a black body at ``temperature_k`` relative to one at 6500 K (white), max channel 1.

    Planck's law B(lambda, T) ~ lambda^-5 / (exp(hc / (lambda k T)) - 1) sampled at one wavelength per
    primary (``_TINT_WAVELENGTHS_M``): 6500 K gives (1, 1, 1), 2700 K about (1, 0.66, 0.35), 10000 K a blue
    white. A coarse stand-in for integrating the spectrum against the sRGB colour matching functions.
    """
    c2 = 1.438777e-2  # h c / k, metre kelvin

    def planck(lam: float, t: float) -> float:
        return lam**-5 / math.expm1(c2 / (lam * t))

    rel = [planck(lam, temperature_k) / planck(lam, 6500.0) for lam in _TINT_WAVELENGTHS_M]
    top = max(rel)
    return (rel[0] / top, rel[1] / top, rel[2] / top)


def lamp_lights(spec: SceneSpec, seed: int, length: float, height: float, meshes: list[SceneMesh],
                params: dict[str, Any]) -> list[Light]:
    """Ceiling lamps along the corridor (meshes appended to ``meshes``) as area lights."""
    return lamp_row(spec, seed, 0.0, length, 0.0, height, meshes, params)


def lamp_row(spec: SceneSpec, seed: int, x0: float, x1: float, y: float, height: float, meshes: list[SceneMesh],
             params: dict[str, Any]) -> list[Light]:
    """Ceiling panels in a row along x over [x0, x1] at lateral position ``y``, just below ``height``.

    The kind, colour temperature and count are drawn (after spacing and intensity, from the 'lamps'
    stream) only where the spec asks for them, so a spec without them keeps its draws.
    """
    lamp = spec.lamps
    if lamp is None:
        return []
    rl = stream_rng(seed, "lamps")
    spacing = lamp.spacing_m.sample(rl)
    intensity = lamp.intensity.sample(rl)
    kind = lamp.kinds[int(rl.integers(len(lamp.kinds)))] if lamp.kinds else lamp.kind
    ratio = lamp.ir_ratio if lamp.ir_ratio is not None else LAMP_IR_RATIO[kind]
    extra: dict[str, Any] = {}
    if lamp.color_temperature_k is not None:
        extra["color_temperature_k"] = lamp.color_temperature_k.sample(rl)
        tint = blackbody_tint(extra["color_temperature_k"])
    else:
        tint = LAMP_TINTS[kind]
    sx, sy = lamp.size_m
    if lamp.count is not None:
        n = max(1, min(lamp.count.sample(rl), math.floor((x1 - x0 - 0.2) / sx)))
        spacing = (x1 - x0) / n
    rgb = tuple(intensity * v for v in tint)
    mat = Material("lamp", "emitter", (0.8, 0.8, 0.8), 0.8, 0.0, 1.0, radiance_rgb=rgb, radiance_ir=intensity * ratio)
    z = height - 0.005  # just below the ceiling, facing down
    lights = []
    x = x0 + spacing / 2
    i = 0
    while x + sx / 2 < x1 - 0.1:
        name = f"lamp_{i}"
        xa, xb = x - sx / 2, x + sx / 2
        corners = np.array([[xa, y - sy / 2, z], [xa, y + sy / 2, z], [xb, y + sy / 2, z], [xb, y - sy / 2, z]])
        meshes.append(SceneMesh(name, quad_mesh(corners), mat))
        lights.append(Light(name, "area", rgb, intensity * ratio, mesh=name))
        x += spacing
        i += 1
    params["lamps"] = {"kind": kind, "count": i, "spacing_m": spacing, "intensity": intensity, "ir_ratio": ratio,
                       **extra}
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
    lights = []
    for k, w in enumerate(windows):
        side = 1.0 if w["side"] == "left" else -1.0
        y = side * (half_width + thickness + 1.0)
        x0, x1 = w["x_m"] - w["width_m"] / 2 - 1.0, w["x_m"] + w["width_m"] / 2 + 1.0
        z0, z1 = max(w["sill_m"] - 1.0, 0.0), w["top_m"] + 1.5
        corners = np.array([[x0, y, z0], [x1, y, z0], [x1, y, z1], [x0, y, z1]])
        if side < 0:  # counter-clockwise seen from the corridor (normal toward -side)
            corners = corners[::-1]
        lights.append(sky_panel(f"sky_{k}", "sky", corners, s, s, meshes))
    return lights


SKY_TINT = (0.8, 0.9, 1.0)
"""Visible colour of an overcast sky's panel per unit radiance (a blue-white)."""


def sky_panel(name: str, material: str, corners: np.ndarray, radiance: float, radiance_ir: float,
              meshes: list[SceneMesh]) -> Light:
    """One diffusely emitting quad of sky light (appended to ``meshes``, not an obstacle) over ``corners`` (4, 3)
    counter-clockwise seen from where it shines: visible radiance ``radiance`` x ``SKY_TINT``, 850 nm
    ``radiance_ir``; its material named ``material``."""
    rgb = tuple(radiance * c for c in SKY_TINT)
    mat = Material(material, "emitter", (0.0, 0.0, 0.0), 0.0, 0.0, 1.0, radiance_rgb=rgb, radiance_ir=radiance_ir)
    meshes.append(SceneMesh(name, quad_mesh(corners), mat, obstacle=False))
    return Light(name, "area", rgb, radiance_ir, mesh=name)
