"""``simulate(scenario)``: run a scenario with Drake's integrators; save and load the logs.

:class:`Results` (also ``cdpr_drake.Results``) holds the time vector and every logged signal
as a named (n_samples, width) array, with column names, the scenario that produced it (as
YAML text, serialised *before* the run, so that a finished run can never fail on it) and the
simulator's statistics. ``Results.save(folder)`` writes ``logs.npz`` (arrays),
``logs_columns.json``, ``scenario.yaml`` and ``stats.json`` atomically (temporary file, then
rename), so an interrupted save never leaves a half-written log. ``simulate(scenario,
output=folder)`` writes ``scenario.yaml`` there before the run starts and the logs after,
then the run-health verdict ``health.json`` (:mod:`cdpr_drake.health`, also
``results.health``).

A run that fails part-way raises :class:`SimulationError` whose ``partial``
attribute holds the results logged up to the failure.
"""

import json
import os
import tempfile
import time as _time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from cdpr_drake.diagram import WindTunnelDiagram, build_diagram
from cdpr_drake.scenario import Scenario, load_scenario, scenario_from_yaml, scenario_to_yaml
from cdpr_drake.scenario import apply_overrides

__all__ = ["Results", "SimulationError", "simulate", "run_diagram", "signal_columns"]


def signal_columns(rig) -> dict[str, list[str]]:
    """Column names of each logged signal, e.g. ``wire_tension`` -> ["w1", ..., "w8"]."""
    w = list(rig.wire_names)
    state = ["x", "y", "z", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz"]
    wrench = ["fx", "fy", "fz", "mx", "my", "mz"]
    motion = ["x", "y", "z", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz",
              "ax", "ay", "az", "alphax", "alphay", "alphaz"]
    return {
        "aircraft_state": state,
        "aircraft_rpy": ["roll", "pitch", "yaw"],
        "desired_motion": motion,
        "desired_rpy": ["roll", "pitch", "yaw"],
        "drive_state": [f"theta_{n}" for n in w] + [f"theta_dot_{n}" for n in w],
        "joint_reference": [f"theta_d_{n}" for n in w] + [f"theta_dot_d_{n}" for n in w]
        + [f"theta_ddot_d_{n}" for n in w],
        "wire_tension": w, "wire_length": w, "wire_slack": w, "desired_tension": w,
        "tension_status": ["feasible", "infeasible_count", "violation", "objective"]
        + [f"lambda_{j + 1}" for j in range(rig.num_redundant)],
        "torque_command": w, "torque_applied": w, "torque_saturated": w, "saturated_time": w,
        "aero_wrench": wrench, "wire_wrench": wrench,
        "gust_velocity": ["ux", "uy", "uz"],
        "desired_wire_length": w,
        "wire_broken": w, "motor_free": w, "reel_locked": w,
        "measured_drive_state": [f"theta_{n}" for n in w] + [f"theta_dot_{n}" for n in w],
        "fault_status": ["failed_wires", "min_tension", "distribution_exists"],
        "measured_tension": w, "measured_angle": [f"theta_{n}" for n in w],
        "estimated_aero_wrench": wrench, "estimated_motion": motion,
    }


@dataclass
class Results:
    """Logged signals of one run. ``results["wire_tension"]`` is an (n, m) array."""

    time: np.ndarray
    signals: dict
    columns: dict
    scenario_yaml: str
    stats: dict = field(default_factory=dict)

    def __getitem__(self, name) -> np.ndarray:
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"no logged signal {name!r}; logged: {sorted(self.signals)}") from None

    @property
    def scenario(self) -> Scenario:
        return scenario_from_yaml(self.scenario_yaml)

    def column(self, signal: str, name: str) -> np.ndarray:
        """One column by name, e.g. ``results.column("aircraft_rpy", "pitch")``."""
        cols = self.columns[signal]
        if name not in cols:
            raise KeyError(f"signal {signal!r} has no column {name!r}; columns: {cols}")
        return self.signals[signal][:, cols.index(name)]

    def save(self, folder) -> str:
        """Write logs.npz, logs_columns.json, scenario.yaml and stats.json into ``folder``."""
        os.makedirs(folder, exist_ok=True)
        arrays = {"time": self.time, **{k: v for k, v in self.signals.items()}}
        _atomic_write(os.path.join(folder, "logs.npz"),
                      lambda f: np.savez_compressed(f, **arrays), binary=True)
        _atomic_write(os.path.join(folder, "logs_columns.json"),
                      lambda f: json.dump(self.columns, f, indent=1))
        _atomic_write(os.path.join(folder, "scenario.yaml"), lambda f: f.write(self.scenario_yaml))
        _atomic_write(os.path.join(folder, "stats.json"),
                      lambda f: json.dump(self.stats, f, indent=1, default=float))
        return folder

    def save_csv(self, path, signals=None) -> str:
        """One CSV with a ``time`` column and ``signal.column`` headers (all signals by default)."""
        names = sorted(self.signals) if signals is None else list(signals)
        header = ["time"] + [f"{s}.{c}" for s in names for c in self.columns[s]]
        data = np.column_stack([self.time] + [self.signals[s] for s in names])
        _atomic_write(path, lambda f: np.savetxt(f, data, delimiter=",", header=",".join(header),
                                                 comments=""))
        return path

    @classmethod
    def load(cls, folder) -> "Results":
        with np.load(os.path.join(folder, "logs.npz")) as z:
            arrays = {k: z[k] for k in z.files}
        with open(os.path.join(folder, "logs_columns.json")) as f:
            columns = json.load(f)
        with open(os.path.join(folder, "scenario.yaml")) as f:
            scenario_yaml = f.read()
        stats_path = os.path.join(folder, "stats.json")
        stats = json.load(open(stats_path)) if os.path.exists(stats_path) else {}
        time = arrays.pop("time")
        return cls(time, arrays, columns, scenario_yaml, stats)


