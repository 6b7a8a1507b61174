"""Files of one emulated frame: PNG/EXR images, a side-by-side picture and ``summary.json``.

Written by ``glaresim emulate``:
- ``depth.png`` uint16 millimetres (D435 z16, 0 = hole); ``depth_gt.exr`` float32 metres (channel Z);
- ``ir_left.png``, ``ir_right.png`` (8 or 16 bit), ``rgb.png`` (aligned to the depth pixels);
- ``hole.png``, ``spike.png`` (0/255 masks), ``reliability_soft.exr`` (channel R, paper eq. 3),
  ``material_id.png`` (uint8 class ids), ``normals_cam.exr`` (channels X, Y, Z, optical frame);
- ``depth_ref_temporal.exr`` float32 metres (channel Z, 0 = unknown): the temporally filtered reference,
  when the frame carries one (``EmulatorConfig.reference_renders`` > 0);
- ``side_by_side.png``: IR left | measured depth | exact depth | |error| (holes grey);
- ``summary.json``: hole_rate, spike_rate (fractions), rmse_m (metres) against the exact depth and
  provenance; with a temporal reference also ``temporal_reference`` (``temporal_reference_summary``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from glaresim.errors import RenderError
from glaresim.frame import Frame
from glaresim.jsonutil import json_ready
from glaresim.labels import TEMPORAL_REFERENCE_KEY, LabelConfig

__all__ = [
    "depth_error_stats",
    "frame_summary",
    "parse_pose",
    "side_by_side",
    "temporal_reference_summary",
    "write_exr",
    "write_frame_outputs",
]


def depth_error_stats(depth_m: np.ndarray, depth_ref_m: np.ndarray, hole: np.ndarray, spike: np.ndarray) -> dict:
    """Sensor-level figures (DESIGN "Metrics"): hole rate over all pixels, spike rate over valid pixels,
    RMSE (metres) over valid pixels with a reference."""
    valid = ~hole
    with_ref = valid & (depth_ref_m > 0)
    err = (depth_m - depth_ref_m)[with_ref].astype(np.float64)
    return {
        "hole_rate": float(hole.mean()),
        "spike_rate": float(spike[valid].mean()) if valid.any() else 0.0,
        "rmse_m": float(np.sqrt(np.mean(err**2))) if err.size else 0.0,
        "median_abs_error_m": float(np.median(np.abs(err))) if err.size else 0.0,
        "valid_pixels": int(valid.sum()),
        "pixels": int(hole.size),
    }


def temporal_reference_summary(frame: Frame, config: LabelConfig = LabelConfig()) -> dict[str, Any] | None:
    """The measured depth against the frame's temporal reference (``extras['depth_ref_temporal_m']``), or None
    when it has none: ``renders`` (from ``meta['temporal_reference_renders']``, None if unrecorded),
    ``hole_rate``, ``spike_rate``, ``rmse_m`` (``glaresim.metrics``, the definitions of the exact figures; NaN
    where the denominator is empty) and ``reference_coverage`` (share of pixels with a reference > 0).

    HR does not depend on the reference (it equals the exact one). SR here divides by the valid pixels *with*
    a temporal reference, as ``glaresim.metrics.spike_rate`` does, where ``spike_rate`` of the exact summary
    divides by all valid pixels (the same where D* covers the image).
    """
    from glaresim import metrics

    ref = frame.extras.get(TEMPORAL_REFERENCE_KEY)
    if ref is None:
        return None
    renders = frame.meta.get("temporal_reference_renders")
    return {
        "renders": None if renders is None else int(renders),
        "hole_rate": metrics.hole_rate(frame.depth_m, config=config),
        "spike_rate": metrics.spike_rate(frame.depth_m, ref, config=config),
        "rmse_m": metrics.rmse_m(frame.depth_m, ref, config=config),
        "reference_coverage": float(np.mean(np.asarray(ref) > 0)),
    }


def frame_summary(frame: Frame) -> dict[str, Any]:
    """JSON-ready figures of an emulated frame (needs ``labels`` and ``depth_gt_m``), per material class too;
    ``temporal_reference`` (``temporal_reference_summary``) when the frame carries that reference."""
    if frame.labels is None or frame.depth_gt_m is None:
        raise RenderError("frame_summary needs a frame with labels and depth_gt_m")
    lab = frame.labels
    out: dict[str, Any] = depth_error_stats(frame.depth_m, frame.depth_gt_m, lab.hole, lab.spike)
    material = frame.extras.get("material_id")
    if material is not None:
        from glaresim.frame import MATERIAL_CLASSES

        per = {}
        for name, cid in MATERIAL_CLASSES.items():
            m = material == cid
            if m.any():
                per[name] = depth_error_stats(frame.depth_m[m], frame.depth_gt_m[m], lab.hole[m], lab.spike[m])
        out["by_material"] = per
    temporal = temporal_reference_summary(frame)
    if temporal is not None:
        out["temporal_reference"] = temporal
    out["meta"] = dict(frame.meta)
    out["width"], out["height"] = frame.intrinsics.width, frame.intrinsics.height
    out["fx_px"] = frame.intrinsics.fx_px
    return out


def write_exr(path: Path, channels: Mapping[str, np.ndarray]) -> None:
    """Write float32 (H, W) channels to an OpenEXR file (ZIP compression)."""
    import OpenEXR

    data = {name: np.ascontiguousarray(value, dtype=np.float32) for name, value in channels.items()}
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    try:
        OpenEXR.File(header, data).write(str(path))
    except Exception as err:
        raise RenderError(f"cannot write OpenEXR file: {err}", path=path) from err


def _colour_depth(depth_m: np.ndarray, max_m: float) -> np.ndarray:
    import cv2

    vis = (np.clip(depth_m / max_m, 0.0, 1.0) * 255).astype(np.uint8)
    img = cv2.applyColorMap(vis, cv2.COLORMAP_TURBO)
    img[depth_m <= 0] = 0
    return img


def side_by_side(frame: Frame) -> np.ndarray:
    """(H, 4 W, 3) uint8 BGR: IR left | measured depth | exact depth | |D - D*| (0-20 cm, holes grey)."""
    import cv2

    ir = frame.ir_left if frame.ir_left is not None else np.zeros(frame.shape, np.uint8)
    if ir.dtype != np.uint8:
        ir = (ir.astype(np.float32) * (255.0 / max(1, int(ir.max())))).astype(np.uint8)
    gt = frame.depth_gt_m if frame.depth_gt_m is not None else np.zeros(frame.shape, np.float32)
    finite = gt[gt > 0]
    max_m = float(np.percentile(finite, 99)) * 1.1 if finite.size else 5.0
    err = np.where((frame.depth_m > 0) & (gt > 0), np.abs(frame.depth_m - gt), 0.0)
    err_img = cv2.applyColorMap((np.clip(err / 0.2, 0, 1) * 255).astype(np.uint8), cv2.COLORMAP_INFERNO)
    err_img[frame.depth_m <= 0] = 128
    panels = [cv2.cvtColor(ir, cv2.COLOR_GRAY2BGR), _colour_depth(frame.depth_m, max_m), _colour_depth(gt, max_m),
              err_img]
    titles = ["IR left", "measured depth", "exact depth", "|error| 0-0.2 m"]
    scale = max(0.35, frame.shape[1] / 848.0)
    for img, title in zip(panels, titles, strict=True):
        cv2.putText(img, title, (6, int(22 * scale) + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.6 * scale, (255, 255, 255),
                    max(1, round(1.5 * scale)), cv2.LINE_AA)
    return np.concatenate(panels, axis=1)


def write_frame_outputs(frame: Frame, out_dir: str | Path) -> dict[str, Any]:
    """Write the files listed in the module docstring into ``out_dir``; returns the summary."""
    import cv2

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    def png(name: str, image: np.ndarray) -> None:
        if not cv2.imwrite(str(out / name), image):
            raise RenderError("cannot write PNG file", path=out / name)

    png("depth.png", np.rint(frame.depth_m * 1000.0).astype(np.uint16))
    if frame.depth_gt_m is not None:
        write_exr(out / "depth_gt.exr", {"Z": frame.depth_gt_m})
    for name in ("ir_left", "ir_right"):
        image = getattr(frame, name)
        if image is not None:
            png(f"{name}.png", image)
    if frame.rgb is not None:
        png("rgb.png", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
    if frame.labels is not None:
        png("hole.png", frame.labels.hole.astype(np.uint8) * 255)
        png("spike.png", frame.labels.spike.astype(np.uint8) * 255)
        write_exr(out / "reliability_soft.exr", {"R": frame.labels.reliability_soft})
    if "material_id" in frame.extras:
        png("material_id.png", frame.extras["material_id"].astype(np.uint8))
    if "normals_cam" in frame.extras:
        n = frame.extras["normals_cam"]
        write_exr(out / "normals_cam.exr", {"X": n[..., 0], "Y": n[..., 1], "Z": n[..., 2]})
    if TEMPORAL_REFERENCE_KEY in frame.extras:
        write_exr(out / "depth_ref_temporal.exr", {"Z": frame.extras[TEMPORAL_REFERENCE_KEY]})
    png("side_by_side.png", side_by_side(frame))
    summary = frame_summary(frame)
    (out / "summary.json").write_text(json.dumps(json_ready(summary), indent=2, default=str) + "\n")
    return summary


def parse_pose(text: str) -> np.ndarray:
    """A pose from the command line: 16 numbers (row-major 4x4 T_world_from_camera) or
    'x,y,height,pitch_down_deg[,yaw_deg]' (a robot-mounted camera, metres and degrees).

    Returns:
        (4, 4) float64 T_world_from_camera of the left-IR optical frame.
    """
    from glaresim.errors import ConfigError
    from glaresim.frame import check_pose, robot_camera_pose

    try:
        values = [float(v) for v in text.replace(" ", ",").split(",") if v]
    except ValueError as err:
        raise ConfigError(f"pose must be numbers separated by commas, got {text!r}", key="pose") from err
    if len(values) == 16:
        try:
            return check_pose(np.array(values).reshape(4, 4), "pose")
        except ValueError as err:
            raise ConfigError(str(err), key="pose") from err
    if len(values) in (4, 5) and all(math.isfinite(v) for v in values):
        return robot_camera_pose(*values)
    raise ConfigError(f"pose needs 16 numbers or x,y,height,pitch_down_deg[,yaw_deg]; got {len(values)} values",
                      key="pose")
