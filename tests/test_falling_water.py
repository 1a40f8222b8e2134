"""Falling-water scene: crest geometry, wall layers, particle counts, the piston.

Tiers and tolerances
--------------------
* WES construction: the three upstream arcs meet the vertical face at
  ``x = -0.2818 H_d`` (the published tangency point) to 1e-4 H_d, tangent to
  each other (1e-9), and the design head is ``(q / C_d)^(2/3)`` exactly.
* Crest polyline: its deviation from the WES curves (downstream profile and
  upstream arcs), both ways, is below ``d / 10`` at d = 1 cm and 0.5 cm
  (the chord error ``l^2 kappa / 8`` of segments of length d).
* No gaps: every point of the crest face (sampled every d/20) lies within
  ``0.8 d`` of a WALL particle centre (a fluid particle of diameter d cannot
  pass where the wall particles leave no gap of width d; a straight layer at
  d/2 behind the face with spacing d gives 0.707 d, the inner side of the
  small upstream arcs, radius 1.6 d at d = 1 cm, 0.76 d); consecutive
  particles of each layer are between 0.8 d and 1.2 d apart, and no two wall
  or dummy particles are closer than 0.5 d.
* Particle counts at ``preset=paper``: fluid within 2 % of the paper's
  15,183 (26,958 - 11,775); wall + dummy particles equal the wall length times
  4 layers / d within 5 % (the thin-wall layout; the paper's 11,775 implies
  solid blocks, which the kernels cannot see beyond 4 d).
* Piston: ``V L = q`` to round-off, with ``L`` the inner width between the
  wall faces, which equals the number of piston columns times d.
"""

from __future__ import annotations

import numpy as np
import pytest

from sim.cases import falling_water as fw
from sim.polyline import face_layers, inside_polygon, segment_distance
from sim.simulation import resolve_case_config
from sim.state import DUMMY, FLUID, WALL

PAPER_TOTAL, PAPER_WALL = 26958, 11775


def _cfg(*sets):
    return resolve_case_config(fw, None, list(sets))


@pytest.fixture(scope="module")
def paper():
    cfg = _cfg("preset=paper")
    return cfg, fw.build(cfg), fw.geometry(cfg)


@pytest.fixture(scope="module")
def quick():
    cfg = _cfg("preset=quick")
    return cfg, fw.build(cfg), fw.geometry(cfg)


def test_wes_upstream_arcs_and_design_head():
    H = 1.0
    arcs, (x_u, y_u) = fw.wes_upstream_arcs(H)
    assert abs(x_u + 0.2818) < 1e-4
    assert abs(y_u + 0.136) < 1e-3
    # consecutive arcs share the junction point and the tangent (centres collinear with it)
    for k in range(len(arcs) - 1):
        c_a, r_a, _, e_a = arcs[k]
        c_b, r_b, s_b, _ = arcs[k + 1]
        p_a = c_a + r_a * np.array([np.cos(e_a), np.sin(e_a)])
        p_b = c_b + r_b * np.array([np.cos(s_b), np.sin(s_b)])
        assert np.allclose(p_a, p_b, atol=1e-9)
        u_a, u_b = (p_a - c_a) / r_a, (p_b - c_b) / r_b
        assert abs(u_a @ u_b - 1) < 1e-9
    c_last, r_last, _, e_last = arcs[-1]
    assert np.allclose(c_last + r_last * np.array([np.cos(e_last), np.sin(e_last)]), [0, 0], atol=1e-12)
    cfg = _cfg()
    assert fw.design_head(cfg) == pytest.approx((0.05 / 2.22) ** (2 / 3), rel=1e-12)
    assert 0.079 < fw.design_head(cfg) < 0.081


def _dense(poly, step):
    seg = np.hypot(*np.diff(poly, axis=0).T)
    out = [poly[:1]]
    for a, b, L in zip(poly[:-1], poly[1:], seg):
        m = max(1, int(np.ceil(L / step)))
        t = (np.arange(1, m + 1) / m)[:, None]
        out.append(a + t * (b - a))
    return np.concatenate(out)


