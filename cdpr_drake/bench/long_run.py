"""Part 6 of the benchmark: a long simulation in a fresh Python process, for its peak memory
(the logs grow with the simulated time; the interpreter and Drake are counted too)."""

from __future__ import annotations

import copy
import json
import subprocess
import sys

from cdpr_drake.bench.memory import maxrss_kb, status_kb
from cdpr_drake.bench.settings import WORK_PRECISION_CONFIGS, configure

__all__ = ["long_run_scenario", "long_run_memory"]


def long_run_scenario(duration=60.0, scenario=None):
    """The paper's scenario stretched to ``duration`` s: the pitch ramp is slowed so that it
    sweeps the same angles (+6 to -10 deg) over the longer time (at the paper's rate the
    body would reach pitch -90 deg, a singular pose, at t = 24 s)."""
    from cdpr_drake.scenario.scenario import PitchRampTrajectory, load_scenario

    s = load_scenario() if scenario is None else copy.deepcopy(scenario)
    if isinstance(s.trajectory, PitchRampTrajectory):
        s.trajectory.beta_rate *= s.duration / float(duration)
    s.duration = float(duration)
    return s


def run_child(duration, setting_name=None):  # pragma: no cover - runs in a subprocess
    """The child process of :func:`long_run_memory`: run, print one ``BENCH-JSON`` line."""
    from cdpr_drake.bench.manoeuvre import run_timed

    s = long_run_scenario(duration)
    if setting_name:
        s = configure(s, _SETTINGS[setting_name])
    before = status_kb("VmHWM") or maxrss_kb()      # the peak so far (imports)
    res, stats = run_timed(s)
    # The whole process's peak: imports, then build and run. (ru_maxrss is not used: on
    # Linux it also counts the forked image of the parent before exec.)
    stats["process_peak_rss_mb"] = max(before, status_kb("VmHWM") or maxrss_kb()) / 1024.0
    stats["log_samples"] = int(len(res.time)) if res is not None else 0
    print("BENCH-JSON " + json.dumps(stats, default=float))


_SETTINGS = {c.name: c for c in WORK_PRECISION_CONFIGS}


def long_run_memory(duration=60.0, setting_name=None, timeout=3600) -> dict:
    """Simulate ``duration`` s of :func:`long_run_scenario` in a fresh Python process and
    return its stats with ``process_peak_rss_mb`` (the whole process's peak RSS:
    interpreter, Drake, diagram and logs) and ``log_samples``. ``setting_name``: a name
    of :data:`WORK_PRECISION_CONFIGS`, or None for the scenario's own integrator."""
    if setting_name is not None and setting_name not in _SETTINGS:
        raise ValueError(f"setting_name is {setting_name!r}; use None (the scenario's "
                         f"integrator) or one of {tuple(_SETTINGS)}")
    code = ("from cdpr_drake.bench.long_run import run_child; "
            f"run_child({float(duration)!r}, {setting_name!r})")
    out = run_in_fresh_process(code, timeout, "the long run")
    out["duration"] = float(duration)
    out["setting"] = setting_name or "scenario"
    return out


def run_in_fresh_process(code, timeout, what) -> dict:
    """Run ``code`` in a new Python process; return the dict of its ``BENCH-JSON`` line.
    Raises RuntimeError naming ``what`` and the child's last error line when it has none."""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=timeout)
    for line in proc.stdout.splitlines():
        if line.startswith("BENCH-JSON "):
            return json.loads(line[len("BENCH-JSON "):])
    raise RuntimeError(f"{what} failed (exit {proc.returncode}): "
                       f"{proc.stderr.strip().splitlines()[-1:] or proc.stdout[-300:]}")
