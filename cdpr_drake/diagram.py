"""``build_diagram(scenario)``: the only place that wires the blocks together.

The closed loop (data flows left to right; every name is a stable subsystem name)::

    desired_trajectory --desired_motion--> tension_optimizer --desired_tension--+
            |                                                                    |
            +------------desired_motion---> joint_reference <-------------------+
                                                  | joint_reference              |
    drives --state--> controller <----------------+  <------desired_tension-----+
      ^                   | torque
      +-------------------+
    drives --state--> wires <--state-- aircraft <--wire_wrench-- wires
    wires --wire_tension--> drives;  aircraft --state--> wind --aero_wrench--> aircraft

Exported diagram outputs (stable): ``aircraft_state``, ``aircraft_rpy``, ``drive_state``,
``wire_tension``, ``desired_tension``, ``torque``, ``aero_wrench``, ``desired_motion``.

Swapping blocks: each Union-typed scenario field is built by the block registered for its
config type (:func:`cdpr_drake.blocks.build_block`; register a block with
``@cdpr_drake.register_block``), which checks the slot's port contract. Ports a block does
not declare are left unconnected.
"""

from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Multiplexer, VectorLogSink

from cdpr_drake.blocks import block_builders, build_block
from cdpr_drake.rig import Rig, load_rig
from cdpr_drake.scenario import Scenario
from cdpr_drake.systems.aircraft import AircraftPlant
from cdpr_drake.systems.drives import DriveUnits
from cdpr_drake.systems.reference import JointSpaceReference
from cdpr_drake.systems.tension_optimizer import TensionOptimizer
from cdpr_drake.systems.wind import add_turbulence, seed_turbulence
from cdpr_drake.systems.wires import ElasticWires

__all__ = ["WindTunnelDiagram", "build_diagram", "TRAJECTORY_FACTORIES", "CONTROLLER_FACTORIES",
           "LOGGED_SIGNALS"]


#: Read-only views of the block registry (register blocks with cdpr_drake.register_block).
TRAJECTORY_FACTORIES = block_builders("trajectory")
CONTROLLER_FACTORIES = block_builders("controller")

# Logged signal name -> (subsystem name, output port name).
LOGGED_SIGNALS = {
    "aircraft_state": ("aircraft", "state"),
    "aircraft_rpy": ("aircraft", "rpy"),
    "desired_motion": ("desired_trajectory", "desired_motion"),
    "desired_rpy": ("desired_trajectory", "desired_rpy"),
    "drive_state": ("drives", "state"),
    "joint_reference": ("joint_reference", "joint_reference"),
    "wire_tension": ("wires", "wire_tension"),
    "wire_length": ("wires", "wire_length"),
    "wire_slack": ("wires", "slack"),
    "desired_tension": ("tension_optimizer", "desired_tension"),
    "tension_status": ("tension_optimizer", "tension_status"),
    "torque_command": ("controller", "torque"),
    "torque_applied": ("drives", "applied_torque"),
    "torque_saturated": ("drives", "torque_saturated"),
    "saturated_time": ("drives", "saturated_time"),
    "aero_wrench": ("wind", "aero_wrench"),
    "gust_velocity": ("wind", "gust_velocity"),
    "desired_wire_length": ("joint_reference", "desired_wire_length"),
}

_EXPORTED = {
    "aircraft_state": ("aircraft", "state"),
    "aircraft_rpy": ("aircraft", "rpy"),
    "drive_state": ("drives", "state"),
    "wire_tension": ("wires", "wire_tension"),
    "desired_tension": ("tension_optimizer", "desired_tension"),
    "torque": ("controller", "torque"),
    "aero_wrench": ("wind", "aero_wrench"),
    "desired_motion": ("desired_trajectory", "desired_motion"),
}


@dataclass
class WindTunnelDiagram:
    """The built diagram with handles to its parts (all owned by ``diagram``)."""

    diagram: Diagram
    rig: Rig
    scenario: Scenario
    systems: dict
    #: One VectorLogSink ("log") behind a Multiplexer ("log_mux") of every logged signal
    #: (one logger instead of 18 halves the logging cost: each costs per step and per sample).
    logger: Optional[VectorLogSink] = None
    #: Logged signal name -> its rows of the logger's data.
    log_rows: dict[str, slice] = field(default_factory=dict)

    def __getattr__(self, name):
        systems = self.__dict__.get("systems", {})
        if name in systems:
            return systems[name]
        raise AttributeError(name)

    def logged_signals(self, root_context) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """``(time (n,), {signal name: (n, width) array})`` logged so far in ``root_context``."""
        if self.logger is None:
            raise ValueError("this diagram was built with log=False; build it with log=True to "
                             "read logged signals")
        log = self.logger.FindLog(root_context)
        data = log.data()
        return (log.sample_times().copy(),
                {name: data[rows].T.copy() for name, rows in self.log_rows.items()})

    def set_initial_conditions(self, diagram_context) -> None:
        """A consistent start at the context's time: the body at the trajectory's pose and
        velocity, the tension block solved there, the drives at theta_d and theta_dot_d, so
        the wires are pre-stretched to exactly the desired tensions (Eq. 16) and their
        wrench balances gravity and inertia (Eq. 19), and no saturated time yet. Random
        sources (turbulence) are seeded from ``scenario.random_seed``, so a run is
        reproducible."""
        s = self.systems
        if "turbulence_source" in s:
            seed_turbulence(s["turbulence_source"], diagram_context, self.scenario.random_seed)
        sample = s["desired_trajectory"].trajectory(diagram_context.get_time())
        s["aircraft"].set_aircraft_state(
            diagram_context, sample.position, sample.rotation, sample.velocity[:3], sample.velocity[3:])
        optimizer = s["tension_optimizer"]
        optimizer.initialize_state(optimizer.GetMyMutableContextFromRoot(diagram_context))
        reference = s["joint_reference"]
        reference.initialize_state(reference.GetMyMutableContextFromRoot(diagram_context))
        joint_ref = reference.GetOutputPort("joint_reference").Eval(
            reference.GetMyContextFromRoot(diagram_context))
        m = self.rig.num_wires
        s["drives"].set_drive_state(diagram_context, joint_ref[:m], joint_ref[m:2 * m],
                                    saturated_time=0.0)


