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
- Colour [``colour``]: the colour stream's noise and exposure as DRM-Net sees it (``glaresim.metrics.colour_stats``:
  Immerkaer's noise sigma of the green channel and the mean 8-bit level, at 320x240 after cv2.INTER_AREA; issue
  41), mean over the recording's colour frames at their full resolution (read again when ``--subsample`` > 1),
  beside the emulator's [``colour.emulator``: the comparable scenes' colour renders, also in
  ``synthetic[scene]['colour']``]; ``overall['colour']`` pools every recording's frames. Only pixels that hold
  colour count: real colour aligned to depth is black (0, 0, 0) where it has none, so those are left out; the
  emulator's colour camera (about 69 x 42 deg) sees less than the depth (87 x 58 deg), and the depth pixels
  outside its field are left out by projecting them into it (``emulated_colour_valid``).
- Costmap [``costmap``]: every method of ``glaresim.costmap`` on the recording, with FOR / FSR against the
  map the same costmap code builds from the reference depth (``naive`` on frames whose depth is D*).
  Pose convention (``PoseConvention``): recordings with their own poses keep them; otherwise
  ``--camera-height``/``--pitch`` give a robot-mounted pose (world z up from the floor); otherwise the
  dominant plane of the reference depth is taken as the floor (ClearGrasp: the table top, camera ~0.4-0.5 m
  above it pitched ~40 deg down, so the obstacle band [0.1, 2] m catches objects standing on the table)
  when it faces the camera's up direction; when none of these holds the costmap is skipped and the
  report says why. Independent views (ClearGrasp) are separate maps; a short static sequence is looped
  to ``PoseConvention.min_frames`` frames so eq. (1) can reach T_on (1 - 0.85^n >= 0.7 needs n >= 8).
