"""``cdpr-drake bench``: the performance benchmark (issue 5), measured in one run on this machine.

:func:`main` runs every part, prints a report and writes ``bench.json`` and
``work_precision.png`` into the output folder:

1. **Manoeuvre** -- the paper's 4-s pitch ramp with the full diagram
   (:func:`cdpr_drake.diagram.build_diagram`, loggers included) for both tension criteria
   (stiffness LP, minimum tension): wall time, real-time factor, derivative evaluations,
   steps, microseconds per derivative evaluation (wall / evaluations: everything the run
   does, divided by the evaluations), peak memory; and its accuracy against a
   tight-tolerance reference run (runge_kutta5, accuracy 1e-8): the relative difference
   of the pitch, X and Z tracking-error RMS, and max |pitch - pitch_ref|,
   max |p - p_ref|. Run with the scenario's own integrator settings and with the fastest
   setting of part 2 that keeps every RMS within 1 % of the reference.
2. **Work-precision** -- wall time against error for the integrators Drake offers that
   suit this system (:data:`WORK_PRECISION_CONFIGS`); the fastest one within 1 %.
3. **Tension block** -- microseconds per solve over the same poses of the manoeuvre
   (desired pose on the pitch ramp, Eq. 19 feed-forward wrench, Eq. 20 bounds, null-space
   basis aligned along the path): the stiffness LP with its program reused (updated
   between solves), the same LP rebuilt per call, the paper's Steps 1-4, the polygon
   method, the minimum-tension QP and scipy.optimize.linprog (HiGHS) as an outside
   reference; and their agreement (max relative objective difference to the LP).
4. **Batch analysis** -- :mod:`cdpr_drake.batch` on N = 1e5 random poses: poses per second
   for the geometry and J, the null space, feasibility under gravity, K_beta_beta, and all
   together (:func:`cdpr_drake.batch.analyze_poses`).
5. **Blocks** -- microseconds per evaluation of each block of the diagram on its own
   (inputs fixed, caches invalidated each time) and of the whole diagram's derivative;
   with :data:`OPTIMISATION_LOG`, the record of the changes made to the model blocks.
6. **Long run** (not with ``quick``) -- a 60-s simulation in a fresh process: its peak
   resident memory.

Memory: peak resident set size (RSS) of this process during a run, measured by resetting
Linux's high-water mark (``/proc/self/clear_refs`` = 5) before the run and reading
``VmHWM`` after; reported with the increase over the RSS at the start of the run. Where
that is not available, the ``resource.getrusage`` ``ru_maxrss`` delta (which only grows
when a run exceeds the process's earlier peak). ``memory_method`` says which.

Speed figures live in the output only (the tests check structure and agreement).
"""

from __future__ import annotations

import copy
import json
import math
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from typing import Optional

import numpy as np

__all__ = [
    "IntegratorSetting",
    "WORK_PRECISION_CONFIGS",
    "REFERENCE_SETTING",
    "OPTIMISATION_LOG",
    "TARGETS",
    "configure",
    "tracking_errors",
    "accuracy_against",
    "run_timed",
    "manoeuvre_benchmark",
    "work_precision",
    "fastest_within",
    "plot_work_precision",
    "manoeuvre_poses",
    "tension_benchmark",
    "batch_benchmark",
    "block_timings",
    "long_run_scenario",
    "long_run_memory",
    "format_report",
    "main",
]


# --------------------------------------------------------------------------
# Integrator settings.
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class IntegratorSetting:
    """One integrator configuration (fields of Drake's SimulatorConfig, plus the logging
    period of the loggers, which sets step boundaries too). ``None`` keeps the scenario's."""

    name: str
    integration_scheme: str
    accuracy: Optional[float] = None
    max_step_size: Optional[float] = None
    use_error_control: Optional[bool] = None
    log_period: Optional[float] = None

    def describe(self) -> str:
        if self.use_error_control is False:
            text = f"{self.integration_scheme}, fixed step {self.max_step_size * 1e3:g} ms"
        else:
            text = (f"{self.integration_scheme}, error control, accuracy {self.accuracy:g}"
                    + (f", max step {self.max_step_size * 1e3:g} ms"
                       if self.max_step_size else ""))
        if self.log_period is not None:
            text += f", log every {self.log_period * 1e3:g} ms"
        return text


#: The tight-tolerance reference of every accuracy figure.
REFERENCE_SETTING = IntegratorSetting("reference", "runge_kutta5", accuracy=1e-8,
                                      use_error_control=True)

#: Explicit and implicit integrators that suit this system. Drake has no RK4; RK2 has no
#: error estimate (fixed step only). The fastest mode (~1300 rad/s, the body rotating on
#: the wires, undamped: rig.damping = 0) bounds explicit steps: RK3 is stable up to about
#: 1.3 ms, RK2 not at 1 ms.
WORK_PRECISION_CONFIGS = (
    IntegratorSetting("rk2_fixed_0.5ms", "runge_kutta2", max_step_size=5e-4,
                      use_error_control=False),
    IntegratorSetting("rk2_fixed_1ms", "runge_kutta2", max_step_size=1e-3,
                      use_error_control=False),
    IntegratorSetting("rk3_1e-2", "runge_kutta3", accuracy=1e-2, use_error_control=True),
    IntegratorSetting("rk3_1e-3", "runge_kutta3", accuracy=1e-3, use_error_control=True),
    IntegratorSetting("rk3_1e-4", "runge_kutta3", accuracy=1e-4, use_error_control=True),
    IntegratorSetting("rk3_1e-6", "runge_kutta3", accuracy=1e-6, use_error_control=True),
    IntegratorSetting("rk3_fixed_1ms", "runge_kutta3", max_step_size=1e-3,
                      use_error_control=False),
    IntegratorSetting("rk3_fixed_1.25ms", "runge_kutta3", max_step_size=1.25e-3,
                      use_error_control=False),
    IntegratorSetting("rk3_fixed_1.25ms_log10ms", "runge_kutta3", max_step_size=1.25e-3,
                      use_error_control=False, log_period=0.01),
    IntegratorSetting("bs3_1e-3", "bogacki_shampine3", accuracy=1e-3, use_error_control=True),
    IntegratorSetting("rk5_fixed_2ms", "runge_kutta5", max_step_size=2e-3,
                      use_error_control=False),
    IntegratorSetting("rk5_1e-4", "runge_kutta5", accuracy=1e-4, use_error_control=True),
    IntegratorSetting("rk5_1e-6", "runge_kutta5", accuracy=1e-6, use_error_control=True),
    IntegratorSetting("radau3_1e-2_max10ms_log10ms", "radau3", accuracy=1e-2,
                      max_step_size=1e-2, use_error_control=True, log_period=0.01),
    IntegratorSetting("radau3_1e-3_max10ms_log10ms", "radau3", accuracy=1e-3,
                      max_step_size=1e-2, use_error_control=True, log_period=0.01),
    IntegratorSetting("implicit_euler_1e-2_max10ms_log10ms", "implicit_euler", accuracy=1e-2,
                      max_step_size=1e-2, use_error_control=True, log_period=0.01),
)

#: Few settings for ``quick`` runs.
QUICK_CONFIGS = tuple(c for c in WORK_PRECISION_CONFIGS
                      if c.name in ("rk3_1e-3", "rk3_fixed_1.25ms", "radau3_1e-2_max10ms_log10ms"))

