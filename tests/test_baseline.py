"""The model against the logs of an independent implementation of it.

tests/data holds the logs of the paper scenario as simulated by numpy blocks with separate
numba kernels (tests/data/README.md): the same model with every block's arithmetic written
another way. Rounding differences change the error-controlled integrator's step sequence, so
the runs cannot agree to rounding; they must agree to within the integrator's own error: no
logged signal may differ from the baseline by more than twice what halving the integrator's
accuracy changes it by."""

import os

import numpy as np

import cdpr_drake as cd

DATA = os.path.join(os.path.dirname(__file__), "data")
SIGNALS = ("aircraft_rpy", "aircraft_state", "wire_tension")


def _logged(results, times):
    rows = np.searchsorted(results.time, times)
    np.testing.assert_allclose(results.time[rows], times, atol=1e-12)
    return {k: results[k][rows] for k in SIGNALS}


def test_the_paper_run_reproduces_the_independent_implementations_logs():
    baseline = np.load(os.path.join(DATA, "baseline_independent_stiffness.npz"))
    scenario = os.path.join(DATA, "baseline_independent_stiffness.yaml")
    # Periodic logging (every sample ends a step), as the baseline logged, so the steps compare.
    ours = _logged(cd.simulate(scenario, overrides=("log_mode=periodic",)), baseline["time"])
    finer = _logged(cd.simulate(scenario, overrides=(
        "log_mode=periodic", f"simulator_config.accuracy={0.5 * 1e-3}")), baseline["time"])
    for key in SIGNALS:
        change = np.abs(ours[key] - baseline[key]).max()
        integrator_error = np.abs(ours[key] - finer[key]).max()
        assert change <= 2.0 * integrator_error, (key, change, integrator_error)
    # And in the units a user reads: pitch within 1e-5 rad, tensions within 0.5 N.
    assert np.abs(ours["aircraft_rpy"][:, 1] - baseline["aircraft_rpy"][:, 1]).max() < 1e-5
    assert np.abs(ours["wire_tension"] - baseline["wire_tension"]).max() < 0.5
