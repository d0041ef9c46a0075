"""Composition like Drake's station: the rig and control parts and their ports, a registered
controller reading a rig output, callbacks, unconnected inputs exported, random inputs fed and seeded, and
the start state worked out independently."""

from dataclasses import dataclass

import numpy as np
import pytest
from pydrake.common import RandomDistribution
from pydrake.systems.framework import LeafSystem
from pydrake.systems.primitives import Gain

import cdpr_drake as cd
from cdpr_drake.model.registry import BlockError
from cdpr_drake.scenario.scenario import load_scenario, scenario_from_yaml
from cdpr_drake.systems.reference import JointSpaceReference
from cdpr_drake.systems.tension_optimizer import TensionOptimizer
from cdpr_drake.systems.wires import ElasticWires
from cdpr_drake.model.trajectory import PitchRamp

RIG = cd.load_rig()
M = RIG.num_wires


def _ports(system, kind):
    count = system.num_input_ports() if kind == "in" else system.num_output_ports()
    get = system.get_input_port if kind == "in" else system.get_output_port
    return {get(i).get_name(): get(i).size() for i in range(count)}


def test_the_parts_and_their_ports():
    s = load_scenario()
    rig_part = cd.build_rig(s, RIG)
    assert rig_part.get_name() == "rig"
    assert _ports(rig_part, "in") == {"torque": M}
    assert _ports(rig_part, "out") == {
        "aircraft_state": 13, "aircraft_rpy": 3, "drive_state": 2 * M, "wire_tension": M,
        "wire_length": M, "wire_slack": M, "wire_wrench": 6, "torque_applied": M,
        "torque_saturated": M, "saturated_time": M, "aero_wrench": 6, "gust_velocity": 3}
    control = cd.build_control(s, RIG)
    assert control.get_name() == "control"
    assert _ports(control, "in") == {"drive_state": 2 * M}
    assert _ports(control, "out") == {
        "torque": M, "desired_motion": 19, "desired_rpy": 3, "joint_reference": 3 * M,
        "desired_tension": M, "tension_status": 4 + M - 6, "desired_wire_length": M}
    s.tension.include_wind_estimate = True
    assert _ports(cd.build_control(s, RIG), "in") == {"wind_estimate": 6, "drive_state": 2 * M}
    built = cd.build_diagram(s)
    assert built.diagram.num_input_ports() == 0
    # The estimate is the wind block's wrench: the same value at the parts' ports.
    context = built.diagram.CreateDefaultContext()
    built.set_initial_conditions(context)
    control_part = built.systems["control"]
    np.testing.assert_array_equal(
        control_part.GetInputPort("wind_estimate").Eval(
            control_part.GetMyContextFromRoot(context)),
        built.diagram.GetOutputPort("aero_wrench").Eval(context))


def test_the_start_state_is_the_trajectory_pose_with_pre_stretched_wires():
    """Worked out with the blocks alone: the body at the ramp's pose and twist at t0, the
    tension block's solution there, theta_d of the joint reference for those tensions."""
    s = load_scenario()
    s.simulator_config.start_time = 0.3
    built = cd.build_diagram(s)
    context = built.diagram.CreateDefaultContext()
    context.SetTime(0.3)
    built.set_initial_conditions(context)
    ramp = PitchRamp(RIG.home_position)
    sample = ramp(0.3)
    optimizer = TensionOptimizer(RIG, s.tension)
    octx = optimizer.CreateDefaultContext()
    octx.SetTime(0.3)
    optimizer.GetInputPort("desired_motion").FixValue(octx, sample.motion_vector())
    optimizer.initialize_state(octx)
    T_d = optimizer.GetOutputPort("desired_tension").Eval(octx)
    reference = JointSpaceReference(RIG, period=s.reference_period)
    rctx = reference.CreateDefaultContext()
    rctx.SetTime(0.3)
    reference.GetInputPort("desired_motion").FixValue(rctx, sample.motion_vector())
    reference.GetInputPort("desired_tension").FixValue(rctx, T_d)
    reference.initialize_state(rctx)
    ref = reference.GetOutputPort("joint_reference").Eval(rctx)
    beta = np.pi / 30 - np.pi / 45 * 0.3
    x_aircraft = np.concatenate([RIG.home_position, [np.cos(beta / 2), 0, np.sin(beta / 2), 0],
                                 [0, 0, 0, 0, -np.pi / 45, 0]])
    x = built.diagram.GetOutputPort("aircraft_state").Eval(context)
    np.testing.assert_allclose(x, x_aircraft, atol=1e-12, rtol=0)
    drives = built.systems["drives"].GetMyContextFromRoot(context)
    np.testing.assert_allclose(drives.get_continuous_state_vector().CopyToVector(),
                               np.concatenate([ref[:2 * M], np.zeros(M)]), atol=1e-12, rtol=0)
    # ... so the wires carry the desired tensions.
    wires = ElasticWires(RIG)
    wctx = wires.CreateDefaultContext()
    wires.GetInputPort("aircraft_state").FixValue(wctx, x_aircraft)
    wires.GetInputPort("drive_state").FixValue(wctx, ref[:2 * M])
    np.testing.assert_allclose(wires.GetOutputPort("wire_tension").Eval(wctx), T_d, rtol=1e-9)


