"""Scenarios: everything one simulation needs, as dataclasses loaded from YAML in layers.

The pattern is Drake's ``examples/hardware_sim``: a :class:`Scenario` dataclass nests Drake's
:class:`~pydrake.systems.analysis.SimulatorConfig` and is read with
:func:`pydrake.common.yaml.yaml_load_typed`. The dataclass defaults *are* the paper's Section 6
experiment, and every layer overrides only what it names:

1. ``Scenario()`` -- the paper's values (``load_scenario("paper_section6")`` states them
   explicitly, with comments, in ``data/scenarios/paper_section6.yaml``);
2. a scenario file (``load_scenario(path)``) or the name of a shipped one (the file stems in
   ``data/scenarios/``);
3. ``--set key.path=value`` overrides (``load_scenario(..., overrides=[...])``, the CLI).

The swappable blocks (trajectory, wind, tension criterion, controller, faults, the balance's
sensors and estimator) are fields whose YAML tag names the config class, as in
RussTedrake/manipulation's station::

    plugins: [my_pid.py]          # user files whose blocks the tags below may name
    tension:
      criterion: !MinTensionCriterion {}
    controller: !MyPidConfig {ki: 20.0}

Each block field is a :func:`~cdpr_drake.model.registry.slot_field` that names its default
block; the types the YAML loader reads are built from the block registry when a layer is read
(:func:`~cdpr_drake.model.registry.schema`), so a config registered with
``@cdpr_drake.register_block`` loads and dumps like a built-in. A tag, ``--set
controller=!PdConfig {}`` and ``scenario.controller = PdConfig()`` are the same choice. A mapping without a tag keeps
the current block (``--set controller.kp=[...]`` on a PdConfig scenario stays a PdConfig).
``plugins`` are imported before the rest of a layer is read; file entries are stored as
absolute paths, so a saved scenario reloads the same blocks from anywhere. A Scenario pickles
through its YAML text (the plugins are imported again on load).

The block configs live beside their blocks and are re-exported here.
"""

import copy
import difflib
import pickle
import dataclasses
import math
import os
import types
import typing
from dataclasses import dataclass, field
from typing import Iterable, Optional

import numpy as np

from pydrake.common.yaml import yaml_dump_typed, yaml_load, yaml_load_typed
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from cdpr_drake.scenario.balance_config import BalanceConfig
from cdpr_drake.model.registry import (
    BlockConfig, BlockError, build_block, registration_for, schema, slot_field)
from cdpr_drake.model.bounds import (
    CONFIG_BOUNDS, MAX_LOG_SAMPLES, MAX_WEIGHT_RATIO, SCENARIO_BOUNDS, SLOT_FIELDS, out_of_bounds)
from cdpr_drake.scenario.health_limits import HealthLimits
from cdpr_drake.scenario.layering import (
    OverrideError, dump_document, find_bad_field, keep_union_members, override_document,
    require_mappings)
from cdpr_drake.scenario.plugins import (
    PluginError, import_plugin, is_file_entry, plugin_module_name, resolve_plugin)
from cdpr_drake.scenario.motion_check import check_test_motion
from cdpr_drake.scenario.pose_check import first_unholdable_pose
from cdpr_drake.systems.controller import (
    PdConfig, PdFeedforwardConfig, check_gains_for_rig)
from cdpr_drake.systems.faults import (
    EncoderFault, MotorFailure, WireBreak, check_faults_for_scenario)
from cdpr_drake.systems.reference import PitchRampTrajectory, SplineTrajectory
from cdpr_drake.systems.tunnel_motions import ForcedOscillation, PitchPause
from cdpr_drake.systems.tension_optimizer import (
    INFEASIBLE_POLICIES, TensionOptimizerConfig, validate_tension_config)
from cdpr_drake.systems.wind import (
    ConstantWind, QuasiSteadyWind, ReplayWind, check_replay_times_for_run, load_wind_csv)
from cdpr_drake.model.tension.criteria import (
    MinTensionCriterion, PaperCriterion, PolygonCriterion, StiffnessCriterion)
from cdpr_drake.model.rig import RigError, load_rig
from cdpr_drake.model.yaml_text import (
    YamlTextError, read_yaml_document, shipped_or_file, shipped_yaml_files, yaml_document)

__all__ = [
    "PitchRampTrajectory", "SplineTrajectory",
    "StiffnessCriterion", "MinTensionCriterion", "PaperCriterion", "PolygonCriterion",
    "TensionOptimizerConfig",
    "PdFeedforwardConfig", "PdConfig",
    "QuasiSteadyWind", "ConstantWind", "ReplayWind",
    "WireBreak", "MotorFailure", "EncoderFault", "HealthLimits",
    "Scenario", "ScenarioError", "load_scenario", "save_scenario", "scenario_to_yaml",
    "scenario_from_yaml", "apply_overrides", "validate_scenario", "check_consistency",
    "shipped_scenarios",
    "PAPER_SCENARIO",
]


