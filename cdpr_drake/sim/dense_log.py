"""Logging on a fixed time grid that does not end integrator steps.

Drake's :class:`~pydrake.systems.primitives.VectorLogSink` with a publish period samples its
input at ``t0 + k * period`` by a timed event, and every timed event ends an integrator step:
on the paper's manoeuvre the 2-ms log adds about 15 % derivative evaluations to an
error-controlled RK3 run whose steps are ~1.2 ms. :class:`DenseLog` samples the same input on
the same grid from a simulator monitor (called at the end of every step), without evaluating
anything the integrator does not:

* a grid time that is the end of a step is sampled on the simulator's context itself;
* a grid time inside a step is sampled on a scratch context holding that step's discrete and
  abstract state (they change only at the diagram's update events, which are step
  boundaries), the grid time and the continuous state interpolated by the cubic polynomial
  through the 4 step ends nearest to it (error O(h^4) for steps of length h, the order of
  Drake's own dense output), taken only between two update events: the model's
  discontinuities (a new tension sample, a new torque) fall on those, so the interpolant never
  spans one. Intervals with fewer step ends use fewer (2: linear).

A sample inside a step is therefore known one or two steps later, once the step ends after
it are known (at the latest when the interval between update events closes, or at
:meth:`DenseLog.finish`). A sample at an update time holds the values before that time's
discrete updates (as VectorLogSink's publish at the end of the step does).

Inside the step loop a sample at a step end is evaluated on the simulator's context (the next
step's first derivative evaluation then takes what it computed from the cache). A sample inside
a step is only placed there: its interpolation nodes (the stored step ends) and, once per
interval between update events that has such a sample, a copy of the interval's discrete state.
Those samples are evaluated later, in one pass, by :meth:`DenseLog.collect` (``run_diagram``
calls it after each ``AdvanceTo`` piece; :meth:`DenseLog.data` and :meth:`DenseLog.take` call it
too), on one scratch context given each interval's discrete state, each sample's time and its
interpolated state. A sample depends only on the time, the state and the parameters, so it
equals the one evaluated inside the step loop (``deferred = False``, which tests compare with)
bit for bit. A diagram with abstract state logs inside the loop.
"""

from __future__ import annotations

import bisect
import math

import numpy as np
from numba import njit

__all__ = ["DenseLog"]

#: ``Scenario.log_mode`` values: "dense" (:class:`DenseLog`) or "periodic" (VectorLogSink, each
#: sample a timed event that ends an integrator step).


#: Intervals between update events whose samples may wait before :meth:`DenseLog.on_step`
#: evaluates them itself (a simulator driven without :meth:`DenseLog.collect`: the memory the
#: stored step ends hold stays bounded).
MAX_HELD_INTERVALS = 128


