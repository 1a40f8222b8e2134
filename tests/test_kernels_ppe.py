"""More kernels: neighbour-list edge cases, the Wendland weight, the corrected
gradient, collision and pair repulsion, the PPE matrix and its solvers.

Tolerances: neighbour lists exact; reference values 1e-9 relative against a
direct sum written here; the corrected gradient of a linear field on a
disordered arrangement 1e-9 (it is exact by construction), while the
uncorrected one misses by more than 1 % there (so the test would catch a
missing correction); collisions conserve momentum to 1e-12 and leave the
normal relative velocity at ``-e`` times its value; the PPE matrix symmetric
to 1e-12 with a positive smallest eigenvalue even for a closed region; all
preconditioners agree with a direct solve to 1e-5 relative.
"""

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from sim.cases.base import lattice
from sim.kernels import operators as ops
from sim.kernels.neighbours import build_neighbours, restrict_neighbours
from sim.kernels.ppe import assemble_ppe, solve_ppe
from sim.kernels.weights import R_MIN_FRAC, reference_values, weight, weight_code
from sim.state import FLUID, WALL


def _brute(pos, r):
    d2 = ((pos[:, None, :] - pos[None, :, :]) ** 2).sum(-1)
    return [set(np.nonzero(d2[i] <= r * r)[0]) - {i} for i in range(len(pos))]


def test_neighbours_with_a_stray_particle_inactive_rows_and_restriction():
    rng = np.random.default_rng(7)
    pos = np.vstack([rng.random((400, 2)) * 0.3, [[50.0, -20.0]], [[0.1, 0.1]], [[0.1, 0.1]]])
    active = rng.random(len(pos)) < 0.7
    start, idx = build_neighbours(pos, 0.03, active)
    want = _brute(pos, 0.03)
    for i in range(len(pos)):
        got = set(idx[start[i]:start[i + 1]])
        assert got == (want[i] if active[i] else set())
    s2, i2 = restrict_neighbours(pos, start, idx, 0.015)
    want2 = _brute(pos, 0.015)
    for i in range(len(pos)):
        assert set(i2[s2[i]:s2[i + 1]]) == (want2[i] if active[i] else set())
    s0, i0 = build_neighbours(np.zeros((0, 2)), 0.1)
    assert len(s0) == 1 and len(i0) == 0


def test_wendland_weight_is_finite_at_zero_and_its_reference_values():
    wk = weight_code("wendland")
    assert weight(0.0, 2.1, wk) == 1.0 and weight(2.1, 2.1, wk) == 0.0
    assert weight(0.0, 2.1, weight_code("standard")) == pytest.approx(1 / R_MIN_FRAC - 1)
    d, re = 0.01, 2.1
    n0, lam = reference_values(d, re, wk)
    k = np.arange(-4, 5)
    X, Y = np.meshgrid(k * d, k * d)
    r = np.hypot(X, Y).ravel()
    r = r[(r > 0) & (r <= re * d)]
    q = r / (re * d)
    w = (1 - q) ** 4 * (1 + 4 * q)
    assert n0 == pytest.approx(w.sum(), rel=1e-9)
    assert lam == pytest.approx((w * r * r).sum() / w.sum(), rel=1e-9)


@pytest.mark.parametrize("weight_name", ["standard", "wendland"])
def test_corrected_gradient_is_exact_for_a_linear_field_on_a_disordered_arrangement(weight_name):
    d, re = 0.01, 2.1
    wk = weight_code(weight_name)
    rng = np.random.default_rng(1)
    pos = lattice(0, 0.2, 0, 0.2, d) + rng.uniform(-0.2, 0.2, (400, 2)) * d
    kind = np.zeros(len(pos), np.int8)
    start, idx = build_neighbours(pos, re * d)
    p = 1000.0 + 3000.0 * pos[:, 0] - 9000.0 * pos[:, 1]
    rows = np.ones(len(pos), bool)
    g = ops.corrected_gradient(p, pos, kind, start, idx, re * d, wk, rows, False, 998.2, 0.0, -9.81, 49.0)
    inner = np.all(np.abs(pos - 0.1) < 0.1 - 3 * d, axis=1)
    np.testing.assert_allclose(g[inner], np.tile([3000.0, -9000.0], (inner.sum(), 1)), rtol=1e-9)
    n0, _ = reference_values(d, re, wk)
    g0 = ops.pressure_gradient(p, p.copy(), pos, kind, start, idx, re * d, wk, 2.0 / n0, rows, False)
    assert np.abs(g0[inner] - [3000.0, -9000.0]).max() > 90.0   # the uncorrected form misses by > 1 %


