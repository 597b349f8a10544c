"""Frame execution: reset, untimed warm-up calls, and one timed localize() call per query frame.

A localizer sees a query sequence only through `query_view` (name, length, timestamps,
environment: no poses, no file paths, no scans) and each scan only as a `PointCloud` (points and
timestamp). Every call into the plugin runs under the frame deadline."""

from __future__ import annotations

import logging
import time
from typing import Any, Callable

import numpy as np

from locbench.errors import FrameTimeoutError, LocalizerError, LocbenchError, MethodAbortedError
from locbench.protocols import Localizer
from locbench.results import FrameRecord
from locbench.runner.deadline import Deadline, DeadlineExceeded
from locbench.types import PointCloud, Pose, Sequence, pose_problem

log = logging.getLogger("locbench.runner")


def _sealed_points(j: int) -> np.ndarray:
    raise LocalizerError("a query sequence's scans are handed to localize() one at a time; "
                         "reset() gets the sequence without scans, poses or file paths")


def query_view(sequence: Sequence) -> Sequence:
    """What reset() may see of a query sequence: its name, frames' timestamps and environment.

    No poses, no per-frame file paths, no metadata but the environment, and no scan loader (the
    frames' scans come one at a time through localize())."""
    timestamps = np.array(sequence.frame_timestamps, dtype=np.float64)
    return Sequence(sequence.name, None, timestamps, _sealed_points,
                    {"environment": sequence.environment}, None, None)


def frame_deadline(seconds: float | None) -> Deadline:
    """The per-frame deadline: installed once per sequence, armed around each call."""
    return Deadline(seconds, "the frame", "frame_timeout_s", FrameTimeoutError, armed=False)


def _guarded(call: Callable[[], Any], deadline: Deadline) -> Any:
    """Run one plugin call under the armed deadline; SystemExit becomes MethodAbortedError."""
    try:
        deadline.arm()
        try:
            return call()
        finally:
            deadline.disarm()
    except DeadlineExceeded:
        raise FrameTimeoutError(deadline.message()) from None
    except SystemExit as exc:
        raise MethodAbortedError(f"the method called sys.exit({exc.code!r})") from None


def localize_frame(localizer: Localizer, cloud: PointCloud,
                   deadline: Deadline) -> tuple[np.ndarray | None, str, float, float]:
    """Run one timed localize() call. Returns (4x4 estimate or None, failure reason or '', wall ms,
    process CPU ms). CPU time counts every thread of the process and not time spent waiting for
    the CPU, so it is steadier than wall time on a loaded machine.

    Raises MethodAbortedError when the method exits the process (SystemExit): the whole method
    fails, not the frame."""
    pose = None
    elapsed = cpu = float("nan")
    try:
        deadline.arm()
        cpu_start = time.process_time()
        start = time.perf_counter()
        try:
            pose = localizer.localize(cloud)
        finally:
            elapsed = (time.perf_counter() - start) * 1000.0
            cpu = (time.process_time() - cpu_start) * 1000.0
            deadline.disarm()
    except DeadlineExceeded:
        return None, f"timeout: {deadline.message()}", elapsed, cpu
    except SystemExit as exc:
        raise MethodAbortedError(f"localize() called sys.exit({exc.code!r})") from None
    except LocbenchError as exc:
        return None, f"{type(exc).__name__}: {exc}", elapsed, cpu
    except Exception as exc:  # a bug in a localizer fails this frame, not the run
        return None, f"crash: {type(exc).__name__}: {exc}", elapsed, cpu
    if not isinstance(pose, Pose):
        return None, f"invalid pose: localize returned {type(pose).__name__}, not Pose", elapsed, cpu
    problem = pose_problem(pose.matrix)
    if problem:
        return None, f"invalid pose: {problem}", elapsed, cpu
    return np.array(pose.matrix), "", elapsed, cpu


def truncate(seq: Sequence, max_frames: int | None) -> Sequence:
    """The first `max_frames` frames, consecutive, so sequential methods (odometry, tracking) see
    the sensor rate they are built for; every method gets the same frames."""
    if max_frames is None or len(seq) <= max_frames:
        return seq
    return seq.subset(np.arange(max_frames))


