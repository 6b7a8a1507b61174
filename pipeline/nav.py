"""Closed-loop navigation stage (Table V last two columns, Table VI): identical start-goal pairs per method.

Trial k of level L runs in the held-out corridor ``corridor_<L>`` built with scene seed seed_base + k. The
robot (glaresim.nav: differential drive, 0.5 m/s, footprint radius = the costmap's inscribed radius
0.22 m) starts on the corridor's clear lane at ``nav_start_x_m`` facing along it and drives to the lane
point ``nav_goal_distance_m`` further on. At each control step it renders the emulated D435 frame at its
current pose (the camera on the robot centre at the scene rig's mount height and pitch, looking along the
robot's heading), folds it into the method's costmap, replans with A* on the inflated map and performs an
emergency stop when a lethal cell lies within its stopping distance ahead (glaresim.nav.run_trial).

Reported per trial: success (goal reached without collision within the time limit), emergency stops per
10 m driven, path length ratio PLR = distance driven / length of the A* path on the ground-truth inflated
map between the same start and goal (up to where it enters the goal tolerance, as the trial does),
detour (PLR > NavConfig.detour_ratio, 1.2), time to goal.
Collision = the footprint disc meets a ground-truth occupied cell (not inflated).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from glaresim.frame import Frame
from glaresim.grid import GridSpec
from pipeline.config import ReproConfig
from pipeline.stages import Progress, cached_json, content_hash

__all__ = ["FuserCostmap", "nav_config", "nav_stage", "run_nav_trial", "trial_endpoints"]


class FuserCostmap:
    """Adapter of a glaresim.costmap.Fuser to glaresim.nav's CostmapLike (``update`` + ``costs``)."""

    def __init__(self, fuser) -> None:
        self.fuser = fuser
        self.update_ms: list[float] = []

    def update(self, frame: Frame) -> None:
        """Integrate one frame (the method's filter / reliability, then eq. (1))."""
        t = self.fuser.step(frame)
        self.update_ms.append(t["update_ms"] + t["filter_ms"] + t["reliability_ms"])

    def costs(self) -> tuple[np.ndarray, GridSpec]:
        """(Nav2 costs, window) of the current map."""
        return self.fuser.map.costs(), self.fuser.map.spec


def nav_config(config: ReproConfig):
    """glaresim.nav.NavConfig of the trials (paper robot: 0.5 m/s; radius = CostmapConfig.inscribed_radius_m)."""
    from glaresim.config import CostmapConfig
    from glaresim.nav import NavConfig

    return dataclasses.replace(NavConfig(), control_dt_s=config.nav_control_dt_s,
                               time_limit_s=config.nav_time_limit_s,
                               footprint_radius_m=CostmapConfig().inscribed_radius_m)


def _lane_y(scene, x_m: float) -> tuple[float, float]:
    """(y, heading) of the generator's clear lane at x (glaresim.scene.generator: amp sin(2 pi x / P + phi))."""
    p = scene.params["path"]
    amp, period, phase = p["amplitude_m"], p["period_m"], p["phase_rad"]
    y = amp * math.sin(2 * math.pi * x_m / period + phase)
    slope = amp * 2 * math.pi / period * math.cos(2 * math.pi * x_m / period + phase)
    return y, math.atan(slope)


def trial_endpoints(scene, config: ReproConfig) -> tuple[tuple[float, float, float], tuple[float, float]]:
    """((x, y, yaw) start, (x, y) goal) on the scene's lane."""
    x0 = config.nav_start_x_m
    x1 = min(x0 + config.nav_goal_distance_m, scene.params["length_m"] - 1.0)
    y0, yaw0 = _lane_y(scene, x0)
    y1, _ = _lane_y(scene, x1)
    return (x0, y0, yaw0), (x1, y1)


def _collision_test(gt) -> Callable[[float, float], bool]:
    """True when the footprint disc centred at (x, y) meets an occupied ground-truth cell."""
    from scipy import ndimage

    from glaresim.config import CostmapConfig

    r = CostmapConfig().inscribed_radius_m
    res = gt.grid.resolution_m
    dist_m = ndimage.distance_transform_edt(~gt.occupied) * res  # cell centre to nearest occupied centre

    def collides(x: float, y: float) -> bool:
        ij = gt.grid.cell_of(np.array([[x, y]]))
        if not gt.grid.inside(ij)[0]:
            return True
        return bool(dist_m[ij[0, 0], ij[0, 1]] < r - 0.5 * res)

    return collides


def _length_to_tolerance(path_xy_m: np.ndarray, goal_xy_m: tuple[float, float], tolerance_m: float) -> float:
    """Length of a polyline up to where it first comes within ``tolerance_m`` of the goal (where a trial
    ends), metres: the reference a driven distance is compared with."""
    from glaresim.nav import path_length_m

    d = np.hypot(path_xy_m[:, 0] - goal_xy_m[0], path_xy_m[:, 1] - goal_xy_m[1])
    inside = np.flatnonzero(d <= tolerance_m)
    if inside.size == 0 or inside[0] == 0:
        return path_length_m(path_xy_m)
    k = int(inside[0])
    a, b = path_xy_m[k - 1], path_xy_m[k]
    # the point on segment a-b at distance tolerance_m from the goal (d(a) > tol >= d(b))
    ab, ag = b - a, np.asarray(goal_xy_m) - a
    qa, qb, qc = ab @ ab, -2 * (ab @ ag), ag @ ag - tolerance_m ** 2
    t = (-qb - math.sqrt(max(qb * qb - 4 * qa * qc, 0.0))) / (2 * qa)
    return path_length_m(path_xy_m[:k]) + float(np.clip(t, 0.0, 1.0)) * math.sqrt(qa)


