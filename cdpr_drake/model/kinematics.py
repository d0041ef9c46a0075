"""Wire geometry, structure matrix, inverse and forward kinematics, null-space tracking.

Pure functions, no Drake systems. Conventions (see also :mod:`cdpr_drake.model.rig`):

* A pose is the world position ``p`` of the body origin O' and the rotation
  ``R`` = ^W R_B (body to world). ``R`` may be a 3x3 array, a
  :class:`pydrake.math.RotationMatrix`, a :class:`pydrake.math.RollPitchYaw`
  (R = Rz(yaw) Ry(pitch) Rx(roll), the paper's Eq. 1), a
  :class:`pydrake.common.eigen_geometry.Quaternion`, or a plain 3-vector of
  roll-pitch-yaw angles.
* Wire i: ``r_i = R P_i`` (attachment vector, world), ``L_i = B_i - p - r_i``
  points from the attachment to the pulley, ``l_i = |L_i|``, ``u_i = L_i / l_i``.
* Structure matrix ``J = [u_i ; r_i x u_i]`` (6 x m): the wrench of tensions t
  on the body, about O' in world coordinates (force, then moment), is ``J t``;
  static equilibrium with an external wrench F is ``J t + F = 0``.
* Spatial velocity ``V = [v_WO ; w_WB]`` (world), true angular velocity, and
  ``l_dot = -J^T V``.

The functions accept float or AutoDiffXd (object) arrays; the formulas are
:func:`cdpr_drake.model.formulas.wire_kinematics` (docs/model.md §3), compiled for float.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix

from cdpr_drake.model import formulas, numerics
from cdpr_drake.model.checks import real_values
from cdpr_drake.model.scalars import compiled, formula_for_dtype, formula_inputs, threads_for

__all__ = [
    "ROTATION_TOLERANCE",
    "MAX_POSITION",
    "MAX_ANGLE",
    "SINGULAR_RATIO",
    "singular_structure",
    "WireGeometry",
    "as_rotation_matrix",
    "wire_geometry",
    "structure_matrix_derivative",
    "WireKinematics",
    "inverse_kinematics",
    "angular_velocity_from_rpy_rates",
    "ForwardKinematicsResult",
    "ForwardKinematicsError",
    "forward_kinematics",
    "null_space_basis",
    "NullSpaceTracker",
    "skew",
    "WIRE_CLEARANCE",
    "segment_distances",
    "wire_pairs",
    "wire_clearance",
]


def skew(v) -> np.ndarray:
    """The cross-product matrix [v]x, so that skew(a) @ b == a x b."""
    return np.array(formulas.skew(v[0], v[1], v[2])).reshape(3, 3)


#: Orthonormality tolerance of a rotation matrix: max |R R^T - I| (scalar and batch alike).
ROTATION_TOLERANCE = 1e-6

#: J (6 x m) is singular (rank < 6) when the smallest pivot of the Cholesky factor of J J^T is
#: below this fraction of the largest (the pivots follow J's singular values): beyond it
#: J J^T (condition ~1e12) no longer gives T_bar = -J^+ F to 1e-4, and the tensions that
#: balance a unit wrench exceed a million times its size. Every function that needs rank 6,
#: scalar or batch, decides with :func:`singular_structure` (one compiled test,
#: :func:`cdpr_drake.model.numerics.structure_is_singular`, pose by pose) and so gives the same answer
#: at the same pose.
SINGULAR_RATIO = numerics.SINGULAR_RATIO


def singular_structure(J) -> np.ndarray:
    """True where J (6, m) or each of J (N, 6, m) has rank < 6 to the tolerance
    :data:`SINGULAR_RATIO`, or a non-finite entry (a bool, or an (N,) bool array)."""
    J = np.ascontiguousarray(J, dtype=float)
    if J.ndim == 2:
        return bool(numerics.structure_is_singular(J))
    out = np.empty(J.shape[0], dtype=bool)
    if J.shape[0]:
        with threads_for(J.shape[0]):
            numerics.structures_are_singular(J, out)
    return out


#: The largest |coordinate| [m] of a pose the API takes: beyond it no rig holds the body and the
#: wire lengths lose their millimetres to rounding.
MAX_POSITION = 1e6

#: The largest |angle| [rad] of a roll-pitch-yaw the API takes: sixteen turns; an angle of
#: 1e300 rad has no meaningful sine.
MAX_ANGLE = 100.0


def _float_values(values) -> np.ndarray:
    a = np.asarray(values)
    if a.dtype != object:
        return a.astype(float)
    return np.array([float(v.value()) if hasattr(v, "value") else float(v) for v in a.ravel()]
                    ).reshape(a.shape)


def _check_rotation(Rm, what) -> None:
    values = _float_values(Rm)
    if not (np.all(np.isfinite(values))
            and np.abs(values @ values.T - np.eye(3)).max() <= ROTATION_TOLERANCE
            and np.linalg.det(values) > 0):
        raise ValueError(f"rotation ({what}) {np.round(values, 6).tolist()} is not a rotation "
                         f"matrix (finite, R R^T = I to {ROTATION_TOLERANCE:g}, det R = +1); "
                         f"pass an orthonormal matrix or use RollPitchYaw / RotationMatrix")


def as_rotation_matrix(R) -> np.ndarray:
    """Return ^W R_B as a 3x3 array from any of the accepted rotation forms.

    Raises ValueError for a rotation that is not one: non-finite angles or entries, a
    RotationMatrix whose ``IsValid()`` is False, a matrix that is not orthonormal to
    :data:`ROTATION_TOLERANCE` or has det -1, a zero quaternion."""
    if isinstance(R, RollPitchYaw):
        if not np.all(np.isfinite(R.vector())):
            raise ValueError(f"RollPitchYaw {R.vector().tolist()} is not finite; pass finite "
                             f"angles [rad]")
        return R.ToRotationMatrix().matrix()
    if isinstance(R, Quaternion):
        if not np.all(np.isfinite(R.wxyz())):
            raise ValueError(f"quaternion {R.wxyz().tolist()} is not finite; pass a unit "
                             f"quaternion (w, x, y, z)")
        R = RotationMatrix(R)
    if isinstance(R, RotationMatrix):
        Rm = R.matrix()
        _check_rotation(Rm, "RotationMatrix with IsValid() False" if not R.IsValid()
                        else "RotationMatrix")
        return Rm
    if hasattr(R, "matrix") and callable(R.matrix):  # RotationMatrix_[AutoDiffXd]
        Rm = R.matrix()
        _check_rotation(Rm, type(R).__name__)
        return Rm
    arr = np.asarray(R)
    if arr.shape == (3, 3):
        if arr.dtype != object:
            arr = real_values(arr, "rotation", "a 3x3 rotation matrix")
        _check_rotation(arr, "3x3 array")
        return arr if arr.dtype == object else arr.astype(float, copy=False)
    if arr.shape == (3,) and arr.dtype != object:
        angles = real_values(arr, "roll-pitch-yaw angles", "3 angles [rad]")
        if not np.all(np.isfinite(angles)):
            raise ValueError(f"roll-pitch-yaw angles {angles.tolist()} are not finite; pass 3 "
                             f"finite angles [rad]")
        if not np.all(np.abs(angles) <= MAX_ANGLE):
            raise ValueError(f"roll-pitch-yaw angles {angles.tolist()} exceed {MAX_ANGLE:g} rad; "
                             f"pass 3 angles [rad] (an angle that large has no accurate sine)")
        return RollPitchYaw(angles).ToRotationMatrix().matrix()
    if arr.shape == (4,) and arr.dtype != object:
        q = real_values(arr, "quaternion", "(w, x, y, z)")
        n = float(np.sqrt(q @ q))
        if not (np.isfinite(n) and n > 0):
            raise ValueError(f"quaternion {q.tolist()} has no direction; pass (w, x, y, z) != 0")
        return RotationMatrix(Quaternion(q / n)).matrix()
    raise ValueError(f"rotation has shape {arr.shape}; pass a 3x3 matrix, a RotationMatrix, "
                     f"a RollPitchYaw, a Quaternion, 4 quaternion numbers (w, x, y, z) or 3 "
                     f"roll-pitch-yaw angles [rad]")


def _as_position(p) -> np.ndarray:
    arr = real_values(p, "position p", "the 3 world coordinates [m] of O'")
    if arr.shape != (3,):
        raise ValueError(f"position p has shape {arr.shape}; pass the 3 world coordinates "
                         f"[m] of the body origin O'")
    if arr.dtype == object:
        return arr
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"position p = {arr.tolist()} is not finite; pass 3 numbers [m]")
    if not np.all(np.abs(arr) <= MAX_POSITION):
        raise ValueError(f"position p = {arr.tolist()} has a coordinate beyond {MAX_POSITION:g} "
                         f"m; pass the position [m] of O' near the rig")
    return arr


def zero_length_message(rig, wire, p) -> str:
    """The error for a pose where wire ``wire`` has no direction (scalar and batch)."""
    name = rig.wire_names[wire] if hasattr(rig, "wire_names") else wire
    return (f"wire {name} has no direction at the pose p = {_show(p)}: its attachment point is "
            f"on its pulley (zero length), or the pose is so far away that the length "
            f"overflows; pass a pose away from the pulleys")


@dataclass(frozen=True)
class WireGeometry:
    """Wire geometry at one pose (m wires). All vectors in world coordinates.

    Attributes:
        position: (3,) p of O'.  rotation: (3, 3) R.
        attachment_vectors: (m, 3) r_i = R P_i.
        vectors: (m, 3) L_i, attachment to pulley.  lengths: (m,) l_i.
        unit_vectors: (m, 3) u_i, from the aircraft to the pulley.
        J: (6, m) structure matrix, wrench of the wires about O' is ``J t``.
    """

    position: np.ndarray
    rotation: np.ndarray
    attachment_vectors: np.ndarray
    vectors: np.ndarray
    lengths: np.ndarray
    unit_vectors: np.ndarray
    J: np.ndarray

    @property
    def moment_arms(self) -> np.ndarray:
        """(m, 3) r_i x u_i, the lower half of J transposed."""
        return self.J[3:].T


def wire_geometry(rig, p, R) -> WireGeometry:
    """Wire vectors, lengths, unit vectors and structure matrix J at pose (p, R).

    Raises ValueError when an attachment point lies on its pulley (zero length: no direction).
    """
    return _wire_rows(rig, _as_position(p), as_rotation_matrix(R))[0]


_ZERO6 = np.zeros(6)


def _wire_rows(rig, p, Rm, V=None, A=None):
    """(WireGeometry, rows) of :func:`cdpr_drake.model.formulas.wire_kinematics` at a checked pose;
    with V and A the rows include the rates and J_dot. Compiled when every input is float64.
    The geometry's arrays are views of the rows; J is C-contiguous for float."""
    kin = V is not None
    dtype, (p, Rm, V, A) = formula_inputs(p, Rm, V if kin else _ZERO6, A if kin else _ZERO6)
    rows = formulas.WIRE_KINEMATICS_ROWS if kin else formulas.WIRE_GEOMETRY_ROWS
    buf = np.empty((rows, rig.num_wires), dtype=dtype)
    bad = formula_for_dtype(formulas.wire_kinematics, dtype)(p, Rm, V, A, rig.attachments,
                                                             rig.pulleys, buf)
    lengths = buf[formulas.ROW_LENGTH]
    if bad < 0 and dtype is np.float64 and not np.all(np.isfinite(lengths)):
        bad = int(np.flatnonzero(~np.isfinite(lengths))[0])   # a length overflowed (|p| huge)
    if bad >= 0:
        raise ValueError(zero_length_message(rig, bad, p))
    geo = WireGeometry(p, Rm, buf[formulas.ROWS_R].T, buf[formulas.ROWS_L].T, lengths,
                       buf[formulas.ROWS_U].T, buf[formulas.ROWS_J])
    return geo, buf