@pytest.mark.parametrize("d", [0.01, 0.005])
def test_crest_polyline_follows_the_wes_curves(d):
    cfg = _cfg("preset=custom", f"d={d}")
    geo = fw.geometry(cfg)
    H, ya = geo.H_d, geo.y_apex
    # the exact curves, densely
    x = np.linspace(0.0, geo.x_end, 2001)
    curve = [np.column_stack([x, ya - fw.wes_depth(x, H)])]
    arcs, _ = fw.wes_upstream_arcs(H)
    for c, r, a0, a1 in arcs:
        a = np.linspace(a0, a1, 401)
        curve.append(np.column_stack([c[0] + r * np.cos(a), ya + c[1] + r * np.sin(a)]))
    curve = np.concatenate(curve)
    face = geo.face
    crest = face[(face[:, 1] > ya - fw.wes_depth(geo.x_end, H) - 1e-12)
                 & (face[:, 0] >= geo.x_u - 1e-12) & (face[:, 0] <= geo.x_end + 1e-12)]
    pts = _dense(crest, d / 20)
    dev_poly = segment_distance(pts, curve).max()
    dev_curve = segment_distance(curve, crest).max()
    print(f"d = {d}: crest vertices {len(crest)}, max deviation {dev_poly / d:.4f} d / {dev_curve / d:.4f} d")
    assert dev_poly < d / 10 and dev_curve < d / 10
    # the chords are the straight wall segments: no longer than seg_len d
    assert np.hypot(*np.diff(crest, axis=0).T).max() <= cfg.seg_len * d * (1 + 1e-9)


@pytest.mark.parametrize("which", ["quick", "paper"])
def test_wall_layers_leave_no_gap(which, request):
    cfg, setup, geo = request.getfixturevalue(which)
    d = cfg.d
    st = setup.state
    wall = st.pos[st.kind == WALL]
    face = _dense(geo.face, d / 20)
    # only the part of the face that water can touch: above the piston's initial top
    face = face[face[:, 1] > geo.y_piston0]
    from scipy.spatial import cKDTree
    dist, _ = cKDTree(wall).query(face)
    print(f"{which}: largest distance from the crest face to a wall particle {dist.max() / d:.3f} d")
    assert dist.max() < 0.8 * d
    layers = face_layers(geo.face, d, cfg.n_wall + cfg.n_dummy)
    for k, lay in enumerate(layers):
        gaps = np.hypot(*np.diff(lay, axis=0).T)
        assert gaps.max() < 1.2 * d and gaps.min() > 0.8 * d, (k, gaps.min() / d, gaps.max() / d)
        off = segment_distance(lay, geo.face)
        assert np.abs(off - (k + 0.5) * d).max() < 0.05 * d
    solid = st.pos[st.kind != FLUID]
    dd, _ = cKDTree(solid).query(solid, k=2)
    assert dd[:, 1].min() > 0.5 * d
    # fluid starts outside the weir and at least d/2 from its face
    fl = st.pos[st.kind == FLUID]
    assert segment_distance(fl, geo.face).min() >= 0.5 * d * (1 - 1e-6)
    assert not inside_polygon(fl, fw.solid_polygon(geo, d, 4)).any()


