"""Rendering-job throughput and memory: frames/s (and per hour) with 1 and 2 pool workers, and RSS over a long job.

Prints, per image size, frames per second and per hour of a job with 1 worker and with 2 workers (spawn
pool) and the speed-up ratio (target >= 1.8 on 2 free cores), both over the whole job wall time (worker
start-up and scene build included; a 1-frame warm-up job per size runs first so kernel compilation is cached) and in
steady state (from the EXR files' modification times: frames after each worker's first one, over the
time from the first to the last frame written). Then a long job (default 200 frames, 1 worker) with the
summed RSS of the job's process tree sampled every 0.5 s, printed at each tenth of the frames done, to
show that memory stays flat.

    .venv/bin/python benchmarks/bench_jobs.py                       # full run (minutes)
    .venv/bin/python benchmarks/bench_jobs.py --frames 6 --sizes 424x240 --memory-frames 60 --spp 1
    .venv/bin/python benchmarks/bench_jobs.py --revision4 --memory-frames 0   # the default and revision 4, job by job

Linux only (reads /proc for the memory figures).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

from glaresim.jobs import EMULATOR_REVISION, emulator_config, render_dataset


def _tree_rss_bytes(root_pid: int) -> int:
    """Summed resident set size of a process and all its descendants (Linux /proc)."""
    total, stack, seen = 0, [root_pid], set()
    page = os.sysconf("SC_PAGE_SIZE")
    while stack:
        pid = stack.pop()
        if pid in seen:
            continue
        seen.add(pid)
        try:
            with open(f"/proc/{pid}/statm") as fh:
                total += int(fh.read().split()[1]) * page
            for task in os.listdir(f"/proc/{pid}/task"):
                with open(f"/proc/{pid}/task/{task}/children") as fh:
                    stack.extend(int(c) for c in fh.read().split())
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            continue
    return total


def _frame_mtimes(root: Path) -> list[float]:
    return sorted(p.stat().st_mtime for p in root.glob("shards/*/*.exr"))


def _config(width: int, height: int, spp: int | None, revision: int | None):
    """The job's emulator: the default, or an older revision (``glaresim.render.emulator.revision_config``:
    4 for ``--revision4``)."""
    from glaresim.render.emulator import revision_config

    config = emulator_config(width, height, spp)
    return config if revision is None else revision_config(revision, config)


def _run(spec: str, frames: int, width: int, height: int, spp: int | None, workers: int, shard_size: int,
         out: Path, revision: int | None) -> tuple[float, float]:
    """(whole-job frames/s, steady-state frames/s) of one fresh job."""
    config = _config(width, height, spp, revision)
    t0 = time.perf_counter()
    res = render_dataset([spec], out, frames, config, workers=workers, shard_size=shard_size, progress="off")
    wall = time.perf_counter() - t0
    mtimes = _frame_mtimes(out)
    steady_frames = len(mtimes) - workers
    span = mtimes[-1] - mtimes[workers - 1] if steady_frames > 0 else 0.0
    return res.rendered / wall, (steady_frames / span if span > 0 else float("nan"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default="corridor_L1", help="scene spec to render (default corridor_L1)")
    ap.add_argument("--frames", type=int, default=12, help="frames per throughput job (default 12)")
    ap.add_argument("--sizes", default="424x240,848x480", help="comma-separated WxH (default 424x240,848x480)")
    ap.add_argument("--spp", type=int, default=None, help="samples per pixel (default: the emulator's)")
    ap.add_argument("--memory-frames", type=int, default=200, help="frames of the memory job (0 = skip)")
    ap.add_argument("--memory-size", default="212x120", help="WxH of the memory job (default 212x120)")
    ap.add_argument("--revision4", action="store_true",
                    help="also time revision 4's emulator (revision_config(4)), each job right after the default's")
    args = ap.parse_args(argv)
    revisions: list[int | None] = [None, 4] if args.revision4 else [None]

    def name(revision: int | None) -> str:
        return f"default (revision {EMULATOR_REVISION})" if revision is None else f"revision {revision}"

    print(f"cores available: {len(os.sched_getaffinity(0))}, load average: {os.getloadavg()}, "
          f"emulator: {', '.join(name(r) for r in revisions)}")
    with tempfile.TemporaryDirectory(prefix="bench_jobs_") as tmp:
        tmp_path = Path(tmp)
        for size in args.sizes.split(","):
            w, h = (int(x) for x in size.lower().split("x"))
            for revision in revisions:
                # warm-up: fills drjit's kernel cache and numba's cache on disk, so no timed job compiles
                _run(args.spec, 1, w, h, args.spp, 1, 1, tmp_path / f"warm_{w}x{h}_{revision}", revision)
            rates: dict[tuple[int | None, int], tuple[float, float]] = {}
            for workers in (1, 2):
                for revision in revisions:
                    # shards of frames/4 so both workers stay busy to the end
                    shard = max(1, args.frames // 4)
                    r = rates[revision, workers] = _run(args.spec, args.frames, w, h, args.spp, workers, shard,
                                                        tmp_path / f"tp_{w}x{h}_{workers}_{revision}", revision)
                    print(f"{w}x{h} {args.spec} {name(revision)} workers={workers}: {r[0]:.3f} frames/s whole job "
                          f"({3600 * r[0]:.0f} frames/h), {r[1]:.3f} frames/s steady state "
                          f"({3600 * r[1]:.0f} frames/h; {args.frames} frames)", flush=True)
            for revision in revisions:
                one, two = rates[revision, 1], rates[revision, 2]
                print(f"{w}x{h} {name(revision)} speed-up 2 vs 1 workers: whole job {two[0] / one[0]:.2f}x, "
                      f"steady state {two[1] / one[1]:.2f}x (target >= 1.8x on 2 free cores)", flush=True)
            if len(revisions) == 2:
                for workers in (1, 2):
                    new, old = rates[None, workers], rates[4, workers]
                    print(f"{w}x{h} workers={workers}: revision {EMULATOR_REVISION} / revision 4 throughput "
                          f"(same run): whole job {new[0] / old[0]:.2f}x, steady state {new[1] / old[1]:.2f}x",
                          flush=True)

        if args.memory_frames > 0:
            w, h = (int(x) for x in args.memory_size.lower().split("x"))
            out = tmp_path / "memory"
            samples: list[tuple[int, int]] = []
            stop = threading.Event()

            def sample() -> None:
                while not stop.is_set():
                    samples.append((len(list(out.glob("shards/*/*.exr"))), _tree_rss_bytes(os.getpid())))
                    stop.wait(0.5)

            thread = threading.Thread(target=sample, daemon=True)
            thread.start()
            t0 = time.perf_counter()
            render_dataset([args.spec], out, args.memory_frames, _config(w, h, args.spp, revisions[0]), workers=1,
                           progress="off")
            wall = time.perf_counter() - t0
            stop.set()
            thread.join()
            print(f"memory job: {args.memory_frames} frames at {w}x{h}, 1 worker, {wall:.1f} s "
                  f"({args.memory_frames / wall:.2f} frames/s)")
            marks = [round(args.memory_frames * k / 10) for k in range(1, 11)]
            for mark in marks:
                rss = max((r for n, r in samples if n <= mark), default=0)
                print(f"  peak RSS (job process tree) up to {mark:4d} frames: {rss / 2**20:8.1f} MiB")
            first_half = max((r for n, r in samples if n <= args.memory_frames // 2), default=0)
            overall = max((r for _, r in samples), default=0)
            print(f"  peak RSS second half / first half: {overall / max(first_half, 1):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
