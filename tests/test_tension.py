"""Tension distribution (cdpr_drake.model.tension): statics, bounds, optimality against
independent solvers (scipy HiGHS, KKT enumeration), the paper's trajectory,
infeasibility reports, the torque part of Eq. 20, continuity, and errors.

Independent routes used here: the stiffness objective is always re-evaluated
from the full 6x6 K of ``cdpr_drake.model.stiffness.stiffness_matrix``; the oracle
LPs are assembled from ``stiffness.diagonal_stiffness_model`` and
``numpy.linalg.pinv`` and solved by ``scipy.optimize.linprog`` (HiGHS); the QP
oracle is a brute-force KKT active-set enumeration.
"""

import itertools

import numpy as np
import pytest
from pydrake.math import RollPitchYaw
from scipy.optimize import linprog, minimize

from cdpr_drake.model.kinematics import NullSpaceTracker, null_space_basis, wire_geometry
from cdpr_drake.model.rig import load_rig
from cdpr_drake.model.stiffness import diagonal_stiffness_model, stiffness_matrix
from cdpr_drake.model.tension import (
    MinTensionCriterion,
    MinTensionQp,
    PaperCriterion,
    PolygonCriterion,
    StiffnessCriterion,
    StiffnessLp,
    StiffnessObjective,
    TensionResult,
    distribute_tensions,
    make_tension_solver,
    minimum_norm_tensions,
    polygon_vertices,
    tension_bounds,
)

WEIGHTS = np.array([0.3, 0.3, 0.4])
#: The library's criteria, each a config with its defaults.
CRITERIA = {"stiffness": StiffnessCriterion(), "min_tension": MinTensionCriterion(),
            "paper": PaperCriterion(), "polygon": PolygonCriterion()}
AXES = [0, 2, 4]  # K_XX, K_ZZ, K_beta_beta


@pytest.fixture(scope="module")
def rig():
    return load_rig()


@pytest.fixture(scope="module")
def solvers(rig):
    return {name: make_tension_solver(rig, config) for name, config in CRITERIA.items()}


def gravity_wrench(rig, R):
    """External wrench of gravity about O' (world): [m g; (R C) x m g]."""
    f = rig.mass * rig.gravity
    return np.concatenate([f, np.cross(R @ rig.com, f)])


def random_instances(rig, n, seed):
    """Poses within 3 cm / 10 deg of home; gravity plus ~10 N, ~1 N m of wind."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        p = rig.home_position + rng.uniform(-0.03, 0.03, 3)
        R = RollPitchYaw(rng.uniform(-0.17, 0.17, 3)).ToRotationMatrix().matrix()
        F = gravity_wrench(rig, R) + np.concatenate([rng.uniform(-6, 6, 3), rng.uniform(-0.6, 0.6, 3)])
        yield p, R, F


def trajectory_samples(rig, n=41):
    """The paper's manoeuvre: p at home, beta_d(t) = pi/30 - (pi/45) t, 0 <= t <= 4 s."""
    for t in np.linspace(0.0, 4.0, n):
        R = RollPitchYaw(0.0, np.pi / 30 - np.pi / 45 * t, 0.0).ToRotationMatrix().matrix()
        yield rig.home_position, R, gravity_wrench(rig, R)


def stiffness_value(rig, p, R, T, weights=WEIGHTS, normalization="elastic"):
    """Objective from the full K (stiffness.py), independent of the tension package."""
    K = np.diag(stiffness_matrix(rig, p, R, T))[AXES]
    if normalization == "none":
        return float(weights @ K)
    K0 = np.diag(stiffness_matrix(rig, p, R, np.zeros(rig.num_wires)))[AXES]
    # zero-tension *elastic* stiffness: stiffness_matrix(t=0) has k = EA/l and no K_g.
    return float((weights / K0) @ K)


