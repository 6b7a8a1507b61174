"""Depth pre-filters and weight sources of the baselines (paper Sec. "Baselines").

- ``median_depth``: spatial median filter over the valid pixels of a window (holes stay holes).
- ``validity_weights``: validity/range gating: w = 1 for depths inside a trusted range and away from
  holes, 0 otherwise (gated at tau_R like any reliability).
- ``RealSenseFilters``: librealsense's own spatial + temporal filters, through pyrealsense2 on software
  frames (``rs.software_device``, optional extra ``glaresim[rs]``) or through the port of their
  depth-domain code in this module (``rs_spatial_filter_z16``, ``RsTemporalFilterZ16``).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy import ndimage, special

from glaresim.errors import ConfigError
from glaresim.frame import Intrinsics
from glaresim.labels import LabelConfig

__all__ = [
    "RealSenseFilters",
    "RsTemporalFilterZ16",
    "match_reliability",
    "median_depth",
    "realsense_available",
    "rs_spatial_filter_z16",
    "validity_weights",
]


@njit(cache=True)
def _median_valid(depth_m, radius, out):
    h, w = depth_m.shape
    size = 2 * radius + 1
    buf = np.zeros(size * size, dtype=np.float32)
    for v in range(h):
        for u in range(w):
            if depth_m[v, u] <= 0.0:
                out[v, u] = 0.0
                continue
            n = 0
            rows = min(v + radius, h - 1) - max(v - radius, 0) + 1
            inside = rows * (min(u + radius, w - 1) - max(u - radius, 0) + 1)
            need = inside // 2 + 1  # a majority of the window's in-image pixels must be valid
            for dv in range(-radius, radius + 1):
                vv = v + dv
                if vv < 0 or vv >= h:
                    continue
                for du in range(-radius, radius + 1):
                    uu = u + du
                    if uu < 0 or uu >= w:
                        continue
                    x = depth_m[vv, uu]
                    if x > 0.0:  # insertion sort into buf[:n + 1]
                        k = n
                        while k > 0 and buf[k - 1] > x:
                            buf[k] = buf[k - 1]
                            k -= 1
                        buf[k] = x
                        n += 1
            if n < need:
                out[v, u] = 0.0  # too few valid neighbours to vote: drop the pixel
                continue
            out[v, u] = buf[n // 2] if n % 2 == 1 else np.float32(0.5) * (buf[n // 2 - 1] + buf[n // 2])


def median_depth(depth_m: np.ndarray, size_px: int = 5) -> np.ndarray:
    """Spatial median of the valid depths in a ``size_px`` x ``size_px`` window around each valid pixel.

    A pixel keeps a depth only if it was valid and more than half of its window (the part inside the
    image) is valid, so an isolated return inside a hole is dropped; holes are not filled.

    Args:
        depth_m: (H, W) float32 z-depth, metres, 0 = invalid.
        size_px: odd window side.
    Returns:
        (H, W) float32 filtered depth, 0 = invalid.
    """
    depth_m = np.ascontiguousarray(depth_m, dtype=np.float32)
    if depth_m.ndim != 2:
        msg = f"depth_m must have shape (H, W), got {depth_m.shape}"
        raise ConfigError(msg, key="depth_m")
    if size_px < 1 or size_px % 2 == 0:
        msg = f"size_px must be a positive odd number, got {size_px}"
        raise ConfigError(msg, key="size_px")
    out = np.zeros_like(depth_m)
    _median_valid(depth_m, size_px // 2, out)
    return out


def validity_weights(depth_m: np.ndarray, depth_min_m: float, depth_max_m: float, hole_margin_px: int) -> np.ndarray:
    """Validity/range gating as a weight map.

    Args:
        depth_m: (H, W) float z-depth, metres, 0 = invalid.
        depth_min_m, depth_max_m: trusted depth range.
        hole_margin_px: pixels within this many pixels (Chebyshev) of a hole are not trusted (stereo
            mismatches cluster at hole borders); 0 = off.
    Returns:
        (H, W) float32, 1 = trusted, 0 = gated.
    """
    depth_m = np.asarray(depth_m)
    if depth_m.ndim != 2:
        msg = f"depth_m must have shape (H, W), got {depth_m.shape}"
        raise ConfigError(msg, key="depth_m")
    valid = (depth_m >= depth_min_m) & (depth_m <= depth_max_m)
    if hole_margin_px > 0:
        hole = depth_m <= 0
        near_hole = ndimage.binary_dilation(hole, structure=np.ones((3, 3), bool), iterations=hole_margin_px)
        valid &= ~near_hole
    return valid.astype(np.float32)


_ERF_X_MAX = 4.0
_ERF_LUT = np.asarray(special.erf(np.linspace(0.0, _ERF_X_MAX, 4097)), dtype=np.float64)
"""erf on [0, 4] in 4096 steps (linear interpolation: within 4e-7 of erf; erf(4) = 1 - 1.5e-8)."""


@njit(cache=True)
def _match_kernel(rel, depth, k, lut, out):
    n = lut.size - 1
    scale = n / _ERF_X_MAX
    h, w = rel.shape
    for v in range(h):
        for u in range(w):
            r = np.float64(rel[v, u])
            d = np.float64(depth[v, u])
            if d > 0.0:
                f = k / d * scale
                if f < n:
                    i = int(f)
                    c = lut[i] + (lut[i + 1] - lut[i]) * (f - i)
                    r = r / c if c > 1e-6 else 1.0
                    if r > 1.0:
                        r = 1.0
            out[v, u] = r


def match_reliability(reliability: np.ndarray, depth_m: np.ndarray, fx_px: float, baseline_m: float,
                      noise_px: float, eps_rel: float = LabelConfig.eps_rel) -> np.ndarray:
    """R as the probability of a correct match: R divided by the share of correct matches within eps_rel.

    DRM-Net's R is P(|D - D*| < eps_rel D*) (paper eq. (2)). A correctly matched pixel with sub-pixel
    disparity noise sigma (``noise_px``, RMS) has depth noise sigma_z = D^2 sigma / (fx B), so it meets that
    tolerance with probability c(D) = erf(eps_rel fx B / (sqrt(2) sigma D)): 0.59 at 2 m and 0.29 at 4.5 m
    for fx 215 px, B 50 mm, sigma 0.13 px. A far wall's correct pixels therefore read R ~ c(D) < tau_R and
    would be gated for their range noise alone, while a costmap cell (5 cm, marked within the mark range)
    needs only a correct match. Returns min(1, R / c(D)) (R where there is no depth); R = 0 stays 0.

    Args:
        reliability: (H, W) float R in [0, 1].
        depth_m: (H, W) float z-depth, metres, 0 = invalid.
        fx_px: focal length of the depth image, pixels.
        baseline_m: stereo baseline, metres.
        noise_px: sub-pixel disparity noise of a correct match (RMS, pixels of this image).
        eps_rel: the relative tolerance R was trained with (default ``LabelConfig.eps_rel``, eq. (2)'s 2 %).
    Returns:
        (H, W) float32 in [0, 1].
    """
    rel = np.ascontiguousarray(reliability, dtype=np.float32)
    depth = np.ascontiguousarray(depth_m, dtype=np.float32)
    if rel.shape != depth.shape or rel.ndim != 2:
        msg = f"reliability and depth_m must have the same (H, W) shape, got {rel.shape} and {depth.shape}"
        raise ConfigError(msg, key="reliability")
    if not (noise_px > 0 and fx_px > 0 and baseline_m > 0 and eps_rel > 0):
        msg = f"match_reliability needs positive noise_px, fx_px, baseline_m, eps_rel; got {noise_px}, {fx_px}, " \
              f"{baseline_m}, {eps_rel}"
        raise ConfigError(msg, key="noise_px")
    out = np.empty_like(rel)
    _match_kernel(rel, depth, float(eps_rel * fx_px * baseline_m / (np.sqrt(2.0) * noise_px)), _ERF_LUT, out)
    return out


def realsense_available() -> bool:
    """True when pyrealsense2 imports (the optional extra ``glaresim[rs]`` plus the system's libusb)."""
    try:
        import pyrealsense2  # noqa: F401
    except ImportError:
        return False
    return True


# --- librealsense's depth-domain (z16) spatial and temporal filters, ported from src/proc/spatial-filter.h
# --- and temporal-filter.{h,cpp} (Apache 2.0): same integer/float32 arithmetic, same pass order.


@njit(cache=True)
def _rs_spatial_z16(img, alpha, delta, iterations):
    h, w = img.shape
    a = np.float32(alpha)
    b = np.float32(1.0) - a
    half = np.float32(0.5)
    for _ in range(iterations):
        for v in range(h):  # recursive_filter_horizontal<uint16_t>
            val0 = np.int64(img[v, 0])
            for u in range(1, w - 1):  # left to right
                val1 = np.int64(img[v, u])
                if val0 >= 1 and val1 >= 1:
                    diff = abs(val1 - val0)
                    if diff >= 1 and diff <= delta:
                        val1 = np.int64(np.float32(np.float32(val1) * a + np.float32(val0) * b) + half)
                        img[v, u] = val1
                val0 = val1
            val1 = np.int64(img[v, w - 1])
            for u in range(w - 2, -1, -1):  # right to left
                val0 = np.int64(img[v, u])
                if val1 >= 1 and val0 > 1:
                    if abs(val1 - val0) <= delta:
                        val0 = np.int64(np.float32(np.float32(val0) * a + np.float32(val1) * b) + half)
                        img[v, u] = val0
                val1 = val0
        for v in range(h - 1):  # recursive_filter_vertical<uint16_t>, top to bottom (no validity test)
            for u in range(w):
                im0 = np.int64(img[v, u])
                imw = np.int64(img[v + 1, u])
                if abs(im0 - imw) < delta:
                    img[v + 1, u] = np.int64(np.float32(np.float32(imw) * a + np.float32(im0) * b) + half)
        for v in range(h - 2, -1, -1):  # bottom to top
            for u in range(w):
                im0 = np.int64(img[v, u])
                imw = np.int64(img[v + 1, u])
                if im0 >= 1 and imw >= 1 and abs(im0 - imw) < delta:
                    img[v, u] = np.int64(np.float32(np.float32(im0) * a + np.float32(imw) * b) + half)


def rs_spatial_filter_z16(z16: np.ndarray, alpha: float = 0.5, delta: int = 20, iterations: int = 2) -> np.ndarray:
    """librealsense's spatial filter (edge-preserving recursive domain transform) on a z16 depth image.

    Port of ``spatial_filter::dxf_smooth<uint16_t>`` with hole filling off: ``iterations`` times a
    horizontal pass (left->right, right->left) then a vertical pass (top->bottom, bottom->top); a
    neighbour pair closer than ``delta`` depth units is blended with weight ``alpha`` on the current pixel.

    Args:
        z16: (H, W) uint16 depth units (0 = invalid).
    Returns:
        (H, W) uint16 filtered copy.
    """
    z16 = np.asarray(z16)
    if z16.ndim != 2 or z16.dtype != np.uint16:
        msg = f"z16 must be (H, W) uint16, got {z16.dtype} {z16.shape}"
        raise ConfigError(msg, key="z16")
    out = z16.copy()
    _rs_spatial_z16(out, float(alpha), int(delta), int(iterations))
    return out


def _persistence_map(persistence: int) -> np.ndarray:
    """temporal_filter::recalc_persistence_map: (256,) uint8 'credible in phase p' bits per history byte."""
    base = np.zeros(256, np.uint8)
    for i in range(256):
        bits = [(i >> k) & 1 for k in range(8)]  # bit 7 = newest
        newest4, newest3, newest2 = sum(bits[4:]), sum(bits[5:]), sum(bits[6:])
        rule = {1: sum(bits) >= 8, 2: newest3 >= 2, 3: newest4 >= 2, 4: sum(bits) >= 2, 5: newest2 >= 1,
                6: sum(bits[3:]) >= 1, 7: sum(bits) >= 1, 8: True}
        base[i] = 1 if rule.get(persistence, False) else 0
    credible = np.zeros(256, np.uint8)
    for phase in range(8):
        for i in range(256):
            pos = ((i << (8 - phase)) | (i >> phase)) & 0xFF
            if base[pos]:
                credible[i] |= 1 << phase
    return credible


@njit(cache=True)
def _rs_temporal_z16(frame, last, history, pmap, index, alpha, delta):
    a = np.float32(alpha)
    b = np.float32(1.0) - a
    mask = np.uint8(1 << index)
    flat, lastf, hist = frame.ravel(), last.ravel(), history.ravel()
    for i in range(flat.size):
        cur = np.int64(flat[i])
        prev = np.int64(lastf[i])
        if cur:
            if not prev:
                lastf[i] = cur
                hist[i] = mask
            elif abs(cur - prev) < delta:  # old and new agree
                hist[i] |= mask
                result = np.int64(np.float32(a * np.float32(cur) + b * np.float32(prev)))
                flat[i] = result
                lastf[i] = result
            else:
                lastf[i] = cur
                hist[i] = mask
        else:
            if prev and (pmap[hist[i]] & mask):
                flat[i] = prev  # persistence: valid often enough lately
            hist[i] &= ~mask


class RsTemporalFilterZ16:
    """librealsense's temporal filter on z16 depth (port of ``temp_jw_smooth<uint16_t>``), stateful.

    Args:
        alpha: weight of the current frame (default 0.4).
        delta: edge threshold in depth units (default 20).
        persistence: hole-filling mode (default 3: valid in 2 of the last 4 frames).
    """

    def __init__(self, alpha: float = 0.4, delta: int = 20, persistence: int = 3) -> None:
        self.alpha, self.delta = float(np.float32(alpha)), int(delta)
        self._pmap = _persistence_map(int(persistence))
        self._last: np.ndarray | None = None
        self._history: np.ndarray | None = None
        self._index = 0

    def __call__(self, z16: np.ndarray) -> np.ndarray:
        """(H, W) uint16 -> filtered (H, W) uint16 copy."""
        z16 = np.asarray(z16)
        if z16.ndim != 2 or z16.dtype != np.uint16:
            msg = f"z16 must be (H, W) uint16, got {z16.dtype} {z16.shape}"
            raise ConfigError(msg, key="z16")
        if self._last is None or self._last.shape != z16.shape:
            self._last = np.zeros(z16.shape, np.uint16)
            self._history = np.zeros(z16.shape, np.uint8)
            self._index = 0
        out = np.ascontiguousarray(z16).copy()
        _rs_temporal_z16(out, self._last, self._history, self._pmap, self._index, self.alpha, self.delta)
        self._index = (self._index + 1) % 8
        return out


def _to_z16(depth_m: np.ndarray) -> np.ndarray:
    mm = np.clip(np.rint(np.asarray(depth_m, np.float64) * 1000.0), 0, 65535)
    return np.ascontiguousarray(mm.astype(np.uint16))


BACKENDS = ("auto", "pyrealsense2", "builtin")


class RealSenseFilters:
    """librealsense's spatial + temporal post-processing filters on our depth images, with its defaults.

    Spatial: magnitude 2, alpha 0.5, delta 20, hole filling off; temporal: alpha 0.4, delta 20,
    persistence 3 ("valid in 2 of last 4"). Depth goes in as z16 with 1 mm units (the D435's).

    Backends: 'pyrealsense2' runs the real filters on ``rs.software_device`` frames; 'builtin' runs the
    port in this module (depth domain only), which a test checks against pyrealsense2 bit for bit;
    'auto' takes pyrealsense2 when it imports, else the port. Domains: 'depth' (filters on z16, the
    default, so 'auto' gives the same result with or without pyrealsense2) or 'disparity'
    (depth -> disparity -> spatial -> temporal -> depth, as the RealSense post-processing examples chain
    them; pyrealsense2 only). Stateful (the temporal filter): use one instance per sequence.

    Raises:
        ConfigError: pyrealsense2 requested (backend or disparity domain) but not importable.
    """

    def __init__(self, intrinsics: Intrinsics, *, backend: str = "auto", domain: str = "depth",
                 spatial: bool = True, temporal: bool = True, fps: int = 30) -> None:
        if backend not in BACKENDS:
            msg = f"unknown rs-filters backend {backend!r}; choose one of {', '.join(BACKENDS)}"
            raise ConfigError(msg, key="backend")
        if domain not in ("depth", "disparity"):
            msg = f"rs-filters domain must be 'depth' or 'disparity', got {domain!r}"
            raise ConfigError(msg, key="domain")
        self.intrinsics = intrinsics
        self.domain = domain
        use_rs = backend == "pyrealsense2" or domain == "disparity" or (backend == "auto" and realsense_available())
        self.backend = "pyrealsense2" if use_rs else "builtin"
        self._spatial, self._temporal = spatial, temporal
        if use_rs:
            self._init_rs(fps)
        else:
            self._rs_temporal = RsTemporalFilterZ16()

    def _init_rs(self, fps: int) -> None:
        try:
            import pyrealsense2 as rs
        except ImportError as err:
            msg = (f"pyrealsense2 does not import ({err}); install the extra: pip install 'glaresim[rs]' "
                   "(and the system's libusb-1.0), or use backend='builtin' (depth domain)")
            raise ConfigError(msg, key="rs-filters") from err
        self._rs = rs
        intr = self.intrinsics
        self._device = rs.software_device()
        self._sensor = self._device.add_sensor("Depth")
        ri = rs.intrinsics()
        ri.width, ri.height = intr.width, intr.height
        ri.fx, ri.fy, ri.ppx, ri.ppy = intr.fx_px, intr.fy_px, intr.cx_px, intr.cy_px
        ri.model = rs.distortion.none
        ri.coeffs = [0.0] * 5
        vs = rs.video_stream()
        vs.type, vs.index, vs.uid = rs.stream.depth, 0, 0
        vs.width, vs.height, vs.fps, vs.bpp, vs.fmt = intr.width, intr.height, fps, 2, rs.format.z16
        vs.intrinsics = ri
        self._profile = self._sensor.add_video_stream(vs)
        self._sensor.add_read_only_option(rs.option.depth_units, 0.001)
        self._queue = rs.frame_queue(4, keep_frames=True)
        self._sensor.open(self._profile)
        self._sensor.start(self._queue)
        chain = [rs.disparity_transform(True)] if self.domain == "disparity" else []
        if self._spatial:
            chain.append(rs.spatial_filter())
        if self._temporal:
            chain.append(rs.temporal_filter())
        if self.domain == "disparity":
            chain.append(rs.disparity_transform(False))
        self._chain = chain
        self._count = 0

    def filter_z16(self, z16: np.ndarray, timestamp_s: float = 0.0) -> np.ndarray:
        """Filter one (H, W) uint16 z16 image (1 mm units); returns (H, W) uint16."""
        if z16.shape != self.intrinsics.shape:
            msg = f"depth must have shape {self.intrinsics.shape}, got {z16.shape}"
            raise ConfigError(msg, key="z16")
        if self.backend == "builtin":
            out = rs_spatial_filter_z16(z16) if self._spatial else z16.copy()
            return self._rs_temporal(out) if self._temporal else out
        rs = self._rs
        f = rs.software_video_frame()
        f.pixels = np.ascontiguousarray(z16)
        f.stride = self.intrinsics.width * 2
        f.bpp = 2
        f.timestamp = float(timestamp_s) * 1000.0
        f.domain = rs.timestamp_domain.hardware_clock
        f.frame_number = self._count
        f.profile = self._profile.as_video_stream_profile()
        f.depth_units = 0.001
        self._count += 1
        self._sensor.on_video_frame(f)
        frame = self._queue.wait_for_frame(5000)
        for block in self._chain:
            frame = block.process(frame)
        return np.asanyarray(frame.get_data()).astype(np.uint16)

    def __call__(self, depth_m: np.ndarray, timestamp_s: float = 0.0) -> np.ndarray:
        """Filter one depth image.

        Args:
            depth_m: (H, W) float32 z-depth, metres, 0 = invalid.
            timestamp_s: capture time.
        Returns:
            (H, W) float32 filtered depth, metres (1 mm quantised, as the D435 streams it).
        """
        depth_m = np.asarray(depth_m)
        if depth_m.shape != self.intrinsics.shape:
            msg = f"depth_m must have shape {self.intrinsics.shape}, got {depth_m.shape}"
            raise ConfigError(msg, key="depth_m")
        return self.filter_z16(_to_z16(depth_m), timestamp_s).astype(np.float32) * np.float32(0.001)
