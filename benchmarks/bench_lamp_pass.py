"""Fixed per-frame cost of small emulated frames: seconds per frame by stage, drjit kernels per frame.

The closed-loop nav stage renders hundreds of small frames (``pipeline.nav``: ``Emulator(scene,
emulator_settings(...))`` then ``emulator.frame(pose, seed=...)``), so what a frame costs whatever its size
(Python tracing of the Mitsuba calls, drjit code generation and compilation, one kernel launch per
loop iteration) matters more there than the per-pixel work.

Run: ``.venv/bin/python benchmarks/bench_lamp_pass.py [--scene corridor_L1] [--frames N] [--sizes 32x24 424x240]
[--baseline REV]``. Prints, per size, the steady-state seconds per frame and per stage (after one warm-up
frame; every ``POSE_STRIDE``-th trajectory pose, new seeds), the drjit JIT kernels launched per frame, how
many of them were compiled (not in drjit's in-memory cache) and their code-generation / compile time.
``--baseline REV`` times the git revision REV's ``glaresim`` (exported to a temporary folder) and the
working tree's, one process each, size after size in the same run, and prints the ratios.

``--check REV``: the outputs (lamp- and projector-pass radiance of both views, the IR pair, depth) of
corridor_L0/L1/L2 at 64x40 for a fixed seed from REV's ``glaresim`` and from the working tree's, compared
bit for bit (``--save PATH`` / ``--compare PATH``: write / check them against an .npz).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from typing import Any

import numpy as np

CHECK_LEVELS = ("corridor_L0", "corridor_L1", "corridor_L2")
CHECK_SIZE = (64, 40)
CHECK_SEED = 7
POSE_STRIDE = 7
"""Trajectory poses between timed frames (new viewpoints, as a robot driving on sees them)."""


def _emulator(spec: str, width: int, height: int, spp: int, scene_seed: int) -> tuple[Any, Any]:
    """(scene, Emulator) as the nav stage makes them (``glaresim.jobs.emulator_config`` at ``spp``)."""
    from glaresim.jobs import emulator_config
    from glaresim.render.emulator import Emulator
    from glaresim.scene import build, load_spec

    scene = build(load_spec(spec), scene_seed)
    return scene, Emulator(scene, emulator_config(width, height, spp), scene_seed=scene_seed)


def _kernel_stats(history: list[dict]) -> dict[str, float]:
    """JIT kernels launched, compiled (missed the in-memory cache), codegen and compile ms in a history."""
    import drjit as dr

    jit = [k for k in history if k["type"] == dr.KernelType.JIT]
    return {"kernels": len(jit), "compiled": sum(1 for k in jit if not k.get("cache_hit", True)),
            "codegen_ms": sum(k.get("codegen_time", 0.0) for k in jit),
            "compile_ms": sum(k.get("backend_time", 0.0) for k in jit),
            "kernel_exec_ms": sum(k.get("execution_time", 0.0) for k in jit)}


def measure(spec: str = "corridor_L1", width: int = 32, height: int = 24, frames: int = 5, spp: int = 1,
            scene_seed: int = 3) -> dict[str, Any]:
    """Time ``frames`` frames (every ``POSE_STRIDE``-th pose) after one warm-up frame; mean seconds per frame,
    per stage, and the kernel statistics per frame (``_kernel_stats``)."""
    from bench_emulate import stage_timers  # the same stage wrappers as the full-frame benchmark

    import glaresim.render.emulator as em_mod

    em_mod._use_variant("mono")  # picks the libLLVM before drjit is imported
    import drjit as dr

    t0 = time.perf_counter()
    scene, emulator = _emulator(spec, width, height, spp, scene_seed)
    poses = scene.trajectory
    emulator.frame(poses[0], seed=0)  # loads the Mitsuba scenes, compiles the kernels
    first_s = time.perf_counter() - t0

    kernels: dict[str, float] = defaultdict(float)
    with stage_timers(emulator, "path tracer (RGB)") as parts:
        dr.kernel_history_clear()
        with dr.scoped_set_flag(dr.JitFlag.KernelHistory, True):
            t = time.perf_counter()
            for i in range(1, frames + 1):
                emulator.frame(poses[(POSE_STRIDE * i) % len(poses)], seed=i, frame_index=i)
            total = (time.perf_counter() - t) / frames
            for key, value in _kernel_stats(dr.kernel_history()).items():
                kernels[key] = value / frames
    out: dict[str, Any] = {"scene": spec, "width": width, "height": height, "seconds_per_frame": total,
                           "first_frame_s": first_s, "stages": {k: v / frames for k, v in parts.items()},
                           "kernels_per_frame": dict(kernels)}
    out["stages"]["other"] = total - sum(out["stages"].values())
    return out


def check_outputs() -> dict[str, np.ndarray]:
    """{name: array} of corridor_L0/L1/L2 at 64x40, seed ``CHECK_SEED``: both views' lamp- and projector-pass
    radiance at the first pose and the IR pair and depth of a frame at the third (float32 / uint8 arrays)."""
    import math

    from glaresim.render.emulator import _translate
    from glaresim.render.lamp_pass import lamp_radiance
    from glaresim.render.projector_pass import projector_radiance

    out = {}
    for spec in CHECK_LEVELS:
        scene, emulator = _emulator(spec, *CHECK_SIZE, spp=1, scene_seed=CHECK_SEED)
        T = np.asarray(scene.trajectory[0], dtype=np.float64)
        mono = emulator._mono_at(T)
        cfg = emulator.config
        for view, T_view in (("left", T), ("right", T @ _translate((cfg.sensor.baseline_m, 0.0, 0.0)))):
            out[f"{spec}/lamp_{view}"] = lamp_radiance(mono.scene, emulator.intrinsics, T_view, cfg.lamp_pass,
                                                       cfg.ambient_ir_radiance)
            pattern, hfov = emulator._pattern()
            dot_px = math.radians(cfg.pattern_config().dot_sigma_deg) * emulator.intrinsics.fx_px
            out[f"{spec}/projector_{view}"] = projector_radiance(
                mono.scene, emulator.intrinsics, T_view, T @ _translate(cfg.sensor.projector_offset_m), pattern, hfov,
                cfg.projector.power, cfg.projector.sampling, dot_px)
        frame = emulator.frame(scene.trajectory[2], seed=CHECK_SEED, frame_index=2)
        out[f"{spec}/ir_left"], out[f"{spec}/ir_right"] = frame.ir_left, frame.ir_right
        out[f"{spec}/depth_m"] = frame.depth_m
    return out


def compare(reference: dict[str, np.ndarray], current: dict[str, np.ndarray]) -> bool:
    """Print, per array, whether it is bit-identical to the reference (else the largest difference)."""
    same = True
    for key in sorted(reference):
        a, b = np.asarray(reference[key]), np.asarray(current[key])
        if a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes():
            print(f"  {key:<28} bit-identical")
            continue
        same = False
        diff = np.abs(a.astype(np.float64) - b.astype(np.float64))
        rel = diff / np.maximum(np.abs(a.astype(np.float64)), 1e-30)
        print(f"  {key:<28} DIFFERS: {np.count_nonzero(diff)} of {a.size} values, max abs {diff.max():.3g}, "
              f"max rel {rel.max():.3g}")
    return same


def _print(r: dict[str, Any]) -> None:
    total = r["seconds_per_frame"]
    k = r["kernels_per_frame"]
    print(f"[{r.get('label', 'working tree')}: {r['scene']} {r['width']}x{r['height']}] {total:.3f} s/frame "
          f"(first frame {r['first_frame_s']:.2f} s)")
    for name, value in r["stages"].items():
        print(f"  {name:<26} {value:.3f} s  ({value / total:.0%})")
    print(f"  drjit per frame: {k['kernels']:.0f} kernels launched, {k['compiled']:.1f} compiled "
          f"({k['compile_ms']:.0f} ms), codegen {k['codegen_ms']:.0f} ms, kernel run time {k['kernel_exec_ms']:.0f} ms")


def _export(rev: str, folder: str) -> str:
    """REV's ``glaresim`` and ``scenes`` (``git archive``) unpacked into ``folder``; returns ``folder``."""
    root = subprocess.run(["git", "rev-parse", "--show-toplevel"], capture_output=True, text=True, check=True,
                          cwd=os.path.dirname(os.path.abspath(__file__))).stdout.strip()
    archive = subprocess.run(["git", "archive", rev, "glaresim", "scenes"], capture_output=True, check=True,
                             cwd=root).stdout
    subprocess.run(["tar", "-x", "-C", folder], input=archive, check=True)
    return folder


