"""Wrench-feasible workspace and stiffness over pose grids (``cdpr-drake map``).

At every pose of a grid the body is at rest and loaded by its weight and the scenario's wind
block (evaluated at that pose at rest: the quasi-steady model depends on the attitude through
the angle of attack, docs/model.md §10). The pose is **wrench-feasible** when tensions within the
static bounds of Eq. 20 shrunk by the scenario's ``tension.bound_margin`` on both sides (the set
the tension block works in, docs/model.md §8.1) balance that load (:func:`cdpr_drake.model.batch.
feasibility_batch`, exact for m - 6 = 2). At feasible poses each tension criterion's tensions
are solved (one solver object per criterion, looped over the poses) and the reels-locked
stiffness diagonal K_XX, K_ZZ, K_beta_beta (docs/model.md §7) follows from them
(:func:`cdpr_drake.model.batch.stiffness_diagonal_batch`); NaN elsewhere.

Two slices (:func:`xz_slice`, :func:`z_pitch_slice`): O' over an x-z plane at fixed y and
attitude, and (z, pitch) at fixed x, y with roll = yaw = 0. Arrays are (rows, columns) =
(second axis, first axis), ready for ``pcolormesh(first, second, values)``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from cdpr_drake.model.batch import feasibility_batch, stiffness_diagonal_batch, wire_geometry_batch
from cdpr_drake.model.batch import gravity_wrenches
from cdpr_drake.model.registry import build_block
from cdpr_drake.model.kinematics import null_space_basis, wire_geometry
from cdpr_drake.model.rig import Rig
from cdpr_drake.scenario.scenario import Scenario
from cdpr_drake.model.tension import tension_bounds
from cdpr_drake.model.tension.criteria import (
    MinTensionCriterion, PaperCriterion, PolygonCriterion, StiffnessCriterion)

__all__ = ["PoseGrid", "StiffnessMap", "xz_slice", "z_pitch_slice", "stiffness_map",
           "stiffness_maps", "wind_at_rest", "criterion_configs", "MAP_CRITERIA",
           "save_maps_npz"]

#: Criterion names of the maps -> their config class (the scenario's own config replaces
#: the default of its class, so its weights and normalisation are used).
MAP_CRITERIA = {"stiffness": StiffnessCriterion, "min_tension": MinTensionCriterion,
                "paper": PaperCriterion, "polygon": PolygonCriterion}
_DIAGONAL = {"K_XX": 0, "K_ZZ": 2, "K_beta_beta": 4}


@dataclass(frozen=True)
class PoseGrid:
    """A 2-D grid of poses: ``axes`` ((name, values), (name, values)), the first along the
    columns; positions (rows, cols, 3) [m] and rpy (rows, cols, 3) [rad]."""

    name: str
    axes: tuple
    positions: np.ndarray
    rpy: np.ndarray

    @property
    def shape(self) -> tuple:
        return self.positions.shape[:2]


def _axis(values, name, unit):
    values = np.asarray(values, float)
    if values.ndim != 1 or values.size < 2 or not np.all(np.isfinite(values)) or np.any(
            np.diff(values) <= 0):
        raise ValueError(f"{name} values are {values.tolist()}; give at least 2 increasing "
                         f"finite values [{unit}]")
    return values


def xz_slice(x, z, *, y=0.0, rpy=(0.0, 0.0, 0.0)) -> PoseGrid:
    """O' over the x-z grid (x [m] along the columns, z [m] along the rows) at fixed ``y`` [m]
    and attitude ``rpy`` [rad]."""
    x, z = _axis(x, "x", "m"), _axis(z, "z", "m")
    rpy = np.asarray(rpy, float)
    if rpy.shape != (3,) or not np.all(np.isfinite(rpy)):
        raise ValueError(f"rpy is {rpy.tolist()}; give roll, pitch, yaw [rad]")
    X, Z = np.meshgrid(x, z)
    positions = np.stack([X, np.full_like(X, float(y)), Z], axis=-1)
    return PoseGrid("xz", (("x [m]", x), ("z [m]", z)), positions,
                    np.broadcast_to(rpy, positions.shape).copy())


def z_pitch_slice(z, pitch, *, x=0.0, y=0.0) -> PoseGrid:
    """(z [m] along the columns, pitch [rad] along the rows) at fixed x, y [m], roll = yaw = 0."""
    z, pitch = _axis(z, "z", "m"), _axis(pitch, "pitch", "rad")
    Z, B = np.meshgrid(z, pitch)
    positions = np.stack([np.full_like(Z, float(x)), np.full_like(Z, float(y)), Z], axis=-1)
    rpy = np.stack([np.zeros_like(Z), B, np.zeros_like(Z)], axis=-1)
    return PoseGrid("z_pitch", (("z [m]", z), ("pitch [rad]", pitch)), positions, rpy)


@dataclass(frozen=True)
class StiffnessMap:
    """The maps of one grid (module docstring); arrays have the grid's shape first.

    wrench (.., 6): gravity plus wind at rest, the F of J T + F = 0 [N, N m].
    feasible (..): bool. eta, phi (m,): the bounds used [N].
    tensions: criterion -> (.., m) [N]; stiffness: criterion -> (.., 6) diag K (K_XX, K_YY,
    K_ZZ [N/m], K_phi_phi, K_beta_beta, K_psi_psi [N m/rad]); NaN where infeasible.
    """

    grid: PoseGrid
    wrench: np.ndarray
    feasible: np.ndarray
    eta: np.ndarray
    phi: np.ndarray
    tensions: dict = field(default_factory=dict)
    stiffness: dict = field(default_factory=dict)

    def diagonal(self, criterion: str, entry: str) -> np.ndarray:
        """One stiffness entry ("K_XX", "K_ZZ", "K_beta_beta") of one criterion."""
        return self.stiffness[criterion][..., _DIAGONAL[entry]]


def wind_at_rest(scenario: Scenario, rig: Rig, positions, rpy) -> np.ndarray:
    """(N, 6) the scenario's wind block's wrench on the body at rest at each pose (world, about
    O'), at t = 0."""
    from pydrake.math import RollPitchYaw

    wind = build_block("wind", scenario.wind, rig)
    ctx = wind.CreateDefaultContext()
    out = np.empty((len(positions), 6))
    has_state = wind.HasInputPort("aircraft_state")
    port = wind.GetOutputPort("aero_wrench")
    for k, (p, angles) in enumerate(zip(positions, rpy)):
        if has_state:
            q = RollPitchYaw(angles).ToQuaternion()
            state = np.concatenate([p, [q.w(), q.x(), q.y(), q.z()], np.zeros(6)])
            wind.GetInputPort("aircraft_state").FixValue(ctx, state)
        out[k] = port.Eval(ctx)
    return out


def criterion_configs(scenario: Scenario, names) -> dict:
    """criterion name -> config: the scenario's own criterion config for its kind, else the
    default of :data:`MAP_CRITERIA`."""
    configs = {}
    for name in names:
        if name not in MAP_CRITERIA:
            raise ValueError(f"criterion {name!r} is not one of {list(MAP_CRITERIA)}")
        own = scenario.tension.criterion
        configs[name] = (copy.deepcopy(own) if isinstance(own, MAP_CRITERIA[name])
                         else MAP_CRITERIA[name]())
    return configs


def stiffness_map(scenario: Scenario, grid: PoseGrid, *, rig: Optional[Rig] = None,
                  criteria=("stiffness", "min_tension"),
                  progress: Optional[Callable[[int, int], None]] = None) -> StiffnessMap:
    """Feasibility and the criteria's stiffness over ``grid`` (module docstring).
    ``progress(done, total)`` is called as the tension solves advance."""
    if not isinstance(scenario, Scenario):
        raise TypeError(f"stiffness_map needs a Scenario, not a {type(scenario).__name__}")
    if rig is None:
        rig = scenario.load_rig()
    configs = criterion_configs(scenario, criteria)
    shape = grid.shape
    p = grid.positions.reshape(-1, 3)
    rpy = grid.rpy.reshape(-1, 3)
    geometry = wire_geometry_batch(rig, p, rpy=rpy)
    F = gravity_wrenches(rig, geometry.rotations) + wind_at_rest(scenario, rig, p, rpy)
    margin = float(scenario.tension.bound_margin)
    eta, phi = tension_bounds(rig)
    eta, phi = eta + margin, phi - margin
    feasible = feasibility_batch(rig, geometry, F, eta, phi).feasible
    m = rig.num_wires
    solvers = {name: build_block("criterion", config, rig) for name, config in configs.items()}
    tensions = {name: np.full((p.shape[0], m), np.nan) for name in configs}
    indices = np.flatnonzero(feasible)
    total, done = indices.size * len(solvers), 0
    for k in indices:
        geo = wire_geometry(rig, p[k], geometry.rotations[k])
        N = null_space_basis(geo.J)
        for name, solver in solvers.items():
            result = solver.solve(geo, F[k], eta, phi, N)
            if result.feasible:
                tensions[name][k] = result.tensions
            done += 1
        if progress is not None:
            progress(done, total)
    if progress is not None:
        progress(total, total)
    stiffness = {}
    for name, t in tensions.items():
        diag = np.full((p.shape[0], 6), np.nan)
        ok = np.all(np.isfinite(t), axis=1)
        if ok.any():
            sub = wire_geometry_batch(rig, p[ok], geometry.rotations[ok])
            diag[ok] = stiffness_diagonal_batch(rig, sub, t[ok])
        stiffness[name] = diag.reshape(*shape, 6)
        tensions[name] = t.reshape(*shape, m)
    return StiffnessMap(grid, F.reshape(*shape, 6), feasible.reshape(shape), eta, phi,
                        tensions, stiffness)


def stiffness_maps(scenario: Scenario, grids, **options) -> list:
    """:func:`stiffness_map` of each grid."""
    return [stiffness_map(scenario, grid, **options) for grid in grids]


def save_maps_npz(path, maps) -> str:
    """Every map's arrays in one ``.npz``: ``<grid>_<axis>`` (the axes' values),
    ``<grid>_positions``, ``<grid>_rpy``, ``<grid>_wrench``, ``<grid>_feasible``,
    ``<grid>_tensions_<criterion>``, ``<grid>_stiffness_<criterion>`` (diag K, 6 entries)."""
    arrays = {}
    for smap in maps:
        g = smap.grid.name
        for (label, values) in smap.grid.axes:
            arrays[f"{g}_{label.split()[0]}"] = values
        arrays[f"{g}_positions"] = smap.grid.positions
        arrays[f"{g}_rpy"] = smap.grid.rpy
        arrays[f"{g}_wrench"] = smap.wrench
        arrays[f"{g}_feasible"] = smap.feasible
        arrays[f"{g}_eta"], arrays[f"{g}_phi"] = smap.eta, smap.phi
        for name in smap.stiffness:
            arrays[f"{g}_tensions_{name}"] = smap.tensions[name]
            arrays[f"{g}_stiffness_{name}"] = smap.stiffness[name]
    np.savez_compressed(path, **arrays)
    return path
