"""Scenarios: the paper's Section 6 values typed in from the paper, YAML tags selecting
every Union alternative, dump-and-reload round trips, and errors that name the field."""

import math
import os

import pytest

from cdpr_drake.scenario.scenario import (
    MinTensionCriterion, PaperCriterion, PdConfig, PdFeedforwardConfig, PitchRampTrajectory,
    PolygonCriterion, Scenario, ScenarioError, SplineTrajectory, StiffnessCriterion,
    load_scenario, save_scenario, scenario_from_yaml, scenario_to_yaml)
from cdpr_drake.systems.wind import ConstantWind, QuasiSteadyWind, ReplayWind


def test_paper_scenario_values():
    s = load_scenario()
    # Section 6: beta_d = pi/30 - (pi/45) t, 0 <= t <= 4 s, at the home position.
    assert isinstance(s.trajectory, PitchRampTrajectory)
    assert s.trajectory.beta_start == pytest.approx(math.pi / 30, rel=1e-15)
    assert s.trajectory.beta_rate == pytest.approx(-math.pi / 45, rel=1e-15)
    assert s.trajectory.position is None  # = the rig's home (0, 0, 420) mm
    assert s.duration == 4.0
    # Weights g1 = g2 = 0.3, g3 = 0.4 on K_XX, K_ZZ, K_beta_beta; 0.01 s sampling.
    assert isinstance(s.tension.criterion, StiffnessCriterion)
    assert s.tension.criterion.weights == [0.3, 0.3, 0.4]
    assert s.tension.period == 0.01
    assert s.tension.include_wind_estimate is False  # Eq. 19 has no wind term
    # Kp = diag(10, 10, 5.5 x 6), Kd = diag(0.25, 0.25, 0.15 x 6), Eq. 17.
    assert isinstance(s.controller, PdFeedforwardConfig)
    assert s.controller.kp == [10, 10, 5.5, 5.5, 5.5, 5.5, 5.5, 5.5]
    assert s.controller.kd == [0.25, 0.25, 0.15, 0.15, 0.15, 0.15, 0.15, 0.15]
    assert s.controller.servo_period == 0.0  # continuous (docs/model.md §9.4)
    # 30 m/s wind.
    assert isinstance(s.wind, QuasiSteadyWind)
    assert s.wind.airspeed == 30.0
    assert s.rig == ""


def test_dataclass_defaults_are_the_paper_values_too():
    s = Scenario()
    assert s.trajectory.beta_start == pytest.approx(math.pi / 30)
    assert s.trajectory.beta_rate == pytest.approx(-math.pi / 45)
    assert s.tension.criterion.weights == [0.3, 0.3, 0.4]
    assert s.tension.period == 0.01
    assert s.controller.kp == [10, 10, 5.5, 5.5, 5.5, 5.5, 5.5, 5.5]


@pytest.mark.parametrize("yaml_text, field, cls", [
    ("trajectory: !PitchRampTrajectory {beta_rate: 0.1}", "trajectory", PitchRampTrajectory),
    ("trajectory: !SplineTrajectory {times: [0, 1], positions: [[0, 0, 0.42], [0, 0, 0.43]], "
     "rpy: [[0, 0, 0], [0, 0.1, 0]]}", "trajectory", SplineTrajectory),
    ("wind: !QuasiSteadyWind {airspeed: 20.0}", "wind", QuasiSteadyWind),
    ("wind: !ConstantWind {force: [0, 0, 1.0]}", "wind", ConstantWind),
    ("wind: !ReplayWind {}", "wind", ReplayWind),
    ("tension: {criterion: !StiffnessCriterion {normalization: none}}", "criterion",
     StiffnessCriterion),
    ("tension: {criterion: !MinTensionCriterion {}}", "criterion", MinTensionCriterion),
    ("tension: {criterion: !PaperCriterion {max_tension_step: 5.0}}", "criterion", PaperCriterion),
    ("tension: {criterion: !PolygonCriterion {}}", "criterion", PolygonCriterion),
    ("controller: !PdFeedforwardConfig {servo_period: 0.001}", "controller",
     PdFeedforwardConfig),
    ("controller: !PdConfig {kp: [1, 1, 1, 1, 1, 1, 1, 1]}", "controller", PdConfig),
])
def test_tags_select_each_union_alternative(yaml_text, field, cls):
    s = scenario_from_yaml(yaml_text)
    value = s.tension.criterion if field == "criterion" else getattr(s, field)
    assert type(value) is cls