def _show(values):
    try:
        return np.asarray(values, float).tolist()
    except (TypeError, ValueError):
        return [float(v.value()) for v in values]


def structure_matrix_derivative(geo: WireGeometry, V) -> np.ndarray:
    """dJ/dt (6 x m) along spatial velocity V = [v_WO; w_WB] (world)."""
    V = _as_twist(V, "V")
    R = np.asarray(geo.rotation)
    rig = _GeometryRig(np.asarray(geo.attachment_vectors) @ R,
                       np.asarray(geo.position) + np.asarray(geo.attachment_vectors)
                       + np.asarray(geo.vectors))
    _, buf = _wire_rows(rig, np.asarray(geo.position), R, V, np.zeros(6, dtype=V.dtype))
    return buf[formulas.ROWS_J_DOT].copy()


class _GeometryRig:
    """The attachments (in B) and pulleys (in W) of a WireGeometry, as the formula needs them."""

    def __init__(self, attachments, pulleys):
        self.attachments, self.pulleys = attachments, pulleys
        self.num_wires = attachments.shape[0]


@dataclass(frozen=True)
class WireKinematics:
    """Wire lengths and their first two time derivatives at one instant."""

    geometry: WireGeometry
    lengths: np.ndarray
    length_rates: np.ndarray
    length_accelerations: np.ndarray


