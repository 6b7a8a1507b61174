"""``glaresim dataset stats``: per-glare-level figures of a dataset and error-vs-range histograms.

Figures (pixel-pooled over every frame of a level; HR, SR and RMSE by glaresim.metrics per frame, pooled
through their denominators; the reliable share and histograms from the stored labels):
- hole rate HR = hole pixels (invalid or out of range) / all pixels;
- spike rate SR = spike pixels / valid pixels with a reference depth;
- RMSE over valid pixels with a reference depth, metres;
- reliable share = pixels with reliability_binary = 1 (paper eq. 2) / all pixels.

Frames that carry the temporally filtered reference (``extras['depth_ref_temporal_m']``, a job with
``reference_renders`` > 0) also give ``hole_rate_temporal``, ``spike_rate_temporal``, ``rmse_m_temporal``
(the same definitions with that reference in place of D*, pooled over those frames only; HR does not
depend on the reference), ``reference_coverage_temporal`` (share of their pixels with a reference) and
``frames_temporal``; levels without such frames have none of these keys.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from glaresim import metrics
from glaresim.dataset.format import atomic_write_bytes, canonical_json
from glaresim.dataset.reader import DatasetReader
from glaresim.errors import DatasetError
from glaresim.labels import TEMPORAL_REFERENCE_KEY

__all__ = ["ERROR_BINS_M", "RANGE_BINS_M", "DatasetStats", "LevelStats", "dataset_stats", "write_stats"]

RANGE_BINS_M = np.linspace(0.0, 10.0, 41)
"""Reference-depth bin edges for the histograms, metres (0.25 m bins over the 0.17-10 m range)."""
ERROR_BINS_M = np.concatenate([[0.0], np.logspace(-4, 1, 51)])
"""|D - D*| bin edges, metres: [0, 1e-4) then log-spaced up to 10 m (larger errors go in the last bin)."""


@dataclass
class LevelStats:
    """Accumulated figures of one glare level."""

    frames: int = 0
    """Frames of this level."""
    pixels: int = 0
    """All pixels."""
    holes: int = 0
    """Hole pixels."""
    valid: int = 0
    """Valid (non-hole) pixels."""
    spikes: int = 0
    """Spike pixels (valid, with a reference, |D - D*| > delta_s)."""
    reliable: int = 0
    """Pixels with reliability_binary = 1."""
    error_count: int = 0
    """Valid pixels with a reference depth (RMSE denominator)."""
    sq_error_sum_m2: float = 0.0
    """Sum of (D - D*)^2 over those pixels, m^2."""
    hist_error_vs_range: np.ndarray = field(
        default_factory=lambda: np.zeros((len(RANGE_BINS_M) - 1, len(ERROR_BINS_M) - 1), dtype=np.int64))
    """(range bins, error bins) counts of valid pixels with a reference."""
    hist_holes_vs_range: np.ndarray = field(default_factory=lambda: np.zeros(len(RANGE_BINS_M) - 1, np.int64))
    """Hole pixels per reference-range bin."""
    hist_pixels_vs_range: np.ndarray = field(default_factory=lambda: np.zeros(len(RANGE_BINS_M) - 1, np.int64))
    """All pixels with a reference per range bin."""
    frames_temporal: int = 0
    """Frames carrying the temporal reference (the ``*_temporal`` figures pool these only)."""
    pixels_temporal: int = 0
    """All pixels of those frames."""
    holes_temporal: int = 0
    """Hole pixels of those frames."""
    reference_pixels_temporal: int = 0
    """Pixels of those frames with a temporal reference > 0."""
    spikes_temporal: int = 0
    """Valid pixels with a temporal reference and |D - D_ref| > delta_s(D_ref)."""
    error_count_temporal: int = 0
    """Valid pixels with a temporal reference (SR and RMSE denominator)."""
    sq_error_sum_temporal_m2: float = 0.0
    """Sum of (D - D_ref)^2 over those pixels, m^2."""

    @property
    def hole_rate(self) -> float:
        """HR, fraction."""
        return self.holes / self.pixels if self.pixels else math.nan

    @property
    def spike_rate(self) -> float:
        """SR, fraction of valid pixels with a reference."""
        return self.spikes / self.error_count if self.error_count else math.nan

    @property
    def rmse_m(self) -> float:
        """RMSE over valid pixels with a reference, metres."""
        return math.sqrt(self.sq_error_sum_m2 / self.error_count) if self.error_count else math.nan

    @property
    def reliable_share(self) -> float:
        """Share of reliable pixels (binary target 1)."""
        return self.reliable / self.pixels if self.pixels else math.nan

    @property
    def hole_rate_temporal(self) -> float:
        """HR of the frames carrying the temporal reference, fraction."""
        return self.holes_temporal / self.pixels_temporal if self.pixels_temporal else math.nan

    @property
    def spike_rate_temporal(self) -> float:
        """SR against the temporal reference, fraction of valid pixels with one."""
        return self.spikes_temporal / self.error_count_temporal if self.error_count_temporal else math.nan

    @property
    def rmse_m_temporal(self) -> float:
        """RMSE against the temporal reference over valid pixels with one, metres."""
        if not self.error_count_temporal:
            return math.nan
        return math.sqrt(self.sq_error_sum_temporal_m2 / self.error_count_temporal)

    @property
    def reference_coverage_temporal(self) -> float:
        """Share of the pixels (of frames carrying it) with a temporal reference."""
        return self.reference_pixels_temporal / self.pixels_temporal if self.pixels_temporal else math.nan

    def temporal_figures(self) -> dict[str, float | int]:
        """The ``*_temporal`` keys of ``stats.json``; {} when no frame of the level carries the reference."""
        if not self.frames_temporal:
            return {}
        return {"frames_temporal": self.frames_temporal, "hole_rate_temporal": self.hole_rate_temporal,
                "spike_rate_temporal": self.spike_rate_temporal, "rmse_m_temporal": self.rmse_m_temporal,
                "reference_coverage_temporal": self.reference_coverage_temporal}


@dataclass
class DatasetStats:
    """Figures per glare level ('none' for frames without one)."""

    levels: dict[str, LevelStats]
    """Level name -> accumulated figures."""

    def table(self) -> list[str]:
        """A fixed-width text table, one line per level; columns against the temporal reference (``_t``) are
        appended when some frame carries it (a level without such frames shows '-' there)."""
        temporal = any(s.frames_temporal for s in self.levels.values())
        head = f"{'level':<6} {'frames':>7} {'HR %':>7} {'SR %':>7} {'RMSE m':>8} {'reliable %':>10}"
        if temporal:
            head += f" {'frames_t':>8} {'SR_t %':>7} {'RMSE_t m':>8} {'ref_t %':>7}"
        lines = [head]
        for name in sorted(self.levels):
            s = self.levels[name]
            line = (f"{name:<6} {s.frames:>7d} {100 * s.hole_rate:>7.2f} {100 * s.spike_rate:>7.2f} "
                    f"{s.rmse_m:>8.4f} {100 * s.reliable_share:>10.2f}")
            if temporal and s.frames_temporal:
                line += (f" {s.frames_temporal:>8d} {100 * s.spike_rate_temporal:>7.2f} {s.rmse_m_temporal:>8.4f} "
                         f"{100 * s.reference_coverage_temporal:>7.2f}")
            elif temporal:
                line += f" {'-':>8} {'-':>7} {'-':>8} {'-':>7}"
            lines.append(line)
        return lines


def dataset_stats(root: str | Path | DatasetReader) -> DatasetStats:
    """Stream every frame of a dataset and accumulate the per-level figures (needs GT depth and labels)."""
    reader = root if isinstance(root, DatasetReader) else DatasetReader(root)
    levels: dict[str, LevelStats] = {}
    for pos in range(len(reader)):
        rec = reader.record(pos)
        frame = reader.frame(pos)
        if frame.labels is None or frame.depth_gt_m is None:
            msg = "frame has no labels or ground-truth depth; stats need both"
            raise DatasetError(msg, path=reader.path(pos), frame=rec.frame_id)
        s = levels.setdefault(rec.glare_level or "none", LevelStats())
        lab = frame.labels
        d, ref = frame.depth_m, frame.depth_gt_m
        valid = ~lab.hole
        has_ref = ref > 0
        m = valid & has_ref
        n_ref = int(m.sum())
        err = np.abs(d[m].astype(np.float64) - ref[m])
        s.frames += 1
        s.pixels += d.size
        s.valid += int(valid.sum())
        s.error_count += n_ref
        s.reliable += int((lab.reliability_binary > 0.5).sum())
        # HR, SR, RMSE per frame by glaresim.metrics, pooled over frames through their denominators
        s.holes += round(metrics.hole_rate(d) * d.size)
        if n_ref:
            s.spikes += round(metrics.spike_rate(d, ref) * n_ref)
            s.sq_error_sum_m2 += metrics.rmse_m(d, ref) ** 2 * n_ref
        rng = np.clip(ref[m], RANGE_BINS_M[0], RANGE_BINS_M[-1] - 1e-6)
        h, _, _ = np.histogram2d(rng, np.clip(err, 0, ERROR_BINS_M[-1] - 1e-9), bins=(RANGE_BINS_M, ERROR_BINS_M))
        s.hist_error_vs_range += h.astype(np.int64)
        ref_all = np.clip(ref[has_ref], RANGE_BINS_M[0], RANGE_BINS_M[-1] - 1e-6)
        s.hist_pixels_vs_range += np.histogram(ref_all, RANGE_BINS_M)[0]
        s.hist_holes_vs_range += np.histogram(
            np.clip(ref[has_ref & lab.hole], RANGE_BINS_M[0], RANGE_BINS_M[-1] - 1e-6), RANGE_BINS_M)[0]
        ref_t = frame.extras.get(TEMPORAL_REFERENCE_KEY)
        if ref_t is not None:  # read_frame_exr checked it (float (H, W), finite, >= 0)
            _add_temporal(s, d, np.asarray(ref_t, dtype=np.float32), valid)
    return DatasetStats(levels)


def _add_temporal(s: LevelStats, d: np.ndarray, ref: np.ndarray, valid: np.ndarray) -> None:
    """Pool one frame's figures against its temporal reference (glaresim.metrics per frame, pooled through
    their denominators as the exact ones; ``valid`` = not a hole)."""
    n_ref = int((valid & (ref > 0)).sum())
    s.frames_temporal += 1
    s.pixels_temporal += d.size
    s.holes_temporal += round(metrics.hole_rate(d) * d.size)
    s.reference_pixels_temporal += int((ref > 0).sum())
    s.error_count_temporal += n_ref
    if n_ref:
        s.spikes_temporal += round(metrics.spike_rate(d, ref) * n_ref)
        s.sq_error_sum_temporal_m2 += metrics.rmse_m(d, ref) ** 2 * n_ref


def write_stats(stats: DatasetStats, out_dir: str | Path) -> list[Path]:
    """Write ``stats.json`` and one ``error_vs_range_<level>.png`` per level (matplotlib Agg) to
    ``out_dir``; returns the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    summary = {}
    for name, s in sorted(stats.levels.items()):
        summary[name] = {
            "frames": s.frames, "hole_rate": s.hole_rate, "spike_rate": s.spike_rate, "rmse_m": s.rmse_m,
            "reliable_share": s.reliable_share, "range_bins_m": RANGE_BINS_M, "error_bins_m": ERROR_BINS_M,
            "hist_error_vs_range": s.hist_error_vs_range, "hist_holes_vs_range": s.hist_holes_vs_range,
            "hist_pixels_vs_range": s.hist_pixels_vs_range, **s.temporal_figures(),
        }
        fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4))
        counts = s.hist_error_vs_range.T.astype(float)
        err_edges = ERROR_BINS_M.copy()
        err_edges[0] = 1e-5  # draw the [0, 1e-4) bin on the log axis
        if counts.sum() > 0:
            mesh = ax0.pcolormesh(RANGE_BINS_M, err_edges, np.where(counts > 0, counts, np.nan),
                                  norm=LogNorm(vmin=1, vmax=max(counts.max(), 1)), shading="flat")
            fig.colorbar(mesh, ax=ax0, label="pixels")
        ax0.set_yscale("log")
        ax0.set_xlabel("reference depth D* (m)")
        ax0.set_ylabel("|D - D*| (m)")
        ax0.set_title(f"{name}: error vs range ({s.frames} frames)")
        centres = 0.5 * (RANGE_BINS_M[1:] + RANGE_BINS_M[:-1])
        with np.errstate(invalid="ignore", divide="ignore"):
            hr = s.hist_holes_vs_range / s.hist_pixels_vs_range
        ax1.plot(centres, 100 * hr, marker=".")
        ax1.set_xlabel("reference depth D* (m)")
        ax1.set_ylabel("hole rate (%)")
        ax1.set_title(f"{name}: hole rate vs range")
        fig.tight_layout()
        path = out / f"error_vs_range_{name}.png"
        fig.savefig(path, dpi=80, metadata={"Software": None})
        plt.close(fig)
        written.append(path)
    path = out / "stats.json"
    atomic_write_bytes(path, json.dumps(json.loads(canonical_json(summary)), indent=1).encode() + b"\n")
    written.append(path)
    return written
