"""Render stage: the held-out evaluation sequences, cached as glaresim datasets (resumable shards).

Sequence k of level L is the shipped spec ``corridor_<L>`` built with scene seed ``seed_base + k``
(EVAL_SEED_BASE = 10000: disjoint from the training seeds 0..999). Its frames are trajectory poses
``offset + i * pose_stride``: the offset is drawn from the seed so that sequences start at different
places along the corridor. Each seed's three levels form one dataset folder rendered by
``glaresim.jobs.render_dataset`` with the producer ``pipeline.render:eval_frame``; a rerun resumes it.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from glaresim.dataset.format import canonical_json
from glaresim.errors import SceneError
from glaresim.frame import Frame
from pipeline.config import ReproConfig
from pipeline.stages import Progress

__all__ = ["EvalRenderConfig", "emulator_settings", "eval_frame", "load_sequence", "preset_fingerprint",
           "render_config", "render_sequences", "render_table4_sequences", "sequence_pose_indices",
           "table4_render_config"]

PRODUCER = "pipeline.render:eval_frame"
"""The glaresim.jobs frame producer of the evaluation renders."""


@dataclass(frozen=True)
class EvalRenderConfig:
    """What the evaluation producer needs besides (spec, seed, frame index)."""

    emulator: Any
    """The glaresim EmulatorConfig (resolution, spp, ...)."""
    frames: int
    """Frames per sequence."""
    pose_stride: int
    """Trajectory poses between consecutive frames."""


def emulator_settings(config: ReproConfig, width: int, height: int, spp: int):
    """The EmulatorConfig of a ``width`` x ``height`` render at ``spp`` with the run's matcher preset."""
    from glaresim.jobs import emulator_config, with_rgb_direct

    return with_rgb_direct(dataclasses.replace(emulator_config(width, height, spp), preset=config.preset),
                           config.rgb_direct)


def preset_fingerprint(config: ReproConfig) -> str:
    """The matcher preset as the caches see it: its name, or the sha256 of a preset file's bytes."""
    path = Path(config.preset)
    if path.is_file():
        return "file:" + hashlib.sha256(path.read_bytes()).hexdigest()
    return config.preset


def render_config(config: ReproConfig) -> EvalRenderConfig:
    """The producer config of ``config``'s sequences."""
    return EvalRenderConfig(emulator_settings(config, config.width, config.height, config.spp),
                            config.frames_per_sequence, config.pose_stride)


def table4_render_config(config: ReproConfig) -> EvalRenderConfig:
    """The producer config of ``config``'s Table IV sequences: ``table4_width`` x ``table4_height`` at
    ``table4_spp`` with ``table4_reference_renders`` temporal reference renders per frame, ``table4_frames``
    frames ``pose_stride`` apart."""
    from glaresim.jobs import with_reference_renders

    emulator = emulator_settings(config, config.table4_width, config.table4_height, config.table4_spp)
    return EvalRenderConfig(with_reference_renders(emulator, config.table4_reference_renders), config.table4_frames,
                            config.pose_stride)


def sequence_pose_indices(n_poses: int, seed: int, frames: int, stride: int) -> np.ndarray:
    """(frames,) trajectory indices of a sequence: ``offset + i * stride``, offset uniform from the seed.

    Raises:
        SceneError: the trajectory is too short for ``frames`` frames at ``stride``.
    """
    span = (frames - 1) * stride
    if span >= n_poses:
        raise SceneError(f"the trajectory has {n_poses} poses, too few for {frames} frames at stride {stride}",
                         key="frames_per_sequence")
    offset = int(np.random.default_rng([int(seed), 7]).integers(0, n_poses - span))
    return offset + stride * np.arange(frames)


_CACHE: dict[tuple[str, int, str], tuple[Any, Any]] = {}


def _scene_and_emulator(spec: str, seed: int, emulator_config: Any) -> tuple[Any, Any]:
    from glaresim.render.emulator import Emulator
    from glaresim.scene import build, load_spec

    key = (spec, int(seed), canonical_json(emulator_config))
    if key not in _CACHE:
        scene = build(load_spec(spec), int(seed))
        _CACHE.clear()  # one scene at a time
        _CACHE[key] = (scene, Emulator(scene, emulator_config, scene_seed=int(seed)))
    return _CACHE[key]


