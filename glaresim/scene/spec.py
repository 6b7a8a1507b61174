"""The human-editable scene spec: typed sections, a validating YAML loader and the glare-level presets.

A spec is a YAML mapping (see ``scenes/*.yaml``). Every numeric field marked *random* accepts either a
number or a ``[low, high]`` range; the generator draws ranges uniformly from the build seed. Unknown keys
are rejected with the list of allowed ones, and every error names the file, the dotted key and the
problem, e.g. ``scenes/foo.yaml: key 'floor.roughness': expected a number in [0, 1] (or a [low, high]
range in it), got 'shiny'``.

Units: metres, degrees, Mitsuba radiance units (W m^-2 sr^-1; a white diffuse wall under a uniform
radiance L reads L). World frame: x along the corridor, y to the left, z up, floor at z = 0; the corridor
runs from x = 0 to x = length_m and from y = -width_m / 2 to y = +width_m / 2.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from glaresim.errors import SceneError
from glaresim.shipped import shipped_dir

__all__ = [
    "GLARE_LEVELS",
    "LAYOUTS",
    "SCENES_DIR",
    "CameraSpec",
    "ClutterSpec",
    "CorridorSpec",
    "DecorSpec",
    "GlassSpec",
    "IntSpan",
    "LampSpec",
    "ObstacleSpec",
    "OpeningSpec",
    "RandomGlassSpec",
    "RandomObstaclesSpec",
    "RandomOpeningsSpec",
    "SceneSpec",
    "Span",
    "SunSpec",
    "SurfaceSpec",
    "TabletopSpec",
    "TargetSpec",
    "WindowSpec",
    "list_specs",
    "load_spec",
    "spec_at_level",
    "spec_from_dict",
]

SCENES_DIR = shipped_dir("scenes")
"""Where the shipped specs live: ``scenes/`` of the installed wheel, else of the checkout (``glaresim.shipped``)."""

LAYOUTS = ("corridor", "plane", "mirror_floor", "glass_pane", "tabletop")
"""'corridor' is the procedural generator (corridors, offices, randomised rooms), 'tabletop' objects on a
table seen from 0.4-1.2 m; the others are the emulator's small known-answer scenes."""

SURFACE_TEXTURES = ("none", "grain", "tiles", "wood", "carpet")
"""Texture kinds a surface may draw from (``glaresim.scene.texture.TEXTURE_KINDS``)."""

OBJECT_KINDS = ("cup", "bottle", "vase", "chrome_can", "chrome_bowl", "box", "book", "mug", "ball")
"""Things on tables: glass ('cup', 'bottle', 'vase': material class 4), chrome ('chrome_can',
'chrome_bowl': near-mirror, class 3) and opaque ones ('box', 'book', 'mug', 'ball')."""


@dataclass(frozen=True)
class Span:
    """A number or a uniform range [lo, hi] drawn per build seed."""

    lo: float
    hi: float

    def sample(self, rng: np.random.Generator) -> float:
        """A draw from [lo, hi] (no draw, and no generator state used, when lo == hi)."""
        return float(self.lo) if self.lo == self.hi else float(rng.uniform(self.lo, self.hi))


@dataclass(frozen=True)
class IntSpan:
    """An integer or a uniform integer range [lo, hi] (both ends included)."""

    lo: int
    hi: int

    def sample(self, rng: np.random.Generator) -> int:
        """A draw from {lo, ..., hi}."""
        return int(self.lo) if self.lo == self.hi else int(rng.integers(self.lo, self.hi + 1))


def _meta(lo: float | None = None, hi: float | None = None, choices: tuple[str, ...] | None = None) -> dict:
    """Field metadata read by the validator: the allowed range or choices."""
    return {"lo": lo, "hi": hi, "choices": choices}


def _s(value: float | tuple[float, float]) -> Span:
    return Span(value, value) if not isinstance(value, tuple) else Span(*value)


@dataclass(frozen=True)
class SurfaceSpec:
    """An opaque surface: a diffuse base under an optional dielectric (clear-coat) specular layer."""

    base_color: tuple[float, float, float] = field(default=(0.5, 0.5, 0.5), metadata=_meta(0.0, 1.0))
    """Visible diffuse albedo, linear RGB in [0, 1]."""
    ir_reflectance: Span | None = field(default=None, metadata=_meta(0.0, 1.0))
    """Diffuse albedo at 850 nm (random); None = the mean of base_color."""
    specular: Span = field(default=_s(0.0), metadata=_meta(0.0, 1.0))
    """Weight of the specular coat in [0, 1] (random); 0 = purely diffuse."""
    roughness: Span = field(default=_s(0.5), metadata=_meta(0.0, 1.0))
    """GGX alpha of the coat (random): <= 0.05 near-mirror, 0.1-0.2 semi-gloss, >= 0.3 satin."""
    colors: tuple[tuple[float, float, float], ...] = field(default=(), metadata=_meta(0.0, 1.0))
    """A palette (linear RGB) to draw the diffuse albedo from per seed; empty = base_color."""
    color_jitter: float = field(default=0.0, metadata=_meta(0.0, 1.0))
    """Relative per-channel jitter of the drawn colour (0.1 = each channel times U(0.9, 1.1))."""
    textures: tuple[str, ...] = field(default=(), metadata=_meta(choices=SURFACE_TEXTURES))
    """Texture kinds to draw one from per seed (see glaresim.scene.texture); empty = the glare level's."""
    texture_contrast: Span | None = field(default=None, metadata=_meta(0.0, 1.0))
    """Grain contrast of a drawn texture (random); None = the kind's default range."""
    tile_m: Span | None = field(default=None, metadata=_meta(0.02, 5.0))
    """Tile side or plank width of a drawn texture (random); None = the kind's default range."""


