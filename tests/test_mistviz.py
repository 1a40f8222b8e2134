"""mistviz geometry and scene: outline, slab, beads, mist, build, export.

All inputs are small synthetic snapshots written here (a disc, a ring, thin
sheets, a breaking jet, a water block on a wall) and a synthetic mist.npz
dict with the contract keys, so nothing depends on the solver or the mist
model. Tolerances, and why:

* outline area against the area the particles represent, ``N d^2``: 3 %
  (the lattice boundary is stair-stepped; the edge sits d/2 outside the
  outermost centres, a contour through the centres would be ~12 % short);
* outline to nearest particle centre, sampled along the outline: 0.5 d on
  average to 0.1 d, everywhere within 0.5 d +- 0.35 d (points between two
  edge particles lie 0.71 d from both; the free end of a one-thick filament
  and the stair corners of a lattice pull in to about 0.2 d);
* slab volume against outline area x depth: 1e-6 relative (exact up to
  rounding, both are sums of the same triangle areas);
* mist grid integral against the droplets represented: 1e-6 relative
  (cloud-in-cell deposition conserves weight; float32 storage rounds).
"""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest

from mistviz.geometry.outline import body_area, fluid_outline, ring_area
from mistviz.geometry.slab import mesh_topology, signed_volume, slab_mesh
from mistviz.scenegraph import LAYERS

#: the layers of the extruded slab's pipeline, which these tests build (the default
#: look draws the reconstructed surface instead: tests/test_surface.py)
SLAB_LAYERS = ("outline", "slab", "beads", "mist")
from sim.errors import UserError

D = 0.005  # particle diameter of the synthetic snapshots (m), the paper's value


# ---------------------------------------------------------------- synthetic inputs
def lattice(nx, ny, x0=0.0, y0=0.0, d=D):
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    return np.column_stack([x0 + i.ravel() * d, y0 + j.ravel() * d])


def rotate(p, deg):
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return p @ np.array([[c, s], [-s, c]])


def disc(R, d=D, angle=17.0):
    """Lattice particles with centres inside radius R (m), lattice rotated."""
    n = int(R / d) + 2
    p = lattice(2 * n + 1, 2 * n + 1, -n * d, -n * d, d)
    return rotate(p[np.hypot(p[:, 0], p[:, 1]) <= R], angle)


def polar_disc(K, d=D):
    """Rings k = 0..K-1 of particles at radius (k + 1/2) d, about 2 pi (k + 1/2)
    particles each: the annuli k d .. (k + 1) d tile a disc of radius R = K d
    (outermost centres + d/2)."""
    rings = []
    for k in range(K):
        n = max(int(round(2 * np.pi * (k + 0.5))), 3)
        a = 2 * np.pi * (np.arange(n) + 0.5 * (k % 2)) / n
        rings.append((k + 0.5) * d * np.column_stack([np.cos(a), np.sin(a)]))
    return np.concatenate(rings)


def ring_of_rings():
    p = polar_disc(12)
    return p[np.hypot(p[:, 0], p[:, 1]) > 6 * D]


def lattice_ring():
    p = disc(12 * D)
    return p[np.hypot(p[:, 0], p[:, 1]) >= 6 * D]


def snapshot(pos, label, kind=None, vel=None, ids=None, iso_age=None, t=0.0):
    N = len(pos)
    return {"pos": np.asarray(pos, float), "vel": np.zeros((N, 2)) if vel is None else vel,
            "kind": np.zeros(N, np.int8) if kind is None else np.asarray(kind, np.int8),
            "label": np.asarray(label, np.int8), "id": np.arange(N) if ids is None else np.asarray(ids),
            "iso_age": np.zeros(N) if iso_age is None else np.asarray(iso_age, float), "d": D, "t": t}


def breaking_jet():
    """A sheet 3 particles thick and 40 long that ends in 4 detached 2 x 3 drops,
    plus 3 isolated particles. Returns (pos, label); sheet edges and drops are
    surface, the sheet's middle row bulk."""
    sheet = lattice(40, 3)
    lab = np.where(np.isclose(sheet[:, 1], D), 0, 1)
    drops = np.concatenate([lattice(2, 3, (43 + 5 * k) * D) for k in range(4)])
    iso = np.array([[70 * D, 8 * D], [75 * D, -6 * D], [80 * D, 10 * D]])
    pos = np.concatenate([sheet, drops, iso])
    label = np.concatenate([lab, np.ones(len(drops)), np.full(3, 2)])
    return pos, label


def rows_sorted(a):
    """The rows of ``a`` in lexicographic order (to compare point sets)."""
    a = np.asarray(a)
    return a[np.lexsort(a.T[::-1])]


def nearest_dist(ring, pos, step=0.05 * D):
    """Distance to the nearest particle centre of points every ``step`` along
    the closed ``ring`` (so the statistics weigh the outline by length)."""
    from scipy.spatial import cKDTree

    a, b = ring, np.roll(ring, -1, axis=0)
    n = np.maximum(np.ceil(np.linalg.norm(b - a, axis=1) / step).astype(int), 1)
    t = np.concatenate([np.arange(k) / k for k in n])
    i = np.repeat(np.arange(len(ring)), n)
    pts = a[i] + t[:, None] * (b[i] - a[i])
    return cKDTree(pos).query(pts)[0]


THETA = 30.0
T_JET = np.array([np.cos(np.radians(THETA)), -np.sin(np.radians(THETA))])
N_UP = np.array([np.sin(np.radians(THETA)), np.cos(np.radians(THETA))])
MIST_AGES = np.array([0.0, 0.1, 0.2, 0.4])


