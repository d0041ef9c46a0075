"""The continuous closed loop linearised at rest: A, B, C, D and its modes (docs/model.md §11).

:func:`linearize_closed_loop` builds the scenario's rig part (plant, wires, drives, wind) and
closes it with a control part made for the analysis: the desired motion held constant at the
pose (at rest: V = A = 0), the desired tensions held at the scenario's tension optimiser's
solution for the static load there, the scenario's joint-space reference made continuous (at
rest a sampled reference holds the same values) and the scenario's controller. The equilibrium
is found by Newton's method (without wind it is the desired pose; the wind, which the Eq. 19
feed-forward leaves out, deflects the body a little), and the loop is differentiated there with
AutoDiffXd of the whole diagram.

**Minimal state** z (n = 12 + 2m, plus any continuous state of the controller), deviations from
the equilibrium:

    z = [dx, dy, dz,  roll, pitch, yaw,  vx, vy, vz,  roll rate, pitch rate, yaw rate,
         theta_1 .. theta_m,  theta_dot_1 .. theta_dot_m,  (controller states)]

(dx, dy, dz) is the displacement of O' and (roll, pitch, yaw) a small rotation about the
**world** axes x, y, z (R <- exp([d theta]x) R*, the X of docs/model.md §1; "pitch" is the
increment of the paper's beta when roll = yaw = 0); v and the angular velocity are in world
coordinates; theta are the motor angles [rad]. The quaternion's norm (its mode is
-2 lambda_q, docs/model.md §4) and the drives' saturated times (m pure integrators that feed
nothing) are not in z.

**Input** u (6): an external wrench on the body, [force N; moment about O' N m], world frame,
added to the aerodynamic load. **Output** y (6): the pose deviation [dx, dy, dz, roll, pitch,
yaw] (m, rad). So ``z_dot = A z + B u``, ``y = C z + D u`` (D = 0), and the static gain
-C A^-1 B is the closed loop's compliance: its inverse is the static stiffness with the servos
in series with the wires, the stiffness a slowly applied load meets (docs/model.md §7).

Anything Drake's ``Linearize`` would abort on (a diagram with discrete state, e.g. a sampled
servo or turbulence) is refused here with a ValueError naming the block and the fix, before any
Drake call, and so are a scenario's faults (a loop that switches at a time has no one rest
point); :func:`linearize` is Drake's ``Linearize`` with the same checks first.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff
from pydrake.common.eigen_geometry import AngleAxis, Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.systems.framework import Diagram, DiagramBuilder, PortDataType
from pydrake.systems.primitives import ConstantVectorSource, LinearSystem

from cdpr_drake.model.registry import build_block
from cdpr_drake.sim.diagram import RIG_OUTPUTS, build_rig, closed_loop, connect_parts
from cdpr_drake.model.kinematics import as_rotation_matrix
from cdpr_drake.model.rig import Rig
from cdpr_drake.scenario.scenario import Scenario
from cdpr_drake.systems.faults import describe_fault
from cdpr_drake.systems.reference import MOTION_SIZE, JointSpaceReference
from cdpr_drake.systems.tension_optimizer import TensionOptimizer

__all__ = ["LinearizedLoop", "Mode", "linearize_closed_loop", "linearize", "rest_pose",
           "POSE_NAMES", "EQUILIBRIUM_TOLERANCE"]

#: Names of the pose deviation (the output y and the first six states).
POSE_NAMES = ("x", "y", "z", "roll", "pitch", "yaw")
_RATE_NAMES = ("vx", "vy", "vz", "roll rate", "pitch rate", "yaw rate")
_WRENCH_NAMES = ("fx", "fy", "fz", "mx", "my", "mz")

#: Newton's method stops when its step is below this in every state [m, rad, m/s, rad/s].
EQUILIBRIUM_TOLERANCE = 1e-12
_MAX_NEWTON_STEPS = 20


@dataclass(frozen=True)
class Mode:
    """One mode of the linearised loop: a real eigenvalue or a complex pair (listed once, with
    Im >= 0).

    ``natural_frequency`` |lambda| [rad/s] (``frequency_hz`` the same in Hz), ``damping_ratio``
    -Re(lambda) / |lambda| (1 for a real negative eigenvalue, negative if unstable). The
    ``dominant`` coordinate is the one with the largest participation factor |v_k w_k|
    (right times left eigenvector, scale-free), a coordinate's position and rate summed
    ("x" holds x and vx, "drive w3 angle" holds theta_3 and theta_dot_3); ``share`` is its
    fraction of the mode's total participation.
    """

    eigenvalue: complex
    natural_frequency: float
    frequency_hz: float
    damping_ratio: float
    dominant: str
    share: float

    @property
    def is_oscillatory(self) -> bool:
        return self.eigenvalue.imag > 0.0


@dataclass(frozen=True)
class LinearizedLoop:
    """The closed loop linearised at rest (module docstring: states, input, output).

    Attributes:
        A (n, n), B (n, 6), C (6, n), D (6, 6): ``z_dot = A z + B u``, ``y = C z + D u``.
        state_names (n), input_names (6), output_names (6).
        eigenvalues (n,): of A, sorted by increasing |lambda|.
        modes: one :class:`Mode` per real eigenvalue or complex pair, by increasing
            natural frequency.
        position (3) [m], rotation (3, 3): the equilibrium pose; ``desired_position``,
            ``desired_rotation`` the pose the control part holds (they differ by the wind's
            deflection).
        desired_tension (m) [N]: the tension optimiser's output held in the loop;
            wire_tension (m) [N], torque (m) [N m] and drive_angles (m) [rad] at the
            equilibrium.
        full_state: the diagram's continuous state at the equilibrium (``chart`` maps z to it).
        open_loop_A (n, n), torque_B (n, m), servo_gain (m, n): the same loop opened at the
            motor torques: ``A = open_loop_A + torque_B @ servo_gain`` (the servo's torque
            deviation is ``servo_gain @ z``). :mod:`cdpr_drake.studies.analysis.servo` samples it.
        servo_columns: indices of z the servo law reads as (motor angles, motor rates).
        scenario, rig: what was linearised.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    state_names: tuple
    input_names: tuple
    output_names: tuple
    eigenvalues: np.ndarray
    modes: tuple
    position: np.ndarray
    rotation: np.ndarray
    desired_position: np.ndarray
    desired_rotation: np.ndarray
    desired_tension: np.ndarray
    wire_tension: np.ndarray
    torque: np.ndarray
    drive_angles: np.ndarray
    full_state: np.ndarray
    open_loop_A: np.ndarray
    torque_B: np.ndarray
    servo_gain: np.ndarray
    servo_columns: tuple
    controller_states: int
    scenario: Scenario = field(repr=False)
    rig: Rig = field(repr=False)
    chart: "_Chart" = field(repr=False)

    @property
    def num_states(self) -> int:
        return self.A.shape[0]

    @property
    def slowest_decay(self) -> float:
        """max Re(lambda) [1/s]: the slowest decay of the loop (negative when stable)."""
        return float(np.max(self.eigenvalues.real))

    def static_compliance(self) -> np.ndarray:
        """-C A^-1 B + D (6, 6): the pose deviation per unit of a constant external wrench
        [m/N, m/(N m), rad/N, rad/(N m)], once the loop has settled."""
        return -self.C @ np.linalg.solve(self.A, self.B) + self.D

    def static_stiffness(self) -> np.ndarray:
        """The inverse of :meth:`static_compliance` (6, 6): the stiffness a slowly applied
        load meets with the servos in series with the wires [N/m, N m/rad] (compare the
        reels-locked K of docs/model.md §7, which is stiffer)."""
        return np.linalg.inv(self.static_compliance())

    def as_linear_system(self) -> LinearSystem:
        """The model as a Drake ``LinearSystem`` (input u, output y, state z)."""
        return LinearSystem(self.A, self.B, self.C, self.D)

    def mode_table(self) -> str:
        """The modes as a plain-text table."""
        p = np.asarray(self.position)
        rpy = RollPitchYaw(RotationMatrix(self.rotation)).vector()
        lines = [f"Closed loop linearised at rest at p = {np.round(p, 6).tolist()} m, "
                 f"rpy = {np.round(rpy, 6).tolist()} rad ({self.num_states} states; "
                 f"slowest decay Re = {self.slowest_decay:.4g} 1/s)",
                 "  #  Re [1/s]      Im [rad/s]   |lambda| [rad/s]  f [Hz]    damping   "
                 "dominant (share)"]
        for k, mode in enumerate(self.modes):
            lam = mode.eigenvalue
            lines.append(f"{k + 1:3d}  {lam.real:11.4f}  {lam.imag:11.3f}  "
                         f"{mode.natural_frequency:14.3f}  {mode.frequency_hz:8.2f}  "
                         f"{mode.damping_ratio:8.5f}   {mode.dominant} ({mode.share:.2f})")
        return "\n".join(lines)