@dataclass(frozen=True)
class CorridorSpec:
    """The corridor box: floor, two side walls, end walls and a ceiling."""

    length_m: Span = field(default=_s(20.0), metadata=_meta(2.0, 200.0))
    """Length along world x (random)."""
    width_m: Span = field(default=_s(2.4), metadata=_meta(0.8, 30.0))
    """Width along world y between the inner wall faces (random)."""
    height_m: Span = field(default=_s(2.8), metadata=_meta(1.0, 20.0))
    """Ceiling height (random)."""
    wall_thickness_m: float = field(default=0.1, metadata=_meta(0.01, 1.0))
    """Thickness of walls, doors' lintels and window sills."""
    end_walls: bool = field(default=True, metadata=_meta())
    """Close the corridor at x = 0 and x = length_m."""
    ceiling: bool = field(default=True, metadata=_meta())
    """Put a ceiling at height_m."""


@dataclass(frozen=True)
class GlassSpec:
    """One glass partition: a slab of dielectric standing on the floor."""

    x_m: Span = field(default=_s(5.0), metadata=_meta(-1000.0, 1000.0))
    """Centre along world x (random)."""
    y_m: Span = field(default=_s(0.8), metadata=_meta(-1000.0, 1000.0))
    """Centre along world y (random)."""
    length_m: Span = field(default=_s(2.0), metadata=_meta(0.05, 100.0))
    """Length of the slab (random)."""
    height_m: Span = field(default=_s(2.0), metadata=_meta(0.05, 20.0))
    """Height of the slab from the floor (random)."""
    thickness_m: Span = field(default=_s(0.01), metadata=_meta(0.001, 0.2))
    """Thickness (random)."""
    ior: Span = field(default=_s(1.5), metadata=_meta(1.0, 3.0))
    """Index of refraction (random); float glass 1.5."""
    yaw_deg: Span = field(default=_s(0.0), metadata=_meta(-180.0, 180.0))
    """Heading of the slab's long side: 0 = along the corridor (world x), 90 = across (random)."""


@dataclass(frozen=True)
class RandomGlassSpec:
    """Glass partitions placed by the generator along the free lane, parallel to the corridor."""

    count: IntSpan = field(default=IntSpan(0, 0), metadata=_meta(0, 50))
    """How many (random)."""
    length_m: Span = field(default=_s((1.5, 4.0)), metadata=_meta(0.2, 50.0))
    """Length of each (random)."""
    height_m: Span = field(default=_s((1.8, 2.2)), metadata=_meta(0.2, 10.0))
    """Height of each (random)."""
    thickness_m: Span = field(default=_s((0.006, 0.012)), metadata=_meta(0.001, 0.2))
    """Thickness of each (random)."""
    ior: Span = field(default=_s(1.5), metadata=_meta(1.0, 3.0))
    """Index of refraction (random)."""


@dataclass(frozen=True)
class OpeningSpec:
    """A door or opening: a hole through a wall from the floor (doors) or from sill_m."""

    side: str = field(default="left", metadata=_meta(choices=("left", "right", "end")))
    """Which wall: 'left' (+y), 'right' (-y) or 'end' (x = length_m)."""
    x_m: Span = field(default=_s(5.0), metadata=_meta(-1000.0, 1000.0))
    """Centre along the wall: world x for side walls, world y for the end wall (random)."""
    width_m: Span = field(default=_s(0.9), metadata=_meta(0.1, 50.0))
    """Width (random)."""
    height_m: Span = field(default=_s(2.1), metadata=_meta(0.1, 20.0))
    """Height of the opening's top above the floor (random); at or above the ceiling: a full-height gap."""
    glass: bool = field(default=False, metadata=_meta())
    """Glaze it: a glass door, or with a full-height opening a glass wall (a 10 mm pane in the wall's plane)."""


@dataclass(frozen=True)
class RandomOpeningsSpec:
    """Openings placed by the generator along the side walls: doors, glass doors and glass walls."""

    count: IntSpan = field(default=IntSpan(0, 0), metadata=_meta(0, 50))
    """How many (random)."""
    width_m: Span = field(default=_s((0.8, 1.2)), metadata=_meta(0.3, 20.0))
    """Width of a door (random)."""
    height_m: Span = field(default=_s((2.0, 2.2)), metadata=_meta(0.5, 20.0))
    """Height of a door (random)."""
    glass_door_prob: float = field(default=0.0, metadata=_meta(0.0, 1.0))
    """Chance that a door is glazed."""
    glass_wall_prob: float = field(default=0.0, metadata=_meta(0.0, 1.0))
    """Chance that an opening is a glass wall instead: full height, glass_wall_width_m wide."""
    glass_wall_width_m: Span = field(default=_s((2.0, 4.0)), metadata=_meta(0.3, 50.0))
    """Width of a glass wall (random)."""


