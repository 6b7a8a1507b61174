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
   that lobe with fixed lobe samples (``glossy_samples`` on rough lobes, rotated per pixel by a hash so
   that neighbours see different directions) and weighted by Mitsuba's sampled BSDF weight; on thin glass
   (a ``mask``, see ``glaresim.render.scene_dict``) the ray splits into the transmitted and the mirrored
   part. So a mirror floor shows the wall's dots at their mirror depth and glass shows the wall behind.

The result is the radiance of the projector's light only (rendered units, the same scale as the
``projector`` emitter); ambient light (lamps, windows, sun) still comes from the path tracer.
Frames: the world frame of the scene dict (x forward, y left, z up); poses are optical-frame poses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from glaresim.frame import Intrinsics, check_pose

__all__ = ["ProjectorPassConfig", "projector_radiance", "subpixel_side"]


@dataclass(frozen=True)
class ProjectorPassConfig:
    """Sampling of the deterministic projector pass."""

    subpixel: int | None = None
    """Camera rays per pixel along each axis; None: ``subpixel_side`` (sample spacing <= 0.9 dot sigma)."""
    glossy_samples: int = 4
    """Lobe samples per continuation on a rough (glossy) surface; delta lobes take one."""
    max_bounces: int = 3
    """Surface interactions after the first that a camera ray may continue through (mirror, glass)."""
    min_weight: float = 1e-3
    """Continuations carrying less than this throughput are dropped."""


def subpixel_side(dot_sigma_px: float) -> int:
    """Sub-pixel grid side so that samples are <= 0.9 dot sigma apart (1 at 848x480, 2 at 424x240, <= 4).

    A Gaussian sampled at spacing s <= sigma keeps its sum and centroid to ~exp(-2 pi^2 sigma^2 / s^2)
    (Poisson summation): 2e-8 at s = 0.9 sigma, so denser grids buy nothing the matcher could see.
    """
    if dot_sigma_px <= 0:
        return 1
    return int(min(4, max(1, math.ceil(1.0 / (0.9 * dot_sigma_px) - 1e-9))))


def _hash01(index: np.ndarray, salt: int) -> np.ndarray:
    """Deterministic per-index numbers in [0, 1) (a 32-bit integer hash, no generator state)."""
    x = (index.astype(np.uint64) * np.uint64(0x9E3779B1) + np.uint64(salt * 0x85EBCA77)) & np.uint64(0xFFFFFFFF)
    x ^= x >> np.uint64(16)
    x = (x * np.uint64(0x7FEB352D)) & np.uint64(0xFFFFFFFF)
    x ^= x >> np.uint64(15)
    x = (x * np.uint64(0x846CA68B)) & np.uint64(0xFFFFFFFF)
    x ^= x >> np.uint64(16)
    return (x.astype(np.float64) / 4294967296.0).astype(np.float32)


