"""The compiled kernels against the generic (numpy) code of the blocks they speed up.

Each kernel is checked at random inputs, including the branches (slack wires, clipped
damping, saturated torques, air from behind or sideways, an empty polygon), against
a separately written route: the numpy formulas the blocks keep for AutoDiffXd."""

import numpy as np
import pytest

from cdpr_drake import kernels, load_rig
from cdpr_drake.aero import QuasiSteadyWind, _MIN_AIRSPEED, aero_wrench, compile_aero_model, \
    kernel_arrays
from cdpr_drake.kinematics import wire_geometry
from cdpr_drake.systems.aircraft import aircraft_accelerations, aircraft_state_vector, \
    rotation_from_quaternion
from cdpr_drake.systems.drives import saturate_torque
from cdpr_drake.systems.wires import home_wire_lengths, wire_tension_law
from cdpr_drake.tension.polygon import polygon_vertices

RIG = load_rig()
M = RIG.num_wires
RNG = np.random.default_rng(20261214)


def _random_state(rng, scale=1.0):
    rpy = rng.normal(scale=0.1 * scale, size=3)
    x = aircraft_state_vector(RIG.home_position + rng.normal(scale=0.02 * scale, size=3), rpy,
                              rng.normal(scale=0.3 * scale, size=3),
                              rng.normal(scale=1.0 * scale, size=3))
    x[3:7] *= 1.0 + rng.normal(scale=1e-3)   # an integrator's |q| != 1
    return x


def _numpy_geometry(p, R):
    """J (6, m), lengths (m) by the numpy formulas, written here (not kinematics' float path,
    which is a kernel now): r = R P, L = B - p - r, u = L / |L|, J = [u; r x u]."""
    r = RIG.attachments @ R.T
    L = RIG.pulleys - p - r
    lengths = np.linalg.norm(L, axis=1)
    u = L / lengths[:, None]
    return np.vstack([u.T, np.cross(r, u).T]), lengths


def _wire_constants(damping):
    return np.ascontiguousarray(np.column_stack([
        RIG.attachments, RIG.pulleys, RIG.ea, damping, RIG.r, home_wire_lengths(RIG)]))


