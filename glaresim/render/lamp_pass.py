"""Deterministic lamp light: the scene's own emitters as the IR cameras see them, without Monte Carlo noise.

With the all-pass imager (``IRSensorConfig.visible_response``) the lamps light the whole corridor in the IR
views, and that light is what a D435 matches on where the dots are faint. Path traced at 4 spp it carried
a relative noise of 38 % (median, corridor_L0 at 848x480; 60 % with direct light only) against a texture
contrast of 19 %, and the noise is independent between the two views: the matcher then failed on it
(corridor_L0 holes 29 % -> 62 %). This pass computes the lamps' *direct* light with fixed samples, the same
in both views, on the projector pass's camera rays (``glaresim.render.projector_pass.trace_camera``):

1. at each hit, for every emitter of the scene, ``samples x samples`` fixed stratified points on it
   (Mitsuba's ``Emitter.sample_direction``: area lamps, sky panels, the sun, a constant environment), the
   BSDF evaluated by Mitsuba and a shadow ray that crosses thin glass with its null transmission; a
   uniform environment (``ambient_radiance``) adds diffuse albedo x its radiance, unoccluded;
2. an emitter hit by the camera ray (a lamp panel, or its image in a mirror floor) adds its radiance;
3. mirror and glossy lobes and thin glass are followed as for the projector: a polished floor shows the
   lit walls and the lamps at their mirror depth, glass what is behind it and a faint reflection.

Left out: light after a diffuse bounce (inter-reflection), about a third of a white corridor's light; it
is smooth and carries no texture of its own. Frames: the scene dict's world frame; optical-frame poses.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from glaresim.errors import ConfigError, RenderError
from glaresim.frame import Intrinsics, check_pose
from glaresim.render.projector_pass import ProjectorPassConfig, RayBatches, _channel0, trace_camera

__all__ = ["LampPassConfig", "Occluders", "lamp_radiance", "lamp_tracer", "split_occluders"]


@dataclass(frozen=True)
class LampPassConfig:
    """Sampling of the deterministic lamp pass."""

    samples: int = 1
    """Fixed points per emitter along each axis of its sample square (samples^2 shadow rays per emitter).
    1 (revision 4: the centre of each lamp) against revision 3's 2 (2 x 2): half the frame time at 848x480,
    and HR/SR within 0.16 points of revision 3 at every level (``benchmarks/bench_fidelity.py
    --lamp-samples``), less than 2 x 2 itself is off a converged 4 x 4 (0.2-0.3 points at L2)."""
    subpixel: int = 1
    """Camera rays per pixel along each axis (1: the pixel centre; lamp light has no sub-pixel detail
    except texture, which the lens blur softens anyway)."""
    rays: ProjectorPassConfig = field(default_factory=ProjectorPassConfig)
    """Continuation through mirror/glossy lobes and glass (the projector pass's settings)."""

    def __post_init__(self) -> None:
        if self.samples < 1 or self.subpixel < 1:
            raise ConfigError("LampPassConfig.samples and subpixel must be >= 1", key="lamp_pass.samples")


@dataclass(frozen=True)
class Occluders:
    """A loaded scene's shapes in two more Mitsuba scenes, for shadow rays: ``opaque`` (every shape whose BSDF
    is not thin glass) and ``glass`` (the thin-glass ``mask`` shapes; None where there are none). The shape
    objects are shared with the scene they come from; only the ray-tracing acceleration structures are new.
    """

    opaque: Any
    glass: Any | None


def _thin_glass_split(mi_scene: Any) -> tuple[list, list] | None:
    """(thin-glass shapes, the other shapes) of a loaded scene: a thin pane is a shape whose BSDF has the
    Null flag (``glaresim.render.scene_dict``'s ``mask``); None where a shape could stand for others (an
    instance), whose BSDF cannot be read from the shape."""
    import mitsuba as mi

    shapes = list(mi_scene.shapes())
    if any(sh.shape_type() == mi.ShapeType.Invalid for sh in shapes):
        return None
    glass, opaque = [], []
    for sh in shapes:
        (glass if mi.has_flag(sh.bsdf().flags(), mi.BSDFFlags.Null) else opaque).append(sh)
    return glass, opaque


def split_occluders(mi_scene: Any, solid_glass: bool = False) -> Occluders | None:
    """The scene's shadow-ray occluders split into opaque and thin-glass scenes (:class:`Occluders`); None
    where a shape could stand for others (an instance), whose BSDF the split cannot read. With
    ``solid_glass``, meshes of solid glass (``dielectric``, ``roughdielectric``) join the glass scene as copies
    whose BSDF is the thin-glass mask of one air-glass interface (``scene_dict.solid_glass_mask_mesh``), so a
    shadow ray crosses each of their faces with its Fresnel transmission instead of stopping."""
    import mitsuba as mi

    from glaresim.render.scene_dict import solid_glass_mask_mesh

    split = _thin_glass_split(mi_scene)
    if split is None:
        return None
    glass, opaque = split
    if solid_glass:
        masks = [solid_glass_mask_mesh(sh, mi) if isinstance(sh, mi.Mesh) else None for sh in opaque]
        glass = glass + [m for m in masks if m is not None]
        opaque = [sh for sh, m in zip(opaque, masks, strict=True) if m is None]

    def scene_of(group: list) -> Any:
        # the loader renames each object to its key: the shapes keep their ids (the exact pass's material
        # and shape ids read them), whatever keys the dict needs
        ids = [sh.id() for sh in group]
        scene = mi.load_dict({"type": "scene", **{f"shape_{i}": sh for i, sh in enumerate(group)}})
        for sh, shape_id in zip(group, ids, strict=True):
            sh.set_id(shape_id)
        return scene

    return Occluders(scene_of(opaque), scene_of(glass) if glass else None)


class _LampTracer(RayBatches):
    """Direct emitter light at batches of hits (the ``trace_camera`` tracer interface)."""

    def __init__(self, mi_scene: Any, config: LampPassConfig, ambient_radiance: float = 0.0,
                 occluders: Occluders | None = None) -> None:
        super().__init__(mi_scene)
        self.occluders = occluders
        self.emitters = list(mi_scene.emitters())
        self.ambient = float(ambient_radiance)
        k = config.samples
        grid = (np.arange(k, dtype=np.float32) + 0.5) / k
        self.points = [(float(u), float(v)) for v in grid for u in grid]
        mi = self.mi
        self.points_u = mi.Float([u for u, _ in self.points])
        self.points_v = mi.Float([v for _, v in self.points])
        self.emitter_ptrs = mi_scene.emitters_dr()
        # thin-glass (null-BSDF) shapes as pointers: a hit's shape compared with them instead of a per-lane
        # call of its BSDF's flags (same answer); None where a shape could stand for others (an instance)
        split = _thin_glass_split(mi_scene)
        self.null_shapes = [mi.ShapePtr(sh) for sh in split[0]] if split is not None else None

    def _visible(self, si: Any, ds: Any, active: Any, max_glass: int = 2, scene: Any = None) -> Any:
        """Transmittance of the segment hit -> emitter sample: 0 behind an opaque occluder, times the null
        transmission of each thin-glass pane crossed (at most ``max_glass``). ``scene``: the shapes traced
        (default the whole scene; ``Occluders.glass`` for segments that no opaque shape blocks).

        Shadow rays take the preliminary intersection (distance and shape) and build the full surface
        interaction only where they cross glass (the same result as ``ray_intersect``). With the lanes whose
        BSDF is 0 left out (``direct``), corridor_L2's lamp pass takes ~22 % less time per view."""
        dr, mi = self.dr, self.mi
        scene = self.scene if scene is None else scene
        trans = mi.Float(1.0)
        ray = si.spawn_ray_to(ds.p)
        alive = mi.Bool(active)
        for _ in range(max_glass + 1):
            pi = scene.ray_intersect_preliminary(ray, False, alive)
            hit = alive & pi.is_valid() & (pi.t < ray.maxt * _SHADOW_END)
            if self.null_shapes == []:  # no glass: what the loop below gives when no lane meets any
                return dr.select(hit, 0.0, trans)
            glass = hit & self._is_null(pi)
            trans = dr.select(hit & ~glass, 0.0, trans)
            s2 = pi.compute_surface_interaction(ray, mi.RayFlags.All, glass)
            t_null = _channel0(s2.bsdf().eval_null_transmission(s2, glass))
            trans = dr.select(glass, trans * t_null, trans)
            alive = glass
            ray = s2.spawn_ray_to(ds.p)
        return dr.select(alive, 0.0, trans)

    def _is_null(self, pi: Any) -> Any:
        """Per lane: the hit shape's BSDF has the Null flag (thin glass)."""
        dr, mi = self.dr, self.mi
        if self.null_shapes is None:
            return mi.has_flag(pi.shape.bsdf().flags(), mi.BSDFFlags.Null)
        out = dr.zeros(mi.Bool, 1)
        for ptr in self.null_shapes:
            out |= pi.shape == ptr
        return out

    def direct(self, si: Any, weight: Any) -> Any:
        """Emitter light leaving each hit towards the ray's origin (and the emitter's own radiance), times
        ``weight`` (lazy Float)."""
        dr, mi = self.dr, self.mi
        valid = si.is_valid()
        total = mi.Float(0.0)
        emitter = si.emitter(self.scene)
        is_emitter = valid & (emitter != None)  # noqa: E711 - drjit's per-lane null-pointer test
        own = _channel0(emitter.eval(si, is_emitter))
        total += dr.select(is_emitter, own, 0.0)
        if self.ambient > 0:  # a uniform environment, unoccluded: reflected radiance = diffuse albedo x L
            total += self.ambient * _channel0(si.bsdf().eval_diffuse_reflectance(si, valid))
        dr.eval(total)
        if self.emitters:
            total = self._emitter_sum(si, total)
        out = dr.select(valid, weight * total, 0.0)
        dr.eval(out)
        return out

    def _pair_sample(self, si: Any, valid: Any, pair: Any, bsdf: bool = True) -> tuple[Any, Any, Any, Any]:
        """(emitter sample, its radiance, active, BSDF value) of (emitter, sample point) ``pair`` at each hit;
        ``bsdf`` False: the BSDF is not evaluated (None) and ``active`` leaves out its ``f > 0`` test."""
        dr, mi = self.dr, self.mi
        n_points = len(self.points)
        point = pair % n_points
        em = dr.gather(mi.EmitterPtr, self.emitter_ptrs, pair // n_points, valid)
        sample = mi.Point2f(dr.gather(mi.Float, self.points_u, point), dr.gather(mi.Float, self.points_v, point))
        ds, value = em.sample_direction(si, sample, valid)
        value = _channel0(value)
        active = valid & (ds.pdf > 0) & (value > 0)
        if not bsdf:
            return ds, value, active, None
        f = _channel0(si.bsdf().eval(mi.BSDFContext(), si, si.to_local(ds.d), active))
        active &= f > 0  # no shadow ray where the BSDF sends nothing (lamp behind the surface)
        return ds, value, active, f

    def _emitter_sum(self, si: Any, total: Any) -> Any:
        """``total`` plus each (emitter, sample point)'s shadowed light at each hit, ``BSDF x radiance x
        transmittance / samples^2``, added pair after pair (emitter-major).

        The pairs are a symbolic loop (``dr.while_loop``) with the emitter a per-lane call (``EmitterPtr``):
        Mitsuba's calls are traced in Python and their code generated once per batch of hits. One kernel per
        pair (corridor_L1 at 32x24: 144 traces and kernels per frame) spent most of a small frame on that, and
        unrolling the pairs into one kernel made drjit's compile time grow with their number (9 lamps x 3 x 3
        samples: minutes per view). Each lane adds the same terms in the same order as a loop over the pairs
        in Python would, so the sums are the same to the bit.

        Batches of at least ``_SPLIT_MIN_LANES`` hits take ``_emitter_sum_split`` (same bits, fewer
        closest-hit shadow rays).
        """
        if self.dr.width(si) >= _SPLIT_MIN_LANES:
            return self._emitter_sum_split(si, total)
        dr, mi = self.dr, self.mi
        pairs = len(self.emitters) * len(self.points)
        scale = 1.0 / len(self.points)
        valid = si.is_valid()

        def cond(pair: Any, total: Any) -> Any:
            return pair < pairs

        def body(pair: Any, total: Any) -> tuple[Any, Any]:
            ds, value, active, f = self._pair_sample(si, valid, pair)
            vis = self._visible(si, ds, active)
            return pair + 1, total + dr.select(active, f * value * vis, 0.0) * scale

        _, total = dr.while_loop(state=(dr.zeros(mi.UInt32, dr.width(si)), total), cond=cond, body=body,
                                 labels=("pair", "total"), label="lamp_pass emitter samples")
        dr.eval(total)
        return total

    def _emitter_sum_split(self, si: Any, total: Any) -> Any:
        """``_emitter_sum`` in three kernels, the same terms added in the same order (the same bits).

        Most shadow rays reach their lamp (corridor_L2: 83 % of the active ones), and for those the
        transmittance is exactly 1 whatever ``_visible`` would find. So: (1) every (pair, hit)'s
        ``BSDF x radiance`` (0 where inactive) and an any-hit shadow ray (``ray_test``, cheaper than the closest
        hit plus its shape's BSDF flags that ``_visible`` needs), written to (pairs x hits) buffers; (2) only the
        occluded (pair, hit) entries, compacted, times their transmittance from ``_visible`` (glass panes,
        occluders just short of the lamp); (3) the sum over the pairs in order, each term
        ``BSDF x radiance x transmittance / samples^2`` as ``_emitter_sum`` forms it. A ray that any-hit finds
        unoccluded has no closest hit either, so each term is the one ``_emitter_sum`` adds.

        With ``Occluders`` (the emulator's default) step (1) tests each shadow ray against the opaque shapes
        only: a segment that an opaque shape blocks has transmittance 0 whatever glass it also crosses, so
        its term is 0 at once, and only the segments that cross glass alone (a thin-glass any-hit test,
        a scene of a few quads) go through step (2), which then traces the glass shapes only. On
        corridor_L1 at 848x480, 18-29 % of the active shadow rays were occluded, nearly all by walls and
        boxes, and step (2) cost as much as step (1) for them.
        """
        dr, mi = self.dr, self.mi
        n = dr.width(si)
        pairs = len(self.emitters) * len(self.points)
        scale = 1.0 / len(self.points)
        valid = si.is_valid()
        lane = dr.arange(mi.UInt32, n)
        width = dr.opaque(mi.UInt32, n)  # not a literal: one kernel for every batch size
        unshadowed = dr.empty(mi.Float, n * pairs)  # every entry is written below (no memset)
        occluded = dr.empty(mi.Bool, n * pairs)

        def cond(pair: Any) -> Any:
            return pair < pairs

        occ = self.occluders

        def body(pair: Any) -> tuple[Any]:
            ds, value, active, f = self._pair_sample(si, valid, pair)
            at = pair * width + lane
            ray = si.spawn_ray_to(ds.p)
            if occ is None:
                dr.scatter(unshadowed, dr.select(active, f * value, 0.0), at)
                dr.scatter(occluded, active & self.scene.ray_test(ray, active), at)
                return (pair + 1,)
            ray.maxt = ray.maxt * _SHADOW_END  # _visible's end of the segment
            clear = active & ~occ.opaque.ray_test(ray, active)
            dr.scatter(unshadowed, dr.select(clear, f * value, 0.0), at)
            glass = clear & occ.glass.ray_test(ray, clear) if occ.glass is not None else mi.Bool(False)
            dr.scatter(occluded, glass, at)
            return (pair + 1,)

        dr.while_loop(state=(dr.zeros(mi.UInt32, n),), cond=cond, body=body, labels=("pair",),
                      label="lamp_pass unshadowed terms")
        dr.eval(unshadowed, occluded)
        at = dr.compress(occluded)
        if dr.width(at) > 0:
            # what sampling the emitters and spawning shadow rays read of a hit
            it = mi.Interaction3f(si.t, si.time, si.wavelengths, si.p, si.n)
            si_o = dr.gather(mi.Interaction3f, it, at % width)
            valid_o = si_o.is_valid()
            ds, _, _, _ = self._pair_sample(si_o, valid_o, at // width, bsdf=False)
            vis = self._visible(si_o, ds, valid_o, scene=None if occ is None else occ.glass)
            dr.scatter(unshadowed, dr.gather(mi.Float, unshadowed, at) * vis, at)
            dr.eval(unshadowed)

        def cond_sum(pair: Any, total: Any) -> Any:
            return pair < pairs

        def body_sum(pair: Any, total: Any) -> tuple[Any, Any]:
            return pair + 1, total + dr.gather(mi.Float, unshadowed, pair * width + lane) * scale

        _, total = dr.while_loop(state=(dr.zeros(mi.UInt32, n), total), cond=cond_sum, body=body_sum,
                                 labels=("pair", "total"), label="lamp_pass sum over pairs")
        dr.eval(total)
        return total


_SHADOW_END = 1.0 - 1e-4
"""Shadow-ray hits beyond this fraction of the segment (the emitter's own surface, a lamp's mounting) do
not occlude it."""

_SPLIT_MIN_LANES = 32768
"""Batches of hits from which ``_LampTracer._emitter_sum`` splits off the occluded shadow rays: corridor_L2's
lamp pass at 424x240 (101760 and ~210000 hits) took 0.88x the time of the one-kernel sum, the same at
212x120 (break-even), 1.1-1.2x at 128x80 (extra kernels, traces and the (pairs x hits) buffers)."""


def lamp_radiance(mi_scene: Any, intrinsics: Intrinsics, T_world_from_camera: np.ndarray,
                  config: LampPassConfig = LampPassConfig(), ambient_radiance: float = 0.0,
                  occluders: Occluders | None = None) -> np.ndarray:
    """(H, W) float32 radiance of the scene's emitters' direct light seen by one camera (module docstring).

    Args:
        mi_scene: a loaded ``mitsuba.Scene`` of a vectorised variant (llvm/cuda), without the projector emitter.
        intrinsics: the camera's pinhole intrinsics.
        T_world_from_camera: (4, 4) optical-frame pose.
        ambient_radiance: radiance of a uniform environment (the emulator's ``ambient_ir_radiance``), added
            as diffuse albedo x radiance without occlusion (no ambient-occlusion shadows).
        occluders: ``split_occluders(mi_scene)``, made once per loaded scene (an acceleration structure
            build each); None: shadow rays test the whole scene (the same image, see ``_emitter_sum_split``).
    """
    import mitsuba as mi

    if mi.variant().startswith("scalar"):
        msg = f"the deterministic lamp pass needs a vectorised Mitsuba variant (llvm_*), not {mi.variant()}"
        raise RenderError(msg)
    Tc = check_pose(T_world_from_camera, "T_world_from_camera")
    tracer = lamp_tracer(mi_scene, config, ambient_radiance, occluders)
    if tracer is None:
        return np.zeros(intrinsics.shape, np.float32)
    return trace_camera(tracer, intrinsics, Tc, config.subpixel, config.rays)


def lamp_tracer(mi_scene: Any, config: LampPassConfig = LampPassConfig(), ambient_radiance: float = 0.0,
                occluders: Occluders | None = None) -> RayBatches | None:
    """The lamps' light as a ``glaresim.render.projector_pass.trace_lights`` tracer (arguments as
    :func:`lamp_radiance`'s; its rays are ``config.subpixel`` and ``config.rays``); None where the scene has
    no emitter and no ambient light (the image is 0)."""
    tracer = _LampTracer(mi_scene, config, ambient_radiance, occluders)
    return tracer if tracer.emitters or ambient_radiance > 0 else None
