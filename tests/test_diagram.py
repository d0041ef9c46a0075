"""build_diagram: names, exported ports, block swapping by YAML tag, committed diagrams."""

import os

import numpy as np
import pytest

from cdpr_drake.diagram import build_diagram
from cdpr_drake.graphviz import EXAMPLE_DIAGRAMS, diagram_dot, stable_dot
from cdpr_drake.scenario import (
    PdConfig, ScenarioError,
    load_scenario, scenario_from_yaml)
from cdpr_drake.simulate import simulate
from cdpr_drake.systems.controller import PdController, PdFeedforwardController

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

PARTS = {"rig": {"drives", "wires", "aircraft", "wind", "drive_state_split", "wire_forces_split"},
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


@pytest.mark.parametrize("name", sorted(EXAMPLE_DIAGRAMS))
def test_committed_diagrams_are_fresh(name):
    path = os.path.join(REPO, "diagrams", f"{name}.dot")
    with open(path) as f:
        committed = f.read()
    assert committed == diagram_dot(EXAMPLE_DIAGRAMS[name]()), (
        f"{path} is stale: run `make diagrams` and commit the result")
    assert os.path.getsize(os.path.join(REPO, "diagrams", f"{name}.svg")) > 1000


def test_stable_dot_renumbers_ids_and_sorts_edges():
    a = "digraph _41 {\nsubgraph cluster41diagram {\ns7 [x]\ns9 [y]\n}\ns9:y0:e -> s7:u0:w\ns7:y0:e -> s9:u0:w\n}"
    b = "digraph _3 {\nsubgraph cluster3diagram {\ns1 [x]\ns2 [y]\n}\ns1:y0:e -> s2:u0:w\ns2:y0:e -> s1:u0:w\n}"
    assert stable_dot(a) == stable_dot(b)
    assert stable_dot(a).startswith("digraph _0 {\nsubgraph cluster0diagram {\ns1 [x]")
