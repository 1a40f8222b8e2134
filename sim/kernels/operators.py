"""MPS particle interaction models as flat kernels over CSR neighbour lists.

Symbols: ``r_ij = r_j - r_i``, ``r = |r_ij|``, ``w_ij = w(r, re)`` (see
:mod:`sim.kernels.weights`; ``wk`` is the weight code), ``n0`` and
``lambda`` the lattice reference values for the same ``re``, ``D = 2``.
Every kernel takes a neighbour list ``(start, idx)`` that holds AT LEAST the
pairs within ``re`` (a list built for a larger radius is fine: each pair is
tested against ``re``). Kinds: 0 fluid, 1 wall, 2 dummy (:mod:`sim.state`).

Models (Koshizuka and Oka 1996 unless stated):

- number density (6): ``n_i = sum_j w_ij`` over all particles;
- Laplacian (3): ``<lap phi>_i = 2 D / (lambda n0) sum_j (phi_j - phi_i) w_ij``;
- gradient (2): ``<grad p>_i = D / n0 sum_j (p_j - p^_i) r_ij / r^2 w_ij``,
  ``p^_i`` the minimum pressure of ``i`` and its neighbours (stability:
  every pair force is repulsive);
- CMPS gradient (after Khayyer and Gotoh 2008): antisymmetric pair terms
  ``D / n0 sum_j (p_i + p_j) r_ij / r^2 w_ij`` between fluid particles, so
  that the pressure forces conserve momentum. The published form subtracts
  ``p^_i + p^_j``; with ``p^`` each particle's neighbourhood minimum that
  pair term is the same constant ``2 G re`` on both sides of a particle in a
  linear field ``p = G . r`` and the gradient of a hydrostatic field comes
  out as zero on a regular lattice (checked numerically), so the background
  is not subtracted here (pressures are clipped non-negative, so every pair
  force is repulsive);
- corrected gradient (:func:`corrected_gradient`): the renormalised,
  first-order consistent form, the default;
- divergence: ``<div u>_i = D / n0 sum_j (u_j - u_i) . r_ij / r^2 w_ij``;
- material derivative of the number density, for the higher-order source
  (Khayyer and Gotoh 2009): ``Dn_i/Dt = sum_j w'(r) (r_ij . u_ij) / r``.

Pressures and gradients use fluid and wall particles only (dummies have no
pressure); number density, divergence and viscosity use all particles, the
walls and dummies with their prescribed velocity.

References
----------
S. Koshizuka and Y. Oka, Nucl. Sci. Eng. 123 (1996) 421-434.
A. Khayyer and H. Gotoh, Development of CMPS method for accurate water-surface
tracking in breaking waves, Coast. Eng. J. 50 (2008) 179-207.
A. Khayyer and H. Gotoh, Modified moving particle semi-implicit methods for
the prediction of 2D wave impact pressure, Coast. Eng. 56 (2009) 419-440.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .conf import JIT, JIT_PARALLEL
from .weights import R_MIN_FRAC, weight, weights_into

#: shares of the rows of a buffered kernel (:func:`density_pass`), each with its own buffers: the
#: threads take them in equal runs (16 each on 2 threads), so up to this many threads find work
BUFFER_PARTS = 32

# Row split: the kernels' parallel loops run over the list of the rows they evaluate
# (``np.flatnonzero(rows)``), not over every particle with a test, so that each thread gets as
# many rows. A case lists its fluid first and its walls and dummies after it: over every
# particle, the first of two threads got 63 % of the dam break's fluid rows (the corrected
# gradient at its t = 0.8 s frame 1.16x as fast with the rows split). Each row is summed as
# before: the same bits.


@njit(**JIT)
def dweight(r, re, kind):
    """``dw/dr`` of the weight (0 beyond ``re``); standard: ``-re/r^2`` (at ``r >= R_MIN_FRAC re``)."""
    if r > re:
        return 0.0
    if kind == 1:
        q = r / re
        a = 1.0 - q
        return -20.0 * q * a * a * a / re
    rr = max(r, R_MIN_FRAC * re)
    return -re / (rr * rr)


@njit(**JIT)
def longest_row(start, rows):
    """The most pairs of any row listed in ``rows`` (indices): the size of a row's buffers."""
    m = 0
    for t in range(rows.shape[0]):
        i = rows[t]
        m = max(m, start[i + 1] - start[i])
    return m


