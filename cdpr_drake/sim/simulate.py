"""``simulate(scenario)``: run a scenario with Drake's integrators and save its logs.

It returns a :class:`~cdpr_drake.sim.results.Results` (also ``cdpr_drake.Results``). The
run-health verdict ``health.json`` (:mod:`cdpr_drake.sim.health`, also ``results.health``) is
assessed after the run and written beside the logs, before the completion marker.

``simulate(scenario, output=folder)`` claims the folder before the run (a file in the way, a
folder that is not writable or holds a previous run: :class:`~cdpr_drake.sim.run_folder.OutputError`
before anything is simulated; ``overwrite=True`` replaces a previous run whole), writes
``scenario.yaml`` there, appends the logs to it in chunks during the run, and at the end writes
the logs, ``stats.json`` and, last, the completion marker ``COMPLETE``
(:mod:`cdpr_drake.sim.run_folder` describes the files).

How a run ends:

* it reaches its end: ``results.complete`` is True;
* it is stopped early and cleanly (``max_wall`` seconds of wall-clock time spent, the body
  outside the rig's workspace bound :meth:`~cdpr_drake.model.rig.Rig.workspace_bounds`, a non-finite
  state, no integration step ending for :data:`STALL_LIMIT` s after the first): the Results
  are returned with ``complete`` False and ``stats["stopped"] = {"reason": str, "time": s}``;
* SIGINT or SIGTERM: the run stops at the end of the step (or, after :data:`STOP_GRACE` s
  inside a step that does not end, there); the logs up to then are kept (saved in the
  folder), ``complete`` False, ``stats["interrupted"] = {"signal": name, "time": s}``, and
  :class:`SimulationInterrupted` is raised (its ``partial`` holds them);
* the simulation fails (an integrator error, a block raising): ``stats["failed"]`` names the
  error, and :class:`SimulationError` is raised with the logs up to the failure in ``partial``.
"""

import _thread
import math
import os
import signal
import threading
import time as _time
from typing import Callable, Optional

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import EventStatus

from cdpr_drake.scenario.scenario import apply_overrides, load_scenario, scenario_to_yaml
from cdpr_drake.sim.diagram import WindTunnelDiagram, build_diagram
from cdpr_drake.sim.results import Results, signal_columns
from cdpr_drake.sim.run_folder import (
    COMPLETE_MARKER, OutputError, RunFolder, check_output, check_space, run_bytes)

__all__ = ["SimulationError", "SimulationInterrupted", "OutputError", "simulate", "run_diagram"]

#: The longest stretch of simulated time between two appends of the logs to the run folder [s].
FLUSH_INTERVAL = 1.0


class SimulationError(RuntimeError):
    """The simulation failed; ``partial`` holds the Results logged until then."""

    def __init__(self, message, partial: Optional[Results]):
        super().__init__(message)
        self.partial = partial


class SimulationInterrupted(SimulationError):
    """SIGINT or SIGTERM ended the run; ``partial`` holds the Results logged until then and
    ``signum`` the signal's number."""

    def __init__(self, message, partial: Optional[Results], signum: int):
        super().__init__(message, partial)
        self.signum = signum


def _columns_of(built: WindTunnelDiagram) -> dict:
    known = signal_columns(built.rig)
    columns = {}
    for name, rows in built.log_rows.items():
        width = rows.stop - rows.start
        columns[name] = (known[name] if name in known and len(known[name]) == width
                         else [str(i) for i in range(width)])
    return columns