def _pattern_lookup(pattern: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear pattern value at pattern pixel coordinates (u, v) (pixel centres at +0.5); 0 outside."""
    h, w = pattern.shape
    x = np.nan_to_num(u - 0.5, nan=-2.0, posinf=-2.0, neginf=-2.0)
    y = np.nan_to_num(v - 0.5, nan=-2.0, posinf=-2.0, neginf=-2.0)
    inside = (x > -1) & (x < w) & (y > -1) & (y < h)
    x0 = np.floor(np.where(inside, x, 0)).astype(np.int64)
    y0 = np.floor(np.where(inside, y, 0)).astype(np.int64)
    fx = (np.where(inside, x, 0) - x0).astype(np.float32)
    fy = (np.where(inside, y, 0) - y0).astype(np.float32)
    padded = np.pad(pattern, 1)  # zero border: the pattern fades to 0 outside its field
    x0p, y0p = x0 + 1, y0 + 1
    top = padded[y0p, x0p] * (1 - fx) + padded[y0p, x0p + 1] * fx
    bottom = padded[y0p + 1, x0p] * (1 - fx) + padded[y0p + 1, x0p + 1] * fx
    return np.where(inside, top * (1 - fy) + bottom * fy, 0.0).astype(np.float32)


class _Tracer:
    """Batches of rays through one loaded Mitsuba scene (vectorised variant), numpy in and out."""

    def __init__(self, mi_scene: Any) -> None:
        import drjit as dr
        import mitsuba as mi

        self.dr, self.mi, self.scene = dr, mi, mi_scene

    def _vec(self, cls: Any, a: np.ndarray) -> Any:
        return cls(*[np.ascontiguousarray(a[:, c], dtype=np.float32) for c in range(3)])

    def intersect(self, o: np.ndarray, d: np.ndarray) -> Any:
        """The evaluated SurfaceInteraction of rays (N, 3) origins/directions (one kernel, not one per field:
        drjit is lazy, and every later use of an unevaluated field would trace the rays again)."""
        mi = self.mi
        si = self.scene.ray_intersect(mi.Ray3f(self._vec(mi.Point3f, o), self._vec(mi.Vector3f, d)))
        self.dr.eval(si)
        return si


def projector_radiance(mi_scene: Any, intrinsics: Intrinsics, T_world_from_camera: np.ndarray,
                       T_world_from_projector: np.ndarray, pattern: np.ndarray, pattern_hfov_deg: float,
                       power: float, config: ProjectorPassConfig = ProjectorPassConfig(),
                       dot_sigma_px: float = 0.6) -> np.ndarray:
    """(H, W) float32 radiance of the projector's light seen by one camera (module docstring).

    Args:
        mi_scene: a loaded ``mitsuba.Scene`` of a vectorised variant (llvm/cuda), without the projector.
        intrinsics: the camera's pinhole intrinsics (pixel centres at +0.5).
        T_world_from_camera, T_world_from_projector: (4, 4) optical-frame poses.
        pattern: (Hp, Wp) float32 irradiance on the projector's plane z = 1, row 0 at the top.
        pattern_hfov_deg: horizontal field of the pattern image across its width.
        power: Mitsuba ``projector`` ``scale``.
        dot_sigma_px: a dot's sigma in camera pixels (picks the sub-pixel grid when ``config.subpixel`` is None).
    """
    import mitsuba as mi

    if mi.variant().startswith("scalar"):
        msg = "the deterministic projector pass needs a vectorised Mitsuba variant (llvm_*), not scalar"
        raise RuntimeError(msg)
    Tc = check_pose(T_world_from_camera, "T_world_from_camera")
    Tp = check_pose(T_world_from_projector, "T_world_from_projector")
    pattern = np.ascontiguousarray(pattern, dtype=np.float32)
    wp = pattern.shape[1]
    fp = (wp / 2.0) / math.tan(math.radians(pattern_hfov_deg) / 2.0)  # projector focal length, pattern px
    h, w = intrinsics.shape
    n = config.subpixel or subpixel_side(dot_sigma_px)

    # camera rays on a fixed sub-pixel grid; pixel index of each ray
    offs = (np.arange(n, dtype=np.float64) + 0.5) / n - 0.5  # pixel centres at integers (Intrinsics)
    ys, xs = np.mgrid[0:h, 0:w]
    su = np.broadcast_to(xs[..., None, None] + offs[None, None, None, :], (h, w, n, n)).reshape(-1)
    sv = np.broadcast_to(ys[..., None, None] + offs[None, None, :, None], (h, w, n, n)).reshape(-1)
    pix = np.repeat(np.arange(h * w), n * n)
    sub = np.tile(np.arange(n * n), h * w)
    d_cam = np.stack([(su - intrinsics.cx_px) / intrinsics.fx_px, (sv - intrinsics.cy_px) / intrinsics.fy_px,
                      np.ones_like(su)], axis=1)
    d_world = d_cam @ Tc[:3, :3].T
    d_world /= np.linalg.norm(d_world, axis=1, keepdims=True)
    o_world = np.broadcast_to(Tc[:3, 3], d_world.shape).copy()
    weight = np.ones(len(pix), dtype=np.float32)
    # each ray also carries a lobe-sample stratum (its sub-pixel index) for glossy continuations
    radiance = np.zeros(h * w, dtype=np.float64)
    tracer = _Tracer(mi_scene)
    p_proj = Tp[:3, 3]
    R_proj = Tp[:3, :3]
    for bounce in range(config.max_bounces + 1):
        if len(pix) == 0:
            break
        contrib, cont = _shade(tracer, o_world, d_world, weight, pix, sub, n * n, p_proj, R_proj, pattern, fp,
                               power, config, bounce, last=bounce == config.max_bounces)
        np.add.at(radiance, contrib[0], contrib[1])
        o_world, d_world, weight, pix, sub = cont
    return (radiance / (n * n)).reshape(h, w).astype(np.float32)


def _shade(tr: _Tracer, o: np.ndarray, d: np.ndarray, weight: np.ndarray, pix: np.ndarray, sub: np.ndarray,
           strata: int, p_proj: np.ndarray, R_proj: np.ndarray, pattern: np.ndarray, fp: float, power: float,
           config: ProjectorPassConfig, bounce: int, last: bool) -> tuple[tuple[np.ndarray, np.ndarray], tuple]:
    """Direct projector light at the rays' hits and the continued rays (mirror/glossy lobes, glass)."""
    dr, mi = tr.dr, tr.mi
    si = tr.intersect(o, d)
    valid = si.is_valid()
    bsdf = si.bsdf()
    ctx = mi.BSDFContext()
    p = si.p
    p_np = np.array(p, dtype=np.float64).reshape(3, -1).T
    valid_np = np.array(valid, dtype=bool)

    # --- next-event estimation towards the projector
    to_proj = p_proj[None, :] - p_np
    dist = np.linalg.norm(to_proj, axis=1)
    dist = np.where(dist > 0, dist, 1.0)
    wi = to_proj / dist[:, None]
    local = (-wi) @ R_proj  # projector optical frame: R^T (p - p_proj) / r
    front = local[:, 2] > 1e-6
    z = np.where(front, local[:, 2], 1.0)
    hp, wp = pattern.shape
    u = fp * local[:, 0] / z + wp / 2.0
    v = fp * local[:, 1] / z + hp / 2.0
    e_plane = _pattern_lookup(pattern, u, v)
    # Mitsuba projector.cpp: pi * scale * E / (z^2 cos) at the hit, i.e. intensity pi * scale * E / cos^3
    intensity = np.where(front & valid_np, math.pi * power * e_plane / z**3, 0.0)
    lit = intensity > 0
    wo_local = si.to_local(tr._vec(mi.Vector3f, wi))
    f = bsdf.eval(ctx, si, wo_local, valid)
    f_np = np.array(f, dtype=np.float64).reshape(-1)
    vis = _transmittance(tr, si, p_np, p_proj, dist, lit)
    direct = weight * f_np * intensity / dist**2 * vis
    keep = direct > 0
    contrib = (pix[keep], direct[keep])
    if last:
        return contrib, _empty()

    # --- continuations: thin glass (mask) transmission, specular/glossy reflection
    flags = np.array(bsdf.flags(), dtype=np.uint32)
    null_flag = int(mi.BSDFFlags.Null)
    delta_r = int(mi.BSDFFlags.DeltaReflection)
    glossy_r = int(mi.BSDFFlags.GlossyReflection)
    is_glass = valid_np & ((flags & null_flag) != 0)
    t_null = np.array(bsdf.eval_null_transmission(si, valid), dtype=np.float64).reshape(-1)
    out_o, out_d, out_w, out_p, out_s = [], [], [], [], []
    tw = weight * np.where(is_glass, t_null, 0.0)
    go = is_glass & (tw > config.min_weight)
    if go.any():
        out_o.append(p_np[go] + 1e-4 * d[go])
        out_d.append(d[go])
        out_w.append(tw[go])
        out_p.append(pix[go])
        out_s.append(sub[go])
    # thin glass mirrors (1 - null transmission) of the light; its nested conductor is a perfect mirror
    rw_glass = weight * np.where(is_glass, 1.0 - t_null, 0.0)
    gr = is_glass & (rw_glass > config.min_weight)
    if gr.any():
        n_np = np.array(si.n, dtype=np.float64).reshape(3, -1).T[gr]
        dg = d[gr]
        refl = dg - 2.0 * np.sum(dg * n_np, axis=1, keepdims=True) * n_np
        out_o.append(p_np[gr] + 1e-4 * refl)
        out_d.append(refl)
        out_w.append(rw_glass[gr])
        out_p.append(pix[gr])
        out_s.append(sub[gr])
    spec = valid_np & ~is_glass & ((flags & (delta_r | glossy_r)) != 0)
    if spec.any():
        idx = np.nonzero(spec)[0]
        rough = (flags[idx] & glossy_r) != 0
        reps = np.where(rough, config.glossy_samples, 1)
        ridx = np.repeat(idx, reps)
        k = np.concatenate([np.arange(r) for r in reps]) if len(reps) else np.zeros(0, int)
        m = np.repeat(reps, reps)
        # stratified lobe samples: stratum = (sub-pixel index, lobe index), rotated per pixel and bounce
        total = strata * m
        stratum = (sub[ridx] * m + k).astype(np.float64)
        rot_u = _hash01(pix[ridx], 2 * bounce + 1)
        rot_v = _hash01(pix[ridx], 2 * bounce + 2)
        side = np.ceil(np.sqrt(total))
        s2u = np.mod((np.mod(stratum, side) + 0.5) / side + rot_u, 1.0)
        s2v = np.mod((np.floor(stratum / side) + 0.5) / side + rot_v, 1.0)
        s2v = np.minimum(s2v, 1.0 - 1e-6)
        sctx = mi.BSDFContext()
        sctx.type_mask = int(mi.BSDFFlags.DeltaReflection | mi.BSDFFlags.GlossyReflection)
        si_r = dr.gather(type(si), si, mi.UInt32(ridx.astype(np.uint32)))
        bsdf_r = si_r.bsdf()
        bs, bw = bsdf_r.sample(sctx, si_r, mi.Float(np.full(len(ridx), 0.5, np.float32)),
                               mi.Point2f(s2u.astype(np.float32), s2v.astype(np.float32)))
        wo_world = si_r.to_world(bs.wo)
        dr.eval(wo_world, bw)
        bw_np = np.array(bw, dtype=np.float64).reshape(-1)
        wo_np = np.array(wo_world, dtype=np.float64).reshape(3, -1).T
        rw = weight[ridx] * bw_np / m
        ok = np.isfinite(rw) & (rw > config.min_weight / m)
        if ok.any():
            out_o.append(p_np[ridx[ok]] + 1e-4 * wo_np[ok])
            out_d.append(wo_np[ok])
            out_w.append(rw[ok].astype(np.float32))
            out_p.append(pix[ridx[ok]])
            out_s.append(sub[ridx[ok]])
    if not out_o:
        return contrib, _empty()
    return contrib, (np.concatenate(out_o), np.concatenate(out_d), np.concatenate(out_w).astype(np.float32),
                     np.concatenate(out_p), np.concatenate(out_s))


def _empty() -> tuple:
    z3 = np.zeros((0, 3))
    return z3, z3, np.zeros(0, np.float32), np.zeros(0, np.int64), np.zeros(0, np.int64)


def _transmittance(tr: _Tracer, si: Any, p_np: np.ndarray, p_proj: np.ndarray, dist: np.ndarray,
                   active: np.ndarray, max_glass: int = 3) -> np.ndarray:
    """Fraction of the projector's light that reaches each hit: 0 behind an opaque occluder, times the null
    transmission of each thin-glass pane crossed (at most ``max_glass``)."""
    mi = tr.mi
    vis = np.zeros(len(p_np), dtype=np.float64)
    idx = np.nonzero(active)[0]
    if len(idx) == 0:
        return vis
    origin = p_np[idx]
    target = np.broadcast_to(p_proj, origin.shape)
    trans = np.ones(len(idx))
    eps = 1e-4
    for _ in range(max_glass + 1):
        seg = target - origin
        length = np.linalg.norm(seg, axis=1)
        dirs = seg / np.maximum(length, 1e-12)[:, None]
        si_s = tr.intersect(origin + eps * dirs, dirs)
        t = np.array(si_s.t, dtype=np.float64)
        hit = np.array(si_s.is_valid(), dtype=bool) & (t < length - 2 * eps)
        if not hit.any():
            vis[idx] = trans
            return vis
        flags = np.array(si_s.bsdf().flags(), dtype=np.uint32)
        glass = hit & ((flags & int(mi.BSDFFlags.Null)) != 0)
        t_null = np.array(si_s.bsdf().eval_null_transmission(si_s, si_s.is_valid()), dtype=np.float64).reshape(-1)
        done = ~hit
        vis[idx[done]] = trans[done]
        cont = glass
        trans = trans * np.where(cont, t_null, 0.0)
        keep = cont & (trans > 1e-4)
        idx, trans = idx[keep], trans[keep]
        origin = (origin + eps * dirs + t[:, None] * dirs)[keep]
        target = target[keep]
        if len(idx) == 0:
            return vis
    return vis
