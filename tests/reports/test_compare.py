"""The regression gate: verdicts, floors, latency normalisation, missing and failed methods."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from locbench.errors import ResultsError
from locbench.reports import load_run
from locbench.reports.compare import GateRules, compare_runs, parse_percent

from .conftest import write_run


def edit_results(run_dir: Path, edit) -> Path:
    path = run_dir / "results.json"
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))
    return run_dir


def edit_manifest(run_dir: Path, edit) -> Path:
    path = run_dir / "manifest.json"
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))
    return run_dir


@pytest.fixture
def pair(tmp_path):
    baseline = write_run(tmp_path / "baseline", calibration_seconds=0.02)
    current = tmp_path / "current"
    shutil.copytree(baseline, current)
    return baseline, current


def verdicts(comparison) -> dict[tuple[str, str], str]:
    return {(c.method, c.metric.split(" (")[0]): c.verdict for c in comparison.checks}


def test_identical_runs_pass(pair):
    comparison = compare_runs(load_run(pair[0]), load_run(pair[1]))
    assert comparison.passed and comparison.exit_code == 0
    assert set(verdicts(comparison).values()) == {"pass"}
    assert "normalised by the calibration workload" in comparison.latency_rule
    assert comparison.to_dict()["passed"] is True
    assert "✅ PASS" in comparison.to_markdown()


def test_seeded_error_regression_fails(pair):
    def worse(data):
        data["methods"]["pointloc"]["summary"]["translation_error_m"]["mean"] *= 1.5

    comparison = compare_runs(load_run(pair[0]), load_run(edit_results(pair[1], worse)))
    assert not comparison.passed and comparison.exit_code == 1
    assert [(c.method, c.metric) for c in comparison.regressions] == [("pointloc", "translation error (mean, m)")]
    assert comparison.regressions[0].change == pytest.approx(0.5)
    assert "❌ FAIL (1 regression)" in comparison.to_markdown()


def test_absolute_floor_keeps_tiny_errors_from_tripping(pair):
    def tiny(value):
        def edit(data):
            data["methods"]["kiss"]["summary"]["translation_error_m"]["mean"] = value
        return edit

    edit_results(pair[0], tiny(0.010))
    edit_results(pair[1], tiny(0.012))  # +20 %, but only 2 mm
    assert compare_runs(load_run(pair[0]), load_run(pair[1])).passed
    rules = GateRules(error_floor_m=0.001)
    assert not compare_runs(load_run(pair[0]), load_run(pair[1]), rules).passed


def test_latency_is_normalised_by_calibration_when_both_runs_have_one(pair):
    def slower(data):
        for method in data["methods"].values():
            method["summary"]["latency_ms"]["p50"] *= 2

    edit_results(pair[1], slower)
    edit_manifest(pair[1], lambda m: m["calibration"].update(seconds=0.04))  # the machine was 2x slower
    assert compare_runs(load_run(pair[0]), load_run(pair[1])).passed
    # Without a calibration in one run, raw medians are compared: a 2x slowdown trips the gate.
    edit_manifest(pair[1], lambda m: m.pop("calibration"))
    comparison = compare_runs(load_run(pair[0]), load_run(pair[1]))
    assert "raw median latency (no calibration recorded in the current run)" in comparison.latency_rule
    assert {c.method for c in comparison.regressions if c.metric.startswith("latency")} == {"pointloc", "vlad", "kiss"}


def test_storage_regression_respects_its_limit(pair):
    def grow(factor):
        def edit(data):
            data["methods"]["vlad"]["storage_bytes"] = int(280_000_000 * factor)
        return edit

    edit_results(pair[1], grow(1.04))
    assert compare_runs(load_run(pair[0]), load_run(pair[1])).passed
    edit_results(pair[1], grow(1.06))
    comparison = compare_runs(load_run(pair[0]), load_run(pair[1]))
    assert [(c.method, c.metric) for c in comparison.regressions] == [("vlad", "storage (bytes)")]


def test_more_failed_frames_is_a_regression_even_if_errors_shrink(pair):
    def fail_more(data):
        summary = data["methods"]["pointloc"]["summary"]
        summary["failed_frames"] = 20
        summary["translation_error_m"]["mean"] *= 0.5

    comparison = compare_runs(load_run(pair[0]), load_run(edit_results(pair[1], fail_more)))
    v = verdicts(comparison)
    assert v[("pointloc", "failure rate")] == "regression"
    assert v[("pointloc", "translation error")] == "improved"


def test_missing_new_and_failed_methods(tmp_path):
    baseline = write_run(tmp_path / "b", failed_methods=("kiss",))
    methods = {"pointloc": {"error_m": 2.0, "latency_ms": 20.0, "storage_bytes": 13_000_000},
               "kiss": {"error_m": 0.5, "latency_ms": 30.0, "sequential": True},
               "icp": {"error_m": 0.3}}
    current = write_run(tmp_path / "c", methods)  # vlad gone, icp new, kiss recovered
    comparison = compare_runs(load_run(baseline), load_run(current))
    notes = {c.method: (c.verdict, c.note) for c in comparison.checks if c.metric == "method"}
    assert notes["vlad"] == ("regression", "missing from the current run")
    assert notes["icp"] == ("info", "new in the current run")
    assert notes["kiss"][1].startswith("recovered")
    assert not comparison.passed
    assert compare_runs(load_run(baseline), load_run(current), GateRules(allow_missing_methods=True)).passed

    newly_failed = write_run(tmp_path / "f", failed_methods=("pointloc", "kiss"))
    comparison = compare_runs(load_run(baseline), load_run(newly_failed))
    notes = {c.method: (c.verdict, c.note) for c in comparison.checks if c.metric == "method"}
    assert notes["pointloc"][0] == "regression" and "out of memory" in notes["pointloc"][1]
    assert notes["kiss"] == ("info", "still failing (failed in both runs)")


def test_runs_on_different_datasets_are_bad_input(pair):
    edit_results(pair[1], lambda d: d.update(dataset="kitti"))
    with pytest.raises(ResultsError, match="different datasets"):
        compare_runs(load_run(pair[0]), load_run(pair[1]))


def test_parse_percent():
    assert parse_percent("10%") == pytest.approx(0.10)
    assert parse_percent("25") == pytest.approx(0.25)
    assert parse_percent(" 2.5 % ") == pytest.approx(0.025)
    for bad in ("ten", "-5%", "nan"):
        with pytest.raises(ResultsError):
            parse_percent(bad)


def test_calibration_records_a_named_positive_time():
    from locbench.runner.calibration import CALIBRATION_WORKLOAD, calibration_workload

    record = calibration_workload(repeats=2)
    assert record["workload"] == CALIBRATION_WORKLOAD
    assert 0 < record["seconds"] <= record["median_seconds"]
    assert 1 <= record["repeats"] <= 2


def test_an_incomplete_current_run_is_a_regression_but_still_reported(pair):
    def incomplete(data):
        method = data["methods"]["pointloc"]
        method["status"] = "incomplete"
        del method["sequences"]["town/loop2"]

    current = load_run(edit_results(pair[1], incomplete))
    comparison = compare_runs(load_run(pair[0]), current)
    assert [(c.method, c.metric) for c in comparison.regressions] == [("pointloc", "method")]
    from locbench.reports.tables import accuracy_tables, method_table

    single = accuracy_tables(current)[0]
    assert single.rows[0][1] != "failed" and single.rows[1][1] == "–"
    assert method_table(current).rows[0][0] == "pointloc (incomplete)"


def test_calibration_at_start_and_end_is_averaged_and_extreme_factors_are_flagged(pair):
    edit_manifest(pair[1], lambda m: m["calibration"].update(seconds=0.02, seconds_end=0.08))
    comparison = compare_runs(load_run(pair[0]), load_run(pair[1]))
    assert "current 40.0 ms" in comparison.latency_rule and "x 0.500" in comparison.latency_rule
    edit_manifest(pair[1], lambda m: m["calibration"].update(seconds=0.2, seconds_end=0.2))
    assert "more than 2x" in compare_runs(load_run(pair[0]), load_run(pair[1])).latency_rule
