"""Rigid-body wrenches about O': against a Drake MultibodyPlant free body (inverse dynamics,
mass matrix, gravity generalized forces and forward dynamics), gravity by hand, the sign of
the feed-forward wrench of Eq. 19, and the aircraft module's dynamics."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    JacobianWrtVariable, MultibodyForces, RotationalInertia, SpatialInertia, UnitInertia)

from cdpr_drake import load_rig
from cdpr_drake.model.dynamics import (
    feedforward_external_wrench, gravity_wrench, inertial_wrench, mass_matrix)
from cdpr_drake.model.kinematics import wire_geometry
from cdpr_drake.systems import aircraft

SEED = load_rig()
# A body with a general CoM and a full inertia tensor about O' (all terms exercised).
GENERAL = SEED.replace(com=np.array([0.012, -0.021, 0.034]),
                       inertia_origin=np.array([[0.020, 0.002, -0.003],
                                                [0.002, 0.030, 0.004],
                                                [-0.003, 0.004, 0.040]]))
RIGS = {"seed": SEED, "general": GENERAL}


def _random_rotation(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _states(n=6, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (rng.normal(scale=0.1, size=3), _random_rotation(rng), rng.normal(size=6),
               rng.normal(size=6))


class _FreeBody:
    """A MultibodyPlant with one free body: body frame origin = O', the rig's mass, CoM and
    inertia about O' (Drake's RotationalInertia takes the matrix entries)."""

    def __init__(self, rig, gravity):
        plant = MultibodyPlant(0.0)
        I = rig.inertia_origin
        G = RotationalInertia(I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2])
        M = SpatialInertia(rig.mass, rig.com, UnitInertia(G * (1.0 / rig.mass)))
        self.body = plant.AddRigidBody("aircraft", M)
        plant.mutable_gravity_field().set_gravity_vector(gravity)
        plant.Finalize()
        self.plant = plant
        self.context = plant.CreateDefaultContext()

    def set_state(self, p, R, V):
        plant, ctx, body = self.plant, self.context, self.body
        plant.SetFreeBodyPose(ctx, body, RigidTransform(RotationMatrix(R), p))
        plant.SetFreeBodySpatialVelocity(ctx, body, SpatialVelocity(w=V[3:], v=V[:3]))

    def jacobian(self):
        """6 x nv, rows [angular; translational] of body origin O' in world."""
        plant = self.plant
        return plant.CalcJacobianSpatialVelocity(
            self.context, JacobianWrtVariable.kV, self.body.body_frame(), np.zeros(3),
            plant.world_frame(), plant.world_frame())

    def vdot_for(self, A):
        """Generalized accelerations giving the spatial acceleration A = [a; alpha] of O'."""
        # A_WB = J vdot + J_dot v; the J_dot v term (bias) from Drake:
        bias = self.plant.CalcBiasSpatialAcceleration(
            self.context, JacobianWrtVariable.kV, self.body.body_frame(), np.zeros(3),
            self.plant.world_frame(), self.plant.world_frame())
        target = np.concatenate([A[3:], A[:3]]) - bias.get_coeffs()
        return np.linalg.solve(self.jacobian(), target)

    def wrench_from_generalized(self, tau):
        """[force; moment about O'] in world from generalized forces tau = J^T [M; f]."""
        F = np.linalg.solve(self.jacobian().T, tau)
        return np.concatenate([F[3:], F[:3]])


