"""The discrete tension block: Eq. 19-21 at a fixed rate (100 Hz by default).

At each sample it reads the desired motion, forms

* the wire geometry and a null-space basis N aligned with the previous sample's
  (so lambda keeps its meaning, docs/model.md §8.5),
* the feed-forward external wrench of Eq. 19, F = W_g - (M A + N(V) V) (plus the
  wind estimate when ``include_wind_estimate``; docs/model.md §9.3),
* the bounds eta <= T <= phi of Eq. 20, shrunk by ``bound_margin`` on both sides, with theta_dot_d = -l_dot_d / r and
  theta_ddot_d = -l_ddot_d / r (rigid-wire rates; the elastic correction is of
  relative size T/EA < 1.3 %),

and solves the configured criterion with the :mod:`cdpr_drake.model.tension` library.
The result is held in discrete state, so ``desired_tension`` has no direct
feedthrough and the block breaks no loop.

Infeasible samples follow ``infeasible_policy``: "keep_nearest" (the
least-violating tensions clipped into [eta, phi]), "hold_previous", or "fail"
(raise, naming the time). Every infeasible sample is counted in ``tension_status``.

With ``fault_aware`` the block reads the rig's ``wire_broken`` flags and, once a wire has
been seen broken for ``fault_detection_delay`` seconds, distributes the tensions over the
remaining wires (:class:`cdpr_drake.model.tension.fault_tolerant.FaultTolerantTensions`,
docs/model.md §13): the criterion with the full bounds where it can, else with a relaxed
minimum tension (the largest any balancing distribution has), else "no distribution exists"
(only then does ``infeasible_policy: fail`` stop the run). Samples below the full bounds
count as infeasible. The detector is idealised: the flags come from the fault model itself.

The solver object (a MathematicalProgram built once and updated in place) and the
problem's arrays (:class:`~cdpr_drake.model.tension.problem.TensionProblemBuffers`, formed in
one compiled call), one set of each per thread that samples the block, are scratch storage,
not state: every coefficient is rewritten from the context at each solve, so outputs are
functions of the context alone. A criterion that is not one of the library's (a subclass of
theirs too) is given new arrays at each sample.
"""

import copy
import math
import sys
import threading
from dataclasses import dataclass

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cdpr_drake.model import numerics
from cdpr_drake.model.registry import BlockConfig, BlockError, build_block, slot_field
from cdpr_drake.model.dynamics import inertia_constants
from cdpr_drake.model.scalars import Scratch, float_values, state_values_reader, value_of
from cdpr_drake.systems.reference import MOTION_SIZE
from cdpr_drake.model.tension.criteria import LIBRARY_SOLVERS, StiffnessCriterion
from cdpr_drake.model.tension.fault_tolerant import FaultTolerantTensions
from cdpr_drake.model.tension.problem import TensionProblemBuffers

__all__ = ["TensionOptimizer", "TensionOptimizer_", "TensionOptimizerConfig",
           "INFEASIBLE_POLICIES", "STATUS_FIELDS", "FAULT_STATUS_FIELDS",
           "validate_tension_config"]

STATUS_FIELDS = ("feasible", "infeasible_count", "violation", "objective")
#: The ``fault_status`` output of a fault-aware block.
FAULT_STATUS_FIELDS = ("failed_wires", "min_tension", "distribution_exists")
INFEASIBLE_POLICIES = ("keep_nearest", "hold_previous", "fail")


@dataclass
class TensionOptimizerConfig:
    """The discrete tension block. ``period`` [s] (100 Hz in the paper).

    criterion: the tension criterion, a config registered for the ``criterion`` slot
    (:mod:`cdpr_drake.model.tension.criteria`, or a user's).
    infeasible_policy: what a step with no feasible lambda does — "keep_nearest"
    (default: use the least-violating tensions, clipped to [t_min, t_max], and count
    the event), "hold_previous" (keep the last feasible tensions), or "fail" (stop
    the simulation with an error naming the time).
    bound_margin: shrink the bounds of Eq. 20 by this much on both sides [N], so that
    disturbances the feed-forward does not know (the wind) keep the *actual* tensions
    inside [t_min, t_max] (the paper scenario's 15 N is the default).
    include_wind_estimate: add the wind block's current output (its wrench on the model at
    the actual state, as a measured-load estimate would be) to the
    feed-forward of Eq. 19 (docs/model.md §9.3; off in the paper).
    fault_aware: read the rig's ``wire_broken`` flags and redistribute over the remaining
    wires once a wire is known broken (docs/model.md §13).
    fault_detection_delay: how long a wire must have been seen broken before the block
    acts on it [s] (counted from the first tension sample that sees it; a detector on the
    wire's tension sensor would need a few samples).
    fault_min_tension_floor: the lowest relaxed minimum tension still called a
    distribution [N] (0: every remaining wire at least just taut).
    """

    period: float = 0.01
    criterion: BlockConfig = slot_field("criterion", StiffnessCriterion)
    infeasible_policy: str = "keep_nearest"
    include_wind_estimate: bool = False
    bound_margin: float = 15.0
    fault_aware: bool = False
    fault_detection_delay: float = 0.02
    fault_min_tension_floor: float = 0.0


