"""Blocks the user plugs in: one registry of config dataclass -> build function per slot.

A *slot* is a place in the wind-tunnel diagram that a block fills. Each slot states a port
contract (below, and in :data:`SLOTS`); a block is a config dataclass (its fields are the YAML
keys, its class name the YAML tag) and a function ``build(config, rig)`` that makes the block::

    import cdpr_drake as cd

    @dataclass
    class MyPidConfig:
        ki: float = 0.0

    @cd.register_block("controller", MyPidConfig)
    def build_my_pid(config, rig):
        return MyPidController(rig, config.ki)     # a Drake System honouring the contract

A scenario then selects it with ``controller: !MyPidConfig {ki: 1.0}`` (list the file under
``plugins:`` so that loading the scenario imports it); ``--set 'controller=!MyPidConfig {}'`` and
``scenario.controller = MyPidConfig()`` are the same choice. The built-in blocks register
through the same call, beside their blocks.

A dataclass field that a block fills is a :func:`slot_field`, which names the field's default
config once (``controller: BlockConfig = slot_field("controller", PdFeedforwardConfig)``). The
dataclass itself is never changed: :func:`schema` builds, from the registry as it is when a
scenario loads, the type the YAML loader and dumper read (each slot field the Union of the
slot's registered configs, its default first).

The slots (m = number of wires; sizes are of vector-valued ports):

``controller``
    A System. Inputs, each connected when the block declares it: ``joint_reference`` (3m)
    [theta_d, theta_dot_d, theta_ddot_d] rad, rad/s, rad/s^2; ``drive_state`` (2m)
    [theta, theta_dot]; ``desired_tension`` (m) N. Output ``torque`` (m) N m at the motor
    shafts, before the drives' saturation. A Drake state-feedback controller (inputs
    ``estimated_state``, ``desired_state``, output ``control``, as
    ``pydrake.systems.controllers.PidController``) fits through
    :func:`cdpr_drake.systems.controller_adapter.adapt_state_feedback`, which renames the ports
    and adds the paper's feed-forward A theta_ddot_d + C theta_dot_d + r T_d.
``wind``
    A System. Output ``aero_wrench`` (6) [force N; moment about O' N m], world frame; optional
    output ``gust_velocity`` (3) m/s, world; optional input ``aircraft_state`` (13)
    [p_WO, quaternion wxyz, v_WO, w_WB], world. Every random input port (declared with a
    RandomDistribution) is fed by a Drake RandomSource seeded from the scenario's
    ``random_seed``, sampled at the block's unique periodic discrete-update period.
``trajectory``
    A System with output ``desired_motion`` (19) [p_WO, quaternion wxyz, V, A], world, true
    angular velocity, and optionally ``desired_rpy`` (3) rad; or a pose trajectory object (a
    callable ``t -> PoseSample``, as :mod:`cdpr_drake.model.trajectory`'s) that the library wraps in
    a :class:`~cdpr_drake.systems.reference.DesiredTrajectorySource`.
``criterion``
    A tension solver object (the :class:`~cdpr_drake.model.tension.TensionSolver` interface): an
    attribute ``m`` (the number of wires) and ``solve(geometry, F, eta, phi, N=None,
    previous_tensions=None) -> TensionResult``. The TensionOptimizer block calls it.
``fault``
    A System in the rig part, one per entry of the scenario's ``faults:`` list
    (:mod:`cdpr_drake.systems.faults`, docs/model.md §13). Output ``fault_active`` (1), 1.0
    once the fault acts. Optional outputs, each summed over the faults into the rig's input of
    the same name: ``wire_broken`` (m), 1.0 where the wire carries no tension;
    ``motor_free`` (m), 1.0 where the motor applies no torque; ``reel_locked`` (m), 1.0
    where the reel cannot turn. Optional input ``drive_state`` (2m) [theta, theta_dot], the
    true drive state or, with output ``measured_drive_state`` (2m), the previous sensor
    fault's reading: such blocks are chained in list order and the last reading is the
    ``drive_state`` the controller sees. Likewise optional input ``sensor_tension`` (m) N, the
    balance's tension sensor reading, with output ``measured_tension`` (m), chained: the last
    is the ``measured_tension`` the balance's estimator reads. Random input ports are fed by
    RandomSources seeded from the scenario's ``random_seed``, sampled every ``noise_period``
    [s] of the block's config (1 ms when it has none).
``sensor``
    A System of the balance (a scenario's ``balance.tension_sensor``, ``balance.encoder`` and
    ``balance.accelerometer``, docs/model.md §14). Inputs named like rig outputs are connected
    to them: ``wire_tension`` (m) N, ``drive_state`` (2m), ``aircraft_state`` (13),
    ``aircraft_acceleration`` (6), ...; random input ports are fed like the wind's, sampled at
    the block's periodic update period. Outputs ``measured_tension`` (m) N (a tension sensor),
    ``measured_angle`` (m) rad, the motor angles (an encoder), ``measured_acceleration`` (6)
    (an accelerometer).
``estimator``
    A System of the balance (``balance.estimator``): inputs ``measured_tension`` (m),
    ``measured_angle`` (m) and ``desired_motion`` (19), each connected when declared (other
    inputs named like rig outputs too, ``measured_acceleration`` (6) from the accelerometer);
    output ``estimated_aero_wrench`` (6) [force N; moment about O' N m], world, and optionally
    ``estimated_motion`` (19), the pose, velocity and acceleration it used, laid out as
    ``desired_motion``, and ``length_residual`` (m) [m], which the run health checks.

Input ports a block does not declare are left unconnected; input ports outside the contract are
exported from the diagram (see :func:`cdpr_drake.sim.diagram.build_diagram`). A block that breaks its
contract (a missing or wrongly sized port, a build function returning the wrong kind of thing)
raises :class:`BlockError` when the diagram is built, naming the slot, the tag and the port.

A new slot is one :func:`declare_slot` call (plus the place in the diagram that builds it).
"""

