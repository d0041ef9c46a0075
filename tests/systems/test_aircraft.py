"""AircraftPlant: ports, hand-computed derivatives, agreement with a Drake
MultibodyPlant free body, caching, and AutoDiff/symbolic scalar conversion."""

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.math import SpatialForce, SpatialVelocity
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.symbolic import Evaluate, Variable

from cdpr_drake import load_rig
from cdpr_drake.model.dynamics import gravity_wrench, inertial_wrench
from cdpr_drake.systems.aircraft import (
    AircraftPlant,
    aircraft_state_vector,
    unpack_aircraft_state,
)

RIG = load_rig()


def _context(plant, x, wire=np.zeros(6), aero=np.zeros(6)):
    ctx = plant.CreateDefaultContext()
    ctx.SetContinuousState(x)
    plant.GetInputPort("wire_wrench").FixValue(ctx, wire)
    plant.GetInputPort("aero_wrench").FixValue(ctx, aero)
    return ctx


def _random_state(rng):
    q = rng.normal(size=4)
    q *= np.sign(q[0]) / np.linalg.norm(q)   # w > 0, as MultibodyPlant stores it
    p = RIG.home_position + rng.normal(scale=0.05, size=3)
    return np.concatenate([p, q, rng.normal(scale=0.5, size=3), rng.normal(scale=2.0, size=3)])


def _central_inertia_by_hand():
    # Parallel-axis theorem done here, independently of rig.inertia_com.
    c = np.asarray(RIG.com)
    return RIG.inertia_origin - RIG.mass * (c @ c * np.eye(3) - np.outer(c, c))


def test_ports_sizes_and_no_feedthrough():
    plant = AircraftPlant(RIG)
    assert [plant.get_input_port(i).get_name() for i in range(plant.num_input_ports())] == [
        "wire_wrench", "aero_wrench"]
    assert [plant.get_output_port(i).get_name() for i in range(plant.num_output_ports())] == [
        "state", "rpy", "acceleration"]
    assert plant.GetInputPort("wire_wrench").size() == 6
    assert plant.GetInputPort("aero_wrench").size() == 6
    assert plant.GetOutputPort("state").size() == 13
    assert plant.GetOutputPort("rpy").size() == 3
    assert plant.GetOutputPort("acceleration").size() == 6
    assert plant.num_continuous_states() == 13
    for i in range(2):
        for o in range(2):
            assert not plant.HasDirectFeedthrough(i, o)
        assert plant.HasDirectFeedthrough(i, 2)
    # The default state is the home pose at rest with a unit quaternion.
    x = plant.CreateDefaultContext().get_continuous_state_vector().CopyToVector()
    np.testing.assert_allclose(x, np.r_[RIG.home_position, 1, 0, 0, 0, np.zeros(6)])


def test_gravity_only_free_fall():
    plant = AircraftPlant(RIG)
    x = aircraft_state_vector(RIG.home_position, np.eye(3))
    xdot = plant.EvalTimeDerivatives(_context(plant, x)).CopyToVector()
    np.testing.assert_allclose(xdot[:7], 0.0, atol=1e-15)
    np.testing.assert_allclose(xdot[7:10], RIG.gravity, rtol=1e-14)  # a_O = g
    np.testing.assert_allclose(xdot[10:], 0.0, atol=1e-14)           # no rotation


def test_weight_supported_at_origin_pitches_the_body():
    # A vertical force m|g| at O' holds the weight but not its moment: the
    # CoG is 25 mm behind O', so the body pitches nose-up about C.
    plant = AircraftPlant(RIG)
    m, g = RIG.mass, 9.81
    F = np.array([0.0, 0.0, m * g])
    x = aircraft_state_vector(RIG.home_position, np.eye(3))
    xdot = plant.EvalTimeDerivatives(_context(plant, x, wire=np.r_[F, 0, 0, 0])).CopyToVector()
    c = np.array([-0.025, 0.0, 0.0])
    # Moment about C of the force at O': (O' - C) x F = -c x F = (0, -0.025 m g, 0).
    M_c = np.array([0.0, -0.025 * m * g, 0.0])
    alpha = np.linalg.solve(_central_inertia_by_hand(), M_c)
    a_O = -np.cross(alpha, c)   # a_C = 0, w = 0
    np.testing.assert_allclose(xdot[10:], alpha, rtol=1e-12)
    np.testing.assert_allclose(xdot[7:10], a_O, rtol=1e-12, atol=1e-15)
    assert alpha[1] < 0 and abs(alpha[1]) > 100 * abs(alpha[0])  # pitch dominates


