"""icp-tracking and kiss deskew scans that carry per-point times (rolling-shutter town)."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest

from locbench.errors import LocalizerError
from locbench.plugins import get_registry
from locbench.runner import build_fit_context
from locbench.registry import DatasetOptions

PARAMS = {"rolling_shutter": True, "keep_every": 1, "min_spacing_m": 0.0, "traversals": 3, "route_length_m": 60.0,
          "azimuth_steps": 450}


@pytest.fixture(scope="module")
def distorted_town(tmp_path_factory):
    registry = get_registry()
    options = DatasetOptions(size="quick", progress=False, params=PARAMS, cache_dir=tmp_path_factory.mktemp("cache"))
    return registry, registry.open_dataset("synthetic-town", options)


def mean_error(localizer, sequence) -> float:
    localizer.reset(sequence)
    errors = []
    for frame in sequence:
        try:
            pose = localizer.localize(frame.cloud)
        except LocalizerError:
            continue
        errors.append(np.linalg.norm(pose.translation - frame.pose.translation))
    assert len(errors) >= 0.9 * len(sequence)
    return float(np.mean(errors))


@pytest.mark.slow
@pytest.mark.parametrize("method, gain", [("icp-tracking", 0.5), ("kiss", 0.5)])  # seen: 0.10 vs 0.84 m, 0.16 vs 0.82 m
def test_deskewing_lowers_the_error(distorted_town, method, gain):
    registry, dataset = distorted_town
    query = dataset.split("query")[0]
    assert query[1].point_times is not None
    localizer = registry.create(method, {})
    with tempfile.TemporaryDirectory() as work:
        localizer.fit(dataset.split("map"), build_fit_context(dataset, Path(work), progress=False))
    with_deskew = mean_error(localizer, query)
    localizer.config.deskew = False
    without = mean_error(localizer, query)
    assert with_deskew < gain * without, (with_deskew, without)