- Glass [``glass``, with a glass source (``glaresim validate --glass PATH``; default models/glass.safetensors
  where it exists), issue 42]: per recording whose frames carry a transparent mask (``transparent_mask``:
  ClearGrasp's ``object_mask``, or emulator material 4) and over them all in ``overall['glass']``: ``auprc``
  of P(glass) against the mask over every pixel, ``base_rate`` (the mask's share of pixels), ``surface_mae_m``
  (the head's surface depth inside the mask against the reference D*: ClearGrasp's opaque stand-ins),
  ``raw_mae_m`` (the camera's own depth there, where it has any, against the same D*), ``pixels`` (mask
  pixels; ``surface_pixels`` / ``raw_pixels``: those with a D* and an estimate / a camera depth), and a figure
  per recording (``<name>-glass.png``: mask | P(glass) | surface depth, a row per frame, at most 4)
  (``glaresim.drm.glass.GlassAccumulator``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from glaresim.config import TAU_R_PAPER, CostmapConfig
from glaresim.costmap import METHODS
from glaresim.costmap.glass import GlassSource
from glaresim.errors import ConfigError
from glaresim.jsonutil import json_ready
from glaresim.labels import LabelConfig
from glaresim.metrics import colour_stats
from glaresim.real.reference import ReferenceConfig
from glaresim.sim2real.costmaps import PoseConvention, recording_costmaps
from glaresim.sim2real.inputs import SyntheticConfig, load_recording, recording_name, safe_name, synthetic_frames
from glaresim.sim2real.reliability import (
    RELIABILITY_METHODS,
    MemoReliability,
    ReliabilityAccumulator,
    ReliabilitySource,
    reliability_scores,
)
from glaresim.sim2real.report import DEFINITIONS, glass_figure, report_html, write_figures
from glaresim.sim2real.sensor import SensorAccumulator, surface_masks

__all__ = ["ColourAccumulator", "ValidateConfig", "emulated_colour_valid", "real_colour_valid", "transparent_mask",
           "validate_recordings"]

GLASS_FIGURE_FRAMES = 4
"""Most frames (rows) of a recording's glass figure."""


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
    """The shared costmap configuration; its ``backend`` ('grid' or 'tsdf', ``glaresim validate --map``) is the
    map every method and the reference-depth map are fused into (report key ``map``)."""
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
    per-pixel rates stay unbiased, the costmap sees fewer points). The colour statistics always read the
    colour at full resolution."""
    colour: bool = True
    """Measure the colour statistics (report key ``colour``); the emulator's scenes are then rendered with
    their colour camera too (depth, IR and labels keep their bytes)."""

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
    glass: GlassSource | None = None,
    glass_info: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Write the sim-to-real report (``index.html``, PNGs, ``report.json``) to ``out_dir``; return the report.

    ``report.json`` is strict JSON: figures without a denominator (NaN in the returned dict) are null.

    Args:
        recordings: files or folders (format detected by ``glaresim.real.detect_format``).
        out_dir: output folder (created; the emulator frames are cached in ``out_dir/synthetic_cache``).
        drm: the DRM reliability source (``glaresim.drm.Reliability``: ``(frame, previous=None) -> R``);
            None scores the heuristics only and runs no 'drm' costmap.
        model_info: what to record about the model (path, sha256).
        glass: a glass source (``glaresim.drm.glass.GlassHead``: Frame -> ``GlassEstimate``); None: no
            ``glass`` blocks.
        glass_info: what to record about it (report key ``glass_model``).
    Raises:
        ReaderError: a recording cannot be read. ConfigError: bad options.
    """
    from glaresim.render.emulator import EmulatorConfig, with_resolution

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    methods = tuple(m for m in RELIABILITY_METHODS if m != "drm" or drm is not None)
    drm = None if drm is None else MemoReliability(drm)
    s = config.synthetic
    emu = dataclasses.replace(with_resolution(EmulatorConfig(), s.width, s.height), spp=s.spp,
                              render_rgb=config.colour, labels=config.labels)
    synthetic: dict[str, Any] = {}
    for scene in s.scenes:
        acc = SensorAccumulator(config=config.labels)
        syn_frames = synthetic_frames(scene, emu, s.frames, out / "synthetic_cache")
        for f in syn_frames:
            acc.add(f)
        synthetic[scene] = {**acc.result(), "width": s.width, "height": s.height, "spp": s.spp}
        if config.colour:
            synthetic[scene]["colour"] = _synthetic_colour(scene, emu, syn_frames, out / "synthetic_cache")
    emulator_colour = {scene: syn["colour"] for scene, syn in synthetic.items() if "colour" in syn}
    overall_colour = ColourAccumulator()

    overall = ReliabilityAccumulator(methods, config.tau)
    overall_by_surface: dict[str, ReliabilityAccumulator] = {}
    overall_glass = None
    if glass is not None:
        from glaresim.drm.glass import GlassAccumulator

        overall_glass = GlassAccumulator()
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
        glass_acc = None if glass is None else GlassAccumulator()
        glass_rows: list[tuple[Any, ...]] = []
        for f in frames:
            sensor.add(f)
            mask = None if glass is None else transparent_mask(f)
            if mask is not None:
                estimate = glass(f)
                reference = f.depth_gt_m if f.depth_gt_m is not None else np.zeros(f.shape, np.float32)
                for acc in (glass_acc, overall_glass):
                    acc.add(estimate, mask, reference, f.depth_m)
                if len(glass_rows) < GLASS_FIGURE_FRAMES:
                    glass_rows.append((f.meta.get("frame_id", f.meta.get("frame_index", len(glass_rows))), mask,
                                       estimate.p_glass, estimate.surface_depth_m))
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
        if config.colour:
            colour = ColourAccumulator()
            for f in (frames if config.subsample == 1 else _full_resolution_frames(path)):
                if f.rgb is not None:
                    colour.add(f.rgb, real_colour_valid(f.rgb), f.meta.get("frame_index"))
            overall_colour.merge(colour)
            rec["colour"] = {**colour.result(), "emulator": emulator_colour}
        if glass_acc is not None and glass_acc.frames:
            rec["glass"] = {**glass_acc.result(), "figure": f"{safe_name(name)}-glass.png"}
            glass_figure(glass_rows, f"{name}: transparent mask | P(glass) | surface depth (m)",
                         out / rec["glass"]["figure"])
        rec["costmap"] = recording_costmaps(frames, info["format"], drm, config, out, name)
        rec["comparison"] = _comparison(rec["sensor"], synthetic)
        report_recs[name] = rec

    overall_block = {**overall.result(),
                     "reliability_by_surface": {k: v.result() for k, v in overall_by_surface.items()}}
    if config.colour:
        overall_block["colour"] = {**overall_colour.result(per_frame=False), "emulator": emulator_colour}
    if overall_glass is not None and overall_glass.frames:
        overall_block["glass"] = overall_glass.result()
    report = {
        "schema": "glaresim-validate-v1",
        "definitions": DEFINITIONS,
        "model": dict(model_info or {}) if drm is not None else None,
        **({"glass_model": dict(glass_info or {})} if glass is not None else {}),
        "map": config.costmap.backend,
        "synthetic": synthetic,
        "recordings": report_recs,
        "overall": overall_block,
    }
    report["figures"] = write_figures(report, out)
    (out / "index.html").write_text(report_html(report), encoding="utf-8")
    (out / "report.json").write_text(json.dumps(json_ready(report), indent=2, sort_keys=True, allow_nan=False) + "\n")
    return report


def transparent_mask(frame: Any) -> np.ndarray | None:
    """(H, W) bool: where the frame's first surface is transparent, if it says: ClearGrasp's
    ``extras['object_mask']``, else emulator material class 4 (``extras['material_id']``); None otherwise."""
    mask = frame.extras.get("object_mask")
    if mask is not None and mask.ndim == 2 and mask.dtype == np.bool_:
        return mask
    material = frame.extras.get("material_id")
    if material is not None and material.ndim == 2 and material.dtype.kind in "iu":
        from glaresim.frame import MATERIAL_CLASSES

        return material == MATERIAL_CLASSES["glass"]
    return None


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


# -- colour statistics --------------------------------------------------------------------------------------
class ColourAccumulator:
    """Colour statistics (``glaresim.metrics.colour_stats``) of frames, and their mean over the frames."""

    def __init__(self) -> None:
        self.rows: list[dict[str, Any]] = []

    def add(self, rgb: np.ndarray, valid: np.ndarray | None = None, frame: Any = None) -> None:
        """Count one (H, W, 3) uint8 colour image; ``valid`` (H, W) bool: its pixels that hold colour."""
        st = colour_stats(rgb, valid)
        self.rows.append({"frame": frame, "immerkaer_sigma": st.immerkaer_sigma, "mean_level": st.mean_level,
                          "mean_rgb": list(st.mean_rgb), "pixels": st.pixels, "width": int(rgb.shape[1]),
                          "height": int(rgb.shape[0])})

    def merge(self, other: ColourAccumulator) -> None:
        """Add another accumulator's frames (the report's overall block)."""
        self.rows.extend(other.rows)

    def result(self, per_frame: bool = True) -> dict[str, Any]:
        """{'frames', 'immerkaer_sigma', 'mean_level', 'mean_rgb' (means over the frames, NaN without any),
        'immerkaer_sigma_range' [min, max], 'per_frame' (optional)}."""
        def mean(key: str) -> float:
            vals = [r[key] for r in self.rows if not math.isnan(r[key])]
            return float(np.mean(vals)) if vals else math.nan

        sigmas = [r["immerkaer_sigma"] for r in self.rows if not math.isnan(r["immerkaer_sigma"])]
        out: dict[str, Any] = {
            "frames": len(self.rows),
            "immerkaer_sigma": mean("immerkaer_sigma"),
            "mean_level": mean("mean_level"),
            "mean_rgb": ([float(v) for v in np.mean([r["mean_rgb"] for r in self.rows], axis=0)]
                         if self.rows else [math.nan] * 3),
            "immerkaer_sigma_range": [min(sigmas), max(sigmas)] if sigmas else [math.nan, math.nan],
        }
        if per_frame:
            out["per_frame"] = list(self.rows)
        return out


def real_colour_valid(rgb: np.ndarray) -> np.ndarray:
    """(H, W) bool: the pixels of a real colour frame that hold colour (not exactly black: colour aligned to
    depth is (0, 0, 0) where the depth pixel has none or falls outside the colour camera's view)."""
    return np.asarray(rgb).any(axis=-1)


def emulated_colour_valid(config: Any, depth_gt_m: np.ndarray) -> np.ndarray:
    """(H, W) bool: the depth pixels the emulator's colour camera sees whole.

    The emulated colour is aligned to the depth pixels through the exact depth (``depth_gt_m``, 0 = miss) by
    ``glaresim.render.colour_camera.align_rgb``, black outside the colour camera's field; a white image put
    through the same alignment reads 255 exactly where a pixel's colour comes from inside it.

    Args:
        config: the ``EmulatorConfig`` the frame was made with.
    """
    from glaresim.frame import Intrinsics
    from glaresim.render.colour_camera import align_rgb, rgb_intrinsics

    s = config.sensor
    rgb_intr = rgb_intrinsics(s, config.rgb_width)
    white = np.full((rgb_intr.height, rgb_intr.width, 3), 255, dtype=np.uint8)
    depth_intr = Intrinsics.from_hfov(s.width, s.height, s.hfov_deg)
    aligned = align_rgb(white, rgb_intr, depth_intr, np.asarray(depth_gt_m, dtype=np.float32),
                        np.asarray(s.rgb_offset_m, dtype=np.float64))
    return (aligned == 255).all(axis=-1)


def _synthetic_colour(scene: str, emu: Any, frames: Sequence[Any], cache_dir: Path) -> dict[str, Any]:
    """Colour statistics of the emulator frames of ``scene`` (seeds 0..n-1), cached beside the frames: cached
    frames come back without their colour, so the statistics of a fresh render are kept in a JSON file and
    frames are rendered again only when it is missing."""
    from glaresim.dataset.format import canonical_json

    key = hashlib.sha256(canonical_json({"scene": scene, "config": emu}).encode()).hexdigest()[:16]
    path = cache_dir / f"{safe_name(scene)}-{key}-colour.json"
    acc = ColourAccumulator()
    if all(f.rgb is not None for f in frames):
        for seed, f in enumerate(frames):
            acc.add(f.rgb, emulated_colour_valid(emu, f.depth_gt_m), seed)
    elif path.is_file() and len(json.loads(path.read_text())) >= len(frames):
        acc.rows = json.loads(path.read_text())[:len(frames)]
        for r in acc.rows:  # strict JSON keeps NaN as null
            for k in ("immerkaer_sigma", "mean_level"):
                r[k] = math.nan if r[k] is None else r[k]
    else:
        from glaresim.render.emulator import Emulator

        emulator = Emulator(scene, emu)
        for seed in range(len(frames)):
            f = emulator.frame(seed=seed, frame_index=seed, rgb=True)
            acc.add(f.rgb, emulated_colour_valid(emu, f.depth_gt_m), seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(json_ready(acc.rows), allow_nan=False) + "\n")
    return acc.result()


def _full_resolution_frames(path: str | Path) -> Any:
    """The recording's frames as read (no subsampling, no reference), streamed, for the colour statistics."""
    from glaresim.real.source import open_recording

    with open_recording(Path(path)) as source:
        yield from source
