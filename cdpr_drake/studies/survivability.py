"""Survivability of a wire break: how far the body goes when one wire is lost.

For each wire of the rig, :func:`run_survivability` simulates the scenario (default: the
paper's Section 6) with that wire breaking at ``break_time`` (a ``!WireBreak`` fault,
docs/model.md §13), once with the plain tension optimiser and once with the fault-aware one
(``tension.fault_aware``), for a short ``duration``. From the logs after the break it
reports, per run:

* ``max_position_deviation`` max |p - p_d| [m] and ``max_attitude_deviation`` max angle of
  R_d^T R [rad], ``final_position_deviation`` / ``final_attitude_deviation`` at the end;
* ``first_slack_after`` the time from the break to the first log sample with another wire
  slack [s] (None: none went slack) and ``first_slack_wire``;
* ``min_tension_after`` the lowest actual tension of the remaining wires [N] and
  ``slack_time_after`` how long at least one of them was slack [s];
* the run's health verdict; for the fault-aware run the relaxed minimum tension it used and
  whether a distribution existed at every sample.

and, per wire, ``best_static_min_tension``: the largest minimum tension of the remaining
wires that balance the weight at the home pose with t <= t_max (the max-min LP of
:func:`cdpr_drake.model.tension.fault_tolerant.best_minimum_tension`).

``cdpr-drake faults`` calls it and writes ``survivability.md``, ``survivability.json``,
``survivability.png`` and each run's logs under ``logs/<wire>_<plain|aware>/``; the table
goes between the markers :data:`SURVIVABILITY_START` and :data:`SURVIVABILITY_END` of the
files given to ``--update`` (README.md, docs/model.md).
"""

import copy
import math
import os
import time as _time
from typing import Callable, Optional

import numpy as np

from cdpr_drake.view import plots
from cdpr_drake.studies import report
from cdpr_drake.model.run_series import attitude_errors
from cdpr_drake.sim.health import write_health
from cdpr_drake.systems.faults import WireBreak
from cdpr_drake.model.dynamics import gravity_wrench
from cdpr_drake.model.kinematics import wire_geometry
from cdpr_drake.model.tension.fault_tolerant import best_minimum_tension
from cdpr_drake.scenario.scenario import load_scenario, validate_scenario
from cdpr_drake.sim.simulate import simulate

__all__ = ["SURVIVABILITY_START", "SURVIVABILITY_END", "DEFAULT_BREAK_TIME",
           "DEFAULT_DURATION", "survivability_scenario", "case_metrics",
           "static_min_tensions", "run_survivability", "format_survivability_table",
           "render_survivability_section", "survivability_figure"]

SURVIVABILITY_START = "<!-- survivability-table:start -->"
SURVIVABILITY_END = "<!-- survivability-table:end -->"
#: The break happens after the first ~0.3 s in which the wires settle under the wind.
DEFAULT_BREAK_TIME = 0.5  # s
DEFAULT_DURATION = 1.5  # s
MODES = ("plain", "aware")
MODE_LABELS = {"plain": "plain optimiser", "aware": "fault-aware optimiser"}


def survivability_scenario(base, wire: str, fault_aware: bool, break_time=DEFAULT_BREAK_TIME,
                           duration=DEFAULT_DURATION):
    """A copy of ``base`` whose only fault is ``!WireBreak {wire, time: break_time}``, run for
    ``duration`` [s], with ``tension.fault_aware`` set as given."""
    s = copy.deepcopy(base)
    s.faults = [WireBreak(wire=wire, time=float(break_time))]
    s.duration = float(duration)
    s.tension.fault_aware = bool(fault_aware)
    s.name = f"{base.name}_break_{wire}_{'aware' if fault_aware else 'plain'}"
    if not s.duration > break_time:
        raise ValueError(f"duration {duration} s ends before the break at {break_time} s; give "
                         f"a duration longer than the break time")
    return validate_scenario(s, where=f"survivability run {s.name}")


