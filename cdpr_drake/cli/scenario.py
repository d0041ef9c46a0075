"""``cdpr-drake scenario``: print a scenario with its layers applied, as YAML."""

import sys

from cdpr_drake.cli.common import add_scenario_arguments, scenario_of


def add_parser(sub):
    p = sub.add_parser("scenario", help="print a scenario with its layers applied, as YAML")
    add_scenario_arguments(p)
    p.set_defaults(func=run)


def run(args):
    from cdpr_drake.scenario.scenario import scenario_to_yaml

    sys.stdout.write(scenario_to_yaml(scenario_of(args)))
    return 0
