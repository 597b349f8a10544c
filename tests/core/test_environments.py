"""locbench.environments: the one home of environment-dependent defaults (radii, fit environment,
method parameters)."""

from types import SimpleNamespace

import pytest

from locbench.environments import (environment_defaults, fit_environment, place_radii, recall_radius_m,
                                   retrieval_radii)


def test_retrieval_radii_outdoors_indoors_and_scaled():
    assert retrieval_radii("outdoor") == {"recall_radius_m": 25.0, "positive_radius_m": 10.0,
                                          "negative_radius_m": 25.0}
    assert retrieval_radii("indoor") == {"recall_radius_m": 1.0, "positive_radius_m": 0.4,
                                         "negative_radius_m": 1.0}
    assert retrieval_radii("outdoor", 0.5)["recall_radius_m"] == 12.5


def test_recall_radius_prefers_the_dataset_metadata():
    assert recall_radius_m({}, "outdoor") == 25.0
    assert recall_radius_m({}, "indoor") == 1.0
    assert recall_radius_m({"recall_radius_m": 3}, "outdoor") == 3.0


def test_place_radii_scale_missing_radii_with_the_recall_radius():
    assert place_radii({}, "outdoor") == (10.0, 25.0, 25.0)
    assert place_radii({}, "indoor") == pytest.approx((0.4, 1.0, 1.0))
    assert place_radii({"recall_radius_m": 0.5}, "indoor") == pytest.approx((0.2, 0.5, 0.5))
    assert place_radii({"positive_radius_m": 3.0, "negative_radius_m": 7.0}, "outdoor") == (3.0, 7.0, 25.0)


def test_fit_environment_dataset_then_map_sequences_then_outdoor():
    indoor_seq = SimpleNamespace(environment="indoor")
    assert fit_environment([indoor_seq], {"environment": "outdoor"}) == "outdoor"
    assert fit_environment([indoor_seq], {}) == "indoor"
    assert fit_environment([], {}) == "outdoor"


def test_environment_defaults_fill_only_unset_values():
    table = {"outdoor": {"voxel_m": 1.0, "range_m": 80.0}, "indoor": {"voxel_m": 0.1, "range_m": 15.0}}
    config = SimpleNamespace(voxel_m=None, range_m=30)
    assert environment_defaults(config, table, "indoor") == {"voxel_m": 0.1, "range_m": 30.0}
    assert environment_defaults(config, table, "underwater") == {"voxel_m": 1.0, "range_m": 30.0}
