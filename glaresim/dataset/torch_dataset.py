"""A torch ``Dataset`` of DRM-Net inputs and targets read from a rendered dataset (docs/contracts.md).

Each item is a dict of float32 tensors at the chosen resolution (default 320x240, the paper's DRM input):
``rgb`` (3, H, W) in [0, 1]; ``depth_m`` (1, H, W), metres, 0 = invalid; ``delta_depth_m`` (1, H, W) =
|D_t - D_{t-1}| against the previous frame of the same sequence, 0 where either is invalid or for the
first frame; ``reliability_soft`` and ``reliability_binary`` (1, H, W) (paper eqs. 2-3); ``valid``
(1, H, W) = 1 where the measured depth is valid (not a hole); plus ``scene`` (str), ``glare_level``
(str, '' when unknown) and ``frame_id`` (str).

Depth, the depth difference, targets and the validity mask are resized with centred nearest-neighbour
sampling (cv2.INTER_NEAREST_EXACT), so no output pixel blends a valid depth with an invalid one and each
target stays paired with the depth it was computed from; RGB uses area averaging when shrinking and
bilinear interpolation when enlarging.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from glaresim.dataset.reader import DatasetReader
from glaresim.errors import ConfigError, DatasetError
from glaresim.frame import Frame

__all__ = ["DRM_INPUT_SIZE", "DRMDataset", "delta_depth_m", "resize_nearest", "resize_rgb"]

DRM_INPUT_SIZE = (320, 240)
"""(width, height) of DRM-Net's input (paper Table I)."""


def resize_nearest(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Centred nearest-neighbour resize of an (H, W) array to ``size`` = (width, height)."""
    if image.shape[1] == size[0] and image.shape[0] == size[1]:
        return image
    return cv2.resize(image, size, interpolation=cv2.INTER_NEAREST_EXACT)


def resize_rgb(rgb: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H, W, 3) uint8 -> (height, width, 3) float32 in [0, 1]: area when shrinking, bilinear otherwise."""
    img = rgb.astype(np.float32) / np.float32(255.0)
    h, w = rgb.shape[:2]
    if (w, h) == tuple(size):
        return img
    shrink = size[0] <= w and size[1] <= h
    return cv2.resize(img, size, interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)


def delta_depth_m(depth_m: np.ndarray, previous_depth_m: np.ndarray | None) -> np.ndarray:
    """|D_t - D_{t-1}| in metres, (H, W) float32; 0 where either depth is invalid or there is no previous."""
    if previous_depth_m is None:
        return np.zeros_like(depth_m, dtype=np.float32)
    if previous_depth_m.shape != depth_m.shape:
        msg = f"previous depth must have shape {depth_m.shape}, got {previous_depth_m.shape}"
        raise ValueError(msg)
    both = (depth_m > 0) & (previous_depth_m > 0)
    return np.where(both, np.abs(depth_m - previous_depth_m), 0.0).astype(np.float32)


class DRMDataset(Dataset):
    """DRM-Net training items from a dataset folder (see the module docstring for the item layout).

    Args:
        source: a dataset folder or an open ``DatasetReader``.
        size: (width, height) of the items; None keeps the native resolution.
        check_checksums: verify each file's sha256 before decoding (DatasetError on damage).
        cache: keep every decoded item in memory after its first read (about 2.5 MB per item at
            320x240), so later epochs skip the EXR decode; items are shared, callers must not modify them
            in place (``glaresim.drm.train`` builds new tensors).
    """

    def __init__(self, source: str | Path | DatasetReader, size: tuple[int, int] | None = DRM_INPUT_SIZE, *,
                 check_checksums: bool = True, cache: bool = False) -> None:
        self.reader = source if isinstance(source, DatasetReader) else DatasetReader(
            source, check_checksums=check_checksums)
        if size is not None and (len(size) != 2 or min(size) < 1):
            msg = f"size must be (width, height) with positive entries, got {size}"
            raise ConfigError(msg, key="size")
        self.size = None if size is None else (int(size[0]), int(size[1]))
        self._cache: dict[int, dict[str, Any]] | None = {} if cache else None

    def __len__(self) -> int:
        return len(self.reader)

    def __getitem__(self, index: int) -> dict[str, Any]:
        if self._cache is not None and int(index) in self._cache:
            return self._cache[int(index)]
        item = self._read(int(index))
        if self._cache is not None:
            self._cache[int(index)] = item
        return item

    def _read(self, index: int) -> dict[str, Any]:
        rec = self.reader.record(index)
        frame = self.reader.frame(rec.frame_id)
        prev_id = self.reader.previous(rec.frame_id)
        prev = self.reader.frame(prev_id).depth_m if prev_id is not None else None
        return frame_to_item(frame, prev, self.size, frame_id=rec.frame_id, path=self.reader.path(rec.frame_id))


def frame_to_item(frame: Frame, previous_depth_m: np.ndarray | None, size: tuple[int, int] | None, *,
                  frame_id: str, path: Path | None = None) -> dict[str, Any]:
    """One DRM item from a frame (and the previous frame's depth); see the module docstring."""
    if frame.rgb is None or frame.labels is None:
        what = "rgb" if frame.rgb is None else "labels"
        msg = f"frame has no {what}; DRM training items need RGB and reliability targets"
        raise DatasetError(msg, path=path, frame=frame_id)
    h, w = frame.shape
    out_size = (w, h) if size is None else size
    delta = delta_depth_m(frame.depth_m, previous_depth_m)
    valid = (~frame.labels.hole).astype(np.float32)
    planes = {
        "depth_m": frame.depth_m,
        "delta_depth_m": delta,
        "reliability_soft": frame.labels.reliability_soft,
        "reliability_binary": frame.labels.reliability_binary,
        "valid": valid,
    }
    item: dict[str, Any] = {
        "rgb": torch.from_numpy(np.ascontiguousarray(resize_rgb(frame.rgb, out_size).transpose(2, 0, 1))),
    }
    for name, plane in planes.items():
        small = resize_nearest(np.ascontiguousarray(plane, dtype=np.float32), out_size)
        item[name] = torch.from_numpy(np.ascontiguousarray(small, dtype=np.float32))[None]
    meta = frame.meta
    item["scene"] = str(meta.get("scene", ""))
    item["glare_level"] = str(meta.get("glare_level") or "")
    item["frame_id"] = frame_id
    return item
