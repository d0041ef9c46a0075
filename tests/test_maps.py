"""Workspace and stiffness maps over pose grids (cdpr_drake.studies.analysis.maps, ``cdpr-drake map``)."""

import os

import numpy as np
import pytest
import scipy.optimize

import cdpr_drake as cd
from cdpr_drake.studies.analysis.maps import stiffness_map, xz_slice, z_pitch_slice
from cdpr_drake.cli import main
from cdpr_drake.model.dynamics import gravity_wrench
from cdpr_drake.model.kinematics import as_rotation_matrix, wire_geometry

SCENARIO = cd.load_scenario()     # the paper's: 30 m/s quasi-steady wind, 15 N bound margin


@pytest.fixture(scope="module")
def maps():
    xz = stiffness_map(SCENARIO, xz_slice(np.linspace(-0.3, 0.3, 9), np.linspace(0.15, 0.7, 8)))
    zp = stiffness_map(SCENARIO, z_pitch_slice(np.linspace(0.3, 0.55, 4),
                                               np.radians(np.linspace(-20, 20, 5))))
    return xz, zp


def _linprog_feasible(rig, p, rpy, F, eta, phi):
    geo = wire_geometry(rig, p, as_rotation_matrix(rpy))
    res = scipy.optimize.linprog(np.zeros(rig.num_wires), A_eq=geo.J, b_eq=-F,
                                 bounds=list(zip(eta, phi)), method="highs")
    return res.status == 0


def test_feasibility_and_tensions_at_every_grid_point(maps):
    rig = cd.load_rig()
    for smap in maps:
        positions = smap.grid.positions.reshape(-1, 3)
        rpy = smap.grid.rpy.reshape(-1, 3)
        F = smap.wrench.reshape(-1, 6)
        feasible = smap.feasible.ravel()
        assert 0 < feasible.sum()
        np.testing.assert_allclose(smap.eta, rig.t_min + 15.0)
        np.testing.assert_allclose(smap.phi, rig.t_max - 15.0)
        for k in range(len(positions)):
            assert feasible[k] == _linprog_feasible(rig, positions[k], rpy[k], F[k], smap.eta,
                                                    smap.phi)
            for name in smap.stiffness:
                t = smap.tensions[name].reshape(-1, rig.num_wires)[k]
                diag = smap.stiffness[name].reshape(-1, 6)[k]
                if not feasible[k]:
                    assert np.isnan(t).all() and np.isnan(diag).all()
                    continue
                R = as_rotation_matrix(rpy[k])
                geo = wire_geometry(rig, positions[k], R)
                np.testing.assert_allclose(geo.J @ t, -F[k], atol=1e-7)
                assert np.all(t >= smap.eta - 1e-7) and np.all(t <= smap.phi + 1e-7)
                np.testing.assert_allclose(
                    diag, np.diag(cd.stiffness_matrix(rig, positions[k], R, t)), rtol=1e-10)


def test_min_tension_is_the_smallest_norm_and_the_lp_the_stiffest(maps):
    """At a few feasible poses: the min-tension map's tensions have the smallest |T| among
    feasible ones (scipy SLSQP over the null space), and the stiffness map's have the larger
    sum t_i / l_i (what K_XX and K_ZZ grow with, docs/model.md §7.2)."""
    rig = cd.load_rig()
    smap = maps[0]
    positions = smap.grid.positions.reshape(-1, 3)
    rpy = smap.grid.rpy.reshape(-1, 3)
    for k in np.flatnonzero(smap.feasible.ravel())[::7]:
        geo = wire_geometry(rig, positions[k], as_rotation_matrix(rpy[k]))
        F = smap.wrench.reshape(-1, 6)[k]
        t_min = smap.tensions["min_tension"].reshape(-1, 8)[k]
        t_lp = smap.tensions["stiffness"].reshape(-1, 8)[k]
        res = scipy.optimize.minimize(
            lambda t: t @ t, t_min + 5.0, jac=lambda t: 2 * t, method="SLSQP",
            constraints=[{"type": "eq", "fun": lambda t: geo.J @ t + F}],
            bounds=list(zip(smap.eta, smap.phi)), options={"ftol": 1e-12, "maxiter": 500})
        assert t_min @ t_min <= res.fun * (1 + 1e-7)
        assert np.sum(t_lp / geo.lengths) > np.sum(t_min / geo.lengths)


