"""Emulator fidelity against the real D435 (issue 18): flat-wall fill and error, corridor hole/spike rates.

Run: ``.venv/bin/python benchmarks/bench_fidelity.py [--part wall,corridor] [--width 848 --height 480]
[--seeds 4 --poses 2] [--json out.json]``. Prints one table per part with the acceptance figure beside
each measurement:

- Matte fronto-parallel wall at 1, 2, 3 m (``builtin:wall``), projector on: interior fill (valid share of
  the central 80 %, the left invalid band excluded: it is geometry, fx B / Z columns, not a failure), RMS
  and p99 of |D - D*| against Z^2 * 0.10 / (fx B) (Intel's flat-wall figure with a 0.10 px subpixel).
- Corridors L0/L1/L2 on held-out scene seeds (20000 + k, never in a training set), ``--poses`` poses spread
  along each trajectory: HR and SR over all pixels (paper Table IV's definition) and HR without the left
  invalid band, against the bands of issue 18. SR is spikes / valid pixels (``glaresim.metrics.spike_rate``),
  against the exact depth D*; both also within ``NEAR_M`` of the camera (HR there with and without the band);
  ``--reference-renders N`` adds SR against the temporally filtered reference (the paper's Table IV
  reference, Fig. 2a).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time

import numpy as np

WALL_DISTANCES_M = (1.0, 2.0, 3.0)
SUBPIXEL_PX = 0.10
BANDS = {"L0": ((0.0, 0.03), (0.0, 0.02)), "L1": ((0.10, 0.25), (0.05, 0.15)), "L2": ((0.35, 0.55), (0.20, 0.35))}
"""Issue 18's acceptance bands per level: (HR lo, hi), (SR lo, hi)."""
HELD_OUT_SEED0 = 20000
NEAR_M = 4.0
"""Also reported: HR and SR over the pixels whose exact depth is within this range (a costmap's reach)."""


def _config(width: int, height: int, spp: int | None, revision: int | None, lamp_samples: int | None = None,
            preset: str = "default"):
    """The emulator measured: the default, or an older revision (3 or 4: ``glaresim.render.emulator.revision_config``,
    ``--revision N``);
    ``lamp_samples``: the lamp pass's points per emitter axis instead of the default's (``--lamp-samples``);
    ``preset``: the D4 preset (``glaresim.stereo.PRESETS`` name or a realsense-viewer JSON file, ``--preset``)."""
    from glaresim.render.emulator import EmulatorConfig, revision_config, with_resolution

    config = dataclasses.replace(with_resolution(EmulatorConfig(render_rgb=False), width, height), spp=spp,
                                 preset=preset)
    if lamp_samples is not None:
        config = dataclasses.replace(config, lamp_pass=dataclasses.replace(config.lamp_pass, samples=lamp_samples))
    return config if revision is None else revision_config(revision, config)


