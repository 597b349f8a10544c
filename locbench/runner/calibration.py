"""A fixed numpy workload timed at run start, so latencies of two runs can be compared on a
noisy, shared machine: `compare` divides each run's median latency by its calibration time.

The runner records `manifest.json["calibration"] = calibration_workload()`.
"""

from __future__ import annotations

import time

import numpy as np

CALIBRATION_WORKLOAD = "numpy-mix-v3"  # change the name whenever the workload changes


def workload_once() -> float:
    """One pass of the fixed workload (matrix products, a sort, pairwise distances, elementwise
    maths: the kinds of work localizers do); returns a checksum so nothing is optimised away."""
    rng = np.random.default_rng(12345)
    a = rng.standard_normal((32, 48, 48))
    a = np.einsum("nij,njk->nik", a, a)  # small products without BLAS threads (their spin-waits
    # make a BLAS-threaded workload 20x slower on a loaded 2-core machine)
    values = np.sort(rng.random(100_000))
    points = rng.standard_normal((300, 3))
    distances = np.sqrt(((points[:, None, :] - points[None, :, :]) ** 2).sum(-1))
    waves = np.sin(np.linspace(0.0, 50.0, 200_000)) ** 2
    return float(a.sum() + values[::1000].sum() + distances.min(axis=1).sum() + waves.sum())


MIN_PASSES = 3


def calibration_workload(repeats: int = 7, budget_s: float = 0.4) -> dict:
    """Time up to `repeats` passes after one warm-up, stopping once `budget_s` is spent but never
    before MIN_PASSES passes (about 0.1 s on an idle 2-core machine; under heavy load the floor of
    3 passes can take longer than the budget).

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
        if len(times) >= MIN_PASSES and time.perf_counter() - began + times[-1] > budget_s:
            break
    return {"workload": CALIBRATION_WORKLOAD, "seconds": float(min(times)),
            "median_seconds": float(np.median(times)), "repeats": len(times)}


def finish_calibration(record: dict) -> dict:
    """Time the workload again at the end of a run: adds "seconds_end" to a record made by
    `calibration_workload()`; `compare` then uses the geometric mean of start and end, which
    follows load that changed during the run."""
    end = calibration_workload()
    return {**record, "seconds_end": end["seconds"]}


def calibration_seconds(record: dict) -> float:
    """The machine-speed figure of a calibration record (start, or geometric mean with end)."""
    start = float(record["seconds"])
    end = record.get("seconds_end")
    if isinstance(end, (int, float)) and end > 0:
        return float(np.sqrt(start * float(end)))
    return start


measure_calibration = calibration_workload
