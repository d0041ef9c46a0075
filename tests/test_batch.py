"""cdpr_drake.model.batch against the scalar functions of the library, pose by pose, and against
independent routes (pydrake's RollPitchYaw, numpy's pinv/SVD, scipy's LP for the 2-D
feasibility problems)."""

import numpy as np
import pytest
from pydrake.math import RollPitchYaw
from scipy.optimize import linprog

from cdpr_drake.model import batch
from cdpr_drake.model.dynamics import gravity_wrench
from cdpr_drake.model.kinematics import null_space_basis, wire_geometry
from cdpr_drake.model.rig import load_rig
from cdpr_drake.model.stiffness import stiffness_from_geometry, stiffness_matrix
from cdpr_drake.model.tension import distribute_tensions, minimum_norm_tensions

RIG = load_rig()
PER_WIRE = ("pulleys", "attachments", "ea", "t_min", "t_max", "damping", "a", "c", "r",
            "tau_min", "tau_max")


def _poses(n, seed, spread=0.05, angles=0.25):
    rng = np.random.default_rng(seed)
    p = np.asarray(RIG.home_position) + rng.normal(scale=spread, size=(n, 3))
    rpy = rng.normal(scale=angles, size=(n, 3))
    return p, rpy


def _subrig(rig, keep):
    """The rig with only the wires ``keep`` (a k = m - 6 variant for the fallbacks)."""
    keep = list(keep)
    changes = {k: np.asarray(getattr(rig, k))[keep] for k in PER_WIRE}
    changes["wire_names"] = tuple(rig.wire_names[i] for i in keep)
    return rig.replace(**changes)


def _with_extra_wires(rig):
    """12 wires: the 8 of the seed rig plus four more (k = 6, the loop fallback)."""
    extra_pulleys = np.array([[0.3, -0.5, 0.1], [0.3, 0.5, 0.1], [-0.3, -0.5, 0.8],
                              [-0.3, 0.5, 0.8]])
    extra_att = np.array([[0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.2, -0.1, 0.0],
                          [-0.2, 0.1, 0.0]])
    changes = {}
    for k in PER_WIRE:
        v = np.asarray(getattr(rig, k))
        if k == "pulleys":
            changes[k] = np.vstack([v, extra_pulleys])
        elif k == "attachments":
            changes[k] = np.vstack([v, extra_att])
        else:
            changes[k] = np.concatenate([v, v[:4]])
    changes["wire_names"] = tuple(rig.wire_names) + ("e1", "e2", "e3", "e4")
    return rig.replace(**changes)


def test_rotations_from_rpy_match_drake():
    _, rpy = _poses(50, 1, angles=1.0)
    R = batch.rotations_from_rpy(rpy)
    for i in range(len(rpy)):
        np.testing.assert_allclose(R[i], RollPitchYaw(rpy[i]).ToRotationMatrix().matrix(),
                                   atol=1e-15)


def test_geometry_and_structure_matrix_match_wire_geometry():
    p, rpy = _poses(60, 2)
    geo = batch.wire_geometry_batch(RIG, p, rpy=rpy)
    geo2 = batch.wire_geometry_batch(RIG, p, batch.rotations_from_rpy(rpy))
    np.testing.assert_array_equal(geo.J, geo2.J)
    assert geo.J.shape == (60, 6, 8) and geo.lengths.shape == (60, 8) and len(geo) == 60
    for i in range(len(p)):
        g = wire_geometry(RIG, p[i], RollPitchYaw(rpy[i]))
        np.testing.assert_allclose(geo.J[i], g.J, atol=1e-14)
        np.testing.assert_allclose(geo.lengths[i], g.lengths, rtol=1e-14)
        np.testing.assert_allclose(geo.unit_vectors[i], g.unit_vectors, atol=1e-14)
        np.testing.assert_allclose(geo.attachment_vectors[i], g.attachment_vectors, atol=1e-15)
        np.testing.assert_allclose(geo.vectors[i], g.vectors, atol=1e-14)


def test_null_space_is_the_svd_null_space():
    p, rpy = _poses(80, 3, angles=0.4)
    geo = batch.wire_geometry_batch(RIG, p, rpy=rpy)
    N = batch.null_space_batch(geo)
    P = batch.null_space_projectors_batch(geo)
    assert N.shape == (80, 8, 2)
    for i in range(len(p)):
        np.testing.assert_allclose(geo.J[i] @ N[i], 0.0, atol=1e-12)
        np.testing.assert_allclose(N[i].T @ N[i], np.eye(2), atol=1e-12)
        # Independent route: the last right-singular vectors of J (numpy SVD) ...
        vt = np.linalg.svd(geo.J[i])[2]
        Q = vt[6:].T
        np.testing.assert_allclose(N[i] @ N[i].T, Q @ Q.T, atol=1e-12)
        # ... and the library's basis: the same subspace up to a rotation.
        N0 = null_space_basis(geo.J[i])
        np.testing.assert_allclose(N[i] @ N[i].T, N0 @ N0.T, atol=1e-12)
        np.testing.assert_allclose(P[i], N0 @ N0.T, atol=1e-12)


