"""servo_spectral_radius and the gain map: the loop with the servo's torque held over each period
(docs/model.md §9.4), against the seed rig's facts, scipy's matrix exponential, one drive on its
own, and a simulation of the sampled nonlinear diagram."""

import numpy as np
import pytest
import scipy.linalg
from pydrake.math import RotationMatrix
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

import cdpr_drake as cd
from cdpr_drake.studies.analysis import linearize_closed_loop
from cdpr_drake.studies.analysis.servo import (
    gain_map, sampled_loop_matrix, servo_rate_sweep, servo_spectral_radius, zero_order_hold)
from cdpr_drake.model.kinematics import skew, wire_geometry
from cdpr_drake.model.stiffness import elastic_stiffness, geometric_stiffness
from cdpr_drake.systems.aircraft import rotation_from_quaternion
from cdpr_drake.systems.controller import PAPER_KD, PAPER_KP

WIND_OFF = "wind=!ConstantWind {force: [0, 0, 0], moment: [0, 0, 0]}"
MIN_TENSION = "tension.criterion=!MinTensionCriterion {}"


@pytest.fixture(scope="module")
def loops():
    return {name: linearize_closed_loop(cd.load_scenario(overrides=[WIND_OFF, *extra]))
            for name, extra in (("stiffness", []), ("min_tension", [MIN_TENSION]))}


def test_spectral_radius_is_the_seed_rig_fact(loops):
    """At the paper's gains, wind off, beta = pi/30 and at home, both criteria: 2.72-2.73 at
    100 Hz, 1.03 at 200 Hz, 0.9994 at 500 Hz, 0.9988 at 1 kHz (docs/model.md §9.4). The
    tolerances are the half-units of the last digit given (0.9994 and 0.9988: +-5e-5)."""
    home = ([0.0, 0.0, 0.42], [0.0, 0.0, 0.0])
    at_home = [linearize_closed_loop(cd.load_scenario(overrides=[WIND_OFF, *extra]), home)
               for extra in ([], [MIN_TENSION])]
    for loop in [*loops.values(), *at_home]:
        assert 2.715 <= servo_spectral_radius(loop, 0.01) <= 2.735
        assert servo_spectral_radius(loop, 0.005) == pytest.approx(1.03, abs=0.005)
        assert servo_spectral_radius(loop, 0.002) == pytest.approx(0.9994, abs=5e-5)
        assert servo_spectral_radius(loop, 0.001) == pytest.approx(0.9988, abs=5e-5)


def test_a_scenario_with_a_sampled_servo_is_analysed_at_the_period_asked(loops):
    scenario = cd.load_scenario(overrides=[WIND_OFF, "controller.servo_period=0.001"])
    assert servo_spectral_radius(scenario, 0.002) == pytest.approx(
        servo_spectral_radius(loops["stiffness"], 0.002), rel=1e-12)
    with pytest.raises(ValueError, match="period"):
        servo_spectral_radius(loops["stiffness"], 0.0)
    with pytest.raises(ValueError, match="pose and rig"):
        servo_spectral_radius(loops["stiffness"], 1e-3, pose=([0, 0, 0.42], [0, 0, 0]))


def test_zero_order_hold_is_the_matrix_exponential_of_the_augmented_matrix(loops):
    loop = loops["stiffness"]
    A, B = loop.open_loop_A, loop.torque_B
    n, k = B.shape
    for period in (1e-2, 1e-3):
        augmented = np.zeros((n + k, n + k))
        augmented[:n, :n], augmented[:n, n:] = A, B
        E = scipy.linalg.expm(augmented * period)
        Phi, Gamma = zero_order_hold(A, B, period)
        np.testing.assert_allclose(Phi, E[:n, :n], atol=1e-9 * np.abs(E[:n, :n]).max())
        np.testing.assert_allclose(Gamma, E[:n, n:], atol=1e-9 * np.abs(E[:n, n:]).max())


def test_fast_sampling_tends_to_the_continuous_loop(loops):
    loop = loops["stiffness"]
    period = 5e-6      # |lambda| T < 0.007: log(mu) / T = lambda to O(lambda T) (and the square
                       # root of it for the nearly double drive pair at -89 1/s)
    eigenvalues = np.log(np.linalg.eigvals(sampled_loop_matrix(loop, period)).astype(complex))
    eigenvalues /= period
    for lam in loop.eigenvalues:
        assert np.min(np.abs(eigenvalues - lam)) < 0.02 * abs(lam)
    rates, radii = servo_rate_sweep(loop, [1e2, 1e3, 1e4])
    # At 10 kHz the decay per second ln(rho) f is the continuous loop's slowest to 3 %.
    assert radii[0] > 1.0 > radii[1]
    assert np.log(radii[2]) * rates[2] == pytest.approx(loop.slowest_decay, rel=0.03)


