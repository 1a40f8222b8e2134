"""The reconstructed water surface (``surface`` layer, :mod:`mistviz.geometry.surface`):
smooth where the paper's extruded slab is crumpled, different across the span
where the slab repeats one section, closed, with outward normals, and the
measures themselves on shapes whose answers are known."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from mistviz.build import build_scene, look
from mistviz.geometry import surface as S
from mistviz.geometry.slab import mesh_topology, signed_volume

D = 0.01          # particle diameter (m) of the small case
DEPTH = 40 * D


def small_nappe(seed: int = 3) -> dict:
    """A small falling sheet (4 particles thick, 50 high, jittered by 0.08 d as a run's
    particles are) with eight fragments of 3 to 12 particles below it; velocities of
    a free fall from 5 cm above its top."""
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(4), np.arange(50), indexing="ij")
    sheet = np.column_stack([i.ravel() * D, -j.ravel() * D])
    frags = []
    for k in range(8):
        n = 3 + (k * 5) % 10
        c = np.array([0.015 + 0.02 * (k % 3 - 1), -0.56 - 0.045 * k])
        a = np.arange(n)
        frags.append(c + D * np.column_stack([a % 3, a // 3]))
    pos = np.concatenate([sheet, *frags]) + 0.08 * D * rng.standard_normal((len(sheet) + sum(map(len, frags)), 2))
    fall = 0.05 - pos[:, 1]
    vel = np.column_stack([np.full(len(pos), 0.3), -np.sqrt(2 * 9.81 * fall)])
    return {"pos": pos, "vel": vel, "d": D, "t": 1.0}


@pytest.fixture(scope="module")
def scenes():
    snap = small_nappe()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = {"surface": build_scene(snap, layers=("surface",)),
               "paper": build_scene(snap, **{**look("paper"), "layers": ("slab",)}),
               "glassy": build_scene(snap, **{**look("glassy"), "layers": ("slab",)})}
    return {k: v.meshes[0] for k, v in out.items()}


MID = (-DEPTH / 4, DEPTH / 4)


def test_the_surface_is_smooth_where_the_slab_is_crumpled(scenes):
    """In the middle half of the span at most 1.5 % of the surface's edges bend by
    more than 30 degrees; the paper's slab of the same particles bends many more
    (its outline's particle-scale notches run across the whole span)."""
    surf = S.bent_edge_fraction(scenes["surface"].points, scenes["surface"].faces, z_range=MID)
    paper = S.bent_edge_fraction(scenes["paper"].points, scenes["paper"].faces, z_range=MID)
    assert surf <= 0.015, surf
    assert paper > 0.015 and paper > 3 * surf, (paper, surf)


def test_the_surface_differs_across_the_span(scenes):
    """Sections a half span apart differ by at least 2 cm somewhere (the drops of the
    fragments lie at places of their own across the span); the slab's are one curve."""
    gap = S.section_gap(scenes["surface"].points, scenes["surface"].faces, *MID)
    for name in ("paper", "glassy"):
        m = scenes[name]
        assert S.section_gap(m.points, m.faces, *MID) < 0.005, name
    assert gap >= 0.02, gap


def test_the_surface_is_closed_with_outward_normals(scenes):
    m = scenes["surface"]
    topo = mesh_topology(m.points, m.faces)
    assert topo["boundary"] == 0 and topo["nonmanifold"] == 0, topo
    assert signed_volume(m.points, m.faces) > 0
    fn = S.face_normals(m.points, m.faces)
    vn = m.normals[m.faces].mean(axis=1)
    assert np.mean(np.einsum("ij,ij->i", fn, vn) > 0) > 0.99
    np.testing.assert_allclose(np.linalg.norm(m.normals, axis=1), 1.0, atol=1e-6)


def test_the_disturbance_has_its_stated_statistics():
    """Unit variance, and the covariance across the span exp(-dz^2 / (2 l_z^2)):
    at dz = l_z about 0.61, far beyond it about 0."""
    prm = S.SurfaceParams(modes=400)
    rng = np.random.default_rng(0)
    p = rng.uniform(-5, 5, (4000, 3))
    lz = prm.span_corr * D
    eta = np.concatenate([S.disturbance(p * 10 * D, D, prm, seed=s) for s in range(6)])
    assert abs(eta.var() - 1.0) < 0.1
    for dz, want in ((lz, np.exp(-0.5)), (4 * lz, 0.0)):
        a = np.concatenate([S.disturbance(p * 10 * D, D, prm, seed=s) for s in range(6)])
        b = np.concatenate([S.disturbance(p * 10 * D + [0, 0, dz], D, prm, seed=s) for s in range(6)])
        assert abs(np.mean(a * b) - want) < 0.12, (dz, np.mean(a * b))


def test_the_measures_on_known_shapes():
    """A cube's edges bend by 90 degrees (its diagonals by none); two sections of a
    box are the same; of a box sheared across the span they lie apart by the shear."""
    import pyvista as pv

    box = pv.Box(bounds=(0, 1, 0, 1, -1, 1), level=3).triangulate()
    pts, faces = np.asarray(box.points), box.faces.reshape(-1, 4)[:, 1:]
    frac = S.bent_edge_fraction(pts, faces)
    assert 0.0 < frac < 0.25
    assert S.section_gap(pts, faces, -0.5, 0.5) < 1e-9
    sheared = pts.copy()
    sheared[:, 0] += 0.1 * sheared[:, 2]
    assert S.section_gap(sheared, faces, -0.5, 0.5) == pytest.approx(0.1, rel=1e-6)


def test_fragments_become_drops_across_the_span():
    """A lone fragment of 9 particles (a ligament of D = 3.4 d in 2D) becomes a row of
    separate drops about 4.51 D = 15 d apart across the span of 40 d, keyed by its
    particles' ids (the same drops for the same ids)."""
    pos = D * np.column_stack([np.arange(9) % 3, np.arange(9) // 3]).astype(float)
    pc = np.zeros(9, dtype=np.int64)
    a = S.fragment_drops(pos, pc, np.array([7]), D, DEPTH)
    b = S.fragment_drops(pos, pc, np.array([7]), D, DEPTH)
    np.testing.assert_array_equal(a, b)
    z = np.unique(np.round(a[:, 2] / D, 6))
    gaps = np.diff(z)
    assert (gaps > 1.5).sum() >= 1                     # two or three drops across 40 d
    assert np.all(np.abs(a[:, 2]) < DEPTH / 2 + 3 * D)


# ---------------------------------------------------------------- white water and the mist's fallback

def test_void_fraction_grows_as_the_water_falls():
    """Ervine and Falvey's mixing layer: none while it is thinner than a bubble (slow
    water, the crest), then growing with the velocity head; the broken jet's own;
    bulk water none."""
    from mistviz.geometry import whitewater as W

    v = np.array([[1.0, 0.0], [0.0, -2.0], [0.0, -3.5], [0.0, -3.5], [0.0, -3.5]])
    surface = np.array([True, True, True, False, False])
    broken = np.array([False, False, False, False, True])
    c = W.void_fraction(v, surface, broken, D, 0.015)
    assert c[0] == 0.0 and c[1] == 0.0 and c[3] == 0.0     # a rough surface, not yet aerated; bulk
    delta = W.SPREAD * 0.015 * 3.5 ** 2 / (2 * 9.81)
    assert c[2] == pytest.approx(0.5 * (delta - W.BUBBLE_D) / D)
    assert c[4] == W.C_BROKEN
    assert W.void_fraction(v, surface, broken, D, 0.05)[2] > c[2]   # more turbulence, more air


def test_the_default_scene_draws_the_white_water(scenes):
    sc = build_scene(small_nappe(), layers=("surface", "whitewater"))
    assert sc.layer_names() == ["surface", "whitewater"]
    v = sc.volumes[0]
    assert v.material.name == "whitewater" and v.extinction > 0 and float(v.density.max()) > 0
    # the white water is where the fragments and the falling faces are, not at the top of the sheet
    z = np.asarray(v.points)
    assert z[:, 1].max() < -0.2


def test_povray_draws_the_white_water_as_a_medium(tmp_path):
    from mistviz.backends.povray import write_scene

    sc = build_scene(small_nappe(), layers=("surface", "whitewater"))
    write_scene(sc, tmp_path, width=32, height=24)
    text = (tmp_path / "scene.pov").read_text()
    assert 'density_file df3 "whitewater.df3"' in text and "// layer whitewater" in text
    assert (tmp_path / "whitewater.df3").is_file()


def test_no_fallback_cloud_unless_asked_for():
    """A geometry scene's run without a mist file drew one large Gaussian white cloud
    over everything; now the mist is left out (with a warning naming the mist
    command) unless the fallback is asked for: the raster image of the jet without a
    mist file is that of its water alone, the fallback's is brighter."""
    from mistviz.backends.raster import render_array
    from test_mistviz import jet_with_mist

    snap = jet_with_mist()
    with pytest.warns(UserWarning, match="mist --out RUN --from-run RUN"):
        sc = build_scene(snap, layers=("slab", "mist"), background="checker")
    assert sc.volumes == () and sc.layer_names() == ["slab"]
    with pytest.warns(UserWarning, match="fallback"):
        fb = build_scene(snap, layers=("slab", "mist"), background="checker", mist_fallback=True)
    assert fb.volumes and fb.volumes[0].name == "mist"
    water = build_scene(snap, layers=("slab",), background="checker")
    img = [render_array(s, 96, 72).astype(float) for s in (water, sc, fb)]
    assert np.abs(img[1] - img[0]).max() <= 2.0
    assert (img[2] - img[0]).mean() > 1.0 and (np.abs(img[2] - img[0]).max(axis=2) > 8).mean() > 0.01


def test_normals_that_are_not_finite_come_from_the_triangles():
    """A vertex whose normal splashsurf gave as NaN or zero gets its triangles' mean normal; one of
    no triangle gets a unit vector: no NaN reaches a renderer's mesh."""
    import numpy as np

    from mistviz.geometry.surface import finite_normals

    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [5, 5, 5]], float)
    faces = np.array([[0, 1, 2], [1, 3, 2]])
    nrm = np.array([[0, 0, 2.0], [np.nan, np.nan, np.nan], [0, 0, 0], [0, 0, 1], [np.nan, 0, 0]])
    out = finite_normals(pts, faces, nrm)
    assert np.isfinite(out).all()
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0)
    np.testing.assert_allclose(out[:4], [[0, 0, 1]] * 4, atol=1e-12)


