"""The balance's sensors: strain-gauge tension sensors on the wires and encoders on the drives.

The suspension doubles as a wind-tunnel balance (docs/model.md §14): the load on the model is
computed from what these blocks measure. Each block is sampled at its config's ``period`` and
holds its reading in discrete state between samples (no direct feedthrough); the ideal ones
pass the true signal through unchanged. All are TemplateSystems over float and AutoDiffXd, and
their formulas are :func:`cdpr_drake.model.formulas.strain_gauge_sample` and
:func:`~cdpr_drake.model.formulas.encoder_sample`.

* :class:`StrainGaugeSensor` -> :data:`StrainGauges`: per wire i, the gauge amplifier's
  first-order low-pass y of the tension t (-3 dB at ``bandwidth``), read as
  ``(1 + g_i) y + b_i + sigma n``. The calibration errors g_i (gain) and b_i (bias, N) are
  fixed for a run: drawn once per gauge, g_i ~ N(0, gain_error_std^2) and
  b_i ~ N(0, bias_std^2), from numpy's ``default_rng(calibration_seed)``. The white noise n
  (unit Gaussian, one sample per period) enters through the random input port
  ``tension_noise``, which the diagram feeds from a Drake RandomSource seeded from the
  scenario's ``random_seed``.
* :class:`QuantizedEncoder` -> :data:`Encoders`: the motor angle theta plus a bias, rounded to
  the nearest of ``counts_per_turn`` counts per motor turn. On the seed rig (r = 0.01 m/rad)
  4096 counts are 15 um of wire per count.
* :class:`IdealTensionSensor`, :class:`IdealEncoder` -> :data:`IdealSensor`: the true tension
  and motor angle, exactly and continuously (the estimator samples them).
* :class:`Accelerometer`, :class:`IdealAccelerometer` -> :data:`Accelerometers`: an inertial
  measurement unit fixed in the body at O', reading the specific force of O' and the angular
  acceleration in body axes (:func:`cdpr_drake.model.formulas.accelerometer_reading`). The
  realistic one is sampled through the same first-order low-pass, bias and noise as a gauge
  (:func:`~cdpr_drake.model.formulas.strain_gauge_sample`, per axis, no gain error); the ideal one
  reads the true values continuously. What the estimator's ``acceleration: accelerometer``
  reads (docs/model.md §14).

The six configs are registered for the ``sensor`` slot here (:mod:`cdpr_drake.model.registry`); a
scenario's ``balance.tension_sensor``, ``balance.encoder`` and ``balance.accelerometer`` name
one each.
"""

import copy
import math
import sys
from dataclasses import dataclass, field

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common import RandomDistribution
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cdpr_drake.model import formulas
from cdpr_drake.model.registry import register_block
from cdpr_drake.model.scalars import dtype_of, formula_for, vector_reader

__all__ = ["StrainGaugeSensor", "IdealTensionSensor", "QuantizedEncoder", "IdealEncoder",
           "Accelerometer", "IdealAccelerometer", "StrainGauges", "StrainGauges_", "Encoders",
           "Encoders_", "IdealSensor", "IdealSensor_", "Accelerometers", "Accelerometers_",
           "gauge_constants", "encoder_constants", "accelerometer_constants",
           "first_order_pole"]


@dataclass
class StrainGaugeSensor:
    """A strain-gauge tension sensor on every wire, sampled every ``period`` [s].

    ``bandwidth`` [Hz]: -3 dB frequency of the amplifier's first-order low-pass (0: none);
    ``gain_error_std`` (relative) and ``bias_std`` [N]: spread of each gauge's calibration
    errors, drawn once per gauge with ``calibration_seed``; ``noise_std`` [N]: white noise per
    sample. The defaults are of a 1.2 kN load cell read at 500 Hz, without an in-situ
    calibration of the whole balance: 0.2 % gain, 0.5 N bias, 0.2 N noise, 100 Hz bandwidth
    (below the 250 Hz Nyquist frequency; the wire mode is at 180-215 Hz, docs/model.md §11).
    """

    period: float = 0.002
    bandwidth: float = 100.0
    gain_error_std: float = 0.002
    bias_std: float = 0.5
    noise_std: float = 0.2
    calibration_seed: int = 1


@dataclass
class IdealTensionSensor:
    """The wires' tensions exactly, with no delay."""


