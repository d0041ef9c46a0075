"""Stiffness of the suspended body, reels locked: K = K_e + K_g (docs/model.md §7.2).

Convention: K = -d(J t)/dX with the reel angles held (each wire keeps its
unstretched length l0_i), where X = [dx, dy, dz, small rotation about world x,
y, z] of the body about O'. So an external wrench dF (force, moment about O',
world) deflects the body by dX = K^-1 dF near equilibrium. K_beta_beta (pitch)
is K[4, 4].

* Elastic part: K_e = sum_i k_i J_i J_i^T with k_i = EA / l0_i and
  l0_i = l_i EA / (EA + t_i), i.e. k_i = (EA + t_i) / l_i (the paper's Eq. 7).
* Geometric part, with P_i = I - u_i u_i^T and r_i = R P_i:
  K_g = sum_i t_i [[P_i / l_i, -P_i [r_i]x / l_i],
                   [[r_i]x P_i / l_i, -[r_i]x P_i [r_i]x / l_i - [u_i]x [r_i]x]].
  The paper's printed tension term in Eq. 9 and in K_XX, K_ZZ has the wrong
  sign; tension always adds translational stiffness here.

Both parts are affine in t, so every diagonal element is affine in the
null-space coordinates lambda of T = T_bar + N lambda: that is what makes
the stiffness criterion a linear program.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cdpr_drake.model import formulas
from cdpr_drake.model.bounds import MAX_LOAD
from cdpr_drake.model.checks import real_values
from cdpr_drake.model.kinematics import WireGeometry, wire_geometry
from cdpr_drake.model.scalars import formula_for_dtype, formula_inputs

__all__ = [
    "stiffness_matrix",
    "taut_wire_stiffness_matrix",
    "stiffness_from_geometry",
    "elastic_stiffness",
    "geometric_stiffness",
    "geometric_stiffness_per_wire",
    "DiagonalStiffness",
    "diagonal_stiffness_model",
    "AXIS_INDEX",
]

AXIS_INDEX = {"xx": 0, "yy": 1, "zz": 2, "phi_phi": 3, "beta_beta": 4, "psi_psi": 5}


def _tensions(rig, t):
    t = real_values(t, "tensions t", f"one tension per wire ({rig.num_wires}) [N]")
    if t.shape != (rig.num_wires,):
        raise ValueError(f"tensions t has shape {t.shape}; pass one tension per wire "
                         f"({rig.num_wires}) in N")
    if (not np.all(np.isfinite(t)) or np.any(t < -1e-9 * max(1.0, float(np.max(np.abs(t)))))
            or np.any(t > MAX_LOAD)):
        raise ValueError(f"tensions t = {t.tolist()} N: each must be finite, >= 0 (a wire "
                         f"only pulls, docs/model.md §1) and <= {MAX_LOAD:g} N")
    return t


def stiffness_matrix(rig, p, R, t) -> np.ndarray:
    """6x6 stiffness K = K_e + K_g at pose (p, R) under wire tensions t [N]."""
    return stiffness_from_geometry(rig, wire_geometry(rig, p, R), _tensions(rig, t))


def taut_wire_stiffness_matrix(rig, p, R, t) -> np.ndarray:
    """6x6 K = K_e + K_g at pose (p, R) from the wires that carry tension, t_i > 0 [N].

    A slack or broken wire (t_i <= 0) exerts no force and is not stretched, so it adds
    neither its elastic term EA/l0_i J_i J_i^T nor a geometric term (docs/model.md §6, §7):
    this is the stiffness of the rig without it. Use it with measured tensions; with every
    wire taut it equals :func:`stiffness_matrix`.
    """
    t = _tensions(rig, t)
    taut = t > 0.0
    return _stiffness(wire_geometry(rig, p, R), np.where(taut, np.asarray(rig.ea, float), 0.0),
                      np.where(taut, t, 0.0))


def stiffness_from_geometry(rig, geo: WireGeometry, t) -> np.ndarray:
    """K = K_e + K_g (6, 6) for the geometry ``geo`` under tensions t [N]
    (:func:`cdpr_drake.model.formulas.stiffness_matrix`)."""
    return _stiffness(geo, np.asarray(rig.ea, float), t)


def _stiffness(geo: WireGeometry, ea, t) -> np.ndarray:
    dtype, (r, u, l, t) = formula_inputs(geo.attachment_vectors, geo.unit_vectors, geo.lengths, t)
    K = np.empty((6, 6), dtype)
    formula_for_dtype(formulas.stiffness_matrix, dtype)(r, u, l, ea, t, K)
    return K


def _sum_of_wires(geo, k_axial, t):
    """sum_i (k_i J_i J_i^T + t_i G_i), wire by wire (:func:`formulas.add_wire_stiffness`)."""
    r, u, l = geo.attachment_vectors, geo.unit_vectors, geo.lengths
    K = np.zeros((6, 6), dtype=np.result_type(r, u, l, k_axial, t))
    for i in range(l.shape[0]):
        formulas.add_wire_stiffness(r[i, 0], r[i, 1], r[i, 2], u[i, 0], u[i, 1], u[i, 2], l[i],
                                    k_axial[i], t[i], K)
    return K


def elastic_stiffness(geo: WireGeometry, k) -> np.ndarray:
    """K_e = J diag(k) J^T for wire stiffnesses k [N/m] (docs/model.md §7.1)."""
    k = np.asarray(k)
    return _sum_of_wires(geo, k, np.zeros(k.shape))


def geometric_stiffness_per_wire(geo: WireGeometry) -> np.ndarray:
    """(m, 6, 6) G_i such that K_g = sum_i t_i G_i (docs/model.md §7.2)."""
    m = geo.lengths.shape[0]
    return np.array([_sum_of_wires(geo, np.zeros(m), np.eye(m)[i]) for i in range(m)])


def geometric_stiffness(geo: WireGeometry, t) -> np.ndarray:
    """K_g = sum_i t_i G_i (not symmetric away from equilibrium)."""
    t = np.asarray(t)
    return _sum_of_wires(geo, np.zeros(t.shape), t)


@dataclass(frozen=True)
class DiagonalStiffness:
    """diag(K(t)) = offset + slope @ t at one pose (reels locked).

    offset: (6,) the elastic stiffness with zero tension, sum_i EA/l_i J_ji^2.
    slope: (6, m) d diag(K) / d t_i = J_ji^2 / l_i + diag(G_i)_j.
    In lambda (T = T_bar + N lambda): value = offset + slope @ (T_bar + N lambda),
    gradient = slope @ N.
    """

    offset: np.ndarray
    slope: np.ndarray

    def values(self, t) -> np.ndarray:
        return self.offset + self.slope @ t

    def gradient_lambda(self, N) -> np.ndarray:
        """(6, m-6) d diag(K) / d lambda."""
        return self.slope @ N


def diagonal_stiffness_model(rig, geo: WireGeometry) -> DiagonalStiffness:
    """The affine map from tensions to the diagonal of K, for the stiffness LP
    (:func:`cdpr_drake.model.formulas.diagonal_stiffness`, docs/model.md §7.3)."""
    dtype, (r, u, l) = formula_inputs(geo.attachment_vectors, geo.unit_vectors, geo.lengths)
    offset, slope = np.empty(6, dtype), np.empty((6, l.shape[0]), dtype)
    formula_for_dtype(formulas.diagonal_stiffness, dtype)(
        r, u, l, np.asarray(rig.ea, float), offset, slope)
    return DiagonalStiffness(offset, slope)
