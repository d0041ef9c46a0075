"""Tests of cdpr_drake.model.kinematics against hand computation, finite differences and
the paper's explicit formulas (Eq. 1-3) and the geometry facts of docs/model.md §2."""

import numpy as np
import pytest
import scipy.linalg
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
from pydrake.math import RollPitchYaw, RotationMatrix
from scipy.optimize import linprog
from scipy.spatial.transform import Rotation

from cdpr_drake.model.kinematics import (
    ForwardKinematicsError,
    angular_velocity_from_rpy_rates,
    as_rotation_matrix,
    forward_kinematics,
    inverse_kinematics,
    null_space_basis,
    skew,
    structure_matrix_derivative,
    wire_geometry,
)
from cdpr_drake.model.rig import load_rig

RIG = load_rig()
N_POSES = 20


def eq1(phi, beta, psi):
    """The paper's Eq. 1, typed element by element: rot(z, psi) rot(y, beta) rot(x, phi)."""
    c, s = np.cos, np.sin
    return np.array([
        [c(psi) * c(beta), c(psi) * s(beta) * s(phi) - s(psi) * c(phi),
         c(psi) * s(beta) * c(phi) + s(psi) * s(phi)],
        [s(psi) * c(beta), s(psi) * s(beta) * s(phi) + c(psi) * c(phi),
         s(psi) * s(beta) * c(phi) - c(psi) * s(phi)],
        [-s(beta), c(beta) * s(phi), c(beta) * c(phi)],
    ])


def random_poses(n=N_POSES, seed=1):
    """Poses in the workspace: a few cm around home, up to ~10 degrees per angle."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        p = RIG.home_position + rng.uniform(-0.03, 0.03, 3)
        rpy = rng.uniform(-np.radians(10), np.radians(10), 3)
        yield p, rpy


def hand_geometry(rig, p, R):
    """Lengths, unit vectors and J computed wire by wire from B, P, R (Eq. 2, 3)."""
    m = rig.num_wires
    l, u, J = np.empty(m), np.empty((m, 3)), np.empty((6, m))
    for i in range(m):
        r = R @ rig.attachments[i]
        L = rig.pulleys[i] - p - r
        l[i] = np.sqrt(L @ L)
        u[i] = L / l[i]
        J[:3, i] = u[i]
        J[3:, i] = np.cross(r, u[i])
    return l, u, J


def test_rotation_is_paper_eq1_for_every_input_form():
    for p, (phi, beta, psi) in random_poses():
        R_paper = eq1(phi, beta, psi)
        rpy = RollPitchYaw(phi, beta, psi)
        forms = [np.array([phi, beta, psi]), rpy, rpy.ToRotationMatrix(),
                 rpy.ToQuaternion(), R_paper]
        geos = [wire_geometry(RIG, p, R) for R in forms]
        for R, geo in zip(forms, geos):
            np.testing.assert_allclose(as_rotation_matrix(R), R_paper, atol=1e-15)
            np.testing.assert_allclose(geo.rotation, R_paper, atol=1e-15)
        for geo in geos[1:]:  # RotationMatrix, Quaternion, ... give identical results
            np.testing.assert_allclose(geo.lengths, geos[0].lengths, rtol=1e-15, atol=0)
            np.testing.assert_allclose(geo.J, geos[0].J, rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match="rotation"):
        as_rotation_matrix(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="position"):
        wire_geometry(RIG, [0.0, 0.0], np.eye(3))


def test_skew_is_the_cross_product():
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=3), rng.normal(size=3)
    np.testing.assert_allclose(skew(a) @ b, np.cross(a, b), atol=1e-15)


def test_lengths_unit_vectors_and_structure_matrix_by_hand():
    for p, rpy in random_poses():
        R = eq1(*rpy)
        geo = wire_geometry(RIG, p, R)
        l, u, J = hand_geometry(RIG, p, R)
        np.testing.assert_allclose(geo.lengths, l, rtol=1e-14)
        np.testing.assert_allclose(geo.unit_vectors, u, atol=1e-14)
        np.testing.assert_allclose(np.linalg.norm(geo.unit_vectors, axis=1), 1.0, atol=1e-14)
        np.testing.assert_allclose(geo.J, J, atol=1e-14)
        np.testing.assert_allclose(geo.attachment_vectors, RIG.attachments @ R.T, atol=1e-15)
        np.testing.assert_allclose(geo.vectors, u * l[:, None], atol=1e-14)
        # u points from the aircraft (attachment) to the pulley.
        np.testing.assert_allclose(p + geo.attachment_vectors + geo.vectors, RIG.pulleys,
                                   atol=1e-14)


def test_J_times_tension_is_the_wrench_of_the_wires_about_O():
    rng = np.random.default_rng(3)
    for p, rpy in random_poses():
        R = eq1(*rpy)
        t = rng.uniform(10.0, 500.0, RIG.num_wires)
        force, moment = np.zeros(3), np.zeros(3)
        for i in range(RIG.num_wires):
            attach_world = p + R @ RIG.attachments[i]
            pull = RIG.pulleys[i] - attach_world
            f = t[i] * pull / np.linalg.norm(pull)
            force += f
            moment += np.cross(attach_world - p, f)  # about O'
        w = wire_geometry(RIG, p, R).J @ t
        np.testing.assert_allclose(w[:3], force, rtol=1e-13, atol=1e-10)
        np.testing.assert_allclose(w[3:], moment, rtol=1e-13, atol=1e-10)


class Trajectory:
    """p(t) = p0 + v t + a t^2/2, R(t) = exp([w1 t]x) R0 exp([w2 t]x) (exp map by scipy).

    Its true world angular velocity is w(t) = w1 + exp([w1 t]x) R0 w2 and its angular
    acceleration alpha(t) = w1 x (exp([w1 t]x) R0 w2): not parallel to w.
    """

    def __init__(self, rng):
        self.p0 = RIG.home_position + rng.uniform(-0.03, 0.03, 3)
        self.R0 = eq1(*rng.uniform(-0.17, 0.17, 3))
        self.v, self.a = rng.normal(0, 0.2, 3), rng.normal(0, 0.5, 3)
        self.w1, self.w2 = rng.normal(0, 0.5, 3), rng.normal(0, 0.5, 3)

    def pose(self, t):
        R = (Rotation.from_rotvec(self.w1 * t).as_matrix() @ self.R0
             @ Rotation.from_rotvec(self.w2 * t).as_matrix())
        return self.p0 + self.v * t + 0.5 * self.a * t**2, R

    def V(self):
        return np.concatenate([self.v, self.w1 + self.R0 @ self.w2])

    def V_dot(self):
        return np.concatenate([self.a, np.cross(self.w1, self.R0 @ self.w2)])

    def lengths(self, t):
        return hand_geometry(RIG, *self.pose(t))[0]


def test_trajectory_angular_velocity_is_the_true_one():
    """The test's own trajectory: w = vee(R_dot R^T) by finite difference."""
    traj = Trajectory(np.random.default_rng(4))
    h = 1e-6
    R_dot = (traj.pose(h)[1] - traj.pose(-h)[1]) / (2 * h)
    W = R_dot @ traj.R0.T
    np.testing.assert_allclose(W, -W.T, atol=1e-8)
    np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], traj.V()[3:], atol=1e-8)


