"""Aggregation and tables: per-sequence / per-trial figures -> results.json and Markdown Tables IV-VII.

Confidence intervals (95 %): Student-t intervals over sequences (or trials) for means,
mean +- t_{0.975, n-1} s / sqrt(n); Wilson score intervals for proportions (success, collision, timeout,
e-stop and detour rates). With one sample a t-interval is undefined (null). The paper's figures (real robot,
Jetson Orin Nano) sit beside ours.

Navigation keys of results.json, per ``<level>.<method>`` (each rate with ``_ci95`` [low, high] and ``_n``):
``success_rate`` (goal reached without collision in time), ``collision_rate`` (the footprint met ground-truth
geometry), ``timeout_rate`` (neither by the time limit), ``estop_rate`` (trials with at least one emergency
stop); the counts ``successes``, ``collisions``, ``timeouts``, ``estop_trials`` and ``nav_trials``;
``stops_per_10m`` (mean, t-interval), ``PLR``, ``PLR_sd``, ``detour_rate``, ``time_to_goal_s`` (successful
trials only). Rows ``none`` (a map that marks nothing) and ``gt`` (the ground-truth map) are the controls of
pipeline.config.NAV_CONTROLS; ``nav_checks`` says whether the control collided in most trials. The same navigation
figures per obstacle kind are ``meta.nav_by_kind.<level>.<kind>.<method>`` (``aggregate_by_kind``); whether the
planner allowed unknown cells is ``meta.nav.allow_unknown``.

Issue 43's keys: ``<level>.<method>.by_kind.<kind>.success_rate`` (Wilson, with ``_ci95`` and ``_n``, ``successes``
and ``nav_trials``) for every kind of pipeline.scenarios.SCENARIO_KINDS (``_n`` 0 and a null rate where the level
drove none of that kind); ``<level>.<method>.vs_drm.*``, the paired tests against DRM+RGF (pipeline.stats.VS_KEYS:
``success_p`` exact McNemar, ``stops_per_10m_p`` Wilcoxon, ``for_diff`` / ``fsr_diff`` / ``or_diff`` /
``or_other_diff`` / ``or_glass_diff`` the mean of (method - DRM+RGF) over the sequences with ``_ci95`` a paired
bootstrap interval and ``_n``); rows of a method that needs a glass source carry ``glass_source`` (the
``ReproConfig.glass`` that drove them: 'gt' = the oracle, labelled so in every table); ``table4.<level>.<row>``
(``aggregate_table4``: rows 'raw' and 'evidence', pipeline.sensor.TABLE4_METRICS); ``<backend>.<level>.<method>``
for each of ``ReproConfig.extra_maps`` (e.g. ``tsdf.L2.drm.FOR``), the same structure.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from glaresim.costmap import PAPER_METHOD
from pipeline.config import GLASS_METHODS, GLASS_ORACLE, METHOD_LABELS
from pipeline.fuse import FUSE_METRICS
from pipeline.scenarios import SCENARIO_KINDS

__all__ = ["PAPER", "VS_KEY", "acceptance_check", "aggregate", "aggregate_by_kind", "aggregate_table4", "claims_check",
           "extra_map_lines", "mean_ci", "method_label", "nav_checks", "render_tables", "significance_table",
           "targets_check", "too_easy_levels", "wilson_ci"]

VS_KEY = f"vs_{PAPER_METHOD}"
"""The key of each row's paired tests against DRM+RGF ('vs_drm'; pipeline.stats.vs_reference)."""

PAPER: dict = {
    "table4": {  # level -> row -> (HR %, SR %, RMSE m)
        "L0": {"naive": (1.2, 0.5, 0.022), "drm": (1.1, 0.4, 0.021)},
        "L1": {"naive": (18.5, 9.4, 0.185), "drm": (2.8, 1.2, 0.045)},
        "L2": {"naive": (45.2, 27.6, 0.840), "drm": (5.4, 3.1, 0.082)},
    },
    "table5": {  # level -> method -> (FOR, FSR, stops / 10 m, success %)
        "L0": {"naive": (0.009, 0.993, 0.12, 100.0), "gating": (0.008, 0.993, 0.12, 100.0),
               "median": (0.008, 0.990, 0.11, 100.0), "temporal": (0.007, 0.991, 0.10, 100.0),
               "drm": (0.008, 0.995, 0.10, 100.0)},
        "L1": {"naive": (0.168, 0.792, 2.35, 81.5), "gating": (0.125, 0.840, 1.80, 88.0),
               "median": (0.095, 0.890, 1.20, 92.5), "temporal": (0.080, 0.910, 0.95, 95.0),
               "drm": (0.024, 0.968, 0.32, 98.2)},
        "L2": {"naive": (0.432, 0.515, 6.84, 28.6), "gating": (0.350, 0.620, 5.10, 45.5),
               "median": (0.310, 0.650, 4.50, 52.0), "temporal": (0.245, 0.710, 3.20, 68.5),
               "drm": (0.056, 0.897, 0.85, 91.4)},
    },
    "table6": {  # level -> method -> (PLR mean, PLR sd, detour %, time to goal s)
        "L0": {"naive": (1.01, 0.02, 0.0, 45.2), "drm": (1.01, 0.01, 0.0, 45.1)},
        "L1": {"naive": (1.24, 0.15, 25.0, 58.4), "drm": (1.04, 0.03, 5.0, 47.3)},
        "L2": {"naive": (2.84, 1.22, 85.0, 124.7), "drm": (1.08, 0.05, 12.0, 49.8)},
    },
    "table7": {"baseline_total_ms": 10.0, "baseline_fps": 100.0, "drm_ms": 6.5, "costmap_ms": 10.0,
               "total_ms": 16.5, "fps": 60.6, "overhead": 0.65},
}
"""The paper's reported figures (paper.md Tables IV-VII)."""


