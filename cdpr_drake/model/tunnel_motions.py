"""Wind-tunnel test motions: pitch-pause polars and small-amplitude forced oscillations (pure).

Both move one attitude angle (or the height) of the body about a fixed position and hold the
others at zero. The moved *test variable* and its sign, chosen so that a test engineer reads the
usual aerodynamic angle (docs/model.md §15.1):

* ``pitch``: the geometric angle of attack alpha = -beta (beta the pitch of R = Rz Ry Rx,
  +beta nose down, docs/model.md §1), so +alpha is nose up into the -x free stream;
* ``yaw``: the sideslip angle beta_s = psi (+psi turns the nose left, the air then comes from
  the right);
* ``roll``: phi (+phi lowers the right wing, the -y side);
* ``heave``: the height z of O' above the rig's home position [m].

:class:`PitchPauseMotion` holds each angle of ``alphas`` for ``dwell`` seconds and moves between
them in ``transition`` seconds along a septic blend (zero rate, acceleration and jerk at both
ends: continuous in acceleration and jerk). :class:`ForcedOscillationMotion` is
``x(t) = mean + amplitude e(t) sin(omega (t - t_0))`` after a ``lead_in`` hold, with the envelope
e rising from 0 to 1 over ``ramp_cycles`` periods along the same septic blend, 1 for ``cycles``
periods, and falling back over ``ramp_cycles`` periods, so that the wires are not struck.

Both are pose trajectories (``t -> PoseSample``, :mod:`cdpr_drake.model.trajectory`) with the
closed-form ``motion_vector(t)`` and ``rpy(t)`` the desired-trajectory block uses. Rotation about
one world axis: the angular velocity and acceleration are that axis times the angle's rates.
"""

import math

import numpy as np

from cdpr_drake.model.trajectory import PoseSample

__all__ = ["AXES", "septic_blend", "PitchPauseMotion", "ForcedOscillationMotion",
           "SingleAxisMotion"]

#: axis -> (index in [roll, pitch, yaw] or None for heave, sign of the rpy angle per unit of
#: the test variable)
AXES = {"pitch": (1, -1.0), "yaw": (2, 1.0), "roll": (0, 1.0), "heave": (None, 1.0)}


def septic_blend(s):
    """(b, b', b'', b''') of the septic smooth step b(s) = 35 s^4 - 84 s^5 + 70 s^6 - 20 s^7 on
    [0, 1], clamped outside: b(0) = 0, b(1) = 1, first three derivatives 0 at both ends."""
    if s <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0, 0.0, 0.0
    s2, s3 = s * s, s * s * s
    b = s2 * s2 * (35.0 - 84.0 * s + 70.0 * s2 - 20.0 * s3)
    d1 = 140.0 * s3 * (1.0 - s) ** 3
    d2 = 420.0 * s2 * (1.0 - s) ** 2 * (1.0 - 2.0 * s)
    d3 = 840.0 * s * (1.0 - s) * (1.0 - 5.0 * s + 5.0 * s2)
    return b, d1, d2, d3


class SingleAxisMotion:
    """A pose trajectory that moves one test variable (see the module doc) about ``position``.

    Subclasses give ``variable(t) -> (x, x_dot, x_ddot)`` [rad or m, per s, per s^2] and
    ``duration`` [s]."""

    duration = 0.0

    def __init__(self, axis: str, position):
        if axis not in AXES:
            raise ValueError(f"axis is {axis!r}; use one of {list(AXES)}")
        self.axis = axis
        self.position = np.array(position, float).reshape(3)
        self._index, self._sign = AXES[axis]

    def variable(self, t):  # pragma: no cover - abstract
        raise NotImplementedError

    def _parts(self, t):
        x, xd, xdd = self.variable(t)
        p = self.position.copy()
        rpy = np.zeros(3)
        w = np.zeros(3)
        a_ang = np.zeros(3)
        v = np.zeros(3)
        a_lin = np.zeros(3)
        if self._index is None:
            p[2] += x
            v[2], a_lin[2] = xd, xdd
        else:
            # rpy index i rotates about world axis 0 (x), 1 (y), 2 (z) when the others are 0.
            rpy[self._index] = self._sign * x
            w[self._index] = self._sign * xd
            a_ang[self._index] = self._sign * xdd
        return p, rpy, np.concatenate([v, w]), np.concatenate([a_lin, a_ang])

    def motion_vector(self, t) -> np.ndarray:
        """(19,) the ``desired_motion`` layout [p, quaternion wxyz, V, A]."""
        p, rpy, V, A = self._parts(t)
        q = np.array([1.0, 0.0, 0.0, 0.0])
        if self._index is not None:
            half = 0.5 * rpy[self._index]
            q[0], q[1 + self._index] = math.cos(half), math.sin(half)
        return np.concatenate([p, q, V, A])

    def rpy(self, t) -> np.ndarray:
        return self._parts(t)[1]

    def __call__(self, t) -> PoseSample:
        p, rpy, V, A = self._parts(t)
        angle = rpy[self._index] if self._index is not None else 0.0
        c, s = math.cos(angle), math.sin(angle)
        R = np.eye(3)
        if self._index is not None:
            # rotation about axis k: [[c, -s], [s, c]] in the (i, j) plane, with the cyclic
            # order (y, z) for x, (z, x) for y, (x, y) for z.
            i, j = {0: (1, 2), 1: (2, 0), 2: (0, 1)}[self._index]
            R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
        return PoseSample(p, R, V, A, rpy)