def test_home_pose_null_space_splits_into_the_two_families():
    # docs/model.md §2: at beta = 0 the null space is spanned by a vertical family {1,2,5,6}
    # and a horizontal family {3,4,7,8}. The batch basis spans the same plane.
    geo = batch.wire_geometry_batch(RIG, [RIG.home_position], rpy=[RIG.home_rpy])
    P = batch.null_space_projectors_batch(geo)[0]
    vertical, horizontal = [0, 1, 4, 5], [2, 3, 6, 7]
    np.testing.assert_allclose(P[np.ix_(vertical, horizontal)], 0.0, atol=1e-12)
    assert np.trace(P[np.ix_(vertical, vertical)]) == pytest.approx(1.0, abs=1e-12)


def test_minimum_norm_tensions_and_gravity_wrenches():
    p, rpy = _poses(40, 4)
    geo = batch.wire_geometry_batch(RIG, p, rpy=rpy)
    F = batch.gravity_wrenches(RIG, geo.rotations)
    T = batch.minimum_norm_tensions_batch(geo, F)
    for i in range(len(p)):
        np.testing.assert_allclose(F[i], gravity_wrench(RIG, geo.rotations[i]), atol=1e-14)
        np.testing.assert_allclose(T[i], -np.linalg.pinv(geo.J[i]) @ F[i], rtol=1e-10,
                                   atol=1e-9)
        np.testing.assert_allclose(T[i], minimum_norm_tensions(geo.J[i], F[i]), atol=1e-10)
    # One (6,) wrench is broadcast to every pose.
    np.testing.assert_allclose(batch.minimum_norm_tensions_batch(geo, F[0])[0], T[0])


def test_feasibility_agrees_with_distribute_tensions():
    # Poses near home under gravity (feasible) and under large random wrenches (many not).
    p, rpy = _poses(120, 5, spread=0.04, angles=0.2)
    rng = np.random.default_rng(6)
    geo = batch.wire_geometry_batch(RIG, p, rpy=rpy)
    F = batch.gravity_wrenches(RIG, geo.rotations)
    F[60:] += rng.normal(scale=[1000, 1000, 1000, 200, 200, 200], size=(60, 6))
    res = batch.feasibility_batch(RIG, geo, F)
    assert res.method == "fourier-motzkin"
    assert 10 < res.feasible.sum() < 115          # both outcomes are exercised
    for i in range(len(p)):
        scalar = distribute_tensions(RIG, p[i], geo.rotations[i], F[i])
        assert bool(res.feasible[i]) == scalar.feasible, i
        if res.feasible[i]:
            T = res.tensions[i]
            np.testing.assert_allclose(geo.J[i] @ T + F[i], 0.0, atol=1e-8)
            assert np.all(T >= RIG.t_min - 1e-6) and np.all(T <= RIG.t_max + 1e-6)
        else:
            assert np.all(np.isnan(res.tensions[i]))
            assert scalar.violation > 0.0


def test_default_wrench_is_gravity():
    p, rpy = _poses(20, 7)
    geo = batch.wire_geometry_batch(RIG, p, rpy=rpy)
    a = batch.feasibility_batch(RIG, geo)
    b = batch.feasibility_batch(RIG, geo, batch.gravity_wrenches(RIG, geo.rotations))
    np.testing.assert_array_equal(a.feasible, b.feasible)
    np.testing.assert_allclose(a.tensions, b.tensions)


def _lp_feasible(a, b, lo, hi):
    A = np.vstack([np.column_stack([a, b]), -np.column_stack([a, b])])
    res = linprog(np.zeros(2), A_ub=A, b_ub=np.concatenate([hi, -lo]),
                  bounds=[(None, None)] * 2, method="highs")
    return res.status == 0


