"""Fragments: small bodies of water broken off the sheet, drawn as drops across the slab.

The paper extrudes every body of water over the whole depth of the pseudo-3D
slab. That is right for the intact sheet, which is uniform across the span,
but a clump of a few particles broken off the nappe is then drawn as a log
40 particle diameters long, and the broken part of the jet reads as a stack
of bars. A real nappe breaks into drops and ligaments that are about as long
across the span as they are wide. So a FRAGMENT (a connected body of water
particles, linked within ``link`` d, of fewer than ``max_size`` particles and
not the largest body) is extruded in ``rows`` short pieces instead, one per
row across the slab, like the mist clouds of the isolated particles:

* row ``k`` is centred at ``z_k = -D/2 + (k + 1/2) D / rows`` plus a jitter of
  up to 0.15 of the row spacing;
* its length across the span is ``L = f * 2 sqrt(n) d``, ``n`` the
  fragment's particles (the in-plane size of a body of ``n`` particles is
  about ``sqrt(n) d``; a piece twice as long as wide, a short ligament),
  ``f`` uniform in ``[0.6, 1.4]``; at least ``d`` and at most 0.65 of the row
  spacing, so pieces of neighbouring rows never touch;
* jitter and ``f`` come from a hash of the fragment's smallest particle id,
  the row and the seed (:mod:`mistviz.geometry.hashing`), so a fragment keeps
  its pieces from frame to frame while it keeps its particles.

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
    max_size: int = 40       #: bodies of fewer particles than this (not the largest) are fragments
    link: float = 2.1        #: particles within this many d belong to one body (the classifier's radius)
    aspect: float = 2.0      #: piece length across the span over the fragment's in-plane size


def split_bodies(pos: np.ndarray, d: float, params: FragmentParams) -> list[np.ndarray]:
    """Index arrays (into ``pos``) of the fragments; empty when ``params.rows == 0``."""
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    if params.rows == 0 or len(pos) < 2:
        return []
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pairs = cKDTree(pos).query_pairs(params.link * d, output_type="ndarray")
    n = len(pos)
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    ncomp, lab = connected_components(g, directed=False)
    size = np.bincount(lab, minlength=ncomp)
    small = (size < params.max_size) & (np.arange(ncomp) != np.argmax(size))
    order = np.argsort(lab, kind="stable")
    start = np.concatenate([[0], np.cumsum(size)])
    return [order[start[c]:start[c + 1]] for c in np.flatnonzero(small)]


def piece_spans(key: int, n: int, d: float, depth: float, params: FragmentParams, seed: int = 0) -> np.ndarray:
    """``(rows, 2)``: centre ``z`` and length across the span of each piece of one fragment.

    ``key``: the fragment's smallest particle id; ``n``: its particle count.
    """
    k = np.arange(params.rows)
    dz = depth / params.rows
    z = -0.5 * depth + (k + 0.5) * dz + 0.15 * dz * (2 * uniform(seed, _S_ZJIT, key, k) - 1)
    f = 0.6 + 0.8 * uniform(seed, _S_LEN, key, k)
    L = np.clip(f * params.aspect * np.sqrt(n) * d, d, 0.65 * dz)
    return np.column_stack([z, L])
