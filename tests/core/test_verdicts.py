"""Verdicts that cannot lie: sealed ground truth, a fit cache that is never stale, runs that never
hide a failure. Each test here failed on the code before the fix it guards."""

import json
import multiprocessing
import os
import stat
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from locbench.cli import main
from locbench.config import StrictModel
from locbench.errors import ConfigError, DatasetError, PluginError
from locbench.plugins import load_plugins
from locbench.protocols import Localizer
from locbench.registry import Dependency, Registry
from locbench.runner import FitCache, RunConfig, fit_method, run_benchmark
from locbench.testing import LocalizerContract, ground_truth_leaks, tiny_dataset
from locbench.types import Pose
from tests.entry_points import install_plugin

PLUGIN = textwrap.dedent('''
    import os, sys, time
    from locbench import hookimpl
    from locbench.config import StrictModel
    from locbench.testing import tiny_dataset
    from locbench_baselines.mean_pose import MeanPoseConfig, MeanPoseLocalizer


    class TrickConfig(StrictModel):
        trick: str = "none"
        on_call: int = 1


    class Tricky(MeanPoseLocalizer):
        """mean-pose with one misbehaviour on the n-th localize() call (warm-up calls count)."""

        def fit(self, map_sequences, context):
            if self.config.trick == "slow-fit":
                time.sleep(3600)
            if self.config.trick == "exit-in-fit":
                sys.exit(3)
            super().fit(map_sequences, context)

        def localize(self, cloud):
            self.calls = getattr(self, "calls", 0) + 1
            if self.calls == self.config.on_call:
                if self.config.trick == "os-exit":
                    os._exit(0)
                if self.config.trick == "sys-exit":
                    sys.exit(0)
                if self.config.trick == "hang":
                    time.sleep(3600)
                if self.config.trick == "retry":
                    while True:  # a retry loop that swallows every Exception
                        try:
                            time.sleep(3600)
                        except Exception:
                            pass
            return super().localize(cloud)


    @hookimpl
    def locbench_register_localizers(registry):
        registry.add_localizer("tricky", Tricky, TrickConfig)


    @hookimpl
    def locbench_register_datasets(registry):
        registry.add_dataset("tiny", lambda options: tiny_dataset(0))
''')


@pytest.fixture
def trick_registry(tmp_path, monkeypatch):
    """An entry-point plugin on sys.path, so a spawned (isolated) child finds it too."""
    install_plugin(tmp_path, monkeypatch, "locbench_trick_plugin", PLUGIN, "tricks")
    return load_plugins()


def trick_config(tmp_path, methods, **kw):
    values = dict(dataset="tiny", methods=methods, cache_dir=str(tmp_path / "cache"), warmup_frames=1,
                  reports=False)
    values.update(kw)
    return RunConfig(**values)


class NoConfig(StrictModel):
    pass


# ------------------------------------------------------------------- 1. sealed ground truth
class Snoop(Localizer):
    """Keeps everything it is handed, to look for the query split in it."""

    handed: dict = {}

    def fit(self, map_sequences, context):
        Snoop.handed = {"fit(context)": context, "fit(map_sequences)": map_sequences}
        self.pose = map_sequences[0].frame_poses[0]

    def reset(self, sequence):
        Snoop.handed["reset(sequence)"] = sequence

    def localize(self, cloud):
        Snoop.handed.setdefault("localize(cloud)", cloud)
        return Pose(self.pose)

    def storage_bytes(self):
        return 128

    def save(self, directory):
        np.save(Path(directory) / "pose.npy", self.pose)

    def load(self, directory):
        self.pose = np.load(Path(directory) / "pose.npy")


