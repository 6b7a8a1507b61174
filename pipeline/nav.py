"""Closed-loop navigation stage (Table V last two columns, Table VI): paired scenarios, every method in each.

Trial k of level L runs the scenario of (L, seed_base + k) (pipeline.scenarios: the held-out corridor
``corridor_<L>`` with an obstacle in the way: a box, a pillar, a glass partition with a gap or a narrowing,
placed so that a map that marks nothing collides and the ground truth leaves a way round). Every method
drives the same scenario from the same start to the same goal. The robot (glaresim.nav: differential drive,
0.5 m/s, footprint radius = the costmap's inscribed radius 0.22 m) starts on the corridor's clear lane at
``nav_start_x_m`` facing along it and drives to the lane point ``nav_goal_distance_m`` further on. At each
control step it renders the emulated D435 frame at its current pose (the camera on the robot centre at the
scene rig's mount height and pitch, looking along the robot's heading), folds it into the method's costmap,
replans with A* on the inflated map (unknown cells count as free, as Nav2's ``allow_unknown: true``, unless
``ReproConfig.nav_allow_unknown`` is False: then they are impassable) and
performs an emergency stop when a lethal cell lies within its stopping distance ahead
(glaresim.nav.run_trial). Two controls drive too, without rendering (pipeline.config.NAV_CONTROLS): ``none``
(a map that marks nothing: it must collide) and ``gt`` (the ground truth's inflated map: an oracle).

Reported per trial: the outcome (``reason``: 'goal', 'collision' or 'timeout'; success = goal reached without
collision within the time limit), emergency stops and stops per 10 m driven, path length ratio PLR = distance
driven / length of the A* path on the ground-truth inflated map between the same start and goal, pulled taut by
line-of-sight shortcuts (glaresim.nav.shortcut_path: a robot cutting the staircase's corners scores >= ~1; up to where
it enters the goal tolerance, as the trial does), detour (PLR > NavConfig.detour_ratio, 1.2), time to goal.
Collision = the footprint disc meets a ground-truth occupied cell (not inflated), whatever the method's map
says. Each scenario writes a picture (pipeline.trial_picture): its methods' costmaps over time with the paths.

With ``ReproConfig.glass_gap_scenarios`` each level named there also runs that many extra scenarios of kind
'glass_gap' (scene seeds GLASS_GAP_SEED_BASE + k; a seed whose placement fails is skipped and listed), marked
``glass_gap_extra`` in their result. With ``ReproConfig.glass`` 'drm-glass' drives too, with that glass source.

Each method's trial is cached on its own (``nav/<level>_s<seed>_<method>.json`` and its picture input ``.npz``;
only 'drm' and 'drm-glass' have the reliability source in their key, only 'drm-glass' the glass source), so new
DRM weights drive the DRM trials alone; the
scenario's picture ``nav/<level>_s<seed>.png`` is recomposed from every method's input when one of them changed.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from glaresim.errors import SceneError
from glaresim.frame import Frame
from glaresim.grid import GridSpec
from glaresim.jsonutil import json_ready
from pipeline.config import GLASS_GAP_SEED_BASE, NAV_CONTROLS, ReproConfig
from pipeline.scenarios import SCENARIO_VERSION, ScenarioConfig, footprint_collision, lane_endpoints
from pipeline.stages import Progress, cached_json, content_hash, read_json, write_json
from pipeline.trial_picture import PICTURE_VERSION, RunPicture

__all__ = ["FuserCostmap", "NavResults", "nav_config", "nav_stage", "run_nav_trial", "scenario_config",
           "trial_endpoints"]


class NavResults(dict):
    """{level: [per-scenario result]} of the nav stage, with ``skipped`` {level: [seeds]}: the extra glass_gap seeds
    whose placement failed (``ReproConfig.glass_gap_scenarios``)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.skipped: dict[str, list[int]] = {}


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
        return self.fuser.costs(), self.fuser.spec  # the backend with the method's layers merged in


