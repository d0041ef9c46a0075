"""Every formula of the model, written once, as plain scalar Python.

Each function here is the one statement of a law of ``docs/model.md`` (the section is named in its
docstring). It is written on scalars and small arrays with loops, so that the same source runs

* compiled by numba for ``float`` (:func:`cdpr_drake.model.scalars.compiled`, ``njit(cache=True)``):
  what the blocks' float instantiations, the tension library and the batch analysis call;
* as it is, uncompiled, for ``AutoDiffXd`` (and ``Expression`` where the formula has no branch):
  what the other scalar instantiations of the blocks call.

Rules that keep one source valid for both: maths through ``np.sqrt``, ``np.arctan2``,
``np.sin``, ``np.cos`` (numba compiles them, pydrake's scalar types implement them); no ``math`` functions and no numpy array
operations on the values; outputs written into arrays the caller allocates (float64 or
``dtype=object``); comparisons only where the formula branches (they decide on the value of an
AutoDiffXd). An Expression cannot branch: the blocks that convert to Expression (plant, drives,
servos) use branch-free formulas, except :func:`saturate`, which builds the if-then-else for it,
and the plant's roll-pitch-yaw output, for which the plant uses Drake's own RollPitchYaw.
Every helper is ``register_jitable``: plain Python when called from Python, compiled inline when
called from a compiled formula. All formulas and the compiled loops that call them live in this one
module: numba's disk cache notices a change only in a compiled function's own file. The one other
module whose compiled functions call these, :mod:`cdpr_drake.model.numerics`, has its cache
stamped with this file too (:data:`cdpr_drake.model.scalars.COMPILED_TOGETHER`).

Conventions (docs/model.md §1): SI units; world frame W with z up; body frame B with origin O';
rotations ``R = ^W R_B`` passed as 9-tuples ``(r00, r01, r02, r10, ..., r22)`` between helpers and as
(3, 3) arrays at the public formulas; quaternions (w, x, y, z), normalised inside; wrenches
``[force (3); moment about O' (3)]`` in world coordinates; the aircraft state (13)
``[p_WO, q_WB, v_WO, w_WB]`` with the true angular velocity in world.
"""

import numpy as np
from numba import njit, prange
from numba.extending import overload, register_jitable
from pydrake.math import max as symbolic_max, min as symbolic_min
from pydrake.symbolic import Expression, if_then_else

__all__ = [
    # rotations (§1)
    "quaternion_rotation", "rotate", "rotate_transposed", "cross", "matrix_tuple",
    "skew", "rotation_matrix", "roll_pitch_yaw", "rpy_rotation",
    # wires (§3, §6)
    "WIRE_GEOMETRY_ROWS", "WIRE_KINEMATICS_ROWS", "ROWS_R", "ROWS_L", "ROW_LENGTH", "ROWS_U",
    "ROWS_J", "ROW_LENGTH_RATE", "ROW_LENGTH_ACCELERATION", "ROWS_J_DOT", "wire_vector",
    "wire_kinematics",
    "wire_lengths", "wire_tension", "wire_forces", "unstretched_length",
    # rigid body (§4) and the Eq. 19 wrenches (§9.3)
    "body_accelerations", "rigid_body_rates", "gravity_wrench", "inertial_wrench",
    "feedforward_wrench",
    # drives (§5) and control (§9)
    "saturate", "drive_rates", "applied_torque", "joint_angles", "joint_reference",
    "held_joint_reference", "servo_torque", "tension_bounds",
    # stiffness (§7)
    "add_wire_stiffness", "stiffness_matrix", "diagonal_stiffness", "stiffness_objective",
    # aerodynamics (§10)
    "AERO_PARAMETERS", "air_data", "interpolation_segment", "interpolate_rows",
    "interpolate_coefficients", "aero_wrench",
    # measuring the load from the wire tensions (§14)
    "strain_gauge_sample", "encoder_sample", "accelerometer_reading",
    "acceleration_from_reading", "reconstructed_wire_lengths",
    "rotation_exp", "rotation_log", "rotation_quaternion", "FK_NOT_CONVERGED", "FK_SINGULAR",
    "cholesky_factor", "cholesky_solve",
    "forward_kinematics_least_squares", "filtered_motion_difference", "aero_load_estimate",
    # loops over poses (cdpr_drake.model.batch)
    "wire_geometry_of_poses", "diagonal_stiffness_of_poses", "stiffness_matrix_of_poses",
    "gravity_wrench_of_poses", "rotations_of_quaternions", "rotations_of_rpy",
    "rotation_defects_of_poses",
]


# --------------------------------------------------------------------------------------------
# Rotations and vectors (docs/model.md §1).
# --------------------------------------------------------------------------------------------


@register_jitable
def quaternion_rotation(qw, qx, qy, qz):
    """``^W R_B`` of the quaternion (w, x, y, z) normalised, as a row-major 9-tuple.

    ``2 / |q|^2`` scales the quadratic form, so any non-zero ``|q|`` gives a proper rotation.
    """
    s = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
    xx, yy, zz = s * qx * qx, s * qy * qy, s * qz * qz
    xy, xz, yz = s * qx * qy, s * qx * qz, s * qy * qz
    sx, sy, sz = s * qw * qx, s * qw * qy, s * qw * qz
    return (1.0 - (yy + zz), xy - sz, xz + sy,
            xy + sz, 1.0 - (xx + zz), yz - sx,
            xz - sy, yz + sx, 1.0 - (xx + yy))


@register_jitable
def rotate(R, x, y, z):
    """``R v`` for a 9-tuple R and v = (x, y, z)."""
    return (R[0] * x + R[1] * y + R[2] * z,
            R[3] * x + R[4] * y + R[5] * z,
            R[6] * x + R[7] * y + R[8] * z)


@register_jitable
def rotate_transposed(R, x, y, z):
    """``R^T v`` for a 9-tuple R and v = (x, y, z)."""
    return (R[0] * x + R[3] * y + R[6] * z,
            R[1] * x + R[4] * y + R[7] * z,
            R[2] * x + R[5] * y + R[8] * z)


@register_jitable
def cross(ax, ay, az, bx, by, bz):
    """``a x b``."""
    return (ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx)


@register_jitable
def matrix_tuple(R):
    """The (3, 3) array R as the row-major 9-tuple the helpers take."""
    return (R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2], R[2, 0], R[2, 1], R[2, 2])


@register_jitable
def rotation_matrix(q, out):
    """``^W R_B`` (3, 3) of the quaternion q (w, x, y, z), normalised, into ``out``."""
    R = quaternion_rotation(q[0], q[1], q[2], q[3])
    for i in range(3):
        for j in range(3):
            out[i, j] = R[3 * i + j]


@register_jitable
def _wrap_angle(a):
    if a > np.pi:
        return a - 2.0 * np.pi
    if a < -np.pi:
        return a + 2.0 * np.pi
    return a


@register_jitable
def roll_pitch_yaw(q, out):
    """Roll, pitch, yaw [rad] of the quaternion q (w, x, y, z), normalised here, into ``out``:
    R = Rz(yaw) Ry(pitch) Rx(roll), the paper's Eq. 1 (docs/model.md §1).

    Drake's RollPitchYaw(Quaternion) algorithm (P. Mitiguy, 2016): pitch = atan2(-R20,
    sqrt((R22^2 + R21^2 + R10^2 + R00^2) / 2)) from the rotation matrix, accurate near pitch =
    +-pi/2; roll and yaw from the half-angle sums atan2(e1 + e3, e0 - e2) and
    atan2(e3 - e1, e0 + e2), each taken as 0 where both its arguments are within machine epsilon
    of zero; roll and yaw wrapped into [-pi, pi]. Branches: float and AutoDiffXd only.
    """
    n = np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    e0, e1, e2, e3 = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    R = quaternion_rotation(e0, e1, e2, e3)
    pitch = np.arctan2(-R[6], np.sqrt((R[8] * R[8] + R[7] * R[7] + R[3] * R[3] + R[0] * R[0])
                                      / 2.0))
    eps = 2.220446049250313e-16
    ya, xa = e1 + e3, e0 - e2
    yb, xb = e3 - e1, e0 + e2
    za = 0.0 * ya if (abs(ya) <= eps and abs(xa) <= eps) else np.arctan2(ya, xa)
    zb = 0.0 * yb if (abs(yb) <= eps and abs(xb) <= eps) else np.arctan2(yb, xb)
    out[0] = _wrap_angle(za - zb)
    out[1] = pitch
    out[2] = _wrap_angle(za + zb)