@njit(**JIT_PARALLEL)
def density_pass(pos, kind, start, idx, re, wk, wk2, l0, rows, vel, u, re_lap, wk_lap, coef, lap_rows,
                 dist=None, wts=None, same=None):
    """The number-density sums of the scheme and what shares their neighbour loop.

    Over ``rows``: ``n, asym, nfluid`` of :func:`density_asymmetry` (weight
    ``wk``), ``n2`` (weight ``wk2``; skipped, 0, when ``wk2 < 0``) and the
    divergence sum ``div = sum_j (u_j - u_i) . r_ij / r^2 w2_ij`` of ``vel``
    (``w2`` the weight ``wk2``, or ``wk`` when ``wk2 < 0``; skipped when
    ``vel`` is empty, (0, 2)). Over ``lap_rows``: :func:`laplacian_vector`
    of ``u`` (radius ``re_lap``, weight ``wk_lap``, factor ``coef``; skipped
    when ``u`` is empty). Each result is bit for bit that of its own kernel
    (same pairs, same order, same arithmetic).

    ``dist``, ``wts``, ``same`` (optional): each pair's distance and weight
    ``w2`` (the weight ``wk2``, or ``wk`` when ``wk2 < 0``, at ``re``),
    computed at other positions, which ``pos`` equals at the particles set
    in ``same``: a pair of two such particles takes them instead of
    computing its own (the same bits; the scheme's walls fall with gravity
    in ``pos`` while its fluid stays at ``r*``).

    Without ``dist`` a row runs in three loops: its pairs within reach are
    gathered into buffers (a set for each of :data:`BUFFER_PARTS` shares of
    the rows), their square roots and weights taken in loops without a jump
    (:func:`sim.kernels.weights.weights_into`), and the sums taken over the
    buffers in the row's order, a pair beyond a radius adding its weight 0
    (which leaves a sum as it was): the same bits as one loop over the
    pairs, where a test that the distances make unpredictable stood between
    each pair's loads and its square root and division (the classification
    at the end of a step at the dam break's t = 0.8 s frame, 257k pairs:
    1.8 against 3.5 ms on one thread; in the step, on two, 1.77 against
    2.85 ms, the step 1.08x as fast). With ``dist``, most pairs need no
    square root and one weight, and one loop is quicker (a buffered form
    took twice as long).

    Returns ``n, asym, nfluid, n2, div, lap``.
    """
    N = pos.shape[0]
    n = np.zeros(N)
    n2 = np.zeros(N)
    div = np.zeros(N)
    asym = np.zeros(N)
    nfluid = np.zeros(N, np.int64)
    lap = np.zeros((N, 2))
    with_div = vel.shape[0] == N
    with_lap = u.shape[0] == N
    # pairs beyond both radii (with a margin over the rounding of the square root) are left out before
    # the square root: the skin of a list holds a fifth to a half of its pairs (changes no sum)
    reach = max(re, re_lap) if with_lap else re
    out2 = reach * reach * (1.0 + 1e-9)
    rl = np.flatnonzero(rows | lap_rows) if with_lap else np.flatnonzero(rows)     # (row split, above)
    longest = longest_row(start, rl) if dist is None else 0
    # the rows in BUFFER_PARTS shares, each with its buffers (allocated here: buffers allocated by
    # the threads themselves, a set for each block of 64 rows, made the rest of a dam-break step
    # 0.8 ms slower, as much as the buffers saved)
    R = rl.shape[0]
    parts = BUFFER_PARTS
    BJ = np.empty((parts, longest), np.int64)
    BF = np.empty((parts, 6, longest))
    for part in prange(parts):
        bj = BJ[part]
        bdx = BF[part, 0]
        bdy = BF[part, 1]
        br = BF[part, 2]
        bw = BF[part, 3]
        bw2 = BF[part, 4]
        bwl = BF[part, 5]
        for t in range(part * R // parts, (part + 1) * R // parts):
            i = rl[t]
            row = rows[i]
            lrow = with_lap and lap_rows[i]
            s = 0.0
            s2 = 0.0
            sd = 0.0
            sx = 0.0
            sy = 0.0
            c = 0
            ax = 0.0
            ay = 0.0
            xi = pos[i, 0]
            yi = pos[i, 1]
            if dist is None:
                # 1. the pairs within reach, in the row's order (each written, the end moved past the kept)
                m = 0
                for k in range(start[i], start[i + 1]):
                    j = idx[k]
                    dx = pos[j, 0] - xi
                    dy = pos[j, 1] - yi
                    r2 = dx * dx + dy * dy
                    bj[m] = j
                    bdx[m] = dx
                    bdy[m] = dy
                    br[m] = r2
                    m += 1 if r2 <= out2 else 0
                # 2. distances and weights, no jump
                for q in range(m):
                    br[q] = np.sqrt(br[q])
                weights_into(br, m, re, wk, bw)
                if wk2 >= 0:
                    weights_into(br, m, re, wk2, bw2)
                if with_lap:
                    weights_into(br, m, re_lap, wk_lap, bwl)
                # 3. the sums in the row's order, a pair beyond a radius adding 0 (its weight)
                for q in range(m):
                    j = bj[q]
                    r = br[q]
                    dx = bdx[q]
                    dy = bdy[q]
                    inside = r <= re
                    w = bw[q]
                    s += w
                    w2 = w
                    if wk2 >= 0:
                        w2 = bw2[q]
                        s2 += w2
                    if with_div and inside:
                        r2 = dx * dx + dy * dy
                        if r2 > 0.0:
                            sd += ((vel[j, 0] - vel[i, 0]) * dx + (vel[j, 1] - vel[i, 1]) * dy) / r2 * w2
                    sx += w * dx
                    sy += w * dy
                    c += 1 if inside and kind[j] == 0 else 0
                    if with_lap:
                        ax += (u[j, 0] - u[i, 0]) * bwl[q]
                        ay += (u[j, 1] - u[i, 1]) * bwl[q]
            else:
                for k in range(start[i], start[i + 1]):
                    j = idx[k]
                    dx = pos[j, 0] - xi
                    dy = pos[j, 1] - yi
                    r2 = dx * dx + dy * dy
                    if r2 > out2:
                        continue
                    known = same[i] and same[j]
                    wg = wts[k] if known else 0.0
                    r = dist[k] if known else np.sqrt(r2)
                    if row and r <= re:
                        if known and wk2 < 0:
                            w = wg
                        else:
                            w = weight(r, re, wk)
                        s += w
                        w2 = w
                        if wk2 >= 0:
                            w2 = wg if known else weight(r, re, wk2)
                            s2 += w2
                        if with_div and r2 > 0.0:
                            sd += ((vel[j, 0] - vel[i, 0]) * dx + (vel[j, 1] - vel[i, 1]) * dy) / r2 * w2
                        sx += w * dx
                        sy += w * dy
                        if kind[j] == 0:
                            c += 1
                    if lrow and r <= re_lap:
                        w = weight(r, re_lap, wk_lap)
                        ax += (u[j, 0] - u[i, 0]) * w
                        ay += (u[j, 1] - u[i, 1]) * w
            if row:
                n[i] = s
                n2[i] = s2
                div[i] = sd
                nfluid[i] = c
                if s > 0.0:
                    asym[i] = np.sqrt(sx * sx + sy * sy) / (l0 * s)
            if lrow:
                lap[i, 0] = coef * ax
                lap[i, 1] = coef * ay
    return n, asym, nfluid, n2, div, lap


_NONE2 = np.zeros((0, 2))
_NONE_ROWS = np.zeros(0, np.bool_)


def density_divergence(pos, vel, kind, start, idx, re, wk, wk2, l0, rows):
    """:func:`density_pass` without the Laplacian: ``n, asym, nfluid, n2, div``."""
    return density_pass(pos, kind, start, idx, re, wk, wk2, l0, rows, vel, _NONE2, re, wk, 1.0, _NONE_ROWS)[:5]


def density_asymmetry_two(pos, kind, start, idx, re, wk, wk2, l0, rows):
    """:func:`density_asymmetry` with weight ``wk``, plus the number density with ``wk2`` (one pass).

    Returns ``n, asym, nfluid`` (weight ``wk``) and ``n2`` (weight ``wk2``).
    """
    return density_divergence(pos, _NONE2, kind, start, idx, re, wk, wk2, l0, rows)[:4]


def density_asymmetry(pos, kind, start, idx, re, wk, l0, rows):
    """Number density, neighbourhood asymmetry and fluid neighbour count.

    Parameters
    ----------
    pos : (N, 2) positions.  kind : (N,) int8 kinds.
    start, idx : CSR neighbour list (at least the pairs within ``re``).
    re : radius (m).  wk : weight code.  l0 : lattice spacing (m).
    rows : (N,) bool, the particles to evaluate (others get 0).

    Returns
    -------
    n : ``sum_j w_ij`` over every particle kind (eq. (6)).
    asym : ``|sum_j w_ij r_ij| / (l0 sum_j w_ij)`` (0 with no neighbour).
    nfluid : number of FLUID neighbours within ``re``.
    """
    return density_divergence(pos, _NONE2, kind, start, idx, re, wk, -1, l0, rows)[:3]


def density_laplacian(pos, kind, start, idx, re, wk, l0, rows, u, re_lap, wk_lap, coef, lap_rows):
    """:func:`density_asymmetry` over ``rows`` and :func:`laplacian_vector` of ``u`` over ``lap_rows``, one pass.

    The scheme's classification at ``r^{n+1}`` and the viscous term of the
    next step use the same positions and list (:func:`density_pass`).
    Returns ``n, asym, nfluid, lap``.
    """
    out = density_pass(pos, kind, start, idx, re, wk, -1, l0, rows, _NONE2, u, re_lap, wk_lap, coef, lap_rows)
    return out[0], out[1], out[2], out[5]


@njit(**JIT_PARALLEL)
def laplacian_vector(u, pos, start, idx, re, wk, coef, rows):
    """``coef * sum_j (u_j - u_i) w_ij`` for the rows set in ``rows`` (0 elsewhere).

    With ``coef = 2 D / (lambda n0)`` this is the MPS Laplacian (3) of the
    vector field ``u`` (N, 2), summed over all particle kinds.
    """
    N = pos.shape[0]
    out = np.zeros((N, 2))
    rl = np.flatnonzero(rows)      # the set rows, as many to each thread (row split, above)
    for t in prange(rl.shape[0]):
        i = rl[t]
        ax = 0.0
        ay = 0.0
        xi = pos[i, 0]
        yi = pos[i, 1]
        for k in range(start[i], start[i + 1]):
            j = idx[k]
            dx = pos[j, 0] - xi
            dy = pos[j, 1] - yi
            r = np.sqrt(dx * dx + dy * dy)
            if r <= re:
                w = weight(r, re, wk)
                ax += (u[j, 0] - u[i, 0]) * w
                ay += (u[j, 1] - u[i, 1]) * w
        out[i, 0] = coef * ax
        out[i, 1] = coef * ay
    return out


@njit(**JIT_PARALLEL)
def laplacian_scalar(phi, pos, kind, start, idx, re, wk, coef, rows, with_dummies):
    """``coef * sum_j (phi_j - phi_i) w_ij`` (the MPS Laplacian (3) of a scalar).

    Dummies (kind 2) take part only when ``with_dummies`` is true.
    """
    N = pos.shape[0]
    out = np.zeros(N)
    rl = np.flatnonzero(rows)      # the set rows, as many to each thread (row split, above)
    for t in prange(rl.shape[0]):
        i = rl[t]
        a = 0.0
        xi = pos[i, 0]
        yi = pos[i, 1]
        for k in range(start[i], start[i + 1]):
            j = idx[k]
            if kind[j] == 2 and not with_dummies:
                continue
            dx = pos[j, 0] - xi
            dy = pos[j, 1] - yi
            r = np.sqrt(dx * dx + dy * dy)
            if r <= re:
                a += (phi[j] - phi[i]) * weight(r, re, wk)
        out[i] = coef * a
    return out


@njit(**JIT_PARALLEL)
def divergence(u, pos, start, idx, re, wk, coef, rows):
    """``coef * sum_j (u_j - u_i) . r_ij / r^2 w_ij``; ``coef = D / n0`` gives div u."""
    N = pos.shape[0]
    out = np.zeros(N)
    rl = np.flatnonzero(rows)      # the set rows, as many to each thread (row split, above)
    for t in prange(rl.shape[0]):
        i = rl[t]
        a = 0.0
        xi = pos[i, 0]
        yi = pos[i, 1]
        for k in range(start[i], start[i + 1]):
            j = idx[k]
            dx = pos[j, 0] - xi
            dy = pos[j, 1] - yi
            r2 = dx * dx + dy * dy
            r = np.sqrt(r2)
            if r <= re and r2 > 0.0:
                a += ((u[j, 0] - u[i, 0]) * dx + (u[j, 1] - u[i, 1]) * dy) / r2 * weight(r, re, wk)
        out[i] = coef * a
    return out


@njit(**JIT_PARALLEL)
def density_rate(u, pos, start, idx, re, wk, rows):
    """``Dn_i/Dt = sum_j w'(r) (r_ij . u_ij) / r`` (Khayyer and Gotoh 2009), all kinds."""
    N = pos.shape[0]
    out = np.zeros(N)
    rl = np.flatnonzero(rows)      # the set rows, as many to each thread (row split, above)
    for t in prange(rl.shape[0]):
        i = rl[t]
        a = 0.0
        xi = pos[i, 0]
        yi = pos[i, 1]
        for k in range(start[i], start[i + 1]):
            j = idx[k]
            dx = pos[j, 0] - xi
            dy = pos[j, 1] - yi
            r = np.sqrt(dx * dx + dy * dy)
            if r <= re and r > 0.0:
                a += dweight(r, re, wk) * ((u[j, 0] - u[i, 0]) * dx + (u[j, 1] - u[i, 1]) * dy) / r
        out[i] = a
    return out


@njit(**JIT_PARALLEL)
def min_pressure(p, pos, kind, start, idx, re, rows):
    """``p^_i = min(p_i, min_j p_j)`` over fluid and wall neighbours within ``re`` (dummies left out)."""
    N = pos.shape[0]
    out = p.copy()
    rl = np.flatnonzero(rows)      # the set rows, as many to each thread (row split, above)
    for t in prange(rl.shape[0]):
        i = rl[t]
        m = p[i]
        xi = pos[i, 0]
        yi = pos[i, 1]
        for k in range(start[i], start[i + 1]):
            j = idx[k]
            if kind[j] == 2:
                continue
            dx = pos[j, 0] - xi
            dy = pos[j, 1] - yi
            if dx * dx + dy * dy <= re * re and p[j] < m:
                m = p[j]
        out[i] = m
    return out


@njit(**JIT_PARALLEL)
def pressure_gradient(p, phat, pos, kind, start, idx, re, wk, coef, rows, cmps):
    """Pressure gradient (2) with the minimum-pressure shift, or the antisymmetric form.

    Parameters
    ----------
    p : (N,) pressures (walls included).  phat : (N,) minimum pressures
        (:func:`min_pressure`).
    coef : ``D / n0``.
    cmps : False for the standard form ``sum_j (p_j - p^_i) r_ij / r^2 w_ij``
        (Koshizuka and Oka 1996); True for the antisymmetric fluid-fluid pair
        term ``(p_i + p_j)`` (module notes on CMPS); wall pairs keep the
        standard term.

    Returns
    -------
    (N, 2) gradient for the rows set in ``rows``; dummies never contribute.
    """
    N = pos.shape[0]
    out = np.zeros((N, 2))
    rl = np.flatnonzero(rows)      # the set rows, as many to each thread (row split, above)
    for t in prange(rl.shape[0]):
        i = rl[t]
        sx = 0.0
        sy = 0.0
        xi = pos[i, 0]
        yi = pos[i, 1]
        for k in range(start[i], start[i + 1]):
            j = idx[k]
            if kind[j] == 2:
                continue
            dx = pos[j, 0] - xi
            dy = pos[j, 1] - yi
            r2 = dx * dx + dy * dy
            r = np.sqrt(r2)
            if r > re or r2 == 0.0:
                continue
            if cmps and kind[j] == 0:
                dp = p[i] + p[j]
            else:
                dp = p[j] - phat[i]
            f = dp / r2 * weight(r, re, wk)
            sx += f * dx
            sy += f * dy
        out[i, 0] = coef * sx
        out[i, 1] = coef * sy
    return out


@njit(**JIT)
def wall_pressure(p, pos, kind, start, idx, re, wk, rho, gx, gy, rows):
    """Pressure of wall rows extrapolated from their fluid neighbours (``mirror`` walls).

    ``p_w = sum_f w_wf (p_f + rho g . (r_w - r_f)) / sum_f w_wf`` (Adami, Hu
    and Adams 2012), at least 0 (a wall above the free surface holds air);
    0 for a wall with no fluid neighbour within ``re``.

    Serial: the walls' rows are a tenth of the paper preset's and take
    0.07 ms on one thread, while a parallel region waits for a worker that
    the scheduler of a loaded machine has set aside (measured 2.4 ms there).
    """
    N = pos.shape[0]
    out = p.copy()
    for i in range(N):
        if not rows[i]:
            continue
        s = 0.0
        a = 0.0
        xi = pos[i, 0]
        yi = pos[i, 1]
        for k in range(start[i], start[i + 1]):
            j = idx[k]
            if kind[j] != 0:
                continue
            dx = xi - pos[j, 0]
            dy = yi - pos[j, 1]
            r = np.sqrt(dx * dx + dy * dy)
            if r <= re:
                w = weight(r, re, wk)
                s += w
                a += w * (p[j] + rho * (gx * dx + gy * dy))
        out[i] = max(a / s, 0.0) if s > 0.0 else 0.0
    return out


@njit(**JIT_PARALLEL)
def collision(pos, vel, kind, start, idx, dist, restitution, dt, rows):
    """Koshizuka's collision model against particle clustering.

    Every pair closer than ``dist`` whose normal relative velocity
    ``v_n = (u_j - u_i) . e_ij`` (``e_ij = r_ij / r``) is negative (approaching)
    exchanges the impulse that leaves it with ``-restitution * v_n``: between
    two fluid particles (equal mass) ``du_i = (1 + e) / 2 v_n e_ij`` and
    ``du_j = -du_i`` (momentum conserved); against a wall or dummy (moving
    with its prescribed velocity, infinite mass) ``du_i = (1 + e) v_n e_ij``.
    All pairs are evaluated from the velocities before the collision, so the
    result does not depend on the order. Positions move by ``dt du_i``.

    Returns (new positions, new velocities, number of colliding pairs seen
    from the rows); rows not in ``rows`` are unchanged.

    References
    ----------
    S. Koshizuka, A. Nobe and Y. Oka, Numerical analysis of breaking waves
    using the moving particle semi-implicit method, Int. J. Numer. Meth.
    Fluids 26 (1998) 751-769; B.-H. Lee et al., Comput. Methods Appl. Mech.
    Engrg. 200 (2011) 1113-1125 (restitution 0.2).
    """
    newpos = pos.copy()
    newvel = vel.copy()
    hits = 0
    d2 = dist * dist
    rl = np.flatnonzero(rows)      # the set rows (row split, above)
    for t in prange(rl.shape[0]):
        i = rl[t]
        xi = pos[i, 0]
        yi = pos[i, 1]
        ux = 0.0
        uy = 0.0
        c = 0
        for k in range(start[i], start[i + 1]):
            j = idx[k]
            dx = pos[j, 0] - xi
            dy = pos[j, 1] - yi
            r2 = dx * dx + dy * dy
            if r2 < d2 and r2 > 0.0:
                r = np.sqrt(r2)
                ex = dx / r
                ey = dy / r
                vn = (vel[j, 0] - vel[i, 0]) * ex + (vel[j, 1] - vel[i, 1]) * ey
                if vn < 0.0:
                    f = (1.0 + restitution) * vn
                    if kind[j] == 0:
                        f *= 0.5
                    ux += f * ex
                    uy += f * ey
                    c += 1
        hits += c      # a reduction of the prange loop (an update inside the pair loop is not seen as one)
        newvel[i, 0] = vel[i, 0] + ux
        newvel[i, 1] = vel[i, 1] + uy
        newpos[i, 0] = xi + dt * ux
        newpos[i, 1] = yi + dt * uy
    return newpos, newvel, hits


@njit(**JIT)
def max_displacement(a, b, rows):
    """``max_i |a_i - b_i|`` over the rows set in ``rows`` (serial: waking the threads costs more)."""
    m = 0.0
    for i in range(a.shape[0]):
        if rows[i]:
            dx = a[i, 0] - b[i, 0]
            dy = a[i, 1] - b[i, 1]
            m = max(m, dx * dx + dy * dy)
    return np.sqrt(m)


@njit(**JIT_PARALLEL)
def corrected_gradient(p, pos, kind, start, idx, re, wk, rows, mirror, rho, gx, gy, band, dist=None, wts=None):
    """Gradient with the renormalisation (correction) matrix, exact for linear fields.

    ``<grad p>_i = M_i^-1 sum_j (p_j - p_i) r_ij / r^2 w_ij``,
    ``M_i = sum_j w_ij r_ij (x) r_ij / r^2`` (Randles and Libersky 1996;
    Khayyer and Gotoh 2011, "gradient correction"): exact for a linear ``p``
    whatever the particle arrangement, so a hydrostatic field exerts no
    spurious force on a disordered arrangement.

    Parameters
    ----------
    p : (N,) pressures.  pos, kind, start, idx : particles and neighbour list.
    re : radius (m).  wk : weight code.  rows : (N,) bool, rows to evaluate.
    mirror : a wall or dummy neighbour carries the ghost pressure
        ``g_ij = p_i + rho g . r_ij`` (the Neumann condition of the PPE). A
        wall whose own (extrapolated) pressure ``p_j`` exceeds the ghost by
        more than ``2 band`` carries ``g_ij + (p_j - g_ij - 2 band)``: where
        water is thrown against a wall (a surge toe, whose surface particles
        hold ``p = 0``) the wall pushes back with the pressure of the water
        around it, while at a still contact line (a difference of a few Pa)
        the ghost alone acts. A neighbour whose pressure is below ``-band``
        (clearly above the free surface) is left out like air; otherwise
        negative values are taken as 0. Without ``mirror`` walls carry their
        own pressure (left out when not positive) and dummies are left out.
    rho, gx, gy : density and gravity vector.
    band : Pa, ``rho g d / 2`` from the scheme (see ``mirror``).
    dist, wts : optional, each pair's distance and weight ``weight(r, re,
        wk)`` (:func:`sim.kernels.neighbours.restrict_with_weights`, the same
        bits), which then are not computed again.

    Returns
    -------
    (N, 2) gradient. Where ``M_i`` is nearly singular
    (``det M_i < 0.05 (sum_j w_ij)^2``: too few neighbours or all in a line)
    the uncorrected ``2 / sum_j w_ij`` replaces ``M_i^-1``.

    Notes
    -----
    A wall above the free surface taken as a point at pressure 0 would draw
    the water up the wall (a consistent gradient points to low pressure);
    leaving it out treats it as the air it stands in.
    """
    N = pos.shape[0]
    out = np.zeros((N, 2))
    rl = np.flatnonzero(rows)      # the set rows, as many to each thread (row split, above)
    for t in prange(rl.shape[0]):
        i = rl[t]
        sx = 0.0
        sy = 0.0
        mxx = 0.0
        mxy = 0.0
        myy = 0.0
        sw = 0.0
        xi = pos[i, 0]
        yi = pos[i, 1]
        for k in range(start[i], start[i + 1]):
            j = idx[k]
            dx = pos[j, 0] - xi
            dy = pos[j, 1] - yi
            r2 = dx * dx + dy * dy
            if dist is None:
                r = np.sqrt(r2)
            else:
                r = dist[k]
            if r > re or r2 == 0.0:
                continue
            if kind[j] == 0:
                pj = p[j]
            elif mirror:
                pj = p[i] + rho * (gx * dx + gy * dy)
                if kind[j] == 1:
                    pj += max(p[j] - pj - 2.0 * band, 0.0)
                if pj < -band:
                    continue
                pj = max(pj, 0.0)
            elif kind[j] == 1 and p[j] > 0.0:
                pj = p[j]
            else:
                continue
            if wts is None:
                w = weight(r, re, wk)
            else:
                w = wts[k]
            f = (pj - p[i]) / r2 * w
            sx += f * dx
            sy += f * dy
            mxx += w * dx * dx / r2
            mxy += w * dx * dy / r2
            myy += w * dy * dy / r2
            sw += w
        det = mxx * myy - mxy * mxy
        if sw > 0.0 and det > 0.05 * sw * sw:
            out[i, 0] = (myy * sx - mxy * sy) / det
            out[i, 1] = (-mxy * sx + mxx * sy) / det
        elif sw > 0.0:
            out[i, 0] = 2.0 * sx / sw
            out[i, 1] = 2.0 * sy / sw
    return out


@njit(**JIT_PARALLEL)
def pair_repulsion(pos, vel, kind, start, idx, dist, coef, dt, rows, kick):
    """Restore the spacing of pairs closer than ``dist``: a momentum-conserving repulsion.

    Every pair with ``r < dist`` gets the velocity change that would open
    it by the fraction ``coef`` of its deficit ``dist - r`` in one step:
    ``du_i = -coef (dist - r) / dt e_ij / 2`` between two fluid particles
    (``du_j = -du_i``: momentum conserved) and ``-coef (dist - r) / dt e_ij``
    against a wall or dummy (which does not move), ``e_ij = r_ij / r``.
    Positions move by ``dt du_i``; with ``kick`` false only the positions
    change (a pure shift), which measured worse: the velocity change is what
    damps a disordered arrangement. All pairs are evaluated from the same
    positions, so the result does not depend on the order.

    This keeps particles from clustering and from entering walls where the
    consistent (corrected) pressure gradient, which has no repulsive part,
    would let them: the idea of the dynamic stabilisation of Tsuruta,
    Khayyer and Gotoh (2013, Comput. Fluids 82, 158-164), here in its
    simplest kinematic form.

    Returns (new positions, new velocities, number of pairs seen from the rows).
    """
    newpos = pos.copy()
    newvel = vel.copy()
    hits = 0
    d2 = dist * dist
    rl = np.flatnonzero(rows)      # the set rows (row split, above)
    for t in prange(rl.shape[0]):
        i = rl[t]
        xi = pos[i, 0]
        yi = pos[i, 1]
        ux = 0.0
        uy = 0.0
        c = 0
        for k in range(start[i], start[i + 1]):
            j = idx[k]
            dx = pos[j, 0] - xi
            dy = pos[j, 1] - yi
            r2 = dx * dx + dy * dy
            if r2 < d2 and r2 > 0.0:
                r = np.sqrt(r2)
                f = coef * (dist - r) / dt
                if kind[j] == 0:
                    f *= 0.5
                ux -= f * dx / r
                uy -= f * dy / r
                c += 1
        hits += c      # a reduction of the prange loop (an update inside the pair loop is not seen as one)
        newvel[i, 0] = vel[i, 0] + ux if kick else vel[i, 0]
        newvel[i, 1] = vel[i, 1] + uy if kick else vel[i, 1]
        newpos[i, 0] = xi + dt * ux
        newpos[i, 1] = yi + dt * uy
    return newpos, newvel, hits


# ---------------------------------------------------------------------------- gradient models
# The pressure gradient of the correction step, chosen by name (:data:`GRADIENTS`, as the PPE
# sources are in :data:`sim.kernels.ppe.SOURCES`). Each takes the same keywords and ignores
# those it does not need: ``p`` (walls included), ``pos``, ``kind``, ``start``, ``idx`` (at least
# the pairs within ``re``), ``re``, ``wk``, ``n0`` (the solver weight's reference density),
# ``rows``, ``mirror``, ``rho``, ``g`` (gravity vector), ``band`` (Pa, :func:`corrected_gradient`) and
# ``dist``, ``wts`` (each pair's distance and weight at ``re``, or None).


def gradient_standard(*, p, pos, kind, start, idx, re, wk, n0, rows, **_):
    """Gradient (2) with the minimum-pressure shift (Koshizuka and Oka 1996), :func:`pressure_gradient`."""
    phat = min_pressure(p, pos, kind, start, idx, re, rows)
    return pressure_gradient(p, phat, pos, kind, start, idx, re, wk, 2 / n0, rows, False)


def gradient_cmps(*, p, pos, kind, start, idx, re, wk, n0, rows, **_):
    """The antisymmetric fluid-pair form (after Khayyer and Gotoh 2008), :func:`pressure_gradient`."""
    phat = min_pressure(p, pos, kind, start, idx, re, rows)
    return pressure_gradient(p, phat, pos, kind, start, idx, re, wk, 2 / n0, rows, True)


def gradient_corrected(*, p, pos, kind, start, idx, re, wk, rows, mirror, rho, g, band, dist=None, wts=None,
                       **_):
    """The renormalised gradient, exact for linear fields (:func:`corrected_gradient`)."""
    return corrected_gradient(p, pos, kind, start, idx, re, wk, rows, mirror, rho, g[0], g[1], band, dist, wts)


GRADIENTS = {"standard": gradient_standard, "corrected": gradient_corrected, "cmps": gradient_cmps}


# ---------------------------------------------------------------------------- per-particle updates
# Serial loops over the particles that replace chains of numpy operations with
# fancy indexing in the scheme (each of those copies and costs ~0.1 ms at 15k
# particles); the arithmetic is the same, in the same order.


@njit(**JIT)
def max_speed(vel, kind, only):
    """``max |u_i|`` over the particles of kind ``only`` (all kinds when ``only < 0``); 0 for none."""
    m = 0.0
    for i in range(vel.shape[0]):
        if only < 0 or kind[i] == only:
            m = max(m, vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1])
    return np.sqrt(m)


