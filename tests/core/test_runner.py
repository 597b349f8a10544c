"""The runner on the tiny dataset: results shape, fit cache, failures, interruption and resume."""

import json
from pathlib import Path

import numpy as np
import pytest

from locbench.config import StrictModel
from locbench.errors import ConfigError, LocalizerError, ResultsError
from locbench.plugins import load_plugins
from locbench.protocols import Localizer
from locbench.results import RunFolder, validate_results
from locbench.runner import RunConfig, run_benchmark
from locbench.testing import tiny_dataset
from locbench.types import Dataset, Pose, Splits


TIMING_KEYS = {"latency_ms", "hz", "fit_seconds", "peak_rss_bytes", "fit_cached", "created"}


class NoConfig(StrictModel):
    pass


class OracleOffset(Localizer):
    """Answers the nearest map pose shifted by 0.1 m; fails on every 5th call; counts fits."""

    fits = 0

    def fit(self, map_sequences, context):
        type(self).fits += 1
        self.poses = np.concatenate([s.frame_poses for s in map_sequences])
        self.calls = 0

    def reset(self, sequence):
        self.calls = 0

    def localize(self, cloud):
        self.calls += 1
        if self.calls % 5 == 0:
            raise LocalizerError("no convergence")
        m = self.poses[0].copy()
        m[0, 3] += 0.1
        return Pose(m)

    def storage_bytes(self):
        return self.poses.nbytes

    def save(self, directory):
        np.save(Path(directory) / "poses.npy", self.poses)

    def load(self, directory):
        self.poses = np.load(Path(directory) / "poses.npy")
        self.calls = 0


class BrokenFit(OracleOffset):
    def fit(self, map_sequences, context):
        raise RuntimeError("fit exploded")


class NaNPose(OracleOffset):
    def localize(self, cloud):
        return Pose(np.full((4, 4), np.nan))


def two_query_dataset(options=None) -> Dataset:
    tiny = tiny_dataset(0)
    seqs = dict(tiny.sequences)
    seqs["query2"] = tiny.sequences["query"].subset(np.arange(6), name="query2")
    return Dataset("tiny2", seqs, Splits(tiny.splits.map, tiny.splits.validation, ("query", "query2")),
                   dict(tiny.metadata))


@pytest.fixture
def registry():
    reg = load_plugins(autoload=False).registry
    reg.add_localizer("oracle", OracleOffset, NoConfig)
    reg.add_localizer("broken-fit", BrokenFit, NoConfig)
    reg.add_localizer("nan-pose", NaNPose, NoConfig)
    reg.add_dataset("tiny2", two_query_dataset)
    return reg


def config(tmp_path, methods, **kw):
    return RunConfig(dataset="tiny2", methods=methods, cache_dir=str(tmp_path / "cache"), warmup_frames=1,
                     reports=False, **kw)


def strip_timing(obj):
    if isinstance(obj, dict):
        return {k: strip_timing(v) for k, v in obj.items() if k not in TIMING_KEYS}
    if isinstance(obj, list):
        return [strip_timing(v) for v in obj]
    return obj


def test_run_writes_the_documented_folder(tmp_path, registry):
    outcome = run_benchmark(config(tmp_path, ["mean-pose", "oracle"]), registry=registry, out_dir=tmp_path / "run",
                            progress=False)
    results = outcome.results
    assert validate_results(results) == []
    mean = results["methods"]["mean-pose"]
    assert mean["status"] == "ok" and mean["storage_bytes"] == 128 and mean["sequential"] is False
    assert set(mean["sequences"]) == {"query", "query2"}
    assert mean["summary"]["frames"] == 8 + 6
    oracle = results["methods"]["oracle"]["summary"]
    assert oracle["failed_frames"] == 2 and oracle["failure_reasons"] == {"LocalizerError": 2}
    run = tmp_path / "run"
    for path in ("config.yaml", "manifest.json", "frames/oracle/query.csv", "poses/oracle/oracle.query.kitti.txt",
                 "poses/oracle/oracle.query.tum.txt", "poses/groundtruth/groundtruth.query.kitti.txt", "methods/oracle.json"):
        assert (run / path).is_file(), path
    manifest = json.loads((run / "manifest.json").read_text())
    assert manifest["seed"] == 0 and manifest["threads"] >= 1 and "numpy" in manifest["versions"]
    # The KITTI pose file has one 12-number row per successful frame.
    rows = (run / "poses/oracle/oracle.query.kitti.txt").read_text().splitlines()
    assert len(rows) == 8 - 1 and len(rows[0].split()) == 12


def test_mean_pose_answers_the_mean_map_position(tmp_path, registry):
    outcome = run_benchmark(config(tmp_path, ["mean-pose"]), registry=registry, out_dir=tmp_path / "r", progress=False)
    records = RunFolder(outcome.run_dir).read_sequence("mean-pose", "query")
    tiny = tiny_dataset(0)
    map_mean = np.concatenate([s.frame_poses for s in tiny.split("map")])[:, :3, 3].mean(axis=0)
    np.testing.assert_allclose(records[0].est[:3, 3], map_mean, atol=1e-6)


