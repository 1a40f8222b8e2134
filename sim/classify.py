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


def labels_from_density(kind, n, asym, nfluid, n0, params: ClassifyParams):
    """Labels from precomputed density, asymmetry and fluid neighbour count (rules 1-3)."""
    kind = np.asarray(kind)
    label = np.full(len(kind), NONFLUID, np.int8)
    fluid = kind == FLUID
    surface = ((n < params.beta * n0) & (asym > params.asym)) | (n < params.beta_min * n0)
    label[fluid] = np.where(nfluid[fluid] <= params.iso_neighbours, ISOLATED,
                            np.where(surface[fluid], SURFACE, BULK))
    return label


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
    from .kernels.operators import density_asymmetry
    from .kernels.weights import weight_code

    params = params or ClassifyParams()
    pos = np.ascontiguousarray(pos, dtype=np.float64).reshape(-1, 2)
    kind = np.ascontiguousarray(kind, dtype=np.int8).reshape(len(pos))
    if n0 is None:
        n0 = reference_density(d, params)
    re = params.re_n * d
    if neighbours is None:
        neighbours = build_neighbours(pos, re)
    start, idx = neighbours
    rows = np.ones(len(pos), np.bool_)
    n, asym, nfluid = density_asymmetry(pos, kind, start, idx, re, weight_code(params.weight), d, rows)
    return labels_from_density(kind, n, asym, nfluid, n0, params), n


def update_isolation(state, new_label) -> None:
    """Set ``state.label`` and update the isolation bookkeeping at time ``state.t``.

    A particle that becomes isolated gets ``iso_t0 = t``, ``iso_pos = pos``,
    ``iso_age = 0``; one that stays isolated gets ``iso_age = t - iso_t0``;
    one that is not isolated gets ``iso_age = 0`` and ``iso_t0 = iso_pos =
    NaN``. A particle labelled isolated whose ``iso_t0`` is unknown (NaN, for
    example in a state written by another code) starts its age now.
    """
    new_label = np.asarray(new_label, np.int8)
    t = float(state.t)
    iso = new_label == ISOLATED
    was = (state.label == ISOLATED) & np.isfinite(state.iso_t0)
    born = iso & ~was
    state.iso_t0[born] = t
    state.iso_pos[born] = state.pos[born]
    state.iso_age[iso] = t - state.iso_t0[iso]
    state.iso_age[~iso] = 0.0
    state.iso_t0[~iso] = np.nan
    state.iso_pos[~iso] = np.nan
    state.label[:] = new_label