import dataclasses
import difflib
import sys
import typing
from dataclasses import dataclass, field
from typing import Callable, Optional, Union

from pydrake.common.yaml import yaml_dump_typed
from pydrake.systems.framework import PortDataType, System

__all__ = ["BlockError", "Port", "Slot", "Registration", "SLOTS", "declare_slot",
           "register_block", "unregister_block", "build_block", "registration_for",
           "registered_configs", "BlockConfig", "slot_field", "schema", "set_slot_adapter",
           "contract_error"]


class BlockError(TypeError, ValueError):
    """A block registration, or a built block, that breaks its slot's contract."""


@dataclass(frozen=True)
class Port:
    """One port of a slot's contract. ``size`` is a number or a multiple of the number of
    wires m ("m", "2m", "3m")."""

    name: str
    size: str
    required: bool = False
    meaning: str = ""

    def expected_size(self, m: int) -> int:
        if self.size.endswith("m"):
            return int(self.size[:-1] or 1) * m
        return int(self.size)

    def describe(self, m: Optional[int] = None) -> str:
        size = self.size if m is None or not self.size.endswith("m") else (
            f"{self.size} = {self.expected_size(m)}")
        return f"{self.name!r} ({size}{', ' + self.meaning if self.meaning else ''})"


@dataclass(frozen=True)
class Registration:
    """A config type registered for a slot with its build (and optional validate) function."""

    slot: str
    config_type: type
    build: Callable
    validate: Optional[Callable] = None

    @property
    def tag(self) -> str:
        return self.config_type.__name__

    @property
    def origin(self) -> str:
        return _origin(self.config_type)


@dataclass(eq=False)
class Slot:
    """A place in the diagram that a registered block fills, and its port contract.

    ``adapt(result, registration, rig)``: what a build function may return besides a System
    (the trajectory slot wraps a pose trajectory; the criterion slot checks a solver object).
    ``system``: False when the slot's blocks are not Systems (then ``adapt`` checks them).
    """

    name: str
    summary: str
    inputs: tuple = ()
    outputs: tuple = ()
    system: bool = True
    adapt: Optional[Callable] = None
    _registrations: dict = field(default_factory=dict, repr=False)
    _defaults: set = field(default_factory=set, repr=False)

    def contract(self, m: Optional[int] = None) -> str:
        def ports(kind, specs):
            return [f"{kind} {p.describe(m)}{'' if p.required else ' (optional)'}"
                    for p in specs]

        parts = ports("input", self.inputs) + ports("output", self.outputs)
        return f"{self.summary}" + (f": {'; '.join(parts)}" if parts else "")


#: slot name -> Slot, in declaration order.
SLOTS: dict = {}


