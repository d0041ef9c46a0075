"""``cdpr-drake simulate``: run one scenario and save its logs.

Prints the run-health verdict (:mod:`cdpr_drake.health`, also in ``health.json``) and exits
with status 3 when it is ``fail`` (the logs are kept), 0 otherwise."""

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
    results = simulate(scenario, progress=ProgressBar(scenario.name), output=args.output)
    print(f"logs written to {os.path.abspath(args.output)}")
    print(results.health.format())
    return EXIT_FAIL if results.health.verdict == "fail" else 0


#: Exit status of a run whose health verdict is "fail".
EXIT_FAIL = 3


def _on_error(args, error):
    if getattr(error, "partial", None) is not None:
        print(f"logs up to the failure written to {os.path.abspath(args.output)}",
              file=sys.stderr)
        health = getattr(error.partial, "health", None)
        if health is not None:
            print(health.format(), file=sys.stderr)
