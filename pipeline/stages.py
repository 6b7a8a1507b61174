"""Stage bookkeeping: content hashes of inputs, atomic JSON outputs, skip-if-done, progress and ETA.

Every unit of work (one render dataset, one fused sequence, one navigation trial, the runtime figures)
writes one JSON file atomically (temporary name + os.replace, glaresim.dataset.format) that records the
hash of everything it was computed from. A rerun loads a file whose hash matches and recomputes the rest,
so a killed run resumes where it stopped and a changed setting recomputes only what depends on it.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from glaresim.dataset.format import atomic_write_bytes, canonical_json
from glaresim.errors import DatasetError

__all__ = ["Progress", "cached_json", "content_hash", "read_json", "write_json"]

PIPELINE_VERSION = 3
"""Bumped when a stage's computation changes in a way the config hash cannot see."""


def content_hash(*parts: Any) -> str:
    """sha256 hex of the canonical JSON of ``parts`` (configs, seeds, input hashes), PIPELINE_VERSION and
    glaresim's EMULATOR_REVISION (every stage's result depends on the emulated frames)."""
    from glaresim.jobs import EMULATOR_REVISION

    return hashlib.sha256(canonical_json([PIPELINE_VERSION, EMULATOR_REVISION, *parts]).encode()).hexdigest()


def _clean(value: Any) -> Any:
    """JSON-safe copy: non-finite floats become None (JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        return _clean(value.item())
    return value


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` as indented JSON, atomically (NaN/inf stored as null)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, (json.dumps(_clean(data), indent=1, allow_nan=False) + "\n").encode())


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


class Progress:
    """Counts work items of a stage and reports progress and an ETA through ``log`` (a callable of str).

    The ETA is the mean time of the items computed so far in this run (reused items do not count)
    times the items left.
    """

    def __init__(self, stage: str, total: int, log: Callable[[str], None] | None) -> None:
        self.stage, self.total, self.log = stage, int(total), log
        self.done = self.computed = 0
        self.seconds = 0.0
        self._t = time.perf_counter()

    def start_item(self) -> None:
        """Mark the start of an item."""
        self._t = time.perf_counter()

    def finish_item(self, label: str, reused: bool) -> None:
        """Mark the end of an item; logs one line with the ETA of the stage."""
        self.done += 1
        if not reused:
            self.computed += 1
            self.seconds += time.perf_counter() - self._t
        if self.log is None:
            return
        left = self.total - self.done
        eta = f", ETA {self.eta_s():.0f} s" if self.computed and left else ""
        how = "cached" if reused else f"{time.perf_counter() - self._t:.1f} s"
        self.log(f"[{self.stage}] {self.done}/{self.total} {label} ({how}{eta})")

    def eta_s(self) -> float:
        """Seconds left at the mean pace of the computed items (NaN before the first)."""
        if not self.computed:
            return float("nan")
        return self.seconds / self.computed * (self.total - self.done)
