"""The D435's colour camera: its intrinsics, its render (Mitsuba's 'rgb' variant) and its alignment to the
depth pixels through the exact depth, as librealsense aligns colour to depth.

The camera's axes are parallel to the left IR's and its centre sits at ``SensorConfig.rgb_offset_m`` (left-IR
frame). It is rendered ``EmulatorConfig.rgb_width`` wide (None: the depth's width up to ``DEFAULT_RGB_WIDTH``)
with its own field of view, then resampled to the depth's size (bilinear), so ``Frame.rgb`` has the depth's
size whatever the render's.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from glaresim.config import SensorConfig
from glaresim.frame import Intrinsics
from glaresim.render.emulator_config import DEFAULT_RGB_WIDTH
from glaresim.render.mitsuba_scene import translate

if TYPE_CHECKING:
    from glaresim.render.emulator import Emulator
    from glaresim.render.mitsuba_scene import LoadedScene

__all__ = ["align_rgb", "colour_image", "rgb_intrinsics", "to_srgb8"]


def rgb_intrinsics(sensor: SensorConfig, rgb_width: int | None) -> Intrinsics:
    """The colour camera's intrinsics as rendered: ``rgb_width`` wide (None: the depth's width up to
    ``DEFAULT_RGB_WIDTH``), its height in proportion to the depth's, ``sensor.rgb_hfov_deg`` across."""
    w = int(rgb_width or min(sensor.width, DEFAULT_RGB_WIDTH))
    return Intrinsics.from_hfov(w, max(1, round(sensor.height * w / sensor.width)), sensor.rgb_hfov_deg)


def colour_image(emulator: Emulator, rgb_scene: LoadedScene, T: np.ndarray, seed: int,
                 depth_gt_m: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 sRGB of the colour camera beside the left IR at pose T, aligned to the depth pixels
    through the exact depth ``depth_gt_m`` (H, W metres, 0 = miss); rendered by ``emulator._render``."""
    s = emulator.config.sensor
    emulator._place(rgb_scene, {"d435_rgb": T @ translate(s.rgb_offset_m)})
    linear = emulator._render(rgb_scene, 0, emulator.rgb_spp, seed)
    return align_rgb(to_srgb8(linear), emulator.rgb_intrinsics, emulator.intrinsics, depth_gt_m,
                     np.asarray(s.rgb_offset_m, dtype=np.float64))


def to_srgb8(linear: np.ndarray) -> np.ndarray:
    """(H, W, 3) linear RGB -> uint8 sRGB (clipped)."""
    x = np.clip(linear[..., :3], 0.0, 1.0)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return np.rint(srgb * 255.0).astype(np.uint8)


def align_rgb(rgb: np.ndarray, rgb_intr: Intrinsics, depth_intr: Intrinsics, depth_m: np.ndarray,
              rgb_offset_m: np.ndarray, far_m: float = 100.0) -> np.ndarray:
    """Colour of each depth pixel: back-project with the exact depth, project into the RGB camera.

    Args:
        rgb: (h, w, 3) uint8 image of the colour camera (``rgb_intr``).
        depth_m: (H, W) exact z-depth of the depth pixels (``depth_intr``), 0 = miss (taken at ``far_m``).
        rgb_offset_m: (3,) the colour camera's centre in the left-IR frame, metres.
    Returns:
        (H, W, 3) uint8; pixels outside the RGB field read 0 (black), as in librealsense's colour-to-depth
        alignment.
    """
    import cv2

    z = np.where(depth_m > 0, depth_m, far_m).astype(np.float32)
    pts = depth_intr.backproject_image(z) - rgb_offset_m.astype(np.float32)
    u = rgb_intr.fx_px * pts[..., 0] / pts[..., 2] + rgb_intr.cx_px
    v = rgb_intr.fy_px * pts[..., 1] / pts[..., 2] + rgb_intr.cy_px
    return cv2.remap(rgb, u.astype(np.float32), v.astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)


