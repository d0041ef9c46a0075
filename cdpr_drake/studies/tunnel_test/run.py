"""Running a tunnel test: the wind-on run, the tare, the load sources and their reduction.

:func:`tunnel_test` simulates the test's scenario once in the wind and, with a tare, once more
without it; replays the balance on both (:func:`cdpr_drake.studies.balance_replay.replay_balance`,
each sensor set with each estimator); evaluates the scenario's wind block along the commanded
and the actual motion; and reduces every source to coefficients in wind axes
(:mod:`cdpr_drake.model.aero_reduction`). The sources:

* ``truth_commanded``: the wind block's load along the desired motion (a rigid sting that
  follows the command; no suspension), ``truth_actual`` along the motion the body made;
* ``balance_<estimator>_<sensor set>``: the balance's estimate, and
  ``balance_<estimator>_tared_<sensor set>`` with the tare run's estimate at the same time
  subtracted (the inertial and gravity tare of a real balance).

A pitch-pause gives a polar (each dwell's mean and its 95 % interval); a forced oscillation the
harmonic fit over whole cycles after ``discard_cycles`` and the derivatives of
:data:`cdpr_drake.model.aero_reduction.DERIVATIVES`.
"""

import copy
import math
import time as _time
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from cdpr_drake.model.aero_reduction import (
    coefficients_in_wind_axes, corrected_for_response, dwell_means, fit_harmonic,
    oscillation_derivatives, reduced_frequency, sampled_sensor_response)
from cdpr_drake.model.registry import build_block
from cdpr_drake.model.rig import load_rig
from cdpr_drake.model.run_series import rotation_matrices
from cdpr_drake.studies.sweep import dask_client
from cdpr_drake.studies.balance_replay import replay_balance
from cdpr_drake.studies.balance_replay import BALANCE_ESTIMATORS, BALANCE_SENSOR_SETS
from cdpr_drake.studies.tunnel_test.config import (
    TunnelTest, load_tunnel_test, tare_scenario, test_scenario)
from cdpr_drake.systems.tunnel_motions import ForcedOscillation, build_test_motion

__all__ = ["TunnelTestResult", "tunnel_test", "wind_block_loads", "TRUTH_SOURCES"]

TRUTH_SOURCES = ("truth_commanded", "truth_actual")


@dataclass
class TunnelTestResult:
    """What :func:`tunnel_test` measured.

    ``kind``: "polar" (pitch-pause) or "oscillation"; ``record``: the test's own record (motion,
    airspeed, air_density, area, chord, span, reduced_frequency, moment_reference_point), so
    that anyone can redo the reduction; ``time`` (n,) [s] and ``variable`` (n,) the commanded
    test variable [rad, or m for heave]; ``coefficients[source]`` (n, 6), columns
    :data:`~cdpr_drake.model.aero_reduction.COEFFICIENTS`; polar: ``polar[source]`` =
    ``{"alpha_deg", "mean" (k, 6), "ci95" (k, 6)}``; oscillation: ``fits[source]`` and
    ``derivatives[name][source]`` = ``{"value", "ci95"}`` (with repeats, the mean of the
    repeats and the interval of that mean from their spread, beside ``ci95_single_run``,
    the first run's own interval); ``repeats``: each repeat's derivatives; ``runs``: the wind-on and wind-off Results; ``wall_time`` [s]."""

    test: TunnelTest
    kind: str
    record: dict
    time: np.ndarray
    variable: np.ndarray
    coefficients: dict
    polar: dict = field(default_factory=dict)
    fits: dict = field(default_factory=dict)
    derivatives: dict = field(default_factory=dict)
    runs: dict = field(default_factory=dict)
    repeats: list = field(default_factory=list)
    wall_time: float = 0.0

    @property
    def sources(self) -> list:
        return list(self.coefficients)


def wind_block_loads(wind_config, rig, states) -> np.ndarray:
    """(n, 6) the ``aero_wrench`` of the scenario's wind block at each aircraft state (n, 13)
    (its turbulence, a discrete state, at zero)."""
    block = build_block("wind", wind_config, rig)
    context = block.CreateDefaultContext()
    has_state = block.HasInputPort("aircraft_state")
    out = block.GetOutputPort("aero_wrench")
    wrenches = np.empty((len(states), 6))
    for k, x in enumerate(states):
        if has_state:
            block.GetInputPort("aircraft_state").FixValue(context, x)
        wrenches[k] = out.Eval(context)
    return wrenches


