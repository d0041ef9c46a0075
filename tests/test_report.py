"""cdpr_drake.studies.report on synthetic logs with known answers (no simulation)."""

import json
import math
import re

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion

from cdpr_drake.model.run_series import stiffness_series
from cdpr_drake.studies import metrics, report
from cdpr_drake.model import run_series
from cdpr_drake.model.rig import load_rig
from cdpr_drake.scenario.scenario import load_scenario, scenario_to_yaml
from cdpr_drake.sim.results import Results, signal_columns


@pytest.fixture(scope="module")
def rig():
    return load_rig()


def _fake_results(rig, n=80, dt=0.0125):
    """Logs of a run at the home pose with known tracking errors: 2 full periods of sines."""
    m = rig.num_wires
    t = np.arange(n) * dt
    cols = signal_columns(rig)
    sig = {name: np.zeros((n, len(c))) for name, c in cols.items()}
    home = np.asarray(rig.home_position, float)
    for name in ("desired_motion", "aircraft_state"):
        sig[name][:, :3] = home
        sig[name][:, 3] = 1.0  # identity quaternion
    phase = 2 * math.pi * 2 * t  # two periods over 80 samples; peak at t = 0.125 (sample 10)
    beta_d = 0.1 - 0.05 * t
    sig["desired_rpy"][:, 1] = beta_d
    sig["aircraft_rpy"][:, 1] = beta_d + 0.002 * np.sin(phase)
    sig["aircraft_state"][:, 0] += 3e-4 * np.sin(phase)
    sig["aircraft_state"][:, 2] += -5e-4 * np.cos(phase)
    sig["desired_tension"][:] = np.linspace(20.0, 90.0, m)
    sig["desired_tension"][:, 0] += 10.0 * np.sin(phase)
    sig["wire_tension"][:] = sig["desired_tension"] + 5.0
    sig["torque_command"][:, 3] = -2.5 * np.cos(phase)
    sig["torque_applied"][:] = sig["torque_command"]
    sig["tension_status"][:, 1] = np.minimum(np.arange(n) // 30, 3)  # counts 0, 1, 2
    sig["saturated_time"][:, 2] = np.linspace(0.0, 0.04, n)   # drive 3 saturated 40 ms in all
    return Results(t, sig, cols, scenario_to_yaml(load_scenario()), {})


def test_metrics_of_known_signals(rig):
    res = _fake_results(rig)
    zeros = np.zeros((len(res.time), 3))
    m = metrics.run_metrics(res, rig, k_desired=zeros + [1.0, 2.0, 3.0], k_actual=zeros)
    # A sin over whole periods: max |e| = A (a sample hits the peak), RMS = A / sqrt(2).
    assert m["pitch_err_max"] == pytest.approx(0.002, rel=1e-12)
    assert m["pitch_err_rms"] == pytest.approx(0.002 / math.sqrt(2), rel=1e-12)
    assert m["x_err_max"] == pytest.approx(3e-4, rel=1e-12)
    assert m["x_err_rms"] == pytest.approx(3e-4 / math.sqrt(2), rel=1e-12)
    assert m["z_err_max"] == pytest.approx(5e-4, rel=1e-12)
    assert m["z_err_rms"] == pytest.approx(5e-4 / math.sqrt(2), rel=1e-12)
    assert m["tension_min"] == pytest.approx(10.0) and m["tension_max"] == pytest.approx(90.0)
    assert m["tension_range_per_wire"][0] == pytest.approx([10.0, 30.0])
    assert m["tension_range_per_wire"][-1] == pytest.approx([90.0, 90.0])
    assert m["actual_tension_min"] == pytest.approx(15.0)
    assert m["torque_abs_max"] == pytest.approx(2.5)
    assert m["infeasible_samples"] == 2  # the counter's last value
    assert m["torque_saturated_time_s"] == pytest.approx(0.04)   # the longest, at the end
    assert (m["k_xx_min"], m["k_zz_max"], m["k_beta_beta_min"]) == (1.0, 2.0, 3.0)
    assert m["actual"]["k_xx_max"] == 0.0


def test_pitch_error_is_wrapped_across_pi(rig):
    res = _fake_results(rig, n=4)
    res.signals["desired_rpy"][:, 1] = math.pi - 0.01
    res.signals["aircraft_rpy"][:, 1] = -math.pi + 0.01
    assert run_series.tracking_errors(res)["pitch"] == pytest.approx(np.full(4, 0.02))


def test_stiffness_series_uses_the_requested_pose_and_tensions(rig):
    res = _fake_results(rig, n=3)
    res.signals["aircraft_state"][:] = res["desired_motion"][:, :13]  # same pose
    kd = run_series.stiffness_series(res, rig, "desired")
    ka = run_series.stiffness_series(res, rig, "actual")
    # Same pose, actual tensions 5 N higher on every wire. With k_i = (EA + t_i)/l_i and
    # K_g,XX = sum t_i (1 - u_x^2)/l_i, dK_XX/dt_i = u_x^2/l_i + (1 - u_x^2)/l_i = 1/l_i
    # (likewise K_ZZ), so K_XX(actual) - K_XX(desired) = 5 sum 1/l_i.
    lengths = np.linalg.norm(rig.pulleys - rig.home_position - rig.attachments, axis=1)
    expected = 5.0 * np.sum(1.0 / lengths)
    np.testing.assert_allclose(ka[:, 0] - kd[:, 0], expected, rtol=1e-9)
    np.testing.assert_allclose(ka[:, 1] - kd[:, 1], expected, rtol=1e-9)
    with pytest.raises(ValueError, match="source"):
        run_series.stiffness_series(res, rig, "measured")


def test_actual_stiffness_leaves_out_a_wire_that_carries_no_tension(rig):
    from cdpr_drake.model.stiffness import stiffness_matrix

    res = _fake_results(rig, n=3)
    res.signals["wire_tension"][:, 2] = 0.0  # w3 broken: no tension
    ka = stiffness_series(res, rig, "actual")
    keep = [i for i in range(rig.num_wires) if i != 2]
    per_wire = ("pulleys", "attachments", "ea", "t_min", "t_max", "damping", "a", "c", "r",
                "tau_min", "tau_max")
    rig7 = rig.replace(wire_names=[rig.wire_names[i] for i in keep],
                       **{k: getattr(rig, k)[keep] for k in per_wire})
    state = res["aircraft_state"]
    for i in range(3):
        w, x, y, z = state[i, 3:7]
        R = Quaternion(w, x, y, z).rotation()
        K = stiffness_matrix(rig7, state[i, :3], R, res["wire_tension"][i, keep])
        np.testing.assert_allclose(ka[i], [K[0, 0], K[2, 2], K[4, 4]], rtol=1e-12)


def test_improvement_percent_reproduces_the_papers_numbers():
    p = metrics.PAPER_VALUES
    for key in ("pitch_err_rms", "x_err_rms", "z_err_rms"):
        got = metrics.improvement_percent(p["min_tension"][key], p["stiffness"][key])
        assert got == pytest.approx(metrics.PAPER_IMPROVEMENT_PERCENT[key], abs=0.01)
    assert metrics.improvement_percent(2.0, 3.0) == pytest.approx(-50.0)


def _summary(pitch_improves):
    """A synthetic summary with the structure run_paper_experiment writes."""
    def entry(scale, tmax):
        e = {"k_beta_beta_min": 23594.2, "k_beta_beta_max": 26144.8,
             "k_xx_min": 2.8e5 * scale, "k_xx_max": 2.9e5 * scale,
             "k_zz_min": 4.9e5 * scale, "k_zz_max": 5.1e5 * scale,
             "pitch_err_max": 2e-4, "pitch_err_rms": 6e-5, "x_err_max": 5e-5, "x_err_rms": 2e-5,
             "z_err_max": 2e-4, "z_err_rms": 1e-4, "tension_min": 10.0, "tension_max": tmax,
             "torque_abs_max": 1.0, "actual_tension_min": 9.0, "actual_tension_max": tmax + 5,
             "infeasible_samples": 0, "slack_samples": 0,
             "tension_range_per_wire": [[10.0, tmax]] * 8}
        e["actual"] = {k: e[k] for k in ("k_beta_beta_min", "k_beta_beta_max", "k_xx_min",
                                          "k_xx_max", "k_zz_min", "k_zz_max")}
        return e
    s, m = entry(1.05, 1200.0), entry(1.0, 18.0)
    s["pitch_err_rms"] = 4.5e-5 if pitch_improves else 7.5e-5
    m["x_err_rms"], m["z_err_rms"] = 2.6e-5, 1.1e-4  # X and Z improve in both cases
    imp = {k: metrics.improvement_percent(m[k], s[k]) for k in ("pitch_err_rms", "x_err_rms",
                                                               "z_err_rms")}
    checks = {"k_xx_higher_everywhere": True, "k_zz_higher_everywhere": True,
              "k_beta_beta_higher_everywhere": False, "k_beta_beta_max_abs_difference": 0.03,
              "t_min": 10.0, "t_max": 1200.0, "tau_limit": 15.8}
    for key in ("stiffness", "min_tension"):
        checks[f"{key}_desired_tensions_within_limits"] = True
        checks[f"{key}_actual_tensions_within_limits"] = False
        checks[f"{key}_torques_within_limits"] = True
    return {"scenario": {"name": "paper_section6_stiffness", "duration": 4.0, "random_seed": 0,
                         "wind": {"airspeed": 30.0, "flow_direction": [-1.0, 0.0, 0.0],
                                  "turbulence_std": [0.0, 0.0, 0.0]}},
            "wire_names": [f"w{i + 1}" for i in range(8)],
            "stiffness": s, "min_tension": m,
            "comparison": {"improvement_percent": imp,
                           "stiffness_gain_percent": {"k_xx": [4.6, 5.2], "k_zz": [2.7, 2.8],
                                                      "k_beta_beta": [-1e-4, 1e-4]},
                           "checks": checks},
            "figures": {"fig8_pitch": "figures/fig8_pitch.png"}}


def _rows(table):
    """Cells of a Markdown table (a ``\\|`` inside a cell is an escaped pipe)."""
    return [[c.strip() for c in re.split(r"(?<!\\)\|", line.strip()[1:-1])]
            for line in table.splitlines()[2:]]


def test_results_table_has_one_row_per_quantity_and_the_papers_values():
    summary = _summary(pitch_improves=True)
    rows = _rows(report.format_results_table(summary))
    assert all(len(r) == 5 for r in rows)
    assert len(rows) == 3 + 6 + 3 + 8 + 1
    by_name = {r[0]: r[1:] for r in rows}
    assert by_name["Pitch error RMS [rad]"] == ["0.0157", "4.5e-05", "0.0229", "6e-05"]
    assert by_name["X position error max [m]"][0] == "0.0111"
    assert by_name["Z position error RMS [m]"][2] == "0.005"
    assert by_name["Pitching stiffness K_ββ range [N m/rad]"][0] == "8300 – 8700"
    assert by_name["Pitching stiffness K_ββ range [N m/rad]"][2] == "7600 – 8000"
    # (6e-5 - 4.5e-5) / 6e-5 = 25 %.
    assert by_name["RMS reduction vs min-tension, pitch [%]"][:2] == ["31.44 %", "+25.0 %"]
    assert by_name["Desired tension range, w8 [N]"][1] == "10.0 – 1200.0"


def test_note_says_plainly_which_claims_are_not_reproduced():
    worse = report.render_note(_summary(pitch_improves=False))
    assert "pitch RMS **rises** by 25.0 %" in worse
    assert "lower pitch RMS error with the stiffness criterion is not reproduced" in worse
    assert "pitch-stiffness gain (7600–8000 → 8300–8700 N m/rad) is not reproduced" in worse
    assert "(docs/model.md §12) Table 1" in worse and "(docs/model.md §12) The paper" in worse
    assert "**desired** pose" in worse
    better = report.render_note(_summary(pitch_improves=True))
    assert "pitch RMS drops by 25.0 %" in better
    assert "RMS error with the stiffness criterion is not reproduced" not in better


def test_update_readme_replaces_only_the_marked_block(tmp_path):
    summary = _summary(pitch_improves=True)
    section = report.render_readme_section(summary)
    assert "| Quantity |" in section
    # The ignored results/ folder is named, never linked (a link would be dead on GitHub).
    assert "`results/figures/` (`fig8_pitch.png`)" in section and "](results/" not in section
    readme = tmp_path / "README.md"
    before, after = "# Title\n\nIntro.\n\n", "\n\n## Next\nText.\n"
    readme.write_text(before + report.README_START + "\nold table\n" + report.README_END + after)
    assert report.update_readme(readme, summary) is True
    text = readme.read_text()
    assert text.startswith(before + report.README_START + "\n")
    assert text.endswith(report.README_END + after)
    assert "old table" not in text
    inner = text[text.index(report.README_START) + len(report.README_START):
                 text.index(report.README_END)]
    assert inner.strip() == section.strip()
    assert report.update_readme(readme, section) is False  # idempotent
    assert readme.read_text() == text


@pytest.mark.parametrize("content", ["no markers\n",
                                     report.README_END + "\n" + report.README_START + "\n",
                                     report.README_START * 2 + report.README_END])
def test_update_readme_refuses_bad_markers(tmp_path, content):
    readme = tmp_path / "README.md"
    readme.write_text(content)
    with pytest.raises(ValueError, match="marker"):
        report.update_readme(readme, "table")
    assert readme.read_text() == content


def test_write_json_turns_numpy_and_nan_into_plain_json(tmp_path):
    path = tmp_path / "s.json"
    report.write_json(path, {"a": np.float64(1.5), "b": float("nan"), "c": np.int64(3),
                             "d": [np.bool_(True), (1, 2)]})
    assert json.loads(path.read_text()) == {"a": 1.5, "b": None, "c": 3, "d": [True, [1, 2]]}


def _health(verdict, name="tension_above_max"):
    level = "ok" if verdict == "ok" else verdict
    return {"verdict": verdict, "fired": [] if verdict == "ok" else [name],
            "checks": [{"name": name, "level": level, "message": "w3 above t_max for 1.2 s",
                        "rule": "sustained: 1.2 s > brief_duration 0.05 s"}]}


def test_report_opens_with_the_verdicts_and_hides_the_table_under_a_fail():
    summary = _summary(pitch_improves=True)
    summary["health"] = {"stiffness": _health("ok"), "min_tension": _health("ok")}
    text = report.render_report(summary)
    assert text.index("*Run health*") < text.index("| Quantity |")
    assert "stiffness LP **ok**" in text
    # All ok: the README section is the table alone, as without health.
    no_health = _summary(pitch_improves=True)
    assert report.render_readme_section(summary) == report.render_readme_section(no_health)
    summary["health"]["min_tension"] = _health("fail")
    for text in (report.render_report(summary), report.render_readme_section(summary)):
        assert "| Quantity |" not in text
        assert "comparison table is not shown" in text and "minimum tension" in text
        assert "w3 above t_max for 1.2 s" in text and "sustained" in text
    summary["health"]["min_tension"] = _health("warn")
    section = report.render_readme_section(summary)
    assert "| Quantity |" in section and "minimum tension **warn**" in section