@njit(**JIT)
def any_nonzero_of_kind(a, kind, only):
    """``np.any(a[kind == only])`` (NaN counts as non-zero, as there) without the mask and the copy."""
    for i in range(a.shape[0]):
        if kind[i] == only and a[i] != 0.0:
            return True
    return False


@njit(**JIT)
def median_of_kind(a, kind, only):
    """``np.median(a[kind == only])`` (NaN for none), without numpy's mask, copy and partition calls."""
    n = 0
    for i in range(a.shape[0]):
        if kind[i] == only:
            n += 1
    if n == 0:
        return np.nan
    sel = np.empty(n)
    n = 0
    for i in range(a.shape[0]):
        if kind[i] == only:
            if np.isnan(a[i]):
                return np.nan       # numpy's answer, whatever order the selection meets the values in
            sel[n] = a[i]
            n += 1
    return np.median(sel)


@njit(**JIT)
def explicit_update(vel, pos, kind, lap, nu, st, gy, dt):
    """``u* = u + dt (nu lap + g + st)`` on fluid particles, ``r* = r + dt u*`` on all.

    ``lap`` (the Laplacian of ``u``) and ``st`` (the surface-tension
    acceleration) may be empty ((0, 2)) when not computed; ``gy`` is the
    vertical gravity (negative). Other kinds keep their velocity.
    """
    N = vel.shape[0]
    u = vel.copy()
    r = np.empty_like(pos)
    has_lap = lap.shape[0] == N
    has_st = st.shape[0] == N
    for i in range(N):
        if kind[i] == 0:
            ax = 0.0
            ay = 0.0
            if has_lap:
                ax += nu * lap[i, 0]
                ay += nu * lap[i, 1]
            ay += gy
            if has_st:
                ax += st[i, 0]
                ay += st[i, 1]
            u[i, 0] += dt * ax
            u[i, 1] += dt * ay
        r[i, 0] = pos[i, 0] + dt * u[i, 0]
        r[i, 1] = pos[i, 1] + dt * u[i, 1]
    return u, r


