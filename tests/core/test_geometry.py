"""Pose conventions: round trips, vendor formulas written out by hand, and malformed poses."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from helpers import ALL_CONVENTIONS
from selfcal.errors import InputError
from selfcal.exports.common import rpy
from selfcal.geometry import (invert_transform, parse_pose_convention, pose_to_transform, quaternion_xyzw,
                              rotation_angle_deg, transform_to_pose)


def Rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def Ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def Rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def random_pose(rng):
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = rng.uniform(-1500, 1500, 3)
    return T


@pytest.mark.parametrize("convention", ALL_CONVENTIONS)
@pytest.mark.parametrize("degrees", [True, False])
def test_every_convention_round_trips(convention, degrees):
    rng = np.random.default_rng(7)
    for _ in range(50):
        T = random_pose(rng)
        values = transform_to_pose(T, convention, degrees=degrees)
        assert len(values) == parse_pose_convention(convention).size
        back = pose_to_transform(values, convention, degrees=degrees)
        assert np.allclose(back, T, atol=1e-12, rtol=0)


def test_kuka_abc_is_rz_ry_rx():
    X, Y, Z, A, B, C = 100.0, -20.0, 350.0, 30.0, -50.0, 120.0
    T = pose_to_transform([X, Y, Z, A, B, C], "kuka_abc", degrees=True)
    expected = Rz(np.radians(A)) @ Ry(np.radians(B)) @ Rx(np.radians(C))
    assert np.allclose(T[:3, :3], expected, atol=1e-14)
    assert np.allclose(T[:3, 3], [X, Y, Z])


def test_fanuc_wpr_is_fixed_xyz():
    W, P, R = 170.0, -25.0, 60.0
    T = pose_to_transform([1.0, 2.0, 3.0, W, P, R], "fanuc_wpr", degrees=True)
    expected = Rz(np.radians(R)) @ Ry(np.radians(P)) @ Rx(np.radians(W))
    assert np.allclose(T[:3, :3], expected, atol=1e-14)


def test_kuka_and_fanuc_agree_on_reversed_angles():
    kuka = pose_to_transform([0, 0, 0, 10.0, 20.0, 30.0], "kuka_abc", degrees=True)
    fanuc = pose_to_transform([0, 0, 0, 30.0, 20.0, 10.0], "fanuc_wpr", degrees=True)
    assert np.allclose(kuka, fanuc, atol=1e-14)


def test_abb_quaternion_has_scalar_first():
    angle = np.radians(40.0)
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    q1, q2, q3, q4 = np.cos(angle / 2), *(np.sin(angle / 2) * axis)
    T = pose_to_transform([0, 0, 0, q1, q2, q3, q4], "abb_quat", degrees=True)
    assert np.isclose(rotation_angle_deg(T[:3, :3]), 40.0)
    assert np.allclose(T[:3, :3] @ axis, axis)


def test_ur_rotation_vector_is_rodrigues():
    v = np.array([0.3, -1.1, 0.7])
    theta = np.linalg.norm(v)
    k = v / theta
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    expected = np.eye(3) + np.sin(theta) * Kx + (1 - np.cos(theta)) * Kx @ Kx
    T = pose_to_transform([0.4, 0.1, 0.2, *v], "ur_rotvec", degrees=False)
    assert np.allclose(T[:3, :3], expected, atol=1e-14)


def test_rotvec_degrees_flag():
    T_deg = pose_to_transform([0, 0, 0, 0, 0, 90.0], "xyz_rotvec", degrees=True)
    T_rad = pose_to_transform([0, 0, 0, 0, 0, np.pi / 2], "xyz_rotvec", degrees=False)
    assert np.allclose(T_deg, T_rad, atol=1e-15)
    assert np.allclose(T_deg[:3, :3], Rz(np.pi / 2), atol=1e-15)


def test_xyzw_and_wxyz_differ_only_in_order():
    q_wxyz = [0.5, 0.5, 0.5, 0.5]
    a = pose_to_transform([0, 0, 0, *q_wxyz], "xyz_quat_wxyz", degrees=True)
    b = pose_to_transform([0, 0, 0, 0.5, 0.5, 0.5, 0.5], "xyz_quat_xyzw", degrees=True)
    assert np.allclose(a, b)
    c = pose_to_transform([0, 0, 0, 0.9, 0.1, 0.3, 0.3] / np.linalg.norm([0.9, 0.1, 0.3, 0.3]),
                          "xyz_quat_wxyz", degrees=True)
    d = pose_to_transform([0, 0, 0, 0.9, 0.1, 0.3, 0.3] / np.linalg.norm([0.9, 0.1, 0.3, 0.3]),
                          "xyz_quat_xyzw", degrees=True)
    assert rotation_angle_deg(c[:3, :3].T @ d[:3, :3]) > 1.0


def test_invert_transform_cancels():
    rng = np.random.default_rng(3)
    T = random_pose(rng)
    assert np.allclose(invert_transform(T) @ T, np.eye(4), atol=1e-12)
    stack = np.array([random_pose(rng) for _ in range(4)])
    assert np.allclose(invert_transform(stack) @ stack, np.eye(4), atol=1e-12)


@pytest.mark.parametrize("name", ["quat", "xyz_euler_xyY", "xyz_euler_xxy", "xyz_euler_ab", "euler_xyz", 7])
def test_unknown_conventions_are_refused(name):
    with pytest.raises(InputError):
        parse_pose_convention(name)


@pytest.mark.parametrize("values, convention, message", [
    ([0, 0, 0, 0, 0, 0, 0], "xyz_quat_wxyz", "zero"),
    ([0, 0, 0, 1.0, 0.2, 0, 0], "xyz_quat_wxyz", "norm"),
    ([0, 0, 0, 1, 0, 0], "xyz_quat_wxyz", "7 numbers"),
    ([0, 0, float("nan"), 0, 0, 0], "xyz_rotvec", "NaN"),
    ([0, 0, float("inf"), 0, 0, 0], "xyz_euler_xyz", "NaN or infinity"),
    ([2, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1], "matrix", "not a rotation"),
    ([-1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1], "matrix", "not a rotation"),
    ([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 1, 1], "matrix", "last row"),
    (["a", 0, 0, 0, 0, 0], "xyz_rotvec", "numbers"),
])
def test_malformed_poses_are_refused(values, convention, message):
    with pytest.raises(InputError, match=message):
        pose_to_transform(values, convention, degrees=True)


def test_rounded_quaternion_is_accepted_and_normalised():
    q = np.array([0.7071, 0.7071, 0.0, 0.0])  # as a controller prints it: four decimals
    T = pose_to_transform([0, 0, 0, *q], "xyz_quat_wxyz", degrees=True)
    assert np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-14)


def special_rotations() -> np.ndarray:
    """Random rotations, and those where a formula branches: the identity, half turns about each axis and
    about diagonals (a zero scalar part), and URDF's gimbal lock (pitch +-90 deg)."""
    half_turns = Rotation.from_rotvec(np.pi * np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [0, -1, 1],
                                                        [1, 1, 1]]) / np.linalg.norm([[1, 0, 0], [0, 1, 0],
                                                        [0, 0, 1], [1, 1, 0], [0, -1, 1], [1, 1, 1]], axis=1)[:, None])
    locked = Rotation.from_euler("xyz", [[0.3, np.pi / 2, -0.2], [0.3, -np.pi / 2, 0.5]])
    rotations = [Rotation.identity(), *half_turns, *locked, *Rotation.random(2000, rng=np.random.default_rng(8))]
    return np.array([r.as_matrix() for r in rotations])


