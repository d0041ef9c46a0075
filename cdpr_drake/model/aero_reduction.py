"""The reduction of a wind-tunnel test: loads to coefficients, polars and derivatives (pure numpy).

Wind axes (docs/model.md §15.2) are fixed to the tunnel: x_w = -d (into the free stream, d the
world direction the air blows), z_w the world's down direction made perpendicular to d, y_w =
z_w x x_w (to the model's right). With the wrench [F; M_O] about O' (world) moved to the moment
reference point P (body coordinates r_P, world r = R r_P): M_P = M_O - r x F, and

    CL = -F.z_w / (q S),  CD = -F.x_w / (q S),  CY = F.y_w / (q S),
    Cl = M_P.x_w / (q S b),  Cm = M_P.y_w / (q S c),  Cn = M_P.z_w / (q S b),

q = rho V^2 / 2 of the free stream. (At the home attitude with d = -x: CL = F_z, CD = F_x
downstream, Cm = -M_y / (q S c), nose-up positive, the quasi-steady model's signs.)

A forced oscillation x(t) = x_0 + A sin(omega (t - t_0)) is reduced by least squares over whole
cycles: C(t) = C_0 + C_in sin(omega (t - t_0)) + C_out cos(omega (t - t_0)) + residual, the 95 %
intervals from the spread of the same fit cycle by cycle (batch means, Student t with
cycles - 1 degrees of freedom: filtered sensor noise is not white) or, for one cycle, from the
residuals (Student t with n - 3 degrees of freedom, the covariance s^2 (X^T X)^-1).
A balance whose readings pass a known linear response H(omega) (its sensors' filter and
sampling delay, :func:`sampled_sensor_response`) is corrected by dividing the phasor
C_in + j C_out by H (:func:`corrected_for_response`).

For pitch, x = alpha and q = alpha_dot, so C_alpha = C_in / A and
C_q + C_alphadot = C_out / (A k), k = omega c / (2 V); :data:`DERIVATIVES` names them per axis.
"""

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

__all__ = ["COEFFICIENTS", "DERIVATIVES", "wind_axes", "coefficients_in_wind_axes",
           "HarmonicFit", "fit_harmonic", "oscillation_derivatives", "reduced_frequency",
           "dwell_means", "sampled_sensor_response", "corrected_for_response"]

#: The columns of :func:`coefficients_in_wind_axes`.
COEFFICIENTS = ("CL", "CD", "CY", "Cl", "Cm", "Cn")

#: axis -> [(name, coefficient, part, reference length)]: the derivative ``name`` is the
#: in-phase part per unit amplitude ("in") or the out-of-phase part per unit amplitude and unit
#: reduced frequency on that length ("out", "out_neg": with the sign changed) of the coefficient.
#: Heave (x = z, alpha = -z_dot / V): "heave_rate" = -C_out V / (A omega), "heave_accel" =
#: 2 V^2 C_in / (A omega^2 c).
DERIVATIVES = {
    "pitch": [("Cm_alpha", "Cm", "in", "chord"), ("Cm_q_plus_alphadot", "Cm", "out", "chord"),
              ("CL_alpha", "CL", "in", "chord"), ("CL_q_plus_alphadot", "CL", "out", "chord")],
    # yaw: x = sideslip beta = psi, r (nose right) = -psi_dot.
    "yaw": [("Cn_beta", "Cn", "in", "span"), ("Cn_r_minus_betadot", "Cn", "out_neg", "span"),
            ("CY_beta", "CY", "in", "span"), ("CY_r_minus_betadot", "CY", "out_neg", "span")],
    # roll: x = phi, p = phi_dot.
    "roll": [("Cl_phi", "Cl", "in", "span"), ("Cl_p", "Cl", "out", "span"),
             ("CY_phi", "CY", "in", "span"), ("CY_p", "CY", "out", "span")],
    "heave": [("CL_alpha", "CL", "heave_rate", "chord"), ("Cm_alpha", "Cm", "heave_rate", "chord"),
              ("CL_alphadot", "CL", "heave_accel", "chord"),
              ("Cm_alphadot", "Cm", "heave_accel", "chord")],
}