def test_mirror_walls_give_a_hydrostatic_field_no_force():
    # water on a floor of walls: the corrected gradient with ghost walls is exactly rho g
    d, re, rho, g = 0.01, 2.1, 998.2, 9.81
    fluid = lattice(0, 0.1, 0, 0.05, d)
    floor = lattice(0, 0.1, -0.04, 0, d)
    pos = np.vstack([fluid, floor])
    kind = np.r_[np.full(len(fluid), FLUID), np.full(len(floor), WALL)].astype(np.int8)
    p = np.where(kind == FLUID, rho * g * (0.05 - pos[:, 1]), 0.0)
    start, idx = build_neighbours(pos, re * d)
    rows = kind == FLUID
    grad = ops.corrected_gradient(p, pos, kind, start, idx, re * d, weight_code("wendland"), rows, True,
                                  rho, 0.0, -g, 0.5 * rho * g * d)
    bottom = rows & (pos[:, 1] < 0.02) & (np.abs(pos[:, 0] - 0.05) < 0.025)
    np.testing.assert_allclose(grad[bottom], np.tile([0.0, -rho * g], (bottom.sum(), 1)), atol=1e-6 * rho * g)


def test_collision_conserves_momentum_and_applies_the_restitution():
    d = 0.01
    pos = np.array([[0.0, 0.0], [0.6 * d, 0.1 * d], [5 * d, 0.0], [5.5 * d, 0.0]])
    vel = np.array([[1.0, 0.3], [-1.0, 0.0], [0.0, -1.0], [0.0, 0.0]])
    kind = np.array([FLUID, FLUID, FLUID, WALL], np.int8)
    start, idx = build_neighbours(pos, d)
    rows = kind == FLUID
    e = 0.2
    newpos, newvel, hits = ops.collision(pos, vel, kind, start, idx, 0.8 * d, e, 1e-3, rows)
    n = (pos[1] - pos[0]) / np.linalg.norm(pos[1] - pos[0])
    vn0 = (vel[1] - vel[0]) @ n
    vn1 = (newvel[1] - newvel[0]) @ n
    assert vn0 < 0 and vn1 == pytest.approx(-e * vn0, rel=1e-12)
    np.testing.assert_allclose(newvel[0] + newvel[1], vel[0] + vel[1], atol=1e-12)
    t = np.array([-n[1], n[0]])
    assert (newvel[1] - newvel[0]) @ t == pytest.approx((vel[1] - vel[0]) @ t, rel=1e-12)
    # particle 2 is 0.5 d from a fixed wall, moving sideways: it does not approach, nothing happens
    np.testing.assert_array_equal(newvel[2], vel[2])
    np.testing.assert_array_equal(newvel[3], vel[3])
    np.testing.assert_allclose(newpos[:2], pos[:2] + 1e-3 * (newvel[:2] - vel[:2]), atol=1e-15)
    assert hits == 2


