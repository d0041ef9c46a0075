"""The numbers of the paper's Section 6 experiment and of the balance, from saved logs.

Pure functions of :class:`~cdpr_drake.sim.results.Results` and of the rig: the summary entry of a
run (:func:`run_metrics`), the comparison of the two criteria (:func:`compare_criteria`), the
balance's errors against the true load (:func:`balance_metrics`), and the paper's figures to
compare with. :mod:`cdpr_drake.studies.report` renders them as text, tables and figures.

Definitions (SI units throughout):

* Tracking errors are *actual minus desired*: pitch error = pitch(aircraft_rpy) -
  pitch(desired_rpy) [rad] (wrapped to (-pi, pi]), X and Z errors = x - x_d,
  z - z_d of O' [m] (world). "max" is max |e| over the logged samples, "RMS" is
  sqrt(mean(e^2)) over the same uniformly spaced samples (t = 0 included).
* Stiffness K = K_e + K_g (docs/model.md §7.2, :func:`cdpr_drake.model.stiffness.stiffness_matrix`),
  reels locked. ``source="desired"``: at the *desired* pose with the *desired*
  (optimiser) tensions -- what the tension criterion achieves, as the paper's
  Figs. 5 and 7; the table uses this one. ``source="actual"``: at the actual pose
  with the actual wire tensions. K_XX = K[0, 0] [N/m], K_ZZ = K[2, 2] [N/m],
  K_beta_beta = K[4, 4] [N m/rad].
* RMS improvement of the stiffness criterion over minimum tension, in percent:
  100 (RMS_min_tension - RMS_stiffness) / RMS_min_tension (positive = smaller error
  with the stiffness criterion), as the paper's 31.44 %, 25 %, 18 %.
* Balance errors: estimate minus true load (``aero_wrench``), force [N] and moment about O'
  [N m] norms, over the window from the balance's settle time; the attitude error is
  :func:`cdpr_drake.model.run_series.attitude_errors`.
"""

import numpy as np

from cdpr_drake.model.run_series import (
    attitude_errors, rotation_matrices, stiffness_series, tracking_errors)

__all__ = [
    "PAPER_VALUES", "PAPER_IMPROVEMENT_PERCENT", "METRIC_KEYS", "BALANCE_KEYS", "rms",
    "run_metrics", "improvement_percent", "compare_criteria", "failed_runs", "balance_errors",
    "aero_ranges", "balance_metrics", "balance_summary_keys", "translational_kg_range",
]


#: The paper's Section 6 numbers (SI).
PAPER_VALUES = {
    "stiffness": {"k_beta_beta_min": 8300.0, "k_beta_beta_max": 8700.0,
                  "pitch_err_max": 0.039, "pitch_err_rms": 0.0157,
                  "x_err_max": 0.0111, "x_err_rms": 0.0057,
                  "z_err_max": 0.013, "z_err_rms": 0.0041},
    "min_tension": {"k_beta_beta_min": 7600.0, "k_beta_beta_max": 8000.0,
                    "pitch_err_max": 0.0619, "pitch_err_rms": 0.0229,
                    "x_err_max": 0.0185, "x_err_rms": 0.0076,
                    "z_err_max": 0.0178, "z_err_rms": 0.005},
}


#: The paper's RMS reductions with the stiffness criterion [%].
PAPER_IMPROVEMENT_PERCENT = {"pitch_err_rms": 31.44, "x_err_rms": 25.0, "z_err_rms": 18.0}


#: The keys every criterion entry of the summary has (SI values).
METRIC_KEYS = ("k_beta_beta_min", "k_beta_beta_max", "k_xx_min", "k_xx_max", "k_zz_min",
               "k_zz_max", "pitch_err_max", "pitch_err_rms", "x_err_max", "x_err_rms",
               "z_err_max", "z_err_rms", "tension_min", "tension_max", "torque_abs_max")


_STIFFNESS_NAMES = ("k_xx", "k_zz", "k_beta_beta")


