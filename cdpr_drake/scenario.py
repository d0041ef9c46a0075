"""Scenarios: everything one simulation needs, as dataclasses loaded from YAML.

The pattern is Drake's ``examples/hardware_sim``: a :class:`Scenario` dataclass
nests Drake's :class:`~pydrake.systems.analysis.SimulatorConfig` and is read with
:func:`pydrake.common.yaml.yaml_load_typed`. Blocks that can be swapped (the
trajectory, the wind, the tension criterion, the controller) are ``Union`` fields
whose YAML tag names the config class, as in RussTedrake/manipulation's station (the Unions
follow the block registry, :mod:`cdpr_drake.blocks`: a config registered with
``@cdpr_drake.register_block`` loads and dumps like a built-in; the configs live beside their
blocks and are re-exported here)::

    tension:
      period: 0.01
      criterion: !MinTensionCriterion {}
    controller: !PdConfig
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

from cdpr_drake.blocks import BlockError, bind_config_field, config_union, registration_for
from cdpr_drake.systems.controller import PdConfig, PdFeedforwardConfig
from cdpr_drake.systems.reference import PitchRampTrajectory, SplineTrajectory
from cdpr_drake.systems.tension_optimizer import INFEASIBLE_POLICIES, TensionOptimizerConfig
from cdpr_drake.systems.wind import ConstantWind, QuasiSteadyWind, ReplayWind
from cdpr_drake.tension.criteria import (
    MinTensionCriterion, PaperCriterion, PolygonCriterion, StiffnessCriterion)

__all__ = [
    "PitchRampTrajectory", "SplineTrajectory",
    "StiffnessCriterion", "MinTensionCriterion", "PaperCriterion", "PolygonCriterion",
    "TensionOptimizerConfig",
    "PdFeedforwardConfig", "PdConfig",
    "QuasiSteadyWind", "ConstantWind", "ReplayWind",
    "Scenario", "ScenarioError", "load_scenario", "save_scenario", "scenario_to_yaml",
    "scenario_from_yaml", "validate_scenario",
    "PAPER_SCENARIO",
]


class ScenarioError(ValueError):
    """A scenario file or value is invalid; the message names the field."""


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
    trajectory: config_union("trajectory") = field(default_factory=PitchRampTrajectory)
    wind: config_union("wind") = field(default_factory=QuasiSteadyWind)
    tension: TensionOptimizerConfig = field(default_factory=TensionOptimizerConfig)
    controller: config_union("controller") = field(default_factory=PdFeedforwardConfig)


for _name in ("trajectory", "wind", "controller"):
    bind_config_field(Scenario, _name, _name)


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


_BLOCK_FIELDS = (("trajectory", "trajectory"), ("wind", "wind"),
                 ("tension.criterion", "criterion"), ("controller", "controller"))


def validate_scenario(s: Scenario, where: str = "scenario") -> Scenario:
    """Check values the dataclass types cannot; raise ScenarioError naming the field.

    Each block's config is checked by the ``validate`` function it was registered with.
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

    t = s.tension
    if not (finite(t.bound_margin) and t.bound_margin >= 0):
        fail("tension.bound_margin", f"is {t.bound_margin}; give a margin >= 0 [N]")
    if not (finite(t.period) and t.period > 0):
        fail("tension.period", f"is {t.period}; give a positive period [s] (the paper: 0.01)")
    if t.infeasible_policy not in INFEASIBLE_POLICIES:
        fail("tension.infeasible_policy", f"is {t.infeasible_policy!r}; use one of "
                                          f"{list(INFEASIBLE_POLICIES)}")

    for path, slot in _BLOCK_FIELDS:
        config = t.criterion if slot == "criterion" else getattr(s, path)
        try:
            registration = registration_for(slot, config)
        except BlockError as e:
            fail(path, f"is not a registered block: {e}")
        if registration.validate is not None:
            try:
                registration.validate(config)
            except ValueError as e:
                fail(f"{path} (!{registration.tag}):", str(e))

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
