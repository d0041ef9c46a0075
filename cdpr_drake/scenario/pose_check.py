"""The desired trajectory checked before a run: every desired pose must be one the rig can hold.

A run whose desired attitude reaches a pose where the structure matrix J has rank < 6
(docs/model.md §3) stops there: the tensions of Eq. 18 do not exist. On the seed rig a pure
pitch of +-90 deg is such a pose (the paper's pitch ramp, stretched to 60 s, reaches -90 deg at
t = 24 s). :func:`first_unholdable_pose` samples the trajectory block at the reference rate and
applies the library's rank test (:func:`cdpr_drake.model.kinematics.singular_structure`) to every
sample, and to the instants where the desired pitch crosses +-90 deg between samples (found by
bisection), where roll-pitch-yaw angles are singular as well.

Poses in the world frame; times in s from the simulation's start time.
"""

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from cdpr_drake.model import formulas
from cdpr_drake.model.kinematics import singular_structure
from cdpr_drake.model.run_series import rotation_matrices
from cdpr_drake.model.scalars import compiled, threads_for

__all__ = ["UnholdablePose", "first_unholdable_pose", "MAX_POSE_SAMPLES"]

#: The most samples the check takes; a longer run is sampled more coarsely.
MAX_POSE_SAMPLES = 100_000


@dataclass(frozen=True)
class UnholdablePose:
    """A desired pose at ``time`` [s]: ``position`` [m], ``rpy`` [rad]; ``reason`` says why
    the rig cannot hold it."""

    time: float
    position: np.ndarray
    rpy: np.ndarray
    reason: str

    def describe(self) -> str:
        p = ", ".join(f"{x:.4g}" for x in self.position)
        angles = ", ".join(f"{math.degrees(a):.1f}" for a in self.rpy)
        return (f"at t = {self.time:.4g} s the desired pose (position [{p}] m, roll-pitch-yaw "
                f"[{angles}] deg) {self.reason}")


class _Sampler:
    """The trajectory block's desired_motion (and desired_rpy, when it has one) at a time."""

    def __init__(self, trajectory):
        self._context = trajectory.CreateDefaultContext()
        self._motion = trajectory.GetOutputPort("desired_motion")
        self._rpy = (trajectory.GetOutputPort("desired_rpy")
                     if trajectory.HasOutputPort("desired_rpy") else None)

    def __call__(self, t):
        self._context.SetTime(t)
        motion = np.array(self._motion.Eval(self._context), float)
        if self._rpy is not None:
            rpy = np.array(self._rpy.Eval(self._context), float)
        else:
            rpy = np.empty(3)
            compiled(formulas.roll_pitch_yaw)(np.ascontiguousarray(motion[3:7]), rpy)
        return motion, rpy


def _singular(rig, motions) -> np.ndarray:
    """The rank test of J at each desired motion (N, 19); a wire of zero length counts."""
    n = motions.shape[0]
    rows = np.empty((n, formulas.WIRE_GEOMETRY_ROWS, rig.num_wires))
    with threads_for(n):
        formulas.wire_geometry_of_poses(np.ascontiguousarray(motions[:, :3]),
                                        rotation_matrices(motions[:, 3:7]), rig.attachments,
                                        rig.pulleys, rows)
    return singular_structure(np.ascontiguousarray(rows[:, formulas.ROWS_J]))


def _crossing(sample, t0, t1, side) -> float:
    """The time in [t0, t1] where |pitch| reaches pi/2 (``side`` = sign of |pitch| - pi/2 at
    t0), by bisection to 1e-9 s."""
    for _ in range(200):
        if t1 - t0 <= 1e-9:
            break
        mid = 0.5 * (t0 + t1)
        if np.sign(abs(sample(mid)[1][1]) - math.pi / 2) == side:
            t0 = mid
        else:
            t1 = mid
    return t1


def first_unholdable_pose(trajectory, rig, start: float, duration: float,
                          period: float) -> Optional[UnholdablePose]:
    """The first desired pose of ``trajectory`` (a trajectory-slot System) in
    [start, start + duration] that ``rig`` cannot hold, or None.

    Sampled every ``period`` [s] (at most :data:`MAX_POSE_SAMPLES` samples) and at each
    crossing of the desired pitch through +-90 deg. A pose fails when J has rank < 6 there
    (:func:`~cdpr_drake.model.kinematics.singular_structure`) or when its pitch is +-90 deg."""
    count = min(MAX_POSE_SAMPLES, int(math.ceil(duration / period))) + 1
    times = start + np.linspace(0.0, duration, count)
    sample = _Sampler(trajectory)
    motions, rpys = zip(*(sample(t) for t in times))
    motions, rpys = np.array(motions), np.array(rpys)
    singular = _singular(rig, motions)
    side = np.sign(np.abs(rpys[:, 1]) - math.pi / 2)
    first = int(np.argmax(singular)) if singular.any() else count
    for k in range(count):
        if k > first:
            break
        if k == first:
            return UnholdablePose(float(times[k]), motions[k, :3], rpys[k],
                                  "has a structure matrix J of rank < 6 (a singular pose: "
                                  "no wire tensions balance a wrench there)")
        if side[k] >= 0 or (k + 1 < count and side[k + 1] >= 0):
            t = float(times[k]) if side[k] >= 0 else _crossing(sample, times[k], times[k + 1],
                                                               side[k])
            motion, rpy = sample(t)
            why = ("has a structure matrix J of rank < 6 (a singular pose: no wire tensions "
                   "balance a wrench there)" if _singular(rig, motion[None])[0] else
                   "has a pitch of +-90 deg, where roll-pitch-yaw angles are singular")
            return UnholdablePose(t, motion[:3], rpy, why)
    return None