def test_quaternion_rate_and_stabilisation():
    lam = 10.0
    plant = AircraftPlant(RIG, quaternion_stabilization=lam)
    wz = 0.7
    x = aircraft_state_vector(RIG.home_position, np.eye(3), angular_velocity=[0, 0, wz])
    xdot = plant.EvalTimeDerivatives(_context(plant, x)).CopyToVector()
    np.testing.assert_allclose(xdot[3:7], [0, 0, 0, wz / 2], atol=1e-15)
    # A quaternion of norm 2 keeps the same rotation (same accelerations) and
    # gets the restoring term lambda (1 - |q|^2) q = -60 q_w.
    rng = np.random.default_rng(3)
    x = _random_state(rng)
    wrench = rng.normal(size=6)
    x2 = x.copy()
    x2[3:7] *= 2.0
    d1 = plant.EvalTimeDerivatives(_context(plant, x, wrench)).CopyToVector()
    d2 = plant.EvalTimeDerivatives(_context(plant, x2, wrench)).CopyToVector()
    np.testing.assert_allclose(d2[7:], d1[7:], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(d2[3:7], 2.0 * d1[3:7] + lam * (1 - 4) * x2[3:7], rtol=1e-12)
    # The kinematic part is orthogonal to q: |q| is preserved without the stabiliser.
    plant0 = AircraftPlant(RIG, quaternion_stabilization=0.0)
    d0 = plant0.EvalTimeDerivatives(_context(plant0, x2, wrench)).CopyToVector()
    assert abs(d0[3:7] @ x2[3:7]) < 1e-13


def _multibody_derivatives(x, wrench):
    """xdot from a MultibodyPlant free body with the same mass properties."""
    mbp = MultibodyPlant(0.0)
    I = RIG.inertia_origin / RIG.mass
    G = UnitInertia(I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2])
    body = mbp.AddRigidBody("aircraft", SpatialInertia(RIG.mass, RIG.com, G))
    mbp.mutable_gravity_field().set_gravity_vector(RIG.gravity)
    mbp.Finalize()
    # Check the tensor Drake holds is the rig's (guards the product-of-inertia sign).
    np.testing.assert_allclose(
        body.default_spatial_inertia().CalcRotationalInertia().CopyToFullMatrix3(),
        RIG.inertia_origin, rtol=1e-12, atol=1e-15)
    ctx = mbp.CreateDefaultContext()
    q = Quaternion(x[3:7] / np.linalg.norm(x[3:7]))
    mbp.SetFreeBodyPose(ctx, body, RigidTransform(q, x[0:3]))
    mbp.SetFreeBodySpatialVelocity(ctx, body, SpatialVelocity(w=x[10:13], v=x[7:10]))
    force = ExternallyAppliedSpatialForce()
    force.body_index = body.index()
    force.p_BoBq_B = np.zeros(3)   # applied at O'
    force.F_Bq_W = SpatialForce(tau=wrench[3:], f=wrench[:3])
    mbp.get_applied_spatial_force_input_port().FixValue(ctx, [force])
    deriv = mbp.EvalTimeDerivatives(ctx).CopyToVector()
    # MultibodyPlant free body: q = [quat (4), p (3)], v = [w_WB (3), v_WBo (3)].
    return dict(quat_dot=deriv[0:4], p_dot=deriv[4:7], alpha=deriv[7:10], a=deriv[10:13])


