"""The distribution over the remaining wires (cdpr_drake.model.tension.fault_tolerant) and the
fault-aware tension block (docs/model.md §13), against scipy's linprog and the seed rig's
facts computed by an independent model."""

import numpy as np
import pytest
from scipy.optimize import linprog

from cdpr_drake import load_rig
from cdpr_drake.model.kinematics import wire_geometry
from cdpr_drake.scenario.scenario import MinTensionCriterion, StiffnessCriterion, TensionOptimizerConfig
from cdpr_drake.sim.simulate import simulate
from cdpr_drake.model.stiffness import stiffness_matrix
from cdpr_drake.systems.tension_optimizer import TensionOptimizer
from cdpr_drake.model.tension import tension_bounds
from cdpr_drake.model.tension.fault_tolerant import (
    FaultTolerantTensions, _relaxed_bounds, best_minimum_tension)
from cdpr_drake.model.trajectory import PitchRamp

RIG = load_rig()
M = RIG.num_wires
HOME = RIG.home_position
# The weight as a wrench about O' at home (F of J t + F = 0), by hand: m g = 10.5 N down at
# C = (-0.025, 0, 0) m, so the moment is C x (0, 0, -10.5) = (0, -0.2625, 0) N m.
F_GRAVITY = np.array([0.0, 0.0, -10.5, 0.0, -0.2625, 0.0])
#: The best minimum tension of the other seven wires holding the weight at home (t <= 1200 N),
#: computed by an independent model of the seed rig [N].
FACTS = {"w1": 1.14, "w2": -0.87, "w3": -0.76, "w4": 0.0, "w5": -7.3, "w6": -7.3,
         "w7": -0.76, "w8": 0.0}


def _home_J():
    u = RIG.pulleys - HOME - RIG.attachments
    u /= np.linalg.norm(u, axis=1)[:, None]
    return np.vstack([u.T, np.cross(RIG.attachments, u).T])


def _scipy_max_min(J, F, t_max):
    m = J.shape[1]
    c = np.zeros(m + 1)
    c[-1] = -1.0
    res = linprog(c, A_ub=np.hstack([-np.eye(m), np.ones((m, 1))]), b_ub=np.zeros(m),
                  A_eq=np.hstack([J, np.zeros((6, 1))]), b_eq=-F,
                  bounds=[(None, t_max)] * m + [(None, None)], method="highs")
    assert res.success
    return res.x[-1]


def test_one_wire_loss_minimum_tensions_match_the_facts():
    J = _home_J()
    np.testing.assert_allclose(wire_geometry(RIG, HOME, np.eye(3)).J, J, atol=1e-12)
    ours = {}
    for i, name in enumerate(RIG.wire_names):
        keep = np.arange(M) != i
        ours[name] = best_minimum_tension(J[:, keep], F_GRAVITY, np.full(7, 1200.0))[0]
        assert ours[name] == pytest.approx(FACTS[name], abs=0.05), name
        assert ours[name] == pytest.approx(_scipy_max_min(J[:, keep], F_GRAVITY, 1200.0),
                                           abs=1e-6), name
    # With any one wire gone no distribution keeps the others at t_min = 10 N.
    assert max(ours.values()) < 10.0


@pytest.mark.parametrize("wire", ["w1", "w4", "w2", "w5"])
def test_redistribution_balances_the_weight_or_says_that_none_exists(wire):
    i = RIG.wire_names.index(wire)
    geo = wire_geometry(RIG, HOME, np.eye(3))
    eta, phi = tension_bounds(RIG)
    failed = np.arange(M) == i
    res = FaultTolerantTensions(RIG, StiffnessCriterion()).solve(geo, F_GRAVITY, eta, phi,
                                                                 failed)
    assert res.tensions[i] == 0.0 and res.failed == (i,)
    assert not res.feasible                        # t_min = 10 N cannot be held (the facts)
    assert res.best_min_tension == pytest.approx(FACTS[wire], abs=0.05)
    others = res.tensions[~failed]
    assert np.all(others <= phi[~failed] + 1e-6)
    if FACTS[wire] >= 0.0:
        assert res.exists and res.min_tension == pytest.approx(res.best_min_tension)
        np.testing.assert_allclose(geo.J @ res.tensions + F_GRAVITY, 0.0, atol=1e-8)
        assert others.min() >= res.best_min_tension - 1e-6
        assert res.violation == pytest.approx(10.0 - res.best_min_tension)
    else:
        assert not res.exists and "no distribution exists" in res.message
        assert np.all(others >= 0.0)               # clipped: no wire pushes


