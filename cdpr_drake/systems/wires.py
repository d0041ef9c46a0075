"""Elastic wires between the drives and the aircraft (the paper's Eq. 13-16).

Wire i (SI; geometry as in :mod:`cdpr_drake.kinematics`):

* geometric length ``l_i = |B_i - p - R P_i|`` and rate ``l_dot = -J^T V``,
  ``V = [v_WO; w_WB]`` (world);
* unstretched length ``l0_i = l0_ref_i - r_i theta_i`` (theta grows when the
  wire is reeled in), rate ``l0_dot_i = -r_i theta_dot_i``; ``l0_ref``
  (``unstretched_length_at_zero``) defaults to the wire lengths at the rig's
  home pose, i.e. the wires are just taut at home with theta = 0;
* tension (a wire only pulls)::

      t_i = max(0, EA_i / l0_i (l_i - l0_i) + d_i (l_dot_i + r_i theta_dot_i))   if l_i > l0_i
      t_i = 0                                                                   otherwise

  ``d_i`` = ``rig.damping`` [N s/m] acts on the stretch rate and only while the
  wire is stretched; the total is clipped at zero so damping never pushes;
* the wires' wrench on the aircraft about O', world frame, is ``J t``
  (force, then moment), ``J = [u_i; r_i x u_i]``.

Eq. 16 inverted: a wire that must carry tension t at geometric length l has
``l0 = l EA / (EA + t)`` (:func:`unstretched_lengths_for`), so the reel angle
that produces it is ``theta = (l0_ref - l0) / r`` (:func:`reel_angles_for`).
"""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem_, ValueProducer
from pydrake.systems.scalar_conversion import TemplateSystem

from cdpr_drake import kernels
from cdpr_drake.kinematics import wire_geometry
from cdpr_drake.systems.aircraft import AIRCRAFT_STATE_SIZE, rotation_from_quaternion

__all__ = [
    "ElasticWires",
    "ElasticWires_",
    "wire_tension_law",
    "home_wire_lengths",
    "reference_lengths",
    "unstretched_lengths_for",
    "reel_angles_for",
]


def wire_tension_law(lengths, length_rates, unstretched_lengths, unstretched_length_rates,
                     ea, damping):
    """Tensions [N] of elastic wires that only pull (element-wise).

    ``t = max(0, ea / l0 (l - l0) + damping (l_dot - l0_dot))`` where
    ``l > l0`` and ``t = 0`` where ``l <= l0`` (slack). Args are arrays of equal
    length: geometric lengths l [m], their rates [m/s], unstretched lengths
    l0 [m] (> 0), their rates [m/s], EA [N], damping [N s/m]. Float arrays are
    vectorised; AutoDiffXd (object) arrays are handled entry by entry, so the
    result carries derivatives.
    """
    l = np.asarray(lengths)
    l_dot = np.asarray(length_rates)
    l0 = np.asarray(unstretched_lengths)
    l0_dot = np.asarray(unstretched_length_rates)
    ea = np.asarray(ea, float)
    damping = np.asarray(damping, float)
    if object not in (l.dtype, l_dot.dtype, l0.dtype, l0_dot.dtype):
        stretch = l - l0
        t = ea / l0 * stretch + damping * (l_dot - l0_dot)
        return np.where(stretch > 0.0, np.maximum(t, 0.0), 0.0)
    out = np.empty(l.shape, dtype=object)
    for i in range(l.shape[0]):
        stretch = l[i] - l0[i]
        zero = 0.0 * stretch
        if stretch > 0.0:
            t = ea[i] / l0[i] * stretch + damping[i] * (l_dot[i] - l0_dot[i])
            out[i] = t if t > 0.0 else zero
        else:
            out[i] = zero
    return out


def home_wire_lengths(rig) -> np.ndarray:
    """Geometric wire lengths [m] at the rig's home pose (the default ``l0_ref``)."""
    return wire_geometry(rig, rig.home_position, rig.home_rotation()).lengths


def unstretched_lengths_for(rig, lengths, tensions):
    """Unstretched lengths ``l0 = l EA / (EA + t)`` [m] that give tensions t [N]
    at geometric lengths l [m] (Eq. 16; float or AutoDiffXd arrays)."""
    l = np.asarray(lengths)
    t = np.asarray(tensions)
    _check_per_wire(rig, l, "lengths", "m")
    _check_per_wire(rig, t, "tensions", "N")
    ea = np.asarray(rig.ea, float)
    return l * ea / (ea + t)


