"""TensionOptimizer: ports and feedthrough; the sampled solution equals the tension library
at the same pose with the feed-forward wrench of Eq. 19 and the bounds of Eq. 20 worked
out here; J T_d + F = 0; the 100 Hz hold; a continuous null-space basis along the paper's
trajectory; every criterion config (the three stiffness ones agree, min-tension against
scipy); the infeasible policies; the wind-estimate option."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from scipy.optimize import minimize

from cdpr_drake import load_rig
from cdpr_drake.model.dynamics import feedforward_external_wrench
from cdpr_drake.model.kinematics import wire_geometry
from cdpr_drake.scenario.scenario import (
    MinTensionCriterion, PaperCriterion, PolygonCriterion, StiffnessCriterion,
    TensionOptimizerConfig)
from cdpr_drake.systems.reference import DesiredTrajectorySource, unpack_motion
from cdpr_drake.systems.tension_optimizer import TensionOptimizer
from cdpr_drake.model.tension import distribute_tensions, make_tension_solver
from cdpr_drake.model.trajectory import PiecewisePolynomialPose, PitchRamp

RIG = load_rig()


def _config(**fields):
    """The block's config without the scenario's 15 N bound margin, so that its bounds are
    Eq. 20's exactly (the margin has its own test)."""
    return TensionOptimizerConfig(**{"bound_margin": 0.0, **fields})

M, K = RIG.num_wires, RIG.num_redundant
R_WIRE, A_DRIVE, C_DRIVE = 0.01, 7.52e-4, 1.88e-4
T_MIN, T_MAX = 10.0, 1200.0
RAMP = PitchRamp(RIG.home_position)
# A faster manoeuvre with accelerations (exact spline derivatives), so that Eq. 19's
# inertial terms and Eq. 20's torque terms are not zero.
SWAY = PiecewisePolynomialPose(
    [-0.3, 0.1, 0.35, 0.6, 1.0, 2.5],
    RIG.home_position + np.array([[0, 0, 0], [0.02, 0, 0.01], [-0.01, 0.005, -0.01],
                                  [0.015, -0.005, 0.005], [0, 0, 0], [0, 0, 0]]),
    [[0, np.pi / 30, 0], [0.03, 0.2, -0.02], [-0.02, -0.05, 0.03], [0.0, 0.1, 0.0],
     [0, 0, 0], [0, -0.05, 0]])


def _fixed(config=None, rig=RIG):
    opt = TensionOptimizer(rig, _config() if config is None else config)
    return opt, opt.CreateDefaultContext()


def _solve_at(opt, ctx, sample, t=0.0, wind=None):
    ctx.SetTime(t)
    opt.GetInputPort("desired_motion").FixValue(ctx, sample.motion_vector())
    if wind is not None:
        opt.GetInputPort("wind_estimate").FixValue(ctx, wind)
    opt.initialize_state(ctx)
    return (opt.GetOutputPort("desired_tension").Eval(ctx).copy(),
            opt.GetOutputPort("tension_status").Eval(ctx).copy())


def _drive_rates(traj, t, h=1e-6):
    """Rigid-wire motor rates theta_dot = -l_dot / r = J^T V / r, and their time difference."""
    def theta_dot(s):
        x = traj(s)
        return wire_geometry(RIG, x.position, x.rotation).J.T @ x.velocity / R_WIRE
    return theta_dot(t), (theta_dot(t + h) - theta_dot(t - h)) / (2 * h)


def _hand_bounds(rig, th_dot, th_ddot):
    """Eq. 20 with the drive model a th_dd + c th_d + r t = tau."""
    drive = A_DRIVE * th_ddot + C_DRIVE * th_dot
    return (np.maximum(T_MIN, (rig.tau_min - drive) / R_WIRE),
            np.minimum(T_MAX, (rig.tau_max - drive) / R_WIRE))


def _library(rig, traj, t, criterion=None, wind=None, **kw):
    s = traj(t)
    F = feedforward_external_wrench(rig, s.rotation, s.velocity, s.acceleration, wind)
    th_dot, th_ddot = _drive_rates(traj, t)
    return F, distribute_tensions(rig, s.position, s.rotation, F, criterion, th_dot, th_ddot,
                                  **kw)


def _diagram(traj, config=None, rig=RIG):
    b = DiagramBuilder()
    src = b.AddSystem(DesiredTrajectorySource(traj))
    opt = b.AddSystem(TensionOptimizer(rig, _config() if config is None else config))
    b.Connect(src.GetOutputPort("desired_motion"), opt.GetInputPort("desired_motion"))
    sim = Simulator(b.Build())
    return sim, opt


