"""The public API refuses what is not a pose, a rotation or a tension, scalar and batch alike."""

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix

from cdpr_drake.model import batch
from cdpr_drake.model.kinematics import null_space_basis, singular_structure, wire_geometry
from cdpr_drake.model.rig import load_rig
from cdpr_drake.model.stiffness import stiffness_matrix
from cdpr_drake.model.tension import (
    MinTensionCriterion, MinTensionQp, PolygonCriterion, StiffnessCriterion, distribute_tensions,
    make_tension_solver, minimum_norm_tensions)

RIG = load_rig()
HOME = RIG.home_position
WEIGHT = np.array([0, 0, -RIG.mass * 9.81, 0, 0, 0])
# O' where w5's attachment (0, -0.255, 0) in B meets its pulley (0, 0, 0.84): docs/model.md §2.
ON_W5 = np.array([0.0, 0.255, 0.84])


@pytest.mark.parametrize("rotation", [
    [np.nan, 0.0, 0.0], [0.0, np.inf, 0.0], RollPitchYaw(np.nan, 0, 0),
    RollPitchYaw(0, 0, -np.inf), np.full((3, 3), np.nan), [np.nan, 0, 0, 0]],
    ids=["rpy_nan", "rpy_inf", "RollPitchYaw_nan", "RollPitchYaw_inf", "matrix_nan", "quat_nan"])
def test_non_finite_rotations_are_refused(rotation):
    with pytest.raises(ValueError, match="finite|direction|rotation matrix"):
        wire_geometry(RIG, HOME, rotation)


def test_invalid_rotations_are_refused_scalar_and_batch():
    not_valid = RotationMatrix(2.0 * np.eye(3))
    assert not not_valid.IsValid()
    with pytest.raises(ValueError, match=r"IsValid\(\) False"):
        wire_geometry(RIG, HOME, not_valid)
    reflection = np.diag([1.0, 1.0, -1.0])
    sheared = np.eye(3) + [[0, 1e-3, 0], [0, 0, 0], [0, 0, 0]]
    for R in (reflection, sheared):
        with pytest.raises(ValueError, match="not a rotation matrix"):
            wire_geometry(RIG, HOME, R)
        with pytest.raises(ValueError, match=r"rotations\[1\] .* not a rotation matrix"):
            batch.wire_geometry_batch(RIG, np.stack([HOME, HOME]), np.stack([np.eye(3), R]))
    with pytest.raises(ValueError, match="rpy has non-finite"):
        batch.wire_geometry_batch(RIG, HOME[None], rpy=[[0, np.nan, 0]])
    # Valid forms still work, and agree.
    rpy = RollPitchYaw(0.1, -0.2, 0.3)
    J = wire_geometry(RIG, HOME, rpy).J
    for form in (rpy.ToRotationMatrix(), rpy.ToQuaternion(), rpy.vector(),
                 rpy.ToRotationMatrix().matrix()):
        np.testing.assert_allclose(wire_geometry(RIG, HOME, form).J, J, atol=1e-12)
    np.testing.assert_allclose(batch.wire_geometry_batch(RIG, HOME[None], rpy=[rpy.vector()]).J[0],
                               J, atol=1e-12)


def test_an_attachment_on_its_pulley_is_refused_the_same_way_scalar_and_batch():
    with pytest.raises(ValueError, match=r"wire w5 has no direction at the pose p = \[0\.0, "
                                         r"0\.255, 0\.84\]") as scalar:
        wire_geometry(RIG, ON_W5, np.eye(3))
    with pytest.raises(ValueError) as batched:
        batch.wire_geometry_batch(RIG, np.stack([HOME, ON_W5]), np.stack([np.eye(3)] * 2))
    assert str(batched.value) == f"pose 1: {scalar.value}"
    with pytest.raises(ValueError, match="wire w5 has no direction"):
        batch.analyze_poses(RIG, ON_W5[None], rpy=np.zeros((1, 3)))
    with pytest.raises(ValueError, match="wire w5 has no direction"):
        distribute_tensions(RIG, ON_W5, np.eye(3), WEIGHT)
    # A pose too far for its lengths to be represented: the same refusal in both.
    far = np.array([1e300, 0.0, 0.0])
    with pytest.raises(ValueError, match="length overflows"):
        wire_geometry(RIG, far, np.eye(3))
    with pytest.raises(ValueError, match="pose 0: .*length overflows"):
        batch.wire_geometry_batch(RIG, far[None], np.eye(3)[None])


