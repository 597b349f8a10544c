"""Typed errors of the pointloc package (the locbench adapter maps them onto locbench's errors)."""

from __future__ import annotations


class PointLocError(Exception):
    """Base class of the errors pointloc raises on purpose."""


class PointLocConfigError(PointLocError, ValueError):
    """A configuration value is invalid or inconsistent (e.g. more SA centres than points)."""


class PointLocInputError(PointLocError, ValueError):
    """An input scan or tensor is unusable (empty, non-finite, wrong shape)."""


class CheckpointError(PointLocError):
    """A checkpoint is missing, incomplete, or was written by an incompatible version."""
