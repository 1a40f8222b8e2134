"""Polylines and polygons in 2D: distances along and to a polyline, the inside of a
polygon, offset polylines and the wall layers behind a face.

The geometry of the cases (:mod:`sim.cases.falling_water`, :mod:`sim.cases.scene`) is built
from these; nothing here knows a case.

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


def segment_distance(p: np.ndarray, v: np.ndarray, chunk: int = 4096) -> np.ndarray:
    """Distance of each point ``p`` (M, 2) to the polyline ``v`` (K, 2)."""
    a, b = v[:-1], v[1:]
    ab = b - a
    L2 = np.maximum((ab ** 2).sum(1), 1e-300)
    out = np.empty(len(p))
    for s in range(0, len(p), chunk):
        q = p[s:s + chunk, None, :]
        t = np.clip(((q - a) * ab).sum(-1) / L2, 0.0, 1.0)
        proj = a + t[..., None] * ab
        out[s:s + chunk] = np.sqrt(((q - proj) ** 2).sum(-1)).min(1)
    return out


def inside_polygon(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd test of points (M, 2) against a closed polygon (K, 2) (vectorised crossings)."""
    a = poly
    b = np.roll(poly, -1, axis=0)
    x, y = p[:, 0:1], p[:, 1:2]
    cond = (a[:, 1] > y) != (b[:, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return (np.count_nonzero(cond & (x < xc), axis=1) % 2) == 1


def miter_offset(v: np.ndarray, off: float) -> np.ndarray:
    """Vertices of the polyline ``v`` offset by ``off`` to the right (into the solid), miter joins."""
    t = np.diff(v, axis=0)
    t /= np.hypot(t[:, 0], t[:, 1])[:, None]
    nseg = np.column_stack([t[:, 1], -t[:, 0]])  # right-hand normal
    nv = np.empty_like(v)
    nv[0], nv[-1] = nseg[0], nseg[-1]
    m = nseg[:-1] + nseg[1:]
    m /= np.maximum(np.hypot(m[:, 0], m[:, 1]), 1e-300)[:, None]
    cosh = np.maximum((m * nseg[:-1]).sum(1), 1e-6)
    nv[1:-1] = m / cosh[:, None]
    return v + off * nv


def resample(points: np.ndarray, spacing: float, corner_deg: float = 25.0) -> np.ndarray:
    """Points at about ``spacing`` along an ordered point chain, with a point on every corner.

    The chain is cut at its corners (turns sharper than ``corner_deg``, at
    least ``spacing / 2`` apart) and each piece is divided into whole
    intervals of about ``spacing``, end points included, so that the sharp
    corners of a layer (the miter corners, the ends of the folds) hold a
    particle and a convex corner of the wall has no hole.
    """
    if len(points) < 2:
        return points.copy()
    seg = np.diff(points, axis=0)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
    ang = np.arctan2(seg[:, 1], seg[:, 0])
    turn = np.abs((np.diff(ang) + np.pi) % (2 * np.pi) - np.pi)
    cand = s[1:-1][turn > np.radians(corner_deg)]
    cuts = [0.0]
    for c in cand:
        if c - cuts[-1] >= 0.5 * spacing and s[-1] - c >= 0.5 * spacing:
            cuts.append(float(c))
    cuts.append(float(s[-1]))
    si = [np.array([0.0])]
    for a, b in zip(cuts[:-1], cuts[1:]):
        n = max(1, int(round((b - a) / spacing)))
        si.append(a + (b - a) * np.arange(1, n + 1) / n)
    si = np.concatenate(si)
    return np.column_stack([np.interp(si, s, points[:, 0]), np.interp(si, s, points[:, 1])])


def face_layers(face: np.ndarray, d: float, n_layers: int) -> list[np.ndarray]:
    """Particle centres of each wall layer behind the face polyline.

    Layer ``k`` is the set of points at distance ``(k + 1/2) d`` from the face
    on its solid side: the miter offset of the face, sampled at ``d / 20``,
    with the points whose distance to the face falls short of the offset
    removed (the folds inside convex parts), resampled at arc-length spacing
    about ``d``.
    """
    layers = []
    for k in range(n_layers):
        off = (k + 0.5) * d
        ov = miter_offset(face, off)
        seg = np.hypot(*np.diff(ov, axis=0).T)
        # dense samples along the offset polyline (vectorised per segment)
        m = np.maximum(1, np.ceil(seg / (0.05 * d)).astype(int))
        seg_id = np.repeat(np.arange(len(seg)), m)
        frac = (np.arange(m.sum()) - np.repeat(np.cumsum(m) - m, m)) / np.repeat(m, m)
        dense = ov[seg_id] + frac[:, None] * (ov[seg_id + 1] - ov[seg_id])
        dense = np.vstack([dense, ov[-1:]])
        dist = segment_distance(dense, face)
        kept = dense[dist >= off - 0.02 * d]
        layers.append(resample(kept, d))
    return layers