class SimulationError(RuntimeError):
    """The simulation failed; ``partial`` holds the Results logged until then."""

    def __init__(self, message, partial: Optional[Results]):
        super().__init__(message)
        self.partial = partial


def _atomic_write(path, write, binary=False):
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=os.path.basename(path))
    try:
        with os.fdopen(fd, "wb" if binary else "w") as f:
            write(f)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _collect(built: WindTunnelDiagram, context, stats, scenario_yaml) -> Results:
    time, signals = built.logged_signals(context)
    known = signal_columns(built.rig)
    columns = {name: known[name] if name in known and len(known[name]) == data.shape[1]
               else [str(i) for i in range(data.shape[1])] for name, data in signals.items()}
    return Results(time, signals, columns, scenario_yaml, stats)


def run_diagram(built: WindTunnelDiagram, progress: Optional[Callable[[float, float], None]] = None,
                chunks: int = 40) -> Results:
    """Simulate a built diagram for its scenario's duration and return its logs.

    One ``AdvanceTo`` to the end time, with a simulator monitor after every step that runs
    the diagram's :class:`~cdpr_drake.dense_log.DenseLog` (when it logs densely) and calls
    ``progress(t, t_end)`` ``chunks`` times along the run (a monitor instead of several
    AdvanceTo calls: each call's end would be a step boundary too)."""
    scenario = built.scenario
    scenario_yaml = scenario_to_yaml(scenario)  # before the run: it must not fail after it
    simulator = Simulator(built.diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    context = simulator.get_mutable_context()
    t_start = scenario.simulator_config.start_time
    context.SetTime(t_start)
    built.set_initial_conditions(context)
    t_end = t_start + scenario.duration
    monitors = []
    if built.dense_log is not None:
        monitors.append(built.dense_log.attach(simulator))
    if progress is not None:
        monitors.append(_progress_monitor(progress, t_start, t_end, chunks))
    if monitors:
        simulator.set_monitor(_monitor_of(monitors))
    wall0 = _time.perf_counter()
    stats = {}
    try:
        simulator.Initialize()   # the monitor's first call: the DenseLog's first sample
        simulator.AdvanceTo(t_end)
        if built.dense_log is not None:
            built.dense_log.finish(context)
    except Exception as e:  # keep what was computed so far
        if built.dense_log is not None:
            try:
                built.dense_log.finish(context)
            except Exception:  # noqa: BLE001 -- samples the failed state cannot give are dropped
                pass
        stats = _stats(simulator, wall0)
        partial = _collect(built, context, stats, scenario_yaml)
        raise SimulationError(f"simulation of {scenario.name!r} failed at t = "
                              f"{context.get_time():.6f} s: {e}", partial) from e
    stats = _stats(simulator, wall0)
    return _collect(built, context, stats, scenario_yaml)


def _monitor_of(monitors):
    """One simulator monitor that calls each of ``monitors(context)`` in order."""
    def monitor(context):
        for m in monitors:
            m(context)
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
             control=None, callbacks=()) -> Results:
    """Build and run ``scenario``: a Scenario, a scenario YAML path or the name of a shipped
    scenario (default: the paper's Section 6), with ``overrides`` (``"key.path=value"``)
    layered on top.

    ``output``: a folder; its ``scenario.yaml`` is written before the run starts and the logs
    after it (the logs up to a failure too, before :class:`SimulationError` is raised), then
    ``health.json``. The returned Results (and a failure's ``partial``) carry the run-health
    verdict as ``.health`` (:func:`cdpr_drake.health.assess`).
    ``control`` and ``callbacks`` are passed to :func:`~cdpr_drake.diagram.build_diagram`.
    """
    if scenario is None or isinstance(scenario, (str, os.PathLike)):
        scenario = load_scenario(scenario, overrides=overrides)
    elif overrides:
        scenario = apply_overrides(scenario, overrides)
    built = build_diagram(scenario, rig=rig, control=control, callbacks=callbacks)
    if output is not None:
        os.makedirs(output, exist_ok=True)
        _atomic_write(os.path.join(output, "scenario.yaml"),
                      lambda f: f.write(scenario_to_yaml(scenario)))
    outside = [name for name, given in (("rig", rig is not None), ("control", control is not None),
                                        ("callbacks", bool(callbacks))) if given]
    try:
        results = run_diagram(built, progress=progress)
    except SimulationError as e:
        if output is not None and e.partial is not None:
            e.partial.save(output)
        if e.partial is not None:
            _attach_health(e.partial, built, output)
        raise
    if outside:
        # scenario.yaml does not hold these: say so next to it.
        results.stats["not_in_scenario"] = outside
    if output is not None:
        results.save(output)
    _attach_health(results, built, output)
    return results


def _attach_health(results, built, output) -> None:
    """The run-health verdict as ``results.health`` (and ``health.json`` in ``output``)."""
    from cdpr_drake.health import assess, write_health

    results.health = assess(results, rig=built.rig, scenario=built.scenario)
    if output is not None:
        write_health(results.health, output)
