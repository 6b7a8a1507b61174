"""Closed-loop navigation stage (Table V last two columns, Table VI): paired scenarios, every method in each.

Trial k of level L runs the scenario of (L, seed_base + k) (pipeline.scenarios: the held-out corridor
``corridor_<L>`` with an obstacle in the way: a box, a pillar, a glass partition with a gap or a narrowing,
placed so that a map that marks nothing collides and the ground truth leaves a way round). Every method
drives the same scenario from the same start to the same goal. The robot (glaresim.nav: differential drive,
0.5 m/s, footprint radius = the costmap's inscribed radius 0.22 m) starts on the corridor's clear lane at
``nav_start_x_m`` facing along it and drives to the lane point ``nav_goal_distance_m`` further on. At each
control step it renders the emulated D435 frame at its current pose (the camera on the robot centre at the
scene rig's mount height and pitch, looking along the robot's heading), folds it into the method's costmap,
replans with A* on the inflated map (unknown cells count as free, as Nav2's ``allow_unknown: true``) and
performs an emergency stop when a lethal cell lies within its stopping distance ahead
(glaresim.nav.run_trial). Two controls drive too, without rendering (pipeline.config.NAV_CONTROLS): ``none``
(a map that marks nothing: it must collide) and ``gt`` (the ground truth's inflated map: an oracle).

Reported per trial: the outcome (``reason``: 'goal', 'collision' or 'timeout'; success = goal reached without
collision within the time limit), emergency stops and stops per 10 m driven, path length ratio PLR = distance
driven / length of the A* path on the ground-truth inflated map between the same start and goal (up to where
it enters the goal tolerance, as the trial does), detour (PLR > NavConfig.detour_ratio, 1.2), time to goal.
Collision = the footprint disc meets a ground-truth occupied cell (not inflated), whatever the method's map
says. Each scenario writes a picture (pipeline.trial_picture): its methods' costmaps over time with the paths.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from glaresim.frame import Frame
from glaresim.grid import GridSpec
from pipeline.config import NAV_CONTROLS, ReproConfig
from pipeline.scenarios import SCENARIO_VERSION, ScenarioConfig, footprint_collision, lane_endpoints
from pipeline.stages import Progress, cached_json, content_hash

__all__ = ["FuserCostmap", "nav_config", "nav_stage", "run_nav_trial", "scenario_config", "trial_endpoints"]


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


def scenario_config(config: ReproConfig) -> ScenarioConfig:
    """The pipeline.scenarios settings of the reproduction's trials."""
    return ScenarioConfig(start_x_m=config.nav_start_x_m, goal_distance_m=config.nav_goal_distance_m,
                          kinds=tuple(config.nav_scenario_kinds))


def trial_endpoints(scene, config: ReproConfig) -> tuple[tuple[float, float, float], tuple[float, float]]:
    """((x, y, yaw) start, (x, y) goal) on the scene's lane (pipeline.scenarios.lane_endpoints)."""
    return lane_endpoints(scene, config.nav_start_x_m, config.nav_goal_distance_m)


def _collision_test(gt) -> Callable[[float, float], bool]:
    """True when the footprint disc (the inscribed radius) centred at (x, y) meets an occupied ground-truth cell."""
    from glaresim.config import CostmapConfig

    return footprint_collision(gt.occupied, gt.grid, CostmapConfig().inscribed_radius_m)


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


def _costmap(method: str, gt, reliability: Callable | None, config: ReproConfig):
    """The CostmapLike a method drives on: a Fuser, or a control ('none' empty, 'gt' the ground truth's costs)."""
    from glaresim.costmap import Fuser
    from glaresim.nav import EmptyCostmap, StaticCostmap

    if method == "none":
        return EmptyCostmap()
    if method == "gt":
        return StaticCostmap(gt.costs, gt.grid)
    return FuserCostmap(Fuser(method, reliability=reliability if method == "drm" else None,
                              stride=config.costmap_stride))