# ---------------------------------------------------------------------------
# The pose at rest and the analysis control part
# ---------------------------------------------------------------------------

def rest_pose(scenario: Scenario, rig: Rig, pose=None) -> tuple[np.ndarray, np.ndarray]:
    """``(position (3), rotation (3, 3))``: ``pose`` = (position [m], rotation in any form
    :func:`cdpr_drake.model.kinematics.as_rotation_matrix` accepts, e.g. 3 roll-pitch-yaw angles
    [rad]), or None for the scenario's initial desired pose (its trajectory at t = 0)."""
    if pose is None:
        trajectory = build_block("trajectory", scenario.trajectory, rig)
        motion = trajectory.GetOutputPort("desired_motion").Eval(
            trajectory.CreateDefaultContext())
        q = np.asarray(motion[3:7], float)
        return (np.array(motion[:3], float),
                RotationMatrix(Quaternion(q / np.linalg.norm(q))).matrix())
    try:
        position, rotation = pose
    except (TypeError, ValueError):
        raise ValueError(f"pose is {pose!r}; give (position [m] (3), rotation) with the "
                         f"rotation as 3 roll-pitch-yaw angles [rad] or a 3x3 matrix, or None "
                         f"for the scenario's initial desired pose") from None
    p = np.asarray(position, float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"pose position is {position!r}; give 3 finite coordinates [m] of O'")
    try:
        R = np.asarray(as_rotation_matrix(rotation), float)
    except (TypeError, ValueError) as e:
        raise ValueError(f"pose rotation is {rotation!r}: {e}") from None
    if (R.shape != (3, 3) or not np.all(np.isfinite(R))
            or not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) <= 0):
        raise ValueError(f"pose rotation {np.asarray(rotation).tolist()} is not a rotation; "
                         f"give roll-pitch-yaw angles [rad] or an orthonormal 3x3 matrix")
    return p, R


