"""The D435 projector's dot pattern: generated (semi-random, Poisson-disc-like), loaded, measured.

A pattern is a (H, W) float32 image in [0, 1] on the projector's image plane: a pinhole with horizontal
field ``hfov_deg`` across the width, square pixels, row 0 at the top, column 0 at the left as seen from
behind the projector (the same layout as a camera image, so Mitsuba's ``projector`` emitter with the
camera's ``to_world`` convention throws column u to the camera's column u).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numba
import numpy as np

from glaresim.errors import ConfigError

__all__ = [
    "REFERENCE_MATCHED",
    "PatternConfig",
    "PatternStats",
    "generate_pattern",
    "load_pattern",
    "pattern_for",
    "pattern_statistics",
    "solid_angle_sr",
]


@dataclass(frozen=True)
class PatternConfig:
    """The projector's dot pattern (public D435 figures: one VCSEL, ~5000 dots over ~86x57 deg)."""

    dots: int = 5000
    """Number of dots to place."""
    fov_deg: tuple[float, float] = (86.0, 57.0)
    """Projected field (horizontal, vertical) in degrees."""
    dot_sigma_deg: float = 0.12
    """Gaussian sigma of one dot, degrees at the pattern centre (FWHM 0.28 deg: ~2.7 px at 848x480)."""
    min_spacing: float = 0.75
    """Smallest dot spacing as a fraction of the densest random packing's (Poisson-disc radius, 0-1)."""
    intensity_jitter: float = 0.15
    """Dot peak intensities are uniform in [1 - jitter, 1] (VCSEL emitters differ)."""
    px_per_deg: float = 20.0
    """Pattern image resolution at its centre, pixels per degree (bitmap texture size)."""
    seed: int = 435
    """Seed of the dot layout (the pattern is a property of the device, fixed per unit)."""
    path: str | None = None
    """A user's pattern image (PNG/EXR/...; grey, RGB or RGBA) used instead of the generated one."""
    path_hfov_deg: float | None = None
    """Horizontal field of view of the user's image across its width, degrees (default: fov_deg[0])."""

    def __post_init__(self) -> None:
        if self.dots <= 0:
            raise ConfigError(f"PatternConfig.dots must be positive, got {self.dots}", key="dots")
        if not all(0.0 < f < 170.0 for f in self.fov_deg) or len(self.fov_deg) != 2:
            raise ConfigError(f"PatternConfig.fov_deg must be two angles in (0, 170), got {self.fov_deg}",
                              key="fov_deg")
        if not 0.0 < self.min_spacing <= 1.0:
            raise ConfigError(f"PatternConfig.min_spacing must be in (0, 1], got {self.min_spacing}",
                              key="min_spacing")
        if self.dot_sigma_deg <= 0 or self.px_per_deg <= 0:
            raise ConfigError("PatternConfig.dot_sigma_deg and px_per_deg must be positive", key="dot_sigma_deg")
        if not 0.0 <= self.intensity_jitter < 1.0:
            raise ConfigError(f"PatternConfig.intensity_jitter must be in [0, 1), got {self.intensity_jitter}",
                              key="intensity_jitter")

    @property
    def hfov_deg(self) -> float:
        """Horizontal field of the pattern image across its width, degrees."""
        if self.path is not None and self.path_hfov_deg is not None:
            return float(self.path_hfov_deg)
        return float(self.fov_deg[0])


REFERENCE_MATCHED = PatternConfig(dots=3213, dot_sigma_deg=0.25)
"""A generated pattern with the public D435-like reference's statistics (../shared/data/d435-pattern,
SAPIEN's d435_pattern_1070.png at 102 deg, measured by :func:`pattern_statistics` at threshold 100/255):
2424 dots/sr (reference 2424), dot radius 0.330 deg (0.342), nearest-neighbour spacing 0.848 deg (0.788).
The default ``PatternConfig()`` has 3772 dots/sr, radius 0.157 deg and spacing 0.689 deg."""