#: How the logged signals are sampled (Scenario.log_mode; see :mod:`cdpr_drake.sim.dense_log`).
LOG_MODES = ("dense", "periodic")


class ScenarioError(ValueError):
    """A scenario file or value is invalid; the message names the field."""


def _default_simulator_config():
    return SimulatorConfig(integration_scheme="runge_kutta3", accuracy=2e-4,
                           max_step_size=1.25e-3, use_error_control=True,
                           target_realtime_rate=0.0, publish_every_time_step=False)


@dataclass(eq=False)
class Scenario:
    """One simulation; the defaults are the paper's Section 6 experiment. Times in s.

    ``plugins``: the user's Python files (absolute once loaded) or module names whose
    registered blocks the tags may name; imported before the rest of a layer is read.
    ``rig`` is a rig file path ("" = the seed rig).
    ``log_period`` is the sampling period of the logged signals [s]; ``log_mode`` how they
    are sampled: "dense" (from the end of each integrator step, the continuous state
    interpolated by a cubic Hermite inside a step; no step ends for logging) or "periodic"
    (Drake's VectorLogSink: each sample a timed event that ends a step); see
    :mod:`cdpr_drake.sim.dense_log`.
    ``reference_period`` is the sampling period of the joint-space reference's inverse
    kinematics (Taylor-held in between, see JointSpaceReference); 0 evaluates it at
    every integrator stage.
    ``random_seed`` seeds every Drake random source (turbulence, encoder noise, the balance's
    sensors).
    ``faults`` lists the faults injected into the rig (blocks of the ``fault`` slot, e.g.
    ``!WireBreak {wire: w1, time: 0.5}``; docs/model.md §13).
    ``health`` holds the thresholds of the run-health verdict (:mod:`cdpr_drake.sim.health`).
    ``balance``: the sensors and load estimator of the balance (off by default; see
    :mod:`cdpr_drake.sim.balance`).
    """

    plugins: list[str] = field(default_factory=list)
    name: str = "paper_section6_stiffness"
    rig: str = ""
    duration: float = 4.0
    random_seed: int = 0
    log_period: float = 0.002
    log_mode: str = "dense"
    reference_period: float = 0.01
    simulator_config: SimulatorConfig = field(default_factory=_default_simulator_config)
    trajectory: BlockConfig = slot_field("trajectory", PitchRampTrajectory)
    wind: BlockConfig = slot_field("wind", QuasiSteadyWind)
    tension: TensionOptimizerConfig = field(default_factory=TensionOptimizerConfig)
    controller: BlockConfig = slot_field("controller", PdFeedforwardConfig)
    faults: list = slot_field("fault", many=True)
    health: HealthLimits = field(default_factory=HealthLimits)
    balance: BalanceConfig = field(default_factory=BalanceConfig)

    def __eq__(self, other):
        # SimulatorConfig (a bound C++ struct) compares by identity: compare its fields.
        if type(other) is not type(self):
            return NotImplemented
        return all(_field_values(getattr(self, f.name)) == _field_values(getattr(other, f.name))
                   for f in dataclasses.fields(self))

    __hash__ = None

    def __reduce__(self):
        # SimulatorConfig does not pickle; the YAML text does (and names the plugins), if every
        # block's config can be imported where it is unpickled.
        problem = unreloadable_blocks(self)
        if problem:
            raise pickle.PicklingError(f"scenario {self.name!r} cannot be pickled: {problem}")
        return _scenario_from_pickle, (scenario_to_yaml(self),)

    def load_rig(self):
        """The rig this scenario runs on: the file ``rig`` names, or the seed rig when it is
        empty; loaded once per file version and shared (a Rig is immutable). Raises
        :class:`~cdpr_drake.model.rig.RigError` when the file does not load."""
        return _cached_rig(self.rig)

    def __copy__(self):
        return Scenario(**{f.name: getattr(self, f.name) for f in dataclasses.fields(self)})

    def __deepcopy__(self, memo):
        return Scenario(**{f.name: copy.deepcopy(getattr(self, f.name), memo)
                           for f in dataclasses.fields(self)})


def _block_configs(scenario):
    return [("trajectory", scenario.trajectory), ("wind", scenario.wind),
            ("tension.criterion", scenario.tension.criterion), ("controller", scenario.controller)]