def test_a_piece_against_a_body_is_the_body_not_drops():
    """A clump 1.7 d off a pool (past the 1.5 d links, inside the kernel's 2 d) is the pool's
    water; one 5 d off is a drop."""
    d = 0.01
    g = np.arange(20) * d
    pool = np.array([(x, y) for x in g for y in g[:6]])
    near = np.array([[0.05, 0.05 + 1.7 * d]])
    far = np.array([[0.10, 0.05 + 5.0 * d]])
    pos = np.concatenate([pool, near, far])
    drops = S.drop_pieces(pos, d)
    assert not drops[len(pool)] and drops[len(pool) + 1]
    assert np.array_equal(S.fragment_mask(pos, d), drops)


def _pool(stir: float, seed: int = 0):
    """A pool 60 x 12 particles at rest, its left half stirred by random velocities of
    ``stir`` m/s a component (smooth over 5 d: resolved eddies, not particle noise)."""
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(60), np.arange(12), indexing="ij")
    pos = np.column_stack([i.ravel() * D, j.ravel() * D])
    k = 2 * np.pi / (10 * D)
    ph = rng.uniform(0, 2 * np.pi, 4)
    u = np.sin(k * pos[:, 0] + ph[0]) * np.cos(k * pos[:, 1] + ph[1]) + np.cos(0.7 * k * pos[:, 0] + ph[2])
    v = np.cos(k * pos[:, 0] + ph[3]) * np.sin(k * pos[:, 1] + ph[1]) + np.sin(0.6 * k * pos[:, 1] + ph[0])
    vel = stir * np.column_stack([u, v]) * (pos[:, :1] < 0.3)
    return pos, vel