@dataclass
class QuantizedEncoder:
    """An encoder on every motor, sampled every ``period`` [s]: ``counts_per_turn`` per motor
    turn (0: no quantisation), ``bias`` [rad] added before rounding (one value for every drive
    or one per drive)."""

    period: float = 0.002
    counts_per_turn: int = 4096
    bias: list[float] = field(default_factory=lambda: [0.0])


@dataclass
class IdealEncoder:
    """The motor angles exactly, with no delay."""


@dataclass
class Accelerometer:
    """An inertial measurement unit fixed in the body at O', sampled every ``period`` [s]:
    three accelerometers reading the specific force of O' and three angular accelerometers,
    in body axes, each through a first-order low-pass (-3 dB at ``bandwidth`` [Hz], 0: none),
    with a bias drawn once per axis (``linear_bias_std`` [m/s^2], ``angular_bias_std``
    [rad/s^2], from numpy's ``default_rng(calibration_seed)``) and white noise per sample
    (``linear_noise_std``, ``angular_noise_std``). The defaults are of a MEMS unit after a
    bias calibration, read at the gauges' 500 Hz through their 100 Hz filter so that the two
    lag alike: 0.02 m/s^2 (2 mg) bias, 0.01 m/s^2 noise; 0.05 rad/s^2 and 0.2 rad/s^2.
    """

    period: float = 0.002
    bandwidth: float = 100.0
    linear_bias_std: float = 0.02
    linear_noise_std: float = 0.01
    angular_bias_std: float = 0.05
    angular_noise_std: float = 0.2
    calibration_seed: int = 2


@dataclass
class IdealAccelerometer:
    """The body's specific force at O' and angular acceleration, body axes, exactly and with no
    delay."""


def _check_period(period, owner):
    if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
        raise ValueError(f"{owner}.period is {period!r}; give the sampling period [s] > 0 "
                         f"(e.g. 0.002, the scenario's log period)")


def _check_non_negative(config, name, unit):
    value = getattr(config, name)
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise ValueError(f"{type(config).__name__}.{name} is {value!r}; give a finite value "
                         f">= 0 [{unit}]")


def _check_seed(config) -> None:
    seed = config.calibration_seed
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"{type(config).__name__}.calibration_seed is {seed!r}; give an "
                         f"integer >= 0 (it seeds numpy's default_rng)")


def _validate_gauges(config: StrainGaugeSensor) -> None:
    _check_period(config.period, "StrainGaugeSensor")
    for name, unit in (("bandwidth", "Hz; 0 for no filter"), ("gain_error_std", "relative"),
                       ("bias_std", "N"), ("noise_std", "N")):
        _check_non_negative(config, name, unit)
    _check_seed(config)


def _validate_encoders(config: QuantizedEncoder) -> None:
    _check_period(config.period, "QuantizedEncoder")
    counts = config.counts_per_turn
    if isinstance(counts, bool) or not isinstance(counts, int) or counts < 0:
        raise ValueError(f"QuantizedEncoder.counts_per_turn is {counts!r}; give an integer "
                         f">= 0 (0: no quantisation)")
    bias = config.bias
    if not (isinstance(bias, list) and bias and all(
            isinstance(b, (int, float)) and math.isfinite(b) for b in bias)):
        raise ValueError(f"QuantizedEncoder.bias is {bias!r}; give a list of finite angles "
                         f"[rad], one for every drive or one per drive")


def _validate_accelerometer(config: Accelerometer) -> None:
    _check_period(config.period, "Accelerometer")
    for name, unit in (("bandwidth", "Hz; 0 for no filter"), ("linear_bias_std", "m/s^2"),
                       ("linear_noise_std", "m/s^2"), ("angular_bias_std", "rad/s^2"),
                       ("angular_noise_std", "rad/s^2")):
        _check_non_negative(config, name, unit)
    _check_seed(config)


def first_order_pole(bandwidth: float, period: float) -> float:
    """The pole a = exp(-2 pi f_c T) of a first-order low-pass of -3 dB frequency ``bandwidth``
    f_c [Hz] sampled every ``period`` T [s], exact for an input held over each period
    (docs/model.md §14.1); 0 (no filter) for f_c = 0."""
    return math.exp(-2.0 * math.pi * bandwidth * period) if bandwidth > 0 else 0.0


