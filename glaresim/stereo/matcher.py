"""The D4-style matcher: census + AD cost, 4-path SGM, sub-pixel winner and the DepthControl hole tests.

What the D4 ASIC does is public only in outline (../shared/DESIGN.md "The D435 we emulate"); this is the
emulator's reading of it, with every scale that is our choice stated here.

Cost per pixel p and disparity d (AD-Census after Mei et al. 2011, with STHdad's two lambdas as the robust
scales; intensities in 10-bit grey levels, uint8 inputs times 4):

    C(p, d) = round(127 (1 - exp(-Hamming(p, d) / lambdaCensus))) + round(127 (1 - exp(-AD(p, d) / lambdaAD)))

so 0 <= C <= 254 (uint8). ``Hamming`` is over the census window (STCensusRadius, 9x9 = 80 bits by
default; bit = neighbour brighter than the centre, or darker: ``CENSUS_BITS``),
``AD = |I_L(x) - I_R(x - d)|``. Candidates with x - d < 0 are not evaluated (cost 255): the left-edge band
without depth is as wide as the true disparity, as on the camera. The window is
[disparityShift, disparityShift + num_disparities - 1].

Aggregation: SGM (Hirschmüller 2008, eq. 13) over 4 paths (left/right/up/down) with
P1 = K1 * ASIC_PENALTY_UNIT and P2 = max(P1, K2 * ASIC_PENALTY_UNIT). The score of a candidate is the
path sum S(p, d); ``MatchResult.score`` reports the winner's S / (N_PATHS * ASIC_SCORE_UNIT).

ASIC cost units. The ASIC's cost scale is not public, and its registers need not share one scale. Three
documented constants map them:
- ``ASIC_PENALTY_UNIT`` = 1/4: the 0..254 cost read as a 10-bit one; Default's K1 60 / K2 342 become
  P1 15 / P2 86, about 1/8 and 2/3 of a typical mismatch cost (~125).
- ``ASIC_SCORE_UNIT`` = 1/8: a score-difference threshold T (second peak, neighbour, median, Robbins-Monro
  steps) is compared with path-average differences, T * ASIC_SCORE_UNIT <-> dS / N_PATHS.
- ``ASIC_ABS_SCORE_UNIT`` = 1/8: the score itself (scoreThreshA/B, ``MatchResult.score``),
  T * ASIC_ABS_SCORE_UNIT <-> S / N_PATHS.
They were calibrated on random-dot planes (blurred dots, sigma 0.9 px, 0.15 dots/px^2, 70 grey levels of
contrast, read noise 2 grey levels): Default then keeps 99 % of the interior pixels within 0.1 px (a D435
fills well-textured surfaces), and the shipped presets' score windows (A 1..96, B 887..2893) reject
<= 2 % there (with 1/16 for the score too, MidDensity's B 887 cut 20 % of correct matches). The score-
difference unit was then set by a wall closer than MinZ (424x240, 0.7 MinZ: the true disparity lies beyond
the window, every match is false): in path-average units the false matches' second-peak margin is 21 / 34 /
67 (5th / 50th / 95th percentile, on the frame's 8-bit IR) against 64-78 / 114-126 / 145-152 for correct
matches on walls at 1 and 2 m. With 1/16 Default's second-peak threshold (325 -> 20.3) let 6.4 % of that
frame's pixels through; 1/8 (40.6) leaves 1.7 % and still keeps ~99 % of the random-dot plane within 0.1 px.
At 848x480 and 0.12 m (fewer dots per census window) 14 % still pass (27 % with 1/16). On a low-texture
pair (14 grey levels, 0.08 dots/px^2, noise 3; mean of 8 seeds) Default keeps 68.7 % of the pixels (0.6 % of
them > 1 px off; 78.7 % and 1.2 % with 1/16) and High Accuracy 12.1 % (0.02 %; 66.6 % and 0.4 %): High
Accuracy's second-peak 647 is then a strict cut, as its name says. Whatever the scale, a larger threshold
gives more holes (tests check it).

Rejection tests, in this order (the first failure is the pixel's ``RejectReason``):
- NO_CANDIDATE: x < disparityShift (no candidate inside the right image).
- LOW_TEXTURE: fewer than textureCountThreshold census-window pixels q differ from the centre p by more
  than textureDifferenceThreshold: |I(q) - I(p)| > T / TEXTURE_UNITS_PER_10BIT (10-bit grey levels). The
  two registers act together, so textureCountThreshold 0 (every shipped preset) turns the test off
  whatever the difference threshold (the shipped files vary it, 0..2466, with the count at 0).
- SCORE_MIN / SCORE_MAX: best score outside [scoreThreshA, scoreThreshB]. A best score of exactly 0
  needs identical census descriptors and grey levels at the winner: flat or saturated patches (no
  evidence), but also noise-free synthetic pairs at integer disparities. That holds with
  ``cost_rounding='up'``; with 'nearest' (revision 2) grey levels within 3 of each other also cost 0.
- WINDOW_EDGE: the minimum lies on the first or last evaluated disparity (no peak: the true match may be
  outside the window, e.g. closer than MinZ).
- SECOND_PEAK: the lowest local minimum of S farther than 1 px from the winner, minus the best, is below
  deepSeaSecondPeakThreshold (a competing match; the winner's own flanks do not count).
- NEIGHBOR: S(d - 1) + S(d + 1) - 2 S(d) < deepSeaNeighborThreshold (peak too flat). The curvature,
  rather than each neighbour alone, so that a true disparity half-way between two integers passes.
- MEDIAN: m - best < deepSeaMedianThreshold, m the Robbins-Monro estimate run over the pixel's scores in
  disparity order from m = S(first) (m += plusIncrement when S > m, m -= minusDecrement when S < m;
  unequal steps track the quantile inc / (inc + dec) instead of the median, so High Accuracy's +2/-25 is
  stricter and High Density's +21/-6 laxer).
- LEFT_RIGHT: |d_L(x) - d_R(x - d_L)| > lrAgreeThreshold / 32 px, d_R the right-reference disparity
  (min over d of S(x_R + d, d), the same score volume), both sub-pixel (D4 disparities carry 5 fractional
  bits).

Sub-pixel: an equiangular fit on S(d - 1), S(d), S(d + 1), then ``SUBPIXEL_ITERATIONS`` inverse-
compositional Lucas-Kanade steps on the intensities over a (2 * 3 + 1)^2 window (linear interpolation of
the other image); a step that would move the estimate by more than 1 px is discarded. On textured planes the
equiangular fit alone left 2nd-98th percentile errors of +-0.3 to +-0.5 px (census costs lock to pixels);
with the refinement they are within +-0.06 px.
"""

