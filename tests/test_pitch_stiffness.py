"""Why internal tension cannot raise K_bb on the seed rig, and what can (docs/model.md §7.4), and
the pulley-placement study of examples/rig_design.py."""

import importlib.util
import os

import numpy as np
import pytest
from committed_numbers import Tolerance, compare, exact
import scipy.optimize

import cdpr_drake as cd
from cdpr_drake.model.kinematics import null_space_basis, wire_geometry
from cdpr_drake.model.stiffness import diagonal_stiffness_model

RNG = np.random.default_rng(74)
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _ry(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _pitch_stiffness(pulleys, attachments, ea, p, R, t, h=1e-6):
    """The finite-difference oracle: K_bb = -d M_y / d theta_y of the elastic wires with the
    reels locked (each wire keeps the unstretched length that gives tension t at the pose),
    the body turned about the world y axis through O'."""
    lengths = np.linalg.norm(pulleys - p - attachments @ R.T, axis=1)
    l0 = lengths * ea / (ea + t)

    def moment_y(angle):
        r = attachments @ (_ry(angle) @ R).T
        L = pulleys - p - r
        l = np.linalg.norm(L, axis=1)
        tension = ea * (l - l0) / l0
        return np.sum(np.cross(r, tension[:, None] * L / l[:, None])[:, 1])

    return -(moment_y(h) - moment_y(-h)) / (2 * h)


def _closed_form(pulleys, attachments, p, R, t):
    """docs/model.md §7.4: dK_bb = sum (t_i / l_i) (h_ix r_ix + h_iz r_iz), h = B - p."""
    r = attachments @ R.T
    h = pulleys - p
    lengths = np.linalg.norm(h - r, axis=1)
    return np.sum(t / lengths * (h[:, 0] * r[:, 0] + h[:, 2] * r[:, 2]))


def _random_planar_rig():
    """8 pulleys in the plane x = 0, attachments in the body x-y plane, O' in the plane."""
    pulleys = np.column_stack([np.zeros(8), RNG.uniform(-0.8, 0.8, 8), RNG.uniform(0, 1, 8)])
    attachments = np.column_stack([RNG.uniform(-0.5, 0.5, 8), RNG.uniform(-0.3, 0.3, 8),
                                   np.zeros(8)])
    p = np.array([0.0, RNG.uniform(-0.1, 0.1), RNG.uniform(0.4, 0.6)])
    return pulleys, attachments, p


def _null_tension(pulleys, attachments, p, R, size=300.0):
    r = attachments @ R.T
    L = pulleys - p - r
    u = L / np.linalg.norm(L, axis=1)[:, None]
    J = np.vstack([u.T, np.cross(r, u).T])
    N = null_space_basis(J)
    assert N.shape == (8, 2)
    return N @ RNG.normal(size=2) * size, J


def test_null_space_tension_leaves_pitch_stiffness_unchanged_on_planar_rigs():
    """Random rigs with the seed rig's property, random pitch: the oracle's K_bb does not move
    when a null-space tension is added; the closed form agrees, and once one pulley pair
    leaves the plane the oracle's change is non-zero and is the closed form."""
    ea = np.full(8, 94247.0)
    for _ in range(12):
        pulleys, attachments, p = _random_planar_rig()
        R = _ry(RNG.uniform(-0.4, 0.4))
        t0 = RNG.uniform(100.0, 900.0, 8)
        dt, J = _null_tension(pulleys, attachments, p, R)
        np.testing.assert_allclose(J @ dt, 0.0, atol=1e-9)
        before = _pitch_stiffness(pulleys, attachments, ea, p, R, t0)
        after = _pitch_stiffness(pulleys, attachments, ea, p, R, t0 + dt)
        # The oracle is good to ~1e-7 N m/rad here (steps 1e-6 and 1e-5 agree to 2e-8).
        assert abs(after - before) < 1e-5
        assert abs(_closed_form(pulleys, attachments, p, R, dt)) < 1e-9 * np.abs(dt).max()

        moved = pulleys.copy()
        moved[:4, 0] += 0.2
        dt, _ = _null_tension(moved, attachments, p, R)
        change = (_pitch_stiffness(moved, attachments, ea, p, R, t0 + dt)
                  - _pitch_stiffness(moved, attachments, ea, p, R, t0))
        assert abs(change) > 0.01
        assert change == pytest.approx(_closed_form(moved, attachments, p, R, dt), abs=1e-5)


def test_roll_or_yaw_or_attachments_off_the_body_plane_break_it():
    ea = np.full(8, 94247.0)
    pulleys, attachments, p = _random_planar_rig()
    raised = attachments.copy()
    raised[:, 2] = RNG.uniform(-0.05, 0.05, 8)
    # R = Rz(yaw) Ry(pitch) Rx(roll) (Eq. 1): a yaw or a roll breaks r_z = -tan(beta) r_x.
    c, s = np.cos(0.3), np.sin(0.3)
    yawed = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ _ry(0.2)
    rolled = _ry(0.2) @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    for P, R in ((raised, _ry(0.2)), (attachments, yawed), (attachments, rolled)):
        t0 = np.full(8, 500.0)
        dt, _ = _null_tension(pulleys, P, p, R)
        change = (_pitch_stiffness(pulleys, P, ea, p, R, t0 + dt)
                  - _pitch_stiffness(pulleys, P, ea, p, R, t0))
        assert abs(change) > 0.01
        assert change == pytest.approx(_closed_form(pulleys, P, p, R, dt), abs=1e-5)


def _lambda_gradient(rig, p, beta):
    geo = wire_geometry(rig, p, _ry(beta))
    return diagonal_stiffness_model(rig, geo).gradient_lambda(null_space_basis(geo.J))


def test_seed_rig_gradients_measured_off_the_plane():
    """docs/model.md §7.4 at beta = pi/30: |dK_bb / dlambda| is zero on the seed rig,
    |(-1.0, 1.7)| 1e-3 N m/rad per N with O' moved 20 mm along x and |(0.011, 0.025)| with the
    side pulleys 3, 4, 7, 8 moved 0.1 m (the norm: the components depend on the null-space
    basis; 5 % covers the two digits given). Moving the floor and ceiling pulleys (1, 2, 5, 6)
    leaves it zero. The roll and yaw entries are unchanged too on the seed rig (Q_yy = 0), and the
    translational rows are all sum t_i / l_i: equal."""
    rig = cd.load_rig()
    beta = np.pi / 30
    home = rig.home_position
    gradient = _lambda_gradient(rig, home, beta)
    for b in (np.pi / 30, 0.0, -np.pi / 18):     # roll, pitch and yaw entries unchanged
        g = _lambda_gradient(rig, home, b)
        assert np.abs(g[3:]).max() < 1e-12 * np.abs(g[0]).max()
    np.testing.assert_allclose(gradient[1], gradient[0], rtol=1e-12)
    np.testing.assert_allclose(gradient[2], gradient[0], rtol=1e-12)
    assert np.linalg.norm(_lambda_gradient(rig, home + [0.02, 0, 0], beta)[4]) == pytest.approx(
        np.hypot(1.0e-3, 1.7e-3), rel=0.05)
    side = np.array(rig.pulleys)
    side[[2, 3, 6, 7], 0] += 0.1
    assert np.linalg.norm(_lambda_gradient(rig.replace(pulleys=side), home, beta)[4]) == (
        pytest.approx(np.hypot(0.011, 0.025), rel=0.05))
    floor_ceiling = np.array(rig.pulleys)
    floor_ceiling[[0, 1, 4, 5], 0] += 0.1
    for b in (np.pi / 30, 0.0, -np.pi / 18):
        g = _lambda_gradient(rig.replace(pulleys=floor_ceiling), home, b)
        assert np.abs(g[4]).max() < 1e-12 * np.abs(g[0]).max()


def _rig_design():
    spec = importlib.util.spec_from_file_location(
        "rig_design", os.path.join(REPO, "examples", "rig_design.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def design():
    module = _rig_design()
    return module, module.study()


def test_rig_design_gains_are_zero_in_the_plane_and_grow_off_it(design):
    module, rows = design
    by = {(r.move, r.offset): r for r in rows}
    side, floor, every = module.MOVES
    for move in module.MOVES:
        assert np.abs(by[move, 0.0].gain("pitch_only")).max() < 1e-6
    assert np.abs(by[floor, 0.2].gain("pitch_only")).max() < 1e-6
    gains = [np.mean(by[side, d].gain("pitch_only")) for d in (0.05, 0.1, 0.2)]
    assert 0 < gains[0] < gains[1] < gains[2] < 200.0
    # The paper weights' LP gains as much (its vertex is the pitch-only one here), and none
    # of these gains is near the paper's +9 %.
    np.testing.assert_allclose(by[side, 0.1].gain("paper_weights"),
                               by[side, 0.1].gain("pitch_only"), atol=1e-6)
    assert max(r.mean_gain_percent("pitch_only") for r in rows if r.feasible) < 1.0
    assert not by[side, 0.3].feasible and by[side, 0.2].feasible


def test_rig_design_pitch_lp_is_the_largest_feasible_k_bb(design):
    """Independent route at one sample: maximise K_bb over the tensions that balance the same
    load within the same bounds (scipy linprog, K_bb's tension slope by the finite-difference
    oracle), side pulleys moved 0.1 m, beta = pi/30 at rest."""
    from cdpr_drake.model.dynamics import gravity_wrench

    module, _ = design
    rig = module.moved_rig(cd.load_rig(), module.MOVES[list(module.MOVES)[0]], 0.1)
    k_bb, feasible, _ = module.manoeuvre_stiffness(rig, module.CRITERIA["pitch_only"],
                                                   times=[0.0])
    assert feasible
    R = _ry(np.pi / 30)
    p = rig.home_position
    geo = wire_geometry(rig, p, R)
    base = np.full(8, 400.0)
    k0 = _pitch_stiffness(rig.pulleys, rig.attachments, rig.ea, p, R, base)
    slope = np.array([_pitch_stiffness(rig.pulleys, rig.attachments, rig.ea, p, R,
                                       base + 10.0 * e) - k0 for e in np.eye(8)]) / 10.0
    # The tension block's load at t = 0: gravity and the ramp's inertia (pitch rate constant,
    # so only the centripetal-free Coriolis part, negligible): use gravity, margins of 15 N.
    F = gravity_wrench(rig, R)
    res = scipy.optimize.linprog(-slope, A_eq=geo.J, b_eq=-F,
                                 bounds=[(rig.t_min[0] + 15, rig.t_max[0] - 15)] * 8,
                                 method="highs")
    assert res.status == 0
    best = k0 + slope @ (res.x - base)
    assert k_bb[0] == pytest.approx(best, abs=0.05)


def test_readme_rig_design_table_is_what_the_study_prints_today(design):
    module, rows = design
    with open(os.path.join(REPO, "README.md")) as f:
        text = f.read()
    start = text.index(module.README_START) + len(module.README_START)
    committed = text[start:text.index(module.README_END)].strip("\n")
    # K_bb and its gains are LP vertices and closed-form stiffness: 1e-6 relative (PHYSICS),
    # with the gains' rounding-level zeros (the plane's, docs/model.md §7.4) within 1e-6 N m/rad.
    problems = compare(committed, module.render_readme_section([exact(r) for r in rows]),
                       [(r"gain, .* \[N m/rad\]", Tolerance(rel=1e-6, abs=1e-6))],
                       what="README.md, rig-design table")
    assert not problems, "\n".join(problems)
