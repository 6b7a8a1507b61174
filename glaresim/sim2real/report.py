"""The sim-to-real report's pages: the definitions it ships, its figures (PNGs) and ``index.html``."""

from __future__ import annotations

import html
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from glaresim.errors import ConfigError
from glaresim.sim2real.inputs import safe_name
from glaresim.sim2real.sensor import range_label

__all__ = ["DEFINITIONS", "glass_figure", "report_html", "write_figures"]

DEFINITIONS = {
    "hole_rate": "invalid or out-of-range pixels / pixels (glaresim.metrics.hole_rate, range 0.17-10 m)",
    "spike_rate": "valid pixels with |D - D*| > max(0.02 D*, 0.03 m) / valid pixels with a reference D* > 0",
    "rmse_m": "RMSE of D - D* over valid pixels with a reference, metres",
    "median_abs_rel_error": "median of |D - D*| / D* over valid pixels with a reference (1.2 % bins)",
    "reference": "D*: the recording's own (ClearGrasp: opaque stand-ins) or the temporal multi-frame median",
    "surfaces": "transparent = ClearGrasp object_mask / emulator glass; mirror = emulator mirror class; "
                "other = the rest; all = every pixel",
    "by_range": "figures of the pixels whose reference D* lies in [lo, hi) metres",
    "auprc": "average precision of detecting UNRELIABLE pixels (positive = 1 - R*_binary, paper eq. 2; "
             "score 1 - R) over pixels with depth and a reference D* > 0",
    "auprc_all": "the same over every pixel with a reference (holes are positives)",
    "f1": "F1 of 'unreliable' predicted as R <= tau over pixels with depth and a reference; f1_all: all "
          "pixels with a reference",
    "unreliable_rate": "share of positives: the AUPRC of an uninformative score",
    "reliability_by_surface": "the same reliability figures inside each surface type (e.g. transparent: "
                              "does a method find the corrupted glass pixels?)",
    "methods": "drm = DRM-Net; validity = 1 where depth is valid; local_variance = "
               "glaresim.drm.local_depth_variance_reliability (5x5 relative std)",
    "colour": "the colour stream as DRM-Net sees it (glaresim.metrics.colour_stats, issue 41): immerkaer_sigma = "
              "Immerkaer's noise sigma of the green channel and mean_level = the mean 8-bit level, both at 320x240 "
              "after cv2.INTER_AREA, mean over the colour frames; only pixels holding colour count (real: not "
              "exactly black; emulator: inside the colour camera's field); 'emulator' = the emulator scenes' figures",
    "costmap": "every method on the recording; FOR / FSR (paper eqs. 5-6) against the map the same "
               "costmap code builds from the reference depth D* (method naive): O_gt = its inflated "
               "occupied cells, F_gt = its other known cells; 'pose' says where the camera pose came from",
    "glass": "the glass head (issue 42) on frames with a transparent mask (ClearGrasp object_mask / emulator "
             "glass): auprc = average precision of P(glass) against the mask over every pixel; base_rate = the "
             "mask's share of pixels (the AUPRC of an uninformative score); surface_mae_m = mean |surface depth - "
             "D*| inside the mask (D*: ClearGrasp's opaque stand-ins); raw_mae_m = the camera's own depth there, "
             "where it has any, against the same D*; surface_mae_at_raw_m = the head's MAE on those same pixels (the "
             "camera has no depth at the harder ones); pixels = mask pixels",
}


# -- figures and HTML -------------------------------------------------------------------------------------
_STAT_KEYS = ("hole_rate", "spike_rate", "median_abs_rel_error")


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_figures(report: Mapping[str, Any], out: Path) -> dict[str, list[str]]:
    """PNG plots of the report's numbers (every plotted number is in report.json); returns file names."""
    plt = _plt()
    figures: dict[str, list[str]] = {}
    synthetic = report["synthetic"]
    for name, rec in report["recordings"].items():
        files: list[str] = []
        stem = safe_name(name)
        # surfaces: real vs synthetic, per statistic
        fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
        sources = {"real": rec["sensor"]["by_surface"], **{sc: syn["by_surface"] for sc, syn in synthetic.items()}}
        surfaces = list(rec["sensor"]["by_surface"])
        width = 0.8 / max(len(sources), 1)
        for ax, key in zip(axes, _STAT_KEYS, strict=True):
            for k, (label, by) in enumerate(sources.items()):
                vals = [by[s][key] if s in by else np.nan for s in surfaces]
                ax.bar(np.arange(len(surfaces)) + k * width, vals, width, label=label)
            ax.set_xticks(np.arange(len(surfaces)) + 0.4 - width / 2, surfaces)
            ax.set_title(key)
        axes[0].legend(fontsize=7)
        fig.suptitle(f"{name}: real vs emulator by surface type")
        fig.tight_layout()
        files.append(f"{stem}-surfaces.png")
        fig.savefig(out / files[-1], dpi=80)
        plt.close(fig)
        # error vs range
        fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
        for ax, key in zip(axes, _STAT_KEYS, strict=True):
            for label, src, style in [("real", rec["sensor"], "-o"),
                                      *[(sc, syn, "--x") for sc, syn in synthetic.items()]]:
                for surface, rows in src["by_range"].items():
                    if surface not in surfaces:
                        continue
                    ax.plot(np.arange(len(rows)), [r[key] for r in rows], style, label=f"{label}:{surface}", ms=3)
            bins = rec["sensor"]["by_range"]["all"]
            ax.set_xticks(np.arange(len(bins)), [range_label(*r["range_m"]) for r in bins], fontsize=7)
            ax.set_xlabel("reference depth D* bin (m)")
            ax.set_title(key)
        axes[0].legend(fontsize=6)
        fig.suptitle(f"{name}: figures vs range")
        fig.tight_layout()
        files.append(f"{stem}-range.png")
        fig.savefig(out / files[-1], dpi=80)
        plt.close(fig)
        files.append(f"{stem}-reliability.png")
        _reliability_plot(plt, rec, f"{name}: detecting unreliable pixels", out / files[-1])
        if "glass" in rec:
            files.append(rec["glass"]["figure"])
        if any("figure" in s for s in rec["costmap"]["sequences"]):
            files += [s["figure"] for s in rec["costmap"]["sequences"] if "figure" in s]
        figures[name] = files
    _reliability_plot(plt, report["overall"], "all recordings: detecting unreliable pixels",
                      out / "overall-reliability.png")
    figures["overall"] = ["overall-reliability.png"]
    return figures


