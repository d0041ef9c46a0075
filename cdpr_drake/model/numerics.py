"""Compiled float numerics of the tension distribution and the null-space tracking.

Linear algebra on the small matrices of one pose (J is 6 x m): the particular solution of
Eq. 19 by Cholesky, the tracked null-space basis, the lambda rows of Eq. 21, the polygon's best
vertex. They are not model formulas (those are :mod:`cdpr_drake.model.formulas`) and exist only for
float: the tension distribution is an optimisation on float poses. Compiled with numba
(``cache=True``, ``error_model="numpy"``: they never raise; where the input is unusable they return
a code or NaN that the caller turns into its error). Functions that call one another stay in this
one module; the one routine it takes from elsewhere is the package's Cholesky
(:func:`cdpr_drake.model.formulas.cholesky_factor`, :func:`~cdpr_drake.model.formulas.cholesky_solve`).
numba's disk cache notices a change only in a compiled function's own file, so the cache of this
module is stamped with formulas.py as well (:data:`cdpr_drake.model.scalars.COMPILED_TOGETHER`).
"""

import math

import numpy as np
from numba import njit, prange

from cdpr_drake.model.formulas import (
    ROW_LENGTH, ROW_LENGTH_ACCELERATION, ROW_LENGTH_RATE, ROWS_J, WIRE_KINEMATICS_ROWS,
    cholesky_factor, cholesky_solve, feedforward_wrench, rotation_matrix, tension_bounds,
    wire_kinematics)

__all__ = [
    "SINGULAR_RATIO", "structure_is_singular", "structures_are_singular",
    "min_norm_tensions", "tracked_null_space", "lambda_bounds", "null_space_residual",
    "assemble_tensions", "all_finite", "best_polygon_vertex",
    "null_space_of_pose", "feasible_2d", "feasible_2d_of_problems",
    "null_space_and_feasibility_of_poses",
    "PROBLEM_ROWS", "ROW_ETA", "ROW_PHI", "ROW_T_BAR", "ROW_LO", "ROW_HI", "PROBLEM_OK",
    "PROBLEM_ZERO_LENGTH", "PROBLEM_SINGULAR", "PROBLEM_RATE", "PROBLEM_ACCELERATION",
    "tension_problem_rows",
]


@njit(cache=True, error_model="numpy")
def _gram_into(J, G):
    # G = J J^T (n x n), symmetric, into G.
    n, m = J.shape
    for a in range(n):
        for b in range(a + 1):
            s = 0.0
            for i in range(m):
                s += J[a, i] * J[b, i]
            G[a, b] = s
            G[b, a] = s


@njit(cache=True, error_model="numpy")
def _gram(J):
    G = np.empty((J.shape[0], J.shape[0]))
    _gram_into(J, G)
    return G


#: A structure matrix J (6, m) has rank < 6 when its condition number may exceed the inverse
#: of this: when the Frobenius condition number ||L||_F ||L^-1||_F of the Cholesky factor L of
#: J J^T (L's singular values are J's) is above 1 / SINGULAR_RATIO. As
#: cond_2(J) <= cond_F(L) <= n cond_2(J), every J with sigma_min < SINGULAR_RATIO sigma_max is
#: refused and none with sigma_min > 6 SINGULAR_RATIO sigma_max; the one test of every
#: function, scalar or batch, that needs rank 6 (:func:`structure_is_singular`). It is well
#: above sqrt(eps) ~ 1.5e-8, below which forming J J^T would lose the smallest singular value.
SINGULAR_RATIO = 1e-6


@njit(cache=True, error_model="numpy")
def _singular_factor(L, n, x):
    # The Cholesky factor L of J J^T (lower triangle): cond_F(L) > 1 / SINGULAR_RATIO?
    # x: scratch (n).
    norm_l = 0.0
    for i in range(n):
        for k in range(i + 1):
            norm_l += L[i, k] * L[i, k]
    norm_inverse = 0.0
    for j in range(n):            # column j of L^-1: L x = e_j, x[:j] = 0
        for i in range(j, n):
            s = 1.0 if i == j else 0.0
            for k in range(j, i):
                s -= L[i, k] * x[k]
            x[i] = s / L[i, i]
            norm_inverse += x[i] * x[i]
    return not norm_l * norm_inverse * SINGULAR_RATIO * SINGULAR_RATIO <= 1.0


