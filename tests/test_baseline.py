"""Today's model against the logs of the implementation it replaced.

The one-formula redesign (docs/model.md, issue 9) rewrote every block's arithmetic; the logs of
the paper scenario as simulated before it (commit c74d0bd, its numpy blocks and separate numba
kernels: an independent implementation of the same model) are kept in tests/data. Rounding
differences change the error-controlled integrator's step sequence, so the runs cannot agree
to rounding; they must agree to within the integrator's own error: no logged signal may differ
from the baseline by more than twice what halving the integrator's accuracy changes it by."""

import os

import numpy as np

import cdpr_drake as cd

DATA = os.path.join(os.path.dirname(__file__), "data")
SIGNALS = ("aircraft_rpy", "aircraft_state", "wire_tension")


def _logged(results, times):
    rows = np.searchsorted(results.time, times)
    np.testing.assert_allclose(results.time[rows], times, atol=1e-12)
    return {k: results[k][rows] for k in SIGNALS}


def test_the_paper_run_reproduces_the_pre_redesign_logs():
    baseline = np.load(os.path.join(DATA, "baseline_c74d0bd_stiffness.npz"))
    scenario = os.path.join(DATA, "baseline_c74d0bd_stiffness.yaml")
    # Logging as it was then (every sample ends a step), so the steps are comparable.
    now = _logged(cd.simulate(scenario, overrides=("log_mode=periodic",)), baseline["time"])
    finer = _logged(cd.simulate(scenario, overrides=(
        "log_mode=periodic", f"simulator_config.accuracy={0.5 * 1e-3}")), baseline["time"])
    for key in SIGNALS:
        change = np.abs(now[key] - baseline[key]).max()
        integrator_error = np.abs(now[key] - finer[key]).max()
        assert change <= 2.0 * integrator_error, (key, change, integrator_error)
    # And in the units a user reads: pitch within 1e-5 rad, tensions within 0.5 N.
    assert np.abs(now["aircraft_rpy"][:, 1] - baseline["aircraft_rpy"][:, 1]).max() < 1e-5
    assert np.abs(now["wire_tension"] - baseline["wire_tension"]).max() < 0.5
