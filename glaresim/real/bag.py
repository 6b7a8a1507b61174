"""A thin streaming wrapper over ``rosbags`` (ROS 1 ``.bag``, ROS 2 ``.db3``/``.mcap``/bag folders).

It opens a recording with ``rosbags.highlevel.AnyReader`` (types from the bag's own message definitions,
else the ROS 1 Noetic / ROS 2 Humble type stores), deserialises messages topic by topic in time order, and
turns every rosbags or decoding failure into ``ReaderError`` naming the file, the topic and the message
index. Timestamps are integer nanoseconds, as rosbags gives them.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag1 import ReaderError as Rosbag1ReaderError
from rosbags.rosbag2 import ReaderError as Rosbag2ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from glaresim.errors import ReaderError
from glaresim.real.base import OpenCloseSource

__all__ = ["BagFile", "BagMessage"]

_ROSBAGS_ERRORS: tuple[type[BaseException], ...] = (
    AnyReaderError,
    Rosbag1ReaderError,
    Rosbag2ReaderError,
    SerdeError,
    ValueError,
    KeyError,
    IndexError,
    TypeError,
    struct.error,
    EOFError,
    OSError,
    AssertionError,  # rosbags checks some record fields with assert (rosbag1/reader.py, messages())
)
"""What rosbags and the deserialisers raise on damaged input (a truncated chunk, a bad header field...)."""


def _describe(err: BaseException) -> str:
    text = str(err) or "a record does not match the bag's index"
    return f"{type(err).__name__}: {text}"


@dataclass(frozen=True)
class BagMessage:
    """One deserialised message.

    Attributes:
        topic: its topic.
        index: position of the message within its topic (0-based).
        time_ns: the bag's receive time, integer ns.
        msg: the deserialised message object.
    """

    topic: str
    index: int
    time_ns: int
    msg: Any


class BagFile(OpenCloseSource):
    """A ROS 1 or ROS 2 recording opened for streaming; a context manager.

    Args:
        path: a ``.bag`` file, a ``.db3`` or ``.mcap`` file, or a rosbag2 folder (with metadata.yaml).
        extra_types: message definitions (``.msg`` text by type name, e.g.
            ``{"realsense2_camera_msgs/msg/Extrinsics": "float64[9] rotation\\nfloat64[3] translation"}``)
            registered when the bag does not define those types itself.
    """

    def __init__(self, path: str | Path, *, extra_types: dict[str, str] | None = None) -> None:
        self.path = Path(path)
        self.extra_types = dict(extra_types or {})
        self._reader: AnyReader | None = None
        self._counts: dict[str, int] = {}

    def open(self) -> None:
        """Open the recording and read its index."""
        if not self.path.exists():
            msg = "Recording does not exist."
            raise ReaderError(msg, path=self.path)
        is_ros1 = self.path.suffix == ".bag"
        store = get_typestore(Stores.ROS1_NOETIC if is_ros1 else Stores.ROS2_HUMBLE)
        try:
            reader = AnyReader([self.path], default_typestore=store)
            reader.open()
        except _ROSBAGS_ERRORS as err:
            msg = f"Could not open the {'ROS 1' if is_ros1 else 'ROS 2'} bag ({_describe(err)})."
            raise ReaderError(msg, path=self.path) from err
        missing = {name: text for name, text in self.extra_types.items() if name not in reader.typestore.fielddefs}
        for name, text in missing.items():
            reader.typestore.register(get_types_from_msg(text, name))
        self._reader = reader

    def close(self) -> None:
        """Close the recording (safe to call twice)."""
        if self._reader is not None:
            self._reader.close()
            self._reader = None


    @property
    def reader(self) -> AnyReader:
        """The open rosbags reader."""
        if self._reader is None:
            msg = "Recording is not open (use it as a context manager)."
            raise ReaderError(msg, path=self.path)
        return self._reader

    @property
    def topics(self) -> dict[str, str]:
        """Topic name -> message type name (ROS 2 style, e.g. ``sensor_msgs/msg/Image``)."""
        return {c.topic: c.msgtype for c in self.reader.connections}

    def message_count(self, topic: str) -> int:
        """Number of messages on ``topic`` (0 when absent)."""
        return sum(c.msgcount for c in self.reader.connections if c.topic == topic)

    def messages(self, topics: Iterable[str]) -> Iterator[BagMessage]:
        """Deserialised messages of ``topics`` in bag-time order, streaming.

        Raises:
            ReaderError: a damaged chunk or a message that does not deserialise (names topic and index).
        """
        wanted = set(topics)
        conns = [c for c in self.reader.connections if c.topic in wanted]
        if not conns:
            return
        counts = dict.fromkeys(wanted, 0)
        stream = self.reader.messages(connections=conns)
        last_topic: str | None = None
        while True:
            try:
                item = next(stream, None)
            except _ROSBAGS_ERRORS as err:
                where = f" after message {counts[last_topic] - 1} of {last_topic!r}" if last_topic else ""
                msg = f"Could not read the bag{where} ({_describe(err)})."
                raise ReaderError(msg, path=self.path) from err
            if item is None:
                return
            conn, time_ns, raw = item
            index = counts[conn.topic]
            counts[conn.topic] = index + 1
            last_topic = conn.topic
            try:
                msg_obj = self.reader.deserialize(raw, conn.msgtype)
            except _ROSBAGS_ERRORS as err:
                msg = f"Could not deserialise {conn.msgtype} ({_describe(err)})."
                raise ReaderError(msg, path=self.path, key=conn.topic, frame=index) from err
            yield BagMessage(conn.topic, index, int(time_ns), msg_obj)

    def first(self, topic: str) -> BagMessage | None:
        """The first message of ``topic``, or None when the topic is absent or empty."""
        for message in self.messages([topic]):
            return message
        return None

    def all(self, topics: Iterable[str]) -> list[BagMessage]:
        """Every message of ``topics`` (for small static topics: info, options, transforms)."""
        return list(self.messages(topics))
