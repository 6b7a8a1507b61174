"""The DRM-Net model card (models/MODEL_CARD.md), written from a weight file and an evaluation report.

Every figure in the card comes from the files it is given: the architecture counts from the model,
the MAC count from ``torch.utils.flop_counter`` at the model's input size, data and validation figures
from the weight file's training metadata, held-out figures from an ``evaluate_directory`` report.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import torch

from glaresim.dataset.provenance import render_command, render_command_of
from glaresim.drm.calibrate import ReliabilityCalibration
from glaresim.drm.model import DRMNet, block_parameter_counts
from glaresim.drm.refine import NativeRefinement
from glaresim.drm.weights import load_model
from glaresim.errors import ConfigError, GlaresimError

__all__ = ["LATENCY_SCHEMA", "TABLE_I", "CardInputs", "check_latency_report", "data_label", "dataset_command",
           "measured_macs", "model_card", "read_card_inputs", "render_command", "write_model_card"]

LATENCY_SCHEMA = "glaresim.bench_drm/1"
"""``schema`` of the latency report that ``benchmarks/bench_drm.py --json`` writes."""

TABLE_I = {"Stem": 720, "Enc1-4": 22_864, "Dec0-3": 38_336, "Head": 16, "Total": 61_936, "GMAC": 0.344}
"""The paper's Table I: parameters per block, total, and cost at 320x240 (0.69 GFLOPs = 0.344 GMAC)."""


def measured_macs(model: DRMNet) -> float:
    """Multiply-accumulates of one pass at the model's input size (FlopCounterMode FLOPs / 2)."""
    from torch.utils.flop_counter import FlopCounterMode

    h, w = model.config.input_hw
    with FlopCounterMode(display=False) as counter, torch.no_grad():
        model.eval()(torch.zeros(1, 5, h, w))
    return counter.get_total_flops() / 2


def _fmt(v: Any, digits: int = 3) -> str:
    return "n/a" if v is None else (f"{v:.{digits}f}" if isinstance(v, float) else str(v))


def dataset_command(folder: str | Path) -> str | None:
    """The command that renders dataset ``folder`` (from its ``dataset.json``: specs, seeds, frames, stride,
    burst, size), with its config hash, and whether this glaresim's ``glaresim render`` gives that hash;
    None where the folder holds no readable ``dataset.json``."""
    from glaresim import jobs
    from glaresim.jobs.runner import job_config_hash

    job = render_command_of(folder)
    if job is None:
        return None
    try:
        config = jobs.with_render_flags(jobs.emulator_config(job.width, job.height, job.spp),
                                        solid_glass=job.solid_glass, rgb_direct=job.rgb_direct)
        same = job_config_hash(config, job.producer or jobs.DEFAULT_PRODUCER)
    except (GlaresimError, TypeError, ValueError):  # a size the emulator refuses: the hash alone identifies it
        same = None
    note = "" if same == job.config_hash else ", not what this glaresim's `glaresim render` makes of the command"
    return f"`{job.command}` (config hash {job.config_hash[:12]}{note})"


def data_label(entries: Any) -> str:
    """Data sets named by the commands that render them, never by a machine's folders: a recorded command
    (``glaresim render ...``) as it is, a folder by its ``dataset.json`` (``dataset_command``) where it is
    still there, else by its name alone."""
    items = [entries] if isinstance(entries, (str, Path)) else list(entries or [])
    out = []
    for entry in items:
        text = str(entry)
        if text.startswith("glaresim "):
            out.append(f"`{text}`")
        else:
            out.append(dataset_command(text) or f"`{Path(text).name}` (a folder; its render command unknown)")
    return "; ".join(out) if out else "n/a"