def unreloadable_blocks(scenario) -> str:
    """Why ``scenario``'s YAML would not reload elsewhere ("" when it would): a block whose
    config class is neither the library's nor from a module its ``plugins`` import (a class
    defined in a script, ``__main__`` or an interactive interpreter)."""
    loaded = {plugin_module_name(entry) for entry in scenario.plugins}
    problems = []
    for path, config in _block_configs(scenario):
        module = type(config).__module__
        if module.split(".")[0] == "cdpr_drake" or module in loaded:
            continue
        problems.append(f"{path} is a !{type(config).__name__} from {module!r}, which its "
                        f"plugins do not import")
    if not problems:
        return ""
    return ("; ".join(problems) + ". Put the block in a Python file and list it under "
            "plugins: (or pass the module name there) so that the scenario reloads where the "
            "block is not already registered")


def _field_values(value):
    if isinstance(value, SimulatorConfig):
        return tuple((f.name, getattr(value, f.name)) for f in SimulatorConfig.__fields__)
    return value


def _scenario_from_pickle(text):
    return _layer(Scenario(), _parse(text, "a pickled scenario"), "a pickled scenario", None,
                  validate=False)


PAPER_SCENARIO = "paper_section6.yaml"


def shipped_scenarios() -> dict:
    """``{name: path}`` of the scenarios shipped in ``cdpr_drake/data/scenarios`` (name = stem)."""
    return shipped_yaml_files("scenarios")


def _scenario_path(name_or_path) -> str:
    if name_or_path is None:
        name_or_path = os.path.splitext(PAPER_SCENARIO)[0]
    path = shipped_or_file(name_or_path, "scenarios")
    if path is not None:
        return path
    path, shipped = os.fspath(name_or_path), shipped_scenarios()
    raise ScenarioError(f"scenario {path!r} is neither a file nor a shipped scenario (shipped: "
                        f"{list(shipped)}); pass a scenario YAML path or one of those names")


def load_scenario(name_or_path: "Optional[str | os.PathLike]" = None, *,
                  defaults: Optional[Scenario] = None, overrides: Iterable[str] = (),
                  consistency: bool = True) -> Scenario:
    """The scenario of a YAML file, or of a shipped scenario by name (default: the paper's
    Section 6, ``"paper_section6"``), layered onto ``defaults`` (default ``Scenario()``, the
    paper's values), then the ``overrides`` (``"key.path=value"`` strings, YAML values) on top.
    ``consistency=False`` leaves out :func:`check_consistency` (the checks that relate fields
    to each other), for a layer that more layers will complete (a sweep's base).

    The file's ``plugins`` are imported before the rest of it is read; file names in it
    (``rig``, plugins, a ReplayWind's ``csv_path``) are relative to the file.
    """
    path = _scenario_path(name_or_path)
    where = f"scenario {path!r}"
    document = _parse_file(path, where)
    if isinstance(document, dict) and "name" not in document:
        # A file that names no scenario runs under its own name, not the paper's.
        document["name"] = os.path.splitext(os.path.basename(path))[0]
    if isinstance(overrides, str):
        overrides = [overrides]
    overrides = list(overrides)
    scenario = _layer(copy.deepcopy(defaults) if defaults is not None else Scenario(),
                      document, where, os.path.dirname(os.path.abspath(path)),
                      whole=consistency and not overrides)
    return apply_overrides(scenario, overrides, where=where, consistency=consistency)


def scenario_from_yaml(text: str, defaults: Optional[Scenario] = None, *,
                       base_dir: Optional[str] = None, consistency: bool = True) -> Scenario:
    """Parse a scenario from a YAML string (same rules as :func:`load_scenario`, and its
    ``consistency``; relative file names are relative to ``base_dir``, default the working
    directory)."""
    return _layer(copy.deepcopy(defaults) if defaults is not None else Scenario(),
                  _parse(text, "scenario"), "scenario", base_dir, whole=consistency)


def apply_overrides(scenario: Scenario, overrides: Iterable[str], *,
                    where: str = "scenario", consistency: bool = True) -> Scenario:
    """``scenario`` with each ``"key.path=value"`` override layered on top, in order (a copy).

    The value is YAML: ``wind.airspeed=20``, ``controller.kp=[1, 1, 1, 1, 1, 1, 1, 1]``,
    ``controller=!PdConfig {}``. A path or value the scenario rejects raises ScenarioError
    naming the override. The checks that relate fields to each other (a fault's time to the
    duration, the tension margin to the rig's wires, ...) run once, after the last override,
    so that ``--set duration=60 --set trajectory.beta_rate=-0.01`` is judged as a whole;
    their message names ``where`` (the scenario's source) and the overrides."""
    if isinstance(overrides, str):
        overrides = [overrides]
    overrides = list(overrides)
    for item in overrides:
        try:
            document = override_document(item)
        except OverrideError as e:
            raise ScenarioError(str(e)) from None
        # File names on the command line are relative to where the user stands.
        scenario = _layer(copy.deepcopy(scenario), document, f"--set {item}", os.getcwd(),
                          whole=False)
    if overrides and consistency:
        given = ", ".join(f"--set {item}" for item in overrides)
        check_consistency(scenario, where=f"{where} with {given}")
    return scenario


