"""``build_diagram(scenario)``: the wind-tunnel closed loop, composed like Drake's station.

Two parts, each a Diagram with exported ports, as in Drake's ``hardware_sim`` and
RussTedrake/manipulation's station::

    +-- control --------------------------------------+         +-- rig ------------------+
    | desired_trajectory -> tension_optimizer          |  torque | drives <-> wires <->    |
    |        |                   | desired_tension     |-------->| aircraft <-> wind       |
    |        +-> joint_reference <+-> controller ------|         | (+ RandomSources)       |
    +--------------------------------------------------+         +-------------------------+
           ^ drive_state (and wind_estimate)                        | drive_state,
           +--------------------------------------------------------+ aero_wrench, ...

* :func:`build_rig` -- the plant: ``aircraft``, ``wires``, ``drives``, the ``wind`` block of
  the scenario, and a seeded RandomSource for each random input of the wind; with
  ``faults:``, a block ``fault_<k>`` per fault (docs/model.md §13). Input ``torque`` (m);
  outputs :data:`RIG_OUTPUTS`.
* :func:`build_control` -- the scenario's ``desired_trajectory``, ``tension_optimizer``,
  ``joint_reference`` and ``controller``. Input ``drive_state`` (and ``wind_estimate`` when
  ``tension.include_wind_estimate``); outputs :data:`CONTROL_OUTPUTS` (``torque`` first).

Blocks are swapped through the scenario (the block registry, :mod:`cdpr_drake.model.registry`).
``callbacks`` are the one Python hook, as in the manipulation station: each runs before
``Build`` with the builder and the parts, to add and connect more blocks (a live viewer, a
probe). Every input port still unconnected at the end is exported from the top diagram, never
a build error. A scenario whose ``balance.enabled``
gets a third part, ``balance`` (:mod:`cdpr_drake.sim.balance`: sensors and load estimator).

Exported diagram outputs (stable, when the parts have them): :data:`EXPORTED_OUTPUTS`. The
logged signals are every output of the two parts (the control part's ``torque`` is logged as
``torque_command``), through one Multiplexer, sampled every ``scenario.log_period`` by a
:class:`~cdpr_drake.sim.dense_log.DenseLog` (``log_mode: dense``, the default: samples from the end
of each integrator step, the state interpolated inside a step) or by a VectorLogSink
(``log_mode: periodic``: each sample a timed event that ends an integrator step).
"""

from dataclasses import dataclass, field
from typing import Callable, Iterable, Optional

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.systems.framework import Diagram, DiagramBuilder, PortDataType, System
from pydrake.systems.primitives import (
    AddRandomInputs, Adder, ConstantVectorSource, Demultiplexer, LogVectorOutput, Multiplexer,
    RandomSource, VectorLogSink)

from cdpr_drake.sim.balance import add_balance
from cdpr_drake.model.registry import SLOTS, BlockError, build_block
from cdpr_drake.sim.dense_log import DenseLog
from cdpr_drake.sim.random_inputs import name_random_sources, source_seed
from cdpr_drake.model.rig import Rig
from cdpr_drake.scenario.scenario import Scenario, validate_scenario
from cdpr_drake.systems.aircraft import AircraftPlant
from cdpr_drake.systems.drives import DriveUnits
from cdpr_drake.systems.faults import FAULT_NOISE_PERIOD
from cdpr_drake.systems.reference import JointSpaceReference
from cdpr_drake.systems.tension_optimizer import TensionOptimizer
from cdpr_drake.systems.wires import ElasticWires

__all__ = ["WindTunnelDiagram", "DiagramParts", "build_diagram", "build_rig", "build_control",
           "connect_parts", "closed_loop", "RIG_OUTPUTS", "CONTROL_OUTPUTS", "EXPORTED_OUTPUTS",
           "LOGGED_SIGNALS"]

