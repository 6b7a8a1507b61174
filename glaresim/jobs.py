"""Rendering jobs: split (scene spec, seed, frame range) work into shards and run them anywhere.

A job renders ``frames`` frames of every scene spec into a dataset folder (glaresim.dataset.format). The
work is cut into shards of at most ``shard_size`` consecutive frames of one spec; ``run_shard`` renders
one shard and is the only function that touches files, whether it runs in-process (``workers=0``), in a
local process pool (spawn start method: Mitsuba/drjit and fork do not mix) or as a Ray task.

Frame content depends only on (spec, seed, frame index, config): the scene is built with the job seed and
each frame's randomness comes from numpy SeedSequence([seed, frame_index]) (the emulator derives its
sampler and noise seeds from it; other producers can use ``frame_seed``), never from anything that
depends on the worker count or the order shards run in.

Nothing is lost: each EXR file and each manifest rewrite is atomic (temporary name, fsync, os.replace).
A frame counts as done when its manifest record exists and the file's sha256 matches; a rerun skips those
frames and re-renders the rest (partial or corrupt ones included).
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import logging
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

import glaresim
from glaresim.dataset.format import (
    DATASET_FILE,
    FORMAT_NAME,
    FORMAT_VERSION,
    MANIFEST_FILE,
    SHARDS_DIR,
    FrameRecord,
    atomic_write_bytes,
    atomic_write_with,
    canonical_json,
    file_sha256,
    frame_id_for,
    is_tmp_name,
    jsonable,
    planned_frame_indices,
    read_manifest,
    slugify,
    write_frame_exr,
    write_manifest,
)
from glaresim.errors import ConfigError, DatasetError, SceneError
from glaresim.frame import Frame
from glaresim.progress import Progress

__all__ = [
    "DEFAULT_PRODUCER",
    "DEFAULT_SHARD_SIZE",
    "EMULATOR_REVISION",
    "FrameProducer",
    "JobResult",
    "Shard",
    "ShardResult",
    "check_trajectories",
    "default_workers",
    "emulator_config",
    "frame_seed",
    "plan_shards",
    "render_dataset",
    "render_frame",
    "resolve_producer",
    "run_shard",
    "spec_hash",
]

log = logging.getLogger(__name__)

DEFAULT_SHARD_SIZE = 16
"""Frames per shard: small enough to balance over workers, large enough to amortise a scene build."""
DEFAULT_PRODUCER = "glaresim.jobs:render_frame"
"""The frame producer a job uses unless told otherwise (scene build + emulator)."""
EMULATOR_REVISION = 2
"""Revision of what the emulator makes of a given (scene, pose, config); bumped by any change that alters
frames (renderer physics, matcher calibration). It is part of every job's config hash, so a resumed job
or a cache never mixes frames of two revisions. 1: up to the score-difference unit 1/16; 2: 1/8
(glaresim.stereo.matcher.ASIC_SCORE_UNIT)."""


class FrameProducer(Protocol):
    """Makes one frame: ``(spec, seed, frame_index, config) -> Frame``.

    Must be deterministic in its arguments (same arguments, same arrays) and importable by name
    (``module:function``) so process-pool and Ray workers can load it.
    """

    def __call__(self, spec: str, seed: int, frame_index: int, config: Any) -> Frame: ...


def frame_seed(seed: int, frame_index: int) -> int:
    """Per-frame emulator seed: the first 32-bit word of numpy SeedSequence([seed, frame_index])."""
    return int(np.random.SeedSequence([int(seed), int(frame_index)]).generate_state(1, np.uint32)[0])


# ------------------------------------------------------------------------------------ default producer

_EMULATOR_CACHE: dict[tuple[str, int, str], Any] = {}


def _scene_api() -> Any:
    try:
        return importlib.import_module("glaresim.scene")
    except ImportError as err:
        msg = f"the default frame producer needs glaresim.scene, which cannot be imported ({err})"
        raise SceneError(msg) from err


def spec_hash(spec: str) -> str:
    """sha256 of a scene spec's canonical content (glaresim.scene.load_spec), so renamed copies of one
    spec hash alike and edited specs do not."""
    loaded = _scene_api().load_spec(spec)
    return hashlib.sha256(canonical_json(loaded).encode()).hexdigest()


_THREADS_LIMITED: list[int] = []


def _limit_threads() -> None:
    """In a pool worker (GLARESIM_THREADS set by the pool), cap drjit's and OpenCV's thread pools so N
    workers do not oversubscribe the cores (numba reads NUMBA_NUM_THREADS, set before it is imported)."""
    threads = os.environ.get("GLARESIM_THREADS")
    if not threads or _THREADS_LIMITED:
        return
    import cv2

    from glaresim.render.backend import setup_mitsuba

    setup_mitsuba("mono")  # picks the libLLVM before drjit is imported
    import drjit

    drjit.set_thread_count(int(threads))
    cv2.setNumThreads(int(threads))
    _THREADS_LIMITED.append(int(threads))


def _emulator_for(spec: str, seed: int, config: Any) -> tuple[Any, Any, str]:
    """(Scene, Emulator, spec hash) for a spec, built once per worker process and reused by its frames."""
    key = (spec, int(seed), canonical_json(config))
    if key not in _EMULATOR_CACHE:
        _limit_threads()
        from glaresim.render.emulator import Emulator

        scene_api = _scene_api()
        spec_obj = scene_api.load_spec(spec)
        scene = scene_api.build(spec_obj, int(seed))
        _EMULATOR_CACHE.clear()  # one scene at a time: a worker's shards of one spec mostly run back to back
        _EMULATOR_CACHE[key] = (scene, Emulator(scene, config, scene_seed=int(seed)),
                                hashlib.sha256(canonical_json(spec_obj).encode()).hexdigest())
    return _EMULATOR_CACHE[key]


def render_frame(spec: str, seed: int, frame_index: int, config: Any) -> Frame:
    """The default producer: build the scene with ``seed`` (cached per worker) and emulate the D435 at
    trajectory pose ``frame_index``; the emulator seeds its samplers and noise from
    SeedSequence([seed, frame_index]); timestamp from the scene's ``timestamps_s``."""
    scene, emulator, spec_h = _emulator_for(spec, seed, config)
    trajectory = list(scene.trajectory)
    if not 0 <= frame_index < len(trajectory):
        msg = (f"scene trajectory has {len(trajectory)} poses; frame index {frame_index} is out of range "
               "(render fewer --frames or set camera.frames in the spec)")
        raise SceneError(msg, key=spec, frame=frame_index)
    frame = emulator.frame(trajectory[frame_index], seed=int(seed), frame_index=int(frame_index),
                           timestamp_s=float(scene.timestamps_s[frame_index]))
    meta = {**dict(frame.meta), "scene": scene.name, "glare_level": scene.glare_level, "spec_hash": spec_h}
    return dataclasses.replace(frame, meta=meta)


