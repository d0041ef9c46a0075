"""Criterion "min_tension": minimise T^T W T subject to eta <= T <= phi (Section 5,
the usual tension-minimisation principle the paper compares against).

A MathematicalProgram QP over lambda (T = T_bar + N lam), built once and
updated in place each call. The default solver is Clarabel (interior point,
tolerances 1e-10); OSQP (ADMM, faster, less accurate) is the alternative
(``solver="osqp"``). Either answer is then polished in numpy: starting from the
solver's active set, a short primal-dual active-set iteration solves the KKT
system exactly (accepted only when primal feasible with non-negative
multipliers), which brings the answer to ~1e-12 relative.
"""

from __future__ import annotations

import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram, OsqpSolver, SolverOptions

from cdpr_drake.model.tension.common import TensionSolver, _check_weight_range

__all__ = ["MinTensionQp", "QP_SOLVERS"]

QP_SOLVERS = ("clarabel", "osqp")


class MinTensionQp(TensionSolver):
    """Minimum weighted-norm tensions, min T^T W T s.t. eta <= T <= phi.

    Args:
        rig: the Rig.
        weights: W of T^T W T, (m, m) symmetric positive-definite, or (m,) positive
            diagonal; None is the identity.
        solver: "clarabel" (default) or "osqp".
        max_tension_step: optional continuity threshold [N] (exact, as in StiffnessLp).
        polish: refine the QP solver's answer by an exact KKT solve on its
            active set (default True).
    """

    criterion = "min_tension"

    def __init__(self, rig, weights=None, solver="clarabel", max_tension_step=None, polish=True,
                 feasibility_tol=1e-9):
        super().__init__(rig, max_tension_step=max_tension_step,
                         feasibility_tol=feasibility_tol)
        m, k = self.m, self.k
        self.W = _weight_matrix(weights, m)
        if solver not in QP_SOLVERS:
            raise ValueError(f"solver is {solver!r}; use one of {QP_SOLVERS}")
        self.polish = bool(polish)
        self.prog = MathematicalProgram()
        self.lam = self.prog.NewContinuousVariables(k, "lam")
        self._cost = self.prog.AddQuadraticCost(np.eye(k), np.zeros(k), 0.0, self.lam,
                                                is_convex=True)
        self._constraint = self.prog.AddLinearConstraint(
            np.zeros((m, k)), np.full(m, -np.inf), np.full(m, np.inf), self.lam)
        self._cost_eval = self._cost.evaluator()
        self._constraint_eval = self._constraint.evaluator()
        self._options = SolverOptions()
        if solver == "osqp":
            self._solver = OsqpSolver()
            self.criterion_solver_name = "OSQP"
        else:
            self._solver = ClarabelSolver()
            self.criterion_solver_name = "Clarabel"
            for key in ("tol_gap_abs", "tol_gap_rel", "tol_feas"):
                self._options.SetOption(self._solver.solver_id(), key, 1e-10)

    def _complete(self, prob):
        WN = self.W @ prob.N
        H = prob.N.T @ WN
        g = WN.T @ prob.T_bar
        prob.H, prob.g = H, g
        self._cost_eval.UpdateCoefficients(2.0 * H, 2.0 * g, float(prob.T_bar @ self.W @ prob.T_bar))

    def _objective(self, prob, tensions):
        return float(tensions @ self.W @ tensions)

    def _optimize(self, prob, lo, hi):
        self._constraint_eval.UpdateCoefficients(prob.N, lo, hi)
        result = self._solver.Solve(self.prog, None, self._options)
        if not result.is_success():
            return None
        lam = result.GetSolution(self.lam)
        name = self.criterion_solver_name
        if self.polish:
            polished = _kkt_polish(prob.H, prob.g, prob.N, lo, hi, lam,
                                   self.feasibility_tol * prob.scale)
            if polished is not None:
                lam, name = polished, name + "+KKT"
        return lam, name


def _weight_matrix(W, m):
    if W is None:
        return np.eye(m)
    W = np.asarray(W, dtype=float)
    if W.shape == (m,):
        if not np.all(W > 0) or not np.all(np.isfinite(W)):
            raise ValueError(f"weights (the diagonal of W) is {W.tolist()}; all entries must "
                             f"be finite and > 0")
        _check_weight_range(W, "weights (the diagonal of W)")
        return np.diag(W)
    if W.shape != (m, m):
        raise ValueError(f"weights has shape {W.shape}; pass an ({m}, {m}) symmetric "
                         f"positive-definite matrix, {m} positive diagonal weights, or None for the identity")
    if not np.all(np.isfinite(W)) or not np.allclose(W, W.T, rtol=1e-12, atol=1e-12 * np.abs(W).max()):
        raise ValueError("weights must be a finite symmetric matrix W (T^T W T); symmetrise it")
    try:
        np.linalg.cholesky(W)
    except np.linalg.LinAlgError:
        raise ValueError("weights is not positive definite; T^T W T needs an SPD weight") from None
    _check_weight_range(np.linalg.eigvalsh(W), "the eigenvalues of weights")
    return W


def _kkt_polish(H, g, N, lo, hi, lam, tol):
    """Exact solution of min 1/2 x^T H x + g^T x s.t. lo <= N x <= hi, by a
    primal-dual active-set iteration started from the QP solver's answer ``lam``.

    The rows within 1e-5 of the tension scale of their bound at ``lam`` are the
    first guess of the active set; then rows with a negative multiplier are
    dropped and violated rows added until the KKT conditions hold. Returns the
    polished x, or None if that fails (the solver's answer is then kept).
    """
    G = np.vstack([N, -N])
    h = np.concatenate([hi, -lo])
    scale = max(1.0, float(np.abs(h).max()))
    act = np.flatnonzero(h - G @ lam <= 1e-5 * scale).tolist()
    for _ in range(2 * G.shape[0]):
        sol = _equality_qp(H, g, G[act], h[act])
        if sol is None:
            return None
        x, mu = sol
        if act:
            i = int(np.argmin(mu))
            if mu[i] < -1e-9 * max(1.0, float(np.abs(mu).max())):
                del act[i]
                continue
        viol = G @ x - h
        j = int(np.argmax(viol))
        if viol[j] > tol:
            act.append(j)
            continue
        return x
    return None


def _equality_qp(H, g, A, b):
    """(x, mu) with H x + g + A^T mu = 0, A x = b; None if inconsistent."""
    k, na = H.shape[0], A.shape[0]
    K = np.zeros((k + na, k + na))
    K[:k, :k] = H
    K[:k, k:] = A.T
    K[k:, :k] = A
    rhs = np.concatenate([-g, b])
    try:
        sol = np.linalg.solve(K, rhs)
    except np.linalg.LinAlgError:  # singular K, e.g. two wires with equal rows
        sol = np.full(k + na, np.nan)
    limit = 1e-9 * max(1.0, float(np.abs(rhs).max()))
    if not np.isfinite(sol).all() or np.abs(K @ sol - rhs).max() > limit:
        sol = np.linalg.lstsq(K, rhs, rcond=None)[0]  # dependent rows: min-norm multipliers
        if np.abs(K @ sol - rhs).max() > limit:
            return None
    return sol[:k], sol[k:]
