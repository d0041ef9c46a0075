"""The paper's Section 6 experiment: the 4-s pitch manoeuvre with each tension criterion.

``run_paper_experiment(output)`` (what ``cdpr-drake run`` and ``make run`` call):

1. simulates the paper's scenario (:func:`cdpr_drake.scenario.scenario.load_scenario`) three
   times in the same wind: with the stiffness LP (``stiffness``), with the
   minimum-tension criterion (``min_tension``) and with the paper's fast
   algorithm, Steps 1-4 (``paper``), as the tension block;
2. saves each run in its run folder ``output/logs/<key>/`` (logs, verdict, 3-D replay, then
   ``COMPLETE``; :func:`cdpr_drake.sim.simulate.simulate`);
3. computes the metrics (:mod:`cdpr_drake.studies.metrics`), the comparison and checks,
   the paper algorithm's agreement with the LP (closed loop, and offline on the
   logged desired poses with solve times), and the figures (``output/figures``);
4. measures the aerodynamic load from the wire tensions of the stiffness and min-tension
   runs, as a wind-tunnel balance would (docs/model.md §14, :func:`measure_loads`: ideal and
   realistic sensors, forward-kinematics and desired pose), offline on their logs, and flies
   each once more without wind for the balance's tare;
5. unless ``quick``, repeats the stiffness / min-tension comparison at other
   airspeeds and with seeded turbulence (``output/logs/sensitivity/...``), the load
   measurement too, and sweeps the tension sensors' noise and gain errors;
6. writes ``output/summary.json`` and ``output/summary.md`` and prints the report, which
   opens with each run's health verdict (:mod:`cdpr_drake.sim.health`; ``health.json`` in each
   run's log folder) and leaves the comparison table out when a run fails (a failed run's
   balance is "not measured" when its logs cannot be replayed: an unstable run's forward
   kinematics does not converge);
7. writes ``output/COMPLETE`` last (``output/INCOMPLETE`` until then, see
   :func:`run_paper_experiment`).

Every run goes through :func:`run_scenario`, which seeds the turbulence source from
``scenario.random_seed`` so that a run is reproducible (same seed, same logs).
"""

import copy
import os
import re
import shutil
import sys
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from cdpr_drake.model.run_series import stiffness_series
from cdpr_drake.studies import report
from cdpr_drake.studies.metrics import (
    PAPER_IMPROVEMENT_PERCENT, PAPER_VALUES, balance_errors, balance_metrics,
    balance_summary_keys, compare_criteria, failed_runs, run_metrics, translational_kg_range)
from cdpr_drake.scenario.balance_config import BalanceConfig
from cdpr_drake.systems.sensors import IdealEncoder, StrainGaugeSensor
from cdpr_drake.studies.balance_replay import (
    BALANCE_ESTIMATORS, BALANCE_SENSOR_SETS, replay_balance, wind_off_scenario)
from cdpr_drake.scenario.scenario import (
    MinTensionCriterion, PaperCriterion, Scenario, StiffnessCriterion,
    load_scenario, validate_scenario)
from cdpr_drake.model.registry import build_block
from cdpr_drake.model.tension.problem import tension_problem
from cdpr_drake.sim.results import signal_columns
from cdpr_drake.studies.tunnel_test import load_tunnel_test, tunnel_test
from cdpr_drake.studies.tunnel_test.output import (
    derivative_table, derivatives_document, polar_table, readme_sources, write_tunnel_test)
from cdpr_drake.systems.tunnel_motions import PitchPause
from cdpr_drake.sim.run_folder import StudyFolder, run_bytes
from cdpr_drake.sim.simulate import simulate
from cdpr_drake.systems.reference import unpack_motion
from cdpr_drake.view.diagrams import write_diagrams
from cdpr_drake.view.replay import write_replay

__all__ = ["CRITERIA", "SensitivityCase", "SENSITIVITY_CASES", "SENSITIVITY_SEED",
           "experiment_scenario", "run_scenario", "solve_offline", "paper_agreement",
           "run_comparison", "run_sensitivity", "run_paper_experiment",
           "write_block_diagrams", "sensitivity_labels", "run_tunnel_tests", "MAIN_TUNNEL_TESTS",
           "BALANCE_SETTLE_TIME", "BALANCE_NOISE_STD", "BALANCE_GAIN_ERROR_STD", "measure_loads",
           "run_balance_sweep", "balance_settle_time"]

#: Criterion key -> config factory (the scenario's ``tension.criterion``).
CRITERIA = {
    "stiffness": StiffnessCriterion,
    "min_tension": MinTensionCriterion,
    "paper": PaperCriterion,
}

SENSITIVITY_SEED = 2011
#: Step 4's threshold ||T_k - T_{k-1}||_inf for the paper's algorithm [N] (the
#: paper gives no value; 50 N per 10 ms sample is well above the smooth LP solution's steps).
PAPER_STEP4_MAX_TENSION_STEP = 50.0


@dataclass
class SensitivityCase:
    """One wind of the sensitivity study: airspeed [m/s], turbulence std (x, y, z) [m/s], seed."""

    name: str
    airspeed: float
    turbulence_std: list = field(default_factory=lambda: [0.0, 0.0, 0.0])
    seed: int = SENSITIVITY_SEED