def check_trajectories(specs: Sequence[str], frames: int, seed: int | Sequence[int], stride: int = 1,
                       burst: int = 1) -> None:
    """Raise SceneError before any rendering when a spec's trajectory (built with each seed) has fewer than
    the ``(frames - 1) * stride + burst`` poses the default producer renders."""
    scene_api = _scene_api()
    seeds = [int(seed)] if isinstance(seed, int | np.integer) else [int(x) for x in seed]
    need = (frames - 1) * stride + burst
    for spec in specs:
        for sd in seeds:
            n = len(scene_api.build(scene_api.load_spec(spec), sd).trajectory)
            if n < need:
                flags = f"--frames {frames} --stride {stride}" + (f" --burst {burst}" if burst > 1 else "")
                msg = (f"scene trajectory (seed {sd}) has {n} poses, fewer than the {need} that {flags} needs "
                       "(render fewer frames, a smaller stride, or set camera.frames)")
                raise SceneError(msg, key=spec)


def emulator_config(width: int, height: int, spp: int | None = None) -> Any:
    """An ``EmulatorConfig`` for a ``width`` x ``height`` D435 (same fields of view; other fields at their
    defaults; ``spp`` None = the emulator's resolution-dependent default)."""
    from glaresim.render.emulator import EmulatorConfig, with_resolution

    config = with_resolution(EmulatorConfig(), int(width), int(height))
    return config if spp is None else dataclasses.replace(config, spp=int(spp))


