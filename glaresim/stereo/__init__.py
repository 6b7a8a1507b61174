"""The D4-style stereo matcher of the D435 emulator: presets, matching with hole tests, depth conversion.

``match(ir_left, ir_right, preset)`` turns a rectified IR pair into a disparity image whose holes come from
the D4 DepthControl tests; ``disparity_to_depth_m`` and ``depth_m_to_mm`` give the depth the camera would
report. ``PRESETS`` holds Default and High Accuracy; ``load_preset`` reads realsense-viewer JSON files.
"""

from glaresim.stereo.depth import depth_m_to_mm, disparity_to_depth_m
from glaresim.stereo.matcher import (
    ASIC_ABS_SCORE_UNIT,
    ASIC_PENALTY_UNIT,
    ASIC_SCORE_UNIT,
    N_PATHS,
    MatchResult,
    RejectReason,
    match,
    release_workspace,
)
from glaresim.stereo.preset import (
    JSON_KEYS,
    KNOWN_UNEMULATED_KEYS,
    PRESETS,
    Preset,
    get_preset,
    load_preset,
    preset_from_mapping,
)

__all__ = [
    "ASIC_ABS_SCORE_UNIT",
    "ASIC_PENALTY_UNIT",
    "ASIC_SCORE_UNIT",
    "JSON_KEYS",
    "KNOWN_UNEMULATED_KEYS",
    "N_PATHS",
    "PRESETS",
    "MatchResult",
    "Preset",
    "RejectReason",
    "depth_m_to_mm",
    "disparity_to_depth_m",
    "get_preset",
    "load_preset",
    "match",
    "preset_from_mapping",
    "release_workspace",
]
