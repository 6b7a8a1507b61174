"""glaresim.progress: the one progress reporter (lines, pace, ETA) behind jobs, DRM training and the pipeline."""

from __future__ import annotations

import math

import pytest

from glaresim import progress as progress_mod
from glaresim.progress import Progress


@pytest.fixture
def clock(monkeypatch: pytest.MonkeyPatch) -> list[float]:
    now = [100.0]
    monkeypatch.setattr(progress_mod.time, "monotonic", lambda: now[0])
    return now


def test_lines_every_nth_item_and_the_last(clock: list[float]) -> None:
    lines: list[str] = []
    p = Progress(5, mode="log", log=lines.append, every=2, unit="step")
    for _ in range(5):
        clock[0] += 1.0
        p.update()
    assert lines == ["2/5 step, ETA 3 s", "4/5 step, ETA 1 s", "5/5 step"]


def test_interval_throttles_lines_but_not_the_last(clock: list[float]) -> None:
    lines: list[str] = []
    p = Progress(4, mode="log", log=lines.append, interval_s=10.0, describe=lambda q, _: f"{q.done}")
    for _ in range(4):
        clock[0] += 4.0
        p.update()
    assert lines == ["3", "4"]  # 12 s after the start; then the last


def test_pace_ignores_items_done_before_and_reused(clock: list[float]) -> None:
    p = Progress(10, done=4, mode="off")
    assert math.isnan(p.eta_s()) and p.rate() == 0.0
    p.start_item()
    clock[0] += 2.0
    p.update()
    p.start_item()
    p.update(reused=True)
    assert (p.done, p.computed) == (6, 1)
    assert p.rate() == pytest.approx(0.5)
    assert p.eta_s() == pytest.approx(8.0)  # 2 s per computed item, 4 left


def test_pipeline_stage_lines(clock: list[float]) -> None:
    from pipeline.stages import Progress as StageProgress

    lines: list[str] = []
    p = StageProgress("nav", 3, lines.append)
    for label, reused in (("a", False), ("b", True), ("c", False)):
        p.start_item()
        clock[0] += 0.0 if reused else 3.0
        p.finish_item(label, reused)
    assert lines == ["[nav] 1/3 a (3.0 s, ETA 6 s)", "[nav] 2/3 b (cached, ETA 3 s)", "[nav] 3/3 c (3.0 s)"]


def test_off_and_none_report_nothing(clock: list[float]) -> None:
    lines: list[str] = []
    for mode in ("off", "none"):
        p = Progress(1, mode=mode, log=lines.append)
        p.update()
        p.close()
    assert lines == []
