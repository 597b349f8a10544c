"""Interruption of the real CLI: `locbench run` in a subprocess is SIGKILLed (or sent SIGINT) while
its second, slow method is localizing; `locbench run --resume DIR` then finishes the run. Nothing
already computed is lost or recomputed, results.json equals that of an uninterrupted run apart
from timing fields, and no temporary file is left in the run folder."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from locbench.testing import tiny_dataset

TIMING_KEYS = {"latency_ms", "hz", "fit_seconds", "peak_rss_bytes", "fit_cached", "created"}

PLUGIN = textwrap.dedent('''
    import os, time
    from pathlib import Path
    from locbench import hookimpl
    from locbench_baselines.mean_pose import MeanPoseConfig, MeanPoseLocalizer


    class Slow(MeanPoseLocalizer):
        """mean-pose that takes 0.2 s a frame and leaves a mark per call (for the test to watch)."""

        def localize(self, cloud):
            marks = Path(os.environ["LOCBENCH_TEST_MARKS"])
            marks.mkdir(exist_ok=True)
            (marks / f"{time.monotonic_ns()}").touch()
            time.sleep(0.2)
            return super().localize(cloud)


    @hookimpl
    def locbench_register_localizers(registry):
        registry.add_localizer("slow", Slow, MeanPoseConfig)
''')


def strip_timing(obj):
    if isinstance(obj, dict):
        return {k: strip_timing(v) for k, v in obj.items() if k not in TIMING_KEYS}
    if isinstance(obj, list):
        return [strip_timing(v) for v in obj]
    return obj


@pytest.fixture
def setup(tmp_path):
    """A folder dataset (map/, query/), an entry-point plugin with the slow method, a run config."""
    data = tmp_path / "data"
    tiny = tiny_dataset(0)
    for name, seq in (("map", tiny.split("map")[0]), ("query", tiny.split("query")[0])):
        (data / name).mkdir(parents=True)
        for i in range(len(seq)):
            seq[i].points.astype(np.float32).tofile(data / name / f"{i:06d}.bin")
        rows = [" ".join(f"{v:.9f}" for v in m[:3, :4].reshape(-1)) for m in seq.frame_poses]
        (data / name / "poses.txt").write_text("\n".join(rows) + "\n")
    plugin_dir = tmp_path / "plugin"
    plugin_dir.mkdir()
    (plugin_dir / "locbench_slow_test_plugin.py").write_text(PLUGIN)
    info = plugin_dir / "locbench_slow_test_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: locbench-slow-test-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[locbench]\nslowtest = locbench_slow_test_plugin\n")
    config = tmp_path / "run.yaml"
    config.write_text(f'dataset: "folder:{data}"\nsplits: {{map: [map], query: [query]}}\n'
                      "methods: [mean-pose, slow]\nwarmup_frames: 1\nreports: false\nframe_timeout_s: 30\n")
    return tmp_path, config


def cli_env(tmp_path: Path, cache: str) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "LOCBENCH_DISABLE_PLUGIN_AUTOLOAD"}
    env.update(LOCBENCH_CACHE_DIR=str(tmp_path / cache), LOCBENCH_PLUGINS="slowtest",
               LOCBENCH_TEST_MARKS=str(tmp_path / f"marks-{cache}"), OMP_NUM_THREADS="1",
               PYTHONPATH=os.pathsep.join([str(tmp_path / "plugin"), env.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    return env


def locbench(args, env, **kw):
    return subprocess.run([sys.executable, "-m", "locbench.cli", *args], env=env, capture_output=True, text=True,
                          timeout=120, **kw)


def start_and_interrupt(tmp_path: Path, config: Path, run: Path, env: dict, sig: int) -> subprocess.Popen:
    """Start `locbench run`; once mean-pose's frames CSV exists and the slow method has localized
    three frames, send `sig`. Returns the finished process."""
    proc = subprocess.Popen([sys.executable, "-m", "locbench.cli", "run", "--config", str(config), "--out", str(run)],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    marks = Path(env["LOCBENCH_TEST_MARKS"])
    deadline = time.monotonic() + 90
    try:
        while not ((run / "frames" / "mean-pose" / "query.csv").is_file()
                   and marks.is_dir() and len(list(marks.iterdir())) >= 3):
            if proc.poll() is not None:
                raise AssertionError(f"the run ended before it could be interrupted: {proc.communicate()}")
            if time.monotonic() > deadline:
                raise AssertionError("the slow method never started")
            time.sleep(0.02)
        proc.send_signal(sig)
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc


def check_resumed(tmp_path: Path, config: Path, run: Path, env: dict) -> None:
    mean_csv = (run / "frames" / "mean-pose" / "query.csv").read_bytes()
    assert not (run / "frames" / "slow" / "query.csv").exists()  # interrupted mid-sequence
    resumed = locbench(["run", "--resume", str(run)], env)
    assert resumed.returncode == 0, resumed.stderr
    assert "mean-pose: all sequences done, kept" in resumed.stdout
    assert (run / "frames" / "mean-pose" / "query.csv").read_bytes() == mean_csv  # kept, not recomputed

    full_run = tmp_path / "full"
    if not full_run.exists():
        full = locbench(["run", "--config", str(config), "--out", str(full_run)], cli_env(tmp_path, "cache-full"))
        assert full.returncode == 0, full.stderr
    expected = json.loads((full_run / "results.json").read_text())
    got = json.loads((run / "results.json").read_text())
    assert got["methods"]["slow"]["summary"]["frames"] == 8
    assert strip_timing(got) == strip_timing(expected)
    leftovers = [str(p.relative_to(run)) for p in run.rglob("*") if ".tmp" in p.name or p.name.endswith(".heartbeat")]
    assert leftovers == []


@pytest.mark.slow
def test_sigkill_mid_run_then_resume_gives_the_uninterrupted_results(setup):
    tmp_path, config = setup
    run = tmp_path / "part"
    env = cli_env(tmp_path, "cache-part")
    proc = start_and_interrupt(tmp_path, config, run, env, signal.SIGKILL)
    assert proc.returncode == -signal.SIGKILL
    json.loads((run / "results.json").read_text())  # whatever was there at the kill is whole JSON
    check_resumed(tmp_path, config, run, env)


@pytest.mark.slow
def test_ctrl_c_mid_run_exits_130_and_resumes(setup):
    tmp_path, config = setup
    run = tmp_path / "part"
    env = cli_env(tmp_path, "cache-part")
    proc = start_and_interrupt(tmp_path, config, run, env, signal.SIGINT)
    assert proc.returncode == 130
    partial = json.loads((run / "results.json").read_text())
    assert partial["methods"]["mean-pose"]["status"] == "ok"  # nothing computed was lost
    check_resumed(tmp_path, config, run, env)
