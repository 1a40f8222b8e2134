"""The particle classifier: bulk, surface or isolated (the one shared copy).

The solver calls it every step and ``mistviz`` calls it for snapshots that
another solver wrote, so it depends only on positions, kinds and ``d``.

Rules, for FLUID particles (walls and dummies get ``NONFLUID = -1``), with
``n_i = sum_j w(|r_j - r_i|, re_n d)`` over ALL particles (walls and dummies
count, so that water resting on a wall is not taken for a surface) and ``n0``
its value on a full square lattice of spacing ``d``:

1. ISOLATED when the particle has at most ``iso_neighbours`` FLUID
   neighbours within ``re_n d`` (walls do not count as water);
2. otherwise SURFACE when ``n_i < beta n0`` AND its neighbourhood is
   one-sided, ``a_i = |sum_j w_ij (r_j - r_i)| / (d sum_j w_ij) > asym``
   (Gotoh et al. 2003: the plain density test marks a surface several
   particles thick), or when ``n_i < beta_min n0`` whatever ``a_i`` (a
   filament one particle thick is symmetric but has no interior);
3. otherwise BULK.

Why the defaults (``re_n = 2.1``, ``beta = 0.97``, ``asym = 0.2``,
``beta_min = 0.8``, ``iso_neighbours = 1``): on a square lattice with a flat
free surface the top row has ``n / n0 = 0.68`` and ``a = 0.49``, the row below
it ``n / n0 = 0.992`` and ``a = 0.015``; in a settled, disordered tank the
interior particles keep ``a`` below 0.12 and ``n`` above 0.88 ``n0``
(``tests/test_classify.py`` measures a block disordered by 0.1 d), so 0.2
separates the top row from the rest with a margin on both sides. A lone particle or a pair is isolated; a 3 x 3 blob is not (its
particles have 3 to 8 fluid neighbours), its edge is surface and its centre
(symmetric) bulk. Water sliding on a wall with no fluid neighbour is isolated.

Isolation bookkeeping (:func:`update_isolation`): ``iso_t0`` and ``iso_pos``
are the time and place where a particle became isolated, ``iso_age = t -
iso_t0`` while it stays isolated; all reset (0, NaN) when it rejoins.

This module imports only numpy at load time; the numba kernels load on the
first call.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FLUID = 0
BULK, SURFACE, ISOLATED, NONFLUID = 0, 1, 2, -1


@dataclass(frozen=True, kw_only=True)
class ClassifyParams:
    """Thresholds of the classifier (module docstring: rules and why).

    Attributes
    ----------
    re_n : radius of the number density, in ``d``.
    beta : surface needs ``n < beta n0`` ...
    asym : ... and the asymmetry ``a`` above this.
    iso_neighbours : isolated with at most this many fluid neighbours within ``re_n d``.
    beta_min : surface whatever the asymmetry when ``n < beta_min n0``.
    weight : weight function of ``n`` (``standard``: eq. (5) of the paper).
        The classifier keeps the paper's weight whatever weight the solver
        uses elsewhere: its density varies less with the spacing than the
        Wendland weight's (in a block disordered by 0.1 d the interior keeps
        ``n > 0.88 n0`` and ``a < 0.12`` with it, against ``0.78`` and
        ``0.199`` with Wendland's), which is the margin the thresholds need.
    """

    re_n: float = 2.1
    beta: float = 0.97
    asym: float = 0.2
    iso_neighbours: int = 1
    beta_min: float = 0.8
    weight: str = "standard"

    @classmethod
    def from_config(cls, cfg) -> "ClassifyParams":
        """The thresholds of a :class:`sim.config.SolverConfig` (or any object with them); the weight stays standard."""
        kw = {}
        for name in ("re_n", "beta", "asym", "iso_neighbours", "beta_min"):
            if hasattr(cfg, name):
                kw[name] = getattr(cfg, name)
        return cls(**kw)


def reference_density(d: float, params: ClassifyParams | None = None) -> float:
    """``n0`` of the classifier: the number density on a full square lattice of spacing ``d``."""
    from .kernels.weights import reference_values, weight_code

    params = params or ClassifyParams()
    return reference_values(d, params.re_n, weight_code(params.weight))[0]


def surface_test(n, asym, n0, params: ClassifyParams):
    """Rule 2's density test: ``n < beta n0`` with a one-sided neighbourhood (``asym`` above ``params.asym``),
    or ``n < beta_min n0`` (the solver also applies it to walls: a wall that passes it faces air)."""
    return ((n < params.beta * n0) & (asym > params.asym)) | (n < params.beta_min * n0)


def labels_from_density(kind, n, asym, nfluid, n0, params: ClassifyParams):
    """Labels from precomputed density, asymmetry and fluid neighbour count (rules 1-3)."""
    from .kernels.labels import labels

    f64 = np.float64
    return labels(np.ascontiguousarray(kind, np.int8), np.ascontiguousarray(n, f64), np.ascontiguousarray(asym, f64),
                  np.ascontiguousarray(nfluid, np.int64), float(params.beta * n0), float(params.asym),
                  int(params.iso_neighbours), float(params.beta_min * n0))


@dataclass(frozen=True)
class DensityPass:
    """What one density pass of the classifier gives (:func:`classify_density`).

    Attributes
    ----------
    label : (N,) int8 labels (rules 1-3).
    n, asym, nfluid : the classifier's number density, asymmetry and fluid neighbour count.
    n2 : the number density with a second weight (zeros when none was asked).
    div : the divergence sums ``sum_j (u_j - u_i) . r_ij / r^2 w_ij`` (zeros when no velocity was given).
    lap : (N, 2) the Laplacian asked along with the pass (zeros when none was asked).
    """

    label: np.ndarray
    n: np.ndarray
    asym: np.ndarray
    nfluid: np.ndarray
    n2: np.ndarray
    div: np.ndarray
    lap: np.ndarray


_NONE2 = np.zeros((0, 2))
_NO_ROWS = np.zeros(0, np.bool_)


def classify_density(pos, kind, start, idx, d, n0, params: ClassifyParams, rows, *, wk2: int = -1, vel=None,
                     laplacian=None, pair_weights=None) -> DensityPass:
    """The classifier's density pass over ``rows`` and the labels it gives: the one place that joins the two.

    Parameters
    ----------
    pos, kind : positions (m) and kinds.  start, idx : CSR list holding at least the pairs within ``re_n d``.
    d : particle diameter (m).  n0 : the classifier's reference density.  params : its thresholds.
    rows : (N,) bool, the particles to evaluate (the others get 0 and their kind's label).
    wk2 : a second weight code for ``n2`` (and the divergence), or -1 (the classifier's weight).
    vel : (N, 2) velocities whose divergence sums come from the same pass, or None.
    laplacian : ``(u, re_lap, wk_lap, coef, lap_rows)``: the Laplacian of ``u`` from the same pass
        (:func:`sim.kernels.operators.density_pass`), or None.
    pair_weights : ``(dist, w, same)``: each pair's distance and weight (``wk2``, or the classifier's
        weight when ``wk2 < 0``) known where both particles are set in ``same`` (``density_pass``), or None.
    """
    from .kernels.operators import density_pass
    from .kernels.weights import weight_code

    re = params.re_n * d
    wk = weight_code(params.weight)
    u, re_lap, wk_lap, coef, lap_rows = laplacian if laplacian is not None else (_NONE2, re, wk, 1.0, _NO_ROWS)
    dist, wts, same = pair_weights if pair_weights is not None else (None, None, None)
    n, asym, nfluid, n2, div, lap = density_pass(pos, kind, start, idx, re, wk, wk2, d, rows,
                                                 _NONE2 if vel is None else vel, u, re_lap, wk_lap, coef, lap_rows,
                                                 dist, wts, same)
    return DensityPass(labels_from_density(kind, n, asym, nfluid, n0, params), n, asym, nfluid, n2, div, lap)


def classify_particles(pos, kind, d, params: ClassifyParams | None = None, n0: float | None = None,
                       neighbours=None):
    """Label every particle bulk, surface, isolated or non-fluid.

    Parameters
    ----------
    pos : (N, 2) positions (m).  kind : (N,) kinds (0 fluid, 1 wall, 2 dummy).
    d : particle diameter, the lattice spacing ``l0`` (m).
    params : thresholds; default :class:`ClassifyParams()`.
    n0 : reference number density; default the full-lattice value for ``re_n``.
    neighbours : optional CSR list ``(start, idx)`` holding at least every
        pair within ``re_n d`` (the solver passes its own); built if omitted.

    Returns
    -------
    label : (N,) int8, 0 bulk, 1 surface, 2 isolated, -1 wall/dummy.
    n : (N,) float64, number density ``sum_j w_ij`` (for every particle).
    """
    from .kernels.neighbours import build_neighbours

    params = params or ClassifyParams()
    pos = np.ascontiguousarray(pos, dtype=np.float64).reshape(-1, 2)
    kind = np.ascontiguousarray(kind, dtype=np.int8).reshape(len(pos))
    if n0 is None:
        n0 = reference_density(d, params)
    if neighbours is None:
        neighbours = build_neighbours(pos, params.re_n * d)
    start, idx = neighbours
    out = classify_density(pos, kind, start, idx, d, n0, params, np.ones(len(pos), np.bool_))
    return out.label, out.n


def update_isolation(state, new_label) -> None:
    """Set ``state.label`` and update the isolation bookkeeping at time ``state.t``.

    A particle that becomes isolated gets ``iso_t0 = t``, ``iso_pos = pos``,
    ``iso_age = 0``; one that stays isolated gets ``iso_age = t - iso_t0``;
    one that is not isolated gets ``iso_age = 0`` and ``iso_t0 = iso_pos =
    NaN``. A particle labelled isolated whose ``iso_t0`` is unknown (NaN, for
    example in a state written by another code) starts its age now.
    """
    from .kernels.labels import isolation

    isolation(state.label, state.iso_t0, state.iso_pos, state.iso_age, state.pos,
              np.ascontiguousarray(new_label, np.int8), float(state.t))
