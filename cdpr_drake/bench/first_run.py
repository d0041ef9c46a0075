"""Part 8 of the benchmark: what a user waits for in a fresh Python process -- the import of
the package, the first ``cd.simulate`` of the paper scenario (loading the compiled formulas from
numba's disk cache, building the diagram, the run) and a second, warm one."""

from __future__ import annotations

import json
import time

from cdpr_drake.bench.long_run import run_in_fresh_process

__all__ = ["first_run_timings"]


def run_child(scenario_name, overrides, t0):  # pragma: no cover - runs in a subprocess
    """The child process of :func:`first_run_timings`, started at ``t0`` (``perf_counter``,
    before this module and the package were imported): time, print one ``BENCH-JSON`` line."""
    import cdpr_drake as cd

    t1 = time.perf_counter()
    first = cd.simulate(scenario_name, overrides=overrides)
    t2 = time.perf_counter()
    second = cd.simulate(scenario_name, overrides=overrides)
    t3 = time.perf_counter()
    print("BENCH-JSON " + json.dumps({
        "import_s": t1 - t0, "first_simulate_s": t2 - t1, "warm_simulate_s": t3 - t2,
        "first_run_wall_time_s": first.stats["wall_time"],
        "warm_run_wall_time_s": second.stats["wall_time"],
        "complete": bool(first.complete and second.complete)}))


def first_run_timings(scenario_name="paper_section6", overrides=(), timeout=600) -> dict:
    """Wall times [s] in a fresh process: ``import_s`` (``import cdpr_drake``),
    ``first_simulate_s`` and ``warm_simulate_s`` (two ``cd.simulate(scenario_name)`` calls,
    set-up included; ``overrides`` as :func:`cdpr_drake.sim.simulate`'s),
    ``first_run_wall_time_s`` / ``warm_run_wall_time_s`` (the simulator's part of each) and
    ``first_call_extra_s`` (first minus warm). The compiled formulas are expected in numba's
    disk cache (the rest of the benchmark has loaded them by then); a cold cache adds the
    one-off compilation."""
    code = ("import time; t0 = time.perf_counter(); "
            "from cdpr_drake.bench.first_run import run_child; "
            f"run_child({scenario_name!r}, {tuple(overrides)!r}, t0)")
    out = run_in_fresh_process(code, timeout, "the fresh-process run")
    out["scenario"] = scenario_name
    out["first_call_extra_s"] = out["first_simulate_s"] - out["warm_simulate_s"]
    return out
