"""The block registry: registration rules, the schema it builds for the scenario's slot
fields, and the contract checks that name the slot, the tag and the port."""

import dataclasses
import re
import typing
from dataclasses import dataclass

import numpy as np
import pytest
from pydrake.systems.framework import LeafSystem

import cdpr_drake as cd
from cdpr_drake.model import registry as blocks
from cdpr_drake.model.registry import BlockConfig, BlockError, build_block, schema
from cdpr_drake.scenario.balance_config import BalanceConfig
from cdpr_drake.scenario.scenario import (
    MinTensionCriterion, PdConfig, PdFeedforwardConfig, Scenario, ScenarioError,
    StiffnessCriterion, TensionOptimizerConfig, scenario_from_yaml, scenario_to_yaml)
from cdpr_drake.model.tension import TensionResult, make_tension_solver
from cdpr_drake.systems.sensors import Accelerometer, QuantizedEncoder, StrainGaugeSensor

RIG = cd.load_rig()
M = RIG.num_wires


class _Ports(LeafSystem):
    """A system with the given vector ports (name -> size); outputs are zero."""

    def __init__(self, inputs=(), outputs=()):
        super().__init__()
        for name, size in inputs:
            self.DeclareVectorInputPort(name, size)
        for name, size in outputs:
            self.DeclareVectorOutputPort(name, size,
                                         lambda context, out: out.SetFromVector(
                                             np.zeros(out.size())),
                                         prerequisites_of_calc={self.nothing_ticket()})


def _field_type(owner, name):
    return next(f.type for f in dataclasses.fields(owner) if f.name == name)


def test_built_in_blocks_are_registered_defaults_first():
    assert list(blocks.registered_configs("controller")) == ["PdFeedforwardConfig", "PdConfig"]
    assert list(blocks.registered_configs("wind")) == ["QuasiSteadyWind", "ConstantWind",
                                                       "ReplayWind"]
    assert list(blocks.registered_configs("trajectory")) == [
        "PitchRampTrajectory", "SplineTrajectory", "PitchPause", "ForcedOscillation"]
    assert list(blocks.registered_configs("criterion")) == [
        "StiffnessCriterion", "MinTensionCriterion", "PaperCriterion", "PolygonCriterion"]
    # The schema's fields are the Unions of the registry, the field's default first (pydrake's
    # loader reads an untagged mapping into the first member).
    assert typing.get_args(_field_type(schema(Scenario), "controller")) == (PdFeedforwardConfig,
                                                                            PdConfig)
    tension = _field_type(schema(Scenario), "tension")
    assert typing.get_args(_field_type(tension, "criterion"))[0] is StiffnessCriterion


def test_each_slot_field_names_its_default_and_the_dataclasses_are_never_changed(
        clean_registry):
    balance = schema(BalanceConfig)
    for name, default in (("tension_sensor", StrainGaugeSensor), ("encoder", QuantizedEncoder),
                          ("accelerometer", Accelerometer)):
        assert type(getattr(BalanceConfig(), name)) is default
        assert typing.get_args(_field_type(balance, name))[0] is default
    assert type(Scenario().controller) is PdFeedforwardConfig
    assert type(TensionOptimizerConfig().criterion) is StiffnessCriterion
    # The dataclasses keep their own annotation; only the schema follows the registry.
    assert _field_type(Scenario, "controller") is BlockConfig
    assert _field_type(TensionOptimizerConfig, "criterion") is BlockConfig
    assert schema(TensionOptimizerConfig) is not TensionOptimizerConfig
    assert schema(PdConfig) is PdConfig  # no slot fields: itself
    with pytest.raises(BlockError, match="default of a controller field"):
        blocks.unregister_block("controller", PdFeedforwardConfig)
    # A registered block that is no field's default can go (clean_registry brings it back).
    blocks.unregister_block("criterion", MinTensionCriterion)
    assert MinTensionCriterion not in typing.get_args(
        _field_type(_field_type(schema(Scenario), "tension"), "criterion"))