def run_nav_trial(level: str, seed: int, methods: tuple[str, ...], config: ReproConfig,
                  reliability: Callable | None) -> dict:
    """Drive every method from the same start to the same goal in one corridor; JSON-ready per-method dicts."""
    from glaresim.costmap import Fuser
    from glaresim.frame import robot_camera_pose
    from glaresim.jobs import frame_seed
    from glaresim.nav import RobotState, plan_path, run_trial
    from glaresim.render.emulator import Emulator
    from glaresim.scene import build, ground_truth, load_spec
    from pipeline.render import emulator_settings

    scene = build(load_spec(config.spec_of(level)), int(seed))
    emulator = Emulator(scene, emulator_settings(config, config.nav_width, config.nav_height, config.nav_spp),
                        scene_seed=int(seed))
    gt = ground_truth(scene)
    ncfg = nav_config(config)
    (x0, y0, yaw0), goal = trial_endpoints(scene, config)
    ref = plan_path(gt.costs, gt.grid, (x0, y0), goal, ncfg)
    ref_len = _length_to_tolerance(ref, goal, ncfg.goal_tolerance_m) if ref is not None else float("nan")
    cam = scene.params["camera"]
    collides = _collision_test(gt)
    cache: dict[tuple[bytes, int], Frame] = {}

    out: dict[str, dict] = {}
    for method in methods:
        step = [0]

        def sense(state, step=step) -> Frame:
            pose = robot_camera_pose(state.x_m, state.y_m, cam["mount_height_m"], cam["pitch_down_deg"],
                                     math.degrees(state.yaw_rad))
            key = (np.round(pose, 9).tobytes(), step[0])
            if key not in cache:
                cache[key] = emulator.frame(pose, seed=frame_seed(seed, step[0]), frame_index=step[0],
                                            timestamp_s=step[0] * ncfg.control_dt_s)
            step[0] += 1
            return cache[key]

        fuser = Fuser(method, reliability=reliability if method == "drm" else None, stride=config.costmap_stride)
        costmap = FuserCostmap(fuser)
        res = run_trial(RobotState(x0, y0, yaw0), goal, sense, costmap, collides, ncfg)
        dist = res.distance_m
        plr = dist / ref_len if res.success and ref_len > 0 else float("nan")
        out[method] = {
            "success": bool(res.success), "reason": res.reason, "time_s": float(res.time_s),
            "distance_m": float(dist), "emergency_stops": int(res.emergency_stops),
            "stops_per_10m": float(res.stops_per_10m()) if dist > 0 else float("nan"),
            "PLR": float(plr), "detour": bool(res.success and plr > ncfg.detour_ratio),
            "time_to_goal_s": float(res.time_s) if res.success else float("nan"),
            "no_path_steps": int(res.extra.get("no_path_steps", 0)), "steps": int(step[0]),
            "costmap_ms_mean": float(np.mean(costmap.update_ms)) if costmap.update_ms else float("nan"),
            "path_xy_m": np.round(res.path_xy_m, 4).tolist(),
        }
    return {"level": level, "seed": int(seed), "start": [x0, y0, yaw0], "goal": list(goal),
            "gt_path_length_m": ref_len, "gt_path_xy_m": np.round(ref, 4).tolist() if ref is not None else None,
            "methods": out}


def nav_stage(config: ReproConfig, out: Path, reliability: Callable | None, reliability_key: str,
              log: Callable[[str], None] | None = None) -> dict[str, list[dict]]:
    """All closed-loop trials (cached per trial); returns {level: [per-trial result]}."""
    results: dict[str, list[dict]] = {lv: [] for lv in config.levels}
    total = len(config.levels) * config.nav_trials_per_level
    progress = Progress("nav", total, log)
    fields = ("preset", "nav_methods", "nav_width", "nav_height", "nav_spp", "nav_goal_distance_m", "nav_start_x_m",
              "nav_control_dt_s", "nav_time_limit_s", "costmap_stride")
    from pipeline.render import preset_fingerprint

    sub = {f: getattr(config, f) for f in fields} | {"preset": preset_fingerprint(config)}
    for k in range(config.nav_trials_per_level):
        seed = config.seed_base + k
        for level in config.levels:
            key = content_hash("nav", level, seed, sub, reliability_key)
            progress.start_item()
            res, reused = cached_json(out / "nav" / f"{level}_s{seed}.json", key,
                                      lambda level=level, seed=seed: run_nav_trial(level, seed, config.nav_methods,
                                                                                   config, reliability))
            results[level].append(res)
            progress.finish_item(f"{level} trial seed {seed}", reused)
    return results