def accelerometer_constants(config: Accelerometer) -> np.ndarray:
    """The (6, 4) per-axis constants of :func:`cdpr_drake.model.formulas.strain_gauge_sample` for an
    :class:`Accelerometer` (three linear axes, then three angular): filter pole, gain 1, bias
    (drawn as the config says), noise std."""
    _validate_accelerometer(config)
    draws = np.random.default_rng(config.calibration_seed).standard_normal(6)
    pole = first_order_pole(config.bandwidth, config.period)
    bias_std = np.repeat([config.linear_bias_std, config.angular_bias_std], 3)
    noise_std = np.repeat([config.linear_noise_std, config.angular_noise_std], 3).astype(float)
    return np.ascontiguousarray(np.column_stack([np.full(6, pole), np.ones(6),
                                                 bias_std * draws, noise_std]))


def gauge_constants(rig, config: StrainGaugeSensor) -> np.ndarray:
    """The (m, 4) constants of :func:`cdpr_drake.model.formulas.strain_gauge_sample`: filter pole
    a = exp(-2 pi f_c T) (0 without a filter), gain 1 + g_i, bias b_i [N], noise std [N], with
    g_i and b_i drawn as the config says."""
    _validate_gauges(config)
    m = rig.num_wires
    draws = np.random.default_rng(config.calibration_seed).standard_normal((2, m))
    pole = first_order_pole(config.bandwidth, config.period)
    return np.ascontiguousarray(np.column_stack([
        np.full(m, pole), 1.0 + config.gain_error_std * draws[0], config.bias_std * draws[1],
        np.full(m, float(config.noise_std))]))


def encoder_constants(rig, config: QuantizedEncoder) -> np.ndarray:
    """The (m, 2) constants of :func:`cdpr_drake.model.formulas.encoder_sample`: count size
    2 pi / counts_per_turn [rad] (0 without quantisation) and bias [rad]."""
    _validate_encoders(config)
    m = rig.num_wires
    bias = np.asarray(config.bias, float)
    if bias.size not in (1, m):
        raise ValueError(f"QuantizedEncoder.bias has {bias.size} values; give one for every "
                         f"drive or one per drive ({m})")
    step = 2.0 * math.pi / config.counts_per_turn if config.counts_per_turn > 0 else 0.0
    return np.ascontiguousarray(np.column_stack([np.full(m, step),
                                                 np.broadcast_to(bias, (m,))]))


@TemplateSystem.define("StrainGauges_", T_list=[float, AutoDiffXd], scope=sys.modules[__name__])
def StrainGauges_(T):
    """Template over the scalar type; use :data:`StrainGauges` (float)."""

    class Impl(LeafSystem_[T]):
        """The m strain-gauge tension sensors of a :class:`StrainGaugeSensor`, sampled.

        .. pydrake_system::

            name: StrainGauges
            input_ports:
            - wire_tension
            - tension_noise
            output_ports:
            - measured_tension

        ``wire_tension`` (m) the wires' tensions [N]; ``tension_noise`` (m, random, unit
        Gaussian; declared only with ``noise_std`` > 0); ``measured_tension`` (m) [N], the
        reading of the last sample (no direct feedthrough). Samples at t = 0, T, 2T, ... and
        at initialization, where the filter starts settled at the input (y = t).

        Discrete state groups: 0 the filtered tensions y (m), 1 the readings (m).
        """

        def _construct(self, rig, config: StrainGaugeSensor = None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            config = StrainGaugeSensor() if config is None else copy.deepcopy(config)
            self._rig, self._config = rig, config
            m = rig.num_wires
            self._gauges = gauge_constants(rig, config)
            self._dtype = dtype_of(T)
            self._sample_gauges = formula_for(T, formulas.strain_gauge_sample)
            self._read = vector_reader(T)
            self._tension = self.DeclareVectorInputPort("wire_tension", m)
            self._noise = (self.DeclareVectorInputPort("tension_noise", m,
                                                       RandomDistribution.kGaussian)
                           if config.noise_std > 0 else None)
            self._zero_noise = np.zeros(m)
            self._filtered = self.DeclareDiscreteState(m)
            self._reading = self.DeclareDiscreteState(m)
            self._out = (np.empty(m, self._dtype), np.empty(m, self._dtype))
            self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
            self.DeclarePeriodicDiscreteUpdateEvent(config.period, 0.0, self._update)
            self.DeclareStateOutputPort("measured_tension", self._reading)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._rig, other._config, converter=converter)

        @property
        def config(self) -> StrainGaugeSensor:
            return copy.deepcopy(self._config)

        @property
        def gauge_constants(self) -> np.ndarray:
            """(m, 4): filter pole, gain 1 + g_i, bias b_i [N], noise std [N] (a copy)."""
            return self._gauges.copy()

        def _sample(self, context, discrete_state, filtered):
            noise = self._zero_noise if self._noise is None else self._noise.Eval(context)
            y, reading = self._out
            self._sample_gauges(self._tension.Eval(context), filtered, noise, self._gauges,
                                y, reading)
            discrete_state.get_mutable_vector(self._filtered).SetFromVector(y)
            discrete_state.get_mutable_vector(self._reading).SetFromVector(reading)

        def _initialize(self, context, discrete_state):
            self._sample(context, discrete_state, self._tension.Eval(context))

        def _update(self, context, discrete_state):
            self._sample(context, discrete_state,
                         self._read(context.get_discrete_state(self._filtered)))

    return Impl


