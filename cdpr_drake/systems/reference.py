"""Reference sources: the desired pose trajectory and the joint-space reference.

``desired_motion`` layout (19): [p_WO (3), quaternion w,x,y,z (4), V = [v_WO; w_WB] (6),
A = [a_WO; alpha_WB] (6)], world frame, true angular velocity.

``joint_reference`` layout (3m): [theta_d (m), theta_dot_d (m), theta_ddot_d (m)]
motor angles, rad; theta grows when the wire is reeled in (docs/model.md §9.1).

Both blocks are TemplateSystems over float and AutoDiffXd.

The trajectory configs of a scenario, :class:`PitchRampTrajectory` (the default, the paper's
manoeuvre) and :class:`SplineTrajectory`, are registered for the ``trajectory`` slot here
(:mod:`cdpr_drake.model.registry`); their build functions return pose trajectories that the library
wraps in a :class:`DesiredTrajectorySource`.
"""

import math
import sys
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem_, ValueProducer
from pydrake.systems.scalar_conversion import TemplateSystem

from cdpr_drake.model import formulas
from cdpr_drake.model.registry import contract_error, register_block, set_slot_adapter
from cdpr_drake.model.kinematics import trusted_inverse_kinematics
from cdpr_drake.model.scalars import (
    Scratch, dtype_of, formula_for, formula_for_dtype, formula_inputs, value_of, vector_reader)
from cdpr_drake.systems.wires import reference_lengths
from cdpr_drake.model.trajectory import PiecewisePolynomialPose, PitchRamp

__all__ = ["DesiredTrajectorySource", "DesiredTrajectorySource_", "JointSpaceReference",
           "JointSpaceReference_", "MOTION_SIZE", "unpack_motion", "PitchRampTrajectory",
           "SplineTrajectory", "wrap_pose_trajectory"]

MOTION_SIZE = 19


def unpack_motion(x):
    """(p, R, V, A) from a ``desired_motion`` vector (R from the normalised quaternion; float
    or AutoDiffXd entries)."""
    dtype, (x,) = formula_inputs(x)
    R = np.empty((3, 3), dtype=dtype)
    formula_for_dtype(formulas.rotation_matrix, dtype)(x[3:7], R)
    return x[:3], R, x[7:13], x[13:19]


@TemplateSystem.define("DesiredTrajectorySource_", T_list=[float, AutoDiffXd],
                       scope=sys.modules[__name__])
