"""The 'tabletop' layout: glass, chrome and opaque things on a table near a wall, seen from 0.4-1.2 m, as in
the ClearGrasp D435 recordings (bottles, cups and cases on a wooden table or a cloth).

World frame: x forward (the camera looks along +x, give or take ``tabletop.yaw_deg``), y left, z up, floor
at z = 0. A closed room (floor, ceiling, four walls) holds the table; the back wall stands
``tabletop.wall_gap_m`` beyond the table's far edge and, with ``side_wall_prob``, a side wall
``side_wall_gap_m`` beside it. The camera looks at the middle of the objects from ``view_distance_m``
pitched down by ``camera.pitch_down_deg`` and circles that point by ``orbit_deg`` over the trajectory
(``camera.frames`` poses, default 60, with the camera's jitter). With ``tabletop.windows``, daylit windows
(diffusely emitting panels, in the visible and at 850 nm) hang on the walls: the real ClearGrasp rooms are
lit by daylight, which whitens the walls, brightens the glass's surroundings and washes out the dots.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from glaresim.frame import robot_camera_pose
from glaresim.scene.geometry import box_mesh, quad_mesh
from glaresim.scene.lighting import lamp_row, sky_panel
from glaresim.scene.materials import corridor_texture, randomised_surface, surface_material
from glaresim.scene.model import Light, Scene, SceneMesh
from glaresim.scene.objects import furnished_table
from glaresim.scene.spec import SceneSpec, TabletopSpec
from glaresim.scene.streams import stream_rng

__all__ = ["DEFAULT_FRAMES", "build_tabletop"]

DEFAULT_FRAMES = 60
"""Poses of a tabletop trajectory when the spec's camera.frames is unset: two seconds at 30 fps, room for
``glaresim render --frames 8 --stride 6 --burst 2`` (43 poses), the training sets' sampling."""

_ROOM_MARGIN_M = 1.5
"""How far the room reaches behind the camera's furthest-back pose and beside the table."""

_WALL_CLEARANCE_M = 0.15
"""Least distance from every camera pose to a side wall; a side wall that would come closer moves to the
other side of the table, or is left out."""


def _smooth(rng: np.random.Generator, n: int, std: float) -> np.ndarray:
    """(n,) slow zero-mean noise: a random walk's cumulative sum, scaled to ``std`` (0 for std 0)."""
    if std == 0.0 or n < 2:
        return np.zeros(n)
    walk = np.cumsum(rng.standard_normal(n))
    walk -= walk.mean()
    s = float(walk.std())
    return std * walk / s if s > 0 else np.zeros(n)


_WINDOW_INSET_M = 0.005
"""How far a window's emitting panel stands in front of its wall's inner face."""


def _windows(tt: TabletopSpec, seed: int, room: tuple[float, float, float, float, float], meshes: list[SceneMesh],
             params: dict[str, Any]) -> list[Light]:
    """``tt.windows`` daylit windows (appended to ``meshes``; ``params['windows']``) on the inner faces of the room
    ``(x_front, x_back, y_lo, y_hi, height)``: diffusely emitting panels facing into the room, not obstacles."""
    rw = stream_rng(seed, "windows")
    n = tt.windows.sample(rw)
    if n == 0:
        return []
    x0, x1, y0, y1, h = room
    # wall: (fixed coordinate, along-axis span, inward normal)
    walls = {"back": (x1 - _WINDOW_INSET_M, (y0, y1), (-1.0, 0.0)),
             "front": (x0 + _WINDOW_INSET_M, (y0, y1), (1.0, 0.0)),
             "left": (y1 - _WINDOW_INSET_M, (x0, x1), (0.0, -1.0)),
             "right": (y0 + _WINDOW_INSET_M, (x0, x1), (0.0, 1.0))}
    names = list(walls)
    lights, placed = [], []
    for k in range(n):
        wall = names[int(rw.integers(len(names)))]
        fixed, (a0, a1), (nx, ny) = walls[wall]
        width = min(tt.window_width_m.sample(rw), a1 - a0 - 0.2)
        sill = tt.window_sill_m.sample(rw)
        top = min(sill + tt.window_height_m.sample(rw), h - 0.1)
        centre = rw.uniform(a0 + 0.1 + width / 2, a1 - 0.1 - width / 2)
        radiance = tt.window_radiance.sample(rw)
        if width <= 0.05 or top <= sill:
            continue
        lo, hi = centre - width / 2, centre + width / 2
        if nx != 0.0:  # on a wall of constant x, spanning y
            corners = np.array([[fixed, lo, sill], [fixed, hi, sill], [fixed, hi, top], [fixed, lo, top]])
        else:
            corners = np.array([[lo, fixed, sill], [hi, fixed, sill], [hi, fixed, top], [lo, fixed, top]])
        normal = np.cross(corners[1] - corners[0], corners[2] - corners[0])
        if np.dot(normal[:2], (nx, ny)) < 0:  # counter-clockwise seen from the room
            corners = corners[::-1]
        name = f"window_{k}"
        lights.append(sky_panel(name, name, corners, radiance, radiance * tt.window_ir_ratio, meshes))
        placed.append({"wall": wall, "centre_m": float(centre), "width_m": float(width), "sill_m": float(sill),
                       "top_m": float(top), "radiance": float(radiance)})
    params["windows"] = placed
    return lights


