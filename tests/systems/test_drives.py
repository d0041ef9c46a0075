"""DriveUnits: ports and feedthrough, Eq. 12 by hand, saturation, caching,
AutoDiff and symbolic conversion."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff
from pydrake.symbolic import Evaluate, Variable

from cdpr_drake import load_rig
from cdpr_drake.systems.drives import DriveUnits, drive_state_vector

RIG = load_rig()
M = RIG.num_wires
# Seed rig, Section 6: a = 7.52e-4 kg m^2, c = 1.88e-4 N m s, r = 0.04 / 4 m/rad, |tau| <= 15.8 N m.
A, C, R, TAU_MAX = 7.52e-4, 1.88e-4, 0.01, 15.8


def _context(drives, theta, theta_dot, torque, tension, saturated_time=None):
    ctx = drives.CreateDefaultContext()
    saturated_time = np.zeros(len(theta)) if saturated_time is None else saturated_time
    ctx.SetContinuousState(np.concatenate([theta, theta_dot, saturated_time]))
    drives.GetInputPort("torque").FixValue(ctx, torque)
    drives.GetInputPort("wire_tension").FixValue(ctx, tension)
    return ctx


def test_ports_and_feedthrough_per_port_pair():
    drives = DriveUnits(RIG)
    assert [drives.get_input_port(i).get_name() for i in range(2)] == ["torque", "wire_tension"]
    assert [drives.get_output_port(i).get_name() for i in range(6)] == [
        "state", "applied_torque", "torque_saturated", "saturated_time", "continuous_state",
        "applied_and_saturated"]
    assert drives.num_input_ports() == 2 and drives.num_output_ports() == 6
    assert [drives.get_input_port(i).size() for i in range(2)] == [M, M]
    assert [drives.get_output_port(i).size() for i in range(6)] == [2 * M, M, M, M, 3 * M, 2 * M]
    assert drives.num_continuous_states() == 3 * M
    state = drives.CreateDefaultContext().get_continuous_state()
    assert (state.num_q(), state.num_v(), state.num_z()) == (M, M, M)
    expected = {("torque", "state"): False, ("torque", "applied_torque"): True,
                ("torque", "torque_saturated"): True, ("torque", "saturated_time"): False,
                ("wire_tension", "state"): False, ("wire_tension", "applied_torque"): False,
                ("wire_tension", "torque_saturated"): False,
                ("wire_tension", "saturated_time"): False,
                ("torque", "continuous_state"): False, ("wire_tension", "continuous_state"): False,
                ("torque", "applied_and_saturated"): True,
                ("wire_tension", "applied_and_saturated"): False}
    for (i, o), value in expected.items():
        assert drives.HasDirectFeedthrough(drives.GetInputPort(i).get_index(),
                                           drives.GetOutputPort(o).get_index()) == value, (i, o)


def test_continuous_state_port_is_state_then_saturated_time():
    rng = np.random.default_rng(3)
    theta, theta_dot, sat = rng.normal(size=M), rng.normal(size=M), rng.uniform(size=M)
    drives = DriveUnits(RIG)
    ctx = _context(drives, theta, theta_dot, np.zeros(M), np.zeros(M), saturated_time=sat)
    full = drives.GetOutputPort("continuous_state").Eval(ctx)
    np.testing.assert_array_equal(full, np.concatenate([theta, theta_dot, sat]))
    np.testing.assert_array_equal(drives.GetOutputPort("state").Eval(ctx), full[:2 * M])
    np.testing.assert_array_equal(drives.GetOutputPort("saturated_time").Eval(ctx), full[2 * M:])


def test_equation_12_by_hand():
    np.testing.assert_allclose([RIG.a[0], RIG.c[0], RIG.r[0], RIG.tau_max[0]], [A, C, R, TAU_MAX])
    drives = DriveUnits(RIG)
    rng = np.random.default_rng(1)
    theta = rng.normal(size=M)
    theta_dot = rng.normal(scale=10.0, size=M)
    tension = rng.uniform(10.0, 1000.0, size=M)
    torque = rng.uniform(-10.0, 10.0, size=M)
    ctx = _context(drives, theta, theta_dot, torque, tension)
    xdot = drives.EvalTimeDerivatives(ctx).CopyToVector()
    np.testing.assert_allclose(xdot[:M], theta_dot, rtol=1e-15)
    np.testing.assert_allclose(xdot[M:2 * M], (torque - C * theta_dot - R * tension) / A,
                               rtol=1e-12)
    np.testing.assert_array_equal(xdot[2 * M:], 0.0)   # |torque| < 15.8: nothing saturated
    np.testing.assert_array_equal(drives.GetOutputPort("state").Eval(ctx),
                                  np.concatenate([theta, theta_dot]))
    # Holding torque r t with the reel at rest gives zero acceleration.
    ctx = _context(drives, theta, np.zeros(M), R * tension, tension)
    np.testing.assert_allclose(drives.EvalTimeDerivatives(ctx).CopyToVector(), 0.0, atol=1e-10)


def test_torque_saturation():
    drives = DriveUnits(RIG)
    torque = np.array([20.0, -30.0, 15.8, -15.8, 0.0, 15.81, -15.79, 100.0])
    tension = np.full(M, 200.0)
    theta_dot = np.linspace(-5, 5, M)
    ctx = _context(drives, np.zeros(M), theta_dot, torque, tension)
    applied = np.array([15.8, -15.8, 15.8, -15.8, 0.0, 15.8, -15.79, 15.8])
    np.testing.assert_allclose(drives.GetOutputPort("applied_torque").Eval(ctx), applied)
    np.testing.assert_array_equal(drives.GetOutputPort("torque_saturated").Eval(ctx),
                                  [1, 1, 0, 0, 0, 1, 0, 1])
    np.testing.assert_array_equal(drives.GetOutputPort("applied_and_saturated").Eval(ctx),
                                  np.concatenate([drives.GetOutputPort("applied_torque").Eval(ctx),
                                                  [1, 1, 0, 0, 0, 1, 0, 1]]))
    xdot = drives.EvalTimeDerivatives(ctx).CopyToVector()
    np.testing.assert_allclose(xdot[M:2 * M], (applied - C * theta_dot - R * tension) / A,
                               rtol=1e-12)
    # The saturated time grows at 1 s/s exactly where the command is clipped.
    np.testing.assert_array_equal(xdot[2 * M:], [1, 1, 0, 0, 0, 1, 0, 1])


def test_caching_disabled_gives_identical_results():
    drives = DriveUnits(RIG)
    rng = np.random.default_rng(2)
    args1 = [rng.normal(size=M), rng.normal(size=M), rng.uniform(-20, 20, M), rng.uniform(0, 500, M)]
    args2 = [rng.normal(size=M), rng.normal(size=M), rng.uniform(-20, 20, M), rng.uniform(0, 500, M)]
    cached = _context(drives, *args1)
    for port in ("applied_torque", "torque_saturated"):
        drives.GetOutputPort(port).Eval(cached)
    drives.EvalTimeDerivatives(cached)
    cached.SetContinuousState(np.concatenate(args2[:2] + [np.ones(M)]))   # must invalidate
    drives.GetInputPort("torque").FixValue(cached, args2[2])
    drives.GetInputPort("wire_tension").FixValue(cached, args2[3])
    uncached = _context(drives, *args2, saturated_time=np.ones(M))
    uncached.DisableCaching()
    for port in ("state", "applied_torque", "torque_saturated", "saturated_time",
                 "applied_and_saturated"):
        np.testing.assert_array_equal(drives.GetOutputPort(port).Eval(cached),
                                      drives.GetOutputPort(port).Eval(uncached))
    np.testing.assert_array_equal(drives.EvalTimeDerivatives(cached).CopyToVector(),
                                  drives.EvalTimeDerivatives(uncached).CopyToVector())


def test_autodiff_jacobian_matches_finite_differences():
    drives = DriveUnits(RIG)
    ad = drives.ToAutoDiffXd()
    rng = np.random.default_rng(4)
    theta, theta_dot = rng.normal(size=M), rng.normal(size=M)
    torque = np.array([5.0, -3.0, 20.0, -20.0, 1.0, 0.5, -16.0, 2.0])   # two saturated, one below
    tension = rng.uniform(10, 800, M)
    z = np.concatenate([theta, theta_dot, torque, tension])
    zad = InitializeAutoDiff(z).ravel()
    actx = ad.CreateDefaultContext()
    actx.SetContinuousState(np.concatenate([zad[:2 * M], [AutoDiffXd(0.0)] * M]))
    ad.GetInputPort("torque").FixValue(actx, zad[2 * M:3 * M])
    ad.GetInputPort("wire_tension").FixValue(actx, zad[3 * M:])
    jac = ExtractGradient(ad.EvalTimeDerivatives(actx).CopyToVector())

    def f(zz):
        ctx = _context(drives, zz[:M], zz[M:2 * M], zz[2 * M:3 * M], zz[3 * M:])
        return drives.EvalTimeDerivatives(ctx).CopyToVector()

    h = 1e-6
    fd = np.column_stack([(f(z + h * e) - f(z - h * e)) / (2 * h) for e in np.eye(z.size)])
    np.testing.assert_allclose(jac, fd, rtol=0, atol=1e-6 * np.abs(fd).max())
    # d theta_dd / d tau is 1/a inside the limits and 0 where saturated.
    dtheta_dd_dtau = np.diag(jac[M:2 * M, 2 * M:3 * M])
    np.testing.assert_array_equal(jac[2 * M:], 0.0)   # the saturation flags are piecewise constant
    np.testing.assert_allclose(dtheta_dd_dtau, [1 / A, 1 / A, 0, 0, 1 / A, 1 / A, 0, 1 / A],
                               rtol=1e-12)
    flags = ad.GetOutputPort("torque_saturated").Eval(actx)
    assert [float(v.value()) for v in flags] == [0, 0, 1, 1, 0, 0, 1, 0]
    assert isinstance(flags[0], AutoDiffXd)
    both = ad.GetOutputPort("applied_and_saturated").Eval(actx)
    applied = ad.GetOutputPort("applied_torque").Eval(actx)
    np.testing.assert_array_equal(ExtractGradient(both[:M]), ExtractGradient(applied))
    assert [float(v.value()) for v in both[M:]] == [0, 0, 1, 1, 0, 0, 1, 0]


def test_symbolic_saturation_and_derivatives():
    drives = DriveUnits(RIG)
    sym = drives.ToSymbolic()
    tau = [Variable(f"tau{i}") for i in range(M)]
    ctx = sym.CreateDefaultContext()
    ctx.SetContinuousState(np.zeros(3 * M))
    sym.GetInputPort("torque").FixValue(ctx, tau)
    sym.GetInputPort("wire_tension").FixValue(ctx, np.full(M, 100.0))
    applied = sym.GetOutputPort("applied_torque").Eval(ctx)
    flags = sym.GetOutputPort("torque_saturated").Eval(ctx)
    xdot = sym.EvalTimeDerivatives(ctx).CopyToVector()
    values = np.array([20.0, -30.0, 3.0, 0.0, -1.0, 15.0, -15.0, 16.0])
    env = dict(zip(tau, values))
    clipped = np.clip(values, -TAU_MAX, TAU_MAX)
    np.testing.assert_allclose(Evaluate(applied, env).ravel(), clipped)
    np.testing.assert_array_equal(Evaluate(flags, env).ravel(), [1, 1, 0, 0, 0, 0, 0, 1])
    both = sym.GetOutputPort("applied_and_saturated").Eval(ctx)
    np.testing.assert_allclose(Evaluate(both, env).ravel(),
                               np.concatenate([clipped, [1, 1, 0, 0, 0, 0, 0, 1]]))
    np.testing.assert_allclose(Evaluate(xdot, env).ravel()[M:2 * M], (clipped - R * 100.0) / A,
                               rtol=1e-12)
    np.testing.assert_array_equal(Evaluate(xdot, env).ravel()[2 * M:], [1, 1, 0, 0, 0, 0, 0, 1])


def test_state_helpers_and_errors():
    drives = DriveUnits(RIG)
    ctx = drives.CreateDefaultContext()
    np.testing.assert_array_equal(ctx.get_continuous_state_vector().CopyToVector(), 0.0)
    ctx.SetContinuousState(np.r_[np.zeros(2 * M), np.full(M, 0.5)])
    drives.set_drive_state(ctx, np.arange(M), -np.arange(M))
    np.testing.assert_array_equal(ctx.get_continuous_state_vector().CopyToVector(),
                                  np.r_[np.arange(M), -np.arange(M), np.full(M, 0.5)])
    drives.set_drive_state(ctx, np.zeros(M), saturated_time=0.0)   # a fresh start
    np.testing.assert_array_equal(ctx.get_continuous_state_vector().CopyToVector(), 0.0)
    np.testing.assert_array_equal(drive_state_vector([1.0, 2.0]), [1, 2, 0, 0])
    with pytest.raises(ValueError, match="pass 8"):
        drives.set_drive_state(ctx, np.zeros(3))
    with pytest.raises(ValueError, match="theta_dot"):
        drive_state_vector(np.zeros(3), np.zeros(2))
    with pytest.raises(TypeError, match="load_rig"):
        DriveUnits(object())


def test_saturated_time_integrates_the_clipped_interval():
    """Drive 0 commanded above tau_max for the first 7.3 ms of a 10.5 ms run (a step input,
    switching between integrator steps), the others inside their limits: drive 0's
    saturated time is 7.3 ms to the integrator's resolution of the switch, the others zero,
    whatever the step size; the output is state (no feedthrough)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    rig = load_rig()
    m = rig.num_wires
    builder = DiagramBuilder()
    drives = builder.AddSystem(DriveUnits(rig))
    high = np.full(m, 0.1)
    high[0] = rig.tau_max[0] + 1.0
    low = np.full(m, 0.1)
    step = PiecewisePolynomial.ZeroOrderHold([0.0, 0.0073, 1.0], np.column_stack([high, low, low]))
    torque = builder.AddSystem(TrajectorySource(step))
    tension = builder.AddSystem(ConstantVectorSource(np.full(m, 10.0)))
    builder.Connect(torque.get_output_port(), drives.GetInputPort("torque"))
    builder.Connect(tension.get_output_port(), drives.GetInputPort("wire_tension"))
    diagram = builder.Build()
    for step_size in (1e-3, 1e-4):
        simulator = Simulator(diagram)
        simulator.get_mutable_integrator().set_fixed_step_mode(True)
        simulator.get_mutable_integrator().set_maximum_step_size(step_size)
        simulator.AdvanceTo(0.0105)
        ctx = drives.GetMyContextFromRoot(simulator.get_context())
        saturated = drives.GetOutputPort("saturated_time").Eval(ctx)
        # RK3 integrates the step input exactly except inside the one step that straddles it.
        assert abs(saturated[0] - 0.0073) <= step_size, (step_size, saturated[0])
        np.testing.assert_array_equal(saturated[1:], 0.0)
    out = drives.GetOutputPort("saturated_time").get_index()
    assert not any(drives.HasDirectFeedthrough(i, out) for i in range(drives.num_input_ports()))
