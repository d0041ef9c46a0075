"""Joint-space controllers of the drive motors (docs/model.md §9.2).

:class:`PdFeedforwardController` is the paper's Eq. 17,

    tau = A theta_ddot_d + C theta_dot_d + r T_d + Kp (theta_d - theta) + Kd (theta_dot_d - theta_dot),

and :class:`PdController` the same servo without the feed-forward terms (a baseline), both
:func:`cdpr_drake.model.formulas.servo_torque`. Both are continuous (``servo_period = 0``, direct
feedthrough) or sampled with a zero-order hold every ``servo_period`` seconds (samples at
t = 0, T, 2T, ... and at initialization), with the torque held in discrete state (no direct
feedthrough). With the paper's gains a 100 Hz sampled servo is unstable on these drives
(docs/model.md §9.4), so sampled servos must run at 1 kHz or faster; the constructor refuses
slower ones.

Ports (m wires): ``joint_reference`` (3m) [theta_d, theta_dot_d, theta_ddot_d] rad,
rad/s, rad/s^2; ``desired_tension`` (m) N; ``drive_state`` (2m) [theta, theta_dot];
output ``torque`` (m) N m at the motor shafts, before the drives' saturation.

Both are TemplateSystems over float, AutoDiffXd and Expression (the law has no branch).
Their scenario configs, :class:`PdFeedforwardConfig` (the default) and :class:`PdConfig`, are
registered for the ``controller`` slot here (:mod:`cdpr_drake.model.registry`).
"""

import math
import sys
from dataclasses import dataclass, field

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cdpr_drake.model import formulas
from cdpr_drake.model.registry import register_block
from cdpr_drake.model.scalars import Scratch, formula_for, formula_for_dtype, formula_inputs

__all__ = ["PdFeedforwardController", "PdFeedforwardController_", "PdController",
           "PdController_", "PdFeedforwardConfig", "PdConfig", "MAX_SERVO_PERIOD", "PAPER_KP",
           "PAPER_KD"]

MAX_SERVO_PERIOD = 1e-3  # s; docs/model.md §9.4

#: The paper's Section 6 gains for the 8 drives [N m/rad], [N m s/rad] (the defaults when m = 8).
PAPER_KP = (10.0, 10.0, 5.5, 5.5, 5.5, 5.5, 5.5, 5.5)
PAPER_KD = (0.25, 0.25, 0.15, 0.15, 0.15, 0.15, 0.15, 0.15)


def _servo_constants(rig, kp, kd):
    """(m, 5) constants of :func:`cdpr_drake.model.formulas.servo_torque`: kp, kd, a, c, r."""
    m = rig.num_wires
    if kp is None or kd is None:
        if m != len(PAPER_KP):
            raise ValueError(f"kp and kd have no default for a rig with {m} drives (the "
                             f"paper's gains are for 8); pass one gain per drive")
        kp = PAPER_KP if kp is None else kp
        kd = PAPER_KD if kd is None else kd
    return np.ascontiguousarray(np.column_stack([
        _gain(kp, m, "kp"), _gain(kd, m, "kd"), np.asarray(rig.a, float),
        np.asarray(rig.c, float), np.asarray(rig.r, float)]))


def _servo_period(servo_period):
    try:
        servo_period = float(servo_period)
    except (TypeError, ValueError):
        raise ValueError(f"servo_period is {servo_period!r}; use 0 (continuous) or a period "
                         f"<= {MAX_SERVO_PERIOD} s (docs/model.md §9.4)") from None
    if not (servo_period == 0.0 or 0.0 < servo_period <= MAX_SERVO_PERIOD):
        raise ValueError(
            f"servo_period is {servo_period} s; use 0 (continuous) or a period <= "
            f"{MAX_SERVO_PERIOD} s: a PD servo sampled at 100 Hz with these gains is unstable "
            f"on the drives (docs/model.md §9.4)")
    return servo_period


