"""Part 4 of the benchmark: :mod:`cdpr_drake.model.batch` on many random poses, timed, and checked
against the scalar functions of the library on the first of them."""

from __future__ import annotations

import time

import numpy as np

__all__ = ["batch_benchmark"]


def batch_benchmark(rig, n=100000, seed=0, repeats=3, check=200) -> dict:
    """Part 4: poses per second of :mod:`cdpr_drake.model.batch` on ``n`` random poses near home
    (positions within ~5 cm, angles ~0.2 rad), and agreement with the scalar functions on
    the first ``check`` poses."""
    from cdpr_drake.model import batch
    from cdpr_drake.model.kinematics import null_space_basis, wire_geometry
    from cdpr_drake.model.stiffness import stiffness_from_geometry
    from cdpr_drake.model.tension import distribute_tensions

    rng = np.random.default_rng(seed)
    p = np.asarray(rig.home_position) + rng.normal(scale=0.05, size=(n, 3))
    rpy = rng.normal(scale=0.2, size=(n, 3))
    R = batch.rotations_from_rpy(rpy)
    timings = {}

    def timed(key, fn):
        best, out = float("inf"), None
        for _ in range(repeats):
            t0 = time.perf_counter()
            out = fn()
            best = min(best, time.perf_counter() - t0)
        timings[key] = {"seconds": best, "poses_per_s": n / best}
        return out

    geo = timed("geometry_and_J", lambda: batch.wire_geometry_batch(rig, p, R))
    Nb = timed("null_space", lambda: batch.null_space_batch(geo))
    F = batch.gravity_wrenches(rig, R)
    feas = timed("feasibility_gravity", lambda: batch.feasibility_batch(rig, geo, F,
                                                                        null_basis=Nb))
    T_bar = batch.minimum_norm_tensions_batch(geo, F)
    timed("k_beta_beta_min_norm", lambda: batch.stiffness_diagonal_batch(
        rig, geo, T_bar, allow_negative=True)[:, 4])  # T_bar has negative entries
    analysis = timed("all_together", lambda: batch.analyze_poses(rig, p, R))
    # Agreement with the scalar functions on the first poses.
    k = min(check, n)
    geo_err = proj_err = k_err = 0.0
    feas_agree = 0
    for i in range(k):
        g = wire_geometry(rig, p[i], R[i])
        geo_err = max(geo_err, float(np.abs(g.J - geo.J[i]).max()),
                      float(np.abs(g.lengths - geo.lengths[i]).max()))
        N0 = null_space_basis(g.J)
        proj_err = max(proj_err, float(np.abs(N0 @ N0.T - Nb[i] @ Nb[i].T).max()))
        K = stiffness_from_geometry(rig, g, T_bar[i])  # stiffness_matrix refuses t < 0
        k_err = max(k_err, abs(K[4, 4] - analysis.k_beta_beta[i]) / abs(K[4, 4]))
        feas_agree += int(distribute_tensions(rig, p[i], R[i], F[i]).feasible
                          == bool(feas.feasible[i]))
    return {"poses": n, "timings": timings, "feasible_fraction": float(feas.feasible.mean()),
            "feasibility_method": feas.method,
            "check": {"poses": k, "max_geometry_diff": geo_err, "max_projector_diff": proj_err,
                      "max_rel_k_beta_beta_diff": k_err, "feasibility_agreement": feas_agree}}
