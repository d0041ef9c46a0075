"""Analysis of a rig and of the closed loop.

* :mod:`~cdpr_drake.studies.analysis.pose` -- a rig at one pose: geometry, null space, stiffness,
  tensions (:func:`pose_analysis`, ``cdpr-drake analyze``).
* :mod:`~cdpr_drake.studies.analysis.linearization` -- the continuous closed loop linearised at rest:
  A, B, C, D, eigenvalues, modes, static stiffness (:func:`linearize_closed_loop`), and
  Drake's ``Linearize`` with its aborts turned into errors (:func:`linearize`).
* :mod:`~cdpr_drake.studies.analysis.servo` -- the loop with the servo sampled: spectral radius
  against the servo rate, the stable (kp, kd) region (:func:`servo_spectral_radius`).
* :mod:`~cdpr_drake.studies.analysis.maps` -- wrench-feasible workspace and stiffness over pose
  grids (:func:`stiffness_map`, ``cdpr-drake map``).
"""

from cdpr_drake.studies.analysis.pose import PoseAnalysis, format_pose_analysis, pose_analysis
from cdpr_drake.studies.analysis.linearization import (
    LinearizedLoop, Mode, linearize, linearize_closed_loop, rest_pose)
from cdpr_drake.studies.analysis.servo import gain_map, servo_rate_sweep, servo_spectral_radius
from cdpr_drake.studies.analysis.maps import stiffness_map, xz_slice, z_pitch_slice

__all__ = ["PoseAnalysis", "pose_analysis", "format_pose_analysis",
           "LinearizedLoop", "Mode", "linearize_closed_loop", "linearize", "rest_pose",
           "servo_spectral_radius", "servo_rate_sweep", "gain_map",
           "stiffness_map", "xz_slice", "z_pitch_slice"]
