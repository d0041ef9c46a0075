"""Text, tables and figures of the paper's Section 6 experiment and of the balance.

The numbers come from :mod:`cdpr_drake.studies.metrics` (re-exported here), whose docstring
defines them; this module renders them: a summary dictionary (built by
:mod:`cdpr_drake.studies.experiment`) becomes the Markdown of summary.md and of the README's
sections, and saved runs become the paper's figures.

* Run health: the summary's ``health`` holds each run's verdict (:mod:`cdpr_drake.sim.health`).
  The report opens with it; when a run's verdict is ``fail`` the comparison table and its
  note are not shown (a sentence says which run failed and why instead). The README
  section shows the verdicts only when one is not ``ok``.

The main job's figures are :mod:`cdpr_drake.view.plots`'s (the ones ``cdpr-drake plot`` draws
for any saved run), under the paper's figure names (:func:`make_figures`).
"""

import json
import math
import os
from string import Template

import numpy as np

from cdpr_drake.view import plots
from cdpr_drake.sim.run_folder import atomic_write
from cdpr_drake.model.run_series import tracking_errors
from cdpr_drake.studies.metrics import PAPER_IMPROVEMENT_PERCENT, PAPER_VALUES, failed_runs, rms

__all__ = [
    "CRITERION_LABELS", "FIGURE_FILES", "README_START",
    "README_END", "format_run_summary", "format_results_table", "render_note",
    "render_readme_section", "update_readme", "format_sensitivity_table", "render_report",
    "make_figures", "write_json", "render_health", "withheld_balance_text",
    "BALANCE_README_START", "BALANCE_README_END", "format_balance_table",
    "render_balance_note", "render_balance_section", "format_balance_sweep_table",
    "format_balance_airspeed_table", "balance_figure", "render_balance_report",
]


CRITERION_LABELS = {"stiffness": "stiffness LP", "min_tension": "minimum tension",
                    "paper": "paper Steps 1-4"}


README_START = "<!-- results-table:start -->"
README_END = "<!-- results-table:end -->"

_COLORS = {"stiffness": "tab:blue", "min_tension": "tab:orange", "paper": "tab:green"}


def _health_verdict(results):
    """``verdict (detail)`` of ``results.health``, None when the results have none: for a
    :class:`~cdpr_drake.sim.health.HealthReport` the names of the checks that fired (its
    ``format()`` gives their messages), for a dict its ``verdict`` and ``summary``."""
    from cdpr_drake.sim.health import HealthReport

    health = getattr(results, "health", None)
    if health is None:
        return None
    if isinstance(health, HealthReport):
        verdict, detail = health.verdict, ", ".join(c.name for c in health.fired)
    elif isinstance(health, dict):
        verdict, detail = health.get("verdict"), health.get("summary")
    else:
        raise TypeError(f"results.health is a {type(health).__name__}; expected the "
                        f"HealthReport of cdpr_drake.sim.health.assess (or a dict with 'verdict')")
    return f"{verdict}" + (f" ({detail})" if detail else "")


