"""Compiled kernels of the model: rotations, wire geometry, and the LeafSystems' derivative
and output paths (see :mod:`cdpr_drake.kernels`).

Kernels that call one another live in one module: numba's disk cache notices a change to
a kernel's own file only, so a helper imported from another module could change under a
cached caller unseen (tests/test_kernels.py checks that no kernel module imports another).
"""

import math

import numpy as np
from numba import njit

__all__ = [
    "rotation_matrix", "roll_pitch_yaw", "wire_kinematics", "wire_forces",
    "rigid_body_rates", "drive_rates", "saturation", "servo_torque", "held_joint_reference",
    "aero_wrench",
]


@njit(cache=True, error_model="numpy", inline="always")
def _rotation(qw, qx, qy, qz):
    # ^W R_B of the quaternion normalised (2 / |q|^2 scales the quadratic form).
    s = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
    xx, yy, zz = s * qx * qx, s * qy * qy, s * qz * qz
    xy, xz, yz = s * qx * qy, s * qx * qz, s * qy * qz
    sx, sy, sz = s * qw * qx, s * qw * qy, s * qw * qz
    return (1.0 - (yy + zz), xy - sz, xz + sy,
            xy + sz, 1.0 - (xx + zz), yz - sx,
            xz - sy, yz + sx, 1.0 - (xx + yy))


