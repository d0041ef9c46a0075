"""The run-health verdict (cdpr_drake.sim.health) on synthetic logs with known answers, and on
real runs: the 200 m/s wind exits 3 naming the tension limit."""

import json
import math
import os

import numpy as np
import pytest

from cdpr_drake.scenario.health_limits import HealthLimits
from cdpr_drake.model.run_series import attitude_errors
from cdpr_drake.sim.health import HealthReport, assess, read_health, write_health
from cdpr_drake.model.rig import load_rig
from cdpr_drake.scenario.scenario import ScenarioError, load_scenario, scenario_to_yaml
from cdpr_drake.sim.results import Results, signal_columns

RIG = load_rig()
M = RIG.num_wires
DT = 0.002
N = 501  # 1 s of logs at 2 ms
# The wires' lengths at home (R = I there), by numpy.
RIG_HOME_LENGTHS = np.linalg.norm(RIG.pulleys - RIG.home_position - RIG.attachments, axis=1)


def _scenario(**changes):
    s = load_scenario()
    s.duration = (N - 1) * DT
    s.log_period = DT
    for key, value in changes.items():
        setattr(s, key, value)
    return s


def _healthy(scenario=None):
    """Logs of a run that breaks no rule: at home, on the desired motion, tensions mid-range,
    nothing slack, saturated or infeasible."""
    scenario = _scenario() if scenario is None else scenario
    t = np.arange(N) * DT
    cols = signal_columns(RIG)
    sig = {name: np.zeros((N, len(c))) for name, c in cols.items()}
    for name in ("desired_motion", "aircraft_state"):
        sig[name][:, :3] = RIG.home_position
        sig[name][:, 3] = 1.0
    sig["wire_tension"][:] = 500.0
    sig["desired_tension"][:] = 500.0
    sig["wire_length"][:] = 1.0  # longer than any l0 (drive angles 0): taut
    sig["fault_active"] = np.zeros((N, len(scenario.faults)))
    return Results(t, sig, {**cols, "fault_active": [str(i) for i in range(len(scenario.faults))]},
                   scenario_to_yaml(scenario), {})


def _levels(report):
    return {c.name: c.level for c in report.checks}


def test_a_healthy_run_is_ok_with_every_check_passed():
    report = assess(_healthy(), rig=RIG)
    assert report.verdict == "ok" and report.fired == []
    assert set(_levels(report).values()) == {"ok"}
    assert [c.name for c in report.checks] == [
        "completion", "non_finite", "tension_above_max", "tension_below_min", "slack",
        "torque_saturation", "position_error", "pitch_error", "attitude_error",
        "infeasible_tension", "faults", "balance_consistency"]
    assert report.summary() == "ok: every check passed"


def _residual_results(residual, **limits):
    """Healthy logs at home with the balance's length residual and estimated motion."""
    results = _healthy(_scenario(health=HealthLimits(**limits)) if limits else None)
    results.signals["estimated_motion"][:, :3] = RIG.home_position
    results.signals["estimated_motion"][:, 3] = 1.0
    results.signals["measured_tension"][:] = 500.0
    results.signals["length_residual"][:] = residual
    results.signals["length_residual"][:3] = np.nan          # no estimate yet
    return results


def _home_null_space_projector():
    u = (RIG.pulleys - RIG.home_position - RIG.attachments) / RIG_HOME_LENGTHS[:, None]
    J = np.vstack([u.T, np.cross(RIG.attachments, u).T])
    return np.eye(M) - J.T @ np.linalg.solve(J @ J.T, J)