@register_jitable
def rpy_rotation(roll, pitch, yaw):
    """R = Rz(yaw) Ry(pitch) Rx(roll) (Eq. 1, docs/model.md §1) as a row-major 9-tuple."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
            sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
            -sp, cp * sr, cp * cr)


# --------------------------------------------------------------------------------------------
# Wire geometry and kinematics (docs/model.md §3).
# --------------------------------------------------------------------------------------------

#: Rows of :func:`wire_kinematics`' output without the rates: r_i (3), L_i (3), l_i, u_i (3),
#: r_i x u_i (3); the last six rows are the columns of the structure matrix J.
WIRE_GEOMETRY_ROWS = 13
#: ... and with them: l_dot_i, l_ddot_i, u_dot_i (3), (r_i x u_i)_dot (3).
WIRE_KINEMATICS_ROWS = 21
#: Where each quantity sits in those rows (column i per wire), for the callers that read them.
ROWS_R, ROWS_L, ROW_LENGTH, ROWS_U = slice(0, 3), slice(3, 6), 6, slice(7, 10)
ROWS_J = slice(7, 13)
ROW_LENGTH_RATE, ROW_LENGTH_ACCELERATION, ROWS_J_DOT = 13, 14, slice(15, 21)


@register_jitable
def wire_vector(R, px, py, pz, ax, ay, az, bx, by, bz):
    """Wire i at pose (p, R): ``r = R P`` (attachment P in B) and ``L = B - p - r`` (pulley exit B
    in W), the vector from the attachment to the pulley; returns (rx, ry, rz, Lx, Ly, Lz, l)."""
    rx, ry, rz = rotate(R, ax, ay, az)
    lx = bx - px - rx
    ly = by - py - ry
    lz = bz - pz - rz
    return rx, ry, rz, lx, ly, lz, np.sqrt(lx * lx + ly * ly + lz * lz)


@register_jitable
def wire_kinematics(p, R, V, A, attachments, pulleys, out):
    """Wire geometry, structure matrix and length rates at one pose (docs/model.md §3).

    p (3) position of O' [m], R (3, 3) ``^W R_B`` (orthonormal), V (6) = [v_WO; w_WB] and
    A (6) = [a_WO; alpha_WB] (world, true angular velocity), attachments (m, 3) P_i in B,
    pulleys (m, 3) B_i in W. Writes, column i per wire, the rows of ``out``:
    r_i = R P_i (3), L_i = B_i - p - r_i (3), l_i = |L_i|, u_i = L_i / l_i (3), r_i x u_i (3)
    (J = [u_i; r_i x u_i], the wires' wrench on the body about O' is J t), and when ``out`` has
    :data:`WIRE_KINEMATICS_ROWS` rows also l_dot_i = -J_i . V, l_ddot_i = -J_i . A - J_dot_i . V,
    u_dot_i = (L_dot - u (u . L_dot)) / l with L_dot = -(v + w x r), and
    (r_i x u_i)_dot = (w x r) x u + r x u_dot (the columns of J_dot).

    Returns -1, or the index of the first wire of zero (or NaN) length (its attachment on its
    pulley: u is undefined and the columns from it on are not written).
    """
    m = attachments.shape[0]
    rates = out.shape[0] >= WIRE_KINEMATICS_ROWS
    Rt = matrix_tuple(R)
    vx, vy, vz, wx, wy, wz = V[0], V[1], V[2], V[3], V[4], V[5]
    for i in range(m):
        rx, ry, rz, lx, ly, lz, length = wire_vector(
            Rt, p[0], p[1], p[2], attachments[i, 0], attachments[i, 1], attachments[i, 2],
            pulleys[i, 0], pulleys[i, 1], pulleys[i, 2])
        if not length > 0.0:
            return i
        ux, uy, uz = lx / length, ly / length, lz / length
        mx, my, mz = cross(rx, ry, rz, ux, uy, uz)
        out[0, i], out[1, i], out[2, i] = rx, ry, rz
        out[3, i], out[4, i], out[5, i] = lx, ly, lz
        out[6, i] = length
        out[7, i], out[8, i], out[9, i] = ux, uy, uz
        out[10, i], out[11, i], out[12, i] = mx, my, mz
        if rates:
            rdx, rdy, rdz = cross(wx, wy, wz, rx, ry, rz)
            ldx, ldy, ldz = -(vx + rdx), -(vy + rdy), -(vz + rdz)
            along = ux * ldx + uy * ldy + uz * ldz
            udx = (ldx - ux * along) / length
            udy = (ldy - uy * along) / length
            udz = (ldz - uz * along) / length
            ax_, ay_, az_ = cross(rdx, rdy, rdz, ux, uy, uz)
            bx_, by_, bz_ = cross(rx, ry, rz, udx, udy, udz)
            mdx, mdy, mdz = ax_ + bx_, ay_ + by_, az_ + bz_
            out[13, i] = -((ux * vx + uy * vy + uz * vz) + (mx * wx + my * wy + mz * wz))
            out[14, i] = (-((ux * A[0] + uy * A[1] + uz * A[2])
                            + (mx * A[3] + my * A[4] + mz * A[5]))
                          - ((udx * vx + udy * vy + udz * vz) + (mdx * wx + mdy * wy + mdz * wz)))
            out[15, i], out[16, i], out[17, i] = udx, udy, udz
            out[18, i], out[19, i], out[20, i] = mdx, mdy, mdz
    return -1


# --------------------------------------------------------------------------------------------
# Elastic wires (docs/model.md §6).
# --------------------------------------------------------------------------------------------


@register_jitable
def wire_lengths(x, wires, out):
    """Geometric wire lengths l_i (m) [m] at the aircraft state x (13) into ``out``; wires
    (m, >= 6): attachment P_i in B, pulley B_i in W. Returns -1, or the index of the first wire
    whose length is not > 0 (zero: the attachment is on its pulley; NaN: a non-finite state)."""
    R = quaternion_rotation(x[3], x[4], x[5], x[6])
    bad = -1
    for i in range(wires.shape[0]):
        length = wire_vector(R, x[0], x[1], x[2], wires[i, 0], wires[i, 1], wires[i, 2],
                             wires[i, 3], wires[i, 4], wires[i, 5])[6]
        out[i] = length
        if bad < 0 and not length > 0.0:
            bad = i
    return bad


@register_jitable
def wire_tension(stretch, stretch_rate, l0, ea, damping):
    """Eq. 13-16: ``t = EA / l0 (l - l0) + d (l_dot - l0_dot)`` [N] for a taut wire
    (``stretch = l - l0 > 0``), clipped at 0 (a wire cannot push); 0 when slack."""
    if not stretch > 0.0:
        return 0.0 * stretch
    t = ea / l0 * stretch + damping * stretch_rate
    if t < 0.0:
        return 0.0 * t
    return t


@register_jitable
def wire_forces(x, drive, wires, tensions, wrench, slack, lengths):
    """ElasticWires: the tensions, their wrench ``J t``, the slack flags and the geometric
    lengths (docs/model.md §6).

    x (13) aircraft state, drive (2m) [theta, theta_dot] [rad, rad/s], wires (m, 10) constants
    per wire: attachment P_i in B (3) [m], pulley B_i in W (3) [m], EA [N], damping [N s/m],
    r [m/rad], l0_ref [m]. The unstretched length is ``l0 = l0_ref - r theta`` and its rate
    ``-r theta_dot``; ``l_dot = -u . (v + w x r_i)``. Writes tensions (m) [N], wrench (6)
    [sum t_i u_i; sum r_i x t_i u_i] (world, about O'), slack (m), 1.0 where l <= l0, and
    lengths (m) l [m], as :func:`wire_lengths` computes them.

    Returns -1, or the index of the first wire whose l0 <= 0 (its tension and slack are then
    zero).
    """
    m = wires.shape[0]
    R = quaternion_rotation(x[3], x[4], x[5], x[6])
    vx, vy, vz, wx, wy, wz = x[7], x[8], x[9], x[10], x[11], x[12]
    fx = fy = fz = mx = my = mz = 0.0 * x[0]
    bad = -1
    for i in range(m):
        rx, ry, rz, lx, ly, lz, length = wire_vector(
            R, x[0], x[1], x[2], wires[i, 0], wires[i, 1], wires[i, 2],
            wires[i, 3], wires[i, 4], wires[i, 5])
        lengths[i] = length
        r = wires[i, 8]
        l0 = wires[i, 9] - r * drive[i]
        tensions[i] = 0.0 * l0
        slack[i] = 0.0
        if not l0 > 0.0:
            if bad < 0:
                bad = i
            continue
        cx, cy, cz = cross(wx, wy, wz, rx, ry, rz)
        l_dot = -(lx * (vx + cx) + ly * (vy + cy) + lz * (vz + cz)) / length
        stretch = length - l0
        if not stretch > 0.0:
            slack[i] = 1.0
            continue
        t = wire_tension(stretch, l_dot + r * drive[m + i], l0, wires[i, 6], wires[i, 7])
        tensions[i] = t
        k = t / length
        ex, ey, ez = lx * k, ly * k, lz * k
        fx, fy, fz = fx + ex, fy + ey, fz + ez
        qx, qy, qz = cross(rx, ry, rz, ex, ey, ez)
        mx, my, mz = mx + qx, my + qy, mz + qz
    wrench[0], wrench[1], wrench[2] = fx, fy, fz
    wrench[3], wrench[4], wrench[5] = mx, my, mz
    return bad


# --------------------------------------------------------------------------------------------
# The rigid body (docs/model.md §4) and the wrenches of Eq. 19 (§9.3).
# --------------------------------------------------------------------------------------------
#
# ``body`` (25): com c_B (3) [m], I_c in B about C (9, row-major) [kg m^2], I_c^-1 (9),
# 1/m [1/kg], gravity g in W (3) [m/s^2].  ``inertia`` (16): m [kg], com c_B (3) [m], I_o in B
# about O' (9, row-major) [kg m^2], gravity g in W (3) [m/s^2].


@register_jitable
def body_accelerations(R, wx, wy, wz, fx, fy, fz, mx, my, mz, body):
    """Newton-Euler about O' solved through the centre of gravity C (docs/model.md §4):
    ``(a_O (3), alpha (3))`` in W of the body under the non-gravity wrench [f; m_O] (world, about
    O'), gravity added here. With r_c = R c_B: a_C = f / m + g;
    I_c alpha_B + w_B x (I_c w_B) = R^T (m_O - r_c x f) in body axes;
    a_O = a_C - alpha x r_c - w x (w x r_c)."""
    rcx, rcy, rcz = rotate(R, body[0], body[1], body[2])
    kx, ky, kz = cross(rcx, rcy, rcz, fx, fy, fz)
    mcx, mcy, mcz = mx - kx, my - ky, mz - kz
    wbx, wby, wbz = rotate_transposed(R, wx, wy, wz)
    hx = body[3] * wbx + body[4] * wby + body[5] * wbz
    hy = body[6] * wbx + body[7] * wby + body[8] * wbz
    hz = body[9] * wbx + body[10] * wby + body[11] * wbz
    gx, gy, gz = cross(wbx, wby, wbz, hx, hy, hz)
    nx, ny, nz = rotate_transposed(R, mcx, mcy, mcz)
    bx, by, bz = nx - gx, ny - gy, nz - gz
    abx = body[12] * bx + body[13] * by + body[14] * bz
    aby = body[15] * bx + body[16] * by + body[17] * bz
    abz = body[18] * bx + body[19] * by + body[20] * bz
    ax, ay, az = rotate(R, abx, aby, abz)
    inv_m = body[21]
    ux, uy, uz = cross(wx, wy, wz, rcx, rcy, rcz)
    vx, vy, vz = cross(wx, wy, wz, ux, uy, uz)
    sx, sy, sz = cross(ax, ay, az, rcx, rcy, rcz)
    return (fx * inv_m + body[22] - sx - vx, fy * inv_m + body[23] - sy - vy,
            fz * inv_m + body[24] - sz - vz, ax, ay, az)


@register_jitable
def rigid_body_rates(x, wire_wrench, aero_wrench, body, stabilization, out):
    """AircraftPlant: the 13 state derivatives of x under the wires' and the air's wrenches
    (docs/model.md §4), into ``out``: [v_WO, q_dot, a_O, alpha] with
    ``q_dot = 1/2 (0, w) (x) q + lambda (1 - |q|^2) q``; the rotation is that of q / |q|.

    Returns |q|^2 (branch-free, so Expression runs it too: the caller checks that it is > 0 and
    finite).
    """
    qw, qx, qy, qz = x[3], x[4], x[5], x[6]
    wx, wy, wz = x[10], x[11], x[12]
    n2 = qw * qw + qx * qx + qy * qy + qz * qz
    R = quaternion_rotation(qw, qx, qy, qz)
    a = body_accelerations(R, wx, wy, wz,
                           wire_wrench[0] + aero_wrench[0], wire_wrench[1] + aero_wrench[1],
                           wire_wrench[2] + aero_wrench[2], wire_wrench[3] + aero_wrench[3],
                           wire_wrench[4] + aero_wrench[4], wire_wrench[5] + aero_wrench[5], body)
    k = stabilization * (1.0 - n2)
    out[0], out[1], out[2] = x[7], x[8], x[9]
    out[3] = 0.5 * (-wx * qx - wy * qy - wz * qz) + k * qw
    out[4] = 0.5 * (qw * wx + wy * qz - wz * qy) + k * qx
    out[5] = 0.5 * (qw * wy + wz * qx - wx * qz) + k * qy
    out[6] = 0.5 * (qw * wz + wx * qy - wy * qx) + k * qz
    for j in range(6):
        out[7 + j] = a[j]
    return n2


@register_jitable
def gravity_wrench(R, inertia, out):
    """The weight as a wrench about O' (world): ``[m g; (R c_B) x m g]`` into ``out`` (6)."""
    m = inertia[0]
    fx, fy, fz = m * inertia[13], m * inertia[14], m * inertia[15]
    cx, cy, cz = rotate(R, inertia[1], inertia[2], inertia[3])
    out[0], out[1], out[2] = fx, fy, fz
    out[3], out[4], out[5] = cross(cx, cy, cz, fx, fy, fz)


@register_jitable
def inertial_wrench(R, V, A, inertia, out):
    """``M(R) A + bias(R, V)`` into ``out`` (6): the wrench about O' (world) that gives the body
    the spatial acceleration A = [a_O; alpha] at spatial velocity V = [v_O; w] (docs/model.md
    §4): force ``m (a_O + alpha x c + w x (w x c))``, moment ``m c x a_O + I_O alpha +
    w x (I_O w)``, with c = R c_B and I_O = R I_o R^T."""
    m = inertia[0]
    wx, wy, wz = V[3], V[4], V[5]
    cx, cy, cz = rotate(R, inertia[1], inertia[2], inertia[3])
    # I_O v = R (I_o (R^T v)), for w and for alpha.
    wbx, wby, wbz = rotate_transposed(R, wx, wy, wz)
    iwx, iwy, iwz = rotate(R, inertia[4] * wbx + inertia[5] * wby + inertia[6] * wbz,
                           inertia[7] * wbx + inertia[8] * wby + inertia[9] * wbz,
                           inertia[10] * wbx + inertia[11] * wby + inertia[12] * wbz)
    abx, aby, abz = rotate_transposed(R, A[3], A[4], A[5])
    iax, iay, iaz = rotate(R, inertia[4] * abx + inertia[5] * aby + inertia[6] * abz,
                           inertia[7] * abx + inertia[8] * aby + inertia[9] * abz,
                           inertia[10] * abx + inertia[11] * aby + inertia[12] * abz)
    acx, acy, acz = cross(A[3], A[4], A[5], cx, cy, cz)
    ux, uy, uz = cross(wx, wy, wz, cx, cy, cz)
    wwx, wwy, wwz = cross(wx, wy, wz, ux, uy, uz)
    cax, cay, caz = cross(cx, cy, cz, A[0], A[1], A[2])
    gx, gy, gz = cross(wx, wy, wz, iwx, iwy, iwz)
    out[0] = m * (A[0] + acx + wwx)
    out[1] = m * (A[1] + acy + wwy)
    out[2] = m * (A[2] + acz + wwz)
    out[3] = m * cax + iax + gx
    out[4] = m * cay + iay + gy
    out[5] = m * caz + iaz + gz


@register_jitable
def feedforward_wrench(R, V, A, inertia, out):
    """F of Eq. 19 in the convention J T + F = 0 (docs/model.md §9.3): the weight minus the
    inertial wrench, ``W_g - (M A + N(V) V)``, into ``out`` (6); the wind is not in it."""
    Rt = matrix_tuple(R)
    gravity_wrench(Rt, inertia, out)
    g0, g1, g2, g3, g4, g5 = out[0], out[1], out[2], out[3], out[4], out[5]
    inertial_wrench(Rt, V, A, inertia, out)
    out[0], out[1], out[2] = g0 - out[0], g1 - out[1], g2 - out[2]
    out[3], out[4], out[5] = g3 - out[3], g4 - out[4], g5 - out[5]


# --------------------------------------------------------------------------------------------
# Drives (docs/model.md §5), tension bounds (§8.1), reference and control (§9).
# --------------------------------------------------------------------------------------------
#
# ``drives`` (m, 5): tau_min, tau_max [N m], c [N m s], r [m/rad], 1/a [1/(kg m^2)].


@register_jitable
def _clip(u, lo, hi):
    if u < lo:
        return lo + 0.0 * u, 1.0
    if u > hi:
        return hi + 0.0 * u, 1.0
    return u, 0.0


def saturate(u, lo, hi):
    """``(clip(u, lo, hi), 1.0 if u was outside [lo, hi] else 0.0)``.

    An Expression cannot branch: for it the clip is symbolic min/max and the flag an
    if-then-else (the compiled and AutoDiffXd code branch on the value).
    """
    if isinstance(u, Expression):
        flag = if_then_else(u < lo, Expression(1.0),
                            if_then_else(u > hi, Expression(1.0), Expression(0.0)))
        return symbolic_min(symbolic_max(u, lo), hi), flag
    return _clip(u, lo, hi)


@overload(saturate, jit_options={"error_model": "numpy"})
def _saturate_compiled(u, lo, hi):
    return lambda u, lo, hi: _clip(u, lo, hi)


@register_jitable
def drive_rates(x, torque, tension, drives, out):
    """DriveUnits, Eq. 12 ``a theta_dd + c theta_d + r t = tau_sat`` (docs/model.md §5):
    ``out`` (3m) = [theta_dot, (tau_sat - c theta_dot - r t) / a, saturated (0/1)] from the
    state x (3m) [theta, theta_dot, saturated time], the commanded torque (m) [N m] and the
    wire tension (m) [N]."""
    m = drives.shape[0]
    for i in range(m):
        u, flag = saturate(torque[i], drives[i, 0], drives[i, 1])
        theta_dot = x[m + i]
        out[i] = theta_dot
        out[m + i] = (u - drives[i, 2] * theta_dot - drives[i, 3] * tension[i]) * drives[i, 4]
        out[2 * m + i] = flag


@register_jitable
def applied_torque(torque, drives, applied, flags):
    """The drives' applied (saturated) torque (m) [N m] and saturation flags (m) (§5)."""
    for i in range(drives.shape[0]):
        applied[i], flags[i] = saturate(torque[i], drives[i, 0], drives[i, 1])


@register_jitable
def tension_bounds(theta_dot, theta_ddot, a, c, r, tau_min, tau_max, t_min, t_max, eta, phi):
    """Eq. 20 (docs/model.md §8.1): ``phi = min(t_max, (tau_max - a theta_ddot - c theta_dot)
    / r)``, ``eta = max(t_min, (tau_min - a theta_ddot - c theta_dot) / r)`` per wire, from
    the desired motor rates [rad/s] and accelerations [rad/s^2]; a NaN rate gives NaN bounds."""
    for i in range(eta.shape[0]):
        drive = a[i] * theta_ddot[i] + c[i] * theta_dot[i]
        upper = (tau_max[i] - drive) / r[i]
        lower = (tau_min[i] - drive) / r[i]
        phi[i] = t_max[i] if t_max[i] < upper else upper
        eta[i] = t_min[i] if t_min[i] > lower else lower


@register_jitable
def unstretched_length(length, tension, ea):
    """Eq. 16 inverted (docs/model.md §6): the unstretched length ``l0 = l EA / (EA + t)`` [m]
    of a wire that carries tension t [N] at geometric length l [m]."""
    return length * (ea / (ea + tension))


@register_jitable
def joint_angles(length, rate, acceleration, tension, ea, r, l0_ref):
    """Eq. 13 with the pre-stretch of Eq. 16 (docs/model.md §9.1): the motor angle, rate and
    acceleration ``(theta_d, theta_dot_d, theta_ddot_d)`` that make a wire of geometric length
    l (and its rates) carry the tension T: theta = (l0_ref - l0) / r with l0 =
    :func:`unstretched_length` (T held, so its rate is zero)."""
    scale = ea / (ea + tension)
    return ((l0_ref - unstretched_length(length, tension, ea)) / r, -rate * scale / r,
            -acceleration * scale / r)


@register_jitable
def joint_reference(lengths, rates, accelerations, tension, wires, out):
    """JointSpaceReference: ``out`` (3m) = [theta_d, theta_dot_d, theta_ddot_d] from the desired
    wire lengths, rates and accelerations (m each) and the desired tensions (m) [N]; wires
    (m, 3): EA [N], r [m/rad], l0_ref [m]."""
    m = wires.shape[0]
    for i in range(m):
        out[i], out[m + i], out[2 * m + i] = joint_angles(
            lengths[i], rates[i], accelerations[i], tension[i], wires[i, 0], wires[i, 1],
            wires[i, 2])


@register_jitable
def held_joint_reference(held, tau, tension, wires, out, lengths):
    """JointSpaceReference with a period (docs/model.md §9.1): the second-order Taylor hold of
    the sampled wire kinematics ``held`` (3m + 1) = [l, l_dot, l_ddot, t_k] at tau = t - t_k,
    l(tau) = l + tau (l_dot + tau l_ddot / 2), pre-stretched by the live tension. Writes ``out``
    (3m) as :func:`joint_reference` and ``lengths`` (m) = l(tau)."""
    m = wires.shape[0]
    for i in range(m):
        l_dot, l_ddot = held[m + i], held[2 * m + i]
        length = held[i] + tau * (l_dot + 0.5 * tau * l_ddot)
        lengths[i] = length
        out[i], out[m + i], out[2 * m + i] = joint_angles(
            length, l_dot + tau * l_ddot, l_ddot, tension[i], wires[i, 0], wires[i, 1],
            wires[i, 2])


@register_jitable
def servo_torque(reference, drive, tension, servo, feedforward, out):
    """Eq. 17 (docs/model.md §9.2): ``out`` (m) = Kp (theta_d - theta) + Kd (theta_dot_d -
    theta_dot) [+ A theta_ddot_d + C theta_dot_d + r T_d with feed-forward] [N m], from the
    joint reference (3m), the drive state (2m) and the desired tension (m, read only with
    feed-forward); servo (m, 5): kp, kd, a, c, r."""
    m = servo.shape[0]
    for i in range(m):
        theta_dot_d = reference[m + i]
        tau = (servo[i, 0] * (reference[i] - drive[i])
               + servo[i, 1] * (theta_dot_d - drive[m + i]))
        if feedforward:
            tau = (tau + servo[i, 2] * reference[2 * m + i] + servo[i, 3] * theta_dot_d
                   + servo[i, 4] * tension[i])
        out[i] = tau


# --------------------------------------------------------------------------------------------
# Stiffness, reels locked (docs/model.md §7).
# --------------------------------------------------------------------------------------------


@register_jitable
def _mat3(A, B):
    """The product of two 3x3 matrices given as row-major 9-tuples."""
    return (A[0] * B[0] + A[1] * B[3] + A[2] * B[6], A[0] * B[1] + A[1] * B[4] + A[2] * B[7],
            A[0] * B[2] + A[1] * B[5] + A[2] * B[8],
            A[3] * B[0] + A[4] * B[3] + A[5] * B[6], A[3] * B[1] + A[4] * B[4] + A[5] * B[7],
            A[3] * B[2] + A[4] * B[5] + A[5] * B[8],
            A[6] * B[0] + A[7] * B[3] + A[8] * B[6], A[6] * B[1] + A[7] * B[4] + A[8] * B[7],
            A[6] * B[2] + A[7] * B[5] + A[8] * B[8])


@register_jitable
def skew(x, y, z):
    """[v]x as a row-major 9-tuple: [v]x w = v x w."""
    return (0.0 * x, -z, y, z, 0.0 * x, -x, -y, x, 0.0 * x)


@register_jitable
def add_wire_stiffness(rx, ry, rz, ux, uy, uz, length, k_axial, t, K):
    """Add one wire's share of K = -d(J t)/dX to K (6, 6) (docs/model.md §7): the elastic part
    ``k J_i J_i^T`` with k = (EA + t) / l (§7.1) and the geometric part ``t G_i`` (§7.2),
    with P = I - u u^T and r = R P_i:
    G = [[P / l, -P [r]x / l], [[r]x P / l, -[r]x P [r]x / l - [u]x [r]x]]."""
    j = (ux, uy, uz, ry * uz - rz * uy, rz * ux - rx * uz, rx * uy - ry * ux)
    for a in range(6):
        for b in range(6):
            K[a, b] += k_axial * j[a] * j[b]
    P = (1.0 - ux * ux, -ux * uy, -ux * uz,
         -uy * ux, 1.0 - uy * uy, -uy * uz,
         -uz * ux, -uz * uy, 1.0 - uz * uz)
    S = skew(rx, ry, rz)
    PS = _mat3(P, S)
    SP = _mat3(S, P)
    SPS = _mat3(SP, S)
    US = _mat3(skew(ux, uy, uz), S)
    s = t / length
    for a in range(3):
        for b in range(3):
            K[a, b] += s * P[3 * a + b]
            K[a, 3 + b] -= s * PS[3 * a + b]
            K[3 + a, b] += s * SP[3 * a + b]
            K[3 + a, 3 + b] -= s * SPS[3 * a + b] + t * US[3 * a + b]


@register_jitable
def stiffness_matrix(attachment_vectors, unit_vectors, lengths, ea, t, K):
    """K = K_e + K_g (6, 6) into ``K`` (zeroed here) at a pose with wire geometry r_i (m, 3),
    u_i (m, 3), l_i (m), under tensions t (m) [N]; EA (m) [N] (docs/model.md §7).
    X = [dx, dy, dz, small rotations about world x, y, z]; K_beta_beta is K[4, 4]."""
    for a in range(6):
        for b in range(6):
            K[a, b] = 0.0 * t[0]
    for i in range(lengths.shape[0]):
        add_wire_stiffness(attachment_vectors[i, 0], attachment_vectors[i, 1],
                           attachment_vectors[i, 2], unit_vectors[i, 0], unit_vectors[i, 1],
                           unit_vectors[i, 2], lengths[i], (ea[i] + t[i]) / lengths[i], t[i], K)


@register_jitable
def diagonal_stiffness(attachment_vectors, unit_vectors, lengths, ea, offset, slope):
    """diag K(t) = offset + slope @ t (docs/model.md §7.3): ``offset`` (6) the zero-tension
    elastic stiffness sum_i EA_i / l_i J_ji^2, ``slope`` (6, m) = J_ji^2 / l_i + diag(G_i)_j,
    in closed form: the translational slopes are all 1 / l_i (u_ij^2 / l_i from K_e plus
    (1 - u_ij^2) / l_i from K_g), the rotational slope about world axis a is
    sum_{b != a} r_ib (r_ib / l_i + u_ib)."""
    m = lengths.shape[0]
    for j in range(6):
        offset[j] = 0.0 * lengths[0]
    for i in range(m):
        rx, ry, rz = attachment_vectors[i, 0], attachment_vectors[i, 1], attachment_vectors[i, 2]
        ux, uy, uz = unit_vectors[i, 0], unit_vectors[i, 1], unit_vectors[i, 2]
        inv_l = 1.0 / lengths[i]
        jx, jy, jz = cross(rx, ry, rz, ux, uy, uz)
        k = ea[i] * inv_l
        offset[0] += k * ux * ux
        offset[1] += k * uy * uy
        offset[2] += k * uz * uz
        offset[3] += k * jx * jx
        offset[4] += k * jy * jy
        offset[5] += k * jz * jz
        qx = rx * (rx * inv_l + ux)
        qy = ry * (ry * inv_l + uy)
        qz = rz * (rz * inv_l + uz)
        slope[0, i] = inv_l
        slope[1, i] = inv_l
        slope[2, i] = inv_l
        slope[3, i] = qy + qz
        slope[4, i] = qx + qz
        slope[5, i] = qx + qy


@register_jitable
def stiffness_objective(attachment_vectors, unit_vectors, lengths, ea, weights, elastic, slope):
    """The weighted stiffness sum of Eq. 21, affine in the tensions, f(T) = const + slope . T
    (docs/model.md §8.3): writes ``slope`` (m), returns ``const``. ``weights`` (6) on diag K;
    ``elastic`` divides each term by the zero-tension elastic stiffness of its axis at the pose.
    Returns NaN when an elastic scale is not > 0."""
    m = lengths.shape[0]
    offset = np.empty(6)
    diagonal = np.empty((6, m))
    diagonal_stiffness(attachment_vectors, unit_vectors, lengths, ea, offset, diagonal)
    const = 0.0
    w = np.empty(6)
    for j in range(6):
        if elastic:
            if not offset[j] > 0.0:
                return np.nan
            w[j] = weights[j] / offset[j]
        else:
            w[j] = weights[j]
        const += w[j] * offset[j]
    for i in range(m):
        s = 0.0
        for j in range(6):
            s += w[j] * diagonal[j, i]
        slope[i] = s
    return const


# --------------------------------------------------------------------------------------------
# Quasi-steady aerodynamics (docs/model.md §10).
# --------------------------------------------------------------------------------------------

#: Layout of :func:`aero_wrench`'s ``params`` (19).
AERO_PARAMETERS = ("free_stream_x", "free_stream_y", "free_stream_z", "air_density", "area",
                   "chord", "span", "reference_point_x", "reference_point_y",
                   "reference_point_z", "cy_beta", "cl_beta", "cn_beta", "cm_q", "cl_p", "cn_r",
                   "unused_0", "unused_1", "unused_2")


@register_jitable
def air_data(vx, vy, vz):
    """``(V, alpha, beta_s, h)`` of the air velocity relative to the model in body axes (x nose,
    y left, z up): airspeed V = |v|, angle of attack alpha = atan2(vz, -vx), sideslip
    beta_s = atan2(vy, h) with h = sqrt(vx^2 + vz^2) (docs/model.md §10)."""
    h2 = vx * vx + vz * vz
    v2 = h2 + vy * vy
    speed = np.sqrt(v2) if v2 > 0.0 else 0.0 * v2
    h = np.sqrt(h2) if h2 > 0.0 else 0.0 * h2
    return speed, np.arctan2(vz, -vx), np.arctan2(vy, h), h


@register_jitable
def interpolation_segment(x, xp):
    """``(k, s)`` for piecewise-linear interpolation over the strictly increasing ``xp`` (n):
    x lies in [xp[k], xp[k + 1]] at fraction s; k = -1 below xp[0] and k = n - 1 from xp[n - 1]
    on (the end values are held there). The segment is found by bisection on the value, so an
    AutoDiffXd x keeps its derivative in s."""
    n = xp.shape[0]
    if x <= xp[0]:
        return -1, 0.0 * x
    if x >= xp[n - 1]:
        return n - 1, 0.0 * x
    lo, hi = 0, n - 1            # xp[lo] < x < xp[hi]
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    return lo, (x - xp[lo]) / (xp[hi] - xp[lo])


@register_jitable
def _interpolated(table, row, k, s):
    n = table.shape[1]
    if k < 0:
        return table[row, 0] + s
    if k >= n - 1:
        return table[row, n - 1] + s
    return table[row, k] + (table[row, k + 1] - table[row, k]) * s


@register_jitable
def interpolate_rows(x, xp, table, out):
    """Every row of ``table`` (r, n) interpolated piecewise-linearly at x over ``xp`` (n), into
    ``out`` (r): the end values held outside [xp[0], xp[n - 1]] (zero derivative there)."""
    k, s = interpolation_segment(x, xp)
    for row in range(table.shape[0]):
        out[row] = _interpolated(table, row, k, s)


@register_jitable
def interpolate_coefficients(alpha, alpha_table, table):
    """(CL, CD, Cm) at angle of attack alpha [rad]: :func:`interpolate_rows` of the three rows
    of ``table`` (3, n) over ``alpha_table`` (n), as a tuple."""
    k, s = interpolation_segment(alpha, alpha_table)
    return (_interpolated(table, 0, k, s), _interpolated(table, 1, k, s),
            _interpolated(table, 2, k, s))


@register_jitable
def aero_wrench(x, gust, params, alpha_table, coefficient_table, min_airspeed, out):
    """The quasi-steady aerodynamic wrench [F (3); M about O' (3)] in W on the model at aircraft
    state x (13) with the world gust velocity (3) [m/s], into ``out`` (docs/model.md §10).

    params (19) as :data:`AERO_PARAMETERS`; alpha_table (n) [rad] and coefficient_table (3, n)
    (rows CL, CD, Cm about the reference point A). The air velocity relative to A is
    v_rel = V_inf + gust - (v_WO + w x r_A), in body axes (vx, vy, vz): alpha = atan2(vz, -vx),
    sideslip atan2(vy, sqrt(vx^2 + vz^2)), q = rho |v_rel|^2 / 2; rotary derivatives
    Cm += cm_q q c / (2V), Cl += cl_p p b / (2V), Cn += cn_r r b / (2V); F_B = q S (CD e_D +
    CL e_L + CY e_R), M_B = q S (b Cl, -c Cm, -b Cn); below ``min_airspeed`` the load is zero.
    """
    R = quaternion_rotation(x[3], x[4], x[5], x[6])
    wx, wy, wz = x[10], x[11], x[12]
    rx, ry, rz = rotate(R, params[7], params[8], params[9])
    cx, cy, cz = cross(wx, wy, wz, rx, ry, rz)
    ux = params[0] + gust[0] - (x[7] + cx)
    uy = params[1] + gust[1] - (x[8] + cy)
    uz = params[2] + gust[2] - (x[9] + cz)
    vx, vy, vz = rotate_transposed(R, ux, uy, uz)
    speed, alpha, beta_s, h = air_data(vx, vy, vz)
    if not speed > min_airspeed:
        for j in range(6):
            out[j] = 0.0 * speed
        return
    if h > 0.0:
        lx, lz = vz / h, -vx / h
    else:  # the air exactly sideways: lift direction undefined, take body z
        lx, lz = 0.0 * h, 1.0 + 0.0 * h
    v2 = speed * speed
    wbx, wby, wbz = rotate_transposed(R, wx, wy, wz)
    cl_, cd_, cm_ = interpolate_coefficients(alpha, alpha_table, coefficient_table)
    chord, span = params[5], params[6]
    inv2v = 0.5 / speed
    cm_ = cm_ + params[13] * (-wby) * chord * inv2v
    cy_ = params[10] * beta_s
    roll = params[11] * beta_s + params[14] * wbx * span * inv2v
    yaw = params[12] * beta_s + params[15] * (-wbz) * span * inv2v
    qs = 0.5 * params[3] * v2 * params[4]
    dx, dy, dz = vx / speed, vy / speed, vz / speed
    ex, ey, ez = -lz * dy, lz * dx - lx * dz, lx * dy      # e_R = e_L x e_D
    fx, fy, fz = rotate(R, qs * (cd_ * dx + cl_ * lx + cy_ * ex), qs * (cd_ * dy + cy_ * ey),
                        qs * (cd_ * dz + cl_ * lz + cy_ * ez))
    mx, my, mz = rotate(R, qs * span * roll, -qs * chord * cm_, -qs * span * yaw)
    kx, ky, kz = cross(rx, ry, rz, fx, fy, fz)
    out[0], out[1], out[2] = fx, fy, fz
    out[3], out[4], out[5] = mx + kx, my + ky, mz + kz


# --------------------------------------------------------------------------------------------
# Measuring the aerodynamic load from the wire tensions (docs/model.md §14).
# --------------------------------------------------------------------------------------------
#
# ``gauges`` (m, 4): filter pole a = exp(-2 pi f_c T) (0: no filter), gain 1 + g, bias [N],
# noise std [N].  ``encoders`` (m, 2): count size [rad] (0: no quantisation), bias [rad].
# ``wires`` of :func:`reconstructed_wire_lengths` (m, 3): EA [N], r [m/rad], l0_ref [m], as
# :func:`joint_reference`'s.

#: :func:`forward_kinematics_least_squares`' codes besides the iteration count (> 0); a wire
#: of zero length at an iterate is ``-3 - i``.
FK_NOT_CONVERGED = 0
FK_SINGULAR = -2


@register_jitable
def strain_gauge_sample(tension, filtered, noise, gauges, filtered_out, measured_out):
    """One sample of the m strain-gauge tension sensors (docs/model.md §14): the gauge
    amplifier's first-order low-pass ``y_k = a y_(k-1) + (1 - a) t_k`` (the exact response to
    the tension held over the sample period, a = exp(-2 pi f_c T)) into ``filtered_out``, and
    the reading ``(1 + g) y_k + b + sigma n_k`` [N] into ``measured_out``; t the wires'
    tensions (m) [N], y_(k-1) ``filtered`` (m), n unit white noise (m)."""
    for i in range(gauges.shape[0]):
        a = gauges[i, 0]
        y = a * filtered[i] + (1.0 - a) * tension[i]
        filtered_out[i] = y
        measured_out[i] = gauges[i, 1] * y + gauges[i, 2] + gauges[i, 3] * noise[i]


@register_jitable
def encoder_sample(drive, encoders, out):
    """The m drive encoders' readings [rad] (docs/model.md §14): the motor angle plus the
    encoder's bias, rounded to the nearest count, ``d round((theta + b) / d)`` (d the count
    size 2 pi / counts per turn; d = 0 reads theta + b exactly). ``drive`` (>= m) starts with
    the motor angles theta. The reading has zero derivative with respect to theta wherever it
    is quantised."""
    for i in range(encoders.shape[0]):
        x = drive[i] + encoders[i, 1]
        step = encoders[i, 0]
        if step > 0.0:
            out[i] = step * np.floor(x / step + 0.5) + 0.0 * x
        else:
            out[i] = x


@register_jitable
def accelerometer_reading(q, acceleration, gravity, out):
    """What an inertial measurement unit fixed in the body at O' reads (docs/model.md §14.1):
    the specific force ``f_B = R^T (a_O - g)`` [m/s^2] (an accelerometer senses every force but
    gravity) and the angular acceleration ``alpha_B = R^T alpha`` [rad/s^2], body frame, into
    ``out`` (6); q (w, x, y, z) of ^W R_B (normalised here), ``acceleration`` (6)
    [a_O; alpha] world, ``gravity`` (3) world [m/s^2]."""
    R = quaternion_rotation(q[0], q[1], q[2], q[3])
    f = rotate_transposed(R, acceleration[0] - gravity[0], acceleration[1] - gravity[1],
                          acceleration[2] - gravity[2])
    alpha = rotate_transposed(R, acceleration[3], acceleration[4], acceleration[5])
    for j in range(3):
        out[j] = f[j]
        out[3 + j] = alpha[j]


@register_jitable
def acceleration_from_reading(R, reading, gravity, out):
    """The inverse of :func:`accelerometer_reading` at an estimated attitude R (3, 3):
    ``[a_O; alpha] = [R f_B + g; R alpha_B]`` world, into ``out`` (6), from ``reading`` (6)
    [f_B m/s^2; alpha_B rad/s^2] and ``gravity`` (3) world [m/s^2]."""
    Rt = matrix_tuple(R)
    a = rotate(Rt, reading[0], reading[1], reading[2])
    alpha = rotate(Rt, reading[3], reading[4], reading[5])
    for j in range(3):
        out[j] = a[j] + gravity[j]
        out[3 + j] = alpha[j]


@register_jitable
def reconstructed_wire_lengths(theta, tensions, wires, compensate, out):
    """Geometric wire lengths [m] from the reel angles theta (m) [rad] and the wire tensions
    (m) [N] (docs/model.md §6, §14): the unstretched length ``l0 = l0_ref - r theta`` (Eq. 13),
    stretched by Hooke's law ``l = l0 (1 + t / EA)`` when ``compensate``, else ``l = l0``."""
    for i in range(wires.shape[0]):
        l0 = wires[i, 2] - wires[i, 1] * theta[i]
        if compensate:
            out[i] = l0 * (1.0 + tensions[i] / wires[i, 0])
        else:
            out[i] = l0 + 0.0 * tensions[i]


@register_jitable
def rotation_exp(wx, wy, wz):
    """``exp([w]x)`` as a row-major 9-tuple (Rodrigues): I + (sin th / th) K + ((1 - cos th) /
    th^2) K^2, K = [w]x, th = |w|; the series of both factors below th = 1e-8 (no square root
    of zero, so an AutoDiffXd derivative at w = 0 is finite)."""
    t2 = wx * wx + wy * wy + wz * wz
    if t2 < 1e-16:
        a = 1.0 - t2 / 6.0
        b = 0.5 - t2 / 24.0
    else:
        th = np.sqrt(t2)
        a = np.sin(th) / th
        b = (1.0 - np.cos(th)) / t2
    # K^2 = w w^T - th^2 I.
    return (1.0 + b * (wx * wx - t2), -a * wz + b * wx * wy, a * wy + b * wx * wz,
            a * wz + b * wx * wy, 1.0 + b * (wy * wy - t2), -a * wx + b * wy * wz,
            -a * wy + b * wx * wz, a * wx + b * wy * wz, 1.0 + b * (wz * wz - t2))


@register_jitable
def rotation_log(D):
    """The rotation vector w (|w| < pi) with exp([w]x) = D, D a row-major 9-tuple rotation:
    axis and angle from sin th k = vee((D - D^T) / 2) and cos th = (tr D - 1) / 2, angle
    atan2; the series th / sin th = 1 + th^2 / 6 below |sin th| = 1e-10."""
    sx = 0.5 * (D[7] - D[5])
    sy = 0.5 * (D[2] - D[6])
    sz = 0.5 * (D[3] - D[1])
    ss = sx * sx + sy * sy + sz * sz
    if ss < 1e-20:
        f = 1.0 + ss / 6.0
    else:
        sn = np.sqrt(ss)
        f = np.arctan2(sn, 0.5 * (D[0] + D[4] + D[8] - 1.0)) / sn
    return f * sx, f * sy, f * sz


@register_jitable
def rotation_quaternion(R, out):
    """The unit quaternion (w, x, y, z), w >= 0, of the rotation R (3, 3) into ``out`` (4):
    Shepperd's method (the largest of 4 w^2, 4 x^2, 4 y^2, 4 z^2 under the square root),
    normalised."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr >= R[0, 0] and tr >= R[1, 1] and tr >= R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + tr)
        w, x, y, z = 0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, \
            (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] >= R[1, 1] and R[0, 0] >= R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        w, x, y, z = (R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, \
            (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] >= R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        w, x, y, z = (R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, \
            (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        w, x, y, z = (R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, \
            (R[1, 2] + R[2, 1]) / s, 0.25 * s
    n = np.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        n = -n
    out[0], out[1], out[2], out[3] = w / n, x / n, y / n, z / n


@register_jitable
def cholesky_factor(A, n):
    """In place: the lower triangle of ``A[:n, :n]``, symmetric positive definite, becomes its
    Cholesky factor L (A = L L^T; the strict upper triangle is not read or written). Returns
    False, A then part-written, when a pivot is not > 0 (A singular or indefinite to
    rounding, or not finite). The one Cholesky of the package: the Gauss-Newton step of
    :func:`forward_kinematics_least_squares` and the compiled tension numerics
    (:mod:`cdpr_drake.model.numerics`) factor with it."""
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k]
        if not d > 0.0:
            return False
        d = np.sqrt(d)
        A[j, j] = d
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / d
    return True


@register_jitable
def cholesky_solve(L, b, n, out):
    """``out = (L L^T)^-1 b`` (n) for the factor L in the lower triangle of ``L[:n, :n]``
    (:func:`cholesky_factor`): L y = b forward, then L^T x = y back. ``out`` may be ``b``."""
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * out[k]
        out[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = out[i]
        for k in range(i + 1, n):
            s -= L[k, i] * out[k]
        out[i] = s / L[i, i]


@register_jitable
def forward_kinematics_least_squares(p0, R0, lengths, attachments, pulleys, tolerance,
                                     max_iterations, geometry, work, zero, p, R):
    """Forward kinematics in the least-squares sense (docs/model.md §3, §14): the pose (p, R)
    whose wire lengths best fit the measured ``lengths`` (m) [m], by Gauss-Newton from
    (p0 (3), R0 (3, 3)). Each step solves (J J^T) delta = J e, e = l(pose) - lengths, by
    Cholesky, and updates p += delta_p, R <- exp([delta_theta]x) R (world small rotation);
    it stops after the first step with |delta| <= ``tolerance`` [m, rad]. m > 6 measured
    lengths with errors are not consistent: the residual does not vanish, the step does.

    Writes the pose into ``p`` (3) and ``R`` (3, 3); scratch ``geometry``
    (>= WIRE_GEOMETRY_ROWS, m), ``work`` (6, 7), ``zero`` (6) zeros. Returns the number of
    steps taken (> 0), :data:`FK_NOT_CONVERGED` after ``max_iterations`` steps,
    :data:`FK_SINGULAR` where J J^T is not positive definite, or -3 - i where wire i has zero
    length at an iterate.
    """
    m = attachments.shape[0]
    for j in range(3):
        p[j] = p0[j]
        for k in range(3):
            R[j, k] = R0[j, k]
    tol2 = tolerance * tolerance
    for it in range(1, max_iterations + 1):
        bad = wire_kinematics(p, R, zero, zero, attachments, pulleys, geometry)
        if bad >= 0:
            return -3 - bad
        for a in range(6):
            for b in range(a + 1):
                s = 0.0 * geometry[7, 0]
                for i in range(m):
                    s += geometry[7 + a, i] * geometry[7 + b, i]
                work[a, b] = s
            g = 0.0 * geometry[7, 0]
            for i in range(m):
                g += geometry[7 + a, i] * (geometry[6, i] - lengths[i])
            work[a, 6] = g
        # J J^T delta = J e by Cholesky, in the lower triangle and in place in column 6.
        if not cholesky_factor(work, 6):
            return FK_SINGULAR
        cholesky_solve(work, work[:, 6], 6, work[:, 6])
        step2 = 0.0 * work[0, 6]
        for j in range(6):
            step2 += work[j, 6] * work[j, 6]
        for j in range(3):
            p[j] += work[j, 6]
        E = rotation_exp(work[3, 6], work[4, 6], work[5, 6])
        Rn = _mat3(E, matrix_tuple(R))
        for j in range(3):
            for k in range(3):
                R[j, k] = Rn[3 * j + k]
        if step2 <= tol2:
            return it
    return FK_NOT_CONVERGED


@register_jitable
def filtered_motion_difference(p, R, p_prev, R_prev, V_prev, A_prev, pole, period, V, A):
    """Velocity and acceleration (world, true angular velocity) from two successive pose
    estimates a ``period`` T [s] apart, each through a first-order low-pass of pole a
    (docs/model.md §14): the raw velocity [(p - p_prev) / T; log(R R_prev^T) / T], V_k = a
    V_(k-1) + (1 - a) raw, and A_k = a A_(k-1) + (1 - a) (V_k - V_(k-1)) / T, into ``V`` (6)
    and ``A`` (6). R, R_prev (3, 3)."""
    Rt, Pt = matrix_tuple(R), matrix_tuple(R_prev)
    D = _mat3(Rt, (Pt[0], Pt[3], Pt[6], Pt[1], Pt[4], Pt[7], Pt[2], Pt[5], Pt[8]))
    wx, wy, wz = rotation_log(D)
    raw = ((p[0] - p_prev[0]) / period, (p[1] - p_prev[1]) / period,
           (p[2] - p_prev[2]) / period, wx / period, wy / period, wz / period)
    for j in range(6):
        v = pole * V_prev[j] + (1.0 - pole) * raw[j]
        A[j] = pole * A_prev[j] + (1.0 - pole) * (v - V_prev[j]) / period
        V[j] = v


@register_jitable
def aero_load_estimate(p, R, V, A, tensions, attachments, pulleys, inertia, geometry, out):
    """The aerodynamic wrench the wire tensions imply (docs/model.md §14), the body's
    Newton-Euler equations (§4) solved for it: ``W_aero = M A + b(V) - W_g - J t`` [force N;
    moment about O' N m], world, into ``out`` (6), at the pose (p (3), R (3, 3)) with spatial
    velocity V (6) and acceleration A (6), under the tensions t (m) [N]; ``inertia`` as
    :func:`inertial_wrench`'s, scratch ``geometry`` (WIRE_GEOMETRY_ROWS, m). Returns -1, or
    the index of a wire of zero length (``out`` is then not written)."""
    bad = wire_kinematics(p, R, V, A, attachments, pulleys, geometry)
    if bad >= 0:
        return bad
    Rt = matrix_tuple(R)
    inertial_wrench(Rt, V, A, inertia, out)
    i0, i1, i2, i3, i4, i5 = out[0], out[1], out[2], out[3], out[4], out[5]
    gravity_wrench(Rt, inertia, out)
    g = (out[0], out[1], out[2], out[3], out[4], out[5])
    inertial = (i0, i1, i2, i3, i4, i5)
    for j in range(6):
        jt = 0.0 * tensions[0]
        for i in range(attachments.shape[0]):
            jt += geometry[7 + j, i] * tensions[i]
        out[j] = inertial[j] - g[j] - jt
    return -1


# --------------------------------------------------------------------------------------------
# Loops over many poses (float only, compiled, parallel over poses): cdpr_drake.model.batch.
# --------------------------------------------------------------------------------------------

#: Poses per task of the parallel loops that need scratch (allocated once per task).
POSE_BLOCK = 256


@njit(cache=True, parallel=True, error_model="numpy")
def wire_geometry_of_poses(positions, rotations, attachments, pulleys, out):
    """:func:`wire_kinematics`' geometry rows at N poses: positions (N, 3), rotations (N, 3, 3),
    out (N, WIRE_GEOMETRY_ROWS, m). Returns the number of poses with a wire of zero length."""
    zero = np.zeros(6)
    bad = 0
    for n in prange(positions.shape[0]):
        if wire_kinematics(positions[n], rotations[n], zero, zero, attachments, pulleys,
                           out[n]) >= 0:
            bad += 1
    return bad


@njit(cache=True, parallel=True, error_model="numpy")
def diagonal_stiffness_of_poses(geometry, ea, tensions, out):
    """diag K (N, 6) at N poses from their geometry rows (N, >= 13, m) and tensions (N, m)."""
    n_poses, _, m = geometry.shape
    for block in prange((n_poses + POSE_BLOCK - 1) // POSE_BLOCK):
        offset = np.empty(6)
        slope = np.empty((6, m))
        for n in range(block * POSE_BLOCK, min(n_poses, (block + 1) * POSE_BLOCK)):
            g = geometry[n]
            diagonal_stiffness(g[0:3].T, g[7:10].T, g[6], ea, offset, slope)
            for j in range(6):
                s = offset[j]
                for i in range(m):
                    s += slope[j, i] * tensions[n, i]
                out[n, j] = s


@njit(cache=True, parallel=True, error_model="numpy")
def stiffness_matrix_of_poses(geometry, ea, tensions, out):
    """K (N, 6, 6) at N poses from their geometry rows (N, >= 13, m) and tensions (N, m)."""
    for n in prange(geometry.shape[0]):
        g = geometry[n]
        stiffness_matrix(g[0:3].T, g[7:10].T, g[6], ea, tensions[n], out[n])


@njit(cache=True, parallel=True, error_model="numpy")
def gravity_wrench_of_poses(rotations, inertia, out):
    """:func:`gravity_wrench` (N, 6) at N rotations (N, 3, 3)."""
    for n in prange(rotations.shape[0]):
        gravity_wrench(matrix_tuple(rotations[n]), inertia, out[n])


@njit(cache=True, parallel=True, error_model="numpy")
def rotations_of_quaternions(quaternions, out):
    """:func:`rotation_matrix` (N, 3, 3) of N quaternions (N, 4) (w, x, y, z), normalised."""
    for n in prange(quaternions.shape[0]):
        rotation_matrix(quaternions[n], out[n])


@njit(cache=True, parallel=True, error_model="numpy")
def rotations_of_rpy(rpy, out):
    """:func:`rpy_rotation` (N, 3, 3) of N roll-pitch-yaw triples (N, 3) [rad]."""
    for n in prange(rpy.shape[0]):
        R = rpy_rotation(rpy[n, 0], rpy[n, 1], rpy[n, 2])
        for i in range(3):
            for j in range(3):
                out[n, i, j] = R[3 * i + j]


@njit(cache=True, parallel=True, error_model="numpy")
def rotation_defects_of_poses(rotations, error, det):
    """How far each of N matrices (N, 3, 3) is from a rotation: ``error`` (N) the largest
    |(R R^T - I)_ij| and ``det`` (N) det R (cofactors of the first row). NaN where R has a
    non-finite entry."""
    for n in prange(rotations.shape[0]):
        R = rotations[n]
        worst = 0.0
        for i in range(3):
            for j in range(3):
                e = R[i, 0] * R[j, 0] + R[i, 1] * R[j, 1] + R[i, 2] * R[j, 2]
                e = abs(e - 1.0) if i == j else abs(e)
                if e > worst or e != e:   # a NaN, once taken, stays
                    worst = e
        error[n] = worst
        det[n] = (R[0, 0] * (R[1, 1] * R[2, 2] - R[1, 2] * R[2, 1])
                  - R[0, 1] * (R[1, 0] * R[2, 2] - R[1, 2] * R[2, 0])
                  + R[0, 2] * (R[1, 0] * R[2, 1] - R[1, 1] * R[2, 0]))
