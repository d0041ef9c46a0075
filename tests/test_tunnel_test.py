"""The tunnel test through the wires: the accuracy the balance reaches against the rigid-sting
truth, the files it writes, and the test files it refuses."""

import json
import os

import numpy as np
import pytest
from committed_numbers import Tolerance, compare, exact

from cdpr_drake.cli import main
from cdpr_drake.studies.tunnel_test import (
    Tare, TunnelTestError, load_tunnel_test, shipped_tunnel_tests, tunnel_test)
from cdpr_drake.studies.tunnel_test.output import derivative_table, write_tunnel_test
from cdpr_drake.systems.tunnel_motions import ForcedOscillation

BEST = "balance_fk_accelerometer_tared_ideal"
REALISTIC = "balance_fk_accelerometer_tared_realistic"


@pytest.fixture(scope="module")
def forced_pitch():
    """The shipped forced_pitch (30 m/s, k = 0.05 about alpha = 0), FK + accelerometer."""
    test = load_tunnel_test("forced_pitch")
    test.estimators = ["fk_accelerometer"]
    return tunnel_test(test)


def _relative(result, name, source):
    d = result.derivatives[name]
    truth = d["truth_commanded"]["value"]
    return (d[source]["value"] - truth) / abs(truth)


def test_shipped_tests_load_by_name():
    assert {"forced_pitch", "pitch_polar"} <= set(shipped_tunnel_tests())
    assert load_tunnel_test("pitch_polar").motion.alphas_deg[0] == -6.0


def test_truth_commanded_is_the_quasi_steady_models_derivatives(forced_pitch):
    """An independent route: pitching about O' moves the reference point A (0.035 m behind)
    down at q 0.035, so alpha_A grows by q-hat 2 (0.035) / c = 0.7 q-hat; moments about C,
    0.01 m ahead of A, add -0.1 CL. Cm_q + Cm_alphadot = cm_q - 0.1 CL_q."""
    d = forced_pitch.derivatives
    cl_alpha = d["CL_alpha"]["truth_commanded"]["value"]
    assert cl_alpha == pytest.approx(4.513, rel=1e-3)           # the finite-wing slope
    assert d["CL_q_plus_alphadot"]["truth_commanded"]["value"] == pytest.approx(
        0.7 * cl_alpha, rel=0.02)
    assert d["Cm_q_plus_alphadot"]["truth_commanded"]["value"] == pytest.approx(
        -9.96 - 0.1 * d["CL_q_plus_alphadot"]["truth_commanded"]["value"], rel=2e-3)
    assert d["Cm_alpha"]["truth_commanded"]["value"] == pytest.approx(-0.1 * cl_alpha, rel=0.01)


def test_ideal_balance_fk_accelerometer_with_tare_reaches_the_issues_accuracy(forced_pitch):
    assert forced_pitch.record["reduced_frequency"] == pytest.approx(0.05)
    assert abs(_relative(forced_pitch, "Cm_alpha", BEST)) < 0.01
    assert abs(_relative(forced_pitch, "Cm_q_plus_alphadot", BEST)) < 0.03
    # With ideal sensors the balance reads the load along the actual motion exactly.
    for name in forced_pitch.derivatives:
        assert forced_pitch.derivatives[name][BEST]["value"] == pytest.approx(
            forced_pitch.derivatives[name]["truth_actual"]["value"], rel=1e-5)


def test_realistic_intervals_contain_truth_commanded(forced_pitch):
    for name, per_source in forced_pitch.derivatives.items():
        v, truth = per_source[REALISTIC], per_source["truth_commanded"]["value"]
        assert abs(v["value"] - truth) <= v["ci95"], (name, v, truth)
        assert v["ci95"] > 10 * per_source[BEST]["ci95"]     # noise shows in the width


def test_files_have_the_keys_the_issue_names(forced_pitch, tmp_path):
    paths = write_tunnel_test(forced_pitch, str(tmp_path))
    doc = json.load(open(paths["derivatives"]))
    assert set(doc) == {"Cm_alpha", "Cm_q_plus_alphadot", "CL_alpha", "CL_q_plus_alphadot",
                        "motion", "airspeed", "air_density", "area", "chord", "span",
                        "reduced_frequency", "moment_reference_point"}
    assert set(doc["motion"]) == {"axis", "mean_deg", "amplitude_deg", "frequency_hz", "cycles"}
    assert set(doc["Cm_alpha"][BEST]) == {"value", "ci95"}
    assert {"truth_commanded", "truth_actual", BEST, REALISTIC,
            "balance_fk_accelerometer_ideal"} <= set(doc["Cm_alpha"])
    assert os.path.getsize(paths["loop_figure"]) > 10_000
    assert "| truth_commanded |" in open(paths["summary"]).read()


