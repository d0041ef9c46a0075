"""The thresholds of the run-health verdict: a scenario's ``health:`` section.

The verdict itself is :func:`cdpr_drake.sim.health.assess`, a step after the run.
"""

from dataclasses import dataclass
from typing import Optional

__all__ = ["HealthLimits"]


@dataclass
class HealthLimits:
    """The thresholds of the run-health verdict (the scenario's ``health:``).

    brief_duration: a rule's condition holding at most this long in total [s] is a brief
        excursion (warn); longer is sustained (fail).
    tension_tolerance: how far an actual tension may go beyond [t_min, t_max] before it
        counts [N].
    max_position_error: bound on |p - p_d| [m].
    max_pitch_error: bound on |beta - beta_d| [rad].
    max_attitude_error: bound on the angle of the rotation from the desired attitude to the
        actual one [rad].
    max_length_residual: bound on the balance's length residual |l(X̂) - l̂| [m]; None (the
        default) derives it at each sample from the balance's sensors (one encoder count plus
        4 sigma of the gauges' errors through the stretch compensation, docs/model.md §14.5).

    The tracking bounds default to just above the paper's worst published errors (pitch
    0.0619 rad and X 0.0185 m, its minimum-tension run): errors the paper's own suspension
    shows are not a failure; ours are ~100x smaller (docs/model.md §12).
    """

    brief_duration: float = 0.05
    tension_tolerance: float = 0.0
    max_position_error: float = 0.025
    max_pitch_error: float = 0.08
    max_attitude_error: float = 0.1
    max_length_residual: Optional[float] = None
