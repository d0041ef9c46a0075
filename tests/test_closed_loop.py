"""The whole wind-tunnel diagram: the paper's 4-s manoeuvre under both tension criteria.

Bounds stated here (our model, docs/model.md §12): the pitch tracks the ramp to better than
1e-3 rad (measured ~2e-4 rad) and O' stays within 1 mm of home (measured ~0.2 mm);
no wire goes slack; the error-controlled RK3 default (accuracy 1e-3) agrees with a tight
RK5 reference: RMS tracking errors to 1 % (the accuracy the benchmark states), the error
signals pointwise to 5 % of their peak.
"""

import numpy as np
import pytest

from cdpr_drake.scenario.scenario import MinTensionCriterion, load_scenario
from cdpr_drake.sim.simulate import simulate
from cdpr_drake.model.stiffness import stiffness_matrix

PITCH_BOUND = 1e-3  # rad
POSITION_BOUND = 1e-3  # m


def _scenario(criterion=None):
    s = load_scenario()
    if criterion is not None:
        s.tension.criterion = criterion
    return s


@pytest.fixture(scope="module")
def stiffness_run():
    return simulate(_scenario())


@pytest.fixture(scope="module")
def min_tension_run():
    return simulate(_scenario(MinTensionCriterion()))


def _tension_samples(r, every=7):
    """(k, j) pairs: log index k at a tension sample time and the index j of the sample
    whose solution the log holds there. Logs are published at the end of a step, before
    the 10 ms discrete update at that time, so they show the value held over the
    preceding interval (computed 5 log samples of 2 ms earlier)."""
    period, log = 0.01, 0.002
    step = int(round(period / log))
    for k in range(step, len(r.time), step * every):
        assert r.time[k] == pytest.approx(round(r.time[k] / period) * period, abs=1e-9)
        yield k, k - step


def _pitch_error(r):
    return r.column("aircraft_rpy", "pitch") - r.column("desired_rpy", "pitch")


@pytest.mark.parametrize("run", ["stiffness_run", "min_tension_run"])
def test_manoeuvre_tracks_the_pitch_ramp_without_slack(run, request):
    r = request.getfixturevalue(run)
    assert r.time[-1] == pytest.approx(4.0)
    desired = r.column("desired_rpy", "pitch")
    # The ramp of the paper: pi/30 - (pi/45) t.
    np.testing.assert_allclose(desired, np.pi / 30 - np.pi / 45 * r.time, atol=1e-12)
    assert np.max(np.abs(_pitch_error(r))) < PITCH_BOUND
    position_error = r["aircraft_state"][:, :3] - r["desired_motion"][:, :3]
    assert np.max(np.abs(position_error)) < POSITION_BOUND
    assert not np.any(r["wire_slack"]), "a wire went slack"
    assert np.all(r["wire_tension"] > 0)
    # The paper scenario keeps T_d 15 N inside the limits (bound_margin), so that the wind,
    # which the feed-forward leaves out, keeps the actual tensions inside [t_min, t_max].
    assert np.all(r["wire_tension"] >= 10.0) and np.all(r["wire_tension"] <= 1200.0)
    margin = 15.0
    assert np.all(r["desired_tension"] >= 10.0 + margin - 1e-6)
    assert np.all(r["desired_tension"] <= 1200.0 - margin + 1e-6)
    assert np.all(r.column("tension_status", "feasible") == 1.0)
    assert not np.any(r["torque_saturated"])
    # The quaternion stays a unit quaternion along the run.
    q = r["aircraft_state"][:, 3:7]
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)


def test_desired_tensions_balance_the_feedforward_wrench(stiffness_run):
    """Eq. 19 along the run: J(X_d) T_d = M A_d + bias - W_g (no wind in the feed-forward)."""
    from cdpr_drake.model.dynamics import gravity_wrench, inertial_wrench
    from cdpr_drake.model.kinematics import wire_geometry
    from cdpr_drake.model.rig import load_rig
    from cdpr_drake.systems.reference import unpack_motion

    rig = load_rig()
    r = stiffness_run
    for k, j in _tension_samples(r):
        p, R, V, A = unpack_motion(r["desired_motion"][j])
        J = wire_geometry(rig, p, R).J
        lhs = J @ r["desired_tension"][k]
        rhs = inertial_wrench(rig, R, V, A) - gravity_wrench(rig, R)
        np.testing.assert_allclose(lhs, rhs, atol=1e-8)


def test_stiffness_criterion_is_stiffer_than_min_tension(stiffness_run, min_tension_run):
    from cdpr_drake.model.rig import load_rig
    from cdpr_drake.systems.reference import unpack_motion

    rig = load_rig()
    for k, j in _tension_samples(stiffness_run):
        p, R, _, _ = unpack_motion(stiffness_run["desired_motion"][j])
        K_s = stiffness_matrix(rig, p, R, stiffness_run["desired_tension"][k])
        K_m = stiffness_matrix(rig, p, R, min_tension_run["desired_tension"][k])
        assert K_s[0, 0] > K_m[0, 0] and K_s[2, 2] > K_m[2, 2]
        # K_beta_beta cannot be raised by internal tension at the home position (see README).
        assert K_s[4, 4] == pytest.approx(K_m[4, 4], rel=1e-9)


def test_rk3_default_matches_a_tight_reference(stiffness_run):
    tight = _scenario()
    tight.simulator_config.integration_scheme = "runge_kutta5"
    tight.simulator_config.accuracy = 1e-7
    ref = simulate(tight)
    np.testing.assert_allclose(ref.time, stiffness_run.time)
    e, e_ref = _pitch_error(stiffness_run), _pitch_error(ref)
    scale = np.max(np.abs(e_ref))
    assert np.max(np.abs(e - e_ref)) < 0.05 * scale
    rms, rms_ref = np.sqrt(np.mean(e**2)), np.sqrt(np.mean(e_ref**2))
    assert rms == pytest.approx(rms_ref, rel=0.01)
    pos = stiffness_run["aircraft_state"][:, :3] - ref["aircraft_state"][:, :3]
    pos_err_ref = ref["aircraft_state"][:, :3] - ref["desired_motion"][:, :3]
    assert np.max(np.abs(pos)) < 0.05 * np.max(np.abs(pos_err_ref))