def nav_config(config: ReproConfig):
    """glaresim.nav.NavConfig of the trials (paper robot: 0.5 m/s; radius = CostmapConfig.inscribed_radius_m;
    ``allow_unknown`` = ``config.nav_allow_unknown``)."""
    from glaresim.config import CostmapConfig
    from glaresim.nav import NavConfig

    return dataclasses.replace(NavConfig(), control_dt_s=config.nav_control_dt_s,
                               time_limit_s=config.nav_time_limit_s,
                               footprint_radius_m=CostmapConfig().inscribed_radius_m,
                               allow_unknown=config.nav_allow_unknown)


def scenario_config(config: ReproConfig, kinds: tuple[str, ...] | None = None) -> ScenarioConfig:
    """The pipeline.scenarios settings of the reproduction's trials (``kinds``: instead of
    ``config.nav_scenario_kinds``, e.g. ('glass_gap',) for the extra glass_gap scenarios)."""
    return ScenarioConfig(start_x_m=config.nav_start_x_m, goal_distance_m=config.nav_goal_distance_m,
                          kinds=tuple(kinds or config.nav_scenario_kinds))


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


def _costmap(method: str, gt, reliability: Callable | None, config: ReproConfig, glass: Callable | None = None):
    """The CostmapLike a method drives on: a Fuser (``glass``: the glass source of 'drm-glass', ignored by the
    others), or a control of NAV_CONTROLS built from the ground truth."""
    from glaresim.costmap import Fuser

    control = NAV_CONTROLS.get(method)
    if control is not None:
        return control.costmap(gt)
    return FuserCostmap(Fuser(method, config.costmap_config(), reliability=reliability, stride=config.costmap_stride,
                              glass=glass))


def _reads(method: str, need: str) -> bool:
    """Whether a method's map reads ``need`` ('rgb': ``Frame.rgb``, DRM-Net's input; 'reliability': the
    reliability source; 'glass': a glass source); a control of NAV_CONTROLS reads none. Frames of the methods
    that do not read RGB are rendered without the RGB camera: 0.66x / 0.83x the time of a corridor_L0 /
    corridor_L2 frame with it at 424x240, 4 spp (measured interleaved in one run on 2 cores)."""
    from glaresim.costmap import get_method

    return method not in NAV_CONTROLS and bool(getattr(get_method(method), f"needs_{need}"))