def test_pair_repulsion_opens_close_pairs_and_conserves_momentum():
    d = 0.01
    pos = np.array([[0.0, 0.0], [0.7 * d, 0.0], [3 * d, 0.0], [3.5 * d, 0.0]])
    vel = np.zeros((4, 2))
    kind = np.array([FLUID, FLUID, FLUID, WALL], np.int8)
    start, idx = build_neighbours(pos, d)
    newpos, newvel, hits = ops.pair_repulsion(pos, vel, kind, start, idx, 0.9 * d, 0.5, 1e-3,
                                              kind == FLUID, True)
    gap = newpos[1, 0] - newpos[0, 0]
    assert gap == pytest.approx(0.7 * d + 0.5 * 0.2 * d, rel=1e-12)      # half the deficit restored
    np.testing.assert_allclose(newvel[0] + newvel[1], 0.0, atol=1e-12)
    assert newpos[3, 0] - newpos[2, 0] == pytest.approx(0.5 * d + 0.5 * 0.4 * d, rel=1e-12)  # wall: all on 2


def _blob_problem(closed=False):
    d = 0.01
    pos = lattice(0, 0.12, 0, 0.12, d)
    kind = np.zeros(len(pos), np.int8)
    if closed:
        unknown = np.ones(len(pos), bool)          # no Dirichlet particle at all
    else:
        edge = np.any((pos < 1.5 * d) | (pos > 0.12 - 1.5 * d), axis=1)
        unknown = ~edge
    start, idx = build_neighbours(pos, 4.0 * d)
    wk = weight_code("wendland")
    return pos, kind, unknown, start, idx, 4.0 * d, wk


@pytest.mark.parametrize("closed", [False, True])
def test_ppe_matrix_is_symmetric_positive_definite(closed):
    pos, kind, unknown, start, idx, re, wk = _blob_problem(closed)
    shift = 1e-4
    A, urows, diag, ghost = assemble_ppe(pos, kind, unknown, start, idx, re, wk, shift)
    assert A.shape == (unknown.sum(),) * 2
    assert abs(A - A.T).max() < 1e-12
    np.testing.assert_allclose(A.diagonal(), diag)
    lmin = spla.eigsh(A, k=1, sigma=0, which="LM", return_eigenvectors=False)[0]
    assert lmin > 0.5 * shift                     # the shift alone keeps a closed region regular
    np.testing.assert_array_equal(ghost, 0.0)


@pytest.mark.parametrize("pc", ["none", "jacobi", "ilu", "amg"])
def test_ppe_solvers_agree_with_a_direct_solve(pc):
    pos, kind, unknown, start, idx, re, wk = _blob_problem(False)
    A, urows, diag, _ = assemble_ppe(pos, kind, unknown, start, idx, re, wk, 0.0)
    b = np.random.default_rng(0).normal(size=A.shape[0])
    x_ref = spla.spsolve(A.tocsc(), b)
    res = solve_ppe(A, diag, b, np.zeros_like(b), tol=1e-10, maxiter=2000, preconditioner=pc)
    assert res.converged and res.residual < 1e-9
    np.testing.assert_allclose(res.x, x_ref, rtol=1e-5, atol=1e-8 * np.abs(x_ref).max())
    warm = solve_ppe(A, diag, b, x_ref * (1 + 1e-6), tol=1e-8, maxiter=2000, preconditioner=pc)
    assert warm.iters < res.iters or res.iters <= 2   # a warm start saves iterations (AMG: 1 already)


def test_ppe_with_no_unknown_and_a_zero_right_hand_side():
    import scipy.sparse as sp
    r = solve_ppe(sp.csr_matrix((0, 0)), np.zeros(0), np.zeros(0), np.zeros(0), tol=1e-6, maxiter=10,
                  preconditioner="jacobi")
    assert r.converged and r.iters == 0 and len(r.x) == 0