from __future__ import annotations

import enum
import threading
from dataclasses import dataclass

import cv2
import numpy as np

from glaresim.errors import ConfigError
from glaresim.stereo import _kernels
from glaresim.stereo.preset import PRESETS, Preset

__all__ = [
    "ASIC_ABS_SCORE_UNIT",
    "ASIC_PENALTY_UNIT",
    "ASIC_SCORE_UNIT",
    "CENSUS_BITS",
    "COST_HALF_SCALE",
    "COST_ROUNDINGS",
    "N_PATHS",
    "TEXTURE_UNITS_PER_10BIT",
    "MatchResult",
    "RejectReason",
    "cost_luts",
    "match",
    "release_workspace",
]

ASIC_PENALTY_UNIT = 0.25
"""Emulator cost units per ASIC unit of the SGM penalties K1/K2; see the module docstring."""
ASIC_SCORE_UNIT = 0.125
"""Emulator cost units (path average) per ASIC unit of the score-difference thresholds (second peak,
neighbour, median, Robbins-Monro steps); see the module docstring."""
ASIC_ABS_SCORE_UNIT = 0.125
"""Emulator cost units (path average) per ASIC unit of the score itself (scoreThreshA/B, MatchResult.score)."""
COST_HALF_SCALE = 127
"""Full scale of each of the census and AD cost terms (their sum fits uint8 with 255 = invalid)."""
N_PATHS = 4
"""SGM aggregation paths (left-to-right, right-to-left, top-down, bottom-up)."""
TEXTURE_UNITS_PER_10BIT = 64.0
"""textureDifferenceThreshold units per 10-bit grey level: our reading is the 16-bit scale of the D4's
Y16 intensities (10-bit << 6), so 1722 is ~27 10-bit (~6.7 8-bit) levels."""
SUBPIXEL_ITERATIONS = 3
"""Lucas-Kanade iterations of the sub-pixel refinement."""
SUBPIXEL_HALF_WINDOW = (3, 3)
"""(x, y) half-size of the Lucas-Kanade window of the sub-pixel refinement, pixels."""
LR_UNITS_PER_PX = 32.0
"""lrAgreeThreshold units per pixel (the D4's 1/32 px sub-pixel disparity)."""