def inverse_kinematics(rig, p, R, V=None, V_dot=None) -> WireKinematics:
    """l, l_dot = -J^T V and l_ddot = -J^T V_dot - J_dot^T V for a pose trajectory sample.

    Args:
        p, R: pose (see module docstring).
        V: (6,) spatial velocity [v_WO; w_WB] in world (true angular velocity, not
            RPY rates; convert with :func:`angular_velocity_from_rpy_rates`).
        V_dot: (6,) its time derivative [a_WO; alpha_WB] in world.
    """
    p = _as_position(p)
    Rm = as_rotation_matrix(R)
    V = np.zeros(6) if V is None else _as_twist(V, "V")
    V_dot = np.zeros(6) if V_dot is None else _as_twist(V_dot, "V_dot")
    return trusted_inverse_kinematics(rig, p, Rm, V, V_dot)


def trusted_inverse_kinematics(rig, p, Rm, V, V_dot) -> WireKinematics:
    """:func:`inverse_kinematics` for arrays already checked (p (3,), Rm (3, 3) orthonormal,
    V and V_dot (6,)): what the 100 Hz blocks call."""
    geo, buf = _wire_rows(rig, p, Rm, V, V_dot)
    return WireKinematics(geo, geo.lengths, buf[formulas.ROW_LENGTH_RATE],
                          buf[formulas.ROW_LENGTH_ACCELERATION])


