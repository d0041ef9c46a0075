"""Figures of saved runs from the logs alone: one run, several overlaid, runs that lack signals,
and the `cdpr-drake plot` command on real saved runs."""

import math
import os

import numpy as np
import pytest
from matplotlib.image import imread

from cdpr_drake.view import plots
from cdpr_drake.cli import main
from cdpr_drake.model.rig import load_rig
from cdpr_drake.scenario.scenario import load_scenario, scenario_to_yaml
from cdpr_drake.sim.results import Results, signal_columns
from cdpr_drake.sim.simulate import simulate


@pytest.fixture(scope="module")
def rig():
    return load_rig()


def _fake_run(rig, n=60, dt=0.01, amplitude=0.002, drop=()):
    """Logs at the home pose with a pitch error of ``amplitude`` sin(...) rad, tensions
    between 20 and 90 N; the signals in ``drop`` are left out (a user's control part)."""
    t = np.arange(n) * dt
    cols = signal_columns(rig)
    sig = {name: np.zeros((n, len(c))) for name, c in cols.items()}
    for name in ("desired_motion", "aircraft_state"):
        sig[name][:, :3] = rig.home_position
        sig[name][:, 3] = 1.0
    sig["desired_rpy"][:, 1] = 0.1 - 0.05 * t
    sig["aircraft_rpy"][:, 1] = sig["desired_rpy"][:, 1] + amplitude * np.sin(2 * math.pi * t)
    sig["aircraft_state"][:, 0] += 1e-4 * np.sin(2 * math.pi * t)
    sig["desired_tension"][:] = np.linspace(20.0, 90.0, rig.num_wires)
    sig["wire_tension"][:] = sig["desired_tension"] + 2.0
    sig["torque_command"][:, 2] = np.cos(2 * math.pi * t)
    sig["aero_wrench"][:, 2] = 8.0
    for name in drop:
        del sig[name]
        del cols[name]
    return Results(t, sig, cols, scenario_to_yaml(load_scenario()), {})


def _image(path):
    image = imread(path)
    assert image.shape[:2] == (600, 800), path
    return image[..., :3]


def _pixels_near(image, rgb, tol=0.08):
    return int(np.count_nonzero(np.all(np.abs(image - np.asarray(rgb)) < tol, axis=-1)))


def _pitch_lines(monkeypatch, runs, tmp_path):
    """{legend label: (x, y)} of the pitch figure's upper axes."""
    figures = []
    monkeypatch.setattr(plots, "save_figure", lambda fig, path: figures.append(fig))
    plots.pitch_figure(runs, tmp_path / "pitch.png")
    (fig,) = figures
    return {line.get_label(): (line.get_xdata(), line.get_ydata())
            for line in fig.axes[0].get_lines()}


def test_overlaid_runs_draw_each_runs_desired_pitch(monkeypatch, tmp_path, rig):
    a, b = _fake_run(rig), _fake_run(rig)
    b.signals["desired_rpy"][:, 1] = 0.2 - 0.05 * b.time  # another manoeuvre
    lines = _pitch_lines(monkeypatch, {"a": a, "b": b}, tmp_path)
    np.testing.assert_array_equal(lines["desired β_d, a"][1], 0.1 - 0.05 * a.time)
    np.testing.assert_array_equal(lines["desired β_d, b"][1], 0.2 - 0.05 * b.time)
    # The same manoeuvre: one desired line, and the legend says it is shared.
    lines = _pitch_lines(monkeypatch, {"a": a, "c": _fake_run(rig)}, tmp_path)
    desired = [label for label in lines if label.startswith("desired")]
    assert desired == ["desired β_d (the same for a, c)"]


def test_one_run_gives_every_figure(tmp_path, rig):
    out = plots.plot_runs({"only": _fake_run(rig)}, tmp_path, rig)
    assert set(out.files) == {"pitch", "position_error", "tension_only", "torque", "stiffness",
                              "wind"}
    assert out.notes == []
    for path in out.files.values():
        rgb = _image(path).reshape(-1, 3)
        assert rgb.std() > 0.05 and len(np.unique((rgb * 255).astype(np.uint8), axis=0)) > 20


def test_several_runs_are_overlaid_in_their_own_colours(tmp_path, rig):
    runs = {"calm": _fake_run(rig), "rough": _fake_run(rig, amplitude=0.006)}
    out = plots.plot_runs(runs, tmp_path, rig)
    assert {"tension_calm", "tension_rough"} <= set(out.files)
    colors = {"calm": (0.12, 0.47, 0.71), "rough": (1.0, 0.5, 0.05)}  # tab:blue, tab:orange
    assert plots.run_colors(runs) == {"calm": "tab:blue", "rough": "tab:orange"}
    pitch = _image(out.files["pitch"])
    for label, rgb in colors.items():
        assert _pixels_near(pitch, rgb) > 200, label
    # The larger error of "rough" spreads its line over more rows of the error panel.
    lower = pitch[330:560]
    rows = {label: np.count_nonzero(np.any(np.all(np.abs(lower - np.asarray(rgb)) < 0.08,
                                                  axis=-1), axis=1))
            for label, rgb in colors.items()}
    assert rows["rough"] > 1.5 * rows["calm"]