def _define(name, feedforward, description):
    @TemplateSystem.define(f"{name}_", T_list=[float, AutoDiffXd, Expression],
                           scope=sys.modules[__name__])
    def Template(T):

        class Impl(LeafSystem_[T]):
            __doc__ = description

            def _construct(self, rig, kp=None, kd=None, servo_period=0.0, converter=None):
                LeafSystem_[T].__init__(self, converter)
                self._rig = rig
                self._servo = _servo_constants(rig, kp, kd)
                self._servo_period = _servo_period(servo_period)
                self._law = formula_for(T, formulas.servo_torque)
                self._scratch = Scratch(T, rig.num_wires)
                m = self._m = rig.num_wires
                self._no_tension = np.zeros(m)
                self._reference = self.DeclareVectorInputPort("joint_reference", 3 * m)
                self._tension = self.DeclareVectorInputPort("desired_tension", m)
                self._drive = self.DeclareVectorInputPort("drive_state", 2 * m)
                inputs = {self._reference.ticket(), self._drive.ticket()}
                if feedforward:
                    inputs.add(self._tension.ticket())
                if self._servo_period == 0.0:
                    self.DeclareVectorOutputPort("torque", m, self._calc_torque,
                                                 prerequisites_of_calc=inputs)
                else:
                    state = self.DeclareDiscreteState(m)
                    # The held torque is the control law at the initial time too (not zero).
                    self.DeclareInitializationDiscreteUpdateEvent(self._sample)
                    self.DeclarePeriodicDiscreteUpdateEvent(self._servo_period, 0.0,
                                                            self._sample)
                    self.DeclareStateOutputPort("torque", state)

            def _construct_copy(self, other, converter=None):
                Impl._construct(self, other._rig, other._servo[:, 0], other._servo[:, 1],
                                other._servo_period, converter=converter)

            @property
            def servo_period(self) -> float:
                return self._servo_period

            @property
            def kp(self) -> np.ndarray:
                return self._servo[:, 0].copy()

            @property
            def kd(self) -> np.ndarray:
                return self._servo[:, 1].copy()

            def torque(self, joint_reference, desired_tension, drive_state) -> np.ndarray:
                """The control law as a pure function of the three inputs (any scalar type;
                ``desired_tension`` is not read, and may be None, without feed-forward)."""
                tension = self._no_tension if desired_tension is None else desired_tension
                dtype, (reference, drive, tension) = formula_inputs(joint_reference, drive_state,
                                                                    tension)
                out = np.empty(self._m, dtype)
                formula_for_dtype(formulas.servo_torque, dtype)(reference, drive, tension,
                                                                self._servo, feedforward, out)
                return out

            def _calc_torque(self, context, output):
                # Without feed-forward the law does not use desired_tension: it is not read
                # (not a prerequisite; the port may stay unconnected).
                out, = self._scratch.arrays
                self._law(self._reference.Eval(context), self._drive.Eval(context),
                          self._tension.Eval(context) if feedforward else self._no_tension,
                          self._servo, feedforward, out)
                output.SetFromVector(out)

            def _sample(self, context, discrete_state):
                self._calc_torque(context, discrete_state.get_mutable_vector())

        return Impl

    Template.__doc__ = f"Template over the scalar type; use :data:`{name}` (float)."
    return Template


PdFeedforwardController_ = _define("PdFeedforwardController", True, """Eq. 17: PD servo plus
    the drives' inverse dynamics and the desired tension.

    .. pydrake_system::

        name: PdFeedforwardController
        input_ports:
        - joint_reference
        - desired_tension
        - drive_state
        output_ports:
        - torque

    Constructor: ``PdFeedforwardController(rig, kp=None, kd=None, servo_period=0.0)``, gains
    per drive [N m/rad], [N m s/rad] (default: the paper's for 8 drives).
    """)
PdFeedforwardController = PdFeedforwardController_[None]

PdController_ = _define("PdController", False, """PD servo without feed-forward (baseline);
    ``desired_tension`` is accepted and unused.

    .. pydrake_system::

        name: PdController
        input_ports:
        - joint_reference
        - desired_tension
        - drive_state
        output_ports:
        - torque

    Constructor: ``PdController(rig, kp=None, kd=None, servo_period=0.0)``.
    """)