# ---- yaw, roll and heave through the wires --------------------------------------------------

IDEAL = "balance_fk_accelerometer_tared_ideal"


def _axis_test(axis, amplitude, frequency_hz):
    """forced_pitch's scenario, overrides, moment reference point C and tare with a forced
    oscillation of ``axis``: three cycles (one discarded) between one-cycle ramps, ideal
    sensors, FK + accelerometer; checked against the rig as a test file is."""
    from cdpr_drake.studies.tunnel_test.config import check_tunnel_test

    test = load_tunnel_test("forced_pitch")
    test.name = f"forced_{axis}"
    test.motion = ForcedOscillation(axis=axis, amplitude=amplitude, frequency_hz=frequency_hz,
                                    cycles=3, ramp_cycles=1, lead_in=0.2)
    test.sensor_sets, test.estimators = ["ideal"], ["fk_accelerometer"]
    check_tunnel_test(test)
    return tunnel_test(test)


def _tracking(result):
    """(amplitude ratio - 1, phase lead [rad]) of the test variable the body made against the
    command, over the reduced cycles: a least-squares first harmonic of the logged state
    (yaw psi = 2 atan2(q_z, q_w), roll phi = 2 atan2(q_x, q_w), heave z - z_home)."""
    m = result.record["motion"]
    n = len(result.time)
    t = result.time
    x = np.asarray(result.runs["wind_on"]["aircraft_state"], float)[:n]
    home = np.asarray(result.runs["wind_on"]["desired_motion"], float)[0, :3]
    if m["axis"] == "heave":
        v, amplitude = x[:, 2] - home[2], m["amplitude_m"]
    else:
        k = {"roll": 4, "yaw": 6}[m["axis"]]
        v, amplitude = 2.0 * np.arctan2(x[:, k], x[:, 3]), np.radians(m["amplitude_deg"])
    period = 1.0 / m["frequency_hz"]
    start = m["lead_in"] + (m["ramp_cycles"] + m["discard_cycles"]) * period
    end = m["lead_in"] + (m["ramp_cycles"] + m["cycles"]) * period
    inside = (t >= start - 1e-9) & (t < end - 1e-6)
    w = 2.0 * np.pi * m["frequency_hz"] * (t[inside] - m["lead_in"])
    X = np.column_stack([np.ones_like(w), np.sin(w), np.cos(w)])
    _, a_in, a_out = np.linalg.lstsq(X, v[inside], rcond=None)[0]
    phasor = (a_in + 1j * a_out) / amplitude
    return abs(phasor) - 1.0, float(np.angle(phasor))


def _aero_and_geometry(result):
    """The wind block's own model (compiled from the scenario's QuasiSteadyWind), CD and CL at
    alpha = 0 from its tables, a = 35 mm (A behind O') and d = 10 mm (C ahead of A)."""
    from cdpr_drake.model.aero import compile_aero_model
    from cdpr_drake.studies.tunnel_test.config import test_scenario

    model = compile_aero_model(test_scenario(result.test).wind)
    cl0, cd0, _ = (float(c) for c in model.coefficients(0.0))
    a = -model.reference_point[0]
    d = result.test.moment_reference_point[0] - model.reference_point[0]
    assert (a, d) == pytest.approx((0.035, 0.010))
    return model, cl0, cd0, a, d


def _assert_balance_reads_truth_actual(result):
    # Ideal sensors: the balance reads the load along the actual motion exactly (the absolute
    # floor for the derivatives whose truth is zero).
    for name, per_source in result.derivatives.items():
        assert per_source[IDEAL]["value"] == pytest.approx(
            per_source["truth_actual"]["value"], rel=1e-5, abs=1e-6), name


