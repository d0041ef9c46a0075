"""Faults injected into the rig from a time on (docs/model.md §13): the ``fault`` slot's blocks.

A scenario lists them under ``faults:``, each a tagged config::

    faults:
    - !WireBreak {wire: w1, time: 0.5}
    - !MotorFailure {drive: w3, time: 1.0, mode: locked}
    - !EncoderFault {drive: w2, time: 0.0, bias: 0.01, noise_std: 1.0e-4}
    - !TensionSensorFault {wire: w2, time: 0.5, mode: offset, bias: 20.0}

Wires and drives are named by the rig's wire names (drive i reels wire i). Each entry becomes
one block of the rig part, ``fault_<k>`` (k = 1, 2, ... in list order;
:func:`cdpr_drake.sim.diagram.build_rig` wires it). A fault switches on at its ``time`` [s] by a
discrete update at that instant (an event, so the integrator steps to it exactly) and stays
on; its ``fault_active`` output is 0.0 before and 1.0 from then on. The log sample taken at
exactly that instant still shows the state before the update.

* :class:`WireBreak` -- output ``wire_broken`` (m): ElasticWires gives the wire no tension from
  then on, in the plant (its term leaves J t; the drive runs unloaded).
* :class:`MotorFailure` -- ``mode: free``: output ``motor_free`` (m), the motor applies no
  torque; ``mode: locked``: output ``reel_locked`` (m), the reel stops (theta_dot = 0) and
  the wire becomes a passive spring of fixed unstretched length (DriveUnits).
* :class:`EncoderFault` -- input ``drive_state`` (2m), output ``measured_drive_state`` (2m):
  the controller reads theta_i + bias + noise for that drive, the noise a Gaussian of
  standard deviation ``noise_std`` [rad] held for ``noise_period`` [s], drawn by a RandomSource
  seeded from the scenario's ``random_seed``. theta_dot is passed through unchanged.
* :class:`TensionSensorFault` -- input ``sensor_tension`` (m), output ``measured_tension``
  (m): the balance's tension sensor (docs/model.md §14) of one wire reads wrong from then on
  (``mode``: ``offset``, ``stuck`` or ``dead``). The plant's tensions are untouched; only the
  balance's load estimator reads the fault. It needs ``balance.enabled``.

Every fault is checked against the rest of its scenario and the rig (its wire or drive exists,
a TensionSensorFault has the balance, the time falls within the run) by
:func:`check_faults_for_scenario`, at load (:func:`cdpr_drake.scenario.scenario.check_consistency`) and
again when the diagram is built.
"""

import sys
from dataclasses import dataclass

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common import RandomDistribution
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cdpr_drake.model.checks import is_finite_number
from cdpr_drake.model.registry import register_block
from cdpr_drake.model.scalars import value_of

__all__ = ["WireBreak", "MotorFailure", "EncoderFault", "TensionSensorFault",
           "MOTOR_FAILURE_MODES", "TENSION_SENSOR_FAULT_MODES", "FaultSwitch", "FaultSwitch_",
           "EncoderFaultBlock", "EncoderFaultBlock_", "TensionSensorFaultBlock",
           "TensionSensorFaultBlock_", "FLAG_OUTPUTS", "describe_fault",
           "check_faults_for_scenario", "FAULT_NOISE_PERIOD"]

MOTOR_FAILURE_MODES = ("free", "locked")
TENSION_SENSOR_FAULT_MODES = ("offset", "stuck", "dead")
#: The outputs of the flag faults (m each), in the order the rig sums them.
FLAG_OUTPUTS = ("wire_broken", "motor_free", "reel_locked")

# The switch is a periodic event with this period and the fault's time as offset: it fires at
# the fault's time and then only after any simulation ends.
_ONCE = 1e9  # s


@dataclass
class WireBreak:
    """Wire ``wire`` (its rig name, e.g. "w1") breaks at ``time`` [s]: it carries no tension
    from then on."""

    wire: str = "w1"
    time: float = 0.0