def solid_angle_sr(hfov_deg: float, vfov_deg: float) -> float:
    """Solid angle of a pinhole's rectangular field, steradians: 4 asin(sin(a/2) sin(b/2))."""
    return 4.0 * math.asin(math.sin(math.radians(hfov_deg) / 2) * math.sin(math.radians(vfov_deg) / 2))


@numba.njit(cache=True)
def _dart_throw(n: int, width: float, height: float, r: float, seed: int, max_tries: int) -> np.ndarray:
    """Random sequential placement of up to n points in [0, width) x [0, height) at least r apart."""
    np.random.seed(seed)  # noqa: NPY002 - numba's generator is seeded this way (per-thread, reproducible)
    cell = r / math.sqrt(2.0)
    gw = math.ceil(width / cell) + 1
    gh = math.ceil(height / cell) + 1
    grid = -np.ones((gh, gw), dtype=np.int64)
    pts = np.zeros((n, 2), dtype=np.float64)
    count = 0
    tries = 0
    r2 = r * r
    while count < n and tries < max_tries:
        tries += 1
        x = np.random.random() * width  # noqa: NPY002
        y = np.random.random() * height  # noqa: NPY002
        gi = int(y / cell)
        gj = int(x / cell)
        ok = True
        for di in range(-2, 3):
            ii = gi + di
            if ii < 0 or ii >= gh:
                continue
            for dj in range(-2, 3):
                jj = gj + dj
                if jj < 0 or jj >= gw:
                    continue
                k = grid[ii, jj]
                if k >= 0:
                    dx = pts[k, 0] - x
                    dy = pts[k, 1] - y
                    if dx * dx + dy * dy < r2:
                        ok = False
                        break
            if not ok:
                break
        if ok:
            pts[count, 0] = x
            pts[count, 1] = y
            grid[gi, gj] = count
            count += 1
    return pts[:count]


def generate_pattern(config: PatternConfig = PatternConfig()) -> np.ndarray:
    """Draw the semi-random dot pattern (Poisson-disc-like: random sequential adsorption).

    Dots are placed uniformly on the projector's image plane, no two closer than ``min_spacing`` times the
    densest random packing's spacing (sqrt(4 * 0.547 * area / (pi * n))), and rendered as Gaussians.

    Returns:
        (H, W) float32 in [0, 1]; W covers fov_deg[0], H covers fov_deg[1] (pinhole, square pixels).
    """
    return _generate_cached(config).copy()


@lru_cache(maxsize=4)
def _generate_cached(config: PatternConfig) -> np.ndarray:
    half_w = math.tan(math.radians(config.fov_deg[0]) / 2)
    half_h = math.tan(math.radians(config.fov_deg[1]) / 2)
    f_px = config.px_per_deg * math.degrees(1.0)  # pixels per unit tangent at the centre
    width = max(8, round(2 * half_w * f_px))
    height = max(8, round(2 * half_h * f_px))
    r_rsa = math.sqrt(4.0 * 0.547 * width * height / (math.pi * config.dots))  # RSA jamming coverage 0.547
    pts = _dart_throw(config.dots, float(width), float(height), config.min_spacing * r_rsa, config.seed,
                      200 * config.dots)
    rng = np.random.default_rng(config.seed)
    peak = rng.uniform(1.0 - config.intensity_jitter, 1.0, size=len(pts))
    sigma_px = config.dot_sigma_deg * config.px_per_deg
    rad = math.ceil(4 * sigma_px)
    image = np.zeros((height, width), dtype=np.float64)
    offs = np.arange(-rad, rad + 1)
    for (x, y), a in zip(pts, peak, strict=True):
        cx, cy = round(x), round(y)
        xs, ys = cx + offs, cy + offs
        gx = np.exp(-0.5 * ((xs - x) / sigma_px) ** 2)
        gy = np.exp(-0.5 * ((ys - y) / sigma_px) ** 2)
        mx = (xs >= 0) & (xs < width)
        my = (ys >= 0) & (ys < height)
        image[np.ix_(ys[my], xs[mx])] += a * np.outer(gy[my], gx[mx])
    return np.clip(image, 0.0, 1.0).astype(np.float32)