def test_churned_water_is_lifted_by_its_eddies_and_calm_water_is_not():
    """Brocchini and Peregrine's q^2 / 2g on a stirred pool, at most the eddies' size; zero
    where the water moves together (a uniform current)."""
    prm = S.SurfaceParams()
    pos, vel = _pool(0.3)
    amp = S.churn_amplitude(pos, vel, D, prm)
    stirred, calm = (pos[:, 0] > 0.06) & (pos[:, 0] < 0.24), pos[:, 0] > 0.42
    mean = S._local_mean(pos, vel, prm.churn_radius * D)
    q2 = ((vel - mean) ** 2).sum(axis=1)
    expect = S._local_mean(pos, q2[:, None], prm.churn_radius * D)[:, 0] / (2 * 9.81)
    assert np.allclose(amp[stirred], np.minimum(expect[stirred], prm.churn_radius * D))
    assert 1e-3 < np.median(amp[stirred]) <= prm.churn_radius * D
    assert amp[calm].max() < 1e-12
    current = S.churn_amplitude(pos, np.tile([1.5, -0.2], (len(pos), 1)), D, prm)
    assert current.max() < 1e-12                      # fast but together: not churned
    assert S.churn_amplitude(pos, vel, D, S.SurfaceParams(churn=0.0)).max() == 0.0
    assert (S.churn_amplitude(pos, 30 * vel, D, prm) <= prm.churn_radius * D + 1e-15).all()


def test_a_churned_pool_differs_across_the_span_and_a_calm_one_does_not():
    """A 2D pool's waves are the same in every section of the span: without the churn they came
    out as parallel glass ridges. The stirred half's surface now moves vertically by up to
    centimetres, varying across the span, the calm half's not at all; the mesh keeps its
    triangles and its normals stay unit vectors."""
    pos, vel = _pool(0.3)
    prm = S.SurfaceParams()
    p, f, n = S.reconstruct(S.sheet_layers(pos, vel, D, DEPTH, prm, seed=1), D, prm)
    q, m = S.churn_surface(p, f, n, pos, vel, D, prm, seed=1)
    dy = q[:, 1] - p[:, 1]
    assert np.allclose(q[:, [0, 2]], p[:, [0, 2]])                 # vertical only
    stirred, calm = (p[:, 0] > 0.06) & (p[:, 0] < 0.24), p[:, 0] > 0.42
    assert np.abs(dy[stirred]).max() > 5e-3
    assert np.abs(dy[calm]).max() == 0.0 and np.allclose(m[calm], n[calm], atol=1e-12)
    top = stirred & (p[:, 1] > 0.1)                                 # the stirred surface, across the span
    assert np.std(dy[top & (p[:, 2] < -0.1)] - dy[top & (p[:, 2] < -0.1)].mean()) > 1e-3
    assert np.allclose(np.linalg.norm(m, axis=1), 1.0)
    assert np.array_equal(S.churn_surface(p, f, n, pos, vel, D, S.SurfaceParams(churn=0.0))[0], p)