@dataclass
class MotorFailure:
    """The motor of drive ``drive`` (the drive of that wire) fails at ``time`` [s].

    ``mode``: "free", the motor applies no torque and the wire's tension turns the reel;
    "locked", the reel stops (theta_dot = 0) and stays where it is."""

    drive: str = "w1"
    time: float = 0.0
    mode: str = "free"


@dataclass
class EncoderFault:
    """From ``time`` [s] on, the encoder of drive ``drive`` reads theta + ``bias`` [rad] +
    Gaussian noise of standard deviation ``noise_std`` [rad], a new sample every
    ``noise_period`` [s] (seeded from the scenario's ``random_seed``)."""

    drive: str = "w1"
    time: float = 0.0
    bias: float = 0.0
    noise_std: float = 0.0
    noise_period: float = 1e-3


@dataclass
class TensionSensorFault:
    """From ``time`` [s] on, the balance's tension sensor on wire ``wire`` reads wrong.

    ``mode``: "offset", the sensor's reading + ``bias`` [N] + ``drift`` [N/s] times the time
    since the fault + Gaussian noise of standard deviation ``noise_std`` [N], a new sample every
    ``noise_period`` [s] (seeded from the scenario's ``random_seed``); "stuck", the reading
    at ``time``, held (so ``time`` > 0); "dead", 0 N. ``bias``, ``drift`` and ``noise_std``
    belong to "offset" only. Needs ``balance.enabled``: the fault is on the balance's
    sensor, not on the wire."""

    wire: str = "w1"
    time: float = 0.0
    mode: str = "offset"
    bias: float = 0.0
    drift: float = 0.0
    noise_std: float = 0.0
    noise_period: float = 0.002


def describe_fault(config) -> str:
    """A short human-readable name of a fault config, e.g. "WireBreak w1 at 0.5 s"."""
    name = type(config).__name__
    where = getattr(config, "wire", None) or getattr(config, "drive", None)
    mode = getattr(config, "mode", None)
    time = getattr(config, "time", None)
    text = name + (f" {where}" if where else "") + (f" ({mode})" if mode else "")
    return text + (f" at {time:g} s" if isinstance(time, (int, float)) else "")


def _index(rig, name, field_name, tag) -> int:
    names = list(rig.wire_names)
    if name not in names:
        raise ValueError(f"!{tag} {field_name} is {name!r}: the rig {rig.name!r} has no wire or "
                         f"drive of that name; use one of {names}")
    return names.index(name)


def _declare_fault_switch(system, time: float, on_switch=None):
    """Declare on ``system`` the switch of a fault that starts at ``time`` [s]: a discrete flag,
    0.0 before ``time`` and 1.0 from then on, set by the initialization event (at a start time
    >= ``time``) and by a periodic event whose offset is ``time``, output as ``fault_active``.
    ``on_switch(context, discrete_state)``, when given, runs in the update that turns the flag
    on (it reads the inputs of that instant). Returns the flag's discrete state index."""
    active = system.DeclareDiscreteState(1)

    def switch(context, discrete_state):
        on = 1.0 if value_of(context.get_time()) >= time else 0.0
        was_on = value_of(context.get_discrete_state(active)[0]) > 0.5
        if on and not was_on and on_switch is not None:
            on_switch(context, discrete_state)
        discrete_state.get_mutable_vector(active).SetFromVector([on])

    system.DeclareInitializationDiscreteUpdateEvent(switch)
    system.DeclarePeriodicDiscreteUpdateEvent(_ONCE, time, switch)
    system.DeclareStateOutputPort("fault_active", active)
    return active