SENSITIVITY_CASES = (
    SensitivityCase("20 m/s", 20.0),
    SensitivityCase("30 m/s (main run)", 30.0),
    SensitivityCase("40 m/s", 40.0),
    SensitivityCase("30 m/s, turbulence std [1.5, 0, 1.5] m/s, seed 2011", 30.0, [1.5, 0.0, 1.5]),
)


def experiment_scenario(criterion: str, base: Optional[Scenario] = None, *,
                        duration: Optional[float] = None, airspeed: Optional[float] = None,
                        turbulence_std=None, seed: Optional[int] = None) -> Scenario:
    """A copy of ``base`` (the paper's scenario by default) with the tension criterion
    ``criterion`` (a key of :data:`CRITERIA`) and, optionally, another duration [s],
    airspeed [m/s], turbulence std [m/s] (3) or random seed. The criterion's config keeps
    the base's weights and normalisation when the base has the same kind of criterion."""
    if criterion not in CRITERIA:
        raise ValueError(f"criterion is {criterion!r}; use one of {tuple(CRITERIA)}")
    s = copy.deepcopy(load_scenario() if base is None else base)
    current = s.tension.criterion
    new = CRITERIA[criterion]()
    if criterion != "min_tension" and hasattr(current, "weights") and hasattr(current,
                                                                              "normalization"):
        new.weights = list(current.weights)
        new.normalization = current.normalization
    if criterion == "min_tension" and isinstance(current, MinTensionCriterion):
        new = copy.deepcopy(current)
    if criterion == "paper" and new.max_tension_step is None:
        # so that Step 4's continuity check runs
        new.max_tension_step = PAPER_STEP4_MAX_TENSION_STEP
    s.tension.criterion = new
    base_name = re.sub(r"_(stiffness|min_tension|paper)$", "", s.name)
    s.name = f"{base_name}_{criterion}"
    if duration is not None:
        if not duration > 0:
            raise ValueError(f"duration is {duration}; give a positive time [s]")
        s.duration = float(duration)
    if airspeed is not None:
        if not airspeed > 0:
            raise ValueError(f"airspeed is {airspeed}; give a positive speed [m/s]")
        if not hasattr(s.wind, "airspeed"):
            raise ValueError(f"scenario.wind is a {type(s.wind).__name__}; the airspeed can only "
                             f"be changed for a QuasiSteadyWind")
        s.wind.airspeed = float(airspeed)
    if turbulence_std is not None:
        std = [float(x) for x in turbulence_std]
        if len(std) != 3 or any(x < 0 for x in std):
            raise ValueError(f"turbulence_std is {turbulence_std}; give 3 non-negative "
                             f"standard deviations [m/s] (world x, y, z)")
        if not hasattr(s.wind, "turbulence"):
            raise ValueError(f"scenario.wind is a {type(s.wind).__name__}; turbulence needs a "
                             f"QuasiSteadyWind")
        s.wind.turbulence.std = std
    if seed is not None:
        s.random_seed = int(seed)
    return s


def run_scenario(scenario: Scenario, progress: Optional[Callable[[float, float], None]] = None,
                 output: Optional[str] = None):
    """Build and simulate ``scenario`` (turbulence seeded from ``scenario.random_seed``).

    ``output``: the run's folder (replaced whole if it holds a run), written as
    :func:`cdpr_drake.sim.simulate.simulate` does with the run's 3-D ``replay.html`` before
    ``COMPLETE``: a run interrupted or failed there is saved without the marker."""
    if output is None:
        return simulate(scenario, progress=progress)
    return simulate(scenario, progress=progress, output=output, overwrite=True,
                    extra_files=(_replay_writer(scenario),))


def _replay_writer(scenario):
    return lambda results, folder: write_replay(results, folder, scenario.load_rig())


# ---------------------------------------------------------------------------
# The paper's fast algorithm against the LP
# ---------------------------------------------------------------------------

def _tension_samples(results):
    """Indices of the logged samples at the tension block's sample times k * period."""
    period = results.scenario.tension.period
    k = results.time / period
    return np.flatnonzero(np.abs(k - np.round(k)) < 1e-6)


