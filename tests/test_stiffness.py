"""Tests of cdpr_drake.model.stiffness: K = K_e + K_g (docs/model.md §7.2) against a central finite
difference of the elastic wires' wrench with the reels locked, written here from B, P, R."""

import numpy as np
import pytest
import scipy.linalg
from scipy.spatial.transform import Rotation

from cdpr_drake.model.kinematics import wire_geometry
from cdpr_drake.model.rig import load_rig
from cdpr_drake.model.stiffness import (
    AXIS_INDEX,
    diagonal_stiffness_model,
    geometric_stiffness,
    stiffness_matrix,
    taut_wire_stiffness_matrix,
)

RIG = load_rig()
N_POSES = 20
H = 1e-6  # finite-difference step [m] and [rad]


def rpy_matrix(phi, beta, psi):
    """Eq. 1, R = Rz(psi) Ry(beta) Rx(phi), by scipy (extrinsic x, y, z)."""
    return Rotation.from_euler("xyz", [phi, beta, psi]).as_matrix()


def wires(rig, p, R):
    """Attachment vectors r_i = R P_i, lengths l_i and unit vectors u_i, by hand."""
    r = np.array([R @ P for P in rig.attachments])
    L = rig.pulleys - p - r
    l = np.linalg.norm(L, axis=1)
    return r, l, L / l[:, None]


def wrench_elastic(rig, p, R, l0):
    """Wrench about O' (world) of wires with t_i = EA/l0_i (l_i - l0_i), l0 fixed."""
    r, l, u = wires(rig, p, R)
    t = rig.ea / l0 * (l - l0)
    return np.concatenate([(t[:, None] * u).sum(0), np.cross(r, t[:, None] * u).sum(0)])


def wrench_fixed_tension(rig, p, R, t):
    r, _, u = wires(rig, p, R)
    return np.concatenate([(t[:, None] * u).sum(0), np.cross(r, t[:, None] * u).sum(0)])


def minus_jacobian(wrench, p, R):
    """-dW/dX by central differences; X = [dp; small rotation dtheta], R <- exp([dtheta]x) R."""
    K = np.empty((6, 6))
    for j in range(6):
        e = np.zeros(3)
        e[j % 3] = H
        if j < 3:
            plus, minus = wrench(p + e, R), wrench(p - e, R)
        else:
            plus = wrench(p, Rotation.from_rotvec(e).as_matrix() @ R)
            minus = wrench(p, Rotation.from_rotvec(-e).as_matrix() @ R)
        K[:, j] = -(plus - minus) / (2 * H)
    return K