def test_cmps_conserves_momentum_and_is_exact_for_a_linear_field_on_the_lattice():
    d, re = 0.01, 2.1
    wk = weight_code("wendland")
    rng = np.random.default_rng(2)
    pos = lattice(0, 0.15, 0, 0.15, d)
    kind = np.zeros(len(pos), np.int8)
    rows = np.ones(len(pos), bool)
    n0, _ = reference_values(d, re, wk)
    start, idx = build_neighbours(pos, re * d)
    p = 500.0 + 2000.0 * pos[:, 0] + 4000.0 * pos[:, 1]
    g = ops.pressure_gradient(p, p.copy(), pos, kind, start, idx, re * d, wk, 2.0 / n0, rows, True)
    inner = np.all(np.abs(pos - 0.075) < 0.075 - 3 * d, axis=1)
    np.testing.assert_allclose(g[inner], np.tile([2000.0, 4000.0], (inner.sum(), 1)), rtol=1e-9)
    disordered = pos + rng.uniform(-0.2, 0.2, pos.shape) * d
    start, idx = build_neighbours(disordered, re * d)
    q = rng.random(len(pos)) * 1000.0
    g = ops.pressure_gradient(q, q.copy(), disordered, kind, start, idx, re * d, wk, 2.0 / n0, rows, True)
    assert np.abs(g.sum(axis=0)).max() < 1e-9 * np.abs(g).sum()      # total pressure force zero


def test_two_level_preconditioner_agrees_with_a_direct_solve_in_few_iterations():
    """A 58 x 58 Dirichlet square solved to 1e-8 from zero.

    Measured: Jacobi-CG 153 iterations, two-level 51 (its count stays about
    the same as the square grows, Jacobi's grows with its side).
    """
    d = 0.01
    pos = lattice(0, 0.6, 0, 0.6, d)
    kind = np.zeros(len(pos), np.int8)
    unknown = ~np.any((pos < 1.5 * d) | (pos > 0.6 - 1.5 * d), axis=1)
    start, idx = build_neighbours(pos, 2.1 * d)
    A, urows, diag, _ = assemble_ppe(pos, kind, unknown, start, idx, 2.1 * d, weight_code("wendland"), 0.0)
    b = np.random.default_rng(3).normal(size=A.shape[0])
    x_ref = spla.spsolve(A.tocsc(), b)
    jac = solve_ppe(A, diag, b, np.zeros_like(b), tol=1e-8, maxiter=5000, preconditioner="jacobi")
    two = solve_ppe(A, diag, b, np.zeros_like(b), tol=1e-8, maxiter=5000, preconditioner="twolevel",
                    pos=pos[urows], d=d)
    auto = solve_ppe(A, diag, b, np.zeros_like(b), tol=1e-8, maxiter=5000, preconditioner="auto",
                     pos=pos[urows], d=d)
    print(f"CG iterations: jacobi {jac.iters}, two-level {two.iters}")
    assert two.converged and two.residual < 1e-8
    np.testing.assert_allclose(two.x, x_ref, rtol=1e-6, atol=1e-7 * np.abs(x_ref).max())
    assert two.iters < jac.iters / 2.5
    assert auto.iters == two.iters
    with pytest.raises(ValueError):
        solve_ppe(A, diag, b, np.zeros_like(b), tol=1e-8, maxiter=10, preconditioner="twolevel")