def test_sampled_prediction_is_a_simulation_of_the_sampled_diagram(loops):
    """The nonlinear diagram with the servo sampled at 1 kHz (Drake's periodic discrete update,
    the plant integrated by RK5 at a 20 us step), started off its rest point: after 30 servo
    periods its state is (Phi + Gamma K)^30 z0 to 0.1 % (it is to ~3e-5), while the
    continuous loop's exp(30 T A) z0 is off by 2-7 %."""
    loop = loops["stiffness"]
    scenario = cd.load_scenario(overrides=[
        WIND_OFF, "trajectory.beta_rate=0", "controller.servo_period=0.001",
        "simulator_config.integration_scheme=runge_kutta5",
        "simulator_config.use_error_control=false", "simulator_config.max_step_size=2e-5"])
    built = cd.build_diagram(scenario, log=False)
    simulator = Simulator(built.diagram)
    ctx = simulator.get_mutable_context()
    built.set_initial_conditions(ctx)
    aircraft, drives = built.systems["aircraft"], built.systems["drives"]
    m = loop.rig.num_wires
    z0 = np.zeros(loop.num_states)
    z0[12] = 2e-4                 # drive w1 turned 0.2 mrad: about 3 N more tension in w1
    z0[0] = 2e-6                  # and O' moved 2 um along x
    aircraft.set_aircraft_state(ctx, loop.position + z0[:3], loop.rotation)
    drives.set_drive_state(ctx, loop.drive_angles + z0[12:12 + m], np.zeros(m))
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    simulator.Initialize()
    samples, period = 30, 1e-3
    simulator.AdvanceTo(samples * period)
    x = aircraft.GetMyContextFromRoot(ctx).get_continuous_state_vector().CopyToVector()
    d = drives.GetMyContextFromRoot(ctx).get_continuous_state_vector().CopyToVector()
    R = RotationMatrix(rotation_from_quaternion(x[3:7]))
    angle_axis = R.multiply(RotationMatrix(loop.rotation).inverse()).ToAngleAxis()
    z = np.concatenate([x[:3] - loop.position, angle_axis.angle() * angle_axis.axis(),
                        x[7:13], d[:m] - loop.drive_angles, d[m:2 * m]])
    predicted = np.linalg.matrix_power(sampled_loop_matrix(loop, period), samples) @ z0
    continuous = scipy.linalg.expm(loop.A * samples * period) @ z0
    # Compare in each state's own scale: its largest deviation in the prediction.
    scale = np.maximum(np.abs(predicted), 1e-3 * np.abs(predicted).max())
    rows = [12, 12 + m, 4, 10]    # drive w1 angle and rate, pitch, pitch rate
    error = np.abs(z - predicted)[rows] / scale[rows]
    assert error.max() < 1e-3, error
    assert (np.abs(z - continuous)[rows] / scale[rows]).max() > 0.01


def test_gain_map_limits_are_those_of_the_drives_and_of_the_tension(loops):
    """Sampled at 1 kHz the loop loses stability where Kd T / a = 2 for drives 1-2 (the drive's
    own discrete pole 1 - Kd T / a leaves the unit circle): kd scale 2 a / (T Kd_1) = 6.0.
    Continuous, it diverges when the servo is so soft that the tension's geometric stiffness
    (docs/model.md §7.2, negative on rotations) wins: exactly where the series-spring static
    stiffness of the loop stops being positive definite; with the stiffness criterion's ~1 kN
    tensions that is kp ~ 4 % of the paper's, with minimum tension below 1 %."""
    loop = loops["stiffness"]
    a, kd1, period = loop.rig.a[0], 0.25, 1e-3
    limit = 2 * a / (period * kd1)
    sampled = gain_map(loop, [1.0], [0.98 * limit, 1.03 * limit], period)
    assert sampled.sampled_stable[:, 0].tolist() == [True, False]
    np.testing.assert_allclose(sampled.kp, PAPER_KP)
    np.testing.assert_allclose(sampled.kd, PAPER_KD)

    scales = np.linspace(0.005, 0.1, 20)
    for name, loop in loops.items():
        continuous = gain_map(loop, scales, [1.0], period).continuous_stable[0]
        static = np.array([_series_stiffness_is_positive(loop, s) for s in scales])
        np.testing.assert_array_equal(continuous, static)
        first_stable = scales[np.argmax(continuous)]
        if name == "stiffness":
            assert 0.03 < first_stable < 0.05
        else:
            assert first_stable < 0.01