def test_fourier_motzkin_on_random_slabs_matches_an_lp():
    rng = np.random.default_rng(8)
    n, m = 400, 8
    a, b = rng.normal(size=(n, m)), rng.normal(size=(n, m))
    centre = rng.normal(size=(n, 1, 2)) * 2.0
    mid = a * centre[:, :, 0] + b * centre[:, :, 1] + rng.normal(scale=0.5, size=(n, m))
    half = rng.uniform(0.05, 1.5, size=(n, m))
    lo, hi = mid - half, mid + half
    # Some exactly parallel slabs, and one wire whose row is zero (a constant tension).
    a[:50, 1], b[:50, 1] = 2 * a[:50, 0], 2 * b[:50, 0]
    a[50:80, 2] = b[50:80, 2] = 0.0
    lo[50:65, 2], hi[50:65, 2] = -1.0, 1.0      # 0 inside: no constraint
    lo[65:80, 2], hi[65:80, 2] = 0.5, 1.0       # 0 outside: infeasible
    feas, lam = batch._fourier_motzkin_2d(a, b, lo, hi)
    expected = np.array([_lp_feasible(a[i], b[i], lo[i], hi[i]) for i in range(n)])
    assert 40 < expected.sum() < n - 40
    np.testing.assert_array_equal(feas, expected)
    assert not feas[65:80].any()
    v = a[feas] * lam[feas, 0:1] + b[feas] * lam[feas, 1:2]
    assert np.all(v >= lo[feas] - 1e-9) and np.all(v <= hi[feas] + 1e-9)


def test_fallbacks_for_other_wire_counts():
    # m - 6 == 1: intervals; m - 6 == 6: the per-pose LP loop. Both against the scalar LP.
    for rig, method in ((_subrig(RIG, range(7)), "intervals"),
                        (_with_extra_wires(RIG), "loop-lp")):
        rng = np.random.default_rng(9)
        p = np.asarray(RIG.home_position) + rng.normal(scale=0.03, size=(25, 3))
        rpy = rng.normal(scale=0.15, size=(25, 3))
        geo = batch.wire_geometry_batch(rig, p, rpy=rpy)
        F = batch.gravity_wrenches(rig, geo.rotations) + rng.normal(scale=20, size=(25, 6))
        res = batch.feasibility_batch(rig, geo, F)
        assert res.method == method
        for i in range(len(p)):
            scalar = distribute_tensions(rig, p[i], geo.rotations[i], F[i])
            assert bool(res.feasible[i]) == scalar.feasible, (method, i)


def test_stiffness_matches_stiffness_matrix():
    p, rpy = _poses(40, 10, angles=0.3)
    rng = np.random.default_rng(11)
    t = rng.uniform(10, 800, size=(40, 8))
    geo = batch.wire_geometry_batch(RIG, p, rpy=rpy)
    Kd = batch.stiffness_diagonal_batch(RIG, geo, t)
    K = batch.stiffness_matrices_batch(RIG, geo, t)
    for i in range(len(p)):
        K0 = stiffness_matrix(RIG, p[i], geo.rotations[i], t[i])
        scale = np.abs(K0).max()
        np.testing.assert_allclose(K[i], K0, atol=1e-13 * scale)
        np.testing.assert_allclose(Kd[i], np.diag(K0), rtol=1e-12)


def test_analyze_poses_chunks_and_k_beta_beta():
    p, rpy = _poses(50, 12)
    a = batch.analyze_poses(RIG, p, rpy=rpy, chunk=7)
    b = batch.analyze_poses(RIG, p, rpy=rpy, chunk=1000)
    for name in ("lengths", "min_norm_tensions", "feasible", "stiffness_diagonal",
                 "k_beta_beta"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-12)
    np.testing.assert_allclose(a.J @ a.null_basis, 0.0, atol=1e-12)
    R = batch.rotations_from_rpy(rpy)
    for i in range(0, 50, 5):
        # T_bar has negative entries, which stiffness_matrix refuses (a wire only pulls): the
        # same K from the geometry, without that check.
        K = stiffness_from_geometry(RIG, wire_geometry(RIG, p[i], R[i]), a.min_norm_tensions[i])
        assert a.k_beta_beta[i] == pytest.approx(K[4, 4], rel=1e-12)
    c = batch.analyze_poses(RIG, p, rpy=rpy, stiffness_tensions="feasible",
                            keep_structure=False)
    assert c.J is None and c.null_basis is None
    for i in np.flatnonzero(c.feasible)[:5]:
        K = stiffness_matrix(RIG, p[i], R[i], c.feasible_tensions[i])
        assert c.k_beta_beta[i] == pytest.approx(K[4, 4], rel=1e-12)


