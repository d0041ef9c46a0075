"""Parts 1 and 2 of the benchmark: the paper's manoeuvre with the full diagram, and
work-precision of Drake's integrators, each run's accuracy against a reference run.

A run (:func:`run_timed`) builds the whole diagram (:func:`cdpr_drake.sim.diagram.build_diagram`,
loggers included) and simulates it; its stats are the simulator's (wall time, steps,
derivative evaluations, real-time factor), microseconds per derivative evaluation (wall /
evaluations: everything the run does, divided by the evaluations) and its peak memory
(:class:`~cdpr_drake.bench.memory.MemoryProbe`).

Accuracy (:func:`accuracy_against`) compares two runs of the same scenario on their common
log times: the relative difference of the pitch, X and Z tracking-error RMS
(:func:`cdpr_drake.model.run_series.tracking_errors`: actual minus desired, world frame, pitch
in rad, X and Z of O' in m), max |pitch - pitch_ref| and max |p - p_ref|, and the pitch error's
pointwise difference max_t |e(t) - e_ref(t)| in percent of max_t |e_ref(t)|, over the whole
run and from 0.5 s on (after the wires' settling transient).
"""

from __future__ import annotations

import math

import numpy as np

from cdpr_drake.bench.memory import MemoryProbe
from cdpr_drake.bench.settings import (
    REFERENCE_SETTING, WORK_PRECISION_CONFIGS, configure, describe_config, with_criterion)
from cdpr_drake.model.run_series import tracking_errors
from cdpr_drake.studies.metrics import rms

__all__ = ["run_timed", "accuracy_against", "meets_limits", "reference_runs",
           "manoeuvre_benchmark", "work_precision", "fastest_within", "plot_work_precision",
           "SETTLING_TIME"]

#: The wires' settling transient after the start [s] (docs/model.md §11): pointwise accuracy
#: is also reported from this time on.
SETTLING_TIME = 0.5


def _progress(progress_factory, label):
    return None if progress_factory is None else progress_factory(label)


def accuracy_against(results, reference) -> dict:
    """Accuracy of ``results`` against ``reference`` (both Results of the same scenario)
    on their common log times: RMS of the pitch, X, Z and position (|p - p_d|) tracking
    errors of both, the relative RMS differences [%], max |pitch - pitch_ref| [rad] and
    max |p - p_ref| [m]. ``max_rms_diff_percent`` is the largest of the pitch, X and Z
    differences, inf when a run diverged or no log time is common.
    ``pitch_pointwise_percent``: max |e - e_ref| / max |e_ref| [%] of the pitch tracking
    error e over the common times; ``pitch_pointwise_after_0_5s_percent`` the same from
    :data:`SETTLING_TIME` on (same denominator)."""
    t, tr = results.time, reference.time
    j = np.searchsorted(tr, t - 1e-9)
    jc = np.minimum(j, len(tr) - 1)
    ok = (j < len(tr)) & (np.abs(tr[jc] - t) <= 1e-9 * max(1.0, float(np.max(np.abs(t)))))
    i, j = np.flatnonzero(ok), jc[ok]
    e, er = (dict(tracking_errors(r), position=_position_error(r)) for r in (results, reference))
    out = {"common_samples": int(i.size)}
    worst = 0.0
    for k in ("pitch", "x", "z", "position"):
        a, b = (rms(e[k][i]), rms(er[k][j])) if i.size else (math.nan, math.nan)
        rel = abs(a - b) / b * 100.0 if b > 0 else (0.0 if a == b else float("inf"))
        out[f"{k}_err_rms"] = a
        out[f"{k}_err_rms_reference"] = b
        out[f"{k}_err_rms_diff_percent"] = rel
        if k != "position":
            worst = max(worst, rel) if math.isfinite(rel) else float("inf")
    out["max_rms_diff_percent"] = worst
    scale = float(np.max(np.abs(er["pitch"][j]))) if i.size else math.nan
    gap = np.abs(e["pitch"][i] - er["pitch"][j])
    late = tr[j] >= tr[0] + SETTLING_TIME
    out["pitch_pointwise_percent"] = (100.0 * float(np.max(gap)) / scale
                                      if i.size and scale > 0 else math.inf)
    out["pitch_pointwise_after_0_5s_percent"] = (100.0 * float(np.max(gap[late])) / scale
                                                 if late.any() and scale > 0 else math.inf)
    pitch = results["aircraft_rpy"][i, 1] - reference["aircraft_rpy"][j, 1]
    out["max_pitch_diff"] = float(np.max(np.abs(pitch))) if i.size else float("nan")
    dp = results["aircraft_state"][i, 0:3] - reference["aircraft_state"][j, 0:3]
    out["max_position_diff"] = float(np.max(np.linalg.norm(dp, axis=1))) if i.size else \
        float("nan")
    if not (np.all(np.isfinite(results["aircraft_state"][i])) and math.isfinite(worst)):
        out["max_rms_diff_percent"] = float("inf")
        out["pitch_pointwise_percent"] = out["pitch_pointwise_after_0_5s_percent"] = math.inf
    return out