def declare_slot(slot: Slot) -> Slot:
    """Add a slot to :data:`SLOTS` (the place in the diagram that builds it is separate)."""
    if slot.name in SLOTS:
        raise BlockError(f"declare_slot: a slot named {slot.name!r} exists already")
    SLOTS[slot.name] = slot
    return slot


def _slot(name) -> Slot:
    try:
        return SLOTS[name]
    except (KeyError, TypeError):
        raise BlockError(f"no block slot {name!r}; the slots are {list(SLOTS)}") from None


def _origin(cls) -> str:
    module = sys.modules.get(cls.__module__)
    where = getattr(module, "__file__", None)
    return f"{cls.__module__}.{cls.__qualname__}" + (f" in {where}" if where else "")


def _same_definition(a: type, b: type) -> bool:
    """The same class, or the same class statement run again (a module reloaded)."""
    return a is b or (a.__module__ == b.__module__ and a.__qualname__ == b.__qualname__)


def register_block(slot: str, config_type: type, *, validate: Optional[Callable] = None):
    """Register ``config_type`` (a dataclass) for ``slot``; use as a decorator on
    ``build(config, rig) -> block``.

    The config's class name is its YAML tag (``!MyPidConfig``); every field needs a default
    (a tag with no keys builds the defaults) and a type the YAML loader reads. ``validate``
    (optional) is ``validate(config) -> None`` raising ValueError with a message that names
    the config's field; scenarios call it when they are loaded. A class whose name is already
    a tag of the slot is refused unless it is the same class (or the same module reloaded,
    which replaces the registration). Returns the decorator, which returns ``build``.
    """
    s = _slot(slot)
    if not (isinstance(config_type, type) and dataclasses.is_dataclass(config_type)):
        raise BlockError(f"register_block({slot!r}, {config_type!r}): the config type must be a "
                         f"dataclass class (its fields are the YAML keys, its name the YAML tag)")
    tag = config_type.__name__
    strings = [f.name for f in dataclasses.fields(config_type) if isinstance(f.type, str)]
    if strings:
        raise BlockError(f"register_block({slot!r}, {tag}): the field types of {strings} are "
                         f"strings, as 'from __future__ import annotations' makes them in "
                         f"{config_type.__module__}; the YAML loader needs the types themselves: "
                         f"remove that import from the file that defines {tag}")
    for f in dataclasses.fields(config_type):
        bare = _bare_collection(f.type)
        if bare is not None:
            raise BlockError(f"register_block({slot!r}, {tag}): field {f.name!r} is annotated "
                             f"bare `{bare.__name__}`, which the YAML loader cannot read; "
                             f"write `{_TYPED_COLLECTION[bare]}` (or the item type it holds)")
    try:
        yaml_dump_typed(config_type())
    except Exception as e:  # noqa: BLE001 -- any failure means the config cannot be a scenario field
        raise BlockError(f"register_block({slot!r}, {tag}): the config must be constructible "
                         f"with no arguments and readable from YAML (every field with a default "
                         f"of a YAML type: bool, int, float, str, list[float], "
                         f"dict[str, float], Optional[...], nested dataclasses): "
                         f"{type(e).__name__}: {e}") from None
    existing = s._registrations.get(tag)
    if existing is not None and not _same_definition(existing.config_type, config_type):
        raise BlockError(f"register_block({slot!r}, {tag}): the tag !{tag} is already registered "
                         f"for the {slot} slot by {existing.origin}; give the config class "
                         f"another name")
    if validate is not None and not callable(validate):
        raise BlockError(f"register_block({slot!r}, {tag}): validate is {validate!r}; pass a "
                         f"function validate(config) or None")

    def decorator(build):
        if not callable(build):
            raise BlockError(f"register_block({slot!r}, {tag}) decorates {build!r}; decorate a "
                             f"function build(config, rig)")
        s._registrations[tag] = Registration(slot, config_type, build, validate)
        return build

    return decorator


_TYPED_COLLECTION = {list: "list[float]", dict: "dict[str, float]"}


def _bare_collection(annotation) -> Optional[type]:
    """``list`` or ``dict`` when ``annotation`` is one of them without item types (also inside
    an Optional or a Union), else None."""
    if annotation in (list, dict, typing.List, typing.Dict):
        return dict if annotation in (dict, typing.Dict) else list
    for arg in typing.get_args(annotation):
        bare = _bare_collection(arg)
        if bare is not None:
            return bare
    return None