class RejectReason(enum.IntEnum):
    """Why a pixel of ``MatchResult.reject_reason`` has no disparity (0 = it has one)."""

    ACCEPTED = _kernels._ACCEPTED
    NO_CANDIDATE = _kernels._NO_CANDIDATE
    LOW_TEXTURE = _kernels._LOW_TEXTURE
    SCORE_MIN = _kernels._SCORE_MIN
    SCORE_MAX = _kernels._SCORE_MAX
    WINDOW_EDGE = _kernels._WINDOW_EDGE
    SECOND_PEAK = _kernels._SECOND_PEAK
    NEIGHBOR = _kernels._NEIGHBOR
    MEDIAN = _kernels._MEDIAN
    LEFT_RIGHT = _kernels._LEFT_RIGHT


@dataclass(frozen=True)
class MatchResult:
    """Output of ``match`` for one rectified pair (left image = reference)."""

    disparity_px: np.ndarray
    """(H, W) float32 disparity in pixels, 0 where rejected (a hole)."""
    reject_reason: np.ndarray
    """(H, W) uint8 ``RejectReason`` codes, 0 where accepted."""
    score: np.ndarray
    """(H, W) float32 best aggregated score in ASIC units (path average), 0 where no candidate."""
    disparity_range_px: tuple[int, int]
    """(first, last) disparity of the search window, pixels."""

    @property
    def valid(self) -> np.ndarray:
        """(H, W) bool, True where a disparity was reported."""
        return self.reject_reason == RejectReason.ACCEPTED


COST_ROUNDINGS = ("nearest", "up")
"""How the cost terms are quantised to integers: 'nearest' (revision 2) or 'up' (revision 3 candidate)."""

CENSUS_BITS = ("brighter", "darker")
"""What a census bit says about neighbour q of centre p: 'brighter' I(q) > I(p) (revision 2) or 'darker'
I(q) < I(p), the census as Zabih & Woodfill (1994) define it, whose DeepSea lineage the D4's register names
carry. Both give complementary bits except at ties: a saturated centre has no brighter neighbour, so under
'brighter' every saturated pixel gets the all-zero descriptor and a saturated dot matches anywhere else
saturated at cost 0 (score 0: SCORE_MIN); under 'darker' its descriptor is the saturated plateau's shape.
'darker' has the same blind spot at pixels clipped to 0."""


def cost_luts(preset: Preset, census_bits: int, rounding: str = "up") -> tuple[np.ndarray, np.ndarray]:
    """Lookup tables of the two cost terms (module docstring), uint8.

    ``rounding`` 'nearest' rounds each term to the nearest integer, so an AD of up to 3 grey levels costs 0
    with Default's lambdaAD 800, and a textured window whose two views agree within the noise can score
    exactly 0 and be rejected as SCORE_MIN (a dark wall lit only by dots, AE set point 0.1: 4.2 % of it at
    3 m, 0.75 % with 'up'). 'up' rounds up: any difference costs at least 1, so a zero score means identical
    windows, as SCORE_MIN assumes.

    Returns:
        lut_census: (census_bits + 1,) for Hamming 0..census_bits.
        lut_ad: (1024,) for 10-bit absolute differences 0..1023.
    """
    if rounding not in COST_ROUNDINGS:
        msg = f"cost rounding must be one of {COST_ROUNDINGS}, got {rounding!r}"
        raise ConfigError(msg, key="cost_rounding")
    quantise = np.rint if rounding == "nearest" else (lambda x: np.ceil(x - 1e-9))
    hamming = np.arange(census_bits + 1, dtype=np.float64)
    ad = np.arange(1024, dtype=np.float64)
    lut_census = quantise(COST_HALF_SCALE * (1.0 - np.exp(-hamming / preset.lambda_census)))
    lut_ad = quantise(COST_HALF_SCALE * (1.0 - np.exp(-ad / preset.lambda_ad)))
    return lut_census.astype(np.uint8), lut_ad.astype(np.uint8)


_WORKSPACE = threading.local()


