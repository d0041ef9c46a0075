"""Quantities along a run, computed from its logs: rotations, tracking errors, stiffness.

What the report's metrics and the figures of saved runs (:mod:`cdpr_drake.view.plots`) both read;
:mod:`cdpr_drake.studies.report` re-exports them.
"""

import math

import numpy as np

from cdpr_drake.model import formulas
from cdpr_drake.model.scalars import threads_for
from cdpr_drake.model.stiffness import taut_wire_stiffness_matrix

__all__ = ["rotation_matrices", "rotation_angles", "attitude_errors", "tracking_errors",
           "stiffness_series"]


def rotation_matrices(quaternions) -> np.ndarray:
    """(n, 3, 3) rotation matrices from (n, 4) quaternions [w, x, y, z] (normalised here;
    :func:`cdpr_drake.model.formulas.rotation_matrix` pose by pose)."""
    q = np.ascontiguousarray(quaternions, dtype=float)
    R = np.empty((len(q), 3, 3))
    with threads_for(len(q)):
        formulas.rotations_of_quaternions(q, R)
    return R


def rotation_angles(Ra, Rb) -> np.ndarray:
    """(n,) angles [rad, 0..pi] of the relative rotations Ra Rb^T, (n, 3, 3) each (the angle of
    Rb^T Ra is the same). atan2(|a|, (tr D - 1) / 2) with a the axial vector of D = Ra Rb^T
    (sin and cos of the angle): accurate to rounding at every angle, where arccos of the
    cosine loses half the digits near 0 and pi."""
    D = np.asarray(Ra, float) @ np.transpose(np.asarray(Rb, float), (0, 2, 1))
    s = 0.5 * np.stack([D[:, 2, 1] - D[:, 1, 2], D[:, 0, 2] - D[:, 2, 0],
                        D[:, 1, 0] - D[:, 0, 1]], axis=1)
    return np.arctan2(np.linalg.norm(s, axis=1), 0.5 * (np.trace(D, axis1=1, axis2=2) - 1.0))


def attitude_errors(q, q_desired) -> np.ndarray:
    """(n,) angle [rad] of the rotation from the desired attitude to the actual one, from
    (n, 4) quaternions [w, x, y, z] each (normalised here; either sign):
    :func:`rotation_angles` of their rotation matrices."""
    return rotation_angles(rotation_matrices(q), rotation_matrices(q_desired))


def tracking_errors(results) -> dict:
    """Actual minus desired: ``pitch`` [rad], ``x`` and ``z`` [m], as (n,) arrays, and ``time``."""
    pitch = results.column("aircraft_rpy", "pitch") - results.column("desired_rpy", "pitch")
    pitch = (pitch + math.pi) % (2 * math.pi) - math.pi
    state, desired = results["aircraft_state"], results["desired_motion"]
    return {"time": results.time, "pitch": pitch,
            "x": state[:, 0] - desired[:, 0], "z": state[:, 2] - desired[:, 2]}


def stiffness_series(results, rig, source="desired") -> np.ndarray:
    """(n, 3) [K_XX, K_ZZ, K_beta_beta] along the run.

    ``source="desired"``: desired pose (``desired_motion``) with desired tensions
    (``desired_tension``); ``"actual"``: actual pose (``aircraft_state``) with the wires'
    tensions (``wire_tension``). Only the wires that carry tension at a sample count: a
    slack or broken wire adds no stiffness (docs/model.md §7,
    :func:`cdpr_drake.model.stiffness.taut_wire_stiffness_matrix`).
    """
    if source == "desired":
        pose, tensions = results["desired_motion"], results["desired_tension"]
    elif source == "actual":
        pose, tensions = results["aircraft_state"], results["wire_tension"]
    else:
        raise ValueError(f"source is {source!r}; use 'desired' (desired pose and tensions) or "
                         f"'actual' (actual pose and wire tensions)")
    Rs = rotation_matrices(pose[:, 3:7])
    out = np.empty((len(pose), 3))
    for i in range(len(pose)):
        K = taut_wire_stiffness_matrix(rig, pose[i, :3], Rs[i], tensions[i])
        out[i] = K[0, 0], K[2, 2], K[4, 4]
    return out
