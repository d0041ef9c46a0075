"""build_diagram: names, exported ports, block swapping by YAML tag (drawings: test_graphviz.py)."""

import numpy as np
import pytest

from cdpr_drake.sim.diagram import build_diagram
from cdpr_drake.scenario.scenario import (
    PdConfig, ScenarioError,
    load_scenario, scenario_from_yaml)
from cdpr_drake.sim.simulate import run_diagram, simulate
from cdpr_drake.systems.controller import PdController, PdFeedforwardController

PARTS = {"rig": {"drives", "wires", "aircraft", "wind", "drive_state_split", "wire_forces_split",
                 "torque_split"},
         "control": {"desired_trajectory", "tension_optimizer", "joint_reference", "controller"}}
EXPORTED = ["aircraft_state", "aircraft_rpy", "drive_state", "wire_tension", "desired_tension",
            "torque", "aero_wrench", "desired_motion"]


def test_diagram_has_stable_names_and_exported_ports():
    built = build_diagram(load_scenario())
    d = built.diagram
    assert d.get_name() == "wind_tunnel"
    # Dense logging (the default): the log multiplexer is sampled from a simulator monitor;
    # periodic logging adds Drake's VectorLogSink "log".
    assert {s.get_name() for s in d.GetSystems()} == {"rig", "control", "log_mux"}
    periodic = build_diagram(load_scenario(overrides=["log_mode=periodic"])).diagram
    assert {s.get_name() for s in periodic.GetSystems()} == {"rig", "control", "log_mux", "log"}
    for part, blocks in PARTS.items():
        assert {s.get_name() for s in built.systems[part].GetSystems()} == blocks
        for name in blocks:
            assert built.systems[name] is built.systems[part].GetSubsystemByName(name)
    assert [d.get_output_port(i).get_name() for i in range(d.num_output_ports())] == EXPORTED
    assert d.num_input_ports() == 0
    sizes = {n: d.GetOutputPort(n).size() for n in EXPORTED}
    assert sizes == {"aircraft_state": 13, "aircraft_rpy": 3, "drive_state": 16, "wire_tension": 8,
                     "desired_tension": 8, "torque": 8, "aero_wrench": 6, "desired_motion": 19}
    # Continuous state: aircraft 13 + drives 24 (theta, theta_dot, saturated time); the
    # tension block's state is discrete.
    context = d.CreateDefaultContext()
    assert context.num_continuous_states() == 13 + 3 * 8
    assert built.aircraft is built.systems["aircraft"]


def test_initial_conditions_are_consistent():
    """At t = 0 the wires carry exactly the desired tensions and the drives sit at theta_d."""
    built = build_diagram(load_scenario())
    d = built.diagram
    context = d.CreateDefaultContext()
    built.set_initial_conditions(context)
    T = d.GetOutputPort("wire_tension").Eval(context)
    T_d = d.GetOutputPort("desired_tension").Eval(context)
    np.testing.assert_allclose(T, T_d, rtol=1e-9)
    x = d.GetOutputPort("aircraft_state").Eval(context)
    np.testing.assert_allclose(x[:3], built.rig.home_position, atol=1e-15)
    # The body starts with the ramp's pitch rate.
    np.testing.assert_allclose(x[10:13], [0, -np.pi / 45, 0], atol=1e-15)
    # Drive torques balance the wires: the PD error terms are zero at the start.
    ref = built.joint_reference.GetOutputPort("joint_reference").Eval(
        built.joint_reference.GetMyContextFromRoot(context))
    np.testing.assert_allclose(d.GetOutputPort("drive_state").Eval(context), ref[:16], atol=1e-12)


