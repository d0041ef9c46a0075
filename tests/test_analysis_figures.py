"""The analysis commands and their figures: each PNG records the command that made it and the
numbers it plots, so a committed figure (docs/figures) is fresh when re-running its command
today plots the same numbers, array by array within the tolerances stated here."""

import contextlib
import importlib.util
import io
import os
import re
import shlex

import numpy as np
import pytest

from committed_numbers import ArrayTolerance, PLOTTED, compare_arrays, half_unit
from cdpr_drake.cli import main
from cdpr_drake.studies.analysis.figures import (
    DATA_KEY, decode_arrays, encode_arrays, figure_data, figure_metadata, new_figure,
    save_figure)

WIND_OFF = "wind=!ConstantWind {force: [0, 0, 0], moment: [0, 0, 0]}"
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FIGURES = os.path.join(REPO, "docs", "figures")

#: The tolerance of each committed figure's arrays: (array-name pattern, tolerance) pairs, the
#: first match applies, else PLOTTED (relative 1e-6 with a floor of 1e-6 of the array's
#: largest |value|: every array is physics computed deterministically). Recomputed with
#: OpenBLAS's generic kernels (OPENBLAS_CORETYPE=Prescott) every array moves by at most 2e-11
#: of its largest |value|, so that tolerance holds 1e4 times what another BLAS changes.
FIGURE_TOLERANCES = {
    "poles.png": [],         # sorted |lambda| [rad/s], Re lambda of the body modes [1/s]
    "servo_rate.png": [],    # servo rates [Hz], spectral radius
    "gain_map.png": [],      # gain scales, max Re lambda [1/s], spectral radius
    # The difference row draws |difference| <= 1e-9 of the K entries as exact zeros (K up to
    # 1.1e6 N/m): a rounding-level flip across that line is below 1e-3, and the z-pitch
    # K_beta_beta difference is zero everywhere (docs/model.md §7.4), so has no magnitude.
    "map_xz.png": [("stiffness − min_tension", ArrayTolerance(abs=1e-3))],
    "map_z_pitch.png": [("stiffness − min_tension", ArrayTolerance(abs=1e-3))],
    # Gains below 1e-6 (N m/rad or %) are drawn as zeros: a flip across that line is < 2e-6;
    # the floor and ceiling move gains exactly zero everywhere (docs/model.md §7.4).
    "rig_design.png": [(r"gain \[", ArrayTolerance(abs=2e-6))],
}

LINEARIZE = f"cdpr-drake linearize --set '{WIND_OFF}'"

#: Documented values of the seed rig at the paper's gains, wind off, as written there: the
#: printed number must be within the rounding of both texts.
DOCUMENTED_K_BETA_BETA = "8454"     # N m/rad, static closed loop at beta = pi/30 (model.md §7)
DOCUMENTED_SPECTRAL_RADII = {100: ("2.72", "2.73"), 200: ("1.03", "1.03"),    # model.md §9.4
                             500: ("0.9994", "0.9994"), 1000: ("0.9988", "0.9988")}
#: |lambda| [rad/s] of the lightly damped body modes (README, "Closed-loop analysis").
DOCUMENTED_BODY_MODES = {"roll": "1354", "yaw": "1143", "pitch": "1036"}


def _regenerate(command) -> str:
    return f"regenerate it with `{command} --output docs/figures` (or `make docs`) and commit"


@pytest.fixture(scope="module")
def linearized(tmp_path_factory):
    """`cdpr-drake linearize --set WIND_OFF` run once: (its output folder, what it printed).
    It is the command of three committed figures and the subject of the linearize test."""
    out = str(tmp_path_factory.mktemp("linearize"))
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main(shlex.split(LINEARIZE)[1:] + ["--output", out]) == 0
    return out, printed.getvalue()


def _run(command, output):
    words = shlex.split(command)
    if words[0] == "cdpr-drake":
        assert main(words[1:] + ["--output", output]) == 0
    elif words[:2] == ["python", "examples/rig_design.py"]:
        spec = importlib.util.spec_from_file_location(
            "rig_design", os.path.join(REPO, "examples", "rig_design.py"))
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        with contextlib.redirect_stdout(io.StringIO()):
            module.main(words[2:] + ["--output", output])
    else:
        raise AssertionError(f"unknown figure command {command!r}")


def _figures_by_command() -> dict:
    """The committed PNGs grouped by the command recorded in each."""
    commands = {}
    for name in sorted(n for n in os.listdir(FIGURES) if n.endswith(".png")):
        command = figure_metadata(os.path.join(FIGURES, name))["Command"]
        commands.setdefault(command, []).append(name)
    return commands


def test_committed_figures_are_what_their_commands_plot_today(tmp_path, linearized):
    commands = _figures_by_command()
    assert sorted(n for names in commands.values() for n in names) == sorted(FIGURE_TOLERANCES)
    problems = []
    for k, (command, names) in enumerate(commands.items()):
        if command == LINEARIZE:
            out = linearized[0]
        else:
            out = str(tmp_path / str(k))
            _run(command, out)
        for name in names:
            problems += compare_arrays(
                figure_data(os.path.join(FIGURES, name)), figure_data(os.path.join(out, name)),
                FIGURE_TOLERANCES[name], what=f"docs/figures/{name}",
                regenerate=_regenerate(command))
    assert not problems, "\n".join(problems)