def build_tabletop(spec: SceneSpec, seed: int) -> Scene:
    """The tabletop scene of ``spec`` for ``seed`` (module docstring)."""
    tt, cam = spec.tabletop, spec.camera
    rd = stream_rng(seed, "dims")
    tx, ty = tt.x_m.sample(rd), tt.y_m.sample(rd)
    tl, tw, th = tt.length_m.sample(rd), tt.width_m.sample(rd), tt.height_m.sample(rd)
    room_h = tt.room_height_m.sample(rd)
    gap = tt.wall_gap_m.sample(rd)
    side_gap = tt.side_wall_gap_m.sample(rd)
    want_side = bool(rd.random() < tt.side_wall_prob)
    first_side = 1.0 if rd.random() < 0.5 else -1.0

    rm, rt, rpal = stream_rng(seed, "materials"), stream_rng(seed, "texture"), stream_rng(seed, "palette")
    lvl = spec.glare_level
    floor_mat = randomised_surface(surface_material("floor", spec.floor, rm, corridor_texture(lvl, "floor", rt)),
                                   spec.floor, rpal)
    wall_mat = randomised_surface(surface_material("walls", spec.walls, rm, corridor_texture(lvl, "walls", rt)),
                                  spec.walls, rpal)
    ceil_mat = randomised_surface(surface_material("ceiling", spec.ceiling, rm), spec.ceiling, rpal)
    top_mat = randomised_surface(surface_material("table", tt.top, rm), tt.top, rpal)

    rcl = stream_rng(seed, "clutter")
    meshes, table_params = furnished_table("table", tx, ty, tl, tw, th, 0.0, spec.clutter, rcl, top_mat)
    target = np.asarray(table_params["centre_xyz"], float)

    # The camera: looking at the objects' middle from view_distance_m, circling it by orbit_deg.
    rc = stream_rng(seed, "camera")
    pitch0, dist = cam.pitch_down_deg.sample(rc), tt.view_distance_m.sample(rc)
    yaw0, orbit = tt.yaw_deg.sample(rc), tt.orbit_deg.sample(rc)
    n = cam.frames or DEFAULT_FRAMES
    rj = stream_rng(seed, "jitter")
    ramp = np.linspace(-0.5, 0.5, n) if n > 1 else np.zeros(1)
    yaws = yaw0 + orbit * ramp + _smooth(rj, n, cam.jitter_yaw_deg)
    pitches = pitch0 + _smooth(rj, n, cam.jitter_pitch_deg)
    dists = dist + _smooth(rj, n, cam.jitter_height_m)
    poses, positions = [], []
    for yaw, pitch, d in zip(yaws, pitches, dists, strict=True):
        p, y = math.radians(pitch), math.radians(yaw)
        axis = np.array([math.cos(p) * math.cos(y), math.cos(p) * math.sin(y), -math.sin(p)])
        pos = target - d * axis
        positions.append(pos)
        poses.append(robot_camera_pose(float(pos[0]), float(pos[1]), float(pos[2]), float(pitch), float(yaw)))
    cams = np.asarray(positions)

    # The room around table and camera; a side wall only where no pose comes closer than the clearance.
    side = 0.0
    if want_side:
        for s in (first_side, -first_side):
            wall_y = ty + s * (tw / 2 + side_gap)
            if np.all(s * (wall_y - cams[:, 1]) >= _WALL_CLEARANCE_M):
                side = s
                break
    x_back = tx + tl / 2 + gap
    x_front = min(float(cams[:, 0].min()), tx - tl / 2) - _ROOM_MARGIN_M
    y_lo = min(float(cams[:, 1].min()), ty - tw / 2) - _ROOM_MARGIN_M
    y_hi = max(float(cams[:, 1].max()), ty + tw / 2) + _ROOM_MARGIN_M
    if side > 0:
        y_hi = ty + tw / 2 + side_gap
    elif side < 0:
        y_lo = ty - tw / 2 - side_gap
    t = 0.1
    room = [
        SceneMesh("floor", quad_mesh(np.array([[x_front, y_lo, 0], [x_back, y_lo, 0], [x_back, y_hi, 0],
                                               [x_front, y_hi, 0]])), floor_mat),
        SceneMesh("ceiling", quad_mesh(np.array([[x_front, y_lo, room_h], [x_front, y_hi, room_h],
                                                 [x_back, y_hi, room_h], [x_back, y_lo, room_h]])), ceil_mat),
        SceneMesh("wall_back", box_mesh("wall_back", (x_back, y_lo - t, 0.0), (x_back + t, y_hi + t, room_h)),
                  wall_mat),
        SceneMesh("wall_front", box_mesh("wall_front", (x_front - t, y_lo - t, 0.0), (x_front, y_hi + t, room_h)),
                  wall_mat),
        SceneMesh("wall_left", box_mesh("wall_left", (x_front, y_hi, 0.0), (x_back, y_hi + t, room_h)), wall_mat),
        SceneMesh("wall_right", box_mesh("wall_right", (x_front, y_lo - t, 0.0), (x_back, y_lo, room_h)), wall_mat),
    ]
    meshes = room + meshes
    params: dict[str, Any] = {
        "table": {"x_m": tx, "y_m": ty, "length_m": tl, "width_m": tw, "height_m": th, **table_params},
        "room": {"x_front_m": x_front, "x_back_m": x_back, "y_lo_m": y_lo, "y_hi_m": y_hi, "height_m": room_h,
                 "side_wall": {1.0: "left", -1.0: "right", 0.0: None}[side]},
        "camera": {"pitch_down_deg": pitch0, "view_distance_m": dist, "yaw_deg": yaw0, "orbit_deg": orbit,
                   "mount_height_m": float(cams[:, 2].mean())},
        "floor": {"specular": floor_mat.specular, "roughness": floor_mat.roughness,
                  "ir_reflectance": floor_mat.ir_reflectance},
        "textures": {m.name: {"kind": m.texture.kind, "contrast": m.texture.contrast, "tile_m": m.texture.tile_m}
                     for m in (floor_mat, wall_mat, top_mat)},
    }
    lights = lamp_row(spec, seed, x_front + _ROOM_MARGIN_M / 2, x_back, float(target[1]), room_h, meshes, params)
    lights += _windows(tt, seed, (x_front, x_back, y_lo, y_hi, room_h), meshes, params)
    solid = np.concatenate([np.asarray(m.mesh.vertices)[:, :2] for m in meshes if m.obstacle])
    bounds = (tuple(float(v) for v in solid.min(axis=0)), tuple(float(v) for v in solid.max(axis=0)))
    return Scene(spec.name, spec.glare_level, meshes, lights, poses, [k / cam.fps for k in range(n)], seed, spec,
                 params, bounds)