def format_run_summary(results, rig, with_health=True) -> str:
    """A short text summary of one run (what ``cdpr-drake simulate`` prints): the tracking
    errors (max |e| and RMS, actual minus desired, as :func:`tracking_errors`) of pitch [mrad],
    x and z of O' [mm]; the desired and actual tension ranges [N] and the motor torque
    command range [N m] against the rig's limits; with ``with_health`` the health verdict
    when ``results`` has one (``simulate`` prints ``results.health.format()`` instead).
    Signals the run did not log are named as missing."""
    stats = results.stats or {}
    duration = float(results.time[-1] - results.time[0]) if len(results.time) else 0.0
    head = f"{duration:g} s simulated"
    if stats.get("wall_time"):
        head += (f" in {stats['wall_time']:.2f} s ({stats.get('realtime_factor', 0.0):.1f}x "
                 f"real time, {stats.get('derivative_evaluations', 0)} derivative evaluations)")
    lines = [head]
    needed = ("aircraft_rpy", "desired_rpy", "aircraft_state", "desired_motion")
    missing = [name for name in needed if name not in results.signals]
    if missing:
        lines.append(f"tracking errors: not available (no {', '.join(missing)} logged)")
    else:
        err = tracking_errors(results)
        lines.append("tracking error (actual - desired)    max |e|        RMS")
        for key, label, scale in (("pitch", "pitch [mrad]", 1e3), ("x", "x of O' [mm]", 1e3),
                                  ("z", "z of O' [mm]", 1e3)):
            e = scale * err[key]
            lines.append(f"  {label:<32} {np.max(np.abs(e)):>9.4g} {rms(e):>10.4g}")
    t_min, t_max = float(np.min(rig.t_min)), float(np.max(rig.t_max))
    for name, label in (("desired_tension", "desired tension"), ("wire_tension",
                                                                 "actual tension")):
        if name not in results.signals:
            lines.append(f"{label}: not logged")
            continue
        lo, hi = float(results[name].min()), float(results[name].max())
        inside = lo >= t_min - 1e-6 and hi <= t_max + 1e-6
        lines.append(f"{label + ' [N]':<20} {lo:9.1f} .. {hi:<9.1f} limits [{t_min:g}, "
                     f"{t_max:g}]: {'inside' if inside else 'OUTSIDE'}")
    if "torque_command" in results.signals:
        tau = float(np.min(np.minimum(np.abs(rig.tau_min), np.abs(rig.tau_max))))
        lo, hi = float(results["torque_command"].min()), float(results["torque_command"].max())
        inside = max(abs(lo), abs(hi)) <= tau + 1e-9
        lines.append(f"{'torque command [N m]':<20} {lo:9.3g} .. {hi:<9.3g} limits ±{tau:g}: "
                     f"{'inside' if inside else 'OUTSIDE (saturated in the drives)'}")
    else:
        lines.append("torque command: not logged")
    if "wire_slack" in results.signals:
        slack = int(np.count_nonzero(np.any(results["wire_slack"] > 0.5, axis=1)))
        if slack:
            lines.append(f"slack wire in {slack} of {len(results.time)} samples")
    verdict = _health_verdict(results) if with_health else None
    if verdict is not None:
        lines.append(f"health: {verdict}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------
# Tables and text
# ---------------------------------------------------------------------------

def _g(x, digits=3):
    """A number with ``digits`` significant digits (plain or exponent form)."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}g}"


def _rng(a, b, fmt="{:.0f}"):
    return f"{fmt.format(a)} – {fmt.format(b)}"


def _pct(x):
    return "n/a" if x is None or not math.isfinite(x) else f"{x:+.1f} %"


def format_results_table(summary) -> str:
    """The Markdown table: one row per quantity; paper and ours for both criteria."""
    s, mt = summary["stiffness"], summary["min_tension"]
    ps, pm = PAPER_VALUES["stiffness"], PAPER_VALUES["min_tension"]
    imp = summary["comparison"]["improvement_percent"]
    dash = "—"
    rows = [("Pitching stiffness K_ββ range [N m/rad]",
             _rng(ps["k_beta_beta_min"], ps["k_beta_beta_max"]),
             _rng(s["k_beta_beta_min"], s["k_beta_beta_max"]),
             _rng(pm["k_beta_beta_min"], pm["k_beta_beta_max"]),
             _rng(mt["k_beta_beta_min"], mt["k_beta_beta_max"])),
            ("K_XX range [N/m]", "(Fig. 5)", _rng(s["k_xx_min"], s["k_xx_max"]),
             "(Fig. 7)", _rng(mt["k_xx_min"], mt["k_xx_max"])),
            ("K_ZZ range [N/m]", "(Fig. 5)", _rng(s["k_zz_min"], s["k_zz_max"]),
             "(Fig. 7)", _rng(mt["k_zz_min"], mt["k_zz_max"]))]
    for key, label, unit in (("pitch", "Pitch error", "rad"), ("x", "X position error", "m"),
                             ("z", "Z position error", "m")):
        for stat in ("max", "rms"):
            k = f"{key}_err_{stat}"
            rows.append((f"{label} {'max' if stat == 'max' else 'RMS'} [{unit}]",
                         _g(ps[k]), _g(s[k]), _g(pm[k]), _g(mt[k])))
    for key, label in (("pitch_err_rms", "pitch"), ("x_err_rms", "X"), ("z_err_rms", "Z")):
        rows.append((f"RMS reduction vs min-tension, {label} [%]",
                     f"{PAPER_IMPROVEMENT_PERCENT[key]:g} %", _pct(imp[key]),
                     "(baseline)", "(baseline)"))
    names = summary.get("wire_names") or [f"w{i + 1}" for i in range(len(s["tension_range_per_wire"]))]
    for i, name in enumerate(names):
        rows.append((f"Desired tension range, {name} [N]", "(Fig. 4)",
                     _rng(*s["tension_range_per_wire"][i], fmt="{:.1f}"), "(Fig. 6)",
                     _rng(*mt["tension_range_per_wire"][i], fmt="{:.1f}")))
    rows.append(("Max motor torque \\|τ\\| [N m]", dash, _g(s["torque_abs_max"]), dash,
                 _g(mt["torque_abs_max"])))
    header = ("| Quantity | Paper, stiffness | Ours, stiffness | Paper, min-tension | "
              "Ours, min-tension |\n|---|---:|---:|---:|---:|")
    return header + "\n" + "\n".join("| " + " | ".join(r) + " |" for r in rows)


def _wind_description(summary) -> str:
    w = summary["scenario"]["wind"]
    text = (f"quasi-steady aerodynamic model (`cdpr_drake.model.aero.QuasiSteadyWind`) at "
            f"{w['airspeed']:g} m/s, flow along {w['flow_direction']}")
    if any(float(x) != 0.0 for x in w["turbulence_std"]):
        text += (f", turbulence std {w['turbulence_std']} m/s (seed "
                 f"{summary['scenario']['random_seed']})")
    else:
        text += ", no turbulence"
    return text


_NOTE_WIND = Template("*Wind:* ${wind}, the same for both criteria${along}. Duration ${duration} s.")
_NOTE_WIND_ALONG = Template(
    " (along the run: vertical force F_z ${fz_min} to ${fz_max} N, F_x ${fx_min} to ${fx_max} N, "
    "moment about y ${my_min} to ${my_max} N m, world frame)")
_NOTE_STIFFNESS = Template(
    "*Stiffness* is K = K_e + K_g (docs/model.md §7.2) at the **desired** pose with the "
    "**desired** (optimiser) tensions, as in the paper's Figs. 5/7; at the actual pose with "
    "the actual wire tensions: K_ββ ${kbb_s} (stiffness) vs ${kbb_m} (min-tension) N m/rad, "
    "K_XX ${kxx_s} vs ${kxx_m} N/m, K_ZZ ${kzz_s} vs ${kzz_m} N/m.")
_NOTE_WHY = Template(
    "*Why absolute values differ from the paper.* (docs/model.md §12) Table 1's wire data "
    "(EA = 94 247 N) give an elastic K_ββ of about 23.6 kN m/rad, about 3x the paper's "
    "8.3–8.7 kN m/rad, so the paper's absolute stiffness cannot be reproduced from its own "
    "data. (docs/model.md §12) The paper's wind loads came from unpublished measurements; with "
    "our wind model, the Eq. 19 feed-forward and a continuous PD servo our RMS tracking "
    "errors (stiffness criterion) are ${pitch} (pitch), ${x} (X) and ${z} (Z) than the "
    "paper's. The start is in equilibrium with gravity and inertia only (the wind is not in the "
    "feed-forward, docs/model.md §9.3), so the first ~0.3 s show the wires settling under the "
    "wind. Comparable are the *ratios* between the criteria: the stiffness gains and the RMS "
    "reductions in percent.")
_NOTE_CRITERION = Template(
    "*Stiffness criterion vs minimum tension.* Along the whole manoeuvre K_XX is ${kxx} "
    "(+${kxx_lo} to +${kxx_hi} %), K_ZZ is ${kzz} (+${kzz_lo} to +${kzz_hi} %), and K_ββ is "
    "${kbb}: on this rig at the home position the null-space tensions have zero gradient on "
    "K_ββ (to ~1e-12), so the LP can only raise K_XX and K_ZZ, which it does by maximising "
    "sum t_i/l_i and driving wires to their upper bound (desired tensions up to ${t_hi} N; "
    "t_max = ${t_max} N). ${kbb_claim}")
_NOTE_KBB_CLAIM = ("**The paper's pitch-stiffness gain (7600–8000 → 8300–8700 N m/rad) is not "
                   "reproduced.**")
_NOTE_TRACKING_AXIS = Template("${axis} RMS ${change} (paper: drops by ${paper} %)")
_NOTE_NOT_REPRODUCED = Template(" **The paper's claim of a lower ${axes} RMS error with the "
                                "stiffness criterion is not reproduced by our model.**")
_NOTE_LIMITS_RUN = Template(
    "${label}: desired ${t_lo}–${t_hi} N (${t_in} [${t_min}, ${t_max}] N), actual "
    "${a_lo}–${a_hi} N (${a_in}), max |τ| ${tau} N m (${tau_in} ±${tau_limit} N m), "
    "${infeasible} infeasible tension samples, ${slack} samples with a slack wire")
_NOTE_MARGIN = Template(
    " The optimiser keeps the desired tensions ${margin} N inside the limits "
    "(`tension.bound_margin`), so that the wind, which the Eq. 19 feed-forward leaves out, "
    "does not push the actual tensions past them.")
_AXES = (("pitch_err_rms", "pitch"), ("x_err_rms", "X"), ("z_err_rms", "Z"))


def _inside(ok) -> str:
    return "inside" if ok else "**outside**"


def render_note(summary) -> str:
    """The note under the table: which K, why absolute values differ, what is comparable,
    and which of the paper's claims our model does not reproduce (the ``_NOTE_*`` templates
    filled from the numbers)."""
    s, mt, c = summary["stiffness"], summary["min_tension"], summary["comparison"]
    chk, gain, imp = c["checks"], c["stiffness_gain_percent"], c["improvement_percent"]
    wind = summary.get("wind_range", {})
    along = _NOTE_WIND_ALONG.substitute(
        {k: f"{wind[k]:.1f}" if k.startswith("fz") else f"{wind[k]:.2f}"
         for k in ("fz_min", "fz_max", "fx_min", "fx_max", "my_min", "my_max")}) if wind else ""
    sa, ma = s["actual"], mt["actual"]
    stiffness = _NOTE_STIFFNESS.substitute(
        {f"{k}_{who}": _rng(e[f"{name}_min"], e[f"{name}_max"])
         for k, name in (("kbb", "k_beta_beta"), ("kxx", "k_xx"), ("kzz", "k_zz"))
         for who, e in (("s", sa), ("m", ma))})
    higher = {True: "higher", False: "**not** everywhere higher"}
    kbb_higher = chk["k_beta_beta_higher_everywhere"]
    criterion = _NOTE_CRITERION.substitute(
        kxx=higher[chk["k_xx_higher_everywhere"]], kzz=higher[chk["k_zz_higher_everywhere"]],
        kxx_lo=f"{gain['k_xx'][0]:.1f}", kxx_hi=f"{gain['k_xx'][1]:.1f}",
        kzz_lo=f"{gain['k_zz'][0]:.1f}", kzz_hi=f"{gain['k_zz'][1]:.1f}",
        kbb="higher" if kbb_higher else (f"**not higher** (largest difference "
                                         f"{chk['k_beta_beta_max_abs_difference']:.3g} N m/rad)"),
        t_hi=f"{s['tension_max']:.0f}", t_max=f"{chk['t_max']:g}",
        kbb_claim="" if kbb_higher else _NOTE_KBB_CLAIM)
    parts = []
    for key, label in _AXES:
        ours = imp[key]
        change = ("is unchanged (0.0 %)" if abs(ours) < 0.05 else
                  f"{'drops' if ours > 0 else '**rises**'} by {abs(ours):.1f} %")
        parts.append(_NOTE_TRACKING_AXIS.substitute(
            axis=label, change=change, paper=f"{PAPER_IMPROVEMENT_PERCENT[key]:g}"))
    tracking = "*Tracking.* With the stiffness criterion the " + "; ".join(parts) + "."
    not_reproduced = [label for key, label in _AXES if imp[key] <= 0]
    if not_reproduced:
        tracking += _NOTE_NOT_REPRODUCED.substitute(axes=", ".join(not_reproduced))
    lim = [_NOTE_LIMITS_RUN.substitute(
        label=label, t_lo=f"{e['tension_min']:.1f}", t_hi=f"{e['tension_max']:.1f}",
        t_in=_inside(chk[f"{key}_desired_tensions_within_limits"]),
        t_min=f"{chk['t_min']:g}", t_max=f"{chk['t_max']:g}",
        a_lo=f"{e['actual_tension_min']:.1f}", a_hi=f"{e['actual_tension_max']:.1f}",
        a_in=_inside(chk[f"{key}_actual_tensions_within_limits"]),
        tau=f"{e['torque_abs_max']:.3g}", tau_in=_inside(chk[f"{key}_torques_within_limits"]),
        tau_limit=f"{chk['tau_limit']:g}", infeasible=e["infeasible_samples"],
        slack=e["slack_samples"])
        for key, label, e in (("stiffness", "stiffness", s), ("min_tension", "min-tension", mt))]
    margin = summary.get("scenario", {}).get("tension_bound_margin", 0.0)
    why = _NOTE_MARGIN.substitute(margin=f"{margin:g}") if margin else ""
    return "\n".join([
        _NOTE_WIND.substitute(wind=_wind_description(summary), along=along,
                              duration=f"{summary['scenario']['duration']:g}"), "",
        stiffness, "",
        _NOTE_WHY.substitute(pitch=_smaller(s, "pitch"), x=_smaller(s, "x"), z=_smaller(s, "z")),
        "",
        criterion, "",
        tracking, "",
        "*Limits.* " + "; ".join(lim) + "." + why])


def render_health(summary) -> list:
    """Markdown lines: each run's health verdict and the rules that fired."""
    health = summary.get("health") or {}
    if not health:
        return []
    verdicts = ", ".join(f"{CRITERION_LABELS.get(k, k)} **{h['verdict']}**"
                         for k, h in health.items())
    lines = [f"*Run health* (`health.json` in each run's log folder): {verdicts}."]
    for key, h in health.items():
        for check in h["checks"]:
            if check["level"] != "ok":
                lines.append(f"- {CRITERION_LABELS.get(key, key)}: {check['level']} "
                             f"`{check['name']}`: {check['message']} ({check['rule']})")
    failed = failed_runs(summary)
    if failed:
        lines += ["", f"**The comparison table is not shown: {_failed_names(failed)}**, so "
                      f"their numbers do not describe the suspension working as intended. Fix "
                      f"the scenario (or the limits in its `health:` section) and run again; "
                      f"the logs are kept for diagnosis."]
    return lines


