"""Tables and written reports of a run folder."""

from __future__ import annotations

import json

import pytest

from locbench.errors import ResultsError
from locbench.reports import load_run, write_reports
from locbench.reports.tables import (accuracy_data, accuracy_tables, method_table, recall_table,
                                     table_to_markdown, table_to_rich)

from .conftest import write_run


def test_accuracy_table_rows_are_sequences_plus_average_and_groups_split(run_dir):
    run = load_run(run_dir)
    tables = accuracy_tables(run)
    assert [t.title.split(":")[0] for t in tables] == ["Single-shot methods", "Sequential methods"]
    single, sequential = tables
    assert single.columns == ["Sequence", "pointloc", "vlad"]
    assert sequential.columns == ["Sequence", "kiss"]
    assert [row[0] for row in single.rows] == ["full6", "town/loop2", "Average"]
    data = accuracy_data(run)
    pl = data["methods"]["pointloc"]
    mean_of_rows = (pl["sequences"]["full6"]["translation_m"] + pl["sequences"]["town/loop2"]["translation_m"]) / 2
    assert pl["average"]["translation_m"] == pytest.approx(mean_of_rows)
    assert single.rows[2][1].startswith(f"{mean_of_rows:.3f} m")
    # pointloc (about 2 m) beats vlad (about 5 m) on every row: bold goes to column 1.
    assert {(r, 1) for r in range(3)} == single.emphasis
    # vlad had failed frames: its cells are marked and a note explains the mark.
    assert single.rows[0][2].endswith("†") and any("†" in n for n in single.notes)


def test_indoor_runs_report_the_median(tmp_path):
    run = load_run(write_run(tmp_path / "indoor", environment="indoor"))
    assert run.error_statistic == "median"
    data = accuracy_data(run)
    stats = json.loads((tmp_path / "indoor" / "results.json").read_text())
    median = stats["methods"]["pointloc"]["sequences"]["full6"]["translation_error_m"]["median"]
    assert data["methods"]["pointloc"]["sequences"]["full6"]["translation_m"] == median
    assert "median" in accuracy_tables(run)[0].title


def test_method_table_marks_failed_methods_and_shows_place_recognition(tmp_path):
    run = load_run(write_run(tmp_path / "r", failed_methods=("vlad",)))
    table = method_table(run)
    assert "PR R@1" not in table.columns  # only the failed vlad was a retrieval method
    rows = {row[0]: row for row in table.rows}
    assert rows["vlad"][2].startswith("failed: RuntimeError: out of memory")
    assert rows["kiss"][1] == "sequential" and rows["pointloc"][1] == "single"
    assert rows["pointloc"][5] == "12.4 MiB"
    accuracy = accuracy_tables(run)[0]
    assert all(row[2] == "failed" for row in accuracy.rows)


def test_recall_table_has_place_recognition_columns_when_present(run_dir):
    table = recall_table(load_run(run_dir))
    assert table.columns[-2:] == ["PR R@1", "PR R@1%"]
    rows = {row[0]: row for row in table.rows}
    assert rows["vlad"][-2] == "60.0%" and rows["pointloc"][-2] == "–"


def test_markdown_and_rich_renderers(run_dir):
    run = load_run(run_dir)
    md = table_to_markdown(accuracy_tables(run)[0])
    lines = md.splitlines()
    assert lines[0].startswith("### Single-shot methods")
    assert lines[2] == "| Sequence | pointloc | vlad |"
    assert "**" in md
    from rich.console import Console

    console = Console(width=200, record=True)
    console.print(table_to_rich(method_table(run)))
    assert "pointloc" in console.export_text()


