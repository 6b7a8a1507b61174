"""Frame producers: the default one (scene build + emulator, cached per process) and loading one by name."""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import os
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from glaresim.dataset.format import canonical_json
from glaresim.errors import ConfigError, SceneError
from glaresim.frame import Frame

__all__ = [
    "DEFAULT_PRODUCER",
    "EMULATOR_REVISION",
    "FrameProducer",
    "check_trajectories",
    "emulator_config",
    "frame_seed",
    "producer_ref",
    "render_frame",
    "resolve_producer",
    "spec_hash",
    "with_reference_renders",
    "with_rgb_spp",
    "with_rgb_width",
]


DEFAULT_PRODUCER = "glaresim.jobs:render_frame"
"""The frame producer a job uses unless told otherwise (scene build + emulator)."""
EMULATOR_REVISION = 6
"""Revision of what the emulator makes of a given (scene, pose, config); bumped by any change that alters
frames (renderer physics, matcher calibration). It is part of every job's config hash, so a resumed job
or a cache never mixes frames of two revisions. 1: up to the score-difference unit 1/16; 2: 1/8
(glaresim.stereo.matcher.ASIC_SCORE_UNIT); 3: all-pass IR imagers with the deterministic lamp pass, mean
auto-exposure at the D435's set point, Zabih-Woodfill census bits, costs rounded up, views resampled from
their own raw grids, reference-matched dots (revision 2 is no longer available: it last lived in commit
4d515e1; docs/emulator-revisions.md); 4: the lamp pass with one point per emitter, the RGB rendered at most
424 wide (for speed; ``glaresim.render.emulator.revision_config(3, config)`` undoes them); 5: glossy lobe
samples shared by the IR views (hashed by the hit's world cell, 2 per continuation), the RGB rendered at most
320 wide with paths of at most 3 segments (``revision_config(4, config)`` undoes them); 6: the colour imager
model (``glaresim.render.colour_isp``: denoised, auto-exposed, white-balanced, with sensor noise; paths of 8
segments) instead of the raw 4-spp estimate, depth, IR and labels unchanged (``revision_config(5, config)``
undoes it). It is also
``glaresim.render.emulator.CURRENT_REVISION``, the revision ``revision_config`` leaves as it is."""


class FrameProducer(Protocol):
    """Makes one frame: ``(spec, seed, frame_index, config) -> Frame``.

    Must be deterministic in its arguments (same arguments, same arrays) and importable by name
    (``module:function``) so process-pool and Ray workers can load it.
    """

    def __call__(self, spec: str, seed: int, frame_index: int, config: Any) -> Frame: ...


def frame_seed(seed: int, frame_index: int) -> int:
    """Per-frame emulator seed: the first 32-bit word of numpy SeedSequence([seed, frame_index])."""
    return int(np.random.SeedSequence([int(seed), int(frame_index)]).generate_state(1, np.uint32)[0])


# ------------------------------------------------------------------------------------ default producer

_EMULATOR_CACHE: dict[tuple[str, int, str], Any] = {}


def _scene_api() -> Any:
    try:
        return importlib.import_module("glaresim.scene")
    except ImportError as err:
        msg = f"the default frame producer needs glaresim.scene, which cannot be imported ({err})"
        raise SceneError(msg) from err


def spec_hash(spec: str) -> str:
    """sha256 of a scene spec's canonical content (glaresim.scene.load_spec), so renamed copies of one
    spec hash alike and edited specs do not."""
    loaded = _scene_api().load_spec(spec)
    return hashlib.sha256(canonical_json(loaded).encode()).hexdigest()


_THREADS_LIMITED: list[int] = []


def _limit_threads() -> None:
    """In a pool worker (GLARESIM_THREADS set by the pool), cap drjit's and OpenCV's thread pools so N
    workers do not oversubscribe the cores (numba reads NUMBA_NUM_THREADS, set before it is imported)."""
    threads = os.environ.get("GLARESIM_THREADS")
    if not threads or _THREADS_LIMITED:
        return
    import cv2

    from glaresim.render.backend import setup_mitsuba

    setup_mitsuba("mono")  # picks the libLLVM before drjit is imported
    import drjit

    drjit.set_thread_count(int(threads))
    cv2.setNumThreads(int(threads))
    _THREADS_LIMITED.append(int(threads))