@pytest.mark.parametrize("tag, kind", [
    ("!StiffnessCriterion {}", "stiffness"),
    ("!MinTensionCriterion {}", "min_tension"),
    ("!PaperCriterion {}", "paper"),
    ("!PolygonCriterion {}", "polygon"),
])
def test_every_tension_criterion_through_one_yaml_tag(tag, kind):
    s = scenario_from_yaml(f"duration: 0.05\ntension:\n  criterion: {tag}\n")
    r = simulate(s)
    assert r.time[-1] == pytest.approx(0.05)
    assert np.all(r.column("tension_status", "feasible") == 1)
    T = r["desired_tension"]
    if kind == "min_tension":
        assert T.max() < 100  # the baseline keeps tensions low
    else:
        # All stiffness methods find the same optimum (to the solvers' tolerances).
        ref = simulate(scenario_from_yaml("duration: 0.05\n"))
        np.testing.assert_allclose(T, ref["desired_tension"], rtol=1e-6, atol=1e-6)


def test_controller_swapped_by_yaml_tag():
    s = scenario_from_yaml("controller: !PdConfig {}\n")
    assert isinstance(s.controller, PdConfig)
    built = build_diagram(s)
    assert isinstance(built.controller, PdController)
    assert isinstance(build_diagram(load_scenario()).controller, PdFeedforwardController)
    # Without feed-forward the PD servo alone must hold the weight and tensions: it tracks
    # worse (the error is what drives the torque), a check that the block really changed.
    s.duration = 0.2
    r_pd = simulate(s)
    s_ff = load_scenario()
    s_ff.duration = 0.2
    r_ff = simulate(s_ff)
    err = lambda r: np.max(np.abs(r["drive_state"][:, :8] - r["joint_reference"][:, :8]))
    assert err(r_pd) > 10 * err(r_ff)


def test_sampled_servo_at_1khz_runs_and_100hz_is_refused():
    s = scenario_from_yaml("duration: 0.1\ncontroller: !PdFeedforwardConfig {servo_period: 0.001}\n")
    r = simulate(s)
    assert np.max(np.abs(r.column("aircraft_rpy", "pitch") - r.column("desired_rpy", "pitch"))) < 1e-3
    s.controller.servo_period = 0.01
    with pytest.raises(ValueError, match=r"docs/model.md §9.4"):
        build_diagram(s)


def test_unknown_yaml_key_names_the_field():
    with pytest.raises(ScenarioError, match="durration"):
        scenario_from_yaml("durration: 1.0\n")


def test_initial_conditions_set_the_rigs_plant_even_if_the_control_part_has_an_aircraft():
    """A control part of an analysis's own (closed around the rig with connect_parts) holding
    its own block named "aircraft" (a predictor, say) must not receive the start state meant
    for the rig's plant."""
    from pydrake.systems.framework import DiagramBuilder

    from cdpr_drake import load_rig
    from cdpr_drake.sim.diagram import build_control, build_rig, closed_loop, connect_parts
    from cdpr_drake.systems.aircraft import AircraftPlant

    def control_with_a_predictor(scenario, rig):
        builder = DiagramBuilder()
        inner = builder.AddNamedSystem("inner", build_control(scenario, rig))
        predictor = builder.AddNamedSystem("aircraft", AircraftPlant(rig))
        for port in ("wire_wrench", "aero_wrench"):
            builder.ExportInput(predictor.GetInputPort(port), f"predictor_{port}")
        for i in range(inner.num_input_ports()):
            builder.ExportInput(inner.get_input_port(i), inner.get_input_port(i).get_name())
        for i in range(inner.num_output_ports()):
            builder.ExportOutput(inner.get_output_port(i), inner.get_output_port(i).get_name())
        return builder.Build()

    scenario = load_scenario()
    rig = scenario.load_rig()
    builder = DiagramBuilder()
    control = builder.AddNamedSystem("control", control_with_a_predictor(scenario, rig))
    rig_part = builder.AddNamedSystem("rig", build_rig(scenario, rig))
    connect_parts(builder, control, rig_part)
    for port in ("wire_wrench", "aero_wrench"):
        builder.ExportInput(control.GetInputPort(f"predictor_{port}"), port)
    built = closed_loop(builder.Build(), scenario, rig)
    ctx = built.diagram.CreateDefaultContext()
    built.set_initial_conditions(ctx)
    plant = built.systems["rig"].GetSubsystemByName("aircraft")
    assert built.systems["aircraft"] is plant
    q = plant.GetMyContextFromRoot(ctx).get_continuous_state_vector().CopyToVector()[3:7]
    half = 0.5 * scenario.trajectory.beta_start
    np.testing.assert_allclose(q, [np.cos(half), 0.0, np.sin(half), 0.0], atol=1e-12)
    assert load_rig().num_wires == 8


