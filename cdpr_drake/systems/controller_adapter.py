"""The controller slot's adapter: a Drake state-feedback controller as a drive controller.

Drake's joint-space controllers (``pydrake.systems.controllers.PidController``, and any
System of the same ports) read ``estimated_state`` [q, v] and ``desired_state`` [q_d, v_d]
and output ``control``. The ``controller`` slot's contract (:mod:`cdpr_drake.model.registry`)
names its ports ``drive_state`` (2m) [theta, theta_dot], ``joint_reference`` (3m)
[theta_d, theta_dot_d, theta_ddot_d] and ``torque`` (m) N m. :func:`adapt_state_feedback`
renames the ports and adds the paper's feed-forward (Eq. 17, docs/model.md §9.2),

    torque = control + A theta_ddot_d + C theta_dot_d + r T_d,

so that the adapted block, with its own feedback, is the paper's servo::

    from pydrake.systems.controllers import PidController

    @cd.register_block("controller", DrakePidConfig)
    def build(config, rig):
        return adapt_state_feedback(rig, PidController(config.kp, config.ki, config.kd))

The feed-forward is :class:`~cdpr_drake.systems.controller.PdFeedforwardController` with zero
gains (the one writing of Eq. 17), so the adapter holds no formula of its own. Every block in
it converts to AutoDiffXd and Expression when the wrapped controller does (PidController does),
so a scenario with it linearises (:mod:`cdpr_drake.studies.analysis.linearization`).
"""

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, System
from pydrake.systems.primitives import Adder, Demultiplexer

from cdpr_drake.systems.controller import PdFeedforwardController

__all__ = ["adapt_state_feedback"]


def adapt_state_feedback(rig, feedback: System, *, feedforward: bool = True,
                         estimated_state: str = "estimated_state",
                         desired_state: str = "desired_state",
                         control: str = "control") -> Diagram:
    """``feedback`` (a System with inputs ``estimated_state`` (2m) [theta, theta_dot] and
    ``desired_state`` (2m) [theta_d, theta_dot_d] and output ``control`` (m) N m; other port
    names by keyword) as a block of the ``controller`` slot: a Diagram with inputs
    ``joint_reference`` (3m), ``drive_state`` (2m) and, with ``feedforward``, ``desired_tension``
    (m) N, and output ``torque`` (m) N m = ``control`` + A theta_ddot_d + C theta_dot_d + r T_d
    (``feedforward=False``: ``control`` alone).

    Raises ValueError naming the port when ``feedback`` lacks one or has the wrong size."""
    m = rig.num_wires
    for keyword, kind, name, size in (("estimated_state", "input", estimated_state, 2 * m),
                                      ("desired_state", "input", desired_state, 2 * m),
                                      ("control", "output", control, m)):
        has = feedback.HasInputPort if kind == "input" else feedback.HasOutputPort
        get = feedback.GetInputPort if kind == "input" else feedback.GetOutputPort
        if not has(name):
            raise ValueError(f"adapt_state_feedback: the {type(feedback).__name__} has no "
                             f"{kind} port {name!r}; pass the name of its port as "
                             f"{keyword}=")
        if get(name).size() != size:
            raise ValueError(f"adapt_state_feedback: {kind} port {name!r} of the "
                             f"{type(feedback).__name__} has size {get(name).size()}; the rig "
                             f"has {m} drives, so it must have size {size}")
    builder = DiagramBuilder()
    inner = builder.AddNamedSystem("feedback", feedback)
    split = builder.AddNamedSystem("reference_split", Demultiplexer([2 * m, m]))
    builder.ExportInput(split.get_input_port(0), "joint_reference")
    builder.ExportInput(inner.GetInputPort(estimated_state), "drive_state")
    builder.Connect(split.get_output_port(0), inner.GetInputPort(desired_state))
    if not feedforward:
        builder.ExportOutput(inner.GetOutputPort(control), "torque")
    else:
        zeros = np.zeros(m)
        ff = builder.AddNamedSystem("feedforward", PdFeedforwardController(rig, zeros, zeros))
        builder.ConnectInput("joint_reference", ff.GetInputPort("joint_reference"))
        builder.ConnectInput("drive_state", ff.GetInputPort("drive_state"))
        builder.ExportInput(ff.GetInputPort("desired_tension"), "desired_tension")
        total = builder.AddNamedSystem("torque_sum", Adder(2, m))
        builder.Connect(inner.GetOutputPort(control), total.get_input_port(0))
        builder.Connect(ff.GetOutputPort("torque"), total.get_input_port(1))
        builder.ExportOutput(total.get_output_port(), "torque")
    diagram = builder.Build()
    diagram.set_name(f"adapted_{feedback.get_name() or type(feedback).__name__}")
    return diagram
