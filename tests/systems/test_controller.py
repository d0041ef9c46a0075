"""Joint-space servos: Eq. 17 by hand, the PD baseline, feedthrough of the continuous and
sampled versions, the zero-order hold of the sampled servo in a simulation, and the
constructor's checks (docs/model.md §9.4)."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from cdpr_drake import load_rig
from cdpr_drake.systems.controller import PdController, PdFeedforwardController

RIG = load_rig()
M = RIG.num_wires
KP = np.array([10, 10, 5.5, 5.5, 5.5, 5.5, 5.5, 5.5])
KD = np.array([0.25, 0.25, 0.15, 0.15, 0.15, 0.15, 0.15, 0.15])
A_DRIVE, C_DRIVE, R_WIRE = 7.52e-4, 1.88e-4, 0.01  # Section 6: kg m^2, N m s, m/rad

rng = np.random.default_rng(7)
THETA_D, THETA_DOT_D, THETA_DDOT_D = rng.normal(size=(3, M))
T_D = rng.uniform(10, 600, M)
THETA, THETA_DOT = THETA_D + rng.normal(scale=0.01, size=M), rng.normal(size=M)
JOINT_REF = np.concatenate([THETA_D, THETA_DOT_D, THETA_DDOT_D])
DRIVE = np.concatenate([THETA, THETA_DOT])


def _eq17(ref, T, x, feedforward=True):
    """tau_i = a th_dd_d + c th_dot_d + r T_d + Kp (th_d - th) + Kd (th_dot_d - th_dot)."""
    out = []
    for i in range(M):
        tau = KP[i] * (ref[i] - x[i]) + KD[i] * (ref[M + i] - x[M + i])
        if feedforward:
            tau += A_DRIVE * ref[2 * M + i] + C_DRIVE * ref[M + i] + R_WIRE * T[i]
        out.append(tau)
    return np.array(out)


def _context(ctrl, ref=JOINT_REF, T=T_D, x=DRIVE):
    ctx = ctrl.CreateDefaultContext()
    ctrl.GetInputPort("joint_reference").FixValue(ctx, ref)
    ctrl.GetInputPort("desired_tension").FixValue(ctx, T)
    ctrl.GetInputPort("drive_state").FixValue(ctx, x)
    return ctx


def test_ports():
    for cls in (PdFeedforwardController, PdController):
        c = cls(RIG, KP, KD)
        assert c.GetInputPort("joint_reference").size() == 3 * M
        assert c.GetInputPort("desired_tension").size() == M
        assert c.GetInputPort("drive_state").size() == 2 * M
        assert c.GetOutputPort("torque").size() == M


def test_feedforward_torque_is_eq17_by_hand():
    c = PdFeedforwardController(RIG, KP, KD)
    tau = c.GetOutputPort("torque").Eval(_context(c))
    np.testing.assert_allclose(tau, _eq17(JOINT_REF, T_D, DRIVE), rtol=1e-13, atol=1e-13)
    # On the reference the feedback vanishes: the drives' inverse dynamics plus r T_d.
    on_ref = c.GetOutputPort("torque").Eval(_context(c, x=JOINT_REF[:2 * M]))
    np.testing.assert_allclose(on_ref, A_DRIVE * THETA_DDOT_D + C_DRIVE * THETA_DOT_D
                               + R_WIRE * T_D, rtol=1e-13, atol=1e-14)


def test_pd_controller_has_no_feedforward():
    c = PdController(RIG, KP, KD)
    tau = c.GetOutputPort("torque").Eval(_context(c))
    np.testing.assert_allclose(tau, _eq17(JOINT_REF, T_D, DRIVE, feedforward=False), rtol=1e-13)
    assert np.all(c.GetOutputPort("torque").Eval(_context(c, x=JOINT_REF[:2 * M])) == 0)
    # desired_tension is not read: the output can be evaluated with it unconnected.
    ctx = c.CreateDefaultContext()
    c.GetInputPort("joint_reference").FixValue(ctx, JOINT_REF)
    c.GetInputPort("drive_state").FixValue(ctx, DRIVE)
    np.testing.assert_allclose(c.GetOutputPort("torque").Eval(ctx), tau)


def test_scalar_gains_broadcast():
    c = PdFeedforwardController(RIG, 3.0, 0.2)
    tau = c.GetOutputPort("torque").Eval(_context(c))
    expected = (3.0 * (THETA_D - THETA) + 0.2 * (THETA_DOT_D - THETA_DOT) + A_DRIVE * THETA_DDOT_D
                + C_DRIVE * THETA_DOT_D + R_WIRE * T_D)
    np.testing.assert_allclose(tau, expected, rtol=1e-13)


def _feedthrough(c):
    o = c.GetOutputPort("torque").get_index()
    return {name: c.HasDirectFeedthrough(c.GetInputPort(name).get_index(), o)
            for name in ("joint_reference", "desired_tension", "drive_state")}


def test_continuous_feedthrough():
    assert _feedthrough(PdFeedforwardController(RIG, KP, KD)) == {
        "joint_reference": True, "desired_tension": True, "drive_state": True}
    assert _feedthrough(PdController(RIG, KP, KD)) == {
        "joint_reference": True, "desired_tension": False, "drive_state": True}


@pytest.mark.parametrize("cls", [PdFeedforwardController, PdController])
def test_sampled_has_no_feedthrough_and_a_discrete_state(cls):
    c = cls(RIG, KP, KD, servo_period=1e-3)
    assert c.servo_period == 1e-3
    assert not any(_feedthrough(c).values())
    ctx = c.CreateDefaultContext()
    assert ctx.num_discrete_state_groups() == 1
    assert ctx.get_discrete_state(0).size() == M
    assert ctx.num_continuous_states() == 0


def _sampled_run(cls, servo_period=1e-3, t_end=0.00655, log_period=1e-4):
    """Drive state ramps linearly in time (a TrajectorySource), so the continuous law
    changes all the time; the sampled servo's torque is logged every 0.1 ms."""
    c = cls(RIG, KP, KD, servo_period=servo_period)
    b = DiagramBuilder()
    b.AddSystem(c)
    x0, x1 = DRIVE, DRIVE + np.linspace(0.5, 1.5, 2 * M)
    drive = b.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(
        [0.0, 0.01], np.column_stack([x0, x1]))))
    b.Connect(drive.get_output_port(), c.GetInputPort("drive_state"))
    b.Connect(b.AddSystem(ConstantVectorSource(JOINT_REF)).get_output_port(),
              c.GetInputPort("joint_reference"))
    b.Connect(b.AddSystem(ConstantVectorSource(T_D)).get_output_port(),
              c.GetInputPort("desired_tension"))
    log = LogVectorOutput(c.GetOutputPort("torque"), b, log_period)
    d = b.Build()
    sim = Simulator(d)
    sim.Initialize()
    ctx = sim.get_context()
    tau0 = c.GetOutputPort("torque").Eval(c.GetMyContextFromRoot(ctx)).copy()
    sim.AdvanceTo(t_end)
    data = log.FindLog(ctx)
    drive_at = lambda t: x0 + (x1 - x0) * t / 0.01  # noqa: E731
    return tau0, data.sample_times(), data.data().T, drive_at


