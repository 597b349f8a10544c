"""Deadlines for plugin code: fit() under fit_timeout_s, localize() and warm-up calls under
frame_timeout_s.

SIGALRM raises `DeadlineExceeded` in the main thread. It derives from BaseException, so a plugin's
`except Exception` (a retry loop, say) cannot swallow it, and the alarm repeats every
`REPEAT_S` until the call returns, so even `except BaseException` gets it again. Native code that
never returns to the interpreter is out of reach here: process isolation's watchdog kills it.
Without SIGALRM, off the main thread or with seconds=None, a deadline is a no-op.
"""

from __future__ import annotations

import signal
import threading

from locbench.errors import LocbenchError

REPEAT_S = 0.5


class DeadlineExceeded(BaseException):
    """Raised by the alarm inside the guarded call; turned into a LocbenchError by the guard."""


def _can_alarm() -> bool:
    return hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()


class Deadline:
    """`with Deadline(seconds, 'fit()', 'fit_timeout_s', FitTimeoutError): ...` raises the error
    type when the block runs longer than `seconds`. `arm()`/`disarm()` re-use one installed handler
    for many short calls (one frame each)."""

    def __init__(self, seconds: float | None, what: str, option: str,
                 error: type[LocbenchError] | None = None, *, armed: bool = True):
        from locbench.errors import FitTimeoutError

        self.seconds = seconds
        self.what = what
        self.option = option
        self.error = error or FitTimeoutError
        self.active = bool(seconds) and _can_alarm()
        self._armed_on_enter = armed
        self._previous = None

    def message(self) -> str:
        return f"{self.what} exceeded {self.option} = {self.seconds:g} s"

    def _on_alarm(self, signum, frame):
        raise DeadlineExceeded(self.message())

    def __enter__(self) -> Deadline:
        if self.active:
            self._previous = signal.signal(signal.SIGALRM, self._on_alarm)
            if self._armed_on_enter:
                self.arm()
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if self.active:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, self._previous)
        if exc_type is not None and issubclass(exc_type, DeadlineExceeded):
            raise self.error(self.message()) from None
        return False

    def arm(self) -> None:
        if self.active:
            signal.setitimer(signal.ITIMER_REAL, self.seconds, REPEAT_S)

    def disarm(self) -> None:
        if self.active:
            signal.setitimer(signal.ITIMER_REAL, 0)
