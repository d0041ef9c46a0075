"""The suspended aircraft model as a 6-DOF rigid body (the paper's Eq. 10-11).

Frames and conventions (see :mod:`cdpr_drake.model.rig`): world W, z up; body frame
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

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.eigen_geometry import Quaternion_
from pydrake.math import RollPitchYaw_, RotationMatrix
from pydrake.symbolic import Expression
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cdpr_drake.model import formulas
from cdpr_drake.model.kinematics import as_rotation_matrix
from cdpr_drake.model.scalars import Scratch, dtype_of, formula_for, vector_reader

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
_INFINITY = float("inf")


def rotation_from_quaternion(q) -> np.ndarray:
    """``^W R_B`` (3x3) from a quaternion (w, x, y, z), normalised first (float, AutoDiffXd or
    Expression entries)."""
    return np.array(formulas.quaternion_rotation(q[0], q[1], q[2], q[3])).reshape(3, 3)


def aircraft_state_vector(position, rotation, velocity=None, angular_velocity=None) -> np.ndarray:
    """The 13-vector ``[p_WO, q_WB (w,x,y,z), v_WO, w_WB]`` (float).

    Args:
        position: (3,) p_WO [m].
        rotation: ^W R_B in any form :func:`cdpr_drake.model.kinematics.as_rotation_matrix`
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
        rig: the :class:`cdpr_drake.model.rig.Rig` (mass, com, inertia_com, gravity).
        R: (3, 3) ^W R_B.  w: (3,) w_WB in world [rad/s].
        wrench: (6,) total non-gravity wrench [force (N); moment about O' (N m)],
            world frame (wires + aerodynamics). Gravity is added here.

    Returns:
        a_O (3,) acceleration of O' [m/s^2] and alpha (3,) angular acceleration
        [rad/s^2], both in world (:func:`cdpr_drake.model.formulas.body_accelerations`).
    """
    a = formulas.body_accelerations(formulas.matrix_tuple(np.asarray(R)), *w, *wrench,
                                    body_constants(rig))
    return np.array(a[:3]), np.array(a[3:])


def body_constants(rig) -> np.ndarray:
    """The rigid body's constants in the layout of :func:`cdpr_drake.model.formulas.body_accelerations`:
    com c_B (3) [m], I_c (9) [kg m^2], I_c^-1 (9), 1/m [1/kg], gravity (3) [m/s^2]."""
    inertia_c = np.array(rig.inertia_com, float)
    return np.concatenate([np.array(rig.com, float), inertia_c.ravel(),
                           np.linalg.inv(inertia_c).ravel(), [1.0 / float(rig.mass)],
                           np.array(rig.gravity, float)])


def _vec3(value, name, what):
    arr = np.asarray(value, float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} is {value!r}; pass 3 finite numbers: {what}")
    return arr


def _orthonormalised(Rm):
    u, _, vt = np.linalg.svd(Rm)
    return u @ vt


def _symbolic_roll_pitch_yaw(q, out):
    n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]) ** 0.5
    quat = Quaternion_[Expression](q[0] / n, q[1] / n, q[2] / n, q[3] / n)
    out[:] = RollPitchYaw_[Expression](quat).vector()


def _check_rig(rig, who):
    for attr in ("mass", "com", "inertia_com", "inertia_origin", "gravity"):
        if not hasattr(rig, attr):
            raise TypeError(f"{who}: rig has no attribute {attr!r}; pass the Rig from "
                            f"cdpr_drake.load_rig()")


@TemplateSystem.define("AircraftPlant_", T_list=[float, AutoDiffXd, Expression],
                       scope=sys.modules[__name__])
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
            - acceleration

        Inputs (world frame, [force (N) (3); moment about O' (N m) (3)]):
            wire_wrench: the wires' wrench ``J t`` (from ElasticWires).
            aero_wrench: the aerodynamic (wind) wrench ``W_e``.
        Outputs:
            state (13): ``[p_WO, q_WB (w,x,y,z), v_WO, w_WB]`` (module docstring).
            rpy (3): roll, pitch (the paper's beta), yaw [rad] of the normalised
                quaternion, pydrake's RollPitchYaw convention = the paper's Eq. 1.
            acceleration (6): ``[a_WO (3) m/s^2; alpha_WB (3) rad/s^2]``, world: the
                acceleration of O' and the angular acceleration the equations of motion
                give (the derivative of ``[v_WO, w_WB]``); what the balance's
                accelerometer senses.
        ``state`` and ``rpy`` depend on the state only; ``acceleration`` has direct
        feedthrough from both inputs.

        Continuous state: 13 *miscellaneous* variables (no q/v split: the
        quaternion rate is not the angular velocity, and pydrake cannot
        override MapQDotToVelocity, which the error-controlled integrators
        call). Default state: the rig's home pose at rest.

        Constructor: ``AircraftPlant(rig, quaternion_stabilization=10.0)``, the
        rig from :func:`cdpr_drake.load_rig` and lambda [1/s] >= 0.
        """

        def _construct(self, rig, quaternion_stabilization=10.0, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._dtype = dtype_of(T)
            _check_rig(rig, "AircraftPlant")
            lam = float(quaternion_stabilization)
            if not (np.isfinite(lam) and lam >= 0.0):
                raise ValueError(f"AircraftPlant: quaternion_stabilization is "
                                 f"{quaternion_stabilization!r}; pass a finite rate >= 0 [1/s] "
                                 f"(default 10)")
            self._rig = rig
            self._lambda = lam
            self._body = body_constants(rig)
            self._scratch = Scratch(T, AIRCRAFT_STATE_SIZE)
            self._rates = formula_for(T, formulas.rigid_body_rates)
            # Expression cannot branch: Drake's RollPitchYaw builds the if-then-else tree that
            # the formula's branches would need, and a symbolic |q|^2 cannot be checked.
            self._roll_pitch_yaw = (_symbolic_roll_pitch_yaw if T is Expression
                                    else formula_for(T, formulas.roll_pitch_yaw))
            self._check_quaternion = T is not Expression
            self._read_state = vector_reader(T)

            self._wire_wrench = self.DeclareVectorInputPort("wire_wrench", 6)
            self._aero_wrench = self.DeclareVectorInputPort("aero_wrench", 6)
            default = aircraft_state_vector(rig.home_position, rig.home_rotation())
            index = self.DeclareContinuousState(BasicVector_[T](default))
            self._state = self.DeclareStateOutputPort("state", index)
            self._rpy = self.DeclareVectorOutputPort(
                "rpy", 3, self._calc_rpy, prerequisites_of_calc={self.xc_ticket()})
            self._acceleration_scratch = Scratch(T, AIRCRAFT_STATE_SIZE)
            self.DeclareVectorOutputPort(
                "acceleration", 6, self._calc_acceleration,
                prerequisites_of_calc={self.xc_ticket(), self._wire_wrench.ticket(),
                                       self._aero_wrench.ticket()})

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
            derivatives.SetFromVector(self._state_rates(context, self._scratch))

        def _calc_acceleration(self, context, output):
            output.SetFromVector(self._state_rates(context, self._acceleration_scratch)[7:])

        def _state_rates(self, context, scratch):
            x = self._read_state(context.get_continuous_state_vector())
            out, = scratch.arrays
            n2 = self._rates(x, self._wire_wrench.Eval(context), self._aero_wrench.Eval(context),
                             self._body, self._lambda, out)
            if self._check_quaternion and not 0.0 < n2 < _INFINITY:
                raise RuntimeError(
                    f"AircraftPlant: the orientation quaternion in the state is "
                    f"{x[3:7].tolist()} at t = {context.get_time()} s, zero or not finite; "
                    f"set the state with set_aircraft_state() (a unit quaternion), or if a "
                    f"simulation diverged, reduce the integrator's step or accuracy")
            return out

        def _calc_rpy(self, context, output):
            out = np.empty(3, self._dtype)
            self._roll_pitch_yaw(context.get_continuous_state_vector().CopyToVector()[3:7], out)
            output.SetFromVector(out)

    return Impl


AircraftPlant = AircraftPlant_[None]
"""The float instantiation of :data:`AircraftPlant_`."""
