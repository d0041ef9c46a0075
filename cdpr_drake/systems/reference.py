"""Reference sources: the desired pose trajectory and the joint-space reference.

``desired_motion`` layout (19): [p_WO (3), quaternion w,x,y,z (4), V = [v_WO; w_WB] (6),
A = [a_WO; alpha_WB] (6)], world frame, true angular velocity.

``joint_reference`` layout (3m): [theta_d (m), theta_dot_d (m), theta_ddot_d (m)]
motor angles, rad; theta grows when the wire is reeled in.

The trajectory configs of a scenario, :class:`PitchRampTrajectory` (the default, the paper's
manoeuvre) and :class:`SplineTrajectory`, are registered for the ``trajectory`` slot here
(:mod:`cdpr_drake.blocks`); their build functions return pose trajectories that the library
wraps in a :class:`DesiredTrajectorySource`.
"""

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RotationMatrix
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from cdpr_drake import kernels
from cdpr_drake.blocks import register_block
from cdpr_drake.kinematics import WireKinematics, _kinematics_float, inverse_kinematics
from cdpr_drake.systems.wires import reference_lengths
from cdpr_drake.trajectory import PiecewisePolynomialPose, PitchRamp

__all__ = ["DesiredTrajectorySource", "JointSpaceReference", "MOTION_SIZE", "unpack_motion",
           "PitchRampTrajectory", "SplineTrajectory"]

MOTION_SIZE = 19


def unpack_motion(x):
    """(p, R, V, A) from a ``desired_motion`` vector (R from the normalised quaternion)."""
    x = np.asarray(x)
    if x.dtype == np.float64 and x.shape == (MOTION_SIZE,):
        R = np.empty((3, 3))
        kernels.rotation_matrix(x[3:7], R)
    else:
        q = x[3:7]
        R = RotationMatrix(Quaternion(q / np.linalg.norm(q))).matrix()
    return x[:3], R, x[7:13], x[13:19]


def _desired_kinematics(rig, p, R, V, A):
    """inverse_kinematics for (p, R, V, A) from :func:`unpack_motion` (R orthonormal by
    construction): the float core without re-validating R; the checked public function
    (and its error messages) for anything else."""
    out = _kinematics_float(rig, p, R, V, A) if R.dtype == np.float64 else None
    if out is None or not math.isfinite(p.sum()):
        return inverse_kinematics(rig, p, R, V, A)
    geo, l_dot, l_ddot = out
    return WireKinematics(geo, geo.lengths, l_dot, l_ddot)


class DesiredTrajectorySource(LeafSystem):
    """The desired pose trajectory as a function of time only.

    .. pydrake_system::

        name: DesiredTrajectorySource
        output_ports:
        - desired_motion
        - desired_rpy

    ``trajectory`` is any callable ``t -> PoseSample`` (see :mod:`cdpr_drake.trajectory`);
    when it also has ``motion_vector(t)`` and ``rpy(t)`` methods (e.g.
    :class:`~cdpr_drake.trajectory.PitchRamp`, in closed form) those give the outputs.
    ``desired_rpy`` (3) is roll, pitch, yaw [rad] for plotting.
    """

    def __init__(self, trajectory):
        super().__init__()
        self._trajectory = trajectory
        motion, rpy = getattr(trajectory, "motion_vector", None), getattr(trajectory, "rpy", None)
        self._motion_of = motion if callable(motion) else (lambda t: trajectory(t).motion_vector())
        self._rpy_of = rpy if callable(rpy) else (lambda t: trajectory(t).rpy)
        self.DeclareVectorOutputPort("desired_motion", MOTION_SIZE, self._calc_motion,
                                     prerequisites_of_calc={self.time_ticket()})
        self.DeclareVectorOutputPort("desired_rpy", 3, self._calc_rpy,
                                     prerequisites_of_calc={self.time_ticket()})

    @property
    def trajectory(self):
        return self._trajectory

    def _calc_motion(self, context, output):
        output.SetFromVector(self._motion_of(context.get_time()))

    def _calc_rpy(self, context, output):
        output.SetFromVector(self._rpy_of(context.get_time()))


