"""The run-health verdict: did a simulation go wrong? Computed from the logs alone.

``assess(results)`` checks the logged signals of one run against the rig's limits and the
scenario's ``health:`` thresholds (:class:`HealthLimits`) and returns a :class:`HealthReport`:
a verdict ``"ok"``, ``"warn"`` or ``"fail"`` and one :class:`HealthCheck` per rule, each
with its level, the measured value, the limit, the wires or drives involved, the time of the
worst sample and how long the rule's condition held. The checks, in order:

``completion``
    ``fail`` when the run was stopped early (``results.stats["stopped"]``, with its reason)
    or is incomplete (``results.complete`` False, or the logs end more than one log period
    before the scenario's duration).
``non_finite``
    ``fail`` on any NaN or infinite value in any logged signal.
``tension_above_max``, ``tension_below_min``, ``slack``
    The actual wire tensions (``wire_tension``) against the rig's [t_min, t_max] widened by
    ``tension_tolerance``; ``tension_below_min`` counts taut wires only, ``slack`` the wires
    that carry no tension (``wire_slack``; worst value: the deepest slack l0 - l [m], from the
    drive angles and the wires' home lengths). A broken wire (``wire_broken``) is left out
    from its break on: the ``faults`` check names it.
``torque_saturation``
    How long a drive's command was outside its torque limits (``saturated_time``).
``position_error``, ``pitch_error``, ``attitude_error``
    Tracking: |p - p_d| [m], |beta - beta_d| [rad] and the angle of R_d^T R [rad] (all three
    rotation axes) against ``max_position_error``, ``max_pitch_error``, ``max_attitude_error``.
``infeasible_tension``
    Samples where the tension optimiser found no distribution within its bounds
    (``tension_status`` infeasible count); their duration is count x ``tension.period``.
``faults``
    ``warn`` naming every fault of the scenario that became active (``fault_active``).
``balance_consistency``
    With the balance's forward kinematics: ``warn`` when its wire lengths disagree with every
    pose (``length_residual``, docs/model.md §14.5) by more than the sensors' healthy errors
    can (or ``max_length_residual``), naming the wires whose reading (tension sensor or
    encoder) best explains the disagreement; samples with a slack or broken wire are left out.
    The load estimate is then suspect; the run itself is judged by the other rules.

The duration rules: a condition that holds for 0 s is ``ok``, for at most ``brief_duration``
in total a brief excursion (``warn``), for longer a sustained one (``fail``); a condition that
holds for more than half the run (:data:`SUSTAINED_FRACTION`) is sustained whatever the run's
length, so that a run shorter than ``brief_duration`` can fail too. Durations sum
the log intervals of the samples where the condition holds (a sample stands for the interval
to the next one), so they resolve to the log period. A signal that is not logged is reported
as not checked (``ok``).

``write_health(report, folder)`` writes ``health.json``; :func:`read_health` reads it back.
"""

import json
import math
import os
from dataclasses import asdict, dataclass, field
from typing import Optional

import numpy as np

from cdpr_drake.model.run_series import attitude_errors
from cdpr_drake.scenario.health_limits import HealthLimits
from cdpr_drake.model.kinematics import as_rotation_matrix, wire_geometry
from cdpr_drake.sim.run_folder import atomic_write
from cdpr_drake.systems.aircraft import rotation_from_quaternion
from cdpr_drake.systems.faults import describe_fault
from cdpr_drake.systems.wires import home_wire_lengths

__all__ = ["HealthLimits", "HealthCheck", "HealthReport", "LEVELS", "assess", "write_health",
           "read_health", "HEALTH_FILE"]

#: The verdict levels, mildest first.
LEVELS = ("ok", "warn", "fail")
HEALTH_FILE = "health.json"