def solve_offline(results, rig, criteria=None, repeats=3) -> dict:
    """Re-solve the tension problem offline on the logged desired poses of ``results``.

    At each tension sample time the inputs are formed exactly as the TensionOptimizer does
    (:func:`cdpr_drake.model.tension.problem.tension_problem`: inverse kinematics, null-space basis
    aligned to the previous one, the Eq. 19 feed-forward wrench, the Eq. 20 bounds moved the
    scenario's bound margin inside; the logged aero wrench stands in for the wind estimate
    when the scenario uses one). ``criteria``: {label: criterion config}
    (default: the stiffness LP, the paper's Steps 1-4 and the min-tension QP).
    Returns {label: {"tensions": (k, m), "objective": (k,), "solve_time": (repeats, k) s}}.
    """
    scenario = results.scenario
    if criteria is None:
        base = scenario.tension.criterion
        w = list(getattr(base, "weights", None) or [0.3, 0.3, 0.4])
        norm = getattr(base, "normalization", "elastic")
        criteria = {"stiffness LP (Clp)": StiffnessCriterion(weights=w, normalization=norm),
                    "paper Steps 1-4": PaperCriterion(weights=w, normalization=norm),
                    "min-tension QP": MinTensionCriterion()}
    idx = _tension_samples(results)
    motion = results["desired_motion"]
    wind = results["aero_wrench"] if scenario.tension.include_wind_estimate else None
    inputs, prev_N = [], None
    for i in idx:
        problem = tension_problem(rig, *unpack_motion(motion[i]),
                                  bound_margin=scenario.tension.bound_margin,
                                  wind=None if wind is None else wind[i], previous_basis=prev_N)
        prev_N = problem.N
        inputs.append(problem.args())
    out = {}
    for label, config in criteria.items():
        solver = build_block("criterion", config, rig)
        solver.solve(*inputs[0])  # warm-up (imports, first program build)
        times = np.empty((repeats, len(inputs)))
        tensions = np.empty((len(inputs), rig.num_wires))
        objective = np.empty(len(inputs))
        for rep in range(repeats):
            prev = None
            for j, args in enumerate(inputs):
                t0 = time.perf_counter()
                res = solver.solve(*args, prev)
                times[rep, j] = time.perf_counter() - t0
                prev = res.tensions
                tensions[j] = res.tensions
                objective[j] = res.objective
        out[label] = {"tensions": tensions, "objective": objective, "solve_time": times,
                      "time": results.time[idx]}
    return out


def _objective_stats(a, b):
    d = np.abs(np.asarray(a) - np.asarray(b))
    scale = np.maximum(np.abs(np.asarray(b)), 1e-300)
    return float(d.max()), float((d / scale).max())


def paper_agreement(lp_results, paper_results, rig, repeats=3) -> dict:
    """How the paper's Steps 1-4 agree with the stiffness LP.

    ``closed_loop``: the desired tensions and objective logged by the two runs (the tension
    block only sees the desired motion, so the two are comparable sample by sample).
    ``offline``: both solvers (and the min-tension QP, for scale) re-solved on the LP run's
    logged desired poses, with solve times [us].
    """
    n = min(len(lp_results.time), len(paper_results.time))
    dT = np.abs(paper_results["desired_tension"][:n] - lp_results["desired_tension"][:n])
    obj_lp = lp_results.column("tension_status", "objective")[:n]
    obj_pa = paper_results.column("tension_status", "objective")[:n]
    cl_abs, cl_rel = _objective_stats(obj_pa, obj_lp)
    off = solve_offline(lp_results, rig, repeats=repeats)
    lp, pa = off["stiffness LP (Clp)"], off["paper Steps 1-4"]
    off_abs, off_rel = _objective_stats(pa["objective"], lp["objective"])
    solve_us = {}
    for label, v in off.items():
        t = 1e6 * v["solve_time"]
        solve_us[label] = {"median": float(np.median(t)), "mean": float(np.mean(t)),
                           "max": float(np.max(t))}
    return {
        "closed_loop": {"max_abs_tension_difference": float(dT.max()),
                        "max_abs_objective_difference": cl_abs,
                        "max_relative_objective_difference": cl_rel,
                        "paper_objective_minus_lp_min": float(np.min(obj_pa - obj_lp)),
                        "samples": int(n)},
        "offline": {"max_abs_tension_difference": float(np.abs(pa["tensions"]
                                                                - lp["tensions"]).max()),
                    "max_abs_objective_difference": off_abs,
                    "max_relative_objective_difference": off_rel,
                    "samples": int(len(lp["objective"])), "repeats": int(repeats),
                    "solve_time_us": solve_us},
    }


# ---------------------------------------------------------------------------
# The balance: the load measured from the wire tensions (docs/model.md §14)
# ---------------------------------------------------------------------------

#: The balance's errors are taken from this time on [s]: the wind starts on a body balanced
#: without it and the wire mode rings for ~0.3 s (docs/model.md §9.3, §11).
BALANCE_SETTLE_TIME = 0.5
#: The sweep of the tension sensors' errors, one at a time (ideal encoders): white noise
#: std [N] and gain error std (relative).
BALANCE_NOISE_STD = (0.3, 1.0, 3.0)
BALANCE_GAIN_ERROR_STD = (0.001, 0.01)


def measure_loads(results, rig, sensor_sets=None, estimators=None):
    """The balance of one run, offline on its logs: ``(entry, replay)``, the
    :func:`cdpr_drake.studies.metrics.balance_metrics` entry and the
    :class:`~cdpr_drake.studies.balance_replay.BalanceReplay` (default
    :data:`BALANCE_SENSOR_SETS` and :data:`BALANCE_ESTIMATORS`)."""
    replay = replay_balance(results, BALANCE_SENSOR_SETS if sensor_sets is None else sensor_sets,
                            BALANCE_ESTIMATORS if estimators is None else estimators, rig)
    return balance_metrics(results, replay, balance_settle_time(results)), replay


