"""`cdpr-drake simulate`: the summary it prints, --quiet, the replay it writes, --meshcat."""

import math
import os
import re

import numpy as np
import pytest

from cdpr_drake.studies import report
from cdpr_drake.cli import main
from cdpr_drake.model.rig import load_rig
from cdpr_drake.scenario.scenario import load_scenario, scenario_to_yaml
from cdpr_drake.sim.results import Results, signal_columns


@pytest.fixture(scope="module")
def rig():
    return load_rig()


def _known_run(rig, n=80, dt=0.0125):
    """Two whole periods of sines over 80 samples (a peak every 10th): pitch error 2 mrad, x
    error 0.3 mm, z error 0.5 mm amplitude, so max |e| = A and RMS = A / sqrt(2); tensions
    20..1250 N, torques +-3 N m."""
    t = np.arange(n) * dt
    cols = signal_columns(rig)
    sig = {name: np.zeros((n, len(c))) for name, c in cols.items()}
    phase = 2 * math.pi * 2 * t
    for name in ("desired_motion", "aircraft_state"):
        sig[name][:, :3] = rig.home_position
        sig[name][:, 3] = 1.0
    sig["aircraft_rpy"][:, 1] = 0.002 * np.sin(phase)
    sig["aircraft_state"][:, 0] += 3e-4 * np.sin(phase)
    sig["aircraft_state"][:, 2] += 5e-4 * np.cos(phase)
    sig["desired_tension"][:] = np.linspace(20.0, 1100.0, rig.num_wires)
    sig["wire_tension"][:] = np.linspace(20.0, 1250.0, rig.num_wires)
    sig["torque_command"][:, 0] = 3.0 * np.cos(phase)
    return Results(t, sig, cols, scenario_to_yaml(load_scenario()),
                   {"wall_time": 0.5, "realtime_factor": 2.0, "derivative_evaluations": 7})


def _row(text, label):
    line = next(line for line in text.splitlines() if line.strip().startswith(label))
    return [float(v) for v in re.findall(r"[-+]?\d+\.?\d*(?:e[-+]?\d+)?", line[len(label) + 2:])]


def test_summary_numbers_are_the_known_errors_and_ranges(rig):
    text = report.format_run_summary(_known_run(rig), rig)
    assert text.startswith("0.9875 s simulated in 0.50 s (2.0x real time, 7 derivative")
    for label, amplitude in (("pitch [mrad]", 2.0), ("x of O' [mm]", 0.3),
                             ("z of O' [mm]", 0.5)):
        peak, rms = _row(text, label)
        assert peak == pytest.approx(amplitude, rel=1e-3), label
        assert rms == pytest.approx(amplitude / math.sqrt(2), rel=1e-3), label
    assert "desired tension [N]       20.0 .. 1100.0    limits [10, 1200]: inside" in text
    assert "actual tension [N]        20.0 .. 1250.0    limits [10, 1200]: OUTSIDE" in text
    assert "limits ±15.8: inside" in text
    assert "health" not in text


def test_summary_names_missing_signals_and_shows_the_health_verdict(rig):
    run = _known_run(rig)
    for name in ("desired_rpy", "desired_tension"):
        del run.signals[name]
    run.health = {"verdict": "degraded", "summary": "2 slack samples"}
    text = report.format_run_summary(run, rig)
    assert "tracking errors: not available (no desired_rpy logged)" in text
    assert "desired tension: not logged" in text
    assert text.endswith("health: degraded (2 slack samples)")


def test_summary_names_the_checks_that_fired_in_a_health_report(rig):
    from cdpr_drake.sim.health import assess

    run = _known_run(rig)
    run.health = assess(run, rig=rig)
    fired = [c.name for c in run.health.fired]
    assert "tension_above_max" in fired          # the known run's actual tension reaches 1250 N
    text = report.format_run_summary(run, rig)
    assert text.endswith(f"health: {run.health.verdict} ({', '.join(fired)})")
    assert "bound method" not in text


