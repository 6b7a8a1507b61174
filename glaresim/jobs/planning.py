"""The plan of a job: shards of at most ``shard_size`` frames of one (spec, seed), in a fixed order."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from glaresim.dataset.format import planned_frame_indices, slugify
from glaresim.errors import ConfigError

__all__ = ["DEFAULT_SHARD_SIZE", "Shard", "plan_shards"]


DEFAULT_SHARD_SIZE = 16
"""Frames per shard: small enough to balance over workers, large enough to amortise a scene build."""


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