def meets_limits(accuracy: dict, limits: dict) -> bool:
    """True when every ``key: limit`` of ``limits`` holds in ``accuracy`` (value <= limit)."""
    return bool(accuracy) and all(accuracy.get(k, math.inf) <= v for k, v in limits.items())


def _position_error(results):
    """|p - p_d| of O' along a run [m]."""
    d = results["aircraft_state"][:, 0:3] - results["desired_motion"][:, 0:3]
    return np.linalg.norm(d, axis=1)


def run_timed(scenario, progress=None):
    """Build and run ``scenario`` with its memory measured: (Results, stats dict).

    The stats are the simulator's (wall_time, steps, derivative_evaluations,
    realtime_factor, ...) plus ``us_per_derivative`` (wall / evaluations) and the memory
    fields; a failed run (diverging integrator) gives (None, stats with ``error``)."""
    from cdpr_drake.sim.diagram import build_diagram
    from cdpr_drake.sim.simulate import SimulationError, run_diagram

    with MemoryProbe() as mem:
        built = build_diagram(scenario)
        try:
            with np.errstate(all="ignore"):
                res = run_diagram(built, progress=progress)
            stats = dict(res.stats)
        except SimulationError as e:
            res = None
            stats = dict(e.partial.stats) if e.partial is not None else {}
            stats["error"] = str(e).splitlines()[0][:300]
    stats.update(mem.result)
    evals = stats.get("derivative_evaluations") or 0
    stats["us_per_derivative"] = stats.get("wall_time", float("nan")) * 1e6 / evals if evals \
        else float("nan")
    return res, stats


def reference_runs(scenario, criteria=("stiffness", "min_tension"), progress_factory=None):
    """The tight-tolerance (:data:`REFERENCE_SETTING`) Results and stats per criterion."""
    refs, stats = {}, {}
    for crit in criteria:
        s = configure(with_criterion(scenario, crit), REFERENCE_SETTING)
        res, st = run_timed(s, _progress(progress_factory, f"reference {crit}"))
        if res is None:
            raise RuntimeError(f"the reference run ({crit}) failed: {st.get('error')}")
        refs[crit] = res
        stats[crit] = {"integrator": describe_config(s), **st}
    return refs, stats


