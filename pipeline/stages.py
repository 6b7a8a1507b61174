"""Stage bookkeeping: content hashes of inputs, atomic JSON outputs, skip-if-done, progress and ETA.

Every unit of work (one render dataset, one fused sequence, one navigation trial, the runtime figures)
writes one JSON file atomically (temporary name + os.replace, glaresim.dataset.format) that records the
hash of everything it was computed from. A rerun loads a file whose hash matches and recomputes the rest,
so a killed run resumes where it stopped and a changed setting recomputes only what depends on it.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import glaresim.progress
from glaresim.dataset.format import atomic_write_bytes, canonical_json
from glaresim.errors import DatasetError
from glaresim.jsonutil import json_ready

__all__ = ["Progress", "cached_json", "content_hash", "read_json", "write_json"]

PIPELINE_VERSION = 3
"""Bumped when a stage's computation changes in a way the config hash cannot see."""


def content_hash(*parts: Any) -> str:
    """sha256 hex of the canonical JSON of ``parts`` (configs, seeds, input hashes), PIPELINE_VERSION and
    glaresim's EMULATOR_REVISION (every stage's result depends on the emulated frames)."""
    from glaresim.jobs import EMULATOR_REVISION

    return hashlib.sha256(canonical_json([PIPELINE_VERSION, EMULATOR_REVISION, *parts]).encode()).hexdigest()


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` as indented JSON, atomically (NaN/inf stored as null)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, (json.dumps(json_ready(data), indent=1, allow_nan=False) + "\n").encode())


def read_json(path: Path) -> Any:
    """Parse a JSON file; DatasetError naming the file when it is missing or malformed."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise DatasetError(f"cannot read pipeline output ({err})", path=path) from err


def cached_json(path: Path, key: str, compute: Callable[[], dict]) -> tuple[dict, bool]:
    """``compute()`` unless ``path`` holds a result with the same ``key``; returns (result, reused).

    The result is stored with ``{"hash": key, ...}``; a file that is corrupt or has another hash is
    recomputed and overwritten.
    """
    path = Path(path)
    if path.exists():
        try:
            old = read_json(path)
        except DatasetError:
            old = None
        if isinstance(old, dict) and old.get("hash") == key:
            return old, True
    result = dict(compute())
    result["hash"] = key
    write_json(path, result)
    return read_json(path), False


def _stage_line(progress: Progress, label: str) -> str:
    left = progress.total - progress.done
    eta = f", ETA {progress.eta_s():.0f} s" if progress.computed and left else ""
    how = "cached" if progress.reused else f"{progress.item_s:.1f} s"
    return f"[{progress.stage}] {progress.done}/{progress.total} {label} ({how}{eta})"


class Progress(glaresim.progress.Progress):
    """A stage's items, one line each through ``log`` (a callable of str; None = silent) with an ETA.

    The ETA is the mean time of the items computed so far in this run (reused items do not count) times
    the items left (``glaresim.progress.Progress``).
    """

    def __init__(self, stage: str, total: int, log: Callable[[str], None] | None) -> None:
        super().__init__(total, mode="log", log=log, describe=_stage_line)
        self.stage = stage

    def finish_item(self, label: str, reused: bool) -> None:
        """Mark the end of an item (``start_item`` marked its start); logs one line with the stage's ETA."""
        self.update(label=label, reused=reused)
