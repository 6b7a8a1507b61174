"""``glaresim dataset verify``: check every file of a dataset against its manifests."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from glaresim.dataset.format import (
    DATASET_FILE,
    MANIFEST_FILE,
    SHARDS_DIR,
    planned_frame_indices,
    read_dataset_json,
    read_frame_exr,
    read_manifest,
)
from glaresim.dataset.reader import check_file
from glaresim.errors import DatasetError

__all__ = ["STATS_DIR", "VerifyReport", "verify_dataset"]

STATS_DIR = "stats"
"""Top-level folder ``glaresim dataset stats`` writes into; verify ignores it."""


@dataclass
class VerifyReport:
    """What ``verify_dataset`` found. Paths are relative to the dataset folder."""

    frames_ok: int = 0
    """Frames whose file matches its record."""
    frames_expected: int = 0
    """Frames the job plan in ``dataset.json`` covers."""
    missing: list[str] = field(default_factory=list)
    """Frames of the plan with no manifest record or no file (frame id or shard, with what is missing)."""
    corrupt: list[str] = field(default_factory=list)
    """Files that differ from their record, cannot be decoded, or manifests that cannot be parsed."""
    extra: list[str] = field(default_factory=list)
    """Files no manifest lists (temporary files of a killed run, strays), duplicate records."""

    @property
    def ok(self) -> bool:
        """True when nothing is missing, corrupt or extra."""
        return not (self.missing or self.corrupt or self.extra)

    def lines(self) -> list[str]:
        """Human-readable findings, one per line, then a summary."""
        out = [f"missing: {m}" for m in self.missing]
        out += [f"corrupt: {c}" for c in self.corrupt]
        out += [f"extra: {e}" for e in self.extra]
        out.append(f"{self.frames_ok}/{self.frames_expected} frames ok, {len(self.missing)} missing, "
                   f"{len(self.corrupt)} corrupt, {len(self.extra)} extra")
        return out


def verify_dataset(root: str | Path, *, decode: bool = False) -> VerifyReport:
    """Check a dataset folder: every planned frame present once with the recorded size and sha256, no
    unlisted files. With ``decode`` also decode each EXR file (slower; checksums already catch damage)."""
    root = Path(root)
    info = read_dataset_json(root)
    report = VerifyReport()
    planned = {s["shard_id"]: s for s in info["shards"]}
    shards_root = root / SHARDS_DIR
    for shard_id, shard in planned.items():
        expected = set(planned_frame_indices(int(shard["start"]), int(shard["stop"]), int(shard.get("step", 1)),
                                             int(shard.get("burst", 1))))
        report.frames_expected += len(expected)
        shard_dir = shards_root / shard_id
        rel = f"{SHARDS_DIR}/{shard_id}"
        if not shard_dir.is_dir():
            report.missing.append(f"{rel}/ (shard folder, {len(expected)} frames)")
            continue
        try:
            records = read_manifest(shard_dir / MANIFEST_FILE)
        except DatasetError as err:
            report.corrupt.append(f"{rel}/{MANIFEST_FILE} ({err.msg})")
            records = []
        listed = {MANIFEST_FILE} if (shard_dir / MANIFEST_FILE).exists() else set()
        seen: set[int] = set()
        for rec in records:
            if rec.frame_index not in expected:
                report.extra.append(f"{rel}/{MANIFEST_FILE}: record {rec.frame_id} is outside the shard's range")
                continue
            if rec.frame_index in seen:
                report.extra.append(f"{rel}/{MANIFEST_FILE}: duplicate record for {rec.frame_id}")
                continue
            seen.add(rec.frame_index)
            listed.add(rec.file)
            path = shard_dir / rec.file
            try:
                check_file(path, rec)
                if decode:
                    read_frame_exr(path, frame_id=rec.frame_id)
            except DatasetError as err:
                if not path.is_file():
                    report.missing.append(f"{rel}/{rec.file} (frame {rec.frame_id})")
                else:
                    report.corrupt.append(f"{rel}/{rec.file} ({err.msg})")
                continue
            report.frames_ok += 1
        for i in sorted(expected - seen):
            report.missing.append(f"{rel}: frame index {i} (no manifest record)")
        for p in sorted(shard_dir.iterdir()):
            if p.name not in listed:
                report.extra.append(f"{rel}/{p.name}")
    for p in sorted(root.iterdir()):
        if p.name not in (DATASET_FILE, SHARDS_DIR, STATS_DIR):
            report.extra.append(p.name)
    if shards_root.is_dir():
        for p in sorted(shards_root.iterdir()):
            if p.name not in planned:
                report.extra.append(f"{SHARDS_DIR}/{p.name}")
    return report
