"""The wind-tunnel test motions as blocks of the ``trajectory`` slot (docs/model.md §15.1).

``trajectory: !PitchPause {alphas_deg: [-4, 0, 4], dwell: 1.0, transition: 0.5}`` holds each
angle of attack in turn; ``trajectory: !ForcedOscillation {axis: pitch, mean_deg: 0,
amplitude: 2, frequency_hz: 4.77, cycles: 6, ramp_cycles: 2}`` oscillates one attitude angle
(or the height, ``axis: heave``, ``mean_m`` and ``amplitude`` in m) about the rig's home
position. Their build functions return the pose trajectories of
:mod:`cdpr_drake.model.tunnel_motions`, which the slot wraps in a DesiredTrajectorySource.

Each config checks its own fields here; the checks against the rig, the wind and the servo
(reach, feasible tensions, frequency against the servo and the wire modes) run when a scenario
is loaded (:mod:`cdpr_drake.scenario.motion_check`).
"""

import math
from dataclasses import dataclass, field
from typing import Optional

from cdpr_drake.model.checks import is_finite_number
from cdpr_drake.model.registry import register_block
from cdpr_drake.model.tunnel_motions import AXES, ForcedOscillationMotion, PitchPauseMotion

__all__ = ["PitchPause", "ForcedOscillation", "build_test_motion", "test_variable_range"]

#: The largest test angle a motion may ask for [deg]: roll-pitch-yaw angles are singular at 90.
MAX_TEST_ANGLE_DEG = 80.0


@dataclass
class PitchPause:
    """Hold each angle of attack ``alphas_deg`` [deg] for ``dwell`` [s]; move between them in
    ``transition`` [s] (septic blend, continuous in acceleration); ``position`` [m] of O'
    (None = the rig's home)."""

    alphas_deg: list[float] = field(default_factory=lambda: [-4.0, -2.0, 0.0, 2.0, 4.0, 6.0])
    dwell: float = 1.0
    transition: float = 0.5
    position: Optional[list[float]] = None


@dataclass
class ForcedOscillation:
    """x(t) = mean + amplitude e(t) sin(2 pi frequency_hz (t - lead_in)) of the test variable of
    ``axis`` (pitch: alpha, yaw: sideslip, roll: roll angle, all in deg, about ``mean_deg``;
    heave: height above the position in m, about ``mean_m``), ``cycles`` whole cycles at full
    amplitude between ramps of ``ramp_cycles`` cycles each, after ``lead_in`` [s] at the mean;
    ``position`` [m] of O' (None = the rig's home)."""

    axis: str = "pitch"
    mean_deg: float = 0.0
    mean_m: float = 0.0
    amplitude: float = 2.0
    frequency_hz: float = 4.7746482927568605
    cycles: int = 6
    ramp_cycles: int = 2
    lead_in: float = 0.5
    position: Optional[list[float]] = None


def _check_position(tag, position):
    if position is not None and (len(position) != 3
                                 or not all(map(is_finite_number, position))):
        raise ValueError(f"{tag}.position is {position}; give 3 coordinates [m] or null for "
                         f"the rig's home position")


def _validate_pitch_pause(config: PitchPause) -> None:
    alphas = config.alphas_deg
    if not alphas or not all(map(is_finite_number, alphas)):
        raise ValueError(f"PitchPause.alphas_deg is {alphas}; give one or more finite angles "
                         f"of attack [deg]")
    worst = max(alphas, key=abs)
    if abs(worst) > MAX_TEST_ANGLE_DEG:
        raise ValueError(f"PitchPause.alphas_deg has {worst} deg; keep every angle within "
                         f"+-{MAX_TEST_ANGLE_DEG:g} deg (roll-pitch-yaw is singular at 90)")
    for name in ("dwell", "transition"):
        value = getattr(config, name)
        if not (is_finite_number(value) and value > 0):
            raise ValueError(f"PitchPause.{name} is {value!r}; give a time > 0 [s]")
    _check_position("PitchPause", config.position)


def _validate_forced_oscillation(config: ForcedOscillation) -> None:
    if config.axis not in AXES:
        raise ValueError(f"ForcedOscillation.axis is {config.axis!r}; use one of {list(AXES)}")
    for name in ("mean_deg", "mean_m", "amplitude", "frequency_hz", "lead_in"):
        if not is_finite_number(getattr(config, name)):
            raise ValueError(f"ForcedOscillation.{name} is {getattr(config, name)!r}; give a "
                             f"finite number")
    if not config.amplitude > 0:
        raise ValueError(f"ForcedOscillation.amplitude is {config.amplitude}; give an "
                         f"amplitude > 0 ({'m' if config.axis == 'heave' else 'deg'})")
    if not config.frequency_hz > 0:
        raise ValueError(f"ForcedOscillation.frequency_hz is {config.frequency_hz}; give a "
                         f"frequency > 0 [Hz]")
    if config.lead_in < 0:
        raise ValueError(f"ForcedOscillation.lead_in is {config.lead_in}; give a time >= 0 [s]")
    for name, low in (("cycles", 1), ("ramp_cycles", 1)):
        value = getattr(config, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValueError(f"ForcedOscillation.{name} is {value!r}; give an integer >= {low}")
    if config.axis != "heave":
        worst = abs(config.mean_deg) + config.amplitude
        if worst > MAX_TEST_ANGLE_DEG:
            raise ValueError(f"ForcedOscillation.mean_deg + amplitude reach {worst:g} deg; "
                             f"keep |mean_deg| + amplitude within {MAX_TEST_ANGLE_DEG:g} deg")
    _check_position("ForcedOscillation", config.position)


def _position(config, rig):
    return rig.home_position if config.position is None else config.position


def build_test_motion(config, rig):
    """The pose trajectory of a :class:`PitchPause` or :class:`ForcedOscillation`."""
    if isinstance(config, PitchPause):
        return PitchPauseMotion(_position(config, rig), [math.radians(a) for a in
                                                         config.alphas_deg],
                                config.dwell, config.transition)
    heave = config.axis == "heave"
    mean = config.mean_m if heave else math.radians(config.mean_deg)
    amplitude = config.amplitude if heave else math.radians(config.amplitude)
    return ForcedOscillationMotion(config.axis, _position(config, rig), mean, amplitude,
                                   config.frequency_hz, config.cycles, config.ramp_cycles,
                                   config.lead_in)


def test_variable_range(config):
    """(axis, lowest, highest) of the test variable [rad, or m for heave]."""
    if isinstance(config, PitchPause):
        return "pitch", math.radians(min(config.alphas_deg)), math.radians(max(config.alphas_deg))
    if config.axis == "heave":
        return "heave", config.mean_m - config.amplitude, config.mean_m + config.amplitude
    return (config.axis, math.radians(config.mean_deg - config.amplitude),
            math.radians(config.mean_deg + config.amplitude))


register_block("trajectory", PitchPause, validate=_validate_pitch_pause)(build_test_motion)
register_block("trajectory", ForcedOscillation,
               validate=_validate_forced_oscillation)(build_test_motion)
