"""Statistics behind verdicts: intervals across seeds, paired frame-by-frame comparisons, latency
comparisons on per-frame samples (numpy; scipy is imported inside the functions that need it).

- `t_interval`: the 95 % Student-t interval of a mean (the interval across seeds: with 3 seeds a
  bootstrap has nothing to resample, the t-interval is the standard one).
- `bootstrap_interval`: a seeded percentile bootstrap of any statistic of one sample.
- `paired_comparison`: two runs (or two methods) on the same frames: the difference CURRENT -
  BASELINE of a statistic (mean, median, p95 error, a recall figure) with a paired bootstrap
  interval (frames resampled jointly) and a Wilcoxon signed-rank p-value of the per-frame
  differences.
- `latency_comparison`: two independent samples of per-frame times: the ratio of medians with a
  bootstrap interval and a one-sided Mann-Whitney U p-value (CURRENT slower), as Google
  Benchmark's compare.py and pyperf's compare_to do (significance test plus a minimum effect).
- `aggregate_seed_summaries`: the runner's seed aggregation (see its docstring).

Every random draw comes from `numpy.random.default_rng(seed)`: the same inputs give the same
intervals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

CONFIDENCE = 0.95
BOOTSTRAP_RESAMPLES = 2000
# Leaves of a summary that are counts or settings, not measured figures: averaged when they differ
# across seeds, never given an interval.
SETTING_KEYS = frozenset({"frames", "queries", "radius_m", "one_percent_n", "pairs"})
# Per-seed dictionaries that are tallies, not figures: averaged key by key, no interval.
TALLY_KEYS = frozenset({"failure_reasons"})

Statistic = Callable[[np.ndarray], float]


def percentile_95(values: np.ndarray, axis: int | None = None):
    """The 95th percentile (numpy's linear interpolation, as `metrics.error_stats` computes p95)."""
    return np.percentile(values, 95, axis=axis)


# Named statistics take `axis`, so the bootstrap evaluates all resamples in one call.
STATISTICS: dict[str, Callable[..., Any]] = {"mean": np.mean, "median": np.median, "p95": percentile_95}


def t_interval(values, confidence: float = CONFIDENCE) -> tuple[float, float] | None:
    """Student-t interval of the mean of `values` (1-D); None with fewer than two finite values.

    mean ± t_{n-1, (1+confidence)/2} · s / sqrt(n), s the sample standard deviation (ddof=1)."""
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    if v.size < 2:
        return None
    from scipy import stats

    mean = float(v.mean())
    half = float(stats.t.ppf(0.5 + confidence / 2, v.size - 1) * v.std(ddof=1) / math.sqrt(v.size))
    return mean - half, mean + half


def bootstrap_interval(values, statistic: Statistic = np.mean, *, confidence: float = CONFIDENCE,
                       resamples: int = BOOTSTRAP_RESAMPLES, seed: int = 0) -> tuple[float, float] | None:
    """Percentile-bootstrap interval of `statistic` over a 1-D sample; None when it is empty."""
    v = np.asarray(values, dtype=np.float64).ravel()
    if v.size == 0:
        return None
    draws = _resampled(v, None, statistic, resamples, seed)
    alpha = (1 - confidence) / 2
    return float(np.quantile(draws, alpha)), float(np.quantile(draws, 1 - alpha))


@dataclass(frozen=True)
class PairedComparison:
    """CURRENT - BASELINE of one statistic over `frames` paired frames."""

    statistic: str
    frames: int
    baseline: float
    current: float
    difference: float
    ci95: tuple[float, float]
    p_value: float  # Wilcoxon signed-rank, two-sided, of the per-frame differences (1.0 when all are 0)

    @property
    def significant_increase(self) -> bool:
        """The whole interval lies above zero."""
        return self.ci95[0] > 0

    @property
    def significant_decrease(self) -> bool:
        return self.ci95[1] < 0


def _resampled(values: np.ndarray, paired: np.ndarray | None, statistic, resamples: int, seed: int) -> np.ndarray:
    """(resamples,) bootstrap draws of statistic(values[idx]) - statistic(paired[idx]) (just the
    first term when `paired` is None), the same frame indices idx for both arrays. Resamples are
    drawn in chunks of at most ~4 M indices, so memory stays bounded for long runs."""
    rng = np.random.default_rng(seed)
    vectorized = any(statistic is fn for fn in STATISTICS.values())
    chunk = max(1, min(resamples, 4_000_000 // max(values.size, 1)))
    out = []
    for start in range(0, resamples, chunk):
        idx = rng.integers(0, values.size, (min(chunk, resamples - start), values.size))
        if vectorized:
            draws = np.asarray(statistic(values[idx], axis=1), dtype=np.float64)
            if paired is not None:
                draws = draws - np.asarray(statistic(paired[idx], axis=1), dtype=np.float64)
        elif paired is None:
            draws = np.array([statistic(values[i]) for i in idx], dtype=np.float64)
        else:
            draws = np.array([statistic(values[i]) - statistic(paired[i]) for i in idx], dtype=np.float64)
        out.append(draws)
    return np.concatenate(out)


def wilcoxon_p(differences) -> float:
    """Two-sided Wilcoxon signed-rank p-value of per-frame differences; 1.0 when all are zero
    (zero differences are dropped, scipy's default `zero_method='wilcox'`)."""
    d = np.asarray(differences, dtype=np.float64).ravel()
    d = d[np.isfinite(d)]
    if not np.any(d != 0):
        return 1.0
    from scipy import stats

    return float(stats.wilcoxon(d).pvalue)


def paired_comparison(baseline, current, statistic: str | Statistic = "mean", *,
                      confidence: float = CONFIDENCE, resamples: int = BOOTSTRAP_RESAMPLES,
                      seed: int = 0, name: str | None = None) -> PairedComparison:
    """Compare two (K,) arrays of per-frame values on the same K frames, frame i against frame i.

    `statistic` is "mean", "median", "p95" or a function of a 1-D array (a recall figure is the
    mean of 0/1 hits). The interval resamples frame indices, the same ones in both runs, so a
    constant per-frame offset gives a narrow interval however spread the errors are.
    Raises ValueError when the arrays differ in length or are empty."""
    b = np.asarray(baseline, dtype=np.float64).ravel()
    c = np.asarray(current, dtype=np.float64).ravel()
    if b.shape != c.shape or b.size == 0:
        raise ValueError(f"paired_comparison needs two non-empty arrays of one length, got {b.size} and {c.size}")
    fn = STATISTICS[statistic] if isinstance(statistic, str) else statistic
    label = name or (statistic if isinstance(statistic, str) else getattr(statistic, "__name__", "statistic"))
    base_value, cur_value = float(fn(b)), float(fn(c))
    if np.array_equal(b, c, equal_nan=True):  # every resample differs by exactly 0
        return PairedComparison(label, int(b.size), base_value, cur_value, 0.0, (0.0, 0.0), 1.0)
    draws = _resampled(c, b, fn, resamples, seed)
    alpha = (1 - confidence) / 2
    interval = (float(np.quantile(draws, alpha)), float(np.quantile(draws, 1 - alpha)))
    return PairedComparison(label, int(b.size), base_value, cur_value, cur_value - base_value, interval,
                            wilcoxon_p(c - b))


@dataclass(frozen=True)
class LatencyComparison:
    """Per-frame times of two runs (independent samples): ratio of medians CURRENT / BASELINE."""

    baseline_median: float
    current_median: float
    ratio: float
    ci95: tuple[float, float]  # bootstrap interval of the ratio of medians
    p_slower: float  # one-sided Mann-Whitney U: CURRENT tends to be slower
    p_faster: float  # one-sided Mann-Whitney U: CURRENT tends to be faster
    baseline_samples: int
    current_samples: int


def latency_comparison(baseline_ms, current_ms, *, confidence: float = CONFIDENCE,
                       resamples: int = BOOTSTRAP_RESAMPLES, seed: int = 0) -> LatencyComparison:
    """Compare two samples of per-frame times (ms; NaN dropped). Raises ValueError when either
    sample is empty or a median is not positive."""
    b = np.asarray(baseline_ms, dtype=np.float64).ravel()
    c = np.asarray(current_ms, dtype=np.float64).ravel()
    b, c = b[np.isfinite(b)], c[np.isfinite(c)]
    if b.size == 0 or c.size == 0:
        raise ValueError("latency_comparison needs per-frame times in both samples")
    b_med, c_med = float(np.median(b)), float(np.median(c))
    if b_med <= 0:
        raise ValueError(f"baseline median time must be positive, got {b_med}")
    from scipy import stats

    draws = (_resampled(c, None, np.median, resamples, seed)
             / np.maximum(_resampled(b, None, np.median, resamples, seed + 1), 1e-12))
    alpha = (1 - confidence) / 2
    slower = float(stats.mannwhitneyu(c, b, alternative="greater").pvalue)
    faster = float(stats.mannwhitneyu(c, b, alternative="less").pvalue)
    return LatencyComparison(b_med, c_med, c_med / b_med,
                             (float(np.quantile(draws, alpha)), float(np.quantile(draws, 1 - alpha))),
                             slower, faster, int(b.size), int(c.size))


# ---------------------------------------------------------------------------------------------
# seeds

def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _aggregate(values: list[Any], key: str | None, confidence: float) -> tuple[Any, Any]:
    """(aggregate, interval) of one key's per-seed values; interval None when there is none."""
    present = [v for v in values if v is not None]
    if not present:
        return None, None
    if all(isinstance(v, dict) for v in present):
        return _aggregate_dict(present, tally=key in TALLY_KEYS, confidence=confidence), None
    if all(_is_number(v) for v in present):
        numbers = [float(v) for v in present]
        exact = present[0] if all(v == present[0] for v in present) else None
        value = exact if exact is not None else float(np.mean(numbers))
        if key in SETTING_KEYS or key is None:
            return value, None
        interval = t_interval(numbers, confidence)
        return value, (list(interval) if interval is not None else None)
    return present[0], None  # text and lists (e.g. a status): the first seed's


def _aggregate_dict(dicts: list[dict], *, tally: bool, confidence: float) -> dict:
    keys: list[str] = []
    for d in dicts:
        keys += [k for k in d if k not in keys and k != "ci95"]
    out: dict[str, Any] = {}
    intervals: dict[str, Any] = {}
    for key in keys:
        if tally:
            out[key] = float(np.mean([float(d.get(key, 0) or 0) for d in dicts]))
            continue
        value, interval = _aggregate([d.get(key) for d in dicts], key, confidence)
        out[key] = value
        if interval is not None:
            intervals[key] = interval
    if intervals:
        out["ci95"] = intervals
    return out


def aggregate_seed_summaries(per_seed: dict[int, dict], *, confidence: float = CONFIDENCE) -> dict:
    """One summary from per-seed summaries of a method (each of the shape of
    `methods.<m>.summary` in results.json, i.e. `metrics.sequence_stats` output).

    Every numeric figure (errors, recall, latency, hz, failed_frames, place-recognition recall,
    rpe) becomes the mean across seeds, and the dictionary holding it gains a key `ci95` mapping
    the figure's name to `[low, high]`: the 95 % Student-t interval of the mean across seeds
    (`t_interval`, n - 1 degrees of freedom; `[x, x]` when every seed gave x; absent with one
    seed). Top-level figures (`hz`, `failed_frames`) have theirs in `summary["ci95"]`. Settings
    and counts (`frames`, `queries`, `radius_m`, `one_percent_n`, `pairs`) are kept (averaged
    when seeds differ), tallies (`failure_reasons`) are averaged per reason, and a seed missing a
    figure (None) is left out of that figure's mean. The result also carries `seeds` (sorted)
    and `interval` ("t95 across seeds").
    Raises ValueError when `per_seed` is empty."""
    if not per_seed:
        raise ValueError("aggregate_seed_summaries needs at least one seed")
    seeds = sorted(per_seed)
    summary = _aggregate_dict([per_seed[s] for s in seeds], tally=False, confidence=confidence)
    summary.pop("seeds", None)
    summary.pop("interval", None)
    summary["seeds"] = seeds
    summary["interval"] = f"t{round(100 * confidence)} across seeds"
    return summary