def _emulator_for(spec: str, seed: int, config: Any) -> tuple[Any, Any, str]:
    """(Scene, Emulator, spec hash) for a spec, built once per worker process and reused by its frames."""
    key = (spec, int(seed), canonical_json(config))
    if key not in _EMULATOR_CACHE:
        _limit_threads()
        from glaresim.render.emulator import Emulator

        scene_api = _scene_api()
        spec_obj = scene_api.load_spec(spec)
        scene = scene_api.build(spec_obj, int(seed))
        _EMULATOR_CACHE.clear()  # one scene at a time: a worker's shards of one spec mostly run back to back
        _EMULATOR_CACHE[key] = (scene, Emulator(scene, config, scene_seed=int(seed)),
                                hashlib.sha256(canonical_json(spec_obj).encode()).hexdigest())
    return _EMULATOR_CACHE[key]


def render_frame(spec: str, seed: int, frame_index: int, config: Any) -> Frame:
    """The default producer: build the scene with ``seed`` (cached per worker) and emulate the D435 at
    trajectory pose ``frame_index``; the emulator seeds its samplers and noise from
    SeedSequence([seed, frame_index]); timestamp from the scene's ``timestamps_s``."""
    scene, emulator, spec_h = _emulator_for(spec, seed, config)
    trajectory = list(scene.trajectory)
    if not 0 <= frame_index < len(trajectory):
        msg = (f"scene trajectory has {len(trajectory)} poses; frame index {frame_index} is out of range "
               "(render fewer --frames or set camera.frames in the spec)")
        raise SceneError(msg, key=spec, frame=frame_index)
    frame = emulator.frame(trajectory[frame_index], seed=int(seed), frame_index=int(frame_index),
                           timestamp_s=float(scene.timestamps_s[frame_index]))
    meta = {**dict(frame.meta), "scene": scene.name, "glare_level": scene.glare_level, "spec_hash": spec_h}
    return dataclasses.replace(frame, meta=meta)


def check_trajectories(specs: Sequence[str], frames: int, seed: int | Sequence[int], stride: int = 1,
                       burst: int = 1) -> None:
    """Raise SceneError before any rendering when a spec's trajectory (built with each seed) has fewer than
    the ``(frames - 1) * stride + burst`` poses the default producer renders."""
    scene_api = _scene_api()
    seeds = [int(seed)] if isinstance(seed, int | np.integer) else [int(x) for x in seed]
    need = (frames - 1) * stride + burst
    for spec in specs:
        for sd in seeds:
            n = len(scene_api.build(scene_api.load_spec(spec), sd).trajectory)
            if n < need:
                flags = f"--frames {frames} --stride {stride}" + (f" --burst {burst}" if burst > 1 else "")
                msg = (f"scene trajectory (seed {sd}) has {n} poses, fewer than the {need} that {flags} needs "
                       "(render fewer frames, a smaller stride, or set camera.frames)")
                raise SceneError(msg, key=spec)


def emulator_config(width: int, height: int, spp: int | None = None, reference_renders: int = 0) -> Any:
    """An ``EmulatorConfig`` for a ``width`` x ``height`` D435 (same fields of view; other fields at their
    defaults; ``spp`` None = the emulator's resolution-dependent default; ``reference_renders`` > 0 stores
    the temporal reference of that many renders in every frame, see ``with_reference_renders``)."""
    from glaresim.render.emulator import EmulatorConfig, with_resolution

    config = with_resolution(EmulatorConfig(), int(width), int(height))
    config = config if spp is None else dataclasses.replace(config, spp=int(spp))
    return with_reference_renders(config, reference_renders)


def with_reference_renders(config: Any, renders: int) -> Any:
    """``config`` with ``reference_renders = renders``: each frame of the job then carries the temporally
    filtered reference (median of that many more renders of its pose) in ``extras['depth_ref_temporal_m']``,
    stored as the EXR channel ``extras.depth_ref_temporal_m``. The field is part of the config, so of the
    config hash (0, the default, leaves the hash as it was). ``renders`` 0 returns ``config`` unchanged.

    Raises:
        ConfigError: ``renders`` < 0, or > 0 with a config that has no ``reference_renders`` field (a custom
            producer's config).
    """
    renders = int(renders)
    if renders < 0:
        msg = f"reference_renders must be >= 0, got {renders}"
        raise ConfigError(msg, key="reference_renders")
    if renders == 0:
        return config
    return _with_field(config, "reference_renders", renders)


def with_rgb_width(config: Any, width: int | None) -> Any:
    """``config`` with the RGB camera rendered ``width`` pixels wide (``EmulatorConfig.rgb_width``; part of
    the config hash); None returns ``config`` unchanged.

    Raises:
        ConfigError: a config without an ``rgb_width`` field (a custom producer's), or a bad width.
    """
    if width is None:
        return config
    return _with_field(config, "rgb_width", int(width))


