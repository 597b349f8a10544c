"""locbench.stats: intervals, paired and latency comparisons, seed aggregation (hand-checked numbers)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from locbench.stats import (aggregate_seed_summaries, bootstrap_interval, latency_comparison,
                            paired_comparison, t_interval, wilcoxon_p)

T_975_DF2 = 4.302652729911275  # Student t quantile 0.975, 2 degrees of freedom (tables)


def test_t_interval_of_three_values_by_hand():
    low, high = t_interval([1.0, 2.0, 3.0])
    half = T_975_DF2 * 1.0 / math.sqrt(3)  # s = 1
    assert (low, high) == pytest.approx((2 - half, 2 + half))
    assert t_interval([5.0]) is None
    assert t_interval([2.0, 2.0, 2.0]) == (2.0, 2.0)


def test_bootstrap_interval_is_seeded_and_brackets_the_mean():
    values = np.arange(100, dtype=float)
    a = bootstrap_interval(values, seed=3)
    assert a == bootstrap_interval(values, seed=3)
    assert a[0] < 49.5 < a[1]
    assert bootstrap_interval([]) is None


def test_a_constant_offset_is_significant_however_spread_the_errors():
    rng = np.random.default_rng(0)
    base = rng.uniform(0, 60, 200)  # errors spread over tens of metres
    comparison = paired_comparison(base, base + 0.5, "mean")
    assert comparison.difference == pytest.approx(0.5)
    assert comparison.ci95 == pytest.approx((0.5, 0.5))
    assert comparison.significant_increase
    assert comparison.p_value < 1e-10
    # The same shift between two independent samples of that spread would be lost in the noise.
    assert bootstrap_interval(base + 0.5)[0] < base.mean()


def test_identical_frames_give_zero_difference_and_p_one():
    values = np.array([0.1, 0.2, 0.3, 0.4])
    comparison = paired_comparison(values, values.copy(), "median")
    assert comparison.difference == 0 and comparison.ci95 == (0.0, 0.0) and comparison.p_value == 1.0
    assert not comparison.significant_increase and not comparison.significant_decrease


def test_recall_drop_as_the_mean_of_hits():
    base = np.ones(100)
    cur = base.copy()
    cur[::20] = 0  # 5 of 100 frames lost: a 5-point drop
    comparison = paired_comparison(base, cur, "mean", name="recall")
    assert comparison.difference == pytest.approx(-0.05)
    assert comparison.significant_decrease
    assert comparison.statistic == "recall"


def test_wilcoxon_matches_scipy_and_handles_all_zero():
    from scipy import stats

    d = np.array([0.5, 1.0, -0.2, 0.7, 0.9, 1.1, 0.3])
    assert wilcoxon_p(d) == pytest.approx(stats.wilcoxon(d).pvalue)
    assert wilcoxon_p(np.zeros(5)) == 1.0


def test_paired_comparison_rejects_unpaired_input():
    with pytest.raises(ValueError):
        paired_comparison([1.0, 2.0], [1.0])


def test_latency_comparison_sees_a_quarter_slower_sample():
    rng = np.random.default_rng(1)
    base = rng.normal(10.0, 0.5, 160)
    slower = latency_comparison(base, rng.normal(12.5, 0.5, 160))
    assert slower.ratio == pytest.approx(1.25, abs=0.02)
    assert slower.ci95[0] > 1.2 and slower.p_slower < 1e-10 and slower.p_faster > 0.99
    same = latency_comparison(base, rng.normal(10.0, 0.5, 160))
    assert same.ci95[0] < 1.0 < same.ci95[1]
    with pytest.raises(ValueError):
        latency_comparison([], [1.0])


def _summary(mean_error: float, recall: float, p50: float, failed: int, pr: float | None = None) -> dict:
    summary = {"frames": 80, "failed_frames": failed, "failure_reasons": {"timeout": failed} if failed else {},
               "translation_error_m": {"mean": mean_error, "median": mean_error / 2},
               "recall": {"0.25m_2deg": recall}, "latency_ms": {"p50": p50}, "hz": 1000.0 / p50}
    if pr is not None:
        summary["place_recognition"] = {"radius_m": 25.0, "queries": 80, "recall@1": pr,
                                        "recall@N": {"1": pr}}
    return summary


def test_aggregate_seed_summaries_by_hand():
    per_seed = {2: _summary(3.0, 0.30, 20.0, 2, pr=0.9), 0: _summary(1.0, 0.10, 10.0, 0, pr=0.7),
                1: _summary(2.0, 0.20, 10.0, 1, pr=0.8)}
    out = aggregate_seed_summaries(per_seed)
    half = T_975_DF2 / math.sqrt(3)  # s = 1 for (1, 2, 3)
    t = out["translation_error_m"]
    assert t["mean"] == pytest.approx(2.0)
    assert t["ci95"]["mean"] == pytest.approx([2 - half, 2 + half])
    assert t["median"] == pytest.approx(1.0)
    assert t["ci95"]["median"] == pytest.approx([1 - half / 2, 1 + half / 2])
    assert out["recall"]["0.25m_2deg"] == pytest.approx(0.2)
    assert out["recall"]["ci95"]["0.25m_2deg"] == pytest.approx([0.2 - half / 10, 0.2 + half / 10])
    # latency 10, 10, 20: mean 13.33, s = 5.7735
    s = math.sqrt(((10 - 40 / 3) ** 2 * 2 + (20 - 40 / 3) ** 2) / 2)
    assert out["latency_ms"]["p50"] == pytest.approx(40 / 3)
    assert out["latency_ms"]["ci95"]["p50"] == pytest.approx(
        [40 / 3 - T_975_DF2 * s / math.sqrt(3), 40 / 3 + T_975_DF2 * s / math.sqrt(3)])
    assert out["failed_frames"] == pytest.approx(1.0)
    assert out["ci95"]["failed_frames"] == pytest.approx([1 - half, 1 + half])
    assert "hz" in out["ci95"]
    assert out["frames"] == 80 and "frames" not in out["ci95"]
    assert out["failure_reasons"] == {"timeout": pytest.approx(1.0)}
    pr = out["place_recognition"]
    assert pr["recall@1"] == pytest.approx(0.8) and pr["radius_m"] == 25.0 and pr["queries"] == 80
    assert pr["ci95"]["recall@1"] == pytest.approx([0.8 - half / 10, 0.8 + half / 10])
    assert pr["recall@N"]["1"] == pytest.approx(0.8) and "1" in pr["recall@N"]["ci95"]
    assert out["seeds"] == [0, 1, 2] and out["interval"] == "t95 across seeds"


def test_aggregate_one_seed_keeps_values_and_has_no_interval():
    out = aggregate_seed_summaries({0: _summary(1.5, 0.25, 12.0, 0)})
    assert out["translation_error_m"]["mean"] == 1.5
    assert "ci95" not in out["translation_error_m"]
    assert out["seeds"] == [0]


def test_aggregate_skips_missing_figures_and_rejects_no_seeds():
    a, b = _summary(1.0, 0.1, 10.0, 0), _summary(3.0, 0.3, 10.0, 0)
    b["translation_error_m"]["mean"] = None  # no frame succeeded in that seed
    out = aggregate_seed_summaries({0: a, 1: b})
    assert out["translation_error_m"]["mean"] == 1.0
    assert "mean" not in out["translation_error_m"]["ci95"]
    assert out["translation_error_m"]["ci95"]["median"] == pytest.approx(
        [1.0 - 12.706204736174703 * math.sqrt(2) / 2 / math.sqrt(2),
         1.0 + 12.706204736174703 * math.sqrt(2) / 2 / math.sqrt(2)])
    with pytest.raises(ValueError):
        aggregate_seed_summaries({})
