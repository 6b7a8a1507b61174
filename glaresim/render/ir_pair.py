"""The IR pair and its depth: radiance -> the imagers' 10-bit counts -> the D4 matcher -> depth in metres.

The left and right views form a rectified pair (the right camera at +baseline along the left camera's x axis).
Each view's radiance is blurred by the lens PSF, exposed by auto-exposure metering the left view, digitised
with shot and read noise (``glaresim.render.ir_sensor``; on its own raw grid, resampled onto the rectified one
as the D4 rectifies, unless ``IRSensorConfig.rectify_offsets_px`` is None), and matched
(``glaresim.stereo.match``); depth = fx B / d, rounded to the camera's millimetres. The seeds of a frame and of
its temporal reference's measurements come from here too, so they never meet.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from glaresim.frame import Intrinsics
from glaresim.render.emulator_config import EmulatorConfig
from glaresim.render.ir_sensor import blur, despeckle, digitize, digitize_rectified, exposure_e_per_radiance

__all__ = ["REFERENCE_STREAM", "Measurement", "frame_seeds", "measure", "output_counts", "reference_seeds"]

REFERENCE_STREAM = 0x7E3F
"""Tag that sets the temporal reference's seeds apart from the frame's (non-zero: SeedSequence pads short
entropy with zeros, so [seed, frame_index, 0, 0] could meet [seed, frame_index])."""


def frame_seeds(seed: int, frame_index: int, n: int) -> list[int]:
    """The ``n`` seeds of a frame (left and right path tracer, sensor noise, RGB)."""
    return [int(s) for s in np.random.SeedSequence([seed, frame_index]).generate_state(n)]


def reference_seeds(seed: int, frame_index: int, k: int) -> list[int]:
    """Left, right and noise seeds of the temporal reference's k-th measurement."""
    return [int(s) for s in np.random.SeedSequence([seed, frame_index, REFERENCE_STREAM, k]).generate_state(3)]


class Measurement(NamedTuple):
    """What one IR render + match gives: depth (H, W) float32 metres, the 10-bit pair, AE, the match."""

    depth_m: np.ndarray
    ir_left: np.ndarray
    ir_right: np.ndarray
    exposure: float
    match: Any


def measure(config: EmulatorConfig, intrinsics: Intrinsics, preset: Any, rad_left: np.ndarray,
            rad_right: np.ndarray, noise_seed: int) -> Measurement:
    """The pair's radiance -> IR counts -> match -> depth.

    Args:
        config: the emulator's settings (``ir``, ``psf_in_film``, the matcher's, the sensor's depth range).
        intrinsics: the IR views' (rectified) intrinsics.
        preset: the D4 preset (``glaresim.stereo.get_preset(config.preset)``).
        rad_left, rad_right: (H, W) float32 radiance of the views (before the lens PSF unless it is in the film).
        noise_seed: seeds the sensor noise of both views (same seed, same bytes).
    """
    from glaresim.stereo import depth_m_to_mm, disparity_to_depth_m, match

    cfg, s = config, config.sensor
    psf_px = 0.0 if cfg.psf_in_film else math.radians(cfg.ir.psf_sigma_deg) * intrinsics.fx_px
    # the AE meters the left view without Monte Carlo fireflies (IRSensorConfig.ae_despeckle)
    metered = blur(despeckle(rad_left), psf_px) if cfg.ir.ae_despeckle else None
    if psf_px > 0:
        rad_left, rad_right = blur(rad_left, psf_px), blur(rad_right, psf_px)
    rng = np.random.default_rng(noise_seed)
    exposure = exposure_e_per_radiance(rad_left if metered is None else metered, cfg.ir)
    if cfg.ir.rectify_offsets_px is None:
        ir_left = digitize(rad_left, exposure, rng, cfg.ir)
        ir_right = digitize(rad_right, exposure, rng, cfg.ir)
    else:
        off = cfg.ir.rectify_offsets_px
        ir_left = digitize_rectified(rad_left, exposure, rng, cfg.ir, off[:2])
        ir_right = digitize_rectified(rad_right, exposure, rng, cfg.ir, off[2:])
    result = match(ir_left, ir_right, preset, num_disparities=cfg.num_disparities,
                   cost_rounding=cfg.cost_rounding, census_bit=cfg.census_bit)
    depth = disparity_to_depth_m(result.disparity_px, intrinsics.fx_px, s.baseline_m, s.depth_min_m, s.depth_max_m)
    depth_m = (depth_m_to_mm(depth).astype(np.float32) * np.float32(s.depth_units_m)).astype(np.float32)
    return Measurement(depth_m, ir_left, ir_right, exposure, result)


def output_counts(counts: np.ndarray, config: EmulatorConfig) -> np.ndarray:
    """The ``ir.bits`` counts as ``Frame.ir_left/ir_right`` carry them: ``ir_output_bits`` 8 (uint8) or 10
    (uint16)."""
    shift = config.ir.bits - config.ir_output_bits
    return (counts >> shift).astype(np.uint8 if config.ir_output_bits == 8 else np.uint16)