@pytest.mark.parametrize("cls", [PdFeedforwardController, PdController])
def test_sampled_torque_is_held_between_1ms_samples(cls):
    ff = cls is PdFeedforwardController
    tau0, times, taus, drive_at = _sampled_run(cls)
    law = lambda t: _eq17(JOINT_REF, T_D, drive_at(t), feedforward=ff)  # noqa: E731
    # After Initialize the held torque is the law at t = 0 (not zero).
    np.testing.assert_allclose(tau0, law(0.0), rtol=1e-12, atol=1e-12)
    assert len(times) == 66
    for t, tau in zip(times, taus):
        # A log at time t is published at the end of the step reaching t, before the
        # sample due at t: it shows the value of the last sample strictly before t.
        k = max(0, int(np.ceil(t / 1e-3 - 1e-9)) - 1)
        np.testing.assert_allclose(tau, law(k * 1e-3), rtol=1e-12, atol=1e-12,
                                   err_msg=f"t = {t}")
    changes = [t for t, a, b in zip(times[1:], taus[:-1], taus[1:]) if np.any(a != b)]
    # The value changes only at the first log after each sample at 1, 2, ..., 6 ms.
    np.testing.assert_allclose(changes, [1.1e-3, 2.1e-3, 3.1e-3, 4.1e-3, 5.1e-3, 6.1e-3],
                               atol=1e-12)