@pytest.mark.parametrize("name", list(RIGS))
def test_inertial_wrench_equals_drake_inverse_dynamics(name):
    rig = RIGS[name]
    fb = _FreeBody(rig, np.zeros(3))
    for p, R, V, A in _states():
        fb.set_state(p, R, V)
        vdot = fb.vdot_for(A)
        tau = fb.plant.CalcInverseDynamics(fb.context, vdot, MultibodyForces(fb.plant))
        expected = fb.wrench_from_generalized(tau)
        np.testing.assert_allclose(inertial_wrench(rig, R, V, A), expected, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("name", list(RIGS))
def test_forward_dynamics_of_the_inertial_wrench_gives_back_A(name):
    """Apply inertial_wrench as the only force on the Drake body: its acceleration is A."""
    rig = RIGS[name]
    fb = _FreeBody(rig, np.zeros(3))
    for p, R, V, A in _states(seed=1):
        fb.set_state(p, R, V)
        W = inertial_wrench(rig, R, V, A)
        tau = fb.jacobian().T @ np.concatenate([W[3:], W[:3]])
        Mq = fb.plant.CalcMassMatrix(fb.context)
        Cv = fb.plant.CalcBiasTerm(fb.context)
        vdot = np.linalg.solve(Mq, tau - Cv)
        A_drake = fb.plant.CalcSpatialAccelerationsFromVdot(fb.context, vdot)[
            fb.body.index()]
        np.testing.assert_allclose(A_drake.translational(), A[:3], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(A_drake.rotational(), A[3:], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("name", list(RIGS))
def test_mass_matrix_equals_drake(name):
    rig = RIGS[name]
    fb = _FreeBody(rig, np.zeros(3))
    for p, R, V, _ in _states(n=3, seed=2):
        fb.set_state(p, R, V)
        J = fb.jacobian()
        # M_q = J^T M_spatial J with M_spatial in Drake's [angular; translational] order.
        P = np.block([[np.zeros((3, 3)), np.eye(3)], [np.eye(3), np.zeros((3, 3))]])
        Ms = P @ mass_matrix(rig, R) @ P
        np.testing.assert_allclose(J.T @ Ms @ J, fb.plant.CalcMassMatrix(fb.context),
                                   rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("name", list(RIGS))
def test_gravity_wrench_by_hand_and_against_drake(name):
    rig = RIGS[name]
    fb = _FreeBody(rig, rig.gravity)
    m, g = rig.mass, np.array([0.0, 0.0, -9.81])
    for p, R, V, _ in _states(n=4, seed=3):
        c = R @ rig.com
        hand = np.concatenate([m * g, np.cross(c, m * g)])
        np.testing.assert_allclose(gravity_wrench(rig, R), hand, rtol=1e-14, atol=1e-15)
        fb.set_state(p, R, V)
        tau_g = fb.plant.CalcGravityGeneralizedForces(fb.context)
        np.testing.assert_allclose(gravity_wrench(rig, R), fb.wrench_from_generalized(tau_g),
                                   rtol=1e-12, atol=1e-12)
    # The seed body at the home orientation: 10.5 N down, CoM 25 mm behind O' on x, so the
    # weight's moment about O' is (-0.025, 0, 0) x (0, 0, -10.5) = (0, -0.2625, 0) N m.
    if name == "seed":
        np.testing.assert_allclose(gravity_wrench(SEED, np.eye(3)),
                                   [0, 0, -10.5, 0, -0.025 * 10.5, 0], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", list(RIGS))
def test_feedforward_wrench_sign(name):
    """J t + F = 0 with F from feedforward_external_wrench: the wires supply
    J t = inertial - gravity (- wind), and applying J t (+ wind) to the body gives A."""
    rig = RIGS[name]
    rng = np.random.default_rng(4)
    for p, R, V, A in _states(n=4, seed=4):
        p = rig.home_position + p * 0.1
        J = wire_geometry(rig, p, R).J
        for wind in (None, rng.normal(size=6)):
            F = feedforward_external_wrench(rig, R, V, A, wind)
            t = -np.linalg.pinv(J) @ F
            np.testing.assert_allclose(J @ t + F, 0, atol=1e-10)
            expected = inertial_wrench(rig, R, V, A) - gravity_wrench(rig, R)
            if wind is not None:
                expected = expected - wind
            np.testing.assert_allclose(J @ t, expected, rtol=1e-9, atol=1e-10)
            # The aircraft plant's forward dynamics (gravity added inside) reproduce A.
            applied = J @ t + (0 if wind is None else wind)
            a_O, alpha = aircraft.aircraft_accelerations(rig, R, V[3:], applied)
            np.testing.assert_allclose(np.concatenate([a_O, alpha]), A, rtol=1e-9, atol=1e-9)


def test_at_rest_the_inertial_wrench_vanishes_and_is_linear_in_A():
    rng = np.random.default_rng(6)
    R = _random_rotation(rng)
    np.testing.assert_array_equal(inertial_wrench(GENERAL, R, np.zeros(6), np.zeros(6)),
                                  np.zeros(6))
    V, A1, A2 = rng.normal(size=(3, 6))
    lhs = inertial_wrench(GENERAL, R, V, A1 + A2) - inertial_wrench(GENERAL, R, V, A2)
    np.testing.assert_allclose(lhs, mass_matrix(GENERAL, R) @ A1, atol=1e-12)
