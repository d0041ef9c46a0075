"""Desired pose trajectories of the body (pure, no Drake systems).

A trajectory maps time t [s] to a :class:`PoseSample`: position p of O' (world),
rotation R, spatial velocity V = [v_WO; w_WB] and acceleration A = [a_WO; alpha_WB],
all in world coordinates with the true angular velocity (not RPY rates).

* :class:`PitchRamp` — the paper's Section 6 manoeuvre: p fixed, roll = yaw = 0,
  beta(t) = beta_start + beta_rate t.
* :class:`PiecewisePolynomialPose` — positions and roll-pitch-yaw knots joined by
  Drake cubic splines (C2); RPY rates are converted to angular velocity and
  acceleration exactly.
* :class:`CallablePose` — any ``f(t) -> (p, rpy)``; velocities and accelerations by
  central differences of ``f`` (for experiments; prefer the two above).
"""

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from pydrake.math import RollPitchYaw
from pydrake.trajectories import PiecewisePolynomial

from cdpr_drake.model.checks import finite_array, finite_number

__all__ = ["PoseSample", "PitchRamp", "PiecewisePolynomialPose", "CallablePose",
           "rpy_motion_to_spatial"]


@dataclass(frozen=True)
class PoseSample:
    position: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray  # (6,) [v_WO; w_WB]
    acceleration: np.ndarray  # (6,) [a_WO; alpha_WB]
    rpy: np.ndarray

    def motion_vector(self) -> np.ndarray:
        """(19,) [p (3), quaternion wxyz (4), V (6), A (6)]: the ``desired_motion`` layout."""
        q = RollPitchYaw(self.rpy).ToQuaternion().wxyz()
        return np.concatenate([self.position, q, self.velocity, self.acceleration])


def rpy_motion_to_spatial(rpy, rpy_dot, rpy_ddot):
    """World angular velocity and acceleration from RPY angles and their two derivatives.

    w = E(rpy) rpy_dot with E from Drake; alpha = E rpy_ddot + E_dot rpy_dot, where
    E_dot rpy_dot is obtained from Drake's inverse map at zero angular acceleration.
    """
    r = RollPitchYaw(np.asarray(rpy, float))
    rpy_dot = np.asarray(rpy_dot, float)
    w = r.CalcAngularVelocityInParentFromRpyDt(rpy_dot)
    # rpy_ddot = E^-1 (alpha - E_dot rpy_dot)  =>  alpha = E rpy_ddot + E_dot rpy_dot.
    rpy_ddot_at_zero_alpha = r.CalcRpyDDtFromRpyDtAndAngularAccelInParent(rpy_dot, np.zeros(3))
    alpha = r.CalcAngularVelocityInParentFromRpyDt(
        np.asarray(rpy_ddot, float) - rpy_ddot_at_zero_alpha)
    return w, alpha


class PitchRamp:
    """beta(t) = beta_start + beta_rate * t at fixed position (the paper: pi/30, -pi/45 rad/s)."""

    def __init__(self, position, beta_start=np.pi / 30, beta_rate=-np.pi / 45):
        self.position = finite_array(position, "PitchRamp position", "3 coordinates [m]")
        if self.position.shape != (3,):
            raise ValueError(f"PitchRamp position {position!r}: give 3 coordinates [m]")
        self.beta_start = finite_number(beta_start, "PitchRamp beta_start", "[rad]")
        self.beta_rate = finite_number(beta_rate, "PitchRamp beta_rate", "[rad/s]")

    def __call__(self, t) -> PoseSample:
        beta = self.beta_start + self.beta_rate * t
        rpy = np.array([0.0, beta, 0.0])
        R = RollPitchYaw(rpy).ToRotationMatrix().matrix()
        # Pure pitch with zero roll and yaw: the world angular velocity is beta_dot about y.
        V = np.array([0.0, 0.0, 0.0, 0.0, self.beta_rate, 0.0])
        return PoseSample(self.position.copy(), R, V, np.zeros(6), rpy)

    def motion_vector(self, t) -> np.ndarray:
        """``self(t).motion_vector()`` in closed form: the quaternion of a pure pitch beta is
        (cos(beta/2), 0, sin(beta/2), 0) (what DesiredTrajectorySource calls at every
        sample and log time)."""
        half = 0.5 * (self.beta_start + self.beta_rate * t)
        p = self.position
        return np.array([p[0], p[1], p[2], math.cos(half), 0.0, math.sin(half), 0.0,
                         0.0, 0.0, 0.0, 0.0, self.beta_rate, 0.0,
                         0.0, 0.0, 0.0, 0.0, 0.0, 0.0])

    def rpy(self, t) -> np.ndarray:
        """``self(t).rpy``: (0, beta(t), 0)."""
        return np.array([0.0, self.beta_start + self.beta_rate * t, 0.0])


