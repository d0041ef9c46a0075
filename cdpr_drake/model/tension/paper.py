"""Criterion "paper": the fast search of Section 5 (Steps 1-4), for m - 6 == 2.

The problem is the stiffness LP of Eq. 21 over the lambda polygon
``{lam : eta - T_bar <= N lam <= phi - T_bar}`` (see
:mod:`cdpr_drake.model.tension.polygon`). The paper's steps, and how each is read
here (the text is short; where a literal reading fails, the fix is stated):

Step 1 (initial solution). The paper picks three of the 2m constraints,
    turns them into lines, intersects them pairwise, checks that the three
    points satisfy "the rest" of the inequalities and takes a convex
    combination; "if not, another selection is needed". A point that lies on
    two constraint lines and satisfies all the other inequalities is a vertex
    of the polygon, so a successful selection is three vertices. Taken
    literally (all three points from the *same* three lines) that requires the
    three lines to be pairwise adjacent edges, i.e. the polygon to be a
    triangle; on the seed rig at beta = 0 every line is parallel to one of two
    directions (docs/model.md §2, the null-space families) and no triple of lines even
    has three intersections. *Reading*: intersect all pairs of lines
    (vectorised), keep the feasible points (the vertices), and take three of
    them -- the first, the one farthest from it, and the one farthest from the
    line through those two -- and start from their centroid, a feasible point
    (interior unless the polygon is degenerate). No vertex at all means the
    problem is infeasible: the least-violation LP reports it.
Step 2 (search direction). From the start point, step forward along the
    gradient c of the objective and along -c, evaluate the objective at both
    candidates and search along the better one. (For this linear objective +c
    always wins; the evaluation is kept as written.)
Step 3 (line search). Along the direction, take steps of doubling length
    ("larger step") until a point leaves the feasible region; then bisect
    ("dichotomy") between the last inside and the first outside point until
    the interval is shorter than ``bisection_tol`` times the polygon size.
    The inner end is kept, so the point is feasible.
    *Continuation* (the paper: "until the optimal point on the boundary is
    obtained"): a ray from an interior point ends on an edge, not in general
    at the optimal vertex. So from the boundary point the search continues
    along the active edge in the improving direction, again with doubling
    steps and bisection, until the next vertex; at a vertex the next edge is
    followed if it still improves the objective. It stops at a vertex where
    no feasible edge direction improves (the optimum of a linear objective
    over a convex polygon), or on an edge parallel to the objective's level
    lines (every point of which is optimal).
Step 4 (tension continuity, with ``max_tension_step`` and previous tensions). If
    ``||T - T_prev||_inf <= max_tension_step`` the optimum is kept. Otherwise the paper
    "moves back to the feasible region ... and the inferior solution is
    obtained". *Reading*: the region is the one where continuity holds; the
    search moves from the optimum lam* back toward the previous solution
    lam_prev (the lambda whose tensions are closest to T_prev in the least
    squares sense: lam_prev = argmin ||T_bar + N lam - T_prev||_2) along the
    segment lam(s) = lam* + s (lam_prev - lam*), and takes, by bisection, the
    smallest s (hence the best objective on the segment) with
    ``||T(s) - T_prev||_inf <= max_tension_step`` and T(s) within the bounds. If no
    point of the segment meets that bound, the point of the feasible part of the
    segment closest to lam_prev is returned with ``continuity_relaxed`` set
    and ``continuity_epsilon`` the distance actually achieved. This is a
    heuristic: the exact best point within the bound is the continuity LP of
    :class:`~cdpr_drake.model.tension.stiffness_lp.StiffnessLp` (docs/model.md §8.4),
    whose objective is never lower.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cdpr_drake.model.tension.common import StiffnessSolverBase
from cdpr_drake.model.tension.polygon import VERTEX_TOL, _feasible_mask, _PairTable, _require_two

__all__ = ["PaperSolver"]


class PaperSolver(StiffnessSolverBase):
    """The paper's fast algorithm (Section 5, Steps 1-4); see the module docstring.

    Args:
        rig, weights, normalization: as :class:`StiffnessLp`.
        max_tension_step: Step 4 continuity threshold [N], or None to skip Step 4.
        bisection_tol: bisection stops when the bracket is shorter than this
            times the polygon size (default 1e-12: the objective then agrees
            with the LP to ~1e-12 relative, far inside the 1e-7 asked for).
        max_edges: safety limit on the number of edges walked in Step 3.

    Raises:
        ValueError: the rig does not have exactly two redundant wires.
    """

    criterion = "paper"
    criterion_solver_name = "paper-bisection"
    exact_continuity = False

    def __init__(self, rig, weights=(0.3, 0.3, 0.4), normalization="elastic",
                 max_tension_step=None, bisection_tol=1e-12, max_edges=None, feasibility_tol=1e-9):
        _require_two(rig, "paper")
        super().__init__(rig, weights, normalization, max_tension_step, feasibility_tol)
        if not 0 < bisection_tol < 1e-3:
            raise ValueError(f"bisection_tol is {bisection_tol}; use a value in (0, 1e-3), "
                             f"e.g. 1e-12")
        self.bisection_tol = float(bisection_tol)
        self.max_edges = 2 * self.m + 2 if max_edges is None else int(max_edges)
        self._pairs = _PairTable(self.m)

    # -- Steps 1-3 ------------------------------------------------------------
    def _optimize(self, prob, lo, hi):
        N = prob.N
        G = np.vstack([N, -N])
        h = np.concatenate([hi, -lo])
        ftol = VERTEX_TOL * prob.scale

        # Step 1: feasible line intersections (vertices); centroid of three.
        XY = self._pairs.intersections(N, lo, hi)
        keep = _feasible_mask(N, lo, hi, XY, ftol)
        if not keep.any():
            return None
        V = XY[:, keep].T
        v0 = V[0]
        dv = V - v0
        i1 = int(np.argmax((dv * dv).sum(axis=1)))
        v1 = V[i1]
        e = v1 - v0
        i2 = int(np.argmax(np.abs(e[0] * dv[:, 1] - e[1] * dv[:, 0])))
        x = (v0 + v1 + V[i2]) / 3.0
        size = float(np.sqrt(e @ e))
        if size == 0.0:
            return v0.copy(), "paper-bisection"  # the polygon is a single point
        c = prob.c
        cn = float(np.sqrt(c @ c))
        if cn == 0.0:
            return x, "paper-bisection"  # constant objective: any feasible point is optimal
        step0 = 1e-3 * size
        tol_t = self.bisection_tol * max(size, float(np.abs(x).max()))

        # Step 2: forward steps along +c and -c, keep the better candidate.
        d = c / cn
        d = d if c @ (x + step0 * d) >= c @ (x - step0 * d) else -d

        # Step 3: doubling steps to leave the region, then bisection.
        act_tol = self.feasibility_tol * prob.scale
        x = self._ray_to_boundary(G, h, x, d, step0, tol_t, ftol, act_tol)

        # Continuation along the active edges until the optimal vertex.
        for _ in range(self.max_edges):
            e = _improving_edge(G, h - G @ x, c, act_tol)
            if e is None:
                break
            x_new = self._ray_to_boundary(G, h, x, e, step0, tol_t, ftol, act_tol)
            if np.array_equal(x_new, x):
                break
            x = x_new
        return x, "paper-bisection"

    @staticmethod
    def _ray_to_boundary(G, h, x, d, step0, tol_t, ftol, act_tol):
        """Last feasible point of x + t d (t >= 0): doubling steps, then bisection.

        Rows inactive at x are tested exactly (zero tolerance), so the blocking
        row ends on its line up to rounding. Rows already active at x (slack <=
        act_tol: the edge being followed and the vertex's other rows) have been
        checked by the caller not to lose slack along d; they get ``ftol`` of
        room so that rounding along the edge does not stop the walk.
        """
        slack = h - G @ x
        slack = np.where(slack <= act_tol, np.maximum(slack, 0.0) + ftol, slack)
        Gd = G @ d
        t_in, t = 0.0, step0
        for _ in range(200):
            if not np.all(slack >= t * Gd):
                break
            t_in, t = t, 2.0 * t
        else:  # pragma: no cover - the polygon is bounded
            raise RuntimeError("paper search: the feasible region looks unbounded")
        t_out = t
        while t_out - t_in > tol_t:
            mid = 0.5 * (t_in + t_out)
            if np.all(slack >= mid * Gd):
                t_in = mid
            else:
                t_out = mid
        return x + t_in * d

    # -- Step 4 ---------------------------------------------------------------
    def _continuity_step(self, prob, result, eps):
        T_prev = prob.previous
        dist = float(np.abs(result.tensions - T_prev).max())
        if dist <= eps:
            return _replace(result, continuity_epsilon=eps)
        N = prob.N
        lam_prev = np.linalg.solve(N.T @ N, N.T @ (T_prev - prob.T_bar))
        lam0 = result.lam
        step = lam_prev - lam0
        ftol = VERTEX_TOL * prob.scale
        lo, hi = prob.lo - ftol, prob.hi + ftol
        tol_s = self.bisection_tol

        def inside(s):
            v = N @ (lam0 + s * step)
            return np.all(v >= lo) and np.all(v <= hi)

        def cont(s):
            return float(np.abs(prob.T_bar + N @ (lam0 + s * step) - T_prev).max())

        s_f = 1.0
        if not inside(1.0):
            s_in, s_out = 0.0, 1.0
            while s_out - s_in > tol_s:
                mid = 0.5 * (s_in + s_out)
                s_in, s_out = (mid, s_out) if inside(mid) else (s_in, mid)
            s_f = s_in
        if cont(s_f) > eps:
            lam = lam0 + s_f * step
            achieved = cont(s_f)
            base = self._result(prob, lam, "paper-bisection+step4", continuity_epsilon=achieved,
                                continuity_relaxed=True,
                                message=f"Step 4: max_tension_step {eps:g} N not reachable along the "
                                        f"segment to the previous solution; "
                                        f"||T - T_prev||_inf = {achieved:g} N")
            return base
        s_bad, s_good = 0.0, s_f
        while s_good - s_bad > tol_s:
            mid = 0.5 * (s_bad + s_good)
            if cont(mid) <= eps:
                s_good = mid
            else:
                s_bad = mid
        return self._result(prob, lam0 + s_good * step, "paper-bisection+step4",
                            continuity_epsilon=eps,
                            message=f"Step 4: moved back toward the previous solution "
                                    f"(s = {s_good:.6g}) to keep ||T - T_prev||_inf <= {eps:g} N")


def _improving_edge(G, slack, c, act_tol):
    """Unit direction along an active edge that keeps every active row feasible and
    increases c . x the most, or None (optimal vertex or optimal edge)."""
    act = np.flatnonzero(slack <= act_tol)
    if act.size == 0:
        return None
    Ga = G[act]
    n = Ga / np.sqrt((Ga * Ga).sum(axis=1))[:, None]
    dirs = np.vstack([np.column_stack([-n[:, 1], n[:, 0]]), np.column_stack([n[:, 1], -n[:, 0]])])
    ok = (dirs @ n.T <= 1e-12).all(axis=1)  # no active row loses slack
    gain = dirs @ c
    gain = np.where(ok, gain, -np.inf)
    best = int(np.argmax(gain))
    if not gain[best] > 1e-12 * float(np.sqrt(c @ c)):
        return None
    return dirs[best]


def _replace(result, **changes):
    return dataclasses.replace(result, **changes)