@njit(**JIT)
def falling_frame(pos, vel, kind, gy, dt):
    """Copies of ``pos`` and ``vel`` with the non-fluid particles moved by ``g dt^2`` and ``g dt``."""
    r = pos.copy()
    u = vel.copy()
    for i in range(pos.shape[0]):
        if kind[i] != 0:
            r[i, 1] += gy * dt * dt
            u[i, 1] += gy * dt
    return r, u


@njit(**JIT)
def pressure_update(u_star, r_star, grad, vel0, pos0, kind, c, dt):
    """``u = u* + c grad``, ``r = r* + dt c grad`` on fluid; other kinds ``u = u^n``, ``r = r^n + dt u^n``."""
    N = u_star.shape[0]
    u = np.empty_like(u_star)
    r = np.empty_like(r_star)
    for i in range(N):
        if kind[i] == 0:
            dux = c * grad[i, 0]
            duy = c * grad[i, 1]
            u[i, 0] = u_star[i, 0] + dux
            u[i, 1] = u_star[i, 1] + duy
            r[i, 0] = r_star[i, 0] + dt * dux
            r[i, 1] = r_star[i, 1] + dt * duy
        else:
            u[i, 0] = vel0[i, 0]
            u[i, 1] = vel0[i, 1]
            r[i, 0] = pos0[i, 0] + dt * vel0[i, 0]
            r[i, 1] = pos0[i, 1] + dt * vel0[i, 1]
    return u, r
