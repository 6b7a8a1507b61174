"""Surface materials of built scenes: the ``Material`` record, the near-mirror threshold and the draws of a
spec's surface ranges and of the corridor textures (``TEXTURE_DEFAULTS``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from glaresim.frame import MATERIAL_CLASSES
from glaresim.scene.spec import SurfaceSpec
from glaresim.scene.texture import TextureSpec

__all__ = ["MIRROR_ROUGHNESS_MAX", "TEXTURE_DEFAULTS", "Material", "corridor_texture", "surface_material"]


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