def unregister_block(slot: str, config_type: type) -> None:
    """Remove a registration (for tests and interactive use); a config type that is the
    default of a slot field (:func:`slot_field`) cannot be removed."""
    s = _slot(slot)
    tag = config_type.__name__
    reg = s._registrations.get(tag)
    if reg is None or reg.config_type is not config_type:
        raise BlockError(f"unregister_block({slot!r}, {tag}): not registered for this slot")
    if config_type in s._defaults:
        raise BlockError(f"unregister_block({slot!r}, {tag}): it is the default of a "
                         f"{slot} field and cannot be removed")
    del s._registrations[tag]


def registered_configs(slot: str) -> dict:
    """``{tag: config type}`` of a slot, in registration order (the built-in blocks first)."""
    return {tag: r.config_type for tag, r in _slot(slot)._registrations.items()}


def registration_for(slot: str, config) -> Registration:
    """The registration of ``config``'s type in ``slot``; BlockError naming the known tags."""
    s = _slot(slot)
    reg = s._registrations.get(type(config).__name__)
    if reg is None or reg.config_type is not type(config):
        known = ", ".join(f"!{t}" for t in s._registrations)
        what = type(config).__name__
        hint = ("" if reg is None else f" (a different class of that name, from "
                f"{_origin(type(config))}, is not the registered one: {reg.origin})")
        raise BlockError(f"the {slot} config is a {what} ({config!r}){hint}; it is not a "
                         f"registered {slot} block. Registered: {known}. Register a block with "
                         f"@cdpr_drake.register_block({slot!r}, YourConfig)")
    return reg


def build_block(slot: str, config, rig):
    """Build the block of ``config`` for ``slot`` and check it against the slot's contract."""
    s = _slot(slot)
    reg = registration_for(slot, config)
    result = reg.build(config, rig)
    m = rig.num_wires
    if isinstance(result, System):
        if not s.system:
            raise _contract_error(s, reg, m, f"returned a Drake System "
                                             f"({_describe_system(result)})")
        _check_ports(s, reg, result, m)
        return result
    if s.adapt is None:
        raise _contract_error(s, reg, m, f"returned a {type(result).__name__} ({result!r}), "
                                         f"not a Drake System")
    adapted = s.adapt(result, reg, rig)
    if isinstance(adapted, System):
        _check_ports(s, reg, adapted, m)
    return adapted


def _describe_system(system) -> str:
    return f"{type(system).__name__} named {system.get_name()!r}"


def set_slot_adapter(slot: str, adapt: Callable) -> None:
    """Give ``slot`` its :attr:`Slot.adapt`; set by the module that owns what the slot's blocks
    may be besides Systems (:mod:`cdpr_drake.systems.reference` for pose trajectories,
    :mod:`cdpr_drake.model.tension.criteria` for tension solvers), so this registry imports
    neither."""
    _slot(slot).adapt = adapt


def contract_error(slot: str, reg: Registration, m: int, problem: str) -> BlockError:
    """The BlockError of a block of ``slot`` built by ``reg`` that breaks its contract on a rig
    of m wires: names the tag, the build function, the problem and the contract."""
    return _contract_error(_slot(slot), reg, m, problem)


def _contract_error(s: Slot, reg: Registration, m: int, problem: str) -> BlockError:
    return BlockError(f"{s.name} block !{reg.tag} (built by {reg.build.__module__}."
                      f"{reg.build.__qualname__}): {problem}. The {s.name} contract: "
                      f"{s.contract(m)}")


def _check_ports(s: Slot, reg: Registration, system, m: int) -> None:
    contract = [spec.name for spec in s.inputs]
    for i in range(system.num_input_ports()):
        name = system.get_input_port(i).get_name()
        near = difflib.get_close_matches(name, contract, n=1, cutoff=0.92)  # a typo, not a rename
        if name not in contract and near:
            raise _contract_error(s, reg, m, f"its input port {name!r} is not in the contract; "
                                             f"did you mean {near[0]!r}? (an input outside the "
                                             f"contract would be left unconnected)")
    for kind, specs, has, get, count, nth in (
            ("input", s.inputs, system.HasInputPort, system.GetInputPort,
             system.num_input_ports, system.get_input_port),
            ("output", s.outputs, system.HasOutputPort, system.GetOutputPort,
             system.num_output_ports, system.get_output_port)):
        for spec in specs:
            if not has(spec.name):
                if spec.required:
                    names = [nth(i).get_name() for i in range(count())]
                    raise _contract_error(s, reg, m, f"the {_describe_system(system)} has no "
                                                     f"{kind} port {spec.name!r} (its {kind} "
                                                     f"ports: {names})")
                continue
            port = get(spec.name)
            expected = spec.expected_size(m)
            if port.get_data_type() != PortDataType.kVectorValued:
                raise _contract_error(s, reg, m, f"{kind} port {spec.name!r} is abstract-valued; "
                                                 f"it must be a vector of size {expected}")
            if port.size() != expected:
                raise _contract_error(s, reg, m, f"{kind} port {spec.name!r} has size "
                                                 f"{port.size()}; it must have size {spec.size}"
                                                 f"{f' = {expected}' if spec.size != str(expected) else ''}"
                                                 f" for this rig ({m} wires)")


