"""The structure layer, the outdoor background and the named cameras.

Image checks (320 x 240, raster; POV-Ray where installed): points inside
the wall polygons, on the structure's front face, are projected with
:func:`mistviz.backends.common.project`; at least 90 % of their pixels must
be concrete-like (grey: channels within 30 levels, warm or neutral, neither
dark nor white). The same points on a scene whose walls were moved by
0.6 m give under 50 % (measured 4-26 %), so the check fails on a structure
drawn in the wrong place (on the points of the side walls: the floor
rests on the apron, which stays concrete under the water); so do the bare walls (no back wall, no apron)
moved by 5 cm to the right and up, more than the walls' 4 cm thickness. The fallback from wall particles (a VTU without a
walls file) must cover every wall particle and match the tank's polygon area
within 3 %.
"""

from __future__ import annotations

import shutil
import warnings

import numpy as np
import pytest

from mistviz.backends.common import project
from mistviz.build import build_scene
from mistviz.camera import load_camera
from mistviz.geometry.structure import StructureParams
from sim import io
from sim.cases.base import assemble, lattice, tank_wall, tank_walls
from sim.errors import UserError
from sim.state import FLUID, ParticleState

D = 0.01
W, H = 320, 240
needs_povray = pytest.mark.skipif(shutil.which("povray") is None, reason="POV-Ray is not installed")


def tank_state(shift=(0.0, 0.0)) -> tuple[ParticleState, io.Wall]:
    """A 30 x 20 d tank of water at rest, its wall particles, and its walls as a Wall."""
    fluid = lattice(0.0, 0.3, 0.0, 0.15, D)
    walls = tank_walls(0.0, 0.3, 0.0, 0.25, D)
    st = assemble(fluid, [walls], D)
    st.label = np.where(st.kind == FLUID, 0, -1).astype(np.int8)
    wall = tank_wall(0.0, 0.3, 0.0, 0.25, 4 * D)
    return st, io.Wall(wall.name, wall.face + shift, wall.solid, wall.thickness, wall.polygon + shift)


def snap(st: ParticleState) -> dict:
    return {k: getattr(st, k) for k in ("pos", "vel", "kind", "label", "id", "iso_age")} | {"d": st.d, "t": 0.0}


def inner_points(poly: np.ndarray, inset: float, n: int = 400) -> np.ndarray:
    """Grid points inside ``poly`` at least ``inset`` from its edges."""
    from mistviz.geometry.kernels import points_in_ring

    lo, hi = poly.min(axis=0), poly.max(axis=0)
    g = np.stack(np.meshgrid(np.linspace(lo[0], hi[0], 60), np.linspace(lo[1], hi[1], 60)), -1).reshape(-1, 2)
    keep = points_in_ring(g, poly)
    for dx, dy in ((inset, 0), (-inset, 0), (0, inset), (0, -inset)):
        keep &= points_in_ring(g + [dx, dy], poly)
    g = g[keep]
    return g[np.linspace(0, len(g) - 1, min(n, len(g))).astype(int)]


def concrete_like(rgb: np.ndarray) -> np.ndarray:
    rgb = rgb.astype(float)
    spread = rgb.max(axis=-1) - rgb.min(axis=-1)
    mean = rgb.mean(axis=-1)
    return (spread <= 30) & (mean >= 50) & (mean <= 235) & (rgb[..., 0] >= rgb[..., 2] - 3)