def test_quaternion_agrees_with_scipy():
    """quaternion_xyzw exists so that the ROS exports start without scipy.spatial; it must give scipy's answer."""
    for R in special_rotations():
        expected = Rotation.from_matrix(R).as_quat(canonical=True)
        assert np.allclose(quaternion_xyzw(R), expected, atol=1e-12), R


def test_the_rotation_conversions_agree_with_scipy():
    """exp_so3, log_so3, the quaternion conversions and the nearest rotation are written here so that a solve starts
    without scipy.spatial (docs/benchmarks.md, the CLI start); they must give scipy's answers, small angles, half
    turns and nearly orthonormal matrices included."""
    from selfcal.geometry import (exp_so3, log_so3, nearest_rotation, quaternion_to_matrix, quaternions_xyzw,
                                  rotation_angle_deg)

    R = special_rotations()
    tiny = Rotation.from_rotvec(np.random.default_rng(1).normal(0, 1e-6, (50, 3))).as_matrix()
    matrices = np.concatenate([R, tiny])
    scipy = Rotation.from_matrix(matrices)
    q = quaternions_xyzw(matrices)
    assert np.all(q[:, 3] >= 0) and np.allclose(np.abs(np.sum(q * scipy.as_quat(), axis=1)), 1, atol=1e-12)
    below_half_turn = scipy.magnitude() < np.pi - 1e-9  # a half turn's vector is either of two opposite ones
    assert np.allclose(log_so3(matrices)[below_half_turn], scipy.as_rotvec()[below_half_turn], atol=1e-12)
    assert np.allclose(exp_so3(log_so3(matrices)), matrices, atol=1e-12)
    assert np.allclose(rotation_angle_deg(matrices), np.degrees(scipy.magnitude()), atol=1e-10)
    phi = np.concatenate([np.random.default_rng(2).normal(0, 2, (200, 3)), scipy.as_rotvec()])
    assert np.allclose(exp_so3(phi), Rotation.from_rotvec(phi).as_matrix(), atol=1e-14)
    assert np.allclose(quaternion_to_matrix(scipy.as_quat()), matrices, atol=1e-14)
    assert exp_so3(phi[:200].reshape(10, 20, 3)).shape == (10, 20, 3, 3)
    noisy = R[3] + np.random.default_rng(3).normal(0, 1e-4, (3, 3))
    assert np.allclose(nearest_rotation(noisy), Rotation.from_matrix(noisy).as_matrix(), atol=1e-12)