def reel_angles_for(rig, lengths, tensions, unstretched_length_at_zero=None):
    """Motor angles ``theta = (l0_ref - l0) / r`` [rad] that make the wires
    carry tensions t [N] at geometric lengths l [m] (Eq. 13 with Eq. 16).

    ``unstretched_length_at_zero`` is ``l0_ref`` [m], default
    :func:`home_wire_lengths`; use the same value the ElasticWires block has.
    """
    l0_ref = reference_lengths(rig, unstretched_length_at_zero)
    l0 = unstretched_lengths_for(rig, lengths, tensions)
    return (l0_ref - l0) / np.asarray(rig.r, float)


def _check_per_wire(rig, arr, name, unit):
    if arr.shape != (rig.num_wires,):
        raise ValueError(f"{name} has shape {arr.shape}; pass one value per wire "
                         f"({rig.num_wires}) in {unit}")


def reference_lengths(rig, unstretched_length_at_zero=None):
    """l0_ref [m]: the given unstretched lengths at theta = 0, validated, or the home-pose
    lengths for None (shared by ElasticWires and JointSpaceReference)."""
    if unstretched_length_at_zero is None:
        return home_wire_lengths(rig)
    l0_ref = np.array(unstretched_length_at_zero, float).ravel()
    if l0_ref.shape != (rig.num_wires,) or not np.all(np.isfinite(l0_ref)) or np.any(l0_ref <= 0):
        raise ValueError(f"unstretched_length_at_zero is {unstretched_length_at_zero!r}; pass "
                         f"{rig.num_wires} finite lengths > 0 [m] (the unstretched wire lengths "
                         f"at theta = 0) or None for the lengths at the home pose")
    return l0_ref


_ZERO6 = np.zeros(6)


class _Geometry:
    """Cache value: wire geometry and length rates at the current aircraft state."""

    __slots__ = ("J", "lengths", "length_rates")

    def __init__(self, J=None, lengths=None, length_rates=None):
        self.J = J
        self.lengths = lengths
        self.length_rates = length_rates


class _Tensions:
    """Cache value: tensions, wrench and slack flags at the current inputs."""

    __slots__ = ("tensions", "wrench", "slack")

    def __init__(self, tensions=None, wrench=None, slack=None):
        self.tensions = tensions
        self.wrench = wrench
        self.slack = slack


