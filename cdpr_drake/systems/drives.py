"""The m motor-reducer-winch drive units (the paper's Eq. 12).

Drive i, on the motor shaft (SI)::

    a_i theta_dd_i + c_i theta_d_i + r_i t_i = tau_i,sat
    tau_i,sat = clip(tau_i, tau_min_i, tau_max_i)

``theta_i`` [rad] is the motor angle, growing when wire i is reeled in (the
wire's unstretched length is ``l0_i = l0_ref_i - r_i theta_i``, see
:mod:`cdpr_drake.systems.wires`), ``t_i`` [N] the wire tension, ``a_i``
[kg m^2] the equivalent inertia, ``c_i`` [N m s] the equivalent viscosity and
``r_i`` [m/rad] the wire length per motor radian (winch radius / reducer
ratio). The commanded torque ``tau_i`` [N m] saturates at the rig's motor
limits inside the block: that is a physical limit, not a controller choice.
"""

from __future__ import annotations

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cdpr_drake.model import formulas
from cdpr_drake.model.scalars import (
    Scratch, SplitScratch, dtype_of, float_values, formula_for, formula_inputs, vector_reader)

__all__ = ["DriveUnits", "DriveUnits_", "drive_constants", "drive_state_vector",
           "saturate_torque"]


def saturate_torque(tau, tau_min, tau_max):
    """``(tau_sat, saturated)``: the torques clipped to [tau_min, tau_max] and
    1.0 where the command was outside the limits, else 0.0 (element-wise,
    :func:`cdpr_drake.model.formulas.saturate`; float, AutoDiffXd or Expression entries)."""
    dtype, (tau,) = formula_inputs(tau)
    pairs = [formulas.saturate(u, lo, hi) for u, lo, hi in zip(tau, tau_min, tau_max)]
    return (np.array([p[0] for p in pairs], dtype=dtype),
            np.array([p[1] for p in pairs], dtype=dtype))


def drive_state_vector(theta, theta_dot=None) -> np.ndarray:
    """The 2m drive state ``[theta (m), theta_dot (m)]`` (float)."""
    theta = np.asarray(theta, float).ravel()
    theta_dot = np.zeros_like(theta) if theta_dot is None else np.asarray(theta_dot, float).ravel()
    if theta_dot.shape != theta.shape:
        raise ValueError(f"theta_dot has {theta_dot.size} values but theta has {theta.size}; "
                         f"pass one motor rate [rad/s] per motor angle")
    return np.concatenate([theta, theta_dot])


def drive_constants(rig) -> np.ndarray:
    """The (m, 5) drive constants of :func:`cdpr_drake.model.formulas.drive_rates`: tau_min,
    tau_max [N m], c [N m s], r [m/rad], 1/a [1/(kg m^2)], checked."""
    arrays = {}
    m = rig.num_wires
    for key in ("a", "c", "r", "tau_min", "tau_max"):
        arr = np.array(getattr(rig, key), float)
        if arr.shape != (m,):
            raise ValueError(f"DriveUnits: rig.{key} has shape {arr.shape}; it needs one value "
                             f"per wire ({m})")
        arrays[key] = arr
    if np.any(arrays["a"] <= 0):
        raise ValueError(f"DriveUnits: rig.a (drive inertia) is {arrays['a']}; every entry must be "
                         f"> 0 kg m^2")
    if np.any(arrays["tau_min"] >= arrays["tau_max"]):
        raise ValueError(f"DriveUnits: rig.tau_min {arrays['tau_min']} is not below rig.tau_max "
                         f"{arrays['tau_max']}; fix the torque limits")
    return np.ascontiguousarray(np.column_stack(
        [arrays["tau_min"], arrays["tau_max"], arrays["c"], arrays["r"], 1.0 / arrays["a"]]))


@TemplateSystem.define("DriveUnits_", T_list=[float, AutoDiffXd, Expression],
                       scope=sys.modules[__name__])
