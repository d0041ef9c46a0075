"""Tension distribution for redundantly actuated cable robots (Section 5).

``T = T_bar + N lam`` (Eq. 18) with ``T_bar = -J^+ F`` (Eq. 19), F the
external wrench on the body about O' in world coordinates *including
gravity*, so that ``J T + F = 0``; N a basis of Null(J); and the bounds
``eta <= T <= phi`` of Eq. 20 (wire limits and motor-torque limits).

Criteria, each a config (:mod:`cdpr_drake.model.tension.criteria`, the same
that a scenario's ``tension.criterion`` holds) and a solver (all return a
:class:`TensionResult`):

* ``StiffnessCriterion`` -- :class:`StiffnessLp`: maximise the weighted stiffness
  sum of Eq. 21 (K_XX, K_ZZ, K_beta_beta with the corrected K of
  docs/model.md §7.2), a MathematicalProgram LP over lambda solved by Clp, built
  once and updated in place; optional exact continuity
  |T - T_prev|_inf <= max_tension_step.
* ``MinTensionCriterion`` -- :class:`MinTensionQp`: minimise T^T W T (Clarabel or
  OSQP, then an exact KKT active-set polish); ``weights`` is W or its diagonal.
* ``PaperCriterion`` -- :class:`PaperSolver`: the paper's Steps 1-4 (m - 6 == 2).
* ``PolygonCriterion`` -- :class:`PolygonSolver`: exact vertex enumeration of the
  lambda polygon (m - 6 == 2).

Quick use::

    from cdpr_drake.model.tension import MinTensionCriterion, distribute_tensions
    res = distribute_tensions(rig, p, R, F)             # stiffness LP
    res = distribute_tensions(rig, p, R, F, criterion=MinTensionCriterion())
    res.tensions, res.feasible, res.active_constraints

For repeated solves (a controller at 100 Hz) build the solver once::

    solver = make_tension_solver(rig, StiffnessCriterion(weights=[0.3, 0.3, 0.4]))
    eta, phi = tension_bounds(rig, theta_dot_d, theta_ddot_d)
    res = solver.solve(wire_geometry(rig, p, R), F, eta, phi, N, previous_tensions)

Infeasible input never raises: ``res.feasible`` is False, ``res.violation`` is
the smallest uniform bound violation [N] and ``res.tensions`` the tensions at
the least-violating lambda (still balancing F).
"""

from __future__ import annotations

from cdpr_drake.model.kinematics import wire_geometry
from cdpr_drake.model.registry import (
    BlockError, build_block, registered_configs, registration_for)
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
    "NORMALIZATIONS",
    "QP_SOLVERS",
    "make_tension_solver",
    "distribute_tensions",
    "StiffnessCriterion",
    "MinTensionCriterion",
    "PaperCriterion",
    "PolygonCriterion",
]

def make_tension_solver(rig, criterion=None) -> TensionSolver:
    """The solver object of a criterion config (default ``StiffnessCriterion()``), built by
    the block registry as a scenario's tension block builds it: ``StiffnessCriterion``,
    ``MinTensionCriterion``, ``PaperCriterion``, ``PolygonCriterion`` or a user's config
    registered for the ``criterion`` slot. Its ``solve(geometry, F, eta, phi, N=None,
    previous_tensions=None)`` returns a :class:`TensionResult`. For options the configs do
    not hold (``solver``, ``polish``, ``bisection_tol``), build the solver class itself
    (:class:`MinTensionQp`, :class:`PaperSolver`, ...).

    Raises:
        ValueError: ``criterion`` is not a registered criterion config (the message lists
            them), or the config's values are refused (the message names the field).
    """
    if criterion is None:
        criterion = StiffnessCriterion()
    try:
        registration = registration_for("criterion", criterion)
    except BlockError:
        known = ", ".join(f"{tag}()" for tag in registered_configs("criterion"))
        raise ValueError(f"criterion is {criterion!r}; pass a criterion config: one of "
                         f"{known}, e.g. criterion=MinTensionCriterion(weights=[...]) "
                         f"(from cdpr_drake.model.tension)") from None
    if registration.validate is not None:
        try:
            registration.validate(criterion)
        except (TypeError, ValueError) as e:
            raise ValueError(f"criterion !{registration.tag}: {e}") from None
    return build_block("criterion", criterion, rig)


def distribute_tensions(rig, p, R, F, criterion=None, theta_dot_d=None, theta_ddot_d=None,
                        null_basis=None, previous_tensions=None) -> TensionResult:
    """Wire tensions that balance F at pose (p, R) by one criterion.

    Args:
        rig: the Rig.  p: (3,) position of O' [m] (world).  R: rotation (3x3,
            RotationMatrix, RollPitchYaw, Quaternion or 3 rpy angles).
        F: (6,) external wrench on the body about O' in world coordinates,
            [force N; moment N m], gravity included: J T + F = 0.
        criterion: a criterion config with its options (default ``StiffnessCriterion()``,
            the LP of Eq. 21; ``MinTensionCriterion(weights=...)``, ``PaperCriterion()``,
            ``PolygonCriterion()``), see :func:`make_tension_solver`.
        theta_dot_d, theta_ddot_d: (m,) desired motor rates/accelerations for
            the torque part of the bounds (Eq. 20); None = 0.
        null_basis: (m, m-6) basis of Null(J) (e.g. aligned to the previous
            one); None computes one by SVD.
        previous_tensions: (m,) tensions of the previous instant, used with the
            criterion's ``max_tension_step`` [N] for continuity.

    Builds a solver per call; for repeated calls use :func:`make_tension_solver`.
    """
    solver = make_tension_solver(rig, criterion)
    geo = wire_geometry(rig, p, R)
    eta, phi = tension_bounds(rig, theta_dot_d, theta_ddot_d)
    return solver.solve(geo, F, eta, phi, null_basis, previous_tensions)