def _measure_unless_failed(results, rig, **kw):
    """:func:`measure_loads` of one run, or ``(None, reason)`` when the replay of the balance
    cannot be run on the logs of a run whose health verdict is fail (the forward kinematics of
    a run gone unstable does not converge): its balance is "not measured", and the report
    withholds the balance of a failed run anyway. On a healthy run the error is raised."""
    try:
        return measure_loads(results, rig, **kw)
    except Exception as e:  # noqa: BLE001 -- any error of a replay on a failed run's logs
        if results.health is None or results.health.verdict != "fail":
            raise
        return None, (f"not measured: the balance cannot be replayed on the logs of this "
                      f"failed run ({type(e).__name__}: {e})")


def balance_settle_time(results) -> float:
    """Where the balance's errors start: :data:`BALANCE_SETTLE_TIME` after the start, or half
    way through a run shorter than twice that."""
    duration = float(results.time[-1] - results.time[0])
    return float(results.time[0]) + min(BALANCE_SETTLE_TIME, 0.5 * duration)


def _sweep_sets():
    sets = {f"noise std {sigma:g} N": StrainGaugeSensor(gain_error_std=0.0, bias_std=0.0,
                                                        noise_std=sigma)
            for sigma in BALANCE_NOISE_STD}
    sets.update({f"gain error std {100 * g:g} %": StrainGaugeSensor(gain_error_std=g,
                                                                   bias_std=0.0, noise_std=0.0)
                 for g in BALANCE_GAIN_ERROR_STD})
    return {name: BalanceConfig(tension_sensor=gauges, encoder=IdealEncoder())
            for name, gauges in sets.items()}


def run_balance_sweep(runs, rig) -> list:
    """The balance's error against the tension sensors' noise and gain error, one at a time
    (:data:`BALANCE_NOISE_STD`, :data:`BALANCE_GAIN_ERROR_STD`; ideal encoders, FK pose), on
    the runs {"stiffness": Results, "min_tension": Results}: rows {case, stiffness: {fk},
    min_tension: {fk}} of :func:`cdpr_drake.studies.metrics.balance_errors`."""
    sets = _sweep_sets()
    entries = {key: measure_loads(runs[key], rig, sets, {"fk": BALANCE_ESTIMATORS["fk"]})[0]
               for key in runs}
    return [{"case": name, **{key: entries[key][name] for key in runs}} for name in sets]


# ---------------------------------------------------------------------------
# Runs
# ---------------------------------------------------------------------------

def _progress(progress_factory, label):
    return None if progress_factory is None else progress_factory(label)


def run_comparison(base: Scenario, folder: str, progress_factory=None, label_prefix="",
                   criteria=("stiffness", "min_tension"), duration=None, airspeed=None,
                   turbulence_std=None, seed=None):
    """Run ``criteria`` on variants of ``base`` in the same wind; save logs under ``folder``.

    Each run folder (``folder/<key>``, :func:`run_scenario`) holds the run's logs, verdict and
    3-D replay.html, then ``COMPLETE``. Returns ({key: Results}, {key: scenario}).
    """
    runs, scenarios = {}, {}
    for key in criteria:
        s = experiment_scenario(key, base, duration=duration, airspeed=airspeed,
                                turbulence_std=turbulence_std, seed=seed)
        label = f"{label_prefix}{report.CRITERION_LABELS[key]}"
        runs[key] = run_scenario(s, progress=_progress(progress_factory, label),
                                 output=os.path.join(folder, key))
        scenarios[key] = s
    return runs, scenarios


def _comparison_entry(runs, rig):
    kd = {k: stiffness_series(runs[k], rig, "desired") for k in runs}
    ka = {k: stiffness_series(runs[k], rig, "actual") for k in runs}
    metrics = {k: run_metrics(runs[k], rig, kd[k], ka[k]) for k in runs}
    comparison = compare_criteria(metrics["stiffness"], metrics["min_tension"],
                                         kd["stiffness"], kd["min_tension"], rig)
    return metrics, comparison, kd, ka


def _slug(text):
    return re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_")


def _turbulent(case) -> bool:
    return any(float(x) != 0.0 for x in case.turbulence_std)


def sensitivity_labels(cases, reused_airspeed=None) -> list:
    """``(case, progress label prefix)`` for each case, in order; the prefix is None for the
    case that reuses the main run (``reused_airspeed``, no turbulence), which is not
    simulated. The others count ``sensitivity k/n: `` over the simulated cases only, so the
    progress shows every number from 1 to n."""
    simulated = [not (reused_airspeed is not None and not _turbulent(case)
                      and case.airspeed == reused_airspeed) for case in cases]
    n, k, out = sum(simulated), 0, []
    for case, runs in zip(cases, simulated):
        k += runs
        out.append((case, f"sensitivity {k}/{n}: " if runs else None))
    return out


