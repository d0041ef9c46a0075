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
:func:`cdpr_drake.diagram.build_diagram` adds it beside the rig and control parts
(:func:`add_balance`) and logs its outputs. The balance does not act on the loop: the
controller never reads it.

:func:`replay_balance` runs balance parts offline on a run's logs instead (the true tensions,
drive state and desired motion, each held over its log period), several sensor sets and
estimators at once: the main job measures the loads that way, without simulating again.
Sensors and estimators sampled at the log period's multiples see exactly what they would see
in the closed loop.
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    AddRandomInputs, LogVectorOutput, RandomSource, TrajectorySource)
from pydrake.trajectories import PiecewisePolynomial

from cdpr_drake.blocks import BlockError, bind_config_field, build_block, config_union
from cdpr_drake.random_inputs import name_random_sources, source_seed
from cdpr_drake.systems.load_estimator import DesiredPose, ForwardKinematicsPose
from cdpr_drake.systems.reference import MOTION_SIZE
from cdpr_drake.systems.sensors import (
    Accelerometer, IdealAccelerometer, IdealEncoder, IdealTensionSensor, QuantizedEncoder,
    StrainGaugeSensor)

__all__ = ["BalanceConfig", "BALANCE_OUTPUTS", "build_balance", "add_balance",
           "replay_balance", "BalanceReplay", "logged_acceleration", "DesiredPose",
           "ForwardKinematicsPose", "StrainGaugeSensor", "IdealTensionSensor",
           "QuantizedEncoder", "IdealEncoder",
           "Accelerometer", "IdealAccelerometer"]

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


@dataclass
class BalanceConfig:
    """The balance of a scenario (docs/model.md §14); off unless ``enabled``.

    ``tension_sensor``, ``encoder`` and ``accelerometer``: ``sensor``-slot configs, with an
    output ``measured_tension``, ``measured_angle`` and ``measured_acceleration`` (the last
    built only for an estimator with an input of that name); ``estimator``: an
    ``estimator``-slot config. The defaults are the realistic sensors of
    :class:`StrainGaugeSensor`, :class:`QuantizedEncoder` and :class:`Accelerometer` and the
    forward-kinematics pose.
    """

    enabled: bool = False
    tension_sensor: config_union("sensor") = field(default_factory=StrainGaugeSensor)
    encoder: config_union("sensor") = field(default_factory=QuantizedEncoder)
    accelerometer: config_union("sensor") = field(default_factory=Accelerometer)
    estimator: config_union("estimator") = field(default_factory=ForwardKinematicsPose)


for _name, _slot in (("tension_sensor", "sensor"), ("encoder", "sensor"),
                     ("accelerometer", "sensor"), ("estimator", "estimator")):
    bind_config_field(BalanceConfig, _name, _slot)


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
_LOOP_SOURCES = {"drive_state": "measured_drive_state"}


