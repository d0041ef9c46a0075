"""The one attitude error, against Drake's own rotation angle."""

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RotationMatrix

from cdpr_drake.model.run_series import attitude_errors, rotation_angles, rotation_matrices


def _random_quaternions(rng, n, angles):
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    return np.column_stack([np.cos(angles / 2), axis * np.sin(angles / 2)[:, None]])


def test_rotation_angles_are_drakes_angle_axis_angles():
    rng = np.random.default_rng(7)
    n = 200
    Ra = rotation_matrices(rng.normal(size=(n, 4)))
    Rb = rotation_matrices(rng.normal(size=(n, 4)))
    drake = [RotationMatrix(b.T @ a).ToAngleAxis().angle() for a, b in zip(Ra, Rb)]
    np.testing.assert_allclose(rotation_angles(Ra, Rb), drake, rtol=1e-12, atol=1e-14)


def test_attitude_errors_keep_their_digits_near_zero_and_pi():
    # Small angles are where arccos of the cosine loses half the digits (1e-9 rad comes out
    # ~2e-8 or 0); pi - 1e-9 is where the rotation axis flips.
    rng = np.random.default_rng(11)
    angles = np.array([1e-12, 1e-9, 1e-6, 0.3, 2.0, np.pi - 1e-7])
    q = _random_quaternions(rng, len(angles), angles)
    qd = np.tile([1.0, 0.0, 0.0, 0.0], (len(angles), 1))
    np.testing.assert_allclose(attitude_errors(q, qd), angles, rtol=1e-6)
    np.testing.assert_allclose(attitude_errors(-2.0 * q, qd), angles, rtol=1e-6)  # sign, norm


def test_attitude_error_is_the_angle_between_two_attitudes():
    rng = np.random.default_rng(5)
    q, qd = rng.normal(size=(50, 4)), rng.normal(size=(50, 4))
    drake = []
    for a, b in zip(q, qd):
        Ra = RotationMatrix(Quaternion(a / np.linalg.norm(a)))
        Rb = RotationMatrix(Quaternion(b / np.linalg.norm(b)))
        drake.append((Rb.inverse() @ Ra).ToAngleAxis().angle())
    np.testing.assert_allclose(attitude_errors(q, qd), drake, rtol=1e-11, atol=1e-14)
