"""An nvblox-style TSDF map backend: projective TSDF integration, decay, the 2-D slice, Nav2 inflation.

``TsdfCostmap`` has ``LocalCostmap``'s public surface (``update``, ``update_frame``, ``costs``, ``spec``,
``recenter``, ``step_forgetting``, ``prob`` / ``known`` / ``occupied``), so ``Fuser`` can run any method
through it. What it does per frame follows nvblox (../shared/NVBLOX.md has the rules from its source):

- **Integration** (``_tsdf_kernels.integrate_frame``): every voxel in the view is projected into the depth
  image with the z-depth, looks up its nearest pixel, and updates D, W by a weighted running average clipped
  to +-truncation, W capped at ``max_weight``; voxels in front of the surface beyond +tau carve (the raw
  d is fused, the result clipped). Voxels beyond ``max_integration_distance_m`` (camera z) are skipped.
- **RGF**: a pixel's update weight is nvblox's weight times R; a pixel with R <= tau_R only carves free
  space (``gated='carve'``, the default: nvblox's masked-pixel rule) or leaves the volume alone (``'skip'``).
- **Decay**: W <- 0.95 W every 0.2 s of the frames' clock (nvblox's 5 Hz decay), sparing the voxels the
  last integrated view updated; a voxel below ``decayed_weight_threshold`` becomes unknown again (W = 0,
  D = 0; nvblox keeps such a voxel at W = 1e-3 until its whole block is freed: far below ``min_weight``
  either way, so the slice is the same).
- **Slice**: per column, the minimum TSDF over the layers of the height band [z_min, z_max] (layers
  floor(z_min / voxel) .. floor(z_max / voxel)) with W >= ``min_weight``; inside where that D <= 0, a site
  where also |D| <= ``max_site_distance_m``; unknown where no voxel is observed. The inside columns (nvblox's
  slice gives them a distance <= 0, lethal in its Nav2 layer; ``TsdfConfig.obstacle`` = 'site' keeps the
  sites alone) are the obstacles of our Nav2 inflation (``inflate_cropped``), as in NVIDIA's binary-mode
  nvblox + Nav2 example.

Storage: a dense volume that scrolls with the robot, on the costmap's own lattice (columns are the cells
of ``GridSpec.centred``), holding only the band's layers (39 at 0.05 m): a ring buffer in x and y, so
scrolling moves no voxel. Why dense and not nvblox's sparse 8^3 blocks: the 12 m x 12 m x 39-layer band is
2.2 M voxels (18 MB of TSDF + weight), every projective update first needs the voxels of the view, and a
dense volume finds them per column in O(1) (the layers in view are an interval: each image bound is linear
in the layer index), with no hashing and no allocation per frame. Measured on the 848x480 synthetic
corridor (72 frames, one core, CPU time): an update takes 3.8 ms; with nothing in view (all columns culled)
0.83 ms, which bounds what sparse blocks could save per frame, since they too must visit every voxel in view
(2.5 ms with the frame's pose and an all-zero depth). Sparse 8^3 blocks would hold 561 of the window's
5580 band blocks there (2.3 MB instead of 18 MB): memory is what they save, and 18 MB is fixed and small.
``benchmarks/bench_costmap.py`` gives the time per step beside the grid's.

Units: metres; the TSDF is stored in metres (Open3D stores it divided by the truncation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from glaresim.config import CostmapConfig, TsdfConfig
from glaresim.costmap import _tsdf_kernels as tk
from glaresim.costmap.layer import inflate_cropped, update_inputs
from glaresim.errors import ConfigError
from glaresim.frame import Frame, Intrinsics, check_pose
from glaresim.grid import GridSpec

__all__ = ["TsdfConfig", "TsdfCostmap", "TsdfEvidence"]


@dataclass(frozen=True)
class TsdfEvidence:
    """What one frame did to the volume.

    Attributes:
        voxels_updated: number of voxel updates (the frame's projective integration).
        decays: decay steps applied before it (0 or more, from the frames' clock).
        voxels_freed: voxels whose decayed weight fell below the threshold.
    """

    voxels_updated: int
    decays: int
    voxels_freed: int


class TsdfCostmap:
    """A rolling local TSDF map (nvblox-style) with Nav2 costs; a drop-in for ``LocalCostmap``.

    Args:
        config: the shared costmap configuration (window, height band, tau_R, depth_min_m, inflation).
        confirm_frames: K consecutive frames in which an updated column passes the obstacle rule
            (``TsdfConfig.obstacle``) before it counts as an obstacle (the temporal baseline; default
            ``config.confirm_frames``).
        stride: accepted for ``LocalCostmap``'s signature; unused (every voxel in view looks up its own pixel).
        tsdf: the TSDF settings (None = ``config.tsdf``, which ``CostmapConfig`` carries so a config, the CLI and
            the pipeline can set them).

    Attributes:
        tsdf_m, weight: (n, n, nz) float32 volume in storage order (see ``volume``).
        layer0: index of the lowest stored layer (floor(z_min / voxel)).
    """

    def __init__(self, config: CostmapConfig = CostmapConfig(), confirm_frames: int | None = None,
                 stride: int = 1, tsdf: TsdfConfig | None = None) -> None:
        self.config = config
        self.tsdf_config = config.tsdf if tsdf is None else tsdf
        self.confirm_frames = int(config.confirm_frames if confirm_frames is None else confirm_frames)
        if self.confirm_frames < 1:
            msg = f"confirm_frames must be >= 1, got {self.confirm_frames}"
            raise ConfigError(msg, key="confirm_frames")
        self.stride = int(stride)
        res = config.resolution_m
        self.layer0 = math.floor(config.z_min_m / res + 1e-9)
        top = math.floor(config.z_max_m / res + 1e-9)
        nz = top - self.layer0 + 1
        n = config.cells
        self.tsdf_m = np.zeros((n, n, nz), dtype=np.float32)
        self.weight = np.zeros((n, n, nz), dtype=np.float32)
        self._stamp = np.zeros((n, n, nz), dtype=np.int32)
        self._col_seen = np.zeros((n, n), dtype=np.int32)
        self._slice = np.full((n, n), np.nan, dtype=np.float32)
        self._known = np.zeros((n, n), dtype=bool)
        self._site = np.zeros((n, n), dtype=bool)
        self._occupied = np.zeros((n, n), dtype=bool)
        self._streak = np.zeros((n, n), dtype=np.int32)
        self._gi0 = 0  # global lattice index of the window's column (0, 0)
        self._gj0 = 0
        self._frame_id = 0
        self._ones: np.ndarray | None = None
        self.spec: GridSpec | None = None
        self.last_timestamp_s: float | None = None
        """Timestamp of the last integrated frame."""
        self._next_decay_s: float | None = None
        self._decays = 0
        t = self.tsdf_config
        max_dist = config.mark_range_m if t.max_integration_distance_m is None else t.max_integration_distance_m
        self._max_dist = float(max_dist)
        self._modes = np.array([tk.WEIGHTING[t.weighting], tk.PIXEL[t.pixel], tk.GATED[t.gated],
                                int(t.weight_by_reliability), int(t.clip == "measurement")], dtype=np.int64)

    # --- window -------------------------------------------------------------------------------------
    def recenter(self, centre_xy_m: tuple[float, float]) -> GridSpec:
        """Move the window to the lattice-snapped square around ``centre_xy_m``; keep the overlapping columns.

        The volume is a ring buffer: only the storage rows and columns that enter the window are cleared.
        """
        new = GridSpec.centred((float(centre_xy_m[0]), float(centre_xy_m[1])), self.config)
        res = self.config.resolution_m
        gi, gj = round(new.origin_xy_m[0] / res), round(new.origin_xy_m[1] / res)
        if self.spec is not None:
            n = self.config.cells
            self._clear_entering(gi - self._gi0, gj - self._gj0, n)
        self._gi0, self._gj0 = gi, gj
        self.spec = new
        return new

    def _clear_entering(self, di: int, dj: int, n: int) -> None:
        if abs(di) >= n or abs(dj) >= n:
            rows, cols = np.arange(n), None
        else:
            # storage rows of the global rows that enter: old window [g0, g0 + n), new [g0 + di, g0 + di + n)
            entering = range(self._gi0 + n, self._gi0 + n + di) if di > 0 else range(self._gi0 + di, self._gi0)
            rows = np.array([g % n for g in entering], dtype=np.int64)
            entering = range(self._gj0 + n, self._gj0 + n + dj) if dj > 0 else range(self._gj0 + dj, self._gj0)
            cols = np.array([g % n for g in entering], dtype=np.int64)
        for a in (self.tsdf_m, self.weight, self._stamp, self._col_seen, self._streak, self._slice,
                  self._known, self._site, self._occupied):
            fill = np.nan if a is self._slice else 0
            if rows.size:
                a[rows] = fill
            if cols is not None and cols.size:
                a[:, cols] = fill

    def _storage_index(self) -> tuple[np.ndarray, np.ndarray]:
        n = self.config.cells
        return (np.arange(n) + self._gi0) % n, (np.arange(n) + self._gj0) % n

    def _local(self, a: np.ndarray) -> np.ndarray:
        ri, rj = self._storage_index()
        return a[ri][:, rj]

    def volume(self) -> tuple[np.ndarray, np.ndarray]:
        """(n, n, nz) float32 TSDF (metres) and weight in the window's order: [i, j, k] is local column (i, j)
        of ``spec``, layer ``layer0 + k``."""
        return self._local(self.tsdf_m), self._local(self.weight)

    def sample_points_m(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World x (n,), y (n,), z (nz,) of the voxels' sample points (centres or lattice points)."""
        if self.spec is None:
            msg = "the map has no window yet: update or recenter it first"
            raise ConfigError(msg, key="spec")
        res = self.config.resolution_m
        off = 0.5 if self.tsdf_config.sample == "centre" else 0.0
        n, nz = self.config.cells, self.tsdf_m.shape[2]
        xs = self.spec.origin_xy_m[0] + (np.arange(n) + off) * res
        ys = self.spec.origin_xy_m[1] + (np.arange(n) + off) * res
        zs = (self.layer0 + np.arange(nz) + off) * res
        return xs, ys, zs

    # --- the map's state, as LocalCostmap's -------------------------------------------------------
    @property
    def occupied(self) -> np.ndarray:
        """(X, Y) bool obstacles: the slice's sites (confirmed over ``confirm_frames``)."""
        return self._local(self._occupied)

    @property
    def known(self) -> np.ndarray:
        """(X, Y) bool: the column has an observed band voxel (W >= min_weight)."""
        return self._local(self._known)

    @property
    def prob(self) -> np.ndarray:
        """(X, Y) float32: 1 at obstacles, 0 elsewhere (a TSDF has no occupancy probability; ``slice_m`` is its
        2-D state)."""
        return self.occupied.astype(np.float32)

    @property
    def slice_m(self) -> np.ndarray:
        """(X, Y) float32 minimum TSDF over the band's observed voxels, metres; NaN where unknown."""
        return self._local(self._slice)

    # --- updates ------------------------------------------------------------------------------------
    def step_forgetting(self, timestamp_s: float | None) -> float:
        """The decay factor for a frame at ``timestamp_s`` (decay_factor ** the decay steps due since the last
        frame; 1 without a finite, increasing timestamp); records the time. The TSDF's counterpart of
        ``LocalCostmap.step_forgetting``'s lambda."""
        t = self.tsdf_config
        self._decays = 0
        if timestamp_s is None or not math.isfinite(timestamp_s):
            return 1.0
        ts = float(timestamp_s)
        steps = 0
        if self._next_decay_s is None:
            self._next_decay_s = ts + t.decay_period_s
        elif self.last_timestamp_s is not None and ts > self.last_timestamp_s and ts >= self._next_decay_s:
            steps = math.floor((ts - self._next_decay_s) / t.decay_period_s + 1e-9) + 1
            self._next_decay_s += steps * t.decay_period_s
        if self.last_timestamp_s is None or ts > self.last_timestamp_s:
            self.last_timestamp_s = ts
        self._decays = steps
        return t.decay_factor ** steps

    def update(self, depth_m: np.ndarray, intrinsics: Intrinsics, T_world_from_camera: np.ndarray,
               reliability: np.ndarray | None = None, *, follow: bool = True,
               timestamp_s: float | None = None) -> TsdfEvidence:
        """Integrate one depth image (decay first, when due; then the projective update; then the slice).

        Args:
            depth_m: (H, W) float32 z-depth, metres, 0 = invalid.
            T_world_from_camera: (4, 4) pose of the depth optical frame.
            reliability: (H, W) float32 R in [0, 1]: the weight factor, gated at tau_R (``TsdfConfig.gated``);
                None = 1 everywhere.
            follow: recentre the window on the camera's (x, y) first.
            timestamp_s: the frame's time, seconds (the decay clock).
        """
        depth_m, rel, use_rel, self._ones = update_inputs(depth_m, intrinsics, reliability, self._ones)
        T = check_pose(T_world_from_camera)
        if follow or self.spec is None:
            self.recenter((T[0, 3], T[1, 3]))
        c, t = self.config, self.tsdf_config
        factor = self.step_forgetting(timestamp_s)
        freed = 0
        decayed = factor < 1.0
        if decayed:  # spare what the last view updated (nvblox's exclusion of the last depth frame's view)
            freed = tk.decay_volume(self.tsdf_m, self.weight, self._stamp, self._col_seen, self._frame_id, factor,
                                    t.decayed_weight_threshold)
        self._frame_id += 1
        n = c.cells
        res = c.resolution_m
        off = 0.5 if t.sample == "centre" else 0.0
        R = T[:3, :3]
        T_cw = np.eye(4)
        T_cw[:3, :3] = R.T
        T_cw[:3, 3] = -R.T @ T[:3, 3]
        params = np.array([self.spec.origin_xy_m[0], self.spec.origin_xy_m[1], res, (self.layer0 + off) * res, off,
                           t.truncation_m, self._max_dist, math.inf if t.max_weight is None else t.max_weight,
                           float(np.float32(c.tau_r)), c.depth_min_m], dtype=np.float64)
        intr = np.array([intrinsics.fx_px, intrinsics.fy_px, intrinsics.cx_px, intrinsics.cy_px], dtype=np.float64)
        si0, sj0 = self._gi0 % n, self._gj0 % n
        count = tk.integrate_frame(depth_m, rel, use_rel, intr, T_cw, params, self._modes, si0, sj0, self.tsdf_m,
                                   self.weight, self._stamp, self._col_seen, self._frame_id)
        tk.slice_columns(self.tsdf_m, self.weight, t.min_weight, t.max_site_distance_m, t.obstacle == "inside",
                         self._col_seen, self._frame_id, decayed, self._slice, self._known, self._site,
                         self._streak, self.confirm_frames, self._occupied)
        return TsdfEvidence(int(count), self._decays if decayed else 0, int(freed))

    def update_frame(self, frame: Frame, reliability: np.ndarray | None = None, depth_m: np.ndarray | None = None,
                     *, follow: bool = True) -> TsdfEvidence:
        """``update`` from a Frame (``depth_m`` overrides the frame's depth; the frame's timestamp drives the
        decay clock)."""
        return self.update(frame.depth_m if depth_m is None else depth_m, frame.intrinsics,
                           frame.T_world_from_camera, reliability, follow=follow, timestamp_s=frame.timestamp_s)

    def costs(self) -> np.ndarray:
        """(X, Y) uint8 Nav2 costs: the slice's obstacles inflated (254/253/252 exp(-k (d - r_in))), 255 unknown."""
        ri, rj = self._storage_index()
        return inflate_cropped(self._occupied[ri][:, rj], self._known[ri][:, rj], self.config)
