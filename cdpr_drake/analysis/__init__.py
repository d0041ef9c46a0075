"""Analysis of a rig and of the closed loop.

* :mod:`~cdpr_drake.analysis.pose` -- a rig at one pose: geometry, null space, stiffness,
  tensions (:func:`pose_analysis`, ``cdpr-drake analyze``).
* :mod:`~cdpr_drake.analysis.linearization` -- the continuous closed loop linearised at rest:
  A, B, C, D, eigenvalues, modes, static stiffness (:func:`linearize_closed_loop`), and
  Drake's ``Linearize`` with its aborts turned into errors (:func:`linearize`).
"""

from cdpr_drake.analysis.pose import PoseAnalysis, format_pose_analysis, pose_analysis
from cdpr_drake.analysis.linearization import (
    LinearizedLoop, Mode, linearize, linearize_closed_loop, rest_pose)

__all__ = ["PoseAnalysis", "pose_analysis", "format_pose_analysis",
           "LinearizedLoop", "Mode", "linearize_closed_loop", "linearize", "rest_pose"]