def test_the_load_is_gravity_plus_the_wind_at_rest(maps):
    """docs/model.md §10 at 30 m/s: lift 4.4 N at zero pitch, 8.9 N at alpha = +2 deg (pitch -2
    deg), 26.6 N at +10 deg. Those are along the manoeuvre, whose pitch rate (-4 deg/s) shifts
    the load a little (0.06 N at +10 deg); at rest they hold to 0.1 N."""
    rig = cd.load_rig()
    grid = z_pitch_slice([0.4, 0.42], np.radians([-10.0, -2.0, 0.0]))
    smap = stiffness_map(SCENARIO, grid, criteria=("min_tension",))
    for row, lift in zip(range(3), (26.6, 8.9, 4.4)):
        F = smap.wrench[row, 1]
        wind = F - gravity_wrench(rig, as_rotation_matrix(grid.rpy[row, 1]))
        assert wind[2] == pytest.approx(lift, abs=0.1)
    constant = cd.load_scenario(overrides=["wind=!ConstantWind {force: [-1, 0, 8], "
                                           "moment: [0, 0.1, 0]}"])
    smap = stiffness_map(constant, grid, criteria=("min_tension",))
    wind = smap.wrench[2, 0] - gravity_wrench(rig, np.eye(3))
    np.testing.assert_allclose(wind, [-1, 0, 8, 0, 0.1, 0], atol=1e-12)


def test_internal_tension_changes_pitch_stiffness_only_off_the_pulley_plane(maps):
    """docs/model.md §7.4: with O' in the plane x = 0 of the pulleys, both criteria give the same
    K_bb at every z and pitch; off the plane the LP's is higher."""
    xz, zp = maps
    stiff, soft = zp.diagonal("stiffness", "K_beta_beta"), zp.diagonal("min_tension",
                                                                      "K_beta_beta")
    np.testing.assert_allclose(stiff, soft, rtol=1e-9)
    assert np.all(zp.diagonal("stiffness", "K_XX") > zp.diagonal("min_tension", "K_XX"))
    gain = xz.diagonal("stiffness", "K_beta_beta") - xz.diagonal("min_tension", "K_beta_beta")
    x = xz.grid.positions[..., 0]
    on_plane = np.isclose(x, 0.0) & xz.feasible
    off_plane = (np.abs(x) >= 0.15) & xz.feasible
    assert np.abs(gain[on_plane]).max() < 1e-6 * 2e4
    assert np.nanmax(gain[off_plane]) > 50.0


def test_map_command_takes_a_rig_file_and_writes_figures_and_arrays(tmp_path, capsys):
    rig_file = os.path.join(os.path.dirname(cd.__file__), "data", "wind_tunnel_8wire.yaml")
    out = tmp_path / "map"
    assert main(["map", rig_file, "--points", "5", "--airspeed", "0",
                 "--criteria", "min_tension", "--output", str(out)]) == 0
    assert sorted(os.listdir(out)) == ["map_xz.png", "map_z_pitch.png", "maps.npz"]
    with np.load(out / "maps.npz") as arrays:
        assert arrays["xz_feasible"].shape == (5, 5)
        assert arrays["z_pitch_stiffness_min_tension"].shape == (5, 5, 6)
        # Gravity only: the load is the weight.
        np.testing.assert_allclose(arrays["xz_wrench"][..., 2], -10.5, rtol=1e-9)
    printed = capsys.readouterr().out
    assert "wrench-feasible" in printed and "K_beta_beta" in printed
    assert main(["map", "paper_section6", "--points", "1", "--output", str(out)]) == 2
    assert "--points" in capsys.readouterr().err
