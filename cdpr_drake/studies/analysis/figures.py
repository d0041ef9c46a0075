"""Figures of the analyses: pole map, servo-rate sweep, gain map, stiffness maps.

Each figure is written with matplotlib's Agg canvas (no pyplot state) as a PNG whose text
metadata carries the command that made it (``Command``) and the numbers it plots (``Data``,
:func:`encode_arrays`: each array by name, its shape and its values at full precision; stored
compressed, as a zTXt chunk, when longer than :data:`TEXT_CHUNK_LIMIT` characters). The pole
map stores the well-conditioned numbers it shows: the sorted |lambda| and the real parts of
the oscillatory body modes.
A committed figure is fresh when a re-run of its command plots the same numbers within a
tolerance (:func:`figure_data` reads them back; tests/test_analysis_figures.py compares them).
"""

from __future__ import annotations

import json
import math
import os
from typing import Mapping

import numpy as np
from cdpr_drake.sim.run_folder import atomic_write

__all__ = ["encode_arrays", "decode_arrays", "figure_data", "figure_metadata", "new_figure",
           "save_figure", "pole_map_figure", "servo_rate_figure", "gain_map_figure",
           "stiffness_map_figure", "DATA_KEY", "TEXT_CHUNK_LIMIT"]

#: The PNG text key of the plotted numbers.
DATA_KEY = "Data"
#: Longer ``Data`` text [characters] is stored zlib-compressed (zTXt), shorter as plain tEXt.
TEXT_CHUNK_LIMIT = 4096
_DPI = 100
_NON_FINITE = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}


def _json_number(value: float):
    """``value`` as JSON: the float itself (its repr reads back exactly), or "nan", "inf",
    "-inf"."""
    return value if math.isfinite(value) else "nan" if math.isnan(value) else (
        "inf" if value > 0 else "-inf")


def _real_array(name, values) -> np.ndarray:
    if np.iscomplexobj(values):
        raise ValueError(f"figure data {name!r} is complex; store its real and imaginary "
                         f"parts (or |z|) as separate real arrays")
    return np.asarray(values, dtype=float)


def encode_arrays(arrays: Mapping[str, object]) -> str:
    """Compact JSON of real arrays, ``{name: {"shape": [...], "values": [...]}}`` (values
    flattened in C order, at full precision; NaN, inf and -inf as "nan", "inf", "-inf")."""
    out = {}
    for name, values in arrays.items():
        a = _real_array(name, values)
        out[str(name)] = {"shape": list(a.shape),
                          "values": [_json_number(v) for v in a.ravel().tolist()]}
    return json.dumps(out, separators=(",", ":"), allow_nan=False)


def decode_arrays(text: str) -> dict:
    """The arrays :func:`encode_arrays` wrote, by name (float64, their shapes)."""
    out = {}
    for name, entry in json.loads(text).items():
        values = [_NON_FINITE[v] if isinstance(v, str) else v for v in entry["values"]]
        out[name] = np.array(values, dtype=float).reshape(entry["shape"])
    return out


def figure_metadata(path) -> dict:
    """The text metadata of a PNG written here: ``{"Command": ..., "Data": JSON}``."""
    from PIL import Image

    with Image.open(path) as image:
        return dict(image.text)


def figure_data(path) -> dict:
    """The numbers a PNG written here plots, by name (:func:`decode_arrays`)."""
    meta = figure_metadata(path)
    if DATA_KEY not in meta:
        raise ValueError(f"{path} carries no {DATA_KEY!r} text entry (its keys: "
                         f"{sorted(meta)}); it was not written by save_figure")
    return decode_arrays(meta[DATA_KEY])


def new_figure(nrows, ncols, size):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=_DPI)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, squeeze=False)


def save_figure(fig, path, command, data: Mapping[str, object]) -> str:
    """Write ``fig`` as a PNG at ``path`` with ``command`` and the plotted ``data`` (arrays by
    name, :func:`encode_arrays`) in its text metadata; returns ``path``."""
    from PIL.PngImagePlugin import PngInfo

    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    text = encode_arrays(data)
    info = PngInfo()
    info.add_text("Command", command)
    info.add_text(DATA_KEY, text, zip=len(text) > TEXT_CHUNK_LIMIT)
    return atomic_write(path, lambda f: fig.savefig(f, dpi=_DPI, format="png",
                                                     pil_kwargs={"pnginfo": info}),
                        binary=True)


def _is_drive(name) -> bool:
    return name.startswith("drive ")


