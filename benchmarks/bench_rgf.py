"""RGF on emulated held-out corridors: FOR, FSR and obstacle recall of every method, per update rule and map.

Renders (or reuses) the reproduction's held-out sequences (``pipeline.render``: corridor_L0/L1/L2, scene
seeds 10000+, disjoint from training), fuses each with every method and each ``CostmapConfig.update_rule``
given, and prints per level the mean over sequences (95 % t-interval) of the final map's FOR, FSR, OR
(obstacle recall of the visible ground-truth obstacle cells), OR of glass cells and OR of the other visible
obstacle cells (where the scene knows its glass), then the acceptance
checks of the RGF issue: DRM+RGF OR >= naive OR - 0.05 and >= validity gating's OR, FOR <= gating's FOR.
``--map grid,tsdf`` fuses every sequence through each map backend (``CostmapConfig.backend``; every method
runs through either unchanged), prints each backend's table, then the two side by side and the TSDF issue's
checks per backend: DRM+RGF FOR <= gating's and OR without glass >= naive's - 0.05. ``--json PATH`` writes
every per-sequence figure.

    .venv/bin/python benchmarks/bench_rgf.py                                  # quick preset (128x72), 2 seeds
    .venv/bin/python benchmarks/bench_rgf.py --preset full --spp 4 --sequences 10 --cache repro-cache
    .venv/bin/python benchmarks/bench_rgf.py --rules rate,eq1,gate --methods naive,gating,drm
    .venv/bin/python benchmarks/bench_rgf.py --rules gate --tau 0.3,0.5 --match-noise none,0.13
    .venv/bin/python benchmarks/bench_rgf.py --model other.safetensors          # another DRM weight file
    .venv/bin/python benchmarks/bench_rgf.py --dataset data/glass_partition   # every sequence of a dataset
    .venv/bin/python benchmarks/bench_rgf.py --preset full --sequences 20 --map grid,tsdf --json rgf.json
    .venv/bin/python benchmarks/bench_rgf.py --glass gt                       # drm-glass beside drm (the oracle)
    .venv/bin/python benchmarks/bench_rgf.py --glass models/glass.safetensors # drm-glass with the glass head

``--glass gt|head|PATH`` is the glass source of 'drm-glass' (issue 42; ``pipeline.config.ReproConfig.glass``: the
oracle, models/glass.safetensors, or a glass-head weight file); with it 'drm-glass' runs right after 'drm' (added
to ``--methods`` when not named there); without it a ``--methods`` entry that needs one is skipped with a note.

``--dataset DIR`` evaluates every (spec, seed) sequence of a ``glaresim render`` folder instead (ground truth
from the shipped scene, ``glaresim.sources.scene_ground_truth``), e.g. glass_partition for glass OR.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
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
    parser.add_argument("--spp", type=int, default=None, help="render samples per pixel (default: the preset's)")
    parser.add_argument("--seed-base", type=int, default=None,
                        help="first held-out scene seed (default: the preset's, 10000); e.g. 10010 for a second set")
    parser.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "glaresim" / "bench-rgf")
    parser.add_argument("--rules", default=None, help="comma-separated CostmapConfig.update_rule values "
                        "(default: CostmapConfig's)")
    parser.add_argument("--tau", default=None, help="comma-separated tau_R values (default: CostmapConfig's)")
    parser.add_argument("--match-noise", default=None,
                        help="comma-separated CostmapConfig.match_noise_px values, 'none' = R as given "
                             "(default: CostmapConfig's)")
    parser.add_argument("--methods", default="naive,gating,median,temporal,rs-filters,drm")
    parser.add_argument("--reliability", default="drm", choices=("drm", "oracle"))
    parser.add_argument("--model", default=None, help="DRM weight file for 'drm' (default: the shipped one)")
    parser.add_argument("--dataset", type=Path, default=None, help="evaluate a glaresim render folder instead")
    parser.add_argument("--map", default="grid", help="comma-separated map backends (CostmapConfig.backend): "
                        "grid, tsdf or grid,tsdf (both, side by side)")
    parser.add_argument("--tsdf-gated", default=None, choices=("carve", "skip"),
                        help="TsdfConfig.gated: what a pixel with R <= tau_R does in the TSDF (default: TsdfConfig's)")
    parser.add_argument("--tsdf", action="append", default=[], metavar="FIELD=VALUE",
                        help="another TsdfConfig field, e.g. weight_by_reliability=false or min_weight=0.05 "
                             "(JSON value, else a string; repeatable)")
    parser.add_argument("--glass", default=None, metavar="gt|head|PATH",
                        help="glass source of drm-glass: gt (the oracle: material_id 4 at the exact depth), head "
                             "(models/glass.safetensors) or a glass-head weight file; drm-glass then runs after drm")
    parser.add_argument("--json", type=Path, default=None, help="write every sequence's figures to this JSON file")
    args = parser.parse_args()

    from glaresim.costmap import BACKENDS, METHODS, fuse_frames
    from glaresim.errors import GlaresimError
    from pipeline.config import PRESETS
    from pipeline.fuse import glass_source, reliability_source

    config = dataclasses.replace(PRESETS[args.preset], sequences_per_level=args.sequences,
                                 reliability=args.reliability, model_path=args.model)
    if args.spp is not None:
        config = dataclasses.replace(config, spp=args.spp)
    if args.seed_base is not None:
        config = dataclasses.replace(config, seed_base=args.seed_base)
    methods = args.methods.split(",")
    glass = glass_text = None
    if args.glass is not None:
        try:  # an unknown value or a missing weight file: a usage error naming it
            config = dataclasses.replace(config, glass=args.glass)
            glass, glass_text = glass_source(config)
        except GlaresimError as err:
            parser.error(f"--glass: {err}")
        methods = list(config.with_glass(tuple(methods)))
        print(f"glass source of drm-glass: {glass_text}")
    no_glass = [m for m in methods if m in METHODS and METHODS[m].needs_glass]
    if no_glass and glass is None:  # no glass source (issue 42's drm-glass): skipped, as drm is without weights
        print(f"skipping {', '.join(no_glass)}: needs a glass source (--glass gt|head|PATH)")
        methods = [m for m in methods if m not in no_glass]
    t0 = time.perf_counter()
    sequences = list(_dataset_sequences(args.dataset) if args.dataset else _pipeline_sequences(config, args.cache))
    render_s = time.perf_counter() - t0
    source, text = reliability_source(config)
    if glass_text is not None:
        text += f"; glass source of drm-glass: {glass_text}"
    maps = args.map.split(",")
    for name in maps:
        if name not in BACKENDS:
            parser.error(f"--map: unknown map backend {name!r}; choose from {', '.join(BACKENDS)}")
    default = CostmapConfig()
    tsdf_fields = dict(_field_value(text) for text in args.tsdf)
    if args.tsdf_gated is not None:
        tsdf_fields["gated"] = args.tsdf_gated
    if tsdf_fields:
        default = dataclasses.replace(default, tsdf=dataclasses.replace(default.tsdf, **tsdf_fields))
        print(f"TsdfConfig: {default.tsdf}")

    def values(text: str | None, fallback: object, parse) -> list:
        return [fallback] if text is None else [parse(v) for v in text.split(",")]

    variants = [dataclasses.replace(default, update_rule=r, tau_r=t, match_noise_px=n)
                for r in values(args.rules, default.update_rule, str)
                for t in values(args.tau, default.tau_r, float)
                for n in values(args.match_noise, default.match_noise_px,
                                lambda v: None if v.lower() == "none" else float(v))]
    rules = [_variant_name(c) for c in variants]
    where = (f"{args.dataset}" if args.dataset else
             f"held-out corridors ({args.preset} preset: {config.width}x{config.height}, {config.spp} spp, "
             f"{config.frames_per_sequence} frames {config.pose_stride} poses apart)")
    table: dict[tuple[str, str, str, str], dict[str, list[float]]] = {}
    t0 = time.perf_counter()
    n_seq = 0
    for level, frames, gt in sequences:
        n_seq += 1
        for map_name in maps:
            # the baselines use no R: tau_R and the rule leave them unchanged (within one map backend)
            baseline_rows: dict[str, dict] = {}
            for rule, variant in zip(rules, variants, strict=True):
                cmap = dataclasses.replace(variant, backend=map_name)
                for m in methods:
                    if METHODS[m].needs_reliability:
                        last = fuse_frames(frames, m, cmap, reliability=source, gt=gt,
                                           stride=config.costmap_stride, glass=glass).rows[-1]
                    else:
                        if m not in baseline_rows:
                            baseline_rows[m] = fuse_frames(frames, m, cmap, gt=gt,
                                                           stride=config.costmap_stride).rows[-1]
                        last = baseline_rows[m]
                    cell = table.setdefault((level, rule, m, map_name), {k: [] for k in _FIGURES.values()})
                    for key, name in _FIGURES.items():
                        cell[name].append(float(last.get(key, float("nan"))))
        print(f"fused {n_seq} sequences ({time.perf_counter() - t0:.0f} s)", flush=True)
        if args.json is not None:  # after every sequence, so a run cut short keeps what it fused
            _write_json(args.json, where, text, n_seq, maps, table)
    fuse_s = time.perf_counter() - t0
    print(f"\n## RGF on {n_seq} sequences of {where}")
    print(f"reliability: {text}; render and load {render_s:.0f} s, fusion {fuse_s:.0f} s\n")
    for map_name in maps:
        print(f"\n### map backend: {map_name}\n")
        print("| level | rule | method | FOR (↓) | FSR (↑) | OR (↑) | OR glass (↑) | OR without glass (↑) |")
        print("|---|---|---|---|---|---|---|---|")
        for (level, rule, m, mp), cell in sorted(table.items()):
            if mp == map_name:
                print(f"| {level} | {rule} | {m} | {_mean_ci(cell['FOR'])} | {_mean_ci(cell['FSR'])} | "
                      f"{_mean_ci(cell['OR'])} | {_mean_ci(cell['OR_glass'])} | {_mean_ci(cell['OR_other'])} |")
    if len(maps) > 1:
        print("\n### side by side (mean over sequences)\n")
        heads = [f"{k} {mp}" for k in ("FOR", "FSR", "OR", "OR without glass") for mp in maps]
        print("| level | rule | method | " + " | ".join(heads) + " |")
        print("|---|---|---|" + "---|" * len(heads))
        for level, rule, m in sorted({k[:3] for k in table}):
            row = [_mean(table, (level, rule, m, mp), k) for k in ("FOR", "FSR", "OR", "OR_other") for mp in maps]
            print(f"| {level} | {rule} | {m} | " + " | ".join(f"{v:.3f}" for v in row) + " |")
    if args.json is not None:
        print(f"\nwrote {args.json}")
    if not {"naive", "gating", "drm"} <= set(methods):
        return
    for map_name in maps:
        print(f"\n## Acceptance, map {map_name}: RGF issue (DRM+RGF OR >= naive - 0.05 and >= gating; FOR <= gating)"
              f" and TSDF issue (FOR <= gating; OR without glass >= naive - 0.05)")
        for rule in rules:
            for level in sorted({k[0] for k in table}):
                def mean(m: str, k: str, level: str = level, rule: str = rule, mp: str = map_name) -> float:
                    return _mean(table, (level, rule, m, mp), k)

                d_or, g_or, n_or = mean("drm", "OR"), mean("gating", "OR"), mean("naive", "OR")
                d_for, g_for = mean("drm", "FOR"), mean("gating", "FOR")
                checks = {"OR >= naive - 0.05": d_or >= n_or - 0.05, "OR >= gating": d_or >= g_or,
                          "FOR <= gating": d_for <= g_for}
                print(f"- {rule} {level}: OR {d_or:.3f} (naive {n_or:.3f}, gating {g_or:.3f}), FOR {d_for:.4f} "
                      f"(gating {g_for:.4f}, {d_for - g_for:+.4f}): "
                      + ", ".join(f"{k} {'ok' if v else 'MISSED'}" for k, v in checks.items()))
                d_other, n_other = mean("drm", "OR_other"), mean("naive", "OR_other")
                if np.isfinite(d_other) and np.isfinite(n_other):
                    ok = d_other >= n_other - 0.05
                    print(f"  OR without glass {d_other:.3f} against naive's {n_other:.3f} ({d_other - n_other:+.3f}):"
                          f" >= naive - 0.05 {'ok' if ok else 'MISSED'}")


_FIGURES = {"for": "FOR", "fsr": "FSR", "or": "OR", "or_glass": "OR_glass", "or_other": "OR_other"}
"""Row keys of ``fuse_frames`` -> the tables' figure names."""


