"""Random access to a rendered dataset: ``open_dataset(path)[frame_id] -> Frame``."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from glaresim.dataset.format import (
    MANIFEST_FILE,
    SHARDS_DIR,
    FrameRecord,
    file_sha256,
    read_dataset_json,
    read_frame_exr,
    read_manifest,
)
from glaresim.errors import DatasetError
from glaresim.frame import Frame

__all__ = ["DatasetReader", "open_dataset"]


class DatasetReader:
    """A dataset folder opened for reading: frame records from every shard manifest, frames on demand.

    Frames are ordered by (spec order in ``dataset.json``, frame index). Index with a frame id (str) or a
    position (int). Only frames whose record is in a manifest are visible (an unfinished job shows the
    frames done so far).

    Args:
        root: the dataset folder (holds ``dataset.json``).
        check_checksums: compare each frame file's size and sha256 with the manifest before decoding it.
    """

    def __init__(self, root: str | Path, *, check_checksums: bool = True) -> None:
        self.root = Path(root)
        self.info: dict[str, Any] = read_dataset_json(self.root)
        self.check_checksums = check_checksums
        spec_order = {spec: i for i, spec in enumerate(self.info.get("specs", []))}
        records: list[FrameRecord] = []
        for shard in self.info["shards"]:
            records.extend(read_manifest(self.root / SHARDS_DIR / shard["shard_id"] / MANIFEST_FILE))
        records.sort(key=lambda r: (spec_order.get(r.spec, len(spec_order)), r.spec, r.seed, r.frame_index))
        self.records: list[FrameRecord] = records
        self._by_id: dict[str, int] = {}
        self._by_seq: dict[tuple[str, int, int], int] = {}
        for pos, rec in enumerate(records):
            if rec.frame_id in self._by_id:
                msg = f"frame id {rec.frame_id!r} appears in more than one manifest record"
                raise DatasetError(msg, path=self.root / SHARDS_DIR / rec.shard_id / MANIFEST_FILE,
                                   frame=rec.frame_id)
            self._by_id[rec.frame_id] = pos
            self._by_seq[(rec.spec, rec.seed, rec.frame_index)] = pos

    def __enter__(self) -> DatasetReader:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def __len__(self) -> int:
        return len(self.records)

    def __iter__(self) -> Iterator[Frame]:
        for pos in range(len(self.records)):
            yield self.frame(pos)

    def __getitem__(self, key: int | str) -> Frame:
        return self.frame(key)

    @property
    def frame_ids(self) -> list[str]:
        """All frame ids in order."""
        return [r.frame_id for r in self.records]

    def record(self, key: int | str) -> FrameRecord:
        """The manifest record of a frame id or position."""
        if isinstance(key, str):
            if key not in self._by_id:
                msg = "no such frame id in the dataset's manifests"
                raise DatasetError(msg, path=self.root, frame=key)
            return self.records[self._by_id[key]]
        if not -len(self.records) <= int(key) < len(self.records):
            msg = f"frame position {key} is out of range (dataset has {len(self.records)} frames)"
            raise DatasetError(msg, path=self.root, frame=key)
        return self.records[int(key)]

    def path(self, key: int | str) -> Path:
        """Path of a frame's EXR file."""
        rec = self.record(key)
        return self.root / SHARDS_DIR / rec.shard_id / rec.file

    def previous(self, key: int | str) -> str | None:
        """Frame id of the frame before this one in its sequence (same spec and seed), if in the dataset."""
        rec = self.record(key)
        pos = self._by_seq.get((rec.spec, rec.seed, rec.frame_index - 1))
        return None if pos is None else self.records[pos].frame_id

    def frame(self, key: int | str) -> Frame:
        """Decode one frame.

        Raises:
            DatasetError: naming the file and frame when the file is missing, truncated (size differs from
                the manifest), corrupt (sha256 differs) or cannot be decoded.
        """
        rec = self.record(key)
        path = self.root / SHARDS_DIR / rec.shard_id / rec.file
        if self.check_checksums:
            check_file(path, rec)
        return read_frame_exr(path, frame_id=rec.frame_id)


def check_file(path: Path, rec: FrameRecord) -> None:
    """Raise DatasetError unless ``path`` has the size and sha256 of its manifest record."""
    if not path.is_file():
        msg = "frame file is missing (listed in the manifest)"
        raise DatasetError(msg, path=path, frame=rec.frame_id)
    sha, size = file_sha256(path)
    if size != rec.bytes:
        kind = "truncated" if size < rec.bytes else "longer than recorded"
        msg = f"frame file is {kind}: {size} bytes, the manifest says {rec.bytes}"
        raise DatasetError(msg, path=path, frame=rec.frame_id)
    if sha != rec.sha256:
        msg = f"frame file is corrupt: sha256 {sha[:16]}... differs from the manifest's {rec.sha256[:16]}..."
        raise DatasetError(msg, path=path, frame=rec.frame_id)


def open_dataset(path: str | Path, *, check_checksums: bool = True) -> DatasetReader:
    """Open a dataset folder for random access by frame id (``glaresim.dataset.open``)."""
    return DatasetReader(path, check_checksums=check_checksums)