def _dynamic_pressure(wind):
    return 0.5 * wind.air_density * wind.airspeed ** 2


def _record(test, scenario, motion):
    w = scenario.wind
    config = test.motion
    record = {"airspeed": float(w.airspeed), "air_density": float(w.air_density),
              "area": float(w.area), "chord": float(w.chord), "span": float(w.span),
              "flow_direction": [float(x) for x in w.flow_direction],
              "dynamic_pressure": _dynamic_pressure(w),
              "moment_reference_point": [float(x) for x in test.moment_reference_point]}
    if isinstance(config, ForcedOscillation):
        record["motion"] = {"axis": config.axis, "mean_deg": float(config.mean_deg),
                            "mean_m": float(config.mean_m),
                            "amplitude_deg" if config.axis != "heave" else "amplitude_m":
                                float(config.amplitude),
                            "frequency_hz": float(config.frequency_hz),
                            "cycles": int(config.cycles), "ramp_cycles": int(config.ramp_cycles),
                            "lead_in": float(config.lead_in),
                            "discard_cycles": int(test.reduction.discard_cycles)}
        length = w.chord if config.axis in ("pitch", "heave") else w.span
        record["reduced_frequency"] = reduced_frequency(motion.omega, length, w.airspeed)
    else:
        record["motion"] = {"axis": "pitch", "alphas_deg": [float(a) for a in config.alphas_deg],
                            "dwell": float(config.dwell), "transition": float(config.transition),
                            "averaging_window": float(test.reduction.averaging_window)}
    return record


def _coefficients(wrenches, quaternions, test, wind):
    return coefficients_in_wind_axes(
        wrenches, rotation_matrices(quaternions), test.moment_reference_point,
        dynamic_pressure=_dynamic_pressure(wind), area=wind.area, chord=wind.chord,
        span=wind.span, flow_direction=wind.flow_direction)


def _balance_wrenches(test, results, rig, seed=None):
    sets = {k: BALANCE_SENSOR_SETS[k] for k in test.sensor_sets}
    estimators = {k: BALANCE_ESTIMATORS[k] for k in test.estimators}
    return replay_balance(results, sets, estimators, rig, seed=seed)


def _measure(test: TunnelTest, seed_offset: int = 0):
    """One realisation: (scenario, motion, time, variable, coefficients, runs)."""
    from cdpr_drake.sim.simulate import simulate

    scenario = test_scenario(test, seed_offset)
    rig = load_rig(scenario.rig) if scenario.rig else load_rig()
    motion = build_test_motion(test.motion, rig)
    results = simulate(scenario)
    runs = {"wind_on": results}
    replay = _balance_wrenches(test, results, rig) if test.estimators and test.sensor_sets \
        else None
    n = len(replay.time) if replay is not None else len(results.time) - 1
    time = np.asarray(results.time, float)[:n]
    desired = np.asarray(results["desired_motion"], float)[:n]
    actual = np.asarray(results["aircraft_state"], float)[:n]
    wind = scenario.wind
    coefficients = {
        "truth_commanded": _coefficients(wind_block_loads(wind, rig, desired[:, :13]),
                                         desired[:, 3:7], test, wind),
        "truth_actual": _coefficients(wind_block_loads(wind, rig, actual), actual[:, 3:7],
                                      test, wind)}
    tare = None
    if replay is not None and test.tare is not None:
        off_scenario = tare_scenario(scenario)
        off = simulate(off_scenario)
        runs["wind_off"] = off
        tare = _balance_wrenches(test, off, rig,
                                 seed=off_scenario.random_seed + test.tare.seed_offset)
        if not np.array_equal(tare.time, replay.time):
            raise RuntimeError("tunnel_test: the tare run's samples are not the test run's")
    if replay is not None:
        for set_name in test.sensor_sets:
            for est in test.estimators:
                q = replay.motion[set_name][est][:, 3:7]
                q = np.where(np.isfinite(q).all(axis=1, keepdims=True), q, desired[:, 3:7])
                w = replay.wrench[set_name][est]
                coefficients[f"balance_{est}_{set_name}"] = _coefficients(w, q, test, wind)
                if tare is not None:
                    coefficients[f"balance_{est}_tared_{set_name}"] = _coefficients(
                        w - tare.wrench[set_name][est], q, test, wind)
    variable = np.array([motion.variable(t)[0] for t in time])
    return scenario, motion, time, variable, coefficients, runs


