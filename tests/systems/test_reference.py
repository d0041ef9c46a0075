"""DesiredTrajectorySource and JointSpaceReference: ports, the desired_motion layout, the
motor reference of Eq. 13 + 16 by hand, its rates as finite differences in time,
feedthrough, caching, the wires module's helpers, and the key consistency check: the
ElasticWires block at the desired pose with the drives at theta_d carries exactly T_d."""

import numpy as np
import pytest

from cdpr_drake import load_rig
from cdpr_drake.systems.aircraft import aircraft_state_vector
from cdpr_drake.systems.reference import (
    MOTION_SIZE, DesiredTrajectorySource, JointSpaceReference, unpack_motion)
from cdpr_drake.systems.wires import ElasticWires, reel_angles_for, unstretched_lengths_for
from cdpr_drake.model.trajectory import CallablePose, PitchRamp

RIG = load_rig()
M = RIG.num_wires
EA = 94247.0  # N, Table 1
R_WIRE = 0.01  # m per motor radian (winch radius 0.04 m / reducer 4)
T_D = np.array([120.0, 310.0, 95.0, 480.0, 150.0, 160.0, 99.0, 505.0])


def _rot_y(b):
    c, s = np.cos(b), np.sin(b)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _hand_lengths(p, R):
    return np.array([np.linalg.norm(RIG.pulleys[i] - p - R @ RIG.attachments[i])
                     for i in range(M)])


# A smooth motion with translation, all three rotations and non-zero accelerations.
WOBBLE = CallablePose(lambda t: (
    RIG.home_position + np.array([0.01 * np.sin(2 * t), -0.004 * t * t, 0.006 * np.cos(3 * t)]),
    np.array([0.05 * np.sin(t), np.pi / 30 - np.pi / 45 * t + 0.02 * t * t, -0.03 * t])),
    h=1e-4)


def _reference(rig=RIG, l0_ref=None):
    sys = JointSpaceReference(rig, l0_ref)
    ctx = sys.CreateDefaultContext()
    return sys, ctx


def _eval(sys, ctx, motion, tension, port="joint_reference"):
    sys.GetInputPort("desired_motion").FixValue(ctx, motion)
    sys.GetInputPort("desired_tension").FixValue(ctx, tension)
    return sys.GetOutputPort(port).Eval(ctx).copy()


# ---- DesiredTrajectorySource ------------------------------------------------

def test_source_ports_and_motion_layout():
    src = DesiredTrajectorySource(PitchRamp(RIG.home_position))
    assert src.num_input_ports() == 0
    assert src.GetOutputPort("desired_motion").size() == MOTION_SIZE == 19
    assert src.GetOutputPort("desired_rpy").size() == 3
    ctx = src.CreateDefaultContext()
    for t in (0.0, 0.75, 3.0):
        ctx.SetTime(t)
        x = src.GetOutputPort("desired_motion").Eval(ctx)
        b = np.pi / 30 - np.pi / 45 * t
        np.testing.assert_allclose(x[0:3], [0, 0, 0.42], atol=1e-15)
        np.testing.assert_allclose(x[3:7], [np.cos(b / 2), 0, np.sin(b / 2), 0], atol=1e-15)
        np.testing.assert_allclose(x[7:13], [0, 0, 0, 0, -np.pi / 45, 0], atol=1e-15)
        np.testing.assert_allclose(x[13:19], np.zeros(6), atol=1e-15)
        np.testing.assert_allclose(src.GetOutputPort("desired_rpy").Eval(ctx), [0, b, 0],
                                   atol=1e-15)
        p, R, V, A = unpack_motion(x)
        np.testing.assert_allclose(R, _rot_y(b), atol=1e-15)


def test_source_depends_on_time_only_and_matches_a_general_trajectory():
    src = DesiredTrajectorySource(WOBBLE)
    ctx = src.CreateDefaultContext()
    ctx.SetTime(0.6)
    x = src.GetOutputPort("desired_motion").Eval(ctx)
    s = WOBBLE(0.6)
    np.testing.assert_allclose(x[0:3], s.position)
    _, R, V, A = unpack_motion(x)
    np.testing.assert_allclose(R, s.rotation, atol=1e-14)
    np.testing.assert_array_equal(V, s.velocity)
    np.testing.assert_array_equal(A, s.acceleration)
    ctx.SetTime(1.2)  # the cached value must not survive a time change
    np.testing.assert_allclose(src.GetOutputPort("desired_motion").Eval(ctx)[0:3],
                               WOBBLE(1.2).position)


# ---- JointSpaceReference ----------------------------------------------------