def rms(e) -> float:
    """sqrt(mean(e^2)) over the samples of ``e``."""
    return float(np.sqrt(np.mean(np.square(e))))


def _range(values, prefix, out):
    out[f"{prefix}_min"] = float(np.min(values))
    out[f"{prefix}_max"] = float(np.max(values))


def run_metrics(results, rig, k_desired=None, k_actual=None) -> dict:
    """The summary entry of one run (keys :data:`METRIC_KEYS` plus extras), SI values.

    ``k_desired``/``k_actual``: precomputed :func:`stiffness_series` (computed when None).
    Extras: ``actual`` (K ranges at the actual pose/tensions), per-wire tension ranges
    ``tension_range_per_wire`` (desired) and ``actual_tension_range_per_wire``
    ([min, max] per wire), ``actual_tension_min/max``, ``torque_applied_abs_max``,
    ``torque_saturated_samples``, ``torque_saturated_time_s`` (the longest time any drive
    spent saturated), ``slack_samples``, ``infeasible_samples``.
    """
    if k_desired is None:
        k_desired = stiffness_series(results, rig, "desired")
    if k_actual is None:
        k_actual = stiffness_series(results, rig, "actual")
    m = {}
    for j, name in enumerate(_STIFFNESS_NAMES):
        _range(k_desired[:, j], name, m)
    err = tracking_errors(results)
    for name in ("pitch", "x", "z"):
        m[f"{name}_err_max"] = float(np.max(np.abs(err[name])))
        m[f"{name}_err_rms"] = rms(err[name])
    Td, T = results["desired_tension"], results["wire_tension"]
    _range(Td, "tension", m)
    m["torque_abs_max"] = float(np.max(np.abs(results["torque_command"])))
    actual = {}
    for j, name in enumerate(_STIFFNESS_NAMES):
        _range(k_actual[:, j], name, actual)
    m["actual"] = actual
    m["tension_range_per_wire"] = np.column_stack([Td.min(0), Td.max(0)]).tolist()
    _range(T, "actual_tension", m)
    m["actual_tension_range_per_wire"] = np.column_stack([T.min(0), T.max(0)]).tolist()
    m["torque_applied_abs_max"] = float(np.max(np.abs(results["torque_applied"])))
    m["torque_saturated_samples"] = int(np.count_nonzero(np.any(
        results["torque_saturated"] > 0.5, axis=1)))
    if "saturated_time" in results.signals:  # integrated inside DriveUnits, between samples too
        m["torque_saturated_time_s"] = float(results["saturated_time"][-1].max())
    m["slack_samples"] = int(np.count_nonzero(np.any(results["wire_slack"] > 0.5, axis=1)))
    m["infeasible_samples"] = int(round(float(results.column("tension_status",
                                                             "infeasible_count")[-1])))
    m["samples"] = int(len(results.time))
    m["duration"] = float(results.time[-1] - results.time[0])
    return m


def improvement_percent(baseline, improved) -> float:
    """100 (baseline - improved) / baseline: positive when ``improved`` is smaller."""
    return float(100.0 * (baseline - improved) / baseline) if baseline != 0 else float("nan")


