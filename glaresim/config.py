"""Configs whose defaults are the paper's Tables II and III and the public D435 figures.

All configs are frozen dataclasses; each field's docstring-comment says its unit and source. Presets are
data: pass a modified copy with ``dataclasses.replace``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from glaresim.errors import ConfigError

__all__ = ["TAU_R_PAPER", "TOL", "TSDF_WEIGHTINGS", "CostmapConfig", "SensorConfig", "TsdfConfig"]


@dataclass(frozen=True)
class SensorConfig:
    """An Intel RealSense D435 as the emulator models it (public figures, ../shared/DESIGN.md).

    Positions are in the left-IR optical frame (x right, y down, z forward), metres. The left IR camera is
    the depth frame.
    """

    width: int = 848
    """Depth/IR image width in pixels (Table II: 848x480)."""
    height: int = 480
    """Depth/IR image height in pixels."""
    fps: float = 30.0
    """Frame rate, frames per second (Table II)."""
    hfov_deg: float = 2.0 * math.degrees(math.atan(424.0 / 430.14))
    """Depth horizontal field of view in degrees: a real unit's fx = 430.14 px at 848x480 (~89.2 deg)."""
    baseline_m: float = 0.050
    """IR stereo baseline; the right IR camera sits at +baseline_m along x."""
    depth_min_m: float = 0.17
    """Shortest reported depth (Table II; ~fx*B/126 at 848x480)."""
    depth_max_m: float = 10.0
    """Longest reported depth (Table II)."""
    rgb_offset_m: tuple[float, float, float] = (-0.015, 0.0, 0.0)
    """RGB camera centre in the left-IR frame (a real unit: depth-to-colour translation ~14.3 mm)."""
    rgb_hfov_deg: float = 69.0
    """RGB horizontal field of view in degrees."""
    projector_offset_m: tuple[float, float, float] = (0.029, 0.0, 0.0)
    """IR projector centre in the left-IR frame (between the IR cameras, ~29 mm from the left one)."""
    projector_fov_deg: tuple[float, float] = (86.0, 57.0)
    """Projector field (horizontal, vertical) in degrees."""
    projector_dots: int = 5000
    """Number of projector dots (one VCSEL, ~5000 dots)."""
    depth_units_m: float = 0.001
    """Metres per raw depth unit on disk (uint16 z16)."""

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            msg = f"SensorConfig width/height must be positive, got {self.width}x{self.height}"
            raise ConfigError(msg, key="width")
        if not 0.0 < self.depth_min_m < self.depth_max_m:
            msg = f"SensorConfig needs 0 < depth_min_m < depth_max_m, got {self.depth_min_m}, {self.depth_max_m}"
            raise ConfigError(msg, key="depth_min_m")
        if not 0.0 < self.hfov_deg < 180.0:
            msg = f"SensorConfig hfov_deg must be in (0, 180), got {self.hfov_deg}"
            raise ConfigError(msg, key="hfov_deg")

    @property
    def fx_px(self) -> float:
        """Depth focal length in pixels at this width."""
        return 0.5 * self.width / math.tan(math.radians(self.hfov_deg) / 2.0)


TAU_R_PAPER = 0.3
"""Table II's reliability gate on DRM-Net's raw R: ``CostmapConfig.paper()``'s tau_R, and the threshold of the
F1 figures that DRM evaluations report (R <= 0.3 = unreliable), so they stay comparable across model cards.
RGF's default gate (``CostmapConfig.tau_r``) applies to the correct-match probability instead."""


TSDF_WEIGHTINGS = ("constant", "constant_dropoff", "inverse_square", "inverse_square_dropoff",
                   "inverse_square_tsdf_distance_penalty", "linear_with_max")
"""nvblox's TSDF weighting modes by name (``TsdfConfig.weighting``); ``glaresim.costmap._tsdf_kernels.WEIGHTING``
gives each its kernel code (a test keeps the two the same)."""