class PitchPauseMotion(SingleAxisMotion):
    """Hold each of ``alphas`` [rad] for ``dwell`` [s], septic-blended moves of ``transition``
    [s] between them (axis pitch unless given); the last angle is held after the end."""

    def __init__(self, position, alphas, dwell: float, transition: float, axis="pitch"):
        super().__init__(axis, position)
        self.alphas = [float(a) for a in alphas]
        if not self.alphas:
            raise ValueError("alphas is empty; give at least one angle")
        self.dwell, self.transition = float(dwell), float(transition)
        if not (self.dwell > 0 and self.transition > 0):
            raise ValueError(f"dwell = {dwell}, transition = {transition}; give times > 0 [s]")
        self.duration = len(self.alphas) * self.dwell + (len(self.alphas) - 1) * self.transition

    def dwell_intervals(self):
        """[(start, end)] [s] of each hold, in the order of ``alphas``."""
        step = self.dwell + self.transition
        return [(k * step, k * step + self.dwell) for k in range(len(self.alphas))]

    def variable(self, t):
        step = self.dwell + self.transition
        k = min(max(int(math.floor(t / step)), 0), len(self.alphas) - 1)
        tau = t - k * step - self.dwell
        if k == len(self.alphas) - 1 or tau <= 0.0:
            return self.alphas[k], 0.0, 0.0
        a0, a1 = self.alphas[k], self.alphas[k + 1]
        b, d1, d2, _ = septic_blend(tau / self.transition)
        delta = a1 - a0
        return a0 + delta * b, delta * d1 / self.transition, delta * d2 / self.transition ** 2


class ForcedOscillationMotion(SingleAxisMotion):
    """x(t) = mean + amplitude e(t) sin(omega (t - lead_in)), omega = 2 pi frequency; ``mean`` and
    ``amplitude`` in rad (m for heave), the envelope e described in the module doc."""

    def __init__(self, axis, position, mean, amplitude, frequency, cycles, ramp_cycles,
                 lead_in=0.0):
        super().__init__(axis, position)
        self.mean, self.amplitude = float(mean), float(amplitude)
        self.frequency, self.cycles = float(frequency), int(cycles)
        self.ramp_cycles, self.lead_in = int(ramp_cycles), float(lead_in)
        if not (self.frequency > 0 and self.cycles >= 1 and self.ramp_cycles >= 0
                and self.lead_in >= 0):
            raise ValueError(f"frequency {frequency} Hz, cycles {cycles}, ramp_cycles "
                             f"{ramp_cycles}, lead_in {lead_in} s: give frequency > 0, "
                             f"cycles >= 1, ramp_cycles >= 0, lead_in >= 0")
        self.omega = 2.0 * math.pi * self.frequency
        self.period = 1.0 / self.frequency
        self.duration = self.lead_in + (self.cycles + 2 * self.ramp_cycles) * self.period

    @property
    def full_amplitude_interval(self):
        """(start, end) [s] of the whole cycles at full amplitude."""
        start = self.lead_in + self.ramp_cycles * self.period
        return start, start + self.cycles * self.period

    def envelope(self, t):
        """(e, e', e'') at time t."""
        ramp = self.ramp_cycles * self.period
        if ramp == 0.0:
            inside = self.lead_in <= t <= self.duration
            return (1.0 if inside else 0.0), 0.0, 0.0
        up = septic_blend((t - self.lead_in) / ramp)
        down = septic_blend((self.duration - t) / ramp)
        # e = up * down: each is 1 where the other varies (the ramps never overlap).
        e = up[0] * down[0]
        e1 = (up[1] * down[0] - up[0] * down[1]) / ramp
        e2 = (up[2] * down[0] - 2 * up[1] * down[1] + up[0] * down[2]) / ramp ** 2
        return e, e1, e2

    def variable(self, t):
        tau = t - self.lead_in
        if tau < 0.0 or t > self.duration:
            return self.mean, 0.0, 0.0
        e, e1, e2 = self.envelope(t)
        w = self.omega
        s, c = math.sin(w * tau), math.cos(w * tau)
        A = self.amplitude
        return (self.mean + A * e * s,
                A * (e1 * s + e * w * c),
                A * (e2 * s + 2.0 * e1 * w * c - e * w * w * s))