def _stiffness_slope(rig, p, weights=(0.3, 0.0, 0.3, 0.0, 0.4, 0.0)):
    """The elastic-normalised Eq. 21 objective's gradient in T, from the full stiffness
    matrix (cdpr_drake.model.stiffness, checked against finite differences of J t elsewhere):
    K is affine in T, so column i is K(e_i) - K(0)."""
    m = rig.num_wires
    K0 = np.diag(stiffness_matrix(rig, p, np.eye(3), np.zeros(m)))
    slope = np.empty(m)
    for i in range(m):
        Ki = np.diag(stiffness_matrix(rig, p, np.eye(3), np.eye(m)[i]))
        slope[i] = np.sum(np.asarray(weights) * (Ki - K0) / K0)
    return slope


def test_a_feasible_reduced_problem_runs_the_criterion_on_the_remaining_wires():
    """With t_min = 0.5 N the seven wires without w1 can hold it (best minimum 1.14 N): the
    stiffness LP over them equals scipy's LP of the same objective."""
    rig = RIG.replace(t_min=np.full(M, 0.5))
    keep = np.arange(M) != 0
    geo = wire_geometry(rig, HOME, np.eye(3))
    eta, phi = tension_bounds(rig)
    res = FaultTolerantTensions(rig, StiffnessCriterion()).solve(geo, F_GRAVITY, eta, phi,
                                                                 ~keep)
    assert res.feasible and res.exists and res.min_tension == 0.5
    reduced = rig.replace(**{k: np.asarray(getattr(rig, k))[keep] for k in (
        "pulleys", "attachments", "ea", "t_min", "t_max", "damping", "a", "c", "r", "tau_min",
        "tau_max")}, wire_names=rig.wire_names[1:])
    c = _stiffness_slope(reduced, HOME)
    ref = linprog(-c, A_eq=_home_J()[:, keep], b_eq=-F_GRAVITY,
                  bounds=list(zip(eta[keep], phi[keep])), method="highs")
    assert ref.success
    np.testing.assert_allclose(res.tensions[keep], ref.x, rtol=1e-6, atol=1e-6)
    assert res.tensions[0] == 0.0


def test_relaxed_bounds_keep_every_wire_that_can_at_its_bound():
    """The relaxation LP's optimum equals scipy's; bounds lie in [s, eta]."""
    keep = np.arange(M) != 3  # w4 lost: best minimum 0 N
    J = _home_J()[:, keep]
    eta, phi = np.full(7, 25.0), np.full(7, 1185.0)
    s = _scipy_max_min(J, F_GRAVITY, 1185.0)
    bounds = _relaxed_bounds(J, F_GRAVITY, eta, phi, s)
    # scipy: max sum z, z <= eta, z <= T, s <= T <= phi, J T = -F over x = [T, z].
    ref = linprog(np.r_[np.zeros(7), -np.ones(7)],
                  A_ub=np.hstack([-np.eye(7), np.eye(7)]), b_ub=np.zeros(7),
                  A_eq=np.hstack([J, np.zeros((6, 7))]), b_eq=-F_GRAVITY,
                  bounds=[(s, 1185.0)] * 7 + [(None, 25.0)] * 7, method="highs")
    assert ref.success
    assert bounds.sum() == pytest.approx(-ref.fun, abs=1e-4)
    assert np.all(bounds <= eta) and np.all(bounds >= s - 1e-5)
    assert np.count_nonzero(bounds > 24.99) >= 4   # most wires keep t_min + margin


# ---- the fault-aware block ----------------------------------------------------------------

def _aware(**fields):
    config = TensionOptimizerConfig(**{"fault_aware": True, **fields})
    block = TensionOptimizer(RIG, config)
    return block, block.CreateDefaultContext()


def _sample(block, ctx, t, broken=None):
    ctx.SetTime(t)
    block.GetInputPort("desired_motion").FixValue(ctx, PitchRamp(HOME)(0.0).motion_vector())
    if broken is not None:
        block.GetInputPort("wire_broken").FixValue(ctx, broken)
    block.initialize_state(ctx)
    return (block.GetOutputPort("desired_tension").Eval(ctx).copy(),
            block.GetOutputPort("tension_status").Eval(ctx).copy(),
            block.GetOutputPort("fault_status").Eval(ctx).copy())


