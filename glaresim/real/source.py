"""The ``FrameSource`` protocol every real reader follows, and format detection.

A frame source is a context manager: ``open`` reads the recording's static information (topics,
intrinsics, units, extrinsics), iterating yields ``Frame`` objects one at a time (constant memory), and
``close`` releases the file. Backends are picked from ``READERS`` by the format ``detect_format`` finds,
the way rosbags picks its storage plugins.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from pathlib import Path
from types import TracebackType
from typing import Any, Protocol, runtime_checkable

from rosbags.rosbag1 import Reader as Rosbag1Reader
from rosbags.rosbag1 import ReaderError as Rosbag1ReaderError

from glaresim.errors import ReaderError
from glaresim.frame import Frame
from glaresim.real.folders import ClearGraspReader, TumFolderReader, is_cleargrasp_folder, is_tum_folder
from glaresim.real.ros import RosBagReader
from glaresim.real.rsbag import RealSenseBagReader, is_realsense_bag

__all__ = ["READERS", "FrameSource", "detect_format", "open_recording"]


@runtime_checkable
class FrameSource(Protocol):
    """What every real reader offers."""

    path: Path
    format_name: str

    def open(self) -> None:
        """Open the recording and read its static information."""

    def close(self) -> None:
        """Release the recording."""

    def __enter__(self) -> Any:
        """``open`` and return self."""

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        """``close``."""

    def __iter__(self) -> Iterator[Frame]:
        """The frames in recording order, streaming."""

    def __len__(self) -> int:
        """Number of depth frames."""


READERS: Mapping[str, type[Any]] = {
    "cleargrasp": ClearGraspReader,
    "realsense-bag": RealSenseBagReader,
    "ros1": RosBagReader,
    "ros2": RosBagReader,
    "tum": TumFolderReader,
}
"""Format name -> reader class (all follow ``FrameSource``; keyword options go to the constructor)."""

_ROSBAG1_MAGIC = b"#ROSBAG V2.0\n"


def detect_format(path: str | Path) -> str:
    """The format of a recording: a key of ``READERS``.

    ``.bag`` files are 'realsense-bag' when their topics follow librealsense's layout, else 'ros1';
    ``.db3``/``.mcap`` files and folders with ``metadata.yaml`` are 'ros2'; folders with ``depth.txt``
    are 'tum'; folders of ``*-transparent-depth-img.exr`` are 'cleargrasp'.

    Raises:
        ReaderError: the path does not exist, or is none of these.
    """
    path = Path(path)
    if not path.exists():
        msg = "Recording does not exist."
        raise ReaderError(msg, path=path)
    if path.is_file():
        if path.suffix in (".db3", ".mcap"):
            return "ros2"
        if path.suffix == ".bag":
            with path.open("rb") as handle:
                magic = handle.read(len(_ROSBAG1_MAGIC))
            if magic != _ROSBAG1_MAGIC:
                msg = f"Not a rosbag v1 file: it starts with {magic[:13]!r}, expected {_ROSBAG1_MAGIC!r}."
                raise ReaderError(msg, path=path)
            try:
                with Rosbag1Reader(path) as bag:
                    topics = {c.topic: c.msgtype for c in bag.connections}
            except (Rosbag1ReaderError, ValueError, KeyError, OSError) as err:
                msg = f"Could not open the ROS 1 bag ({type(err).__name__}: {err})."
                raise ReaderError(msg, path=path) from err
            return "realsense-bag" if is_realsense_bag(topics) else "ros1"
        msg = f"Unrecognised recording file type {path.suffix!r} (expected .bag, .db3 or .mcap)."
        raise ReaderError(msg, path=path)
    if (path / "metadata.yaml").is_file():
        return "ros2"
    if is_tum_folder(path):
        return "tum"
    if is_cleargrasp_folder(path):
        return "cleargrasp"
    msg = (
        "Unrecognised recording folder (expected a rosbag2 folder with metadata.yaml, a TUM folder with "
        "depth.txt or a ClearGrasp folder of *-transparent-depth-img.exr)."
    )
    raise ReaderError(msg, path=path)


def open_recording(path: str | Path, *, format: str | None = None, **options: Any) -> FrameSource:
    """A reader for ``path``, not yet opened: use it as ``with open_recording(p) as source: ...``.

    Args:
        path: the recording (file or folder).
        format: a key of ``READERS``; None detects it (``detect_format``).
        options: keyword options of that reader (e.g. ``depth_topic=``, ``depth_factor=``).
    Raises:
        ReaderError: unknown format, or an option the reader does not take.
    """
    name = format if format is not None else detect_format(path)
    if name not in READERS:
        msg = f"Unknown recording format {name!r} (known: {', '.join(sorted(READERS))})."
        raise ReaderError(msg, path=path, key="format")
    try:
        return READERS[name](path, **options)
    except TypeError as err:
        msg = f"Bad option for the {name} reader: {err}."
        raise ReaderError(msg, path=path, key="options") from err
