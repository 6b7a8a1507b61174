"""D4-style matcher vs OpenCV StereoSGBM at 848x480 on the same pair, in the same run.

The pair: a random-dot texture (blurred Gaussian dots, 0.15 dots/px^2, read noise 2 grey levels) on a
slanted background plane (disparity 20 + 0.04 x px, 20..54 px) with a fronto-parallel box in front
(disparity 80 px, 240x200 px), rendered exactly at sub-pixel positions (``glaresim.stereo.synthetic``).
``glaresim.stereo.match`` (126 disparities, Default preset, all numba threads) and
``cv2.StereoSGBM`` (128 disparities, block 7, P1 8*49, P2 32*49, MODE_SGBM) run alternately, so both
see the same machine load. Printed: median and minimum wall time of each over ``--repeats`` runs, the
matcher with one thread, both single-threaded in CPU time (less sensitive to other processes on a
shared machine), the ratios (target: matcher <= 1.5x SGBM), and each one's fill and accuracy against the
known disparity (interior pixels away from the left band and the box's occlusion).

    .venv/bin/python benchmarks/bench_stereo.py [--repeats 7]
"""

from __future__ import annotations

import argparse
import os
import time

import cv2
import numba
import numpy as np

from glaresim.stereo import PRESETS, match
from glaresim.stereo.synthetic import DotTexture, quantize

WIDTH, HEIGHT = 848, 480


def scene_pair(seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(left, right) uint8, (H, W) true left disparity in px, (H, W) bool scored mask."""
    rng = np.random.default_rng(seed)
    a, b = 20.0, 0.04
    box_d, bx0, bx1, by0, by1 = 80.0, 420, 660, 140, 340
    bg = DotTexture(WIDTH + 120, HEIGHT, 0.15, 0.9, rng)
    fg = DotTexture(WIDTH + 120, HEIGHT, 0.15, 0.9, rng)
    xs = np.arange(WIDTH, dtype=np.float64)
    ys = np.arange(HEIGHT, dtype=np.float64)
    rows = ((ys >= by0) & (ys < by1))[:, None]
    box_l = rows & ((xs >= bx0) & (xs < bx1))[None, :]
    left = np.where(box_l, fg.render(xs, ys), bg.render(xs, ys))
    box_r = rows & ((xs + box_d >= bx0) & (xs + box_d < bx1))[None, :]
    right = np.where(box_r, fg.render(xs + box_d, ys), bg.render((xs + a) / (1.0 - b), ys))
    truth = np.where(box_l, box_d, a + b * xs[None, :])
    scored = np.zeros((HEIGHT, WIDTH), bool)
    scored[8:-8, 70:-8] = True
    occl_x0 = bx0 - int(box_d - (a + b * bx0)) - 8
    scored[by0 - 8 : by1 + 8, occl_x0 : bx0 + 8] = False  # the occlusion left of the box and its edges
    scored[by0 - 8 : by1 + 8, bx1 - 8 : bx1 + 8] = False
    scored[by0 - 8 : by0 + 8, bx0:bx1] = False
    scored[by1 - 8 : by1 + 8, bx0:bx1] = False
    return quantize(left, 70.0, 20.0, 2.0, rng), quantize(right, 70.0, 20.0, 2.0, rng), truth, scored


def _accuracy(disparity_px: np.ndarray, valid: np.ndarray, truth: np.ndarray, scored: np.ndarray) -> str:
    v = valid & scored
    err = np.abs(disparity_px - truth)[v]
    return (
        f"fill {v.sum() / scored.sum():6.1%}  within 0.25 px {np.mean(err < 0.25):6.1%}  "
        f"spikes (> 1 px) {np.mean(err > 1.0):5.2%}  RMS (<= 1 px) {np.sqrt(np.mean(err[err <= 1.0] ** 2)):.3f} px"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()

    left, right, truth, scored = scene_pair()
    sgbm = cv2.StereoSGBM_create(minDisparity=0, numDisparities=128, blockSize=7, P1=8 * 49, P2=32 * 49)
    threads = numba.get_num_threads()
    load = os.getloadavg()[0]
    res = match(left, right, PRESETS["default"], 126)  # compile / load the numba cache
    sg = sgbm.compute(left, right)

    t_ours = np.zeros(args.repeats)
    t_sgbm = np.zeros(args.repeats)
    t_ours_1 = np.zeros(args.repeats)
    cpu_ours_1 = np.zeros(args.repeats)
    cpu_sgbm_1 = np.zeros(args.repeats)
    cv_threads = cv2.getNumThreads()
    for i in range(args.repeats):
        t0 = time.perf_counter()
        res = match(left, right, PRESETS["default"], 126)
        t1 = time.perf_counter()
        sg = sgbm.compute(left, right)
        t2 = time.perf_counter()
        numba.set_num_threads(1)
        c0 = time.process_time()
        match(left, right, PRESETS["default"], 126)
        c1 = time.process_time()
        numba.set_num_threads(threads)
        t3 = time.perf_counter()
        cv2.setNumThreads(1)
        c2 = time.process_time()
        sgbm.compute(left, right)
        c3 = time.process_time()
        cv2.setNumThreads(cv_threads)
        t_ours[i], t_sgbm[i], t_ours_1[i] = t1 - t0, t2 - t1, t3 - t2
        cpu_ours_1[i], cpu_sgbm_1[i] = c1 - c0, c3 - c2

    def row(label: str, t: np.ndarray) -> str:
        return f"  {label:<40}: median {np.median(t) * 1e3:7.1f} ms, min {t.min() * 1e3:7.1f} ms"

    print(f"848x480 pair, {args.repeats} alternating runs; numba threads {threads}, cv2 threads {cv_threads}")
    print(f"  1-min load average before the runs: {load:.2f} on {os.cpu_count()} CPUs")
    print(row(f"matcher (126 disp., {threads} threads), wall", t_ours))
    print(row("matcher (126 disp., 1 thread), wall", t_ours_1))
    print(row("StereoSGBM (128 disp., block 7), wall", t_sgbm))
    print(row("matcher, 1 thread, CPU time", cpu_ours_1))
    print(row("StereoSGBM, 1 thread, CPU time", cpu_sgbm_1))
    print(
        f"  ratio matcher / SGBM (target <= 1.5x): wall median {np.median(t_ours) / np.median(t_sgbm):.2f}x, "
        f"wall min {t_ours.min() / t_sgbm.min():.2f}x, 1-thread CPU median "
        f"{np.median(cpu_ours_1) / np.median(cpu_sgbm_1):.2f}x"
    )
    sg_disp = sg.astype(np.float32) / 16.0
    print(f"  matcher accuracy: {_accuracy(res.disparity_px, res.valid, truth, scored)}")
    print(f"  SGBM accuracy   : {_accuracy(sg_disp, sg >= 0, truth, scored)}")


if __name__ == "__main__":
    main()
