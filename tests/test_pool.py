"""The plunge pool of the falling-water case (``pool = "basin"``): geometry, mass, level, splashes.

The coarse run: d = 2 cm (H_d = 4 d), a tank 0.4 m long, a pool 0.45 m long
from the weir's face to the sill, its floor 0.14 m below the outflow level
and the sill 0.14 m high (its crest at y = 0), 2.4 s simulated, laminar
(11 s of CPU; 24-27 s of wall time on the 2 shared cores). Tiers and tolerances:

* Mass: fluid plus removed particles equal the initial count in every row of
  the log (exact), and water left over the sill (more than 100 particles).
* Level: over [1.6, 2.4] s the measured pool level
  (:func:`sim.cases.falling_water.pool_level`) lies within 0.6 h_c of the
  reference level, the sill's crest plus h_c (measured 1.01 h_c above the
  crest). Without the removal beyond the sill the
  pool would rise by q / L_pool = 0.11 m/s, 2.6 h_c in the 1.5 s since the
  nappe landed; with the removal at the old outflow level y = 0 the pool
  would drain down to its floor: both miss.
* Splashes: the breakup point's isolations and the pool's splashes are apart:
  ``n_splash`` of ``breakup.json`` is the count of births in the window
  downstream of the apex and at most 3 d above the pool level (exact), and no
  birth of the jet's events lies in that band.
* Walls: ``walls.json`` holds the pool's floor and sill, the crest's face goes
  down to the floor (the back of the pool); every wall and dummy particle of
  the quick_pool scene lies in a wall polygon and no fluid particle does.
* Mist: each pool splash class's impact speed is the mean surface speed near
  its own births (to 1e-12), and ``cloud_class`` sends every splash birth to
  the pool class of nearest mean x.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
import pytest

from conftest import POOL_SETS
from sim import breakup, io
from sim.cases import falling_water as fw
from sim.errors import UserError
from sim.simulation import resolve_case_config
from sim.state import BULK, DUMMY, FLUID, ISOLATED, SURFACE, WALL

SETS = POOL_SETS


@dataclass
class Finished:
    """What the tests read of the coarse run: its log rows and the notes it printed."""

    log: list
    notes: str


@pytest.fixture(scope="module")
def pool_run():
    """The coarse run, made by the suite's background job (``tests/background.py``:
    ``falling-water run falling_water --set`` :data:`POOL_SETS`, started at collection)."""
    import background

    code, stdout, stderr, folder = background.wait("pool")
    assert code == 0, stdout[-2000:] + stderr[-2000:]
    out = folder / "run"
    return resolve_case_config(fw, None, SETS), out, Finished(log=io.read_log(out), notes=stdout)


def _inside(pts, ring):
    a, b = ring, np.roll(ring, -1, axis=0)
    x, y = pts[:, :1], pts[:, 1:2]
    cond = (a[:, 1] > y) != (b[:, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return (np.count_nonzero(cond & (x < xc), axis=1) % 2) == 1


def test_pool_walls_hold_the_wall_particles_and_the_pool_starts_full_to_the_sill():
    cfg = resolve_case_config(fw, None, ["preset=quick_pool"])
    setup = fw.build(cfg)
    st, info = setup.state, setup.info
    names = [w.name for w in setup.walls]
    assert names == ["crest", "left wall", "piston", "pool floor", "pool sill"]
    crest, floor, sill = setup.walls[0], setup.walls[3], setup.walls[4]
    assert crest.face[-1].tolist() == pytest.approx([info["x_crest_edge"], -0.15])   # the back of the pool
    assert np.allclose(floor.face, [[info["x_crest_edge"], -0.15], [info["pool_sill_x"], -0.15]], atol=1e-12)
    assert np.allclose(sill.face[1:], [[info["pool_sill_x"], 0.0], [info["pool_sill_end"], 0.0]], atol=1e-12)
    inside = np.zeros(st.N, bool)
    for w in setup.walls:
        inside |= _inside(st.pos, w.polygon)
    solid = (st.kind == WALL) | (st.kind == DUMMY)
    assert np.count_nonzero(~inside[solid]) == 0 and np.count_nonzero(inside[st.kind == FLUID]) == 0
    # the pool: 60 columns x 15 rows of water at rest below the sill's crest; removal past the sill
    fl = st.kind == FLUID
    in_pool = fl & (st.pos[:, 0] > info["x_crest_edge"]) & (st.pos[:, 1] < 0.0)
    assert np.count_nonzero(in_pool) == 60 * 15
    assert st.pos[in_pool, 1].max() == pytest.approx(-0.005) and st.pos[in_pool, 1].min() == pytest.approx(-0.145)
    assert setup.domain[1] == pytest.approx(info["pool_sill_end"]) and setup.domain[2] < -0.15
    assert info["pool_level"] == pytest.approx(fw.critical_depth(0.05, 9.81))           # sill crest 0 + h_c
    # off by default, and then nothing of the pool is built
    plain = fw.build(resolve_case_config(fw, None, ["preset=quick"]))
    assert "pool_level" not in plain.info and [w.name for w in plain.walls] == names[:3]
    assert plain.domain[2] == 0.0


@pytest.mark.parametrize("sets,phrase", [
    (["pool_length=0.25"], "too close to where the nappe lands"),
    (["sill_height=0.01"], "sill_height = 0.01 m is under 2 particle diameters"),
    (["sill_width=0.03"], "thinner than the sill's 4 wall layers"),
    (["sill_height=0.7", "pool_depth=0.2"], "would reach the crest's edge"),
])
def test_bad_pool_parameters_are_refused_in_one_sentence(sets, phrase):
    with pytest.raises(UserError) as exc:
        resolve_case_config(fw, None, ["preset=quick_pool", *sets])
    msg = str(exc.value)
    assert phrase in msg and msg.endswith(".") and msg.count(". ") == 0 and "\n" not in msg


def test_landing_point_is_the_free_fall_from_the_crest_edge():
    """The trajectory of :func:`nappe_landing_x` against an explicit integration of the fall."""
    cfg = resolve_case_config(fw, None, ["preset=quick_pool"])
    hd = fw.design_head(cfg)
    xe, drop = hd, float(fw.wes_depth(hd, hd))
    U = math.sqrt((9.81 * 0.05) ** (2 / 3) + 2 * 9.81 * drop)
    a = math.atan(1.85 / 2)                                 # dY/dx at x = H_d
    x, y, vx, vy, dt = xe, 0.6 - drop, U * math.cos(a), -U * math.sin(a), 1e-6
    while y > 0.063:
        x, y, vy = x + vx * dt, y + vy * dt - 0.5 * 9.81 * dt * dt, vy - 9.81 * dt
    assert fw.nappe_landing_x(cfg, 0.063) == pytest.approx(x, abs=1e-5)
    assert 0.28 < x < 0.30


def test_mass_is_exact_and_water_leaves_over_the_sill(pool_run):
    cfg, out, summary = pool_run
    log = summary.log
    n0 = log[0]["n_fluid"]
    assert all(r["n_fluid"] + r["removed"] == n0 for r in log)
    assert log[-1]["removed"] > 100
    # everything removed went over the sill: no fluid particle is left beyond it or under the floor
    last = io.read_snapshot(io.list_frames(out)[-1])
    fl = last["kind"] == FLUID
    assert last["pos"][fl, 0].max() <= fw.geometry(cfg).pool.x_sill_end
    assert last["pos"][fl, 1].min() > fw.geometry(cfg).pool.y_floor


def test_pool_level_settles_near_the_sill_crest_plus_the_critical_depth(pool_run):
    cfg, out, summary = pool_run
    pool = fw.geometry(cfg).pool
    t = np.array([r["t"] for r in summary.log])
    lv = np.array([r["pool_level"] for r in summary.log])
    sel = t >= 1.6
    mean = float(np.nanmean(lv[sel]))
    print(f"coarse pool: level {mean:.4f} m = {(mean - pool.y_sill) / pool.h_c:.2f} h_c above the sill, "
          f"reference {pool.level:.4f} m")
    assert np.isfinite(lv[sel]).all()
    assert abs(mean - pool.level) < 0.6 * pool.h_c
    assert "pool level in" in summary.notes


def test_splash_births_are_counted_apart_from_the_jet(pool_run):
    cfg, out, summary = pool_run
    r = json.loads((out / "breakup.json").read_text())
    assert tuple(r) == breakup.KEYS
    d = cfg.d
    level = fw.geometry(cfg).pool.level
    assert r["pool_level"] == pytest.approx(level)
    frames = breakup._frames(out)
    b = breakup.births_from_frames(frames)
    t0, t1 = r["t_window"]
    info = breakup._run_info(out)
    edges = (info["info_y_outflow"], info["info_x_outflow"])     # the brink of the sill: 3 d left out
    inwin = ((b[:, 0] >= t0) & (b[:, 0] <= t1) & (b[:, 1] > 0.0) & (b[:, 2] > edges[0] + 3 * d)
             & (b[:, 1] < edges[1] - 3 * d))
    band = b[:, 2] <= level + breakup.POOL_BAND_D * d
    assert r["n_splash"] == int(np.count_nonzero(inwin & band)) > 0
    # the jet's events come from the births above the band only
    jet = b[inwin & ~band]
    groups, _ = breakup.events_from_births(jet, d)
    assert r["n_events"] == len(groups) and r["n_births"] == sum(len(g) for g in groups)
    assert all(jet[g, 2].min() > level + breakup.POOL_BAND_D * d for g in groups)
    # the jet's tip and centreline: above the band (the pool joins the nappe and is no part of it)
    assert r["y"] > level + breakup.POOL_BAND_D * d


def test_each_splash_class_takes_its_impact_speed_from_its_own_births(pool_run):
    from sim.mist.io import cloud_class
    from sim.mist.sources import POOL, RADIUS_D, pool_classes, sources_from_run

    cfg, out, summary = pool_run
    smap = sources_from_run(out, n_sources=3)
    pools = [s for s in smap.sources if s.kind == POOL]
    assert len(pools) >= 2 and smap.pool_level == pytest.approx(fw.geometry(cfg).pool.level)
    frames = breakup._frames(out)
    b = breakup.births_from_frames(frames)
    info = breakup._run_info(out)
    b = b[(b[:, 2] > info["info_y_outflow"] + 3 * cfg.d) & (b[:, 1] < info["info_x_outflow"] - 3 * cfg.d)]
    mine = (b[:, 1] > 0.0) & (b[:, 2] <= smap.pool_level + smap.pool_band)
    k = pool_classes(b[mine, 1], 3)
    times = np.array([f["t"] for f in frames])
    speeds = []
    for c, src in enumerate(pools):
        sel = b[mine][k == c]
        assert src.n_births == len(sel) and src.x == pytest.approx(sel[:, 1].mean(), abs=1e-12)
        v = [breakup.surface_velocities([frames[int(np.searchsorted(times, t0 + 1e-9, side="right") - 1)]],
                                        (x, y), RADIUS_D) for t0, x, y in sel[:, :3]]
        v = np.concatenate(v)
        assert src.U_i == pytest.approx(np.hypot(v[:, 0], v[:, 1]).mean(), rel=1e-12)
        speeds.append(src.U_i)
    assert np.ptp(speeds) > 0.05 * max(speeds)           # the classes differ: each its own place
    # the mist file's rule: each splash birth to the pool class of nearest mean x
    kinds = np.array([s.kind for s in smap.sources])
    src = {"source_kind": kinds, "source_x": np.array([s.x for s in smap.sources]),
           "source_lo": np.array([s.lo for s in smap.sources]), "jet_line": smap.jet_line,
           "pool_level": smap.pool_level, "pool_band": smap.pool_band, "apex_x": smap.apex_x}
    got = cloud_class(src, b[mine, 1:3])
    first_pool = int(np.flatnonzero(kinds == POOL)[0])
    assert np.array_equal(got, first_pool + k)


def test_splash_classes_of_two_places_keep_their_own_speeds():
    """Two splash places on a flat pool, fast water (3 m/s) near one and slow (0.5 m/s) near the
    other: two pool classes, each with the speed of its own place (exactly: the surface
    velocities there are uniform)."""
    from sim.mist.sources import JET, POOL, Source, sources_from_frames

    d, level = 0.01, 0.05
    x = np.arange(0.1, 0.7, d)
    pos = np.column_stack([x, np.full_like(x, level - 0.5 * d)])
    vel = np.where((x < 0.4)[:, None], [[3.0, 0.0]], [[0.5, 0.0]])
    births = np.array([[0.25, level + d], [0.27, level + d], [0.55, level + d], [0.57, level + 2 * d]])
    P = np.vstack([pos, pos - [0.0, d], births + [0.0, 0.02]])
    V = np.vstack([vel, vel, np.zeros((4, 2))])
    n = len(x)
    lab = np.r_[np.full(n, SURFACE), np.full(n, BULK), np.full(4, ISOLATED)]
    t0 = np.r_[np.full(2 * n, np.nan), [0.01, 0.01, 0.01, 0.01]]
    ip = np.vstack([np.full((2 * n, 2), np.nan), births])
    frames = [{"t": t, "d": d, "id": np.arange(len(P)), "pos": P, "vel": V, "kind": np.full(len(P), FLUID),
               "label": lab if t > 0 else np.where(lab == ISOLATED, BULK, lab), "iso_t0": t0, "iso_pos": ip}
              for t in (0.0, 0.02, 0.04)]
    fallback = Source(kind=JET, name="jet0", U_s=2.0, theta=60.0, x_fws=0.1)
    smap = sources_from_frames(frames, (0.0, 0.6), n_sources=2, pool_level=level, fallback=fallback)
    pools = [s for s in smap.sources if s.kind == POOL]
    assert [s.n_births for s in pools] == [2, 2]
    assert pools[0].U_i == pytest.approx(3.0, rel=1e-12) and pools[1].U_i == pytest.approx(0.5, rel=1e-12)
    assert pools[0].x == pytest.approx(0.26) and pools[1].x == pytest.approx(0.56)


def test_pool_view_frames_the_basin():
    """``--view pool`` with the pool's walls: the floor's ends, the sill and the water where the nappe
    lands are in the frame and the basin spans more than 35 % of its width (measured 42 %: the
    slab's 0.4 m depth and half the pool's length of the fall above it share the frame), and 1.5
    times what it spans in the ``all`` view (measured 23 %: the tank and the whole fall); without a
    pool the pool view is the all view."""
    import warnings

    from mistviz.backends.common import project
    from mistviz.build import build_scene

    cfg = resolve_case_config(fw, None, ["preset=quick_pool"])
    setup = fw.build(cfg)
    st = setup.state
    data = {"pos": st.pos, "vel": st.vel, "kind": st.kind, "d": st.d, "t": 0.0}
    walls = {"walls": setup.walls, "ground_y": setup.walls[3].polygon[:, 1].min()}
    w, h = 1600, 900
    cams = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for view in ("pool", "all"):
            cams[view] = build_scene(data, layers=("structure",), walls=walls, view=view, aspect=w / h).camera
    pool = fw.geometry(cfg).pool
    pts = np.array([[cfg.crest_end * fw.design_head(cfg), pool.y_floor, 0.0], [pool.x_sill_end, pool.y_sill, 0.0],
                    [pool.x_land, pool.level, 0.0]])
    span = {}
    for view, cam in cams.items():
        uv, _ = project(cam, pts, w, h)
        span[view] = np.ptp(uv[:2, 0]) / w
        if view == "pool":
            assert np.all((uv >= 0) & (uv < [w, h]))
    assert span["pool"] > 0.35 and span["pool"] > 1.5 * span["all"]
    plain = fw.build(resolve_case_config(fw, None, ["preset=quick"]))
    pd = {"pos": plain.state.pos, "vel": plain.state.vel, "kind": plain.state.kind, "d": 0.01, "t": 0.0}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a, b = (build_scene(pd, layers=("structure",), walls={"walls": plain.walls, "ground_y": 0.0}, view=v,
                            aspect=w / h).camera for v in ("pool", "all"))
    assert a == b


def test_mist_from_the_pool_run_has_splash_classes(pool_run, tmp_path, capsys):
    """``falling-water mist --from-run`` on the pool run: mist.npz names jet and pool classes, the
    pool's from ``info_pool_level``, the splash classes in still air with their own impact speeds,
    and the clouds of the splash births map to pool classes."""
    from sim import cli
    from sim.mist import read_mist
    from sim.mist.io import cloud_class

    cfg, out, summary = pool_run
    rc = cli.main(["mist", "--out", str(tmp_path / "m"), "--from-run", str(out), "--set", "n_mist=40",
                   "--set", "t_end=0.04", "--set", "n_ages=5", "--set", "dt=1e-3", "--set", "n_sources=3"])
    assert rc == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.strip().startswith("pool")]
    assert lines and all("impact speed U_i = " in ln and "U_s" not in ln for ln in lines)   # no U_s = 0 for a splash
    r = read_mist(tmp_path / "m" / "mist.npz")
    kind = r.sources["source_kind"].astype(str)
    pool = np.flatnonzero(kind == "pool")
    assert len(pool) >= 2 and "jet" in kind
    assert float(r.sources["pool_level"]) == pytest.approx(fw.geometry(cfg).pool.level)
    assert np.all(r.sources["source_U_s"][pool] == 0.0) and np.all(r.sources["source_U_i"][pool] > 0.0)
    assert len(np.unique(r.sources["source_U_i"][pool])) == len(pool)
    level, band = float(r.sources["pool_level"]), float(r.sources["pool_band"])
    px = r.sources["source_x"][pool]
    pts = np.column_stack([px, np.full(len(px), level)])
    assert np.array_equal(cloud_class(r, pts), pool)                     # a splash place: its own class
    assert kind[cloud_class(r, [[px[0], level + band + 5 * cfg.d]])[0]] == "jet"   # above the band: the jet


def plunging_pool_scene(d: float = 0.01):
    """The quick_pool walls at ``d``, the pool at rest and a nappe in free fall from the crest's edge
    plunging into it; returns the snapshot dict, the walls and the case's setup."""
    cfg = resolve_case_config(fw, None, ["preset=quick_pool", f"d={d}"])
    setup = fw.build(cfg)
    st = setup.state
    x_end = setup.info["x_crest_edge"]
    y_edge = 0.55                                         # just below the crest's edge
    s = np.arange(0.0, 0.4, 0.5 * d / 1.0)               # free fall from the crest at 1 m/s
    nappe = np.column_stack([x_end + d + 1.0 * s, y_edge - 0.5 * 9.81 * s ** 2])
    keep = nappe[:, 1] > setup.info["pool_sill_y"]
    nappe, s = nappe[keep], s[keep]
    fluid = st.kind == FLUID
    vel = np.where(fluid[:, None], 0.0, st.vel)
    pos = np.vstack([st.pos, nappe])
    vel = np.vstack([vel, np.column_stack([np.ones(len(nappe)), -9.81 * s])])
    kind = np.r_[st.kind, np.zeros(len(nappe), np.int8)]
    label = np.r_[st.label, np.full(len(nappe), SURFACE, np.int8)]
    data = {"pos": pos, "vel": vel, "kind": kind, "label": label, "d": d, "t": 0.0}
    walls = {"walls": setup.walls, "ground_y": 0.0}
    return data, walls, setup, nappe