def _architecture(model: DRMNet) -> list[str]:
    counts = block_parameter_counts(model)
    n = model.config.norm
    lines = [
        "## Architecture (paper Table I)",
        "",
        "Stem conv3x3 5->16; Enc1-4: depthwise 3x3 stride 2 + pointwise 1x1, 16->32->64->96->128; Dec0-3: "
        "bilinear x2 upsampling, concatenation with the encoder skip, depthwise 3x3 + pointwise 1x1, "
        "(128+96)->96, (96+64)->64, (64+32)->32, (32+16)->16; head conv1x1 16->1 + sigmoid. Batch norm + "
        "ReLU after the stem and every pointwise conv; batch norm is folded into the convs for inference "
        "(ONNX), so the deployed network has one bias per such conv output.",
        "",
        "| block | Table I params | conv weights (ours) | deployed params (ours, BN folded) |",
        "|---|---|---|---|",
    ]
    for block in ("Stem", "Enc1-4", "Dec0-3", "Head"):
        lines.append(f"| {block} | {TABLE_I[block]:,} | {counts[block]['weights']:,} | "
                     f"{counts[block]['deployed']:,} |")
    tw = sum(c["weights"] for c in counts.values())
    td = sum(c["deployed"] for c in counts.values())
    macs = measured_macs(model)
    h, w = model.config.input_hw
    lines += [
        f"| Total | {TABLE_I['Total']:,} | {tw:,} | {td:,} ({100 * (td / TABLE_I['Total'] - 1):+.1f} %) |",
        "",
        f"Cost at {w}x{h}: {macs / 1e9:.4f} GMAC measured with torch.utils.flop_counter "
        f"(Table I: {TABLE_I['GMAC']} GMAC, {100 * (macs / 1e9 / TABLE_I['GMAC'] - 1):+.1f} %).",
        "",
        "Reading of Table I: the stem (5*16*9), Enc1-4 (16-32-64-96-128 without biases) and head (16) match "
        "exactly. No decoder layout we tried gives both Table I's 38,336 and its 0.344 GMAC; the plain "
        "U-Net decoder above gives 40,336 weights (2,000 more) and 0.3444 GMAC, i.e. the cost matches to "
        "0.1 %, so we take it as the paper's layout and the 38,336 as a slip. Batch-norm parameters are "
        "not counted in Table I's stem or head, so we compare conv weights block by block.",
        "",
        "## Input and output",
        "",
        f"Input (N, 5, {h}, {w}) from `glaresim.drm.prepare_input(rgb, depth_m, delta_depth_m)`; frames "
        "are resized to the network input (RGB bilinear with antialiasing, depth and |delta depth| by "
        "nearest sampling so no depth is invented across hole borders).",
        "",
        f"- RGB: (rgb - {n.rgb_mean}) / {n.rgb_std}, rgb in [0, 1]. A frame without RGB gets zeros (black).",
        f"- Depth: 0 where invalid (0, or outside [{n.depth_min_m}, {n.depth_max_m}] m), else "
        f"{n.valid_offset} + {1 - n.valid_offset:.1f} * depth / {n.depth_max_m} m. The validity cue lives in "
        f"this channel: a valid pixel reads at least {n.valid_offset}, an invalid one exactly 0 "
        "(Table I has exactly 5 input channels, so there is no separate mask channel).",
        (f"- |delta depth|: tanh(|D_t - D_(t-1)| / {n.delta_scale_m} m), 0 where either frame has no depth "
         "or for the first frame." if n.temporal else
         "- |delta depth|: not used by this model (InputNorm.temporal = False: trained on frames without "
         "predecessors, so the channel is always 0)."),
        "",
        "Output: R in [0, 1] at the network resolution, upsampled bilinearly to the native depth resolution; "
        "R = 0 where the native depth is invalid (the target of eqs. 2-3 there). Unreliable = R <= tau_R "
        "(0.3, Table II).",
    ]
    return lines


