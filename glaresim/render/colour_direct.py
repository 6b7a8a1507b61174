"""The colour camera's light in two parts: the lamps' direct light from a deterministic pass, the rest path
traced at one coarse sample and denoised (``ColourCameraConfig.direct`` 'lamp_pass'; issue 41 item 1).

Revision 6's colour camera path traces everything at 6 spp with paths of 8 segments and lets OIDN remove the
noise. Here, as the IR views' lamp pass does (``glaresim.render.lamp_pass``), the lamps' direct light has no
sampling noise:

1. **The deterministic tree** (``_Pass.run``): ``subpixel x subpixel`` fixed camera rays per pixel. At every
   hit the emitter's own radiance (a lamp seen, or the environment where a ray leaves the scene) and the
   next-event estimate of every finite emitter at ``lamp_samples x lamp_samples`` fixed points on it, for the
   BSDF's non-delta components, with shadow rays that stop at opaque shapes and cross thin glass (``mask``)
   with its null transmission, and solid glass with each face's Fresnel transmission
   (``ColourDirectConfig.glass_shadows``). The specular part of the BSDF is followed instead of sampled: thin glass
   splits into the transmitted and the mirrored ray, delta lobes (mirrors, solid glass: reflection *and*
   refraction, each with Mitsuba's weight) into one ray each, glossy lobes into ``glossy_samples`` fixed lobe
   samples (rotated by a hash of the hit's world cell, ``glaresim.render.projector_pass``'s 'world' key), up to
   ``max_bounces`` interfaces. A ray continued in a glossy lobe does not add the lamps it meets (they are in
   the glossy part of the last hit's next-event estimate) and takes one point per lamp at its own hit (what
   the lobe reflects, it blurs). So a polished floor shows the lamps' highlights and the lit walls, a glass
   cup the table behind it through its four faces.
2. **The indirect light** on a grid ``indirect_scale`` times coarser (the first ray of one pixel per cell;
   behind a glossy lobe its first lobe sample at ``glossy_samples`` times the weight): from each diffuse
   vertex of that ray's tree one cosine-sampled random path, all traced in one batch (``_Pass._indirect``):
   up to ``indirect_bounces`` vertices each with the next-event estimate at one point per lamp, Russian
   roulette from the third, a lamp's radiance only right after a delta bounce (caustics through glass), the
   environment where a path leaves the scene. That estimate is denoised by OIDN (``denoise``: the tree's
   diffuse albedo and first-hit normal as guides), divided by the same albedo, upsampled (bilinear) and
   multiplied by the full-resolution albedo: the indirect light carries no texture of its own, the albedo
   keeps the texture's and the geometry's edges sharp.

``linear = direct + albedo * indirect / albedo_coarse``, (h, w, 3) float32 linear RGB of the colour sensor,
developed by ``glaresim.render.colour_isp.develop`` as the path-traced estimate is. Same seed, same bytes: the
only random numbers are the indirect paths' (numpy, from the seed); every sum runs in a fixed order.

Left out against the path tracer: the box filter's average over a pixel at ``subpixel`` 1 (texture and edges
alias: ~3 dB of PSNR on corridor_L2), a lamp's light after a diffuse and then a glossy bounce, the glossy
lobe's exact average (fixed lobe samples and lamp points stand for it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from glaresim.errors import ConfigError
from glaresim.frame import Intrinsics, check_pose
from glaresim.render.lamp_pass import _SHADOW_END, split_occluders
from glaresim.render.projector_pass import _hash01, _rows3, _world_cells

if TYPE_CHECKING:
    from glaresim.render.mitsuba_scene import LoadedScene

__all__ = ["GLASS_SHADOWS", "SHADOW_GLASS_FACES", "ColourDirectConfig", "colour_lamp_pass"]


GLASS_SHADOWS = ("transmit", "opaque")
"""``ColourDirectConfig.glass_shadows`` values."""

SHADOW_GLASS_FACES = 8
"""Glass faces a shadow ray crosses at most under ``glass_shadows`` 'transmit' (two cups in a row; one more:
taken as opaque); 'opaque' keeps the thin panes' two."""