def _out(opt, sim, port="desired_tension"):
    return opt.GetOutputPort(port).Eval(opt.GetMyContextFromRoot(sim.get_context())).copy()


# ---- ports ------------------------------------------------------------------

def test_ports_and_no_feedthrough():
    opt = TensionOptimizer(RIG)
    assert opt.num_input_ports() == 1
    assert opt.GetInputPort("desired_motion").size() == 19
    assert opt.GetOutputPort("desired_tension").size() == M
    assert opt.GetOutputPort("tension_status").size() == 4 + M - 6
    assert not opt.HasAnyDirectFeedthrough()
    assert not opt.HasInputPort("wind_estimate")
    with_wind = TensionOptimizer(RIG, _config(include_wind_estimate=True))
    assert with_wind.GetInputPort("wind_estimate").size() == 6
    assert not with_wind.HasAnyDirectFeedthrough()
    assert opt.config.period == 0.01


def test_sampled_every_period():
    for period in (0.01, 0.025):
        attr = TensionOptimizer(RIG, _config(period=period)) \
            .GetUniquePeriodicDiscreteUpdateAttribute()
        assert attr.period_sec() == period and attr.offset_sec() == 0.0


# ---- the solution -----------------------------------------------------------

def test_the_default_bound_margin_is_the_papers_15_n_on_both_sides():
    """The default config (the paper scenario's) solves inside [eta + 15, phi - 15]: the
    library's solver given those bounds, and the upper bounds are active."""
    rig = RIG.replace(tau_max=np.full(M, 8.0), tau_min=np.full(M, -8.0))
    assert TensionOptimizerConfig().bound_margin == 15.0
    t = 0.37
    opt = TensionOptimizer(rig, TensionOptimizerConfig())
    T, status = _solve_at(opt, opt.CreateDefaultContext(), SWAY(t), t)
    s = SWAY(t)
    eta, phi = _hand_bounds(rig, *_drive_rates(SWAY, t))
    F = feedforward_external_wrench(rig, s.rotation, s.velocity, s.acceleration)
    solver = make_tension_solver(rig)
    ref = solver.solve(wire_geometry(rig, s.position, s.rotation), F, eta + 15.0, phi - 15.0)
    np.testing.assert_allclose(T, ref.tensions, rtol=1e-9, atol=1e-7)
    assert np.all(T >= eta + 15.0 - 1e-7) and np.all(T <= phi - 15.0 + 1e-7)
    assert np.any(np.abs(T - (phi - 15.0)) < 1e-6) and status[0] == 1.0


@pytest.mark.parametrize("t", [0.0, 0.37])
def test_initialize_state_equals_the_library_with_eq19_and_eq20(t):
    """Low torque limits (8 N m) make Eq. 20's torque bound (~800 N) the active one."""
    rig = RIG.replace(tau_max=np.full(M, 8.0), tau_min=np.full(M, -8.0))
    opt, ctx = _fixed(rig=rig)
    T, status = _solve_at(opt, ctx, SWAY(t), t)
    F, ref = _library(rig, SWAY, t)
    np.testing.assert_allclose(T, ref.tensions, rtol=1e-9, atol=1e-7)
    s = SWAY(t)
    J = wire_geometry(rig, s.position, s.rotation).J
    np.testing.assert_allclose(J @ T + F, 0, atol=1e-9)
    eta, phi = _hand_bounds(rig, *_drive_rates(SWAY, t))
    assert np.all(T >= eta - 1e-7) and np.all(T <= phi + 1e-7)
    # The drive terms move the torque bound: some wire sits at phi < 800 N, not at 800 N.
    at_phi = np.abs(T - phi) < 1e-6
    assert np.any(at_phi) and np.all(phi < T_MAX)
    assert np.max(np.abs(phi - 800.0)) > 1e-3
    assert status[0] == 1.0 and status[1] == 0.0 and status[2] == 0.0


def test_after_simulator_initialize_equals_the_library():
    sim, opt = _diagram(SWAY)
    sim.Initialize()
    F, ref = _library(RIG, SWAY, 0.0)
    np.testing.assert_allclose(_out(opt, sim), ref.tensions, rtol=1e-9, atol=1e-7)
    s = SWAY(0.0)
    J = wire_geometry(RIG, s.position, s.rotation).J
    np.testing.assert_allclose(J @ _out(opt, sim) + F, 0, atol=1e-9)


