"""The compiled loops behind cdpr_drake.model.batch that have no scalar twin, against numpy."""

import numpy as np

from cdpr_drake.model import formulas


def test_rotation_defects_are_numpys_orthogonality_error_and_determinant():
    rng = np.random.default_rng(0)
    Q = np.linalg.qr(rng.normal(size=(200, 3, 3)))[0]
    R = Q * np.sign(np.linalg.det(Q))[:, None, None]          # proper rotations ...
    R[50:100] += rng.normal(scale=1e-4, size=(50, 3, 3))      # ... sheared ones
    R[100:150] *= -1.0                                         # reflections (det -1)
    R[150:200] = rng.normal(size=(50, 3, 3))                   # anything
    R[199, 1, 2] = np.nan
    error, det = np.empty(200), np.empty(200)
    formulas.rotation_defects_of_poses(R, error, det)
    expected = np.abs(R @ np.swapaxes(R, 1, 2) - np.eye(3)).max(axis=(1, 2))
    np.testing.assert_allclose(error[:199], expected[:199], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(det[:199], np.linalg.det(R[:199]), rtol=1e-12, atol=1e-15)
    assert np.all(error[:50] < 1e-15) and np.all(error[50:100] > 1e-5)
    assert np.all(det[100:150] < 0)
    assert np.isnan(error[199]) and np.isnan(det[199])