def _training(info: Mapping[str, Any]) -> list[str]:
    cfg = info.get("train_config", {})
    hist = info.get("history", [])
    lines = ["## Training", ""]
    for key, label in (("dataset", "data set"), ("frames", "frames"), ("train_frames", "training frames"),
                       ("val_frames", "validation frames"), ("train_scenes", "training scenes"),
                       ("val_scenes", "validation scenes (held out by scene)"), ("item_size", "item size"),
                       ("steps", "optimizer steps"), ("trained_on", "trained on")):
        if key in info:
            lines.append(f"- {label}: {data_label(info[key]) if key == 'dataset' else info[key]}")
    if cfg:
        loss = {"l1": "L1 (eq. 4)", "bce": "binary cross-entropy (not the paper's eq. 4)"}.get(
            cfg.get("loss", "l1"), str(cfg.get("loss")))
        lines.append(f"- loss: {loss} on the {cfg.get('target')} target; AdamW lr {cfg.get('lr')} "
                     f"(warm-up {cfg.get('warmup_steps')} steps, cosine decay), weight decay "
                     f"{cfg.get('weight_decay')}, batch {cfg.get('batch_size')}, epochs {cfg.get('epochs')}, "
                     f"seed {cfg.get('seed')}, device {cfg.get('device')}")
        lines.append(f"- augmentation: horizontal flip p={cfg.get('hflip_p')} (RGB, depth, targets together), "
                     f"RGB jitter brightness {cfg.get('brightness')}, contrast {cfg.get('contrast')}, gain "
                     f"{cfg.get('gain')}, gamma {cfg.get('gamma')}; depth values never altered")
    if hist:
        last = hist[-1]
        lines += ["", f"Validation at the last epoch ({last.get('epoch')}): loss {_fmt(last.get('val_loss'))}, "
                  f"AUPRC (unreliable, valid pixels) {_fmt(last.get('val_auprc'))}, F1 at tau "
                  f"{cfg.get('tau', 0.3)} {_fmt(last.get('val_f1'))}.", "",
                  "| glare level | frames | val AUPRC | val F1 |", "|---|---|---|---|"]
        for level, v in sorted((last.get("val_levels") or {}).items()):
            lines.append(f"| {level} | {v.get('frames')} | {_fmt(v.get('auprc'))} | {_fmt(v.get('f1'))} |")
    return lines


def _refinement(ref: NativeRefinement | None) -> list[str]:
    if ref is None:
        return []
    terms = " ".join(f"{w:+.3f} ln(r{k} / 0.02 + 1e-4)" for k, w in zip(ref.windows_px, ref.residual_weights,
                                                                          strict=True))
    fit = dict(ref.fit)
    names = ["logit(R_net)", *(f"ln r{k}" for k in ref.windows_px), "ln D"]
    tables = "" if not ref.table_bins else (
        f"plus, inside the sigmoid, one {ref.table_bins}x{ref.table_bins} lookup table per pair of "
        f"{', '.join(sorted({names[i] for pair in ref.table_pairs for i in pair}, key=names.index))} "
        f"({len(ref.table_pairs)} tables; bins even over each feature's 0.5-99.5 % range on the fit's pixels), "
        "fitted after the logistic with its logit held fixed; ")
    return [
        "## Native refinement", "",
        "`Reliability` applies, after the upsampling, the fitted fusion stored in this file (`glaresim.drm.refine`) "
        f"at every frame size, its windows scaled from the size it was fitted at, {fit.get('native_size')}, to the "
        "frame's width (`refine='scaled'`, the default; `'auto'` only at the fit size, `refine=True` with the fitted "
        "windows at any size, `refine=False` never): R = sigmoid("
        f"{ref.bias:+.3f} {ref.drm_weight:+.3f} logit(R_net) {terms} {ref.log_depth_weight:+.3f} ln max(D, 0.1 m)), "
        f"{tables}"
        "r_k = |ln D - mean ln D of the other valid pixels in a k x k window (at the fit size); R = 0 where depth is "
        f"invalid. Fitted on {fit.get('frames')} frames ({fit.get('pixels')} valid pixels, native size "
        f"{fit.get('native_size')}, {fit.get('target')} target) of {data_label(fit.get('datasets'))}.", "",
    ]


