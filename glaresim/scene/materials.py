"""Surface materials of built scenes: the ``Material`` record, the near-mirror threshold and the draws of a
spec's surface ranges and of the corridor textures (``TEXTURE_DEFAULTS``)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from glaresim.frame import MATERIAL_CLASSES
from glaresim.scene.spec import SurfaceSpec
from glaresim.scene.texture import TextureSpec

__all__ = ["MIRROR_ROUGHNESS_MAX", "TEXTURE_CHOICES", "TEXTURE_DEFAULTS", "Material", "corridor_texture",
           "randomised_surface", "surface_material"]


MIRROR_ROUGHNESS_MAX = 0.05
"""A specular surface with roughness (GGX alpha) at or below this counts as a near-mirror."""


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


TEXTURE_CHOICES: dict[str, dict[str, tuple[float, float] | float]] = {
    "none": {},
    "grain": {"contrast": (0.15, 0.3)},
    "tiles": {"contrast": (0.15, 0.35), "tile_m": (0.3, 0.6)},
    "wood": {"contrast": (0.12, 0.25), "tile_m": (0.09, 0.2), "tile_contrast": 0.12, "grout_m": 0.003,
             "grout_albedo": 0.55, "grain_m": 0.003, "blob_m": 0.3, "period_m": 2.4},
    "carpet": {"contrast": (0.15, 0.35), "blob_m": 0.4, "period_m": 2.4},
}
"""What a surface that draws its texture kind (``SurfaceSpec.textures``) gets of each: [lo, hi] ranges drawn
per seed, or fixed values; ``SurfaceSpec.texture_contrast`` / ``tile_m`` replace the ranges."""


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
    solid: bool = False
    """Glass only: a refracting solid (Mitsuba ``dielectric``) even where the renderer exports glass as thin
    panes (``glass='thin'``, the default): curved, closed vessels (cups, bottles, vases), as opposed to flat
    slabs."""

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


def surface_material(name: str, s: SurfaceSpec, rng: np.random.Generator,
                     texture: TextureSpec = TextureSpec()) -> Material:
    """A surface Material with specular, roughness and IR reflectance drawn from the spec's ranges."""
    spec_w = s.specular.sample(rng)
    rough = s.roughness.sample(rng)
    ir = s.ir_reflectance.sample(rng) if s.ir_reflectance is not None else float(np.mean(s.base_color))
    return Material(name, "surface", tuple(s.base_color), ir, spec_w, rough, texture=texture)


def corridor_texture(level: str | None, role: str, rng: np.random.Generator) -> TextureSpec:
    """The texture of a corridor surface (TEXTURE_DEFAULTS; uniform for an unknown level)."""
    table = TEXTURE_DEFAULTS.get(level or "", {}).get(role)
    if table is None:
        return TextureSpec()
    kw: dict[str, Any] = {"seed": int(rng.integers(2**31))}
    for key, value in table.items():
        kw[key] = float(rng.uniform(*value)) if isinstance(value, tuple) else value
    return TextureSpec(**kw)


def randomised_surface(material: Material, s: SurfaceSpec, rng: np.random.Generator) -> Material:
    """``material`` (made by :func:`surface_material` from ``s``) with the colour and texture drawn from the
    spec's palette (``colors``, ``color_jitter``) and texture kinds (``textures``); unchanged, and ``rng``
    untouched, when the spec asks for neither.

    The IR reflectance follows the drawn colour's mean unless the spec gives ``ir_reflectance``.
    """
    if not s.colors and not s.textures and s.color_jitter == 0.0:
        return material
    colour = np.asarray(s.colors[int(rng.integers(len(s.colors)))] if s.colors else s.base_color, float)
    if s.color_jitter > 0.0:
        colour = colour * rng.uniform(1.0 - s.color_jitter, 1.0 + s.color_jitter, 3)
    rgb = tuple(float(v) for v in np.clip(colour, 0.0, 1.0))
    texture = material.texture
    if s.textures:
        kind = s.textures[int(rng.integers(len(s.textures)))]
        kw: dict[str, Any] = {"kind": kind, "seed": int(rng.integers(2**31))}
        for key, value in TEXTURE_CHOICES[kind].items():
            kw[key] = float(rng.uniform(*value)) if isinstance(value, tuple) else value
        if s.texture_contrast is not None and kind != "none":
            kw["contrast"] = s.texture_contrast.sample(rng)
        if s.tile_m is not None and kind in ("tiles", "wood"):
            kw["tile_m"] = s.tile_m.sample(rng)
        texture = TextureSpec(**kw)
    ir = material.ir_reflectance if s.ir_reflectance is not None else float(np.mean(rgb))
    return dataclasses.replace(material, base_color=rgb, ir_reflectance=ir, texture=texture)