def case_metrics(results, rig, wire: str, break_time: float) -> dict:
    """The deviation metrics of one run after the break of ``wire`` (see the module doc)."""
    t = np.asarray(results.time)
    after = t >= break_time
    i = list(rig.wire_names).index(wire)
    x, xd = np.asarray(results["aircraft_state"]), np.asarray(results["desired_motion"])
    position = np.linalg.norm(x[:, :3] - xd[:, :3], axis=1)
    attitude = attitude_errors(x[:, 3:7], xd[:, 3:7])
    slack = np.asarray(results["wire_slack"]) > 0.5
    others = np.ones(rig.num_wires, bool)
    others[i] = False
    hits = np.flatnonzero(after & slack[:, others].any(axis=1))
    first, first_wire = None, None
    if hits.size:
        k = hits[0]
        first = float(t[k] - break_time)
        first_wire = [n for n, o, s in zip(rig.wire_names, others, slack[k]) if o and s][0]
    T = np.asarray(results["wire_tension"])[:, others]
    dt = np.diff(t, append=t[-1] + (t[-1] - t[-2] if len(t) > 1 else 0.0))
    out = {
        "max_position_deviation": float(position[after].max()),
        "max_attitude_deviation": float(attitude[after].max()),
        "final_position_deviation": float(position[-1]),
        "final_attitude_deviation": float(attitude[-1]),
        "first_slack_after": first,
        "first_slack_wire": first_wire,
        "min_tension_after": float(T[after].min()),
        "slack_time_after": float(np.sum(dt[after & slack[:, others].any(axis=1)])),
        "broken_wire_max_tension_after": float(np.asarray(
            results["wire_tension"])[t > break_time, i].max(initial=0.0)),
        "verdict": getattr(getattr(results, "health", None), "verdict", None),
    }
    if "fault_status" in results.signals:
        status = np.asarray(results["fault_status"])[after]
        known = status[:, 0] > 0.5
        out["relaxed_min_tension"] = float(status[known, 1].min()) if known.any() else None
        out["distribution_always_existed"] = bool(np.all(status[:, 2] > 0.5))
        out["detected_after"] = (float(t[after][known][0] - break_time) if known.any()
                                 else None)
    return out


def static_min_tensions(rig) -> dict:
    """``{wire: s}``: the best minimum tension [N] of the other wires holding the weight at
    the home pose with t <= t_max (max-min LP)."""
    R = rig.home_rotation()
    J = wire_geometry(rig, rig.home_position, R).J
    F = gravity_wrench(rig, R)
    out = {}
    for i, name in enumerate(rig.wire_names):
        keep = np.arange(rig.num_wires) != i
        out[name] = best_minimum_tension(J[:, keep], F, np.asarray(rig.t_max, float)[keep])[0]
    return out


def run_survivability(scenario=None, output: Optional[str] = None, wires=None,
                      break_time: float = DEFAULT_BREAK_TIME,
                      duration: float = DEFAULT_DURATION,
                      progress_factory: Optional[Callable[[str], Callable]] = None) -> dict:
    """Run the study (2 runs per wire) and return its summary; with ``output``, write the
    table, the JSON, the figure and the logs there."""
    wall0 = _time.perf_counter()
    base = load_scenario() if scenario is None else scenario
    rig = base.load_rig()
    names = list(rig.wire_names) if wires is None else list(wires)
    unknown = [w for w in names if w not in rig.wire_names]
    if unknown:
        raise ValueError(f"--wires names {unknown}, not wires of the rig {rig.name!r}; use "
                         f"some of {list(rig.wire_names)}")
    static = static_min_tensions(rig)
    rows = []
    for wire in names:
        row = {"wire": wire, "best_static_min_tension": static[wire]}
        for mode in MODES:
            s = survivability_scenario(base, wire, mode == "aware", break_time, duration)
            progress = (None if progress_factory is None
                        else progress_factory(f"break {wire}, {mode}"))
            results = simulate(s, rig=rig, progress=progress)
            if output is not None:
                folder = os.path.join(output, "logs", f"{wire}_{mode}")
                results.save(folder)
                write_health(results.health, folder)
            row[mode] = case_metrics(results, rig, wire, break_time)
            row[mode]["health_fired"] = [c.name for c in results.health.fired]
        rows.append(row)
    summary = {"scenario": base.name, "criterion": type(base.tension.criterion).__name__,
               "break_time": float(break_time), "duration": float(duration),
               "detection_delay": float(base.tension.fault_detection_delay),
               "wire_names": list(rig.wire_names), "rows": rows,
               "units": "SI: m, rad, s, N", "wall_time": _time.perf_counter() - wall0}
    if output is not None:
        os.makedirs(output, exist_ok=True)
        report.write_json(os.path.join(output, "survivability.json"), summary)
        summary["figure"] = "survivability.png"
        survivability_figure(summary, os.path.join(output, "survivability.png"))
        report._atomic_text(os.path.join(output, "survivability.md"),
                            render_survivability_section(summary) + "\n")
    return summary