def test_a_length_residual_above_the_sensors_limit_warns_naming_the_wires_that_explain_it():
    """The residual a length error d on w3 leaves at home, -d P e_3 (P the projector onto the
    null space of J, from numpy here), against the limit the default sensors give, written
    out: one encoder count of wire plus 4 sigma of a gauge's errors at 500 N through l0 / EA
    (wire_length 1 m in these logs). Above it the check warns and names w3 with the wires
    whose errors leave the same residual; below it, ok."""
    P = _home_null_space_projector()
    count = 2 * np.pi * np.max(RIG.r) / 4096
    sigma = np.sqrt(0.5 ** 2 + (0.002 * 500.0) ** 2 + 0.2 ** 2)
    limit = count + 4 * sigma * np.max(1.0 / RIG.ea)
    top = np.abs(P[:, 2]).max()
    for factor, level in ((1.5, "warn"), (0.7, "ok")):
        d = factor * limit / top
        check = assess(_residual_results(-d * P[:, 2]), rig=RIG).check("balance_consistency")
        assert check.level == level, check.message
        np.testing.assert_allclose(check.value, factor * limit, rtol=1e-12)
        np.testing.assert_allclose(check.limit, limit, rtol=1e-12)
    warned = assess(_residual_results(-1.5 * limit / top * P[:, 2]), rig=RIG).check(
        "balance_consistency")
    # The wires named are those whose P e_i is parallel to P e_3 (2 redundant lengths).
    cosine = np.abs(P[:, 2] @ P) / (np.linalg.norm(P[:, 2]) * np.linalg.norm(P, axis=0))
    assert "w3" in warned.wires and len(warned.wires) < M
    assert warned.wires == [RIG.wire_names[i] for i in np.flatnonzero(cosine > 0.995)]
    # A fixed limit replaces the derived one.
    fixed = assess(_residual_results(-1.5 * limit / top * P[:, 2], max_length_residual=1e-3),
                   rig=RIG).check("balance_consistency")
    assert fixed.level == "ok" and fixed.limit == 1e-3


def test_the_residual_check_leaves_out_slack_wires_and_says_when_it_has_no_sample():
    P = _home_null_space_projector()
    results = _residual_results(-1e-2 * P[:, 2])
    assert assess(results, rig=RIG).check("balance_consistency").level == "warn"
    results.signals["wire_slack"][:, 4] = 1.0                 # w5 slack all along
    check = assess(results, rig=RIG).check("balance_consistency")
    assert check.level == "ok" and "not checked" in check.message, check.message
    results = _residual_results(np.nan)
    check = assess(results, rig=RIG).check("balance_consistency")
    assert check.level == "ok" and "not checked: no residual sample" in check.message
    # Without the estimator's motion the desired pose tells the wires; without either it
    # still warns, naming none (a user's estimator need not output estimated_motion).
    results = _residual_results(-1e-2 * P[:, 2])
    del results.signals["estimated_motion"]
    assert "w3" in assess(results, rig=RIG).check("balance_consistency").wires
    del results.signals["desired_motion"]
    check = assess(results, rig=RIG).check("balance_consistency")
    assert check.level == "warn" and check.wires == [] and "no pose is logged" in check.message


@pytest.mark.parametrize("samples, level", [(10, "warn"), (100, "fail")])
def test_tension_above_max_brief_warns_sustained_fails(samples, level):
    r = _healthy()
    r.signals["wire_tension"][200:200 + samples, 2] = 1300.0
    r.signals["wire_tension"][205, 2] = 1450.0  # the worst sample
    report = assess(r, rig=RIG)
    c = report.check("tension_above_max")
    assert report.verdict == level and c.level == level
    # Each sample stands for one log interval: 10 samples = 20 ms <= 50 ms (brief).
    assert c.duration == pytest.approx(samples * DT)
    assert c.value == 1450.0 and c.limit == 1200.0 and c.wires == ["w3"]
    assert c.time == pytest.approx(205 * DT)
    assert ("brief" if level == "warn" else "sustained") in c.rule
    assert "w3" in report.summary() and "t_max" in report.summary()


def test_tension_tolerance_widens_the_limits():
    r = _healthy(_scenario())
    r.signals["wire_tension"][:, 0] = 1203.0
    assert assess(r, rig=RIG).check("tension_above_max").level == "fail"
    s = _scenario()
    s.health.tension_tolerance = 5.0
    assert assess(r, rig=RIG, scenario=s).check("tension_above_max").level == "ok"


def test_taut_wire_below_t_min_and_a_slack_wire_are_separate_rules():
    r = _healthy()
    r.signals["wire_tension"][100:300, 4] = 3.0          # taut but below t_min = 10 N
    r.signals["wire_tension"][400:410, 6] = 0.0          # slack for 20 ms
    r.signals["wire_slack"][400:410, 6] = 1.0
    r.signals["drive_state"][400:410, 6] = -0.2          # l0 = l0_home + 0.002 m
    r.signals["wire_length"][400:410, 6] = RIG_HOME_LENGTHS[6] + 0.0015
    report = assess(r, rig=RIG)
    below, slack = report.check("tension_below_min"), report.check("slack")
    assert below.level == "fail" and below.wires == ["w5"] and below.value == 3.0
    assert below.duration == pytest.approx(200 * DT)
    assert slack.level == "warn" and slack.wires == ["w7"]
    assert slack.duration == pytest.approx(10 * DT)
    # Deepest slack l0 - l = (l0_home + 0.01 * 0.2) - (l0_home + 0.0015) = 0.5 mm.
    assert slack.value == pytest.approx(0.0005, abs=1e-12)



