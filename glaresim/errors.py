"""One root error for glaresim, with subclasses that say where the problem is.

Every error carries the location it is about as attributes (``path``, ``key``, ``frame``) and puts them
in its message, so a user sees the file and the problem at once.
"""

from __future__ import annotations

from pathlib import Path

__all__ = [
    "ConfigError",
    "DatasetError",
    "GlaresimError",
    "ModelError",
    "ReaderError",
    "RenderError",
    "SceneError",
]


class GlaresimError(Exception):
    """Root of every error glaresim raises on purpose.

    Args:
        msg: what is wrong, as a full sentence.
        path: the file or folder concerned, if any.
        key: the config key, topic or channel concerned, if any.
        frame: the frame index or id concerned, if any.
    """

    def __init__(
        self,
        msg: str,
        *,
        path: str | Path | None = None,
        key: str | None = None,
        frame: int | str | None = None,
    ) -> None:
        self.path = Path(path) if path is not None else None
        self.key = key
        self.frame = frame
        where = []
        if self.path is not None:
            where.append(str(self.path))
        if key is not None:
            where.append(f"key {key!r}")
        if frame is not None:
            where.append(f"frame {frame}")
        self.msg = msg
        super().__init__(f"{': '.join(where)}: {msg}" if where else msg)


class ConfigError(GlaresimError, ValueError):
    """A config value, preset file or spec key is missing, unknown or malformed.

    Also a ``ValueError``: the config dataclasses raised plain ValueErrors before, and callers that catch
    those keep working.
    """


class SceneError(ConfigError):
    """A scene spec cannot be loaded or built."""


class RenderError(GlaresimError):
    """Mitsuba could not be set up or a render failed."""


class ReaderError(GlaresimError):
    """A recording or frame file cannot be read (truncated, wrong encoding, missing topic...)."""


class DatasetError(GlaresimError):
    """A dataset directory, manifest or frame file is missing, corrupt or inconsistent."""


class ModelError(GlaresimError):
    """A DRM weight file is missing, corrupt or does not fit the model."""
