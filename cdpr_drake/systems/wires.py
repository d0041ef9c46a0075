"""Elastic wires between the drives and the aircraft (the paper's Eq. 13-16).

Wire i (SI; geometry as in :mod:`cdpr_drake.model.kinematics`):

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

import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cdpr_drake.model import formulas
from cdpr_drake.model.kinematics import wire_geometry
from cdpr_drake.model.scalars import (
    SplitScratch, all_finite, dtype_of, float_values, formula_for, formula_inputs, value_of)
from cdpr_drake.systems.aircraft import AIRCRAFT_STATE_SIZE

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
    """Tensions [N] of elastic wires that only pull (:func:`cdpr_drake.model.formulas.wire_tension`,
    wire by wire): ``t = max(0, ea / l0 (l - l0) + damping (l_dot - l0_dot))`` where
    ``l > l0`` and ``t = 0`` where ``l <= l0`` (slack). Args are arrays of equal length:
    geometric lengths l [m], their rates [m/s], unstretched lengths l0 [m] (> 0), their rates
    [m/s], EA [N], damping [N s/m]; float or AutoDiffXd (object) entries."""
    dtype, (l, l_dot, l0, l0_dot) = formula_inputs(lengths, length_rates, unstretched_lengths,
                                                   unstretched_length_rates)
    ea, damping = np.asarray(ea, float), np.asarray(damping, float)
    out = np.empty(l.shape, dtype)
    for i in range(l.shape[0]):
        out[i] = formulas.wire_tension(l[i] - l0[i], l_dot[i] - l0_dot[i], l0[i], ea[i],
                                       damping[i])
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
    return np.array([formulas.unstretched_length(l[i], t[i], ea[i]) for i in range(l.size)])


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


def wire_constants(rig, unstretched_length_at_zero=None, damping=None) -> np.ndarray:
    """The (m, 10) wire constants of :func:`cdpr_drake.model.formulas.wire_forces`: attachment P_i
    (3), pulley B_i (3), EA, damping (default ``rig.damping``), r, l0_ref."""
    damping = rig.damping if damping is None else damping
    return np.ascontiguousarray(np.column_stack([
        np.array(rig.attachments, float), np.array(rig.pulleys, float),
        np.array(rig.ea, float), np.broadcast_to(np.asarray(damping, float), (rig.num_wires,)),
        np.array(rig.r, float), reference_lengths(rig, unstretched_length_at_zero)]))


@TemplateSystem.define("ElasticWires_", T_list=[float, AutoDiffXd], scope=sys.modules[__name__])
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
            - wire_broken (with fault_input)
            output_ports:
            - wire_tension
            - wire_wrench
            - wire_length
            - slack
            - wire_forces

        Inputs:
            aircraft_state (13): ``[p_WO, q_WB (w,x,y,z), v_WO, w_WB]`` (world).
            drive_state (2m): ``[theta (m) [rad], theta_dot (m) [rad/s]]``.
            wire_broken (m): declared with ``fault_input=True`` only (docs/model.md §13);
                where > 0.5 (read at its float value) the wire is broken: it is given an
                unstretched length beyond any reach (l0_ref = 1e9 m), so the unchanged
                tension law makes it slack: no tension, no term in J t.
        Outputs:
            wire_tension (m): t [N], >= 0.
            wire_wrench (6): ``J t`` = [force (N); moment about O' (N m)], world.
            wire_length (m): geometric lengths l [m] (depends on the aircraft
                state only); NaN for a non-finite state.
            slack (m): 1.0 where ``l <= l0`` (the wire carries no tension; a broken wire
                too), else 0.0.
            wire_forces (3m + 6): ``[wire_tension, wire_wrench, slack, wire_length]`` in one
                vector (one evaluation of the formula for the four; the rig splits it with a
                Demultiplexer). Its lengths are those of ``wire_length`` without its check: 0
                for an attachment on its pulley (that wire is slack).

        The block is memoryless: every output has direct feedthrough
        (wire_length from ``aircraft_state`` only, the others from both
        inputs). A diagram closing the loop through AircraftPlant and
        DriveUnits has no algebraic loop because those have no feedthrough.
        Each output evaluates its formula (:func:`cdpr_drake.model.formulas.wire_forces`,
        :func:`~cdpr_drake.model.formulas.wire_lengths`) on the inputs it depends on: for float
        that costs ~1 us, less than a shared cache entry's bookkeeping.

        Constructor: ``ElasticWires(rig, unstretched_length_at_zero=None,
        fault_input=False)``; l0_ref (m,) [m] defaults to the wire lengths at the home pose.
        Uses ``rig.ea``, ``rig.damping`` and ``rig.r``.

        Raises (while evaluating): RuntimeError if a reel angle makes an
        unstretched length <= 0; ``wire_length`` also if an attachment point lies on its
        pulley (the tension outputs then treat that wire as slack).
        """

        def _construct(self, rig, unstretched_length_at_zero=None, fault_input=False,
                       converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._dtype = dtype_of(T)
            if not hasattr(rig, "num_wires"):
                raise TypeError("ElasticWires: rig has no attribute 'num_wires'; pass the Rig "
                                "from cdpr_drake.load_rig()")
            self._rig = rig
            m = self._m = rig.num_wires
            self._wires = wire_constants(rig, unstretched_length_at_zero)
            self._l0_ref = self._wires[:, 9].copy()
            self._r = self._wires[:, 8].copy()
            self._forces = formula_for(T, formulas.wire_forces)
            self._lengths = formula_for(T, formulas.wire_lengths)
            self._scratch = SplitScratch(T, (m, 6, m, m))

            self._aircraft = self.DeclareVectorInputPort("aircraft_state", AIRCRAFT_STATE_SIZE)
            self._drive = self.DeclareVectorInputPort("drive_state", 2 * m)
            inputs = {self._aircraft.ticket(), self._drive.ticket()}
            self._broken = None
            self._broken_wires = {}  # broken flags (bytes) -> the wire constants with them
            if fault_input:
                self._broken = self.DeclareVectorInputPort("wire_broken", m)
                inputs.add(self._broken.ticket())
            self.DeclareVectorOutputPort("wire_tension", m, self._calc_tension,
                                         prerequisites_of_calc=inputs)
            self.DeclareVectorOutputPort("wire_wrench", 6, self._calc_wrench,
                                         prerequisites_of_calc=inputs)
            self.DeclareVectorOutputPort("wire_length", m, self._calc_length,
                                         prerequisites_of_calc={self._aircraft.ticket()})
            self.DeclareVectorOutputPort("slack", m, self._calc_slack,
                                         prerequisites_of_calc=inputs)
            # The three at once, for a diagram that splits them with a Demultiplexer: one
            # Python callback per evaluation instead of one per output.
            self.DeclareVectorOutputPort("wire_forces", 3 * m + 6, self._calc_forces,
                                         prerequisites_of_calc=inputs)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._rig, other._l0_ref, other._broken is not None,
                            converter=converter)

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

        def _wire_forces(self, context):
            """This thread's scratch buffer holding ``[tensions, wrench, slack, lengths]`` at
            the context's inputs (``wire_forces``' layout; ``.parts`` are the four)."""
            drive = self._drive.Eval(context)
            scratch = self._scratch
            t, wrench, slack, lengths = scratch.parts
            bad = self._forces(self._aircraft.Eval(context), drive,
                               self._wires if self._broken is None else self._constants(context),
                               t, wrench, slack, lengths)
            if bad >= 0:
                raise RuntimeError(
                    f"ElasticWires: wire {self._rig.wire_names[bad]} has unstretched length "
                    f"l0 = {self._l0_ref[bad] - self._r[bad] * value_of(drive[bad]):.6g} m <= 0 "
                    f"at theta = {value_of(drive[bad]):.6g} rad (l0_ref = {self._l0_ref[bad]:.6g} "
                    f"m, r = {self._r[bad]:.6g} m/rad): the reel has wound in more wire than "
                    f"exists; check the drive command")
            return scratch

        def _constants(self, context):
            """The wire constants, with l0_ref = BROKEN_WIRE_LENGTH for the broken wires."""
            if self._broken is None:
                return self._wires
            broken = float_values(self._broken.Eval(context)) > 0.5
            if not broken.any():
                return self._wires
            key = broken.tobytes()
            wires = self._broken_wires.get(key)
            if wires is None:
                wires = self._wires.copy()
                wires[broken, 9] = BROKEN_WIRE_LENGTH
                self._broken_wires[key] = wires
            return wires

        def _calc_tension(self, context, output):
            output.SetFromVector(self._wire_forces(context).parts[0])

        def _calc_wrench(self, context, output):
            output.SetFromVector(self._wire_forces(context).parts[1])

        def _calc_slack(self, context, output):
            output.SetFromVector(self._wire_forces(context).parts[2])

        def _calc_forces(self, context, output):
            output.SetFromVector(self._wire_forces(context).whole)

        def _calc_length(self, context, output):
            x = self._aircraft.Eval(context)
            lengths = np.empty(self._m, self._dtype)
            bad = self._lengths(x, self._wires, lengths)
            if bad >= 0 and all_finite(x):
                raise RuntimeError(f"ElasticWires: wire {self._rig.wire_names[bad]} has zero "
                                   f"length at aircraft state {list(map(value_of, x))}: its "
                                   f"attachment point is on its pulley")
            output.SetFromVector(lengths)

    return Impl


#: The unstretched length [m] a broken wire is given: no pose reaches it, so the wire is slack.
BROKEN_WIRE_LENGTH = 1e9


ElasticWires = ElasticWires_[None]
"""The float instantiation of :data:`ElasticWires_`."""