def test_tagged_values_are_read():
    s = scenario_from_yaml(
        "trajectory: !PitchRampTrajectory {position: [0.0, 0.01, 0.42], beta_rate: 0.1}\n"
        "tension: {criterion: !PaperCriterion {max_tension_step: 5.0}, period: 0.02}\n"
        "controller: !PdConfig {kp: [1, 2, 3, 4, 5, 6, 7, 8], servo_period: 0.0005}\n")
    assert s.trajectory.position == [0.0, 0.01, 0.42] and s.trajectory.beta_rate == 0.1
    assert s.trajectory.beta_start == pytest.approx(math.pi / 30)  # default kept
    assert s.tension.criterion.max_tension_step == 5.0 and s.tension.period == 0.02
    assert s.controller.kp == [1, 2, 3, 4, 5, 6, 7, 8] and s.controller.servo_period == 5e-4


def _as_dict(s):
    """Nested plain values (SimulatorConfig is not a dataclass: read its fields)."""
    import dataclasses

    out = {}
    for f in dataclasses.fields(s):
        v = getattr(s, f.name)
        if dataclasses.is_dataclass(v):
            out[f.name] = (type(v).__name__, _as_dict(v))
        elif hasattr(v, "__fields__"):
            out[f.name] = {g.name: getattr(v, g.name) for g in v.__fields__}
        else:
            out[f.name] = v
    return out


def _variants():
    base = load_scenario()
    yield base
    yield scenario_from_yaml(
        "name: variant\nduration: 1.5\nrandom_seed: 7\n"
        "simulator_config: {integration_scheme: runge_kutta5, accuracy: 1.0e-6}\n"
        "trajectory: !SplineTrajectory {times: [0, 1, 2], positions: [[0, 0, 0.42], "
        "[0.01, 0, 0.42], [0, 0, 0.42]], rpy: [[0, 0, 0], [0, 0.1, 0], [0, 0, 0]]}\n"
        "wind: !ConstantWind {force: [-1.0, 0.0, 8.0], moment: [0, 0.1, 0]}\n"
        "tension: {criterion: !MinTensionCriterion {weights: [1, 2, 1, 2, 1, 2, 1, 2]}, "
        "infeasible_policy: hold_previous, include_wind_estimate: true}\n"
        "controller: !PdConfig {servo_period: 0.001}\n")
    yield scenario_from_yaml("tension: {criterion: !PolygonCriterion {normalization: none}}\n"
                             "wind: !ReplayWind {}\n")


@pytest.mark.parametrize("k", range(3))
def test_dump_and_reload_round_trip(k, tmp_path):
    s = list(_variants())[k]
    text = scenario_to_yaml(s)
    again = scenario_from_yaml(text)
    assert _as_dict(again) == _as_dict(s)
    # ... also through a file, and a reload is a fixed point of the dump.
    path = tmp_path / "s.yaml"
    save_scenario(s, path)
    from_file = load_scenario(path)
    assert _as_dict(from_file) == _as_dict(s)
    assert scenario_to_yaml(from_file) == text


def test_file_values_override_defaults_and_keep_the_rest(tmp_path):
    path = tmp_path / "short.yaml"
    path.write_text("duration: 0.5\ncontroller: !PdConfig {}\n")
    s = load_scenario(path)
    assert s.duration == 0.5 and isinstance(s.controller, PdConfig)
    assert s.controller.kd == [0.25, 0.25, 0.15, 0.15, 0.15, 0.15, 0.15, 0.15]
    assert s.tension.period == 0.01
    # Loading onto other defaults.
    s2 = load_scenario(path, defaults=load_scenario())
    assert s2.name == "short" and s2.duration == 0.5   # a file without a name: its stem


