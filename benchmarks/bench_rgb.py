"""The colour stream's noise, exposure and colour, emulated against real D435 frames, side by side (issue 41 item 4).

For each shipped corridor (corridor_L0/L1/L2), glass_partition, every shipped spec named ``*tabletop*`` and
``randomised``, at 424x240 with the default ``EmulatorConfig`` of each ``--revision`` (default: the current one,
``glaresim.render.emulator.CURRENT_REVISION``; an older one through ``revision_config(n, config)``: 5 is the raw
4-spp estimate at a fixed exposure, 6 the colour imager model of ``glaresim.render.colour_isp``; the colour image
has the depth's size), at the scene's first ``--poses`` trajectory poses:

- ``diff_sigma``: two renders of the same pose (seeds 1 and 2) differ by std(rgb_1 - rgb_2) / sqrt(2), 8-bit
  levels over all three channels at the frame's size: the render-to-render noise;
- only the depth pixels inside the colour camera's field count (``glaresim.sim2real.validate.emulated_colour_valid``:
  the colour camera's 69 x 42 deg covers about half of the depth's 87 x 58 deg, the rest of the aligned image is
  black; ``covered`` is that share), here and in the figures below, as in the validate report;
- ``immerkaer_sigma``: Immerkaer's noise estimate of the green channel at 320x240 after cv2.INTER_AREA
  (DRM-Net's input; ``glaresim.metrics.colour_stats``), mean of the two renders;
- ``mean_level``: the mean 8-bit level at 320x240 over the three channels, mean of the two renders;
- ``r_over_g`` / ``b_over_g``: the mean red and blue levels over the mean green one at 320x240 (of the channel
  means over the poses and renders): what the white balance leaves of a scene's colour cast.

The same (Immerkaer sigma, mean level, channel ratios) for the real frames under ``--real`` (default
``../shared/data/real`` beside the checkout): ClearGrasp's transparent and opaque ``*-rgb-img.jpg`` as stored
(1280x720), and the colour frames of every ``*.bag`` there read through ``glaresim.real.open_recording``
(aligned to depth: pixels without colour are black and left out, ``valid = rgb.any(-1)``). Real frames have
no second render.

Every revision asked for is rendered in this one process, scene by scene, so the rows of a scene sit side by
side; the statistics do not depend on that (same seed, same bytes), but the seconds per render printed at the
end do (every Mitsuba scene alive in a process slows the later renders there): time with
``bench_emulate.py``, which runs each configuration alone.

The size matters: the colour is rendered at most 320 wide and aligned (bilinear) to the depth's pixels, so a
424x240 frame keeps more of the render's noise at 320x240 than an 848x480 one, which INTER_AREA averages
down (revision 5 at a1efaaf, Immerkaer of corridor_L0 / L1 / glass_partition: 8.53 / 8.35 / 6.16 at 424x240,
7.58 / 7.43 / 5.46 at 848x480, where the issue's 7.2-7.5 / 5.5 were measured; the mean levels 56 / 61 / 60 and
the two-render differences 16.4 / 16.3 / 12.0 agree at both sizes). Issue 41's acceptance is at 424x240, the
default here.

    .venv/bin/python benchmarks/bench_rgb.py                      # the current revision, one pose per scene
    .venv/bin/python benchmarks/bench_rgb.py --revision 5 6 --poses 2 --json rgb.json   # both, side by side
    .venv/bin/python benchmarks/bench_rgb.py --scenes corridor_L1 --no-real
    .venv/bin/python benchmarks/bench_rgb.py --direct path lamp_pass --no-real   # the colour light's two modes

``--direct`` sets ``ColourCameraConfig.direct`` of each revision's colour camera ('path': revision 6's path traced
estimate, 'lamp_pass': the deterministic lamp pass with the coarse indirect estimate,
``glaresim.render.colour_direct``); without it each revision's own default is measured. Its rows are named
``emulated rev N MODE scene``.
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
"""Shipped scenes measured before the tabletop family (every shipped spec whose name holds ``tabletop``)."""

AFTER_TABLETOPS = ("randomised",)
"""Shipped scenes measured after the tabletop family (where they are shipped)."""

SEEDS = (1, 2)
"""The two renders of a pose (the issue's measurement)."""

DEFAULT_REAL = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "real"
"""The shared real D435 samples (ClearGrasp, librealsense bag) beside the checkout."""


def shipped_scenes() -> list[str]:
    """DEFAULT_SCENES, the shipped tabletop specs and AFTER_TABLETOPS (those of them that are shipped)."""
    from glaresim.shipped import shipped_dir

    root = Path(shipped_dir("scenes"))
    tabletops = sorted(p.stem for p in root.glob("*tabletop*.yaml"))
    return [*DEFAULT_SCENES, *tabletops, *(name for name in AFTER_TABLETOPS if (root / f"{name}.yaml").is_file())]


def channel_ratios(mean_rgb: Any) -> tuple[float, float]:
    """(R/G, B/G) of the channel means ``mean_rgb`` (3,): nan where the green mean is 0."""
    r, g, b = (float(v) for v in mean_rgb)
    return (r / g, b / g) if g > 0 else (math.nan, math.nan)


def revision_colour_config(revision: int, width: int = 424, height: int = 240, direct: str | None = None) -> Any:
    """The default ``EmulatorConfig`` of emulator revision ``revision`` at ``width`` x ``height``, its colour
    camera's ``direct`` mode set to ``direct`` (None: the revision's own); ConfigError where the revision has no
    colour camera model to set it on (revision 5) or the mode is unknown."""
    from dataclasses import replace

    from glaresim.errors import ConfigError
    from glaresim.render.emulator import EmulatorConfig, revision_config, with_resolution

    config = revision_config(revision, with_resolution(EmulatorConfig(), width, height))
    if direct is None:
        return config
    if config.rgb_camera is None:
        raise ConfigError(f"--direct {direct}: revision {revision} has no colour camera model (rgb_camera None)",
                          key="rgb_camera.direct")
    return replace(config, rgb_camera=replace(config.rgb_camera, direct=direct))


def emulated_stats(scene: str, poses: int = 1, width: int = 424, height: int = 240,
                   revision: int | None = None, direct: str | None = None) -> dict[str, Any]:
    """Colour figures of ``scene`` at its first ``poses`` poses (seeds 1 and 2 each), default config of emulator
    revision ``revision`` (None: the current one; older ones through ``revision_config``), its colour camera's
    ``direct`` mode set to ``direct`` (None: the revision's own; ``revision_colour_config``)."""
    from glaresim.render.emulator import CURRENT_REVISION, Emulator
    from glaresim.sim2real.validate import emulated_colour_valid

    revision = CURRENT_REVISION if revision is None else revision
    config = revision_colour_config(revision, width, height, direct)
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
    mean_rgb = [float(v) for v in np.mean([r["mean_rgb"] for r in rows], axis=0)]
    r_over_g, b_over_g = channel_ratios(mean_rgb)
    return {
        "kind": "emulated", "revision": revision,
        "direct": None if config.rgb_camera is None else config.rgb_camera.direct,
        "width": width, "height": height, "poses": len(rows),
        "seeds": list(SEEDS),
        **{key: float(np.mean([r[key] for r in rows])) for key in ("covered", "diff_sigma", "immerkaer_sigma",
                                                                   "mean_level")},
        "mean_rgb": mean_rgb, "r_over_g": r_over_g, "b_over_g": b_over_g,
        "per_pose": rows, "seconds_per_render": seconds / max(2 * len(rows), 1),
    }


def real_stats(root: Path) -> dict[str, dict[str, Any]]:
    """{name: figures} of every real colour frame under ``root`` (ClearGrasp jpgs, bags' colour frames)."""
    from glaresim.real import open_recording
    from glaresim.real.folders import read_rgb

    out: dict[str, dict[str, Any]] = {}

    def figures(s: Any) -> dict[str, Any]:
        r_over_g, b_over_g = channel_ratios(s.mean_rgb)
        return {"immerkaer_sigma": s.immerkaer_sigma, "mean_level": s.mean_level, "mean_rgb": list(s.mean_rgb),
                "r_over_g": r_over_g, "b_over_g": b_over_g, "pixels": s.pixels}

    for jpg in sorted(root.glob("*/*-rgb-img.jpg")):
        rgb = read_rgb(jpg)
        s = colour_stats(rgb)
        out[f"{jpg.parent.name}/{jpg.stem}"] = {"kind": "real", "width": rgb.shape[1], "height": rgb.shape[0],
                                                **figures(s)}
    for bag in sorted(root.glob("*/*.bag")):
        with open_recording(bag) as source:
            for k, frame in enumerate(source):
                if frame.rgb is None:
                    continue
                s = colour_stats(frame.rgb, frame.rgb.any(axis=-1))
                out[f"{bag.parent.name}/{bag.stem}#{k}"] = {
                    "kind": "real (aligned to depth)", "width": frame.rgb.shape[1], "height": frame.rgb.shape[0],
                    **figures(s),
                }
    return out


def table(rows: dict[str, dict[str, Any]]) -> str:
    """The side-by-side table (one line per scene or real frame)."""
    lines = [f"{'source':52s} {'size':>9s} {'covered':>7s} {'diff_sigma':>10s} {'immerkaer':>9s} {'mean':>6s}"
             f" {'R/G':>5s} {'B/G':>5s}   mean R,G,B", "-" * 120]
    for name, r in rows.items():
        diff = f"{r['diff_sigma']:10.2f}" if "diff_sigma" in r else f"{'-':>10s}"
        covered = r.get("covered", r.get("pixels", math.nan) / (COLOUR_STATS_SIZE[0] * COLOUR_STATS_SIZE[1]))
        rgb = ",".join(f"{v:.0f}" for v in r["mean_rgb"])
        lines.append(f"{name:52s} {r['width']:>4d}x{r['height']:<4d} {covered:7.2f} {diff} "
                     f"{r['immerkaer_sigma']:9.2f} {r['mean_level']:6.1f} {r['r_over_g']:5.2f} {r['b_over_g']:5.2f}"
                     f"   {rgb}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", nargs="+", help="shipped scene names or spec paths (default: the corridors, "
                        "glass_partition and the tabletop specs)")
    parser.add_argument("--poses", type=int, default=1, help="trajectory poses per scene (two renders each)")
    parser.add_argument("--width", type=int, default=424)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--revision", type=int, nargs="+", default=None, metavar="N",
                        help="emulator revisions to measure, each scene's rows side by side (default: the current "
                             "one; 5: the raw 4-spp colour estimate, 6: the colour imager model; "
                             "glaresim.render.emulator.revision_config)")
    parser.add_argument("--direct", nargs="+", default=None, metavar="MODE",
                        help="ColourCameraConfig.direct modes to measure for each revision ('path', 'lamp_pass'; "
                             "default: the revision's own)")
    parser.add_argument("--real", type=Path, default=DEFAULT_REAL, help="folder of the real samples")
    parser.add_argument("--no-real", action="store_true", help="skip the real frames")
    parser.add_argument("--json", type=Path, help="write the figures here")
    args = parser.parse_args(argv)

    from glaresim.errors import ConfigError
    from glaresim.render.emulator import CURRENT_REVISION, revision_config

    revisions = args.revision or [CURRENT_REVISION]
    directs = args.direct or [None]
    for revision in revisions:
        try:
            revision_config(revision)  # an unknown revision or mode fails here, before any render
            for direct in directs:
                revision_colour_config(revision, args.width, args.height, direct)
        except ConfigError as err:
            parser.error(str(err))
    rows: dict[str, dict[str, Any]] = {}
    for scene in args.scenes or shipped_scenes():
        for revision in revisions:
            for direct in directs:
                name = " ".join(["emulated rev", str(revision), *([direct] if direct else []), scene])
                rows[name] = emulated_stats(scene, args.poses, args.width, args.height, revision, direct)
    real_root = args.real.resolve()
    if not args.no_real:
        if real_root.is_dir():
            rows.update({f"real {k}": v for k, v in real_stats(real_root).items()})
        else:
            print(f"(real frames skipped: {real_root} is absent)")
    print(table(rows))
    load = os.getloadavg()
    print(f"\nload average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} on {os.cpu_count()} cores; "
          + ", ".join(f"{' '.join(k.split()[1:])} {v['seconds_per_render']:.2f} s/frame"
                      for k, v in rows.items() if "seconds_per_render" in v)
          + " (one process: bench_emulate.py times each configuration alone)")
    if args.json:
        result = {"rows": rows, "load_average": list(load), "cpu_count": os.cpu_count()}
        args.json.write_text(json.dumps(json_ready(result), indent=2, sort_keys=True, allow_nan=False) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
