"""The light in the emulator's IR views, one source per kind, picked from a mapping by the config.

Two kinds of light reach the left and right IR imagers:

- the scene's own emitters (lamps, windows, sun, ambient IR), ``LAMP_LIGHTS[config.ambient_mode]``: the
  deterministic lamp pass ('analytic', ``glaresim.render.lamp_pass``) or Mitsuba's path tracer at ``spp``
  ('path', Monte Carlo noise independent between the views);
- the projector's dots, ``DOT_SOURCES[mode]``: the deterministic projector pass ('analytic',
  ``glaresim.render.projector_pass``; needs a vectorised Mitsuba variant) or Mitsuba's ``projector`` emitter,
  which the IR scene then holds, so its dots come out of the path tracer with the lamps ('path').

A source gives each view's radiance, or a ``TracedLight`` (a deterministic tracer and its camera rays);
``ir_radiance`` traces those whose rays agree in one pass (``trace_lights``, the same images as one pass
each) and sums the sources in order, the emitters' light first. A new kind of light is a new class and a
mapping entry, not a branch in the emulator.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import replace
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

import numpy as np

from glaresim.render.emulator_config import ir_continuations
from glaresim.render.lamp_pass import lamp_radiance, lamp_tracer
from glaresim.render.mitsuba_scene import translate
from glaresim.render.projector_pass import ProjectorPassConfig, projector_tracer, subpixel_side, trace_views

if TYPE_CHECKING:
    from glaresim.frame import Intrinsics
    from glaresim.render.emulator import Emulator
    from glaresim.render.mitsuba_scene import LoadedScene

__all__ = ["DOT_SOURCES", "LAMP_LIGHTS", "AnalyticDots", "LampPassLight", "LightSource", "PathTracedDots",
           "PathTracedLight", "TracedLight", "dot_mode", "ir_radiance", "radiance_is_deterministic", "trace_pair"]

_PAIRED_TRACE_MAX_RAYS = 848 * 480
"""Camera rays per view up to which the lamp and projector passes trace both views in one batch
(``trace_views``; the same images either way). Measured against a trace per view, same run: 0.53x the
time at 32x24 (corridor_L2), 0.72x at 212x120, 0.82-0.92x at 424x240 (L1/L2; L0 0.61x) and 0.96-0.97x at
848x480 (L1/L2) with ``glaresim.allocator.tune_allocator``'s malloc settings; under glibc's defaults the
848x480 batch took 1.28-1.34x (its buffers, above the 32 MB mmap threshold, were fresh pages every time)."""


class TracedLight(NamedTuple):
    """A deterministic pass's light, not traced yet: its tracer (``lamp_tracer``, ``projector_tracer``), the
    camera rays per pixel along each axis and the continuation settings."""

    tracer: Any
    subpixel: int
    rays: ProjectorPassConfig


class LightSource(Protocol):
    """One kind of IR light, for both views of a pose (``views``: left and right T_world_from_camera)."""

    def radiance(self, emulator: Emulator, mono: LoadedScene, views: Sequence[np.ndarray],
                 seeds: Sequence[int]) -> list[np.ndarray] | TracedLight | None:
        """Each view's radiance (``seeds``: the views' path-tracer seeds), a ``TracedLight``, or None."""
        ...

    def deterministic(self, emulator: Emulator, mono: LoadedScene) -> bool:
        """The light does not depend on the seeds (only the sensor noise then differs between renders)."""
        ...


class LampPassLight:
    """The emitters' direct light from the deterministic lamp pass (``glaresim.render.lamp_pass``): fixed
    samples, mirrors, glossy lobes and thin glass followed, no diffuse inter-reflection."""

    def radiance(self, emulator: Emulator, mono: LoadedScene, views: Sequence[np.ndarray],
                 seeds: Sequence[int]) -> list[np.ndarray] | TracedLight | None:
        cfg = emulator.config
        if not emulator._vectorised():  # a scalar variant: lamp_radiance says why it cannot
            return [lamp_radiance(mono.scene, emulator.intrinsics, view, cfg.lamp_pass, cfg.ambient_ir_radiance,
                                  emulator._occluders(mono)) for view in views]
        tracer = lamp_tracer(mono.scene, cfg.lamp_pass, cfg.ambient_ir_radiance, emulator._occluders(mono))
        if tracer is None:  # no lamp light: the image is 0
            return [np.zeros(emulator.intrinsics.shape, np.float32)] * 2
        return TracedLight(tracer, cfg.lamp_pass.subpixel, ir_continuations(cfg, cfg.lamp_pass.rays))

    def deterministic(self, emulator: Emulator, mono: LoadedScene) -> bool:
        return True


class PathTracedLight:
    """Everything the IR scene emits (and a ``projector`` emitter it holds), path traced at ``spp`` with each
    view's seed; 0 where the scene has no emitters."""

    def radiance(self, emulator: Emulator, mono: LoadedScene, views: Sequence[np.ndarray],
                 seeds: Sequence[int]) -> list[np.ndarray] | TracedLight | None:
        if not mono.has_emitters:
            return [np.zeros(emulator.intrinsics.shape, np.float32)] * 2
        return [emulator._render(mono, i, emulator.spp, seeds[i])[..., 0] for i in range(2)]

    def deterministic(self, emulator: Emulator, mono: LoadedScene) -> bool:
        return not mono.has_emitters