def wind_axes(flow_direction) -> np.ndarray:
    """(3, 3) rows x_w, y_w, z_w (world) of the wind axes of a free stream blowing along
    ``flow_direction``."""
    d = np.asarray(flow_direction, float)
    d = d / np.linalg.norm(d)
    x = -d
    down = np.array([0.0, 0.0, -1.0]) - np.dot([0.0, 0.0, -1.0], x) * x
    if np.linalg.norm(down) < 1e-9:
        raise ValueError(f"flow_direction {list(flow_direction)} is vertical; the wind axes "
                         f"need a horizontal free stream")
    z = down / np.linalg.norm(down)
    return np.array([x, np.cross(z, x), z])


def coefficients_in_wind_axes(wrenches, rotations, reference_point, *, dynamic_pressure,
                              area, chord, span, flow_direction) -> np.ndarray:
    """(n, 6) [CL, CD, CY, Cl, Cm, Cn] of wrenches (n, 6) [F N; M about O' N m] (world) at body
    attitudes ``rotations`` (n, 3, 3), moments about the body point ``reference_point`` [m]."""
    W = np.asarray(wrenches, float).reshape(-1, 6)
    R = np.asarray(rotations, float).reshape(-1, 3, 3)
    F, M = W[:, :3], W[:, 3:]
    r = R @ np.asarray(reference_point, float)
    M_P = M - np.cross(r, F)
    axes = wind_axes(flow_direction)
    qS = dynamic_pressure * area
    Fw, Mw = F @ axes.T, M_P @ axes.T
    return np.column_stack([-Fw[:, 2] / qS, -Fw[:, 0] / qS, Fw[:, 1] / qS,
                            Mw[:, 0] / (qS * span), Mw[:, 1] / (qS * chord),
                            Mw[:, 2] / (qS * span)])


@dataclass(frozen=True)
class HarmonicFit:
    """C(t) = mean + in_phase sin(omega tau) + out_of_phase cos(omega tau), per column; each
    ``*_ci95`` the half-width of the 95 % interval; ``residual_std`` the residuals' std."""

    mean: np.ndarray
    in_phase: np.ndarray
    out_of_phase: np.ndarray
    mean_ci95: np.ndarray
    in_phase_ci95: np.ndarray
    out_of_phase_ci95: np.ndarray
    residual_std: np.ndarray
    samples: int


def _least_squares(t, Y, omega):
    X = np.column_stack([np.ones_like(t), np.sin(omega * t), np.cos(omega * t)])
    beta, *_ = np.linalg.lstsq(X, Y, rcond=None)
    return X, beta


def fit_harmonic(times, values, omega, t0=0.0, batches=None) -> HarmonicFit:
    """Least-squares fit of the first harmonic at ``omega`` [rad/s] (tau = t - t0) to each
    column of ``values`` (n,) or (n, k) sampled at ``times`` (n,) (module doc).

    The 95 % intervals: with ``batches`` (>= 2) whole cycles in the data, from the spread of the
    coefficients fitted cycle by cycle (batch means: t with batches - 1 degrees of freedom times
    their standard error), which holds for noise correlated within a cycle; otherwise from the
    residuals (t with n - 3 degrees of freedom, covariance s^2 (X^T X)^-1), exact for white
    noise."""
    t = np.asarray(times, float) - t0
    Y = np.asarray(values, float)
    one = Y.ndim == 1
    Y = Y.reshape(len(t), -1)
    n = len(t)
    if n <= 3:
        raise ValueError(f"fit_harmonic: {n} samples; give more than 3")
    X, beta = _least_squares(t, Y, omega)
    residual = Y - X @ beta
    s2 = np.sum(residual ** 2, axis=0) / (n - 3)
    if batches is not None and batches >= 2:
        phase = omega * (t - t[0]) / (2 * math.pi)
        index = np.minimum((phase + 1e-9).astype(int), batches - 1)
        per_cycle = np.array([_least_squares(t[index == b], Y[index == b], omega)[1]
                              for b in range(batches)])
        half = (stats.t.ppf(0.975, batches - 1) * per_cycle.std(axis=0, ddof=1)
                / math.sqrt(batches))
    else:
        cov_unit = np.linalg.inv(X.T @ X)
        half = stats.t.ppf(0.975, n - 3) * np.sqrt(np.outer(np.diag(cov_unit), s2))

    def pick(a, i):
        return a[i, 0] if one else a[i].copy()

    return HarmonicFit(pick(beta, 0), pick(beta, 1), pick(beta, 2), pick(half, 0),
                       pick(half, 1), pick(half, 2),
                       np.sqrt(s2)[0] if one else np.sqrt(s2), n)


