"""Fragments: small bodies of water broken off the sheet, drawn as drops across the slab.

The paper extrudes every body of water over the whole depth of the pseudo-3D
slab. That is right for the intact sheet, which is uniform across the span,
but a clump of a few particles broken off the nappe is then drawn as a log
40 particle diameters long, and the broken part of the jet reads as a stack
of bars. A real nappe breaks into drops and ligaments that are about as long
across the span as they are wide. So a FRAGMENT (an outline body, other than
the largest, of area under ``max_area`` d^2) is extruded in ``rows`` short
pieces instead, one per row across the slab, like the mist clouds of the
isolated particles:

* row ``k`` is centred at ``z_k = -D/2 + (k + 1/2) D / rows`` plus a jitter of
  up to 0.15 of the row spacing;
* its length across the span is ``L = f * aspect * sqrt(A)``, ``A`` the
  body's area (its in-plane size is about ``sqrt(A)``; ``aspect = 2``: a
  piece twice as long as wide, a short ligament), ``f`` uniform in
  ``[0.6, 1.4]``; at least ``d`` and at most 0.65 of the row spacing, so
  pieces of neighbouring rows never touch;
* jitter and ``f`` come from a hash of the smallest id of the water
  particles inside the body, the row and the seed
  (:mod:`mistviz.geometry.hashing`), so a fragment keeps its pieces from
  frame to frame while it keeps its particles;
* the beads of the surface particles inside a fragment lie in its pieces.

The outline decides, not the particle neighbourhoods, so that what is drawn
in pieces is what the outline shows apart: a thin sheet whose particles are
still linked within 2.1 d but part where they are more than about 1.3 d
apart (:mod:`mistviz.geometry.outline`) breaks into pieces there too.

The pieces hold less water than the full-depth log would (``rows L`` of the
depth ``D``); the picture shows the breakup, not the volume of the splash.
``rows = 0`` keeps the paper's full-depth extrusion for every body.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .hashing import uniform

_S_ZJIT, _S_LEN = 31, 32


@dataclass(frozen=True)
class FragmentParams:
    """How fragments are drawn (module docstring)."""

    rows: int = 4            #: pieces per fragment across the slab (0: full depth, as the paper)
    max_area: float = 40.0   #: bodies under this area (d^2), not the largest, are fragments
    aspect: float = 2.0      #: piece length across the span over the body's in-plane size


def split_fragments(bodies, d: float, params: FragmentParams) -> tuple[list, list]:
    """``(whole, fragments)``: the outline bodies drawn over the whole depth, and the rest."""
    from .outline import body_area

    if params.rows == 0 or len(bodies) < 2:
        return list(bodies), []
    area = np.array([body_area(b) for b in bodies])
    small = area < params.max_area * d * d
    small[np.argmax(area)] = False
    return [b for b, s in zip(bodies, small) if not s], [b for b, s in zip(bodies, small) if s]


def inside(body, pos: np.ndarray) -> np.ndarray:
    """Indices of the points of ``pos`` inside the exterior of ``body`` and outside its holes."""
    from .kernels import points_in_ring

    ext, holes = body
    lo, hi = ext.min(axis=0), ext.max(axis=0)
    cand = np.flatnonzero(np.all((pos >= lo) & (pos <= hi), axis=1))
    if not len(cand):
        return cand
    p = np.ascontiguousarray(pos[cand], dtype=np.float64)
    keep = points_in_ring(p, np.ascontiguousarray(ext, dtype=np.float64))
    for h in holes:
        keep &= ~points_in_ring(p, np.ascontiguousarray(h, dtype=np.float64))
    return cand[keep]


def piece_spans(key: int, area: float, d: float, depth: float, params: FragmentParams,
                seed: int = 0) -> np.ndarray:
    """``(rows, 2)``: centre ``z`` and length across the span of each piece of one fragment.

    ``key``: the smallest particle id inside it; ``area``: its area (m^2).
    """
    k = np.arange(params.rows)
    dz = depth / params.rows
    z = -0.5 * depth + (k + 0.5) * dz + 0.15 * dz * (2 * uniform(seed, _S_ZJIT, key, k) - 1)
    f = 0.6 + 0.8 * uniform(seed, _S_LEN, key, k)
    L = np.clip(f * params.aspect * np.sqrt(area), d, 0.65 * dz)
    return np.column_stack([z, L])
