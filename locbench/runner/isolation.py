"""Process isolation: one method in a fresh process, so a crash, a hang in native code or an early
exit cannot take the run down or go unnoticed, and the method's peak memory is its own.

The child touches a heartbeat file whose content is its phase (`start`, `fit`, `warmup`,
`frame`); the parent's watchdog kills a child that stays in `fit` longer than fit_timeout_s, or
makes no progress in `warmup`/`frame` for longer than frame_timeout_s (plus a grace). A child that
exits, with any code, before its method record says `ok` or `failed` is recorded as failed."""

from __future__ import annotations

import multiprocessing
import signal
import time
from pathlib import Path

from locbench.results import RunFolder

GRACE_S = 5.0  # on top of the deadlines: the child's own deadline should fire first
FINAL_STATUSES = ("ok", "failed")


class Heartbeat:
    """The child's side: `beat(phase)` writes the phase and refreshes the file's mtime."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._phase = ""

    def __call__(self, phase: str = "frame") -> None:
        if phase != self._phase:
            self.path.write_text(phase)
            self._phase = phase
        else:
            self.path.touch()


def _read_phase(path: Path) -> tuple[str, float] | None:
    try:
        return path.read_text().strip() or "start", path.stat().st_mtime
    except OSError:
        return None


def _die_with_parent() -> None:
    """Ask Linux to kill this process when its parent dies (PR_SET_PDEATHSIG), so an isolated
    method never outlives a killed run and races a later --resume. A no-op elsewhere."""
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _worker(config_json: str, method: str, seed: int | None, run_dir: str, resume: bool, progress: bool,
            heartbeat: str) -> None:
    """Child-process body: rebuild the registry and dataset, run the one method."""
    from locbench.plugins import load_plugins
    from locbench.runner.config import RunConfig
    from locbench.runner.run import prepare_dataset, run_method

    _die_with_parent()
    beat = Heartbeat(Path(heartbeat))
    beat("start")
    config = RunConfig.model_validate_json(config_json)
    registry = load_plugins().registry
    entry = {e.name: e for e in config.method_entries()}[method]
    dataset, queries = prepare_dataset(config, registry, progress=False)
    run_method(config, entry, dataset, queries, RunFolder(Path(run_dir)), registry=registry, resume=resume,
               progress=progress, say=lambda msg: print(msg, flush=True), beat=beat,
               isolated=True, seed=seed)


def run_isolated(config_json: str, method: str, seed: int | None, folder: RunFolder, *, resume: bool,
                 progress: bool, frame_timeout_s: float | None, fit_timeout_s: float | None) -> str | None:
    """Run one method (one seed unit of it) in a fresh process. Returns None when it finished (ok
    or failed by its own record), else the reason it was killed or died; the caller records that."""
    heartbeat = folder.heartbeat_path(method, seed)
    heartbeat.parent.mkdir(parents=True, exist_ok=True)
    heartbeat.unlink(missing_ok=True)
    ctx = multiprocessing.get_context("spawn")
    child = ctx.Process(target=_worker, name=f"locbench-{method}",
                        args=(config_json, method, seed, str(folder.root), resume, progress, str(heartbeat)))
    child.start()
    killed_for = None
    try:
        while child.is_alive():
            child.join(timeout=0.5)
            state = _read_phase(heartbeat)
            if state is None or not child.is_alive():
                continue
            phase, mtime = state
            limit = {"fit": fit_timeout_s, "warmup": frame_timeout_s, "frame": frame_timeout_s}.get(phase)
            stale = time.time() - mtime
            if limit and stale > limit + GRACE_S:
                what = "fit()" if phase == "fit" else ("a warm-up call" if phase == "warmup" else "a frame")
                option = "fit_timeout_s" if phase == "fit" else "frame_timeout_s"
                killed_for = f"{what} made no progress for {stale:.0f} s ({option} {limit:g}); process killed"
                child.kill()
                child.join()
    except KeyboardInterrupt:
        child.kill()
        child.join()
        raise
    finally:
        heartbeat.unlink(missing_ok=True)
    if killed_for is not None:
        return killed_for
    record = folder.read_method(method, seed) or {}
    status = record.get("status")
    code = child.exitcode
    if code == 0 and status in FINAL_STATUSES:
        return None
    if code is not None and code < 0:
        return f"process died with signal {signal.Signals(-code).name}"
    return (f"process exited with code {code} before the method finished "
            f"(its record says {status or 'nothing'!s})")