class _LogCollector:
    """Takes the samples logged since the last call (from the VectorLogSink, which is then
    cleared, or from the DenseLog), appends them to the run folder's log stream and keeps
    them: each sample is copied once."""

    def __init__(self, built: WindTunnelDiagram, context, folder: Optional[RunFolder]):
        self.built, self.context, self.folder = built, context, folder
        self.columns = _columns_of(built)
        self.times, self.blocks = [], []
        if folder is not None:
            folder.start_log(self.columns)

    def pull(self) -> None:
        dense = self.built.dense_log
        if dense is not None:
            t, rows = dense.take()
            data = rows.T
        else:
            log = self.built.logger.FindLog(self.context)
            if log.num_samples() == 0:
                return
            t, data = log.sample_times().copy(), log.data().copy()
            log.Clear()
        if t.size == 0:
            return
        if self.times and self.times[-1].size and t[0] <= self.times[-1][-1]:
            keep = t > self.times[-1][-1]  # a forced sample at the time of the last one
            t, data = t[keep], data[:, keep]
        self.times.append(t)
        self.blocks.append(data)
        if self.folder is not None:
            self.folder.append_log(np.column_stack([t, data.T]))

    def finish(self, last_state: bool) -> None:
        """The last pull of a run: the samples still waiting for step ends, and with
        ``last_state`` (a run stopped at the end of a step) the state it stopped in. After a
        failure the samples the failed state cannot give are dropped."""
        dense = self.built.dense_log
        try:
            if dense is not None:
                dense.finish(self.context)
                if last_state:
                    dense.sample_now(self.context)
            elif last_state:
                self.built.diagram.ForcedPublish(self.context)
        except Exception:  # noqa: BLE001 -- only after a failure can the state not be evaluated
            if last_state:
                raise
        self.pull()

    def results(self, scenario_yaml, stats, complete) -> Results:
        width = sum(len(c) for c in self.columns.values())
        time = np.concatenate(self.times) if self.times else np.empty(0)
        data = np.concatenate(self.blocks, axis=1) if self.blocks else np.empty((width, 0))
        signals = {name: data[rows].T.copy() for name, rows in self.built.log_rows.items()}
        return Results(time, signals, self.columns, scenario_yaml, stats, complete)


class _Guard:
    """The simulator's monitor: ends the run cleanly (the step's status "reached termination")
    on SIGINT/SIGTERM, after ``max_wall`` seconds of wall-clock time, when the body's origin
    leaves the rig's workspace bound, or when the continuous state is not finite."""

    def __init__(self, built: WindTunnelDiagram, context, max_wall, wall0):
        self.diagram = built.diagram
        self.max_wall, self.wall0 = max_wall, wall0
        self.origin_rows = _origin_rows(built, context)
        lo, hi = built.rig.workspace_bounds()
        self.lo, self.hi = np.asarray(lo, float), np.asarray(hi, float)
        self._bounds = tuple(zip(self.origin_rows or (), self.lo.tolist(), self.hi.tolist()))
        self.stop = None       # ("stopped" | "interrupted", reason)
        self.signum = None
        self.requested_at = None  # wall time of the stop request
        self.acknowledged = False  # the monitor has ended the step loop
        self.escalated = False     # the watchdog ended it from inside a step
        self.last_step = None      # wall time the monitor last ran (a step ended)
        self.pace = _Pace(built)

    def request_interrupt(self, signum) -> None:
        if self.escalated:
            raise _StopNow
        if self.stop is not None and self.stop[0] == "interrupted":
            raise KeyboardInterrupt  # a second signal: stop now
        self.signum = signum
        self.request(("interrupted", signal.Signals(signum).name))

    def request(self, stop) -> None:
        if self.stop is None:
            self.stop, self.requested_at = stop, _time.perf_counter()

    def __call__(self, context, x=None):
        """After a step: ``x`` is the context's continuous state (copied when not given)."""
        self.last_step = _time.perf_counter()
        self.pace(self.last_step, context.get_time())
        if self.stop is None:
            self.request(self._check(context, x))
        if self.stop is not None:
            self.acknowledged = True
            return EventStatus.ReachedTermination(self.diagram, self.stop[1])
        return None

    def _check(self, context, x=None):
        # Once per step on a state of a few dozen entries: Python floats and one dot product
        # (finite exactly when every entry is, unless it overflows) instead of numpy calls.
        if self.max_wall is not None and _time.perf_counter() - self.wall0 > self.max_wall:
            return ("stopped", f"the wall-clock limit of {self.max_wall:g} s was reached "
                               f"(max_wall)")
        if x is None:
            x = context.get_continuous_state_vector().CopyToVector()
        if not math.isfinite(x.dot(x)) and not np.all(np.isfinite(x)):
            return ("stopped", "the state is not finite (the simulation diverged)")
        for row, lo, hi in self._bounds:
            if not lo <= x[row] <= hi:
                p = x[list(self.origin_rows)]
                return ("stopped", f"the body left the rig's workspace bound: O' at "
                                   f"{np.round(p, 3).tolist()} m, outside the box "
                                   f"{np.round(self.lo, 3).tolist()} .. "
                                   f"{np.round(self.hi, 3).tolist()} m")
        return None