def glass_figure(rows: Sequence[tuple[Any, np.ndarray, np.ndarray, np.ndarray]], title: str, path: Path) -> Path:
    """The glass head's figure: per frame a row of its transparent mask, P(glass) (0-1) and the surface depth
    (metres, 0 = no estimate, one colour scale over the rows); ``rows``: (frame id, mask, p_glass, surface)."""
    plt = _plt()
    rows = list(rows)
    if not rows:
        msg = "glass_figure needs at least one frame"
        raise ConfigError(msg, path=path, key="glass")
    surfaces = [r[3][r[3] > 0] for r in rows]
    top = max((float(np.percentile(v, 99)) for v in surfaces if v.size), default=1.0)
    h, w = rows[0][1].shape
    fig, axes = plt.subplots(len(rows), 3, figsize=(10, 0.5 + 3.2 * len(rows) * h / w * 1.1), squeeze=False)
    for ax_row, (frame_id, mask, p, surface) in zip(axes, rows, strict=True):
        for ax, img, label, vmax, cmap in ((ax_row[0], mask.astype(np.float32), "transparent mask", 1.0, "gray"),
                                           (ax_row[1], p, "P(glass)", 1.0, "magma"),
                                           (ax_row[2], surface, "surface depth (m)", top, "viridis")):
            im = ax.imshow(img, vmin=0.0, vmax=vmax, cmap=cmap, interpolation="nearest")
            ax.set_title(f"{frame_id}: {label}", fontsize=8)
            ax.set_axis_off()
            fig.colorbar(im, ax=ax, fraction=0.035)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def _glass_table(block: Mapping[str, Any]) -> str:
    keys = ("auprc", "base_rate", "surface_mae_m", "raw_mae_m", "surface_mae_at_raw_m", "pixels", "surface_pixels",
            "raw_pixels", "frames")
    return _table(list(keys), [[block[k] for k in keys]])


def _reliability_plot(plt: Any, block: Mapping[str, Any], title: str, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(6, 3.2))
    methods = list(block["auprc"])
    x = np.arange(len(methods))
    ax.bar(x - 0.2, [block["auprc"][m] for m in methods], 0.4, label="AUPRC (pixels with depth)")
    ax.bar(x + 0.2, [block["auprc_all"][m] for m in methods], 0.4, label="AUPRC (all pixels)")
    ax.axhline(block["unreliable_rate"], color="k", ls="--", lw=1, label="base rate (with depth)")
    ax.set_xticks(x, methods)
    ax.set_ylim(0, 1)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "nan" if v != v else f"{v:.4f}"
    return html.escape(str(v))