def test_updates_only_every_period():
    sim, opt = _diagram(RAMP)
    sim.Initialize()
    T0 = _out(opt, sim)
    sim.AdvanceTo(0.009)  # re-solved at t = 0 (same pose), then held
    np.testing.assert_allclose(_out(opt, sim), T0, rtol=1e-12)
    T0 = _out(opt, sim)
    sim.AdvanceTo(0.0099)
    np.testing.assert_array_equal(_out(opt, sim), T0)
    sim.AdvanceTo(0.013)
    T1 = _out(opt, sim)
    np.testing.assert_allclose(T1, _library(RIG, RAMP, 0.01)[1].tensions, rtol=1e-9, atol=1e-7)
    assert np.max(np.abs(T1 - _library(RIG, RAMP, 0.013)[1].tensions)) > 1e-3
    sim.AdvanceTo(0.0199)
    np.testing.assert_array_equal(_out(opt, sim), T1)
    sim.AdvanceTo(0.02)  # the sample due at 0.02 s has not been taken yet
    np.testing.assert_array_equal(_out(opt, sim), T1)
    sim.AdvanceTo(0.0201)
    np.testing.assert_allclose(_out(opt, sim), _library(RIG, RAMP, 0.02)[1].tensions,
                               rtol=1e-9, atol=1e-7)


def test_null_space_basis_stays_aligned_along_the_paper_trajectory():
    sim, opt = _diagram(RAMP)
    sim.Initialize()
    prev = None
    n_samples = 0
    for k in range(401):
        sim.AdvanceTo(k * 0.01 + 0.005)
        ctx = opt.GetMyContextFromRoot(sim.get_context())
        N = ctx.get_discrete_state(1).get_value().reshape(M, K)
        s = RAMP(k * 0.01)
        J = wire_geometry(RIG, s.position, s.rotation).J
        np.testing.assert_allclose(J @ N, 0, atol=1e-12)
        np.testing.assert_allclose(N.T @ N, np.eye(K), atol=1e-12)
        if prev is not None:
            # Aligned: the same directions as the previous sample, not just the same plane.
            assert np.linalg.norm(N.T @ prev - np.eye(K)) < 1e-3
            assert np.linalg.norm(N - prev) < 1e-2
        prev = N
        n_samples += 1
        # lambda in the status is the coordinate of T - T_bar in this basis.
        T = _out(opt, sim)
        lam = _out(opt, sim, "tension_status")[4:]
        T_bar = -np.linalg.pinv(J) @ feedforward_external_wrench(RIG, s.rotation, s.velocity,
                                                                 s.acceleration)
        np.testing.assert_allclose(N @ lam, T - T_bar, atol=1e-7)
    assert n_samples == 401


# ---- criteria -----------------------------------------------------------------

CRITERIA = {
    "stiffness": StiffnessCriterion(),
    "paper": PaperCriterion(),
    "polygon": PolygonCriterion(),
    "min_tension": MinTensionCriterion(),
}


@pytest.mark.parametrize("t", [0.0, 2.0])
def test_every_criterion_and_the_stiffness_ones_agree(t):
    results = {}
    for name, crit in CRITERIA.items():
        opt, ctx = _fixed(_config(criterion=crit))
        T, status = _solve_at(opt, ctx, SWAY(t), t)
        s = SWAY(t)
        F = feedforward_external_wrench(RIG, s.rotation, s.velocity, s.acceleration)
        J = wire_geometry(RIG, s.position, s.rotation).J
        np.testing.assert_allclose(J @ T + F, 0, atol=1e-8)
        assert status[0] == 1.0
        assert np.all(T >= T_MIN - 1e-7) and np.all(T <= T_MAX + 1e-7)
        np.testing.assert_allclose(T, _library(RIG, SWAY, t, crit)[1].tensions, rtol=1e-9,
                                   atol=1e-6)
        results[name] = T
    np.testing.assert_allclose(results["paper"], results["stiffness"], atol=1e-4)
    np.testing.assert_allclose(results["polygon"], results["stiffness"], atol=1e-6)
    assert results["min_tension"].sum() < 0.5 * results["stiffness"].sum()


