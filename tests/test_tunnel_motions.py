"""The tunnel-test motions: smooth blends, their derivatives against finite differences, the
pose they command, and the load-time checks against the rig."""

import math

import numpy as np
import pytest
from pydrake.math import RollPitchYaw

from cdpr_drake.model.rig import load_rig
from cdpr_drake.model.tunnel_motions import (
    ForcedOscillationMotion, PitchPauseMotion, septic_blend)
from cdpr_drake.scenario.scenario import ScenarioError, check_consistency, load_scenario
from cdpr_drake.systems.tunnel_motions import (
    ForcedOscillation, PitchPause, _validate_forced_oscillation, build_test_motion)

HOME = [0.0, 0.0, 0.42]


def _fd(f, t, h=1e-5):
    return (f(t + h) - f(t - h)) / (2 * h)


def test_septic_blend_derivatives_and_ends():
    for s in np.linspace(0.01, 0.99, 17):
        b, d1, d2, d3 = septic_blend(s)
        assert d1 == pytest.approx(_fd(lambda x: septic_blend(x)[0], s), rel=1e-7, abs=1e-9)
        assert d2 == pytest.approx(_fd(lambda x: septic_blend(x)[1], s), rel=1e-7, abs=1e-7)
        assert d3 == pytest.approx(_fd(lambda x: septic_blend(x)[2], s), rel=1e-6, abs=1e-6)
    assert septic_blend(0.0) == (0.0, 0.0, 0.0, 0.0)
    assert septic_blend(1.0) == (1.0, 0.0, 0.0, 0.0)
    # Continuous up to the jerk at both ends.
    for s in (1e-6, 1 - 1e-6):
        assert max(abs(x) for x in septic_blend(s)[1:]) < 1e-2


@pytest.mark.parametrize("motion", [
    PitchPauseMotion(HOME, np.radians([-4, 0, 6]), 0.3, 0.2),
    ForcedOscillationMotion("pitch", HOME, 0.01, 0.035, 4.77, 3, 2, 0.2),
    ForcedOscillationMotion("yaw", HOME, 0.0, 0.03, 3.0, 2, 1, 0.1),
    ForcedOscillationMotion("roll", HOME, 0.0, 0.03, 3.0, 2, 1, 0.1),
    ForcedOscillationMotion("heave", HOME, 0.0, 0.002, 3.0, 2, 1, 0.1),
])
def test_rates_match_finite_differences_everywhere(motion):
    times = np.linspace(0.0, motion.duration, 301)[1:-1]
    for t in times:
        x, xd, xdd = motion.variable(t)
        assert xd == pytest.approx(_fd(lambda s: motion.variable(s)[0], t), abs=1e-6)
        assert xdd == pytest.approx(_fd(lambda s: motion.variable(s)[1], t), abs=1e-4)
    # The pose: the motion vector's velocity and acceleration are the derivatives of its pose.
    for t in times[::10]:
        m0 = motion.motion_vector(t)
        p = lambda s: motion.motion_vector(s)[:3]
        rpy = lambda s: motion.rpy(s)
        np.testing.assert_allclose(m0[7:10], _fd(p, t), atol=1e-8)
        w = RollPitchYaw(rpy(t)).CalcAngularVelocityInParentFromRpyDt(_fd(rpy, t))
        np.testing.assert_allclose(m0[10:13], w, atol=1e-7)
        np.testing.assert_allclose(m0[13:16], _fd(lambda s: motion.motion_vector(s)[7:10], t),
                                   atol=1e-5)
        np.testing.assert_allclose(m0[16:19], _fd(lambda s: motion.motion_vector(s)[10:13], t),
                                   atol=1e-5)
        q = RollPitchYaw(rpy(t)).ToQuaternion().wxyz()
        np.testing.assert_allclose(m0[3:7], q, atol=1e-12)
        np.testing.assert_allclose(motion(t).rotation,
                                   RollPitchYaw(rpy(t)).ToRotationMatrix().matrix(), atol=1e-12)


def test_acceleration_is_continuous_at_the_joins():
    motion = ForcedOscillationMotion("pitch", HOME, 0.0, 0.035, 4.0, 2, 1, 0.25)
    joins = [motion.lead_in, *motion.full_amplitude_interval, motion.duration]
    for t in joins:
        before, after = motion.variable(t - 1e-7), motion.variable(t + 1e-7)
        assert after[2] == pytest.approx(before[2], abs=1e-3)
    pause = PitchPauseMotion(HOME, [0.0, 0.1], 0.5, 0.3)
    for t in (0.5, 0.8):
        assert pause.variable(t - 1e-7)[2] == pytest.approx(pause.variable(t + 1e-7)[2],
                                                            abs=1e-3)