def synthetic_mist(N=300, weight=30.0, nan_some=False):
    """A mist.npz dict: clouds growing as sqrt(age) from a point; the front
    cloud stretched along the jet (x), the back one normal to it (y)."""
    rng = np.random.default_rng(5)
    g = rng.standard_normal((N, 3))
    f = np.sqrt(MIST_AGES / MIST_AGES[-1])[:, None, None]
    drift = np.zeros((len(MIST_AGES), 1, 3))
    drift[:, 0, 0] = 3.0 * MIST_AGES
    front = drift + f * g * np.array([0.10, 0.01, 0.02])
    back = drift + f * g * np.array([0.01, 0.06, 0.02])
    if nan_some:
        front[2:, :10] = np.nan
    return {"ages": MIST_AGES, "front": front, "back": back, "front_vel": np.zeros_like(front),
            "back_vel": np.zeros_like(back), "d_m": 2e-4, "U_s": 3.0, "theta": THETA, "x_fws": 0.1,
            "delta": 0.01, "u_star": 0.1, "weight": weight, "seed": 1,
            "format_version": 1, "turbulence": "ou"}


def jet_with_mist(ages=(0.0, 0.15, 0.4)):
    """A 2-thick sheet along the jet direction; one isolated particle above the
    sheet per age, and one below it with the last age."""
    s = np.arange(60) * D
    sheet = np.concatenate([s[:, None] * T_JET + k * D * N_UP for k in range(2)])
    lab = np.ones(len(sheet))
    above = np.array([s[5 + 8 * i] * T_JET + 4 * D * N_UP for i in range(len(ages))])
    below = (s[54] * T_JET - 4 * D * N_UP)[None]
    pos = np.concatenate([sheet, above, below])
    label = np.concatenate([lab, np.full(len(ages) + 1, 2)])
    vel = np.tile(2.0 * T_JET, (len(pos), 1))
    age = np.concatenate([np.zeros(len(sheet)), ages, [ages[-1]]])
    return snapshot(pos, label, vel=vel, iso_age=age, ids=np.arange(len(pos)) + 1000)


# ---------------------------------------------------------------- outline
# the smooth (anisotropic) outline cuts across the stair steps of a lattice
# edge instead of following them: its points lie up to ~0.95 d from the
# nearest centre there, the particle-following coverage outline up to ~0.8 d
EDGE_TOL = {"coverage": 0.35, "anisotropic": 0.5}


@pytest.mark.parametrize("method", ["anisotropic", "coverage"])
def test_disc_outline_single_ccw_polygon_with_the_particle_area(method):
    from mistviz.geometry.outline import OutlineParams

    prm = OutlineParams(method=method, smooth=0.0 if method == "coverage" else 1.25)
    pos = disc(12 * D)
    bodies = fluid_outline(pos, D, prm)
    assert len(bodies) == 1 and bodies[0][1] == []
    ext = bodies[0][0]
    assert ring_area(ext) > 0                                    # counter-clockwise
    assert body_area(bodies[0]) == pytest.approx(len(pos) * D * D, rel=0.03)
    dist = nearest_dist(ext, pos) / D                            # ideal: 0.5 (d/2 outside); the
    assert np.abs(dist - 0.5).max() < EDGE_TOL[method] and abs(dist.mean() - 0.5) < 0.1   # stair corners
    # a disc in rings: radius R = outermost centres + d/2, area pi R^2
    pos = polar_disc(12)
    bodies = fluid_outline(pos, D, prm)
    assert len(bodies) == 1 and bodies[0][1] == []
    R = 12 * D
    assert body_area(bodies[0]) == pytest.approx(np.pi * R * R, rel=0.03)
    ext = bodies[0][0]
    assert np.hypot(ext[:, 0], ext[:, 1]).mean() == pytest.approx(R, abs=0.15 * D)


def test_outline_smoothing_irons_out_the_jags_and_keeps_the_area():
    """A lattice disc of radius 10 d, particle-following outline: the 1.5 d
    low-pass along the outline cuts the spread of the vertices' radius (the
    stair steps of the lattice) by more than a quarter (measured 0.71; the
    facets of the lattice, several d long, stay), changes the mean radius
    by less than 0.03 d (a plain 1.5 d moving average would shrink it by
    smooth^2 d^2 / (2 R) = 0.11 d) and keeps the area within 3 % of N d^2."""
    from mistviz.geometry.outline import OutlineParams, smooth_ring

    p = disc(10 * D)
    plain = fluid_outline(p, D, OutlineParams(method="coverage", smooth=0.0))[0]
    smooth = fluid_outline(p, D, OutlineParams(method="coverage", smooth=1.5))
    assert len(smooth) == 1
    r0, r1 = np.hypot(*plain[0].T), np.hypot(*smooth[0][0].T)
    assert r1.std() < 0.75 * r0.std()
    assert abs(r0.mean() - r1.mean()) < 0.03 * D
    assert abs(body_area(smooth[0]) / (len(p) * D * D) - 1) < 0.03
    # a circle of 400 vertices smoothed over 40 (radius 64 vertices): the plain
    # moving average shrinks it by a fraction 0.19, this by under 0.02
    a = 2 * np.pi * np.arange(400) / 400
    circ = np.column_stack([np.cos(a), np.sin(a)])
    assert 1 - np.hypot(*smooth_ring(circ, 16.0).T).mean() < 0.02
    with pytest.raises(ValueError):
        OutlineParams(smooth=-1.0)
    with pytest.raises(ValueError):
        OutlineParams(method="alpha")


