"""Load another rig file (here a 12-wire variant written on the fly) and analyse it.

    python examples/another_rig.py

The number of wires is whatever the file lists; everything else (kinematics,
stiffness, tension distribution, the Drake blocks) follows from it.
"""

import os
import tempfile

from cdpr_drake.model.rig import load_rig
from cdpr_drake.model.tension import MinTensionCriterion, StiffnessCriterion
from cdpr_drake.studies.analysis import format_pose_analysis, pose_analysis

RIG_12_WIRES = """
name: twelve_wire_cube
length_unit: mm
body: {mass: 2.0, com: [0, 0, 0], inertia: [[0.02, 0, 0], [0, 0.03, 0], [0, 0, 0.04]]}
home: {position: [0, 0, 500], rpy: [0, 0, 0]}
wire_defaults: {ea: 94247, t_min: 10, t_max: 1200}
drive_defaults: {motor_inertia: 7.52e-4, motor_viscosity: 1.88e-4, winch_radius: 40,
                 reducer_ratio: 4, torque_min: -15.8, torque_max: 15.8}
wires:
""" + "".join(
    f"  - {{name: c{i + 1}, pulley: [{bx}, {by}, {bz}], attachment: [{px}, {py}, 0]}}\n"
    for i, (bx, by, bz, px, py) in enumerate([
        (-600, -600, 0, -200, -100), (600, -600, 0, 200, -100), (600, 600, 0, 200, 100),
        (-600, 600, 0, -200, 100), (-600, -600, 1000, -200, -100), (600, -600, 1000, 200, -100),
        (600, 600, 1000, 200, 100), (-600, 600, 1000, -200, 100), (0, -800, 500, 0, -100),
        (0, 800, 500, 0, 100), (-800, 0, 500, -200, 0), (800, 0, 500, 200, 0)]))


def main():
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "twelve.yaml")
        with open(path, "w") as f:
            f.write(RIG_12_WIRES)
        rig = load_rig(path)
    analysis = pose_analysis(rig, criteria={"stiffness": StiffnessCriterion(),
                                            "min_tension": MinTensionCriterion()})
    print(format_pose_analysis(analysis, rig.wire_names))
    return rig, analysis


if __name__ == "__main__":
    main()