def test_numba_two_level_cg_is_scipy_cg_with_the_two_level_operator(monkeypatch):
    """The in-numba solve (banded coarse Cholesky) against scipy's ``cg`` with :func:`two_level`.

    A disordered 58 x 58 block with a free (Dirichlet) top and a hole, warm
    started near the answer as in the scheme: the same method, so the same
    iteration count within one and the same answer to the tolerance; the
    aggregates are numbered so that the coarse matrix is a narrow band
    (at most twice the cells across the short side, plus one).
    """
    from sim.kernels.ppe import TWO_LEVEL_CELL, _aggregates, _coarse_band, solve_two_level, two_level

    d = 0.01
    rng = np.random.default_rng(11)
    pos = lattice(0, 0.9, 0, 0.4, d)
    pos = pos[np.hypot(pos[:, 0] - 0.45, pos[:, 1] - 0.2) > 0.08]
    pos = pos + rng.uniform(-0.1, 0.1, pos.shape) * d
    kind = np.zeros(len(pos), np.int8)
    unknown = pos[:, 1] < 0.4 - 1.5 * d
    start, idx = build_neighbours(pos, 2.1 * d)
    A, urows, diag, _ = assemble_ppe(pos, kind, unknown, start, idx, 2.1 * d, weight_code("wendland"), 1e-6)
    b = rng.normal(size=A.shape[0])
    x_ref = spla.spsolve(A.tocsc(), b)
    x0 = x_ref * (1 + 0.05 * rng.normal(size=len(b)))
    h = TWO_LEVEL_CELL * d
    x, iters, res, conv = solve_two_level(A, diag, b, x0, pos[urows], h, tol=1e-6, maxiter=500)
    count = [0]
    xs, info = spla.cg(A, b, x0=x0, rtol=1e-6, atol=0.0, maxiter=500, M=two_level(A, diag, pos[urows], h),
                       callback=lambda _: count.__setitem__(0, count[0] + 1))
    print(f"numba two-level CG {iters} iterations (residual {res:.2e}), scipy {count[0]}")
    assert conv and info == 0 and res < 1e-6
    assert abs(iters - count[0]) <= 1
    assert np.abs(x - xs).max() < 1e-5 * np.abs(x_ref).max()
    assert np.abs(x - x_ref).max() < 1e-5 * np.abs(x_ref).max()
    # a band judged too wide: the same preconditioner through scipy's cg
    import sim.kernels.ppe as ppe

    monkeypatch.setattr(ppe, "BANDED_MAX_WORK", 0)
    wide = solve_ppe(A, diag, b, x0, tol=1e-6, maxiter=500, preconditioner="twolevel", pos=pos[urows], d=d)
    assert wide.iters == count[0] and np.abs(wide.x - xs).max() == 0.0
    lab, nc = _aggregates(pos[urows], h)
    _, bw = _coarse_band(A.indptr, A.indices, A.data, lab, nc)
    across = int(np.ceil(0.4 / h)) + 1
    assert nc == len(np.unique(np.floor(pos[urows] / h), axis=0))
    assert bw <= 2 * across + 1


def test_band_cholesky_solves_an_spd_band_system():
    from sim.kernels.ppe import _band_cholesky, _band_solve

    rng = np.random.default_rng(5)
    n, bw = 60, 7
    dense = np.zeros((n, n))
    for k in range(1, bw + 1):
        v = rng.normal(size=n - k)
        dense += np.diag(v, -k) + np.diag(v, k)
    dense += np.diag(np.abs(dense).sum(axis=1) + 1.0)
    band = np.zeros((n, bw + 1))
    for i in range(n):
        for k in range(min(bw, i) + 1):
            band[i, k] = dense[i, i - k]
    assert _band_cholesky(band, bw)
    y = rng.normal(size=n)
    x = y.copy()
    _band_solve(band, bw, x)
    np.testing.assert_allclose(dense @ x, y, rtol=0, atol=1e-12 * np.abs(y).max())
    bad = np.zeros((n, bw + 1))
    bad[:, 0] = 1.0
    bad[3, 0] = -1.0
    assert not _band_cholesky(bad, bw)      # not positive definite: the solver falls back to scipy


def test_neighbour_lists_built_on_one_thread_equal_the_parallel_ones(monkeypatch):
    import sim.kernels.neighbours as nbm

    rng = np.random.default_rng(2)
    pos = rng.random((3000, 2)) * 0.5
    active = rng.random(len(pos)) < 0.8
    monkeypatch.setattr(nbm, "SERIAL_MAX_ROWS", 0)
    par = build_neighbours(pos, 0.02, active)
    monkeypatch.setattr(nbm, "SERIAL_MAX_ROWS", 10**9)
    ser = build_neighbours(pos, 0.02, active)
    for a, b in zip(par, ser):
        np.testing.assert_array_equal(a, b)
    assert len(par[1]) > 10 * len(pos)