#: Wall-clock seconds over which the guard measures the run's pace, and the real-time factor
#: below which it says why the run crawls (once per run, on stderr and in ``stats["slow"]``).
PACE_WINDOW = 5.0
CRAWL_FACTOR = 0.01
#: The step h * pole at which an explicit Runge-Kutta method of order <= 3 stops being
#: stable on a real pole (2 for Euler, 2.5 for RK3); beyond it the error control shrinks h.
EXPLICIT_STABILITY = 2.5


class _Pace:
    """The guard's measure of how fast a run advances: after :data:`PACE_WINDOW` s of wall
    time at less than :data:`CRAWL_FACTOR` x real time it says why, once (:meth:`diagnosis`):
    a servo whose damping pole is beyond the explicit integrator's step, or else steps shrunk
    by another stiff or fast mode."""

    def __init__(self, built: WindTunnelDiagram):
        self.built = built
        self.mark = None  # (wall, simulated time, steps) at the window's start
        self.steps = 0
        self.slow = None  # the diagnosis, once made

    def __call__(self, wall, t):
        self.steps += 1
        if self.mark is None:
            self.mark = (wall, t, self.steps)
            return
        w0, t0, n0 = self.mark
        if wall - w0 < PACE_WINDOW:
            return
        factor = (t - t0) / (wall - w0)
        if self.slow is None and factor < CRAWL_FACTOR:
            step = (t - t0) / max(1, self.steps - n0)
            self.slow = {"realtime_factor": factor, "mean_step": step, "time": t,
                         "reason": self.diagnosis(factor, step)}
            import sys

            print(f"cdpr_drake: warning: {self.slow['reason']}", file=sys.stderr, flush=True)
        self.mark = (wall, t, self.steps)

    def diagnosis(self, factor, step) -> str:
        scenario, rig = self.built.scenario, self.built.rig
        config = scenario.simulator_config
        head = (f"run {scenario.name!r} advances at {factor:.2g}x real time, in steps of "
                f"{step:.2g} s on average (max_step_size {config.max_step_size:g} s)")
        kd = getattr(scenario.controller, "kd", None)
        if kd is not None and config.integration_scheme not in IMPLICIT_SCHEMES:
            a, c = np.asarray(rig.a, float), np.asarray(rig.c, float)
            pole = float(np.max((np.asarray(kd, float) * np.ones_like(a) + c) / a))
            limit = EXPLICIT_STABILITY / pole
            if limit < config.max_step_size:
                return (f"{head}: a stiff servo beyond the integrator's step: controller.kd "
                        f"up to {np.max(kd):g} N m s/rad on drives of inertia a = "
                        f"{a.min():g} kg m^2 puts the drives' damping pole at (kd + c) / a = "
                        f"{pole:.3g} 1/s, which the explicit {config.integration_scheme} "
                        f"follows only in steps below {limit:.2g} s; lower controller.kd, or "
                        f"choose an implicit integrator (simulator_config.integration_scheme: "
                        f"radau3)")
        return (f"{head}: a stiff or fast mode holds the integrator's step down (see "
                f"docs/model.md on the wire mode and the servo)")


#: Drake's integration schemes that are stable on stiff poles.
IMPLICIT_SCHEMES = ("implicit_euler", "radau1", "radau3", "velocity_implicit_euler", "cenic")


def _origin_rows(built: WindTunnelDiagram, context) -> Optional[tuple[int, int, int]]:
    """The rows of the body's origin O' (the aircraft's state [0:3]) in the root context's
    continuous state vector, found by numbering the rows of a copy; None without an
    aircraft."""
    aircraft = built.systems.get("aircraft")
    if aircraft is None or context.num_continuous_states() == 0:
        return None
    probe = context.Clone()
    probe.SetContinuousState(np.arange(probe.num_continuous_states(), dtype=float))
    rows = aircraft.GetMyContextFromRoot(probe).get_continuous_state_vector().CopyToVector()
    return tuple(int(r) for r in rows[:3])