@dataclass(frozen=True)
class WindowSpec:
    """A window: an unglazed hole through a side wall between sill_m and sill_m + height_m.

    Left open so that the sun's direct light reaches the floor (a delta light cannot be traced through a
    dielectric pane).
    """

    side: str = field(default="left", metadata=_meta(choices=("left", "right")))
    """Which side wall: 'left' (+y) or 'right' (-y)."""
    x_m: Span = field(default=_s(5.0), metadata=_meta(-1000.0, 1000.0))
    """Centre along world x (random)."""
    width_m: Span = field(default=_s(1.5), metadata=_meta(0.1, 50.0))
    """Width (random)."""
    height_m: Span = field(default=_s(1.4), metadata=_meta(0.1, 20.0))
    """Height (random)."""
    sill_m: Span = field(default=_s(0.9), metadata=_meta(0.0, 20.0))
    """Height of the lower edge above the floor (random)."""


@dataclass(frozen=True)
class ObstacleSpec:
    """One obstacle built from primitives."""

    type: str = field(default="box", metadata=_meta(choices=("box", "cylinder", "chair")))
    """'box', 'cylinder' (a pillar) or 'chair' (seat, four legs and a back)."""
    x_m: Span = field(default=_s(3.0), metadata=_meta(-1000.0, 1000.0))
    """Centre along world x (random)."""
    y_m: Span = field(default=_s(0.0), metadata=_meta(-1000.0, 1000.0))
    """Centre along world y (random)."""
    yaw_deg: Span = field(default=_s(0.0), metadata=_meta(-360.0, 360.0))
    """Heading about world z (random)."""
    size_m: tuple[float, float, float] = field(default=(0.4, 0.4, 0.4), metadata=_meta(0.01, 50.0))
    """Box extents (x, y, z) or a chair's (depth, width, seat height) in metres."""
    radius_m: Span = field(default=_s(0.2), metadata=_meta(0.01, 20.0))
    """Cylinder radius (random)."""
    height_m: Span = field(default=_s(2.8), metadata=_meta(0.01, 50.0))
    """Cylinder height (random)."""
    surface: SurfaceSpec = field(default=SurfaceSpec(base_color=(0.6, 0.45, 0.3)), metadata=_meta())
    """Material of the obstacle."""


@dataclass(frozen=True)
class RandomObstaclesSpec:
    """Obstacles placed by the generator beside the free lane."""

    count: IntSpan = field(default=IntSpan(0, 0), metadata=_meta(0, 200))
    """How many (random)."""
    types: tuple[str, ...] = field(default=("box", "cylinder", "chair"),
                                   metadata=_meta(choices=("box", "cylinder", "chair")))
    """Which kinds to draw from (uniformly)."""
    box_size_m: Span = field(default=_s((0.3, 0.7)), metadata=_meta(0.05, 5.0))
    """Side of a random box footprint (random, per side); its height is drawn from box_height_m."""
    box_height_m: Span = field(default=_s((0.3, 1.2)), metadata=_meta(0.05, 5.0))
    """Height of a random box (random)."""
    radius_m: Span = field(default=_s((0.1, 0.3)), metadata=_meta(0.02, 2.0))
    """Radius of a random pillar (random); pillars reach the ceiling."""


@dataclass(frozen=True)
class DecorSpec:
    """Things on the walls: posters and closed doors (thin panels standing 1-2 cm proud of a side wall)."""

    posters: IntSpan = field(default=IntSpan(0, 0), metadata=_meta(0, 100))
    """How many posters (random): a coloured, patterned panel 0.4-1.0 m wide at eye height."""
    doors: IntSpan = field(default=IntSpan(0, 0), metadata=_meta(0, 100))
    """How many closed doors (random): a wood-grained or painted leaf 0.8-1.0 m x 2.0-2.1 m."""


@dataclass(frozen=True)
class ClutterSpec:
    """Tables with things on them: beside the corridor's lane, or the one table of a 'tabletop' scene."""

    tables: IntSpan = field(default=IntSpan(0, 0), metadata=_meta(0, 50))
    """How many tables the corridor generator places beside the lane (random; 'tabletop' has one)."""
    table_size_m: Span = field(default=_s((0.6, 1.2)), metadata=_meta(0.2, 5.0))
    """Side of a table top (random, per side)."""
    table_height_m: Span = field(default=_s((0.68, 0.78)), metadata=_meta(0.2, 2.0))
    """Height of the table top (random)."""
    objects: IntSpan = field(default=IntSpan(2, 5), metadata=_meta(0, 50))
    """Objects per table (random); fewer where they do not fit."""
    kinds: tuple[str, ...] = field(default=OBJECT_KINDS, metadata=_meta(choices=OBJECT_KINDS))
    """Kinds to draw from (uniformly; repeat a kind to weight it)."""
    lying_prob: float = field(default=0.2, metadata=_meta(0.0, 1.0))
    """Chance that a cup, bottle or can lies on its side."""
    spread_m: Span = field(default=_s((0.2, 0.35)), metadata=_meta(0.05, 5.0))
    """Objects stand within this radius of a point of the table top (random)."""
    glass_ior: Span = field(default=_s((1.45, 1.55)), metadata=_meta(1.0, 3.0))
    """Index of refraction of glass objects (random)."""