# ---- slot fields and the schema built from the registry ---------------------------------------

#: The annotation of a slot field: a config of any block registered for the slot. The type
#: the YAML loader reads is the Union that :func:`schema` builds from the registry.
BlockConfig = typing.Any

_SLOT = "cdpr_drake.slot"


@dataclass(frozen=True)
class _SlotField:
    slot: str
    default: Optional[type]
    many: bool


def slot_field(slot: str, default: Optional[type] = None, *, many: bool = False):
    """A dataclass field filled by a block of ``slot``: ``default`` (a config type registered
    for the slot) builds its default value; ``many=True`` makes a list of configs (default
    empty, ``default`` left out). The field's default is named here and nowhere else; the
    loader reads the field as a Union of every registered config, this default first (the
    type of an untagged mapping)::

        controller: BlockConfig = slot_field("controller", PdFeedforwardConfig)
    """
    s = _slot(slot)
    if many:
        if default is not None:
            raise BlockError(f"slot_field({slot!r}, many=True) is a list, empty by default; "
                             f"leave out the default {default.__name__}")
        return field(default_factory=list, metadata={_SLOT: _SlotField(slot, None, True)})
    if not isinstance(default, type) or default.__name__ not in s._registrations:
        raise BlockError(f"slot_field({slot!r}, {default!r}): the default must be a config "
                         f"type registered for the {slot} slot (registered: "
                         f"{list(s._registrations)}); import the module that registers it "
                         f"first")
    s._defaults.add(default)
    return field(default_factory=default, metadata={_SLOT: _SlotField(slot, default, False)})


@dataclass
class _NoOtherBlock:
    """Placeholder member that keeps a one-block slot's field a Union (so tags still parse)."""


def _union(slot: str, default: Optional[type]):
    members = [r.config_type for r in _slot(slot)._registrations.values()]
    if default is not None:
        members.remove(default)
        members.insert(0, default)
    if len(members) == 1:
        members.append(_NoOtherBlock)
    return Union[tuple(members)]


def _has_slot_fields(cls) -> bool:
    return dataclasses.is_dataclass(cls) and any(
        _SLOT in f.metadata or (isinstance(f.type, type) and _has_slot_fields(f.type))
        for f in dataclasses.fields(cls))


def _state() -> tuple:
    return tuple((name, tuple(r.config_type for r in s._registrations.values()))
                 for name, s in SLOTS.items())


_SCHEMAS: dict = {}


def schema(cls: type) -> type:
    """The type the YAML loader and dumper read for dataclass ``cls``: ``cls`` itself when it
    has no slot fields, else a dataclass of the same field names in which each slot field is
    the Union of the slot's registered configs (its default first; a list of them for
    ``many``) and each nested dataclass with slot fields is its own schema. Built from the
    registry as it is at the call, so a block registered later (a plugin) loads and dumps
    like a built-in; ``cls`` itself is never changed. Pass it as pydrake's
    ``yaml_load_typed(schema=...)``/``yaml_dump_typed(schema=...)``; the objects loaded are
    instances of ``cls`` (pass ``defaults=``)."""
    if not _has_slot_fields(cls):
        return cls
    key = (cls, _state())
    if key not in _SCHEMAS:
        specs = []
        for f in dataclasses.fields(cls):
            spec = f.metadata.get(_SLOT)
            if spec is not None:
                union = _union(spec.slot, spec.default)
                kind = list[union] if spec.many else union
            elif isinstance(f.type, type) and _has_slot_fields(f.type):
                kind = schema(f.type)
            else:
                kind = f.type
            specs.append((f.name, kind))
        _SCHEMAS[key] = dataclasses.make_dataclass(cls.__name__, specs,
                                                   namespace={"__module__": cls.__module__})
    return _SCHEMAS[key]