@njit(cache=True, error_model="numpy")
def rotation_matrix(q, R):
    """^W R_B (3, 3) of the quaternion q (w, x, y, z), normalised, into ``R``."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotation(q[0], q[1], q[2], q[3])
    R[0, 0], R[0, 1], R[0, 2] = r00, r01, r02
    R[1, 0], R[1, 1], R[1, 2] = r10, r11, r12
    R[2, 0], R[2, 1], R[2, 2] = r20, r21, r22


@njit(cache=True, error_model="numpy")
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


@njit(cache=True, error_model="numpy")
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


@njit(cache=True, error_model="numpy")
def wire_forces(x, drive, wires, tensions, wrench, slack):
    """ElasticWires (Eq. 13-16): tensions, wrench J t and slack flags.

    x (13) aircraft state, drive (2m) [theta, theta_dot], wires (m, 10) constants
    (:data:`cdpr_drake.kernels.WIRE_CONSTANT_COLUMNS`). Writes tensions (m) [N], wrench (6)
    [force; moment about O'] world frame, slack (m) 1.0/0.0. J is not formed:
    l_dot_i = -u_i . (v + w x r_i) and J t = [sum f_i; sum r_i x f_i] with f_i = t_i u_i.

    Returns -1, or the index of the first wire whose unstretched length
    l0 = l0_ref - r theta is <= 0 (its outputs are then meaningless).
    """
    m = wires.shape[0]
    px, py, pz = x[0], x[1], x[2]
    vx, vy, vz, wx, wy, wz = x[7], x[8], x[9], x[10], x[11], x[12]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotation(x[3], x[4], x[5], x[6])
    fx_ = fy_ = fz_ = mx_ = my_ = mz_ = 0.0
    bad = -1
    for i in range(m):
        a0, a1, a2 = wires[i, 0], wires[i, 1], wires[i, 2]
        ea, damping, r = wires[i, 6], wires[i, 7], wires[i, 8]
        l0 = wires[i, 9] - r * drive[i]
        tensions[i] = 0.0
        slack[i] = 0.0
        if not l0 > 0.0:
            if bad < 0:
                bad = i
            continue
        rx = r00 * a0 + r01 * a1 + r02 * a2          # r_i = R P_i
        ry = r10 * a0 + r11 * a1 + r12 * a2
        rz = r20 * a0 + r21 * a1 + r22 * a2
        lx = wires[i, 3] - px - rx                   # L_i, attachment -> pulley
        ly = wires[i, 4] - py - ry
        lz = wires[i, 5] - pz - rz
        length = math.sqrt(lx * lx + ly * ly + lz * lz)
        stretch = length - l0
        if not stretch > 0.0:
            slack[i] = 1.0
            continue
        l_dot = -(lx * (vx + (wy * rz - wz * ry)) + ly * (vy + (wz * rx - wx * rz))
                  + lz * (vz + (wx * ry - wy * rx))) / length
        t = ea / l0 * stretch + damping * (l_dot + r * drive[m + i])
        if t < 0.0:
            t = 0.0
        tensions[i] = t
        k = t / length
        fx, fy, fz = lx * k, ly * k, lz * k          # f_i = t_i u_i
        fx_ += fx
        fy_ += fy
        fz_ += fz
        mx_ += ry * fz - rz * fy
        my_ += rz * fx - rx * fz
        mz_ += rx * fy - ry * fx
    wrench[0] = fx_
    wrench[1] = fy_
    wrench[2] = fz_
    wrench[3] = mx_
    wrench[4] = my_
    wrench[5] = mz_
    return bad


@njit(cache=True, error_model="numpy")
def rigid_body_rates(x, wire_wrench, aero_wrench, body, stabilization, out):
    """AircraftPlant (Newton-Euler about O', through the centre of gravity C): writes the
    13 state derivatives into ``out``.

    body (25): com c_B (3) [m], I_c in B (9, row-major) [kg m^2], I_c^-1 (9), 1/m [1/kg],
    gravity g in W (3) [m/s^2]. Wrenches [force; moment about O'] in W.

    Returns False (``out`` meaningless) when the quaternion is zero or not finite.
    """
    qw, qx, qy, qz = x[3], x[4], x[5], x[6]
    wx, wy, wz = x[10], x[11], x[12]
    fx = wire_wrench[0] + aero_wrench[0]
    fy = wire_wrench[1] + aero_wrench[1]
    fz = wire_wrench[2] + aero_wrench[2]
    mx = wire_wrench[3] + aero_wrench[3]
    my = wire_wrench[4] + aero_wrench[4]
    mz = wire_wrench[5] + aero_wrench[5]
    n2 = qw * qw + qx * qx + qy * qy + qz * qz
    if not (n2 > 0.0 and math.isfinite(n2)):
        return False
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotation(qw, qx, qy, qz)
    c0, c1, c2 = body[0], body[1], body[2]
    # r_c = R c_B; moment about C of the non-gravity loads m_c = m_o - r_c x f.
    rcx = r00 * c0 + r01 * c1 + r02 * c2
    rcy = r10 * c0 + r11 * c1 + r12 * c2
    rcz = r20 * c0 + r21 * c1 + r22 * c2
    mcx = mx - (rcy * fz - rcz * fy)
    mcy = my - (rcz * fx - rcx * fz)
    mcz = mz - (rcx * fy - rcy * fx)
    # Body frame: w_B = R^T w, h = I_c w_B, rhs = R^T m_c - w_B x h, alpha_B = I_c^-1 rhs.
    wbx = r00 * wx + r10 * wy + r20 * wz
    wby = r01 * wx + r11 * wy + r21 * wz
    wbz = r02 * wx + r12 * wy + r22 * wz
    hx = body[3] * wbx + body[4] * wby + body[5] * wbz
    hy = body[6] * wbx + body[7] * wby + body[8] * wbz
    hz = body[9] * wbx + body[10] * wby + body[11] * wbz
    bx = (r00 * mcx + r10 * mcy + r20 * mcz) - (wby * hz - wbz * hy)
    by = (r01 * mcx + r11 * mcy + r21 * mcz) - (wbz * hx - wbx * hz)
    bz = (r02 * mcx + r12 * mcy + r22 * mcz) - (wbx * hy - wby * hx)
    abx = body[12] * bx + body[13] * by + body[14] * bz
    aby = body[15] * bx + body[16] * by + body[17] * bz
    abz = body[18] * bx + body[19] * by + body[20] * bz
    ax = r00 * abx + r01 * aby + r02 * abz
    ay = r10 * abx + r11 * aby + r12 * abz
    az = r20 * abx + r21 * aby + r22 * abz
    # a_O = f / m + g - alpha x r_c - w x (w x r_c).
    inv_m = body[21]
    ux = wy * rcz - wz * rcy
    uy = wz * rcx - wx * rcz
    uz = wx * rcy - wy * rcx
    k = stabilization * (1.0 - n2)
    out[0] = x[7]
    out[1] = x[8]
    out[2] = x[9]
    # q_dot = 1/2 (0, w) (x) q + lambda (1 - |q|^2) q
    out[3] = 0.5 * (-wx * qx - wy * qy - wz * qz) + k * qw
    out[4] = 0.5 * (qw * wx + wy * qz - wz * qy) + k * qx
    out[5] = 0.5 * (qw * wy + wz * qx - wx * qz) + k * qy
    out[6] = 0.5 * (qw * wz + wx * qy - wy * qx) + k * qz
    out[7] = fx * inv_m + body[22] - (ay * rcz - az * rcy) - (wy * uz - wz * uy)
    out[8] = fy * inv_m + body[23] - (az * rcx - ax * rcz) - (wz * ux - wx * uz)
    out[9] = fz * inv_m + body[24] - (ax * rcy - ay * rcx) - (wx * uy - wy * ux)
    out[10] = ax
    out[11] = ay
    out[12] = az
    return True


@njit(cache=True, error_model="numpy")
def drive_rates(x, torque, tension, drives, out):
    """DriveUnits (Eq. 12): ``out`` (3m) = [theta_dot, (tau_sat - c theta_dot - r t) / a,
    saturated (1.0 where the command is outside [tau_min, tau_max], else 0.0)].

    x (3m) [theta, theta_dot, saturated time]; drives (m, 5): tau_min, tau_max [N m],
    c [N m s], r [m/rad], 1/a [1/(kg m^2)].
    """
    m = drives.shape[0]
    for i in range(m):
        u = torque[i]
        lo, hi = drives[i, 0], drives[i, 1]
        saturated = 0.0
        if u < lo:
            u, saturated = lo, 1.0
        elif u > hi:
            u, saturated = hi, 1.0
        theta_dot = x[m + i]
        out[i] = theta_dot
        out[m + i] = (u - drives[i, 2] * theta_dot - drives[i, 3] * tension[i]) * drives[i, 4]
        out[2 * m + i] = saturated


@njit(cache=True, error_model="numpy")
def saturation(torque, drives, applied, flags):
    """DriveUnits' logging outputs: ``applied`` = torque clipped to [tau_min, tau_max],
    ``flags`` = 1.0 where it was outside, else 0.0 (drives: kernels.drive_rates' layout)."""
    for i in range(drives.shape[0]):
        u, lo, hi = torque[i], drives[i, 0], drives[i, 1]
        flags[i] = 1.0 if (u < lo or u > hi) else 0.0
        applied[i] = lo if u < lo else (hi if u > hi else u)


@njit(cache=True, error_model="numpy")
def servo_torque(reference, drive, tension, servo, feedforward, out):
    """Eq. 17: ``out`` (m) = Kp (theta_d - theta) + Kd (theta_dot_d - theta_dot)
    [+ A theta_ddot_d + C theta_dot_d + r T_d if feedforward].

    reference (3m) [theta_d, theta_dot_d, theta_ddot_d], drive (2m), tension (m) [N] (read
    only with feedforward), servo (m, 5): kp, kd, a, c, r.
    """
    m = servo.shape[0]
    for i in range(m):
        td, tdd = reference[i], reference[m + i]
        tau = servo[i, 0] * (td - drive[i]) + servo[i, 1] * (tdd - drive[m + i])
        if feedforward:
            tau = (tau + servo[i, 2] * reference[2 * m + i] + servo[i, 3] * tdd
                   + servo[i, 4] * tension[i])
        out[i] = tau


@njit(cache=True, error_model="numpy")
def held_joint_reference(held, tau, tension, wires, out, lengths):
    """JointSpaceReference with a period: the second-order Taylor hold of the sampled wire
    kinematics ``held`` (3m + 1) = [l, l_dot, l_ddot, t_k] at tau = t - t_k, pre-stretched
    by the live tension (Eq. 16). wires (m, 3): EA [N], r [m/rad], l0_ref [m]. Writes
    ``out`` (3m) = [theta_d, theta_dot_d, theta_ddot_d] and ``lengths`` (m) = l_d."""
    m = wires.shape[0]
    half_tau = 0.5 * tau
    for i in range(m):
        ld, ldd = held[m + i], held[2 * m + i]
        length = held[i] + tau * (ld + half_tau * ldd)
        rate = ld + tau * ldd
        ea, r = wires[i, 0], wires[i, 1]
        scale = ea / (ea + tension[i])
        out[i] = (wires[i, 2] - length * scale) / r
        out[m + i] = -rate * scale / r
        out[2 * m + i] = -ldd * scale / r
        lengths[i] = length


@njit(cache=True, error_model="numpy")
def _interp3(x, xp, table):
    # Piecewise-linear (CL, CD, Cm) at x; end values held outside [xp[0], xp[-1]].
    n = xp.shape[0]
    if x <= xp[0]:
        return table[0, 0], table[1, 0], table[2, 0]
    if x >= xp[n - 1]:
        return table[0, n - 1], table[1, n - 1], table[2, n - 1]
    k = np.searchsorted(xp, x, side="right") - 1
    if k > n - 2:
        k = n - 2
    t = (x - xp[k]) / (xp[k + 1] - xp[k])
    return (table[0, k] + (table[0, k + 1] - table[0, k]) * t,
            table[1, k] + (table[1, k + 1] - table[1, k]) * t,
            table[2, k] + (table[2, k + 1] - table[2, k]) * t)


@njit(cache=True, error_model="numpy")
def aero_wrench(x, gust, params, alpha_table, coefficient_table, min_airspeed, out):
    """WindLoad's quasi-steady model (:func:`cdpr_drake.aero.aero_wrench`): the wrench
    [F (3); M about O' (3)] in W on the model at aircraft state x (13), world gust (3).

    params (19): free stream (3) [m/s], air density, area, chord, span, reference point in
    B (3), cy_beta, cl_beta, cn_beta, cm_q, cl_p, cn_r, 0, 0, 0 (padding).
    alpha_table (n) [rad]; coefficient_table (3, n) rows CL, CD, Cm.
    """
    qw, qx, qy, qz = x[3], x[4], x[5], x[6]
    vox, voy, voz = x[7], x[8], x[9]
    wx, wy, wz = x[10], x[11], x[12]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotation(qw, qx, qy, qz)
    ax, ay, az = params[7], params[8], params[9]
    rx = r00 * ax + r01 * ay + r02 * az
    ry = r10 * ax + r11 * ay + r12 * az
    rz = r20 * ax + r21 * ay + r22 * az
    fx, fy, fz = params[0] + gust[0], params[1] + gust[1], params[2] + gust[2]
    ux = fx - (vox + wy * rz - wz * ry)
    uy = fy - (voy + wz * rx - wx * rz)
    uz = fz - (voz + wx * ry - wy * rx)
    vx = r00 * ux + r10 * uy + r20 * uz
    vy = r01 * ux + r11 * uy + r21 * uz
    vz = r02 * ux + r12 * uy + r22 * uz
    h2 = vx * vx + vz * vz
    v2 = h2 + vy * vy
    if v2 <= min_airspeed * min_airspeed:
        for i in range(6):
            out[i] = 0.0
        return
    speed = math.sqrt(v2)
    alpha = math.atan2(vz, -vx)
    if h2 > 0.0:
        h = math.sqrt(h2)
        lx, lz = vz / h, -vx / h
    else:
        h = 0.0
        lx, lz = 0.0, 1.0
    beta_s = math.atan2(vy, h)
    wbx = r00 * wx + r10 * wy + r20 * wz
    wby = r01 * wx + r11 * wy + r21 * wz
    wbz = r02 * wx + r12 * wy + r22 * wz
    CL, CD, Cm = _interp3(alpha, alpha_table, coefficient_table)
    c, b = params[5], params[6]
    inv2v = 0.5 / speed
    Cm = Cm + params[13] * (-wby) * c * inv2v
    CY = params[10] * beta_s
    Cl = params[11] * beta_s + params[14] * wbx * b * inv2v
    Cn = params[12] * beta_s + params[15] * (-wbz) * b * inv2v
    qS = 0.5 * params[3] * v2 * params[4]
    dx, dy, dz = vx / speed, vy / speed, vz / speed
    ex, ey, ez = -lz * dy, lz * dx - lx * dz, lx * dy
    Fbx = qS * (CD * dx + CL * lx + CY * ex)
    Fby = qS * (CD * dy + CY * ey)
    Fbz = qS * (CD * dz + CL * lz + CY * ez)
    Mbx = qS * b * Cl
    Mby = -qS * c * Cm
    Mbz = -qS * b * Cn
    Fx = r00 * Fbx + r01 * Fby + r02 * Fbz
    Fy = r10 * Fbx + r11 * Fby + r12 * Fbz
    Fz = r20 * Fbx + r21 * Fby + r22 * Fbz
    out[0] = Fx
    out[1] = Fy
    out[2] = Fz
    out[3] = r00 * Mbx + r01 * Mby + r02 * Mbz + (ry * Fz - rz * Fy)
    out[4] = r10 * Mbx + r11 * Mby + r12 * Mbz + (rz * Fx - rx * Fz)
    out[5] = r20 * Mbx + r21 * Mby + r22 * Mbz + (rx * Fy - ry * Fx)