def _failed_names(failed) -> str:
    names = ", ".join(CRITERION_LABELS.get(k, k) for k in failed)
    return f"the run(s) {names} failed their health checks"


def withheld_balance_text(summary) -> str:
    """Why the balance comparison is not presented: the runs that failed (call only then)."""
    return (f"**The balance comparison (measured vs true load, and whether the stiffness "
            f"criterion improves it) is withheld: {_failed_names(failed_runs(summary))}**, so "
            f"the loads measured on them say nothing about the balance working as intended. "
            f"Its numbers stay in summary.json, for diagnosis only.")


def _smaller(ours, axis) -> str:
    """'N x smaller' for one RMS error of ours against the paper's stiffness column."""
    paper = PAPER_VALUES["stiffness"][f"{axis}_err_rms"]
    value = ours[f"{axis}_err_rms"]
    return f"{paper / value:.0f}x smaller" if value > 0 else "not measurable"


def render_readme_section(summary, results_dir="results", image=None) -> str:
    """The Markdown block the README shows between the results-table markers.

    ``results_dir``: the results folder the text names (``make run``'s); it is named, never
    linked, since it is not committed. ``image``: a committed figure (path relative to the
    README) shown under the table.
    """
    figs = summary.get("figures", {})
    text = [f"Section 6 experiment as run by `cdpr-drake run` (scenario "
            f"`{summary['scenario']['name']}`; regenerate with "
            f"`cdpr-drake run --update-readme README.md`).", ""]
    health = summary.get("health") or {}
    if any(h.get("verdict") != "ok" for h in health.values()):
        text += render_health(summary) + [""]
    if not failed_runs(summary):
        text += [format_results_table(summary), "", render_note(summary)]
    if image:
        text += ["", f"![Pitch angle and pitch error, both criteria (Fig. 8)]({image})"]
    if figs:
        names = ", ".join(f"`{os.path.basename(path)}`" for path in figs.values())
        logs = " ".join(f"{results_dir}/{path}" for key, path in
                        summary.get("logs", {}).items() if key in ("stiffness", "min_tension"))
        text += ["", f"`make run` writes every figure into `{results_dir}/figures/` ({names}); "
                 f"`cdpr-drake plot {logs or results_dir + '/logs/stiffness'} --output DIR` "
                 f"draws them again from the saved logs."]
    return "\n".join(text) + "\n"