def oracle_lp(rig, p, R, F, eta, phi, weights=WEIGHTS, normalization="elastic",
              t_prev=None, eps=None):
    """scipy linprog (HiGHS) on the same LP, assembled from stiffness.py and pinv."""
    geo = wire_geometry(rig, p, R)
    N = null_space_basis(geo.J)
    T_bar = -np.linalg.pinv(geo.J) @ F
    ds = diagonal_stiffness_model(rig, geo)
    scale = ds.offset[AXES] if normalization == "elastic" else np.ones(3)
    s = (weights / scale) @ ds.slope[AXES]
    lo, hi = eta - T_bar, phi - T_bar
    if t_prev is not None:
        lo = np.maximum(lo, t_prev - eps - T_bar)
        hi = np.minimum(hi, t_prev + eps - T_bar)
    c = s @ N
    res = linprog(-c / np.linalg.norm(c), A_ub=np.vstack([N, -N]), b_ub=np.concatenate([hi, -lo]),
                  bounds=[(None, None)] * N.shape[1], method="highs",
                  options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10})
    assert res.status == 0, res.message
    return T_bar + N @ res.x


def oracle_min_violation(J, F, eta, phi):
    """min s s.t. eta - s <= T_bar + N lam <= phi + s (scipy HiGHS)."""
    N = null_space_basis(J)
    T_bar = -np.linalg.pinv(J) @ F
    m, k = N.shape
    ones = np.ones((m, 1))
    A = np.vstack([np.hstack([N, -ones]), np.hstack([-N, -ones])])
    b = np.concatenate([phi - T_bar, T_bar - eta])
    c = np.zeros(k + 1)
    c[-1] = 1.0
    res = linprog(c, A_ub=A, b_ub=b, bounds=[(None, None)] * (k + 1), method="highs")
    assert res.status == 0
    return res.fun


def kkt_min_tension(J, F, eta, phi, W):
    """Brute-force KKT enumeration of min T^T W T s.t. bounds (active sets of size <= 2)."""
    N = null_space_basis(J)
    T_bar = -np.linalg.pinv(J) @ F
    H, g = N.T @ W @ N, N.T @ W @ T_bar
    G = np.vstack([N, -N])
    h = np.concatenate([phi - T_bar, T_bar - eta])
    k = N.shape[1]
    best = None
    for size in range(k + 1):
        for act in itertools.combinations(range(G.shape[0]), size):
            act = list(act)
            K = np.block([[H, G[act].T], [G[act], np.zeros((size, size))]])
            try:
                sol = np.linalg.solve(K, np.concatenate([-g, h[act]]))
            except np.linalg.LinAlgError:
                continue
            x, mu = sol[:k], sol[k:]
            if np.all(G @ x <= h + 1e-9) and np.all(mu >= -1e-9):
                T = T_bar + N @ x
                if best is None or T @ W @ T < best @ W @ best:
                    best = T
    return best


# --------------------------------------------------------------------------


def test_statics_and_bounds_on_random_instances(rig, solvers):
    eta, phi = tension_bounds(rig)
    count = 0
    for p, R, F in random_instances(rig, 150, seed=1):
        geo = wire_geometry(rig, p, R)
        N = null_space_basis(geo.J)
        for name, solver in solvers.items():
            res = solver.solve(geo, F, eta, phi, N)
            assert isinstance(res, TensionResult) and res.criterion == name
            assert res.feasible, (name, res.message)
            assert res.tensions.shape == (8,) and res.lam.shape == (2,)
            assert np.abs(geo.J @ res.tensions + F).max() < 1e-9
            assert np.all(res.tensions >= eta - 1e-8) and np.all(res.tensions <= phi + 1e-8)
            # active constraints are the bounds the tensions really touch
            for i, side in res.active_constraints:
                bound = eta[i] if side == "min" else phi[i]
                assert abs(res.tensions[i] - bound) < 1e-5
            assert res.violation == 0.0 and res.violated_wires == ()
            assert res.solve_time > 0
            count += 1
    assert count == 600