def test_eye_view_stands_on_the_bank_at_eye_height_and_sees_the_sheet():
    """``--view eye``: the camera stands beyond the pool's sill on the bank (x past the sill's end,
    inside the channel's span), a third of the falling water's top above the bank (``EYE_HEIGHT``:
    1.6 m by a 4.8 m weir, the 0.6 m weir at 1:8), below the crest's lip (the lip seen from below),
    and the falling water from the crest's edge to the pool, the weir's face and the pool's water are
    in the frame; its structure has the two side walls across the span's ends."""
    import warnings

    from mistviz.backends.common import project
    from mistviz.build import build_scene
    from mistviz.camera import EYE_HEIGHT, eye_height

    data, walls, setup, nappe = plunging_pool_scene()
    w, h = 1280, 720
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = build_scene(data, layers=("structure",), walls=walls, view="eye", aspect=w / h)
        jet = build_scene(data, layers=("structure",), walls=walls, view="jet", aspect=w / h)
    cam = sc.camera
    from mistviz.geometry.structure import pool_outline

    bank, h_eye = eye_height(data, 0.0, pool_outline(walls))
    water = data["pos"][data["kind"] == FLUID]
    at_face = np.abs(water[:, 0] - setup.info["x_crest_edge"]) <= 2 * data["d"]
    top = water[at_face, 1].max() + 0.5 * data["d"]                         # the nappe leaving the crest
    assert top == pytest.approx(0.555)
    assert bank == 0.0 and h_eye == pytest.approx(EYE_HEIGHT * top, rel=1e-9)
    assert cam.position[1] == pytest.approx(bank + h_eye, rel=1e-9)
    assert 0.18 < cam.position[1] < 0.25 and cam.position[1] < 0.6          # a third of the fall, below the lip
    assert cam.position[0] > setup.info["pool_sill_end"]
    depth = 40 * data["d"]
    assert abs(cam.position[2]) < 0.5 * depth
    pts = np.column_stack([nappe, np.zeros(len(nappe))])
    pts = np.vstack([pts, [[setup.info["x_crest_edge"], 0.3, 0.0],           # the weir's face
                           [0.5 * (setup.info["pool_landing_x"] + setup.info["pool_sill_x"]),
                            setup.info["pool_sill_y"], 0.0]]])               # the pool's water
    uv, z = project(cam, pts, w, h)
    assert np.all((uv >= 0) & (uv < [w, h])) and np.all(z > 0)
    assert np.ptp(uv[:len(nappe), 1]) / h > 0.45                             # the fall fills the frame
    # the side walls: solids across both span ends, none in the jet view
    prisms = {(round(z0, 6), round(z1, 6)) for _, _, z0, z1 in sc.meshes[0].prisms}
    inner = 0.5 * depth - 0.5 * data["d"]
    assert (round(inner, 6), round(0.7 * depth, 6)) in prisms and (round(-0.7 * depth, 6), round(-inner, 6)) in prisms
    assert not any(abs(z1 - inner) < 1e-9 for _, _, _, z1 in jet.meshes[0].prisms)


