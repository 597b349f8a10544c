"""Tests of the `icp` and `icp-tracking` localizers on a small ray-cast street."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from locbench.config import build_config, load_yaml
from locbench.errors import LocalizerError
from locbench.protocols import Candidate, FitContext
from locbench.types import PointCloud, Pose
from tests.classical.guesses import NoisyOracle

ROOT = Path(__file__).resolve().parents[2]


def pose_error(estimate: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """(translation m, rotation deg) of truth^-1 @ estimate."""
    d = np.linalg.inv(truth) @ estimate
    angle = np.degrees(np.arccos(np.clip((np.trace(d[:3, :3]) - 1) / 2, -1, 1)))
    return float(np.linalg.norm(d[:3, 3])), float(angle)


@pytest.fixture(scope="module")
def fitted_icp(street, tmp_path_factory):
    from locbench_icp.config import IcpConfig
    from locbench_icp.localizer import IcpLocalizer

    oracle = NoisyOracle([street.query_sequence])
    loc = IcpLocalizer(IcpConfig(), guess_provider=oracle)
    loc.fit([street.map_sequence], FitContext(tmp_path_factory.mktemp("fit")))
    return loc


def test_plugin_modules_import_no_native_library():
    code = ("import sys; sys.path.insert(0, 'plugins'); import locbench_icp.plugin, locbench_kiss.plugin; "
            "heavy = [m for m in ('open3d', 'small_gicp', 'gtsam', 'kiss_icp') if m in sys.modules]; "
            "print(heavy); sys.exit(1 if heavy else 0)")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


def test_registry_lists_icp_methods_with_their_capabilities():
    from locbench.plugins import get_registry

    registry = get_registry()
    single, tracking = registry.localizer("icp"), registry.localizer("icp-tracking")
    assert single.sequential is False and tracking.sequential is True
    assert registry.create(single, {}).sequential is False
    assert registry.create(tracking, {"reinit_fitness": 0.3}).sequential is True


@pytest.mark.parametrize("name, model", [("icp", "IcpConfig"), ("icp-tracking", "IcpTrackingConfig")])
def test_yaml_config_mirrors_model_defaults(name, model):
    import locbench_icp.config as config_module

    cls = getattr(config_module, model)
    values = load_yaml(ROOT / "configs" / "localizers" / f"{name}.yaml")
    assert set(values) == set(cls.model_fields)  # every option is written out
    assert build_config(cls, values).model_dump() == cls().model_dump()


def test_single_shot_is_accurate_and_picks_the_best_candidate_by_fitness(fitted_icp, street):
    frames = [street.query_sequence[i] for i in range(0, len(street.query_sequence), 7)]
    errors, ranks = [], []
    for frame in frames:
        pose = fitted_icp.localize(frame.cloud)
        errors.append(pose_error(pose.matrix, frame.pose.matrix))
        diag = fitted_icp.frame_diagnostics()
        assert diag["converged"] is True and diag["fitness"] > 0.9
        ranks.append(diag["candidate_rank"])
    errors = np.array(errors)
    assert np.median(errors[:, 0]) < 0.05 and np.median(errors[:, 1]) < 0.2, errors
    assert np.mean((errors[:, 0] < 0.5) & (errors[:, 1] < 2)) >= 0.95
    assert ranks.count(1) >= len(frames) - 1  # the decoy (rank 0) is rejected on fitness


def test_single_shot_is_deterministic_and_independent_of_history(fitted_icp, street):
    a, b = street.query_sequence[10], street.query_sequence[40]
    first = fitted_icp.localize(a.cloud).matrix
    fitted_icp.localize(b.cloud)
    assert np.array_equal(fitted_icp.localize(a.cloud).matrix, first)


def test_a_far_guess_is_marked_not_converged(street, tmp_path):
    from locbench_icp.config import IcpConfig
    from locbench_icp.localizer import IcpLocalizer

    class FarGuess:
        def candidates(self, cloud, k):
            shifted = np.eye(4)
            shifted[:3, 3] = [500.0, 500.0, 0.0]
            return [Candidate(Pose(shifted), 0.0, 0)]

    loc = IcpLocalizer(IcpConfig(), guess_provider=FarGuess())
    loc.fit([street.map_sequence], FitContext(tmp_path))
    loc.localize(street.query_sequence[5].cloud)
    diag = loc.frame_diagnostics()
    assert diag["converged"] is False and diag["fitness"] < 0.1
    loc.config.reject_below_fitness = 0.3  # read at every localize()
    with pytest.raises(LocalizerError, match="fitness"):
        loc.localize(street.query_sequence[5].cloud)


def test_errors_are_typed(street, tmp_path):
    from locbench_icp.config import IcpConfig
    from locbench_icp.localizer import IcpLocalizer

    class NoGuess:
        def candidates(self, cloud, k):
            return []

    loc = IcpLocalizer(IcpConfig(), guess_provider=NoGuess())
    with pytest.raises(LocalizerError, match="not fitted"):
        loc.localize(street.query_sequence[0].cloud)
    loc.fit([street.map_sequence], FitContext(tmp_path))
    with pytest.raises(LocalizerError, match="no candidate"):
        loc.localize(street.query_sequence[0].cloud)
    with pytest.raises(LocalizerError, match="points left"):
        loc.localize(PointCloud(np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], dtype=np.float32)))


def test_save_load_round_trip_and_storage(fitted_icp, street, tmp_path):
    from locbench_icp.config import IcpConfig
    from locbench_icp.localizer import IcpLocalizer

    fitted_icp.save(tmp_path)
    map_bytes = np.load(tmp_path / "map_points.npy").nbytes
    assert fitted_icp.storage_bytes() == map_bytes  # the oracle holds no state
    restored = IcpLocalizer(IcpConfig(), guess_provider=fitted_icp._provider)
    restored.load(tmp_path)
    frame = street.query_sequence[20]
    again = restored.localize(frame.cloud).matrix
    assert np.array_equal(again, fitted_icp.localize(frame.cloud).matrix)


def test_tracking_follows_the_drive_and_reinitialises_after_a_jump(street, tmp_path):
    from locbench_icp.config import IcpTrackingConfig
    from locbench_icp.localizer import IcpTrackingLocalizer

    query = street.query_sequence
    oracle = NoisyOracle([query])
    loc = IcpTrackingLocalizer(IcpTrackingConfig(), guess_provider=oracle)
    loc.fit([street.map_sequence], FitContext(tmp_path))
    loc.reset(query)
    order = list(range(0, 30)) + list(range(100, 110))  # a 70 m jump: the kidnapped robot
    modes, errors = [], []
    for i in order:
        pose = loc.localize(query[i].cloud)
        modes.append(loc.frame_diagnostics()["mode"])
        errors.append(pose_error(pose.matrix, query[i].pose.matrix)[0])
    assert modes[0] == "global" and modes[30] == "reinitialised"
    assert modes[1:30].count("tracking") == 29 and modes[31:].count("tracking") == 9
    assert oracle.calls == 2
    assert max(errors) < 0.1
    loc.reset(query)
    loc.localize(query[50].cloud)
    assert loc.frame_diagnostics()["mode"] == "global"
