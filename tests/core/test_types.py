"""Pose conversions against scipy's Rotation, and their round trips (property-based)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from locbench.errors import InvalidInputError, PoseError
from locbench.types import Pose, Sequence, validate_points

unit_quaternions = st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).filter(
    lambda q: np.linalg.norm(q) > 1e-3).map(lambda q: np.asarray(q) / np.linalg.norm(q))
translations = st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=3, max_size=3).map(np.asarray)


@given(unit_quaternions, translations)
def test_quaternion_matrix_round_trip_matches_scipy(q, t):
    pose = Pose.from_quaternion(q, t)
    expected = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()  # scipy is x, y, z, w
    np.testing.assert_allclose(pose.rotation, expected, atol=1e-9)
    back = pose.quaternion
    assert back[0] >= 0
    np.testing.assert_allclose(np.abs(np.dot(back, q)), 1.0, atol=1e-9)  # same rotation, either sign
    np.testing.assert_allclose(pose.translation, t)


@settings(max_examples=50)
@given(unit_quaternions, translations, unit_quaternions, translations)
def test_compose_and_inverse(q1, t1, q2, t2):
    a, b = Pose.from_quaternion(q1, t1), Pose.from_quaternion(q2, t2)
    np.testing.assert_allclose((a @ b).matrix, a.matrix @ b.matrix)
    np.testing.assert_allclose((a @ a.inverse()).matrix, np.eye(4), atol=1e-9)


def test_pose_validation_rejects_bad_matrices():
    m = np.eye(4)
    m[0, 0] = 1.1
    with pytest.raises(PoseError, match="orthonormal"):
        Pose.from_matrix(m)
    with pytest.raises(PoseError, match="non-finite"):
        Pose.from_matrix(np.full((4, 4), np.nan))
    reflection = np.diag([1.0, 1.0, -1.0, 1.0])
    with pytest.raises(PoseError, match="reflection"):
        Pose.from_matrix(reflection)
    with pytest.raises(PoseError, match="4x4"):
        Pose.from_matrix(np.eye(3))


@pytest.mark.parametrize("points, message", [
    (np.zeros((0, 3), np.float32), "empty"),
    (np.array([[np.nan, 0, 0]], np.float32), "NaN or inf"),
    (np.array([[1e12, 0, 0]], np.float64), "absurd"),
    (np.zeros((5, 2), np.float32), "shape"),
    (np.array([["a", "b", "c"]]), "numeric"),
])
def test_validate_points_names_the_problem(points, message):
    with pytest.raises(InvalidInputError, match=message):
        validate_points(points, source="scan.bin")


def test_sequence_is_lazy_and_subsets_keep_indices():
    loads = []
    poses = np.repeat(np.eye(4)[None], 5, axis=0)
    poses[:, 0, 3] = np.arange(5)

    def load(i):
        loads.append(i)
        return np.full((3, 3), i, np.float32)

    seq = Sequence("s", poses, np.arange(5) * 0.1, load)
    assert loads == []
    sub = seq.subset([1, 3])
    assert len(sub) == 2 and sub[1].index == 3 and loads == [3]
    np.testing.assert_allclose(sub.frame_poses[:, 0, 3], [1, 3])
    assert sub.fingerprint() != seq.fingerprint()