def test_fit_is_cached_across_runs(tmp_path, registry):
    OracleOffset.fits = 0
    run_benchmark(config(tmp_path, ["oracle"]), registry=registry, out_dir=tmp_path / "a", progress=False)
    second = run_benchmark(config(tmp_path, ["oracle"]), registry=registry, out_dir=tmp_path / "b", progress=False)
    assert OracleOffset.fits == 1
    assert second.results["methods"]["oracle"]["fit_cached"] is True
    run_benchmark(config(tmp_path, ["oracle"], seed=1), registry=registry, out_dir=tmp_path / "c", progress=False)
    assert OracleOffset.fits == 2  # another seed is another fit


def test_failing_methods_are_recorded_and_the_run_goes_on(tmp_path, registry):
    outcome = run_benchmark(config(tmp_path, ["broken-fit", "nan-pose", "mean-pose"]), registry=registry,
                            out_dir=tmp_path / "run", progress=False)
    methods = outcome.results["methods"]
    assert methods["broken-fit"]["status"] == "failed" and "fit exploded" in methods["broken-fit"]["error"]
    nan = methods["nan-pose"]["summary"]
    assert nan["failed_frames"] == nan["frames"] == 14
    assert list(nan["failure_reasons"]) == ["invalid pose"]
    assert nan["recall"]["5m_10deg"] == 0.0
    assert methods["mean-pose"]["status"] == "ok"


def test_interrupted_run_resumes_to_the_same_results(tmp_path, registry, monkeypatch):
    full = run_benchmark(config(tmp_path, ["mean-pose", "oracle"]), registry=registry, out_dir=tmp_path / "full",
                         progress=False)

    import locbench.runner.run as runner_module

    real = runner_module.run_sequence
    calls = {"n": 0}

    def interrupted(localizer, sequence, **kw):
        calls["n"] += 1
        if calls["n"] == 3:  # mean-pose done (2 sequences); killed during oracle's first
            raise KeyboardInterrupt
        return real(localizer, sequence, **kw)

    monkeypatch.setattr(runner_module, "run_sequence", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_benchmark(config(tmp_path, ["mean-pose", "oracle"]), registry=registry, out_dir=tmp_path / "part",
                      progress=False)
    partial = json.loads((tmp_path / "part" / "results.json").read_text())
    assert partial["methods"]["mean-pose"]["status"] == "ok"  # nothing computed was lost
    monkeypatch.setattr(runner_module, "run_sequence", real)
    resumed = run_benchmark(config(tmp_path, ["mean-pose", "oracle"]), registry=registry, out_dir=tmp_path / "part",
                            resume=True, progress=False)
    assert strip_timing(resumed.results) == strip_timing(full.results)


def test_existing_run_folder_is_not_overwritten(tmp_path, registry):
    run_benchmark(config(tmp_path, ["mean-pose"]), registry=registry, out_dir=tmp_path / "run", progress=False)
    with pytest.raises(ResultsError, match="--resume"):
        run_benchmark(config(tmp_path, ["mean-pose"]), registry=registry, out_dir=tmp_path / "run", progress=False)


def test_unknown_config_keys_are_rejected(tmp_path):
    from locbench.runner import load_run_config

    path = tmp_path / "run.yaml"
    path.write_text("methods: [mean-pose]\nmethdos: []\n")
    with pytest.raises(ConfigError, match="unknown key 'methdos'"):
        load_run_config(path)
    path.write_text("methods:\n  - {name: a, localizer: mean-pose, config: {}}\n  - {name: a}\n")
    with pytest.raises(ConfigError, match="unique"):
        load_run_config(path).method_entries()


def test_method_config_typos_fail_before_running(tmp_path, registry):
    cfg = config(tmp_path, [{"name": "mean-pose", "config": {"bogus": 1}}])
    with pytest.raises(ConfigError, match="unknown key 'bogus'"):
        run_benchmark(cfg, registry=registry, out_dir=tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


class RemembersItsSavePath(OracleOffset):
    """storage_bytes() stats the file save() wrote, as a weights-file localizer does."""

    def save(self, directory):
        super().save(directory)
        self.saved = Path(directory) / "poses.npy"

    def load(self, directory):
        super().load(directory)
        self.saved = Path(directory) / "poses.npy"

    def storage_bytes(self):
        return self.saved.stat().st_size


def test_a_fresh_fit_is_evaluated_from_the_cache_entry_not_the_temp_folder(tmp_path, registry):
    registry.add_localizer("remembers", RemembersItsSavePath, NoConfig)
    outcome = run_benchmark(config(tmp_path, ["remembers"]), registry=registry, out_dir=tmp_path / "run",
                            progress=False)
    method = outcome.results["methods"]["remembers"]
    assert method["status"] == "ok" and method["fit_cached"] is False and method["storage_bytes"] > 0
