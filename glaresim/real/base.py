"""Context-manager plumbing shared by the recording readers."""

from __future__ import annotations

from collections.abc import Iterator
from types import TracebackType
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from glaresim.errors import ConfigError
from glaresim.frame import check_pose
from glaresim.real.messages import stamp_ns

if TYPE_CHECKING:
    from glaresim.frame import Frame
    from glaresim.real.bag import BagFile, BagMessage

__all__ = ["BagBackedSource", "OpenCloseSource", "extrinsics_option"]

_S = TypeVar("_S", bound="OpenCloseSource")


def extrinsics_option(T_color_from_depth: np.ndarray | None) -> np.ndarray | None:
    """A reader's ``T_color_from_depth`` option checked as a rigid (4, 4) transform (None: from the recording).

    Raises:
        ConfigError: not a rigid transform (key 'T_color_from_depth'), not mistaken for a bad pose in the file.
    """
    if T_color_from_depth is None:
        return None
    try:
        return check_pose(T_color_from_depth, "T_color_from_depth")
    except ValueError as err:
        raise ConfigError(str(err), key="T_color_from_depth") from err


class OpenCloseSource:
    """``with source:`` calls ``open()`` on entry and ``close()`` on exit."""

    def open(self) -> None:
        """Acquire what the reader needs (subclasses)."""

    def close(self) -> None:
        """Release it (subclasses)."""

    def __enter__(self: _S) -> _S:
        self.open()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


class BagBackedSource(OpenCloseSource):
    """A reader over ``self._bag`` (a BagFile) that reads the recording's static information on open.

    Subclasses set ``stamp`` ('header': message header stamps, falling back to the bag's receive time;
    anything else: receive time) and implement ``frames()`` and ``_read_static()``.
    """

    _bag: BagFile
    stamp: str

    def open(self) -> None:
        """Open the bag and read its static information; the bag is closed again if that fails."""
        self._bag.open()
        try:
            self._read_static()
        except BaseException:  # re-raised: only makes sure the file handle is not leaked
            self._bag.close()
            raise

    def close(self) -> None:
        """Close the bag."""
        self._bag.close()

    def _read_static(self) -> None:
        raise NotImplementedError

    def frames(self) -> Iterator[Frame]:
        raise NotImplementedError

    def __iter__(self) -> Iterator[Frame]:
        return self.frames()

    def _stamp_ns(self, message: BagMessage) -> int:
        """Integer-ns timestamp of a message (see ``stamp``)."""
        header = getattr(message.msg, "header", None)
        if self.stamp == "header" and header is not None:
            ns = stamp_ns(header.stamp)
            if ns > 0:
                return ns
        return message.time_ns
