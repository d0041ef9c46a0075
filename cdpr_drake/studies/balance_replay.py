"""The balance offline: balance parts run on a run's logs instead of in the closed loop.

:func:`replay_balance` feeds the true tensions, drive state and desired motion, each held over
its log period, to several sensor sets and estimators at once: the main job measures the loads
that way, without simulating again. Sensors and estimators sampled at the log period's multiples
see exactly what they would see in the closed loop.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    AddRandomInputs, LogVectorOutput, RandomSource, TrajectorySource)
from pydrake.trajectories import PiecewisePolynomial

from cdpr_drake.model.registry import build_block
from cdpr_drake.scenario.balance_config import BalanceConfig
from cdpr_drake.sim.balance import (
    BALANCE_PATH_IN_LOOP, LOOP_SOURCES, RIG_PATH_IN_LOOP, build_balance)
from cdpr_drake.sim.random_inputs import name_random_sources, source_seed
from cdpr_drake.systems.load_estimator import DesiredPose, ForwardKinematicsPose
from cdpr_drake.systems.reference import MOTION_SIZE
from cdpr_drake.systems.sensors import IdealAccelerometer, IdealEncoder, IdealTensionSensor
from cdpr_drake.systems.aircraft import AircraftPlant
from cdpr_drake.systems.faults import FAULT_NOISE_PERIOD

__all__ = ["replay_balance", "BalanceReplay", "logged_acceleration", "BALANCE_SENSOR_SETS",
           "BALANCE_ESTIMATORS"]

#: Sensor sets: exact tensions, motor angles and accelerations, and the realistic defaults of
#: StrainGaugeSensor (0.2 % gain, 0.5 N bias, 0.2 N noise, 100 Hz, 500 Hz sampling),
#: QuantizedEncoder (4096 counts per motor turn, no bias) and Accelerometer (2 mg bias,
#: 0.01 m/s^2 noise; 0.05 and 0.2 rad/s^2; 100 Hz, 500 Hz sampling).
BALANCE_SENSOR_SETS = {
    "ideal": BalanceConfig(tension_sensor=IdealTensionSensor(), encoder=IdealEncoder(),
                           accelerometer=IdealAccelerometer()),
    "realistic": BalanceConfig(),
}
#: Pose sources of the estimate (docs/model.md §14).
BALANCE_ESTIMATORS = {
    "fk": ForwardKinematicsPose(),
    "fk_accelerometer": ForwardKinematicsPose(acceleration="accelerometer"),
    "desired": DesiredPose(),
    "fk_filtered": ForwardKinematicsPose(acceleration="filtered_difference"),
    "fk_no_stretch": ForwardKinematicsPose(stretch_compensation=False),
}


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
    ``measured_tension`` input, as :func:`cdpr_drake.sim.diagram.build_diagram` chains them in the
    loop. Returns the blocks (their other inputs are the caller's to feed) and their
    RandomSources, ``{name: (source, its path in the loop)}``."""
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
    """Run balance parts offline on ``results`` (a :class:`cdpr_drake.sim.simulate.Results`).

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
    scenario = results.scenario
    if rig is None:
        rig = scenario.load_rig()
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
            if LOOP_SOURCES.get(signal) in results.signals:
                signal = LOOP_SOURCES[signal]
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