def test_registering_adds_the_tag_to_the_scenario_field_and_the_yaml(clean_registry):
    @dataclass
    class RegistryTestConfig:
        gain: float = 2.0

    @cd.register_block("controller", RegistryTestConfig)
    def build(config, rig):
        return _Ports([("drive_state", 2 * M)], [("torque", M)])

    args = typing.get_args(_field_type(schema(Scenario), "controller"))
    assert args == (PdFeedforwardConfig, PdConfig, RegistryTestConfig)
    assert typing.get_type_hints(schema(Scenario))["controller"] == typing.Union[args]
    s = scenario_from_yaml("controller: !RegistryTestConfig {gain: 3.5}\n")
    assert type(s.controller) is RegistryTestConfig and s.controller.gain == 3.5
    assert "controller: !RegistryTestConfig\n  gain: 3.5\n" in scenario_to_yaml(s)
    assert build_block("controller", s.controller, RIG).GetOutputPort("torque").size() == M
    blocks.unregister_block("controller", RegistryTestConfig)
    assert typing.get_args(_field_type(schema(Scenario), "controller")) == (PdFeedforwardConfig,
                                                                            PdConfig)
    with pytest.raises(ScenarioError, match="controller"):
        scenario_from_yaml("controller: !RegistryTestConfig {}\n")


def test_a_duplicate_tag_is_refused_naming_the_first_registration(clean_registry):
    PdConfigClash = dataclasses.make_dataclass("PdConfig", [("kp", float, 1.0)])
    with pytest.raises(BlockError, match=r"!PdConfig is already registered for the controller "
                                         r"slot by cdpr_drake\.systems\.controller\.PdConfig"):
        cd.register_block("controller", PdConfigClash)
    # The same class again is no clash (a module imported twice registers once).
    cd.register_block("controller", PdConfig)(blocks.registration_for(
        "controller", PdConfig()).build)
    assert blocks.registered_configs("controller")["PdConfig"] is PdConfig


@pytest.mark.parametrize("config_type, message", [
    (int, "must be a dataclass"),
    (dataclasses.make_dataclass("NoDefaults", [("x", float)]), "constructible with no "
                                                               "arguments"),
    (dataclasses.make_dataclass("BadField", [("x", set, dataclasses.field(default_factory=set))]),
     "readable from YAML"),
])
def test_bad_config_types_are_refused(config_type, message, clean_registry):
    with pytest.raises(BlockError, match=message):
        cd.register_block("controller", config_type)


@pytest.mark.parametrize("annotation, fix", [
    (list, "write `list[float]`"), (dict, "write `dict[str, float]`"),
    (typing.Optional[list], "write `list[float]`"), (dict[str, list], "write `list[float]`"),
])
def test_a_bare_list_or_dict_field_is_refused_with_the_annotation_to_write(annotation, fix,
                                                                          clean_registry):
    config = dataclasses.make_dataclass("BareGains", [
        ("kp", annotation, dataclasses.field(default_factory=lambda: None))])
    pattern = r"field 'kp' is annotated bare .*; " + re.escape(fix)
    with pytest.raises(BlockError, match=pattern) as info:
        cd.register_block("controller", config)
    assert "Drake" not in str(info.value) and "<class" not in str(info.value)
    typed = dataclasses.make_dataclass("TypedGains", [
        ("kp", list[float], dataclasses.field(default_factory=lambda: [1.0, 2.0]))])
    cd.register_block("controller", typed)(lambda c, rig: _Ports([], [("torque", M)]))
    assert scenario_from_yaml("controller: !TypedGains {kp: [3, 4]}").controller.kp == [3, 4]


def test_an_unknown_slot_lists_the_slots():
    with pytest.raises(BlockError, match=r"no block slot 'sensorr'.*'controller', 'wind'"):
        cd.register_block("sensorr", PdConfig)


def test_an_unregistered_config_names_the_slot_and_the_known_tags():
    @dataclass
    class Unregistered:
        pass

    with pytest.raises(BlockError, match=r"registered controller block\. Registered: "
                                         r"!PdFeedforwardConfig, !PdConfig"):
        build_block("controller", Unregistered(), RIG)


def _register_controller(system_factory):
    @dataclass
    class ContractTestConfig:
        pass

    cd.register_block("controller", ContractTestConfig)(lambda config, rig: system_factory())
    return ContractTestConfig()


