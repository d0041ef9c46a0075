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

__all__ = ["gravity_wrench", "inertial_wrench", "mass_matrix", "feedforward_external_wrench"]


def gravity_wrench(rig, R) -> np.ndarray:
    """Weight of the body as a wrench about O' (world): [m g; (R C) x m g]."""
    R = np.asarray(R)
    force = rig.mass * rig.gravity
    return np.concatenate([force, np.cross(R @ rig.com, force)])


def mass_matrix(rig, R) -> np.ndarray:
    """6x6 spatial mass matrix about O' in world: [[m I, -m [c]x], [m [c]x, I_O]]."""
    R = np.asarray(R)
    c = R @ rig.com
    cx = np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])
    M = np.empty((6, 6), dtype=np.result_type(R.dtype, float))
    M[:3, :3] = rig.mass * np.eye(3)
    M[:3, 3:] = -rig.mass * cx
    M[3:, :3] = rig.mass * cx
    M[3:, 3:] = R @ rig.inertia_origin @ R.T
    return M


def inertial_wrench(rig, R, V, A) -> np.ndarray:
    """M(R) A + bias(R, V): the total applied wrench about O' that produces acceleration A."""
    R = np.asarray(R)
    V = np.asarray(V)
    w = V[3:]
    c = R @ rig.com
    I_O = R @ rig.inertia_origin @ R.T
    bias = np.concatenate([rig.mass * np.cross(w, np.cross(w, c)), np.cross(w, I_O @ w)])
    return mass_matrix(rig, R) @ np.asarray(A) + bias


def feedforward_external_wrench(rig, R, V, A, wind_estimate=None) -> np.ndarray:
    """F of Eq. 19 in the convention J T + F = 0: gravity (+ a wind estimate) minus inertia.

    J T_bar_d = M A + N V - W_g (- W_e) means F = W_g (+ W_e) - (M A + N V).
    """
    F = gravity_wrench(rig, R) - inertial_wrench(rig, R, V, A)
    if wind_estimate is not None:
        F = F + np.asarray(wind_estimate, float)
    return F
