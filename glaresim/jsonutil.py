"""Strict JSON of report data: the one sanitiser every writer of ``summary.json`` / ``report.json`` uses.

JSON has no NaN and knows no numpy: ``json_ready`` turns numpy scalars and arrays into Python numbers and
lists, Paths into strings and non-finite floats into None (null), recursively through mappings, lists and
tuples; ``finite_or_none`` does the same for one figure.

``glaresim.dataset.format.jsonable`` is not this: it canonicalises configs for content hashes (dataclasses
with ``__type__``, NaN as the string 'nan'), and changing it would change every manifest's hashes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["finite_or_none", "json_ready"]


def finite_or_none(value: float | None) -> float | None:
    """``float(value)``, or None where it is None or not finite (a figure with nothing to divide by)."""
    return None if value is None or not math.isfinite(value) else float(value)


def json_ready(value: Any) -> Any:
    """A strict-JSON copy of report data: numpy -> Python, Paths -> str, NaN/inf -> None (null).

    Mapping keys become strings; tuples become lists; other values are returned as they are.
    """
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None  # strict JSON: a figure without a denominator is null
    return value
