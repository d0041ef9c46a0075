"""Scenarios: everything one simulation needs, as dataclasses loaded from YAML.

The pattern is Drake's ``examples/hardware_sim``: a :class:`Scenario` dataclass
nests Drake's :class:`~pydrake.systems.analysis.SimulatorConfig` and is read with
:func:`pydrake.common.yaml.yaml_load_typed`. Blocks that can be swapped (the
trajectory, the wind, the tension criterion, the controller) are ``Union`` fields
whose YAML tag names the config class, as in RussTedrake/manipulation's station::

    tension:
      period: 0.01
      criterion: !MinTensionCriterion {}
    controller: !PdController
      kp: [10, 10, 5.5, 5.5, 5.5, 5.5, 5.5, 5.5]

``load_scenario()`` returns the paper's Section 6 scenario (package data
``data/scenarios/paper_section6.yaml``); ``load_scenario(path)`` reads another
file on top of the dataclass defaults.
"""

import dataclasses
import math
import os
from dataclasses import dataclass, field
from importlib import resources
from typing import Optional, Union

from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.systems.analysis import SimulatorConfig

from cdpr_drake.systems.wind import QuasiSteadyWind, WindConfig

__all__ = [
    "PitchRampTrajectory", "SplineTrajectory",
    "StiffnessCriterion", "MinTensionCriterion", "PaperCriterion", "PolygonCriterion",
    "TensionOptimizerConfig",
    "PdFeedforwardConfig", "PdConfig",
    "Scenario", "ScenarioError", "load_scenario", "save_scenario", "scenario_to_yaml",
    "PAPER_SCENARIO",
]


class ScenarioError(ValueError):
    """A scenario file or value is invalid; the message names the field."""


# ---- desired trajectory -----------------------------------------------------

@dataclass
class PitchRampTrajectory:
    """beta_d(t) = beta_start + beta_rate t at a fixed position (m); None = the rig's home."""

    position: Optional[list[float]] = None
    beta_start: float = math.pi / 30
    beta_rate: float = -math.pi / 45


@dataclass
class SplineTrajectory:
    """Cubic spline (C2, zero end rates) through pose knots: times [s], positions [m], rpy [rad]."""

    times: list[float] = field(default_factory=list)
    positions: list[list[float]] = field(default_factory=list)
    rpy: list[list[float]] = field(default_factory=list)


# ---- tension criteria -------------------------------------------------------

@dataclass
class StiffnessCriterion:
    """Eq. 21: maximise g1 K_XX + g2 K_ZZ + g3 K_beta_beta, an LP (MathematicalProgram + Clp).

    normalization: "elastic" divides each term by the zero-tension elastic stiffness of
    that axis at the current pose (MODEL-NOTES 5), "none" uses the raw weighted sum.
    max_tension_step: optional |T - T_prev|_inf bound [N] per sample (MODEL-NOTES 6).
    """

    weights: list[float] = field(default_factory=lambda: [0.3, 0.3, 0.4])
    normalization: str = "elastic"
    max_tension_step: Optional[float] = None


@dataclass
class MinTensionCriterion:
    """Minimise T^T W T (the paper's baseline); ``weights`` is diag(W), None = identity."""

    weights: Optional[list[float]] = None


@dataclass
class PaperCriterion:
    """The paper's Steps 1-4 (Section 5); epsilon is the Step 4 continuity threshold [N]."""

    weights: list[float] = field(default_factory=lambda: [0.3, 0.3, 0.4])
    normalization: str = "elastic"
    epsilon: Optional[float] = None


@dataclass
class PolygonCriterion:
    """Exact vertex enumeration of the 2-D feasible lambda polygon (m = 8 only)."""

    weights: list[float] = field(default_factory=lambda: [0.3, 0.3, 0.4])
    normalization: str = "elastic"


TensionCriterion = Union[StiffnessCriterion, MinTensionCriterion, PaperCriterion, PolygonCriterion]


@dataclass
class TensionOptimizerConfig:
    """The discrete tension block. ``period`` [s] (100 Hz in the paper).

    infeasible_policy: what a step with no feasible lambda does — "keep_nearest"
    (default: use the least-violating tensions, clipped to [t_min, t_max], and count
    the event), "hold_previous" (keep the last feasible tensions), or "fail" (stop
    the simulation with an error naming the time).
    include_wind_estimate: add the wind model's wrench at the desired pose to the
    feed-forward of Eq. 19 (MODEL-NOTES 8; off in the paper).
    """

    period: float = 0.01
    criterion: TensionCriterion = field(default_factory=StiffnessCriterion)
    infeasible_policy: str = "keep_nearest"
    include_wind_estimate: bool = False


# ---- controllers ------------------------------------------------------------

_PAPER_KP = [10.0, 10.0, 5.5, 5.5, 5.5, 5.5, 5.5, 5.5]
_PAPER_KD = [0.25, 0.25, 0.15, 0.15, 0.15, 0.15, 0.15, 0.15]


