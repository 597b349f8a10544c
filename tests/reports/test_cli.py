"""`locbench report`, `compare` and `scale` through the main CLI's exit codes."""

from __future__ import annotations

import json
import shutil

import pytest

from locbench.cli import main

from .conftest import write_run


@pytest.fixture
def runs(tmp_path):
    baseline = write_run(tmp_path / "baseline", calibration_seconds=0.02)
    current = tmp_path / "current"
    shutil.copytree(baseline, current)
    return baseline, current


def test_compare_passes_identical_runs_and_writes_markdown_and_json(runs, tmp_path, capsys):
    code = main(["compare", str(runs[0]), str(runs[1]), "--out", str(tmp_path / "gate.md"),
                 "--json", str(tmp_path / "gate.json")])
    assert code == 0
    assert "✅ PASS" in (tmp_path / "gate.md").read_text()
    assert json.loads((tmp_path / "gate.json").read_text())["passed"] is True
    assert "locbench gate" in capsys.readouterr().out


def test_compare_fails_a_seeded_regression_with_exit_1(runs, tmp_path):
    from .test_compare import edit_frames, scale_column

    edit_frames(runs[1], "vlad", scale_column("latency_ms", 2.0))
    assert main(["compare", str(runs[0]), str(runs[1]), "--json", str(tmp_path / "gate.json")]) == 1
    gate = json.loads((tmp_path / "gate.json").read_text())
    assert [(c["method"], c["metric"]) for c in gate["checks"] if c["verdict"] == "regression"] == \
        [("vlad", "latency p50, wall time")]
    # A looser latency limit lets the same pair pass.
    assert main(["compare", str(runs[0]), str(runs[1]), "--max-latency-increase", "150%", "-q"]) == 0


def test_compare_bare_number_limit_is_exit_2_with_the_fix(runs, capsys):
    assert main(["compare", str(runs[0]), str(runs[1]), "--max-error-increase", "0.1"]) == 2
    err = capsys.readouterr().err
    assert "ambiguous" in err and "'0.1%'" in err and "'0.1x'" in err and "Traceback" not in err
    assert main(["compare", str(runs[0]), str(runs[1]), "--max-error-increase", "0.1x", "-q"]) == 0


@pytest.mark.parametrize("content, words", [
    (b"[" * 100_000 + b"]" * 100_000, "nested too deeply"),
    (b'{"schema_version": 1, "name": "\xff\xfe"}', "not UTF-8"),
    (b'{"schema_version": 1,', "not valid JSON"),
])
def test_malformed_results_json_is_exit_2_without_traceback(runs, capsys, content, words):
    (runs[1] / "results.json").write_bytes(content)
    for command in (["compare", str(runs[0]), str(runs[1])], ["report", str(runs[1]), "--no-plots"],
                    ["show", str(runs[1])]):
        assert main(command) == 2
        err = capsys.readouterr().err
        assert words in err and "Traceback" not in err


def test_oversized_results_json_is_exit_2(runs, capsys, monkeypatch):
    import locbench.results as runfolder

    monkeypatch.setattr(runfolder, "MAX_JSON_BYTES", 1000)
    assert main(["compare", str(runs[0]), str(runs[1])]) == 2
    assert "over the 1,000-byte limit" in capsys.readouterr().err


def test_compare_out_writes_a_pr_comment_with_the_report_folded(runs, tmp_path):
    from .test_compare import add_to_column, edit_frames

    edit_frames(runs[1], "kiss", add_to_column("translation_error_m", 0.3))
    assert main(["compare", str(runs[0]), str(runs[1]), "--out", str(tmp_path / "gate.md"), "--append-report"]) == 1
    text = (tmp_path / "gate.md").read_text()
    assert text.startswith("## locbench gate: ❌ FAIL: 4 regressions in 1 method (kiss: 4); 37 of 41 checks passed")
    assert text.index("### Regressions") < text.index("<details><summary>Passed")
    assert "baseline `0123456789ab`" in text and "current `0123456789ab`" in text
    assert "Full report of the current run" in text and "![" not in text


def test_compare_bad_input_is_exit_2(runs, tmp_path, capsys):
    assert main(["compare", str(runs[0]), str(tmp_path / "nowhere")]) == 2
    assert "nowhere" in capsys.readouterr().err
    assert main(["compare", str(runs[0]), str(runs[1]), "--max-error-increase", "lots"]) == 2


def test_report_rerenders_a_run(runs, capsys):
    shutil.rmtree(runs[0] / "reports", ignore_errors=True)
    assert main(["report", str(runs[0]), "--no-plots"]) == 0
    assert (runs[0] / "reports" / "report.md").is_file()
    assert (runs[0] / "reports" / "report.html").is_file()
    assert "report.md" in capsys.readouterr().out


def test_scale_command_with_fake_localizers(tmp_path, monkeypatch):
    import locbench.plugins

    from .test_scale import FakeConfig, Regressor, Retrieval, make_dataset
    from locbench.registry import Registry

    registry = Registry()
    registry.add_localizer("regressor", Regressor, FakeConfig)
    registry.add_localizer("retrieval", Retrieval, FakeConfig)
    registry.add_dataset("fake", lambda options: make_dataset())
    monkeypatch.setattr(locbench.plugins, "get_registry", lambda: registry)
    (tmp_path / "configs.yaml").write_text("retrieval: {weights_bytes: 0}\n")
    code = main(["scale", "--methods", "regressor,retrieval", "--dataset", "fake", "--sizes", "40,80,160",
                 "--queries", "3", "--repeats", "1", "--config", str(tmp_path / "configs.yaml"),
                 "--out", str(tmp_path / "scale")])
    assert code == 0
    result = json.loads((tmp_path / "scale" / "scale.json").read_text())
    assert result["methods"]["regressor"]["storage"]["complexity"] == "O(1)"
    assert result["methods"]["retrieval"]["storage"]["complexity"] == "O(n)"  # no weights: pure database
    assert (tmp_path / "scale" / "scale.png").is_file()
    assert main(["scale", "--methods", "nope", "--dataset", "fake"]) == 2
    assert main(["scale", "--methods", "regressor", "--dataset", "fake", "--sizes", "a,b"]) == 2


def test_ci_example_workflow_uses_real_compare_options():
    import re
    from pathlib import Path

    import yaml

    root = Path(__file__).resolve().parents[2]
    workflow = root / "examples" / "ci-github-actions" / "locbench-gate.yml"
    data = yaml.safe_load(workflow.read_text())
    scripts = "\n".join(step.get("run", "") for step in data["jobs"]["gate"]["steps"])
    compare_call = scripts[scripts.index("locbench compare"):].split("\n\n")[0]
    used = set(re.findall(r"(--[a-z-]+)", compare_call.split("code=$?")[0]))
    from locbench.reports.cli import compare_command
    import inspect

    declared = set()
    for param in inspect.signature(compare_command).parameters.values():
        default = param.default
        declared.update(getattr(default, "param_decls", None) or [f"--{param.name.replace('_', '-')}"])
    assert used and used <= declared, used - declared
