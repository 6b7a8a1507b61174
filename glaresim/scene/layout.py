"""The layouts a spec can ask for: the procedural corridor (with its camera trajectory) and the test layouts
('plane', 'mirror_floor', 'glass_pane': a matte wall ahead of the camera, with a floor or a pane)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import ndimage

from glaresim.errors import SceneError
from glaresim.frame import robot_camera_pose
from glaresim.scene.decor import decor_meshes, opening_panes, random_openings
from glaresim.scene.geometry import (
    box_mesh,
    chair_mesh,
    cube_transform,
    cylinder_mesh,
    glass_slab,
    obstacle_mesh,
    quad_mesh,
    room_behind,
    wall_with_holes,
)
from glaresim.scene.lighting import lamp_lights, sky_panels, sun_lights
from glaresim.scene.materials import (
    MIRROR_ROUGHNESS_MAX,
    Material,
    corridor_texture,
    randomised_surface,
    surface_material,
)
from glaresim.scene.model import Scene, SceneMesh
from glaresim.scene.objects import furnished_table
from glaresim.scene.placement import Placer
from glaresim.scene.spec import GlassSpec, SceneSpec, Span
from glaresim.scene.streams import stream_rng

__all__ = ["build_corridor", "build_test_layout", "corridor_trajectory"]


_OFF_AXIS_M = (0.137, 0.071)
"""(y, z) offset of the test layouts' wall and pane centres from the optical axis (see build_test_layout)."""


_KIND_NAMES = {"box": "box", "cylinder": "pillar", "chair": "chair"}
"""Shape-id prefix of each obstacle type (ids are ``<prefix>_<index>``, the index counting all obstacles)."""


def _lane_centre(x: np.ndarray, amp: float, period: float, phase: float) -> np.ndarray:
    return amp * np.sin(2 * np.pi * np.asarray(x) / period + phase)


def _smooth_noise(rng: np.random.Generator, n: int, std: float, sigma_frames: float) -> np.ndarray:
    """(n,) zero-mean noise with standard deviation ~std, low-passed by a Gaussian of sigma_frames."""
    if std == 0.0 or n == 0:
        return np.zeros(n)
    white = rng.standard_normal(n)
    if sigma_frames <= 0.5:
        return std * white
    smooth = ndimage.gaussian_filter1d(white, sigma_frames, mode="reflect")
    gain = math.sqrt(1.0 / (2.0 * math.sqrt(math.pi) * sigma_frames))  # std of unit white noise after the filter
    return std * smooth / gain