#: Rig part output -> (subsystem, output port); ``gust_velocity`` only when the wind has it,
#: the fault signals only with faults (``measured_drive_state`` with a sensor fault: the
#: last sensor fault's reading, which the control part's ``drive_state`` then reads),
#: ``aircraft_acceleration`` only with the balance enabled (its accelerometer reads it;
#: logged, it would cost every run an evaluation of the plant per sample).
RIG_OUTPUTS = {
    "aircraft_state": ("aircraft", "state"),
    "aircraft_rpy": ("aircraft", "rpy"),
    "aircraft_acceleration": ("aircraft", "acceleration"),
    "drive_state": ("drives", "state"),
    "wire_tension": ("wires", "wire_tension"),
    "wire_length": ("wires", "wire_length"),
    "wire_slack": ("wires", "slack"),
    "wire_wrench": ("wires", "wire_wrench"),
    "torque_applied": ("drives", "applied_torque"),
    "torque_saturated": ("drives", "torque_saturated"),
    "saturated_time": ("drives", "saturated_time"),
    "aero_wrench": ("wind", "aero_wrench"),
    "gust_velocity": ("wind", "gust_velocity"),
    "fault_active": ("fault_mux", "y0"),
    "wire_broken": ("wire_faults", "sum"),
    "motor_free": ("motor_faults", "sum"),
    "reel_locked": ("reel_faults", "sum"),
}

#: The same values from the Demultiplexers of :func:`build_rig` (see there), when it has them.
_SPLIT_OUTPUTS = {"drive_state": ("drive_state_split", "y0"),
                  "saturated_time": ("drive_state_split", "y1"),
                  "wire_tension": ("wire_forces_split", "y0"),
                  "wire_wrench": ("wire_forces_split", "y1"),
                  "wire_slack": ("wire_forces_split", "y2"),
                  "wire_length": ("wire_forces_split", "y3"),
                  "torque_applied": ("torque_split", "y0"),
                  "torque_saturated": ("torque_split", "y1")}

#: The rig's fault inputs: the fault slot's flag output -> (consumer, summing block name).
_FAULT_FLAGS = {"wire_broken": ("wires", "wire_faults"), "motor_free": ("drives", "motor_faults"),
                "reel_locked": ("drives", "reel_faults")}

#: Built-in control part output -> (subsystem, output port); ``fault_status`` only with
#: ``tension.fault_aware``.
CONTROL_OUTPUTS = {
    "torque": ("controller", "torque"),
    "desired_motion": ("desired_trajectory", "desired_motion"),
    "desired_rpy": ("desired_trajectory", "desired_rpy"),
    "joint_reference": ("joint_reference", "joint_reference"),
    "desired_tension": ("tension_optimizer", "desired_tension"),
    "tension_status": ("tension_optimizer", "tension_status"),
    "desired_wire_length": ("joint_reference", "desired_wire_length"),
    "fault_status": ("tension_optimizer", "fault_status"),
}

#: Outputs of the top diagram: name -> (part, port of the part).
EXPORTED_OUTPUTS = {
    "aircraft_state": ("rig", "aircraft_state"),
    "aircraft_rpy": ("rig", "aircraft_rpy"),
    "drive_state": ("rig", "drive_state"),
    "wire_tension": ("rig", "wire_tension"),
    "desired_tension": ("control", "desired_tension"),
    "torque": ("control", "torque"),
    "aero_wrench": ("rig", "aero_wrench"),
    "desired_motion": ("control", "desired_motion"),
}

#: The logged signals of the built-in parts, in log order: name -> (part, port of the part).
#: A part's other outputs are logged after these under their own names.
LOGGED_SIGNALS = {
    "aircraft_state": ("rig", "aircraft_state"),
    "aircraft_rpy": ("rig", "aircraft_rpy"),
    "desired_motion": ("control", "desired_motion"),
    "desired_rpy": ("control", "desired_rpy"),
    "drive_state": ("rig", "drive_state"),
    "joint_reference": ("control", "joint_reference"),
    "wire_tension": ("rig", "wire_tension"),
    "wire_length": ("rig", "wire_length"),
    "wire_slack": ("rig", "wire_slack"),
    "desired_tension": ("control", "desired_tension"),
    "tension_status": ("control", "tension_status"),
    "torque_command": ("control", "torque"),
    "torque_applied": ("rig", "torque_applied"),
    "torque_saturated": ("rig", "torque_saturated"),
    "saturated_time": ("rig", "saturated_time"),
    "aero_wrench": ("rig", "aero_wrench"),
    "gust_velocity": ("rig", "gust_velocity"),
    "desired_wire_length": ("control", "desired_wire_length"),
    "wire_wrench": ("rig", "wire_wrench"),
}