def _run(tree: str | None, args: list[str]) -> None:
    """This script with ``args`` in a new process, importing ``glaresim`` from ``tree`` (None: as installed)."""
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = tree + os.pathsep + env.get("PYTHONPATH", "")
    subprocess.run([sys.executable, os.path.abspath(__file__), *args], env=env, check=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="corridor_L1")
    parser.add_argument("--frames", type=int, default=5)
    parser.add_argument("--spp", type=int, default=1)
    parser.add_argument("--sizes", nargs="+", default=["32x24", "424x240"], help="WxH, one run each")
    parser.add_argument("--baseline", default=None, help="also time this git revision, in the same run")
    parser.add_argument("--check", default=None, help="compare the 64x40 outputs with this git revision's")
    parser.add_argument("--save", default=None, help="write the 64x40 check outputs to this .npz")
    parser.add_argument("--compare", default=None, help="compare the 64x40 check outputs with this .npz")
    parser.add_argument("--json-out", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--label", default="working tree", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.check:
        with tempfile.TemporaryDirectory() as tmp:
            reference = os.path.join(tmp, "reference.npz")
            _run(_export(args.check, tmp), ["--save", reference])
            _run(None, ["--compare", reference])
        return
    if args.save or args.compare:
        current = check_outputs()
        if args.save:
            np.savez_compressed(args.save, **current)
            print(f"wrote {len(current)} arrays to {args.save}")
        if args.compare:
            with np.load(args.compare) as ref:
                reference = {key: ref[key] for key in ref.files}
            if not compare(reference, current):
                sys.exit("outputs DIFFER")
            print("bit-identical to the reference")
        return
    common = ["--scene", args.scene, "--frames", str(args.frames), "--spp", str(args.spp)]
    if args.baseline:
        with tempfile.TemporaryDirectory() as tmp:
            tree = _export(args.baseline, tmp)
            for size in args.sizes:
                results = {}
                for label, where in ((f"baseline {args.baseline}", tree), ("working tree", None)):
                    out = os.path.join(tmp, "result.json")
                    _run(where, [*common, "--sizes", size, "--json-out", out, "--label", label])
                    with open(out) as f:
                        results[label] = json.load(f)[0]
                base, new = results[f"baseline {args.baseline}"], results["working tree"]
                t_new, t_base = new["seconds_per_frame"], base["seconds_per_frame"]
                k_new, k_base = new["kernels_per_frame"], base["kernels_per_frame"]
                print(f"{size}: working tree / {args.baseline} time per frame {t_new:.3f} / {t_base:.3f} s = "
                      f"{t_new / t_base:.2f} x ({t_base / t_new:.1f} x faster); per frame kernels launched "
                      f"{k_new['kernels']:.0f} / {k_base['kernels']:.0f}, compiled {k_new['compiled']:.1f} / "
                      f"{k_base['compiled']:.1f}")
        return
    results = []
    for size in args.sizes:
        width, height = (int(v) for v in size.lower().split("x"))
        r = measure(args.scene, width, height, args.frames, args.spp)
        r["label"] = args.label
        _print(r)
        results.append(r)
    if args.json_out:
        with open(args.json_out, "w") as f:
            json.dump(results, f)


if __name__ == "__main__":
    main()
