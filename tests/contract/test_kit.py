"""The contract kit itself: an honest localizer passes; each broken behaviour fails readably."""

from __future__ import annotations

import re

import numpy as np
import pytest

from locbench.testing import (CHECKS, ContractFailure, LocalizerContract, LocalizerContractTests,
                              check_localizer, tiny_dataset)
from . import localizers as L


def failed_checks(factory, **options) -> tuple[set[str], str]:
    """The names of the checks that fail, and the ContractFailure message."""
    with pytest.raises(ContractFailure) as info:
        check_localizer(factory, name="broken", **options)
    return {r.check for r in info.value.results}, str(info.value)


def test_tiny_dataset_is_deterministic_and_well_formed():
    a, b = tiny_dataset(seed=3), tiny_dataset.__wrapped__(seed=3)
    assert set(a.sequences) == {"map-a", "map-b", "validation", "query"}
    assert sum(len(s) for s in a.sequences.values()) == 44
    for name in a.sequences:
        for fa, fb in zip(a.sequences[name], b.sequences[name]):
            assert fa.points.dtype == np.float32 and fa.points.shape[1] == 4 and len(fa.points) > 100
            np.testing.assert_array_equal(fa.points, fb.points)
            np.testing.assert_array_equal(fa.pose.matrix, fb.pose.matrix)
            assert fa.pose.problem() is None
    assert not np.array_equal(tiny_dataset(seed=4).sequences["query"][0].points,
                              a.sequences["query"][0].points)


def test_tiny_dataset_scans_are_in_the_sensor_frame():
    # Mapping a scan into the world with its pose puts the points back on the world's surfaces:
    # two scans of nearby poses then overlap (nearest-neighbour distances of centimetres).
    from scipy.spatial import cKDTree
    dataset = tiny_dataset()
    seq = dataset.sequences["map-a"]
    world_a = seq[0].pose.transform_points(seq[0].points)
    world_b = seq[1].pose.transform_points(seq[1].points)
    assert np.all(world_a[:, 2] > -0.1)  # nothing below the ground plane
    distances, _ = cKDTree(world_a).query(world_b)
    assert np.median(distances) < 0.6


def test_honest_localizer_passes_every_check():
    report = check_localizer(L.NearestFrameLocalizer, name="honest")
    assert [r.check for r in report.results] == list(CHECKS)
    assert all(r.status == "passed" for r in report.results), report.summary()


def test_sequential_method_gets_single_shot_not_applicable_not_a_silent_pass():
    report = check_localizer(L.HistoryDependentSingleShot, name="tracker", sequential=True)
    result = next(r for r in report.results if r.check == "single_shot")
    assert result.status == "not applicable" and "sequential=True" in result.message


def test_nan_pose_fails_valid_pose_naming_the_frame():
    failed, message = failed_checks(L.ReturnsNaN)
    assert failed == {"valid_pose"}
    assert re.search(r"\[valid_pose\] frame \d+ of query sequence 'query': .*non-finite", message), message


def test_nondeterministic_fit_fails_determinism_saying_by_how_much():
    failed, message = failed_checks(L.NonDeterministic)
    assert failed == {"determinism"}
    assert re.search(r"\[determinism\] frame 0 of query sequence 'query': two fits with seed 0 .* "
                     r"translation differs by [0-9.e-]+ m", message), message


def test_lost_state_fails_save_load():
    failed, message = failed_checks(L.LosesStateOnSave)
    assert failed == {"save_load"}
    assert re.search(r"\[save_load\] frame \d+ of query sequence 'query': a fresh instance loaded "
                     r"from save\(\) answers differently .*expected t=\[.*\], got t=\[", message), message


def test_history_dependent_single_shot_fails_single_shot():
    failed, message = failed_checks(L.HistoryDependentSingleShot)
    assert failed == {"single_shot"}
    assert re.search(r"\[single_shot\] frame \d+ of query sequence 'query': sequential=False, but "
                     r"the answer depends on the frames localized before it", message), message


