"""The ``glaresim`` command line: parses arguments and calls library functions, nothing more.

Each subcommand has an ``_add_<name>`` function that declares its arguments (their types are the parsers
of ``glaresim.cliargs``; every sub-command's ``--help`` ends with an example) and a ``_cmd_<name>`` function
that calls the library and prints what it returns; errors of type GlaresimError become one line on stderr
and exit status 2, as argparse's own usage errors do.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Sequence
from pathlib import Path

from glaresim import __version__
from glaresim.cliargs import float_list, int_list, knob, name_list, positive_int, seed_list, size
from glaresim.config import TAU_R_PAPER, CostmapConfig
from glaresim.errors import ConfigError, GlaresimError

__all__ = ["build_parser", "main"]

_REFINE_CHOICES = ("auto", "scaled", "always", "never")
"""``--refine`` names: the keys of ``glaresim.drm.infer.REFINE_MODES`` (spelt out here so that ``--help``
does not import torch)."""
_BACKEND_CHOICES = ("auto", "onnxruntime", "torch")
"""``--backend`` names: ``glaresim.drm.infer.BACKENDS``."""
_MAP_CHOICES = ("grid", "tsdf")
"""``--map`` names: ``glaresim.costmap.BACKENDS`` (spelt out here: importing the TSDF backend loads numba)."""


def _parser(sub: argparse._SubParsersAction, name: str, summary: str, *examples: str) -> argparse.ArgumentParser:
    """A sub-command's parser whose ``--help`` ends with ``examples`` (whole command lines), kept as written."""
    label = "Example" if len(examples) == 1 else "Examples"
    epilog = f"{label}:\n" + "\n".join(f"  {line}" for line in examples)
    return sub.add_parser(name, help=summary, epilog=epilog, formatter_class=argparse.RawDescriptionHelpFormatter)


def _add_map(p: argparse.ArgumentParser) -> None:
    """The ``--map`` flag (``CostmapConfig.backend``; ``--backend`` is DRM-Net's inference engine)."""
    p.add_argument("--map", choices=_MAP_CHOICES, default="grid",
                   help="map backend the costmaps are fused into: grid (2-D occupancy grid, default) or tsdf "
                        "(nvblox-style TSDF and its 2-D slice)")


def _add_glass(p: argparse.ArgumentParser, used_by: str) -> None:
    """The ``--glass`` flag: the glass source of 'drm-glass' (``_glass_source`` resolves it)."""
    p.add_argument("--glass", default=None, metavar="gt|PATH",
                   help=f"glass source of drm-glass ({used_by}): gt (the oracle: material_id 4 at the exact depth, "
                        "emulated frames only) or a glass-head weight file (glaresim drm glass-train); default "
                        "models/glass.safetensors when it exists")


def _glass_source(value: str | None, required: bool):
    """The glass source ``--glass`` names: the oracle for 'gt', else ``GlassHead.load(PATH)``; without the flag
    the shipped models/glass.safetensors when it exists, else None (a ConfigError when ``required``)."""
    from glaresim.costmap import glass_from_ground_truth
    from glaresim.shipped import shipped_glass_head

    oracles = {"gt": glass_from_ground_truth}
    if value in oracles:
        return oracles[value]
    path = Path(value) if value is not None else shipped_glass_head()
    if value is None and not path.is_file():
        if required:
            msg = ("method 'drm-glass' needs a glass source and models/glass.safetensors does not exist: pass "
                   "--glass gt (the oracle, emulated frames) or --glass PATH (glass-head weights)")
            raise ConfigError(msg, key="glass")
        return None
    from glaresim.drm.glass import GlassHead  # lazily: torch, and only when a head is asked for

    return GlassHead.load(path)


def _add_doctor(sub: argparse._SubParsersAction) -> None:
    p = _parser(sub, "doctor", "print versions, the Mitsuba variant and libLLVM in use", "glaresim doctor")
    p.set_defaults(func=_cmd_doctor)


def _cmd_doctor(args: argparse.Namespace) -> int:
    from glaresim.doctor import run_checks

    checks = run_checks()
    width = max(len(c.name) for c in checks)
    for c in checks:
        mark = "ok " if c.ok else ("!! " if c.required else "-- ")
        print(f"{mark}{c.name:<{width}}  {c.value}")
    missing = [c for c in checks if c.required and not c.ok]
    if missing:
        print(f"glaresim doctor: {len(missing)} required item(s) missing: " + ", ".join(c.name for c in missing),
              file=sys.stderr)
        return 1
    return 0


def _add_demo(sub: argparse._SubParsersAction) -> None:
    p = _parser(sub, "demo", "emulate a D435 in the L2 corridor, DRM reliability, naive vs RGF costmaps",
                "glaresim demo --out demo-out --frames 8", "glaresim demo --out demo-tsdf --map tsdf")
    p.add_argument("--out", type=Path, default=Path("demo-out"), help="output folder (default: demo-out)")
    p.add_argument("--width", type=int, default=424)
    p.add_argument("--height", type=int, default=240)
    p.add_argument("--frames", type=int, default=8, help="frames along the trajectory (default 8)")
    p.add_argument("--stride", type=int, default=6,
                   help="trajectory pose stride between frames (default 6: 0.2 s apart at 30 fps)")
    p.add_argument("--spp", type=int, default=None, help="samples per pixel (default: the emulator's)")
    p.add_argument("--model", type=Path, default=None, help="DRM weights (default: the shipped model)")
    _add_glass(p, "the demo adds drm-glass when one is available")
    _add_map(p)
    p.set_defaults(func=_cmd_demo)


def _cmd_demo(args: argparse.Namespace) -> int:
    from glaresim.demo import run_demo

    result = run_demo(args.out, width=args.width, height=args.height, frames=args.frames, stride=args.stride,
                      spp=args.spp, model=args.model, map_backend=args.map,
                      glass=_glass_source(args.glass, required=False))
    for key, value in result.summary.items():
        print(f"{key}: {value}")
    print(f"wrote {', '.join(sorted(p.name for p in result.out_dir.iterdir()))} to {result.out_dir}")
    return 0