class DenseLog:
    """Samples ``port`` (a vector output port of ``system``, a subsystem of ``diagram``) every
    ``period`` seconds from the simulator's start time, from the end of each integrator step
    (see the module doc). :meth:`attach` resets it and returns the monitor for a Simulator;
    the monitor's first call (from ``Simulator.Initialize()``) takes the first sample;
    :meth:`collect` evaluates the samples the steps so far have placed; :meth:`finish`
    evaluates those still waiting for step ends after them; :meth:`data` returns the samples
    in time order."""

    def __init__(self, diagram, system, port, period: float):
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"DenseLog period is {period}; give a positive period [s]")
        self._diagram = diagram
        self._system = system
        self._port = port
        self._period = float(period)
        self._scratch = diagram.CreateDefaultContext()
        self._scratch_port_context = system.GetMyContextFromRoot(self._scratch)
        self._schedule = _update_schedule(diagram)
        #: Evaluate the samples inside steps after the steps (:meth:`collect`) rather than
        #: inside the step loop; read by :meth:`attach`.
        self.deferred = True
        self.attach(None)
        self._attached = False

    @property
    def period(self) -> float:
        return self._period

    @property
    def started(self) -> bool:
        """True once the monitor has taken the first sample."""
        return self._started

    @property
    def attached(self) -> bool:
        """True once :meth:`attach` has given a simulator its monitor."""
        return self._attached

    def attach(self, simulator):
        """Forget earlier samples; return the monitor (:meth:`on_step`) to call after each
        step of ``simulator``. With :attr:`deferred` (the default) the monitor places the
        samples inside steps and :meth:`collect` evaluates them; without, the monitor
        evaluates each as soon as its step ends are known (the same values, bit for bit;
        kept to compare with)."""
        self._times, self._rows = [], []
        self._started = False
        self._attached = True
        # Abstract state is not copied with the discrete state: such diagrams log in the loop.
        self._deferred = bool(self.deferred) and self._scratch.num_abstract_states() == 0
        self._nodes = []        # (t, x) step ends since the last update event
        self._pending = []      # grid times inside steps, not yet placed
        self._jobs = []         # (grid time, its interpolation nodes, interval's discrete state)
        self._interval = None   # the current interval's discrete state, once a job needs it
        self._held = 0          # interval states the jobs hold
        self._scratch_set = False
        return self.on_step

    def on_step(self, context, x=None) -> None:
        """After a step: place a grid time at its end, note those inside it, and place the
        waiting ones that now have two step ends after them. ``x``: the context's continuous
        state, if the caller has copied it already, as ``CopyToVector()`` gives it (a new
        float64 array, which is kept: do not modify it)."""
        t_b = context.get_time()
        x_b = context.get_continuous_state_vector().CopyToVector() if x is None else x
        if not self._started:
            self._started = True
            self._t0 = t_b
            self._k = 0
            self._next_time = t_b
        tol = 1e-9 * max(1.0, abs(t_b))
        self._nodes.append((t_b, x_b))
        next_time = self._next_time
        while next_time <= t_b + tol:
            if abs(next_time - t_b) <= tol:   # labelled with the grid time (t_b to rounding)
                # On the simulator's context: what this evaluates, the next step's first
                # derivative evaluation takes from the cache.
                self._record(next_time,
                             self._port.Eval(self._system.GetMyContextFromRoot(context)))
            else:
                self._pending.append(next_time)
            self._k += 1
            next_time = self._t0 + self._k * self._period
        self._next_time = next_time
        closing = self._schedule.has_update_at(t_b)
        if self._pending:
            self._resolve(context, closing)
        if closing:
            self._nodes = [(t_b, x_b)]
            self._interval = None
            if self._held >= MAX_HELD_INTERVALS:
                self.collect()

    def collect(self) -> None:
        """Evaluate the samples placed so far (a deferred log; nothing to do otherwise)."""
        jobs, self._jobs = self._jobs, []
        scratch, port, port_context = self._scratch, self._port, self._scratch_port_context
        held = None
        for t, chosen, discrete in jobs:
            if discrete is not held:
                scratch.SetDiscreteState(discrete)
                held = discrete
            scratch.SetTimeAndContinuousState(t, _interpolate_nodes(chosen, t))
            self._record(t, port.Eval(port_context))
        self._held = 0 if self._interval is None else 1

    def finish(self, context) -> None:
        """Evaluate every waiting sample with the step ends known (call after the run, also
        after a failure)."""
        if self._pending:
            self._resolve(context, True)
        self._interval = None
        self.collect()

    def sample_now(self, context) -> None:
        """Take a sample at the context's time (a run stopped between grid times: its last
        state), unless one is logged there already. Call after :meth:`finish`."""
        t = context.get_time()
        if not self._times or t > max(self._times) + 1e-9 * max(1.0, abs(t)):
            self._record(t, self._port.Eval(self._system.GetMyContextFromRoot(context)))

    def data(self):
        """``(times (n,), samples (n, width))`` logged so far and not taken by :meth:`take`,
        in time order."""
        self.collect()
        order = np.argsort(np.asarray(self._times, dtype=float), kind="stable")
        rows = np.array(self._rows, dtype=float).reshape(-1, self._port.size())
        return np.asarray(self._times, dtype=float)[order], rows[order]

    def take(self):
        """Like :meth:`data`, but only the samples no waiting sample precedes (all of them
        after :meth:`finish`), which are then forgotten: a run's logs pulled in pieces, each
        sample once and in time order."""
        times, rows = self.data()
        n = (len(times) if not self._pending
             else int(np.searchsorted(times, self._pending[0], side="left")))
        self._times, self._rows = list(times[n:]), list(rows[n:])
        return times[:n], rows[:n]

    # ---- internals ---------------------------------------------------------------------

    def _record(self, t, value):
        # ``value`` is an output port's Eval: a fresh array, kept as it is.
        self._times.append(t)
        self._rows.append(value)

    def _interval_state(self, context):
        """A copy of the current interval's discrete state (taken from ``context`` the first
        time a sample of the interval needs it: it changes only at the update events that
        close an interval). The scratch context takes the parameters and the rest of the
        state once, at the first."""
        if self._interval is None:
            if not self._scratch_set:
                self._scratch.SetTimeStateAndParametersFrom(context)
                self._scratch_set = True
            self._interval = context.get_discrete_state().Clone()
            self._held += 1
        return self._interval

    def _resolve(self, context, closing):
        """Place the waiting samples that have two step ends after them (all of them when
        ``closing``): each is evaluated at the polynomial through its interpolation nodes,
        with the state of the whole interval since the last update event (the context's
        discrete state now)."""
        nodes = self._nodes
        last_ready = len(self._pending) if closing else 0
        if not closing:
            limit = nodes[-2][0] if len(nodes) >= 2 else -math.inf
            while last_ready < len(self._pending) and self._pending[last_ready] < limit:
                last_ready += 1
        if last_ready == 0:
            return
        times = [tn for tn, _ in nodes]
        if self._deferred:
            discrete = self._interval_state(context)
            for t in self._pending[:last_ready]:
                self._jobs.append((t, _interpolation_nodes(times, nodes, t), discrete))
        else:
            self._scratch.SetTimeStateAndParametersFrom(context)
            for t in self._pending[:last_ready]:
                self._scratch.SetTime(t)
                self._scratch.SetContinuousState(_interpolate(times, nodes, t))
                self._record(t, self._port.Eval(self._scratch_port_context))
        del self._pending[:last_ready]
        if self._pending:      # keep the step ends the next waiting sample needs
            i = bisect.bisect_right(times, self._pending[0])
            del nodes[:max(0, i - 2)]
        elif not closing:
            del nodes[:-3]