def angular_velocity_from_rpy_rates(rpy, rpy_dot) -> np.ndarray:
    """World-frame angular velocity from roll-pitch-yaw angles and their rates."""
    return RollPitchYaw(np.asarray(rpy, float)).CalcAngularVelocityInParentFromRpyDt(
        np.asarray(rpy_dot, float))


def _as_twist(V, name):
    arr = np.asarray(V)
    if arr.shape != (6,):
        raise ValueError(f"{name} has shape {arr.shape}; pass 6 numbers [linear (3), angular (3)] "
                         f"in world coordinates")
    return arr


class ForwardKinematicsError(RuntimeError):
    """Forward kinematics did not converge; ``.residual`` holds the last residual [m]."""

    def __init__(self, message, residual):
        super().__init__(message)
        self.residual = residual


@dataclass(frozen=True)
class ForwardKinematicsResult:
    position: np.ndarray
    rotation: np.ndarray
    iterations: int
    residual: float  # max |l_i(pose) - l_measured_i| [m]


def forward_kinematics(rig, lengths, p0=None, R0=None, tol=1e-10, max_iterations=50,
                       ) -> ForwardKinematicsResult:
    """The pose whose wire lengths are ``lengths`` (m) [m]: Gauss-Newton from (p0, R0), the
    home pose by default (:func:`cdpr_drake.model.formulas.forward_kinematics_least_squares`,
    compiled: each step solves (J J^T) delta = J e, e = l(pose) - lengths, and updates
    p += delta_p, R <- exp([delta_theta]x) R), then the exact-fit check max |e| <= ``tol`` [m].
    When that fails from the seed (undamped steps from near a singular pose can diverge), it
    runs again from the home pose. The rig may have several poses with the same lengths (a
    symmetric one does); the answer is the one the iteration reaches.

    Returns at once (``iterations == 0``) if the seed already fits within ``tol``.

    Raises:
        ForwardKinematicsError: no pose within ``tol`` [m] after ``max_iterations`` steps,
            or the steps stop at a pose whose lengths misfit by more than ``tol`` (a local
            minimum of the length error: the lengths are unreachable), or an iterate is
            singular or puts an attachment on its pulley, or the lengths are not finite
            and > 0. Its ``residual`` is max |e| [m] where the iteration ended.
        ValueError: ``lengths`` has the wrong shape or ``max_iterations`` < 1.
    """
    lengths = np.asarray(lengths, float)
    if lengths.shape != (rig.num_wires,):
        raise ValueError(f"lengths has shape {lengths.shape}; pass one length per wire "
                         f"({rig.num_wires}) in m")
    if not np.all(np.isfinite(lengths)) or np.any(lengths <= 0):
        raise ForwardKinematicsError(f"measured lengths {lengths.tolist()} must be finite and "
                                     f"> 0 m", float("nan"))
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, (int, np.integer)) \
            or max_iterations < 1:
        raise ValueError(f"max_iterations is {max_iterations!r}; pass an integer >= 1")
    p0 = np.array(rig.home_position if p0 is None else _as_position(p0), float)
    R0 = rig.home_rotation() if R0 is None else as_rotation_matrix(R0).astype(float)
    residual = _length_misfit(rig, p0, R0, lengths)
    if not np.isfinite(residual):
        raise ForwardKinematicsError("forward kinematics: the seed pose (p0, R0) puts an "
                                     "attachment on its pulley; pass another seed", np.inf)
    if residual <= tol:
        return ForwardKinematicsResult(p0, R0, 0, residual)
    code, p, R, residual = _gauss_newton(rig, p0, R0, lengths, tol, max_iterations)
    home_p, home_R = np.asarray(rig.home_position, float), rig.home_rotation()
    retried = residual > tol and not (np.array_equal(p0, home_p) and np.array_equal(R0, home_R))
    if retried:
        # Undamped steps from a poor seed (near a singular pose, far away) can diverge; the
        # home pose is well conditioned by design: the same formula from there.
        code_h, p_h, R_h, residual_h = _gauss_newton(rig, home_p, home_R, lengths, tol,
                                                     max_iterations)
        if residual_h <= tol:
            code, p, R, residual = code_h, p_h, R_h, residual_h
    if residual <= tol:
        u_, _, vt = np.linalg.svd(R)     # re-orthonormalise many small updates
        return ForwardKinematicsResult(p, u_ @ vt, int(code) if code > 0 else max_iterations,
                                       residual)
    misfit = f"residual {residual:.3e} m > tol {tol:.1e} m"
    also = " (and again from the home pose)" if retried else ""
    if code > 0:
        raise ForwardKinematicsError(
            f"forward kinematics stalled after {code} iterations at {misfit}{also} (a local "
            f"minimum of the length error): the lengths are probably unreachable, or pass a "
            f"seed pose (p0, R0) nearer the answer", residual)
    if code == formulas.FK_NOT_CONVERGED:
        raise ForwardKinematicsError(
            f"forward kinematics did not converge: {misfit} after {max_iterations} "
            f"iterations{also}; pass a seed pose (p0, R0) nearer the answer or check the "
            f"lengths are reachable", residual)
    where = ("J J^T is singular at an iterate" if code == formulas.FK_SINGULAR else
             f"an iterate puts wire {rig.wire_names[-3 - code]}'s attachment on its pulley")
    if code == formulas.FK_SINGULAR and singular_structure(_wire_rows(rig, p0, R0)[0].J):
        where = "the seed pose (p0, R0) is singular (rank J < 6)"
    raise ForwardKinematicsError(
        f"forward kinematics failed: {where} ({misfit}){also}; the lengths are probably "
        f"unreachable, or pass a seed pose (p0, R0) nearer the answer", residual)


