"""The classifier's element-wise passes in numba: labels from the density sums, the isolation bookkeeping.

Each does what the numpy form in :mod:`sim.classify` describes, with the same
comparisons and the same arithmetic, so its results are the same to the bit;
one serial pass over the particles instead of a dozen array operations
(for a 15.6k-particle paper-preset state: the labels in 0.027 against 0.106 ms,
the bookkeeping in 0.038 against 0.54 ms).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .conf import JIT

FLUID = 0
BULK, SURFACE, ISOLATED, NONFLUID = 0, 1, 2, -1


@njit(**JIT)
def labels(kind, n, asym, nfluid, beta_n0, asym_min, iso_neighbours, beta_min_n0):
    """Rules 1-3 of :mod:`sim.classify`; ``beta_n0 = beta n0`` and ``beta_min_n0 = beta_min n0``."""
    N = kind.shape[0]
    out = np.empty(N, np.int8)
    for i in range(N):
        if kind[i] != FLUID:
            out[i] = NONFLUID
        elif nfluid[i] <= iso_neighbours:
            out[i] = ISOLATED
        elif (n[i] < beta_n0 and asym[i] > asym_min) or n[i] < beta_min_n0:
            out[i] = SURFACE
        else:
            out[i] = BULK
    return out


@njit(**JIT)
def isolation(label, iso_t0, iso_pos, iso_age, pos, new_label, t):
    """:func:`sim.classify.update_isolation` on the state's arrays, in place."""
    for i in range(label.shape[0]):
        if new_label[i] == ISOLATED:
            if not (label[i] == ISOLATED and np.isfinite(iso_t0[i])):
                iso_t0[i] = t
                iso_pos[i, 0] = pos[i, 0]
                iso_pos[i, 1] = pos[i, 1]
            iso_age[i] = t - iso_t0[i]
        else:
            iso_age[i] = 0.0
            iso_t0[i] = np.nan
            iso_pos[i, 0] = np.nan
            iso_pos[i, 1] = np.nan
        label[i] = new_label[i]
