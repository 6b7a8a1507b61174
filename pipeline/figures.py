"""Figures (matplotlib Agg): Fig. 3 analog (FOR/FSR and stops/success per level) and Fig. 4 analog
(top-down trajectories of naive fusion vs DRM+RGF through an L2 corridor over the ground-truth map)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pipeline.config import METHOD_LABELS

__all__ = ["figure3", "figure4"]


def _agg():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _finite(x) -> float:
    return float(x) if x is not None and math.isfinite(x) else np.nan


def figure3(results: dict, path: Path) -> Path:
    """2 x 2 grouped bars per level and method with 95 % CI whiskers: FOR, FSR, stops / 10 m, success."""
    plt = _agg()
    levels = [lv for lv in ("L0", "L1", "L2") if lv in results]
    methods = list(dict.fromkeys(m for lv in levels for m in results[lv]))
    panels = (("FOR", "(a) FOR (↓)", 1.0), ("FSR", "(a) FSR (↑)", 1.0),
              ("stops_per_10m", "(b) emergency stops / 10 m (↓)", 1.0), ("success_rate", "(b) success (%) (↑)", 100.0))
    fig, axes = plt.subplots(2, 2, figsize=(11, 7))
    width = 0.8 / max(len(methods), 1)
    x = np.arange(len(levels))
    for ax, (key, title, scale) in zip(axes.ravel(), panels, strict=True):
        for k, m in enumerate(methods):
            rows = [results[lv].get(m, {}) for lv in levels]
            vals = np.array([_finite(r.get(key)) for r in rows]) * scale
            lo = np.array([_finite((r.get(f"{key}_ci95") or [None, None])[0]) for r in rows]) * scale
            hi = np.array([_finite((r.get(f"{key}_ci95") or [None, None])[1]) for r in rows]) * scale
            err = np.vstack([np.where(np.isfinite(lo), vals - lo, 0), np.where(np.isfinite(hi), hi - vals, 0)])
            have = np.isfinite(vals)  # a method not run in this stage (e.g. not driven) gets no bar
            ax.bar((x + (k - (len(methods) - 1) / 2) * width)[have], vals[have], width, color=f"C{k % 10}",
                   yerr=np.clip(err[:, have], 0, None), capsize=2)
        ax.set_xticks(x, levels)
        ax.set_title(title)
        ax.set_ylim(bottom=0)
        ax.grid(axis="y", alpha=0.3)
    # proxies: a method without bars in a panel (the nav controls have no FOR) would get a colourless entry
    from matplotlib.patches import Patch

    fig.legend(handles=[Patch(color=f"C{k % 10}", label=METHOD_LABELS.get(m, m)) for k, m in enumerate(methods)],
               fontsize=8, loc="lower center", ncol=4)  # below the panels: inside one it covered its bars
    fig.suptitle("Fig. 3 analog: costmap correctness (a) and navigation (b) per glare level (95 % CI)")
    fig.tight_layout(rect=(0.0, 0.07, 1.0, 1.0))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def figure4(trial: dict, path: Path, methods: tuple[str, ...] = ("naive", "drm", "none"), config=None) -> Path:
    """Top-down ground-truth occupancy of the trial's corridor (with its scenario's obstacle when ``config``,
    the ReproConfig of the run, is given) with each method's driven path and the ground-truth A* path, start
    and goal."""
    from glaresim.scene import build, gt_occupancy, load_spec, scene_grid

    plt = _agg()
    if config is not None and trial.get("scenario"):
        from pipeline.nav import nav_config, scenario_config
        from pipeline.scenarios import build_scenario

        scene, _ = build_scenario(trial["level"], int(trial["seed"]), scenario_config(config), nav_config(config))
    else:
        scene = build(load_spec(f"corridor_{trial['level']}"), int(trial["seed"]))
    grid = scene_grid(scene)
    occ = gt_occupancy(scene, grid)
    x0, y0 = grid.origin_xy_m
    nx, ny = grid.shape
    res = grid.resolution_m
    xs = [trial["start"][0], trial["goal"][0]]
    x_lo, x_hi = min(xs) - 1.5, max(xs) + 1.5
    y_lo, y_hi = -2.0, 2.0
    if scene.bounds_xy_m is not None:
        y_lo, y_hi = scene.bounds_xy_m[0][1] - 0.2, scene.bounds_xy_m[1][1] + 0.2
    fig, ax = plt.subplots(figsize=(max(6.0, 1.1 * (x_hi - x_lo)), 3.0 + 0.6 * (y_hi - y_lo)))
    # x (along the corridor) to the right, y (left) up: show occ transposed with the origin at the bottom
    ax.imshow(occ.T, origin="lower", cmap="Greys", extent=(x0, x0 + nx * res, y0, y0 + ny * res), alpha=0.8)
    if trial.get("gt_path_xy_m"):
        g = np.asarray(trial["gt_path_xy_m"])
        ax.plot(g[:, 0], g[:, 1], "k--", lw=1, label="A* on ground-truth map")
    styles = {"naive": {"color": "tab:red", "lw": 5, "alpha": 0.55}, "drm": {"color": "tab:green", "lw": 1.8},
              "none": {"color": "tab:gray", "lw": 1.2, "ls": ":"}}
    for m in methods:
        run = trial["methods"].get(m)
        if run is None:
            continue
        p = np.asarray(run["path_xy_m"])
        label = (f"{METHOD_LABELS.get(m, m)}: {run['reason']}, {run['distance_m']:.1f} m, "
                 f"{run['emergency_stops']} stops")
        ax.plot(p[:, 0], p[:, 1], label=label, **styles.get(m, {"lw": 2}))  # naive wide beneath: overlaps show
    ax.plot(*trial["start"][:2], "bo", label="start")
    ax.plot(*trial["goal"], "b*", ms=12, label="goal")
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(y_lo, y_hi)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, along the corridor)")
    ax.set_ylabel("y (m)")
    kind = (trial.get("scenario") or {}).get("kind")
    ax.set_title(f"Fig. 4 analog: {trial['level']} corridor, scene seed {trial['seed']}"
                 + (f", obstacle: {kind}" if kind else ""))
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.25), ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return Path(path)