class JointSpaceReference(LeafSystem):
    """Inverse kinematics plus the elastic pre-stretch of Eq. 16: theta_d from l_d and T_d.

    With l0_ref the unstretched lengths at theta = 0 (default: home-pose lengths),
    the unstretched length that gives tension T_d at geometric length l_d is
    l0_d = l_d EA / (EA + T_d), so theta_d = (l0_ref - l0_d) / r. Rates use
    l_dot_d = -J^T V and l_ddot_d = -J^T A - J_dot^T V scaled by EA / (EA + T_d)
    (T_d is held between tension-optimiser samples, so its rate is taken as zero).

    ``period`` = 0 evaluates the inverse kinematics at every evaluation of the output
    (every integrator stage). ``period`` > 0 keeps it off the integrator's path: at
    each sample t_k the block stores l, l_dot, l_ddot of the desired motion in discrete
    state, and between samples the geometric lengths follow their second-order Taylor
    polynomial l(t) = l_k + l_dot_k tau + l_ddot_k tau^2 / 2 (tau = t - t_k); the
    pre-stretch by the live T_d is applied as above. The hold error is at most
    max|d^3 l/dt^3| tau^3 / 6: below 1e-10 m at 100 Hz on the paper's pitch ramp.

    .. pydrake_system::

        name: JointSpaceReference
        input_ports:
        - desired_motion
        - desired_tension
        output_ports:
        - joint_reference
        - desired_wire_length
    """

    def __init__(self, rig, unstretched_length_at_zero=None, period=0.0):
        super().__init__()
        self._rig = rig
        m = rig.num_wires
        l0_ref = reference_lengths(rig, unstretched_length_at_zero)
        period = float(period)
        if not (np.isfinite(period) and period >= 0):
            raise ValueError(f"JointSpaceReference period is {period}; give 0 (continuous) or a "
                             f"positive sampling period [s]")
        self._l0_ref = l0_ref
        # Constants of kernels.held_joint_reference (period > 0): EA, r, l0_ref.
        self._hold_consts = np.ascontiguousarray(np.column_stack([
            np.asarray(rig.ea, float), np.asarray(rig.r, float), l0_ref]))
        self._period = period
        self._m = m
        self._zeros = np.zeros(m)
        self._motion = self.DeclareVectorInputPort("desired_motion", MOTION_SIZE)
        self._tension = self.DeclareVectorInputPort("desired_tension", m)
        if period == 0.0:
            self._ik = self.DeclareCacheEntry(
                "wire_kinematics",
                ValueProducer(allocate=lambda: AbstractValue.Make(None), calc=self._calc_ik),
                prerequisites_of_calc={self._motion.ticket()})
            length_prerequisites = {self._motion.ticket()}
        else:
            # [l (m), l_dot (m), l_ddot (m), t_k]
            self._held = self.DeclareDiscreteState(3 * m + 1)
            self.DeclareInitializationDiscreteUpdateEvent(self._sample)
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)
            length_prerequisites = {self.time_ticket(), self.discrete_state_ticket(self._held)}
        self.DeclareVectorOutputPort(
            "joint_reference", 3 * m, self._calc_joint_reference,
            prerequisites_of_calc=length_prerequisites | {self._tension.ticket()})
        self.DeclareVectorOutputPort(
            "desired_wire_length", m, self._calc_lengths,
            prerequisites_of_calc=length_prerequisites)

    @property
    def period(self) -> float:
        return self._period

    def initialize_state(self, context) -> None:
        """Sample the desired motion now (what Initialize() also does); no-op if continuous."""
        if self._period > 0:
            self._sample(context, context.get_mutable_discrete_state())

    def _calc_ik(self, context, value):
        p, R, V, A = unpack_motion(self._motion.Eval(context))
        value.set_value(_desired_kinematics(self._rig, p, R, V, A))

    def _sample(self, context, discrete_state):
        p, R, V, A = unpack_motion(self._motion.Eval(context))
        ik = _desired_kinematics(self._rig, p, R, V, A)
        discrete_state.get_mutable_vector(self._held).SetFromVector(np.concatenate([
            ik.lengths, ik.length_rates, ik.length_accelerations, [context.get_time()]]))

    def _wire_kinematics(self, context):
        """(l, l_dot, l_ddot) of the desired motion at the context's time."""
        if self._period == 0.0:
            ik = self._ik.Eval(context)
            return ik.lengths, ik.length_rates, ik.length_accelerations
        m = self._m
        x = context.get_discrete_state(self._held).get_value()
        tau = context.get_time() - x[3 * m]
        l, l_dot, l_ddot = x[:m], x[m:2 * m], x[2 * m:3 * m]
        return l + tau * (l_dot + 0.5 * tau * l_ddot), l_dot + tau * l_ddot, l_ddot

    def _held_reference(self, context, tension):
        """``(joint_reference (3m), l_d (m))`` of the Taylor hold (period > 0):
        :meth:`_wire_kinematics` and the pre-stretch by ``tension`` compiled
        (kernels.held_joint_reference)."""
        m = self._m
        held = context.get_discrete_state(self._held).get_value()
        out, lengths = np.empty(3 * m), np.empty(m)
        kernels.held_joint_reference(held, context.get_time() - held[3 * m], tension,
                                     self._hold_consts, out, lengths)
        return out, lengths

    def _calc_joint_reference(self, context, output):
        if self._period > 0.0:
            output.SetFromVector(self._held_reference(context, self._tension.Eval(context))[0])
            return
        lengths, rates, accelerations = self._wire_kinematics(context)
        T = self._tension.Eval(context)
        rig = self._rig
        scale = rig.ea / (rig.ea + T)
        theta = (self._l0_ref - lengths * scale) / rig.r
        theta_dot = -rates * scale / rig.r
        theta_ddot = -accelerations * scale / rig.r
        output.SetFromVector(np.concatenate([theta, theta_dot, theta_ddot]))

    def _calc_lengths(self, context, output):
        if self._period > 0.0:
            # l_d does not depend on the tension (not a prerequisite): any value will do.
            output.SetFromVector(self._held_reference(context, self._zeros)[1])
            return
        output.SetFromVector(self._wire_kinematics(context)[0])