@pytest.mark.parametrize("wname", ["standard", "wendland"])
def test_kernels_handed_the_pairs_distances_and_weights_give_the_same_bits(wname):
    """restrict_with_weights's distances and weights, handed to the density pass, the matrix rows and
    the corrected gradient, give what those kernels compute themselves, to the bit (a disordered block of
    fluid on walls, the walls shifted as the scheme's falling frame shifts them in the density pass)."""
    from sim.kernels.neighbours import restrict_with_weights

    d, re = 0.01, 2.1 * 0.01
    wk = weight_code(wname)
    rng = np.random.default_rng(7)
    fl = lattice(0.0, 0.2, 0.0, 0.12, d)
    fl = fl + rng.normal(0.0, 0.08 * d, fl.shape)
    wall = lattice(-0.03, 0.23, -0.03, 0.0, d)
    pos = np.vstack([fl, wall])
    kind = np.r_[np.full(len(fl), FLUID), np.full(len(wall), WALL)].astype(np.int8)
    p = np.abs(rng.normal(500.0, 200.0, len(pos)))
    vel = rng.normal(0.0, 0.1, (len(pos), 2))
    wide = build_neighbours(pos, re + 0.4 * d)
    start, idx, dist, w = restrict_with_weights(pos, wide[0], wide[1], re * (1 + 1e-9), re, wk)
    ref = restrict_neighbours(pos, wide[0], wide[1], re * (1 + 1e-9))
    np.testing.assert_array_equal(start, ref[0])
    np.testing.assert_array_equal(idx, ref[1])
    rows_i = np.repeat(np.arange(len(pos)), np.diff(start))
    r = np.sqrt(((pos[idx] - pos[rows_i]) ** 2).sum(axis=1))
    np.testing.assert_array_equal(dist, r)
    fluid = kind == FLUID
    band = 0.5 * 998.2 * 9.81 * d
    a = ops.corrected_gradient(p, pos, kind, start, idx, re, wk, fluid, True, 998.2, 0.0, -9.81, band)
    b = ops.corrected_gradient(p, pos, kind, start, idx, re, wk, fluid, True, 998.2, 0.0, -9.81, band, dist, w)
    np.testing.assert_array_equal(a, b)
    unknown = fluid & (pos[:, 1] < 0.08)
    A1 = assemble_ppe(pos, kind, unknown, start, idx, re, wk, 0.01, mirror=True, rho=998.2, g=(0.0, -9.81), p_old=p)
    A2 = assemble_ppe(pos, kind, unknown, start, idx, re, wk, 0.01, mirror=True, rho=998.2, g=(0.0, -9.81), p_old=p,
                      dist=dist, wts=w)
    for x, y in zip(A1[1:], A2[1:]):
        np.testing.assert_array_equal(x, y)
    assert (A1[0] != A2[0]).nnz == 0 and A1[0].nnz == A2[0].nnz
    src = pos.copy()
    src[~fluid, 1] += -9.81 * 1e-4 ** 2       # the falling frame: the walls move, the fluid stays at r*
    E = np.zeros((0, 2))
    none_rows = np.zeros(0, np.bool_)
    other = 1 - wk
    for wk2 in (-1, other):
        # wk2 < 0: the handed weights are the pass's own weight; else they are wk2's
        wts = w if wk2 < 0 else restrict_with_weights(pos, wide[0], wide[1], re * (1 + 1e-9), re, wk2)[3]
        x = ops.density_pass(src, kind, start, idx, re, wk, wk2, d, kind != 2, vel, E, re, wk, 1.0, none_rows)
        y = ops.density_pass(src, kind, start, idx, re, wk, wk2, d, kind != 2, vel, E, re, wk, 1.0, none_rows,
                             dist, wts, fluid)
        for u, v in zip(x, y):
            np.testing.assert_array_equal(u, v)
    assert np.count_nonzero(fluid[rows_i] & fluid[idx]) > 0.5 * len(idx)
