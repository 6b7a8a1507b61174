"""Frames in, a local navigation costmap out: projection, clearing, RGF (paper eq. (1)), baselines.

- ``LocalCostmap``: the rolling 12 m x 12 m map of one method (numba kernels in ``kernels``; the plain
  numpy reference ``NumpyCostmap`` gives the same map).
- ``Fuser`` / ``fuse_frames``: every method the paper compares ('drm', 'naive', 'gating', 'median',
  'temporal', 'rs-filters') with one shared ``CostmapConfig``.
- ``write_fuse_outputs``: PNG, map_server YAML + PGM, per-frame CSV, timeline picture.
"""

from glaresim.costmap.filters import (
    RealSenseFilters,
    match_reliability,
    median_depth,
    realsense_available,
    validity_weights,
)
from glaresim.costmap.fusion import (
    METHODS,
    BaselineConfig,
    Fuser,
    FuseResult,
    fuse_frames,
)
from glaresim.costmap.layer import FrameEvidence, LocalCostmap, inflate_cropped
from glaresim.costmap.output import costs_picture, write_fuse_outputs
from glaresim.costmap.reference import NumpyCostmap
from glaresim.grid import GroundTruthMap  # re-exported: the one ground-truth type
from glaresim.metrics import map_sets  # re-exported: O_hat, F_hat of a cost grid

__all__ = [
    "METHODS",
    "BaselineConfig",
    "FrameEvidence",
    "FuseResult",
    "Fuser",
    "GroundTruthMap",
    "LocalCostmap",
    "NumpyCostmap",
    "RealSenseFilters",
    "costs_picture",
    "fuse_frames",
    "inflate_cropped",
    "map_sets",
    "match_reliability",
    "median_depth",
    "realsense_available",
    "validity_weights",
    "write_fuse_outputs",
]