def DriveUnits_(T):
    """Template over the scalar type; use :data:`DriveUnits` (float)."""

    class Impl(LeafSystem_[T]):
        """The m drive units of Eq. 12 with torque saturation.

        .. pydrake_system::

            name: DriveUnits
            input_ports:
            - torque
            - wire_tension
            - motor_free (with fault_inputs)
            - reel_locked (with fault_inputs)
            output_ports:
            - state
            - applied_torque
            - torque_saturated
            - saturated_time
            - continuous_state
            - applied_and_saturated

        Inputs:
            torque (m): commanded motor torques [N m].
            wire_tension (m): wire tensions [N] (from ElasticWires).
            motor_free (m), reel_locked (m): declared with ``fault_inputs=True`` only
                (docs/model.md §13). Where ``motor_free`` > 0.5 the motor applies no torque
                (the command is replaced by 0 before the saturation). Where ``reel_locked``
                > 0.5 the reel cannot turn: theta is held and the ``state`` output reports
                theta_dot = 0 (the stored velocity state is frozen, not the reel's speed).
                Both are fault flags, read at their float values.
        Outputs:
            state (2m): ``[theta (m) [rad], theta_dot (m) [rad/s]]``; no direct
                feedthrough.
            applied_torque (m): the saturated torque [N m] actually applied;
                direct feedthrough from ``torque`` only.
            torque_saturated (m): 1.0 where the command is outside
                [tau_min, tau_max], else 0.0; direct feedthrough from ``torque`` only.
            saturated_time (m): how long [s] drive i's command has been outside its
                limits since the start (the integral of torque_saturated, so saturation
                between log samples counts too); no direct feedthrough.
            continuous_state (3m): ``[theta, theta_dot, saturated_time]``, the continuous
                state itself (computed by Drake without a Python callback); with a locked
                reel its theta_dot is the frozen velocity state, not ``state``'s 0.
            applied_and_saturated (2m): ``[applied_torque, torque_saturated]`` in one vector
                (one evaluation of the saturation for the two; the rig splits it with a
                Demultiplexer).

        Continuous state (3m): m generalized positions theta, m velocities theta_dot,
        then m miscellaneous states, the saturated times; default zero. (A state, not a
        per-step event: an event would update the discrete state at every integrator step,
        which costs more than the whole derivative of this block.) A linearisation of a
        diagram with this block has m pure integrators (the saturated times), decoupled from
        the rest: drop those states from it. Constructor:
        ``DriveUnits(rig, fault_inputs=False)``, using ``rig.a, rig.c, rig.r, rig.tau_min,
        rig.tau_max``.
        """

        def _construct(self, rig, fault_inputs=False, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._dtype = dtype_of(T)
            if not hasattr(rig, "num_wires"):
                raise TypeError("DriveUnits: rig has no attribute 'num_wires'; pass the Rig from "
                                "cdpr_drake.load_rig()")
            self._rig = rig
            self._m = m = rig.num_wires
            self._drives = drive_constants(rig)
            self._rates = formula_for(T, formulas.drive_rates)
            self._saturation = formula_for(T, formulas.applied_torque)
            self._scratch = Scratch(T, 3 * m)
            self._read_state = vector_reader(T)
            self._limits = SplitScratch(T, (m, m))

            self._torque = self.DeclareVectorInputPort("torque", m)
            self._tension = self.DeclareVectorInputPort("wire_tension", m)
            self._free = self._locked = None
            xc = {self.xc_ticket()}
            only_torque = {self._torque.ticket()}
            state_inputs = set(xc)
            if fault_inputs:
                self._free = self.DeclareVectorInputPort("motor_free", m)
                self._locked = self.DeclareVectorInputPort("reel_locked", m)
                only_torque.add(self._free.ticket())
                state_inputs.add(self._locked.ticket())
            continuous = self.DeclareContinuousState(m, m, m)
            self._state = self.DeclareVectorOutputPort(
                "state", 2 * m, self._calc_state, prerequisites_of_calc=state_inputs)
            self._applied = self.DeclareVectorOutputPort(
                "applied_torque", m, self._calc_applied_torque, prerequisites_of_calc=only_torque)
            self._saturated = self.DeclareVectorOutputPort(
                "torque_saturated", m, self._calc_saturated, prerequisites_of_calc=only_torque)
            self.DeclareVectorOutputPort("saturated_time", m, self._calc_saturated_time,
                                         prerequisites_of_calc=xc)
            # The whole continuous state [theta, theta_dot, saturated time] computed by Drake
            # (no Python callback): the rig splits it into state and saturated_time with a
            # Demultiplexer, a callback fewer on every derivative evaluation.
            self.DeclareStateOutputPort("continuous_state", continuous)
            # The two torque outputs at once, for a rig that splits them with a Demultiplexer:
            # one Python callback per log sample instead of two.
            self.DeclareVectorOutputPort("applied_and_saturated", 2 * m,
                                         self._calc_applied_and_saturated,
                                         prerequisites_of_calc=only_torque)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._rig, other._free is not None, converter=converter)

        @property
        def rig(self):
            return self._rig

        @property
        def num_drives(self):
            return self._m

        def set_drive_state(self, context, theta, theta_dot=None, saturated_time=None):
            """Write motor angles [rad] and rates [rad/s] into ``context``, and the saturated
            times [s] when given (None leaves them as they are)."""
            x = drive_state_vector(theta, theta_dot)
            if x.size != 2 * self._m:
                raise ValueError(f"DriveUnits: theta has {x.size // 2} values; pass {self._m}")
            state = self.GetMyMutableContextFromRoot(context).get_mutable_continuous_state()
            state.get_mutable_generalized_position().SetFromVector(x[:self._m])
            state.get_mutable_generalized_velocity().SetFromVector(x[self._m:])
            if saturated_time is not None:
                z = np.broadcast_to(np.asarray(saturated_time, float), (self._m,))
                state.get_mutable_misc_continuous_state().SetFromVector(z)

        def _commanded_torque(self, context):
            """The torque command, zero where the motor has failed free (docs/model.md §13)."""
            torque = self._torque.Eval(context)
            if self._free is not None:
                free = float_values(self._free.Eval(context)) > 0.5
                if free.any():
                    torque = torque * np.where(free, 0.0, 1.0)
            return torque

        def _locked_reels(self, context):
            """Flags (m) of the reels that cannot turn, or None."""
            if self._locked is None:
                return None
            locked = float_values(self._locked.Eval(context)) > 0.5
            return locked if locked.any() else None

        def DoCalcTimeDerivatives(self, context, derivatives):
            out, = self._scratch.arrays
            x = self._read_state(context.get_continuous_state_vector())
            if self._free is None:
                self._rates(x, self._torque.Eval(context), self._tension.Eval(context),
                            self._drives, out)
                derivatives.SetFromVector(out)
                return
            self._rates(x, self._commanded_torque(context), self._tension.Eval(context),
                        self._drives, out)
            locked = self._locked_reels(context)
            if locked is not None:  # a locked reel holds theta: theta_dot = theta_ddot = 0
                m = self._m
                for i in np.flatnonzero(locked):
                    out[i], out[m + i] = 0.0 * out[i], 0.0 * out[m + i]
            derivatives.SetFromVector(out)

        def _calc_state(self, context, output):
            x = context.get_continuous_state_vector().CopyToVector()[:2 * self._m]
            locked = self._locked_reels(context)
            if locked is not None:
                for i in np.flatnonzero(locked):
                    x[self._m + i] = 0.0 * x[self._m + i]
            output.SetFromVector(x)

        def _calc_saturated_time(self, context, output):
            output.SetFromVector(context.get_continuous_state_vector().CopyToVector()[2 * self._m:])

        def _applied_and_flags(self, context):
            """(applied torque, saturation flags): views of this thread's
            ``applied_and_saturated`` buffer (copied out by the caller before it returns)."""
            applied, flags = self._limits.parts
            self._saturation(self._commanded_torque(context), self._drives, applied, flags)
            return applied, flags

        def _calc_applied_torque(self, context, output):
            output.SetFromVector(self._applied_and_flags(context)[0])

        def _calc_saturated(self, context, output):
            output.SetFromVector(self._applied_and_flags(context)[1])

        def _calc_applied_and_saturated(self, context, output):
            self._applied_and_flags(context)
            output.SetFromVector(self._limits.whole)

    return Impl


DriveUnits = DriveUnits_[None]
"""The float instantiation of :data:`DriveUnits_`."""