def _diagram_table(rows: Sequence[Mapping[str, Any]], label: str) -> list[str]:
    """Markdown rows of a reliability diagram (non-empty bins)."""
    lines = [f"| R bin | pixels | mean R ({label}) | observed share reliable |", "|---|---|---|---|"]
    for row in rows:
        if row.get("count") and row.get("mean_predicted") is not None:
            lines.append(f"| {row['lo']:.2f}-{row['hi']:.2f} | {int(row['count'])} | {row['mean_predicted']:.3f} "
                         f"| {row['observed_frequency']:.3f} |")
    return lines


def _calibration(cal: ReliabilityCalibration | None) -> list[str]:
    if cal is None:
        return []
    fit = dict(cal.fit)
    knots = ", ".join(f"({x:.3f}, {y:.3f})" for x, y in zip(cal.x, cal.y, strict=True))
    lines = [
        "## Reliability calibration", "",
        "`Reliability` maps the final R (after the refinement) through the monotone, piecewise-linear map stored "
        "in this file (`glaresim.drm.calibrate`, isotonic regression), so that R reads as the probability that "
        "the pixel is reliable (eq. 2) that RGF's update assumes (`calibrate='auto'`, the default, at every "
        "frame size; `calibrate=False` never); R = 0 where depth is invalid stays 0. "
        f"Fitted on {fit.get('frames')} frames ({fit.get('pixels')} valid pixels, {fit.get('target')} target) of "
        f"{data_label(fit.get('datasets'))}, skipping {fit.get('skipped_train_frames')} frames of training scenes; "
        "ECE on "
        f"those pixels (in-sample) {_fmt(fit.get('ece_before'), 4)} before, {_fmt(fit.get('ece_after'), 4)} after.",
        "", f"Knots (R, P(reliable)): {knots}.",
    ]
    for width, own in cal.by_width.items():
        f = dict(own.fit)
        lines += ["", f"Frames {width} px wide use a map of their own (`glaresim drm calibrate --per-width`), "
                  f"fitted on {f.get('frames')} frames ({f.get('pixels')} valid pixels, {f.get('target')} target) "
                  f"of {data_label(f.get('datasets'))} at {f.get('native_sizes')}; ECE there (in-sample) "
                  f"{_fmt(f.get('ece_before'), 4)} before, {_fmt(f.get('ece_after'), 4)} after; {len(own.x)} knots."]
    return [*lines, ""]


def _evaluation_calibration(levels: Sequence[tuple[str, Mapping[str, Any]]], meta: Mapping[str, Any],
                            card_dir: Path | None) -> list[str]:
    """ECE per level and the reliability diagram (reports written before these existed have neither)."""
    if not any("ece_valid" in r.get("drm", {}) for _, r in levels):
        return []
    cols = [(m, label) for m, label in (("drm_uncalibrated", "before calibration"), ("drm_network", "network alone"))
            if any(m in r for _, r in levels)]
    lines = ["", "Calibration: expected calibration error (ECE) of R against the binary eq. 2 target among valid "
             "pixels, over 15 equal-width bins of R (0 = R is exactly the share of reliable pixels).", "",
             "| level | DRM ECE |" + "".join(f" {label} ECE |" for _, label in cols),
             "|---|---|" + "---|" * len(cols)]
    for level, r in levels:
        lines.append(f"| {level} | {_fmt(r['drm'].get('ece_valid'), 4)} |"
                     + "".join(f" {_fmt(r.get(m, {}).get('ece_valid'), 4)} |" for m, _ in cols))
    in_sample = meta.get("calibration_frames_in_sample") or 0
    if in_sample:
        lines += ["", f"Note: {in_sample} of the evaluated frames come from scenes the calibration was fitted on, "
                  "so these ECE figures are partly in-sample."]
    png = meta.get("reliability_png")
    link = None
    if png and card_dir is not None and (card_dir / Path(png).name).is_file():
        link = Path(png).name  # beside the card (models/): the report's path is the machine's that wrote it
    elif png and Path(png).is_file():
        link = os.path.relpath(png, card_dir) if card_dir is not None else str(png)
    if link is not None:
        lines += ["", f"![Reliability diagram of DRM's R per glare level]({Path(link).as_posix()})"]
    rows = dict(levels).get("all", {}).get("drm", {}).get("reliability_diagram")
    if rows:
        lines += ["", "Reliability diagram, all levels:", "", *_diagram_table(rows, "DRM")]
    return lines


