"""One exception hierarchy for locbench.

Library code raises these; only the CLI turns them into one-line messages and exit codes.
Messages name the file, the frame and what is wrong, so a user can act without a traceback.
"""

from __future__ import annotations


class LocbenchError(Exception):
    """Base class of every error locbench raises on purpose."""


class ConfigError(LocbenchError):
    """A configuration file or value is invalid (unknown key, wrong type, bad range)."""


class DatasetError(LocbenchError):
    """A dataset file or folder is missing, malformed or inconsistent."""

    def __init__(self, message: str, *, path: object | None = None, frame: int | None = None,
                 line: int | None = None):
        where = []
        if path is not None:
            where.append(str(path))
        if line is not None:
            where.append(f"line {line}")
        if frame is not None:
            where.append(f"frame {frame}")
        self.path = path
        self.frame = frame
        self.line = line
        self.reason = message
        super().__init__(f"{', '.join(where)}: {message}" if where else message)


class PoseError(LocbenchError):
    """A pose is not a valid SE(3) transform (non-finite, non-orthonormal, bad shape)."""


class PluginError(LocbenchError):
    """A plugin failed to load, or two plugins registered the same name."""


class UnknownNameError(LocbenchError):
    """A method or dataset name that no plugin registered; the message lists the valid ones."""

    def __init__(self, kind: str, name: str, valid: list[str]):
        self.kind = kind
        self.name = name
        self.valid = sorted(valid)
        listing = ", ".join(self.valid) if self.valid else "(none registered)"
        super().__init__(f"unknown {kind} {name!r}; valid {kind}s: {listing}")


class LocalizerError(LocbenchError):
    """A localizer could not produce a pose for a frame (bad input, no convergence, not fitted)."""


class InvalidInputError(LocalizerError):
    """The point cloud handed to a localizer is unusable (empty, non-finite, wrong shape)."""


class FrameTimeoutError(LocalizerError):
    """A localizer exceeded the per-frame time limit (localize() or a warm-up call)."""


class FitTimeoutError(LocalizerError):
    """fit() exceeded the run's fit_timeout_s."""


class MethodAbortedError(LocbenchError):
    """A method ended its own run: called sys.exit() (or raised SystemExit) inside fit, reset or
    localize, or its isolated process exited before finishing."""


class ResultsError(LocbenchError):
    """A results folder or results.json is missing, corrupt or of an unknown schema version."""
