"""Compiled float kernels of the hot paths (numba ``njit``), one per block calculation.

Each LeafSystem keeps its generic numpy code, which every scalar type (float, AutoDiffXd,
Expression) can run and which states the equations; its *float* instantiation calls the
kernel below instead. The kernels are the same formulas written out on scalars, so for the
m ~ 8 wires of a rig they cost ~0.3-1 us where numpy's per-call overhead on 3-vectors costs
10-20 us (measurements in :data:`cdpr_drake.bench.OPTIMISATION_LOG`). The tests check every
kernel against the generic path and against the independent routes of its block.

Conventions are those of the calling block (see its module docstring); all arrays are
float64, outputs are written into arrays the caller allocates. Kernels never raise (numba's
``error_model="numpy"``: a division by zero gives inf or NaN): where the input is physically
impossible they return a code, or NaN, that the calling block turns into its error.

Two modules: :mod:`~cdpr_drake.kernels.model` (rotations, wire geometry, the blocks) and
:mod:`~cdpr_drake.kernels.tension` (the tension distribution). Kernels that call one another
stay in one module, because numba's disk cache notices changes to a kernel's own file only.

Compiled on first use and cached on disk (``cache=True``: next to this file, or in numba's
user cache directory when that is not writable). ``NUMBA_DISABLE_JIT=1`` runs them as
plain Python for debugging.
"""

from cdpr_drake.kernels.model import (
    aero_wrench, drive_rates, held_joint_reference, rigid_body_rates, roll_pitch_yaw,
    rotation_matrix, saturation, servo_torque, wire_forces, wire_kinematics)
from cdpr_drake.kernels.tension import (
    all_finite, assemble_tensions, best_polygon_vertex, drive_tension_bounds, lambda_bounds,
    min_norm_tensions, null_space_residual, stiffness_coefficients, tracked_null_space)

#: Columns of the (m, 10) wire constants of :func:`wire_forces`:
#: attachment P_i in B (3) [m], pulley B_i in W (3) [m], EA [N], damping [N s/m],
#: r [m/rad], l0_ref [m].
WIRE_CONSTANT_COLUMNS = ("Px", "Py", "Pz", "Bx", "By", "Bz", "EA", "damping", "r", "l0_ref")

__all__ = [
    "WIRE_CONSTANT_COLUMNS",
    # model (rotations, wire geometry, the blocks)
    "rotation_matrix", "roll_pitch_yaw", "wire_kinematics",
    "wire_forces", "rigid_body_rates", "drive_rates", "saturation", "servo_torque",
    "held_joint_reference", "aero_wrench",
    # tension
    "min_norm_tensions", "stiffness_coefficients", "tracked_null_space", "lambda_bounds",
    "null_space_residual", "assemble_tensions", "all_finite", "drive_tension_bounds",
    "best_polygon_vertex",
]