def test_initial_conditions_give_a_sampled_servo_the_torque_of_the_start():
    """Without Simulator.Initialize: the held torque of a 1 kHz servo is the control law at
    the drives' start state (the servo's initialization event runs after the drives are set)."""
    scenario = scenario_from_yaml("controller: !PdFeedforwardConfig {servo_period: 0.001}")
    built = build_diagram(scenario, log=False)
    ctx = built.diagram.CreateDefaultContext()
    built.set_initial_conditions(ctx)
    servo = built.systems["controller"]
    sctx = servo.GetMyContextFromRoot(ctx)
    held = servo.GetOutputPort("torque").Eval(sctx)
    law = servo.torque(servo.GetInputPort("joint_reference").Eval(sctx),
                       servo.GetInputPort("desired_tension").Eval(sctx),
                       servo.GetInputPort("drive_state").Eval(sctx))
    np.testing.assert_allclose(held, law, rtol=1e-12, atol=1e-12)
    assert np.abs(held).max() > 1.0   # it holds the tension (not a torque of zero)


def test_a_random_source_added_elsewhere_does_not_change_the_turbulence():
    """A noise source a callback adds must not change the turbulence of the same
    random_seed."""
    from pydrake.common import RandomDistribution
    from pydrake.systems.primitives import RandomSource

    scenario = scenario_from_yaml("duration: 0.05\nwind: !QuasiSteadyWind {turbulence: "
                                  "{std: [1.0, 0.5, 0.5]}}")

    def add_noise(builder, parts):
        noise = builder.AddNamedSystem("sensor_noise",
                                       RandomSource(RandomDistribution.kGaussian, 2, 0.01))
        parts.logged["sensor_noise"] = noise.get_output_port()

    plain = simulate(scenario)
    built = build_diagram(scenario, callbacks=[add_noise])
    with_noise = run_diagram(built)
    assert any(source.get_name() == "sensor_noise" for source in built.random_sources)
    assert np.abs(with_noise["sensor_noise"]).max() > 0
    assert np.abs(plain["gust_velocity"]).max() > 0.1
    np.testing.assert_array_equal(plain["gust_velocity"], with_noise["gust_velocity"])


def test_every_random_source_is_named_after_the_input_it_feeds_in_every_build():
    """A source's seed mixes in its path name, so the names must be the same in every build of
    a scenario, whatever else the process has built: never Drake's default name, which holds
    the source's address. Turbulence, a sensor fault's noise, and two noisy balance sensors."""
    from cdpr_drake.sim.random_inputs import source_seed

    scenario = scenario_from_yaml("""
duration: 0.05
wind: !QuasiSteadyWind {turbulence: {std: [1.0, 0.5, 0.5]}}
balance:
  enabled: true
  estimator: !ForwardKinematicsPose {acceleration: accelerometer}
faults:
- !TensionSensorFault {wire: w2, time: 0.01, noise_std: 0.5}
""")
    names = []
    for _ in range(4):
        built = build_diagram(scenario)
        names.append(sorted(s.GetSystemPathname() for s in built.random_sources))
        garbage = [build_diagram(scenario) for _ in range(2)]    # other wrappers come and go
        del garbage
    assert names[0] == [
        "::wind_tunnel::balance::accelerometer_acceleration_noise_source",
        "::wind_tunnel::balance::tension_sensor_tension_noise_source",
        "::wind_tunnel::rig::fault_1_tension_fault_noise_source",
        "::wind_tunnel::rig::turbulence_noise_source"], names[0]
    assert all(n == names[0] for n in names)
    seeds = {source_seed(scenario.random_seed, s) for s in built.random_sources}
    assert len(seeds) == 4
