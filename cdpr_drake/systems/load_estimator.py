"""AeroLoadEstimator: the aerodynamic load on the model, measured from the wire tensions.

The body's Newton-Euler equations (docs/model.md §4) solved for the aerodynamic wrench
(§14, :func:`cdpr_drake.model.formulas.aero_load_estimate`)::

    W_aero = M(X) A + b(X, V) - W_g(X) - J(X) t

with the measured tensions t and a pose estimate X with its velocity V and acceleration A.
Two pose sources, chosen by the config's YAML tag:

* :class:`DesiredPose` -- X, V, A of the ``desired_motion``: what the paper's controller takes
  the pose to be. Exact only as far as the body tracks.
* :class:`ForwardKinematicsPose` -- X from the measured motor angles and tensions: the wire
  lengths ``l = (l0_ref - r theta) (1 + t / EA)`` (the unstretched length from the reel, then
  the stretch, :func:`~cdpr_drake.model.formulas.reconstructed_wire_lengths`; without
  ``stretch_compensation`` the lengths are the unstretched ones, short by t l0 / EA, 6.4 mm on
  a 0.6 m wire at 1 kN), then least-squares forward kinematics warm-started from the previous
  sample's pose (:func:`~cdpr_drake.model.formulas.forward_kinematics_least_squares`: measured
  lengths of more wires than degrees of freedom are never consistent, so it fits them in the
  least-squares sense). V and A from the desired motion (``acceleration: desired``), from
  the successive poses by a filtered difference (``filtered_difference``: two first-order
  low-passes at ``filter_bandwidth``, :func:`~cdpr_drake.model.formulas.filtered_motion_difference`),
  or A from the balance's accelerometer resolved at the estimated attitude and V from the
  desired motion (``accelerometer``, :func:`~cdpr_drake.model.formulas.acceleration_from_reading`):
  the one source that holds where the body's acceleration is not the desired one, as when the
  wind starts on a body balanced without it.

The block samples its inputs every ``period`` from t0 and holds the estimate in discrete state.
Its initialization stores the desired motion (the first forward kinematics starts from the
desired pose, the filter from the desired V and A) and no estimate (NaN): sampled sensors
initialise at the same instant, and Drake evaluates the discrete updates of one instant from
the state before them, so their readings are not there yet. For the same reason a sampled
sensor at the estimator's period is read one period late; a logger at that period records the
estimate of t_k at t_(k+1).

A TemplateSystem over float and AutoDiffXd: the AutoDiffXd instantiation runs the same
formulas, forward kinematics included, so the estimate carries its derivatives with respect to
the measured tensions and angles (the Gauss-Newton iteration converges to the implicit-function
derivative). The two configs are registered for the ``estimator`` slot here.
"""

import copy
import sys
from dataclasses import dataclass

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cdpr_drake.model import formulas
from cdpr_drake.model.checks import is_finite_number
from cdpr_drake.model.registry import register_block
from cdpr_drake.model.dynamics import inertia_constants
from cdpr_drake.model.scalars import dtype_of, formula_for, value_of, vector_reader
from cdpr_drake.systems.reference import MOTION_SIZE
from cdpr_drake.systems.sensors import first_order_pole
from cdpr_drake.systems.wires import reference_lengths

__all__ = ["DesiredPose", "ForwardKinematicsPose", "AeroLoadEstimator", "AeroLoadEstimator_",
           "ACCELERATION_SOURCES"]

ACCELERATION_SOURCES = ("desired", "filtered_difference", "accelerometer")


@dataclass
class DesiredPose:
    """Pose source (a): the desired pose, velocity and acceleration, sampled every
    ``period`` [s]."""

    period: float = 0.002