@dataclass
class PdFeedforwardConfig:
    """Eq. 17. Gains per drive [N m/rad], [N m s/rad]; servo_period 0 = continuous, else <= 1e-3 s."""

    kp: list[float] = field(default_factory=lambda: list(_PAPER_KP))
    kd: list[float] = field(default_factory=lambda: list(_PAPER_KD))
    servo_period: float = 0.0


@dataclass
class PdConfig:
    """PD servo without feed-forward (baseline)."""

    kp: list[float] = field(default_factory=lambda: list(_PAPER_KP))
    kd: list[float] = field(default_factory=lambda: list(_PAPER_KD))
    servo_period: float = 0.0


ControllerConfig = Union[PdFeedforwardConfig, PdConfig]


def _default_simulator_config():
    return SimulatorConfig(integration_scheme="runge_kutta3", accuracy=1e-4,
                           max_step_size=2e-3, use_error_control=True,
                           target_realtime_rate=0.0, publish_every_time_step=False)


@dataclass
class Scenario:
    """One simulation. ``rig`` is a rig file path ("" = the seed rig); times in s.

    ``log_period`` is the sampling period of the logged signals [s].
    ``random_seed`` seeds every Drake random source (turbulence).
    """

    name: str = "scenario"
    rig: str = ""
    duration: float = 4.0
    random_seed: int = 0
    log_period: float = 0.002
    simulator_config: SimulatorConfig = field(default_factory=_default_simulator_config)
    trajectory: Union[PitchRampTrajectory, SplineTrajectory] = field(
        default_factory=PitchRampTrajectory)
    wind: WindConfig = field(default_factory=QuasiSteadyWind)
    tension: TensionOptimizerConfig = field(default_factory=TensionOptimizerConfig)
    controller: ControllerConfig = field(default_factory=PdFeedforwardConfig)


PAPER_SCENARIO = "paper_section6.yaml"


def load_scenario(path: "Optional[str | os.PathLike]" = None, *, defaults: Optional[Scenario] = None
                  ) -> Scenario:
    """Load a scenario YAML file onto the defaults; no path = the paper's Section 6 scenario."""
    if path is None:
        ref = resources.files("cdpr_drake") / "data" / "scenarios" / PAPER_SCENARIO
        with resources.as_file(ref) as p:
            return load_scenario(p, defaults=defaults)
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ScenarioError(f"scenario file {path!r} does not exist; pass a scenario YAML path or "
                            f"call load_scenario() for the paper's scenario")
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=path,
                                   defaults=defaults if defaults is not None else Scenario())
    except (RuntimeError, AssertionError, KeyError, TypeError, ValueError) as e:
        raise ScenarioError(f"scenario file {path!r}: {e}") from None
    validate_scenario(scenario, where=f"scenario {path!r}")
    return scenario


def scenario_from_yaml(text: str, defaults: Optional[Scenario] = None) -> Scenario:
    """Parse a scenario from a YAML string (same rules as :func:`load_scenario`)."""
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text,
                                   defaults=defaults if defaults is not None else Scenario())
    except (RuntimeError, AssertionError, KeyError, TypeError, ValueError) as e:
        raise ScenarioError(f"scenario: {e}") from None
    validate_scenario(scenario)
    return scenario


def scenario_to_yaml(scenario: Scenario) -> str:
    return yaml_dump_typed(scenario)


def save_scenario(scenario: Scenario, path) -> None:
    with open(path, "w") as f:
        f.write(scenario_to_yaml(scenario))


def validate_scenario(s: Scenario, where: str = "scenario") -> Scenario:
    """Check values the dataclass types cannot; raise ScenarioError naming the field."""
    if not s.duration > 0:
        raise ScenarioError(f"{where}: duration is {s.duration}; give a positive time [s]")
    if not s.log_period > 0:
        raise ScenarioError(f"{where}: log_period is {s.log_period}; give a positive period [s]")
    if not s.tension.period > 0:
        raise ScenarioError(f"{where}: tension.period is {s.tension.period}; give a positive "
                            f"period [s] (the paper: 0.01)")
    if s.tension.infeasible_policy not in ("keep_nearest", "hold_previous", "fail"):
        raise ScenarioError(f"{where}: tension.infeasible_policy is "
                            f"{s.tension.infeasible_policy!r}; use keep_nearest, hold_previous "
                            f"or fail")
    crit = s.tension.criterion
    if hasattr(crit, "normalization") and crit.normalization not in ("elastic", "none"):
        raise ScenarioError(f"{where}: tension.criterion.normalization is {crit.normalization!r}; "
                            f"use 'elastic' or 'none'")
    if hasattr(crit, "weights") and crit.weights is not None and not isinstance(
            crit, MinTensionCriterion) and len(crit.weights) != 3:
        raise ScenarioError(f"{where}: tension.criterion.weights {crit.weights} must be 3 "
                            f"numbers (g1 for K_XX, g2 for K_ZZ, g3 for K_beta_beta)")
    if s.simulator_config.integration_scheme == "" :
        raise ScenarioError(f"{where}: simulator_config.integration_scheme is empty")
    return s


def replace(scenario: Scenario, **changes) -> Scenario:
    """A copy of the scenario with top-level fields replaced."""
    return dataclasses.replace(scenario, **changes)