@pytest.mark.parametrize("damping", [0.0, 300.0])
def test_wire_forces_match_the_numpy_tension_law_and_J_t(damping):
    wires = _wire_constants(np.full(M, damping))
    slack_seen = clipped_seen = 0
    for _ in range(200):
        x = _random_state(RNG)
        theta = RNG.normal(scale=0.3, size=M)
        theta_dot = RNG.normal(scale=5.0, size=M)
        drive = np.concatenate([theta, theta_dot])
        t, wrench, slack = np.empty(M), np.empty(6), np.empty(M)
        assert kernels.wire_forces(x, drive, wires, t, wrench, slack) == -1
        J, lengths = _numpy_geometry(x[:3], rotation_from_quaternion(x[3:7]))
        l_dot = -J.T @ x[7:13]
        l0 = home_wire_lengths(RIG) - RIG.r * theta
        t_ref = wire_tension_law(lengths, l_dot, l0, -RIG.r * theta_dot, RIG.ea, damping)
        np.testing.assert_allclose(t, t_ref, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(wrench, J @ t_ref, rtol=1e-12, atol=1e-8)
        np.testing.assert_array_equal(slack, (lengths <= l0).astype(float))
        slack_seen += int(slack.sum())
        clipped_seen += int(np.sum((t == 0.0) & (slack == 0.0)))
    assert slack_seen > 0
    if damping > 0:
        assert clipped_seen > 0   # damping pushing a taut wire below zero: clipped


def test_wire_forces_report_the_first_impossible_reel_angle():
    wires = _wire_constants(np.zeros(M))
    drive = np.zeros(2 * M)
    drive[[2, 5]] = home_wire_lengths(RIG)[[2, 5]] / RIG.r[[2, 5]] + 1.0   # l0 < 0
    out = np.empty(M), np.empty(6), np.empty(M)
    assert kernels.wire_forces(_random_state(RNG, 0.0), drive, wires, *out) == 2


def test_wire_lengths_of_the_block_match_the_numpy_formulas():
    from cdpr_drake.systems.wires import ElasticWires

    wires = ElasticWires(RIG)
    ctx = wires.CreateDefaultContext()
    wires.GetInputPort("drive_state").FixValue(ctx, np.zeros(2 * M))
    for _ in range(50):
        x = _random_state(RNG)
        wires.GetInputPort("aircraft_state").FixValue(ctx, x)
        J, lengths, rates = wires._geometry_float(x)
        J_ref, lengths_ref = _numpy_geometry(x[:3], rotation_from_quaternion(x[3:7]))
        np.testing.assert_allclose(wires.GetOutputPort("wire_length").Eval(ctx), lengths_ref,
                                   rtol=1e-14)
        np.testing.assert_allclose(J, J_ref, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(rates, -J_ref.T @ x[7:13], rtol=1e-12, atol=1e-14)


def test_rigid_body_rates_match_the_numpy_newton_euler():
    com, inertia = np.asarray(RIG.com, float), np.asarray(RIG.inertia_com, float)
    body = np.concatenate([com, inertia.ravel(), np.linalg.inv(inertia).ravel(),
                           [1.0 / RIG.mass], RIG.gravity])
    lam = 10.0
    for _ in range(100):
        x = _random_state(RNG)
        wire, aero = RNG.normal(scale=50.0, size=6), RNG.normal(scale=5.0, size=6)
        out = np.empty(13)
        assert kernels.rigid_body_rates(x, wire, aero, body, lam, out)
        q, w = x[3:7], x[10:13]
        a_o, alpha = aircraft_accelerations(RIG, rotation_from_quaternion(q), w, wire + aero)
        # 1/2 (0, w) (x) q as a 4x4 matrix, written independently of the kernel's form.
        Omega = 0.5 * np.array([[0, -w[0], -w[1], -w[2]], [w[0], 0, -w[2], w[1]],
                                [w[1], w[2], 0, -w[0]], [w[2], -w[1], w[0], 0]])
        q_dot = Omega @ q + lam * (1.0 - q @ q) * q
        np.testing.assert_allclose(out, np.concatenate([x[7:10], q_dot, a_o, alpha]),
                                   rtol=1e-12, atol=1e-10)


def test_rigid_body_rates_refuse_a_zero_or_nan_quaternion_and_the_plant_says_so():
    from cdpr_drake.systems.aircraft import AircraftPlant

    body = np.zeros(25)
    for q in ([0.0, 0.0, 0.0, 0.0], [np.nan, 0.0, 0.0, 1.0]):
        x = np.zeros(13)
        x[3:7] = q
        assert not kernels.rigid_body_rates(x, np.zeros(6), np.zeros(6), body, 10.0,
                                            np.empty(13))
    plant = AircraftPlant(RIG)
    ctx = plant.CreateDefaultContext()
    x = ctx.get_continuous_state_vector().CopyToVector()
    x[3:7] = 0.0
    ctx.SetContinuousState(x)
    plant.GetInputPort("wire_wrench").FixValue(ctx, np.zeros(6))
    plant.GetInputPort("aero_wrench").FixValue(ctx, np.zeros(6))
    with pytest.raises(RuntimeError, match="quaternion .* zero or not finite"):
        plant.EvalTimeDerivatives(ctx)


def test_drive_rates_match_eq_12_with_saturation():
    drives = np.ascontiguousarray(np.column_stack(
        [RIG.tau_min, RIG.tau_max, RIG.c, RIG.r, 1.0 / np.asarray(RIG.a)]))
    for _ in range(50):
        x = RNG.normal(size=3 * M)
        tau = RNG.uniform(-25.0, 25.0, size=M)
        t = RNG.uniform(0.0, 900.0, size=M)
        out = np.empty(3 * M)
        kernels.drive_rates(x, tau, t, drives, out)
        tau_sat, flag = saturate_torque(tau, RIG.tau_min, RIG.tau_max)
        theta_dot = x[M:2 * M]
        np.testing.assert_array_equal(out[:M], theta_dot)
        np.testing.assert_allclose(out[M:2 * M], (tau_sat - RIG.c * theta_dot - RIG.r * t)
                                   / RIG.a, rtol=1e-13)
        np.testing.assert_array_equal(out[2 * M:], flag)


@pytest.mark.parametrize("feedforward", [True, False])
def test_servo_torque_matches_the_controller_law(feedforward):
    from cdpr_drake.systems.controller import PdController, PdFeedforwardController

    servo = (PdFeedforwardController if feedforward else PdController)(RIG)
    consts = np.ascontiguousarray(np.column_stack([servo._kp, servo._kd, RIG.a, RIG.c, RIG.r]))
    for _ in range(20):
        ref, drive, t = RNG.normal(size=3 * M), RNG.normal(size=2 * M), RNG.uniform(0, 500, M)
        out = np.empty(M)
        kernels.servo_torque(ref, drive, t, consts, feedforward, out)
        np.testing.assert_allclose(out, servo.torque(ref, t, drive), rtol=1e-14, atol=1e-14)


def test_held_joint_reference_is_the_taylor_hold_pre_stretched():
    l0_ref = home_wire_lengths(RIG)
    consts = np.ascontiguousarray(np.column_stack([RIG.ea, RIG.r, l0_ref]))
    for _ in range(20):
        held = np.concatenate([l0_ref + RNG.normal(scale=0.01, size=M),
                               RNG.normal(scale=0.1, size=M), RNG.normal(size=M), [0.37]])
        tau, t = RNG.uniform(0, 0.01), RNG.uniform(0, 800, M)
        out, lengths_out = np.empty(3 * M), np.empty(M)
        kernels.held_joint_reference(held, tau, t, consts, out, lengths_out)
        l, ld, ldd = held[:M], held[M:2 * M], held[2 * M:3 * M]
        length = l + ld * tau + 0.5 * ldd * tau ** 2
        rate = ld + ldd * tau
        scale = RIG.ea / (RIG.ea + t)
        np.testing.assert_allclose(out[:M], (l0_ref - length * scale) / RIG.r, rtol=1e-12)
        np.testing.assert_allclose(out[M:2 * M], -rate * scale / RIG.r, rtol=1e-12)
        np.testing.assert_allclose(out[2 * M:3 * M], -ldd * scale / RIG.r, rtol=1e-12)
        np.testing.assert_allclose(lengths_out, length, rtol=1e-14)


@pytest.mark.parametrize("config", [
    QuasiSteadyWind(),
    QuasiSteadyWind(airspeed=12.0, flow_direction=[-0.8, 0.6, 0.0]),
    QuasiSteadyWind(alpha_table=[-0.2, 0.0, 0.3], cl_table=[-0.5, 0.1, 1.2],
                    cd_table=[0.05, 0.02, 0.09], cm_table=[0.01, 0.0, -0.03]),
])
def test_aero_kernel_matches_the_python_model(config):
    model = compile_aero_model(config)
    params, alpha, table = kernel_arrays(model)
    for k in range(100):
        x = _random_state(RNG, scale=3.0 if k % 2 else 0.5)
        if k % 10 == 0:
            x[3:7] = [np.cos(1.4), 0.0, np.sin(1.4), 0.0]   # pitched ~160 deg: past the table
        gust = RNG.normal(scale=2.0, size=3)
        out = np.empty(6)
        kernels.aero_wrench(x, gust, params, alpha, table, _MIN_AIRSPEED, out)
        np.testing.assert_allclose(out, aero_wrench(model, x, gust), rtol=1e-12, atol=1e-12)
    # The relative air at rest: exactly zero load, as in the Python model.
    x = aircraft_state_vector(RIG.home_position, np.zeros(3), velocity=model.free_stream)
    out = np.full(6, np.nan)
    kernels.aero_wrench(x, np.zeros(3), params, alpha, table, _MIN_AIRSPEED, out)
    np.testing.assert_array_equal(out, 0.0)


def test_polygon_kernel_finds_the_best_vertex_of_the_numpy_enumeration():
    found_any = empty_seen = unique_seen = 0
    for k in range(300):
        N = np.linalg.qr(RNG.normal(size=(M, 2)))[0]
        centre = N @ RNG.normal(scale=30.0, size=2) + RNG.normal(scale=5.0, size=M)
        half = RNG.uniform(-20.0 if k % 7 == 0 else 5.0, 100.0, size=M)
        lo, hi = centre - half, centre + half
        c = RNG.normal(size=2)
        tol = 1e-11 * max(1.0, np.abs(lo).max(), np.abs(hi).max())
        lam = np.full(2, np.nan)
        found = kernels.best_polygon_vertex(N, lo, hi, c, tol, lam)
        vertices = polygon_vertices(N, lo, hi, tol)
        assert found == (len(vertices) > 0)
        if not found:
            empty_seen += 1
            continue
        found_any += 1
        values = vertices @ c
        best = values.max()
        assert c @ lam == pytest.approx(best, rel=1e-12, abs=1e-9)
        second = np.sort(values)[-2] if len(values) > 1 else -np.inf
        if best - second > 1e-6 * max(1.0, abs(best)):   # a unique optimum: the same vertex
            np.testing.assert_allclose(lam, vertices[values.argmax()], rtol=1e-12, atol=1e-9)
            unique_seen += 1
        assert np.all(N @ lam >= lo - 1e-9) and np.all(N @ lam <= hi + 1e-9)
    assert found_any > 100 and empty_seen > 5 and unique_seen > 100


def _random_J(rng):
    x = _random_state(rng, 2.0)
    return wire_geometry(RIG, x[:3], rotation_from_quaternion(x[3:7])).J


def test_min_norm_tensions_is_the_pseudo_inverse_solution():
    for _ in range(50):
        J = _random_J(RNG)
        F = RNG.normal(scale=100.0, size=6)
        T = np.empty(M)
        assert kernels.min_norm_tensions(J, F, T)
        np.testing.assert_allclose(T, -np.linalg.pinv(J) @ F, rtol=1e-9, atol=1e-9)
    # Rank 5 (a zero row): refused, not garbage.
    J = np.zeros((6, M))
    J[:5, :5] = np.eye(5)
    assert not kernels.min_norm_tensions(J, np.ones(6), np.empty(M))


def _procrustes_by_svd(J, previous):
    # The SVD route: any orthonormal basis of Null(J), rotated by the polar factor of
    # N^T previous (what null_space_basis computed before the kernel).
    N = np.linalg.svd(J)[2][6:].T
    u, _, vt = np.linalg.svd(N.T @ previous)
    return N @ (u @ vt)


def test_tracked_null_space_is_the_procrustes_basis():
    for _ in range(100):
        x = _random_state(RNG)
        R = rotation_from_quaternion(x[3:7])
        J0 = wire_geometry(RIG, x[:3], R).J
        previous = _procrustes_by_svd(J0, RNG.normal(size=(M, 2)))
        # The next pose along a 10 ms step of the random twist.
        dx = x.copy()
        dx[:3] += 0.01 * x[7:10]
        J1 = wire_geometry(RIG, dx[:3], R @ _small_rotation(0.01 * x[10:13])).J
        N = np.empty((M, 2))
        assert kernels.tracked_null_space(J1, previous, N)
        np.testing.assert_allclose(N, _procrustes_by_svd(J1, previous), atol=1e-12)
        assert np.abs(J1 @ N).max() < 1e-13 and np.abs(N.T @ N - np.eye(2)).max() < 1e-14


def test_tracked_null_space_refuses_a_basis_from_far_away_and_the_public_function_falls_back():
    from cdpr_drake.kinematics import null_space_basis

    J = _random_J(RNG)
    # A "previous" basis nearly orthogonal to Null(J): its projection is almost rank 0.
    previous = np.linalg.qr(J.T)[0][:, :2]
    N = np.empty((M, 2))
    assert not kernels.tracked_null_space(J, previous, N)
    N = null_space_basis(J, previous)
    np.testing.assert_allclose(N, _procrustes_by_svd(J, previous), atol=1e-12)


def test_tracked_null_space_refuses_what_newton_schulz_cannot_do_and_falls_back():
    """Two inputs on which the polar iteration would return a wrong basis unchecked: a
    non-orthonormal previous with three columns (a singular value above sqrt 3 would flip),
    and a nearly singular J (the projector loses accuracy). Both must fall back, and the
    public function must still give the Procrustes basis."""
    from cdpr_drake.kinematics import null_space_basis

    J9 = RNG.normal(size=(6, 9))
    N0 = np.linalg.svd(J9)[2][6:].T                      # (9, 3) orthonormal, in Null(J)
    gram_root = np.linalg.cholesky(np.eye(3) + 0.9 * np.ones((3, 3)))
    previous = N0 @ gram_root.T                          # Gram I + 0.9 ones: sigma_max 1.92
    assert not kernels.tracked_null_space(J9, previous, np.empty((9, 3)))
    np.testing.assert_allclose(null_space_basis(J9, previous),
                               _procrustes_by_svd(J9, previous), atol=1e-10)
    # J with singular values 1 ... 1e-9: far below what the projector can resolve.
    u, _, vt = np.linalg.svd(_random_J(RNG))
    J = (u * np.array([1.0, 0.8, 0.5, 0.3, 0.1, 1e-9])) @ vt[:6]
    previous = _procrustes_by_svd(J, RNG.normal(size=(M, 2)))
    assert not kernels.tracked_null_space(J, previous + 1e-3, np.empty((M, 2)))
    np.testing.assert_allclose(null_space_basis(J, previous + 1e-3),
                               _procrustes_by_svd(J, previous + 1e-3), atol=1e-10)


def _small_rotation(w):
    from cdpr_drake.kinematics import _exp_so3

    return _exp_so3(np.asarray(w, float))


def test_wire_kinematics_matches_the_numpy_inverse_kinematics():
    from cdpr_drake.kinematics import structure_matrix_derivative

    for _ in range(50):
        x = _random_state(RNG)
        R = rotation_from_quaternion(x[3:7])
        V, A = x[7:13], RNG.normal(size=6)
        out = np.empty((15, M))
        assert kernels.wire_kinematics(x[:3], R, V, A, RIG.attachments, RIG.pulleys, out) == -1
        # The numpy formulas of kinematics, written here on (m, 3) arrays.
        r = RIG.attachments @ R.T
        L = RIG.pulleys - x[:3] - r
        lengths = np.linalg.norm(L, axis=1)
        u = L / lengths[:, None]
        J = np.vstack([u.T, np.cross(r, u).T])
        np.testing.assert_allclose(out[0:3], r.T, atol=1e-15)
        np.testing.assert_allclose(out[3:6], L.T, atol=1e-15)
        np.testing.assert_allclose(out[6], lengths, rtol=1e-15)
        np.testing.assert_allclose(out[7:13], J, atol=1e-15)
        np.testing.assert_allclose(out[13], -J.T @ V, rtol=1e-12, atol=1e-14)
        geo = wire_geometry(RIG, x[:3], R)
        J_dot = structure_matrix_derivative(geo, V)
        np.testing.assert_allclose(out[14], -J.T @ A - J_dot.T @ V, rtol=1e-11, atol=1e-13)
    x = _random_state(RNG, 0.0)
    pulleys = np.array(RIG.pulleys, float)
    pulleys[3] = x[:3] + rotation_from_quaternion(x[3:7]) @ RIG.attachments[3]
    assert kernels.wire_kinematics(x[:3], rotation_from_quaternion(x[3:7]), np.zeros(6),
                                   np.zeros(6), RIG.attachments, pulleys, out) == 3


def test_null_space_residual_and_lambda_bounds():
    J = _random_J(RNG)
    N = np.linalg.svd(J)[2][6:].T
    worst, size = kernels.null_space_residual(J, N + 1e-3)
    assert worst == pytest.approx(np.abs(J @ (N + 1e-3)).max(), rel=1e-12)
    assert size == pytest.approx(np.abs(N + 1e-3).max(), rel=1e-15)
    bad = N.copy()
    bad[2, 1] = np.nan
    assert np.isnan(kernels.null_space_residual(J, bad)[0])
    eta, phi, T_bar = RNG.uniform(0, 50, M), RNG.uniform(500, 900, M), RNG.normal(0, 400, M)
    lo, hi = np.empty(M), np.empty(M)
    scale = kernels.lambda_bounds(eta, phi, T_bar, lo, hi)
    np.testing.assert_array_equal(lo, eta - T_bar)
    np.testing.assert_array_equal(hi, phi - T_bar)
    assert scale == max(1.0, np.abs(np.r_[eta, phi, T_bar]).max())
    assert kernels.lambda_bounds(np.zeros(M), np.full(M, 0.5), np.zeros(M), lo, hi) == 1.0


def test_rotation_matrix_is_drakes_for_unnormalised_quaternions():
    from pydrake.common.eigen_geometry import Quaternion
    from pydrake.math import RotationMatrix

    for _ in range(50):
        q = RNG.normal(size=4)
        R = np.empty((3, 3))
        kernels.rotation_matrix(q, R)
        np.testing.assert_allclose(R, RotationMatrix(Quaternion(q / np.linalg.norm(q))).matrix(),
                                   atol=1e-15)


def test_drive_tension_bounds_are_eq_20():
    limits = [np.asarray(getattr(RIG, k), float)
              for k in ("a", "c", "r", "tau_min", "tau_max", "t_min", "t_max")]
    a, c, r, tau_min, tau_max, t_min, t_max = limits
    th_d, th_dd = RNG.normal(scale=50.0, size=M), RNG.normal(scale=5000.0, size=M)
    th_dd[0] = 15000.0   # a theta_ddot alone takes 11 of the 15.8 N m: the torque limit binds
    eta, phi = np.empty(M), np.empty(M)
    kernels.drive_tension_bounds(th_d, th_dd, *limits, eta, phi)
    # Eq. 20 by numpy, written here: the motor must also accelerate and drag its own drive.
    drive = a * th_dd + c * th_d
    np.testing.assert_allclose(phi, np.minimum(t_max, (tau_max - drive) / r), rtol=1e-13)
    np.testing.assert_allclose(eta, np.maximum(t_min, (tau_min - drive) / r), rtol=1e-13)
    assert phi[0] < t_max[0] and np.any(phi == t_max)
    th_d[3] = np.nan                                  # NaN in, NaN out (as numpy's min/max)
    kernels.drive_tension_bounds(th_d, th_dd, *limits, eta, phi)
    assert np.isnan(eta[3]) and np.isnan(phi[3]) and np.isfinite(np.delete(eta, 3)).all()


def test_assemble_tensions_and_active_codes():
    N = np.linalg.qr(RNG.normal(size=(M, 2)))[0]
    T_bar, lam = RNG.uniform(100, 200, M), np.array([3.0, -2.0])
    T_ref = T_bar + N @ lam
    eta, phi = T_ref - 10.0, T_ref + 10.0
    eta[1], phi[3] = T_ref[1], T_ref[3] + 1e-12       # lower bound active on 1, upper on 3
    eta[5] = phi[5] = T_ref[5]                          # both on 5
    T, codes = np.empty(M), np.empty(M, dtype=np.int64)
    kernels.assemble_tensions(T_bar, N, lam, eta, phi, 1e-9, T, codes)
    np.testing.assert_allclose(T, T_ref, rtol=1e-15)
    assert codes.tolist() == [0, -1, 0, 1, 0, 2, 0, 0]


def test_all_finite():
    assert kernels.all_finite(np.arange(5.0))
    for bad in (np.nan, np.inf, -np.inf):
        a = np.arange(5.0)
        a[3] = bad
        assert not kernels.all_finite(a)


def test_roll_pitch_yaw_is_drakes_including_near_gimbal_lock():
    from pydrake.common.eigen_geometry import Quaternion
    from pydrake.math import RollPitchYaw

    quaternions = [RNG.normal(size=4) for _ in range(200)]
    for pitch in (np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-7, -np.pi / 2 + 1e-9):
        quaternions.append(RollPitchYaw(0.3, pitch, -1.1).ToQuaternion().wxyz())
    quaternions.append(np.array([1.0, 0.0, 0.0, 0.0]))
    for q in quaternions:
        rpy = np.empty(3)
        kernels.roll_pitch_yaw(np.asarray(q, float), rpy)
        ref = RollPitchYaw(Quaternion(q / np.linalg.norm(q))).vector()
        # Same rotation always; same angles away from the singularity (at it, roll and yaw
        # are not unique and only their sum or difference is defined).
        np.testing.assert_allclose(RollPitchYaw(rpy).ToRotationMatrix().matrix(),
                                   RollPitchYaw(ref).ToRotationMatrix().matrix(), atol=1e-9)
        if abs(abs(ref[1]) - np.pi / 2) > 1e-3:
            np.testing.assert_allclose(rpy, ref, atol=1e-13)


def test_saturation_outputs():
    drives = np.ascontiguousarray(np.column_stack(
        [RIG.tau_min, RIG.tau_max, RIG.c, RIG.r, 1.0 / np.asarray(RIG.a)]))
    tau = np.array([20.0, -30.0, 15.8, -15.8, 0.0, 15.81, -15.79, 100.0])
    applied, flags = np.empty(M), np.empty(M)
    kernels.saturation(tau, drives, applied, flags)
    ref_applied, ref_flags = saturate_torque(tau, RIG.tau_min, RIG.tau_max)
    np.testing.assert_array_equal(applied, ref_applied)
    np.testing.assert_array_equal(flags, ref_flags)



def test_no_kernel_module_imports_another():
    """numba's disk cache is invalidated only by a change to a kernel's own file, so a kernel
    must not call a kernel of another module (it would run stale code after an edit)."""
    import ast
    import pathlib

    folder = pathlib.Path(kernels.__file__).parent
    for path in folder.glob("*.py"):
        if path.name == "__init__.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                assert not (node.module or "").startswith("cdpr_drake"), (path.name, node.module)
            if isinstance(node, ast.Import):
                assert not any(a.name.startswith("cdpr_drake") for a in node.names), path.name
