"""The tension problem of one desired motion sample, as the tension block poses it.

``tension_problem`` is the one place that turns a desired pose and its velocity and
acceleration into the inputs of a tension solver (docs/model.md §8.1, §9.3): the wire geometry
by inverse kinematics, a null-space basis aligned to the previous sample's, the Eq. 19
feed-forward wrench (with a wind estimate when one is given), and the Eq. 20 bounds with the
rigid-wire motor rates, shrunk by the bound margin on both sides. The TensionOptimizer block,
the offline re-solves of the main job and the benchmark all call it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from cdpr_drake.model.dynamics import feedforward_wrench_of, inertia_constants
from cdpr_drake.model.kinematics import WireGeometry, null_space_basis, trusted_inverse_kinematics
from cdpr_drake.model.tension.common import tension_bounds

__all__ = ["TensionProblem", "tension_problem"]


@dataclass
class TensionProblem:
    """One tension distribution: the wire geometry at the desired pose, the external wrench F
    about O' in world coordinates (gravity included, J T + F = 0) [N, N m], the bounds
    eta <= T <= phi [N] and a basis N (m, m - 6) of Null(J). ``solver.solve(*problem.args())``
    solves it."""

    geometry: WireGeometry
    F: np.ndarray
    eta: np.ndarray
    phi: np.ndarray
    N: np.ndarray

    def args(self) -> tuple:
        return self.geometry, self.F, self.eta, self.phi, self.N


def tension_problem(rig, p, R, V, A, *, bound_margin: float = 0.0, wind=None,
                    previous_basis: Optional[np.ndarray] = None,
                    inertia: Optional[np.ndarray] = None) -> TensionProblem:
    """The problem at the desired pose (p (3) [m], R (3, 3) orthonormal, V, A (6) world, true
    angular velocity), float arrays already checked: eta and phi of Eq. 20 at the rigid-wire
    motor rates theta_dot = -l_dot / r, theta_ddot = -l_ddot / r (the elastic correction is of
    relative size T / EA < 1.3 %), each moved ``bound_margin`` [N] inside; F of Eq. 19 plus
    ``wind`` (6) when given; N aligned to ``previous_basis`` when given. ``inertia`` is
    :func:`cdpr_drake.model.dynamics.inertia_constants` of the rig, precomputed by callers that solve
    many problems."""
    ik = trusted_inverse_kinematics(rig, p, R, V, A)
    N = null_space_basis(ik.geometry.J, previous_basis)
    F = feedforward_wrench_of(inertia_constants(rig) if inertia is None else inertia, R, V, A,
                              wind)
    eta, phi = tension_bounds(rig, -ik.length_rates / rig.r, -ik.length_accelerations / rig.r)
    return TensionProblem(ik.geometry, F, eta + bound_margin, phi - bound_margin, N)