@dataclass(frozen=True)
class TabletopSpec:
    """The 'tabletop' layout: a table near a wall, objects on it and the camera 0.4-1.2 m from them.

    World frame: the camera looks along +x (give or take yaw_deg); the table's centre is at (x_m, y_m); the
    back wall stands wall_gap_m beyond the table's far edge, a side wall side_wall_gap_m beside it.
    """

    x_m: Span = field(default=_s(1.0), metadata=_meta(-100.0, 100.0))
    """Centre of the table along world x (random)."""
    y_m: Span = field(default=_s(0.0), metadata=_meta(-100.0, 100.0))
    """Centre of the table along world y (random)."""
    length_m: Span = field(default=_s((0.9, 1.6)), metadata=_meta(0.2, 10.0))
    """Table extent along x (random)."""
    width_m: Span = field(default=_s((0.9, 1.8)), metadata=_meta(0.2, 10.0))
    """Table extent along y (random)."""
    height_m: Span = field(default=_s((0.68, 0.78)), metadata=_meta(0.2, 2.0))
    """Height of the table top above the floor (random)."""
    top: SurfaceSpec = field(default=SurfaceSpec(base_color=(0.35, 0.18, 0.1), textures=("wood",)),
                             metadata=_meta())
    """Table top (and legs) material: wood, or a cloth (textures: [carpet])."""
    wall_gap_m: Span = field(default=_s((0.1, 1.5)), metadata=_meta(0.0, 20.0))
    """Distance from the table's far edge to the back wall (random)."""
    side_wall_prob: float = field(default=0.6, metadata=_meta(0.0, 1.0))
    """Chance of a wall along one side of the table (left or right, equally likely)."""
    side_wall_gap_m: Span = field(default=_s((0.0, 0.4)), metadata=_meta(0.0, 20.0))
    """Distance from the table's side edge to the side wall (random)."""
    room_height_m: Span = field(default=_s((2.5, 3.0)), metadata=_meta(1.5, 10.0))
    """Ceiling height (random); the lamps hang there."""
    view_distance_m: Span = field(default=_s((0.5, 1.0)), metadata=_meta(0.2, 5.0))
    """Distance from the camera to the point it looks at, the middle of the objects (random)."""
    yaw_deg: Span = field(default=_s((-25.0, 25.0)), metadata=_meta(-180.0, 180.0))
    """Heading of the optical axis about world z (random); 0 = along +x."""
    orbit_deg: Span = field(default=_s((-8.0, 8.0)), metadata=_meta(-90.0, 90.0))
    """How far the camera circles the look-at point over the trajectory (random, degrees of yaw)."""
    windows: IntSpan = field(default=IntSpan(0, 0), metadata=_meta(0, 8))
    """Daylit windows on the room's walls (random count; 0 = none): each a diffusely emitting panel on the
    inner face of a wall drawn among the back, front and side walls, as an overcast sky through a window is
    (drawn from their own 'windows' stream, so a spec without them keeps its draws)."""
    window_width_m: Span = field(default=_s((0.8, 2.0)), metadata=_meta(0.1, 10.0))
    """Window width (random; at most the wall's length less 0.2 m)."""
    window_height_m: Span = field(default=_s((0.8, 1.5)), metadata=_meta(0.1, 10.0))
    """Window height (random; at most up to 0.1 m below the ceiling)."""
    window_sill_m: Span = field(default=_s((0.7, 1.1)), metadata=_meta(0.0, 5.0))
    """Height of a window's lower edge above the floor (random; the window stops short of the ceiling)."""
    window_radiance: Span = field(default=_s((5.0, 30.0)), metadata=_meta(0.0, 10000.0))
    """Visible radiance of the windows (random; the lamps' intensity is on the same scale)."""
    window_ir_ratio: float = field(default=1.0, metadata=_meta(0.0, 100.0))
    """850 nm radiance / visible radiance of the windows: daylight is as strong in the near IR as in the
    visible (the corridors' sky panels: 1)."""


