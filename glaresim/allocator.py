"""The process's memory allocator, tuned for frames of large short-lived arrays (Linux, glibc).

An emulated frame allocates and frees many NumPy and numba arrays of one to a few hundred MB (the matcher's
cost volumes, the deterministic passes' ray batches). Above glibc's mmap threshold (adaptive, at most 32 MB)
such an array is a fresh mapping, returned to the kernel when freed, and the heap is trimmed when its top is
free; so every frame page-faults those pages in again. ``tune_allocator`` lets malloc keep them.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping

__all__ = ["ALLOCATOR_TUNING_ENV", "tune_allocator"]

ALLOCATOR_TUNING_ENV = "GLARESIM_MALLOC_TUNING"
"""Set to 0 to keep glibc's default allocator thresholds (``tune_allocator``)."""

_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3  # glibc <malloc.h>
_KEEP_BYTES = 1 << 30


def tune_allocator(env: Mapping[str, str] | None = None) -> bool:
    """Let glibc's malloc serve and keep large blocks from its heap instead of fresh ``mmap`` pages.

    Blocks up to 1 GB come from the heap and up to 1 GB of freed heap is kept. Measured on 2 cores against
    glibc's adaptive defaults (``GLARESIM_MALLOC_TUNING=0``), separate processes in turn, the same bytes out:
    - corridor_L1 at 848x480: 42,000-48,000 minor page faults per frame fall to 3,600-3,900, and the
      frame takes 0.68 / 0.81 / 0.97x the time in three pairs of runs;
    - corridor_L2 at 424x240: 6,800-14,400 faults to 2,800-3,000, 0.86 / 0.94 / 1.03x;
    - the same peak memory (2.0 GB for corridor_L2 at 848x480).
    A DRM-Net ``Reliability`` call page-faults nothing under the defaults already (its arrays stay under
    the adaptive threshold), so it does not call this.

    Process-wide and idempotent; ``glaresim.render.backend.setup_mitsuba`` calls it. Returns False where
    the C library is not glibc or ``GLARESIM_MALLOC_TUNING`` is 0.
    """
    env = os.environ if env is None else env
    if env.get(ALLOCATOR_TUNING_ENV, "1").strip() == "0" or not sys.platform.startswith("linux"):
        return False
    import ctypes

    try:
        libc = ctypes.CDLL("libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # musl and others: no mallopt
        return False
    return all(mallopt(param, value) == 1 for param, value in (
        (_M_MMAP_THRESHOLD, _KEEP_BYTES), (_M_TRIM_THRESHOLD, _KEEP_BYTES), (_M_TOP_PAD, 64 << 20)))