def test_write_reports_writes_markdown_html_json_and_plots(run_dir):
    paths = write_reports(run_dir)
    for key in ("markdown", "html", "json", "plot:error_cdf", "plot:trajectory_full6",
                "plot:trajectory_town__loop2"):
        assert paths[key].exists() and paths[key].stat().st_size > 0, key
    assert paths["plot:error_cdf"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = paths["markdown"].read_text()
    assert "![error_cdf](plots/error_cdf.png)" in md and len(md) < 65536
    html = paths["html"].read_text()
    assert "data:image/png;base64," in html and 'src="plots/' not in html
    report = json.loads(paths["json"].read_text())
    assert report["accuracy"]["statistic"] == "mean"
    assert {m["method"] for m in report["methods"]} == {"pointloc", "vlad", "kiss"}


def test_bad_run_folders_raise_results_error(tmp_path):
    with pytest.raises(ResultsError, match="not found"):
        load_run(tmp_path)
    (tmp_path / "results.json").write_text("{not json")
    with pytest.raises(ResultsError, match="not valid JSON"):
        load_run(tmp_path)
    (tmp_path / "results.json").write_text(json.dumps({"schema_version": 99, "methods": {}}))
    with pytest.raises(ResultsError, match="unknown schema_version 99"):
        load_run(tmp_path)
    (tmp_path / "results.json").write_text(json.dumps({"schema_version": 1, "methods": []}))
    with pytest.raises(ResultsError, match="'methods' must be an object"):
        load_run(tmp_path)


def test_rpe_table_lists_sequential_methods_only(run_dir):
    from locbench.reports.tables import rpe_table, run_tables

    table = rpe_table(load_run(run_dir))
    assert table.columns == ["Method", "10m"] and [r[0] for r in table.rows] == ["kiss"]
    assert table.rows[0][1] == "1.00%, 0.0100°/m"
    assert any(t.title.startswith("Sequential methods: relative") for t in run_tables(load_run(run_dir)))


def test_a_corrupt_pose_file_skips_plots_but_writes_the_tables(run_dir):
    (run_dir / "poses" / "groundtruth" / "groundtruth.full6.kitti.txt").write_text("1 2 3 4 5\n")
    with pytest.warns(UserWarning, match="plots skipped"):
        paths = write_reports(run_dir)
    assert paths["markdown"].is_file() and "kiss" in paths["markdown"].read_text()


def test_new_plots_are_written_and_linked_only_when_they_exist(run_dir):
    paths = write_reports(run_dir)
    for key in ("plot:error_route_full6", "plot:error_frames_town__loop2", "plot:pareto"):
        assert paths[key].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", key
    from locbench.reports.markdown import render_markdown

    run = load_run(run_dir)
    md = render_markdown(run, {"gone": run_dir / "reports" / "plots" / "missing.png"})
    assert "missing.png" not in md and "![" not in md


def test_pareto_front_keeps_methods_no_other_beats_in_both():
    from locbench.reports.plots import pareto_front

    # (latency, error): b is slower and worse than a; c is slow but the most accurate
    assert pareto_front([(1.0, 0.5), (2.0, 0.6), (10.0, 0.003)]) == [0, 2]


def test_html_shows_method_configs_and_escapes_names(tmp_path):
    root = write_run(tmp_path / "r", {"<script>x|y</script>": {"error_m": 1.0}})
    data = json.loads((root / "results.json").read_text())
    data["methods"]["<script>x|y</script>"]["config"] = {"bins": 32, "note": "<b>"}
    (root / "results.json").write_text(json.dumps(data))
    paths = write_reports(root, with_plots=False)
    html = paths["html"].read_text()
    assert "Method configs" in html and "&quot;bins&quot;: 32" in html
    assert "<script>" not in html and "&lt;script&gt;" in html
    md = paths["markdown"].read_text()
    assert "<script>" not in md and "&lt;script&gt;x\\|y&lt;/script&gt;" in md


def test_failed_method_error_text_cannot_break_the_markdown(tmp_path):
    root = write_run(tmp_path / "r", {"m": {"error_m": 1.0}}, failed_methods=("m",))
    data = json.loads((root / "results.json").read_text())
    data["methods"]["m"]["error"] = "Traceback\n```\n</details><img src=x onerror=alert(1)>"
    (root / "results.json").write_text(json.dumps(data))
    from locbench.reports.markdown import render_markdown

    md = render_markdown(load_run(root))
    assert "<summary>m: &lt;/details&gt;&lt;img" in md
    assert "\n````\n" in md  # the fence outgrows the backticks inside the error


def test_small_errors_print_in_millimetres_and_seeds_print_intervals(tmp_path):
    from locbench.reports.tables import error_table, format_metres

    assert format_metres(0.0033) == "3.3 mm" and format_metres(0.475) == "0.475 m" and format_metres(29.1) == "29.10 m"
    root = write_run(tmp_path / "r", {"icp": {"error_m": 0.003}})
    data = json.loads((root / "results.json").read_text())
    summary = data["methods"]["icp"]["summary"]["translation_error_m"]
    summary["ci95"] = {"mean": [summary["mean"] - 0.001, summary["mean"] + 0.001]}
    (root / "results.json").write_text(json.dumps(data))
    (root / "manifest.json").write_text(json.dumps({"seeds": [0, 1, 2]}))
    table = error_table(load_run(root))
    assert table.rows[0][1].endswith("mm ± 1.0 mm")
    assert any("3 seeds (0, 1, 2)" in note for note in table.notes)
    assert "0.00 m" not in table_to_markdown(accuracy_tables(load_run(root))[0])
