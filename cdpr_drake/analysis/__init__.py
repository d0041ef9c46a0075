"""Analysis of a rig and of the closed loop.

* :mod:`~cdpr_drake.analysis.pose` -- a rig at one pose: geometry, null space, stiffness,
  tensions (:func:`pose_analysis`, ``cdpr-drake analyze``).
"""

from cdpr_drake.analysis.pose import PoseAnalysis, format_pose_analysis, pose_analysis

__all__ = ["PoseAnalysis", "pose_analysis", "format_pose_analysis"]