def test_ring_outline_has_one_clockwise_hole():
    for pos, r_in, area in ((ring_of_rings(), 6 * D, np.pi * (12**2 - 6**2) * D * D),
                            (lattice_ring(), None, None)):
        bodies = fluid_outline(pos, D)
        assert len(bodies) == 1 and len(bodies[0][1]) == 1
        hole = bodies[0][1][0]
        assert ring_area(hole) < 0
        if r_in is not None:                                     # rings k = 6..11: hole radius 6 d
            assert np.hypot(hole[:, 0], hole[:, 1]).mean() == pytest.approx(r_in, abs=0.15 * D)
            assert body_area(bodies[0]) == pytest.approx(area, rel=0.03)
        assert body_area(bodies[0]) == pytest.approx(len(pos) * D * D, rel=0.03)


@pytest.mark.parametrize("method", ["anisotropic", "coverage"])
@pytest.mark.parametrize("thick", [1, 2])
def test_thin_sheet_is_one_closed_polygon_about_its_thickness(thick, method):
    from mistviz.geometry.outline import OutlineParams

    prm = OutlineParams(method=method, smooth=0.0 if method == "coverage" else 1.25)
    # a straight sheet and an arc of radius 30 d, one or two particles thick
    straight = rotate(lattice(50, thick), 25.0)
    a = np.arange(0, 1.2, D / (30 * D))
    arc = np.concatenate([np.column_stack([(30 + k) * D * np.cos(a), (30 + k) * D * np.sin(a)])
                          for k in range(thick)])
    for pos in (straight, arc):
        bodies = fluid_outline(pos, D, prm)
        assert len(bodies) == 1 and bodies[0][1] == []
        ext = bodies[0][0]
        assert ring_area(ext) > 0
        # thickness: every vertex about d/2 from the nearest centre
        # (the free ends of a one-thick filament pull in to about 0.2 d;
        # the smooth outline of a one-thick filament is ~1.1 d thick)
        dist = nearest_dist(ext, pos) / D
        assert np.abs(dist - 0.5).max() < EDGE_TOL[method] and abs(dist.mean() - 0.5) < 0.1
        # a one-thick sheet is about 0.9 d thick: its area is within 20 % of N d^2
        assert body_area(bodies[0]) == pytest.approx(len(pos) * D * D, rel=0.2)


@pytest.mark.parametrize("method", ["anisotropic", "coverage"])
def test_breaking_jet_gives_one_body_per_drop_and_isolated_particles_none(method):
    from mistviz.geometry.outline import OutlineParams

    prm = OutlineParams(method=method, smooth=0.0 if method == "coverage" else 1.25)
    pos, label = breaking_jet()
    water = label < 2
    bodies = fluid_outline(pos[water], D, prm)
    assert len(bodies) == 5                                      # the sheet + 4 drops
    assert body_area(bodies[0]) == pytest.approx(120 * D * D, rel=0.03)
    # a 2 x 3 drop: its corners round off by ~0.25 d in the particle-following
    # outline (a contour through the centres would give ~0.35); the smooth one
    # makes it an oval of about the particles' area
    lo, hi = {"coverage": (0.8, 0.92), "anisotropic": (0.85, 1.0)}[method]
    for b in bodies[1:]:
        assert lo < body_area(b) / (6 * D * D) < hi
    # isolated particles alone make no body, however many
    scattered = lattice(5, 5, d=4 * D)
    assert fluid_outline(scattered, D, prm) == []
    # and adding them to the jet does not add bodies
    assert len(fluid_outline(np.concatenate([pos[water], scattered + [0, 20 * D]]), D, prm)) == 5


def test_water_on_a_wall_ends_half_way_to_the_wall_particles():
    water = lattice(20, 6, y0=D)
    wall = lattice(30, 2, x0=-5 * D, y0=-D)                      # rows at y = -d, 0
    pos = np.concatenate([water, wall])
    kind = np.r_[np.zeros(len(water)), np.ones(len(wall))]
    label = np.r_[np.zeros(len(water)), -np.ones(len(wall))]
    from mistviz.build import build_scene

    sc = build_scene(snapshot(pos, label, kind=kind), layers=("outline",))
    pts = sc.meshes[0].points
    assert pts[:, 1].min() == pytest.approx(0.5 * D, abs=0.1 * D)   # between wall (0) and water (d)
    assert body_area_from_mesh(sc.meshes[0]) == pytest.approx(len(water) * D * D, rel=0.03)


