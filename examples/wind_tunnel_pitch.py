"""The paper's Section 6 experiment (Liu, Qiu & Duan 2011), side by side with the paper.

Simulates the 4-s pitch manoeuvre beta_d(t) = pi/30 - (pi/45) t at the home position in
a 30 m/s wind, with the stiffness LP and with the minimum-tension criterion (and the
paper's Steps 1-4 as a check of the LP), prints the comparison table and writes the
table (Markdown, JSON), the logs and the figures into the results folder. The same as
``cdpr-drake run`` / ``make run``.

    python examples/wind_tunnel_pitch.py [--output results] [--quick] [--duration 4]
                                         [--update-readme README.md]
"""

import argparse
import sys

from cdpr_drake.cli import ProgressBar
from cdpr_drake.experiment import run_paper_experiment
from cdpr_drake.report import update_readme


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--output", default="results", help="results folder (default: results)")
    parser.add_argument("--quick", action="store_true", help="skip the sensitivity study")
    parser.add_argument("--duration", type=float, default=None,
                        help="override the manoeuvre duration [s] (default: the paper's 4 s)")
    parser.add_argument("--update-readme", metavar="README", default=None,
                        help="refresh the results table between the README's markers")
    args = parser.parse_args(argv)
    summary = run_paper_experiment(args.output, quick=args.quick, progress_factory=ProgressBar,
                                   duration=args.duration)
    if args.update_readme:
        changed = update_readme(args.update_readme, summary)
        print(f"{args.update_readme}: results table {'updated' if changed else 'unchanged'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