def random_cases(n=N_POSES, seed=0, t_range=(10.0, 500.0)):
    """Workspace poses (a few cm, ~10 deg) and random tensions."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        p = RIG.home_position + rng.uniform(-0.03, 0.03, 3)
        R = rpy_matrix(*rng.uniform(-np.radians(10), np.radians(10), 3))
        t = rng.uniform(*t_range, RIG.num_wires)
        yield p, R, t


def unstretched(rig, p, R, t):
    """l0 such that EA/l0 (l - l0) = t at this pose."""
    _, l, _ = wires(rig, p, R)
    return rig.ea * l / (rig.ea + t)


def finite_difference_K(rig, p, R, t):
    l0 = unstretched(rig, p, R, t)
    np.testing.assert_allclose(wrench_elastic(rig, p, R, l0), wrench_fixed_tension(rig, p, R, t),
                               rtol=1e-12, atol=1e-9)
    return minus_jacobian(lambda p_, R_: wrench_elastic(rig, p_, R_, l0), p, R)


@pytest.mark.parametrize("ea", [None, 800.0], ids=["seed_EA", "soft_EA_800N"])
def test_K_is_minus_the_derivative_of_the_locked_reel_wrench(ea):
    """With EA = 800 N the tension (geometric) part is as large as the elastic one, so a
    wrong K_g cannot hide below the 1e-6 tolerance."""
    rig = RIG if ea is None else RIG.replace(ea=np.full(RIG.num_wires, ea))
    for p, R, t in random_cases():
        K = stiffness_matrix(rig, p, R, t)
        K_fd = finite_difference_K(rig, p, R, t)
        assert np.abs(K - K_fd).max() <= 1e-6 * np.abs(K_fd).max()


def test_geometric_part_is_minus_the_derivative_at_fixed_tension():
    for p, R, t in random_cases(seed=1):
        K_g = geometric_stiffness(wire_geometry(RIG, p, R), t)
        K_g_fd = minus_jacobian(lambda p_, R_: wrench_fixed_tension(RIG, p_, R_, t), p, R)
        assert np.abs(K_g - K_g_fd).max() <= 1e-6 * np.abs(K_g_fd).max()


def test_tension_adds_translational_stiffness():
    """Translational block of K = sum EA/l_i u u^T + (sum t_i / l_i) I, so
    K(t2) - K(t1) has translational block (sum (t2 - t1)_i / l_i) I, PSD for t2 >= t1."""
    rng = np.random.default_rng(2)
    for p, R, t1 in random_cases(seed=2):
        t2 = t1 + rng.uniform(0.0, 500.0, RIG.num_wires)
        dK = stiffness_matrix(RIG, p, R, t2) - stiffness_matrix(RIG, p, R, t1)
        block = dK[:3, :3]
        assert np.linalg.eigvalsh(0.5 * (block + block.T)).min() >= -1e-9 * np.abs(block).max()
        _, l, _ = wires(RIG, p, R)
        np.testing.assert_allclose(block, np.sum((t2 - t1) / l) * np.eye(3),
                                   atol=1e-9 * np.abs(block).max())


def test_elastic_part_is_the_papers_eq7():
    """t = 0: K = k' J diag(1/l) J^T exactly. t > 0: K - K_g (K_g from the fixed-tension
    finite difference) = k' J diag((1 + t/k')/l) J^T (Eq. 7), i.e. the paper's
    k' J diag(1/l) J^T to first order in t/k'."""
    for p, R, t in random_cases(seed=3):
        r, l, u = wires(RIG, p, R)
        J = np.vstack([u.T, np.cross(r, u).T])
        K_paper = RIG.ea[0] * J @ np.diag(1.0 / l) @ J.T
        np.testing.assert_allclose(stiffness_matrix(RIG, p, R, np.zeros(8)), K_paper,
                                   rtol=0, atol=1e-12 * np.abs(K_paper).max())
        K_g_fd = minus_jacobian(lambda p_, R_: wrench_fixed_tension(RIG, p_, R_, t), p, R)
        K_e = stiffness_matrix(RIG, p, R, t) - K_g_fd
        K_eq7 = RIG.ea[0] * J @ np.diag((1.0 + t / RIG.ea) / l) @ J.T
        assert np.abs(K_e - K_eq7).max() <= 1e-6 * np.abs(K_eq7).max()
        gap = np.abs(K_e - K_paper).max() / np.abs(K_paper).max()
        assert 0 < gap <= 1.01 * t.max() / RIG.ea[0]


def test_diagonal_model_equals_diag_K_and_its_lambda_gradient():
    rng = np.random.default_rng(4)
    for p, R, t in random_cases(seed=4):
        geo = wire_geometry(RIG, p, R)
        model = diagonal_stiffness_model(RIG, geo)
        K = stiffness_matrix(RIG, p, R, t)
        np.testing.assert_allclose(model.values(t), np.diag(K), rtol=1e-12)
        np.testing.assert_allclose(model.values(t), np.diag(finite_difference_K(RIG, p, R, t)),
                                   rtol=1e-6)
        N = scipy.linalg.null_space(geo.J)
        lam = rng.uniform(-50, 50, 2)
        grad = model.gradient_lambda(N)
        assert grad.shape == (6, 2)
        d = 1.0
        for k in range(2):
            e = np.zeros(2)
            e[k] = d
            fd = (np.diag(stiffness_matrix(RIG, p, R, t + N @ (lam + e)))
                  - np.diag(stiffness_matrix(RIG, p, R, t + N @ (lam - e)))) / (2 * d)
            np.testing.assert_allclose(grad[:, k], fd, atol=1e-8 * np.abs(fd).max())


def test_pitch_stiffness_at_beta_pi_over_30_is_23_6_kNm_per_rad():
    """docs/model.md §12 (measured): elastic K_beta_beta ~ 23.6 kN m/rad, 1 % tolerance."""
    R = rpy_matrix(0.0, np.pi / 30, 0.0)
    K = stiffness_matrix(RIG, RIG.home_position, R, np.zeros(8))
    assert AXIS_INDEX["beta_beta"] == 4 and AXIS_INDEX["xx"] == 0 and AXIS_INDEX["zz"] == 2
    assert K[4, 4] == pytest.approx(23.6e3, rel=0.01)
    K_fd = finite_difference_K(RIG, RIG.home_position, R, np.zeros(8))
    assert K_fd[4, 4] == pytest.approx(23.6e3, rel=0.01)
    # Paper's own formula for the elastic term: k sum (r_i x u_i)_y^2 / l_i.
    r, l, u = wires(RIG, RIG.home_position, R)
    assert np.sum(RIG.ea * np.cross(r, u)[:, 1] ** 2 / l) == pytest.approx(K[4, 4], rel=1e-12)


def test_skew_part_is_half_the_wires_moment_about_O():
    """docs/model.md §7.2: (K - K^T)/2 = [M]x / 2 with M = sum t_i r_i x u_i, the wires'
    moment about O' (K_e is symmetric, so this is K_g's skew part). Checked on the
    independent finite-difference K, away from equilibrium."""
    for p, R, t in random_cases(seed=5):
        r, _, u = wires(RIG, p, R)
        M = np.cross(r, t[:, None] * u).sum(0)
        Mx = np.array([[0, -M[2], M[1]], [M[2], 0, -M[0]], [-M[1], M[0], 0]])
        expected = np.zeros((6, 6))
        expected[3:, 3:] = 0.5 * Mx
        for K in (finite_difference_K(RIG, p, R, t), stiffness_matrix(RIG, p, R, t),
                  geometric_stiffness(wire_geometry(RIG, p, R), t)):
            skew_part = 0.5 * (K - K.T)
            assert np.abs(skew_part - expected).max() <= 1e-6 * np.abs(K).max()
        assert np.abs(M).max() > 1.0  # the check is not vacuous


def test_tension_can_lower_rotational_stiffness():
    """docs/model.md §7.2: tension always adds translational stiffness but can lower the
    rotational one. (a) The geometric part alone: at home a unit tension in wire 1
    gives K_g[4, 4] < 0 (fixed-tension finite difference). (b) With reels locked
    (t raised by shortening l0, which also stiffens the wire) some poses still lose
    rotational stiffness: found by search, confirmed on the finite-difference K."""
    p, R = RIG.home_position, np.eye(3)
    e1 = np.eye(8)[0]
    K_g1 = minus_jacobian(lambda p_, R_: wrench_fixed_tension(RIG, p_, R_, e1), p, R)
    assert K_g1[4, 4] < -0.1  # N m/rad per N of tension
    np.testing.assert_allclose(geometric_stiffness(wire_geometry(RIG, p, R), e1), K_g1,
                               atol=1e-6 * np.abs(K_g1).max())
    for p, R, t in random_cases(n=200, seed=6):
        slope = diagonal_stiffness_model(RIG, wire_geometry(RIG, p, R)).slope
        j, i = np.unravel_index(np.argmin(slope[3:]), slope[3:].shape)
        if slope[3 + j, i] < -0.02:
            break
    else:
        pytest.fail("no pose lost rotational stiffness with tension")
    dt = 200.0 * np.eye(8)[i]
    dK = finite_difference_K(RIG, p, R, t + dt) - finite_difference_K(RIG, p, R, t)
    assert dK[3 + j, 3 + j] < 0
    assert dK[3 + j, 3 + j] == pytest.approx(200.0 * slope[3 + j, i], rel=1e-4)
    assert np.linalg.eigvalsh(0.5 * (dK[:3, :3] + dK[:3, :3].T)).min() > 0


@pytest.mark.parametrize("beta", [np.pi / 30, 0.0, -np.pi / 18])
def test_null_space_pretension_leaves_pitch_stiffness_unchanged_on_paper_trajectory(beta):
    """A finding with the corrected K (finite-difference route): on the paper's pitch
    trajectory (p at home) adding a null-space tension N lambda changes K_XX, K_YY and
    K_ZZ all by the same sum_i (N lambda)_i / l_i and leaves K_beta_beta unchanged, so
    the stiffness criterion can raise translational, not pitch, stiffness here."""
    p, R = RIG.home_position, rpy_matrix(0.0, beta, 0.0)
    r, l, u = wires(RIG, p, R)
    N = scipy.linalg.null_space(np.vstack([u.T, np.cross(r, u).T]))
    t1 = np.full(8, 70.0)
    extra = N @ np.array([150.0, -90.0])  # a null-space tension change, J extra = 0
    assert np.abs(extra).max() > 10.0
    dK = finite_difference_K(RIG, p, R, t1 + extra) - finite_difference_K(RIG, p, R, t1)
    np.testing.assert_allclose(np.diag(dK)[:3], np.sum(extra / l), rtol=1e-6)
    assert abs(dK[4, 4]) <= 1e-6 * abs(finite_difference_K(RIG, p, R, t1)[4, 4])


def test_bad_tension_shape_is_rejected():
    with pytest.raises(ValueError, match="one tension per wire"):
        stiffness_matrix(RIG, RIG.home_position, np.eye(3), np.ones(7))


def rig_without(rig, wire):
    """The rig with wire ``wire`` (0-based) removed: 7 wires for the seed rig."""
    keep = [i for i in range(rig.num_wires) if i != wire]
    per_wire = ("pulleys", "attachments", "ea", "t_min", "t_max", "damping", "a", "c", "r",
                "tau_min", "tau_max")
    return rig.replace(wire_names=[rig.wire_names[i] for i in keep],
                       **{k: getattr(rig, k)[keep] for k in per_wire})


@pytest.mark.parametrize("case", range(3))
def test_a_wire_without_tension_adds_no_stiffness(case):
    p, R, t = list(random_cases(n=3, seed=7))[case]
    t = t.copy()
    t[2] = 0.0  # w3 slack or broken
    keep = [i for i in range(RIG.num_wires) if i != 2]
    expected = stiffness_matrix(rig_without(RIG, 2), p, R, t[keep])
    np.testing.assert_allclose(taut_wire_stiffness_matrix(RIG, p, R, t), expected,
                               rtol=1e-12, atol=1e-9)
    # The slack wire's own elastic term EA/l J J^T is what the all-wire K wrongly keeps.
    r, l, u = wires(RIG, p, R)
    J3 = np.concatenate([u[2], np.cross(r[2], u[2])])
    np.testing.assert_allclose(stiffness_matrix(RIG, p, R, t) - expected,
                               RIG.ea[2] / l[2] * np.outer(J3, J3), rtol=1e-9, atol=1e-6)


def test_with_every_wire_taut_the_taut_wire_stiffness_is_the_full_one():
    p, R, t = next(random_cases(n=1, seed=3))
    np.testing.assert_allclose(taut_wire_stiffness_matrix(RIG, p, R, t),
                               stiffness_matrix(RIG, p, R, t), rtol=1e-14)