def run_sensitivity(base: Scenario, folder: str, cases=SENSITIVITY_CASES, progress_factory=None,
                    duration=None, reuse=None) -> list:
    """The stiffness / min-tension comparison for each :class:`SensitivityCase`.

    ``reuse``: (airspeed, metrics, comparison[, balance]) of the main run, used for a case
    with the same airspeed and no turbulence instead of simulating it again. Each row's
    ``balance`` is {criterion: :func:`measure_loads` entry}.
    """
    rows = []
    for case, label_prefix in sensitivity_labels(cases, None if reuse is None else reuse[0]):
        turbulent = _turbulent(case)
        if label_prefix is None:
            metrics, comparison = reuse[1], reuse[2]
            balance = reuse[3] if len(reuse) > 3 else None
        else:
            runs, _ = run_comparison(
                base, os.path.join(folder, _slug(case.name)), progress_factory,
                label_prefix=label_prefix, duration=duration, airspeed=case.airspeed,
                turbulence_std=case.turbulence_std, seed=case.seed)
            metrics, comparison, _, _ = _comparison_entry(runs, base.load_rig())
            balance = {}
            for k in runs:
                entry, why = _measure_unless_failed(runs[k], base.load_rig(), estimators={
                    e: BALANCE_ESTIMATORS[e] for e in ("fk", "fk_accelerometer", "desired")})
                balance[k] = {"not_measured": why} if entry is None else entry
        keep = ("pitch_err_max", "pitch_err_rms", "x_err_max", "x_err_rms", "z_err_max",
                "z_err_rms", "tension_min", "tension_max", "actual_tension_min",
                "actual_tension_max", "torque_abs_max", "infeasible_samples", "slack_samples",
                "k_xx_min", "k_xx_max", "k_zz_min", "k_zz_max", "k_beta_beta_min",
                "k_beta_beta_max")
        rows.append({"case": case.name, "airspeed": case.airspeed,
                     "turbulence_std": list(case.turbulence_std),
                     "seed": case.seed if turbulent else None,
                     "stiffness": {k: metrics["stiffness"][k] for k in keep},
                     "min_tension": {k: metrics["min_tension"][k] for k in keep},
                     "improvement_percent": comparison["improvement_percent"],
                     "stiffness_gain_percent": comparison["stiffness_gain_percent"],
                     "checks": comparison["checks"], "balance": balance})
    return rows


def _sensitivity_conclusion(rows) -> str:
    if not rows:
        return ""
    kxx = all(r["checks"]["k_xx_higher_everywhere"] for r in rows)
    kzz = all(r["checks"]["k_zz_higher_everywhere"] for r in rows)
    kbb = any(r["checks"]["k_beta_beta_higher_everywhere"] for r in rows)
    signs = {k: sorted({"drops" if r["improvement_percent"][k] > 0 else "rises" for r in rows})
             for k in ("pitch_err_rms", "x_err_rms", "z_err_rms")}
    text = (f"Across these winds K_XX is {'always' if kxx else 'not always'} and K_ZZ "
            f"{'always' if kzz else 'not always'} higher with the stiffness criterion; K_ββ is "
            f"{'higher in some case' if kbb else 'never higher'}. With the stiffness criterion "
            + "; ".join(f"{label} RMS {' or '.join(signs[k])}" for k, label in
                        (("pitch_err_rms", "pitch"), ("x_err_rms", "X"), ("z_err_rms", "Z")))
            + ". ")
    robust = [label for k, label in (("pitch_err_rms", "pitch"), ("x_err_rms", "X"),
                                     ("z_err_rms", "Z")) if len(signs[k]) == 1]
    fragile = [label for k, label in (("pitch_err_rms", "pitch"), ("x_err_rms", "X"),
                                      ("z_err_rms", "Z")) if len(signs[k]) > 1]
    if robust:
        text += f"The sign of the {', '.join(robust)} change is the same in every case (robust). "
    if fragile:
        text += (f"**The sign of the {', '.join(fragile)} change depends on the wind: that "
                 f"conclusion is not robust.**")
    return text.strip()


def _scenario_info(s: Scenario) -> dict:
    wind = s.wind
    info = {"name": s.name, "duration": s.duration, "random_seed": s.random_seed,
            "log_period": s.log_period, "tension_period": s.tension.period,
            "tension_bound_margin": s.tension.bound_margin,
            "wind": {"model": type(wind).__name__}}
    for attr in ("airspeed", "flow_direction"):
        if hasattr(wind, attr):
            info["wind"][attr] = copy.deepcopy(getattr(wind, attr))
    info["wind"]["turbulence_std"] = (list(wind.turbulence.std) if hasattr(wind, "turbulence")
                                      else [0.0, 0.0, 0.0])
    crit = s.tension.criterion
    info["stiffness_criterion"] = {"weights": list(getattr(crit, "weights", []) or []),
                                   "normalization": getattr(crit, "normalization", None)}
    return info


#: What ``run_paper_experiment`` writes into its folder (besides the markers).
RUN_ENTRIES = ("summary.json", "summary.md", "readme_section.md", "readme_balance_section.md",
               "figures", "logs", "diagrams", "tunnel_tests")
#: Bytes of the figures and block diagrams of one experiment (a bound).
FIGURE_BYTES = 20_000_000


def _experiment_bytes(base: Scenario, rig, runs: int) -> int:
    """A bound on the bytes an experiment of ``runs`` simulations of ``base`` writes."""

    # 1.5: room for the signals a scenario adds (the balance's, the faults').
    width = int(1.5 * sum(len(c) for c in signal_columns(rig).values()))
    needed, _ = run_bytes(base.duration, base.log_period, width)
    return runs * needed + FIGURE_BYTES