def _add_render(sub: argparse._SubParsersAction) -> None:
    p = _parser(sub, "render", "render frames of scene specs into a sharded dataset folder (resumable)",
                "glaresim render corridor_L0 corridor_L1 corridor_L2 --frames 40 --stride 25 --seed 0-9 "
                "--out data/corridors")
    p.add_argument("specs", nargs="+", metavar="SPEC", help="shipped scene name or spec YAML path")
    p.add_argument("--frames", type=int, required=True,
                   help="sampled poses per spec: trajectory poses 0, S, ..., (N-1) S for --stride S")
    p.add_argument("--out", type=Path, required=True, help="dataset folder (a rerun resumes it)")
    p.add_argument("--seed", type=seed_list, default=[0],
                   help="scene build seed(s): 3, 0-9 or 0,4,7; each (spec, seed) is one scene (default 0)")
    p.add_argument("--stride", type=int, default=1,
                   help="trajectory pose stride between frames (default 1: consecutive 30 fps poses)")
    p.add_argument("--burst", type=int, default=1, metavar="N",
                   help="render N consecutive 30 fps poses at each sampled pose (1..stride; 2 gives every second "
                        "frame its previous one, for DRM-Net's |delta depth| input; default 1)")
    p.add_argument("--width", type=int, default=848, help="depth/IR width in pixels (default 848)")
    p.add_argument("--height", type=int, default=480, help="depth/IR height in pixels (default 480)")
    p.add_argument("--spp", type=int, default=None, help="samples per pixel (default: the emulator's)")
    p.add_argument("--reference-renders", type=int, default=0, metavar="N",
                   help="store in every frame the temporally filtered reference depth (median of N more renders "
                   "of its pose; N + 1 renders per frame); part of the config hash (default 0: none)")
    p.add_argument("--rgb-width", type=int, default=None, metavar="W",
                   help="render the RGB camera W pixels wide (height in proportion), then align it to the depth "
                        "as always (default: the depth's width up to 320, DRM-Net's input, since emulator "
                        "revision 5; 424 gives revision 4's); part of the config hash")
    p.add_argument("--rgb-spp", type=int, default=None, metavar="N",
                   help="the RGB camera's samples per pixel (default: the emulator's, 4); part of the config hash")
    p.add_argument("--ir-solid-glass", choices=("refract", "thin"), default=None,
                   help="the IR views' model of solid glass (cups, bottles): 'refract' (the default) or 'thin' "
                        "(the dots pass to what is behind it, as through a real thin-walled vessel); part of "
                        "the config hash")
    p.add_argument("--rgb-direct", choices=("path", "lamp_pass"), default=None,
                   help="how the RGB camera's linear image is made: 'path' (the default) path traces every "
                        "light and denoises the estimate; 'lamp_pass' takes the lamps' direct light from a "
                        "deterministic pass and only the indirect light from a coarse denoised estimate; part "
                        "of the config hash where not the default")
    p.add_argument("--workers", type=int, default=None,
                   help="0 = in this process; N = local process pool of N (default: all cores)")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="run shards on Ray: 'auto' (running cluster), 'local', or a cluster address")
    p.add_argument("--shard-size", type=int, default=None, help="frames per shard (default 16)")
    p.add_argument("--producer", default=None, metavar="MODULE:FUNC",
                   help="frame producer (spec, seed, frame_index, config) -> Frame (default: scene + emulator)")
    p.add_argument("--config-factory", default=None, metavar="MODULE:FUNC",
                   help="(width, height, spp) -> the producer's config (default: an EmulatorConfig)")
    p.add_argument("--progress", choices=("auto", "bar", "log", "off"), default="auto",
                   help="progress bar on a terminal, log lines otherwise (default auto)")
    p.set_defaults(func=_cmd_render)


def _cmd_render(args: argparse.Namespace) -> int:
    import logging

    from glaresim import jobs

    logging.basicConfig(level=logging.INFO, format="%(asctime)s glaresim: %(message)s", stream=sys.stderr)
    factory = jobs.resolve_producer(args.config_factory) if args.config_factory else jobs.emulator_config
    config = jobs.with_reference_renders(factory(args.width, args.height, args.spp), args.reference_renders)
    config = jobs.with_rgb_spp(jobs.with_rgb_width(config, args.rgb_width), args.rgb_spp)
    config = jobs.with_render_flags(config, solid_glass=args.ir_solid_glass, rgb_direct=args.rgb_direct)
    result = jobs.render_dataset(
        args.specs, args.out, args.frames, config, seed=args.seed if len(args.seed) > 1 else args.seed[0],
        stride=args.stride, burst=args.burst,
        shard_size=args.shard_size or jobs.DEFAULT_SHARD_SIZE, workers=args.workers, ray_address=args.ray,
        producer=args.producer or jobs.DEFAULT_PRODUCER, progress=args.progress,
    )
    rate = result.rendered / result.seconds if result.seconds > 0 else 0.0
    print(f"rendered {result.rendered} frames ({result.skipped} already done) of {result.frames_total} "
          f"in {result.seconds:.1f} s ({rate:.2f} frames/s, {result.backend}) -> {result.out_dir}")
    return 0


def _add_dataset(sub: argparse._SubParsersAction) -> None:
    p = _parser(sub, "dataset", "check or summarise a rendered dataset folder",
                "glaresim dataset verify data/corridors", "glaresim dataset stats data/corridors")
    dsub = p.add_subparsers(dest="dataset_command", required=True, metavar="ACTION")
    v = _parser(dsub, "verify", "check every file against the manifests (exit 1 if anything is wrong)",
                "glaresim dataset verify data/corridors --decode")
    v.add_argument("dir", type=Path)
    v.add_argument("--decode", action="store_true", help="also decode every EXR file")
    v.set_defaults(func=_cmd_dataset_verify)
    s = _parser(dsub, "stats", "per glare level: frames, hole/spike rate, RMSE, reliable share; error-vs-range "
                "histograms", "glaresim dataset stats data/corridors --out data/corridors/stats")
    s.add_argument("dir", type=Path)
    s.add_argument("--out", type=Path, default=None, help="where to write PNGs + stats.json (default DIR/stats)")
    s.set_defaults(func=_cmd_dataset_stats)


def _cmd_dataset_verify(args: argparse.Namespace) -> int:
    from glaresim.dataset import verify_dataset

    report = verify_dataset(args.dir, decode=args.decode)
    for line in report.lines():
        print(line)
    return 0 if report.ok else 1


def _cmd_dataset_stats(args: argparse.Namespace) -> int:
    from glaresim.dataset.stats import dataset_stats, write_stats
    from glaresim.dataset.verify import STATS_DIR

    stats = dataset_stats(args.dir)
    for line in stats.table():
        print(line)
    written = write_stats(stats, args.out or args.dir / STATS_DIR)
    print(f"wrote {', '.join(p.name for p in written)} to {written[0].parent}")
    return 0