@pytest.mark.parametrize("factory, pattern", [
    (lambda: _Ports([("drive_state", 2 * M)], [("tau", M)]),
     r"controller block !ContractTestConfig .*has no output port 'torque' \(its output ports: "
     r"\['tau'\]\)"),
    (lambda: _Ports([], [("torque", 3)]),
     r"output port 'torque' has size 3; it must have size m = 8 for this rig \(8 wires\)"),
    (lambda: _Ports([("joint_reference", 5)], [("torque", M)]),
     r"input port 'joint_reference' has size 5; it must have size 3m = 24"),
    (lambda: 42, r"returned a int \(42\), not a Drake System"),
])
def test_controller_contract_violations_name_the_port(factory, pattern, clean_registry):
    config = _register_controller(factory)
    with pytest.raises(BlockError, match=pattern) as info:
        build_block("controller", config, RIG)
    assert "The controller contract: " in str(info.value)
    # ... also when the whole diagram is built from a scenario.
    s = Scenario()
    s.controller = config
    with pytest.raises(BlockError, match="!ContractTestConfig"):
        cd.build_diagram(s)


def test_undeclared_contract_inputs_are_allowed(clean_registry):
    config = _register_controller(lambda: _Ports([], [("torque", M)]))
    assert build_block("controller", config, RIG).num_input_ports() == 0


def test_wind_and_trajectory_contracts(clean_registry):
    @dataclass
    class NoWrenchWind:
        pass

    @dataclass
    class NotATrajectory:
        pass

    @dataclass
    class BadPoses:
        pass

    cd.register_block("wind", NoWrenchWind)(lambda c, rig: _Ports([], [("aero_wrench", 3)]))
    cd.register_block("trajectory", NotATrajectory)(lambda c, rig: [1, 2, 3])
    cd.register_block("trajectory", BadPoses)(lambda c, rig: (lambda t: "not a pose"))
    with pytest.raises(BlockError, match=r"wind block !NoWrenchWind.*'aero_wrench' has size 3; "
                                         r"it must have size 6"):
        build_block("wind", NoWrenchWind(), RIG)
    with pytest.raises(BlockError, match=r"trajectory block !NotATrajectory.*returned a list.*"
                                         r"neither a Drake System nor a pose trajectory"):
        build_block("trajectory", NotATrajectory(), RIG)
    with pytest.raises(BlockError, match=r"trajectory block !BadPoses.*failed at t = 0 s"):
        build_block("trajectory", BadPoses(), RIG)


def test_a_pose_trajectory_is_wrapped_in_a_trajectory_source():
    from cdpr_drake.systems.reference import DesiredTrajectorySource, PitchRampTrajectory

    source = build_block("trajectory", PitchRampTrajectory(), RIG)
    assert isinstance(source, DesiredTrajectorySource)
    context = source.CreateDefaultContext()
    context.SetTime(1.5)
    beta = np.pi / 30 - np.pi / 45 * 1.5
    np.testing.assert_allclose(source.GetOutputPort("desired_motion").Eval(context)[3:7],
                               [np.cos(beta / 2), 0, np.sin(beta / 2), 0], atol=1e-15)


class _Solver:
    def __init__(self, m, result):
        self.m, self._result = m, result

    def solve(self, geometry, F, eta, phi, N=None, previous_tensions=None):
        return self._result


def test_criterion_contract(clean_registry):
    @dataclass
    class WrongM:
        pass

    @dataclass
    class NoResult:
        pass

    @dataclass
    class ShortTensions:
        pass

    inner = make_tension_solver(RIG, MinTensionCriterion())
    good = inner.solve(cd.wire_geometry(RIG, RIG.home_position, np.eye(3)),
                       np.array([0, 0, -10.0, 0, 0, 0]), np.full(M, 10.0), np.full(M, 1200.0))
    cd.register_block("criterion", WrongM)(lambda c, rig: _Solver(6, good))
    cd.register_block("criterion", NoResult)(lambda c, rig: _Solver(M, {"tensions": 1}))
    cd.register_block("criterion", ShortTensions)(
        lambda c, rig: _Solver(M, dataclasses.replace(good, tensions=np.zeros(3))))
    with pytest.raises(BlockError, match=r"criterion block !WrongM.*m is 6; it must be the "
                                         r"rig's number of wires, 8"):
        build_block("criterion", WrongM(), RIG)
    args = (None, None, None, None, None, None)
    with pytest.raises(BlockError, match=r"!NoResult.*without \['tensions', 'feasible'"):
        build_block("criterion", NoResult(), RIG)._solve_trusted(*args)
    with pytest.raises(BlockError, match=r"!ShortTensions.*shape \(3,\); they must be \(8,\)"):
        build_block("criterion", ShortTensions(), RIG)._solve_trusted(*args)
    assert isinstance(good, TensionResult)
    # The built-in solvers are used as they are (no wrapper on the 100 Hz path).
    assert type(build_block("criterion", StiffnessCriterion(), RIG)).__name__ == "StiffnessLp"