def _table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{_fmt(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _colour_table(block: Mapping[str, Any]) -> str:
    """The real frames' colour statistics beside the emulator scenes' (report key ``colour``)."""
    rows = [("real", block), *((f"emulator {sc}", c) for sc, c in block.get("emulator", {}).items())]
    return _table(["source", "frames", "immerkaer_sigma", "mean_level", "mean R, G, B"], [
        (label, c["frames"], c["immerkaer_sigma"], c["mean_level"], ", ".join(f"{v:.1f}" for v in c["mean_rgb"]))
        for label, c in rows])


def report_html(report: Mapping[str, Any]) -> str:
    """A self-contained page (inline CSS, relative image paths, no scripts)."""
    parts = ["<!DOCTYPE html><html><head><meta charset='utf-8'><title>glaresim sim-to-real report</title>",
             "<style>body{font-family:sans-serif;margin:2em;max-width:1300px}table{border-collapse:collapse;"
             "margin:.5em 0}td,th{border:1px solid #aaa;padding:2px 6px;font-size:13px;text-align:right}"
             "img{max-width:100%;display:block;margin:.5em 0}</style></head><body>",
             "<h1>glaresim sim-to-real report</h1>"]
    model = report.get("model")
    parts.append(f"<p>DRM model: {_fmt(model.get('path') if model else 'none (heuristics only)')}"
                 f"{' sha256 ' + _fmt(model.get('sha256', '')) if model else ''}</p>")
    parts.append("<h2>Definitions</h2><ul>" + "".join(
        f"<li><b>{html.escape(k)}</b>: {html.escape(v)}</li>" for k, v in report["definitions"].items()) + "</ul>")
    parts.append("<h2>Emulator scenes</h2>")
    parts.append(_table(["scene", "surface", "pixels", *_STAT_KEYS, "rmse_m"], [
        (sc, surf, int(f["pixels"]), *(f[k] for k in _STAT_KEYS), f["rmse_m"])
        for sc, syn in report["synthetic"].items() for surf, f in syn["by_surface"].items()]))
    rel_header = ["method", "auprc", "auprc_all", "f1", "f1_all"]
    for name, rec in report["recordings"].items():
        parts.append(f"<h2>{html.escape(name)}</h2><p>{_fmt(rec['format'])}, {rec['frames']} frames "
                     f"{rec['shape'][1]}x{rec['shape'][0]}, reference: {_fmt(', '.join(rec['reference']))}</p>")
        parts.append("<h3>Sensor</h3>")
        parts.append(_table(["surface", "pixels", *_STAT_KEYS, "rmse_m", "reference_coverage"], [
            (s, int(f["pixels"]), *(f[k] for k in _STAT_KEYS), f["rmse_m"], f["reference_coverage"])
            for s, f in rec["sensor"]["by_surface"].items()]))
        if "colour" in rec:
            c = rec["colour"]
            parts.append(f"<h3>Colour</h3><p>noise (Immerkaer sigma at 320x240) {_fmt(c['immerkaer_sigma'])}, mean "
                         f"level {_fmt(c['mean_level'])} over {c['frames']} colour frames, the emulator's below</p>")
            parts.append(_colour_table(c))
        parts.append("<h3>Reliability (positive class: unreliable)</h3>")
        parts.append(f"<p>base rate: {_fmt(rec['unreliable_rate'])} (pixels with depth), "
                     f"{_fmt(rec['unreliable_rate_all'])} (all pixels with a reference)</p>")
        parts.append(_table(rel_header, [(m, rec["auprc"][m], rec["auprc_all"][m], rec["f1"][m], rec["f1_all"][m])
                                         for m in rec["auprc"]]))
        for surface, block in rec["reliability_by_surface"].items():
            parts.append(f"<p>inside '{html.escape(surface)}': base rate {_fmt(block['unreliable_rate'])} "
                         f"(with depth), {_fmt(block['unreliable_rate_all'])} (all)</p>")
            parts.append(_table(rel_header, [(m, block["auprc"][m], block["auprc_all"][m], block["f1"][m],
                                              block["f1_all"][m]) for m in block["auprc"]]))
        if "glass" in rec:
            parts.append("<h3>Glass head</h3>")
            parts.append(_glass_table(rec["glass"]))
        parts.append("<h3>Costmaps</h3>")
        for seq in rec["costmap"]["sequences"]:
            ids = ", ".join(seq["frame_ids"])
            if "skipped" in seq:
                parts.append(f"<p>frames {_fmt(ids)}: skipped: {_fmt(seq['skipped'])}</p>")
                continue
            parts.append(f"<p>frames {_fmt(ids)}: pose {_fmt(seq['pose'])}"
                         f" (camera height {_fmt(seq.get('camera_height_m'))} m, pitch "
                         f"{_fmt(seq.get('pitch_down_deg'))} deg), {seq['frames_used']} frames fused</p>")
            parts.append(_table(["method", "FOR", "FSR", "occupied", "free", "unknown"], [
                (m, r["for"], r["fsr"], r["occupied_cells"], r["free_cells"], r["unknown_cells"])
                for m, r in seq["methods"].items()]))
        for png in report["figures"].get(name, []):
            parts.append(f"<img src='{html.escape(png)}' alt='{html.escape(png)}'>")
    o = report["overall"]
    parts.append("<h2>All recordings pooled</h2>")
    parts.append(f"<p>base rate: {_fmt(o['unreliable_rate'])} (pixels with depth), "
                 f"{_fmt(o['unreliable_rate_all'])} (all)</p>")
    parts.append(_table(rel_header, [(m, o["auprc"][m], o["auprc_all"][m], o["f1"][m], o["f1_all"][m])
                                     for m in o["auprc"]]))
    if "glass" in o:
        parts.append("<h3>Glass head, all recordings</h3>")
        parts.append(_glass_table(o["glass"]))
    if "colour" in o:
        parts.append("<h3>Colour, all recordings</h3>")
        parts.append(_colour_table(o["colour"]))
    for png in report["figures"].get("overall", []):
        parts.append(f"<img src='{html.escape(png)}' alt='{html.escape(png)}'>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
