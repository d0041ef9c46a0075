"""cdpr_drake: redundantly actuated cable-driven parallel robots on Drake.

The public API (stable names)::

    import cdpr_drake as cd
    rig = cd.load_rig()
    geo = cd.wire_geometry(rig, p, R)
    K = cd.stiffness_matrix(rig, p, R, t)
    res = cd.distribute_tensions(rig, p, R, F, criterion="stiffness")
"""

from cdpr_drake.rig import Rig, RigError, load_rig
from cdpr_drake.kinematics import (
    WireGeometry,
    forward_kinematics,
    inverse_kinematics,
    null_space_basis,
    wire_geometry,
)
from cdpr_drake.stiffness import stiffness_matrix

__all__ = [
    "Rig",
    "RigError",
    "load_rig",
    "WireGeometry",
    "wire_geometry",
    "inverse_kinematics",
    "forward_kinematics",
    "null_space_basis",
    "stiffness_matrix",
]
__version__ = "0.1.0"
