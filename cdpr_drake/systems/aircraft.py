"""The suspended aircraft model as a 6-DOF rigid body (the paper's Eq. 10-11).

Frames and conventions (see :mod:`cdpr_drake.rig`): world W, z up; body frame
B with origin O' (the point the wires' wrench and the inertia ``I_o`` refer
to); centre of gravity C at ``rig.com`` in B.

State (13), :data:`AIRCRAFT_STATE_SIZE`::

    x = [p_WO (3), q_WB = (w, x, y, z) (4), v_WO (3), w_WB (3)]

``p_WO`` is the position of O' in W [m], ``q_WB`` the orientation quaternion
(``R = ^W R_B``), ``v_WO`` the velocity of O' in W [m/s] and ``w_WB`` the
angular velocity of B in W, expressed in W [rad/s] (the true angular
velocity, not roll-pitch-yaw rates).

Equations of motion (Newton-Euler about O', all vectors in W). With
``r_c = R c_B`` the vector from O' to C, ``I_o = R I_o,B R^T``, the applied
force ``F`` and moment ``M_o`` about O' (wires + aerodynamics), and gravity
``m g`` acting at C::

    F + m g               = m (a_O + alpha x r_c + w x (w x r_c))
    M_o + r_c x m g       = I_o alpha + w x (I_o w) + m r_c x a_O

The paper's Eq. 10 prints an extra term ``m (w x C) x x_dot`` in the moment
equation; it does not belong in the Newton-Euler equations about a
body-fixed point (it would make the result depend on the velocity of O') and
is left out. The equations are solved through the centre of gravity:
``a_C = F / m + g``, ``I_c alpha + w x (I_c w) = M_o - r_c x F`` (the gravity
moment about C is zero), ``a_O = a_C - alpha x r_c - w x (w x r_c)``, with the
angular part solved in the body frame, where ``I_c`` is constant.

Quaternion kinematics and normalisation: the derivative uses

    q_dot = 1/2 (0, w_WB) (x) q + lambda (1 - |q|^2) q

and the rotation ``R`` (and every output) is computed from ``q / |q|``. The
first term makes the *direction* ``q / |q|`` rotate with exactly ``w_WB`` for
any ``|q|`` (it is orthogonal to ``q``), so an integrator's drift in ``|q|``
never changes the dynamics; the second term (``lambda`` =
``quaternion_stabilization`` [1/s], default 10) pulls ``|q|`` back to 1 with
rate ``2 lambda`` without affecting the rotation. The state output is the raw
state (``|q|`` may differ from 1 by the integrator's error); use
:func:`unpack_aircraft_state` to read it.
"""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.eigen_geometry import Quaternion_
from pydrake.math import RollPitchYaw_, RotationMatrix
from pydrake.symbolic import Expression
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cdpr_drake import kernels
from cdpr_drake.kinematics import as_rotation_matrix

__all__ = [
    "AIRCRAFT_STATE_SIZE",
    "AircraftPlant",
    "AircraftPlant_",
    "aircraft_state_vector",
    "unpack_aircraft_state",
    "rotation_from_quaternion",
    "aircraft_accelerations",
]

AIRCRAFT_STATE_SIZE = 13


def rotation_from_quaternion(q) -> np.ndarray:
    """``^W R_B`` (3x3) from a quaternion (w, x, y, z), normalised first.

    Works for float, AutoDiffXd and Expression entries.
    """
    qw, qx, qy, qz = q
    n2 = qw * qw + qx * qx + qy * qy + qz * qz
    s = 2.0 / n2  # 2 / |q|^2 normalises the quadratic form
    xx, yy, zz = s * qx * qx, s * qy * qy, s * qz * qz
    xy, xz, yz = s * qx * qy, s * qx * qz, s * qy * qz
    wx, wy, wz = s * qw * qx, s * qw * qy, s * qw * qz
    return np.array([
        [1.0 - (yy + zz), xy - wz, xz + wy],
        [xy + wz, 1.0 - (xx + zz), yz - wx],
        [xz - wy, yz + wx, 1.0 - (xx + yy)],
    ])