def sampled_sensor_response(omega, period, bandwidth, delay_periods=1) -> complex:
    """H(omega) of a sensor sampled every ``period`` [s] through the first-order low-pass
    y_k = a y_(k-1) + (1 - a) u_k, a = exp(-2 pi bandwidth period) (0: no filter), read
    ``delay_periods`` samples late: H = (1 - a) / (1 - a z^-1) z^-d, z = exp(j omega period)."""
    z = np.exp(1j * omega * period)
    a = math.exp(-2.0 * math.pi * bandwidth * period) if bandwidth > 0 else 0.0
    return complex((1.0 - a) / (1.0 - a / z) * z ** (-delay_periods))


def corrected_for_response(fit: HarmonicFit, response: complex) -> HarmonicFit:
    """``fit`` with its first harmonic divided by the response H (phasor C_in + j C_out, so a
    lag has a negative phase); the intervals scale by 1 / |H|."""
    z = (fit.in_phase + 1j * fit.out_of_phase) / response
    g = 1.0 / abs(response)
    # The in- and out-of-phase intervals mix under the rotation: take the larger for both.
    ci = np.maximum(fit.in_phase_ci95, fit.out_of_phase_ci95) * g
    return HarmonicFit(fit.mean, np.real(z), np.imag(z), fit.mean_ci95, ci, ci,
                       fit.residual_std, fit.samples)


def reduced_frequency(omega, length, airspeed) -> float:
    """k = omega L / (2 V)."""
    return omega * length / (2.0 * airspeed)


def oscillation_derivatives(fit: HarmonicFit, axis: str, amplitude: float, omega: float, *,
                            airspeed: float, chord: float, span: float) -> dict:
    """``{name: (value, ci95)}`` of :data:`DERIVATIVES` [axis] from a fit of the columns
    :data:`COEFFICIENTS`; ``amplitude`` in rad (m for heave)."""
    if axis not in DERIVATIVES:
        raise ValueError(f"axis is {axis!r}; use one of {list(DERIVATIVES)}")
    out = {}
    for name, coefficient, part, length in DERIVATIVES[axis]:
        j = COEFFICIENTS.index(coefficient)
        k = reduced_frequency(omega, chord if length == "chord" else span, airspeed)
        if part == "in":
            scale, value, ci = 1.0 / amplitude, fit.in_phase[j], fit.in_phase_ci95[j]
        elif part in ("out", "out_neg"):
            scale = (1.0 if part == "out" else -1.0) / (amplitude * k)
            value, ci = fit.out_of_phase[j], fit.out_of_phase_ci95[j]
        elif part == "heave_rate":
            scale = -airspeed / (amplitude * omega)
            value, ci = fit.out_of_phase[j], fit.out_of_phase_ci95[j]
        else:
            scale = 2.0 * airspeed ** 2 / (amplitude * omega ** 2 * chord)
            value, ci = fit.in_phase[j], fit.in_phase_ci95[j]
        out[name] = (float(scale * value), float(abs(scale) * ci))
    return out


def dwell_means(times, values, intervals, window):
    """(means (k, c), ci95 (k, c)) of ``values`` (n, c) over the last ``window`` seconds of each
    interval (start, end): the mean and the 95 % interval of the mean from the samples' spread
    (Student t)."""
    t = np.asarray(times, float)
    Y = np.asarray(values, float).reshape(len(t), -1)
    means, cis = [], []
    for start, end in intervals:
        inside = (t >= max(start, end - window) - 1e-12) & (t <= end + 1e-12)
        n = int(inside.sum())
        if n < 2:
            raise ValueError(f"dwell_means: {n} samples in the window [{end - window:g}, "
                             f"{end:g}] s; lengthen the dwell or the averaging window")
        y = Y[inside]
        means.append(y.mean(axis=0))
        cis.append(stats.t.ppf(0.975, n - 1) * y.std(axis=0, ddof=1) / math.sqrt(n))
    return np.array(means), np.array(cis)