def _assert_near_commanded(result, tolerances):
    for name, tol in tolerances.items():
        d = result.derivatives[name]
        error = d[IDEAL]["value"] - d["truth_commanded"]["value"]
        assert abs(error) <= tol, (name, d[IDEAL]["value"], d["truth_commanded"]["value"], tol)


def _tracked_within(result, amplitude_error, phase_deg):
    """Assert the body's amplitude error and phase against the command are within the bounds
    the test's tolerances come from; return the phase bound [rad]."""
    eps, lead = _tracking(result)
    assert abs(eps) < amplitude_error and abs(lead) < np.radians(phase_deg), (
        eps, np.degrees(lead))
    return np.radians(phase_deg)


def _assert_truth_commanded_is(result, hand):
    """truth_commanded equals the hand values {derivative: value} to 0.2 % (1e-6 absolute for
    the zeros)."""
    for name, value in hand.items():
        assert result.derivatives[name]["truth_commanded"]["value"] == pytest.approx(
            value, rel=2e-3, abs=1e-6), name


def test_forced_yaw_through_the_wires():
    """psi = 0 +- 2 deg at 2 Hz (k = omega b / (2V) = 0.107 on the span, a seventh of the
    servo's 13.6 Hz corner).

    By hand (small angles): the free stream meets A, 35 mm behind O', at beta_A = psi +
    a psi_dot / V, and the rate r = -psi_dot. The side force CY = cy_beta beta_A lies along
    y_w; the drag CD0 along the relative wind, which turns by a psi_dot / V, so in wind axes
    CY_w = cy_beta beta_A - CD0 a psi_dot / V. About C (d = 10 mm ahead of A) the side force
    and the drag (arm d psi across the stream) add -(d / b)(CY_w - CD0 psi) to Cn. Per unit
    psi and per unit r b / (2V):
    CY_beta = cy_beta, CY_r - CY_betadot = (CD0 - cy_beta) 2a / b,
    Cn_beta = cn_beta - (d / b)(cy_beta - CD0),
    Cn_r - Cn_betadot = cn_r - cn_beta 2a / b - (d / b)(CY_r - CY_betadot)."""
    result = _axis_test("yaw", 2.0, 2.0)
    k = result.record["reduced_frequency"]
    assert k == pytest.approx(2 * np.pi * 2.0 * 0.51 / (2 * 30.0))
    model, _, cd0, a, dc = _aero_and_geometry(result)
    b = model.span
    cy_r = (cd0 - model.cy_beta) * 2 * a / b
    hand = {"CY_beta": model.cy_beta, "CY_r_minus_betadot": cy_r,
            "Cn_beta": model.cn_beta - dc / b * (model.cy_beta - cd0),
            "Cn_r_minus_betadot": model.cn_r - model.cn_beta * 2 * a / b - dc / b * cy_r}
    _assert_truth_commanded_is(result, hand)
    _assert_balance_reads_truth_actual(result)
    # The body's yaw runs 0.11 % over the command's amplitude and leads it by 0.23 deg
    # (delta = 4.1e-3 rad). A lead delta turns the phasor: it moves an out-of-phase
    # derivative by -C_beta delta / k (CY_r: 0.564 x 4.1e-3 / 0.107 = +0.022, +27 %; Cn_r:
    # -0.003, -2.3 %) and an in-phase one by C_beta eps - C_r k delta (< 0.2 %). The bounds
    # eps < 0.3 %, delta < 0.35 deg give the tolerances below (with the sway's ~0.001 in CY_r).
    delta = _tracked_within(result, 3e-3, 0.35)
    _assert_near_commanded(result, {
        "Cn_beta": 3e-3 * abs(hand["Cn_beta"]) + abs(hand["Cn_r_minus_betadot"]) * k * delta,
        "CY_beta": 3e-3 * abs(model.cy_beta) + abs(cy_r) * k * delta,
        "Cn_r_minus_betadot": abs(hand["Cn_beta"]) * delta / k + 3e-3 * abs(model.cn_r),
        "CY_r_minus_betadot": abs(model.cy_beta) * delta / k + 3e-3 * abs(cy_r) + 2e-3})