def mean_ci(values: Sequence[float], floor: float | None = None) -> tuple[float, float, float, int]:
    """(mean, low, high, n) of the finite values: 95 % Student-t interval (NaN bounds when n < 2), its low end
    clipped at ``floor`` where the quantity cannot go below it (stops per 10 m: 0; a t-interval over a few
    large values and many zeros reaches below)."""
    from scipy import stats

    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=np.float64)
    n = int(v.size)
    if n == 0:
        return float("nan"), float("nan"), float("nan"), 0
    m = float(v.mean())
    if n < 2:
        return m, float("nan"), float("nan"), n
    half = float(stats.t.ppf(0.975, n - 1) * v.std(ddof=1) / math.sqrt(n))
    low = m - half if floor is None else max(m - half, float(floor))
    return m, low, m + half, n


def wilson_ci(successes: int, n: int) -> tuple[float, float, float, int]:
    """(rate, low, high, n): Wilson score 95 % interval of a proportion (NaN when n = 0)."""
    if n == 0:
        return float("nan"), float("nan"), float("nan"), 0
    z = 1.959963984540054
    p = successes / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return p, centre - half, centre + half, n


_FRACTIONS = {"FOR", "FSR", "OR", "OR_glass", "OR_other", "HR_raw", "SR_raw", "HR_evidence", "SR_evidence"}
"""Metrics bounded to [0, 1]: their t-intervals are clipped to it."""


def _put(row: dict, name: str, stat: tuple[float, float, float, int]) -> None:
    lo, hi = stat[1], stat[2]
    if name in _FRACTIONS:
        lo, hi = max(lo, 0.0), min(hi, 1.0)  # NaN stays NaN (max/min with NaN first keep it)
    row[name] = stat[0]
    row[f"{name}_ci95"] = [lo, hi]
    row[f"{name}_n"] = stat[3]


def aggregate(fuse: dict[str, list[dict]], nav: dict[str, list[dict]]) -> dict[str, dict[str, dict]]:
    """{level: {method: {metric: mean, metric_ci95: [lo, hi], metric_n: n}}} over sequences and trials, with each
    driven method's ``by_kind`` success rates and, for every method but DRM+RGF, ``vs_drm`` (the paired tests
    against it: pipeline.stats.vs_reference) where DRM+RGF ran too."""
    from pipeline.stats import vs_reference

    out: dict[str, dict[str, dict]] = {}
    for level, seqs in fuse.items():
        lv = out.setdefault(level, {})
        methods = list(seqs[0]["methods"]) if seqs else []
        for m in methods:
            row = lv.setdefault(m, {})
            for metric in FUSE_METRICS:
                _put(row, metric, mean_ci([s["methods"][m].get(metric, float("nan")) for s in seqs]))
    for level, trials in nav.items():
        _nav_rows(out.setdefault(level, {}), trials)
        for m, rows in _by_kind(trials).items():
            out[level][m]["by_kind"] = rows
    for level, lv in out.items():
        if PAPER_METHOD not in lv:
            continue
        for k, m in enumerate(lv):
            if m != PAPER_METHOD:
                lv[m][VS_KEY] = vs_reference(fuse.get(level, []), nav.get(level, []), m, PAPER_METHOD, seed=k)
    return out


def _trials_by_kind(trials: list[dict]) -> dict[str, list[dict]]:
    """{obstacle kind: its trials}, in the trials' order (the kind is the scenario's, 'unknown' without one)."""
    kinds: dict[str, list[dict]] = {}
    for t in trials:
        kinds.setdefault((t.get("scenario") or {}).get("kind") or "unknown", []).append(t)
    return kinds


def _by_kind(trials: list[dict]) -> dict[str, dict[str, dict]]:
    """{method: {kind: {success_rate, _ci95, _n, successes, nav_trials}}} over every kind of SCENARIO_KINDS (and any
    other kind the trials name), n = 0 where no trial was of that kind."""
    methods = list(dict.fromkeys(m for t in trials for m in t["methods"]))
    grouped = _trials_by_kind(trials)
    kinds = list(SCENARIO_KINDS) + sorted(set(grouped) - set(SCENARIO_KINDS))
    out: dict[str, dict[str, dict]] = {}
    for m in methods:
        for kind in kinds:
            runs = [t["methods"][m] for t in grouped.get(kind, []) if m in t["methods"]]
            row: dict = {}
            ok = sum(bool(r["success"]) for r in runs)
            _put(row, "success_rate", wilson_ci(ok, len(runs)))
            row.update({"successes": ok, "nav_trials": len(runs)})
            out.setdefault(m, {})[kind] = row
    return out


def aggregate_table4(sensor: dict[str, list[dict]]) -> dict[str, dict[str, dict]]:
    """{level: {row: {metric: mean, _ci95, _n}}} of the Table IV stage (pipeline.sensor: rows 'raw' and 'evidence',
    per-sequence figures -> Student-t intervals over the sequences, rates clipped to [0, 1])."""
    from pipeline.sensor import TABLE4_METRICS

    out: dict[str, dict[str, dict]] = {}
    for level, seqs in sensor.items():
        if not seqs:
            continue
        for name in seqs[0]["rows"]:
            row = out.setdefault(level, {}).setdefault(name, {})
            for metric in TABLE4_METRICS:
                stat = mean_ci([s["rows"][name].get(metric, float("nan")) for s in seqs])
                lo, hi = stat[1], stat[2]
                if not metric.startswith("RMSE"):
                    lo, hi = max(lo, 0.0), min(hi, 1.0)
                row[metric], row[f"{metric}_ci95"], row[f"{metric}_n"] = stat[0], [lo, hi], stat[3]
            row["frames"] = int(sum(s["frames"] for s in seqs))
    return out