@dataclass
class DiagramParts:
    """What a :func:`build_diagram` callback gets besides the builder."""

    #: The rig part (Diagram "rig") and the control part, both already in the builder.
    rig: System
    control: System
    #: Every named block: the parts' subsystems by name, and "rig", "control".
    systems: dict
    scenario: Scenario
    rig_model: Rig
    #: More signals to log: name -> an output port of a system in the builder.
    logged: dict = field(default_factory=dict)


@dataclass
class WindTunnelDiagram:
    """The built diagram with handles to its parts (all owned by ``diagram``)."""

    diagram: Diagram
    rig: Rig
    scenario: Scenario
    #: Name -> System: "rig", "control", and the parts' subsystems ("aircraft", "wind",
    #: "controller", ...; a user's control part is "control" only, unless it is a Diagram).
    systems: dict
    #: With ``scenario.log_mode == "periodic"``: one VectorLogSink ("log") behind a
    #: Multiplexer ("log_mux") of every logged signal (one logger instead of 18 halves the
    #: logging cost: each costs per step and per sample); each sample ends an integrator step.
    logger: Optional[VectorLogSink] = None
    #: Logged signal name -> its rows of the logger's data.
    log_rows: dict[str, slice] = field(default_factory=dict)
    #: Every RandomSource in the diagram (each seeded by
    #: :func:`cdpr_drake.sim.random_inputs.source_seed`).
    random_sources: list = field(default_factory=list)
    #: With ``scenario.log_mode == "dense"`` (the default): the log_mux sampled on the same
    #: grid from the end of each step (:class:`cdpr_drake.sim.dense_log.DenseLog`); a simulator
    #: runs it as its monitor (:func:`cdpr_drake.sim.simulate.run_diagram` installs it).
    dense_log: Optional[DenseLog] = None

    def __getattr__(self, name):
        systems = self.__dict__.get("systems", {})
        if name in systems:
            return systems[name]
        raise AttributeError(name)

    def logged_signals(self, root_context) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """``(time (n,), {signal name: (n, width) array})`` logged so far in ``root_context``
        (periodic logging; dense logging keeps its samples in :attr:`dense_log`)."""
        if self.dense_log is not None:
            if not self.dense_log.attached:
                raise ValueError("this diagram logs densely (log_mode: dense) from a simulator "
                                 "monitor that no simulator has: simulate with "
                                 "cdpr_drake.sim.simulate.run_diagram, or install "
                                 "simulator.set_monitor(built.dense_log.attach(simulator)) "
                                 "before Initialize(); log_mode: periodic uses Drake's "
                                 "VectorLogSink instead")
            times, data = self.dense_log.data()
            return times, {name: data[:, rows].copy() for name, rows in self.log_rows.items()}
        if self.logger is None:
            raise ValueError("this diagram was built with log=False; build it with log=True to "
                             "read logged signals")
        log = self.logger.FindLog(root_context)
        data = log.data()
        return (log.sample_times().copy(),
                {name: data[rows].T.copy() for name, rows in self.log_rows.items()})

    def set_initial_conditions(self, diagram_context) -> None:
        """A consistent start at the context's time: random sources seeded from
        ``scenario.random_seed`` (each from the seed and its own name, see
        :func:`cdpr_drake.sim.random_inputs.source_seed`), the body at the pose and twist of the
        control part's ``desired_motion``, and the drives at the ``joint_reference``'s theta_d
        and theta_dot_d with no saturated time yet. The
        control part's initialization events run first (a trajectory with state, the tension
        block's solve, the reference's sample), again once the body is placed, and a last time
        once the drives are, so that a sampled servo holds the torque of that start. The wires
        are then pre-stretched to exactly the desired tensions (Eq. 16) and their wrench
        balances gravity and inertia (Eq. 19). A control part without ``desired_motion``
        leaves the body where the context has it; without ``joint_reference``, the drives. The
        plant and the drives are the rig part's, whatever a user's control part names its
        own blocks."""
        seed = int(self.scenario.random_seed)
        for source in self.random_sources:
            source.SetRandomContext(source.GetMyMutableContextFromRoot(diagram_context),
                                    RandomGenerator(source_seed(seed, source)))
        rig_part, control = self.systems["rig"], self.systems["control"]
        aircraft = rig_part.GetSubsystemByName("aircraft")
        drives = rig_part.GetSubsystemByName("drives")
        control_context = control.GetMyMutableContextFromRoot(diagram_context)
        control.ExecuteInitializationEvents(control_context)
        if control.HasOutputPort("desired_motion"):
            x = control.GetOutputPort("desired_motion").Eval(control_context)
            aircraft.set_aircraft_state(diagram_context, x[:3],
                                        _start_rotation(control, control_context, x),
                                        x[7:10], x[10:13])
            control.ExecuteInitializationEvents(control_context)
        m = self.rig.num_wires
        if control.HasOutputPort("joint_reference"):
            ref = control.GetOutputPort("joint_reference").Eval(control_context)
            theta, theta_dot = ref[:m], ref[m:2 * m]
        else:
            x = drives.GetOutputPort("state").Eval(drives.GetMyContextFromRoot(diagram_context))
            theta, theta_dot = x[:m], x[m:]
        drives.set_drive_state(diagram_context, theta, theta_dot, saturated_time=0.0)
        control.ExecuteInitializationEvents(control_context)