def test_untyped_crash_on_empty_cloud_fails_bad_input():
    failed, message = failed_checks(L.CrashesOnEmpty)
    assert failed == {"bad_input"}
    assert re.search(r"\[bad_input\] bad input \(empty cloud, shape \(0, 3\)\): localize\(\) raised "
                     r"ValueError: .* called from localizers.py:\d+ \(_points\); expected a LocbenchError subclass", message), message


def test_undercounted_storage_fails_storage_bytes():
    failed, message = failed_checks(L.UndercountsStorage)
    assert failed == {"storage_bytes"}
    assert re.search(r"\[storage_bytes\] storage_bytes\(\) is 8, but save\(\) wrote \d+ bytes", message)


def test_crash_before_fit_fails_unfitted():
    failed, message = failed_checks(L.CrashesWhenUnfitted)
    assert failed == {"unfitted"}
    assert "[unfitted] unfitted: frame 0 of query sequence 'query', before fit() or load(): " \
           "localize() raised TypeError" in message, message


def test_reading_ground_truth_in_reset_fails_with_a_hint():
    failed, message = failed_checks(L.ReadsGroundTruthInReset)
    assert "lifecycle" in failed
    assert "reset('query') raised DatasetError" in message
    assert "handed the sequence without ground truth" in message


def test_failing_fit_is_reported_once_per_dependent_check_without_refitting():
    calls = []

    class FitRaises(L.NearestFrameLocalizer):
        def fit(self, map_sequences, context):
            calls.append(1)
            raise KeyError("no such layer")

    failed, message = failed_checks(FitRaises)
    assert "lifecycle" in failed and "save_load" in failed
    assert "reference fit: fit() raised KeyError: 'no such layer' at test_kit.py" in message
    assert set(failed) == set(CHECKS) - {"unfitted"}
    assert len(calls) == 1  # a failed reference fit is remembered, not retried by every check


def test_factory_returning_a_non_localizer_is_named():
    failed, message = failed_checks(lambda: object())
    assert failed == set(CHECKS)
    assert "the factory returned object, not a locbench.protocols.Localizer" in message


def test_run_rejects_unknown_check_names():
    with LocalizerContract(L.NearestFrameLocalizer) as contract, pytest.raises(ValueError, match="lifecycle"):
        contract.run("lifecyle")


class TestHonestThroughTheTestClass(LocalizerContractTests):
    """The pytest integration: one test per check (this class is collected by pytest)."""

    name = "honest"

    def make_localizer(self):
        return L.NearestFrameLocalizer()


def test_test_class_has_one_test_per_check():
    tests = sorted(n[len("test_"):] for n in dir(LocalizerContractTests) if n.startswith("test_"))
    assert tests == sorted(CHECKS)


def test_unranked_candidates_fail_valid_pose_naming_the_rank():
    class Unranked(L.NearestFrameLocalizer):
        def last_candidates(self):
            candidates = super().last_candidates()
            return candidates[:2][::-1] + candidates[2:]

    failed, message = failed_checks(Unranked)
    assert failed == {"valid_pose"}
    assert "rank 1 (score 0) comes after rank 0 (score 1)" in message, message


def test_registry_validates_a_declared_test_config():
    from locbench.errors import PluginError
    from locbench.registry import Registry

    registry = Registry()
    registry.add_localizer("fine", L.NearestFrameLocalizer, L.NearestFrameConfig, test_config={"bins": 4})
    assert registry.localizer("fine").test_config == {"bins": 4}
    with pytest.raises(PluginError, match="test_config of method 'typo'.*unknown key 'binz'"):
        registry.add_localizer("typo", L.NearestFrameLocalizer, L.NearestFrameConfig, test_config={"binz": 4})


def test_check_registered_uses_the_test_config_and_overrides():
    from locbench.registry import Registry
    from locbench.testing import contract_for_registered

    made = []

    def factory(config):
        made.append(config)
        return L.NearestFrameLocalizer(config)

    registry = Registry()
    registry.add_localizer("nn", factory, L.NearestFrameConfig, test_config={"bins": 4, "max_range_m": 30.0})
    with contract_for_registered("nn", registry, overrides={"bins": 8}) as contract:
        assert contract.run("lifecycle").status == "passed"
    assert (made[0].bins, made[0].max_range_m) == (8, 30.0)