def test_three_stiffness_methods_agree_with_linprog(rig, solvers):
    eta, phi = tension_bounds(rig)
    instances = list(random_instances(rig, 100, seed=2))
    instances.append((rig.home_position, np.eye(3), gravity_wrench(rig, np.eye(3))))  # beta = 0
    for p, R, F in instances:
        geo = wire_geometry(rig, p, R)
        N = null_space_basis(geo.J)
        T_ref = oracle_lp(rig, p, R, F, eta, phi)
        f_ref = stiffness_value(rig, p, R, T_ref)
        # f = sum(w) + (tension part); compare the tension part too, which is ~2 % of f
        var_ref = f_ref - WEIGHTS.sum()
        for name in ("stiffness", "paper", "polygon"):
            res = solvers[name].solve(geo, F, eta, phi, N)
            f = stiffness_value(rig, p, R, res.tensions)
            assert abs(f - f_ref) <= 1e-7 * abs(f_ref), name
            assert abs((f - WEIGHTS.sum()) - var_ref) <= 1e-7 * abs(var_ref), name
            # the reported objective is the same quantity
            assert abs(res.objective - f) <= 1e-12 * abs(f), name


def test_objective_closed_form_matches_stiffness_module(rig):
    rng = np.random.default_rng(3)
    for p, R, _ in random_instances(rig, 10, seed=4):
        geo = wire_geometry(rig, p, R)
        ds = diagonal_stiffness_model(rig, geo)
        T = rng.uniform(10, 1200, 8)
        w6 = rng.uniform(0.1, 1.0, 6)
        for weights, normalization in ((WEIGHTS, "elastic"), (WEIGHTS, "none"),
                                       (w6, "elastic"), (w6, "none")):
            const, s = StiffnessObjective(weights, normalization).tension_coefficients(rig, geo)
            w = np.zeros(6)
            if len(weights) == 3:
                w[AXES] = weights
            else:
                w[:] = weights
            K = np.diag(stiffness_matrix(rig, p, R, T))
            scale = ds.offset if normalization == "elastic" else np.ones(6)
            expected = float((w / scale) @ K)
            assert abs(const + s @ T - expected) <= 1e-12 * abs(expected)


def test_min_tension_matches_kkt_enumeration_and_scipy(rig):
    eta, phi = tension_bounds(rig)
    rng = np.random.default_rng(5)
    A = rng.normal(size=(8, 8))
    W_spd = A @ A.T + 8 * np.eye(8)
    for W in (np.eye(8), W_spd):
        qp = MinTensionQp(rig, weights=W)
        qp_osqp = MinTensionQp(rig, weights=W, solver="osqp")
        for p, R, F in random_instances(rig, 15, seed=6):
            geo = wire_geometry(rig, p, R)
            T_ref = kkt_min_tension(geo.J, F, eta, phi, W)
            f_ref = T_ref @ W @ T_ref
            for solver in (qp, qp_osqp):
                res = solver.solve(geo, F, eta, phi)
                assert res.feasible
                assert abs(res.objective - f_ref) <= 1e-8 * f_ref
                assert np.abs(res.tensions - T_ref).max() <= 1e-6 * np.abs(T_ref).max()
            # and scipy's SLSQP from the least-squares point lands on the same answer
            N = null_space_basis(geo.J)
            T_bar = -np.linalg.pinv(geo.J) @ F
            cons = [{"type": "ineq", "fun": lambda x: np.concatenate([phi - T_bar - N @ x,
                                                                      T_bar + N @ x - eta])}]
            sp = minimize(lambda x: (T_bar + N @ x) @ W @ (T_bar + N @ x), np.zeros(2),
                          constraints=cons, method="SLSQP", options={"ftol": 1e-14, "maxiter": 500})
            assert abs(sp.fun - f_ref) <= 1e-6 * f_ref