def _add_emulate(sub: argparse._SubParsersAction) -> None:
    p = _parser(sub, "emulate", "emulate one D435 frame of a scene: IR pair, RGB, depth, exact depth, labels, "
                "side-by-side PNG + summary.json",
                "glaresim emulate corridor_L2 --width 424 --height 240 --seed 3 --out out/corridor_L2")
    p.add_argument("scene", metavar="SCENE",
                   help="shipped scene name (plane, mirror_floor, glass_pane, corridors...), spec file, or "
                   "builtin:<name> (wall, wall_1m, mirror_floor, glass_pane)")
    p.add_argument("--pose", default=None,
                   help="16 comma-separated numbers (row-major T_world_from_camera) or x,y,height,pitch_down_deg"
                   "[,yaw_deg]; default: the scene's first camera pose")
    p.add_argument("--preset", default="default", help="D4 preset name (default, high_accuracy) or JSON file")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--width", type=int, default=848, help="depth/IR width in pixels (default 848)")
    p.add_argument("--height", type=int, default=480, help="depth/IR height in pixels (default 480)")
    p.add_argument("--spp", type=int, default=None, help="IR samples per pixel (default: 4 at 848x480)")
    p.add_argument("--seed", type=int, default=0, help="render/noise seed and scene build seed (default 0)")
    p.add_argument("--no-projector", action="store_true", help="switch the dot projector off")
    p.add_argument("--projector-mode", choices=("analytic", "path"), default="analytic",
                   help="dots from the deterministic pass (default) or Mitsuba's projector emitter in the path tracer "
                   "(the lamps are then path traced too)")
    p.add_argument("--reference-renders", type=int, default=0, metavar="N",
                   help="also make the temporally filtered reference (median of N more renders of the pose with "
                   "their own seeds): depth_ref_temporal.exr and summary.json 'temporal_reference' (default 0)")
    p.set_defaults(func=_cmd_emulate)


def _cmd_emulate(args: argparse.Namespace) -> int:
    from glaresim.render.emulator import Emulator, EmulatorConfig, with_projector, with_resolution
    from glaresim.render.outputs import parse_pose, write_frame_outputs

    config = dataclasses.replace(with_resolution(EmulatorConfig(), args.width, args.height), preset=args.preset,
                                 spp=args.spp, reference_renders=args.reference_renders)
    config = with_projector(config, args.projector_mode, enabled=not args.no_projector)
    emulator = Emulator(args.scene, config, scene_seed=args.seed)
    frame = emulator.frame(parse_pose(args.pose) if args.pose else None, seed=args.seed)
    summary = write_frame_outputs(frame, args.out)
    for key in ("hole_rate", "spike_rate", "rmse_m"):
        print(f"{key}: {summary[key]:.4f}")
    temporal = summary.get("temporal_reference")
    if temporal is not None:
        print(f"against the temporal reference ({temporal['renders']} renders, "
              f"{100 * temporal['reference_coverage']:.1f} % of the pixels):")
        for key in ("hole_rate", "spike_rate", "rmse_m"):
            print(f"  {key}: {temporal[key]:.4f}")
    print(f"wrote {', '.join(sorted(p.name for p in args.out.iterdir()))} to {args.out}")
    return 0


def _add_scene(sub: argparse._SubParsersAction) -> None:
    p = _parser(sub, "scene", "scene specs: list the shipped ones, draw one from above",
                "glaresim scene list", "glaresim scene show corridor_L2 --seed 3 --out corridor.png")
    scene_sub = p.add_subparsers(dest="scene_command", required=True, metavar="SUBCOMMAND")
    ls = _parser(scene_sub, "list", "list the shipped scene specs (scenes/*.yaml)", "glaresim scene list")
    ls.set_defaults(func=_cmd_scene_list)
    show = _parser(scene_sub, "show", "write a top-down PNG: geometry, materials, lights, trajectory, GT grid",
                   "glaresim scene show mirror_floor --set wall_distance_m=3 --set floor.roughness=0.01 "
                   "--out mirror_floor.png")
    show.add_argument("spec", help="a shipped scene name (see `glaresim scene list`) or a spec .yaml path")
    show.add_argument("--seed", type=int, default=0, help="build seed (default 0)")
    show.add_argument("--out", type=Path, default=None, help="output PNG (default: <name>_seed<N>.png)")
    show.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                      help="override a spec key, e.g. --set floor.roughness=0.01 (repeatable; VALUE is YAML)")
    show.set_defaults(func=_cmd_scene_show)


def _cmd_scene_list(args: argparse.Namespace) -> int:
    from glaresim.scene.topdown import describe_specs

    rows = describe_specs()
    width = max(len(r["name"]) for r in rows) if rows else 0
    for r in rows:
        print(f"{r['name']:<{width}}  {r['layout']:<12} {r['glare_level'] or '-':<3} {r['description']}")
    return 0


def _cmd_scene_show(args: argparse.Namespace) -> int:
    from glaresim.scene.topdown import parse_overrides, show_scene

    summary = show_scene(args.spec, args.seed, args.out, overrides=parse_overrides(args.set))
    for key, value in summary.items():
        print(f"{key}: {value}")
    return 0