def test_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="positions"):
        batch.wire_geometry_batch(RIG, np.zeros((4, 2)), rpy=np.zeros((4, 3)))
    with pytest.raises(ValueError, match="rotations"):
        batch.wire_geometry_batch(RIG, np.zeros((4, 3)), np.zeros((4, 2, 3)))
    with pytest.raises(ValueError, match="either rotations"):
        batch.as_rotations(np.zeros((1, 3, 3)), np.zeros((1, 3)))
    geo = batch.wire_geometry_batch(RIG, [RIG.home_position], rpy=[[0, 0, 0]])
    with pytest.raises(ValueError, match="F has shape"):
        batch.feasibility_batch(RIG, geo, np.zeros(5))
    with pytest.raises(ValueError, match="singular"):
        batch.null_space_batch(np.zeros((1, 6, 8)))


def test_analyze_poses_in_one_compiled_pass_matches_the_scalar_route():
    # Random poses, half under gravity and half under large random wrenches: every output of
    # the fused pass (geometry, T_bar, null space, feasibility, K) against the scalar functions.
    p, rpy = _poses(80, 13, spread=0.04, angles=0.2)
    rng = np.random.default_rng(14)
    R = batch.rotations_from_rpy(rpy)
    F = np.array([gravity_wrench(RIG, R[i]) for i in range(80)])
    F[40:] += rng.normal(scale=[800, 800, 800, 150, 150, 150], size=(40, 6))
    for keep in (True, False):
        a = batch.analyze_poses(RIG, p, R, wrench=F, chunk=33, keep_structure=keep)
        assert a.feasibility_method == "fourier-motzkin"
        assert 5 < a.feasible.sum() < 78
        for i in range(80):
            geo = wire_geometry(RIG, p[i], R[i])
            np.testing.assert_allclose(a.lengths[i], geo.lengths, rtol=1e-14)
            T0 = minimum_norm_tensions(geo.J, F[i])
            np.testing.assert_allclose(a.min_norm_tensions[i], T0, rtol=1e-10, atol=1e-9)
            if keep:
                N0 = null_space_basis(geo.J)
                np.testing.assert_allclose(a.null_basis[i] @ a.null_basis[i].T, N0 @ N0.T,
                                           atol=1e-12)
                np.testing.assert_allclose(a.J[i], geo.J, rtol=0, atol=0)
            scalar = distribute_tensions(RIG, p[i], R[i], F[i])
            assert bool(a.feasible[i]) == scalar.feasible, i
            if a.feasible[i]:
                T = a.feasible_tensions[i]
                np.testing.assert_allclose(geo.J @ T + F[i], 0.0, atol=1e-8)
                assert np.all(T >= RIG.t_min - 1e-6) and np.all(T <= RIG.t_max + 1e-6)
            # The minimum-norm T_bar has negative entries: the formula without the >= 0 check.
            K = stiffness_from_geometry(RIG, geo, a.min_norm_tensions[i])
            np.testing.assert_allclose(a.stiffness_diagonal[i], np.diag(K), rtol=1e-10)


def test_a_singular_pose_is_named_by_the_compiled_pass():
    geo = batch.wire_geometry_batch(RIG, np.tile(RIG.home_position, (3, 1)), rpy=np.zeros((3, 3)))
    J = geo.J.copy()
    J[1, 5] = 0.0                                   # rank 5 at pose 1 only
    with pytest.raises(ValueError, match=r"rank < 6 at pose\(s\) \[1\]"):
        batch.null_space_batch(J)
    with pytest.raises(ValueError, match=r"rank < 6 at pose\(s\) \[1\]"):
        batch.feasibility_batch(RIG, J, np.zeros(6))


def test_the_structure_matrices_are_formed_from_a_copy_of_the_poses():
    # J is formed when first read; changing the caller's arrays afterwards changes nothing.
    p, rpy = _poses(30, 21, spread=0.04, angles=0.2)
    R = batch.rotations_from_rpy(rpy)
    a = batch.analyze_poses(RIG, p, R)
    expected = np.array([wire_geometry(RIG, p[i], R[i]).J for i in range(30)])
    p += 0.1
    R[:] = np.eye(3)
    np.testing.assert_array_equal(a.J, expected)
    assert a.J is a.J                                  # formed once


def test_small_batches_run_their_parallel_loops_on_the_calling_thread():
    import numba

    from cdpr_drake.model.scalars import PARALLEL_MIN_ITEMS, threads_for

    before = numba.get_num_threads()
    with threads_for(PARALLEL_MIN_ITEMS - 1):
        assert numba.get_num_threads() == 1
    assert numba.get_num_threads() == before
    with threads_for(PARALLEL_MIN_ITEMS):
        assert numba.get_num_threads() == before
    try:
        with threads_for(1):
            raise KeyError("inside")
    except KeyError:
        pass
    assert numba.get_num_threads() == before