def compare_criteria(stiff, mint, k_stiff, k_min, rig) -> dict:
    """Comparison of the stiffness run against the minimum-tension run.

    ``stiff``/``mint``: :func:`run_metrics` entries; ``k_stiff``/``k_min``: their desired
    :func:`stiffness_series` on the same time grid. Returns RMS improvements [%],
    stiffness gains along the run ([min, max] of 100 (K_s / K_m - 1) and of K_s - K_m),
    and the checks the experiment must show.
    """
    n = min(len(k_stiff), len(k_min))
    ratio = 100.0 * (k_stiff[:n] / k_min[:n] - 1.0)
    diff = k_stiff[:n] - k_min[:n]
    gain = {name: [float(ratio[:, j].min()), float(ratio[:, j].max())]
            for j, name in enumerate(_STIFFNESS_NAMES)}
    difference = {name: [float(diff[:, j].min()), float(diff[:, j].max())]
                  for j, name in enumerate(_STIFFNESS_NAMES)}
    improvement = {k: improvement_percent(mint[k], stiff[k])
                   for k in ("pitch_err_rms", "x_err_rms", "z_err_rms")}
    tol = 1e-6  # N, N m: solver rounding
    t_min, t_max = float(np.min(rig.t_min)), float(np.max(rig.t_max))
    tau_max = float(np.min(np.minimum(np.abs(rig.tau_min), np.abs(rig.tau_max))))
    checks = {
        # Stiffness higher along the whole manoeuvre (strictly, beyond rounding).
        "k_xx_higher_everywhere": bool(diff[:, 0].min() > 1e-6 * np.abs(k_min[:n, 0]).max()),
        "k_zz_higher_everywhere": bool(diff[:, 1].min() > 1e-6 * np.abs(k_min[:n, 1]).max()),
        "k_beta_beta_higher_everywhere": bool(diff[:, 2].min() > 1e-6 * np.abs(k_min[:n, 2]).max()),
        "k_beta_beta_max_abs_difference": float(np.abs(diff[:, 2]).max()),
        "t_min": t_min, "t_max": t_max, "tau_limit": tau_max,
    }
    for key, entry in (("stiffness", stiff), ("min_tension", mint)):
        checks[f"{key}_desired_tensions_within_limits"] = bool(
            entry["tension_min"] >= t_min - tol and entry["tension_max"] <= t_max + tol)
        checks[f"{key}_actual_tensions_within_limits"] = bool(
            entry["actual_tension_min"] >= t_min - tol and entry["actual_tension_max"] <= t_max + tol)
        checks[f"{key}_torques_within_limits"] = bool(entry["torque_abs_max"] <= tau_max + tol)
    for k in ("pitch_err_rms", "x_err_rms", "z_err_rms"):
        checks[f"{k}_reduced"] = bool(stiff[k] < mint[k])
    return {"improvement_percent": improvement, "stiffness_gain_percent": gain,
            "stiffness_difference": difference, "checks": checks}


def failed_runs(summary) -> dict:
    """``{run key: health entry}`` of the runs whose verdict is ``fail``."""
    return {k: h for k, h in (summary.get("health") or {}).items() if h.get("verdict") == "fail"}


#: The summary keys of each criterion entry (realistic sensors; ``..._ideal`` ideal ones), over
#: the window from the settle time; ``balance_force_err_max_whole_run_<source>`` and
#: ``aero_force_range_whole_run`` are the same over the whole run.
BALANCE_KEYS = tuple(f"balance_{q}_err_{s}_{p}" for p in ("fk", "desired", "fk_accelerometer")
                     for q in ("force", "moment") for s in ("rms", "max")) + (
    "aero_force_range", "aero_moment_range")


def _balance_window(time, settle_time):
    window = np.asarray(time) >= settle_time - 1e-9
    if not np.any(window):
        raise ValueError(f"the run ends at {time[-1]:g} s, before the balance's settle time "
                         f"{settle_time:g} s: run longer or settle earlier")
    return window


def balance_errors(results, time, wrench, motion, settle_time) -> dict:
    """Errors of one estimate ``wrench`` (n, 6), with the ``motion`` (n, 19) it used, held
    at the sample times ``time`` (the first n of ``results``), against the run's true
    load and actual pose, over the window from ``settle_time``."""
    n = len(time)
    window = _balance_window(time, settle_time)
    truth = results["aero_wrench"][:n][window]
    e = np.asarray(wrench)[window] - truth
    force, moment = np.linalg.norm(e[:, :3], axis=1), np.linalg.norm(e[:, 3:], axis=1)
    state = results["aircraft_state"][:n][window]
    motion = np.asarray(motion)[window]
    position = np.linalg.norm(motion[:, :3] - state[:, :3], axis=1)
    rotation = attitude_errors(motion[:, 3:7], state[:, 3:7])
    return {"force_err_rms": rms(force), "force_err_max": float(force.max()),
            "moment_err_rms": rms(moment), "moment_err_max": float(moment.max()),
            "force_err_max_per_axis": np.abs(e[:, :3]).max(0).tolist(),
            "moment_err_max_per_axis": np.abs(e[:, 3:]).max(0).tolist(),
            "position_err_max": float(position.max()), "rotation_err_max": float(rotation.max())}


