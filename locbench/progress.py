"""Progress reporting that suits both a terminal and a CI log.

`progress_bar(total, enabled, description)` is the one helper: a tqdm bar when stderr is a
terminal; otherwise one plain line every `LINE_INTERVAL_S` seconds (and one at the end), so a
log never holds the thousands-of-characters lines that carriage-return redraws produce; nothing
when disabled. It is a context manager with `update(n)`, and `track(iterable, ...)` wraps an
iterable with it.
"""

from __future__ import annotations

import sys
import time
from typing import Iterable, Iterator, TextIO, TypeVar

LINE_INTERVAL_S = 30.0
T = TypeVar("T")


def stderr_is_terminal() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


class LineProgress:
    """Plain progress lines, at most one every `interval_s` seconds, plus a final one."""

    def __init__(self, total: int | None, description: str, unit: str = "it", *,
                 interval_s: float = LINE_INTERVAL_S, stream: TextIO | None = None, clock=time.monotonic):
        self.total, self.description, self.unit = total, description, unit
        self.interval_s, self.stream, self.clock = interval_s, stream, clock
        self.count = 0
        self.start = clock()
        self.last = self.start
        self.closed = False

    def _line(self) -> str:
        elapsed = self.clock() - self.start
        rate = f", {self.count / elapsed:.1f} {self.unit}/s" if elapsed > 0 else ""
        of = f"/{self.total}" if self.total is not None else ""
        return f"{self.description}: {self.count}{of} {self.unit}, {elapsed:.0f} s{rate}"

    def _write(self) -> None:
        stream = self.stream or sys.stderr
        print(self._line(), file=stream, flush=True)

    def update(self, n: int = 1) -> None:
        self.count += n
        now = self.clock()
        if now - self.last >= self.interval_s:
            self.last = now
            self._write()

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._write()

    def __enter__(self) -> "LineProgress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _NoProgress:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self) -> "_NoProgress":
        return self

    def __exit__(self, *exc) -> None:
        pass


def progress_bar(total: int | None, enabled: bool, description: str, unit: str = "scan"):
    """A progress reporter with `update(n)` and `close()`, usable as a context manager."""
    if not enabled:
        return _NoProgress()
    if stderr_is_terminal():
        from tqdm import tqdm

        return tqdm(total=total, desc=description, unit=unit, leave=False, file=sys.stderr)
    return LineProgress(total, description, unit)


def track(iterable: Iterable[T], *, total: int | None = None, enabled: bool = True, description: str = "",
          unit: str = "scan") -> Iterator[T]:
    """Iterate `iterable`, reporting progress through `progress_bar`."""
    if total is None and hasattr(iterable, "__len__"):
        total = len(iterable)  # type: ignore[arg-type]
    with progress_bar(total, enabled, description, unit) as bar:
        for item in iterable:
            yield item
            bar.update(1)
