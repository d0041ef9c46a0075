"""``cdpr-drake bench``: the performance benchmark, measured in one run on this machine.

:func:`main` runs every part, prints a report and writes ``bench.json`` and
``work_precision.png`` into the output folder:

1. **Manoeuvre** (:mod:`~cdpr_drake.bench.manoeuvre`) -- the paper's 4-s pitch ramp with
   the full diagram (loggers included) for both tension criteria (stiffness LP, minimum
   tension): wall time, real-time factor, derivative evaluations, steps, microseconds per
   derivative evaluation, peak memory; and its accuracy against a tight-tolerance
   reference run (:data:`REFERENCE_SETTING`): RMS differences and the pitch error's
   pointwise difference, over the whole run and after 0.5 s. Two settings: *default*, the
   scenario's own integrator (explicit, error-controlled; it keeps the wire mode, held to
   2 % pointwise over the whole run), and *fast*, the shipped ``paper_section6_fast``
   (radau3 at 10 ms; held to 1 % RMS and 2 % pointwise after 0.5 s,
   :data:`ACCURACY_LIMITS`).
2. **Work-precision** (same module) -- wall time against error for the integrators Drake
   offers that suit this system (:data:`WORK_PRECISION_CONFIGS`, explicit and implicit); the
   fastest one within 1 % RMS.
3. **Tension block** (:mod:`~cdpr_drake.bench.tension_solvers`) -- microseconds per solve
   over the poses of the manoeuvre (desired pose on the pitch ramp, Eq. 19 feed-forward
   wrench, Eq. 20 bounds, null-space basis aligned along the path): the stiffness LP with
   its program reused (updated between solves), the same LP rebuilt per call, the paper's
   Steps 1-4, the polygon method, the minimum-tension QP and scipy.optimize.linprog
   (HiGHS) as an outside reference; and their agreement (max relative objective
   difference to the LP).
4. **Batch analysis** (:mod:`~cdpr_drake.bench.batch_api`) -- :mod:`cdpr_drake.model.batch` on
   N = 1e5 random poses: poses per second for the geometry and J, the null space,
   feasibility under gravity, K_beta_beta, and all together.
5. **Blocks** (:mod:`~cdpr_drake.bench.blocks`) -- microseconds per evaluation of each
   block of the diagram on its own and of the whole diagram's derivative, and where each
   manoeuvre run's wall time goes.
6. **Long run** (:mod:`~cdpr_drake.bench.long_run`; not with ``quick``) -- a 60-s
   simulation in a fresh process: its peak resident memory
   (:mod:`~cdpr_drake.bench.memory` says how memory is measured).
7. **Sweep** (:mod:`~cdpr_drake.bench.sweep_runs`) -- runs per minute of
   :func:`cdpr_drake.studies.sweep.sweep` with 1 and 2 local Dask workers.
8. **A fresh process** (:mod:`~cdpr_drake.bench.first_run`; not with ``quick``) -- what a
   user waits for: the import, the first ``cd.simulate`` and a warm one.

:mod:`~cdpr_drake.bench.settings` holds what is run and the targets,
:mod:`~cdpr_drake.bench.report` the printed report, the README section and the JSON. Speed
figures live in the output only (the tests check structure and agreement); where the time
goes and why is ``docs/performance.md``.
"""

from cdpr_drake.bench.batch_api import batch_benchmark
from cdpr_drake.bench.blocks import DERIVATIVE_PATH_OUTPUTS, block_timings, time_budget
from cdpr_drake.bench.first_run import first_run_timings
from cdpr_drake.bench.long_run import long_run_memory, long_run_scenario
from cdpr_drake.bench.manoeuvre import (
    SETTLING_TIME, accuracy_against, fastest_within, manoeuvre_benchmark, meets_limits,
    plot_work_precision, reference_runs, run_timed, work_precision)
from cdpr_drake.bench.report import (
    PERFORMANCE_RECORD, README_END, README_START, format_report, render_readme_section)
from cdpr_drake.bench.settings import (
    ACCURACY_LIMITS, FAST_SCENARIO, QUICK_CONFIGS, REFERENCE_SETTING, TARGETS,
    WORK_PRECISION_CONFIGS, IntegratorSetting, configure, fast_setting)
from cdpr_drake.bench.sweep_runs import sweep_benchmark
from cdpr_drake.bench.suite import main
from cdpr_drake.bench.tension_solvers import manoeuvre_poses, tension_benchmark

__all__ = [
    "IntegratorSetting", "WORK_PRECISION_CONFIGS", "QUICK_CONFIGS", "REFERENCE_SETTING",
    "TARGETS", "ACCURACY_LIMITS", "FAST_SCENARIO", "configure", "fast_setting",
    "accuracy_against", "meets_limits", "SETTLING_TIME", "run_timed", "reference_runs",
    "manoeuvre_benchmark", "work_precision", "fastest_within", "plot_work_precision",
    "sweep_benchmark",
    "manoeuvre_poses", "tension_benchmark",
    "batch_benchmark",
    "DERIVATIVE_PATH_OUTPUTS", "block_timings", "time_budget",
    "long_run_scenario", "long_run_memory", "first_run_timings",
    "PERFORMANCE_RECORD", "README_START", "README_END", "format_report",
    "render_readme_section",
    "main",
]