def update_readme(readme_path, section, start=None, end=None) -> bool:
    """Replace the text between the ``start`` and ``end`` markers (default README_START and
    README_END) in ``readme_path`` by ``section``.

    ``section`` is a string or a summary dict (rendered with :func:`render_readme_section`).
    Writes atomically; returns True when the file changed. Raises ValueError when the
    markers are missing, repeated or out of order.
    """
    README_START = start or globals()["README_START"]  # noqa: N806 (local override)
    README_END = end or globals()["README_END"]  # noqa: N806
    if isinstance(section, dict):
        section = render_readme_section(section)
    with open(readme_path, encoding="utf-8") as f:
        text = f.read()
    n_start, n_end = text.count(README_START), text.count(README_END)
    if n_start != 1 or n_end != 1:
        raise ValueError(f"{readme_path}: expected one {README_START!r} and one {README_END!r} "
                         f"marker, found {n_start} and {n_end}; add the two markers on their "
                         f"own lines where the results table goes")
    i, j = text.index(README_START), text.index(README_END)
    if j < i:
        raise ValueError(f"{readme_path}: {README_END!r} comes before {README_START!r}; put "
                         f"the start marker first")
    new = text[:i + len(README_START)] + "\n" + section.strip("\n") + "\n" + text[j:]
    if new == text:
        return False
    _atomic_text(readme_path, new)
    return True


def format_sensitivity_table(rows) -> str:
    """Markdown table of the sensitivity study (rows from :mod:`cdpr_drake.studies.experiment`)."""
    header = ("| Wind | K_XX gain [%] | K_ZZ gain [%] | K_ββ gain [%] | Pitch RMS stiff / min "
              "[rad] | RMS reduction pitch / X / Z [%] | max T_d stiff [N] | infeasible "
              "samples stiff / min |\n|---|---:|---:|---:|---:|---:|---:|---:|")
    out = [header]
    for r in rows:
        g, imp = r["stiffness_gain_percent"], r["improvement_percent"]
        s, m = r["stiffness"], r["min_tension"]
        out.append(
            f"| {r['case']} | {g['k_xx'][0]:+.1f} … {g['k_xx'][1]:+.1f} | "
            f"{g['k_zz'][0]:+.1f} … {g['k_zz'][1]:+.1f} | "
            f"{g['k_beta_beta'][0]:+.2g} … {g['k_beta_beta'][1]:+.2g} | "
            f"{_g(s['pitch_err_rms'])} / {_g(m['pitch_err_rms'])} | "
            f"{imp['pitch_err_rms']:+.1f} / {imp['x_err_rms']:+.1f} / {imp['z_err_rms']:+.1f} | "
            f"{s['tension_max']:.1f} | {s['infeasible_samples']} / {m['infeasible_samples']} |")
    return "\n".join(out)