@pytest.mark.parametrize("seed", range(5))
def test_length_rates_and_accelerations_match_finite_differences(seed):
    traj = Trajectory(np.random.default_rng(10 + seed))
    kin = inverse_kinematics(RIG, *traj.pose(0.0), traj.V(), traj.V_dot())
    l_0 = traj.lengths(0.0)
    np.testing.assert_allclose(kin.lengths, l_0, rtol=1e-14)
    h = 1e-5
    l_dot_fd = (traj.lengths(h) - traj.lengths(-h)) / (2 * h)
    np.testing.assert_allclose(kin.length_rates, l_dot_fd,
                               atol=1e-7 * np.abs(l_dot_fd).max())
    np.testing.assert_allclose(kin.length_rates, -kin.geometry.J.T @ traj.V(), atol=1e-15)
    h = 2e-4
    l_ddot_fd = (traj.lengths(h) - 2 * l_0 + traj.lengths(-h)) / h**2
    np.testing.assert_allclose(kin.length_accelerations, l_ddot_fd,
                               atol=1e-6 * np.abs(l_ddot_fd).max())
    # The J_dot term matters: without it the acceleration would be visibly wrong.
    assert np.abs(-kin.geometry.J.T @ traj.V_dot() - l_ddot_fd).max() > \
        1e-2 * np.abs(l_ddot_fd).max()


