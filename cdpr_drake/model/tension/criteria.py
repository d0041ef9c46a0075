"""The tension criteria of a scenario: one config dataclass per solver, registered for the
``criterion`` slot (:mod:`cdpr_drake.model.registry`); the build function makes the solver object the
TensionOptimizer block calls.

They live beside the solvers, not beside the block, because each config is the solver's own
option set (weights, normalisation, continuity threshold) and its checks are the solver's
rules; the tension block only calls ``solve`` on whatever solver the registry builds, so it
knows no criterion by name. The library's calls take these configs too
(``cdpr_drake.distribute_tensions(..., criterion=MinTensionCriterion())``); the default,
StiffnessCriterion, is named by the fields that hold a criterion.
"""

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from cdpr_drake.model.checks import is_finite_number
from cdpr_drake.model.registry import contract_error, register_block, set_slot_adapter
from cdpr_drake.model.tension.common import NORMALIZATIONS, TensionSolver
from cdpr_drake.model.tension.min_tension import MinTensionQp
from cdpr_drake.model.tension.paper import PaperSolver
from cdpr_drake.model.tension.polygon import PolygonSolver
from cdpr_drake.model.tension.stiffness_lp import StiffnessLp

__all__ = ["StiffnessCriterion", "MinTensionCriterion", "PaperCriterion", "PolygonCriterion",
           "check_tension_solver", "LIBRARY_SOLVERS"]


@dataclass
class StiffnessCriterion:
    """Eq. 21: maximise g1 K_XX + g2 K_ZZ + g3 K_beta_beta, an LP (MathematicalProgram + Clp).

    normalization: "elastic" divides each term by the zero-tension elastic stiffness of
    that axis at the current pose (docs/model.md §8.3), "none" uses the raw weighted sum.
    max_tension_step: optional |T - T_prev|_inf bound [N] per sample (docs/model.md §8.4).
    """

    weights: list[float] = field(default_factory=lambda: [0.3, 0.3, 0.4])
    normalization: str = "elastic"
    max_tension_step: Optional[float] = None


@dataclass
class MinTensionCriterion:
    """Minimise T^T W T (the paper's baseline); ``weights`` is diag(W), None = identity."""

    weights: Optional[list[float]] = None


@dataclass
class PaperCriterion:
    """The paper's Steps 1-4 (Section 5); max_tension_step is the Step 4 continuity
    threshold on |T - T_prev|_inf [N] (docs/model.md §8.4)."""

    weights: list[float] = field(default_factory=lambda: [0.3, 0.3, 0.4])
    normalization: str = "elastic"
    max_tension_step: Optional[float] = None


@dataclass
class PolygonCriterion:
    """Exact vertex enumeration of the 2-D feasible lambda polygon (m = 8 only);
    max_tension_step: optional |T - T_prev|_inf bound [N] per sample, exact as in
    StiffnessCriterion (docs/model.md §8.4)."""

    weights: list[float] = field(default_factory=lambda: [0.3, 0.3, 0.4])
    normalization: str = "elastic"
    max_tension_step: Optional[float] = None


def _validate_stiffness_options(config) -> None:
    if config.normalization not in NORMALIZATIONS:
        raise ValueError(f"normalization is {config.normalization!r}; use one of "
                         f"{list(NORMALIZATIONS)}")
    if (len(config.weights) != 3
            or not all(is_finite_number(w) and w >= 0 for w in config.weights)
            or not any(w > 0 for w in config.weights)):
        raise ValueError(f"weights is {config.weights}; give 3 numbers >= 0, at least one > 0 "
                         f"(g1 for K_XX, g2 for K_ZZ, g3 for K_beta_beta)")
    value = getattr(config, "max_tension_step", None)
    if value is not None and not (is_finite_number(value) and value > 0):
        raise ValueError(f"max_tension_step is {value}; give a positive tension step [N] or "
                         f"null")