# ---- the linearize command ---------------------------------------------------------------

_MODE_ROW = re.compile(r"^\s*\d+\s+(\S+)\s+(\S+)\s+(\S+)\s+\S+\s+\S+\s+(.+) \((\S+)\)$")


def _mode_rows(printed) -> list:
    """The mode table's rows: (Re, Im, |lambda| as printed, dominant, share)."""
    rows = [_MODE_ROW.match(line) for line in printed.splitlines()]
    return [(float(m[1]), float(m[2]), m[3], m[4], float(m[5])) for m in rows if m]


def _printed(pattern, printed) -> str:
    match = re.search(pattern, printed)
    assert match, f"the linearize command printed no line matching {pattern!r}:\n{printed}"
    return match[1]


def _within_documented(value, low, high) -> bool:
    """``value`` within the printed rounding of the documented range [low, high]."""
    return float(low) - half_unit(low) <= value <= float(high) + half_unit(high)


def test_linearize_command_prints_the_modes_it_saves(linearized):
    """The mode table lists each eigenvalue of the saved A once (conjugates as one row,
    Re to 4 decimals, Im to 3), and the lightly damped body modes are where documented."""
    folder, printed = linearized
    with np.load(os.path.join(folder, "linearization.npz")) as arrays:
        eigenvalues = arrays["eigenvalues"]
    rows = _mode_rows(printed)
    upper = eigenvalues[eigenvalues.imag >= 0]
    assert len(rows) == len(upper)
    for re_, im, _, dominant, _ in rows:
        gap = np.abs(upper.real - re_) / 5e-5 + np.abs(upper.imag - im) / 5e-4
        assert gap.min() <= 2.0 + 1e-6, f"mode {re_} + {im}j ({dominant}) is no eigenvalue of A"
    body = {dominant: (magnitude, share) for _, _, magnitude, dominant, share in rows}
    assert {"x", "y", "z", "roll", "pitch", "yaw"} <= set(body)
    for coordinate, documented in DOCUMENTED_BODY_MODES.items():
        magnitude, share = body[coordinate]
        assert abs(float(magnitude) - float(documented)) <= half_unit(documented) + half_unit(
            magnitude), f"{coordinate} mode at {magnitude} rad/s, documented {documented}"
        assert share > 0.5, f"the {coordinate} mode is only {share} {coordinate}"


def test_linearize_command_prints_the_static_stiffness_of_its_matrices(linearized):
    """K_bb as printed is (-C A^-1 B + D)^-1 of the saved matrices, and the documented one."""
    folder, printed = linearized
    text = _printed(r"K_bb = (\S+) N m/rad", printed)
    with np.load(os.path.join(folder, "linearization.npz")) as m:
        stiffness = np.linalg.inv(-m["C"] @ np.linalg.solve(m["A"], m["B"]) + m["D"])[4, 4]
    assert abs(float(text) - stiffness) <= half_unit(text) + 1e-6 * abs(stiffness), (
        f"printed K_bb = {text} N m/rad, the saved matrices give {stiffness:.6g}")
    assert abs(float(text) - float(DOCUMENTED_K_BETA_BETA)) <= (
        half_unit(text) + half_unit(DOCUMENTED_K_BETA_BETA)), (
        f"K_bb = {text} N m/rad, docs/model.md §7 states {DOCUMENTED_K_BETA_BETA}")


def test_linearize_command_prints_the_spectral_radii_of_its_sweep(linearized):
    """Each printed spectral radius is the saved sweep's at that rate (to its 5 decimals) and
    within the range docs/model.md §9.4 states."""
    folder, printed = linearized
    with np.load(os.path.join(folder, "linearization.npz")) as arrays:
        sweep = dict(zip(arrays["servo_rates"].tolist(), arrays["spectral_radius"].tolist()))
    for rate, (low, high) in DOCUMENTED_SPECTRAL_RADII.items():
        text = _printed(rf"servo sampled at\s+{rate} Hz: spectral radius (\S+)", printed)
        if float(rate) in sweep:
            saved = sweep[float(rate)]
            assert abs(float(text) - saved) <= half_unit(text) + 1e-6 * saved, (
                f"printed radius {text} at {rate} Hz, the saved sweep has {saved!r}")
        assert _within_documented(float(text), low, high), (
            f"spectral radius {text} at {rate} Hz, documented {low}-{high}")
    assert 100.0 in sweep and 1000.0 in sweep and max(sweep) == 1e4


