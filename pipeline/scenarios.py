"""Closed-loop navigation scenarios: a held-out corridor with an obstacle in the robot's way, and its ground truth.

Trial k of level L drives in ``corridor_<L>`` built with scene seed seed_base + k (held out: 10000+). The robot
starts on the corridor's clear lane at ``start_x_m``, facing along it, and drives to the lane point
``goal_distance_m`` further on (``lane_endpoints``). ``build_scenario`` puts between the two one obstacle that
the robot must see and drive round; the kind cycles with the seed (``kinds[seed % len(kinds)]``, so the same
seed gets the same kind at every level), sizes are drawn from the scene seed's 'scenario' stream:

- ``box``: a box standing across the way, 0.3-0.5 m deep, 0.5-1.0 m high, at least 0.4 m wide;
- ``pillar``: a floor-to-ceiling cylinder of radius >= 0.15 m;
- ``glass_gap``: a glass partition (6-12 mm, 1.8-2.2 m high) across the corridor from wall to wall but for a
  0.9-1.1 m gap that starts 0.2-0.4 m beside the way (closer where the wall would clip it; at least 0.8 m);
- ``narrowing``: the same with two opaque panels 0.2-0.4 m deep: the corridor narrows to a door-sized gap.

"The way" at the obstacle is the interval between the straight start-goal segment and the path that a robot
whose map marks nothing drives (``blind_path``: 8-connected A* on a free grid is a staircase that leaves the
straight line by up to ~0.25 m); the obstacle blocks both. Its centre line lies at ``block_fraction`` of the
start-goal distance.

``build_scenario`` returns a new Scene (``Scene.with_meshes``: the renderer and ``glaresim.scene.ground_truth``
both see the obstacle, rasterised exactly like the generator's) and checks on that ground truth, raising
SceneError otherwise:

- the control that marks nothing (``glaresim.nav.EmptyCostmap``) collides with the obstacle: its simulated
  drive (the one the reproduction's ``none`` method repeats) meets the obstacle before the goal, and so does
  the straight start-goal segment; without the obstacle the same drive is collision-free;
- A* on the inflated ground truth reaches the goal (a detour exists). The detour side is first the one facing
  the corridor's middle, then the other; if neither leaves a way, generated clutter (random boxes, pillars,
  chairs, glass) inside the detour zone beside the obstacle is removed (listed in ``cleared``).

Collision (``footprint_collision``): the footprint disc of radius r (the costmap's inscribed radius, 0.22 m)
meets a ground-truth occupied cell: the distance from the robot's cell centre to the nearest occupied cell
centre is below r - half a cell. It is checked against the ground truth, never against a method's map, so a
map that marks nothing still collides.

Glare where the robot drives: the corridors' ceiling panels hang over the centre line, which the lane (wander
amplitude <= 0.25 m) never leaves by more than the panels' half-width; ``lamps_overhead_x_m`` lists the panels
the start-goal segment passes under (their highlights and, on the L1/L2 floors, their mirror images lie on the
way, where naive fusion turns them into phantoms).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from glaresim.errors import ConfigError, SceneError

__all__ = [
    "SCENARIO_KINDS",
    "SCENARIO_VERSION",
    "NavScenario",
    "ScenarioConfig",
    "blind_path",
    "build_scenario",
    "footprint_collision",
    "lane_endpoints",
    "lane_y",
    "scenario_kind",
]

SCENARIO_KINDS = ("box", "pillar", "glass_gap", "narrowing")
"""Obstacle kinds, in the order the seeds cycle through them."""

SCENARIO_VERSION = 1
"""Bumped when the placement changes (part of the nav stage's cache key)."""

_MIN_GAP_M = 0.8
"""A gap that the corridor's wall clips below this width does not count as a way round (the robot is 0.44 m
wide and tracks its path to about a cell)."""

_CLUTTER = re.compile(r"^(box|pillar|chair|glass)_(\d+)$")
"""Names of the generator's obstacles and glass partitions (glaresim.scene.layout)."""


@dataclass(frozen=True)
class ScenarioConfig:
    """Where the trial starts and ends and what stands in the way."""

    start_x_m: float = 1.5
    """Start position along the corridor, metres from its start wall."""
    goal_distance_m: float = 5.0
    """Distance from start to goal along the corridor, metres."""
    kinds: tuple[str, ...] = SCENARIO_KINDS
    """Obstacle kinds the seeds cycle through (a subset of SCENARIO_KINDS)."""
    block_fraction: float = 0.6
    """Where the obstacle's centre line stands, as a fraction of the start-goal distance."""
    gap_width_m: tuple[float, float] = (0.9, 1.1)
    """Range of the gap width of 'glass_gap' and 'narrowing', metres (the robot is 0.44 m wide)."""
    detour_zone_m: float = 1.0
    """Clutter is removed (only when no detour exists otherwise) within this distance along x of the obstacle."""

    def __post_init__(self) -> None:
        bad = [k for k in self.kinds if k not in SCENARIO_KINDS]
        if bad or not self.kinds:
            raise ConfigError(f"scenario kinds must be a non-empty subset of {', '.join(SCENARIO_KINDS)}, got "
                              f"{list(self.kinds)}", key="nav_scenario_kinds")
        if self.goal_distance_m < 2.0:
            raise ConfigError(f"a scenario needs a start-goal distance of at least 2 m (room to see and pass the "
                              f"obstacle), got {self.goal_distance_m}", key="nav_goal_distance_m")
        if not 0.3 <= self.block_fraction <= 0.8:
            raise ConfigError(f"block_fraction must be in [0.3, 0.8], got {self.block_fraction}", key="block_fraction")


@dataclass(frozen=True)
class NavScenario:
    """One trial's set-up: endpoints and the placed obstacle, exactly as the ground truth has it."""

    level: str
    seed: int
    kind: str
    start: tuple[float, float, float]
    """(x m, y m, yaw rad) of the robot base at the start."""
    goal_xy_m: tuple[float, float]
    obstacle_names: tuple[str, ...]
    """Mesh names of the obstacle's parts in the scene (one box / pillar, or the two sides of a gap)."""
    obstacle_bounds_xy_m: tuple[tuple[float, float, float, float], ...]
    """(x_min, y_min, x_max, y_max) of each part's footprint, metres."""
    block_x_m: float
    """x of the obstacle's centre line."""
    way_y_m: tuple[float, float]
    """(y_lo, y_hi) at block_x_m spanned by the straight start-goal segment and the blind path."""
    gap_y_m: tuple[float, float] | None
    """(y_lo, y_hi) of the gap of 'glass_gap' / 'narrowing'; None for 'box' and 'pillar'."""
    detour_side: int
    """+1: the way round is on the left (+y) of the obstacle, -1 on the right."""
    cleared: tuple[str, ...]
    """Generated clutter removed to leave a detour (usually empty)."""
    lamps_overhead_x_m: tuple[float, ...]
    """Centres (x) of the ceiling panels that the straight start-goal segment passes under."""
    blind_collision_xy_m: tuple[float, float]
    """Where the control that marks nothing first collides (its base position)."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return {"level": self.level, "seed": self.seed, "kind": self.kind, "start": list(self.start),
                "goal": list(self.goal_xy_m), "obstacle_names": list(self.obstacle_names),
                "obstacle_bounds_xy_m": [list(b) for b in self.obstacle_bounds_xy_m], "block_x_m": self.block_x_m,
                "way_y_m": list(self.way_y_m), "gap_y_m": list(self.gap_y_m) if self.gap_y_m else None,
                "detour_side": self.detour_side, "cleared": list(self.cleared),
                "lamps_overhead_x_m": list(self.lamps_overhead_x_m),
                "blind_collision_xy_m": list(self.blind_collision_xy_m)}


def lane_y(scene, x_m: float) -> tuple[float, float]:
    """(y m, heading rad) of the generator's clear lane at x (glaresim.scene.layout: amp sin(2 pi x / P + phi))."""
    p = scene.params["path"]
    amp, period, phase = p["amplitude_m"], p["period_m"], p["phase_rad"]
    y = amp * math.sin(2 * math.pi * x_m / period + phase)
    slope = amp * 2 * math.pi / period * math.cos(2 * math.pi * x_m / period + phase)
    return y, math.atan(slope)


def lane_endpoints(scene, start_x_m: float, goal_distance_m: float
                   ) -> tuple[tuple[float, float, float], tuple[float, float]]:
    """((x, y, yaw) start, (x, y) goal) on the scene's lane; the goal stays 1 m off the end wall."""
    x1 = min(start_x_m + goal_distance_m, scene.params["length_m"] - 1.0)
    y0, yaw0 = lane_y(scene, start_x_m)
    y1, _ = lane_y(scene, x1)
    return (start_x_m, y0, yaw0), (x1, y1)


def footprint_collision(occupied: np.ndarray, grid, radius_m: float) -> Callable[[float, float], bool]:
    """Collision test of a footprint disc: True when the disc centred at (x, y) meets an occupied cell.

    Args:
        occupied: grid.shape bool ground-truth occupancy.
        radius_m: footprint radius; a centre outside the grid collides.
    """
    from scipy import ndimage

    occupied = np.asarray(occupied, bool)
    res = grid.resolution_m
    dist_m = ndimage.distance_transform_edt(~occupied) * res if occupied.any() else np.full(occupied.shape, np.inf)

    def collides(x: float, y: float) -> bool:
        ij = grid.cell_of(np.array([[x, y]]))
        if not grid.inside(ij)[0]:
            return True
        return bool(dist_m[ij[0, 0], ij[0, 1]] < radius_m - 0.5 * res)

    return collides


def scenario_kind(seed: int, kinds: tuple[str, ...] = SCENARIO_KINDS) -> str:
    """The obstacle kind of a seed: the kinds in turn."""
    return kinds[int(seed) % len(kinds)]


def blind_path(start: tuple[float, float, float], goal_xy_m: tuple[float, float], nav) -> np.ndarray:
    """(n, 2) base positions of a robot whose map marks nothing (glaresim.nav.EmptyCostmap), one per control
    step, driving from ``start`` to the goal in free space (no collision test)."""
    from glaresim.nav import EmptyCostmap, RobotState, pose_frame, run_trial

    res = run_trial(RobotState(*start), goal_xy_m, pose_frame, EmptyCostmap(), lambda x, y: False, nav)
    return res.path_xy_m


def _first_hit(points_xy_m: np.ndarray, collides: Callable[[float, float], bool]) -> int | None:
    for k, (x, y) in enumerate(points_xy_m):
        if collides(float(x), float(y)):
            return k
    return None


def _densify(a: np.ndarray, b: np.ndarray, step_m: float = 0.02) -> np.ndarray:
    n = max(math.ceil(float(np.linalg.norm(b - a)) / step_m), 1)
    return a + (b - a) * (np.arange(n + 1)[:, None] / n)


def _draw(rng: np.random.Generator, cfg: ScenarioConfig) -> dict[str, float]:
    """Every size a kind may use, drawn in one fixed order (so a retry on the other side keeps them)."""
    u = rng.uniform
    return {"depth_m": u(0.3, 0.5), "height_m": u(0.5, 1.0), "margin_lo_m": u(0.1, 0.2), "margin_hi_m": u(0.1, 0.2),
            "radius_extra_m": u(0.08, 0.15), "glass_thickness_m": u(0.006, 0.012), "glass_height_m": u(1.8, 2.2),
            "gap_width_m": u(*cfg.gap_width_m), "gap_offset_m": u(0.2, 0.4), "panel_depth_m": u(0.2, 0.4),
            "panel_height_m": u(0.8, 1.2), "gloss": u(0.0, 0.5), "roughness": u(0.1, 0.6),
            "colour_r": u(0.25, 0.75), "colour_g": u(0.25, 0.75), "colour_b": u(0.25, 0.75)}


def _obstacle(kind: str, d: dict[str, float], x_o: float, way: tuple[float, float], side: int, scene,
              texture_rng_seed: int) -> tuple[list, tuple[float, float] | None, tuple[float, float, float, float]]:
    """(meshes, gap or None, detour zone (x0, y0, x1, y1) without the x margin) of one kind on one side."""
    from glaresim.scene.geometry import box_mesh, cylinder_mesh, glass_slab
    from glaresim.scene.materials import Material, corridor_texture
    from glaresim.scene.model import SceneMesh
    from glaresim.scene.spec import GlassSpec, Span

    hw = scene.params["width_m"] / 2
    level = scene.glare_level
    colour = (d["colour_r"], d["colour_g"], d["colour_b"])
    y_lo, y_hi = way

    def surface(name: str, role: str, rgb: tuple[float, float, float]) -> Material:
        tex = corridor_texture(level, role, np.random.default_rng(texture_rng_seed))
        return Material(name, "surface", rgb, float(np.mean(rgb)), d["gloss"], d["roughness"], texture=tex)

    if kind in ("box", "pillar"):
        if kind == "box":
            lo, hi = y_lo - d["margin_lo_m"], y_hi + d["margin_hi_m"]
            if hi - lo < 0.4:
                lo, hi = 0.5 * (lo + hi) - 0.2, 0.5 * (lo + hi) + 0.2
            x0, x1 = x_o - d["depth_m"] / 2, x_o + d["depth_m"] / 2
            mesh = box_mesh("scenario_box", (x0, lo, 0.0), (x1, hi, d["height_m"]))
            parts = [SceneMesh("scenario_box", mesh, surface("scenario_box", "obstacle", colour))]
        else:
            r = max(0.15, 0.5 * (y_hi - y_lo) + d["radius_extra_m"])
            yc = 0.5 * (y_lo + y_hi)
            lo, hi, x0, x1 = yc - r, yc + r, x_o - r, x_o + r
            mesh = cylinder_mesh(r, scene.params["height_m"], x_o, yc)
            parts = [SceneMesh("scenario_pillar", mesh, surface("scenario_pillar", "obstacle", (0.7, 0.7, 0.68)))]
        zone = (x0, hi, x1, hi + 1.0) if side > 0 else (x0, lo - 1.0, x1, lo)
        return parts, None, zone
    # the gap starts gap_offset_m beside the way; where the wall would clip it, it moves back towards the way
    # (never closer than 2 cm: the partition must still cover the way)
    w = d["gap_width_m"]
    if side > 0:
        g1 = min(y_hi + d["gap_offset_m"] + w, hw)
        g0 = max(y_hi + 0.02, g1 - w)
    else:
        g0 = max(y_lo - d["gap_offset_m"] - w, -hw)
        g1 = min(y_lo - 0.02, g0 + w)
    spans = [(n, a, b) for n, (a, b) in enumerate(((-hw, g0), (g1, hw))) if b - a > 0.02]
    parts = []
    if kind == "glass_gap":
        for n, a, b in spans:
            g = GlassSpec(x_m=Span(x_o, x_o), y_m=Span(0.5 * (a + b), 0.5 * (a + b)), length_m=Span(b - a, b - a),
                          height_m=Span(d["glass_height_m"], d["glass_height_m"]),
                          thickness_m=Span(d["glass_thickness_m"], d["glass_thickness_m"]), ior=Span(1.5, 1.5),
                          yaw_deg=Span(90.0, 90.0))
            sm, _ = glass_slab(f"scenario_glass_{n}", g, np.random.default_rng(0))  # fixed spans: no draws
            parts.append(sm)
        x0, x1 = x_o - d["glass_thickness_m"] / 2, x_o + d["glass_thickness_m"] / 2
    else:
        x0, x1 = x_o - d["panel_depth_m"] / 2, x_o + d["panel_depth_m"] / 2
        for n, a, b in spans:
            name = f"scenario_panel_{n}"
            mesh = box_mesh(name, (x0, a, 0.0), (x1, b, d["panel_height_m"]))
            parts.append(SceneMesh(name, mesh, surface(name, "walls", (0.74, 0.72, 0.68))))
    return parts, (g0, g1), (x0, g0, x1, g1)


def _clutter_in(scene, zone: tuple[float, float, float, float], margin_m: float) -> list[str]:
    """Generated obstacles and glass whose footprint's bounding box meets the zone grown by ``margin_m``."""
    spec = scene.spec
    n_obs = len(spec.obstacles) if spec is not None else 0
    n_glass = len(spec.glass_partitions) if spec is not None else 0
    x0, y0, x1, y1 = zone[0] - margin_m, zone[1] - margin_m, zone[2] + margin_m, zone[3] + margin_m
    out = []
    for m in scene.meshes:
        hit = _CLUTTER.match(m.name)
        if hit is None or int(hit.group(2)) < (n_glass if hit.group(1) == "glass" else n_obs):
            continue  # structure, lamps, or an explicit obstacle of the spec
        lo, hi = np.asarray(m.mesh.vertices)[:, :2].min(axis=0), np.asarray(m.mesh.vertices)[:, :2].max(axis=0)
        if lo[0] <= x1 and hi[0] >= x0 and lo[1] <= y1 and hi[1] >= y0:
            out.append(m.name)
    return out


def _lamps_overhead(scene, start: tuple[float, float, float], goal: tuple[float, float]) -> tuple[float, ...]:
    out = []
    a, b = np.asarray(start[:2]), np.asarray(goal)
    pts = _densify(a, b, 0.05)
    lit = {light.mesh for light in scene.lights if light.kind == "area" and light.mesh}
    for m in scene.meshes:
        if m.name not in lit or not m.name.startswith("lamp_"):
            continue
        v = np.asarray(m.mesh.vertices)
        lo, hi = v[:, :2].min(axis=0), v[:, :2].max(axis=0)
        under = (pts[:, 0] >= lo[0]) & (pts[:, 0] <= hi[0]) & (pts[:, 1] >= lo[1]) & (pts[:, 1] <= hi[1])
        if under.any():
            out.append(round(float(0.5 * (lo[0] + hi[0])), 4))
    return tuple(sorted(out))


def build_scenario(level: str, seed: int, config: ScenarioConfig, nav) -> tuple[Any, NavScenario]:
    """The scenario of (level, seed): (new Scene with the obstacle, NavScenario). See the module docstring.

    Args:
        level: 'L0', 'L1' or 'L2' (spec ``corridor_<level>``).
        seed: scene seed (held out: >= 10000 in the reproduction).
        nav: glaresim.nav.NavConfig of the trials (the blind path and the detour check use it).
    Raises:
        SceneError: no placement leaves both a collision for the control and a detour for the ground truth.
    """
    from glaresim.config import CostmapConfig
    from glaresim.grid import GridSpec, inflate
    from glaresim.nav import plan_path
    from glaresim.scene import build, gt_occupancy, load_spec
    from glaresim.scene.streams import stream_rng

    base = build(load_spec(f"corridor_{level}"), int(seed))
    cm = CostmapConfig()
    radius = nav.footprint_radius_m
    start, goal = lane_endpoints(base, config.start_x_m, config.goal_distance_m)
    kind = scenario_kind(seed, config.kinds)
    blind = blind_path(start, goal, nav)
    a, b = np.asarray(start[:2]), np.asarray(goal)
    x_o = float(a[0] + config.block_fraction * (b[0] - a[0]))
    # the way: straight segment and blind path over the obstacle's depth (+-0.25 m)
    xs = np.linspace(x_o - 0.25, x_o + 0.25, 11)
    order = np.argsort(blind[:, 0], kind="stable")
    yb = np.interp(xs, blind[order, 0], blind[order, 1])
    yc = a[1] + (xs - a[0]) / (b[0] - a[0]) * (b[1] - a[1])
    way = (float(min(yb.min(), yc.min())), float(max(yb.max(), yc.max())))

    (_, by0), (_, by1) = base.bounds_xy_m
    crop = GridSpec.covering((a[0] - 1.0, by0), (b[0] + 1.0, by1), cm.resolution_m, 0.1)
    occ_base = gt_occupancy(base, crop, cm)
    if _first_hit(blind, footprint_collision(occ_base, crop, radius)) is not None:
        raise SceneError(f"corridor_{level} seed {seed}: the lane is blocked before any scenario obstacle", key="seed")
    rng = stream_rng(seed, "scenario")
    d = _draw(rng, config)
    texture_seed = int(rng.integers(2**31))
    mid = 0.5 * (way[0] + way[1])
    sides = (1, -1) if mid < 0 else (-1, 1)  # the corridor's middle first
    tried = []
    for clear in (False, True):
        for side in sides:
            parts, gap, zone = _obstacle(kind, d, x_o, way, side, base, texture_seed)
            zone = (zone[0] - config.detour_zone_m, zone[1], zone[2] + config.detour_zone_m, zone[3])
            cleared = _clutter_in(base, zone, radius + 0.1) if clear else []
            if clear and not cleared:
                continue  # nothing to clear: the same as the attempt without clearing
            scene = base.with_meshes(parts, cleared)
            occ_new = gt_occupancy(SimpleNamespace(meshes=parts), crop, cm)
            occ = gt_occupancy(scene, crop, cm)
            hit_new = footprint_collision(occ_new, crop, radius)
            k = _first_hit(blind, footprint_collision(occ, crop, radius))
            straight = _first_hit(_densify(a, b), hit_new)
            detour = plan_path(inflate(occ, crop.resolution_m, cm), crop, tuple(a), tuple(b), nav)
            wide = gap is None or gap[1] - gap[0] >= _MIN_GAP_M
            ok = k is not None and hit_new(*blind[k]) and straight is not None and detour is not None and wide
            tried.append(f"side {side:+d}{' cleared' if clear else ''}: blind hit {k is not None}, straight hit "
                         f"{straight is not None}, detour {detour is not None}, gap wide enough {wide}")
            if not ok:
                continue
            bounds = []
            for m in parts:
                v = np.asarray(m.mesh.vertices)[:, :2]
                bounds.append(tuple(round(float(t), 6) for t in (*v.min(axis=0), *v.max(axis=0))))
            scenario = NavScenario(
                level=level, seed=int(seed), kind=kind, start=tuple(float(v) for v in start),
                goal_xy_m=(float(goal[0]), float(goal[1])), obstacle_names=tuple(m.name for m in parts),
                obstacle_bounds_xy_m=tuple(bounds), block_x_m=x_o, way_y_m=way,
                gap_y_m=(float(gap[0]), float(gap[1])) if gap else None, detour_side=side, cleared=tuple(cleared),
                lamps_overhead_x_m=_lamps_overhead(base, start, goal),
                blind_collision_xy_m=(float(blind[k, 0]), float(blind[k, 1])))
            scene = base.with_meshes(parts, cleared, params={"nav_scenario": scenario.to_dict()})
            return scene, scenario
    msg = f"corridor_{level} seed {seed}: no placement of a {kind!r} works ({'; '.join(tried)})"
    raise SceneError(msg, key="seed")