def test_white_water_where_the_jet_plunges_and_none_far_from_it():
    """The impact's void fraction (``mistviz.geometry.whitewater.impact_void_fraction``, Ihmsen et
    al. 2012's trapped-air and kinetic-energy potentials) on the pool's water: non-zero within a few
    particles of where the nappe meets the pool, zero in the still pool a quarter of its length
    away, zero without a pool; the whitewater layer draws it."""
    import warnings

    from mistviz.build import build_scene
    from mistviz.geometry.structure import pool_outline
    from mistviz.geometry import whitewater as W

    data, walls, setup, nappe = plunging_pool_scene()
    d = data["d"]
    water = data["kind"] == FLUID
    pos, vel = data["pos"][water], data["vel"][water]
    # the pool stirred where the jet lands: the water under the plunge point moves down and out
    x_land = nappe[-1, 0]
    near_land = np.hypot(pos[:, 0] - x_land, pos[:, 1] - setup.info["pool_sill_y"]) < 4 * d
    vel[near_land & (pos[:, 1] < 0)] = [0.5, -1.5]
    c = W.impact_void_fraction(pos, vel, d, pool_outline(walls))
    near = np.hypot(pos[:, 0] - x_land, pos[:, 1] - setup.info["pool_sill_y"]) < 3 * d
    far = (np.abs(pos[:, 0] - x_land) > 0.15) & (pos[:, 1] < 0)
    assert c[near].max() > 0.05 * W.C_IMPACT and np.count_nonzero(c[near] > 1e-3) >= 3
    assert far.sum() > 50 and np.all(c[far] == 0.0)
    assert np.all(c <= W.C_IMPACT + 1e-12)
    assert not np.any(W.impact_void_fraction(pos, vel, d, None))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        stirred = dict(data, vel=data["vel"].copy())
        stirred["vel"][np.flatnonzero(water)] = vel
        sc = build_scene(stirred, layers=("whitewater",), walls=walls)
    assert any(name == "whitewater" and "plunge point" in text for name, text in sc.notes)
    summary = sc.layer_summary()           # both of the layer's notes, the sheet's air and the plunge's
    assert summary.startswith("whitewater (void fraction ") and "; the plunge point's air on " in summary


