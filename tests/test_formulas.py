"""The model formulas (cdpr_drake.model.formulas) against independent routes: numpy written here,
Drake's RotationMatrix and RollPitchYaw, finite differences, hand values; and the compiled
float version against the same source run uncompiled (numba and Python must agree, branches
included), the AutoDiffXd run against the float one."""

import ast
import pathlib

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix

from cdpr_drake.model import formulas, scalars
from cdpr_drake import load_rig
from cdpr_drake.model.aero import MIN_AIRSPEED, QuasiSteadyWind, compile_aero_model, formula_arrays
from cdpr_drake.model.scalars import compiled
from cdpr_drake.systems.aircraft import aircraft_state_vector, body_constants
from cdpr_drake.systems.drives import drive_constants
from cdpr_drake.systems.wires import wire_constants

RIG = load_rig()
M = RIG.num_wires
RNG = np.random.default_rng(20261215)


def _random_state(rng, scale=1.0):
    rpy = rng.normal(scale=0.1 * scale, size=3)
    x = aircraft_state_vector(RIG.home_position + rng.normal(scale=0.02 * scale, size=3), rpy,
                              rng.normal(scale=0.3 * scale, size=3),
                              rng.normal(scale=1.0 * scale, size=3))
    x[3:7] *= 1.0 + rng.normal(scale=1e-3)   # an integrator's |q| != 1
    return x


def _drake_rotation(q):
    return RotationMatrix(Quaternion(q / np.linalg.norm(q))).matrix()


def _numpy_geometry(p, R):
    """r = R P, L = B - p - r, l = |L|, u = L / l, J = [u; r x u] on (m, 3) arrays."""
    r = RIG.attachments @ R.T
    L = RIG.pulleys - p - r
    lengths = np.linalg.norm(L, axis=1)
    u = L / lengths[:, None]
    return r, L, lengths, u, np.vstack([u.T, np.cross(r, u).T])


# ---- rotations ---------------------------------------------------------------------------

@pytest.mark.parametrize("compile_it", [False, True])
def test_rotation_matrix_is_drakes_for_unnormalised_quaternions(compile_it):
    f = compiled(formulas.rotation_matrix) if compile_it else formulas.rotation_matrix
    for _ in range(50):
        q = RNG.normal(size=4)
        R = np.empty((3, 3))
        f(q, R)
        np.testing.assert_allclose(R, _drake_rotation(q), atol=1e-15)


@pytest.mark.parametrize("compile_it", [False, True])
def test_roll_pitch_yaw_is_drakes_including_near_gimbal_lock(compile_it):
    f = compiled(formulas.roll_pitch_yaw) if compile_it else formulas.roll_pitch_yaw
    quaternions = [RNG.normal(size=4) for _ in range(200)]
    for pitch in (np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-7, -np.pi / 2 + 1e-9):
        quaternions.append(RollPitchYaw(0.3, pitch, -1.1).ToQuaternion().wxyz())
    quaternions.append(np.array([1.0, 0.0, 0.0, 0.0]))
    for q in quaternions:
        rpy = np.empty(3)
        f(np.asarray(q, float), rpy)
        ref = RollPitchYaw(Quaternion(q / np.linalg.norm(q))).vector()
        # Same rotation always; same angles away from the singularity (at it, roll and yaw
        # are not unique and only their sum or difference is defined).
        np.testing.assert_allclose(RollPitchYaw(rpy).ToRotationMatrix().matrix(),
                                   RollPitchYaw(ref).ToRotationMatrix().matrix(), atol=1e-9)
        if abs(abs(ref[1]) - np.pi / 2) > 1e-3:
            np.testing.assert_allclose(rpy, ref, atol=1e-13)


def test_skew_cross_and_rotate_by_numpy():
    a, b = RNG.normal(size=3), RNG.normal(size=3)
    np.testing.assert_allclose(np.array(formulas.skew(*a)).reshape(3, 3) @ b, np.cross(a, b),
                               atol=1e-15)
    np.testing.assert_allclose(formulas.cross(*a, *b), np.cross(a, b), atol=1e-15)
    R = _drake_rotation(RNG.normal(size=4))
    Rt = formulas.matrix_tuple(R)
    np.testing.assert_allclose(formulas.rotate(Rt, *a), R @ a, atol=1e-15)
    np.testing.assert_allclose(formulas.rotate_transposed(Rt, *a), R.T @ a, atol=1e-15)


# ---- wire geometry and kinematics (docs/model.md §3) -----------------------------------------

class _Motion:
    """A pose moving with constant twist rates: p(t) = p0 + v0 t + a t^2 / 2,
    R(t) = exp([w0 t + alpha t^2 / 2]x) R0, so w(t) = w0 + alpha t (rotation about a fixed axis
    direction is not assumed: the finite differences below use short steps)."""

    def __init__(self, rng):
        x = _random_state(rng)
        self.p0, self.R0 = x[:3], _drake_rotation(x[3:7])
        self.V, self.A = x[7:13], rng.normal(size=6)

    def pose(self, t):
        from rotations import exp_so3 as _exp_so3

        p = self.p0 + self.V[:3] * t + 0.5 * self.A[:3] * t * t
        # With w(t) = w0 + alpha t about the fixed world axes, integrate R_dot = [w]x R by
        # many small exact steps (independent of the formula).
        R = self.R0.copy()
        n = 64
        for k in range(n):
            s = (k + 0.5) * t / n
            R = _exp_so3((self.V[3:] + self.A[3:] * s) * (t / n)) @ R
        return p, R