def _parse(text: str, where: str):
    try:
        document = yaml_document(text or "", where)
    except YamlTextError as e:
        raise ScenarioError(str(e)) from None
    return {} if document is None else document


def _parse_file(path: str, where: str):
    try:
        _, document = read_yaml_document(path, where)
    except YamlTextError as e:
        raise ScenarioError(str(e)) from None
    if document is None:
        # An empty file is a slip (a failed save, the wrong file), not a wish for the defaults.
        raise ScenarioError(f"{where} is empty (no fields, only comments or null); write at "
                            f"least one field, or load no file for the paper's defaults")
    return document


def _layer(base: Scenario, document, where: str, base_dir: Optional[str], *,
           validate: bool = True, whole: bool = True) -> Scenario:
    """``document`` (untyped YAML) merged onto ``base``: plugins first, union members kept
    unless a tag is named, relative file names resolved against ``base_dir``. ``whole``: also
    run the checks between fields (False for a layer that more layers follow)."""
    if not isinstance(document, dict):
        raise ScenarioError(f"{where}: the document is a {type(document).__name__}; a scenario "
                            f"is a mapping of field names (name:, duration:, controller:, ...)")
    document = copy.deepcopy(document)
    if "plugins" in document:
        entries = document["plugins"]
        if not (isinstance(entries, list) and all(isinstance(e, str) and e for e in entries)):
            raise ScenarioError(f"{where}: plugins is {entries!r}; give a list of Python files "
                                f"(relative to the scenario file) or module names")
        resolved = [resolve_plugin(e, base_dir) for e in entries]
        for entry in resolved:
            try:
                import_plugin(entry, where)
            except PluginError as e:
                raise ScenarioError(str(e)) from e
        document["plugins"] = base.plugins + [e for e in resolved if e not in base.plugins]
    if "faults" in document:
        _require_fault_list(document["faults"], where)
    loaded_as = schema(Scenario)  # after the plugins: their tags are in it
    _check_plain_tags(loaded_as, document, where)
    keep_union_members(loaded_as, document, base)
    _require_gain_lists(document, base, where)
    try:
        require_mappings(loaded_as, document)
    except ValueError as e:
        raise ScenarioError(f"{where}: {e}") from None
    if document:
        text = dump_document(document)
        try:
            scenario = yaml_load_typed(schema=loaded_as, data=text, defaults=base)
        except (RuntimeError, AssertionError, KeyError, TypeError, ValueError) as e:
            raise ScenarioError(f"{where}: {_locate(e, document)}") from None
    else:
        scenario = base
    if base_dir is not None:
        _resolve_relative_paths(scenario, document, base_dir)
    if validate:
        validate_scenario(scenario, where=where, consistency=whole)
    return scenario


def _check_plain_tags(hint, document, where: str, path: str = "") -> None:
    """In place: drop a YAML tag on a field that holds one type only (``tension:
    !TensionOptimizerConfig {...}``, which the typed loader reads as an unknown key ``_tag``)
    when it names that type; refuse any other tag there, naming the field."""
    if not (isinstance(document, dict) and dataclasses.is_dataclass(hint)):
        return
    for f in dataclasses.fields(hint):
        value = document.get(f.name)
        plain = isinstance(f.type, type) and (dataclasses.is_dataclass(f.type)
                                              or f.type is SimulatorConfig)
        if not (plain and isinstance(value, dict)):
            continue
        name = f"{path}.{f.name}" if path else f.name
        tag = value.get("_tag")
        if tag is not None:
            if tag != "!" + f.type.__name__:
                raise ScenarioError(f"{where}: {name} is tagged {tag}, but it is always a "
                                    f"{f.type.__name__} (no other block fits there); remove "
                                    f"the tag")
            del value["_tag"]
        _check_plain_tags(f.type, value, where, name)


_SERVO_TAGS = ("!PdFeedforwardConfig", "!PdConfig")


def _require_gain_lists(document: dict, base: Scenario, where: str) -> None:
    """Refuse a scalar kp or kd of a built-in servo config (untyped YAML, tags kept), which
    the typed loader rejects as "'int' object is not iterable": a scenario gives one gain per
    drive."""
    controller = document.get("controller")
    if not (isinstance(controller, dict) and controller.get("_tag") in _SERVO_TAGS):
        return
    for name in ("kp", "kd"):
        value = controller.get(name)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            rig_file = document.get("rig", base.rig)
            try:
                m = _rig_of(dataclasses.replace(base, rig=rig_file), _raise_message).num_wires
            except ScenarioError:
                m = None
            count = f" ({m} on {'the seed rig' if not rig_file else 'its rig'})" if m else ""
            example = ", ".join([f"{value:g}"] * (m or 2)) + ("" if m else ", ...")
            raise ScenarioError(f"{where}: controller.{name} is {value:g}; a scenario gives "
                                f"one gain per drive, as a list{count}, e.g. "
                                f"controller.{name}=[{example}]")