def aero_ranges(results, time, settle_time) -> dict:
    """The true load over the window: per-component spans and the two ranges [N], [N m]."""
    window = _balance_window(time, settle_time)
    truth = results["aero_wrench"][:len(time)][window]
    span = truth.max(0) - truth.min(0)
    return {"aero_force_range": float(span[:3].max()), "aero_moment_range": float(span[3:].max()),
            "aero_force_span": span[:3].tolist(), "aero_moment_span": span[3:].tolist(),
            "aero_min": truth.min(0).tolist(), "aero_max": truth.max(0).tolist()}


def balance_metrics(results, replay, settle_time) -> dict:
    """The balance entry of one run: the window, :func:`aero_ranges`, and per sensor set and
    estimator of ``replay`` (a :class:`cdpr_drake.studies.balance_replay.BalanceReplay`)
    :func:`balance_errors`."""
    time = replay.time
    entry = {"window": [float(settle_time), float(time[-1])],
             **aero_ranges(results, time, settle_time)}
    start = float(time[0])
    whole = {"window": [start, float(time[-1])], **aero_ranges(results, time, start)}
    for sensors, estimates in replay.wrench.items():
        entry[sensors] = {name: balance_errors(results, time, wrench,
                                               replay.motion[sensors][name], settle_time)
                          for name, wrench in estimates.items()}
        whole[sensors] = {name: balance_errors(results, time, wrench,
                                               replay.motion[sensors][name], start)
                          for name, wrench in estimates.items()}
    entry["whole_run"] = whole
    return entry


def balance_summary_keys(entry) -> dict:
    """The :data:`BALANCE_KEYS` of one criterion's balance entry (realistic sensors), and the
    same with ``_ideal`` for ideal sensors and ``_tared`` for realistic ones with the wind-off
    tare subtracted."""
    keys = {}
    for sensors, suffix in (("realistic", ""), ("ideal", "_ideal"), ("realistic_tared", "_tared")):
        if sensors not in entry:
            continue
        for key in BALANCE_KEYS[:-2]:
            _, q, _, stat, source = key.split("_", 4)
            if source in entry[sensors]:
                keys[key + suffix] = entry[sensors][source][f"{q}_err_{stat}"]
        whole = entry.get("whole_run", {}).get(sensors, {})
        for source, errors in whole.items():
            if source in ("fk", "desired", "fk_accelerometer"):
                keys[f"balance_force_err_max_whole_run_{source}{suffix}"] = errors["force_err_max"]
    if "whole_run" in entry:
        keys["aero_force_range_whole_run"] = entry["whole_run"]["aero_force_range"]
    keys["aero_force_range"] = entry["aero_force_range"]
    keys["aero_moment_range"] = entry["aero_moment_range"]
    return keys


def translational_kg_range(results, rig, step=50) -> list:
    """[min, max] [N/m] of the eigenvalues of the translational block of K_g (docs/model.md
    §7.2, symmetric part) at the desired pose with the desired tensions, every ``step``-th
    logged sample: the force error per metre of pose error at fixed tensions (§14)."""
    from cdpr_drake.model.kinematics import wire_geometry
    from cdpr_drake.model.stiffness import geometric_stiffness

    motion, tensions = results["desired_motion"], results["desired_tension"]
    rotations = rotation_matrices(motion[::step, 3:7])
    values = []
    for R, p, t in zip(rotations, motion[::step, :3], tensions[::step]):
        block = geometric_stiffness(wire_geometry(rig, p, R), t)[:3, :3]
        values.extend(np.linalg.eigvalsh(0.5 * (block + block.T)))
    return [float(min(values)), float(max(values))]