def test_faster_sampling_is_allowed():
    """At 2 kHz the log at 0.9 ms holds the sample taken at 0.5 ms."""
    _, times, taus, drive_at = _sampled_run(PdFeedforwardController, servo_period=5e-4,
                                            t_end=0.002)
    assert times[9] == pytest.approx(9e-4)
    np.testing.assert_allclose(taus[9], _eq17(JOINT_REF, T_D, drive_at(5e-4)), rtol=1e-12)


@pytest.mark.parametrize("period", [2e-3, 0.01, -1e-3, float("nan")])
def test_slow_or_bad_servo_period_raises(period):
    for cls in (PdFeedforwardController, PdController):
        with pytest.raises(ValueError, match=r"docs/model.md §9.4"):
            cls(RIG, KP, KD, servo_period=period)


@pytest.mark.parametrize("kp, kd, name", [
    (KP[:7], KD, "kp"), (KP, np.ones(9), "kd"), (-KP, KD, "kp"), (KP, [np.nan] * M, "kd"),
    (np.ones((2, M)), KD, "kp")])
def test_bad_gains_raise(kp, kd, name):
    with pytest.raises(ValueError, match=name):
        PdFeedforwardController(RIG, kp, kd)


def test_outputs_are_identical_with_caching_disabled():
    import numpy as np

    from cdpr_drake.model.rig import load_rig
    from cdpr_drake.systems.controller import PdController, PdFeedforwardController

    rig = load_rig()
    m = rig.num_wires
    for cls in (PdFeedforwardController, PdController):
        c = cls(rig, np.full(m, 10.0), np.full(m, 0.2))
        values = []
        for disable in (False, True):
            ctx = c.CreateDefaultContext()
            if disable:
                ctx.DisableCaching()
            rng_local = np.random.default_rng(3)
            out = []
            for _ in range(3):  # change the inputs between evaluations
                c.GetInputPort("joint_reference").FixValue(ctx, rng_local.normal(size=3 * m))
                c.GetInputPort("desired_tension").FixValue(ctx, rng_local.uniform(10, 100, m))
                c.GetInputPort("drive_state").FixValue(ctx, rng_local.normal(size=2 * m))
                out.append(c.GetOutputPort("torque").Eval(ctx).copy())
            values.append(np.array(out))
        np.testing.assert_array_equal(values[0], values[1])
        assert np.ptp(values[0][:, 0]) > 0  # the inputs really changed the output


def test_default_gains_are_the_papers_for_eight_drives_and_required_otherwise(tmp_path):
    import numpy as np
    import pytest

    from cdpr_drake.model.rig import load_rig
    from cdpr_drake.systems.controller import PdFeedforwardController

    rig = load_rig()
    c = PdFeedforwardController(rig)
    ctx = c.CreateDefaultContext()
    m = rig.num_wires
    ref = np.zeros(3 * m)
    ref[:m] = 1.0  # unit angle error on every drive: tau = Kp (plus r T_d = 0)
    c.GetInputPort("joint_reference").FixValue(ctx, ref)
    c.GetInputPort("desired_tension").FixValue(ctx, np.zeros(m))
    c.GetInputPort("drive_state").FixValue(ctx, np.zeros(2 * m))
    np.testing.assert_allclose(c.GetOutputPort("torque").Eval(ctx),
                               [10, 10, 5.5, 5.5, 5.5, 5.5, 5.5, 5.5])
    seven = rig.replace(**{k: getattr(rig, k)[:7] for k in (
        "pulleys", "attachments", "ea", "t_min", "t_max", "damping", "a", "c", "r", "tau_min",
        "tau_max")}, wire_names=rig.wire_names[:7])
    with pytest.raises(ValueError, match="no default"):
        PdFeedforwardController(seven)
