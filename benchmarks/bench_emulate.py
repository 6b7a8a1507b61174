"""Seconds per emulated D435 frame at 848x480 (both IR views + exact pass + RGB + matching + labels).

Run: ``.venv/bin/python benchmarks/bench_emulate.py [--frames N] [--width W --height H] [--spp S]
[--scene NAME] [--revision N | --revision3 | --revision4 | --rgb-width W | --lamp-samples N] [--rounds N]``
(or under pytest-benchmark: ``pytest benchmarks/bench_emulate.py --benchmark-only``). Prints the steady-state
time per frame and its parts, and each part as a share of the frame, measured in the same run. The scene is
the built-in mirror floor (a floor, a wall, the projector); scene loading is timed separately.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import time
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

TARGET_S = 1.0
"""Issue 3's target: one full frame at 848x480 on 2 cores in at most 1 s."""


@contextmanager
def stage_timers(emulator: Any, path_tracer: str = "path tracer (IR + RGB)") -> Iterator[dict[str, float]]:
    """Wrap the emulator's stages so that each adds its wall seconds to the yielded {stage: seconds}; the
    originals are put back on exit. ``path_tracer`` names the ``Emulator._render`` stage."""
    import glaresim.render.emulator as em_mod
    import glaresim.render.gt as gt_mod
    import glaresim.stereo as stereo_mod

    parts: dict[str, float] = defaultdict(float)

    def timed(name: str, fn: Any) -> Any:
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            t = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                parts[name] += time.perf_counter() - t
        return wrapper

    # the deterministic passes: trace_views (both views, lamps and dots) here; a --baseline revision from
    # before it has trace_lights (the shared trace, per view) and projector_radiance / lamp_radiance per view
    wrapped = {"trace_views": "lamp + projector pass (IR pair)",
               "trace_lights": "lamp + projector pass, shared rays (IR pair)",
               "projector_radiance": "projector pass (IR pair)", "lamp_radiance": "lamp pass (IR pair)"}
    # since the emulator's split the passes are called from glaresim.render.light_sources
    stage_mods = [em_mod, *(importlib.import_module(m) for m in ("glaresim.render.light_sources",)
                            if importlib.util.find_spec(m) is not None)]
    module_originals = {(mod, name): getattr(mod, name) for mod in stage_mods for name in wrapped
                        if hasattr(mod, name)}
    originals = (emulator._render, gt_mod.cast_ground_truth, stereo_mod.match, em_mod.compute_labels)
    emulator._render = timed(path_tracer, emulator._render)
    for (mod, name), fn in module_originals.items():
        setattr(mod, name, timed(wrapped[name], fn))
    gt_mod.cast_ground_truth = timed("exact pass", gt_mod.cast_ground_truth)
    stereo_mod.match = timed("matching", stereo_mod.match)
    em_mod.compute_labels = timed("labels", em_mod.compute_labels)
    try:
        yield parts
    finally:
        emulator._render, gt_mod.cast_ground_truth, stereo_mod.match, em_mod.compute_labels = originals
        for (mod, name), fn in module_originals.items():
            setattr(mod, name, fn)