#: The issue's targets: (key in the results, comparison, value, unit).
TARGETS = {
    "realtime_factor": (">=", 5.0, "x real time (aim 20x), full diagram, < 1 % RMS difference"),
    "tension_lp_us": ("<=", 100.0, "us per stiffness-LP solve (program reused)"),
    "polygon_us": ("<=", 30.0, "us per polygon solve"),
    "batch_poses_per_s": (">=", 1e5, "poses/s, batch geometry + J + null space + "
                                     "feasibility + K_beta_beta"),
    "long_run_peak_rss_mb": ("<=", 1024.0, "MB peak RSS of a 60-s simulation"),
}

#: What was changed in the model blocks and what each step bought, measured with the
#: block micro-benchmark (each block on its own context, inputs fixed, caches invalidated;
#: CPU time, min of 5 x 5000 evaluations; 2-core machine shared with other jobs, +-10 %).
#: "before" is the block as it was before the step. Derivative path only (the outputs the
#: integrator needs) unless stated. Results are unchanged: the new float paths agree with
#: the old code to <= 8e-16 relative (same formulas, other rounding order).
OPTIMISATION_LOG = (
    {"step": 1, "block": "AircraftPlant", "before_us": 28.1, "after_us": 8.5,
     "what": "float instantiation: DoCalcTimeDerivatives on Python floats (rotation from the "
             "quaternion, Newton-Euler through C, quaternion rate written out; constants "
             "precomputed as float tuples; one np.array at the end). AutoDiffXd/Expression "
             "keep the numpy path."},
    {"step": 2, "block": "DriveUnits", "before_us": 12.1, "after_us": 9.6,
     "what": "float derivative with in-place numpy (saturation inlined, no np.clip)."},
    {"step": 3, "block": "DriveUnits", "before_us": 9.6, "after_us": 7.8,
     "what": "float derivative as a Python loop over the drives instead (m = 8: numpy's "
             "~0.5-1 us per call costs more than the arithmetic)."},
    {"step": 4, "block": "ElasticWires (wire_tension + wire_wrench)", "before_us": 42.2,
     "after_us": 33.9,
     "what": "the tension cache entry computes the geometry itself (prerequisites "
             "aircraft_state + drive_state) instead of evaluating the geometry cache entry: "
             "one cache entry per derivative evaluation (~4 us of framework each); "
             "cyclic 5-row stacks for r x u."},
    {"step": 5, "block": "ElasticWires (wire_tension + wire_wrench)", "before_us": 33.9,
     "after_us": 36.7,
     "what": "numpy without J: [R; [w]x R] P in one product, wrench from the 3x3 "
             "sum r_i f_i^T. No gain (~25 numpy calls at ~0.7 us each are the cost, not the "
             "arithmetic); replaced by step 6."},
    {"step": 6, "block": "ElasticWires (wire_tension + wire_wrench)", "before_us": 33.9,
     "after_us": 16.8,
     "what": "float tensions and wrench as a Python loop over the wires (7.9 us of "
             "computation vs 20.5 us in numpy for m = 8); J not formed on the derivative "
             "path: l_dot_i = -u_i . (v + w x r_i), wrench = [sum f_i; sum r_i x f_i]."},
    {"step": 7, "block": "ElasticWires (wire_length, logging only)", "before_us": 19.3,
     "after_us": 13.1,
     "what": "the geometry cache entry (J, l, l_dot for wire_length) as a Python loop too."},
    {"step": 8, "block": "WindLoad (quasi-steady)", "before_us": 9.9, "after_us": 8.1,
     "what": "float path calls aero._aero_wrench with Python floats and math directly (no "
             "per-entry AutoDiffXd checks)."},
    {"step": 9, "block": "DriveUnits (+ applied_torque, torque_saturated, logging)",
     "before_us": 22.0, "after_us": 17.4,
     "what": "float paths of the two logging outputs without saturate_torque's generic code."},
    {"step": "total", "block": "whole diagram derivative (CalcTimeDerivatives)",
     "before_us": 124.3, "after_us": 66.9,
     "what": "steps 1-9 together, same commit otherwise (0001408: joint reference sampled at "
             "100 Hz). The paper's manoeuvre with the scenario's RK3 at 1e-4: 3.31 -> 1.95 s "
             "wall (1.21x -> 2.05x real time); with RK3 fixed 1.25 ms and 10-ms logging: "
             "1.75 -> 1.08 s (2.29x -> 3.69x)."},
    {"step": 10, "block": "kinematics.inverse_kinematics (float)", "before_us": 105.5,
     "after_us": 36.0,
     "what": "float core written out per wire on Python floats (r = R P, L, l, u, r x u, "
             "l_dot, l_ddot with J_dot inline; one (15, m) array, the geometry's arrays are "
             "views of it); wire_geometry 38.7 -> 27.7 us. Object (AutoDiffXd) arrays and "
             "zero-length wires keep the numpy path. Max relative difference 1.2e-16."},
    {"step": 11, "block": "dynamics.feedforward_external_wrench (float)", "before_us": 86.1,
     "after_us": 3.3,
     "what": "Eq. 19 wrench written out on floats (I_O w as R (I_o (R^T w)), crosses by "
             "components). Steps 10-11 together: TensionOptimizer sample 504.6 -> 305.0 us, "
             "JointSpaceReference sample 125.9 -> 50.8 us (block_timings, median of 3)."},
    {"step": 12, "block": "TensionOptimizer sample", "before_us": 305.0, "after_us": 252.8,
     "what": "the sampled blocks call the float kinematics core directly (R from "
             "unpack_motion is orthonormal by construction: no det/orthogonality re-check; "
             "the public function on any fallback), and the tension block calls the solvers' "
             "_solve_trusted (no re-validation of F, eta, phi, N). JointSpaceReference "
             "sample 50.8 -> 34.1 us. Tried and reverted: unpack_motion's rotation written "
             "out (1-ulp changes in R changed the RK3 step sequence, 4106 -> 4163 steps)."},
    {"step": 13, "block": "PdFeedforwardController", "before_us": 9.04, "after_us": 8.24,
     "what": "control law as a Python loop over the drives, the same operations in the same "
             "order as torque() (bit-identical torques)."},
    {"step": 14, "block": "JointSpaceReference (joint_reference, period > 0)",
     "before_us": 12.15, "after_us": 10.27,
     "what": "Taylor hold and pre-stretch as a Python loop (bit-identical to the numpy form)."},
    {"step": 15, "block": "tension library, result assembly (_active)", "before_us": 3.4,
     "after_us": 1.2,
     "what": "active-bound labels by a loop on floats; polygon objective mask by np.where. "
             "tension_benchmark (1000 poses): polygon 69.1 -> 65.7 us, stiffness LP "
             "102.1 -> 98.5 us (noisy, +-10 %), paper 418 -> 426 (noise), min_tension "
             "191 -> 186. Tried and reverted: Cramer's rule by gathered perpendiculars in "
             "the polygon intersections (10.3 -> 15.5 us)."},
    {"step": "total 2", "block": "paper scenario, simulate() wall time [s]", "before_us": 1.72,
     "after_us": 1.59,
     "what": "steps 10-15 (values in s, not us; medians of 3, two alternated runs: "
             "1.748/1.698 -> 1.655/1.527 s); logged signals bit-identical to before."},
    # Session 2 (profiled with py-spy and block_timings first: the six Python blocks' own
    # arithmetic, not Drake, was ~80 % of the derivative; a trivial Python LeafSystem
    # derivative costs ~2.8 us, a numba call ~0.3 us).
    {"step": 16, "block": "whole diagram derivative (CalcTimeDerivatives)", "before_us": 66.2,
     "after_us": 35.7,
     "what": "compiled float kernels (numba, cdpr_drake.kernels) for every block on the "
             "derivative path; the generic numpy code stays for AutoDiffXd/Expression and is "
             "the reference of tests/test_kernels.py. Per block: ElasticWires 18.5 -> 9.3, "
             "AircraftPlant 8.7 -> 5.6, DriveUnits 8.4 -> 5.8, JointSpaceReference 10.7 -> "
             "6.6, WindLoad 8.0 -> 3.7 us. Same floats as the Python-float paths they replace "
             "(max difference 0 on the wire kernel), ulps elsewhere (atan2, sqrt)."},
    {"step": 17, "block": "paper manoeuvre, RK3 1.25 ms, 10-ms log, wall [s]",
     "before_us": 1.33, "after_us": 1.08,
     "what": "values in s (median of 5): DriveUnits' saturation count was a per-step "
             "discrete update, which made Drake re-evaluate the controller and the joint "
             "reference twice per step; it is now a continuous state, the time each drive "
             "spent saturated (counted between log samples too, to within one step at each "
             "switch)."},
    {"step": 18, "block": "polygon solve (tension_benchmark, 1000 poses)", "before_us": 64.4,
     "after_us": 20.8,
     "what": "kernels for the vertex enumeration (candidates that cannot beat the best "
             "vertex skip the feasibility check), T_bar by Cholesky of J J^T (np.linalg.solve "
             "10.3 us -> 0.8), the stiffness coefficients (8.2 -> 1.2), the IK float core "
             "(27.8 -> 3.0) and the tracked null space as the polar factor of the projected "
             "previous basis (two SVDs, 35.2 -> 1.4 us). Stiffness LP 134.6 -> 70.3 us (same "
             "run; noisy)."},
    {"step": 19, "block": "paper manoeuvre, RK3 1.25 ms, 10-ms log, wall [s]",
     "before_us": 0.67, "after_us": 0.54,
     "what": "values in s (median of 5): the 18 logged signals go through one Multiplexer "
             "into one VectorLogSink instead of 18 loggers (each logger costs per step, for "
             "its next event time, and per sample)."},
    {"step": 20, "block": "polygon solve (public, validated; one pose)", "before_us": 25.3,
     "after_us": 15.9,
     "what": "result assembly (T = T_bar + N lam and the active bounds) and the finiteness "
             "checks compiled. TensionOptimizer sample 183 -> 150 us with the Eq. 20 bounds "
             "and the quaternion rotation compiled as well (the rest is Clp)."},
    {"step": 21, "block": "one logged sample (all 18 signals, beyond the derivative)",
     "before_us": 70.0, "after_us": 34.0,
     "what": "AircraftPlant rpy by Drake's own RollPitchYaw algorithm compiled (11 -> ~4 "
             "us), saturation flags compiled, PitchRamp's desired motion in closed form. Paper "
             "scenario (RK3 1e-3, 2-ms log): 0.90 -> 0.79 s."},
    {"step": 22, "block": "whole diagram derivative (CalcTimeDerivatives)", "before_us": 38.4,
     "after_us": 35.4,
     "what": "ElasticWires' two derivative-path outputs call the kernel without building a "
             "cache-value object; the held joint reference writes its 3m values directly (no "
             "slice). Min of 15 x 3000 evaluations."},
)


