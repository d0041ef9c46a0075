"""Scenarios in layers: the dataclass defaults are the paper's scenario, a file overrides only
what it names, ``--set`` overrides on top keep the Union member unless they name a tag, shipped
scenarios by name, dumps that state every block, and pickling through YAML."""

import dataclasses
import math
import pickle

import pytest
from pydrake.systems.analysis import SimulatorConfig

import cdpr_drake as cd
from cdpr_drake.cli import main
from cdpr_drake.scenario.scenario import (
    ConstantWind, MinTensionCriterion, PaperCriterion, PdConfig, PdFeedforwardConfig,
    QuasiSteadyWind, Scenario, ScenarioError, apply_overrides, load_scenario,
    scenario_from_yaml, scenario_to_yaml, shipped_scenarios)


def _leaves(value, path=""):
    """{dotted path: value} of every leaf: all dataclass fields recursively (with the block's
    type at the block's path) and every SimulatorConfig attribute."""
    if isinstance(value, SimulatorConfig):
        return {f"{path}.{f.name}": getattr(value, f.name) for f in SimulatorConfig.__fields__}
    if dataclasses.is_dataclass(value):
        out = {f"{path}<type>": type(value)}
        for f in dataclasses.fields(value):
            out.update(_leaves(getattr(value, f.name), f"{path}.{f.name}" if path else f.name))
        return out
    return {path: value}


def _differences(a, b):
    la, lb = _leaves(a), _leaves(b)
    return sorted(k for k in la.keys() | lb.keys() if la.get(k, "<missing>") != lb.get(k, "?"))


def test_the_dataclass_defaults_are_the_shipped_paper_scenario():
    paper = load_scenario("paper_section6")
    leaves = _leaves(paper)
    assert len(leaves) > 60
    assert _differences(Scenario(), paper) == []
    assert Scenario() == paper
    assert load_scenario() == paper
    # Spot checks against the paper (Section 6) and the shipped file.
    assert Scenario().tension.bound_margin == 15.0
    assert leaves["simulator_config.integration_scheme"] == "runge_kutta3"
    assert leaves["trajectory.beta_rate"] == pytest.approx(-math.pi / 45, rel=1e-15)


def test_a_one_line_partial_scenario_keeps_every_other_paper_value(tmp_path):
    path = tmp_path / "partial.yaml"
    path.write_text("tension: {criterion: !MinTensionCriterion {}}\n")
    s = load_scenario(path)
    diff = _differences(s, load_scenario())
    # A file that names no scenario runs under its own name (not as the paper's).
    assert diff == ["name", "tension.criterion.max_tension_step",
                    "tension.criterion.normalization", "tension.criterion.weights",
                    "tension.criterion<type>"]
    assert s.name == "partial"
    assert s.tension.criterion == MinTensionCriterion()
    assert s.tension.bound_margin == 15.0  # not the 0 of a bare dataclass


def test_shipped_scenarios_load_by_name():
    assert "paper_section6" in shipped_scenarios()
    with pytest.raises(ScenarioError, match=r"neither a file nor a shipped scenario \(shipped: "
                                            r"\['paper_section6'"):
        load_scenario("paper_section7")


def test_set_overrides_a_field_and_keeps_the_rest():
    s = load_scenario(overrides=["wind.airspeed=20", "duration=0.5"])
    assert s.wind.airspeed == 20.0 and s.duration == 0.5
    assert _differences(s, load_scenario()) == ["duration", "wind.airspeed"]


def test_set_keeps_the_union_member_unless_it_names_a_tag(tmp_path):
    path = tmp_path / "pd.yaml"
    path.write_text("controller: !PdConfig {servo_period: 0.001}\n"
                    "tension: {criterion: !PaperCriterion {max_tension_step: 20.0}}\n"
                    "wind: !ConstantWind {force: [0, 0, 2.0]}\n")
    s = load_scenario(path, overrides=["controller.kp=[1,1,1,1,1,1,1,1]",
                                       "tension.criterion.weights=[0.5, 0.5, 0]",
                                       "wind.moment=[0, 0.2, 0]"])
    assert type(s.controller) is PdConfig
    assert s.controller.kp == [1.0] * 8 and s.controller.servo_period == 0.001
    assert s.controller.kd == PdConfig().kd
    assert type(s.tension.criterion) is PaperCriterion
    assert s.tension.criterion.weights == [0.5, 0.5, 0.0] and s.tension.criterion.max_tension_step == 20.0
    assert type(s.wind) is ConstantWind
    assert s.wind.force == [0.0, 0.0, 2.0] and s.wind.moment == [0.0, 0.2, 0.0]
    # A tag switches the member, which starts from its own defaults.
    t = apply_overrides(s, ["controller=!PdFeedforwardConfig {kd: [0,0,0,0,0,0,0,0]}"])
    assert type(t.controller) is PdFeedforwardConfig
    assert t.controller.kd == [0.0] * 8 and t.controller.kp == PdFeedforwardConfig().kp
    assert type(s.controller) is PdConfig  # overrides copy


