"""The shard runner: renders one shard's missing frames and rewrites its manifest (the only code that
writes frame files), wherever it runs."""

from __future__ import annotations

import dataclasses
import hashlib
import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import glaresim
from glaresim.dataset.format import (
    MANIFEST_FILE,
    SHARDS_DIR,
    FrameRecord,
    atomic_write_with,
    canonical_json,
    file_sha256,
    frame_id_for,
    is_tmp_name,
    read_manifest,
    write_frame_exr,
    write_manifest,
)
from glaresim.errors import DatasetError
from glaresim.frame import Frame
from glaresim.jobs.planning import Shard
from glaresim.jobs.producer import DEFAULT_PRODUCER, EMULATOR_REVISION, FrameProducer, producer_ref, resolve_producer

__all__ = ["ShardResult", "job_config_hash", "run_shard"]

log = logging.getLogger("glaresim.jobs")
"""One logger for the whole job runner (its progress lines included), whichever module logs."""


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
    config_hash = job_config_hash(config, producer_ref(producer))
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


def job_config_hash(config: Any, producer_ref: str) -> str:
    """sha256 of (config, producer, EMULATOR_REVISION): frames with another hash are re-rendered."""
    payload = {"config": config, "producer": producer_ref, "emulator_revision": EMULATOR_REVISION}
    return hashlib.sha256(canonical_json(payload).encode()).hexdigest()
