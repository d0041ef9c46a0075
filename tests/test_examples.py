"""The example scripts run and show what they claim."""

import importlib.util
import os

import numpy as np

EXAMPLES = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "examples")


def _load(name):
    spec = importlib.util.spec_from_file_location(name, os.path.join(EXAMPLES, f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_swap_blocks_runs_every_variant(capsys):
    rows = _load("swap_blocks").main(["--duration", "0.05"])
    assert len(rows) == 5
    lp, mt, paper = (rows[k] for k in ("stiffness LP + PD feed-forward",
                                       "min tension + PD feed-forward",
                                       "paper Steps 1-4 + PD feed-forward"))
    assert mt[3] < lp[3]  # the baseline keeps tensions lower
    np.testing.assert_allclose(paper, lp, rtol=1e-4)  # same optimum, two algorithms
    assert "variant" in capsys.readouterr().out


def test_custom_controller_runs_the_user_pid_by_its_tag(capsys, clean_registry):
    rows = _load("custom_controller").main(["--duration", "0.3"])
    assert list(rows) == ["MyPidConfig", "PdFeedforwardConfig"]
    (pid_drive, pid_pitch), (pd_drive, pd_pitch) = rows.values()
    assert pid_drive < 0.5 * pd_drive  # the integral term removes the wind's drive error
    assert "PID (my_pid.py, ki = 100)" in capsys.readouterr().out


def test_swap_blocks_variants_are_the_paper_scenario_with_one_change():
    import cdpr_drake as cd

    module = _load("swap_blocks")
    paper = cd.load_scenario()
    for change in filter(None, module.VARIANTS.values()):
        s = cd.load_scenario(overrides=[change])
        assert s.tension.bound_margin == 15.0 and s.wind == paper.wind
        assert s.trajectory == paper.trajectory
        assert s.simulator_config.accuracy == paper.simulator_config.accuracy == 2e-4
        changed = [name for name in ("controller", "tension")
                   if getattr(s, name) != getattr(paper, name)]
        assert len(changed) == 1, change


def test_another_rig_has_twelve_wires_and_six_redundant_directions():
    rig, analysis = _load("another_rig").main()
    assert rig.num_wires == 12
    assert analysis.null_basis.shape == (12, 6)
    assert analysis.rank == 6
    assert all(res.feasible for res in analysis.tensions.values())


def test_wind_tunnel_pitch_example_is_the_run_command(tmp_path):
    import subprocess
    import sys

    out = subprocess.run([sys.executable, os.path.join(EXAMPLES, "wind_tunnel_pitch.py"),
                          "--output", str(tmp_path / "r"), "--quick", "--duration", "0.05"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "| Quantity | Paper, stiffness | Ours, stiffness |" in out.stdout
    assert (tmp_path / "r" / "summary.json").exists()


def test_the_balance_example_measures_the_load_from_the_start_with_the_accelerometer(capsys):
    """Ideal sensors over the first 0.6 s: with the accelerometer's acceleration the estimate
    holds from t = 0; with the desired one it misses the wind the tensions do not carry yet
    (more than the whole span of the true force over so short a run)."""
    rows = _load("balance").main(["--duration", "0.6", "--ideal"])
    assert set(rows) == {"fk_accelerometer", "fk", "fk_filtered", "desired"}
    assert rows["fk_accelerometer"][0] < 0.01                  # % of the span, from 0 s
    assert rows["fk"][0] > 50 and rows["desired"][0] > 50
    assert rows["fk_accelerometer"][2] < 1e-3 < rows["fk"][2]  # RMS [N]
    out = capsys.readouterr().out
    assert "FK pose, accelerometer A" in out and "run health: ok" in out
