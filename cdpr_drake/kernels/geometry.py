"""Compiled kernels: rotations and wire geometry (see :mod:`cdpr_drake.kernels`)."""

import math

from numba import njit

__all__ = [
    "rotation_matrix", "roll_pitch_yaw", "wire_geometry", "wire_kinematics",
]


@njit(cache=True, inline="always")
def _rotation(qw, qx, qy, qz):
    # ^W R_B of the quaternion normalised (2 / |q|^2 scales the quadratic form).
    s = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
    xx, yy, zz = s * qx * qx, s * qy * qy, s * qz * qz
    xy, xz, yz = s * qx * qy, s * qx * qz, s * qy * qz
    sx, sy, sz = s * qw * qx, s * qw * qy, s * qw * qz
    return (1.0 - (yy + zz), xy - sz, xz + sy,
            xy + sz, 1.0 - (xx + zz), yz - sx,
            xz - sy, yz + sx, 1.0 - (xx + yy))


@njit(cache=True)
def rotation_matrix(q, R):
    """^W R_B (3, 3) of the quaternion q (w, x, y, z), normalised, into ``R``."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotation(q[0], q[1], q[2], q[3])
    R[0, 0], R[0, 1], R[0, 2] = r00, r01, r02
    R[1, 0], R[1, 1], R[1, 2] = r10, r11, r12
    R[2, 0], R[2, 1], R[2, 2] = r20, r21, r22


@njit(cache=True)
def roll_pitch_yaw(q, out):
    """Roll, pitch, yaw [rad] (Drake's RollPitchYaw, the paper's Eq. 1) of the quaternion
    q (w, x, y, z), normalised here, into ``out`` (3).

    The algorithm Drake uses (P. Mitiguy, 2016): pitch = atan2(-R20, sqrt((R22^2 + R21^2
    + R10^2 + R00^2) / 2)) from the rotation matrix, accurate near pitch = +-pi/2; roll and
    yaw from the half-angle sums atan2(e1 + e3, e0 - e2) and atan2(e3 - e1, e0 + e2) of the
    quaternion, each taken as 0 where both its arguments are within machine epsilon of
    zero; roll and yaw wrapped into [-pi, pi].
    """
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    e0, e1, e2, e3 = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    r00, _, _, r10, _, _, r20, r21, r22 = _rotation(e0, e1, e2, e3)
    pitch = math.atan2(-r20, math.sqrt((r22 * r22 + r21 * r21 + r10 * r10 + r00 * r00) / 2.0))
    eps = 2.220446049250313e-16
    yA, xA = e1 + e3, e0 - e2
    yB, xB = e3 - e1, e0 + e2
    zA = 0.0 if (abs(yA) <= eps and abs(xA) <= eps) else math.atan2(yA, xA)
    zB = 0.0 if (abs(yB) <= eps and abs(xB) <= eps) else math.atan2(yB, xB)
    roll, yaw = zA - zB, zA + zB
    if roll > math.pi:
        roll -= 2.0 * math.pi
    if roll < -math.pi:
        roll += 2.0 * math.pi
    if yaw > math.pi:
        yaw -= 2.0 * math.pi
    if yaw < -math.pi:
        yaw += 2.0 * math.pi
    out[0], out[1], out[2] = roll, pitch, yaw


@njit(cache=True)
def wire_geometry(x, wires, J, lengths, rates):
    """Wire geometry of aircraft state x (13): J (6, m) = [u_i; r_i x u_i], lengths l (m)
    [m] and l_dot = -J^T V (m) [m/s]. Returns -1, or the index of a zero-length wire."""
    m = wires.shape[0]
    px, py, pz = x[0], x[1], x[2]
    vx, vy, vz, wx, wy, wz = x[7], x[8], x[9], x[10], x[11], x[12]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotation(x[3], x[4], x[5], x[6])
    bad = -1
    for i in range(m):
        a0, a1, a2 = wires[i, 0], wires[i, 1], wires[i, 2]
        rx = r00 * a0 + r01 * a1 + r02 * a2
        ry = r10 * a0 + r11 * a1 + r12 * a2
        rz = r20 * a0 + r21 * a1 + r22 * a2
        lx = wires[i, 3] - px - rx
        ly = wires[i, 4] - py - ry
        lz = wires[i, 5] - pz - rz
        length = math.sqrt(lx * lx + ly * ly + lz * lz)
        lengths[i] = length
        if not length > 0.0:
            bad = i
            length = 1.0
        ux, uy, uz = lx / length, ly / length, lz / length
        mx, my, mz = ry * uz - rz * uy, rz * ux - rx * uz, rx * uy - ry * ux
        J[0, i] = ux
        J[1, i] = uy
        J[2, i] = uz
        J[3, i] = mx
        J[4, i] = my
        J[5, i] = mz
        rates[i] = -(vx * ux + vy * uy + vz * uz + wx * mx + wy * my + wz * mz)
    return bad


@njit(cache=True)
def wire_kinematics(p, R, V, A, attachments, pulleys, out):
    """The float core of :func:`cdpr_drake.kinematics.inverse_kinematics`: for pose
    (p (3), R (3, 3) orthonormal) and spatial velocity/acceleration V, A (6) =
    [v_WO; w_WB], [a_WO; alpha_WB] (world), writes the (15, m) rows
    [r_i = R P_i (3), L_i (3), l_i, u_i (3), r_i x u_i (3), l_dot_i, l_ddot_i]
    with l_dot = -J^T V and l_ddot = -J^T A - J_dot^T V. attachments (m, 3): P_i in B,
    pulleys (m, 3): B_i in W. Returns -1, or the index of a wire of zero (or NaN) length."""
    m = attachments.shape[0]
    r00, r01, r02 = R[0, 0], R[0, 1], R[0, 2]
    r10, r11, r12 = R[1, 0], R[1, 1], R[1, 2]
    r20, r21, r22 = R[2, 0], R[2, 1], R[2, 2]
    vx, vy, vz, wx, wy, wz = V[0], V[1], V[2], V[3], V[4], V[5]
    ax, ay, az, bx, by, bz = A[0], A[1], A[2], A[3], A[4], A[5]
    for i in range(m):
        Px, Py, Pz = attachments[i, 0], attachments[i, 1], attachments[i, 2]
        rx = r00 * Px + r01 * Py + r02 * Pz
        ry = r10 * Px + r11 * Py + r12 * Pz
        rz = r20 * Px + r21 * Py + r22 * Pz
        Lx = pulleys[i, 0] - p[0] - rx
        Ly = pulleys[i, 1] - p[1] - ry
        Lz = pulleys[i, 2] - p[2] - rz
        ln = math.sqrt(Lx * Lx + Ly * Ly + Lz * Lz)
        if not ln > 0.0:
            return i
        ux, uy, uz = Lx / ln, Ly / ln, Lz / ln
        mx = ry * uz - rz * uy
        my = rz * ux - rx * uz
        mz = rx * uy - ry * ux
        rdx = wy * rz - wz * ry
        rdy = wz * rx - wx * rz
        rdz = wx * ry - wy * rx
        Ldx, Ldy, Ldz = -(vx + rdx), -(vy + rdy), -(vz + rdz)
        ul = ux * Ldx + uy * Ldy + uz * Ldz
        udx = (Ldx - ux * ul) / ln
        udy = (Ldy - uy * ul) / ln
        udz = (Ldz - uz * ul) / ln
        mdx = (rdy * uz - rdz * uy) + (ry * udz - rz * udy)
        mdy = (rdz * ux - rdx * uz) + (rz * udx - rx * udz)
        mdz = (rdx * uy - rdy * ux) + (rx * udy - ry * udx)
        out[0, i], out[1, i], out[2, i] = rx, ry, rz
        out[3, i], out[4, i], out[5, i] = Lx, Ly, Lz
        out[6, i] = ln
        out[7, i], out[8, i], out[9, i] = ux, uy, uz
        out[10, i], out[11, i], out[12, i] = mx, my, mz
        out[13, i] = -((ux * vx + uy * vy + uz * vz) + (mx * wx + my * wy + mz * wz))
        out[14, i] = (-((ux * ax + uy * ay + uz * az) + (mx * bx + my * by + mz * bz))
                      - ((udx * vx + udy * vy + udz * vz) + (mdx * wx + mdy * wy + mdz * wz)))
    return -1
