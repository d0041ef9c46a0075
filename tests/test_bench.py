"""cdpr_drake.bench on tiny sizes: the structure of its results and the agreement figures
(speed is only reported by the benchmark itself, never asserted)."""

import json
import math
import os

import numpy as np
import pytest

from cdpr_drake import bench
from cdpr_drake.bench.batch_api import batch_benchmark
from cdpr_drake.bench.tension_solvers import manoeuvre_poses, tension_benchmark
from cdpr_drake.model.rig import load_rig
from cdpr_drake.scenario.scenario import load_scenario
from cdpr_drake.sim.results import Results, signal_columns

RIG = load_rig()
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _tiny(duration=0.05):
    s = load_scenario()
    s.duration = duration
    return s


def _fake_results(pitch_error, x_error, z_error, dt=0.002):
    """A Results with hand-made logs: desired pose fixed, actual = desired + errors."""
    n = len(pitch_error)
    time = np.arange(n) * dt
    desired = np.zeros((n, 19))
    desired[:, 0:3] = RIG.home_position
    desired[:, 3] = 1.0
    state = np.zeros((n, 13))
    state[:, 0:3] = desired[:, 0:3]
    state[:, 0] += x_error
    state[:, 2] += z_error
    state[:, 3] = 1.0
    rpy_d = np.zeros((n, 3))
    rpy_d[:, 1] = 0.1
    rpy = rpy_d.copy()
    rpy[:, 1] += pitch_error
    signals = {"aircraft_rpy": rpy, "desired_rpy": rpy_d, "aircraft_state": state,
               "desired_motion": desired}
    return Results(time, signals, signal_columns(RIG), "", {})


def test_accuracy_against_hand_computed_rms():
    rng = np.random.default_rng(0)
    e = rng.normal(size=(3, 200)) * np.array([[1e-4], [2e-5], [5e-5]])
    ref = _fake_results(*e)
    run = _fake_results(1.02 * e[0], e[1], 0.99 * e[2])   # pitch RMS +2 %, Z RMS -1 %
    acc = bench.accuracy_against(run, ref)
    assert acc["common_samples"] == 200
    assert acc["pitch_err_rms"] == pytest.approx(1.02 * np.sqrt(np.mean(e[0] ** 2)), rel=1e-9)
    assert acc["pitch_err_rms_diff_percent"] == pytest.approx(2.0, rel=1e-6)
    assert acc["x_err_rms_diff_percent"] == pytest.approx(0.0, abs=1e-6)
    assert acc["z_err_rms_diff_percent"] == pytest.approx(1.0, rel=1e-6)
    assert acc["max_rms_diff_percent"] == pytest.approx(2.0, rel=1e-6)
    assert acc["max_pitch_diff"] == pytest.approx(0.02 * np.abs(e[0]).max(), rel=1e-6)
    assert acc["max_position_diff"] == pytest.approx(0.01 * np.abs(e[2]).max(), rel=1e-5)
    # Only common log times count: a run logged every 4 ms uses every other sample.
    coarse = _fake_results(e[0][::2], e[1][::2], e[2][::2], dt=0.004)
    acc2 = bench.accuracy_against(coarse, ref)
    assert acc2["common_samples"] == 100
    assert acc2["max_pitch_diff"] == pytest.approx(0.0, abs=1e-15)


def test_accuracy_against_runs_without_common_times():
    e = np.full((3, 10), 1e-4)
    ref = _fake_results(*e)
    shifted = _fake_results(*e)
    shifted.time = ref.time + 0.001                       # between the reference's samples
    acc = bench.accuracy_against(shifted, ref)
    assert acc["common_samples"] == 0
    assert acc["max_rms_diff_percent"] == math.inf
    assert math.isnan(acc["pitch_err_rms"]) and math.isnan(acc["max_pitch_diff"])


def test_fastest_within_picks_the_quickest_accurate_row():
    rows = [{"name": "a", "wall_time": 1.0, "max_rms_diff_percent": 0.1, "stable": True},
            {"name": "b", "wall_time": 0.5, "max_rms_diff_percent": 2.0, "stable": True},
            {"name": "c", "wall_time": 0.7, "max_rms_diff_percent": 0.9, "stable": True},
            {"name": "d", "wall_time": 0.1, "max_rms_diff_percent": 0.0, "stable": False}]
    assert bench.fastest_within(rows, 1.0)["name"] == "c"
    assert bench.fastest_within(rows, 0.05) is None