def test_paper_particle_counts(paper):
    cfg, setup, geo = paper
    st = setup.state
    n_fluid = int(np.count_nonzero(st.kind == FLUID))
    n_solid = int(np.count_nonzero(st.kind != FLUID))
    paper_fluid = PAPER_TOTAL - PAPER_WALL
    print(f"paper preset: {st.N} particles ({n_fluid} fluid, {n_solid} wall + dummy); paper: "
          f"{PAPER_TOTAL} ({paper_fluid} fluid, {PAPER_WALL} wall)")
    assert abs(n_fluid / paper_fluid - 1) < 0.02
    assert setup.info["n_fluid"] == n_fluid and setup.info["n_total"] == st.N
    d, nl = cfg.d, cfg.n_wall + cfg.n_dummy
    face_len = np.hypot(*np.diff(geo.face, axis=0).T).sum()
    left_len = geo.y_wall_top - (geo.y_piston0 - nl * d)
    expected = nl * (face_len + left_len + geo.L) / d
    assert abs(n_solid / expected - 1) < 0.05, (n_solid, expected)


@pytest.mark.parametrize("which", ["quick", "paper"])
def test_piston_supplies_q(which, request):
    cfg, setup, geo = request.getfixturevalue(which)
    st = setup.state
    moving = np.abs(st.vel[:, 1]) > 0
    assert np.all(st.kind[moving] != FLUID)
    V = st.vel[moving, 1]
    assert np.allclose(V, V[0]) and np.all(st.vel[moving, 0] == 0)
    cols = np.unique(np.round(st.pos[moving, 0] / cfg.d, 6))
    width = len(cols) * cfg.d
    assert width == pytest.approx(geo.x_u - geo.x_tank0, rel=1e-12)
    assert V[0] * width == pytest.approx(cfg.q, rel=1e-12)
    # the piston's layers: n_wall WALL rows on top of n_dummy DUMMY rows
    rows_w = np.unique(np.round(st.pos[moving & (st.kind == WALL), 1] / cfg.d, 6))
    rows_d = np.unique(np.round(st.pos[moving & (st.kind == DUMMY), 1] / cfg.d, 6))
    assert len(rows_w) == cfg.n_wall and len(rows_d) == cfg.n_dummy and rows_w.min() > rows_d.max()
    # the tank water: columns between the walls, from the piston up to the initial level
    fl = st.pos[st.kind == FLUID]
    tank = fl[fl[:, 0] < geo.x_u]
    assert tank[:, 0].min() == pytest.approx(geo.x_tank0 + 0.5 * cfg.d)
    assert tank[:, 1].min() == pytest.approx(geo.y_piston0 + 0.5 * cfg.d)
    assert tank[:, 1].max() + 0.5 * cfg.d == pytest.approx(geo.y_level0, abs=cfg.d)


def test_config_refuses_a_tank_too_shallow_for_the_run():
    from sim.errors import UserError
    with pytest.raises(UserError, match="piston would rise"):
        _cfg("preset=quick", "t_end=10")
    with pytest.raises(UserError, match="fall_height"):
        _cfg("preset=quick", "fall_height=0.4")


def test_steady_state_starts_when_the_head_settles_and_the_outflow_carries_q():
    from sim.cases.falling_water import steady_flags, steady_since
    d, q = 0.01, 0.05
    t = np.round(np.arange(0, 3.0001, 0.02), 10)
    rng = np.random.default_rng(1)
    head = np.minimum(t, 1.0) * 0.09 * (1 + 0.003 * rng.standard_normal(len(t)))
    # the nappe reaches the outflow at t = 1: from then on q / d^2 particles per second leave
    removed = np.floor(np.maximum(t - 1.0, 0.0) * q / d**2)
    flags = steady_flags(t, head, removed, d, q, window=1.0)
    assert steady_since(t, flags) == pytest.approx(1.9, abs=0.021)   # outflow over [t-1, t] reaches 0.9 q
    # a tank still filling (head +5 % per half window) is never steady
    rising = 0.09 * (1 + 0.1 * t)
    assert np.isnan(steady_since(t, steady_flags(t, rising, removed, d, q, window=1.0)))
    # an outflow 20 % short of q is not steady either
    short = np.floor(np.maximum(t - 1.0, 0.0) * 0.8 * q / d**2)
    assert not steady_flags(t, head, short, d, q, window=1.0).any()
