"""Untrusted input: YAML tags are not executed, unknown names list the valid ones, a killed fit
leaves no cache entry that later loads as complete."""

import numpy as np
import pytest

from locbench.config import load_yaml
from locbench.errors import ConfigError, UnknownNameError
from locbench.plugins import load_plugins
from locbench.runner import fit_method
from locbench.testing import tiny_dataset

from .test_runner import NoConfig, OracleOffset


def test_yaml_python_tags_are_refused(tmp_path):
    path = tmp_path / "evil.yaml"
    path.write_text("methods: !!python/object/apply:os.system ['echo pwned > pwned.txt']\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_yaml(path)
    assert not (tmp_path / "pwned.txt").exists()


def test_unknown_dataset_lists_the_valid_ones():
    registry = load_plugins(autoload=False).registry
    with pytest.raises(UnknownNameError, match="valid datasets: .*"):
        registry.open_dataset("no-such-dataset")


class InterruptedFit(OracleOffset):
    def fit(self, map_sequences, context):
        (context.work_dir / "checkpoint.pt").write_bytes(b"half")
        raise KeyboardInterrupt


def test_a_killed_fit_leaves_no_complete_cache_entry(tmp_path):
    registry = load_plugins(autoload=False).registry
    registry.add_localizer("interrupted", InterruptedFit, NoConfig)
    registry.add_localizer("oracle", OracleOffset, NoConfig)
    spec = registry.localizer("interrupted")
    with pytest.raises(KeyboardInterrupt):
        fit_method(spec, spec.make_config(), tiny_dataset(0), seed=0, threads=1, device="cpu",
                    registry=registry, cache_dir=tmp_path)
    assert not list((tmp_path / "fits").glob("interrupted-*/fit.json"))
    # A complete fit is found again, by the same key.
    oracle = registry.localizer("oracle")
    first = fit_method(oracle, oracle.make_config(), tiny_dataset(0), seed=0, threads=1, device="cpu",
                        registry=registry, cache_dir=tmp_path)
    second = fit_method(oracle, oracle.make_config(), tiny_dataset(0), seed=0, threads=1, device="cpu",
                         registry=registry, cache_dir=tmp_path)
    assert not first.cached and second.cached and first.key == second.key
    np.testing.assert_allclose(second.localizer.poses, first.localizer.poses)
