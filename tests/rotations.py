"""A rotation helper of the tests, computed by Drake (an independent route to the library's
own :func:`cdpr_drake.model.formulas.rotation_exp`)."""

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RotationMatrix


def exp_so3(w) -> np.ndarray:
    """exp([w]x) (3, 3) for a rotation vector w [rad], by Drake's AngleAxis."""
    w = np.asarray(w, float)
    angle = float(np.linalg.norm(w))
    if angle == 0.0:
        return np.eye(3)
    return RotationMatrix(AngleAxis(angle, w / angle)).matrix()
