"""Pose trajectories: the paper's pitch ramp by hand, splines through their knots with
V and A equal to finite differences of the pose (angular velocity from dR/dt R^T), the
callable wrapper against the spline and against a hand-differentiated rotation, and
input validation."""

import numpy as np
import pytest

from cdpr_drake.model.trajectory import (
    CallablePose, PiecewisePolynomialPose, PitchRamp, rpy_motion_to_spatial)

HOME = np.array([0.0, 0.0, 0.42])


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _rot(rpy):
    """The paper's Eq. 1: Rz(yaw) Ry(pitch) Rx(roll), written out here."""
    return _rz(rpy[2]) @ _ry(rpy[1]) @ _rx(rpy[0])


def _vee(S):
    """Axial vector of the antisymmetric part of S."""
    A = 0.5 * (S - S.T)
    return np.array([A[2, 1], A[0, 2], A[1, 0]])


def _fd_twist(traj, t, h=1e-6):
    """[v; w] from central differences of the pose: v = dp/dt, [w]x = dR/dt R^T."""
    a, b, c = traj(t - h), traj(t), traj(t + h)
    v = (c.position - a.position) / (2 * h)
    w = _vee((c.rotation - a.rotation) / (2 * h) @ b.rotation.T)
    return np.concatenate([v, w])


def _fd_acceleration(traj, t, H=2e-4):
    """[a; alpha] as central differences of the pose-differenced twist."""
    return (_fd_twist(traj, t + H) - _fd_twist(traj, t - H)) / (2 * H)


# ---- PitchRamp --------------------------------------------------------------

def test_pitch_ramp_hand_values():
    ramp = PitchRamp(HOME)
    for t in (0.0, 1.3, 4.0):
        s = ramp(t)
        beta = np.pi / 30 - np.pi / 45 * t
        np.testing.assert_array_equal(s.position, HOME)
        c, sn = np.cos(beta), np.sin(beta)
        np.testing.assert_allclose(s.rotation, [[c, 0, sn], [0, 1, 0], [-sn, 0, c]], atol=1e-15)
        np.testing.assert_allclose(s.rpy, [0.0, beta, 0.0], atol=1e-15)
        np.testing.assert_allclose(s.velocity, [0, 0, 0, 0, -np.pi / 45, 0], atol=1e-15)
        np.testing.assert_array_equal(s.acceleration, np.zeros(6))
        # motion_vector: [p, q (w, x, y, z), V, A] with q of a rotation beta about +y.
        np.testing.assert_allclose(
            s.motion_vector(),
            np.concatenate([HOME, [np.cos(beta / 2), 0, np.sin(beta / 2), 0],
                            [0, 0, 0, 0, -np.pi / 45, 0], np.zeros(6)]), atol=1e-15)
    # Its twist is the finite difference of its pose.
    np.testing.assert_allclose(ramp(2.0).velocity, _fd_twist(ramp, 2.0), atol=1e-9)


def test_pitch_ramp_custom_parameters():
    s = PitchRamp([0.1, 0.0, 0.4], beta_start=0.2, beta_rate=0.5)(2.0)
    np.testing.assert_allclose(s.rpy, [0, 1.2, 0])
    np.testing.assert_allclose(s.velocity[3:], [0, 0.5, 0])


# ---- PiecewisePolynomialPose ----------------------------------------------

TIMES = [0.0, 0.7, 1.5, 2.0]
POSITIONS = [[0.0, 0.0, 0.42], [0.01, -0.005, 0.43], [0.02, 0.004, 0.41], [0.0, 0.0, 0.42]]
RPY = [[0.0, 0.1, 0.0], [0.05, -0.1, 0.2], [-0.1, 0.3, -0.4], [0.02, 0.0, 0.1]]


@pytest.fixture(scope="module")
def spline():
    return PiecewisePolynomialPose(TIMES, POSITIONS, RPY)


