"""Distances along a polyline: the arc length to the nearest point of a 2D polyline.

The distance along the jet of a birth place or of the breakup point
(``x_fws``, :mod:`sim.breakup`; the class of a birth place,
:func:`sim.mist.io.cloud_class`) is the arc length along the time-mean
centreline of the nappe from its start to its point nearest the place. This
module needs nothing but numpy, so that the pictures (:mod:`mistviz`) place
mist clouds without loading the breakup analysis or the solver.
"""

from __future__ import annotations

import numpy as np


def arc_to_nearest(poly: np.ndarray, p: np.ndarray) -> float:
    """Arc length along ``poly`` (K, 2), K >= 2, from its start to its point nearest ``p`` (m)."""
    poly = np.asarray(poly, dtype=np.float64)
    p = np.asarray(p, dtype=np.float64)
    a, b = poly[:-1], poly[1:]
    ab = b - a
    L = np.hypot(ab[:, 0], ab[:, 1])
    t = np.clip(((p - a) * ab).sum(1) / np.maximum(L * L, 1e-300), 0.0, 1.0)
    dist = np.hypot(*(a + t[:, None] * ab - p).T)
    i = int(np.argmin(dist))
    return float(L[:i].sum() + t[i] * L[i])


def arc_lengths(line: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """:func:`arc_to_nearest` of each of ``pts`` (M, 2) on ``line``; zeros for a line of under 2 points."""
    pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    line = np.asarray(line, dtype=np.float64).reshape(-1, 2)
    if len(line) < 2:
        return np.zeros(len(pts))
    return np.array([arc_to_nearest(line, p) for p in pts], dtype=np.float64).reshape(len(pts))