StrainGauges = StrainGauges_[None]
"""The float instantiation of :data:`StrainGauges_`."""


@TemplateSystem.define("Encoders_", T_list=[float, AutoDiffXd], scope=sys.modules[__name__])
def Encoders_(T):
    """Template over the scalar type; use :data:`Encoders` (float)."""

    class Impl(LeafSystem_[T]):
        """The m drive encoders of a :class:`QuantizedEncoder`, sampled.

        .. pydrake_system::

            name: Encoders
            input_ports:
            - drive_state
            output_ports:
            - measured_angle

        ``drive_state`` (2m) [theta, theta_dot] [rad, rad/s]; ``measured_angle`` (m) [rad],
        the reading of the last sample (no direct feedthrough), sampled at t = 0, T, 2T, ...
        and at initialization. Discrete state: the readings (m).
        """

        def _construct(self, rig, config: QuantizedEncoder = None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            config = QuantizedEncoder() if config is None else copy.deepcopy(config)
            self._rig, self._config = rig, config
            m = rig.num_wires
            self._encoders = encoder_constants(rig, config)
            self._sample_encoders = formula_for(T, formulas.encoder_sample)
            self._drive = self.DeclareVectorInputPort("drive_state", 2 * m)
            self._reading = self.DeclareDiscreteState(m)
            self._out = np.empty(m, dtype_of(T))
            self.DeclareInitializationDiscreteUpdateEvent(self._update)
            self.DeclarePeriodicDiscreteUpdateEvent(config.period, 0.0, self._update)
            self.DeclareStateOutputPort("measured_angle", self._reading)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._rig, other._config, converter=converter)

        @property
        def config(self) -> QuantizedEncoder:
            return copy.deepcopy(self._config)

        def _update(self, context, discrete_state):
            self._sample_encoders(self._drive.Eval(context), self._encoders, self._out)
            discrete_state.get_mutable_vector(self._reading).SetFromVector(self._out)

    return Impl


Encoders = Encoders_[None]
"""The float instantiation of :data:`Encoders_`."""