def balance_response(test, source, omega) -> complex:
    """H(omega) of the balance source's tension sensors (1 for ideal ones and the truths): a
    sampled gauge's first-order filter and the one period the estimator reads it late
    (docs/model.md §14.2)."""
    if not source.startswith("balance_"):
        return 1.0
    gauges = BALANCE_SENSOR_SETS[source.rsplit("_", 1)[1]].tension_sensor
    period = getattr(gauges, "period", None)
    if period is None:
        return 1.0
    return sampled_sensor_response(omega, period, getattr(gauges, "bandwidth", 0.0))


def _reduce_oscillation(test, motion, time, coefficients, record):
    start, end = motion.full_amplitude_interval
    start += test.reduction.discard_cycles * motion.period
    dt = float(np.median(np.diff(time)))
    inside = (time >= start - 1e-9) & (time < end - 0.5 * dt)
    fits, derivatives = {}, {}
    for source, C in coefficients.items():
        # NaN where an estimator has no estimate yet (its first sample): outside the cycles.
        fit = fit_harmonic(time[inside], C[inside], motion.omega, motion.lead_in,
                           batches=motion.cycles - test.reduction.discard_cycles)
        response = balance_response(test, source, motion.omega)
        if response != 1.0:
            fit = corrected_for_response(fit, response)
        fits[source] = fit
        values = oscillation_derivatives(fit, motion.axis, motion.amplitude, motion.omega,
                                         airspeed=record["airspeed"], chord=record["chord"],
                                         span=record["span"])
        for name, (value, ci) in values.items():
            derivatives.setdefault(name, {})[source] = {"value": value, "ci95": ci}
    return fits, derivatives


def _reduce_polar(test, motion, time, coefficients):
    polar = {}
    for source, C in coefficients.items():
        mean, ci = dwell_means(time, C, motion.dwell_intervals(),
                               test.reduction.averaging_window)
        polar[source] = {"alpha_deg": [math.degrees(a) for a in motion.alphas], "mean": mean,
                         "ci95": ci}
    return polar


def _one(test: TunnelTest, k: int) -> dict:
    """Repeat k's derivatives (for Dask workers)."""
    scenario, motion, time, variable, coefficients, _ = _measure(test, k)
    record = _record(test, scenario, motion)
    return _reduce_oscillation(test, motion, time, coefficients, record)[1]


def _repeat_derivatives(test: TunnelTest, first: dict) -> list:
    """The derivatives of each seeded repeat (the first already measured), on Dask through
    the sweep's client (:func:`cdpr_drake.studies.sweep.dask_client`) with ``workers`` > 0."""
    count = test.repeats
    if test.workers > 0:
        with dask_client(test.workers, None, count - 1) as client:
            futures = [client.submit(_one, test, k, pure=False) for k in range(1, count)]
            rest = client.gather(futures)
    else:
        rest = [_one(test, k) for k in range(1, count)]
    return [first] + list(rest)


def _combine(repeats: list) -> dict:
    combined = {}
    for name in repeats[0]:
        combined[name] = {}
        for source in repeats[0][name]:
            values = np.array([r[name][source]["value"] for r in repeats])
            half = float(stats.t.ppf(0.975, len(values) - 1) * values.std(ddof=1)
                         / math.sqrt(len(values)))
            combined[name][source] = {"value": float(values.mean()), "ci95": half,
                                      "ci95_single_run": repeats[0][name][source]["ci95"],
                                      "repeats": len(values)}
    return combined


def tunnel_test(test) -> TunnelTestResult:
    """Run the tunnel test ``test`` (a :class:`TunnelTest`, a file or a shipped test's name) and
    reduce it (module doc)."""
    started = _time.perf_counter()
    if not isinstance(test, TunnelTest):
        test = load_tunnel_test(test)
    test = copy.deepcopy(test)
    scenario, motion, time, variable, coefficients, runs = _measure(test)
    record = _record(test, scenario, motion)
    result = TunnelTestResult(test, "oscillation" if isinstance(test.motion, ForcedOscillation)
                              else "polar", record, time, variable, coefficients, runs=runs)
    if result.kind == "oscillation":
        result.fits, result.derivatives = _reduce_oscillation(test, motion, time, coefficients,
                                                              record)
        if test.repeats > 1:
            result.repeats = _repeat_derivatives(test, result.derivatives)
            result.derivatives = _combine(result.repeats)
    else:
        result.polar = _reduce_polar(test, motion, time, coefficients)
    result.wall_time = _time.perf_counter() - started
    return result