def test_a_broken_wire_is_left_out_of_the_tension_rules_and_named_as_a_fault():
    from cdpr_drake.systems.faults import WireBreak

    s = _scenario(faults=[WireBreak(wire="w2", time=0.5)])
    r = _healthy(s)
    r.signals["wire_broken"][250:, 1] = 1.0
    r.signals["wire_tension"][250:, 1] = 0.0
    r.signals["wire_slack"][250:, 1] = 1.0
    r.signals["fault_active"][250:, 0] = 1.0
    report = assess(r, rig=RIG)
    assert _levels(report)["slack"] == "ok" and _levels(report)["tension_below_min"] == "ok"
    faults = report.check("faults")
    assert report.verdict == "warn" and faults.level == "warn"
    assert faults.wires == ["w2"] and faults.time == pytest.approx(0.5)
    assert "WireBreak w2" in faults.message


def test_torque_saturation_uses_the_integrated_time():
    r = _healthy()
    r.signals["saturated_time"][:, 3] = np.linspace(0.0, 0.2, N)
    r.signals["torque_saturated"][10, 3] = 1.0
    c = assess(r, rig=RIG).check("torque_saturation")
    assert c.level == "fail" and c.value == pytest.approx(0.2) and c.wires == ["w4"]
    assert c.time == pytest.approx(10 * DT)


def test_tracking_errors_against_their_bounds():
    r = _healthy()
    r.signals["aircraft_state"][300:400, 0] += 0.03       # 3 cm for 0.2 s > 25 mm
    r.signals["aircraft_rpy"][50:55, 1] = 0.09           # 10 ms above 0.08 rad
    r.signals["desired_rpy"][:, 1] = 0.0
    half = 0.06                                          # 0.12 rad about y for 10 samples
    r.signals["aircraft_state"][100:110, 3:7] = [math.cos(half), 0.0, math.sin(half), 0.0]
    report = assess(r, rig=RIG)
    pos, pitch, att = (report.check(n) for n in ("position_error", "pitch_error",
                                                 "attitude_error"))
    assert pos.level == "fail" and pos.value == pytest.approx(0.03)
    assert pos.duration == pytest.approx(100 * DT)
    assert pitch.level == "warn" and pitch.value == pytest.approx(0.09)
    assert att.level == "warn" and att.value == pytest.approx(0.12, rel=1e-12)


