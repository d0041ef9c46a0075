"""A controller from the user's own file, selected by a YAML tag: a PID against the paper's PD.

    python examples/custom_controller.py [--duration 1.0]

``my_pid.py`` (beside this script, outside the package) defines ``MyPidConfig`` and registers
it with ``@cdpr_drake.register_block("controller", MyPidConfig)``; ``custom_controller.yaml``
lists the file under ``plugins:`` and selects the block with ``controller: !MyPidConfig``.
The same file runs from the command line:

    cdpr-drake simulate examples/custom_controller.yaml --set controller.ki=300 --output DIR

The integral term removes most of the drive-angle error that the wind (not in the Eq. 17/19
feed-forward) leaves to the PD servo; the table compares the second half of the run.
"""

import argparse
import os

import numpy as np

import cdpr_drake as cd

SCENARIO = os.path.join(os.path.dirname(os.path.abspath(__file__)), "custom_controller.yaml")


def _errors(r):
    late = r.time >= r.time[-1] / 2
    drive = np.abs(r["drive_state"][:, :8] - r["joint_reference"][:, :8])[late].max()
    pitch = np.abs(r.column("aircraft_rpy", "pitch") - r.column("desired_rpy", "pitch"))[late]
    return drive, pitch.max()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--duration", type=float, default=1.0, help="simulated time [s]")
    args = parser.parse_args(argv)
    pid = cd.load_scenario(SCENARIO, overrides=[f"duration={args.duration}"])
    pd = cd.load_scenario(SCENARIO, overrides=[f"duration={args.duration}",
                                               "controller=!PdFeedforwardConfig {}"])
    rows = {}
    print(f"{'controller':<36} {'drive error [rad]':>18} {'pitch error [rad]':>18}")
    for label, scenario in ((f"PID (my_pid.py, ki = {pid.controller.ki:g})", pid),
                            ("PD + feed-forward (the paper's)", pd)):
        rows[type(scenario.controller).__name__] = _errors(cd.simulate(scenario))
        drive, pitch = rows[type(scenario.controller).__name__]
        print(f"{label:<36} {drive:18.3e} {pitch:18.3e}")
    return rows


if __name__ == "__main__":
    main()