def test_spline_passes_through_its_knots(spline):
    for t, p, rpy in zip(TIMES, POSITIONS, RPY):
        s = spline(t)
        np.testing.assert_allclose(s.position, p, atol=1e-14)
        np.testing.assert_allclose(s.rpy, rpy, atol=1e-14)
        np.testing.assert_allclose(s.rotation, _rot(rpy), atol=1e-14)
    # Clamped: at rest at both ends.
    np.testing.assert_allclose(spline(TIMES[0]).velocity, 0, atol=1e-14)
    np.testing.assert_allclose(spline(TIMES[-1]).velocity, 0, atol=1e-14)


@pytest.mark.parametrize("t", [0.2, 0.7, 1.1, 1.77])
def test_spline_twist_and_acceleration_are_derivatives_of_the_pose(spline, t):
    s = spline(t)
    fd_V = _fd_twist(spline, t)
    assert np.linalg.norm(fd_V[3:]) > 0.1  # a real rotation rate is being checked
    np.testing.assert_allclose(s.velocity, fd_V, atol=1e-8)
    fd_A = _fd_acceleration(spline, t)
    assert np.linalg.norm(fd_A[3:]) > 0.1
    # Near a knot the third derivative jumps: the O(H) error of the difference is larger.
    np.testing.assert_allclose(s.acceleration, fd_A, atol=2e-3 if t == 0.7 else 1e-5)


def test_spline_angular_velocity_is_not_rpy_rates(spline):
    """At a pose with roll, pitch and yaw all non-zero, w differs from d(rpy)/dt."""
    t, h = 1.1, 1e-6
    rpy_rate = (spline(t + h).rpy - spline(t - h).rpy) / (2 * h)
    w = spline(t).velocity[3:]
    assert np.linalg.norm(w - rpy_rate) > 1e-2 * np.linalg.norm(rpy_rate)


def test_spline_holds_the_end_poses_outside_its_time_range(spline):
    for t, k in ((-1.0, 0), (-1e-3, 0), (2.5, -1), (100.0, -1)):
        s = spline(t)
        np.testing.assert_allclose(s.position, POSITIONS[k], atol=1e-14)
        np.testing.assert_allclose(s.rotation, _rot(RPY[k]), atol=1e-14)
        np.testing.assert_array_equal(s.velocity, np.zeros(6))
        np.testing.assert_array_equal(s.acceleration, np.zeros(6))


def test_two_knot_spline_is_the_clamped_cubic():
    """Two knots, zero end rates: x(t) = x0 + (x1 - x0)(3 s^2 - 2 s^3), s = t / T."""
    T = 2.0
    sp = PiecewisePolynomialPose([0.0, T], [[0, 0, 0.42], [0.1, 0, 0.42]], [[0, 0, 0], [0, 0, 0]])
    for t in (0.3, 1.0, 1.6):
        s = t / T
        np.testing.assert_allclose(sp(t).position[0], 0.1 * (3 * s**2 - 2 * s**3), atol=1e-14)
        np.testing.assert_allclose(sp(t).velocity[0], 0.1 * (6 * s - 6 * s**2) / T, atol=1e-13)
        np.testing.assert_allclose(sp(t).acceleration[0], 0.1 * (6 - 12 * s) / T**2, atol=1e-12)


# ---- CallablePose -----------------------------------------------------------

def test_callable_pose_agrees_with_the_spline_on_the_same_motion(spline):
    wrapped = CallablePose(lambda t: (spline(t).position, spline(t).rpy), h=1e-4)
    for t in (0.3, 1.1, 1.8):
        a, b = wrapped(t), spline(t)
        np.testing.assert_allclose(a.position, b.position, atol=1e-15)
        np.testing.assert_allclose(a.rotation, b.rotation, atol=1e-15)
        np.testing.assert_allclose(a.velocity, b.velocity, atol=1e-7)
        np.testing.assert_allclose(a.acceleration, b.acceleration, atol=1e-5)