def _format_paper_algorithm(pa) -> str:
    cl, off = pa["closed_loop"], pa["offline"]
    lines = ["| | closed loop (paper block vs LP block) | offline (same logged desired poses) |",
             "|---|---:|---:|",
             f"| max \\|T_paper − T_LP\\| [N] | {_g(cl['max_abs_tension_difference'])} | "
             f"{_g(off['max_abs_tension_difference'])} |",
             f"| max \\|objective difference\\| | {_g(cl['max_abs_objective_difference'])} | "
             f"{_g(off['max_abs_objective_difference'])} |",
             f"| max relative objective difference | "
             f"{_g(cl['max_relative_objective_difference'])} | "
             f"{_g(off['max_relative_objective_difference'])} |"]
    t = off["solve_time_us"]
    lines += ["", f"Solve time on {off['samples']} desired poses of the run "
              f"(median / mean / max, µs, {off['repeats']} passes):", "",
              "| solver | median | mean | max |", "|---|---:|---:|---:|"]
    for name, v in t.items():
        lines.append(f"| {name} | {v['median']:.0f} | {v['mean']:.0f} | {v['max']:.0f} |")
    return "\n".join(lines)


def render_report(summary) -> str:
    """The full Markdown report: table, note, paper algorithm, sensitivity, files."""
    out = ["# Section 6 experiment: stiffness criterion vs minimum tension", ""]
    health = render_health(summary)
    if health:
        out += health + [""]
    if not failed_runs(summary):
        out += [format_results_table(summary), "", render_note(summary), ""]
    if "paper_algorithm" in summary:
        out += ["## The paper's fast algorithm (Steps 1-4) against the stiffness LP", "",
                _format_paper_algorithm(summary["paper_algorithm"]), ""]
    if "balance" in summary:
        out += render_balance_report(summary)
    if summary.get("sensitivity"):
        out += ["## Sensitivity (same comparison, other winds)", "",
                "Gains are min … max along the run of 100 (K_stiffness / K_min-tension − 1) "
                "(desired pose, desired tensions); RMS reduction > 0 means a smaller error "
                "with the stiffness criterion.", "",
                format_sensitivity_table(summary["sensitivity"]), ""]
        robust = summary.get("sensitivity_conclusion")
        if robust:
            out += [robust, ""]
    if summary.get("figures"):
        out += ["## Figures", ""] + [f"- `{name}`: {path}" for name, path in
                                      summary["figures"].items()] + [""]
    if summary.get("wall_time") is not None:
        out += [f"Wall time of the experiment: {summary['wall_time']:.1f} s."]
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------

#: The main job's figures: name -> file in the figures folder.
FIGURE_FILES = {
    "fig4_tension_stiffness": "fig4_tension_stiffness.png",
    "fig6_tension_min_tension": "fig6_tension_min_tension.png",
    "fig5_7_stiffness": "fig5_7_stiffness.png",
    "fig8_pitch": "fig8_pitch.png",
    "fig9_position_error": "fig9_position_error.png",
    "wind_wrench": "wind_wrench.png",
    "motor_torque": "motor_torque.png",
}


def make_figures(runs, rig, folder, k_desired=None, k_actual=None) -> dict:
    """Write the main job's PNG figures into ``folder``; return {name: path relative to
    ``folder``} (:data:`FIGURE_FILES`), drawn by :mod:`cdpr_drake.view.plots` (the figures
    ``cdpr-drake plot`` draws, under the paper's figure names).

    ``runs``: {"stiffness": Results, "min_tension": Results}; ``k_desired``/``k_actual``:
    {key: stiffness_series} (computed when None).
    """
    from cdpr_drake.view import plots

    missing = [key for key in ("stiffness", "min_tension") if key not in runs]
    if missing:
        raise ValueError(f"make_figures compares the stiffness and min_tension runs; {missing} "
                         f"missing from runs {sorted(runs)} (for any runs use "
                         f"cdpr_drake.view.plots.plot_runs or `cdpr-drake plot`)")
    os.makedirs(folder, exist_ok=True)
    keys = ("stiffness", "min_tension")
    labelled = {CRITERION_LABELS[k]: runs[k] for k in keys}
    colors = {CRITERION_LABELS[k]: _COLORS[k] for k in keys}

    def by_label(series):
        return None if series is None else {CRITERION_LABELS[k]: series[k] for k in keys
                                            if k in series}

    p = {k: os.path.join(folder, v) for k, v in FIGURE_FILES.items()}
    plots.tension_figure(runs["stiffness"], rig, p["fig4_tension_stiffness"],
                         "Stiffness criterion (Fig. 4)")
    plots.tension_figure(runs["min_tension"], rig, p["fig6_tension_min_tension"],
                         "Minimum-tension criterion (Fig. 6)")
    plots.stiffness_figure(labelled, rig, p["fig5_7_stiffness"], colors,
                           by_label(k_desired), by_label(k_actual))
    plots.pitch_figure(labelled, p["fig8_pitch"], colors)
    plots.position_error_figure(labelled, p["fig9_position_error"], colors)
    plots.wind_figure(labelled, p["wind_wrench"])
    plots.torque_figure(labelled, rig, p["motor_torque"])
    return dict(FIGURE_FILES)


# ---------------------------------------------------------------------------
# Files
# ---------------------------------------------------------------------------

def _atomic_text(path, text):
    atomic_write(path, lambda f: f.write(text))


