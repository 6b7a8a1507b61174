"""How well a reliability map R finds unreliable depth: AUPRC and F1 per glare level, against baselines.

Definitions (used by the trainer's validation log and by the model card):

- positives are UNRELIABLE pixels, i.e. binary target R* = 0 (paper eq. 2: invalid depth, or
  |D - D*| >= 0.02 D*); a method's score for "unreliable" is 1 - R;
- ``auprc_valid``: average precision over the pixels that HAVE depth (``valid``), where the question is
  whether the method finds the spikes and wrong depths the sensor did report; ``auprc_all``: over all
  pixels (holes count as unreliable positives, which any validity test finds);
- ``f1_valid`` / ``f1_all`` at tau: a pixel is predicted unreliable when R <= tau (the costmap gate,
  tau_R = 0.3, Table II), counted exactly;
- average precision is the step-wise sum_k (recall_k - recall_{k-1}) precision_k over score thresholds
  (no interpolation; ``glaresim.metrics.auprc`` with ``positive='unreliable'``), computed here from
  4096-bin score histograms so whole data sets stream in constant memory (scores quantised to 1/4096).

Baselines: ``validity`` (R = 1 where depth is valid, else 0), ``depth_variance`` (R from the local
relative standard deviation of valid depth in a 5x5 window, ``local_depth_variance_reliability``) and
``depth_residual`` (R from how far a pixel's log depth lies from the mean of its valid neighbours in an
11x11 window, ``local_depth_residual_reliability``). The residual score works at the native resolution,
where DRM-Net sees a 320x240 copy: it measures what the paper's fixed input size costs.

Calibration (``ece_valid``, ``reliability_diagram``; of ``drm`` and the extra methods, which are
probabilities, not of the baselines): the expected calibration error of R against the binary target among
valid pixels (a valid pixel whose depth is outside the network's range has R = 0 and counts so), over 15
equal-width bins of R (``glaresim.drm.calibrate``), and the diagram's rows.

By depth band (``by_depth``): the same valid-pixel AUPRC within bands of *measured* depth. The share of
unreliable pixels grows steeply with range (a 2 % depth error is a 2 % disparity error, a fraction of a
pixel far away), so a score that only knows the depth already earns much of the all-range AUPRC; within a
band the AUPRC against the band's own unreliable rate shows what a method finds beyond range.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Callable, Iterable, Mapping, MutableMapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from glaresim.config import TAU_R_PAPER
from glaresim.drm.calibrate import ReliabilityHistogram
from glaresim.drm.refine import local_log_residual
from glaresim.errors import ConfigError
from glaresim.metrics import BINS, PRHistogram  # re-exported: streaming AUPRC lives with the metrics

__all__ = [
    "BINS",
    "DEPTH_BANDS_M",
    "PRHistogram",
    "add_reliability_diagram",
    "evaluate_directory",
    "evaluate_reliability",
    "local_depth_residual_reliability",
    "local_depth_variance_reliability",
    "realisation_frequency_reliability",
    "report_table",
    "write_report",
]

DEPTH_BANDS_M = (0.0, 2.0, 3.0, 4.0, 6.0, math.inf)
"""Edges of the measured-depth bands of ``by_depth``, metres."""


def _band_name(lo: float, hi: float) -> str:
    return f"{lo:g}-{hi:g}m" if math.isfinite(hi) else f">={lo:g}m"


def local_depth_variance_reliability(
    depth_m: torch.Tensor, window_px: int = 5, scale_rel: float = 0.02
) -> torch.Tensor:
    """Baseline R from local depth variance: 1 - s / (s + scale_rel), s = std / mean of valid depth nearby.

    Args:
        depth_m: (N, 1, H, W) z-depth, metres, 0 = invalid.
        window_px: side of the square window (odd).
        scale_rel: relative std that maps to R = 0.5 (2 %, the eq. 2 tolerance).
    Returns:
        (N, 1, H, W) float32 R in [0, 1]; 0 where depth is invalid.
    """
    if depth_m.ndim != 4 or depth_m.shape[1] != 1:
        msg = f"depth_m must have shape (N, 1, H, W), got {tuple(depth_m.shape)}"
        raise ValueError(msg)
    d = depth_m.to(torch.float64)
    v = (d > 0).to(torch.float64)
    pad = window_px // 2
    k = dict(kernel_size=window_px, stride=1, padding=pad, count_include_pad=False)
    cnt = F.avg_pool2d(v, **k)
    mean = F.avg_pool2d(d * v, **k) / cnt.clamp_min(1e-12)
    mean_sq = F.avg_pool2d(d * d * v, **k) / cnt.clamp_min(1e-12)
    std = (mean_sq - mean * mean).clamp_min(0.0).sqrt()
    s = std / mean.clamp_min(1e-6)
    r = 1.0 - s / (s + scale_rel)
    return torch.where(v > 0, r, torch.zeros_like(r)).to(torch.float32)


def local_depth_residual_reliability(
    depth_m: torch.Tensor, window_px: int = 11, scale_rel: float = 0.02
) -> torch.Tensor:
    """Baseline R from a pixel's own deviation: 1 - r / (r + scale_rel), r = |ln D - mean of ln D nearby|.

    The mean runs over the *other* valid pixels of the window, so an isolated wrong depth does not pull
    its own reference; in log depth r is a relative error (r ~ |D - D_ref| / D_ref), the quantity eq. (2)
    thresholds. A planar surface gives r ~ 0 (exactly 0 for a fronto-parallel one). The 11x11 window was
    picked on training frames (train-v3: 5-15 px tried), not on held-out ones.

    Args:
        depth_m: (N, 1, H, W) z-depth, metres, 0 = invalid.
        window_px: side of the square window (odd).
        scale_rel: relative residual that maps to R = 0.5 (2 %, the eq. 2 tolerance).
    Returns:
        (N, 1, H, W) float32 R in [0, 1]; 0 where depth is invalid, 1 where a valid pixel has no valid
        neighbour in the window (nothing to compare with).
    """
    if depth_m.ndim != 4 or depth_m.shape[1] != 1:
        msg = f"depth_m must have shape (N, 1, H, W), got {tuple(depth_m.shape)}"
        raise ValueError(msg)
    d = depth_m.detach().cpu().numpy()
    out = np.zeros(d.shape, dtype=np.float32)
    for i in range(d.shape[0]):
        r = local_log_residual(d[i, 0], window_px)  # ValueError for an even or too small window
        valid = np.isfinite(d[i, 0]) & (d[i, 0] > 0)
        out[i, 0] = np.where(valid, 1.0 - r / (r + scale_rel), 0.0)
    return torch.from_numpy(out)


def realisation_frequency_reliability(unreliable: np.ndarray, valid: np.ndarray, prior: float = 0.5) -> np.ndarray:
    """Leave-one-out oracle R of K noise realisations of one pose: for realisation k, a pixel's R is the
    share of the *other* realisations in which it was valid and reliable, among those where it was valid.

    This is what a method would score if it knew the pose's geometry and the camera's noise model exactly
    but not the noise of the frame in front of it: how often this pixel's label comes out reliable. Its
    AUPRC against realisation k's labels measures how much of the label is predictable from the scene at
    all (benchmarks/drm_ceiling.py). It is not a strict upper bound: a method that sees the frame's own
    depth can catch an error that the other realisations do not share.

    Args:
        unreliable: (K, H, W) bool, eq. (2) target R* = 0 of each realisation.
        valid: (K, H, W) bool, the realisation has depth there.
        prior: pseudo-count added to reliable and to unreliable (a pixel valid in no other realisation gets
            R = 0.5; with 0, R = 0.5 there too and a share otherwise).
    Returns:
        (K, H, W) float64 R in [0, 1].
    Raises:
        ValueError: shapes differ, not (K, H, W) or K < 2.
        ConfigError (a ValueError): a negative prior (key 'prior').
    """
    unreliable, valid = np.asarray(unreliable, bool), np.asarray(valid, bool)
    if unreliable.shape != valid.shape or unreliable.ndim != 3 or unreliable.shape[0] < 2:
        msg = f"unreliable and valid must be (K, H, W) of one shape with K >= 2, got {unreliable.shape}, {valid.shape}"
        raise ValueError(msg)
    if prior < 0:
        raise ConfigError(f"prior must be >= 0, got {prior}", key="prior")
    bad = (unreliable & valid).astype(np.float64)
    seen = valid.astype(np.float64)
    bad_others = bad.sum(axis=0, keepdims=True) - bad
    seen_others = seen.sum(axis=0, keepdims=True) - seen
    den = seen_others + 2.0 * prior
    good = seen_others - bad_others + prior
    return np.where(den > 0, good / np.where(den > 0, den, 1.0), 0.5)


Predictor = Callable[[Mapping[str, torch.Tensor]], torch.Tensor]


def _method_scores(item: Mapping, predict: Predictor, extra: Mapping[str, Predictor],
                   baselines: bool) -> dict[str, torch.Tensor]:
    scores = {"drm": predict(item)[0, 0], **{name: fn(item)[0, 0] for name, fn in extra.items()}}
    if not baselines:
        return scores
    depth = item["depth_m"][None].float()
    return {
        **scores,
        "validity": (item["valid"] > 0).float()[0],
        "depth_variance": local_depth_variance_reliability(depth * (item["valid"][None] > 0))[0, 0],
        "depth_residual": local_depth_residual_reliability(depth * (item["valid"][None] > 0))[0, 0],
    }


def evaluate_reliability(
    items: Iterable[Mapping],
    predict: Predictor,
    tau: float = TAU_R_PAPER,
    baselines: bool = True,
    depth_bands_m: Sequence[float] | None = DEPTH_BANDS_M,
    extra_methods: Mapping[str, Predictor] | None = None,
) -> dict[str, dict]:
    """AUPRC and F1 at ``tau`` of DRM (and baselines) per glare level and over all frames.

    Args:
        items: dataset items (``glaresim.dataset`` torch items: ``rgb`` (3, H, W), ``depth_m``,
            ``delta_depth_m``, ``reliability_binary``, ``valid`` (1, H, W), ``glare_level``).
        predict: item -> (1, 1, H, W) R in [0, 1] (e.g. ``lambda it: rel.predict(it['rgb'][None],
            it['depth_m'][None], it['delta_depth_m'][None])`` with a ``Reliability``).
        tau: gate threshold (Table II: 0.3); predicted unreliable when R <= tau.
        baselines: also score ``validity``, ``depth_variance`` and ``depth_residual``.
        depth_bands_m: increasing edges of measured-depth bands (metres) for ``by_depth``; None: no bands.
        extra_methods: more predictors scored beside ``drm`` under their names (e.g. ``drm_network``:
            the network without its native refinement).
    Returns:
        {level or 'all': {'frames', 'pixels', 'valid_pixels', 'unreliable_rate_valid',
        'unreliable_rate_all', method: {'auprc_valid', 'auprc_all', 'f1_valid', 'f1_all'} (``drm`` and
        the extra methods also 'ece_valid' and 'reliability_diagram': rows of ``ReliabilityHistogram``),
        'by_depth': {band name ('0-2m', ..., '>=6m'): {'valid_pixels', 'unreliable_rate_valid',
        method: {'auprc_valid', 'f1_valid'}}}}}; bands without pixels are left out.
    """
    edges = [] if depth_bands_m is None else [float(e) for e in depth_bands_m]
    if any(b <= a for a, b in itertools.pairwise(edges)):
        msg = f"depth_bands_m must increase, got {depth_bands_m}"
        raise ConfigError(msg, key="depth_bands_m")
    bands = list(itertools.pairwise(edges))
    band_hists: dict[str, dict[str, dict[str, PRHistogram]]] = {}
    extra = dict(extra_methods or {})
    methods = ("drm", *extra, *(("validity", "depth_variance", "depth_residual") if baselines else ()))
    hists: dict[str, dict[str, dict[str, PRHistogram]]] = {}
    calibrated = ("drm", *extra)  # the methods whose R means P(reliable)
    cal_hists: dict[str, dict[str, ReliabilityHistogram]] = {}
    frames: dict[str, int] = {}
    for item in items:
        level = str(item.get("glare_level") or "unknown")
        with torch.inference_mode():
            scores = _method_scores(item, predict, extra, baselines)
        unreliable = (item["reliability_binary"][0] < 0.5).numpy().ravel()
        valid = (item["valid"][0] > 0).numpy().ravel()
        depth = item["depth_m"][0].numpy().ravel()
        in_band = [valid & (depth >= lo) & (depth < hi) for lo, hi in bands]
        r_flat = {m: scores[m].numpy().ravel() for m in methods}
        s_flat = {m: 1.0 - r.astype(np.float64) for m, r in r_flat.items()}  # score for "unreliable"
        gated = {m: r <= tau for m, r in r_flat.items()}  # the costmap gate: R <= tau_R, no obstacle evidence
        for key in (level, "all"):
            frames[key] = frames.get(key, 0) + 1
            per = hists.setdefault(key, {m: {"valid": PRHistogram(), "all": PRHistogram()} for m in methods})
            for m in methods:
                per[m]["all"].add(s_flat[m], unreliable, gated[m])
                per[m]["valid"].add(s_flat[m][valid], unreliable[valid], gated[m][valid])
            cal = cal_hists.setdefault(key, {m: ReliabilityHistogram() for m in calibrated})
            for m in calibrated:
                cal[m].add(np.clip(r_flat[m][valid], 0.0, 1.0), ~unreliable[valid])
            per_band = band_hists.setdefault(key, {})
            for (lo, hi), mask in zip(bands, in_band, strict=True):
                hist = per_band.setdefault(_band_name(lo, hi), {m: PRHistogram() for m in methods})
                for m in methods:
                    hist[m].add(s_flat[m][mask], unreliable[mask], gated[m][mask])
    out: dict[str, dict] = {}
    for key, per in sorted(hists.items()):
        first = per["drm"]
        res: dict = {
            "frames": frames[key],
            "pixels": first["all"].n,
            "valid_pixels": first["valid"].n,
            "unreliable_rate_valid": first["valid"].positive_rate,
            "unreliable_rate_all": first["all"].positive_rate,
        }
        for m in methods:
            res[m] = {
                "auprc_valid": per[m]["valid"].average_precision(),
                "auprc_all": per[m]["all"].average_precision(),
                "f1_valid": per[m]["valid"].f1(),
                "f1_all": per[m]["all"].f1(),
            }
        for m in calibrated:
            res[m]["ece_valid"] = cal_hists[key][m].ece()
            res[m]["reliability_diagram"] = cal_hists[key][m].rows()
        if bands:
            res["by_depth"] = {
                name: {"valid_pixels": h["drm"].n, "unreliable_rate_valid": h["drm"].positive_rate,
                       **{m: {"auprc_valid": h[m].average_precision(), "f1_valid": h[m].f1()} for m in methods}}
                for name, h in band_hists[key].items() if h["drm"].n > 0
            }
        out[key] = res
    return out


def evaluate_directory(
    dataset_dir: str | Path,
    model_path: str | Path | None = None,
    *,
    scenes: Sequence[str] | None = None,
    backend: str = "auto",
    tau: float = TAU_R_PAPER,
    size: tuple[int, int] | None = None,
    refine: bool | str = "scaled",
    calibrate: bool | str = "auto",
    precision: str = "float",
) -> dict[str, dict]:
    """``evaluate_reliability`` of a weight file on a rendered data set folder, at native resolution.

    Args:
        dataset_dir: a folder readable by ``glaresim.dataset.DRMDataset``.
        model_path: DRM weights (None: the shipped ones).
        scenes: evaluate only frames of these scene names (the held-out scenes); None = all.
        backend: ``Reliability`` backend.
        size: (width, height) to read frames at; None = native (the model's output is upsampled to it).
        refine: ``Reliability``'s ``refine`` for ``drm`` ('auto': the weight file's native refinement on
            frames of its fit size; True: at any size; False: never); when the file has one, the network's R
            alone is also scored, as ``drm_network``.
        calibrate: ``Reliability``'s ``calibrate`` for ``drm`` ('auto'/True: the weight file's calibration;
            False: never); with both a refinement and a calibration, the refined R before the calibration is
            also scored, as ``drm_uncalibrated`` (and the network alone as ``drm_network``).
        precision: ``Reliability``'s ``precision`` ('float' or 'int8').
    Returns:
        The per-level report of ``evaluate_reliability`` plus ``'_meta'`` (model file, sha256, scenes,
        refinement, calibration and ``calibration_frames_in_sample``: evaluated frames of scenes the
        calibration was fitted on, whose ECE is then in-sample).
    """
    from glaresim.dataset import DRMDataset
    from glaresim.drm.infer import Reliability

    rel = Reliability(model_path, backend=backend, refine=refine, calibrate=calibrate, precision=precision)
    dataset = DRMDataset(dataset_dir, size=size)
    records = dataset.reader.records
    wanted = None if scenes is None else set(scenes)
    indices = [i for i, r in enumerate(records) if wanted is None or r.scene in wanted]

    last: dict[str, object] = {}

    def predict_network(it: Mapping[str, torch.Tensor]) -> torch.Tensor:
        if last.get("item") is not it:  # one network pass per item serves 'drm' and 'drm_network'
            last["item"] = it
            last["r"] = rel.predict(it["rgb"][None], it["depth_m"][None], it["delta_depth_m"][None], refine=False)
        return last["r"]

    def predict_uncalibrated(it: Mapping[str, torch.Tensor]) -> torch.Tensor:
        if last.get("refined_item") is not it:
            last["refined_item"] = it
            last["refined"] = rel.refine_native(predict_network(it), it["depth_m"][None], calibrate=False)
        return last["refined"]

    def predict(it: Mapping[str, torch.Tensor]) -> torch.Tensor:
        return rel.calibrate_native(predict_uncalibrated(it))

    extra: dict[str, Predictor] = {}
    if rel.refinement is not None or rel.calibration is not None:
        extra["drm_network"] = predict_network
    if rel.refinement is not None and rel.calibration is not None:
        extra["drm_uncalibrated"] = predict_uncalibrated
    report = evaluate_reliability((dataset[i] for i in indices), predict, tau=tau, extra_methods=extra or None)
    cal = rel.calibration
    cal_scenes = set(cal.fit.get("scenes") or []) if cal is not None else set()
    report["_meta"] = {
        "dataset": str(Path(dataset_dir).resolve()),
        "model": str(rel.info.path) if rel.info else None,
        "model_sha256": rel.info.sha256 if rel.info else None,
        "backend": rel.backend,
        "precision": rel.precision,
        "scenes": sorted({records[i].scene for i in indices}),
        "frames": len(indices),
        "tau": tau,
        "refinement": rel.refinement.to_dict() if rel.refinement is not None else None,
        "refinement_mode": refine,
        "calibration": None if cal is None else {
            "x": list(cal.x), "y": list(cal.y),
            "fit": {k: v for k, v in cal.fit.items() if k not in ("scenes", "diagram_before", "diagram_after")}},
        "calibration_mode": calibrate,
        "calibration_frames_in_sample": sum(f"{records[i].scene}/seed{records[i].seed}" in cal_scenes
                                            for i in indices),
    }
    return report


_TABLE_METHODS = ("drm", "drm_network", "validity", "depth_variance", "depth_residual")


def report_table(report: Mapping[str, Any]) -> list[str]:
    """The lines of the table ``glaresim drm eval`` prints of an ``evaluate_directory`` report: per glare level
    the frames, the unreliable share and AUPRC (valid / all pixels) and F1 of each method, DRM's ECE."""
    methods = tuple(m for m in _TABLE_METHODS if m in report.get("all", {}))
    lines = [f"{'level':<6} {'frames':>6} {'unrel%':>7}  " + "  ".join(
        f"{m + ' AUPRCv/AUPRCa/F1v':>34}" for m in methods) + f"  {'drm ECE':>8}"]
    for level, r in report.items():
        if level.startswith("_"):
            continue
        cells = "  ".join(
            f"{r[m]['auprc_valid']:>10.3f} {r[m]['auprc_all']:>11.3f} {r[m]['f1_valid']:>11.3f}" for m in methods)
        lines.append(f"{level:<6} {r['frames']:>6} {100 * r['unreliable_rate_valid']:>7.2f}  {cells}  "
                     f"{r['drm']['ece_valid']:>8.4f}")
    return lines


def add_reliability_diagram(report: MutableMapping[str, Any], path: str | Path) -> Path:
    """Write DRM's reliability diagram per glare level of an ``evaluate_directory`` report as a PNG at ``path``
    and record its resolved path in ``report['_meta']['reliability_png']`` (the model card links it)."""
    from glaresim.drm.calibrate import plot_reliability_diagram

    rows = {level: r["drm"]["reliability_diagram"] for level, r in report.items() if not level.startswith("_")}
    png = plot_reliability_diagram(rows, path, title="DRM R on held-out frames (valid pixels)")
    report["_meta"]["reliability_png"] = str(png.resolve())
    return png


def write_report(report: Mapping[str, Any], path: str | Path) -> Path:
    """Write an ``evaluate_directory`` report as indented JSON with sorted keys (its folder made); returns
    the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
    return path