def measure(frames: int = 3, width: int = 848, height: int = 480, spp: int | None = None,
            projector_mode: str = "analytic", scene: str | None = None, revision: int | None = None,
            rgb_width: int | None = None, lamp_samples: int | None = None) -> dict:
    """Time ``frames`` frames after one warm-up frame; returns mean seconds per frame and per part.

    ``projector_mode``: 'analytic' (the default deterministic dots) or 'path' (the baseline: Mitsuba's
    projector emitter in the path tracer); ``scene``: a shipped scene name instead of the built-in mirror
    floor (poses along its trajectory); ``revision``: an older emulator revision, 3, 4 or 5
    (``glaresim.render.emulator.revision_config``; 3: 2 x 2 lamp points, the RGB at the depth's width; 4: the
    RGB at most 424 wide with paths of up to 5 segments; 5: the raw 4-spp colour estimate instead of the colour
    imager model); ``rgb_width``: the RGB camera's rendered width
    (``EmulatorConfig.rgb_width``; None: the default, the depth's width up to 320); ``lamp_samples``: the
    lamp pass's points per emitter axis (``LampPassConfig.samples``; None: the default, 1).
    """
    import dataclasses

    from glaresim.render.builtin_scenes import mirror_floor_scene
    from glaresim.render.emulator import (
        Emulator,
        EmulatorConfig,
        ProjectorConfig,
        revision_config,
        with_resolution,
    )

    # path-traced dots need path-traced lamps too (EmulatorConfig refuses an analytic lamp pass beside them),
    # as `glaresim emulate --projector-mode path` sets them
    config = dataclasses.replace(with_resolution(EmulatorConfig(), width, height), spp=spp,
                                 projector=ProjectorConfig(mode=projector_mode),
                                 ambient_mode="analytic" if projector_mode == "analytic" else "path")
    if revision is not None:
        config = revision_config(revision, config)
    if rgb_width is not None:
        config = dataclasses.replace(config, rgb_width=rgb_width)
    if lamp_samples is not None:
        config = dataclasses.replace(config, lamp_pass=dataclasses.replace(config.lamp_pass, samples=lamp_samples))
    t0 = time.perf_counter()
    emulator = Emulator(scene if scene else mirror_floor_scene(), config)
    poses = list(emulator.source.trajectory) or [None]
    emulator.frame(pose=poses[0], seed=0)  # loads both Mitsuba scenes, compiles kernels
    first_s = time.perf_counter() - t0

    per_frame = []
    with stage_timers(emulator) as parts:
        t = time.perf_counter()
        for i in range(frames):
            t_frame = time.perf_counter()
            emulator.frame(pose=poses[(3 * (i + 1)) % len(poses)], seed=i + 1, frame_index=i + 1)
            per_frame.append(time.perf_counter() - t_frame)
        total = (time.perf_counter() - t) / frames
    per_frame.sort()
    out = {"seconds_per_frame": total, "first_frame_s": first_s, "spp": emulator.spp,
           "width": width, "height": height, "frame_min_s": per_frame[0],
           "frame_median_s": per_frame[len(per_frame) // 2]}
    out.update({k: v / frames for k, v in parts.items()})
    return out


def test_emulate_frame(benchmark):
    """pytest-benchmark entry: one 848x480 frame (steady state)."""
    from glaresim.render.builtin_scenes import mirror_floor_scene
    from glaresim.render.emulator import Emulator

    emulator = Emulator(mirror_floor_scene())
    emulator.frame(seed=0)
    benchmark.pedantic(lambda: emulator.frame(seed=1), rounds=3, iterations=1)


def _print(name: str, r: dict) -> None:
    total = r["seconds_per_frame"]
    print(f"[{name}] {r['width']}x{r['height']}, spp {r['spp']}: {total:.3f} s/frame "
          f"({total / TARGET_S:.2f} x the {TARGET_S:.1f} s target; per frame median {r['frame_median_s']:.3f} s, "
          f"fastest {r['frame_min_s']:.3f} s); first frame {r['first_frame_s']:.2f} s")
    for key, value in r.items():
        if key not in ("seconds_per_frame", "first_frame_s", "spp", "width", "height", "frame_min_s",
                       "frame_median_s"):
            print(f"  {key:<24} {value:.3f} s  ({value / total:.0%} of the frame)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=3)
    parser.add_argument("--width", type=int, default=848)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--spp", type=int, default=None)
    parser.add_argument("--scene", default=None, help="shipped scene name (default: built-in mirror floor)")
    parser.add_argument("--no-baseline", action="store_true",
                        help="skip the baseline run (path-traced dots and lamps: Mitsuba's projector emitter, "
                             "same spp)")
    parser.add_argument("--revision", type=int, default=None, metavar="N",
                        help="time the default against revision N (revision_config(N); e.g. 5: the raw colour "
                             "estimate before the colour imager model) in the same run")
    parser.add_argument("--revision3", action="store_true",
                        help="time the default against revision 3 (revision_config(3)) in the same run")
    parser.add_argument("--revision4", action="store_true",
                        help="time the default against revision 4 (revision_config(4): the RGB 424 wide, 5 "
                             "segments) in the same run")
    parser.add_argument("--rgb-width", type=int, default=None, metavar="W",
                        help="time the RGB camera rendered W pixels wide (EmulatorConfig.rgb_width) against the "
                             "default (the depth's width up to 320) in the same run")
    parser.add_argument("--lamp-samples", type=int, default=None, metavar="N",
                        help="time the lamp pass with N x N points per emitter (LampPassConfig.samples) against the "
                             "default (1) in the same run; with --rgb-width W, both levers together")
    parser.add_argument("--rounds", type=int, default=1,
                        help="with a comparison: time the configurations this many times in alternation and "
                             "report the median ratio")
    args = parser.parse_args()
    if args.lamp_samples is not None:
        runs = [("default", {}), (f"lamp samples {args.lamp_samples}", {"lamp_samples": args.lamp_samples})]
        if args.rgb_width is not None:
            runs.append((f"lamp samples {args.lamp_samples}, RGB {args.rgb_width} wide",
                         {"lamp_samples": args.lamp_samples, "rgb_width": args.rgb_width}))
        _compare(args, runs)
    elif args.rgb_width is not None:
        _compare(args, [("RGB at the default width", {}),
                        (f"RGB {args.rgb_width} wide", {"rgb_width": args.rgb_width})])
    elif args.revision is not None or args.revision3 or args.revision4:
        from glaresim.jobs import EMULATOR_REVISION
        from glaresim.render.emulator import revision_config

        old = args.revision if args.revision is not None else 3 if args.revision3 else 4
        try:
            revision_config(old)  # an unknown revision fails before any process is spawned
        except ValueError as err:
            parser.error(str(err))
        _compare(args, [(f"revision {old}", {"revision": old}), (f"revision {EMULATOR_REVISION} (default)", {})])
    else:
        _projector_modes(args)


def measure_isolated(**kwargs: Any) -> dict:
    """``measure(**kwargs)`` in a fresh Python process of its own, one after the other.

    Every Mitsuba scene alive in a process slows each later render there (drjit traces the virtual calls
    over every registered BSDF and emitter instance): a revision-5 corridor_L2 frame at 424x240 took 0.75 s
    timed after a revision-4 emulator in the same process and 0.46-0.48 s alone, minutes apart. So each
    configuration of a comparison runs alone, in turn, in the same run.
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return pool.submit(measure, **kwargs).result()


def _compare(args: argparse.Namespace, runs: list[tuple[str, dict]]) -> None:
    """Time each (name, ``measure`` keywords) in turn in this run, each in a process of its own
    (``measure_isolated``), ``--rounds`` times in alternation; print each and its ratio to the first (the
    median over the rounds)."""
    results: dict[str, list[dict]] = {name: [] for name, _ in runs}
    for round_index in range(args.rounds):
        for name, kwargs in runs:
            r = measure_isolated(frames=args.frames, width=args.width, height=args.height, spp=args.spp,
                                 scene=args.scene, **kwargs)
            results[name].append(r)
            _print(name if args.rounds == 1 else f"{name}, round {round_index + 1}", r)
    (base_name, base), *rest = results.items()
    for name, rs in rest:
        ratios = sorted(r["seconds_per_frame"] / b["seconds_per_frame"] for r, b in zip(rs, base, strict=True))
        print(f"{name} / {base_name}, time per frame (same run, each alone in its process): "
              f"{ratios[len(ratios) // 2]:.2f} x" + (f" (rounds: {', '.join(f'{x:.2f}' for x in ratios)})"
                                                    if len(ratios) > 1 else ""))


def _projector_modes(args: argparse.Namespace) -> None:
    """Analytic against path-traced dots (and lamps), the same spp, in this run (each in its own process)."""
    runs = [("analytic dots", "analytic")] + ([] if args.no_baseline else [("path-traced dots", "path")])
    results = {}
    for name, mode in runs:
        r = measure_isolated(frames=args.frames, width=args.width, height=args.height, spp=args.spp,
                             projector_mode=mode, scene=args.scene)
        results[name] = r
        _print(name, r)
    if len(results) == 2:
        ratio = results["analytic dots"]["seconds_per_frame"] / results["path-traced dots"]["seconds_per_frame"]
        print(f"analytic / path-traced time per frame (same run, same spp): {ratio:.2f} x")


if __name__ == "__main__":
    main()