@njit(cache=True, error_model="numpy")
def structure_is_singular(J):
    """True when J (6, m) has rank < 6 to :data:`SINGULAR_RATIO` (or a non-finite entry)."""
    n = J.shape[0]
    G = _gram(J)
    return not cholesky_factor(G, n) or _singular_factor(G, n, np.empty(n))


@njit(cache=True, parallel=True, error_model="numpy")
def structures_are_singular(J, out):
    """:func:`structure_is_singular` of each J (N, 6, m) into ``out`` (N,), in parallel."""
    for k in prange(J.shape[0]):
        out[k] = structure_is_singular(J[k])


@njit(cache=True, error_model="numpy")
def min_norm_tensions(J, F, out):
    """Eq. 19's particular solution T_bar = -J^T (J J^T)^-1 F (m) into ``out``, by a
    Cholesky factorisation of J J^T (6 x 6). Returns False when J J^T is not positive
    definite to rounding (a singular pose) or the result is not finite."""
    n, m = J.shape
    G = _gram(J)
    if not cholesky_factor(G, n) or _singular_factor(G, n, np.empty(n)):
        return False
    y = np.empty(n)
    cholesky_solve(G, F, n, y)
    ok = True
    for i in range(m):
        s = 0.0
        for a in range(n):
            s += J[a, i] * y[a]
        out[i] = -s
        if not math.isfinite(s):
            ok = False
    return ok


@njit(cache=True, error_model="numpy")
def tracked_null_space(J, previous, out):
    """The orthonormal basis of Null(J) closest to ``previous`` (m, k) in the Frobenius norm,
    into ``out`` (m, k): the orthogonal polar factor of P previous, with
    P = I - J^T (J J^T)^-1 J the projector onto Null(J). (For any orthonormal basis N0,
    the Procrustes answer N0 polar(N0^T previous) equals polar(N0 N0^T previous).)

    The polar factor comes from Newton-Schulz iterations X <- X (3 I - X^T X) / 2, which
    converge quadratically when the singular values of P previous lie in (0, sqrt 3). The
    iteration starts only when every Gershgorin row sum of X^T X - I is below 1, so that
    all singular values lie in (0, sqrt 2): true for an orthonormal previous basis from a
    nearby pose. Returns False (``out`` meaningless), so that the caller falls back to an
    SVD, when that test fails, when J J^T is singular or ill-conditioned (the ratio of the
    smallest to the largest Cholesky pivot of J J^T, a bound on the conditioning it can
    see, below :data:`SINGULAR_RATIO`: J's singular values about 1e-6 of each other), or when the
    iteration does not reach 1e-14."""
    n, m = J.shape
    k = previous.shape[1]
    G = _gram(J)
    if not cholesky_factor(G, n) or _singular_factor(G, n, np.empty(n)):
        return False   # J (nearly) singular: the projector would be inaccurate
    JP = np.empty(n)
    y = np.empty(n)
    for c in range(k):   # out = previous - J^T (J J^T)^-1 J previous, column by column
        for a in range(n):
            s = 0.0
            for i in range(m):
                s += J[a, i] * previous[i, c]
            JP[a] = s
        cholesky_solve(G, JP, n, y)
        for i in range(m):
            s = 0.0
            for a in range(n):
                s += J[a, i] * y[a]
            out[i, c] = previous[i, c] - s
    gram = np.empty((k, k))
    X = out
    converged = False
    for _ in range(30):
        err = 0.0
        for a in range(k):
            row_sum = 0.0
            for b in range(k):
                s = 0.0
                for i in range(m):
                    s += X[i, a] * X[i, b]
                gram[a, b] = s
                row_sum += abs(s - (1.0 if a == b else 0.0))
            if not row_sum < err:
                err = row_sum if row_sum == row_sum else np.inf
        if not err < 1.0:
            return False   # far from orthonormal: Newton-Schulz may diverge
        if err < 1e-14:
            converged = True
            break

        row = np.empty(k)
        for i in range(m):
            for b in range(k):
                s = 0.0
                for a in range(k):
                    s += X[i, a] * ((3.0 if a == b else 0.0) - gram[a, b])
                row[b] = 0.5 * s
            for b in range(k):
                X[i, b] = row[b]
    if not converged:
        return False
    # A posteriori: X must annihilate J to rounding (an ill-conditioned J J^T would make
    # the projector inaccurate without a failed pivot).
    scale = 0.0
    for a in range(n):
        for i in range(m):
            if abs(J[a, i]) > scale:
                scale = abs(J[a, i])
    for a in range(n):
        for c in range(k):
            s = 0.0
            for i in range(m):
                s += J[a, i] * X[i, c]
            if not abs(s) <= 1e-13 * scale:
                return False
    return True