PdController = PdController_[None]


def _gain(value, m, name):
    arr = np.asarray(value, float)
    if arr.ndim == 0:
        arr = np.full(m, float(arr))
    if arr.shape != (m,):
        raise ValueError(f"{name} has {arr.size} entries; give one gain per drive ({m}) or a scalar")
    if np.any(arr < 0) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} = {arr.tolist()}; gains must be finite and >= 0")
    return arr


# ---- scenario configs ----------------------------------------------------------------------

@dataclass
class PdFeedforwardConfig:
    """Eq. 17. Gains per drive [N m/rad], [N m s/rad]; servo_period 0 = continuous, else <= 1e-3 s."""

    kp: list[float] = field(default_factory=lambda: list(PAPER_KP))
    kd: list[float] = field(default_factory=lambda: list(PAPER_KD))
    servo_period: float = 0.0


@dataclass
class PdConfig:
    """PD servo without feed-forward (baseline)."""

    kp: list[float] = field(default_factory=lambda: list(PAPER_KP))
    kd: list[float] = field(default_factory=lambda: list(PAPER_KD))
    servo_period: float = 0.0


def validate_servo_config(config) -> None:
    """The checks that need no rig. One gain per drive, for kp and kd alike, is a check against
    the rig (:func:`check_gains_for_rig`, run on the whole scenario): layer by layer kp and kd
    may differ in size, as when ``--set controller.kp=[...]`` and ``--set
    controller.kd=[...]`` move a scenario to another rig one after the other."""
    def finite(x):
        return isinstance(x, (int, float)) and math.isfinite(x)

    for name in ("kp", "kd"):
        gains = getattr(config, name)
        if not isinstance(gains, (list, tuple)):
            raise ValueError(f"{name} is {gains!r}; give a list of gains, one per drive (a "
                             f"config holds them per drive; the controller's constructor "
                             f"takes a scalar)")
        if not gains or not all(finite(g) and g >= 0 for g in gains):
            raise ValueError(f"{name} is {gains}; give finite gains >= 0, one per drive")
    period = config.servo_period
    if not (period == 0 or (finite(period) and 0 < period <= MAX_SERVO_PERIOD)):
        raise ValueError(f"servo_period is {period}; use 0 (continuous) or a period <= "
                         f"{MAX_SERVO_PERIOD} s (docs/model.md §9.4: a 100 Hz sampled servo "
                         f"is unstable)")


def check_gains_for_rig(config, rig, *, label=lambda names: names) -> None:
    """Raise ValueError when a servo config (a valid one) does not give one gain per drive of
    ``rig``; the scenario loader runs it once the rig is known. The message starts with
    ``label("kp and kd")`` (the fields that are wrong)."""
    m = rig.num_wires
    wrong = [name for name in ("kp", "kd") if len(getattr(config, name)) != m]
    if not wrong:
        return
    sizes = " and ".join(f"{len(getattr(config, name))}" for name in wrong)
    example = ", ".join(f"{name}: [{', '.join(['%g' % getattr(config, name)[0]] * 2)}, ...]"
                        for name in ("kp", "kd"))
    raise ValueError(f"{label(' and '.join(wrong))} {'has' if len(wrong) == 1 else 'have'} {sizes} "
                     f"gains, but the rig {rig.name!r} has {m} drives; give a list of {m} "
                     f"gains, one per drive (e.g. controller: {{{example}}} with {m} "
                     f"entries each)")


@register_block("controller", PdFeedforwardConfig, validate=validate_servo_config)
def build_pd_feedforward(config: PdFeedforwardConfig, rig) -> PdFeedforwardController:
    check_gains_for_rig(config, rig)
    return PdFeedforwardController(rig, config.kp, config.kd, config.servo_period)


@register_block("controller", PdConfig, validate=validate_servo_config)
def build_pd(config: PdConfig, rig) -> PdController:
    check_gains_for_rig(config, rig)
    return PdController(rig, config.kp, config.kd, config.servo_period)
