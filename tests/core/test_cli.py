"""The CLI end to end on a plain-folder dataset the test writes: exit codes, run folder, show."""

import json


from locbench.cli import main


def test_run_show_and_exit_codes(folder_dataset, tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["run", "--methods", "mean-pose", "--dataset", f"folder:{folder_dataset}", "--map", "map",
                 "--query", "query", "--out", str(out)])
    assert code == 0, capsys.readouterr()
    results = json.loads((out / "results.json").read_text())
    assert results["methods"]["mean-pose"]["summary"]["frames"] == 8
    assert main(["show", str(out)]) == 0
    assert "mean-pose" in capsys.readouterr().out


def test_bad_usage_and_input_exit_2(folder_dataset, tmp_path, capsys):
    assert main(["run", "--methods", "no-such-method", "--dataset", f"folder:{folder_dataset}"]) == 2
    assert "valid methods" in capsys.readouterr().err
    assert main(["run", "--methods", "mean-pose", "--dataset", f"folder:{folder_dataset}", "--query", "nope",
                 "--out", str(tmp_path / "x")]) == 2
    assert main(["show", str(tmp_path)]) == 2
    assert main(["run", "--no-such-flag"]) == 2
    bad = tmp_path / "bad.yaml"
    bad.write_text("methods: [mean-pose]\nsede: 3\n")
    assert main(["run", "--config", str(bad)]) == 2
    assert "unknown key 'sede'" in capsys.readouterr().err


def test_resume_needs_a_run_folder(tmp_path, capsys):
    assert main(["run", "--resume", str(tmp_path)]) == 2
    assert "no config.yaml" in capsys.readouterr().err


def test_output_that_is_not_a_terminal_is_markdown_and_never_truncated(folder_dataset, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--methods", "mean-pose", "--dataset", f"folder:{folder_dataset}", "--map", "map",
                 "--query", "query", "--out", str(out), "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["show", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| Method | Kind | p50 ms |" in text and "…" not in text
    assert main(["plugins"]) == 0
    text = capsys.readouterr().out
    assert "| plugin | source | package | version | registered | location |" in text
    assert "locbench_baselines/plugin.py" in text and "…" not in text