class _HoldTension(LeafSystem):
    """A user's controller: tau = r t_hold (the drives hold a fixed tension), reading the
    rig's aircraft_state through an input named like the rig output."""

    def __init__(self, rig, tension=12.0):
        super().__init__()
        self._tau = np.asarray(rig.r, float) * tension
        self.DeclareVectorInputPort("drive_state", 2 * rig.num_wires)
        self._state = self.DeclareVectorInputPort("aircraft_state", 13)
        self.DeclareVectorOutputPort("torque", rig.num_wires, self._calc)

    def _calc(self, context, output):
        self._state.Eval(context)  # the rig output reaches the controller
        output.SetFromVector(self._tau)


@dataclass
class HoldTensionConfig:
    tension: float = 12.0


def test_a_controller_reading_a_rig_output_is_connected_to_it(clean_registry):
    cd.register_block("controller", HoldTensionConfig)(
        lambda config, rig: _HoldTension(rig, config.tension))
    s = load_scenario(overrides=["duration=0.01", "controller=!HoldTensionConfig {}"])
    built = cd.build_diagram(s)
    assert built.diagram.num_input_ports() == 0  # drive_state and aircraft_state connected
    assert "aircraft_state" in _ports(built.systems["control"], "in")
    from cdpr_drake.sim.simulate import run_diagram

    r = run_diagram(built)
    np.testing.assert_allclose(r["torque_command"], np.tile(RIG.r * 12.0, (len(r.time), 1)))
    with pytest.raises(BlockError, match=r"controller block !HoldTensionConfig.*no output "
                                         r"port 'torque'"):
        cd.register_block("controller", HoldTensionConfig)(lambda config, rig: Gain(1.0, 3))
        cd.build_diagram(s)


def test_callbacks_add_blocks_and_unconnected_inputs_are_exported():
    added = {}

    def add_sensor(builder, parts):
        assert parts.systems["aircraft"] is parts.rig.GetSubsystemByName("aircraft")
        assert parts.scenario.name == "paper_section6_stiffness" and parts.rig_model.num_wires == M
        gain = builder.AddNamedSystem("height_gain", Gain(2.0, 13))
        builder.Connect(parts.rig.GetOutputPort("aircraft_state"), gain.get_input_port())
        builder.ExportOutput(gain.get_output_port(), "doubled_state")
        added["spare"] = builder.AddNamedSystem("spare", Gain(1.0, 2))

    built = cd.build_diagram(load_scenario(), callbacks=[add_sensor])
    d = built.diagram
    assert _ports(d, "in") == {"u0": 2}  # the spare gain's input, exported under its name
    context = d.CreateDefaultContext()
    built.set_initial_conditions(context)
    np.testing.assert_array_equal(d.GetOutputPort("doubled_state").Eval(context),
                                  2 * d.GetOutputPort("aircraft_state").Eval(context))