@njit(cache=True, error_model="numpy")
def lambda_bounds(eta, phi, T_bar, lo, hi):
    """Eq. 21's rows in lambda: ``lo = eta - T_bar``, ``hi = phi - T_bar``; returns the
    tension scale max(1, |eta|, |phi|, |T_bar|) [N] the tolerances are relative to."""
    scale = 1.0
    for i in range(eta.shape[0]):
        lo[i] = eta[i] - T_bar[i]
        hi[i] = phi[i] - T_bar[i]
        scale = max(scale, abs(eta[i]), abs(phi[i]), abs(T_bar[i]))
    return scale


@njit(cache=True, error_model="numpy")
def null_space_residual(J, N):
    """``(max |J N|, max |N|)``: how far N (m, k) is from being annihilated by J (6, m)."""
    worst = 0.0
    for a in range(J.shape[0]):
        for c in range(N.shape[1]):
            s = 0.0
            for i in range(J.shape[1]):
                s += J[a, i] * N[i, c]
            if not math.isfinite(s):
                return np.nan, np.nan   # a NaN must fail the caller's check, not vanish
            worst = max(worst, abs(s))
    size = 0.0
    for i in range(N.shape[0]):
        for c in range(N.shape[1]):
            size = max(size, abs(N[i, c]))
    return worst, size


@njit(cache=True, error_model="numpy")
def assemble_tensions(T_bar, N, lam, eta, phi, tol, tensions, active):
    """T = T_bar + N lam into ``tensions`` (m) and the active bounds into ``active`` (m):
    +1 where phi - T <= tol (at the upper bound), -1 where T - eta <= tol (lower), +2 where
    both (a wire whose bounds touch), else 0."""
    m, k = N.shape
    for i in range(m):
        t = T_bar[i]
        for j in range(k):
            t += N[i, j] * lam[j]
        tensions[i] = t
        code = 0
        if phi[i] - t <= tol:
            code = 1
        if t - eta[i] <= tol:
            code = 2 if code == 1 else -1
        active[i] = code


@njit(cache=True, error_model="numpy")
def all_finite(a):
    """True when every entry of the 1-D array ``a`` is finite (no NaN, no inf)."""
    for i in range(a.shape[0]):
        if not math.isfinite(a[i]):
            return False
    return True


@njit(cache=True, error_model="numpy")
def best_polygon_vertex(N, lo, hi, c, tol, out):
    """Maximise c . lam over the polygon {lam : lo - tol <= N lam <= hi + tol} (N is (m, 2))
    by enumerating the intersections of every pair of constraint lines of two different
    wires (:mod:`cdpr_drake.model.tension.polygon`). Writes the best vertex into ``out`` (2) and
    returns True, or returns False when no intersection is feasible.

    Candidates are visited in the order of the numpy implementation (bound choice (lo, lo),
    (lo, hi), (hi, lo), (hi, hi), then wire pair a < b) and the first best is kept; where
    two vertices tie on the objective to rounding (an optimal edge), which of them is
    returned can differ from numpy's, whose matrix products round differently. The
    objective value is the same.
    """
    m = N.shape[0]
    c0, c1 = c[0], c[1]
    best = -np.inf
    found = False
    for choice in range(4):
        for a in range(m):
            a0, a1 = N[a, 0], N[a, 1]
            ba = lo[a] if choice < 2 else hi[a]
            for b in range(a + 1, m):
                b0, b1 = N[b, 0], N[b, 1]
                det = a0 * b1 - a1 * b0
                # Parallel lines have no vertex; the numpy path keeps the point (0, 0) for
                # them, which is feasible only inside the polygon and so never the optimum
                # unless an optimal edge passes through it.
                rdet = 0.0 if det == 0.0 else 1.0 / det
                bb = lo[b] if choice % 2 == 0 else hi[b]
                lam0 = ba * (b1 * rdet) - bb * (a1 * rdet)
                lam1 = bb * (a0 * rdet) - ba * (b0 * rdet)
                value = c0 * lam0 + c1 * lam1
                if not value > best:
                    continue
                feasible = True
                for i in range(m):
                    v = N[i, 0] * lam0 + N[i, 1] * lam1
                    if not abs(v - 0.5 * (lo[i] + hi[i])) <= 0.5 * (hi[i] - lo[i]) + tol:
                        feasible = False
                        break
                if feasible:
                    best = value
                    out[0] = lam0
                    out[1] = lam1
                    found = True
    return found