@dataclass(frozen=True)
class ColourDirectConfig:
    """Sampling of the colour camera's deterministic direct pass and its coarse indirect estimate
    (``ColourCameraConfig.direct`` 'lamp_pass'; module docstring)."""

    subpixel: int = 1
    """Fixed camera rays per pixel along each axis of the deterministic pass (1: the pixel centre)."""
    lamp_samples: int = 2
    """Fixed points per emitter along each axis of its sample square (lamp_samples^2 shadow rays per emitter
    and hit) for the visible surfaces' direct light: soft shadows and an area lamp's spread."""
    albedo_subpixel: int = 3
    """Rays per pixel along each axis of a first-hit albedo image (intersections only, no light): where the
    camera sees a purely diffuse surface, the radiance is rescaled to that albedo's pixel average, so textures
    and tile joints do not alias as a pixel-centre sample does (1: off)."""
    glossy_samples: int = 4
    """Fixed lobe samples where a ray continues in a glossy lobe (a polished floor)."""
    max_bounces: int = 9
    """Interfaces after the first that a camera ray may be followed through (mirror, glass, glossy lobe): a
    glass cup on a table has four faces before the table, a bottle's thick base or a lying cup more. At 5 those
    stayed dark: tabletop seeds 0-3 (8 frames, 424x240) read glass / ring mean level 0.94, 0.98 at 9."""
    min_weight: float = 1e-3
    """Continuations carrying less than this throughput (largest channel) are dropped."""
    indirect_scale: int = 1
    """The indirect light is estimated on a grid this many times coarser along each axis (1: full size). At 2
    (a quarter of the indirect paths) the bilinear upsampling of the indirect shading softens geometric edges:
    corridor_L1 at 424x240 keeps 0.70 of the converged reference's strongest gradients (0.82 at 1, revision 6's
    stream 0.82) and reads 33.5 dB against 33.8 at 1."""
    glass_shadows: str = "transmit"
    """How solid glass (cups, bottles, vases: Mitsuba ``dielectric``) meets the shadow rays (``GLASS_SHADOWS``):
    'transmit' lets them through with each face's Fresnel transmission (the thin-glass mask of one
    interface, ~0.96, up to ``SHADOW_GLASS_FACES`` faces), 'opaque' stops them as the path tracer does. A real
    clear cup casts a faint shadow brightened by its caustic; a path tracer lit by small lamps cannot find that
    caustic and draws the cup's shadow, and the table seen through and inside it, black: the emulated glass of
    the tabletop family read 0.80 of its surroundings' mean level where the real ClearGrasp glass reads
    1.16-2.06 (models/card-notes.md). Transmitted shadows drop the caustic's focusing but keep its light."""
    indirect_bounces: int = 6
    """Vertices of each indirect path after the visible surface (each with the lamps' direct light; Russian
    roulette from the third). A room's light keeps growing with them: tabletop's mean linear level (green)
    at 2 / 3 vertices is 0.083 / 0.090 against the 8-segment path tracer's 0.098."""

    def __post_init__(self) -> None:
        if self.glass_shadows not in GLASS_SHADOWS:
            raise ConfigError(f"ColourDirectConfig.glass_shadows must be one of {GLASS_SHADOWS}, got "
                              f"{self.glass_shadows!r}", key="rgb_camera.direct_pass.glass_shadows")
        for name, low in (("subpixel", 1), ("lamp_samples", 1), ("albedo_subpixel", 1), ("glossy_samples", 1),
                          ("max_bounces", 0),
                          ("indirect_scale", 1), ("indirect_bounces", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ConfigError(f"ColourDirectConfig.{name} must be an integer >= {low}, got {value!r}",
                                  key=f"rgb_camera.direct_pass.{name}")
        if not (np.isfinite(self.min_weight) and self.min_weight >= 0):
            raise ConfigError(f"ColourDirectConfig.min_weight must be >= 0, got {self.min_weight!r}",
                              key="rgb_camera.direct_pass.min_weight")


class _Lights:
    """A loaded colour scene's finite emitters at fixed sample points, and its shadow-ray occluders."""

    def __init__(self, loaded: LoadedScene, samples: int, occluders: Any, max_glass: int = 2) -> None:
        import drjit as dr
        import mitsuba

        self.dr, self.mi, self.flags = dr, loaded.module, mitsuba
        self.scene = loaded.scene
        mi = self.mi
        self.emitters = [em for em in self.scene.emitters() if not em.is_environment()]
        grid = (np.arange(samples, dtype=np.float32) + 0.5) / samples
        pts = [(float(u), float(v)) for v in grid for u in grid]
        self.n_points = len(pts)
        self.points_u = mi.Float([u for u, _ in pts])
        self.points_v = mi.Float([v for _, v in pts])
        self.ptrs = self.scene.emitters_dr()
        self.index = mi.UInt32([i for i, em in enumerate(self.scene.emitters()) if not em.is_environment()])
        self.occluders = occluders
        self.max_glass = int(max_glass)

    def _transmittance(self, ray: Any, active: Any) -> Any:
        """Color3f transmittance of shadow segments: 0 behind an opaque shape, the null transmission of each
        glass face crossed (at most ``max_glass``; one more: opaque)."""
        dr, mi = self.dr, self.mi
        occ = self.occluders
        if occ is None:
            return dr.select(self.scene.ray_test(ray, active), mi.Color3f(0.0), mi.Color3f(1.0))
        clear = active & ~occ.opaque.ray_test(ray, active)
        trans = dr.select(clear, mi.Color3f(1.0), mi.Color3f(0.0))
        if occ.glass is None:
            return trans
        alive = mi.Bool(clear)
        target = ray.o + ray.d * ray.maxt
        for _ in range(self.max_glass):
            si = occ.glass.ray_intersect(ray, alive)
            hit = alive & si.is_valid()
            t_null = si.bsdf().eval_null_transmission(si, hit)
            trans = dr.select(hit, trans * t_null, trans)
            ray = si.spawn_ray_to(target)
            alive = hit
        hit = alive & occ.glass.ray_test(ray, alive)  # one face more: taken as opaque
        return dr.select(hit, mi.Color3f(0.0), trans)

    def direct(self, si: Any, valid: Any, ctx: Any, diffuse_ctx: Any = None) -> Any:
        """Color3f light of the finite emitters reflected at each hit towards the ray's origin by the BSDF's
        components in ``ctx`` (0 where ``valid`` is False), emitter-major over the fixed sample points; with
        ``diffuse_ctx``, (that, the part the components in ``diffuse_ctx`` reflect)."""
        dr, mi = self.dr, self.mi
        n = dr.width(si)
        if not self.emitters:
            zero = dr.zeros(mi.Color3f, n)
            return zero if diffuse_ctx is None else (zero, dr.zeros(mi.Color3f, n))
        pairs = len(self.emitters) * self.n_points
        scale = 1.0 / self.n_points
        bsdf = si.bsdf()

        def cond(pair: Any, total: Any, part: Any) -> Any:
            return pair < pairs

        def body(pair: Any, total: Any, part: Any) -> tuple[Any, Any, Any]:
            point = pair % self.n_points
            em = dr.gather(mi.EmitterPtr, self.ptrs, dr.gather(mi.UInt32, self.index, pair // self.n_points), valid)
            sample = mi.Point2f(dr.gather(mi.Float, self.points_u, point), dr.gather(mi.Float, self.points_v, point))
            ds, value = em.sample_direction(si, sample, valid)
            active = valid & (ds.pdf > 0) & dr.any(value > 0)
            wo = si.to_local(ds.d)
            f = bsdf.eval(ctx, si, wo, active)
            active &= dr.any(f > 0)  # no shadow ray where the BSDF sends nothing
            ray = si.spawn_ray_to(ds.p)
            ray.maxt = ray.maxt * _SHADOW_END
            light = dr.select(active, value * self._transmittance(ray, active), mi.Color3f(0.0)) * scale
            if diffuse_ctx is not None:
                part = part + bsdf.eval(diffuse_ctx, si, wo, active) * light
            return pair + 1, total + f * light, part

        zero = dr.zeros(mi.Color3f, n)
        _, total, part = dr.while_loop(state=(dr.zeros(mi.UInt32, n), zero, dr.zeros(mi.Color3f, n)), cond=cond,
                                       body=body, labels=("pair", "total", "part"), label="colour lamp samples")
        return total if diffuse_ctx is None else (total, part)


def _np3(v: Any) -> np.ndarray:
    """(N, 3) float64 of an evaluated drjit 3-vector or colour."""
    return np.stack([np.asarray(v[0], dtype=np.float64), np.asarray(v[1], dtype=np.float64),
                     np.asarray(v[2], dtype=np.float64)], axis=1)


def _camera_rays(intr: Intrinsics, T: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(origins (N, 3), directions (N, 3)) world frame: ``n x n`` fixed rays per pixel (pixel centres at
    integer coordinates, as ``Intrinsics``), pixel-major, row-major sub-pixels."""
    h, w = intr.height, intr.width
    offs = (np.arange(n, dtype=np.float64) + 0.5) / n - 0.5
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    su = np.broadcast_to(xs[..., None, None] + offs[None, None, None, :], (h, w, n, n)).reshape(-1)
    sv = np.broadcast_to(ys[..., None, None] + offs[None, None, :, None], (h, w, n, n)).reshape(-1)
    d_cam = np.stack([(su - intr.cx_px) / intr.fx_px, (sv - intr.cy_px) / intr.fy_px, np.ones_like(su)], axis=1)
    d = d_cam @ T[:3, :3].T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.broadcast_to(T[:3, 3], d.shape).copy(), d


class _Pass:
    """One trace of the deterministic tree over a grid of camera rays (module docstring, 1 and 2)."""

    def __init__(self, loaded: LoadedScene, config: ColourDirectConfig, lights: _Lights,
                 indirect_lights: _Lights | None) -> None:
        import drjit as dr
        import mitsuba

        self.dr, self.mi, self.m = dr, loaded.module, mitsuba
        self.scene = loaded.scene
        self.config = config
        self.lights, self.indirect_lights = lights, indirect_lights
        self.ctx_diffuse = mitsuba.BSDFContext()
        self.ctx_diffuse.type_mask = int(mitsuba.BSDFFlags.DiffuseReflection | mitsuba.BSDFFlags.DiffuseTransmission)
        self.ctx_all = mitsuba.BSDFContext()

    def _vec(self, cls: Any, a: np.ndarray) -> Any:
        return cls(*[_aligned(a[:, c], np.float32) for c in range(3)])

    def run(self, o: np.ndarray, d: np.ndarray, n_pix: int, strata: int, cell: np.ndarray, n_cells: int,
            rng: np.random.Generator) -> dict[str, np.ndarray]:
        """Per-pixel means over the ``strata`` rays of each pixel (rays pixel-major): 'direct' and 'albedo'
        ((n_pix, 3) float64); and over the rays with ``cell`` >= 0 (N,), the coarse grid's cell each stands
        for: 'indirect', 'albedo_coarse' and 'normal' (first hit), (n_cells, 3) float64."""
        dr, mi, m, cfg = self.dr, self.mi, self.m, self.config
        n = len(o)
        pix = np.repeat(np.arange(n_pix), strata)
        sub = np.tile(np.arange(strata), n_pix)
        w = np.ones((n, 3), dtype=np.float32)
        glossy_ray = np.zeros(n, dtype=bool)  # continued in a glossy lobe: the lamps it meets are in `direct`
        starts: list[tuple[np.ndarray, ...]] = []  # (cell, origin, direction, throughput) of indirect paths
        cw = np.ones(n, dtype=np.float32)  # the coarse grid's weight of a ray (one glossy lobe sample carries g)
        fine_keys = ("direct", "albedo", "diffuse_hit", "diffuse_direct", "first_albedo")
        out = {k: np.zeros((n_pix, 3)) for k in fine_keys}
        out.update({k: np.zeros((n_cells, 3)) for k in ("indirect", "albedo_coarse", "normal")})
        null_flag = int(m.BSDFFlags.Null)
        delta = (int(m.BSDFFlags.DeltaReflection), int(m.BSDFFlags.DeltaTransmission))
        glossy = int(m.BSDFFlags.GlossyReflection | m.BSDFFlags.GlossyTransmission)
        for bounce in range(cfg.max_bounces + 1):
            if len(pix) == 0:
                break
            o, d, w, pix, sub, cell, glossy_ray, cw = _padded(o, d, w, pix, sub, cell, glossy_ray, cw)
            si = self.scene.ray_intersect(mi.Ray3f(self._vec(mi.Point3f, o), self._vec(mi.Vector3f, d)))
            valid = si.is_valid()
            bsdf = si.bsdf()
            # a lamp seen (not after a glossy lobe: the lamps' light in it is the last hit's `direct`), or the
            # environment where the ray leaves the scene
            seen_glossy = mi.Bool(_aligned(glossy_ray, np.bool_))
            light = dr.select(valid & seen_glossy, mi.Color3f(0.0), si.emitter(self.scene).eval(si))
            diffuse_light = None
            if bounce == 0:  # the visible surfaces' diffuse part too: it gets the albedo's pixel average
                nee, diffuse_light = self.lights.direct(si, valid, self.ctx_all, self.ctx_diffuse)
                light = light + nee
            elif glossy_ray.any() and self.indirect_lights is not None:
                # what a glossy lobe reflects is blurred by it: one point per lamp there
                light = light + (self.lights.direct(si, valid & ~seen_glossy, self.ctx_all)
                                 + self.indirect_lights.direct(si, valid & seen_glossy, self.ctx_all))
            else:
                light = light + self.lights.direct(si, valid, self.ctx_all)
            rho = dr.select(valid, bsdf.eval_diffuse_reflectance(si, valid), mi.Color3f(0.0))
            flags = dr.select(valid, bsdf.flags(), 0)
            t_null = bsdf.eval_null_transmission(si, valid)
            dr.eval(si, light, rho, flags, t_null, *(() if diffuse_light is None else (diffuse_light,)))
            light_np, rho_np = _np3(light), _np3(rho)
            out["direct"] += _bin(pix, w * light_np, n_pix)
            out["albedo"] += _bin(pix, w * rho_np, n_pix)
            sel = np.nonzero(cell >= 0)[0]
            if len(sel):
                out["albedo_coarse"] += _bin(cell[sel], (cw[:, None] * w * rho_np)[sel], n_cells)
                if bounce == 0:
                    normal = _np3(si.sh_frame.n) * np.array(valid, dtype=bool)[:, None]
                    out["normal"] += _bin(cell[sel], normal[sel], n_cells)
                diffuse = sel[(rho_np[sel].max(axis=1) * w[sel].max(axis=1)) > cfg.min_weight]
                if len(diffuse):
                    starts.append((cell[diffuse], *self._indirect_start(si, diffuse, cw[diffuse, None] * w[diffuse],
                                                                        rng)))
            flags_np = np.array(flags, dtype=np.uint32)
            valid_np = np.array(valid, dtype=bool)
            if bounce == 0:  # the camera sees a diffuse or glossy surface: its diffuse part, its albedo
                plain = valid_np & ((flags_np & (null_flag | delta[0] | delta[1])) == 0)
                out["diffuse_hit"] += _bin(pix, np.repeat(plain[:, None], 3, axis=1).astype(np.float64), n_pix)
                out["diffuse_direct"] += _bin(pix, _np3(diffuse_light), n_pix)
                out["first_albedo"] += _bin(pix, rho_np, n_pix)
            if bounce == cfg.max_bounces:
                break
            parts = []
            is_null = valid_np & ((flags_np & null_flag) != 0)
            if is_null.any():
                gi = np.nonzero(is_null)[0]
                gi_dr = mi.UInt32(_aligned(_padded_index(gi), np.uint32))
                p_g, n_g = dr.gather(mi.Point3f, si.p, gi_dr), dr.gather(mi.Normal3f, si.n, gi_dr)
                dr.eval(p_g, n_g)
                p_g, n_g = _rows3(p_g)[:len(gi)], _rows3(n_g)[:len(gi)]
                tn = _np3(t_null)[gi]
                dg = d[gi]
                mirrored = dg - 2.0 * np.sum(dg * n_g, axis=1, keepdims=True) * n_g
                one = np.ones(len(gi), np.float32)
                parts.append((gi, p_g, dg, w[gi] * tn, False, one))  # straight through
                parts.append((gi, p_g, mirrored, w[gi] * (1.0 - tn), False, one))  # the nested conductor: a mirror
            for flag in delta:
                idx = np.nonzero(valid_np & ~is_null & ((flags_np & flag) != 0))[0]
                if len(idx):
                    parts.append((*self._lobe(si, idx, w[idx], flag, np.full(len(idx), 0.5), np.full(len(idx), 0.5),
                                              np.full(len(idx), 0.5)), False, np.ones(len(idx), np.float32)))
            idx = np.nonzero(valid_np & ~is_null & ((flags_np & glossy) != 0))[0]
            if len(idx):
                g = cfg.glossy_samples
                ridx = np.repeat(idx, g)
                k = np.arange(len(ridx)) % g
                si_r = dr.gather(type(si), si, mi.UInt32(_aligned(_padded_index(ridx), np.uint32)))
                dr.eval(si_r.p)
                key = _world_cells(_rows3(si_r.p)[:len(ridx)], 0.01)
                stratum = (sub[ridx] * g + k).astype(np.float64)
                side = np.ceil(np.sqrt(strata * g))
                su = np.mod((np.mod(stratum, side) + 0.5) / side + _hash01(key, 2 * bounce + 1), 1.0)
                sv = np.minimum(np.mod((np.floor(stratum / side) + 0.5) / side + _hash01(key, 2 * bounce + 2), 1.0),
                                1.0 - 1e-6)
                # the coarse grid follows the first lobe sample only, at g times its weight: one indirect path
                # per lobe instead of g
                first = np.where(k == 0, np.float32(g), np.float32(0.0))
                parts.append((*self._lobe(si, ridx, w[ridx] / g, glossy, np.full(len(ridx), 0.5), su, sv), True, first))
            keep = [np.nonzero(np.isfinite(p[3]).all(axis=1) & (p[3].max(axis=1) > cfg.min_weight))[0] for p in parts]
            if not any(len(k) for k in keep):
                break
            src = np.concatenate([p[0][k] for p, k in zip(parts, keep, strict=True)])
            d = np.concatenate([p[2][k] for p, k in zip(parts, keep, strict=True)])
            o = np.concatenate([p[1][k] for p, k in zip(parts, keep, strict=True)]) + 1e-4 * d
            w = np.concatenate([p[3][k] for p, k in zip(parts, keep, strict=True)]).astype(np.float32)
            glossy_ray = np.concatenate([np.full(len(k), p[4]) for p, k in zip(parts, keep, strict=True)])
            cmul = np.concatenate([p[5][k] for p, k in zip(parts, keep, strict=True)])
            pix, sub, cell, cw = pix[src], sub[src], np.where(cmul > 0, cell[src], -1), cw[src] * cmul
        if starts:  # every indirect path of every vertex of the tree in one batch
            cells, o_i, d_i, w_i = (np.concatenate(parts) for parts in zip(*starts, strict=True))
            keep = np.nonzero(w_i.max(axis=1) > 0)[0]
            if len(keep):
                out["indirect"] += _bin(cells[keep], self._indirect(o_i[keep], d_i[keep], w_i[keep], rng), n_cells)
        return {k: v / strata if k in fine_keys else v for k, v in out.items()}

    def albedo_image(self, o: np.ndarray, d: np.ndarray, n_pix: int, strata: int) -> np.ndarray:
        """(n_pix, 3) float64 mean diffuse albedo of the first hits of ``strata`` rays per pixel (rays
        pixel-major; 0 where a ray misses): the box filter's average of the texture over each pixel."""
        dr, mi = self.dr, self.mi
        si = self.scene.ray_intersect(mi.Ray3f(self._vec(mi.Point3f, o), self._vec(mi.Vector3f, d)))
        valid = si.is_valid()
        rho = dr.select(valid, si.bsdf().eval_diffuse_reflectance(si, valid), mi.Color3f(0.0))
        dr.eval(rho)
        return _bin(np.repeat(np.arange(n_pix), strata), _np3(rho), n_pix) / strata

    def _lobe(self, si: Any, idx: np.ndarray, w: np.ndarray, flag: int, s1: np.ndarray, su: np.ndarray,
              sv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(source lanes, origins, directions, weights) of rays continued from hits ``idx`` in the BSDF lobes
        ``flag`` with the given sample numbers (Mitsuba's sampled weight times ``w``)."""
        dr, mi, m = self.dr, self.mi, self.m
        n = len(idx)
        idx_p, s1, su, sv = (_padded_index(a) for a in (idx, s1, su, sv))
        si_r = dr.gather(type(si), si, mi.UInt32(_aligned(idx_p, np.uint32)))
        ctx = m.BSDFContext()
        ctx.type_mask = flag
        bs, bw = si_r.bsdf().sample(ctx, si_r, mi.Float(_aligned(s1, np.float32)),
                                    mi.Point2f(_aligned(su, np.float32), _aligned(sv, np.float32)))
        wo = si_r.to_world(bs.wo)
        ok = bs.pdf > 0
        bw = dr.select(ok, bw, mi.Color3f(0.0))
        dr.eval(wo, bw, si_r.p)
        return idx, _rows3(si_r.p)[:n], _rows3(wo)[:n], w * _np3(bw)[:n]

    def _indirect_start(self, si: Any, idx: np.ndarray, w: np.ndarray,
                        rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(origins, directions, throughputs) (len(idx), 3) of the indirect paths that leave hits ``idx`` in
        their BSDF's diffuse lobe (cosine-sampled with numbers from ``rng``), the throughput times ``w``."""
        dr, mi = self.dr, self.mi
        n = len(idx)
        idx_p = _padded_index(idx)
        si = dr.gather(type(si), si, mi.UInt32(_aligned(idx_p, np.uint32)))
        r = rng.random((3, len(idx_p)), dtype=np.float32)
        bs, bw = si.bsdf().sample(self.ctx_diffuse, si, mi.Float(_aligned(r[0], np.float32)),
                                  mi.Point2f(_aligned(r[1], np.float32), _aligned(r[2], np.float32)))
        bw = dr.select(bs.pdf > 0, bw, mi.Color3f(0.0))
        ray = si.spawn_ray(si.to_world(bs.wo))
        dr.eval(ray.o, ray.d, bw)
        return _rows3(ray.o)[:n], _rows3(ray.d)[:n], (w * _np3(bw)[:n]).astype(np.float32)

    def _indirect(self, o: np.ndarray, d: np.ndarray, w: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """(N, 3) light reaching (N, 3) origins along directions ``d`` from the scene's lit surfaces, times the
        throughputs ``w`` (N, 3): ``indirect_bounces`` vertices each with the lamps' direct light (one point
        per lamp), a lamp's radiance only right after a delta bounce (the other hits of a lamp are the last
        vertex's direct light), the environment where a path leaves the scene; Russian roulette from the
        third vertex (module docstring, 2)."""
        dr, mi, m = self.dr, self.mi, self.m
        lights = self.indirect_lights
        n = len(o)
        o, d, w = (np.concatenate([a, a]) if n == 1 else a for a in (o, d, w))  # _padded_index
        k = len(o)
        ray = mi.Ray3f(mi.Point3f(*[_aligned(o[:, c], np.float32) for c in range(3)]),
                       mi.Vector3f(*[_aligned(d[:, c], np.float32) for c in range(3)]))
        throughput = mi.Color3f(*[_aligned(w[:, c], np.float32) for c in range(3)])
        start = dr.maximum(dr.max(throughput), 1e-8)
        total = dr.zeros(mi.Color3f, k)
        active = mi.Bool(_aligned(np.ones(k), np.bool_))
        prev_delta = mi.Bool(_aligned(np.zeros(k), np.bool_))
        for step in range(self.config.indirect_bounces + 1):
            si = self.scene.ray_intersect(ray, active)
            emitter = si.emitter(self.scene)
            env = active & ~si.is_valid()
            lamp = active & si.is_valid() & prev_delta & (emitter != None)  # noqa: E711 - drjit's null test
            total += dr.select(env | lamp, throughput * emitter.eval(si, env | lamp), mi.Color3f(0.0))
            active = active & si.is_valid()
            if step == self.config.indirect_bounces:
                break
            if lights is not None:
                total += dr.select(active, throughput * lights.direct(si, active, self.ctx_all), mi.Color3f(0.0))
            r = rng.random((4, k), dtype=np.float32)
            bs, bw = si.bsdf().sample(self.ctx_all, si, mi.Float(_aligned(r[0], np.float32)),
                                      mi.Point2f(_aligned(r[1], np.float32), _aligned(r[2], np.float32)), active)
            throughput = throughput * dr.select(active & (bs.pdf > 0), bw, mi.Color3f(0.0))
            prev_delta = m.has_flag(bs.sampled_type, m.BSDFFlags.Delta)
            if step + 1 >= _ROULETTE_FROM:  # Russian roulette on the throughput against the path's start
                q = dr.minimum(dr.max(throughput) / start, 0.95)
                survive = mi.Float(_aligned(r[3], np.float32)) < q
                throughput = dr.select(survive, throughput / q, mi.Color3f(0.0))
                active = active & survive
            active = active & dr.any(throughput > 0)
            ray = si.spawn_ray(si.to_world(bs.wo))
            dr.eval(ray, throughput, total, active, prev_delta)
        dr.eval(total)
        return _np3(total)[:n]


_ROULETTE_FROM = 2
"""Indirect path step from which Russian roulette may end a path (as ``ColourCameraConfig.rr_depth`` 2)."""


def _aligned(a: np.ndarray, dtype: Any) -> np.ndarray:
    """A contiguous 1-D copy of ``a`` at a 64-byte-aligned address. drjit maps a numpy array's memory into a
    kernel as it is and compiles the kernel for that array's alignment, so arrays at varying alignments
    compiled the same kernel again every frame (0.3-0.5 s each, 2-6 per 424x240 frame)."""
    a = np.asarray(a).ravel()
    size = np.dtype(dtype).itemsize
    buf = np.zeros(a.size + 64 // size, dtype=dtype)
    off = (-buf.ctypes.data % 64) // size
    out = buf[off:off + a.size]
    out[...] = a
    return out


def _padded_index(a: np.ndarray) -> np.ndarray:
    """``a`` with its one entry repeated where it has one: a batch of one lane is a drjit literal, which
    compiles kernels of its own (hundreds of ms each); callers keep the first ``len(a)`` results."""
    return np.concatenate([a, a]) if len(a) == 1 else a


def _padded(o: np.ndarray, d: np.ndarray, w: np.ndarray, pix: np.ndarray, sub: np.ndarray, cell: np.ndarray,
            flag: np.ndarray, cw: np.ndarray) -> tuple[np.ndarray, ...]:
    """A batch of one ray padded with a copy of weight 0 that stands for no coarse cell (``_padded_index``)."""
    if len(o) != 1:
        return o, d, w, pix, sub, cell, flag, cw
    return (np.concatenate([o, o]), np.concatenate([d, d]), np.concatenate([w, np.zeros_like(w)]),
            np.concatenate([pix, pix]), np.concatenate([sub, sub]), np.concatenate([cell, [-1]]),
            np.concatenate([flag, flag]), np.concatenate([cw, cw]))


def _bin(pix: np.ndarray, values: np.ndarray, n_pix: int) -> np.ndarray:
    """(n_pix, 3) per-pixel sums of (N, 3) ``values`` (in the rays' order: the same bits every time)."""
    return np.stack([np.bincount(pix, weights=values[:, c], minlength=n_pix) for c in range(3)], axis=1)


def _occluders(loaded: LoadedScene, glass_shadows: str) -> Any:
    """The colour scene's shadow-ray occluders for ``glass_shadows`` (``split_occluders``, solid glass among
    the glass where 'transmit'; made once per mode, under the 'rgb' variant; ``LoadedScene.occluders`` holds
    them by mode)."""
    if not isinstance(loaded.occluders, dict):
        loaded.occluders = {}
    if glass_shadows not in loaded.occluders:
        import mitsuba

        from glaresim.render.mitsuba_scene import use_variant

        before = mitsuba.variant()
        use_variant("rgb")
        try:
            loaded.occluders[glass_shadows] = split_occluders(loaded.scene, glass_shadows == "transmit") or False
        finally:
            if before is not None and mitsuba.variant() != before:
                mitsuba.set_variant(before)
    return loaded.occluders[glass_shadows] or None


def colour_lamp_pass(loaded: LoadedScene, intrinsics: Intrinsics, T_world_from_rgb: np.ndarray, seed: int,
                     config: ColourDirectConfig = ColourDirectConfig(),
                     denoiser: str = "oidn", quality: str = "fast") -> np.ndarray:
    """(h, w, 3) float32 linear RGB of the colour camera (``intrinsics``, optical-frame pose
    ``T_world_from_rgb``) in the loaded 'rgb' scene: deterministic direct light plus the coarse indirect
    estimate from ``seed``, denoised by ``denoiser`` ('oidn' or 'none', OIDN ``quality``; module docstring).

    The coarse grid's cell (i, j) is the pixel (s i + (s - 1) // 2, s j + (s - 1) // 2) of the full grid, s =
    ``indirect_scale``: its first sub-pixel ray's tree carries the indirect paths (one trace for both)."""
    import cv2

    from glaresim.render.colour_camera import denoise

    T = check_pose(T_world_from_rgb, "T_world_from_rgb")
    occ = _occluders(loaded, config.glass_shadows)
    faces = SHADOW_GLASS_FACES if config.glass_shadows == "transmit" else 2
    tracer = _Pass(loaded, config, _Lights(loaded, config.lamp_samples, occ, faces),
                   _Lights(loaded, 1, occ, faces))
    h, w = intrinsics.height, intrinsics.width
    n, s = config.subpixel, config.indirect_scale
    off = (s - 1) // 2
    hs, ws = len(range(off, h, s)), len(range(off, w, s))
    o, d = _camera_rays(intrinsics, T, n)
    ys, xs = np.divmod(np.repeat(np.arange(h * w), n * n), w)
    first = np.tile(np.arange(n * n) == 0, h * w)
    chosen = first & ((ys - off) % s == 0) & ((xs - off) % s == 0) & (ys >= off) & (xs >= off)
    cell = np.where(chosen, ((ys - off) // s) * ws + (xs - off) // s, -1)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xD1EC7]))
    out = tracer.run(o, d, h * w, n * n, cell, hs * ws, rng)
    coarse = {k: out[k].reshape(hs, ws, 3).astype(np.float32) for k in ("indirect", "albedo_coarse", "normal")}
    indirect = coarse["indirect"]
    if denoiser == "oidn" and indirect.any():  # (OIDN makes ~1 % light of an all-zero image near its borders)
        indirect = np.maximum(denoise(indirect, np.clip(coarse["albedo_coarse"], 0.0, 1.0), coarse["normal"],
                                      quality), 0.0)
    a_c = coarse["albedo_coarse"]
    ratio = np.where(a_c > 1e-4, indirect / np.maximum(a_c, 1e-4), 0.0).astype(np.float32)
    if s > 1:  # bilinear, cell (i, j) at pixel (s i + off, s j + off); the edges repeat the outer cells
        mx = np.broadcast_to(((np.arange(w, dtype=np.float32) - off) / s)[None, :], (h, w))
        my = np.broadcast_to(((np.arange(h, dtype=np.float32) - off) / s)[:, None], (h, w))
        ratio = cv2.remap(ratio, np.ascontiguousarray(mx), np.ascontiguousarray(my), cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE)
    albedo = out["albedo"].reshape(h, w, 3).astype(np.float32)
    direct = out["direct"].reshape(h, w, 3).astype(np.float32)
    linear = direct + albedo * ratio
    k = config.albedo_subpixel
    if k > 1:
        # pixels whose rays all see a diffuse or glossy surface first: its diffuse part (direct and indirect)
        # = albedo x shading, the shading from the traced rays, the albedo averaged over k x k rays (the box
        # filter's average of the texture); the rest (glossy highlights, reflections) as traced
        o, d = _camera_rays(intrinsics, T, k)
        fine = tracer.albedo_image(o, d, h * w, k * k).reshape(h, w, 3).astype(np.float32)
        first = out["first_albedo"].reshape(h, w, 3).astype(np.float32)
        diffuse = out["diffuse_direct"].reshape(h, w, 3).astype(np.float32) + first * ratio
        plain = (out["diffuse_hit"].reshape(h, w, 3) > 0.999) & (first > 1e-4)
        linear = np.where(plain, linear + diffuse * (fine / np.maximum(first, 1e-4) - 1.0), linear)
    return np.ascontiguousarray(linear, dtype=np.float32)