def test_attitude_error_is_the_rotation_angle():
    rng = np.random.default_rng(3)
    angle = rng.uniform(0, 3, 20)
    axis = rng.normal(size=(20, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    q = np.column_stack([np.cos(angle / 2), axis * np.sin(angle / 2)[:, None]])
    qd = np.tile([1.0, 0.0, 0.0, 0.0], (20, 1))
    np.testing.assert_allclose(attitude_errors(q, qd), angle, rtol=1e-9)
    np.testing.assert_allclose(attitude_errors(-3.0 * q, qd), angle, rtol=1e-9)  # sign, norm


def test_infeasible_samples_count_by_the_tension_period():
    r = _healthy()
    r.signals["tension_status"][100:, 1] = 3.0           # 3 samples of 10 ms = 30 ms: brief
    c = assess(r, rig=RIG).check("infeasible_tension")
    assert c.level == "warn" and c.value == 3 and c.duration == pytest.approx(0.03)
    assert c.time == pytest.approx(100 * DT)
    r.signals["tension_status"][100:, 1] = 30.0
    assert assess(r, rig=RIG).check("infeasible_tension").level == "fail"


def test_any_non_finite_value_fails():
    r = _healthy()
    r.signals["aircraft_state"][321, 2] = np.nan
    c = assess(r, rig=RIG).check("non_finite")
    assert c.level == "fail" and c.time == pytest.approx(321 * DT)
    assert "aircraft_state" in c.message


def test_an_estimate_before_its_first_sample_is_not_a_non_finite_value():
    """The balance's load estimate is NaN until its first sample (docs/model.md §14): those
    leading rows pass; a NaN after an estimate exists fails, as in any other signal."""
    r = _healthy()
    estimate = np.ones((len(r.time), 6))
    estimate[:3] = np.nan
    r.signals["balance_estimated_aero_wrench"] = estimate
    assert assess(r, rig=RIG).check("non_finite").level == "ok"
    estimate[400, 1] = np.nan
    c = assess(r, rig=RIG).check("non_finite")
    assert c.level == "fail" and c.time == pytest.approx(400 * DT)
    assert "balance_estimated_aero_wrench" in c.message
    r.signals["balance_estimated_aero_wrench"] = np.full((len(r.time), 6), np.nan)
    assert assess(r, rig=RIG).check("non_finite").level == "fail"


def test_stopped_and_incomplete_runs_fail():
    r = _healthy()
    r.stats["stopped"] = {"reason": "the body left the workspace", "time": 0.42}
    c = assess(r, rig=RIG).check("completion")
    assert c.level == "fail" and "the body left the workspace" in c.message and c.time == 0.42
    r = _healthy()
    r.complete = False
    assert assess(r, rig=RIG).check("completion").level == "fail"
    short = _healthy()
    short.time, short.signals = short.time[:200], {k: v[:200] for k, v in short.signals.items()}
    c = assess(short, rig=RIG).check("completion")
    assert c.level == "fail" and "incomplete" in c.message and c.value == pytest.approx(199 * DT)


def test_report_round_trips_through_health_json(tmp_path):
    r = _healthy()
    r.signals["wire_tension"][:, 0] = 2000.0
    report = assess(r, rig=RIG)
    path = write_health(report, tmp_path)
    data = json.load(open(path))
    assert data["verdict"] == "fail" and data["fired"] == ["tension_above_max"]
    back = read_health(tmp_path)
    assert isinstance(back, HealthReport) and back.to_dict() == report.to_dict()
    assert read_health(tmp_path / "nothing") is None


@pytest.mark.parametrize("field_name, value", [("brief_duration", -1.0),
                                               ("max_position_error", 0.0),
                                               ("max_pitch_error", float("nan")),
                                               ("max_length_residual", 0.0),
                                               ("max_length_residual", -1e-3)])
def test_bad_health_limits_are_refused_naming_the_field(field_name, value):
    with pytest.raises(ScenarioError, match=f"health.{field_name}"):
        load_scenario(overrides=[f"health.{field_name}={value}"])
    assert HealthLimits().brief_duration == 0.05


def test_a_200_m_per_s_wind_run_exits_3_naming_the_tension_limit(tmp_path, capsys):
    from cdpr_drake.cli import main

    out = tmp_path / "run"
    assert main(["simulate", "--set", "wind.airspeed=200", "--output", str(out)]) == 3
    text = capsys.readouterr().out
    assert "run health: FAIL" in text and "tension_above_max" in text and "t_max" in text
    health = json.load(open(out / "health.json"))
    assert health["verdict"] == "fail" and "tension_above_max" in health["fired"]
    assert os.path.exists(out / "logs.npz")  # the logs are kept


def test_the_paper_run_is_healthy():
    from cdpr_drake.sim.simulate import simulate

    results = simulate(overrides=["duration=1.0"])
    assert results.health.verdict == "ok", results.health.summary()


def test_the_readme_yaml_of_when_things_go_wrong_loads():
    import re

    from cdpr_drake.scenario.scenario import scenario_from_yaml
    from cdpr_drake.systems.faults import (EncoderFault, MotorFailure, TensionSensorFault,
                                           WireBreak)

    with open(os.path.join(os.path.dirname(os.path.dirname(__file__)), "README.md")) as f:
        text = f.read()
    section = text[text.index("## When things go wrong"):text.index("## Model conventions")]
    blocks = re.findall(r"```yaml\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 2
    health = scenario_from_yaml(blocks[0]).health
    assert health == HealthLimits()  # the README states the defaults
    s = scenario_from_yaml(blocks[1])
    assert [type(f) for f in s.faults] == [WireBreak, MotorFailure, EncoderFault,
                                           TensionSensorFault]
    assert s.tension.fault_aware and s.faults[1].mode == "locked"
    assert s.faults[3].mode == "stuck" and s.balance.enabled