def body_area_from_mesh(m):
    a, b, c = (m.points[m.faces[:, k], :2] for k in range(3))
    return 0.5 * np.sum((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


# ---------------------------------------------------------------- slab
def _slab_cases():
    jet, label = breaking_jet()
    return {"disc": disc(12 * D), "ring": lattice_ring(), "rings": ring_of_rings(), "jet": jet[label < 2],
            "square": lattice(10, 10)}


@pytest.mark.parametrize("case", ["disc", "ring", "rings", "jet", "square"])
def test_slab_is_watertight_outward_with_area_times_depth_volume(case):
    pos = _slab_cases()[case]
    bodies = fluid_outline(pos, D)
    depth = 40 * D
    pts, faces, nrm = slab_mesh(bodies, depth)
    topo = mesh_topology(pts, faces)
    assert topo["boundary"] == 0 and topo["nonmanifold"] == 0 and topo["misoriented"] == 0
    area = sum(body_area(b) for b in bodies)
    vol = signed_volume(pts, faces)
    assert vol > 0                                               # faces wound outward
    assert vol == pytest.approx(area * depth, rel=1e-6)
    assert pts[:, 2].min() == pytest.approx(-depth / 2, abs=1e-15)
    assert pts[:, 2].max() == pytest.approx(depth / 2, abs=1e-15)
    # point normals are unit and agree with every face that uses the point
    assert np.allclose(np.linalg.norm(nrm, axis=1), 1.0)
    a, b, c = (pts[faces[:, k]] for k in range(3))
    fn = np.cross(b - a, c - a)
    fn /= np.linalg.norm(fn, axis=1, keepdims=True)
    for k in range(3):
        assert np.einsum("ij,ij->i", nrm[faces[:, k]], fn).min() > 0.3
    # caps are flat: a cap face has the +-z normal at all its points
    cap = np.abs(fn[:, 2]) > 0.5
    assert np.allclose(np.abs(nrm[faces[cap]][..., 2]), 1.0)


def test_slab_sides_of_a_disc_have_smooth_radial_normals():
    bodies = fluid_outline(polar_disc(12), D)
    pts, faces, nrm = slab_mesh(bodies, 40 * D)
    side = np.abs(nrm[:, 2]) < 1e-12
    radial = pts[side, :2] / np.linalg.norm(pts[side, :2], axis=1, keepdims=True)
    cosang = np.einsum("ij,ij->i", radial, nrm[side, :2])
    assert cosang.min() > np.cos(np.radians(10))
    # smooth: no duplicated side vertices on a round disc (one column per ring vertex)
    assert side.sum() == 2 * len(bodies[0][0])


def test_sharp_corners_get_duplicated_vertices_with_their_faces_normals():
    from mistviz.geometry.slab import extrude_body

    sq = np.array([[0, 0], [4, 0], [4, 4], [0, 4]], float) * D          # ccw
    hole = np.array([[1, 1], [1, 2], [2, 2], [2, 1]], float) * D       # cw
    pts, faces, nrm = extrude_body(sq, [hole], 10 * D)
    topo = mesh_topology(pts, faces)
    assert topo["boundary"] == topo["nonmanifold"] == topo["misoriented"] == 0
    assert signed_volume(pts, faces) == pytest.approx(15 * D * D * 10 * D, rel=1e-12)
    side = np.abs(nrm[:, 2]) < 0.5
    assert side.sum() == 2 * 2 * (4 + 4)                         # every corner split in two
    # each side normal is one of the four axis directions (flat walls, no bevel)
    assert np.allclose(np.abs(nrm[side]).max(axis=1), 1.0)
    # the hole's walls face into the hole: its corners at x = 1 d carry +x (the
    # wall x = 1 d) or +y / -y (the walls y = 1 d, y = 2 d), never -x
    at = side & np.isclose(pts[:, 0], D)
    got = {tuple(v) for v in np.rint(nrm[at]).astype(int)}
    assert got == {(1, 0, 0), (0, 1, 0), (0, -1, 0)}


# ---------------------------------------------------------------- scene
def test_scene_layers_and_bead_count():
    """Beads on every surface particle (the paper's rule; the default puts them
    only where the water is broken, tests/test_broken_water.py)."""
    from mistviz.build import build_scene
    from mistviz.geometry.beads import BeadParams
    from mistviz.geometry.fragments import FragmentParams

    pos, label = breaking_jet()
    snap = snapshot(pos, label)
    every = BeadParams(rule="all")
    with pytest.warns(UserWarning, match="fallback"):
        sc = build_scene(snap, layers=SLAB_LAYERS, fragment_params=FragmentParams(rows=0), bead_params=every,
                         mist_fallback=True)   # full depth
    assert sc.layers == SLAB_LAYERS and sc.layer_names() == ["outline", "slab", "beads", "mist"]
    n_surf = int((label == 1).sum())
    beads = sc.spheres[0]
    assert beads.centers.shape == (n_surf * 8, 3) and beads.radius == pytest.approx(D / 2)
    depth = 40 * D
    z = beads.centers[:, 2].reshape(n_surf, 8)
    assert np.all(np.abs(z) < depth / 2 - D / 2)
    row_mean = z.mean(axis=0)
    assert np.allclose(row_mean, -depth / 2 + (np.arange(8) + 0.5) * depth / 8, atol=0.1 * depth / 8)
    assert z.std(axis=0).min() > 0.05 * depth / 8              # jittered, not a grid
    xy = beads.centers[:, :2].reshape(n_surf, 8, 2) - pos[label == 1][:, None, :]
    assert np.abs(xy).max() <= 0.1 * D + 1e-12
    sc3 = build_scene(snap, layers=("beads",), bead_rows=3, fragment_params=FragmentParams(rows=0),
                      bead_params=every)
    assert sc3.spheres[0].centers.shape == (n_surf * 3, 3) and sc3.layer_names() == ["beads"]
    slab = sc.meshes[1]
    assert np.ptp(slab.points[:, 2]) == pytest.approx(40 * D)
    assert slab.material.ior == pytest.approx(1.33)


def test_fragments_are_drawn_as_short_pieces_across_the_slab():
    """The 2 x 3 drops of the breaking jet are fragments: each is extruded in 4
    pieces (one per row) no longer than 0.65 of the row spacing that never
    touch, its beads lie inside its pieces, and the sheet (the largest body)
    still spans the whole depth; with rows = 0 every body spans it (the paper).
    The pieces are flat-ended and not moved in the plane here (the shifts,
    turns and rounded ends are checked in tests/test_broken_water.py)."""
    from mistviz.build import build_scene
    from mistviz.geometry.fragments import FragmentParams, inside, piece_spans, split_fragments

    pos, label = breaking_jet()
    water = label < 2
    bodies = fluid_outline(pos[water], D)
    whole, frags = split_fragments(bodies, D, FragmentParams())
    assert len(whole) == 1 and len(frags) == 4
    assert [len(inside(b, pos[water])) for b in frags] == [6, 6, 6, 6]
    assert split_fragments(bodies, D, FragmentParams(max_area=5.0))[1] == []   # drops of about 8 d^2
    assert split_fragments(bodies, D, FragmentParams(rows=0))[1] == []
    snap = snapshot(pos, label)
    plain = FragmentParams(shift=0.0, scale=0.0, turn=0.0, end_scale=1.0)
    sc = build_scene(snap, layers=("slab", "beads"), fragment_params=plain)
    depth, dz = 40 * D, 10 * D
    slab, beads = sc.meshes[0], sc.spheres[0]
    sheet = slab.points[:, 0] < 40 * D
    assert np.ptp(slab.points[sheet, 2]) == pytest.approx(depth)
    for b in frags:
        m = inside(b, pos[water])
        x0 = pos[water][m, 0].min()
        spans = piece_spans(int(snap["id"][water][m].min()), body_area(b), D, depth, FragmentParams())
        sel = (slab.points[:, 0] > x0 - D) & (slab.points[:, 0] < x0 + 2 * D)
        z = np.unique(np.round(slab.points[sel, 2], 12))
        ends = np.sort(np.concatenate([spans[:, 0] - spans[:, 1] / 2, spans[:, 0] + spans[:, 1] / 2]))
        assert len(z) == 8 and np.allclose(z, ends, atol=1e-12)   # 4 pieces, two caps each
        assert np.all(np.diff(ends) > 0)                          # in order, never touching
        assert np.all((spans[:, 1] >= D) & (spans[:, 1] <= 0.65 * dz + 1e-15))
        bz = beads.centers[(beads.centers[:, 0] > x0 - D) & (beads.centers[:, 0] < x0 + 2 * D), 2]
        assert len(bz) and (np.abs(bz[:, None] - spans[None, :, 0]) <= spans[None, :, 1] / 2).any(axis=1).all()
    # the paper's extrusion: every body over the whole depth, and more water drawn
    full = build_scene(snap, layers=("slab",), fragment_params=FragmentParams(rows=0)).meshes[0]
    assert np.ptp(full.points[full.points[:, 0] > 42 * D, 2]) == pytest.approx(depth)
    assert signed_volume(slab.points, slab.faces) < signed_volume(full.points, full.faces)


def test_same_seed_same_scene_other_seed_other_jitter():
    from mistviz.build import build_scene

    snap = jet_with_mist()
    mist = synthetic_mist()
    a = build_scene(snap, mist=mist, seed=3, layers=SLAB_LAYERS)
    b = build_scene(snap, mist=mist, seed=3, layers=SLAB_LAYERS)
    c = build_scene(snap, mist=mist, seed=4, layers=SLAB_LAYERS)
    for la, lb in zip(a.meshes, b.meshes):
        assert np.array_equal(la.points, lb.points) and np.array_equal(la.faces, lb.faces)
        assert np.array_equal(la.normals, lb.normals)
    assert np.array_equal(a.spheres[0].centers, b.spheres[0].centers)
    va, vb = a.volumes[0], b.volumes[0]
    assert np.array_equal(va.density, vb.density) and np.array_equal(va.points, vb.points)
    assert a.camera == b.camera and a.bounds == b.bounds
    assert not np.allclose(a.spheres[0].centers, c.spheres[0].centers)
    assert not np.array_equal(va.points, c.volumes[0].points)


def test_a_particles_beads_and_mist_do_not_depend_on_the_frame():
    """The same particle in another frame (other particles, other order) keeps
    its bead jitter and its mist cloud relative to its position."""
    from mistviz.build import build_scene
    from mistviz.geometry.beads import BeadParams

    s1 = jet_with_mist()
    N = len(s1["pos"])
    rng = np.random.default_rng(0)
    perm = rng.permutation(N)
    s2 = {k: (v[perm] if isinstance(v, np.ndarray) and v.shape[:1] == (N,) else v) for k, v in s1.items()}
    s2["pos"] = s2["pos"] + [0.01, -0.02]                       # everything moved
    s2["t"] = 0.7
    mist = synthetic_mist()
    every = BeadParams(rule="all")                              # the same particles carry beads
    a = build_scene(s1, mist=mist, layers=("beads", "mist"), bead_params=every)
    b = build_scene(s2, mist=mist, layers=("beads", "mist"), bead_params=every)
    ca = rows_sorted(a.spheres[0].centers[:, [2, 0, 1]])       # sorted by z: unique per bead
    cb = rows_sorted((b.spheres[0].centers - [0.01, -0.02, 0])[:, [2, 0, 1]])
    assert np.array_equal(ca[:, 0], cb[:, 0])                   # z jitter exactly the same
    assert np.allclose(ca, cb, rtol=0, atol=1e-12)
    pa = rows_sorted(a.volumes[0].points[:, [2, 0, 1]])         # sort by z: unique per point
    pb = rows_sorted((b.volumes[0].points - [0.01, -0.02, 0])[:, [2, 0, 1]])
    assert np.allclose(pa, pb, rtol=0, atol=1e-12)


def test_mist_grid_holds_every_droplet_and_clouds_sit_on_their_particles():
    from mistviz.build import build_scene
    from mistviz.geometry.mist import load_mist, place_clouds

    snap = jet_with_mist()
    mist = synthetic_mist(N=300, weight=30.0)
    sc = build_scene(snap, mist=mist, layers=("mist",), mist_points=100, mist_rows=4)
    v = sc.volumes[0]
    n_iso = int((snap["label"] == 2).sum())
    # each row: one cloud of N * weight, scaled so that the rows together hold the mist
    # fraction (0.05) of the water of d^2 x depth (40 d): a factor 0.05 * 40 / 4
    represented = n_iso * 4 * 300 * 30.0 * (0.05 * 40 / 4)
    assert v.weights.sum() == pytest.approx(represented, rel=1e-12)
    paper = build_scene(snap, mist=mist, layers=("mist",), mist_points=100, mist_rows=4, mist_fraction=None)
    assert paper.volumes[0].weights.sum() == pytest.approx(n_iso * 4 * 300 * 30.0, rel=1e-12)
    cell = float(np.prod(v.spacing))
    assert float(v.density.sum(dtype=np.float64)) * cell == pytest.approx(represented, rel=1e-6)
    b = v.bounds
    assert np.all(v.points >= [b[0], b[2], b[4]]) and np.all(v.points <= [b[1], b[3], b[5]])
    assert v.points.shape == (n_iso * 4 * 100, 3)
    assert v.extinction == pytest.approx(2 * np.pi * (2e-4) ** 2 / 4)
    # with stored NaN (deposited) particles the grid still holds what is drawn
    m2 = synthetic_mist(nan_some=True)
    v2 = build_scene(snap, mist=m2, layers=("mist",)).volumes[0]
    assert float(v2.density.sum(dtype=np.float64)) * np.prod(v2.spacing) == pytest.approx(v2.weights.sum(), rel=1e-6)
    assert np.isfinite(v2.points).all()
    # every cloud's centre of mass is its particle
    iso = snap["label"] == 2
    pts, w, front = place_clouds(snap["pos"][iso], snap["iso_age"][iso], snap["id"][iso], load_mist(mist),
                                 depth=40 * D, rows=4, points_per_cloud=100, water_pos=snap["pos"][~iso])
    per = pts.reshape(n_iso, 4, 100, 3)
    assert np.allclose(per[..., :2].mean(axis=2), snap["pos"][iso][:, None, :], atol=1e-12)
    assert front.tolist() == [True, True, True, False]


def _pool_clouds(pos, rows=None):
    n = len(pos)
    c = {"id": np.arange(n) + 5000, "age": np.full(n, 0.1), "weight": np.ones(n),
         "birth": np.full((n, 2), np.nan), "pos": np.asarray(pos, float)}
    if rows is not None:
        c["row"] = np.asarray(rows, np.int64)
    return c


def test_a_mist_cloud_under_the_water_is_left_out():
    """Mist is droplets in air: a cloud whose particle lies inside the pool (deep in it, or just
    under its surface) is not drawn, one above the water or in the air beside it is, and the
    layers line counts the ones left out."""
    from mistviz.build import build_scene

    pool = lattice(40, 12)                        # the pool's surface particles at y = 11 d
    label = np.where(np.isclose(pool[:, 1], 11 * D), 1, 0)
    snap = snapshot(pool, label)
    mist = synthetic_mist(N=300, weight=30.0)
    clouds = _pool_clouds([[20 * D, 5 * D], [10 * D, 10 * D], [20 * D, 16 * D], [60 * D, 2 * D]])
    sc = build_scene(snap, mist=mist, layers=("mist",), mist_points=50, mist_rows=2, clouds=clouds)
    assert ("mist", "2 of 4 clouds, under the water, left out") in sc.notes
    assert "2 of 4 clouds, under the water, left out" in sc.layer_summary()
    v = sc.volumes[0]
    assert v.points.shape == (2 * 2 * 50, 3)      # two clouds in both rows
    # each row against the water of its own moment: row 1's moment has no pool yet
    rows = _pool_clouds([[20 * D, 5 * D], [20 * D, 5 * D]], rows=[0, 1])
    rows["water"] = [pool, np.zeros((0, 2))]
    sc2 = build_scene(snap, mist=mist, layers=("mist",), mist_points=50, mist_rows=2, clouds=rows)
    assert ("mist", "1 of 2 clouds, under the water, left out") in sc2.notes
    assert sc2.volumes[0].points.shape == (50, 3)


def test_under_water_holds_in_the_reconstructed_water_and_under_the_pools_surface():
    """A place is under water where the colour field of the water particles reaches the surface
    layer's level (a dense body anywhere), or, over the pool, below the top of its water column,
    which also holds where the pool's particles lie sparse; a gap of more than 3 d ends the
    pool's water in a column."""
    from mistviz.geometry.mist import WATER_ISO, _colour_field, pool_surface, under_water

    dense = lattice(30, 10)
    assert _colour_field(np.array([[15 * D, 5 * D]]), dense, D)[0] == pytest.approx(1.0, abs=0.02)
    sparse = lattice(18, 6, d=1.7 * D)            # aerated: a third of the particles per area
    jet = lattice(3, 6, x0=8 * 1.7 * D, y0=5 * 1.7 * D + 5 * D)   # a body over the pool, 5 d up
    water = np.concatenate([sparse, jet])
    top = 5 * 1.7 * D + 0.5 * D
    x = 8 * 1.7 * D + D
    assert pool_surface(np.array([x]), water, D)[0] == pytest.approx(top)
    pts = np.array([[x, 2 * D],                   # in the sparse pool
                    [x, top + 2 * D],             # in the air between the pool and the body
                    [x, top + 7 * D],             # in the body
                    [40 * D, 2 * D]])             # beyond the pool
    assert _colour_field(pts[:1], water, D)[0] < WATER_ISO      # the colour field alone misses it
    assert under_water(pts, water, D, pool_x=(0.0, 30 * D)).tolist() == [True, False, True, False]
    assert under_water(pts, water, D).tolist() == [False, False, True, False]


def _spread(points):
    return float(np.sqrt(((points - points.mean(axis=0)) ** 2).sum(axis=1).mean()))


def test_mist_cloud_is_compact_at_age_zero_and_grows_with_age_on_its_side():
    from mistviz.geometry.mist import load_mist, place_clouds

    snap = jet_with_mist(ages=(0.0, 0.05, 0.15, 0.3, 0.4, 2.0))
    iso = snap["label"] == 2
    n_iso = int(iso.sum())
    pts, _, front = place_clouds(snap["pos"][iso], snap["iso_age"][iso], snap["id"][iso],
                                 load_mist(synthetic_mist()), depth=40 * D, rows=1, points_per_cloud=300,
                                 water_pos=snap["pos"][~iso])
    clouds = pts.reshape(n_iso, 300, 3)
    spread = [_spread(c) for c in clouds]
    assert spread[0] < 0.1 * D                                   # age 0: compact
    assert all(b > 1.1 * a for a, b in zip(spread[:4], spread[1:5]))   # grows with age
    # interpolation: spread of the sqrt(age) clouds is linear between stored ages
    s04 = spread[4]
    assert spread[1] == pytest.approx(s04 * 0.5 * np.sqrt(0.1 / 0.4), rel=1e-6)
    assert spread[5] == pytest.approx(s04, rel=1e-9)              # clamped at the last age
    # front clouds lie along the jet, the back cloud across it
    for c, f in zip(clouds[1:], front[1:]):
        w, vec = np.linalg.eigh(np.cov((c[:, :2] - c[:, :2].mean(0)).T))
        main = vec[:, -1]
        assert abs(main @ (T_JET if f else N_UP)) > 0.95
    assert front.tolist() == [True] * 6 + [False]


def test_without_mist_file_gaussian_fallback_grows_as_sqrt_age():
    from mistviz.build import build_scene

    snap = jet_with_mist(ages=(0.0, 0.1, 0.4))
    with pytest.warns(UserWarning, match="fallback"):
        v = build_scene(snap, layers=("mist",), mist_points=400, mist_rows=4, mist_fallback=True).volumes[0]
    clouds = v.points.reshape(4, 4, 400, 3)
    s = [np.mean([_spread(r) for r in c]) for c in clouds]
    assert s[0] < 1e-12
    assert s[2] / s[1] == pytest.approx(2.0, rel=0.1)            # sqrt(0.4 / 0.1)
    assert s[1] == pytest.approx(np.sqrt(3 * 2 * 5e-4 * 0.1), rel=0.1)
    assert float(v.density.sum(dtype=np.float64)) * np.prod(v.spacing) == pytest.approx(v.weights.sum(), rel=1e-6)


def test_outline_scene_never_opens_the_mist_file(monkeypatch, tmp_path):
    import mistviz.geometry.mist as gm
    from mistviz.build import build_scene

    missing = tmp_path / "no_such_mist.npz"
    snap = jet_with_mist()
    sc = build_scene(snap, layers=("outline", "slab", "beads"), mist=missing)
    assert sc.layer_names() == ["outline", "slab", "beads"] and sc.volumes == ()
    with pytest.raises(UserError, match="does not exist"):
        build_scene(snap, layers=("mist",), mist=missing)       # the mist layer does open it

    def boom(*a, **k):
        raise AssertionError("mist file opened")

    monkeypatch.setattr(gm, "load_mist", boom)
    build_scene(snap, layers=("outline",), mist=missing)
    # no isolated particles: the mist layer is skipped without the mist model
    pos, label = breaking_jet()
    keep = label < 2
    sc = build_scene(snapshot(pos[keep], label[keep]), mist=missing, layers=SLAB_LAYERS)
    assert sc.volumes == () and "mist" not in sc.layer_names()
    with pytest.raises(UserError, match="Unknown layer"):
        build_scene(snap, layers=("outline", "smoke"))


def test_default_camera_frames_the_fluid_and_the_ground_lies_below():
    from mistviz.build import build_scene

    snap = jet_with_mist()
    sc = build_scene(snap, mist=synthetic_mist(), view="all", background="checker")
    cam = sc.camera
    p, f = np.asarray(cam.position), np.asarray(cam.focal_point)
    fwd = (f - p) / np.linalg.norm(f - p)
    right = np.cross(fwd, cam.view_up)
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    assert p[2] > 0 and p[0] > f[0] and p[1] > f[1]             # front, a little to the side, above
    depth = 40 * D
    pts = np.concatenate([np.column_stack([snap["pos"], np.full(len(snap["pos"]), z)])
                          for z in (-depth / 2, depth / 2)] + [sc.volumes[0].points])
    rel = pts - p
    zc = rel @ fwd
    tv = np.tan(np.radians(cam.view_angle / 2))
    assert np.all(np.abs(rel @ up) / zc < tv) and np.all(np.abs(rel @ right) / zc < tv * 4 / 3)
    # and it is not absurdly far: the fluid fills at least a third of the frame height
    assert np.ptp((rel @ up) / zc) > 0.33 * 2 * tv or np.ptp((rel @ right) / zc) > 0.33 * 2 * tv * 4 / 3
    assert sc.background.ground_y < snap["pos"][:, 1].min()
    assert sc.background.checker > 0 and sc.background.backdrop_z < -depth / 2
    assert len(sc.lights) == 2 and sc.lights[0].intensity > sc.lights[1].intensity


def test_geometry_imports_no_opengl(tmp_path):
    code = f"""
import sys, warnings
import numpy as np
sys.path.insert(0, {str(__file__.rsplit('/', 1)[0])!r})
from test_mistviz import jet_with_mist, synthetic_mist
from mistviz import build_scene, export_scene
sc = build_scene(jet_with_mist(), mist=synthetic_mist(), layers=("outline", "slab", "beads", "mist"))
export_scene(sc, {str(tmp_path)!r})
bad = [m for m in sys.modules if 'OpenGL' in m or m.startswith('pyvista.plotting') or 'vtkRendering' in m]
print(len(sc.layer_names()), bad)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-2:] == ["4", "[]"], out.stdout


def test_export_writes_files_that_read_back(tmp_path):
    import pyvista as pv

    from mistviz.build import build_scene
    from mistviz.export import export_scene

    sc = build_scene(jet_with_mist(), mist=synthetic_mist(), layers=SLAB_LAYERS)
    paths = export_scene(sc, tmp_path / "out")
    names = sorted(p.name for p in paths)
    assert names == sorted(["outline.vtp", "outline.ply", "outline.obj", "slab.vtp", "slab.ply", "slab.obj",
                            "beads.vtp", "beads.ply", "beads_points.ply",
                            "mist.vti", "mist_points.vtp", "mist_points.ply"])
    slab = sc.meshes[1]
    for ext in ("vtp", "ply"):
        m = pv.read(tmp_path / "out" / f"slab.{ext}")
        assert m.n_points == len(slab.points) and m.n_cells == len(slab.faces)
        assert m.volume == pytest.approx(signed_volume(slab.points, slab.faces), rel=1e-5)
    img = pv.read(tmp_path / "out" / "mist.vti")
    v = sc.volumes[0]
    assert tuple(img.dimensions) == v.shape
    dens = np.asarray(img.point_data["density"]).reshape(v.shape, order="F")
    assert np.array_equal(dens, v.density)
    assert np.allclose(img.origin, v.origin)
    assert not list((tmp_path / "out").glob(".*tmp*"))          # no temporary files left


def test_scene_for_run_finds_frames_and_mist(tmp_path):
    from mistviz.build import scene_for_run
    from sim.io import write_snapshot
    from sim.state import ParticleState

    pos, label = breaking_jet()
    for i in range(3):
        st = ParticleState(pos=pos + [i * D, 0], vel=np.zeros_like(pos), kind=np.zeros(len(pos)), d=D,
                           label=label, t=0.1 * i)
        write_snapshot(tmp_path / f"frame_{i:05d}.npz", st)
    with pytest.warns(UserWarning, match="fallback"):
        sc = scene_for_run(tmp_path)
    assert sc.t == pytest.approx(0.2)
    assert scene_for_run(tmp_path, frame=0, layers=("outline",)).t == 0.0
    np.savez(tmp_path / "mist.npz", **synthetic_mist())
    with warnings.catch_warnings():
        warnings.simplefilter("error")                           # the mist file is found: no fallback
        sc = scene_for_run(tmp_path, frame=1, layers=("mist",))
    assert sc.t == pytest.approx(0.1)
    # 3 isolated particles, one cloud of N * weight in each row whose delay reaches back
    # no more than half a frame before the first frame (stream_clouds): 3 of the 9 rows
    from mistviz.geometry.mist import row_delays

    n_rows = int(np.count_nonzero(row_delays(9, 0.5) <= 0.1 + 0.05))
    assert n_rows == 3
    assert sc.volumes[0].weights.sum() == pytest.approx(3 * n_rows * 300 * 30.0 * (0.05 * 40 / 9))
    sc4 = scene_for_run(tmp_path, frame=1, layers=("mist",), mist_rows=4, mist_delay=0.0, mist_fraction=None)
    assert sc4.volumes[0].weights.sum() == pytest.approx(3 * 4 * 300 * 30.0)    # the paper's copies
    with pytest.raises(UserError, match="out of range"):
        scene_for_run(tmp_path, frame=7)
    with pytest.raises(UserError, match="no frames"):
        scene_for_run(tmp_path / "mist_only" if (tmp_path / "mist_only").mkdir() is None else tmp_path)


def test_mist_file_of_the_mist_model_reads_and_rotates_as_its_jet_frame(tmp_path):
    """Integration with ``sim.mist.io`` (skipped without it): a file written by
    ``write_mist`` builds, and the in-plane offsets of a cloud are the mist
    model's own ``jet_to_plane`` of the centred cloud, to 1e-12 m."""
    mio = pytest.importorskip("sim.mist.io")
    from mistviz.geometry.mist import load_mist, place_clouds

    m = synthetic_mist(N=50)
    clouds = mio.MistClouds(ages=m["ages"], front=m["front"], back=m["back"], front_vel=m["front_vel"],
                            back_vel=m["back_vel"], d_m=m["d_m"], U_s=m["U_s"], theta=m["theta"],
                            x_fws=m["x_fws"], delta=m["delta"], u_star=m["u_star"], weight=m["weight"],
                            seed=1, turbulence="ou")
    path = mio.write_mist(tmp_path / "mist.npz", clouds)
    md = load_mist(path)
    snap = jet_with_mist(ages=(0.2, 0.2, 0.2))
    iso = snap["label"] == 2
    pts, _, front = place_clouds(snap["pos"][iso], snap["iso_age"][iso], snap["id"][iso], md, depth=40 * D,
                                 rows=1, points_per_cloud=50, water_pos=snap["pos"][~iso])
    pts = pts.reshape(-1, 50, 3)
    for c, p, f in zip(pts, snap["pos"][iso], front):
        side = "front" if f else "back"
        raw = md[side][2]                                        # stored age 0.2
        want = mio.jet_to_plane(raw - raw.mean(axis=0), m["theta"], side)[:, :2] + p
        assert np.allclose(rows_sorted(c[:, :2]), rows_sorted(want), rtol=0, atol=1e-12)
    assert front.tolist() == [True, True, True, False]