def pole_map_figure(loop, path, command="") -> str:
    """The eigenvalues of a :class:`~cdpr_drake.studies.analysis.LinearizedLoop`: all of them, and the
    lightly damped ones near the imaginary axis, each oscillatory body mode labelled with its
    dominant coordinate."""
    fig, axes = new_figure(1, 2, (11, 4.6))
    lam = loop.eigenvalues
    body = np.array([not _is_drive(_dominant_of(loop, v)) for v in lam])
    for ax in axes[0]:
        ax.scatter(lam.real[~body], lam.imag[~body], marker="s", s=22, color="tab:orange",
                   label="drive-dominated")
        ax.scatter(lam.real[body], lam.imag[body], marker="x", s=36, color="tab:blue",
                   label="body-dominated")
        ax.axvline(0.0, color="k", lw=0.8)
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_xlabel("Re λ [1/s]")
        ax.set_ylabel("Im λ [rad/s]")
        ax.grid(True, alpha=0.3)
    full, zoom = axes[0]
    full.set_title(f"closed-loop poles ({loop.num_states} states)", fontsize=10)
    full.legend(fontsize=8, loc="upper left")
    light = [mode for mode in loop.modes if mode.is_oscillatory and mode.damping_ratio < 0.1]
    right = max([-mode.eigenvalue.real for mode in light], default=1.0)
    zoom.set_xlim(-1.25 * right, 0.1 * right)
    zoom.set_ylim(0.0, 1.1 * max([mode.eigenvalue.imag for mode in light], default=1.0))
    for mode in light:
        zoom.annotate(f"{mode.dominant}  ζ = {mode.damping_ratio:.4f}",
                      (mode.eigenvalue.real, mode.eigenvalue.imag), fontsize=8,
                      xytext=(4, -3), textcoords="offset points", ha="left")
    zoom.set_title(f"lightly damped modes (ζ < 0.1); slowest Re λ = {loop.slowest_decay:.3f} "
                   f"1/s", fontsize=10)
    body_real = [mode.eigenvalue.real for mode in loop.modes
                 if mode.is_oscillatory and not _is_drive(mode.dominant)]
    return save_figure(fig, path, command, {"abs_eigenvalues": np.sort(np.abs(lam)),
                                             "body_mode_real_parts": np.sort(body_real)})


def _dominant_of(loop, eigenvalue) -> str:
    target = complex(eigenvalue.real, abs(eigenvalue.imag))
    best = min(loop.modes, key=lambda mode: abs(mode.eigenvalue - target))
    return best.dominant


def servo_rate_figure(rates, radii, continuous_decay, path, command="") -> str:
    """Spectral radius of the sampled loop against the servo rate, with the stability limit,
    and the equivalent decay rate ln(rho) f [1/s] against the continuous loop's slowest one."""
    rates, radii = np.asarray(rates, float), np.asarray(radii, float)
    fig, axes = new_figure(2, 1, (8, 6.4))
    top, bottom = axes[:, 0]
    top.loglog(rates, radii, "o-", ms=3, lw=1.2)
    top.axhline(1.0, color="tab:red", lw=1.0, ls="--", label="stability limit ρ = 1")
    unstable = rates[radii >= 1.0]
    if unstable.size:
        limit = unstable.max()
        top.axvspan(rates.min(), limit, color="tab:red", alpha=0.08,
                    label=f"unstable up to {limit:.0f} Hz (of the rates computed)")
    top.set_ylabel("spectral radius ρ")
    top.set_title("PD servo sampled with a zero-order hold (paper gains)", fontsize=10)
    top.legend(fontsize=8)
    top.grid(True, which="both", alpha=0.3)
    decay = np.log(radii) * rates
    bottom.semilogx(rates, decay, "o-", ms=3, lw=1.2, label="ln(ρ) × servo rate")
    bottom.axhline(continuous_decay, color="k", lw=0.9, ls=":",
                   label=f"continuous servo: slowest Re λ = {continuous_decay:.3f} 1/s")
    bottom.axhline(0.0, color="tab:red", lw=1.0, ls="--")
    bottom.set_ylim(min(2.0 * continuous_decay, -0.5), 2.0)
    bottom.set_xlabel("servo rate [Hz]")
    bottom.set_ylabel("decay per second [1/s]")
    bottom.legend(fontsize=8, loc="upper right")
    bottom.grid(True, which="both", alpha=0.3)
    return save_figure(fig, path, command, {"servo_rates": rates, "spectral_radius": radii})