def eval_frame(spec: str, seed: int, frame_index: int, config: EvalRenderConfig) -> Frame:
    """glaresim.jobs FrameProducer: frame ``frame_index`` of the evaluation sequence of (spec, seed).

    Deterministic in its arguments: the render seed is glaresim.jobs.frame_seed(seed, pose index).
    """
    from glaresim.jobs import frame_seed

    scene, emulator = _scene_and_emulator(spec, seed, config.emulator)
    idx = sequence_pose_indices(len(scene.trajectory), seed, config.frames, config.pose_stride)
    if not 0 <= frame_index < len(idx):
        raise SceneError(f"frame index {frame_index} is outside the sequence of {len(idx)} frames", key=spec,
                         frame=frame_index)
    k = int(idx[frame_index])
    frame = emulator.frame(scene.trajectory[k], seed=frame_seed(seed, k), frame_index=int(frame_index),
                           timestamp_s=float(scene.timestamps_s[k]))
    meta = {**dict(frame.meta), "scene": scene.name, "glare_level": scene.glare_level, "scene_seed": int(seed),
            "trajectory_index": k}
    return dataclasses.replace(frame, meta=meta)


def _dataset_dir(out: Path, config: ReproConfig, seed: int, rcfg: EvalRenderConfig | None = None,
                 prefix: str = "s") -> Path:
    # the renders depend on the producer config, specs and emulator revision only (not on PIPELINE_VERSION, nor on
    # the map backend: every backend of a run reads the same folders)
    from glaresim.jobs import EMULATOR_REVISION

    blob = canonical_json(["render", render_config(config) if rcfg is None else rcfg,
                           [config.spec_of(lv) for lv in config.levels], preset_fingerprint(config), EMULATOR_REVISION])
    key = hashlib.sha256(blob.encode()).hexdigest()[:10]
    return out / "renders" / f"{prefix}{seed}_{key}"


def _render(stage: str, config: ReproConfig, out: Path, count: int, rcfg: EvalRenderConfig, prefix: str,
            log: Callable[[str], None] | None) -> dict[int, Path]:
    from glaresim.jobs import render_dataset

    seeds = [config.seed_base + k for k in range(count)]
    specs = [config.spec_of(lv) for lv in config.levels]
    progress = Progress(stage, len(seeds), log)
    folders: dict[int, Path] = {}
    for seed in seeds:
        folder = _dataset_dir(out, config, seed, rcfg, prefix)
        progress.start_item()
        result = render_dataset(specs, folder, rcfg.frames, rcfg, seed=seed, producer=PRODUCER,
                                workers=config.workers, progress="off")
        folders[seed] = folder
        progress.finish_item(f"seed {seed}: {result.rendered} frames rendered, {result.skipped} reused",
                             reused=result.rendered == 0)
    return folders


def render_sequences(config: ReproConfig, out: Path, log: Callable[[str], None] | None = None) -> dict[int, Path]:
    """Render (or resume) every held-out sequence; returns {scene seed: dataset folder}.

    Logs one line per seed with an ETA from the seeds rendered so far.
    """
    return _render("render", config, out, config.sequences_per_level, render_config(config), "s", log)


def render_table4_sequences(config: ReproConfig, out: Path,
                            log: Callable[[str], None] | None = None) -> dict[int, Path]:
    """Render (or resume) the Table IV sequences (``table4_render_config``: 848x480 by default, with the temporal
    reference) of the first ``table4_sequences`` held-out seeds; {scene seed: dataset folder ``renders/t<seed>_*``}."""
    return _render("table4 render", config, out, config.table4_sequences, table4_render_config(config), "t", log)


def load_sequence(folder: Path, spec: str) -> list[Frame]:
    """The frames of one spec in a render dataset folder, in sequence order."""
    from glaresim.dataset import open as open_dataset

    reader = open_dataset(folder)
    positions = [i for i, r in enumerate(reader.records) if r.spec == spec]
    positions.sort(key=lambda i: reader.records[i].frame_index)
    if not positions:
        raise SceneError(f"no frames of {spec!r} in the render cache", key=spec)
    return [reader.frame(i) for i in positions]
