"""Criterion "stiffness": the linear program of Eq. 21 over lambda, with Clp.

maximise ``f(lam) = sum_j w_j K_jj(T_bar + N lam) / s_j`` (see
:class:`~cdpr_drake.model.tension.common.StiffnessObjective`) subject to
``eta - T_bar <= N lam <= phi - T_bar`` and, optionally, the continuity rows
``|T_bar + N lam - T_prev|_inf <= max_tension_step`` (docs/model.md §8.4), which tighten the
same rows (no extra constraints). The program is built once in the
constructor; each :meth:`StiffnessLp.solve` updates the cost and the
constraint binding in place (``UpdateCoefficients``) and calls Clp.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.solvers import ClpSolver, MathematicalProgram

from cdpr_drake.model.tension.common import StiffnessSolverBase

__all__ = ["StiffnessLp"]


class StiffnessLp(StiffnessSolverBase):
    """Stiffness-maximising tension distribution as a MathematicalProgram LP (Clp).

    Args:
        rig: the :class:`~cdpr_drake.model.rig.Rig`.
        weights: (g1, g2, g3) on (K_XX, K_ZZ, K_beta_beta), or 6 weights on the
            diagonal of K. Default (0.3, 0.3, 0.4), Section 6.
        normalization: "elastic" (divide K_jj by the zero-tension elastic
            stiffness at the pose, docs/model.md §8.3) or "none".
        max_tension_step: continuity threshold [N] on ||T - T_prev||_inf, or None. When
            the threshold cannot be met with the bounds, it is enlarged to the
            smallest value that can (``continuity_relaxed`` in the result).

    Attributes:
        prog: the MathematicalProgram (the same object for every solve).
    """

    criterion = "stiffness"
    criterion_solver_name = "Clp"

    def __init__(self, rig, weights=(0.3, 0.3, 0.4), normalization="elastic",
                 max_tension_step=None, feasibility_tol=1e-9):
        super().__init__(rig, weights, normalization, max_tension_step, feasibility_tol)
        m, k = self.m, self.k
        self.prog = MathematicalProgram()
        self.lam = self.prog.NewContinuousVariables(k, "lam")
        self._cost = self.prog.AddLinearCost(np.zeros(k), 0.0, self.lam)
        self._constraint = self.prog.AddLinearConstraint(
            np.zeros((m, k)), np.full(m, -np.inf), np.full(m, np.inf), self.lam)
        self._cost_eval = self._cost.evaluator()
        self._constraint_eval = self._constraint.evaluator()
        self._solver = ClpSolver()

    def _complete(self, prob):
        super()._complete(prob)
        # Clp minimises: cost = -c . lam (the constant part of f is irrelevant),
        # scaled to unit norm: c is ~1e-6 with the elastic normalisation, below
        # Clp's absolute dual tolerance (1e-7), which would stop it early.
        # math.sqrt is np.sqrt's correctly rounded root, and c / -cn equals -c / cn exactly,
        # in one array operation.
        cn = math.sqrt(prob.c @ prob.c)
        self._cost_eval.UpdateCoefficients(np.divide(prob.c, -cn) if cn > 0 else -prob.c, 0.0)

    def _optimize(self, prob, lo, hi):
        self._constraint_eval.UpdateCoefficients(prob.N, lo, hi)
        result = self._solver.Solve(self.prog)
        if not result.is_success():
            return None
        # lam are the program's first k decision variables: their values by position, without
        # GetSolution's look-up of each variable.
        return result.get_x_val()[:self.k], "Clp"
