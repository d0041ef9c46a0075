"""The compiled numerics of the tension distribution (cdpr_drake.model.numerics) against
independent routes: the pseudo-inverse, the SVD Procrustes basis, the numpy vertex enumeration
of the polygon, numpy written here."""

import numpy as np
import pytest

from cdpr_drake import load_rig
from cdpr_drake.model import numerics
from cdpr_drake.model.kinematics import null_space_basis, wire_geometry
from cdpr_drake.systems.aircraft import aircraft_state_vector, rotation_from_quaternion
from cdpr_drake.model.tension.polygon import polygon_vertices
from rotations import exp_so3 as _exp_so3

RIG = load_rig()
M = RIG.num_wires
RNG = np.random.default_rng(20261216)


def _random_state(rng, scale=1.0):
    return aircraft_state_vector(RIG.home_position + rng.normal(scale=0.02 * scale, size=3),
                                 rng.normal(scale=0.1 * scale, size=3),
                                 rng.normal(scale=0.3 * scale, size=3),
                                 rng.normal(scale=1.0 * scale, size=3))


def _random_J(rng):
    x = _random_state(rng, 2.0)
    return wire_geometry(RIG, x[:3], rotation_from_quaternion(x[3:7])).J


def _procrustes_by_svd(J, previous):
    # Any orthonormal basis of Null(J) from the SVD, rotated by the polar factor of N^T prev.
    N = np.linalg.svd(J)[2][6:].T
    u, _, vt = np.linalg.svd(N.T @ previous)
    return N @ (u @ vt)


def test_min_norm_tensions_is_the_pseudo_inverse_solution():
    for _ in range(50):
        J = _random_J(RNG)
        F = RNG.normal(scale=100.0, size=6)
        T = np.empty(M)
        assert numerics.min_norm_tensions(J, F, T)
        np.testing.assert_allclose(T, -np.linalg.pinv(J) @ F, rtol=1e-9, atol=1e-9)
    # Rank 5 (a zero row): refused, not garbage.
    J = np.zeros((6, M))
    J[:5, :5] = np.eye(5)
    assert not numerics.min_norm_tensions(J, np.ones(6), np.empty(M))


def test_tracked_null_space_is_the_procrustes_basis():
    for _ in range(100):
        x = _random_state(RNG)
        R = rotation_from_quaternion(x[3:7])
        J0 = wire_geometry(RIG, x[:3], R).J
        previous = _procrustes_by_svd(J0, RNG.normal(size=(M, 2)))
        # The next pose along a 10 ms step of the random twist.
        J1 = wire_geometry(RIG, x[:3] + 0.01 * x[7:10], _exp_so3(0.01 * x[10:13]) @ R).J
        N = np.empty((M, 2))
        assert numerics.tracked_null_space(J1, previous, N)
        np.testing.assert_allclose(N, _procrustes_by_svd(J1, previous), atol=1e-12)
        assert np.abs(J1 @ N).max() < 1e-13 and np.abs(N.T @ N - np.eye(2)).max() < 1e-14


def test_tracked_null_space_refuses_a_basis_from_far_away_and_the_public_function_falls_back():
    J = _random_J(RNG)
    # A "previous" basis nearly orthogonal to Null(J): its projection is almost rank 0.
    previous = np.linalg.qr(J.T)[0][:, :2]
    assert not numerics.tracked_null_space(J, previous, np.empty((M, 2)))
    np.testing.assert_allclose(null_space_basis(J, previous), _procrustes_by_svd(J, previous),
                               atol=1e-12)


def test_tracked_null_space_refuses_what_newton_schulz_cannot_do_and_falls_back():
    """A non-orthonormal previous with three columns (a singular value above sqrt 3 would
    flip) and a nearly singular J (the projector loses accuracy) must both fall back, and the
    public function must still give the Procrustes basis."""
    J9 = RNG.normal(size=(6, 9))
    N0 = np.linalg.svd(J9)[2][6:].T                      # (9, 3) orthonormal, in Null(J)
    gram_root = np.linalg.cholesky(np.eye(3) + 0.9 * np.ones((3, 3)))
    previous = N0 @ gram_root.T                          # Gram I + 0.9 ones: sigma_max 1.92
    assert not numerics.tracked_null_space(J9, previous, np.empty((9, 3)))
    np.testing.assert_allclose(null_space_basis(J9, previous),
                               _procrustes_by_svd(J9, previous), atol=1e-10)
    u, _, vt = np.linalg.svd(_random_J(RNG))
    J = (u * np.array([1.0, 0.8, 0.5, 0.3, 0.1, 1e-9])) @ vt[:6]
    previous = _procrustes_by_svd(J, RNG.normal(size=(M, 2))) + 1e-3
    assert not numerics.tracked_null_space(J, previous, np.empty((M, 2)))
    # sigma_min / sigma_max = 1e-9 is a singular pose for the library (kinematics.SINGULAR_RATIO):
    # refused, like the batch functions and minimum_norm_tensions refuse it.
    with pytest.raises(ValueError, match="J has rank < 6"):
        null_space_basis(J, previous)