def _evaluation(report: Mapping[str, Any], card_dir: Path | None = None) -> list[str]:
    meta = report.get("_meta", {})
    levels = [(lv, r) for lv, r in report.items() if not lv.startswith("_")]
    network = any("drm_network" in r for _, r in levels)  # R was refined: the network alone is scored too
    ref = meta.get("refinement")
    lines = [
        "## Held-out evaluation",
        "",
        f"Scenes: {meta.get('scenes')}; frames: {meta.get('frames')}; backend: {meta.get('backend')}; "
        f"tau: {meta.get('tau')}. AUPRC for detecting UNRELIABLE pixels (binary target 0), among pixels "
        "with depth (valid) and among all pixels; F1 of R <= tau. Baselines: validity only, local 5x5 "
        "relative depth variance, and the residual of a pixel's log depth against its 11x11 neighbours at "
        "the native resolution (DRM-Net sees a 320x240 copy).",
    ]
    if network and ref:
        lines += ["", f"DRM = the network's upsampled R refined at the native resolution with log-depth residuals "
                  f"(windows {ref.get('windows_px')} px; `glaresim.drm.refine`, fitted on "
                  f"{ref.get('fit', {}).get('frames')} frames, {ref.get('fit', {}).get('target')} target"
                  f"{', with pair tables' if ref.get('table_bins') else ''}); "
                  "'network alone' = the same weights without it."]
    if network and meta.get("calibration"):
        lines += ["", "DRM's R is then calibrated (see Reliability calibration); 'network alone' is neither refined "
                  "nor calibrated."]
    net_hdr = " network alone AUPRC valid / F1 valid |" if network else ""
    lines += [
        "",
        "| level | frames | unreliable % (valid) | DRM AUPRC valid / all | DRM F1 valid |" + net_hdr
        + " validity AUPRC valid / all | variance AUPRC valid / all | residual AUPRC valid / all |",
        "|---|---|---|---|---|" + ("---|" if network else "") + "---|---|---|",
    ]
    for level, r in levels:
        d, v, s = r["drm"], r["validity"], r["depth_variance"]
        res = r.get("depth_residual", {})  # reports written before this baseline existed lack it
        n = r.get("drm_network", {})
        net = f" {_fmt(n.get('auprc_valid'))} / {_fmt(n.get('f1_valid'))} |" if network else ""
        lines.append(
            f"| {level} | {r['frames']} | {100 * r['unreliable_rate_valid']:.2f} | {_fmt(d['auprc_valid'])} / "
            f"{_fmt(d['auprc_all'])} | {_fmt(d['f1_valid'])} |{net} {_fmt(v['auprc_valid'])} / "
            f"{_fmt(v['auprc_all'])} | {_fmt(s['auprc_valid'])} / {_fmt(s['auprc_all'])} "
            f"| {_fmt(res.get('auprc_valid'))} / {_fmt(res.get('auprc_all'))} |")
    banded = [(lv, r) for lv, r in levels if lv != "all" and r.get("by_depth")]
    if banded:
        lines += ["", "Within bands of measured depth (valid pixels): the unreliable share grows with range, so "
                  "the all-range AUPRC partly rewards knowing the depth; within a band, an AUPRC near the band's "
                  "unreliable share means the method finds nothing beyond range.", "",
                  "| level | depth band | pixels | unreliable % | DRM AUPRC |" + (" network alone |" if network else "")
                  + " variance AUPRC | residual AUPRC |",
                  "|---|---|---|---|---|" + ("---|" if network else "") + "---|---|"]
        for level, r in banded:
            for band, b in r["by_depth"].items():
                var = b.get("depth_variance", {}).get("auprc_valid", float("nan"))
                res = b.get("depth_residual", {}).get("auprc_valid", float("nan"))
                net = (f" {_fmt(b.get('drm_network', {}).get('auprc_valid', float('nan')))} |"
                       if network else "")
                lines.append(f"| {level} | {band} | {b['valid_pixels']} | {100 * b['unreliable_rate_valid']:.1f} | "
                             f"{_fmt(b['drm']['auprc_valid'])} |{net} {_fmt(var)} | {_fmt(res)} |")
    return lines + _evaluation_calibration(levels, meta, card_dir)


