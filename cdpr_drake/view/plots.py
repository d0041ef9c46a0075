"""Figures of saved runs, from their logs alone: what ``cdpr-drake plot`` and the main job draw.

Every figure function takes ``runs``, a dict ``{label: Results}`` (one run, or several drawn
over each other in the order given, each in its colour, the first widest: :func:`run_widths`),
and writes one PNG; it draws what the runs logged and
returns the notes on what it left out (a run without ``desired_rpy`` has no pitch error, a
user's control part may log no ``desired_tension``). A figure with nothing to draw is not
written and says so in its notes; nothing here raises for a missing signal.

Signals and units (names of :data:`cdpr_drake.sim.diagram.LOGGED_SIGNALS`, SI inside, the axes
in the units they name): pitch from ``aircraft_rpy`` and ``desired_rpy`` [rad]; errors are
actual minus desired (:func:`cdpr_drake.model.run_series.tracking_errors`), pitch in mrad, x and z of
O' in mm (world); tensions ``desired_tension`` and ``wire_tension`` [N] with the rig's
t_min and t_max; motor torques ``torque_command`` [N m] with the rig's limits; stiffness
K_XX, K_ZZ [N/m] and K_beta_beta [N m/rad] (docs/model.md §7.2) at the desired pose with
the desired tensions and at the actual pose with the wire tensions
(:func:`cdpr_drake.model.run_series.stiffness_series`); the aerodynamic wrench ``aero_wrench``
[N; N m about O'], world frame.

Figures use matplotlib's Agg canvas (no pyplot state), :data:`FIGURE_SIZE` inches at
:data:`FIGURE_DPI` (800 x 600 pixels), written atomically.
"""

import os
import re
from dataclasses import dataclass, field

import numpy as np
from cdpr_drake.model.rig import load_rig
from cdpr_drake.model.run_series import stiffness_series, tracking_errors
from cdpr_drake.sim.results import Results
from cdpr_drake.sim.run_folder import atomic_write

__all__ = ["FIGURE_SIZE", "FIGURE_DPI", "FIGURES", "PlotSet", "run_colors", "run_widths",
           "pitch_figure",
           "position_error_figure", "tension_figure", "torque_figure", "stiffness_figure",
           "wind_figure", "plot_runs", "load_runs", "rig_of_results"]

FIGURE_SIZE = (8.0, 6.0)  # inches
FIGURE_DPI = 100

#: The figures of :func:`plot_runs`, in the order it writes them: name -> what it shows.
FIGURES = {
    "pitch": "pitch angle and pitch error (Fig. 8)",
    "position_error": "x and z error of O' (Fig. 9)",
    "tension": "desired and actual wire tensions with the limits, one figure per run "
               "(Figs. 4 and 6)",
    "torque": "motor torque commands with the limits",
    "stiffness": "K_XX, K_ZZ, K_beta_beta along the run (Figs. 5 and 7)",
    "wind": "aerodynamic wrench on the model",
}

_CYCLE = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
          "tab:pink", "tab:olive", "tab:cyan", "tab:gray")


@dataclass
class PlotSet:
    """What :func:`plot_runs` wrote: figure name -> PNG path, and the notes on what it left
    out (one line each)."""

    files: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)


def run_colors(labels) -> dict:
    """One matplotlib colour per run label, in order (the main job's two runs get blue and
    orange, as they always had)."""
    return {label: _CYCLE[i % len(_CYCLE)] for i, label in enumerate(labels)}


#: Line widths [pt] of the first and the last of several overlaid runs.
WIDEST, NARROWEST = 3.2, 1.0


def run_widths(labels, narrowest=NARROWEST) -> dict:
    """One line width per run label, in order: the first run widest, the last
    ``narrowest``. Later runs are drawn on top, so a run whose curve is the same as an
    earlier one's (two runs of the same criterion have the same desired tensions, hence the
    same stiffness at the desired pose) shows as a line inside a wider line of the other
    colour instead of hiding it."""
    labels = list(labels)
    n = len(labels)
    if n <= 1:
        return {label: narrowest for label in labels}
    widest = narrowest * WIDEST / NARROWEST
    return {label: widest - (widest - narrowest) * i / (n - 1) for i, label in enumerate(labels)}


