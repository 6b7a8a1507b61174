"""How much of the eq. (2) label is predictable at all: the noise-realisation oracle against DRM, per level.

    .venv/bin/python benchmarks/drm_ceiling.py [--scenes corridor_L0 corridor_L1 corridor_L2] [--seeds 100 101]
        [--poses 0 12 24 36] [--realisations 8] [--width 424 --height 240] [--model models/drm.safetensors]
        [--json ceiling.json]

For every pose it emulates the frame (``Emulator.frame``, the bytes ``glaresim render`` writes for that
scene seed and pose) and ``realisations - 1`` more measurements of the same pose (``Emulator.measurements``:
with revision 3's deterministic lamp and projector passes only the sensor noise differs, as between two
captures by a still camera). Each realisation is labelled against the exact depth (eq. 2, valid pixels).
The oracle scores a pixel of realisation k by how often it was reliable in the other realisations
(``realisation_frequency_reliability``): it knows the scene and the noise model exactly, but not the noise
in front of it. Its pooled AUPRC of unreliable among valid pixels is the part of the label a per-pixel
predictor can reach from the scene; DRM (the shipped weights, default ``Reliability``, no previous frame)
and the depth-residual baseline are scored on the same realisations. Also printed, of the unreliable
valid pixels: the share that is reliable in most other realisations ("flips": noise decides the label) and
the share within 5 % of the truth (sub-pixel error across the 2 % line).

The scene seeds 100-101 and the poses 0-36 are among those of models/MODEL_CARD.md's held-out set
(v3-heldout: ``--seed 100-101 --frames 8 --stride 6``), none trained or calibrated on. About 6 min on 2 cores
with the defaults.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", default=["corridor_L0", "corridor_L1", "corridor_L2"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[100, 101])
    ap.add_argument("--poses", nargs="+", type=int, default=[0, 12, 24, 36])
    ap.add_argument("--realisations", type=int, default=8)
    ap.add_argument("--width", type=int, default=424)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--model", default=None, help="DRM weights (default: the shipped models/drm.safetensors)")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args(argv)
    if args.realisations < 2:
        ap.error("--realisations must be >= 2 (the oracle leaves one out)")

    from glaresim.drm import Reliability
    from glaresim.drm.evaluate import local_depth_residual_reliability, realisation_frequency_reliability
    from glaresim.jobs import emulator_config
    from glaresim.labels import compute_labels
    from glaresim.metrics import auprc
    from glaresim.render.emulator import Emulator

    config = emulator_config(args.width, args.height)
    rel = Reliability(args.model)
    pooled: dict[str, dict[str, list[np.ndarray]]] = {}
    t0 = time.perf_counter()
    for scene in args.scenes:
        for seed in args.seeds:
            emu = Emulator(scene, config, scene_seed=seed)
            level = str(emu.source.glare_level)
            for i in args.poses:
                pose = np.asarray(emu.source.trajectory[i])
                frame = emu.frame(pose, seed=seed, frame_index=i)
                depths = np.concatenate([frame.depth_m[None],
                                         emu.measurements(pose, args.realisations - 1, seed, i)])
                labels = [compute_labels(d, frame.depth_gt_m, config.labels) for d in depths]
                valid = np.stack([~lb.hole for lb in labels])
                unreliable = np.stack([lb.reliability_binary < 0.5 for lb in labels]) & valid
                oracle = realisation_frequency_reliability(unreliable, valid, prior=0.5)
                drm = np.stack([rel(dataclasses.replace(frame, depth_m=d)) for d in depths])
                residual = local_depth_residual_reliability(torch.from_numpy(depths[:, None]))[:, 0].numpy()
                err_rel = np.abs(depths - frame.depth_gt_m) / np.maximum(frame.depth_gt_m, 1e-6)
                p = pooled.setdefault(level, {k: [] for k in ("unreliable", "oracle", "drm", "residual",
                                                              "within5", "flips")})
                p["unreliable"].append(unreliable[valid])
                p["oracle"].append(oracle[valid])
                p["drm"].append(drm[valid])
                p["residual"].append(residual[valid])
                p["within5"].append((err_rel < 0.05)[valid])
                p["flips"].append((oracle > 0.5)[valid])
                print(f"{scene} seed {seed} pose {i}: unreliable {unreliable[valid].mean():.3f} of valid, "
                      f"{time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)

    report: dict[str, dict[str, float]] = {}
    for level, p in sorted(pooled.items()):
        a = {k: np.concatenate(v) for k, v in p.items()}
        bad = a["unreliable"]
        target = (~bad).astype(np.float32)  # auprc's target is R* (1 = reliable)
        report[level] = {
            "valid_pixels": int(bad.size),
            "unreliable_rate_valid": float(bad.mean()),
            **{f"auprc_{m}": auprc(a[m], target, positive="unreliable") for m in ("oracle", "drm", "residual")},
            "flips_of_unreliable": float(a["flips"][bad].mean()),
            "within5_of_unreliable": float(a["within5"][bad].mean()),
        }
    print("| level | valid px | unreliable | oracle AUPRC | DRM AUPRC | residual AUPRC | flips | within 5 % |")
    print("|---|---|---|---|---|---|---|---|")
    for level, r in report.items():
        print(f"| {level} | {r['valid_pixels']} | {r['unreliable_rate_valid']:.3f} | {r['auprc_oracle']:.3f} | "
              f"{r['auprc_drm']:.3f} | {r['auprc_residual']:.3f} | {r['flips_of_unreliable']:.1%} | "
              f"{r['within5_of_unreliable']:.1%} |")
    if args.json is not None:
        meta = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}
        args.json.write_text(json.dumps({"args": meta, "levels": report}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