def test_lp_is_at_least_as_stiff_as_min_tension_on_paper_trajectory(rig):
    eta, phi = tension_bounds(rig)
    lp = make_tension_solver(rig)
    qp = make_tension_solver(rig, MinTensionCriterion())
    paper = make_tension_solver(rig, PaperCriterion())
    polygon = make_tension_solver(rig, PolygonCriterion())
    tracker = NullSpaceTracker()
    ratios = []
    # At the home position K_beta_beta does not depend on the internal forces at all
    # on this rig: wires 3-8 pass through points on the y axis through O' or above it
    # with no x component, and for wires 1, 2 the slope is r_z / l = -tan(beta) r_x / l,
    # whose null-space combination is the (zero) y-moment of the internal forces about
    # B1. So only K_XX and K_ZZ can rise; K_beta_beta must come out equal.
    for p, R, F in trajectory_samples(rig):
        geo = wire_geometry(rig, p, R)
        N = tracker(geo.J)
        a, b = lp.solve(geo, F, eta, phi, N), qp.solve(geo, F, eta, phi, N)
        assert a.feasible and b.feasible
        f_lp = stiffness_value(rig, p, R, a.tensions)
        f_qp = stiffness_value(rig, p, R, b.tensions)
        assert f_lp >= f_qp
        for other in (paper, polygon):
            f = stiffness_value(rig, p, R, other.solve(geo, F, eta, phi, N).tensions)
            assert abs(f - f_lp) <= 1e-7 * f_lp
        # sign convention: the wires hold the weight up, J t = -F = (0, 0, +m g, ...)
        assert np.allclose(geo.J @ a.tensions, -F, atol=1e-9)
        assert (geo.J @ a.tensions)[2] == pytest.approx(rig.mass * 9.81, rel=1e-12)
        K_lp = np.diag(stiffness_matrix(rig, p, R, a.tensions))[AXES]
        K_qp = np.diag(stiffness_matrix(rig, p, R, b.tensions))[AXES]
        ratios.append(K_lp / K_qp)
    ratios = np.array(ratios)
    assert np.all(ratios[:, :2] > 1.001)  # K_XX, K_ZZ raised by the stiffness criterion
    assert np.allclose(ratios[:, 2], 1.0, rtol=1e-12, atol=0)


def test_infeasible_inputs_report_least_violation(rig, solvers):
    R = RollPitchYaw(0.0, np.pi / 30, 0.0).ToRotationMatrix().matrix()
    p = rig.home_position
    geo = wire_geometry(rig, p, R)
    N = null_space_basis(geo.J)
    eta, phi = tension_bounds(rig)
    F = gravity_wrench(rig, R)
    cases = [(F, eta, np.minimum(phi, 12.0)),                  # t_max lowered to 12 N
             (200 * F + np.array([300.0, 0, 0, 0, 20.0, 0]), eta, phi)]  # a huge wrench
    for Fc, e, f in cases:
        s_ref = oracle_min_violation(geo.J, Fc, e, f)
        assert s_ref > 0.1
        for name, solver in solvers.items():
            res = solver.solve(geo, Fc, e, f, N)
            assert not res.feasible, name
            assert res.violation == pytest.approx(s_ref, rel=1e-7, abs=1e-7)
            assert np.abs(geo.J @ res.tensions + Fc).max() < 1e-8  # still balances F
            viol = np.maximum(e - res.tensions, res.tensions - f)
            assert viol.max() <= res.violation + 1e-7
            assert len(res.violated_wires) >= 1
            for i in res.violated_wires:
                assert viol[i] == pytest.approx(res.violation, rel=1e-6)
            assert np.all(np.isfinite(res.tensions)) and np.isfinite(res.objective)
    # t_max = 20 N is feasible again (the violation is below 8 N at 12 N)
    assert solvers["stiffness"].solve(geo, F, eta, np.minimum(phi, 20.0), N).feasible


