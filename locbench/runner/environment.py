"""Facts about the machine and the code a run measured with: threads, peak memory, git SHA, CPU,
versions. Written to manifest.json."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path

import locbench
from locbench.runner.config import RunConfig


def apply_threads(threads: int | None) -> int:
    """Fix the thread count of numeric libraries; returns the count in force."""
    n = threads or os.cpu_count() or 1
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, str(n)) if threads is None else os.environ.__setitem__(var, str(n))
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(n)
    return n


def reset_peak_rss() -> bool:
    """Reset the kernel's peak-RSS mark of this process (Linux); False where unsupported."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def peak_rss_bytes() -> int:
    """Peak resident memory of this process since the last reset (bytes)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    import resource

    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


def git_sha() -> str | None:
    here = Path(__file__).resolve().parents[2]
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5)
        if out.returncode == 0:
            dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                                   capture_output=True, text=True, timeout=5).stdout.strip()
            return out.stdout.strip() + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return None


def _version(dist: str) -> str | None:
    import importlib.metadata

    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def build_manifest(config: RunConfig, threads: int, plugins: list | None = None) -> dict:
    versions = {name: _version(dist) for name, dist in (
        ("locbench", "locbench"), ("numpy", "numpy"), ("torch", "torch"), ("open3d", "open3d-cpu"),
        ("kiss-icp", "kiss-icp"), ("gtsam", "gtsam"), ("small_gicp", "small-gicp"), ("scipy", "scipy"),
        ("scikit-learn", "scikit-learn"), ("pluggy", "pluggy"))}
    if versions["open3d"] is None:
        versions["open3d"] = _version("open3d")
    manifest = {
        "locbench_version": locbench.__version__,
        "git_sha": git_sha(),
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu": cpu_name(),
        "cpu_count": os.cpu_count(),
        "threads": threads,
        "seed": config.seed,
        "seeds": list(config.seeds) if getattr(config, "seeds", None) else [config.seed],
        "versions": versions,
        "plugins": [{"name": p.name, "source": p.source, "distribution": p.distribution, "version": p.version,
                     "localizers": p.localizers} for p in (plugins or [])],
    }
    from locbench.runner.calibration import calibration_workload

    manifest["calibration"] = calibration_workload()
    return manifest


def versions_now() -> dict:
    """What a resume records: when, at which commit, with which locbench."""
    return {"time": datetime.now(timezone.utc).isoformat(timespec="seconds"), "git_sha": git_sha(),
            "locbench_version": locbench.__version__, "python": platform.python_version()}