def DesiredTrajectorySource_(T):
    """Template over the scalar type; use :data:`DesiredTrajectorySource` (float)."""

    class Impl(LeafSystem_[T]):
        """The desired pose trajectory as a function of time only.

        .. pydrake_system::

            name: DesiredTrajectorySource
            output_ports:
            - desired_motion
            - desired_rpy

        ``trajectory`` is any callable ``t -> PoseSample`` (see :mod:`cdpr_drake.model.trajectory`);
        when it also has ``motion_vector(t)`` and ``rpy(t)`` methods (e.g.
        :class:`~cdpr_drake.model.trajectory.PitchRamp`, in closed form) those give the outputs.
        ``desired_rpy`` (3) is roll, pitch, yaw [rad] for plotting. The trajectory is a float
        function: in the AutoDiffXd instantiation the outputs are its values at the time's
        value, with zero derivatives.
        """

        def _construct(self, trajectory, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._trajectory = trajectory
            motion = getattr(trajectory, "motion_vector", None)
            rpy = getattr(trajectory, "rpy", None)
            self._motion_of = (motion if callable(motion)
                               else (lambda t: trajectory(t).motion_vector()))
            self._rpy_of = rpy if callable(rpy) else (lambda t: trajectory(t).rpy)
            self.DeclareVectorOutputPort("desired_motion", MOTION_SIZE, self._calc_motion,
                                         prerequisites_of_calc={self.time_ticket()})
            self.DeclareVectorOutputPort("desired_rpy", 3, self._calc_rpy,
                                         prerequisites_of_calc={self.time_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._trajectory, converter=converter)

        @property
        def trajectory(self):
            return self._trajectory

        def _calc_motion(self, context, output):
            output.SetFromVector(self._motion_of(value_of(context.get_time())))

        def _calc_rpy(self, context, output):
            output.SetFromVector(self._rpy_of(value_of(context.get_time())))

    return Impl


DesiredTrajectorySource = DesiredTrajectorySource_[None]
"""The float instantiation of :data:`DesiredTrajectorySource_`."""


@TemplateSystem.define("JointSpaceReference_", T_list=[float, AutoDiffXd],
                       scope=sys.modules[__name__])
def JointSpaceReference_(T):
    """Template over the scalar type; use :data:`JointSpaceReference` (float)."""

    class Impl(LeafSystem_[T]):
        """Inverse kinematics plus the elastic pre-stretch of Eq. 16: theta_d from l_d and T_d
        (docs/model.md §9.1, :func:`cdpr_drake.model.formulas.joint_reference`).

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

        def _construct(self, rig, unstretched_length_at_zero=None, period=0.0, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._dtype = dtype_of(T)
            self._rig = rig
            m = self._m = rig.num_wires
            l0_ref = reference_lengths(rig, unstretched_length_at_zero)
            period = float(period)
            if not (np.isfinite(period) and period >= 0):
                raise ValueError(f"JointSpaceReference period is {period}; give 0 (continuous) "
                                 f"or a positive sampling period [s]")
            self._l0_ref = l0_ref
            self._period = period
            # Constants of formulas.joint_reference: EA, r, l0_ref.
            self._wires = np.ascontiguousarray(np.column_stack([
                np.asarray(rig.ea, float), np.asarray(rig.r, float), l0_ref]))
            self._zeros = np.zeros(m)
            self._scratch = Scratch(T, 3 * m, m)
            self._motion = self.DeclareVectorInputPort("desired_motion", MOTION_SIZE)
            self._tension = self.DeclareVectorInputPort("desired_tension", m)
            if period == 0.0:
                self._reference = formula_for(T, formulas.joint_reference)
                self._ik = self.DeclareCacheEntry(
                    "wire_kinematics",
                    ValueProducer(allocate=lambda: AbstractValue.Make(None),
                                  calc=self._calc_ik),
                    prerequisites_of_calc={self._motion.ticket()})
                length_prerequisites = {self._motion.ticket()}
            else:
                self._held_reference = formula_for(T, formulas.held_joint_reference)
                self._read_held = vector_reader(T)
                # [l (m), l_dot (m), l_ddot (m), t_k]
                self._held = self.DeclareDiscreteState(3 * m + 1)
                self.DeclareInitializationDiscreteUpdateEvent(self._sample)
                self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)
                length_prerequisites = {self.time_ticket(),
                                        self.discrete_state_ticket(self._held)}
            self.DeclareVectorOutputPort(
                "joint_reference", 3 * m, self._calc_joint_reference,
                prerequisites_of_calc=length_prerequisites | {self._tension.ticket()})
            self.DeclareVectorOutputPort(
                "desired_wire_length", m, self._calc_lengths,
                prerequisites_of_calc=length_prerequisites)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._rig, other._l0_ref, other._period, converter=converter)

        @property
        def period(self) -> float:
            return self._period

        def initialize_state(self, context) -> None:
            """Sample the desired motion now (what Initialize() also does); no-op if
            continuous."""
            if self._period > 0:
                self._sample(context, context.get_mutable_discrete_state())

        def _inverse_kinematics(self, context):
            p, R, V, A = unpack_motion(self._motion.Eval(context))
            return trusted_inverse_kinematics(self._rig, p, R, V, A)

        def _calc_ik(self, context, value):
            value.set_value(self._inverse_kinematics(context))

        def _sample(self, context, discrete_state):
            ik = self._inverse_kinematics(context)
            held = np.empty(3 * self._m + 1, self._dtype)
            held[:self._m] = ik.lengths
            held[self._m:2 * self._m] = ik.length_rates
            held[2 * self._m:3 * self._m] = ik.length_accelerations
            held[3 * self._m] = context.get_time()
            discrete_state.get_mutable_vector(self._held).SetFromVector(held)

        def _reference_and_lengths(self, context, tension):
            """``(joint_reference (3m), l_d (m))`` at the context's time, in this thread's
            scratch buffers (copied out by the caller before it returns)."""
            out, lengths = self._scratch.arrays
            if self._period == 0.0:
                ik = self._ik.Eval(context)
                self._reference(ik.lengths, ik.length_rates, ik.length_accelerations, tension,
                                self._wires, out)
                return out, ik.lengths
            held = self._read_held(context.get_discrete_state(self._held))
            # tau as a Python scalar: numba's dispatcher types a numpy scalar argument
            # through its slow path (~1 us more per call).
            self._held_reference(held, context.get_time() - held.item(3 * self._m), tension,
                                 self._wires, out, lengths)
            return out, lengths

        def _calc_joint_reference(self, context, output):
            output.SetFromVector(
                self._reference_and_lengths(context, self._tension.Eval(context))[0])

        def _calc_lengths(self, context, output):
            # l_d does not depend on the tension (not a prerequisite): any value will do.
            output.SetFromVector(self._reference_and_lengths(context, self._zeros)[1])

    return Impl


JointSpaceReference = JointSpaceReference_[None]
"""The float instantiation of :data:`JointSpaceReference_`."""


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


def wrap_pose_trajectory(result, reg, rig):
    """The trajectory slot's adapter (:func:`cdpr_drake.model.registry.set_slot_adapter`): a pose
    trajectory (callable t -> PoseSample) a build function returns becomes a
    DesiredTrajectorySource, probed once at t = 0 so that a wrong return value is named now,
    not mid-run."""
    m = rig.num_wires
    if not callable(result):
        raise contract_error("trajectory", reg, m, f"returned a {type(result).__name__} "
                                                   f"({result!r}), neither a Drake System nor "
                                                   f"a pose trajectory (a callable t -> "
                                                   f"PoseSample)")
    source = DesiredTrajectorySource(result)
    context = source.CreateDefaultContext()
    try:
        motion = source.GetOutputPort("desired_motion").Eval(context)
        source.GetOutputPort("desired_rpy").Eval(context)
    except Exception as e:  # noqa: BLE001 -- any failure of the user's callable is reported
        raise contract_error("trajectory", reg, m, f"its pose trajectory failed at t = 0 s: "
                                                   f"{type(e).__name__}: {e}; a pose trajectory "
                                                   f"returns a cdpr_drake.model.trajectory.PoseSample"
                             ) from e
    if not all(math.isfinite(x) for x in motion):
        raise contract_error("trajectory", reg, m, f"its pose trajectory gives a non-finite "
                                                   f"desired motion at t = 0 s: {list(motion)}")
    return source


set_slot_adapter("trajectory", wrap_pose_trajectory)
