"""The analysis commands and their figures: each PNG records the command that made it and a
digest of the numbers it plots."""

import os

import numpy as np

from cdpr_drake.analysis.figures import data_digest, figure_metadata
from cdpr_drake.cli import main

WIND_OFF = "wind=!ConstantWind {force: [0, 0, 0], moment: [0, 0, 0]}"


def test_linearize_command_prints_the_modes_and_writes_its_figures(tmp_path, capsys):
    assert main(["linearize", "--set", WIND_OFF, "--output", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert "dominant (share)" in printed and "roll (0.90)" in printed
    assert "servo sampled at    100 Hz: spectral radius 2.72" in printed
    assert "K_bb = 8454 N m/rad" in printed
    assert sorted(os.listdir(tmp_path)) == ["gain_map.png", "linearization.npz", "poles.png",
                                            "servo_rate.png"]
    for name in ("gain_map.png", "poles.png", "servo_rate.png"):
        meta = figure_metadata(tmp_path / name)
        assert meta["Command"] == f"cdpr-drake linearize --set '{WIND_OFF}'"
        assert len(meta["Data"]) == 64
    with np.load(tmp_path / "linearization.npz") as arrays:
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