# --------------------------------------------------------------------------------------------
# One tension problem, formed in place (cdpr_drake.model.tension.problem).
# --------------------------------------------------------------------------------------------

#: The rows of :func:`tension_problem_rows`' ``rows`` (rows, m) after the wire kinematics rows
#: of :func:`cdpr_drake.model.formulas.wire_kinematics`: the bounds eta, phi of Eq. 20, the
#: particular solution T_bar of Eq. 19, the lambda rows lo = eta - T_bar, hi = phi - T_bar of
#: Eq. 21, and two rows of scratch (the motor rates and accelerations).
ROW_ETA, ROW_PHI, ROW_T_BAR, ROW_LO, ROW_HI = (WIRE_KINEMATICS_ROWS + i for i in range(5))
_ROW_THETA_DOT, _ROW_THETA_DDOT = WIRE_KINEMATICS_ROWS + 5, WIRE_KINEMATICS_ROWS + 6
PROBLEM_ROWS = WIRE_KINEMATICS_ROWS + 7
_J_FIRST, _J_END = ROWS_J.start, ROWS_J.stop

#: :func:`tension_problem_rows`' codes: formed; wire ``index`` of zero, NaN or overflowing
#: length; J of rank < 6; a non-finite motor rate or acceleration of wire ``index``.
PROBLEM_OK, PROBLEM_ZERO_LENGTH, PROBLEM_SINGULAR, PROBLEM_RATE, PROBLEM_ACCELERATION = range(5)


@njit(cache=True, error_model="numpy")
def tension_problem_rows(motion, from_quaternion, previous, track, wind, add_wind, margin,
                         attachments, pulleys, drives, inertia, pose, rows, N, F):
    """One tension problem (docs/model.md §8.1, §9.3) into the caller's arrays, in one call.

    ``motion`` (19) = [p, quaternion wxyz, V, A] (world, true angular velocity). With
    ``from_quaternion`` the pose (12) = [p, R row-major] is written from it, else ``pose``
    already holds the pose (the quaternion entries are not read). Then, in this order:
    :func:`~cdpr_drake.model.formulas.wire_kinematics` into ``rows[:WIRE_KINEMATICS_ROWS]``;
    the rank test of J; with ``track`` the basis of Null(J) closest to ``previous`` (m, k)
    into N (:func:`tracked_null_space`); F of Eq. 19
    (:func:`~cdpr_drake.model.formulas.feedforward_wrench`) plus ``wind`` (6) when
    ``add_wind``; the bounds of Eq. 20 (:func:`~cdpr_drake.model.formulas.tension_bounds`)
    at the rigid-wire motor rates theta_dot = -l_dot / r, theta_ddot = -l_ddot / r, each
    moved ``margin`` [N] inside; T_bar (:func:`min_norm_tensions`) and the lambda rows
    (:func:`lambda_bounds`). ``drives`` (7, m): a, c, r, tau_min, tau_max, t_min, t_max;
    ``inertia`` as :func:`~cdpr_drake.model.formulas.inertial_wrench` takes it.

    Returns (code, index, tracked, particular, scale): a ``PROBLEM_*`` code (the first
    failure; nothing after it is written) and the wire it names; whether N was written
    (False: no ``track``, or the tracked basis was not accurate, for the caller's SVD);
    whether T_bar and the lambda rows were written (False: J J^T cannot be factored or
    T_bar is not finite) and the tension scale of :func:`lambda_bounds`.
    """
    m = attachments.shape[0]
    R = pose[3:12].reshape((3, 3))
    if from_quaternion:
        for i in range(3):
            pose[i] = motion[i]
        rotation_matrix(motion[3:7], R)
    p = pose[0:3]
    V = motion[7:13]
    A = motion[13:19]
    kinematics = rows[0:WIRE_KINEMATICS_ROWS]
    bad = wire_kinematics(p, R, V, A, attachments, pulleys, kinematics)
    if bad >= 0:
        return PROBLEM_ZERO_LENGTH, bad, False, False, np.nan
    for i in range(m):
        if not math.isfinite(rows[ROW_LENGTH, i]):
            return PROBLEM_ZERO_LENGTH, i, False, False, np.nan   # a length overflowed
    J = rows[_J_FIRST:_J_END]
    if structure_is_singular(J):
        return PROBLEM_SINGULAR, -1, False, False, np.nan
    tracked = track and tracked_null_space(J, previous, N)
    feedforward_wrench(R, V, A, inertia, F)
    if add_wind:
        for j in range(6):
            F[j] = F[j] + wind[j]
    theta_dot, theta_ddot = rows[_ROW_THETA_DOT], rows[_ROW_THETA_DDOT]
    for i in range(m):
        theta_dot[i] = -rows[ROW_LENGTH_RATE, i] / drives[2, i]
        theta_ddot[i] = -rows[ROW_LENGTH_ACCELERATION, i] / drives[2, i]
    for i in range(m):
        if not math.isfinite(theta_dot[i]):
            return PROBLEM_RATE, i, tracked, False, np.nan
    for i in range(m):
        if not math.isfinite(theta_ddot[i]):
            return PROBLEM_ACCELERATION, i, tracked, False, np.nan
    eta, phi = rows[ROW_ETA], rows[ROW_PHI]
    tension_bounds(theta_dot, theta_ddot, drives[0], drives[1], drives[2], drives[3], drives[4],
                   drives[5], drives[6], eta, phi)
    for i in range(m):
        eta[i] = eta[i] + margin
        phi[i] = phi[i] - margin
    T_bar = rows[ROW_T_BAR]
    if not min_norm_tensions(J, F, T_bar):
        return PROBLEM_OK, -1, tracked, False, np.nan
    scale = lambda_bounds(eta, phi, T_bar, rows[ROW_LO], rows[ROW_HI])
    return PROBLEM_OK, -1, tracked, True, scale


