"""The emulator's Mitsuba scenes: the variant per mode, the D435's sensors, loading, placing, rendering.

A mode is 'mono' (the IR views and the exact pass, 850 nm) or 'rgb' (the colour camera); each is loaded once
per emulator with its own variant (``glaresim.render.backend.setup_mitsuba``, set up once per process). The
sensors' poses are parameters, so frames move them without loading the scene again; a render's seed goes in
as an opaque value, so new seeds do not recompile.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from glaresim.errors import RenderError, SceneError
from glaresim.frame import Intrinsics
from glaresim.render.scene_dict import clean_scene_dict, mitsuba_to_world

__all__ = ["RESERVED_KEYS", "LoadedScene", "is_vectorised", "load_scene", "mitsuba_module", "place",
           "render_sensor", "rfilter", "sampler_dict", "sensor_dict", "translate", "use_variant", "variant_module"]

RESERVED_KEYS = frozenset({"d435_left", "d435_right", "d435_rgb", "d435_projector", "d435_ambient"})
"""Scene dict keys the emulator adds itself (its sensors, the path-traced projector, the ambient light)."""

_SETUPS: dict[str, Any] = {}


def use_variant(mode: str) -> Any:
    """Activate the 'mono' or 'rgb' Mitsuba variant (set up once per process); returns ``mi``.

    Switching reloads Mitsuba's Python modules (~0.1-0.3 s), so frames switch only to load a scene; the
    renders call the loaded scene's own integrator, which works whatever variant is active.
    """
    setup = _SETUPS.get(mode)
    if setup is None:
        from glaresim.render.backend import setup_mitsuba

        setup = setup_mitsuba(mode)
        _SETUPS[mode] = setup
    mi = setup.mi
    if mi.variant() != setup.variant:
        mi.set_variant(setup.variant)
    return mi


def mitsuba_module(mode: str) -> Any:
    """``mi`` as set up for a mode (``use_variant``), without switching the active variant."""
    if mode not in _SETUPS:
        return use_variant(mode)
    return _SETUPS[mode].mi


def variant_module(mode: str) -> Any:
    """The compiled module of the mode's variant (``mitsuba.llvm_ad_mono`` ...): its classes, no switch."""
    setup = _SETUPS.get(mode)
    if setup is None:
        use_variant(mode)
        setup = _SETUPS[mode]
    return getattr(setup.mi, setup.variant)


def is_vectorised(mode: str = "mono") -> bool:
    """The mode's Mitsuba variant is a vectorised one (llvm/cuda), as the deterministic passes need (True before
    the mode is set up)."""
    setup = _SETUPS.get(mode)
    return setup is None or not setup.variant.startswith("scalar")


def translate(offset_m: Sequence[float]) -> np.ndarray:
    """(4, 4) translation by ``offset_m`` (metres, in the frame it is right-multiplied onto)."""
    T = np.eye(4)
    T[:3, 3] = offset_m
    return T


def sensor_dict(mi: Any, intr: Intrinsics, spp: int, pixel_format: str, offset_m: Sequence[float],
                psf_px: float = 0.0) -> dict[str, Any]:
    """A perspective sensor of ``intr`` at ``offset_m`` (placed later), ``spp`` samples per pixel."""
    # Distinct start poses: Mitsuba merges plugins with identical properties into one object.
    return {
        "type": "perspective", "fov": intr.hfov_deg, "fov_axis": "x",
        "to_world": mi.ScalarTransform4f(mitsuba_to_world(translate(offset_m))),
        "film": {"type": "hdrfilm", "width": intr.width, "height": intr.height, "pixel_format": pixel_format,
                 "rfilter": rfilter(psf_px)},
        "sampler": sampler_dict(spp),
    }


def sampler_dict(spp: int) -> dict[str, Any]:
    """Mitsuba sampler of ``spp`` samples per pixel: ``stratified`` where spp is a power of 4 (1, 4, 16, ...),
    which it needs (it rounds any other count to one, 2 to 4, with only a log warning); ``multijitter``
    (correlated multi-jittered, any count) otherwise."""
    if spp >= 1 and 4 ** round(math.log(spp, 4)) == spp:
        return {"type": "stratified", "sample_count": spp}
    return {"type": "multijitter", "sample_count": spp}