@dataclass(frozen=True)
class LampSpec:
    """A row of rectangular ceiling panels along the corridor's centre line."""

    kind: str = field(default="led", metadata=_meta(choices=("led", "fluorescent", "halogen", "incandescent")))
    """Lamp technology: sets the 850 nm radiance as ir_ratio * intensity unless ir_ratio is given."""
    spacing_m: Span = field(default=_s(3.0), metadata=_meta(0.3, 100.0))
    """Distance between panel centres along x (random)."""
    size_m: tuple[float, float] = field(default=(0.6, 0.6), metadata=_meta(0.05, 10.0))
    """Panel extent (along x, along y)."""
    intensity: Span = field(default=_s(5.0), metadata=_meta(0.0, 10000.0))
    """Visible radiance of a panel (random)."""
    ir_ratio: float | None = field(default=None, metadata=_meta(0.0, 100.0))
    """850 nm radiance / visible radiance; None = the kind's default (LAMP_IR_RATIO)."""
    kinds: tuple[str, ...] = field(default=(), metadata=_meta(choices=("led", "fluorescent", "halogen",
                                                                        "incandescent")))
    """Kinds to draw the lamp technology from per seed; empty = kind."""
    count: IntSpan | None = field(default=None, metadata=_meta(1, 200))
    """How many panels (random), evenly spaced; None = as many as spacing_m allows."""
    color_temperature_k: Span | None = field(default=None, metadata=_meta(1500.0, 12000.0))
    """Correlated colour temperature of the panels (random): the tint is a black body's relative to 6500 K
    (glaresim.scene.lighting.blackbody_tint); None = the kind's fixed tint."""


@dataclass(frozen=True)
class SunSpec:
    """Sunlight (a directional light) and the sky seen through the windows (an emitting panel outside each)."""

    direction: tuple[float, float, float] = field(default=(0.3, -0.6, -0.74), metadata=_meta(-1.0, 1.0))
    """Direction the light travels in (world frame; normalised on use; z < 0 = from above)."""
    irradiance: Span = field(default=_s(20.0), metadata=_meta(0.0, 100000.0))
    """Visible irradiance on a surface facing the sun (random)."""
    ir_irradiance: Span = field(default=_s(30.0), metadata=_meta(0.0, 100000.0))
    """850 nm irradiance (random): sunlight is strong in the near IR."""
    sky_radiance: float = field(default=0.5, metadata=_meta(0.0, 10000.0))
    """Radiance of the sky panels outside the windows (visible and IR alike; 0 = none)."""


@dataclass(frozen=True)
class CameraSpec:
    """The robot's D435: mount, drive and pose jitter (left-IR optical frame)."""

    mount_height_m: Span = field(default=_s(0.35), metadata=_meta(0.05, 3.0))
    """Height of the optical centre above the floor (random); small robots: 0.25-0.45."""
    pitch_down_deg: Span = field(default=_s(10.0), metadata=_meta(-45.0, 89.0))
    """Downward pitch of the optical axis (random)."""
    speed_m_s: float = field(default=0.5, metadata=_meta(0.01, 10.0))
    """Forward speed."""
    fps: float = field(default=30.0, metadata=_meta(0.1, 240.0))
    """Frame rate of the trajectory."""
    frames: int | None = field(default=None, metadata=_meta(1, 100000))
    """Number of poses; None = drive from start_x_m to length_m - stop_margin_m."""
    start_x_m: float = field(default=0.8, metadata=_meta(-1000.0, 1000.0))
    """Start position along x (corridor layout) or the camera's x (test layouts)."""
    stop_margin_m: float = field(default=1.2, metadata=_meta(0.0, 1000.0))
    """Stop this far before the end wall."""
    lane_half_width_m: float = field(default=0.55, metadata=_meta(0.3, 10.0))
    """Half-width of the lane kept free of generated obstacles around the path."""
    wander_m: Span = field(default=_s((0.0, 0.25)), metadata=_meta(0.0, 5.0))
    """Amplitude of the path's gentle lateral S-curve (random)."""
    jitter_lateral_m: float = field(default=0.01, metadata=_meta(0.0, 1.0))
    """Std of the per-pose lateral jitter (smoothed over ~0.5 s)."""
    jitter_height_m: float = field(default=0.003, metadata=_meta(0.0, 1.0))
    """Std of the per-pose height jitter."""
    jitter_yaw_deg: float = field(default=0.5, metadata=_meta(0.0, 45.0))
    """Std of the per-pose yaw jitter."""
    jitter_pitch_deg: float = field(default=0.3, metadata=_meta(0.0, 45.0))
    """Std of the per-pose pitch jitter."""


@dataclass(frozen=True)
class TargetSpec:
    """Key distances of the test layouts ('plane', 'mirror_floor', 'glass_pane'); overridable by name."""

    wall_distance_m: float = field(default=2.0, metadata=_meta(0.05, 100.0))
    """Distance from the camera's optical centre to the matte wall along world x."""
    wall_width_m: float = field(default=12.0, metadata=_meta(0.1, 1000.0))
    """Extent of the wall along y."""
    wall_height_m: float = field(default=6.0, metadata=_meta(0.1, 1000.0))
    """Extent of the wall along z: from the floor when there is one, else centred on the camera's height."""
    pane_gap_m: float = field(default=0.5, metadata=_meta(0.0, 100.0))
    """'glass_pane': distance from the pane's back face to the wall."""
    pane_thickness_m: float = field(default=0.006, metadata=_meta(0.0005, 0.5))
    """'glass_pane': pane thickness."""
    pane_ior: float = field(default=1.5, metadata=_meta(1.0, 3.0))
    """'glass_pane': index of refraction."""
    pane_width_m: float = field(default=6.0, metadata=_meta(0.05, 100.0))
    """'glass_pane': pane extent along y."""
    pane_height_m: float = field(default=4.0, metadata=_meta(0.05, 100.0))
    """'glass_pane': pane extent along z (placed like the wall)."""
    floor: bool = field(default=False, metadata=_meta())
    """Put a floor under the camera ('mirror_floor' always has one)."""
    floor_size_m: float = field(default=20.0, metadata=_meta(0.1, 1000.0))
    """Side of the square floor."""