def build_corridor(spec: SceneSpec, seed: int) -> Scene:
    """The procedural corridor of ``spec``: walls with openings, rooms, glass, obstacles, lights, trajectory."""
    c = spec.corridor
    rd = stream_rng(seed, "dims")
    length, width, height = c.length_m.sample(rd), c.width_m.sample(rd), c.height_m.sample(rd)
    t = c.wall_thickness_m
    hw = width / 2
    rm = stream_rng(seed, "materials")
    rt = stream_rng(seed, "texture")
    lvl = spec.glare_level
    floor_mat = surface_material("floor", spec.floor, rm, corridor_texture(lvl, "floor", rt))
    wall_mat = surface_material("walls", spec.walls, rm, corridor_texture(lvl, "walls", rt))
    ceil_mat = surface_material("ceiling", spec.ceiling, rm, corridor_texture(lvl, "walls", rt))
    rpal = stream_rng(seed, "palette")  # palettes and texture kinds: drawn only where the spec has them
    floor_mat = randomised_surface(floor_mat, spec.floor, rpal)
    wall_mat = randomised_surface(wall_mat, spec.walls, rpal)
    ceil_mat = randomised_surface(ceil_mat, spec.ceiling, rpal)
    params: dict[str, Any] = {"length_m": length, "width_m": width, "height_m": height,
                              "floor": {"specular": floor_mat.specular, "roughness": floor_mat.roughness,
                                        "ir_reflectance": floor_mat.ir_reflectance},
                              "textures": {m.name: {"kind": m.texture.kind, "contrast": m.texture.contrast,
                                                    "tile_m": m.texture.tile_m}
                                           for m in (floor_mat, wall_mat, ceil_mat)}}
    meshes: list[SceneMesh] = []
    x_lo, x_hi, y_lo, y_hi = -t, length + t, -hw - t, hw + t
    floor_corners = np.array([[x_lo, y_lo, 0], [x_hi, y_lo, 0], [x_hi, y_hi, 0], [x_lo, y_hi, 0]])
    meshes.append(SceneMesh("floor", quad_mesh(floor_corners), floor_mat))
    if c.ceiling:
        meshes.append(SceneMesh("ceiling", quad_mesh(np.array([[x_lo, y_lo, height], [x_lo, y_hi, height],
                                                           [x_hi, y_hi, height], [x_hi, y_lo, height]])), ceil_mat))

    # Openings: doors and windows cut the side and end walls.
    ro = stream_rng(seed, "openings")
    holes: dict[str, list[tuple[float, float, float, float]]] = {"left": [], "right": [], "end": []}
    glazed: list[dict[str, Any]] = []  # glass doors and glass walls: a pane goes in each
    for o in spec.openings:
        hole = (o.x_m.sample(ro), o.width_m.sample(ro), 0.0, o.height_m.sample(ro))
        holes[o.side].append(hole)
        if o.glass:
            glazed.append({"side": o.side, "x_m": hole[0], "width_m": hole[1], "top_m": hole[3]})
    windows = []
    for w in spec.windows:
        xc, ww, wh, sill = w.x_m.sample(ro), w.width_m.sample(ro), w.height_m.sample(ro), w.sill_m.sample(ro)
        holes[w.side].append((xc, ww, sill, sill + wh))
        windows.append({"side": w.side, "x_m": xc, "width_m": ww, "sill_m": sill, "top_m": sill + wh})
    params["windows"] = windows
    rdec = stream_rng(seed, "decor")
    generated = random_openings(spec.random_openings, rdec, length, height, holes)
    glazed += [o for o in generated if o["glass"]]
    if generated:
        params["random_openings"] = generated
    meshes.append(SceneMesh("wall_left", wall_with_holes("wall_left", "x", hw, hw + t, -t, length + t, height,
                                                          holes["left"]), wall_mat))
    meshes.append(SceneMesh("wall_right", wall_with_holes("wall_right", "x", -hw - t, -hw, -t, length + t, height,
                                                           holes["right"]), wall_mat))
    if c.end_walls:
        meshes.append(SceneMesh("wall_start", box_mesh("wall_start", (-t, -hw, 0.0), (0.0, hw, height)), wall_mat))
        meshes.append(SceneMesh("wall_end", wall_with_holes("wall_end", "y", length, length + t, -hw, hw, height,
                                                             holes["end"]), wall_mat))
    # A small room behind each door, so that a view through it ends on geometry as it would in a building.
    k = 0
    for side in ("left", "right", "end"):
        for centre, width_d, z0, _ in holes[side]:
            if z0 == 0.0:  # doors start at the floor; windows open onto the sky
                meshes.append(SceneMesh(f"room_{k}", room_behind(side, centre, width_d, hw, t, length, height),
                                        wall_mat))
                k += 1
    meshes += opening_panes(glazed, hw, t, length, height)
    decor, decor_params = decor_meshes(spec.decor, rdec, length, height, hw, holes)
    meshes += decor
    if decor_params:
        params["decor"] = decor_params

    # The free lane the robot drives along: a gentle S-curve kept clear of generated clutter.
    cam = spec.camera
    rp = stream_rng(seed, "path")
    lane_hw = cam.lane_half_width_m
    amp_max = max(0.0, hw - lane_hw - 0.05)
    amp = min(cam.wander_m.sample(rp), amp_max)
    period = float(rp.uniform(0.6, 1.2)) * length
    phase = float(rp.uniform(0.0, 2 * np.pi))
    params["path"] = {"amplitude_m": amp, "period_m": period, "phase_rad": phase}
    placer = Placer(length, width)
    xs_lane = placer.X[:, 0]
    yc = _lane_centre(xs_lane, amp, period, phase)
    placer.taken |= np.abs(placer.Y - yc[:, None]) < lane_hw + 0.05
    for m in decor:  # generated clutter keeps clear of doors and posters
        placer.take(m.mesh, 0.03)

    # Glass: explicit partitions, then generated ones beside the lane.
    rg = stream_rng(seed, "glass")
    glass_params = []
    for i, g in enumerate(spec.glass_partitions):
        sm, gp = glass_slab(f"glass_{i}", g, rg)
        meshes.append(sm)
        placer.take(sm.mesh, 0.1)
        glass_params.append(gp)
    rgl = spec.random_glass
    n_glass = rgl.count.sample(rg)
    k = len(spec.glass_partitions)
    for _ in range(n_glass):
        for _attempt in range(50):
            glen = min(rgl.length_m.sample(rg), length - 1.0)
            gx = float(rg.uniform(0.5 + glen / 2, length - 0.5 - glen / 2)) if length - 1.0 > glen else length / 2
            side = 1.0 if rg.random() < 0.5 else -1.0
            lane_x = (xs_lane >= gx - glen / 2) & (xs_lane <= gx + glen / 2)
            edge = float(np.max(side * yc[lane_x])) if lane_x.any() else 0.0
            thick = rgl.thickness_m.sample(rg)
            gy = side * (edge + lane_hw + 0.12 + thick / 2)
            g = GlassSpec(x_m=Span(gx, gx), y_m=Span(gy, gy), length_m=Span(glen, glen), height_m=rgl.height_m,
                          thickness_m=Span(thick, thick), ior=rgl.ior)
            sm, gp = glass_slab(f"glass_{k}", g, rg)
            if placer.fits(sm.mesh, 0.05, 0.1, width):
                meshes.append(sm)
                placer.take(sm.mesh, 0.1)
                glass_params.append(gp)
                k += 1
                break
    params["glass"] = glass_params

    # Obstacles: explicit ones as given, generated ones beside the lane.
    rob = stream_rng(seed, "obstacles")
    for i, o in enumerate(spec.obstacles):
        name = f"{_KIND_NAMES[o.type]}_{i}"
        mat = surface_material(name, o.surface, rob, corridor_texture(lvl, "obstacle", rt))
        mesh = obstacle_mesh(o, name, rob, height)
        meshes.append(SceneMesh(name, mesh, mat))
        placer.take(mesh, 0.05)
    ro_spec = spec.random_obstacles
    n_obs = ro_spec.count.sample(rob)
    placed = 0
    k = len(spec.obstacles)
    for _ in range(n_obs):
        for _attempt in range(60):
            kind = ro_spec.types[int(rob.integers(len(ro_spec.types)))]
            x = float(rob.uniform(0.8, length - 0.8))
            y = float(rob.uniform(-hw + 0.1, hw - 0.1))
            yaw = float(rob.uniform(-np.pi, np.pi))
            name = f"{_KIND_NAMES[kind]}_{k}"
            if kind == "box":
                sx, sy = ro_spec.box_size_m.sample(rob), ro_spec.box_size_m.sample(rob)
                sz = ro_spec.box_height_m.sample(rob)
                mesh = box_mesh(name, (x - sx / 2, y - sy / 2, 0.0), (x + sx / 2, y + sy / 2, sz), yaw)
                colour = tuple(float(v) for v in rob.uniform(0.2, 0.8, 3))
            elif kind == "cylinder":
                mesh = cylinder_mesh(ro_spec.radius_m.sample(rob), height, x, y)
                colour = (0.7, 0.7, 0.68)
            else:
                mesh = chair_mesh(name, x, y, yaw, 0.45, 0.45, 0.45)
                colour = tuple(float(v) for v in rob.uniform(0.1, 0.6, 3))
            if placer.fits(mesh, 0.05, 0.02, width):
                gloss = float(rob.uniform(0.0, 0.6))
                mat = Material(name, "surface", colour, float(np.mean(colour)), gloss, float(rob.uniform(0.1, 0.6)),
                               texture=corridor_texture(lvl, "obstacle", rt))
                meshes.append(SceneMesh(name, mesh, mat))
                placer.take(mesh, 0.05)
                placed += 1
                k += 1
                break
    params["obstacles_placed"] = placed

    # Tables beside the lane with glass, chrome and opaque things on them.
    rcl = stream_rng(seed, "clutter")
    tables = []
    for i in range(spec.clutter.tables.sample(rcl)):
        for _attempt in range(60):
            tl, tw = spec.clutter.table_size_m.sample(rcl), spec.clutter.table_size_m.sample(rcl)
            th = spec.clutter.table_height_m.sample(rcl)
            x = float(rcl.uniform(0.8, length - 0.8))
            y = float(rcl.uniform(-hw + 0.1, hw - 0.1))
            yaw = float(rcl.choice([0.0, np.pi / 2])) + float(rcl.uniform(-0.15, 0.15))
            top_mat = randomised_surface(surface_material(f"table_{i}", spec.tabletop.top, rcl), spec.tabletop.top, rcl)
            top = box_mesh(f"table_{i}", (x - tl / 2, y - tw / 2, th - 0.03), (x + tl / 2, y + tw / 2, th), yaw)
            if placer.fits(top, 0.05, 0.02, width):  # the top's outline is the table's
                parts, tparams = furnished_table(f"table_{i}", x, y, tl, tw, th, yaw, spec.clutter, rcl, top_mat)
                meshes += parts
                placer.take(parts[0].mesh, 0.05)
                tables.append({"name": f"table_{i}", "x_m": x, "y_m": y, "length_m": tl, "width_m": tw,
                               "height_m": th, **tparams})
                break
    if tables:
        params["tables"] = tables

    lights = lamp_lights(spec, seed, length, height, meshes, params)
    lights += sun_lights(spec, seed, params)
    lights += sky_panels(spec, windows, hw, t, meshes)

    trajectory, stamps = corridor_trajectory(spec, seed, length, amp, period, phase, params)
    solid = np.concatenate([np.asarray(m.mesh.vertices)[:, :2] for m in meshes if m.obstacle])
    bounds = (tuple(float(v) for v in solid.min(axis=0)), tuple(float(v) for v in solid.max(axis=0)))
    return Scene(spec.name, spec.glare_level, meshes, lights, trajectory, stamps, seed, spec, params, bounds)


