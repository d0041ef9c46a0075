"""The cdpr-drake command line."""

import io
import os

import pytest

from cdpr_drake.cli import ProgressBar, main


def test_analyze_prints_the_home_pose_analysis(capsys):
    assert main(["analyze"]) == 0
    out = capsys.readouterr().out
    assert "rank 6" in out
    for name in ("w1", "w8", "stiffness", "min_tension"):
        assert name in out


def test_analyze_with_a_missing_rig_file_fails_cleanly(capsys):
    assert main(["analyze", "--rig", "/no/such/rig.yaml"]) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and "Traceback" not in err


def test_simulate_a_scenario_file(tmp_path, capsys):
    path = tmp_path / "short.yaml"
    path.write_text("name: short\nduration: 0.02\n")
    assert main(["simulate", str(path), "--output", str(tmp_path / "out")]) == 0
    assert os.path.exists(tmp_path / "out" / "logs.npz")


def test_run_whose_runs_fail_exits_3_and_withholds_the_balance_comparison(tmp_path, capsys):
    """A 200 m/s wind overloads the stiffness runs and slackens the minimum-tension run: every
    verdict is fail, so the exit status is 3 (as simulate) and no comparison or verdict on the
    balance is presented."""
    out = tmp_path / "storm"
    assert main(["run", "--quick", "--set", "wind.airspeed=200", "--duration", "1.2",
                 "--output", str(out)]) == 3
    captured = capsys.readouterr()
    assert "health verdict fail for stiffness LP, minimum tension" in captured.err
    for name in ("summary.md", "readme_balance_section.md"):
        text = (out / name).read_text()
        assert "balance comparison" in text and "is withheld" in text, name
        assert "improves the measured loads" not in text, name
        assert "Measured load vs true load" not in text, name
    assert "is withheld" in captured.out


def test_diagrams_without_svg(tmp_path):
    assert main(["diagrams", "--output", str(tmp_path), "--no-svg"]) == 0
    assert sorted(os.listdir(tmp_path)) == ["wind_tunnel_min_tension.dot",
                                            "wind_tunnel_pd_only.dot", "wind_tunnel_stiffness.dot"]


def test_progress_bar_draws_to_the_end():
    class Terminal(io.StringIO):
        def isatty(self):
            return True

    stream = Terminal()
    bar = ProgressBar("run", stream=stream, width=10)
    bar(0.5, 1.0)
    bar(1.0, 1.0)
    text = stream.getvalue()
    assert "#####....." in text and "##########" in text and text.endswith("\n")
    assert "100.0%" in text and text.startswith("\r")


def test_progress_bar_in_a_log_file_writes_one_line_per_quarter():
    stream = io.StringIO()
    bar = ProgressBar("run", stream=stream, width=8)
    for k in range(41):
        bar(k / 40, 1.0)
    lines = stream.getvalue().splitlines()
    assert len(lines) == 5 and lines[-1].count("#") == 8 and "\r" not in stream.getvalue()


def test_unknown_command_exits_with_usage():
    with pytest.raises(SystemExit) as info:
        main(["frobnicate"])
    assert info.value.code == 2


def test_every_subcommand_module_registers_its_parser():
    """Each module named in cli.COMMANDS adds the subcommand of its own name (underscores
    spelled as hyphens: tunnel_test adds tunnel-test), with a handler."""
    import argparse
    import importlib

    from cdpr_drake.cli import COMMANDS

    for name in COMMANDS:
        parser = argparse.ArgumentParser()
        sub = parser.add_subparsers(dest="command")
        importlib.import_module(f"cdpr_drake.cli.{name}").add_parser(sub)
        command = name.replace("_", "-")
        assert list(sub.choices) == [command]
        assert callable(sub.choices[command].get_default("func"))
    with pytest.raises(SystemExit):
        main(["no-such-command"])


def test_help_opens_with_what_the_tool_does_for_its_user(capsys):
    from cdpr_drake.cli import main

    with pytest.raises(SystemExit) as done:
        main(["--help"])
    assert done.value.code == 0
    text = capsys.readouterr().out
    first_paragraph = " ".join(text.split("\n\n")[1].split())
    assert first_paragraph.startswith("Simulate and analyse the 6-DOF, 8-wire wind-tunnel "
                                      "suspension of Liu, Qiu and Duan (2011)"), first_paragraph
    assert "one module per subcommand" not in text and "linearise the closed loop" in " ".join(
        text.split())


def test_version_names_the_package_version_of_pyproject_and_drake(capsys):
    import tomllib
    from importlib import metadata

    from cdpr_drake.cli import main

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(root, "pyproject.toml"), "rb") as f:
        version = tomllib.load(f)["project"]["version"]
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0
    assert capsys.readouterr().out.strip().startswith(
        f"cdpr-drake {version} (drake {metadata.version('drake')}, Python ")
