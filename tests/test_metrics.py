"""The report's numbers (studies/metrics.py) on small hand-made logs with known answers."""

import math

import numpy as np
import pytest

from cdpr_drake.studies import metrics


def test_rms_and_improvement():
    assert metrics.rms([3.0, -4.0]) == pytest.approx(math.sqrt(12.5), rel=1e-15)
    assert metrics.improvement_percent(2.0, 1.5) == pytest.approx(25.0, rel=1e-15)
    assert metrics.improvement_percent(2.0, 3.0) == pytest.approx(-50.0, rel=1e-15)
    assert math.isnan(metrics.improvement_percent(0.0, 1.0))


def test_failed_runs_are_the_fail_verdicts():
    summary = {"health": {"a": {"verdict": "ok"}, "b": {"verdict": "fail"},
                          "c": {"verdict": "warn"}}}
    assert metrics.failed_runs(summary) == {"b": {"verdict": "fail"}}
    assert metrics.failed_runs({}) == {}


def _balance_logs(n=11):
    time = np.linspace(0.0, 1.0, n)
    truth = np.tile([10.0, 0.0, 50.0, 0.0, 2.0, 0.0], (n, 1))
    truth[:, 2] += 4.0 * time                         # lift rises by 4 N over the run
    state = np.zeros((n, 13))
    state[:, 3] = 1.0                                 # level attitude
    return time, {"aero_wrench": truth, "aircraft_state": state}


def test_balance_errors_over_the_window():
    time, logs = _balance_logs()
    error = np.array([1.0, 2.0, -2.0, 0.0, 0.3, -0.4])
    wrench = logs["aero_wrench"] + error
    motion = np.zeros((len(time), 19))
    motion[:, :7] = logs["aircraft_state"][:, :7]
    motion[:, 0] += 2e-6                              # 2 um off in x
    angle = 1e-9                                      # and 1 nrad about y
    motion[:, 3], motion[:, 5] = math.cos(angle / 2), math.sin(angle / 2)
    e = metrics.balance_errors(logs, time, wrench, motion, settle_time=0.5)
    assert e["force_err_rms"] == pytest.approx(3.0, rel=1e-12)
    assert e["force_err_max"] == pytest.approx(3.0, rel=1e-12)
    assert e["moment_err_max"] == pytest.approx(0.5, rel=1e-12)
    np.testing.assert_allclose(e["force_err_max_per_axis"], [1.0, 2.0, 2.0], rtol=1e-12)
    assert e["position_err_max"] == pytest.approx(2e-6, rel=1e-9)
    assert e["rotation_err_max"] == pytest.approx(angle, rel=1e-6)


def test_aero_ranges_and_a_window_past_the_run():
    time, logs = _balance_logs()
    r = metrics.aero_ranges(logs, time, settle_time=0.5)
    assert r["aero_force_range"] == pytest.approx(2.0, rel=1e-12)   # lift over t in [0.5, 1]
    assert r["aero_moment_range"] == 0.0
    with pytest.raises(ValueError, match="before the balance's settle time 2 s"):
        metrics.aero_ranges(logs, time, settle_time=2.0)
