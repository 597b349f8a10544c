"""A fixed numpy workload timed at run start, so latencies of two runs can be compared on a
noisy, shared machine: `compare` divides each run's median latency by its calibration time.

The runner records `manifest.json["calibration"] = calibration_workload()`.
"""

from __future__ import annotations

import time

import numpy as np

CALIBRATION_WORKLOAD = "numpy-mix-v2"  # change the name whenever the workload changes


def workload_once() -> float:
    """One pass of the fixed workload (matrix products, a sort, pairwise distances, elementwise
    maths: the kinds of work localizers do); returns a checksum so nothing is optimised away."""
    rng = np.random.default_rng(12345)
    a = rng.standard_normal((192, 192))
    for _ in range(3):
        a = a @ a.T
        a /= np.abs(a).max()
    values = np.sort(rng.random(100_000))
    points = rng.standard_normal((300, 3))
    distances = np.sqrt(((points[:, None, :] - points[None, :, :]) ** 2).sum(-1))
    waves = np.sin(np.linspace(0.0, 50.0, 200_000)) ** 2
    return float(a.sum() + values[::1000].sum() + distances.min(axis=1).sum() + waves.sum())


def calibration_workload(repeats: int = 5, budget_s: float = 0.4) -> dict:
    """Time up to `repeats` passes after one warm-up, stopping early once `budget_s` has been
    spent (about 0.1 s on an idle 2-core machine; the budget keeps it under 0.5 s under load).

    "seconds" is the fastest pass: for a fixed workload the minimum tracks the machine's speed
    and is steadier than the median under contention (seen here on 2 shared cores at load ~5:
    medians 22-43 ms, minima 13-21 ms over three calls). Returns {"workload", "seconds", "median_seconds", "repeats"}."""
    began = time.perf_counter()
    workload_once()
    times: list[float] = []
    for _ in range(max(1, repeats)):
        start = time.perf_counter()
        workload_once()
        times.append(time.perf_counter() - start)
        if time.perf_counter() - began + times[-1] > budget_s:
            break
    return {"workload": CALIBRATION_WORKLOAD, "seconds": float(min(times)),
            "median_seconds": float(np.median(times)), "repeats": len(times)}


measure_calibration = calibration_workload
