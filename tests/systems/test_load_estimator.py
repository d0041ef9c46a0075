"""AeroLoadEstimator: both pose sources against states built by hand, the stretch
compensation and the pose sensitivity of docs/model.md §14 against cdpr_drake.model.stiffness's K_g,
AutoDiffXd derivatives against finite differences, and the errors it names."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.math import RollPitchYaw

from cdpr_drake import MinTensionCriterion, StiffnessCriterion, distribute_tensions, load_rig
from cdpr_drake.model.kinematics import wire_geometry
from cdpr_drake.model.stiffness import geometric_stiffness
from cdpr_drake.systems.load_estimator import (
    AeroLoadEstimator, AeroLoadEstimator_, DesiredPose, ForwardKinematicsPose)
from cdpr_drake.systems.wires import home_wire_lengths
from cdpr_drake.model.trajectory import PitchRamp

RIG = load_rig()
M = RIG.num_wires
L0_REF = home_wire_lengths(RIG)
G = np.array([0.0, 0.0, -9.81])


def _motion(p, R, V=np.zeros(6), A=np.zeros(6)):
    return np.r_[p, RollPitchYaw(R).ToQuaternion().wxyz(), V, A]


def _measurements(p, R, t):
    """Motor angles that make the wires carry t at the pose (p, R), written out here:
    l0 = l EA / (EA + t) and theta = (l0_ref - l0) / r (docs/model.md §6)."""
    lengths = np.linalg.norm(RIG.pulleys - p - RIG.attachments @ R.T, axis=1)
    return (L0_REF - lengths * RIG.ea / (RIG.ea + t)) / RIG.r


def _run(estimator, tension, angle, motion, acceleration=None):
    ctx = estimator.CreateDefaultContext()
    estimator.GetInputPort("measured_tension").FixValue(ctx, tension)
    if estimator.HasInputPort("measured_angle"):
        estimator.GetInputPort("measured_angle").FixValue(ctx, angle)
    if estimator.HasInputPort("measured_acceleration"):
        estimator.GetInputPort("measured_acceleration").FixValue(ctx, acceleration)
    estimator.GetInputPort("desired_motion").FixValue(ctx, motion)
    estimator.ExecuteInitializationEvents(ctx)
    assert np.all(np.isnan([_value(v) for v in
                            estimator.GetOutputPort("estimated_aero_wrench").Eval(ctx)]))
    ctx.SetDiscreteState(estimator.EvalUniquePeriodicDiscreteUpdate(ctx))
    return (estimator.GetOutputPort("estimated_aero_wrench").Eval(ctx),
            estimator.GetOutputPort("estimated_motion").Eval(ctx))


def _value(v):
    return v.value() if isinstance(v, AutoDiffXd) else float(v)


def _hand_estimate(p, R, t):
    """-J t - W_g at rest, in numpy: J t = sum t_i [u_i; r_i x u_i], W_g = [m g; R c x m g]."""
    r = RIG.attachments @ R.T
    L = RIG.pulleys - p - r
    u = L / np.linalg.norm(L, axis=1)[:, None]
    force = u.T @ t
    moment = np.cross(r, u).T @ t
    weight = RIG.mass * G
    return -np.r_[force, moment] - np.r_[weight, np.cross(R @ RIG.com, weight)]


def _state(rng):
    p = RIG.home_position + rng.normal(scale=3e-3, size=3)
    R = RollPitchYaw(rng.normal(scale=0.05, size=3)).ToRotationMatrix().matrix()
    return p, R


@pytest.mark.parametrize("acceleration", ["desired", "filtered_difference"])
def test_forward_kinematics_recovers_the_pose_and_the_load_at_rest(acceleration):
    rng = np.random.default_rng(1)
    p, R = _state(rng)
    t = rng.uniform(50, 1100, M)
    seed = _motion(RIG.home_position, np.eye(3))        # the desired pose is 3 mm away
    est = AeroLoadEstimator(RIG, ForwardKinematicsPose(acceleration=acceleration))
    wrench, motion = _run(est, t, _measurements(p, R, t), seed)
    np.testing.assert_allclose(motion[:3], p, atol=1e-12)
    q = RollPitchYaw(R).ToQuaternion().wxyz()
    np.testing.assert_allclose(motion[3:7], q * np.sign(q[0]), atol=1e-12)
    if acceleration == "filtered_difference":
        # From the seed (the start) to the pose in one period: the raw velocity is the
        # step over 2 ms, and the filtered V and A are its first-order fractions.
        a = np.exp(-2 * np.pi * 20.0 * 0.002)
        np.testing.assert_allclose(motion[7:10], (1 - a) * (p - RIG.home_position) / 0.002,
                                   rtol=1e-9)
    else:
        np.testing.assert_allclose(motion[7:], 0.0)
        np.testing.assert_allclose(wrench, _hand_estimate(p, R, t), rtol=1e-12, atol=1e-9)


def test_with_the_accelerometer_the_load_on_an_accelerating_body_is_recovered():
    """A body whose wires do not carry the wind: the AircraftPlant gives its acceleration under
    J t and the true aerodynamic wrench W, the accelerometer reads R^T (a - g), R^T alpha
    (numpy here), and the estimate is W, where the desired acceleration (zero) misses M A."""
    from cdpr_drake.systems.aircraft import AircraftPlant, aircraft_state_vector

    rng = np.random.default_rng(4)
    p, R = _state(rng)
    t = rng.uniform(50, 1100, M)
    w = np.array([0.2, -0.5, 0.3])
    aero = np.array([-4.0, 0.8, 15.0, 0.1, -0.6, 0.05])
    plant = AircraftPlant(RIG)
    ctx = plant.CreateDefaultContext()
    ctx.SetContinuousState(aircraft_state_vector(p, R, angular_velocity=w))
    plant.GetInputPort("wire_wrench").FixValue(ctx, -_hand_estimate(p, R, t)
                                               - np.r_[RIG.mass * G,
                                                       np.cross(R @ RIG.com, RIG.mass * G)])
    plant.GetInputPort("aero_wrench").FixValue(ctx, aero)
    a = plant.GetOutputPort("acceleration").Eval(ctx)
    assert np.linalg.norm(a[:3]) > 1.0                    # the body is not in equilibrium
    reading = np.r_[R.T @ (a[:3] - G), R.T @ a[3:]]
    desired = _motion(RIG.home_position, np.eye(3), V=np.r_[0, 0, 0, w])
    est = AeroLoadEstimator(RIG, ForwardKinematicsPose(acceleration="accelerometer"))
    wrench, motion = _run(est, t, _measurements(p, R, t), desired, reading)
    np.testing.assert_allclose(motion[13:], a, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(wrench, aero, rtol=1e-9, atol=1e-8)
    without, _ = _run(AeroLoadEstimator(RIG, ForwardKinematicsPose()), t, _measurements(p, R, t),
                      desired)
    assert np.linalg.norm(without[:3] - aero[:3]) > 0.5 * RIG.mass * np.linalg.norm(a[:3])
    assert not AeroLoadEstimator(RIG, ForwardKinematicsPose()).HasInputPort(
        "measured_acceleration")


def test_the_length_residual_is_the_part_of_a_length_error_no_pose_explains():
    """Consistent lengths leave no residual. A length error d on one wire leaves, to first
    order, -d P e_i with P = I - J^T (J J^T)^-1 J the projector onto the null space of J (J
    written out here from the wires' unit vectors and moment arms)."""
    rng = np.random.default_rng(5)
    p, R = _state(rng)
    t = rng.uniform(50, 1100, M)
    angle = _measurements(p, R, t)
    est = AeroLoadEstimator(RIG, ForwardKinematicsPose())
    _, _ = _run(est, t, angle, _motion(p, R))
    ctx = est.CreateDefaultContext()

    def residual(angles):
        est.GetInputPort("measured_tension").FixValue(ctx, t)
        est.GetInputPort("measured_angle").FixValue(ctx, angles)
        est.GetInputPort("desired_motion").FixValue(ctx, _motion(p, R))
        est.ExecuteInitializationEvents(ctx)
        assert np.all(np.isnan(est.GetOutputPort("length_residual").Eval(ctx)))
        ctx.SetDiscreteState(est.EvalUniquePeriodicDiscreteUpdate(ctx))
        return est.GetOutputPort("length_residual").Eval(ctx)

    np.testing.assert_allclose(residual(angle), 0.0, atol=1e-12)
    r = RIG.attachments @ R.T
    L = RIG.pulleys - p - r
    u = L / np.linalg.norm(L, axis=1)[:, None]
    J = np.vstack([u.T, np.cross(r, u).T])
    P = np.eye(M) - J.T @ np.linalg.solve(J @ J.T, J)
    d, i = 2e-5, 3
    # A longer unstretched length (the reel paid out d / (1 + t/EA) more) reads d longer.
    wrong = angle.copy()
    wrong[i] -= d / (1 + t[i] / RIG.ea[i]) / RIG.r[i]
    # Second order: d^2 / l ~ 1e-9 m.
    np.testing.assert_allclose(residual(wrong), -d * P[:, i], rtol=1e-3, atol=1e-9)
    assert not AeroLoadEstimator(RIG, DesiredPose()).HasOutputPort("length_residual")


def test_the_desired_pose_source_uses_the_desired_motion():
    rng = np.random.default_rng(2)
    p, R = _state(rng)
    t = rng.uniform(50, 1100, M)
    motion_in = _motion(p, R)
    est = AeroLoadEstimator(RIG, DesiredPose())
    assert not est.HasInputPort("measured_angle")
    wrench, motion = _run(est, t, None, motion_in)
    np.testing.assert_allclose(motion, motion_in, rtol=0, atol=0)
    np.testing.assert_allclose(wrench, _hand_estimate(p, R, t), rtol=1e-12, atol=1e-9)
    # With a desired acceleration the inertial wrench M A enters: for a pure translation
    # at rest it is m a (force) and m c x a (moment).
    a = np.array([0.3, -0.2, 1.5])
    wrench_a, _ = _run(est, t, None, _motion(p, R, A=np.r_[a, 0, 0, 0]))
    np.testing.assert_allclose(wrench_a - wrench,
                               np.r_[RIG.mass * a, np.cross(R @ RIG.com, RIG.mass * a)],
                               rtol=1e-10, atol=1e-12)


def test_without_stretch_compensation_the_pose_is_off_by_about_a_millimetre_at_1_kN():
    """docs/model.md §14: the stiffness criterion's tensions (up to 1185 N) stretch the seed
    rig's wires by 4-8 mm; forward kinematics of the unstretched lengths misplaces the body by
    ~0.9 mm; with the stretch compensated it is exact."""
    p, R = RIG.home_position, np.eye(3)
    weight = RIG.mass * G
    F = np.r_[weight, np.cross(R @ RIG.com, weight)]
    t = distribute_tensions(RIG, p, R, F).tensions
    assert t.max() > 1000
    theta = _measurements(p, R, t)
    seed = _motion(p, R)
    _, good = _run(AeroLoadEstimator(RIG, ForwardKinematicsPose()), t, theta, seed)
    _, bad = _run(AeroLoadEstimator(RIG, ForwardKinematicsPose(stretch_compensation=False)),
                  t, theta, seed)
    assert np.linalg.norm(good[:3] - p) < 1e-12
    error = np.linalg.norm(bad[:3] - p)
    assert 0.5e-3 < error < 2e-3, error


CRITERIA = {"stiffness": StiffnessCriterion(), "min_tension": MinTensionCriterion()}


@pytest.mark.parametrize("criterion, low, high", [("stiffness", 7.0, 11.5),
                                                   ("min_tension", 0.2, 0.4)])
def test_a_1_mm_pose_error_moves_the_estimate_by_K_g_delta_X(criterion, low, high):
    """At fixed measured tensions, a desired pose off by dX moves the estimate by K_g dX
    (cdpr_drake.model.stiffness.geometric_stiffness, the reels-locked stiffness's tension part) plus
    the small change of the weight's moment: ~8-11 N per mm with the stiffness criterion's
    tensions, ~0.25-0.35 N per mm with minimum tension's (docs/model.md §14). The change's
    size lies between the extreme eigenvalues of K_g's translational block (times 1 mm)."""
    p, R = RIG.home_position, np.eye(3)
    weight = RIG.mass * G
    # The paper scenario's tensions: 15 N inside [t_min, t_max] (tension.bound_margin).
    rig = RIG.replace(t_min=np.asarray(RIG.t_min) + 15.0, t_max=np.asarray(RIG.t_max) - 15.0)
    t = distribute_tensions(rig, p, R, np.r_[weight, np.cross(R @ RIG.com, weight)],
                            criterion=CRITERIA[criterion]).tensions
    est = AeroLoadEstimator(RIG, DesiredPose())
    at_pose, _ = _run(est, t, None, _motion(p, R))
    Kg = geometric_stiffness(wire_geometry(RIG, p, R), t)
    for axis in range(3):
        dX = np.zeros(3)
        dX[axis] = 1e-3
        moved, _ = _run(est, t, None, _motion(p + dX, R))
        change = moved - at_pose
        np.testing.assert_allclose(change[:3], Kg[:3, axis] * 1e-3, rtol=2e-3,
                                   atol=1e-3 * np.abs(Kg[:3, axis]).max() * 1e-3)
        size = np.linalg.norm(change[:3])
        assert low < size < high, size
        eigenvalues = np.linalg.eigvalsh(0.5 * (Kg[:3, :3] + Kg[:3, :3].T)) * 1e-3
        assert eigenvalues[0] * (1 - 1e-3) <= size <= eigenvalues[-1] * (1 + 1e-3)


def test_autodiff_carries_the_derivatives_of_the_estimate():
    """AutoDiffXd through the forward kinematics: d W / d t and d W / d theta equal central
    differences of the float block; for the desired pose d W / d t is -J exactly."""
    rng = np.random.default_rng(3)
    p, R = _state(rng)
    t = rng.uniform(50, 1100, M)
    theta = _measurements(p, R, t)
    motion = _motion(p, R)
    float_block = AeroLoadEstimator(RIG, ForwardKinematicsPose())
    ad_block = float_block.ToAutoDiffXd()
    z = InitializeAutoDiff(np.r_[t, theta]).ravel()
    wrench, _ = _run(ad_block, z[:M], z[M:], motion.astype(object))
    np.testing.assert_allclose(ExtractValue(wrench).ravel(),
                               _run(float_block, t, theta, motion)[0], rtol=1e-12, atol=1e-9)

    def f(zz):
        return _run(float_block, zz[:M], zz[M:], motion)[0]

    steps = np.r_[np.full(M, 1e-3), np.full(M, 1e-7)]
    fd = np.column_stack([(f(np.r_[t, theta] + h * e) - f(np.r_[t, theta] - h * e)) / (2 * h)
                          for h, e in zip(steps, np.eye(2 * M))])
    np.testing.assert_allclose(ExtractGradient(wrench), fd, rtol=1e-5, atol=1e-5 * np.abs(fd).max())
    desired = AeroLoadEstimator_[AutoDiffXd](RIG, DesiredPose())
    wrench, _ = _run(desired, InitializeAutoDiff(t).ravel(), None, motion.astype(object))
    np.testing.assert_allclose(ExtractGradient(wrench), -wire_geometry(RIG, p, R).J, atol=1e-15)


def test_an_unreachable_measurement_names_the_time_and_the_lengths():
    est = AeroLoadEstimator(RIG, ForwardKinematicsPose(max_iterations=2))
    with pytest.raises(RuntimeError, match=r"forward kinematics at t = 0 s .*measured wire "
                                           r"lengths .*check the encoder"):
        _run(est, np.full(M, 100.0), np.full(M, -200.0), _motion(RIG.home_position, np.eye(3)))


@pytest.mark.parametrize("config, field", [
    (ForwardKinematicsPose(acceleration="measured"), "ForwardKinematicsPose.acceleration"),
    (ForwardKinematicsPose(period=0.0), "ForwardKinematicsPose.period"),
    (ForwardKinematicsPose(max_iterations=0), "ForwardKinematicsPose.max_iterations"),
    (DesiredPose(period=-1.0), "DesiredPose.period")])
def test_bad_configs_name_the_field(config, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        AeroLoadEstimator(RIG, config)


def test_the_motion_of_the_pitch_ramp_is_used_as_given():
    """On the paper's trajectory the desired-pose estimate at rest equals -J t - W_g at the
    ramp's pose, the pose the trajectory gives (independent of the estimator's rotations)."""
    ramp = PitchRamp(RIG.home_position)
    sample = ramp(1.3)
    t = np.full(M, 300.0)
    wrench, _ = _run(AeroLoadEstimator(RIG, DesiredPose()), t, None,
                     np.r_[sample.motion_vector()[:13], np.zeros(6)])
    R = RollPitchYaw(sample.rpy).ToRotationMatrix().matrix()
    expected = _hand_estimate(sample.motion_vector()[:3], R, t)
    # The ramp turns at a constant rate: the inertial wrench is w x (I_O w) and the
    # centripetal m w x (w x c), small.
    assert np.abs(wrench - expected).max() < 1e-3