def test_forced_roll_through_the_wires():
    """phi = 0 +- 2 deg at 2 Hz (k = 0.107 on the span).

    By hand: A and C lie on the roll axis (body x along the stream), so rolling changes
    neither alpha nor beta_s: Cl_phi = 0 and CY_p = 0; the roll rate gives Cl_p = cl_p; the
    lift CL0 at alpha = 0, along body z, leans to the model's right (y_w) by phi:
    CY_phi = CL0."""
    result = _axis_test("roll", 2.0, 2.0)
    k = result.record["reduced_frequency"]
    model, cl0, _, _, _ = _aero_and_geometry(result)
    hand = {"Cl_phi": 0.0, "Cl_p": model.cl_p, "CY_phi": cl0, "CY_p": 0.0}
    _assert_truth_commanded_is(result, hand)
    _assert_balance_reads_truth_actual(result)
    # The roll runs 0.11 % over the command and leads it by 0.23 deg. The lead moves
    # CY_p by CY_phi delta / k (0.158 x 4.0e-3 / 0.107 = 0.0059, against a truth of 0) and
    # Cl_phi by Cl_p k delta (1.8e-4); the amplitude scales Cl_p and CY_phi by eps. Tolerances
    # from the bounds eps < 0.3 %, delta < 0.35 deg.
    delta = _tracked_within(result, 3e-3, 0.35)
    _assert_near_commanded(result, {
        "Cl_phi": abs(model.cl_p) * k * delta,
        "Cl_p": 3e-3 * abs(model.cl_p),
        "CY_phi": 3e-3 * cl0,
        "CY_p": cl0 * delta / k})
    # The table gives the difference from a zero truth absolute, not in % of its rounding.
    row = next(line for line in derivative_table(result).splitlines()
               if line.startswith(f"| {IDEAL} |"))
    cells = dict(zip(result.derivatives, row.strip("| ").split(" | ")[1:]))
    assert cells["Cl_phi"].endswith(" absolute)") and cells["CY_p"].endswith(" absolute)")
    assert cells["Cl_p"].endswith(" %)") and cells["CY_phi"].endswith(" %)")
    assert result.record["motion"]["amplitude_deg"] == 2.0 and "amplitude_deg" not in result.record


def test_forced_heave_through_the_wires():
    """z = 0 +- 5 mm at 4.775 Hz (k = 0.05 on the chord, as forced_pitch; the plunge
    velocity gives alpha = -z_dot / V up to 0.29 deg).

    By hand: the relative wind tilts by alpha, so the drag CD0 along it adds CD0 alpha to the
    lift in wind axes: CL_alpha = a_L + CD0 (a_L the tables' slope at 0); about C, 0.1 c
    ahead of A, Cm_alpha = dCm/dalpha - (d / c) CL_alpha; the quasi-steady model has no
    alpha_dot term: CL_alphadot = Cm_alphadot = 0."""
    result = _axis_test("heave", 0.005, 4.7746482927568605)
    k = result.record["reduced_frequency"]
    assert k == pytest.approx(0.05)
    model, _, cd0, _, dc = _aero_and_geometry(result)
    h = np.radians(0.25)
    (cl_p, _, cm_p), (cl_m, _, cm_m) = model.coefficients(h), model.coefficients(-h)
    cl_alpha = (cl_p - cl_m) / (2 * h) + cd0
    hand = {"CL_alpha": cl_alpha,
            "Cm_alpha": (cm_p - cm_m) / (2 * h) - dc / model.chord * cl_alpha,
            "CL_alphadot": 0.0, "Cm_alphadot": 0.0}
    _assert_truth_commanded_is(result, hand)
    _assert_balance_reads_truth_actual(result)
    # The heave falls 0.34 % short of the command and lags it by 0.39 deg; the body
    # also pitches by 1.8e-5 rad (0.4 % of the plunge's alpha). The lag puts CL_alpha
    # alpha-hat's out-of-phase load in phase: CL_alphadot moves by CL_alpha delta / k (4.54 x
    # 6.8e-3 / 0.05 = 0.62; the pitch takes 0.15 of it back, -0.47 in the run), Cm_alphadot by
    # 0.08 (the pitch's cm_q adds to Cm_alpha's 0.06). The amplitude and the pitch move
    # CL_alpha and Cm_alpha by 0.7-0.9 %. Tolerances from eps < 0.6 %, delta < 0.5 deg, with
    # 1.5 times the single-axis figure for the pitch the body adds.
    delta = _tracked_within(result, 6e-3, 0.5)
    _assert_near_commanded(result, {
        "CL_alpha": 2 * 6e-3 * cl_alpha, "Cm_alpha": 2 * 6e-3 * abs(hand["Cm_alpha"]),
        "CL_alphadot": 1.5 * cl_alpha * delta / k,
        "Cm_alphadot": 1.5 * abs(hand["Cm_alpha"]) * delta / k})