def _raise_message(field_name, message):
    raise ScenarioError(message)


_FAULT_FORM = "faults: [!WireBreak {wire: w3, time: 0.5}]"


def _require_fault_list(value, where: str) -> None:
    """Refuse a ``faults`` value (untyped YAML) that is not a list of tagged fault configs.

    pydrake's typed loader does not: it reads a mapping's keys, a string or a bare tagged
    mapping as list items, each into the Union's first member, so ``faults: {w2: 3.0}`` broke
    wire w2 at t = 0. Requiring the tag on every entry keeps ``[w3]`` and ``[{w1: 1}]`` from
    becoming WireBreaks too."""
    if not isinstance(value, list):
        raise ScenarioError(f"{where}: faults is {_shown(value)}; give a list of tagged "
                            f"faults, e.g. {_FAULT_FORM} (faults: [] for none)")
    for k, item in enumerate(value):
        if not (isinstance(item, dict) and "_tag" in item):
            raise ScenarioError(f"{where}: faults[{k}] is {_shown(item)}; each fault is a "
                                f"tagged mapping (!WireBreak, !MotorFailure, !EncoderFault, "
                                f"...), e.g. {_FAULT_FORM}")


def _shown(value) -> str:
    """``value`` (untyped YAML) as one line of YAML flow text, its tags written."""
    if isinstance(value, dict):
        tag = value.get("_tag")
        body = ", ".join(f"{k}: {_shown(v)}" for k, v in value.items() if k != "_tag")
        return (f"{tag} " if tag else "") + "{" + body + "}"
    if isinstance(value, list):
        return "[" + ", ".join(_shown(v) for v in value) + "]"
    if value is None:
        return "null"
    if isinstance(value, str):
        return value if value.strip() and value.strip() == value else repr(value)
    return str(value)


def _resolve_relative_paths(scenario: Scenario, document: dict, folder: str) -> None:
    """File names a layer names (``rig``, a replay CSV) are relative to its file."""
    def resolve(name):
        if name and not os.path.isabs(name) and os.path.exists(os.path.join(folder, name)):
            return os.path.join(folder, name)
        return name

    if "rig" in document:
        scenario.rig = resolve(scenario.rig)
    wind = document.get("wind")
    if isinstance(wind, dict) and "csv_path" in wind and hasattr(scenario.wind, "csv_path"):
        scenario.wind.csv_path = resolve(scenario.wind.csv_path)


def _locate(error, document) -> str:
    """What the typed loader refused, as "<field> is <value>; give <what the field takes>"
    (pydrake's loader does not always say which field failed, nor what it takes); the
    loader's own message, prefixed with the field, when the field's type cannot be found."""
    try:
        where = find_bad_field(schema(Scenario), document, "")
    except Exception:  # noqa: BLE001 -- an odd document: keep the loader's message
        where = None
    if not where:
        return str(error)
    try:
        found = _schema_at(schema(Scenario), document, where)
    except Exception:  # noqa: BLE001 -- as above
        found = None
    if found is None:
        return f"field {where!r}: {error}"
    owner, hint, value = found
    if hint is None:
        names = _field_names(owner)
        key = where.rsplit(".", 1)[-1]
        close = difflib.get_close_matches(key, names, n=1)
        return (f"{where} is not a field of {owner.__name__}; "
                + (f"did you mean {close[0]!r}? " if close else "") + f"its fields are {names}")
    return f"{where} is {_shown(value)}; give {_expected(hint)}"


def _field_names(hint) -> list:
    if dataclasses.is_dataclass(hint):
        return [f.name for f in dataclasses.fields(hint)]
    return [f.name for f in getattr(hint, "__fields__", ())]


def _field_type(hint, key):
    if dataclasses.is_dataclass(hint):
        return typing.get_type_hints(hint).get(key)
    return {f.name: f.type for f in getattr(hint, "__fields__", ())}.get(key)