@TemplateSystem.define("IdealSensor_", T_list=[float, AutoDiffXd], scope=sys.modules[__name__])
def IdealSensor_(T):
    """Template over the scalar type; use :data:`IdealSensor` (float)."""

    class Impl(LeafSystem_[T]):
        """A perfect sensor: the first ``size`` entries of the input ``source`` (of
        ``source_size`` entries) as the output ``name``, with direct feedthrough.

        .. pydrake_system::

            name: IdealSensor
            input_ports:
            - <source>
            output_ports:
            - <name>
        """

        def _construct(self, source, source_size, name, size, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._args = (source, source_size, name, size)
            self._size = size
            self._input = self.DeclareVectorInputPort(source, source_size)
            self.DeclareVectorOutputPort(name, size, self._calc,
                                         prerequisites_of_calc={self._input.ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other._args, converter=converter)

        def _calc(self, context, output):
            output.SetFromVector(self._input.Eval(context)[:self._size])

    return Impl


IdealSensor = IdealSensor_[None]
"""The float instantiation of :data:`IdealSensor_`."""


@TemplateSystem.define("Accelerometers_", T_list=[float, AutoDiffXd],
                       scope=sys.modules[__name__])
def Accelerometers_(T):
    """Template over the scalar type; use :data:`Accelerometers` (float)."""

    class Impl(LeafSystem_[T]):
        """The inertial measurement unit of an :class:`Accelerometer` (sampled) or of an
        :class:`IdealAccelerometer` (``config`` None or ideal: continuous).

        .. pydrake_system::

            name: Accelerometers
            input_ports:
            - aircraft_acceleration
            - aircraft_state
            - acceleration_noise
            output_ports:
            - measured_acceleration

        ``aircraft_acceleration`` (6) [a_WO m/s^2; alpha_WB rad/s^2], world (the plant's
        ``acceleration``); ``aircraft_state`` (13) (for the attitude); ``acceleration_noise``
        (6, random, unit Gaussian; declared only when the config has noise);
        ``measured_acceleration`` (6) [f_B m/s^2; alpha_B rad/s^2], body axes. Ideal: direct
        feedthrough from both inputs. Sampled: the reading of the last sample (no direct
        feedthrough), samples at t = 0, T, 2T, ... and at initialization, where the filter
        starts settled at the input; discrete state groups 0 the filtered values (6), 1 the
        readings (6).
        """

        def _construct(self, rig, config=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            config = IdealAccelerometer() if config is None else copy.deepcopy(config)
            self._rig, self._config = rig, config
            self._gravity = np.array(rig.gravity, float)
            self._reading_formula = formula_for(T, formulas.accelerometer_reading)
            self._true = np.empty(6, dtype_of(T))
            self._acceleration = self.DeclareVectorInputPort("aircraft_acceleration", 6)
            self._state = self.DeclareVectorInputPort("aircraft_state", 13)
            if isinstance(config, IdealAccelerometer):
                self.DeclareVectorOutputPort(
                    "measured_acceleration", 6, self._calc_ideal,
                    prerequisites_of_calc={self._acceleration.ticket(), self._state.ticket()})
                return
            self._axes = accelerometer_constants(config)
            self._sample_axes = formula_for(T, formulas.strain_gauge_sample)
            self._read = vector_reader(T)
            self._noise = (self.DeclareVectorInputPort("acceleration_noise", 6,
                                                       RandomDistribution.kGaussian)
                           if np.any(self._axes[:, 3] > 0) else None)
            self._zero_noise = np.zeros(6)
            self._filtered = self.DeclareDiscreteState(6)
            self._reading = self.DeclareDiscreteState(6)
            self._out = (np.empty(6, dtype_of(T)), np.empty(6, dtype_of(T)))
            self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
            self.DeclarePeriodicDiscreteUpdateEvent(config.period, 0.0, self._update)
            self.DeclareStateOutputPort("measured_acceleration", self._reading)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._rig, other._config, converter=converter)

        @property
        def config(self):
            return copy.deepcopy(self._config)

        def _true_reading(self, context):
            self._reading_formula(self._state.Eval(context)[3:7],
                                  self._acceleration.Eval(context), self._gravity, self._true)
            return self._true

        def _calc_ideal(self, context, output):
            output.SetFromVector(self._true_reading(context))

        def _sample(self, context, discrete_state, filtered):
            noise = self._zero_noise if self._noise is None else self._noise.Eval(context)
            y, reading = self._out
            self._sample_axes(self._true_reading(context), filtered, noise, self._axes, y,
                              reading)
            discrete_state.get_mutable_vector(self._filtered).SetFromVector(y)
            discrete_state.get_mutable_vector(self._reading).SetFromVector(reading)

        def _initialize(self, context, discrete_state):
            self._sample(context, discrete_state, self._true_reading(context).copy())

        def _update(self, context, discrete_state):
            self._sample(context, discrete_state,
                         self._read(context.get_discrete_state(self._filtered)))

    return Impl


Accelerometers = Accelerometers_[None]
"""The float instantiation of :data:`Accelerometers_`."""


# ---- the sensor slot -------------------------------------------------------------------------

@register_block("sensor", StrainGaugeSensor, validate=_validate_gauges)
def build_strain_gauges(config: StrainGaugeSensor, rig):
    return StrainGauges(rig, config)


@register_block("sensor", IdealTensionSensor)
def build_ideal_tension_sensor(config: IdealTensionSensor, rig):
    m = rig.num_wires
    return IdealSensor("wire_tension", m, "measured_tension", m)


@register_block("sensor", QuantizedEncoder, validate=_validate_encoders)
def build_encoders(config: QuantizedEncoder, rig):
    return Encoders(rig, config)


@register_block("sensor", IdealEncoder)
def build_ideal_encoder(config: IdealEncoder, rig):
    m = rig.num_wires
    return IdealSensor("drive_state", 2 * m, "measured_angle", m)


@register_block("sensor", Accelerometer, validate=_validate_accelerometer)
def build_accelerometer(config: Accelerometer, rig):
    return Accelerometers(rig, config)


@register_block("sensor", IdealAccelerometer)
def build_ideal_accelerometer(config: IdealAccelerometer, rig):
    return Accelerometers(rig, config)