def _drive(level: str, seed: int, methods: tuple[str, ...], config: ReproConfig,
           reliability: Callable | None, glass: Callable | None = None,
           kinds: tuple[str, ...] | None = None) -> tuple[dict, dict[str, RunPicture]]:
    """Drive the methods through the scenario of (level, seed), rendering each (pose, step) once for all of them;
    (JSON-ready trial with per-method dicts and no picture, {method: its picture input}). ``kinds``: the scenario
    kinds the seed picks from (default ``config.nav_scenario_kinds``)."""
    from types import SimpleNamespace

    from glaresim.frame import robot_camera_pose
    from glaresim.jobs import frame_seed
    from glaresim.nav import RobotState, plan_path, pose_frame, run_trial, shortcut_path
    from glaresim.render.emulator import Emulator
    from glaresim.scene import ground_truth, gt_occupancy
    from pipeline.render import emulator_settings
    from pipeline.scenarios import build_scenario
    from pipeline.trial_picture import SnapshotCostmap, picture_grid

    ncfg = nav_config(config)
    scene, scenario = build_scenario(level, int(seed), scenario_config(config, kinds), ncfg)
    gt = ground_truth(scene, poses=[])  # occupancy and inflated costs (no visibility needed here)
    (x0, y0, yaw0), goal = scenario.start, scenario.goal_xy_m
    ref = plan_path(gt.costs, gt.grid, (x0, y0), goal, ncfg)
    if ref is not None:  # the taut path: a robot cutting the staircase's corners must not score PLR < 1
        ref = shortcut_path(ref, gt.costs, gt.grid)
    ref_len = _length_to_tolerance(ref, goal, ncfg.goal_tolerance_m) if ref is not None else float("nan")
    cam = scene.params["camera"]
    collides = _collision_test(gt)
    emulator = None
    if any(m not in NAV_CONTROLS for m in methods):
        emulator = Emulator(scene, emulator_settings(config, config.nav_width, config.nav_height, config.nav_spp),
                            scene_seed=int(seed))
    pgrid = picture_grid((x0, y0), goal, scene.params["width_m"])
    occ = obstacle = None
    if methods:
        occ = gt_occupancy(scene, pgrid)
        obstacle = gt_occupancy(SimpleNamespace(meshes=[scene.mesh(n) for n in scenario.obstacle_names]), pgrid)
    cache: dict[tuple[bytes, int], Frame] = {}

    out: dict[str, dict] = {}
    pictures: dict[str, RunPicture] = {}
    for method in methods:
        step = [0]
        needs_rgb = _reads(method, "rgb")

        def sense(state, step=step, needs_rgb=needs_rgb) -> Frame:
            pose = robot_camera_pose(state.x_m, state.y_m, cam["mount_height_m"], cam["pitch_down_deg"],
                                     math.degrees(state.yaw_rad))
            key = (np.round(pose, 9).tobytes(), step[0])
            if key not in cache or (needs_rgb and cache[key].rgb is None):
                # the RGB camera only for the methods that read it: depth and IR are the same bytes without it
                cache[key] = emulator.frame(pose, seed=frame_seed(seed, step[0]), frame_index=step[0],
                                            timestamp_s=step[0] * ncfg.control_dt_s, rgb=needs_rgb)
            step[0] += 1
            return cache[key]

        def sense_pose(state, step=step) -> Frame:
            step[0] += 1
            return pose_frame(state, (step[0] - 1) * ncfg.control_dt_s)

        inner = _costmap(method, gt, reliability, config, glass)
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
        pictures[method] = RunPicture.from_snapshots(costmap, res.path_xy_m, occ, obstacle)
    trial = {"level": level, "seed": int(seed), "start": [x0, y0, yaw0], "goal": list(goal),
             "scenario": scenario.to_dict(), "picture": None,
             "gt_path_length_m": ref_len, "gt_path_xy_m": np.round(ref, 4).tolist() if ref is not None else None,
             "methods": out}
    return trial, pictures


def _write_picture(path: Path, trial: dict, pictures: dict[str, RunPicture], config: ReproConfig) -> str:
    """Write the scenario's picture (a row per method, in ``pictures``' order); returns its file name."""
    from pipeline.trial_picture import write_trial_picture

    ncfg = nav_config(config)
    runs = [(m, p, p.path_xy_m, trial["methods"][m]["reason"]) for m, p in pictures.items()]
    first = next(iter(pictures.values()))
    write_trial_picture(path, runs, first.occupied, first.obstacle, tuple(trial["goal"]), ncfg.control_dt_s,
                        ncfg.footprint_radius_m, columns=config.nav_picture_columns,
                        tile_px=config.nav_picture_tile_px)
    return Path(path).name


def run_nav_trial(level: str, seed: int, methods: tuple[str, ...], config: ReproConfig,
                  reliability: Callable | None, picture_path: Path | None = None, glass: Callable | None = None,
                  kinds: tuple[str, ...] | None = None) -> dict:
    """Drive every method through the scenario of (level, seed); JSON-ready per-method dicts.

    Args:
        picture_path: where to write the scenario's picture (pipeline.trial_picture); None = none.
        glass: the glass source of 'drm-glass' (ignored by the other methods).
        kinds: scenario kinds the seed picks from (default ``config.nav_scenario_kinds``).
    """
    trial, pictures = _drive(level, seed, methods, config, reliability, glass, kinds)
    if picture_path is not None and pictures:
        trial["picture"] = _write_picture(Path(picture_path), trial, pictures, config)
    return trial


