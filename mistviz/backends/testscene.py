"""A fixed synthetic scene for image checks and benchmarks.

It is built straight from the dataclasses of :mod:`mistviz.scenegraph`, without a
simulation, so that the backends can be checked on their own: a box-shaped
water slab (24 vertices, outward face normals) 40 particle diameters deep, a
row of water beads along its top, a Gaussian blob of mist beside it, two
lights, a sky, and a checkered ground and backdrop so that refraction shows.
Renders never use it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..scenegraph import (MIST, WATER, Background, Camera, Light, MeshLayer, Scene, SphereLayer,
                     VolumeLayer)

D = 0.01                                 # particle diameter (m)
SLAB_LO = (0.0, 0.15, -0.2)              # slab corners (m): depth 40 D
SLAB_HI = (0.5, 0.45, 0.2)
BEAD_RADIUS = 0.02
MIST_CENTER = (0.62, 0.36, 0.0)          # Gaussian blob of droplets (m)
MIST_SIGMA = 0.05
MIST_PEAK = 1.5e8                        # droplets per m^3 at the centre
MIST_EXTINCTION = 6.3e-8                 # m^2: 2 pi r^2 for r = 0.1 mm
MIST_CELLS = 24
CAMERA = Camera(position=(0.55, 0.62, 1.7), focal_point=(0.3, 0.27, 0.0), view_angle=34.0)
LIGHTS = (Light(position=(1.5, 3.0, 2.5), intensity=0.9),
          Light(position=(-2.0, 1.0, 1.5), intensity=0.3))
BACKGROUND = Background(ground_y=0.0, checker=0.1, backdrop_z=-0.6)


def box_mesh(lo, hi) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points, faces and outward normals of an axis-aligned box, 4 vertices a face."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    pts, faces, nrm = [], [], []
    for axis in range(3):
        for side in (0, 1):
            n = np.zeros(3)
            n[axis] = 1.0 if side else -1.0
            u, v = (axis + 1) % 3, (axis + 2) % 3
            quad = []
            for a, b in ((0, 0), (1, 0), (1, 1), (0, 1)):
                p = np.where(side, hi, lo).astype(float).copy()
                p[axis] = hi[axis] if side else lo[axis]
                p[u] = hi[u] if a else lo[u]
                p[v] = hi[v] if b else lo[v]
                quad.append(p)
            k = len(pts)
            pts.extend(quad)
            nrm.extend([n] * 4)
            # counter-clockwise seen from outside
            tri = [(k, k + 1, k + 2), (k, k + 2, k + 3)] if side else [(k, k + 2, k + 1), (k, k + 3, k + 2)]
            faces.extend(tri)
    return np.array(pts), np.array(faces, dtype=np.int64), np.array(nrm)


def mist_blob(center=MIST_CENTER, sigma=MIST_SIGMA, peak=MIST_PEAK, cells=MIST_CELLS,
              n_points=400, seed=0) -> VolumeLayer:
    """A Gaussian blob of droplet number density on a ``cells``^3 grid, with
    ``n_points`` weighted splat points drawn from the same Gaussian."""
    c = np.asarray(center, float)
    h = 6.0 * sigma / (cells - 1)
    origin = c - 3.0 * sigma
    ax = [origin[i] + h * np.arange(cells) for i in range(3)]
    X, Y, Z = np.meshgrid(*ax, indexing="ij")
    r2 = (X - c[0]) ** 2 + (Y - c[1]) ** 2 + (Z - c[2]) ** 2
    density = (peak * np.exp(-0.5 * r2 / sigma**2)).astype(np.float32)
    rng = np.random.default_rng(seed)
    pts = c + sigma * rng.standard_normal((n_points, 3))
    total = peak * (2.0 * np.pi * sigma**2) ** 1.5
    return VolumeLayer(name="mist", density=density, origin=tuple(origin), spacing=(h, h, h),
                       material=MIST, points=pts, weights=np.full(n_points, total / n_points),
                       extinction=MIST_EXTINCTION)


def fixed_scene(layers=("slab", "beads", "mist"), *, camera: Camera = CAMERA,
               background: Background = BACKGROUND) -> Scene:
    """The fixed scene; ``layers`` picks what is drawn (``()`` is background only)."""
    pts, faces, nrm = box_mesh(SLAB_LO, SLAB_HI)
    slab = MeshLayer(name="slab", points=pts, faces=faces, normals=nrm, material=WATER)
    xs = np.linspace(SLAB_LO[0] + 0.05, SLAB_HI[0] - 0.05, 9)
    zs = np.linspace(SLAB_LO[2] + 0.05, SLAB_HI[2] - 0.05, 4)
    X, Z = np.meshgrid(xs, zs, indexing="ij")
    centers = np.column_stack([X.ravel(), np.full(X.size, SLAB_HI[1]), Z.ravel()])
    beads = SphereLayer(name="beads", centers=centers, radius=BEAD_RADIUS, material=WATER)
    return Scene(camera=camera, meshes=(slab,), spheres=(beads,), volumes=(mist_blob(),),
                 lights=LIGHTS, background=background,
                 bounds=(SLAB_LO[0], 0.8, SLAB_LO[1], 0.55, SLAB_LO[2], SLAB_HI[2]),
                 d=D, t=0.0, layers=tuple(layers))


def background_only(scene: Scene) -> Scene:
    """The same camera, lights and background with no layers drawn."""
    return replace(scene, meshes=(), spheres=(), volumes=(), layers=())
