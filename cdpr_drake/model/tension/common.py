"""Shared pieces of the tension distribution: bounds (Eq. 20), the particular
solution (Eq. 19), the result type, the stiffness objective, and the base class
every criterion derives from.

Conventions (every module of :mod:`cdpr_drake.model.tension` follows them):

* ``F`` (6,) is the external wrench on the aircraft about O', in world
  coordinates, [force (N); moment (N m)], gravity *included*. The wires balance
  it: ``J T + F = 0`` (statics, or the dynamic balance when F carries the
  inertial terms of Eq. 19).
* ``T = T_bar + N lam`` (Eq. 18) with ``T_bar = -J^+ F`` the minimum-norm
  particular solution (Eq. 19) and N (m, m-6) a basis of Null(J).
* The admissible set is ``eta <= T <= phi`` (Eq. 20). In lambda this is
  ``eta - T_bar <= N lam <= phi - T_bar`` (Eq. 21), the 2m half-planes of the
  "lambda polygon" when m - 6 == 2. Row i of the one-sided form
  ``G lam <= h`` with ``G = [N; -N]`` is the bound ``(i, "max")`` for i < m and
  ``(i - m, "min")`` otherwise.
* Tensions are in N, stiffnesses in N/m (translation) and N m/rad (rotation).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import NamedTuple, Optional

import numpy as np
from pydrake.solvers import ClpSolver, MathematicalProgram

from cdpr_drake.model import formulas, numerics
from cdpr_drake.model.bounds import CONFIG_BOUNDS, MAX_LOAD, MAX_WEIGHT_RATIO
from cdpr_drake.model.scalars import compiled
from cdpr_drake.model.kinematics import (
    WireGeometry, null_space_basis, singular_message, singular_structure)

__all__ = [
    "TensionResult",
    "TensionBounds",
    "tension_bounds",
    "minimum_norm_tensions",
    "StiffnessObjective",
    "stiffness_weights_vector",
    "LeastViolationLp",
    "TensionSolver",
    "StiffnessSolverBase",
    "NORMALIZATIONS",
]

NORMALIZATIONS = ("elastic", "none")


# --------------------------------------------------------------------------
# Result type.
# --------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class TensionResult:
    """The outcome of one tension distribution, for every criterion.

    Attributes:
        tensions: (m,) T = T_bar + N lam [N]. For an infeasible problem, the
            tensions at the least-violating lambda (they meet J T + F = 0 but
            exceed some bound by ``violation``).
        lam: (m - 6,) null-space coordinates in the basis N that was used.
        feasible: True when eta <= T <= phi holds (to rounding; the
            reported tensions of every criterion meet the bounds to ~1e-8 N);
            False when no lambda meets the bounds (the least uniform violation
            exceeds ``feasibility_tol`` times the tension scale). The tensions'
            only: two wires that touch are not seen here
            (:func:`cdpr_drake.model.kinematics.wire_clearance`).
        active_constraints: ((wire index, "min" | "max"), ...) bounds active
            at the solution (for an infeasible problem: the bounds violated by
            the full ``violation``).
        objective: the criterion's value at ``tensions``: the weighted
            stiffness sum (to be maximised; see :class:`StiffnessObjective`)
            for the stiffness criteria, T^T W T [N^2] for "min_tension".
        solver: what produced the numbers (e.g. "Clp", "Clarabel+KKT",
            "paper-bisection", "polygon-vertices"; "+least-violation-LP" when
            infeasible).
        solve_time: wall-clock time of the solve [s].
        criterion: "stiffness", "min_tension", "paper" or "polygon".
        violation: the smallest uniform bound violation s [N] (min s subject
            to eta - s <= T <= phi + s); 0.0 when feasible.
        violated_wires: indices of the wires that exceed their bounds by s at
            the least-violating lambda; () when feasible.
        continuity_epsilon: the bound on ||T - T_prev||_inf actually enforced
            (None when no continuity was asked for or no previous tensions
            were given).
        continuity_relaxed: True when the requested max_tension_step could not be met
            and was enlarged (exact methods) or the paper's Step 4 could not
            reach it.
        message: a short human-readable note (empty when all is well).

    The arrays are read-only; copy them to modify.
    """

    tensions: np.ndarray
    lam: np.ndarray
    feasible: bool
    active_constraints: tuple
    objective: float
    solver: str
    solve_time: float
    criterion: str = ""
    violation: float = 0.0
    violated_wires: tuple = ()
    continuity_epsilon: Optional[float] = None
    continuity_relaxed: bool = False
    message: str = ""


# --------------------------------------------------------------------------
# Bounds (Eq. 20) and the particular solution (Eq. 19).
# --------------------------------------------------------------------------


class TensionBounds(NamedTuple):
    """eta <= T <= phi [N], Eq. 20. Unpacks as ``eta, phi = tension_bounds(...)``."""

    eta: np.ndarray
    phi: np.ndarray


def _load(value, n, name, what=""):
    """:func:`_vector`, and every entry within +-:data:`MAX_LOAD`."""
    arr = _vector(value, n, name, what)
    if not numerics.all_finite(arr) or np.abs(arr).max() > MAX_LOAD:
        raise ValueError(f"{name} = {arr.tolist()} has an entry beyond {MAX_LOAD:g} (a million "
                         f"tonnes-force); pass physical values{what}")
    return arr


def _vector(value, n, name, what=""):
    """``value`` as a finite float (n,) array (not copied when it already is one)."""
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (n,):
        arr = value  # fast path for the 100 Hz callers
    else:
        if value is None:
            raise ValueError(f"{name} is None; pass {n} numbers{what}")
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name} is {value!r}; pass {n} numbers{what}") from None
        if arr.shape != (n,):
            raise ValueError(f"{name} has shape {arr.shape}; pass {n} numbers{what}")
    if not numerics.all_finite(arr):
        raise ValueError(f"{name} has a non-finite entry {arr.tolist()}; pass finite numbers{what}")
    return arr


def tension_bounds(rig, theta_dot_d=None, theta_ddot_d=None) -> TensionBounds:
    """The tension bounds of Eq. 20, wire limits and motor torque limits together.

    ``phi_i = min(t_max_i, (tau_max_i - a_i theta_ddot_d_i - c_i theta_dot_d_i) / r_i)``,
    ``eta_i = max(t_min_i, (tau_min_i - a_i theta_ddot_d_i - c_i theta_dot_d_i) / r_i)``,
    from the drive model a theta_dd + c theta_d + r t = tau (Eq. 12): the motor
    must supply the torque that accelerates and drags its own drive besides
    holding the wire.

    Args:
        theta_dot_d, theta_ddot_d: (m,) desired motor rates [rad/s] and
            accelerations [rad/s^2] (theta grows when the wire is reeled in);
            None means zero.

    Returns:
        TensionBounds(eta, phi). A wire whose torque limits cannot be met has
        eta_i > phi_i; the solvers then report the problem as infeasible.
    """
    m = rig.num_wires
    th_d = np.zeros(m) if theta_dot_d is None else _vector(theta_dot_d, m, "theta_dot_d",
                                                             what=" [rad/s] (one per wire)")
    th_dd = np.zeros(m) if theta_ddot_d is None else _vector(theta_ddot_d, m, "theta_ddot_d",
                                                               what=" [rad/s^2] (one per wire)")
    eta, phi = np.empty(m), np.empty(m)
    compiled(formulas.tension_bounds)(th_d, th_dd, rig.a, rig.c, rig.r, rig.tau_min,
                                      rig.tau_max, rig.t_min, rig.t_max, eta, phi)
    return TensionBounds(eta, phi)


def _structure_matrix(geometry, m=None) -> np.ndarray:
    J = geometry.J if isinstance(geometry, WireGeometry) else np.asarray(geometry, dtype=float)
    if J.ndim != 2 or J.shape[0] != 6 or (m is not None and J.shape[1] != m):
        want = f"(6, {m})" if m is not None else "(6, m)"
        raise ValueError(f"geometry: the structure matrix J has shape {J.shape}; pass a "
                         f"WireGeometry (kinematics.wire_geometry) or a {want} array")
    return J


def minimum_norm_tensions(geometry, F) -> np.ndarray:
    """The particular solution T_bar = -J^+ F of J T + F = 0 (Eq. 19).

    Args:
        geometry: a :class:`~cdpr_drake.model.kinematics.WireGeometry` or J (6, m).
        F: (6,) external wrench on the body about O' (world), gravity included.

    Raises:
        ValueError: bad shapes, or J has rank < 6 (singular pose).
    """
    J = _structure_matrix(geometry)
    F = _load(F, 6, "F", what=" [force N (3); moment about O' N m (3)], world frame")
    _float_only(J, "J")
    if singular_structure(J):
        raise ValueError(singular_message(J))
    return _min_norm(J, F)


def _float_only(arr, what):
    if arr.dtype != np.float64:
        raise TypeError(f"{what} has dtype {arr.dtype}; the tension library works on float "
                        f"poses (evaluate AutoDiffXd/symbolic models at float values first)")


def _min_norm(J, F):
    # -J^T (J J^T)^-1 F by a Cholesky factorisation of J J^T (numerics.min_norm_tensions).
    _float_only(J, "J")
    T_bar = np.empty(J.shape[1])
    if not numerics.min_norm_tensions(J, F, T_bar):
        raise ValueError(_SINGULAR_GRAM)
    return T_bar


_SINGULAR_GRAM = ("J J^T is singular: the pose is singular (rank J < 6) and the wrench cannot "
                  "be balanced; move away from the singular pose")


# --------------------------------------------------------------------------
# The stiffness objective (Eq. 21, docs/model.md §7.2 and §8.3).
# --------------------------------------------------------------------------


def stiffness_weights_vector(weights) -> np.ndarray:
    """(6,) weights on diag(K) from the paper's (g1, g2, g3) on (K_XX, K_ZZ,
    K_beta_beta) or from 6 weights on all diagonal entries."""
    w = np.asarray(weights, dtype=float)
    if w.shape == (3,):
        w = np.array([w[0], 0.0, w[1], 0.0, w[2], 0.0])
    elif w.shape != (6,):
        raise ValueError(f"weights has shape {w.shape}; pass (g1, g2, g3) for (K_XX, K_ZZ, "
                         f"K_beta_beta) or 6 weights for the whole diagonal of K")
    if not np.all(np.isfinite(w)):
        raise ValueError(f"weights has a non-finite entry {w.tolist()}; pass finite numbers")
    if np.any(w < 0) or not np.any(w > 0):
        raise ValueError(f"weights {w.tolist()} must be >= 0 with at least one > 0: a negative "
                         f"weight would minimise that stiffness")
    _check_weight_range(w, "weights")
    return w


def _check_weight_range(w, name) -> None:
    """Weights the LP can resolve: each <= 1e6 and the largest at most
    :data:`cdpr_drake.model.bounds.MAX_WEIGHT_RATIO` times the smallest positive one (a weight of
    1e300 made the solver return wrong "feasible" tensions)."""
    top = CONFIG_BOUNDS["criterion", "StiffnessCriterion"]["weights"].hi
    positive = w[w > 0]
    if w.max() > top or (positive.size and positive.max() > MAX_WEIGHT_RATIO * positive.min()):
        raise ValueError(f"{name} {w.tolist()}: each must be <= {top:g} and the largest at most "
                         f"{MAX_WEIGHT_RATIO:g} times the smallest positive one (the solver "
                         f"cannot resolve more); use weights of comparable size (or 0)")


class StiffnessObjective:
    """The weighted stiffness sum of Eq. 21, affine in the tensions.

    ``f(T) = sum_j w_j K_jj(T) / s_j`` with ``K_jj(T) = offset_j + slope_j . T``
    (reels locked, K = K_e + K_g, docs/model.md §7.2) and the scale s_j chosen by
    ``normalization`` (docs/model.md §8.3):

    * ``"elastic"`` (default): s_j = offset_j = sum_i EA_i / l_i J_ji^2, the
      zero-tension elastic stiffness at the current pose, so each term is
      dimensionless and about 1; f is then about sum_j w_j (1 + O(t / EA)).
    * ``"none"``: s_j = 1, the raw weighted sum of N/m and N m/rad.

    The diagonal is the closed form of docs/model.md §7.3
    (:func:`cdpr_drake.model.formulas.stiffness_objective`, compiled), which the tests check against
    the full matrix of ``stiffness.stiffness_matrix`` and against a finite difference of the
    wires' wrench.
    """

    def __init__(self, weights=(0.3, 0.3, 0.4), normalization="elastic"):
        self.weights = stiffness_weights_vector(weights)
        if normalization not in NORMALIZATIONS:
            raise ValueError(f"normalization is {normalization!r}; use one of {NORMALIZATIONS} "
                             f"(docs/model.md §8.3)")
        self.normalization = normalization
        self._elastic = normalization == "elastic"

    @staticmethod
    def _ea_of(rig):
        ea = rig.ea
        return ea if type(ea) is np.ndarray and ea.dtype == np.float64 else np.asarray(ea, float)

    def tension_coefficients(self, rig, geometry: WireGeometry):
        """(constant, s (m,)) with f(T) = constant + s @ T at this pose."""
        if not isinstance(geometry, WireGeometry):
            raise ValueError("geometry: the stiffness criteria need a WireGeometry "
                             "(kinematics.wire_geometry), not a bare J: the stiffness depends on "
                             "the wire lengths and attachment vectors")
        _float_only(geometry.J, "geometry.J")
        s = np.empty(geometry.lengths.shape[0])
        const = compiled(formulas.stiffness_objective)(
            geometry.attachment_vectors, geometry.unit_vectors, geometry.lengths,
            self._ea_of(rig), self.weights, self._elastic, s)
        if not math.isfinite(const):
            raise ValueError("StiffnessObjective: the zero-tension elastic stiffness is not > 0 "
                             "at this pose (a wire of zero EA or infinite length?); use "
                             "normalization='none' or check the rig")
        return float(const), s


# --------------------------------------------------------------------------
# Least violation LP (infeasible problems) and continuity relaxation.
# --------------------------------------------------------------------------


class LeastViolationLp:
    """min s over (lam, s) subject to
    ``fixed_lo <= N lam <= fixed_hi`` and ``slack_lo - s <= N lam <= slack_hi + s``.

    * Uniform bound violation: fixed rows unbounded, slack rows = the bounds;
      s* > 0 means infeasible and s* is the smallest uniform violation.
    * Continuity relaxation: fixed rows = the bounds, slack rows = T_prev - T_bar
      on both sides; s* is the smallest ||T - T_prev||_inf achievable.

    One MathematicalProgram (Clp), built once, updated in place per call.
    """

    def __init__(self, m, k):
        self.m, self.k = m, k
        prog = MathematicalProgram()
        x = prog.NewContinuousVariables(k + 1, "lam_s")
        self._x = x
        self.prog = prog
        c = np.zeros(k + 1)
        c[-1] = 1.0
        prog.AddLinearCost(c, 0.0, x)
        inf = np.full(m, np.inf)
        self._fixed = prog.AddLinearConstraint(np.hstack([np.zeros((m, k)), np.zeros((m, 1))]),
                                               -inf, inf, x)
        self._slack = prog.AddLinearConstraint(np.zeros((2 * m, k + 1)),
                                               np.full(2 * m, -np.inf), np.full(2 * m, np.inf), x)
        self._A_fixed = np.zeros((m, k + 1))
        self._A_slack = np.zeros((2 * m, k + 1))
        self._A_slack[:m, k] = 1.0
        self._A_slack[m:, k] = -1.0
        self._solver = ClpSolver()

    def solve(self, N, fixed_lo, fixed_hi, slack_lo, slack_hi):
        """Returns (lam, s) or None when even the fixed rows are infeasible."""
        m, k = self.m, self.k
        self._A_fixed[:, :k] = N
        self._fixed.evaluator().UpdateCoefficients(self._A_fixed, fixed_lo, fixed_hi)
        self._A_slack[:m, :k] = N
        self._A_slack[m:, :k] = N
        inf = np.full(m, np.inf)
        self._slack.evaluator().UpdateCoefficients(
            self._A_slack, np.concatenate([slack_lo, -inf]), np.concatenate([inf, slack_hi]))
        result = self._solver.Solve(self.prog)
        if not result.is_success():
            return None
        x = result.GetSolution(self._x)
        return x[:k], float(x[k])


# --------------------------------------------------------------------------
# The base class: validation, continuity, infeasibility, result assembly.
# --------------------------------------------------------------------------


@dataclass
class _Problem:
    """One prepared instance: everything in lambda coordinates."""

    geometry: object
    J: np.ndarray
    F: np.ndarray
    eta: np.ndarray
    phi: np.ndarray
    N: np.ndarray
    T_bar: np.ndarray
    lo: np.ndarray  # eta - T_bar
    hi: np.ndarray  # phi - T_bar
    previous: Optional[np.ndarray] = None
    scale: float = 1.0  # tension scale for tolerances [N]
    start: float = 0.0  # time.perf_counter() at the start of the solve
    # Filled by the criteria: stiffness f(T) = objective_const + objective_slope @ T,
    # c = objective_slope @ N (its lambda gradient); min_tension's H = N^T W N, g = N^T W T_bar.
    objective_const: float = 0.0
    objective_slope: Optional[np.ndarray] = None
    c: Optional[np.ndarray] = None
    H: Optional[np.ndarray] = None
    g: Optional[np.ndarray] = None


def _active_labels(codes) -> tuple:
    # numerics.assemble_tensions' codes as ((wire, "max" | "min"), ...), wire by wire.
    out = []
    for i, code in enumerate(codes.tolist()):
        if code:
            if code > 0:
                out.append((i, "max"))
            if code != 1:
                out.append((i, "min"))
    return tuple(out)


class TensionSolver:
    """Base class of the tension distribution criteria.

    A solver object is built once per rig and criterion (it keeps its
    optimisation programs and index tables) and its :meth:`solve` is then a
    pure function of its arguments: the reused programs are buffers, not state
    that changes the answer. Not thread-safe (one solver per thread).

    Subclasses implement ``_optimize(prob, lo, hi) -> (lam, solver_name)`` or
    None when the bounds ``lo <= N lam <= hi`` are infeasible, and extend
    ``_complete(prob)`` with the terms their criterion adds to a prepared problem.

    Args:
        max_tension_step: continuity threshold [N] on ||T - T_prev||_inf (None: off).
        feasibility_tol: relative tolerance (times the largest |bound| or
            |T_bar|, at least 1 N) for calling a bound active and for calling
            a least violation zero.
    """

    criterion = ""
    #: Name of the underlying method, used in ``TensionResult.solver`` for infeasible cases.
    criterion_solver_name = ""
    #: Exact methods enforce continuity by tightening the bounds; "paper" overrides.
    exact_continuity = True

    def __init__(self, rig, max_tension_step=None, feasibility_tol=1e-9):
        self.rig = rig
        self.m = rig.num_wires
        self.k = rig.num_redundant
        if max_tension_step is not None:
            max_tension_step = float(max_tension_step)
            if not max_tension_step > 0 or not np.isfinite(max_tension_step):
                raise ValueError(f"max_tension_step is {max_tension_step}; the continuity "
                                 f"threshold ||T - T_prev||_inf <= max_tension_step must be "
                                 f"a finite value > 0 N "
                                 f"(or None for no continuity constraint)")
        self.max_tension_step = max_tension_step
        self.feasibility_tol = float(feasibility_tol)
        self._violation_lp = LeastViolationLp(self.m, self.k)

    # -- public ---------------------------------------------------------------
    def solve(self, geometry, F, eta, phi, N=None, previous_tensions=None) -> TensionResult:
        """Distribute the tensions for one instant.

        Args:
            geometry: WireGeometry at the (desired) pose; "min_tension" also
                accepts J (6, m).
            F: (6,) external wrench on the body about O' (world), gravity
                included, so that J T + F = 0.
            eta, phi: (m,) bounds of Eq. 20 (see :func:`tension_bounds`).
            N: (m, m-6) null-space basis of J; None computes one (SVD, not
                aligned to any previous basis).
            previous_tensions: (m,) T of the previous instant, for the
                continuity constraint (only used when the solver has a
                ``max_tension_step``).
        """
        start = time.perf_counter()
        prob = self._prepare(geometry, F, eta, phi, N, previous_tensions)
        prob.start = start
        return self._solve_prepared(prob)

    def _solve_trusted(self, geometry, F, eta, phi, N, previous_tensions=None) -> TensionResult:
        """:meth:`solve` without the input checks, for trusted internal callers (the
        TensionOptimizer block) that already hold validated arrays: ``geometry`` a
        WireGeometry (or J (6, m) for "min_tension"), ``F`` (6,), ``eta``, ``phi`` (m,)
        finite float64 arrays, ``N`` (m, m - 6) a null-space basis of J (not None),
        ``previous_tensions`` (m,) float64 or None. Same result as :meth:`solve`."""
        start = time.perf_counter()
        J = geometry.J if isinstance(geometry, WireGeometry) else geometry
        prob = self._prepare_valid(geometry, J, F, eta, phi, N, previous_tensions)
        prob.start = start
        return self._solve_prepared(prob)

    # -- helpers for subclasses ----------------------------------------------
    def _prepare(self, geometry, F, eta, phi, N, previous):
        """Validate the inputs of :meth:`solve`, then :meth:`_prepare_valid`."""
        m, k = self.m, self.k
        J = _structure_matrix(geometry, m)
        F = _load(F, 6, "F", what=" [force N (3); moment about O' N m (3)], world frame")
        eta = _load(eta, m, "eta", what=" [N] lower tension bounds (one per wire)")
        phi = _load(phi, m, "phi", what=" [N] upper tension bounds (one per wire)")
        _float_only(J, "geometry.J")
        if singular_structure(J):
            raise ValueError(singular_message(J))
        if N is None:
            N = null_space_basis(J)
        else:
            N = np.asarray(N, dtype=float)
            if N.shape != (m, k):
                raise ValueError(f"N (null-space basis) has shape {N.shape}; pass ({m}, {k}), "
                                 f"e.g. kinematics.null_space_basis(J)")
            jn, size = numerics.null_space_residual(J, N)
            if not jn <= 1e-8 * max(1.0, size):
                raise ValueError(f"N is not a null-space basis of J: max |J N| = {jn:.3e}; "
                                 f"compute it with kinematics.null_space_basis(J) at this pose")
        if previous is not None:
            previous = _vector(previous, m, "previous_tensions", what=" [N] (one per wire)")
        return self._prepare_valid(geometry, J, F, eta, phi, N, previous)

    def _prepare_valid(self, geometry, J, F, eta, phi, N, previous):
        """The :class:`_Problem` from validated inputs, completed by :meth:`_complete`."""
        T_bar = _min_norm(J, F)
        lo, hi = np.empty(self.m), np.empty(self.m)
        scale = numerics.lambda_bounds(eta, phi, T_bar, lo, hi)
        prob = _Problem(geometry, J, F, eta, phi, N, T_bar, lo, hi, previous, scale)
        self._complete(prob)
        return prob

    def _complete(self, prob: _Problem) -> None:
        """Add the criterion's own terms to a prepared problem (subclasses extend this)."""

    def _solve_formed(self, problem, previous_tensions=None) -> TensionResult:
        """:meth:`_solve_trusted` of a :class:`~cdpr_drake.model.tension.problem.TensionProblem`
        formed by :mod:`cdpr_drake.model.tension.problem`, whose particular solution and lambda
        rows are reused rather than computed again; same result. A subclass that overrides
        :meth:`_prepare_valid` is given the problem's arrays instead."""
        if type(self)._prepare_valid is not TensionSolver._prepare_valid:
            return self._solve_trusted(*problem.args(), previous_tensions)
        start = time.perf_counter()
        if problem.T_bar is None:
            raise ValueError(_SINGULAR_GRAM)
        geometry = problem.geometry
        prob = _Problem(geometry, geometry.J, problem.F, problem.eta, problem.phi, problem.N,
                        problem.T_bar, problem.lo, problem.hi, previous_tensions, problem.scale)
        self._complete(prob)
        prob.start = start
        return self._solve_prepared(prob)

    def _solve_prepared(self, prob: _Problem) -> TensionResult:
        eps = self.max_tension_step if prob.previous is not None else None
        if eps is None or not self.exact_continuity:
            out = self._optimize(prob, prob.lo, prob.hi)
            if out is None:
                return self._infeasible(prob)
            lam, name = out
            result = self._result(prob, lam, name)
            if eps is not None:
                result = self._continuity_step(prob, result, eps)
            return result
        # Exact continuity: |T - T_prev|_inf <= eps tightens the same rows.
        d = prob.previous - prob.T_bar
        lo_c, hi_c = np.maximum(prob.lo, d - eps), np.minimum(prob.hi, d + eps)
        out = self._optimize(prob, lo_c, hi_c) if np.all(lo_c <= hi_c) else None
        relaxed = False
        message = ""
        if out is None:
            dist = self._violation_lp.solve(prob.N, prob.lo, prob.hi, d, d)
            if dist is None:
                return self._infeasible(prob)
            eps_new = max(eps, dist[1]) * (1.0 + 1e-9) + 1e-9 * prob.scale
            lo_c, hi_c = np.maximum(prob.lo, d - eps_new), np.minimum(prob.hi, d + eps_new)
            out = self._optimize(prob, lo_c, hi_c)
            if out is None:  # numerically on the edge: take the distance LP's point
                out = (dist[0], self.criterion_solver_name + "+least-distance-LP")
            message = (f"continuity bound max_tension_step {eps:g} N infeasible at this instant; relaxed to "
                       f"{eps_new:g} N")
            eps, relaxed = eps_new, True
        lam, name = out
        return self._result(prob, lam, name, continuity_epsilon=eps,
                            continuity_relaxed=relaxed, message=message)

    def _optimize(self, prob, lo, hi):  # pragma: no cover - abstract
        raise NotImplementedError

    def _continuity_step(self, prob, result, eps):  # pragma: no cover - paper only
        raise NotImplementedError

    def _objective(self, prob, tensions) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    def _result(self, prob, lam, name, **kw) -> TensionResult:
        lam = np.array(lam, dtype=float)
        T = np.empty(self.m)
        codes = np.empty(self.m, dtype=np.int64)
        numerics.assemble_tensions(prob.T_bar, prob.N, lam, prob.eta, prob.phi,
                                  self.feasibility_tol * prob.scale, T, codes)
        lam.flags.writeable = False
        T.flags.writeable = False
        return TensionResult(
            tensions=T, lam=lam, feasible=True, active_constraints=_active_labels(codes),
            objective=self._objective(prob, T), solver=name,
            solve_time=time.perf_counter() - prob.start,
            criterion=self.criterion, **kw)

    def _infeasible(self, prob) -> TensionResult:
        """The least-violating lambda: min s s.t. eta - s <= T_bar + N lam <= phi + s."""
        m = self.m
        inf = np.full(m, np.inf)
        out = self._violation_lp.solve(prob.N, -inf, inf, prob.lo, prob.hi)
        if out is None:  # cannot happen for finite bounds; never return garbage silently
            raise RuntimeError("least-violation LP failed; the bounds eta/phi or F are not usable")
        lam, s = out
        lam = np.array(lam, dtype=float)
        T = prob.T_bar + prob.N @ lam
        lam.flags.writeable = False
        T.flags.writeable = False
        viol = np.maximum(prob.eta - T, T - prob.phi)
        tol = self.feasibility_tol * prob.scale
        if s <= tol:
            # The bounds can be met (at worst touching within tolerance) although the
            # criterion's solver reported no solution: return the least-violation point,
            # which is admissible but not optimal, and say so.
            return self._result(prob, lam, self.criterion_solver_name + "+least-violation-LP",
                                message=f"{self.criterion_solver_name} found no solution but the "
                                        f"bounds can be met (least violation {s:.3g} N); "
                                        f"returning the least-violation point, admissible but "
                                        f"not optimal for {self.criterion!r}")
        labels = []
        wires = []
        for i in range(m):
            if viol[i] >= s - 1e-7 * s - tol:
                wires.append(i)
                labels.append((i, "min") if prob.eta[i] - T[i] >= T[i] - prob.phi[i] else (i, "max"))
        return TensionResult(
            tensions=T, lam=lam, feasible=False,
            active_constraints=tuple(labels), objective=self._objective(prob, T),
            solver=self.criterion_solver_name + "+least-violation-LP",
            solve_time=time.perf_counter() - prob.start,
            criterion=self.criterion, violation=float(s), violated_wires=tuple(wires),
            message=f"no tensions meet eta <= T <= phi: smallest uniform violation {s:.6g} N "
                    f"on wires {tuple(wires)}")


class StiffnessSolverBase(TensionSolver):
    """Common part of the three stiffness criteria ("stiffness", "paper", "polygon"):
    the objective of :class:`StiffnessObjective`, attached to each prepared problem
    as ``objective_const + objective_slope @ T`` and its lambda gradient ``c``."""

    def __init__(self, rig, weights=(0.3, 0.3, 0.4), normalization="elastic",
                 max_tension_step=None, feasibility_tol=1e-9):
        super().__init__(rig, max_tension_step=max_tension_step,
                         feasibility_tol=feasibility_tol)
        self.stiffness = StiffnessObjective(weights, normalization)

    def _complete(self, prob):
        const, s = self.stiffness.tension_coefficients(self.rig, prob.geometry)
        prob.objective_const, prob.objective_slope = const, s
        prob.c = s @ prob.N

    def _objective(self, prob, tensions):
        return float(prob.objective_const + prob.objective_slope @ tensions)
