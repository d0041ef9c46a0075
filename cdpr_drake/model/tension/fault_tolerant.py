"""Tension distribution over the wires that remain when some have failed (docs/model.md §13).

With wires F failed, the remaining m' = m - |F| wires must balance the wrench alone:
``J' T' + F = 0`` with J' the columns of J of the remaining wires, so the null space has
dimension m' - 6 (1 for the seed rig with one wire lost). In order:

1. the scenario's criterion on the remaining wires with the full bounds eta <= T' <= phi
   (a solver built once per set of failed wires, on the rig without them; a criterion that
   needs m - 6 = 2, such as the paper's Steps 1-4, falls back to the stiffness LP with the
   same weights);
2. where that is infeasible, the **relaxed minimum tension**: the largest s such that some
   T' with s <= T' <= phi balances the wrench (the max-min LP, ``best_min_tension``); then
   each wire's lower bound is relaxed only as far as a distribution at that level needs
   (an LP maximising the sum of the relaxed bounds, none above eta nor below s), and the
   criterion runs again with those bounds. Relaxing every wire to s instead would let the
   criterion drop wires that could stay at t_min to the level of the weakest one (the
   minimum-tension criterion does), where any disturbance slackens them;
3. where even s < ``floor`` (default 0 N: some remaining wire would have to push), **no
   distribution exists**: the step-2 tensions are clipped into [0, phi] (they no longer
   balance the wrench exactly) and the result says so (``exists`` False).

With m' = 6 the distribution is unique (T' = -J'^-1 F); with m' < 6 or a singular J' none
exists. The failed wires' tensions are 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cdpr_drake.model.kinematics import WireGeometry, null_space_basis
from cdpr_drake.model.tension.common import LeastViolationLp
from cdpr_drake.model.registry import build_block
from cdpr_drake.model.tension.criteria import StiffnessCriterion

__all__ = ["Redistribution", "FaultTolerantTensions", "best_minimum_tension"]

_TOL = 1e-6  # N: a best minimum tension this close to the floor still meets it (LP rounding)


@dataclass(frozen=True, eq=False)
class Redistribution:
    """The outcome of one distribution over the remaining wires.

    Attributes:
        tensions: (m,) [N], 0 on the failed wires.
        feasible: the full bounds eta <= T <= phi hold on the remaining wires.
        exists: some distribution balances the wrench with every remaining wire at >= floor
            (False: the tensions are the clipped max-min ones and do not balance it).
        min_tension: the lower tension bound used [N]: min(eta) of the remaining wires when
            feasible, else the relaxed one (``best_min_tension``).
        best_min_tension: the max-min tension s [N] (NaN when the full bounds were met).
        violation: how far the used lower bound is below eta [N] (0 when feasible).
        lam: (m' - 6,) null-space coordinates of the remaining wires' problem.
        objective: the criterion's objective when feasible, else NaN.
        failed: the failed wires' indices.
        message: what happened, in words.
    """

    tensions: np.ndarray
    feasible: bool
    exists: bool
    min_tension: float
    best_min_tension: float
    violation: float
    lam: np.ndarray
    objective: float
    failed: tuple
    message: str = ""


def _reduced_geometry(geometry: WireGeometry, keep) -> WireGeometry:
    return WireGeometry(geometry.position, geometry.rotation,
                        np.ascontiguousarray(geometry.attachment_vectors[keep]),
                        np.ascontiguousarray(geometry.vectors[keep]),
                        np.ascontiguousarray(geometry.lengths[keep]),
                        np.ascontiguousarray(geometry.unit_vectors[keep]),
                        np.ascontiguousarray(geometry.J[:, keep]))


def _deterministic_basis(J):
    """An orthonormal null-space basis of J whose columns have a positive entry of largest
    magnitude (so that lambda does not flip sign between samples)."""
    N = null_space_basis(J)
    for j in range(N.shape[1]):
        if N[np.argmax(np.abs(N[:, j])), j] < 0:
            N[:, j] = -N[:, j]
    return N


def best_minimum_tension(J, F, phi):
    """The max-min distribution of ``J T + F = 0`` with ``T <= phi``: ``(s, T)`` with s the
    largest minimum tension [N] any balancing distribution has (negative: some wire must
    push) and T (m,) one distribution that attains it. J (6, m) of full rank 6 with m > 6.

    Solved as min -s over (lambda, s) with T = T_bar + N lambda >= s, T <= phi (Clp)."""
    J = np.asarray(J, float)
    s, T, _ = _max_min(J, F, np.asarray(phi, float), _deterministic_basis(J))
    return s, T


def _relaxed_bounds(J, F, eta, phi, s):
    """Lower bounds eta' <= eta, as close to eta as the max-min level s allows: z maximising
    sum_i z_i subject to z_i <= eta_i, z_i <= T_i, s <= T <= phi, J T + F = 0 (Clp), less a
    rounding margin. Every wire that can keep its bound in a max-min distribution keeps it;
    the others are relaxed as little as the distribution needs (never below s)."""
    from pydrake.solvers import ClpSolver, MathematicalProgram

    m = J.shape[1]
    prog = MathematicalProgram()
    T = prog.NewContinuousVariables(m, "T")
    z = prog.NewContinuousVariables(m, "z")
    prog.AddLinearEqualityConstraint(J, -np.asarray(F, float), T)
    margin = _TOL * max(1.0, abs(s))
    prog.AddBoundingBoxConstraint(np.full(m, s - margin), phi, T)
    prog.AddBoundingBoxConstraint(np.full(m, -np.inf), eta, z)
    prog.AddLinearConstraint(np.hstack([np.eye(m), -np.eye(m)]), np.full(m, -np.inf),
                             np.zeros(m), np.concatenate([z, T]))
    prog.AddLinearCost(-np.ones(m), 0.0, z)
    result = ClpSolver().Solve(prog)
    if not result.is_success():
        return np.minimum(eta, s - margin)
    return np.minimum(eta, result.GetSolution(z) - margin)


def _max_min(J, F, phi, N):
    """(s, T, lambda) of the max-min distribution in the null-space basis N of J."""
    m = J.shape[1]
    T_bar = -np.linalg.pinv(J) @ np.asarray(F, float)
    out = LeastViolationLp(m, N.shape[1]).solve(N, np.full(m, -np.inf), phi - T_bar, -T_bar,
                                                np.full(m, np.inf))
    if out is None:
        raise ValueError("best_minimum_tension: the upper bounds phi leave no balancing "
                         "distribution at all")
    lam, s = out
    return -float(s), T_bar + N @ lam, np.asarray(lam, float)


class FaultTolerantTensions:
    """The distribution over the remaining wires for a tension criterion config.

    ``solve(geometry, F, eta, phi, failed, previous_tensions=None)``: ``geometry`` the full
    rig's WireGeometry at the desired pose, F (6,) the wrench to balance (J T + F = 0),
    eta/phi (m,) the bounds of Eq. 20, ``failed`` (m,) booleans. Solvers for each set of
    failed wires are built on first use and kept (scratch, like the criterion's programs:
    every solve is a function of its arguments). ``floor`` [N] is the lowest relaxed minimum
    tension still called a distribution.
    """

    def __init__(self, rig, criterion_config, floor: float = 0.0):
        self.rig = rig
        self.m = rig.num_wires
        self.floor = float(floor)
        self._config = criterion_config
        self._solvers = {}

    def _solver_for(self, keep):
        key = tuple(np.flatnonzero(keep))
        if key not in self._solvers:
            self._solvers[key] = self._build(keep)
        return self._solvers[key]

    def _build(self, keep):
        rig = self.rig
        per_wire = ("pulleys", "attachments", "ea", "t_min", "t_max", "damping", "a", "c", "r",
                    "tau_min", "tau_max")
        reduced = rig.replace(**{k: np.asarray(getattr(rig, k))[keep] for k in per_wire},
                              wire_names=tuple(n for n, k in zip(rig.wire_names, keep) if k))
        try:
            return build_block("criterion", self._config, reduced)
        except (ValueError, TypeError):
            weights = list(getattr(self._config, "weights", None) or [0.3, 0.3, 0.4])
            if len(weights) != 3:
                weights = [0.3, 0.3, 0.4]
            fallback = StiffnessCriterion(weights=weights, normalization=getattr(
                self._config, "normalization", "elastic"))
            return build_block("criterion", fallback, reduced)

    def solve(self, geometry: WireGeometry, F, eta, phi, failed, previous_tensions=None
              ) -> Redistribution:
        failed = np.asarray(failed, bool)
        keep = ~failed
        idx = tuple(int(i) for i in np.flatnonzero(failed))
        names = [self.rig.wire_names[i] for i in idx]
        m, mk = self.m, int(keep.sum())
        eta_k, phi_k = np.asarray(eta, float)[keep], np.asarray(phi, float)[keep]
        J = geometry.J[:, keep]
        full = np.zeros(m)

        def result(T, feasible, exists, used, best, lam, objective, message):
            full[keep] = T
            full.flags.writeable = False
            lam = np.asarray(lam, float)
            lam.flags.writeable = False
            violation = 0.0 if feasible else max(0.0, float(eta_k.min()) - used)
            return Redistribution(full, bool(feasible), bool(exists), float(used), float(best),
                                  violation, lam, float(objective), idx, message)

        if mk < 6 or np.linalg.matrix_rank(J) < 6:
            T = np.clip(np.linalg.lstsq(J, -np.asarray(F, float), rcond=None)[0], 0.0, phi_k)
            return result(T, False, False, 0.0, np.nan, np.zeros(0), np.nan,
                          f"without {names} the remaining {mk} wires cannot balance a general "
                          f"wrench (rank < 6): no distribution exists")
        if mk == 6:
            T = np.linalg.solve(J, -np.asarray(F, float))
            s = float(T.min())
            feasible = bool(np.all(T >= eta_k) and np.all(T <= phi_k))
            exists = s >= self.floor - _TOL and bool(np.all(T <= phi_k))
            message = "" if exists else (f"without {names} the unique distribution has a "
                                         f"minimum tension of {s:.3g} N: no distribution "
                                         f"exists")
            return result(np.clip(T, 0.0, phi_k), feasible, exists,
                          float(eta_k.min()) if feasible else s, s, np.zeros(0), np.nan, message)
        solver = self._solver_for(keep)
        reduced = _reduced_geometry(geometry, keep)
        N = _deterministic_basis(J)
        prev = None if previous_tensions is None else np.asarray(previous_tensions, float)[keep]
        res = solver.solve(reduced, F, eta_k, phi_k, N, prev)
        if res.feasible:
            return result(res.tensions, True, True, float(eta_k.min()), np.nan, res.lam,
                          res.objective, "")
        s, T, lam = _max_min(J, F, phi_k, N)
        relaxed = _relaxed_bounds(J, F, eta_k, phi_k, s)
        res = solver.solve(reduced, F, relaxed, phi_k, N, prev)
        if res.feasible:
            T, lam = res.tensions, res.lam
        if s >= self.floor - _TOL:
            return result(T, False, True, s, s, lam, np.nan,
                          f"without {names} no distribution keeps the remaining wires at "
                          f"t_min: minimum tension relaxed to {s:.3g} N")
        return result(np.clip(T, 0.0, phi_k), False, False, s, s, lam, np.nan,
                      f"without {names} no distribution keeps every remaining wire pulling "
                      f"(best minimum {s:.3g} N < floor {self.floor:g} N): no distribution "
                      f"exists; tensions clipped to [0, phi]")
