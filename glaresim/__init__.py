"""glaresim: glare-resilient depth for navigation costmaps.

A RealSense D435 active-stereo emulator (Mitsuba 3 + a D4-style matcher), procedural reflective scenes,
DRM-Net reliability maps and reliability-guided costmap fusion (RGF), with readers for real recordings.
"""

from glaresim.config import CostmapConfig, SensorConfig
from glaresim.errors import GlaresimError
from glaresim.frame import Frame, Intrinsics, Labels

__version__ = "0.1.0"

__all__ = ["CostmapConfig", "Frame", "GlaresimError", "Intrinsics", "Labels", "SensorConfig", "__version__"]