def _motion_at_rest(p, R) -> np.ndarray:
    q = RotationMatrix(R).ToQuaternion()
    motion = np.zeros(MOTION_SIZE)
    motion[:3] = p
    motion[3:7] = [q.w(), q.x(), q.y(), q.z()]
    return motion


def _rest_tensions(scenario, rig, motion) -> np.ndarray:
    """The scenario's tension optimiser's output for the static load at the rest pose (its
    wind estimate, when it takes one, is the wind block's load on the body at rest there)."""
    optimizer = TensionOptimizer(rig, scenario.tension)
    ctx = optimizer.CreateDefaultContext()
    optimizer.GetInputPort("desired_motion").FixValue(ctx, motion)
    if optimizer.HasInputPort("wind_estimate"):
        optimizer.GetInputPort("wind_estimate").FixValue(ctx, _wind_at_rest(scenario, rig,
                                                                            motion))
    optimizer.initialize_state(ctx)
    status = optimizer.GetOutputPort("tension_status").Eval(ctx)
    if status[0] != 1.0:
        raise ValueError(f"the tension optimiser finds no feasible tensions at the pose "
                         f"p = {motion[:3].tolist()} m (bound violation {status[2]:.3g} N): the "
                         f"loop has no rest point with the wires inside their limits there; "
                         f"choose a pose inside the wrench-feasible workspace")
    return np.array(optimizer.GetOutputPort("desired_tension").Eval(ctx), float)


def _wind_at_rest(scenario, rig, motion) -> np.ndarray:
    wind = build_block("wind", scenario.wind, rig)
    ctx = wind.CreateDefaultContext()
    if wind.HasInputPort("aircraft_state"):
        state = np.concatenate([motion[:7], np.zeros(6)])
        wind.GetInputPort("aircraft_state").FixValue(ctx, state)
    return np.array(wind.GetOutputPort("aero_wrench").Eval(ctx), float)