@dataclass(frozen=True)
class TsdfConfig:
    """Settings of the TSDF backend (nvblox's, with the paper's Table II values); the voxel is the costmap's
    cell (``CostmapConfig.resolution_m``, 0.05 m) and the height band is ``CostmapConfig.z_min_m`` /
    ``z_max_m``."""

    truncation_m: float = 0.15
    """Truncation distance tau, metres (paper Table II: 0.15 m = 3 voxels; nvblox core: 4 voxels)."""
    max_weight: float | None = 5.0
    """Cap on a voxel's accumulated weight (nvblox: 5); None = no cap (Open3D)."""
    weighting: str = "inverse_square_tsdf_distance_penalty"
    """nvblox's weighting mode (``TSDF_WEIGHTINGS``): 'constant', 'constant_dropoff', 'inverse_square',
    'inverse_square_dropoff', 'inverse_square_tsdf_distance_penalty' (the RealSense example's) or
    'linear_with_max'."""
    max_integration_distance_m: float | None = None
    """Voxels farther than this camera z are not updated; None = ``CostmapConfig.mark_range_m`` (5 m, as the
    RealSense example's max_integration_distance); ``math.inf`` = no limit."""
    decay_factor: float = 0.95
    """TSDF decay: weights are multiplied by this every ``decay_period_s`` (nvblox: 0.95 at 5 Hz); 1 = off."""
    decay_period_s: float = 0.2
    """Seconds of the frames' clock between two decays (nvblox's ROS node: 5 Hz)."""
    decayed_weight_threshold: float = 1e-3
    """A decayed voxel whose weight falls below this is unknown again (W = 0, D = 0)."""
    min_weight: float = 0.1
    """A voxel counts as observed in the slice when W >= this (nvblox's esdf min_weight, ROS: 0.1). With the
    distance penalty a carve weighs 0.1 / z^2, so free space z metres away needs about z^2 frames to become
    known (a surface within tau: 1 / z^2, one frame up to 3.16 m): the TSDF's free space fills in slower than
    the grid's (DRM+RGF FSR 0.83 / 0.76 / 0.72 at L0 / L1 / L2 against the grid's 0.90 / 0.89 / 0.95 on 3
    held-out corridors per level, 10 frames)."""
    max_site_distance_m: float = 0.1
    """A column is a site (an obstacle) when its minimum TSDF D <= 0 and |D| <= this (ROS: 2 voxels)."""
    obstacle: str = "inside"
    """Which observed columns are obstacles. 'inside' (default): every column whose minimum TSDF D <= 0. nvblox
    marks such a column ``is_inside`` (``markSitesInSliceKernel``) and its slice publishes a distance <= 0 there,
    which the nvblox_nav2 layer makes lethal (254): the sites seed the distance transform, they are not the
    only lethal cells. 'site': only the sites, D <= 0 and |D| <= ``max_site_distance_m``: a wall seen at a
    grazing angle has column minima below -0.1 m (the z-depth difference grows as 1 / sin of the angle), and on
    the synthetic L2 corridor (40 frames, 424x240) naive fusion's OR fell from 1.000 to 0.720 with 'site'."""
    gated: str = "carve"
    """What a pixel with R <= tau_R does: 'carve' (default: only free-space updates beyond +tau, nvblox's
    masked-pixel rule) or 'skip' (nothing, like the grid's gate). On 3 held-out corridors per level (424x240,
    10 frames 0.2 s apart, DRM-Net v3.1) 'carve' gave DRM+RGF FOR 0.035 / 0.044 / 0.025 (L0 / L1 / L2) against
    0.037 / 0.053 / 0.033 and FSR 0.827 / 0.763 / 0.722 against 0.780 / 0.726 / 0.628, at the same obstacle
    recall (OR 0.969 / 0.716 / 0.674 against 0.974 / 0.717 / 0.674, glass included): a gated pixel still
    vouches for the space more than tau in front of its reading, so free space is observed sooner and phantoms
    an earlier frame put there are carved; a wall in front of a gated reading loses little, as a carve weighs
    0.1 / z^2 (the distance penalty) against the wall's accumulated 1 / z^2 per frame. Over the reproduction's
    20 held-out sequences per level (docs/costmap.md) the same: FOR 0.032 / 0.041 / 0.029 against 0.035 / 0.045 /
    0.034, FSR 0.750 / 0.725 / 0.686 against 0.685 / 0.657 / 0.579, OR without glass 0.940 / 0.921 / 0.905 against
    0.941 / 0.921 / 0.908."""
    weight_by_reliability: bool = True
    """A gated-in pixel's weight is nvblox's weight x R (issue 45's rule; False: x 1, R only gates, as the grid's
    'gate' rule). Over the reproduction's 20 held-out sequences per level (docs/costmap.md), False gave DRM+RGF
    OR without glass 0.954 / 0.951 / 0.936 against True's 0.940 / 0.921 / 0.905 (naive's 0.988 / 0.990 / 0.991)
    at FOR 0.045 / 0.055 / 0.042 against 0.032 / 0.041 / 0.029 (validity gating's 0.056 / 0.068 / 0.066)."""
    sample: str = "centre"
    """Where a voxel is sampled: 'centre' (nvblox: (index + 0.5) x voxel) or 'lattice' (Open3D: index x voxel)."""
    pixel: str = "nearest"
    """Pixel of a projected voxel: 'nearest' (nvblox) or 'floor' (Open3D: floor(u), floor(v), 0 <= u <= W - 1)."""
    clip: str = "result"
    """'result': the raw d is fused and the result clipped to +-tau (nvblox); 'measurement': d is clipped to
    tau first (Open3D)."""

    def __post_init__(self) -> None:
        choices = {"weighting": TSDF_WEIGHTINGS, "gated": ("skip", "carve"), "pixel": ("nearest", "floor"),
                   "obstacle": ("site", "inside"), "sample": ("centre", "lattice"),
                   "clip": ("result", "measurement")}
        for key, allowed in choices.items():
            if getattr(self, key) not in allowed:
                msg = f"TsdfConfig.{key} must be one of {', '.join(allowed)}, got {getattr(self, key)!r}"
                raise ConfigError(msg, key=key)
        positive = {"truncation_m": self.truncation_m, "decay_period_s": self.decay_period_s,
                    "max_site_distance_m": self.max_site_distance_m}
        if self.max_weight is not None:
            positive["max_weight"] = self.max_weight
        if self.max_integration_distance_m is not None:
            positive["max_integration_distance_m"] = self.max_integration_distance_m
        for key, value in positive.items():
            if not value > 0.0:
                msg = f"TsdfConfig.{key} must be positive, got {value}"
                raise ConfigError(msg, key=key)
        if not 0.0 < self.decay_factor <= 1.0:
            msg = f"TsdfConfig.decay_factor must be in (0, 1], got {self.decay_factor}"
            raise ConfigError(msg, key="decay_factor")
        if self.min_weight < 0.0 or self.decayed_weight_threshold < 0.0:
            msg = (f"TsdfConfig.min_weight and decayed_weight_threshold must be >= 0, got {self.min_weight}, "
                   f"{self.decayed_weight_threshold}")
            raise ConfigError(msg, key="min_weight")


