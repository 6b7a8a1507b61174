"""Procedural, seeded surface albedo textures: what a real floor or wall shows under ambient light.

A real D435 matches not only on its projected dots but on the passive texture of the surfaces (floor
tiles, grout, grain, scuffs, paint roughness), which also modulates each dot's brightness and so makes
the dot pattern locally unique. A uniform material shows neither. The textures here are periodic
(``wrap_mode='repeat'``) albedo *modulations* m(u, v) >= 0 with mean ~1, multiplied onto a material's
diffuse albedo; a texel is ``period_m / size`` metres on the surface (UVs are metric, see
``glaresim.render.scene_export.planar_texcoords``).

- 'grain': band-limited fractal noise (power spectrum ~ 1/f^2 between ``grain_m`` and ``blob_m``):
  paint, plaster, concrete, laminate.
- 'tiles': grain plus square tiles of side ``tile_m`` with a per-tile albedo offset and darker grout lines.
- 'wood': planks ``tile_m`` wide running along u, each with its own albedo offset, a grain stretched
  ``WOOD_STRETCH`` times along u and dark joints between the planks: floors, tables, doors.
- 'carpet': a fine, strong fibre noise (2-20 mm) over a weak mottling of ``blob_m``: carpet and cloth.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from glaresim.errors import SceneError

__all__ = ["TEXTURE_KINDS", "TextureSpec", "albedo_modulation"]

TEXTURE_KINDS = ("none", "grain", "tiles", "wood", "carpet")
"""Texture kinds: none (uniform albedo), fractal grain, tiles with grout and grain, wood planks, carpet."""

WOOD_STRETCH = 12.0
"""How much longer the wood grain's features are along the planks (u) than across them (v)."""


@dataclass(frozen=True)
class TextureSpec:
    """A procedural albedo texture (see the module docstring)."""

    kind: str = "none"
    """'none', 'grain', 'tiles', 'wood' or 'carpet'."""
    contrast: float = 0.0
    """Standard deviation of the relative albedo modulation of the grain (0.2 = +-20 % RMS)."""
    seed: int = 0
    """Seed of the noise (same seed, same texture)."""
    tile_m: float = 0.45
    """Side of a square tile ('tiles') or width of a plank ('wood'), metres."""
    tile_contrast: float = 0.08
    """Standard deviation of the per-tile relative albedo offset ('tiles')."""
    grout_m: float = 0.006
    """Width of the grout lines, metres ('tiles')."""
    grout_albedo: float = 0.55
    """Albedo of the grout relative to the tile ('tiles')."""
    grain_m: float = 0.004
    """Smallest feature of the grain, metres (its spectrum is cut off above 1 / grain_m)."""
    blob_m: float = 0.25
    """Largest feature of the grain, metres (the spectrum is flat below 1 / blob_m)."""
    period_m: float = 3.6
    """The texture repeats every period_m metres along u and v ('tiles': rounded to whole tiles)."""
    size: int = 1024
    """Texels along each side of the bitmap."""

    def __post_init__(self) -> None:
        if self.kind not in TEXTURE_KINDS:
            raise SceneError(f"texture kind must be one of {TEXTURE_KINDS}, got {self.kind!r}", key="texture.kind")
        if not 0.0 <= self.contrast <= 1.0 or not 0.0 <= self.tile_contrast <= 1.0:
            raise SceneError("texture contrasts must be in [0, 1]", key="texture.contrast")
        if not 0.0 <= self.grout_albedo <= 1.0:
            raise SceneError(f"texture grout_albedo must be in [0, 1], got {self.grout_albedo}",
                             key="texture.grout_albedo")
        if min(self.tile_m, self.grain_m, self.blob_m, self.period_m) <= 0 or self.size < 16:
            raise SceneError("texture lengths must be positive and size >= 16", key="texture.size")

    @property
    def enabled(self) -> bool:
        """True when the texture modulates the albedo at all."""
        return self.kind != "none" and (self.contrast > 0 or self.kind in ("tiles", "wood"))

    @property
    def effective_period_m(self) -> float:
        """The repeat length actually used: period_m, or a whole number of tiles for 'tiles'."""
        if self.kind in ("tiles", "wood"):
            return max(1, round(self.period_m / self.tile_m)) * self.tile_m
        return self.period_m