class PiecewisePolynomialPose:
    """Cubic splines through pose knots: ``times`` (k,), ``positions`` (k, 3) [m], ``rpy`` (k, 3) [rad].

    Each coordinate (x, y, z, roll, pitch, yaw) is a C2 cubic spline with zero rate
    at both ends (clamped). Outside [t0, tf] the end pose is held at rest (V = A = 0).
    Angular velocity and acceleration are the true ones (world frame), converted
    from the RPY rates; the spline must stay away from pitch = +-pi/2.
    """

    def __init__(self, times, positions, rpy):
        times = finite_array(times, "trajectory times", "strictly increasing times [s]")
        positions = finite_array(positions, "trajectory positions", "rows of 3 coordinates [m]")
        rpy = finite_array(rpy, "trajectory rpy", "rows of roll, pitch, yaw [rad]")
        k = times.shape[0] if times.ndim == 1 else 0
        if k < 2 or np.any(np.diff(times) <= 0):
            raise ValueError(f"trajectory times {times.tolist()} must be >= 2 strictly increasing values")
        for name, arr in (("positions", positions), ("rpy", rpy)):
            if arr.shape != (k, 3):
                raise ValueError(f"trajectory {name} has shape {arr.shape}; expected ({k}, 3), one "
                                 f"row per time")
        zero = np.zeros(3)
        self._p = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
            times, positions.T, zero, zero)
        self._rpy = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(times, rpy.T, zero, zero)
        self._pd, self._pdd = self._p.derivative(1), self._p.derivative(2)
        self._rd, self._rdd = self._rpy.derivative(1), self._rpy.derivative(2)
        self.start_time, self.end_time = float(times[0]), float(times[-1])

    def __call__(self, t) -> PoseSample:
        held = t < self.start_time or t > self.end_time
        t = min(max(t, self.start_time), self.end_time)
        p = self._p.value(t).ravel()
        rpy = self._rpy.value(t).ravel()
        if held:
            v = a = rd = rdd = np.zeros(3)
        else:
            v, a = self._pd.value(t).ravel(), self._pdd.value(t).ravel()
            rd, rdd = self._rd.value(t).ravel(), self._rdd.value(t).ravel()
        w, alpha = rpy_motion_to_spatial(rpy, rd, rdd)
        R = RollPitchYaw(rpy).ToRotationMatrix().matrix()
        return PoseSample(p, R, np.concatenate([v, w]), np.concatenate([a, alpha]), rpy)


class CallablePose:
    """Wraps ``f(t) -> (position (3,), rpy (3,))``; derivatives by central differences (step h)."""

    def __init__(self, f: Callable, h: float = 1e-4):
        if not callable(f):
            raise ValueError(f"CallablePose f is {f!r}; give a function t -> (position (3,), "
                             f"rpy (3,))")
        self._f = f
        self._h = finite_number(h, "CallablePose h", "[s]")
        if not self._h > 0:
            raise ValueError(f"CallablePose h is {h!r}; give a positive difference step [s] "
                             f"(default 1e-4)")

    def _pose(self, t):
        out = self._f(t)
        try:
            p, r = (np.asarray(x, float) for x in out)
        except (TypeError, ValueError):
            raise ValueError(f"CallablePose f({t}) returned {out!r}; it must return "
                             f"(position (3,), rpy (3,))") from None
        for name, x in (("position", p), ("rpy", r)):
            if x.shape != (3,) or not np.all(np.isfinite(x)):
                raise ValueError(f"CallablePose f({t}) returned {name} {x.tolist()}; give 3 "
                                 f"finite numbers")
        return p, r

    def __call__(self, t) -> PoseSample:
        h = self._h
        (p0, r0), (p1, r1), (pm, rm) = (self._pose(s) for s in (t, t + h, t - h))
        v, a = (p1 - pm) / (2 * h), (p1 - 2 * p0 + pm) / h**2
        rd, rdd = (r1 - rm) / (2 * h), (r1 - 2 * r0 + rm) / h**2
        w, alpha = rpy_motion_to_spatial(r0, rd, rdd)
        R = RollPitchYaw(r0).ToRotationMatrix().matrix()
        return PoseSample(p0, R, np.concatenate([v, w]), np.concatenate([a, alpha]), r0)