@dataclass
class HealthCheck:
    """One rule of the verdict and what it found.

    ``value`` is the measured worst value (in ``unit``), ``limit`` the bound it is held to,
    ``wires`` the wires or drives involved, ``time`` the time of the worst sample [s],
    ``duration`` how long the condition held [s], ``rule`` which rule set the level."""

    name: str
    level: str
    message: str
    value: Optional[float] = None
    limit: Optional[float] = None
    unit: str = ""
    wires: list = field(default_factory=list)
    time: Optional[float] = None
    duration: float = 0.0
    rule: str = ""

    def to_dict(self) -> dict:
        return {k: _plain(v) for k, v in asdict(self).items()}


@dataclass
class HealthReport:
    """The verdict of one run: ``verdict`` is the worst level of ``checks``."""

    verdict: str
    checks: list

    @property
    def fired(self) -> list:
        """The checks that are not ``ok``, worst first."""
        return sorted((c for c in self.checks if c.level != "ok"),
                      key=lambda c: -LEVELS.index(c.level))

    def check(self, name) -> HealthCheck:
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(f"no health check {name!r}; the checks are "
                       f"{[c.name for c in self.checks]}")

    def summary(self) -> str:
        """One line: the verdict and the rules that fired."""
        fired = self.fired
        if not fired:
            return "ok: every check passed"
        return f"{self.verdict}: " + "; ".join(f"{c.name} ({c.level}): {c.message}"
                                               for c in fired)

    def format(self) -> str:
        """Several lines: the verdict, then one line per check that fired."""
        lines = [f"run health: {self.verdict.upper()}"]
        for c in self.fired:
            lines.append(f"  {c.level:<4} {c.name}: {c.message} [{c.rule}]")
        if not self.fired:
            lines.append(f"  every check passed ({len(self.checks)} checks)")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {"verdict": self.verdict, "fired": [c.name for c in self.fired],
                "checks": [c.to_dict() for c in self.checks]}

    @classmethod
    def from_dict(cls, data) -> "HealthReport":
        return cls(data["verdict"], [HealthCheck(**c) for c in data["checks"]])


def _plain(v):
    if isinstance(v, (np.floating, np.integer)):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


def write_health(report: HealthReport, folder) -> str:
    """Write ``folder/health.json`` (atomically) and return its path."""
    os.makedirs(folder, exist_ok=True)
    return atomic_write(os.path.join(folder, HEALTH_FILE),
                        lambda f: json.dump(report.to_dict(), f, indent=1))


def read_health(folder) -> Optional[HealthReport]:
    """The report in ``folder/health.json``, or None when there is none."""
    path = os.path.join(folder, HEALTH_FILE)
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return HealthReport.from_dict(json.load(f))


# ---------------------------------------------------------------------------
# The checks
# ---------------------------------------------------------------------------

#: A condition holding for more than this fraction of the run's logged time is sustained
#: whatever its length: a short run cannot hide a failure behind ``brief_duration``.
SUSTAINED_FRACTION = 0.5


def _by_duration(duration, limits, span) -> tuple:
    """(level, rule) of a condition that held for ``duration`` seconds of a run whose samples
    stand for ``span`` seconds (the sum of :func:`_weights`)."""
    if duration <= 0:
        return "ok", "never"
    if span > 0 and duration > SUSTAINED_FRACTION * span:
        return "fail", (f"sustained: {duration:.3g} s, more than {SUSTAINED_FRACTION:.0%} of "
                        f"the run's {span:.3g} s")
    if duration <= limits.brief_duration:
        return "warn", f"brief: {duration:.3g} s <= brief_duration {limits.brief_duration:g} s"
    return "fail", f"sustained: {duration:.3g} s > brief_duration {limits.brief_duration:g} s"


def _weights(time) -> np.ndarray:
    """The log interval each sample stands for [s] (to the next sample; the last one gets the
    previous interval)."""
    n = len(time)
    if n < 2:
        return np.zeros(n)
    dt = np.diff(time)
    return np.append(dt, dt[-1])


def _names(rig, mask) -> list:
    return [rig.wire_names[i] for i in np.flatnonzero(mask)]


def _not_checked(name, signal) -> HealthCheck:
    return HealthCheck(name, "ok", f"not checked: {signal} is not logged", rule="not logged")