@TemplateSystem.define("FaultSwitch_", T_list=[float, AutoDiffXd], scope=sys.modules[__name__])
def FaultSwitch_(T):
    """Template over the scalar type; use :data:`FaultSwitch` (float)."""

    class Impl(LeafSystem_[T]):
        """A fault that switches on at ``time`` [s] and flags one wire or drive.

        .. pydrake_system::

            name: FaultSwitch
            output_ports:
            - fault_active
            - <flag output>

        ``fault_active`` (1): 0.0 before ``time``, 1.0 from then on. The flag output (m), named
        ``output`` (one of :data:`FLAG_OUTPUTS`), is ``fault_active`` at entry ``index`` and
        0.0 elsewhere. Discrete state: the active flag, set by the initialization event (at a
        start time >= ``time``) and by a periodic event whose offset is ``time``.

        Constructor: ``FaultSwitch(m, index, time, output)``.
        """

        def _construct(self, m, index, time, output, converter=None):
            LeafSystem_[T].__init__(self, converter)
            if output not in FLAG_OUTPUTS:
                raise ValueError(f"FaultSwitch: output is {output!r}; use one of "
                                 f"{list(FLAG_OUTPUTS)}")
            if not (0 <= index < m):
                raise ValueError(f"FaultSwitch: index {index} is not a wire index (0..{m - 1})")
            self._m, self._index, self._time, self._output = int(m), int(index), float(time), output
            self._active = _declare_fault_switch(self, self._time)
            self.DeclareVectorOutputPort(output, self._m, self._calc_flags,
                                         prerequisites_of_calc={
                                             self.discrete_state_ticket(self._active)})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._m, other._index, other._time, other._output,
                            converter=converter)

        @property
        def time(self) -> float:
            return self._time

        def _calc_flags(self, context, output):
            flags = np.zeros(self._m)
            flags[self._index] = value_of(context.get_discrete_state(self._active)[0])
            output.SetFromVector(flags)

    return Impl


FaultSwitch = FaultSwitch_[None]
"""The float instantiation of :data:`FaultSwitch_`."""


@TemplateSystem.define("EncoderFaultBlock_", T_list=[float, AutoDiffXd],
                       scope=sys.modules[__name__])
def EncoderFaultBlock_(T):
    """Template over the scalar type; use :data:`EncoderFaultBlock` (float)."""

    class Impl(LeafSystem_[T]):
        """A faulty encoder on drive ``index`` from ``time`` [s] on.

        .. pydrake_system::

            name: EncoderFaultBlock
            input_ports:
            - drive_state
            - encoder_noise (with noise_std > 0)
            output_ports:
            - fault_active
            - measured_drive_state

        ``drive_state`` (2m) [theta, theta_dot]; ``encoder_noise`` (1, random, Gaussian, unit
        variance), declared when ``noise_std`` > 0; ``measured_drive_state`` (2m) is
        ``drive_state`` with ``bias + noise_std * encoder_noise`` [rad] added to theta_index while
        ``fault_active`` (1) is 1.0 (direct feedthrough). The switch is as in
        :class:`FaultSwitch`.

        Constructor: ``EncoderFaultBlock(m, index, time, bias, noise_std)``.
        """

        def _construct(self, m, index, time, bias, noise_std, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._m, self._index, self._time = int(m), int(index), float(time)
            self._bias, self._noise = float(bias), float(noise_std)
            self._drive = self.DeclareVectorInputPort("drive_state", 2 * self._m)
            self._random = (self.DeclareVectorInputPort("encoder_noise", 1,
                                                        RandomDistribution.kGaussian)
                            if self._noise > 0 else None)
            self._active = _declare_fault_switch(self, self._time)
            prerequisites = {self._drive.ticket(), self.discrete_state_ticket(self._active)}
            if self._random is not None:
                prerequisites.add(self._random.ticket())
            self.DeclareVectorOutputPort("measured_drive_state", 2 * self._m, self._calc_reading,
                                         prerequisites_of_calc=prerequisites)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._m, other._index, other._time, other._bias,
                            other._noise, converter=converter)

        @property
        def time(self) -> float:
            return self._time

        def _calc_reading(self, context, output):
            reading = np.array(self._drive.Eval(context), copy=True)
            if value_of(context.get_discrete_state(self._active)[0]) > 0.5:
                error = self._bias
                if self._random is not None:
                    error = error + self._noise * self._random.Eval(context)[0]
                reading[self._index] = reading[self._index] + error
            output.SetFromVector(reading)

    return Impl


