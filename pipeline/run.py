"""The stage chain: render held-out scenes -> every method -> metrics -> nav -> (the same on each extra map
backend) -> Table IV's renders and figures -> runtime -> tables, figures.

``reproduce(config, out)`` runs it (resumable: each unit's output is cached under ``out`` with the hash of
its inputs) and writes ``results.json``, ``tables.md``, ``fig3.png``, ``fig4.png``, ``README.md`` and one
picture per navigation scenario, ``nav/<level>_s<seed>.png``.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable
from pathlib import Path

from glaresim.dataset.format import atomic_write_bytes
from pipeline.config import GLASS_ORACLE, ReproConfig
from pipeline.stages import write_json

__all__ = ["glass_key", "reliability_key", "reproduce"]


def reliability_key(config: ReproConfig) -> str:
    """What identifies the reliability source in the cache keys: 'oracle' or the weight file's sha256."""
    if config.reliability == "oracle":
        return "oracle"
    from glaresim.drm import default_model_path
    from glaresim.drm.weights import file_sha256
    from glaresim.errors import ModelError

    path = Path(config.model_path) if config.model_path else default_model_path()
    if not path.is_file():
        raise ModelError("DRM weights not found (train and ship them, pass --model, or use --reliability oracle "
                         "for development)", path=path)
    return f"drm:{file_sha256(path)}"


def glass_key(config: ReproConfig) -> str | None:
    """What identifies the glass source in the cache keys of the methods that read it ('drm-glass'): None without
    ``config.glass``, 'gt' for the oracle, else 'glass:' + the weight file's sha256.

    Raises:
        ModelError: the weight file does not exist (naming it).
    """
    from pipeline.fuse import glass_path

    if config.glass is None or config.glass == GLASS_ORACLE:
        return config.glass
    from glaresim.drm.weights import file_sha256
    from glaresim.errors import ModelError

    path = glass_path(config)
    if not path.is_file():
        raise ModelError("glass-head weights not found (train them with glaresim drm glass-train, or set glass to "
                         "'gt' for the oracle)", path=path, key="glass")
    return f"glass:{file_sha256(path)}"


def reproduce(config: ReproConfig, out: str | Path, log: Callable[[str], None] | None = None,
              command: str | None = None, cache: str | Path | None = None) -> dict:
    """Run every stage into ``out``; returns the results dict written to ``out/results.json``.

    Args:
        config: sizes and settings.
        out: results folder (results.json, tables.md, fig3.png, fig4.png, README.md).
        cache: folder of the stage caches (renders/, costmap/, nav/, runtime/); default ``out/cache``.
            Keep it outside a folder that is committed: the renders are large.
        log: receives progress lines (stage, item, ETA); None = silent.
        command: the command line, recorded in results.json and README.md.
    """
    from glaresim.jobs import EMULATOR_REVISION
    from pipeline.figures import figure3, figure4
    from pipeline.fuse import fuse_stage, glass_source, reliability_source
    from pipeline.nav import nav_stage
    from pipeline.render import render_sequences, render_table4_sequences, table4_render_config
    from pipeline.report import git_commit, machine_info, write_readme
    from pipeline.runtime import runtime_stage
    from pipeline.sensor import sensor_stage
    from pipeline.tables import (
        acceptance_check,
        aggregate,
        aggregate_by_kind,
        aggregate_table4,
        nav_checks,
        render_tables,
        targets_check,
        too_easy_levels,
    )

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    work = Path(cache) if cache is not None else out / "cache"
    work.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    seconds: dict[str, float] = {}
    rel_key = reliability_key(config)
    source, source_text = reliability_source(config)
    g_key = glass_key(config)
    glass, glass_text = glass_source(config)

    def timed(name: str, fn: Callable[[], object]) -> object:
        t0 = time.perf_counter()
        value = fn()
        seconds[name] = time.perf_counter() - t0
        if log is not None:
            log(f"[{name}] done in {seconds[name]:.1f} s")
        return value

    folders = timed("render", lambda: render_sequences(config, work, log))
    fuse = timed("costmap", lambda: fuse_stage(config, folders, work, source, rel_key, log, glass, g_key))
    nav = timed("nav", lambda: nav_stage(config, work, source, rel_key, log, glass, g_key))
    extra: dict[str, tuple[dict, dict]] = {}
    for backend in config.extra_maps:  # the same renders and scenarios on another map backend, its own caches
        sub, sub_work = config.on_map(backend), work / backend
        fuse_b = timed(f"{backend} costmap",
                       lambda sub=sub, sub_work=sub_work, b=backend: fuse_stage(
                           sub, folders, sub_work, source, rel_key, log, glass, g_key, stage=f"{b} costmap"))
        nav_b = timed(f"{backend} nav",
                      lambda sub=sub, sub_work=sub_work, b=backend: nav_stage(
                          sub, sub_work, source, rel_key, log, glass, g_key, stage=f"{b} nav"))
        extra[backend] = (fuse_b, nav_b)
    sensor = {}
    if config.table4_sequences:
        t4_folders = timed("table4 render", lambda: render_table4_sequences(config, work, log))
        sensor = timed("table4", lambda: sensor_stage(config, t4_folders, work, source, rel_key, log))
    runtime = timed("runtime", lambda: runtime_stage(config, work, rel_key))

    results = aggregate(fuse, nav)
    for backend, (fuse_b, nav_b) in extra.items():
        results[backend] = aggregate(fuse_b, nav_b)
    _label_glass_rows(results, config)
    if sensor:
        results["table4"] = aggregate_table4(sensor)
    pictures = _copy_nav_pictures(nav, work / "nav", out / "nav")
    too_easy = too_easy_levels(results)
    if too_easy and log is not None:
        log(f"[nav] WARNING: scenario set too easy at {', '.join(too_easy)}: the control that marks nothing did not "
            "collide in most trials")
    meta = {
        "command": command, "git_commit": git_commit(), "emulator_revision": EMULATOR_REVISION,
        "machine": machine_info(), "config": config.to_dict(), "map": config.map,
        "reliability": source_text, "reliability_key": rel_key, "runtime": runtime,
        "seeds": [config.seed_base + k for k in range(config.sequences_per_level)],
        "nav_seeds": [config.seed_base + k for k in range(config.nav_trials_per_level)],
        "nav_levels": list(config.nav_levels_run),
        "glass": glass_text, "glass_key": g_key, "methods": list(config.methods_run),
        "nav_methods": list(config.nav_methods_run),
        "nav": {"allow_unknown": config.nav_allow_unknown,
                "unknown_cells": ("free to the planner (Nav2 allow_unknown: true)" if config.nav_allow_unknown else
                                  "impassable to the planner (Nav2 allow_unknown: false)")},
        "glass_gap_seeds": {lv: [t["seed"] for t in trials if t.get("glass_gap_extra")]
                            for lv, trials in nav.items() if any(t.get("glass_gap_extra") for t in trials)},
        "glass_gap_skipped": {lv: seeds for lv, seeds in nav.skipped.items() if seeds},
        "nav_by_kind": aggregate_by_kind(nav),
        "nav_pictures": pictures, "nav_checks": nav_checks(results), "nav_too_easy_levels": too_easy,
        "stage_seconds": seconds, "maps": [config.map, *config.extra_maps],
        "extra_map_nav_methods": {b: list(config.on_map(b).nav_methods_run) for b in config.extra_maps},
        "frames": _frame_counts(config, nav, {b: v[1] for b, v in extra.items()}),
    }
    if config.table4_sequences:
        rcfg = table4_render_config(config)
        meta["table4"] = {"resolution": [config.table4_width, config.table4_height], "spp": config.table4_spp,
                          "sequences": config.table4_sequences, "frames": config.table4_frames,
                          "reference_renders": config.table4_reference_renders, "range_m": config.table4_range_m,
                          "baseline_m": float(rcfg.emulator.sensor.baseline_m),
                          "seeds": [config.seed_base + k for k in range(config.table4_sequences)]}
    figures = {}
    figures["fig3"] = str(figure3(results, out / "fig3.png").name)
    # Fig. 4 shows a trial of the configured kinds (the extra glass_gap scenarios are placed with other kinds)
    regular = {lv: [t for t in trials if not t.get("glass_gap_extra")] for lv, trials in nav.items()}
    l2 = regular.get("L2") or next((v for v in regular.values() if v), [])
    if l2:
        figures["fig4"] = str(figure4(l2[0], out / "fig4.png", config=config).name)
    meta["figures"] = figures
    meta["acceptance"] = acceptance_check(results, tuple(config.extra_maps))
    meta["targets"] = targets_check(results)
    meta["wall_time_s"] = time.perf_counter() - t_start
    tables_md = render_tables(results, meta)
    atomic_write_bytes(out / "tables.md", tables_md.encode())
    payload = {**results, "meta": meta}
    write_json(out / "results.json", payload)
    write_readme(out / "README.md", meta, tables_md, results)
    return payload