def _completion(results, scenario) -> HealthCheck:
    stopped = (getattr(results, "stats", None) or {}).get("stopped")
    if stopped:
        reason = stopped.get("reason", "stopped") if isinstance(stopped, dict) else str(stopped)
        when = stopped.get("time") if isinstance(stopped, dict) else None
        return HealthCheck("completion", "fail", f"stopped early: {reason}"
                           + (f" at t = {when:.4g} s" if isinstance(when, (int, float)) else ""),
                           time=when, rule="a stopped run fails")
    end = float(results.time[-1]) if len(results.time) else None
    expected = float(scenario.simulator_config.start_time) + float(scenario.duration)
    short = end is None or end < expected - float(scenario.log_period) - 1e-9
    if getattr(results, "complete", True) is False or short:
        return HealthCheck("completion", "fail", "incomplete: the run ended before its duration"
                           + (f" (last sample at t = {end:.4g} s of {expected:g} s)"
                              if end is not None else " (no samples)"),
                           value=end, limit=expected, unit="s", time=end,
                           rule="an incomplete run fails")
    return HealthCheck("completion", "ok", "the run completed", value=end, limit=expected,
                       unit="s", rule="completed")


#: Logged estimates that hold NaN until their first sample (the balance's load estimate,
#: docs/model.md §14): NaN rows before their first finite one are "no estimate yet".
NOT_YET_ESTIMATED = ("estimated_aero_wrench", "length_residual")


def _non_finite(results) -> HealthCheck:
    first, signals = None, []
    for name, data in results.signals.items():
        bad = ~np.isfinite(np.asarray(data, float))
        if name.endswith(NOT_YET_ESTIMATED) and bad.ndim > 1:
            finite_rows = np.flatnonzero(~bad.any(axis=1))
            if finite_rows.size:                 # an estimate that never comes still fails
                bad[:finite_rows[0]] = False
        if bad.any():
            k = int(np.flatnonzero(bad.any(axis=1))[0]) if bad.ndim > 1 else int(
                np.flatnonzero(bad)[0])
            signals.append(name)
            t = float(results.time[k])
            first = t if first is None else min(first, t)
    if not signals:
        return HealthCheck("non_finite", "ok", "every logged value is finite", rule="none")
    return HealthCheck("non_finite", "fail", f"non-finite values in {', '.join(signals)} from "
                       f"t = {first:.4g} s", time=first, rule="any non-finite value fails")


def _intact(results, m) -> np.ndarray:
    """(n, m) True where the wire is not broken."""
    if "wire_broken" in results.signals:
        return ~(np.asarray(results["wire_broken"]) > 0.5)
    return np.ones((len(results.time), m), bool)


def _tension_checks(results, rig, limits, w) -> list:
    if "wire_tension" not in results.signals:
        return [_not_checked(n, "wire_tension") for n in
                ("tension_above_max", "tension_below_min", "slack")]
    T = np.asarray(results["wire_tension"], float)
    intact = _intact(results, rig.num_wires)
    slack = (np.asarray(results["wire_slack"]) > 0.5 if "wire_slack" in results.signals
             else T <= 0.0) & intact
    tol = limits.tension_tolerance
    t_min, t_max = np.asarray(rig.t_min, float), np.asarray(rig.t_max, float)
    out = []
    above = (T > t_max + tol) & intact
    out.append(_tension_check("tension_above_max", above, T - t_max, T, t_max, results.time, w,
                              rig, limits, "above t_max", worst=np.argmax))
    below = (T < t_min - tol) & intact & ~slack
    out.append(_tension_check("tension_below_min", below, t_min - T, T, t_min, results.time, w,
                              rig, limits, "below t_min (taut)", worst=np.argmax))
    out.append(_slack_check(results, rig, limits, slack, w))
    return out