# ---------------------------------------------------------------------------
# Canvas
# ---------------------------------------------------------------------------

def new_figure(nrows):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=FIGURE_SIZE, dpi=FIGURE_DPI)
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, 1, sharex=True, squeeze=False)[:, 0]
    return fig, axes


def save_figure(fig, path):
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    return atomic_write(path, lambda f: fig.savefig(f, dpi=FIGURE_DPI, format="png"),
                        binary=True)


def _finish(axes, legend_size=8, ncol=1):
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=legend_size, ncol=ncol, loc="best")
    axes[-1].set_xlabel("time [s]")


def _has(results, *signals) -> bool:
    return all(name in results.signals for name in signals)


def _missing_note(figure, label, signals) -> str:
    return f"{figure}: run {label!r} has no {' or '.join(signals)} logged; left out"


def _limit_lines(ax, data, limits, labels):
    """Dotted horizontal lines at ``limits`` that lie near the data's range."""
    lo, hi = float(np.min(data)), float(np.max(data))
    span = max(hi - lo, 1e-9)
    for value, label in zip(limits, labels):
        if lo - 0.5 * span <= value <= hi + 0.5 * span:
            ax.axhline(value, color="0.5", ls=":", lw=1.0, zorder=0)
            if label:
                ax.annotate(label, (0.995, value), xycoords=("axes fraction", "data"),
                            ha="right", va="bottom", fontsize=8)


def _wire_names(results, signal, rig):
    cols = results.columns.get(signal)
    if cols:
        return list(cols)
    return list(rig.wire_names) if rig is not None else [
        f"{i}" for i in range(results[signal].shape[1])]


# ---------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------

def pitch_figure(runs, path, colors=None, title="Pitch angle (Fig. 8)") -> list:
    """Pitch angle beta [rad] of every run with its desired beta_d, and the pitch error
    beta - beta_d [mrad]. Runs whose beta_d are the same draw one black dashed line, labelled
    so when there are several; else each run's beta_d is dashed in its colour."""
    colors = colors or run_colors(runs)
    widths = run_widths(runs)
    notes, drawn = [], False
    fig, (ax1, ax2) = new_figure(2)
    desired = {label: (r.time, r.column("desired_rpy", "pitch")) for label, r in runs.items()
               if _has(r, "desired_rpy")}
    if desired and _all_same(list(desired.values())):
        time, beta_d = next(iter(desired.values()))
        ax1.plot(time, beta_d, "k--", lw=2.2, label="desired β_d" if len(desired) == 1 else
                 f"desired β_d (the same for {', '.join(desired)})")
    else:
        for label, (time, beta_d) in desired.items():
            ax1.plot(time, beta_d, "--", color=colors[label], lw=1.6,
                     label=f"desired β_d, {label}")
    for label, res in runs.items():
        if not _has(res, "aircraft_rpy"):
            notes.append(_missing_note("pitch", label, ["aircraft_rpy"]))
            continue
        ax1.plot(res.time, res.column("aircraft_rpy", "pitch"), color=colors[label],
                 lw=widths[label], label=label)
        drawn = True
        if _has(res, "desired_rpy", "aircraft_state", "desired_motion"):
            ax2.plot(res.time, 1e3 * tracking_errors(res)["pitch"], color=colors[label],
                     lw=widths[label], label=label)
        else:
            notes.append(_missing_note("pitch error", label, ["desired_rpy", "desired_motion"]))
    if not drawn:
        return notes + [f"pitch: no run logged aircraft_rpy; {os.path.basename(path)} not "
                        f"written"]
    ax1.set_ylabel("pitch angle β [rad]")
    ax1.set_title(title, fontsize=10)
    ax2.set_ylabel("pitch error β − β_d [mrad]")
    _finish((ax1, ax2))
    save_figure(fig, path)
    return notes


