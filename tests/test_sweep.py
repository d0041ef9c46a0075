"""cdpr_drake.studies.sweep: sweep files, the runs they name, and sweeps on real Dask clusters (a local
one and a scheduler plus a worker started as processes on loopback)."""

import csv
import os
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

import cdpr_drake as cd
from cdpr_drake.studies.metrics import run_metrics
from cdpr_drake.studies.sweep import METRIC_COLUMNS, SweepError, load_sweep, sweep, sweep_runs

COMPARED = ("pitch_err_rms", "pitch_err_max", "x_err_rms", "z_err_rms", "tension_min",
            "tension_max", "actual_tension_max", "torque_abs_max", "k_beta_beta_min",
            "k_xx_max")


def _spec(**extra):
    return {"base": "paper_section6", "overrides": ["duration=0.1"], **extra}


def _read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


# ---- the sweep file ------------------------------------------------------------------------

def test_grid_is_the_full_product_crossed_with_the_variants():
    runs = sweep_runs(_spec(grid={"wind.airspeed": [20.0, 25.0, 30.0],
                                  "tension.bound_margin": [15.0, 20.0]},
                            variants={"lp": {"tension.criterion": {"_tag": "!StiffnessCriterion"}},
                                      "qp": {"tension.criterion": "!MinTensionCriterion {}"}}))
    assert len(runs) == 12 and len({r.run_id for r in runs}) == 12
    qp = [r for r in runs if r.variant == "qp"]
    assert {(r.values["wind.airspeed"], r.values["tension.bound_margin"]) for r in qp} == {
        (a, b) for a in (20.0, 25.0, 30.0) for b in (15.0, 20.0)}
    for r in runs:
        assert r.scenario.wind.airspeed == r.values["wind.airspeed"]
        assert r.scenario.tension.bound_margin == r.values["tension.bound_margin"]
        assert r.scenario.duration == 0.1
        assert type(r.scenario.tension.criterion).__name__ == (
            "MinTensionCriterion" if r.variant == "qp" else "StiffnessCriterion")


def test_the_checks_between_fields_judge_each_run_as_a_whole(tmp_path):
    """A fault time, a pose limit or a margin is checked on each run's whole scenario (base,
    overrides, variant and values), not on a layer the next one completes."""
    spec = tmp_path / "s.yaml"
    spec.write_text("base: paper_section6_fast\noverrides: [duration=1.0]\n"
                    "grid: {duration: [6.0, 8.0]}\n"
                    "variants:\n  broken: {faults: [!WireBreak {wire: w1, time: 5.0}]}\n"
                    "  intact: {faults: []}\n")
    runs = sweep_runs(str(spec))
    assert sorted((r.variant, r.scenario.duration) for r in runs) == [
        ("broken", 6.0), ("broken", 8.0), ("intact", 6.0), ("intact", 8.0)]
    # A base stretched past the pitch ramp's -90 deg at 24 s, brought back by the grid.
    spec.write_text("base: paper_section6\noverrides: [duration=60.0]\n"
                    "grid: {duration: [2.0, 4.0]}\n")
    assert [r.scenario.duration for r in sweep_runs(str(spec))] == [2.0, 4.0]
    # A run that is inconsistent as a whole is still refused, naming its values.
    spec.write_text("base: paper_section6\ngrid: {duration: [2.0, 4.0]}\n"
                    "variants:\n  late: {faults: [!WireBreak {wire: w1, time: 3.0}]}\n")
    with pytest.raises(SweepError, match=r"variant late, values \{'duration': 2\.0\}.*faults"):
        sweep_runs(str(spec))


def test_samples_repeat_for_a_seed_and_stay_in_their_ranges():
    # 20 draws reach both ends of the integers and both choices at this seed; each draw is
    # a whole scenario, built and checked.
    spec = _spec(samples={"count": 20, "seed": 7, "parameters": {
        "wind.airspeed": {"uniform": [20.0, 40.0]}, "random_seed": {"integers": [3, 5]},
        "tension.bound_margin": {"choice": [10.0, 15.0]}}})
    a = [r.values for r in sweep_runs(spec)]
    b = [r.values for r in sweep_runs(spec)]
    assert a == b
    airspeed = np.array([v["wind.airspeed"] for v in a])
    assert np.all((airspeed >= 20.0) & (airspeed <= 40.0)) and np.ptp(airspeed) > 10.0
    assert {v["random_seed"] for v in a} == {3, 4, 5}          # both ends included
    assert {v["tension.bound_margin"] for v in a} == {10.0, 15.0}
    other = [r.values for r in sweep_runs({**spec, "samples": {**spec["samples"], "seed": 8}})]
    assert other != a


