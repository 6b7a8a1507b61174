"""Costmap update time per 848x480 frame, numba vs the plain numpy reference, and the L2 corridor table.

Part 1 (always): one update = projection + clearing + RGF (paper eq. (1)) + hysteresis + Nav2 inflation
of an 848x480 frame of the synthetic L2 corridor (``glaresim.costmap.synthetic``) with a noisy-oracle
reliability map, pinned to one core. Printed per pixel stride: the median and minimum over
``--repeats`` runs of the numba path (``LocalCostmap``) and of the numpy reference (``NumpyCostmap``) in
the same process, their ratio, and the numba path's parts. Target: <= 5 ms (the paper: 10 ms on a
Jetson Orin Nano).

Part 1b (always): the map backends side by side in the same run, one core: a naive-fusion step (update +
costs) of 848x480 frames of the synthetic corridor driven at 30 fps, 5 cm per frame (so the window
scrolls every frame and the TSDF decays every 6th frame, 0.2 s), through the grid (``LocalCostmap``) and
the nvblox-style TSDF (``TsdfCostmap``: integration, decay when due, slice, costs). Median, 90th percentile
and maximum after warm-up, and the TSDF's parts. Target: TSDF <= 10 ms (issue 45; the paper's Table VII
costmap update is 10 ms on a Jetson; nvblox's Orin Nano TSDF 2.1 ms plus ESDF 6.2 ms).

Part 2 (when glaresim.drm imports): the full online step on 2 cores: DRM-Net inference
(``glaresim.drm.infer.Reliability`` around an untrained ``DRMNet``, the network alone: its timing does not
depend on the weights; then, where models/drm.safetensors exists, the shipped weights with the native
refinement and calibration they carry, the default) + the update. Target <= 12 ms.

Part 3 (``--table``): FOR / FSR of every method on the synthetic L2 corridor (a scripted stand-in), plus
obstacle recall OR (``glaresim.metrics.obstacle_recall`` over the visible obstacle cells), which FOR/FSR
alone do not show. Emulated corridors: ``benchmarks/bench_rgf.py``.

    .venv/bin/python benchmarks/bench_costmap.py                 # parts 1-2
    .venv/bin/python benchmarks/bench_costmap.py --table         # and the corridor table
"""

from __future__ import annotations

import argparse
import itertools
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")  # before numba loads: the timings are one core's

import numpy as np

from glaresim.config import SensorConfig
from glaresim.costmap import (
    METHODS,
    GroundTruthMap,
    LocalCostmap,
    NumpyCostmap,
    fuse_frames,
    kernels,
    match_reliability,
)
from glaresim.costmap import _tsdf_kernels as tk
from glaresim.costmap.layer import frame_arrays
from glaresim.costmap.synthetic import NoisyReliability, corridor_frames, corridor_ground_truth, oracle_reliability
from glaresim.frame import Frame, Intrinsics


def _times_ms(fn, repeats: int) -> np.ndarray:
    out = np.zeros(repeats)
    for k in range(repeats):
        t0 = time.perf_counter()
        fn()
        out[k] = (time.perf_counter() - t0) * 1e3
    return out


def _warm_map(cls, frames: list[Frame], rel: np.ndarray, stride: int) -> LocalCostmap:
    m = cls(stride=stride)
    for f in frames:
        m.update_frame(f, reliability=rel)
    m.costs()
    return m


