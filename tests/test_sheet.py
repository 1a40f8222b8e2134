"""The intact nappe drawn as the model's sheet (:mod:`mistviz.geometry.sheet`): one connected
sheet down to the model's breakup length where the particles' surface is in pieces, its end
moving with the model's ``L_b``, clear at the crest and whiter as it falls, and today's surface
without a ``nappe.json``."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from mistviz.build import build_scene
from mistviz.geometry import sheet as SH
from sim import io, nappe as N

D = 0.01
V_I, Q_I = 1.27, 0.05
FALL = 0.8
TU_LOW, TU_HIGH = 0.0093, 0.05          # Tu_i of the quick preset at Tu = 1.5 % and 8 %


def vertical_nappe(tu: float) -> dict:
    """A ``nappe.json`` object of a jet falling straight down from (0, 0), stations every d."""
    cfg = N.NappeConfig(Tu=tu)
    s = np.arange(0.0, FALL + 1e-9, D)
    cols = N.stations_along(s, s, V_I, Q_I, tu, cfg)
    L_b = cols.pop("L_b")
    st = {"s": s, "x": np.zeros_like(s), "y": -s, "tx": np.zeros_like(s), "ty": -np.ones_like(s), **cols}
    nap = {"format_version": 1, "model": "test", "t_window": [0.0, 1.0], "d": D,
           "issuance": {"x": 0.0, "y": 0.0, "V_i": V_I, "q_i": Q_I, "B_i": Q_I / V_I, "Tu_i": tu},
           "constants": {}, "breakup": {"L_b": L_b}, "spectrum": None,
           "stations": {k: st[k] for k in io.NAPPE_STATION_KEYS}}
    return nap


def broken_particle_jet(seed: int = 1) -> dict:
    """Water on the crest (a block above y = 0) and a particle jet below it, two particles thick,
    that parts every 6 cm into clumps of 4 rows: the resolution's breakup."""
    rng = np.random.default_rng(seed)
    bx, by = np.meshgrid(np.arange(-8, 2) * D, np.arange(1, 5) * D)
    rows = [y for y in np.arange(0.0, -FALL + 0.05, -D) if int(round(-y / D)) % 6 < 4]
    jx, jy = np.meshgrid([-0.5 * D, 0.5 * D], rows)
    pos = np.concatenate([np.column_stack([bx.ravel(), by.ravel()]), np.column_stack([jx.ravel(), jy.ravel()])])
    pos = pos + 0.05 * D * rng.standard_normal(pos.shape)
    fall = np.maximum(-pos[:, 1], 0.0)
    vel = np.column_stack([np.full(len(pos), 0.05), -np.sqrt(V_I ** 2 + 2 * 9.81 * fall)])
    return {"pos": pos, "vel": vel, "d": D, "t": 1.0}


def surface(nappe):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = build_scene(broken_particle_jet(), layers=("surface",), nappe=nappe)
    return sc, sc.meshes[0]


def pieces_between(mesh, y_top: float, y_bottom: float) -> int:
    """Connected pieces of the mesh's triangles whose centroids lie between the two heights."""
    yc = mesh.points[mesh.faces, 1].mean(axis=1)
    return SH.connected_pieces(mesh.points, mesh.faces, (yc < y_top) & (yc > y_bottom))


@pytest.fixture(scope="module")
def scenes():
    return {"none": surface(None), "low": surface(vertical_nappe(TU_LOW)), "high": surface(vertical_nappe(TU_HIGH))}


def test_the_intact_jet_is_one_connected_sheet(scenes):
    """Where the particle surface is in pieces (the clumps of the 1-2 particle sheet), the jet
    above the model's breakup length is one connected sheet."""
    _, m0 = scenes["none"]
    _, m1 = scenes["low"]
    assert pieces_between(m0, -0.05, -0.7) >= 8                 # the particles' clumps
    assert pieces_between(m1, -0.05, -0.7) == 1                 # the model's sheet, all the way