def test_wire_kinematics_geometry_is_numpy_and_rates_are_finite_differences():
    kinematics = compiled(formulas.wire_kinematics)
    for _ in range(20):
        motion = _Motion(RNG)
        out = np.empty((formulas.WIRE_KINEMATICS_ROWS, M))
        assert kinematics(motion.p0, motion.R0, motion.V, motion.A, RIG.attachments,
                          RIG.pulleys, out) == -1
        r, L, lengths, u, J = _numpy_geometry(motion.p0, motion.R0)
        np.testing.assert_allclose(out[0:3], r.T, atol=1e-15)
        np.testing.assert_allclose(out[3:6], L.T, atol=1e-15)
        np.testing.assert_allclose(out[6], lengths, rtol=1e-15)
        np.testing.assert_allclose(out[7:13], J, atol=1e-15)
        h = 1e-5
        (pm, Rm), (pp, Rp) = motion.pose(-h), motion.pose(h)
        l_m, l_p = _numpy_geometry(pm, Rm)[2], _numpy_geometry(pp, Rp)[2]
        J_m, J_p = _numpy_geometry(pm, Rm)[4], _numpy_geometry(pp, Rp)[4]
        np.testing.assert_allclose(out[13], (l_p - l_m) / (2 * h), rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(out[14], (l_p - 2 * lengths + l_m) / h ** 2, rtol=1e-3,
                                   atol=1e-4)
        np.testing.assert_allclose(out[15:21], (J_p - J_m) / (2 * h), rtol=1e-6, atol=1e-8)


def test_wire_kinematics_names_the_wire_on_its_pulley():
    x = _random_state(RNG, 0.0)
    R = _drake_rotation(x[3:7])
    pulleys = np.array(RIG.pulleys, float)
    pulleys[3] = x[:3] + R @ RIG.attachments[3]
    out = np.empty((formulas.WIRE_GEOMETRY_ROWS, M))
    assert compiled(formulas.wire_kinematics)(x[:3], R, np.zeros(6), np.zeros(6),
                                              RIG.attachments, pulleys, out) == 3
    wires = wire_constants(RIG).copy()
    wires[:, 3:6] = pulleys
    lengths = np.empty(M)
    assert compiled(formulas.wire_lengths)(x, wires, lengths) == 3
    x[0] = np.nan
    assert compiled(formulas.wire_lengths)(x, wire_constants(RIG), lengths) == 0
    assert np.isnan(lengths).all()


# ---- elastic wires (docs/model.md §6) -----------------------------------------------------

@pytest.mark.parametrize("damping", [0.0, 300.0])
def test_wire_forces_are_the_tension_law_and_J_t_by_numpy(damping):
    wires = wire_constants(RIG, damping=np.full(M, damping))
    l0_ref = wires[:, 9]
    slack_seen = clipped_seen = 0
    for _ in range(200):
        x = _random_state(RNG)
        theta, theta_dot = RNG.normal(scale=0.3, size=M), RNG.normal(scale=5.0, size=M)
        t, wrench, slack, l = np.empty(M), np.empty(6), np.empty(M), np.empty(M)
        assert compiled(formulas.wire_forces)(x, np.r_[theta, theta_dot], wires, t, wrench,
                                              slack, l) == -1
        _, _, lengths, _, J = _numpy_geometry(x[:3], _drake_rotation(x[3:7]))
        np.testing.assert_allclose(l, lengths, rtol=1e-14)
        same = np.empty(M)
        compiled(formulas.wire_lengths)(x, wires, same)
        np.testing.assert_array_equal(l, same)   # the one wire_length output, either way
        l0 = l0_ref - RIG.r * theta
        stretch_rate = -J.T @ x[7:13] + RIG.r * theta_dot
        law = RIG.ea / l0 * (lengths - l0) + damping * stretch_rate
        t_ref = np.where(lengths > l0, np.maximum(law, 0.0), 0.0)
        np.testing.assert_allclose(t, t_ref, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(wrench, J @ t_ref, rtol=1e-12, atol=1e-8)
        np.testing.assert_array_equal(slack, (lengths <= l0).astype(float))
        slack_seen += int(slack.sum())
        clipped_seen += int(np.sum((t == 0.0) & (slack == 0.0)))
    assert slack_seen > 0
    if damping > 0:
        assert clipped_seen > 0   # damping pushing a taut wire below zero: clipped


def test_wire_forces_report_the_first_impossible_reel_angle():
    wires = wire_constants(RIG)
    drive = np.zeros(2 * M)
    drive[[2, 5]] = wires[[2, 5], 9] / RIG.r[[2, 5]] + 1.0   # l0 < 0
    out = np.empty(M), np.empty(6), np.empty(M), np.empty(M)
    x = _random_state(RNG, 0.0)
    assert compiled(formulas.wire_forces)(x, drive, wires, *out) == 2
    assert out[0][2] == 0.0 and out[0][5] == 0.0
    lengths = np.empty(M)
    compiled(formulas.wire_lengths)(x, wires, lengths)
    np.testing.assert_array_equal(out[3], lengths)   # every length, the impossible wires' too


# ---- the rigid body (docs/model.md §4) -----------------------------------------------------

def test_rigid_body_rates_are_newton_euler_by_numpy():
    body = body_constants(RIG)
    lam = 10.0
    m, c_B = RIG.mass, np.asarray(RIG.com, float)
    I_c = np.asarray(RIG.inertia_com, float)
    for _ in range(100):
        x = _random_state(RNG)
        wire, aero = RNG.normal(scale=50.0, size=6), RNG.normal(scale=5.0, size=6)
        out = np.empty(13)
        n2 = compiled(formulas.rigid_body_rates)(x, wire, aero, body, lam, out)
        q, w = x[3:7], x[10:13]
        assert n2 == pytest.approx(q @ q, rel=1e-15)
        # Newton-Euler through C in world coordinates, written here with numpy.
        R = _drake_rotation(q)
        f, m_o = wire[:3] + aero[:3], wire[3:] + aero[3:]
        r_c = R @ c_B
        I_cW = R @ I_c @ R.T
        alpha = np.linalg.solve(I_cW, m_o - np.cross(r_c, f) - np.cross(w, I_cW @ w))
        a_o = f / m + RIG.gravity - np.cross(alpha, r_c) - np.cross(w, np.cross(w, r_c))
        # 1/2 (0, w) (x) q as a 4x4 matrix.
        Omega = 0.5 * np.array([[0, -w[0], -w[1], -w[2]], [w[0], 0, -w[2], w[1]],
                                [w[1], w[2], 0, -w[0]], [w[2], -w[1], w[0], 0]])
        q_dot = Omega @ q + lam * (1.0 - q @ q) * q
        np.testing.assert_allclose(out, np.concatenate([x[7:10], q_dot, a_o, alpha]),
                                   rtol=1e-11, atol=1e-10)


# ---- drives, bounds, reference, servo (docs/model.md §5, §8.1, §9) -----------------------------

def test_drive_rates_are_eq_12_with_saturation():
    drives = drive_constants(RIG)
    a, c, r = np.asarray(RIG.a), np.asarray(RIG.c), np.asarray(RIG.r)
    saturated_seen = 0
    for _ in range(50):
        x = RNG.normal(size=3 * M)
        tau = RNG.normal(scale=20.0, size=M)
        t = RNG.uniform(0, 900, M)
        out = np.empty(3 * M)
        compiled(formulas.drive_rates)(x, tau, t, drives, out)
        tau_sat = np.clip(tau, RIG.tau_min, RIG.tau_max)
        np.testing.assert_allclose(out[:M], x[M:2 * M], rtol=0, atol=0)
        np.testing.assert_allclose(out[M:2 * M], (tau_sat - c * x[M:2 * M] - r * t) / a,
                                   rtol=1e-12)
        np.testing.assert_array_equal(out[2 * M:], (tau != tau_sat).astype(float))
        saturated_seen += int(out[2 * M:].sum())
    assert saturated_seen > 10


def test_tension_bounds_are_eq_20():
    limits = [np.asarray(getattr(RIG, k), float)
              for k in ("a", "c", "r", "tau_min", "tau_max", "t_min", "t_max")]
    a, c, r, tau_min, tau_max, t_min, t_max = limits
    th_d, th_dd = RNG.normal(scale=50.0, size=M), RNG.normal(scale=5000.0, size=M)
    th_dd[0] = 15000.0   # a theta_ddot alone takes 11 of the 15.8 N m: the torque limit binds
    eta, phi = np.empty(M), np.empty(M)
    compiled(formulas.tension_bounds)(th_d, th_dd, *limits, eta, phi)
    drive = a * th_dd + c * th_d
    np.testing.assert_allclose(phi, np.minimum(t_max, (tau_max - drive) / r), rtol=1e-13)
    np.testing.assert_allclose(eta, np.maximum(t_min, (tau_min - drive) / r), rtol=1e-13)
    assert phi[0] < t_max[0] and np.any(phi == t_max)
    th_d[3] = np.nan                                  # NaN in, NaN out (as numpy's min/max)
    compiled(formulas.tension_bounds)(th_d, th_dd, *limits, eta, phi)
    assert np.isnan(eta[3]) and np.isnan(phi[3]) and np.isfinite(np.delete(eta, 3)).all()


def test_held_joint_reference_is_the_taylor_hold_pre_stretched():
    l0_ref = wire_constants(RIG)[:, 9]
    consts = np.ascontiguousarray(np.column_stack([RIG.ea, RIG.r, l0_ref]))
    for _ in range(20):
        held = np.concatenate([l0_ref + RNG.normal(scale=0.01, size=M),
                               RNG.normal(scale=0.1, size=M), RNG.normal(size=M), [0.37]])
        tau, t = RNG.uniform(0, 0.01), RNG.uniform(0, 800, M)
        out, lengths_out = np.empty(3 * M), np.empty(M)
        compiled(formulas.held_joint_reference)(held, tau, t, consts, out, lengths_out)
        l, ld, ldd = held[:M], held[M:2 * M], held[2 * M:3 * M]
        length = l + ld * tau + 0.5 * ldd * tau ** 2
        rate = ld + ldd * tau
        scale = RIG.ea / (RIG.ea + t)
        np.testing.assert_allclose(out[:M], (l0_ref - length * scale) / RIG.r, rtol=1e-12)
        np.testing.assert_allclose(out[M:2 * M], -rate * scale / RIG.r, rtol=1e-12)
        np.testing.assert_allclose(out[2 * M:3 * M], -ldd * scale / RIG.r, rtol=1e-12)
        np.testing.assert_allclose(lengths_out, length, rtol=1e-14)
        # At tau = 0 the hold is the reference of the sampled lengths themselves.
        direct = np.empty(3 * M)
        compiled(formulas.joint_reference)(l, ld, ldd, t, consts, direct)
        compiled(formulas.held_joint_reference)(held, 0.0, t, consts, out, lengths_out)
        np.testing.assert_allclose(out, direct, rtol=1e-15)


def test_joint_angles_make_the_tension_law_give_the_tension_back():
    """theta_d from joint_angles, then the tension law at that reel angle: T again."""
    for _ in range(20):
        length, t = RNG.uniform(0.3, 0.9), RNG.uniform(0.0, 1200.0)
        theta, _, _ = formulas.joint_angles(length, 0.0, 0.0, t, 94247.0, 0.01, 0.61)
        l0 = 0.61 - 0.01 * theta
        assert formulas.wire_tension(length - l0, 0.0, l0, 94247.0, 0.0) == pytest.approx(
            t, rel=1e-9, abs=1e-9)


# ---- Eq. 19 wrenches (docs/model.md §9.3) --------------------------------------------------

def test_feedforward_wrench_is_gravity_minus_the_inertial_wrench():
    from cdpr_drake.model.dynamics import inertia_constants

    inertia = inertia_constants(RIG)
    for _ in range(20):
        R = _drake_rotation(RNG.normal(size=4))
        V, A = RNG.normal(size=6), RNG.normal(size=6)
        g, w, F = np.empty(6), np.empty(6), np.empty(6)
        Rt = formulas.matrix_tuple(R)
        formulas.gravity_wrench(Rt, inertia, g)
        formulas.inertial_wrench(Rt, V, A, inertia, w)
        compiled(formulas.feedforward_wrench)(R, V, A, inertia, F)
        np.testing.assert_allclose(F, g - w, rtol=1e-13, atol=1e-13)
        # The weight by hand: [m g; (R c) x m g].
        mg = RIG.mass * RIG.gravity
        np.testing.assert_allclose(g, np.r_[mg, np.cross(R @ RIG.com, mg)], rtol=1e-14)


# ---- stiffness (docs/model.md §7) ----------------------------------------------------------

def test_diagonal_stiffness_is_the_diagonal_of_the_full_matrix():
    for _ in range(20):
        x = _random_state(RNG)
        r, _, lengths, u, _ = _numpy_geometry(x[:3], _drake_rotation(x[3:7]))
        t = RNG.uniform(10, 1200, M)
        K = np.empty((6, 6))
        compiled(formulas.stiffness_matrix)(r, u, lengths, RIG.ea, t, K)
        offset, slope = np.empty(6), np.empty((6, M))
        compiled(formulas.diagonal_stiffness)(r, u, lengths, RIG.ea, offset, slope)
        np.testing.assert_allclose(offset + slope @ t, np.diag(K), rtol=1e-12)
        weights = RNG.uniform(0, 1, 6)
        s = np.empty(M)
        const = compiled(formulas.stiffness_objective)(r, u, lengths, RIG.ea, weights, True, s)
        np.testing.assert_allclose(const + s @ t, np.sum(weights * np.diag(K) / offset),
                                   rtol=1e-12)
        const = compiled(formulas.stiffness_objective)(r, u, lengths, RIG.ea, weights, False, s)
        np.testing.assert_allclose(const + s @ t, weights @ np.diag(K), rtol=1e-12)


# ---- numba and Python run the same source alike --------------------------------------------

def _cases(rng):
    """(formula, arguments, indices of output arguments) at random inputs."""
    x = _random_state(rng, 3.0)
    R = _drake_rotation(x[3:7])
    model = compile_aero_model(QuasiSteadyWind())
    drive = np.r_[rng.normal(scale=0.3, size=M), rng.normal(scale=5, size=M)]
    t = rng.uniform(0, 900, M)
    r, _, lengths, u, _ = _numpy_geometry(x[:3], R)
    return [
        (formulas.wire_forces, [x, drive, wire_constants(RIG, damping=np.full(M, 300.0)),
                                np.empty(M), np.empty(6), np.empty(M), np.empty(M)],
         (3, 4, 5, 6)),
        (formulas.wire_lengths, [x, wire_constants(RIG), np.empty(M)], (2,)),
        (formulas.wire_kinematics, [x[:3], R, x[7:13], rng.normal(size=6), RIG.attachments,
                                    RIG.pulleys, np.empty((21, M))], (6,)),
        (formulas.rigid_body_rates, [x, rng.normal(size=6), rng.normal(size=6),
                                     body_constants(RIG), 10.0, np.empty(13)], (5,)),
        (formulas.drive_rates, [rng.normal(size=3 * M), rng.normal(scale=20, size=M), t,
                                drive_constants(RIG), np.empty(3 * M)], (4,)),
        (formulas.applied_torque, [rng.normal(scale=20, size=M), drive_constants(RIG),
                                   np.empty(M), np.empty(M)], (2, 3)),
        (formulas.servo_torque, [rng.normal(size=3 * M), rng.normal(size=2 * M), t,
                                 rng.uniform(0.1, 10, (M, 5)), True, np.empty(M)], (5,)),
        (formulas.aero_wrench, [x, rng.normal(size=3), *formula_arrays(model), MIN_AIRSPEED,
                                np.empty(6)], (6,)),
        (formulas.roll_pitch_yaw, [x[3:7], np.empty(3)], (1,)),
        (formulas.stiffness_matrix, [r, u, lengths, RIG.ea, t, np.empty((6, 6))], (5,)),
    ]


def test_every_formula_compiled_equals_the_same_source_uncompiled():
    rng = np.random.default_rng(3)
    for k in range(30):
        for formula, args, outputs in _cases(rng):
            a = [v.copy() if isinstance(v, np.ndarray) else v for v in args]
            b = [v.copy() if isinstance(v, np.ndarray) else v for v in args]
            ra, rb = compiled(formula)(*a), formula(*b)
            assert ra == rb or (np.isnan(ra) and np.isnan(rb)), formula.__name__
            for i in outputs:
                np.testing.assert_allclose(a[i], b[i], rtol=1e-13, atol=1e-12,
                                           err_msg=formula.__name__)


def test_formulas_on_autodiff_carry_derivatives_equal_to_finite_differences():
    """wire_forces on AutoDiffXd (the uncompiled source): values equal to the compiled float
    run, gradients equal to central differences of it."""
    wires = wire_constants(RIG, damping=np.full(M, 300.0))
    forces = compiled(formulas.wire_forces)
    x = _random_state(RNG, 0.2)
    drive = np.r_[np.full(M, 1e-3), np.zeros(M)]
    z = np.r_[x, drive]

    def f(zz):
        t, w, s, l = np.empty(M), np.empty(6), np.empty(M), np.empty(M)
        forces(zz[:13], zz[13:], wires, t, w, s, l)
        return np.r_[t, w]

    zad = InitializeAutoDiff(z).ravel()
    t, w, s, l = (np.empty(n, dtype=object) for n in (M, 6, M, M))
    formulas.wire_forces(zad[:13], zad[13:], wires, t, w, s, l)
    y = np.array([v if isinstance(v, AutoDiffXd) else AutoDiffXd(v) for v in np.r_[t, w]])
    np.testing.assert_allclose(ExtractValue(y).ravel(), f(z), rtol=1e-13)
    h = 1e-7
    fd = np.column_stack([(f(z + h * e) - f(z - h * e)) / (2 * h) for e in np.eye(z.size)])
    grad = np.array([np.pad(v.derivatives(), (0, z.size - v.derivatives().size)) for v in y])
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-4 * np.abs(fd).max())


# ---- the cache rule --------------------------------------------------------------------------

def test_compiled_code_lives_in_modules_that_import_only_what_is_compiled_together():
    """numba's disk cache notices a change only in a compiled function's own file: a compiled
    function must not call one from another module of the package unless both files stamp each
    other's caches (scalars.COMPILED_TOGETHER), or an edit there would run stale code. So only
    formulas.py and numerics.py define compiled code (scalars.py compiles formulas' own
    functions), formulas.py imports no other module of the package, and numerics.py imports
    formulas.py alone."""
    package = pathlib.Path(formulas.__file__).parent
    compiling = set()
    for path in package.rglob("*.py"):
        text = path.read_text()
        if "njit" in text or "register_jitable" in text or "@overload" in text:
            compiling.add(path.relative_to(package).as_posix())
    assert compiling == {"formulas.py", "numerics.py", "scalars.py"}
    together = {pathlib.Path(p).name for p in scalars.COMPILED_TOGETHER}
    assert together == {"formulas.py", "numerics.py"}
    allowed = {"formulas.py": set(), "numerics.py": {"cdpr_drake.model.formulas"}}
    for name, may_import in allowed.items():
        for node in ast.walk(ast.parse((package / name).read_text())):
            if isinstance(node, ast.ImportFrom):
                module = node.module or ""
                if module == "cdpr_drake.model" and all(a.name == "formulas" for a in node.names):
                    module = "cdpr_drake.model.formulas"
                assert not module.startswith("cdpr_drake") or module in may_import, (name, module)
            if isinstance(node, ast.Import):
                assert not any(a.name.startswith("cdpr_drake") for a in node.names), name


def test_functions_on_arrays_promote_integers_and_lists_to_compiled_float():
    """Integer or list inputs are floats (compiled, float64 out), not object arrays; only
    AutoDiffXd or Expression entries take the uncompiled route."""
    from cdpr_drake.model import aero, dynamics
    from cdpr_drake.systems.controller import PdController

    a = dynamics.inertial_wrench(RIG, np.eye(3, dtype=int), [0] * 6, [0, 0, 1, 0, 0, 0])
    assert a.dtype == np.float64
    np.testing.assert_allclose(a[:3], [0.0, 0.0, RIG.mass], rtol=1e-15)
    assert dynamics.feedforward_external_wrench(RIG, np.eye(3), [0] * 6, [0] * 6).dtype == float
    state = aircraft_state_vector(RIG.home_position, np.zeros(3))
    model = compile_aero_model(QuasiSteadyWind())
    assert aero.aero_wrench(model, state, [0, 0, 0]).dtype == np.float64
    servo = PdController(RIG)
    tau = servo.torque(np.zeros(3 * M, dtype=int), None, np.r_[np.full(M, 0.0123), np.zeros(M)])
    np.testing.assert_allclose(tau, -np.array([10, 10] + [5.5] * 6) * 0.0123, rtol=1e-14)
    ad = servo.torque(np.zeros(3 * M), None,
                      np.r_[[AutoDiffXd(0.0123, [1.0])] * M, np.zeros(M)].astype(object))
    assert ad.dtype == object and ad[0].derivatives()[0] == -10.0


def test_rpy_rotation_and_the_pose_loops_are_drakes():
    rpy = RNG.uniform(-3.0, 3.0, size=(50, 3))
    R = np.empty((50, 3, 3))
    formulas.rotations_of_rpy(rpy, R)
    q = RNG.normal(size=(50, 4))
    Rq = np.empty((50, 3, 3))
    formulas.rotations_of_quaternions(q, Rq)
    for k in range(50):
        np.testing.assert_allclose(R[k], RollPitchYaw(rpy[k]).ToRotationMatrix().matrix(),
                                   atol=1e-15)
        np.testing.assert_allclose(np.array(formulas.rpy_rotation(*rpy[k])).reshape(3, 3),
                                   R[k], atol=0)
        np.testing.assert_allclose(Rq[k], _drake_rotation(q[k]), atol=1e-15)


@pytest.mark.parametrize("n", [1, 2, 7])
def test_interpolate_rows_is_numpys_interp_with_held_ends(n):
    xp = np.sort(RNG.uniform(0, 10, n)) + np.arange(n) * 1e-3
    table = RNG.normal(size=(6, n))
    out = np.empty(6)
    for x in np.r_[xp, xp - 0.3, xp + 0.2, -5.0, 50.0]:
        compiled(formulas.interpolate_rows)(x, xp, table, out)
        np.testing.assert_allclose(out, [np.interp(x, xp, row) for row in table], rtol=1e-14,
                                   atol=1e-14)
    if n > 1:
        x = AutoDiffXd(0.5 * (xp[0] + xp[1]), [1.0])
        ad = np.empty(6, dtype=object)
        formulas.interpolate_rows(x, xp, table, ad)
        np.testing.assert_allclose([v.derivatives()[0] for v in ad],
                                   (table[:, 1] - table[:, 0]) / (xp[1] - xp[0]), rtol=1e-12)


# ---- measuring the load from the wire tensions (docs/model.md §14) -------------------------

def _pose(rng, scale=1.0):
    p = RIG.home_position + rng.normal(scale=0.01 * scale, size=3)
    return p, RollPitchYaw(*rng.normal(scale=0.1 * scale, size=3)).ToRotationMatrix().matrix()


def _fk(p0, R0, lengths, tolerance=1e-13, max_iterations=30, compile_it=True):
    fk = compiled(formulas.forward_kinematics_least_squares) if compile_it else \
        formulas.forward_kinematics_least_squares
    dtype = object if lengths.dtype == object else float
    p, R = np.empty(3, dtype), np.empty((3, 3), dtype)
    code = fk(np.asarray(p0), np.asarray(R0), lengths, RIG.attachments, RIG.pulleys, tolerance,
              max_iterations, np.empty((13, M), dtype), np.empty((6, 7), dtype), np.zeros(6),
              p, R)
    return code, p, R


def test_rotation_exp_log_and_quaternion_are_drakes():
    from pydrake.common.eigen_geometry import AngleAxis

    rng = np.random.default_rng(14)
    for scale in (1e-12, 1e-9, 1e-3, 0.5, 2.5):
        w = rng.normal(size=3)
        w *= scale / np.linalg.norm(w)
        R = np.array(compiled(formulas.rotation_exp)(*w)).reshape(3, 3)
        expected = RotationMatrix(AngleAxis(np.linalg.norm(w), w / np.linalg.norm(w))).matrix()
        np.testing.assert_allclose(R, expected, atol=1e-15)
        np.testing.assert_allclose(compiled(formulas.rotation_log)(tuple(expected.ravel())), w,
                                   rtol=1e-9, atol=1e-17)
        q = np.empty(4)
        compiled(formulas.rotation_quaternion)(expected, q)
        drake_q = RotationMatrix(expected).ToQuaternion().wxyz()
        np.testing.assert_allclose(q, drake_q * np.sign(drake_q[0]), atol=1e-15)
    for rpy in ([3.0, 0.1, -3.0], [0.1, 1.5, 0.2], [-2.9, -0.3, 1.4]):   # every Shepperd branch
        R = RollPitchYaw(rpy).ToRotationMatrix().matrix()
        q = np.empty(4)
        compiled(formulas.rotation_quaternion)(R, q)
        assert q[0] >= 0
        np.testing.assert_allclose(_drake_rotation(q), R, atol=1e-15)
    # At w = 0 the AutoDiffXd derivative of exp is the skew matrix of the seed (no 0/0).
    w = InitializeAutoDiff(np.zeros(3)).ravel()
    dR = ExtractGradient(np.array(formulas.rotation_exp(*w)))
    skews = [np.array(formulas.skew(*e)) for e in np.eye(3)]
    np.testing.assert_allclose(dR, np.column_stack(skews), atol=1e-15)


def test_forward_kinematics_least_squares_fits_consistent_and_inconsistent_lengths():
    """Consistent lengths: the pose they come from. Inconsistent ones: the least-squares
    optimum, J e = 0, the point scipy's least_squares finds."""
    from scipy.optimize import least_squares

    from cdpr_drake.model.kinematics import wire_geometry
    from rotations import exp_so3 as _exp_so3

    rng = np.random.default_rng(9)
    for _ in range(5):
        p_true, R_true = _pose(rng)
        lengths = wire_geometry(RIG, p_true, R_true).lengths
        code, p, R = _fk(RIG.home_position, np.eye(3), lengths)
        assert code > 0
        np.testing.assert_allclose(p, p_true, atol=1e-12)
        np.testing.assert_allclose(R, R_true, atol=1e-12)
        # Warm-started from a pose 0.1 mm away it takes a few steps.
        assert 0 < _fk(p_true + 1e-4, R_true, lengths)[0] <= 4
        noisy = lengths + rng.normal(scale=2e-5, size=M)
        code, p, R = _fk(p_true, R_true, noisy)
        assert code > 0
        geo = wire_geometry(RIG, p, R)
        e = geo.lengths - noisy
        assert np.max(np.abs(e)) > 1e-6                       # a real residual, and yet
        np.testing.assert_allclose(geo.J @ e, 0.0, atol=1e-15)  # the normal equations hold

        def residual(x):
            return wire_geometry(RIG, p_true + x[:3], _exp_so3(x[3:]) @ R_true).lengths - noisy

        fit = least_squares(residual, np.zeros(6), xtol=1e-15, ftol=1e-15, gtol=1e-15)
        np.testing.assert_allclose(p, p_true + fit.x[:3], atol=1e-10)


def test_forward_kinematics_least_squares_reports_failures():
    lengths = np.full(M, 5.0)     # far longer than the rig: no pose fits
    code, _, _ = _fk(RIG.home_position, np.eye(3), lengths, max_iterations=3)
    assert code == formulas.FK_NOT_CONVERGED or code == formulas.FK_SINGULAR or code <= -3
    # A seed with an attachment on its pulley: wire w1's pulley is at the origin.
    p_on_pulley = -np.eye(3) @ RIG.attachments[0] + RIG.pulleys[0]
    code, _, _ = _fk(p_on_pulley, np.eye(3), np.full(M, 0.5))
    assert code == -3 - 0


def test_forward_kinematics_least_squares_in_autodiff_is_the_implicit_function_derivative():
    """d pose / d lengths at a consistent fit is (J^T)^+ with a minus: l(pose) = lengths and
    dl = -J^T [dp; dtheta], so [dp; dtheta] = -(J J^T)^-1 J dl."""
    from cdpr_drake.model.kinematics import wire_geometry

    rng = np.random.default_rng(21)
    p_true, R_true = _pose(rng)
    geo = wire_geometry(RIG, p_true, R_true)
    lengths = InitializeAutoDiff(geo.lengths).ravel()
    code, p, R = _fk(p_true + 1e-4, R_true, lengths, compile_it=False)
    assert code > 0
    np.testing.assert_allclose(ExtractValue(p).ravel(), p_true, atol=1e-12)
    J = geo.J
    expected = -np.linalg.solve(J @ J.T, J)
    np.testing.assert_allclose(ExtractGradient(p), expected[:3], rtol=0, atol=1e-9)
    # The rotation's derivative: dR = [dtheta]x R.
    dR = ExtractGradient(R.ravel())
    for k in range(M):
        np.testing.assert_allclose(dR[:, k].reshape(3, 3),
                                   np.array(formulas.skew(*expected[3:, k])).reshape(3, 3) @ R_true,
                                   atol=1e-9)


def test_reconstructed_lengths_are_the_elastic_wires_geometric_lengths():
    """From the ElasticWires block's own tensions and the drive angles, l0 (1 + t / EA) is
    the geometric length; without the stretch it is short by t l0 / EA."""
    from cdpr_drake.systems.wires import ElasticWires

    rng = np.random.default_rng(5)
    wires = ElasticWires(RIG)
    ctx = wires.CreateDefaultContext()
    x = aircraft_state_vector(RIG.home_position + rng.normal(scale=1e-4, size=3),
                              rng.normal(scale=1e-4, size=3))
    theta = rng.uniform(0.1, 0.6, M)           # reeled in 1-6 mm: every wire taut
    wires.GetInputPort("aircraft_state").FixValue(ctx, x)
    wires.GetInputPort("drive_state").FixValue(ctx, np.r_[theta, np.zeros(M)])
    t = wires.GetOutputPort("wire_tension").Eval(ctx)
    assert np.all(t > 10)
    constants = np.column_stack([RIG.ea, RIG.r, wires.unstretched_length_at_zero])
    out = np.empty(M)
    compiled(formulas.reconstructed_wire_lengths)(theta, t, constants, True, out)
    np.testing.assert_allclose(out, wires.GetOutputPort("wire_length").Eval(ctx), rtol=1e-14)
    compiled(formulas.reconstructed_wire_lengths)(theta, t, constants, False, out)
    l0 = wires.unstretched_lengths(theta)
    np.testing.assert_allclose(out, l0, rtol=1e-15)


def test_aero_load_estimate_returns_the_wrench_the_plant_was_given():
    """The plant block (Newton-Euler solved through the centre of gravity, checked against
    MultibodyPlant) accelerates the body under wires J t plus an aerodynamic wrench W; the
    estimate from t at that pose, velocity and acceleration is W."""
    from cdpr_drake.model.dynamics import inertia_constants
    from cdpr_drake.model.kinematics import wire_geometry
    from cdpr_drake.systems.aircraft import AircraftPlant

    rng = np.random.default_rng(8)
    plant = AircraftPlant(RIG)
    for _ in range(4):
        p, R = _pose(rng)
        v, w = rng.normal(scale=0.2, size=3), rng.normal(scale=1.0, size=3)
        t = rng.uniform(10, 1200, M)
        W = rng.normal(scale=[5, 5, 20, 0.5, 0.5, 0.5])
        ctx = plant.CreateDefaultContext()
        plant.set_aircraft_state(ctx, p, RotationMatrix(R), v, w)
        plant.GetInputPort("wire_wrench").FixValue(ctx, wire_geometry(RIG, p, R).J @ t)
        plant.GetInputPort("aero_wrench").FixValue(ctx, W)
        A = plant.EvalTimeDerivatives(ctx).CopyToVector()[7:13]
        out = np.empty(6)
        bad = compiled(formulas.aero_load_estimate)(p, R, np.r_[v, w], A, t, RIG.attachments,
                                                    RIG.pulleys, inertia_constants(RIG),
                                                    np.empty((13, M)), out)
        assert bad == -1
        np.testing.assert_allclose(out, W, rtol=1e-9, atol=1e-9)


def test_strain_gauge_and_encoder_samples_by_hand():
    rng = np.random.default_rng(2)
    gauges = np.column_stack([rng.uniform(0, 0.9, M), 1 + rng.normal(scale=0.01, size=M),
                              rng.normal(size=M), rng.uniform(0, 2, M)])
    t, y0, n = rng.uniform(10, 1000, M), rng.uniform(10, 1000, M), rng.normal(size=M)
    y, reading = np.empty(M), np.empty(M)
    compiled(formulas.strain_gauge_sample)(t, y0, n, gauges, y, reading)
    a = gauges[:, 0]
    np.testing.assert_allclose(y, a * y0 + (1 - a) * t, rtol=1e-15)
    np.testing.assert_allclose(reading, gauges[:, 1] * y + gauges[:, 2] + gauges[:, 3] * n,
                               rtol=1e-15)
    step = 2 * np.pi / 4096
    encoders = np.column_stack([np.r_[np.full(M - 1, step), 0.0], rng.normal(scale=0.01, size=M)])
    drive = np.r_[rng.uniform(-3, 3, M), rng.normal(size=M)]
    out = np.empty(M)
    compiled(formulas.encoder_sample)(drive, encoders, out)
    x = drive[:M] + encoders[:, 1]
    np.testing.assert_allclose(out[:-1], np.round(x[:-1] / step) * step, rtol=0, atol=1e-15)
    assert np.all(np.abs(out[:-1] - x[:-1]) <= step / 2 + 1e-15)
    assert out[-1] == x[-1]                                   # no quantisation


def test_accelerometer_reading_is_drakes_rotation_of_the_specific_force_and_inverts():
    """f_B = R^T (a - g), alpha_B = R^T alpha with Drake's Quaternion -> RotationMatrix (an
    unnormalised quaternion reads as its direction); acceleration_from_reading at the same R
    gives [a; alpha] back. Compiled and as written agree."""
    rng = np.random.default_rng(7)
    g = np.array([0.0, 0.0, -9.81])
    for _ in range(5):
        q = rng.normal(size=4)
        acceleration = rng.normal(scale=3.0, size=6)
        R = RotationMatrix(Quaternion(q / np.linalg.norm(q))).matrix()
        reading = np.empty(6)
        compiled(formulas.accelerometer_reading)(2.5 * q, acceleration, g, reading)
        np.testing.assert_allclose(reading[:3], R.T @ (acceleration[:3] - g), atol=1e-13)
        np.testing.assert_allclose(reading[3:], R.T @ acceleration[3:], atol=1e-13)
        python = np.empty(6)
        formulas.accelerometer_reading(2.5 * q, acceleration, g, python)
        np.testing.assert_allclose(python, reading, atol=1e-14)
        back = np.empty(6)
        compiled(formulas.acceleration_from_reading)(R, reading, g, back)
        np.testing.assert_allclose(back, acceleration, atol=1e-13)
    # At rest the accelerometer reads -g in body axes (1 g up when level).
    level = np.empty(6)
    compiled(formulas.accelerometer_reading)(np.array([1.0, 0, 0, 0]), np.zeros(6), g, level)
    np.testing.assert_array_equal(level, [0, 0, 9.81, 0, 0, 0])


def test_filtered_motion_difference_by_hand():
    """Constant velocity and angular velocity: the raw difference is exact; the low-passes
    follow y_k = a y_(k-1) + (1 - a) x_k, so from V_prev = 0 the velocity is (1 - a) V and
    the acceleration (1 - a)^2 V / T."""
    from rotations import exp_so3 as _exp_so3

    v, w, T = np.array([0.1, -0.2, 0.05]), np.array([0.3, -1.1, 0.4]), 0.002
    p_prev, R_prev = _pose(np.random.default_rng(4))
    p, R = p_prev + v * T, _exp_so3(w * T) @ R_prev
    for a in (0.0, 0.7):
        V, A = np.empty(6), np.empty(6)
        compiled(formulas.filtered_motion_difference)(p, R, p_prev, R_prev, np.zeros(6),
                                                      np.zeros(6), a, T, V, A)
        np.testing.assert_allclose(V, (1 - a) * np.r_[v, w], rtol=1e-9)
        np.testing.assert_allclose(A, (1 - a) ** 2 * np.r_[v, w] / T, rtol=1e-9)


def test_the_load_formulas_compiled_equal_the_same_source_uncompiled():
    from cdpr_drake.model.dynamics import inertia_constants

    rng = np.random.default_rng(6)
    p, R = _pose(rng)
    t = rng.uniform(10, 1000, M)
    cases = [
        (formulas.aero_load_estimate, [p, R, rng.normal(size=6), rng.normal(size=6), t,
                                       RIG.attachments, RIG.pulleys, inertia_constants(RIG),
                                       np.empty((13, M)), np.empty(6)], (9,)),
        (formulas.forward_kinematics_least_squares,
         [RIG.home_position, np.eye(3), rng.uniform(0.45, 0.8, M), RIG.attachments, RIG.pulleys,
          1e-12, 20, np.empty((13, M)), np.empty((6, 7)), np.zeros(6), np.empty(3),
          np.empty((3, 3))], (10, 11)),
        (formulas.filtered_motion_difference, [p, R, p + 1e-4, np.eye(3), rng.normal(size=6),
                                               rng.normal(size=6), 0.3, 0.002, np.empty(6),
                                               np.empty(6)], (8, 9)),
        (formulas.reconstructed_wire_lengths, [rng.normal(size=M), t, np.column_stack(
            [RIG.ea, RIG.r, rng.uniform(0.4, 0.8, M)]), True, np.empty(M)], (4,)),
    ]
    for formula, args, outputs in cases:
        a = [v.copy() if isinstance(v, np.ndarray) else v for v in args]
        b = [v.copy() if isinstance(v, np.ndarray) else v for v in args]
        assert compiled(formula)(*a) == formula(*b), formula.__name__
        for i in outputs:
            np.testing.assert_allclose(a[i], b[i], rtol=1e-12, atol=1e-13,
                                       err_msg=formula.__name__)