@dataclass(frozen=True)
class SceneSpec:
    """A validated scene spec. Build it into geometry with :func:`glaresim.scene.build`."""

    name: str = field(default="scene", metadata=_meta())
    """Scene name (defaults to the file's stem)."""
    description: str = field(default="", metadata=_meta())
    """One line for ``glaresim scene list``."""
    layout: str = field(default="corridor", metadata=_meta(choices=LAYOUTS))
    """'corridor' (procedural) or a test layout."""
    glare_level: str | None = field(default=None, metadata=_meta(choices=("L0", "L1", "L2")))
    """"L0", "L1", "L2" (fills unset fields from GLARE_LEVELS) or None."""
    corridor: CorridorSpec = field(default=CorridorSpec(), metadata=_meta())
    """The corridor box."""
    floor: SurfaceSpec = field(default=SurfaceSpec(base_color=(0.45, 0.45, 0.45)), metadata=_meta())
    """Floor material."""
    walls: SurfaceSpec = field(default=SurfaceSpec(base_color=(0.75, 0.73, 0.7), ir_reflectance=_s(0.7)),
                               metadata=_meta())
    """Wall material (side and end walls, the test layouts' wall)."""
    ceiling: SurfaceSpec = field(default=SurfaceSpec(base_color=(0.85, 0.85, 0.85)), metadata=_meta())
    """Ceiling material."""
    glass_partitions: tuple[GlassSpec, ...] = field(default=(), metadata=_meta())
    """Explicit glass partitions."""
    random_glass: RandomGlassSpec = field(default=RandomGlassSpec(), metadata=_meta())
    """Generated glass partitions."""
    openings: tuple[OpeningSpec, ...] = field(default=(), metadata=_meta())
    """Doors and openings."""
    obstacles: tuple[ObstacleSpec, ...] = field(default=(), metadata=_meta())
    """Explicit obstacles."""
    random_obstacles: RandomObstaclesSpec = field(default=RandomObstaclesSpec(), metadata=_meta())
    """Generated obstacles."""
    random_openings: RandomOpeningsSpec = field(default=RandomOpeningsSpec(), metadata=_meta())
    """Generated doors, glass doors and glass walls in the side walls."""
    decor: DecorSpec = field(default=DecorSpec(), metadata=_meta())
    """Posters and closed doors on the side walls."""
    clutter: ClutterSpec = field(default=ClutterSpec(), metadata=_meta())
    """Tables with glass, chrome and opaque objects (beside the lane; the 'tabletop' layout's one table)."""
    tabletop: TabletopSpec = field(default=TabletopSpec(), metadata=_meta())
    """The 'tabletop' layout's table, walls and camera."""
    glare_levels: tuple[str, ...] = field(default=(), metadata=_meta(choices=("L0", "L1", "L2")))
    """Draw the scene's glare level per seed from these (instead of a fixed glare_level): the drawn level's
    GLARE_LEVELS defaults then fill what the YAML leaves unset, as a fixed level's do."""
    lamps: LampSpec | None = field(default=None, metadata=_meta())
    """Ceiling lamps, or None."""
    windows: tuple[WindowSpec, ...] = field(default=(), metadata=_meta())
    """Windows (openings in the side walls)."""
    sun: SunSpec | None = field(default=None, metadata=_meta())
    """Sunlight and sky through the windows, or None."""
    camera: CameraSpec = field(default=CameraSpec(), metadata=_meta())
    """The robot's camera."""
    target: TargetSpec = field(default=TargetSpec(), metadata=_meta())
    """Key distances of the test layouts."""
    path: Path | None = field(default=None, compare=False)
    """File the spec came from (not a YAML key)."""
    raw: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)
    """The YAML mapping as written, before glare-level defaults (not a YAML key)."""

    def with_overrides(self, overrides: Mapping[str, Any]) -> SceneSpec:
        """A re-validated copy with some keys replaced.

        Keys are dotted paths (``'floor.roughness'``) or a bare field name that occurs exactly once in the
        spec's sections (``'wall_distance_m'`` -> ``'target.wall_distance_m'``).
        """
        raw = copy.deepcopy(dict(self.raw))
        for key, value in overrides.items():
            dotted = _resolve_key(key, self.path)
            node = raw
            parts = dotted.split(".")
            for part in parts[:-1]:
                child = node.get(part)
                if child is None:
                    child = {}
                    node[part] = child
                if not isinstance(child, dict):
                    raise SceneError(f"cannot override inside a non-mapping value {child!r}", path=self.path, key=key)
                node = child
            node[parts[-1]] = list(value) if isinstance(value, tuple) else value
        return spec_from_dict(raw, path=self.path, default_name=self.name)


