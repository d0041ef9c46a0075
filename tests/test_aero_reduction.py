"""The tunnel test's reduction: wind-axis coefficients, the harmonic fit and its intervals."""

import math

import numpy as np
import pytest

from cdpr_drake.model.aero import QuasiSteadyWind, aero_wrench, compile_aero_model
from cdpr_drake.model.aero_reduction import (
    COEFFICIENTS, coefficients_in_wind_axes, dwell_means, fit_harmonic, oscillation_derivatives,
    wind_axes)

V, C, B = 30.0, 0.1, 0.51


def _synthetic(cm_alpha, cm_damping, cl_alpha, cl_damping, noise=0.0, rng=None):
    """A pitch oscillation's CL and Cm histories built from known derivatives, whole cycles."""
    A, f = math.radians(2.0), 4.7746482927568605
    w = 2 * math.pi * f
    k = w * C / (2 * V)
    t = np.arange(0.0, 5 / f, 0.002)
    t = t[t < 5 / f - 1e-12]
    s, c = np.sin(w * t), np.cos(w * t)
    # alpha = A sin, q c / (2V) = A k cos.
    Y = np.zeros((len(t), 6))
    Y[:, 0] = 0.3 + cl_alpha * A * s + cl_damping * A * k * c
    Y[:, 4] = 0.02 + cm_alpha * A * s + cm_damping * A * k * c
    if noise:
        Y += noise * rng.standard_normal(Y.shape)
    return t, Y, A, w


def test_recovers_known_derivatives_without_noise():
    t, Y, A, w = _synthetic(-0.45, -10.3, 4.51, 3.2)
    fit = fit_harmonic(t, Y, w)
    d = oscillation_derivatives(fit, "pitch", A, w, airspeed=V, chord=C, span=B)
    for name, truth in (("Cm_alpha", -0.45), ("Cm_q_plus_alphadot", -10.3), ("CL_alpha", 4.51),
                        ("CL_q_plus_alphadot", 3.2)):
        assert d[name][0] == pytest.approx(truth, abs=1e-9)
        assert d[name][1] < 1e-9
    assert fit.mean[0] == pytest.approx(0.3, abs=1e-12)


def test_95_percent_interval_covers_the_truth_in_93_to_97_percent_of_400_repeats():
    # The interval is exact for white Gaussian residuals; the count of 400 draws itself
    # scatters by +-1.1 %, so the band 93-97 % holds for most seeds, this one included.
    rng = np.random.default_rng(1)
    hits = {(name, batches): 0 for name in ("Cm_alpha", "Cm_q_plus_alphadot")
            for batches in (None, 5)}
    for _ in range(400):
        t, Y, A, w = _synthetic(-0.45, -10.3, 4.51, 3.2, noise=0.01, rng=rng)
        for batches in (None, 5):
            d = oscillation_derivatives(fit_harmonic(t, Y, w, batches=batches), "pitch", A, w,
                                        airspeed=V, chord=C, span=B)
            for name, truth in (("Cm_alpha", -0.45), ("Cm_q_plus_alphadot", -10.3)):
                hits[name, batches] += abs(d[name][0] - truth) <= d[name][1]
    for key, n in hits.items():
        assert 0.93 <= n / 400 <= 0.97, (key, n)


def test_wind_axes_of_the_tunnel():
    axes = wind_axes([-1.0, 0.0, 0.0])
    # x into the wind (+x world), y to the model's right (-y), z down.
    np.testing.assert_allclose(axes, [[1, 0, 0], [0, -1, 0], [0, 0, -1]], atol=1e-15)