def validate_tension_config(config: TensionOptimizerConfig) -> None:
    """The fault-awareness switch (ValueError naming the field); the numeric fields' ranges
    are :mod:`cdpr_drake.model.bounds`'."""
    if not isinstance(config.fault_aware, bool):
        raise ValueError(f"fault_aware is {config.fault_aware!r}; give true or false")


class _ThreadSolvers(threading.local):
    """What the tension block solves a sample with, one set per thread: the criterion's solver
    (``.solver``, a MathematicalProgram updated in place for the library's), the problem's
    buffers (``.problem``) and, fault-aware, the redistribution (``.fault_tolerant``). A block
    evaluated from several threads on different contexts solves each sample with its own."""

    def __init__(self, rig, config, inertia):
        self.solver = build_block("criterion", config.criterion, rig)
        self.problem = TensionProblemBuffers(rig, config.bound_margin, inertia)
        self.fault_tolerant = (FaultTolerantTensions(rig, config.criterion,
                                                     floor=config.fault_min_tension_floor)
                               if config.fault_aware else None)


@TemplateSystem.define("TensionOptimizer_", T_list=[float, AutoDiffXd],
                       scope=sys.modules[__name__])
def TensionOptimizer_(T):
    """Template over the scalar type; use :data:`TensionOptimizer` (float)."""
    read_state = state_values_reader(T)
    time_value = float if T is float else value_of

    class Impl(LeafSystem_[T]):
        """Desired wire tensions from the desired motion (Eq. 18-21), sampled and held.

        .. pydrake_system::

            name: TensionOptimizer
            input_ports:
            - desired_motion
            - wind_estimate
            - wire_broken (with fault_aware)
            output_ports:
            - desired_tension
            - tension_status
            - fault_status (with fault_aware)

        ``desired_motion`` (19) is [p, quaternion wxyz, V, A] in world (see reference.py);
        ``wind_estimate`` (6, present only with ``include_wind_estimate``) an aerodynamic
        wrench about O' in world; ``desired_tension``
        (m) N; ``tension_status`` (4 + m - 6): [feasible (1/0), infeasible samples so far,
        bound violation of the last sample N, objective of the last sample, lambda].
        With ``fault_aware``: ``wire_broken`` (m), the rig's broken-wire flags (an
        unconnected port means none); ``fault_status`` (3) :data:`FAULT_STATUS_FIELDS`:
        the number of wires known failed, the lower tension bound used [N] (relaxed when the
        full one is infeasible), 1.0 when a distribution exists. While wires are known
        failed, their desired tension is 0, lambda holds the remaining wires' coordinates
        (padded with 0) and the objective is 0 where the bounds were relaxed.

        Discrete state groups, in order: 0 tensions (m), 1 null-space basis N (m (m - 6),
        row-major), 2 status (as the output), 3 time of the last sample [s] (NaN before
        the first; a re-solve at the same instant is not counted twice as infeasible);
        with ``fault_aware`` also 4 the time each wire was first seen broken [s] (NaN:
        not seen) and 5 the fault status (as the output).

        The optimisation is on float values: the AutoDiffXd instantiation solves at the
        inputs' values and holds the result with zero derivatives (the distribution is
        piecewise constant between samples, and a vertex solution has no useful gradient).
        """

        def _construct(self, rig, config: TensionOptimizerConfig = None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            config = TensionOptimizerConfig() if config is None else config
            if not config.period > 0:
                raise ValueError(f"TensionOptimizerConfig.period is {config.period}; give a "
                                 f"positive sampling period [s] (the paper: 0.01)")
            if config.infeasible_policy not in INFEASIBLE_POLICIES:
                raise ValueError(f"infeasible_policy is {config.infeasible_policy!r}; use "
                                 f"keep_nearest, hold_previous or fail")
            validate_tension_config(config)
            self._rig = rig
            self._config = copy.deepcopy(config)
            self._inertia = inertia_constants(rig)
            self._solvers = _ThreadSolvers(rig, self._config, self._inertia)
            # The library's criteria solve the problem formed in place (its particular
            # solution reused); any other, a subclass of theirs too, is given new arrays at
            # each sample, which it may keep.
            self._trusted_solver = type(self._solvers.solver) in LIBRARY_SOLVERS
            m, k = rig.num_wires, rig.num_redundant
            self._m, self._k = m, k
            self._motion = self.DeclareVectorInputPort("desired_motion", MOTION_SIZE)
            self._wind = (self.DeclareVectorInputPort("wind_estimate", 6)
                          if config.include_wind_estimate else None)
            self._tension_state = self.DeclareDiscreteState(m)
            self._basis_state = self.DeclareDiscreteState(m * k)
            self._status_state = self.DeclareDiscreteState(len(STATUS_FIELDS) + k)
            # Time of the last sample (NaN before the first): a repeated solve at the same
            # instant (initialization event, initialize_state(), the periodic event at t = 0) is
            # not counted again as an infeasible sample.
            self._sample_time_state = self.DeclareDiscreteState(np.array([np.nan]))
            self._scratch = Scratch(float, len(STATUS_FIELDS) + k, 1)
            self._broken = None
            if config.fault_aware:
                self._broken = self.DeclareVectorInputPort("wire_broken", m)
                self._seen_state = self.DeclareDiscreteState(np.full(m, np.nan))
                self._fault_state = self.DeclareDiscreteState(
                    np.array([0.0, 0.0, 1.0]))
            self.DeclareInitializationDiscreteUpdateEvent(self._update)
            self.DeclarePeriodicDiscreteUpdateEvent(config.period, 0.0, self._update)
            self.DeclareStateOutputPort("desired_tension", self._tension_state)
            self.DeclareStateOutputPort("tension_status", self._status_state)
            if config.fault_aware:
                self.DeclareStateOutputPort("fault_status", self._fault_state)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._rig, other._config, converter=converter)

        @property
        def config(self) -> TensionOptimizerConfig:
            """A copy of the configuration (the block's own cannot be changed under it)."""
            return copy.deepcopy(self._config)

        def initialize_state(self, context) -> None:
            """Solve at the context's time and store the result (what Initialize() also
            does)."""
            self._update(context, context.get_mutable_discrete_state())

        def _update(self, context, discrete_state):
            rig, m, k = self._rig, self._m, self._k
            time = time_value(context.get_time())
            # Float: read-only views of the context's values (not copies), read before any
            # write (discrete_state can be the context's own, in initialize_state).
            states = context.get_discrete_state()
            last_time = read_state(states, self._sample_time_state)[0]
            have_previous = not math.isnan(last_time)   # NaN until the first sample is stored
            prev_T = read_state(states, self._tension_state)
            status = read_state(states, self._status_state)

            motion = float_values(self._motion.Eval(context))
            if not numerics.all_finite(motion):
                raise ValueError(f"TensionOptimizer: the desired motion at t = {time:.6g} s has "
                                 f"a non-finite entry {motion.tolist()}; check the trajectory "
                                 f"(desired_motion = [p, quaternion, V, A])")
            wind = None if self._wind is None else float_values(self._wind.Eval(context))
            prev_N = read_state(states, self._basis_state).reshape(m, k) if have_previous else None
            solvers = self._solvers
            buffers = (solvers.problem if self._trusted_solver
                       else TensionProblemBuffers(rig, self._config.bound_margin, self._inertia))
            problem = buffers.of_motion(motion, prev_N, wind)
            eta, phi, N = problem.eta, problem.phi, problem.N
            failed = self._known_failed(context, time, discrete_state)
            if failed is not None:
                self._update_without(failed, context, discrete_state, time, last_time,
                                     have_previous, prev_T, N, problem.geometry, problem.F, eta,
                                     phi, status)
                return
            previous = prev_T if have_previous else None
            # Trusted solve: every argument is a float64 array built (and checked) above.
            result = (solvers.solver._solve_formed(problem, previous) if self._trusted_solver
                      else solvers.solver._solve_trusted(*problem.args(), previous))
            tensions = result.tensions
            if not numerics.all_finite(np.asarray(tensions, float)):
                # Named here: stored, they would fail the next sample as its previous_tensions.
                tag = type(self._config.criterion).__name__
                raise BlockError(
                    f"TensionOptimizer: the criterion block !{tag} returned non-finite "
                    f"tensions {np.asarray(tensions).tolist()} at t = {time:.6g} s (a tension "
                    f"sample); its solve() must return finite tensions [N], one per wire, also "
                    f"when the problem is infeasible (feasible=False)")
            infeasible_count = status[1]
            if not result.feasible:
                if time != last_time:
                    infeasible_count += 1
                policy = self._config.infeasible_policy
                if policy == "fail":
                    raise RuntimeError(
                        f"TensionOptimizer: no feasible tensions at t = {time:.4f} s "
                        f"(violation {result.violation:.3g} N on wires "
                        f"{[rig.wire_names[i] for i in result.violated_wires]}); set "
                        f"infeasible_policy to keep_nearest or hold_previous to continue")
                if policy == "hold_previous" and have_previous:
                    tensions = prev_T
                else:
                    tensions = np.clip(tensions, eta, np.maximum(eta, phi))
            discrete_state.set_value(self._tension_state, tensions)
            discrete_state.set_value(self._basis_state, N.ravel())
            # The status and the sample time written in place (no per-sample lists).
            status_out, time_out = self._scratch.arrays
            status_out[0] = 1.0 if result.feasible else 0.0
            status_out[1], status_out[2], status_out[3] = (infeasible_count, result.violation,
                                                           result.objective)
            status_out[4:] = result.lam
            time_out[0] = time
            discrete_state.set_value(self._status_state, status_out)
            discrete_state.set_value(self._sample_time_state, time_out)
            if self._broken is not None:
                discrete_state.get_mutable_vector(self._fault_state).SetFromVector(
                    [0.0, float(np.min(eta)), 1.0])

        def _known_failed(self, context, time, discrete_state):
            """Flags (m) of the wires known failed at ``time`` (seen broken for at least the
            detection delay), or None; records the first sighting in the state."""
            if self._broken is None:
                return None
            seen = read_state(context.get_discrete_state(), self._seen_state).copy()
            if self._broken.HasValue(context):
                now = float_values(self._broken.Eval(context)) > 0.5
                seen[now & np.isnan(seen)] = time
            discrete_state.get_mutable_vector(self._seen_state).SetFromVector(seen)
            with np.errstate(invalid="ignore"):
                known = time - seen >= self._config.fault_detection_delay - 1e-9
            return known if known.any() else None

        def _update_without(self, failed, context, discrete_state, time, last_time,
                            have_previous, prev_T, N, geometry, F, eta, phi, status):
            """The sample with the wires ``failed`` known failed (docs/model.md §13)."""
            rig, k = self._rig, self._k
            result = self._solvers.fault_tolerant.solve(geometry, F, eta, phi, failed,
                                                prev_T if have_previous else None)
            tensions = result.tensions
            infeasible_count = status[1]
            if not result.feasible and time != last_time:
                infeasible_count += 1
            if not result.exists:
                policy = self._config.infeasible_policy
                names = [rig.wire_names[i] for i in result.failed]
                if policy == "fail":
                    raise RuntimeError(
                        f"TensionOptimizer: no tension distribution exists at t = {time:.4f} s "
                        f"without the failed wires {names} ({result.message}); set "
                        f"infeasible_policy to keep_nearest or hold_previous to continue")
                if policy == "hold_previous" and have_previous:
                    tensions = np.where(failed, 0.0, prev_T)
            lam = np.zeros(k)
            lam[:min(k, result.lam.size)] = result.lam[:k]
            objective = result.objective if result.feasible else 0.0
            discrete_state.get_mutable_vector(self._tension_state).SetFromVector(tensions)
            discrete_state.get_mutable_vector(self._basis_state).SetFromVector(N.ravel())
            discrete_state.get_mutable_vector(self._status_state).SetFromVector(np.concatenate([
                [1.0 if result.feasible else 0.0, infeasible_count, result.violation,
                 objective], lam]))
            discrete_state.get_mutable_vector(self._sample_time_state).SetFromVector([time])
            discrete_state.get_mutable_vector(self._fault_state).SetFromVector(
                [float(np.count_nonzero(failed)), result.min_tension,
                 1.0 if result.exists else 0.0])

    return Impl


TensionOptimizer = TensionOptimizer_[None]
"""The float instantiation of :data:`TensionOptimizer_`."""