def add_balance(builder, parts) -> None:
    """The :func:`cdpr_drake.diagram.build_diagram` callback of a scenario whose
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
        name = _LOOP_SOURCES.get(port.get_name(), port.get_name())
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


# ---- offline, on a run's logs ------------------------------------------------------------------

@dataclass
class BalanceReplay:
    """What :func:`replay_balance` measured, per sensor set and estimator name: the estimate
    each estimator holds at the run's sample times ``time`` (n - 1,) [s] (all but the last)
    once it has updated there (a logger records it one log period later),
    ``wrench[set][estimator]`` (n - 1, 6) [force N; moment about O' N m] and
    ``motion[set][estimator]`` (n - 1, 19), world."""

    time: np.ndarray
    wrench: dict
    motion: dict


def _period_of(config):
    return getattr(config, "period", None)


def _tension_sensor_faults(scenario, rig) -> list:
    """[(k, config)] the scenario's faults whose block acts on the balance's tension sensor
    (an input ``sensor_tension``), k their 1-based place among the faults (fault_k in the
    loop)."""
    return [(k, config) for k, config in enumerate(scenario.faults or [], start=1)
            if build_block("fault", config, rig).HasInputPort("sensor_tension")]


def _add_sensor_faults(builder, part, set_name, sensor_faults, rig) -> dict:
    """Chain blocks of ``sensor_faults`` between ``part``'s ``sensor_tension`` output and its
    ``measured_tension`` input, as :func:`cdpr_drake.diagram.build_diagram` chains them in the
    loop. Returns the blocks (their other inputs are the caller's to feed) and their
    RandomSources, ``{name: (source, its path in the loop)}``."""
    from cdpr_drake.systems.faults import FAULT_NOISE_PERIOD

    reading, out, blocks = part.GetOutputPort("sensor_tension"), {}, []
    for k, config in sensor_faults:
        block = builder.AddNamedSystem(f"{set_name}_fault_{k}",
                                       build_block("fault", config, rig))
        blocks.append(block)
        builder.Connect(reading, block.GetInputPort("sensor_tension"))
        if block.HasOutputPort("measured_tension"):
            reading = block.GetOutputPort("measured_tension")
        if AddRandomInputs(float(getattr(config, "noise_period", FAULT_NOISE_PERIOD)), builder):
            for source, port in name_random_sources(builder, block, f"{set_name}_fault_{k}"):
                out[source.get_name()] = (source, f"{RIG_PATH_IN_LOOP}::fault_{k}_{port}_source")
    builder.Connect(reading, part.GetInputPort("measured_tension"))
    return blocks, out


def logged_acceleration(results, rig) -> np.ndarray:
    """(n, 6) [a_WO m/s^2; alpha_WB rad/s^2], world: the body's acceleration at each log
    sample of ``results``, from the AircraftPlant's ``acceleration`` output on the logged
    ``aircraft_state``, ``wire_wrench`` and ``aero_wrench`` (what the closed loop's
    accelerometer reads when the balance is enabled)."""
    from cdpr_drake.systems.aircraft import AircraftPlant

    missing = [s for s in ("aircraft_state", "wire_wrench", "aero_wrench")
               if s not in results.signals]
    if missing:
        raise ValueError(f"replay_balance: the accelerometer's input needs the logged "
                         f"{missing}, which the run did not log")
    plant = AircraftPlant(rig)
    context = plant.CreateDefaultContext()
    wire, aero = plant.GetInputPort("wire_wrench"), plant.GetInputPort("aero_wrench")
    output = plant.GetOutputPort("acceleration")
    states, wires, aeros = (np.asarray(results[s], float)
                            for s in ("aircraft_state", "wire_wrench", "aero_wrench"))
    out = np.empty((len(states), 6))
    for k in range(len(states)):
        context.SetContinuousState(states[k])
        wire.FixValue(context, wires[k])
        aero.FixValue(context, aeros[k])
        out[k] = output.Eval(context)
    return out


def replay_balance(results, sensor_sets: dict, estimators: dict, rig=None,
                   seed=None) -> BalanceReplay:
    """Run balance parts offline on ``results`` (a :class:`cdpr_drake.simulate.Results`).

    ``sensor_sets``: ``{name: BalanceConfig}`` (its tension sensor, encoder and
    accelerometer; ``enabled`` and ``estimator`` are not used); ``estimators``: ``{name:
    estimator config}``, each fed by every sensor set. The parts read the logged
    ``wire_tension``, ``drive_state`` (``measured_drive_state`` when the run's encoder faults
    logged one), ``desired_motion`` (and any other logged signal an input is named after),
    each held over its log sample; ``aircraft_acceleration``, when not logged, is the plant's
    on the logged state and wrenches (:func:`logged_acceleration`). The run's tension-sensor
    faults act between each set's gauges and its estimators as in the closed loop. (An
    encoder fault's noise does not replay exactly: the log holds the reading after each noise
    sample, the loop's encoders sample it before.)
    RandomSources are seeded as in the closed loop, from ``seed`` (default the run's
    ``random_seed``) and their path there. Sensor and estimator periods must be multiples of
    the log period.
    """
    from cdpr_drake.rig import load_rig

    scenario = results.scenario
    if rig is None:
        rig = load_rig(scenario.rig) if scenario.rig else load_rig()
    time = np.asarray(results.time, float)
    period = float(scenario.log_period)
    on_grid = np.isclose(np.diff(time), period, rtol=1e-6, atol=1e-12)
    if not results.complete and len(on_grid) and not on_grid[-1] and on_grid[:-1].all():
        time = time[:-1]        # a run stopped early logs its last sample at the stop
    elif not on_grid.all():
        raise ValueError(f"replay_balance: the run's samples are not {period} s apart "
                         f"(scenario.log_period); replay needs its uniform log")
    if len(time) < 2:
        raise ValueError("replay_balance: the run has fewer than 2 logged samples")
    n = len(time)
    configs = [c for s in sensor_sets.values()
               for c in (s.tension_sensor, s.encoder, s.accelerometer)]
    for config in configs + list(estimators.values()):
        block_period = _period_of(config)
        if block_period is not None:
            ratio = block_period / period
            if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
                raise ValueError(f"replay_balance: !{type(config).__name__}.period is "
                                 f"{block_period} s, not a multiple of the log period {period} "
                                 f"s: offline it would read held values between log samples; "
                                 f"use a multiple, or enable the balance in the scenario")
    builder = DiagramBuilder()
    # Each sample is held from half a period before its time to half a period after, so a
    # sample time computed with other rounding still reads its own sample.
    breaks = np.r_[time - 0.5 * period, time[-1] + 0.5 * period]
    sources = {}
    sensor_faults = _tension_sensor_faults(scenario, rig)
    parts = {name: builder.AddNamedSystem(name, build_balance(
                 config, rig, estimators=estimators, tension_faults=bool(sensor_faults)))
             for name, config in sensor_sets.items()}
    fault_sources, consumers = {}, list(parts.values())
    for set_name, part in parts.items():
        if sensor_faults:
            blocks, named = _add_sensor_faults(builder, part, set_name, sensor_faults, rig)
            fault_sources.update(named)
            consumers += blocks
    for consumer in consumers:
        for i in range(consumer.num_input_ports()):
            port = consumer.get_input_port(i)
            if builder.IsConnectedOrExported(port):
                continue
            signal = port.get_name()
            if _LOOP_SOURCES.get(signal) in results.signals:
                signal = _LOOP_SOURCES[signal]
            if signal not in sources:
                if signal in results.signals:
                    values = np.asarray(results[signal], float)[:n]
                elif signal == "aircraft_acceleration":
                    values = logged_acceleration(results, rig)[:n]
                else:
                    raise ValueError(f"replay_balance: the input {signal!r} of "
                                     f"{consumer.get_name()} is a signal the run did not log "
                                     f"(logged: {sorted(results.signals)})")
                values = np.vstack([values, values[-1:]]).T
                source = builder.AddNamedSystem(f"logged_{signal}", TrajectorySource(
                    PiecewisePolynomial.ZeroOrderHold(breaks, values)))
                sources[signal] = source.get_output_port(0)
            builder.Connect(sources[signal], port)
    loggers = {}
    for set_name, part in parts.items():
        for name in estimators:
            loggers[set_name, name] = tuple(
                LogVectorOutput(part.GetOutputPort(f"{name}_{output}"), builder, period)
                if part.HasOutputPort(f"{name}_{output}") else None
                for output in ("estimated_aero_wrench", "estimated_motion"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    context.SetTime(float(time[0]))
    seed = int(scenario.random_seed if seed is None else seed)
    seeded = [(source, source.GetSystemPathname().replace(part.GetSystemPathname(),
                                                          BALANCE_PATH_IN_LOOP, 1))
              for part in parts.values() for source in part.GetSystems()
              if isinstance(source, RandomSource)]
    seeded += [(builder_source, loop_path) for builder_source, loop_path
               in fault_sources.values()]
    for source, loop_path in seeded:
        # The seed the same source has in the closed loop.
        source.SetRandomContext(source.GetMyMutableContextFromRoot(context),
                                RandomGenerator(source_seed(seed, source, loop_path)))
    simulator.Initialize()
    simulator.AdvanceTo(float(time[-1]))
    wrench = {name: {} for name in sensor_sets}
    motion = {name: {} for name in sensor_sets}
    for (set_name, name), (wrench_log, motion_log) in loggers.items():
        if motion_log is None:      # a user's estimator need not output its motion
            motion[set_name][name] = np.full((n - 1, MOTION_SIZE), np.nan)
        for log, out in ((wrench_log, wrench), (motion_log, motion)):
            if log is None:
                continue
            data = log.FindLog(context)
            values = data.data().T
            if data.sample_times().shape != time.shape or not np.allclose(
                    data.sample_times(), time, atol=1e-9):
                raise RuntimeError("replay_balance: the replay's samples do not fall on the "
                                   "run's log times")
            out[set_name][name] = values[1:].copy()
    return BalanceReplay(time[:-1].copy(), wrench, motion)