def corridor_trajectory(spec: SceneSpec, seed: int, length: float, amp: float, period: float, phase: float,
                        params: dict[str, Any]) -> tuple[list[np.ndarray], list[float]]:
    """Camera poses driving along the corridor's lane (with jitter) and their timestamps (s)."""
    cam = spec.camera
    rc = stream_rng(seed, "camera")
    h0, pitch0 = cam.mount_height_m.sample(rc), cam.pitch_down_deg.sample(rc)
    params["camera"] = {"mount_height_m": h0, "pitch_down_deg": pitch0}
    step = cam.speed_m_s / cam.fps
    x_stop = length - cam.stop_margin_m
    if cam.frames is not None:
        n = cam.frames
    else:
        if x_stop <= cam.start_x_m:
            raise SceneError(f"the corridor ({length:.2f} m) is too short for start_x_m + stop_margin_m",
                             key="camera.start_x_m")
        n = math.floor((x_stop - cam.start_x_m) / step) + 1
    x = cam.start_x_m + step * np.arange(n)
    if x[-1] > length - 0.3:
        raise SceneError(f"{n} frames at {cam.speed_m_s:g} m/s drive past the end wall", key="camera.frames")
    rj = stream_rng(seed, "jitter")
    sigma = 0.25 * cam.fps
    y = _lane_centre(x, amp, period, phase) + _smooth_noise(rj, n, cam.jitter_lateral_m, sigma)
    slope = amp * 2 * np.pi / period * np.cos(2 * np.pi * x / period + phase)
    yaw = np.degrees(np.arctan(slope)) + _smooth_noise(rj, n, cam.jitter_yaw_deg, sigma)
    z = h0 + _smooth_noise(rj, n, cam.jitter_height_m, sigma)
    pitch = pitch0 + _smooth_noise(rj, n, cam.jitter_pitch_deg, sigma)
    poses = [robot_camera_pose(float(x[i]), float(y[i]), float(z[i]), float(pitch[i]), float(yaw[i])) for i in range(n)]
    return poses, [k / cam.fps for k in range(n)]


