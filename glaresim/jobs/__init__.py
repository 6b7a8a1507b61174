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

from glaresim.jobs.planning import DEFAULT_SHARD_SIZE, Shard, plan_shards
from glaresim.jobs.pool import default_workers
from glaresim.jobs.producer import (
    DEFAULT_PRODUCER,
    EMULATOR_REVISION,
    FrameProducer,
    check_trajectories,
    emulator_config,
    frame_seed,
    render_frame,
    resolve_producer,
    spec_hash,
    with_ir_solid_glass,
    with_reference_renders,
    with_render_flags,
    with_rgb_direct,
    with_rgb_spp,
    with_rgb_width,
)
from glaresim.jobs.render import JobResult, render_dataset
from glaresim.jobs.runner import ShardResult, run_shard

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
    "with_ir_solid_glass",
    "with_reference_renders",
    "with_render_flags",
    "with_rgb_direct",
    "with_rgb_spp",
    "with_rgb_width",
]
