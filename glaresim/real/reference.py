"""Reference depth D* for real recordings, and the targets computed against it.

The paper builds D*_t "using temporally consistent multi-frame filtering" (Sec. IV-D) and uses the same
D* for DRM's targets (eqs. 2-3) and the sensor-level metrics. Here:
- ``temporal_reference``: the per-pixel median over a window of frames around t. With poses, each
  neighbour's depth is first reprojected into frame t (back-project, T_t_from_k, project, z-buffer);
  without (static-camera mode) the pixels are compared in place. Pixels with too few valid samples, or
  whose samples disagree by more than a relative spread, get D* = 0 (unknown: no target, not a spike).
- a recording's own reference (ClearGrasp's opaque scenes) when the reader filled ``Frame.depth_gt_m``.
``with_reference`` streams frames with ``depth_gt_m`` and ``labels`` filled, via
``glaresim.labels.compute_labels`` so real targets mean exactly what synthetic ones do; ``meta['reference']``
says which kind ('opaque', 'temporal-median', ...).

Limit worth knowing: a static camera sees a mirror's virtual surface in every frame, so a temporal median
keeps a persistent spike; pose changes (or an opaque reference) are what expose it.
"""

from __future__ import annotations

import dataclasses
from collections import deque
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from glaresim.errors import ConfigError, ReaderError
from glaresim.frame import Frame, Intrinsics, check_pose
from glaresim.labels import LabelConfig, compute_labels
from glaresim.real.kernels import median_mad_kernel, zbuffer_kernel

__all__ = [
    "ReferenceConfig",
    "label_frame",
    "reproject_depth",
    "temporal_reference",
    "with_reference",
]


@dataclass(frozen=True)
class ReferenceConfig:
    """How the temporal multi-frame reference is built."""

    radius: int = 5
    """Frames on each side of frame t in the window (window 2 radius + 1; truncated at the ends)."""
    min_observations: int = 3
    """Fewest valid samples (frame t's own included) for a reference value; fewer -> D* = 0 (unknown)."""
    max_spread_rel: float = 0.03
    """D* = 0 where the samples' median absolute deviation exceeds this fraction of their median."""
    use_poses: bool = True
    """Reproject neighbours with the frames' poses; False = static-camera mode (poses ignored)."""
    depth_min_m: float = 0.17
    """Samples below this are not valid (Table II range)."""
    depth_max_m: float = 10.0
    """Samples above this are not valid (Table II range)."""

    def __post_init__(self) -> None:
        if self.radius < 0 or self.min_observations < 1 or not self.max_spread_rel > 0:
            msg = (
                "ReferenceConfig needs radius >= 0, min_observations >= 1, max_spread_rel > 0, got "
                f"{self.radius}, {self.min_observations}, {self.max_spread_rel}"
            )
            key = "radius" if self.radius < 0 else "min_observations" if self.min_observations < 1 else "max_spread_rel"
            raise ConfigError(msg, key=key)


def reproject_depth(
    depth_m: np.ndarray,
    intrinsics: Intrinsics,
    T_world_from_source: np.ndarray,
    T_world_from_target: np.ndarray,
    target_intrinsics: Intrinsics | None = None,
) -> np.ndarray:
    """Forward-warp a depth image into another camera pose (nearest pixel, nearest surface wins).

    Args:
        depth_m: (H, W) float z-depth of the source camera, metres, 0 = invalid.
        intrinsics: of the source image.
        T_world_from_source, T_world_from_target: (4, 4) camera poses.
        target_intrinsics: of the target image; None = the source's.
    Returns:
        (Ht, Wt) float32 z-depth in the target optical frame, metres; 0 where nothing lands.
    """
    target = intrinsics if target_intrinsics is None else target_intrinsics
    depth_m = np.asarray(depth_m, dtype=np.float32)
    if depth_m.shape != intrinsics.shape:
        msg = f"depth_m must have shape {intrinsics.shape}, got {depth_m.shape}"
        raise ValueError(msg)
    T = np.linalg.inv(check_pose(T_world_from_target)) @ check_pose(T_world_from_source)  # T_target_from_source
    out = np.zeros(target.shape, dtype=np.float32)
    zbuffer_kernel(np.ascontiguousarray(depth_m), _k(intrinsics), np.ascontiguousarray(T), _k(target), out)
    return out


def _k(intrinsics: Intrinsics) -> np.ndarray:
    return np.array([intrinsics.fx_px, intrinsics.fy_px, intrinsics.cx_px, intrinsics.cy_px], dtype=np.float64)