@dataclass
class ForwardKinematicsPose:
    """Pose source (b): forward kinematics of the wire lengths reconstructed from the motor
    angles, stretched by the measured tensions (``stretch_compensation``), sampled every
    ``period`` [s]; V and A from ``acceleration``: "desired" (the desired motion's),
    "filtered_difference" (of the estimated poses, each of its two first-order low-passes
    at ``filter_bandwidth`` [Hz]) or "accelerometer" (A from the balance's accelerometer, V
    the desired motion's). The forward kinematics stops at a Gauss-Newton step below
    ``tolerance`` [m, rad] and fails after ``max_iterations``."""

    period: float = 0.002
    stretch_compensation: bool = True
    acceleration: str = "desired"
    filter_bandwidth: float = 20.0
    tolerance: float = 1e-12
    max_iterations: int = 20


def _positive(value) -> bool:
    return is_finite_number(value) and value > 0


def _validate_desired(config: DesiredPose) -> None:
    if not _positive(config.period):
        raise ValueError(f"DesiredPose.period is {config.period!r}; give the sampling period "
                         f"[s] > 0")


def _validate_forward_kinematics(config: ForwardKinematicsPose) -> None:
    for name, unit in (("period", "s"), ("filter_bandwidth", "Hz"), ("tolerance", "m, rad")):
        if not _positive(getattr(config, name)):
            raise ValueError(f"ForwardKinematicsPose.{name} is {getattr(config, name)!r}; give "
                             f"a value > 0 [{unit}]")
    if config.acceleration not in ACCELERATION_SOURCES:
        raise ValueError(f"ForwardKinematicsPose.acceleration is {config.acceleration!r}; use "
                         f"one of {list(ACCELERATION_SOURCES)}")
    n = config.max_iterations
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"ForwardKinematicsPose.max_iterations is {n!r}; give an integer >= 1")
    if not isinstance(config.stretch_compensation, bool):
        raise ValueError(f"ForwardKinematicsPose.stretch_compensation is "
                         f"{config.stretch_compensation!r}; give true or false")


@TemplateSystem.define("AeroLoadEstimator_", T_list=[float, AutoDiffXd],
                       scope=sys.modules[__name__])