class _StopNow(BaseException):
    """Raised in the main thread, inside a step, when a stop was not taken at a step's end."""


class _Watchdog:
    """A thread that enforces ``max_wall`` and every stop request even when no step ends (an
    integrator shrinking its step on a NaN derivative calls no monitor): after
    :data:`STOP_GRACE` s without the monitor taking the request, it raises :class:`_StopNow`
    in the main thread (through the SIGINT handler, at its next Python instruction)."""

    def __init__(self, guard: _Guard, enabled: bool):
        self.guard, self.enabled = guard, enabled
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._run, name="run-watchdog", daemon=True)

    def __enter__(self):
        if self.enabled:
            self.thread.start()
        return self

    def __exit__(self, *exc):
        self.done.set()
        return False

    def _run(self):
        g = self.guard
        while not self.done.wait(0.1):
            now = _time.perf_counter()
            if g.max_wall is not None and now - g.wall0 > g.max_wall:
                g.request(("stopped", f"the wall-clock limit of {g.max_wall:g} s was reached "
                                      f"(max_wall)"))
            if g.last_step is not None and now - g.last_step > STALL_LIMIT:
                g.request(("stopped", f"no integration step ended in {STALL_LIMIT:g} s of "
                                      f"wall-clock time: the integrator is stuck (a NaN "
                                      f"derivative, or a state too stiff to integrate)"))
            if (g.stop is not None and not g.acknowledged
                    and now - g.requested_at > STOP_GRACE):
                g.escalated = True
                _thread.interrupt_main(signal.SIGINT)
                return


#: Seconds a stop request may wait for the end of a step before the step is cut short.
STOP_GRACE = 2.0
#: Seconds of wall-clock time without a step ending (counted from the first step, after which
#: numba has compiled what the run needs) after which a run is stopped as stuck.
STALL_LIMIT = 120.0