def test_coefficients_match_the_quasi_steady_tables_at_rest():
    """At rest at angle of attack alpha, the wind axes give back the model's own CL, CD and
    Cm about its reference point A (an independent route: the tables)."""
    config = QuasiSteadyWind()
    model = compile_aero_model(config)
    for alpha in np.radians([-6.0, 0.0, 4.0, 10.0]):
        beta = -alpha
        x = np.zeros(13)
        x[:3] = [0.0, 0.0, 0.42]
        x[3], x[5] = math.cos(beta / 2), math.sin(beta / 2)
        R = np.array([[math.cos(beta), 0, math.sin(beta)], [0, 1, 0],
                      [-math.sin(beta), 0, math.cos(beta)]])
        W = aero_wrench(model, x)
        q = 0.5 * config.air_density * config.airspeed ** 2
        got = coefficients_in_wind_axes(W[None], R[None], config.reference_point,
                                        dynamic_pressure=q, area=config.area,
                                        chord=config.chord, span=config.span,
                                        flow_direction=config.flow_direction)[0]
        cl, cd, cm = model.coefficients(alpha)
        np.testing.assert_allclose(got[[0, 1, 4]], [cl, cd, cm], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got[[2, 3, 5]], 0.0, atol=1e-12)


def test_moment_transfer_to_the_reference_point():
    F = np.array([0.0, 0.0, 10.0])
    W = np.r_[F, 0.0, 0.0, 0.0][None]
    # Lift 10 N at O', moments about a point 0.1 m ahead (body +x): the lift is behind it,
    # nose down: Cm = -10 * 0.1 / (q S c).
    got = coefficients_in_wind_axes(W, np.eye(3)[None], [0.1, 0.0, 0.0], dynamic_pressure=1.0,
                                    area=1.0, chord=1.0, span=1.0, flow_direction=[-1, 0, 0])
    assert got[0, COEFFICIENTS.index("Cm")] == pytest.approx(-1.0)
    assert got[0, COEFFICIENTS.index("CL")] == pytest.approx(10.0)


def test_dwell_means_average_the_end_of_each_dwell():
    t = np.arange(0.0, 2.0, 0.01)
    y = np.where(t < 1.0, 1.0, 2.0) + 0.0 * t
    y[t < 0.5] = 5.0  # the start of the first dwell is not in the window
    means, ci = dwell_means(t, y[:, None], [(0.0, 0.99), (1.0, 1.99)], 0.4)
    np.testing.assert_allclose(means[:, 0], [1.0, 2.0])
    np.testing.assert_allclose(ci[:, 0], 0.0, atol=1e-12)


@pytest.mark.parametrize("axis, column, amplitude, expect", [
    # yaw: x = beta_s, r = -beta_s_dot: Cn = Cn_beta x + (Cn_r - Cn_betadot) r b / 2V.
    ("yaw", "Cn", 0.03, {"Cn_beta": 0.071, "Cn_r_minus_betadot": -0.125}),
    ("roll", "Cl", 0.05, {"Cl_phi": 0.0, "Cl_p": -0.41}),
    ("heave", "CL", 0.002, {"CL_alpha": 4.5, "CL_alphadot": 1.5}),
])
def test_the_other_axes_derivatives_from_their_definitions(axis, column, amplitude, expect):
    f = 3.0
    w = 2 * math.pi * f
    t = np.arange(0.0, 4 / f, 1e-3)
    t = t[t < 4 / f - 1e-12]
    s, c = np.sin(w * t), np.cos(w * t)
    Y = np.zeros((len(t), 6))
    j = COEFFICIENTS.index(column)
    k_b = w * B / (2 * V)
    if axis == "yaw":
        # r b / 2V = -x_dot b / 2V = -A k_b cos.
        Y[:, j] = 0.071 * amplitude * s + (-0.125) * (-amplitude * k_b * c)
    elif axis == "roll":
        Y[:, j] = -0.41 * amplitude * k_b * c
    else:
        # alpha = -z_dot / V = -A w cos / V; alpha_dot c / 2V = A w^2 c sin / (2 V^2).
        Y[:, j] = 4.5 * (-amplitude * w * c / V) + 1.5 * amplitude * w ** 2 * C * s / (2 * V ** 2)
    d = oscillation_derivatives(fit_harmonic(t, Y, w), axis, amplitude, w, airspeed=V,
                                chord=C, span=B)
    for name, value in expect.items():
        assert d[name][0] == pytest.approx(value, abs=1e-9)
