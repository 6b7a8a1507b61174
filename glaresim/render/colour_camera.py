"""The D435's colour camera: its intrinsics, its render (Mitsuba's 'rgb' variant) and its alignment to the
depth pixels through the exact depth, as librealsense aligns colour to depth.

The camera's axes are parallel to the left IR's and its centre sits at ``SensorConfig.rgb_offset_m`` (left-IR
frame). It is rendered ``EmulatorConfig.rgb_width`` wide (None: the depth's width up to ``DEFAULT_RGB_WIDTH``)
with its own field of view, then resampled to the depth's size (bilinear), so ``Frame.rgb`` has the depth's
size whatever the render's.

Two models of the imager (``EmulatorConfig.rgb_camera``): None (revision 5) takes Mitsuba's ``rgb_spp``
path-traced estimate as it comes, at a fixed exposure of 1, sRGB-encoded without sensor noise; a
``glaresim.render.colour_isp.ColourCameraConfig`` denoises that estimate with Intel Open Image Denoise
(``denoise``: the same samples' first-hit albedo and shading normals from Mitsuba's ``aov`` integrator guide
it, so edges of geometry and texture stay sharp) and develops it through the imager's signal path
(``glaresim.render.colour_isp.develop``: auto exposure, shot and read noise, white balance, gamma).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING

import numpy as np

from glaresim.config import SensorConfig
from glaresim.errors import RenderError
from glaresim.frame import Intrinsics
from glaresim.render.colour_direct import colour_lamp_pass
from glaresim.render.colour_isp import ColourCameraConfig, develop, randomised
from glaresim.render.emulator_config import DEFAULT_RGB_WIDTH
from glaresim.render.mitsuba_scene import translate, use_variant

if TYPE_CHECKING:
    from glaresim.render.emulator import Emulator
    from glaresim.render.mitsuba_scene import LoadedScene

__all__ = ["align_rgb", "colour_image", "denoise", "guide_buffers", "imager_image", "lamp_pass_image", "rgb_intrinsics",
           "to_srgb8"]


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
    camera = emulator.config.rgb_camera
    if camera is not None and camera.direct == "lamp_pass":
        srgb = lamp_pass_image(rgb_scene, emulator.rgb_intrinsics, T @ translate(s.rgb_offset_m), seed, camera)
    elif camera is None:
        linear = emulator._render(rgb_scene, 0, emulator.rgb_spp, seed)
        srgb = to_srgb8(linear)
    else:
        with _one_render_thread():
            linear = emulator._render(rgb_scene, 0, emulator.rgb_spp, seed)
        srgb = imager_image(rgb_scene, linear, emulator.rgb_spp, seed, camera)
    return align_rgb(srgb, emulator.rgb_intrinsics, emulator.intrinsics, depth_gt_m,
                     np.asarray(s.rgb_offset_m, dtype=np.float64))


@contextmanager
def _one_render_thread() -> Iterator[None]:
    """Run drjit on one thread inside the block. Mitsuba's film adds a pixel's samples with atomic adds, in
    the order the threads reach them, so with two threads the same seed gave colour sums differing by ~1e-9,
    which the imager's gain and 8-bit rounding turned into a few values one level apart (corridor_L1 at
    160x96, tests/test_colour_camera.py's same-seed check). The render jobs' pool workers already run one
    thread each; under load the colour render took 0.31 s on either count (160x96, 6 spp), idle it is
    slower on one."""
    import drjit as dr

    threads = dr.thread_count()
    if threads == 1:
        yield
        return
    dr.set_thread_count(1)
    try:
        yield
    finally:
        dr.set_thread_count(threads)


def imager_image(rgb_scene: LoadedScene, linear: np.ndarray, spp: int, seed: int,
                 camera: ColourCameraConfig) -> np.ndarray:
    """(h, w, 3) uint8 of the colour imager model from the path-traced ``linear`` (h, w, >= 3) of
    ``rgb_scene``'s colour sensor (placed, rendered with ``spp`` samples and ``seed``): denoised (the guide
    buffers from the same samples), then developed with the frame's draw of the signal path and sensor noise
    (both from ``seed``, apart from the render's own use of it)."""
    colour = np.ascontiguousarray(linear[..., :3], dtype=np.float32)
    if camera.denoiser == "oidn":
        albedo, normal = guide_buffers(rgb_scene, spp, seed)
        colour = denoise(colour, albedo, normal, camera.denoise_quality)
    return _develop(colour, seed, camera)


def lamp_pass_image(rgb_scene: LoadedScene, intrinsics: Intrinsics, T_world_from_rgb: np.ndarray, seed: int,
                    camera: ColourCameraConfig) -> np.ndarray:
    """(h, w, 3) uint8 of the imager model with ``ColourCameraConfig.direct`` 'lamp_pass': the linear image of
    ``glaresim.render.colour_direct.colour_lamp_pass`` (the colour camera ``intrinsics`` at optical-frame pose
    ``T_world_from_rgb``; its indirect part denoised by ``camera.denoiser``), developed as ``imager_image``
    develops the path-traced one (the same draws from ``seed``)."""
    linear = colour_lamp_pass(rgb_scene, intrinsics, T_world_from_rgb, seed, camera.direct_pass, camera.denoiser,
                              camera.denoise_quality)
    return _develop(linear, seed, camera)


def _develop(colour: np.ndarray, seed: int, camera: ColourCameraConfig) -> np.ndarray:
    """``colour`` developed with the frame's draw of the signal path and its sensor noise, both from ``seed``."""
    draw_rng, noise_rng = (np.random.default_rng(s) for s in np.random.SeedSequence([seed, 0x1A9]).spawn(2))
    return develop(colour, randomised(camera.isp, draw_rng), noise_rng)


_AOV_INTEGRATORS: dict[str, object] = {}
"""Mitsuba ``aov`` integrators (first hit's albedo and shading normal), one per variant."""


def guide_buffers(rgb_scene: LoadedScene, spp: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """((h, w, 3) albedo, (h, w, 3) shading normal, world frame) float32 of the first hit seen by
    ``rgb_scene``'s colour sensor: Mitsuba's ``aov`` integrator with the colour render's sample count and
    seed, so the pixel filter averages the same sub-pixel positions as the colour (0 where a ray misses)."""
    import drjit as dr

    mi = rgb_scene.module
    integrator = _AOV_INTEGRATORS.get(mi.__name__)
    if integrator is None:  # made once per process (loading it switches to the 'rgb' variant)
        integrator = _AOV_INTEGRATORS[mi.__name__] = use_variant("rgb").load_dict(
            {"type": "aov", "aovs": "albedo:albedo,normal:sh_normal"})
    sensor = rgb_scene.scene.sensors()[0]
    seed_u32 = dr.opaque(mi.UInt32, seed) if hasattr(mi, "UInt32") else seed
    aov = np.array(integrator.render(rgb_scene.scene, sensor, seed=seed_u32, spp=spp), dtype=np.float32)
    return np.ascontiguousarray(aov[..., 0:3]), np.ascontiguousarray(aov[..., 3:6])


def denoise(colour: np.ndarray, albedo: np.ndarray | None = None, normal: np.ndarray | None = None,
            quality: str = "fast") -> np.ndarray:
    """(H, W, 3) float32 linear ``colour`` denoised by Intel Open Image Denoise's ``RT`` filter (HDR input),
    guided by the first hit's ``albedo`` and ``normal`` (each (H, W, 3) float32 or None); ``quality``
    'fast', 'balanced' or 'high'. RenderError where ``pyoidn`` is not installed."""
    try:
        import pyoidn
    except ImportError as err:
        msg = "the colour camera's denoiser 'oidn' needs the pyoidn package (pip install pyoidn)"
        raise RenderError(msg, key="rgb_camera.denoiser") from err
    colour = np.ascontiguousarray(colour, dtype=np.float32)
    out = pyoidn.denoise(colour, albedo, normal, hdr=True, quality=quality)
    return np.asarray(out, dtype=np.float32)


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


