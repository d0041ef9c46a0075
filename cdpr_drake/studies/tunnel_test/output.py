"""A tunnel test's files: ``polar.csv`` or ``derivatives.json``, ``summary.md``, ``figures/``.

``derivatives.json`` holds, for a forced oscillation, each derivative of the axis (pitch:
``Cm_alpha``, ``Cm_q_plus_alphadot``, ``CL_alpha``, ``CL_q_plus_alphadot``) as a mapping
source -> {value, ci95}, and the test's record: ``motion`` {axis, mean_deg, amplitude_deg,
frequency_hz, cycles} (mean_m and amplitude_m for heave), ``airspeed``, ``air_density``,
``area``, ``chord``, ``span``, ``reduced_frequency`` (on the chord for pitch and heave, on the
span for yaw and roll), ``moment_reference_point`` (body, m), so that the reduction can be
redone.
"""

import csv
import json
import os

import numpy as np

from cdpr_drake.model.aero_reduction import COEFFICIENTS

__all__ = ["write_tunnel_test", "derivative_table", "polar_table", "error_budget",
           "derivatives_document", "update_readme_tunnel", "key_sources", "readme_sources", "README_MARKERS",
           "README_POLAR_IMAGE"]

#: kind -> (start, end) markers of the README sections that :func:`update_readme_tunnel` fills.
README_MARKERS = {"polar": ("<!-- tunnel-polar:start -->", "<!-- tunnel-polar:end -->"),
                  "oscillation": ("<!-- tunnel-derivatives:start -->",
                                  "<!-- tunnel-derivatives:end -->"),
                  "study": ("<!-- tunnel-criteria:start -->", "<!-- tunnel-criteria:end -->")}
README_POLAR_IMAGE = "diagrams/tunnel_polar.png"


def derivatives_document(result) -> dict:
    """The content of ``derivatives.json`` (module doc)."""
    r = result.record
    m = r["motion"]
    amplitude = "amplitude_deg" if m["axis"] != "heave" else "amplitude_m"
    doc = {name: {source: {"value": v["value"], "ci95": v["ci95"]}
                  for source, v in per_source.items()}
           for name, per_source in result.derivatives.items()}
    doc["motion"] = {"axis": m["axis"],
                     "mean_deg" if m["axis"] != "heave" else "mean_m":
                         m["mean_deg"] if m["axis"] != "heave" else m["mean_m"],
                     amplitude: m[amplitude], "frequency_hz": m["frequency_hz"],
                     "cycles": m["cycles"]}
    for key in ("airspeed", "air_density", "area", "chord", "span", "reduced_frequency",
                "moment_reference_point"):
        doc[key] = r[key]
    return doc


def _shown_sources(result):
    return list(result.coefficients)


#: A ``truth_commanded`` derivative smaller than this is one the model makes zero (a roll
#: about an axis through the reference point, the quasi-steady model's alpha-dot terms): its
#: difference is shown absolute, not in % of a rounding error.
ZERO_TRUTH = 1e-6


