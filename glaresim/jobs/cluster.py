"""Running shards as Ray tasks (``pip install 'glaresim[cluster]'``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from glaresim.errors import ConfigError
from glaresim.jobs.planning import Shard
from glaresim.jobs.runner import ShardResult, run_shard
from glaresim.progress import Progress

__all__ = ["run_ray"]


def _ray_task(out_dir: str, shard: Shard, config: Any, producer: str) -> ShardResult:
    return run_shard(out_dir, shard, config, producer)


def run_ray(out: Path, shards: Sequence[Shard], config: Any, producer: str, address: str,
            workers: int | None, bar: Progress) -> list[ShardResult]:
    """Run ``shards`` as Ray tasks (``address`` 'local' starts a local Ray); ``bar`` counts rendered frames."""
    try:
        import ray
    except ImportError as err:
        msg = "Ray is not installed: pip install 'glaresim[cluster]' (or 'ray>=2.9')"
        raise ConfigError(msg, key="ray") from err
    if not ray.is_initialized():
        if address == "local":
            ray.init(num_cpus=workers or None, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    task = ray.remote(num_cpus=1, max_retries=2)(_ray_task)
    refs = {task.remote(str(out.resolve()), s, config, producer): s for s in shards}
    results = []
    pending = list(refs)
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        res: ShardResult = ray.get(ready[0])
        results.append(res)
        bar.update(res.rendered)
    return results
