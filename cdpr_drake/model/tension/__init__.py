"""Tension distribution for redundantly actuated cable robots (Section 5).

``T = T_bar + N lam`` (Eq. 18) with ``T_bar = -J^+ F`` (Eq. 19), F the
external wrench on the body about O' in world coordinates *including
gravity*, so that ``J T + F = 0``; N a basis of Null(J); and the bounds
``eta <= T <= phi`` of Eq. 20 (wire limits and motor-torque limits).

Criteria (all return a :class:`TensionResult`):

* ``"stiffness"`` -- :class:`StiffnessLp`: maximise the weighted stiffness
  sum of Eq. 21 (K_XX, K_ZZ, K_beta_beta with the corrected K of
  docs/model.md §7.2), a MathematicalProgram LP over lambda solved by Clp, built
  once and updated in place; optional exact continuity |T - T_prev|_inf <= eps.
* ``"min_tension"`` -- :class:`MinTensionQp`: minimise T^T W T (Clarabel or
  OSQP, then an exact KKT active-set polish).
* ``"paper"`` -- :class:`PaperSolver`: the paper's Steps 1-4 (m - 6 == 2).
* ``"polygon"`` -- :class:`PolygonSolver`: exact vertex enumeration of the
  lambda polygon (m - 6 == 2).

Quick use::

    from cdpr_drake.model.tension import distribute_tensions
    res = distribute_tensions(rig, p, R, F)             # stiffness LP
    res.tensions, res.feasible, res.active_constraints

For repeated solves (a controller at 100 Hz) build the solver once::

    solver = make_tension_solver(rig, "stiffness", weights=(0.3, 0.3, 0.4))
    eta, phi = tension_bounds(rig, theta_dot_d, theta_ddot_d)
    res = solver.solve(wire_geometry(rig, p, R), F, eta, phi, N, previous_tensions)

Infeasible input never raises: ``res.feasible`` is False, ``res.violation`` is
the smallest uniform bound violation [N] and ``res.tensions`` the tensions at
the least-violating lambda (still balancing F).
"""

from __future__ import annotations

from cdpr_drake.model.kinematics import wire_geometry
from cdpr_drake.model.tension.common import (
    NORMALIZATIONS,
    LeastViolationLp,
    StiffnessObjective,
    StiffnessSolverBase,
    TensionBounds,
    TensionResult,
    TensionSolver,
    minimum_norm_tensions,
    stiffness_weights_vector,
    tension_bounds,
)
from cdpr_drake.model.tension.min_tension import QP_SOLVERS, MinTensionQp
from cdpr_drake.model.tension.paper import PaperSolver
from cdpr_drake.model.tension.polygon import PolygonSolver, polygon_vertices
from cdpr_drake.model.tension.stiffness_lp import StiffnessLp
from cdpr_drake.model.tension.criteria import (
    MinTensionCriterion,
    PaperCriterion,
    PolygonCriterion,
    StiffnessCriterion,
)

__all__ = [
    "TensionResult",
    "TensionBounds",
    "tension_bounds",
    "minimum_norm_tensions",
    "StiffnessObjective",
    "stiffness_weights_vector",
    "TensionSolver",
    "StiffnessSolverBase",
    "LeastViolationLp",
    "StiffnessLp",
    "MinTensionQp",
    "PaperSolver",
    "PolygonSolver",
    "polygon_vertices",
    "TENSION_CRITERIA",
    "NORMALIZATIONS",
    "QP_SOLVERS",
    "make_tension_solver",
    "distribute_tensions",
    "StiffnessCriterion",
    "MinTensionCriterion",
    "PaperCriterion",
    "PolygonCriterion",
]

#: criterion name -> solver class.
TENSION_CRITERIA = {
    "stiffness": StiffnessLp,
    "min_tension": MinTensionQp,
    "paper": PaperSolver,
    "polygon": PolygonSolver,
}


def make_tension_solver(rig, criterion="stiffness", **options) -> TensionSolver:
    """Build the solver object for ``criterion`` (see :data:`TENSION_CRITERIA`).

    Options are the solver class's keyword arguments: ``weights``,
    ``normalization``, ``epsilon`` (all stiffness criteria); ``W``,
    ``solver``, ``epsilon``, ``polish`` (min_tension); ``bisection_tol``
    (paper). The object's ``solve(geometry, F, eta, phi, N=None,
    previous_tensions=None)`` returns a :class:`TensionResult`.

    Raises:
        ValueError: unknown criterion (the message lists the valid ones), an
            option the criterion does not take, or a bad option value.
    """
    try:
        cls = TENSION_CRITERIA[criterion]
    except (KeyError, TypeError):
        raise ValueError(f"criterion is {criterion!r}; use one of "
                         f"{tuple(TENSION_CRITERIA)}") from None
    import inspect

    accepted = [p for p in inspect.signature(cls.__init__).parameters if p not in ("self", "rig")]
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        raise ValueError(f"criterion {criterion!r} does not take option(s) {unknown}; its "
                         f"options are {accepted}")
    return cls(rig, **options)


def distribute_tensions(rig, p, R, F, criterion="stiffness", theta_dot_d=None, theta_ddot_d=None,
                        weights=None, normalization=None, null_basis=None,
                        previous_tensions=None, epsilon=None, W=None, **options
                        ) -> TensionResult:
    """Wire tensions that balance F at pose (p, R) by one criterion.

    Args:
        rig: the Rig.  p: (3,) position of O' [m] (world).  R: rotation (3x3,
            RotationMatrix, RollPitchYaw, Quaternion or 3 rpy angles).
        F: (6,) external wrench on the body about O' in world coordinates,
            [force N; moment N m], gravity included: J T + F = 0.
        criterion: "stiffness" (LP, default), "min_tension", "paper", "polygon".
        theta_dot_d, theta_ddot_d: (m,) desired motor rates/accelerations for
            the torque part of the bounds (Eq. 20); None = 0.
        weights, normalization: the stiffness objective (stiffness criteria; None is
            (0.3, 0.3, 0.4) and "elastic"); refused for min_tension, which weighs with W.
        null_basis: (m, m-6) basis of Null(J) (e.g. aligned to the previous
            one); None computes one by SVD.
        previous_tensions: (m,) tensions of the previous instant, used with
            ``epsilon`` [N] for continuity.
        W: min_tension weight (m, m) or (m,); None is the identity.
        **options: further solver options (``bisection_tol``, ``solver``, ...).

    Builds a solver per call; for repeated calls use :func:`make_tension_solver`.
    """
    if criterion in ("stiffness", "paper", "polygon"):
        options.update(weights=(0.3, 0.3, 0.4) if weights is None else weights,
                       normalization="elastic" if normalization is None else normalization)
        if W is not None:
            raise ValueError(f"W is the min_tension weight; criterion {criterion!r} uses "
                             f"weights/normalization instead")
    elif criterion == "min_tension":
        given = [name for name, value in (("weights", weights), ("normalization", normalization))
                 if value is not None]
        if given:
            raise ValueError(f"{' and '.join(given)} {'is' if len(given) == 1 else 'are'} the "
                             f"stiffness criteria's objective; criterion 'min_tension' minimises "
                             f"T^T W T: pass W ({len(rig.pulleys)} positive per-wire weights, "
                             f"or an SPD matrix) instead")
        options.update(W=W)
    if epsilon is not None:
        options.update(epsilon=epsilon)
    solver = make_tension_solver(rig, criterion, **options)
    geo = wire_geometry(rig, p, R)
    eta, phi = tension_bounds(rig, theta_dot_d, theta_ddot_d)
    return solver.solve(geo, F, eta, phi, null_basis, previous_tensions)