@pytest.mark.parametrize("spec, words", [
    (_spec(grid={"wind.airspeed": [20.0]}, samples={"count": 1, "parameters": {
        "wind.airspeed": {"uniform": [1, 2]}}}), "both grid and samples"),
    (_spec(grid={"wind.airsped": [20.0]}), "airsped"),
    (_spec(grid={"wind.airspeed": 20.0}), "grid.wind.airspeed"),
    (_spec(samples={"count": 2, "parameters": {"wind.airspeed": {"uniform": [40, 20]}}}),
     "samples.parameters.wind.airspeed"),
    (_spec(samples={"count": 0, "parameters": {"wind.airspeed": {"uniform": [20, 40]}}}),
     "samples.count"),
    (_spec(gird={"wind.airspeed": [20.0]}), "unknown key"),
    ({"base": "no_such_scenario"}, "base"),
    (_spec(grid={"wind.airspeed": [20.0, 20.0]}), "same scenario"),
])
def test_bad_sweep_files_are_refused_naming_the_field(spec, words):
    with pytest.raises(SweepError, match=None) as info:
        sweep_runs(spec)
    assert words in str(info.value)


def test_a_sweep_file_resolves_its_base_relative_to_itself(tmp_path):
    (tmp_path / "short.yaml").write_text("duration: 0.05\nwind: !ConstantWind {}\n")
    (tmp_path / "sweep.yaml").write_text(
        "base: short.yaml\ngrid:\n  random_seed: [1, 2]\n")
    spec = load_sweep(str(tmp_path / "sweep.yaml"))
    assert spec.base.duration == 0.05 and type(spec.base.wind).__name__ == "ConstantWind"
    assert [r.values for r in sweep_runs(spec)] == [{"random_seed": 1}, {"random_seed": 2}]


# ---- sweeps on Dask ------------------------------------------------------------------------

def test_a_two_by_two_grid_on_two_local_workers_equals_single_runs(tmp_path):
    spec = _spec(overrides=["duration=0.2"],
                 grid={"wind.airspeed": [20.0, 30.0], "tension.bound_margin": [15.0, 40.0]})
    seen = []
    result = sweep(spec, str(tmp_path), workers=2, progress=lambda d, n: seen.append((d, n)))
    assert [r["status"] for r in result.rows] == ["ok"] * 4
    assert seen[-1] == (4, 4)
    table = _read_csv(result.csv_path)
    assert [row["wind.airspeed"] for row in table] == ["20.0", "20.0", "30.0", "30.0"]
    assert [row["tension.bound_margin"] for row in table] == ["15.0", "40.0", "15.0", "40.0"]
    assert set(METRIC_COLUMNS) <= set(table[0])
    for run, row in zip(sweep_runs(spec), result.rows):
        alone = cd.simulate(run.scenario)
        metrics = run_metrics(alone, run.scenario.load_rig())
        for key in COMPARED:
            assert row[key] == pytest.approx(metrics[key], rel=0.01), key
        assert os.path.isfile(os.path.join(row["folder"], "logs.npz"))
    assert set(result.figures) == {"wind.airspeed", "tension.bound_margin"}
    assert all(os.path.getsize(p) > 10000 for p in result.figures.values())

    # The same sweep again: every run is finished, nothing runs, the table is the same.
    again = sweep(spec, str(tmp_path), workers=2)
    assert again.skipped == 4
    assert [r["pitch_err_rms"] for r in again.rows] == [r["pitch_err_rms"] for r in result.rows]


def test_a_sweep_row_equals_the_same_scenario_run_alone(tmp_path):
    """... also while another program holds Dask's default dashboard port, without a warning
    about it (the local cluster's dashboard takes a free port)."""
    import warnings

    spec = _spec(variants={"qp": {"tension.criterion": "!MinTensionCriterion {}"}})
    holder = socket.socket()
    try:
        holder.bind(("127.0.0.1", 8787))
        holder.listen()
    except OSError:
        pass                                   # held already: the same condition
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        (row,) = sweep(spec, str(tmp_path / "sweep"), workers=1, figures=False).rows
    holder.close()
    assert not [w for w in caught if "8787" in str(w.message)]
    (run,) = sweep_runs(spec)
    alone = cd.simulate(run.scenario, output=str(tmp_path / "alone"))
    metrics = run_metrics(alone, run.scenario.load_rig())
    for key in COMPARED:
        assert row[key] == pytest.approx(metrics[key], rel=1e-12), key
    logged = cd.Results.load(row["folder"])
    np.testing.assert_array_equal(logged["aircraft_state"], alone["aircraft_state"])
    assert row["variant"] == "qp" and row["status"] == "ok"
    # The run-health verdict of the run (cdpr_drake.sim.health) is in its row.
    assert row["health"] == alone.health.verdict


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _dask_command(*args):
    exe = os.path.join(os.path.dirname(sys.executable), "dask")
    return [exe, *args] if os.path.exists(exe) else [sys.executable, "-m", "dask", *args]