def check_latency_report(report: Any, source: str = "latency report") -> Mapping[str, Any]:
    """``report`` if it is a ``bench_drm.py --json`` report (``LATENCY_SCHEMA``), else ConfigError (a
    ValueError) naming ``source`` and what is wrong."""
    if not isinstance(report, Mapping) or report.get("schema") != LATENCY_SCHEMA:
        got = report.get("schema") if isinstance(report, Mapping) else type(report).__name__
        msg = f"{source} is not a benchmarks/bench_drm.py --json report (schema {got!r}, expected {LATENCY_SCHEMA!r})"
        raise ConfigError(msg)  # names the source: read_card_inputs adds the path
    for section in report.get("sections", ()):
        for row in section.get("rows", ()):
            if not {"name", "median_ms", "p90_ms", "ratio"} <= set(row):
                msg = f"{source}: a row of section {section.get('title')!r} lacks name/median_ms/p90_ms/ratio"
                raise ConfigError(msg)
    return report


def _latency(report: Mapping[str, Any]) -> list[str]:
    """Latency per backend from a ``bench_drm.py --json`` report: the machine, then the rows it marks for
    the card (``card``: true), per section, with their ratios to the section's baseline (its first row, or
    what its ``ratio_to`` names)."""
    m = report.get("machine", {})
    lines = ["## Latency per backend", "",
             f"`{report.get('command', 'benchmarks/bench_drm.py')}`, run {m.get('date', '?')} on {m.get('cpu', '?')} "
             f"({m.get('cpus', '?')} CPUs, load average {m.get('load_average', '?')} before the run), "
             f"torch {m.get('torch', '?')}, onnxruntime {m.get('onnxruntime', '?')}; weights {m.get('weights', '?')}. "
             "Median and 90th percentile over the repeats; the ratio is to the baseline its column names, "
             "measured in the same run (machines are noisy: compare ratios, not milliseconds across runs). "
             "The full sweep (graph optimisation levels, opsets, spinning) is in the report.", ""]
    for section in report.get("sections", ()):
        rows = [r for r in section.get("rows", ()) if r.get("card", True)]
        if not rows:
            continue
        ratio_to = section.get("ratio_to", rows[0]["name"])
        lines += [f"{section.get('title', '')}:", "", f"| variant | median ms | p90 ms | vs {ratio_to} |",
                  "|---|---|---|---|"]
        lines += [f"| {r['name']} | {r['median_ms']:.2f} | {r['p90_ms']:.2f} | {r['ratio']:.2f}x |" for r in rows]
        lines.append("")
    for target in report.get("targets", ()):
        lines.append(f"- {target}")
    return lines