def part_update(repeats: int) -> None:
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    s = SensorConfig()
    intr = Intrinsics.from_hfov(s.width, s.height, s.hfov_deg)
    frames = corridor_frames(12, intr, seed=0)
    frame = frames[-1]
    rel = NoisyReliability(0.15, seed=1)(frame)
    print(f"## One costmap update, {s.width}x{s.height}, one core, {repeats} runs (ms: median / min)")
    print("| stride | numba update+inflate | numpy reference | numpy / numba | accumulate | raytrace | eq.1+hyst "
          "| inflate |")
    print("|---|---|---|---|---|---|---|---|")
    for stride in (1, 2):
        m = _warm_map(LocalCostmap, frames, rel, stride)
        ref = _warm_map(NumpyCostmap, frames, rel, stride)

        def numba_step(m=m):
            m.update_frame(frame, reliability=rel)
            m.costs()

        def numpy_step(ref=ref):
            ref.update_frame(frame, reliability=rel)
            ref.costs()

        t_nb = _times_ms(numba_step, repeats)
        t_np = _times_ms(numpy_step, max(repeats // 5, 3))
        intr_a, T, grid, params = frame_arrays(intr, frame.T_world_from_camera, m.spec, m.config)
        c = m.config

        def acc(m=m, stride=stride, args=(intr_a, T, grid, params)):
            return kernels.accumulate_frame(frame.depth_m, rel, True, *args, stride,
                                            m._mark_sum, m._mark_cnt, m._ends, m._end_w)

        t_acc = _times_ms(acc, repeats)
        ci, cj = acc()
        t_ray = _times_ms(lambda m=m, ci=ci, cj=cj: kernels.raytrace_ends(m._ends, m._end_w, ci, cj, m._free,
                                                                          m._free_w), repeats)
        t_upd = _times_ms(lambda m=m, c=c: kernels.update_cells(
            m._mark_sum, m._mark_cnt, m._free, m._free_w, m.prob.copy(), m.known.copy(), m.occupied.copy(),
            m.streak.copy(), c.forgetting, kernels.RULES[c.update_rule], 1, c.t_on, c.t_off), repeats)
        t_inf = _times_ms(m.costs, repeats)
        print(f"| {stride} | {np.median(t_nb):.2f} / {t_nb.min():.2f} | {np.median(t_np):.1f} / {t_np.min():.1f} | "
              f"{np.median(t_np) / np.median(t_nb):.1f}x | {np.median(t_acc):.2f} | {np.median(t_ray):.2f} | "
              f"{np.median(t_upd):.2f} | {np.median(t_inf):.2f} |")
    part_backends(intr, repeats)
    part_drm(frames, repeats)


def part_backends(intr: Intrinsics, repeats: int, warmup: int = 12) -> None:
    """Grid vs TSDF naive-fusion step on a moving 30 fps sequence, same process, one core."""
    from glaresim.costmap.tsdf import TsdfCostmap

    frames = corridor_frames(warmup + repeats, intr, seed=0)
    print(f"\n## Naive-fusion step per backend, {intr.width}x{intr.height}, one core (NUMBA_NUM_THREADS="
          f"{os.environ.get('NUMBA_NUM_THREADS')}), {repeats} frames after {warmup} of warm-up, moving 5 cm and "
          "1/30 s per frame (ms)")
    print("| backend | median | p90 | max | update | costs | CPU time median | CPU p90 |")
    print("|---|---|---|---|---|---|---|---|")
    tsdf_parts = None
    for name, cls in (("grid", LocalCostmap), ("tsdf", TsdfCostmap)):
        for _ in range(2):  # the second pass is timed: numba compiled, caches warm
            m = cls()
            t_upd, t_cost, t_cpu = np.zeros(repeats), np.zeros(repeats), np.zeros(repeats)
            for k, f in enumerate(frames):
                c0 = time.thread_time()
                t0 = time.perf_counter()
                m.update_frame(f)
                t1 = time.perf_counter()
                m.costs()
                t2 = time.perf_counter()
                c1 = time.thread_time()
                if k >= warmup:
                    t_upd[k - warmup], t_cost[k - warmup] = (t1 - t0) * 1e3, (t2 - t1) * 1e3
                    t_cpu[k - warmup] = (c1 - c0) * 1e3
        total = t_upd + t_cost
        # CPU time leaves out the time the process waited for the core (a shared machine); wall time does not
        print(f"| {name} | {np.median(total):.2f} | {np.percentile(total, 90):.2f} | {total.max():.2f} | "
              f"{np.median(t_upd):.2f} | {np.median(t_cost):.2f} | {np.median(t_cpu):.2f} | "
              f"{np.percentile(t_cpu, 90):.2f} |")
        if name == "tsdf":
            tsdf_parts = m
    m = tsdf_parts
    f = frames[-1]
    T = f.T_world_from_camera
    T_cw = np.linalg.inv(T)
    c, t = m.config, m.tsdf_config
    params = np.array([m.spec.origin_xy_m[0], m.spec.origin_xy_m[1], c.resolution_m,
                       (m.layer0 + 0.5) * c.resolution_m, 0.5, t.truncation_m, m._max_dist, t.max_weight,
                       float(np.float32(c.tau_r)), c.depth_min_m])
    intr_a = np.array([intr.fx_px, intr.fy_px, intr.cx_px, intr.cy_px])
    n = c.cells
    ones = np.ones(f.depth_m.shape, np.float32)
    d, w, st, cs = m.tsdf_m.copy(), m.weight.copy(), m._stamp.copy(), m._col_seen.copy()
    fid = m._frame_id + 1
    t_int = _times_ms(lambda: tk.integrate_frame(f.depth_m, ones, False, intr_a, T_cw, params, m._modes,
                                                 m._gi0 % n, m._gj0 % n, d, w, st, cs, fid), repeats)
    voxels = tk.integrate_frame(f.depth_m, ones, False, intr_a, T_cw, params, m._modes, m._gi0 % n, m._gj0 % n,
                                d, w, st, cs, fid)
    args = (t.min_weight, t.max_site_distance_m, t.obstacle == "inside", cs, fid)
    outs = (m._slice.copy(), m._known.copy(), m._site.copy(), m._streak.copy(), 1, m._occupied.copy())
    t_sl = _times_ms(lambda: tk.slice_columns(d, w, *args, False, *outs), repeats)
    t_sl_all = _times_ms(lambda: tk.slice_columns(d, w, *args, True, *outs), repeats)
    t_dec = _times_ms(lambda: tk.decay_volume(d, w, st, cs, fid - 1, 1.0, 0.0), repeats)  # factor 1: W unchanged
    print(f"TSDF parts (median): integration {np.median(t_int):.2f} ({voxels} voxel updates), slice of the "
          f"updated columns {np.median(t_sl):.2f}, slice of all {np.median(t_sl_all):.2f} (after a decay), "
          f"decay {np.median(t_dec):.2f} (every 0.2 s); target <= 10 ms per step")


def part_drm(frames: list[Frame], repeats: int) -> None:
    try:
        import torch

        from glaresim.drm.infer import Reliability
        from glaresim.drm.model import DRMNet
    except ImportError as err:
        print(f"\nDRM step skipped: glaresim.drm does not import ({err})")
        return
    os.sched_setaffinity(0, set(sorted(os.sched_getaffinity(0) | set(range(os.cpu_count() or 1)))[:2]))
    torch.manual_seed(0)
    frames = [f if f.rgb is not None else _with_grey_rgb(f) for f in frames]
    from glaresim.drm.weights import default_model_path

    sources = [("untrained DRMNet: the network alone", Reliability(model=DRMNet(), threads=2))]
    if default_model_path().exists():  # the shipped weights add their native refinement and calibration
        sources.append(("shipped weights: network + native refinement + calibration", Reliability(threads=2)))
    for label, source in sources:
        _online_step(frames, source, label, repeats)


def _online_step(frames: list[Frame], source, label: str, repeats: int) -> None:
    """Time one online step (R of the last frame, R -> correct-match probability, one costmap update)."""
    m = LocalCostmap(stride=2)
    for a, b in itertools.pairwise(frames):
        m.update_frame(b, reliability=source(b, previous=a))
    prev, cur = frames[-2], frames[-1]
    t_drm = _times_ms(lambda: source(cur, previous=prev), repeats)
    rel = source(cur, previous=prev)

    def step():
        m.update_frame(cur, reliability=rel)
        m.costs()

    t_map = _times_ms(step, repeats)
    c = m.config
    t_match = _times_ms(lambda: match_reliability(rel, cur.depth_m, cur.intrinsics.fx_px, c.stereo_baseline_m,
                                                  c.match_noise_px or 0.13), repeats)
    print(f"\n## Online step on 2 cores ({source.backend}, {label}, stride 2), ms median / min")
    print(f"DRM inference {np.median(t_drm):.2f} / {t_drm.min():.2f}; R -> correct-match probability "
          f"{np.median(t_match):.2f} / {t_match.min():.2f}; costmap update {np.median(t_map):.2f} / "
          f"{t_map.min():.2f}; total {np.median(t_drm) + np.median(t_match) + np.median(t_map):.2f} (target <= 12)")


def _with_grey_rgb(f: Frame) -> Frame:
    import dataclasses

    return dataclasses.replace(f, rgb=np.full((*f.shape, 3), 128, np.uint8))


def part_table(n_frames: int) -> None:
    from glaresim.metrics import obstacle_recall
    from glaresim.scene.ground_truth import visible_cells

    intr = Intrinsics.from_hfov(424, 240, SensorConfig().hfov_deg)
    grid, occ, interior = corridor_ground_truth()
    print(f"\n## Synthetic L2 corridor (stand-in), {n_frames} frames at 424x240, final map")
    print("| method | FOR | FSR | OR |")
    print("|---|---|---|---|")
    for seed in (0,):
        frames = corridor_frames(n_frames, intr, seed=seed)
        seen, visible = visible_cells(occ, grid, [f.T_world_from_camera for f in frames], intr)
        gt = GroundTruthMap(grid, occ, interior & seen, visible)
        runs = [(m, None) for m in METHODS if m != "drm"]
        runs += [("drm (oracle R)", oracle_reliability), ("drm (noisy R, sd 0.15)", NoisyReliability(0.15, 1)),
                 ("drm (noisy R, sd 0.3)", NoisyReliability(0.3, 1))]
        for name, rel in runs:
            method = name.split(" ")[0]
            res = fuse_frames(frames, method, reliability=rel, gt=gt)
            vis, _ = gt.recall_sets(res.spec)
            row = res.rows[-1]
            print(f"| {name} | {row['for']:.4f} | {row['fsr']:.4f} | {obstacle_recall(res.costs == 254, vis):.3f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--table", action="store_true", help="also print the L2 corridor method table")
    parser.add_argument("--frames", type=int, default=40, help="corridor frames for --table")
    parser.add_argument("--backends-only", action="store_true", help="only part 1b, grid vs TSDF")
    args = parser.parse_args()
    if args.backends_only:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
        s = SensorConfig()
        part_backends(Intrinsics.from_hfov(s.width, s.height, s.hfov_deg), args.repeats)
        return
    part_update(args.repeats)
    if args.table:
        part_table(args.frames)


if __name__ == "__main__":
    main()
