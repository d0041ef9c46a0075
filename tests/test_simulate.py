"""simulate(): results layout, saving and loading, progress, failures that keep their logs."""

import json
import os

import numpy as np
import pytest

from cdpr_drake.scenario.scenario import load_scenario
from cdpr_drake.scenario.scenario import scenario_from_yaml
from cdpr_drake.sim.results import Results
from cdpr_drake.sim.simulate import SimulationError, simulate


@pytest.fixture(scope="module")
def short_run():
    s = load_scenario()
    s.duration = 0.1
    return simulate(s)


def test_results_have_named_signals_on_one_time_grid(short_run):
    r = short_run
    np.testing.assert_allclose(r.time, np.arange(0, 0.1 + 1e-9, 0.002), atol=1e-12)
    for name, data in r.signals.items():
        assert data.shape == (len(r.time), len(r.columns[name])), name
    assert r.columns["wire_tension"] == ["w1", "w2", "w3", "w4", "w5", "w6", "w7", "w8"]
    np.testing.assert_array_equal(r.column("aircraft_rpy", "pitch"), r["aircraft_rpy"][:, 1])
    with pytest.raises(KeyError, match="logged"):
        r["no_such_signal"]
    assert r.stats["steps"] > 0 and r.stats["derivative_evaluations"] >= r.stats["steps"]
    assert r.scenario.duration == pytest.approx(0.1)


def test_save_and_load_round_trip(short_run, tmp_path):
    folder = short_run.save(tmp_path / "run")
    names = sorted(os.listdir(folder))
    assert names == ["COMPLETE", "logs.npz", "logs_columns.json", "scenario.yaml", "stats.json"]
    back = Results.load(folder)
    np.testing.assert_array_equal(back.time, short_run.time)
    for k in short_run.signals:
        np.testing.assert_array_equal(back[k], short_run[k])
    assert back.columns == short_run.columns
    assert back.scenario.tension.period == pytest.approx(0.01)
    # No temporary files are left behind by the atomic writes.
    assert not [n for n in os.listdir(folder) if n.startswith(".tmp") or ".partial-" in n]


def test_a_loaded_run_carries_its_health_verdict(tmp_path):
    run = simulate(scenario_from_yaml("duration: 0.02\n"), output=tmp_path / "run")
    back = Results.load(tmp_path / "run")
    with open(tmp_path / "run" / "health.json") as f:
        on_disk = json.load(f)
    assert back.health is not None and back.health.to_dict() == on_disk
    assert back.health.to_dict() == run.health.to_dict()
    assert "health" not in back.stats
    # A folder without health.json (a killed or older run): None, and a note saying why.
    os.unlink(tmp_path / "run" / "health.json")
    bare = Results.load(tmp_path / "run")
    assert bare.health is None
    assert "no health.json" in bare.stats["health"] and "assess" in bare.stats["health"]


def test_csv_has_column_names(short_run, tmp_path):
    path = short_run.save_csv(tmp_path / "run.csv", signals=["wire_tension", "aircraft_rpy"])
    with open(path) as f:
        header = f.readline().strip().split(",")
    assert header == ["time"] + [f"wire_tension.w{i}" for i in range(1, 9)] + [
        "aircraft_rpy.roll", "aircraft_rpy.pitch", "aircraft_rpy.yaw"]
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 1:9], short_run["wire_tension"])


def test_progress_is_reported_to_the_end():
    calls = []
    s = load_scenario()
    s.duration = 0.02
    simulate(s, progress=lambda done, total: calls.append((done, total)))
    assert calls[-1] == (pytest.approx(0.02), pytest.approx(0.02))
    assert all(a[0] <= b[0] for a, b in zip(calls, calls[1:]))