def method_label(method: str, row: dict | None = None) -> str:
    """A method's table label; a glass method's row driven by the oracle (``glass_source`` 'gt') says so."""
    label = METHOD_LABELS.get(method, method)
    source = (row or {}).get("glass_source")
    if source is None:
        return label
    return f"{label} (oracle glass)" if source == GLASS_ORACLE else f"{label} (glass head {source})"


def aggregate_by_kind(nav: dict[str, list[dict]]) -> dict[str, dict[str, dict[str, dict]]]:
    """{level: {kind: {method: navigation figures}}}: ``aggregate``'s navigation figures over each obstacle kind's
    trials alone (the kind is the scenario's, pipeline.scenarios.SCENARIO_KINDS)."""
    out: dict[str, dict[str, dict[str, dict]]] = {}
    for level, trials in nav.items():
        kinds = _trials_by_kind(trials)
        if kinds:
            out[level] = {kind: _nav_rows({}, ts) for kind, ts in kinds.items()}
    return out


def _nav_rows(lv: dict[str, dict], trials: list[dict]) -> dict[str, dict]:
    """Add the navigation figures of ``trials`` to ``lv`` ({method: row}, updated in place and returned)."""
    if trials:
        methods = list(dict.fromkeys(m for t in trials for m in t["methods"]))
        for m in methods:
            row = lv.setdefault(m, {})
            runs = [t["methods"][m] for t in trials if m in t["methods"]]
            ok = [r for r in runs if r["success"]]
            reasons = [r.get("reason", "goal" if r["success"] else "failure") for r in runs]
            estops = [bool(r["estop"]) if "estop" in r else (r.get("emergency_stops", 0) > 0 or (
                r.get("stops_per_10m") or 0.0) > 0) for r in runs]
            counts = {"successes": len(ok), "collisions": reasons.count("collision"),
                      "timeouts": reasons.count("timeout"), "estop_trials": sum(estops)}
            _put(row, "stops_per_10m", mean_ci([r["stops_per_10m"] for r in runs], floor=0.0))
            _put(row, "success_rate", wilson_ci(len(ok), len(runs)))
            _put(row, "collision_rate", wilson_ci(counts["collisions"], len(runs)))
            _put(row, "timeout_rate", wilson_ci(counts["timeouts"], len(runs)))
            _put(row, "estop_rate", wilson_ci(counts["estop_trials"], len(runs)))
            row.update(counts)
            _put(row, "PLR", mean_ci([r["PLR"] for r in ok]))
            plr = [r["PLR"] for r in ok if r["PLR"] is not None and math.isfinite(r["PLR"])]
            row["PLR_sd"] = float(np.std(plr, ddof=1)) if len(plr) > 1 else float("nan")
            _put(row, "detour_rate", wilson_ci(sum(bool(r["detour"]) for r in ok), len(ok)))
            _put(row, "time_to_goal_s", mean_ci([r["time_to_goal_s"] for r in ok]))
            row["nav_trials"] = len(runs)
    return lv


def _f(x: float | None, digits: int = 3, scale: float = 1.0) -> str:
    if x is None or not math.isfinite(x):
        return "–"
    return f"{x * scale:.{digits}f}"


def _ci(row: dict, name: str, digits: int = 3, scale: float = 1.0) -> str:
    if name not in row:
        return "–"
    lo, hi = row.get(f"{name}_ci95", [None, None])
    s = _f(row[name], digits, scale)
    if lo is not None and hi is not None and math.isfinite(lo) and math.isfinite(hi):
        s += f" [{_f(lo, digits, scale)}, {_f(hi, digits, scale)}]"
    return s