def write_json(path, data) -> str:
    """Write ``data`` as indented JSON, atomically (NaN/inf written as null)."""
    def clean(x):
        if isinstance(x, dict):
            return {str(k): clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        if isinstance(x, (np.floating, float)):
            return float(x) if math.isfinite(x) else None
        if isinstance(x, np.integer):
            return int(x)
        if isinstance(x, np.bool_):
            return bool(x)
        return x
    _atomic_text(path, json.dumps(clean(data), indent=1, ensure_ascii=False) + "\n")
    return path


# ---------------------------------------------------------------------------
# The balance: the aerodynamic load measured from the wire tensions (docs/model.md §14)
# ---------------------------------------------------------------------------
#
# Errors are estimated minus true (the wind block's ``aero_wrench``), at the run's sample
# times from ``settle_time`` on (the wind starts on a body balanced without it, docs/model.md
# §9.3, and the wire mode rings for the first ~0.3 s, §11: then the wind is carried by the
# body's inertia, which the balance does not measure). Force and moment errors are the norms
# of the error vectors [N], [N m] (moment about O', world); "RMS" is over the samples of the
# window, "max" the largest. A load's *range* is the largest span (max - min over the window)
# of its three components: the lift's for the force, the pitching moment's for the moment.

BALANCE_README_START = "<!-- balance-table:start -->"
BALANCE_README_END = "<!-- balance-table:end -->"
BALANCE_SENSOR_LABELS = {"ideal": "ideal sensors", "realistic": "realistic sensors",
                         "realistic_tared": "realistic, wind-off tare"}
BALANCE_ESTIMATOR_LABELS = {"fk": "forward kinematics", "desired": "desired pose",
                            "fk_accelerometer": "FK, accelerometer A",
                            "fk_no_stretch": "FK without stretch compensation",
                            "fk_filtered": "FK, filtered-difference V and A"}


def _pair(entry, what):
    return f"{_g(entry[f'{what}_err_rms'])} / {_g(entry[f'{what}_err_max'])}"


def format_balance_table(balance) -> str:
    """The Markdown table "measured load vs true load" of the summary's ``balance`` entry:
    one column per criterion and sensor set, one row per estimate and error."""
    sets = [s for s in ("ideal", "realistic", "realistic_tared") if s in balance["stiffness"]]
    columns = [(c, s) for c in ("stiffness", "min_tension") for s in sets]
    header = ("| Measured load vs true load (RMS / max) | "
              + " | ".join(f"{CRITERION_LABELS[c]}, {BALANCE_SENSOR_LABELS[s]}"
                           for c, s in columns) + " |\n|---|" + "---:|" * len(columns))

    def cells(source, cell):
        out = []
        for c, s in columns:
            entry = balance[c][s].get(source)
            out.append("—" if entry is None else cell(entry, balance[c]))
        return out

    rows = []
    for source in ("fk", "fk_accelerometer", "desired", "fk_filtered", "fk_no_stretch"):
        if source not in balance["stiffness"]["ideal"]:
            continue
        label = BALANCE_ESTIMATOR_LABELS[source]
        rows.append((f"Force error [N], {label}", cells(source, lambda e, b: _pair(e, "force"))))
        if source in ("fk", "desired", "fk_accelerometer"):
            rows.append((f"Moment error [N m], {label}",
                         cells(source, lambda e, b: _pair(e, "moment"))))
            rows.append((f"Max force error / force range [%], {label}", cells(
                source, lambda e, b: f"{100 * e['force_err_max'] / b['aero_force_range']:.2g}")))
        if source not in ("desired", "fk_accelerometer"):   # the accelerometer's pose is FK's
            rows.append((f"Max position error [µm], {label}", cells(
                source, lambda e, b: f"{1e6 * e['position_err_max']:.2g}")))
    def whole_run_percent(source, c, s):
        whole = balance[c]["whole_run"]
        if source not in whole.get(s, {}):
            return "—"
        return f"{100 * whole[s][source]['force_err_max'] / whole['aero_force_range']:.2g}"

    for source in ("fk", "fk_accelerometer", "desired"):
        if "whole_run" in balance["stiffness"] and source in balance["stiffness"]["ideal"]:
            rows.append((f"Max force error from the start / the run's force range [%], "
                         f"{BALANCE_ESTIMATOR_LABELS[source]}",
                         [whole_run_percent(source, c, s) for c, s in columns]))
    return header + "\n" + "\n".join(f"| {label} | " + " | ".join(c) + " |"
                                      for label, c in rows)


def _times(a, b):
    """'N x' for a / b."""
    if not (b > 0 and math.isfinite(a)):
        return "n/a"
    return f"{a / b:.2g}x"


def _kg(entry):
    lo, hi = entry["kg_translational_range"]
    return f"{lo / 1e3:.2g}–{hi / 1e3:.2g} N/mm"


def render_balance_note(balance) -> str:
    """What the table says, from its numbers: the ideal case against the 2 % of the force range,
    the cost of the desired pose, and whether the stiffness criterion improves the measured
    loads."""
    s, m = balance["stiffness"], balance["min_tension"]
    window = s["window"]
    lines = [
        f"*How.* The suspension as a balance (docs/model.md §14): W_aero = M A + b − W_g − J t "
        f"from the measured tensions t, at the pose of forward kinematics (FK: wire lengths "
        f"from the encoders, stretched by the measured tensions) or the desired pose, V and A "
        f"from the desired motion (*FK, accelerometer A*: A from an accelerometer at O', "
        f"resolved at the FK attitude). Estimated offline on the logs of the runs above "
        f"(`cdpr_drake.studies.balance_replay.replay_balance`), compared with the wind block's true wrench "
        f"over {window[0]:g}–{window[1]:g} s (the wind starts on a body balanced without it, and "
        f"the wire mode rings for ~0.3 s: there the body's inertia carries the load, which only "
        f"a measured acceleration sees; the rows *from the start* compare from "
        f"{s['whole_run']['window'][0]:g} s). True "
        f"load there: lift span {s['aero_force_range']:.1f} N, pitching-moment span "
        f"{s['aero_moment_range']:.2f} N m. *Ideal sensors*: exact tensions, motor angles and "
        f"accelerations; "
        f"*realistic*: {balance.get('realistic_description', 'see summary.json')}.",
        ""]
    ideal = max(100 * e["ideal"]["fk"]["force_err_max"] / e["aero_force_range"] for e in (s, m))

    def from_start(source):
        return max(100 * e["whole_run"]["ideal"][source]["force_err_max"]
                   / e["whole_run"]["aero_force_range"] for e in (s, m))

    whole = ""
    if "fk_accelerometer" in s["whole_run"]["ideal"]:
        imu = from_start("fk_accelerometer")
        whole = (f" Over the whole manoeuvre, from the start, the largest force error with the "
                 f"accelerometer's A is {imu:.2g} % of the force range "
                 f"({'within' if imu <= 2.0 else '**outside**'} 2 %), against "
                 f"{from_start('fk'):.2g} % with the desired A: at the start the tensions do not "
                 f"yet carry the wind, the body's inertia does.")
    lines.append(
        f"*Ideal sensors, FK pose*: the largest force error is at most {ideal:.2g} % of the "
        f"force range with either criterion "
        f"({'within' if ideal <= 2.0 else '**outside**'} 2 %); what is left "
        f"is the body's vibration (the accelerations are the desired ones).{whole} With the "
        f"*desired "
        f"pose* the stiffness criterion's force error is "
        f"{_times(s['ideal']['desired']['force_err_rms'], m['ideal']['desired']['force_err_rms'])} "
        f"minimum tension's (RMS {_g(s['ideal']['desired']['force_err_rms'])} vs "
        f"{_g(m['ideal']['desired']['force_err_rms'])} N): at fixed tensions a pose error δX "
        f"moves −J t by K_g δX, and K_g grows with the tension: the eigenvalues of its "
        f"translational block along the run are {_kg(s)} (stiffness) and {_kg(m)} (minimum "
        f"tension). Without stretch compensation the FK pose is off by "
        f"{1e3 * s['ideal']['fk_no_stretch']['position_err_max']:.2g} mm (stiffness) and "
        f"{1e3 * m['ideal']['fk_no_stretch']['position_err_max']:.2g} mm (minimum tension).")
    lines.append("")
    rms = {(c, k): balance[c][k]["fk"]["force_err_rms"]
           for c in ("stiffness", "min_tension") for k in ("ideal", "realistic")}
    text = (f"*Realistic sensors*: FK force RMS {_g(rms['stiffness', 'realistic'])} N "
            f"(stiffness) vs {_g(rms['min_tension', 'realistic'])} N (minimum tension), "
            f"{_times(rms['stiffness', 'realistic'], rms['min_tension', 'realistic'])}; moment "
            f"RMS {_g(s['realistic']['fk']['moment_err_rms'])} vs "
            f"{_g(m['realistic']['fk']['moment_err_rms'])} N m. A gauge's gain error acts on "
            f"the whole tension it reads, and J diag(g) t is not zero for an internal tension "
            f"t (J t = 0): the stiffness criterion's tensions reach "
            f"{s['desired_tension_max']:.0f} N, minimum tension's "
            f"{m['desired_tension_max']:.0f} N.")
    if "realistic_tared" in s:
        ts, tm = s["realistic_tared"]["fk"], m["realistic_tared"]["fk"]
        rms["stiffness", "tared"] = ts["force_err_rms"]
        rms["min_tension", "tared"] = tm["force_err_rms"]
        text += (f" With a wind-off tare (the manoeuvre flown again without wind and its "
                 f"reading subtracted at the same time, as a balance is zeroed) the biases and "
                 f"the gain errors on the internal tension cancel as far as the tensions "
                 f"repeat: FK force RMS {_g(ts['force_err_rms'])} vs {_g(tm['force_err_rms'])} N, "
                 f"moment RMS {_g(ts['moment_err_rms'])} vs {_g(tm['moment_err_rms'])} N m.")
    lines.append(text)
    lines.append("")
    cases = [(k, label) for k, label in (("ideal", "ideal sensors"),
                                         ("realistic", "realistic sensors"),
                                         ("tared", "realistic sensors with the tare"))
             if ("stiffness", k) in rms]
    ratios = {k: rms["stiffness", k] / rms["min_tension", k] for k, _ in cases}
    desired = s["ideal"]["desired"]["force_err_rms"] / m["ideal"]["desired"]["force_err_rms"]

    def effect(r):
        if r < 0.95:
            return f"smaller by {100 * (1 - r):.0f} %"
        if r > 1.05:
            return f"{r:.2g}x as large"
        return f"about the same ({r:.2f}x)"

    better = [label for k, label in cases if ratios[k] < 0.95] + (
        ["the desired pose"] if desired < 0.95 else [])
    verdict = ("**On this model the stiffness criterion does not improve the measured "
               "loads.**" if not better else
               f"**On this model the stiffness criterion improves the measured loads only with "
               f"{' and '.join(better)}.**")
    lines.append(
        verdict + " Its force error (RMS over the window, FK pose) against minimum tension's: "
        + "; ".join(f"{effect(ratios[k])} with {label}" for k, label in cases)
        + f"; with the desired pose (ideal sensors) {effect(desired)}. The balance reads the "
        f"tensions, and the criterion's high internal tension magnifies what is wrong in "
        f"them: the pose error through K_g, the gauges' gain errors through J diag(g) t.")
    return "\n".join(lines)


def render_balance_section(summary, image=None) -> str:
    """The Markdown block the README shows between the balance markers."""
    balance = summary["balance"]
    text = [f"Measured by `cdpr-drake run` on the runs of the results table (regenerate with "
            f"`cdpr-drake run --update-readme README.md`).", ""]
    if failed_runs(summary):
        return "\n".join(text + [withheld_balance_text(summary)]) + "\n"
    text += [format_balance_table(balance), "", render_balance_note(balance)]
    if image:
        text += ["", f"![Estimated and true lift and pitching moment, both criteria]({image})"]
    return "\n".join(text) + "\n"


def render_balance_report(summary) -> list:
    """The report's balance section (lines): table, note, and, after a full run, the
    sensor-error sweep and the load measurement in each wind of the sensitivity study."""
    balance = summary["balance"]
    out = ["## The suspension as a balance: measured load vs true load", ""]
    if failed_runs(summary):
        return out + [withheld_balance_text(summary), ""]
    out += [format_balance_table(balance), "", render_balance_note(balance), ""]
    if balance.get("sweep"):
        out += ["### Load-measurement error vs the tension sensors' errors", "",
                "One error at a time (the others zero, ideal encoders, FK pose); RMS of the "
                "force / moment error over the window.", "",
                format_balance_sweep_table(balance["sweep"]), ""]
    rows = [r for r in summary.get("sensitivity", []) if r.get("balance")]
    if rows:
        out += ["### Load-measurement error in each wind", "",
                format_balance_airspeed_table(rows), ""]
    return out


def format_balance_sweep_table(rows) -> str:
    """Markdown table of the balance's error against one sensor error (rows from
    :func:`cdpr_drake.studies.experiment.run_balance_sweep`): force / moment RMS per criterion and
    pose source (those every row has)."""
    columns = [(c, p) for c in ("stiffness", "min_tension") for p in ("fk", "desired")
               if all(p in r[c] for r in rows)]
    out = ["| Tension sensors | " + " | ".join(
        f"{CRITERION_LABELS[c]}, {BALANCE_ESTIMATOR_LABELS[p]}" for c, p in columns)
        + " |", "|---|" + "---:|" * len(columns)]
    for r in rows:
        out.append(f"| {r['case']} | " + " | ".join(
            f"{_g(r[c][p]['force_err_rms'])} N / {_g(r[c][p]['moment_err_rms'])} N m"
            for c, p in columns) + " |")
    return "\n".join(out)


def format_balance_airspeed_table(rows) -> str:
    """Markdown table of the balance's error in each wind of the sensitivity study."""
    out = ["| Wind | criterion | lift span [N] | force RMS, FK ideal / realistic [N] | force "
           "RMS, FK + accelerometer ideal / realistic [N] | force RMS, desired ideal / "
           "realistic [N] | moment RMS, FK realistic [N m] |",
           "|---|---|---:|---:|---:|---:|---:|"]

    def pair(b, source):
        if source not in b["ideal"]:
            return "—"
        return (f"{_g(b['ideal'][source]['force_err_rms'])} / "
                f"{_g(b['realistic'][source]['force_err_rms'])}")

    for r in rows:
        for c in ("stiffness", "min_tension"):
            b = r["balance"][c]
            if "not_measured" in b:  # a failed run whose logs the balance cannot replay
                out.append(f"| {r['case']} | {CRITERION_LABELS[c]} | not measured (the run "
                           f"failed its health checks) | — | — | — | — |")
                continue
            out.append(
                f"| {r['case']} | {CRITERION_LABELS[c]} | {b['aero_force_range']:.1f} | "
                f"{pair(b, 'fk')} | {pair(b, 'fk_accelerometer')} | {pair(b, 'desired')} | "
                f"{_g(b['realistic']['fk']['moment_err_rms'])} |")
    return "\n".join(out)


def balance_figure(runs, replays, path, settle_time, estimates=("realistic", "realistic_tared"),
                   mean_window=0.02):
    """Estimated and true lift (F_z) and pitching moment (M_y about O'), world, both
    criteria, with the FK pose: the values of the first of ``estimates`` (sensor sets of the
    ``replays`` {key: BalanceReplay}) against the truth of ``runs`` {key: Results}, and the
    errors of each as running means over ``mean_window`` [s] (the gauges' white noise would
    hide their systematic part); the errors' scale is that of the window from
    ``settle_time`` (shaded before it)."""
    fig, axes = plots.new_figure(4)
    styles = dict(zip(estimates, ("-", "--", ":")))
    ref = runs["stiffness"]
    n = len(replays["stiffness"].time)
    for ax, column in ((axes[0], 2), (axes[2], 4)):
        ax.plot(ref.time[:n], ref["aero_wrench"][:n, column], color="k", lw=2.4,
                label="true (wind block)")
    for key in ("stiffness", "min_tension"):
        replay, res = replays[key], runs[key]
        t = replay.time
        for sensors in estimates:
            est = replay.wrench[sensors]["fk"]
            label = f"{CRITERION_LABELS[key]}, {BALANCE_SENSOR_LABELS[sensors]}"
            for ax_value, ax_error, column in ((axes[0], axes[1], 2), (axes[2], axes[3], 4)):
                if sensors == estimates[0]:
                    ax_value.plot(t, est[:, column], color=_COLORS[key], lw=0.8, label=label)
                error = est[:, column] - res["aero_wrench"][:len(t), column]
                width = max(1, int(round(mean_window / np.median(np.diff(t)))))
                mean = np.convolve(error, np.ones(width) / width, mode="valid")
                ax_error.plot(t[width - 1:], mean, color=_COLORS[key], ls=styles[sensors],
                              lw=1.0, label=label)
    for ax in axes[1::2]:
        data = [ln.get_ydata()[np.asarray(ln.get_xdata()) >= settle_time] for ln in ax.lines]
        lo, hi = min(d.min() for d in data), max(d.max() for d in data)
        pad = 0.1 * max(hi - lo, 1e-9)
        ax.set_ylim(lo - pad, hi + pad)
    for ax in axes:
        ax.axvspan(ref.time[0], settle_time, color="0.9", zorder=0)
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("lift F_z [N]")
    mean = f"{1e3 * mean_window:g}-ms mean"
    axes[1].set_ylabel(f"F_z error [N]\n({mean})")
    axes[2].set_ylabel("M_y [N m]")
    axes[3].set_ylabel(f"M_y error [N m]\n({mean})")
    axes[0].set_title("The suspension as a balance: estimated (FK pose) vs true load, world; "
                      "errors scaled after the shaded settling", fontsize=9)
    axes[-1].set_xlabel("time [s]")
    axes[0].legend(fontsize=6, loc="best")
    axes[1].legend(fontsize=6, ncol=2, loc="best")
    return plots.save_figure(fig, path)