def test_singular_structure_matrices_get_one_answer_everywhere():
    J = wire_geometry(RIG, HOME, np.eye(3)).J
    u, s, vt = np.linalg.svd(J)
    for ratio, singular in ((1e-8, True), (1e-5, False)):
        Js = (u * (s * [1, 1, 1, 1, 1, ratio / s[5] * s[0]])) @ vt[:6]
        assert singular_structure(Js) is singular
        assert singular_structure(Js[None]).tolist() == [singular]
        calls = (lambda: null_space_basis(Js), lambda: minimum_norm_tensions(Js, WEIGHT),
                 lambda: batch.null_space_batch(Js[None]),
                 lambda: batch.minimum_norm_tensions_batch(Js[None], WEIGHT),
                 lambda: make_tension_solver(RIG, MinTensionCriterion()).solve(Js, WEIGHT,
                                                                      np.full(8, 10.0),
                                                                      np.full(8, 1200.0)))
        for call in calls:
            if singular:
                with pytest.raises(ValueError, match="J has rank < 6"):
                    call()
            else:
                call()
    T_scalar = minimum_norm_tensions(Js, WEIGHT)
    T_batch = batch.minimum_norm_tensions_batch(Js[None], WEIGHT)[0]
    np.testing.assert_allclose(T_batch, T_scalar, rtol=1e-5)


def test_negative_tensions_are_refused_by_the_stiffness():
    t = np.full(8, 100.0)
    t[3] = -1.0
    with pytest.raises(ValueError, match="a wire only pulls"):
        stiffness_matrix(RIG, HOME, np.eye(3), t)
    geo = batch.wire_geometry_batch(RIG, HOME[None], np.eye(3)[None])
    for f in (batch.stiffness_diagonal_batch, batch.stiffness_matrices_batch):
        with pytest.raises(ValueError, match=r"tensions\[0, 3\] = -1\.0 N is negative"):
            f(RIG, geo, t)
    # Opted in, the formula is evaluated as given (analyze_poses' minimum-norm T_bar):
    # K is affine in t, so K(t) = K(t + e_3) - (K(e_3 + 0) - K(0)) with t_3 = -1.
    unit = np.eye(8)[3]
    up = batch.stiffness_matrices_batch(RIG, geo, t + unit)[0]
    slope = (batch.stiffness_matrices_batch(RIG, geo, unit)[0]
             - batch.stiffness_matrices_batch(RIG, geo, np.zeros(8))[0])
    np.testing.assert_allclose(batch.stiffness_matrices_batch(RIG, geo, t, allow_negative=True)[0],
                               up - slope, rtol=1e-9, atol=1e-6)
    with pytest.raises(ValueError, match="a wire only pulls"):
        batch.analyze_poses(RIG, HOME[None], rpy=np.zeros((1, 3)), stiffness_tensions=t)
    t[3] = 0.0  # zero is a slack wire: allowed, and K is the sum over the other wires
    K = stiffness_matrix(RIG, HOME, np.eye(3), t)
    np.testing.assert_allclose(batch.stiffness_matrices_batch(RIG, geo, t)[0], K, rtol=1e-12)


def test_empty_batches_give_empty_results():
    geo = batch.wire_geometry_batch(RIG, [], rpy=[])
    assert geo.J.shape == (0, 6, 8) and geo.lengths.shape == (0, 8) and len(geo) == 0
    no_poses = batch.wire_geometry_batch(RIG, np.empty((0, 3)), np.empty((0, 3, 3)))
    assert no_poses.J.shape == (0, 6, 8)
    assert batch.null_space_batch(geo).shape == (0, 8, 2)
    assert batch.null_space_projectors_batch(geo).shape == (0, 8, 8)
    assert batch.minimum_norm_tensions_batch(geo, WEIGHT).shape == (0, 8)
    assert batch.gravity_wrenches(RIG, np.empty((0, 3, 3))).shape == (0, 6)
    feas = batch.feasibility_batch(RIG, geo)
    assert feas.feasible.shape == (0,) and feas.tensions.shape == (0, 8)
    assert batch.stiffness_diagonal_batch(RIG, geo, np.ones(8)).shape == (0, 6)
    assert batch.stiffness_matrices_batch(RIG, geo, np.ones(8)).shape == (0, 6, 6)
    a = batch.analyze_poses(RIG, [], rpy=[])
    assert len(a) == 0 and a.J.shape == (0, 6, 8) and a.k_beta_beta.shape == (0,)
    assert a.feasible.dtype == bool


@pytest.mark.parametrize("weights", [(1e300, 0.3, 0.4), (0.3, 0.3, 1e300), (1e-12, 0.3, 0.4)])
def test_weights_the_lp_cannot_resolve_are_refused(weights):
    with pytest.raises(ValueError, match="comparable size"):
        distribute_tensions(RIG, HOME, np.eye(3), WEIGHT,
                            criterion=StiffnessCriterion(weights=list(weights)))
    with pytest.raises(ValueError, match="comparable size"):
        make_tension_solver(RIG, PolygonCriterion(weights=weights))


def test_min_tension_weights_the_qp_cannot_resolve_are_refused():
    with pytest.raises(ValueError, match="comparable size"):
        make_tension_solver(RIG, MinTensionCriterion(weights=[1e300] + [1.0] * 7))
    with pytest.raises(ValueError, match="comparable size"):
        MinTensionQp(RIG, weights=np.diag([1e12] + [1.0] * 7))
    # Weights of comparable size still work: the lighter wire takes more of the load.
    res = distribute_tensions(RIG, HOME, np.eye(3), WEIGHT,
                              criterion=MinTensionCriterion(weights=[1.0] * 7 + [100.0]))
    assert res.feasible