def test_a_file_without_tags_keeps_the_members_of_its_defaults(tmp_path):
    path = tmp_path / "gains.yaml"
    path.write_text("controller: {kp: [2, 2, 2, 2, 2, 2, 2, 2]}\n"
                    "wind: {airspeed: 25.0}\n")
    base = scenario_from_yaml("controller: !PdConfig {}\n")
    s = load_scenario(path, defaults=base)
    assert type(s.controller) is PdConfig and s.controller.kp == [2.0] * 8
    assert type(s.wind) is QuasiSteadyWind and s.wind.airspeed == 25.0


@pytest.mark.parametrize("item, pattern", [
    ("controller.kpp=1", r"--set controller\.kpp=1: field 'controller\.kpp'"),
    ("duration=abc", r"--set duration=abc: field 'duration'"),
    ("wind.airspeed=-5", r"--set wind\.airspeed=-5: wind\.airspeed \(!QuasiSteadyWind\) is -5"),
    ("duration", r"--set 'duration': write key\.path=value"),
    ("tension..period=1", r"not a dotted path of field names"),
    ("duration=[1", r"--set 'duration=\[1': the value '\[1' is not valid YAML"),
    ("controller=!NoSuchConfig {}", r"--set controller=!NoSuchConfig \{\}: field 'controller'"),
])
def test_bad_set_names_the_path_and_the_value(item, pattern):
    with pytest.raises(ScenarioError, match=pattern):
        load_scenario(overrides=[item])


def test_the_cli_layers_set_on_a_shipped_scenario(tmp_path, capsys):
    assert main(["scenario", "paper_section6", "--set", "wind.airspeed=20",
                 "--set", "controller=!PdConfig {}"]) == 0
    text = capsys.readouterr().out
    s = scenario_from_yaml(text)
    assert s.wind.airspeed == 20.0 and type(s.controller) is PdConfig
    assert main(["simulate", "--set", "duration=0.01", "--set", "name=short",
                 "--output", str(tmp_path / "run")]) == 0
    saved = cd.Results.load(tmp_path / "run").scenario
    assert saved.name == "short" and saved.duration == 0.01
    assert main(["simulate", "--set", "durration=1", "--output", str(tmp_path / "x")]) == 2
    assert "--set durration=1: field 'durration'" in capsys.readouterr().err


def test_dumps_tag_every_block_and_reload_onto_other_defaults():
    s = scenario_from_yaml("wind: !ConstantWind {}\n")
    text = scenario_to_yaml(s)
    for tag in ("!PitchRampTrajectory", "!ConstantWind", "!StiffnessCriterion",
                "!PdFeedforwardConfig"):
        assert tag in text
    # Onto a scenario with other blocks the tags restore these ones.
    other = scenario_from_yaml("controller: !PdConfig {}\ntension: {criterion: "
                               "!MinTensionCriterion {}}\n")
    assert scenario_from_yaml(text, defaults=other) == s


def test_scenarios_pickle_through_yaml():
    s = load_scenario(overrides=["controller=!PdConfig {servo_period: 0.0005}",
                                 "tension.criterion=!MinTensionCriterion {}",
                                 "simulator_config.accuracy=1e-5"])
    back = pickle.loads(pickle.dumps(s))
    assert back == s and back is not s
    assert back.simulator_config.accuracy == 1e-5 and type(back.controller) is PdConfig
    assert back != load_scenario()
    import copy

    assert copy.deepcopy(s) == s and copy.deepcopy(s).simulator_config is not s.simulator_config


@pytest.mark.parametrize("override, field", [
    ("wind=12", "wind"), ("controller=3", "controller"), ("tension.criterion=7",
                                                          "tension.criterion"),
    ("controller=null", "controller"), ("tension=5", "tension"),
    ("wind.turbulence=3", "wind.turbulence"),
])
def test_a_scalar_for_a_block_or_section_is_refused_naming_the_field(override, field):
    """pydrake would read `wind: 12` into the Union's first member's first field (a silent
    QuasiSteadyWind(airspeed=12)); a scenario refuses it, naming the field."""
    from cdpr_drake.scenario.scenario import ScenarioError, load_scenario

    with pytest.raises(ScenarioError, match=rf"{field} is .*give a mapping"):
        load_scenario(overrides=[override])
