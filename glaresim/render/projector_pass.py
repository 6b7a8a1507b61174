"""Deterministic projector light: the dot pattern as the IR cameras see it, without Monte Carlo noise.

The projector's dots are ~0.6 px wide below 848x480; a path tracer resolves each with a handful of random
samples, and that sampling noise (not any physics) was what the matcher tripped over (0.18 px disparity
MAD on a matte floor at 16 spp). This pass computes the same light transport with fixed samples:

1. ``n x n`` camera rays per pixel on a fixed sub-pixel grid (the same grid in every pixel and view);
2. at each hit, next-event estimation towards the projector: the pattern looked up in the projector's
   image plane (bilinear), radiant intensity ``power * E(u, v) / cos^3`` (Mitsuba's ``projector``
   convention: irradiance ``E`` on the plane at z = 1), ``1 / r^2`` fall-off, the BSDF evaluated by
   Mitsuba (diffuse, rough plastic, conductor: glossy highlights included) and a shadow ray that crosses
   thin glass with its null transmission;
3. specular continuation: on a surface with a delta or glossy reflection lobe the ray is continued in
   that lobe with fixed lobe samples (``glossy_samples`` on rough lobes, rotated by a hash of where the ray
   hit, so that neighbours see different directions and both views the same ones at the same point:
   ``lobe_key``) and weighted by Mitsuba's sampled BSDF weight; on thin glass
   (a ``mask``, see ``glaresim.render.scene_dict``) the ray splits into the transmitted and the mirrored
   part. So a mirror floor shows the wall's dots at their mirror depth and glass shows the wall behind.

The result is the radiance of the projector's light only (rendered units, the same scale as the
``projector`` emitter); ambient light (lamps, windows, sun) still comes from the path tracer.
Frames: the world frame of the scene dict (x forward, y left, z up); poses are optical-frame poses.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from glaresim.errors import ConfigError, RenderError
from glaresim.frame import Intrinsics, check_pose

__all__ = ["LOBE_KEYS", "ProjectorPassConfig", "RayBatches", "projector_radiance", "projector_tracer", "subpixel_side",
           "trace_camera", "trace_lights", "trace_views"]


@dataclass(frozen=True)
class ProjectorPassConfig:
    """Sampling of the deterministic projector pass."""

    subpixel: int | None = None
    """Camera rays per pixel along each axis; None: ``subpixel_side`` (sample spacing <= 1.2 dot sigma)."""
    glossy_samples: int = 2
    """Lobe samples per continuation on a rough (glossy) surface; delta lobes take one (revision 5; 4 in
    revisions 2-4)."""
    max_bounces: int = 3
    """Surface interactions after the first that a camera ray may continue through (mirror, glass)."""
    min_weight: float = 1e-3
    """Continuations carrying less than this throughput are dropped."""
    lobe_key: str = "world"
    """What the lobe samples' rotation hashes: 'world' (revision 5), the hit point's cell on a
    ``lobe_cell_m`` grid of the world, so both IR views sample the same lobe directions where they see the
    same point, as both cameras of a real rough floor see one microsurface; 'pixel' (revisions 2-4), the
    ray's pixel index in its view, which makes the estimator's error independent between the views and
    the matcher turns it into holes (docs/emulator-revisions.md, revision 5)."""
    lobe_cell_m: float = 0.01
    """Cell size of the 'world' lobe key, metres (about a pixel's footprint at 2 m at 424x240)."""

    def __post_init__(self) -> None:
        if self.lobe_key not in LOBE_KEYS:
            raise ConfigError(f"ProjectorPassConfig.lobe_key must be one of {LOBE_KEYS}, got {self.lobe_key!r}",
                              key="lobe_key")
        if not self.lobe_cell_m > 0 or self.glossy_samples < 1:
            raise ConfigError("ProjectorPassConfig needs lobe_cell_m > 0 and glossy_samples >= 1",
                              key="lobe_cell_m")


LOBE_KEYS = ("world", "pixel")
"""Accepted ``ProjectorPassConfig.lobe_key`` values."""
_LOBE_CELL_PHASE = 0.37
"""Offset of the lobe key's grid, in cells: keeps planes at round coordinates (a floor at z = 0) off a cell
boundary, where rounding error of the two views' hits would land them in different cells."""


def _world_cells(p: np.ndarray, cell_m: float) -> np.ndarray:
    """(N,) uint32 key of the ``cell_m`` grid cell holding each (N, 3) world point (metres)."""
    q = np.floor(p / cell_m + _LOBE_CELL_PHASE).astype(np.int64)
    key = (q[:, 0] * 73856093) ^ (q[:, 1] * 19349663) ^ (q[:, 2] * 83492791)
    return (key & 0xFFFFFFFF).astype(np.uint32)


def subpixel_side(dot_sigma_px: float) -> int:
    """Sub-pixel grid side so that samples are <= 1.2 dot sigma apart (1 at 848x480, 2 at 424x240, <= 4).

    A Gaussian sampled at spacing s keeps its sum and centroid to ~exp(-2 pi^2 sigma^2 / s^2) (Poisson
    summation): 1e-6 at s = 1.2 sigma, so denser grids buy nothing the matcher could see.
    """
    if dot_sigma_px <= 0:
        return 1
    return int(min(4, max(1, math.ceil(1.0 / (1.2 * dot_sigma_px) - 1e-9))))


def _hash01(index: np.ndarray, salt: int) -> np.ndarray:
    """Deterministic per-index numbers in [0, 1) (a 32-bit integer hash, no generator state).

    uint32 arithmetic wraps modulo 2^32, which is the hash's own modulus."""
    x = index.astype(np.uint32) * np.uint32(0x9E3779B1) + np.uint32((salt * 0x85EBCA77) & 0xFFFFFFFF)
    x ^= x >> np.uint32(16)
    x *= np.uint32(0x7FEB352D)
    x ^= x >> np.uint32(15)
    x *= np.uint32(0x846CA68B)
    x ^= x >> np.uint32(16)
    return (x.astype(np.float64) / 4294967296.0).astype(np.float32)


def _channel0(value: Any) -> Any:
    """The one channel of a mono variant's spectrum (Color1f) as a Float; a Float passes through."""
    import mitsuba as mi

    return value if isinstance(value, mi.Float) else value[0]


class RayBatches:
    """Batches of rays through one loaded Mitsuba scene (vectorised variant): numpy arrays in, drjit inside.

    Everything between two intersections is traced lazily by drjit into one fused, multi-threaded kernel;
    numpy only keeps the batches (which rays continue where). A light source for :func:`trace_camera`
    subclasses it and adds ``direct(si, weight)``.
    """

    def __init__(self, mi_scene: Any) -> None:
        import drjit as dr
        import mitsuba as mi

        self.dr, self.mi, self.scene = dr, mi, mi_scene

    def vec(self, cls: Any, a: np.ndarray) -> Any:
        return cls(*[np.ascontiguousarray(a[:, c], dtype=np.float32) for c in range(3)])

    def intersect(self, o: np.ndarray, d: np.ndarray) -> Any:
        """The evaluated SurfaceInteraction of rays (N, 3) origins/directions (one kernel, not one per field:
        drjit is lazy, and every later use of an unevaluated field would trace the rays again)."""
        mi = self.mi
        si = self.scene.ray_intersect(mi.Ray3f(self.vec(mi.Point3f, o), self.vec(mi.Vector3f, d)))
        self.dr.eval(si)
        return si


class _Tracer(RayBatches):
    """The projector's light on batches of hits."""

    def __init__(self, mi_scene: Any, pattern: np.ndarray, pattern_hfov_deg: float, p_proj_m: np.ndarray,
                 R_proj: np.ndarray, power: float) -> None:
        super().__init__(mi_scene)
        dr, mi = self.dr, self.mi
        hp, wp = pattern.shape
        # Mitsuba's projector samples its irradiance texture at uv = (u_px / W, v_px / H), texel centres at
        # (i + 0.5) / W: the same bilinear lookup as dr.Texture2f with clamped edges
        self.texture = mi.Texture2f(mi.TensorXf(np.ascontiguousarray(pattern, np.float32)[..., None]),
                                    filter_mode=dr.FilterMode.Linear, wrap_mode=dr.WrapMode.Clamp)
        # Opaque values, not literals: drjit would otherwise bake each pose into the kernel and compile it
        # anew for every view of every frame (seconds each). Python floats first: a numpy scalar times a
        # drjit array would pull the array into numpy.
        def opaque(value: float) -> Any:
            return dr.opaque(mi.Float, float(value))

        fp_u = 0.5 / math.tan(math.radians(pattern_hfov_deg) / 2.0)  # focal length / width
        self.fp_u = opaque(fp_u)
        self.fp_v = opaque(fp_u * wp / hp)
        self.p_proj = [opaque(v) for v in p_proj_m]
        self.R = [[opaque(v) for v in row] for row in np.asarray(R_proj, dtype=np.float64)]
        self.power = opaque(math.pi * power)

    def direct(self, si: Any, weight: Any, max_glass: int = 3) -> Any:
        """Projector light leaving each hit towards the ray's origin, times ``weight`` (lazy Float).

        Radiant intensity pi * power * E(u, v) / cos^3 (Mitsuba projector.cpp: pi * scale * E / (z^2 cos)
        at the hit), 1 / r^2, the BSDF (cosine included) and the shadow ray's transmittance: 0 behind an
        opaque occluder, the null transmission of each thin-glass pane crossed (at most ``max_glass``).
        """
        dr, mi = self.dr, self.mi
        valid = si.is_valid()
        P = mi.Point3f(*self.p_proj)
        to_proj = P - si.p
        dist2 = dr.squared_norm(to_proj)
        wi = to_proj * dr.rsqrt(dist2)
        R = self.R
        # the hit in the projector's optical frame: R^T (p - p_proj), as a direction
        lx = -(R[0][0] * wi.x + R[1][0] * wi.y + R[2][0] * wi.z)
        ly = -(R[0][1] * wi.x + R[1][1] * wi.y + R[2][1] * wi.z)
        lz = -(R[0][2] * wi.x + R[1][2] * wi.y + R[2][2] * wi.z)
        front = lz > 1e-6
        u = self.fp_u * lx / lz + 0.5
        v = self.fp_v * ly / lz + 0.5
        lit = valid & front & (u >= 0) & (u <= 1) & (v >= 0) & (v <= 1)
        e_plane = self.texture.eval(mi.Point2f(u, v), active=lit)[0]
        intensity = dr.select(lit, self.power * e_plane / (lz * lz * lz), 0.0)
        f = si.bsdf().eval(mi.BSDFContext(), si, si.to_local(wi), lit)
        f = _channel0(f)
        active = lit & (intensity > 0)
        ray = si.spawn_ray_to(P)
        s2 = self.scene.ray_intersect(ray, active)
        hit = active & s2.is_valid()
        glass = hit & mi.has_flag(s2.bsdf().flags(), mi.BSDFFlags.Null)
        trans = dr.select(hit & ~glass, 0.0, 1.0)
        trans = self._through_glass(s2, glass, trans, P, max_glass)
        return dr.select(lit, weight * f * intensity / dist2 * trans, 0.0)

    def _through_glass(self, s2: Any, glass: Any, trans: Any, P: Any, max_glass: int) -> Any:
        """Shadow rays that met thin glass: times its null transmission, then on towards the projector.

        Only those lanes (compacted: usually a small share) are traced again, at most ``max_glass`` panes.
        """
        dr, mi = self.dr, self.mi
        # s2 in the same kernel: gathering from it unevaluated would evaluate each of its fields on its own,
        # one kernel (and one trace of every shadow ray) per field
        dr.eval(trans, glass, s2)
        idx = dr.compress(glass)  # lanes of the full batch still crossing glass
        sg = dr.gather(type(s2), s2, idx)  # their glass hits
        for _ in range(max_glass):
            if dr.width(idx) == 0:
                break
            t_null = sg.bsdf().eval_null_transmission(sg, True)
            t_null = _channel0(t_null)
            s3 = self.scene.ray_intersect(sg.spawn_ray_to(P))
            hit = s3.is_valid()
            more = hit & mi.has_flag(s3.bsdf().flags(), mi.BSDFFlags.Null)
            factor = dr.select(hit & ~more, 0.0, t_null)
            dr.scatter(trans, dr.gather(mi.Float, trans, idx) * factor, idx)
            dr.eval(trans, more, s3)
            keep = dr.compress(more)
            idx, sg = dr.gather(mi.UInt32, idx, keep), dr.gather(type(s3), s3, keep)
        return trans


def projector_radiance(mi_scene: Any, intrinsics: Intrinsics, T_world_from_camera: np.ndarray,
                       T_world_from_projector: np.ndarray, pattern: np.ndarray, pattern_hfov_deg: float,
                       power: float, config: ProjectorPassConfig = ProjectorPassConfig(),
                       dot_sigma_px: float = 0.6) -> np.ndarray:
    """(H, W) float32 radiance of the projector's light seen by one camera (module docstring).

    Args:
        mi_scene: a loaded ``mitsuba.Scene`` of a vectorised variant (llvm/cuda), without the projector.
        intrinsics: the camera's pinhole intrinsics (pixel centres at integer coordinates, as everywhere).
        T_world_from_camera, T_world_from_projector: (4, 4) optical-frame poses.
        pattern: (Hp, Wp) float32 irradiance on the projector's plane z = 1, row 0 at the top.
        pattern_hfov_deg: horizontal field of the pattern image across its width.
        power: Mitsuba ``projector`` ``scale``.
        dot_sigma_px: a dot's sigma in camera pixels (picks the sub-pixel grid when ``config.subpixel`` is None).
    """
    import mitsuba as mi

    if mi.variant().startswith("scalar"):
        msg = (f"the deterministic projector pass needs a vectorised Mitsuba variant (llvm_*), not {mi.variant()}; "
               "use ProjectorConfig(mode='path')")
        raise RenderError(msg)
    Tc = check_pose(T_world_from_camera, "T_world_from_camera")
    tracer = projector_tracer(mi_scene, T_world_from_projector, pattern, pattern_hfov_deg, power)
    return trace_camera(tracer, intrinsics, Tc, config.subpixel or subpixel_side(dot_sigma_px), config)


def projector_tracer(mi_scene: Any, T_world_from_projector: np.ndarray, pattern: np.ndarray,
                     pattern_hfov_deg: float, power: float) -> RayBatches:
    """The projector's light as a :func:`trace_lights` tracer (arguments as :func:`projector_radiance`'s)."""
    Tp = check_pose(T_world_from_projector, "T_world_from_projector")
    return _Tracer(mi_scene, np.ascontiguousarray(pattern, dtype=np.float32), pattern_hfov_deg, Tp[:3, 3],
                   Tp[:3, :3], power)


def trace_camera(tracer: Any, intrinsics: Intrinsics, Tc: np.ndarray, n: int,
                 config: ProjectorPassConfig = ProjectorPassConfig()) -> np.ndarray:
    """(H, W) float32 radiance of one camera: ``n x n`` fixed sub-pixel rays per pixel, at each hit the
    tracer's ``direct(si, weight)`` light, continued through mirror/glossy lobes and thin glass.

    ``tracer`` is a :class:`RayBatches` with a ``direct`` (the projector's ``_Tracer``;
    ``glaresim.render.lamp_pass``: the scene's lamps). Tc: (4, 4) T_world_from_camera, optical frame.
    """
    return trace_lights([tracer], intrinsics, Tc, n, config)[0]


def trace_lights(tracers: Sequence[Any], intrinsics: Intrinsics, Tc: np.ndarray, n: int,
                 config: ProjectorPassConfig = ProjectorPassConfig()) -> list[np.ndarray]:
    """:func:`trace_camera` for several lights of one scene at once: one (H, W) float32 image per tracer,
    each the same to the bit as its own ``trace_camera``, from one set of camera rays, intersections and
    continuations (what the lights share; only ``direct`` is per light)."""
    return trace_views(tracers, intrinsics, [Tc], n, config)[0]


def trace_views(tracers: Sequence[Any], intrinsics: Intrinsics, poses: Sequence[np.ndarray], n: int,
                config: ProjectorPassConfig = ProjectorPassConfig()) -> list[list[np.ndarray]]:
    """:func:`trace_lights` for several cameras of the same intrinsics (the stereo pair) in one batch:
    ``[view][tracer]`` (H, W) float32 images, each the same to the bit as that view's own ``trace_lights``.

    One batch halves what a view costs whatever its size (Python tracing of the Mitsuba calls, kernel
    launches: ~50 ms per view of corridor_L2 at 32x24). Every ray keeps its view's pixel index (the
    lobe-sample hash of ``lobe_key`` 'pixel'), and each pixel sums its rays in the same order as alone.
    """
    h, w = intrinsics.shape
    hw = h * w
    # camera rays on a fixed sub-pixel grid; pixel index of each ray (view-major: view * H * W + pixel)
    offs = (np.arange(n, dtype=np.float64) + 0.5) / n - 0.5  # pixel centres at integers (Intrinsics)
    ys, xs = np.mgrid[0:h, 0:w]
    su = np.broadcast_to(xs[..., None, None] + offs[None, None, None, :], (h, w, n, n)).reshape(-1)
    sv = np.broadcast_to(ys[..., None, None] + offs[None, None, :, None], (h, w, n, n)).reshape(-1)
    d_cam = np.stack([(su - intrinsics.cx_px) / intrinsics.fx_px, (sv - intrinsics.cy_px) / intrinsics.fy_px,
                      np.ones_like(su)], axis=1)
    d_views, o_views = [], []
    for Tc in poses:
        d_world = d_cam @ Tc[:3, :3].T
        d_world /= np.linalg.norm(d_world, axis=1, keepdims=True)
        d_views.append(d_world)
        o_views.append(np.broadcast_to(Tc[:3, 3], d_world.shape))
    d_world = np.concatenate(d_views)
    o_world = np.concatenate(o_views)
    views = len(poses)
    pix = np.repeat(np.arange(views * hw), n * n)
    sub = np.tile(np.arange(n * n), views * hw)
    weight = np.ones(len(pix), dtype=np.float32)
    radiance = [np.zeros(views * hw, dtype=np.float64) for _ in tracers]
    for bounce in range(config.max_bounces + 1):
        if len(pix) == 0:
            break
        contribs, cont = _shade(tracers, o_world, d_world, weight, pix, sub, n * n, config, bounce,
                                last=bounce == config.max_bounces, hw=hw)
        for total, contrib in zip(radiance, contribs, strict=True):
            total += np.bincount(pix, weights=contrib, minlength=views * hw)
        o_world, d_world, weight, pix, sub = cont
    return [[(total[v * hw:(v + 1) * hw] / (n * n)).reshape(h, w).astype(np.float32) for total in radiance]
            for v in range(views)]


def _shade(tracers: Sequence[Any], o: np.ndarray, d: np.ndarray, weight: np.ndarray, pix: np.ndarray,
           sub: np.ndarray, strata: int, config: ProjectorPassConfig, bounce: int,
           last: bool, hw: int) -> tuple[list[np.ndarray], tuple]:
    """Each light's direct light at the rays' hits (per ray) and the continued rays (mirror/glossy lobes,
    glass). ``pix``: view * ``hw`` + the ray's pixel index in its view (the 'pixel' lobe key hashes the
    latter; the 'world' key hashes the hit's cell, the same in every view)."""
    tr = tracers[0]
    dr, mi = tr.dr, tr.mi
    si = tr.intersect(o, d)
    weight_dr = mi.Float(weight)
    direct = [t.direct(si, weight_dr) for t in tracers]
    if last:
        dr.eval(*direct)
        return [np.array(x, dtype=np.float64) for x in direct], _empty()
    bsdf = si.bsdf()
    valid = si.is_valid()
    flags_dr = bsdf.flags()
    t_null_dr = bsdf.eval_null_transmission(si, valid)
    t_null_dr = _channel0(t_null_dr)
    dr.eval(*direct, flags_dr, t_null_dr)
    contrib = [np.array(x, dtype=np.float64) for x in direct]
    valid_np = np.array(valid, dtype=bool)
    flags = np.array(flags_dr, dtype=np.uint32)
    t_null = np.array(t_null_dr, dtype=np.float64)

    # --- continuations: thin glass (mask) transmission and mirror, specular/glossy reflection
    null_flag = int(mi.BSDFFlags.Null)
    delta_r = int(mi.BSDFFlags.DeltaReflection)
    glossy_r = int(mi.BSDFFlags.GlossyReflection)
    is_glass = valid_np & ((flags & null_flag) != 0)
    out_o, out_d, out_w, out_p, out_s = [], [], [], [], []
    if is_glass.any():
        gi = np.nonzero(is_glass)[0]
        # read only the glass hits back (usually a small share), gathered in one kernel
        gi_dr = mi.UInt32(gi.astype(np.uint32))
        p_g_dr, n_g_dr = dr.gather(mi.Point3f, si.p, gi_dr), dr.gather(mi.Normal3f, si.n, gi_dr)
        dr.eval(p_g_dr, n_g_dr)
        p_g, n_g = _rows3(p_g_dr), _rows3(n_g_dr)
        dg = d[gi]
        for wgt, direction in ((weight[gi] * t_null[gi], dg),  # straight through
                               # the nested conductor is a perfect mirror: 1 - null transmission is reflected
                               (weight[gi] * (1.0 - t_null[gi]), dg - 2.0 * np.sum(dg * n_g, axis=1,
                                                                                    keepdims=True) * n_g)):
            keep = wgt > config.min_weight
            out_o.append(p_g[keep] + 1e-4 * direction[keep])
            out_d.append(direction[keep])
            out_w.append(wgt[keep].astype(np.float32))
            out_p.append(pix[gi][keep])
            out_s.append(sub[gi][keep])
    spec = valid_np & ~is_glass & ((flags & (delta_r | glossy_r)) != 0)
    if spec.any():
        idx = np.nonzero(spec)[0]
        rough = (flags[idx] & glossy_r) != 0
        reps = np.where(rough, config.glossy_samples, 1)
        ridx = np.repeat(idx, reps)
        k = np.arange(len(ridx)) - np.repeat(np.cumsum(reps) - reps, reps)  # lobe index within each ray
        m = np.repeat(reps, reps)
        # stratified lobe samples: stratum = (sub-pixel index, lobe index), rotated per hit cell (or pixel)
        # and bounce
        total = strata * m
        stratum = (sub[ridx] * m + k).astype(np.float64)
        si_r = dr.gather(type(si), si, mi.UInt32(ridx.astype(np.uint32)))
        dr.eval(si_r.p)
        p_r = _rows3(si_r.p)
        key = _world_cells(p_r, config.lobe_cell_m) if config.lobe_key == "world" else pix[ridx] % hw
        rot_u = _hash01(key, 2 * bounce + 1)
        rot_v = _hash01(key, 2 * bounce + 2)
        side = np.ceil(np.sqrt(total))
        s2u = np.mod((np.mod(stratum, side) + 0.5) / side + rot_u, 1.0)
        s2v = np.minimum(np.mod((np.floor(stratum / side) + 0.5) / side + rot_v, 1.0), 1.0 - 1e-6)
        sctx = mi.BSDFContext()
        sctx.type_mask = int(mi.BSDFFlags.DeltaReflection | mi.BSDFFlags.GlossyReflection)
        bs, bw = si_r.bsdf().sample(sctx, si_r, mi.Float(np.full(len(ridx), 0.5, np.float32)),
                                    mi.Point2f(s2u.astype(np.float32), s2v.astype(np.float32)))
        wo_world = si_r.to_world(bs.wo)
        bw = _channel0(bw)
        dr.eval(wo_world, bw)
        bw_np = np.array(bw, dtype=np.float64)
        wo_np = _rows3(wo_world)
        rw = weight[ridx] * bw_np / m
        ok = np.isfinite(rw) & (rw > config.min_weight / m)
        if ok.any():
            keep = slice(None) if ok.all() else ok  # usually all: views, no fancy-indexing copies
            out_o.append(p_r[keep] + 1e-4 * wo_np[keep])
            out_d.append(wo_np[keep])
            out_w.append(rw[keep].astype(np.float32))
            out_p.append(pix[ridx[keep]])
            out_s.append(sub[ridx[keep]])
    if not out_o:
        return contrib, _empty()
    return contrib, (np.concatenate(out_o), np.concatenate(out_d), np.concatenate(out_w).astype(np.float32),
                     np.concatenate(out_p), np.concatenate(out_s))


def _rows3(v: Any) -> np.ndarray:
    """(N, 3) float64 rows of an evaluated drjit 3-vector, read one component at a time: a whole 3-vector
    goes to numpy through a packing kernel with its width as a literal, compiled anew for every batch size.
    Each component is cast straight into its column (no float64 copy per component to stack)."""
    x = np.asarray(v.x)
    out = np.zeros((len(x), 3), dtype=np.float64)
    out[:, 0] = x
    out[:, 1] = np.asarray(v.y)
    out[:, 2] = np.asarray(v.z)
    return out


def _empty() -> tuple:
    z3 = np.zeros((0, 3))
    return z3, z3, np.zeros(0, np.float32), np.zeros(0, np.int64), np.zeros(0, np.int64)
