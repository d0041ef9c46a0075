"""Part 7 of the benchmark: runs per minute of ``cdpr-drake sweep`` on a local Dask cluster.

:func:`sweep_benchmark` runs the same sweep (``runs`` airspeeds of the scenario) with each
worker count, twice, into fresh folders:

* *cold*: the whole :func:`cdpr_drake.studies.sweep.sweep` call with ``workers=n``, as a user runs
  it: the LocalCluster's start, each worker's first run importing Drake and loading the
  compiled formulas, the runs and the table (no figures);
* *warm*: the same sweep sent to a cluster of ``n`` workers already started and warmed by a
  0.01-s simulation each (``scheduler=`` its address): the runs' own rate.
"""

from __future__ import annotations

import os
import tempfile
import time

__all__ = ["sweep_benchmark"]


def _warm_up():  # pragma: no cover - runs in a Dask worker
    from cdpr_drake.scenario.scenario import load_scenario
    from cdpr_drake.sim.simulate import simulate

    simulate(load_scenario(overrides=["duration=0.01"]))
    return os.getpid()


def sweep_benchmark(scenario, runs=8, workers=(1, 2)) -> dict:
    """For each worker count: wall time and runs per minute of a ``runs``-run sweep of
    ``scenario`` (airspeeds spread over 25-35 m/s), cold and on a warm cluster; how many
    rows finished ``ok``."""
    from distributed import Client, LocalCluster
    from pydrake.common.yaml import yaml_load

    from cdpr_drake.scenario.scenario import scenario_to_yaml
    from cdpr_drake.studies.sweep import sweep

    base = yaml_load(data=scenario_to_yaml(scenario))
    speeds = [25.0 + 10.0 * k / max(1, runs - 1) for k in range(runs)]
    spec = {"base": base, "grid": {"wind.airspeed": speeds}}
    out = {"runs": runs, "duration": scenario.duration, "by_workers": {}}
    for n in workers:
        entry = {}
        with tempfile.TemporaryDirectory(prefix="cdpr-sweep-bench-") as folder:
            start = time.perf_counter()
            cold = sweep(spec, os.path.join(folder, "cold"), workers=n, figures=False)
            entry["cold_wall_time"] = time.perf_counter() - start
            with LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                              dashboard_address=":0") as cluster, Client(cluster) as client:
                client.run(_warm_up)
                start = time.perf_counter()
                warm = sweep(spec, os.path.join(folder, "warm"),
                             scheduler=cluster.scheduler_address, figures=False)
                entry["warm_wall_time"] = time.perf_counter() - start
        entry["cold_runs_per_minute"] = 60.0 * runs / entry["cold_wall_time"]
        entry["warm_runs_per_minute"] = 60.0 * runs / entry["warm_wall_time"]
        entry["ok_runs"] = min(sum(r.get("status") == "ok" for r in cold.rows),
                               sum(r.get("status") == "ok" for r in warm.rows))
        out["by_workers"][str(n)] = entry
    return out
