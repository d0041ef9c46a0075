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
    Encoders, IdealEncoder, IdealTensionSensor, QuantizedEncoder, StrainGaugeSensor,
    StrainGauges, gauge_constants)
from cdpr_drake.blocks import build_block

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
    (IdealTensionSensor(), "measured_tension", {"wire_tension": np.full(M, 200.0)})])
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