def test_linearize_command_writes_its_figures_with_the_numbers_it_saves(linearized):
    folder, _ = linearized
    assert sorted(os.listdir(folder)) == ["gain_map.png", "linearization.npz", "poles.png",
                                          "servo_rate.png"]
    for name in ("gain_map.png", "poles.png", "servo_rate.png"):
        assert figure_metadata(os.path.join(folder, name))["Command"] == LINEARIZE
    poles, servo, gains = (figure_data(os.path.join(folder, n))
                           for n in ("poles.png", "servo_rate.png", "gain_map.png"))
    with np.load(os.path.join(folder, "linearization.npz")) as arrays:
        assert arrays["A"].shape == (28, 28) and arrays["B"].shape == (28, 6)
        assert list(arrays["output_names"]) == ["x", "y", "z", "roll", "pitch", "yaw"]
        np.testing.assert_array_equal(poles["abs_eigenvalues"],
                                      np.sort(np.abs(arrays["eigenvalues"])))
        np.testing.assert_array_equal(servo["servo_rates"], arrays["servo_rates"])
        np.testing.assert_array_equal(servo["spectral_radius"], arrays["spectral_radius"])
        np.testing.assert_array_equal(gains["max_real_part"], arrays["max_real_part"])
        np.testing.assert_array_equal(gains["spectral_radius"],
                                      arrays["gain_map_spectral_radius"])


def test_linearize_command_refuses_turbulence_cleanly(tmp_path, capsys):
    assert main(["linearize", "--set", "wind.turbulence.std=[1, 0, 1]",
                 "--output", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "turbulence.std" in err and "Traceback" not in err


# ---- the stored numbers and their comparison ---------------------------------------------

def _awkward_arrays() -> dict:
    return {"values": np.array([1.0, 2.5e4, np.nan, 3e-12, -0.0, np.inf, -np.inf,
                                0.1 + 0.2, 5e-324, 1.7976931348623157e308]),
            "grid (2, 3)": np.arange(6.0).reshape(2, 3) / 7.0,
            "none": np.zeros((0,)), "K_ββ [N m/rad]": np.float64(8454.123)}


def test_stored_numbers_read_back_bit_for_bit():
    arrays = _awkward_arrays()
    back = decode_arrays(encode_arrays(arrays))
    assert list(back) == list(arrays)
    for name, values in arrays.items():
        assert back[name].shape == np.shape(values), name
        assert back[name].tobytes() == np.asarray(values, float).tobytes(), name


def test_complex_figure_data_is_refused_by_name():
    with pytest.raises(ValueError, match="'lambda' is complex"):
        encode_arrays({"lambda": np.array([1 + 2j])})


@pytest.mark.parametrize("size, chunk", [(3, b"tEXt"), (3000, b"zTXt")])
def test_save_figure_stores_the_numbers_compressed_when_large(tmp_path, size, chunk):
    fig, axes = new_figure(1, 1, (2, 2))
    values = np.random.default_rng(0).normal(size=size)
    axes[0, 0].plot(values)
    path = save_figure(fig, str(tmp_path / "f.png"), "cmd --x", {"y": values})
    with open(path, "rb") as f:
        assert chunk + DATA_KEY.encode() + b"\0" in f.read()
    assert figure_metadata(path)["Command"] == "cmd --x"
    assert figure_data(path)["y"].tobytes() == values.tobytes()


def test_a_figure_without_numbers_is_named(tmp_path):
    fig, _ = new_figure(1, 1, (2, 2))
    fig.savefig(tmp_path / "plain.png", format="png")
    with pytest.raises(ValueError, match="plain.png carries no 'Data'"):
        figure_data(tmp_path / "plain.png")


def test_a_change_beyond_the_tolerance_is_caught_and_named():
    today = {"radius": np.array([0.5, 2.0, 1.0]), "zero": np.zeros(3)}
    allowed = PLOTTED.allowed(today["radius"])       # [2e-6, 2e-6, 2e-6]: the floor
    within = {"radius": today["radius"] + 0.5 * allowed, "zero": np.zeros(3)}
    assert compare_arrays(within, today, what="docs/figures/x.png") == []
    beyond = {"radius": today["radius"] + [0.0, 0.0, 3 * allowed[2]], "zero": np.zeros(3)}
    (problem,) = compare_arrays(beyond, today, what="docs/figures/x.png",
                                regenerate=_regenerate("cdpr-drake x"))
    assert problem.startswith("docs/figures/x.png, array 'radius': worst entry (2,): "
                              "committed 1.000006, computed today 1.0")
    assert "2e-06 allowed (rel 1e-06, floor 1e-06" in problem
    assert "`cdpr-drake x --output docs/figures` (or `make docs`)" in problem
    zero = compare_arrays({"radius": today["radius"], "zero": np.array([0, 1e-9, 0])}, today,
                          [("zero", ArrayTolerance(abs=1e-9))])
    assert zero == []
    (flip,) = compare_arrays({"radius": [0.5, np.nan, 1.0], "zero": np.zeros(3)}, today)
    assert "entry (1,): committed nan, computed today 2.0 (finite against NaN/inf)" in flip
    (renamed,) = compare_arrays({"r": today["radius"], "zero": np.zeros(3)}, today)
    assert "committed arrays ['r', 'zero'], today ['radius', 'zero']" in renamed
