"""Helpers for other projects' tests: emulated frames of known scenes with exact ground truth, cached on disk.

``known_frame("mirror_floor", wall_distance_m=2.5, width=424)`` renders (once) and returns a Frame;
``known_ground_truth(...)`` gives the exact occupancy / free space at its pose. The pytest plugin
(``glaresim.testing.plugin``, registered under the ``pytest11`` entry point) exposes both as fixtures.
"""

from glaresim.testing.known import (
    CACHE_ENV,
    cache_key,
    clear_cache,
    default_cache_dir,
    default_render,
    known_frame,
    known_ground_truth,
    load_frame,
    save_frame,
)

__all__ = [
    "CACHE_ENV",
    "cache_key",
    "clear_cache",
    "default_cache_dir",
    "default_render",
    "known_frame",
    "known_ground_truth",
    "load_frame",
    "save_frame",
]