def configure(scenario, setting: IntegratorSetting):
    """A deep copy of ``scenario`` with the integrator (and log period) of ``setting``."""
    s = copy.deepcopy(scenario)
    cfg = s.simulator_config
    cfg.integration_scheme = setting.integration_scheme
    for name in ("accuracy", "max_step_size", "use_error_control"):
        value = getattr(setting, name)
        if value is not None:
            setattr(cfg, name, value)
    if setting.log_period is not None:
        s.log_period = setting.log_period
    return s


def _with_criterion(scenario, criterion: str):
    from cdpr_drake.scenario import MinTensionCriterion, StiffnessCriterion

    s = copy.deepcopy(scenario)
    s.tension.criterion = {"stiffness": StiffnessCriterion,
                           "min_tension": MinTensionCriterion}[criterion]()
    return s


# --------------------------------------------------------------------------
# Memory.
# --------------------------------------------------------------------------


def _status_kb(key):
    try:
        with open("/proc/self/status") as f:
            m = re.search(rf"^{key}:\s+(\d+)\s+kB", f.read(), re.M)
        return int(m.group(1)) if m else None
    except OSError:
        return None


def _reset_peak() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def _maxrss_kb():
    import resource

    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r // 1024 if sys.platform == "darwin" else r


class _MemoryProbe:
    """Peak RSS over a block of code (see the module docstring)."""

    def __enter__(self):
        self.rss0 = _status_kb("VmRSS")
        self.hwm = _reset_peak() and self.rss0 is not None
        self.maxrss0 = _maxrss_kb()
        return self

    def __exit__(self, *exc):
        if self.hwm:
            peak = _status_kb("VmHWM")
            self.result = {"memory_method": "VmHWM after /proc/self/clear_refs reset",
                           "peak_rss_mb": peak / 1024.0,
                           "peak_rss_increase_mb": (peak - self.rss0) / 1024.0}
        else:
            self.result = {"memory_method": "resource.getrusage ru_maxrss delta",
                           "peak_rss_mb": _maxrss_kb() / 1024.0,
                           "peak_rss_increase_mb": (_maxrss_kb() - self.maxrss0) / 1024.0}
        return False


# --------------------------------------------------------------------------
# Runs and their accuracy.
# --------------------------------------------------------------------------


def tracking_errors(results) -> dict:
    """Actual minus desired along a run: pitch [rad] (wrapped), x, z and |p - p_d| [m]."""
    rpy = results["aircraft_rpy"]
    pitch = rpy[:, 1] - results["desired_rpy"][:, 1]
    pitch = (pitch + math.pi) % (2.0 * math.pi) - math.pi
    state, desired = results["aircraft_state"], results["desired_motion"]
    d = state[:, 0:3] - desired[:, 0:3]
    return {"pitch": pitch, "x": d[:, 0], "z": d[:, 2], "position": np.linalg.norm(d, axis=1)}


def _rms(e):
    return float(np.sqrt(np.mean(np.square(e)))) if len(e) else float("nan")