def derivative_table(result, sources=None) -> str:
    """Markdown: one row per source (default all), value +- 95 % half-width of each
    derivative, and the difference from ``truth_commanded`` [%] (absolute where the truth is
    zero, :data:`ZERO_TRUTH`)."""
    names = list(result.derivatives)
    head = "| source | " + " | ".join(names) + " |"
    rows = [head, "|" + "---|" * (len(names) + 1)]
    for source in sources or _shown_sources(result):
        cells = []
        for name in names:
            v = result.derivatives[name][source]
            truth = result.derivatives[name]["truth_commanded"]["value"]
            difference = v["value"] - truth
            rel = ("" if source == "truth_commanded"
                   else f" ({100 * difference / abs(truth):+.2f} %)" if abs(truth) >= ZERO_TRUTH
                   else f" ({difference:+.2g} absolute)")
            cells.append(f"{v['value']:.4g} ± {v['ci95']:.2g}{rel}")
        rows.append(f"| {source} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def error_budget(result) -> str:
    """Markdown: each derivative's error against truth_commanded split into the body not
    following the command (tracking = truth_actual - truth_commanded), the estimator's pose
    and acceleration (the ideal-sensor reading - truth_actual) and the sensors (realistic -
    ideal reading), per estimator and tare."""
    names = list(result.derivatives)
    readings = sorted({s[len("balance_"):].rsplit("_", 1)[0] for s in result.coefficients
                       if s.startswith("balance_")})
    rows = ["| estimator | " + " | ".join(f"{n}: tracking / estimator / sensors" for n in names)
            + " |", "|" + "---|" * (len(names) + 1)]
    for reading in readings:
        cells = []
        for name in names:
            d = result.derivatives[name]
            actual = d["truth_actual"]["value"]
            track = actual - d["truth_commanded"]["value"]
            ideal = d.get(f"balance_{reading}_ideal")
            realistic = d.get(f"balance_{reading}_realistic")
            estimator = f"{ideal['value'] - actual:+.3g}" if ideal else "—"
            sensors = (f"{realistic['value'] - ideal['value']:+.3g}" if ideal and realistic
                       else "—")
            cells.append(f"{track:+.3g} / {estimator} / {sensors}")
        rows.append(f"| {reading} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def polar_table(result, coefficients=("CL", "Cm"), sources=None) -> str:
    """Markdown: alpha, then each coefficient of each source (mean +- 95 %); default sources:
    the truths and the tared balance readings (polar.csv has every source)."""
    sources = sources or key_sources(result)
    head = ["alpha [deg]"] + [f"{c} {s}" for s in sources for c in coefficients]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    alphas = result.polar[sources[0]]["alpha_deg"]
    for k, alpha in enumerate(alphas):
        cells = [f"{alpha:g}"]
        for s in sources:
            for c in coefficients:
                j = COEFFICIENTS.index(c)
                cells.append(f"{result.polar[s]['mean'][k, j]:.4f} ± "
                             f"{result.polar[s]['ci95'][k, j]:.1g}")
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def _write_polar_csv(result, path):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["alpha_deg", "source"] + [x for c in COEFFICIENTS for x in (c, f"{c}_ci95")])
        for source, p in result.polar.items():
            for k, alpha in enumerate(p["alpha_deg"]):
                w.writerow([f"{alpha:g}", source] + [
                    f"{v:.9g}" for j in range(len(COEFFICIENTS))
                    for v in (p["mean"][k, j], p["ci95"][k, j])])


def _figure(size=(6.4, 4.4)):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=110)
    FigureCanvasAgg(fig)
    return fig


def readme_sources(result):
    """The truths and FK + accelerometer, tared, with each sensor set (the README's
    columns); :func:`key_sources` when the test has none of those."""
    wanted = [s for s in result.coefficients if s.startswith("truth")
              or s.startswith("balance_fk_accelerometer_tared_")]
    return wanted if len(wanted) > 2 else key_sources(result)


def key_sources(result):
    """The truths and the tared balance sources (all sources when there is no tare)."""
    wanted = [s for s in result.coefficients if s.startswith("truth") or "_tared_" in s]
    return wanted or list(result.coefficients)