def warm_up(localizer: Localizer, sequence: Sequence, frames: int, *, timeout_s: float | None) -> None:
    """Untimed localize() calls on the first frames (JIT, caches, lazy imports), each under the
    frame deadline. Their errors are ignored; a timeout raises FrameTimeoutError (a localizer that
    hangs here would hang on every frame) and SystemExit raises MethodAbortedError."""
    if frames <= 0 or len(sequence) == 0:
        return
    deadline = frame_deadline(timeout_s)
    with deadline:
        _guarded(lambda: localizer.reset(query_view(sequence)), deadline)
        for i in range(min(frames, len(sequence))):
            try:
                cloud = sequence[i].cloud
            except LocbenchError:
                continue
            try:
                _guarded(lambda: localizer.localize(cloud), deadline)
            except (FrameTimeoutError, MethodAbortedError) as exc:
                raise type(exc)(f"warm-up call on frame {i}: {exc}") from None
            except Exception:
                pass


def run_sequence(localizer: Localizer, sequence: Sequence, *, timeout_s: float | None,
                 progress: bool = False, label: str = "",
                 on_frame: Callable[[], None] | None = None) -> tuple[list[FrameRecord], dict[str, Any]]:
    """Localize every frame of one query sequence; never raises for a single frame's failure
    (MethodAbortedError, when the method exits the process, ends the method)."""
    deadline = frame_deadline(timeout_s)
    gt = sequence.frame_poses if sequence.poses is not None else None
    iterator = range(len(sequence))
    if progress:
        from locbench.progress import track

        iterator = track(iterator, description=label or sequence.name)
    with deadline:
        _guarded(lambda: localizer.reset(query_view(sequence)), deadline)
        records = _localize_all(localizer, sequence, iterator, gt, deadline, on_frame)
        try:
            outputs = dict(_guarded(localizer.sequence_outputs, deadline))
        except MethodAbortedError:
            raise
        except Exception as exc:
            log.warning("sequence_outputs() of %s failed: %s", label, exc)
            outputs = {}
    return records, outputs


def _localize_all(localizer: Localizer, sequence: Sequence, iterator, gt: np.ndarray | None,
                  deadline: Deadline, on_frame) -> list[FrameRecord]:
    records: list[FrameRecord] = []
    for i in iterator:
        if on_frame is not None:
            on_frame()
        timestamp = float(sequence.frame_timestamps[i])
        frame_index = int(sequence.indices[i])
        try:
            frame = sequence[i]
        except Exception as exc:  # an unreadable scan fails this frame only, even when a reader has a bug
            what = str(exc) if isinstance(exc, LocbenchError) else (
                f"{sequence.source(i)} (sequence {sequence.name!r}, frame {frame_index}): unreadable "
                f"({type(exc).__name__}: {exc})")
            records.append(FrameRecord(frame_index, timestamp, "failed", f"bad input: {what}", float("nan"),
                                       None, gt[i] if gt is not None else None))
            continue
        est, reason, ms, cpu_ms = localize_frame(localizer, frame.cloud, deadline)
        diagnostics = _optional(lambda: dict(localizer.frame_diagnostics()), deadline, {})
        candidates = None
        cands = _optional(localizer.last_candidates, deadline, None)
        if cands:
            try:
                candidates = np.array([c.pose.matrix[:3, 3] for c in cands], dtype=np.float64)
            except Exception:
                candidates = None
        records.append(FrameRecord(frame_index, timestamp, "ok" if est is not None else "failed", reason, ms,
                                   est, gt[i] if gt is not None else None, diagnostics, candidates, cpu_ms))
    return records


def _optional(call: Callable[[], Any], deadline: Deadline, default: Any) -> Any:
    """An optional extra (diagnostics, candidates): its failure never fails the frame."""
    try:
        return _guarded(call, deadline)
    except MethodAbortedError:
        raise
    except Exception:
        return default
