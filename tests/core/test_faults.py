"""Faults: a frame that hangs, a localizer that crashes the process, a method killed mid-run."""

import textwrap

import pytest

from locbench.plugins import load_plugins
from tests.entry_points import install_plugin
from locbench.runner import RunConfig, run_benchmark

PLUGIN = textwrap.dedent('''
    import ctypes, os, signal, time

    # Long against the 0.5-1 s deadlines, short enough that a broken deadline fails the test
    # (the frame comes back late and succeeds) instead of hanging the suite.
    HANG_S = 20
    import numpy as np
    from locbench import hookimpl
    from locbench.config import StrictModel
    from locbench.registry import DatasetOptions
    from locbench.testing import tiny_dataset
    from locbench_baselines.mean_pose import MeanPoseConfig, MeanPoseLocalizer


    class FaultConfig(StrictModel):
        crash_on_call: int = 3
        hang_on_call: int = 0
        native_hang_on_call: int = 0


    class Faulty(MeanPoseLocalizer):
        """mean-pose that segfaults or hangs (in Python or in native code) on the n-th call."""

        def reset(self, sequence):
            self.calls = 0

        def localize(self, cloud):
            self.calls = getattr(self, "calls", 0) + 1
            if self.calls == self.config.crash_on_call:
                ctypes.string_at(0)  # a segfault, as a bug in native code would give
            if self.calls == self.config.hang_on_call:
                time.sleep(HANG_S)
            if self.calls == self.config.native_hang_on_call:
                # Native code that never returns to the interpreter: no Python signal handler runs.
                signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
                time.sleep(HANG_S)
            return super().localize(cloud)


    @hookimpl
    def locbench_register_localizers(registry):
        registry.add_localizer("faulty", Faulty, FaultConfig)


    @hookimpl
    def locbench_register_datasets(registry):
        registry.add_dataset("tiny", lambda options: tiny_dataset(0))
''')


@pytest.fixture
def fault_plugin(tmp_path, monkeypatch):
    """An entry-point plugin on sys.path, so a spawned child process finds it too."""
    install_plugin(tmp_path, monkeypatch, "locbench_fault_plugin", PLUGIN, "faults")
    return load_plugins().registry


def make_config(tmp_path, methods, **kw):
    return RunConfig(dataset="tiny", methods=methods, cache_dir=str(tmp_path / "cache"), warmup_frames=0,
                     reports=False, **kw)


def test_a_hanging_frame_times_out_and_the_run_goes_on(tmp_path, fault_plugin):
    methods = [{"name": "faulty", "config": {"crash_on_call": 0, "hang_on_call": 2}}, "mean-pose"]
    outcome = run_benchmark(make_config(tmp_path, methods, frame_timeout_s=0.5), registry=fault_plugin,
                            out_dir=tmp_path / "run", progress=False)
    faulty = outcome.results["methods"]["faulty"]["summary"]
    assert faulty["frames"] == 8 and faulty["failed_frames"] == 1
    assert faulty["failure_reasons"] == {"timeout": 1}
    assert outcome.results["methods"]["mean-pose"]["status"] == "ok"


@pytest.mark.slow
def test_isolation_survives_a_segfault_and_a_native_hang(tmp_path, fault_plugin):
    methods = [{"name": "crash", "localizer": "faulty", "config": {"crash_on_call": 3}},
               {"name": "hang", "localizer": "faulty", "config": {"crash_on_call": 0, "native_hang_on_call": 2}},
               "mean-pose"]
    # frame_timeout_s is also the watchdog of isolated methods: a hang in native code is killed.
    outcome = run_benchmark(make_config(tmp_path, methods, isolate=True, frame_timeout_s=1.0),
                            registry=fault_plugin, out_dir=tmp_path / "run", progress=False)
    methods = outcome.results["methods"]
    assert methods["crash"]["status"] == "failed"
    assert "SIGSEGV" in methods["crash"]["error"]
    assert methods["hang"]["status"] == "failed" and "no progress" in methods["hang"]["error"]
    assert methods["mean-pose"]["status"] == "ok" and methods["mean-pose"]["isolated"] is True
    assert methods["mean-pose"]["peak_rss_bytes"] > 0