def with_rgb_spp(config: Any, spp: int | None) -> Any:
    """``config`` with the RGB camera's samples per pixel ``spp`` (``EmulatorConfig.rgb_spp``; part of the
    config hash); None returns ``config`` unchanged.

    Raises:
        ConfigError: a config without an ``rgb_spp`` field (a custom producer's), or ``spp`` < 1 (the
            config's own check).
    """
    if spp is None:
        return config
    return _with_field(config, "rgb_spp", int(spp))


def with_ir_solid_glass(config: Any, mode: str | None) -> Any:
    """``config`` with the IR views' solid-glass model ``mode`` (``EmulatorConfig.ir_solid_glass``: 'refract',
    the default, or 'thin', where cups and bottles pass the dots to what is behind them; part of the config
    hash where not the default); None returns ``config`` unchanged.

    Raises:
        ConfigError: a config without an ``ir_solid_glass`` field (a custom producer's), or an unknown mode
            (the config's own check).
    """
    if mode is None:
        return config
    return _with_field(config, "ir_solid_glass", str(mode))


def with_rgb_direct(config: Any, mode: str | None) -> Any:
    """``config`` with the colour camera's linear image made by ``mode`` (``ColourCameraConfig.direct``,
    ``glaresim.render.colour_isp.DIRECT_MODES``: 'path', the default, path traces every light; 'lamp_pass'
    takes the lamps' direct light from a deterministic pass and the indirect light from a coarse denoised
    estimate); part of the config hash where not the default. None returns ``config`` unchanged.

    Raises:
        ConfigError: a config without an ``rgb_camera`` field (a custom producer's) or with ``rgb_camera``
            None (revision 5's stream, which has no colour camera model), key 'rgb_camera.direct'; or an
            unknown mode (``ColourCameraConfig``'s own check).
    """
    if mode is None:
        return config
    fields = {f.name for f in dataclasses.fields(config)} if dataclasses.is_dataclass(config) else set()
    camera = getattr(config, "rgb_camera", None) if "rgb_camera" in fields else None
    if camera is None:
        why = "its rgb_camera is None (revision 5)" if "rgb_camera" in fields else "it has no rgb_camera field"
        msg = (f"rgb_camera.direct {mode!r} needs a config with a colour camera model (an EmulatorConfig's "
               f"rgb_camera); {type(config).__name__} cannot take one: {why}")
        raise ConfigError(msg, key="rgb_camera.direct")
    return dataclasses.replace(config, rgb_camera=dataclasses.replace(camera, direct=str(mode)))


def with_render_flags(config: Any, *, solid_glass: str | None = None, rgb_direct: str | None = None) -> Any:
    """``config`` with the emulator flags a dataset's provenance records (``glaresim.dataset.provenance``):
    ``glaresim render --ir-solid-glass`` (``with_ir_solid_glass``) and ``--rgb-direct`` (``with_rgb_direct``);
    None leaves a field as it is. The one place the render command, the model card's hash check and
    ``pipeline.model`` build a job's config from its flags."""
    return with_rgb_direct(with_ir_solid_glass(config, solid_glass), rgb_direct)


def _with_field(config: Any, name: str, value: Any) -> Any:
    """``dataclasses.replace(config, name=value)``, or ConfigError where ``config`` has no such field."""
    if not (dataclasses.is_dataclass(config) and name in {f.name for f in dataclasses.fields(config)}):
        msg = f"{name} needs a config with a {name!r} field (an EmulatorConfig); {type(config).__name__} has none"
        raise ConfigError(msg, key=name)
    return dataclasses.replace(config, **{name: value})


def resolve_producer(ref: str | FrameProducer) -> FrameProducer:
    """A producer from ``'module:function'`` (or the callable itself)."""
    if callable(ref):
        return ref
    module_name, _, attr = str(ref).partition(":")
    if not module_name or not attr:
        msg = f"producer must be given as 'module:function', got {ref!r}"
        raise ConfigError(msg, key="producer")
    try:
        fn = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as err:
        msg = f"cannot load frame producer {ref!r} ({err})"
        raise ConfigError(msg, key="producer") from err
    if not callable(fn):
        msg = f"frame producer {ref!r} is not callable"
        raise ConfigError(msg, key="producer")
    return fn


def producer_ref(producer: str | FrameProducer) -> str:
    """The ``module:function`` name of a producer (what manifests and config hashes record)."""
    if isinstance(producer, str):
        return producer
    if producer is render_frame:
        return DEFAULT_PRODUCER  # the name manifests have always recorded, whichever module defines it
    return f"{producer.__module__}:{producer.__qualname__}"