def _rest_control(scenario, rig, motion, tension) -> Diagram:
    """The control part of the analysis, a Diagram "control": the desired motion and the
    desired tensions as constants, a continuous joint-space reference and the scenario's
    controller; input ``drive_state`` (and any other rig output the controller reads); output
    ``torque`` and the held signals."""
    builder = DiagramBuilder()
    add = builder.AddNamedSystem
    motion_source = add("rest_motion", ConstantVectorSource(motion))
    tension_source = add("rest_tension", ConstantVectorSource(tension))
    reference = add("joint_reference", JointSpaceReference(rig, period=0.0))
    controller = add("controller", build_block("controller", scenario.controller, rig))
    _refuse_sampled_controller(scenario, controller)
    c = builder.Connect
    c(motion_source.get_output_port(), reference.GetInputPort("desired_motion"))
    c(tension_source.get_output_port(), reference.GetInputPort("desired_tension"))
    if controller.HasInputPort("joint_reference"):
        c(reference.GetOutputPort("joint_reference"), controller.GetInputPort("joint_reference"))
    if controller.HasInputPort("desired_tension"):
        c(tension_source.get_output_port(), controller.GetInputPort("desired_tension"))
    for i in range(controller.num_input_ports()):
        port = controller.get_input_port(i)
        if not builder.IsConnectedOrExported(port) and port.get_name() in RIG_OUTPUTS:
            builder.ExportInput(port, port.get_name())
    builder.ExportOutput(controller.GetOutputPort("torque"), "torque")
    builder.ExportOutput(motion_source.get_output_port(), "desired_motion")
    builder.ExportOutput(tension_source.get_output_port(), "desired_tension")
    builder.ExportOutput(reference.GetOutputPort("joint_reference"), "joint_reference")
    for i in range(controller.num_input_ports()):
        port = controller.get_input_port(i)
        if not builder.IsConnectedOrExported(port):
            builder.ExportInput(port, f"controller_{port.get_name()}")
    diagram = builder.Build()
    diagram.set_name("control")
    return diagram


def _refuse_sampled_controller(scenario, controller) -> None:
    ctx = controller.CreateDefaultContext()
    if ctx.num_discrete_state_groups() == 0 and ctx.num_abstract_states() == 0:
        return
    tag = type(scenario.controller).__name__
    period = getattr(scenario.controller, "servo_period", None)
    if period:
        raise ValueError(
            f"controller (!{tag}) is sampled (servo_period = {period} s): "
            f"linearize_closed_loop linearises the continuous loop; set "
            f"controller.servo_period=0 for it, and use "
            f"cdpr_drake.studies.analysis.servo_spectral_radius(scenario, {period}) for the loop with "
            f"the torque held over each servo period (docs/model.md §9.4)")
    raise ValueError(f"controller (!{tag}) has discrete or abstract state: "
                     f"linearize_closed_loop linearises continuous loops only (Drake's "
                     f"Linearize would abort on it); give the controller a continuous form")


# ---------------------------------------------------------------------------
# Checks that Drake would otherwise make by aborting
# ---------------------------------------------------------------------------

def _leaf_systems(system):
    if isinstance(system, Diagram):
        for child in system.GetSystems():
            yield from _leaf_systems(child)
    else:
        yield system


def _stateful_leaves(system, context, kind):
    """Names (path) of the leaf systems with discrete (``kind="discrete"``) or abstract state."""
    names = []
    for leaf in _leaf_systems(system):
        sub = leaf.GetMyContextFromRoot(context)
        count = (sub.num_discrete_state_groups() if kind == "discrete"
                 else sub.num_abstract_states())
        if count:
            names.append(leaf.GetSystemPathname())
    return names


def _refuse_faults(scenario, who) -> None:
    """A fault switches the loop at its time (a discrete flag): no rest point of a smooth
    loop describes it, before or after."""
    if scenario.faults:
        names = ", ".join(describe_fault(f) for f in scenario.faults)
        raise ValueError(f"{who}: the scenario's faults [{names}] cannot be linearised: each "
                         f"switches the loop at its time (a discrete event), which no "
                         f"linearisation about a rest point represents; remove faults "
                         f"(--set faults=[]) to linearise the healthy loop")


def _refuse_non_continuous(diagram, context, who) -> None:
    discrete = _stateful_leaves(diagram, context, "discrete")
    abstract = _stateful_leaves(diagram, context, "abstract")
    if not discrete and not abstract:
        return
    hint = ""
    leaves = [n.rsplit("::", 1)[-1] for n in discrete]   # not the diagram's "wind_tunnel"
    if any("wind" in n or "turbulence" in n for n in leaves):
        hint = ("; turbulence is a discrete gust state fed by a random source: set "
                "wind.turbulence.std=[0, 0, 0] to linearise (the gust is an input, not part "
                "of the loop's dynamics)")
    raise ValueError(f"{who}: the loop has discrete state in {discrete}"
                     f"{' and abstract state in ' + str(abstract) if abstract else ''}; a "
                     f"continuous linearisation needs continuous state only (Drake's "
                     f"Linearize aborts the process on such a diagram){hint}")