def _gauss_newton(rig, p0, R0, lengths, tol, max_iterations):
    """(code, p, R, residual) of the compiled formula from (p0, R0); residual max |e| [m]
    where it ended (inf at a pose without geometry)."""
    m = rig.num_wires
    p, R = np.empty(3), np.empty((3, 3))
    # Gauss-Newton converges quadratically: steps well below tol leave a misfit below it.
    code = compiled(formulas.forward_kinematics_least_squares)(
        p0, np.ascontiguousarray(R0), lengths, rig.attachments, rig.pulleys,
        min(float(tol), 1e-3 * float(tol) + 1e-15), int(max_iterations),
        np.empty((formulas.WIRE_GEOMETRY_ROWS, m)), np.empty((6, 7)), np.zeros(6), p, R)
    residual = _length_misfit(rig, p, R, lengths) if code > -3 else np.inf
    return code, p, R, residual


def _length_misfit(rig, p, R, lengths) -> float:
    """max |l_i(p, R) - lengths_i| [m]; inf where the pose has no geometry."""
    try:
        return float(np.max(np.abs(_wire_rows(rig, p, R)[0].lengths - lengths)))
    except ValueError:
        return float("inf")


#: The default clearance [m] below which two wire segments count as touching: a few wire
#: diameters (the rig file gives none). Tension feasibility does not see it.
WIRE_CLEARANCE = 0.005


