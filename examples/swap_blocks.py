"""Swap blocks by YAML tag: every tension criterion and both controllers through one builder.

    python examples/swap_blocks.py [--duration 1.0]

Each variant is the paper's Section 6 scenario (``load_scenario()``, the shipped
paper_section6.yaml) with one override layered on top, as ``cdpr-drake simulate --set`` does;
everything else (the 15 N bound margin, the gains, the wind) stays the paper's. The table shows
what the change does to tracking and tensions.
"""

import argparse

import numpy as np

import cdpr_drake as cd

VARIANTS = {
    "stiffness LP + PD feed-forward": None,
    "min tension + PD feed-forward": "tension.criterion=!MinTensionCriterion {}",
    "paper Steps 1-4 + PD feed-forward": "tension.criterion=!PaperCriterion {}",
    "stiffness LP + PD only": "controller=!PdConfig {}",
    "stiffness LP + 1 kHz sampled servo": "controller.servo_period=0.001",
}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--duration", type=float, default=1.0, help="simulated time [s]")
    args = parser.parse_args(argv)
    print(f"{'variant':<38} {'pitch err max [rad]':>20} {'|dz| max [m]':>14} {'T range [N]':>18}")
    rows = {}
    for label, change in VARIANTS.items():
        overrides = [f"duration={args.duration}"] + ([change] if change else [])
        r = cd.simulate(cd.load_scenario(overrides=overrides))
        pitch_err = np.max(np.abs(r.column("aircraft_rpy", "pitch") - r.column("desired_rpy", "pitch")))
        dz = np.max(np.abs(r.column("aircraft_state", "z") - r.column("desired_motion", "z")))
        T = r["wire_tension"]
        rows[label] = (pitch_err, dz, T.min(), T.max())
        print(f"{label:<38} {pitch_err:20.3e} {dz:14.3e} {T.min():8.1f} - {T.max():7.1f}")
    return rows


if __name__ == "__main__":
    main()
