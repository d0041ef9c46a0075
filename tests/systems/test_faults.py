"""Faults (docs/model.md §13): the blocks, the fault inputs of the wires and drives, and
closed-loop runs with a broken wire, a failed motor, a faulty encoder and faulty tension
sensors."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd

from cdpr_drake import load_rig
from cdpr_drake.model.registry import BlockError
from cdpr_drake.scenario.scenario import ScenarioError, load_scenario, scenario_from_yaml, scenario_to_yaml
from cdpr_drake.sim.simulate import simulate
from cdpr_drake.systems.aircraft import aircraft_state_vector
from cdpr_drake.systems.drives import DriveUnits
from cdpr_drake.systems.faults import (EncoderFault, EncoderFaultBlock, FaultSwitch,
                                       MotorFailure, TensionSensorFault,
                                       TensionSensorFaultBlock, WireBreak)
from cdpr_drake.systems.wires import ElasticWires

RIG = load_rig()
M = RIG.num_wires
EA = 94247.0
# Drive constants of the seed rig (Section 6), written out: a, c, r.
A, C, R = 7.52e-4, 1.88e-4, 0.01


def _hand_lengths(p, Rm):
    return np.array([np.linalg.norm(RIG.pulleys[i] - p - Rm @ RIG.attachments[i])
                     for i in range(M)])


# ---- the blocks ------------------------------------------------------------------------

def test_fault_switch_turns_on_at_its_time_and_flags_one_entry():
    switch = FaultSwitch(M, 2, 0.3, "wire_broken")
    ctx = switch.CreateDefaultContext()
    for t, on in ((0.0, 0.0), (0.29, 0.0), (0.3, 1.0), (2.0, 1.0)):
        ctx.SetTime(t)
        switch.ExecuteInitializationEvents(ctx)
        assert switch.GetOutputPort("fault_active").Eval(ctx)[0] == on
        np.testing.assert_array_equal(switch.GetOutputPort("wire_broken").Eval(ctx),
                                      np.eye(M)[2] * on)
    # The switch is an event at exactly its time (the integrator stops there).
    event = switch.GetUniquePeriodicDiscreteUpdateAttribute()
    assert event.offset_sec() == 0.3 and event.period_sec() > 1e6
    assert FaultSwitch(M, 2, 0.3, "wire_broken").ToAutoDiffXd() is not None


def test_encoder_fault_adds_bias_and_noise_to_one_angle_only():
    block = EncoderFaultBlock(M, 1, 0.0, 0.01, 0.002)
    ctx = block.CreateDefaultContext()
    x = np.arange(2 * M, dtype=float)
    block.GetInputPort("drive_state").FixValue(ctx, x)
    block.GetInputPort("encoder_noise").FixValue(ctx, [1.5])
    block.ExecuteInitializationEvents(ctx)
    expected = x.copy()
    expected[1] += 0.01 + 0.002 * 1.5
    np.testing.assert_allclose(block.GetOutputPort("measured_drive_state").Eval(ctx), expected,
                               rtol=0, atol=1e-15)
    assert EncoderFaultBlock(M, 1, 0.0, 0.01, 0.0).num_input_ports() == 1  # no noise port


def test_tension_sensor_fault_modes_replace_one_reading_only():
    readings = 900.0 + np.arange(M, dtype=float)
    for mode, kwargs, noise, expected in (
            ("offset", dict(bias=20.0, drift=100.0, noise_std=2.0), [1.5],
             902.0 + 20.0 + 100.0 * (0.5 - 0.3) + 2.0 * 1.5),
            ("stuck", {}, None, 902.0),        # the reading when it switched on
            ("dead", {}, None, 0.0)):
        block = TensionSensorFaultBlock(M, 2, 0.3, mode, **kwargs)
        ctx = block.CreateDefaultContext()
        port = block.GetInputPort("sensor_tension")
        port.FixValue(ctx, readings)
        if noise is not None:
            block.GetInputPort("tension_fault_noise").FixValue(ctx, noise)
        ctx.SetTime(0.2)
        block.ExecuteInitializationEvents(ctx)
        np.testing.assert_array_equal(block.GetOutputPort("measured_tension").Eval(ctx), readings)
        ctx.SetTime(0.3)   # switches on here and, stuck, keeps this reading
        block.ExecuteInitializationEvents(ctx)
        ctx.SetTime(0.5)
        port.FixValue(ctx, readings + 7.0)   # later readings move; a stuck one does not
        later = readings + 7.0
        expected_out = later.copy()
        expected_out[2] = expected if mode != "offset" else expected + 7.0
        np.testing.assert_allclose(block.GetOutputPort("measured_tension").Eval(ctx),
                                   expected_out, rtol=0, atol=1e-12)
        assert block.GetOutputPort("fault_active").Eval(ctx)[0] == 1.0
        assert block.ToAutoDiffXd() is not None
    assert TensionSensorFaultBlock(M, 2, 0.3, "stuck").num_input_ports() == 1  # no noise port


@pytest.mark.parametrize("bad, field_name", [
    ("!TensionSensorFault {wire: w1, mode: frozen}", "mode"),
    ("!TensionSensorFault {wire: w1, time: 0.5, mode: stuck, bias: 5.0}", "bias"),
    ("!TensionSensorFault {wire: w1, drift: .inf}", "drift"),
    ("!TensionSensorFault {wire: w1, noise_std: -1.0}", "noise_std"),
    ("!TensionSensorFault {wire: w1, time: .nan}", "time"),
    ("!TensionSensorFault {wire: w1, time: 0.0, mode: stuck}", "time"),
    ("!WireBreak {wire: w1, time: -1}", "time"),
    ("!WireBreak {wire: '', time: 1}", "wire"),
    ("!MotorFailure {drive: w1, mode: stuck}", "mode"),
    ("!EncoderFault {drive: w1, noise_std: -0.1}", "noise_std"),
    ("!EncoderFault {drive: w1, noise_period: 0}", "noise_period"),
])
def test_bad_fault_configs_are_refused_at_load_naming_the_field(bad, field_name):
    with pytest.raises(ScenarioError, match=rf"faults\[0\].*{field_name}"):
        load_scenario(overrides=[f"faults=[{bad}]"])


def test_faults_round_trip_through_yaml_with_their_tags():
    s = load_scenario(overrides=["faults=[!WireBreak {wire: w2, time: 0.5}, "
                                 "!MotorFailure {drive: w3, mode: locked}, "
                                 "!EncoderFault {drive: w1, bias: 0.01}, "
                                 "!TensionSensorFault {wire: w4, time: 0.2, mode: dead}]",
                                 "balance.enabled=true"])
    text = scenario_to_yaml(s)
    assert "- !WireBreak" in text and "- !MotorFailure" in text and "- !EncoderFault" in text
    assert "- !TensionSensorFault" in text
    back = scenario_from_yaml(text)
    assert back.faults == [WireBreak("w2", 0.5), MotorFailure("w3", 0.0, "locked"),
                           EncoderFault("w1", 0.0, 0.01), TensionSensorFault("w4", 0.2, "dead")]


def test_a_fault_block_that_reads_no_drive_state_cannot_output_a_reading(clean_registry):
    from dataclasses import dataclass

    from pydrake.systems.framework import LeafSystem

    import cdpr_drake as cd

    @dataclass
    class BadSensorFault:
        time: float = 0.0

    class Bad(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareVectorOutputPort("fault_active", 1, lambda c, o: o.SetFromVector([0.0]))
            self.DeclareVectorOutputPort("measured_drive_state", 2 * M,
                                         lambda c, o: o.SetFromVector(np.zeros(2 * M)))

    cd.register_block("fault", BadSensorFault)(lambda config, rig: Bad())
    s = load_scenario(overrides=["faults=[!BadSensorFault {}]"])
    with pytest.raises(BlockError, match="no input 'drive_state'"):
        cd.build_diagram(s)


# ---- the fault inputs of the plant -------------------------------------------------------

def test_a_broken_wire_carries_no_tension_and_leaves_J_t():
    rng = np.random.default_rng(5)
    p = RIG.home_position + rng.uniform(-0.005, 0.005, 3)
    x = aircraft_state_vector(p, np.eye(3))
    l = _hand_lengths(p, np.eye(3))
    l0_ref = l * EA / (EA + rng.uniform(50, 500, M))   # every wire taut
    wires = ElasticWires(RIG, l0_ref, fault_input=True)
    ctx = wires.CreateDefaultContext()
    wires.GetInputPort("aircraft_state").FixValue(ctx, x)
    wires.GetInputPort("drive_state").FixValue(ctx, np.zeros(2 * M))
    broken = np.zeros(M)
    broken[[2, 5]] = 1.0
    wires.GetInputPort("wire_broken").FixValue(ctx, broken)
    t = wires.GetOutputPort("wire_tension").Eval(ctx)
    intact = ElasticWires(RIG, l0_ref)
    ictx = intact.CreateDefaultContext()
    intact.GetInputPort("aircraft_state").FixValue(ictx, x)
    intact.GetInputPort("drive_state").FixValue(ictx, np.zeros(2 * M))
    t_intact = intact.GetOutputPort("wire_tension").Eval(ictx)
    expected = np.where(broken > 0.5, 0.0, EA * (l - l0_ref) / l0_ref)   # Hooke by hand
    np.testing.assert_allclose(t, expected, rtol=1e-12)
    np.testing.assert_allclose(t[broken < 0.5], t_intact[broken < 0.5], rtol=1e-15)
    # J t by hand, without the broken wires' terms.
    u = (RIG.pulleys - p - RIG.attachments) / l[:, None]
    J = np.vstack([u.T, np.cross(RIG.attachments, u).T])
    np.testing.assert_allclose(wires.GetOutputPort("wire_wrench").Eval(ctx), J @ expected,
                               rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(wires.GetOutputPort("slack").Eval(ctx), broken)
    assert wires.HasDirectFeedthrough(wires.GetInputPort("wire_broken").get_index(),
                                      wires.GetOutputPort("wire_tension").get_index())
    assert wires.ToAutoDiffXd().GetInputPort("wire_broken").size() == M


def _drive_context(drives, theta, theta_dot, torque, tension, free=None, locked=None):
    ctx = drives.CreateDefaultContext()
    ctx.SetContinuousState(np.concatenate([theta, theta_dot, np.zeros(M)]))
    drives.GetInputPort("torque").FixValue(ctx, torque)
    drives.GetInputPort("wire_tension").FixValue(ctx, tension)
    drives.GetInputPort("motor_free").FixValue(ctx, np.zeros(M) if free is None else free)
    drives.GetInputPort("reel_locked").FixValue(ctx, np.zeros(M) if locked is None else locked)
    return ctx


def test_a_free_motor_applies_no_torque_and_a_locked_reel_does_not_turn():
    rng = np.random.default_rng(2)
    theta, theta_dot = rng.normal(size=M), rng.normal(scale=5.0, size=M)
    torque, tension = rng.uniform(-20, 20, M), rng.uniform(10, 900, M)
    flags_free, flags_locked = np.eye(M)[1], np.eye(M)[4]
    drives = DriveUnits(RIG, fault_inputs=True)
    ctx = _drive_context(drives, theta, theta_dot, torque, tension, flags_free, flags_locked)
    xdot = drives.EvalTimeDerivatives(ctx).CopyToVector()
    applied = np.clip(torque, -15.8, 15.8)
    applied[1] = 0.0                                   # free: no torque
    theta_ddot = (applied - C * theta_dot - R * tension) / A
    np.testing.assert_allclose(xdot[M:2 * M][[0, 1, 2]], theta_ddot[[0, 1, 2]], rtol=1e-12)
    assert xdot[4] == 0.0 and xdot[M + 4] == 0.0      # locked: theta and theta_dot held
    np.testing.assert_allclose(xdot[:M][[0, 1, 5]], theta_dot[[0, 1, 5]], rtol=1e-15)
    assert drives.GetOutputPort("applied_torque").Eval(ctx)[1] == 0.0
    assert drives.GetOutputPort("torque_saturated").Eval(ctx)[1] == 0.0
    state = drives.GetOutputPort("state").Eval(ctx)
    assert state[M + 4] == 0.0 and state[4] == theta[4]
    np.testing.assert_allclose(np.delete(state[M:], 4), np.delete(theta_dot, 4), rtol=1e-15)
    # Without flags the block is the plain one.
    plain = DriveUnits(RIG)
    pctx = plain.CreateDefaultContext()
    pctx.SetContinuousState(np.concatenate([theta, theta_dot, np.zeros(M)]))
    plain.GetInputPort("torque").FixValue(pctx, torque)
    plain.GetInputPort("wire_tension").FixValue(pctx, tension)
    ctx0 = _drive_context(drives, theta, theta_dot, torque, tension)
    np.testing.assert_array_equal(drives.EvalTimeDerivatives(ctx0).CopyToVector(),
                                  plain.EvalTimeDerivatives(pctx).CopyToVector())
    assert DriveUnits(RIG).num_input_ports() == 2
    converted = drives.ToAutoDiffXd()
    assert converted.num_input_ports() == 4


# ---- closed-loop runs ------------------------------------------------------------------

@pytest.fixture(scope="module")
def broken_w3():
    return simulate(overrides=["faults=[!WireBreak {wire: w3, time: 0.3}]", "duration=0.5"])


def test_a_wire_break_run_shows_zero_tension_from_its_time_on_and_names_it(broken_w3):
    r = broken_w3
    t, T = r.time, r["wire_tension"]
    assert np.all(T[t > 0.3, 2] == 0.0) and np.all(T[t < 0.3, 2] > 100.0)
    assert np.all(r["wire_broken"][t > 0.3, 2] == 1.0) and not r["wire_broken"][t < 0.3].any()
    faults = r.health.check("faults")
    assert faults.level == "warn" and faults.wires == ["w3"]
    assert "WireBreak w3" in faults.message
    assert "w3" not in r.health.check("slack").wires          # named as a fault, not slack
    # The other wires' wrench no longer balances the old distribution: the body moves.
    deviation = np.linalg.norm(r["aircraft_state"][:, :3] - r["desired_motion"][:, :3], axis=1)
    assert deviation[t > 0.35].max() > 10 * deviation[t < 0.3].max()


def test_the_broken_wire_drops_out_of_the_plant_wrench(broken_w3):
    """The logged wires' wrench equals J t of the other wires' logged tensions at the logged
    pose (J by numpy from the rig's pulleys and attachments)."""
    from cdpr_drake.model.run_series import rotation_matrices

    r = broken_w3
    k = np.flatnonzero(r.time > 0.4)[0]
    x = r["aircraft_state"][k]
    Rm = rotation_matrices(x[None, 3:7])[0]
    rr = RIG.attachments @ Rm.T
    L = RIG.pulleys - x[:3] - rr
    u = L / np.linalg.norm(L, axis=1)[:, None]
    t = r["wire_tension"][k]
    wrench = np.concatenate([u.T @ t, np.cross(rr, u).T @ t])
    np.testing.assert_allclose(r["wire_wrench"][k], wrench, rtol=1e-9, atol=1e-6)


def test_a_free_motor_applies_no_torque_and_its_wire_unwinds():
    r = simulate(overrides=["faults=[!MotorFailure {drive: w4, time: 0.2, mode: free}]",
                            "duration=0.4"])
    t = r.time
    assert np.all(r["torque_applied"][t > 0.2, 3] == 0.0)
    assert np.all(np.abs(r["torque_applied"][t < 0.2, 3]) > 1.0)
    theta = r["drive_state"][:, 3]
    # The wire's own tension turns the reel back: theta falls (wire paid out).
    assert theta[-1] < theta[np.flatnonzero(t >= 0.2)[0]] - 0.05
    assert np.all(r["motor_free"][t > 0.2, 3] == 1.0)


def test_a_locked_reel_stops():
    r = simulate(overrides=["faults=[!MotorFailure {drive: w6, time: 0.2, mode: locked}]",
                            "duration=0.4"])
    t = r.time
    after = t > 0.2
    theta_dot = r["drive_state"][:, M + 5]
    assert np.all(theta_dot[after] == 0.0)
    theta = r["drive_state"][after, 5]
    assert np.all(theta == theta[0])
    # The others keep turning (the pitch ramp moves their wires).
    assert np.abs(r["drive_state"][after, M + 2]).max() > 1e-3
    assert np.all(r["reel_locked"][after, 5] == 1.0)


def test_an_encoder_bias_moves_the_servo_by_the_bias_and_the_noise_is_seeded():
    overrides = ["faults=[!EncoderFault {drive: w2, time: 0.1, bias: 0.01, noise_std: 0.001}]",
                 "duration=0.3"]
    r = simulate(overrides=overrides)
    t = r.time
    measured, true = r["measured_drive_state"], r["drive_state"]
    error = measured[:, 1] - true[:, 1]
    assert np.all(error[t < 0.1] == 0.0)
    np.testing.assert_array_equal(np.delete(measured, 1, axis=1)[t > 0.1],
                                  np.delete(true, 1, axis=1)[t > 0.1])
    late = error[t > 0.1]
    assert abs(late.mean() - 0.01) < 4 * 0.001 / np.sqrt(late.size) * 2 + 2e-4
    assert 0.5e-3 < late.std() < 1.5e-3
    # Statics of the servo against its wire (docs/model.md §13): Kp (theta_d - theta - b) =
    # k r^2 (theta - theta_d), so theta - theta_d = -b Kp / (Kp + k r^2), between -b (the
    # body gives way: k -> 0) and the wire's own stiffness k = EA / l0 (the body held).
    kp, k = 10.0, EA / 0.5020
    offset = np.mean((true[:, 1] - r["joint_reference"][:, 1])[t > 0.25])
    assert -0.01 < offset < -0.01 * kp / (kp + k * R ** 2)
    again = simulate(overrides=overrides)
    np.testing.assert_array_equal(again["measured_drive_state"], measured)
    other = simulate(overrides=overrides + ["random_seed=7"])
    assert not np.array_equal(other["measured_drive_state"], measured)


def test_faults_change_nothing_before_they_act():
    """Faults at 0.15 s leave the run identical to the plain one up to the integrator step
    that their event shortens (max_step_size 1.25 ms before it; a fault after the end of
    the run is refused at load)."""
    plain = simulate(overrides=["duration=0.2"])
    late = simulate(overrides=["duration=0.2", "faults=[!WireBreak {wire: w1, time: 0.15}, "
                               "!MotorFailure {drive: w2, time: 0.15, mode: locked}]"])
    before = plain.time < 0.14
    assert np.array_equal(late.time, plain.time) and before.sum() > 50
    for name in ("aircraft_state", "wire_tension", "drive_state"):
        np.testing.assert_allclose(late[name][before], plain[name][before], rtol=0, atol=1e-9)
    assert np.abs(late["wire_tension"][-1, 0]) < 1e-9 < np.abs(plain["wire_tension"][-1, 0])


# ---- tension-sensor faults: what the balance sees ---------------------------------------

_BALANCE = ["balance.enabled=true", "duration=0.1"]


@pytest.mark.parametrize("overrides, message", [
    (["faults=[!TensionSensorFault {wire: w2}]"],
     r"faults\[0\] \(!TensionSensorFault w2\): the scenario has no tension sensors to "
     r"fault: balance.enabled is false; set balance.enabled: true"),
    (_BALANCE + ["faults=[!TensionSensorFault {wire: w9}]"], r"wire is 'w9'.*\['w1', 'w2'"),
    (_BALANCE + ["faults=[!TensionSensorFault {wire: w2, time: 0.15}]"],
     r"time is 0.15 s, after the run's end at 0.1 s"),
    (["faults=[!WireBreak {wire: w9, time: 0.1}]"],
     r"faults\[0\] \(!WireBreak\): wire is 'w9': the rig .* has no wire of that name; use "
     r"one of \['w1'"),
    (["faults=[!MotorFailure {drive: d3}]"],
     r"faults\[0\] \(!MotorFailure\): drive is 'd3'.*has no drive of that name"),
    (_BALANCE + ["simulator_config.start_time=2.0",
                 "faults=[!TensionSensorFault {wire: w2, time: 0.5, mode: stuck}]"],
     r"time is 0.5 s with mode 'stuck', not after the run's start at 2 s"),
])
def test_a_fault_the_scenario_cannot_have_is_refused_at_load(overrides, message):
    """Refused by load_scenario, naming the fault, before any diagram is built; a scenario
    made in Python meets the same check in build_diagram."""
    from cdpr_drake.sim.diagram import build_diagram
    from cdpr_drake.scenario.scenario import apply_overrides

    with pytest.raises(ScenarioError, match=message):
        load_scenario(overrides=overrides)
    from cdpr_drake.scenario.scenario import Scenario

    unchecked = apply_overrides(Scenario(), overrides, consistency=False)
    with pytest.raises(ScenarioError, match=message):
        build_diagram(unchecked)


@pytest.fixture(scope="module")
def sensor_fault_runs():
    """The same run with the balance's ideal sensors and the desired pose, without and with a
    20 N bias on w2's tension sensor from 0.04 s; and with the default strain gauges and four
    faults chained (stuck w1, drifting w3, dead w5, biased and noisy w2)."""
    ideal = _BALANCE + ["balance.tension_sensor=!IdealTensionSensor {}",
                        "balance.estimator=!DesiredPose {}"]
    plain = simulate(overrides=ideal)
    biased = simulate(overrides=ideal + ["faults=[!TensionSensorFault {wire: w2, time: 0.04, "
                                         "bias: 20.0}]"])
    chained = simulate(overrides=_BALANCE + [
        "faults=[!TensionSensorFault {wire: w1, time: 0.041, mode: stuck}, "
        "!TensionSensorFault {wire: w3, time: 0.04, drift: 100.0}, "
        "!TensionSensorFault {wire: w5, time: 0.06, mode: dead}, "
        "!TensionSensorFault {wire: w2, time: 0.04, bias: 5.0, noise_std: 2.0}]"])
    return plain, biased, chained


def test_a_faulty_tension_sensor_reads_its_mode_and_the_plant_is_untouched(sensor_fault_runs):
    plain, biased, chained = sensor_fault_runs
    # The balance does not act on the loop: the wires carry the same tensions. (The fault
    # switches end integrator steps, so the runs differ at the integrator's accuracy.)
    for run in (biased, chained):
        np.testing.assert_allclose(run["wire_tension"], plain["wire_tension"], rtol=0,
                                   atol=1e-3)
    t, measured, sensor = chained.time, chained["measured_tension"], chained["sensor_tension"]
    error = measured - sensor
    np.testing.assert_array_equal(error[t < 0.04], 0.0)
    np.testing.assert_array_equal(np.delete(error, [0, 1, 2, 4], axis=1), 0.0)
    late = t > 0.041 + 1e-9
    first = np.flatnonzero(late)[0]   # the gauges hold their reading between samples
    np.testing.assert_array_equal(measured[late, 0], sensor[first, 0])
    assert np.ptp(sensor[late, 0]) > 1.0                      # while the true reading moves
    drift = t > 0.04 + 1e-9
    np.testing.assert_allclose(error[drift, 2], 100.0 * (t[drift] - 0.04), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(measured[t > 0.06 + 1e-9, 4], 0.0)
    assert np.all(measured[t < 0.06, 4] > 500.0)
    noise = error[drift, 1] - 5.0
    assert abs(noise.mean()) < 4 * 2.0 / np.sqrt(noise.size) and 1.0 < noise.std() < 3.0
    faults = chained.health.check("faults")
    assert faults.level == "warn" and "TensionSensorFault w5 (dead) at 0.06 s" in faults.message
    assert faults.message.count("TensionSensorFault") == 4


def test_a_tension_sensor_bias_shifts_the_load_estimate_by_minus_b_times_its_column_of_J(
        sensor_fault_runs):
    """W_aero = ... - J t (docs/model.md §14): a bias b on wire i moves the estimate by
    -b J_i, J_i = [u_i; (R a_i) x u_i] by numpy at the pose the estimator used."""
    from cdpr_drake.model.run_series import rotation_matrices

    plain, biased, _ = sensor_fault_runs
    t = biased.time
    shift = biased["estimated_aero_wrench"] - plain["estimated_aero_wrench"]
    # The estimate logged at t_(k+1) is that of t_k; the bias is read from 0.04 s on.
    before, after = t < 0.04 + 1e-9, t > 0.042 + 1e-9
    np.testing.assert_allclose(shift[before & np.isfinite(shift[:, 0])], 0.0, atol=1e-2)
    motion = biased["estimated_motion"][after]
    Rm = rotation_matrices(motion[:, 3:7])
    ra = np.einsum("kij,j->ki", Rm, RIG.attachments[1])
    L = RIG.pulleys[1] - motion[:, :3] - ra
    u = L / np.linalg.norm(L, axis=1)[:, None]
    column = np.hstack([u, np.cross(ra, u)])
    np.testing.assert_allclose(shift[after], -20.0 * column, rtol=0, atol=1e-2)
    assert np.abs(shift[after, :3]).max() > 5.0   # a shift the tolerance cannot hide


def test_simulate_cli_runs_a_tension_sensor_fault_with_the_balance(tmp_path, capsys):
    from cdpr_drake.cli import main

    fault = "faults=[!TensionSensorFault {wire: w2, time: 0.02, mode: dead}]"
    # The run completes; its verdict warns of the active fault, which does not fail a run.
    assert main(["simulate", "--set", "balance.enabled=true", "--set", "duration=0.05",
                 "--set", fault, "--output", str(tmp_path / "run"), "--quiet"]) == 0
    from cdpr_drake.sim.results import Results
    r = Results.load(tmp_path / "run")
    assert np.all(r["measured_tension"][r.time > 0.02 + 1e-9, 1] == 0.0)
    import json
    checks = json.load(open(tmp_path / "run" / "health.json"))["checks"]
    faults = next(c for c in checks if c["name"] == "faults")
    assert "TensionSensorFault w2 (dead) at 0.02 s" in faults["message"]
    # The balance's redundant lengths see it: they no longer fit one pose.
    consistency = next(c for c in checks if c["name"] == "balance_consistency")
    assert consistency["level"] == "warn" and "w2" in consistency["wires"], consistency
    assert consistency["value"] > 1e-3 and consistency["time"] >= 0.02
    capsys.readouterr()
    assert main(["simulate", "--set", "duration=0.05", "--set", fault, "--output",
                 str(tmp_path / "refused")]) == 2
    err = capsys.readouterr().err
    assert "balance.enabled is false; set balance.enabled: true" in err
    assert "Traceback" not in err and not (tmp_path / "refused" / "logs.npz").exists()


def test_a_users_fault_config_may_mean_its_own_thing_by_drive(clean_registry):
    """Only the built-in faults' wire and drive must name one of the rig's: a user's config
    with drive: all is its own validator's to judge, and loads."""
    from dataclasses import dataclass

    import cdpr_drake as cd

    @dataclass
    class AllDrivesSag:
        drive: str = "all"
        time: float = 0.1

    cd.register_block("fault", AllDrivesSag)(lambda config, rig: None)
    s = load_scenario(overrides=["faults=[!AllDrivesSag {drive: all}]"])
    assert s.faults == [AllDrivesSag()]