def _start_rotation(control, control_context, motion) -> RotationMatrix:
    """The rotation of ``desired_motion``'s quaternion; when the part also outputs
    ``desired_rpy`` and it is the same rotation (to 1e-12), the rotation of the RPY angles:
    the trajectories compute their rotation from RPY, so the start pose then has exactly the
    trajectory's rounding (the same start state bit for bit whichever output is read)."""
    q = np.asarray(motion[3:7]) / np.linalg.norm(motion[3:7])
    R = RotationMatrix(Quaternion(q))
    if control.HasOutputPort("desired_rpy"):
        R_rpy = RollPitchYaw(control.GetOutputPort("desired_rpy").Eval(control_context))
        R_rpy = R_rpy.ToRotationMatrix()
        if np.max(np.abs(R_rpy.matrix() - R.matrix())) <= 1e-12:
            return R_rpy
    return R


def _export_unconnected_inputs(builder, taken: set, prefix_all: bool) -> None:
    """Export every input port of the builder's systems that is neither connected nor exported:
    under its own name when free (``prefix_all`` False), else as ``<system>_<port>``."""
    for system in builder.GetSystems():
        for i in range(system.num_input_ports()):
            port = system.get_input_port(i)
            if builder.IsConnectedOrExported(port):
                continue
            name = port.get_name()
            if prefix_all or name in taken:
                name = f"{system.get_name()}_{name}"
            builder.ExportInput(port, name)
            taken.add(name)


def _feed_random_inputs(builder, wind, scenario) -> None:
    """A RandomSource for each unconnected random input port of the builder's systems (the
    wind's), sampled at the wind block's periodic update period and named
    ``<port>_source``."""
    attribute = wind.GetUniquePeriodicDiscreteUpdateAttribute()
    period = attribute.period_sec() if attribute is not None else 1.0
    if AddRandomInputs(period, builder) == 0:
        return
    if attribute is None:
        tag = type(scenario.wind).__name__
        raise BlockError(f"wind block !{tag}: it declares a random input port but no unique "
                         f"periodic discrete update to sample it at; declare one (the "
                         f"RandomSource feeding the port is sampled at that period)")
    # The wind's are the builder's only random inputs yet (the faults' come later).
    for (system, index), (source, _) in builder.connection_map().items():
        if isinstance(source, RandomSource):
            source.set_name(f"{system.get_input_port(index).get_name()}_source")