def build_diagram(scenario: Scenario, rig: Rig = None, log: bool = True) -> WindTunnelDiagram:
    """Build the wind-tunnel closed loop of ``scenario`` (the paper's Fig. 3).

    ``rig`` overrides ``scenario.rig``; ``log=False`` leaves out the loggers (for drawing).
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"build_diagram needs a Scenario (cdpr_drake.load_scenario()), not a "
                        f"{type(scenario).__name__}")
    if rig is None:
        rig = load_rig(scenario.rig) if scenario.rig else load_rig()
    builder = DiagramBuilder()
    add = builder.AddNamedSystem
    systems = {
        "desired_trajectory": add("desired_trajectory",
                                  build_block("trajectory", scenario.trajectory, rig)),
        "tension_optimizer": add("tension_optimizer", TensionOptimizer(rig, scenario.tension)),
        "joint_reference": add("joint_reference",
                               JointSpaceReference(rig, period=scenario.reference_period)),
        "controller": add("controller", build_block("controller", scenario.controller, rig)),
        "drives": add("drives", DriveUnits(rig)),
        "wires": add("wires", ElasticWires(rig)),
        "aircraft": add("aircraft", AircraftPlant(rig)),
    }
    systems["wind"] = add("wind", build_block("wind", scenario.wind, rig))
    if getattr(systems["wind"], "turbulence_enabled", lambda: False)():
        systems["turbulence_source"] = add_turbulence(builder, systems["wind"])
    s = systems
    c = builder.Connect
    c(s["desired_trajectory"].GetOutputPort("desired_motion"),
      s["tension_optimizer"].GetInputPort("desired_motion"))
    c(s["desired_trajectory"].GetOutputPort("desired_motion"),
      s["joint_reference"].GetInputPort("desired_motion"))
    c(s["tension_optimizer"].GetOutputPort("desired_tension"),
      s["joint_reference"].GetInputPort("desired_tension"))
    for port, (source, output) in (("joint_reference", ("joint_reference", "joint_reference")),
                                   ("desired_tension", ("tension_optimizer", "desired_tension")),
                                   ("drive_state", ("drives", "state"))):
        if s["controller"].HasInputPort(port):
            c(s[source].GetOutputPort(output), s["controller"].GetInputPort(port))
    c(s["controller"].GetOutputPort("torque"),
      s["drives"].GetInputPort("torque"))
    c(s["wires"].GetOutputPort("wire_tension"),
      s["drives"].GetInputPort("wire_tension"))
    c(s["drives"].GetOutputPort("state"),
      s["wires"].GetInputPort("drive_state"))
    c(s["aircraft"].GetOutputPort("state"),
      s["wires"].GetInputPort("aircraft_state"))
    c(s["wires"].GetOutputPort("wire_wrench"),
      s["aircraft"].GetInputPort("wire_wrench"))
    if s["wind"].HasInputPort("aircraft_state"):
        c(s["aircraft"].GetOutputPort("state"), s["wind"].GetInputPort("aircraft_state"))
    c(s["wind"].GetOutputPort("aero_wrench"),
      s["aircraft"].GetInputPort("aero_wrench"))
    if scenario.tension.include_wind_estimate:
        c(s["wind"].GetOutputPort("aero_wrench"),
          s["tension_optimizer"].GetInputPort("wind_estimate"))

    for name, (system, port) in _EXPORTED.items():
        builder.ExportOutput(s[system].GetOutputPort(port), name)
    logger, log_rows = None, {}
    if log:
        logged = {name: s[system].GetOutputPort(port)
                  for name, (system, port) in LOGGED_SIGNALS.items()
                  if s[system].HasOutputPort(port)}
        ports = list(logged.values())
        mux = builder.AddNamedSystem("log_mux", Multiplexer([p.size() for p in ports]))
        start = 0
        for i, (name, port) in enumerate(zip(logged, ports)):
            builder.Connect(port, mux.get_input_port(i))
            log_rows[name] = slice(start, start + port.size())
            start += port.size()
        logger = LogVectorOutput(mux.get_output_port(), builder, scenario.log_period)
        logger.set_name("log")
    diagram = builder.Build()
    diagram.set_name("wind_tunnel")
    return WindTunnelDiagram(diagram, rig, scenario, systems, logger, log_rows)

