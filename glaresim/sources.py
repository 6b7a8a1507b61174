"""Where ``glaresim fuse`` and the demo get their frames and ground truth: a dataset folder, a real
recording, the scripted corridor, or a shipped scene's geometry.

This is the application layer: the costmap consumes Frames and a ``GroundTruthMap`` and never knows
where they came from. The readers are imported lazily (``glaresim.dataset`` for folders with a
``dataset.json``, ``glaresim.real.open_recording`` for everything else).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from glaresim.config import CostmapConfig
from glaresim.errors import GlaresimError, ReaderError
from glaresim.frame import Frame
from glaresim.grid import GroundTruthMap

__all__ = ["load_frames", "scene_ground_truth"]


def load_frames(path: str | Path, sequence: int = 0) -> list[Frame]:
    """All frames of one sequence of ``path``, in time order.

    Args:
        path: a dataset folder (``dataset.json``) or a recording ``glaresim.real`` can read.
        sequence: for a dataset, which (scene spec, seed) sequence, in dataset order.
            ``synthetic:corridor`` gives the scripted L2 corridor stand-in (``glaresim.costmap.synthetic``,
            40 frames at 424x240; ``synthetic:corridor-clean`` without glare).
    Raises:
        ReaderError: when neither reader exists or can read ``path``.
    """
    if str(path) in (SYNTHETIC, SYNTHETIC + "-clean"):
        return _synthetic(glare=str(path) == SYNTHETIC)
    path = Path(path)
    if not path.exists():
        msg = "input does not exist"
        raise ReaderError(msg, path=path)
    if path.is_dir() and (path / "dataset.json").is_file():
        try:
            from glaresim import dataset
        except ImportError as err:
            msg = f"a dataset folder, but glaresim.dataset cannot be imported ({err})"
            raise ReaderError(msg, path=path) from err
        reader = dataset.open(path)
        keys = list(dict.fromkeys((r.spec, r.seed) for r in reader.records))
        if not 0 <= sequence < len(keys):
            msg = f"sequence {sequence} out of range: the dataset has {len(keys)} (spec, seed) sequences"
            raise ReaderError(msg, path=path, key="sequence")
        want = keys[sequence]
        return [reader[i] for i, r in enumerate(reader.records) if (r.spec, r.seed) == want]
    try:
        from glaresim.real import open_recording
    except ImportError as err:
        msg = f"not a dataset folder (no dataset.json), and glaresim.real cannot be imported ({err})"
        raise ReaderError(msg, path=path) from err
    with open_recording(path) as source:
        return list(_iterate(source))


SYNTHETIC = "synthetic:corridor"


def _synthetic(glare: bool) -> list[Frame]:
    from glaresim.config import SensorConfig
    from glaresim.costmap.synthetic import corridor_frames
    from glaresim.frame import Intrinsics

    s = SensorConfig()
    return corridor_frames(40, Intrinsics.from_hfov(424, 240, s.hfov_deg), seed=0, glare=glare)


def _iterate(source: Any) -> Iterator[Frame]:
    yield from source


def scene_ground_truth(frames: list[Frame], config: CostmapConfig = CostmapConfig()) -> GroundTruthMap | None:
    """Geometry ground truth for frames rendered from a shipped scene (meta ``scene`` and ``seed``).

    ``glaresim.scene.ground_truth`` seen from the frames' poses: O_gt, the free cells some pose sees (the
    evaluated region), O_vis the obstacle cells it sees, glass the cells of glass meshes.
    Returns None when the frames name no buildable scene.
    """
    meta = frames[0].meta if frames else {}
    poses = [np.asarray(f.T_world_from_camera) for f in frames]
    if meta.get("scene") == "synthetic_corridor":
        from glaresim.costmap.synthetic import corridor_ground_truth
        from glaresim.scene.ground_truth import visible_cells

        grid, occ, interior = corridor_ground_truth(config=config)
        _, visible = visible_cells(occ, grid, poses, frames[0].intrinsics, config)
        return GroundTruthMap(grid, occ, interior, visible)
    if "scene" not in meta or "seed" not in meta:
        return None
    try:
        from glaresim.scene import build, ground_truth, load_spec
    except ImportError:
        return None
    try:
        scene = build(load_spec(str(meta["scene"])), int(meta["seed"]))
    except GlaresimError:
        return None
    return ground_truth(scene, config=config, poses=poses, intrinsics=frames[0].intrinsics)
