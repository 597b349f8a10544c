"""Pose conversions against scipy's Rotation, and their round trips (property-based)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from locbench.errors import InvalidInputError, PoseError
from locbench.types import (Pose, Sequence, pose_problem, quaternion_exp, quaternion_log, quaternion_to_rotation,
                            rotation_problem, rotation_to_quaternion, validate_points)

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


# ------------------------------------------------------------- edges found by mutation testing

def test_shepperd_branches_match_scipy():
    # near half turns about x, y, z and a diagonal axis: each of Shepperd's four branches
    for rotvec in ([3.0, 0.1, 0.0], [0.1, 3.0, 0.2], [0.0, 0.2, 3.1], [1.7, 1.7, 1.7], [0.1, 0.2, 0.3]):
        r = Rotation.from_rotvec(rotvec)
        x, y, z, w = r.as_quat()
        expected = np.array([w, x, y, z]) * (1 if w >= 0 else -1)
        np.testing.assert_allclose(rotation_to_quaternion(r.as_matrix()), expected, atol=1e-12)


def test_conversions_normalise_what_they_are_given():
    q = np.array([np.cos(0.4), np.sin(0.4), 0.0, 0.0])  # 0.8 rad about x
    expected = Rotation.from_rotvec([0.8, 0, 0]).as_matrix()
    np.testing.assert_allclose(quaternion_to_rotation(3.0 * q), expected, atol=1e-12)
    np.testing.assert_allclose(quaternion_to_rotation([1e-12, 0, 0, 0]), np.eye(3))  # tiny but non-zero
    np.testing.assert_allclose(quaternion_log(2.5 * q), [0.4, 0, 0], atol=1e-12)
    np.testing.assert_allclose(quaternion_log(-q), [0.4, 0, 0], atol=1e-12)  # moved to w >= 0 first
    assert np.linalg.norm(rotation_to_quaternion(1.01 * expected)) == pytest.approx(1.0)


def test_exp_of_a_large_log_stays_on_the_w_positive_hemisphere():
    for u in ([0, 0, 2.0], [2.5, 0, 0], [1.0, 1.0, 1.0], [0, 0, 0.3]):
        q = quaternion_exp(np.array(u))
        assert q[0] >= 0 and np.linalg.norm(q) == pytest.approx(1.0)
        expected = Rotation.from_rotvec(2 * np.array(u)).as_matrix()  # |log q| is half the angle
        np.testing.assert_allclose(quaternion_to_rotation(q), expected, atol=1e-12)


@pytest.mark.parametrize("bad", [[1.0, 0, 0], [np.nan, 0, 0, 0], [0, 0, 0, 0], [np.inf, 1, 0, 0]])
def test_bad_quaternions_are_pose_errors(bad):
    with pytest.raises(PoseError, match=r"^a quaternion must be 4 finite numbers with non-zero norm, got \["):
        quaternion_to_rotation(np.array(bad))


@pytest.mark.parametrize("bad", [[1.0, 0], [np.nan, 0, 0], [0, 0, 0, 0]])
def test_bad_log_quaternions_are_pose_errors(bad):
    with pytest.raises(PoseError, match=r"^a log-quaternion must be 3 finite numbers, got \["):
        quaternion_exp(np.array(bad))


def test_problems_are_named_exactly_and_tolerances_are_used():
    assert rotation_problem(np.eye(3), tolerance=0.0) is None
    assert rotation_problem(np.full((3, 3), np.nan)) == "rotation has non-finite entries"
    assert rotation_problem(np.diag([1.0, 1.0, -1.0])) == "rotation is a reflection (det R < 0)"
    assert rotation_problem(np.eye(2)) == "rotation must be 3x3, got (2, 2)"
    assert pose_problem(np.full((4, 4), np.inf)) == "pose has non-finite entries"
    assert pose_problem(np.eye(3)) == "pose must be 4x4, got (3, 3)"
    nudged = np.eye(4)
    nudged[3, 0] = 1e-9  # exactly at the last-row limit: accepted
    assert pose_problem(nudged) is None
    for last in ([0, 0, 0, 2.0], [0.5, 0, 0, 1.0]):
        m = np.eye(4)
        m[3] = last
        assert pose_problem(m).startswith("pose's last row is")
    slightly_off = np.eye(4)
    slightly_off[0, 0] = 1.0005  # |R^T R - I| = 1e-3
    assert pose_problem(slightly_off) is not None and pose_problem(slightly_off, tolerance=1e-2) is None
    assert Pose.from_matrix(slightly_off, tolerance=1e-2).matrix[0, 0] == 1.0005


def test_pose_is_float64_read_only_and_accepts_3x4():
    pose = Pose(np.eye(4, dtype=int))
    assert pose.matrix.dtype == np.float64 and not pose.matrix.flags.writeable
    with pytest.raises(ValueError):
        pose.matrix[0, 3] = 1.0
    three_by_four = np.hstack([np.eye(3), [[1.0], [2.0], [3.0]]])
    np.testing.assert_array_equal(Pose.from_matrix(three_by_four).matrix[3], [0, 0, 0, 1])
    np.testing.assert_array_equal(Pose(three_by_four).matrix[:3], three_by_four)
    np.testing.assert_array_equal(Pose.identity().matrix, np.eye(4))
    assert Pose.identity().problem() is None
    assert Pose(np.zeros((4, 4))).problem() == "pose's last row is [0.0, 0.0, 0.0, 0.0], not [0, 0, 0, 1]"


def test_pose_constructors_and_point_transform():
    column = np.array([[1.0], [2.0], [3.0]])
    pose = Pose.from_rotation_translation(Rotation.from_rotvec([0, 0, np.pi / 2]).as_matrix(), column)
    np.testing.assert_allclose(pose.translation, [1, 2, 3])
    # T_world_sensor maps a sensor point into the world: x forward turned 90 deg to +y, then moved
    points = np.array([[1.0, 0.0, 0.0, 0.7], [0.0, 0.0, 2.0, 0.1]])
    np.testing.assert_allclose(pose.transform_points(points), [[1, 3, 3], [1, 2, 5]], atol=1e-12)
    logged = Pose.from_log_quaternion(np.array([0.0, 0.0, np.pi / 4]), [1.0, 2.0, 3.0])
    np.testing.assert_allclose(logged.matrix, pose.matrix, atol=1e-12)
    assert repr(pose) == "Pose(t=[1.0, 2.0, 3.0], q=[0.7071, 0.0, 0.0, 0.7071])"
    assert (repr(Pose.from_rotation_translation(np.eye(3), [1.23456, 0, 0]))
            == "Pose(t=[1.235, 0.0, 0.0], q=[1.0, 0.0, 0.0, 0.0])")
    np.testing.assert_allclose(Pose.from_quaternion([0.8, 0.6, 0, 0], [0, 0, 0]).quaternion, [0.8, 0.6, 0, 0])