EncoderFaultBlock = EncoderFaultBlock_[None]
"""The float instantiation of :data:`EncoderFaultBlock_`."""


@TemplateSystem.define("TensionSensorFaultBlock_", T_list=[float, AutoDiffXd],
                       scope=sys.modules[__name__])
def TensionSensorFaultBlock_(T):
    """Template over the scalar type; use :data:`TensionSensorFaultBlock` (float)."""

    class Impl(LeafSystem_[T]):
        """A faulty tension sensor on wire ``index`` from ``time`` [s] on.

        .. pydrake_system::

            name: TensionSensorFaultBlock
            input_ports:
            - sensor_tension
            - tension_fault_noise (mode offset with noise_std > 0)
            output_ports:
            - fault_active
            - measured_tension

        ``sensor_tension`` (m) [N], the balance's tension sensor reading (or the previous
        tension-sensor fault's); ``tension_fault_noise`` (1, random, Gaussian, unit variance);
        ``measured_tension`` (m) [N] is ``sensor_tension`` with entry ``index`` replaced, while
        ``fault_active`` (1) is 1.0, by: "offset", sensor_tension + bias + drift (t - time) +
        noise_std * tension_fault_noise; "stuck", the sensor_tension of the instant the fault
        switched on (the update reads the reading before any sample of that instant); "dead",
        0 (direct feedthrough). The switch is as in :class:`FaultSwitch`.

        Constructor: ``TensionSensorFaultBlock(m, index, time, mode, bias, drift, noise_std)``.
        """

        def _construct(self, m, index, time, mode, bias=0.0, drift=0.0, noise_std=0.0,
                       converter=None):
            LeafSystem_[T].__init__(self, converter)
            if mode not in TENSION_SENSOR_FAULT_MODES:
                raise ValueError(f"TensionSensorFaultBlock: mode is {mode!r}; use one of "
                                 f"{list(TENSION_SENSOR_FAULT_MODES)}")
            if not (0 <= index < m):
                raise ValueError(f"TensionSensorFaultBlock: index {index} is not a wire index "
                                 f"(0..{m - 1})")
            self._m, self._index, self._time, self._mode = int(m), int(index), float(time), mode
            self._bias, self._drift, self._noise = float(bias), float(drift), float(noise_std)
            self._reading = self.DeclareVectorInputPort("sensor_tension", self._m)
            self._random = (self.DeclareVectorInputPort("tension_fault_noise", 1,
                                                        RandomDistribution.kGaussian)
                            if mode == "offset" and self._noise > 0 else None)
            self._held = self.DeclareDiscreteState(1)
            self._active = _declare_fault_switch(self, self._time, self._hold)
            prerequisites = {self._reading.ticket(), self.discrete_state_ticket(self._active),
                             self.discrete_state_ticket(self._held)}
            if self._drift != 0.0:
                prerequisites.add(self.time_ticket())
            if self._random is not None:
                prerequisites.add(self._random.ticket())
            self.DeclareVectorOutputPort("measured_tension", self._m, self._calc_reading,
                                         prerequisites_of_calc=prerequisites)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._m, other._index, other._time, other._mode,
                            other._bias, other._drift, other._noise, converter=converter)

        @property
        def time(self) -> float:
            return self._time

        def _hold(self, context, discrete_state):
            held = self._reading.Eval(context)[self._index]
            discrete_state.get_mutable_vector(self._held).SetFromVector([held])

        def _calc_reading(self, context, output):
            reading = np.array(self._reading.Eval(context), copy=True)
            if value_of(context.get_discrete_state(self._active)[0]) > 0.5:
                i = self._index
                if self._mode == "dead":
                    reading[i] = 0.0 * reading[i]
                elif self._mode == "stuck":
                    reading[i] = context.get_discrete_state(self._held)[0]
                else:
                    error = self._bias + self._drift * (context.get_time() - self._time)
                    if self._random is not None:
                        error = error + self._noise * self._random.Eval(context)[0]
                    reading[i] = reading[i] + error
            output.SetFromVector(reading)

    return Impl