def accuracy_against(results, reference) -> dict:
    """Accuracy of ``results`` against ``reference`` (both Results of the same scenario)
    on their common log times: RMS of the pitch, X, Z and position tracking errors of
    both, the relative RMS differences [%], max |pitch - pitch_ref| [rad] and
    max |p - p_ref| [m]."""
    t, tr = results.time, reference.time
    j = np.searchsorted(tr, t - 1e-9)
    jc = np.minimum(j, len(tr) - 1)
    ok = (j < len(tr)) & (np.abs(tr[jc] - t) <= 1e-9 * max(1.0, float(np.max(np.abs(t)))))
    i, j = np.flatnonzero(ok), jc[ok]
    e, er = tracking_errors(results), tracking_errors(reference)
    out = {"common_samples": int(i.size)}
    worst = 0.0
    for k in ("pitch", "x", "z", "position"):
        a, b = _rms(e[k][i]), _rms(er[k][j])
        rel = abs(a - b) / b * 100.0 if b > 0 else (0.0 if a == b else float("inf"))
        out[f"{k}_err_rms"] = a
        out[f"{k}_err_rms_reference"] = b
        out[f"{k}_err_rms_diff_percent"] = rel
        if k != "position":
            worst = max(worst, rel) if math.isfinite(rel) else float("inf")
    out["max_rms_diff_percent"] = worst
    pitch = results["aircraft_rpy"][i, 1] - reference["aircraft_rpy"][j, 1]
    out["max_pitch_diff"] = float(np.max(np.abs(pitch))) if i.size else float("nan")
    dp = results["aircraft_state"][i, 0:3] - reference["aircraft_state"][j, 0:3]
    out["max_position_diff"] = float(np.max(np.linalg.norm(dp, axis=1))) if i.size else \
        float("nan")
    if not (np.all(np.isfinite(results["aircraft_state"][i])) and math.isfinite(worst)):
        out["max_rms_diff_percent"] = float("inf")
    return out


def run_timed(scenario, progress=None):
    """Build and run ``scenario`` with its memory measured: (Results, stats dict).

    The stats are the simulator's (wall_time, steps, derivative_evaluations,
    realtime_factor, ...) plus ``us_per_derivative`` (wall / evaluations) and the memory
    fields; a failed run (diverging integrator) gives (None, stats with ``error``)."""
    from cdpr_drake.diagram import build_diagram
    from cdpr_drake.simulate import SimulationError, run_diagram

    with _MemoryProbe() as mem:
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


def _progress(progress_factory, label):
    return None if progress_factory is None else progress_factory(label)


def manoeuvre_benchmark(scenario, references: dict, settings=None, criteria=("stiffness",
                        "min_tension"), progress_factory=None, repeats=3) -> dict:
    """Part 1: the manoeuvre for each criterion and integrator setting, with accuracy.

    ``references`` maps criterion -> reference Results; ``settings`` maps a label to an
    :class:`IntegratorSetting` or None (the scenario's own settings). Each run is repeated
    ``repeats`` times; the entry is the fastest (a shared machine only ever adds time) and
    ``wall_times`` lists them all.
    """
    settings = {"scenario": None} if settings is None else settings
    out = {}
    for label, setting in settings.items():
        for crit in criteria:
            s = _with_criterion(scenario, crit)
            if setting is not None:
                s = configure(s, setting)
            runs = [run_timed(s, _progress(progress_factory, f"{crit} ({label})"))
                    for _ in range(max(1, int(repeats)))]
            res, stats = min(runs, key=lambda r: r[1].get("wall_time", float("inf")))
            entry = {"criterion": crit, "setting": label, "log_period": s.log_period,
                     "integrator": _describe_config(s), **stats,
                     "wall_times": [r[1].get("wall_time", float("nan")) for r in runs]}
            if res is not None:
                entry["accuracy"] = accuracy_against(res, references[crit])
            out[f"{crit}/{label}"] = entry
    return out


def _describe_config(s) -> str:
    c = s.simulator_config
    if c.use_error_control:
        text = (f"{c.integration_scheme}, error control, accuracy {c.accuracy:g}, max step "
                f"{c.max_step_size * 1e3:g} ms")
    else:
        text = f"{c.integration_scheme}, fixed step {c.max_step_size * 1e3:g} ms"
    return text + f", log every {s.log_period * 1e3:g} ms"


def reference_runs(scenario, criteria=("stiffness", "min_tension"), progress_factory=None):
    """The tight-tolerance reference Results and stats per criterion."""
    refs, stats = {}, {}
    for crit in criteria:
        s = configure(_with_criterion(scenario, crit), REFERENCE_SETTING)
        res, st = run_timed(s, _progress(progress_factory, f"reference {crit}"))
        if res is None:
            raise RuntimeError(f"the reference run ({crit}) failed: {st.get('error')}")
        refs[crit] = res
        stats[crit] = {"integrator": _describe_config(s), **st}
    return refs, stats


def work_precision(scenario, reference, configs=WORK_PRECISION_CONFIGS,
                   progress_factory=None) -> list:
    """Part 2: one row per setting: wall time, evaluations, steps, errors vs ``reference``."""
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


# --------------------------------------------------------------------------
# Part 3: the tension block.
# --------------------------------------------------------------------------


@dataclass
class _TensionProblem:
    geometry: object
    F: np.ndarray
    eta: np.ndarray
    phi: np.ndarray
    N: np.ndarray


def manoeuvre_poses(scenario, rig, n_poses=1000) -> list:
    """``n_poses`` tension problems along the scenario's desired trajectory, as the tension
    block builds them: desired pose, Eq. 19 feed-forward wrench, Eq. 20 bounds with the
    rigid-wire motor rates, and a null-space basis aligned to the previous pose's."""
    from cdpr_drake.diagram import TRAJECTORY_FACTORIES
    from cdpr_drake.dynamics import feedforward_external_wrench
    from cdpr_drake.kinematics import inverse_kinematics, null_space_basis
    from cdpr_drake.tension import tension_bounds

    traj = TRAJECTORY_FACTORIES[type(scenario.trajectory)](scenario.trajectory, rig)
    start = scenario.simulator_config.start_time
    problems, N = [], None
    for t in np.linspace(start, start + scenario.duration, n_poses):
        x = traj(float(t))
        ik = inverse_kinematics(rig, x.position, x.rotation, x.velocity, x.acceleration)
        N = null_space_basis(ik.geometry.J, N)
        F = feedforward_external_wrench(rig, x.rotation, x.velocity, x.acceleration)
        eta, phi = tension_bounds(rig, -ik.length_rates / rig.r,
                                  -ik.length_accelerations / rig.r)
        problems.append(_TensionProblem(ik.geometry, F, eta, phi, N))
    return problems


def _time_loop(fn, problems, repeats):
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = [fn(p) for p in problems]
        best = min(best, time.perf_counter() - t0)
    return best / len(problems) * 1e6, out


