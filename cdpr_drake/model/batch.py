"""Batch analysis of many poses at once: wire geometry, J, null space, feasibility, stiffness.

Every function here is the vectorised counterpart of a scalar function of the library,
with the pose axis first (numpy over N poses, no Python loop over poses):

============================  ==============================================================
batch                          scalar counterpart
============================  ==============================================================
:func:`wire_geometry_batch`    :func:`cdpr_drake.model.kinematics.wire_geometry` (r_i, L_i, l_i, u_i, J)
:func:`null_space_batch`       :func:`cdpr_drake.model.kinematics.null_space_basis` (same null
                               space; the basis may differ by a rotation, compare N N^T)
:func:`minimum_norm_tensions_batch`  :func:`cdpr_drake.model.tension.minimum_norm_tensions`
:func:`gravity_wrenches`       :func:`cdpr_drake.model.dynamics.gravity_wrench`
:func:`feasibility_batch`      ``cdpr_drake.model.tension.distribute_tensions(...).feasible``
:func:`stiffness_diagonal_batch`, :func:`stiffness_matrices_batch`
                               :func:`cdpr_drake.model.stiffness.stiffness_matrix` (K = K_e + K_g,
                               docs/model.md §7.2; K_beta_beta is K[4, 4])
:func:`wire_clearance_batch`   :func:`cdpr_drake.model.kinematics.wire_clearance` (the closest
                               two wire segments; feasibility does not include it)
:func:`analyze_poses`          all of the above for N poses, one compiled pass per chunk
============================  ==============================================================

Conventions are the library's (SI, world frame, see :mod:`cdpr_drake.model.kinematics`):
positions (N, 3) of O'; rotations (N, 3, 3) ^W R_B or roll-pitch-yaw angles (N, 3) [rad]
with R = Rz(yaw) Ry(pitch) Rx(roll) (the paper's Eq. 1); wrenches F (N, 6) or (6,)
[force N; moment about O' N m] on the body, gravity included, statics J T + F = 0;
tensions (N, m) [N].

Feasibility (:func:`feasibility_batch`): is there a lambda with
``eta - tol <= T_bar + N lambda <= phi + tol`` (T_bar = -J^+ F, Eq. 18-20)? For
m - 6 == 2 (this rig) it is decided exactly and vectorised by Fourier-Motzkin
elimination of the 2-D lambda polygon (below); for m - 6 == 1 by intersecting intervals;
for any other m it falls back to a loop over the poses with the least-violation LP of
:class:`cdpr_drake.model.tension.LeastViolationLp` (``BatchFeasibility.method`` says which).

Fourier-Motzkin for two null-space coordinates: wire i gives the slab
``lo_i <= a_i l1 + b_i l2 <= hi_i`` (lo = eta - tol - T_bar, hi = phi + tol - T_bar).
The lambda axes are first rotated, per pose, so that no slab is nearly parallel to the
eliminated axis: the kept axis is put in the middle of the largest gap between the slabs'
normal directions, measured in the pseudo-angle p = 1 - a / (|a| + b) of the normal turned
into the upper half plane (dp / dangle lies in [1/2, 1], no trigonometry), so every
|b_i| >= sin(1 / m) |(a_i, b_i)|. With b_i > 0 (flip the slab
otherwise), l2 must lie in [(lo_i - a_i l1) / b_i, (hi_i - a_i l1) / b_i] for every i,
which is possible iff every lower end is below every upper end: for all pairs (i, j)
``(s_j - s_i) l1 <= hi_j / b_j - lo_i / b_i`` with s = a / b, m^2 inequalities in l1
alone. They are met by some l1 iff the largest lower bound on l1 is below the smallest
upper bound (and the pairs with s_i == s_j hold on their own). The midpoint of that
l1 interval, then of the l2 interval there, is returned as a witness (``tensions``).

Compiled passes (numba, parallel over poses): the geometry, the weight and diag K are loops
of :mod:`cdpr_drake.model.formulas`; the null space, T_bar and the Fourier-Motzkin verdict are one
loop of :mod:`cdpr_drake.model.numerics` (``null_space_and_feasibility_of_poses``: a Cholesky
factor of J J^T, the projector's diagonal and pivot columns, the 2-D elimination), so
:func:`analyze_poses` makes one pass over each chunk per stage, without numpy temporaries.
``cdpr-drake bench`` reports its poses per second (N = 1e5). Memory: about 0.7 kB per pose
with ``keep_structure`` (the null bases; J, 0.4 kB more, when it is read), ``chunk`` poses
of scratch without.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from cdpr_drake.model import dynamics, formulas, numerics
from cdpr_drake.model.checks import real_values
from cdpr_drake.model.bounds import MAX_LOAD
from cdpr_drake.model.kinematics import (
    MAX_ANGLE, MAX_POSITION, ROTATION_TOLERANCE, WIRE_CLEARANCE, segment_distances,
    singular_message, singular_structure, wire_pairs, zero_length_message)
from cdpr_drake.model.scalars import compiled, threads_for
from cdpr_drake.model.tension import LeastViolationLp, tension_bounds

#: The first of the six rows of the structure matrix J in the wire geometry rows
#: (:data:`cdpr_drake.model.formulas.ROWS_J`).
J_ROW = formulas.ROWS_J.start
__all__ = [
    "BatchWireGeometry",
    "BatchFeasibility",
    "PoseBatchAnalysis",
    "as_positions",
    "rotations_from_rpy",
    "as_rotations",
    "wire_geometry_batch",
    "null_space_batch",
    "null_space_projectors_batch",
    "minimum_norm_tensions_batch",
    "gravity_wrenches",
    "feasibility_batch",
    "stiffness_diagonal_batch",
    "stiffness_matrices_batch",
    "analyze_poses",
    "BatchWireClearance",
    "wire_clearance_batch",
]


# --------------------------------------------------------------------------
# Input handling.
# --------------------------------------------------------------------------


def _rows_of_three(value, name, what, shape_note=""):
    """``value`` as a float (N, 3) array: a single row gives N = 1, an empty value N = 0; any
    other shape refused, naming ``name`` and asking for ``what`` (+ ``shape_note``)."""
    a = real_values(value, name, what)
    if a.size == 0 and a.ndim <= 2:
        a = a.reshape(0, 3)  # no poses
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} has shape {np.shape(value)}; pass {what}{shape_note}")
    return a


def as_positions(positions) -> np.ndarray:
    """``positions`` as a float (N, 3) array (a single (3,) position gives N = 1)."""
    p = _rows_of_three(positions, "positions", "(N, 3) world coordinates [m] of O'",
                       ", one row per pose")
    if not np.all(np.isfinite(p)):
        raise ValueError("positions has non-finite entries; pass finite coordinates [m]")
    bad = np.flatnonzero(~np.all(np.abs(p) <= MAX_POSITION, axis=1))
    if bad.size:
        raise ValueError(f"positions[{bad[0]}] = {p[bad[0]].tolist()}: each coordinate must be "
                         f"finite and at most {MAX_POSITION:g} m"
                         f"{f' ({bad.size - 1} more rows too)' if bad.size > 1 else ''}; pass "
                         f"positions [m] of O' near the rig")
    return p


def rotations_from_rpy(rpy) -> np.ndarray:
    """(N, 3, 3) rotations R = Rz(yaw) Ry(pitch) Rx(roll) from (N, 3) [roll, pitch, yaw] [rad]
    (pydrake.math.RollPitchYaw's convention, the paper's Eq. 1;
    :func:`cdpr_drake.model.formulas.rpy_rotation`)."""
    a = _rows_of_three(rpy, "rpy", "(N, 3) roll, pitch, yaw [rad]")
    if not np.all(np.isfinite(a)):
        raise ValueError("rpy has non-finite entries; pass finite angles [rad]")
    bad = np.flatnonzero(~np.all(np.abs(a) <= MAX_ANGLE, axis=1))
    if bad.size:
        raise ValueError(f"rpy[{bad[0]}] = {a[bad[0]].tolist()}: each angle must be at most "
                         f"{MAX_ANGLE:g} rad; pass roll, pitch, yaw [rad]")
    R = np.empty((a.shape[0], 3, 3))
    with threads_for(a.shape[0]):
        formulas.rotations_of_rpy(np.ascontiguousarray(a), R)
    return R


def as_rotations(rotations=None, rpy=None, n=None) -> np.ndarray:
    """(N, 3, 3) rotation matrices from ``rotations`` (N, 3, 3) or ``rpy`` (N, 3).

    Exactly one of the two is given, or neither (then ``n`` identity rotations).
    Rotation matrices are used as given (not re-orthonormalised), and refused unless
    R R^T = I to ``ROTATION_TOLERANCE`` entry by entry and det R > 0.
    """
    if rotations is not None and rpy is not None:
        raise ValueError("pass either rotations (N, 3, 3) or rpy (N, 3), not both")
    if rpy is not None:
        return rotations_from_rpy(rpy)
    if rotations is None:
        if n is None:
            raise ValueError("pass rotations (N, 3, 3) or rpy (N, 3)")
        return np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
    R = real_values(rotations, "rotations", "(N, 3, 3) rotation matrices")
    if R.size == 0 and R.ndim <= 3:
        R = R.reshape(0, 3, 3)  # no poses
    if R.ndim == 2:
        R = R[None]
    if R.ndim != 3 or R.shape[1:] != (3, 3):
        raise ValueError(f"rotations has shape {np.shape(rotations)}; pass (N, 3, 3) matrices "
                         f"^W R_B, or rpy (N, 3) angles")
    if not np.all(np.isfinite(R)):
        raise ValueError("rotations has non-finite entries")
    R = np.ascontiguousarray(R)
    error, det = np.empty(len(R)), np.empty(len(R))
    with threads_for(R.shape[0]):
        formulas.rotation_defects_of_poses(R, error, det)
    bad = np.flatnonzero(~((error <= ROTATION_TOLERANCE) & (det > 0)))
    if bad.size:
        raise ValueError(f"rotations[{bad[0]}] = {np.round(R[bad[0]], 6).tolist()} is not a "
                         f"rotation matrix (R R^T = I to {ROTATION_TOLERANCE:g}, det R = +1)"
                         f"{f' (and {bad.size - 1} more)' if bad.size > 1 else ''}; pass "
                         f"orthonormal matrices or rpy angles")
    return R


def _per_pose(value, n, width, name, what):
    """``value`` as (n, width): a (width,) row is broadcast to every pose."""
    arr = real_values(value, name, what)
    if arr.shape == (width,):
        arr = np.broadcast_to(arr, (n, width))
    if arr.shape != (n, width):
        raise ValueError(f"{name} has shape {arr.shape}; pass ({n}, {width}) or ({width},) {what}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} has non-finite entries; pass finite {what}")
    return arr


# --------------------------------------------------------------------------
# Geometry and structure matrix.
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class BatchWireGeometry:
    """Wire geometry at N poses (m wires), world frame; field by field the batch of
    :class:`cdpr_drake.model.kinematics.WireGeometry` (the pose axis first).

    Attributes:
        positions (N, 3), rotations (N, 3, 3), attachment_vectors (N, m, 3) r_i = R P_i,
        vectors (N, m, 3) L_i (attachment to pulley), lengths (N, m) l_i,
        unit_vectors (N, m, 3) u_i, J (N, 6, m) = [u_i; r_i x u_i].
    """

    positions: np.ndarray
    rotations: np.ndarray
    attachment_vectors: np.ndarray
    vectors: np.ndarray
    lengths: np.ndarray
    unit_vectors: np.ndarray
    J: np.ndarray
    #: (N, 13, m) the rows of :func:`cdpr_drake.model.formulas.wire_kinematics` the fields view.
    rows: Optional[np.ndarray] = None

    def __len__(self):
        return self.lengths.shape[0]


def _check_rig(rig):
    for attr in ("attachments", "pulleys", "num_wires"):
        if not hasattr(rig, attr):
            raise TypeError(f"rig has no attribute {attr!r}; pass the Rig from "
                            f"cdpr_drake.load_rig()")


def wire_geometry_batch(rig, positions, rotations=None, *, rpy=None) -> BatchWireGeometry:
    """Wire vectors, lengths, unit vectors and J at N poses (vectorised ``wire_geometry``).

    Args:
        rig: the :class:`cdpr_drake.model.rig.Rig`.
        positions: (N, 3) positions of O' [m] (world).
        rotations: (N, 3, 3) ^W R_B, or give ``rpy`` (N, 3) [rad] instead.
    """
    _check_rig(rig)
    p = as_positions(positions)
    R = as_rotations(rotations, rpy, n=p.shape[0])
    if R.shape[0] != p.shape[0]:
        raise ValueError(f"{p.shape[0]} positions but {R.shape[0]} rotations; pass one of each "
                         f"per pose")
    rows = np.empty((p.shape[0], formulas.WIRE_GEOMETRY_ROWS, rig.num_wires))
    with threads_for(p.shape[0]):
        bad = formulas.wire_geometry_of_poses(p, np.ascontiguousarray(R), rig.attachments,
                                              rig.pulleys, rows)
    lengths = rows[:, formulas.ROW_LENGTH]
    lengths_ok = np.isfinite(lengths) & (lengths > 0) if bad == 0 else None
    if bad or not lengths_ok.all():
        # The same answer as the scalar wire_geometry: which pose, which wire.
        for n in range(p.shape[0]):
            one = np.empty((formulas.WIRE_GEOMETRY_ROWS, rig.num_wires))
            wire = compiled(formulas.wire_kinematics)(p[n], R[n], np.zeros(6), np.zeros(6),
                                            rig.attachments, rig.pulleys, one)
            if wire < 0 and not np.all(np.isfinite(one[formulas.ROW_LENGTH])):
                wire = int(np.flatnonzero(~np.isfinite(one[formulas.ROW_LENGTH]))[0])
            if wire >= 0:
                break
        count = bad or int(np.sum(~lengths_ok.all(axis=1)))
        raise ValueError(f"pose {n} (and {count - 1} more of the {p.shape[0]}): "
                         f"{zero_length_message(rig, wire, p[n])}" if count > 1 else
                         f"pose {n}: {zero_length_message(rig, wire, p[n])}")
    return BatchWireGeometry(p, R, rows[:, formulas.ROWS_R].transpose(0, 2, 1),
                             rows[:, formulas.ROWS_L].transpose(0, 2, 1), lengths,
                             rows[:, formulas.ROWS_U].transpose(0, 2, 1),
                             rows[:, formulas.ROWS_J], rows)


def _structure(geometry_or_J):
    J = geometry_or_J.J if isinstance(geometry_or_J, BatchWireGeometry) else np.asarray(
        geometry_or_J, dtype=float)
    if J.ndim == 2:
        J = J[None]
    if J.ndim != 3 or J.shape[1] != 6:
        raise ValueError(f"J has shape {J.shape}; pass a BatchWireGeometry or (N, 6, m) "
                         f"structure matrices")
    return J


# --------------------------------------------------------------------------
# Null space and the particular solution.
# --------------------------------------------------------------------------


def _null_space_pass(J, F=None, eta=None, phi=None, feasibility_tol=1e-9, decide=False,
                     out=None, geometry_rows=None):
    """The compiled pass over poses (:func:`cdpr_drake.model.numerics.null_space_and_feasibility_of_poses`):
    (T_bar (N, m), basis (N, m, k), feasible (N,), witness tensions (N, m), tol (N,)), written
    into ``out`` (those five arrays) when given. J is read from ``geometry_rows`` (N,
    WIRE_GEOMETRY_ROWS, m) when given (then ``J`` is None). Raises ValueError naming the
    singular poses (rank J < 6)."""
    if geometry_rows is None:
        source, first_row = np.ascontiguousarray(J, dtype=float), 0
    else:
        source, first_row = geometry_rows, J_ROW
    n, _, m = source.shape
    k = m - 6
    F = np.zeros((n, 6)) if F is None else np.asarray(F, dtype=float)
    eta = np.zeros((n, m)) if eta is None else np.asarray(eta, dtype=float)
    phi = np.zeros((n, m)) if phi is None else np.asarray(phi, dtype=float)
    if out is None:
        out = (np.empty((n, m)), np.empty((n, m, max(k, 0))), np.zeros(n, dtype=bool),
               np.full((n, m), np.nan), np.empty(n))
    with threads_for(n):
        bad = numerics.null_space_and_feasibility_of_poses(
            source, first_row, F, eta, phi, float(feasibility_tol), bool(decide and k == 2), *out)
    if bad:
        # The scalar functions' test (numerics.structure_is_singular), pose by pose.
        rows = np.flatnonzero(np.isnan(out[0][:, 0]))
        raise ValueError(singular_message(source[:, first_row:first_row + 6], rows)
                         + "; remove those poses")
    return out


def null_space_projectors_batch(geometry_or_J) -> np.ndarray:
    """(N, m, m) orthogonal projectors onto Null(J): ``I - J^T (J J^T)^-1 J`` (= N N^T)."""
    Nb = null_space_batch(geometry_or_J)
    return Nb @ np.swapaxes(Nb, 1, 2)


def null_space_batch(geometry_or_J) -> np.ndarray:
    """(N, m, m - 6) orthonormal bases of Null(J) at N poses (vectorised
    :func:`cdpr_drake.model.kinematics.null_space_basis` without the alignment option).

    The basis of a pose is any orthonormal basis of the null space (it can differ from
    the SVD's by a rotation or sign; N N^T is the same): pivoted Gram-Schmidt on the columns
    of the projector (:func:`cdpr_drake.model.numerics.null_space_of_pose`). Raises ValueError at
    singular poses (rank J < 6).
    """
    J = _structure(geometry_or_J)
    k = J.shape[2] - 6
    if k < 1:
        raise ValueError(f"J is (6, {J.shape[2]}): a null space needs more than 6 wires")
    return _null_space_pass(J)[1]


def minimum_norm_tensions_batch(geometry_or_J, F) -> np.ndarray:
    """T_bar = -J^+ F (N, m) for wrenches F (N, 6) or one (6,) wrench for every pose."""
    J = _structure(geometry_or_J)
    F = _per_pose(F, J.shape[0], 6, "F", "[force N (3); moment about O' N m (3)]")
    return _null_space_pass(J, F)[0]


def gravity_wrenches(rig, rotations=None, *, rpy=None) -> np.ndarray:
    """(N, 6) weight of the body about O' (world), [m g; (R c) x m g], per pose
    (:func:`cdpr_drake.model.formulas.gravity_wrench`)."""
    R = as_rotations(rotations, rpy)
    out = np.empty((R.shape[0], 6))
    with threads_for(R.shape[0]):
        formulas.gravity_wrench_of_poses(np.ascontiguousarray(R), dynamics.inertia_constants(rig),
                                         out)
    return out


@dataclass(frozen=True)
class BatchWireClearance:
    """The closest two wire segments at each of N poses.

    Attributes:
        distance: (N,) the smallest distance [m] between two wire segments (attachment point
            to pulley exit point); pairs that share an end point are left out
            (:func:`cdpr_drake.model.kinematics.wire_pairs`); inf when no pair is left.
        pair: (N, 2) the two wires' indices (-1 when no pair is left).
    """

    distance: np.ndarray
    pair: np.ndarray

    def touching(self, clearance: float = WIRE_CLEARANCE) -> np.ndarray:
        """(N,) bool: the closest wires are nearer than ``clearance`` [m]."""
        return self.distance < clearance


def wire_clearance_batch(rig, positions, rotations=None, *, rpy=None,
                         chunk: int = 20000) -> BatchWireClearance:
    """The closest two wire segments at N poses (vectorised
    :func:`cdpr_drake.model.kinematics.wire_clearance`, the same segment distance)."""
    _check_rig(rig)
    p = as_positions(positions)
    R = as_rotations(rotations, rpy, n=p.shape[0])
    if R.shape[0] != p.shape[0]:
        raise ValueError(f"{p.shape[0]} positions but {R.shape[0]} rotations")
    n, pairs = p.shape[0], wire_pairs(rig)
    distance, pair = np.full(n, np.inf), np.full((n, 2), -1, dtype=int)
    if not len(pairs) or not n:
        return BatchWireClearance(distance, pair)
    i, j = pairs[:, 0], pairs[:, 1]
    for s in range(0, n, chunk):
        e = min(n, s + chunk)
        start = p[s:e, None, :] + np.einsum("nab,mb->nma", R[s:e], rig.attachments)
        end = np.broadcast_to(rig.pulleys, start.shape)
        d = segment_distances(start[:, i], end[:, i], start[:, j], end[:, j])
        k = np.argmin(d, axis=1)
        distance[s:e] = d[np.arange(e - s), k]
        pair[s:e] = pairs[k]
    return BatchWireClearance(distance, pair)


# --------------------------------------------------------------------------
# Feasibility.
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class BatchFeasibility:
    """Feasibility of N tension-distribution problems.

    Attributes:
        feasible: (N,) bool, some lambda puts eta - tol <= T_bar + N lambda <= phi + tol.
        tensions: (N, m) a feasible tension vector (the witness; it balances F:
            J T + F = 0), NaN rows where infeasible. ``method="loop-lp"`` gives the
            least-violating tensions (balancing F) for every pose instead.
        method: "fourier-motzkin" (m - 6 == 2), "intervals" (m - 6 == 1) or "loop-lp"
            (other m: a Python loop over the poses, one Clp LP each).
        tolerance: (N,) the tolerance tol [N] used per pose.

    Feasibility is the tensions' only: two wires that touch are not seen here
    (:func:`wire_clearance_batch`, ``PoseBatchAnalysis.wire_clearance``).
    """

    feasible: np.ndarray
    tensions: np.ndarray
    method: str
    tolerance: np.ndarray


def _bounds(rig, n, eta, phi):
    """(n, m) eta and phi: the given bounds (checked: 0 <= eta <= phi <= MAX_LOAD) or, where
    None, ``tension_bounds(rig)``, which a rig's own data may leave empty (eta > phi)."""
    given = (eta is not None, phi is not None)
    if eta is None or phi is None:
        e0, p0 = tension_bounds(rig)
        eta = e0 if eta is None else eta
        phi = p0 if phi is None else phi
    m = rig.num_wires
    eta = _per_pose(eta, n, m, "eta", "lower tension bounds [N]")
    phi = _per_pose(phi, n, m, "phi", "upper tension bounds [N]")
    for name, values in (name_values for name_values, g in zip((("eta", eta), ("phi", phi)),
                                                                given) if g):
        bad = np.argwhere((values < 0) | (values > MAX_LOAD))
        if bad.size:
            k, i = bad[0]
            raise ValueError(f"{name}[{k}, {i}] = {values[k, i]:g} N: tension bounds lie in "
                             f"[0, {MAX_LOAD:g}] N (a wire only pulls, docs/model.md §1); pass "
                             f"bounds >= 0, e.g. tension_bounds(rig)")
    bad = np.argwhere(eta > phi) if any(given) else ()
    if len(bad):
        k, i = bad[0]
        raise ValueError(f"eta[{k}, {i}] = {eta[k, i]:g} N is above phi[{k}, {i}] = "
                         f"{phi[k, i]:g} N (wire {rig.wire_names[i]}): the lower tension bound "
                         f"must not exceed the upper one")
    return eta, phi


def feasibility_batch(rig, geometry_or_J, F=None, eta=None, phi=None, *, null_basis=None,
                      T_bar=None, feasibility_tol=1e-9) -> BatchFeasibility:
    """Is there a lambda with eta <= -J^+ F + N lambda <= phi, for each of N poses?

    Args:
        rig: the Rig (bounds default, mass for the default wrench).
        geometry_or_J: :class:`BatchWireGeometry` (needed when F is None) or J (N, 6, m).
        F: (N, 6) or (6,) external wrench incl. gravity, J T + F = 0; None = the weight
            at each pose (:func:`gravity_wrenches`).
        eta, phi: (N, m) or (m,) bounds [N]; None = ``tension_bounds(rig)`` (the wire
            limits and the static motor-torque limits, as ``distribute_tensions``).
        null_basis: (N, m, k) bases of Null(J) if already computed; T_bar likewise.
        feasibility_tol: relative tolerance; tol = feasibility_tol * max(1, |eta|, |phi|,
            |T_bar|) per pose, the same rule as the tension solvers.

    Returns:
        :class:`BatchFeasibility`.
    """
    J = _structure(geometry_or_J)
    n, _, m = J.shape
    if m != rig.num_wires:
        raise ValueError(f"J has {m} columns but the rig has {rig.num_wires} wires")
    k = m - 6
    if F is None:
        if not isinstance(geometry_or_J, BatchWireGeometry):
            raise ValueError("F is None (gravity): pass the BatchWireGeometry (its rotations "
                             "give the weight's moment) or an explicit F")
        F = gravity_wrenches(rig, geometry_or_J.rotations)
    F = _per_pose(F, n, 6, "F", "[force N (3); moment about O' N m (3)]")
    eta, phi = _bounds(rig, n, eta, phi)
    if T_bar is None and null_basis is None and k == 2:
        # One compiled pass: null space, T_bar and the Fourier-Motzkin verdict per pose.
        _, _, feasible, T, tol = _null_space_pass(J, F, eta, phi, feasibility_tol, decide=True)
        return BatchFeasibility(feasible, T, "fourier-motzkin", tol)
    if T_bar is None or null_basis is None:
        T_own, N_own = _null_space_pass(J, F)[:2]
        T_bar = T_own if T_bar is None else T_bar
        null_basis = N_own if null_basis is None else null_basis
    T_bar = _per_pose(T_bar, n, m, "T_bar", "tensions [N]")
    Nb = np.asarray(null_basis, dtype=float)
    if Nb.shape != (n, m, k):
        raise ValueError(f"null_basis has shape {Nb.shape}; pass ({n}, {m}, {k})")
    scale = np.maximum(1.0, np.max(np.abs(np.concatenate([eta, phi, T_bar], axis=1)), axis=1))
    tol = feasibility_tol * scale
    lo = eta - T_bar - tol[:, None]
    hi = phi - T_bar + tol[:, None]
    if k == 2:
        feasible, lam = _fourier_motzkin_2d(Nb[:, :, 0], Nb[:, :, 1], lo, hi)
        method = "fourier-motzkin"
    elif k == 1:
        feasible, lam = _intervals_1d(Nb[:, :, 0], lo, hi)
        method = "intervals"
    else:
        return _loop_lp(Nb, T_bar, eta, phi, tol)
    T = T_bar + np.einsum("nmk,nk->nm", Nb, lam)
    T[~feasible] = np.nan
    return BatchFeasibility(feasible, T, method, tol)


def _intervals_1d(a, lo, hi):
    """lo <= a x <= hi for every wire: intersect the intervals of x."""
    n = a.shape[0]
    tiny = 1e-12 * np.max(np.abs(a), axis=1, keepdims=True)
    free = np.abs(a) <= tiny
    with np.errstate(divide="ignore", invalid="ignore"):
        x1, x2 = lo / a, hi / a
    low = np.where(free, -np.inf, np.minimum(x1, x2)).max(axis=1)
    up = np.where(free, np.inf, np.maximum(x1, x2)).min(axis=1)
    const_ok = np.all(~free | ((lo <= 0.0) & (hi >= 0.0)), axis=1)
    feasible = const_ok & (low <= up)
    x = np.where(feasible, 0.5 * (low + up), np.nan)
    return feasible, x.reshape(n, 1)


def _fourier_motzkin_2d(a, b, lo, hi):
    """Exact feasibility of lo_i <= a_i x + b_i y <= hi_i (i = 1..m) for N problems
    (:func:`cdpr_drake.model.numerics.feasible_2d`, see the module doc).

    Returns (feasible (N,), witness (N, 2) NaN where infeasible).
    """
    arrays = [np.ascontiguousarray(x, dtype=float) for x in (a, b, lo, hi)]
    feasible = np.zeros(arrays[0].shape[0], dtype=bool)
    lam = np.empty((arrays[0].shape[0], 2))
    with threads_for(feasible.shape[0]):
        numerics.feasible_2d_of_problems(*arrays, feasible, lam)
    return feasible, lam


def _loop_lp(Nb, T_bar, eta, phi, tol):
    n, m, k = Nb.shape
    lp = LeastViolationLp(m, k)
    inf = np.full(m, np.inf)
    feasible = np.zeros(n, dtype=bool)
    T = np.full((n, m), np.nan)
    for i in range(n):
        out = lp.solve(Nb[i], -inf, inf, eta[i] - T_bar[i], phi[i] - T_bar[i])
        if out is None:
            continue
        lam, s = out
        feasible[i] = s <= tol[i]
        T[i] = T_bar[i] + Nb[i] @ lam
    return BatchFeasibility(feasible, T, "loop-lp", tol)


# --------------------------------------------------------------------------
# Stiffness (docs/model.md §7.2: K = K_e + K_g, reels locked).
# --------------------------------------------------------------------------


def _tensions_for(geometry, tensions, allow_negative=False):
    """Tensions (n, m): finite, <= MAX_LOAD and, unless ``allow_negative``, >= 0 (a wire only
    pulls), as :func:`cdpr_drake.model.stiffness.stiffness_matrix` checks them."""
    n, m = geometry.lengths.shape
    t = _per_pose(tensions, n, m, "tensions", "wire tensions [N]")
    if not t.size:
        return t
    if not allow_negative and np.any(t < -1e-9 * max(1.0, float(np.max(np.abs(t))))):
        i = np.argwhere(t < 0)[0]
        raise ValueError(f"tensions[{i[0]}, {i[1]}] = {t[tuple(i)]} N is negative; a wire only "
                         f"pulls (docs/model.md §1): pass tensions >= 0, or allow_negative=True "
                         f"to evaluate the formula at e.g. the minimum-norm T_bar")
    if np.max(np.abs(t)) > MAX_LOAD:
        raise ValueError(f"tensions has {np.max(np.abs(t)):g} N, beyond {MAX_LOAD:g} N; pass "
                         f"physical tensions")
    return t


def _rows(geometry):
    if geometry.rows is not None:
        return geometry.rows
    n, m = geometry.lengths.shape
    rows = np.empty((n, formulas.WIRE_GEOMETRY_ROWS, m))
    rows[:, formulas.ROWS_R] = np.swapaxes(geometry.attachment_vectors, 1, 2)
    rows[:, formulas.ROWS_L] = np.swapaxes(geometry.vectors, 1, 2)
    rows[:, formulas.ROW_LENGTH] = geometry.lengths
    rows[:, formulas.ROWS_J] = geometry.J
    return rows


def stiffness_diagonal_batch(rig, geometry: BatchWireGeometry, tensions, *,
                             allow_negative=False) -> np.ndarray:
    """diag(K) (N, 6) at N poses under tensions (N, m) or (m,) [N]: [K_XX, K_YY, K_ZZ]
    [N/m] and the rotational [K_phi_phi, K_beta_beta, K_psi_psi] [N m/rad] (world axes):
    the closed form of docs/model.md §7.3 (:func:`cdpr_drake.model.formulas.diagonal_stiffness`),
    pose by pose in parallel. Negative tensions are refused (a wire only pulls) unless
    ``allow_negative``: then the formula is evaluated as given (the minimum-norm T_bar)."""
    if not isinstance(geometry, BatchWireGeometry):
        raise ValueError("geometry: pass the BatchWireGeometry (wire_geometry_batch): the "
                         "stiffness needs lengths and attachment vectors, not only J")
    return _diagonal(rig, geometry, _tensions_for(geometry, tensions, allow_negative))


def _diagonal(rig, geometry, t):
    t = np.ascontiguousarray(t)
    out = np.empty((t.shape[0], 6))
    with threads_for(out.shape[0]):
        formulas.diagonal_stiffness_of_poses(_rows(geometry), np.asarray(rig.ea, float), t, out)
    return out



def stiffness_matrices_batch(rig, geometry: BatchWireGeometry, tensions, *,
                             allow_negative=False) -> np.ndarray:
    """The full K = K_e + K_g (N, 6, 6) at N poses (vectorised ``stiffness_matrix``,
    :func:`cdpr_drake.model.formulas.stiffness_matrix` pose by pose in parallel); tensions as
    :func:`stiffness_diagonal_batch`."""
    if not isinstance(geometry, BatchWireGeometry):
        raise ValueError("geometry: pass the BatchWireGeometry (wire_geometry_batch)")
    t = np.ascontiguousarray(_tensions_for(geometry, tensions, allow_negative))
    out = np.empty((t.shape[0], 6, 6))
    with threads_for(out.shape[0]):
        formulas.stiffness_matrix_of_poses(_rows(geometry), np.asarray(rig.ea, float), t, out)
    return out


# --------------------------------------------------------------------------
# Everything at once.
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class PoseBatchAnalysis:
    """:func:`analyze_poses` output for N poses (m wires, k = m - 6).

    Attributes:
        lengths (N, m) [m]; J (N, 6, m), formed from the poses when first read (the pass
        computes every J but does not keep them: 48 doubles per pose for m = 8; None with
        ``keep_structure=False``);
        null_basis (N, m, k) orthonormal (None with ``keep_structure=False``);
        wrench (N, 6) the F used; min_norm_tensions (N, m) T_bar = -J^+ F [N];
        feasible (N,) bool; feasible_tensions (N, m) a feasible T (NaN if infeasible);
        stiffness_tensions (N, m) the tensions K was evaluated with (with the default
        ``stiffness_tensions="min_norm"`` the same array as min_norm_tensions);
        stiffness_diagonal (N, 6) diag(K); k_beta_beta (N,) K[4, 4] [N m/rad];
        feasibility_method: see :class:`BatchFeasibility`.
        wire_clearance: the closest two wires at each pose (:class:`BatchWireClearance`),
        formed when first read (None with ``keep_structure=False``). ``feasible`` is the
        tensions' only; ``wire_clearance.touching()`` says where two wires come nearer than
        :data:`cdpr_drake.model.kinematics.WIRE_CLEARANCE`.
    """

    lengths: np.ndarray
    null_basis: Optional[np.ndarray]
    wrench: np.ndarray
    min_norm_tensions: np.ndarray
    feasible: np.ndarray
    feasible_tensions: np.ndarray
    stiffness_tensions: np.ndarray
    stiffness_diagonal: np.ndarray
    k_beta_beta: np.ndarray
    feasibility_method: str
    #: (rig, positions, rotations) that J is formed from, or None (keep_structure=False).
    poses: Optional[tuple] = field(default=None, repr=False, compare=False)

    def __len__(self):
        return self.lengths.shape[0]

    @property
    def J(self) -> Optional[np.ndarray]:
        """(N, 6, m) structure matrices, formed once from the poses when first read."""
        if self.poses is None:
            return None
        if "_J" not in self.__dict__:
            rig, p, R = self.poses
            J = np.empty((p.shape[0], 6, rig.num_wires))
            for s in range(0, p.shape[0], _J_CHUNK):
                e = min(p.shape[0], s + _J_CHUNK)
                J[s:e] = wire_geometry_batch(rig, p[s:e], R[s:e]).J
            object.__setattr__(self, "_J", J)      # a cache: the result stays immutable
        return self.__dict__["_J"]

    @property
    def wire_clearance(self) -> Optional[BatchWireClearance]:
        """The closest two wire segments at each pose, found when first read."""
        if self.poses is None:
            return None
        if "_clearance" not in self.__dict__:
            rig, p, R = self.poses
            object.__setattr__(self, "_clearance", wire_clearance_batch(rig, p, R))
        return self.__dict__["_clearance"]


#: Poses per geometry pass when PoseBatchAnalysis.J is formed (bounds its scratch).
_J_CHUNK = 20000


def analyze_poses(rig, positions, rotations=None, *, rpy=None, wrench=None, eta=None,
                  phi=None, stiffness_tensions="min_norm", chunk=20000,
                  keep_structure=True) -> PoseBatchAnalysis:
    """Geometry, J, null space, feasibility and the stiffness diagonal at N poses.

    Args:
        positions (N, 3) [m]; rotations (N, 3, 3) or rpy (N, 3) [rad].
        wrench: F (N, 6) or (6,) incl. gravity; None = the weight at each pose.
        eta, phi: tension bounds, default ``tension_bounds(rig)``.
        stiffness_tensions: "min_norm" (T_bar = -J^+ F), "feasible" (the feasibility
            witness; NaN stiffness where infeasible) or an (N, m) / (m,) array [N].
        chunk: poses per vectorised chunk (bounds the temporary memory: about
            3 kB per pose).
        keep_structure: keep the null bases (N * 16 doubles for m = 8) and the poses J is
            formed from when it is first read; False keeps only the per-pose summaries.
    """
    _check_rig(rig)
    p = as_positions(positions)
    R = as_rotations(rotations, rpy, n=p.shape[0])
    n, m = p.shape[0], rig.num_wires
    if R.shape[0] != n:
        raise ValueError(f"{n} positions but {R.shape[0]} rotations")
    if isinstance(stiffness_tensions, str):
        if stiffness_tensions not in ("min_norm", "feasible"):
            raise ValueError(f"stiffness_tensions is {stiffness_tensions!r}; use 'min_norm', "
                             f"'feasible' or an array of tensions [N]")
        given_t = None
    else:
        given_t = _per_pose(stiffness_tensions, n, m, "stiffness_tensions", "tensions [N]")
        if given_t.size and np.any(given_t < 0):
            raise ValueError("stiffness_tensions has a negative entry; a wire only pulls "
                             "(docs/model.md §1): pass tensions >= 0 [N]")
    F_all = None if wrench is None else _per_pose(wrench, n, 6, "wrench",
                                                   "[force N; moment N m]")
    eta_all, phi_all = _bounds(rig, n, eta, phi)
    chunk = max(1, min(n, int(chunk)))
    k = m - 6
    lengths, wrench = np.empty((n, m)), np.empty((n, 6))
    T_bar, witness = np.empty((n, m)), np.empty((n, m))
    # The tensions K is evaluated with: T_bar itself by default (no copy).
    used = T_bar if given_t is None and stiffness_tensions == "min_norm" else np.empty((n, m))
    feasible, tolerance, Kd = np.zeros(n, dtype=bool), np.empty(n), np.empty((n, 6))
    # One chunk's geometry rows are reused; the compiled pass reads J in them. J is not kept:
    # writing 48 fresh doubles per pose costs more than the pass (first-touch page faults),
    # and PoseBatchAnalysis.J forms it again when it is read.
    rows = np.empty((chunk, formulas.WIRE_GEOMETRY_ROWS, m))
    N_all = np.empty((n if keep_structure else chunk, m, k))
    eta_all, phi_all = np.ascontiguousarray(eta_all), np.ascontiguousarray(phi_all)
    R = np.ascontiguousarray(R)
    ea = np.asarray(rig.ea, float)
    inertia = dynamics.inertia_constants(rig)
    method = "fourier-motzkin" if k == 2 else ""
    for s in range(0, n, chunk):
        e = min(n, s + chunk)
        with threads_for(e - s):
            here = slice(s, e) if keep_structure else slice(0, e - s)
            g = rows[:e - s]
            if (formulas.wire_geometry_of_poses(p[s:e], R[s:e], rig.attachments, rig.pulleys, g)
                    or not np.isfinite(g[:, 6]).all()):
                wire_geometry_batch(rig, p[s:e], R[s:e])    # raises, naming the bad poses
            F = wrench[s:e]
            if F_all is None:
                formulas.gravity_wrench_of_poses(R[s:e], inertia, F)
            else:
                F[:] = F_all[s:e]
            Nb = N_all[here]
            _null_space_pass(None, F, eta_all[s:e], phi_all[s:e], decide=True,
                             out=(T_bar[s:e], Nb, feasible[s:e], witness[s:e], tolerance[s:e]),
                             geometry_rows=g)
            if k != 2:
                feas = feasibility_batch(rig, g[:, J_ROW:J_ROW + 6], F, eta_all[s:e], phi_all[s:e],
                                         null_basis=Nb, T_bar=T_bar[s:e])
                feasible[s:e], witness[s:e], method = feas.feasible, feas.tensions, feas.method
            if given_t is not None:
                used[s:e] = given_t[s:e]
            elif stiffness_tensions != "min_norm":
                used[s:e] = np.where(feasible[s:e, None], witness[s:e], 0.0)
            formulas.diagonal_stiffness_of_poses(g, ea, used[s:e], Kd[s:e])
            lengths[s:e] = g[:, 6]
    N_all = N_all if keep_structure else None
    if given_t is None and stiffness_tensions == "feasible":
        Kd[~feasible] = np.nan
        used = witness
    return PoseBatchAnalysis(lengths, N_all, wrench, T_bar, feasible, witness, used, Kd,
                             Kd[:, 4].copy(), method,
                             poses=(rig, p.copy(), R.copy()) if keep_structure else None)