def test_the_end_of_the_sheet_moves_with_the_breakup_length(scenes):
    """At Tu_i = 0.93 % (L_b beyond the fall) the sheet runs to the end of the stations; at 5 %
    it ends at the model's L_b and below it the particles' own drops are drawn again."""
    lo, hi = vertical_nappe(TU_LOW), vertical_nappe(TU_HIGH)
    L_lo, L_hi = lo["breakup"]["L_b"], hi["breakup"]["L_b"]
    assert L_lo > FALL and 0.3 < L_hi < 0.7
    e_lo, e_hi = SH.sheet_extent(lo, D), SH.sheet_extent(hi, D)
    assert e_lo.end != "breakup" and e_hi.end == "breakup"
    assert e_hi.s_end == pytest.approx(L_hi, abs=D)
    p_hi, f_hi, n_hi = SH.sheet_mesh(hi, D, 40 * D, e_hi)
    p_lo, _, _ = SH.sheet_mesh(lo, D, 40 * D, e_lo)
    # the lowest point of the drawn sheet: at the breakup front (ragged by a few d) or the fall's end
    assert -p_hi[:, 1].max() < 0.0 < -p_hi[:, 1].min()
    assert abs(-p_hi[:, 1].min() - L_hi) < 8 * D
    assert -p_lo[:, 1].min() > FALL - D
    # one sheet above the breakup, the particles' clumps below it
    _, m_hi = scenes["high"]
    assert pieces_between(m_hi, -0.05, -(L_hi - 0.1)) == 1
    assert pieces_between(m_hi, -(L_hi + 0.1), -0.75) >= 2
    # closed, outward normals (the sheet's own mesh)
    from mistviz.geometry.slab import signed_volume

    assert signed_volume(p_hi, f_hi) > 0.0
    c = p_hi[f_hi].mean(axis=1)
    fn = np.cross(p_hi[f_hi[:, 1]] - p_hi[f_hi[:, 0]], p_hi[f_hi[:, 2]] - p_hi[f_hi[:, 0]])
    face = (np.abs(fn[:, 0]) > 0.5 * np.linalg.norm(fn, axis=1)) & (np.abs(c[:, 0]) > 1e-4)
    assert np.mean(np.sign(fn[face, 0]) == np.sign(c[face, 0])) > 0.99


def test_the_sheet_holds_the_models_water_and_its_faces_roughen():
    """Mean thickness the model's water thickness B_g = q/V, smooth at the crest edge, rough low down."""
    nap = vertical_nappe(TU_LOW)
    ext = SH.sheet_extent(nap, D)
    from mistviz.geometry.surface import SurfaceParams

    C, Nn, T, ft, fb, vals, sig, S = SH._grid(nap, D, 40 * D, ext, SH.SheetParams(), SurfaceParams(), 0)
    r = (ft + fb) / vals["B_g"]
    on = (S >= 0.0) & (S <= FALL)
    assert r[on].mean() == pytest.approx(1.0, abs=0.05)
    # per 20 cm of fall within 15 % (a few patches of the 8 d field across the 40 d span)
    for a in (0.0, 0.2, 0.4, 0.6):
        assert r[(S >= a) & (S < a + 0.2)].mean() == pytest.approx(1.0, abs=0.15)
    top, low = int(np.argmin(np.abs(S[:, 0] - 0.01))), int(np.argmin(np.abs(S[:, 0] - 0.7)))
    assert ft[top].std() < 2e-4 < ft[low].std()


def test_the_white_water_is_clear_at_the_crest_and_grows_as_it_falls():
    nap = vertical_nappe(TU_LOW)
    ext = SH.sheet_extent(nap, D)
    p, w = SH.sheet_whitewater(nap, D, 40 * D, ext)
    fall = -p[:, 1]
    bands = [w[(fall >= a) & (fall < a + 0.1)].sum() for a in (0.0, 0.2, 0.4, 0.6)]
    assert bands[0] == 0.0 and 0.0 < bands[1] < bands[2] < bands[3]
    # outside the drawn glass: at least the face's offset from the centreline
    from mistviz.geometry.surface import SurfaceParams

    *_, vals, sig, S = SH._grid(nap, D, 40 * D, ext, SH.SheetParams(), SurfaceParams(), 0)
    assert np.abs(p[:, 0]).min() >= 0.5 * float(np.min(vals["b_core"])) - 1e-9


def test_the_scene_says_whether_the_sheet_is_drawn(scenes):
    s0, _ = scenes["none"]
    s1, _ = scenes["low"]
    s2, _ = scenes["high"]
    assert "surface (particles only: no nappe.json)" in s0.layer_summary()
    assert "intact jet from nappe.json" in s1.layer_summary()
    assert "to its breakup, L_b = " in s2.layer_summary()
