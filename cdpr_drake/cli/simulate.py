"""``cdpr-drake simulate``: run one scenario and save its logs."""

import os
import sys

from cdpr_drake.cli.common import ProgressBar, add_scenario_arguments, scenario_of


def add_parser(sub):
    p = sub.add_parser("simulate", help="simulate one scenario and save its logs")
    add_scenario_arguments(p)
    p.add_argument("--output", default="results/simulation")
    p.set_defaults(func=run, on_error=_on_error)


def run(args):
    from cdpr_drake.simulate import simulate

    scenario = scenario_of(args)
    # simulate() writes scenario.yaml into the folder before the run, the logs after it
    # (and the logs up to a failure before raising).
    simulate(scenario, progress=ProgressBar(scenario.name), output=args.output)
    print(f"logs written to {os.path.abspath(args.output)}")
    return 0


def _on_error(args, error):
    if getattr(error, "partial", None) is not None:
        print(f"logs up to the failure written to {os.path.abspath(args.output)}",
              file=sys.stderr)
