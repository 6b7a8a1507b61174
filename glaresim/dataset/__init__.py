"""The on-disk dataset of rendered frames: sharded OpenEXR files with manifests (format version 1).

``open(path)`` gives random access by frame id (returns ``glaresim.Frame``); ``DRMDataset`` (torch, loaded
on first use) yields DRM-Net inputs and targets; ``verify_dataset`` checks every file against the
manifests; ``dataset_stats`` summarises frames per glare level. The format is described in
docs/dataset-format.md and in ``glaresim.dataset.format``.
"""

from __future__ import annotations

from typing import Any

from glaresim.dataset.format import FORMAT_VERSION, FrameRecord, read_frame_exr, write_frame_exr
from glaresim.dataset.reader import DatasetReader, open_dataset
from glaresim.dataset.stats import DatasetStats, LevelStats, dataset_stats
from glaresim.dataset.verify import VerifyReport, verify_dataset

open = open_dataset  # the documented entry point: glaresim.dataset.open(path)

__all__ = [
    "FORMAT_VERSION",
    "DRMDataset",
    "DatasetReader",
    "DatasetStats",
    "FrameRecord",
    "LevelStats",
    "VerifyReport",
    "dataset_stats",
    "open",
    "open_dataset",
    "read_frame_exr",
    "verify_dataset",
    "write_frame_exr",
]


def __getattr__(name: str) -> Any:
    if name == "DRMDataset":  # imports torch: only when asked for
        from glaresim.dataset.torch_dataset import DRMDataset

        return DRMDataset
    msg = f"module 'glaresim.dataset' has no attribute {name!r}"
    raise AttributeError(msg)