def concrete_fraction(img: np.ndarray, scene, pts2: np.ndarray) -> float:
    """Share of the 2D points, on the structure's front face, that land on concrete-like pixels."""
    z = (0.5 + 0.2) * 40 * scene.d                 # slab depth 40 d, walls 20 % of it beyond each side
    uv, depth = project(scene.camera, np.column_stack([pts2, np.full(len(pts2), z)]), W, H)
    ok = (depth > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
    assert ok.mean() > 0.95, "the walls are outside the frame"
    c, r = uv[ok].astype(int).T
    return float(concrete_like(img[r, c]).mean())


def _render(scene, backend="raster"):
    if backend == "raster":
        from mistviz.backends import raster

        return raster.render_array(scene, W, H, "draft")
    import tempfile
    from pathlib import Path

    from mistviz.backends import povray
    from mistviz.backends.common import read_png

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "s.png"
        povray.render(scene, out, width=W, height=H, quality="draft")
        return read_png(out)


def tank_scene(wall: io.Wall, st: ParticleState, **kw):
    walls = {"walls": [wall], "ground_y": float(wall.polygon[:, 1].min())}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build_scene(snap(st), layers=("structure", "slab"), walls=walls, view="all",
                           aspect=W / H, **kw)


@pytest.mark.parametrize("backend", ["raster", pytest.param("povray", marks=needs_povray)])
def test_structure_is_drawn_where_the_walls_are(backend):
    st, wall = tank_state()
    scene = tank_scene(wall, st)
    assert scene.layer_names()[0] == "structure" and scene.meshes[0].material.name == "concrete"
    pts = inner_points(wall.polygon, 0.6 * D)
    good = concrete_fraction(_render(scene, backend), scene, pts)
    assert good >= 0.9, f"{backend}: only {good:.0%} of the wall points are concrete-coloured"
    pts = pts[pts[:, 1] > D]           # the side walls: the floor rests on the apron, concrete anyway
    # the same check on a scene whose walls were moved fails: by 0.6 m to the right (the back
    # wall and the apron go with them), and by 5 cm right and up, a wall's thickness, on the
    # bare walls
    _, moved = tank_state(shift=(0.6, 0.0))
    bad = concrete_fraction(_render(tank_scene(moved, st, camera=scene.camera), backend), scene, pts)
    assert bad < 0.5, f"{backend}: the check does not see walls moved by 0.6 m ({bad:.0%})"
    bare = StructureParams(back_wall=False, apron=False)
    scene = tank_scene(wall, st, structure_params=bare)
    good = concrete_fraction(_render(scene, backend), scene, pts)
    _, moved = tank_state(shift=(0.05, 0.05))
    bad = concrete_fraction(_render(tank_scene(moved, st, camera=scene.camera, structure_params=bare),
                                    backend), scene, pts)
    assert good >= 0.9 and bad < 0.5, f"{backend}: bare walls {good:.0%}, moved by 5 cm {bad:.0%}"


def test_structure_reaches_beyond_the_slab_and_closes_behind_it():
    st, wall = tank_state()
    scene = tank_scene(wall, st)
    p = scene.meshes[0].points
    depth = 40 * D
    slab = [m for m in scene.meshes if m.name == "slab"][0]
    assert np.abs(slab.points[:, 2]).max() == pytest.approx(depth / 2)
    # walls: 20 % of the depth beyond the slab on each side; apron: 2.2 depths across
    zs = np.unique(np.round(p[:, 2], 9))
    assert zs.max() == pytest.approx(1.1 * depth) and zs.min() == pytest.approx(-1.1 * depth)
    assert np.any(np.isclose(zs, 0.7 * depth)) and np.any(np.isclose(zs, -0.7 * depth))
    assert np.any(np.isclose(zs, -depth / 2 - D / 2))          # the back wall's front face
    # the apron's top lies d/2 above the ground, which is the tank's underside
    assert scene.background.ground_y == pytest.approx(-4 * D)
    assert p[:, 1].max() == pytest.approx(0.25)
    assert scene.background.ground_style == "grass" and scene.background.backdrop_z is None


def test_moving_wall_follows_the_snapshot_time(tmp_path):
    from mistviz.build import scene_for_run
    from sim.cases import get_case

    mod = get_case("falling_water")
    cfg = mod.Config(d=0.02, tank_depth=0.4, t_end=1.0)
    setup = mod.build(cfg)
    st = setup.state
    st.t = 2.0
    io.write_snapshot(tmp_path / io.frame_name(0), st)
    io.write_walls(tmp_path, setup.walls, outflow_y=setup.domain[2])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene = scene_for_run(tmp_path, layers=("structure",))
    piston = {w.name: w for w in setup.walls}["piston"]
    top = piston.face[0, 1] + 2.0 * piston.velocity[1]
    p = scene.meshes[0].points
    x0, x1 = piston.face[:, 0].min(), piston.face[:, 0].max()
    inside = (p[:, 0] > x0 - 1e-9) & (p[:, 0] < x1 + 1e-9)
    ys = np.unique(np.round(p[inside, 1], 9))
    assert np.any(np.isclose(ys, top)) and not np.any(np.isclose(ys, piston.face[0, 1]))
    assert scene.background.ground_y == 0.0                      # the outflow level


def test_a_rising_wall_is_drawn_down_to_the_ground():
    """The piston's body reaches the ground (no hollow under the tank); the fixed walls keep their polygons;
    without the rule (the bare moved polygon) the piston's body ends its thickness under its face."""
    from mistviz.geometry.structure import wall_bodies
    from sim.cases import get_case

    mod = get_case("falling_water")
    setup = mod.build(mod.Config(d=0.02, tank_depth=0.4, t_end=1.0))
    walls = {"ground_y": 0.0, "walls": setup.walls}
    bodies = wall_bodies(walls, 0.5)
    by_name = dict(zip([w.name for w in setup.walls], bodies))
    piston = {w.name: w for w in setup.walls}["piston"]
    assert by_name["piston"][0][:, 1].min() == 0.0
    assert by_name["piston"][0][:, 1].max() == pytest.approx(piston.face[0, 1] + 0.5 * piston.velocity[1])
    assert piston.at(0.5).polygon[:, 1].min() > 0.05             # what the bare polygon would leave open
    for w in setup.walls:
        if w.name != "piston":
            np.testing.assert_array_equal(by_name[w.name][0], w.polygon)


@pytest.mark.parametrize("backend", ["raster", pytest.param("povray", marks=needs_povray)])
def test_vtu_without_walls_file_falls_back_to_the_wall_particles(tmp_path, backend):
    from mistviz.build import build_scene
    from mistviz.geometry.outline import body_area
    from mistviz.geometry.structure import particle_bodies

    st, wall = tank_state()
    io.write_vtu(tmp_path / "tank.vtu", st)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene = build_scene(tmp_path / "tank.vtu", layers=("structure", "slab"), view="all", aspect=W / H)
    bodies = particle_bodies(st.pos, st.kind, D)
    assert len(bodies) == 1
    assert body_area(bodies[0]) == pytest.approx(abs(io._ring_area(wall.polygon)), rel=0.03)
    from mistviz.geometry.kernels import points_in_ring

    assert points_in_ring(st.pos[st.kind != FLUID], bodies[0][0]).all()
    assert not points_in_ring(st.pos[st.kind == FLUID], bodies[0][0]).any()
    assert scene.meshes[0].name == "structure"
    good = concrete_fraction(_render(scene, backend), scene, inner_points(wall.polygon, 0.8 * D))
    assert good >= 0.9


def test_checker_background_stays_for_refraction_tests():
    st, wall = tank_state()
    sc = tank_scene(wall, st, background="checker")
    assert sc.background.ground_style == "checker" and sc.background.checker == pytest.approx(10 * D)
    assert sc.background.backdrop_z < -0.2
    with pytest.raises(UserError, match="Unknown background"):
        tank_scene(wall, st, background="fog")


# ---------------------------------------------------------------- cameras
def falling_scene(view: str):
    """The falling-water walls at d = 2 cm, the tank at rest and a fast nappe off the crest."""
    from sim.cases import get_case

    mod = get_case("falling_water")
    cfg = mod.Config(d=0.02, tank_depth=0.4, t_end=1.0)
    setup = mod.build(cfg)
    st = setup.state
    x_end = setup.info["x_crest_edge"]
    s = np.linspace(0.0, 0.32, 17)                       # free fall from the crest at 1 m/s
    nappe = np.column_stack([x_end + 0.02 + 1.0 * s, 0.6 - 0.5 * 9.81 * s ** 2])
    nappe = nappe[nappe[:, 1] > 0.02]
    pos = np.vstack([st.pos, nappe])
    vel = np.vstack([st.vel * 0 + [0.0, 0.1] * (st.kind == FLUID)[:, None],
                     np.column_stack([np.ones(len(nappe)), -9.81 * s[:len(nappe)]])])
    kind = np.r_[st.kind, np.zeros(len(nappe), np.int8)]
    data = {"pos": pos, "vel": vel, "kind": kind, "d": 0.02, "t": 0.0}
    walls = {"walls": setup.walls, "ground_y": 0.0}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = build_scene(data, layers=("structure",), walls=walls, view=view, aspect=16 / 9)
    return sc, nappe, setup


def test_jet_view_frames_the_nappe_from_the_crest_to_the_ground():
    jet, nappe, setup = falling_scene("jet")
    allv, _, _ = falling_scene("all")
    pool, _, _ = falling_scene("pool")
    assert pool.camera == allv.camera                     # no plunge pool: pool is the all view
    w, h = 1600, 900
    apex = (0.0, setup.info["apex_y"], 0.0)
    landing = (nappe[-1, 0], 0.0, 0.0)
    uv, _ = project(jet.camera, np.array([apex, landing, *np.column_stack([nappe, np.zeros(len(nappe))])]), w, h)
    assert np.all((uv >= 0) & (uv < [w, h]))
    # the nappe fills more than half the frame height in the jet view (measured 58 %), less in all
    span_jet = np.ptp(uv[:, 1]) / h
    uv_all, _ = project(allv.camera, np.column_stack([nappe, np.zeros(len(nappe))]), w, h)
    assert span_jet > 0.5 and np.ptp(uv_all[:, 1]) / h < 0.8 * span_jet
    # the upstream end of the tank may leave the frame in the jet view, never in the all view
    left = np.array([[setup.info["x_upstream_face"] - setup.info["tank_length"], 0.7, 0.0]])
    assert project(allv.camera, left, w, h)[0][0, 0] >= 0
    assert project(jet.camera, left, w, h)[0][0, 0] < project(allv.camera, left, w, h)[0][0, 0]
    with pytest.raises(UserError, match="Unknown view"):
        falling_scene("side")


@pytest.mark.parametrize("text, match", [
    ("position = [1, 2, 3]\n", "no 'focal_point'"),
    ("position = [1, 2]\nfocal_point = [0, 0, 0]\n", "'position' must be three finite numbers"),
    ("position = [1, 2, 3]\nfocal_point = [0, 0, 0]\nview_angle = 200\n", "'view_angle' must be"),
    ("position = [1, 2, 3]\nfocal_point = [0, 0, 0]\nzoom = 2\n", "unknown key 'zoom'"),
    ("position = [0, 0, 0]\nfocal_point = [0, 0, 0]\n", "position equals its focal point"),
    ("position = [0, 0, 1]\nfocal_point = [0, 0, 0]\nview_up = [0, 0, 1]\n", "view_up is parallel"),
    ("position = [1, 2, 3\n", "not valid TOML"),
    ("position = ['a', 2, 3]\nfocal_point = [0, 0, 0]\n", "'position' must be three"),
])
def test_bad_camera_files_are_one_sentence(tmp_path, text, match, capsys):
    from mistviz.cli import main

    f = tmp_path / "cam.toml"
    f.write_text(text)
    with pytest.raises(UserError, match=match):
        load_camera(f)
    st, _ = tank_state()
    run = tmp_path / "run"
    run.mkdir()
    io.write_snapshot(run / io.frame_name(0), st)
    rc = main(["render", str(run), "--camera", str(f), "--out", str(tmp_path / "a.png")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("error: ") and match.split("'")[0] in err[0]


def test_camera_file_sets_the_numbers(tmp_path):
    f = tmp_path / "cam.toml"
    f.write_text("position = [1.0, 0.5, 2]\nfocal_point = [0.1, 0.2, 0.0]\nview_angle = 40\n")
    cam = load_camera(f)
    assert cam.position == (1.0, 0.5, 2.0) and cam.focal_point == (0.1, 0.2, 0.0)
    assert cam.view_up == (0.0, 1.0, 0.0) and cam.view_angle == 40.0
    st, wall = tank_state()
    sc = tank_scene(wall, st, camera=cam)
    assert sc.camera == cam
    # the focal point lands in the centre of the image
    uv, _ = project(sc.camera, np.array([cam.focal_point]), W, H)
    assert uv[0] == pytest.approx([W / 2, H / 2], abs=1e-9)


# ---------------------------------------------------------------- back wall
def _walls_setup(kind: str):
    """Walls (as bodies), water positions and d of the default weir, its plunge-pool
    variant and the overfall geometry file, at d = 2 cm."""
    from pathlib import Path

    from mistviz.geometry.structure import wall_bodies
    from sim.cases import get_case
    from sim.simulation import resolve_case_config

    if kind == "overfall":
        path = Path(__file__).resolve().parents[1] / "sim" / "scenes" / "overfall_pool.toml"
        mod = get_case("scene")
        cfg = resolve_case_config(mod, None, [f"geometry={path}", "d=0.02"])
    else:
        mod = get_case("falling_water")
        sets = ["d=0.02", "tank_depth=0.4", "t_end=1.0"]
        sets += ["preset=quick_pool", "sill_width=0.08"] if kind == "pool" else []
        cfg = resolve_case_config(mod, None, sets)
    setup = mod.build(cfg)
    st = setup.state
    walls = {"walls": setup.walls}
    return wall_bodies(walls), st.pos[st.kind == FLUID], st.d, setup


def _inside_any(pts, rings):
    from mistviz.geometry.kernels import points_in_ring

    inside = np.zeros(len(pts), bool)
    for r in rings:
        inside |= points_in_ring(pts, r)
    return inside


def _hull(bodies):
    from scipy.spatial import ConvexHull

    xy = np.concatenate([e for e, _ in bodies])
    return xy[ConvexHull(xy).vertices]


def _jet(x0, y0, y_stop, u=1.0, n=40):
    """A free-falling trajectory from (x0, y0) at u m/s down to y_stop."""
    s = np.linspace(0.0, 1.0, 400)
    p = np.column_stack([x0 + u * s, y0 - 0.5 * 9.81 * s ** 2])
    p = p[p[:, 1] > y_stop]
    return p[np.linspace(0, len(p) - 1, min(n, len(p))).astype(int)]


@pytest.mark.parametrize("kind", ["pool", "overfall"])
def test_back_wall_holds_the_pool_but_stands_not_behind_the_falling_jet(kind):
    """The back wall covers the tank's and the pool's water (all of it, with a
    margin) and none of a free-falling jet from the crest's edge at 1 m/s (from
    the ledge at 0.5 m/s) down to 5 d above the pool's water; the convex hull of
    the walls, the old rule, covers a quarter of that jet or more (measured 30 %
    and 32 %: the check fails on it)."""
    from mistviz.geometry.structure import back_wall_rings

    bodies, water, d, setup = _walls_setup(kind)
    rings = back_wall_rings(bodies, d, water)
    assert len(rings) == 2, "one back wall for the tank, one for the pool"
    assert _inside_any(water, rings).mean() > 0.99
    if kind == "pool":
        x_edge, y_edge = setup.info["x_crest_edge"], setup.info["apex_y"]
        pool_top, u = water[water[:, 0] > x_edge + 0.05, 1].max(), 1.0
    else:
        x_edge, y_edge = 0.15, 0.8
        pool_top, u = water[water[:, 0] > 0.15, 1].max(), 0.5
    jet = _jet(x_edge + 0.5 * d, y_edge + d, pool_top + 5 * d, u)
    assert len(jet) >= 10
    covered = _inside_any(jet, rings).mean()
    assert covered == 0.0, f"{kind}: the back wall stands behind {covered:.0%} of the jet"
    old = _inside_any(jet, [_hull(bodies)]).mean()
    assert old >= 0.25, f"{kind}: the convex hull covers only {old:.0%} of the jet"
    # the pool's wall reaches a little above its water, not far above it
    pool_ring = max(rings, key=lambda r: r[:, 0].max())
    over = pool_ring[pool_ring[:, 0] > x_edge + 0.05, 1].max()
    assert pool_top < over <= pool_top + 4 * d


def test_back_wall_of_the_weir_keeps_the_wing_wall_and_covers_the_tank():
    """Without a pool the one basin is the tank: its back wall covers everything the
    convex hull of the walls covered upstream of the crest's downstream face (the
    wing wall from the tank wall's top down towards the crest, the space under the
    tank), and the tank's water; it reaches the tank wall's top."""
    from mistviz.geometry.kernels import points_in_ring
    from mistviz.geometry.structure import back_wall_rings

    bodies, water, d, setup = _walls_setup("weir")
    rings = back_wall_rings(bodies, d, water)
    assert len(rings) == 1
    hull = _hull(bodies)
    lo, hi = hull.min(axis=0), hull.max(axis=0)
    g = np.stack(np.meshgrid(np.linspace(lo[0], hi[0], 120), np.linspace(lo[1], hi[1], 120)), -1).reshape(-1, 2)
    g = g[points_in_ring(g, hull) & (g[:, 0] < setup.info["x_crest_edge"] - d)]
    covered = _inside_any(g, rings) | _inside_any(g, [e for e, _ in bodies])
    assert covered.mean() > 0.99
    assert _inside_any(water, rings).mean() > 0.99
    top_of_walls = max(e[:, 1].max() for e, _ in bodies)
    assert rings[0][:, 1].max() == pytest.approx(top_of_walls)