def _validate_min_tension(config: MinTensionCriterion) -> None:
    if config.weights is not None and not (
            config.weights and all(is_finite_number(w) and w > 0 for w in config.weights)):
        raise ValueError(f"weights is {config.weights}; give positive weights (one per wire, "
                         f"diag(W)) or null for the identity")


@register_block("criterion", StiffnessCriterion, validate=_validate_stiffness_options)
def build_stiffness(config: StiffnessCriterion, rig) -> StiffnessLp:
    return StiffnessLp(rig, weights=tuple(config.weights), normalization=config.normalization,
                       max_tension_step=config.max_tension_step)


@register_block("criterion", MinTensionCriterion, validate=_validate_min_tension)
def build_min_tension(config: MinTensionCriterion, rig) -> MinTensionQp:
    weights = None if config.weights is None else np.asarray(config.weights, float)
    return MinTensionQp(rig, weights=weights)


@register_block("criterion", PaperCriterion, validate=_validate_stiffness_options)
def build_paper(config: PaperCriterion, rig) -> PaperSolver:
    return PaperSolver(rig, weights=tuple(config.weights), normalization=config.normalization,
                       max_tension_step=config.max_tension_step)


@register_block("criterion", PolygonCriterion, validate=_validate_stiffness_options)
def build_polygon(config: PolygonCriterion, rig) -> PolygonSolver:
    return PolygonSolver(rig, weights=tuple(config.weights), normalization=config.normalization,
                         max_tension_step=config.max_tension_step)


#: The solvers of the library's criteria (these classes exactly, not their subclasses): their
#: solve of a formed problem keeps none of its arrays, so the tension block forms every sample's
#: problem in the same buffers for them.
LIBRARY_SOLVERS = (StiffnessLp, MinTensionQp, PaperSolver, PolygonSolver)


# ---- the criterion slot's contract -----------------------------------------------------------

_RESULT_FIELDS = ("tensions", "feasible", "violation", "violated_wires", "objective", "lam")


class _CheckedSolver:
    """A user's tension solver behind the call the tension block makes (``_solve_trusted``),
    with each result checked against the TensionResult interface."""

    def __init__(self, solver, reg, m):
        self._solver, self._reg, self.m = solver, reg, m

    def solve(self, geometry, F, eta, phi, N=None, previous_tensions=None):
        result = self._solver.solve(geometry, F, eta, phi, N, previous_tensions)
        missing = [f for f in _RESULT_FIELDS if not hasattr(result, f)]
        problem = None
        if missing:
            problem = (f"solve() returned a {type(result).__name__} without {missing}; return a "
                       f"cdpr_drake.model.tension.TensionResult")
        elif getattr(result.tensions, "shape", None) != (self.m,):
            problem = (f"solve() returned tensions of shape "
                       f"{getattr(result.tensions, 'shape', None)}; they must be ({self.m},)")
        if problem:
            raise contract_error("criterion", self._reg, self.m, problem)
        return result

    _solve_trusted = solve


def check_tension_solver(result, reg, rig):
    """The criterion slot's adapter (:func:`cdpr_drake.model.registry.set_slot_adapter`): the solver
    object a build function returns, checked against the contract (its m, a solve()); one that
    is not a :class:`~cdpr_drake.model.tension.common.TensionSolver` has each result checked too."""
    m = rig.num_wires
    if not callable(getattr(result, "solve", None)):
        raise contract_error("criterion", reg, m, f"returned a {type(result).__name__} "
                                                  f"({result!r}) without a solve() method")
    if getattr(result, "m", None) != m:
        raise contract_error("criterion", reg, m, f"the solver's m is "
                                                  f"{getattr(result, 'm', None)!r}; it must be "
                                                  f"the rig's number of wires, {m}")
    if isinstance(result, TensionSolver):
        return result
    return _CheckedSolver(result, reg, m)


set_slot_adapter("criterion", check_tension_solver)