def gain_map_figure(gmap, path, command="") -> str:
    """The stable region in (kp, kd): continuous (max Re λ) and sampled (spectral radius)."""
    fig, axes = new_figure(1, 2, (11, 4.6))
    kp, kd = gmap.kp_scales, gmap.kd_scales
    panels = ((axes[0, 0], gmap.max_real_part, 0.0, "continuous servo: max Re λ [1/s]", "RdBu_r"),
              (axes[0, 1], np.log10(gmap.spectral_radius), 0.0,
               f"servo at {1.0 / gmap.period:.0f} Hz: log10 spectral radius", "RdBu_r"))
    for ax, values, level, title, cmap in panels:
        span = float(np.nanmax(np.abs(values))) or 1.0
        mesh = ax.pcolormesh(kp, kd, values, shading="nearest", cmap=cmap, vmin=-span,
                             vmax=span)
        fig.colorbar(mesh, ax=ax)
        if np.nanmin(values) < level < np.nanmax(values):
            ax.contour(kp, kd, values, levels=[level], colors="k", linewidths=1.5)
        ax.plot([1.0], [1.0], "k*", ms=11, label="paper gains")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("kp scale (× the scenario's kp)")
        ax.set_ylabel("kd scale (× the scenario's kd)")
        stable = np.mean(values < level)
        ax.set_title(f"{title}\nstable on {100 * stable:.0f} % of the grid (black: limit)",
                     fontsize=9)
        ax.legend(fontsize=8, loc="lower left")
    return save_figure(fig, path, command, {"kp_scales": kp, "kd_scales": kd,
                                             "max_real_part": gmap.max_real_part,
                                             "spectral_radius": gmap.spectral_radius})


_ENTRIES = (("K_XX", "K_XX [N/m]"), ("K_ZZ", "K_ZZ [N/m]"), ("K_beta_beta", "K_ββ [N m/rad]"))


def _difference(a, b) -> np.ndarray:
    """a - b with rounding-level differences (1e-9 of the values) shown as exact zeros."""
    d = a - b
    return np.where(np.abs(d) <= 1e-9 * np.maximum(np.abs(a), np.abs(b)), 0.0, d)


def stiffness_map_figure(smap, path, command="") -> str:
    """Heat maps of K_XX, K_ZZ, K_beta_beta per criterion over the grid, the feasible boundary
    drawn; with both "stiffness" and "min_tension", a last row of their difference."""
    criteria = list(smap.stiffness)
    rows = [(name, {e: smap.diagonal(name, e) for e, _ in _ENTRIES}) for name in criteria]
    if "stiffness" in criteria and "min_tension" in criteria:
        rows.append(("stiffness − min_tension",
                     {e: _difference(smap.diagonal("stiffness", e),
                                     smap.diagonal("min_tension", e)) for e, _ in _ENTRIES}))
    fig, axes = new_figure(len(rows), 3, (13, 3.4 * len(rows)))
    (xlabel, x), (ylabel, y) = smap.grid.axes
    scale_x = np.degrees if "rad" in xlabel else (lambda v: v)
    scale_y = np.degrees if "rad" in ylabel else (lambda v: v)
    xlabel = xlabel.replace("[rad]", "[deg]")
    ylabel = ylabel.replace("[rad]", "[deg]")
    feasible = smap.feasible.astype(float)
    data = {f"axis {xlabel}": scale_x(x), f"axis {ylabel}": scale_y(y), "feasible": feasible}
    for r, (name, entries) in enumerate(rows):
        for c, (entry, label) in enumerate(_ENTRIES):
            ax = axes[r, c]
            values = entries[entry]
            data[f"{name}: {entry}"] = values
            mesh = ax.pcolormesh(scale_x(x), scale_y(y), values, shading="nearest",
                                 cmap="viridis")
            fig.colorbar(mesh, ax=ax)
            if 0.0 < feasible.mean() < 1.0:
                ax.contour(scale_x(x), scale_y(y), feasible, levels=[0.5], colors="r",
                           linewidths=1.2)
            zero = np.nanmax(np.abs(values)) == 0.0 if np.isfinite(values).any() else False
            ax.set_title(f"{name}: {label}" + (" (zero)" if zero else ""), fontsize=9)
            ax.set_xlabel(xlabel)
            ax.set_ylabel(ylabel)
    fig.suptitle(f"{smap.grid.name} slice: wrench-feasible {100 * feasible.mean():.0f} % of the "
                 f"grid (red: boundary)", fontsize=10)
    return save_figure(fig, path, command, data)