def render_tables(results: dict, meta: dict) -> str:
    """Markdown of Tables IV-VII (ours with 95 % CI, the paper's beside them) and the metric definitions."""
    levels = [lv for lv in ("L0", "L1", "L2") if lv in results]
    lines: list[str] = []
    add = lines.append
    t4 = results.get("table4") or {}
    if t4:
        lines.extend(_table4_lines(t4, meta.get("table4") or {}))
    add("## Table IV analog: sensor-level depth corruption" + (
        " of the costmap sequences (whole frame, exact depth)" if t4 else ""))
    add("")
    if t4:
        add(f"The costmap sequences' frames ({_size(meta)}), every pixel, against the exact depth D*: the table "
            "before issue 43's ruling, kept beside it.")
        add("")
    add("Raw = the depth the emulated D435 produced (identical input for every method). Evidence = the depth "
        "that reached the map after DRM+RGF's gate (pixels with R <= tau_R removed and counted as holes). "
        "Gating cannot fill holes, so evidence HR is never a property of the sensor; the paper's Table IV "
        "reports one 'DRM+RGF' row without saying which of the two it is.")
    add("")
    add("| Level | Row | HR (%) | SR (%) | RMSE (m) | paper HR / SR / RMSE |")
    add("|---|---|---|---|---|---|")
    for lv in levels:
        for key, label, suffix, paper_key in (("naive", "raw sensor depth", "raw", "naive"),
                                              ("drm", "evidence after DRM gating", "evidence", "drm")):
            row = results[lv].get(key) or results[lv].get("naive")
            if row is None or f"HR_{suffix}" not in row:
                continue
            p = PAPER["table4"][lv][paper_key]
            add(f"| {lv} | {label} | {_ci(row, f'HR_{suffix}', 1, 100)} | {_ci(row, f'SR_{suffix}', 1, 100)} | "
                f"{_ci(row, f'RMSE_{suffix}_m', 3)} | {p[0]} / {p[1]} / {p[2]:.3f} |")
    add("")
    add("## Table V analog: costmap correctness and navigation")
    add("")
    add("OR = obstacle recall (not in the paper): the share of visible ground-truth obstacle cells the map marks; "
        "FOR and FSR alone are won by a map that marks nothing. OR glass: glass cells only (L1/L2 corridors); "
        "OR other: the visible cells that are not glass.")
    add("")
    add("| Level | Method | FOR (↓) | paper | FSR (↑) | paper | OR (↑) | OR glass (↑) | OR other (↑) | "
        "stops / 10 m (↓) | paper | success (%) (↑) | paper |")
    add("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for lv in levels:
        for m, row in results[lv].items():
            p = PAPER["table5"][lv].get(m, (None,) * 4)
            add(f"| {lv} | {method_label(m, row)} | {_ci(row, 'FOR')} | {_f(p[0])} | {_ci(row, 'FSR')} | "
                f"{_f(p[1])} | {_ci(row, 'OR')} | {_ci(row, 'OR_glass')} | {_ci(row, 'OR_other')} | "
                f"{_ci(row, 'stops_per_10m', 2)} | "
                f"{_f(p[2], 2)} | {_ci(row, 'success_rate', 1, 100)} | {_f(p[3], 1)} |")
    add("")
    add("## Table VI analog: path efficiency (successful trials)")
    add("")
    add("| Level | Method | PLR (↓) | paper PLR | detour (%) (↓) | paper | time to goal (s) (↓) | paper |")
    add("|---|---|---|---|---|---|---|---|")
    for lv in levels:
        for m, row in results[lv].items():
            if "PLR" not in row:
                continue
            p = PAPER["table6"][lv].get(m)
            pp = (f"{p[0]:.2f} ± {p[1]:.2f}", f"{p[2]:.0f}", f"{p[3]:.1f}") if p else ("–", "–", "–")
            sd = row.get("PLR_sd")
            plr = _f(row["PLR"], 2) + (f" ± {_f(sd, 2)}" if sd is not None and math.isfinite(sd) else "")
            add(f"| {lv} | {method_label(m, row)} | {plr} | {pp[0]} | {_ci(row, 'detour_rate', 0, 100)} | {pp[1]} | "
                f"{_ci(row, 'time_to_goal_s', 1)} | {pp[2]} |")
    nav_rows = [(lv, m, row) for lv in levels for m, row in results[lv].items() if row.get("nav_trials")]
    if nav_rows:
        add("")
        add("## Navigation outcomes (every trial)")
        add("")
        add("Each level's scenarios (pipeline.scenarios: an obstacle in the way, glare on the way) are driven by "
            "every method from the same start to the same goal. Control = a map that marks nothing (it must "
            "collide); oracle = the ground truth's inflated map (it shows the scenario can be solved). Pictures: "
            "`nav/<level>_s<seed>.png`.")
        add("")
        add("| Level | Method | trials | success (%) (↑) | collision (%) (↓) | timeout (%) (↓) | "
            "trials with e-stop (%) (↓) | stops / 10 m (↓) |")
        add("|---|---|---|---|---|---|---|---|")
        for lv, m, row in nav_rows:
            add(f"| {lv} | {method_label(m, row)} | {row['nav_trials']} | {_ci(row, 'success_rate', 1, 100)} | "
                f"{_ci(row, 'collision_rate', 1, 100)} | {_ci(row, 'timeout_rate', 1, 100)} | "
                f"{_ci(row, 'estop_rate', 1, 100)} | {_ci(row, 'stops_per_10m', 2)} |")
        by_kind = meta.get("nav_by_kind") or {}
        if any(len(kinds) > 1 or meta.get("glass_gap_seeds") for kinds in by_kind.values()):
            add("")
            add("## Navigation outcomes per obstacle kind")
            add("")
            add("The same trials split by the scenario's obstacle kind (box, pillar, glass_gap, narrowing); "
                "results.json: `meta.nav_by_kind.<level>.<kind>.<method>`.")
            add("")
            add("| Level | Kind | Method | trials | success (%) (↑) | collision (%) (↓) | timeout (%) (↓) |")
            add("|---|---|---|---|---|---|---|")
            for lv in levels:
                for kind, rows in sorted((by_kind.get(lv) or {}).items()):
                    for m, row in rows.items():
                        add(f"| {lv} | {kind} | {method_label(m, results[lv].get(m))} | {row['nav_trials']} | "
                            f"{_ci(row, 'success_rate', 1, 100)} | {_ci(row, 'collision_rate', 1, 100)} | "
                            f"{_ci(row, 'timeout_rate', 1, 100)} |")
        checks = nav_checks(results)
        if checks:
            add("")
            add("## Navigation scenario checks")
            add("")
            lines.extend(f"- {c}" for c in checks)
    for backend in (meta.get("maps") or [])[1:]:
        extra = extra_map_lines(results, backend)
        if extra:
            add("")
            lines.extend(extra[:-1])
    rt = meta.get("runtime")
    if rt:
        p = PAPER["table7"]
        add("")
        add(f"## Table VII analog: runtime per frame at {rt['resolution'][0]}x{rt['resolution'][1]} on this CPU")
        add("")
        add(f"DRM: {rt['drm_weights']} (backend {rt['drm_backend']}). Baseline = naive costmap update here, "
            "nvblox TSDF on a Jetson Orin Nano in the paper. Costmap timed on the frame's "
            f"{rt.get('costmap_depth', 'depth')}; {_runtime_timing(rt)}.")
        add("")
        add("| Figure | Baseline (ours) | DRM+RGF (ours) | Baseline (paper, TSDF) | DRM+RGF (paper) |")
        add("|---|---|---|---|---|")
        add(f"| DRM latency (ms) | – | {rt['drm_ms']:.1f} | – | {p['drm_ms']} |")
        add(f"| Costmap update (ms) | {rt['baseline_costmap_ms']:.1f} | {rt['rgf_costmap_ms']:.1f} | "
            f"{p['baseline_total_ms']} | {p['costmap_ms']} |")
        add(f"| Total (ms) | {rt['baseline_total_ms']:.1f} | {rt['total_ms']:.1f} | {p['baseline_total_ms']} | "
            f"{p['total_ms']} |")
        add(f"| Throughput (FPS) | {rt['baseline_fps']:.1f} | {rt['fps']:.1f} | {p['baseline_fps']} | {p['fps']} |")
        add(f"| Relative overhead | – | {100 * rt['overhead']:.1f} % | – | {100 * p['overhead']:.1f} % |")
    add("")
    add("## The paper's claims, checked on this run")
    add("")
    lines.extend(f"- {c}" for c in claims_check(results))
    if any(m in (results.get(lv) or {}) for lv in levels for m in GLASS_METHODS) or meta.get("maps"):
        add("")
        add("## Issue 43's acceptance and targets, checked on this run")
        add("")
        lines.extend(f"- {c}" for c in acceptance_check(results, tuple((meta.get("maps") or [])[1:])))
        lines.extend(f"- {c}" for c in targets_check(results))
    add("")
    add("## Definitions")
    add("")
    add("- HR: fraction of pixels with invalid (0), missing or out-of-range depth. SR: fraction of valid pixels "
        "with |D - D*| > delta_s(D*) (glaresim LabelConfig). RMSE: sqrt(mean (D - D*)^2) over valid pixels. D* = "
        "the exact rendered z-depth. Averaged over the frames of a sequence, then over sequences.")
    add("- FOR = |O_hat ∩ F_gt| / |F_gt|, FSR = |F_hat ∩ F_gt| / |F_gt| (paper eqs. (5)-(6)) of the map after "
        "the sequence's last frame; O_hat = cost >= 253, F_hat = known cells below 253; F_gt = ground-truth free "
        "cells (not within the inflated obstacles) observed from the sequence's poses, inside the 12 m window.")
    add("- OR = |O_hat ∩ O_vis| / |O_vis| of the same map: O_vis = ground-truth obstacle cells some pose of the "
        "sequence sees (first occupied cell along the line of sight, within the 5 m mark range, its height band "
        "in the image), O_hat = lethal cells (254) within one cell; OR glass counts glass cells only.")
    add("- Stops / 10 m: emergency stops per 10 m driven; success: goal reached within the time limit without "
        "collision; collision: the robot's footprint (radius 0.22 m) met ground-truth geometry (checked against "
        f"the ground truth, not the map; unknown cells are {_unknown_cells(meta)}); "
        "timeout: neither by the time limit; trials with e-stop: at least one emergency stop; PLR: distance "
        "driven / A* path length on the ground-truth inflated map; detour: PLR > 1.2; time to goal: simulated "
        "seconds. PLR, detour and time over successful trials only. results.json keys: `<level>.<method>."
        "success_rate`, `.collision_rate`, `.timeout_rate`, `.estop_rate` (Wilson), `.stops_per_10m` (t), with "
        "counts `.successes`, `.collisions`, `.timeouts`, `.estop_trials`, `.nav_trials`.")
    add("- Brackets: 95 % confidence intervals over sequences / trials (Student-t for means, Wilson for rates).")
    add("- Per kind: `<level>.<method>.by_kind.<kind>.success_rate` (Wilson `_ci95`, `_n`, `successes`, "
        "`nav_trials`) for box, pillar, glass_gap and narrowing (`_n` 0 where the level drove none). Table IV by the "
        "ruling: `table4.<level>.raw|evidence.HR`, `.SR`, `.RMSE_m` (exact-depth `SR_exact`, `RMSE_exact_m`; whole "
        "frame `HR_whole`, `SR_whole`, `RMSE_whole_m`). Other map backends: `<map>.<level>.<method>.*`. A row of a "
        "glass method carries `glass_source` ('gt' = the oracle).")
    return "\n".join(lines) + "\n"


def _size(meta: dict) -> str:
    cfg = meta.get("config") or {}
    return f"{cfg.get('width', '?')}x{cfg.get('height', '?')}"


def _table4_lines(t4: dict, info: dict) -> list[str]:
    """Table IV by the project's ruling (pipeline.sensor), the whole-frame and exact-depth figures beside it."""
    res = info.get("resolution") or ["?", "?"]
    lines = [f"## Table IV analog: sensor-level depth corruption at {res[0]}x{res[1]} (the project's ruling)", "",
             f"{info.get('sequences', '?')} sequences per level x {info.get('frames', '?')} frames, "
             f"{info.get('spp', '?')} spp. Ruling (issue 43): pixels whose exact depth is within "
             f"{info.get('range_m', 5.0):g} m (the mark range) and outside the left band u < fx B / D* the right "
             "imager cannot see; HR = holes among them; SR and RMSE against the temporally filtered reference "
             f"(median of {info.get('reference_renders', '?')} more renders, paper eqs. (2)-(3)) where it exists. "
             "Beside it, labelled: SR / RMSE of the same pixels against the exact depth, and HR / SR / RMSE of the "
             "whole frame against the exact depth. Raw = the sensor's depth; evidence = after DRM+RGF's gate (a "
             "gated pixel counts as a hole).", "",
             "| Level | Row | HR (%) ruling | SR (%) ruling | RMSE (m) ruling | SR (%) exact | RMSE (m) exact | "
             "HR (%) whole | SR (%) whole | RMSE (m) whole | pixels (%) | with reference (%) | paper HR / SR / RMSE |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for lv in ("L0", "L1", "L2"):
        for key, label, paper_key in (("raw", "raw sensor depth", "naive"), ("evidence", "evidence after DRM gating",
                                                                             PAPER_METHOD)):
            row = (t4.get(lv) or {}).get(key)
            if row is None:
                continue
            p = PAPER["table4"][lv][paper_key]
            lines.append(
                f"| {lv} | {label} | {_ci(row, 'HR', 1, 100)} | {_ci(row, 'SR', 1, 100)} | {_ci(row, 'RMSE_m', 3)} | "
                f"{_ci(row, 'SR_exact', 1, 100)} | {_ci(row, 'RMSE_exact_m', 3)} | {_ci(row, 'HR_whole', 1, 100)} | "
                f"{_ci(row, 'SR_whole', 1, 100)} | {_ci(row, 'RMSE_whole_m', 3)} | "
                f"{_f(row.get('pixels_share'), 1, 100)} | {_f(row.get('reference_share'), 1, 100)} | "
                f"{p[0]} / {p[1]} / {p[2]:.3f} |")
    lines.append("")
    return lines


def _p_cell(entry: dict, test: str) -> str:
    from pipeline.stats import significant

    p = entry.get(f"{test}_p")
    if p is None:
        return "–"
    sig = significant(entry, test)
    note = " (no information)" if entry.get(f"{test}_note") else ""
    return f"{p:.3g} {'**yes**' if sig else 'no'}{note}"


def _diff_cell(entry: dict, metric: str) -> str:
    from pipeline.stats import significant

    name = metric.lower()
    d = entry.get(f"{name}_diff")
    if d is None or not math.isfinite(d):
        return "–"
    lo, hi = entry.get(f"{name}_diff_ci95") or [None, None]
    ci = f" [{lo:+.3f}, {hi:+.3f}]" if lo is not None and hi is not None and math.isfinite(lo) else ""
    sig = significant(entry, metric)
    return f"{d:+.3f}{ci} " + ("**yes**" if sig else "no" if sig is not None else "(too few sequences)")


def significance_table(results: dict, maps: tuple[str, ...] = ()) -> list[str]:
    """Markdown lines: which differences from DRM+RGF are significant at 0.05 (pipeline.stats.ALPHA) and which are
    not, per level and method, for the main map and each backend of ``maps`` (results[backend]); empty when no row
    has ``vs_drm``."""
    from pipeline.stats import ALPHA, MAP_DIFF_METRICS, MIN_BOOTSTRAP_PAIRS

    blocks = [(None, results)] + [(b, results.get(b) or {}) for b in maps]
    rows = [(b, lv, m, row[VS_KEY]) for b, res in blocks for lv in ("L0", "L1", "L2") for m, row in
            (res.get(lv) or {}).items() if isinstance(row, dict) and row.get(VS_KEY)]
    if not rows:
        return []
    lines = [f"## Which differences from DRM+RGF are significant at {ALPHA:g}", "",
             "Paired over the same sequences and scenarios (pipeline.stats): success by the exact McNemar test, stops "
             "per 10 m by the Wilcoxon signed-rank test (p, and **yes** where p < 0.05); map figures as the mean of "
             "(method - DRM+RGF) over the sequences with a paired bootstrap 95 % interval (**yes** where it excludes "
             f"0; not judged with fewer than {MIN_BOOTSTRAP_PAIRS} sequences). 'No information': no discordant pair "
             f"or every difference zero (p = 1). results.json, per `<level>.<method>.{VS_KEY}` (and "
             f"`<map>.<level>.<method>.{VS_KEY}`): `success_p` with the discordant counts `success_b` (DRM+RGF only) "
             "and `success_c` (the method only) of `success_n` pairs; `stops_per_10m_p`, `_n`, `_median_diff`, "
             "`_method` (exact or approx); `for_diff`, `fsr_diff`, `or_diff`, `or_other_diff`, `or_glass_diff` = mean "
             "of (method - DRM+RGF) with `_ci95` and `_n`; `<test>_note` where a test has no information.", "",
             "| Map | Level | Method | success p | stops / 10 m p | "
             + " | ".join(f"{m} diff" for m in MAP_DIFF_METRICS) + " |",
             "|---|---|---|---|---|" + "---|" * len(MAP_DIFF_METRICS)]
    for backend, lv, m, entry in rows:
        row = (results.get(backend) if backend else results)[lv][m]
        lines.append(f"| {backend or 'main'} | {lv} | {method_label(m, row)} | {_p_cell(entry, 'success')} | "
                     f"{_p_cell(entry, 'stops_per_10m')} | "
                     + " | ".join(_diff_cell(entry, x) for x in MAP_DIFF_METRICS) + " |")
    lines.append("")
    return lines


def extra_map_lines(results: dict, backend: str) -> list[str]:
    """Markdown lines of one extra map backend's results (``results[backend]``): map figures and closed loop."""
    res = results.get(backend) or {}
    levels = [lv for lv in ("L0", "L1", "L2") if lv in res]
    if not levels:
        return []
    lines = [f"## Map backend '{backend}': map-level figures and closed loop", "",
             f"The same sequence renders and scenarios, every costmap fused into the '{backend}' backend "
             f"(results.json `{backend}.<level>.<method>`).", "",
             "| Level | Method | FOR (↓) | FSR (↑) | OR (↑) | OR glass (↑) | OR other (↑) | trials | success (%) (↑) | "
             "collision (%) (↓) | stops / 10 m (↓) |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for lv in levels:
        for m, row in res[lv].items():
            lines.append(f"| {lv} | {method_label(m, row)} | {_ci(row, 'FOR')} | {_ci(row, 'FSR')} | "
                         f"{_ci(row, 'OR')} | {_ci(row, 'OR_glass')} | {_ci(row, 'OR_other')} | "
                         f"{row.get('nav_trials', '–')} | "
                         f"{_ci(row, 'success_rate', 1, 100)} | {_ci(row, 'collision_rate', 1, 100)} | "
                         f"{_ci(row, 'stops_per_10m', 2)} |")
    lines.append("")
    return lines


def _unknown_cells(meta: dict) -> str:
    """How the trials' planner treated unknown cells (``meta.nav.allow_unknown``; runs before the field: free)."""
    allow = (meta.get("nav") or {}).get("allow_unknown", True)
    return ("free to the planner (Nav2 allow_unknown: true)" if allow else
            "impassable to the planner (Nav2 allow_unknown: false)")


def claims_check(results: dict, or_margin: float = 0.05) -> list[str]:
    """One line per claim: DRM+RGF's L2 FOR <= 0.056 and FSR >= 0.897 (the paper's real-robot figures),
    and, at every level, FOR below every baseline's with FSR no worse; each with the margins measured.

    A claim counts as met only if obstacle recall holds too: DRM+RGF's OR at least the other method's minus
    ``or_margin`` (and, for the L2 claim, at least naive fusion's minus the margin); without OR figures the
    claim cannot be met.
    """
    out: list[str] = []
    nan = float("nan")
    l2 = results.get("L2", {}).get("drm")
    if l2 is not None:
        f, r, o = l2.get("FOR", nan), l2.get("FSR", nan), l2.get("OR", nan)
        naive = results.get("L2", {}).get("naive", {})
        o_naive = naive.get("OR", nan)
        misses = []
        if not f <= 0.056:
            misses.append(f"FOR {_f(f - 0.056)} above 0.056")
        if not r >= 0.897:
            misses.append(f"FSR {_f(0.897 - r)} below 0.897")
        if not o >= o_naive - or_margin:
            misses.append(f"OR {_f(o)} below naive fusion's {_f(o_naive)} - {or_margin:g}{_other_cells(l2, naive)}")
        out.append(f"L2 DRM+RGF FOR {_f(f)} (paper 0.056), FSR {_f(r)} (paper 0.897), OR {_f(o)}: "
                   + ("met" if not misses else f"NOT met ({'; '.join(misses)})"))
    for lv in ("L0", "L1", "L2"):
        rows = results.get(lv, {})
        drm = rows.get("drm")
        if drm is None or "FOR" not in drm:
            continue
        for m, row in rows.items():
            if m == PAPER_METHOD or "FOR" not in row:
                continue
            d_for, d_fsr = drm["FOR"] - row["FOR"], drm["FSR"] - row["FSR"]
            d_or = drm.get("OR", nan) - row.get("OR", nan)
            if not d_or >= -or_margin:
                verdict = f"does NOT beat it (OR lower by more than {or_margin:g}{_other_cells(drm, row)})"
            elif d_fsr < 0:
                verdict = "does NOT beat it (FSR worse)"
            elif d_for < 0:
                verdict = "beats it"
            elif d_for == 0:
                verdict = "ties it on FOR (FSR no worse)"
            else:
                verdict = "does NOT beat it (FOR higher)"
            out.append(f"{lv}: DRM+RGF vs {method_label(m, row)}: FOR {_f(drm['FOR'])} vs {_f(row['FOR'])} "
                       f"({d_for:+.3f}), FSR {_f(drm['FSR'])} vs {_f(row['FSR'])} ({d_fsr:+.3f}), OR "
                       f"{_f(drm.get('OR'))} vs {_f(row.get('OR'))} ({d_or:+.3f}): {verdict}")
    return out


def acceptance_check(results: dict, maps: tuple[str, ...] = (), min_trials: int = 20) -> list[str]:
    """Issue 43's acceptance, one line each ('met' / 'NOT met' with what is missing): every row (method) has
    ``success_rate_n`` >= ``min_trials`` at every level (a method the trials did not drive is named as such);
    drm-glass rows exist; ``by_kind`` and ``vs_drm.success_p``
    are present; each backend of ``maps`` (the run's extra maps) holds L0-L2."""
    levels = ("L0", "L1", "L2")
    rows = [(lv, m, row) for lv in levels for m, row in (results.get(lv) or {}).items() if "success_rate_n" in row]
    few = [f"{lv} {m} {row['success_rate_n']}" for lv, m, row in rows if row["success_rate_n"] < min_trials]
    few += [f"{lv} {m} not driven" for lv in levels for m, row in (results.get(lv) or {}).items()
            if isinstance(row, dict) and "success_rate_n" not in row]
    missing_levels = [lv for lv in levels if not any(r[0] == lv for r in rows)]
    out = [f"every method has success_rate_n >= {min_trials} at every level: "
           + ("met" if rows and not few and not missing_levels else "NOT met (" + "; ".join(
               few + [f"{lv}: no trials" for lv in missing_levels]) + ")")]
    glass = [lv for lv in levels if any(m in (results.get(lv) or {}) for m in GLASS_METHODS)]
    out.append("drm-glass rows: " + ("met (" + ", ".join(glass) + ")" if glass else "NOT met (no glass source)"))
    no_kind = [f"{lv} {m}" for lv, m, row in rows if "by_kind" not in row]
    no_p = [f"{lv} {m}" for lv, m, row in rows if m != PAPER_METHOD and "success_p" not in (row.get(VS_KEY) or {})]
    out.append("by_kind and vs_drm.success_p present: " + ("met" if rows and not no_kind and not no_p else
                                                           "NOT met (" + "; ".join(no_kind + no_p) + ")"))
    for backend in maps or ("tsdf",):
        held = [lv for lv in levels if lv in (results.get(backend) or {})]
        out.append(f"{backend} holds L0-L2: " + ("met" if len(held) == 3 else f"NOT met (holds {held})"))
    return out


def targets_check(results: dict, or_margin: float = 0.05) -> list[str]:
    """Issue 43's targets from the paper, one line each with the margin measured (L2 FOR / FSR are in
    ``claims_check``): OR_other(drm) >= OR_other(naive) - ``or_margin`` at every level; drm-glass succeeds in >= 85 %
    of the L2 trials and in >= 80 % of the glass_gap trials at L1 and L2 (a glass source's rows say which source:
    the oracle's meet nothing a learned head must)."""
    out: list[str] = []
    nan = float("nan")
    for lv in ("L0", "L1", "L2"):
        rows = results.get(lv) or {}
        drm, naive = rows.get(PAPER_METHOD) or {}, rows.get("naive") or {}
        a, b = drm.get("OR_other", nan), naive.get("OR_other", nan)
        if a is None or b is None or not (math.isfinite(a) and math.isfinite(b)):
            continue
        verdict = "met" if a >= b - or_margin else f"NOT met (by {b - or_margin - a:.3f})"
        out.append(f"{lv}: OR_other DRM+RGF {_f(a)} >= naive fusion's {_f(b)} - {or_margin:g}: {verdict}")
    for m in GLASS_METHODS:
        l2 = (results.get("L2") or {}).get(m) or {}
        label = method_label(m, l2)
        if l2.get("success_rate_n"):
            r = l2["success_rate"]
            out.append(f"L2: {label} success {_f(r, 1, 100)} % of {l2['success_rate_n']} trials >= 85 % "
                       "(paper 91.4 %): " + ("met" if r >= 0.85 else f"NOT met (by {100 * (0.85 - r):.1f} points)"))
        for lv in ("L1", "L2"):
            row = (results.get(lv) or {}).get(m) or {}
            g = (row.get("by_kind") or {}).get("glass_gap") or {}
            if g.get("success_rate_n"):
                r = g["success_rate"]
                out.append(f"{lv}: {method_label(m, row)} success in glass_gap trials {_f(r, 1, 100)} % of "
                           f"{g['success_rate_n']} >= 80 %: " + ("met" if r >= 0.80 else
                                                                  f"NOT met (by {100 * (0.80 - r):.1f} points)"))
    return out


def _other_cells(drm: dict, other: dict) -> str:
    """'; without glass cells OR a vs b' where both rows have OR_other (a note, not part of the verdict)."""
    a, b = drm.get("OR_other", float("nan")), other.get("OR_other", float("nan"))
    if not (np.isfinite(a) and np.isfinite(b)):
        return ""
    return f"; without glass cells OR {_f(a)} vs {_f(b)}"


def too_easy_levels(results: dict, majority: float = 0.5) -> list[str]:
    """Levels whose control ('none', a map that marks nothing) collided in at most ``majority`` of its trials:
    their scenarios do not test whether a method sees obstacles."""
    out = []
    for lv in ("L0", "L1", "L2"):
        row = results.get(lv, {}).get("none")
        if row and row.get("nav_trials") and not row.get("collisions", 0) > majority * row["nav_trials"]:
            out.append(lv)
    return out


def nav_checks(results: dict, majority: float = 0.5) -> list[str]:
    """One line per level with controls: how often the control collided (flagged TOO EASY when not in most
    trials, ``too_easy_levels``) and how often the ground-truth map reached the goal."""
    out = []
    easy = set(too_easy_levels(results, majority))
    for lv in ("L0", "L1", "L2"):
        rows = results.get(lv, {})
        none, gt = rows.get("none"), rows.get("gt")
        if none and none.get("nav_trials"):
            line = f"{lv}: control (empty map) collided in {none['collisions']} of {none['nav_trials']} trials"
            line += (": scenario set TOO EASY (a map that marks nothing must collide in most trials)" if lv in easy
                     else ": the scenarios test obstacle detection")
            out.append(line)
        if gt and gt.get("nav_trials"):
            line = f"{lv}: oracle (ground-truth map) reached the goal in {gt['successes']} of {gt['nav_trials']} trials"
            if gt["successes"] < gt["nav_trials"]:
                line += " (a scenario the ground truth cannot solve fails every method: check the placement)"
            out.append(line)
        claim = _closed_loop_claim(lv, rows)
        if claim:
            out.append(claim)
    return out


def _closed_loop_claim(level: str, rows: dict) -> str | None:
    """The paper's closed-loop claim at one level, as issue 17 states it: DRM+RGF succeeds at least as often as
    naive fusion and validity gating, with no more emergency stops per 10 m than naive fusion; None when DRM+RGF
    or naive fusion was not driven."""
    drm, naive = rows.get("drm") or {}, rows.get("naive") or {}
    if not (drm.get("nav_trials") and naive.get("nav_trials")):
        return None
    rivals = [(m, rows[m]) for m in ("naive", "gating") if (rows.get(m) or {}).get("nav_trials")]
    parts = [f"{METHOD_LABELS[m]} {r['successes']}/{r['nav_trials']}" for m, r in rivals]
    misses = [f"fewer successes than {METHOD_LABELS[m].lower()}" for m, r in rivals
              if drm["success_rate"] < r["success_rate"]]
    d_stops, n_stops = drm.get("stops_per_10m", math.nan), naive.get("stops_per_10m", math.nan)
    if not d_stops <= n_stops:
        misses.append("more stops / 10 m than naive fusion")
    verdict = "met" if not misses else "NOT met (" + "; ".join(misses) + ")"
    return (f"{level}: DRM+RGF reached the goal in {drm['successes']}/{drm['nav_trials']} trials vs "
            f"{', '.join(parts)}; stops / 10 m {_f(d_stops, 2)} vs naive fusion's {_f(n_stops, 2)}: closed-loop "
            f"claim {verdict}")


def _runtime_timing(rt: dict) -> str:
    """How Table VII's figures were timed (runs cached before the interleaved timing say 'median of N runs')."""
    return rt.get("timing") or f"median of {rt['repeats']} runs"