@pytest.mark.parametrize("seed", range(5))
def test_structure_matrix_derivative_matches_finite_difference(seed):
    traj = Trajectory(np.random.default_rng(20 + seed))
    h = 1e-6
    J_dot_fd = (hand_geometry(RIG, *traj.pose(h))[2]
                - hand_geometry(RIG, *traj.pose(-h))[2]) / (2 * h)
    J_dot = structure_matrix_derivative(wire_geometry(RIG, *traj.pose(0.0)), traj.V())
    np.testing.assert_allclose(J_dot, J_dot_fd, atol=1e-7 * np.abs(J_dot_fd).max())


def test_angular_velocity_from_rpy_rates_matches_eq1_derivative():
    rng = np.random.default_rng(5)
    for _ in range(10):
        rpy, rpy_dot = rng.uniform(-0.5, 0.5, 3), rng.normal(size=3)
        h = 1e-6
        R_dot = (eq1(*(rpy + h * rpy_dot)) - eq1(*(rpy - h * rpy_dot))) / (2 * h)
        W = R_dot @ eq1(*rpy).T
        np.testing.assert_allclose(angular_velocity_from_rpy_rates(rpy, rpy_dot),
                                   [W[2, 1], W[0, 2], W[1, 0]], atol=1e-8)


def test_autodiff_gradient_of_lengths_is_minus_u():
    p, rpy = next(random_poses(1, seed=6))
    p_ad = InitializeAutoDiff(p).ravel()
    geo = wire_geometry(RIG, p_ad, eq1(*rpy))
    _, u, _ = hand_geometry(RIG, p, eq1(*rpy))
    np.testing.assert_allclose(ExtractGradient(geo.lengths), -u, atol=1e-14)


def rotation_angle(Ra, Rb):
    return np.linalg.norm(Rotation.from_matrix(Ra @ Rb.T).as_rotvec())


def test_forward_kinematics_recovers_random_poses_from_home_seed():
    for p, rpy in random_poses(seed=7):
        R = eq1(*rpy)
        lengths = hand_geometry(RIG, p, R)[0]
        fk = forward_kinematics(RIG, lengths)  # seed: the home pose
        residual = np.abs(hand_geometry(RIG, fk.position, fk.rotation)[0] - lengths).max()
        assert residual <= 1e-10 and fk.residual <= 1e-10
        assert np.abs(fk.position - p).max() < 5e-9
        assert rotation_angle(fk.rotation, R) < 5e-9
        np.testing.assert_allclose(fk.rotation @ fk.rotation.T, np.eye(3), atol=1e-14)


def test_forward_kinematics_accepts_a_seed_pose():
    p, rpy = next(random_poses(1, seed=8))
    lengths = hand_geometry(RIG, p, eq1(*rpy))[0]
    fk = forward_kinematics(RIG, lengths, p0=p + 1e-3, R0=RotationMatrix(RollPitchYaw(rpy)))
    assert np.abs(fk.position - p).max() < 5e-9 and fk.iterations <= 4
    # Seeded at the answer: nothing to do.
    exact = forward_kinematics(RIG, lengths, p0=p, R0=eq1(*rpy))
    assert exact.iterations == 0 and exact.residual <= 1e-10
    np.testing.assert_array_equal(exact.position, p)


def test_forward_kinematics_fails_clearly_on_unreachable_lengths():
    with pytest.raises(ForwardKinematicsError, match=r"residual .* m > tol") as info:
        forward_kinematics(RIG, np.full(8, 10.0))
    assert info.value.residual > 1e-10
    # Wires 1 and 5 start 0.84 m apart and their attachments are 0.51 m apart:
    # 1 cm each cannot close the loop.
    lengths = hand_geometry(RIG, RIG.home_position, np.eye(3))[0]
    lengths[[0, 4]] = 0.01
    with pytest.raises(ForwardKinematicsError, match="residual"):
        forward_kinematics(RIG, lengths)
    p, rpy = next(random_poses(1, seed=9))
    with pytest.raises(ForwardKinematicsError, match="after 1 iterations") as info:
        forward_kinematics(RIG, hand_geometry(RIG, p, eq1(*rpy))[0], max_iterations=1)
    assert info.value.residual > 1e-10
    with pytest.raises(ValueError, match="max_iterations"):
        forward_kinematics(RIG, lengths, max_iterations=0)
    with pytest.raises(ValueError, match="one length per wire"):
        forward_kinematics(RIG, np.ones(7))