def test_the_runner_hands_no_query_ground_truth_to_a_method(tmp_path):
    registry = load_plugins(autoload=False).registry
    registry.add_localizer("snoop", Snoop, NoConfig)
    dataset = tiny_dataset(0)
    run_benchmark(RunConfig(dataset="synthetic-town", methods=["snoop"], cache_dir=str(tmp_path / "c"),
                            reports=False, isolate=False), registry=_with_tiny(registry), out_dir=tmp_path / "run",
                  progress=False)
    handed = Snoop.handed
    assert set(handed) == {"fit(context)", "fit(map_sequences)", "reset(sequence)", "localize(cloud)"}
    assert not hasattr(handed["fit(context)"], "dataset") and not hasattr(handed["fit(context)"], "registry")
    assert ground_truth_leaks(handed, dataset.split("query")) == []
    view = handed["reset(sequence)"]
    assert view.poses is None and view.sources is None and set(view.metadata) == {"environment"}
    assert len(view) == len(dataset.split("query")[0])
    with pytest.raises(Exception, match="one at a time"):
        view[0]


def _with_tiny(registry: Registry) -> Registry:
    """The registry with `synthetic-town` answered by the tiny dataset (seconds, not minutes)."""
    registry.datasets.pop("synthetic-town")
    registry.current_plugin = "test"
    registry.add_dataset("synthetic-town", lambda options: tiny_dataset(0))
    return registry


def test_the_contract_kit_catches_a_platform_that_leaks(monkeypatch):
    import locbench.runner.fitting as fitting

    real = fitting.build_fit_context

    def leaky(dataset, work_dir, **kw):
        context = real(dataset, work_dir, **kw)
        context.metadata["everything"] = dataset  # what FitContext.dataset used to be
        return context

    monkeypatch.setattr(fitting, "build_fit_context", leaky)
    registry = load_plugins(autoload=False).registry
    with LocalizerContract(lambda: registry.create("mean-pose")) as contract:
        result = contract.run("sealed_ground_truth")
    assert result.status == "failed" and "whole dataset" in result.message


# ------------------------------------------------------------------- 2. the fit cache
def _composite_registry(b_default: int = 1) -> Registry:
    class BConfig(StrictModel):
        level: int = b_default

    class AConfig(StrictModel):
        inner: dict = {}

    registry = load_plugins(autoload=False).registry
    registry.current_plugin = "test"
    registry.add_localizer("inner-b", lambda cfg: None, BConfig)
    registry.add_localizer("outer-a", lambda cfg, part: None, AConfig,
                           dependencies=lambda cfg: {"part": Dependency("inner-b", cfg.inner)})
    return registry


def _key(registry: Registry) -> str:
    from locbench.runner.fitcache import fit_key

    return fit_key(registry.closure("outer-a", {}), "data", {"kind": "tiny"}, 0)


def test_a_nested_default_or_sub_config_changes_the_composite_key():
    assert _key(_composite_registry(1)) == _key(_composite_registry(1))
    assert _key(_composite_registry(1)) != _key(_composite_registry(2))
    registry = _composite_registry(1)
    from locbench.runner.fitcache import fit_key

    other = fit_key(registry.closure("outer-a", {"inner": {"level": 5}}), "data", {"kind": "tiny"}, 0)
    assert other != _key(registry)


