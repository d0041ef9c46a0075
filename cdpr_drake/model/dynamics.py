"""Rigid-body wrenches of the suspended body about O' (pure functions).

All vectors are in world coordinates; wrenches are [force (3); moment about O' (3)].
V = [v_WO; w_WB] is the spatial velocity of the body at O' with the true angular
velocity, A = [a_WO; alpha_WB] its derivative.

Newton-Euler about the non-central point O' (the paper's Eq. 10-11, done with the
true angular velocity), with c = R C the CoG offset and I_O = R I_o R^T the
inertia about O':

    m (a + alpha x c + w x (w x c))            = F
    m c x a + I_O alpha + w x (I_O w)           = M_O

so the wrench the body demands, ``inertial_wrench``, equals the sum of the applied
wrenches (wires + gravity + aerodynamic load).
"""

import numpy as np

from cdpr_drake.model import formulas
from cdpr_drake.model.scalars import formula_for_dtype, formula_inputs

__all__ = ["gravity_wrench", "inertial_wrench", "mass_matrix", "feedforward_external_wrench",
           "inertia_constants"]


def inertia_constants(rig) -> np.ndarray:
    """The body's constants in the layout of :func:`cdpr_drake.model.formulas.inertial_wrench`:
    m [kg], com c_B (3) [m], I_o about O' in B (9) [kg m^2], gravity (3) [m/s^2]."""
    return np.concatenate([[float(rig.mass)], np.array(rig.com, float),
                           np.array(rig.inertia_origin, float).ravel(),
                           np.array(rig.gravity, float)])


def gravity_wrench(rig, R) -> np.ndarray:
    """Weight of the body as a wrench about O' (world): [m g; (R C) x m g]."""
    dtype, (R,) = formula_inputs(R)
    out = np.empty(6, dtype)
    formulas.gravity_wrench(formulas.matrix_tuple(R), inertia_constants(rig), out)
    return out


def inertial_wrench(rig, R, V, A) -> np.ndarray:
    """M(R) A + bias(R, V): the total applied wrench about O' that produces acceleration A."""
    dtype, (R, V, A) = formula_inputs(R, V, A)
    out = np.empty(6, dtype)
    formulas.inertial_wrench(formulas.matrix_tuple(R), V, A, inertia_constants(rig), out)
    return out


def mass_matrix(rig, R) -> np.ndarray:
    """6x6 spatial mass matrix about O' in world, [[m I, -m [c]x], [m [c]x, I_O]]: the columns
    of :func:`inertial_wrench` at rest for unit accelerations (it is linear in A)."""
    R = np.asarray(R)
    zero = np.zeros(6)
    return np.column_stack([inertial_wrench(rig, R, zero, e) for e in np.eye(6)])


def feedforward_external_wrench(rig, R, V, A, wind_estimate=None) -> np.ndarray:
    """F of Eq. 19 in the convention J T + F = 0: gravity (+ a wind estimate) minus inertia.

    J T_bar_d = M A + N V - W_g (- W_e) means F = W_g (+ W_e) - (M A + N V)
    (:func:`cdpr_drake.model.formulas.feedforward_wrench`, docs/model.md §9.3).
    """
    return feedforward_wrench_of(inertia_constants(rig), R, V, A, wind_estimate)


def feedforward_wrench_of(inertia, R, V, A, wind_estimate=None) -> np.ndarray:
    """:func:`feedforward_external_wrench` for precomputed :func:`inertia_constants`."""
    dtype, (R, V, A) = formula_inputs(R, V, A)
    F = np.empty(6, dtype)
    formula_for_dtype(formulas.feedforward_wrench, dtype)(R, V, A, inertia, F)
    if wind_estimate is not None:
        F = F + np.asarray(wind_estimate, float)
    return F