GLARE_LEVELS: dict[str, dict[str, Any]] = {
    "L0": {
        "floor": {"specular": 0.0, "roughness": [0.5, 0.9]},
        "random_glass": {"count": 0},
        "lamps": {"kind": "led", "intensity": [3.0, 6.0]},
    },
    "L1": {
        "floor": {"specular": [0.4, 0.7], "roughness": [0.1, 0.2]},
        "random_glass": {"count": [1, 2]},
        "lamps": {"kind": "fluorescent", "intensity": [4.0, 8.0]},
    },
    "L2": {
        "floor": {"specular": [0.8, 1.0], "roughness": [0.005, 0.05]},
        "random_glass": {"count": [1, 3]},
        "lamps": {"kind": "halogen", "intensity": [10.0, 25.0]},
    },
}
"""Defaults that a spec's ``glare_level`` fills in under the YAML (the YAML wins), as raw mappings."""

LAMP_IR_RATIO = {"led": 0.02, "fluorescent": 0.05, "halogen": 1.5, "incandescent": 2.0}
"""850 nm radiance per unit visible radiance: white LEDs and fluorescents emit almost no near IR,
halogen and incandescent filaments (~2800-3000 K black bodies) emit more there than in the visible."""


def _deep_merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(dict(base))
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _fmt(v: float) -> str:
    return f"{v:g}"


def _range_text(meta: Mapping[str, Any]) -> str:
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is None and hi is None:
        return ""
    return f" in [{_fmt(lo)}, {_fmt(hi)}]"


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(float(v))


class _Ctx:
    def __init__(self, path: Path | None) -> None:
        self.path = path

    def fail(self, key: str, msg: str) -> SceneError:
        return SceneError(msg, path=self.path, key=key)


def _check_range(ctx: _Ctx, key: str, v: float, meta: Mapping[str, Any], what: str) -> None:
    lo, hi = meta.get("lo"), meta.get("hi")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise ctx.fail(key, f"expected {what}{_range_text(meta)}, got {v!r}")


def _convert(ctx: _Ctx, key: str, value: Any, tp: Any, meta: Mapping[str, Any]) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _convert(ctx, key, value, inner, meta)
    if tp is Span or tp is IntSpan:
        integer = tp is IntSpan
        what = "an integer" if integer else "a number"
        ok = (lambda v: isinstance(v, int) and not isinstance(v, bool)) if integer else _is_number
        if ok(value):
            _check_range(ctx, key, value, meta, what)
            return tp(value, value)
        if isinstance(value, list) and len(value) == 2 and all(ok(v) for v in value) and value[0] <= value[1]:
            for v in value:
                _check_range(ctx, key, v, meta, what + " range")
            return tp(value[0], value[1])
        raise ctx.fail(key, f"expected {what}{_range_text(meta)} (or a [low, high] range in it), got {value!r}")
    if tp is bool:
        if not isinstance(value, bool):
            raise ctx.fail(key, f"expected true or false, got {value!r}")
        return value
    if tp is int:
        if not isinstance(value, int) or isinstance(value, bool):
            raise ctx.fail(key, f"expected an integer{_range_text(meta)}, got {value!r}")
        _check_range(ctx, key, value, meta, "an integer")
        return value
    if tp is float:
        if not _is_number(value):
            raise ctx.fail(key, f"expected a number{_range_text(meta)}, got {value!r}")
        _check_range(ctx, key, value, meta, "a number")
        return float(value)
    if tp is str:
        choices = meta.get("choices")
        if not isinstance(value, str) or (choices and value not in choices):
            allowed = f" (one of {', '.join(choices)})" if choices else ""
            raise ctx.fail(key, f"expected a string{allowed}, got {value!r}")
        return value
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            if not isinstance(value, list):
                raise ctx.fail(key, f"expected a list, got {value!r}")
            return tuple(_convert(ctx, f"{key}[{i}]", v, args[0], meta) for i, v in enumerate(value))
        if not isinstance(value, list) or len(value) != len(args) or not all(_is_number(v) for v in value):
            raise ctx.fail(key, f"expected a list of {len(args)} numbers{_range_text(meta)}, got {value!r}")
        for i, v in enumerate(value):
            _check_range(ctx, f"{key}[{i}]", v, meta, "a number")
        return tuple(float(v) for v in value)
    if dataclasses.is_dataclass(tp):
        return _build_dataclass(ctx, key, value, tp)
    msg = f"internal: unsupported spec field type {tp!r}"
    raise TypeError(msg)


def _spec_fields(cls: type) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(cls) if f.name not in ("path", "raw")]


def _build_dataclass(ctx: _Ctx, key: str, value: Any, cls: type) -> Any:
    if not isinstance(value, Mapping):
        allowed = ", ".join(f.name for f in _spec_fields(cls))
        raise ctx.fail(key, f"expected a mapping with keys {allowed}, got {value!r}")
    fields = {f.name: f for f in _spec_fields(cls)}
    unknown = sorted(str(k) for k in value if k not in fields)
    if unknown:
        where = f"{key}.{unknown[0]}" if key else unknown[0]
        raise ctx.fail(where, f"unknown key; allowed keys{' in ' + repr(key) if key else ''}: {', '.join(fields)}")
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for name, f in fields.items():
        if name in value:
            kwargs[name] = _convert(ctx, f"{key}.{name}" if key else name, value[name], hints[name], f.metadata)
    return cls(**kwargs)