# --------------------------------------------------------------------------------------------
# Many poses at once (cdpr_drake.model.batch): the null space, T_bar and the 2-D feasibility per pose,
# compiled, in parallel over poses.
# --------------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def null_space_of_pose(J, F, T_bar, basis, G, K, d, y):
    """At one pose with J (6, m): T_bar = -J^T (J J^T)^-1 F (m) into ``T_bar`` and an orthonormal
    basis of Null(J) (m, k) into ``basis``, by pivoted Gram-Schmidt on the columns of the
    projector P = I - J^T (J J^T)^-1 J: the column of the largest remaining diagonal first,
    normalised, re-orthogonalised against the vectors already taken, and P -= q q^T (only the
    diagonal and the chosen columns of P are formed). Scratch: G (6, 6), K (6, m), d (m),
    y (6). Returns False when J J^T is not positive definite to rounding (rank J < 6)."""
    n, m = J.shape
    k = basis.shape[1]
    _gram_into(J, G)
    if not cholesky_factor(G, n) or _singular_factor(G, n, y):   # y is set after
        return False
    # J^T (J J^T)^-1 = K^T L^-1 with J J^T = L L^T and K = L^-1 J: T_bar = -K^T (L^-1 F),
    # P = I - K^T K.
    for a in range(n):
        inv = 1.0 / G[a, a]
        s = F[a]
        for b in range(a):
            s -= G[a, b] * y[b]
        y[a] = s * inv
        for i in range(m):
            s = J[a, i]
            for b in range(a):
                s -= G[a, b] * K[b, i]
            K[a, i] = s * inv
    for i in range(m):
        s = 0.0
        t = 0.0
        for a in range(n):
            s += K[a, i] * y[a]
            t += K[a, i] * K[a, i]
        T_bar[i] = -s
        d[i] = 1.0 - t                      # diag P
    for j in range(k):
        c = 0
        for i in range(1, m):
            if d[i] > d[c]:
                c = i
        norm = math.sqrt(max(d[c], 1e-300))
        for i in range(m):                  # column c of P after the j updates, normalised
            s = 0.0
            for a in range(n):
                s += K[a, i] * K[a, c]
            v = (1.0 if i == c else 0.0) - s
            for q in range(j):
                v -= basis[i, q] * basis[c, q]
            basis[i, j] = v / norm
        for q in range(j):
            s = 0.0
            for i in range(m):
                s += basis[i, q] * basis[i, j]
            for i in range(m):
                basis[i, j] -= basis[i, q] * s
        s = 0.0
        for i in range(m):
            s += basis[i, j] * basis[i, j]
        s = math.sqrt(s)
        for i in range(m):
            basis[i, j] /= s
            d[i] -= basis[i, j] * basis[i, j]
    return True


