"""Streaming nearest-in-time pairing of a primary stream (depth) with secondary streams (colour, IR).

Recordings interleave streams that are captured at different instants. For every primary item we pick,
per secondary stream, the item whose stamp is nearest within a tolerance (an item may serve several
primaries, as librealsense's syncer does). Memory stays constant: a primary waits only until each
secondary has an item at or after its stamp, or until the stream's clock has passed it by more than the
tolerance (nothing nearer can come then).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from glaresim.errors import ConfigError

__all__ = ["Stamped", "pair_nearest"]

_RECENT = 3
"""Secondary items kept per stream: the last before a waiting primary and the first after (plus one spare
for receive-order jitter)."""


@dataclass(frozen=True)
class Stamped:
    """An item of a stream with its capture stamp.

    Attributes:
        stream: the stream name (e.g. 'depth', 'rgb').
        stamp_ns: capture time, integer ns.
        payload: anything (a decoded message).
    """

    stream: str
    stamp_ns: int
    payload: Any


def pair_nearest(
    items: Iterable[Stamped], primary: str, secondaries: Sequence[str], tolerance_ns: int
) -> Iterator[tuple[Stamped, dict[str, Stamped | None]]]:
    """Pair each primary item with the nearest item of every secondary stream.

    Args:
        items: all streams interleaved, roughly in time order.
        primary: name of the stream whose items are yielded.
        secondaries: names of the streams to pair with it.
        tolerance_ns: largest |stamp difference| accepted, ns; beyond it the pair is None.
    Yields:
        (primary item, {secondary name: nearest item or None}) in the order primaries arrive.
    """
    if tolerance_ns < 0:
        msg = f"tolerance_ns must be >= 0, got {tolerance_ns}"
        raise ConfigError(msg, key="tolerance_ns")
    recent: dict[str, deque[Stamped]] = {name: deque(maxlen=_RECENT) for name in secondaries}
    latest: dict[str, int | None] = dict.fromkeys(secondaries)
    pending: deque[Stamped] = deque()
    now: int | None = None

    def ready(item: Stamped) -> bool:
        for name in secondaries:
            seen = latest[name]
            caught_up = seen is not None and seen >= item.stamp_ns
            passed = now is not None and now > item.stamp_ns + tolerance_ns
            if not (caught_up or passed):
                return False
        return True

    def resolve(item: Stamped) -> tuple[Stamped, dict[str, Stamped | None]]:
        matches: dict[str, Stamped | None] = {}
        for name in secondaries:
            best = min(recent[name], key=lambda s: abs(s.stamp_ns - item.stamp_ns), default=None)
            ok = best is not None and abs(best.stamp_ns - item.stamp_ns) <= tolerance_ns
            matches[name] = best if ok else None
        return item, matches

    for item in items:
        now = item.stamp_ns if now is None else max(now, item.stamp_ns)
        if item.stream == primary:
            pending.append(item)
        elif item.stream in recent:
            recent[item.stream].append(item)
            seen = latest[item.stream]
            latest[item.stream] = item.stamp_ns if seen is None else max(seen, item.stamp_ns)
        else:
            continue
        while pending and ready(pending[0]):
            yield resolve(pending.popleft())
    while pending:
        yield resolve(pending.popleft())
