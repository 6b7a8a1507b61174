"""Would more depth-only features in the native refinement lift DRM's AUPRC? A probe, not a shipped fit.

    .venv/bin/python benchmarks/drm_feature_probe.py FIT_DATASET HELD_OUT_DATASET [--model models/drm.safetensors]

The shipped refinement (``glaresim.drm.refine``) is a logistic over logit R_net, three log-depth residuals
(5 / 11 / 21 px) and ln D, plus 16-bin pair tables over the residuals and ln D, fitted on FIT_DATASET's
frames at native size (20,000 valid pixels per frame, binary eq. 2 target). This script refits that recipe
and the same recipe with more depth-only features:

- the hole share (invalid pixels) in 5, 11 and 21 px windows;
- the spread (standard deviation) of ln D over the valid pixels of 5 and 11 px windows;
- the magnitude of the log-depth gradient.

Each variant is scored on every valid pixel of HELD_OUT_DATASET (AUPRC of unreliable pixels, per glare
level). Its own copy of the shipped recipe should match the weight file's figures: that checks the probe.
It uses the refinement's private fitting helpers. The figures in models/card-notes.md come from the v4-fit
and v3-heldout (revision 4) commands given there; ~1 min on 2 cores.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np
import torch

from glaresim.dataset import DRMDataset
from glaresim.drm import Reliability
from glaresim.drm.refine import _fit_tables, _logistic_fit, _table_bins_of, refinement_features
from glaresim.metrics import auprc

WINDOWS_PX = (5, 11, 21)
"""Residual windows of the shipped refinement, native pixels."""
TABLE_BINS = 16
"""Bins per feature of the pair tables, as shipped."""
VARIANTS = {
    "shipped recipe (logit R, residuals, ln D)": [0, 1, 2, 3, 4],
    "+ holes 11 / 21, spread 5": [0, 1, 2, 3, 4, 6, 7, 8],
    "+ holes 5 / 11 / 21, spread 5 / 11, gradient": list(range(11)),
}
"""Feature columns of each variant (0 logit R, 1-3 residuals 5 / 11 / 21 px, 4 ln D, 5-7 hole shares 5 / 11 /
21 px, 8-9 ln D spread 5 / 11 px, 10 gradient); the tables cover all of them but logit R, as shipped."""


def extra_features(depth_m: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(H, W, 6) float64: hole shares (5 / 11 / 21 px), ln D spread (5 / 11 px), ln |grad ln D|, all native."""
    v = valid.astype(np.float64)
    box = {"borderType": cv2.BORDER_CONSTANT}
    out = [1.0 - cv2.boxFilter(v, -1, (k, k), normalize=True, **box) for k in (5, 11, 21)]
    log_d = np.log(np.where(valid, depth_m, 1.0))
    for k in (5, 11):
        n = np.maximum(cv2.boxFilter(v, -1, (k, k), normalize=False, **box), 1.0)
        mean = cv2.boxFilter(log_d * v, -1, (k, k), normalize=False, **box) / n
        var = np.maximum(cv2.boxFilter(log_d * log_d * v, -1, (k, k), normalize=False, **box) / n - mean**2, 0.0)
        out.append(np.log(np.sqrt(var) / 0.02 + 1e-4))
    gy, gx = np.gradient(log_d)
    out.append(np.log(np.hypot(gx, gy) * v / 0.02 + 1e-4))
    return np.stack(out, axis=-1)


def features(rel: Reliability, folder: Path, pixels_per_frame: int | None) -> tuple[np.ndarray, ...]:
    """(N, 11) features, (N,) binary targets and (N,) glare levels of the valid pixels of ``folder``."""
    ds = DRMDataset(folder, size=None)
    rng = np.random.default_rng(0)
    xs, ys, levels = [], [], []
    for i in range(len(ds)):
        item = ds[i]
        with torch.inference_mode():
            r = rel.predict(item["rgb"][None], item["depth_m"][None], item["delta_depth_m"][None],
                            refine=False)[0, 0].numpy()
        valid = (item["valid"][0].numpy() > 0) & (r > 0)
        depth = np.where(valid, item["depth_m"][0].numpy(), 0.0)
        x = np.concatenate([refinement_features(r, depth, WINDOWS_PX), extra_features(depth, valid)], -1)[valid]
        y = item["reliability_binary"][0].numpy()[valid].astype(np.float64)
        if pixels_per_frame is not None and len(y) > pixels_per_frame:
            pick = rng.choice(len(y), size=pixels_per_frame, replace=False)
            x, y = x[pick], y[pick]
        xs.append(x)
        ys.append(y)
        levels.append(np.full(len(y), item["glare_level"]))
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(levels)


def fit_and_score(cols: list[int], fit: tuple[np.ndarray, ...], held: tuple[np.ndarray, ...]) -> dict[str, float]:
    """Logistic + pair tables (all columns but logit R) on ``fit``; AUPRC of unreliable per level on ``held``."""
    xf, yf, _ = fit
    xh, yh, lh = held
    w = _logistic_fit(xf[:, cols], yf)
    offset = (w[0] + xf[:, cols] @ w[1:]).astype(np.float32)
    ranges, pairs, values = _fit_tables(xf[:, cols], yf, offset, TABLE_BINS, range(1, len(cols)), seed=0)
    lo, hi = (np.array(a) for a in zip(*ranges, strict=True))
    bins = _table_bins_of(xh[:, cols], lo, hi, TABLE_BINS)
    logit = w[0] + xh[:, cols] @ w[1:]
    for k, (p, q) in enumerate(pairs):
        logit += np.asarray(values[k])[bins[:, p] * TABLE_BINS + bins[:, q]]
    r = 1.0 / (1.0 + np.exp(-logit))
    return {lv: auprc(r[lh == lv], yh[lh == lv], positive="unreliable") for lv in sorted(set(lh))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("fit", type=Path, help="dataset folder to fit on (never the held-out one)")
    parser.add_argument("held_out", type=Path, help="dataset folder to score on")
    parser.add_argument("--model", type=Path, default=None, help="DRM weights (default: the shipped ones)")
    args = parser.parse_args()
    rel = Reliability(args.model, refine=False, calibrate=False)
    fit = features(rel, args.fit, pixels_per_frame=20000)
    held = features(rel, args.held_out, pixels_per_frame=None)
    print(f"fit pixels {len(fit[1])}, held-out valid pixels {len(held[1])}; AUPRC of unreliable, valid pixels")
    for name, cols in VARIANTS.items():
        scores = fit_and_score(cols, fit, held)
        print(f"{name}: " + " / ".join(f"{lv} {s:.3f}" for lv, s in scores.items()))


if __name__ == "__main__":
    main()