def _workspace(name: str, shape: tuple[int, ...], dtype: type) -> np.ndarray:
    """A scratch volume reused across calls in this thread (saves page-faulting ~150 MB per 848x480 call).

    Its content is undefined: the kernels that use it write every cell before reading.
    """
    buffers = getattr(_WORKSPACE, "buffers", None)
    if buffers is None:
        buffers = _WORKSPACE.buffers = {}
    buf = buffers.get(name)
    if buf is None or buf.shape != shape or buf.dtype != dtype:
        buffers.pop(name, None)
        buf = buffers[name] = np.zeros(shape, dtype)
    return buf


def release_workspace() -> None:
    """Free this thread's reusable cost/score volumes (the next ``match`` allocates them again)."""
    _WORKSPACE.buffers = {}


def _x_gradient(image: np.ndarray) -> np.ndarray:
    """(H, W) float32 central-difference x gradient (0 in the first and last column)."""
    grad = np.zeros_like(image)
    grad[:, 1:-1] = 0.5 * (image[:, 2:] - image[:, :-2])
    return grad


def _window_sum(image: np.ndarray, half_w: int, half_h: int) -> np.ndarray:
    """(H, W) float32 sums over (2 half_h + 1) x (2 half_w + 1) windows; outside pixels count 0."""
    return cv2.boxFilter(
        image, -1, (2 * half_w + 1, 2 * half_h + 1), normalize=False, borderType=cv2.BORDER_CONSTANT
    )


def _as_10bit(image: np.ndarray, name: str) -> np.ndarray:
    """(H, W) uint8 or 10-bit uint16 image as int32 10-bit grey levels."""
    if image.dtype == np.uint8:
        return image.astype(np.int32) * 4
    if image.dtype == np.uint16:
        peak = int(image.max()) if image.size else 0
        if peak > 1023:
            msg = (
                f"{name} is uint16 with values up to {peak}; expected 10-bit data (0..1023): shift 16-bit "
                "scaled IR right by 6 bits first"
            )
            raise ValueError(msg)
        return image.astype(np.int32)
    msg = f"{name} must be uint8 or uint16 (10-bit), got {image.dtype}"
    raise ValueError(msg)