def test_torque_part_of_eq20_hand_computed(rig):
    # Seed drives: a = 7.52e-4 kg m^2, c = 1.88e-4 N m s, r = 0.04 / 4 m/rad, |tau| <= 15.8 N m.
    th_d = np.zeros(8)
    th_dd = np.zeros(8)
    th_d[1], th_dd[1] = 300.0, 5000.0     # wire 2 accelerates hard while reeling in
    th_dd[5] = -22000.0                   # wire 6 decelerates hard
    eta, phi = tension_bounds(rig, th_d, th_dd)
    phi_1 = (15.8 - 7.52e-4 * 5000.0 - 1.88e-4 * 300.0) / 0.01   # 1198.364 N < t_max
    eta_5 = (-15.8 + 7.52e-4 * 22000.0) / 0.01                     # 74.4 N > t_min
    assert phi[1] == pytest.approx(phi_1, rel=1e-12) and phi_1 < 1200
    assert eta[5] == pytest.approx(eta_5, rel=1e-12) and eta_5 > 10
    others = np.ones(8, bool)
    others[[1, 5]] = False
    assert np.all(phi[others] == 1200.0) and np.all(eta[others] == 10.0)
    assert phi[5] == 1200.0 and eta[1] == 10.0
    # The LP drives wire 2 to its upper bound at this pose, so it now sits at phi_1.
    R = RollPitchYaw(0.0, np.pi / 30, 0.0).ToRotationMatrix().matrix()
    F = gravity_wrench(rig, R)
    free = distribute_tensions(rig, rig.home_position, R, F)
    assert free.tensions[1] == pytest.approx(1200.0, abs=1e-6)
    res = distribute_tensions(rig, rig.home_position, R, F, theta_dot_d=th_d, theta_ddot_d=th_dd)
    assert res.feasible and (1, "max") in res.active_constraints
    assert res.tensions[1] == pytest.approx(phi_1, abs=1e-6)
    assert res.tensions[5] >= eta_5 - 1e-8
    # Torque limits that cannot be met at all make the problem infeasible.
    th_dd_bad = np.zeros(8)
    th_dd_bad[0] = 40000.0  # needs 30.08 N m on wire 1 before any tension
    res = distribute_tensions(rig, rig.home_position, R, F, theta_ddot_d=th_dd_bad)
    assert not res.feasible and 0 in res.violated_wires and res.violation > 0


def test_lp_program_is_built_once_and_updated_in_place(rig):
    lp = StiffnessLp(rig)
    prog = lp.prog
    eta, phi = tension_bounds(rig)
    fresh_objectives = []
    for p, R, F in random_instances(rig, 6, seed=7):
        geo = wire_geometry(rig, p, R)
        N = null_space_basis(geo.J)
        res = lp.solve(geo, F, eta, phi, N)
        assert lp.prog is prog
        assert len(prog.linear_costs()) == 1 and len(prog.GetAllConstraints()) == 1
        assert prog.num_vars() == 2
        # the single binding now holds this instant's N (updated in place)
        A = prog.linear_constraints()[0].evaluator().GetDenseA()
        assert np.array_equal(A, N)
        fresh_objectives.append((res.objective, StiffnessLp(rig).solve(geo, F, eta, phi, N).objective))
    for reused, fresh in fresh_objectives:
        assert reused == pytest.approx(fresh, rel=1e-12)


def test_continuity_constraint_exact_and_paper_step4(rig):
    R = RollPitchYaw(0.0, np.pi / 45, 0.0).ToRotationMatrix().matrix()
    p = rig.home_position
    geo = wire_geometry(rig, p, R)
    N = null_space_basis(geo.J)
    eta, phi = tension_bounds(rig)
    F = gravity_wrench(rig, R)
    T_prev = make_tension_solver(rig, MinTensionCriterion()).solve(geo, F, eta, phi,
                                                                     N).tensions
    eps = 50.0
    free = make_tension_solver(rig).solve(geo, F, eta, phi, N)
    assert np.abs(free.tensions - T_prev).max() > 500  # the constraint binds
    lp, poly, paper = (make_tension_solver(rig, config(max_tension_step=eps)).solve(
        geo, F, eta, phi, N, T_prev) for config in (StiffnessCriterion, PolygonCriterion,
                                                     PaperCriterion))
    T_ref = oracle_lp(rig, p, R, F, eta, phi, t_prev=T_prev, eps=eps)
    f_ref = stiffness_value(rig, p, R, T_ref)
    for res in (lp, poly, paper):
        assert res.feasible and not res.continuity_relaxed and res.continuity_epsilon == eps
        assert np.abs(res.tensions - T_prev).max() <= eps + 1e-8
        assert np.abs(geo.J @ res.tensions + F).max() < 1e-9
        assert np.all(res.tensions >= eta - 1e-8) and np.all(res.tensions <= phi + 1e-8)
    for res in (lp, poly):
        assert stiffness_value(rig, p, R, res.tensions) == pytest.approx(f_ref, rel=1e-9)
    # Step 4 is a heuristic: never better than the exact continuity LP, worse than no constraint
    f_paper = stiffness_value(rig, p, R, paper.tensions)
    assert f_paper <= f_ref + 1e-12 and f_paper < free.objective
    # ... and it is the boundary point, within eps, of the segment from the free optimum
    # toward the previous tensions (the objective falls monotonically along it)
    T_bar = -np.linalg.pinv(geo.J) @ F
    lam_prev = np.linalg.lstsq(N, T_prev - T_bar, rcond=None)[0]
    s = np.linspace(0, 1, 20001)[:, None]
    Ts = T_bar + (free.lam + s * (lam_prev - free.lam)) @ N.T
    ok = (np.abs(Ts - T_prev).max(axis=1) <= eps) & np.all(Ts >= eta, axis=1) & np.all(Ts <= phi, axis=1)
    i = int(np.argmax(ok))
    assert ok[i] and i > 0 and not ok[:i].any()
    f_in, f_out = stiffness_value(rig, p, R, Ts[i]), stiffness_value(rig, p, R, Ts[i - 1])
    assert f_in - 1e-12 <= f_paper <= f_out + 1e-12


