"""A scripted stand-in for an emulated L2 corridor: analytic depth plus mirror-floor glare corruption.

Until the emulator and scene issues land, this gives the costmap a sequence with known geometry. The
corridor (world frame, floor z = 0): walls at y = +-``half_width_m``, an end wall at ``end_x_m``, a ceiling,
and one box obstacle. Exact z-depth comes from ray-plane / ray-box intersections per pixel. Corruption of
the polished floor (not physics; a model of its symptoms, paper Sec. "Glare-Corruption Model"):

- glare spots (fixed floor discs, lamp reflections): each floor pixel inside one is a hole with
  probability ``p_hole`` or a spike with probability ``p_spike``, in blocks of ``block_px`` pixels that
  share one wrong depth factor (so a small median filter cannot remove them). Half the spikes are mirror
  matches (depth x U(1.3, 2.5): the virtual surface behind the floor), half are mismatches
  (depth x U(0.45, 0.85): a return above the floor, inside the height band: a phantom obstacle);
- the rest of the polished floor has holes with probability ``p_hole_floor``;
- every valid depth gets Gaussian noise of sigma = noise_a + noise_b d^2 metres.

Reliability sources for tests: ``oracle_reliability`` (the soft target of paper eq. (3) against the exact
depth) and ``NoisyReliability`` (the oracle plus Gaussian noise: a stand-in for an imperfect DRM-Net).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from glaresim.config import CostmapConfig, SensorConfig
from glaresim.errors import ConfigError
from glaresim.frame import Frame, Intrinsics, robot_camera_pose
from glaresim.grid import GridSpec
from glaresim.labels import compute_labels

__all__ = [
    "CorridorSpec",
    "NoisyReliability",
    "corridor_depth",
    "corridor_frames",
    "corridor_ground_truth",
    "oracle_reliability",
]


@dataclass(frozen=True)
class CorridorSpec:
    """Geometry, trajectory and glare model of the synthetic corridor."""

    half_width_m: float = 1.0
    """Walls at y = +-half_width_m."""
    end_x_m: float = 8.0
    """End wall at x = end_x_m."""
    ceiling_m: float = 2.6
    """Ceiling height."""
    box_min_m: tuple[float, float, float] = (4.6, 0.35, 0.0)
    """Box obstacle, lower corner (x, y, z)."""
    box_max_m: tuple[float, float, float] = (5.0, 0.75, 0.5)
    """Box obstacle, upper corner."""
    camera_height_m: float = 0.35
    """Camera height above the floor."""
    pitch_down_deg: float = 10.0
    """Camera pitch below the horizon."""
    start_x_m: float = 0.0
    """Robot x at the first frame (y = 0, yaw 0)."""
    step_m: float = 0.05
    """Forward motion per frame."""
    fps: float = 30.0
    """Frame rate (timestamps)."""
    polished_x_m: tuple[float, float] = (1.0, 7.5)
    """x range of the polished floor."""
    glare_spots_m: tuple[tuple[float, float, float], ...] = ((2.2, 0.3, 0.45), (3.4, -0.4, 0.5), (5.8, 0.1, 0.5))
    """Glare spots on the floor: (x, y, radius)."""
    p_hole: float = 0.35
    """Probability that a glare-spot block is a hole."""
    p_spike: float = 0.45
    """Probability that a glare-spot block is a spike."""
    p_hole_floor: float = 0.08
    """Probability of a hole elsewhere on the polished floor."""
    block_px: int = 6
    """Corruption block size, pixels."""
    noise_a_m: float = 0.002
    """Depth noise sigma, constant part, metres."""
    noise_b_per_m: float = 0.001
    """Depth noise sigma, quadratic part (sigma += b d^2)."""


def corridor_depth(intrinsics: Intrinsics, T_world_from_camera: np.ndarray, spec: CorridorSpec = CorridorSpec()
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact z-depth of the corridor and which pixels see the floor.

    Returns:
        depth_m (H, W) float32 (0 where the ray hits nothing), floor (H, W) bool, floor_xy (H, W, 2)
        float64 world (x, y) of each pixel's hit point.
    """
    T = np.asarray(T_world_from_camera, dtype=np.float64)
    rays = intrinsics.ray_directions().astype(np.float64)  # z = 1, so t is the z-depth
    d = rays @ T[:3, :3].T
    c = T[:3, 3]
    inf = np.inf
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = np.where(d[..., 2] < 0, -c[2] / d[..., 2], inf)
        t_ceil = np.where(d[..., 2] > 0, (spec.ceiling_m - c[2]) / d[..., 2], inf)
        t_wall_l = np.where(d[..., 1] > 0, (spec.half_width_m - c[1]) / d[..., 1], inf)
        t_wall_r = np.where(d[..., 1] < 0, (-spec.half_width_m - c[1]) / d[..., 1], inf)
        t_end = np.where(d[..., 0] > 0, (spec.end_x_m - c[0]) / d[..., 0], inf)
        lo = (np.asarray(spec.box_min_m) - c) / d
        hi = (np.asarray(spec.box_max_m) - c) / d
    t_near = np.nanmax(np.minimum(lo, hi), axis=-1)
    t_far = np.nanmin(np.maximum(lo, hi), axis=-1)
    t_box = np.where((t_near <= t_far) & (t_far > 0), np.maximum(t_near, 0.0), inf)
    stack = np.stack([t_floor, t_ceil, t_wall_l, t_wall_r, t_end, t_box], axis=-1)
    t = stack.min(axis=-1)
    hit = np.isfinite(t)
    floor = hit & (stack.argmin(axis=-1) == 0)
    xy = c[:2] + d[..., :2] * np.where(hit, t, 0.0)[..., None]
    return np.where(hit, t, 0.0).astype(np.float32), floor, xy


