"""ElasticWires: feedthrough per port pair, tensions and wrench by hand and
against the kinematics module, damping, caching, AutoDiff, and the
reels-locked stiffness of cdpr_drake.model.stiffness as minus the finite difference
of the block's wrench."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff

from cdpr_drake import load_rig
from cdpr_drake.model.kinematics import wire_geometry
from cdpr_drake.model.stiffness import stiffness_matrix
from cdpr_drake.systems.aircraft import aircraft_state_vector
from cdpr_drake.systems.wires import (
    ElasticWires,
    home_wire_lengths,
    reel_angles_for,
    unstretched_lengths_for,
    wire_tension_law,
)

RIG = load_rig()
M = RIG.num_wires
EA = 94247.0
HOME_T = np.array([80.0, 110.0, 280.0, 400.0, 90.0, 95.0, 285.0, 405.0])  # N, pretension at home


def _rot(axis_angle):
    """Rotation matrix exp([k]x) by Rodrigues' formula (independent of the package)."""
    k = np.asarray(axis_angle, float)
    a = np.linalg.norm(k)
    if a == 0:
        return np.eye(3)
    k = k / a
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K


def _hand_lengths(p, R):
    return np.array([np.linalg.norm(RIG.pulleys[i] - p - R @ RIG.attachments[i]) for i in range(M)])


def _prestretched_l0_ref(rig=RIG):
    # l0 = l EA / (EA + t), written out here rather than calling the helper.
    l = _hand_lengths(rig.home_position, np.eye(3))
    return l * EA / (EA + HOME_T)


def _context(wires, x_aircraft, theta=np.zeros(M), theta_dot=np.zeros(M)):
    ctx = wires.CreateDefaultContext()
    wires.GetInputPort("aircraft_state").FixValue(ctx, x_aircraft)
    wires.GetInputPort("drive_state").FixValue(ctx, np.concatenate([theta, theta_dot]))
    return ctx


def _near_home(rng, dp, drot, v=0.0, w=0.0):
    p = RIG.home_position + rng.uniform(-dp, dp, 3)
    R = _rot(rng.uniform(-drot, drot, 3))
    return aircraft_state_vector(p, R, rng.normal(scale=v, size=3) if v else None,
                                 rng.normal(scale=w, size=3) if w else None), p, R


def test_ports_and_feedthrough_per_port_pair():
    wires = ElasticWires(RIG)
    assert [wires.get_input_port(i).get_name() for i in range(2)] == ["aircraft_state",
                                                                      "drive_state"]
    outputs = ["wire_tension", "wire_wrench", "wire_length", "slack", "wire_forces"]
    assert [wires.get_output_port(i).get_name() for i in range(5)] == outputs
    assert [wires.get_input_port(i).size() for i in range(2)] == [13, 2 * M]
    assert [wires.get_output_port(i).size() for i in range(5)] == [M, 6, M, M, 3 * M + 6]
    assert wires.num_continuous_states() == 0
    for o in outputs:
        out = wires.GetOutputPort(o).get_index()
        assert wires.HasDirectFeedthrough(0, out), o
        # The geometric length depends on the aircraft pose only.
        assert wires.HasDirectFeedthrough(1, out) == (o != "wire_length"), o


def test_default_reference_is_home_lengths():
    wires = ElasticWires(RIG)
    l_home = _hand_lengths(RIG.home_position, np.eye(3))
    np.testing.assert_allclose(wires.unstretched_length_at_zero, l_home, rtol=1e-15)
    np.testing.assert_allclose(home_wire_lengths(RIG), l_home, rtol=1e-15)
    ctx = _context(wires, aircraft_state_vector(RIG.home_position, np.eye(3)))
    np.testing.assert_array_equal(wires.GetOutputPort("wire_tension").Eval(ctx), 0.0)
    np.testing.assert_array_equal(wires.GetOutputPort("slack").Eval(ctx), 1.0)