def resolve_producer(ref: str | FrameProducer) -> FrameProducer:
    """A producer from ``'module:function'`` (or the callable itself)."""
    if callable(ref):
        return ref
    module_name, _, attr = str(ref).partition(":")
    if not module_name or not attr:
        msg = f"producer must be given as 'module:function', got {ref!r}"
        raise ConfigError(msg, key="producer")
    try:
        fn = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as err:
        msg = f"cannot load frame producer {ref!r} ({err})"
        raise ConfigError(msg, key="producer") from err
    if not callable(fn):
        msg = f"frame producer {ref!r} is not callable"
        raise ConfigError(msg, key="producer")
    return fn


def _producer_ref(producer: str | FrameProducer) -> str:
    if isinstance(producer, str):
        return producer
    return f"{producer.__module__}:{producer.__qualname__}"


# ------------------------------------------------------------------------------------------------ plan


@dataclass(frozen=True)
class Shard:
    """A unit of work: frames ``start <= i < stop`` of one spec, rendered with one seed."""

    shard_id: str
    """Folder name under ``shards/``: ``<spec slug>_s<seed>_<start, 6 digits>``."""
    spec: str
    """Scene spec as given (shipped name or path)."""
    spec_slug: str
    """File-name-safe short form of the spec, used in ids."""
    seed: int
    """Job seed (scene build seed)."""
    start: int
    """First frame (trajectory pose) index (inclusive)."""
    stop: int
    """Last frame index (exclusive)."""
    step: int = 1
    """Pose stride: the shard renders start, start + step, ... < stop."""
    burst: int = 1
    """Consecutive 30 fps poses rendered at each of those (2: every second frame has its previous one)."""

    @property
    def frame_indices(self) -> tuple[int, ...]:
        """The frame (trajectory pose) indices of this shard, ascending."""
        return planned_frame_indices(self.start, self.stop, self.step, self.burst)


def plan_shards(specs: Sequence[str], frames: int, seed: int | Sequence[int] = 0,
                shard_size: int = DEFAULT_SHARD_SIZE, stride: int = 1, burst: int = 1) -> list[Shard]:
    """Cut ``frames`` sampled poses of each (spec, seed) into shards of at most ``shard_size`` of them.

    Sample k of a spec is trajectory pose ``k * stride`` (a stride > 1 spreads few frames along the whole
    trajectory: consecutive 30 fps poses are ~2 cm apart); each sample renders ``burst`` consecutive poses
    (k * stride, k * stride + 1, ...), so a spec gets ``frames * burst`` frames. ``seed`` is one scene seed
    or several.
    """
    seeds = [int(seed)] if isinstance(seed, int | np.integer) else [int(x) for x in seed]
    if not seeds or len(set(seeds)) != len(seeds):
        msg = f"seeds must be distinct and at least one, got {seeds}"
        raise ConfigError(msg, key="seeds")
    if stride < 1:
        msg = f"stride must be >= 1, got {stride}"
        raise ConfigError(msg, key="stride")
    if not 1 <= burst <= stride:
        msg = f"burst must be in 1..stride ({stride}) so that bursts do not overlap, got {burst}"
        raise ConfigError(msg, key="burst")
    if frames < 1:
        msg = f"frames must be >= 1, got {frames}"
        raise ConfigError(msg, key="frames")
    if shard_size < 1:
        msg = f"shard_size must be >= 1, got {shard_size}"
        raise ConfigError(msg, key="shard_size")
    if not specs:
        msg = "at least one scene spec is needed"
        raise ConfigError(msg, key="specs")
    slugs: dict[str, str] = {}
    for spec in specs:
        slug = slugify(spec)
        if slug in slugs and slugs[slug] != spec:
            msg = f"specs {slugs[slug]!r} and {spec!r} share the id {slug!r}; rename one"
            raise ConfigError(msg, key="specs")
        slugs[slug] = spec
    shards = []
    for slug, spec in slugs.items():
        for sd in seeds:
            for k in range(0, frames, shard_size):
                start, stop = k * stride, min(k + shard_size, frames) * stride
                shards.append(Shard(f"{slug}_s{sd}_{start:06d}", spec, slug, sd, start, stop, stride, burst))
    return shards