def _tension_check(name, mask, excess, T, limit, time, w, rig, limits, what, worst):
    duration = float(np.sum(w[mask.any(axis=1)]))
    level, rule = _by_duration(duration, limits, float(np.sum(w)))
    if not mask.any():
        return HealthCheck(name, "ok", f"no intact wire {what}", unit="N", rule=rule,
                           limit=float(limit.max() if name.endswith("max") else limit.min()))
    e = np.where(mask, excess, -np.inf)
    k, i = np.unravel_index(int(worst(e)), e.shape)
    wires = _names(rig, mask.any(axis=0))
    return HealthCheck(name, level, f"{', '.join(wires)} {what} for {duration:.3g} s; worst "
                       f"{T[k, i]:.4g} N on {rig.wire_names[i]} at t = {time[k]:.4g} s (limit "
                       f"{limit[i]:g} N)", value=float(T[k, i]), limit=float(limit[i]), unit="N",
                       wires=wires, time=float(time[k]), duration=duration, rule=rule)


def _slack_check(results, rig, limits, slack, w) -> HealthCheck:
    duration = float(np.sum(w[slack.any(axis=1)]))
    level, rule = _by_duration(duration, limits, float(np.sum(w)))
    if not slack.any():
        return HealthCheck("slack", "ok", "no intact wire went slack", unit="m", rule=rule)
    wires = _names(rig, slack.any(axis=0))
    per_wire = {rig.wire_names[i]: float(np.sum(w[slack[:, i]])) for i in
                np.flatnonzero(slack.any(axis=0))}
    depth = _slack_depth(results, rig)
    if depth is not None:
        d = np.where(slack, depth, -np.inf)
        k, i = np.unravel_index(int(np.argmax(d)), d.shape)
        worst = f"; deepest {1e3 * depth[k, i]:.3g} mm slack (l0 - l) on {rig.wire_names[i]}"
        value = float(depth[k, i])
    else:
        k, i = np.argwhere(slack)[0]
        worst, value = "", None
    longest = max(per_wire, key=per_wire.get)
    return HealthCheck("slack", level, f"{', '.join(wires)} slack for {duration:.3g} s (longest "
                       f"{longest}, {per_wire[longest]:.3g} s){worst} at t = "
                       f"{results.time[k]:.4g} s", value=value, limit=0.0, unit="m", wires=wires,
                       time=float(results.time[k]), duration=duration, rule=rule)


def _slack_depth(results, rig):
    """(n, m) l0 - l [m] from the logged drive angles and geometric lengths, with the wires'
    unstretched lengths at theta = 0 equal to their home lengths (the diagram's default)."""
    if "drive_state" not in results.signals or "wire_length" not in results.signals:
        return None
    m = rig.num_wires
    l0 = home_wire_lengths(rig) - np.asarray(rig.r) * np.asarray(results["drive_state"])[:, :m]
    return l0 - np.asarray(results["wire_length"])


def _saturation_check(results, rig, limits, w) -> HealthCheck:
    if "saturated_time" in results.signals:
        per_drive = np.asarray(results["saturated_time"], float)[-1]
    elif "torque_saturated" in results.signals:
        per_drive = (np.asarray(results["torque_saturated"]) > 0.5).T @ w
    else:
        return _not_checked("torque_saturation", "saturated_time")
    duration = float(per_drive.max()) if per_drive.size else 0.0
    level, rule = _by_duration(duration, limits, float(np.sum(w)))
    if duration <= 0:
        return HealthCheck("torque_saturation", "ok", "no drive saturated", unit="s", rule=rule)
    i = int(np.argmax(per_drive))
    drives = _names(rig, per_drive > 0)
    first = None
    if "torque_saturated" in results.signals:
        hits = np.flatnonzero(np.asarray(results["torque_saturated"])[:, i] > 0.5)
        first = float(results.time[hits[0]]) if hits.size else None
    return HealthCheck("torque_saturation", level, f"drive{'s' if len(drives) > 1 else ''} "
                       f"{', '.join(drives)} saturated; "
                       f"longest {duration:.3g} s (drive {rig.wire_names[i]})"
                       + (f", first at t = {first:.4g} s" if first is not None else ""),
                       value=duration, limit=limits.brief_duration, unit="s", wires=drives,
                       time=first, duration=duration, rule=rule)


