"""``cdpr-drake bench``: every part of the benchmark in one run (:func:`main`)."""

from __future__ import annotations

import copy
import os
import platform
import sys
import time

from cdpr_drake.bench.batch_api import batch_benchmark
from cdpr_drake.bench.blocks import block_timings, time_budget
from cdpr_drake.bench.first_run import first_run_timings
from cdpr_drake.bench.long_run import long_run_memory
from cdpr_drake.bench.manoeuvre import (
    fastest_within, manoeuvre_benchmark, plot_work_precision, reference_runs, work_precision)
from cdpr_drake.bench.report import (
    PERFORMANCE_RECORD, format_report, target_table, write_results)
from cdpr_drake.bench.settings import (
    QUICK_CONFIGS, REFERENCE_SETTING, WORK_PRECISION_CONFIGS, fast_setting)
from cdpr_drake.bench.sweep_runs import sweep_benchmark
from cdpr_drake.bench.tension_solvers import tension_benchmark

__all__ = ["main", "machine"]


def machine() -> dict:
    """The machine and the versions the figures were measured with."""
    import numpy

    try:
        from importlib.metadata import version

        drake = version("drake")
    except Exception:  # pragma: no cover - not installed from a wheel
        drake = "unknown"
    return {"python": platform.python_version(), "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(), "drake": drake, "numpy": numpy.__version__,
            "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None}


def main(output_folder="results/bench", quick=False, progress_factory=None,
         scenario=None, stream=None) -> dict:
    """Run the benchmark, print the report, write ``bench.json`` and
    ``work_precision.png`` into ``output_folder``; return the results dict.

    ``quick``: a 1-s manoeuvre, three integrator settings, 200 poses for the tension
    block, N = 1e4 for the batch API, a 2-run sweep, no 60-s run and no fresh-process
    timing (a smoke test, not the
    benchmark).
    ``progress_factory(label)`` returns a callable ``(done, total)`` shown while each
    simulation runs (e.g. :class:`cdpr_drake.cli.ProgressBar`).
    """
    from cdpr_drake.scenario.scenario import load_scenario

    stream = sys.stdout if stream is None else stream
    os.makedirs(output_folder, exist_ok=True)
    base = load_scenario() if scenario is None else copy.deepcopy(scenario)
    if quick:
        base.duration = min(base.duration, 1.0)
    rig = base.load_rig()
    t_start = time.perf_counter()
    results = {"machine": machine(), "quick": bool(quick), "scenario": base.name,
               "duration": base.duration,
               "reference_integrator": REFERENCE_SETTING.describe()}
    refs, ref_stats = reference_runs(base, progress_factory=progress_factory)
    results["reference_stats"] = ref_stats
    configs = QUICK_CONFIGS if quick else WORK_PRECISION_CONFIGS
    rows = work_precision(base, refs["stiffness"], configs, progress_factory)
    results["work_precision"] = rows
    best = fastest_within(rows, 1.0)
    results["fastest_within_1_percent"] = best["name"] if best else None
    results["work_precision_png"] = plot_work_precision(
        rows, os.path.join(output_folder, "work_precision.png"), base.duration)
    # The two settings the targets are set for: the scenario's own (explicit, error-controlled) and
    # the shipped fast path's.
    settings = {"default": None, "fast": fast_setting()}
    results["manoeuvre"] = manoeuvre_benchmark(base, refs, settings,
                                               progress_factory=progress_factory,
                                               repeats=1 if quick else 3)
    results["tension_block"] = tension_benchmark(base, rig, 200 if quick else 1000,
                                                 repeats=2 if quick else 5)
    results["batch"] = batch_benchmark(rig, 10000 if quick else 100000,
                                       repeats=2 if quick else 5)
    results["blocks"] = block_timings(base, n=500 if quick else 2000,
                                      repeats=3 if quick else 5)
    results["time_budget"] = {key: time_budget(e, results["blocks"], base)
                              for key, e in results["manoeuvre"].items()
                              if e["criterion"] == "stiffness" and "wall_time" in e}
    sweep_base = copy.deepcopy(base)
    if quick:
        sweep_base.duration = min(sweep_base.duration, 0.2)
    results["sweep"] = sweep_benchmark(sweep_base, runs=2 if quick else 8,
                                       workers=(1, 2))
    results["optimisation_log"] = PERFORMANCE_RECORD
    if not quick:
        results["long_run"] = long_run_memory(60.0)
        results["first_run"] = first_run_timings()
    results["targets"] = target_table(results)
    results["bench_wall_time"] = time.perf_counter() - t_start
    write_results(os.path.join(output_folder, "bench.json"), results)
    print(format_report(results), file=stream)
    print(f"\nwritten: {os.path.join(os.path.abspath(output_folder), 'bench.json')}, "
          f"{os.path.abspath(results['work_precision_png'])}", file=stream)
    return results
