"""Argument types of the ``glaresim`` command line: one parser per kind of value, shared by every command.

Each parser turns one command-line word into a value and raises ``argparse.ArgumentTypeError`` with the
form it expected and what it got, so argparse reports ``argument --size: ...`` with the usage and exit
status 2. Whether a value makes sense (an odd window, a known knob) is the library's to say.
"""

from __future__ import annotations

import argparse
from typing import NamedTuple

__all__ = ["Size", "float_list", "int_list", "knob", "name_list", "positive_int", "seed_list", "size"]


class Size(NamedTuple):
    """An image size in pixels; ``str`` gives it back as ``WxH``."""

    width: int
    height: int

    def __str__(self) -> str:
        return f"{self.width}x{self.height}"


def size(text: str) -> Size:
    """'424x240' (or '424X240') -> Size(424, 240); both sides positive integers."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError as err:
        msg = f"expected a size WxH like 424x240, got {text!r}"
        raise argparse.ArgumentTypeError(msg) from err
    if width < 1 or height < 1:
        msg = f"expected a size WxH of positive integers, got {text!r}"
        raise argparse.ArgumentTypeError(msg)
    return Size(width, height)


def seed_list(text: str) -> list[int]:
    """'3' -> [3]; '0-4' -> [0, 1, 2, 3, 4]; '0,4,7' -> [0, 4, 7]; parts combine ('0-2,9')."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            lo, _, hi = part.partition("-")
            seeds.extend(range(int(lo), int(hi) + 1) if hi else [int(lo)])
    except ValueError as err:
        msg = f"expected seeds like 3, 0-9 or 0,4,7, got {text!r}"
        raise argparse.ArgumentTypeError(msg) from err
    return seeds


def _number_list(text: str, kind: type, noun: str) -> tuple:
    """``text`` split at commas into ``kind`` values (empty parts skipped); at least one is needed."""
    try:
        values = tuple(kind(v) for v in text.split(",") if v.strip())
    except ValueError as err:
        msg = f"expected comma-separated {noun}s, got {text!r}"
        raise argparse.ArgumentTypeError(msg) from err
    if not values:
        msg = f"expected at least one {noun}, got {text!r}"
        raise argparse.ArgumentTypeError(msg)
    return values


def int_list(text: str) -> tuple[int, ...]:
    """'5,11,21' -> (5, 11, 21); empty parts are skipped, at least one number is needed."""
    return _number_list(text, int, "integer")


def float_list(text: str) -> tuple[float, ...]:
    """'1,0.5,2' -> (1.0, 0.5, 2.0); empty parts are skipped, at least one number is needed."""
    return _number_list(text, float, "number")


def name_list(text: str) -> tuple[str, ...]:
    """'naive,gating,drm' -> ('naive', 'gating', 'drm'); empty parts are skipped, at least one name is needed."""
    names = tuple(v.strip() for v in text.split(",") if v.strip())
    if not names:
        msg = f"expected comma-separated names, got {text!r}"
        raise argparse.ArgumentTypeError(msg)
    return names


def positive_int(text: str) -> int:
    """'3' -> 3; an integer >= 1."""
    try:
        value = int(text)
    except ValueError as err:
        msg = f"expected an integer >= 1, got {text!r}"
        raise argparse.ArgumentTypeError(msg) from err
    if value < 1:
        msg = f"expected an integer >= 1, got {text!r}"
        raise argparse.ArgumentTypeError(msg)
    return value


def knob(text: str) -> tuple[str, tuple[float, ...]]:
    """'projector.power=0.5,1,2' -> ('projector.power', (0.5, 1.0, 2.0)); the values may be empty (the
    library's ``Knob`` then says what it needs)."""
    name, sep, values = text.partition("=")
    try:
        candidates = tuple(float(v) for v in values.split(",") if v.strip())
    except ValueError as err:
        msg = f"expected NAME=V1,V2,... like projector.power=0.5,1,2, got {text!r}"
        raise argparse.ArgumentTypeError(msg) from err
    if not sep or not name.strip():
        msg = f"expected NAME=V1,V2,... like projector.power=0.5,1,2, got {text!r}"
        raise argparse.ArgumentTypeError(msg)
    return name.strip(), candidates