# ---- the slots -------------------------------------------------------------------------------

declare_slot(Slot(
    "controller", "the drive controller, a System",
    inputs=(Port("joint_reference", "3m", meaning="[theta_d, theta_dot_d, theta_ddot_d] rad, "
                                                  "rad/s, rad/s^2"),
            Port("drive_state", "2m", meaning="[theta, theta_dot] rad, rad/s"),
            Port("desired_tension", "m", meaning="N")),
    outputs=(Port("torque", "m", required=True, meaning="N m at the motor shafts"),)))

declare_slot(Slot(
    "wind", "the aerodynamic load, a System; random input ports are fed by seeded "
            "RandomSources",
    inputs=(Port("aircraft_state", "13", meaning="[p_WO, quaternion wxyz, v_WO, w_WB], world"),),
    outputs=(Port("aero_wrench", "6", required=True,
                  meaning="[force N; moment about O' N m], world"),
             Port("gust_velocity", "3", meaning="m/s, world"))))

declare_slot(Slot(
    "trajectory", "the desired motion, a System or a pose trajectory (callable t -> PoseSample)",
    outputs=(Port("desired_motion", "19", required=True,
                  meaning="[p_WO, quaternion wxyz, V, A], world"),
             Port("desired_rpy", "3", meaning="rad"))))

declare_slot(Slot(
    "criterion", "the tension distribution, an object with m (number of wires) and "
                 "solve(geometry, F, eta, phi, N=None, previous_tensions=None) -> TensionResult",
    system=False))

declare_slot(Slot(
    "fault", "a fault injected into the rig from a time on, a System",
    inputs=(Port("drive_state", "2m", meaning="[theta, theta_dot] rad, rad/s: the true state "
                                              "or the previous sensor fault's reading"),
            Port("sensor_tension", "m", meaning="N: the balance's tension sensor reading or "
                                                "the previous tension-sensor fault's")),
    outputs=(Port("fault_active", "1", required=True, meaning="1.0 once the fault acts"),
             Port("wire_broken", "m", meaning="1.0 where the wire carries no tension"),
             Port("motor_free", "m", meaning="1.0 where the motor applies no torque"),
             Port("reel_locked", "m", meaning="1.0 where the reel cannot turn"),
             Port("measured_drive_state", "2m", meaning="the [theta, theta_dot] the "
                                                        "controller sees"),
             Port("measured_tension", "m", meaning="N: the tensions the balance's load "
                                                   "estimator sees"))))

declare_slot(Slot(
    "sensor", "a balance sensor, a System reading rig outputs by input-port name; random input "
              "ports are fed by seeded RandomSources",
    inputs=(Port("wire_tension", "m", meaning="N"),
            Port("drive_state", "2m", meaning="[theta, theta_dot] rad, rad/s"),
            Port("aircraft_state", "13", meaning="[p_WO, quaternion wxyz, v_WO, w_WB], world"),
            Port("aircraft_acceleration", "6", meaning="[a_WO m/s^2; alpha_WB rad/s^2], world")),
    outputs=(Port("measured_tension", "m", meaning="N"),
             Port("measured_angle", "m", meaning="motor angles, rad"),
             Port("measured_acceleration", "6",
                  meaning="[specific force of O' m/s^2; alpha rad/s^2], body axes"))))

declare_slot(Slot(
    "estimator", "the balance's load estimator, a System",
    inputs=(Port("measured_tension", "m", meaning="N"),
            Port("measured_angle", "m", meaning="motor angles, rad"),
            Port("measured_acceleration", "6",
                 meaning="the accelerometer's [f_B m/s^2; alpha_B rad/s^2], body axes"),
            Port("desired_motion", "19", meaning="[p_WO, quaternion wxyz, V, A], world")),
    outputs=(Port("estimated_aero_wrench", "6", required=True,
                  meaning="[force N; moment about O' N m], world"),
             Port("estimated_motion", "19", meaning="[p_WO, quaternion wxyz, V, A], world"),
             Port("length_residual", "m", meaning="m, the measured wire lengths' misfit to the "
                                                  "estimated pose (run health checks it)"))))