@pytest.mark.parametrize("yaml_text, field", [
    ("durationx: 3.0", "durationx"),
    ("tension: {periodd: 0.01}", "periodd"),
    ("tension: {criterion: !StiffnessCriterion {weightz: [1, 1, 1]}}", "weightz"),
    ("controller: !PdConfig {gain: 3}", "gain"),
    ("tension: {criterion: !NoSuchCriterion {}}", "criterion"),
])
def test_unknown_keys_raise_naming_the_field(yaml_text, field):
    with pytest.raises(ScenarioError, match=field):
        scenario_from_yaml(yaml_text)


@pytest.mark.parametrize("yaml_text, field", [
    ("duration: -1.0", "duration"),
    ("duration: abc", "duration"),
    ("duration: [1, 2]", "duration"),
    ("log_period: 0", "log_period"),
    ("random_seed: 1.5", "random_seed"),
    ("tension: {period: 0.0}", r"tension\.period"),
    ("tension: {period: fast}", r"tension\.period"),
    ("tension: {infeasible_policy: ignore}", "infeasible_policy"),
    ("tension: {include_wind_estimate: 3}", "include_wind_estimate"),
    ("tension: {criterion: !StiffnessCriterion {normalization: max}}", "normalization"),
    ("tension: {criterion: !StiffnessCriterion {weights: [0.5, 0.5]}}", "weights"),
    ("tension: {criterion: !StiffnessCriterion {weights: 3}}", "weights"),
    ("tension: {criterion: !PaperCriterion {max_tension_step: -2.0}}", "max_tension_step"),
    ("tension: {criterion: !MinTensionCriterion {weights: [1, -1, 1, 1, 1, 1, 1, 1]}}",
     "weights"),
    ("controller: !PdFeedforwardConfig {servo_period: 0.01}", "servo_period"),
    ("controller: !PdConfig {kp: [1, 2]}", "kd"),
    ("controller: !PdConfig {kd: [-1, 1, 1, 1, 1, 1, 1, 1]}", "kd"),
    ("trajectory: !PitchRampTrajectory {position: [0, 0.42]}", "position"),
    ("trajectory: !SplineTrajectory {times: [1, 0], positions: [[0, 0, 0.42], [0, 0, 0.42]], "
     "rpy: [[0, 0, 0], [0, 0, 0]]}", "times"),
    ("wind: !QuasiSteadyWind {airspeed: -5}", "airspeed"),
    ("wind: !ReplayWind {csv_path: no_such_file.csv}", "csv_path"),
    ("simulator_config: {integration_scheme: euler_maruyama}", "integration_scheme"),
    ("simulator_config: {accuracy: 0}", "accuracy"),
])
def test_bad_values_raise_naming_the_field(yaml_text, field):
    with pytest.raises(ScenarioError, match=field):
        scenario_from_yaml(yaml_text)


def test_bad_value_in_a_file_names_the_file_and_the_field(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("tension:\n  period: -0.01\n")
    with pytest.raises(ScenarioError, match=r"bad\.yaml.*tension\.period"):
        load_scenario(path)


def test_missing_file_raises(tmp_path):
    missing = os.fspath(tmp_path / "nope.yaml")
    with pytest.raises(ScenarioError, match="nope.yaml"):
        load_scenario(missing)
    assert issubclass(ScenarioError, ValueError)


def test_file_names_in_a_scenario_file_are_relative_to_it(tmp_path):
    import shutil
    from importlib import resources

    from cdpr_drake.scenario.scenario import load_scenario

    sub = tmp_path / "study"
    sub.mkdir()
    with resources.as_file(resources.files("cdpr_drake") / "data" / "wind_tunnel_8wire.yaml") as p:
        shutil.copy(p, sub / "my_rig.yaml")
    (sub / "loads.csv").write_text("time,fx,fy,fz,mx,my,mz\n0,0,0,1,0,0,0\n1,0,0,1,0,0,0\n")
    (sub / "s.yaml").write_text("rig: my_rig.yaml\nwind: !ReplayWind {csv_path: loads.csv}\n")
    s = load_scenario(sub / "s.yaml")
    assert s.rig == str(sub / "my_rig.yaml")
    assert s.wind.csv_path == str(sub / "loads.csv")
