"""``render_dataset``: plan a job, check its dataset folder, run its shards in-process, in a pool or on Ray."""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import glaresim
from glaresim.dataset.format import (
    DATASET_FILE,
    FORMAT_NAME,
    FORMAT_VERSION,
    MANIFEST_FILE,
    SHARDS_DIR,
    atomic_write_bytes,
    canonical_json,
    jsonable,
    read_manifest,
)
from glaresim.errors import ConfigError, DatasetError
from glaresim.jobs.cluster import run_ray
from glaresim.jobs.planning import DEFAULT_SHARD_SIZE, Shard, plan_shards
from glaresim.jobs.pool import default_workers, run_pool
from glaresim.jobs.producer import DEFAULT_PRODUCER, check_trajectories, resolve_producer
from glaresim.jobs.runner import ShardResult, job_config_hash, run_shard
from glaresim.progress import Progress

__all__ = ["JobResult", "render_dataset"]

log = logging.getLogger("glaresim.jobs")
"""One logger for the whole job runner (its progress lines included), whichever module logs."""


# ---------------------------------------------------------------------------------------------- progress


def _frames_line(progress: Progress, _label: str) -> str:
    rate = progress.rate()
    left = progress.total - progress.done
    eta = f"{left / rate:.0f} s" if rate > 0 else "?"
    return f"{progress.done}/{progress.total} frames, {rate:.2f} frames/s, ETA {eta}"


def _progress(total: int, done: int, mode: str) -> Progress:
    """A tqdm bar on a terminal, else a log line (frames, frames/s, ETA) at most every 10 s and at the end."""
    return Progress(total, done=done, mode=mode, log=lambda line: log.info("%s", line), describe=_frames_line,
                    interval_s=10.0, unit="frame")


# ------------------------------------------------------------------------------------------------- job


@dataclass(frozen=True)
class JobResult:
    """Outcome of ``render_dataset``."""

    out_dir: Path
    """The dataset folder."""
    frames_total: int
    """Frames the job covers."""
    rendered: int
    """Frames rendered by this run."""
    skipped: int
    """Frames already complete from an earlier run."""
    seconds: float
    """Wall time of this run."""
    backend: str
    """'inprocess', 'pool[N]' or 'ray'."""


def _dataset_info(specs: Sequence[str], frames: int, seed: int | Sequence[int], shard_size: int, config: Any,
                  producer: str, shards: Iterable[Shard], stride: int = 1, burst: int = 1) -> dict[str, Any]:
    seeds = [int(seed)] if isinstance(seed, int | np.integer) else [int(x) for x in seed]

    def plan(s: Shard) -> dict[str, Any]:
        entry = {"shard_id": s.shard_id, "spec": s.spec, "spec_slug": s.spec_slug, "seed": s.seed,
                 "start": s.start, "stop": s.stop, "step": s.step}
        # burst only when used: jobs without it keep the plan format readers and older tools know
        return {**entry, "burst": s.burst} if s.burst > 1 else entry

    info = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "glaresim_version": glaresim.__version__,
        "producer": producer,
        "config": jsonable(config),
        "config_hash": job_config_hash(config, producer),
        "specs": list(specs),
        "frames_per_spec": int(frames),
        "seed": seeds[0],
        "seeds": seeds,
        "stride": int(stride),
        "shard_size": int(shard_size),
        "shards": [plan(s) for s in shards],
    }
    return {**info, "burst": int(burst)} if burst > 1 else info


def _write_or_check_dataset_json(out: Path, info: dict[str, Any]) -> None:
    path = out / DATASET_FILE
    data = (canonical_json(info) + "\n").encode()
    if path.exists():
        try:
            old = path.read_bytes()
        except OSError as err:
            msg = f"cannot read {DATASET_FILE} ({err})"
            raise DatasetError(msg, path=path) from err
        if old != data:
            msg = ("this folder holds a dataset made with another job (specs, frames, seed, shard size, config "
                   "or producer differ); render into a new --out folder")
            raise DatasetError(msg, path=path)
        return
    atomic_write_bytes(path, data)