def test_null_space_basis_is_orthonormal_and_annihilated_by_J():
    for p, rpy in random_poses(seed=11):
        J = wire_geometry(RIG, p, rpy).J
        N = null_space_basis(J)
        assert N.shape == (8, 2)
        np.testing.assert_allclose(N.T @ N, np.eye(2), atol=1e-14)
        np.testing.assert_allclose(J @ N, 0.0, atol=1e-14)
        # It spans the same space as scipy's null space.
        Z = scipy.linalg.null_space(J)
        np.testing.assert_allclose(N @ N.T, Z @ Z.T, atol=1e-13)
    with pytest.raises(ValueError, match="rank"):
        null_space_basis(np.hstack([J[:, :1]] * 8))
    with pytest.raises(ValueError, match="previous"):
        null_space_basis(J, previous=np.zeros((8, 3)))


def paper_pitch_trajectory(n=400):
    t = np.linspace(0.0, 4.0, n)
    return np.pi / 30 - (np.pi / 45) * t


def test_aligned_null_space_is_continuous_along_the_paper_trajectory():
    """p at home, beta(t) = pi/30 - (pi/45) t on 0..4 s, 400 samples.

    The constant: a basis that does not rotate within the null space moves at the
    rate ||dN/dbeta|| = ||J^+ (dJ/dbeta) N||_2 (first order), computed here by a
    finite difference of J. Each aligned step must stay within 1.05 x rate x step in
    beta; a bare SVD basis must be shown to jump while its subspace does not.
    """
    betas = paper_pitch_trajectory()
    d_beta = abs(betas[1] - betas[0])

    def J_at(b):
        return hand_geometry(RIG, RIG.home_position, eq1(0.0, b, 0.0))[2]

    aligned, bare, rates = [], [], []
    previous = None
    for b in betas:
        J = J_at(b)
        previous = null_space_basis(J, previous)
        aligned.append(previous)
        bare.append(null_space_basis(J))
        dJ = (J_at(b + 1e-6) - J_at(b - 1e-6)) / 2e-6
        rates.append(np.linalg.norm(np.linalg.pinv(J) @ dJ @ previous, 2))
    aligned, bare, rates = np.array(aligned), np.array(bare), np.array(rates)
    step = np.linalg.norm(np.diff(aligned, axis=0), ord=2, axis=(1, 2))
    assert np.all(step <= 1.05 * np.maximum(rates[1:], rates[:-1]) * d_beta + 1e-12)
    assert step.max() < 10 * d_beta * rates.max()
    # The bare SVD basis jumps (sign flip or rotation) somewhere although the subspace
    # (its projector) moves by O(step) only.
    bare_step = np.linalg.norm(np.diff(bare, axis=0), ord=2, axis=(1, 2))
    proj = np.einsum("kij,klj->kil", bare, bare)
    proj_step = np.linalg.norm(np.diff(proj, axis=0), ord=2, axis=(1, 2))
    assert bare_step.max() > 0.5
    assert proj_step.max() < 2.1 * d_beta * rates.max()
    for N in aligned:
        np.testing.assert_allclose(N.T @ N, np.eye(2), atol=1e-13)


def test_alignment_removes_an_injected_sign_flip_or_rotation():
    """Whatever orthonormal basis of null(J) one starts from (flipped, rotated), the
    aligned basis is the one closest to ``previous`` (orthogonal Procrustes, by scipy)."""
    betas = paper_pitch_trajectory()
    J_prev = wire_geometry(RIG, RIG.home_position, [0, betas[10], 0]).J
    J = wire_geometry(RIG, RIG.home_position, [0, betas[11], 0]).J
    previous = null_space_basis(J_prev)
    aligned = null_space_basis(J, previous)
    Z = scipy.linalg.null_space(J)
    c, s = np.cos(1.0), np.sin(1.0)
    for Q in (np.eye(2), np.diag([-1.0, 1.0]), np.diag([1.0, -1.0]), -np.eye(2),
              np.array([[c, -s], [s, c]]), np.array([[0.0, 1.0], [1.0, 0.0]])):
        raw = Z @ Q  # an injected flip / rotation of the raw basis
        W, _ = scipy.linalg.orthogonal_procrustes(raw, previous)
        np.testing.assert_allclose(raw @ W, aligned, atol=1e-12)
    assert np.linalg.norm(aligned - previous, 2) < 1e-2
    # Flipping the previous basis flips the aligned one with it: lambda keeps its meaning.
    D = np.diag([-1.0, 1.0])
    np.testing.assert_allclose(null_space_basis(J, previous @ D), aligned @ D, atol=1e-12)