def test_reference_ports_and_feedthrough():
    sys, _ = _reference()
    assert sys.GetInputPort("desired_motion").size() == MOTION_SIZE
    assert sys.GetInputPort("desired_tension").size() == M
    assert sys.GetOutputPort("joint_reference").size() == 3 * M
    assert sys.GetOutputPort("desired_wire_length").size() == M
    i_m = sys.GetInputPort("desired_motion").get_index()
    i_t = sys.GetInputPort("desired_tension").get_index()
    o_j = sys.GetOutputPort("joint_reference").get_index()
    o_l = sys.GetOutputPort("desired_wire_length").get_index()
    assert sys.HasDirectFeedthrough(i_m, o_j)
    assert sys.HasDirectFeedthrough(i_t, o_j)
    assert sys.HasDirectFeedthrough(i_m, o_l)
    assert not sys.HasDirectFeedthrough(i_t, o_l)


@pytest.mark.parametrize("t", [0.0, 1.7])
def test_theta_d_by_hand(t):
    """theta_d = (l0_ref - l_d EA / (EA + T_d)) / r, l0_ref = the home lengths."""
    sys, ctx = _reference()
    s = WOBBLE(t)
    ref = _eval(sys, ctx, s.motion_vector(), T_D)
    l_d = _hand_lengths(s.position, s.rotation)
    l0_ref = _hand_lengths(np.array([0, 0, 0.42]), np.eye(3))
    theta_d = (l0_ref - l_d * EA / (EA + T_D)) / R_WIRE
    np.testing.assert_allclose(ref[:M], theta_d, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        _eval(sys, ctx, s.motion_vector(), T_D, "desired_wire_length"), l_d, rtol=1e-13)
    # The helpers of the wires module give the same angles.
    np.testing.assert_allclose(ref[:M], reel_angles_for(RIG, l_d, T_D), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(l0_ref - R_WIRE * ref[:M], unstretched_lengths_for(RIG, l_d, T_D),
                               rtol=1e-13)


def test_custom_unstretched_length_at_zero():
    l0_ref = np.linspace(0.4, 0.6, M)
    sys, ctx = _reference(l0_ref=l0_ref)
    s = WOBBLE(0.3)
    ref = _eval(sys, ctx, s.motion_vector(), T_D)
    l_d = _hand_lengths(s.position, s.rotation)
    np.testing.assert_allclose(ref[:M], (l0_ref - l_d * EA / (EA + T_D)) / R_WIRE, rtol=1e-12)
    np.testing.assert_allclose(ref[:M], reel_angles_for(RIG, l_d, T_D, l0_ref), rtol=1e-12)


@pytest.mark.parametrize("traj", [WOBBLE, PitchRamp(RIG.home_position)], ids=["wobble", "ramp"])
def test_rates_are_time_differences_of_theta_d_at_fixed_tension(traj):
    sys, ctx = _reference()

    def theta(t):
        return _eval(sys, ctx, traj(t).motion_vector(), T_D)[:M]

    t, h = 0.9, 2e-4
    ref = _eval(sys, ctx, traj(t).motion_vector(), T_D)
    fd_rate = (theta(t + h) - theta(t - h)) / (2 * h)
    fd_acc = (theta(t + h) - 2 * theta(t) + theta(t - h)) / h**2
    assert np.max(np.abs(fd_rate)) > 0.1 and np.max(np.abs(fd_acc)) > 1e-3
    np.testing.assert_allclose(ref[M:2 * M], fd_rate, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(ref[2 * M:], fd_acc, rtol=1e-4, atol=1e-5)


def test_caching_follows_both_inputs():
    """Cached outputs after input changes equal a context with caching disabled."""
    sys, ctx = _reference()
    fresh = sys.CreateDefaultContext()
    fresh.DisableCaching()
    for t, T in ((0.2, T_D), (0.2, 2 * T_D), (1.4, 2 * T_D), (1.4, T_D + 7.0)):
        x = WOBBLE(t).motion_vector()
        for port in ("joint_reference", "desired_wire_length"):
            np.testing.assert_array_equal(_eval(sys, ctx, x, T, port),
                                          _eval(sys, fresh, x, T, port))


def test_elastic_wires_at_theta_d_carry_exactly_T_d():
    """The pre-stretch is consistent: ElasticWires at the desired pose with the drives at
    (theta_d, theta_dot_d) outputs T_d (the seed rig has no wire damping)."""
    assert np.all(RIG.damping == 0)
    sys, ctx = _reference()
    wires = ElasticWires(RIG)
    wctx = wires.CreateDefaultContext()
    for t in (0.0, 0.8, 2.5):
        s = WOBBLE(t)
        ref = _eval(sys, ctx, s.motion_vector(), T_D)
        wires.GetInputPort("aircraft_state").FixValue(
            wctx, aircraft_state_vector(s.position, s.rotation, s.velocity[:3], s.velocity[3:]))
        wires.GetInputPort("drive_state").FixValue(wctx, ref[:2 * M])
        np.testing.assert_allclose(wires.GetOutputPort("wire_tension").Eval(wctx), T_D,
                                   rtol=1e-9)
        np.testing.assert_allclose(wires.GetOutputPort("wire_length").Eval(wctx),
                                   _eval(sys, ctx, s.motion_vector(), T_D, "desired_wire_length"),
                                   rtol=1e-13)


def test_with_wire_damping_the_stretch_rate_adds_its_term():
    """theta_dot_d keeps the tension constant only elastically: the stretch rate
    l_dot - l0_dot = l_dot T / (EA + T) adds d * that to the wire tension."""
    d = 50.0
    rig = RIG.replace(damping=np.full(M, d))
    sys, ctx = _reference(rig)
    wires = ElasticWires(rig)
    wctx = wires.CreateDefaultContext()
    s = WOBBLE(0.8)
    ref = _eval(sys, ctx, s.motion_vector(), T_D)
    wires.GetInputPort("aircraft_state").FixValue(
        wctx, aircraft_state_vector(s.position, s.rotation, s.velocity[:3], s.velocity[3:]))
    wires.GetInputPort("drive_state").FixValue(wctx, ref[:2 * M])
    h = 1e-6
    l_dot = (_hand_lengths(WOBBLE(0.8 + h).position, WOBBLE(0.8 + h).rotation)
             - _hand_lengths(WOBBLE(0.8 - h).position, WOBBLE(0.8 - h).rotation)) / (2 * h)
    np.testing.assert_allclose(wires.GetOutputPort("wire_tension").Eval(wctx),
                               T_D + d * l_dot * T_D / (EA + T_D), rtol=1e-7)


def test_bad_unstretched_length_at_zero_raises():
    with pytest.raises(ValueError, match="unstretched_length_at_zero"):
        JointSpaceReference(RIG, np.ones(M - 1))
    with pytest.raises(ValueError, match="unstretched_length_at_zero"):
        JointSpaceReference(RIG, -np.ones(M))


def test_sampled_reference_holds_a_taylor_polynomial_of_the_continuous_one():
    """period > 0: the IK runs only at samples; in between the output follows the
    second-order Taylor polynomial, so it matches the continuous block to O(tau^3)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from cdpr_drake.model.rig import load_rig
    from cdpr_drake.systems.reference import DesiredTrajectorySource, JointSpaceReference
    from cdpr_drake.model.trajectory import PiecewisePolynomialPose

    rig = load_rig()
    home = rig.home_position
    trajectory = PiecewisePolynomialPose(
        [0.0, 0.5, 1.0], [home, home + [0.01, -0.005, 0.02], home], [[0, 0, 0], [0.05, 0.1, -0.05],
                                                                    [0, 0, 0]])
    builder = DiagramBuilder()
    source = builder.AddSystem(DesiredTrajectorySource(trajectory))
    tension = builder.AddSystem(ConstantVectorSource(np.full(rig.num_wires, 300.0)))
    refs = {}
    for period in (0.0, 0.01):
        ref = builder.AddSystem(JointSpaceReference(rig, period=period))
        builder.Connect(source.GetOutputPort("desired_motion"), ref.GetInputPort("desired_motion"))
        builder.Connect(tension.get_output_port(), ref.GetInputPort("desired_tension"))
        refs[period] = ref
    diagram = builder.Build()
    assert not refs[0.01].HasDirectFeedthrough(
        refs[0.01].GetInputPort("desired_motion").get_index(),
        refs[0.01].GetOutputPort("joint_reference").get_index())
    assert refs[0.01].HasDirectFeedthrough(
        refs[0.01].GetInputPort("desired_tension").get_index(),
        refs[0.01].GetOutputPort("joint_reference").get_index())
    simulator = Simulator(diagram)
    simulator.Initialize()
    m = rig.num_wires
    worst_hold, worst_step = 0.0, 0.0
    for t in np.arange(0.0013, 0.9, 0.0071):
        simulator.AdvanceTo(t)
        ctx = simulator.get_context()
        a, b = (refs[p].GetOutputPort("joint_reference").Eval(refs[p].GetMyContextFromRoot(ctx))
                for p in (0.0, 0.01))
        worst_hold = max(worst_hold, np.max(np.abs(a[:m] - b[:m])))
        worst_step = max(worst_step, np.max(np.abs(a[m:2 * m] - b[m:2 * m])))
    # Taylor bound: |theta error| <= max|d3l/dt3| tau^3 / 6 / r with tau <= 10 ms, the third
    # derivative taken by finite differences of the continuous block's lengths.
    from cdpr_drake.model.kinematics import wire_geometry

    h = 1e-3
    ts = np.arange(0.0, 1.0, h)
    lengths = np.array([wire_geometry(rig, trajectory(t).position, trajectory(t).rotation).lengths
                        for t in ts])
    jerk = np.max(np.abs(np.diff(lengths, n=3, axis=0))) / h**3
    bound = jerk * 0.01**3 / 6 / rig.r[0]
    assert worst_hold <= 1.2 * bound
    assert worst_step <= 1.2 * jerk * 0.01**2 / 2 / rig.r[0]
    assert worst_hold > 0  # it is a hold, not the continuous computation