def _method_key(level: str, seed: int, method: str, sub: dict, reliability_key: str,
                glass_key: str | None = None) -> str:
    """Cache key of one method's trial: the reliability source counts only for the methods reading it ('drm',
    'drm-glass'), the glass source (pipeline.run.glass_key) only for those reading one ('drm-glass'; the other
    methods' keys are as before glass sources existed)."""
    glass = (glass_key,) if _reads(method, "glass") else ()
    return content_hash("nav", level, seed, method, sub, reliability_key if _reads(method, "reliability") else None,
                        *glass)


def _cached_method(json_path: Path, npz_path: Path, key: str) -> tuple[dict, RunPicture] | None:
    """(trial, picture input) of a method cached with ``key``; None when either is missing or stale."""
    from glaresim.errors import DatasetError

    if not (json_path.is_file() and npz_path.is_file()):
        return None
    try:
        trial = read_json(json_path)
    except DatasetError:
        return None
    if not isinstance(trial, dict) or trial.get("hash") != key:
        return None
    picture = RunPicture.load(npz_path, key)
    return None if picture is None else (trial, picture)


TRIAL_VERSION = 2
"""Bumped when what a trial records changes without a config field changing (2: the PLR reference path is the
taut one); part of every trial's cache key."""

_SHARED = ("level", "seed", "start", "goal", "scenario", "picture", "gt_path_length_m", "gt_path_xy_m")
"""The fields of a scenario's result that no method changes (each method's cached trial repeats them)."""


def _nav_scenario(level: str, seed: int, config: ReproConfig, folder: Path, keys: dict[str, str],
                  reliability: Callable | None, glass: Callable | None = None,
                  kinds: tuple[str, ...] | None = None) -> tuple[dict, tuple[str, ...]]:
    """One scenario's result: each method from its cache (``folder/<level>_s<seed>_<method>.json`` and ``.npz``),
    the others driven together in one call, the picture recomposed from every method's input when it is stale;
    (result, the methods driven)."""
    stem = f"{level}_s{seed}"
    paths = {m: (folder / f"{stem}_{m}.json", folder / f"{stem}_{m}.npz") for m in keys}
    cached = {m: _cached_method(*paths[m], keys[m]) for m in keys}
    todo = tuple(m for m, c in cached.items() if c is None)
    if not keys:  # no method: the scenario alone (cheap)
        return json_ready(_drive(level, seed, (), config, reliability, glass, kinds)[0]), todo
    if todo:
        fresh, pictures = _drive(level, seed, todo, config, reliability, glass, kinds)
        for m in todo:
            pictures[m].save(paths[m][1], keys[m])  # the picture input first: a json without it is recomputed
            write_json(paths[m][0], {k: fresh[k] for k in _SHARED if k != "picture"}
                       | {"method": m, "result": fresh["methods"][m], "hash": keys[m]})
            cached[m] = (read_json(paths[m][0]), pictures[m])
    base = cached[next(iter(keys))][0]
    trial = {k: base.get(k) for k in _SHARED} | {"methods": {m: cached[m][0]["result"] for m in keys}}
    trial["picture"] = _picture(folder / f"{stem}.png", trial, {m: cached[m][1] for m in keys}, keys, config)
    return trial, todo


def _picture(path: Path, trial: dict, pictures: dict[str, RunPicture], keys: dict[str, str],
             config: ReproConfig) -> str:
    """The scenario's picture file name, written again unless ``path`` exists and its stamp (``<png>.json``: the
    methods' keys, the picture settings and PICTURE_VERSION) matches."""
    key = content_hash("nav picture", list(keys.items()), config.nav_picture_tile_px, config.nav_picture_columns,
                       PICTURE_VERSION)
    stamp = path.with_name(f"{path.name}.json")
    if not path.is_file():  # deleted since it was stamped: write it again
        stamp.unlink(missing_ok=True)
    return cached_json(stamp, key, lambda: {"picture": _write_picture(path, trial, pictures, config)})[0]["picture"]


