"""Would more depth-only features in the native refinement lift DRM's AUPRC? A probe, not a shipped fit.

    .venv/bin/python benchmarks/drm_feature_probe.py FIT_DATASET HELD_OUT_DATASET [--model models/drm.safetensors]
        [--real ../shared/data/real/cleargrasp-d435]

The shipped refinement (``glaresim.drm.refine``) is a logistic over logit R_net, three log-depth residuals
(5 / 11 / 21 px) and ln D, plus 16-bin pair tables over the residuals and ln D, fitted on FIT_DATASET's
frames at native size (20,000 valid pixels per frame, binary eq. 2 target). This script refits that recipe
and the same recipe with more depth-only features:

- the hole share (invalid pixels) in 5, 11 and 21 px windows;
- the spread (standard deviation) of ln D over the valid pixels of 5 and 11 px windows;
- the magnitude of the log-depth gradient.

Each variant is scored on every valid pixel of HELD_OUT_DATASET (AUPRC of unreliable pixels, per glare
level). Its own copy of the shipped recipe should match the weight file's figures: that checks the probe.
With ``--real`` each variant is also scored on real recordings through ``glaresim validate``'s
reliability accounting (pixels with depth and a reference), its windows scaled to the frame's width as
the shipped refinement's are (``NativeRefinement.scaled_to_width``).
It uses the refinement's private fitting helpers. The figures in models/card-notes.md come from the v4-fit
and v3-heldout (revision 4) commands given there; ~1 min on 2 cores. ``--ir`` swaps in features of the
frames' IR pair (``ir_features``: texture, saturation and how well the chosen match fits in IR).
"""

from __future__ import annotations

import argparse
import tempfile
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import torch

from glaresim.dataset import DRMDataset
from glaresim.drm import Reliability
from glaresim.drm.refine import _fit_tables, _logistic_fit, _table_bins_of, refinement_features, scaled_window_px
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
IR_VARIANTS = {
    "shipped recipe (logit R, residuals, ln D)": [0, 1, 2, 3, 4],
    "+ IR texture (ln mean 5, contrast 5 / 11, saturated share 5)": [0, 1, 2, 3, 4, 11, 12, 13, 14],
    "+ the match seen in IR (ZNCC 7 / 11, residual 5)": [0, 1, 2, 3, 4, 15, 16, 17],
    "+ all IR features": [0, 1, 2, 3, 4, 11, 12, 13, 14, 15, 16, 17],
}
"""``--ir``: columns 11-17 are ``ir_features`` (the frames' left and right IR images)."""


FIT_WIDTH_PX = 424
"""Width the windows are given at (the fit sets' native width)."""


def _scaled(window_px: int, width_px: int) -> int:
    """``window_px`` at FIT_WIDTH_PX scaled to ``width_px``, as the shipped refinement scales its windows."""
    return scaled_window_px(window_px, FIT_WIDTH_PX, width_px)