@dataclass(frozen=True)
class CostmapConfig:
    """The costmap configuration shared by every method (paper Tables II and III, Nav2 conventions)."""

    resolution_m: float = 0.05
    """Cell size in metres (Table III)."""
    size_m: float = 12.0
    """Side of the square local map that follows the robot, metres (Table II: 12 m x 12 m)."""
    z_min_m: float = 0.1
    """Lower edge of the obstacle height band, metres above the floor (Table III)."""
    z_max_m: float = 2.0
    """Upper edge of the obstacle height band, metres (Table III)."""
    mark_range_m: float = 5.0
    """Points further than this from the camera (horizontally) mark nothing (Table III)."""
    clear_range_m: float = 5.0
    """Rays clear free space out to this range (Table III)."""
    depth_min_m: float = 0.17
    """Shortest trusted depth (Table II)."""
    depth_max_m: float = 10.0
    """Longest trusted depth (Table II)."""
    inflation_radius_m: float = 0.55
    """Nav2 inflation radius (Table III, Nav2 default)."""
    inscribed_radius_m: float = 0.22
    """Robot (footprint) radius: cells within it of an obstacle cost 253 (Nav2 robot_radius default)."""
    cost_scaling_factor: float = 10.0
    """Nav2 cost_scaling_factor k in 252 exp(-k (d - r_inscribed))."""
    t_on: float = 0.7
    """Hysteresis: a free cell turns occupied when p >= t_on (Table III)."""
    t_off: float = 0.5
    """Hysteresis: an occupied cell turns free when p < t_off (Table III)."""
    forgetting: float = 0.85
    """lambda of paper eq. (1): weight of the previous occupancy."""
    tau_r: float = 0.55
    """Reliability gate tau_R: points with R <= tau_r give no evidence, neither obstacle nor free. Table II
    gives 0.3 for the paper's R; here R is the correct-match probability (``match_noise_px``), which is >= the
    raw R, and 0.55 is the gate at which DRM+RGF with the shipped DRM-Net v3.1 keeps naive fusion's obstacles
    (OR within 0.05) at validity gating's FOR or below on 10 held-out sequences per level
    (benchmarks/bench_rgf.py; 0.45, chosen so for v3, gave v3.1 FOR 0.091 / 0.104 at L0 / L1 against gating's
    0.082 / 0.093; 0.3 gave v3 FOR 0.11 / 0.12 / 0.11). ``CostmapConfig.paper()`` keeps 0.3."""
    confirm_frames: int = 1
    """K consecutive reliable confirmations before a cell may be inserted (1 = off)."""
    update_rule: str = "gate"
    """How a point's weight w = R enters the update (``glaresim.costmap.kernels.RULES``). 'gate' (default):
    Algorithm 1's gate, then w = 1: R decides whether a pixel counts, not how much (on the held-out corridors
    it kept more obstacles than 'rate' at the same FOR: OR 0.905 / 0.737 / 0.752 against 0.884 / 0.705 /
    0.730, FOR 0.040 / 0.048 / 0.031 against 0.030 / 0.036 / 0.025 at tau_R 0.3 on R). 'rate': w scales the
    update's time constant, p <- obs + (p - obs) lambda_dt**w (evidence of R = 0.5 moves p half as fast;
    any gated-in evidence converges to obs). 'eq1': the paper's eq. (1) literally, p <- lambda_dt p +
    (1 - lambda_dt) w obs (a cell converges to the mean R of its points, so a wall seen at R 0.68 never
    reaches t_on 0.7). All three are eq. (1) when w = 1 (naive fusion)."""
    match_noise_px: float | None = 0.13
    """Sub-pixel disparity noise (RMS, pixels of the depth image) of a correct match. Set, RGF uses R as the
    probability of a correct match, ``glaresim.costmap.match_reliability``: min(1, R / c(D)) with c(D) the
    share of correct matches within DRM-Net's 2 % tolerance at depth D (a far wall's correct pixels read R ~
    c(D) and would otherwise be gated for range noise alone: obstacle recall beyond 4 m was 0.3 against naive
    fusion's 0.9). 0.13 px is the robust sigma of the disparity error of correct matches (|D - D*| < 10 %)
    measured on revision-3 held-out corridors at 424x240 beyond 2.5 m (0.13-0.20 px at 848x480); it predicts
    the measured share within 2 %, 0.63 at 2-2.5 m and 0.27 at 4.5-5 m. None = R as the source gives it."""
    stereo_baseline_m: float = 0.050
    """Stereo baseline of the depth camera for ``match_noise_px``, metres (the D435's 50 mm)."""
    forgetting_period_s: float | None = 1.0 / 30.0
    """lambda is the weight of the previous occupancy after this much time: a frame dt after the previous
    one uses lambda_dt = lambda**(dt / period), so a map fused at 5, 10 or 30 Hz follows the same curve in
    time (the D435's 30 fps frame period: eq. (1) per frame at 30 fps). None = lambda per frame whatever the
    spacing (the paper's literal update)."""
    max_gap_s: float = 0.2
    """dt is capped at this many seconds: a frame after a longer gap counts as this much time, so one frame
    alone never inserts an obstacle (w = 1: 1 - 0.85**6 = 0.62 < t_on) and rates from 5 Hz up follow one
    curve. The first frame and frames with a missing or non-increasing timestamp count as one period."""
    backend: str = field(default="grid", metadata={"jsonable_omit_default": True})
    """The map backend by name (``glaresim.costmap.backend.BACKENDS``): 'grid' (the per-point 2-D occupancy
    grid with eq. (1) and hysteresis, ``LocalCostmap``) or 'tsdf' (an nvblox-style TSDF and its 2-D slice,
    ``glaresim.costmap.tsdf.TsdfCostmap``). Every field above that a backend reads means the same in both. Left
    out of config hashes at its default, so the grid's cached results stay valid."""
    tsdf: TsdfConfig = field(default=TsdfConfig(), metadata={"jsonable_omit_default": True})
    """The TSDF backend's settings (``TsdfConfig``: truncation, weights, decay, slice, RGF's gated-pixel rule),
    read only when ``backend`` is 'tsdf'. Left out of config hashes at its default, as ``backend`` is."""

    @classmethod
    def paper(cls, **overrides: Any) -> CostmapConfig:
        """The paper's literal update: eq. (1) with w = R per frame (lambda per frame, whatever the spacing),
        tau_R 0.3 on the raw R (Table II); every other field as the defaults (Tables II / III)."""
        fields = {"tau_r": TAU_R_PAPER, "update_rule": "eq1", "match_noise_px": None, "forgetting_period_s": None}
        return cls(**(fields | overrides))

    def __post_init__(self) -> None:
        if self.resolution_m <= 0 or self.size_m <= 0:
            msg = f"CostmapConfig resolution_m and size_m must be positive, got {self.resolution_m}, {self.size_m}"
            raise ConfigError(msg, key="resolution_m")
        if not self.z_min_m < self.z_max_m:
            msg = f"CostmapConfig needs z_min_m < z_max_m, got {self.z_min_m}, {self.z_max_m}"
            raise ConfigError(msg, key="z_min_m")
        if not 0.0 <= self.t_off <= self.t_on <= 1.0:
            msg = f"CostmapConfig needs 0 <= t_off <= t_on <= 1, got {self.t_off}, {self.t_on}"
            raise ConfigError(msg, key="t_on")
        if not 0.0 <= self.forgetting < 1.0:
            msg = f"CostmapConfig forgetting (lambda) must be in [0, 1), got {self.forgetting}"
            raise ConfigError(msg, key="forgetting")
        if self.inscribed_radius_m > self.inflation_radius_m:
            msg = "CostmapConfig inscribed_radius_m must not exceed inflation_radius_m"
            raise ConfigError(msg, key="inscribed_radius_m")
        if self.confirm_frames < 1:
            msg = f"CostmapConfig confirm_frames must be >= 1, got {self.confirm_frames}"
            raise ConfigError(msg, key="confirm_frames")
        if self.update_rule not in ("rate", "eq1", "gate"):
            msg = f"CostmapConfig update_rule must be 'rate', 'eq1' or 'gate', got {self.update_rule!r}"
            raise ConfigError(msg, key="update_rule")
        if self.forgetting_period_s is not None and not self.forgetting_period_s > 0.0:
            msg = f"CostmapConfig forgetting_period_s must be positive or None, got {self.forgetting_period_s}"
            raise ConfigError(msg, key="forgetting_period_s")
        if self.match_noise_px is not None and not self.match_noise_px > 0.0:
            msg = f"CostmapConfig match_noise_px must be positive or None, got {self.match_noise_px}"
            raise ConfigError(msg, key="match_noise_px")
        if not self.stereo_baseline_m > 0.0:
            msg = f"CostmapConfig stereo_baseline_m must be positive, got {self.stereo_baseline_m}"
            raise ConfigError(msg, key="stereo_baseline_m")
        if not self.max_gap_s > 0.0:
            msg = f"CostmapConfig max_gap_s must be positive, got {self.max_gap_s}"
            raise ConfigError(msg, key="max_gap_s")
        if not isinstance(self.backend, str) or not self.backend:
            msg = f"CostmapConfig backend must be a backend name such as 'grid' or 'tsdf', got {self.backend!r}"
            raise ConfigError(msg, key="backend")

    @property
    def cells(self) -> int:
        """Cells along each side of the local map."""
        return round(self.size_m / self.resolution_m)

    def step_forgetting(self, dt_s: float | None) -> float:
        """lambda for a frame ``dt_s`` seconds after the previous one (None: the first frame).

        lambda**(dt / forgetting_period_s) with dt capped at ``max_gap_s``; a missing, non-finite or
        non-increasing dt counts as one period. Per frame (``forgetting``) when forgetting_period_s is None.
        """
        period = self.forgetting_period_s
        if period is None:
            return self.forgetting
        if dt_s is None or not math.isfinite(dt_s) or dt_s <= 0.0:
            dt_s = period
        return self.forgetting ** (min(dt_s, self.max_gap_s) / period)


@dataclass(frozen=True)
class _Tolerances:
    """The one place for numeric tolerances (trimesh's habit)."""

    rotation: float = 1e-5
    """Max deviation of R^T R from I (and det from 1) for a pose to count as rigid."""
    reprojection_px: float = 1e-4
    """Round-trip accuracy of Intrinsics project/back-project."""


TOL = _Tolerances()
