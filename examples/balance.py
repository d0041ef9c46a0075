"""The suspension as a wind-tunnel balance: the aerodynamic load measured from the wires.

Flies the paper's manoeuvre with the balance in the loop: strain gauges on the wires, the motor
encoders and an accelerometer on the model, the load estimated at the forward-kinematics pose
with the accelerometer's acceleration (docs/model.md §14). Then replays the same logs offline
with other estimates and prints each one's force error against the wind block's true load, from
the start of the run and after the wire mode has settled (0.5 s): at the start the wind meets a
body pre-tensioned without it, the tensions do not carry it yet, and only a measured
acceleration sees the load the body's inertia carries.

    python examples/balance.py [--duration 4] [--ideal] [--plot lift.png]
"""

import argparse

import numpy as np

import cdpr_drake as cd
from cdpr_drake.systems.load_estimator import DesiredPose, ForwardKinematicsPose
from cdpr_drake.systems.sensors import IdealAccelerometer, IdealEncoder, IdealTensionSensor
from cdpr_drake.studies.balance_replay import replay_balance

#: The estimates compared, by the acceleration they take: name -> (label, config).
ESTIMATORS = {
    "fk_accelerometer": ("FK pose, accelerometer A",
                         ForwardKinematicsPose(acceleration="accelerometer")),
    "fk": ("FK pose, desired A", ForwardKinematicsPose()),
    "fk_filtered": ("FK pose, filtered-difference A",
                    ForwardKinematicsPose(acceleration="filtered_difference")),
    "desired": ("desired pose and A", DesiredPose()),
}
SETTLED = 0.5


def main(argv=None) -> dict:
    """Print the table; returns {estimate name: (max % from the start, max % after 0.5 s,
    RMS N)}, the maxima in % of the true force's span over the run."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=4.0, help="[s] (default 4)")
    parser.add_argument("--ideal", action="store_true", help="exact sensors")
    parser.add_argument("--plot", metavar="PNG", help="estimated and true lift")
    args = parser.parse_args(argv)

    scenario = cd.load_scenario(overrides=[
        f"duration={args.duration}", "balance.enabled=true",
        "balance.estimator=!ForwardKinematicsPose {acceleration: accelerometer}"])
    if args.ideal:
        scenario.balance.tension_sensor = IdealTensionSensor()
        scenario.balance.encoder = IdealEncoder()
        scenario.balance.accelerometer = IdealAccelerometer()
    results = cd.simulate(scenario)
    print(f"run health: {results.health.summary()}")

    replay = replay_balance(results, {"balance": scenario.balance},
                            {name: config for name, (_, config) in ESTIMATORS.items()})
    truth = results["aero_wrench"][:-1]
    span = float(np.max(truth[:, :3].max(0) - truth[:, :3].min(0)))
    settled = replay.time >= min(SETTLED, 0.5 * args.duration)
    print(f"true force: span {span:.1f} N over the run; force error of each estimate:")
    print(f"{'estimate':32s} {'max from 0 s':>13s} {'max after':>10s} {'RMS':>9s}")
    rows = {}
    for name, wrench in replay.wrench["balance"].items():
        error = np.linalg.norm(wrench[:, :3] - truth[:, :3], axis=1)
        rows[name] = (100 * error.max() / span, 100 * error[settled].max() / span,
                      float(np.sqrt(np.mean(error ** 2))))
        print(f"{ESTIMATORS[name][0]:32s} {rows[name][0]:11.3g} % {rows[name][1]:8.3g} % "
              f"{rows[name][2]:7.3g} N")
    # The closed loop's own estimate is the first of these, bit for bit.
    assert np.array_equal(results["estimated_aero_wrench"][1:],
                          replay.wrench["balance"]["fk_accelerometer"])

    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(8, 4))
        ax.plot(replay.time, truth[:, 2], "k", lw=2, label="true lift (wind block)")
        for name, color in (("fk", "tab:orange"), ("fk_accelerometer", "tab:blue")):
            ax.plot(replay.time, replay.wrench["balance"][name][:, 2], lw=0.8, color=color,
                    label=ESTIMATORS[name][0])
        ax.set_xlabel("t [s]")
        ax.set_ylabel("F_z [N]")
        ax.legend()
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}")
    return rows


if __name__ == "__main__":
    main()