def run_paper_experiment(output: str = "results", quick: bool = False,
                         progress_factory: Optional[Callable[[str], Callable]] = None, *,
                         scenario: Optional[Scenario] = None, duration: Optional[float] = None,
                         sensitivity_cases=SENSITIVITY_CASES, readme: Optional[str] = None,
                         echo: Optional[Callable[[str], None]] = print,
                         overwrite: bool = False, tunnel_tests=None) -> dict:
    """Run the Section 6 experiment into ``output``; return the summary (also summary.json).

    The folder is a :class:`~cdpr_drake.sim.run_folder.StudyFolder`: checked first (writable,
    room for every run), cleared of a previous experiment's files (:data:`RUN_ENTRIES`),
    which are moved into ``<output>.previous-<timestamp>`` (deleted with ``overwrite``);
    other files there are left alone. It holds ``INCOMPLETE`` while the experiment runs and
    ``COMPLETE``, written last, once it is whole. Each run's folder under ``logs/`` is
    complete (logs, ``health.json``, ``replay.html``, ``COMPLETE``) or, interrupted or failed,
    saved without ``COMPLETE``.

    Args:
        output: results folder (created if missing).
        quick: skip the sensitivity study and the tunnel tests.
        progress_factory: ``progress_factory(label)`` returns a ``(done, total)`` callable,
            one per simulation (e.g. :class:`cdpr_drake.cli.ProgressBar`).
        scenario: the base scenario (default: the paper's, :func:`load_scenario`).
        duration: override the duration of every run [s] (tests use a short one).
        sensitivity_cases: the winds of the sensitivity study.
        readme: a README path whose results-table markers are refreshed (optional).
        echo: where the report text goes (None: silent).
        overwrite: delete a previous experiment's files rather than move them aside.
        tunnel_tests: the tunnel tests run after the manoeuvre (default
            :data:`MAIN_TUNNEL_TESTS`, none with ``quick``), each into
            ``tunnel_tests/<name>``; their tables go into the summary.
    """

    wall0 = time.perf_counter()
    base = load_scenario() if scenario is None else copy.deepcopy(scenario)
    if duration is not None:
        base.duration = float(duration)
        validate_scenario(base, where="cdpr-drake run --duration")
    rig = base.load_rig()
    simulations = 5 + (0 if quick else 2 * len(sensitivity_cases))
    study = StudyFolder(output, RUN_ENTRIES, overwrite=overwrite,
                        needed=_experiment_bytes(base, rig, simulations))
    if study.previous is not None and echo is not None:
        print(f"cdpr-drake run: the previous run's files in {study.path} are moved to "
              f"{study.previous}", file=sys.stderr)
    output = study.path
    logs = os.path.join(output, "logs")
    runs, scenarios = run_comparison(base, logs, progress_factory,
                                     criteria=("stiffness", "min_tension", "paper"))
    metrics, comparison, kd, ka = _comparison_entry(
        {k: runs[k] for k in ("stiffness", "min_tension")}, rig)
    paper_metrics = run_metrics(runs["paper"], rig)
    agreement = paper_agreement(runs["stiffness"], runs["paper"], rig)
    agreement["metrics"] = paper_metrics
    figures = report.make_figures({k: runs[k] for k in ("stiffness", "min_tension")}, rig,
                                  os.path.join(output, "figures"), kd, ka)
    figures = {k: os.path.join("figures", v) for k, v in figures.items()}
    balance, balance_figure = _measure_main_loads(runs, scenarios, rig, output,
                                                  progress_factory)
    if balance_figure is not None:
        figures["balance_lift_moment"] = balance_figure
    for key in ("stiffness", "min_tension"):
        if "not_measured" not in balance[key]:
            metrics[key].update(balance_summary_keys(balance[key]))
    aero = runs["stiffness"]
    summary = {
        "scenario": _scenario_info(scenarios["stiffness"]),
        "stiffness_source": "desired pose (desired_motion) with desired tensions "
                            "(desired_tension), as the paper's Figs. 5/7; the values at the "
                            "actual pose with the actual wire tensions are under 'actual'",
        "wire_names": list(rig.wire_names),
        "stiffness": metrics["stiffness"],
        "min_tension": metrics["min_tension"],
        "comparison": comparison,
        "paper": {**{k: dict(v) for k, v in PAPER_VALUES.items()},
                  "improvement_percent": dict(PAPER_IMPROVEMENT_PERCENT)},
        "wind_range": {"fz_min": float(aero.column("aero_wrench", "fz").min()),
                       "fz_max": float(aero.column("aero_wrench", "fz").max()),
                       "fx_min": float(aero.column("aero_wrench", "fx").min()),
                       "fx_max": float(aero.column("aero_wrench", "fx").max()),
                       "my_min": float(aero.column("aero_wrench", "my").min()),
                       "my_max": float(aero.column("aero_wrench", "my").max())},
        "paper_algorithm": agreement,
        "health": {k: r.health.to_dict() for k, r in runs.items()},
        "balance": balance,
        "figures": figures,
        "logs": {k: os.path.join("logs", k) for k in runs},
        "run_wall_time": {k: float(r.stats.get("wall_time", float("nan"))) for k, r in
                          runs.items()},
        "units": "SI: N/m, N m/rad, rad, m, N, N m; percent where named so",
    }
    if not quick and sensitivity_cases:
        airspeed = getattr(base.wind, "airspeed", None)
        base_turbulent = hasattr(base.wind, "turbulence") and base.wind.turbulence.enabled()
        reuse = None if base_turbulent else (airspeed, metrics, comparison,
                                             {k: balance[k] for k in ("stiffness", "min_tension")})
        rows = run_sensitivity(base, os.path.join(logs, "sensitivity"), sensitivity_cases,
                               progress_factory, reuse=reuse)
        summary["sensitivity"] = rows
        if not failed_runs({"health": {k: runs[k].health.to_dict() for k in runs}}):
            balance["sweep"] = run_balance_sweep(
                {k: runs[k] for k in ("stiffness", "min_tension")}, rig)
        summary["sensitivity_conclusion"] = _sensitivity_conclusion(rows) + (
            "" if base.tension.include_wind_estimate else
            " The desired tensions, hence the stiffness at the desired pose, do not depend on "
            "the wind here: the Eq. 19 feed-forward leaves the wind out (docs/model.md §9.3).")
    if tunnel_tests is None:
        tunnel_tests = () if quick else MAIN_TUNNEL_TESTS
    if tunnel_tests:
        summary["tunnel_tests"] = run_tunnel_tests(os.path.join(output, "tunnel_tests"),
                                                   tunnel_tests, echo)
    summary["diagrams"] = write_block_diagrams(output, list(scenarios.values()), echo)
    summary["wall_time"] = time.perf_counter() - wall0
    report.write_json(os.path.join(output, "summary.json"), summary)
    text = report.render_report(summary) + render_tunnel_tests(summary.get("tunnel_tests"))
    report._atomic_text(os.path.join(output, "summary.md"), text)
    report._atomic_text(os.path.join(output, "readme_section.md"),
                        report.render_readme_section(summary))
    report._atomic_text(os.path.join(output, "readme_balance_section.md"),
                        report.render_balance_section(summary))
    if readme is not None:
        # The README shows one figure: a copy committed beside the block diagrams.
        image = os.path.join("diagrams", "fig8_pitch.png")
        target = os.path.join(os.path.dirname(os.path.abspath(readme)), image)
        os.makedirs(os.path.dirname(target), exist_ok=True)
        shutil.copyfile(os.path.join(output, summary["figures"]["fig8_pitch"]), target)
        report.update_readme(readme, report.render_readme_section(summary, image=image))
        _update_readme_balance(readme, output, summary)
    study.complete("the experiment reached its end; every file of it is whole")
    if echo is not None:
        echo(text)
        written = "figures/, logs/, " + ("tunnel_tests/, " if tunnel_tests else "")
        echo(f"Results written to {os.path.abspath(output)} (summary.md, summary.json, "
             f"{written}diagrams/).")
    return summary


