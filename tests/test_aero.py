"""Tests of cdpr_drake.model.aero: the quasi-steady aerodynamic model (pure functions).

Expected values are computed here from the aerodynamic formulas (q S C, rotations written out by
hand, cross products with numpy), not with the module's own functions.
"""

import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff, ExtractGradient
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.yaml import yaml_load_typed
from pydrake.math import RollPitchYaw, RotationMatrix

from cdpr_drake.model import aero, formulas
from cdpr_drake.model.scalars import compiled
from cdpr_drake.model.aero import QuasiSteadyWind, WindConfigError

DEG = math.pi / 180.0
RHO, V, S, C, B = 1.225, 30.0, 0.051, 0.100, 0.510
Q = 0.5 * RHO * V * V  # 551.25 Pa
R_A = np.array([-0.035, 0.0, 0.0])  # default aerodynamic reference point, body


def Ry(beta):
    c, s = math.cos(beta), math.sin(beta)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def Rz(psi):
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def state(R=np.eye(3), v=(0, 0, 0), w=(0, 0, 0), p=(0, 0, 0.42)):
    q = RotationMatrix(np.asarray(R, dtype=float)).ToQuaternion()
    return np.concatenate([p, [q.w(), q.x(), q.y(), q.z()], v, w]).astype(float)


# Simple linear tables: CL = 4 alpha, CD = 0.03 + 0.5 alpha^2 (exact at the nodes only, so use
# nodes), Cm = 0.01 - 0.2 alpha about A; lateral derivatives off unless a test sets them.
LIN_ALPHA = [-0.5, 0.0, 0.5]


def linear_config(**kw):
    cfg = QuasiSteadyWind(alpha_table=list(LIN_ALPHA), cl_table=[-2.0, 0.0, 2.0],
                          cd_table=[0.155, 0.03, 0.155], cm_table=[0.11, 0.01, -0.09],
                          cy_beta=0.0, cl_beta=0.0, cn_beta=0.0, cm_q=0.0, cl_p=0.0, cn_r=0.0)
    for k, v in kw.items():
        setattr(cfg, k, v)
    return cfg


def lin_coeffs(alpha):
    """Linear-table coefficients between the nodes, by hand."""
    t = alpha / 0.5
    cl = 4.0 * alpha
    cd = 0.03 + abs(t) * 0.125
    cm = 0.01 - 0.2 * alpha
    return cl, cd, cm


def test_default_tables_follow_documented_formulas():
    alpha, cl, cd, cm = aero.coefficient_tables(QuasiSteadyWind())
    ar = B * B / S
    a = 2 * math.pi * ar / (ar + 2)
    assert ar == pytest.approx(5.1)
    assert a == pytest.approx(4.5134, rel=1e-4)
    # attached flow: CL = a (alpha + 2 deg), parabolic polar, constant Cm about A
    for deg in (-6.0, -2.0, 0.0, 2.0, 5.0, 8.0):
        cl_i = np.interp(deg * DEG, alpha, cl)
        expected_cl = a * (deg + 2.0) * DEG
        assert cl_i == pytest.approx(expected_cl, abs=2e-3)
        assert np.interp(deg * DEG, alpha, cd) == pytest.approx(
            0.025 + expected_cl ** 2 / (math.pi * 0.8 * ar), abs=2e-4)
        assert np.interp(deg * DEG, alpha, cm) == pytest.approx(0.02, abs=1e-3)
    # stall between 14 and 16 deg, CL_max of a low-Reynolds finite wing, then a drop
    k = int(np.argmax(cl))
    assert 14.0 <= alpha[k] / DEG <= 16.0
    assert 1.0 < cl[k] < 1.4
    assert np.interp(22 * DEG, alpha, cl) < 0.8 * cl[k]
    # full circle, periodic, flat plate at 90 deg (CD = cd0 + cd90), drag never below cd0
    assert alpha[0] == pytest.approx(-math.pi) and alpha[-1] == pytest.approx(math.pi)
    assert cl[0] == pytest.approx(cl[-1], abs=1e-9) and cd[0] == pytest.approx(cd[-1], abs=1e-9)
    assert np.interp(90 * DEG, alpha, cd) == pytest.approx(0.025 + 1.2, abs=1e-6)
    assert np.all(cd >= 0.025 - 1e-12)
    # post-stall pitching moment is nose-down for positive alpha (restoring)
    assert np.interp(40 * DEG, alpha, cm) < 0 < np.interp(-40 * DEG, alpha, cm)


