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

__all__ = ["LampPassConfig", "lamp_radiance"]


@dataclass(frozen=True)
class LampPassConfig:
    """Sampling of the deterministic lamp pass."""

    samples: int = 2
    """Fixed points per emitter along each axis of its sample square (samples^2 shadow rays per emitter)."""
    subpixel: int = 1
    """Camera rays per pixel along each axis (1: the pixel centre; lamp light has no sub-pixel detail
    except texture, which the lens blur softens anyway)."""
    rays: ProjectorPassConfig = field(default_factory=ProjectorPassConfig)
    """Continuation through mirror/glossy lobes and glass (the projector pass's settings)."""

    def __post_init__(self) -> None:
        if self.samples < 1 or self.subpixel < 1:
            raise ConfigError("LampPassConfig.samples and subpixel must be >= 1", key="lamp_pass.samples")


class _LampTracer(RayBatches):
    """Direct emitter light at batches of hits (the ``trace_camera`` tracer interface)."""

    def __init__(self, mi_scene: Any, config: LampPassConfig, ambient_radiance: float = 0.0) -> None:
        super().__init__(mi_scene)
        self.emitters = list(mi_scene.emitters())
        self.ambient = float(ambient_radiance)
        k = config.samples
        grid = (np.arange(k, dtype=np.float32) + 0.5) / k
        self.points = [(float(u), float(v)) for v in grid for u in grid]
        mi = self.mi
        self.points_u = mi.Float([u for u, _ in self.points])
        self.points_v = mi.Float([v for _, v in self.points])
        self.emitter_ptrs = mi_scene.emitters_dr()

    def _visible(self, si: Any, ds: Any, active: Any, max_glass: int = 2) -> Any:
        """Transmittance of the segment hit -> emitter sample: 0 behind an opaque occluder, times the null
        transmission of each thin-glass pane crossed (at most ``max_glass``).

        Shadow rays take the preliminary intersection (distance and shape) and build the full surface
        interaction only where they cross glass (the same result as ``ray_intersect``). With the lanes whose
        BSDF is 0 left out (``direct``), corridor_L2's lamp pass takes ~22 % less time per view."""
        dr, mi = self.dr, self.mi
        trans = mi.Float(1.0)
        ray = si.spawn_ray_to(ds.p)
        alive = mi.Bool(active)
        for _ in range(max_glass + 1):
            pi = self.scene.ray_intersect_preliminary(ray, False, alive)
            hit = alive & pi.is_valid() & (pi.t < ray.maxt * (1.0 - 1e-4))
            glass = hit & mi.has_flag(pi.shape.bsdf().flags(), mi.BSDFFlags.Null)
            trans = dr.select(hit & ~glass, 0.0, trans)
            s2 = pi.compute_surface_interaction(ray, mi.RayFlags.All, glass)
            t_null = _channel0(s2.bsdf().eval_null_transmission(s2, glass))
            trans = dr.select(glass, trans * t_null, trans)
            alive = glass
            ray = s2.spawn_ray_to(ds.p)
        return dr.select(alive, 0.0, trans)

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

    def _emitter_sum(self, si: Any, total: Any) -> Any:
        """``total`` plus each (emitter, sample point)'s shadowed light at each hit, ``BSDF x radiance x
        transmittance / samples^2``, added pair after pair (emitter-major) in one kernel.

        The pairs are a symbolic loop (``dr.while_loop``) with the emitter a per-lane call (``EmitterPtr``):
        Mitsuba's calls are traced in Python and their code generated once per batch of hits. One kernel per
        pair (corridor_L1 at 32x24: 144 traces and kernels per frame) spent most of a small frame on that, and
        unrolling the pairs into one kernel made drjit's compile time grow with their number (9 lamps x 3 x 3
        samples: minutes per view). Each lane adds the same terms in the same order as a loop over the pairs
        in Python would, so the sums are the same to the bit.
        """
        dr, mi = self.dr, self.mi
        n_points = len(self.points)
        pairs = len(self.emitters) * n_points
        valid = si.is_valid()
        bsdf = si.bsdf()
        ctx = mi.BSDFContext()

        def cond(pair: Any, total: Any) -> Any:
            return pair < pairs

        def body(pair: Any, total: Any) -> tuple[Any, Any]:
            point = pair % n_points
            em = dr.gather(mi.EmitterPtr, self.emitter_ptrs, pair // n_points, valid)
            sample = mi.Point2f(dr.gather(mi.Float, self.points_u, point), dr.gather(mi.Float, self.points_v, point))
            ds, value = em.sample_direction(si, sample, valid)
            value = _channel0(value)
            active = valid & (ds.pdf > 0) & (value > 0)
            f = _channel0(bsdf.eval(ctx, si, si.to_local(ds.d), active))
            active &= f > 0  # no shadow ray where the BSDF sends nothing (lamp behind the surface)
            vis = self._visible(si, ds, active)
            return pair + 1, total + dr.select(active, f * value * vis, 0.0) * (1.0 / n_points)

        _, total = dr.while_loop(state=(dr.zeros(mi.UInt32, dr.width(si)), total), cond=cond, body=body,
                                 labels=("pair", "total"), label="lamp_pass emitter samples")
        dr.eval(total)
        return total


def lamp_radiance(mi_scene: Any, intrinsics: Intrinsics, T_world_from_camera: np.ndarray,
                  config: LampPassConfig = LampPassConfig(), ambient_radiance: float = 0.0) -> np.ndarray:
    """(H, W) float32 radiance of the scene's emitters' direct light seen by one camera (module docstring).

    Args:
        mi_scene: a loaded ``mitsuba.Scene`` of a vectorised variant (llvm/cuda), without the projector emitter.
        intrinsics: the camera's pinhole intrinsics.
        T_world_from_camera: (4, 4) optical-frame pose.
        ambient_radiance: radiance of a uniform environment (the emulator's ``ambient_ir_radiance``), added
            as diffuse albedo x radiance without occlusion (no ambient-occlusion shadows).
    """
    import mitsuba as mi

    if mi.variant().startswith("scalar"):
        msg = f"the deterministic lamp pass needs a vectorised Mitsuba variant (llvm_*), not {mi.variant()}"
        raise RenderError(msg)
    Tc = check_pose(T_world_from_camera, "T_world_from_camera")
    tracer = _LampTracer(mi_scene, config, ambient_radiance)
    if not tracer.emitters and ambient_radiance <= 0:
        return np.zeros(intrinsics.shape, np.float32)
    return trace_camera(tracer, intrinsics, Tc, config.subpixel, config.rays)