def test_tension_by_hand_and_slack():
    l0_ref = _prestretched_l0_ref()
    wires = ElasticWires(RIG, l0_ref)
    rng = np.random.default_rng(0)
    theta = np.array([0.02, -0.03, 0.0, 0.01, -0.08, 0.0, 0.05, -0.1])   # rad
    x, p, R = _near_home(rng, 2e-4, 2e-4)
    ctx = _context(wires, x, theta)
    l = _hand_lengths(p, R)
    l0 = l0_ref - 0.01 * theta
    taut = l > l0
    assert 0 < taut.sum() < M   # the case mixes slack and taut wires
    expected = np.where(taut, EA / l0 * (l - l0), 0.0)
    np.testing.assert_allclose(wires.GetOutputPort("wire_tension").Eval(ctx), expected,
                               rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(wires.GetOutputPort("wire_length").Eval(ctx), l, rtol=1e-14)
    np.testing.assert_array_equal(wires.GetOutputPort("slack").Eval(ctx), (~taut).astype(float))
    np.testing.assert_allclose(wires.unstretched_lengths(theta), l0, rtol=1e-15)


def test_wrench_is_J_t_from_kinematics():
    wires = ElasticWires(RIG, _prestretched_l0_ref())
    rng = np.random.default_rng(1)
    n_slack = 0
    for _ in range(8):
        x, p, R = _near_home(rng, 1e-3, 5e-3, v=0.1, w=0.5)
        theta = rng.normal(scale=0.02, size=M)
        ctx = _context(wires, x, theta, rng.normal(scale=1.0, size=M))
        t = wires.GetOutputPort("wire_tension").Eval(ctx)
        wrench = wires.GetOutputPort("wire_wrench").Eval(ctx)
        np.testing.assert_array_equal(wires.GetOutputPort("wire_forces").Eval(ctx), np.concatenate(
            [t, wrench, wires.GetOutputPort("slack").Eval(ctx),
             wires.GetOutputPort("wire_length").Eval(ctx)]))
        geo = wire_geometry(RIG, p, R)
        np.testing.assert_allclose(wrench, geo.J @ t, rtol=1e-12, atol=1e-9)
        # And summed by hand: force t_i u_i at the attachment point R P_i.
        by_hand = np.zeros(6)
        for i in range(M):
            L = RIG.pulleys[i] - p - R @ RIG.attachments[i]
            f = t[i] * L / np.linalg.norm(L)
            by_hand += np.r_[f, np.cross(R @ RIG.attachments[i], f)]
        np.testing.assert_allclose(wrench, by_hand, rtol=1e-12, atol=1e-9)
        assert np.all(t >= 0.0)
        n_slack += int((t == 0).sum())
    assert n_slack > 0 and np.abs(t).max() > 100.0   # both regimes were exercised


def test_damping_sign_and_clipping():
    d = 50.0  # N s/m
    rig = RIG.replace(damping=np.full(M, d))
    l0_ref = _prestretched_l0_ref(rig)
    wires = ElasticWires(rig, l0_ref)
    p = RIG.home_position.copy()
    v = np.array([0.0, 0.0, 0.02])      # moving up: away from the floor pulley B1
    theta_dot = np.array([1.0, -1.0, 0, 0, 0, 0, 0, 0.0])
    x = aircraft_state_vector(p, np.eye(3), v)
    t = wires.GetOutputPort("wire_tension").Eval(_context(wires, x, np.zeros(M), theta_dot))
    L = RIG.pulleys - p - RIG.attachments
    l = np.linalg.norm(L, axis=1)
    l_dot = -(L / l[:, None]) @ v
    assert l_dot[0] > 0 and l_dot[4] < 0   # wire 1 lengthens, wire 5 shortens
    expected = EA / l0_ref * (l - l0_ref) + d * (l_dot + 0.01 * theta_dot)
    np.testing.assert_allclose(t, expected, rtol=1e-9)
    assert t[0] > HOME_T[0] * (1 + 1e-6)   # stretching faster (and reeling in) adds tension
    assert t[4] < HOME_T[4]                # shortening removes some
    # A fast pay-out would make the damped tension negative: it is clipped at 0.
    t_fast = wires.GetOutputPort("wire_tension").Eval(
        _context(wires, x, np.zeros(M), np.full(M, -1000.0)))
    np.testing.assert_array_equal(t_fast, 0.0)
    # The pure law: no damping force in a slack wire, however fast it moves.
    law = wire_tension_law(np.array([1.0, 1.0]), np.array([5.0, 5.0]), np.array([1.1, 0.9]),
                           np.zeros(2), np.full(2, EA), np.full(2, d))
    np.testing.assert_allclose(law, [0.0, EA / 0.9 * 0.1 + d * 5.0])


def test_caching_disabled_gives_identical_results():
    wires = ElasticWires(RIG, _prestretched_l0_ref())
    rng = np.random.default_rng(2)
    x1, _, _ = _near_home(rng, 1e-4, 1e-4, v=0.1, w=0.1)
    x2, _, _ = _near_home(rng, 1e-4, 1e-4, v=0.1, w=0.1)
    th1, th2 = rng.normal(scale=0.01, size=(2, M))
    outputs = ["wire_tension", "wire_wrench", "wire_length", "slack"]
    cached = _context(wires, x1, th1)
    first = [wires.GetOutputPort(o).Eval(cached).copy() for o in outputs]
    # Change each input in turn: every output must follow.
    wires.GetInputPort("aircraft_state").FixValue(cached, x2)
    wires.GetInputPort("drive_state").FixValue(cached, np.r_[th2, np.zeros(M)])
    uncached = _context(wires, x2, th2)
    uncached.DisableCaching()
    for o, before in zip(outputs, first):
        after = wires.GetOutputPort(o).Eval(cached)
        np.testing.assert_array_equal(after, wires.GetOutputPort(o).Eval(uncached))
        if o != "slack":
            assert not np.array_equal(after, before), o


def test_autodiff_wrench_jacobian_matches_finite_differences():
    wires = ElasticWires(RIG.replace(damping=np.full(M, 20.0)), _prestretched_l0_ref())
    ad = wires.ToAutoDiffXd()
    rng = np.random.default_rng(3)
    x, _, _ = _near_home(rng, 2e-5, 2e-5, v=0.01, w=0.01)
    drive = np.zeros(2 * M)
    actx = ad.CreateDefaultContext()
    ad.GetInputPort("aircraft_state").FixValue(actx, InitializeAutoDiff(x).ravel())
    ad.GetInputPort("drive_state").FixValue(actx, [AutoDiffXd(z) for z in drive])
    jac = ExtractGradient(ad.GetOutputPort("wire_wrench").Eval(actx))
    assert jac.shape == (6, 13)

    def f(xx):
        return wires.GetOutputPort("wire_wrench").Eval(_context(wires, xx)).copy()

    assert np.all(wires.GetOutputPort("slack").Eval(_context(wires, x)) == 0)
    h = 1e-8
    fd = np.column_stack([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(13)])
    np.testing.assert_allclose(jac, fd, rtol=0, atol=1e-6 * np.abs(fd).max())


def test_reels_locked_stiffness_is_minus_wrench_derivative():
    p0 = RIG.home_position + np.array([1e-4, -2e-4, 1e-4])
    R0 = _rot([0.0, np.pi / 30, 0.0]) @ _rot([2e-3, 0.0, -1e-3])
    # Wires pre-stretched at this pitched pose, then reels turned a little.
    wires = ElasticWires(RIG, _hand_lengths(p0, R0) * EA / (EA + HOME_T))
    theta = np.array([0.01, -0.01, 0.02, 0.0, 0.015, -0.005, 0.0, 0.01])

    def wrench(dX):
        x = aircraft_state_vector(p0 + dX[:3], _rot(dX[3:]) @ R0)   # small rotation in world
        return wires.GetOutputPort("wire_wrench").Eval(_context(wires, x, theta)).copy()

    ctx = _context(wires, aircraft_state_vector(p0, R0), theta)
    t = wires.GetOutputPort("wire_tension").Eval(ctx).copy()
    assert np.all(t > 0)
    h = 1e-6
    fd = -np.column_stack([(wrench(h * e) - wrench(-h * e)) / (2 * h) for e in np.eye(6)])
    K = stiffness_matrix(RIG, p0, R0, t)
    # The tension (geometric) part is ~0.5 % of max|K| here, so 1e-7 checks it too.
    np.testing.assert_allclose(K, fd, rtol=0, atol=1e-7 * np.abs(K).max())
    assert not np.allclose(K, K.T, rtol=1e-3)   # away from equilibrium K_g is not symmetric


def test_eq16_helpers_round_trip_through_the_block():
    rng = np.random.default_rng(4)
    x, p, R = _near_home(rng, 1e-3, 1e-2)
    l = _hand_lengths(p, R)
    t_desired = rng.uniform(10.0, 1200.0, M)
    np.testing.assert_allclose(unstretched_lengths_for(RIG, l, t_desired),
                               l * EA / (EA + t_desired), rtol=1e-15)
    l0_ref = _prestretched_l0_ref()
    theta = reel_angles_for(RIG, l, t_desired, l0_ref)
    np.testing.assert_allclose(theta, (l0_ref - l * EA / (EA + t_desired)) / 0.01, rtol=1e-12)
    wires = ElasticWires(RIG, l0_ref)
    t = wires.GetOutputPort("wire_tension").Eval(_context(wires, x, theta))
    np.testing.assert_allclose(t, t_desired, rtol=1e-8)
    # Default reference = home lengths on both sides.
    theta0 = reel_angles_for(RIG, l, t_desired)
    wires0 = ElasticWires(RIG)
    t0 = wires0.GetOutputPort("wire_tension").Eval(_context(wires0, x, theta0))
    np.testing.assert_allclose(t0, t_desired, rtol=1e-8)


def test_tension_law_autodiff_slopes():
    l = np.array([AutoDiffXd(1.01, [1.0, 0.0]), AutoDiffXd(0.99, [0.0, 1.0])], dtype=object)
    zeros = np.zeros(2)
    t = wire_tension_law(l, zeros, np.ones(2), zeros, np.full(2, EA), zeros)
    assert t[0].value() == pytest.approx(EA * 0.01, rel=1e-12)
    np.testing.assert_allclose(t[0].derivatives(), [EA, 0.0], rtol=1e-12)   # EA / l0
    assert t[1].value() == 0.0
    np.testing.assert_array_equal(t[1].derivatives(), [0.0, 0.0])            # slack: flat


def test_errors_name_the_problem():
    with pytest.raises(ValueError, match="unstretched_length_at_zero"):
        ElasticWires(RIG, np.ones(3))
    with pytest.raises(ValueError, match="unstretched_length_at_zero"):
        ElasticWires(RIG, -np.ones(M))
    with pytest.raises(ValueError, match="tensions"):
        unstretched_lengths_for(RIG, np.ones(M), np.ones(2))
    wires = ElasticWires(RIG)
    theta = np.zeros(M)
    theta[2] = 100.0   # 1 m of wire reeled in: more than wire w3 has
    ctx = _context(wires, aircraft_state_vector(RIG.home_position, np.eye(3)), theta)
    with pytest.raises(RuntimeError, match="w3"):
        wires.GetOutputPort("wire_tension").Eval(ctx)


def test_wire_length_of_a_non_finite_state_is_nan_and_a_wire_on_its_pulley_is_an_error():
    wires = ElasticWires(RIG)
    ctx = wires.CreateDefaultContext()
    x = aircraft_state_vector(RIG.home_position, np.zeros(3))
    x[0] = np.nan                         # e.g. a diverged run being logged
    wires.GetInputPort("aircraft_state").FixValue(ctx, x)
    wires.GetInputPort("drive_state").FixValue(ctx, np.zeros(2 * M))
    assert np.isnan(wires.GetOutputPort("wire_length").Eval(ctx)).all()
    # O' moved so that wire 0's attachment point sits on its pulley: a real geometry error.
    x = aircraft_state_vector(np.asarray(RIG.pulleys[0]) - np.asarray(RIG.attachments[0]),
                              np.zeros(3))
    wires.GetInputPort("aircraft_state").FixValue(ctx, x)
    with pytest.raises(RuntimeError, match="attachment point is on its pulley"):
        wires.GetOutputPort("wire_length").Eval(ctx)
