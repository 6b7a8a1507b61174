"""What the corridor generator puts in and on its side walls beyond the spec's own openings: generated doors,
glass doors and glass walls (``random_openings``), the panes that glaze openings, and posters and closed
doors (``decor``). World frame as in ``glaresim.scene.layout``: the left wall's inner face is y = +hw, the
right one's y = -hw, the end wall's x = length."""

from __future__ import annotations

from typing import Any

import numpy as np

from glaresim.scene.geometry import box_mesh, glass_slab
from glaresim.scene.materials import TEXTURE_CHOICES, Material
from glaresim.scene.model import SceneMesh
from glaresim.scene.spec import DecorSpec, GlassSpec, RandomOpeningsSpec, Span
from glaresim.scene.texture import TextureSpec

__all__ = ["GLASS_PANE_M", "HOLE_GAP_M", "decor_meshes", "opening_panes", "random_openings"]

GLASS_PANE_M = 0.01
"""Thickness of the pane that glazes a glass door or a glass wall."""

HOLE_GAP_M = 2.3
"""Least wall between two generated openings on one side: the rooms behind doors (1 m wider than the door
on each side) then do not overlap."""

Hole = tuple[float, float, float, float]
"""(centre along the wall, width, bottom z, top z), as ``glaresim.scene.geometry.wall_with_holes`` takes."""


def _free(holes: list[Hole], a: float, b: float, gap: float) -> bool:
    return all(b + gap <= c - w / 2 or a - gap >= c + w / 2 for c, w, _, _ in holes)


def random_openings(spec: RandomOpeningsSpec, rng: np.random.Generator, length: float, height: float,
                    holes: dict[str, list[Hole]]) -> list[dict[str, Any]]:
    """Draw the generated openings (appended to ``holes['left' | 'right']``).

    Each is a door (``glass_door_prob``: glazed) or, with ``glass_wall_prob``, a glass wall: an opening
    from the floor to the ceiling. An opening that finds no room after 30 tries is left out.

    Returns:
        One dict per opening: side, x_m, width_m, top_m, glass, kind ('door', 'glass_door', 'glass_wall').
    """
    out = []
    for _ in range(spec.count.sample(rng)):
        wall = rng.random() < spec.glass_wall_prob
        width = spec.glass_wall_width_m.sample(rng) if wall else spec.width_m.sample(rng)
        top = height if wall else min(spec.height_m.sample(rng), height)
        glass = wall or rng.random() < spec.glass_door_prob
        for _attempt in range(30):
            side = "left" if rng.random() < 0.5 else "right"
            lo, hi = 1.0 + width / 2, length - 1.0 - width / 2
            if hi <= lo:
                break
            x = float(rng.uniform(lo, hi))
            if _free(holes[side], x - width / 2, x + width / 2, HOLE_GAP_M):
                holes[side].append((x, width, 0.0, top))
                out.append({"side": side, "x_m": x, "width_m": width, "top_m": top, "glass": bool(glass),
                            "kind": "glass_wall" if wall else ("glass_door" if glass else "door")})
                break
    return out


def opening_panes(openings: list[dict[str, Any]], half_width: float, thickness: float, length: float,
                  height: float, ior: float = 1.5) -> list[SceneMesh]:
    """A 10 mm pane (``pane_<k>``) in the wall's plane across each glazed opening."""
    out = []
    for k, o in enumerate(openings):
        top = min(o["top_m"], height)
        if o["side"] == "end":
            g = GlassSpec(x_m=Span(length + thickness / 2, length + thickness / 2), y_m=Span(o["x_m"], o["x_m"]),
                          length_m=Span(o["width_m"], o["width_m"]), height_m=Span(top, top),
                          thickness_m=Span(GLASS_PANE_M, GLASS_PANE_M), ior=Span(ior, ior), yaw_deg=Span(90.0, 90.0))
        else:
            y = (1.0 if o["side"] == "left" else -1.0) * (half_width + thickness / 2)
            g = GlassSpec(x_m=Span(o["x_m"], o["x_m"]), y_m=Span(y, y), length_m=Span(o["width_m"], o["width_m"]),
                          height_m=Span(top, top), thickness_m=Span(GLASS_PANE_M, GLASS_PANE_M), ior=Span(ior, ior))
        sm, _ = glass_slab(f"pane_{k}", g, np.random.default_rng(0))  # fixed spans: no draws
        out.append(sm)
    return out