def test_a_failing_run_keeps_what_it_computed(tmp_path):
    """A gust of 5 kN after 50 ms makes the tension problem infeasible; with the 'fail'
    policy the run stops there, and the error carries the logs up to the failure."""
    csv = tmp_path / "gust.csv"
    csv.write_text("time,fx,fy,fz,mx,my,mz\n0,0,0,0,0,0,0\n0.049,0,0,0,0,0,0\n"
                   "0.05,0,0,5000,0,0,0\n1,0,0,5000,0,0,0\n")
    s = scenario_from_yaml(
        f"duration: 0.2\nwind: !ReplayWind {{csv_path: '{csv}'}}\n"
        "tension: {include_wind_estimate: true, infeasible_policy: fail}\n")
    with pytest.raises(SimulationError, match="no feasible tensions") as info:
        simulate(s)
    partial = info.value.partial
    assert partial is not None
    assert 0.04 <= partial.time[-1] <= 0.07
    assert np.all(partial.column("tension_status", "feasible")[partial.time < 0.045] == 1)
    partial.save(tmp_path / "partial")
    assert json.load(open(tmp_path / "partial" / "stats.json"))["simulated_time"] < 0.2
    # With an output folder, simulate() saves the partial logs there before raising.
    with pytest.raises(SimulationError):
        simulate(s, output=tmp_path / "out")
    saved = Results.load(tmp_path / "out")
    np.testing.assert_array_equal(saved.time, partial.time)


def test_turbulent_runs_repeat_for_a_seed_and_differ_across_seeds():
    text = ("duration: 0.05\nrandom_seed: {seed}\n"
            "wind: !QuasiSteadyWind {{turbulence: {{std: [1.5, 0, 1.5]}}}}\n")
    a = simulate(scenario_from_yaml(text.format(seed=7)))
    b = simulate(scenario_from_yaml(text.format(seed=7)))
    c = simulate(scenario_from_yaml(text.format(seed=8)))
    np.testing.assert_array_equal(a["aero_wrench"], b["aero_wrench"])
    np.testing.assert_array_equal(a["aircraft_state"], b["aircraft_state"])
    assert np.max(np.abs(a["aero_wrench"] - c["aero_wrench"])) > 0.1


def test_simulate_accepts_a_path_and_build_diagram_names_the_type(tmp_path):
    from cdpr_drake.sim.diagram import build_diagram

    path = tmp_path / "s.yaml"
    path.write_text("duration: 0.01\n")
    assert simulate(str(path)).time[-1] == pytest.approx(0.01)
    with pytest.raises(TypeError, match="Scenario"):
        build_diagram(None)


def test_the_scenario_is_in_the_run_folder_before_the_run_starts(tmp_path):
    folder = tmp_path / "run"
    seen = []

    def progress(done, total):
        if not seen:
            seen.append(load_scenario(folder / "scenario.yaml"))
            assert not (folder / "logs.npz").exists()

    s = load_scenario(overrides=["duration=0.02", "name=early"])
    results = simulate(s, progress=progress, output=folder)
    assert seen[0] == s
    back = Results.load(folder)
    np.testing.assert_array_equal(back["wire_tension"], results["wire_tension"])


def test_a_scenario_that_cannot_be_saved_fails_before_the_run():
    s = load_scenario(overrides=["duration=0.02"])
    s.random_seed = "seven"  # not an int: the YAML dump refuses it
    calls = []
    with pytest.raises(ValueError, match="seven"):
        simulate(s, progress=lambda done, total: calls.append(done))
    assert calls == []


def test_results_and_register_block_are_top_level_names():
    import importlib

    import cdpr_drake as cd

    assert cd.Results is importlib.import_module("cdpr_drake.sim.results").Results is Results
    assert cd.SimulationError is SimulationError
    assert callable(cd.simulate) and callable(cd.register_block)
    for name in ("load_rig", "wire_geometry", "stiffness_matrix", "distribute_tensions",
                 "load_scenario", "build_diagram", "build_rig", "build_control", "Scenario"):
        assert name in cd.__all__ and hasattr(cd, name)
