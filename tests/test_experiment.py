"""The Section 6 experiment end to end, on a shortened (0.5 s) manoeuvre.

The same code path as ``cdpr-drake run`` (run_paper_experiment with a sensitivity case),
only shorter. The table's numbers are recomputed here from the saved logs by code
written in this file (pydrake for the rotations, the stiffness diagonal by hand from
docs/model.md §7.2), not by cdpr_drake.studies.report.
"""

import json
import os

import numpy as np
import pytest
from matplotlib.image import imread
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix

from cdpr_drake.studies.experiment import SensitivityCase, experiment_scenario, run_paper_experiment, \
    run_scenario
from cdpr_drake.model.rig import load_rig
from cdpr_drake.sim.results import Results

DURATION = 0.5
TURBULENT = SensitivityCase("30 m/s turbulent", 30.0, [1.5, 0.0, 1.5], seed=7)


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("results"))
    calls = []

    def progress_factory(label):
        calls.append([label, 0.0, 0.0])

        def progress(done, total):
            calls[-1][1:] = [done, total]
        return progress

    summary = run_paper_experiment(out, progress_factory=progress_factory, duration=DURATION,
                                   sensitivity_cases=[TURBULENT], echo=None,
                                   tunnel_tests=("forced_pitch",))
    with open(os.path.join(out, "summary.json")) as f:
        on_disk = json.load(f)
    return out, summary, on_disk, calls


def test_the_main_job_runs_the_tunnel_test_and_puts_its_derivatives_in_the_summary(experiment):
    """The summary holds what the tunnel test wrote into its folder (derivatives.json), and
    summary.md shows the table; a quick run (the README tables' fixture) runs none."""
    out, summary, on_disk, _ = experiment
    entry = on_disk["tunnel_tests"]["forced_pitch"]
    assert entry["kind"] == "oscillation" and entry["folder"] == "tunnel_tests/forced_pitch"
    with open(os.path.join(out, entry["folder"], "derivatives.json")) as f:
        written = json.load(f)
    assert entry["document"] == written
    truth = written["Cm_alpha"]["truth_commanded"]["value"]
    assert truth == pytest.approx(entry["document"]["Cm_alpha"]["truth_commanded"]["value"])
    with open(os.path.join(out, "summary.md")) as f:
        text = f.read()
    assert "## Tunnel tests through the wires" in text and f"{truth:.4g}" in text
    assert "| balance_fk_accelerometer_tared_realistic |" in text


# ---- independent recomputation --------------------------------------------------------

def _rotation(q):
    return RotationMatrix(Quaternion(q / np.linalg.norm(q))).matrix()


def _pitch(q):
    return RollPitchYaw(RotationMatrix(Quaternion(q / np.linalg.norm(q)))).pitch_angle()


def _stiffness_diagonal(rig, p, R, t):
    """K_XX, K_ZZ, K_beta_beta by hand: K_e = sum k J J^T with k = (EA + t)/l, plus
    K_g = sum t [[P/l, .], [., -[r]x P [r]x / l - [u]x [r]x]] (docs/model.md §7.2)."""
    r = rig.attachments @ R.T
    L = rig.pulleys - p - r
    l = np.linalg.norm(L, axis=1)
    u = L / l[:, None]
    k = (rig.ea + t) / l
    kxx = np.sum(k * u[:, 0] ** 2 + t * (1 - u[:, 0] ** 2) / l)
    kzz = np.sum(k * u[:, 2] ** 2 + t * (1 - u[:, 2] ** 2) / l)
    moment_y = np.cross(r, u)[:, 1]
    a = np.cross(r, np.array([0.0, 1.0, 0.0]))
    ua = np.sum(u * a, axis=1)
    geometric = (np.sum(a * a, axis=1) - ua ** 2) / l + np.sum(u * r, axis=1) - r[:, 1] * u[:, 1]
    kbb = np.sum(k * moment_y ** 2 + t * geometric)
    return kxx, kzz, kbb


