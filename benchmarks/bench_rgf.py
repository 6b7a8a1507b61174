"""RGF on emulated held-out corridors: FOR, FSR and obstacle recall of every method, per update rule.

Renders (or reuses) the reproduction's held-out sequences (``pipeline.render``: corridor_L0/L1/L2, scene
seeds 10000+, disjoint from training), fuses each with every method and each ``CostmapConfig.update_rule``
given, and prints per level the mean over sequences (95 % t-interval) of the final map's FOR, FSR, OR
(obstacle recall of the visible ground-truth obstacle cells) and OR of glass cells, then the acceptance
checks of the RGF issue: DRM+RGF OR >= naive OR - 0.05 and >= validity gating's OR, FOR <= gating's FOR.

    .venv/bin/python benchmarks/bench_rgf.py                                  # quick preset (128x72), 2 seeds
    .venv/bin/python benchmarks/bench_rgf.py --preset full --sequences 10 --cache /work/data/repro-cache
    .venv/bin/python benchmarks/bench_rgf.py --rules rate,eq1,gate --methods naive,gating,drm
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from glaresim.config import CostmapConfig


def _mean_ci(values: list[float]) -> str:
    from pipeline.tables import mean_ci

    m, lo, hi, _ = mean_ci(values)
    if not np.isfinite(m):
        return "–"
    return f"{m:.3f}" + (f" [{lo:.3f}, {hi:.3f}]" if np.isfinite(lo) else "")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="quick", help="pipeline preset of the renders (quick, full)")
    parser.add_argument("--sequences", type=int, default=2, help="held-out sequences per level")
    parser.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "glaresim" / "bench-rgf")
    parser.add_argument("--rules", default="rate", help="comma-separated CostmapConfig.update_rule values")
    parser.add_argument("--methods", default="naive,gating,median,temporal,rs-filters,drm")
    parser.add_argument("--reliability", default="drm", choices=("drm", "oracle"))
    args = parser.parse_args()

    from glaresim.costmap import fuse_frames
    from pipeline.config import PRESETS
    from pipeline.fuse import ground_truth_for, reliability_source
    from pipeline.render import load_sequence, render_sequences

    config = dataclasses.replace(PRESETS[args.preset], sequences_per_level=args.sequences,
                                 reliability=args.reliability)
    t0 = time.perf_counter()
    folders = render_sequences(config, args.cache, print)
    render_s = time.perf_counter() - t0
    source, text = reliability_source(config)
    methods = args.methods.split(",")
    rules = args.rules.split(",")
    table: dict[tuple[str, str, str], dict[str, list[float]]] = {}
    t0 = time.perf_counter()
    for seed, folder in folders.items():
        for level in config.levels:
            spec = config.spec_of(level)
            frames = load_sequence(folder, spec)
            gt = ground_truth_for(spec, seed, [f.T_world_from_camera for f in frames], frames[0].intrinsics)
            for rule in rules:
                cmap = CostmapConfig(update_rule=rule)
                for m in methods:
                    res = fuse_frames(frames, m, cmap, reliability=source if m == "drm" else None, gt=gt,
                                      stride=config.costmap_stride)
                    last = res.rows[-1]
                    cell = table.setdefault((level, rule, m), {"FOR": [], "FSR": [], "OR": [], "OR_glass": []})
                    for key, name in (("for", "FOR"), ("fsr", "FSR"), ("or", "OR"), ("or_glass", "OR_glass")):
                        cell[name].append(float(last.get(key, float("nan"))))
    fuse_s = time.perf_counter() - t0
    print(f"\n## RGF on {len(folders)} held-out sequences per level ({args.preset} preset: "
          f"{config.width}x{config.height}, {config.frames_per_sequence} frames {config.pose_stride} poses apart)")
    print(f"reliability: {text}; render {render_s:.0f} s (0 when cached), fusion {fuse_s:.0f} s\n")
    print("| level | rule | method | FOR (↓) | FSR (↑) | OR (↑) | OR glass (↑) |")
    print("|---|---|---|---|---|---|---|")
    for (level, rule, m), cell in sorted(table.items()):
        print(f"| {level} | {rule} | {m} | {_mean_ci(cell['FOR'])} | {_mean_ci(cell['FSR'])} | "
              f"{_mean_ci(cell['OR'])} | {_mean_ci(cell['OR_glass'])} |")
    if not {"naive", "gating", "drm"} <= set(methods):
        return
    print("\n## Acceptance (RGF issue): DRM+RGF OR >= naive - 0.05 and >= gating; FOR <= gating")
    for rule in rules:
        for level in config.levels:
            def mean(m: str, k: str, level: str = level, rule: str = rule) -> float:
                v = np.asarray(table[(level, rule, m)][k], dtype=float)
                return float(np.nanmean(v)) if np.isfinite(v).any() else float("nan")

            d_or, g_or, n_or = mean("drm", "OR"), mean("gating", "OR"), mean("naive", "OR")
            d_for, g_for = mean("drm", "FOR"), mean("gating", "FOR")
            checks = {"OR >= naive - 0.05": d_or >= n_or - 0.05, "OR >= gating": d_or >= g_or,
                      "FOR <= gating": d_for <= g_for}
            print(f"- {rule} {level}: OR {d_or:.3f} (naive {n_or:.3f}, gating {g_or:.3f}), FOR {d_for:.4f} "
                  f"(gating {g_for:.4f}): " + ", ".join(f"{k} {'ok' if v else 'MISSED'}" for k, v in checks.items()))


if __name__ == "__main__":
    main()