@pytest.mark.parametrize("weights", [None, [1.0, 2.0, 1.0, 3.0, 1.0, 1.0, 0.5, 1.0]])
def test_min_tension_against_scipy(weights):
    opt, ctx = _fixed(_config(criterion=MinTensionCriterion(weights=weights)))
    t = 0.4
    T, _ = _solve_at(opt, ctx, SWAY(t), t)
    s = SWAY(t)
    F = feedforward_external_wrench(RIG, s.rotation, s.velocity, s.acceleration)
    J = wire_geometry(RIG, s.position, s.rotation).J
    w = np.ones(M) if weights is None else np.asarray(weights)
    eta, phi = _hand_bounds(RIG, *_drive_rates(SWAY, t))
    # Start scipy from a feasible point far from the optimum: the stiffness solution.
    x0 = _library(RIG, SWAY, t)[1].tensions
    assert np.max(np.abs(x0 - T)) > 100.0
    scale = 100.0  # N; scipy works in units of 100 N
    res = minimize(lambda x: (x * scale) @ (w * x * scale) / scale**2, x0 / scale,
                   jac=lambda x: 2 * w * x, method="SLSQP",
                   bounds=list(zip(eta / scale, phi / scale)),
                   constraints=[{"type": "eq", "fun": lambda x: J @ x + F / scale,
                                 "jac": lambda x: J}],
                   options={"ftol": 1e-15, "maxiter": 1000})
    assert res.success, res.message
    np.testing.assert_allclose(T, res.x * scale, atol=1e-5)
    assert T @ (w * T) <= (res.x * scale) @ (w * res.x * scale) + 1e-6


def test_stiffness_max_tension_step_uses_the_previous_sample():
    """With max_tension_step the block passes its held tensions as the previous ones:
    each sample equals the library given the same previous tensions and max_tension_step."""
    eps = 5.0
    crit = StiffnessCriterion(max_tension_step=eps)
    sim, opt = _diagram(SWAY, _config(criterion=crit))
    sim.Initialize()
    sim.AdvanceTo(0.001)
    prev = _out(opt, sim)
    limited = 0
    for k in range(1, 8):
        sim.AdvanceTo(k * 0.01 + 0.001)
        T = _out(opt, sim)
        _, ref = _library(RIG, SWAY, k * 0.01, crit, previous_tensions=prev)
        np.testing.assert_allclose(T, ref.tensions, rtol=1e-9, atol=1e-6)
        if not ref.continuity_relaxed:
            assert np.max(np.abs(T - prev)) <= eps + 1e-6
            limited += 1
        prev = T
    assert limited >= 3
    # Without the limit the same motion changes the tensions by more than eps per sample.
    _, free = _library(RIG, SWAY, 0.01)
    _, free0 = _library(RIG, SWAY, 0.0)
    assert np.max(np.abs(free.tensions - free0.tensions)) > eps


# ---- infeasible samples -------------------------------------------------------

LOW = RIG.replace(t_max=np.full(M, 11.0))  # 10 N <= t <= 11 N cannot hold the 10.5 N body


def test_keep_nearest_counts_and_clips():
    sim, opt = _diagram(RAMP, _config(infeasible_policy="keep_nearest"), LOW)
    sim.Initialize()
    status = _out(opt, sim, "tension_status")
    assert status[0] == 0.0 and status[1] == 1.0 and status[2] > 0.1
    T = _out(opt, sim)
    assert np.all(T >= 10.0 - 1e-9) and np.all(T <= 11.0 + 1e-9)
    sim.AdvanceTo(0.025)  # samples at 0 (again: not counted twice), 0.01 and 0.02 s
    status = _out(opt, sim, "tension_status")
    assert status[0] == 0.0 and status[1] == 3.0
    T = _out(opt, sim)
    assert np.all(T >= 10.0 - 1e-9) and np.all(T <= 11.0 + 1e-9)


def test_fail_raises_naming_the_time():
    sim, _ = _diagram(RAMP, _config(infeasible_policy="fail"), LOW)
    with pytest.raises(RuntimeError, match=r"t = 0\.0000 s"):
        sim.Initialize()


def _wind_jump(policy):
    """Feasible at t = 0 without wind; a 5 kN estimate from 5 ms on is infeasible."""
    opt = TensionOptimizer(RIG, _config(include_wind_estimate=True,
                                                       infeasible_policy=policy))
    b = DiagramBuilder()
    src = b.AddSystem(DesiredTrajectorySource(RAMP))
    b.AddSystem(opt)
    b.Connect(src.GetOutputPort("desired_motion"), opt.GetInputPort("desired_motion"))
    b.ExportInput(opt.GetInputPort("wind_estimate"), "wind")
    d = b.Build()
    sim = Simulator(d)
    d.get_input_port(0).FixValue(sim.get_mutable_context(), np.zeros(6))
    sim.Initialize()
    sim.AdvanceTo(0.005)  # (the periodic sample at t = 0 re-solves the same problem)
    T0 = _out(opt, sim)
    assert _out(opt, sim, "tension_status")[0] == 1.0
    d.get_input_port(0).FixValue(sim.get_mutable_context(), [0, 0, 5000.0, 0, 0, 0])
    return sim, opt, T0