# ----------------------------------------------------------------------------------------- shard runner


@dataclass(frozen=True)
class ShardResult:
    """What ``run_shard`` did."""

    shard_id: str
    """The shard."""
    rendered: int
    """Frames rendered now."""
    skipped: int
    """Frames found complete (record + matching checksum) and left alone."""


def _record_ok(shard_dir: Path, record: FrameRecord, config_hash: str) -> bool:
    path = shard_dir / record.file
    if record.config_hash != config_hash or not path.is_file() or path.stat().st_size != record.bytes:
        return False
    return file_sha256(path)[0] == record.sha256


def run_shard(out_dir: str | Path, shard: Shard, config: Any, producer: str | FrameProducer = DEFAULT_PRODUCER,
              on_frame: Callable[[str], None] | None = None) -> ShardResult:
    """Render the missing frames of ``shard`` into ``out_dir/shards/<shard_id>/`` (the same function runs
    in-process, in pool workers and as a Ray task).

    Complete frames (manifest record whose file has the recorded size and sha256, same config) are kept;
    the others are rendered, written atomically, and the manifest is rewritten atomically after each one.
    Stale temporary files of a killed run are deleted first. ``on_frame(frame_id)`` is called per frame.
    """
    producer_fn = resolve_producer(producer)
    config_hash = _config_hash(config, _producer_ref(producer))
    shard_dir = Path(out_dir) / SHARDS_DIR / shard.shard_id
    shard_dir.mkdir(parents=True, exist_ok=True)
    for p in shard_dir.iterdir():
        if is_tmp_name(p.name):
            p.unlink(missing_ok=True)
    manifest = shard_dir / MANIFEST_FILE
    try:
        old = read_manifest(manifest)
    except DatasetError as err:  # a manifest is replaced atomically, so this is outside damage: redo all
        log.warning("%s; re-rendering shard %s", err, shard.shard_id)
        old = []
    planned = set(shard.frame_indices)
    records: dict[int, FrameRecord] = {}
    for rec in old:
        if rec.frame_index in planned and rec.frame_index not in records and _record_ok(
                shard_dir, rec, config_hash):
            records[rec.frame_index] = rec
    skipped = len(records)
    if len(old) != skipped:
        write_manifest(manifest, records.values())
    rendered = 0
    for i in shard.frame_indices:
        if i in records:
            continue
        frame = producer_fn(shard.spec, shard.seed, i, config)
        if not isinstance(frame, Frame):
            msg = f"producer returned {type(frame).__name__}, not a glaresim Frame"
            raise DatasetError(msg, path=shard_dir, frame=i)
        frame_id = frame_id_for(shard.spec_slug, shard.seed, i)
        meta = {**dict(frame.meta), "frame_id": frame_id, "frame_index": i, "seed": shard.seed}
        frame = dataclasses.replace(frame, meta=meta)
        path = shard_dir / f"{frame_id}.exr"
        atomic_write_with(path, lambda tmp, fr=frame: write_frame_exr(tmp, fr))
        sha, size = file_sha256(path)
        records[i] = _make_record(shard, i, frame_id, path.name, sha, size, frame, config_hash)
        write_manifest(manifest, records.values())
        rendered += 1
        if on_frame is not None:
            on_frame(frame_id)
    return ShardResult(shard.shard_id, rendered, skipped)