def test_configure_sets_the_simulator_fields_on_a_copy():
    s = load_scenario()
    setting = bench.IntegratorSetting("x", "runge_kutta2", max_step_size=5e-4,
                                      use_error_control=False, log_period=0.01)
    c = bench.configure(s, setting)
    assert (c.simulator_config.integration_scheme, c.simulator_config.max_step_size,
            c.simulator_config.use_error_control, c.log_period) == ("runge_kutta2", 5e-4,
                                                                     False, 0.01)
    assert s.simulator_config.integration_scheme == "runge_kutta3" and s.log_period == 0.002


def test_an_unknown_criterion_or_setting_is_named_in_the_error():
    with pytest.raises(ValueError, match=r"criterion is 'paper'.*'stiffness', 'min_tension'"):
        bench.manoeuvre_benchmark(_tiny(), {}, criteria=("paper",))
    with pytest.raises(ValueError, match=r"setting_name is 'rk4'.*'rk3_2e-4_max1.25ms'"):
        bench.long_run_memory(0.05, setting_name="rk4")


def test_short_runs_agree_with_the_reference():
    s = _tiny(0.05)
    refs, ref_stats = bench.reference_runs(s, criteria=("stiffness",))
    ref = refs["stiffness"]
    assert len(ref.time) == 26                            # 0.05 s logged every 2 ms
    # The reference against itself: zero differences.
    same = bench.accuracy_against(ref, ref)
    assert same["max_rms_diff_percent"] == 0.0 and same["max_pitch_diff"] == 0.0
    rows = bench.work_precision(s, ref, [c for c in bench.WORK_PRECISION_CONFIGS
                                         if c.name in ("rk3_1e-4_max1.25ms",
                                                       "rk3_fixed_1ms")])
    for row in rows:
        assert row["stable"]
        assert row["max_rms_diff_percent"] < 1.0
        assert row["max_pitch_diff"] < 1e-4 and row["max_position_diff"] < 1e-4
        assert row["derivative_evaluations"] > 0 and row["steps"] > 0
        assert row["peak_rss_mb"] > 0
    man = bench.manoeuvre_benchmark(s, refs, criteria=("stiffness",))
    entry = man["stiffness/default"]
    assert entry["simulated_time"] == pytest.approx(0.05)
    assert entry["accuracy"]["max_rms_diff_percent"] < 1.0
    assert entry["us_per_derivative"] == pytest.approx(
        entry["wall_time"] * 1e6 / entry["derivative_evaluations"])
    assert ref_stats["stiffness"]["derivative_evaluations"] > entry["derivative_evaluations"]
    # The default keeps the wire mode: held to 2 % pointwise over the whole run.
    assert entry["accuracy_limits"] == {"pitch_pointwise_percent": 2.0}
    assert entry["accuracy_ok"] == (entry["accuracy"]["pitch_pointwise_percent"] <= 2.0)
    # The entry is the fastest of its repeats, all of which are listed.
    assert len(entry["wall_times"]) == 3 and entry["wall_time"] == min(entry["wall_times"])


def test_an_unstable_setting_is_reported_not_raised():
    # RK2 at 2 ms diverges on the ~1300 rad/s mode.
    s = _tiny(0.3)
    refs, _ = bench.reference_runs(s, criteria=("stiffness",))
    row = bench.work_precision(s, refs["stiffness"], [bench.IntegratorSetting(
        "rk2_2ms", "runge_kutta2", max_step_size=2e-3, use_error_control=False)])[0]
    assert not row["stable"]
    assert bench.fastest_within([row]) is None


def test_tension_benchmark_methods_agree():
    out = tension_benchmark(_tiny(4.0), RIG, n_poses=20, repeats=1)
    assert out["poses"] == 20 and out["feasible_poses"] == 20
    methods = out["methods"]
    assert set(methods) >= {"stiffness_lp", "stiffness_lp_rebuilt", "paper", "polygon",
                            "min_tension", "scipy_linprog_highs"}
    for key in ("stiffness_lp_rebuilt", "polygon", "scipy_linprog_highs"):
        assert methods[key]["max_rel_objective_diff"] < 1e-9, key
        assert methods[key]["feasibility_disagreements"] == 0
    assert methods["paper"]["max_rel_objective_diff"] < 1e-7
    assert all(m["us_per_solve"] > 0 for m in methods.values())