def test_editing_a_dependency_s_code_changes_the_icp_key(tmp_path, monkeypatch):
    """icp embeds Scan Context: an edit of Scan Context's package must refit icp (it did not)."""
    from locbench.runner import fitcache

    registry = load_plugins(autoload=False).registry
    closure = registry.closure("icp", {})
    assert [(n.path, n.spec.name) for n in closure] == [("icp", "icp"), ("icp/guess_provider", "scancontext")]
    # Each node's code is its package's source: a package edited on disk hashes differently.
    package = tmp_path / "locbench_edit_probe"
    package.mkdir()
    (package / "__init__.py").write_text("from locbench.types import Pose\n")
    (package / "descriptor.py").write_text("RINGS = 20\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    fitcache.source_hash.cache_clear()
    before = fitcache.source_hash("locbench_edit_probe")
    (package / "descriptor.py").write_text("RINGS = 21\n")
    fitcache.source_hash.cache_clear()
    after = fitcache.source_hash("locbench_edit_probe")
    fitcache.source_hash.cache_clear()
    assert before != after
    nodes = {n.spec.name: fitcache.code_version(n) for n in closure}
    assert nodes["scancontext"] != nodes["icp"]  # both packages are in the key


def _write_folder_dataset(root: Path, rng: np.random.Generator) -> None:
    for name, offset in (("map", 0.0), ("query", 0.3)):
        folder = root / name
        folder.mkdir(parents=True)
        poses = []
        for i in range(4):
            (rng.normal(size=(200, 4)).astype("<f4") * 5).tofile(folder / f"{i:06d}.bin")
            m = np.eye(4)
            m[0, 3] = i + offset
            poses.append(" ".join(f"{v:.6f}" for v in m[:3].reshape(-1)))
        (folder / "poses.txt").write_text("\n".join(poses) + "\n")


def test_replacing_the_scans_refits(tmp_path):
    rng = np.random.default_rng(0)
    _write_folder_dataset(tmp_path / "data", rng)
    registry = load_plugins(autoload=False).registry
    config = RunConfig(dataset=f"folder:{tmp_path / 'data'}", methods=["scancontext"],
                       splits={"map": ["map"], "query": ["query"]})
    from locbench.runner import open_run_dataset

    spec = registry.localizer("scancontext")

    def fit():
        dataset = open_run_dataset(config, registry, progress=False)
        return fit_method(spec, spec.make_config(), dataset, registry=registry, cache_dir=tmp_path / "cache",
                          selector=config.dataset)

    first, second = fit(), fit()
    assert not first.cached and second.cached and first.key == second.key
    for f in sorted((tmp_path / "data" / "map").glob("*.bin")):  # same names, same poses, new points
        (rng.normal(size=(200, 4)).astype("<f4") * 5).tofile(f)
    third = fit()
    assert not third.cached and third.key != first.key
    # The digests are memoised: the content-hash table exists and a warm key costs no re-read.
    assert list((tmp_path / "cache" / "content-hashes").glob("*.json"))


class SlowFit(Snoop):
    def fit(self, map_sequences, context):
        time.sleep(1.0)
        self.pose = map_sequences[0].frame_poses[0]


def _race_fit(cache_dir: str, queue) -> None:
    registry = load_plugins(autoload=False).registry
    registry.add_localizer("slow", SlowFit, NoConfig)
    spec = registry.localizer("slow")
    try:
        outcome = fit_method(spec, spec.make_config(), tiny_dataset(0), registry=registry, cache_dir=Path(cache_dir))
        queue.put(("ok", outcome.cached, outcome.key))
    except BaseException as exc:  # report to the parent
        queue.put(("error", repr(exc), None))


def test_two_runs_fitting_one_method_at_once_both_end_with_one_valid_entry(tmp_path):
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    procs = [ctx.Process(target=_race_fit, args=(str(tmp_path), queue)) for _ in range(2)]
    for p in procs:
        p.start()
    results = [queue.get(timeout=60) for _ in procs]
    for p in procs:
        p.join(timeout=60)
    assert [r[0] for r in results] == ["ok", "ok"], results
    assert sorted(r[1] for r in results) == [False, True]  # one fitted, the other used its entry
    assert results[0][2] == results[1][2]
    fits = tmp_path / "fits"
    assert not list(fits.glob(".tmp-*"))
    assert len([p for p in fits.iterdir() if p.is_dir()]) == 1


def test_a_killed_fit_s_temporary_is_cleaned_and_no_cache_leaves_nothing(tmp_path):
    cache = FitCache(tmp_path)
    stale = cache.fits / ".tmp-mean-pose-0123-otherhost-999999"
    (stale / "work").mkdir(parents=True)
    assert cache.remove_stale_temporaries() == [stale] and not stale.exists()
    registry = load_plugins(autoload=False).registry
    spec = registry.localizer("mean-pose")
    before = set(Path(os.environ.get("TMPDIR", "/tmp")).glob("locbench-fit-*"))
    outcome = fit_method(spec, spec.make_config(), tiny_dataset(0), registry=registry, cache_dir=tmp_path / "c",
                         use_cache=False)
    assert outcome.state_dir.is_dir()
    outcome.cleanup()
    assert not (tmp_path / "c").exists()
    assert set(Path(os.environ.get("TMPDIR", "/tmp")).glob("locbench-fit-*")) == before


def test_cache_list_and_prune(tmp_path, capsys):
    registry = load_plugins(autoload=False).registry
    for name in ("mean-pose", "scancontext"):
        spec = registry.localizer(name)
        fit_method(spec, spec.make_config(), tiny_dataset(0), registry=registry, cache_dir=tmp_path)
    assert main(["cache", "list", "--cache-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "2 entries" in out and "mean-pose" in out and "scancontext" in out
    assert main(["cache", "prune", "--older-than", "30d", "--cache-dir", str(tmp_path)]) == 0
    assert len(FitCache(tmp_path).entries()) == 2  # nothing that old
    assert main(["cache", "prune", "--method", "mean-pose", "--cache-dir", str(tmp_path)]) == 0
    assert [e.method for e in FitCache(tmp_path).entries()] == ["scancontext"]
    assert main(["cache", "prune", "--older-than", "soon", "--cache-dir", str(tmp_path)]) == 2


# ------------------------------------------------------------------- 3. never hide a failure
@pytest.mark.parametrize("isolate", [False, True])
def test_an_exit_from_localize_fails_the_method_not_the_run(tmp_path, trick_registry, isolate):
    trick = "os-exit" if isolate else "sys-exit"  # os._exit would end this test process itself
    methods = [{"name": "quitter", "localizer": "tricky", "config": {"trick": trick, "on_call": 3}}, "mean-pose"]
    outcome = run_benchmark(trick_config(tmp_path, methods, isolate=isolate), registry=trick_registry.registry,
                            plugins=trick_registry.plugins, out_dir=tmp_path / "run", progress=False)
    quitter = outcome.results["methods"]["quitter"]
    assert quitter["status"] == "failed"
    assert ("exited with code 0 before the method finished" if isolate else "sys.exit") in quitter["error"]
    assert outcome.results["methods"]["mean-pose"]["status"] == "ok"


@pytest.mark.parametrize("isolate", [False, True])
@pytest.mark.parametrize("trick", ["hang", "retry"])
def test_a_hang_in_the_first_call_is_bounded_in_both_modes(tmp_path, trick_registry, isolate, trick):
    methods = [{"name": "stuck", "localizer": "tricky", "config": {"trick": trick, "on_call": 1}}, "mean-pose"]
    start = time.perf_counter()
    outcome = run_benchmark(trick_config(tmp_path, methods, isolate=isolate, frame_timeout_s=0.5),
                            registry=trick_registry.registry, plugins=trick_registry.plugins,
                            out_dir=tmp_path / "run", progress=False)
    assert time.perf_counter() - start < 60
    stuck = outcome.results["methods"]["stuck"]
    assert stuck["status"] == "failed" and "warm-up" in stuck["error"] or "no progress" in stuck["error"]
    assert outcome.results["methods"]["mean-pose"]["status"] == "ok"


def test_fit_timeout_and_an_exit_in_fit_fail_the_method(tmp_path, trick_registry):
    methods = [{"name": "slow", "localizer": "tricky", "config": {"trick": "slow-fit"}},
               {"name": "exits", "localizer": "tricky", "config": {"trick": "exit-in-fit"}}, "mean-pose"]
    outcome = run_benchmark(trick_config(tmp_path, methods, isolate=False, fit_timeout_s=0.5),
                            registry=trick_registry.registry, out_dir=tmp_path / "run", progress=False)
    methods = outcome.results["methods"]
    assert methods["slow"]["status"] == "failed" and "fit_timeout_s" in methods["slow"]["error"]
    assert methods["exits"]["status"] == "failed" and "sys.exit(3)" in methods["exits"]["error"]
    assert methods["mean-pose"]["status"] == "ok"


def test_too_many_failed_frames_fail_the_method_and_the_cli(tmp_path, trick_registry, monkeypatch, capsys):
    from locbench.runner import config as config_module

    path = tmp_path / "run.yaml"
    path.write_text(json.dumps({"dataset": "tiny", "cache_dir": str(tmp_path / "cache"), "reports": False,
                                "isolate": False, "methods": [
                                    {"name": "noisy", "localizer": "tricky", "config": {"trick": "none"}}],
                                "max_failed_fraction": 0.1}))
    assert config_module  # the run config module is what the CLI loads
    monkeypatch.setattr("locbench_baselines.mean_pose.MeanPoseLocalizer.localize",
                        lambda self, cloud: (_ for _ in ()).throw(__import__("locbench").errors.LocalizerError("no")))
    code = main(["run", "--config", str(path), "--out", str(tmp_path / "run")])
    assert code == 1
    record = json.loads((tmp_path / "run" / "results.json").read_text())["methods"]["noisy"]
    assert record["status"] == "failed" and "max_failed_fraction" in record["error"]
    assert "noisy" in capsys.readouterr().out


def test_isolated_methods_measure_their_own_memory(tmp_path, trick_registry):
    outcome = run_benchmark(trick_config(tmp_path, ["mean-pose"]), registry=trick_registry.registry,
                            plugins=trick_registry.plugins, out_dir=tmp_path / "run", progress=False)
    mean = outcome.results["methods"]["mean-pose"]
    assert mean["isolated"] is True and mean["peak_rss_scope"] == "method"
    shared = run_benchmark(trick_config(tmp_path, ["mean-pose"]), registry=trick_registry.registry,
                           out_dir=tmp_path / "run2", progress=False)  # no plugin list: cannot rebuild
    assert shared.results["methods"]["mean-pose"]["peak_rss_scope"] == "process"


def test_resume_refuses_a_changed_config_and_records_each_resume(tmp_path, trick_registry):
    config = trick_config(tmp_path, ["mean-pose"], isolate=False, max_query_frames=3)
    run_benchmark(config, registry=trick_registry.registry, out_dir=tmp_path / "run", progress=False)
    changed = trick_config(tmp_path, ["mean-pose"], isolate=False, max_query_frames=42)
    with pytest.raises(ConfigError, match=r"max_query_frames: 3 -> 42"):
        run_benchmark(changed, registry=trick_registry.registry, out_dir=tmp_path / "run", resume=True,
                      progress=False)
    run_benchmark(config, registry=trick_registry.registry, out_dir=tmp_path / "run", resume=True, progress=False)
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert len(manifest["resumes"]) == 1 and {"time", "git_sha", "locbench_version"} <= set(manifest["resumes"][0])
    assert main(["run", "--resume", str(tmp_path / "run"), "--max-frames", "42"]) == 2


def test_methods_selected_on_the_command_line_use_and_validate_the_config(tmp_path, capsys):
    path = tmp_path / "run.yaml"
    path.write_text(json.dumps({"dataset": "synthetic-town", "methods": [
        {"name": "sc", "localizer": "scancontext", "config": {"bogus": 1}}, "mean-pose"]}))
    assert main(["run", "--config", str(path), "--methods", "mean-pose", "--out", str(tmp_path / "r")]) == 2
    assert "bogus" in capsys.readouterr().err and not (tmp_path / "r").exists()
    from locbench.runner import load_run_config, select_methods

    path.write_text(json.dumps({"methods": [{"name": "sc", "localizer": "scancontext", "config": {"rings": 10}}]}))
    selected = select_methods(load_run_config(path), ["sc", "mean-pose"]).method_entries()
    assert [(e.name, e.localizer_name, e.config) for e in selected] == [
        ("sc", "scancontext", {"rings": 10}), ("mean-pose", "mean-pose", {})]


def test_a_bad_dataset_path_leaves_no_run_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "--methods", "mean-pose", "--dataset", f"kitti:{tmp_path / 'nope'}"]) == 2
    assert not (tmp_path / "runs").exists()


def test_a_broken_third_party_plugin_is_listed_not_fatal(tmp_path, monkeypatch, capsys):
    install_plugin(tmp_path, monkeypatch, "locbench_broken_plugin", textwrap.dedent('''
        from locbench import hookimpl

        @hookimpl
        def locbench_register_localizer(registry):   # misspelt hook
            pass
    '''), "broken")
    loaded = load_plugins()
    assert [b.name for b in loaded.broken] == ["broken"]
    assert "did you mean 'locbench_register_localizers'" in loaded.broken[0].message
    assert "mean-pose" in loaded.registry.localizers
    with pytest.raises(PluginError, match="unknown hook"):
        load_plugins(strict=True)
    assert main(["list"]) == 0
    assert main(["plugins"]) == 0
    assert "BROKEN" in capsys.readouterr().out


def test_written_files_follow_the_umask(tmp_path, trick_registry):
    old = os.umask(0o022)
    try:
        outcome = run_benchmark(trick_config(tmp_path, ["mean-pose"], isolate=False), registry=trick_registry.registry,
                                out_dir=tmp_path / "run", progress=False)
    finally:
        os.umask(old)
    for name in ("results.json", "manifest.json", "methods/mean-pose.json", "frames/mean-pose/query.csv"):
        mode = stat.S_IMODE((outcome.run_dir / name).stat().st_mode)
        assert mode == 0o644, (name, oct(mode))


def test_duplicated_or_decreasing_timestamps_name_the_file_and_line(tmp_path):
    from locbench.datasets.common import read_times

    path = tmp_path / "times.txt"
    path.write_text("0.0\n0.1\n0.1\n")
    with pytest.raises(DatasetError, match=r"times.txt, line 3: timestamp 0.1 does not increase"):
        read_times(path)
    from locbench.types import Sequence

    with pytest.raises(DatasetError, match="frame 2 .* not after frame 1"):
        Sequence("s", None, [0.0, 0.2, 0.1], lambda j: np.zeros((3, 3)))


# ------------------------------------------------------------------- plugin authors' papercuts
def test_a_config_field_without_a_default_is_refused_at_registration():
    class Needy(StrictModel):
        bins: int

    registry = Registry()
    with pytest.raises(PluginError, match="without a default .*bins"):
        registry.add_localizer("needy", lambda c: None, Needy)


def test_cli_help_shows_flags_defaults_and_every_option(capsys):
    from typer.testing import CliRunner

    from locbench.cli import app

    text = CliRunner().invoke(app, ["run", "--help"], env={"COLUMNS": "200"}).output
    assert "--quick " in text and "<bool>" not in text and "BOOLEAN" not in text
    for option in ("--seed", "--threads", "--device", "--max-frames", "--dataset"):
        line = next(l for l in text.splitlines() if option in l)
        assert len(line.split(option, 1)[1].strip()) > 12, line  # described
    assert "synthetic-town" in text  # the dataset default is shown


# ------------------------------------------------------------------- seeds and CPU time (issue 15)
class SeededNoise(Snoop):
    """Answers the first map pose moved by a seed-dependent offset: its error varies by seed."""

    def fit(self, map_sequences, context):
        rng = np.random.default_rng(context.seed)
        self.pose = map_sequences[0].frame_poses[0].copy()
        self.pose[:3, 3] += rng.normal(scale=1.0, size=3)


def test_several_seeds_keep_each_seed_and_an_interval(tmp_path):
    registry = load_plugins(autoload=False).registry
    registry.add_localizer("noisy", SeededNoise, NoConfig)
    registry.current_plugin = "test"
    registry.add_dataset("tiny", lambda options: tiny_dataset(0))
    outcome = run_benchmark(RunConfig(dataset="tiny", methods=["noisy", "mean-pose"], seeds=[0, 1, 2],
                                      cache_dir=str(tmp_path / "c"), reports=False), registry=registry,
                            out_dir=tmp_path / "run", progress=False)
    noisy = outcome.results["methods"]["noisy"]
    assert noisy["status"] == "ok" and set(noisy["seeds"]) == {"0", "1", "2"}
    per_seed = [noisy["seeds"][s]["summary"]["translation_error_m"]["mean"] for s in ("0", "1", "2")]
    assert len(set(per_seed)) == 3  # the seed reached the fit
    mean = noisy["summary"]["translation_error_m"]
    assert mean["mean"] == pytest.approx(np.mean(per_seed))
    low, high = mean["ci95"]["mean"]
    assert low < mean["mean"] < high
    run = outcome.run_dir
    assert (run / "frames" / "noisy" / "seed-1" / "query.csv").is_file()
    assert (run / "methods" / "noisy" / "seed-2.json").is_file()
    assert outcome.results["seeds"] == [0, 1, 2]
    manifest = json.loads((run / "manifest.json").read_text())
    assert manifest["seeds"] == [0, 1, 2] and manifest["dataset_fingerprint"]
    with pytest.raises(Exception, match="distinct"):
        RunConfig(seeds=[1, 1])


def test_frames_record_process_cpu_time(tmp_path):
    from locbench.results import RunFolder

    registry = load_plugins(autoload=False).registry
    registry.current_plugin = "test"
    registry.add_dataset("tiny", lambda options: tiny_dataset(0))
    outcome = run_benchmark(RunConfig(dataset="tiny", methods=["scancontext"], cache_dir=str(tmp_path / "c"),
                                      reports=False), registry=registry, out_dir=tmp_path / "run", progress=False)
    records = RunFolder(outcome.run_dir).read_sequence("scancontext", "query")
    cpu = np.array([r.cpu_ms for r in records])
    assert np.isfinite(cpu).all() and (cpu >= 0).all() and cpu.sum() > 0


def test_a_run_reads_file_less_scans_once_for_all_its_fits(tmp_path, monkeypatch):
    """In-memory (and bag) scans have no file to memoise by: the run hashes each sequence once,
    not once per method and again for the run's fingerprint."""
    dataset = tiny_dataset(0)
    calls = {"n": 0}
    for seq in dataset.sequences.values():
        def counting(j, original=seq.load_points):
            calls["n"] += 1
            return original(j)

        monkeypatch.setattr(seq, "load_points", counting)
    registry = load_plugins(autoload=False).registry
    registry.current_plugin = "test"
    registry.add_dataset("counted", lambda options: dataset)
    run_benchmark(RunConfig(dataset="counted", methods=["mean-pose", "scancontext"], isolate=False,
                            cache_dir=str(tmp_path / "c"), reports=False, warmup_frames=0),
                  registry=registry, out_dir=tmp_path / "run", progress=False)
    frames = sum(len(s) for s in dataset.sequences.values())
    map_frames = sum(len(s) for s in dataset.split("map"))
    query = sum(len(s) for s in dataset.split("query"))
    # hashing reads every frame once; scancontext's fit reads the map; both methods localize the
    # query frames once each (mean-pose fits on poses alone)
    assert calls["n"] == frames + map_frames + 2 * query


def test_a_built_in_dataset_s_code_key_is_its_subpackage_not_all_of_locbench():
    """The simulated worlds' fits must not be refitted for an edit of the runner or the reports."""
    from locbench.runner.fitcache import source_files

    modules = set(source_files("locbench.sim.plugin").values())
    assert {"locbench.sim.town", "locbench.sim.lidar", "locbench.types"} <= modules
    assert not any(m.startswith(("locbench.runner", "locbench.reports", "locbench.testing")) for m in modules)
    assert "locbench_retrieval.scancontext" in set(source_files("locbench_retrieval.plugin").values())
