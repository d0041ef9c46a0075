"""The package's one Cholesky (formulas.cholesky_factor / cholesky_solve), compiled for float and
as written for AutoDiffXd, against numpy; and the joint disk-cache stamp of the files that share it."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd

from cdpr_drake.model import formulas, numerics, scalars


def _spd(rng, n):
    A = rng.normal(size=(n, n))
    return A @ A.T + n * np.eye(n)


@pytest.mark.parametrize("n", [1, 3, 6])
def test_the_compiled_factor_is_numpys_and_the_solve_inverts(n):
    rng = np.random.default_rng(n)
    A, b = _spd(rng, n), rng.normal(size=n)
    work = A.copy()
    assert scalars.compiled(formulas.cholesky_factor)(work, n)
    L = np.tril(work)
    np.testing.assert_allclose(L, np.linalg.cholesky(A), rtol=1e-13, atol=1e-14)
    np.testing.assert_array_equal(np.triu(work, 1), np.triu(A, 1))  # upper triangle untouched
    x = np.empty(n)
    scalars.compiled(formulas.cholesky_solve)(work, b, n, x)
    np.testing.assert_allclose(A @ x, b, rtol=1e-12, atol=1e-12)
    scalars.compiled(formulas.cholesky_solve)(work, b, n, b)  # out may be b
    np.testing.assert_allclose(b, x, rtol=0, atol=0)


def test_autodiff_factor_has_numpys_values_and_the_derivative_of_the_solve():
    rng = np.random.default_rng(4)
    n = 4
    A, b = _spd(rng, n), rng.normal(size=n)
    # b carries d/db: the derivative of x = A^-1 b is A^-1.
    work = np.array([[AutoDiffXd(v) for v in row] for row in A], dtype=object)
    bad = np.array([AutoDiffXd(b[i], np.eye(n)[i]) for i in range(n)], dtype=object)
    assert formulas.cholesky_factor(work, n)
    L = np.array([[work[i, j].value() if j <= i else 0.0 for j in range(n)] for i in range(n)])
    np.testing.assert_allclose(L, np.linalg.cholesky(A), rtol=1e-13)
    x = np.empty(n, dtype=object)
    formulas.cholesky_solve(work, bad, n, x)
    np.testing.assert_allclose([v.value() for v in x], np.linalg.solve(A, b), rtol=1e-12)
    np.testing.assert_allclose(np.array([v.derivatives() for v in x]), np.linalg.inv(A),
                               rtol=1e-11, atol=1e-14)


@pytest.mark.parametrize("A", [np.diag([1.0, 0.0, 2.0]), np.diag([1.0, -1.0, 2.0]),
                               np.diag([1.0, np.nan, 2.0])])
def test_a_matrix_that_is_not_positive_definite_is_refused(A):
    assert not scalars.compiled(formulas.cholesky_factor)(A.copy(), 3)
    assert not formulas.cholesky_factor(A.copy(), 3)


def test_the_files_that_share_compiled_code_share_one_cache_stamp():
    # numerics.py calls formulas.py's Cholesky: an edit of formulas.py must invalidate
    # numerics' disk cache too, so both stamp with the hashes of both files.
    stamp = scalars.compiled_together_stamp()
    assert len(stamp) == len(scalars.COMPILED_TOGETHER) == 2
    locator = numerics.min_norm_tensions._cache._impl.locator
    assert locator.get_source_stamp() == stamp
    assert scalars.compiled(formulas.cholesky_factor)._cache._impl.locator.get_source_stamp() \
        == stamp