def build_test_layout(spec: SceneSpec, seed: int) -> Scene:
    """'plane', 'mirror_floor' and 'glass_pane': a matte wall ahead of the camera (and a floor / a pane)."""
    tg = spec.target
    cam = spec.camera
    rm = stream_rng(seed, "materials")
    wall_mat = surface_material("wall", spec.walls, rm)
    cx = cam.start_x_m
    rc = stream_rng(seed, "camera")
    h, pitch = cam.mount_height_m.sample(rc), cam.pitch_down_deg.sample(rc)
    has_floor = spec.layout == "mirror_floor" or tg.floor
    # on a floor, walls and panes stand on it; without one they are centred on the camera's height
    # Both are a little off-centre (_OFF_AXIS_M): a face's triangle diagonal through the principal point would
    # line up with a row of pixel rays, and Mitsuba's (non-watertight) ray-triangle test lets a few of those
    # slip through the shared edge.
    z0 = 0.0 if has_floor else h - tg.wall_height_m / 2 + _OFF_AXIS_M[1]
    pz0 = 0.0 if has_floor else h - tg.pane_height_m / 2 + _OFF_AXIS_M[1]
    wall_x = cx + tg.wall_distance_m
    hw = tg.wall_width_m / 2
    y0 = -hw + _OFF_AXIS_M[0]
    meshes = [SceneMesh("wall", box_mesh("wall", (wall_x, y0, z0), (wall_x + 0.1, y0 + 2 * hw, z0 + tg.wall_height_m)),
                        wall_mat)]
    params: dict[str, Any] = {"wall_distance_m": tg.wall_distance_m, "wall_x_m": wall_x,
                              "camera": {"mount_height_m": h, "pitch_down_deg": pitch}}
    if has_floor:
        floor_mat = surface_material("floor", spec.floor, rm)
        if spec.layout == "mirror_floor" and floor_mat.class_name != "mirror":
            raise SceneError(f"'mirror_floor' needs a near-mirror floor (specular > 0, roughness <= "
                             f"{MIRROR_ROUGHNESS_MAX}), got specular {floor_mat.specular:g}, roughness "
                             f"{floor_mat.roughness:g}", key="floor.roughness")
        s = tg.floor_size_m / 2
        x0, x1 = cx - s, wall_x
        corners = np.array([[x0, -s, 0], [x1, -s, 0], [x1, s, 0], [x0, s, 0]])
        meshes.append(SceneMesh("floor", quad_mesh(corners), floor_mat))
        params["floor"] = {"specular": floor_mat.specular, "roughness": floor_mat.roughness}
    if spec.layout == "glass_pane":
        back = wall_x - tg.pane_gap_m
        front = back - tg.pane_thickness_m
        if front <= cx + 0.05:
            raise SceneError(f"the pane ({front:.3f} m) would be behind or at the camera ({cx:.3f} m)",
                             key="target.pane_gap_m")
        ph = tg.pane_width_m / 2
        lo, hi = (front, -ph + _OFF_AXIS_M[0], pz0), (back, ph + _OFF_AXIS_M[0], pz0 + tg.pane_height_m)
        meshes.append(SceneMesh("glass_pane", box_mesh("glass_pane", lo, hi),
                                Material("glass_pane", "glass", (1, 1, 1), 1.0, 1.0, 0.0, tg.pane_ior),
                                cube_to_world=cube_transform(lo, hi)))
        params["pane_front_x_m"] = front
    n = cam.frames or 1
    step = cam.speed_m_s / cam.fps
    xs = cx + step * np.arange(n)
    poses = [robot_camera_pose(float(x), 0.0, h, pitch) for x in xs]
    lights = sun_lights(spec, seed, params)
    bounds = ((cx - 1.0, -min(hw, 4.0)), (wall_x + 0.2, min(hw, 4.0)))
    return Scene(spec.name, spec.glare_level, meshes, lights, poses, [k / cam.fps for k in range(n)], seed,
                 spec, params, bounds)