def _schema_at(hint, node, path: str):
    """``(owner, type, value)`` of the dotted ``path`` (``a.b[2].c``) in the untyped document
    ``node`` read against ``hint``: the field's type (None when ``owner`` has no such
    field) and its value; Unions follow the document's tags. None when the path leaves the
    hint."""
    owner, value = hint, node
    steps = path.replace("[", ".[").split(".")
    for step in steps:
        hint = _member_of(hint, value)
        if step.startswith("["):
            if typing.get_origin(hint) is not list or not isinstance(value, list):
                return None
            hint, value = typing.get_args(hint)[0], value[int(step[1:-1])]
            continue
        if not isinstance(value, dict):
            return None
        owner, hint, value = hint, _field_type(hint, step), value.get(step)
        if hint is None:
            return owner, None, value
    return owner, hint, value


def _member_of(hint, value):
    """The member of a Union ``hint`` that ``value`` (untyped YAML) names by its tag
    (an untagged mapping fills the first member), else ``hint``."""
    if typing.get_origin(hint) not in (typing.Union, types.UnionType):
        return hint
    members = [a for a in typing.get_args(hint) if a is not type(None)]
    if isinstance(value, dict):
        tag = str(value.get("_tag", "!" + members[0].__name__))[1:]
        return next((m for m in members if m.__name__ == tag), members[0])
    return members[0] if len(members) == 1 else hint


