"""The tension problem of one desired motion sample, as the tension block poses it.

``tension_problem`` is the one place that turns a desired pose and its velocity and
acceleration into the inputs of a tension solver (docs/model.md §8.1, §9.3): the wire geometry
by inverse kinematics, a null-space basis aligned to the previous sample's, the Eq. 19
feed-forward wrench (with a wind estimate when one is given), and the Eq. 20 bounds with the
rigid-wire motor rates, shrunk by the bound margin on both sides. The TensionOptimizer block,
the offline re-solves of the main job and the benchmark all call it: the block through
:class:`TensionProblemBuffers`, which forms each sample's problem in arrays allocated once, in
one compiled call (:func:`cdpr_drake.model.numerics.tension_problem_rows`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from cdpr_drake.model import formulas, numerics
from cdpr_drake.model.dynamics import inertia_constants
from cdpr_drake.model.kinematics import (
    WireGeometry, null_space_basis, singular_message, zero_length_message)
from cdpr_drake.model.tension.common import _vector

__all__ = ["TensionProblem", "TensionProblemBuffers", "tension_problem"]


@dataclass
class TensionProblem:
    """One tension distribution: the wire geometry at the desired pose, the external wrench F
    about O' in world coordinates (gravity included, J T + F = 0) [N, N m], the bounds
    eta <= T <= phi [N] and a basis N (m, m - 6) of Null(J). ``solver.solve(*problem.args())``
    solves it.

    Formed by :func:`tension_problem` it also holds what every criterion derives from it
    first: the particular solution ``T_bar`` = -J^+ F of Eq. 19 [N], the lambda rows
    ``lo`` = eta - T_bar and ``hi`` = phi - T_bar of Eq. 21 and the tension ``scale``
    max(1, |eta|, |phi|, |T_bar|) [N]; None (scale NaN) when J J^T cannot be factored."""

    geometry: WireGeometry
    F: np.ndarray
    eta: np.ndarray
    phi: np.ndarray
    N: np.ndarray
    T_bar: Optional[np.ndarray] = None
    lo: Optional[np.ndarray] = None
    hi: Optional[np.ndarray] = None
    scale: float = math.nan

    def args(self) -> tuple:
        return self.geometry, self.F, self.eta, self.phi, self.N


class TensionProblemBuffers:
    """The arrays of one tension problem of ``rig``, allocated once, and the calls that form a
    problem in them: :meth:`of_motion` (a ``desired_motion`` vector, what the tension block
    calls at each sample) and :meth:`at_pose`. Both return :attr:`problem`, the same object
    each time, its arrays overwritten by the next call (copy what must outlive it).

    ``bound_margin`` [N] moves both bounds inside; ``inertia`` is
    :func:`cdpr_drake.model.dynamics.inertia_constants` of the rig (computed when None).
    """

    def __init__(self, rig, bound_margin: float = 0.0, inertia: Optional[np.ndarray] = None):
        self._rig = rig
        m, k = rig.num_wires, rig.num_redundant
        self._m, self._k = m, k
        self._margin = float(bound_margin)
        self._inertia = np.ascontiguousarray(
            inertia_constants(rig) if inertia is None else inertia, dtype=float)
        self._attachments = np.ascontiguousarray(rig.attachments, dtype=float)
        self._pulleys = np.ascontiguousarray(rig.pulleys, dtype=float)
        self._drives = np.ascontiguousarray(
            [rig.a, rig.c, rig.r, rig.tau_min, rig.tau_max, rig.t_min, rig.t_max], dtype=float)
        self._motion = np.zeros(19)     # the V and A of :meth:`at_pose`
        self._wind = np.zeros(6)
        self._previous = np.zeros((m, k))
        self.pose = np.empty(12)        # p, then R row-major
        self.rows = np.empty((numerics.PROBLEM_ROWS, m))
        self.N = np.empty((m, k))
        self.F = np.empty(6)
        rows = self.rows
        geometry = WireGeometry(self.pose[:3], self.pose[3:].reshape(3, 3),
                                rows[formulas.ROWS_R].T, rows[formulas.ROWS_L].T,
                                rows[formulas.ROW_LENGTH], rows[formulas.ROWS_U].T,
                                rows[formulas.ROWS_J])
        self._particular = (rows[numerics.ROW_T_BAR], rows[numerics.ROW_LO],
                            rows[numerics.ROW_HI])
        self.problem = TensionProblem(geometry, self.F, rows[numerics.ROW_ETA],
                                      rows[numerics.ROW_PHI], self.N, *self._particular)

    @property
    def length_rates(self) -> np.ndarray:
        """(m,) l_dot [m/s] of the last problem formed."""
        return self.rows[formulas.ROW_LENGTH_RATE]

    @property
    def length_accelerations(self) -> np.ndarray:
        """(m,) l_ddot [m/s^2] of the last problem formed."""
        return self.rows[formulas.ROW_LENGTH_ACCELERATION]

    def of_motion(self, motion: np.ndarray, previous_basis: Optional[np.ndarray] = None,
                  wind: Optional[np.ndarray] = None) -> TensionProblem:
        """The problem of a ``desired_motion`` vector (19) = [p, quaternion wxyz, V, A], a
        finite float64 array (R from the normalised quaternion); ``previous_basis`` (m, m - 6)
        and ``wind`` (6) float64 arrays or None."""
        return self._form(motion, True, previous_basis, wind)

    def at_pose(self, p, R, V, A, previous_basis=None, wind=None) -> TensionProblem:
        """The problem at pose (p (3) [m], R (3, 3) orthonormal) with V, A (6) (world, true
        angular velocity), float arrays already checked."""
        self.pose[:3] = p
        self.pose[3:] = np.reshape(R, 9)
        self._motion[7:13] = V
        self._motion[13:] = A
        if previous_basis is not None:
            previous_basis = np.asarray(previous_basis, dtype=float)
            if previous_basis.shape != (self._m, self._k):
                raise ValueError(f"previous basis has shape {previous_basis.shape}; expected "
                                 f"({self._m}, {self._k})")
        return self._form(self._motion, False, previous_basis, wind)

    def _form(self, motion, from_quaternion, previous, wind):
        track = previous is not None
        if track:
            self._previous[...] = previous
        if wind is not None:
            self._wind[...] = wind
        code, index, tracked, particular, scale = numerics.tension_problem_rows(
            motion, from_quaternion, self._previous, track, self._wind, wind is not None,
            self._margin, self._attachments, self._pulleys, self._drives, self._inertia,
            self.pose, self.rows, self.N, self.F)
        if code != numerics.PROBLEM_OK:
            self._refuse(code, index)
        problem = self.problem
        if not tracked:   # no previous basis, or the tracked one was not accurate: the SVD
            self.N[...] = null_space_basis(problem.geometry.J, previous)
        if particular:
            problem.T_bar, problem.lo, problem.hi = self._particular
            problem.scale = scale
        else:
            problem.T_bar = problem.lo = problem.hi = None
            problem.scale = math.nan
        return problem

    def _refuse(self, code, index):
        rows = self.rows
        if code == numerics.PROBLEM_ZERO_LENGTH:
            raise ValueError(zero_length_message(self._rig, index, self.pose[:3]))
        if code == numerics.PROBLEM_SINGULAR:
            raise ValueError(singular_message(rows[formulas.ROWS_J]))
        # The checks of tension_bounds, with its messages.
        r = self._drives[2]
        with np.errstate(over="ignore", invalid="ignore"):
            _vector(-rows[formulas.ROW_LENGTH_RATE] / r, self._m, "theta_dot_d",
                    what=" [rad/s] (one per wire)")
            _vector(-rows[formulas.ROW_LENGTH_ACCELERATION] / r, self._m, "theta_ddot_d",
                    what=" [rad/s^2] (one per wire)")
        raise AssertionError(f"tension_problem_rows returned code {code}")  # pragma: no cover


def tension_problem(rig, p, R, V, A, *, bound_margin: float = 0.0, wind=None,
                    previous_basis: Optional[np.ndarray] = None,
                    inertia: Optional[np.ndarray] = None) -> TensionProblem:
    """The problem at the desired pose (p (3) [m], R (3, 3) orthonormal, V, A (6) world, true
    angular velocity), float arrays already checked: eta and phi of Eq. 20 at the rigid-wire
    motor rates theta_dot = -l_dot / r, theta_ddot = -l_ddot / r (the elastic correction is of
    relative size T / EA < 1.3 %), each moved ``bound_margin`` [N] inside; F of Eq. 19 plus
    ``wind`` (6) when given; N aligned to ``previous_basis`` when given. ``inertia`` is
    :func:`cdpr_drake.model.dynamics.inertia_constants` of the rig, precomputed by callers that solve
    many problems. The arrays are the caller's (new at each call)."""
    return TensionProblemBuffers(rig, bound_margin, inertia).at_pose(
        p, R, V, A, previous_basis, wind)
