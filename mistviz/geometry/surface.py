"""The water surface in 3D: the 2D run spread across the span into particles,
and their surface reconstructed by splashsurf.

The slab of the paper (:mod:`mistviz.geometry.slab`) extrudes the 2D outline:
every particle-scale notch of the outline becomes a ridge across the whole
span, which refraction turns into crumpled glass, and every section across
the span is the same curve. Here the 2D particles are laid out in 3D instead
and their surface is reconstructed as for a 3D particle fluid, with
``pysplashsurf`` (the Python bindings of splashsurf: an SPH colour field on a
sparse marching-cubes grid, then the weighted Laplacian smoothing of
Löschner, Böttcher, Jeske and Bender 2023, "Weighted Laplacian smoothing for
surface reconstruction of particle-based fluids", which keeps the volume and
leaves thin sheets and drops in one piece).

Across the span (:func:`span_particles`)
----------------------------------------
*The sheet.* The water particles of the large bodies (connected pieces of at
least ``max_fragment`` particles, neighbours within 1.5 d) are copied into
layers ``d`` apart across the depth, each copy moved across the flow (along
the in-plane normal of its velocity) by

    ``delta = A(p) * eta(x, y, z)``,  ``A = spread * Tu * |u|^2 / (2 g)``,

``eta`` a Gaussian random field of unit variance with the covariance
``exp(-(dx^2 + dy^2) / (2 l_s^2) - dz^2 / (2 l_z^2))`` (random Fourier modes,
Shinozuka and Deodatis 1991, keyed by ``seed``). ``A`` is the turbulent spread
of a jet's face, Ervine and Falvey (1987), "Behaviour of turbulent water jets
in the atmosphere and in plunge pools" (Proc. ICE 83): ``delta / X = 0.38 Tu``
over a distance ``X`` along the jet, ``Tu`` the issuance turbulence intensity;
``X`` is taken as the velocity head ``|u|^2 / 2g`` (the fall height plus the
head at the crest), so that nothing needs to know where the crest is and a
geometry scene works as the weir does. The water is therefore smooth where
it is slow (the tank, the crest: a glassy sheet whose small surface waves are
those of the 2D run) and its faces roughen as it falls.

Why a disturbance field and not the run's own frames in time (a frozen
turbulence mapping of time onto the span): Taylor's hypothesis maps a time
lag onto a distance *along* the flow, not across it, and two frames a few
milliseconds apart are already different particle arrangements, so layers a
particle diameter apart would not join into one smooth surface; the field has
a stated spanwise correlation, varies smoothly from layer to layer and has
the amplitude of a measured spread.

The spanwise correlation length ``l_z`` (``span_corr``, 8 d) is about the
depth of the flow over the crest (the quick preset: 5 cm at d = 1 cm, the
head over the crest 8 cm): the largest eddies of an open-channel flow, which
drive the surface disturbance, are of the flow depth (Nezu and Nakagawa 1993,
"Turbulence in open-channel flows"); ``l_s`` (``flow_corr``) is the same in
the plane.

*Churned water.* Where the water churns (the plunge point, the pool's
surface beside it, the water over a sill) its velocity varies from particle
to particle: the 2D run resolves the large eddies there, and the
reconstructed surface is moved vertically (:func:`churn_surface`), by
``churn * q^2 / (2 g)`` times the same field ``eta``, with ``q^2`` the resolved turbulent kinetic energy (twice over: the
mean over the particles within ``L = churn_radius`` d of each one's squared
speed relative to the mean velocity there), and at most ``L``. A surface
stirred by turbulence of velocity scale ``q`` is lifted and dropped by about
the height a blob of that speed can rise, ``q^2 / 2g``, and by no more than
the eddies' own size (Brocchini and Peregrine 2001, "The dynamics of strong
turbulence at free surfaces. Part 1. Description", J. Fluid Mech. 449,
225-254: strong turbulence, the surface's deformation in the gravity-ruled
part of their diagram). Without it a pool's waves, uniform across the span
in a 2D run, came out as parallel glass ridges. The surface is moved, not
the particles before it is reconstructed: particles of one body moved by
different amounts open gaps inside it, which splashsurf closes into
bubbles (on the quick_pool frame at t = 3 s, 2.8 % of the mesh's edges in
the middle half of the span bent by more than 30 degrees, against 1.35 %
without the churn, three quarters of them below the pool's surface). Water that moves together
(the tank, the crest, the falling sheet, the calm end of a pool) has a ``q``
of millimetres per second and is left as it was.

*Fragments* (pieces under ``max_fragment`` particles that lie clear of
every large body: the drops and ligaments broken off the 2D sheet,
:func:`drop_pieces`) are ligaments across the span in a 2D run;
a ligament of diameter ``D`` breaks up by the Rayleigh-Plateau instability at
the wavelength of fastest growth, ``lambda = 4.51 D`` (Rayleigh 1878), into
drops of ``(1.5 lambda D^2)^(1/3) = 1.89 D``. Each fragment becomes such a
row of drops across the span: ellipsoids with the in-plane axes of the
fragment's second moments scaled by 1.89 and as deep as their mean width, at
``lambda`` apart with a phase and a jitter keyed by the fragment's smallest
particle id (:mod:`mistviz.geometry.hashing`), filled with particles on a
lattice of spacing ``d``. A 2D fragment is a clump of the resolution (the
2D sheet parts where it is a few particles thick), not one ligament: it is
first cut into ligaments of about ``ligament`` (3) d, the thickness at
which the sheet breaks: slices across its long axis holding equal numbers of
particles, about those of a disc of that diameter each (without it a clump
of 40 particles made drops 13 cm across), and a slice longer in the plane
than wide into about ``a / b`` side by side along its long axis (``a``,
``b`` its semi-axes). A drop holds at least a lattice particle and its six
neighbours. The reconstruction closes each drop into a blob.

A small piece with a particle within ``join`` (2) d of a large body's is not
a drop but that body's own water: the links of :func:`pieces` reach 1.5 d,
and where a pool churns (the plunge point, the water over a sill) its
particles lie up to 2 d apart, so single particles and clumps of a few come
loose by a hair. 2 d is the compact support of the reconstruction's kernel:
within it the colour fields of the two overlap and the surface is one, so a
row of drops there would be glass balls stuck in the body's surface (the
quick_pool run at t = 3 s: 5 of its 7 small pieces lie 1.5 to 1.7 d off the
pool and drew the pool as bubble wrap). Such a piece is laid out across the
span with its body.

Reconstruction (:func:`reconstruct`)
------------------------------------
splashsurf with the particle radius ``d / 2``, the smoothing length 2 r
(compact support 2 d), marching cubes of ``cube_size`` = 0.75 r (1 r leaves small drops
faceted: twice as many of their edges bend by over 30 degrees), the iso level 0.6
of the colour field, ``mesh_smoothing_iters`` (25) iterations of the
weighted Laplacian smoothing and 10 of the normals (its recommended
settings); the normals are those of the smoothed mesh. The particles go to
splashsurf in single precision, relative to their centre.

Measures (:func:`bent_edge_fraction`, :func:`section_gap`)
----------------------------------------------------------
The fraction of the edges in the middle of the span whose two triangles
bend by more than 30 degrees (a crumpled surface has many, a smooth one
few), and how far the sections of the surface at two places across the span
lie apart (the Hausdorff distance of the two cuts).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .hashing import normal, uniform

G = 9.81
_S_MODES, _S_DROP_PHASE, _S_DROP_JIT = 61, 62, 63
#: Rayleigh-Plateau: the fastest-growing wavelength over the ligament diameter, and the drop
#: diameter over the ligament diameter, (1.5 * 4.51)^(1/3)
RP_WAVELENGTH = 4.51
RP_DROP = (1.5 * RP_WAVELENGTH) ** (1.0 / 3.0)


@dataclass(frozen=True)
class SurfaceParams:
    """How the 2D run becomes a 3D surface (module docstring).

    Attributes
    ----------
    tu : turbulence intensity of the flow (the run's ``Tu``); None: 1.5 %, the
        falling-water case's default.
    spread : Ervine and Falvey's spread of a face per distance along the jet
        over ``Tu`` (0.38).
    span_corr, flow_corr : correlation lengths of the disturbance across the
        span and in the plane (d).
    modes : random Fourier modes of the disturbance field.
    max_fragment : pieces of fewer particles are fragments (drops across the span).
    join : a small piece with a particle within this distance (d) of a large piece's is
        part of that body, not a drop (module docstring, "Fragments").
    ligament : the largest ligament a fragment is drawn as (its diameter, d).
    churn : the churned water's surface disturbance over ``q^2 / 2g`` (1; 0: none).
    churn_radius : the size of its eddies and the reach of its mean (d).
    smoothing_length, cube_size : splashsurf's, in particle radii.
    iso : the colour-field level of the surface.
    mesh_smoothing_iters, normal_smoothing_iters : splashsurf's smoothing iterations.
    """

    tu: float | None = None
    spread: float = 0.38
    span_corr: float = 8.0
    flow_corr: float = 8.0
    modes: int = 64
    max_fragment: int = 40
    join: float = 2.0
    ligament: float = 3.0
    churn: float = 1.0
    churn_radius: float = 4.0
    smoothing_length: float = 2.0
    cube_size: float = 0.75
    iso: float = 0.6
    mesh_smoothing_iters: int = 25
    normal_smoothing_iters: int = 10

    def turbulence(self) -> float:
        return 0.015 if self.tu is None else float(self.tu)


def disturbance(points: np.ndarray, d: float, params: SurfaceParams, seed: int = 0) -> np.ndarray:
    """The unit-variance Gaussian field ``eta`` at (N, 3) points (module docstring):
    ``sqrt(2 / M) sum_m cos(k_m . x + phi_m)`` with ``k_m`` drawn from the
    spectrum of the Gaussian covariance (normal, standard deviation ``1 / l``
    along each axis) and ``phi_m`` uniform, keyed by ``seed``."""
    k, phi = _modes(d, params, seed)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    # the three products summed in place: a BLAS product of an (N, 3) by a (3, M) matrix is
    # slow on some builds and machines (threads waiting on a busy core)
    arg = p[:, 0:1] * k[None, :, 0] + p[:, 1:2] * k[None, :, 1] + p[:, 2:3] * k[None, :, 2] + phi[None, :]
    return np.sqrt(2.0 / params.modes) * np.cos(arg).sum(axis=1)


def _modes(d: float, params: SurfaceParams, seed: int):
    """The wave vectors (M, 3) and phases (M,) of :func:`disturbance`."""
    m = np.arange(params.modes)
    ls, lz = params.flow_corr * d, params.span_corr * d
    k = np.column_stack([normal(seed, _S_MODES, m, 0) / ls, normal(seed, _S_MODES, m, 1) / ls,
                         normal(seed, _S_MODES, m, 2) / lz])
    return k, 2.0 * np.pi * uniform(seed, _S_MODES + 100, m)


def disturbance_layers(pos: np.ndarray, z: np.ndarray, d: float, params: SurfaceParams,
                       seed: int = 0) -> np.ndarray:
    """(L, N) :func:`disturbance` at the points ``(pos[n], z[l])`` of (N, 2) places in the
    plane and (L,) places across the span, the same field: ``cos(a + b) = cos a cos b - sin a
    sin b`` with ``a`` the in-plane part of each mode's phase and ``b`` the part across the
    span, so that the cosines are taken for each place and each layer, not for each pair."""
    k, phi = _modes(d, params, seed)
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    z = np.asarray(z, dtype=np.float64).reshape(-1)
    a = pos[:, 0:1] * k[None, :, 0] + pos[:, 1:2] * k[None, :, 1] + phi[None, :]     # (N, M)
    b = z[:, None] * k[None, :, 2]                                                   # (L, M)
    eta = np.cos(b) @ np.cos(a).T - np.sin(b) @ np.sin(a).T
    return np.sqrt(2.0 / params.modes) * eta


def pieces(pos: np.ndarray, d: float) -> np.ndarray:
    """The connected piece of each particle (neighbours within 1.5 d), numbered
    by size, the largest 0."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n = len(pos)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    pairs = cKDTree(pos).query_pairs(1.5 * d, output_type="ndarray")
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    size = np.bincount(lab)
    order = np.argsort(-size, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return rank[lab]


def sheet_layers(pos: np.ndarray, vel: np.ndarray, d: float, depth: float, params: SurfaceParams,
                 seed: int = 0) -> np.ndarray:
    """(N * L, 3) particles of the large pieces in ``L = round(depth / d)`` layers
    across the span, each moved across the flow by the disturbance."""
    L = max(1, int(round(depth / d)))
    z = -0.5 * depth + (np.arange(L) + 0.5) * (depth / L)
    n = len(pos)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    amp = params.spread * params.turbulence() * speed ** 2 / (2.0 * G)
    nrm = np.column_stack([-vel[:, 1], vel[:, 0]]) / np.maximum(speed, 1e-12)[:, None]
    P = np.empty((L, n, 3))
    P[:, :, :2] = pos[None, :, :]
    P[:, :, 2] = z[:, None]
    eta = disturbance_layers(pos, z, d, params, seed)
    P[:, :, :2] += (amp[None, :] * eta)[:, :, None] * nrm[None, :, :]
    return P.reshape(-1, 3)


def churn_amplitude(pos: np.ndarray, vel: np.ndarray, d: float, params: SurfaceParams,
                    at: np.ndarray | None = None) -> np.ndarray:
    """The vertical disturbance of churned water (module docstring, "Churned water") at the
    (Q, 2) points ``at`` (default: the particles ``pos``): ``churn * q^2 / (2 g)``, at most the
    eddies' size ``L = churn_radius d``, with ``q^2`` the local mean (over about ``L`` each way)
    of the particles' squared speed relative to the local mean velocity (the resolved turbulent
    kinetic energy, twice over); zero where no particle is near. The local means are box means
    on a grid of spacing ``L / 2``, read bilinearly, so that the amplitude varies smoothly."""
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    at = pos if at is None else np.asarray(at, dtype=np.float64).reshape(-1, 2)
    if len(pos) == 0 or len(at) == 0 or params.churn <= 0:
        return np.zeros(len(at))
    L = params.churn_radius * d
    dev2 = ((vel - _local_mean(pos, vel, L)) ** 2).sum(axis=1)
    q2 = _local_mean(pos, dev2[:, None], L, at=at)[:, 0]
    return np.minimum(params.churn * np.maximum(q2, 0.0) / (2.0 * G), L)


def churn_surface(points: np.ndarray, faces: np.ndarray, normals: np.ndarray, pos: np.ndarray,
                  vel: np.ndarray, d: float, params: SurfaceParams, seed: int = 0):
    """The reconstructed surface with churned water lifted and dropped (module docstring,
    "Churned water"): each vertex moved vertically by :func:`churn_amplitude` at its place in
    the plane times the disturbance ``eta`` at its place in 3D; the normals of the vertices
    moved by more than a hundredth of ``d`` taken from the moved triangles (blended in with
    the amplitude up to ``d``). Returns (points, normals)."""
    pts = np.array(points, dtype=np.float64).reshape(-1, 3)
    nrm = np.array(normals, dtype=np.float64).reshape(-1, 3)
    amp = churn_amplitude(pos, vel, d, params, at=pts[:, :2])
    moved = amp > 0.01 * d
    if not moved.any():
        return pts, nrm
    pts[moved, 1] += amp[moved] * disturbance(pts[moved], d, params, seed)
    fresh = _vertex_normals(pts, np.asarray(faces, dtype=np.int64))
    w = np.clip(amp / d, 0.0, 1.0)[:, None]
    blend = np.where(moved[:, None], (1 - w) * nrm + w * fresh, nrm)
    return pts, finite_normals(pts, faces, blend)


def _vertex_normals(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(M, 3) the area-weighted mean of each vertex's triangles' normals (not normalised)."""
    a, b, c = (points[faces[:, i]] for i in range(3))
    fa = np.cross(b - a, c - a)
    acc = np.zeros_like(points)
    for i in range(3):
        np.add.at(acc, faces[:, i], fa)
    n = np.linalg.norm(acc, axis=1, keepdims=True)
    return acc / np.maximum(n, 1e-300)


def _local_mean(pos: np.ndarray, values: np.ndarray, L: float, at: np.ndarray | None = None) -> np.ndarray:
    """(Q, k) the means of the particles' (N, k) ``values`` over the particles within about ``L``
    of each of the (Q, 2) points ``at`` (default: the particles): sums on a grid of spacing
    ``L / 2``, a box of 5 x 5 cells, read bilinearly; zero where no particle is near."""
    h = 0.5 * L
    lo = pos.min(axis=0) - 3 * h
    ij = np.floor((pos - lo) / h).astype(np.int64)
    shape = tuple(ij.max(axis=0) + 4)
    flat = ij[:, 0] * shape[1] + ij[:, 1]
    size = shape[0] * shape[1]
    u = ((pos if at is None else at) - lo) / h - 0.5          # cell-centred coordinates
    i0 = np.clip(np.floor(u).astype(np.int64), 0, np.array(shape) - 2)
    f = np.clip(u - i0, 0.0, 1.0)

    def read(grid):
        b = _box5(grid)
        return ((1 - f[:, 0]) * (1 - f[:, 1]) * b[i0[:, 0], i0[:, 1]] + f[:, 0] * (1 - f[:, 1]) * b[i0[:, 0] + 1, i0[:, 1]]
                + (1 - f[:, 0]) * f[:, 1] * b[i0[:, 0], i0[:, 1] + 1] + f[:, 0] * f[:, 1] * b[i0[:, 0] + 1, i0[:, 1] + 1])

    c = read(np.bincount(flat, minlength=size).reshape(shape).astype(np.float64))
    out = np.zeros((len(u), values.shape[1]), dtype=np.float64)
    near = c > 1e-9
    for k in range(values.shape[1]):
        out[near, k] = read(np.bincount(flat, values[:, k], size).reshape(shape))[near] / c[near]
    return out


def _box5(a: np.ndarray) -> np.ndarray:
    """The sums of ``a`` over the 5 x 5 cells about each cell (zero beyond the edges)."""
    p = np.pad(a, ((3, 2), (3, 2)))
    c = np.cumsum(np.cumsum(p, axis=0), axis=1)
    return c[5:, 5:] - c[:-5, 5:] - c[5:, :-5] + c[:-5, :-5]


def fragment_drops(pos: np.ndarray, piece: np.ndarray, keys: np.ndarray, d: float, depth: float,
                   seed: int = 0, *, with_source: bool = False):
    """(Q, 3) lattice particles of the Rayleigh-Plateau drops of each fragment
    (module docstring); ``piece`` numbers the fragments 0..F-1, ``keys`` their
    smallest particle ids. ``with_source``: also the (Q,) fragment of each."""
    F = int(piece.max()) + 1 if len(piece) else 0
    if F == 0:
        return (np.zeros((0, 3)), np.zeros(0, dtype=np.int64)) if with_source else np.zeros((0, 3))
    cnt = np.bincount(piece, minlength=F).astype(np.float64)
    c = np.column_stack([np.bincount(piece, pos[:, 0], F), np.bincount(piece, pos[:, 1], F)]) / cnt[:, None]
    q = pos - c[piece]
    # second moments plus the particle's own square (d^2 / 12 per axis)
    sxx = np.bincount(piece, q[:, 0] ** 2, F) / cnt + d * d / 12
    syy = np.bincount(piece, q[:, 1] ** 2, F) / cnt + d * d / 12
    sxy = np.bincount(piece, q[:, 0] * q[:, 1], F) / cnt
    tr, det = sxx + syy, sxx * syy - sxy ** 2
    root = np.sqrt(np.maximum(0.25 * tr ** 2 - det, 0.0))
    l1, l2 = 0.5 * tr + root, np.maximum(0.5 * tr - root, 1e-30)
    theta = 0.5 * np.arctan2(2 * sxy, sxx - syy)
    # uniform ellipse: variance a^2 / 4 along a semi-axis a; area pi a b = cnt d^2
    a, b = 2 * np.sqrt(l1), 2 * np.sqrt(l2)
    s = np.sqrt(cnt * d * d / (np.pi * a * b))          # the ellipse of the fragment's area
    a, b = a * s, b * s
    # an elongated fragment (a ribbon across the span) breaks along its length too: into
    # about a / b compact pieces side by side along its long axis, each of length 2 a / n
    nseg = np.maximum(1, np.round(a / b)).astype(np.int64)
    fseg = np.repeat(np.arange(F), nseg)
    iseg = np.arange(nseg.sum()) - np.repeat(np.cumsum(nseg) - nseg, nseg)
    along = (2.0 * (iseg + 0.5) / nseg[fseg] - 1.0) * a[fseg]
    c = c[fseg] + along[:, None] * np.column_stack([np.cos(theta[fseg]), np.sin(theta[fseg])])
    a, b, theta = a[fseg] / nseg[fseg], b[fseg], theta[fseg]
    keys = np.asarray(keys, dtype=np.int64)[fseg] * 64 + iseg
    D = 2.0 * np.sqrt(a * b)                           # the ligament's diameter
    lam = RP_WAVELENGTH * D
    # drops across the span: centres at lambda apart, phase and jitter keyed by the fragment
    nmax = int(np.ceil(depth / lam.min())) + 1
    j = np.arange(nmax)
    zc = (-0.5 * depth + lam[:, None] * (j[None, :] + uniform(seed, _S_DROP_PHASE, keys[:, None])
                                          + 0.25 * (2 * uniform(seed, _S_DROP_JIT, keys[:, None], j[None, :]) - 1)))
    ok = (zc > -0.5 * depth) & (zc < 0.5 * depth)
    fi, ji = np.nonzero(ok)
    # at least a particle and its six neighbours: a drop of one lattice point is a ball a
    # few marching cubes across, which the mesh draws faceted
    ax, bx, cz = (np.maximum(RP_DROP * x, d) for x in (a[fi], b[fi], np.sqrt(a[fi] * b[fi])))
    # a cubic lattice of spacing d in each drop's own axes; at least its centre
    K = int(np.ceil(max(ax.max(), cz.max()) / d)) + 1
    g = np.arange(-K, K + 1) * d
    lat = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    r2 = ((lat[None, :, 0] / ax[:, None]) ** 2 + (lat[None, :, 1] / bx[:, None]) ** 2
          + (lat[None, :, 2] / cz[:, None]) ** 2)
    inside = r2 <= 1.0
    inside[:, len(lat) // 2] = True
    di, li = np.nonzero(inside)
    th = theta[fi][di]
    u, v = lat[li, 0], lat[li, 1]
    out = np.empty((len(di), 3))
    out[:, 0] = c[fi[di], 0] + np.cos(th) * u - np.sin(th) * v
    out[:, 1] = c[fi[di], 1] + np.sin(th) * u + np.cos(th) * v
    out[:, 2] = zc[fi[di], ji[di]] + lat[li, 2]
    return (out, fseg[fi[di]]) if with_source else out


def near_pieces(pos: np.ndarray, pc: np.ndarray, small: np.ndarray, other: np.ndarray, reach: float) -> np.ndarray:
    """(N,) bool: the particles of ``pos`` (N, 2) in ``small`` whose piece (``pc``, :func:`pieces`)
    has a particle within ``reach`` (m) of a point of ``other`` (M, 2)."""
    from scipy.spatial import cKDTree

    out = np.zeros(len(pos), dtype=bool)
    other = np.asarray(other, dtype=np.float64).reshape(-1, 2)
    if not small.any() or not len(other):
        return out
    near = np.isfinite(cKDTree(other).query(pos[small], distance_upper_bound=reach)[0])
    hit = np.zeros(int(pc.max()) + 1, dtype=bool)
    hit[pc[small][near]] = True
    return small & hit[pc]


def drop_pieces(pos: np.ndarray, d: float, params: SurfaceParams | None = None,
                pc: np.ndarray | None = None) -> np.ndarray:
    """(N,) bool: the particles :func:`span_particles` draws as drops: pieces under
    ``max_fragment`` particles, other than the largest, none of whose particles lies within
    ``join`` d of a large piece's (module docstring, "Fragments")."""
    prm = params or SurfaceParams()
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    pc = pieces(pos, d) if pc is None else pc
    if not len(pc):
        return np.zeros(0, dtype=bool)
    small = (np.bincount(pc)[pc] < prm.max_fragment) & (pc != 0)
    if prm.join > 0 and small.any():
        small &= ~near_pieces(pos, pc, small, pos[~small], prm.join * d)
    return small


def fragment_mask(pos: np.ndarray, d: float, params: SurfaceParams | None = None) -> np.ndarray:
    """(N,) bool: the particles of fragments, which :func:`span_particles` draws as drops
    (:func:`drop_pieces`)."""
    return drop_pieces(pos, d, params)


def span_particles(pos: np.ndarray, vel: np.ndarray, ids: np.ndarray, d: float, depth: float,
                   params: SurfaceParams | None = None, seed: int = 0, values=None):
    """(Q, 3) the 3D particles of the 2D water particles ``pos``, ``vel``, ``ids``
    (module docstring, "Across the span").

    ``values`` (N,): a quantity of each 2D particle (a void fraction) to carry
    into 3D; then ``(particles, values3)`` is returned, each sheet particle with
    its own value and each drop with the mean of its ligament's."""
    prm = params or SurfaceParams()
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    vel = np.asarray(vel, dtype=np.float64).reshape(-1, 2)
    ids = np.asarray(ids, dtype=np.int64).reshape(-1)
    vals = None if values is None else np.asarray(values, dtype=np.float64).reshape(-1)
    pc = pieces(pos, d)
    if not len(pc):
        return (np.zeros((0, 3)), np.zeros(0)) if vals is not None else np.zeros((0, 3))
    big = ~drop_pieces(pos, d, prm, pc)
    parts = [sheet_layers(pos[big], vel[big], d, depth, prm, seed)]
    layers = max(1, int(round(depth / d)))
    vparts = [np.tile(vals[big], layers)] if vals is not None else []
    if (~big).any():
        fpos, fid = pos[~big], ids[~big]
        _, fidx = np.unique(pc[~big], return_inverse=True)
        first = np.full(fidx.max() + 1, np.iinfo(np.int64).max)
        np.minimum.at(first, fidx, fid)
        # the fragment's ligaments: equal-count slices across its long axis, each of about
        # the particles of a disc of ``ligament`` d (so that no slice is a lone particle)
        F = fidx.max() + 1
        cnt = np.bincount(fidx, minlength=F)
        c = np.column_stack([np.bincount(fidx, fpos[:, 0], F), np.bincount(fidx, fpos[:, 1], F)]) / cnt[:, None]
        q = fpos - c[fidx]
        sxx, syy = np.bincount(fidx, q[:, 0] ** 2, F), np.bincount(fidx, q[:, 1] ** 2, F)
        theta = 0.5 * np.arctan2(2 * np.bincount(fidx, q[:, 0] * q[:, 1], F), sxx - syy)
        along = q[:, 0] * np.cos(theta[fidx]) + q[:, 1] * np.sin(theta[fidx])
        order = np.lexsort((fid, along, fidx))
        rank = np.empty(len(fidx), dtype=np.int64)
        rank[order] = np.arange(len(fidx)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        n_lig = max(1.0, 0.25 * np.pi * prm.ligament ** 2)
        nsub = np.maximum(1, np.round(cnt / n_lig)).astype(np.int64)
        sub = rank * nsub[fidx] // cnt[fidx]
        _, sidx = np.unique(np.column_stack([fidx, sub]), axis=0, return_inverse=True)
        sidx = sidx.reshape(-1)
        keys = np.zeros(sidx.max() + 1, dtype=np.int64)
        keys[sidx] = first[fidx] * 4096 + sub
        drops, src = fragment_drops(fpos, sidx, keys, d, depth, seed, with_source=True)
        parts.append(drops)
        if vals is not None:
            S = sidx.max() + 1
            mean = np.bincount(sidx, vals[~big], S) / np.maximum(np.bincount(sidx, minlength=S), 1)
            vparts.append(mean[src])
    if vals is not None:
        return np.concatenate(parts), np.concatenate(vparts)
    return np.concatenate(parts)


def reconstruct(particles: np.ndarray, d: float, params: SurfaceParams | None = None):
    """The splashsurf surface of (Q, 3) particles of diameter ``d``.

    Returns
    -------
    points (M, 3), faces (F, 3) int64 (counter-clockwise seen from outside),
    normals (M, 3) unit outward; empty arrays for fewer than one particle.
    """
    import pysplashsurf

    prm = params or SurfaceParams()
    p = np.asarray(particles, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), np.zeros((0, 3))
    # in single precision about the particles' centre: splashsurf's kernels then run on twice
    # the lanes, and a scene some metres across keeps a few micrometres of precision
    centre = 0.5 * (p.min(axis=0) + p.max(axis=0))
    mesh, _ = pysplashsurf.reconstruction_pipeline(
        np.ascontiguousarray(p - centre, dtype=np.float32), particle_radius=0.5 * d,
        smoothing_length=prm.smoothing_length, cube_size=prm.cube_size, iso_surface_threshold=prm.iso,
        mesh_cleanup=True, mesh_smoothing_iters=prm.mesh_smoothing_iters, mesh_smoothing_weights=True,
        compute_normals=True, normals_smoothing_iters=prm.normal_smoothing_iters)
    m = mesh.mesh
    pts = np.asarray(m.vertices, dtype=np.float64) + centre
    faces = np.asarray(m.triangles, dtype=np.int64)
    nrm = np.asarray(mesh.point_attributes["normals"], dtype=np.float64)
    return pts, faces, finite_normals(pts, faces, nrm)


def finite_normals(points: np.ndarray, faces: np.ndarray, nrm: np.ndarray) -> np.ndarray:
    """``nrm`` as unit vectors, where a vertex's normal is not finite or has no length (splashsurf
    gives a few such on degenerate sheets of its mesh) the area-weighted mean of its triangles'
    normals instead, and ``(0, 0, 1)`` for a vertex of no triangle: a renderer gets no NaN."""
    nrm = np.array(nrm, dtype=np.float64).reshape(-1, 3)
    length = np.linalg.norm(nrm, axis=1)
    bad = ~np.isfinite(length) | (length < 1e-12)
    out = nrm / np.where(bad, 1.0, length)[:, None]
    if bad.any():
        a, b, c = (points[faces[:, i]] for i in range(3))
        fa = np.cross(b - a, c - a)          # the area-weighted face normals
        acc = np.zeros_like(out)
        for i in range(3):
            np.add.at(acc, faces[:, i], fa)
        la = np.linalg.norm(acc, axis=1)
        fix = bad & (la > 1e-300)
        out[fix] = acc[fix] / la[fix, None]
        out[bad & ~fix] = (0.0, 0.0, 1.0)
    return out


def water_surface(pos, vel, ids, d: float, depth: float, params: SurfaceParams | None = None, seed: int = 0):
    """:func:`reconstruct` of :func:`span_particles`, churned (:func:`churn_surface`):
    points, faces, normals."""
    p, f, n = reconstruct(span_particles(pos, vel, ids, d, depth, params, seed), d, params)
    p, n = churn_surface(p, f, n, pos, vel, d, params or SurfaceParams(), seed)
    return p, f, n


# ---------------------------------------------------------------- measures

def face_normals(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3) unit normals of the triangles (right-handed winding)."""
    a, b, c = (points[faces[:, i]] for i in range(3))
    n = np.cross(b - a, c - a)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def bent_edge_fraction(points, faces, *, angle: float = 30.0, z_range: tuple[float, float] | None = None) -> float:
    """Fraction of the interior edges whose two triangles' normals differ by more
    than ``angle`` degrees, over the edges whose midpoints lie within ``z_range``
    (all when None). Coincident vertices are merged first, so an extruded slab
    whose sides and caps have vertices of their own counts as one surface."""
    points = np.asarray(points, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if len(faces) == 0:
        return 0.0
    _, inv = np.unique(np.round(points, 12), axis=0, return_inverse=True)
    f = inv.reshape(-1)[faces]
    fn = face_normals(points, faces)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e.sort(axis=1)
    owner = np.tile(np.arange(len(faces)), 3)
    order = np.lexsort((e[:, 1], e[:, 0]))
    e, owner = e[order], owner[order]
    same = np.all(e[1:] == e[:-1], axis=1)
    i = np.flatnonzero(same)                    # edge pairs (i, i + 1); more than two faces: each pair
    f0, f1 = owner[i], owner[i + 1]
    bend = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", fn[f0], fn[f1]), -1.0, 1.0)))
    if z_range is not None:
        merged = np.zeros((inv.max() + 1, 3))
        merged[inv.reshape(-1)] = points
        zm = 0.5 * (merged[e[i, 0], 2] + merged[e[i, 1], 2])
        keep = (zm >= z_range[0]) & (zm <= z_range[1])
        bend = bend[keep]
    return float(np.mean(bend > angle)) if len(bend) else 0.0


def section(points, faces, z: float) -> np.ndarray:
    """(S, 2, 2) the segments in which the plane at ``z`` cuts the triangles (x, y)."""
    p = np.asarray(points, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    s = p[f, 2] - z                                          # (F, 3)
    above = s > 0
    n_above = above.sum(axis=1)
    cut = (n_above == 1) | (n_above == 2)
    f, s, above = f[cut], s[cut], above[cut]
    # the lone vertex: the one on its own side
    lone = np.where(above.sum(axis=1) == 1, np.argmax(above, axis=1), np.argmin(above, axis=1))
    r = np.arange(len(f))
    a = f[r, lone]
    b = f[r, (lone + 1) % 3]
    c = f[r, (lone + 2) % 3]
    sa, sb, sc = s[r, lone], s[r, (lone + 1) % 3], s[r, (lone + 2) % 3]
    t1 = sa / (sa - sb)
    t2 = sa / (sa - sc)
    q1 = p[a, :2] + t1[:, None] * (p[b, :2] - p[a, :2])
    q2 = p[a, :2] + t2[:, None] * (p[c, :2] - p[a, :2])
    return np.stack([q1, q2], axis=1)


def section_gap(points, faces, z0: float, z1: float, step: float | None = None) -> float:
    """Hausdorff distance (m) between the sections at ``z0`` and ``z1``: how far a
    point of one cut lies at most from the other cut (the segments sampled
    every ``step``, default a hundredth of the larger cut's extent); inf when
    one section is empty and the other is not."""
    from scipy.spatial import cKDTree

    s0, s1 = section(points, faces, z0), section(points, faces, z1)
    if not len(s0) and not len(s1):
        return 0.0
    if not len(s0) or not len(s1):
        return float("inf")

    def sample(seg, h):
        length = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
        k = np.maximum(1, np.ceil(length / h).astype(np.int64))
        idx = np.repeat(np.arange(len(seg)), k)
        t = (np.arange(k.sum()) - np.repeat(np.cumsum(k) - k, k) + 0.5) / np.repeat(k, k)
        return seg[idx, 0] + t[:, None] * (seg[idx, 1] - seg[idx, 0])

    if step is None:
        ext = max(np.ptp(s0.reshape(-1, 2), axis=0).max(), np.ptp(s1.reshape(-1, 2), axis=0).max())
        step = max(ext / 1000.0, 1e-9)
    a, b = sample(s0, step), sample(s1, step)
    return float(max(cKDTree(b).query(a)[0].max(), cKDTree(a).query(b)[0].max()))