def test_sweep_through_a_scheduler_and_worker_started_on_loopback(tmp_path):
    from distributed import Client

    from cdpr_drake.cli import main

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    logs = open(tmp_path / "dask.log", "w")
    started = [subprocess.Popen(_dask_command("scheduler", "--host", "127.0.0.1", "--port",
                                              str(port), "--no-dashboard"),
                                stdout=logs, stderr=subprocess.STDOUT)]
    try:
        started.append(subprocess.Popen(_dask_command("worker", address, "--nworkers", "1",
                                                      "--nthreads", "1", "--no-dashboard"),
                                        stdout=logs, stderr=subprocess.STDOUT))
        with Client(address, timeout=60) as client:
            client.wait_for_workers(1, timeout=120)
        (tmp_path / "sweep.yaml").write_text(
            "base: paper_section6\noverrides: [duration=0.05, tension.infeasible_policy=fail]\n"
            "grid:\n  tension.bound_margin: [15.0, 590.0]\n")
        code = main(["sweep", str(tmp_path / "sweep.yaml"), "--output", str(tmp_path / "out"),
                     "--scheduler", address, "--no-figures"])
        table = _read_csv(tmp_path / "out" / "sweep.csv")
    finally:
        for p in reversed(started):
            p.terminate()
        for p in reversed(started):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
        logs.close()
    assert code == 1                                  # one run failed, the sweep finished
    assert [row["status"] for row in table] == ["ok", "failed"]
    assert table[0]["error"] == "" and float(table[0]["pitch_err_rms"]) > 0
    assert "no feasible tensions" in table[1]["error"]
    assert table[1]["tension.bound_margin"] == "590.0"


def test_the_readme_sweep_example_is_a_valid_sweep(tmp_path):
    import re

    readme = open(os.path.join(os.path.dirname(os.path.dirname(__file__)), "README.md")).read()
    (block,) = [b for b in re.findall(r"```yaml\n(.*?)```", readme, flags=re.S)
                if b.startswith("# sweep.yaml")]
    (tmp_path / "sweep.yaml").write_text(block)
    runs = sweep_runs(str(tmp_path / "sweep.yaml"))
    assert len(runs) == 2 * 3 * 2
    assert {r.variant for r in runs} == {"stiffness", "min_tension"}
    assert all(r.scenario.duration == 2.0 for r in runs)


def test_workers_import_the_scenarios_plugins(tmp_path, clean_registry):
    # The base names a user's block file (examples/my_pid.py, a PID controller); the worker
    # processes get the Scenario through its YAML text, which imports the plugin again.
    examples = os.path.join(os.path.dirname(os.path.dirname(__file__)), "examples")
    spec = {"base": os.path.join(examples, "custom_controller.yaml"),
            "overrides": ["duration=0.05"], "grid": {"controller.ki": [0.0, 50.0]}}
    result = sweep(spec, str(tmp_path), workers=1, figures=False)
    assert [r["status"] for r in result.rows] == ["ok", "ok"], result.rows
    for row, run in zip(result.rows, sweep_runs(spec)):
        assert type(run.scenario.controller).__name__ == "MyPidConfig"
        assert cd.Results.load(row["folder"]).scenario.controller.ki == run.values["controller.ki"]


def test_sweep_figures_draw_each_variant_in_its_own_colour_with_a_legend(tmp_path):
    from matplotlib.colors import to_hex

    from cdpr_drake.studies.sweep import FIGURE_METRICS, plot_sweep, sweep_figure

    rows = [{"status": "ok", "variant": variant, "wind.airspeed": v,
             **{metric: v * (k + 1) for metric in FIGURE_METRICS}}
            for k, variant in enumerate(["stiffness", "min_tension"]) for v in (20.0, 30.0)]
    fig = sweep_figure(rows, "wind.airspeed")
    for ax in fig.axes[:len(FIGURE_METRICS)]:
        lines = ax.get_lines()
        assert [line.get_label() for line in lines] == ["stiffness", "min_tension"]
        assert len({to_hex(line.get_color()) for line in lines}) == 2
        # Each variant's points are its own rows: y = v (k + 1).
        np.testing.assert_allclose(lines[1].get_ydata(), [40.0, 60.0])
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == ["stiffness", "min_tension"]
    assert legend.get_title().get_text() == "variant"
    # Without variants: one colour, no legend; plot_sweep writes the PNG.
    plain = [dict(r, variant="") for r in rows[:2]]
    assert sweep_figure(plain, "wind.airspeed").legends == []
    paths = plot_sweep(rows, ["wind.airspeed"], str(tmp_path))
    with open(paths["wind.airspeed"], "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
