"""The suspension as a wind-tunnel balance: the load on the model from the wire tensions.

A scenario's ``balance`` section (:class:`BalanceConfig`) names three blocks by YAML tag: the
tension sensor and the encoder (``sensor`` slot, :mod:`cdpr_drake.systems.sensors`) and the
load estimator (``estimator`` slot, :mod:`cdpr_drake.systems.load_estimator`)::

    balance:
      enabled: true
      tension_sensor: !StrainGaugeSensor {noise_std: 0.5}   # or !IdealTensionSensor {}
      encoder: !QuantizedEncoder {counts_per_turn: 4096}   # or !IdealEncoder {}
      accelerometer: !Accelerometer {}                     # or !IdealAccelerometer {}
      estimator: !ForwardKinematicsPose {}                 # or !DesiredPose {}

The accelerometer is built only for an estimator that reads it
(``!ForwardKinematicsPose {acceleration: accelerometer}``).

:func:`build_balance` makes them one Diagram, the *balance part*; with ``enabled``,
:func:`cdpr_drake.sim.diagram.build_diagram` adds it beside the rig and control parts
(:func:`add_balance`) and logs its outputs. The balance does not act on the loop: the
controller never reads it.

:func:`replay_balance` runs balance parts offline on a run's logs instead (the true tensions,
drive state and desired motion, each held over its log period), several sensor sets and
estimators at once: the main job measures the loads that way, without simulating again.
Sensors and estimators sampled at the log period's multiples see exactly what they would see
in the closed loop.
"""

from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import AddRandomInputs

from cdpr_drake.model.registry import BlockError, build_block
from cdpr_drake.scenario.balance_config import BalanceConfig
from cdpr_drake.sim.random_inputs import name_random_sources

__all__ = ["BALANCE_OUTPUTS", "build_balance", "add_balance"]

#: The balance part's path in build_diagram's closed loop (the diagram "wind_tunnel", the part
#: "balance"): replay_balance seeds its random sources as they are seeded there.
BALANCE_PATH_IN_LOOP = "::wind_tunnel::balance"
#: ... and the rig part's, where the faults are: replay_balance seeds the tension-sensor faults'
#: random sources as they are seeded there.
RIG_PATH_IN_LOOP = "::wind_tunnel::rig"

#: The balance part's outputs (with one estimator; with several, the estimators' outputs are
#: ``<name>_estimated_aero_wrench`` and ``<name>_estimated_motion``).
BALANCE_OUTPUTS = ("measured_tension", "measured_angle", "measured_acceleration",
                   "estimated_aero_wrench", "estimated_motion", "length_residual")




_SENSOR_NAMES = ("tension_sensor", "encoder", "accelerometer")


def _add_block(builder, name, slot, config, rig, needs=None):
    """Build a block of ``slot``, add it as ``name`` and feed its random inputs from
    RandomSources sampled at its periodic update period (named ``<name>_<port>_source``);
    ``needs``: the output the field requires (BlockError naming the field when missing)."""
    block = builder.AddNamedSystem(name, build_block(slot, config, rig))
    what = f"balance.{name} is !{type(config).__name__}"
    if needs is not None and not block.HasOutputPort(needs):
        outputs = [block.get_output_port(i).get_name() for i in range(block.num_output_ports())]
        raise BlockError(f"{what}, whose block has no output {needs!r} (its outputs: "
                         f"{outputs}); the {name} of the balance must output {needs!r}")
    attribute = block.GetUniquePeriodicDiscreteUpdateAttribute()
    if AddRandomInputs(attribute.period_sec() if attribute is not None else 1.0, builder) == 0:
        return block
    if attribute is None:
        raise BlockError(f"{what}, whose block declares a random input port but no unique "
                         f"periodic discrete update to sample it at; declare one (the "
                         f"RandomSource feeding the port is sampled at that period)")
    name_random_sources(builder, block, name)
    return block