TensionSensorFaultBlock = TensionSensorFaultBlock_[None]
"""The float instantiation of :data:`TensionSensorFaultBlock_`."""


# ---- the fault slot ------------------------------------------------------------------------

def _validate_common(config, target) -> None:
    if not (is_finite_number(config.time) and config.time >= 0):
        raise ValueError(f"time is {config.time!r}; give the time the fault starts, >= 0 [s]")
    name = getattr(config, target)
    if not (isinstance(name, str) and name):
        raise ValueError(f"{target} is {name!r}; name a wire of the rig (e.g. w1)")


def _validate_wire_break(config: WireBreak) -> None:
    _validate_common(config, "wire")


def _validate_motor_failure(config: MotorFailure) -> None:
    _validate_common(config, "drive")
    if config.mode not in MOTOR_FAILURE_MODES:
        raise ValueError(f"mode is {config.mode!r}; use one of {list(MOTOR_FAILURE_MODES)} "
                         f"(free: no torque; locked: the reel stops)")


def _validate_encoder_fault(config: EncoderFault) -> None:
    _validate_common(config, "drive")
    if not is_finite_number(config.bias):
        raise ValueError(f"bias is {config.bias!r}; give a finite angle [rad]")
    if not (is_finite_number(config.noise_std) and config.noise_std >= 0):
        raise ValueError(f"noise_std is {config.noise_std!r}; give a standard deviation >= 0 "
                         f"[rad]")
    if not (is_finite_number(config.noise_period) and config.noise_period > 0):
        raise ValueError(f"noise_period is {config.noise_period!r}; give a positive sampling "
                         f"period [s]")


def _validate_tension_sensor_fault(config: TensionSensorFault) -> None:
    _validate_common(config, "wire")
    if config.mode not in TENSION_SENSOR_FAULT_MODES:
        raise ValueError(f"mode is {config.mode!r}; use one of "
                         f"{list(TENSION_SENSOR_FAULT_MODES)} (offset: reading + bias + drift "
                         f"+ noise; stuck: the last reading held; dead: 0 N)")
    for name, unit in (("bias", "N"), ("drift", "N/s")):
        if not is_finite_number(getattr(config, name)):
            raise ValueError(f"{name} is {getattr(config, name)!r}; give a finite value [{unit}]")
    if not (is_finite_number(config.noise_std) and config.noise_std >= 0):
        raise ValueError(f"noise_std is {config.noise_std!r}; give a standard deviation >= 0 "
                         f"[N]")
    if not (is_finite_number(config.noise_period) and config.noise_period > 0):
        raise ValueError(f"noise_period is {config.noise_period!r}; give a positive sampling "
                         f"period [s]")
    if config.mode == "stuck" and config.time <= 0:
        raise ValueError(f"time is {config.time!r} with mode 'stuck': a sensor sticks at its "
                         f"last reading, and at the start it has none; give a time > 0 [s]")
    if config.mode != "offset":
        for name in ("bias", "drift", "noise_std"):
            if getattr(config, name) != 0:
                raise ValueError(f"{name} is {getattr(config, name)!r} with mode "
                                 f"{config.mode!r}, which ignores it; set mode: offset, or "
                                 f"{name}: 0")


#: Sampling period [s] of a fault block's random inputs when its config has no noise_period.
FAULT_NOISE_PERIOD = 1e-3
#: The fault configs of this module, whose ``wire`` and ``drive`` name one of the rig's.
_BUILT_IN = (WireBreak, MotorFailure, EncoderFault, TensionSensorFault)