def _make_record(shard: Shard, i: int, frame_id: str, file: str, sha: str, size: int, frame: Frame,
                 config_hash: str) -> FrameRecord:
    intr = frame.intrinsics
    meta = frame.meta
    spec_h = meta.get("spec_hash") or hashlib.sha256(shard.spec.encode()).hexdigest()
    emulator = str(meta.get("emulator") or meta.get("source") or "glaresim.emulate")
    return FrameRecord(
        frame_id=frame_id, shard_id=shard.shard_id, frame_index=i, file=file, sha256=sha, bytes=size,
        spec=shard.spec, spec_hash=str(spec_h), scene=str(meta.get("scene", shard.spec_slug)),
        glare_level=meta.get("glare_level"), seed=shard.seed,
        timestamp_s=float(frame.timestamp_s), width=intr.width, height=intr.height,
        intrinsics={"fx_px": intr.fx_px, "fy_px": intr.fy_px, "cx_px": intr.cx_px, "cy_px": intr.cy_px,
                    "width": intr.width, "height": intr.height},
        T_world_from_camera=frame.T_world_from_camera.tolist(), config_hash=config_hash,
        emulator=f"{emulator} {meta.get('emulator_version', glaresim.__version__)} r{EMULATOR_REVISION}",
        glaresim_version=glaresim.__version__,
    )


def _config_hash(config: Any, producer_ref: str) -> str:
    payload = {"config": config, "producer": producer_ref, "emulator_revision": EMULATOR_REVISION}
    return hashlib.sha256(canonical_json(payload).encode()).hexdigest()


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


def _ray_task(out_dir: str, shard: Shard, config: Any, producer: str) -> ShardResult:
    return run_shard(out_dir, shard, config, producer)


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
        "config_hash": _config_hash(config, producer),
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
    done0 = _count_done(out, shards, _config_hash(config, producer))
    bar = _progress(total, done0, progress)
    t0 = time.monotonic()
    results: list[ShardResult] = []
    try:
        if ray_address is not None:
            backend = "ray"
            results = _run_ray(out, shards, config, producer, ray_address, workers, bar)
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
            results = _run_pool(out, shards, config, producer, n, bar)
    finally:
        bar.close()
    return JobResult(out, total, sum(r.rendered for r in results), sum(r.skipped for r in results),
                     time.monotonic() - t0, backend)


def _run_pool(out: Path, shards: Sequence[Shard], config: Any, producer: str, n: int, bar: Progress,
              ) -> list[ShardResult]:
    import multiprocessing as mp
    import queue as queue_mod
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
                while True:
                    try:
                        progress_q.get_nowait()
                    except queue_mod.Empty:
                        break
                    bar.update()
                for fut in finished:
                    results.append(fut.result())  # re-raises a worker's error here
        except BaseException:
            for fut in pending:
                fut.cancel()
            raise
    while True:
        try:
            progress_q.get_nowait()
        except queue_mod.Empty:
            break
        bar.update()
    return results


def _run_ray(out: Path, shards: Sequence[Shard], config: Any, producer: str, address: str,
             workers: int | None, bar: Progress) -> list[ShardResult]:
    try:
        import ray
    except ImportError as err:
        msg = "Ray is not installed: pip install 'glaresim[cluster]' (or 'ray>=2.9')"
        raise ConfigError(msg, key="ray") from err
    if not ray.is_initialized():
        if address == "local":
            ray.init(num_cpus=workers or None, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    task = ray.remote(num_cpus=1, max_retries=2)(_ray_task)
    refs = {task.remote(str(out.resolve()), s, config, producer): s for s in shards}
    results = []
    pending = list(refs)
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        res: ShardResult = ray.get(ready[0])
        results.append(res)
        bar.update(res.rendered)
    return results