def _tracking_checks(results, limits, w) -> list:
    out = []
    time = results.time
    have_motion = "aircraft_state" in results.signals and "desired_motion" in results.signals
    if have_motion:
        x, xd = np.asarray(results["aircraft_state"]), np.asarray(results["desired_motion"])
        position = np.linalg.norm(x[:, :3] - xd[:, :3], axis=1)
        out.append(_bound_check("position_error", position, limits.max_position_error, "m",
                                time, w, limits, "|p - p_d|"))
    else:
        out.append(_not_checked("position_error", "desired_motion"))
    if "aircraft_rpy" in results.signals and "desired_rpy" in results.signals:
        pitch = np.asarray(results["aircraft_rpy"])[:, 1] - np.asarray(results["desired_rpy"])[:, 1]
        pitch = np.abs((pitch + math.pi) % (2 * math.pi) - math.pi)
        out.append(_bound_check("pitch_error", pitch, limits.max_pitch_error, "rad", time, w,
                                limits, "|beta - beta_d|"))
    else:
        out.append(_not_checked("pitch_error", "desired_rpy"))
    if have_motion:
        out.append(_bound_check("attitude_error", attitude_errors(x[:, 3:7], xd[:, 3:7]),
                                limits.max_attitude_error, "rad", time, w, limits,
                                "angle of R_d^T R"))
    else:
        out.append(_not_checked("attitude_error", "desired_motion"))
    return out


def _bound_check(name, error, bound, unit, time, w, limits, what) -> HealthCheck:
    if not len(error):
        return HealthCheck(name, "ok", "no samples", limit=bound, unit=unit, rule="no samples")
    finite = np.where(np.isfinite(error), error, np.inf)
    over = finite > bound
    duration = float(np.sum(w[over]))
    level, rule = _by_duration(duration, limits, float(np.sum(w)))
    k = int(np.argmax(finite))
    message = (f"max {what} = {finite[k]:.3g} {unit} at t = {time[k]:.4g} s (bound {bound:g} "
               f"{unit})" + (f", above it for {duration:.3g} s" if duration > 0 else ""))
    return HealthCheck(name, level, message, value=float(finite[k]), limit=float(bound),
                       unit=unit, time=float(time[k]), duration=duration, rule=rule)


def _infeasible_check(results, scenario, limits) -> HealthCheck:
    if "tension_status" not in results.signals:
        return _not_checked("infeasible_tension", "tension_status")
    count = np.asarray(results["tension_status"], float)[:, 1]
    total = int(round(float(count[-1]))) if len(count) else 0
    period = float(scenario.tension.period)
    duration = total * period
    level, rule = _by_duration(duration, limits, float(np.sum(_weights(results.time))))
    if total <= 0:
        return HealthCheck("infeasible_tension", "ok", "every tension sample was feasible",
                           value=0.0, rule=rule)
    first = float(results.time[np.flatnonzero(count > 0.5)[0]])
    return HealthCheck("infeasible_tension", level, f"{total} tension samples without a "
                       f"distribution within the bounds ({duration:.3g} s at "
                       f"{period:g} s per sample), the first by t = {first:.4g} s",
                       value=float(total), unit="samples", time=first, duration=duration,
                       rule=rule)


def _fault_check(results, scenario, rig) -> HealthCheck:
    configs = list(getattr(scenario, "faults", []) or [])
    if not configs:
        return HealthCheck("faults", "ok", "no faults in the scenario", value=0.0, rule="none")
    if "fault_active" not in results.signals:
        return _not_checked("faults", "fault_active")
    active = np.asarray(results["fault_active"]) > 0.5
    named, wires, first = [], [], None
    for k, config in enumerate(configs):
        if k < active.shape[1] and active[:, k].any():
            t = float(results.time[np.flatnonzero(active[:, k])[0]])
            named.append(f"{describe_fault(config)} (active from t = {t:.4g} s)")
            where = getattr(config, "wire", None) or getattr(config, "drive", None)
            if where and where not in wires:
                wires.append(where)
            first = t if first is None else min(first, t)
    if not named:
        return HealthCheck("faults", "ok", f"{len(configs)} fault(s) in the scenario, none "
                           f"active during the run", value=0.0, rule="none active")
    return HealthCheck("faults", "warn", "active: " + "; ".join(named), value=float(len(named)),
                       unit="faults", wires=wires, time=first,
                       rule="an active fault warns; its effects are judged by the other rules")