def test_hold_previous_keeps_the_last_feasible_tensions():
    sim, opt, T0 = _wind_jump("hold_previous")
    sim.AdvanceTo(0.025)
    np.testing.assert_array_equal(_out(opt, sim), T0)
    status = _out(opt, sim, "tension_status")
    assert status[0] == 0.0 and status[1] == 2.0


def test_keep_nearest_after_a_feasible_start():
    sim, opt, T0 = _wind_jump("keep_nearest")
    sim.AdvanceTo(0.015)
    T = _out(opt, sim)
    assert np.max(np.abs(T - T0)) > 1.0
    assert np.all(T >= T_MIN - 1e-9) and np.all(T <= T_MAX + 1e-9)
    assert _out(opt, sim, "tension_status")[1] == 1.0


def test_fail_after_a_feasible_start_names_the_time():
    sim, _, _ = _wind_jump("fail")
    with pytest.raises(RuntimeError, match=r"t = 0\.0100 s"):
        sim.AdvanceTo(0.015)


# ---- wind estimate -------------------------------------------------------------

def test_wind_estimate_enters_the_feedforward():
    opt, ctx = _fixed(_config(include_wind_estimate=True))
    wind = np.array([-1.0, 0.3, 8.0, 0.02, 0.1, -0.05])
    T, _ = _solve_at(opt, ctx, SWAY(0.2), 0.2, wind)
    F, ref = _library(RIG, SWAY, 0.2, wind=wind)
    np.testing.assert_allclose(T, ref.tensions, rtol=1e-9, atol=1e-7)
    s = SWAY(0.2)
    J = wire_geometry(RIG, s.position, s.rotation).J
    np.testing.assert_allclose(J @ T + F, 0, atol=1e-9)
    # ... and differs from the solution without it.
    T_no, _ = _solve_at(opt, ctx, SWAY(0.2), 0.2, np.zeros(6))
    assert np.max(np.abs(J @ (T - T_no) + wind)) < 1e-8


# ---- construction ----------------------------------------------------------------

def test_bad_config_raises():
    with pytest.raises(ValueError, match="period"):
        TensionOptimizer(RIG, _config(period=0.0))
    with pytest.raises(ValueError, match="infeasible_policy"):
        TensionOptimizer(RIG, _config(infeasible_policy="ignore"))
    with pytest.raises(TypeError, match="criterion"):
        TensionOptimizer(RIG, _config(criterion="stiffness"))


def test_unpack_motion_round_trip():
    s = SWAY(0.3)
    p, R, V, A = unpack_motion(s.motion_vector())
    np.testing.assert_allclose(R, s.rotation, atol=1e-14)
    np.testing.assert_array_equal(V, s.velocity)


def test_state_update_is_identical_with_caching_disabled():
    import numpy as np
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from cdpr_drake.model.rig import load_rig
    from cdpr_drake.systems.reference import DesiredTrajectorySource
    from cdpr_drake.systems.tension_optimizer import TensionOptimizer
    from cdpr_drake.model.trajectory import PitchRamp

    rig = load_rig()
    runs = []
    for disable in (False, True):
        builder = DiagramBuilder()
        src = builder.AddSystem(DesiredTrajectorySource(PitchRamp(rig.home_position)))
        opt = builder.AddSystem(TensionOptimizer(rig))
        builder.Connect(src.GetOutputPort("desired_motion"), opt.GetInputPort("desired_motion"))
        diagram = builder.Build()
        sim = Simulator(diagram)
        if disable:
            sim.get_mutable_context().DisableCaching()
        sim.Initialize()
        out = []
        for t in (0.005, 0.013, 0.031):
            sim.AdvanceTo(t)
            out.append(opt.GetOutputPort("desired_tension").Eval(
                opt.GetMyContextFromRoot(sim.get_context())).copy())
        runs.append(np.array(out))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert np.ptp(runs[0][:, 0]) > 0


def test_a_non_finite_desired_motion_is_named_not_solved():
    opt, ctx = _fixed()
    motion = RAMP(0.5).motion_vector()
    motion[8] = np.nan   # v_y
    ctx.SetTime(0.5)
    opt.GetInputPort("desired_motion").FixValue(ctx, motion)
    with pytest.raises(ValueError, match=r"desired motion at t = 0\.5 s has a non-finite"):
        opt.initialize_state(ctx)