def _label_glass_rows(results: dict, config: ReproConfig) -> None:
    """Mark every row of a method that needs a glass source with ``glass_source`` (``config.glass``: 'gt' = the
    oracle), so no table presents the oracle's rows as a learned head's."""
    from pipeline.config import GLASS_METHODS

    if config.glass is None:
        return
    for block in [results, *(results.get(b) or {} for b in config.extra_maps)]:
        for level in config.levels:
            for m in GLASS_METHODS:
                row = (block.get(level) or {}).get(m)
                if row is not None:
                    row["glass_source"] = config.glass


def _frame_counts(config: ReproConfig, nav: dict, extra_nav: dict[str, dict]) -> dict:
    """Frames this run's stages cover (rendered now or read from the caches): the costmap sequences, the Table IV
    sequences, and the closed loop's sensed steps of the methods that render (the controls do not; methods of one
    scenario share a render only where their poses coincide, so this is an upper bound of the nav renders)."""
    from pipeline.config import NAV_CONTROLS

    def steps(results: dict) -> int:
        return int(sum(r.get("steps", 0) for trials in results.values() for t in trials
                       for m, r in t["methods"].items() if m not in NAV_CONTROLS))

    levels = len(config.levels)
    return {"sequences": levels * config.sequences_per_level * config.frames_per_sequence,
            "table4": levels * config.table4_sequences * config.table4_frames,
            "nav_steps": steps(nav), **{f"{b}_nav_steps": steps(v) for b, v in extra_nav.items()}}


def _copy_nav_pictures(nav: dict[str, list[dict]], src: Path, dst: Path) -> dict[str, list[dict]]:
    """Copy each scenario's picture from the cache into the results folder; {level: [{seed, kind, file}]} with
    ``file`` relative to the results folder (None when the trial wrote none)."""
    out: dict[str, list[dict]] = {}
    for level, trials in nav.items():
        for t in trials:
            name = t.get("picture")
            rel = None
            if name:
                dst.mkdir(parents=True, exist_ok=True)
                if (src / name).resolve() != (dst / name).resolve():
                    shutil.copyfile(src / name, dst / name)
                rel = f"{dst.name}/{name}"
            out.setdefault(level, []).append({"seed": t["seed"], "kind": (t.get("scenario") or {}).get("kind"),
                                              "file": rel})
    return out
