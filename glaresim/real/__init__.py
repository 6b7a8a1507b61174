"""Readers of real D435 recordings, all yielding ``glaresim.frame.Frame``.

- ``RealSenseBagReader``: librealsense ``.bag`` files (realsense-viewer, rs-record);
- ``RosBagReader``: ROS 1 ``.bag`` and ROS 2 ``.db3``/``.mcap`` bags of sensor_msgs/Image depth;
- ``TumFolderReader``, ``ClearGraspReader``: folders of frame images.
``open_recording(path, **options)`` picks the reader from ``detect_format(path)``. Readers are context
managers that stream (constant memory). ``align_color_to_depth`` resamples colour onto depth pixels;
``with_reference`` attaches a reference depth D* (temporal multi-frame median, or the recording's own) and
the labels of ``glaresim.labels.compute_labels``; ``frame_stats`` gives HR/SR/RMSE (``glaresim.metrics``)
per frame and per mask; ``validate_recordings`` writes the sim-to-real report and ``calibrate_recordings``
fits emulator knobs to a recording's statistics (``load_emulator_config`` reads the fitted config).
"""

from glaresim.real.align import align_color_to_depth, color_coordinates
from glaresim.real.calibrate import CalibrationConfig, calibrate_recordings, load_emulator_config, save_emulator_config
from glaresim.real.folders import ClearGraspReader, TumFolderReader
from glaresim.real.reference import (
    ReferenceConfig,
    label_frame,
    reproject_depth,
    temporal_reference,
    with_reference,
)
from glaresim.real.ros import RosBagReader
from glaresim.real.rsbag import RealSenseBagReader
from glaresim.real.source import READERS, FrameSource, detect_format, open_recording
from glaresim.real.stats import FrameStats, SensorStats, frame_stats, recording_stats
from glaresim.real.validate import ValidateConfig, validate_recordings

__all__ = [
    "READERS",
    "CalibrationConfig",
    "ClearGraspReader",
    "FrameSource",
    "FrameStats",
    "RealSenseBagReader",
    "ReferenceConfig",
    "RosBagReader",
    "SensorStats",
    "TumFolderReader",
    "ValidateConfig",
    "align_color_to_depth",
    "calibrate_recordings",
    "color_coordinates",
    "detect_format",
    "frame_stats",
    "label_frame",
    "load_emulator_config",
    "open_recording",
    "recording_stats",
    "reproject_depth",
    "save_emulator_config",
    "temporal_reference",
    "validate_recordings",
    "with_reference",
]