class _SignalHandlers:
    """SIGINT and SIGTERM handled by ``guard`` while the run lasts (main thread only)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, guard: _Guard):
        self.guard, self.previous = guard, {}

    def __enter__(self):
        if self.active:
            for s in self.SIGNALS:
                self.previous[s] = signal.signal(s, lambda n, f: self.guard.request_interrupt(n))
        return self

    @property
    def active(self) -> bool:
        return threading.current_thread() is threading.main_thread()

    def __exit__(self, *exc):
        for s, handler in self.previous.items():
            signal.signal(s, handler)
        return False


def run_diagram(built: WindTunnelDiagram, progress: Optional[Callable[[float, float], None]] = None,
                chunks: int = 40, *, folder: Optional[RunFolder] = None,
                max_wall: Optional[float] = None) -> Results:
    """Simulate a built diagram for its scenario's duration and return its logs.

    A simulator monitor runs after every step: the diagram's
    :class:`~cdpr_drake.sim.dense_log.DenseLog` (when it logs densely), ``progress(t, t_end)``
    ``chunks`` times along the run, and the guard that ends a run early (see the module
    docstring; ``max_wall`` [s] bounds its wall-clock time). The run advances in pieces of at
    most :data:`FLUSH_INTERVAL` of simulated time; after each, the new samples are appended to
    ``folder``'s log stream (each piece's end is a step boundary: few, so few extra steps)."""
    if max_wall is not None and not (isinstance(max_wall, (int, float)) and max_wall > 0
                                     and math.isfinite(max_wall)):
        raise ValueError(f"max_wall is {max_wall!r}; give a positive number of seconds or None")
    scenario = built.scenario
    scenario_yaml = scenario_to_yaml(scenario)  # before the run: it must not fail after it
    simulator = Simulator(built.diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    context = simulator.get_mutable_context()
    t0 = scenario.simulator_config.start_time
    context.SetTime(t0)
    built.set_initial_conditions(context)
    t_end = t0 + scenario.duration
    pieces = max(1, int(math.ceil(scenario.duration / FLUSH_INTERVAL)))
    wall0 = _time.perf_counter()
    guard = _Guard(built, context, max_wall, wall0)
    monitors = []
    dense_log = built.dense_log.attach(simulator) if built.dense_log is not None else None
    if progress is not None:
        monitors.append(_progress_monitor(progress, t0, t_end, chunks))
    simulator.set_monitor(_monitor_of(monitors, guard, dense_log))
    log = _LogCollector(built, context, folder)
    handlers = _SignalHandlers(guard)
    try:
        with handlers, _Watchdog(guard, handlers.active):
            try:
                simulator.Initialize()  # the monitor's first call: the DenseLog's first sample
                for k in range(1, pieces + 1):
                    simulator.AdvanceTo(t0 + scenario.duration * k / pieces)
                    log.pull()
                    if guard.stop is not None:
                        break
            except _StopNow:
                pass  # guard.stop says why; the context may be inside a step
            except KeyboardInterrupt:
                guard.stop, guard.signum = ("interrupted", "SIGINT"), signal.SIGINT
            except OutputError:
                raise
            except Exception as e:  # keep what was computed so far
                log.finish(last_state=False)
                stats = _stats(simulator, wall0)
                stats["failed"] = {"error": f"{type(e).__name__}: {e}", "time": context.get_time()}
                raise SimulationError(f"simulation of {scenario.name!r} failed at t = "
                                      f"{context.get_time():.6f} s: {e}",
                                      log.results(scenario_yaml, stats, False)) from e
            log.finish(last_state=guard.stop is not None and not guard.escalated)
    finally:
        if folder is not None:
            folder.close_log()
    stats = _stats(simulator, wall0)
    if guard.pace.slow is not None:
        stats["slow"] = guard.pace.slow
    if guard.stop is None:
        return log.results(scenario_yaml, stats, True)
    kind, reason = guard.stop
    t = context.get_time()
    if kind == "stopped":
        stats["stopped"] = {"reason": reason, "time": t}
        return log.results(scenario_yaml, stats, False)
    stats["interrupted"] = {"signal": reason, "time": t}
    raise SimulationInterrupted(f"{reason} at t = {t:.3f} s of {t_end:g} s: run {scenario.name!r} "
                                f"interrupted; the logs up to then are kept (complete: false)",
                                log.results(scenario_yaml, stats, False), guard.signum)


def _monitor_of(monitors, guard, dense_log=None):
    """One simulator monitor: ``dense_log`` (a DenseLog's ``on_step``), each of
    ``monitors(context)`` in order, then ``guard``, whose status (end the run, or None) is
    the step's. The continuous state is copied once per step for the DenseLog and the guard."""
    def monitor(context):
        x = context.get_continuous_state_vector().CopyToVector()
        if dense_log is not None:
            dense_log(context, x)
        for m in monitors:
            m(context)
        return guard(context, x)
    return monitor


def _progress_monitor(progress, t_start, t_end, chunks):
    """Calls ``progress(t, t_end)`` when t passes each of ``chunks`` equal parts of the run."""
    marks = [t_start + (t_end - t_start) * k / max(1, int(chunks))
             for k in range(1, max(1, int(chunks)) + 1)]
    state = {"next": 0}

    def monitor(context):
        t = context.get_time()
        if state["next"] < len(marks) and t >= marks[state["next"]] - 1e-12:
            while state["next"] < len(marks) and t >= marks[state["next"]] - 1e-12:
                state["next"] += 1
            progress(t, t_end)
    return monitor


def _stats(simulator, wall0):
    integrator = simulator.get_integrator()
    wall = _time.perf_counter() - wall0
    sim_time = simulator.get_context().get_time()
    return {
        "wall_time": wall,
        "simulated_time": sim_time,
        "realtime_factor": sim_time / wall if wall > 0 else float("inf"),
        "steps": integrator.get_num_steps_taken(),
        "derivative_evaluations": integrator.get_num_derivative_evaluations(),
        "integrator": type(integrator).__name__,
    }


def simulate(scenario=None, *, rig=None, progress=None, output=None, overrides=(),
             callbacks=(), overwrite=False, max_wall=None,
             extra_files=()) -> Results:
    """Build and run ``scenario``: a Scenario, a scenario YAML path or the name of a shipped
    scenario (default: the paper's Section 6), with ``overrides`` (``"key.path=value"``)
    layered on top.

    ``output``: a run folder (see the module docstring), checked before the diagram is built
    and claimed before the run starts; ``overwrite`` replaces a previous run there whole.
    ``max_wall``: stop the run cleanly after this many seconds of wall-clock time.
    The returned Results (and a failure's ``partial``) carry the run-health verdict as
    ``.health`` (:func:`cdpr_drake.sim.health.assess`), written as ``health.json`` in the folder.
    ``callbacks`` are passed to :func:`~cdpr_drake.sim.diagram.build_diagram` (its one
    Python hook for adding blocks; blocks are swapped through the scenario).
    ``extra_files``: callables ``write(results, folder_path)`` that add files to the run
    folder after the logs of a run that was not stopped by an error, before ``COMPLETE``
    (the command line's ``replay.html``). A SIGINT or SIGTERM while they write raises
    :class:`SimulationInterrupted` with ``stats["interrupted"]["after_the_run"]`` True: the
    logs are whole, the marker is not written.

    Returns the Results (``complete`` False when the run was stopped early); raises
    :class:`SimulationInterrupted` (SIGINT/SIGTERM) or :class:`SimulationError` (a failure)
    after saving the logs up to then.
    """
    if scenario is None or isinstance(scenario, (str, os.PathLike)):
        scenario = load_scenario(scenario, overrides=overrides)
    elif overrides:
        scenario = apply_overrides(scenario, overrides)
    if output is not None:
        check_output(output, overwrite)  # before building: one clear line, nothing simulated
    built = build_diagram(scenario, rig=rig, callbacks=callbacks)
    folder = None
    if output is not None:
        _check_room(built, output)
        folder = RunFolder(output, scenario_to_yaml(scenario), overwrite=overwrite)
    outside = [name for name, given in (("rig", rig is not None), ("callbacks", bool(callbacks)))
               if given]
    try:
        results = run_diagram(built, progress=progress, folder=folder, max_wall=max_wall)
    except SimulationError as e:
        if e.partial is not None:
            _end_of_run(e.partial, folder, built, outside)
        raise
    _end_of_run(results, folder, built, outside, extra_files)
    return results


def _check_room(built: WindTunnelDiagram, output) -> None:
    """Refuse, before the run, an ``output`` that cannot be written or cannot hold the run
    (:func:`~cdpr_drake.sim.run_folder.check_space`)."""
    width = sum(len(c) for c in _columns_of(built).values())
    needed, largest = run_bytes(built.scenario.duration, built.scenario.log_period, width)
    check_space(output, needed, largest)


def _end_of_run(results: Results, folder: Optional[RunFolder], built, outside=(),
                extra_files=()) -> None:
    """Everything a run does after its last step, whichever way it ended: what the scenario
    does not hold noted in the stats, the run-health verdict assessed from ``results``
    (``results.health``) and written into the folder before the logs, then the
    ``extra_files``, then the completion marker last."""
    from cdpr_drake.sim.health import assess, write_health

    if outside:
        # scenario.yaml does not hold these: say so next to it.
        results.stats["not_in_scenario"] = list(outside)
    results.health = assess(results, rig=built.rig, scenario=built.scenario)
    if folder is not None:
        write_health(results.health, folder.path)
        results.save(folder.path, marker=False)
        _write_extra_files(results, folder.path, extra_files)
        if results.complete:
            Results._mark_complete(folder.path)


def _write_extra_files(results: Results, path, extra_files) -> None:
    """Run the ``extra_files`` writers; a stop signal while they run (KeyboardInterrupt from
    SIGINT, SystemExit(128 + SIGTERM) from the command line's handler) leaves the logs whole
    and the folder without its marker, and raises SimulationInterrupted saying so."""
    try:
        for write in extra_files:
            write(results, path)
    except (KeyboardInterrupt, SystemExit) as e:
        if isinstance(e, KeyboardInterrupt):
            signum = signal.SIGINT
        elif e.code == 128 + signal.SIGTERM:
            signum = signal.SIGTERM
        else:
            raise
        name = signal.Signals(signum).name
        results.complete = False
        results.stats["interrupted"] = {"signal": name, "time": float(results.time[-1]),
                                        "after_the_run": True}
        results._save_stats(path)
        raise SimulationInterrupted(
            f"{name} after the run's end, while writing the files that follow its logs: the "
            f"logs are whole and kept, the {COMPLETE_MARKER} marker is not written",
            results, signum) from None