def _all_same(curves, atol=1e-12) -> bool:
    """Whether every (time, values) curve equals the first, to ``atol`` [s] and [rad]."""
    t0, v0 = curves[0]
    return all(t.shape == t0.shape and np.allclose(t, t0, rtol=0, atol=atol)
               and np.allclose(v, v0, rtol=0, atol=atol) for t, v in curves[1:])


def position_error_figure(runs, path, colors=None,
                          title="Position error of O' (Fig. 9)") -> list:
    """x - x_d and z - z_d of O' [mm], world frame."""
    colors = colors or run_colors(runs)
    widths = run_widths(runs)
    notes, drawn = [], False
    fig, (ax1, ax2) = new_figure(2)
    for label, res in runs.items():
        if not _has(res, "aircraft_state", "desired_motion", "aircraft_rpy", "desired_rpy"):
            notes.append(_missing_note("position error", label,
                                       ["aircraft_state", "desired_motion"]))
            continue
        err = tracking_errors(res)
        ax1.plot(res.time, 1e3 * err["x"], color=colors[label], lw=widths[label], label=label)
        ax2.plot(res.time, 1e3 * err["z"], color=colors[label], lw=widths[label], label=label)
        drawn = True
    if not drawn:
        return notes + [f"position error: no run logged both the actual and the desired "
                        f"motion; {os.path.basename(path)} not written"]
    ax1.set_ylabel("X error x − x_d [mm]")
    ax2.set_ylabel("Z error z − z_d [mm]")
    ax1.set_title(title, fontsize=10)
    _finish((ax1, ax2))
    save_figure(fig, path)
    return notes


def tension_figure(results, rig, path, title) -> list:
    """One run: desired (optimiser output) and actual (elastic wires) tension of each wire [N],
    with the rig's t_min and t_max where they are near the data."""
    panels = [(name, what) for name, what in (("desired_tension", "desired (optimiser output)"),
                                               ("wire_tension", "actual (elastic wires)"))
              if name in results.signals]
    if not panels:
        return [f"tension: {title}: no desired_tension or wire_tension logged; "
                f"{os.path.basename(path)} not written"]
    notes = [f"tension: {title}: no {name} logged; left out"
             for name in ("desired_tension", "wire_tension") if name not in results.signals]
    fig, axes = new_figure(len(panels))
    limits = ((float(np.min(rig.t_min)), float(np.max(rig.t_max))) if rig is not None else ())
    for ax, (name, what) in zip(axes, panels):
        data = results[name]
        for i, wire in enumerate(_wire_names(results, name, rig)):
            ax.plot(results.time, data[:, i], lw=1.2, label=wire, ls="-" if i % 2 == 0 else "--")
        _limit_lines(ax, data, limits, ("t_min", "t_max"))
        ax.set_ylabel("tension [N]")
        ax.set_title(f"{title}: {what}", fontsize=10)
    axes[0].legend(ncol=4, fontsize=8, loc="best")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    save_figure(fig, path)
    return notes


def torque_figure(runs, rig, path, title="Motor torque command") -> list:
    """Motor torque commands [N m] of each wire's drive, one panel per run, with the rig's
    torque limit +-min(|tau_min|, |tau_max|) where it is near the data."""
    notes = [_missing_note("torque", label, ["torque_command"])
             for label, res in runs.items() if not _has(res, "torque_command")]
    present = {label: res for label, res in runs.items() if _has(res, "torque_command")}
    if not present:
        return notes + [f"torque: no run logged torque_command; {os.path.basename(path)} not "
                        f"written"]
    tau = (float(np.min(np.minimum(np.abs(rig.tau_min), np.abs(rig.tau_max))))
           if rig is not None else None)
    fig, axes = new_figure(len(present))
    for ax, (label, res) in zip(axes, present.items()):
        data = res["torque_command"]
        for i, wire in enumerate(_wire_names(res, "torque_command", rig)):
            ax.plot(res.time, data[:, i], lw=1.0, label=wire, ls="-" if i % 2 == 0 else "--")
        if tau is not None:
            _limit_lines(ax, data, (-tau, tau), ("", ""))
        ax.set_ylabel("motor torque [N m]")
        limit = f" (limit ±{tau:g} N m)" if tau is not None else ""
        ax.set_title(f"{title}, {label}{limit}", fontsize=10)
        ax.grid(True, alpha=0.3)
    axes[0].legend(ncol=4, fontsize=8, loc="best")
    axes[-1].set_xlabel("time [s]")
    save_figure(fig, path)
    return notes


