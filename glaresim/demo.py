"""The README's first job: one small frame of a built-in room, its depth and its occupancy grid.

The room (world frame, x forward, y left, z up, floor at z = 0): a floor, a wall 3 m ahead and a 0.4 m
box 1.5 m ahead. Each step is the project's real one where it exists.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from glaresim.config import CostmapConfig
from glaresim.frame import Frame, Intrinsics
from glaresim.grid import GridSpec, inflate, occupancy_from_points

__all__ = ["DemoResult", "demo_room", "robot_camera_pose", "run_demo"]

WALL_X_M = 3.0
BOX_CENTRE_M = (1.5, 0.0, 0.2)
BOX_SIZE_M = 0.4


def robot_camera_pose(
    x_m: float, y_m: float, height_m: float, pitch_down_deg: float, yaw_deg: float = 0.0
) -> np.ndarray:
    """T_world_from_camera of an optical frame on a robot at (x, y) looking along yaw, pitched down.

    Returns:
        (4, 4) float64 pose.
    """
    # Optical axes in the world for yaw = pitch = 0: x_cam = -y_world, y_cam = -z_world, z_cam = +x_world.
    base = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    p = math.radians(pitch_down_deg)
    pitch = np.array([[math.cos(p), 0.0, math.sin(p)], [0.0, 1.0, 0.0], [-math.sin(p), 0.0, math.cos(p)]])
    y = math.radians(yaw_deg)
    yaw = np.array([[math.cos(y), -math.sin(y), 0.0], [math.sin(y), math.cos(y), 0.0], [0.0, 0.0, 1.0]])
    T = np.eye(4)
    T[:3, :3] = yaw @ pitch @ base
    T[:3, 3] = (x_m, y_m, height_m)
    return T


def demo_room(mi: Any) -> dict:
    """Mitsuba scene dict of the demo room (lit by a constant environment)."""
    T = mi.ScalarTransform4f
    matte = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.6, 0.6, 0.6]}}
    return {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": 4},
        "floor": {
            "type": "rectangle", "to_world": T().translate([2.0, 0.0, 0.0]).scale([4.0, 4.0, 1.0]), "bsdf": matte
        },
        "wall": {
            "type": "rectangle",
            "to_world": T().translate([WALL_X_M, 0.0, 1.5]).rotate([0, 1, 0], -90).scale([1.5, 4.0, 1.0]),
            "bsdf": matte,
        },
        "box": {
            "type": "cube",
            "to_world": T().translate(list(BOX_CENTRE_M)).scale(BOX_SIZE_M / 2),
            "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.8, 0.3, 0.2]}},
        },
        "light": {"type": "constant", "radiance": {"type": "rgb", "value": [1.0, 1.0, 1.0]}},
    }


@dataclass(frozen=True)
class DemoResult:
    """What the demo computed and where it wrote it."""

    frame: Frame
    occupied: np.ndarray
    grid: GridSpec
    summary: dict
    out_dir: Path


def run_demo(out_dir: Path, width: int = 160, height: int = 96, spp: int = 8) -> DemoResult:
    """Render the demo room, build a Frame from its exact depth, project it to a grid and write outputs.

    Writes ``image.png`` (the rendered view), ``depth.png``, ``occupancy.png`` and ``summary.json``.
    """
    import cv2

    from glaresim.render.backend import setup_mitsuba
    from glaresim.render.gt import cast_ground_truth

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    setup = setup_mitsuba("rgb")
    mi = setup.mi
    scene_dict = demo_room(mi)
    intr = Intrinsics.from_hfov(width, height, 87.0)
    T = robot_camera_pose(0.0, 0.0, 0.35, 10.0)
    # Mitsuba's camera looks along +z with +x to the left; the optical frame has +x to the right.
    to_world = mi.ScalarTransform4f(T @ np.diag([-1.0, -1.0, 1.0, 1.0]))
    scene_dict["sensor"] = {
        "type": "perspective", "fov": intr.hfov_deg, "fov_axis": "x", "to_world": to_world,
        "film": {"type": "hdrfilm", "width": width, "height": height, "pixel_format": "rgb"},
        "sampler": {"type": "independent", "sample_count": spp, "seed": 0},
    }
    scene = mi.load_dict(scene_dict)
    image = np.clip(np.array(mi.render(scene, seed=0)), 0.0, 1.0)
    gt = cast_ground_truth(scene, intr, T)
    frame = Frame(depth_m=gt.depth_m, intrinsics=intr, T_world_from_camera=T, depth_gt_m=gt.depth_m,
                  rgb=(image * 255 + 0.5).astype(np.uint8), meta={"scene": "demo_room", "variant": setup.variant})

    config = CostmapConfig()
    grid = GridSpec.centred((T[0, 3], T[1, 3]), config)
    pts = frame.points_world()[frame.valid]
    occupied = occupancy_from_points(pts, grid, config)
    costs = inflate(occupied, grid.resolution_m, config)

    cv2.imwrite(str(out_dir / "image.png"), cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
    depth_vis = (np.clip(frame.depth_m / 5.0, 0, 1) * 255).astype(np.uint8)
    cv2.imwrite(str(out_dir / "depth.png"), cv2.applyColorMap(depth_vis, cv2.COLORMAP_TURBO))
    # Top-down as seen from above: world x up the image, world y to the left.
    top = costs[::-1, ::-1]
    big = cv2.resize(255 - top, None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST)
    cv2.imwrite(str(out_dir / "occupancy.png"), big)
    occ_ij = np.argwhere(occupied)
    xs, _ = grid.centres_xy_m()
    summary = {
        "scene": "demo_room",
        "mitsuba_variant": setup.variant,
        "llvm": setup.llvm.describe(),
        "width": width,
        "height": height,
        "depth_at_centre_m": float(frame.depth_m[height // 2, width // 2]),
        "valid_fraction": float(frame.valid.mean()),
        "occupied_cells": int(occupied.sum()),
        "nearest_occupied_x_m": float(xs[occ_ij[:, 0]].min()) if len(occ_ij) else None,
        "lethal_cells": int((costs == 254).sum()),
        "grid_cells": list(grid.shape),
        "resolution_m": grid.resolution_m,
    }
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return DemoResult(frame, occupied, grid, summary, out_dir)
