"""Provenance of a run: the command line, the git commit (read-only ``git rev-parse HEAD``), wall time
and machine info, written as the results folder's README.md."""

from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path

__all__ = ["git_commit", "machine_info", "write_readme"]


def git_commit(repo: Path | None = None) -> str | None:
    """HEAD's commit of the repository holding this package (None when not a git checkout)."""
    repo = repo or Path(__file__).resolve().parents[1]
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True, text=True, timeout=10,
                             check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def machine_info() -> dict:
    """CPU, core count, OS and Python of this machine."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "os": platform.platform(), "python": platform.python_version()}


def write_readme(path: Path, meta: dict, tables_md: str, results: dict | None = None) -> Path:
    """README.md of a results folder: the table of which differences from DRM+RGF are significant (with
    ``results``, pipeline.tables.significance_table), provenance and cost, then the tables."""
    from pipeline.tables import significance_table

    m = meta
    lines = [
        "# glaresim reproduction of the paper's Tables IV-VII",
        "",
        "Synthetic held-out corridors (glaresim emulator), not the paper's real robot: compare trends and "
        "ratios, not absolute figures.",
        "",
        *significance_table(results or {}, tuple((m.get("maps") or [])[1:])),
        f"- command: `{m.get('command', '?')}`",
        f"- git commit: `{m.get('git_commit') or 'unknown'}`, emulator revision "
        f"{m.get('emulator_revision', 'not recorded (2 or older)')}",
        f"- wall time: {m.get('wall_time_s', float('nan')):.0f} s (stages: "
        + ", ".join(f"{k} {v:.0f} s" for k, v in m.get('stage_seconds', {}).items()) + ")",
        f"- machine: {m['machine']['cpu']}, {m['machine']['cores']} cores, {m['machine']['os']}, "
        f"Python {m['machine']['python']}",
        f"- reliability source of DRM+RGF: {m.get('reliability', '?')}",
        f"- held-out scene seeds: {m['seeds'][0]}..{m['seeds'][-1]} (training uses 0..999)",
        f"- sequences: {m['config']['sequences_per_level']} per level x {m['config']['frames_per_sequence']} "
        f"frames (pose stride {m['config']['pose_stride']}) at {m['config']['width']}x{m['config']['height']}, "
        f"{m['config']['spp']} spp",
        f"- navigation: {m['config']['nav_trials_per_level']} scenario(s) per level at "
        f"{', '.join(m.get('nav_levels') or m['config']['levels'])} (an obstacle in the way: "
        f"{', '.join(m['config'].get('nav_scenario_kinds', []))}), each driven by "
        f"{', '.join(m.get('nav_methods') or m['config'].get('nav_methods') or ['every method'])}, "
        f"{m['config']['nav_goal_distance_m']} m, renders at {m['config']['nav_width']}x{m['config']['nav_height']}, "
        f"control period {m['config']['nav_control_dt_s']} s; unknown cells "
        f"{(m.get('nav') or {}).get('unknown_cells') or 'free to the planner (Nav2 allow_unknown: true)'} "
        f"(`meta.nav.allow_unknown`: {str((m.get('nav') or {}).get('allow_unknown', True)).lower()})",
        "- files: `results.json` (results[level][method][metric], with `_ci95` and `_n`), `tables.md`, "
        "`fig3.png`, `fig4.png`, `nav/<level>_s<seed>.png` (a row per method, the costmap over time with the path)",
    ]
    frames = m.get("frames")
    if frames:
        lines.append(f"- cost of this run: {m.get('wall_time_s', float('nan')) / 3600:.2f} h wall time on the machine "
                     "above; frames: " + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in frames.items())
                     + " (nav steps: the rendering methods' sensed steps; cached stages cost seconds, so a resumed "
                     "run's wall time is not the cost of a fresh one)")
    if m["config"].get("description"):
        at = lines.index(f"- command: `{m.get('command', '?')}`") + 1
        lines.insert(at, f"- config: {m['config']['description']}")
    if m.get("glass"):
        lines.append(f"- glass source of DRM+RGF+glass (drm-glass): {m['glass']}")
    extra = m.get("glass_gap_seeds") or {}
    if extra:
        skipped = m.get("glass_gap_skipped") or {}
        lines.append("- extra glass_gap scenarios: " + "; ".join(
            f"{lv}: {len(seeds)} (seeds {seeds[0]}..{seeds[-1]})" for lv, seeds in extra.items() if seeds)
            + "".join(f"; {lv} seeds {s} skipped (no placement)" for lv, s in skipped.items()))
    if not m["config"]["nav_trials_per_level"]:
        lines.append("- **navigation not run** (`--nav-trials 0`): Table V's navigation columns and Table VI are "
                     "empty; they say nothing about any method")
    for check in m.get("nav_checks", []):
        lines.append(f"- {check}")
    pictures = m.get("nav_pictures") or {}
    if any(p.get("file") for trials in pictures.values() for p in trials):
        lines += ["", "## Navigation runs", ""]
        for level, trials in pictures.items():
            links = [f"[s{p['seed']} {p.get('kind') or ''}]({p['file']})".replace(" ]", "]") for p in trials
                     if p.get("file")]
            if links:
                lines.append(f"- {level}: " + " · ".join(links))
    lines += ["", tables_md]
    from glaresim.dataset.format import atomic_write_bytes

    atomic_write_bytes(Path(path), "\n".join(lines).encode())
    return Path(path)