def linearize(system, context, input_port_index=None, output_port_index=None,
              equilibrium_check_tolerance: float = 1e-6) -> LinearSystem:
    """Drake's ``pydrake.systems.primitives.Linearize``, with what it would abort on refused
    first with a ValueError: a context that is neither stateless, nor continuous only, nor
    discrete only with a single periodic update. (Its other refusals, an unconnected input, a
    point that is not an equilibrium, a block without AutoDiffXd, are Python exceptions
    already.) ``None`` port indices mean Drake's defaults (the first port if it exists)."""
    from pydrake.systems.framework import InputPortSelection, OutputPortSelection
    from pydrake.systems.primitives import Linearize

    system.ValidateContext(context)
    continuous = context.num_continuous_states() > 0
    discrete = context.num_discrete_state_groups() > 0
    abstract = context.num_abstract_states() > 0
    single_period = system.GetUniquePeriodicDiscreteUpdateAttribute() is not None
    if abstract or (continuous and discrete) or (discrete and not single_period):
        what = ("abstract state" if abstract else "both continuous and discrete state"
                if continuous else "discrete state updated at more than one period")
        owners = _stateful_leaves(system, context, "abstract" if abstract else "discrete")
        raise ValueError(
            f"linearize: {system.GetSystemPathname() or system.get_name()} has {what} (in "
            f"{owners}); Drake's Linearize accepts a stateless, a continuous-only or a "
            f"discrete-only system with a single periodic update, and aborts the process on "
            f"anything else. For the wind-tunnel loop use "
            f"cdpr_drake.studies.analysis.linearize_closed_loop(scenario)")
    args = [InputPortSelection.kUseFirstInputIfItExists if input_port_index is None
            else input_port_index,
            OutputPortSelection.kUseFirstOutputIfItExists if output_port_index is None
            else output_port_index]
    return Linearize(system, context, *args,
                     equilibrium_check_tolerance=equilibrium_check_tolerance)


# ---------------------------------------------------------------------------
# The chart: minimal state z <-> the diagram's continuous state
# ---------------------------------------------------------------------------

def _quaternion_tangent(q) -> np.ndarray:
    """(4, 3) d q / d(theta) of q(theta) = quat(exp([theta]x)) (x) q at theta = 0 (Hamilton
    product, (w, x, y, z)): columns 1/2 (0, e_k) (x) q, orthogonal to q."""
    w, v = q[0], np.asarray(q[1:4])
    E = np.empty((4, 3))
    E[0] = -0.5 * v
    E[1:] = 0.5 * (w * np.eye(3) - np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]],
                                              [-v[1], v[0], 0]]))
    return E