def _polar_figure(result, path):
    fig = _figure((12.0, 4.2))
    axes = fig.subplots(1, 3)
    pairs = (("alpha", "CL"), ("alpha", "Cm"), ("CL", "CD"))
    for ax, (x, y) in zip(axes, pairs):
        for source in key_sources(result):
            p = result.polar[source]
            jy = COEFFICIENTS.index(y)
            if x == "alpha":
                xs, xerr = p["alpha_deg"], None
            else:
                jx = COEFFICIENTS.index(x)
                xs, xerr = p["mean"][:, jx], p["ci95"][:, jx]
            ax.errorbar(xs, p["mean"][:, jy], yerr=p["ci95"][:, jy], xerr=xerr, marker="o",
                        ms=3, capsize=2, label=source)
        ax.set_xlabel("alpha [deg]" if x == "alpha" else x)
        ax.set_ylabel(y)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{result.test.name}: polars (error bars: 95 % of each dwell's mean)")
    fig.tight_layout()
    fig.savefig(path)


def _loop_figure(result, path):
    """Cm against the test variable: each reported source's fitted first-harmonic loop (the
    balance's corrected for its sensors' response), over the raw realistic reading."""
    fig = _figure()
    ax = fig.gca()
    m = result.record["motion"]
    heave = m["axis"] == "heave"
    mean = m["mean_m"] if heave else m["mean_deg"]
    amplitude = m["amplitude_m"] if heave else m["amplitude_deg"]
    j = COEFFICIENTS.index("Cm")
    theta = np.linspace(0.0, 2 * np.pi, 181)
    x = mean + amplitude * np.sin(theta)
    for source in readme_sources(result):
        fit = result.fits[source]
        if source.endswith("_realistic"):
            C = result.coefficients[source][:, j]
            ok = np.isfinite(C)
            raw = result.variable[ok] if heave else np.degrees(result.variable[ok])
            ax.plot(raw, C[ok], lw=0.3, alpha=0.25, color="0.5")
        ax.plot(x, fit.mean[j] + fit.in_phase[j] * np.sin(theta)
                + fit.out_of_phase[j] * np.cos(theta), lw=1.4, label=f"{source} (fit)")
    ax.set_xlabel(f"{m['axis']} test variable [{'m' if heave else 'deg'}]")
    ax.set_ylabel("Cm")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"{result.test.name}: Cm loops, k = {result.record['reduced_frequency']:.3g} "
                 f"(grey: the realistic reading)")
    fig.tight_layout()
    fig.savefig(path)


def write_tunnel_test(result, folder: str) -> dict:
    """Write the test's files into ``folder``; returns ``{what: path}``."""
    os.makedirs(os.path.join(folder, "figures"), exist_ok=True)
    paths = {}
    lines = [f"# Tunnel test {result.test.name}", "",
             f"Scenario {result.test.scenario!r}, airspeed {result.record['airspeed']:g} m/s, "
             f"moments about {result.record['moment_reference_point']} m (body), "
             f"{result.wall_time:.1f} s of wall time.", ""]
    if result.kind == "polar":
        paths["polar"] = os.path.join(folder, "polar.csv")
        _write_polar_csv(result, paths["polar"])
        paths["polar_figure"] = os.path.join(folder, "figures", "polar.png")
        _polar_figure(result, paths["polar_figure"])
        lines += ["## Polar", "", polar_table(result), ""]
    else:
        paths["derivatives"] = os.path.join(folder, "derivatives.json")
        with open(paths["derivatives"], "w") as f:
            json.dump(derivatives_document(result), f, indent=2)
        paths["loop_figure"] = os.path.join(folder, "figures", "cm_loops.png")
        _loop_figure(result, paths["loop_figure"])
        m = result.record["motion"]
        lines += [f"Forced {m['axis']} oscillation, k = {result.record['reduced_frequency']:.4g} "
                  f"({m['frequency_hz']:.4g} Hz), {m['cycles']} cycles, "
                  f"{m['discard_cycles']} discarded.", "", "## Derivatives (value ± 95 %, "
                  "difference from truth_commanded)", "", derivative_table(result), "",
                  "## Error budget (tracking = truth_actual - truth_commanded; estimator = "
                  "ideal-sensor reading - truth_actual; sensors = realistic - ideal reading)",
                  "", error_budget(result), ""]
    paths["summary"] = os.path.join(folder, "summary.md")
    with open(paths["summary"], "w") as f:
        f.write("\n".join(lines))
    return paths


def update_readme_tunnel(readme, kind, text, figure=None) -> None:
    """Replace the README section of ``kind`` (:data:`README_MARKERS`) by ``text``; a polar's
    ``figure`` is copied to :data:`README_POLAR_IMAGE` beside the README and shown."""
    import shutil

    from cdpr_drake.studies.report import update_readme

    if figure is not None:
        target = os.path.join(os.path.dirname(os.path.abspath(readme)), README_POLAR_IMAGE)
        os.makedirs(os.path.dirname(target), exist_ok=True)
        shutil.copyfile(figure, target)
        text += f"\n\n![Polars of the pitch-pause test, each source]({README_POLAR_IMAGE})"
    start, end = README_MARKERS[kind]
    update_readme(readme, "\n" + text + "\n", start=start, end=end)
