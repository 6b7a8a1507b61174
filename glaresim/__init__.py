"""glaresim: glare-resilient depth for navigation costmaps.

A RealSense D435 active-stereo emulator (Mitsuba 3 + a D4-style matcher), procedural reflective scenes,
DRM-Net reliability maps and reliability-guided costmap fusion (RGF), with readers for real recordings.
"""

from glaresim.config import CostmapConfig, SensorConfig
from glaresim.errors import GlaresimError
from glaresim.frame import Frame, Intrinsics, Labels

__version__ = "0.1.0"

__all__ = [
    "CostmapConfig",
    "Emulator",
    "EmulatorConfig",
    "Frame",
    "GlaresimError",
    "Intrinsics",
    "Labels",
    "SensorConfig",
    "__version__",
    "emulate",
]

_LAZY = {"emulate": "glaresim.render.emulator", "Emulator": "glaresim.render.emulator",
         "EmulatorConfig": "glaresim.render.emulator"}


def __getattr__(name: str) -> object:
    """Lazy access to the emulator (``glaresim.emulate``) without importing it with the package."""
    module = _LAZY.get(name)
    if module is None:
        msg = f"module 'glaresim' has no attribute {name!r}"
        raise AttributeError(msg)
    import importlib

    return getattr(importlib.import_module(module), name)