def test_matches_multibody_plant_free_body():
    plant = AircraftPlant(RIG)
    rng = np.random.default_rng(11)
    for _ in range(6):
        x = _random_state(rng)
        wire = rng.normal(scale=50.0, size=6)
        aero = rng.normal(scale=5.0, size=6)
        xdot = plant.EvalTimeDerivatives(_context(plant, x, wire, aero)).CopyToVector()
        ref = _multibody_derivatives(x, wire + aero)
        np.testing.assert_allclose(xdot[0:3], ref["p_dot"], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(xdot[3:7], ref["quat_dot"], rtol=1e-9, atol=1e-10)
        scale_a = np.abs(ref["a"]).max()
        scale_alpha = np.abs(ref["alpha"]).max()
        np.testing.assert_allclose(xdot[7:10], ref["a"], rtol=0, atol=1e-9 * scale_a)
        np.testing.assert_allclose(xdot[10:13], ref["alpha"], rtol=0, atol=1e-9 * scale_alpha)
        # Inverse dynamics returns the applied wrench for MultibodyPlant's accelerations.
        p, R, v, w = unpack_aircraft_state(x)
        V = np.concatenate([v, w])
        W = inertial_wrench(RIG, R, V, np.concatenate([ref["a"], ref["alpha"]])) - \
            gravity_wrench(RIG, R)
        np.testing.assert_allclose(W, wire + aero, rtol=0, atol=1e-9 * np.abs(wire).max())


def test_rpy_output_and_state_helper():
    plant = AircraftPlant(RIG)
    rpy = np.array([0.2, -0.35, 1.1])
    x = aircraft_state_vector([0.1, 0.2, 0.3], RollPitchYaw(rpy), [1, 2, 3], [4, 5, 6])
    np.testing.assert_allclose(x[[0, 1, 2, 7, 8, 9, 10, 11, 12]], [0.1, 0.2, 0.3, 1, 2, 3, 4, 5, 6])
    R_ref = RollPitchYaw(rpy).ToRotationMatrix().matrix()
    np.testing.assert_allclose(unpack_aircraft_state(x)[1], R_ref, atol=1e-14)
    x[3:7] *= 1.7   # a non-unit quaternion still gives the same angles
    ctx = _context(plant, x)
    np.testing.assert_allclose(plant.GetOutputPort("rpy").Eval(ctx), rpy, atol=1e-14)
    np.testing.assert_array_equal(plant.GetOutputPort("state").Eval(ctx), x)
    # Paper Eq. 1: R = Rz(psi) Ry(beta) Rx(phi), built here by hand.
    phi, beta, psi = rpy
    Rx = np.array([[1, 0, 0], [0, np.cos(phi), -np.sin(phi)], [0, np.sin(phi), np.cos(phi)]])
    Ry = np.array([[np.cos(beta), 0, np.sin(beta)], [0, 1, 0], [-np.sin(beta), 0, np.cos(beta)]])
    Rz = np.array([[np.cos(psi), -np.sin(psi), 0], [np.sin(psi), np.cos(psi), 0], [0, 0, 1]])
    np.testing.assert_allclose(unpack_aircraft_state(x)[1], Rz @ Ry @ Rx, atol=1e-14)
    # set_aircraft_state writes the same vector into a (root) context.
    ctx2 = plant.CreateDefaultContext()
    plant.set_aircraft_state(ctx2, [0.1, 0.2, 0.3], rpy, [1, 2, 3], [4, 5, 6])
    np.testing.assert_allclose(ctx2.get_continuous_state_vector().CopyToVector(),
                               x / np.r_[np.ones(3), 1.7 * np.ones(4), np.ones(6)], atol=1e-14)
    with pytest.raises(ValueError, match="rotation"):
        aircraft_state_vector([0, 0, 0], 2.0 * np.eye(3))
    with pytest.raises(ValueError, match="velocity"):
        aircraft_state_vector([0, 0, 0], np.eye(3), velocity=[1, 2])
    with pytest.raises(ValueError, match="quaternion_stabilization"):
        AircraftPlant(RIG, quaternion_stabilization=-1.0)


def test_caching_disabled_gives_identical_results():
    plant = AircraftPlant(RIG)
    rng = np.random.default_rng(5)
    x1, x2 = _random_state(rng), _random_state(rng)
    wrench = rng.normal(size=6)
    cached = _context(plant, x1, wrench)
    plant.EvalTimeDerivatives(cached)
    plant.GetOutputPort("rpy").Eval(cached)
    cached.SetContinuousState(x2)   # must invalidate what was computed for x1
    uncached = _context(plant, x2, wrench)
    uncached.DisableCaching()
    np.testing.assert_array_equal(plant.EvalTimeDerivatives(cached).CopyToVector(),
                                  plant.EvalTimeDerivatives(uncached).CopyToVector())
    np.testing.assert_array_equal(plant.GetOutputPort("rpy").Eval(cached),
                                  plant.GetOutputPort("rpy").Eval(uncached))


def test_autodiff_jacobian_matches_finite_differences():
    plant = AircraftPlant(RIG)
    ad = plant.ToAutoDiffXd()
    rng = np.random.default_rng(7)
    x = _random_state(rng)
    wrench = rng.normal(scale=20.0, size=6)
    z = np.concatenate([x, wrench])
    zad = InitializeAutoDiff(z).ravel()
    actx = ad.CreateDefaultContext()
    actx.SetContinuousState(zad[:13])
    ad.GetInputPort("wire_wrench").FixValue(actx, zad[13:])
    ad.GetInputPort("aero_wrench").FixValue(actx, np.zeros(6))
    d = ad.EvalTimeDerivatives(actx).CopyToVector()
    jac = ExtractGradient(d)

    def f(zz):
        return plant.EvalTimeDerivatives(_context(plant, zz[:13], zz[13:])).CopyToVector()

    np.testing.assert_allclose(ExtractValue(d).ravel(), f(z), rtol=1e-14, atol=1e-14)
    h = 1e-6
    fd = np.column_stack([(f(z + h * e) - f(z - h * e)) / (2 * h) for e in np.eye(z.size)])
    np.testing.assert_allclose(jac, fd, rtol=0, atol=1e-6 * np.abs(fd).max())


def test_symbolic_derivatives_evaluate_to_float_ones():
    plant = AircraftPlant(RIG)
    sym = plant.ToSymbolic()
    xs = [Variable(f"x{i}") for i in range(13)]
    ctx = sym.CreateDefaultContext()
    ctx.SetContinuousState(xs)
    fs = [Variable(f"f{i}") for i in range(6)]
    sym.GetInputPort("wire_wrench").FixValue(ctx, fs)
    sym.GetInputPort("aero_wrench").FixValue(ctx, np.zeros(6))
    expr = sym.EvalTimeDerivatives(ctx).CopyToVector()
    rng = np.random.default_rng(9)
    x, wrench = _random_state(rng), rng.normal(size=6)
    env = {**dict(zip(xs, x)), **dict(zip(fs, wrench))}
    value = Evaluate(expr, env).ravel()
    ref = plant.EvalTimeDerivatives(_context(plant, x, wrench)).CopyToVector()
    np.testing.assert_allclose(value, ref, rtol=1e-12, atol=1e-12)


def test_the_acceleration_output_is_the_finite_difference_of_the_simulated_velocity():
    """Under a wrench held fixed, the output at t is (v(t+h) - v(t-h)) / 2h of the body
    simulated from t - h (the velocity part of the state: v_WO and w_WB, world)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    wire = np.array([1.5, -2.0, 12.0, 0.3, -0.2, 0.1])
    aero = np.array([-3.0, 0.4, 6.0, 0.05, 0.4, -0.02])
    start = aircraft_state_vector([0.01, -0.02, 0.43], [0.1, -0.3, 0.2],
                                  velocity=[0.2, -0.1, 0.3], angular_velocity=[0.8, -1.1, 0.6])
    builder = DiagramBuilder()
    plant = builder.AddSystem(AircraftPlant(RIG))
    for port, value in (("wire_wrench", wire), ("aero_wrench", aero)):
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(0), plant.GetInputPort(port))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_target_accuracy(1e-13)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyContextFromRoot(context)
    context.SetContinuousState(start)
    h = 1e-4
    velocities, accelerations = [], []
    for t in (0.0, h, 2 * h):
        simulator.AdvanceTo(t)
        velocities.append(plant_context.get_continuous_state_vector().CopyToVector()[7:])
        accelerations.append(plant.GetOutputPort("acceleration").Eval(plant_context))
    central = (velocities[2] - velocities[0]) / (2 * h)
    np.testing.assert_allclose(accelerations[1], central, rtol=1e-6, atol=1e-7)
    # The body spins and is pushed: the check is not of a zero.
    assert np.linalg.norm(central[:3]) > 1.0 and np.linalg.norm(central[3:]) > 1.0
