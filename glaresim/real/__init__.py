"""Readers of real D435 recordings, all yielding ``glaresim.frame.Frame``.

- ``RealSenseBagReader``: librealsense ``.bag`` files (realsense-viewer, rs-record);
- ``RosBagReader``: ROS 1 ``.bag`` and ROS 2 ``.db3``/``.mcap`` bags of sensor_msgs/Image depth;
- ``TumFolderReader``, ``ClearGraspReader``: folders of frame images.
``open_recording(path, **options)`` picks the reader from ``detect_format(path)``. Readers are context
managers that stream (constant memory). ``align_color_to_depth`` resamples colour onto depth pixels;
``with_reference`` attaches a reference depth D* (temporal multi-frame median, or the recording's own) and
the labels of ``glaresim.labels.compute_labels``; ``frame_stats`` gives HR/SR/RMSE (``glaresim.metrics``)
per frame and per mask. Readers only: the sim-to-real report and the calibration, which also need the
emulator, DRM and the costmap, are in ``glaresim.sim2real``.
"""

from glaresim.real.align import align_color_to_depth, color_coordinates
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

__all__ = [
    "READERS",
    "ClearGraspReader",
    "FrameSource",
    "FrameStats",
    "RealSenseBagReader",
    "ReferenceConfig",
    "RosBagReader",
    "SensorStats",
    "TumFolderReader",
    "align_color_to_depth",
    "color_coordinates",
    "detect_format",
    "frame_stats",
    "label_frame",
    "open_recording",
    "recording_stats",
    "reproject_depth",
    "temporal_reference",
    "with_reference",
]