def model_card(model_path: str | Path | None, eval_report: Mapping[str, Any] | None = None,
               notes: str | None = None, *, card_dir: str | Path | None = None,
               latency: Mapping[str, Any] | None = None) -> str:
    """Markdown model card of a weight file (None: architecture only, no weights shipped); ``notes``
    (Markdown: how the data was rendered, status against targets) is appended as written; ``card_dir``: the
    folder the card goes to (the reliability diagram PNG of the report is linked relative to it); ``latency``:
    a ``bench_drm.py --json`` report (``check_latency_report``), shown per backend."""
    import glaresim

    latency_lines = [] if latency is None else ["", *_latency(check_latency_report(latency))]
    lines = ["# DRM-Net model card", ""]
    if model_path is None:
        model = DRMNet()
        lines += ["No trained weights are shipped yet (models/drm.safetensors is absent); "
                  "`glaresim train DATASET --out models/drm.safetensors` makes them, and "
                  "`glaresim drm card --model models/drm.safetensors --eval REPORT.json` rewrites this card.",
                  "", f"glaresim {glaresim.__version__}; card written {_dt.date.today().isoformat()}.", ""]
        return "\n".join(lines + _architecture(model) + latency_lines) + "\n"
    model, winfo = load_model(model_path)
    size = Path(winfo.path).stat().st_size
    lines += [
        f"- file: `{Path(winfo.path).name}` ({size:,} bytes), sha256 `{winfo.sha256}`",
        f"- written by glaresim {winfo.glaresim_version}; card written {_dt.date.today().isoformat()} "
        f"with glaresim {glaresim.__version__}",
        "- format: safetensors (no pickle), config and a tensor checksum in the header; "
        "`glaresim drm export --out drm.onnx` gives the ONNX graph",
        "",
    ]
    lines += [*_architecture(model), "", *_refinement(winfo.refinement), *_calibration(winfo.calibration),
              *_training(winfo.info)]
    if eval_report is not None:
        lines += ["", *_evaluation(eval_report, None if card_dir is None else Path(card_dir))]
    lines += latency_lines
    lines += ["", "## Limitations", "",
              "Trained on emulated D435 frames (glaresim's renderer and matcher); real-sensor quality is "
              "not measured here. Isolated holes are handled by the native validity mask, not the network."]
    if notes:
        lines += ["", notes.strip()]
    return "\n".join(lines) + "\n"


class CardInputs(NamedTuple):
    """The files a model card is made from besides the weights, read (None where not given)."""

    eval_report: Mapping[str, Any] | None
    notes: str | None
    latency: Mapping[str, Any] | None


def read_card_inputs(eval_path: str | Path | None = None, notes_path: str | Path | None = None,
                     latency_path: str | Path | None = None) -> CardInputs:
    """Read the inputs of ``model_card``: the JSON report of ``glaresim drm eval --out``, a Markdown notes file
    and the latency report of ``benchmarks/bench_drm.py --json`` (checked with ``check_latency_report``).

    Raises:
        ConfigError: with ``path`` = the file that cannot be read, is not JSON, or is no latency report.
    """
    def read(path: str | Path | None, parse: Callable[[str], Any]) -> Any:
        if path is None:
            return None
        path = Path(path)
        try:
            return parse(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            msg = f"cannot read {path.name} ({err})"
            raise ConfigError(msg, path=path) from err

    inputs = CardInputs(read(eval_path, json.loads), read(notes_path, str), read(latency_path, json.loads))
    if inputs.latency is not None:
        try:
            check_latency_report(inputs.latency, Path(latency_path).name)
        except ValueError as err:
            raise ConfigError(str(err), path=latency_path) from err
    return inputs


def write_model_card(out_path: str | Path, model_path: str | Path | None,
                     eval_report: Mapping[str, Any] | None = None, notes: str | None = None,
                     latency: Mapping[str, Any] | None = None) -> Path:
    """Write ``model_card(...)`` to ``out_path``; returns the path."""
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(model_card(model_path, eval_report, notes, card_dir=out_path.parent, latency=latency))
    return out_path