def test_continuity_is_relaxed_to_the_smallest_feasible_epsilon(rig):
    R = RollPitchYaw(0.0, np.pi / 30, 0.0).ToRotationMatrix().matrix()
    geo = wire_geometry(rig, rig.home_position, R)
    N = null_space_basis(geo.J)
    eta, phi = tension_bounds(rig)
    F = gravity_wrench(rig, R)
    T_prev = np.full(8, 300.0)  # not an equilibrium at this pose
    res = make_tension_solver(rig, StiffnessCriterion(max_tension_step=1.0)).solve(
        geo, F, eta, phi, N, T_prev)
    # oracle: min ||T - T_prev||_inf over the admissible tensions (scipy)
    T_bar = -np.linalg.pinv(geo.J) @ F
    ones = np.ones((8, 1))
    A = np.vstack([np.hstack([N, np.zeros((8, 1))]), np.hstack([-N, np.zeros((8, 1))]),
                   np.hstack([N, -ones]), np.hstack([-N, -ones])])
    b = np.concatenate([phi - T_bar, T_bar - eta, T_prev - T_bar, T_bar - T_prev])
    ref = linprog([0, 0, 1], A_ub=A, b_ub=b, bounds=[(None, None)] * 3, method="highs").fun
    assert ref > 1.0
    assert res.feasible and res.continuity_relaxed
    assert res.continuity_epsilon == pytest.approx(ref, rel=1e-6)
    assert np.abs(res.tensions - T_prev).max() <= res.continuity_epsilon + 1e-9
    assert "relaxed" in res.message


def test_null_basis_choice_does_not_change_tensions(rig):
    R = RollPitchYaw(0.02, np.pi / 40, -0.03).ToRotationMatrix().matrix()
    p = rig.home_position + np.array([0.01, -0.01, 0.005])
    F = gravity_wrench(rig, R) + np.array([1.0, 0.5, 8.0, 0.0, 0.1, 0.0])
    geo = wire_geometry(rig, p, R)
    N = null_space_basis(geo.J)
    c, s = np.cos(1.0), np.sin(1.0)
    N2 = N @ np.array([[c, -s], [s, c]]) @ np.diag([-1.0, 1.0])
    for criterion, config in CRITERIA.items():
        a = distribute_tensions(rig, p, R, F, criterion=config, null_basis=N)
        b = distribute_tensions(rig, p, R, F, criterion=config, null_basis=N2)
        assert np.abs(a.tensions - b.tensions).max() < 1e-6, criterion
        assert not np.allclose(a.lam, b.lam)


def test_raw_normalisation_maximises_the_raw_weighted_sum(rig):
    eta, phi = tension_bounds(rig)
    lp = make_tension_solver(rig, StiffnessCriterion(normalization="none"))
    poly = make_tension_solver(rig, PolygonCriterion(normalization="none"))
    for p, R, F in random_instances(rig, 10, seed=8):
        geo = wire_geometry(rig, p, R)
        T_ref = oracle_lp(rig, p, R, F, eta, phi, normalization="none")
        f_ref = stiffness_value(rig, p, R, T_ref, normalization="none")
        for solver in (lp, poly):
            res = solver.solve(geo, F, eta, phi)
            assert res.objective == pytest.approx(f_ref, rel=1e-9)
            assert stiffness_value(rig, p, R, res.tensions, normalization="none") == \
                pytest.approx(f_ref, rel=1e-9)