def test_callable_pose_against_a_hand_differentiated_rotation():
    """yaw = a t, pitch = b t: R = Rz(a t) Ry(b t), so w = a z + b Rz(a t) y and
    alpha = a z x (b Rz(a t) y) (constant rates); p = (c t^2, 0, 0.42)."""
    a, b, c = 0.7, -0.4, 0.05
    pose = CallablePose(lambda t: ([c * t * t, 0.0, 0.42], [0.0, b * t, a * t]), h=1e-4)
    for t in (0.0, 0.5, 1.9):
        s = pose(t)
        z = np.array([0, 0, 1.0])
        y_rot = _rz(a * t) @ np.array([0, 1.0, 0])
        np.testing.assert_allclose(s.rotation, _rz(a * t) @ _ry(b * t), atol=1e-15)
        np.testing.assert_allclose(s.velocity, np.concatenate([[2 * c * t, 0, 0],
                                                               a * z + b * y_rot]), atol=1e-8)
        np.testing.assert_allclose(s.acceleration, np.concatenate([[2 * c, 0, 0],
                                                                   np.cross(a * z, b * y_rot)]),
                                   atol=1e-6)


def test_rpy_motion_to_spatial_by_hand():
    """Random RPY motion: w and alpha against dR/dt R^T of Eq. 1 and its time difference."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        rpy, rd, rdd = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
        w, alpha = rpy_motion_to_spatial(rpy, rd, rdd)

        def w_at(t, h=1e-6):
            r = lambda s: rpy + rd * s + 0.5 * rdd * s * s  # noqa: E731
            return _vee((_rot(r(t + h)) - _rot(r(t - h))) / (2 * h) @ _rot(r(t)).T)

        np.testing.assert_allclose(w, w_at(0.0), atol=1e-8)
        np.testing.assert_allclose(alpha, (w_at(1e-4) - w_at(-1e-4)) / 2e-4, atol=1e-6)


# ---- validation -------------------------------------------------------------

@pytest.mark.parametrize("make, field", [
    (lambda: PitchRamp([0.0, 0.42]), "position"),
    (lambda: PitchRamp([0.0, 0.0, np.nan]), "position"),
    (lambda: PitchRamp(HOME, beta_start="x"), "beta_start"),
    (lambda: PitchRamp(HOME, beta_rate=np.inf), "beta_rate"),
    (lambda: PiecewisePolynomialPose([0.0], [[0, 0, 0]], [[0, 0, 0]]), "times"),
    (lambda: PiecewisePolynomialPose([0.0, 1.0, 1.0], POSITIONS[:3], RPY[:3]), "times"),
    (lambda: PiecewisePolynomialPose([1.0, 0.0], POSITIONS[:2], RPY[:2]), "times"),
    (lambda: PiecewisePolynomialPose(TIMES, POSITIONS[:3], RPY), "positions"),
    (lambda: PiecewisePolynomialPose(TIMES, np.zeros((4, 2)), RPY), "positions"),
    (lambda: PiecewisePolynomialPose(TIMES, POSITIONS, np.zeros((4, 4))), "rpy"),
    (lambda: PiecewisePolynomialPose(TIMES, POSITIONS, np.full((4, 3), np.nan)), "rpy"),
    (lambda: CallablePose(lambda t: (HOME, np.zeros(3)), h=0.0), "h"),
    (lambda: CallablePose(lambda t: (HOME, np.zeros(3)), h=-1e-3), "h"),
    (lambda: CallablePose("not a function"), "f"),
    (lambda: CallablePose(lambda t: (HOME, np.zeros(2)))(0.0), "rpy"),
    (lambda: CallablePose(lambda t: ([0.0, 0.0], np.zeros(3)))(0.0), "position"),
])
def test_bad_inputs_raise_naming_the_field(make, field):
    with pytest.raises(ValueError, match=field):
        make()


def test_pitch_ramp_closed_form_motion_vector_is_the_sampled_one():
    ramp = PitchRamp([0.01, -0.02, 0.42], beta_start=0.3, beta_rate=-0.7)
    for t in (0.0, 0.37, 2.5, 11.0):   # up to beta = -7.4 rad: several turns
        sample = ramp(t)
        motion = ramp.motion_vector(t)
        q_ref = sample.motion_vector()[3:7]
        # A quaternion and its negative are the same rotation.
        sign = 1.0 if q_ref @ motion[3:7] >= 0 else -1.0
        np.testing.assert_allclose(motion[3:7], sign * q_ref, atol=1e-15)
        np.testing.assert_array_equal(np.delete(motion, range(3, 7)),
                                      np.delete(sample.motion_vector(), range(3, 7)))
        np.testing.assert_array_equal(ramp.rpy(t), sample.rpy)
