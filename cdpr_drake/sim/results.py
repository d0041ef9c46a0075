"""A run's logs: :class:`Results` (also ``cdpr_drake.Results``), saved to and loaded from a run
folder.

:class:`Results` holds the time vector and every logged signal as a named (n_samples, width)
array, with column names, the scenario that produced it (as YAML text, serialised *before* the
run, so that a finished run can never fail on it), the simulator's statistics and ``complete``:
whether the run reached its end, and the run-health verdict (``health.json``,
:mod:`cdpr_drake.sim.health`). :mod:`cdpr_drake.sim.run_folder` describes the files.
"""

import json
import os
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Optional

import numpy as np

from cdpr_drake.scenario.scenario import Scenario, scenario_from_yaml
from cdpr_drake.sim.run_folder import (
    COMPLETE_MARKER, LOG_STREAM, OutputError, atomic_write, describe_leftovers, leftovers,
    read_log_stream, unreadable)

if TYPE_CHECKING:
    from cdpr_drake.sim.health import HealthReport

__all__ = ["Results", "signal_columns"]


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
        "measured_tension": w, "sensor_tension": w, "measured_angle": [f"theta_{n}" for n in w],
        "estimated_aero_wrench": wrench, "estimated_motion": motion, "length_residual": w,
        "aircraft_acceleration": ["ax", "ay", "az", "alphax", "alphay", "alphaz"],
        "measured_acceleration": ["fx", "fy", "fz", "alphax", "alphay", "alphaz"],
    }


@dataclass
class Results:
    """Logged signals of one run. ``results["wire_tension"]`` is an (n, m) array.

    ``complete`` is False for a run that did not reach its end (stopped early, interrupted,
    failed); ``stats`` then says why (``"stopped"``, ``"interrupted"`` or ``"failed"``).
    ``health`` is the run-health verdict (:class:`cdpr_drake.sim.health.HealthReport`), or None
    when none was assessed (loaded from a folder without ``health.json``: ``stats["health"]``
    then says so).
    """

    time: np.ndarray
    signals: dict
    columns: dict
    scenario_yaml: str
    stats: dict = field(default_factory=dict)
    complete: bool = True
    health: Optional["HealthReport"] = field(default=None, repr=False, compare=False)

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

    def save(self, folder, *, marker: bool = True) -> str:
        """Write logs.npz, logs_columns.json, scenario.yaml and stats.json into ``folder``,
        and the completion marker ``COMPLETE`` last when the run is complete and ``marker``
        (a marker of an earlier run there is removed first; ``marker=False`` leaves it to
        the caller, who adds files first). A ``logs.stream`` there is removed only once
        ``logs.npz`` is on the disk: a disk error on the final write keeps the samples
        loadable. Disk errors raise OutputError naming the file."""
        folder = os.fspath(folder)
        _remove(folder, COMPLETE_MARKER)
        arrays = {"time": self.time, **{k: v for k, v in self.signals.items()}}
        atomic_write(os.path.join(folder, "logs.npz"),
                     lambda f: np.savez_compressed(f, **arrays), binary=True)
        _remove(folder, LOG_STREAM)
        atomic_write(os.path.join(folder, "logs_columns.json"),
                     lambda f: json.dump(self.columns, f, indent=1))
        atomic_write(os.path.join(folder, "scenario.yaml"), lambda f: f.write(self.scenario_yaml))
        self._save_stats(folder)
        if self.complete and marker:
            self._mark_complete(folder)
        return folder

    def _save_stats(self, folder):
        stats = {**self.stats, "complete": bool(self.complete)}
        atomic_write(os.path.join(folder, "stats.json"),
                     lambda f: json.dump(stats, f, indent=1, default=float))

    @staticmethod
    def _mark_complete(folder):
        atomic_write(os.path.join(folder, COMPLETE_MARKER),
                     lambda f: f.write("the run reached its end; its files are whole\n"))

    def save_csv(self, path, signals=None) -> str:
        """One CSV with a ``time`` column and ``signal.column`` headers (all signals by default)."""
        names = sorted(self.signals) if signals is None else list(signals)
        header = ["time"] + [f"{s}.{c}" for s in names for c in self.columns[s]]
        data = np.column_stack([self.time] + [self.signals[s] for s in names])
        atomic_write(path, lambda f: np.savetxt(f, data, delimiter=",", header=",".join(header),
                                                comments=""))
        return path

    @classmethod
    def load(cls, folder) -> "Results":
        """The Results saved in ``folder``: a finished run, or the logs a run left when it was
        stopped, interrupted, failed or killed (then ``complete`` is False), with its
        ``health`` from ``health.json`` (None, and a note in ``stats["health"]``, without)."""
        folder = os.fspath(folder)
        if not os.path.isdir(folder):
            raise FileNotFoundError(f"run folder {folder!r} does not exist (or is not a folder)")
        path = lambda name: os.path.join(folder, name)  # noqa: E731
        left = leftovers(folder)
        for name in ("scenario.yaml", "logs_columns.json"):
            if not os.path.exists(path(name)):
                mine = [n for n in left if n.startswith(name + ".partial-")]
                why = (f"; it holds {describe_leftovers(mine)}" if mine else
                       f"; it holds leftovers: {describe_leftovers(left)}" if left else "")
                raise FileNotFoundError(f"run folder {folder!r} has no {name}: it is not a run "
                                        f"folder, or its run stopped before logging "
                                        f"began{why}")
        columns = _read_columns(folder)
        with open(path("scenario.yaml")) as f:
            scenario_yaml = f.read()
        stats = {}
        if os.path.exists(path("stats.json")):
            stats = _read_json(folder, "stats.json", dict, "an object of statistics")
        complete = os.path.exists(path(COMPLETE_MARKER))
        if os.path.exists(path("logs.npz")):
            time, arrays = _read_logs(folder, columns)
        elif os.path.exists(path(LOG_STREAM)):  # the run was killed: what it had appended
            time, arrays = read_log_stream(path(LOG_STREAM), columns)
            stats.setdefault("killed", {"time": float(time[-1]) if time.size else None})
        else:
            raise FileNotFoundError(f"run folder {folder!r} has no logs (logs.npz or "
                                    f"{LOG_STREAM}): its run stopped before logging began")
        stats["complete"] = complete
        if left:
            stats["leftovers"] = (f"{describe_leftovers(left)}; the other files are whole, "
                                  f"delete the leftovers")
        from cdpr_drake.sim.health import HEALTH_FILE, read_health

        try:
            health = read_health(folder)
        except (ValueError, KeyError, TypeError) as e:
            raise unreadable(folder, HEALTH_FILE, f"not a health verdict: {e}") from None
        if health is None:
            stats["health"] = (f"no health.json in {folder}: the run ended before its verdict "
                               f"was written (killed, or an older run); assess it with "
                               f"cdpr_drake.sim.health.assess(results)")
        return cls(time, arrays, columns, scenario_yaml, stats, complete, health)


