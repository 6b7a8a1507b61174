"""Running shards in a local process pool (spawn start method: Mitsuba/drjit and fork do not mix)."""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from glaresim.jobs.planning import Shard
from glaresim.jobs.runner import ShardResult, run_shard
from glaresim.progress import Progress

__all__ = ["default_workers", "run_pool"]


# ------------------------------------------------------------------------------------------- workers


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


_PROGRESS_QUEUE: Any = None


def _die_with_parent(parent_pid: int) -> None:
    """On Linux, ask the kernel to send this worker SIGTERM when the process that spawned it dies
    (prctl PR_SET_PDEATHSIG), so a job killed without its cleanup (SIGTERM, SIGKILL) leaves no worker rendering
    into its folder; exits at once if that process is already gone. Elsewhere nothing (the pool's own shutdown
    still stops the workers on an orderly exit)."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes
    import signal

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGTERM))  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)


def _init_pool_worker(queue: Any, threads: int, parent_pid: int | None = None) -> None:
    global _PROGRESS_QUEUE  # one queue per worker process, set by the pool initializer
    if parent_pid is not None:
        _die_with_parent(parent_pid)
    _PROGRESS_QUEUE = queue
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ.setdefault(var, str(threads))
    os.environ["GLARESIM_THREADS"] = str(threads)


def _pool_task(out_dir: str, shard: Shard, config: Any, producer: str) -> ShardResult:
    queue = _PROGRESS_QUEUE
    return run_shard(out_dir, shard, config, producer, on_frame=queue.put if queue is not None else None)


def run_pool(out: Path, shards: Sequence[Shard], config: Any, producer: str, n: int, bar: Progress,
             ) -> list[ShardResult]:
    """Run ``shards`` in ``n`` spawned worker processes; ``bar`` counts frames as the workers report them."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ctx = mp.get_context("spawn")
    progress_q = ctx.Queue()
    threads = max(1, default_workers() // n)
    results = []
    with ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_init_pool_worker,
                             initargs=(progress_q, threads, os.getpid())) as pool:
        pending = {pool.submit(_pool_task, str(out), s, config, producer) for s in shards}
        try:
            while pending:
                finished, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
                _drain(progress_q, bar)
                for fut in finished:
                    results.append(fut.result())  # re-raises a worker's error here
        except BaseException:
            for fut in pending:
                fut.cancel()
            raise
    _drain(progress_q, bar)
    return results


def _drain(progress_q: Any, bar: Progress) -> None:
    """Count every frame the workers have reported so far."""
    import queue as queue_mod

    while True:
        try:
            progress_q.get_nowait()
        except queue_mod.Empty:
            return
        bar.update()