def segment_distances(a0, a1, b0, b1) -> np.ndarray:
    """The minimum distance between segments [a0, a1] and [b0, b1] (points (..., 3), each
    segment of non-zero length), over any leading shape: (...,).

    The closest points are a0 + s (a1 - a0) and b0 + t (b1 - b0) with (s, t) the minimiser of
    the squared distance over [0, 1]^2: the unconstrained s of the two lines (the segments'
    plane, parallel lines take s = 0) clamped to [0, 1], t the projection of that point onto
    the second segment, clamped, and s projected again when t was clamped (docs/model.md §3)."""
    a0, a1, b0, b1 = (np.asarray(x, float) for x in (a0, a1, b0, b1))
    d1, d2, r = a1 - a0, b1 - b0, a0 - b0
    a = np.einsum("...k,...k", d1, d1)
    e = np.einsum("...k,...k", d2, d2)
    b = np.einsum("...k,...k", d1, d2)
    c = np.einsum("...k,...k", d1, r)
    f = np.einsum("...k,...k", d2, r)
    denom = a * e - b * b
    parallel = denom <= 1e-12 * a * e
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(parallel, 0.0, np.clip((b * f - c * e) / np.where(parallel, 1.0, denom),
                                            0.0, 1.0))
        t = (b * s + f) / e
        s = np.where(t < 0.0, np.clip(-c / a, 0.0, 1.0),
                     np.where(t > 1.0, np.clip((b - c) / a, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    gap = (a0 + s[..., None] * d1) - (b0 + t[..., None] * d2)
    return np.sqrt(np.einsum("...k,...k", gap, gap))


def wire_pairs(rig) -> np.ndarray:
    """(K, 2) the wire pairs (i < j) whose segments can touch: every pair but those that share
    a pulley exit point or an attachment point, where they meet by design."""
    m = rig.num_wires
    return np.array([(i, j) for i in range(m) for j in range(i + 1, m)
                     if not (np.allclose(rig.pulleys[i], rig.pulleys[j], rtol=0, atol=1e-9)
                             or np.allclose(rig.attachments[i], rig.attachments[j], rtol=0,
                                            atol=1e-9))], dtype=int).reshape(-1, 2)


def wire_clearance(rig, geo: WireGeometry) -> tuple:
    """``(distance [m], (i, j))``: the smallest distance between two wire segments (attachment
    point to pulley exit point) at the pose of ``geo``, and the pair (wire indices); pairs that
    share an end point are left out (:func:`wire_pairs`). ``(inf, None)`` when no pair is left.
    Tension feasibility does not include it: compare it with a clearance such as
    :data:`WIRE_CLEARANCE`."""
    pairs = wire_pairs(rig)
    if not len(pairs):
        return float("inf"), None
    start = np.asarray(geo.position, float) + np.asarray(geo.attachment_vectors, float)
    end = start + np.asarray(geo.vectors, float)
    d = segment_distances(start[pairs[:, 0]], end[pairs[:, 0]], start[pairs[:, 1]],
                          end[pairs[:, 1]])
    k = int(np.argmin(d))
    return float(d[k]), (int(pairs[k, 0]), int(pairs[k, 1]))


def null_space_basis(J, previous: Optional[np.ndarray] = None) -> np.ndarray:
    """Orthonormal basis N (m x (m-6)) of the null space of J (6 x m).

    With ``previous`` (the basis at a nearby pose) the new basis is rotated within
    the null space to be the closest to it (orthogonal Procrustes: N <- N Q with Q
    the polar factor of N^T N_prev), so that lambda keeps its meaning along a
    trajectory instead of flipping sign or rotating as a bare SVD basis can.
    For float arrays that closest basis is computed directly, as the polar factor of
    the projection of ``previous`` onto Null(J)
    (:func:`cdpr_drake.model.numerics.tracked_null_space`, ~10x cheaper than two SVDs); when
    that is not accurate (a distant previous pose, a nearly singular J) the SVD route
    runs instead.
    """
    J = np.asarray(J, float)
    m = J.shape[1]
    if singular_structure(J):
        raise ValueError(singular_message(J))
    if previous is not None:
        previous = np.asarray(previous, float)
        if previous.shape != (m, m - 6):
            raise ValueError(f"previous basis has shape {previous.shape}; expected ({m}, {m - 6})")
        N = np.empty((m, m - 6))
        if J.shape[0] == 6 and numerics.tracked_null_space(J, previous, N):
            return N
    _, s, vt = np.linalg.svd(J)
    N = vt[6:].T
    if previous is not None:
        u_, _, vt_ = np.linalg.svd(N.T @ previous)
        N = N @ (u_ @ vt_)
    return N


def singular_message(J, poses=None) -> str:
    """The error for a singular structure matrix (scalar, or the poses of a batch)."""
    where = "" if poses is None else (f" at pose(s) {poses[:10].tolist()}"
                                      f"{' ...' if poses.size > 10 else ''}")
    return (f"J has rank < 6{where} (its smallest singular value is below "
            f"{SINGULAR_RATIO:g} of the largest, to a factor of 6): the pose is singular, the wires cannot "
            f"balance every wrench and the null space is not (m - 6)-dimensional; move away "
            f"from the singular pose")


class NullSpaceTracker:
    """Keeps a continuous null-space basis along a sequence of nearby poses.

    Not a System: a plain helper for offline analysis of a trajectory. Inside a
    Drake diagram the previous basis lives in discrete state instead.
    """

    def __init__(self):
        self._previous = None

    def __call__(self, J) -> np.ndarray:
        self._previous = null_space_basis(J, self._previous)
        return self._previous