def nav_key_fields(config: ReproConfig) -> dict:
    """What every trial's cache key holds besides level, seed, method and (for 'drm') the reliability key.

    The run's ``CostmapConfig`` is among them: the fusion defaults and the map backend drive every map the robot
    plans on, so a change of them must not reuse trials driven with the old ones (at the 'grid' backend it
    hashes as ``CostmapConfig()`` did). ``allow_unknown`` joins them only when False (the trials' planner before
    the field existed allowed unknown cells: their keys are unchanged), ``rgb_direct`` only when set.
    """
    from pipeline.render import preset_fingerprint

    fields = ("nav_width", "nav_height", "nav_spp", "nav_goal_distance_m", "nav_start_x_m", "nav_control_dt_s",
              "nav_time_limit_s", "costmap_stride", "nav_scenario_kinds")
    return {f: getattr(config, f) for f in fields} | {"preset": preset_fingerprint(config),
                                                      "scenario_version": SCENARIO_VERSION,
                                                      "trial_version": TRIAL_VERSION,
                                                      "costmap": config.costmap_config()} | (
        {} if config.nav_allow_unknown else {"allow_unknown": False}) | (
        {} if config.rgb_direct is None else {"rgb_direct": config.rgb_direct})


def nav_stage(config: ReproConfig, out: Path, reliability: Callable | None, reliability_key: str,
              log: Callable[[str], None] | None = None, glass: Callable | None = None,
              glass_key: str | None = None, stage: str = "nav") -> NavResults:
    """All closed-loop trials, cached per method (only the DRM methods depend on the reliability source, only
    'drm-glass' on ``glass_key``), with one picture per scenario ``out/nav/<level>_s<seed>.png``; then the extra
    glass_gap scenarios of ``config.glass_gap_scenarios``; returns {level: [per-scenario result]} (NavResults).
    ``stage``: the label of the progress lines (e.g. 'tsdf nav' for an extra map backend)."""
    levels = config.nav_levels_run
    results = NavResults({lv: [] for lv in levels})
    extras = config.glass_gap_counts
    total = len(levels) * config.nav_trials_per_level + sum(extras.values())
    progress = Progress(stage, total, log)
    sub = nav_key_fields(config)
    methods = config.nav_methods_run
    for k in range(config.nav_trials_per_level):
        seed = config.seed_base + k
        for level in levels:
            keys = {m: _method_key(level, seed, m, sub, reliability_key, glass_key) for m in methods}
            progress.start_item()
            res, driven = _nav_scenario(level, seed, config, out / "nav", keys, reliability, glass)
            results[level].append(res)
            label = f"{level} trial seed {seed} ({(res.get('scenario') or {}).get('kind')})"
            progress.finish_item(label + (f": drove {', '.join(driven)}" if driven else ""), not driven)
    kinds = ("glass_gap",)
    sub_glass = sub | {"nav_scenario_kinds": kinds}
    for level, wanted in extras.items():
        skipped = results.skipped.setdefault(level, [])
        seed, found = GLASS_GAP_SEED_BASE, 0
        while found < wanted and seed < GLASS_GAP_SEED_BASE + 3 * wanted + 5:  # placements rarely fail
            keys = {m: _method_key(level, seed, m, sub_glass, reliability_key, glass_key) for m in methods}
            progress.start_item()
            try:
                res, driven = _nav_scenario(level, seed, config, out / "nav", keys, reliability, glass, kinds)
            except SceneError as err:
                skipped.append(seed)
                if log is not None:
                    log(f"[nav] {level} glass_gap seed {seed} skipped: {err}")
                seed += 1
                continue
            res["glass_gap_extra"] = True
            results[level].append(res)
            found += 1
            progress.finish_item(f"{level} glass_gap seed {seed}" + (f": drove {', '.join(driven)}" if driven else ""),
                                 not driven)
            seed += 1
        if found < wanted and log is not None:
            log(f"[nav] WARNING: {level}: {found} of {wanted} glass_gap scenarios placed (seeds {skipped} failed)")
    return results
