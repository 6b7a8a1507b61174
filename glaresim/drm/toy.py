"""A synthetic data set where depth reliability is a known function of the input, for tests and demos.

Each frame is a level camera 0.5 m above a floor, facing a wall, with a box; depth is the exact z-depth
plus 0.3 % noise (well inside eq. 2's 2 % tolerance), with a few random holes. Frames of glare level L1
and L2 have a "mirror" patch on the floor, drawn in a bright bluish colour: there every pixel is either a
hole or a spike (the virtual surface behind the floor, 0.5-2 m too far), as a polished floor does to a
D435. So a pixel is unreliable exactly when its depth is 0 or it has the mirror colour. Items have the
layout of ``glaresim.dataset``'s torch items, targets from ``glaresim.labels.compute_labels``.
"""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset

from glaresim.labels import compute_labels

__all__ = ["MIRROR_RGB", "ToyGlareDataset"]

MIRROR_RGB = (0.92, 0.95, 1.0)
"""Colour of the mirror patch (RGB in [0, 1])."""

_LEVELS = ("L0", "L1", "L2")


class ToyGlareDataset(Dataset):
    """``n_frames`` synthetic items (dicts of tensors, see the module docstring), deterministic per seed.

    Args:
        n_frames: number of items.
        height, width: native resolution of every item, pixels.
        n_scenes: items are spread over this many scenes (``scene`` = 'toy<k>'), scene k has glare level
            L0/L1/L2 for k % 3 = 0/1/2.
        seed: same seed, same tensors.
    """

    def __init__(self, n_frames: int = 12, height: int = 120, width: int = 160, n_scenes: int = 6,
                 seed: int = 0) -> None:
        self.height, self.width = height, width
        self.items = [self._make(i, n_scenes, seed) for i in range(n_frames)]
        self.item_scenes = [it["scene"] for it in self.items]

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, index: int) -> dict:
        return dict(self.items[index])

    def _make(self, index: int, n_scenes: int, seed: int) -> dict:
        rng = np.random.default_rng([seed, index])
        h, w = self.height, self.width
        scene_k = index % n_scenes
        level = _LEVELS[scene_k % 3]
        fy = 0.55 * w
        cy = (h - 1) / 2.0
        cam_h_m = 0.5
        wall_m = rng.uniform(2.5, 6.0)
        v = np.arange(h, dtype=np.float64)[:, None] * np.ones((1, w))
        u = np.ones((h, 1)) * np.arange(w, dtype=np.float64)[None, :]
        below = v > cy + 1e-6
        floor_m = np.where(below, cam_h_m * fy / np.maximum(v - cy, 1e-6), np.inf)  # z = h fy / (v - cy)
        gt = np.minimum(floor_m, wall_m)
        is_floor = floor_m < wall_m
        rgb = np.zeros((h, w, 3))
        rgb[:] = rng.uniform(0.2, 0.6, 3)  # wall
        rgb[is_floor] = rng.uniform(0.3, 0.5, 3) * np.array([1.0, 0.85, 0.7])
        # a box on the floor
        bw, bh = int(w * rng.uniform(0.15, 0.3)), int(h * rng.uniform(0.2, 0.35))
        bu, bv = int(rng.integers(0, w - bw)), int(cy - bh // 3)
        box_m = rng.uniform(1.2, wall_m - 0.3)
        gt[bv:bv + bh, bu:bu + bw] = np.minimum(gt[bv:bv + bh, bu:bu + bw], box_m)
        box = np.zeros((h, w), dtype=bool)
        box[bv:bv + bh, bu:bu + bw] = gt[bv:bv + bh, bu:bu + bw] == box_m
        rgb[box] = rng.uniform(0.1, 0.9, 3)
        rgb += rng.normal(0.0, 0.03, rgb.shape)  # texture
        mirror = np.zeros((h, w), dtype=bool)
        if level != "L0":
            cu, cv = rng.uniform(0.2, 0.8) * w, rng.uniform(cy + 0.3 * (h - cy), h - 1)
            ru, rv = rng.uniform(0.12, 0.3) * w * (1 + (level == "L2")), rng.uniform(0.08, 0.15) * h
            mirror = is_floor & ~box & (((u - cu) / ru) ** 2 + ((v - cv) / rv) ** 2 < 1.0)
            rgb[mirror] = np.array(MIRROR_RGB) + rng.normal(0.0, 0.02, (int(mirror.sum()), 3))
        rgb = np.clip(rgb, 0.0, 1.0)

        def measure(r: np.random.Generator) -> np.ndarray:
            d = gt * (1.0 + r.normal(0.0, 0.003, gt.shape))
            holes = r.random((h, w)) < 0.02
            spike_m = r.uniform(0.5, 2.0)
            mirror_hole = mirror & (r.random((h, w)) < 0.5)
            d = np.where(mirror & ~mirror_hole, gt + spike_m, d)  # paper: large positive outliers
            d[holes | mirror_hole] = 0.0
            return d.astype(np.float32)

        depth = measure(rng)
        prev = measure(rng)
        delta = np.where((depth > 0) & (prev > 0), np.abs(depth - prev), 0.0).astype(np.float32)
        labels = compute_labels(depth, gt.astype(np.float32))
        valid = ~labels.hole

        def t(a: np.ndarray) -> torch.Tensor:
            return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))[None]

        return {
            "rgb": torch.from_numpy(np.ascontiguousarray(rgb.transpose(2, 0, 1), dtype=np.float32)),
            "depth_m": t(depth),
            "delta_depth_m": t(delta),
            "reliability_soft": t(labels.reliability_soft),
            "reliability_binary": t(labels.reliability_binary),
            "valid": t(valid),
            "scene": f"toy{scene_k}",
            "glare_level": level,
            "frame_id": f"toy{scene_k}/{index:06d}",
        }