# ---- scenario configs ----------------------------------------------------------------------

@dataclass
class PitchRampTrajectory:
    """beta_d(t) = beta_start + beta_rate t at a fixed position (m); None = the rig's home."""

    position: Optional[list[float]] = None
    beta_start: float = math.pi / 30
    beta_rate: float = -math.pi / 45


@dataclass
class SplineTrajectory:
    """Cubic spline (C2, zero end rates) through pose knots: times [s], positions [m], rpy [rad]."""

    times: list[float] = field(default_factory=list)
    positions: list[list[float]] = field(default_factory=list)
    rpy: list[list[float]] = field(default_factory=list)


def _validate_pitch_ramp(config: PitchRampTrajectory) -> None:
    def finite(x):
        return isinstance(x, (int, float)) and math.isfinite(x)

    if config.position is not None and (len(config.position) != 3 or not all(
            finite(x) for x in config.position)):
        raise ValueError(f"position is {config.position}; give 3 coordinates [m] or null for "
                         f"the rig's home position")
    for name in ("beta_start", "beta_rate"):
        if not finite(getattr(config, name)):
            raise ValueError(f"{name} is {getattr(config, name)}; give a finite number")


@register_block("trajectory", PitchRampTrajectory, validate=_validate_pitch_ramp)
def build_pitch_ramp(config: PitchRampTrajectory, rig) -> PitchRamp:
    position = rig.home_position if config.position is None else config.position
    return PitchRamp(position, config.beta_start, config.beta_rate)


def _validate_spline(config: SplineTrajectory) -> None:
    try:
        build_spline(config, None)
    except ValueError as e:
        raise ValueError(f"(times, positions, rpy) are invalid: {e}") from None


@register_block("trajectory", SplineTrajectory, validate=_validate_spline)
def build_spline(config: SplineTrajectory, rig) -> PiecewisePolynomialPose:
    return PiecewisePolynomialPose(config.times, config.positions, config.rpy)
