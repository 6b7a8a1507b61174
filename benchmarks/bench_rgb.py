"""The colour stream's noise and exposure, emulated against real D435 frames, side by side (issue 41 item 4).

For each shipped corridor (corridor_L0/L1/L2), glass_partition and every shipped spec named ``*tabletop*``, at 424x240
with the default ``EmulatorConfig`` (the colour image has the depth's size), at the scene's first ``--poses``
trajectory poses:

- ``diff_sigma``: two renders of the same pose (seeds 1 and 2) differ by std(rgb_1 - rgb_2) / sqrt(2), 8-bit
  levels over all three channels at the frame's size: the render-to-render noise;
- only the depth pixels inside the colour camera's field count (``glaresim.sim2real.validate.emulated_colour_valid``:
  the colour camera's 69 x 42 deg covers about half of the depth's 87 x 58 deg, the rest of the aligned image is
  black; ``covered`` is that share), here and in the two figures below, as in the validate report;
- ``immerkaer_sigma``: Immerkaer's noise estimate of the green channel at 320x240 after cv2.INTER_AREA
  (DRM-Net's input; ``glaresim.metrics.colour_stats``), mean of the two renders;
- ``mean_level``: the mean 8-bit level at 320x240 over the three channels, mean of the two renders.

The same (Immerkaer sigma, mean level) for the real frames under ``--real`` (default ``../shared/data/real``
beside the checkout): ClearGrasp's transparent and opaque ``*-rgb-img.jpg`` as stored (1280x720), and the
colour frames of every ``*.bag`` there read through ``glaresim.real.open_recording`` (aligned to depth: pixels
without colour are black and left out, ``valid = rgb.any(-1)``). Real frames have no second render.

The size matters: the colour is rendered at most 320 wide and aligned (bilinear) to the depth's pixels, so a
424x240 frame keeps more of the render's noise at 320x240 than an 848x480 one, which INTER_AREA averages
down (at a1efaaf, Immerkaer of corridor_L0 / L1 / glass_partition: 8.53 / 8.35 / 6.16 at 424x240, 7.58 / 7.43 /
5.46 at 848x480, where the issue's 7.2-7.5 / 5.5 were measured; the mean levels 56 / 61 / 60 and the two-render
differences 16.4 / 16.3 / 12.0 agree at both sizes). Issue 41's acceptance is at 424x240, the default here.

    .venv/bin/python benchmarks/bench_rgb.py                      # one pose per scene
    .venv/bin/python benchmarks/bench_rgb.py --poses 3 --json rgb.json
    .venv/bin/python benchmarks/bench_rgb.py --scenes corridor_L1 --no-real
    .venv/bin/python benchmarks/bench_rgb.py --rgb-camera --no-real     # the colour imager model (issue 41 item 1)
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from glaresim.jsonutil import json_ready
from glaresim.metrics import COLOUR_STATS_SIZE, colour_stats

DEFAULT_SCENES = ("corridor_L0", "corridor_L1", "corridor_L2", "glass_partition")
"""Shipped scenes measured besides the tabletop family (every shipped spec whose name holds ``tabletop``)."""

SEEDS = (1, 2)
"""The two renders of a pose (the issue's measurement)."""

DEFAULT_REAL = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "real"
"""The shared real D435 samples (ClearGrasp, librealsense bag) beside the checkout."""


def shipped_scenes() -> list[str]:
    """DEFAULT_SCENES and the shipped tabletop specs (once they exist)."""
    from glaresim.shipped import shipped_dir

    tabletops = sorted(p.stem for p in Path(shipped_dir("scenes")).glob("*tabletop*.yaml"))
    return [*DEFAULT_SCENES, *tabletops]


def emulated_stats(scene: str, poses: int = 1, width: int = 424, height: int = 240,
                   rgb_camera: bool = False) -> dict[str, Any]:
    """Colour figures of ``scene`` at its first ``poses`` poses (seeds 1 and 2 each), default config
    (``rgb_camera``: with the colour imager model, ``EmulatorConfig.rgb_camera = ColourCameraConfig()``)."""
    import dataclasses

    from glaresim.render.emulator import Emulator, EmulatorConfig, with_resolution
    from glaresim.sim2real.validate import emulated_colour_valid

    config = with_resolution(EmulatorConfig(), width, height)
    if rgb_camera:
        from glaresim.render.colour_isp import ColourCameraConfig

        config = dataclasses.replace(config, rgb_camera=ColourCameraConfig())
    emulator = Emulator(scene, config)
    trajectory = emulator.source.trajectory
    rows = []
    t0 = time.perf_counter()
    for k in range(min(poses, len(trajectory))):
        frames = [emulator.frame(np.asarray(trajectory[k]), seed=s, frame_index=k, rgb=True) for s in SEEDS]
        valid = emulated_colour_valid(config, frames[0].depth_gt_m)
        renders = [f.rgb for f in frames]
        diff = renders[0].astype(np.float64)[valid] - renders[1].astype(np.float64)[valid]
        stats = [colour_stats(r, valid) for r in renders]
        rows.append({
            "pose": k,
            "covered": float(valid.mean()),
            "diff_sigma": float(diff.std() / math.sqrt(2.0)),
            "diff_sigma_whole_frame": float((renders[0].astype(np.float64) - renders[1]).std() / math.sqrt(2.0)),
            "immerkaer_sigma_whole_frame": float(np.mean([colour_stats(r).immerkaer_sigma for r in renders])),
            "mean_level_whole_frame": float(np.mean([colour_stats(r).mean_level for r in renders])),
            "immerkaer_sigma": float(np.mean([s.immerkaer_sigma for s in stats])),
            "mean_level": float(np.mean([s.mean_level for s in stats])),
            "mean_rgb": [float(v) for v in np.mean([s.mean_rgb for s in stats], axis=0)],
        })
    seconds = time.perf_counter() - t0
    return {
        "kind": "emulated", "width": width, "height": height, "poses": len(rows), "seeds": list(SEEDS),
        **{key: float(np.mean([r[key] for r in rows])) for key in ("covered", "diff_sigma", "immerkaer_sigma",
                                                                   "mean_level")},
        "mean_rgb": [float(v) for v in np.mean([r["mean_rgb"] for r in rows], axis=0)],
        "per_pose": rows, "seconds_per_render": seconds / max(2 * len(rows), 1),
    }


def real_stats(root: Path) -> dict[str, dict[str, Any]]:
    """{name: figures} of every real colour frame under ``root`` (ClearGrasp jpgs, bags' colour frames)."""
    from glaresim.real import open_recording
    from glaresim.real.folders import read_rgb

    out: dict[str, dict[str, Any]] = {}
    for jpg in sorted(root.glob("*/*-rgb-img.jpg")):
        rgb = read_rgb(jpg)
        s = colour_stats(rgb)
        out[f"{jpg.parent.name}/{jpg.stem}"] = {
            "kind": "real", "width": rgb.shape[1], "height": rgb.shape[0], "immerkaer_sigma": s.immerkaer_sigma,
            "mean_level": s.mean_level, "mean_rgb": list(s.mean_rgb), "pixels": s.pixels,
        }
    for bag in sorted(root.glob("*/*.bag")):
        with open_recording(bag) as source:
            for k, frame in enumerate(source):
                if frame.rgb is None:
                    continue
                s = colour_stats(frame.rgb, frame.rgb.any(axis=-1))
                out[f"{bag.parent.name}/{bag.stem}#{k}"] = {
                    "kind": "real (aligned to depth)", "width": frame.rgb.shape[1], "height": frame.rgb.shape[0],
                    "immerkaer_sigma": s.immerkaer_sigma, "mean_level": s.mean_level, "mean_rgb": list(s.mean_rgb),
                    "pixels": s.pixels,
                }
    return out


def table(rows: dict[str, dict[str, Any]]) -> str:
    """The side-by-side table (one line per scene or real frame)."""
    lines = [f"{'source':52s} {'size':>9s} {'covered':>7s} {'diff_sigma':>10s} {'immerkaer':>9s} {'mean':>6s}"
             "   mean R,G,B", "-" * 108]
    for name, r in rows.items():
        diff = f"{r['diff_sigma']:10.2f}" if "diff_sigma" in r else f"{'-':>10s}"
        covered = r.get("covered", r.get("pixels", math.nan) / (COLOUR_STATS_SIZE[0] * COLOUR_STATS_SIZE[1]))
        rgb = ",".join(f"{v:.0f}" for v in r["mean_rgb"])
        lines.append(f"{name:52s} {r['width']:>4d}x{r['height']:<4d} {covered:7.2f} {diff} "
                     f"{r['immerkaer_sigma']:9.2f} {r['mean_level']:6.1f}   {rgb}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", nargs="+", help="shipped scene names or spec paths (default: the corridors, "
                        "glass_partition and the tabletop specs)")
    parser.add_argument("--poses", type=int, default=1, help="trajectory poses per scene (two renders each)")
    parser.add_argument("--width", type=int, default=424)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--rgb-camera", action="store_true",
                        help="the colour imager model (EmulatorConfig.rgb_camera = ColourCameraConfig())")
    parser.add_argument("--real", type=Path, default=DEFAULT_REAL, help="folder of the real samples")
    parser.add_argument("--no-real", action="store_true", help="skip the real frames")
    parser.add_argument("--json", type=Path, help="write the figures here")
    args = parser.parse_args(argv)

    rows: dict[str, dict[str, Any]] = {}
    for scene in args.scenes or shipped_scenes():
        label = f"emulated{' rgb_camera' if args.rgb_camera else ''} {scene}"
        rows[label] = emulated_stats(scene, args.poses, args.width, args.height, args.rgb_camera)
    real_root = args.real.resolve()
    if not args.no_real:
        if real_root.is_dir():
            rows.update({f"real {k}": v for k, v in real_stats(real_root).items()})
        else:
            print(f"(real frames skipped: {real_root} is absent)")
    print(table(rows))
    load = os.getloadavg()
    print(f"\nload average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} on {os.cpu_count()} cores; "
          + ", ".join(f"{k.split()[-1]} {v['seconds_per_render']:.2f} s/frame" for k, v in rows.items()
                      if "seconds_per_render" in v))
    if args.json:
        result = {"rows": rows, "load_average": list(load), "cpu_count": os.cpu_count()}
        args.json.write_text(json.dumps(json_ready(result), indent=2, sort_keys=True, allow_nan=False) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