def _remove(folder, name) -> None:
    """Create ``folder`` if missing and remove its file ``name`` if present."""
    try:
        os.makedirs(folder, exist_ok=True)
        os.unlink(os.path.join(folder, name))
    except FileNotFoundError:
        pass
    except OSError as e:
        raise OutputError(f"cannot write in {folder}: {e.strerror}; choose another "
                          f"folder") from None


def _read_json(folder, name, kind, what):
    try:
        with open(os.path.join(folder, name), encoding="utf-8") as f:
            data = json.load(f)
    except (ValueError, UnicodeDecodeError) as e:  # JSONDecodeError is a ValueError
        raise unreadable(folder, name, f"not JSON: {e}") from None
    if not isinstance(data, kind):
        raise unreadable(folder, name, f"holds a {type(data).__name__}, not {what}")
    return data


def _read_columns(folder) -> dict:
    """``logs_columns.json``: {signal: [column names]}."""
    columns = _read_json(folder, "logs_columns.json", dict,
                         "an object of signal names and their column names")
    for name, cols in columns.items():
        if not (isinstance(cols, list) and all(isinstance(c, str) for c in cols)):
            raise unreadable(folder, "logs_columns.json",
                             f"signal {name!r} has {cols!r}, not a list of column names")
    return columns


def _read_logs(folder, columns) -> tuple:
    """``(time, {signal: (n, width)})`` from ``logs.npz``, checked against ``columns``."""
    import zipfile
    import zlib

    try:
        with np.load(os.path.join(folder, "logs.npz")) as z:
            arrays = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, zlib.error, EOFError, ValueError, OSError) as e:
        raise unreadable(folder, "logs.npz", f"not a whole NumPy archive: {e}") from None
    time = arrays.pop("time", None)
    if time is None or time.ndim != 1:
        raise unreadable(folder, "logs.npz", "no time array")
    for name, data in arrays.items():
        width = len(columns.get(name, ()))
        if data.shape != (time.shape[0], width):
            raise unreadable(folder, "logs.npz",
                             f"signal {name!r} has shape {data.shape}, but logs_columns.json "
                             f"gives {time.shape[0]} samples of {width} columns")
    return time, arrays
