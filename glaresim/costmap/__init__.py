"""Frames in, a local navigation costmap out: projection, clearing, RGF (paper eq. (1)), baselines.

- ``METHODS`` / ``DepthMethod`` / ``register_method`` (``methods``): every method the paper compares
  ('naive', 'gating', 'median', 'temporal', 'rs-filters', 'drm'), each a class that turns a frame into
  (depth, weights); the one list of method names.
- ``LocalCostmap``: the rolling 12 m x 12 m map of one method (numba kernels in ``kernels``; the plain
  numpy reference ``NumpyCostmap`` gives the same map), the 'grid' entry of ``BACKENDS`` (``backend``:
  the ``MapBackend`` and ``CostLayer`` protocols, ``merge_max``).
- ``TsdfCostmap`` / ``TsdfConfig`` (``tsdf``): the nvblox-style TSDF map and its 2-D slice, the 'tsdf' entry of
  ``BACKENDS`` (``CostmapConfig.backend``).
- ``GlassLayer`` / ``GlassEstimate`` / ``glass_from_ground_truth`` (``glass``): the glass layer of 'drm-glass'
  (issue 42), a glass source's estimate and the oracle source.
- ``Fuser`` / ``fuse_frames``: a method, a map backend and cost layers, with one shared ``CostmapConfig``.
- ``write_fuse_outputs``: PNG, map_server YAML + PGM, per-frame CSV, timeline picture.

Names load on first use (``__getattr__``), so reading ``METHODS`` (the CLI's choices, the pipeline's
configs) does not import the numba kernels or scipy.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "BACKENDS": "glaresim.costmap.backend",
    "CostLayer": "glaresim.costmap.backend",
    "MapBackend": "glaresim.costmap.backend",
    "merge_max": "glaresim.costmap.backend",
    "register_backend": "glaresim.costmap.backend",
    "RealSenseFilters": "glaresim.costmap.filters",
    "match_reliability": "glaresim.costmap.filters",
    "median_depth": "glaresim.costmap.filters",
    "realsense_available": "glaresim.costmap.filters",
    "validity_weights": "glaresim.costmap.filters",
    "FuseResult": "glaresim.costmap.fusion",
    "Fuser": "glaresim.costmap.fusion",
    "fuse_frames": "glaresim.costmap.fusion",
    "GlassEstimate": "glaresim.costmap.glass",
    "GlassLayer": "glaresim.costmap.glass",
    "GlassSource": "glaresim.costmap.glass",
    "glass_from_ground_truth": "glaresim.costmap.glass",
    "FrameEvidence": "glaresim.costmap.layer",
    "LocalCostmap": "glaresim.costmap.layer",
    "inflate_cropped": "glaresim.costmap.layer",
    "METHODS": "glaresim.costmap.methods",
    "PAPER_METHOD": "glaresim.costmap.methods",
    "BaselineConfig": "glaresim.costmap.methods",
    "DepthMethod": "glaresim.costmap.methods",
    "get_method": "glaresim.costmap.methods",
    "register_method": "glaresim.costmap.methods",
    "unregister_method": "glaresim.costmap.methods",
    "costs_picture": "glaresim.costmap.output",
    "write_fuse_outputs": "glaresim.costmap.output",
    "NumpyCostmap": "glaresim.costmap.reference",
    "TsdfConfig": "glaresim.costmap.tsdf",
    "TsdfCostmap": "glaresim.costmap.tsdf",
    "GroundTruthMap": "glaresim.grid",  # re-exported: the one ground-truth type
    "map_sets": "glaresim.metrics",  # re-exported: O_hat, F_hat of a cost grid
}

__all__ = [
    "BACKENDS",
    "METHODS",
    "PAPER_METHOD",
    "BaselineConfig",
    "CostLayer",
    "DepthMethod",
    "FrameEvidence",
    "FuseResult",
    "Fuser",
    "GlassEstimate",
    "GlassLayer",
    "GlassSource",
    "GroundTruthMap",
    "LocalCostmap",
    "MapBackend",
    "NumpyCostmap",
    "RealSenseFilters",
    "TsdfConfig",
    "TsdfCostmap",
    "costs_picture",
    "fuse_frames",
    "get_method",
    "glass_from_ground_truth",
    "inflate_cropped",
    "map_sets",
    "match_reliability",
    "median_depth",
    "merge_max",
    "realsense_available",
    "register_backend",
    "register_method",
    "unregister_method",
    "validity_weights",
    "write_fuse_outputs",
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        msg = f"module 'glaresim.costmap' has no attribute {name!r}"
        raise AttributeError(msg)
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