def test_urdf_rpy_rebuilds_the_rotation_and_agrees_with_scipy():
    for R in special_rotations():
        T = np.eye(4)
        T[:3, :3] = R
        roll, pitch, yaw = rpy(T)
        assert np.allclose(Rotation.from_euler("xyz", [roll, pitch, yaw]).as_matrix(), R, atol=1e-9)
        if abs(abs(pitch) - np.pi / 2) > 1e-3:
            difference = np.subtract([roll, pitch, yaw], Rotation.from_matrix(R).as_euler("xyz"))
            assert np.allclose(np.angle(np.exp(1j * difference)), 0.0, atol=1e-9)  # pi and -pi are one angle


@pytest.mark.parametrize("scale", [0.0, 1e-9, 1e-5, 1e-3, 0.7, 3.1, 40.0, 1e100, 1e160, np.inf, np.nan])
def test_one_rotation_vector_gets_what_a_batch_of_them_gets(scale):
    """exp_so3 and left_jacobian take one vector in scalars (faster): the same matrices as the batched formula,
    scipy's rotation, and for a divergent step's vector (infinite, NaN) the batch's NaN, not an exception."""
    from selfcal.geometry import exp_so3, left_jacobian

    phi = scale * np.array([0.48, -0.6, 0.64])
    with np.errstate(all="ignore"):
        for function in (exp_so3, left_jacobian):
            one, batch = function(phi), function(phi[None])[0]
            np.testing.assert_allclose(one, batch, rtol=1e-14, atol=1e-15)
            assert np.array_equal(np.isnan(one), np.isnan(batch))
    if np.isfinite(scale) and scale < 1e10:
        np.testing.assert_allclose(exp_so3(phi), Rotation.from_rotvec(phi).as_matrix(), atol=1e-14)