def _consistency_check(results, scenario, rig, limits) -> HealthCheck:
    name = "balance_consistency"
    if "length_residual" not in results.signals:
        return HealthCheck(name, "ok", "not checked: no length_residual logged (the balance's "
                           "forward kinematics gives one)", rule="not logged")
    residual = np.asarray(results["length_residual"], float)
    m = residual.shape[1]
    # A slack or broken wire is not straight: its length is no measurement of the pose.
    taut = _intact(results, m).all(axis=1)
    if "wire_slack" in results.signals:
        taut &= ~(np.asarray(results["wire_slack"]) > 0.5).any(axis=1)
    sampled = np.isfinite(residual).all(axis=1) & taut
    if not sampled.any():
        return HealthCheck(name, "ok", "not checked: no residual sample with every wire taut",
                           rule="no sample")
    limit, how = _residual_limit(results, scenario, rig, limits)
    size = np.where(sampled, np.abs(np.nan_to_num(residual)).max(axis=1), 0.0)
    excess = size / limit
    k = int(np.argmax(excess))
    worst, at = float(size[k]), float(limit[k])
    rule = (f"a residual above {how} warns: the load estimate is suspect "
            f"(health.max_length_residual sets a fixed limit)")
    if excess[k] <= 1.0:
        return HealthCheck(name, "ok", f"the balance's wire lengths fit one pose to "
                           f"{1e3 * float(size.max()):.3g} mm (limit {1e3 * float(limit.min()):.3g}"
                           f" mm or more, {how})", value=float(size.max()),
                           limit=float(limit.min()), unit="m", rule=rule)
    motion = (results["estimated_motion"][k] if "estimated_motion" in results.signals
              else results["desired_motion"][k] if "desired_motion" in results.signals else None)
    suspects = [] if motion is None else _suspect_wires(rig, residual[k], motion)
    first = float(results.time[np.flatnonzero(excess > 1.0)[0]])
    blame = (f"; best explained by {_suspects_text(suspects)}" if suspects else
             "; no pose is logged to tell which wire's reading")
    return HealthCheck(
        name, "warn", f"the balance's wire lengths disagree with every pose by up to "
        f"{1e3 * worst:.3g} mm at t = {results.time[k]:.4g} s (limit {1e3 * at:.3g} mm there, "
        f"{how}), from t = {first:.4g} s{blame}: the load estimate is suspect", value=worst,
        limit=at, unit="m", wires=suspects, time=first, rule=rule)


#: How many standard deviations of the gauges' errors (through the stretch compensation) the
#: derived length-residual limit allows, on top of one encoder count.
RESIDUAL_SIGMAS = 4.0
#: The smallest derived limit [m]: exact sensors leave only rounding.
RESIDUAL_FLOOR = 1e-6