def _mm(x):
    return "—" if x is None else f"{1e3 * x:.1f}"


def _deg(x):
    return "—" if x is None else f"{math.degrees(x):.1f}"


def _ms(x):
    return "none" if x is None else f"{1e3 * x:.0f}"


def format_survivability_table(summary) -> str:
    """The Markdown table, one row per wire lost: plain / fault-aware optimiser."""
    header = ("| Wire lost | best min tension of the others, static [N] | max \\|p − p_d\\| "
              "[mm] | max attitude error [°] | first other wire slack after [ms] | others slack "
              "for [s] | final \\|p − p_d\\| [mm] | final attitude error [°] | verdict |\n"
              "|---|---:|---:|---:|---:|---:|---:|---:|---|")
    lines = [header]
    for r in summary["rows"]:
        p, a = r["plain"], r["aware"]
        lines.append(
            f"| {r['wire']} | {round(r['best_static_min_tension'], 2) + 0.0:.2f} | "
            f"{_mm(p['max_position_deviation'])} / {_mm(a['max_position_deviation'])} | "
            f"{_deg(p['max_attitude_deviation'])} / {_deg(a['max_attitude_deviation'])} | "
            f"{_ms(p['first_slack_after'])} / {_ms(a['first_slack_after'])} | "
            f"{p['slack_time_after']:.2f} / {a['slack_time_after']:.2f} | "
            f"{_mm(p['final_position_deviation'])} / {_mm(a['final_position_deviation'])} | "
            f"{_deg(p['final_attitude_deviation'])} / {_deg(a['final_attitude_deviation'])} | "
            f"{p['verdict']} / {a['verdict']} |")
    return "\n".join(lines)


def render_survivability_section(summary) -> str:
    """The Markdown block between the survivability markers: what was run, the table."""
    text = [f"One wire breaks at t = {summary['break_time']:g} s of scenario "
            f"`{summary['scenario']}` ({summary['criterion']}), simulated to "
            f"{summary['duration']:g} s; each cell is *plain optimiser / fault-aware "
            f"optimiser* (detection delay {summary['detection_delay']:g} s), deviations after "
            f"the break. Regenerate with `cdpr-drake faults --update README.md --update "
            f"docs/model.md`.", "", format_survivability_table(summary)]
    return "\n".join(text)


def survivability_figure(summary, path) -> str:
    """Grouped bars per wire: max position [mm] and attitude [°] deviation, both modes."""
    fig, (ax1, ax2) = plots.new_figure(2)
    rows = summary["rows"]
    x = np.arange(len(rows))
    for j, mode in enumerate(MODES):
        pos = [1e3 * r[mode]["max_position_deviation"] for r in rows]
        att = [math.degrees(r[mode]["max_attitude_deviation"]) for r in rows]
        ax1.bar(x + (j - 0.5) * 0.38, pos, 0.38, label=MODE_LABELS[mode])
        ax2.bar(x + (j - 0.5) * 0.38, att, 0.38, label=MODE_LABELS[mode])
    ax1.set_ylabel("max |p − p_d| [mm]")
    ax2.set_ylabel("max attitude error [°]")
    ax1.set_title(f"One wire lost at t = {summary['break_time']:g} s ({summary['scenario']})",
                  fontsize=10)
    ax2.set_xticks(x, [r["wire"] for r in rows])
    ax2.set_xlabel("wire lost")
    for ax in (ax1, ax2):
        ax.grid(True, axis="y", alpha=0.3)
    ax1.legend(fontsize=8)
    return plots.save_figure(fig, path)