def test_polygon_vertices_of_a_hand_made_polygon():
    # 0 <= x <= 1, 0 <= y <= 1, x + y <= 1.5: the unit square with a corner cut off.
    N = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    V = polygon_vertices(N, np.array([0.0, 0.0, -10.0]), np.array([1.0, 1.0, 1.5]))
    expected = {(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 0.5), (0.5, 1.0)}
    assert {tuple(np.round(v, 12) + 0.0) for v in V} == expected
    assert polygon_vertices(N, np.array([0.0, 0.0, 3.0]), np.array([1.0, 1.0, 4.0])).shape == (0, 2)


def add_wire(rig, pulley, attachment):
    changes = {k: np.append(getattr(rig, k), getattr(rig, k)[0])
               for k in ("ea", "t_min", "t_max", "damping", "a", "c", "r", "tau_min", "tau_max")}
    changes["pulleys"] = np.vstack([rig.pulleys, pulley])
    changes["attachments"] = np.vstack([rig.attachments, attachment])
    changes["wire_names"] = rig.wire_names + ("w9",)
    return rig.replace(**changes)


def test_nine_wires_lp_and_qp_work_and_2d_methods_refuse(rig):
    rig9 = add_wire(rig, [0.3, 0.0, 0.84], [0.275, 0.0, 0.0])
    eta, phi = tension_bounds(rig9)
    lp = make_tension_solver(rig9)
    qp = make_tension_solver(rig9, MinTensionCriterion())
    for p, R, F in random_instances(rig9, 5, seed=9):
        geo = wire_geometry(rig9, p, R)
        a = lp.solve(geo, F, eta, phi)
        assert a.feasible and a.lam.shape == (3,)
        assert np.abs(geo.J @ a.tensions + F).max() < 1e-9
        f_ref = stiffness_value(rig9, p, R, oracle_lp(rig9, p, R, F, eta, phi))
        assert stiffness_value(rig9, p, R, a.tensions) == pytest.approx(f_ref, rel=1e-9)
        b = qp.solve(geo, F, eta, phi)
        T_ref = kkt_min_tension(geo.J, F, eta, phi, np.eye(9))
        assert b.objective == pytest.approx(T_ref @ T_ref, rel=1e-8)
    for config in (PaperCriterion(), PolygonCriterion()):
        with pytest.raises(ValueError, match=r"m - 6 == 2"):
            make_tension_solver(rig9, config)


def test_errors_name_the_argument(rig, solvers):
    geo = wire_geometry(rig, rig.home_position, np.eye(3))
    eta, phi = tension_bounds(rig)
    F = gravity_wrench(rig, np.eye(3))
    # A criterion is a config: a name string is refused with the configs to pass instead.
    with pytest.raises(ValueError, match=r"criterion is 'min_tension'; pass a criterion config: "
                                         r"one of StiffnessCriterion\(\), "
                                         r"MinTensionCriterion\(\), PaperCriterion\(\), "
                                         r"PolygonCriterion\(\)"):
        make_tension_solver(rig, "min_tension")
    with pytest.raises(ValueError, match="criterion"):
        distribute_tensions(rig, rig.home_position, np.eye(3), F, criterion="nope")
    lp = solvers["stiffness"]
    with pytest.raises(ValueError, match=r"^F has shape \(3,\)"):
        lp.solve(geo, F[:3], eta, phi)
    with pytest.raises(ValueError, match=r"^eta has shape"):
        lp.solve(geo, F, eta[:7], phi)
    with pytest.raises(ValueError, match=r"^phi has a non-finite"):
        lp.solve(geo, F, eta, np.full(8, np.nan))
    with pytest.raises(ValueError, match=r"^N \(null-space basis\) has shape"):
        lp.solve(geo, F, eta, phi, np.zeros((8, 3)))
    with pytest.raises(ValueError, match="not a null-space basis"):
        lp.solve(geo, F, eta, phi, np.eye(8)[:, :2])
    with pytest.raises(ValueError, match="previous_tensions"):
        lp.solve(geo, F, eta, phi, None, np.zeros(5))
    with pytest.raises(ValueError, match="WireGeometry"):
        lp.solve(geo.J, F, eta, phi)
    with pytest.raises(ValueError, match="theta_ddot_d"):
        tension_bounds(rig, None, np.zeros(3))
    with pytest.raises(ValueError, match="normalization"):
        make_tension_solver(rig, StiffnessCriterion(normalization="unit"))
    with pytest.raises(ValueError, match="weights"):
        make_tension_solver(rig, PolygonCriterion(weights=(1.0, 2.0)))
    with pytest.raises(ValueError, match=r"PaperCriterion: max_tension_step is -1\.0"):
        make_tension_solver(rig, PaperCriterion(max_tension_step=-1.0))
    with pytest.raises(ValueError, match="max_tension_step is -1.0"):
        StiffnessLp(rig, max_tension_step=-1.0)
    with pytest.raises(ValueError, match="weights is not positive definite"):
        MinTensionQp(rig, weights=-np.eye(8))
    with pytest.raises(ValueError, match="F has shape"):
        minimum_norm_tensions(geo, np.zeros(5))
    # J alone is enough for min_tension, and the particular solution is the pinv one
    res = solvers["min_tension"].solve(geo.J, F, eta, phi)
    assert res.feasible
    assert np.allclose(minimum_norm_tensions(geo, F), -np.linalg.pinv(geo.J) @ F, atol=1e-12)