def _residual_limit(results, scenario, rig, limits):
    """(limit per sample (n,) [m], how it was set). ``health.max_length_residual`` when given;
    else from the balance's sensors: a healthy reading of wire i is off by at most about one
    encoder count of wire, rho 2 pi / counts, plus the gauge's error through the stretch
    compensation, l0 / EA times sqrt(bias_std^2 + (gain_error_std t_i)^2 + noise_std^2), and the
    residual's entries are no larger than the errors of the lengths (P is a projector); the
    limit is one count plus RESIDUAL_SIGMAS of the gauge part at the largest measured tension."""
    n = len(results.time)
    if limits.max_length_residual is not None:
        value = float(limits.max_length_residual)
        return np.full(n, value), f"health.max_length_residual {1e3 * value:g} mm"
    balance = scenario.balance
    counts = getattr(balance.encoder, "counts_per_turn", 0) or 0
    count = 2.0 * np.pi * float(np.max(rig.r)) / counts if counts > 0 else 0.0
    gauges = balance.tension_sensor
    bias, gain, noise = (float(getattr(gauges, f, 0.0) or 0.0)
                         for f in ("bias_std", "gain_error_std", "noise_std"))
    signal = "measured_tension" if "measured_tension" in results.signals else "wire_tension"
    tension = (np.nanmax(np.abs(np.asarray(results[signal], float)), axis=1)
               if signal in results.signals else np.full(n, float(np.max(rig.t_max))))
    lengths = (np.asarray(results["wire_length"], float) if "wire_length" in results.signals
               else np.tile(home_wire_lengths(rig), (n, 1)))
    compliance = np.max(lengths / np.asarray(rig.ea, float), axis=1)       # l0 / EA [m/N]
    sigma = np.sqrt(bias ** 2 + (gain * np.nan_to_num(tension)) ** 2 + noise ** 2)
    limit = np.maximum(count + RESIDUAL_SIGMAS * compliance * sigma, RESIDUAL_FLOOR)
    return limit, (f"one encoder count, {1e6 * count:.3g} µm, + {RESIDUAL_SIGMAS:g} sigma of "
                   f"the gauges' errors through the stretch compensation")


def _suspects_text(suspects) -> str:
    if len(suspects) == 1:
        return f"the reading of {suspects[0]} (its tension sensor or encoder)"
    return (f"the reading of one of {', '.join(suspects)} (a tension sensor or encoder; "
            f"their errors leave the same residual, the redundant lengths cannot tell them "
            f"apart)")


def _suspect_wires(rig, residual, motion) -> list:
    """The wires whose single length error best explains ``residual`` at the pose of
    ``motion``: to first order a length error d on wire i leaves the residual -d P e_i, P the
    projector onto the lengths no pose change can make (the null space of J); the score of
    wire i is |e . P e_i| / |P e_i|, and wires within 1 % of the best score are named."""
    J = np.asarray(wire_geometry(rig, motion[:3], as_rotation_matrix(
        rotation_from_quaternion(motion[3:7]))).J)
    P = np.eye(rig.num_wires) - J.T @ np.linalg.solve(J @ J.T, J)
    norms = np.linalg.norm(P, axis=0)
    scores = np.where(norms > 1e-9, np.abs(residual @ P) / np.maximum(norms, 1e-300), 0.0)
    return [rig.wire_names[i] for i in np.flatnonzero(scores >= 0.99 * scores.max())]


def assess(results, rig=None, scenario=None) -> HealthReport:
    """The health verdict of ``results`` (a :class:`cdpr_drake.Results`, complete or partial).

    ``rig`` defaults to the scenario's rig, ``scenario`` to ``results.scenario``; the
    thresholds are ``scenario.health`` (:class:`HealthLimits`)."""
    if scenario is None:
        scenario = results.scenario
    if rig is None:
        rig = scenario.load_rig()
    limits = getattr(scenario, "health", None) or HealthLimits()
    time = np.asarray(results.time, float)
    checks = [_completion(results, scenario)]
    if len(time) == 0:
        checks.append(HealthCheck("non_finite", "fail", "no samples were logged",
                                  rule="a run without samples fails"))
    else:
        w = _weights(time)
        checks.append(_non_finite(results))
        checks += _tension_checks(results, rig, limits, w)
        checks.append(_saturation_check(results, rig, limits, w))
        checks += _tracking_checks(results, limits, w)
        checks.append(_infeasible_check(results, scenario, limits))
        checks.append(_fault_check(results, scenario, rig))
        checks.append(_consistency_check(results, scenario, rig, limits))
    verdict = max((c.level for c in checks), key=LEVELS.index)
    return HealthReport(verdict, checks)
