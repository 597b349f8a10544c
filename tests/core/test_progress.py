"""locbench.progress: tqdm on a terminal, a plain line every 30 s otherwise, nothing when disabled."""

from __future__ import annotations

import io

import locbench.progress as progress
from locbench.progress import LineProgress, progress_bar, track


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_line_progress_writes_one_line_per_interval_and_one_at_the_end():
    stream, clock = io.StringIO(), Clock()
    with LineProgress(100, "icp full6", "scan", stream=stream, clock=clock) as bar:
        for _ in range(100):
            clock.now += 1.0  # 1 s per scan: lines at 30, 60, 90 s and at the end
            bar.update()
    lines = stream.getvalue().splitlines()
    assert len(lines) == 4
    assert lines[0] == "icp full6: 30/100 scan, 30 s, 1.0 scan/s"
    assert lines[-1].startswith("icp full6: 100/100 scan, 100 s")
    assert "\r" not in stream.getvalue() and max(len(line) for line in lines) < 80


def test_not_a_terminal_gives_line_progress_and_disabled_gives_nothing(monkeypatch, capsys):
    monkeypatch.setattr(progress, "stderr_is_terminal", lambda: False)
    assert isinstance(progress_bar(10, True, "x"), LineProgress)
    assert list(track(range(3), description="x")) == [0, 1, 2]
    err = capsys.readouterr().err
    assert err.startswith("x: 3/3 scan, 0 s") and err.count("\n") == 1
    assert list(track(range(3), enabled=False, description="quiet")) == [0, 1, 2]
    assert "quiet" not in capsys.readouterr().err


def test_a_terminal_gets_tqdm(monkeypatch):
    from tqdm import tqdm

    monkeypatch.setattr(progress, "stderr_is_terminal", lambda: True)
    bar = progress_bar(5, True, "x")
    try:
        assert isinstance(bar, tqdm)
    finally:
        bar.close()