def manoeuvre_benchmark(scenario, references: dict, settings=None, criteria=("stiffness",
                        "min_tension"), progress_factory=None, repeats=3) -> dict:
    """Part 1: the manoeuvre for each criterion and integrator setting, with accuracy.

    ``references`` maps criterion -> reference Results; ``settings`` maps a label to an
    :class:`IntegratorSetting` or None (the scenario's own settings). Each run is repeated
    ``repeats`` times; the entry is the fastest (a shared machine only ever adds time) and
    ``wall_times`` lists them all. A label of :data:`~cdpr_drake.bench.settings.ACCURACY_LIMITS`
    gets ``accuracy_ok``: whether its run meets those limits.
    """
    from cdpr_drake.bench.settings import ACCURACY_LIMITS

    settings = {"default": None} if settings is None else settings
    out = {}
    for label, setting in settings.items():
        for crit in criteria:
            s = with_criterion(scenario, crit)
            if setting is not None:
                s = configure(s, setting)
            runs = [run_timed(s, _progress(progress_factory, f"{crit} ({label})"))
                    for _ in range(max(1, int(repeats)))]
            res, stats = min(runs, key=lambda r: r[1].get("wall_time", float("inf")))
            entry = {"criterion": crit, "setting": label, "log_period": s.log_period,
                     "log_mode": s.log_mode,
                     "error_control": bool(s.simulator_config.use_error_control),
                     **stats, "integrator_class": stats.get("integrator"),
                     "integrator": describe_config(s),
                     "wall_times": [r[1].get("wall_time", float("nan")) for r in runs]}
            if res is not None:
                entry["accuracy"] = accuracy_against(res, references[crit])
            if label in ACCURACY_LIMITS:
                entry["accuracy_limits"] = ACCURACY_LIMITS[label]
                entry["accuracy_ok"] = meets_limits(entry.get("accuracy", {}),
                                                    ACCURACY_LIMITS[label])
            out[f"{crit}/{label}"] = entry
    return out


def work_precision(scenario, reference, configs=WORK_PRECISION_CONFIGS,
                   progress_factory=None) -> list:
    """Part 2: one row per setting: wall time, evaluations, steps, errors vs ``reference``.
    A row is ``stable`` when its run finished with finite errors and pitch within 0.1 rad
    of the reference's."""
    rows = []
    for cfg in configs:
        res, stats = run_timed(configure(scenario, cfg),
                               _progress(progress_factory, f"work-precision {cfg.name}"))
        row = {"name": cfg.name, "integrator": cfg.describe(), **stats}
        if res is not None:
            row.update(accuracy_against(res, reference))
        else:
            row.update(max_rms_diff_percent=float("inf"), max_pitch_diff=float("nan"),
                       max_position_diff=float("nan"))
        row["stable"] = res is not None and math.isfinite(row["max_rms_diff_percent"]) and \
            row["max_pitch_diff"] < 0.1
        rows.append(row)
    return rows


def fastest_within(rows, percent=1.0):
    """The row with the least wall time whose pitch, X and Z RMS are all within
    ``percent`` of the reference (None if no row is)."""
    ok = [r for r in rows if r.get("stable") and r["max_rms_diff_percent"] < percent]
    return min(ok, key=lambda r: r["wall_time"]) if ok else None


def plot_work_precision(rows, path, duration=4.0) -> str:
    """Wall time against max |pitch - pitch_ref| and max |p - p_ref| (log-log), PNG."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 4.5), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    good = [r for r in rows if r.get("stable")]
    for ax, key, label in ((axes[0], "max_pitch_diff", "max |pitch - pitch_ref| [rad]"),
                           (axes[1], "max_position_diff", "max |p - p_ref| [m]")):
        for r in good:
            err = max(r[key], 1e-16)
            marker = "o" if r["max_rms_diff_percent"] < 1.0 else "x"
            ax.loglog(err, r["wall_time"], marker)
            ax.annotate(r["name"], (err, r["wall_time"]), fontsize=6,
                        xytext=(3, 2), textcoords="offset points")
        ax.set_xlabel(label)
        ax.set_ylabel("wall time [s]")
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"Work-precision, the paper's manoeuvre ({duration:g} s; o: pitch, X, Z "
                 f"error RMS all within 1 % of the reference's, x: not)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    return path