@pytest.mark.parametrize("compiled_formula", [False, True])
def test_coefficient_interpolation_matches_numpy_and_holds_ends(compiled_formula):
    xp = np.array([0.0, 1.0, 3.0, 3.5])
    table = np.array([[2.0, -1.0, 5.0, 4.0], [0.1, 0.2, 0.3, 0.0], [-1.0, 1.0, 0.0, 2.0]])
    f = compiled(formulas.interpolate_coefficients) if compiled_formula else \
        formulas.interpolate_coefficients
    for x in (-1.0, 0.0, 0.25, 1.0, 2.2, 3.0, 3.2, 3.5, 7.0):
        np.testing.assert_allclose(f(x, xp, table), [np.interp(x, xp, row) for row in table],
                                   rtol=1e-15, atol=1e-15)
    if not compiled_formula:
        y = formulas.interpolate_coefficients(AutoDiffXd(2.0, [1.0]), xp, table)[0]
        assert y.value() == pytest.approx(2.0) and y.derivatives()[0] == pytest.approx(3.0)
        y = formulas.interpolate_coefficients(AutoDiffXd(4.0, [1.0]), xp, table)[0]
        assert y.value() == pytest.approx(4.0) and y.derivatives()[0] == pytest.approx(0.0)


def test_quaternion_rotation_matches_drake_and_normalises():
    rpy = RollPitchYaw(0.3, -0.7, 1.9)
    q = rpy.ToQuaternion()
    R = np.array(formulas.quaternion_rotation(2 * q.w(), 2 * q.x(), 2 * q.y(), 2 * q.z()))
    np.testing.assert_allclose(R.reshape(3, 3), RotationMatrix(Quaternion(q.wxyz())).matrix(),
                               atol=1e-14)