def rfilter(psf_px: float) -> dict[str, Any]:
    """Film reconstruction filter: the lens PSF convolved with the pixel's box (variance sigma^2 + 1/12 px^2).

    Splatting each sample through the PSF lets a pixel average the samples of its neighbours too, which is
    what keeps sub-pixel dots from turning into sampling noise at low spp; 0: a plain box (pixel area).
    """
    if psf_px <= 0:
        return {"type": "box"}
    return {"type": "gaussian", "stddev": math.sqrt(psf_px**2 + 1.0 / 12.0)}


@dataclass
class LoadedScene:
    """A loaded Mitsuba scene of one mode and what the emulator keeps with it."""

    scene: Any
    params: Any
    """``mi.traverse(scene)``: the sensors' (and projector's) ``to_world``."""
    sensor_keys: tuple[str, ...]
    projector_key: str | None
    module: Any
    """The variant's compiled module (ScalarTransform4f, UInt32 of the scene's variant)."""
    has_emitters: bool = True
    """The scene holds emitters (lamps, sun, ambient, the path-traced projector): render the path tracer."""
    occluders: Any = None
    """``glaresim.render.lamp_pass.split_occluders`` of the scene, made on the first lamp pass by
    ``Emulator._occluders`` (False: the scene cannot be split); for a colour scene, those of
    ``colour_direct``'s lamp pass by its ``glass_shadows`` mode (a dict)."""


def load_scene(mi: Any, mode: str, source: Mapping[str, Any], name: str, max_depth: int,
               sensors: Mapping[str, dict[str, Any]], emitters: Mapping[str, dict[str, Any]],
               rr_depth: int | None = None, solid_glass: str = "refract") -> LoadedScene:
    """Load ``source`` (shapes and emitters, world frame) with ``sensors`` (in order) and the emulator's own
    ``emitters`` added, under a path tracer of ``max_depth`` (``volpath`` where thin glass became masks),
    Russian roulette from path depth ``rr_depth`` (None: Mitsuba's default, 5). ``solid_glass``: 'refract'
    keeps solid glass refracting, 'thin' renders it as thin glass (``glaresim.render.scene_dict``; the emulator
    asks for it in the IR scene only, ``EmulatorConfig.ir_solid_glass``).

    SceneError where the dict uses a ``RESERVED_KEYS`` key; RenderError where Mitsuba cannot load it.
    """
    scene_dict, thin_glass = clean_scene_dict(source, mi, solid_glass)
    if set(scene_dict) & RESERVED_KEYS:
        raise SceneError("scene dict uses a key reserved by the emulator ('d435_*')")
    scene_dict["integrator"] = {"type": "volpath" if thin_glass else "path", "max_depth": max_depth}
    if rr_depth is not None:
        scene_dict["integrator"]["rr_depth"] = int(rr_depth)
    scene_dict.update(sensors)
    scene_dict.update(emitters)
    try:
        # optimize=False: Mitsuba's default merges dict shapes with identical BSDFs (the glass cubes of a
        # corridor) into one shape with an empty id, and the exact pass then labels their pixels as the
        # unknown id's class (matte, 1) instead of glass (4); nothing else it renders changes
        mi_scene = mi.load_dict(scene_dict, optimize=False)
    except Exception as err:
        raise RenderError(f"Mitsuba could not load scene {name!r} ({mode}): {err}") from err
    projector_key = "d435_projector" if "d435_projector" in emitters else None
    return LoadedScene(mi_scene, mi.traverse(mi_scene), tuple(sensors), projector_key, variant_module(mode),
                       len(mi_scene.emitters()) > 0)


def place(loaded: LoadedScene, poses: Mapping[str, np.ndarray]) -> None:
    """Move the scene's sensors (and projector), by key, to (4, 4) T_world_from_camera poses."""
    for key, T in poses.items():
        loaded.params[f"{key}.to_world"] = loaded.module.ScalarTransform4f(mitsuba_to_world(T))
    loaded.params.update()


def render_sensor(loaded: LoadedScene, sensor_index: int, spp: int, seed: int) -> np.ndarray:
    """(H, W, C) float32 image of one sensor; the seed goes in as an opaque UInt32 (no re-compile)."""
    import drjit as dr

    sensor = loaded.scene.sensors()[sensor_index]
    seed_u32 = dr.opaque(loaded.module.UInt32, seed) if hasattr(loaded.module, "UInt32") else seed
    image = loaded.scene.integrator().render(loaded.scene, sensor, seed=seed_u32, spp=spp, develop=True,
                                             evaluate=True)
    return np.array(image, dtype=np.float32)