def test_autodiff_geometry_gets_a_clear_error_not_a_numba_traceback():
    from pydrake.autodiffutils import InitializeAutoDiff

    from cdpr_drake.model.tension import StiffnessObjective, minimum_norm_tensions

    rig = load_rig()
    p = InitializeAutoDiff(np.asarray(rig.home_position, float)).ravel()
    geo = wire_geometry(rig, p, np.eye(3))
    with pytest.raises(TypeError, match="float poses"):
        StiffnessObjective().tension_coefficients(rig, geo)
    with pytest.raises(TypeError, match="float poses"):
        minimum_norm_tensions(geo, np.zeros(6))


def test_the_polygon_method_is_the_stiffness_lp_optimum_on_the_seed_rig(rig):
    """With m - 6 = 2 the stiffness LP over lambda is a linear objective on a polygon: the
    vertex enumeration (PolygonSolver, the `!PolygonCriterion` block) gives its optimum.
    Objective (from the full K of stiffness.py) equal to Clp's and scipy HiGHS's, tensions
    equal to Clp's, on the paper's manoeuvre and random poses, with and without the
    continuity bound; infeasible bounds are infeasible for both."""
    from cdpr_drake.model.tension.polygon import PolygonSolver

    eta, phi = tension_bounds(rig)
    for eps in (None, 40.0):
        polygon = PolygonSolver(rig, max_tension_step=eps)
        clp = StiffnessLp(rig, max_tension_step=eps)
        tracker = NullSpaceTracker()
        previous = None
        samples = list(trajectory_samples(rig)) + list(random_instances(rig, 60, seed=7))
        for p, R, F in samples:
            geo = wire_geometry(rig, p, R)
            N = tracker(geo.J)
            a = polygon.solve(geo, F, eta, phi, N, previous)
            b = clp.solve(geo, F, eta, phi, N, previous)
            assert a.feasible and b.feasible
            f_a, f_b = (stiffness_value(rig, p, R, r.tensions) for r in (a, b))
            assert abs(f_a - f_b) <= 1e-9 * f_b
            assert np.max(np.abs(a.tensions - b.tensions)) <= 1e-6
            if eps is None:
                f_oracle = stiffness_value(rig, p, R, oracle_lp(rig, p, R, F, eta, phi))
                assert abs(f_a - f_oracle) <= 1e-7 * f_oracle
            previous = a.tensions if eps is not None else None
    geo = wire_geometry(rig, rig.home_position, np.eye(3))
    F = gravity_wrench(rig, np.eye(3))
    high = np.full(rig.num_wires, 1e5)
    assert not PolygonSolver(rig).solve(geo, F, high, high + 1.0).feasible
    assert not StiffnessLp(rig).solve(geo, F, high, high + 1.0).feasible
