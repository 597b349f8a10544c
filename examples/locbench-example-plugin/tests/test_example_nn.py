"""The example plugin's own tests: the locbench contract suite, plus a check that it localizes."""

from __future__ import annotations

import numpy as np

from locbench.protocols import FitContext
from locbench.testing import LocalizerContractTests, tiny_dataset
from locbench_example_plugin import ExampleNNConfig, ExampleNNLocalizer


class TestExampleNNContract(LocalizerContractTests):
    name = "example-nn"

    def make_localizer(self):
        return ExampleNNLocalizer(ExampleNNConfig())


def test_answers_a_nearby_map_pose(tmp_path):
    dataset = tiny_dataset()
    localizer = ExampleNNLocalizer(ExampleNNConfig())
    localizer.fit(dataset.split("map"), FitContext(work_dir=tmp_path, progress=False))
    query = dataset.split("query")[0]
    errors = [np.linalg.norm(localizer.localize(f.cloud).translation - f.pose.translation) for f in query]
    # Map frames are about 2 m apart on the loop; a random map frame would be ~10 m off on average.
    assert np.median(errors) < 4.0, f"translation errors (m): {np.round(errors, 2).tolist()}"


def test_config_rejects_unknown_keys():
    import pytest
    from locbench.errors import ConfigError
    from locbench.config import build_config

    with pytest.raises(ConfigError, match="unknown key 'binz'"):
        build_config(ExampleNNConfig, {"binz": 8})
