"""Studies built from runs: the paper's Section 6 experiment and its report, the sensitivity and
survivability studies, the balance replay, Dask sweeps and the closed-loop analysis.

Each study builds scenarios, runs them through :mod:`cdpr_drake.sim` and reduces the saved runs to
numbers (tested) and then to text and figures (:mod:`cdpr_drake.view`).
"""