def load_pattern(path: str | Path) -> np.ndarray:
    """Read a user's pattern image as (H, W) float32 in [0, 1].

    Grey images are used as they are; RGB(A) images by their mean of R, G, B times alpha; 8/16-bit images
    are divided by their type's maximum, float images (EXR) are clipped to [0, 1].
    """
    import cv2

    path = Path(path)
    if not path.is_file():
        raise ConfigError("projector pattern image does not exist", path=path, key="pattern.path")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None or image.size == 0:
        raise ConfigError("cannot decode the projector pattern image (not a PNG/JPEG/EXR/TIFF?)", path=path,
                          key="pattern.path")
    if image.dtype == np.uint8:
        data = image.astype(np.float32) / 255.0
    elif image.dtype == np.uint16:
        data = image.astype(np.float32) / 65535.0
    else:
        data = np.nan_to_num(image.astype(np.float32), nan=0.0, posinf=1.0, neginf=0.0)
    if data.ndim == 3:
        channels = data.shape[2]
        if channels == 4:
            data = data[..., :3].mean(axis=2) * data[..., 3]
        elif channels in (1, 3):
            data = data.mean(axis=2)
        else:
            raise ConfigError(f"pattern image has {channels} channels; expected 1, 3 or 4", path=path,
                              key="pattern.path")
    return np.clip(data, 0.0, 1.0).astype(np.float32)


def pattern_for(config: PatternConfig) -> tuple[np.ndarray, float]:
    """The pattern the projector carries and its horizontal field in degrees (user image or generated)."""
    if config.path is not None:
        return load_pattern(config.path), config.hfov_deg
    return generate_pattern(config), float(config.fov_deg[0])


@dataclass(frozen=True)
class PatternStats:
    """Statistics of a dot pattern measured on its image (angles at the image centre's scale)."""

    dots: int
    """Connected bright blobs at the threshold."""
    solid_angle_sr: float
    """Field covered by the image, steradians."""
    dots_per_sr: float
    """Dot density, dots per steradian."""
    dot_radius_deg: float
    """Median equivalent radius sqrt(area / pi) of a dot above the threshold, degrees."""
    nn_spacing_deg: float
    """Median angle between a dot's direction and its nearest neighbour's, degrees."""


def pattern_statistics(image: np.ndarray, hfov_deg: float, threshold: float = 100.0 / 255.0) -> PatternStats:
    """Measure dot count, density, size and spacing of a pattern image.

    Args:
        image: (H, W) float in [0, 1] (or uint8, divided by 255), pinhole image with horizontal field
            ``hfov_deg`` across its width and square pixels.
        threshold: a pixel belongs to a dot when its value is >= threshold.
    """
    import cv2
    from scipy.spatial import cKDTree

    image = np.asarray(image)
    if image.ndim != 2:
        msg = f"image must have shape (H, W), got {image.shape}"
        raise ConfigError(msg, key="image")
    data = image.astype(np.float32) / 255.0 if image.dtype == np.uint8 else image.astype(np.float32)
    h, w = data.shape
    n, _, stats, centroids = cv2.connectedComponentsWithStats((data >= threshold).astype(np.uint8), connectivity=8)
    f_px = 0.5 * w / math.tan(math.radians(hfov_deg) / 2)
    vfov_deg = 2 * math.degrees(math.atan(0.5 * h / f_px))
    omega = solid_angle_sr(hfov_deg, vfov_deg)
    count = n - 1
    if count < 2:
        return PatternStats(count, omega, count / omega, 0.0, 0.0)
    deg_per_px = math.degrees(1.0 / f_px)
    radius_deg = float(np.median(np.sqrt(stats[1:, cv2.CC_STAT_AREA] / math.pi))) * deg_per_px
    c = centroids[1:]
    rays = np.stack([(c[:, 0] - (w - 1) / 2) / f_px, (c[:, 1] - (h - 1) / 2) / f_px, np.ones(count)], axis=1)
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    chord, _ = cKDTree(rays).query(rays, k=2)
    nn_deg = np.degrees(2 * np.arcsin(np.clip(chord[:, 1] / 2, 0.0, 1.0)))
    return PatternStats(count, omega, count / omega, radius_deg, float(np.median(nn_deg)))