def test_simulate_prints_the_summary_and_writes_the_replay(tmp_path, capsys):
    scenario = tmp_path / "short.yaml"
    scenario.write_text("name: short\nduration: 0.05\n")
    out = tmp_path / "out"
    assert main(["simulate", str(scenario), "--output", str(out)]) == 0
    text = capsys.readouterr().out
    assert text.startswith("short: 0.05 s simulated in ")
    for piece in ("pitch [mrad]", "x of O' [mm]", "z of O' [mm]", "desired tension [N]",
                  "limits [10, 1200]: inside", "torque command [N m]",
                  f"3-D replay: {out / 'replay.html'}"):
        assert piece in text, piece
    assert {"logs.npz", "scenario.yaml", "replay.html"} <= set(os.listdir(out))
    assert text.count("health") == 1 and "run health: OK" in text  # the verdict once
    # The printed errors are the logs' (recomputed here from the saved file).
    saved = Results.load(out)
    pitch = saved.column("aircraft_rpy", "pitch") - saved.column("desired_rpy", "pitch")
    peak, rms = _row(text, "pitch [mrad]")
    assert peak == pytest.approx(1e3 * np.abs(pitch).max(), rel=1e-3)
    assert rms == pytest.approx(1e3 * np.sqrt(np.mean(pitch ** 2)), rel=1e-3)


def test_the_replay_is_written_before_the_completion_marker(tmp_path, monkeypatch):
    from cdpr_drake.view import replay as visualization

    write_replay, seen = visualization.write_replay, []

    def watched(results, folder, *args, **kwargs):
        seen.append(os.path.exists(os.path.join(folder, "COMPLETE")))
        return write_replay(results, folder, *args, **kwargs)

    monkeypatch.setattr(visualization, "write_replay", watched)
    out = tmp_path / "o"
    assert main(["simulate", "--set", "duration=0.02", "--quiet", "--output", str(out)]) == 0
    assert seen == [False]
    assert (out / "COMPLETE").exists() and (out / "replay.html").exists()


def test_ctrl_c_while_the_replay_is_written_says_what_was_kept(tmp_path, monkeypatch, capsys):
    """SIGINT after the run's end (KeyboardInterrupt inside the replay writer): exit 130, the
    logs whole and loadable, no replay and no COMPLETE, and one line saying so."""
    from cdpr_drake.view import replay as visualization

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(visualization, "write_replay", interrupted)
    out = tmp_path / "o"
    assert main(["simulate", "--set", "duration=0.02", "--quiet", "--output", str(out)]) == 130
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    assert "SIGINT while writing replay.html" in err and "logs are whole and kept" in err
    assert f"cdpr-drake replay {out}" in err
    assert not (out / "COMPLETE").exists() and not (out / "replay.html").exists()
    saved = Results.load(out)
    assert not saved.complete and saved.stats["interrupted"]["after_the_run"]
    assert saved.time[-1] == pytest.approx(0.02)


def test_quiet_prints_nothing(tmp_path, capsys):
    scenario = tmp_path / "short.yaml"
    scenario.write_text("duration: 0.02\n")
    assert main(["simulate", str(scenario), "--quiet", "--output", str(tmp_path / "o")]) == 0
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "[#" not in captured.err  # no progress bar either
    assert os.path.exists(tmp_path / "o" / "replay.html")


def test_meshcat_prints_the_url_and_runs_at_real_time(tmp_path, capsys):
    scenario = tmp_path / "short.yaml"
    scenario.write_text("duration: 0.05\n")
    assert main(["simulate", str(scenario), "--meshcat", "--output", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert re.search(r"Meshcat: open http://\S+:\d+ to watch the run", out)
    saved = Results.load(tmp_path / "o")
    assert saved.scenario.simulator_config.target_realtime_rate == 1.0
    assert saved.stats["realtime_factor"] < 1.5  # paced by the simulator, not 5x


def test_replay_command_rewrites_the_replay_of_a_saved_run(tmp_path, capsys, rig):
    _known_run(rig).save(tmp_path / "run")
    assert main(["replay", str(tmp_path / "run"), "--output", str(tmp_path / "r.html")]) == 0
    assert "replay written to" in capsys.readouterr().out
    assert os.path.getsize(tmp_path / "r.html") > 2e6
    assert main(["replay", str(tmp_path / "run"), "--screenshot", str(tmp_path / "s.png"),
                 "--at", "5"]) == 2
    assert "--at is 5 s; give a time in [0, 0.9875] s" in capsys.readouterr().err