#: The tunnel tests of the main job: the shipped forced pitch oscillation as it is, and the
#: pitch-pause polar at five of its angles (-6 .. 10 deg in 4-deg steps), to keep the job short.
MAIN_TUNNEL_TESTS = ("forced_pitch", "pitch_polar")
MAIN_POLAR_ALPHAS_DEG = (-6.0, -2.0, 2.0, 6.0, 10.0)


def run_tunnel_tests(folder, names=MAIN_TUNNEL_TESTS, echo=print) -> dict:
    """Run the shipped tunnel tests ``names`` (a pitch-pause test at
    :data:`MAIN_POLAR_ALPHAS_DEG`) into ``folder/<name>``; returns ``{name: entry}`` with the
    test's kind, its Markdown table (the derivatives of a forced oscillation, the polar of a
    pitch pause), its document (``derivatives.json``'s content, or the polar's rows), its
    folder and its wall time [s]."""
    entries = {}
    for k, name in enumerate(names, start=1):
        test = load_tunnel_test(name)
        if isinstance(test.motion, PitchPause):
            test.motion.alphas_deg = list(MAIN_POLAR_ALPHAS_DEG)
        if echo is not None:
            print(f"tunnel test {k}/{len(names)}: {name}", file=sys.stderr)
        result = tunnel_test(test)
        write_tunnel_test(result, os.path.join(folder, name))
        sources = readme_sources(result)
        if result.kind == "polar":
            table, document = polar_table(result, sources=sources), {
                s: {"alpha_deg": [float(a) for a in p["alpha_deg"]],
                    "mean": np.asarray(p["mean"]).tolist(), "ci95": np.asarray(p["ci95"]).tolist()}
                for s, p in result.polar.items() if s in sources}
        else:
            table, document = derivative_table(result, sources), derivatives_document(result)
        entries[name] = {"kind": result.kind, "table": table, "document": document,
                         "folder": os.path.join("tunnel_tests", name),
                         "wall_time": float(result.wall_time)}
    return entries


def render_tunnel_tests(entries) -> str:
    """The summary's section of the tunnel tests (empty without them)."""
    if not entries:
        return ""
    parts = ["", "## Tunnel tests through the wires (docs/model.md §15)", ""]
    for name, entry in entries.items():
        what = ("derivatives, value ± 95 % (difference from truth_commanded)"
                if entry["kind"] == "oscillation" else "polar, mean ± 95 %")
        parts += [f"### {name}: {what}; {entry['wall_time']:.1f} s of wall time; files in "
                  f"`{entry['folder']}`", "", entry["table"], ""]
    return "\n".join(parts)