def test_geometry_facts_of_the_seed_rig_at_home():
    J = hand_geometry(RIG, RIG.home_position, np.eye(3))[2]
    sv = np.linalg.svd(J, compute_uv=False)
    assert sv[-1] > 0.1 * sv[0] and np.linalg.matrix_rank(J) == 6
    N = scipy.linalg.null_space(J)
    assert N.shape == (8, 2)
    # Vertical family {1,2,5,6} and horizontal family {3,4,7,8}: each sub-matrix has
    # a 1-D null space, and the two (zero-padded) vectors span null(J).
    families = {"vertical": [0, 1, 4, 5], "horizontal": [2, 3, 6, 7]}
    vectors = []
    for name, cols in families.items():
        z = scipy.linalg.null_space(J[:, cols])
        assert z.shape == (4, 1), name
        z = z[:, 0] * np.sign(z[0, 0])
        assert np.all(z > 0.1), (name, z)  # strictly positive
        n = np.zeros(8)
        n[cols] = z
        np.testing.assert_allclose(J @ n, 0.0, atol=1e-14)
        vectors.append(n)
    F = np.array(vectors).T
    np.testing.assert_allclose(N @ N.T @ F, F, atol=1e-14)
    assert np.linalg.matrix_rank(F) == 2
    # Force closure: a strictly positive null vector.
    n = F.sum(axis=1)
    assert np.all(n > 0.1) and np.abs(J @ n).max() < 1e-14


@pytest.mark.parametrize("beta", [np.pi / 30, 0.0, -np.pi / 18])
def test_force_closure_along_the_pitch_trajectory(beta):
    """An LP (scipy, independent of the library) finds N lambda >= s > 0."""
    J = hand_geometry(RIG, RIG.home_position, eq1(0.0, beta, 0.0))[2]
    N = scipy.linalg.null_space(J)
    res = linprog(c=[0, 0, -1], A_ub=np.hstack([-N, np.ones((8, 1))]), b_ub=np.zeros(8),
                  bounds=[(-1, 1), (-1, 1), (None, 1)])
    assert res.status == 0 and res.x[2] > 0.1


def test_rotation_and_position_inputs_are_checked_and_quaternion_arrays_accepted():
    import pytest
    from pydrake.math import RollPitchYaw

    from cdpr_drake.model.kinematics import wire_geometry
    from cdpr_drake.model.rig import load_rig

    rig = load_rig()
    p = rig.home_position
    rpy = RollPitchYaw([0.1, -0.2, 0.3])
    wxyz = rpy.ToQuaternion().wxyz()
    a = wire_geometry(rig, p, rpy)
    b = wire_geometry(rig, p, 2.0 * wxyz)  # any scale: normalised
    np.testing.assert_allclose(b.J, a.J, atol=1e-14)
    with pytest.raises(ValueError, match="not a rotation matrix"):
        wire_geometry(rig, p, 2.0 * np.eye(3))
    with pytest.raises(ValueError, match="not a rotation matrix"):
        wire_geometry(rig, p, np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="not finite"):
        wire_geometry(rig, [0.0, np.nan, 0.4], np.eye(3))


def test_forward_kinematics_recovers_from_a_singular_or_poor_seed():
    # A seed at pitch -90 deg has rank J < 6 and undamped steps from near it diverge; the
    # formula is run again from the home pose, which is well conditioned. Halfway between
    # two poses with the same lengths (the rig is symmetric: pitch b and -pi - b fit alike)
    # either is an answer; from the singular seed itself it is the one nearer home.
    down = eq1(0.0, -np.pi / 2, 0.0)
    home = RIG.home_position
    for rpy in ([0.0, 0.0, 0.0], [0.0, -np.pi / 3, 0.0], [0.05, -0.4, 0.1]):
        R = eq1(*rpy)
        lengths = hand_geometry(RIG, home, R)[0]
        fk = forward_kinematics(RIG, lengths, p0=home, R0=down)
        assert np.abs(fk.position - home).max() < 5e-9
        assert rotation_angle(fk.rotation, R) < 5e-9
        near = forward_kinematics(RIG, lengths, p0=home, R0=eq1(0.0, -np.pi / 2 + 1e-4, 0.0))
        assert np.abs(hand_geometry(RIG, near.position, near.rotation)[0] - lengths).max() \
            <= 1e-10
    with pytest.raises(ForwardKinematicsError, match="residual") as info:
        forward_kinematics(RIG, np.full(8, 10.0), p0=home, R0=down)
    assert "again from the home pose" in str(info.value)