def extra_features(depth_m: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(H, W, 6) float64: hole shares (5 / 11 / 21 px), ln D spread (5 / 11 px), ln |grad ln D|, all native
    (windows scaled from FIT_WIDTH_PX to the frame's width)."""
    v = valid.astype(np.float64)
    w = depth_m.shape[1]
    box = {"borderType": cv2.BORDER_CONSTANT}
    out = [1.0 - cv2.boxFilter(v, -1, (_scaled(k, w),) * 2, normalize=True, **box) for k in (5, 11, 21)]
    log_d = np.log(np.where(valid, depth_m, 1.0))
    for k in (_scaled(5, w), _scaled(11, w)):
        n = np.maximum(cv2.boxFilter(v, -1, (k, k), normalize=False, **box), 1.0)
        mean = cv2.boxFilter(log_d * v, -1, (k, k), normalize=False, **box) / n
        var = np.maximum(cv2.boxFilter(log_d * log_d * v, -1, (k, k), normalize=False, **box) / n - mean**2, 0.0)
        out.append(np.log(np.sqrt(var) / 0.02 + 1e-4))
    gy, gx = np.gradient(log_d)
    out.append(np.log(np.hypot(gx, gy) * v * (w / FIT_WIDTH_PX) / 0.02 + 1e-4))  # per fit-size pixel
    return np.stack(out, axis=-1)


def ir_features(ir_left: np.ndarray, ir_right: np.ndarray, depth_m: np.ndarray, fx_px: float,
                baseline_m: float = 0.050) -> np.ndarray:
    """(H, W, 7) float64 features of a frame's IR pair (8-bit levels), windows in native pixels: ln of the left
    IR's 5 px mean; its contrast (std / mean) in 5 and 11 px; the share of saturated pixels (>= 250) in 5 px;
    the zero-mean normalised correlation of the left image with the right one shifted by the measured
    disparity fx B / D, in 7 and 11 px (how well the match the camera chose fits); and ln of the mean absolute
    difference of that pair in 5 px over the mean. The D435 can stream both IR images; the paper's DRM sees
    RGB-D only, so this asks whether they hold what it misses."""
    left, right = ir_left.astype(np.float64), ir_right.astype(np.float64)
    h, w = left.shape

    def box(x: np.ndarray, k: int) -> np.ndarray:
        return cv2.boxFilter(x, -1, (k, k), normalize=True, borderType=cv2.BORDER_REFLECT)

    d = np.where(depth_m > 0, fx_px * baseline_m / np.maximum(depth_m, 1e-3), 0.0).astype(np.float32)
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    warped = cv2.remap(right.astype(np.float32), xs - d, ys, cv2.INTER_LINEAR,
                       borderMode=cv2.BORDER_REPLICATE).astype(np.float64)
    mean5 = box(left, 5)
    out = [np.log(mean5 + 1.0)]
    for k in (5, 11):
        m = box(left, k)
        out.append(np.sqrt(np.maximum(box(left * left, k) - m * m, 0.0)) / (m + 1.0))
    out.append(box((left >= 250).astype(np.float64), 5))
    for k in (7, 11):
        ml, mr = box(left, k), box(warped, k)
        vl = np.maximum(box(left * left, k) - ml * ml, 0.0)
        vr = np.maximum(box(warped * warped, k) - mr * mr, 0.0)
        out.append((box(left * warped, k) - ml * mr) / np.sqrt(vl * vr + 1.0))
    out.append(np.log(box(np.abs(left - warped), 5) / (mean5 + 1.0) + 1e-3))
    return np.stack(out, axis=-1)


def pixel_features(r_net: np.ndarray, depth_m: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(H, W, 11) features of one frame (the column order of VARIANTS)."""
    depth = np.where(valid, depth_m, 0.0)
    windows = tuple(_scaled(k, depth.shape[1]) for k in WINDOWS_PX)
    return np.concatenate([refinement_features(r_net, depth, windows), extra_features(depth, valid)], -1)


def features(rel: Reliability, folder: Path, pixels_per_frame: int | None,
             ir: bool = False) -> tuple[np.ndarray, ...]:
    """(N, 11) features (``ir``: (N, 18), ``ir_features`` appended), (N,) binary targets and (N,) glare levels
    of the valid pixels of ``folder``."""
    ds = DRMDataset(folder, size=None)
    rng = np.random.default_rng(0)
    xs, ys, levels = [], [], []
    for i in range(len(ds)):
        item = ds[i]
        with torch.inference_mode():
            r = rel.predict(item["rgb"][None], item["depth_m"][None], item["delta_depth_m"][None],
                            refine=False)[0, 0].numpy()
        valid = (item["valid"][0].numpy() > 0) & (r > 0)
        x = pixel_features(r, item["depth_m"][0].numpy(), valid)
        if ir:
            frame = ds.reader.frame(item["frame_id"])
            if frame.ir_left is None or frame.ir_right is None:
                raise SystemExit(f"{folder}: frame {item['frame_id']} has no IR pair; --ir needs emulated frames")
            x = np.concatenate([x, ir_features(frame.ir_left, frame.ir_right, frame.depth_m,
                                               frame.intrinsics.fx_px)], axis=-1)
        x = x[valid]
        y = item["reliability_binary"][0].numpy()[valid].astype(np.float64)
        if pixels_per_frame is not None and len(y) > pixels_per_frame:
            pick = rng.choice(len(y), size=pixels_per_frame, replace=False)
            x, y = x[pick], y[pick]
        xs.append(x)
        ys.append(y)
        levels.append(np.full(len(y), item["glare_level"]))
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(levels)


def fit_variant(cols: list[int], fit: tuple[np.ndarray, ...]) -> Callable[[np.ndarray], np.ndarray]:
    """Logistic + pair tables (all columns but logit R) fitted on ``fit``: (N, 11) features -> (N,) R."""
    xf, yf, _ = fit
    w = _logistic_fit(xf[:, cols], yf)
    offset = (w[0] + xf[:, cols] @ w[1:]).astype(np.float32)
    ranges, pairs, values = _fit_tables(xf[:, cols], yf, offset, TABLE_BINS, range(1, len(cols)), seed=0)
    lo, hi = (np.array(a) for a in zip(*ranges, strict=True))

    def predict(x: np.ndarray) -> np.ndarray:
        bins = _table_bins_of(x[:, cols], lo, hi, TABLE_BINS)
        logit = w[0] + x[:, cols] @ w[1:]
        for k, (p, q) in enumerate(pairs):
            logit += np.asarray(values[k])[bins[:, p] * TABLE_BINS + bins[:, q]]
        return 1.0 / (1.0 + np.exp(-logit))

    return predict


def real_auprc(predict: Callable[[np.ndarray], np.ndarray], rel: Reliability, recording: Path,
               out_dir: Path) -> dict[str, float]:
    """AUPRC of unreliable pixels with depth (and of validity) on a real recording, via ``validate``."""
    from glaresim.sim2real.inputs import SyntheticConfig
    from glaresim.sim2real.validate import ValidateConfig, validate_recordings

    def source(frame, previous=None) -> np.ndarray:
        r_net = rel(frame, previous)
        valid = (frame.depth_m > 0) & np.isfinite(frame.depth_m) & (r_net > 0)
        out = np.zeros(frame.shape, np.float32)
        out[valid] = predict(pixel_features(r_net, frame.depth_m, valid)[valid])
        return out

    config = ValidateConfig(synthetic=SyntheticConfig(scenes=()), methods=("naive",))
    return validate_recordings([recording], out_dir, source, config)["overall"]["auprc"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("fit", type=Path, help="dataset folder to fit on (never the held-out one)")
    parser.add_argument("held_out", type=Path, help="dataset folder to score on")
    parser.add_argument("--model", type=Path, default=None, help="DRM weights (default: the shipped ones)")
    parser.add_argument("--real", type=Path, default=None, help="also score on this real recording (validate)")
    parser.add_argument("--ir", action="store_true",
                        help="the IR variants instead: features of the frames' IR pair (ir_features)")
    args = parser.parse_args()
    if args.ir and args.real is not None:
        parser.error("--ir cannot score --real: the real recordings in ../shared have no IR streams")
    rel = Reliability(args.model, refine=False, calibrate=False)
    fit = features(rel, args.fit, pixels_per_frame=20000, ir=args.ir)
    xh, yh, lh = features(rel, args.held_out, pixels_per_frame=None, ir=args.ir)
    print(f"fit pixels {len(fit[1])}, held-out valid pixels {len(yh)}; AUPRC of unreliable, valid pixels")
    for name, cols in (IR_VARIANTS if args.ir else VARIANTS).items():
        predict = fit_variant(cols, fit)
        r = predict(xh)
        line = " / ".join(f"{lv} {auprc(r[lh == lv], yh[lh == lv], positive='unreliable'):.3f}"
                          for lv in sorted(set(lh)))
        if args.real is not None:
            with tempfile.TemporaryDirectory() as tmp:
                real = real_auprc(predict, rel, args.real, Path(tmp))
            line += f"; {args.real.name} {real['drm']:.3f} (validity {real['validity']:.3f})"
        print(f"{name}: {line}")


if __name__ == "__main__":
    main()
