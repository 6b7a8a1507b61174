"""Context-manager plumbing shared by the recording readers."""

from __future__ import annotations

from types import TracebackType
from typing import TYPE_CHECKING, TypeVar

if TYPE_CHECKING:
    from glaresim.real.bag import BagFile

__all__ = ["BagBackedSource", "OpenCloseSource"]

_S = TypeVar("_S", bound="OpenCloseSource")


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
    """A reader over ``self._bag`` (a BagFile) that reads the recording's static information on open."""

    _bag: BagFile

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
