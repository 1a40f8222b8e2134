"""MPS weight functions and the reference values ``n0`` and ``lambda``.

Symbols: ``r`` the distance of a pair (m), ``re`` the effective radius (m),
``l0 = d`` the lattice spacing (particle diameter), ``D = 2`` dimensions.

Weights, chosen by a small integer code so numba kernels can branch on it:

``WEIGHT_STANDARD = 0``  ``w(r) = re / r - 1`` for ``0 < r <= re``, else 0
    (Koshizuka and Oka 1996, eq. (5) of the paper). Singular at ``r -> 0``;
    kernels evaluate it at ``max(r, R_MIN_FRAC * re)`` so that two particles
    at the same place do not give an infinite weight.
``WEIGHT_WENDLAND = 1``  ``w(r) = (1 - q)^4 (1 + 4 q)``, ``q = r / re``
    (Wendland 1995, the C2 kernel in 2D): finite at ``r = 0`` and smooth at
    ``re``, the "weight without the singularity" option. Only ratios such as
    ``n / n0`` and ``sum w r^2 / sum w`` enter the MPS models, so its scale
    does not matter.

References
----------
S. Koshizuka and Y. Oka, Moving-particle semi-implicit method for
fragmentation of incompressible fluid, Nucl. Sci. Eng. 123 (1996) 421-434.
H. Wendland, Piecewise polynomial, positive definite and compactly supported
radial functions of minimal degree, Adv. Comput. Math. 4 (1995) 389-396.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .conf import JIT

WEIGHT_STANDARD = 0
WEIGHT_WENDLAND = 1
WEIGHTS = {"standard": WEIGHT_STANDARD, "wendland": WEIGHT_WENDLAND}

#: the standard weight is evaluated at r >= R_MIN_FRAC * re (re / r - 1 <= 1/R_MIN_FRAC - 1)
R_MIN_FRAC = 0.01


@njit(**JIT)
def weight(r, re, kind):
    """Weight of a pair at distance ``r`` for radius ``re`` (0 beyond ``re``).

    ``kind`` is ``WEIGHT_STANDARD`` (``re/r - 1``, Koshizuka and Oka 1996) or
    ``WEIGHT_WENDLAND`` (``(1-q)^4 (1+4q)``, Wendland 1995).
    """
    if r > re:
        return 0.0
    if kind == 1:
        q = r / re
        a = 1.0 - q
        return a * a * a * a * (1.0 + 4.0 * q)
    rr = max(r, R_MIN_FRAC * re)
    return re / rr - 1.0


@njit(**JIT)
def weights_into(r, m, re, kind, out):
    """``out[:m]``: :func:`weight` of each ``r[:m]``, the same bits, in a loop without a jump.

    The value is computed for every ``r`` and replaced by 0 beyond ``re`` (a
    select, not a jump): a kernel that gathers a row's distances first and
    weighs them here does not wait on a test that the distances make
    unpredictable, and the divisions of one row overlap
    (:func:`sim.kernels.operators.density_pass`).
    """
    if kind == 1:
        for k in range(m):
            q = r[k] / re
            a = 1.0 - q
            w = a * a * a * a * (1.0 + 4.0 * q)
            out[k] = w if r[k] <= re else 0.0
    else:
        r_min = R_MIN_FRAC * re
        for k in range(m):
            w = re / max(r[k], r_min) - 1.0
            out[k] = w if r[k] <= re else 0.0


def weight_code(name: str) -> int:
    """The integer code of a weight name (``standard`` or ``wendland``)."""
    try:
        return WEIGHTS[name]
    except KeyError:
        raise ValueError(f"unknown weight '{name}'; choose one of {', '.join(WEIGHTS)}") from None


def _weight_np(r: np.ndarray, re: float, kind: int) -> np.ndarray:
    r = np.asarray(r, float)
    if kind == WEIGHT_WENDLAND:
        q = r / re
        w = (1.0 - q) ** 4 * (1.0 + 4.0 * q)
    else:
        w = re / np.maximum(r, R_MIN_FRAC * re) - 1.0
    return np.where(r <= re, w, 0.0)


def lattice_offsets(re_over_d: float) -> np.ndarray:
    """Offsets (in units of ``d``) of a full square lattice within ``re``, origin excluded."""
    m = int(np.ceil(re_over_d)) + 1
    a = np.arange(-m, m + 1, dtype=float)
    X, Y = np.meshgrid(a, a, indexing="ij")
    off = np.column_stack([X.ravel(), Y.ravel()])
    r = np.hypot(off[:, 0], off[:, 1])
    keep = (r > 0) & (r <= re_over_d * (1.0 + 1e-12))
    return off[keep]


def reference_values(d: float, re_over_d: float, kind: int = WEIGHT_STANDARD) -> tuple[float, float]:
    """``n0`` and ``lambda`` on a full regular square lattice of spacing ``d``.

    Parameters
    ----------
    d : lattice spacing ``l0`` (m).
    re_over_d : effective radius in units of ``d``.
    kind : weight code.

    Returns
    -------
    n0 : ``sum_j w(|r_j - r_i|)`` over the lattice, ``j != i`` (eq. (6)).
    lam : ``sum_j w r_ij^2 / sum_j w`` (m^2), the Laplacian's ``lambda``
        (Koshizuka and Oka 1996).
    """
    off = lattice_offsets(re_over_d) * d
    r = np.hypot(off[:, 0], off[:, 1])
    # tiny tolerance so that a radius equal to a lattice distance keeps it (as the kernels do)
    w = _weight_np(r, re_over_d * d * (1.0 + 1e-12), kind)
    n0 = float(w.sum())
    lam = float((w * r * r).sum() / n0)
    return n0, lam