@njit(cache=True, error_model="numpy")
def feasible_2d(a, b, lo, hi, lam, work):
    """Is there (x, y) with lo_i <= a_i x + b_i y <= hi_i for every i (m slabs)? Exact, by
    Fourier-Motzkin elimination (the method of :mod:`cdpr_drake.model.batch`): the axes are turned so
    that the kept one lies in the largest gap between the slab normals' directions (mod pi) --
    the middle of the gap in a pseudo-angle, a monotone function of the angle that needs no
    trigonometry -- so that no normal is perpendicular to the eliminated one; y is eliminated,
    and the m^2 pair bounds on x must overlap. Writes a witness into
    ``lam`` (2) -- the middle of the x interval, then of the y interval there -- or NaN, and
    returns the verdict. Rows with |(a_i, b_i)| <= 1e-12 of the largest are constants: they
    need lo_i <= 0 <= hi_i. ``work``: scratch of at least 6 m floats."""
    m = a.shape[0]
    const = work[0:m]          # 1.0 for a constant row
    srt = work[m:2 * m]
    sl = work[2 * m:3 * m]
    low = work[3 * m:4 * m]
    up = work[4 * m:5 * m]
    nmax = 0.0
    for i in range(m):
        nmax = max(nmax, a[i] * a[i] + b[i] * b[i])
    nvalid = 0
    for i in range(m):
        is_const = a[i] * a[i] + b[i] * b[i] <= 1e-24 * nmax
        const[i] = 1.0 if is_const else 0.0
        # The normal's direction mod pi as a pseudo-angle in [0, 2): the normal turned into
        # the upper half plane, 1 - its x component in the 1-norm.
        ai, bi = a[i], b[i]
        if bi < 0.0 or (bi == 0.0 and ai < 0.0):
            ai, bi = -ai, -bi
        v = np.inf if is_const else 1.0 - ai / (abs(ai) + bi)
        if not is_const:
            nvalid += 1
        j = i                  # insertion sort: the angles ascending, constants (inf) last
        while j > 0 and srt[j - 1] > v:
            srt[j] = srt[j - 1]
            j -= 1
        srt[j] = v
    last = srt[max(nvalid - 1, 0)]
    best_gap, jmax = -np.inf, 0
    for j in range(m):
        if j < m - 1:
            gap = srt[j + 1] - srt[j] if j + 1 < nvalid else -1.0
        else:
            gap = srt[0] + 2.0 - last if nvalid > 0 else 2.0
        if gap > best_gap:
            best_gap, jmax = gap, j
    start = last if jmax == m - 1 else srt[jmax]
    theta = start + 0.5 * best_gap if nvalid > 0 else 0.0
    if theta >= 2.0:
        theta -= 2.0
    c = 1.0 - theta                    # the unit direction of pseudo-angle theta
    s = 1.0 - abs(c)
    r = math.sqrt(c * c + s * s)
    c, s = c / r, s / r
    ok = True
    for i in range(m):
        if const[i] == 1.0:
            if not (lo[i] <= 0.0 and hi[i] >= 0.0):
                ok = False
            sl[i], low[i], up[i] = 0.0, -np.inf, np.inf
            continue
        a2 = a[i] * c + b[i] * s
        b2 = -a[i] * s + b[i] * c
        lo2, hi2 = lo[i], hi[i]
        if b2 < 0.0:
            a2, b2, lo2, hi2 = -a2, -b2, -hi[i], -lo[i]
        sl[i] = a2 / b2
        low[i] = lo2 / b2
        up[i] = hi2 / b2
        if not low[i] <= up[i]:
            ok = False
    x_low, x_up = -np.inf, np.inf
    for i in range(m):
        for j in range(i + 1, m):
            dsl = sl[j] - sl[i]
            d1 = up[j] - low[i]
            d2 = low[j] - up[i]
            if dsl == 0.0:
                if d1 < 0.0 or d2 > 0.0:
                    ok = False
                continue
            r = 1.0 / dsl
            q1, q2 = d1 * r, d2 * r
            x_up = min(x_up, max(q1, q2))
            x_low = max(x_low, min(q1, q2))
    if not (ok and x_low <= x_up):
        lam[0] = lam[1] = np.nan
        return False
    xm = _middle(x_low, x_up)
    y_low, y_up = -np.inf, np.inf
    for i in range(m):
        y_low = max(y_low, low[i] - sl[i] * xm)
        y_up = min(y_up, up[i] - sl[i] * xm)
    ym = _middle(y_low, y_up)
    lam[0] = c * xm - s * ym
    lam[1] = s * xm + c * ym
    return True


