"""The sim-to-real report: a real D435 recording's figures beside the emulator's, DRM against heuristics,
and every costmap method on the recording (``glaresim validate``).

What the report holds, per recording (``report.json`` keys in brackets):

- Sensor level [``sensor``]: hole rate, spike rate, RMSE and median |D - D*| / D* of the raw depth, per
  surface type and per reference-depth range bin, computed with ``glaresim.real.stats`` (so through
  ``glaresim.metrics``) against the recording's reference D* (``glaresim.real.with_reference``).
  Surface types (``surface_masks``): 'all'; 'transparent' (ClearGrasp's ``object_mask``, or emulator
  material class 4 glass); 'mirror' (emulator class 3); 'other' (the rest). The emulator's frames of
  comparable scenes [``synthetic``] get the same figures the same way.
- Reliability [``auprc``, ``f1``...]: the POSITIVE class is UNRELIABLE pixels (target 1 - R*_binary,
  paper eq. 2), each method scored by 1 - R; ``auprc[m]`` / ``f1[m]`` count the pixels that have depth
  and a reference (does the method find the wrong depths the sensor did report?), ``auprc_all[m]`` /
  ``f1_all[m]`` every pixel with a reference (holes are positives that any validity test finds). F1 at the
  costmap gate: predicted unreliable when R <= tau_R. Methods: 'drm' (DRM-Net), 'validity' (R = 1 where
  depth is valid) and 'local_variance' (``glaresim.drm.local_depth_variance_reliability``). Average
  precision comes from ``glaresim.drm.evaluate.PRHistogram`` (scores quantised to 1/4096), pooled over
  the recording's frames and, in ``report['overall']``, over all recordings; ``reliability_by_surface``
  repeats the figures inside each surface type (ClearGrasp 'transparent': the corrupted glass pixels).
- Costmap [``costmap``]: every method of ``glaresim.costmap`` on the recording, with FOR / FSR against the
  map the same costmap code builds from the reference depth (``naive`` on frames whose depth is D*).
  Pose convention (``PoseConvention``): recordings with their own poses keep them; otherwise
  ``--camera-height``/``--pitch`` give a robot-mounted pose (world z up from the floor); otherwise the
  dominant plane of the reference depth is taken as the floor (ClearGrasp: the table top, camera ~0.4-0.5 m
  above it pitched ~40 deg down, so the obstacle band [0.1, 2] m catches objects standing on the table)
  when it faces the camera's up direction; when none of these holds the costmap is skipped and the
  report says why. Independent views (ClearGrasp) are separate maps; a short static sequence is looped
  to ``PoseConvention.min_frames`` frames so eq. (1) can reach T_on (1 - 0.85^n >= 0.7 needs n >= 8).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from glaresim.config import TAU_R_PAPER, CostmapConfig
from glaresim.costmap import METHODS
from glaresim.errors import ConfigError
from glaresim.jsonutil import json_ready
from glaresim.labels import LabelConfig
from glaresim.real.reference import ReferenceConfig
from glaresim.sim2real.costmaps import PoseConvention, recording_costmaps
from glaresim.sim2real.inputs import SyntheticConfig, load_recording, recording_name, synthetic_frames
from glaresim.sim2real.reliability import (
    RELIABILITY_METHODS,
    MemoReliability,
    ReliabilityAccumulator,
    ReliabilitySource,
    reliability_scores,
)
from glaresim.sim2real.report import DEFINITIONS, report_html, write_figures
from glaresim.sim2real.sensor import SensorAccumulator, surface_masks

__all__ = ["ValidateConfig", "validate_recordings"]


@dataclass(frozen=True)
class ValidateConfig:
    """Everything ``validate`` needs besides the recordings and the model."""

    synthetic: SyntheticConfig = field(default_factory=SyntheticConfig)
    """The emulator frames beside the recordings."""
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    """Temporal reference of recordings without their own."""
    labels: LabelConfig = field(default_factory=LabelConfig)
    """Hole/spike thresholds and reliability targets."""
    costmap: CostmapConfig = field(default_factory=CostmapConfig)
    """The shared costmap configuration."""
    pose: PoseConvention = field(default_factory=PoseConvention)
    """Pose convention of recordings without poses."""
    methods: tuple[str, ...] = tuple(METHODS)
    """Costmap methods to run (names in glaresim.costmap.METHODS; default: every one registered at import)."""
    tau: float = TAU_R_PAPER
    """Gate tau_R for F1 (Table II)."""
    seed: int = 0
    """Seed of the floor-plane fit."""
    subsample: int = 1
    """Use every n-th pixel of the recordings in u and v (1 = full resolution; 2-4 for a quick look:
    per-pixel rates stay unbiased, the costmap sees fewer points)."""

    def __post_init__(self) -> None:
        if self.subsample < 1:
            msg = f"ValidateConfig.subsample must be >= 1, got {self.subsample}"
            raise ConfigError(msg, key="subsample")


def validate_recordings(
    recordings: Sequence[str | Path],
    out_dir: str | Path,
    drm: ReliabilitySource | None,
    config: ValidateConfig = ValidateConfig(),
    *,
    model_info: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Write the sim-to-real report (``index.html``, PNGs, ``report.json``) to ``out_dir``; return the report.

    ``report.json`` is strict JSON: figures without a denominator (NaN in the returned dict) are null.

    Args:
        recordings: files or folders (format detected by ``glaresim.real.detect_format``).
        out_dir: output folder (created; the emulator frames are cached in ``out_dir/synthetic_cache``).
        drm: the DRM reliability source (``glaresim.drm.Reliability``: ``(frame, previous=None) -> R``);
            None scores the heuristics only and runs no 'drm' costmap.
        model_info: what to record about the model (path, sha256).
    Raises:
        ReaderError: a recording cannot be read. ConfigError: bad options.
    """
    from glaresim.render.emulator import EmulatorConfig, with_resolution

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    methods = tuple(m for m in RELIABILITY_METHODS if m != "drm" or drm is not None)
    drm = None if drm is None else MemoReliability(drm)
    s = config.synthetic
    emu = dataclasses.replace(with_resolution(EmulatorConfig(), s.width, s.height), spp=s.spp, render_rgb=False,
                              labels=config.labels)
    synthetic: dict[str, Any] = {}
    for scene in s.scenes:
        acc = SensorAccumulator(config=config.labels)
        for f in synthetic_frames(scene, emu, s.frames, out / "synthetic_cache"):
            acc.add(f)
        synthetic[scene] = {**acc.result(), "width": s.width, "height": s.height, "spp": s.spp}

    overall = ReliabilityAccumulator(methods, config.tau)
    overall_by_surface: dict[str, ReliabilityAccumulator] = {}
    report_recs: dict[str, Any] = {}
    for path in recordings:
        name = _unique(recording_name(path), report_recs)
        frames, info = load_recording(path, config.reference, subsample=config.subsample)
        info["subsample"] = config.subsample
        sensor = SensorAccumulator(config=config.labels)
        rel = ReliabilityAccumulator(methods, config.tau)
        by_surface: dict[str, ReliabilityAccumulator] = {}
        independent = info["format"] == "cleargrasp"
        previous = None
        for f in frames:
            sensor.add(f)
            scores = reliability_scores(f, None if independent else previous, drm)
            rel.add(f, scores)
            overall.add(f, scores)
            for surface, mask in surface_masks(f).items():
                if surface != "all":
                    for acc in (by_surface.setdefault(surface, ReliabilityAccumulator(methods, config.tau)),
                                overall_by_surface.setdefault(surface, ReliabilityAccumulator(methods, config.tau))):
                        acc.add(f, scores, mask)
            previous = f
        rec: dict[str, Any] = {**info, "sensor": sensor.result(), **rel.result(),
                               "reliability_by_surface": {k: v.result() for k, v in by_surface.items()}}
        rec["costmap"] = recording_costmaps(frames, info["format"], drm, config, out, name)
        rec["comparison"] = _comparison(rec["sensor"], synthetic)
        report_recs[name] = rec

    report = {
        "schema": "glaresim-validate-v1",
        "definitions": DEFINITIONS,
        "model": dict(model_info or {}) if drm is not None else None,
        "synthetic": synthetic,
        "recordings": report_recs,
        "overall": {**overall.result(),
                    "reliability_by_surface": {k: v.result() for k, v in overall_by_surface.items()}},
    }
    report["figures"] = write_figures(report, out)
    (out / "index.html").write_text(report_html(report), encoding="utf-8")
    (out / "report.json").write_text(json.dumps(json_ready(report), indent=2, sort_keys=True, allow_nan=False) + "\n")
    return report


def _unique(name: str, taken: Mapping[str, Any]) -> str:
    k, base = 2, name
    while name in taken:
        name = f"{base}-{k}"
        k += 1
    return name


def _comparison(real: Mapping[str, Any], synthetic: Mapping[str, Any]) -> dict[str, Any]:
    """Real vs each synthetic scene on the surface types both have: [HR, SR, median |e|/d] side by side."""
    out: dict[str, Any] = {}
    keys = ("hole_rate", "spike_rate", "median_abs_rel_error")
    for scene, syn in synthetic.items():
        shared = sorted(set(real["by_surface"]) & set(syn["by_surface"]))
        out[scene] = {
            surface: {k: {"real": real["by_surface"][surface][k], "synthetic": syn["by_surface"][surface][k]}
                      for k in keys}
            for surface in shared
        }
    return out
