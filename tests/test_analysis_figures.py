"""The analysis commands and their figures: each PNG records the command that made it and a
digest of the numbers it plots, so a committed figure (docs/figures) is fresh when re-running
its command today plots the same numbers."""

import contextlib
import importlib.util
import io
import os
import shlex

import numpy as np
import pytest

from cdpr_drake.studies.analysis.figures import data_digest, figure_metadata
from cdpr_drake.cli import main

WIND_OFF = "wind=!ConstantWind {force: [0, 0, 0], moment: [0, 0, 0]}"
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FIGURES = os.path.join(REPO, "docs", "figures")
EXPECTED = {"poles.png", "servo_rate.png", "gain_map.png", "map_xz.png", "map_z_pitch.png",
            "rig_design.png"}


LINEARIZE = f"cdpr-drake linearize --set '{WIND_OFF}'"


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
        module.main(words[2:] + ["--output", output])
    else:
        raise AssertionError(f"unknown figure command {command!r}")


def test_committed_figures_are_what_their_commands_plot_today(tmp_path, linearized):
    names = {n for n in os.listdir(FIGURES) if n.endswith(".png")}
    assert EXPECTED <= names
    commands = {}
    for name in sorted(names):
        meta = figure_metadata(os.path.join(FIGURES, name))
        commands.setdefault(meta["Command"], []).append((name, meta["Data"]))
    for k, (command, figures) in enumerate(commands.items()):
        if command == LINEARIZE:
            out = linearized[0]
        else:
            out = str(tmp_path / str(k))
            _run(command, out)
        for name, digest in figures:
            assert figure_metadata(os.path.join(out, name))["Data"] == digest, (
                f"docs/figures/{name} is stale: run `{command} --output docs/figures` and "
                f"commit")


def test_linearize_command_prints_the_modes_and_writes_its_figures(linearized):
    folder, printed = linearized
    assert "dominant (share)" in printed and "roll (0.90)" in printed
    assert "servo sampled at    100 Hz: spectral radius 2.72" in printed
    assert "K_bb = 8454 N m/rad" in printed
    assert sorted(os.listdir(folder)) == ["gain_map.png", "linearization.npz", "poles.png",
                                          "servo_rate.png"]
    for name in ("gain_map.png", "poles.png", "servo_rate.png"):
        meta = figure_metadata(os.path.join(folder, name))
        assert meta["Command"] == f"cdpr-drake linearize --set '{WIND_OFF}'"
        assert len(meta["Data"]) == 64
    with np.load(os.path.join(folder, "linearization.npz")) as arrays:
        assert arrays["A"].shape == (28, 28) and arrays["B"].shape == (28, 6)
        assert list(arrays["output_names"]) == ["x", "y", "z", "roll", "pitch", "yaw"]
        assert arrays["spectral_radius"][0] > 2.7 and arrays["servo_rates"][-1] == 1e4


def test_digest_ignores_rounding_noise_and_sees_changes():
    a = np.array([1.0, 2.5e4, np.nan, 3e-12])
    assert data_digest(a) == data_digest(a * (1 + 1e-9) + [0, 0, 0, 1e-13])
    assert data_digest(a) != data_digest(a * 1.001)


def test_linearize_command_refuses_turbulence_cleanly(tmp_path, capsys):
    assert main(["linearize", "--set", "wind.turbulence.std=[1, 0, 1]",
                 "--output", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "turbulence.std" in err and "Traceback" not in err