class AnalyticDots:
    """The projector's dots from the deterministic projector pass: the pattern looked up exactly at fixed
    sub-pixel rays (``glaresim.render.projector_pass``), the same pattern, pose and rays for both views."""

    def radiance(self, emulator: Emulator, mono: LoadedScene, views: Sequence[np.ndarray],
                 seeds: Sequence[int]) -> list[np.ndarray] | TracedLight | None:
        cfg = emulator.config
        pattern, hfov = emulator._pattern()
        dot_px = math.radians(cfg.pattern_config().dot_sigma_deg) * emulator.intrinsics.fx_px
        T_proj = views[0] @ translate(cfg.sensor.projector_offset_m)
        rays = ir_continuations(cfg, cfg.projector.sampling)
        tracer = projector_tracer(mono.scene, T_proj, pattern, hfov, cfg.projector.power)
        return TracedLight(tracer, rays.subpixel or subpixel_side(dot_px), rays)

    def deterministic(self, emulator: Emulator, mono: LoadedScene) -> bool:
        return True


class PathTracedDots:
    """Mitsuba's ``projector`` emitter, which ``Emulator`` puts in the IR scene: its dots are in the path
    tracer's images (``PathTracedLight``), so it adds nothing here."""

    def radiance(self, emulator: Emulator, mono: LoadedScene, views: Sequence[np.ndarray],
                 seeds: Sequence[int]) -> list[np.ndarray] | TracedLight | None:
        return None

    def deterministic(self, emulator: Emulator, mono: LoadedScene) -> bool:
        return False


LAMP_LIGHTS: Mapping[str, LightSource] = MappingProxyType({"analytic": LampPassLight(), "path": PathTracedLight()})
"""The scene's emitters' light by ``EmulatorConfig.ambient_mode``."""
DOT_SOURCES: Mapping[str, LightSource] = MappingProxyType({"analytic": AnalyticDots(), "path": PathTracedDots()})
"""The projector's dots by ``dot_mode``."""


def dot_mode(emulator: Emulator) -> str | None:
    """The ``DOT_SOURCES`` key of the emulator's dots: ``ProjectorConfig.mode``, 'path' where the analytic pass
    cannot run (a scalar variant), None with the projector off or at power 0."""
    p = emulator.config.projector
    if not (p.enabled and p.power > 0):
        return None
    return p.mode if p.mode == "path" or emulator._vectorised() else "path"


def _sources(emulator: Emulator) -> list[LightSource]:
    mode = dot_mode(emulator)
    lamps = LAMP_LIGHTS[emulator.config.ambient_mode]
    return [lamps] if mode is None else [lamps, DOT_SOURCES[mode]]


def radiance_is_deterministic(emulator: Emulator, mono: LoadedScene) -> bool:
    """The IR radiance does not depend on the seeds (every source's light is fixed); only the sensor noise then
    differs between renders."""
    return all(source.deterministic(emulator, mono) for source in _sources(emulator))


def ir_radiance(emulator: Emulator, mono: LoadedScene, T: np.ndarray,
                seeds: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) float32 radiance of the left and right IR views at pose T (``mono`` placed there): the sources'
    light summed, the emitters' first. Traced lights whose rays agree (the lamp and projector passes at
    848x480: one ray per pixel each) share one trace; small views are traced as a pair in one batch
    (``trace_pair``). The images are the same to the bit either way."""
    views = (T, T @ translate((emulator.config.sensor.baseline_m, 0.0, 0.0)))
    lights = [light for light in (source.radiance(emulator, mono, views, seeds) for source in _sources(emulator))
              if light is not None]
    groups: dict[tuple[int, ProjectorPassConfig], list[int]] = {}
    for i, light in enumerate(lights):
        if isinstance(light, TracedLight):
            groups.setdefault((light.subpixel, replace(light.rays, subpixel=None)), []).append(i)
    images: list[Any] = list(lights)
    for (n, rays), members in groups.items():
        pair = trace_pair([lights[i].tracer for i in members], emulator.intrinsics, views, n, rays)
        for k, i in enumerate(members):
            images[i] = [pair[0][k], pair[1][k]]
    left, right = images[0]
    for more in images[1:]:
        left, right = left + more[0], right + more[1]
    return left.astype(np.float32), right.astype(np.float32)


def trace_pair(tracers: Sequence[Any], intrinsics: Intrinsics, views: Sequence[np.ndarray], n: int,
               rays: ProjectorPassConfig) -> list[list[np.ndarray]]:
    """``[view][tracer]`` images of the deterministic passes (``trace_views``, ``n`` x ``n`` rays per pixel):
    both views in one batch up to ``_PAIRED_TRACE_MAX_RAYS`` camera rays per view, one view at a time above
    (the same bits)."""
    if intrinsics.width * intrinsics.height * n * n <= _PAIRED_TRACE_MAX_RAYS:
        return trace_views(tracers, intrinsics, views, n, rays)
    return [trace_views(tracers, intrinsics, [view], n, rays)[0] for view in views]