@TemplateSystem.define("ElasticWires_", T_list=[float, AutoDiffXd])
def ElasticWires_(T):
    """Template over the scalar type (float, AutoDiffXd); use :data:`ElasticWires`."""

    class Impl(LeafSystem_[T]):
        """The m elastic wires: memoryless map (aircraft state, drive state) ->
        tensions and wrench.

        .. pydrake_system::

            name: ElasticWires
            input_ports:
            - aircraft_state
            - drive_state
            output_ports:
            - wire_tension
            - wire_wrench
            - wire_length
            - slack

        Inputs:
            aircraft_state (13): ``[p_WO, q_WB (w,x,y,z), v_WO, w_WB]`` (world).
            drive_state (2m): ``[theta (m) [rad], theta_dot (m) [rad/s]]``.
        Outputs:
            wire_tension (m): t [N], >= 0.
            wire_wrench (6): ``J t`` = [force (N); moment about O' (N m)], world.
            wire_length (m): geometric lengths l [m] (depends on the aircraft
                state only).
            slack (m): 1.0 where ``l <= l0`` (the wire carries no tension), else 0.0.

        The block is memoryless: every output has direct feedthrough
        (wire_length from ``aircraft_state`` only, the others from both
        inputs). A diagram closing the loop through AircraftPlant and
        DriveUnits has no algebraic loop because those have no feedthrough.

        Float: each output runs the compiled kernel (:mod:`cdpr_drake.kernels`) on the
        inputs it depends on; the two outputs on the derivative path (wire_tension,
        wire_wrench) cost ~1 us of kernel each, less than a shared cache entry's
        bookkeeping. AutoDiffXd: two cache entries do the work once per context, the
        tensions, wrench and slack flags (prerequisites ``aircraft_state`` and
        ``drive_state``) and the geometry (J, l, l_dot; ``aircraft_state``) for
        ``wire_length``.

        Constructor: ``ElasticWires(rig, unstretched_length_at_zero=None)``;
        l0_ref (m,) [m] defaults to the wire lengths at the home pose.
        Uses ``rig.ea``, ``rig.damping`` and ``rig.r``.

        Raises (while evaluating): RuntimeError if a reel angle makes an
        unstretched length <= 0.
        """

        def _construct(self, rig, unstretched_length_at_zero=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            if not hasattr(rig, "num_wires"):
                raise TypeError("ElasticWires: rig has no attribute 'num_wires'; pass the Rig "
                                "from cdpr_drake.load_rig()")
            self._rig = rig
            m = self._m = rig.num_wires
            self._l0_ref = reference_lengths(rig, unstretched_length_at_zero)
            self._ea = np.array(rig.ea, float)
            self._damping = np.array(rig.damping, float)
            self._r = np.array(rig.r, float)
            self._pulleys_T = np.array(rig.pulleys, float).T.copy()          # (3, m)
            self._attachments_T = np.array(rig.attachments, float).T.copy()  # (3, m)
            # Constants of the float kernels (kernels.WIRE_CONSTANT_COLUMNS).
            self._wire_consts = np.ascontiguousarray(np.column_stack([
                np.array(rig.attachments, float), np.array(rig.pulleys, float),
                self._ea, self._damping, self._r, self._l0_ref]))

            self._aircraft = self.DeclareVectorInputPort("aircraft_state", AIRCRAFT_STATE_SIZE)
            self._drive = self.DeclareVectorInputPort("drive_state", 2 * m)

            # The float outputs call the compiled kernel directly (~1 us, cheaper than a cache
            # entry's bookkeeping); the other scalar types share two cache entries.
            self._geometry_entry = self._tension_entry = None
            if T is not float:
                self._geometry_entry = self.DeclareCacheEntry(
                    "wire geometry (J, l, l_dot)",
                    ValueProducer(allocate=lambda: AbstractValue.Make(_Geometry()),
                                  calc=self._calc_geometry),
                    prerequisites_of_calc={self._aircraft.ticket()})
                self._tension_entry = self.DeclareCacheEntry(
                    "wire tensions, wrench and slack flags",
                    ValueProducer(allocate=lambda: AbstractValue.Make(_Tensions()),
                                  calc=self._calc_tensions),
                    prerequisites_of_calc={self._aircraft.ticket(), self._drive.ticket()})

            inputs = {self._aircraft.ticket(), self._drive.ticket()}
            geometry = {self._aircraft.ticket()}
            self.DeclareVectorOutputPort("wire_tension", m, self._calc_tension_output,
                                         prerequisites_of_calc=inputs)
            self.DeclareVectorOutputPort("wire_wrench", 6, self._calc_wrench_output,
                                         prerequisites_of_calc=inputs)
            self.DeclareVectorOutputPort("wire_length", m, self._calc_length_output,
                                         prerequisites_of_calc=geometry)
            self.DeclareVectorOutputPort("slack", m, self._calc_slack_output,
                                         prerequisites_of_calc=inputs)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._rig, other._l0_ref, converter=converter)

        @property
        def rig(self):
            return self._rig

        @property
        def unstretched_length_at_zero(self) -> np.ndarray:
            """l0_ref (m,) [m], the unstretched lengths at theta = 0 (a copy)."""
            return self._l0_ref.copy()

        def unstretched_lengths(self, theta):
            """``l0 = l0_ref - r theta`` [m] for motor angles theta [rad]."""
            return self._l0_ref - self._r * np.asarray(theta)

        # -- cache entries ---------------------------------------------------

        def _calc_geometry(self, context, value):
            # A fresh object each time: a cloned context must never share it.
            value.set_value(self._geometry(self._aircraft.Eval(context)))

        def _geometry(self, x) -> "_Geometry":
            """J, l and l_dot of the aircraft state x (13) (object arrays; the float
            instantiation uses :meth:`_geometry_float`)."""
            R = rotation_from_quaternion(x[3:7])
            # kinematics.wire_geometry's formulas in a (3, m) layout with the cross
            # products written out (np.cross dominates the cost on 3-vectors).
            r = R @ self._attachments_T                      # r_i = R P_i
            L = self._pulleys_T - x[0:3].reshape(3, 1) - r   # attachment -> pulley
            lengths = np.sqrt((L * L).sum(axis=0))
            u = L / lengths
            J = np.empty((6, self._m), dtype=u.dtype)
            J[0:3] = u
            J[3] = r[1] * u[2] - r[2] * u[1]
            J[4] = r[2] * u[0] - r[0] * u[2]
            J[5] = r[0] * u[1] - r[1] * u[0]
            length_rates = -(x[7:10] @ u + x[10:13] @ J[3:6])   # l_dot = -J^T V
            return _Geometry(J, lengths, length_rates)

        def _geometry_float(self, x):
            # The float case of _geometry: the kinematics kernel (kernels.wire_kinematics) at
            # the state's pose and twist; returns (J, l, l_dot).
            R = np.empty((3, 3))
            kernels.rotation_matrix(x[3:7], R)
            buf = np.empty((15, self._m))
            if kernels.wire_kinematics(x[0:3], R, x[7:13], _ZERO6, self._rig.attachments,
                                       self._rig.pulleys, buf) >= 0:
                if kernels.all_finite(x):
                    raise RuntimeError(f"ElasticWires: a wire has zero length at aircraft "
                                       f"state {x.tolist()}: its attachment point is on its "
                                       f"pulley")
                buf[:] = np.nan   # a non-finite state (e.g. a diverged run): NaN geometry
            return buf[7:13], buf[6], buf[13]

        def _calc_tensions(self, context, value):
            # AutoDiffXd: depends on both inputs directly (not on the geometry entry, which
            # only wire_length uses): one cache entry per derivative evaluation.
            x = self._aircraft.Eval(context)
            d = self._drive.Eval(context)
            m = self._m
            theta, theta_dot = d[:m], d[m:]
            l0 = self._l0_ref - self._r * theta
            if not all(z > 0.0 for z in l0):
                self._raise_bad_unstretched_length(l0, theta)
            geo = self._geometry(x)
            l = geo.lengths
            t = wire_tension_law(l, geo.length_rates, l0, -self._r * theta_dot,
                                 self._ea, self._damping)
            slack = np.array([0.0 if l_i > l0_i else 1.0 for l_i, l0_i in zip(l, l0)])
            value.set_value(_Tensions(t, geo.J @ t, slack))

        def _tensions_float(self, x, d):
            # The float counterpart of _calc_tensions: kernels.wire_forces, the same formulas on
            # scalars (J not formed; l_dot_i = -u_i . (v + w x r_i), J t = [sum f_i;
            # sum r_i x f_i]). Returns (tensions, wrench, slack).
            m = self._m
            t, wrench, slack = np.empty(m), np.empty(6), np.empty(m)
            if kernels.wire_forces(x, d, self._wire_consts, t, wrench, slack) >= 0:
                self._raise_bad_unstretched_length(self._l0_ref - self._r * d[:m], d[:m])
            return t, wrench, slack

        def _raise_bad_unstretched_length(self, l0, theta):
            i = next(i for i, l0_i in enumerate(l0) if not l0_i > 0.0)
            raise RuntimeError(
                f"ElasticWires: wire {self._rig.wire_names[i]} has unstretched length "
                f"l0 = {_value(l0[i]):.6g} m <= 0 at theta = {_value(theta[i]):.6g} rad "
                f"(l0_ref = {self._l0_ref[i]:.6g} m, r = {self._r[i]:.6g} m/rad): the reel "
                f"has wound in more wire than exists; check the drive command")

        # -- outputs ---------------------------------------------------------

        def _calc_tension_output(self, context, output):
            if T is float:
                output.SetFromVector(self._float_forces(context)[0])
                return
            output.SetFromVector(self._tension_entry.Eval(context).tensions)

        def _calc_wrench_output(self, context, output):
            if T is float:
                output.SetFromVector(self._float_forces(context)[1])
                return
            output.SetFromVector(self._tension_entry.Eval(context).wrench)

        def _float_forces(self, context):
            # The two outputs on the derivative path each run the kernel (~1 us) rather
            # than share a cache entry (~3 us of framework).
            return self._tensions_float(self._aircraft.Eval(context), self._drive.Eval(context))

        def _calc_length_output(self, context, output):
            if T is float:
                output.SetFromVector(self._geometry_float(self._aircraft.Eval(context))[1])
                return
            output.SetFromVector(self._geometry_entry.Eval(context).lengths)

        def _calc_slack_output(self, context, output):
            if T is float:
                output.SetFromVector(self._float_forces(context)[2])
                return
            slack = self._tension_entry.Eval(context).slack
            if T is AutoDiffXd:
                slack = np.array([AutoDiffXd(s) for s in slack], dtype=object)
            output.SetFromVector(slack)

    return Impl


def _value(x) -> float:
    return float(x.value()) if hasattr(x, "value") else float(x)


ElasticWires = ElasticWires_[None]
"""The float instantiation of :data:`ElasticWires_`."""
