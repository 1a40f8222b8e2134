"""The white water's void fraction from the run's nappe model (``nappe.json``,
:mod:`sim.nappe`): clear at the crest, growing along the jet as the model's
aerated layers do, conserving the model's air across the jet, and drawn whiter
low on the nappe than high on it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mistviz.build import build_scene
from mistviz.geometry import whitewater as W
from sim import io, nappe as N

D = 0.01
V_I, Q_I, TU_I = 1.27, 0.05, 0.01      # the quick preset's issuance (Tu = 1.5 %: Tu_i = 0.93 %)
FALL = 1.0                             # m of fall the synthetic nappe is followed


def vertical_nappe(tu: float = TU_I) -> dict:
    """A ``nappe.json`` object of a jet falling straight down from (0, 0), stations every d."""
    cfg = N.NappeConfig(Tu=tu)
    s = np.arange(0.0, FALL + 1e-9, D)
    cols = N.stations_along(s, s, V_I, Q_I, tu, cfg)
    L_b = cols.pop("L_b")
    st = {"s": s, "x": np.zeros_like(s), "y": -s, "tx": np.zeros_like(s), "ty": -np.ones_like(s), **cols}
    return {"format_version": 1, "model": "test", "t_window": [0.0, 1.0], "d": D,
            "issuance": {"x": 0.0, "y": 0.0, "V_i": V_I, "q_i": Q_I, "B_i": Q_I / V_I, "Tu_i": tu},
            "constants": {}, "breakup": {"L_b": L_b}, "spectrum": None,
            "stations": {k: st[k] for k in io.NAPPE_STATION_KEYS}}


def sheet(rows: int = 3, top: float = 0.05) -> np.ndarray:
    """Water particles of a sheet ``rows`` particles thick about x = 0, from ``top`` m above the
    crest edge to the end of the nappe."""
    y = np.arange(top, -FALL, -D)
    x = (np.arange(rows) - 0.5 * (rows - 1)) * D
    X, Y = np.meshgrid(x, y, indexing="ij")
    return np.column_stack([X.ravel(), Y.ravel()])


def test_the_void_fraction_read_from_nappe_json_grows_along_the_jet(tmp_path):
    io.write_nappe_json(tmp_path, vertical_nappe())
    nap = io.read_nappe_json(tmp_path)
    pos = sheet()
    c, k = W.nappe_void_fraction(pos, nap, D, with_station=True)
    assert np.all(k[pos[:, 1] > 0.0] == -1) and np.all(c[pos[:, 1] > 0.0] == 0.0)   # upstream: not the nappe
    st = W.nappe_stations(nap)
    fall = -pos[:, 1]
    # clear while the aerated layer is thinner than a bubble (the model's a_top < 2 mm)
    h_on = float(np.interp(W.BUBBLE_D, st["a_top"], st["h"]))
    assert 0.05 < h_on < 0.3
    assert np.all(c[(fall >= 0) & (fall < h_on - D)] == 0.0)
    # then every 10 cm of fall whiter than the last, as the model's layers grow
    bands = [c[(fall >= a) & (fall < a + 0.1)].mean() for a in np.arange(0.3, FALL - 0.05, 0.1)]
    assert np.all(np.diff(bands) > 0.0), bands
    assert bands[-1] > 3.0 * bands[0]
    # the faces whiter than the core, and the core clear where the model keeps one
    mid = (fall > 0.5) & (fall < 0.6)
    face, core = mid & (np.abs(pos[:, 0]) > 0.5 * D), mid & (np.abs(pos[:, 0]) < 0.5 * D)
    assert c[face].min() > 0.0 and c[core].max() == 0.0
    # the air the particles carry is the model's: across the jet, sum(c dW) = 2 phi int C (1 - C) dn
    tau = W.nappe_optical_depth(nap)
    j = int(np.argmin(np.abs(st["h"] - 0.8)))
    grp = k // int(round(W.GROUP_D))
    sel = grp == grp[np.flatnonzero(k == j)[0]]
    dW = 2.0 * W._profile_tables(st, j)[0][-1] / sel.sum()      # the water slice of each particle
    air = float((c[sel & (k == j)] * dW).sum()) * sel.sum() / (sel & (k == j)).sum()
    assert air * 1.5 * W.Q_EXT / W.BUBBLE_D == pytest.approx(tau[j], rel=0.05)


def test_more_turbulence_more_air_and_the_broken_jet_white():
    pos = sheet(rows=2)
    fall = -pos[:, 1]
    lo, hi = (W.nappe_void_fraction(pos, vertical_nappe(tu), D) for tu in (0.01, 0.04))
    band = (fall > 0.5) & (fall < 0.7)
    assert hi[band].mean() > 2.0 * lo[band].mean() > 0.0
    nap = vertical_nappe(0.04)
    L_b = nap["breakup"]["L_b"]
    assert 0.1 < L_b < FALL                           # Castillo et al.: the core ends within the fall
    broken = fall > L_b + 0.05
    # beyond the breakup length no particle is clear (no core): a mass of drops and air
    assert hi[broken].min() > 0.05


def test_the_scene_says_where_the_void_fraction_came_from(tmp_path):
    pos = sheet(rows=3, top=0.0)[::3]
    snap = {"pos": pos, "vel": np.column_stack([np.zeros(len(pos)), -np.sqrt(V_I ** 2 + 2 * 9.81 * -pos[:, 1])]),
            "d": D, "t": 1.0}
    with_file = build_scene(snap, layers=("whitewater",), nappe=vertical_nappe())
    assert "whitewater (void fraction from nappe.json)" in with_file.layer_summary()
    without = build_scene(snap, layers=("whitewater",))
    assert "whitewater (void fraction estimated: no nappe.json)" in without.layer_summary()


def test_the_lower_nappe_renders_whiter_than_the_upper_sheet():
    """Raster image, camera square on to the sheet's face (2 particles, 2 cm, thick: about the
    model's water, 1.4 to 3.9 cm): the white water leaves the sheet from the crest to 0.12 m of
    fall (the model's aerated layer still thinner than a bubble) clear, at most 3 grey levels
    brighter than the water alone, and brightens the lowest third (0.67 to 1 m of fall) by at
    least 60."""
    pytest.importorskip("pyvista")
    from mistviz.backends.raster import render_array
    from mistviz.scenegraph import Camera

    pos = sheet(rows=2, top=0.0)
    fall = -pos[:, 1]
    vel = np.column_stack([np.zeros(len(pos)), -np.sqrt(V_I ** 2 + 2 * 9.81 * fall)])
    snap = {"pos": pos, "vel": vel, "d": D, "t": 1.0}
    cam = Camera(position=(2.2, -0.5, 0.0), focal_point=(0.0, -0.5, 0.0), view_up=(0.0, 1.0, 0.0), view_angle=30.0)
    kw = {"nappe": vertical_nappe(), "camera": cam, "background": "checker", "depth_factor": 20.0}
    img = {lay: render_array(build_scene(snap, layers=lay, **kw), 64, 96).astype(float).mean(axis=2)
           for lay in (("surface",), ("surface", "whitewater"))}
    diff = img[("surface", "whitewater")] - img[("surface",)]
    # the sheet fills the middle columns; the image's 96 rows span 2 tan(15 deg) 2.2 m about y = -0.5 m
    half = math.tan(math.radians(15.0)) * 2.2

    def row(y):
        return int(round((half - (y + 0.5)) / (2 * half) * 96))

    cols = slice(26, 38)
    upper = diff[row(0.0):row(-0.12), cols].mean()
    lower = diff[row(-0.67):row(-1.0), cols].mean()
    assert upper < 3.0 and lower > 60.0, (upper, lower)


def test_the_nappe_profiles_end_where_the_jet_lands():
    """Past the foot (``s_end``) the water is the pool's: no nappe air there, the same above it."""
    nap, pos = vertical_nappe(), sheet()
    full = W.nappe_void_fraction(pos, nap, D)
    cut = W.nappe_void_fraction(pos, nap, D, s_end=0.605)
    below = -pos[:, 1] > 0.605
    assert full[below].max() > 0.0 and np.all(cut[below] == 0.0)
    assert np.array_equal(cut[~below], full[~below])


def test_clouds_off_the_water_over_the_crest_are_the_approach_flow():
    from mistviz.geometry.sheet import approach_mask

    nap = vertical_nappe()
    pts = np.array([[0.0, 0.05], [-0.2, 0.3], [0.0, -0.3], [0.02, -0.01]])
    assert approach_mask(pts, nap).tolist() == [True, True, False, False]
