"""The ``cdpr-drake`` command: one module per subcommand in this package.

    cdpr-drake run [--output results] [--quick] [--update-readme README.md]
                   [--scenario SCENARIO] [--set key.path=value ...]
                                                  the paper's Section 6 experiment, both criteria
    cdpr-drake bench [--output results/bench] [--quick]   the performance benchmark
    cdpr-drake analyze [--rig FILE]               home-pose analysis of a rig
    cdpr-drake simulate [SCENARIO] [--set key.path=value ...] [--output DIR] [--overwrite]
                        [--max-wall SECONDS]
    cdpr-drake scenario [SCENARIO] [--set key.path=value ...]   print the layered scenario
    cdpr-drake diagrams [--output diagrams]       write the block diagrams (.dot, .svg)
    cdpr-drake plot RUN_DIR ... --output DIR      the figures of saved runs
    cdpr-drake replay RUN_DIR [--output HTML] [--screenshot PNG]   the 3-D replay of a run
    cdpr-drake linearize [SCENARIO] [--pose X Y Z ROLL PITCH YAW]  the closed loop, linearised
    cdpr-drake map [SCENARIO|RIG] [--x MIN MAX] [--z MIN MAX] ...  stiffness/feasibility maps
    cdpr-drake faults [SCENARIO] [--output DIR]   survivability: each wire broken in turn
    cdpr-drake sweep SWEEP.yaml --output DIR [--workers N | --scheduler ADDRESS]
                                                  many runs on Dask, a table row per run
    cdpr-drake tunnel-test TEST.yaml|NAME [--output DIR]   a polar or forced oscillation

SCENARIO is a scenario YAML file or the name of a shipped one (default: paper_section6); its
``plugins`` are imported before it is read. Each ``--set`` overrides one field on top, with a
YAML value: ``--set wind.airspeed=20 --set 'controller.kp=[1,1,1,1,1,1,1,1]'``.

A subcommand is a module of this package with ``add_parser(subparsers)`` (which sets the
parser's ``func``); :data:`COMMANDS` lists them in the order ``--help`` shows.
"""

import argparse
import importlib
import signal
import sys

from cdpr_drake.cli.common import ProgressBar, route_stop_signals, stop_signals_deferred

__all__ = ["main", "ProgressBar", "COMMANDS", "DESCRIPTION", "version_text"]

#: What ``cdpr-drake --help`` opens with: what the tool does for its user.
DESCRIPTION = (
    "Simulate and analyse the 6-DOF, 8-wire wind-tunnel suspension of Liu, Qiu and Duan "
    "(2011), a redundantly actuated cable-driven parallel robot, on Drake: run the paper's "
    "experiment and compare its tension criteria, simulate your own scenarios and replay them "
    "in 3-D, draw their block diagrams, linearise the closed loop, map the workspace and its "
    "stiffness, break wires, and sweep parameters on Dask.")

EPILOG = (
    "SCENARIO is a scenario YAML file or the name of a shipped one (default: paper_section6); "
    "--set key.path=value overrides one field with a YAML value. `cdpr-drake COMMAND --help` "
    "describes each command.")


def version_text() -> str:
    """``cdpr-drake X (drake Y, Python Z)``: this package's version and the versions it runs
    on (Drake's from its installed metadata, so that pydrake is not imported for it)."""
    import platform
    from importlib import metadata

    from cdpr_drake import __version__

    try:
        drake = metadata.version("drake")
    except metadata.PackageNotFoundError:
        drake = "not installed"
    return f"cdpr-drake {__version__} (drake {drake}, Python {platform.python_version()})"


#: Subcommand modules of this package, in the order ``--help`` lists them.
COMMANDS = ("run", "bench", "analyze", "simulate", "scenario", "diagrams", "plot", "replay",
            "linearize", "map", "faults", "sweep", "tunnel_test")


def main(argv=None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``, as the program: then SIGINT
    and SIGTERM are routed so that no library can swallow them, see
    :func:`~cdpr_drake.cli.common.route_stop_signals`). Returns the exit status."""
    if argv is None:
        route_stop_signals()
    try:
        return _main(argv)
    except KeyboardInterrupt:  # before a subcommand ran: while Python imports the libraries
        print("cdpr-drake: interrupted (SIGINT)", file=sys.stderr)
        return 130
    except SystemExit as e:
        if e.code == 128 + signal.SIGTERM:
            print("cdpr-drake: terminated (SIGTERM)", file=sys.stderr)
        raise


def _main(argv) -> int:
    with stop_signals_deferred():
        import pydrake  # noqa: F401 -- its C++ initialisation must not see a KeyboardInterrupt
    parser = argparse.ArgumentParser(prog="cdpr-drake", description=DESCRIPTION, epilog=EPILOG)
    parser.add_argument("--version", action="version", version=version_text())
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMANDS:
        importlib.import_module(f"cdpr_drake.cli.{name}").add_parser(sub)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print(f"cdpr-drake {args.command}: interrupted (SIGINT)", file=sys.stderr)
        return 130
    except SystemExit as e:  # SIGTERM outside a run (route_stop_signals)
        if e.code == 128 + signal.SIGTERM:
            print(f"cdpr-drake {args.command}: terminated (SIGTERM)", file=sys.stderr)
            return e.code
        raise
    except (ValueError, OSError, RuntimeError) as e:
        # SimulationError is a RuntimeError; its logs up to the failure are in e.partial.
        print(f"cdpr-drake {args.command}: {e}", file=sys.stderr)
        handler = getattr(args, "on_error", None)
        if handler is not None:
            handler(args, e)
        return 2


if __name__ == "__main__":
    sys.exit(main())