def _field_value(text: str) -> tuple[str, object]:
    """'name=value' -> (name, the JSON value, else the string)."""
    name, sep, value = text.partition("=")
    if not sep:
        raise SystemExit(f"--tsdf wants FIELD=VALUE, got {text!r}")
    try:
        return name, json.loads(value)
    except ValueError:
        return name, value


def _write_json(path: Path, where: str, text: str, n_seq: int, maps: list[str], table: dict) -> None:
    """Every sequence's figures, per (level, rule, method, map), as JSON (NaN as null)."""
    from glaresim.jsonutil import json_ready

    rows = [{"level": k[0], "rule": k[1], "method": k[2], "map": k[3], **v} for k, v in sorted(table.items())]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(json_ready({"where": where, "reliability": text, "sequences": n_seq, "maps": maps,
                                           "rows": rows}), indent=1) + "\n")


def _mean(table: dict, key: tuple[str, str, str, str], figure: str) -> float:
    """Mean of one figure over the sequences (NaN where none is finite)."""
    v = np.asarray(table[key][figure], dtype=float)
    return float(np.nanmean(v)) if np.isfinite(v).any() else float("nan")


def _variant_name(c: CostmapConfig) -> str:
    """'rule tau noise' label of one CostmapConfig variant in the tables."""
    noise = "R" if c.match_noise_px is None else f"match {c.match_noise_px:g} px"
    return f"{c.update_rule} tau {c.tau_r:g} {noise}"


def _pipeline_sequences(config, cache: Path):
    """(level, frames, GroundTruthMap) of every held-out pipeline sequence (rendered when missing)."""
    from pipeline.fuse import ground_truth_for
    from pipeline.render import load_sequence, render_sequences

    for seed, folder in render_sequences(config, cache, print).items():
        for level in config.levels:
            spec = config.spec_of(level)
            frames = load_sequence(folder, spec)
            yield level, frames, ground_truth_for(spec, seed, [f.T_world_from_camera for f in frames],
                                                  frames[0].intrinsics)


def _dataset_sequences(folder: Path):
    """(scene name, frames, GroundTruthMap) of every (spec, seed) sequence of a glaresim dataset folder."""
    from glaresim import dataset
    from glaresim.sources import load_frames, scene_ground_truth

    reader = dataset.open(folder)
    for k in range(len(dict.fromkeys((r.spec, r.seed) for r in reader.records))):
        frames = load_frames(folder, k)
        yield str(frames[0].meta.get("scene")), frames, scene_ground_truth(frames)


if __name__ == "__main__":
    main()