def _interpolation_nodes(times, nodes, t):
    """The (up to) 4 nodes (time, vector) around t: two before and two after where the nodes
    allow (``times`` ascending, the nodes' times)."""
    n = len(times)
    first = min(max(0, bisect.bisect_right(times, t) - 2), max(0, n - 4))
    return nodes[first:first + 4]


def _interpolate_nodes(chosen, t):
    """The polynomial through the (1 to 4) nodes ``chosen`` (time, vector), at t. Written as
    the first node plus the weighted differences to it (the weights sum to 1), so that a
    component that is the same at every node (a locked reel's angle) is that value exactly."""
    n = len(chosen)
    (t0, x0), (t1, x1), (t2, x2), (t3, x3) = (chosen + [chosen[0]] * (4 - n))
    return _lagrange(t, n, t0, x0, t1, x1, t2, x2, t3, x3, np.empty_like(x0))


@njit(cache=True)
def _lagrange(t, n, t0, x0, t1, x1, t2, x2, t3, x3, out):
    """``x0 + sum_j w_j (x_j - x0)`` over the first n nodes (Lagrange weights w_j at t), into
    ``out``; the sum taken term by term in j, as numpy's ``x += w * (x_j - x0)`` would."""
    times = (t0, t1, t2, t3)
    values = (x0, x1, x2, x3)
    for k in range(x0.shape[0]):
        out[k] = x0[k]
    for j in range(1, n):
        w = 1.0
        tj = times[j]
        for i in range(n):
            if i != j:
                w *= (t - times[i]) / (tj - times[i])
        xj = values[j]
        for k in range(x0.shape[0]):
            out[k] += w * (xj[k] - x0[k])
    return out


def _interpolate(times, nodes, t):
    """The polynomial through the (up to) 4 nodes (time, vector) around t, at t
    (:func:`_interpolation_nodes`, :func:`_interpolate_nodes`)."""
    return _interpolate_nodes(_interpolation_nodes(times, nodes, t), t)


class _UpdateSchedule:
    """When the diagram's state can change between steps: the periodic update times of every
    leaf system with discrete or abstract state (``unknown`` when one has no unique periodic
    update: then every step start counts)."""

    def __init__(self, periodic, unknown):
        self._periodic = periodic
        self._unknown = unknown

    def has_update_at(self, t) -> bool:
        if self._unknown:
            return True
        for period, offset in self._periodic:
            k = round((t - offset) / period)
            if k >= 0 and abs(t - (offset + k * period)) <= 1e-9 * max(1.0, abs(t)):
                return True
        return False


def _update_schedule(diagram) -> _UpdateSchedule:
    from pydrake.systems.framework import Diagram

    periodic, unknown = set(), False

    def visit(system):
        nonlocal unknown
        if isinstance(system, Diagram):
            for sub in system.GetSystems():
                visit(sub)
            return
        if system.num_discrete_state_groups() == 0 and system.num_abstract_states() == 0:
            return
        attribute = system.GetUniquePeriodicDiscreteUpdateAttribute()
        if attribute is None or system.num_abstract_states() > 0:
            unknown = True
        else:
            periodic.add((attribute.period_sec(), attribute.offset_sec()))

    visit(diagram)
    return _UpdateSchedule(sorted(periodic), unknown)