def _independent_metrics(res, rig):
    dm, st = res["desired_motion"], res["aircraft_state"]
    pitch_err = np.array([_pitch(st[i, 3:7]) - _pitch(dm[i, 3:7]) for i in range(len(dm))])
    x_err, z_err = st[:, 0] - dm[:, 0], st[:, 2] - dm[:, 2]
    kd = np.array([_stiffness_diagonal(rig, dm[i, :3], _rotation(dm[i, 3:7]),
                                       res["desired_tension"][i]) for i in range(len(dm))])
    ka = np.array([_stiffness_diagonal(rig, st[i, :3], _rotation(st[i, 3:7]),
                                       res["wire_tension"][i]) for i in range(len(st))])
    out = {"pitch_err_max": np.abs(pitch_err).max(), "pitch_err_rms": np.sqrt(np.mean(pitch_err ** 2)),
           "x_err_max": np.abs(x_err).max(), "x_err_rms": np.sqrt(np.mean(x_err ** 2)),
           "z_err_max": np.abs(z_err).max(), "z_err_rms": np.sqrt(np.mean(z_err ** 2)),
           "tension_min": res["desired_tension"].min(), "tension_max": res["desired_tension"].max(),
           "torque_abs_max": np.abs(res["torque_command"]).max()}
    for j, name in enumerate(("k_xx", "k_zz", "k_beta_beta")):
        out[f"{name}_min"], out[f"{name}_max"] = kd[:, j].min(), kd[:, j].max()
    return out, kd, ka


# ---- tests --------------------------------------------------------------------------