def build_rig(scenario: Scenario, rig: Rig) -> Diagram:
    """The rig part of ``scenario`` (plant, wires, drives, wind, random sources), a Diagram
    named "rig": input ``torque`` (m) N m; outputs :data:`RIG_OUTPUTS` (``gust_velocity``
    when the wind block has it). Other unconnected inputs of the wind block are exported as
    ``wind_<port>``."""
    builder = DiagramBuilder()
    add = builder.AddNamedSystem
    faults = [build_block("fault", config, rig) for config in scenario.faults]
    flagged = {flag for block in faults for flag in _FAULT_FLAGS if block.HasOutputPort(flag)}
    drive_faults = bool(flagged & {"motor_free", "reel_locked"})
    drives = add("drives", DriveUnits(rig, fault_inputs=drive_faults))
    wires = add("wires", ElasticWires(rig, fault_input="wire_broken" in flagged))
    aircraft = add("aircraft", AircraftPlant(rig))
    wind = add("wind", build_block("wind", scenario.wind, rig))
    m = rig.num_wires
    # Demultiplexers split the wires' one forces vector into tensions, wrench, slack and
    # lengths, the drives' continuous state into [theta, theta_dot] and the saturated times,
    # and the drives' applied torque and saturation flags: the same values as those blocks' own
    # outputs, with two Python callbacks fewer per derivative evaluation and two fewer per log
    # sample (a Demultiplexer's outputs are computed by Drake). With drive faults the drives'
    # own state output is used (a locked reel reports theta_dot = 0 there).
    forces = add("wire_forces_split", Demultiplexer([m, 6, m, m]))
    c = builder.Connect
    c(wires.GetOutputPort("wire_forces"), forces.get_input_port(0))
    torque_split = add("torque_split", Demultiplexer([m, m]))
    c(drives.GetOutputPort("applied_and_saturated"), torque_split.get_input_port(0))
    c(forces.get_output_port(0), drives.GetInputPort("wire_tension"))
    if drive_faults:
        c(drives.GetOutputPort("state"), wires.GetInputPort("drive_state"))
    else:
        split = add("drive_state_split", Demultiplexer([2 * m, m]))
        c(drives.GetOutputPort("continuous_state"), split.get_input_port(0))
        c(split.get_output_port(0), wires.GetInputPort("drive_state"))
    c(aircraft.GetOutputPort("state"), wires.GetInputPort("aircraft_state"))
    c(forces.get_output_port(1), aircraft.GetInputPort("wire_wrench"))
    c(wind.GetOutputPort("aero_wrench"), aircraft.GetInputPort("aero_wrench"))
    if wind.HasInputPort("aircraft_state"):
        c(aircraft.GetOutputPort("state"), wind.GetInputPort("aircraft_state"))
    _feed_random_inputs(builder, wind, scenario)
    if faults:  # after the wind's random sources, so that their seeds do not move
        _add_faults(builder, scenario, rig, faults)
    builder.ExportInput(drives.GetInputPort("torque"), "torque")
    for name, (system, port) in RIG_OUTPUTS.items():
        if name == "aircraft_acceleration" and not scenario.balance.enabled:
            continue
        split_system, split_port = _SPLIT_OUTPUTS.get(name, ("", ""))
        if split_system and builder.HasSubsystemNamed(split_system):
            system, port = split_system, split_port
        if not builder.HasSubsystemNamed(system):
            continue
        source = builder.GetSubsystemByName(system)
        if source.HasOutputPort(port):
            builder.ExportOutput(source.GetOutputPort(port), name)
    _export_unconnected_inputs(builder, {"torque"}, prefix_all=True)
    diagram = builder.Build()
    diagram.set_name("rig")
    return diagram