def test_manoeuvre_poses_balance_the_feedforward_wrench():
    from cdpr_drake.model.tension import make_tension_solver

    problems = manoeuvre_poses(_tiny(4.0), RIG, n_poses=5)
    solver = make_tension_solver(RIG)
    for p in problems:
        np.testing.assert_allclose(p.geometry.J @ p.N, 0.0, atol=1e-12)
        res = solver.solve(p.geometry, p.F, p.eta, p.phi, p.N)
        np.testing.assert_allclose(p.geometry.J @ res.tensions + p.F, 0.0, atol=1e-8)
    # Pitch runs along the ramp: pi/30 at t = 0 to pi/30 - 4 pi/45 at t = 4 s.
    R0, R1 = problems[0].geometry.rotation, problems[-1].geometry.rotation
    assert math.atan2(-R0[2, 0], R0[0, 0]) == pytest.approx(math.pi / 30, abs=1e-12)
    assert math.atan2(-R1[2, 0], R1[0, 0]) == pytest.approx(math.pi / 30 - 4 * math.pi / 45,
                                                            abs=1e-12)


def test_batch_benchmark_agreement():
    out = batch_benchmark(RIG, n=1000, repeats=1, check=50)
    assert out["poses"] == 1000 and out["feasibility_method"] == "fourier-motzkin"
    ck = out["check"]
    assert ck["poses"] == 50 and ck["feasibility_agreement"] == 50
    assert ck["max_geometry_diff"] < 1e-12 and ck["max_projector_diff"] < 1e-10
    assert ck["max_rel_k_beta_beta_diff"] < 1e-10
    assert set(out["timings"]) == {"geometry_and_J", "null_space", "feasibility_gravity",
                                   "k_beta_beta_min_norm", "all_together"}


def test_block_timings_cover_every_block():
    out = bench.block_timings(_tiny(0.05), n=50, repeats=1, t_sample=0.02)
    assert set(out["per_evaluation_us"]) == set(bench.DERIVATIVE_PATH_OUTPUTS)
    assert "tension_optimizer" in out["per_sample_us"]
    assert out["diagram_derivative_us"] > 0
    assert out["log_sample_us"] >= 0.0
    # Which of the two log samples costs more is a measurement for make bench, not a test: at
    # 50 calls on a shared machine their order flips.
    assert out["log_sample_inside_step_us"] > 0.0


def test_time_budget_adds_up_the_per_call_costs():
    s = load_scenario()   # 4 s, tension and reference at 100 Hz, logging every 2 ms
    entry = {"wall_time": 1.0, "derivative_evaluations": 10000, "log_period": 0.01}
    blocks = {"diagram_derivative_us": 40.0, "log_sample_us": 30.0,
              "per_sample_us": {"tension_optimizer": 200.0, "joint_reference": 10.0}}
    tb = bench.time_budget(entry, blocks, s)
    assert tb["counts"] == {"derivative_evaluations": 10000, "tension_samples": 401,
                            "reference_samples": 401, "log_samples": 401}
    sec = tb["seconds"]
    assert sec["derivatives"] == pytest.approx(0.4)
    assert sec["tension_samples"] == pytest.approx(401 * 200e-6)
    assert sec["reference_samples"] == pytest.approx(401 * 10e-6)
    assert sec["logging"] == pytest.approx(401 * 30e-6)
    assert sum(sec.values()) == pytest.approx(1.0)
    assert sum(tb["fraction"].values()) == pytest.approx(1.0)
    assert tb["estimated_over_wall"] == pytest.approx(1.0 - sec["other"])
    # Per-call costs that add up to more than the wall time leave nothing, not less, for other.
    slow = bench.time_budget({**entry, "wall_time": 0.3}, blocks, s)
    assert slow["seconds"]["other"] == 0.0 and slow["estimated_over_wall"] > 1.0
    # Dense logging under error control: the samples fall inside steps, at that price.
    inside = {**blocks, "log_sample_inside_step_us": 55.0}
    dense = bench.time_budget({**entry, "log_mode": "dense", "error_control": True}, inside, s)
    assert dense["seconds"]["logging"] == pytest.approx(401 * 55e-6)
    fixed = bench.time_budget({**entry, "log_mode": "dense", "error_control": False}, inside, s)
    assert fixed["seconds"]["logging"] == pytest.approx(401 * 30e-6)
    # Without a log period of its own the entry logs at the scenario's 2 ms: 2001 samples.
    del entry["log_period"]
    assert bench.time_budget(entry, blocks, s)["counts"]["log_samples"] == 2001


