"""The regression gate: paired frame-by-frame verdicts, latency tests, refusals, missing and failed methods."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from locbench.errors import ResultsError
from locbench.reports import load_run
from locbench.reports.compare import GateRules, compare_runs, parse_limit, parse_points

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


def edit_frames(run_dir: Path, method: str, edit) -> Path:
    """Apply edit(rows, rng) to the rows (dicts of text) of every per-frame CSV of a method."""
    rng = np.random.default_rng(7)
    for path in sorted((run_dir / "frames" / method).glob("*.csv")):
        with path.open(newline="") as handle:
            reader = csv.DictReader(handle)
            fields, rows = list(reader.fieldnames), list(reader)
        rows = edit(rows, rng)
        for row in rows:
            fields += [k for k in row if k not in fields]
        with path.open("w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=fields)
            writer.writeheader()
            writer.writerows(rows)
    return run_dir


def add_to_column(column: str, amount, only_ok: bool = True):
    def edit(rows, rng):
        for row in rows:
            if row[column] != "" and (row["status"] == "ok" or not only_ok):
                row[column] = str(float(row[column]) + (amount(rng) if callable(amount) else amount))
        return rows
    return edit


def scale_column(column: str, factor: float):
    def edit(rows, rng):
        for row in rows:
            row[column] = str(float(row[column]) * factor)
        return rows
    return edit


@pytest.fixture
def pair(tmp_path):
    baseline = write_run(tmp_path / "baseline", calibration_seconds=0.02)
    current = tmp_path / "current"
    shutil.copytree(baseline, current)
    return baseline, current


def verdicts(comparison) -> dict[tuple[str, str], str]:
    return {(c.method, c.metric): c.verdict for c in comparison.checks}


def regressions(comparison) -> list[tuple[str, str]]:
    return [(c.method, c.metric) for c in comparison.regressions]


def test_identical_runs_pass(pair):
    comparison = compare_runs(load_run(pair[0]), load_run(pair[1]))
    assert comparison.passed and comparison.exit_code == 0
    assert set(verdicts(comparison).values()) <= {"pass", "info"}
    metrics = {c.metric for c in comparison.checks if c.method == "pointloc"}
    assert {"translation error mean", "translation error median", "translation error p95",
            "rotation error mean", "recall 0.25 m / 2°", "recall 5 m / 10°", "failed frames",
            "latency p50, wall time", "storage"} <= metrics
    assert {c.metric for c in comparison.checks if c.method == "vlad"} >= {"place recognition recall@1"}
    assert comparison.to_dict()["passed"] is True and comparison.to_dict()["comparison_version"] == 2
    assert comparison.to_markdown().startswith("## locbench gate: ✅ PASS")


def test_seeded_error_regression_fails_paired(pair):
    edit_frames(pair[1], "pointloc", add_to_column("translation_error_m", 0.5))  # mean 2 m -> 2.5 m
    comparison = compare_runs(load_run(pair[0]), load_run(pair[1]))
    assert not comparison.passed and comparison.exit_code == 1
    assert set(regressions(comparison)) == {("pointloc", "translation error mean"),
                                            ("pointloc", "translation error median"),
                                            ("pointloc", "translation error p95")}
    mean = next(c for c in comparison.regressions if c.metric == "translation error mean")
    assert mean.change == pytest.approx(0.25, rel=0.05)
    assert mean.ci95 == pytest.approx((0.5, 0.5)) and mean.p_value < 1e-6


def test_a_shift_of_every_frame_fails_whatever_the_mean_error(tmp_path):
    methods = {"far": {"error_m": 30.0, "latency_ms": 10.0}}
    baseline = write_run(tmp_path / "b", methods)
    current = tmp_path / "c"
    shutil.copytree(baseline, current)
    edit_frames(current, "far", add_to_column("translation_error_m", 0.5))  # +1.7 % of the mean
    comparison = compare_runs(load_run(baseline), load_run(current))
    assert ("far", "translation error mean") in regressions(comparison)


def test_noise_that_cancels_out_is_inside_the_noise(pair):
    # every frame's error moves by +-0.6 m at random: the mean barely moves and its interval holds 0
    edit_frames(pair[1], "pointloc", add_to_column("translation_error_m", lambda rng: rng.choice([-0.3, 0.3])))
    comparison = compare_runs(load_run(pair[0]), load_run(pair[1]))
    mean = next(c for c in comparison.checks if c.method == "pointloc" and c.metric == "translation error mean")
    assert mean.verdict == "pass" and mean.ci95[0] < 0 < mean.ci95[1]


def test_absolute_floor_keeps_tiny_errors_from_tripping(pair):
    def constant(value):
        def edit(rows, rng):
            for row in rows:
                row["translation_error_m"] = str(value)
            return rows
        return edit

    edit_frames(pair[0], "kiss", constant(0.010))
    edit_frames(pair[1], "kiss", constant(0.012))  # +20 %, but only 2 mm
    assert compare_runs(load_run(pair[0]), load_run(pair[1])).passed
    comparison = compare_runs(load_run(pair[0]), load_run(pair[1]), GateRules(error_floor_m=0.001))
    assert ("kiss", "translation error mean") in regressions(comparison)


def test_a_recall_drop_of_five_points_fails(pair):
    def lose_every_twentieth(rows, rng):
        for i, row in enumerate(rows):
            if i % 20 == 5 and row["status"] == "ok":
                row["translation_error_m"] = "0.9"  # was ~2 m: now within 1 m / 10 deg
        return rows

    def push_out(rows, rng):
        for i, row in enumerate(rows):
            if i % 20 == 5 and row["status"] == "ok":
                row["translation_error_m"] = "1.2"
        return rows

    edit_frames(pair[0], "pointloc", lose_every_twentieth)
    edit_frames(pair[1], "pointloc", push_out)
    comparison = compare_runs(load_run(pair[0]), load_run(pair[1]))
    assert regressions(comparison) == [("pointloc", "recall 1 m / 10°")]
    recall = comparison.regressions[0]
    assert recall.change == pytest.approx(-0.05) and recall.ci95[1] < 0


def test_more_failed_frames_is_a_regression(pair):
    def fail(rows, rng):
        for row in rows[:10]:
            row.update(status="failed", reason="timeout", translation_error_m="", rotation_error_deg="")
        return rows

    comparison = compare_runs(load_run(pair[0]), load_run(edit_frames(pair[1], "pointloc", fail)))
    assert verdicts(comparison)[("pointloc", "failed frames")] == "regression"


def test_latency_is_judged_on_per_frame_samples_not_rescaled_by_calibration(pair):
    edit_frames(pair[1], "pointloc", scale_column("latency_ms", 1.3))
    # the current machine looked 2x slower at calibration: that no longer excuses a slowdown
    edit_manifest(pair[1], lambda m: m["calibration"].update(seconds=0.04))
    comparison = compare_runs(load_run(pair[0]), load_run(pair[1]))
    assert regressions(comparison) == [("pointloc", "latency p50, wall time")]
    latency = comparison.regressions[0]
    assert latency.change == pytest.approx(0.3) and latency.p_value < 1e-6
    assert "information only" in comparison.latency_rule and "current 40.0 ms" in comparison.latency_rule


def test_latency_noise_of_the_same_distribution_passes(pair):
    def resample(rows, rng):
        for row in rows:
            row["latency_ms"] = str(abs(rng.normal(20.0, 0.5)))
        return rows

    edit_frames(pair[1], "pointloc", resample)
    comparison = compare_runs(load_run(pair[0]), load_run(pair[1]))
    assert verdicts(comparison)[("pointloc", "latency p50, wall time")] == "pass"
    # +5 % is significant with 80 frames of small noise, but below the 10 % minimum effect
    edit_frames(pair[1], "pointloc", scale_column("latency_ms", 1.05))
    assert compare_runs(load_run(pair[0]), load_run(pair[1])).passed


def test_cpu_time_decides_when_both_runs_recorded_it(pair):
    def add_cpu(rows, rng):
        for row in rows:
            row["cpu_ms"] = str(float(row["latency_ms"]) * 0.9)
        return rows

    for run in pair:
        edit_frames(run, "pointloc", add_cpu)
    edit_frames(pair[1], "pointloc", scale_column("latency_ms", 2.0))  # waited for the CPU: wall only
    comparison = compare_runs(load_run(pair[0]), load_run(pair[1]))
    v = verdicts(comparison)
    assert comparison.passed and v[("pointloc", "latency p50, CPU time")] == "pass"
    wall = next(c for c in comparison.checks if c.metric == "latency p50, wall time" and c.method == "pointloc")
    assert wall.verdict == "info" and "slower" in wall.note
    edit_frames(pair[1], "pointloc", scale_column("cpu_ms", 1.25))
    assert regressions(compare_runs(load_run(pair[0]), load_run(pair[1]))) == [("pointloc", "latency p50, CPU time")]
    wall_only = compare_runs(load_run(pair[0]), load_run(pair[1]), GateRules(latency_measure="wall"))
    assert ("pointloc", "latency p50, wall time") in regressions(wall_only)


def test_storage_regression_respects_its_limit(pair):
    def grow(factor):
        def edit(data):
            data["methods"]["vlad"]["storage_bytes"] = int(280_000_000 * factor)
        return edit

    edit_results(pair[1], grow(1.04))
    assert compare_runs(load_run(pair[0]), load_run(pair[1])).passed
    edit_results(pair[1], grow(1.06))
    assert regressions(compare_runs(load_run(pair[0]), load_run(pair[1]))) == [("vlad", "storage")]


def test_place_recognition_drop_fails(pair):
    edit_results(pair[1], lambda d: d["methods"]["vlad"]["summary"]["place_recognition"].update({"recall@1": 0.5}))
    assert regressions(compare_runs(load_run(pair[0]), load_run(pair[1]))) == [("vlad", "place recognition recall@1")]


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


@pytest.mark.parametrize("change, words", [
    (lambda p: edit_manifest(p, lambda m: m.update(threads=4)), "threads differ"),
    (lambda p: edit_manifest(p, lambda m: m.update(seeds=[1])), "seeds differ"),
    (lambda p: edit_results(p, lambda d: d.update(dataset_fingerprint="beef")), None),
    (lambda p: (p / "config.yaml").write_text("max_query_frames: 20\n"), "run config differs: max_query_frames"),
    (lambda p: edit_frames(p, "pointloc", lambda rows, rng: rows[:-1]), "different query frames"),
])
def test_runs_that_differ_are_refused_unless_allowed(pair, change, words):
    for run in pair:
        (run / "config.yaml").write_text("max_query_frames: 40\n")
        edit_manifest(run, lambda m: m.update(seeds=[0]))
        edit_results(run, lambda d: d.update(dataset_fingerprint="cafe"))
    change(pair[1])
    with pytest.raises(ResultsError, match=words or "fingerprint differs"):
        compare_runs(load_run(pair[0]), load_run(pair[1]))
    allowed = compare_runs(load_run(pair[0]), load_run(pair[1]), GateRules(allow_differences=True))
    assert allowed.warnings and "⚠️" in allowed.to_markdown().splitlines()[0]


def test_a_missing_fingerprint_is_a_warning_and_method_config_differences_are_stated(pair):
    edit_results(pair[1], lambda d: d["methods"]["pointloc"].update(config={"epochs": 3}))
    comparison = compare_runs(load_run(pair[0]), load_run(pair[1]))
    assert comparison.passed
    assert any("no dataset content fingerprint" in w for w in comparison.warnings)
    assert comparison.config_differences == ['pointloc: epochs: "(unset)" → 3']
    assert "Method configs differ" in comparison.to_markdown()


def test_parse_limit_refuses_a_bare_number():
    assert parse_limit("10%") == pytest.approx(0.10)
    assert parse_limit("0.1x") == pytest.approx(0.10)
    assert parse_limit(" 2.5 % ") == pytest.approx(0.025)
    with pytest.raises(ResultsError, match="ambiguous.*'0.1%'.*'0.1x'"):
        parse_limit("0.1")
    for bad in ("ten", "-5%", "nan%", "x"):
        with pytest.raises(ResultsError):
            parse_limit(bad)
    assert parse_points("2%") == parse_points("2pt") == pytest.approx(0.02)
    with pytest.raises(ResultsError):
        parse_points("2")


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
    assert regressions(comparison) == [("pointloc", "method")]
    from locbench.reports.tables import accuracy_tables, method_table

    single = accuracy_tables(current)[0]
    assert single.rows[0][1] != "failed" and single.rows[1][1] == "–"
    assert method_table(current).rows[0][0] == "pointloc (incomplete)"


def test_calibration_records_a_named_positive_time():
    from locbench.runner.calibration import CALIBRATION_WORKLOAD, calibration_workload

    record = calibration_workload(repeats=2)
    assert record["workload"] == CALIBRATION_WORKLOAD
    assert 0 < record["seconds"] <= record["median_seconds"]
    assert 1 <= record["repeats"] <= 2