def _add_faults(builder, scenario, rig, faults) -> None:
    """The fault blocks ``fault_<k>``, their seeded random sources, the sums of their flag
    outputs into the wires' and drives' fault inputs, the chain of sensor faults on the
    drive state (exported as ``measured_drive_state``) and the ``fault_mux`` of their
    ``fault_active`` outputs."""
    m = rig.num_wires
    c = builder.Connect
    for k, (config, block) in enumerate(zip(scenario.faults, faults), start=1):
        builder.AddNamedSystem(f"fault_{k}", block)
        # Its random inputs (the only unconnected ones now), sampled at its noise period.
        if AddRandomInputs(float(getattr(config, "noise_period", FAULT_NOISE_PERIOD)), builder):
            name_random_sources(builder, block, f"fault_{k}")
    for flag, (consumer, sum_name) in _FAULT_FLAGS.items():
        target = builder.GetSubsystemByName(consumer)
        if not target.HasInputPort(flag):
            continue
        sources = [b.GetOutputPort(flag) for b in faults if b.HasOutputPort(flag)]
        if sources:
            adder = builder.AddNamedSystem(sum_name, Adder(len(sources), m))
            for j, port in enumerate(sources):
                c(port, adder.get_input_port(j))
            c(adder.get_output_port(), target.GetInputPort(flag))
        else:
            none = builder.AddNamedSystem(f"no_{sum_name}", ConstantVectorSource(np.zeros(m)))
            c(none.get_output_port(), target.GetInputPort(flag))
    reading = builder.GetSubsystemByName("drives").GetOutputPort("state")
    for k, block in enumerate(faults, start=1):
        if block.HasOutputPort("measured_drive_state") and not block.HasInputPort("drive_state"):
            raise BlockError(f"fault block !{type(scenario.faults[k - 1]).__name__} (fault_{k}) "
                             f"has an output 'measured_drive_state' but no input 'drive_state' "
                             f"to read; the fault contract: {SLOTS['fault'].contract(m)}")
        if block.HasInputPort("drive_state"):
            c(reading, block.GetInputPort("drive_state"))
        if block.HasOutputPort("measured_drive_state"):
            reading = block.GetOutputPort("measured_drive_state")
    if reading.get_system().get_name() != "drives":
        builder.ExportOutput(reading, "measured_drive_state")
    _chain_tension_sensor_faults(builder, scenario, faults, m)
    mux = builder.AddNamedSystem("fault_mux", Multiplexer([1] * len(faults)))
    for j, block in enumerate(faults):
        c(block.GetOutputPort("fault_active"), mux.get_input_port(j))


def _chain_tension_sensor_faults(builder, scenario, faults, m) -> None:
    """Chain the faults with an input ``sensor_tension`` in list order: the first reads the
    rig input ``sensor_tension`` (the balance's tension sensor, connected by
    :func:`cdpr_drake.sim.balance.add_balance`), each next the previous one's
    ``measured_tension``, and the last one's is the rig output ``measured_tension``."""
    reading, exported = None, False
    for k, block in enumerate(faults, start=1):
        has_input = block.HasInputPort("sensor_tension")
        if block.HasOutputPort("measured_tension") and not has_input:
            raise BlockError(f"fault block !{type(scenario.faults[k - 1]).__name__} (fault_{k}) "
                             f"has an output 'measured_tension' but no input 'sensor_tension' "
                             f"to read; the fault contract: {SLOTS['fault'].contract(m)}")
        if not has_input:
            continue
        if reading is None and exported:
            builder.ConnectInput("sensor_tension", block.GetInputPort("sensor_tension"))
        elif reading is None:
            builder.ExportInput(block.GetInputPort("sensor_tension"), "sensor_tension")
            exported = True
        else:
            builder.Connect(reading, block.GetInputPort("sensor_tension"))
        if block.HasOutputPort("measured_tension"):
            reading = block.GetOutputPort("measured_tension")
    if reading is not None:
        builder.ExportOutput(reading, "measured_tension")