@njit(cache=True, error_model="numpy")
def _middle(low, up):
    if math.isfinite(low) and math.isfinite(up):
        return 0.5 * (low + up)
    if math.isfinite(low):
        return low
    if math.isfinite(up):
        return up
    return 0.0


#: Poses per task of the parallel loops (each task allocates its scratch once).
POSE_BLOCK = 256


@njit(cache=True, parallel=True, error_model="numpy")
def feasible_2d_of_problems(a, b, lo, hi, feasible, lam):
    """:func:`feasible_2d` for N problems, in parallel: a, b, lo, hi (N, m); feasible (N,)
    bool, lam (N, 2)."""
    n_problems = a.shape[0]
    for block in prange((n_problems + POSE_BLOCK - 1) // POSE_BLOCK):
        work = np.empty(6 * a.shape[1])
        for n in range(block * POSE_BLOCK, min(n_problems, (block + 1) * POSE_BLOCK)):
            feasible[n] = feasible_2d(a[n], b[n], lo[n], hi[n], lam[n], work)


@njit(cache=True, parallel=True, error_model="numpy")
def null_space_and_feasibility_of_poses(rows, first_row, F, eta, phi, feasibility_tol, decide,
                                        T_bar, basis, feasible, tensions, tolerance):
    """Per pose n, in parallel, with J = rows[n, first_row:first_row + 6] (rows (N, >= 6, m): J
    itself with first_row 0, or the wire geometry rows): :func:`null_space_of_pose`
    (T_bar (N, m), basis (N, m, k)) and,
    when ``decide`` (k == 2), the tension feasibility eta - tol <= T_bar + N lam <= phi + tol
    (:func:`feasible_2d` on the rows of N) with tol = feasibility_tol * max(1, |eta|, |phi|,
    |T_bar|): feasible (N,), a witness T = T_bar + N lam into tensions (N, m), NaN where
    infeasible, and tol into tolerance (N,). F (N, 6), eta, phi (N, m). Returns the number of
    singular poses (their T_bar and basis rows are NaN)."""
    n_poses, _, m = rows.shape
    n_blocks = (n_poses + POSE_BLOCK - 1) // POSE_BLOCK
    bad = 0
    for block in prange(n_blocks):
        work = np.empty(6 * m)
        G, K, d, y = np.empty((6, 6)), np.empty((6, m)), np.empty(m), np.empty(6)
        lo = np.empty(m)
        hi = np.empty(m)
        lam = np.empty(2)
        for n in range(block * POSE_BLOCK, min(n_poses, (block + 1) * POSE_BLOCK)):
            J = rows[n, first_row:first_row + 6]
            if not null_space_of_pose(J, F[n], T_bar[n], basis[n], G, K, d, y):
                bad += 1
                T_bar[n, :] = np.nan
                basis[n, :, :] = np.nan
                feasible[n] = False
                tensions[n, :] = np.nan
                tolerance[n] = np.nan
                continue
            scale = 1.0
            for i in range(m):
                scale = max(scale, abs(eta[n, i]), abs(phi[n, i]), abs(T_bar[n, i]))
            tol = feasibility_tol * scale
            tolerance[n] = tol
            if not decide:
                continue
            for i in range(m):
                lo[i] = eta[n, i] - T_bar[n, i] - tol
                hi[i] = phi[n, i] - T_bar[n, i] + tol
            feasible[n] = feasible_2d(basis[n, :, 0], basis[n, :, 1], lo, hi, lam, work)
            for i in range(m):
                tensions[n, i] = (T_bar[n, i] + basis[n, i, 0] * lam[0]
                                  + basis[n, i, 1] * lam[1])
    return bad