def run_nav_trial(level: str, seed: int, methods: tuple[str, ...], config: ReproConfig,
                  reliability: Callable | None, picture_path: Path | None = None) -> dict:
    """Drive every method through the scenario of (level, seed); JSON-ready per-method dicts.

    Args:
        picture_path: where to write the scenario's picture (pipeline.trial_picture); None = none.
    """
    from types import SimpleNamespace

    from glaresim.frame import robot_camera_pose
    from glaresim.jobs import frame_seed
    from glaresim.nav import RobotState, plan_path, pose_frame, run_trial
    from glaresim.render.emulator import Emulator
    from glaresim.scene import ground_truth, gt_occupancy
    from pipeline.render import emulator_settings
    from pipeline.scenarios import build_scenario
    from pipeline.trial_picture import SnapshotCostmap, picture_grid, write_trial_picture

    ncfg = nav_config(config)
    scene, scenario = build_scenario(level, int(seed), scenario_config(config), ncfg)
    gt = ground_truth(scene, poses=[])  # occupancy and inflated costs (no visibility needed here)
    (x0, y0, yaw0), goal = scenario.start, scenario.goal_xy_m
    ref = plan_path(gt.costs, gt.grid, (x0, y0), goal, ncfg)
    ref_len = _length_to_tolerance(ref, goal, ncfg.goal_tolerance_m) if ref is not None else float("nan")
    cam = scene.params["camera"]
    collides = _collision_test(gt)
    emulator = None
    if any(m not in NAV_CONTROLS for m in methods):
        emulator = Emulator(scene, emulator_settings(config, config.nav_width, config.nav_height, config.nav_spp),
                            scene_seed=int(seed))
    pgrid = picture_grid((x0, y0), goal, scene.params["width_m"])
    cache: dict[tuple[bytes, int], Frame] = {}

    out: dict[str, dict] = {}
    runs = []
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

        def sense_pose(state, step=step) -> Frame:
            step[0] += 1
            return pose_frame(state, (step[0] - 1) * ncfg.control_dt_s)

        inner = _costmap(method, gt, reliability, config)
        costmap = SnapshotCostmap(inner, pgrid)
        res = run_trial(RobotState(x0, y0, yaw0), goal, sense_pose if method in NAV_CONTROLS else sense, costmap,
                        collides, ncfg)
        dist = res.distance_m
        plr = dist / ref_len if res.success and ref_len > 0 else float("nan")
        update_ms = getattr(inner, "update_ms", [])
        out[method] = {
            "success": bool(res.success), "reason": res.reason, "collision": res.reason == "collision",
            "timeout": res.reason == "timeout", "estop": res.emergency_stops > 0, "time_s": float(res.time_s),
            "distance_m": float(dist), "emergency_stops": int(res.emergency_stops),
            "stops_per_10m": float(res.stops_per_10m()) if dist > 0 else float("nan"),
            "PLR": float(plr), "detour": bool(res.success and plr > ncfg.detour_ratio),
            "time_to_goal_s": float(res.time_s) if res.success else float("nan"),
            "no_path_steps": int(res.extra.get("no_path_steps", 0)), "steps": int(step[0]),
            "costmap_ms_mean": float(np.mean(update_ms)) if update_ms else float("nan"),
            "path_xy_m": np.round(res.path_xy_m, 4).tolist(),
        }
        runs.append((method, costmap, res.path_xy_m, res.reason))
    picture = None
    if picture_path is not None and runs:
        occ = gt_occupancy(scene, pgrid)
        obstacle = gt_occupancy(SimpleNamespace(meshes=[scene.mesh(n) for n in scenario.obstacle_names]), pgrid)
        write_trial_picture(picture_path, runs, occ, obstacle, goal, ncfg.control_dt_s, ncfg.footprint_radius_m,
                            columns=config.nav_picture_columns, tile_px=config.nav_picture_tile_px)
        picture = Path(picture_path).name
    return {"level": level, "seed": int(seed), "start": [x0, y0, yaw0], "goal": list(goal),
            "scenario": scenario.to_dict(), "picture": picture,
            "gt_path_length_m": ref_len, "gt_path_xy_m": np.round(ref, 4).tolist() if ref is not None else None,
            "methods": out}


def nav_stage(config: ReproConfig, out: Path, reliability: Callable | None, reliability_key: str,
              log: Callable[[str], None] | None = None) -> dict[str, list[dict]]:
    """All closed-loop trials (cached per scenario, with its picture ``out/nav/<level>_s<seed>.png``);
    returns {level: [per-scenario result]}."""
    results: dict[str, list[dict]] = {lv: [] for lv in config.levels}
    total = len(config.levels) * config.nav_trials_per_level
    progress = Progress("nav", total, log)
    fields = ("preset", "nav_methods", "nav_width", "nav_height", "nav_spp", "nav_goal_distance_m", "nav_start_x_m",
              "nav_control_dt_s", "nav_time_limit_s", "costmap_stride", "nav_scenario_kinds",
              "nav_picture_tile_px", "nav_picture_columns")
    from pipeline.render import preset_fingerprint

    sub = {f: getattr(config, f) for f in fields} | {"preset": preset_fingerprint(config),
                                                     "scenario_version": SCENARIO_VERSION}
    for k in range(config.nav_trials_per_level):
        seed = config.seed_base + k
        for level in config.levels:
            key = content_hash("nav", level, seed, sub, reliability_key)
            progress.start_item()
            path, picture = out / "nav" / f"{level}_s{seed}.json", out / "nav" / f"{level}_s{seed}.png"

            def compute(level=level, seed=seed, picture=picture) -> dict:
                return run_nav_trial(level, seed, config.nav_methods, config, reliability, picture)

            res, reused = cached_json(path, key, compute)
            if reused and not picture.is_file():  # a result without its picture is recomputed
                path.unlink()
                res, reused = cached_json(path, key, compute)
            results[level].append(res)
            progress.finish_item(f"{level} trial seed {seed} ({(res.get('scenario') or {}).get('kind')})", reused)
    return results
