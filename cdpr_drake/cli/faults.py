"""``cdpr-drake faults``: the survivability table, one wire lost at a time."""

import os

from cdpr_drake.cli.common import ProgressBar, add_scenario_arguments, scenario_of


def add_parser(sub):
    p = sub.add_parser("faults", help="survivability: each wire broken in turn, with and "
                                      "without the fault-aware optimiser")
    add_scenario_arguments(p)
    p.add_argument("--output", default="results/faults", help="folder for the table, the "
                   "JSON, the figure and the logs (default: results/faults)")
    p.add_argument("--wires", default=None, metavar="W1,W2",
                   help="comma-separated wires to break (default: every wire)")
    p.add_argument("--break-time", type=float, default=None,
                   help="time of the break [s] (default: 0.5)")
    p.add_argument("--duration", type=float, default=None,
                   help="duration of each run [s] (default: 1.5)")
    p.add_argument("--update", action="append", default=[], metavar="FILE",
                   help="refresh the table between the survivability markers of FILE "
                        "(README.md, docs/model.md); repeatable")
    p.set_defaults(func=run)


def run(args):
    from cdpr_drake.studies import report
    from cdpr_drake.studies.survivability import (
        DEFAULT_BREAK_TIME, DEFAULT_DURATION, SURVIVABILITY_END, SURVIVABILITY_START,
        render_survivability_section, run_survivability)

    wires = None if args.wires is None else [w.strip() for w in args.wires.split(",") if w]
    summary = run_survivability(
        scenario_of(args), args.output, wires=wires,
        break_time=DEFAULT_BREAK_TIME if args.break_time is None else args.break_time,
        duration=DEFAULT_DURATION if args.duration is None else args.duration,
        progress_factory=ProgressBar)
    section = render_survivability_section(summary)
    print(section)
    for path in args.update:
        report.update_readme(path, section, SURVIVABILITY_START, SURVIVABILITY_END)
        print(f"updated the survivability table in {path}")
    print(f"survivability table, JSON, figure and logs written to "
          f"{os.path.abspath(args.output)} ({summary['wall_time']:.0f} s)")
    return 0