def _expected(hint) -> str:
    """What a field of type ``hint`` takes, in words."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        members = [a for a in args if a is not type(None)]
        optional = " or null" if len(members) < len(args) else ""
        if len(members) == 1:
            return _expected(members[0]) + optional
        return ("a mapping tagged with one of "
                + ", ".join(f"!{m.__name__}" for m in members) + optional)
    if origin is list:
        item = _expected(args[0]) if args else "values"
        return "a list of " + {"a number": "numbers", "an integer": "integers",
                               "a string": "strings"}.get(item, f"items, each {item}")
    words = {float: "a number", int: "an integer", bool: "true or false", str: "a string"}
    if hint in words:
        return words[hint]
    names = _field_names(hint)
    if names:
        return f"a mapping of {hint.__name__}'s fields ({', '.join(names)})"
    return f"a {getattr(hint, '__name__', hint)}"


def scenario_to_yaml(scenario: Scenario) -> str:
    """The whole scenario as YAML, every block with its tag (so the text reloads to the same
    blocks onto any defaults)."""
    dumped_as = schema(Scenario)
    document = yaml_load(data=yaml_dump_typed(scenario, schema=dumped_as))
    keep_union_members(dumped_as, document, scenario)
    for item, config in zip(document.get("faults") or [], scenario.faults):
        if isinstance(item, dict) and "_tag" not in item:  # the union's first member
            item["_tag"] = "!" + type(config).__name__
    return dump_document(document)


def save_scenario(scenario: Scenario, path) -> None:
    with open(path, "w") as f:
        f.write(scenario_to_yaml(scenario))


_BLOCK_FIELDS = (("trajectory", "trajectory"), ("wind", "wind"),
                 ("tension.criterion", "criterion"), ("controller", "controller"),
                 ("balance.tension_sensor", "sensor"), ("balance.encoder", "sensor"),
                 ("balance.accelerometer", "sensor"), ("balance.estimator", "estimator"))


def validate_scenario(s: Scenario, where: str = "scenario", *,
                      consistency: bool = True, rig=None) -> Scenario:
    """Check values the dataclass types cannot; raise ScenarioError naming the field.

    The one entry point of the scenario checks, run by the loaders on every layer and by
    :func:`cdpr_drake.sim.diagram.build_diagram` (and so :func:`cdpr_drake.sim.simulate.simulate`)
    on the scenario it is given, however it was made: a Scenario edited in Python gets the
    same checks as its YAML text or ``--set``.
    Each block's config is checked by the ``validate`` function it was registered with.
    Rig-dependent sizes (one gain per drive) are checked when the blocks are built.
    ``consistency``: also run :func:`check_consistency` (the checks between fields), against
    ``rig`` when given (else the scenario's own rig).
    """
    def fail(field_name, message):
        raise ScenarioError(f"{where}: {field_name} {message}")

    def finite(x):
        return isinstance(x, (int, float)) and math.isfinite(x)

    if not (isinstance(s.plugins, list) and all(isinstance(p, str) and p for p in s.plugins)):
        fail("plugins", f"is {s.plugins!r}; give a list of Python files or module names")
    for entry in s.plugins:
        if is_file_entry(entry) and not os.path.isabs(entry):
            fail("plugins", f"entry {entry!r} is relative; scenarios store plugin files as "
                            f"absolute paths (load the scenario from its file)")
    if not (finite(s.duration) and s.duration > 0):
        fail("duration", f"is {s.duration}; give a positive time [s]")
    if not (finite(s.log_period) and s.log_period > 0):
        fail("log_period", f"is {s.log_period}; give a positive period [s]")
    if s.log_mode not in LOG_MODES:
        fail("log_mode", f"is {s.log_mode!r}; use one of {list(LOG_MODES)} (dense: samples "
                         f"that do not end integrator steps; periodic: Drake's VectorLogSink)")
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
    try:
        validate_tension_config(t)
    except ValueError as e:
        fail("tension:", str(e))

    for path, slot in _BLOCK_FIELDS:
        config = s
        for name in path.split("."):
            config = getattr(config, name)
        try:
            registration = registration_for(slot, config)
        except BlockError as e:
            fail(path, f"is not a registered block: {e}")
        _check_block_bounds(slot, registration, config, fail)  # before its own validate
        if registration.validate is not None:
            try:
                registration.validate(config)
            except (TypeError, ValueError) as e:
                fail(f"{path} (!{registration.tag}):", str(e))

    if not isinstance(s.faults, list):
        fail("faults", f"is {s.faults!r}; give a list of tagged fault configs, e.g. "
                       f"[!WireBreak {{wire: w1, time: 0.5}}]")
    for k, config in enumerate(s.faults):
        try:
            registration = registration_for("fault", config)
        except BlockError as e:
            fail(f"faults[{k}]", f"is not a registered fault block: {e}")
        if registration.validate is not None:
            try:
                registration.validate(config)
            except ValueError as e:
                fail(f"faults[{k}] (!{registration.tag}):", str(e))
    sc = s.simulator_config
    if sc.integration_scheme not in GetIntegrationSchemes():
        fail("simulator_config.integration_scheme", f"is {sc.integration_scheme!r}; use one of "
                                                    f"{GetIntegrationSchemes()}")
    for name in ("accuracy", "max_step_size"):
        if not (finite(getattr(sc, name)) and getattr(sc, name) > 0):
            fail(f"simulator_config.{name}", f"is {getattr(sc, name)}; give a positive number")
    _check_bounds(s, fail)
    if consistency:
        check_consistency(s, where, rig=rig)
    return s


def check_consistency(s: Scenario, where: str = "scenario", *, rig=None) -> Scenario:
    """The checks of a field against others (a field-by-field valid ``s``) and against its
    rig: the rig loads; ``tension.bound_margin`` leaves every wire a non-empty band
    [t_min + margin, t_max - margin]; the rig can hold every desired pose of the run
    (:mod:`cdpr_drake.scenario.pose_check`, sampled every ``reference_period``); the faults fit the
    rig, the balance and the run (:func:`cdpr_drake.systems.faults.check_faults_for_scenario`);
    a ReplayWind's time column covers the run
    (:func:`cdpr_drake.systems.wind.check_replay_times_for_run`).
    ``rig``: the Rig to check against instead of the scenario's ``rig`` file.
    Raises ScenarioError naming the fields."""
    def fail(field_name, message):
        raise ScenarioError(f"{where}: {field_name} {message}")

    rig = _rig_of(s, fail) if rig is None else rig
    margin = s.tension.bound_margin
    low, high = rig.t_min + margin, rig.t_max - margin
    empty = np.flatnonzero(low > high)
    if empty.size:
        i = empty[0]
        largest = float(np.min(rig.t_max - rig.t_min)) / 2
        fail("tension.bound_margin",
             f"is {margin:g} N: wire {rig.wire_names[i]}'s band [t_min + margin, t_max - "
             f"margin] is [{low[i]:g}, {high[i]:g}] N, empty, so no tension is admissible "
             f"(rig {s.rig or 'the seed rig'!r}); give a margin of at most {largest:g} N, "
             f"half the narrowest wire's t_max - t_min")

    if isinstance(s.controller, (PdFeedforwardConfig, PdConfig)):
        tag = type(s.controller).__name__
        try:
            check_gains_for_rig(s.controller, rig, label=lambda names: (
                names.replace("k", "controller.k") + f" (!{tag})"))
        except ValueError as e:
            raise ScenarioError(f"{where}: {e}") from None

    start = s.simulator_config.start_time
    check_faults_for_scenario(s, rig, fail)
    if isinstance(s.wind, ReplayWind):
        try:
            check_replay_times_for_run(load_wind_csv(s.wind.csv_path)[0], start, s.duration,
                                       f"wind.csv_path {s.wind.csv_path!r}")
        except ValueError as e:
            raise ScenarioError(f"{where}: {e}") from None
    _check_desired_poses(s, rig, start, fail)
    check_test_motion(s, rig, fail)
    return s


#: The trajectory fields that set the desired attitude, by config type.
_ATTITUDE_FIELDS = {PitchRampTrajectory: "trajectory.beta_start or trajectory.beta_rate",
                    PitchPause: "trajectory.alphas_deg",
                    ForcedOscillation: "trajectory.mean_deg, mean_m or amplitude",
                    SplineTrajectory: "trajectory.rpy or trajectory.positions"}


def _check_desired_poses(s: Scenario, rig, start: float, fail) -> None:
    """Refuse a run whose desired trajectory reaches a pose the rig cannot hold (the run would
    stop there); sampled at the reference rate (``reference_period``, else the tension
    period). A trajectory System with input ports is not a function of time only: skipped."""
    trajectory = build_block("trajectory", s.trajectory, rig)
    if trajectory.num_input_ports():
        return
    period = s.reference_period or s.tension.period
    pose = first_unholdable_pose(trajectory, rig, start, s.duration, period)
    if pose is None:
        return
    tag = registration_for("trajectory", s.trajectory).tag
    fields = _ATTITUDE_FIELDS.get(type(s.trajectory), "trajectory")
    fail(f"trajectory (!{tag}):", f"{pose.describe()}; the run would stop there. Change "
         f"{fields}, or give a duration below {pose.time - start:g} s")


_RIGS = {}  # (path, mtime_ns, size) -> Rig: a scenario is checked at every layer


def _cached_rig(path: str):
    """The rig of a scenario's ``rig`` field ("" = the seed rig), loaded once per file version
    (its path, modification time and size); a Rig is immutable, so it is shared."""
    try:
        if not path:
            key = ("",)
        else:
            info = os.stat(path)
            key = (os.path.abspath(path), info.st_mtime_ns, info.st_size)
    except (OSError, TypeError, ValueError):
        return load_rig(path)  # names the problem
    if key not in _RIGS:
        _RIGS[key] = load_rig(path) if path else load_rig()
    return _RIGS[key]


def _rig_of(s: Scenario, fail):
    """The scenario's rig; a rig that does not load fails naming ``rig``."""
    try:
        return s.load_rig()
    except RigError as e:
        fail("rig", f"is {s.rig!r}, which does not load: {e}")


def _field(owner, dotted: str):
    for key in dotted.split("."):
        owner = getattr(owner, key)
    return owner


def _bound_message(value, bad, bound) -> str:
    shown = f"{value!r}" if not isinstance(value, list) else f"{value} (entry {bad:g})"
    return (f"is {shown}; it must lie in {bound.describe()}"
            + (f" ({bound.why})" if bound.why else "") + " (docs/input-bounds.md)")


def _check_bounds(s: Scenario, fail) -> None:
    """The ranges of :mod:`cdpr_drake.model.bounds` for the scenario's own fields."""
    if isinstance(s.random_seed, bool) or not isinstance(s.random_seed, int):
        fail("random_seed", f"is {s.random_seed!r}; give an integer")
    for name, bound in SCENARIO_BOUNDS.items():
        value = _field(s, name)
        bad = out_of_bounds(value, bound)
        if bad is not None:
            fail(name, _bound_message(value, bad, bound))
    if 0 < s.reference_period < 1e-5:
        fail("reference_period", f"is {s.reference_period}; give 0 (continuous) or a period "
                                 f">= 1e-5 s")
    if s.log_period > s.duration:
        fail("log_period", f"is {s.log_period} s, longer than duration {s.duration} s: the run "
                           f"would log its first sample only; give a log_period <= duration "
                           f"(the paper's scenario logs every 0.002 s)")
    samples = s.duration / s.log_period
    if samples > MAX_LOG_SAMPLES:
        fail("log_period", f"is {s.log_period} s: {samples:.3g} samples over duration "
                           f"{s.duration} s, more than {MAX_LOG_SAMPLES} (1.8 kB each in "
                           f"memory); raise log_period or shorten duration")


def _check_block_bounds(slot, registration, config, fail) -> None:
    """The ranges of a built-in block's config fields (a user's block checks its own)."""
    bounds = CONFIG_BOUNDS.get((slot, registration.tag))
    if bounds is None or not registration.config_type.__module__.startswith("cdpr_drake."):
        return
    for key, bound in bounds.items():
        value = _field(config, key)
        bad = out_of_bounds(value, bound)
        if bad is not None:
            fail(f"{SLOT_FIELDS[slot]}.{key}", f"(!{registration.tag}) "
                 + _bound_message(value, bad, bound))
    weights = getattr(config, "weights", None) if slot == "criterion" else None
    positive = [w for w in (weights or []) if isinstance(w, (int, float)) and w > 0]
    if positive and max(positive) > MAX_WEIGHT_RATIO * min(positive):
        fail(f"{SLOT_FIELDS[slot]}.weights", f"(!{registration.tag}) is {weights}: the "
             f"largest is more than {MAX_WEIGHT_RATIO:g} times the smallest positive one, "
             f"which the solver cannot resolve; use weights of comparable size (or 0)")


def replace(scenario: Scenario, **changes) -> Scenario:
    """A copy of the scenario with top-level fields replaced."""
    return dataclasses.replace(scenario, **changes)