def match(
    ir_left: np.ndarray,
    ir_right: np.ndarray,
    preset: Preset = PRESETS["default"],
    num_disparities: int = 126,
    cost_rounding: str = "up",
    census_bit: str = "darker",
) -> MatchResult:
    """Disparity of a rectified IR pair the way a D4 depth engine computes it (module docstring).

    Args:
        ir_left: (H, W) uint8 or uint16 (10-bit) left IR image, the reference.
        ir_right: (H, W) same dtype, the right IR image; a point at disparity d at column x of the left image
            sits at column x - d of the right one.
        preset: D4 parameters (``glaresim.stereo.PRESETS`` or ``load_preset``).
        num_disparities: width of the search window (126 on the ASIC); the window is
            [disparityShift, disparityShift + num_disparities - 1] px.
        cost_rounding: quantisation of the cost terms, 'up' (revision 3) or 'nearest' (:func:`cost_luts`).
        census_bit: 'darker' (revision 3, Zabih & Woodfill) or 'brighter' (``CENSUS_BITS``): the census bit's
            comparison.

    Returns:
        ``MatchResult`` with ``disparity_px`` (H, W) float32 (0 = rejected) and ``reject_reason`` (H, W) uint8.

    Raises:
        ConfigError (a ValueError) with ``key``: num_disparities outside 3..4096, an unknown census_bit or
            cost_rounding.
        ValueError: for mismatched shapes or dtypes, uint16 values above 1023, or penalties beyond the
            emulator's int16 paths.

    The (H, W, D) cost and score volumes (D padded to a multiple of 16; uint8 + uint16: 156 MB at 848x480x126)
    are kept per thread and reused by the next call of the same size; ``release_workspace()`` frees them.
    """
    left = np.asarray(ir_left)
    right = np.asarray(ir_right)
    if left.ndim != 2 or left.shape != right.shape:
        msg = f"ir_left and ir_right must be (H, W) images of one shape, got {left.shape} and {right.shape}"
        raise ValueError(msg)
    if left.dtype != right.dtype:
        msg = f"ir_left and ir_right must share a dtype, got {left.dtype} and {right.dtype}"
        raise ValueError(msg)
    if int(num_disparities) != num_disparities or not 3 <= num_disparities <= 4096:
        msg = f"num_disparities must be an integer in 3..4096, got {num_disparities}"
        raise ConfigError(msg, key="num_disparities")
    num_disparities = int(num_disparities)
    if census_bit not in CENSUS_BITS:
        msg = f"census_bit must be one of {CENSUS_BITS}, got {census_bit!r}"
        raise ConfigError(msg, key="census_bit")
    img_l = _as_10bit(left, "ir_left")
    img_r = _as_10bit(right, "ir_right")
    half_w = preset.census_width // 2
    half_h = preset.census_height // 2
    census_bits = preset.census_width * preset.census_height - 1
    shift = int(preset.disparity_shift)

    with_texture = preset.texture_count_thresh > 0
    texture_level = preset.texture_difference_thresh / TEXTURE_UNITS_PER_10BIT
    pad = ((half_h, half_h), (half_w, half_w))
    # the kernel's bit is "brighter than the centre"; on the negated image that is "darker" (the texture
    # count, |I(q) - I(p)|, is the same on both)
    sign = 1 if census_bit == "brighter" else -1
    lo_l, hi_l, tex_count = _kernels.census_transform(
        np.pad(sign * img_l, pad, mode="edge"), half_w, half_h, texture_level, with_texture
    )
    lo_r, hi_r, _ = _kernels.census_transform(np.pad(sign * img_r, pad, mode="edge"), half_w, half_h, 0.0, False)
    lut_census, lut_ad = cost_luts(preset, census_bits, cost_rounding)
    # the volumes' disparity axis is padded to a multiple of 16 (the kernels' vector width: no scalar
    # remainder loops); the padding cells are scratch, never a candidate
    volume_shape = (*left.shape, -(-num_disparities // 16) * 16)
    cost = _workspace("cost", volume_shape, np.uint8)
    _kernels.cost_volume(lo_l, hi_l, lo_r, hi_r, img_l, img_r, lut_census, lut_ad, shift, num_disparities, cost)

    p1 = round(preset.penalty_k1 * ASIC_PENALTY_UNIT)
    p2 = max(p1, round(preset.penalty_k2 * ASIC_PENALTY_UNIT))
    if p2 > _kernels.MAX_PENALTY:
        msg = f"SGM penalties K1 {preset.penalty_k1}, K2 {preset.penalty_k2} exceed the emulator's limit"
        raise ValueError(msg)
    acc = _workspace("acc", volume_shape, np.uint16)
    _kernels.aggregate_horizontal(cost, np.int16(p1), np.int16(p2), acc, num_disparities)  # writes every cell
    _kernels.aggregate_vertical(cost, np.int16(p1), np.int16(p2), acc, num_disparities)

    ref_l = img_l.astype(np.float32)
    ref_r = img_r.astype(np.float32)
    to_acc = ASIC_SCORE_UNIT * N_PATHS  # ASIC units of score differences -> S units
    to_acc_abs = ASIC_ABS_SCORE_UNIT * N_PATHS  # ASIC units of the score itself -> S units
    grad_l = _x_gradient(ref_l)
    grad_r = _x_gradient(ref_r)
    lk_half_w, lk_half_h = SUBPIXEL_HALF_WINDOW
    disparity, reason, score = _kernels.select(
        acc,
        num_disparities,
        shift,
        ref_l,
        ref_r,
        grad_l,
        grad_r,
        _window_sum(grad_l * grad_l, lk_half_w, lk_half_h),
        _window_sum(grad_r * grad_r, lk_half_w, lk_half_h),
        _window_sum(grad_l * ref_l, lk_half_w, lk_half_h),
        _window_sum(grad_r * ref_r, lk_half_w, lk_half_h),
        tex_count,
        float(preset.texture_count_thresh),
        preset.score_thresh_a * to_acc_abs,
        preset.score_thresh_b * to_acc_abs,
        preset.second_peak_thresh * to_acc,
        preset.neighbor_thresh * to_acc,
        preset.median_thresh * to_acc,
        preset.median_plus_increment * to_acc,
        preset.median_minus_decrement * to_acc,
        preset.lr_agree_thresh / LR_UNITS_PER_PX,
        lk_half_w,
        lk_half_h,
        SUBPIXEL_ITERATIONS,
    )
    score /= np.float32(to_acc_abs)
    return MatchResult(
        disparity_px=disparity,
        reject_reason=reason,
        score=score,
        disparity_range_px=(shift, shift + num_disparities - 1),
    )
