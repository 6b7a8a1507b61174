"""Scene side: build, exact ground truth and Mitsuba export of ``corridor_L2``, against baselines in the same run.

Printed (median of ``--repeats`` runs, seconds, and ratios):
- ``build``: spec + seed -> Scene.
- ``gt_occupancy`` (exact: triangles clipped to the band, rasterised with the separating-axis test) against
  the sampling baseline ``glaresim.grid.occupancy_from_points`` on points spread over every triangle at
  ~2.5 cm spacing (approximate, and still misses thin glass between samples). Target: exact <= 2x sampling.
- ``observed_cells`` per pose (the F_gt ray fan) over the whole trajectory.
- ``mitsuba_dict``: first call (in-memory meshes built) against a cached call. Target: cached <= 1 % of first.

    .venv/bin/python benchmarks/bench_scene.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from glaresim.config import CostmapConfig
from glaresim.grid import occupancy_from_points
from glaresim.render import mitsuba_dict
from glaresim.scene import build, gt_occupancy, observed_cells, scene_grid


def _time(fn, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def _surface_points(scene, spacing_m: float = 0.025) -> np.ndarray:
    """Points over every triangle (barycentric lattice with ~spacing_m between neighbours)."""
    pts = []
    for m in scene.meshes:
        tris = np.asarray(m.mesh.triangles)
        for tri in tris:
            n = max(1, int(np.ceil(max(np.linalg.norm(tri[1] - tri[0]), np.linalg.norm(tri[2] - tri[0])) / spacing_m)))
            u, v = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
            keep = u + v <= n
            a, b = u[keep] / n, v[keep] / n
            pts.append(tri[0] + a[:, None] * (tri[1] - tri[0]) + b[:, None] * (tri[2] - tri[0]))
    return np.concatenate(pts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    cfg = CostmapConfig()
    build("corridor_L2", 1)  # imports, numba caches
    t_build, scene = _time(lambda: build("corridor_L2", 0), args.repeats)
    grid = scene_grid(scene, cfg)
    gt_occupancy(scene, grid, cfg)
    t_exact, occ = _time(lambda: gt_occupancy(scene, grid, cfg), args.repeats)
    pts = _surface_points(scene)
    t_sample, occ_s = _time(lambda: occupancy_from_points(pts, grid, cfg), args.repeats)
    n_poses = len(scene.trajectory)
    t_obs, _ = _time(lambda: observed_cells(occ, grid, scene.trajectory), max(1, args.repeats // 2))

    from glaresim.render.backend import setup_mitsuba

    setup_mitsuba("mono")
    t0 = time.perf_counter()
    mitsuba_dict(scene, "mono")
    t_first = time.perf_counter() - t0
    t_cached, _ = _time(lambda: mitsuba_dict(scene, "mono"), args.repeats)

    print(f"scene corridor_L2 seed 0: {len(scene.meshes)} meshes, {sum(len(m.mesh.faces) for m in scene.meshes)} "
          f"triangles, {n_poses} poses, grid {grid.shape}")
    print(f"build                      {t_build:8.4f} s")
    print(f"gt_occupancy exact         {t_exact:8.4f} s   {int(occ.sum())} cells")
    print(f"occupancy_from_points      {t_sample:8.4f} s   {int(occ_s.sum())} cells from {len(pts)} surface samples")
    print(f"  ratio exact / sampling   {t_exact / t_sample:8.2f}   (target <= 2)")
    print(f"  cells only exact / only sampling: {int((occ & ~occ_s).sum())} / {int((occ_s & ~occ).sum())}")
    print(f"observed_cells             {t_obs:8.4f} s   {1e3 * t_obs / n_poses:.3f} ms per pose")
    print(f"mitsuba_dict first         {t_first:8.4f} s")
    print(f"mitsuba_dict cached        {t_cached:8.6f} s")
    print(f"  ratio cached / first     {t_cached / t_first:8.4f}   (target <= 0.01)")


if __name__ == "__main__":
    main()
