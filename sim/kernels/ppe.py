"""The pressure Poisson equation (PPE) of MPS: source terms, assembly, solve.

Equation, for every unknown particle ``i`` (fluid not on the free surface,
and wall particles not exposed to air):

    <lap p>_i - (rho alpha / dt^2) (p_i - p^n_i) = S_i,
    <lap p>_i = 2 D / (lambda n0) sum_j (p_j - p_i) w_ij      (radius re_lap)

with ``p_j = 0`` for Dirichlet neighbours (surface and isolated particles,
exposed walls) and dummies left out. The compressibility term (Ikeda et al.
2001, ``alpha`` in 1/Pa; physical water is 4.5e-10) makes every diagonal
strictly dominant, so a closed region with no Dirichlet node (a sealed box,
a wall block with no air face) still gives a symmetric positive definite
system and CG cannot break down; at the physical value it changes the
density of water under 1 m of head by 4.5e-6, far below the MPS error.
It acts on the change of the pressure over the step (``p^n`` the last
solve, on the right-hand side; :class:`sim.mps.MPSScheme` adds it), as the
compressible continuity equation ``alpha Dp/Dt = -div u`` has it: on ``p``
itself it would pull the pressure toward 0 by a share per step that grows
as ``1 / dt^2`` (a tank at rest at dt = 1.45e-5 s kept a tenth of its
hydrostatic pressure after its first step). The ``standard`` source, the
scheme of the paper's time, keeps Ikeda et al.'s ``alpha p / dt^2``.

Assembled (numba, two passes) as ``A x = b`` with ``A = -(lambda n0 / 2D)
(lap - shift)`` so that ``A`` is symmetric positive definite:
``A_ii = sum_j w_ij + c_i``, ``A_ij = -w_ij`` (``j`` unknown), ``b_i =
-(lambda n0 / 2D) S_i``. With ``jacobi`` preconditioning the system is
scaled symmetrically, ``(D^-1/2 A D^-1/2) (D^1/2 x) = D^-1/2 b``, which is
Jacobi-preconditioned CG without a per-iteration callback.

Sources ``S_i`` (chosen by name, :data:`SOURCES`):

``standard``  ``rho / dt^2 (n0 - n*_i) / n0`` (Koshizuka and Oka 1996).
``mixed``     ``rho / dt <div u*>_i + gamma rho / dt^2 (n0 - n*_i) / n0``
              (Tanaka and Masunaga 2010).
``higher_order``  ``-rho / (n0 dt) (Dn/Dt)_i + gamma rho / dt^2 (n0 - n*_i) / n0``:
              the higher-order source of Khayyer and Gotoh (2009), ``Dn/Dt =
              sum_j w'(r) r_ij . u*_ij / r``, plus the same density-deviation
              term as ``mixed`` so the density does not drift (the error
              compensating idea of Khayyer and Gotoh 2011, with the constant
              weight ``gamma`` instead of their dynamic coefficient).

References
----------
S. Koshizuka and Y. Oka, Nucl. Sci. Eng. 123 (1996) 421-434.
H. Ikeda, S. Koshizuka, Y. Oka et al., Numerical analysis of jet injection
behavior for fuel-coolant interaction using particle method, J. Nucl. Sci.
Technol. 38 (2001) 174-182.
M. Tanaka and T. Masunaga, Stabilization and smoothing of pressure in MPS
method by quasi-compressibility, J. Comput. Phys. 229 (2010) 4279-4290.
A. Khayyer and H. Gotoh, Coast. Eng. 56 (2009) 419-440; Appl. Ocean Res.
33 (2011) 337-348.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numba import njit, prange

from .conf import JIT, JIT_PARALLEL
from .operators import density_rate, divergence
from .weights import weight

# --------------------------------------------------------------------------- sources
# ``dt_density`` (default ``dt``) replaces ``dt`` in the density term: the scheme
# passes its stable step, so that the density term's share of the pressure does
# not depend on the step taken (a short step that lands on an output time).
# The scheme also passes ``gamma`` and ``vel`` as rates make them
# (sim.mps.MPSScheme.relaxation): ``gamma = h / ppe_tau`` times the share of the
# divergence removed in the step, ``vel = u* - carry u^n``.


def source_standard(*, n_star, n0, rho, dt, dt_density=None, **_):
    """``rho / dt^2 (n0 - n*) / n0`` (Koshizuka and Oka 1996)."""
    dt = dt if dt_density is None else dt_density
    return rho / dt**2 * (n0 - n_star) / n0


def source_mixed(*, n_star, n0, rho, dt, gamma, dt_density=None, vel, pos, start, idx, re, wk, rows, div_sum=None,
                 **_):
    """``rho / dt div(u*) + gamma rho / dt^2 (n0 - n*) / n0`` (Tanaka and Masunaga 2010).

    ``div_sum``: the divergence sums ``sum_j (u_j - u_i) . r_ij / r^2 w_ij``
    when already computed (:func:`sim.kernels.operators.density_divergence`),
    else computed here over ``rows``.
    """
    if div_sum is None:
        div = divergence(vel, pos, start, idx, re, wk, 2.0 / n0, rows)
    else:
        div = (2.0 / n0) * div_sum
    dtn = dt if dt_density is None else dt_density
    return rho / dt * div + gamma * rho / dtn**2 * (n0 - n_star) / n0


def source_higher_order(*, n_star, n0, rho, dt, gamma, dt_density=None, vel, pos, start, idx, re, wk, rows, **_):
    """``-rho / (n0 dt) Dn/Dt + gamma rho / dt^2 (n0 - n*) / n0`` (Khayyer and Gotoh 2009, 2011)."""
    dndt = density_rate(vel, pos, start, idx, re, wk, rows)
    dtn = dt if dt_density is None else dt_density
    return -rho / (n0 * dt) * dndt + gamma * rho / dtn**2 * (n0 - n_star) / n0


SOURCES = {"standard": source_standard, "mixed": source_mixed, "higher_order": source_higher_order}

# --------------------------------------------------------------------------- assembly


@njit(**JIT_PARALLEL)
def _row_fill(pos, kind, unk, urows, start, idx, re, wk, shift, mirror, rho, gx, gy, pold,
              cap, indices, data, cnt, diag, ghost, dist=None, wts=None):
    """The rows of :func:`assemble_ppe`, each in its own room ``cap[m]:cap[m + 1]`` of ``indices`` and
    ``data`` (the diagonal and every pair of its list: never short); ``cnt[m]`` the entries it keeps.

    Every fluid or wall neighbour is written at the row's next free place
    and the place advances only past an unknown within ``re``: no branch to
    mispredict on the many pairs of the list's skin (the weight is 0 beyond
    ``re``, so adding it to the diagonal changes nothing). The rooms spare
    a counting pass over the pairs; :func:`_compact_rows` packs them.
    ``dist``, ``wts``: each pair's distance and weight at ``re`` when given
    (:func:`sim.kernels.neighbours.restrict_with_weights`: the same bits).
    """
    M = urows.shape[0]
    for m in prange(M):
        i = urows[m]
        p = cap[m] + 1
        s = 0.0
        gsum = 0.0
        for k in range(start[i], start[i + 1]):
            j = idx[k]
            if kind[j] != 0 and mirror:
                dx = pos[j, 0] - pos[i, 0]
                dy = pos[j, 1] - pos[i, 1]
                if dist is None:
                    r = np.sqrt(dx * dx + dy * dy)
                else:
                    r = dist[k]
                if r <= re:
                    if wts is None:
                        w = weight(r, re, wk)
                    else:
                        w = wts[k]
                    dpg = rho * (gx * dx + gy * dy)
                    if pold[i] + dpg >= 0.0:
                        gsum += w * dpg      # ghost p_i + rho g.r_ij: the p_i parts cancel
                    else:
                        s += w               # ghost above the free surface: air, p_j = 0
                continue
            if kind[j] == 2:
                continue
            if dist is None:
                dx = pos[j, 0] - pos[i, 0]
                dy = pos[j, 1] - pos[i, 1]
                r = np.sqrt(dx * dx + dy * dy)
            else:
                r = dist[k]
            if wts is None:
                w = weight(r, re, wk)       # 0 beyond re
            else:
                w = wts[k]
            s += w
            indices[p] = unk[j]
            data[p] = -w
            if r <= re and unk[j] >= 0:
                p += 1
        indices[cap[m]] = m
        data[cap[m]] = s + shift
        cnt[m] = p - cap[m]
        diag[m] = s + shift
        ghost[m] = gsum


@njit(**JIT_PARALLEL)
def _compact_rows(cap, indices, data, indptr, out_indices, out_data):
    """The kept entries of each room of :func:`_row_fill`, packed in CSR order."""
    for m in prange(indptr.shape[0] - 1):
        a = cap[m]
        b = indptr[m]
        for k in range(indptr[m + 1] - b):
            out_indices[b + k] = indices[a + k]
            out_data[b + k] = data[a + k]


@njit(**JIT_PARALLEL)
def _scale_sym(indptr, indices, data, dinv_sqrt):
    M = indptr.shape[0] - 1
    for m in prange(M):
        for k in range(indptr[m], indptr[m + 1]):
            data[k] *= dinv_sqrt[m] * dinv_sqrt[indices[k]]


def assemble_ppe(pos, kind, unknown, start, idx, re, wk, shift, *, mirror=False, rho=0.0, g=(0.0, 0.0),
                 p_old=None, dist=None, wts=None):
    """The SPD matrix ``A`` of the PPE over the unknown particles.

    Parameters
    ----------
    pos, kind : particle positions and kinds.
    unknown : (N,) bool, the particles whose pressure is solved for
        (never dummies; Dirichlet particles are not unknown).
    start, idx : neighbour list holding at least the pairs within ``re``.
    re : Laplacian radius (m).  wk : weight code.
    shift : added to every diagonal (the compressibility term, scaled:
        ``rho alpha / dt^2 * lambda n0 / (2 D)``, dimensionless).
    mirror : walls and dummies are not unknowns; each carries, seen from
        ``i``, the ghost pressure ``p_j = p_i + rho g . r_ij`` (a Neumann
        condition ``dp/dn = rho g . n``), whose term ``w_ij rho g . r_ij``
        goes to the right-hand side (``ghost``), or the air pressure 0 (a
        Dirichlet neighbour) where ``p_old_i + rho g . r_ij < 0``, above the
        free surface. Otherwise walls are ordinary unknowns (or Dirichlet)
        and dummies are left out (Koshizuka and Oka 1996).
    rho, g : density and gravity vector (m/s^2), used with ``mirror``.
    p_old : (N,) the previous pressure, used with ``mirror`` (above).
    dist, wts : optional, each pair's distance and weight at ``re`` (the same
        bits as computing them: :func:`sim.kernels.neighbours.restrict_with_weights`).

    Returns
    -------
    A : ``scipy.sparse.csr_matrix`` (M, M), ``A_ii = sum_j w_ij + shift``
        over the fluid (and, without ``mirror``, wall) neighbours,
        ``A_ij = -w_ij`` for unknown ``j``.
    urows : (M,) int64, the particle index of each row.
    diag : (M,) the diagonal of ``A``.
    ghost : (M,) the known wall and dummy terms of the right-hand side
        (zero without ``mirror``).
    """
    urows = np.flatnonzero(unknown).astype(np.int64)
    M = len(urows)
    unk = np.full(len(pos), -1, np.int64)
    unk[urows] = np.arange(M)
    cap = np.zeros(M + 1, np.int64)          # a room for the diagonal and every pair of each row
    np.cumsum(start[urows + 1] - start[urows] + 1, out=cap[1:])
    room_indices = np.empty(cap[-1], np.int64)
    room_data = np.empty(cap[-1])
    cnt = np.empty(M, np.int64)
    diag = np.empty(M)
    ghost = np.empty(M)
    pold = np.zeros(len(pos)) if p_old is None else np.ascontiguousarray(p_old, dtype=np.float64)
    _row_fill(pos, kind, unk, urows, start, idx, re, wk, float(shift), bool(mirror), float(rho),
              float(g[0]), float(g[1]), pold, cap, room_indices, room_data, cnt, diag, ghost, dist, wts)
    indptr = np.zeros(M + 1, np.int64)
    np.cumsum(cnt, out=indptr[1:])
    small = max(M, int(indptr[-1])) < np.iinfo(np.int32).max     # scipy's own index type: no cast later
    itype = np.int32 if small else np.int64
    indices = np.empty(indptr[-1], itype)
    data = np.empty(indptr[-1])
    _compact_rows(cap, room_indices, room_data, indptr, indices, data)
    A = sp.csr_matrix((data, indices, indptr.astype(itype)), shape=(M, M))
    return A, urows, diag, ghost


# --------------------------------------------------------------------------- solve


@dataclass
class SolveResult:
    """Outcome of a PPE solve: solution, CG iterations, convergence flag, relative residual."""

    x: np.ndarray
    iters: int
    converged: bool
    residual: float


#: from this many unknowns on, ``auto`` preconditions CG with AMG when no
#: positions are given (its set-up pays off: CG-Jacobi iterations grow as
#: sqrt(N), AMG's stay at about 6)
AMG_MIN_UNKNOWNS = 50_000
#: aggregate size of the two-level preconditioner, in particle diameters
TWO_LEVEL_CELL = 6.0


def two_level(A, diag, pos, h: float):
    """Additive two-level preconditioner: Jacobi plus a coarse correction on aggregates.

    ``M^-1 r = D^-1 r + P (P^T A P)^-1 P^T r``, ``P`` the piecewise-constant
    prolongation from square aggregates of side ``h`` (the unknowns whose
    positions fall in one cell of a grid of spacing ``h``), the coarse matrix
    factorised by sparse LU. ``P^T A P`` is SPD when ``A`` is (every aggregate
    holds an unknown), so ``M`` is SPD. The coarse space carries the smooth,
    long-range part of the error that Jacobi is slow to remove: CG iterations
    stay at 15-25 whatever the size, against ~2 sqrt(N) with Jacobi alone
    (Nicolaides 1987 deflation; Toselli and Widlund 2005, ch. 3).
    """
    n = A.shape[0]
    cell = np.floor(np.asarray(pos, float) / h).astype(np.int64)
    cell -= cell.min(axis=0)
    key = cell[:, 0] * (int(cell[:, 1].max()) + 1) + cell[:, 1]
    _, lab = np.unique(key, return_inverse=True)
    nc = int(lab.max()) + 1
    P = sp.csr_matrix((np.ones(n), (np.arange(n), lab.ravel())), shape=(n, nc))
    Ac = (P.T @ (A @ P)).tocsc()
    lu = spla.splu(Ac)
    PT = P.T.tocsr()
    dinv = 1.0 / diag

    def apply(r):
        return dinv * r + P @ lu.solve(PT @ r)

    return spla.LinearOperator(A.shape, apply, dtype=np.float64)


#: the banded coarse factorisation is used while ``coarse size * bandwidth^2`` stays under this
#: (about 0.1 s of work); beyond it the two-level solve falls back to sparse LU with scipy's CG
BANDED_MAX_WORK = 2e8


@njit(**JIT)
def _aggregates(pos, h):
    """Aggregate of each unknown (a cell of side ``h``), numbered along the longer side of the box.

    Cells are numbered ``slow * n_fast + fast`` with the slow axis the one
    with more cells and then renumbered 0.. in that order, so two aggregates
    that touch differ by at most about ``2 n_fast`` in number: the coarse
    matrix is banded. Returns ``(lab, n_aggregates)``.
    """
    n = pos.shape[0]
    cx = np.empty(n, np.int64)
    cy = np.empty(n, np.int64)
    for i in range(n):      # the cells of :func:`two_level`: floor(pos / h), shifted to start at 0
        cx[i] = int(np.floor(pos[i, 0] / h))
        cy[i] = int(np.floor(pos[i, 1] / h))
    cx -= cx.min()
    cy -= cy.min()
    nx = cx.max() + 1
    ny = cy.max() + 1
    key = np.empty(n, np.int64)
    for i in range(n):
        key[i] = cx[i] * ny + cy[i] if nx >= ny else cy[i] * nx + cx[i]
    lab = np.empty(n, np.int64)
    if nx * ny <= 4 * n + 64:
        occ = np.full(nx * ny, -1, np.int64)
        for i in range(n):
            occ[key[i]] = 0
        nc = 0
        for c in range(nx * ny):
            if occ[c] == 0:
                occ[c] = nc
                nc += 1
        for i in range(n):
            lab[i] = occ[key[i]]
    else:   # a sparse box (stray clumps far apart): sort the keys
        uk = np.unique(key)
        nc = uk.shape[0]
        for i in range(n):
            lab[i] = np.searchsorted(uk, key[i])
    return lab, nc


@njit(**JIT)
def _coarse_band(indptr, indices, data, lab, nc):
    """Bandwidth ``bw`` of ``P^T A P`` and its lower band ``B[I, I - J] = (P^T A P)_IJ``, ``J <= I``."""
    M = indptr.shape[0] - 1
    bw = 0
    for m in range(M):
        for k in range(indptr[m], indptr[m + 1]):
            bw = max(bw, abs(lab[m] - lab[indices[k]]))
    B = np.zeros((nc, bw + 1))
    for m in range(M):
        I = lab[m]
        for k in range(indptr[m], indptr[m + 1]):
            J = lab[indices[k]]
            if J <= I:
                B[I, I - J] += data[k]
    return B, bw


@njit(**JIT)
def _band_cholesky(B, bw):
    """In place: the lower band of ``B`` becomes ``L`` with ``L L^T`` the SPD band matrix; False if not SPD."""
    nc = B.shape[0]
    for j in range(nc):
        s = B[j, 0]
        for k in range(1, min(bw, j) + 1):
            s -= B[j, k] * B[j, k]
        if not s > 0.0:
            return False
        ljj = np.sqrt(s)
        B[j, 0] = ljj
        for i in range(j + 1, min(nc, j + bw + 1)):
            # L[i, j] = (A[i, j] - sum_m L[i, m] L[j, m]) / L[j, j], m from max(i - bw, 0) to j - 1
            a = B[i, i - j]
            for m in range(max(i - bw, 0), j):
                a -= B[i, i - m] * B[j, j - m]
            B[i, i - j] = a / ljj
    return True


@njit(**JIT)
def _band_solve(L, bw, y):
    """In place: ``y <- (L L^T)^-1 y``."""
    nc = L.shape[0]
    for i in range(nc):
        a = y[i]
        for m in range(max(i - bw, 0), i):
            a -= L[i, i - m] * y[m]
        y[i] = a / L[i, 0]
    for i in range(nc - 1, -1, -1):
        a = y[i]
        for m in range(i + 1, min(nc, i + bw + 1)):
            a -= L[m, m - i] * y[m]
        y[i] = a / L[i, 0]


@njit(**JIT_PARALLEL)
def _matvec(indptr, indices, data, x, out):
    """``out = A x`` (CSR), the rows shared among the threads.

    Two rows at a time: a row's sum is one chain of dependent additions, and
    two such chains side by side keep the core's adders busy (the product
    of the dam break's 112k non-zeros 1.16x as fast on one thread). Each row
    is summed in its own order, as one row at a time would: the same bits.
    """
    M = indptr.shape[0] - 1
    for h in prange(M // 2):
        m = 2 * h
        k0 = indptr[m]
        k1 = indptr[m + 1]
        e1 = indptr[m + 2]
        n = min(k1 - k0, e1 - k1)
        a0 = 0.0
        a1 = 0.0
        for t in range(n):
            a0 += data[k0 + t] * x[indices[k0 + t]]
            a1 += data[k1 + t] * x[indices[k1 + t]]
        for k in range(k0 + n, k1):
            a0 += data[k] * x[indices[k]]
        for k in range(k1 + n, e1):
            a1 += data[k] * x[indices[k]]
        out[m] = a0
        out[m + 1] = a1
    if M % 2 == 1:
        m = M - 1
        a = 0.0
        for k in range(indptr[m], indptr[m + 1]):
            a += data[k] * x[indices[k]]
        out[m] = a


@njit(**JIT)
def _matvec_dot(indptr, indices, data, x, out):
    """``out = A x`` (:func:`_matvec`) and ``x . out``, the dot in row order on one thread (the same
    bits whatever the number of threads)."""
    _matvec(indptr, indices, data, x, out)
    s = 0.0
    for m in range(x.shape[0]):
        s += x[m] * out[m]
    return s


@njit(**JIT)
def _precondition(r, dinv, lab, L, bw, yc, z):
    """``z = D^-1 r + P (P^T A P)^-1 P^T r``; returns ``r . z``."""
    M = r.shape[0]
    yc[:] = 0.0
    for m in range(M):
        yc[lab[m]] += r[m]
    _band_solve(L, bw, yc)
    s = 0.0
    for m in range(M):
        z[m] = dinv[m] * r[m] + yc[lab[m]]
        s += r[m] * z[m]
    return s


@njit(**JIT)
def _pcg_two_level(indptr, indices, data, diag, b, x0, lab, L, bw, tol, maxiter):
    """Preconditioned CG (the two-level preconditioner, :func:`two_level`).

    Returns ``(x, iterations, relative residual, converged)``.

    Stops when the recursively updated residual is at most ``tol |b|``, as
    scipy's ``cg`` does; the residual returned is the true one of ``x``.
    """
    M = b.shape[0]
    x = x0.copy()
    q = np.empty(M)
    r = np.empty(M)
    _matvec_dot(indptr, indices, data, x, q)
    bn2 = 0.0
    for m in range(M):
        r[m] = b[m] - q[m]
        bn2 += b[m] * b[m]
    dinv = 1.0 / diag
    yc = np.empty(L.shape[0])
    z = np.empty(M)
    rz = _precondition(r, dinv, lab, L, bw, yc, z)
    p = z.copy()
    stop2 = tol * tol * bn2
    it = 0
    rr = 0.0
    for m in range(M):
        rr += r[m] * r[m]
    while rr > stop2 and it < maxiter:
        pq = _matvec_dot(indptr, indices, data, p, q)
        alpha = rz / pq
        rr = 0.0
        yc[:] = 0.0
        for m in range(M):
            # the update and the preconditioner's restriction P^T r in one pass (the sums of
            # _precondition, in its order)
            x[m] += alpha * p[m]
            rm = r[m] - alpha * q[m]
            r[m] = rm
            rr += rm * rm
            yc[lab[m]] += rm
        it += 1
        if rr <= stop2:
            break
        _band_solve(L, bw, yc)
        rz_new = 0.0
        for m in range(M):
            zm = dinv[m] * r[m] + yc[lab[m]]
            z[m] = zm
            rz_new += r[m] * zm
        beta = rz_new / rz
        rz = rz_new
        for m in range(M):
            p[m] = z[m] + beta * p[m]
    _matvec_dot(indptr, indices, data, x, q)
    res2 = 0.0
    for m in range(M):
        res2 += (b[m] - q[m]) ** 2
    return x, it, np.sqrt(res2 / bn2), rr <= stop2


def solve_two_level(A, diag, b, x0, pos, h, *, tol: float, maxiter: int):
    """CG with the two-level preconditioner of :func:`two_level`, all in numba.

    The same method as scipy's ``cg`` with :func:`two_level`, without its
    per-iteration Python calls and with the coarse matrix summed straight
    from ``A`` and factorised as a band (the aggregates are numbered along
    the longer side, so ``P^T A P`` has a bandwidth of a few tens). Returns
    ``(x, iterations, relative residual, converged)``, or None when the band would be
    too wide (:data:`BANDED_MAX_WORK`) or not positive definite; the caller
    then uses scipy.
    """
    A = A.tocsr()
    # unsigned views of the index arrays: numba then skips the negative-index
    # wrap-around test of every gather (the product runs in half the time)
    indptr, indices = (a.view(np.uint32 if a.dtype == np.int32 else np.uint64)
                       for a in (A.indptr, A.indices.astype(A.indptr.dtype, copy=False)))
    lab, nc = _aggregates(np.ascontiguousarray(pos, dtype=np.float64), float(h))
    B, bw = _coarse_band(indptr, indices, A.data, lab, nc)
    if nc * (bw + 1) ** 2 > BANDED_MAX_WORK or not _band_cholesky(B, bw):
        return None
    return _pcg_two_level(indptr, indices, A.data, np.asarray(diag, np.float64), np.asarray(b, np.float64),
                          np.asarray(x0, np.float64), lab, B, bw, float(tol), int(maxiter))


def solve_ppe(A, diag, b, x0, *, tol: float, maxiter: int, preconditioner: str, pos=None,
              d: float | None = None) -> SolveResult:
    """Solve ``A x = b`` by preconditioned conjugate gradients (scipy), warm-started at ``x0``.

    Parameters
    ----------
    A, diag : the SPD matrix and its diagonal (:func:`assemble_ppe`).
    b : right-hand side.  x0 : initial guess (the previous pressure).
    pos, d : (M, 2) positions of the unknowns and the particle diameter (for
        ``twolevel``).
    tol : relative residual ``|b - A x| / |b|`` to reach (``rtol`` of scipy).
    maxiter : iteration cap.
    preconditioner : ``auto`` (``twolevel`` when ``pos`` and ``d`` are
        given, else ``jacobi`` below :data:`AMG_MIN_UNKNOWNS` unknowns and
        ``amg`` above), ``twolevel`` (:func:`two_level` on aggregates of
        :data:`TWO_LEVEL_CELL` ``d``, solved in numba by
        :func:`solve_two_level`: 5.4 ms against scipy's 13 ms for the same
        21 iterations on a 13k-unknown falling-water system), ``none``, ``jacobi`` (symmetric diagonal scaling),
        ``ilu`` (``scipy.sparse.linalg.spilu``, drop tolerance 1e-4) or
        ``amg`` (pyamg classical Ruge-Stueben AMG, one V-cycle per application).

    Returns
    -------
    :class:`SolveResult`; ``residual`` is the true relative residual of the
    returned ``x`` (0 when ``b`` is zero).
    """
    M = A.shape[0]
    if M == 0:
        return SolveResult(np.zeros(0), 0, True, 0.0)
    # not np.linalg.norm: a BLAS call, whose threads took 3-14 ms to wake for a 15k vector on a loaded
    # machine (the whole two-level solve takes about 10); the scipy paths below need the norm itself
    if not np.any(b):
        return SolveResult(np.zeros(M), 0, True, 0.0)
    if preconditioner == "auto":
        if pos is not None and d is not None:
            preconditioner = "twolevel"
        else:
            preconditioner = "amg" if M >= AMG_MIN_UNKNOWNS else "jacobi"
    if preconditioner == "twolevel" and (pos is None or d is None):
        raise ValueError("the twolevel preconditioner needs the positions of the unknowns and d")
    iters = [0]

    def count(_):
        iters[0] += 1

    if preconditioner == "twolevel":
        out = solve_two_level(A, diag, b, x0, pos, TWO_LEVEL_CELL * d, tol=tol, maxiter=maxiter)
        if out is not None:
            x, iters, res, conv = out
            return SolveResult(x, int(iters), bool(conv) or res <= tol, float(res))
    bnorm = float(np.linalg.norm(b))
    if preconditioner == "jacobi":
        s = 1.0 / np.sqrt(diag)
        As = A.copy()
        _scale_sym(As.indptr, As.indices, As.data, s)
        y, info = spla.cg(As, b * s, x0=x0 / s, rtol=tol, atol=0.0, maxiter=maxiter, callback=count)
        x = y * s
    else:
        Mop = None
        if preconditioner == "twolevel":
            Mop = two_level(A, diag, pos, TWO_LEVEL_CELL * d)
        elif preconditioner == "ilu":
            ilu = spla.spilu(A.tocsc(), drop_tol=1e-4, fill_factor=10)
            Mop = spla.LinearOperator(A.shape, ilu.solve)
        elif preconditioner == "amg":
            import pyamg

            # classical (Ruge-Stueben) AMG: the PPE matrix is an M-matrix; at 20k
            # unknowns its set-up plus solve took half the time of smoothed
            # aggregation (benchmarks/bench_mps.py)
            ml = pyamg.ruge_stuben_solver(A, max_coarse=500)
            Mop = ml.aspreconditioner(cycle="V")
        elif preconditioner != "none":
            raise ValueError(f"unknown preconditioner '{preconditioner}'")
        x, info = spla.cg(A, b, x0=x0, rtol=tol, atol=0.0, maxiter=maxiter, M=Mop, callback=count)
    res = float(np.linalg.norm(b - A @ x)) / bnorm
    converged = bool(info == 0) or res <= tol
    return SolveResult(x, iters[0], converged, res)
