"""The benchmark's outputs: the printed report, the README section and ``bench.json``.

Pure functions of the results dict that :func:`cdpr_drake.bench.main` builds; where the time
goes and why is ``docs/performance.md`` (:data:`PERFORMANCE_RECORD`), not part of the output.
"""

from __future__ import annotations

from cdpr_drake.bench.settings import REFERENCE_SETTING, TARGETS
from cdpr_drake.studies.report import write_json

__all__ = ["PERFORMANCE_RECORD", "README_START", "README_END", "target_table", "format_report",
           "render_readme_section", "write_results"]

#: Where the optimisation steps and their before/after figures are recorded (repository path).
PERFORMANCE_RECORD = "docs/performance.md"

#: The README's bench table lies between these markers (``cdpr-drake bench --update-readme``).
README_START = "<!-- bench:start -->"
README_END = "<!-- bench:end -->"


def target_table(results) -> dict:
    """Each of :data:`TARGETS` with its measured value, whether it is met and the ratio
    measured / target (target / measured for an upper bound): above 1 is better."""
    manoeuvre = results.get("manoeuvre", {})
    measured = {
        "default_realtime_factor": _get(manoeuvre, "stiffness/default", "realtime_factor"),
        "fast_realtime_factor": _get(manoeuvre, "stiffness/fast", "realtime_factor"),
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
        label = {"default_realtime_factor": "default", "fast_realtime_factor": "fast"}.get(key)
        if label is not None:   # a real-time factor counts only with its accuracy
            accurate = bool(_get(manoeuvre, f"stiffness/{label}", "accuracy_ok"))
            out[key]["accuracy_ok"] = accurate
            out[key]["met"] = bool(met and accurate)
    return out


def _get(d, *keys):
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def format_report(results) -> str:
    """The printed report of :func:`cdpr_drake.bench.main`'s results."""
    lines = ["cdpr-drake bench: " + results["machine"]["platform"]
             + f", {results['machine']['cpus']} CPUs, drake {results['machine']['drake']}"]
    lines.append("")
    lines.append("1. The paper's manoeuvre, full diagram, fastest of "
                 + str(len(next(iter(results["manoeuvre"].values()), {}).get("wall_times", [1])))
                 + " runs (accuracy vs reference: " + REFERENCE_SETTING.describe() + ")")
    lines.append(f"   {'run':24s} {'wall s':>7s} {'RTF':>6s} {'evals':>7s} {'steps':>6s} "
                 f"{'us/ev':>6s} {'peakMB':>7s} {'dRMS% p/x/z':>20s} {'pw%':>6s} "
                 f"{'pw%>.5s':>7s} {'ok':>3s}")
    for key, e in results["manoeuvre"].items():
        acc = e.get("accuracy", {})
        d = "/".join(f"{acc.get(k + '_err_rms_diff_percent', float('nan')):.3f}"
                     for k in ("pitch", "x", "z"))
        ok = {True: "yes", False: "NO"}.get(e.get("accuracy_ok"), "")
        lines.append(f"   {key:24s} {e.get('wall_time', float('nan')):7.2f} "
                     f"{e.get('realtime_factor', float('nan')):6.2f} "
                     f"{e.get('derivative_evaluations', 0):7d} {e.get('steps', 0):6d} "
                     f"{e.get('us_per_derivative', float('nan')):6.1f} "
                     f"{e.get('peak_rss_mb', float('nan')):7.1f} {d:>20s} "
                     f"{acc.get('pitch_pointwise_percent', float('nan')):6.2f} "
                     f"{acc.get('pitch_pointwise_after_0_5s_percent', float('nan')):7.2f} "
                     f"{ok:>3s}")
        if e.get("integrator"):
            lines.append(f"   {'':24s} {e['integrator']}")
    for crit, st in results.get("reference_stats", {}).items():
        lines.append(f"   reference {crit}: {st['wall_time']:.1f} s, "
                     f"{st['derivative_evaluations']} evaluations, {st['steps']} steps")
    mem = next(iter(results["manoeuvre"].values()), {}).get("memory_method", "")
    lines.append(f"   memory: {mem}")
    lines.append("")
    lines.append("2. Work-precision (stiffness criterion; errors vs the reference)")
    lines.append(f"   {'setting':44s} {'wall s':>7s} {'evals':>7s} {'steps':>6s} "
                 f"{'max|dpitch|':>11s} {'max|dp| m':>10s} {'max dRMS%':>9s} {'pw%':>6s} "
                 f"{'pw%>.5s':>7s}")
    for r in results["work_precision"]:
        if r.get("stable"):
            lines.append(f"   {r['name']:44s} {r['wall_time']:7.2f} "
                         f"{r['derivative_evaluations']:7d} {r['steps']:6d} "
                         f"{r['max_pitch_diff']:11.2e} {r['max_position_diff']:10.2e} "
                         f"{r['max_rms_diff_percent']:9.3f} "
                         f"{r.get('pitch_pointwise_percent', float('nan')):6.2f} "
                         f"{r.get('pitch_pointwise_after_0_5s_percent', float('nan')):7.2f}")
        else:
            lines.append(f"   {r['name']:44s} {r.get('wall_time', float('nan')):7.2f} "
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
        lines.append(f"   where the time goes, and why: {PERFORMANCE_RECORD}")
        lines.append("")
    sw = results.get("sweep")
    if sw:
        lines.append(f"7. Sweep on a local Dask cluster: {sw['runs']} runs of {sw['duration']:g} s "
                     f"(the scenario's integrator)")
        for n, e in sw["by_workers"].items():
            lines.append(f"   {n} worker(s): cold {e['cold_wall_time']:.1f} s wall, "
                         f"{e['cold_runs_per_minute']:.1f} runs/min; warm cluster "
                         f"{e['warm_wall_time']:.1f} s, {e['warm_runs_per_minute']:.1f} "
                         f"runs/min; {e['ok_runs']}/{sw['runs']} ok")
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
    fr = results.get("first_run")
    if fr:
        lines.append(f"8. A fresh process ({fr['scenario']}): import cdpr_drake "
                     f"{fr['import_s']:.2f} s, first cd.simulate {fr['first_simulate_s']:.2f} s "
                     f"(run {fr['first_run_wall_time_s']:.2f} s), a warm one "
                     f"{fr['warm_simulate_s']:.2f} s (run {fr['warm_run_wall_time_s']:.2f} s): "
                     f"the first call costs {fr['first_call_extra_s']:.2f} s more")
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


def render_readme_section(results) -> str:
    """A Markdown summary of a benchmark run for the README (targets and the manoeuvre)."""
    m = results["machine"]
    load = m.get("load_average")
    busy = (f" (load average {load[0]:.1f} when it started: the CPUs were shared, so the "
            f"times are upper bounds)" if load and load[0] > 0.5 * (m.get("cpus") or 1) else "")
    lines = [f"Measured by `make bench` on {m['platform']}, {m['cpus']} CPUs, drake {m['drake']}"
             + busy + (" (quick mode: a smoke test)" if results.get("quick") else "") + ":", "",
             "| quantity | target | measured | met |", "|---|---:|---:|:---:|"]
    for key, t in results["targets"].items():
        value = t.get("measured")
        shown = "—" if value is None else f"{value:.3g}"
        met = "—" if value is None else ("yes" if t["met"] else "**no**")
        lines.append(f"| {t['what']} | {t['target']} | {shown} | {met} |")
    lines += ["", "| manoeuvre run | integrator | wall [s] | × real time | derivative evaluations "
              "| pitch RMS diff. [%] | pitch pointwise [%] | after 0.5 s [%] | accuracy met |",
              "|---|---|---:|---:|---:|---:|---:|---:|:---:|"]
    for name, e in results["manoeuvre"].items():
        if "wall_time" not in e:
            continue
        acc = e.get("accuracy", {})
        cells = [f"{acc[k]:.3g}" if k in acc else "—" for k in (
            "pitch_err_rms_diff_percent", "pitch_pointwise_percent",
            "pitch_pointwise_after_0_5s_percent")]
        ok = {True: "yes", False: "**no**"}.get(e.get("accuracy_ok"), "—")
        lines.append(f"| {name} | {e.get('integrator', '')} | {e['wall_time']:.2f} | "
                     f"{e['realtime_factor']:.2f} | {e['derivative_evaluations']} | "
                     + " | ".join(cells) + f" | {ok} |")
    repeats = len(next(iter(results["manoeuvre"].values()), {}).get("wall_times", [1]))
    lines += ["", f"*default*: the paper scenario's own integrator (explicit, error-controlled: it "
              f"keeps the wire mode); *fast*: the shipped `paper_section6_fast` (radau3 at 10 ms, "
              f"which filters the wire mode's settling transient). Accuracy against "
              f"{REFERENCE_SETTING.describe()}; pointwise: max |e - e_ref| of the pitch error in "
              f"% of max |e_ref|. Each run is the fastest of {repeats} (the machine is shared)."]
    fr = results.get("first_run")
    if fr:
        lines += ["", f"A new process: `import cdpr_drake` {fr['import_s']:.2f} s; the first "
                  f"`cd.simulate(\"{fr['scenario']}\")` {fr['first_simulate_s']:.2f} s "
                  f"(set-up included), a second one {fr['warm_simulate_s']:.2f} s."]
    sw = results.get("sweep")
    if sw:
        lines += ["", "| `cdpr-drake sweep`, local Dask cluster | runs per minute (cold: "
                  "cluster start and imports included) | runs per minute (warm cluster) |",
                  "|---|---:|---:|"]
        for n, e in sw["by_workers"].items():
            lines.append(f"| {sw['runs']} runs of {sw['duration']:g} s, {n} worker(s) | "
                         f"{e['cold_runs_per_minute']:.1f} | {e['warm_runs_per_minute']:.1f} |")
    return "\n".join(lines) + "\n"


def write_results(path, results) -> str:
    """Write the results dict as ``bench.json`` at ``path`` (atomically; NaN and inf as null)."""
    return write_json(path, results)
