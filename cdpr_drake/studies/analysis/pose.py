"""Static analysis of a rig at one pose: geometry, null space, stiffness, tensions.

``pose_analysis(rig)`` computes, at the home pose by default, what a designer
looks at first; ``format_pose_analysis`` prints it as plain text.
"""

from dataclasses import dataclass

import numpy as np

from cdpr_drake.model.dynamics import gravity_wrench
from cdpr_drake.model.kinematics import null_space_basis, wire_geometry
from cdpr_drake.model.stiffness import stiffness_matrix
from cdpr_drake.model.tension import (
    MinTensionCriterion, StiffnessCriterion, distribute_tensions)

__all__ = ["PoseAnalysis", "pose_analysis", "format_pose_analysis"]


@dataclass(frozen=True)
class PoseAnalysis:
    rig_name: str
    position: np.ndarray
    rpy: np.ndarray
    lengths: np.ndarray
    rank: int
    singular_values: np.ndarray
    null_basis: np.ndarray
    external_wrench: np.ndarray
    tensions: dict  # criterion label -> TensionResult
    stiffness: dict  # criterion label -> 6x6 K


def _default_criteria() -> dict:
    return {"stiffness": StiffnessCriterion(), "min_tension": MinTensionCriterion()}


def pose_analysis(rig, position=None, rpy=None, criteria=None):
    """Analyse ``rig`` at (position, rpy) (home by default) under its own weight, with the
    tensions of each criterion of ``criteria`` ({label: criterion config}; default the
    stiffness LP and the minimum tensions)."""
    from pydrake.math import RollPitchYaw

    p = rig.home_position if position is None else np.asarray(position, float)
    rpy = rig.home_rpy if rpy is None else np.asarray(rpy, float)
    R = RollPitchYaw(rpy).ToRotationMatrix().matrix()
    geo = wire_geometry(rig, p, R)
    sv = np.linalg.svd(geo.J, compute_uv=False)
    F = gravity_wrench(rig, R)
    tensions, stiffness = {}, {}
    for c, config in (_default_criteria() if criteria is None else criteria).items():
        res = distribute_tensions(rig, p, R, F, criterion=config)
        tensions[c] = res
        stiffness[c] = stiffness_matrix(rig, p, R, res.tensions)
    return PoseAnalysis(rig.name, p, rpy, geo.lengths, int(np.sum(sv > 1e-10 * sv[0])), sv,
                        null_space_basis(geo.J), F, tensions, stiffness)


def format_pose_analysis(a: PoseAnalysis, wire_names) -> str:
    lines = [f"Rig {a.rig_name!r} at p = {np.round(a.position, 4).tolist()} m, "
             f"rpy = {np.round(a.rpy, 4).tolist()} rad",
             f"  structure matrix J: rank {a.rank}, singular values "
             f"{np.array2string(a.singular_values, precision=4)}",
             f"  external wrench (weight about O'): {np.round(a.external_wrench, 4).tolist()}",
             "",
             "  wire   length [m]  " + "  ".join(f"N{j + 1:<7}" for j in range(a.null_basis.shape[1]))
             + "  " + "  ".join(f"T {c} [N]".ljust(18) for c in a.tensions)]
    for i, name in enumerate(wire_names):
        lines.append(f"  {name:<6} {a.lengths[i]:10.5f}  "
                     + "  ".join(f"{a.null_basis[i, j]:+8.4f}" for j in range(a.null_basis.shape[1]))
                     + "  " + "  ".join(f"{a.tensions[c].tensions[i]:18.3f}" for c in a.tensions))
    lines.append("")
    lines.append("  criterion      feasible  K_XX [N/m]   K_ZZ [N/m]   K_bb [N m/rad]  solver  "
                 "solve [us]")
    for c, res in a.tensions.items():
        K = a.stiffness[c]
        lines.append(f"  {c:<14} {str(bool(res.feasible)):<8} {K[0, 0]:11.1f}  {K[2, 2]:11.1f}  "
                     f"{K[4, 4]:13.1f}   {res.solver:<7} {res.solve_time * 1e6:9.1f}")
    return "\n".join(lines)
