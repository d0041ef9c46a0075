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
    R_, V_, A_ = np.asarray(R), np.asarray(V), np.asarray(A)
    if R_.dtype == V_.dtype == A_.dtype == np.float64 and R_.shape == (3, 3) \
            and V_.shape == A_.shape == (6,):
        F = np.array(_feedforward_float(rig, R_, V_, A_))
    else:
        F = gravity_wrench(rig, R) - inertial_wrench(rig, R, V, A)
    if wind_estimate is not None:
        F = F + np.asarray(wind_estimate, float)
    return F


def _feedforward_float(rig, R, V, A):
    """gravity_wrench - inertial_wrench written out on Python floats (6-tuple)."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
    vx, vy, vz, wx, wy, wz = V.tolist()
    ax, ay, az, bx, by, bz = A.tolist()
    m = float(rig.mass)
    Cx, Cy, Cz = rig.com.tolist()
    gx, gy, gz = rig.gravity.tolist()
    (i00, i01, i02), (i10, i11, i12), (i20, i21, i22) = rig.inertia_origin.tolist()
    # c = R C; angular quantities in body axes: I_O w = R (I_o (R^T w)).
    cx = r00 * Cx + r01 * Cy + r02 * Cz
    cy = r10 * Cx + r11 * Cy + r12 * Cz
    cz = r20 * Cx + r21 * Cy + r22 * Cz
    wbx = r00 * wx + r10 * wy + r20 * wz
    wby = r01 * wx + r11 * wy + r21 * wz
    wbz = r02 * wx + r12 * wy + r22 * wz
    bbx = r00 * bx + r10 * by + r20 * bz
    bby = r01 * bx + r11 * by + r21 * bz
    bbz = r02 * bx + r12 * by + r22 * bz
    hx = i00 * wbx + i01 * wby + i02 * wbz
    hy = i10 * wbx + i11 * wby + i12 * wbz
    hz = i20 * wbx + i21 * wby + i22 * wbz
    Iwx = r00 * hx + r01 * hy + r02 * hz
    Iwy = r10 * hx + r11 * hy + r12 * hz
    Iwz = r20 * hx + r21 * hy + r22 * hz
    hx = i00 * bbx + i01 * bby + i02 * bbz
    hy = i10 * bbx + i11 * bby + i12 * bbz
    hz = i20 * bbx + i21 * bby + i22 * bbz
    Iax = r00 * hx + r01 * hy + r02 * hz
    Iay = r10 * hx + r11 * hy + r12 * hz
    Iaz = r20 * hx + r21 * hy + r22 * hz
    # w x (w x c), alpha x c, c x a, w x (I_O w)
    wcx = wy * cz - wz * cy
    wcy = wz * cx - wx * cz
    wcz = wx * cy - wy * cx
    wwcx = wy * wcz - wz * wcy
    wwcy = wz * wcx - wx * wcz
    wwcz = wx * wcy - wy * wcx
    acx = by * cz - bz * cy
    acy = bz * cx - bx * cz
    acz = bx * cy - by * cx
    fx, fy, fz = m * gx, m * gy, m * gz
    return (fx - (m * ax + m * acx + m * wwcx),
            fy - (m * ay + m * acy + m * wwcy),
            fz - (m * az + m * acz + m * wwcz),
            (cy * fz - cz * fy) - (m * (cy * az - cz * ay) + Iax + (wy * Iwz - wz * Iwy)),
            (cz * fx - cx * fz) - (m * (cz * ax - cx * az) + Iay + (wz * Iwx - wx * Iwz)),
            (cx * fy - cy * fx) - (m * (cx * ay - cy * ax) + Iaz + (wx * Iwy - wy * Iwx)))