def test_validate_hooks_run_when_a_scenario_loads(clean_registry):
    @dataclass
    class CheckedConfig:
        limit: float = 1.0

    def validate(config):
        if config.limit <= 0:
            raise ValueError(f"limit is {config.limit}; give a positive limit")

    cd.register_block("controller", CheckedConfig, validate=validate)(
        lambda c, rig: _Ports([], [("torque", M)]))
    assert scenario_from_yaml("controller: !CheckedConfig {limit: 2.0}").controller.limit == 2.0
    with pytest.raises(ScenarioError, match=r"controller \(!CheckedConfig\): limit is -1\.0"):
        scenario_from_yaml("controller: !CheckedConfig {limit: -1.0}")


def test_registry_errors_that_point_to_the_fix():
    """String annotations (from __future__ import annotations), a contract input misspelt,
    and pickling a scenario whose block a worker could not import: each is refused with the
    fix in the message."""
    import dataclasses
    import pickle

    import numpy as np
    from pydrake.systems.framework import LeafSystem

    import cdpr_drake as cd
    from cdpr_drake.model.registry import BlockError, build_block, register_block, unregister_block
    from cdpr_drake.scenario.scenario import load_scenario

    @dataclasses.dataclass
    class StringTyped:
        gain: "float" = 1.0

    with pytest.raises(BlockError, match="from __future__ import annotations"):
        register_block("controller", StringTyped)

    @dataclasses.dataclass
    class ScriptPd:
        gain: float = 1.0

    class Misspelt(LeafSystem):
        def __init__(self, m):
            super().__init__()
            self.DeclareVectorInputPort("joint_reference", 3 * m)
            self.DeclareVectorInputPort("drive_states", 2 * m)
            self.DeclareVectorOutputPort("torque", m, lambda c, o: o.SetFromVector(np.zeros(m)))

    register_block("controller", ScriptPd)(lambda config, rig: Misspelt(rig.num_wires))
    try:
        with pytest.raises(BlockError, match="did you mean 'drive_state'"):
            build_block("controller", ScriptPd(), cd.load_rig())
        scenario = load_scenario()
        scenario.controller = ScriptPd()
        with pytest.raises(pickle.PicklingError, match="list it under plugins"):
            pickle.dumps(scenario)
    finally:
        unregister_block("controller", ScriptPd)


def test_non_finite_tensions_from_a_criterion_block_are_named_with_the_sample_time(
        clean_registry):
    from pydrake.systems.framework import FixedInputPortValue  # noqa: F401 -- the port is fixed

    from cdpr_drake.systems.tension_optimizer import TensionOptimizer, TensionOptimizerConfig
    from cdpr_drake.model.trajectory import PitchRamp

    @dataclass
    class NanTensions:
        pass

    inner = make_tension_solver(RIG, MinTensionCriterion())

    class Solver:
        m = M

        def solve(self, geometry, F, eta, phi, N=None, previous_tensions=None):
            result = inner.solve(geometry, F, eta, phi, N, previous_tensions)
            return dataclasses.replace(result, tensions=np.full(M, np.nan))

    cd.register_block("criterion", NanTensions)(lambda c, rig: Solver())
    block = TensionOptimizer(RIG, TensionOptimizerConfig(criterion=NanTensions()))
    context = block.CreateDefaultContext()
    block.get_input_port(0).FixValue(context, PitchRamp(RIG.home_position).motion_vector(0.25))
    context.SetTime(0.25)
    with pytest.raises(BlockError) as info:
        block.initialize_state(context)
    message = str(info.value)
    assert ("criterion block !NanTensions returned non-finite tensions" in message
            and "at t = 0.25 s" in message and "previous_tensions" not in message)