def test_pitch_is_angle_of_attack_nose_up():
    motion = build_test_motion(ForcedOscillation(mean_deg=3.0, amplitude=1.0), load_rig())
    # alpha = -beta: +3 deg of angle of attack is a pitch of -3 deg (nose up).
    assert motion.rpy(0.0)[1] == pytest.approx(-math.radians(3.0))
    pause = build_test_motion(PitchPause(alphas_deg=[5.0, 7.0], dwell=1, transition=1),
                              load_rig())
    assert pause.rpy(0.5)[1] == pytest.approx(-math.radians(5.0))
    assert pause.rpy(2.5)[1] == pytest.approx(-math.radians(7.0))


def _scenario(motion, **changes):
    s = load_scenario("paper_section6", consistency=False)
    s.trajectory = motion
    s.duration = build_test_motion(motion, load_rig()).duration
    for k, v in changes.items():
        setattr(s, k, v)
    return s


def test_a_feasible_oscillation_loads():
    check_consistency(_scenario(ForcedOscillation(cycles=2, ramp_cycles=1)))


def test_frequency_above_the_servo_is_refused_naming_the_field():
    with pytest.raises(ScenarioError, match=r"frequency_hz is 20 Hz, above what the servo"):
        check_consistency(_scenario(ForcedOscillation(frequency_hz=20.0, amplitude=0.2,
                                                      cycles=2, ramp_cycles=1)))


def test_alpha_beyond_the_tables_is_refused():
    s = _scenario(PitchPause(alphas_deg=[0.0, 12.0], dwell=0.2, transition=0.2))
    deg = np.radians
    s.wind.alpha_table = list(deg([-10.0, 10.0]))
    s.wind.cl_table, s.wind.cd_table, s.wind.cm_table = [-0.6, 0.9], [0.05, 0.05], [0.0, 0.0]
    with pytest.raises(ScenarioError, match=r"alphas_deg reach alpha = 0 \.\. 12 deg, beyond"):
        check_consistency(s)


def test_a_motion_beyond_the_rigs_reach_is_refused():
    # 1.5 m above home: no tensions within the margin hold the body there.
    far = [0.0, 0.0, 0.42 + 1.5]
    with pytest.raises(ScenarioError, match=r"trajectory \(!PitchPause\)"):
        check_consistency(_scenario(PitchPause(alphas_deg=[0.0, 10.0], dwell=0.2,
                                               transition=0.5, position=far)))


def test_config_fields_are_checked():
    with pytest.raises(ValueError, match="ForcedOscillation.axis is 'surge'"):
        _validate_forced_oscillation(ForcedOscillation(axis="surge"))
    with pytest.raises(ValueError, match="ForcedOscillation.cycles is 0"):
        _validate_forced_oscillation(ForcedOscillation(cycles=0))


def test_the_frequency_limits_by_hand_and_against_the_linearised_loop():
    from cdpr_drake.model.batch import feasibility_batch, wire_geometry_batch
    from cdpr_drake.scenario.motion_check import (
        lowest_wire_mode_frequency, servo_corner_frequency)

    rig = load_rig()
    s = load_scenario("paper_section6", consistency=False)
    # The slowest drive: kp = 5.5 N m/rad on a = 7.52e-4 kg m^2 (docs/model.md §5, §9.2).
    assert servo_corner_frequency(s.controller, rig) == pytest.approx(
        math.sqrt(5.5 / 7.52e-4) / (2 * math.pi), rel=1e-9)
    geometry = wire_geometry_batch(rig, rig.home_position[None], np.eye(3)[None])
    tensions = feasibility_batch(rig, geometry).tensions[0]
    # The closed loop's slowest body-on-wires pair is at 344-363 rad/s (docs/model.md §11,
    # tests/test_linearization.py); the locked-reel estimate lands within 5 % of 344.
    assert lowest_wire_mode_frequency(rig, rig.home_position, np.eye(3), tensions) == \
        pytest.approx(344.0 / (2 * math.pi), rel=0.05)