def test_long_run_scenario_sweeps_the_papers_angles():
    s = bench.long_run_scenario(60.0)
    ramp = s.trajectory
    assert s.duration == 60.0
    assert ramp.beta_start + ramp.beta_rate * 60.0 == pytest.approx(math.pi / 30
                                                                    - 4 * math.pi / 45)


def test_long_run_in_a_fresh_process():
    out = bench.long_run_memory(0.05)
    assert out["log_samples"] == 26
    assert out["simulated_time"] == pytest.approx(0.05)
    assert out["process_peak_rss_mb"] >= out["peak_rss_mb"] > 0


def test_fresh_process_timings_include_the_set_up_and_the_run():
    out = bench.first_run_timings(overrides=("duration=0.05",))
    # Python, pydrake and numba cannot be imported in under 10 ms.
    assert out["scenario"] == "paper_section6" and out["import_s"] > 0.01
    # Each cd.simulate is the simulator's run plus set-up (load, build, health), never less.
    assert out["first_simulate_s"] > out["first_run_wall_time_s"] > 0
    assert out["warm_simulate_s"] > out["warm_run_wall_time_s"] > 0
    assert out["first_call_extra_s"] == pytest.approx(
        out["first_simulate_s"] - out["warm_simulate_s"])


def test_fresh_process_timings_say_why_they_failed():
    with pytest.raises(RuntimeError, match="fresh-process run failed"):
        bench.first_run_timings("no_such_scenario")


def test_the_sweep_part_runs_cold_and_on_a_warm_cluster():
    # One worker: the two-worker Dask path is test_sweep's; here, the part's own two sweeps.
    out = bench.sweep_benchmark(_tiny(0.05), runs=2, workers=(1,))
    assert out["runs"] == 2 and out["duration"] == 0.05 and set(out["by_workers"]) == {"1"}
    entry = out["by_workers"]["1"]
    assert entry["ok_runs"] == 2
    for kind in ("cold", "warm"):
        assert entry[f"{kind}_runs_per_minute"] == pytest.approx(
            60.0 * 2 / entry[f"{kind}_wall_time"])


