"""The example plugin, installed as a real package: entry-point discovery, the env switches, the
contract suite through the registry, `locbench plugins`, `locbench run` and its own tests.

It is pip-installed (offline, no build isolation) from a copy into a temporary --target folder; that
folder goes on sys.path (in-process tests) or PYTHONPATH (subprocesses), so the test environment's
own site-packages are never changed and importlib.metadata finds the package's entry points.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from locbench.plugins import ALLOW_LIST_ENV, DISABLE_AUTOLOAD_ENV, ENTRY_POINT_GROUP, load_plugins
from locbench.testing import check_registered

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "examples" / "locbench-example-plugin"
DISTRIBUTION = "locbench-example-plugin"


@pytest.fixture(scope="module")
def site_dir(tmp_path_factory) -> Path:
    """A folder holding the installed example plugin (package + dist-info with entry points)."""
    if importlib.util.find_spec("setuptools") is None:
        pytest.fail("setuptools is needed in the test environment to build the example plugin")
    work = tmp_path_factory.mktemp("example-plugin")
    source = work / "source"  # build from a copy: setuptools writes build/ and egg-info next to it
    shutil.copytree(EXAMPLE, source, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    target = work / "site"
    proc = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                           "--no-build-isolation", "--no-index", "--disable-pip-version-check",
                           "--target", str(target), str(source)], capture_output=True, text=True)
    assert proc.returncode == 0, f"pip install of the example plugin failed:\n{proc.stdout}\n{proc.stderr}"
    return target


@pytest.fixture
def on_path(site_dir, monkeypatch):
    """The installed plugin importable in this process; its modules are forgotten afterwards."""
    monkeypatch.syspath_prepend(str(site_dir))
    monkeypatch.delenv(DISABLE_AUTOLOAD_ENV, raising=False)
    monkeypatch.delenv(ALLOW_LIST_ENV, raising=False)
    yield site_dir
    for name in [m for m in sys.modules if m.startswith("locbench_example_plugin")]:
        del sys.modules[name]
    importlib.invalidate_caches()


def subprocess_env(site_dir: Path, tmp_path: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in (DISABLE_AUTOLOAD_ENV, ALLOW_LIST_ENV)}
    env.update(PYTHONPATH=os.pathsep.join([str(site_dir), env.get("PYTHONPATH", "")]).rstrip(os.pathsep),
               LOCBENCH_CACHE_DIR=str(tmp_path / "cache"), COLUMNS="250", NO_COLOR="1")
    return env


def locbench_command() -> list[str]:
    script = Path(sys.executable).parent / "locbench"
    return [str(script)] if script.exists() else [sys.executable, "-m", "locbench.cli"]


def test_entry_point_is_in_the_locbench_group(on_path):
    points = {ep.name: ep for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}
    assert "example" in points, f"entry points of group {ENTRY_POINT_GROUP!r}: {sorted(points)}"
    assert points["example"].value == "locbench_example_plugin.plugin"
    assert points["example"].dist.metadata["Name"] == DISTRIBUTION


def test_plugin_manager_loads_it_with_its_package_metadata(on_path):
    loaded = load_plugins()
    info = next((p for p in loaded.plugins if p.name == "example"), None)
    assert info is not None, [p.name for p in loaded.plugins]
    assert (info.source, info.distribution, info.version) == ("entry point", DISTRIBUTION, "0.1.0")
    assert info.localizers == ["example-nn"] and info.datasets == ["example-tiny"]
    assert str(on_path) in info.location
    assert loaded.registry.localizer("example-nn").plugin == "example"


def test_env_switches_keep_it_out(on_path, monkeypatch):
    monkeypatch.setenv(DISABLE_AUTOLOAD_ENV, "1")
    assert "example-nn" not in load_plugins().registry.localizers
    monkeypatch.delenv(DISABLE_AUTOLOAD_ENV)
    monkeypatch.setenv(ALLOW_LIST_ENV, "some-other-plugin")
    assert "example-nn" not in load_plugins().registry.localizers
    monkeypatch.setenv(ALLOW_LIST_ENV, "some-other-plugin, example")
    assert "example-nn" in load_plugins().registry.localizers


def test_example_nn_passes_the_contract_through_the_registry(on_path):
    report = check_registered("example-nn", load_plugins().registry)
    assert all(r.status == "passed" for r in report.results), report.summary()


def test_locbench_plugins_lists_it(site_dir, tmp_path):
    proc = subprocess.run([*locbench_command(), "plugins"], capture_output=True, text=True,
                          env=subprocess_env(site_dir, tmp_path), timeout=120)
    assert proc.returncode == 0, proc.stderr
    row = next((line for line in proc.stdout.splitlines() if " example " in line), None)
    assert row is not None, proc.stdout
    for text in ("entry point", DISTRIBUTION, "0.1.0", "example-nn", "dataset example-tiny"):
        assert text in row, f"{text!r} missing from the row {row!r}"


def test_locbench_run_runs_example_nn(site_dir, tmp_path):
    config = tmp_path / "run.yaml"
    config.write_text("reports: false\n")
    run_dir = tmp_path / "run"
    proc = subprocess.run([*locbench_command(), "run", "--methods", "example-nn", "--dataset", "example-tiny",
                           "--config", str(config), "--out", str(run_dir)],
                          capture_output=True, text=True, env=subprocess_env(site_dir, tmp_path), timeout=300)
    assert proc.returncode == 0, f"stdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    results = json.loads((run_dir / "results.json").read_text())
    method = results["methods"]["example-nn"]
    assert (method["status"], method["plugin"], method["sequential"]) == ("ok", "example", False)
    assert method["storage_bytes"] > 0
    assert method["sequences"]["query"]["frames"] == 8
    assert method["sequences"]["query"]["failed_frames"] == 0


def test_the_example_plugins_own_tests_pass(site_dir, tmp_path):
    env = subprocess_env(site_dir, tmp_path)
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           str(EXAMPLE / "tests")], capture_output=True, text=True, env=env,
                          cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert " passed" in proc.stdout and "skipped" not in proc.stdout, proc.stdout[-2000:]