def build_balance(config: BalanceConfig, rig, *, estimators=None,
                  tension_faults: bool = False) -> Diagram:
    """The balance part of ``config``, a Diagram named "balance": the tension sensor
    ("tension_sensor"), the encoder ("encoder"), the accelerometer ("accelerometer", only when
    an estimator has an input ``measured_acceleration``), RandomSources for their random
    inputs, and the estimator ("load_estimator").

    ``estimators``: ``{name: estimator config}`` instead of ``config.estimator``, all fed by
    the same sensors, each a subsystem ``name`` with outputs ``<name>_estimated_aero_wrench``,
    ``<name>_estimated_motion`` (and ``<name>_length_residual`` with forward kinematics).

    ``tension_faults``: the tension sensor's reading leaves the part as ``sensor_tension``
    instead (to the rig's tension-sensor faults, :mod:`cdpr_drake.systems.faults`) and the
    estimators read the input ``measured_tension`` (the faulted reading).

    Inputs: every input of the blocks that the part does not feed itself, exported under its
    own name (``wire_tension``, ``drive_state``, ``desired_motion``, ...); outputs
    :data:`BALANCE_OUTPUTS` (with ``tension_faults``, ``sensor_tension`` for
    ``measured_tension``).
    """
    builder = DiagramBuilder()
    tension = _add_block(builder, "tension_sensor", "sensor", config.tension_sensor, rig,
                         "measured_tension")
    encoder = _add_block(builder, "encoder", "sensor", config.encoder, rig, "measured_angle")
    measured = {"measured_tension": tension.GetOutputPort("measured_tension"),
                "measured_angle": encoder.GetOutputPort("measured_angle")}
    if tension_faults:
        builder.ExportOutput(measured.pop("measured_tension"), "sensor_tension")
    for port_name, port in measured.items():
        builder.ExportOutput(port, port_name)
    named = {"": config.estimator} if estimators is None else dict(estimators)
    blocks = {}
    for name, estimator_config in named.items():
        if estimators is not None and (not isinstance(name, str) or not name.isidentifier()
                                       or name in _SENSOR_NAMES):
            raise ValueError(f"build_balance: estimator name {name!r}; give identifiers "
                             f"other than {', '.join(map(repr, _SENSOR_NAMES))}")
        blocks[name] = _add_block(builder, name or "load_estimator", "estimator",
                                  estimator_config, rig)
    if any(block.HasInputPort("measured_acceleration") for block in blocks.values()):
        accelerometer = _add_block(builder, "accelerometer", "sensor", config.accelerometer,
                                   rig, "measured_acceleration")
        measured["measured_acceleration"] = accelerometer.GetOutputPort(
            "measured_acceleration")
        builder.ExportOutput(measured["measured_acceleration"], "measured_acceleration")
    for name, block in blocks.items():
        for port_name, port in measured.items():
            if block.HasInputPort(port_name):
                builder.Connect(port, block.GetInputPort(port_name))
        prefix = f"{name}_" if name else ""
        for output in ("estimated_aero_wrench", "estimated_motion", "length_residual"):
            if block.HasOutputPort(output):
                builder.ExportOutput(block.GetOutputPort(output), prefix + output)
    exported = set()
    for system in builder.GetSystems():
        for i in range(system.num_input_ports()):
            port = system.get_input_port(i)
            if builder.IsConnectedOrExported(port):
                continue
            if port.get_name() in exported:
                builder.ConnectInput(port.get_name(), port)
            else:
                builder.ExportInput(port, port.get_name())
                exported.add(port.get_name())
    diagram = builder.Build()
    diagram.set_name("balance")
    return diagram


#: Inputs of the balance part read from another rig output when the rig has it: with encoder
#: faults the balance's encoders read the faulted motor encoders, as the servos do.
LOOP_SOURCES = {"drive_state": "measured_drive_state"}


def add_balance(builder, parts) -> None:
    """The :func:`cdpr_drake.sim.diagram.build_diagram` callback of a scenario whose
    ``balance.enabled``: the balance part "balance", its inputs connected to the rig's and the
    control part's outputs of the same name (``drive_state`` from the rig's
    ``measured_drive_state`` when encoder faults give it one), its outputs logged; an input
    that neither part outputs is a BlockError. With tension-sensor faults
    (a rig input ``sensor_tension``) the sensor's reading goes through them: the rig's
    ``measured_tension`` is the one the estimator reads (logged with the rig's outputs), the
    sensor's own is logged as ``sensor_tension``."""
    tension_faults = parts.rig.HasInputPort("sensor_tension")
    part = builder.AddNamedSystem("balance", build_balance(parts.scenario.balance,
                                                           parts.rig_model,
                                                           tension_faults=tension_faults))
    if tension_faults:
        builder.Connect(part.GetOutputPort("sensor_tension"),
                        parts.rig.GetInputPort("sensor_tension"))
        parts.logged["sensor_tension"] = part.GetOutputPort("sensor_tension")
    for i in range(part.num_input_ports()):
        port = part.get_input_port(i)
        name = LOOP_SOURCES.get(port.get_name(), port.get_name())
        if not parts.rig.HasOutputPort(name):
            name = port.get_name()
        for source in (parts.rig, parts.control):
            if source.HasOutputPort(name):
                builder.Connect(source.GetOutputPort(name), port)
                break
        else:
            offered = sorted({source.get_output_port(j).get_name()
                              for source in (parts.rig, parts.control)
                              for j in range(source.num_output_ports())})
            raise BlockError(f"balance: a block of the balance has an input {port.get_name()!r}, "
                             f"which neither the rig nor the control part outputs (they output "
                             f"{offered}); name the block's inputs after one of those")
    parts.systems.update({s.get_name(): s for s in part.GetSystems()})
    parts.systems["balance"] = part
    for name in BALANCE_OUTPUTS:
        if part.HasOutputPort(name):
            parts.logged[name] = part.GetOutputPort(name)