def test_sill_head_of_a_uniform_approach_flow_is_its_energy_head(tmp_path):
    """Water over the pool floor at uniform speed U with the hydrostatic pressure: every particle's
    total head is the surface's height plus U^2 / (2 g), so the sill's head is that less the crest
    (to the particles' rounding), and the still surface's level is reported beside it."""
    from sim.state import ParticleState
    from sim.config import to_toml

    d, U, g, rho = 0.01, 0.4, 9.81, 998.2
    h_c, x_sill, y_floor, y_top = 0.0634, 0.68, -0.15, 0.095
    xs = np.arange(0.55, 0.70, d) + 0.5 * d
    ys = np.arange(y_floor + 0.5 * d, y_top, d)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    pos = np.column_stack([X.ravel(), Y.ravel()])
    surface = ys[-1] + 0.5 * d
    vel = np.column_stack([np.full(len(pos), U), np.zeros(len(pos))])
    p = rho * g * (surface - pos[:, 1])
    rows = []
    for k in range(3):
        st = ParticleState(pos=pos, vel=vel, kind=np.full(len(pos), FLUID, np.int8),
                           label=np.full(len(pos), BULK, np.int8), id=np.arange(len(pos), dtype=np.int64), d=d,
                           t=0.1 * k, p=p)
        io.write_snapshot(tmp_path / io.frame_name(k), st)
        rows.append({"t": 0.1 * k, "frame": k})
    (tmp_path / "log.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    (tmp_path / "run.toml").write_text(to_toml({"rho": rho, "g": g, "info_pool_sill_x": x_sill,
                                                "info_pool_sill_y": 0.0, "info_pool_h_c": h_c,
                                                "info_pool_floor": y_floor}))
    r = fw.sill_head(tmp_path, (0.0, 0.2))
    assert r["frames"] == 3 and r["head"] == pytest.approx(surface + U * U / (2 * g), abs=1e-9)
    assert r["level_hc"] == pytest.approx(surface / h_c, rel=1e-9)
    with pytest.raises(UserError, match="plunge pool"):
        (tmp_path / "run.toml").write_text(to_toml({"rho": rho, "g": g}))
        fw.sill_head(tmp_path, (0.0, 0.2))