@dataclass(frozen=True)
class _Chart:
    """z (n) <-> the diagram's continuous state x (N) about a point x*."""

    center: np.ndarray          # x* (N)
    aircraft: np.ndarray        # indices of the aircraft's 13 states in x
    drives: np.ndarray          # indices of the drives' 3m states in x
    others: np.ndarray          # indices of the other continuous states (controller)
    m: int

    @property
    def size(self) -> int:
        return 12 + 2 * self.m + self.others.size

    def tangent(self) -> np.ndarray:
        """Phi = dx/dz (N, n) at z = 0."""
        m, a, d = self.m, self.aircraft, self.drives
        Phi = np.zeros((self.center.size, self.size))
        Phi[a[0:3], 0:3] = np.eye(3)
        Phi[np.ix_(a[3:7], np.arange(3, 6))] = _quaternion_tangent(self.center[a[3:7]])
        Phi[a[7:13], 6:12] = np.eye(6)
        Phi[d[:2 * m], 12:12 + 2 * m] = np.eye(2 * m)
        Phi[self.others, 12 + 2 * m:] = np.eye(self.others.size)
        return Phi

    def projection(self) -> np.ndarray:
        """P (n, N): a left inverse of Phi that reads z_dot from x_dot (the quaternion's rate
        to the angular velocity 4 E^T, the norm direction and the saturated times dropped)."""
        m, a, d = self.m, self.aircraft, self.drives
        P = np.zeros((self.size, self.center.size))
        P[0:3, a[0:3]] = np.eye(3)
        P[np.ix_(np.arange(3, 6), a[3:7])] = 4.0 * _quaternion_tangent(self.center[a[3:7]]).T
        P[6:12, a[7:13]] = np.eye(6)
        P[12:12 + 2 * m, d[:2 * m]] = np.eye(2 * m)
        P[12 + 2 * m:, self.others] = np.eye(self.others.size)
        return P

    def point(self, z) -> np.ndarray:
        """x(z), exactly: the rotation as exp([theta]x) R*, the rest added."""
        z = np.asarray(z, float)
        m, a, d = self.m, self.aircraft, self.drives
        x = self.center.copy()
        x[a[0:3]] += z[0:3]
        theta = z[3:6]
        angle = float(np.linalg.norm(theta))
        q0 = self.center[a[3:7]]
        R0 = RotationMatrix(Quaternion(q0 / np.linalg.norm(q0)))
        if angle > 0.0:
            R0 = RotationMatrix(AngleAxis(angle, theta / angle)).multiply(R0)
        q = R0.ToQuaternion()
        x[a[3:7]] = [q.w(), q.x(), q.y(), q.z()]
        x[a[7:13]] += z[6:12]
        x[d[:2 * m]] += z[12:12 + 2 * m]
        x[self.others] += z[12 + 2 * m:]
        return x

    def recentered(self, z) -> "_Chart":
        return _Chart(self.point(z), self.aircraft, self.drives, self.others, self.m)


def _state_indices(diagram, context, leaf) -> np.ndarray:
    """Indices of ``leaf``'s continuous state within the diagram's continuous state vector."""
    n = context.num_continuous_states()
    probe = context.Clone()
    probe.SetContinuousState(np.arange(n, dtype=float))
    values = leaf.GetMyContextFromRoot(probe).get_continuous_state_vector().CopyToVector()
    return values.astype(int)


def _state_names(rig, others_names) -> tuple:
    names = list(POSE_NAMES) + list(_RATE_NAMES)
    names += [f"drive {w} angle" for w in rig.wire_names]
    names += [f"drive {w} rate" for w in rig.wire_names]
    return tuple(names + list(others_names))


def _coordinates(rig, num_others) -> list[tuple[str, list[int]]]:
    """The coordinates a mode is attributed to: (name, state indices of z)."""
    m = rig.num_wires
    coords = [(POSE_NAMES[k], [k, 6 + k]) for k in range(6)]
    coords += [(f"drive {w} angle", [12 + i, 12 + m + i]) for i, w in enumerate(rig.wire_names)]
    coords += [(f"controller state {k + 1}", [12 + 2 * m + k]) for k in range(num_others)]
    return coords


# ---------------------------------------------------------------------------
# The linearisation
# ---------------------------------------------------------------------------