def _series_stiffness_is_positive(loop, kp_scale):
    rig = loop.rig
    geo = wire_geometry(rig, loop.position, loop.rotation)
    t = loop.wire_tension
    l0 = geo.lengths * rig.ea / (rig.ea + t)
    k, k_prime = rig.ea / l0, rig.ea * geo.lengths / l0 ** 2
    kp = kp_scale * np.array(PAPER_KP)
    gravity = np.zeros((6, 6))
    gravity[3:, 3:] = -skew(rig.mass * rig.gravity) @ skew(loop.rotation @ rig.com)
    K = (elastic_stiffness(geo, k / (1.0 + k_prime * rig.r ** 2 / kp))
         + geometric_stiffness(geo, t) + gravity)
    return bool(np.min(np.linalg.eigvalsh(0.5 * (K + K.T))) > 0.0)


def test_one_drive_alone_and_on_its_wire():
    """docs/model.md §9.4: one drive with the paper's PD sampled at 100 Hz, a theta'' + c theta'
    + rho^2 k theta = tau (k = 0 free, EA / l on its wire at the home length): spectral radius
    2.62 and 2.84 for drive 1, 0.99 and 1.37-1.57 for drives 3-8; the one-drive pole
    1 - Kd T / a explains the first (3.3 -> -2.3). At 200 Hz every drive alone is stable,
    0.40-0.80, free or on its wire."""
    from cdpr_drake.systems.wires import home_wire_lengths

    rig = cd.load_rig()
    lengths = home_wire_lengths(rig)
    kp, kd = PAPER_KP, PAPER_KD

    def radius(i, k, period=0.01):
        a, c, r = rig.a[i], rig.c[i], rig.r[i]
        Phi, Gamma = zero_order_hold(np.array([[0.0, 1.0], [-r * r * k / a, -c / a]]),
                                     np.array([[0.0], [1.0 / a]]), period)
        return np.max(np.abs(np.linalg.eigvals(Phi - Gamma @ np.array([[kp[i], kd[i]]]))))

    assert radius(0, 0.0) == pytest.approx(2.62, abs=0.005)
    assert radius(0, rig.ea[0] / lengths[0]) == pytest.approx(2.84, abs=0.005)
    assert radius(0, 0.0) == pytest.approx(abs(1 - kd[0] * 0.01 / rig.a[0]), rel=0.15)
    assert all(radius(i, 0.0) == pytest.approx(0.99, abs=0.005) for i in range(2, 8))
    on_wire = [radius(i, rig.ea[i] / lengths[i]) for i in range(2, 8)]
    assert min(on_wire) == pytest.approx(1.37, abs=0.005)
    assert max(on_wire) == pytest.approx(1.57, abs=0.005)
    at_200_hz = [radius(i, k, 0.005) for i in range(8) for k in (0.0, rig.ea[i] / lengths[i])]
    assert 0.395 < min(at_200_hz) and max(at_200_hz) < 0.805


def test_a_controller_with_its_own_state_is_refused(loops):
    from dataclasses import replace

    loop = replace(loops["stiffness"], controller_states=1)
    with pytest.raises(ValueError, match="state"):
        servo_spectral_radius(loop, 1e-3)


@pytest.mark.parametrize("period", [100.0, 1.0, np.inf])
def test_a_servo_period_outside_the_analysed_range_is_refused_naming_it(loops, period):
    with pytest.raises(ValueError) as info:
        servo_spectral_radius(loops["stiffness"], period)
    message = str(info.value)
    assert (f"period is {period!r}" in message and "(0, 0.1] s" in message
            and "Hz" in message and "LinAlgError" not in type(info.value).__name__)
    # The slowest period allowed still gives a finite radius (unstable: docs/model.md §9.4).
    assert 1.0 < servo_spectral_radius(loops["stiffness"], 0.1) < np.inf