def write_block_diagrams(output, scenarios, echo=print) -> list:
    """The block diagram of each scenario into ``output/diagrams``: ``.dot`` always, ``.svg``
    when Graphviz's ``dot`` is on PATH, else one line through ``echo`` says that SVG needs
    it. Returns the paths written, relative to ``output``."""
    return [os.path.relpath(p, output) for p in write_diagrams(
        os.path.join(output, "diagrams"), scenarios, svg=True, echo=echo)]


#: The README's copy of the balance figure, relative to the README.
BALANCE_README_IMAGE = os.path.join("diagrams", "balance_lift_moment.png")


def _measure_main_loads(runs, scenarios, rig, output, progress_factory=None):
    """The balance entry of the main runs (stiffness, min-tension) and its figure's path
    relative to ``output``. Each criterion also flies the manoeuvre without wind (logs in
    ``logs/<key>_wind_off``): the realistic sensors' reading there, subtracted from the
    reading in the wind at the same time, is the wind-off tare of a balance
    (``realistic_tared``; the tare run's noise is another draw, seed + 1)."""
    balance, replays = {}, {}
    for key in ("stiffness", "min_tension"):
        entry, replay = _measure_unless_failed(runs[key], rig)
        if entry is None:
            balance[key] = {"not_measured": replay}
            continue
        off_scenario = wind_off_scenario(scenarios[key])
        off = run_scenario(off_scenario, progress=_progress(
            progress_factory, f"{report.CRITERION_LABELS[key]}, no wind (balance tare)"),
            output=os.path.join(output, "logs", f"{key}_wind_off"))
        tare = replay_balance(off, {"realistic": BALANCE_SENSOR_SETS["realistic"]},
                              {k: BALANCE_ESTIMATORS[k] for k in ("fk", "fk_accelerometer",
                                                                  "desired")}, rig,
                              seed=off_scenario.random_seed + 1)
        if not np.array_equal(tare.time, replay.time):
            raise RuntimeError("the wind-off run's samples are not the run's")
        tared = {k: replay.wrench["realistic"][k] - tare.wrench["realistic"][k]
                 for k in tare.wrench["realistic"]}
        entry["realistic_tared"] = {
            k: balance_errors(runs[key], replay.time, w, replay.motion["realistic"][k],
                                     entry["window"][0]) for k, w in tared.items()}
        replay.wrench["realistic_tared"] = tared
        entry["kg_translational_range"] = translational_kg_range(runs[key], rig)
        entry["desired_tension_max"] = float(runs[key]["desired_tension"].max())
        balance[key], replays[key] = entry, replay
    if len(replays) < 2:
        return balance, None  # a run failed: no comparison, no figure
    gauges = BALANCE_SENSOR_SETS["realistic"].tension_sensor
    encoder = BALANCE_SENSOR_SETS["realistic"].encoder
    imu = BALANCE_SENSOR_SETS["realistic"].accelerometer
    balance["settle_time"] = balance["stiffness"]["window"][0]
    balance["realistic_description"] = (
        f"strain gauges sampled every {1e3 * gauges.period:g} ms through a "
        f"{gauges.bandwidth:g} Hz first-order filter, per-gauge gain errors of std "
        f"{100 * gauges.gain_error_std:g} % and biases of std {gauges.bias_std:g} N, white "
        f"noise {gauges.noise_std:g} N; encoders of {encoder.counts_per_turn} counts per motor "
        f"turn; an accelerometer at O' with biases of std {imu.linear_bias_std:g} m/s² and "
        f"{imu.angular_bias_std:g} rad/s², white noise {imu.linear_noise_std:g} m/s² and "
        f"{imu.angular_noise_std:g} rad/s², through the gauges' filter")
    balance["sensor_sets"] = {k: {"tension_sensor": type(v.tension_sensor).__name__,
                                  "encoder": type(v.encoder).__name__,
                                  "accelerometer": type(v.accelerometer).__name__}
                              for k, v in BALANCE_SENSOR_SETS.items()}
    balance["estimators"] = {k: type(v).__name__ + (
        f" ({v.acceleration} acceleration)" if hasattr(v, "acceleration") else "")
        for k, v in BALANCE_ESTIMATORS.items()}
    path = os.path.join("figures", "balance_lift_moment.png")
    report.balance_figure(runs, replays, os.path.join(output, path), balance["settle_time"])
    return balance, path


def _update_readme_balance(readme, output, summary):
    figure = summary["figures"].get("balance_lift_moment")  # none when a run failed
    if figure is not None:
        target = os.path.join(os.path.dirname(os.path.abspath(readme)), BALANCE_README_IMAGE)
        os.makedirs(os.path.dirname(target), exist_ok=True)
        shutil.copyfile(os.path.join(output, figure), target)
    report.update_readme(readme, report.render_balance_section(summary,
                                                               image=BALANCE_README_IMAGE),
                         start=report.BALANCE_README_START, end=report.BALANCE_README_END)