def _count_done(out: Path, shards: Sequence[Shard], config_hash: str) -> int:
    done = 0
    for s in shards:
        try:
            recs = read_manifest(out / SHARDS_DIR / s.shard_id / MANIFEST_FILE)
        except DatasetError:
            continue
        planned = set(s.frame_indices)
        done += len({r.frame_index for r in recs if r.config_hash == config_hash and r.frame_index in planned})
    return done


def render_dataset(
    specs: Sequence[str],
    out_dir: str | Path,
    frames: int,
    config: Any,
    *,
    seed: int | Sequence[int] = 0,
    shard_size: int = DEFAULT_SHARD_SIZE,
    stride: int = 1,
    burst: int = 1,
    workers: int | None = None,
    ray_address: str | None = None,
    producer: str = DEFAULT_PRODUCER,
    progress: str = "auto",
) -> JobResult:
    """Render ``frames`` frames of each spec into the dataset folder ``out_dir`` (resumable).

    Args:
        specs: scene spec names or paths (glaresim.scene.load_spec).
        out_dir: dataset folder; created if missing; a rerun of the same job resumes it.
        frames: frames per (spec, seed): trajectory poses 0, stride, ..., (frames - 1) * stride.
        config: the producer's config (an EmulatorConfig for the default producer); must pickle.
        seed: scene build seed, or several (each (spec, seed) is one scene); frame seeds are
            SeedSequence([seed, frame_index]).
        shard_size: frames per shard.
        stride: trajectory pose stride between consecutive frames.
        burst: consecutive 30 fps poses rendered at each sampled pose (1..stride); 2 gives every second frame
            its previous frame (DRM-Net's |delta depth| input), at twice the frames.
        workers: 0 = in this process; N >= 1 = a spawn process pool of N workers; None = all cores.
        ray_address: run shards as Ray tasks instead: 'auto' (running cluster), 'local' (start one here) or
            a cluster address; if Ray is already initialised in this process, that connection is used.
        producer: 'module:function' of the FrameProducer (default: scene build + emulator).
        progress: 'auto' (bar on a terminal, log lines otherwise), 'bar', 'log' or 'off'.
    """
    out = Path(out_dir)
    shards = plan_shards(specs, frames, seed, shard_size, stride, burst)
    resolve_producer(producer)  # fail early on a bad reference, before any worker starts
    if producer == DEFAULT_PRODUCER:
        check_trajectories(specs, frames, seed, stride, burst)
    out.mkdir(parents=True, exist_ok=True)
    (out / SHARDS_DIR).mkdir(exist_ok=True)
    _write_or_check_dataset_json(out, _dataset_info(specs, frames, seed, shard_size, config, producer, shards,
                                                    stride, burst))
    total = sum(len(s.frame_indices) for s in shards)
    done0 = _count_done(out, shards, job_config_hash(config, producer))
    bar = _progress(total, done0, progress)
    t0 = time.monotonic()
    results: list[ShardResult] = []
    try:
        if ray_address is not None:
            backend = "ray"
            results = run_ray(out, shards, config, producer, ray_address, workers, bar)
        elif workers == 0:
            backend = "inprocess"
            for s in shards:
                results.append(run_shard(out, s, config, producer, on_frame=lambda _fid: bar.update()))
        else:
            n = default_workers() if workers is None else int(workers)
            if n < 0:
                msg = f"workers must be >= 0, got {n}"
                raise ConfigError(msg, key="workers")
            n = min(n, len(shards))
            backend = f"pool[{n}]"
            results = run_pool(out, shards, config, producer, n, bar)
    finally:
        bar.close()
    return JobResult(out, total, sum(r.rendered for r in results), sum(r.skipped for r in results),
                     time.monotonic() - t0, backend)