@pytest.mark.parametrize("m", [7, 8, 12])
def test_the_rank_test_brackets_the_svd_condition_number(m):
    """structure_is_singular refuses every J with sigma_min / sigma_max < SINGULAR_RATIO (by
    the SVD) and none above 6 SINGULAR_RATIO, whatever the singular vectors; the batch test
    gives the same verdicts."""
    rng = np.random.default_rng(m)
    ratios = np.geomspace(1e-12, 1e-3, 37)
    Js, expected = [], []
    for ratio in ratios:
        for _ in range(20):
            u, _, vt = np.linalg.svd(rng.normal(size=(6, m)))
            sigma = np.sort(rng.uniform(ratio, 1.0, size=6))[::-1] * 3.0
            sigma[-1] = ratio * sigma[0]
            J = (u * sigma) @ vt[:6]
            s = np.linalg.svd(J, compute_uv=False)
            Js.append(J)
            expected.append(s[-1] / s[0])
    Js, expected = np.array(Js), np.array(expected)
    verdicts = np.array([numerics.structure_is_singular(J) for J in Js])
    assert verdicts[expected < 0.999 * numerics.SINGULAR_RATIO].all()
    assert not verdicts[expected > 6.001 * numerics.SINGULAR_RATIO].any()
    batch = np.empty(len(Js), dtype=bool)
    numerics.structures_are_singular(Js, batch)
    np.testing.assert_array_equal(batch, verdicts)
    J = Js[0].copy()
    J[0, 0] = np.nan
    assert numerics.structure_is_singular(J)


def test_null_space_residual_and_lambda_bounds():
    J = _random_J(RNG)
    N = np.linalg.svd(J)[2][6:].T
    worst, size = numerics.null_space_residual(J, N + 1e-3)
    assert worst == pytest.approx(np.abs(J @ (N + 1e-3)).max(), rel=1e-12)
    assert size == pytest.approx(np.abs(N + 1e-3).max(), rel=1e-15)
    bad = N.copy()
    bad[2, 1] = np.nan
    assert np.isnan(numerics.null_space_residual(J, bad)[0])
    eta, phi, T_bar = RNG.uniform(0, 50, M), RNG.uniform(500, 900, M), RNG.normal(0, 400, M)
    lo, hi = np.empty(M), np.empty(M)
    scale = numerics.lambda_bounds(eta, phi, T_bar, lo, hi)
    np.testing.assert_array_equal(lo, eta - T_bar)
    np.testing.assert_array_equal(hi, phi - T_bar)
    assert scale == max(1.0, np.abs(np.r_[eta, phi, T_bar]).max())
    assert numerics.lambda_bounds(np.zeros(M), np.full(M, 0.5), np.zeros(M), lo, hi) == 1.0


def test_assemble_tensions_and_active_codes():
    N = np.linalg.qr(RNG.normal(size=(M, 2)))[0]
    T_bar, lam = RNG.uniform(100, 200, M), np.array([3.0, -2.0])
    T_ref = T_bar + N @ lam
    eta, phi = T_ref - 10.0, T_ref + 10.0
    eta[1], phi[3] = T_ref[1], T_ref[3] + 1e-12       # lower bound active on 1, upper on 3
    eta[5] = phi[5] = T_ref[5]                          # both on 5
    T, codes = np.empty(M), np.empty(M, dtype=np.int64)
    numerics.assemble_tensions(T_bar, N, lam, eta, phi, 1e-9, T, codes)
    np.testing.assert_allclose(T, T_ref, rtol=1e-15)
    assert codes.tolist() == [0, -1, 0, 1, 0, 2, 0, 0]


def test_all_finite():
    assert numerics.all_finite(np.arange(5.0))
    for bad in (np.nan, np.inf, -np.inf):
        a = np.arange(5.0)
        a[3] = bad
        assert not numerics.all_finite(a)


def test_best_polygon_vertex_is_the_best_of_the_numpy_enumeration():
    found_any = empty_seen = unique_seen = 0
    for k in range(300):
        N = np.linalg.qr(RNG.normal(size=(M, 2)))[0]
        centre = N @ RNG.normal(scale=30.0, size=2) + RNG.normal(scale=5.0, size=M)
        half = RNG.uniform(-20.0 if k % 7 == 0 else 5.0, 100.0, size=M)
        lo, hi = centre - half, centre + half
        c = RNG.normal(size=2)
        tol = 1e-11 * max(1.0, np.abs(lo).max(), np.abs(hi).max())
        lam = np.full(2, np.nan)
        found = numerics.best_polygon_vertex(N, lo, hi, c, tol, lam)
        vertices = polygon_vertices(N, lo, hi, tol)
        assert found == (len(vertices) > 0)
        if not found:
            empty_seen += 1
            continue
        found_any += 1
        values = vertices @ c
        best = values.max()
        assert c @ lam == pytest.approx(best, rel=1e-12, abs=1e-9)
        second = np.sort(values)[-2] if len(values) > 1 else -np.inf
        if best - second > 1e-6 * max(1.0, abs(best)):   # a unique optimum: the same vertex
            np.testing.assert_allclose(lam, vertices[values.argmax()], rtol=1e-12, atol=1e-9)
            unique_seen += 1
        assert np.all(N @ lam >= lo - 1e-9) and np.all(N @ lam <= hi + 1e-9)
    assert found_any > 100 and empty_seen > 5 and unique_seen > 100