def _fractal_noise(rng: np.random.Generator, n: int, texel_m: float, grain_m: float, blob_m: float,
                   stretch_u: float = 1.0) -> np.ndarray:
    """(n, n) periodic noise with unit standard deviation, power ~ 1/f^2 for 1/blob_m < f < 1/grain_m;
    features ``stretch_u`` times longer along u (columns) than along v (rows)."""
    white = rng.standard_normal((n, n))
    f = np.fft.fftfreq(n, d=texel_m)  # cycles per metre
    fr = np.hypot(f[:, None], f[None, :] * stretch_u)
    amp = 1.0 / np.maximum(fr, 1.0 / blob_m)  # amplitude 1/f: power 1/f^2, flat below 1/blob_m
    amp *= np.exp(-0.5 * (fr * grain_m) ** 2)  # smooth cut-off at the grain size
    amp[0, 0] = 0.0
    noise = np.fft.ifft2(np.fft.fft2(white) * amp).real
    std = float(noise.std())
    return noise / std if std > 0 else noise


@lru_cache(maxsize=16)
def albedo_modulation(spec: TextureSpec) -> np.ndarray:
    """(size, size) float32 albedo factor >= 0 of a texture (all ones for 'none').

    Row index is v, column index u; texel (i, j) covers u, v in [j, j+1) x [i, i+1) * period / size metres.
    """
    n = spec.size
    if not spec.enabled:
        return np.ones((n, n), dtype=np.float32)
    rng = np.random.default_rng([spec.seed, 0x7E47])
    period = spec.effective_period_m
    texel = period / n
    if spec.kind == "wood":
        return _frozen(_wood(spec, rng, n, period, texel))
    if spec.kind == "carpet":
        fibre = _fractal_noise(rng, n, texel, 0.002, 0.02)
        mottle = _fractal_noise(rng, n, texel, 0.05, spec.blob_m)
        return _frozen(np.clip(1.0 + spec.contrast * fibre + 0.5 * spec.contrast * mottle, 0.05, None))
    m = 1.0 + spec.contrast * _fractal_noise(rng, n, texel, spec.grain_m, spec.blob_m)
    if spec.kind == "tiles":
        tiles = round(period / spec.tile_m)
        offsets = 1.0 + spec.tile_contrast * rng.standard_normal((tiles, tiles))
        coord = (np.arange(n) + 0.5) * texel  # texel centres, metres
        idx = np.minimum((coord / spec.tile_m).astype(np.int64), tiles - 1)
        m *= offsets[idx[:, None], idx[None, :]]
        # distance to the nearest grout line, metres, along each axis
        d = np.abs(coord / spec.tile_m - np.rint(coord / spec.tile_m)) * spec.tile_m
        grout = (d[:, None] < spec.grout_m / 2) | (d[None, :] < spec.grout_m / 2)
        m = np.where(grout, spec.grout_albedo * (1.0 + 0.5 * (m - 1.0)), m)
    return _frozen(np.clip(m, 0.05, None))


def _frozen(m: np.ndarray) -> np.ndarray:
    out = m.astype(np.float32)
    out.setflags(write=False)  # cached: shared by every caller
    return out


def _wood(spec: TextureSpec, rng: np.random.Generator, n: int, period: float, texel: float) -> np.ndarray:
    """Planks along u (columns): per-plank offset (tile_contrast), stretched grain, dark joints of grout_m."""
    planks = round(period / spec.tile_m)
    m = 1.0 + spec.contrast * _fractal_noise(rng, n, texel, spec.grain_m, spec.blob_m, WOOD_STRETCH)
    offsets = 1.0 + spec.tile_contrast * rng.standard_normal(planks)
    coord = (np.arange(n) + 0.5) * texel
    idx = np.minimum((coord / spec.tile_m).astype(np.int64), planks - 1)
    m = m * offsets[idx][:, None]
    d = np.abs(coord / spec.tile_m - np.rint(coord / spec.tile_m)) * spec.tile_m
    return np.where((d < spec.grout_m / 2)[:, None], spec.grout_albedo * m, m)