@pytest.mark.parametrize("beta_deg", [0.0, -5.0, 4.0])
def test_at_rest_wrench_is_qSC_rotated(beta_deg):
    """Model at rest, pitched by beta: alpha = -beta, lift world-up, drag downstream (-x)."""
    model = aero.compile_aero_model(linear_config())
    beta = beta_deg * DEG
    w = aero.aero_wrench(model, state(Ry(beta)))
    alpha = -beta
    cl, cd, cm = lin_coeffs(alpha)
    F = Q * S * np.array([-cd, 0.0, cl])
    r = Ry(beta) @ R_A
    M = np.array([0.0, -Q * S * C * cm, 0.0]) + np.cross(r, F)
    np.testing.assert_allclose(w[:3], F, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(w[3:], M, rtol=1e-12, atol=1e-12)
    # +beta turns the nose (+x body) down: check the sign convention the module documents
    assert (Ry(beta) @ [1, 0, 0])[2] == pytest.approx(-math.sin(beta))
    _, a_air, b_air = aero.air_data(Ry(beta).T @ [-V, 0, 0])
    assert a_air == pytest.approx(alpha) and b_air == pytest.approx(0.0)


def test_dynamic_pressure_scales_with_speed_squared():
    R = Ry(-3.0 * DEG)
    w30 = aero.aero_wrench(aero.compile_aero_model(QuasiSteadyWind()), state(R))
    w15 = aero.aero_wrench(aero.compile_aero_model(QuasiSteadyWind(airspeed=15.0)), state(R))
    w_rho = aero.aero_wrench(aero.compile_aero_model(QuasiSteadyWind(air_density=2.45)), state(R))
    np.testing.assert_allclose(w30, 4.0 * w15, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(w_rho, 2.0 * w30, rtol=1e-12, atol=1e-15)
    assert np.linalg.norm(w30) > 1.0


def test_model_moving_with_the_air_has_no_load():
    model = aero.compile_aero_model(QuasiSteadyWind())
    w = aero.aero_wrench(model, state(Ry(0.2), v=(-V, 0.0, 0.0)))
    assert np.all(w == 0.0)
    # a free stream in another direction, likewise
    model = aero.compile_aero_model(QuasiSteadyWind(flow_direction=[0.0, 3.0, 4.0], airspeed=10))
    assert np.all(aero.aero_wrench(model, state(Rz(0.4), v=(0.0, 6.0, 8.0))) == 0.0)


def test_plunge_velocity_changes_alpha_by_atan_w_over_V():
    """Moving down at w m/s at beta = 0: relative wind from below, alpha = atan(w/V)."""
    model = aero.compile_aero_model(linear_config())
    wz = 3.0
    w = aero.aero_wrench(model, state(np.eye(3), v=(0.0, 0.0, -wz)))
    alpha = math.atan(wz / V)
    v2 = V * V + wz * wz
    cl, cd, cm = lin_coeffs(alpha)
    e_d = np.array([-V, 0.0, wz]) / math.sqrt(v2)  # air relative to the model
    e_l = np.array([wz, 0.0, V]) / math.sqrt(v2)  # perpendicular, up
    F = 0.5 * RHO * v2 * S * (cd * e_d + cl * e_l)
    np.testing.assert_allclose(w[:3], F, rtol=1e-12)
    _, a_air, _ = aero.air_data([-V, 0.0, wz])
    assert a_air == pytest.approx(alpha)
    # a plunging model sees more lift than the same model at rest
    assert w[2] > aero.aero_wrench(model, state())[2] + 1.0


@pytest.mark.parametrize("cm_q", [0.0, -9.96])
def test_pitch_rate_moment_opposes_the_rate(cm_q):
    """Aerodynamic damping: from the relative velocity of A alone (cm_q = 0) and with cm_q."""
    model = aero.compile_aero_model(linear_config(cm_q=cm_q))
    base = aero.aero_wrench(model, state(Ry(0.05)))[4]
    for rate in (0.5, -0.5):
        m = aero.aero_wrench(model, state(Ry(0.05), w=(0.0, rate, 0.0)))[4]
        assert (m - base) * rate < 0.0
    if cm_q:
        # small rate: dM/dw = q S c^2 cm_q/(2V) + (lift slope part, arm of A): check the cm_q part
        h = 1e-3
        ref = aero.compile_aero_model(linear_config(cm_q=0.0))
        d_total = (aero.aero_wrench(model, state(w=(0, h, 0)))[4]
                   - aero.aero_wrench(model, state(w=(0, -h, 0)))[4]) / (2 * h)
        d_plunge = (aero.aero_wrench(ref, state(w=(0, h, 0)))[4]
                    - aero.aero_wrench(ref, state(w=(0, -h, 0)))[4]) / (2 * h)
        assert d_total - d_plunge == pytest.approx(Q * S * C * C * cm_q / (2 * V), rel=1e-6)


def test_roll_and_yaw_rates_are_damped():
    model = aero.compile_aero_model(QuasiSteadyWind())
    base = aero.aero_wrench(model, state())
    h = 1e-3
    for axis in (0, 2):
        for rate in (0.8, -0.8):
            w = np.zeros(3)
            w[axis] = rate
            assert (aero.aero_wrench(model, state(w=w))[3 + axis] - base[3 + axis]) * rate < 0
    # A lies on the roll axis, so the roll moment is the cl_p term alone: q S b^2 cl_p p/(2V)
    d = (aero.aero_wrench(model, state(w=(h, 0, 0)))[3]
         - aero.aero_wrench(model, state(w=(-h, 0, 0)))[3]) / (2 * h)
    assert d == pytest.approx(Q * S * B * B * (-0.410) / (2 * V), rel=1e-6)


def test_rotation_acts_through_the_velocity_of_A():
    """Without rotary derivatives the airflow is taken at A: rotating about O' at w loads the model
    like translating at v = w x r_A (world) without rotation."""
    model = aero.compile_aero_model(linear_config(reference_point=[-0.2, 0.05, 0.03]))
    R = RollPitchYaw(0.05, -0.08, 0.1).ToRotationMatrix().matrix()
    omega = np.array([1.5, -2.0, 2.5])
    v_a = np.cross(omega, R @ [-0.2, 0.05, 0.03])
    np.testing.assert_allclose(aero.aero_wrench(model, state(R, w=omega)),
                               aero.aero_wrench(model, state(R, v=v_a)), rtol=1e-12, atol=1e-12)
    assert np.abs(aero.aero_wrench(model, state(R, w=omega))
                  - aero.aero_wrench(model, state(R))).max() > 0.1


def test_moment_about_O_is_moment_about_A_plus_r_cross_F():
    """Same aerodynamics (model at rest, no rates) with A at O' and at r_A: the forces agree and
    the moments differ by the transport term r_A x F (world)."""
    R = RollPitchYaw(0.1, -0.15, 0.3).ToRotationMatrix().matrix()
    r_body = [-0.05, 0.02, 0.01]
    at_o = aero.aero_wrench(aero.compile_aero_model(QuasiSteadyWind(reference_point=[0, 0, 0])),
                            state(R))
    at_a = aero.aero_wrench(aero.compile_aero_model(QuasiSteadyWind(reference_point=r_body)),
                            state(R))
    np.testing.assert_allclose(at_a[:3], at_o[:3], rtol=1e-12)
    np.testing.assert_allclose(at_a[3:], at_o[3:] + np.cross(R @ r_body, at_o[:3]), atol=1e-12)
    assert np.linalg.norm(np.cross(R @ r_body, at_o[:3])) > 0.05


def test_sideslip_side_force_and_restoring_yaw():
    """Yaw psi = +5 deg turns the nose to +y: air from the model's right, beta_s = psi."""
    cfg = linear_config(cy_beta=-0.564, cl_beta=-0.074, cn_beta=0.071)
    model = aero.compile_aero_model(cfg)
    psi = 5.0 * DEG
    w = aero.aero_wrench(model, state(Rz(psi)))
    _, a_air, b_air = aero.air_data(Rz(psi).T @ [-V, 0, 0])
    assert a_air == pytest.approx(0.0, abs=1e-15) and b_air == pytest.approx(psi)
    cl, cd, cm = lin_coeffs(0.0)
    # world: drag along the stream (-x), lift up, side force along the model's right (-y)
    F = Q * S * np.array([-cd, -(-0.564 * psi), cl])
    M_body = Q * S * np.array([B * (-0.074 * psi), -C * cm, -B * 0.071 * psi])
    M = Rz(psi) @ M_body + np.cross(Rz(psi) @ R_A, F)
    np.testing.assert_allclose(w[:3], F, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(w[3:], M, rtol=1e-12, atol=1e-12)
    assert w[1] > 0.0  # pushed downwind-left, away from the air coming from the right
    assert w[5] < 0.0  # weathercock: nose turned back to the right, into the wind


def test_autodiff_matches_finite_differences():
    model = aero.compile_aero_model(QuasiSteadyWind())
    x0 = state(RollPitchYaw(0.04, -0.11, 0.06).ToRotationMatrix().matrix(),
               v=(0.3, -0.2, 0.5), w=(0.2, -0.4, 0.1))
    x0[3:7] *= 1.1  # not unit: the normalisation must be differentiated too
    jac = ExtractGradient(aero.aero_wrench(model, InitializeAutoDiff(x0).reshape(-1)))
    h = 1e-6
    fd = np.zeros((6, 13))
    for j in range(13):
        e = np.zeros(13)
        e[j] = h
        fd[:, j] = (aero.aero_wrench(model, x0 + e) - aero.aero_wrench(model, x0 - e)) / (2 * h)
    np.testing.assert_allclose(jac, fd, atol=2e-6 * np.abs(fd).max())
    assert np.abs(jac[:, 0:3]).max() == 0.0  # uniform free stream: no dependence on position


def test_config_errors_name_the_field():
    with pytest.raises(WindConfigError, match="flow_direction"):
        aero.compile_aero_model(QuasiSteadyWind(flow_direction=[0, 0, 0]))
    with pytest.raises(WindConfigError, match="strictly increasing"):
        aero.compile_aero_model(linear_config(alpha_table=[0.0, 0.0, 1.0]))
    with pytest.raises(WindConfigError, match="same length"):
        aero.compile_aero_model(linear_config(cm_table=[0.0, 1.0]))
    with pytest.raises(WindConfigError, match="air_density"):
        aero.compile_aero_model(QuasiSteadyWind(air_density=-1.0))
    with pytest.raises(WindConfigError, match="stall_alpha"):
        aero.compile_aero_model(QuasiSteadyWind(stall_alpha=-0.1))


def test_yaml_loads_the_config():
    cfg = yaml_load_typed(schema=QuasiSteadyWind, data="""
airspeed: 20.0
lift_slope: 4.0
reference_point: [-0.02, 0, 0]
turbulence: {std: [0.3, 0.0, 0.1], length_scale: 0.5}
""")
    assert cfg.airspeed == 20.0 and cfg.lift_slope == 4.0 and cfg.reference_point[0] == -0.02
    assert cfg.turbulence.std == [0.3, 0.0, 0.1] and cfg.turbulence.sample_period == 0.001
    _, cl, _, _ = aero.coefficient_tables(cfg)
    alpha, _, _, _ = aero.coefficient_tables(cfg)
    assert np.interp(3 * DEG, alpha, cl) == pytest.approx(4.0 * 5 * DEG, abs=1e-4)


def test_shipped_replay_example_is_the_default_model_on_the_paper_trajectory():
    data = np.loadtxt(aero.REPLAY_EXAMPLE_PATH, delimiter=",", skiprows=1)
    with open(aero.REPLAY_EXAMPLE_PATH) as f:
        assert f.readline().strip() == "time,fx,fy,fz,mx,my,mz"
    np.testing.assert_allclose(data[:, 0], np.linspace(0, 4, 41), atol=1e-9)
    ar = B * B / S
    a = 2 * math.pi * ar / (ar + 2)
    for t in (0.0, 1.5, 2.0, 4.0):
        row = data[np.argmin(abs(data[:, 0] - t))]
        alpha = -(math.pi / 30 - math.pi / 45 * t)  # alpha = -beta
        cl = a * (alpha + 2 * DEG)
        cd = 0.025 + cl * cl / (math.pi * 0.8 * ar)
        # pitch rate -pi/45 rad/s changes these by < 0.5 % (damping terms)
        assert row[3] == pytest.approx(Q * S * cl, rel=5e-3, abs=0.02)
        assert row[1] == pytest.approx(-Q * S * cd, rel=5e-3)
        assert row[2] == row[4] == row[6] == 0.0
