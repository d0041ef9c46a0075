"""``cdpr-drake simulate``: run one scenario, save its logs and its 3-D replay, print a summary.

Prints the run-health verdict (:mod:`cdpr_drake.sim.health`, also in ``health.json``). Exit status:
0 when the verdict is ok or warn; 3 when it is fail (a run stopped early, by ``--max-wall`` or
because the body left the rig, is a fail too; the logs are kept); 128 + the signal number when
SIGINT or SIGTERM stopped it (the logs up to then are kept, marked incomplete; after the
run, while replay.html is written, the logs are whole but neither it nor COMPLETE is
written); 2 for an error.
"""

import math
import os
import sys

from cdpr_drake.cli.common import ProgressBar, add_scenario_arguments, scenario_of

#: Exit status of a run whose health verdict is "fail" (an early stop included).
EXIT_FAIL = 3


def _seconds(text):
    import argparse

    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive number of seconds")
    return value


def add_parser(sub):
    p = sub.add_parser("simulate", help="simulate one scenario and save its logs")
    add_scenario_arguments(p)
    p.add_argument("--output", default="results/simulation",
                   help="the run folder (created; refused when it holds a previous run)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace a previous run in --output whole")
    p.add_argument("--max-wall", type=_seconds, default=None, metavar="SECONDS",
                   help="stop the run cleanly after this much wall-clock time")
    p.add_argument("--quiet", action="store_true",
                   help="print no summary (errors only)")
    p.add_argument("--meshcat", action="store_true",
                   help="show the run live in Meshcat (prints the URL; runs at real time unless "
                        "simulator_config.target_realtime_rate is set)")
    p.set_defaults(func=run, on_error=_on_error)


def run(args):
    from cdpr_drake.sim.simulate import SimulationInterrupted, simulate

    scenario = scenario_of(args)
    rig = scenario.load_rig()
    folder = os.path.abspath(args.output)
    callbacks, meshcat = (), None
    if args.meshcat:
        callbacks, meshcat = _live_view(scenario)
    progress = None if args.quiet else ProgressBar(scenario.name)
    from cdpr_drake.view.replay import write_replay

    def replay(results, path):
        write_replay(results, path, rig)

    try:
        # simulate() checks and claims the folder before the run, writes scenario.yaml then,
        # the logs during and after it, then the replay, and the completion marker last.
        results = simulate(scenario, rig=rig, progress=progress, output=args.output,
                           callbacks=callbacks, overwrite=args.overwrite,
                           max_wall=args.max_wall, extra_files=[replay])
    except SimulationInterrupted as e:
        if progress is not None:
            progress.end_line()
        if e.partial is not None and e.partial.stats["interrupted"].get("after_the_run"):
            print(f"cdpr-drake simulate: {e.partial.stats['interrupted']['signal']} while "
                  f"writing replay.html, after the run's end: its logs are whole and kept in "
                  f"{folder}; replay.html and COMPLETE are not written (`cdpr-drake replay "
                  f"{folder}` writes the replay)", file=sys.stderr)
        else:
            print(f"cdpr-drake simulate: {e}; logs written to {folder}", file=sys.stderr)
        return 128 + int(e.signum)
    stopped = results.stats.get("stopped")
    if stopped is not None:
        if progress is not None:
            progress.end_line()
        print(f"cdpr-drake simulate: stopped at t = {stopped['time']:.3f} s: "
              f"{stopped['reason']}; logs (complete: false) written to {folder}",
              file=sys.stderr)
    replay = os.path.join(folder, "replay.html")
    if not args.quiet:
        from cdpr_drake.studies.report import format_run_summary

        print(f"{scenario.name}: " + format_run_summary(results, rig, with_health=False))
        print(f"logs written to {folder}")
        print(f"3-D replay: {os.path.abspath(replay)} (open it in a browser)")
        print(results.health.format())
    if meshcat is not None:
        _replay_live(meshcat, scenario, rig, results, quiet=args.quiet)
    return EXIT_FAIL if results.health.verdict == "fail" else 0


def _live_view(scenario):
    from pydrake.geometry import Meshcat

    from cdpr_drake.view.replay import meshcat_callback

    meshcat = Meshcat()
    print(f"Meshcat: open {meshcat.web_url()} to watch the run", flush=True)
    if scenario.simulator_config.target_realtime_rate <= 0:
        scenario.simulator_config.target_realtime_rate = 1.0
    return [meshcat_callback(meshcat, scenario.wind)], meshcat


def _replay_live(meshcat, scenario, rig, results, quiet):
    """After the run, the live viewer plays the recording of it; wait for Enter on a
    terminal, so that the viewer stays up."""
    from cdpr_drake.view.replay import RigScene, record_replay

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
