"""Running shards in a local process pool (spawn start method: Mitsuba/drjit and fork do not mix)."""

from __future__ import annotations

import os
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


def _init_pool_worker(queue: Any, threads: int) -> None:
    global _PROGRESS_QUEUE  # one queue per worker process, set by the pool initializer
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
                             initargs=(progress_q, threads)) as pool:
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