def AeroLoadEstimator_(T):
    """Template over the scalar type; use :data:`AeroLoadEstimator` (float)."""

    class Impl(LeafSystem_[T]):
        """The aerodynamic wrench on the model from the balance's measurements, sampled.

        .. pydrake_system::

            name: AeroLoadEstimator
            input_ports:
            - measured_tension
            - measured_angle
            - measured_acceleration
            - desired_motion
            output_ports:
            - estimated_aero_wrench
            - estimated_motion
            - length_residual

        ``measured_tension`` (m) [N]; ``measured_angle`` (m) motor angles [rad], declared with
        :class:`ForwardKinematicsPose` only; ``measured_acceleration`` (6) the accelerometer's
        [f_B m/s^2; alpha_B rad/s^2], body axes, declared with ``acceleration:
        accelerometer`` only; ``desired_motion`` (19) [p, quaternion wxyz, V, A], world.
        ``estimated_aero_wrench`` (6) [force N; moment about O' N m], world;
        ``estimated_motion`` (19) the pose, velocity and acceleration used, laid out as
        ``desired_motion``; ``length_residual`` (m) [m], with :class:`ForwardKinematicsPose`
        only, the wire lengths at the estimated pose minus the measured ones, l(X̂) - l̂: the
        part of the measurements no pose explains (docs/model.md §14.5). No direct
        feedthrough; no estimate and no residual (NaN) before the first periodic sample.

        Discrete state groups: 0 the wrench (6), 1 the motion (19), 2 with FK the residual
        (m). Constructor:
        ``AeroLoadEstimator(rig, config, unstretched_length_at_zero=None)``; l0_ref [m] as
        the ElasticWires block's (default: the wire lengths at the home pose).

        Raises (while updating) RuntimeError, naming the time and the measured lengths, when
        the forward kinematics does not converge.
        """

        def _construct(self, rig, config=None, unstretched_length_at_zero=None,
                       converter=None):
            LeafSystem_[T].__init__(self, converter)
            config = ForwardKinematicsPose() if config is None else copy.deepcopy(config)
            if isinstance(config, ForwardKinematicsPose):
                _validate_forward_kinematics(config)
            elif isinstance(config, DesiredPose):
                _validate_desired(config)
            else:
                raise TypeError(f"AeroLoadEstimator: config is a {type(config).__name__}; pass "
                                f"a DesiredPose or a ForwardKinematicsPose")
            self._rig, self._config = rig, config
            m = self._m = rig.num_wires
            self._l0_ref = reference_lengths(rig, unstretched_length_at_zero)
            self._fk = isinstance(config, ForwardKinematicsPose)
            self._filtered = self._fk and config.acceleration == "filtered_difference"
            self._accelerometer = self._fk and config.acceleration == "accelerometer"
            self._gravity = np.array(rig.gravity, float)
            self._pole = (first_order_pole(config.filter_bandwidth, config.period)
                          if self._filtered else 0.0)
            self._attachments = np.ascontiguousarray(rig.attachments, float)
            self._pulleys = np.ascontiguousarray(rig.pulleys, float)
            self._inertia = inertia_constants(rig)
            # Constants of formulas.reconstructed_wire_lengths: EA, r, l0_ref.
            self._wires = np.ascontiguousarray(np.column_stack([
                np.asarray(rig.ea, float), np.asarray(rig.r, float), self._l0_ref]))
            self._estimate = formula_for(T, formulas.aero_load_estimate)
            self._rotation = formula_for(T, formulas.rotation_matrix)
            self._lengths = formula_for(T, formulas.reconstructed_wire_lengths)
            self._solve_pose = formula_for(T, formulas.forward_kinematics_least_squares)
            self._difference = formula_for(T, formulas.filtered_motion_difference)
            self._quaternion = formula_for(T, formulas.rotation_quaternion)
            self._from_reading = formula_for(T, formulas.acceleration_from_reading)
            self._read = vector_reader(T)
            dtype = dtype_of(T)
            # Scratch the formulas write into (SetFromVector copies what is kept).
            self._scratch = {
                "geometry": np.empty((formulas.WIRE_GEOMETRY_ROWS, m), dtype),
                "work": np.empty((6, 7), dtype), "lengths": np.empty(m, dtype),
                "p": np.empty(3, dtype), "R": np.empty((3, 3), dtype),
                "R_seed": np.empty((3, 3), dtype), "R_prev": np.empty((3, 3), dtype),
                "wrench": np.empty(6, dtype), "motion": np.empty(MOTION_SIZE, dtype)}
            self._zero = np.zeros(6)

            self._tension = self.DeclareVectorInputPort("measured_tension", m)
            self._angle = (self.DeclareVectorInputPort("measured_angle", m) if self._fk
                           else None)
            self._measured_acceleration = (
                self.DeclareVectorInputPort("measured_acceleration", 6)
                if self._accelerometer else None)
            self._desired = self.DeclareVectorInputPort("desired_motion", MOTION_SIZE)
            self._wrench_state = self.DeclareDiscreteState(6)
            self._motion_state = self.DeclareDiscreteState(MOTION_SIZE)
            self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
            self.DeclarePeriodicDiscreteUpdateEvent(config.period, 0.0, self._update)
            self._residual_state = self.DeclareDiscreteState(m) if self._fk else None
            self.DeclareStateOutputPort("estimated_aero_wrench", self._wrench_state)
            self.DeclareStateOutputPort("estimated_motion", self._motion_state)
            if self._fk:
                self.DeclareStateOutputPort("length_residual", self._residual_state)
                self._residual = np.empty(m, dtype)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._rig, other._config, other._l0_ref,
                            converter=converter)

        @property
        def config(self):
            return copy.deepcopy(self._config)

        def _initialize(self, context, discrete_state):
            # Sampled sensors initialise at the same instant, from their default state: their
            # readings are not there yet. The first estimate is the periodic sample at t0.
            discrete_state.get_mutable_vector(self._wrench_state).SetFromVector(
                np.full(6, np.nan))
            discrete_state.get_mutable_vector(self._motion_state).SetFromVector(
                self._desired.Eval(context))
            if self._fk:
                discrete_state.get_mutable_vector(self._residual_state).SetFromVector(
                    np.full(self._m, np.nan))

        def _update(self, context, discrete_state):
            self._sample(context, discrete_state, self._desired.Eval(context),
                         self._read(context.get_discrete_state(self._motion_state)))

        def _sample(self, context, discrete_state, desired, previous):
            """One estimate from the inputs; ``previous`` (19) is the last sample's motion
            (the desired motion at initialization): the forward kinematics' seed and the
            filter's state."""
            s = self._scratch
            motion = s["motion"]
            tension = self._tension.Eval(context)
            if self._fk:
                p, R = s["p"], s["R"]
                self._pose_from_measurements(context, tension, previous, p, R)
                motion[:3] = p
                self._quaternion(R, motion[3:7])
                if self._filtered:
                    R_prev = s["R_prev"]
                    self._rotation(previous[3:7], R_prev)
                    self._difference(p, R, previous[:3], R_prev, previous[7:13],
                                     previous[13:19], self._pole, self._config.period,
                                     motion[7:13], motion[13:19])
                elif self._accelerometer:
                    motion[7:13] = desired[7:13]
                    self._from_reading(R, self._measured_acceleration.Eval(context),
                                       self._gravity, motion[13:19])
                else:
                    motion[7:] = desired[7:]
            else:
                motion[:] = desired
                p, R = motion[:3], s["R"]
                self._rotation(motion[3:7], R)
            wrench = s["wrench"]
            self._estimate(p, R, motion[7:13], motion[13:19], tension, self._attachments,
                           self._pulleys, self._inertia, s["geometry"], wrench)
            discrete_state.get_mutable_vector(self._wrench_state).SetFromVector(wrench)
            discrete_state.get_mutable_vector(self._motion_state).SetFromVector(motion)
            if self._fk:
                # The estimate's wire kinematics at the estimated pose left the lengths there.
                residual = self._residual
                residual[:] = s["geometry"][formulas.ROW_LENGTH] - s["lengths"]
                discrete_state.get_mutable_vector(self._residual_state).SetFromVector(residual)

        def _pose_from_measurements(self, context, tension, previous, p, R):
            s, config = self._scratch, self._config
            lengths, R_seed = s["lengths"], s["R_seed"]
            self._lengths(self._angle.Eval(context), tension, self._wires,
                          config.stretch_compensation, lengths)
            self._rotation(previous[3:7], R_seed)
            code = self._solve_pose(previous[:3], R_seed, lengths, self._attachments,
                                    self._pulleys, config.tolerance, config.max_iterations,
                                    s["geometry"], s["work"], self._zero, p, R)
            if code > 0:
                return
            time = value_of(context.get_time())
            measured = [round(value_of(v), 9) for v in lengths]
            if code == formulas.FK_NOT_CONVERGED:
                why = (f"did not converge in {config.max_iterations} Gauss-Newton steps "
                       f"(ForwardKinematicsPose.max_iterations, tolerance {config.tolerance} "
                       f"m)")
            elif code == formulas.FK_SINGULAR:
                why = "met a pose where J J^T is singular"
            else:
                why = (f"met a pose where wire {self._rig.wire_names[-3 - code]} has zero "
                       f"length")
            raise RuntimeError(
                f"AeroLoadEstimator: forward kinematics at t = {time:.6g} s {why}, from the "
                f"measured wire lengths {measured} m (reconstructed from measured_angle and "
                f"measured_tension): check the encoder and tension readings, or the seed pose "
                f"(the previous estimate, the desired pose at the start)")

    return Impl


AeroLoadEstimator = AeroLoadEstimator_[None]
"""The float instantiation of :data:`AeroLoadEstimator_`."""


# ---- the estimator slot ----------------------------------------------------------------------

@register_block("estimator", ForwardKinematicsPose, validate=_validate_forward_kinematics)
def build_forward_kinematics_estimator(config: ForwardKinematicsPose, rig):
    return AeroLoadEstimator(rig, config)


@register_block("estimator", DesiredPose, validate=_validate_desired)
def build_desired_pose_estimator(config: DesiredPose, rig):
    return AeroLoadEstimator(rig, config)