def _panel(name: str, side: str, x: float, width: float, z0: float, z1: float, half_width: float,
           proud_m: float) -> Any:
    if side == "left":
        return box_mesh(name, (x - width / 2, half_width - proud_m, z0), (x + width / 2, half_width, z1))
    return box_mesh(name, (x - width / 2, -half_width, z0), (x + width / 2, -half_width + proud_m, z1))


def decor_meshes(spec: DecorSpec, rng: np.random.Generator, length: float, height: float, half_width: float,
                 holes: dict[str, list[Hole]]) -> tuple[list[SceneMesh], list[dict[str, Any]]]:
    """Posters (``poster_<k>``: a 1 cm panel with a coloured mosaic) and closed doors (``door_<k>``: a 2 cm
    wood-grained or painted leaf from the floor) on the side walls, clear of the openings and of each other.

    Returns:
        (meshes, params): one params dict per panel (name, side, x_m, width_m, z0_m, z1_m).
    """
    meshes, params = [], []
    taken = {side: list(h) for side, h in holes.items()}
    n_doors, n_posters = spec.doors.sample(rng), spec.posters.sample(rng)
    items = [("door", k) for k in range(n_doors)] + [("poster", k) for k in range(n_posters)]
    for kind, k in items:
        if kind == "door":
            width, z0, z1, proud = float(rng.uniform(0.8, 1.0)), 0.0, min(float(rng.uniform(2.0, 2.1)), height), 0.02
        else:
            width = float(rng.uniform(0.4, 1.0))
            z0 = float(rng.uniform(0.9, 1.4))
            z1 = min(z0 + float(rng.uniform(0.5, 1.0)), height - 0.05)
            proud = 0.01
        for _attempt in range(30):
            side = "left" if rng.random() < 0.5 else "right"
            lo, hi = 0.3 + width / 2, length - 0.3 - width / 2
            if hi <= lo or z1 <= z0:
                break
            x = float(rng.uniform(lo, hi))
            if not _free(taken[side], x - width / 2, x + width / 2, 0.2):
                continue
            name = f"{kind}_{k}"
            if kind == "door" and rng.random() < 0.6:
                colour = tuple(float(v) for v in rng.uniform([0.25, 0.12, 0.05], [0.6, 0.38, 0.2]))
                tex = TEXTURE_CHOICES["wood"]
                texture = TextureSpec(kind="wood", seed=int(rng.integers(2**31)),
                                      contrast=float(rng.uniform(*tex["contrast"])),
                                      tile_m=float(rng.uniform(0.12, 0.3)), tile_contrast=0.05, grout_m=0.002,
                                      grain_m=0.003, blob_m=0.3, period_m=2.4)
            elif kind == "door":
                colour = tuple(float(v) for v in rng.uniform(0.2, 0.9, 3))
                texture = TextureSpec(kind="grain", seed=int(rng.integers(2**31)), contrast=0.1)
            else:
                colour = tuple(float(v) for v in rng.uniform(0.1, 0.95, 3))
                texture = TextureSpec(kind="tiles", seed=int(rng.integers(2**31)), contrast=0.25,
                                      tile_m=float(rng.uniform(0.04, 0.15)), tile_contrast=0.35, grout_m=0.001,
                                      grout_albedo=0.9, period_m=1.2)
            gloss = float(rng.uniform(0.0, 0.5))
            mat = Material(name, "surface", colour, float(np.mean(colour)), gloss, float(rng.uniform(0.1, 0.5)),
                           texture=texture)
            meshes.append(SceneMesh(name, _panel(name, side, x, width, z0, z1, half_width, proud), mat))
            taken[side].append((x, width, z0, z1))
            params.append({"name": name, "side": side, "x_m": x, "width_m": width, "z0_m": z0, "z1_m": z1})
            break
    return meshes, params