def stiffness_figure(runs, rig, path, colors=None, k_desired=None, k_actual=None,
                     title="Stiffness along the manoeuvre (Figs. 5 and 7)") -> list:
    """K_XX, K_ZZ [N/m] and K_beta_beta [N m/rad] along each run: at the desired pose with the
    desired tensions (solid) and at the actual pose with the wire tensions (dashed).

    ``k_desired``/``k_actual``: {label: (n, 3) :func:`~cdpr_drake.model.run_series.stiffness_series`}
    already computed (the rest is computed here)."""
    colors = colors or run_colors(runs)
    if rig is None:
        return [f"stiffness: no rig to compute K from; {os.path.basename(path)} not written"]
    needs = {"desired": ("desired_motion", "desired_tension"),
             "actual": ("aircraft_state", "wire_tension")}
    given = {"desired": k_desired or {}, "actual": k_actual or {}}
    series, notes = {}, []
    for label, res in runs.items():
        for source, signals in needs.items():
            if label in given[source]:
                series[label, source] = given[source][label]
            elif _has(res, *signals):
                series[label, source] = stiffness_series(res, rig, source)
            else:
                notes.append(_missing_note(f"stiffness ({source})", label, list(signals)))
    if not series:
        return notes + [f"stiffness: no run logged a pose with its tensions; "
                        f"{os.path.basename(path)} not written"]
    fig, axes = new_figure(3)
    units = ("K_XX [N/m]", "K_ZZ [N/m]", "K_ββ [N m/rad]")
    widths = {"desired": run_widths(runs, 1.6), "actual": run_widths(runs, 0.9)}
    styles = {"desired": "-", "actual": "--"}
    what = {"desired": "desired pose & tensions", "actual": "actual pose & tensions"}
    for j, ax in enumerate(axes):
        for (label, source), k in series.items():
            ax.plot(runs[label].time, k[:, j], color=colors[label], ls=styles[source],
                    lw=widths[source][label], label=f"{label}, {what[source]}")
        ax.set_ylabel(units[j])
        ax.grid(True, alpha=0.3)
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4), useOffset=False)
    axes[0].set_title(title, fontsize=10)
    axes[0].legend(fontsize=7, loc="best")
    axes[-1].set_xlabel("time [s]")
    save_figure(fig, path)
    return notes


def wind_figure(runs, path, title="Wind wrench on the model (world frame)") -> list:
    """Aerodynamic force [N] and moment about O' [N m], world frame; one line style per run."""
    notes = [_missing_note("wind", label, ["aero_wrench"])
             for label, res in runs.items() if not _has(res, "aero_wrench")]
    present = {label: res for label, res in runs.items() if _has(res, "aero_wrench")}
    if not present:
        return notes + [f"wind: no run logged aero_wrench; {os.path.basename(path)} not written"]
    fig, (ax1, ax2) = new_figure(2)
    groups = ((0, 1, 2), ("F_x", "F_y", "F_z")), ((3, 4, 5), ("M_x", "M_y", "M_z"))
    colors = ("tab:red", "tab:green", "tab:purple")
    styles = ("-", "--", ":", "-.")
    for k, (label, res) in enumerate(present.items()):
        data = res["aero_wrench"]
        for ax, (cols, names) in zip((ax1, ax2), groups):
            for col, name, color in zip(cols, names, colors):
                ax.plot(res.time, data[:, col], color=color, ls=styles[k % len(styles)], lw=1.0,
                        label=f"{name}, {label}")
    ax1.set_ylabel("aerodynamic force [N]")
    ax2.set_ylabel("moment about O' [N m]")
    ax1.set_title(title, fontsize=10)
    _finish((ax1, ax2), legend_size=7, ncol=2)
    save_figure(fig, path)
    return notes


# ---------------------------------------------------------------------------
# Saved runs
# ---------------------------------------------------------------------------

