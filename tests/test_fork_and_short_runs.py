"""The library under fork, a log period longer than the run, and short runs that fail.

Each test injects the fault: a ``multiprocessing`` fork pool after ``load_rig`` (GNU OpenMP's
thread pool would end the children), ``log_period`` > ``duration``, and a 0.05-s run whose
wires are slack for all but one sample (shorter than ``brief_duration``, yet a failure).
"""

import multiprocessing
import os
import subprocess
import sys

import numpy as np
import pytest

import cdpr_drake as cd
from cdpr_drake.scenario.scenario import ScenarioError, load_scenario, scenario_to_yaml
from cdpr_drake.sim.health import SUSTAINED_FRACTION, assess
from cdpr_drake.sim.results import Results, signal_columns

RIG = cd.load_rig()


def _final_pitch(seed):
    scenario = cd.load_scenario(overrides=["duration=0.02", f"random_seed={seed}"])
    results = cd.simulate(scenario)
    return float(results.column("aircraft_rpy", "pitch")[-1]), results.complete


def test_a_fork_pool_over_simulate_after_load_rig_runs_every_child():
    cd.load_rig()  # a parallel kernel: the pool of the threading layer is running
    import numba

    assert numba.threading_layer() != "omp" or "NUMBA_THREADING_LAYER" in os.environ
    with multiprocessing.get_context("fork").Pool(2) as pool:
        # A child killed by the fork is a lost task: wait a bounded time, not for ever.
        answers = pool.map_async(_final_pitch, [0, 1], chunksize=1).get(timeout=120)
    assert [complete for _, complete in answers] == [True, True]
    assert all(np.isfinite(pitch) for pitch, _ in answers)
    # The same as in this process: the children computed the run, not garbage.
    assert answers[0][0] == pytest.approx(_final_pitch(0)[0], abs=1e-12)


def test_a_fork_after_load_rig_leaves_the_child_alive_in_a_fresh_process():
    # A fresh interpreter: no other test has chosen the layer for it.
    code = ("import os, cdpr_drake as cd\n"
            "cd.load_rig()\n"
            "pid = os.fork()\n"
            "if pid == 0:\n"
            "    cd.load_rig(); os._exit(7)\n"
            "print(os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]))\n")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_THREADING_LAYER"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "7", out.stderr
    assert "OpenMP" not in out.stderr


@pytest.mark.parametrize("log_period", [0.5, 2.0])
def test_a_log_period_longer_than_the_run_is_refused_naming_the_field(log_period):
    with pytest.raises(ScenarioError, match=r"log_period is .* longer than duration 0\.1 s"):
        load_scenario(overrides=["duration=0.1", f"log_period={log_period}"])
    load_scenario(overrides=["duration=0.1", "log_period=0.1"])  # one period: accepted


def _short_run(n, dt=0.002):
    """Logs of a healthy n-sample run at home (tensions mid-range, wires taut)."""
    s = load_scenario()
    s.duration, s.log_period = (n - 1) * dt, dt
    t = np.arange(n) * dt
    cols = signal_columns(RIG)
    sig = {name: np.zeros((n, len(c))) for name, c in cols.items()}
    for name in ("desired_motion", "aircraft_state"):
        sig[name][:, :3] = RIG.home_position
        sig[name][:, 3] = 1.0
    sig["wire_tension"][:] = 500.0
    sig["desired_tension"][:] = 500.0
    sig["wire_length"][:] = 1.0
    sig["fault_active"] = np.zeros((n, 0))
    return Results(t, sig, {**cols, "fault_active": []}, scenario_to_yaml(s), {})


def test_a_short_run_slack_for_most_of_it_fails_though_shorter_than_brief_duration():
    r = _short_run(26)  # 0.05 s: no condition can last longer than brief_duration
    r.signals["wire_slack"][1:, 2] = 1.0
    r.signals["wire_tension"][1:, 2] = 0.0
    check = assess(r, rig=RIG).check("slack")
    assert check.duration == pytest.approx(25 * 0.002)
    assert check.duration <= r.scenario.health.brief_duration
    assert check.level == "fail" and "of the run's" in check.rule


def test_a_short_run_off_its_path_for_the_whole_run_fails():
    r = _short_run(26)
    r.signals["aircraft_state"][:, 0] += 0.52  # the body 0.52 m off, every sample
    report = assess(r, rig=RIG)
    assert report.check("position_error").level == "fail" and report.verdict == "fail"


def test_a_brief_excursion_in_a_short_run_still_warns():
    r = _short_run(26)
    r.signals["wire_tension"][10:13, 2] = 1300.0  # 3 samples of 26: 6 ms, under half the run
    assert SUSTAINED_FRACTION * 26 > 3
    check = assess(r, rig=RIG).check("tension_above_max")
    assert check.level == "warn" and "brief" in check.rule


STIFF_SERVO = ["duration=0.02", "controller.kd=[1e3, 1e3, 1e3, 1e3, 1e3, 1e3, 1e3, 1e3]"]


def test_a_stiff_servo_that_makes_the_run_crawl_is_named_as_the_cause(monkeypatch, capsys):
    from cdpr_drake.sim import simulate as sim

    # The run lasts a fraction of a second, not minutes: a short window. Its pace depends on
    # the machine (~0.01-0.1x real time, steps of ~2 us): the threshold is set well above it,
    # so that the test checks the diagnosis, not the machine's speed.
    monkeypatch.setattr(sim, "PACE_WINDOW", 0.05)
    monkeypatch.setattr(sim, "CRAWL_FACTOR", 0.5)
    # sim.simulate, not cd.simulate: the module patched (another test may re-import modules).
    results = sim.simulate(load_scenario(overrides=STIFF_SERVO))
    slow = results.stats["slow"]
    assert slow["realtime_factor"] < sim.CRAWL_FACTOR
    assert "a stiff servo beyond the integrator's step" in slow["reason"]
    assert f"cdpr_drake: warning: {slow['reason']}" in capsys.readouterr().err
    # Independently: the error control settles at RK3's stability limit on the drives'
    # damping pole, h ~ 2.5 a / (kd + c) (a = 7.52e-4 kg m^2: 1.9e-6 s).
    bound = 2.5 * RIG.a[0] / (1e3 + RIG.c[0])
    assert 0.3 * bound < slow["mean_step"] < 1.5 * bound


def test_the_paper_servo_is_not_blamed_for_a_slow_run():
    from cdpr_drake.sim import simulate as sim
    from cdpr_drake.sim.diagram import build_diagram

    pace = sim._Pace(build_diagram(load_scenario(overrides=["duration=0.02"])))
    reason = pace.diagnosis(0.001, 1e-6)
    assert "stiff servo" not in reason and "a stiff or fast mode" in reason


def test_the_progress_line_shows_the_real_time_factor_collapsing(monkeypatch):
    import io

    from cdpr_drake.cli import common

    clock = iter([0.0, 1.0, 2.0, 12.0])
    monkeypatch.setattr(common.time, "perf_counter", lambda: next(clock))
    out = io.StringIO()
    bar = common.ProgressBar("stiff", stream=out)
    bar.LOG_INTERVAL = 0.0  # a line per update
    for done in (0.01, 0.02, 0.0201):
        bar(done, 1.0)
    lines = out.getvalue().splitlines()
    assert "real time" not in lines[0]
    assert lines[1].endswith("0.01x real time") and lines[2].endswith("1e-05x real time")