def _all_field_paths(cls: type = SceneSpec, prefix: str = "") -> list[str]:
    out = []
    hints = typing.get_type_hints(cls)
    for f in _spec_fields(cls):
        tp = hints[f.name]
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        inner = args[0] if typing.get_origin(tp) in (typing.Union, types.UnionType) and len(args) == 1 else tp
        if dataclasses.is_dataclass(inner) and inner not in (Span, IntSpan):
            out.extend(_all_field_paths(inner, f"{prefix}{f.name}."))
        else:
            out.append(prefix + f.name)
    return out


def _resolve_key(key: str, path: Path | None) -> str:
    paths = _all_field_paths()
    if "." in key:
        head = key.split(".")[0].split("[")[0]
        if head not in {p.split(".")[0] for p in paths}:
            raise SceneError("unknown override key", path=path, key=key)
        return key
    if key in paths:
        return key
    matches = [p for p in paths if p.split(".")[-1] == key]
    if len(matches) != 1:
        hint = f"it matches {', '.join(matches)}; give the dotted path" if matches else "no spec field has that name"
        raise SceneError(f"cannot resolve override key ({hint})", path=path, key=key)
    return matches[0]


def spec_from_dict(raw: Mapping[str, Any], path: str | Path | None = None,
                   default_name: str | None = None) -> SceneSpec:
    """Validate a raw mapping (as loaded from YAML) into a :class:`SceneSpec`.

    Args:
        raw: the mapping; ``glare_level`` defaults from :data:`GLARE_LEVELS` go under it.
        path: the file it came from, for error messages.
        default_name: name used when the mapping has no ``name`` (e.g. the file stem).
    Raises:
        SceneError: naming the file, the dotted key and the problem.
    """
    ctx = _Ctx(Path(path) if path is not None else None)
    if not isinstance(raw, Mapping):
        raise ctx.fail("", f"a scene spec must be a mapping of sections, got {type(raw).__name__}")
    merged: dict[str, Any] = dict(raw)
    level = raw.get("glare_level")
    if level is not None:
        if level not in GLARE_LEVELS:
            levels = ", ".join(GLARE_LEVELS)
            raise ctx.fail("glare_level", f"expected a string (one of {levels}) or null, got {level!r}")
        preset = GLARE_LEVELS[level]
        if raw.get("lamps", {}) is None:  # an explicit `lamps: null` keeps the scene dark
            preset = {k: v for k, v in preset.items() if k != "lamps"}
        merged = _deep_merge(preset, raw)
    if "name" not in merged and default_name is not None:
        merged["name"] = default_name
    spec = _build_dataclass(ctx, "", merged, SceneSpec)
    if spec.glare_levels and spec.glare_level is not None:
        raise ctx.fail("glare_levels", f"give glare_level ({spec.glare_level!r}) or glare_levels, not both")
    return dataclasses.replace(spec, path=ctx.path, raw=copy.deepcopy(dict(raw)))


def spec_at_level(spec: SceneSpec, level: str) -> SceneSpec:
    """The spec with ``glare_levels`` replaced by the fixed ``glare_level`` ``level`` (the level's
    GLARE_LEVELS defaults under the YAML), re-validated: what a randomised spec builds once its seed has
    drawn the level."""
    if level not in spec.glare_levels:
        raise SceneError(f"level {level!r} is not one of the spec's glare_levels {list(spec.glare_levels)}",
                         path=spec.path, key="glare_levels")
    raw = {k: copy.deepcopy(v) for k, v in spec.raw.items() if k != "glare_levels"}
    raw["glare_level"] = level
    return spec_from_dict(raw, path=spec.path, default_name=spec.name)


def list_specs(scenes_dir: str | Path | None = None) -> list[str]:
    """Names of the shipped specs (the stems of ``scenes/*.yaml``), sorted."""
    d = Path(scenes_dir) if scenes_dir is not None else SCENES_DIR
    return sorted(p.stem for p in d.glob("*.yaml"))


def load_spec(name_or_path: str | Path, scenes_dir: str | Path | None = None) -> SceneSpec:
    """Load and validate a spec by shipped name (``'corridor_L2'``) or by file path.

    Args:
        name_or_path: a name in ``scenes_dir`` or a path to a ``.yaml`` file.
        scenes_dir: where shipped names resolve (default :data:`SCENES_DIR`).
    Raises:
        SceneError: unknown name, unreadable file, bad YAML or an invalid key.
    """
    d = Path(scenes_dir) if scenes_dir is not None else SCENES_DIR
    p = Path(name_or_path)
    if p.suffix not in (".yaml", ".yml") and not p.exists():
        p = d / f"{name_or_path}.yaml"
        if not p.exists():
            names = ", ".join(list_specs(d)) or "none"
            raise SceneError(f"no shipped scene named {str(name_or_path)!r} (shipped: {names})", path=d)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise SceneError(f"cannot read the scene spec ({err})", path=p) from err
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise SceneError(f"invalid YAML{where}: {getattr(err, 'problem', None) or err}", path=p) from err
    if raw is None:
        raw = {}
    return spec_from_dict(raw, path=p, default_name=p.stem)