def tension_benchmark(scenario, rig, n_poses=1000, repeats=3) -> dict:
    """Part 3: microseconds per solve and agreement of the tension methods."""
    from cdpr_drake.tension import StiffnessObjective, make_tension_solver

    crit = scenario.tension.criterion
    weights = tuple(getattr(crit, "weights", (0.3, 0.3, 0.4)))
    normalization = getattr(crit, "normalization", "elastic")
    if len(weights) != 3:
        weights, normalization = (0.3, 0.3, 0.4), "elastic"
    problems = manoeuvre_poses(scenario, rig, n_poses)
    opts = dict(weights=weights, normalization=normalization)
    objective = StiffnessObjective(weights, normalization)

    def solver_fn(solver):
        return lambda p: solver.solve(p.geometry, p.F, p.eta, p.phi, p.N)

    def rebuilt(p):
        return make_tension_solver(rig, "stiffness", **opts).solve(p.geometry, p.F, p.eta,
                                                                    p.phi, p.N)

    methods = {
        "stiffness_lp": ("stiffness LP, program reused (updated per solve)",
                         solver_fn(make_tension_solver(rig, "stiffness", **opts))),
        "stiffness_lp_rebuilt": ("stiffness LP, new solver object per call", rebuilt),
        "paper": ("the paper's Steps 1-4", solver_fn(make_tension_solver(rig, "paper", **opts))),
        "polygon": ("polygon vertex enumeration",
                    solver_fn(make_tension_solver(rig, "polygon", **opts))),
        "min_tension": ("minimum-tension QP (Clarabel + KKT polish), for comparison",
                        solver_fn(make_tension_solver(rig, "min_tension"))),
    }
    try:
        from scipy.optimize import linprog
    except ImportError:  # scipy is a test extra
        linprog = None
    if linprog is not None:
        def highs(p):
            J = p.geometry.J
            T_bar = -(J.T @ np.linalg.solve(J @ J.T, p.F))
            const, s = objective.tension_coefficients(rig, p.geometry)
            c = s @ p.N
            cn = float(np.sqrt(c @ c))
            res = linprog(-c / cn if cn > 0 else -c, A_ub=np.vstack([p.N, -p.N]),
                          b_ub=np.concatenate([p.phi - T_bar, T_bar - p.eta]),
                          bounds=[(None, None)] * p.N.shape[1], method="highs")
            if res.status != 0:
                return None
            T = T_bar + p.N @ res.x
            return T, float(const + s @ T)
        methods["scipy_linprog_highs"] = ("scipy.optimize.linprog(method='highs'), outside "
                                          "reference", highs)

    out = {"poses": len(problems), "repeats": repeats, "weights": list(weights),
           "normalization": normalization, "methods": {}}
    # Round robin over the methods, best of ``repeats`` each: a slow spell of a shared
    # machine then costs one repeat of every method rather than all repeats of one.
    results, best = {}, {key: float("inf") for key in methods}
    for _ in range(max(1, int(repeats))):
        for key, (label, fn) in methods.items():
            us, results[key] = _time_loop(fn, problems, 1)
            best[key] = min(best[key], us)
    for key, (label, fn) in methods.items():
        out["methods"][key] = {"label": label, "us_per_solve": best[key]}
    ref = results["stiffness_lp"]
    ref_obj = np.array([r.objective for r in ref])
    ref_T = np.array([r.tensions for r in ref])
    ref_feas = np.array([r.feasible for r in ref])
    out["feasible_poses"] = int(ref_feas.sum())
    for key, res in results.items():
        entry = out["methods"][key]
        if key == "min_tension":
            entry["note"] = "another criterion (min T^T T): no objective agreement"
            entry["feasible_poses"] = int(sum(r.feasible for r in res))
            continue
        if key == "scipy_linprog_highs":
            solved = np.array([r is not None for r in res])
            obj = np.array([r[1] if r is not None else np.nan for r in res])
            T = np.array([r[0] if r is not None else np.full(rig.num_wires, np.nan)
                          for r in res])
            feas = solved
        else:
            obj = np.array([r.objective for r in res])
            T = np.array([r.tensions for r in res])
            feas = np.array([r.feasible for r in res])
        both = feas & ref_feas
        rel = np.abs(obj[both] - ref_obj[both]) / np.maximum(np.abs(ref_obj[both]), 1e-300)
        entry["max_rel_objective_diff"] = float(rel.max()) if rel.size else float("nan")
        entry["max_tension_diff_N"] = float(np.abs(T[both] - ref_T[both]).max()) \
            if both.any() else float("nan")
        entry["feasibility_disagreements"] = int((feas != ref_feas).sum())
    return out


# --------------------------------------------------------------------------
# Part 4: the batch API.
# --------------------------------------------------------------------------


def batch_benchmark(rig, n=100000, seed=0, repeats=3, check=200) -> dict:
    """Part 4: poses per second of :mod:`cdpr_drake.batch` on ``n`` random poses near home
    (positions within ~5 cm, angles ~0.2 rad), and agreement with the scalar functions on
    the first ``check`` poses."""
    from cdpr_drake import batch
    from cdpr_drake.kinematics import null_space_basis, wire_geometry
    from cdpr_drake.stiffness import stiffness_matrix
    from cdpr_drake.tension import distribute_tensions

    rng = np.random.default_rng(seed)
    p = np.asarray(rig.home_position) + rng.normal(scale=0.05, size=(n, 3))
    rpy = rng.normal(scale=0.2, size=(n, 3))
    R = batch.rotations_from_rpy(rpy)
    timings = {}

    def timed(key, fn):
        best, out = float("inf"), None
        for _ in range(repeats):
            t0 = time.perf_counter()
            out = fn()
            best = min(best, time.perf_counter() - t0)
        timings[key] = {"seconds": best, "poses_per_s": n / best}
        return out

    geo = timed("geometry_and_J", lambda: batch.wire_geometry_batch(rig, p, R))
    Nb = timed("null_space", lambda: batch.null_space_batch(geo))
    F = batch.gravity_wrenches(rig, R)
    feas = timed("feasibility_gravity", lambda: batch.feasibility_batch(rig, geo, F,
                                                                        null_basis=Nb))
    T_bar = batch.minimum_norm_tensions_batch(geo, F)
    timed("k_beta_beta_min_norm", lambda: batch.stiffness_diagonal_batch(rig, geo, T_bar)[:, 4])
    analysis = timed("all_together", lambda: batch.analyze_poses(rig, p, R))
    # Agreement with the scalar functions on the first poses.
    k = min(check, n)
    geo_err = proj_err = k_err = 0.0
    feas_agree = 0
    for i in range(k):
        g = wire_geometry(rig, p[i], R[i])
        geo_err = max(geo_err, float(np.abs(g.J - geo.J[i]).max()),
                      float(np.abs(g.lengths - geo.lengths[i]).max()))
        N0 = null_space_basis(g.J)
        proj_err = max(proj_err, float(np.abs(N0 @ N0.T - Nb[i] @ Nb[i].T).max()))
        K = stiffness_matrix(rig, p[i], R[i], T_bar[i])
        k_err = max(k_err, abs(K[4, 4] - analysis.k_beta_beta[i]) / abs(K[4, 4]))
        feas_agree += int(distribute_tensions(rig, p[i], R[i], F[i]).feasible
                          == bool(feas.feasible[i]))
    return {"poses": n, "timings": timings, "feasible_fraction": float(feas.feasible.mean()),
            "feasibility_method": feas.method,
            "check": {"poses": k, "max_geometry_diff": geo_err, "max_projector_diff": proj_err,
                      "max_rel_k_beta_beta_diff": k_err, "feasibility_agreement": feas_agree}}


# --------------------------------------------------------------------------
# Part 5: the blocks.
# --------------------------------------------------------------------------

#: Outputs of each block that a derivative evaluation uses (the rest are for the loggers).
DERIVATIVE_PATH_OUTPUTS = {
    "desired_trajectory": ("desired_motion",),
    "joint_reference": ("joint_reference",),
    "controller": ("torque",),
    "drives": (),
    "wires": ("wire_tension", "wire_wrench"),
    "wind": ("aero_wrench",),
    "aircraft": (),
}