def corridor_frames(n_frames: int = 40, intrinsics: Intrinsics | None = None, spec: CorridorSpec = CorridorSpec(),
                    seed: int = 0, glare: bool = True) -> list[Frame]:
    """The corridor sequence: robot driving along +x; frames carry depth_gt_m and labels.

    Args:
        intrinsics: default the D435 at 848x480.
        glare: False gives clean (noisy but uncorrupted) depth: the L0 counterpart.
    """
    if intrinsics is None:
        s = SensorConfig()
        intrinsics = Intrinsics.from_hfov(s.width, s.height, s.hfov_deg)
    rng = np.random.default_rng(seed)
    h, w = intrinsics.shape
    b = spec.block_px
    frames = []
    for k in range(n_frames):
        T = robot_camera_pose(spec.start_x_m + k * spec.step_m, 0.0, spec.camera_height_m, spec.pitch_down_deg)
        gt, floor, xy = corridor_depth(intrinsics, T, spec)
        sigma = spec.noise_a_m + spec.noise_b_per_m * gt.astype(np.float64) ** 2
        depth = gt + rng.normal(0.0, 1.0, gt.shape) * sigma
        depth = np.where(gt > 0, depth, 0.0)
        if glare:
            polished = floor & (xy[..., 0] >= spec.polished_x_m[0]) & (xy[..., 0] <= spec.polished_x_m[1])
            in_spot = np.zeros_like(floor)
            for sx, sy, sr in spec.glare_spots_m:
                in_spot |= (xy[..., 0] - sx) ** 2 + (xy[..., 1] - sy) ** 2 <= sr * sr
            in_spot &= polished
            nb = (-(-h // b), -(-w // b))
            u = rng.random(nb)
            kind = np.repeat(np.repeat(u, b, 0), b, 1)[:h, :w]
            mirror = np.repeat(np.repeat(rng.random(nb) < 0.5, b, 0), b, 1)[:h, :w]
            f_far = np.repeat(np.repeat(rng.uniform(1.3, 2.5, nb), b, 0), b, 1)[:h, :w]
            f_near = np.repeat(np.repeat(rng.uniform(0.45, 0.85, nb), b, 0), b, 1)[:h, :w]
            hole = in_spot & (kind < spec.p_hole)
            spike = in_spot & (kind >= spec.p_hole) & (kind < spec.p_hole + spec.p_spike)
            depth = np.where(spike, gt * np.where(mirror, f_far, f_near), depth)
            depth = np.where(hole, 0.0, depth)
            depth = np.where(polished & ~in_spot & (rng.random((h, w)) < spec.p_hole_floor), 0.0, depth)
        depth = np.clip(depth, 0.0, None).astype(np.float32)
        labels = compute_labels(depth, gt)
        frames.append(Frame(depth_m=depth, intrinsics=intrinsics, T_world_from_camera=T, timestamp_s=k / spec.fps,
                            depth_gt_m=gt, labels=labels,
                            meta={"scene": "synthetic_corridor", "glare_level": "L2" if glare else "L0",
                                  "frame_index": k, "seed": seed, "source": "glaresim.costmap.synthetic"}))
    return frames


def corridor_ground_truth(spec: CorridorSpec = CorridorSpec(), config: CostmapConfig = CostmapConfig()
                          ) -> tuple[GridSpec, np.ndarray, np.ndarray]:
    """Geometry-based ground truth of the corridor on a fixed world grid.

    Returns:
        grid, occupied (cells whose column meets a wall or the box in the height band; the cell test is
        on cell extents, so a wall plane on a cell edge occupies the cells on both sides), and
        interior (cells strictly between the walls and before the end wall: the floor a robot may use).
    """
    res = config.resolution_m
    grid = GridSpec.covering((spec.start_x_m - 1.0, -spec.half_width_m - 0.5),
                             (spec.end_x_m + 0.5, spec.half_width_m + 0.5), res)
    x0 = grid.origin_xy_m[0] + np.arange(grid.shape[0])[:, None] * res
    y0 = grid.origin_xy_m[1] + np.arange(grid.shape[1])[None, :] * res
    x1, y1 = x0 + res, y0 + res
    eps = 1e-9
    wall_l = (y0 <= spec.half_width_m + eps) & (y1 >= spec.half_width_m - eps)
    wall_r = (y0 <= -spec.half_width_m + eps) & (y1 >= -spec.half_width_m - eps)
    end = (x0 <= spec.end_x_m + eps) & (x1 >= spec.end_x_m - eps) & (np.abs(y0 + res / 2) <= spec.half_width_m)
    bx0, by0, bz0 = spec.box_min_m
    bx1, by1, bz1 = spec.box_max_m
    band_hit = bz0 <= config.z_max_m and bz1 >= config.z_min_m
    box = (x0 < bx1) & (x1 > bx0) & (y0 < by1) & (y1 > by0) & band_hit
    occupied = wall_l | wall_r | end | box
    interior = (y0 > -spec.half_width_m) & (y1 < spec.half_width_m) & (x1 < spec.end_x_m) & ~box
    return grid, occupied, interior


def oracle_reliability(frame: Frame) -> np.ndarray:
    """The soft reliability target of paper eq. (3) against the frame's exact depth: (H, W) float32."""
    if frame.labels is not None:
        return frame.labels.reliability_soft
    if frame.depth_gt_m is None:
        msg = "oracle_reliability needs frame.labels or frame.depth_gt_m"
        raise ConfigError(msg, key="depth_gt_m", frame=frame.meta.get("frame_index"))
    return compute_labels(frame.depth_m, frame.depth_gt_m).reliability_soft


class NoisyReliability:
    """The oracle plus Gaussian noise, clipped to [0, 1] (a stand-in for an imperfect DRM-Net).

    Args:
        noise: standard deviation of the added noise.
        seed: for the noise generator.
    """

    def __init__(self, noise: float = 0.15, seed: int = 0) -> None:
        self.noise = float(noise)
        self._rng = np.random.default_rng(seed)

    def __call__(self, frame: Frame) -> np.ndarray:
        """(H, W) float32 R in [0, 1]."""
        r = oracle_reliability(frame) + self._rng.normal(0.0, self.noise, frame.shape)
        return np.clip(r, 0.0, 1.0).astype(np.float32)