def build_control(scenario: Scenario, rig: Rig) -> Diagram:
    """The control part of ``scenario``, a Diagram named "control": input ``drive_state``
    (2m, when the controller has it) and ``wind_estimate`` (6, with
    ``tension.include_wind_estimate``); outputs :data:`CONTROL_OUTPUTS` (``desired_rpy`` when
    the trajectory block has it). Unconnected inputs of its blocks are exported: under their
    own name when it is a rig output (so the top diagram connects them), else as
    ``<block>_<port>``."""
    builder = DiagramBuilder()
    add = builder.AddNamedSystem
    trajectory = add("desired_trajectory", build_block("trajectory", scenario.trajectory, rig))
    optimizer = add("tension_optimizer", TensionOptimizer(rig, scenario.tension))
    reference = add("joint_reference", JointSpaceReference(rig, period=scenario.reference_period))
    controller = add("controller", build_block("controller", scenario.controller, rig))
    c = builder.Connect
    motion = trajectory.GetOutputPort("desired_motion")
    c(motion, optimizer.GetInputPort("desired_motion"))
    c(motion, reference.GetInputPort("desired_motion"))
    c(optimizer.GetOutputPort("desired_tension"), reference.GetInputPort("desired_tension"))
    if controller.HasInputPort("joint_reference"):
        c(reference.GetOutputPort("joint_reference"), controller.GetInputPort("joint_reference"))
    if controller.HasInputPort("desired_tension"):
        c(optimizer.GetOutputPort("desired_tension"), controller.GetInputPort("desired_tension"))
    if optimizer.HasInputPort("wind_estimate"):
        builder.ExportInput(optimizer.GetInputPort("wind_estimate"), "wind_estimate")
    taken = {"wind_estimate"}
    for system in builder.GetSystems():  # e.g. a controller reading aircraft_state
        for i in range(system.num_input_ports()):
            port = system.get_input_port(i)
            name = port.get_name()
            if builder.IsConnectedOrExported(port) or name not in RIG_OUTPUTS:
                continue
            if name in taken:
                builder.ConnectInput(name, port)
            else:
                builder.ExportInput(port, name)
                taken.add(name)
    for name, (system, port) in CONTROL_OUTPUTS.items():
        source = builder.GetSubsystemByName(system)
        if source.HasOutputPort(port):
            builder.ExportOutput(source.GetOutputPort(port), name)
    _export_unconnected_inputs(builder, taken, prefix_all=True)
    diagram = builder.Build()
    diagram.set_name("control")
    return diagram


def _subsystems(system) -> dict:
    if not isinstance(system, Diagram):
        return {}
    return {s.get_name(): s for s in system.GetSystems()}


def _random_sources(system) -> list:
    if isinstance(system, RandomSource):
        return [system]
    if isinstance(system, Diagram):
        return [r for s in system.GetSystems() for r in _random_sources(s)]
    return []


#: Control part inputs fed by a rig output of another name.
_RIG_SOURCE_OF = {"wind_estimate": "aero_wrench", "drive_state": "measured_drive_state"}


def connect_parts(builder: DiagramBuilder, control_part: System, rig_part: System) -> None:
    """Close the loop between a control part and a rig part already in ``builder``: the
    control part's ``torque`` into the rig's, and each control input into the rig output of
    its name (``wind_estimate`` from ``aero_wrench``; ``drive_state`` from
    ``measured_drive_state`` when a sensor fault has it, else from the true ``drive_state``).
    Inputs with no such rig output are left unconnected."""
    builder.Connect(control_part.GetOutputPort("torque"), rig_part.GetInputPort("torque"))
    for i in range(control_part.num_input_ports()):
        port = control_part.get_input_port(i)
        source = _RIG_SOURCE_OF.get(port.get_name(), port.get_name())
        if source == "measured_drive_state" and not rig_part.HasOutputPort(source):
            source = "drive_state"  # no sensor fault: the controller reads the true state
        if rig_part.HasOutputPort(source):
            builder.Connect(rig_part.GetOutputPort(source), port)


def _part_systems(control_part, rig_part) -> dict:
    # The rig's names win: a control part may hold a block called "aircraft" too.
    return {**_subsystems(control_part), **_subsystems(rig_part),
            "rig": rig_part, "control": control_part}


