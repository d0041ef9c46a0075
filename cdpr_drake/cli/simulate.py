"""``cdpr-drake simulate``: run one scenario, save its logs and its 3-D replay, print a summary.

Prints the run-health verdict (:mod:`cdpr_drake.health`, also in ``health.json``) and exits
with status 3 when it is ``fail`` (the logs are kept), 0 otherwise."""

import os
import sys

from cdpr_drake.cli.common import ProgressBar, add_scenario_arguments, scenario_of


def add_parser(sub):
    p = sub.add_parser("simulate", help="simulate one scenario and save its logs")
    add_scenario_arguments(p)
    p.add_argument("--output", default="results/simulation")
    p.add_argument("--quiet", action="store_true",
                   help="print no summary (errors only)")
    p.add_argument("--meshcat", action="store_true",
                   help="show the run live in Meshcat (prints the URL; runs at real time unless "
                        "simulator_config.target_realtime_rate is set)")
    p.set_defaults(func=run, on_error=_on_error)


def run(args):
    from cdpr_drake.simulate import simulate

    scenario = scenario_of(args)
    rig = _rig(scenario)
    callbacks, meshcat = (), None
    if args.meshcat:
        callbacks, meshcat = _live_view(scenario)
    # simulate() writes scenario.yaml into the folder before the run, the logs after it
    # (and the logs up to a failure before raising).
    results = simulate(scenario, rig=rig, progress=None if args.quiet else ProgressBar(
        scenario.name), output=args.output, callbacks=callbacks)
    from cdpr_drake.visualization import write_replay

    replay = write_replay(results, args.output, rig)
    if not args.quiet:
        from cdpr_drake.report import format_run_summary

        print(f"{scenario.name}: " + format_run_summary(results, rig))
        print(f"logs written to {os.path.abspath(args.output)}")
        print(f"3-D replay: {os.path.abspath(replay)} (open it in a browser)")
        print(results.health.format())
    if meshcat is not None:
        _replay_live(meshcat, scenario, rig, results, quiet=args.quiet)
    return EXIT_FAIL if results.health.verdict == "fail" else 0


#: Exit status of a run whose health verdict is "fail".
EXIT_FAIL = 3


def _rig(scenario):
    from cdpr_drake.rig import load_rig

    return load_rig(scenario.rig) if scenario.rig else load_rig()


def _live_view(scenario):
    from pydrake.geometry import Meshcat

    from cdpr_drake.visualization import meshcat_callback

    meshcat = Meshcat()
    print(f"Meshcat: open {meshcat.web_url()} to watch the run", flush=True)
    if scenario.simulator_config.target_realtime_rate <= 0:
        scenario.simulator_config.target_realtime_rate = 1.0
    return [meshcat_callback(meshcat, scenario.wind)], meshcat


def _replay_live(meshcat, scenario, rig, results, quiet):
    """After the run, the live viewer plays the recording of it; wait for Enter on a
    terminal, so that the viewer stays up."""
    from cdpr_drake.visualization import RigScene, record_replay

    record_replay(RigScene(meshcat, rig, scenario.wind), results)
    if sys.stdin is not None and sys.stdin.isatty():
        if not quiet:
            print(f"Meshcat at {meshcat.web_url()} replays the run; press Enter to quit")
        try:
            input()
        except EOFError:
            pass


def _on_error(args, error):
    if getattr(error, "partial", None) is not None:
        print(f"logs up to the failure written to {os.path.abspath(args.output)}",
              file=sys.stderr)
        health = getattr(error.partial, "health", None)
        if health is not None:
            print(health.format(), file=sys.stderr)
