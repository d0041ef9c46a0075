"""``cdpr-drake simulate``: run one scenario and save its logs."""

import math
import os
import sys

from cdpr_drake.cli.common import ProgressBar, add_scenario_arguments, scenario_of

#: Exit status of a run stopped early (the wall-clock limit, the body out of the rig).
EXIT_STOPPED = 3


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
    p.set_defaults(func=run, on_error=_on_error)


def run(args):
    from cdpr_drake.simulate import SimulationInterrupted, simulate

    scenario = scenario_of(args)
    folder = os.path.abspath(args.output)
    progress = ProgressBar(scenario.name)
    try:
        results = simulate(scenario, progress=progress, output=args.output,
                           overwrite=args.overwrite, max_wall=args.max_wall)
    except SimulationInterrupted as e:
        progress.end_line()
        print(f"cdpr-drake simulate: {e}; logs written to {folder}", file=sys.stderr)
        return 128 + int(e.signum)
    stopped = results.stats.get("stopped")
    if stopped is not None:
        progress.end_line()
        print(f"cdpr-drake simulate: stopped at t = {stopped['time']:.3f} s: "
              f"{stopped['reason']}; logs (complete: false) written to {folder}",
              file=sys.stderr)
        return EXIT_STOPPED
    print(f"logs written to {folder}")
    return 0


def _on_error(args, error):
    if getattr(error, "partial", None) is not None:
        print(f"logs up to the failure written to {os.path.abspath(args.output)}",
              file=sys.stderr)