def test_a_run_without_the_control_signals_is_drawn_with_notes(tmp_path, rig):
    missing = ("desired_rpy", "desired_motion", "desired_tension")
    out = plots.plot_runs({"user": _fake_run(rig, drop=missing)}, tmp_path, rig)
    assert {"pitch", "tension_user", "torque", "stiffness", "wind"} <= set(out.files)
    assert "position_error" not in out.files
    assert not os.path.exists(tmp_path / "position_error.png")
    text = "\n".join(out.notes)
    assert "pitch error: run 'user' has no desired_rpy" in text
    assert "position error: no run logged both" in text
    assert "no desired_tension logged; left out" in text
    assert "stiffness (desired): run 'user' has no desired_motion or desired_tension" in text


def test_load_runs_explains_a_folder_that_is_not_a_run(tmp_path, rig):
    _fake_run(rig).save(tmp_path / "logs" / "a")
    _fake_run(rig).save(tmp_path / "logs" / "b")
    with pytest.raises(FileNotFoundError, match=r"no logs.npz.*inside it have logs: a, b"):
        plots.load_runs([tmp_path / "logs"])
    runs = plots.load_runs([tmp_path / "logs" / "a", tmp_path / "logs" / "b"])
    assert list(runs) == ["a", "b"]
    with pytest.raises(ValueError, match="one label per RUN_DIR"):
        plots.load_runs([tmp_path / "logs" / "a"], labels=["x", "y"])
    with pytest.raises(ValueError, match="repeat"):
        plots.load_runs([tmp_path / "logs" / "a", tmp_path / "logs" / "b"], labels=["x", "x"])


def test_rig_of_a_run_whose_plugin_is_gone_is_read_from_its_yaml(rig):
    run = _fake_run(rig)
    run.scenario_yaml = "plugins: [/no/such/plugin.py]\nname: gone\nrig: ''\n"
    assert plots.rig_of_results(run).wire_names == rig.wire_names


def test_plot_command_on_saved_runs(tmp_path, capsys):
    """One real saved run, whose label is not one of the main job's criterion keys, then
    two."""
    for name, criterion in (("lp", "StiffnessCriterion"), ("qp", "MinTensionCriterion")):
        scenario = tmp_path / f"{name}.yaml"
        scenario.write_text(f"name: {name}\nduration: 0.05\n"
                            f"tension:\n  criterion: !{criterion} {{}}\n")
        simulate(str(scenario), output=str(tmp_path / "runs" / name))
    assert main(["plot", str(tmp_path / "runs" / "lp"), "--output", str(tmp_path / "one")]) == 0
    names = sorted(os.listdir(tmp_path / "one"))
    assert names == ["pitch.png", "position_error.png", "stiffness.png", "tension_lp.png",
                     "torque.png", "wind.png"]
    assert main(["plot", str(tmp_path / "runs" / "lp"), str(tmp_path / "runs" / "qp"),
                 "--label", "stiffness LP", "--label", "min tension",
                 "--output", str(tmp_path / "two")]) == 0
    out = capsys.readouterr().out
    assert "figures of 2 run(s) written" in out
    assert os.path.exists(tmp_path / "two" / "tension_min_tension.png")
    assert main(["plot", str(tmp_path / "runs"), "--output", str(tmp_path / "x")]) == 2
    assert "inside it have logs: lp, qp" in capsys.readouterr().err


def test_runs_with_the_same_curves_do_not_hide_each_other(tmp_path, rig):
    """Two runs of the same criterion give the same curves (the stiffness at the desired
    pose exactly): the later run, drawn on top, must leave the earlier one visible."""
    runs = {"first": _fake_run(rig), "again": _fake_run(rig)}
    widths = plots.run_widths(runs)
    assert widths["first"] > 2 * widths["again"]
    out = plots.plot_runs(runs, tmp_path, rig)
    blue, orange = (0.12, 0.47, 0.71), (1.0, 0.5, 0.05)      # tab:blue, tab:orange
    for name in ("pitch", "position_error", "stiffness"):
        image = _image(out.files[name])
        assert _pixels_near(image, blue) > 300, name           # the earlier run shows
        assert _pixels_near(image, orange) > 200, name
    assert plots.run_widths(["only"]) == {"only": plots.NARROWEST}
