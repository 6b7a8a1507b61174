"""Sim-to-real: the emulator and DRM held against real recordings (``glaresim validate``, ``glaresim calibrate``).

This layer sits above rendering, stereo, DRM, the costmap and the readers of ``glaresim.real``, and is
the only one that combines them on recordings:

- ``inputs``: emulator frames of comparable scenes (cached) and a recording with its reference depth;
- ``sensor``: surface-type masks and pooled HR/SR/RMSE/median error per surface and depth range;
- ``reliability``: DRM against the heuristics (AUPRC / F1 of unreliable pixels) and the DRM source;
- ``costmaps``: pose conventions for recordings without poses and every costmap method on a recording;
- ``report``: the definitions, figures and ``index.html`` of the report;
- ``validate``: ``validate_recordings``, which runs all of the above (``report.json``);
- ``calibrate``: ``calibrate_recordings``, a grid fit of emulator knobs to a recording's statistics.
"""

from glaresim.sim2real.calibrate import (
    DEFAULT_KNOBS,
    PAPER_TABLE_IV,
    CalibrationConfig,
    Knob,
    calibrate_recordings,
    calibrate_table_iv,
    load_emulator_config,
    save_emulator_config,
)
from glaresim.sim2real.costmaps import PoseConvention, floor_pose
from glaresim.sim2real.inputs import DEFAULT_SYNTHETIC_SCENES, SyntheticConfig, load_recording, synthetic_frames
from glaresim.sim2real.reliability import drm_source
from glaresim.sim2real.sensor import SensorAccumulator
from glaresim.sim2real.validate import ValidateConfig, validate_recordings

__all__ = [
    "DEFAULT_KNOBS",
    "DEFAULT_SYNTHETIC_SCENES",
    "PAPER_TABLE_IV",
    "CalibrationConfig",
    "Knob",
    "PoseConvention",
    "SensorAccumulator",
    "SyntheticConfig",
    "ValidateConfig",
    "calibrate_recordings",
    "calibrate_table_iv",
    "drm_source",
    "floor_pose",
    "load_emulator_config",
    "load_recording",
    "save_emulator_config",
    "synthetic_frames",
    "validate_recordings",
]