def test_table_numbers_match_an_independent_recomputation_from_the_logs(experiment):
    out, summary, on_disk, _ = experiment
    rig = load_rig()
    series = {}
    for key in ("stiffness", "min_tension"):
        res = Results.load(os.path.join(out, on_disk["logs"][key]))
        assert res.time[-1] == pytest.approx(DURATION)
        ours, kd, ka = _independent_metrics(res, rig)
        series[key] = kd
        for name, value in ours.items():
            assert on_disk[key][name] == pytest.approx(value, rel=1e-9, abs=1e-12), (key, name)
        assert on_disk[key]["actual"]["k_xx_max"] == pytest.approx(ka[:, 0].max(), rel=1e-9)
        per_wire = np.column_stack([res["desired_tension"].min(0), res["desired_tension"].max(0)])
        np.testing.assert_allclose(on_disk[key]["tension_range_per_wire"], per_wire, rtol=1e-12)
    for name in ("pitch_err_rms", "x_err_rms", "z_err_rms"):
        s, m = on_disk["stiffness"][name], on_disk["min_tension"][name]
        assert on_disk["comparison"]["improvement_percent"][name] == pytest.approx(
            100 * (m - s) / m, rel=1e-9)
    # The checks agree with the recomputed series.
    diff = series["stiffness"] - series["min_tension"]
    checks = on_disk["comparison"]["checks"]
    assert checks["k_xx_higher_everywhere"] == bool(np.all(diff[:, 0] > 0))
    assert checks["k_zz_higher_everywhere"] == bool(np.all(diff[:, 1] > 0))
    assert checks["k_beta_beta_max_abs_difference"] == pytest.approx(np.abs(diff[:, 2]).max(),
                                                                    rel=1e-6, abs=1e-9)
    # The Markdown table shows the same numbers (3 significant digits).
    with open(os.path.join(out, "summary.md")) as f:
        md = f.read()
    row = next(line for line in md.splitlines() if line.startswith("| Pitch error RMS"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert float(cells[1]) == 0.0157 and float(cells[3]) == 0.0229
    assert float(cells[2]) == pytest.approx(on_disk["stiffness"]["pitch_err_rms"], rel=5e-3)
    assert float(cells[4]) == pytest.approx(on_disk["min_tension"]["pitch_err_rms"], rel=5e-3)


def test_summary_has_the_specified_keys_in_si_and_the_claims_hold(experiment):
    out, summary, on_disk, calls = experiment
    keys = ("k_beta_beta_min", "k_beta_beta_max", "k_xx_min", "k_xx_max", "k_zz_min", "k_zz_max",
            "pitch_err_max", "pitch_err_rms", "x_err_max", "x_err_rms", "z_err_max", "z_err_rms",
            "tension_min", "tension_max", "torque_abs_max")
    for key in ("stiffness", "min_tension"):
        for k in keys:
            assert isinstance(on_disk[key][k], float) and np.isfinite(on_disk[key][k]), (key, k)
        # SI: K_beta_beta in N m/rad is ~1e4 (not kN m/rad), errors in rad/m are << 1.
        assert 1e3 < on_disk[key]["k_beta_beta_min"] < 1e6
        assert on_disk[key]["pitch_err_max"] < 0.1 and on_disk[key]["x_err_max"] < 0.1
        # Desired tensions inside the wire limits, torques inside the motor limits.
        assert on_disk[key]["tension_min"] >= 10.0 - 1e-6
        assert on_disk[key]["tension_max"] <= 1200.0 + 1e-6
        assert on_disk[key]["torque_abs_max"] <= 15.8
    # The stiffness criterion uses more tension (wires at their upper bound, t_max less the
    # paper scenario's 15 N bound_margin) than the minimum-tension one.
    assert on_disk["stiffness"]["tension_max"] == pytest.approx(1200.0 - 15.0, abs=1e-6)
    assert on_disk["min_tension"]["tension_max"] < 100.0
    # The paper's Steps 1-4 and the LP agree (same optimum of the same LP).
    pa = on_disk["paper_algorithm"]
    assert pa["closed_loop"]["max_abs_tension_difference"] < 1e-3
    assert pa["offline"]["max_abs_tension_difference"] < 1e-3
    assert pa["offline"]["samples"] == round(DURATION / 0.01) + 1
    assert all(v["median"] > 0 for v in pa["offline"]["solve_time_us"].values())
    # One sensitivity row; progress reported once per simulation, to the end.
    assert [r["case"] for r in on_disk["sensitivity"]] == [TURBULENT.name]
    # stiffness, min_tension, paper, their wind-off tare runs (balance) + the turbulent pair
    assert len(calls) == 7
    assert all(done == pytest.approx(total) and total == pytest.approx(DURATION)
               for _, done, total in calls)
    assert summary["figures"] == on_disk["figures"]


def test_figures_exist_and_are_non_empty_png_images_of_the_right_size(experiment):
    out, _, on_disk, _ = experiment
    names = set(on_disk["figures"])
    assert {"fig4_tension_stiffness", "fig6_tension_min_tension", "fig5_7_stiffness",
            "fig8_pitch", "fig9_position_error", "wind_wrench"} <= names
    for name, rel in on_disk["figures"].items():
        path = os.path.join(out, rel)
        with open(path, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n", name
        image = imread(path)
        assert image.shape[:2] == (600, 800), (name, image.shape)  # 8 x 6 in at 100 dpi
        rgb = image[..., :3].reshape(-1, 3)
        # Not blank: a white background with several distinct colours drawn on it.
        assert rgb.std() > 0.05, name
        assert len(np.unique((rgb * 255).astype(np.uint8), axis=0)) > 20, name


def test_runs_with_the_same_seed_have_identical_logs(experiment):
    out, _, on_disk, _ = experiment
    folder = os.path.join(out, "logs", "sensitivity", "30_m_s_turbulent", "stiffness")
    saved = Results.load(folder)
    scenario = saved.scenario
    assert scenario.random_seed == 7 and list(scenario.wind.turbulence.std) == [1.5, 0.0, 1.5]
    again = run_scenario(scenario)
    assert set(again.signals) == set(saved.signals)
    np.testing.assert_array_equal(again.time, saved.time)
    for name in saved.signals:
        np.testing.assert_array_equal(again[name], saved[name], err_msg=name)
    # The turbulence does act, and another seed gives another gust history.
    calm = Results.load(os.path.join(out, on_disk["logs"]["stiffness"]))
    assert np.abs(saved["aero_wrench"] - calm["aero_wrench"]).max() > 0.1
    other = run_scenario(experiment_scenario("stiffness", scenario, seed=8))
    assert np.abs(other["aero_wrench"] - saved["aero_wrench"]).max() > 0.1


def test_the_offline_re_solve_is_the_tension_blocks_problem():
    """solve_offline poses the block's own problem (bound margin included): re-solving the
    logged desired poses with the scenario's criterion gives the logged desired tensions."""
    from cdpr_drake.studies.experiment import _tension_samples, solve_offline
    from cdpr_drake.scenario.scenario import scenario_from_yaml
    from cdpr_drake.sim.simulate import simulate

    scenario = scenario_from_yaml("duration: 0.1\nlog_period: 0.001")
    results = simulate(scenario)
    rig = load_rig()
    offline = solve_offline(results, rig, {"lp": scenario.tension.criterion}, repeats=1)
    logged = results["desired_tension"][_tension_samples(results)]
    # The log sample at a tension sample time holds the previous sample's solution (Drake
    # publishes before the discrete update of the same instant).
    np.testing.assert_allclose(offline["lp"]["tensions"][:-1], logged[1:], rtol=1e-9, atol=1e-7)
    assert offline["lp"]["tensions"].max() <= rig.t_max.max() - scenario.tension.bound_margin + 1e-6


def test_every_run_folder_has_its_replay(experiment):
    out, _, on_disk, _ = experiment
    for rel in on_disk["logs"].values():
        assert os.path.getsize(os.path.join(out, rel, "replay.html")) > 2e6, rel


def test_each_run_has_a_health_verdict_in_the_summary_and_its_log_folder(experiment):
    out, summary, on_disk, _ = experiment
    assert list(on_disk["health"]) == ["stiffness", "min_tension", "paper"]
    for key, health in on_disk["health"].items():
        assert health["verdict"] == "ok", (key, health["fired"])
        with open(os.path.join(out, "logs", key, "health.json")) as f:
            assert json.load(f) == health
    with open(os.path.join(out, "summary.md")) as f:
        text = f.read()
    assert text.index("*Run health*") < text.index("| Quantity |")


def _hand_inertial_wrench(rig, R, V, A):
    """M A + b about O' (docs/model.md §4), written out: force m (a + alpha x c + w x (w x c)),
    moment m c x a + I_O alpha + w x (I_O w), c = R c_B, I_O = R I_o R^T."""
    c = R @ rig.com
    I = R @ rig.inertia_origin @ R.T
    a, w, alpha = A[:3], V[3:], A[3:]
    force = rig.mass * (a + np.cross(alpha, c) + np.cross(w, np.cross(w, c)))
    moment = rig.mass * np.cross(c, a) + I @ alpha + np.cross(w, I @ w)
    return np.r_[force, moment]


def test_the_balance_keys_match_an_independent_recomputation_from_the_logs(experiment):
    """With ideal sensors the FK pose is the actual pose, so the ideal FK estimate at each
    sample is M A_d + b(V_d) - W_g - J t at the logged actual pose with the logged tensions,
    computed here in numpy; its errors against the logged true wrench are the summary's."""
    out, summary, on_disk, _ = experiment
    rig = load_rig()
    g = np.asarray(rig.gravity, float)
    for key in ("stiffness", "min_tension"):
        entry = on_disk[key]
        for name in ("balance_force_err_rms_fk", "balance_force_err_rms_desired",
                     "balance_moment_err_rms_fk", "balance_moment_err_rms_desired",
                     "aero_force_range", "aero_moment_range"):
            assert isinstance(entry[name], float) and np.isfinite(entry[name]), (key, name)
            assert entry[name + "_ideal"] if name.startswith("balance") else True
        res = Results.load(os.path.join(out, on_disk["logs"][key]))
        start = on_disk["balance"][key]["window"][0]
        assert start == pytest.approx(0.5 * DURATION)
        force_err, moment_err = [], []
        for k in np.flatnonzero(res.time[:-1] >= start - 1e-9):
            x, d, t = res["aircraft_state"][k], res["desired_motion"][k], res["wire_tension"][k]
            R = _rotation(x[3:7])
            r = rig.attachments @ R.T
            L = rig.pulleys - x[:3] - r
            u = L / np.linalg.norm(L, axis=1)[:, None]
            Jt = np.r_[u.T @ t, np.cross(r, u).T @ t]
            weight = rig.mass * g
            Wg = np.r_[weight, np.cross(R @ rig.com, weight)]
            e = _hand_inertial_wrench(rig, R, d[7:13], d[13:19]) - Wg - Jt - res["aero_wrench"][k]
            force_err.append(np.linalg.norm(e[:3]))
            moment_err.append(np.linalg.norm(e[3:]))
        assert entry["balance_force_err_rms_fk_ideal"] == pytest.approx(
            np.sqrt(np.mean(np.square(force_err))), rel=1e-6)
        assert entry["balance_moment_err_max_fk_ideal"] == pytest.approx(max(moment_err),
                                                                         rel=1e-6)
        window = res.time[:-1] >= start - 1e-9
        lift = res["aero_wrench"][:-1][window, 2]
        assert entry["aero_force_range"] >= lift.max() - lift.min() - 1e-12
        # From the start: the whole-run span is the logged wrench's; at t = 0 the desired-A
        # estimate (numpy here) misses the wind the tensions do not carry yet, and the
        # summary's whole-run maximum holds that miss; the accelerometer's does not.
        truth = res["aero_wrench"][:-1]
        span = np.max(truth[:, :3].max(0) - truth[:, :3].min(0))
        assert entry["aero_force_range_whole_run"] == pytest.approx(span, rel=1e-12)
        x0, t0 = res["aircraft_state"][0], res["wire_tension"][0]
        R0 = _rotation(x0[3:7])
        r = rig.attachments @ R0.T
        u = (rig.pulleys - x0[:3] - r) / np.linalg.norm(rig.pulleys - x0[:3] - r, axis=1)[:, None]
        Jt = np.r_[u.T @ t0, np.cross(r, u).T @ t0]
        weight = rig.mass * g
        Wg = np.r_[weight, np.cross(R0 @ rig.com, weight)]
        d0 = res["desired_motion"][0]
        miss = np.linalg.norm((_hand_inertial_wrench(rig, R0, d0[7:13], d0[13:19]) - Wg - Jt
                               - truth[0])[:3])
        assert miss > 0.2 * span
        assert entry["balance_force_err_max_whole_run_fk_ideal"] >= miss - 1e-6
        assert entry["balance_force_err_max_whole_run_fk_accelerometer_ideal"] < 1e-3 * span
    # The table and the README block render from the summary.
    with open(os.path.join(out, "summary.md")) as f:
        md = f.read()
    assert "## The suspension as a balance: measured load vs true load" in md
    assert "Load-measurement error in each wind" in md
    assert "Load-measurement error vs the tension sensors' errors" in md
    assert len(on_disk["balance"]["sweep"]) == 5


def test_the_sensitivity_progress_counts_every_simulated_wind():
    """The 30 m/s case reuses the main run and is not simulated: the progress numbers the
    other three 1/3, 2/3, 3/3, with no gap."""
    from cdpr_drake.studies.experiment import SENSITIVITY_CASES, sensitivity_labels

    labels = sensitivity_labels(SENSITIVITY_CASES, reused_airspeed=30.0)
    assert [case for case, _ in labels] == list(SENSITIVITY_CASES)
    assert [prefix for _, prefix in labels] == [
        "sensitivity 1/3: ", None, "sensitivity 2/3: ", "sensitivity 3/3: "]
    # Nothing to reuse (a turbulent or non-quasi-steady base wind): all four are simulated.
    assert [prefix for _, prefix in sensitivity_labels(SENSITIVITY_CASES)] == [
        f"sensitivity {k}/4: " for k in range(1, 5)]
