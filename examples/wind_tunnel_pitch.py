"""The paper's Section 6 experiment (Liu, Qiu & Duan 2011), side by side with the paper.

Simulates the 4-s pitch manoeuvre beta_d(t) = pi/30 - (pi/45) t at the home position in
a 30 m/s wind, with the stiffness LP and with the minimum-tension criterion (and the
paper's Steps 1-4 as a check of the LP), prints the comparison table and writes the
table (Markdown, JSON), the logs and the figures into the results folder. The same as
``cdpr-drake run`` / ``make run``.

    python examples/wind_tunnel_pitch.py [--output results] [--quick] [--duration 4]
                                         [--update-readme README.md]
"""

import sys

from cdpr_drake.cli import main

if __name__ == "__main__":
    # The same command line as `cdpr-drake run` (--output, --quick, --duration, --update-readme).
    sys.exit(main(["run"] + sys.argv[1:]))
