"""Random streams of the generator: one ``numpy`` generator per concern, so that a change in one section of
a spec does not reshuffle the draws of the others."""

from __future__ import annotations

import numpy as np

__all__ = ["STREAMS", "stream_rng"]


STREAMS = {"dims": 0, "materials": 1, "path": 2, "glass": 3, "obstacles": 4, "lamps": 5, "sun": 6, "jitter": 7,
            "openings": 8, "camera": 9, "texture": 10, "scenario": 11,
            "level": 12, "palette": 13, "decor": 14, "clutter": 15, "tabletop": 16,
            "windows": 17}


def stream_rng(seed: int, stream: str) -> np.random.Generator:
    """The generator of one concern (a key of ``STREAMS``) for ``seed``."""
    return np.random.default_rng([int(seed), STREAMS[stream]])