def _slug(text) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_") or "run"


def rig_of_results(results):
    """The rig a saved run used (its scenario's ``rig``, "" = the seed rig). When the
    scenario cannot be rebuilt (a plugin file that is gone) the ``rig:`` line of its YAML
    is read directly."""
    try:
        path = results.scenario.rig
    except Exception:  # noqa: BLE001 -- any failure to rebuild: fall back to the YAML line
        match = re.search(r"^rig:[ \t]*(.*?)[ \t]*$", results.scenario_yaml, flags=re.M)
        path = match.group(1).strip("'\"") if match else ""
    return load_rig(path) if path else load_rig()


def load_runs(folders, labels=None) -> dict:
    """``{label: Results}`` of saved run folders (each with ``logs.npz``, as ``simulate``
    and ``run`` write them). Labels default to the folder names (their paths when two
    names repeat). A folder without logs raises FileNotFoundError naming the subfolders
    that have some."""
    folders = [os.fspath(f) for f in folders]
    if labels is not None and len(labels) != len(folders):
        raise ValueError(f"--label is given {len(labels)} times for {len(folders)} run folders; "
                         f"give one label per RUN_DIR, or none")
    for folder in folders:
        if not os.path.isfile(os.path.join(folder, "logs.npz")):
            runs_inside = sorted(os.path.relpath(root, folder) for root, _, files
                                 in os.walk(folder) if "logs.npz" in files)
            hint = (f"; these folders inside it have logs: {', '.join(runs_inside[:8])}"
                    + (" ..." if len(runs_inside) > 8 else "") if runs_inside else
                    "; `cdpr-drake simulate --output DIR` or `cdpr-drake run` writes one")
            raise FileNotFoundError(f"{folder!r} is not a saved run (no logs.npz){hint}")
    if labels is None:
        names = [os.path.basename(os.path.normpath(f)) for f in folders]
        if len(set(names)) < len(names):
            names = [os.path.normpath(f) for f in folders]
        labels = names
    if len(set(labels)) < len(labels):
        raise ValueError(f"run labels {labels} repeat; give each RUN_DIR its own --label")
    return {label: Results.load(folder) for label, folder in zip(labels, folders)}


def plot_runs(runs, folder, rig=None) -> PlotSet:
    """Write the :data:`FIGURES` of ``runs`` ({label: Results}) into ``folder``: pitch.png,
    position_error.png, tension_<label>.png per run, torque.png, stiffness.png, wind.png.
    ``rig``: the rig of the runs (default: the first run's, :func:`rig_of_results`)."""
    if not runs:
        raise ValueError("plot_runs: no runs given; pass {label: Results} of one run or more")
    os.makedirs(folder, exist_ok=True)
    if rig is None:
        rig = rig_of_results(next(iter(runs.values())))
    colors = run_colors(runs)
    out = PlotSet()

    def draw(name, notes):
        path = os.path.join(folder, f"{name}.png")
        out.notes.extend(notes)
        if os.path.isfile(path):  # written now: the stale ones were removed first
            out.files[name] = path

    for name in FIGURES:  # stale figures of an earlier call must not pass for new ones
        for stale in ([f"{name}.png"] if name != "tension" else
                      [f"tension_{_slug(label)}.png" for label in runs]):
            if os.path.exists(os.path.join(folder, stale)):
                os.unlink(os.path.join(folder, stale))
    draw("pitch", pitch_figure(runs, os.path.join(folder, "pitch.png"), colors))
    draw("position_error", position_error_figure(runs, os.path.join(folder,
                                                                    "position_error.png"), colors))
    for label, res in runs.items():
        name = f"tension_{_slug(label)}"
        draw(name, tension_figure(res, rig, os.path.join(folder, f"{name}.png"),
                                  f"Wire tensions, {label}"))
    draw("torque", torque_figure(runs, rig, os.path.join(folder, "torque.png")))
    draw("stiffness", stiffness_figure(runs, rig, os.path.join(folder, "stiffness.png"), colors))
    draw("wind", wind_figure(runs, os.path.join(folder, "wind.png")))
    return out