POLAR = """
name: short_polar
scenario: paper_section6
overrides: ["tension.period=0.002", "reference_period=0.002"]
motion: !PitchPause {alphas_deg: [-4.0, 0.0, 4.0, 8.0], dwell: 0.6, transition: 0.3}
moment_reference_point: [-0.025, 0.0, 0.0]
reduction: {averaging_window: 0.3}
sensor_sets: [ideal]
estimators: [fk_accelerometer]
"""


def test_pitch_pause_polar_through_the_command_line(tmp_path, capsys):
    path = tmp_path / "short_polar.yaml"
    path.write_text(POLAR)
    assert main(["tunnel-test", str(path), "--output", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "| alpha [deg] |" in out
    rows = [line.split(",") for line in open(tmp_path / "out" / "polar.csv")][1:]
    table = {(float(r[0]), r[1]): [float(x) for x in r[2:]] for r in rows}
    alphas = [-4.0, 0.0, 4.0, 8.0]
    for c in (0, 8):                       # CL and Cm columns (value, ci95 pairs)
        truth = np.array([table[a, "truth_commanded"][c] for a in alphas])
        span = truth.max() - truth.min()
        measured = np.array([table[a, BEST][c] for a in alphas])
        assert np.all(np.abs(measured - truth) <= 0.005 * span), (c, measured, truth)
    assert os.path.getsize(tmp_path / "out" / "figures" / "polar.png") > 10_000


def test_a_tare_with_another_motion_is_refused():
    from cdpr_drake.studies.tunnel_test.config import check_tunnel_test

    test = load_tunnel_test("forced_pitch")
    test.tare = Tare(motion=ForcedOscillation(amplitude=1.0))
    with pytest.raises(TunnelTestError, match=r"tare.motion is .*not the test's motion"):
        check_tunnel_test(test)


@pytest.mark.parametrize("yaml_motion, match", [
    ("!ForcedOscillation {frequency_hz: 25.0, amplitude: 0.2, cycles: 3, ramp_cycles: 1}",
     r"motion \(!ForcedOscillation\)\.frequency_hz is 25 Hz, above what the servo"),
    ("!PitchPause {alphas_deg: [0.0, 20.0], dwell: 0.5, transition: 0.5}",
     r"motion \(!PitchPause\)\.alphas_deg reach alpha = 0 \.\. 20 deg, beyond the wind's"),
    ("!PitchPause {alphas_deg: [0.0, 5.0], dwell: 0.5, transition: 0.5, position: [0, 0, 1.9]}",
     r"motion \(!PitchPause\) needs at t = 0 s .* no tensions"),
])
def test_a_wrong_test_file_is_refused_at_load_naming_the_field(tmp_path, yaml_motion, match):
    # A base scenario beside the test file (named relative to it) with tables to +-11.5 deg.
    (tmp_path / "tables.yaml").write_text(
        "wind: !QuasiSteadyWind {alpha_table: [-0.2, 0.2], cl_table: [-0.8, 1.0], "
        "cd_table: [0.05, 0.05], cm_table: [0.02, 0.02]}\n")
    path = tmp_path / "wrong.yaml"
    path.write_text(f"scenario: tables.yaml\nmotion: {yaml_motion}\n")
    with pytest.raises(TunnelTestError, match=match):
        load_tunnel_test(str(path))


def test_criterion_study_splits_the_error_and_minimum_tension_tracks_closer(tmp_path):
    from cdpr_drake.studies.tunnel_test.study import criterion_study, study_text, write_study

    rows = criterion_study(ks=(0.05,), airspeeds=(30.0,), sensor_sets=("ideal",), cycles=3)
    assert {r["criterion"] for r in rows} == {"stiffness", "min_tension"}
    damping = {r["criterion"]: r for r in rows if r["derivative"] == "Cm_q_plus_alphadot"}
    # With ideal sensors the balance adds nothing: its error is the tracking.
    for r in damping.values():
        assert abs(r["balance_ideal"]) < 1e-4 * abs(r["truth_commanded"])
    # The stiffness criterion's high tensions make the body follow the command less closely.
    assert abs(damping["min_tension"]["tracking"]) < abs(damping["stiffness"]["tracking"])
    assert "Mean |tracking error|" in study_text(rows)
    assert os.path.getsize(write_study(rows, str(tmp_path))["figure"]) > 10_000


def _two_repeats(workers=0):
    test = load_tunnel_test("forced_pitch")
    test.sensor_sets, test.estimators = ["realistic"], ["fk_accelerometer"]
    test.motion.cycles, test.repeats, test.workers = 3, 2, workers
    return tunnel_test(test)


@pytest.fixture(scope="module")
def two_repeats():
    return _two_repeats()


def test_seeded_repeats_report_the_mean_and_the_spread(two_repeats):
    result = two_repeats
    values = [r["Cm_alpha"][REALISTIC]["value"] for r in result.repeats]
    assert len(values) == 2 and values[0] != values[1]      # another noise draw
    combined = result.derivatives["Cm_alpha"][REALISTIC]
    assert combined["value"] == pytest.approx(np.mean(values))
    # t(0.975, 1) = 12.71 times the standard error of two values.
    assert combined["ci95"] == pytest.approx(12.706 * abs(values[0] - values[1]) / 2, rel=1e-3)
    assert combined["repeats"] == 2


def test_repeats_on_a_dask_worker_equal_the_repeats_in_this_process(two_repeats):
    """The repeats run through the sweep's Dask client: a worker process draws the same
    seeded noise and measures the same derivatives as this process."""
    on_dask = _two_repeats(workers=1)
    for name, per_source in two_repeats.derivatives.items():
        assert on_dask.derivatives[name][REALISTIC]["value"] == pytest.approx(
            per_source[REALISTIC]["value"], rel=1e-12, abs=1e-15), name


# ---- the README's tunnel-test tables ---------------------------------------------------------

#: Each cell holds a value, its 95 % half-width and its difference from truth_commanded in %;
#: the half-widths of a held or noise-free quantity are rounding noise (1e-17 .. 1e-8): an
#: absolute floor of 1e-6 beside the relative 1e-6.
TUNNEL_README_TOLERANCE = Tolerance(rel=1e-6, abs=1e-6)


def _readme_section(kind):
    from cdpr_drake.studies.tunnel_test.output import README_MARKERS

    start, end = README_MARKERS[kind]
    with open(os.path.join(os.path.dirname(os.path.dirname(__file__)), "README.md")) as f:
        text = f.read()
    return text[text.index(start) + len(start):text.index(end)].strip("\n")


def test_readme_derivative_table_is_what_the_test_measures_today(forced_pitch):
    """The README's forced_pitch table is pasted by `cdpr-drake tunnel-test forced_pitch
    --update-readme`: every number of it is today's within TUNNEL_README_TOLERANCE."""
    from cdpr_drake.studies.tunnel_test.output import derivative_table, readme_sources

    fresh = (f"`cdpr-drake tunnel-test forced_pitch`:\n\n"
             f"{derivative_table(exact(forced_pitch), readme_sources(forced_pitch))}")
    problems = compare(_readme_section("oscillation"), fresh, default=TUNNEL_README_TOLERANCE,
                       what="README.md, tunnel-test derivatives")
    assert not problems, "\n".join(problems)


def test_readme_polar_table_is_what_the_test_measures_today():
    from cdpr_drake.studies.tunnel_test.output import (
        README_POLAR_IMAGE, polar_table, readme_sources)

    test = load_tunnel_test("pitch_polar")
    test.estimators = ["fk_accelerometer"]  # the README's columns
    result = tunnel_test(test)
    fresh = (f"`cdpr-drake tunnel-test pitch_polar`:\n\n"
             f"{polar_table(exact(result), sources=readme_sources(result))}\n\n"
             f"![Polars of the pitch-pause test, each source]({README_POLAR_IMAGE})")
    problems = compare(_readme_section("polar"), fresh, default=TUNNEL_README_TOLERANCE,
                       what="README.md, tunnel-test polar")
    assert not problems, "\n".join(problems)
