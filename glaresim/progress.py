"""One progress reporter for long loops (dataset rendering, DRM training, the pipeline's stages).

``Progress`` counts items toward a total and shows them as a tqdm bar on a terminal, as lines handed to a
``log`` callable, or not at all; the ETA is the mean pace of the items computed in this run (items that
were already done or reused from a cache do not count) times the items left. Callers say what a line
reads (``describe``); library code never prints: lines go to ``log`` (e.g. ``logger.info``).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

__all__ = ["MODES", "Progress"]

MODES = ("auto", "bar", "tqdm", "log", "off", "none")
"""'auto': a bar when stderr is a terminal, else lines; 'bar' (= 'tqdm'); 'log'; 'off' (= 'none')."""


class Progress:
    """Counts ``total`` items, ``done`` of them finished before this run, and reports them.

    Args:
        total: items in all.
        done: items already finished (a resumed job); they count toward ``done``, not toward the pace.
        mode: one of :data:`MODES`; an unknown mode reports nothing.
        log: receives each line (None: no lines, a bar only where ``mode`` asks for one).
        describe: ``(progress, label) -> str``, the text of a line (default ``'done/total unit, ETA'``).
        every: a line every ``every``-th item at most, and always after the last.
        interval_s: a line at most every ``interval_s`` seconds, and always after the last.
        unit, desc: the bar's unit and title.
    """

    def __init__(self, total: int, *, done: int = 0, mode: str = "log", log: Callable[[str], None] | None = None,
                 describe: Callable[[Progress, str], str] | None = None, every: int = 1, interval_s: float = 0.0,
                 unit: str = "item", desc: str | None = None) -> None:
        if mode == "auto":
            mode = "bar" if sys.stderr.isatty() else "log"
        self.mode = {"tqdm": "bar", "none": "off"}.get(mode, mode)
        self.total, self.done = int(total), int(done)
        self.computed = 0
        self.busy_s = 0.0
        self.item_s = 0.0
        """Seconds of the last item (0 for a reused one)."""
        self.reused = False
        """Whether the last item was reused."""
        self.log, self.every, self.interval_s = log, max(1, int(every)), float(interval_s)
        self.describe = describe or _default_line
        self.unit = unit
        self._t0 = self._item_t0 = self._last_line = time.monotonic()
        self._timed_items = False
        self.bar: Any = None
        if self.mode == "bar":
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, initial=self.done, desc=desc, unit=unit, dynamic_ncols=True)

    def start_item(self) -> None:
        """Mark the start of an item: the pace then counts item times, not the time since the start."""
        self._timed_items = True
        self._item_t0 = time.monotonic()

    def update(self, n: int = 1, *, reused: bool = False, label: str = "", postfix: dict | None = None) -> None:
        """``n`` more items finished (``reused``: from a cache, not counted in the pace); maybe report."""
        now = time.monotonic()
        self.done += n
        self.item_s = 0.0 if reused else now - self._item_t0
        self.reused = reused
        if not reused:
            self.computed += n
            self.busy_s = self.busy_s + self.item_s if self._timed_items else now - self._t0
        if self.bar is not None:
            self.bar.update(n)
            if postfix:
                self.bar.set_postfix(**postfix)
            return
        if self.mode != "log" or self.log is None:
            return
        last = self.done >= self.total
        if last or (self.done % self.every == 0 and now - self._last_line >= self.interval_s):
            self._last_line = now
            self.log(self.describe(self, label))

    def rate(self) -> float:
        """Computed items per second of this run (0 before the first)."""
        return self.computed / self.busy_s if self.computed and self.busy_s > 0 else 0.0

    def eta_s(self) -> float:
        """Seconds left at the mean pace of the computed items (NaN before the first)."""
        if not self.computed:
            return float("nan")
        return self.busy_s / self.computed * (self.total - self.done)

    def close(self) -> None:
        """Close the bar, if any."""
        if self.bar is not None:
            self.bar.close()


def _default_line(p: Progress, label: str) -> str:
    eta = f", ETA {p.eta_s():.0f} s" if p.computed and p.done < p.total else ""
    return f"{p.done}/{p.total} {p.unit}{' ' + label if label else ''}{eta}"
