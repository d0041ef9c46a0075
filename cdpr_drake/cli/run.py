"""``cdpr-drake run``: the paper's Section 6 experiment (what ``make run`` calls).

Exit status as ``cdpr-drake simulate``: 3 when any run's health verdict is fail (the report
then withholds the comparisons, saying why), else 0; 2 for an error; 130 on SIGINT and 143 on
SIGTERM, with one line: the run they interrupt is saved without ``COMPLETE``, and the results
folder keeps ``INCOMPLETE``. A previous run's files in the folder are moved aside into
``<output>.previous-<timestamp>`` (``--overwrite`` deletes them instead).
"""

import os
import signal
import sys

from cdpr_drake.cli.common import ProgressBar, add_scenario_arguments, scenario_of
from cdpr_drake.cli.simulate import EXIT_FAIL


def add_parser(sub):
    p = sub.add_parser("run", help="the paper's Section 6 experiment, both tension criteria")
    add_scenario_arguments(p, positional=False)
    p.add_argument("--output", default="results", help="results folder (default: results)")
    p.add_argument("--quick", action="store_true", help="skip the sensitivity study")
    p.add_argument("--duration", type=float, default=None,
                   help="override the manoeuvre's duration [s] (default: the paper's 4 s)")
    p.add_argument("--update-readme", metavar="README", default=None,
                   help="refresh the results table between the README's markers")
    p.add_argument("--overwrite", action="store_true",
                   help="delete a previous run's files in the folder (default: move them "
                        "into OUTPUT.previous-TIMESTAMP)")
    p.set_defaults(func=run)


def run(args):
    from cdpr_drake.studies.experiment import run_paper_experiment
    from cdpr_drake.studies.metrics import failed_runs
    from cdpr_drake.studies.report import CRITERION_LABELS

    from cdpr_drake.sim.simulate import SimulationInterrupted

    scenario = scenario_of(args) if args.scenario is not None or args.set else None
    try:
        summary = run_paper_experiment(args.output, quick=args.quick,
                                       progress_factory=ProgressBar, scenario=scenario,
                                       duration=args.duration, readme=args.update_readme,
                                       overwrite=args.overwrite)
    except SimulationInterrupted as e:
        if sys.stderr.isatty():
            sys.stderr.write("\n")  # after the progress bar it cut short
        print(f"cdpr-drake run: {e}; the results folder {os.path.abspath(args.output)} is "
              f"marked INCOMPLETE", file=sys.stderr)
        return 128 + int(e.signum)
    except KeyboardInterrupt:  # between runs: every finished run is whole, the folder is not
        print(f"cdpr-drake run: SIGINT between runs; the results folder "
              f"{os.path.abspath(args.output)} is marked INCOMPLETE", file=sys.stderr)
        return 128 + int(signal.SIGINT)
    except SystemExit as e:
        if e.code != 128 + signal.SIGTERM:
            raise
        print(f"cdpr-drake run: SIGTERM between runs; the results folder "
              f"{os.path.abspath(args.output)} is marked INCOMPLETE", file=sys.stderr)
        return e.code
    failed = failed_runs(summary)
    if failed:
        names = ", ".join(CRITERION_LABELS.get(k, k) for k in failed)
        print(f"cdpr-drake run: health verdict fail for {names}; the comparisons are withheld "
              f"(see summary.md)", file=sys.stderr)
        return EXIT_FAIL
    return 0
