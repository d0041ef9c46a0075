"""The balance's sensors: strain gauges (filter, calibration, seeded noise), encoders
(quantisation, bias), the ideal ones, AutoDiffXd, and the errors that name the field."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractValue
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, Sine

from cdpr_drake import load_rig
from cdpr_drake.systems.sensors import (
    Accelerometer, IdealAccelerometer, Encoders, IdealEncoder, IdealTensionSensor,
    QuantizedEncoder, StrainGaugeSensor, StrainGauges, gauge_constants)
from cdpr_drake.model.registry import build_block

RIG = load_rig()
M = RIG.num_wires
T = 0.002


def _readings(system, source, duration, port="measured_tension", seed=None):
    """Log ``port`` of ``system`` fed by ``source`` (a System with one output) every T."""
    builder = DiagramBuilder()
    s = builder.AddSystem(system)
    src = builder.AddSystem(source)
    builder.Connect(src.get_output_port(0), s.get_input_port(0))
    if seed is not None:
        from pydrake.systems.primitives import AddRandomInputs

        AddRandomInputs(T, builder)
    log = LogVectorOutput(s.GetOutputPort(port), builder, T)
    diagram = builder.Build()
    sim = Simulator(diagram)
    if seed is not None:
        diagram.SetRandomContext(sim.get_mutable_context(), RandomGenerator(seed))
    sim.Initialize()
    sim.AdvanceTo(duration)
    data = log.FindLog(sim.get_context())
    # The logger at t_k records the reading sampled at t_(k-1) (Drake publishes before the
    # discrete updates of the same instant); the first is the initialization sample.
    return data.sample_times(), data.data().T


def test_a_noiseless_gauge_is_a_first_order_lag_with_gain_and_bias():
    config = StrainGaugeSensor(noise_std=0.0, gain_error_std=0.01, bias_std=2.0, bandwidth=50.0)
    gauges = StrainGauges(RIG, config)
    assert not gauges.HasInputPort("tension_noise")
    c = gauges.gauge_constants
    a = np.exp(-2 * np.pi * 50.0 * T)
    np.testing.assert_allclose(c[:, 0], a)
    tension = np.linspace(100, 800, M)
    _, r = _readings(gauges, ConstantVectorSource(tension), 0.05)
    # A constant input: the filter starts settled, so every reading is (1 + g) t + b.
    np.testing.assert_allclose(r, np.broadcast_to(c[:, 1] * tension + c[:, 2], r.shape),
                               rtol=1e-13)
    # The calibration errors scale with their std (same seed, same draws) and vanish at 0.
    double = gauge_constants(RIG, StrainGaugeSensor(gain_error_std=0.02, bias_std=4.0))
    np.testing.assert_allclose(double[:, 1] - 1, 2 * (c[:, 1] - 1), rtol=1e-12)
    np.testing.assert_allclose(double[:, 2], 2 * c[:, 2], rtol=1e-12)
    exact = gauge_constants(RIG, StrainGaugeSensor(gain_error_std=0.0, bias_std=0.0))
    np.testing.assert_array_equal(exact[:, 1:3], np.c_[np.ones(M), np.zeros(M)])
    other = gauge_constants(RIG, StrainGaugeSensor(calibration_seed=2))
    assert not np.allclose(other[:, 1], gauge_constants(RIG, StrainGaugeSensor())[:, 1])


def test_the_gauge_filter_attenuates_a_sine_as_its_transfer_function_says():
    """y_k = a y_(k-1) + (1 - a) x_k has H(z) = (1 - a) / (1 - a z^-1): at 100 Hz sampled at
    500 Hz its gain is |H(e^(j w T))|, and at 5 Hz it is the continuous first-order filter's
    1 / sqrt(1 + (f / f_c)^2) to 0.1 %."""
    config = StrainGaugeSensor(noise_std=0.0, gain_error_std=0.0, bias_std=0.0, bandwidth=100.0)
    for f in (5.0, 100.0):
        times, r = _readings(StrainGauges(RIG, config),
                             Sine(np.full(M, 10.0), np.full(M, 2 * np.pi * f), np.zeros(M)),
                             2.0 + 4.0 / f)
        steady = r[times > 1.0, 0]
        a = np.exp(-2 * np.pi * 100.0 * T)
        H = abs((1 - a) / (1 - a * np.exp(-2j * np.pi * f * T)))
        amplitude = 0.5 * (steady.max() - steady.min()) / 10.0
        if f == 100.0:
            # Sampled at 5 points per period the peak is seen to within cos(pi / 5).
            assert H * np.cos(np.pi / 5) - 1e-9 <= amplitude <= H + 1e-9
        else:
            assert amplitude == pytest.approx(H, rel=2e-3)
            assert amplitude == pytest.approx(1 / np.sqrt(1 + (f / 100.0) ** 2), rel=1e-3)


def test_the_noise_is_white_of_the_configured_std_and_seeded():
    config = StrainGaugeSensor(noise_std=0.5, gain_error_std=0.0, bias_std=0.0)
    tension = np.full(M, 300.0)

    def noise(seed):
        _, r = _readings(StrainGauges(RIG, config), ConstantVectorSource(tension), 4.0,
                         seed=seed)
        return r[1:] - tension

    n = noise(3)
    assert n.shape[0] > 1900
    assert np.std(n) == pytest.approx(0.5, rel=0.05)
    assert abs(np.mean(n)) < 0.05
    assert abs(np.corrcoef(n[1:, 0], n[:-1, 0])[0, 1]) < 0.1       # white
    np.testing.assert_array_equal(n, noise(3))
    assert not np.allclose(n, noise(4))


def test_encoders_round_to_the_count_after_the_bias():
    step = 2 * np.pi / 4096
    theta = np.linspace(-2.0, 3.0, M) + 0.3 * step
    bias = list(np.linspace(-0.01, 0.01, M))
    encoders = Encoders(RIG, QuantizedEncoder(counts_per_turn=4096, bias=bias))
    _, r = _readings(encoders, ConstantVectorSource(np.r_[theta, np.zeros(M)]), 0.01,
                     port="measured_angle")
    x = theta + np.array(bias)
    np.testing.assert_allclose(r[-1], np.round(x / step) * step, atol=1e-15)
    assert np.all(np.abs(r[-1] - x) <= step / 2)
    # 4096 counts per motor turn are r 2 pi / 4096 = 15 um of wire on the seed rig.
    assert RIG.r[0] * step == pytest.approx(15.34e-6, rel=1e-3)
    exact = Encoders(RIG, QuantizedEncoder(counts_per_turn=0))
    _, r = _readings(exact, ConstantVectorSource(np.r_[theta, np.zeros(M)]), 0.01,
                     port="measured_angle")
    np.testing.assert_array_equal(r[-1], theta)


def test_ideal_sensors_pass_the_signal_through():
    tension = build_block("sensor", IdealTensionSensor(), RIG)
    ctx = tension.CreateDefaultContext()
    t = np.linspace(10, 90, M)
    tension.GetInputPort("wire_tension").FixValue(ctx, t)
    np.testing.assert_array_equal(tension.GetOutputPort("measured_tension").Eval(ctx), t)
    encoder = build_block("sensor", IdealEncoder(), RIG)
    ctx = encoder.CreateDefaultContext()
    drive = np.arange(2 * M, dtype=float)
    encoder.GetInputPort("drive_state").FixValue(ctx, drive)
    np.testing.assert_array_equal(encoder.GetOutputPort("measured_angle").Eval(ctx), drive[:M])


@pytest.mark.parametrize("config, port, inputs", [
    (StrainGaugeSensor(noise_std=0.0), "measured_tension", {"wire_tension": np.full(M, 200.0)}),
    (QuantizedEncoder(), "measured_angle", {"drive_state": np.linspace(-1, 1, 2 * M)}),
    (IdealTensionSensor(), "measured_tension", {"wire_tension": np.full(M, 200.0)}),
    (Accelerometer(linear_noise_std=0.0, angular_noise_std=0.0), "measured_acceleration",
     {"aircraft_acceleration": np.linspace(-2, 3, 6),
      "aircraft_state": np.r_[0, 0, 0.42, 0.9, 0.1, -0.3, 0.2, np.zeros(6)]}),
    (IdealAccelerometer(), "measured_acceleration",
     {"aircraft_acceleration": np.linspace(-2, 3, 6),
      "aircraft_state": np.r_[0, 0, 0.42, 0.9, 0.1, -0.3, 0.2, np.zeros(6)]})])
def test_sensors_convert_to_autodiff(config, port, inputs):
    block = build_block("sensor", config, RIG)
    values = []
    for system in (block, block.ToAutoDiffXd()):
        ctx = system.CreateDefaultContext()
        for name, value in inputs.items():
            system.GetInputPort(name).FixValue(
                ctx, value if system is block else np.array([AutoDiffXd(v) for v in value]))
        system.ExecuteInitializationEvents(ctx)
        values.append(ExtractValue(system.GetOutputPort(port).Eval(ctx)).ravel()
                      if system is not block else system.GetOutputPort(port).Eval(ctx))
    np.testing.assert_allclose(values[1], values[0], rtol=1e-15)


def test_a_bias_per_drive_must_have_one_value_per_drive():
    with pytest.raises(ValueError, match=r"QuantizedEncoder\.bias has 3 values.*\(8\)"):
        Encoders(RIG, QuantizedEncoder(bias=[0.0, 0.1, 0.2]))


# ---- the accelerometer ----------------------------------------------------------------------

def _body_state(rpy):
    from cdpr_drake.systems.aircraft import aircraft_state_vector

    return aircraft_state_vector(RIG.home_position, rpy)


def test_the_ideal_accelerometer_reads_the_specific_force_in_body_axes():
    """What an IMU reads, written out with Drake's RollPitchYaw: R^T (a - g) and R^T alpha;
    level and at rest it reads 1 g up. Direct feedthrough from both inputs."""
    from pydrake.math import RollPitchYaw

    imu = build_block("sensor", IdealAccelerometer(), RIG)
    ctx = imu.CreateDefaultContext()
    rpy = [0.1, -0.4, 0.25]
    R = RollPitchYaw(rpy).ToRotationMatrix().matrix()
    acceleration = np.array([0.5, -1.0, 2.0, 3.0, -0.5, 0.7])
    imu.GetInputPort("aircraft_state").FixValue(ctx, _body_state(rpy))
    imu.GetInputPort("aircraft_acceleration").FixValue(ctx, acceleration)
    reading = imu.GetOutputPort("measured_acceleration").Eval(ctx)
    g = np.asarray(RIG.gravity)
    np.testing.assert_allclose(reading[:3], R.T @ (acceleration[:3] - g), atol=1e-14)
    np.testing.assert_allclose(reading[3:], R.T @ acceleration[3:], atol=1e-14)
    assert imu.HasDirectFeedthrough(0, 0) and imu.HasDirectFeedthrough(1, 0)
    imu.GetInputPort("aircraft_state").FixValue(ctx, _body_state([0, 0, 0]))
    imu.GetInputPort("aircraft_acceleration").FixValue(ctx, np.zeros(6))
    np.testing.assert_allclose(imu.GetOutputPort("measured_acceleration").Eval(ctx),
                               [0, 0, -g[2], 0, 0, 0], atol=1e-15)


def test_the_sampled_accelerometer_lags_adds_its_biases_and_seeded_noise():
    """A step of acceleration through the first-order filter: y_k = a y_(k-1) + (1 - a) x,
    a = exp(-2 pi f_c T), plus the biases drawn from calibration_seed; the noise is white of
    the configured std per axis, and the same seed gives the same draw."""
    from pydrake.systems.primitives import AddRandomInputs

    config = Accelerometer(bandwidth=50.0, linear_noise_std=0.0, angular_noise_std=0.0)
    imu = build_block("sensor", config, RIG)
    assert not imu.HasInputPort("acceleration_noise")
    ctx = imu.CreateDefaultContext()
    imu.GetInputPort("aircraft_state").FixValue(ctx, _body_state([0, 0, 0]))
    imu.GetInputPort("aircraft_acceleration").FixValue(ctx, np.zeros(6))
    imu.ExecuteInitializationEvents(ctx)
    bias = np.random.default_rng(config.calibration_seed).standard_normal(6) * np.repeat(
        [config.linear_bias_std, config.angular_bias_std], 3)
    rest = np.array([0, 0, 9.81, 0, 0, 0])
    np.testing.assert_allclose(imu.GetOutputPort("measured_acceleration").Eval(ctx),
                               rest + bias, atol=1e-14)
    step = np.array([1.0, 2.0, -3.0, 4.0, -5.0, 6.0])
    imu.GetInputPort("aircraft_acceleration").FixValue(ctx, step)
    a = np.exp(-2 * np.pi * config.bandwidth * config.period)
    target = np.r_[step[:3] + rest[:3], step[3:]]
    for k in range(1, 4):
        ctx.SetDiscreteState(imu.EvalUniquePeriodicDiscreteUpdate(ctx))
        expected = target + a ** k * (rest - target) + bias
        np.testing.assert_allclose(imu.GetOutputPort("measured_acceleration").Eval(ctx),
                                   expected, atol=1e-13)

    noisy = Accelerometer(bandwidth=0.0, linear_bias_std=0.0, angular_bias_std=0.0,
                          linear_noise_std=0.03, angular_noise_std=0.4)

    def draws(seed):
        builder = DiagramBuilder()
        block = builder.AddSystem(build_block("sensor", noisy, RIG))
        builder.Connect(builder.AddSystem(ConstantVectorSource(np.zeros(6))).get_output_port(0),
                        block.GetInputPort("aircraft_acceleration"))
        builder.Connect(builder.AddSystem(ConstantVectorSource(_body_state([0, 0, 0])))
                        .get_output_port(0), block.GetInputPort("aircraft_state"))
        AddRandomInputs(noisy.period, builder)
        log = LogVectorOutput(block.GetOutputPort("measured_acceleration"), builder, T)
        diagram = builder.Build()
        sim = Simulator(diagram)
        diagram.SetRandomContext(sim.get_mutable_context(), RandomGenerator(seed))
        sim.AdvanceTo(4.0)
        return log.FindLog(sim.get_context()).data().T[2:] - rest

    first = draws(3)
    std = first.std(axis=0)
    np.testing.assert_allclose(std, np.repeat([0.03, 0.4], 3), rtol=0.08)
    assert abs(np.corrcoef(first[1:, 0], first[:-1, 0])[0, 1]) < 0.1     # white
    np.testing.assert_array_equal(draws(3), first)
    assert not np.array_equal(draws(4), first)


@pytest.mark.parametrize("override, field", [
    (dict(period=0.0), "Accelerometer.period"),
    (dict(linear_noise_std=-1.0), "Accelerometer.linear_noise_std"),
    (dict(angular_bias_std=float("nan")), "Accelerometer.angular_bias_std"),
    (dict(calibration_seed=1.5), "Accelerometer.calibration_seed")])
def test_bad_accelerometer_values_name_the_field(override, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        build_block("sensor", Accelerometer(**override), RIG)
