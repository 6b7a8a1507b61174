"""What the sim-to-real report compares: emulator frames of comparable scenes (cached) and a real
recording with its reference depth (``glaresim.real``)."""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from glaresim.frame import Frame, Intrinsics
from glaresim.real.reference import ReferenceConfig, with_reference
from glaresim.real.source import open_recording

__all__ = [
    "DEFAULT_SYNTHETIC_SCENES",
    "SyntheticConfig",
    "load_recording",
    "recording_name",
    "safe_name",
    "subsample_frame",
    "synthetic_frames",
]

DEFAULT_SYNTHETIC_SCENES = ("builtin:glass_objects", "builtin:glass_pane", "builtin:mirror_floor", "builtin:wall_1m")
"""Emulator scenes rendered beside every recording: solid glass objects on a table (ClearGrasp-like), a thin
pane before a wall, a polished floor, a matte wall."""


# -- synthetic frames -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SyntheticConfig:
    """The emulator frames rendered beside the recordings."""

    scenes: tuple[str, ...] = DEFAULT_SYNTHETIC_SCENES
    """Scenes (``glaresim.emulate`` names: 'builtin:<name>', shipped names, spec paths)."""
    frames: int = 2
    """Frames per scene (seeds 0..frames-1 at the scene's first pose)."""
    width: int = 424
    """Emulated width, pixels (half the D435's 848: at 212 px the disparity step alone makes 1 m depth
    errors > 2 %)."""
    height: int = 240
    """Emulated height, pixels."""
    spp: int = 4
    """IR samples per pixel."""


def synthetic_frames(scene: str, config: Any, frames: int, cache_dir: Path | None = None) -> list[Frame]:
    """``frames`` emulated frames of ``scene`` (seeds 0..frames-1), cached as .npz in ``cache_dir``.

    Args:
        config: an ``EmulatorConfig``; the cache key is a hash of the scene, the config and the seed.
    """
    from glaresim.dataset.format import canonical_json
    from glaresim.frame import Labels
    from glaresim.render.emulator import Emulator

    key = hashlib.sha256(canonical_json({"scene": scene, "config": config}).encode()).hexdigest()[:16]
    out: list[Frame] = []
    emulator = None
    for seed in range(frames):
        path = None if cache_dir is None else cache_dir / f"{safe_name(scene)}-{key}-{seed}.npz"
        if path is not None and path.is_file():
            with np.load(path) as z:
                intr = Intrinsics(*[float(v) for v in z["intrinsics"][:4]], int(z["intrinsics"][4]),
                                  int(z["intrinsics"][5]))
                labels = Labels(z["hole"], z["spike"], z["reliability_binary"], z["reliability_soft"])
                out.append(Frame(z["depth_m"], intr, z["T"], depth_gt_m=z["depth_gt_m"], labels=labels,
                                 extras={"material_id": z["material_id"]},
                                 meta={"scene": scene, "seed": seed, "source": "glaresim.emulate (cached)"}))
            continue
        if emulator is None:
            emulator = Emulator(scene, config)
        f = emulator.frame(seed=seed, frame_index=seed)
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            i = f.intrinsics
            tmp = path.with_name(path.name + ".tmp.npz")
            np.savez_compressed(tmp, depth_m=f.depth_m, depth_gt_m=f.depth_gt_m, T=f.T_world_from_camera,
                                material_id=f.extras["material_id"], hole=f.labels.hole, spike=f.labels.spike,
                                reliability_binary=f.labels.reliability_binary,
                                reliability_soft=f.labels.reliability_soft,
                                intrinsics=np.array([i.fx_px, i.fy_px, i.cx_px, i.cy_px, i.width, i.height]))
            tmp.replace(path)
        out.append(f)
    return out


def safe_name(name: str) -> str:
    """``name`` as a file-name stem (characters other than letters, digits, ``-`` and ``_`` become ``_``)."""
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)


# -- recordings -------------------------------------------------------------------------------------------
def recording_name(path: str | Path) -> str:
    """The report's name of a recording: its file or folder name."""
    return Path(path).name


def subsample_frame(frame: Frame, step: int) -> Frame:
    """Every ``step``-th pixel of every image of ``frame`` (pixel (i, j) <- (step i, step j)), intrinsics to match."""
    if step == 1:
        return frame
    i = frame.intrinsics
    h, w = len(range(0, i.height, step)), len(range(0, i.width, step))
    intr = Intrinsics(i.fx_px / step, i.fy_px / step, i.cx_px / step, i.cy_px / step, w, h)

    def sub(a: np.ndarray | None) -> np.ndarray | None:
        return None if a is None else np.ascontiguousarray(a[::step, ::step])

    return dataclasses.replace(
        frame, depth_m=sub(frame.depth_m), intrinsics=intr, rgb=sub(frame.rgb), ir_left=sub(frame.ir_left),
        ir_right=sub(frame.ir_right), depth_gt_m=sub(frame.depth_gt_m), labels=None,
        extras={k: sub(v) for k, v in frame.extras.items()},
    )


def load_recording(path: str | Path, reference: ReferenceConfig = ReferenceConfig(),
                   format: str | None = None, subsample: int = 1) -> tuple[list[Frame], dict[str, Any]]:
    """All frames of a recording with reference depth and labels (``with_reference`` mode 'auto').

    A recording with fewer frames than ``reference.min_observations`` gets min_observations lowered to
    its frame count (reported in the info) so that a temporal reference exists at all.

    Returns:
        (frames, info): info has 'path', 'format', 'frames', 'shape', 'reference' kinds,
        'reference_min_observations'.
    """
    path = Path(path)
    with open_recording(path, format=format) as source:
        fmt = source.format_name if hasattr(source, "format_name") else str(format)
        raw = [subsample_frame(f, subsample) for f in source]
    if not raw:
        from glaresim.errors import ReaderError

        raise ReaderError("The recording has no depth frames.", path=path)
    ref_cfg = reference
    if len(raw) < reference.min_observations:
        ref_cfg = dataclasses.replace(reference, min_observations=len(raw))
    frames = list(with_reference(raw, "auto", ref_cfg))
    info = {
        "path": str(path), "format": fmt, "frames": len(frames), "shape": list(frames[0].shape),
        "reference": sorted({str(f.meta.get("reference")) for f in frames}),
        "reference_min_observations": ref_cfg.min_observations,
        "rgb": all(f.rgb is not None for f in frames),
    }
    return frames, info
