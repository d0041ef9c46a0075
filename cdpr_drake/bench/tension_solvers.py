"""Part 3 of the benchmark: the tension solvers on the poses of the paper's manoeuvre.

The problems are those the tension block solves (:func:`manoeuvre_poses`); each method is
timed per solve and compared with the stiffness LP (program reused), whose result is the
reference of the agreement figures.
"""

from __future__ import annotations

import time

import numpy as np

from cdpr_drake.model.registry import registration_for
from cdpr_drake.model.tension.problem import TensionProblem, tension_problem

__all__ = ["TensionProblem", "manoeuvre_poses", "tension_benchmark"]


def manoeuvre_poses(scenario, rig, n_poses=1000) -> list:
    """``n_poses`` tension problems along the scenario's desired trajectory, as the tension
    block builds them (:func:`cdpr_drake.model.tension.problem.tension_problem`, the scenario's
    bound margin included)."""
    traj = registration_for("trajectory", scenario.trajectory).build(scenario.trajectory, rig)
    start = scenario.simulator_config.start_time
    problems, N = [], None
    for t in np.linspace(start, start + scenario.duration, n_poses):
        x = traj(float(t))
        problem = tension_problem(rig, np.asarray(x.position, float), x.rotation,
                                  np.asarray(x.velocity, float),
                                  np.asarray(x.acceleration, float),
                                  bound_margin=scenario.tension.bound_margin, previous_basis=N)
        N = problem.N
        problems.append(problem)
    return problems


def _time_loop(fn, problems, repeats):
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = [fn(p) for p in problems]
        best = min(best, time.perf_counter() - t0)
    return best / len(problems) * 1e6, out


def _methods(rig, weights, normalization):
    """Method key -> (label, solve function of a TensionProblem)."""
    from cdpr_drake.model.tension import (
        MinTensionQp, PaperSolver, PolygonSolver, StiffnessLp, StiffnessObjective)

    opts = dict(weights=weights, normalization=normalization)

    def solver_fn(solver):
        return lambda p: solver.solve(p.geometry, p.F, p.eta, p.phi, p.N)

    def rebuilt(p):
        return StiffnessLp(rig, **opts).solve(p.geometry, p.F, p.eta, p.phi, p.N)

    methods = {
        "stiffness_lp": ("stiffness LP, program reused (updated per solve)",
                         solver_fn(StiffnessLp(rig, **opts))),
        "stiffness_lp_rebuilt": ("stiffness LP, new solver object per call", rebuilt),
        "paper": ("the paper's Steps 1-4", solver_fn(PaperSolver(rig, **opts))),
        "polygon": ("polygon vertex enumeration", solver_fn(PolygonSolver(rig, **opts))),
        "min_tension": ("minimum-tension QP (Clarabel + KKT polish), for comparison",
                        solver_fn(MinTensionQp(rig))),
    }
    try:
        from scipy.optimize import linprog
    except ImportError:  # scipy is a test extra
        return methods
    objective = StiffnessObjective(weights, normalization)

    def highs(p):
        J = p.geometry.J
        T_bar = -(J.T @ np.linalg.solve(J @ J.T, p.F))
        const, s = objective.tension_coefficients(rig, p.geometry)
        c = s @ p.N
        cn = float(np.sqrt(c @ c))
        res = linprog(-c / cn if cn > 0 else -c, A_ub=np.vstack([p.N, -p.N]),
                      b_ub=np.concatenate([p.phi - T_bar, T_bar - p.eta]),
                      bounds=[(None, None)] * p.N.shape[1], method="highs")
        if res.status != 0:
            return None
        T = T_bar + p.N @ res.x
        return T, float(const + s @ T)

    methods["scipy_linprog_highs"] = ("scipy.optimize.linprog(method='highs'), outside "
                                      "reference", highs)
    return methods


def tension_benchmark(scenario, rig, n_poses=1000, repeats=3) -> dict:
    """Part 3: microseconds per solve and agreement of the tension methods.

    The stiffness weights and normalisation are the scenario criterion's when it has
    three weights, else (0.3, 0.3, 0.4) elastic. Agreement with the stiffness LP on the
    poses where both are feasible: max relative objective difference and max |dT| [N]."""
    crit = scenario.tension.criterion
    weights = tuple(getattr(crit, "weights", (0.3, 0.3, 0.4)))
    normalization = getattr(crit, "normalization", "elastic")
    if len(weights) != 3:
        weights, normalization = (0.3, 0.3, 0.4), "elastic"
    problems = manoeuvre_poses(scenario, rig, n_poses)
    methods = _methods(rig, weights, normalization)

    out = {"poses": len(problems), "repeats": repeats, "weights": list(weights),
           "normalization": normalization, "methods": {}}
    # Round robin over the methods, best of ``repeats`` each: a slow spell of a shared
    # machine then costs one repeat of every method rather than all repeats of one.
    results, best = {}, {key: float("inf") for key in methods}
    for _ in range(max(1, int(repeats))):
        for key, (label, fn) in methods.items():
            us, results[key] = _time_loop(fn, problems, 1)
            best[key] = min(best[key], us)
    for key, (label, fn) in methods.items():
        out["methods"][key] = {"label": label, "us_per_solve": best[key]}
    ref = results["stiffness_lp"]
    ref_obj = np.array([r.objective for r in ref])
    ref_T = np.array([r.tensions for r in ref])
    ref_feas = np.array([r.feasible for r in ref])
    out["feasible_poses"] = int(ref_feas.sum())
    for key, res in results.items():
        entry = out["methods"][key]
        if key == "min_tension":
            entry["note"] = "another criterion (min T^T T): no objective agreement"
            entry["feasible_poses"] = int(sum(r.feasible for r in res))
            continue
        if key == "scipy_linprog_highs":
            solved = np.array([r is not None for r in res])
            obj = np.array([r[1] if r is not None else np.nan for r in res])
            T = np.array([r[0] if r is not None else np.full(rig.num_wires, np.nan)
                          for r in res])
            feas = solved
        else:
            obj = np.array([r.objective for r in res])
            T = np.array([r.tensions for r in res])
            feas = np.array([r.feasible for r in res])
        both = feas & ref_feas
        rel = np.abs(obj[both] - ref_obj[both]) / np.maximum(np.abs(ref_obj[both]), 1e-300)
        entry["max_rel_objective_diff"] = float(rel.max()) if rel.size else float("nan")
        entry["max_tension_diff_N"] = float(np.abs(T[both] - ref_T[both]).max()) \
            if both.any() else float("nan")
        entry["feasibility_disagreements"] = int((feas != ref_feas).sum())
    return out
