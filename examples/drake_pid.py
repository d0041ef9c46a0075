"""Drake's own PidController in the controller slot, through the slot's adapter.

    python examples/drake_pid.py [--duration 0.3]

``pydrake.systems.controllers.PidController`` reads ``estimated_state`` and ``desired_state``
and outputs ``control``; the controller slot's contract names its ports ``drive_state``,
``joint_reference`` and ``torque``. :func:`cdpr_drake.systems.controller_adapter.adapt_state_feedback`
renames them and adds the paper's feed-forward A theta_ddot_d + C theta_dot_d + r T_d, so a
Drake PID with ki = 0 and the paper's gains is the paper's servo (Eq. 17), and ki > 0 adds the
integral term. The file registers ``DrakePidConfig`` when it is imported: a scenario lists it
under ``plugins:`` and selects it with ``controller: !DrakePidConfig {ki: 100}``, or

    cdpr-drake simulate paper_section6 --set 'plugins=[examples/drake_pid.py]' \\
        --set 'controller=!DrakePidConfig {ki: 100}' --output DIR
"""

import argparse
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.controllers import PidController

import cdpr_drake as cd
from cdpr_drake.systems.controller import PAPER_KD, PAPER_KP
from cdpr_drake.systems.controller_adapter import adapt_state_feedback


@dataclass
class DrakePidConfig:
    """Drake's PidController per drive: kp [N m/rad], kd [N m s/rad], ki [N m/(rad s)] on
    every drive; ``feedforward`` adds Eq. 17's feed-forward."""

    kp: list[float] = field(default_factory=lambda: list(PAPER_KP))
    kd: list[float] = field(default_factory=lambda: list(PAPER_KD))
    ki: float = 0.0
    feedforward: bool = True


@cd.register_block("controller", DrakePidConfig)
def build_drake_pid(config: DrakePidConfig, rig):
    m = rig.num_wires
    pid = PidController(kp=np.asarray(config.kp, float), ki=np.full(m, float(config.ki)),
                        kd=np.asarray(config.kd, float))
    return adapt_state_feedback(rig, pid, feedforward=config.feedforward)


def _late_drive_error(results) -> float:
    late = results.time >= results.time[-1] / 2
    m = results["torque_command"].shape[1]
    error = results["drive_state"][:, :m] - results["joint_reference"][:, :m]
    return float(np.abs(error[late]).max())


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--duration", type=float, default=0.3, help="simulated time [s]")
    args = parser.parse_args(argv)
    rows = {}
    print(f"{'controller':<40} {'late drive error [rad]':>24}")
    for label, controller in (("the paper's PD + feed-forward", cd.load_scenario().controller),
                              ("Drake PidController, ki = 0", DrakePidConfig()),
                              ("Drake PidController, ki = 100", DrakePidConfig(ki=100.0))):
        scenario = cd.load_scenario(overrides=[f"duration={args.duration}"])
        scenario.controller = controller
        rows[label] = _late_drive_error(cd.simulate(scenario))
        print(f"{label:<40} {rows[label]:24.3e}")
    return rows


if __name__ == "__main__":
    main()