def test_the_fault_aware_block_acts_after_the_detection_delay():
    block, ctx = _aware(fault_detection_delay=0.02)
    broken = np.eye(M)[0]
    intact, status0, fault0 = _sample(block, ctx, 0.0)   # unconnected: no fault known
    assert intact[0] > 25.0 and fault0[0] == 0.0 and fault0[2] == 1.0
    T, _, fault = _sample(block, ctx, 0.01, broken)       # seen at 0.01 s
    np.testing.assert_allclose(T, intact, rtol=1e-12)     # not yet known
    T, _, fault = _sample(block, ctx, 0.02, broken)       # 0.01 s after: still not
    np.testing.assert_allclose(T, intact, rtol=1e-12)
    T, status, fault = _sample(block, ctx, 0.03, broken)  # 0.02 s after: known
    assert T[0] == 0.0 and fault[0] == 1.0 and fault[2] == 1.0
    assert fault[1] == pytest.approx(1.14, abs=0.1)        # the relaxed minimum (~ the fact)
    assert status[0] == 0.0 and status[1] == 1.0           # counted as infeasible
    assert status[2] == pytest.approx(25.0 - fault[1], abs=1e-6)
    # The other tensions balance the same feed-forward wrench as before.
    J = wire_geometry(RIG, HOME, PitchRamp(HOME)(0.0).rotation).J
    np.testing.assert_allclose(J @ T, J @ intact, atol=1e-6)


def test_without_a_distribution_policy_fail_stops_and_keep_nearest_goes_on():
    broken = np.eye(M)[4]  # w5: best minimum -7.3 N
    block, ctx = _aware(fault_detection_delay=0.0, infeasible_policy="fail")
    with pytest.raises(RuntimeError, match=r"no tension distribution exists.*'w5'"):
        _sample(block, ctx, 0.0, broken)
    block, ctx = _aware(fault_detection_delay=0.0)
    T, status, fault = _sample(block, ctx, 0.0, broken)
    assert fault[2] == 0.0 and T[4] == 0.0 and np.all(T >= 0.0)
    # A relaxed (existing) distribution does not stop a run with policy fail.
    block, ctx = _aware(fault_detection_delay=0.0, infeasible_policy="fail")
    T, _, fault = _sample(block, ctx, 0.0, np.eye(M)[0])
    assert fault[2] == 1.0 and T[0] == 0.0


def test_fault_aware_without_faults_is_the_plain_block():
    plain = TensionOptimizer(RIG, TensionOptimizerConfig())
    pctx = plain.CreateDefaultContext()
    plain.GetInputPort("desired_motion").FixValue(pctx, PitchRamp(HOME)(0.7).motion_vector())
    pctx.SetTime(0.7)
    plain.initialize_state(pctx)
    block, ctx = _aware()
    ctx.SetTime(0.7)
    block.GetInputPort("desired_motion").FixValue(ctx, PitchRamp(HOME)(0.7).motion_vector())
    block.GetInputPort("wire_broken").FixValue(ctx, np.zeros(M))
    block.initialize_state(ctx)
    np.testing.assert_array_equal(block.GetOutputPort("desired_tension").Eval(ctx),
                                  plain.GetOutputPort("desired_tension").Eval(pctx))
    np.testing.assert_array_equal(block.GetOutputPort("tension_status").Eval(ctx),
                                  plain.GetOutputPort("tension_status").Eval(pctx))


@pytest.mark.parametrize("bad", ["tension.fault_detection_delay=-0.1",
                                 "tension.fault_min_tension_floor=.nan",
                                 "tension.fault_aware=3"])
def test_bad_fault_aware_settings_are_refused(bad):
    from cdpr_drake.scenario.scenario import ScenarioError, load_scenario

    with pytest.raises(ScenarioError, match=bad.split("=")[0].split(".")[1]):
        load_scenario(overrides=[bad])


def test_a_fault_aware_run_stops_commanding_the_broken_wire():
    r = simulate(overrides=["faults=[!WireBreak {wire: w1, time: 0.2}]", "duration=0.4",
                            "tension.fault_aware=true", "tension.fault_detection_delay=0.02",
                            "tension.criterion=!MinTensionCriterion {}"])
    t, Td = r.time, r["desired_tension"]
    assert np.all(Td[t < 0.2, 0] > 20.0)
    # Seen at the sample t = 0.21 s (the first after the break), known 0.02 s later.
    assert np.all(Td[t >= 0.235, 0] == 0.0) and np.all(Td[(t > 0.2) & (t < 0.225), 0] > 20.0)
    status = r["fault_status"]
    assert np.all(status[t >= 0.235, 0] == 1.0) and np.all(status[t >= 0.235, 2] == 1.0)
    assert np.all(status[t < 0.2, 0] == 0.0)
    assert r.column("tension_status", "infeasible_count")[-1] >= 15
    assert r.health.check("infeasible_tension").level == "fail"
    # The controller's feed-forward no longer spins the unloaded drive: its torque is the
    # PD's alone, near zero at the end.
    assert abs(r["torque_command"][-1, 0]) < 0.5