def test_inputs_outside_the_contract_are_exported_or_connected_by_name(clean_registry):
    @dataclass
    class ExtraInputsConfig:
        pass

    class Extra(LeafSystem):
        def __init__(self, rig):
            super().__init__()
            m = rig.num_wires
            self.DeclareVectorInputPort("drive_state", 2 * m)
            self.DeclareVectorInputPort("wire_tension", m)  # a rig output: connected
            self.DeclareVectorInputPort("feedforward_trim", m)  # exported from the top
            self.DeclareVectorOutputPort("torque", m, lambda c, o: o.SetFromVector(np.zeros(m)))

    cd.register_block("controller", ExtraInputsConfig)(lambda config, rig: Extra(rig))
    s = scenario_from_yaml("controller: !ExtraInputsConfig {}\n")
    built = cd.build_diagram(s)
    assert _ports(built.diagram, "in") == {"controller_feedforward_trim": M}
    controller = built.systems["controller"]
    context = built.diagram.CreateDefaultContext()
    built.set_initial_conditions(context)
    np.testing.assert_array_equal(
        controller.GetInputPort("wire_tension").Eval(controller.GetMyContextFromRoot(context)),
        built.diagram.GetOutputPort("wire_tension").Eval(context))


def _random_wind(periodic=True):
    class RandomWind(LeafSystem):
        """aero_wrench = [0, 0, n, 0, 0, 0] with n a held uniform sample (a random input)."""

        def __init__(self):
            super().__init__()
            self._noise = self.DeclareVectorInputPort("gust_noise", 1,
                                                      RandomDistribution.kUniform)
            self._held = self.DeclareDiscreteState(1)
            if periodic:
                self.DeclarePeriodicDiscreteUpdateEvent(0.005, 0.0, self._update)
            self.DeclareVectorOutputPort(
                "aero_wrench", 6, lambda c, o: o.SetFromVector(
                    [0, 0, c.get_discrete_state(self._held).get_value()[0], 0, 0, 0]))

        def _update(self, context, state):
            state.get_mutable_vector().SetFromVector(self._noise.Eval(context))

    return RandomWind()


def test_random_inputs_of_a_user_wind_are_fed_and_seeded(clean_registry):
    @dataclass
    class RandomWindConfig:
        pass

    @dataclass
    class UnsampledRandomWind:
        pass

    cd.register_block("wind", RandomWindConfig)(lambda config, rig: _random_wind())
    cd.register_block("wind", UnsampledRandomWind)(lambda config, rig: _random_wind(False))
    runs = {}
    for seed in (1, 1, 2):
        s = scenario_from_yaml(f"wind: !RandomWindConfig {{}}\nrandom_seed: {seed}\n"
                               f"duration: 0.05\n")
        built = cd.build_diagram(s)
        assert [r.get_name() for r in built.random_sources] == ["gust_noise_source"]
        assert built.systems["gust_noise_source"].get_output_port().size() == 1
        from cdpr_drake.sim.simulate import run_diagram

        runs.setdefault(seed, []).append(run_diagram(built).column("aero_wrench", "fz"))
    a, b = runs[1]
    np.testing.assert_array_equal(a, b)
    assert np.all((a[3:] >= 0) & (a[3:] <= 1)) and np.ptp(a) > 0.1  # uniform samples
    assert np.max(np.abs(a - runs[2][0])) > 0.1
    with pytest.raises(BlockError, match=r"wind block !UnsampledRandomWind: it declares a random "
                                         r"input port but no unique periodic"):
        cd.build_diagram(scenario_from_yaml("wind: !UnsampledRandomWind {}\n"))


def test_the_built_in_turbulence_is_fed_like_any_random_input():
    s = scenario_from_yaml("wind: !QuasiSteadyWind {turbulence: {std: [1.5, 0, 1.5]}}\n")
    built = cd.build_diagram(s)
    source = built.systems["turbulence_noise_source"]
    assert built.random_sources == [source]
    assert source.get_output_port().size() == 3