def check_faults_for_scenario(scenario, rig, fail) -> None:
    """The checks of ``scenario.faults`` against the rest of the scenario and the rig: the wire
    or drive a built-in fault names is one of the rig's, a TensionSensorFault has the sensors it
    faults (``balance.enabled``) and, stuck, a start to stick after, and every fault switches
    on within the run (at the latest at its end, ``simulator_config.start_time + duration``). ``fail(field, message)`` raises (the
    callers' ScenarioError). Run by :func:`cdpr_drake.scenario.scenario.check_consistency` on each whole
    scenario (not layer by layer: the next ``--set`` may enable the balance or lengthen the run)
    and by :func:`cdpr_drake.sim.diagram.build_diagram`, for a Scenario made in Python."""
    names = list(rig.wire_names)
    start = scenario.simulator_config.start_time
    end = start + scenario.duration
    for k, config in enumerate(scenario.faults):
        tag = type(config).__name__
        # A user's fault config may mean something else by these fields: its own validator.
        for attribute in ("wire", "drive") if isinstance(config, _BUILT_IN) else ():
            name = getattr(config, attribute, None)
            if isinstance(name, str) and name not in names:
                fail(f"faults[{k}] (!{tag}):",
                     f"{attribute} is {name!r}: the rig {rig.name!r} has no {attribute} of that "
                     f"name; use one of {names}")
        if isinstance(config, TensionSensorFault) and not scenario.balance.enabled:
            fail(f"faults[{k}] (!{tag} {config.wire}):",
                 "the scenario has no tension sensors to fault: balance.enabled is false; set "
                 "balance.enabled: true (--set balance.enabled=true)")
        if (isinstance(config, TensionSensorFault) and config.mode == "stuck"
                and config.time <= start):
            fail(f"faults[{k}] (!{tag} {config.wire}):",
                 f"time is {config.time:g} s with mode 'stuck', not after the run's start at "
                 f"{start:g} s (simulator_config.start_time): the sensor would stick before it "
                 f"read anything; give a time after the start")
        time = getattr(config, "time", None)
        if isinstance(time, (int, float)) and time > end:
            fail(f"faults[{k}] (!{tag}):",
                 f"time is {time:g} s, after the run's end at {end:g} s (simulator_config."
                 f"start_time {start:g} s + duration {scenario.duration:g} s), so it would "
                 f"never happen; give a time within the run or a longer duration")


@register_block("fault", WireBreak, validate=_validate_wire_break)
def build_wire_break(config: WireBreak, rig) -> FaultSwitch:
    return FaultSwitch(rig.num_wires, _index(rig, config.wire, "wire", "WireBreak"), config.time,
                       "wire_broken")


@register_block("fault", MotorFailure, validate=_validate_motor_failure)
def build_motor_failure(config: MotorFailure, rig) -> FaultSwitch:
    _validate_motor_failure(config)
    output = "motor_free" if config.mode == "free" else "reel_locked"
    return FaultSwitch(rig.num_wires, _index(rig, config.drive, "drive", "MotorFailure"),
                       config.time, output)


@register_block("fault", EncoderFault, validate=_validate_encoder_fault)
def build_encoder_fault(config: EncoderFault, rig) -> EncoderFaultBlock:
    return EncoderFaultBlock(rig.num_wires, _index(rig, config.drive, "drive", "EncoderFault"),
                             config.time, config.bias, config.noise_std)


@register_block("fault", TensionSensorFault, validate=_validate_tension_sensor_fault)
def build_tension_sensor_fault(config: TensionSensorFault, rig) -> TensionSensorFaultBlock:
    return TensionSensorFaultBlock(rig.num_wires,
                                   _index(rig, config.wire, "wire", "TensionSensorFault"),
                                   config.time, config.mode, config.bias, config.drift,
                                   config.noise_std)
