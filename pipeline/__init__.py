"""End-to-end reproduction of the paper's evaluation (Tables IV-VII, Figs. 3-4) on held-out corridors.

``reproduce(config, out)`` chains the stages: ``render`` (held-out scene seeds from ``EVAL_SEED_BASE``,
cached glaresim datasets) -> ``fuse`` (every costmap method; FOR/FSR, raw and evidence HR/SR/RMSE) ->
``nav`` (closed-loop trials with glaresim.nav) -> the same two on each of ``ReproConfig.extra_maps`` (the TSDF,
on the same renders) -> ``sensor`` (Table IV by the project's ruling, its own 848x480 renders) -> ``runtime``
(Table VII analog) -> ``tables`` (with ``stats``: the paired tests against DRM+RGF) and ``figures``. Each unit of
work is cached with the hash of its inputs (``stages``), so reruns resume.
The CLI is ``glaresim reproduce --out DIR [--quick | --tiny]``.
"""

from pipeline.config import EVAL_SEED_BASE, METHOD_ORDER, PRESETS, TRAINING_SEEDS, ReproConfig, load_config
from pipeline.run import reliability_key, reproduce

__all__ = [
    "EVAL_SEED_BASE",
    "METHOD_ORDER",
    "PRESETS",
    "TRAINING_SEEDS",
    "ReproConfig",
    "load_config",
    "reliability_key",
    "reproduce",
]
