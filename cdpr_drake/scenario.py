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
import typing
from dataclasses import dataclass, field
from importlib import resources
from typing import Optional, Union

from pydrake.common.yaml import yaml_dump_typed, yaml_load, yaml_load_typed
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from cdpr_drake.systems.controller import MAX_SERVO_PERIOD, PAPER_KD, PAPER_KP
from cdpr_drake.systems.wind import QuasiSteadyWind, WindConfig

__all__ = [
    "PitchRampTrajectory", "SplineTrajectory",
    "StiffnessCriterion", "MinTensionCriterion", "PaperCriterion", "PolygonCriterion",
    "TensionOptimizerConfig",
    "PdFeedforwardConfig", "PdConfig",
    "Scenario", "ScenarioError", "load_scenario", "save_scenario", "scenario_to_yaml",
    "scenario_from_yaml", "validate_scenario",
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
    bound_margin: shrink the bounds of Eq. 20 by this much on both sides [N], so that
    disturbances the feed-forward does not know (the wind) keep the *actual* tensions
    inside [t_min, t_max] (the paper scenario uses 15 N).
    include_wind_estimate: add the wind block's current output (its wrench on the model at
    the actual state, as a measured-load estimate would be) to the
    feed-forward of Eq. 19 (MODEL-NOTES 8; off in the paper).
    """

    period: float = 0.01
    criterion: TensionCriterion = field(default_factory=StiffnessCriterion)
    infeasible_policy: str = "keep_nearest"
    include_wind_estimate: bool = False
    bound_margin: float = 0.0


# ---- controllers ------------------------------------------------------------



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


ControllerConfig = Union[PdFeedforwardConfig, PdConfig]


def _default_simulator_config():
    return SimulatorConfig(integration_scheme="runge_kutta3", accuracy=1e-3,
                           max_step_size=2e-3, use_error_control=True,
                           target_realtime_rate=0.0, publish_every_time_step=False)


@dataclass
class Scenario:
    """One simulation. ``rig`` is a rig file path ("" = the seed rig); times in s.

    ``log_period`` is the sampling period of the logged signals [s].
    ``reference_period`` is the sampling period of the joint-space reference's inverse
    kinematics (Taylor-held in between, see JointSpaceReference); 0 evaluates it at
    every integrator stage.
    ``random_seed`` seeds every Drake random source (turbulence).
    """

    name: str = "scenario"
    rig: str = ""
    duration: float = 4.0
    random_seed: int = 0
    log_period: float = 0.002
    reference_period: float = 0.01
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
        raise ScenarioError(f"scenario file {path!r}: {_locate(e, filename=path)}") from None
    _resolve_relative_paths(scenario, os.path.dirname(os.path.abspath(path)))
    validate_scenario(scenario, where=f"scenario {path!r}")
    return scenario


def _resolve_relative_paths(scenario: Scenario, folder: str) -> None:
    """File names in a scenario file (``rig``, a replay CSV) are relative to that file."""
    def resolve(name):
        if name and not os.path.isabs(name) and os.path.exists(os.path.join(folder, name)):
            return os.path.join(folder, name)
        return name

    scenario.rig = resolve(scenario.rig)
    if hasattr(scenario.wind, "csv_path"):
        scenario.wind.csv_path = resolve(scenario.wind.csv_path)


def scenario_from_yaml(text: str, defaults: Optional[Scenario] = None) -> Scenario:
    """Parse a scenario from a YAML string (same rules as :func:`load_scenario`)."""
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text,
                                   defaults=defaults if defaults is not None else Scenario())
    except (RuntimeError, AssertionError, KeyError, TypeError, ValueError) as e:
        raise ScenarioError(f"scenario: {_locate(e, data=text)}") from None
    validate_scenario(scenario)
    return scenario


def _locate(error, data=None, filename=None) -> str:
    """The loader's message, prefixed with the dotted path of the offending field when it
    can be found (pydrake's loader does not always say which field failed)."""
    try:
        document = yaml_load(data=data, filename=filename)
        where = _find_bad_field(Scenario, document, "")
    except Exception:  # the document itself does not parse: keep the loader's message
        where = None
    return f"field {where!r}: {error}" if where else str(error)


def _find_bad_field(schema, node, path):
    """Dotted path of the first value in ``node`` (untyped YAML) that ``schema`` rejects."""
    origin = typing.get_origin(schema)
    if origin is Union:
        options = [a for a in typing.get_args(schema) if a is not type(None)]
        if node is None and len(options) < len(typing.get_args(schema)):
            return None
        if isinstance(node, dict) and "_tag" in node:
            tag = node["_tag"].lstrip("!")
            match = [a for a in options if getattr(a, "__name__", None) == tag]
            if not match:
                return path or "<root>"
            node = {k: v for k, v in node.items() if k != "_tag"}
            return _find_bad_field(match[0], node, path)
        return _find_bad_field(options[0], node, path)
    if origin in (list, typing.List):
        if not isinstance(node, list):
            return path
        (item,) = typing.get_args(schema) or (typing.Any,)
        for i, x in enumerate(node):
            bad = _find_bad_field(item, x, f"{path}[{i}]")
            if bad:
                return bad
        return None
    if schema in (float, int):
        if isinstance(node, bool) or not isinstance(node, (int, float, str)):
            return path
        try:
            value = schema(node)
        except (TypeError, ValueError):
            return path
        return path if schema is int and isinstance(node, float) and value != node else None
    if schema is bool:
        return None if isinstance(node, bool) or node in ("true", "false") else path
    if schema is str:
        return None if isinstance(node, str) else path
    if dataclasses.is_dataclass(schema):
        types = typing.get_type_hints(schema)
    elif hasattr(schema, "__fields__"):
        types = {f.name: f.type for f in schema.__fields__}
    else:
        return None
    if not isinstance(node, dict):
        return path or "<root>"
    for key, value in node.items():
        if key == "_tag":
            continue
        sub = f"{path}.{key}" if path else key
        if key not in types:
            return sub
        bad = _find_bad_field(types[key], value, sub)
        if bad:
            return bad
    return None


def scenario_to_yaml(scenario: Scenario) -> str:
    return yaml_dump_typed(scenario)


def save_scenario(scenario: Scenario, path) -> None:
    with open(path, "w") as f:
        f.write(scenario_to_yaml(scenario))


def validate_scenario(s: Scenario, where: str = "scenario") -> Scenario:
    """Check values the dataclass types cannot; raise ScenarioError naming the field.

    Rig-dependent sizes (one gain per drive) are checked when the blocks are built.
    """
    def fail(field_name, message):
        raise ScenarioError(f"{where}: {field_name} {message}")

    def finite(x):
        return isinstance(x, (int, float)) and math.isfinite(x)

    if not (finite(s.duration) and s.duration > 0):
        fail("duration", f"is {s.duration}; give a positive time [s]")
    if not (finite(s.log_period) and s.log_period > 0):
        fail("log_period", f"is {s.log_period}; give a positive period [s]")
    if not (finite(s.reference_period) and s.reference_period >= 0):
        fail("reference_period", f"is {s.reference_period}; give 0 (continuous) or a positive "
                                 f"period [s]")

    traj = s.trajectory
    if isinstance(traj, PitchRampTrajectory):
        if traj.position is not None and (len(traj.position) != 3 or not all(
                finite(x) for x in traj.position)):
            fail("trajectory.position", f"is {traj.position}; give 3 coordinates [m] or null "
                                        f"for the rig's home position")
        for name in ("beta_start", "beta_rate"):
            if not finite(getattr(traj, name)):
                fail(f"trajectory.{name}", f"is {getattr(traj, name)}; give a finite number")
    elif isinstance(traj, SplineTrajectory):
        from cdpr_drake.trajectory import PiecewisePolynomialPose

        try:
            PiecewisePolynomialPose(traj.times, traj.positions, traj.rpy)
        except ValueError as e:
            fail("trajectory", f"(SplineTrajectory) is invalid: {e}")

    try:
        from cdpr_drake.systems.wind import WindLoad

        WindLoad(s.wind)
    except ValueError as e:
        fail("wind", f"({type(s.wind).__name__}) is invalid: {e}")

    t = s.tension
    if not (finite(t.bound_margin) and t.bound_margin >= 0):
        fail("tension.bound_margin", f"is {t.bound_margin}; give a margin >= 0 [N]")
    if not (finite(t.period) and t.period > 0):
        fail("tension.period", f"is {t.period}; give a positive period [s] (the paper: 0.01)")
    if t.infeasible_policy not in ("keep_nearest", "hold_previous", "fail"):
        fail("tension.infeasible_policy", f"is {t.infeasible_policy!r}; use keep_nearest, "
                                          f"hold_previous or fail")
    crit = t.criterion
    if hasattr(crit, "normalization") and crit.normalization not in ("elastic", "none"):
        fail("tension.criterion.normalization", f"is {crit.normalization!r}; use 'elastic' or "
                                                f"'none'")
    if isinstance(crit, MinTensionCriterion):
        if crit.weights is not None and not all(finite(w) and w > 0 for w in crit.weights):
            fail("tension.criterion.weights", f"is {crit.weights}; give positive weights (one "
                                              f"per wire, diag(W)) or null for the identity")
    elif len(crit.weights) != 3 or not all(finite(w) and w >= 0 for w in crit.weights):
        fail("tension.criterion.weights", f"is {crit.weights}; give 3 numbers >= 0 (g1 for "
                                          f"K_XX, g2 for K_ZZ, g3 for K_beta_beta)")
    for name in ("max_tension_step", "epsilon"):
        value = getattr(crit, name, None)
        if value is not None and not (finite(value) and value > 0):
            fail(f"tension.criterion.{name}", f"is {value}; give a positive tension step [N] "
                                              f"or null")

    c = s.controller
    for name in ("kp", "kd"):
        gains = getattr(c, name)
        if not gains or not all(finite(g) and g >= 0 for g in gains):
            fail(f"controller.{name}", f"is {gains}; give finite gains >= 0, one per drive")
    if len(c.kp) != len(c.kd):
        fail("controller.kd", f"has {len(c.kd)} gains but controller.kp has {len(c.kp)}; give "
                              f"one of each per drive")

    if not (c.servo_period == 0 or (finite(c.servo_period)
                                     and 0 < c.servo_period <= MAX_SERVO_PERIOD)):
        fail("controller.servo_period", f"is {c.servo_period}; use 0 (continuous) or a period "
                                        f"<= {MAX_SERVO_PERIOD} s (MODEL-NOTES 4: a 100 Hz "
                                        f"sampled servo is unstable)")

    sc = s.simulator_config
    if sc.integration_scheme not in GetIntegrationSchemes():
        fail("simulator_config.integration_scheme", f"is {sc.integration_scheme!r}; use one of "
                                                    f"{GetIntegrationSchemes()}")
    for name in ("accuracy", "max_step_size"):
        if not (finite(getattr(sc, name)) and getattr(sc, name) > 0):
            fail(f"simulator_config.{name}", f"is {getattr(sc, name)}; give a positive number")
    return s


def replace(scenario: Scenario, **changes) -> Scenario:
    """A copy of the scenario with top-level fields replaced."""
    return dataclasses.replace(scenario, **changes)
