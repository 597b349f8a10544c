"""The reports on a run folder written by the real runner (guards against schema drift)."""

from __future__ import annotations

import json
import shutil

import pytest

from locbench.registry import Registry
from locbench.reports import load_run, write_reports
from locbench.reports.compare import compare_runs
from locbench.runner import load_run_config, run_benchmark

from .test_scale import FakeConfig, Regressor, make_dataset


class Tracker(Regressor):
    sequential = True


@pytest.fixture(scope="module")
def real_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("real")
    registry = Registry()
    registry.add_localizer("const", Regressor, FakeConfig)
    registry.add_localizer("tracker", Tracker, FakeConfig)
    registry.add_dataset("tiny", lambda options: make_dataset(40))
    config = load_run_config(None, {"dataset": "tiny", "methods": ["const", "tracker"], "cache_dir": str(root / "cache"),
                                    "max_query_frames": 10, "threads": 1})
    outcome = run_benchmark(config, registry=registry, out_dir=root / "run", progress=False)
    return outcome.run_dir


def test_runner_output_renders_into_every_report(real_run):
    run = load_run(real_run)
    assert set(run.methods) == {"const", "tracker"} and run.methods["tracker"].sequential
    assert run.sequence_names == ["q"]
    paths = write_reports(real_run)
    md = paths["markdown"].read_text()
    assert "Single-shot methods" in md and "Sequential methods" in md
    assert paths["plot:trajectory_q"].is_file() and paths["plot:error_cdf"].is_file()
    report = json.loads(paths["json"].read_text())
    const = report["accuracy"]["methods"]["const"]["sequences"]["q"]
    assert const["translation_m"] is not None and const["frames"] == 10


def test_compare_on_real_runs_passes_identical_and_fails_seeded(real_run, tmp_path):
    current = tmp_path / "current"
    shutil.copytree(real_run, current)
    assert compare_runs(load_run(real_run), load_run(current)).passed
    results = json.loads((current / "results.json").read_text())
    results["methods"]["const"]["storage_bytes"] *= 2
    (current / "results.json").write_text(json.dumps(results))
    comparison = compare_runs(load_run(real_run), load_run(current))
    assert [(c.method, c.metric) for c in comparison.regressions] == [("const", "storage")]
    assert "Mann-Whitney" in comparison.latency_rule