def build_diagram(scenario: Scenario, rig: Rig = None, *, log: bool = True,
                  callbacks: Iterable[Callable[[DiagramBuilder, DiagramParts], None]] = ()
                  ) -> WindTunnelDiagram:
    """Build the wind-tunnel closed loop of ``scenario`` (the paper's Fig. 3).

    Args:
        scenario: the Scenario; its blocks are those its configs name in the registry.
            ``rig`` overrides ``scenario.rig``.
        log: False leaves out the logger (for drawing).
        callbacks: the one Python hook: ``callback(builder, parts)`` each, run before
            ``Build`` (``parts`` is a :class:`DiagramParts`), to add and connect blocks (and
            log their outputs: ``parts.logged[name] = port``).

    With ``scenario.balance.enabled`` the balance part (:func:`cdpr_drake.sim.balance.add_balance`)
    is added before the callbacks run, its outputs logged.

    Every input port left unconnected is exported from the top diagram: under its own name
    when free, else as ``<system>_<port>``.
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"build_diagram needs a Scenario (cdpr_drake.load_scenario()), not a "
                        f"{type(scenario).__name__}")
    if rig is None:
        rig = scenario.load_rig()
    # The scenario may have been made or edited in Python: the loaders' checks, once more.
    validate_scenario(scenario, f"scenario {scenario.name!r}", rig=rig)
    builder = DiagramBuilder()
    control_part = builder.AddNamedSystem("control", build_control(scenario, rig))
    rig_part = builder.AddNamedSystem("rig", build_rig(scenario, rig))
    connect_parts(builder, control_part, rig_part)
    systems = _part_systems(control_part, rig_part)
    parts = DiagramParts(rig_part, control_part, systems, scenario, rig)
    if scenario.balance.enabled:
        add_balance(builder, parts)
    for callback in callbacks:
        callback(builder, parts)

    for name, (part, port) in EXPORTED_OUTPUTS.items():
        source = rig_part if part == "rig" else control_part
        if source.HasOutputPort(port):
            builder.ExportOutput(source.GetOutputPort(port), name)
    logger, log_rows, mux = None, {}, None
    if log:
        logger, log_rows, mux = _add_logger(builder, rig_part, control_part, scenario.log_period,
                                            parts.logged,
                                            periodic=scenario.log_mode == "periodic")
    _export_unconnected_inputs(builder, set(), prefix_all=False)
    diagram = builder.Build()
    diagram.set_name("wind_tunnel")
    dense = (DenseLog(diagram, mux, mux.get_output_port(), scenario.log_period)
             if mux is not None and logger is None else None)
    return WindTunnelDiagram(diagram, rig, scenario, systems, logger, log_rows,
                             _random_sources(diagram), dense)


def closed_loop(diagram: Diagram, scenario: Scenario, rig: Rig) -> WindTunnelDiagram:
    """The :class:`WindTunnelDiagram` handles of a built ``diagram`` that holds a part named
    "control" and one named "rig" joined by :func:`connect_parts` (no logger): for analyses
    that close the scenario's rig around a control part of their own
    (:func:`cdpr_drake.studies.analysis.linearization.linearize_closed_loop` holds its rest
    point with constant signals). Swapping a block of a simulation goes through the scenario
    (the block registry) instead."""
    systems = _part_systems(diagram.GetSubsystemByName("control"),
                            diagram.GetSubsystemByName("rig"))
    return WindTunnelDiagram(diagram, rig, scenario, systems,
                             random_sources=_random_sources(diagram))


def _add_logger(builder, rig_part, control_part, log_period, extra, periodic=True):
    """One Multiplexer ("log_mux") of every output of the two parts and the ``extra``
    {name: output port} signals, into one VectorLogSink when ``periodic`` (else the mux
    alone, for a DenseLog): (logger or None, rows, mux)."""
    parts = {"rig": rig_part, "control": control_part}
    signals = {name: (part, port) for name, (part, port) in LOGGED_SIGNALS.items()
               if parts[part].HasOutputPort(port)}
    logged = set(signals.values())
    for part_name, part in parts.items():
        for i in range(part.num_output_ports()):
            port = part.get_output_port(i)
            key = (part_name, port.get_name())
            if (key in logged or port.size() == 0
                    or port.get_data_type() != PortDataType.kVectorValued):
                continue
            name = port.get_name() if port.get_name() not in signals else (
                f"{part_name}_{port.get_name()}")
            signals[name] = key
    ports = [parts[part].GetOutputPort(port) for part, port in signals.values()]
    for name, port in extra.items():
        if name in signals:
            raise BlockError(f"build_diagram: a callback logs a signal named {name!r}, which "
                             f"is logged already; give it another name")
        signals[name] = None
        ports.append(port)
    mux = builder.AddNamedSystem("log_mux", Multiplexer([p.size() for p in ports]))
    log_rows, start = {}, 0
    for i, (name, port) in enumerate(zip(signals, ports)):
        builder.Connect(port, mux.get_input_port(i))
        log_rows[name] = slice(start, start + port.size())
        start += port.size()
    if not periodic:
        return None, log_rows, mux
    logger = LogVectorOutput(mux.get_output_port(), builder, log_period)
    logger.set_name("log")
    return logger, log_rows, mux
