"""locbench.geometry against scipy's Rotation (an independent implementation), and round trips."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from locbench import geometry as G
from locbench.errors import PoseError

unit_quaternions = st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).filter(
    lambda q: np.linalg.norm(q) > 1e-3).map(lambda q: np.asarray(q) / np.linalg.norm(q))
angles = st.floats(-np.pi, np.pi, allow_nan=False)


def _scipy_wxyz(rotation: Rotation) -> np.ndarray:
    x, y, z, w = rotation.as_quat()
    q = np.array([w, x, y, z])
    return q if q[0] >= 0 else -q


@given(unit_quaternions)
def test_quaternion_to_rotation_matches_scipy(q):
    expected = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()  # scipy is x, y, z, w
    np.testing.assert_allclose(G.quaternion_to_rotation(q), expected, atol=1e-12)
    np.testing.assert_allclose(G.quaternion_to_rotation(3.0 * q), expected, atol=1e-12)  # normalised


def test_rotation_to_quaternion_matches_scipy_on_every_branch():
    rotations = Rotation.random(500, random_state=0)
    # Rotations by ~pi about each axis select the x, y and z branches of Shepperd's method.
    near_pi = Rotation.from_rotvec(np.eye(3) * (np.pi - 1e-3))
    for r in [*rotations, *near_pi]:
        q = G.rotation_to_quaternion(r.as_matrix())
        assert q[0] >= 0
        np.testing.assert_allclose(q, _scipy_wxyz(r), atol=1e-9)


@given(unit_quaternions)
def test_log_quaternion_round_trip(q):
    q = q if q[0] >= 0 else -q
    u = G.quaternion_log(q)
    assert np.linalg.norm(u) <= np.pi / 2 + 1e-9  # half the rotation angle, hemisphere w >= 0
    np.testing.assert_allclose(np.abs(np.dot(G.quaternion_exp(u), q)), 1.0, atol=1e-9)


def test_log_quaternion_is_half_scipys_rotation_vector():
    for r in Rotation.random(50, random_state=1):
        np.testing.assert_allclose(G.quaternion_log(_scipy_wxyz(r)), r.as_rotvec() / 2, atol=1e-9)
    np.testing.assert_allclose(G.quaternion_log([1, 0, 0, 0]), 0.0)
    np.testing.assert_allclose(G.quaternion_exp(np.zeros(3)), [1, 0, 0, 0])


def test_bad_quaternions_raise_pose_error():
    with pytest.raises(PoseError, match="non-zero norm"):
        G.quaternion_to_rotation([0, 0, 0, 0])
    with pytest.raises(PoseError, match="log-quaternion"):
        G.quaternion_exp([np.nan, 0, 0])


@given(angles, angles, angles)
def test_euler_convention_is_scipys_extrinsic_xyz(roll, pitch, yaw):
    expected = Rotation.from_euler("xyz", [roll, pitch, yaw]).as_matrix()  # = Rz(yaw) Ry(pitch) Rx(roll)
    np.testing.assert_allclose(G.euler_to_rotation(roll, pitch, yaw), expected, atol=1e-12)
    m = G.xyzrpy_to_matrix((1.0, -2.0, 3.5, roll, pitch, yaw))
    np.testing.assert_allclose(m[:3, :3], expected, atol=1e-12)
    np.testing.assert_array_equal(m[:3, 3], [1.0, -2.0, 3.5])
    np.testing.assert_array_equal(m[3], [0, 0, 0, 1])


@given(angles, st.floats(-1.4, 1.4), st.floats(-1.4, 1.4))
def test_yaw_of_inverts_the_euler_yaw(yaw, pitch, roll):
    # |pitch| < pi/2: atan2(R10, R00) = atan2(cos(pitch) sin(yaw), cos(pitch) cos(yaw)) = yaw
    m = G.xyzrpy_to_matrix((0, 0, 0, roll, pitch, yaw))
    expected = Rotation.from_matrix(m[:3, :3]).as_euler("xyz")[2]
    wrapped = lambda a: float(np.angle(np.exp(1j * (a - expected))))  # noqa: E731  (-pi == pi)
    assert wrapped(G.yaw_of(m)) == pytest.approx(0.0, abs=1e-9)
    assert wrapped(G.yaw_of(m[:3, :3])) == pytest.approx(0.0, abs=1e-9)
    stacked = G.yaw_of(np.stack([m, m]))
    assert stacked.shape == (2,)


def test_yaw_rotation_is_a_rotation_about_z():
    for yaw in (-3.0, -0.5, 0.0, 1.2, np.pi):
        m = G.yaw_rotation(yaw)
        np.testing.assert_allclose(m[:3, :3], Rotation.from_rotvec([0, 0, yaw]).as_matrix(), atol=1e-12)
        np.testing.assert_array_equal(m[:3, 3], 0.0)
        assert float(G.yaw_of(m)) == pytest.approx(np.arctan2(np.sin(yaw), np.cos(yaw)))


def test_rotation_angle_matches_scipy_magnitude():
    for r in Rotation.random(200, random_state=2):
        assert G.rotation_angle(r.as_matrix()) == pytest.approx(r.magnitude(), abs=1e-6)
    assert G.rotation_angle(np.eye(3)) == 0.0
    assert G.rotation_angle(np.eye(4)) == 0.0  # the rotation block of a pose


def test_se3_builds_a_transform():
    r = Rotation.from_euler("z", 0.3).as_matrix()
    m = G.se3(r, [1, 2, 3])
    assert m.dtype == np.float64 and m.shape == (4, 4)
    np.testing.assert_array_equal(m[:3, :3], r)
    np.testing.assert_array_equal(m[:, 3], [1, 2, 3, 1])
    np.testing.assert_array_equal(m[3, :3], 0.0)


def test_nearest_rotation_repairs_drift_and_never_returns_a_reflection():
    rng = np.random.default_rng(3)
    for r in Rotation.random(100, random_state=4).as_matrix():
        noisy = r + rng.normal(0, 1e-4, (3, 3))
        fixed = G.nearest_rotation(noisy)
        np.testing.assert_allclose(fixed.T @ fixed, np.eye(3), atol=1e-12)
        assert np.linalg.det(fixed) == pytest.approx(1.0)
        np.testing.assert_allclose(fixed, r, atol=1e-3)
    # A reflection's nearest proper rotation: det(U V^T) < 0 flips the smallest singular direction.
    fixed = G.nearest_rotation(np.diag([1.0, 1.0, -1.0]) * 0.9)
    assert np.linalg.det(fixed) == pytest.approx(1.0)


def test_orthonormalize_pose_keeps_translation_and_fixes_last_row():
    m = G.xyzrpy_to_matrix((4, 5, 6, 0.1, 0.2, 0.3))
    drifted = m.copy()
    drifted[:3, :3] *= 1.001
    drifted[3] = [1e-12, 0, 0, 1]
    fixed = G.orthonormalize_pose(drifted)
    np.testing.assert_allclose(fixed, m, atol=1e-12)
    assert drifted[0, 0] == m[0, 0] * 1.001  # the input is not modified


def test_chordal_mean_matches_scipys_mean():
    # scipy's Rotation.mean minimises the chordal (Frobenius) distance too (via quaternions).
    base = Rotation.from_euler("xyz", [0.2, -0.1, 1.0])
    spread = Rotation.from_rotvec(np.random.default_rng(5).normal(0, 0.3, (40, 3)))
    rotations = base * spread
    expected = rotations.mean().as_matrix()
    np.testing.assert_allclose(G.chordal_mean_rotation(rotations.as_matrix()), expected, atol=1e-9)
    poses = np.stack([G.se3(r, [k, 2 * k, 0]) for k, r in enumerate(rotations.as_matrix())])
    mean = G.mean_pose(poses)
    np.testing.assert_allclose(mean[:3, :3], expected, atol=1e-9)
    np.testing.assert_allclose(mean[:3, 3], [19.5, 39.0, 0.0])


def test_mean_quaternion_aligns_signs_and_weights():
    a = _scipy_wxyz(Rotation.from_rotvec([0, 0, 0.1]))
    b = _scipy_wxyz(Rotation.from_rotvec([0, 0, 0.3]))
    mean = G.mean_quaternion(np.stack([a, -b]), np.array([0.5, 0.5]))  # -b is the same rotation
    np.testing.assert_allclose(G.rotation_angle(G.quaternion_to_rotation(mean)), 0.2, atol=1e-3)
    np.testing.assert_allclose(G.mean_quaternion(np.stack([a, b]), np.array([1.0, 0.0])), a)


@settings(max_examples=25)
@given(st.lists(st.floats(0.0, 10.0), min_size=1, max_size=12, unique=True))
def test_interpolate_poses_matches_scipy_slerp(query):
    times = np.array([0.0, 2.0, 5.0, 10.0])
    rotations = Rotation.random(4, random_state=6)
    poses = np.stack([G.se3(r, [t, -t, 2 * t]) for t, r in zip(times, rotations.as_matrix())])
    out = G.interpolate_poses(np.array(query), times[::-1], poses[::-1])  # unsorted input is sorted
    expected = Slerp(times, rotations)(query).as_matrix()
    np.testing.assert_allclose(out[:, :3, :3], expected, atol=1e-9)
    np.testing.assert_allclose(out[:, :3, 3], np.stack([query, np.negative(query), 2 * np.array(query)], 1),
                               atol=1e-9)


def test_interpolate_poses_with_one_sample_repeats_it():
    pose = G.xyzrpy_to_matrix((1, 2, 3, 0.1, 0.2, 0.3))
    out = G.interpolate_poses(np.array([0.0, 0.0]), np.array([0.0, 0.0]), np.stack([pose, pose]))
    np.testing.assert_array_equal(out, np.stack([pose, pose]))


def test_old_import_paths_still_work():
    from locbench.datasets.common import euler_to_rotation, interpolate_poses, xyzrpy_to_matrix
    from locbench.types import quaternion_exp, quaternion_log, quaternion_to_rotation, rotation_to_quaternion
    from locbench_baselines.mean_pose import mean_pose
    from locbench_retrieval.common import yaw_rotation

    assert euler_to_rotation is G.euler_to_rotation and interpolate_poses is G.interpolate_poses
    assert xyzrpy_to_matrix is G.xyzrpy_to_matrix and yaw_rotation is G.yaw_rotation
    assert (quaternion_exp, quaternion_log, quaternion_to_rotation, rotation_to_quaternion) == (
        G.quaternion_exp, G.quaternion_log, G.quaternion_to_rotation, G.rotation_to_quaternion)
    assert mean_pose is G.mean_pose