def _add_fuse(sub: argparse._SubParsersAction) -> None:
    p = _parser(sub, "fuse", "fuse a sequence of frames into a local costmap with one method",
                "glaresim fuse data/heldout --method drm --sequence 0 --out fuse-drm",
                "glaresim fuse data/heldout --method drm --map tsdf --out fuse-drm-tsdf",
                "glaresim fuse data/heldout --method drm-glass --glass gt --out fuse-drm-glass")
    p.add_argument("input", help="a dataset folder, a real recording, or synthetic:corridor (scripted stand-in)")
    from glaresim.costmap import METHODS  # the registry: every registered method is a choice

    p.add_argument("--method", required=True, choices=tuple(METHODS))
    p.add_argument("--model", type=Path, default=None, help="DRM weight file for --method drm (default: shipped)")
    p.add_argument("--oracle", action="store_true",
                   help="--method drm with the oracle reliability (soft target vs the frames' reference depth)")
    p.add_argument("--sequence", type=int, default=0, help="which (scene, seed) sequence of a dataset (default 0)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    _add_glass(p, "read by --method drm-glass only")
    _add_map(p)
    p.set_defaults(func=_cmd_fuse)


def _cmd_fuse(args: argparse.Namespace) -> int:
    from glaresim.costmap import METHODS, fuse_frames, write_fuse_outputs
    from glaresim.sources import load_frames, scene_ground_truth

    frames = load_frames(args.input, args.sequence)
    reliability = None
    if METHODS[args.method].needs_reliability:
        if args.oracle:
            from glaresim.costmap.synthetic import oracle_reliability as reliability
        else:
            from glaresim.drm.infer import Reliability

            reliability = Reliability(args.model)
    glass = _glass_source(args.glass, required=True) if METHODS[args.method].needs_glass else None
    gt = scene_ground_truth(frames)
    result = fuse_frames(frames, args.method, CostmapConfig(backend=args.map), reliability=reliability, gt=gt,
                         snapshot_every=max(len(frames) // 8, 1), glass=glass)
    written = write_fuse_outputs(result, args.out)
    print(f"frames: {len(frames)}  method: {args.method}  map: {args.map}")
    if gt is not None:
        last = result.rows[-1]
        recall = "".join(f"  {name}: {last[key]:.4f}" for key, name in (("or", "OR"), ("or_glass", "OR glass"),
                                                                           ("or_other", "OR other"))
                         if key in last)
        print(f"FOR: {last['for']:.4f}  FSR: {last['fsr']:.4f}{recall}  lethal cells: {last['lethal_cells']}"
              "  (final map)")
    print(f"wrote {', '.join(p.name for p in written)} to {args.out}")
    return 0


def _add_reproduce(sub: argparse._SubParsersAction) -> None:
    p = _parser(sub, "reproduce", "run the paper's evaluation (Tables IV-VII, Figs. 3-4) on held-out corridors",
                "glaresim reproduce --out results --quick", "glaresim reproduce --out results-tsdf --quick --map tsdf")
    p.add_argument("--out", type=Path, required=True, help="results folder (resumable: cached stages are reused)")
    speed = p.add_mutually_exclusive_group()
    speed.add_argument("--quick", action="store_true", help="small renders and few sequences (minutes on 2 cores)")
    speed.add_argument("--tiny", action="store_true", help="smallest settings (the test's smoke run)")
    p.add_argument("--cache", type=Path, default=None,
                   help="folder of the stage caches (renders, per-sequence results); default OUT/cache")
    p.add_argument("--config", type=Path, default=None, help="JSON/YAML file of ReproConfig fields to override")
    p.add_argument("--reliability", choices=("drm", "oracle"), default=None,
                   help="R source of DRM+RGF: DRM-Net weights (default) or the oracle soft target (development)")
    p.add_argument("--model", type=Path, default=None, help="DRM weight file (default: models/drm.safetensors)")
    p.add_argument("--sequences", type=int, default=None, help="held-out sequences per glare level")
    p.add_argument("--frames", type=int, default=None, help="frames per sequence")
    p.add_argument("--resolution", type=size, default=None, metavar="WxH",
                   help="sequence render size WxH, e.g. 212x120")
    p.add_argument("--nav-trials", type=int, default=None, help="closed-loop scenarios per level")
    p.add_argument("--workers", type=int, default=None, help="render processes (0 = in this process)")
    p.add_argument("--map", choices=_MAP_CHOICES, default=None,
                   help="map backend of every costmap (ReproConfig.map): grid or tsdf (default: the config's, grid)")
    p.add_argument("--glass", default=None, metavar="gt|head|PATH",
                   help="glass source of drm-glass (ReproConfig.glass), which then runs after drm: gt (the oracle), "
                        "head (models/glass.safetensors) or a glass-head weight file (default: the config's, none)")
    p.add_argument("--nav-allow-unknown", choices=("true", "false"), default=None,
                   help="whether the trials' planner may cross unknown cells (ReproConfig.nav_allow_unknown, Nav2's "
                        "allow_unknown; default: the config's, true)")
    p.set_defaults(func=_cmd_reproduce)


def _cmd_reproduce(args: argparse.Namespace) -> int:
    import shlex

    try:
        import pipeline
    except ImportError as err:
        msg = f"the 'pipeline' package (repository top level) cannot be imported ({err}); run from the repository root"
        raise ConfigError(msg, key="pipeline") from err
    width, height = args.resolution or (None, None)
    preset = "tiny" if args.tiny else "quick" if args.quick else "full"
    config = pipeline.load_config(
        preset, args.config, reliability=args.reliability, model_path=str(args.model) if args.model else None,
        sequences_per_level=args.sequences, frames_per_sequence=args.frames, width=width, height=height,
        nav_trials_per_level=args.nav_trials, workers=args.workers, map=args.map, glass=args.glass,
        nav_allow_unknown=None if args.nav_allow_unknown is None else args.nav_allow_unknown == "true")
    # the command line as the results' README shows it (flags in a fixed order, --resolution as WxH)
    words = ["glaresim", "reproduce", "--out", str(args.out)] + (["--tiny"] if args.tiny else []) + (
        ["--quick"] if args.quick else [])
    for flag in ("cache", "config", "reliability", "model", "sequences", "frames", "resolution", "nav_trials",
                 "workers", "map", "glass", "nav_allow_unknown"):
        if getattr(args, flag) is not None:
            words += [f"--{flag.replace('_', '-')}", str(getattr(args, flag))]
    command = " ".join(shlex.quote(w) for w in words)
    result = pipeline.reproduce(config, args.out, log=lambda line: print(line, file=sys.stderr, flush=True),
                                command=command, cache=args.cache)
    print((args.out / "tables.md").read_text())
    print(f"wall time {result['meta']['wall_time_s']:.0f} s; wrote results.json, tables.md, figures and README.md "
          f"to {args.out}")
    return 0


def _add_train(sub: argparse._SubParsersAction) -> None:
    p = _parser(sub, "train", "train DRM-Net on a rendered dataset folder, or plot a metrics log (--plot)",
                "glaresim train data/corridors --out models/drm.safetensors --epochs 30",
                "glaresim train --plot models/drm.safetensors.log.jsonl --png curves.png")
    p.add_argument("dataset", type=Path, nargs="*",
                   help="dataset folder(s) (glaresim.dataset); several are pooled and split by scene")
    p.add_argument("--out", type=Path, default=Path("models/drm.safetensors"),
                   help="weight file to write (default models/drm.safetensors)")
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--batch-size", type=int, default=8)
    p.add_argument("--lr", type=float, default=2e-3, help="peak AdamW learning rate")
    p.add_argument("--target", choices=("soft", "binary"), default="soft",
                   help="reliability target: soft (paper eq. 3) or binary (eq. 2)")
    p.add_argument("--loss", choices=("l1", "bce"), default="l1",
                   help="per-pixel loss: l1 (paper eq. 4) or bce (binary cross-entropy of R against the target)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--val-fraction", type=float, default=0.2, help="share of scenes held out per glare level")
    p.add_argument("--no-temporal", action="store_true",
                   help="train without the |delta depth| channel (always 0; for datasets without consecutive frames)")
    p.add_argument("--max-steps", type=int, default=None, help="stop after this many optimizer steps")
    p.add_argument("--device", default="cpu", help="torch device (cpu is deterministic)")
    p.add_argument("--log", type=Path, default=None, help="metrics log, JSON lines (default OUT.log.jsonl)")
    p.add_argument("--no-resume", action="store_true", help="ignore an existing checkpoint in OUT.ckpt/")
    p.add_argument("--init", type=Path, default=None, metavar="WEIGHTS",
                   help="start from these DRM weights (fine-tuning) instead of a random initialisation")
    p.add_argument("--cache", action="store_true",
                   help="keep decoded items in memory (~2.5 MB per frame at 320x240): later epochs skip EXR decoding")
    p.add_argument("--plot", type=Path, default=None, metavar="LOG",
                   help="instead of training: plot this metrics log to a PNG (--png, default LOG.png)")
    p.add_argument("--png", type=Path, default=None, help="PNG written by --plot")
    p.set_defaults(func=_cmd_train)


def _cmd_train(args: argparse.Namespace) -> int:
    import datetime
    import logging

    from glaresim.drm.train import TrainConfig, plot_log, train_from_directory, without_temporal

    if args.plot is not None:
        png = plot_log(args.plot, args.png or args.plot.with_name(args.plot.name + ".png"))
        print(f"wrote {png}")
        return 0
    if not args.dataset:
        msg = "glaresim train needs a DATASET folder (or --plot LOG)"
        raise ConfigError(msg, key="dataset")
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    config = TrainConfig(
        epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, target=args.target, loss=args.loss,
        seed=args.seed, val_fraction=args.val_fraction, max_steps=args.max_steps, device=args.device,
    )
    if args.no_temporal:
        config = without_temporal(config)
    result = train_from_directory(args.dataset, args.out, config, log_path=args.log, resume=not args.no_resume,
                                  cache=args.cache, init_path=args.init,
                                  info={"trained_on": datetime.date.today().isoformat()})
    last = result.history[-1] if result.history else {}
    print(f"trained {result.steps} steps; last epoch: train loss {last.get('train_loss')}, "
          f"val AUPRC {last.get('val_auprc')}, val F1 {last.get('val_f1')}; wrote {result.out_path}")
    return 0


def _add_drm(sub: argparse._SubParsersAction) -> None:
    p = _parser(sub, "drm", "DRM-Net weights: export to ONNX, evaluate on a dataset, show info",
                "glaresim drm eval data/heldout --out eval.json", "glaresim drm info")
    dsub = p.add_subparsers(dest="drm_command", required=True, metavar="ACTION")
    e = _parser(dsub, "export", "write the ONNX graph of a weight file",
                "glaresim drm export --model models/drm.safetensors --out drm.onnx")
    e.add_argument("--model", type=Path, default=None, help="weight file (default: the shipped one)")
    e.add_argument("--out", type=Path, required=True, help="ONNX file to write")
    e.add_argument("--opset", type=int, default=17)
    e.set_defaults(func=_cmd_drm_export)
    v = _parser(dsub, "eval", "AUPRC / F1 at tau per glare level against validity, variance and residual baselines",
                "glaresim drm eval data/heldout --model models/drm.safetensors --scenes corridor_L2 --out eval.json "
                "--png models/reliability_diagram.png")
    v.add_argument("dataset", type=Path, help="dataset folder (glaresim.dataset)")
    v.add_argument("--model", type=Path, default=None, help="weight file (default: the shipped one)")
    v.add_argument("--scenes", type=name_list, default=None,
                   help="comma-separated scene names to evaluate (default: all)")
    v.add_argument("--backend", choices=_BACKEND_CHOICES, default="auto")
    v.add_argument("--tau", type=float, default=TAU_R_PAPER)
    v.add_argument("--out", type=Path, default=None, help="also write the report as JSON here")
    v.add_argument("--refine", choices=_REFINE_CHOICES, default="scaled",
                   help="the weight file's native refinement: at every size with windows scaled to the width "
                   "(scaled, default), on frames of its fit size only (auto), always with the fitted windows, never")
    v.add_argument("--calibrate", choices=("auto", "never"), default="auto",
                   help="the weight file's reliability calibration (R -> P(reliable)): applied (auto) or not")
    v.add_argument("--precision", choices=("float", "int8"), default="float",
                   help="network precision (int8: quantised by onnxruntime at load time, onnxruntime backend only)")
    v.add_argument("--png", type=Path, default=None,
                   help="also write DRM's reliability diagram per glare level here (PNG; the model card links it)")
    v.set_defaults(func=_cmd_drm_eval)
    r = _parser(dsub, "refine", "fit the native-resolution refinement (DRM R fused with log-depth residuals) on "
                "training frames and store it in the weight file",
                "glaresim drm refine data/corridors --model models/drm.safetensors --tables 16")
    r.add_argument("datasets", nargs="+", type=Path, metavar="DATASET",
                   help="dataset folder(s) of TRAINING frames at the native resolution (never the held-out ones)")
    r.add_argument("--model", type=Path, default=None, help="weight file (default: the shipped one)")
    r.add_argument("--out", type=Path, default=None, help="write a copy with the refinement (default: in place)")
    r.add_argument("--windows", type=int_list, default="5,11,21",
                   help="residual window sides in native pixels (odd)")
    r.add_argument("--pixels-per-frame", type=positive_int, default=20000, help="valid pixels sampled per frame")
    r.add_argument("--every", type=positive_int, default=1, help="use every k-th frame")
    r.add_argument("--target", choices=("soft", "binary"), default="soft")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--tables", type=int, default=0, metavar="BINS",
                   help="also fit a lookup table per pair of features with BINS bins each, on top of the logistic "
                   "(glaresim.drm.refine; the shipped weights use 16); 0: the logistic alone (default)")
    r.add_argument("--table-features", type=int_list, default=None, metavar="I,J,...",
                   help="features whose pairs get tables, as indices: 0 logit R_drm, 1.. one residual per window, "
                   "last ln D (default: all but 0)")
    r.add_argument("--remove", action="store_true", help="remove the refinement from the weight file instead")
    r.set_defaults(func=_cmd_drm_refine)
    k = _parser(dsub, "calibrate", "fit the map from DRM's final R to P(reliable) (isotonic, eq. 2) on held-out "
                "frames and store it in the weight file",
                "glaresim drm calibrate models/drm.safetensors data/heldout --png calibration.png")
    k.add_argument("weights", type=Path, metavar="WEIGHTS", help="DRM weight file (rewritten with the calibration)")
    k.add_argument("datasets", nargs="+", type=Path, metavar="DATASET",
                   help="dataset folder(s) the network was not trained on: a held-out set, or the training folder "
                   "(frames of the weights' training scenes are skipped, leaving the validation split)")
    k.add_argument("--frames", type=int, default=None, help="use at most N frames, spread evenly (default: all)")
    k.add_argument("--target", choices=("binary", "soft"), default="binary",
                   help="binary (eq. 2, default: R becomes P(reliable)) or soft (eq. 3)")
    k.add_argument("--png", type=Path, default=None, help="write the reliability diagram before/after here (PNG)")
    k.add_argument("--pixels-per-frame", type=int, default=20000, help="valid pixels sampled per frame")
    k.add_argument("--max-knots", type=int, default=64, help="most knots of the piecewise-linear map")
    k.add_argument("--seed", type=int, default=0)
    k.add_argument("--out", type=Path, default=None, help="write a copy with the calibration (default: in place)")
    k.add_argument("--remove", action="store_true", help="remove the calibration from the weight file instead")
    k.add_argument("--per-width", action="store_true",
                   help="fit a map used only for frames of the data's width (one width required), kept beside "
                   "the file's general calibration, which must exist; a map of that width is replaced")
    k.set_defaults(func=_cmd_drm_calibrate)
    i = _parser(dsub, "info", "print a weight file's metadata and Table I parameter counts",
                "glaresim drm info --model models/drm.safetensors")
    i.add_argument("--model", type=Path, default=None, help="weight file (default: the shipped one)")
    i.set_defaults(func=_cmd_drm_info)
    c = _parser(dsub, "card", "write the model card (MODEL_CARD.md) from weights and an eval report",
                "glaresim drm card --model models/drm.safetensors --eval models/eval.json "
                "--latency models/latency.json --notes models/card-notes.md")
    c.add_argument("--model", type=Path, default=None, help="weight file (default: the shipped one)")
    c.add_argument("--no-model", action="store_true", help="architecture-only card (no weights shipped yet)")
    c.add_argument("--eval", type=Path, default=None, help="JSON report of `glaresim drm eval --out`")
    c.add_argument("--notes", type=Path, default=None,
                   help="Markdown file appended to the card (how the data was made, status against targets)")
    c.add_argument("--latency", type=Path, default=None,
                   help="JSON report of `benchmarks/bench_drm.py --json` (latency per backend)")
    c.add_argument("--out", type=Path, default=Path("models/MODEL_CARD.md"))
    c.set_defaults(func=_cmd_drm_card)
    g = _parser(dsub, "glass-train", "train the glass head (P(first surface is glass) and its depth) on synthetic "
                "dataset folders; write its weights (safetensors)",
                "glaresim drm glass-train data/corridors data/tabletop --out models/glass.safetensors --epochs 20")
    g.add_argument("datasets", nargs="+", type=Path, metavar="DATA",
                   help="rendered dataset folder(s) (glaresim render)")
    g.add_argument("--out", type=Path, required=True, help="weight file to write")
    g.add_argument("--epochs", type=positive_int, default=20)
    g.add_argument("--batch-size", type=positive_int, default=8)
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--max-steps", type=positive_int, default=None, help="stop after this many optimizer steps")
    g.add_argument("--val-fraction", type=float, default=0.2, help="share of scenes held out (0: none)")
    g.add_argument("--cache", action="store_true", help="keep decoded items in memory")
    g.add_argument("--no-resume", action="store_true", help="start afresh even if OUT.ckpt/last.safetensors exists")
    g.set_defaults(func=_cmd_drm_glass_train)
    ge = _parser(dsub, "glass-eval", "score a glass head on synthetic dataset folders: AUPRC of P(glass), base rate, "
                 "surface-depth MAE inside the glass against depth_gt_m beside the camera's own, per glare level",
                 "glaresim drm glass-eval data/heldout --model models/glass.safetensors --out glass-eval.json")
    ge.add_argument("datasets", nargs="+", type=Path, metavar="DATA", help="rendered dataset folder(s)")
    ge.add_argument("--model", type=Path, default=None, help="glass weight file (default models/glass.safetensors)")
    ge.add_argument("--backend", choices=_BACKEND_CHOICES, default="auto")
    ge.add_argument("--out", type=Path, default=None, help="also write the report as JSON here")
    ge.set_defaults(func=_cmd_drm_glass_eval)


def _cmd_drm_export(args: argparse.Namespace) -> int:
    from glaresim.drm.export import export_onnx
    from glaresim.drm.weights import load_model

    model, info = load_model(args.model)
    out = export_onnx(model, args.out, opset=args.opset)
    print(f"wrote {out} from {info.path} (sha256 {info.sha256[:16]}...)")
    return 0


def _cmd_drm_eval(args: argparse.Namespace) -> int:
    from glaresim.drm.evaluate import add_reliability_diagram, evaluate_directory, report_table, write_report
    from glaresim.drm.infer import REFINE_MODES

    report = evaluate_directory(args.dataset, args.model, scenes=list(args.scenes) if args.scenes else None,
                                backend=args.backend, tau=args.tau, refine=REFINE_MODES[args.refine],
                                calibrate=args.calibrate == "auto", precision=args.precision)
    for line in report_table(report):
        print(line)
    if args.png is not None:
        print(f"wrote {add_reliability_diagram(report, args.png)}")
    if args.out is not None:
        print(f"wrote {write_report(report, args.out)}")
    return 0


def _cmd_drm_refine(args: argparse.Namespace) -> int:
    from glaresim.drm.refine import refine_directory
    from glaresim.drm.weights import default_model_path, load_model, set_refinement

    model_path = args.model or default_model_path()
    # a calibration is fitted on R after the refinement: set_refinement removes it
    note = ("; removed its calibration (fitted on the old refinement): rerun glaresim drm calibrate"
            if load_model(model_path)[1].calibration is not None else "")
    if args.remove:
        print(f"wrote {set_refinement(model_path, None, args.out)} (no refinement){note}")
        return 0
    ref = refine_directory(model_path, args.datasets, args.windows, every=args.every,
                           pixels_per_frame=args.pixels_per_frame, target=args.target, seed=args.seed,
                           table_bins=args.tables, table_features=args.table_features)
    out = set_refinement(model_path, ref, args.out)
    print(f"fitted on {ref.fit['frames']} frames, {ref.fit['pixels']} pixels: bias {ref.bias:+.3f}, "
          f"drm {ref.drm_weight:+.3f}, residuals {', '.join(f'{w:+.3f}' for w in ref.residual_weights)} "
          f"(windows {list(ref.windows_px)} px), log depth {ref.log_depth_weight:+.3f}"
          + (f"; {len(ref.tables)} pair tables of {ref.table_bins}x{ref.table_bins}" if ref.table_bins else ""))
    print(f"wrote {out}{note}")
    return 0


def _cmd_drm_calibrate(args: argparse.Namespace) -> int:
    from glaresim.drm.calibrate import calibrate_weight_file, plot_calibration_fit
    from glaresim.drm.weights import set_calibration

    if args.remove:
        print(f"wrote {set_calibration(args.weights, None, args.out)} (no calibration)")
        return 0
    result = calibrate_weight_file(args.weights, args.datasets, per_width=args.per_width, frames=args.frames,
                                   target=args.target, pixels_per_frame=args.pixels_per_frame, seed=args.seed,
                                   max_knots=args.max_knots)
    fit = result.fitted.fit
    skipped = fit["skipped_train_frames"]
    print(f"fitted on {fit['frames']} frames, {fit['pixels']} valid pixels ({fit['target']} target"
          + (f"; skipped {skipped} frames of training scenes" if skipped else "")
          + f"): ECE {fit['ece_before']:.4f} before, {fit['ece_after']:.4f} after ({len(result.fitted.x)} knots, "
          "in-sample)")
    if fit["after_refinement"] is False:
        print("note: the weight file's refinement did not apply to (all) these frames (another frame size): "
              "the map was fitted on the network's R there")
    if args.png is not None:
        print(f"wrote {plot_calibration_fit(result.fitted, args.png)}")
    if result.width is not None:
        print(f"frames {result.width} px wide use this map; other widths keep the general one")
    print(f"wrote {set_calibration(args.weights, result.stored, args.out)}")
    return 0


def _cmd_drm_card(args: argparse.Namespace) -> int:
    from glaresim.drm.card import read_card_inputs, write_model_card
    from glaresim.drm.weights import default_model_path

    inputs = read_card_inputs(args.eval, args.notes, args.latency)
    model = None if args.no_model else (args.model or default_model_path())
    print(f"wrote {write_model_card(args.out, model, inputs.eval_report, inputs.notes, inputs.latency)}")
    return 0


def _cmd_drm_glass_train(args: argparse.Namespace) -> int:
    import logging

    from glaresim.drm.glass import train_glass

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    result = train_glass(args.datasets, args.out, args.epochs, args.batch_size, args.seed, args.max_steps,
                         val_fraction=args.val_fraction, cache=args.cache, resume=not args.no_resume)
    val = result.history[-1].get("val", {}) if result.history else {}
    print(f"trained {result.steps} steps; validation AUPRC {val.get('auprc')} (base rate {val.get('base_rate')}), "
          f"surface MAE {val.get('surface_mae_m')} m; wrote {result.out_path}")
    return 0


def _cmd_drm_glass_eval(args: argparse.Namespace) -> int:
    import json

    from glaresim.drm.glass import GlassHead, evaluate_glass_directory
    from glaresim.jsonutil import json_ready

    report = evaluate_glass_directory(args.datasets, GlassHead.load(args.model, backend=args.backend))
    for level, r in report["levels"].items():
        print(f"{level}: AUPRC {r['auprc']:.4f} (base rate {r['base_rate']:.4f}), "
              f"surface MAE {r['surface_mae_m']:.4f} m, raw MAE {r['raw_mae_m']:.4f} m, "
              f"{r['pixels']} glass pixels in {r['frames']} frames")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(json_ready(report), indent=2, sort_keys=True, allow_nan=False) + "\n")
        print(f"wrote {args.out}")
    return 0


def _cmd_drm_info(args: argparse.Namespace) -> int:
    import json

    from glaresim.drm.model import block_parameter_counts
    from glaresim.drm.weights import load_model

    model, info = load_model(args.model)
    print(f"file: {info.path}\nsha256: {info.sha256}\nglaresim: {info.glaresim_version}")
    print(f"config: {json.dumps(info.config.to_dict(), sort_keys=True)}")
    for block, c in block_parameter_counts(model).items():
        print(f"{block:<7} weights {c['weights']:>6}  deployed (BN folded) {c['deployed']:>6}")
    for key in ("steps", "frames", "train_scenes", "val_scenes"):
        if key in info.info:
            print(f"{key}: {info.info[key]}")
    return 0


def _add_validate(sub: argparse._SubParsersAction) -> None:
    p = _parser(sub, "validate", "sim-to-real report of real recordings: sensor figures beside the emulator's, "
                "DRM vs heuristics (AUPRC/F1), costmaps of every method (HTML + report.json)",
                "glaresim validate recordings/cleargrasp recordings/d435.bag --out report --methods naive,gating,drm",
                "glaresim validate recordings/d435.bag --out report-tsdf --map tsdf")
    p.add_argument("recordings", nargs="+", metavar="RECORDING", help="recording file or folder (format detected)")
    p.add_argument("--out", type=Path, required=True, help="report folder (index.html, PNGs, report.json)")
    p.add_argument("--model", type=Path, default=None, help="DRM weight file (default: the shipped one)")
    p.add_argument("--no-drm", action="store_true", help="score the heuristics only (no DRM model needed)")
    p.add_argument("--refine", choices=_REFINE_CHOICES, default="scaled",
                   help="DRM's native refinement: at every size with windows scaled to the width (scaled, "
                   "default), on frames of its fit size only (auto), always with the fitted windows, never")
    p.add_argument("--backend", choices=_BACKEND_CHOICES, default="auto")
    p.add_argument("--camera-height", type=float, default=None, metavar="M",
                   help="camera height above the floor for recordings without poses (with --pitch)")
    p.add_argument("--pitch", type=float, default=None, metavar="DEG",
                   help="downward pitch of recordings without poses (default: fit the floor plane)")
    p.add_argument("--synthetic", type=name_list, default=None, metavar="SCENES",
                   help="comma-separated emulator scenes beside the recordings (default "
                   "builtin:glass_pane,builtin:mirror_floor,builtin:wall_1m)")
    p.add_argument("--synthetic-frames", type=int, default=2, help="emulated frames per scene (default 2)")
    p.add_argument("--synthetic-size", type=size, default="424x240", metavar="WxH",
                   help="emulated resolution (default 424x240)")
    p.add_argument("--methods", type=name_list, default=None, help="comma-separated costmap methods (default: all)")
    p.add_argument("--subsample", type=int, default=1, help="use every n-th recording pixel (default 1)")
    p.add_argument("--glass", type=Path, default=None, metavar="PATH",
                   help="glass-head weight file: adds the glass block (AUPRC of P(glass) against the transparent "
                   "mask, surface-depth MAE) per recording with a mask (default models/glass.safetensors if it "
                   "exists, else none)")
    p.add_argument("--no-glass", action="store_true", help="no glass block, even with models/glass.safetensors")
    _add_map(p)
    p.set_defaults(func=_cmd_validate)


def _cmd_validate(args: argparse.Namespace) -> int:
    from glaresim.sim2real import PoseConvention, SyntheticConfig, ValidateConfig, drm_source, validate_recordings

    scenes = {} if args.synthetic is None else {"scenes": args.synthetic}
    synthetic = SyntheticConfig(frames=args.synthetic_frames, width=args.synthetic_size.width,
                                height=args.synthetic_size.height, **scenes)
    methods = {} if args.methods is None else {"methods": args.methods}
    config = ValidateConfig(synthetic=synthetic, pose=PoseConvention(args.camera_height, args.pitch),
                            subsample=args.subsample, costmap=CostmapConfig(backend=args.map), **methods)
    drm, info = None, None
    if not args.no_drm:
        from glaresim.drm.infer import REFINE_MODES

        drm, info = drm_source(args.model, args.backend, refine=REFINE_MODES[args.refine])
    glass, glass_info = None, None
    if not args.no_glass:
        from glaresim.drm.glass import GlassHead, default_glass_path

        glass_path = args.glass if args.glass is not None else default_glass_path()
        if args.glass is not None or glass_path.is_file():
            glass = GlassHead.load(glass_path, backend=args.backend)
            glass_info = {"path": str(glass_path), "sha256": glass.info.sha256}
    report = validate_recordings(args.recordings, args.out, drm, config, model_info=info, glass=glass,
                                 glass_info=glass_info)
    for name, rec in report["recordings"].items():
        print(f"{name}: {rec['frames']} frames, AUPRC (unreliable, pixels with depth) "
              + ", ".join(f"{m} {v:.3f}" for m, v in rec["auprc"].items())
              + f"; base rate {rec['unreliable_rate']:.3f}")
        if "glass" in rec:
            g = rec["glass"]
            print(f"  glass: AUPRC {g['auprc']:.3f} (base rate {g['base_rate']:.3f}), surface MAE "
                  f"{g['surface_mae_m']:.4f} m against the camera's {g['raw_mae_m']:.4f} m")
    print(f"wrote {args.out / 'index.html'} and {args.out / 'report.json'}")
    return 0


def _add_calibrate(sub: argparse._SubParsersAction) -> None:
    p = _parser(sub, "calibrate", "fit emulator knobs (projector power, IR noise, matcher thresholds) to real "
                "recordings' hole/spike statistics; write the fitted EmulatorConfig JSON",
                "glaresim calibrate --table-iv L2 --out fit-L2 --knob projector.power=1,2,4",
                "glaresim calibrate recordings/tum_glass --scene builtin:glass_objects --out fit-glass")
    p.add_argument("recordings", nargs="*", metavar="RECORDING", help="recording file or folder (format detected)")
    p.add_argument("--table-iv", choices=("L0", "L1", "L2"), default=None,
                   help="fit to the paper's Table IV row of this glare level (real D435 HR and SR) instead of "
                   "recordings; the scene defaults to corridor_<level>")
    p.add_argument("--scene", default=None, help="emulated scene comparable to the recordings (e.g. "
                   "builtin:glass_objects for glass on a table; required with recordings)")
    p.add_argument("--out", type=Path, required=True, help="folder for emulator_config.json and calibration.json")
    p.add_argument("--knob", type=knob, action="append", default=[], metavar="NAME=V1,V2,...",
                   help="a knob and its candidate values, e.g. projector.power=0.25,0.5,1,2 (repeatable; "
                   "default: projector.power, ir.read_noise_e, preset.second_peak_thresh)")
    p.add_argument("--frames", type=int, default=2, help="emulated frames per configuration (default 2)")
    p.add_argument("--size", type=size, default="424x240", metavar="WxH", help="emulated resolution (default 424x240)")
    p.add_argument("--sweeps", type=int, default=2, help="most coordinate-descent sweeps (default 2)")
    p.add_argument("--ambient-ir", type=float, default=0.01,
                   help="ambient IR radiance during the fit (projector power is relative to it; default 0.01)")
    p.add_argument("--weights", type=float_list, default="1,1,1",
                   help="weights of HR, SR, median |e|/d (default 1,1,1)")
    p.add_argument("--subsample", type=int, default=1, help="use every n-th recording pixel (default 1)")
    p.set_defaults(func=_cmd_calibrate)


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from glaresim.sim2real import DEFAULT_KNOBS, CalibrationConfig, Knob, calibrate_recordings, calibrate_table_iv

    knobs = tuple(Knob(name, values) for name, values in args.knob)  # a Knob's own ConfigError names it
    config = CalibrationConfig(knobs=knobs or DEFAULT_KNOBS, frames=args.frames, width=args.size.width,
                               height=args.size.height, sweeps=args.sweeps, ambient_ir_radiance=args.ambient_ir,
                               weights=args.weights)
    if bool(args.recordings) == (args.table_iv is not None):
        raise ConfigError("glaresim calibrate needs either RECORDING paths or --table-iv LEVEL (not both)",
                          key="recordings")
    if args.table_iv is not None:
        result, written = calibrate_table_iv(args.table_iv, args.out, config, None, args.scene)
    else:
        if args.scene is None:
            raise ConfigError("glaresim calibrate with recordings needs --scene", key="scene")
        result, written = calibrate_recordings(args.recordings, args.scene, args.out, config, None,
                                               subsample=args.subsample)
    for name in result.values_before:
        print(f"{name}: {result.values_before[name]:g} -> {result.values_after[name]:g}")
    print(f"distance on {', '.join(result.surfaces)}: {result.distance_before:.4f} -> {result.distance_after:.4f} "
          f"({len(result.evaluations)} configurations emulated)")
    print(f"wrote {', '.join(p.name for p in written)} to {args.out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (one subparser per command)."""
    parser = argparse.ArgumentParser(
        prog="glaresim",
        description="Glare-resilient depth for navigation costmaps: a RealSense D435 emulator, DRM-Net "
        "reliability maps and reliability-guided costmap fusion.",
    )
    parser.add_argument("--version", action="version", version=f"glaresim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in (_add_doctor, _add_demo, _add_render, _add_dataset, _add_emulate, _add_scene, _add_fuse,
                _add_train, _add_drm, _add_reproduce, _add_validate, _add_calibrate):
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``glaresim`` console script; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except GlaresimError as err:
        print(f"glaresim: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