def temporal_reference(
    frames: Sequence[Frame], index: int, config: ReferenceConfig = ReferenceConfig()
) -> np.ndarray:
    """D* of ``frames[index]``: the median of the window's depths at each pixel (paper Sec. IV-D).

    Args:
        frames: the window (all of one camera; ``frames[index]`` is frame t).
        index: position of frame t in ``frames``.
    Returns:
        (H, W) float32 reference depth in frame t's optical frame, metres, 0 = unknown.
    """
    if not 0 <= index < len(frames):
        msg = f"index must be in [0, {len(frames)}), got {index}"
        raise ValueError(msg)
    current = frames[index]
    stack = np.zeros((len(frames), *current.shape), dtype=np.float32)  # 0 = no sample
    for k, frame in enumerate(frames):
        depth = frame.depth_m
        moved = not np.allclose(frame.T_world_from_camera, current.T_world_from_camera)
        if k != index and config.use_poses and (moved or frame.intrinsics != current.intrinsics):
            depth = reproject_depth(
                depth, frame.intrinsics, frame.T_world_from_camera, current.T_world_from_camera, current.intrinsics
            )
        elif depth.shape != current.shape:
            msg = f"depth of shape {depth.shape} at window position {k} does not match frame t's {current.shape}"
            raise ReaderError(msg, path=frame.meta.get("source"), frame=frame.meta.get("frame_index"))
        ok = (depth >= config.depth_min_m) & (depth <= config.depth_max_m)
        stack[k][ok] = depth[ok]
    reference = np.zeros(current.shape, dtype=np.float32)
    # "temporally consistent multi-frame filtering" (Sec. IV-D): median of the samples, kept where their
    # median absolute deviation is within max_spread_rel of it
    median_mad_kernel(stack, config.min_observations, config.max_spread_rel, reference)
    return reference


def label_frame(
    frame: Frame, depth_ref_m: np.ndarray, kind: str, label_config: LabelConfig = LabelConfig(), **meta: object
) -> Frame:
    """``frame`` with ``depth_gt_m`` = D*, ``labels`` from ``compute_labels`` (eqs. 2-3) and
    ``meta['reference'] = kind`` (plus any further ``meta`` entries)."""
    depth_ref_m = np.asarray(depth_ref_m, dtype=np.float32)
    labels = compute_labels(frame.depth_m, depth_ref_m, label_config)
    return dataclasses.replace(
        frame, depth_gt_m=depth_ref_m, labels=labels, meta={**frame.meta, "reference": kind, **meta}
    )


def with_reference(
    frames: Iterable[Frame],
    mode: Literal["auto", "recording", "temporal"] = "auto",
    config: ReferenceConfig = ReferenceConfig(),
    label_config: LabelConfig = LabelConfig(),
) -> Iterator[Frame]:
    """Frames with a reference depth and labels attached, streaming (a window of 2 radius + 1 frames).

    Args:
        frames: from any reader, in recording order.
        mode: 'recording' uses each frame's own ``depth_gt_m`` (e.g. ClearGrasp's opaque scene; frames
            without one raise ReaderError); 'temporal' builds the multi-frame median; 'auto' uses the
            recording's reference where a frame has one and the temporal one otherwise.
    Yields:
        The frames, in order, with ``depth_gt_m``, ``labels`` and ``meta['reference']`` set.
    """
    if mode not in ("auto", "recording", "temporal"):
        msg = f"mode must be 'auto', 'recording' or 'temporal', got {mode!r}"
        raise ConfigError(msg, key="mode")
    window: deque[Frame] = deque()
    radius = config.radius

    def emit(position: int) -> Frame:
        frame = window[position]
        if mode != "temporal" and frame.depth_gt_m is not None:
            return label_frame(frame, frame.depth_gt_m, str(frame.meta.get("reference") or "recording"), label_config)
        if mode == "recording":
            msg = "the frame has no reference depth of the recording (depth_gt_m), which mode 'recording' needs"
            raise ReaderError(msg, path=frame.meta.get("source"), frame=frame.meta.get("frame_index"))
        ref = temporal_reference(list(window), position, config)
        pose = frame.T_world_from_camera
        moved = config.use_poses and any(not np.allclose(f.T_world_from_camera, pose) for f in window)
        return label_frame(
            frame,
            ref,
            "temporal-median",
            label_config,
            reference_mode="pose-compensated" if moved else "static",
            reference_window=len(window),
        )

    emitted = 0  # frames of the stream yielded so far
    first = 0  # stream index of window[0]
    for frame in frames:
        window.append(frame)
        # frame t = emitted can be finished once frames up to t + radius are in the window
        while emitted + radius < first + len(window):
            yield emit(emitted - first)
            emitted += 1
            if emitted - first > radius:
                window.popleft()
                first += 1
    while emitted < first + len(window):
        yield emit(emitted - first)
        emitted += 1
        if emitted - first > radius:
            window.popleft()
            first += 1