def aircraft_state_vector(position, rotation, velocity=None, angular_velocity=None) -> np.ndarray:
    """The 13-vector ``[p_WO, q_WB (w,x,y,z), v_WO, w_WB]`` (float).

    Args:
        position: (3,) p_WO [m].
        rotation: ^W R_B in any form :func:`cdpr_drake.kinematics.as_rotation_matrix`
            accepts (3x3, RotationMatrix, RollPitchYaw, Quaternion, or 3
            roll-pitch-yaw angles [rad], R = Rz(yaw) Ry(pitch) Rx(roll)).
        velocity: (3,) v_WO [m/s], default zero.
        angular_velocity: (3,) w_WB in world [rad/s], default zero (not RPY rates).
    """
    p = _vec3(position, "position", "p_WO [m]")
    v = np.zeros(3) if velocity is None else _vec3(velocity, "velocity", "v_WO [m/s]")
    w = (np.zeros(3) if angular_velocity is None
         else _vec3(angular_velocity, "angular_velocity", "w_WB in world [rad/s]"))
    Rm = np.asarray(as_rotation_matrix(rotation), float)
    if not np.allclose(Rm @ Rm.T, np.eye(3), atol=1e-9) or np.linalg.det(Rm) <= 0:
        raise ValueError(f"rotation {Rm.tolist()} is not a proper rotation matrix "
                         f"(R R^T != I or det R <= 0); pass an orthonormal ^W R_B")
    q = RotationMatrix(_orthonormalised(Rm)).ToQuaternion()
    return np.concatenate([p, [q.w(), q.x(), q.y(), q.z()], v, w])


def unpack_aircraft_state(x):
    """Split a 13-vector state into ``(p, R, v, w)``; R is from the normalised quaternion."""
    x = np.asarray(x)
    if x.shape != (AIRCRAFT_STATE_SIZE,):
        raise ValueError(f"aircraft state has shape {x.shape}; it is 13 numbers "
                         f"[p_WO (3), quaternion w,x,y,z (4), v_WO (3), w_WB (3)]")
    return x[0:3], rotation_from_quaternion(x[3:7]), x[7:10], x[10:13]


def aircraft_accelerations(rig, R, w, wrench):
    """Forward dynamics: ``(a_O, alpha)`` in world from the applied wrench.

    Args:
        rig: the :class:`cdpr_drake.rig.Rig` (mass, com, inertia_com, gravity).
        R: (3, 3) ^W R_B.  w: (3,) w_WB in world [rad/s].
        wrench: (6,) total non-gravity wrench [force (N); moment about O' (N m)],
            world frame (wires + aerodynamics). Gravity is added here.

    Returns:
        a_O (3,) acceleration of O' [m/s^2] and alpha (3,) angular acceleration
        [rad/s^2], both in world.
    """
    return _Dynamics.from_rig(rig).accelerations(R, w, wrench)


class _Dynamics:
    """Float constants of the rigid body, shared by every scalar type."""

    def __init__(self, rig):
        self.mass = float(rig.mass)
        self.com_B = np.array(rig.com, float)
        self.inertia_c_B = np.array(rig.inertia_com, float)
        self.inertia_c_B_inv = np.linalg.inv(self.inertia_c_B)
        self.inertia_o_B = np.array(rig.inertia_origin, float)
        self.gravity = np.array(rig.gravity, float)

    @classmethod
    def from_rig(cls, rig):
        return cls(rig)

    def accelerations(self, R, w, wrench):
        f = wrench[0:3]
        m_o = wrench[3:6]
        r_c = R @ self.com_B
        # Moment about C of the non-gravity loads; gravity has no moment about C.
        m_c = m_o - _cross(r_c, f)
        w_B = R.T @ w
        alpha_B = self.inertia_c_B_inv @ (R.T @ m_c - _cross(w_B, self.inertia_c_B @ w_B))
        alpha = R @ alpha_B
        a_c = f * (1.0 / self.mass) + self.gravity
        a_o = a_c - _cross(alpha, r_c) - _cross(w, _cross(w, r_c))
        return a_o, alpha