def linearize_closed_loop(scenario: Scenario, pose=None, *, rig: Optional[Rig] = None
                          ) -> LinearizedLoop:
    """The scenario's continuous closed loop linearised at rest at ``pose`` (module docstring).

    Args:
        scenario: the Scenario (its rig, wind, tension criterion and controller are used; its
            trajectory only for the default pose).
        pose: (position [m], rotation) or None for the scenario's initial desired pose
            (:func:`rest_pose`).
        rig: overrides ``scenario.rig``.

    Raises:
        ValueError: faults (they switch the loop at a time: remove them), a sampled servo or
            turbulence (discrete state: the message names the fix),
            a pose without feasible tensions, a block that does not convert to AutoDiffXd, an
            input left unconnected, a saturated drive or a slack wire at the rest point.
        RuntimeError: no rest point found near the pose (Newton's method does not converge).
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"linearize_closed_loop needs a Scenario (cdpr_drake.load_scenario()), "
                        f"not a {type(scenario).__name__}")
    who = "linearize_closed_loop"
    _refuse_faults(scenario, who)
    if rig is None:
        rig = scenario.load_rig()
    p_d, R_d = rest_pose(scenario, rig, pose)
    motion = _motion_at_rest(p_d, R_d)
    tension = _rest_tensions(scenario, rig, motion)
    builder = DiagramBuilder()
    control_part = builder.AddNamedSystem("control", _rest_control(scenario, rig, motion,
                                                                   tension))
    rig_part = builder.AddNamedSystem("rig", build_rig(scenario, rig))
    connect_parts(builder, control_part, rig_part)
    for i in range(control_part.num_input_ports()):
        port = control_part.get_input_port(i)
        if not builder.IsConnectedOrExported(port):
            builder.ExportInput(port, f"control_{port.get_name()}")
    for i in range(rig_part.num_input_ports()):
        port = rig_part.get_input_port(i)
        if not builder.IsConnectedOrExported(port):
            builder.ExportInput(port, f"rig_{port.get_name()}")
    built = closed_loop(builder.Build(), scenario, rig)
    diagram = built.diagram
    context = diagram.CreateDefaultContext()
    _refuse_non_continuous(diagram, context, who)
    if diagram.num_input_ports():
        names = [diagram.get_input_port(i).get_name() for i in range(diagram.num_input_ports())]
        raise ValueError(f"{who}: the closed loop has unconnected inputs {names} (a block "
                         f"declares ports outside its slot's contract); give the block only "
                         f"contract inputs to linearise it")
    built.set_initial_conditions(context)
    try:
        ad = diagram.ToAutoDiffXd()
    except RuntimeError as e:
        raise ValueError(f"{who}: a block of the loop does not convert to AutoDiffXd ({e}); "
                         f"define it as a TemplateSystem over float and AutoDiffXd "
                         f"(cdpr_drake/systems/*.py show how)") from None
    ad_context = ad.CreateDefaultContext()
    ad_context.SetTimeStateAndParametersFrom(context)

    s = built.systems
    aircraft, drives = s["aircraft"], s["drives"]
    a_idx = _state_indices(diagram, context, aircraft)
    d_idx = _state_indices(diagram, context, drives)
    others, other_names = [], []
    for leaf in _leaf_systems(diagram):
        if leaf is aircraft or leaf is drives:
            continue
        idx = _state_indices(diagram, context, leaf)
        others += idx.tolist()
        other_names += [f"{leaf.get_name()} state {k + 1}" for k in range(idx.size)]
    m = rig.num_wires
    chart = _Chart(context.get_continuous_state_vector().CopyToVector(), a_idx, d_idx,
                   np.array(others, int), m)

    def jacobian(chart):
        x = chart.center
        context.SetContinuousState(x)
        ad_context.SetContinuousState(InitializeAutoDiff(x).ravel())
        f = ad.EvalTimeDerivatives(ad_context).CopyToVector()
        return np.array([v.value() for v in f]), ExtractGradient(f)

    for _ in range(_MAX_NEWTON_STEPS):
        f, J = jacobian(chart)
        P, Phi = chart.projection(), chart.tangent()
        step = np.linalg.solve(P @ J @ Phi, -P @ f)
        chart = chart.recentered(step)
        if np.max(np.abs(step)) <= EQUILIBRIUM_TOLERANCE:
            break
    else:
        raise RuntimeError(f"{who}: Newton's method found no rest point near p = "
                           f"{p_d.tolist()} m in {_MAX_NEWTON_STEPS} steps (last step "
                           f"{np.max(np.abs(step)):.3g}); the loop may be unstable or the "
                           f"wind too strong for the pose")
    f, J = jacobian(chart)
    P, Phi = chart.projection(), chart.tangent()
    A = P @ J @ Phi

    wire_tension = np.array(s["wires"].GetOutputPort("wire_tension").Eval(
        s["wires"].GetMyContextFromRoot(context)), float)
    control_context = s["control"].GetMyContextFromRoot(context)
    torque = np.array(s["control"].GetOutputPort("torque").Eval(control_context), float)
    _refuse_non_smooth(rig, wire_tension, torque, who)

    # The loop opened at the torques: K_full = d tau / dx through the whole diagram, and the
    # drives' d x_dot / d tau.
    ad_control = ad.GetSubsystemByName("control")
    tau_ad = ad_control.GetOutputPort("torque").Eval(ad_control.GetMyContextFromRoot(ad_context))
    servo_gain = ExtractGradient(tau_ad) @ Phi
    torque_B = P[:, d_idx] @ _input_jacobian(drives, context, "torque", torque)
    open_loop_A = A - torque_B @ servo_gain

    aero = aircraft.GetInputPort("aero_wrench").Eval(aircraft.GetMyContextFromRoot(context))
    B = P[:, a_idx] @ _input_jacobian(aircraft, context, "aero_wrench", aero)
    n = A.shape[0]
    C = np.zeros((6, n))
    C[:, :6] = np.eye(6)
    D = np.zeros((6, 6))

    eigenvalues, modes = _modes(A, _coordinates(rig, len(others)))
    x_eq = chart.center
    q = x_eq[a_idx[3:7]]
    return LinearizedLoop(
        A=A, B=B, C=C, D=D, state_names=_state_names(rig, other_names),
        input_names=_WRENCH_NAMES, output_names=POSE_NAMES, eigenvalues=eigenvalues,
        modes=modes, position=x_eq[a_idx[:3]].copy(),
        rotation=RotationMatrix(Quaternion(q / np.linalg.norm(q))).matrix(),
        desired_position=p_d, desired_rotation=R_d, desired_tension=tension,
        wire_tension=wire_tension, torque=torque, drive_angles=x_eq[d_idx[:m]].copy(),
        full_state=x_eq.copy(),
        open_loop_A=open_loop_A, torque_B=torque_B, servo_gain=servo_gain,
        servo_columns=(tuple(range(12, 12 + m)), tuple(range(12 + m, 12 + 2 * m))),
        controller_states=len(others), scenario=scenario, rig=rig, chart=chart)


def _input_jacobian(leaf, root_context, port_name, value) -> np.ndarray:
    """d x_dot / d u of one leaf block (its own state order) at its state in ``root_context``,
    with input ``port_name`` at ``value`` and the other inputs at their values in the root
    context."""
    ad = leaf.ToAutoDiffXd()
    ctx = ad.CreateDefaultContext()
    own = leaf.GetMyContextFromRoot(root_context)
    ctx.SetTimeStateAndParametersFrom(own)
    for i in range(leaf.num_input_ports()):
        port = leaf.get_input_port(i)
        if port.get_data_type() != PortDataType.kVectorValued:
            continue
        name = port.get_name()
        if name == port_name:
            u = InitializeAutoDiff(np.asarray(value, float)).ravel()
        else:
            u = np.array([AutoDiffXd(float(v)) for v in port.Eval(own)], dtype=object)
        ad.get_input_port(i).FixValue(ctx, u)
    f = ad.EvalTimeDerivatives(ctx).CopyToVector()
    gradient = ExtractGradient(f)
    if gradient.shape[1] == 0:      # no derivative reached the state rates
        gradient = np.zeros((f.size, np.size(value)))
    return gradient


def _refuse_non_smooth(rig, wire_tension, torque, who) -> None:
    slack = [rig.wire_names[i] for i in np.flatnonzero(wire_tension <= 0.0)]
    if slack:
        raise ValueError(f"{who}: wire(s) {slack} are slack at the rest point (tension 0); the "
                         f"loop is not differentiable there")
    outside = [f"{rig.wire_names[i]} ({torque[i]:.4g} N m)" for i in range(rig.num_wires)
               if not rig.tau_min[i] < torque[i] < rig.tau_max[i]]
    if outside:
        raise ValueError(f"{who}: the torque command of drive(s) {outside} is at or beyond "
                         f"its limit [{rig.tau_min[0]}, {rig.tau_max[0]}] N m at the rest "
                         f"point: saturated drives have no torque gain, so the loop is not "
                         f"the one the controller closes; choose another pose or load")


def _modes(A, coordinates):
    eigenvalues, V = np.linalg.eig(A)
    order = np.argsort(np.abs(eigenvalues), kind="stable")
    eigenvalues, V = eigenvalues[order], V[:, order]
    W = np.linalg.inv(V)                       # rows: left eigenvectors, W V = I
    participation = np.abs(V * W.T)            # (state, mode)
    modes = []
    for k, lam in enumerate(eigenvalues):
        if lam.imag < 0.0:
            continue
        per_coordinate = np.array([participation[idx, k].sum() for _, idx in coordinates])
        total = per_coordinate.sum()
        best = int(np.argmax(per_coordinate))
        wn = float(abs(lam))
        modes.append(Mode(eigenvalue=complex(lam), natural_frequency=wn,
                          frequency_hz=wn / (2.0 * np.pi),
                          damping_ratio=float(-lam.real / wn) if wn > 0 else float("nan"),
                          dominant=coordinates[best][0],
                          share=float(per_coordinate[best] / total) if total > 0 else 0.0))
    modes.sort(key=lambda mode: mode.natural_frequency)
    return eigenvalues, tuple(modes)
