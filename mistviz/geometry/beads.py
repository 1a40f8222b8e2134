"""Water beads: spheres on the surface particles, in rows across the slab.

Gotoh et al. (2003) draw every surface particle as a refracting sphere
("water bead"). In the pseudo-3D slab each surface particle carries
``rows`` beads (default 8 in :func:`mistviz.build.build_scene`), one per row,
row ``k`` centred at

.. math:: z_k = -\\tfrac{D}{2} + (k + \\tfrac12)\\,\\tfrac{D}{\\mathrm{rows}} + \\Delta z,

``D`` the slab depth, with a jitter ``Delta z`` uniform in
``+-jitter_z * D / rows`` (default 0.35 of the row spacing) and a jitter in
``x`` and ``y`` uniform in ``+-jitter_xy * d`` (default 0.1 d), so that the
rows do not read as a grid. The jitter is keyed by particle id, row and seed
(:mod:`mistviz.geometry.hashing`), so a particle keeps its beads from frame
to frame. The bead diameter is ``d``.
"""

from __future__ import annotations

import numpy as np

from .hashing import uniform

_STREAM_X, _STREAM_Y, _STREAM_Z = 11, 12, 13


def bead_centers(pos: np.ndarray, ids: np.ndarray, d: float, depth: float, *, rows: int = 8,
                 seed: int = 0, jitter_z: float = 0.35, jitter_xy: float = 0.1) -> np.ndarray:
    """Bead centres of the surface particles.

    Parameters
    ----------
    pos : (S, 2) surface particle positions (m).  ids : (S,) their ids.
    d : particle diameter (m).  depth : slab depth (m).
    rows : beads per particle across the depth.  seed : jitter seed.
    jitter_z : z jitter as a fraction of the row spacing.
    jitter_xy : x, y jitter as a fraction of ``d``.

    Returns
    -------
    centers : (S * rows, 3), particle-major (the beads of particle 0 first).
    """
    if rows < 1:
        raise ValueError("rows must be at least 1")
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    ids = np.asarray(ids, dtype=np.int64).reshape(-1)
    k = np.arange(rows)[None, :]
    i = ids[:, None]
    dz = depth / rows
    z = -0.5 * depth + (k + 0.5) * dz + jitter_z * dz * (2 * uniform(seed, _STREAM_Z, i, k) - 1)
    x = pos[:, :1] + jitter_xy * d * (2 * uniform(seed, _STREAM_X, i, k) - 1)
    y = pos[:, 1:] + jitter_xy * d * (2 * uniform(seed, _STREAM_Y, i, k) - 1)
    return np.stack([x, y, z], axis=-1).reshape(-1, 3)