def test_main_quick_writes_json_and_png(tmp_path, capsys, monkeypatch):
    calls, sweeps = [], []

    def factory(label):
        calls.append(label)
        return lambda done, total: None

    def sweep_benchmark(scenario, runs, workers):
        # Its Dask clusters are test_the_sweep_part_runs_cold_and_on_a_warm_cluster's: here,
        # what main asks of it and how it reports the answer.
        sweeps.append((scenario.duration, runs, workers))
        entry = {"cold_wall_time": 2.0, "warm_wall_time": 1.0, "cold_runs_per_minute": 60.0,
                 "warm_runs_per_minute": 120.0, "ok_runs": runs}
        return {"runs": runs, "duration": scenario.duration,
                "by_workers": {str(n): dict(entry) for n in workers}}

    monkeypatch.setattr("cdpr_drake.bench.suite.sweep_benchmark", sweep_benchmark)
    s = _tiny(0.05)
    out = bench.main(str(tmp_path), quick=True, progress_factory=factory, scenario=s)
    assert sweeps == [(0.05, 2, (1, 2))]
    data = json.loads((tmp_path / "bench.json").read_text())
    assert set(data) >= {"manoeuvre", "work_precision", "tension_block", "batch", "blocks",
                         "optimisation_log", "targets", "machine", "reference_stats"}
    assert set(data["targets"]) == set(bench.TARGETS)
    assert data["fastest_within_1_percent"] == out["fastest_within_1_percent"]
    assert set(data["manoeuvre"]) == {"stiffness/default", "min_tension/default",
                                      "stiffness/fast", "min_tension/fast"}
    fast = data["manoeuvre"]["stiffness/fast"]
    assert fast["integrator"].startswith("radau3, fixed step 10 ms")
    assert fast["log_period"] == 0.01
    assert set(data["sweep"]["by_workers"]) == {"1", "2"}
    assert all(e["ok_runs"] == data["sweep"]["runs"] for e in data["sweep"]["by_workers"].values())
    with open(tmp_path / "work_precision.png", "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    printed = capsys.readouterr().out
    for heading in ("1. The paper's manoeuvre", "2. Work-precision", "3. Tension block",
                    "4. Batch API", "5. Blocks", "7. Sweep", "Targets:"):
        assert heading in printed
    # The optimisation record is a document of the repository, named in the output.
    assert data["optimisation_log"] == "docs/performance.md" and data["optimisation_log"] in printed
    assert os.path.isfile(os.path.join(REPO, data["optimisation_log"]))
    assert any(c.startswith("reference") for c in calls) and len(calls) >= 5


def test_readme_section_lists_every_target_and_run():
    from cdpr_drake import bench

    results = {
        "machine": {"platform": "test", "cpus": 2, "drake": "1.x"}, "quick": False,
        "targets": {"polygon_us": {"what": "us per polygon solve", "target": "<= 30",
                                   "measured": 68.6, "met": False},
                    "batch_poses_per_s": {"what": "poses/s", "target": ">= 100000",
                                          "measured": 2e5, "met": True}},
        "manoeuvre": {"stiffness/default": {
            "wall_time": 1.5, "realtime_factor": 2.67, "derivative_evaluations": 13000,
            "us_per_derivative": 115.4, "integrator": "runge_kutta3, error control",
            "accuracy_ok": False,
            "accuracy": {"pitch_err_rms_diff_percent": 0.011, "pitch_pointwise_percent": 2.5,
                         "pitch_pointwise_after_0_5s_percent": 0.5}}},
        "sweep": {"runs": 8, "duration": 4.0, "by_workers": {
            "1": {"cold_runs_per_minute": 30.0, "warm_runs_per_minute": 50.0},
            "2": {"cold_runs_per_minute": 50.0, "warm_runs_per_minute": 95.5}}},
    }
    text = bench.render_readme_section(results)
    assert "| us per polygon solve | <= 30 | 68.6 | **no** |" in text
    assert "| poses/s | >= 100000 | 2e+05 | yes |" in text
    assert ("| stiffness/default | runge_kutta3, error control | 1.50 | 2.67 | 13000 | 0.011 | "
            "2.5 | 0.5 | **no** |") in text
    assert "| 8 runs of 4 s, 2 worker(s) | 50.0 | 95.5 |" in text


def test_target_table_counts_a_real_time_factor_only_with_its_accuracy():
    from cdpr_drake.bench.report import target_table

    manoeuvre = {"stiffness/default": {"realtime_factor": 12.0, "accuracy_ok": False},
                 "stiffness/fast": {"realtime_factor": 30.0, "accuracy_ok": True}}
    table = target_table({"manoeuvre": manoeuvre})
    assert table["default_realtime_factor"]["measured"] == 12.0
    assert table["default_realtime_factor"]["met"] is False    # fast enough, not accurate
    assert table["fast_realtime_factor"]["met"] is True


def test_pointwise_pitch_accuracy_by_hand():
    e = np.zeros((3, 500))
    e[0] = 1e-4 * np.sin(np.arange(500) * 0.05)
    ref = _fake_results(*e)
    bumped = e.copy()
    bumped[0, 10] += 3e-6                                  # at t = 0.02 s: 3 % of max |e|
    bumped[0, 400] += 1e-6                                 # at t = 0.8 s: 1 %
    acc = bench.accuracy_against(_fake_results(*bumped), ref)
    scale = np.max(np.abs(e[0]))
    assert acc["pitch_pointwise_percent"] == pytest.approx(100 * 3e-6 / scale, rel=1e-6)
    assert acc["pitch_pointwise_after_0_5s_percent"] == pytest.approx(100 * 1e-6 / scale,
                                                                      rel=1e-6)
    assert bench.meets_limits(acc, {"pitch_pointwise_after_0_5s_percent": 2.0})
    assert not bench.meets_limits(acc, {"pitch_pointwise_percent": 2.0})


def test_fast_setting_is_the_shipped_fast_scenario():
    s = load_scenario("paper_section6_fast")
    setting = bench.fast_setting()
    assert (setting.integration_scheme, setting.max_step_size, setting.use_error_control,
            setting.log_period) == ("radau3", 0.01, False, 0.01)
    # Aligned with the 100 Hz tension and reference samples; only the integrator and the
    # log period differ from the paper scenario.
    assert s.tension.period == s.reference_period == setting.max_step_size
    paper = load_scenario()
    for name in ("trajectory", "wind", "tension", "controller", "duration", "reference_period"):
        assert getattr(s, name) == getattr(paper, name), name