def block_timings(scenario, n=2000, repeats=5, t_sample=1.0) -> dict:
    """Part 5: microseconds (CPU time) per evaluation of each block alone and of the whole
    diagram's time derivatives, at the state reached at ``t_sample`` s of the scenario.

    Each block gets its own context with the inputs it sees in the diagram fixed; every
    evaluation first invalidates its caches (new time, state and input values), then
    evaluates its derivative-path outputs (:data:`DERIVATIVE_PATH_OUTPUTS`) and its time
    derivatives; the cost of the invalidation alone is subtracted. Sampled blocks
    (tension optimiser, joint reference with a period) are timed per sample as well.
    """
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

    from cdpr_drake.diagram import build_diagram

    s = copy.deepcopy(scenario)
    s.duration = t_sample
    built = build_diagram(s, log=False)
    sim = Simulator(built.diagram)
    ApplySimulatorConfig(s.simulator_config, sim)
    ctx = sim.get_mutable_context()
    ctx.SetTime(s.simulator_config.start_time)
    built.set_initial_conditions(ctx)
    sim.Initialize()
    sim.AdvanceTo(s.simulator_config.start_time + t_sample)
    clock = time.process_time
    out = {"per_evaluation_us": {}, "per_sample_us": {}}
    for name, ports in DERIVATIVE_PATH_OUTPUTS.items():
        system = built.systems.get(name)
        if system is None:
            continue
        sub = system.GetMyContextFromRoot(ctx)
        c = system.CreateDefaultContext()
        c.SetTimeStateAndParametersFrom(sub)
        inputs = []
        for i in range(system.num_input_ports()):
            port = system.get_input_port(i)
            if port.HasValue(sub):
                v = np.array(port.Eval(sub), copy=True)
                inputs.append((port, v))
                port.FixValue(c, v)
        xc = c.get_continuous_state_vector().CopyToVector()
        t0 = c.get_time()
        outs = [system.GetOutputPort(o) for o in ports]
        deriv = system.AllocateTimeDerivatives()

        def invalidate(k):
            c.SetTime(t0 + 1e-9 * (k % 2))
            if xc.size:
                c.SetContinuousState(xc)
            for port, v in inputs:
                port.FixValue(c, v)

        def work():
            for o in outs:
                o.Eval(c)
            if xc.size:
                system.CalcTimeDerivatives(c, deriv)

        for k in range(20):
            invalidate(k)
            work()
        best = float("inf")
        for _ in range(repeats):
            a = clock()
            for k in range(n):
                invalidate(k)
            base = clock() - a
            a = clock()
            for k in range(n):
                invalidate(k)
                work()
            best = min(best, (clock() - a - base) / n * 1e6)
        out["per_evaluation_us"][name] = best
    for name in ("tension_optimizer", "joint_reference"):
        system = built.systems.get(name)
        if system is None or system.num_discrete_state_groups() == 0:
            continue
        sub = system.GetMyContextFromRoot(ctx)
        c = system.CreateDefaultContext()
        c.SetTimeStateAndParametersFrom(sub)
        for i in range(system.num_input_ports()):
            port = system.get_input_port(i)
            if port.HasValue(sub):
                port.FixValue(c, np.array(port.Eval(sub), copy=True))
        t0 = c.get_time()
        m = max(10, n // 20)
        best = float("inf")
        for _ in range(repeats):
            a = clock()
            for k in range(m):
                c.SetTime(t0 + 1e-9 * (k % 2))
                system.EvalUniquePeriodicDiscreteUpdate(c)
            best = min(best, (clock() - a) / m * 1e6)
        out["per_sample_us"][name] = best
    d = built.diagram
    der = d.AllocateTimeDerivatives()
    x = ctx.get_continuous_state_vector().CopyToVector()
    t0 = ctx.get_time()

    def per_call(diagram, context, work):
        # Many short bursts: the best of them escapes a slow spell of a shared machine.
        best = float("inf")
        for _ in range(3 * repeats):
            a = clock()
            for k in range(n // 3 or 1):
                context.SetTime(t0 + 1e-9 * (k % 2))
                context.SetContinuousState(x)
                work()
            best = min(best, (clock() - a) / (n // 3 or 1) * 1e6)
        return best

    out["diagram_derivative_us"] = per_call(d, ctx, lambda: d.CalcTimeDerivatives(ctx, der))
    # A log sample's own cost: every logged signal after the derivative has run at the same
    # state (what the derivative computed is cached and shared), in the diagram with loggers.
    logged = build_diagram(s, log=True)
    lctx = logged.diagram.CreateDefaultContext()
    lctx.SetTimeStateAndParametersFrom(ctx)
    lder = logged.diagram.AllocateTimeDerivatives()
    mux = logged.diagram.GetSubsystemByName("log_mux")
    mux_ctx = mux.GetMyContextFromRoot(lctx)
    with_log = per_call(logged.diagram, lctx, lambda: (
        logged.diagram.CalcTimeDerivatives(lctx, lder), mux.get_output_port().Eval(mux_ctx)))
    without = per_call(logged.diagram, lctx,
                       lambda: logged.diagram.CalcTimeDerivatives(lctx, lder))
    out["log_sample_us"] = max(0.0, with_log - without)
    return out


def time_budget(entry, blocks, scenario) -> dict:
    """Where the wall time of a manoeuvre run (an entry of :func:`manoeuvre_benchmark`) goes,
    estimated from the per-call costs of :func:`block_timings`: derivative evaluations x the
    whole-diagram derivative, tension and joint-reference samples x their per-sample costs,
    log samples x a log sample's own cost; ``other`` is the rest of the wall time (Drake's
    stepping and event handling, cache bookkeeping). Seconds, and fractions of the wall time."""
    duration = scenario.duration
    log_period = entry.get("log_period") or scenario.log_period
    n_tension = math.floor(duration / scenario.tension.period + 1e-9) + 1
    n_reference = (math.floor(duration / scenario.reference_period + 1e-9) + 1
                   if scenario.reference_period > 0 else 0)
    n_log = math.floor(duration / log_period + 1e-9) + 1
    per_sample = blocks.get("per_sample_us", {})
    parts = {
        "derivatives": entry["derivative_evaluations"] * blocks["diagram_derivative_us"],
        "tension_samples": n_tension * per_sample.get("tension_optimizer", 0.0),
        "reference_samples": n_reference * per_sample.get("joint_reference", 0.0),
        "logging": n_log * blocks.get("log_sample_us", 0.0),
    }
    seconds = {k: v * 1e-6 for k, v in parts.items()}
    wall = entry["wall_time"]
    # The per-call costs are measured apart from the run; on a shared machine their sum can
    # exceed the run's wall time, and then nothing is left for "other" (never negative).
    seconds["other"] = max(0.0, wall - sum(seconds.values()))
    return {"wall_time": wall, "seconds": seconds,
            "fraction": {k: v / wall for k, v in seconds.items()},
            "estimated_over_wall": sum(parts.values()) * 1e-6 / wall,
            "counts": {"derivative_evaluations": entry["derivative_evaluations"],
                       "tension_samples": n_tension, "reference_samples": n_reference,
                       "log_samples": n_log}}


# --------------------------------------------------------------------------
# Part 6: a long run in a fresh process.
# --------------------------------------------------------------------------


def long_run_scenario(duration=60.0, scenario=None):
    """The paper's scenario stretched to ``duration`` s: the pitch ramp is slowed so that it
    sweeps the same angles (+6 to -10 deg) over the longer time (at the paper's rate the
    body would reach pitch -90 deg, a singular pose, at t = 24 s)."""
    from cdpr_drake.scenario import PitchRampTrajectory, load_scenario

    s = load_scenario() if scenario is None else copy.deepcopy(scenario)
    if isinstance(s.trajectory, PitchRampTrajectory):
        s.trajectory.beta_rate *= s.duration / float(duration)
    s.duration = float(duration)
    return s


def _long_run_child(duration, setting_name=None):  # pragma: no cover - runs in a subprocess
    s = long_run_scenario(duration)
    if setting_name:
        s = configure(s, {c.name: c for c in WORK_PRECISION_CONFIGS}[setting_name])
    before = _status_kb("VmHWM") or _maxrss_kb()      # the peak so far (imports)
    res, stats = run_timed(s)
    # The whole process's peak: imports, then build and run. (ru_maxrss is not used: on
    # Linux it also counts the forked image of the parent before exec.)
    stats["process_peak_rss_mb"] = max(before, _status_kb("VmHWM") or _maxrss_kb()) / 1024.0
    stats["log_samples"] = int(len(res.time)) if res is not None else 0
    print("BENCH-JSON " + json.dumps(stats, default=float))


def long_run_memory(duration=60.0, setting_name=None, timeout=3600) -> dict:
    """Simulate ``duration`` s of :func:`long_run_scenario` in a fresh Python process and
    return its stats with ``process_peak_rss_mb`` (the whole process's peak RSS:
    interpreter, Drake, diagram and logs) and ``log_samples``."""
    code = ("import sys; from cdpr_drake.bench import _long_run_child; "
            f"_long_run_child({float(duration)!r}, {setting_name!r})")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=timeout)
    for line in proc.stdout.splitlines():
        if line.startswith("BENCH-JSON "):
            out = json.loads(line[len("BENCH-JSON "):])
            out["duration"] = float(duration)
            out["setting"] = setting_name or "scenario"
            return out
    raise RuntimeError(f"the long run failed (exit {proc.returncode}): "
                       f"{proc.stderr.strip().splitlines()[-1:] or proc.stdout[-300:]}")


# --------------------------------------------------------------------------
# Report and main.
# --------------------------------------------------------------------------


def _machine() -> dict:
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


def _target_table(results) -> dict:
    measured = {
        "realtime_factor": results.get("best_realtime_factor"),
        "tension_lp_us": _get(results, "tension_block", "methods", "stiffness_lp",
                              "us_per_solve"),
        "polygon_us": _get(results, "tension_block", "methods", "polygon", "us_per_solve"),
        "batch_poses_per_s": _get(results, "batch", "timings", "all_together", "poses_per_s"),
        "long_run_peak_rss_mb": (None if _get(results, "long_run", "error")
                                 else _get(results, "long_run", "process_peak_rss_mb")),
    }
    out = {}
    for key, (op, value, what) in TARGETS.items():
        m = measured[key]
        if m is None:
            out[key] = {"target": f"{op} {value:g}", "what": what, "measured": None}
            continue
        met = m >= value if op == ">=" else m <= value
        ratio = m / value if op == ">=" else value / m
        out[key] = {"target": f"{op} {value:g}", "what": what, "measured": m, "met": bool(met),
                    "ratio_to_target": ratio}
    return out


def _get(d, *keys):
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def format_report(results) -> str:
    """The printed report of :func:`main`'s results."""
    lines = ["cdpr-drake bench: " + results["machine"]["platform"]
             + f", {results['machine']['cpus']} CPUs, drake {results['machine']['drake']}"]
    lines.append("")
    lines.append("1. The paper's manoeuvre, full diagram, fastest of "
                 + str(len(next(iter(results["manoeuvre"].values()), {}).get("wall_times", [1])))
                 + " runs (accuracy vs reference: " + REFERENCE_SETTING.describe() + ")")
    lines.append(f"   {'run':34s} {'wall s':>7s} {'RTF':>6s} {'evals':>7s} {'steps':>6s} "
                 f"{'us/ev':>6s} {'peakMB':>7s} {'+MB':>5s} {'dRMS% p/x/z':>20s}")
    for key, e in results["manoeuvre"].items():
        acc = e.get("accuracy", {})
        d = "/".join(f"{acc.get(k + '_err_rms_diff_percent', float('nan')):.3f}"
                     for k in ("pitch", "x", "z"))
        lines.append(f"   {key:34s} {e.get('wall_time', float('nan')):7.2f} "
                     f"{e.get('realtime_factor', float('nan')):6.2f} "
                     f"{e.get('derivative_evaluations', 0):7d} {e.get('steps', 0):6d} "
                     f"{e.get('us_per_derivative', float('nan')):6.1f} "
                     f"{e.get('peak_rss_mb', float('nan')):7.1f} "
                     f"{e.get('peak_rss_increase_mb', float('nan')):5.1f} {d:>20s}")
    for crit, st in results.get("reference_stats", {}).items():
        lines.append(f"   reference {crit}: {st['wall_time']:.1f} s, "
                     f"{st['derivative_evaluations']} evaluations, {st['steps']} steps")
    mem = next(iter(results["manoeuvre"].values()), {}).get("memory_method", "")
    lines.append(f"   memory: {mem}")
    lines.append("")
    lines.append("2. Work-precision (stiffness criterion; errors vs the reference)")
    lines.append(f"   {'setting':38s} {'wall s':>7s} {'evals':>7s} {'steps':>6s} "
                 f"{'max|dpitch|':>11s} {'max|dp| m':>10s} {'max dRMS%':>9s}")
    for r in results["work_precision"]:
        if r.get("stable"):
            lines.append(f"   {r['name']:38s} {r['wall_time']:7.2f} "
                         f"{r['derivative_evaluations']:7d} {r['steps']:6d} "
                         f"{r['max_pitch_diff']:11.2e} {r['max_position_diff']:10.2e} "
                         f"{r['max_rms_diff_percent']:9.3f}")
        else:
            lines.append(f"   {r['name']:38s} {r.get('wall_time', float('nan')):7.2f} "
                         f"{r.get('derivative_evaluations', 0):7d} "
                         f"{r.get('steps', 0):6d}   unstable / failed")
    best = results.get("fastest_within_1_percent")
    lines.append(f"   fastest with every RMS within 1 %: {best or 'none'}")
    lines.append("")
    tb = results.get("tension_block")
    if tb:
        lines.append(f"3. Tension block, {tb['poses']} poses of the manoeuvre "
                     f"({tb['feasible_poses']} feasible)")
        for key, e in tb["methods"].items():
            agree = e.get("max_rel_objective_diff")
            extra = (f"  max rel objective diff {agree:.1e}, max |dT| "
                     f"{e.get('max_tension_diff_N', float('nan')):.2e} N"
                     if agree is not None else f"  ({e.get('note', '')})")
            lines.append(f"   {key:22s} {e['us_per_solve']:8.1f} us/solve{extra}")
        lines.append("")
    bb = results.get("batch")
    if bb:
        lines.append(f"4. Batch API, N = {bb['poses']} poses "
                     f"(feasibility: {bb['feasibility_method']}, "
                     f"{100 * bb['feasible_fraction']:.1f} % feasible under gravity)")
        for key, e in bb["timings"].items():
            lines.append(f"   {key:24s} {e['poses_per_s']:12.3g} poses/s "
                         f"({e['seconds'] * 1e3:.1f} ms)")
        ck = bb["check"]
        lines.append(f"   vs scalar on {ck['poses']} poses: geometry {ck['max_geometry_diff']:.1e}, "
                     f"N N^T {ck['max_projector_diff']:.1e}, K_bb rel "
                     f"{ck['max_rel_k_beta_beta_diff']:.1e}, feasibility "
                     f"{ck['feasibility_agreement']}/{ck['poses']}")
        lines.append("")
    bl = results.get("blocks")
    if bl:
        lines.append("5. Blocks, us per evaluation (alone, CPU time): " + ", ".join(
            f"{k} {v:.1f}" for k, v in bl["per_evaluation_us"].items()))
        if bl["per_sample_us"]:
            lines.append("   per sample: " + ", ".join(f"{k} {v:.0f}"
                                                       for k, v in bl["per_sample_us"].items()))
        lines.append(f"   whole diagram derivative: {bl['diagram_derivative_us']:.1f} us; one log "
                     f"sample, beyond it: {bl.get('log_sample_us', float('nan')):.1f} us")
        for key, tb in results.get("time_budget", {}).items():
            f = tb["fraction"]
            lines.append(f"   where the time of {key} ({tb['wall_time']:.2f} s) goes: "
                         + ", ".join(f"{k.replace('_', ' ')} {100 * v:.0f} %"
                                     for k, v in f.items())
                         + (" (estimates from per-call timings taken apart from the run)"
                            if tb["estimated_over_wall"] <= 1.0 else
                            f" (the per-call timings add up to "
                            f"{100 * tb['estimated_over_wall']:.0f} % of the wall time: the "
                            f"machine was slower while they ran)"))
        lines.append("   changes (before -> after, us):")
        for e in results["optimisation_log"]:
            lines.append(f"     {e['step']}. {e['block']}: {e['before_us']:g} -> "
                         f"{e['after_us']:g}")
        lines.append("")
    lr = results.get("long_run")
    if lr:
        lines.append(f"6. {lr['duration']:g}-s simulation in a fresh process: "
                     f"{lr['wall_time']:.1f} s wall, {lr['realtime_factor']:.2f}x real time, "
                     f"peak RSS {lr['process_peak_rss_mb']:.0f} MB (pitch ramp slowed to the "
                     f"paper's sweep over the longer time)")
        if lr.get("error"):
            lines.append(f"   FAILED: {lr['error']}")
        lines.append("")
    lines.append("Targets:")
    for key, t in results["targets"].items():
        if t.get("measured") is None:
            lines.append(f"   {key:22s} {t['target']:>10s}  not measured")
        else:
            lines.append(f"   {key:22s} {t['target']:>10s}  measured {t['measured']:.4g} "
                         f"({'met' if t['met'] else 'NOT met'}, {t['ratio_to_target']:.2f}x "
                         f"the target)  {t['what']}")
    return "\n".join(lines)


README_START = "<!-- bench:start -->"
README_END = "<!-- bench:end -->"


def render_readme_section(results) -> str:
    """A Markdown summary of a benchmark run for the README (targets and the manoeuvre)."""
    m = results["machine"]
    lines = [f"Measured by `make bench` on {m['platform']}, {m['cpus']} CPUs, drake {m['drake']}"
             + (" (quick mode: a smoke test)" if results.get("quick") else "") + ":", "",
             "| quantity | target | measured | met |", "|---|---:|---:|:---:|"]
    for key, t in results["targets"].items():
        value = t.get("measured")
        shown = "—" if value is None else f"{value:.3g}"
        met = "—" if value is None else ("yes" if t["met"] else "**no**")
        lines.append(f"| {t['what']} | {t['target']} | {shown} | {met} |")
    lines += ["", "| manoeuvre run | wall [s] | × real time | derivative evaluations | "
              "µs per evaluation | RMS difference to reference [%] |", "|---|---:|---:|---:|---:|---:|"]
    for name, e in results["manoeuvre"].items():
        if "wall_time" not in e:
            continue
        acc = e.get("accuracy", {}).get("max_rms_diff_percent")
        lines.append(f"| {name} | {e['wall_time']:.2f} | {e['realtime_factor']:.2f} | "
                     f"{e['derivative_evaluations']} | {e['us_per_derivative']:.0f} | "
                     f"{'—' if acc is None else f'{acc:.3f}'} |")
    repeats = len(next(iter(results["manoeuvre"].values()), {}).get("wall_times", [1]))
    lines += ["", f"*scenario*: the paper scenario's integrator; *fastest*: the fastest setting of "
              f"the work-precision table within 1 % (`{results.get('fastest_within_1_percent')}`)."
              f" Each run is the fastest of {repeats} (the machine is shared)."]
    return "\n".join(lines) + "\n"


def _atomic_json(path, data):
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=".json")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=1, default=_json_default)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


def main(output_folder="results/bench", quick=False, progress_factory=None,
         scenario=None, stream=None) -> dict:
    """Run the benchmark, print the report, write ``bench.json`` and
    ``work_precision.png`` into ``output_folder``; return the results dict.

    ``quick``: a 1-s manoeuvre, three integrator settings, 200 poses for the tension
    block, N = 1e4 for the batch API and no 60-s run (a smoke test, not the benchmark).
    ``progress_factory(label)`` returns a callable ``(done, total)`` shown while each
    simulation runs (e.g. :class:`cdpr_drake.cli.ProgressBar`).
    """
    from cdpr_drake.rig import load_rig
    from cdpr_drake.scenario import load_scenario

    stream = sys.stdout if stream is None else stream
    os.makedirs(output_folder, exist_ok=True)
    base = load_scenario() if scenario is None else copy.deepcopy(scenario)
    if quick:
        base.duration = min(base.duration, 1.0)
    rig = load_rig(base.rig) if base.rig else load_rig()
    t_start = time.perf_counter()
    results = {"machine": _machine(), "quick": bool(quick), "scenario": base.name,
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
    settings = {"scenario": None}
    if best is not None:
        settings["fastest"] = next(c for c in configs if c.name == best["name"])
    results["manoeuvre"] = manoeuvre_benchmark(base, refs, settings,
                                               progress_factory=progress_factory,
                                               repeats=1 if quick else 3)
    accurate = [e for e in results["manoeuvre"].values()
                if e.get("accuracy", {}).get("max_rms_diff_percent", float("inf")) < 1.0]
    results["best_realtime_factor"] = max((e["realtime_factor"] for e in accurate),
                                          default=None)
    results["tension_block"] = tension_benchmark(base, rig, 200 if quick else 1000,
                                                 repeats=2 if quick else 5)
    results["batch"] = batch_benchmark(rig, 10000 if quick else 100000,
                                       repeats=2 if quick else 5)
    results["blocks"] = block_timings(base, n=500 if quick else 2000,
                                      repeats=3 if quick else 5)
    results["time_budget"] = {key: time_budget(e, results["blocks"], base)
                              for key, e in results["manoeuvre"].items()
                              if e["criterion"] == "stiffness" and "wall_time" in e}
    results["optimisation_log"] = [dict(e) for e in OPTIMISATION_LOG]
    if not quick:
        results["long_run"] = long_run_memory(60.0)
    results["targets"] = _target_table(results)
    results["bench_wall_time"] = time.perf_counter() - t_start
    _atomic_json(os.path.join(output_folder, "bench.json"), results)
    print(format_report(results), file=stream)
    print(f"\nwritten: {os.path.join(os.path.abspath(output_folder), 'bench.json')}, "
          f"{os.path.abspath(results['work_precision_png'])}", file=stream)
    return results


if __name__ == "__main__":  # pragma: no cover
    args = [a for a in sys.argv[1:] if a != "--quick"]
    main(args[0] if args else "results/bench", quick="--quick" in sys.argv)