def wall_figures(width: int = 848, height: int = 480, spp: int | None = None, seed: int = 3,
                 revision: int | None = None, lamp_samples: int | None = None, preset: str = "default") -> list[dict]:
    """Fill, RMS and p99 |error| of a matte wall at each of ``WALL_DISTANCES_M`` (central 80 %, band out)."""
    from glaresim.render.builtin_scenes import wall_scene
    from glaresim.render.emulator import Emulator

    rows = []
    for distance in WALL_DISTANCES_M:
        t = time.perf_counter()
        config = _config(width, height, spp, revision, lamp_samples, preset)
        frame = Emulator(wall_scene(distance), config).frame(seed=seed)
        fx = frame.intrinsics.fx_px
        band = math.ceil(fx * 0.050 / distance) + 2
        h, w = frame.shape
        rows_sl = slice(h // 10, h - h // 10)
        cols_sl = slice(max(w // 10, band), w - w // 10)
        d, gt = frame.depth_m[rows_sl, cols_sl], frame.depth_gt_m[rows_sl, cols_sl]
        valid = d > 0
        e = np.abs(d - gt)[valid]
        limit = distance**2 * SUBPIXEL_PX / (fx * 0.050)
        rows.append({
            "distance_m": distance, "fill": float(valid.mean()), "rms_mm": 1e3 * float(np.sqrt(np.mean(e**2))),
            "p99_mm": 1e3 * float(np.percentile(e, 99)), "rms_limit_mm": 1e3 * limit,
            "seconds": time.perf_counter() - t,
        })
    return rows


def corridor_figures(width: int = 848, height: int = 480, spp: int | None = None, seeds: int = 4,
                     poses: int = 2, levels: tuple[str, ...] = ("L0", "L1", "L2"),
                     reference_renders: int = 0, revision: int | None = None,
                     lamp_samples: int | None = None, preset: str = "default") -> list[dict]:
    """HR/SR per level over ``seeds`` held-out scene seeds x ``poses`` poses each; with ``reference_renders``
    also SR against the temporally filtered reference (median of that many renders, paper Fig. 2a)."""
    from glaresim.labels import compute_labels
    from glaresim.render.emulator import Emulator

    rows = []
    for level in levels:
        hole, spike, valid, hole_noband, n_px, n_noband = 0, 0, 0, 0, 0, 0
        near = [0, 0, 0, 0, 0, 0]  # pixels with D* <= NEAR_M: holes, spikes, valid, all; holes, all outside the band
        temporal = [0, 0, 0, 0]  # spikes against the temporal reference, valid pixels with one; both within NEAR_M
        t = time.perf_counter()
        for k in range(seeds):
            seed = HELD_OUT_SEED0 + k
            em = Emulator(f"corridor_{level}", _config(width, height, spp, revision, lamp_samples, preset),
                          scene_seed=seed)
            traj = em.source.trajectory
            for j in range(poses):
                idx = int(j * (len(traj) - 1) / max(poses, 1))
                frame = em.frame(traj[idx], seed=seed, frame_index=idx)
                lab = frame.labels
                gt = frame.depth_gt_m
                with np.errstate(divide="ignore"):
                    band_px = np.where(gt > 0, frame.intrinsics.fx_px * 0.050 / gt, 0.0)
                cols = np.arange(frame.shape[1])[None, :]
                outside = cols >= band_px
                if reference_renders > 0:
                    ref = em.temporal_reference(traj[idx], reference_renders, seed=seed, frame_index=idx)
                    lab_t = compute_labels(frame.depth_m, ref)
                    with_ref = ~lab_t.hole & (ref > 0)
                    temporal[0] += int(lab_t.spike.sum())
                    temporal[1] += int(with_ref.sum())
                    temporal[2] += int((lab_t.spike & (ref <= NEAR_M)).sum())
                    temporal[3] += int((with_ref & (ref <= NEAR_M)).sum())
                hole += int(lab.hole.sum())
                spike += int(lab.spike.sum())
                valid += int((~lab.hole).sum())
                r = (gt > 0) & (gt <= NEAR_M)
                near[0] += int((lab.hole & r).sum())
                near[1] += int((lab.spike & r).sum())
                near[2] += int((~lab.hole & r).sum())
                near[3] += int(r.sum())
                near[4] += int((lab.hole & r & outside).sum())
                near[5] += int((r & outside).sum())
                n_px += lab.hole.size
                hole_noband += int((lab.hole & outside).sum())
                n_noband += int(outside.sum())
        (hlo, hhi), (slo, shi) = BANDS[level]
        hr, sr = hole / n_px, spike / max(valid, 1)
        sr_t = temporal[0] / temporal[1] if temporal[1] else None
        rows.append({"level": level, "HR": hr, "SR": sr, "HR_no_band": hole_noband / max(n_noband, 1),
                     f"HR_within_{NEAR_M:g}m": near[0] / max(near[3], 1),
                     f"SR_within_{NEAR_M:g}m": near[1] / max(near[2], 1), f"share_within_{NEAR_M:g}m": near[3] / n_px,
                     f"HR_no_band_within_{NEAR_M:g}m": near[4] / max(near[5], 1),
                     "SR_temporal": sr_t,
                     f"SR_temporal_within_{NEAR_M:g}m": temporal[2] / temporal[3] if temporal[3] else None,
                     "reference_renders": reference_renders, "frames": seeds * poses,
                     "HR_band": [hlo, hhi], "SR_band": [slo, shi],
                     "HR_ok": hlo <= hr <= hhi, "SR_ok": slo <= sr <= shi,
                     "SR_temporal_ok": None if sr_t is None else slo <= sr_t <= shi,
                     "seconds_per_frame": (time.perf_counter() - t) / (seeds * poses)})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--part", default="wall,corridor")
    ap.add_argument("--width", type=int, default=848)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--spp", type=int, default=None)
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--poses", type=int, default=2)
    ap.add_argument("--levels", default="L0,L1,L2")
    ap.add_argument("--json", default=None)
    ap.add_argument("--revision", type=int, choices=(3, 4), default=None,
                    help="measure an older revision's emulator (revision_config; default: the current one)")
    ap.add_argument("--lamp-samples", type=int, default=None, metavar="N",
                    help="the lamp pass with N x N points per emitter (LampPassConfig.samples; default 1)")
    ap.add_argument("--preset", default="default",
                    help="D4 preset: default, high_accuracy or a realsense-viewer JSON file (default: default)")
    ap.add_argument("--reference-renders", type=int, default=0,
                    help="also SR against the temporal reference of this many renders (paper Fig. 2a)")
    args = ap.parse_args(argv)
    parts = args.part.split(",")
    out: dict = {"width": args.width, "height": args.height, "revision": args.revision,
                 "lamp_samples": args.lamp_samples, "preset": args.preset}
    if "wall" in parts:
        out["wall"] = wall_figures(args.width, args.height, args.spp, revision=args.revision,
                                   lamp_samples=args.lamp_samples, preset=args.preset)
        print(f"matte wall at {args.width}x{args.height} (central 80 %, left band out)")
        print("  Z m   fill     RMS mm (limit)    p99 mm (limit 3xRMS limit)")
        for r in out["wall"]:
            print(f"  {r['distance_m']:.0f}   {r['fill']:.4f}  {r['rms_mm']:6.2f} ({r['rms_limit_mm']:5.2f})"
                  f"   {r['p99_mm']:6.2f} ({3 * r['rms_limit_mm']:5.2f})")
    if "corridor" in parts:
        out["corridor"] = corridor_figures(args.width, args.height, args.spp, args.seeds, args.poses,
                                           tuple(args.levels.split(",")), args.reference_renders, args.revision,
                                           args.lamp_samples, args.preset)
        print(f"corridors at {args.width}x{args.height}, held-out seeds {HELD_OUT_SEED0}+, "
              f"{args.seeds}x{args.poses} poses per level")
        print("  level  HR (band)            SR (band)            HR w/o left band  "
              f"HR/SR within {NEAR_M:g} m  s/frame")
        for r in out["corridor"]:
            print(f"  {r['level']}     {r['HR']:.3f} ({r['HR_band'][0]:.2f}-{r['HR_band'][1]:.2f}) "
                  f"{'ok ' if r['HR_ok'] else 'MISS'}  {r['SR']:.3f} ({r['SR_band'][0]:.2f}-{r['SR_band'][1]:.2f}) "
                  f"{'ok ' if r['SR_ok'] else 'MISS'}  {r['HR_no_band']:.3f}            "
                  f"{r[f'HR_within_{NEAR_M:g}m']:.3f}/{r[f'SR_within_{NEAR_M:g}m']:.3f}        "
                  f"{r['seconds_per_frame']:.1f}")
            print(f"         HR within {NEAR_M:g} m without the left band: "
                  f"{r[f'HR_no_band_within_{NEAR_M:g}m']:.3f}")
            if r["SR_temporal"] is not None:
                print(f"         SR against the temporal reference ({r['reference_renders']} renders; Table IV's "
                      f"reference): {r['SR_temporal']:.3f} {'ok' if r['SR_temporal_ok'] else 'MISS'}, "
                      f"within {NEAR_M:g} m {r[f'SR_temporal_within_{NEAR_M:g}m']:.3f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
