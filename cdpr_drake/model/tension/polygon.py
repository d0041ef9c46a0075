"""Criterion "polygon": the exact 2-D method for m - 6 == 2.

The feasible set of Eq. 21 in lambda = (lam1, lam2) is a convex polygon cut
out by the 2m lines ``N_i . lam = eta_i - T_bar_i`` and
``N_i . lam = phi_i - T_bar_i``. A linear objective attains its maximum over
a (bounded, non-empty) polygon at a vertex, and every vertex is the
intersection of two constraint lines. So: intersect all pairs of lines (the
two lines of one wire are parallel and skipped, which leaves
4 m (m - 1) / 2 = 112 points for m = 8), keep the points that satisfy all
2m inequalities, and take the best. :func:`polygon_vertices` is vectorised with
numpy (index tables built once); the solver runs the same enumeration compiled
(:func:`cdpr_drake.model.numerics.best_polygon_vertex`), which also skips the feasibility
check of every candidate that cannot beat the best vertex so far.
"""

from __future__ import annotations

import numpy as np

from cdpr_drake.model import numerics
from cdpr_drake.model.tension.common import StiffnessSolverBase

__all__ = ["PolygonSolver", "polygon_vertices"]

#: Relative tolerance (times the tension scale) for a line intersection to count
#: as a vertex of the polygon.
VERTEX_TOL = 1e-11


def _require_two(rig, method):
    if rig.num_redundant != 2:
        raise ValueError(f"the {method} method is two-dimensional: it needs m - 6 == 2 "
                         f"redundant wires, but rig {rig.name!r} has m = {rig.num_wires} "
                         f"(m - 6 = {rig.num_redundant}); use criterion 'stiffness' (the LP) "
                         f"for this rig")


class _PairTable:
    """Index tables of all pairs of constraint lines from two different wires.

    Lines are indexed in ``B = [lo; hi]`` (2m). For the P = m (m - 1) / 2
    wire pairs (a < b) and the four (lo/hi, lo/hi) choices, ``ja``, ``jb``
    (4, P) index the two lines' right-hand sides.
    """

    def __init__(self, m):
        self.m = m
        self.ia, self.ib = np.triu_indices(m, 1)
        ia, ib = self.ia, self.ib
        self.ja = np.stack([ia, ia, ia + m, ia + m])
        self.jb = np.stack([ib, ib + m, ib, ib + m])
        self.n = 4 * ia.size

    def intersections(self, N, lo, hi):
        """All pairwise intersections of the constraint lines as a (2, 4P) array.

        Parallel pairs (det = 0) give the point (0, 0) and near-parallel pairs
        far-away points; both are harmless because every candidate is then
        checked against all the inequalities, and a feasible candidate can
        never beat the best vertex.
        """
        ia, ib = self.ia, self.ib
        N0, N1 = N[:, 0], N[:, 1]
        a0, a1, b0, b1 = N0[ia], N1[ia], N0[ib], N1[ib]
        det = a0 * b1 - a1 * b0
        det[det == 0.0] = np.inf
        rdet = 1.0 / det
        B = np.concatenate((lo, hi))
        ba, bb = B[self.ja], B[self.jb]  # (4, P)
        XY = np.empty((2, 4, ia.size))
        np.multiply(ba, b1 * rdet, out=XY[0])
        XY[0] -= bb * (a1 * rdet)
        np.multiply(bb, a0 * rdet, out=XY[1])
        XY[1] -= ba * (b0 * rdet)
        return XY.reshape(2, self.n)


def _feasible_mask(N, lo, hi, XY, tol):
    """Which columns of XY (2, n) satisfy lo - tol <= N xy <= hi + tol."""
    mid = 0.5 * (lo + hi)
    half = 0.5 * (hi - lo) + tol
    V = N @ XY
    V -= mid[:, None]
    return (np.abs(V) <= half[:, None]).all(axis=0)


def polygon_vertices(N, lo, hi, tol=None) -> np.ndarray:
    """The vertices of {lam : lo <= N lam <= hi} (N is (m, 2)), unordered, duplicates removed.

    ``tol`` [same unit as lo/hi] defaults to 1e-11 times the largest |bound|.
    Returns an (n, 2) array (n = 0 for an empty polygon).
    """
    N = np.asarray(N, dtype=float)
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    if N.ndim != 2 or N.shape[1] != 2 or lo.shape != (N.shape[0],) or hi.shape != lo.shape:
        raise ValueError(f"polygon_vertices needs N (m, 2) and lo, hi (m,); got {N.shape}, "
                         f"{lo.shape}, {hi.shape}")
    if tol is None:
        tol = VERTEX_TOL * max(1.0, np.abs(lo).max(), np.abs(hi).max())
    XY = _PairTable(N.shape[0]).intersections(N, lo, hi)
    P = XY[:, _feasible_mask(N, lo, hi, XY, tol)].T
    if P.shape[0] == 0:
        return P
    scale = max(1.0, np.abs(P).max())
    _, first = np.unique(np.round(P / (1e-9 * scale)), axis=0, return_index=True)
    return P[np.sort(first)]


class PolygonSolver(StiffnessSolverBase):
    """Exact stiffness maximisation by vertex enumeration (m - 6 == 2 only).

    Same objective, weights, normalisation and continuity option as
    :class:`~cdpr_drake.model.tension.stiffness_lp.StiffnessLp`; the optimum
    objective agrees with the LP (ties on an optimal edge may pick another
    vertex of that edge).

    Raises:
        ValueError: the rig does not have exactly two redundant wires.
    """

    criterion = "polygon"
    criterion_solver_name = "polygon-vertices"

    def __init__(self, rig, weights=(0.3, 0.3, 0.4), normalization="elastic",
                 max_tension_step=None, feasibility_tol=1e-9):
        _require_two(rig, "polygon")
        super().__init__(rig, weights, normalization, max_tension_step, feasibility_tol)

    def _optimize(self, prob, lo, hi):
        lam = np.empty(2)
        if not numerics.best_polygon_vertex(prob.N, lo, hi, prob.c, VERTEX_TOL * prob.scale, lam):
            return None
        return lam, "polygon-vertices"