def _cross(a, b):
    # Explicit formula: faster than np.cross on 3-vectors and works for object arrays.
    return np.array([a[1] * b[2] - a[2] * b[1],
                     a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _vec3(value, name, what):
    arr = np.asarray(value, float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} is {value!r}; pass 3 finite numbers: {what}")
    return arr


def _orthonormalised(Rm):
    u, _, vt = np.linalg.svd(Rm)
    return u @ vt


def _check_rig(rig, who):
    for attr in ("mass", "com", "inertia_com", "inertia_origin", "gravity"):
        if not hasattr(rig, attr):
            raise TypeError(f"{who}: rig has no attribute {attr!r}; pass the Rig from "
                            f"cdpr_drake.load_rig()")


@TemplateSystem.define("AircraftPlant_", T_list=[float, AutoDiffXd, Expression])
def AircraftPlant_(T):
    """Template over the scalar type; use :data:`AircraftPlant` (float)."""

    class Impl(LeafSystem_[T]):
        """6-DOF Newton-Euler rigid body of the suspended aircraft model.

        .. pydrake_system::

            name: AircraftPlant
            input_ports:
            - wire_wrench
            - aero_wrench
            output_ports:
            - state
            - rpy

        Inputs (world frame, [force (N) (3); moment about O' (N m) (3)]):
            wire_wrench: the wires' wrench ``J t`` (from ElasticWires).
            aero_wrench: the aerodynamic (wind) wrench ``W_e``.
        Outputs:
            state (13): ``[p_WO, q_WB (w,x,y,z), v_WO, w_WB]`` (module docstring).
            rpy (3): roll, pitch (the paper's beta), yaw [rad] of the normalised
                quaternion, pydrake's RollPitchYaw convention = the paper's Eq. 1.
        Neither output has direct feedthrough (both depend on the state only).

        Continuous state: 13 *miscellaneous* variables (no q/v split: the
        quaternion rate is not the angular velocity, and pydrake cannot
        override MapQDotToVelocity, which the error-controlled integrators
        call). Default state: the rig's home pose at rest.

        Constructor: ``AircraftPlant(rig, quaternion_stabilization=10.0)``, the
        rig from :func:`cdpr_drake.load_rig` and lambda [1/s] >= 0.
        """

        def _construct(self, rig, quaternion_stabilization=10.0, converter=None):
            LeafSystem_[T].__init__(self, converter)
            _check_rig(rig, "AircraftPlant")
            lam = float(quaternion_stabilization)
            if not (np.isfinite(lam) and lam >= 0.0):
                raise ValueError(f"AircraftPlant: quaternion_stabilization is "
                                 f"{quaternion_stabilization!r}; pass a finite rate >= 0 [1/s] "
                                 f"(default 10)")
            self._rig = rig
            self._lambda = lam
            self._dyn = _Dynamics(rig)
            d = self._dyn
            # Constants of kernels.rigid_body_rates: c_B, I_c, I_c^-1, 1/m, g.
            self._body = np.concatenate([d.com_B, d.inertia_c_B.ravel(),
                                         d.inertia_c_B_inv.ravel(), [1.0 / d.mass], d.gravity])

            self._wire_wrench = self.DeclareVectorInputPort("wire_wrench", 6)
            self._aero_wrench = self.DeclareVectorInputPort("aero_wrench", 6)
            default = aircraft_state_vector(rig.home_position, rig.home_rotation())
            index = self.DeclareContinuousState(BasicVector_[T](default))
            self._state = self.DeclareStateOutputPort("state", index)
            self._rpy = self.DeclareVectorOutputPort(
                "rpy", 3, self._calc_rpy, prerequisites_of_calc={self.xc_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._rig, other._lambda, converter=converter)

        @property
        def rig(self):
            """The rig this plant was built from."""
            return self._rig

        @property
        def quaternion_stabilization(self):
            return self._lambda

        def set_aircraft_state(self, context, position, rotation, velocity=None,
                               angular_velocity=None):
            """Write a pose and twist into this plant's state in ``context``
            (arguments as :func:`aircraft_state_vector`)."""
            x = aircraft_state_vector(position, rotation, velocity, angular_velocity)
            self.GetMyMutableContextFromRoot(context).SetContinuousState(x)

        def DoCalcTimeDerivatives(self, context, derivatives):
            if T is float:
                return self._calc_time_derivatives_float(context, derivatives)
            if T is Expression:
                # numpy's object loops report spurious floating-point flags for
                # Expression arithmetic; they are not errors here.
                with np.errstate(invalid="ignore"):
                    return self._calc_time_derivatives(context, derivatives)
            return self._calc_time_derivatives(context, derivatives)

        def _calc_time_derivatives(self, context, derivatives):
            x = context.get_continuous_state_vector().CopyToVector()
            wrench = self._wire_wrench.Eval(context) + self._aero_wrench.Eval(context)
            q = x[3:7]
            w = x[10:13]
            R = rotation_from_quaternion(q)
            a_o, alpha = self._dyn.accelerations(R, w, wrench)
            qw, qx, qy, qz = q
            wx, wy, wz = w
            k = self._lambda * (1.0 - (qw * qw + qx * qx + qy * qy + qz * qz))
            # 1/2 (0, w) (x) q = 1/2 (-w.q_v, q_w w + w x q_v)
            q_dot = [
                0.5 * (-wx * qx - wy * qy - wz * qz) + k * qw,
                0.5 * (qw * wx + wy * qz - wz * qy) + k * qx,
                0.5 * (qw * wy + wz * qx - wx * qz) + k * qy,
                0.5 * (qw * wz + wx * qy - wy * qx) + k * qz,
            ]
            derivatives.get_mutable_vector().SetFromVector(
                np.concatenate([x[7:10], q_dot, a_o, alpha]))

        def _calc_time_derivatives_float(self, context, derivatives):
            # The float instantiation: _calc_time_derivatives's equations (and
            # _Dynamics.accelerations') compiled, kernels.rigid_body_rates.
            out = np.empty(AIRCRAFT_STATE_SIZE)
            x = context.get_continuous_state_vector().CopyToVector()
            if not kernels.rigid_body_rates(x, self._wire_wrench.Eval(context),
                                            self._aero_wrench.Eval(context), self._body,
                                            self._lambda, out):
                raise RuntimeError(
                    f"AircraftPlant: the orientation quaternion in the state is "
                    f"{x[3:7].tolist()} at t = {context.get_time():.6g} s, zero or not finite; "
                    f"set the state with set_aircraft_state() (a unit quaternion), or if a "
                    f"simulation diverged, reduce the integrator's step or accuracy")
            derivatives.SetFromVector(out)

        def _calc_rpy(self, context, output):
            q = context.get_continuous_state_vector().CopyToVector()[3:7]
            if T is float:
                # Drake's RollPitchYaw(Quaternion) algorithm, compiled (kernels.roll_pitch_yaw).
                rpy = np.empty(3)
                kernels.roll_pitch_yaw(q, rpy)
                output.SetFromVector(rpy)
                return
            n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]) ** 0.5
            quat = Quaternion_[T](q[0] / n, q[1] / n, q[2] / n, q[3] / n)
            output.SetFromVector(RollPitchYaw_[T](quat).vector())

    return Impl


AircraftPlant = AircraftPlant_[None]
"""The float instantiation of :data:`AircraftPlant_`."""
