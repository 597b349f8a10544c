"""The `datasets` CLI sub-app (list, info --plot) and the `generate` command locbench.sim.cli adds
to it when locbench.cli mounts the sub-apps."""

import json

from typer.testing import CliRunner

from locbench.cli import app as main_app
from locbench.datasets.cli import app
from .dataset_writers import pose, random_scan, write_folder_sequence

runner = CliRunner()


def test_list_names_worlds_and_loaders():
    result = runner.invoke(app, ["list"])
    assert result.exit_code == 0, result.output
    for name in ("synthetic-town", "synthetic-room", "kitti", "oxford", "vreloc", "nclt", "folder"):
        assert name in result.output


def test_info_json_and_plot(tmp_path):
    import numpy as np

    rng = np.random.default_rng(0)
    for name in ("a", "b"):
        write_folder_sequence(tmp_path / "data" / name, [random_scan(rng) for _ in range(3)],
                              [pose(i, 0, 0) for i in range(3)])
    png = tmp_path / "out" / "info.png"
    result = runner.invoke(app, ["info", f"folder:{tmp_path / 'data'}", "--json", "--plot", str(png)])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.output[: result.output.rindex("}") + 1])
    assert summary["sequences"]["a"]["frames"] == 3 and summary["sequences"]["a"]["route_m"] == 2.0
    assert summary["sequences"]["b"]["role"] == "query" and summary["sequences"]["a"]["points_per_scan"] == 500
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_generate_quick_room_into_a_cache(tmp_path):
    args = ["datasets", "generate", "synthetic-room", "--size", "quick", "--out", str(tmp_path), "--no-progress"]
    first = runner.invoke(main_app, args)
    assert first.exit_code == 0, first.output
    report = json.loads(first.output)
    assert report["generated_now"] and report["scans"] == 18 * 16 and report["disk_mb"] > 1
    second = json.loads(runner.invoke(main_app, args).output)
    assert not second["generated_now"] and second["folder"] == report["folder"]


def test_generate_rejects_loaders():
    from locbench.errors import UnknownNameError

    result = runner.invoke(main_app, ["datasets", "generate", "kitti"])
    assert isinstance(result.exception, UnknownNameError)
