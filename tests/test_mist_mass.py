"""The mist of a breaking jet reads as one mass that grows down it, not as puffs.

A synthetic run (:func:`_stream_run`): a sheet falling on a parabola, and drops
breaking off it at random times and places along it (5 at a time, each
isolated for 0.1 s and riding 1.5 d above the sheet, then gone). Its last
frame's mist layer alone is rendered (raster, 192x108) on the camera of the
frame's full still, and :func:`gallery.mist_mass.mass_metrics` measures the
mist region: its connected pieces (target at most 3) and the share of it in
the largest (target >= 0.9). The default mist (a breakup event per row, each
row the run's event stream a delay of its own earlier) is one piece; the
paper's (four copies of each cloud, ``mist_rows=4, mist_delay=0``) is three,
the largest 0.54 of it: separate bars of puffs in rows of four. (The widening
down the jet, ``growth``, is not checked here: the synthetic sheet does not fan
out as a breaking jet does.) About 30 s.
"""

from __future__ import annotations

import importlib.util
import warnings
from pathlib import Path

import numpy as np
import pytest

from mistviz.backends.common import read_png
from sim.io import list_frames, write_snapshot
from sim.state import FLUID, ISOLATED, SURFACE, ParticleState

ROOT = Path(__file__).resolve().parents[1]
D = 0.01
DT = 0.02
FRAMES = 40
U, G, Y0, S_END = 1.0, 9.81, 0.6, 0.34     # sheet speed (m/s), gravity, crest height (m), path time (s)
LIFE = 0.1                                  # s a drop stays isolated
RATE = 50.0                                 # births per second
SIZE = (192, 108)


def _mass_module():
    spec = importlib.util.spec_from_file_location("mist_mass", ROOT / "gallery" / "mist_mass.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _path(s):
    s = np.asarray(s, dtype=np.float64)
    p = np.stack([U * s, Y0 - 0.5 * G * s**2], axis=-1)
    v = np.stack([np.full_like(s, U), -G * s], axis=-1)
    return p, v


def _stream_run(run: Path) -> Path:
    rng = np.random.default_rng(7)
    n_ev = int(RATE * DT * FRAMES)
    t_birth = np.sort(rng.uniform(-LIFE, DT * (FRAMES - 1), n_ev))
    s_birth = rng.uniform(0.08, S_END - LIFE, n_ev)      # breakup below the crest, drops stay on the jet
    run.mkdir(exist_ok=True)
    ds = 0.5 * D / U
    for i in range(FRAMES):
        t = DT * i
        s = (np.arange(0.0, S_END, ds) + t) % S_END
        sheet, sv = _path(s)
        n_hat = np.stack([sv[:, 1], -sv[:, 0]], axis=-1) * -1.0
        n_hat /= np.linalg.norm(n_hat, axis=1, keepdims=True)             # upward normal of the sheet
        layers = [sheet + k * D * n_hat for k in range(3)]
        alive = (t_birth <= t + 1e-12) & (t < t_birth + LIFE)
        e = np.flatnonzero(alive)
        sd = s_birth[e] + (t - t_birth[e])
        dp, dv = _path(sd)
        nd = np.stack([dv[:, 1], -dv[:, 0]], axis=-1) * -1.0
        nd /= np.linalg.norm(nd, axis=1, keepdims=True)
        drops = dp + 1.5 * D * nd
        bp, _ = _path(s_birth[e])
        fluid = np.vstack(layers)
        pos = np.vstack([fluid, drops])
        vel = np.vstack([np.vstack([sv] * 3), dv])
        nf = len(fluid)
        label = np.r_[np.full(nf, SURFACE), np.full(len(e), ISOLATED)].astype(np.int8)
        ids = np.r_[np.arange(nf), 100_000 + e].astype(np.int64)
        iso_age = np.r_[np.zeros(nf), t - t_birth[e]]
        iso_pos = np.vstack([np.full((nf, 2), np.nan), bp])
        st = ParticleState(pos=pos, vel=vel, kind=np.full(len(pos), FLUID, dtype=np.int8), d=D, label=label,
                           id=ids, iso_age=iso_age, iso_t0=t - iso_age, iso_pos=iso_pos, t=t)
        write_snapshot(run / f"frame_{i:05d}.npz", st)
    return run


@pytest.fixture(scope="module")
def stream_run(tmp_path_factory) -> Path:
    return _stream_run(tmp_path_factory.mktemp("stream"))


def sps_like_mist(N: int = 500) -> dict:
    """A mist file of the SPS clouds' sizes (the quick preset's ``mist.npz``): a
    Gaussian cloud of standard deviations (2.8, 0.07, 1.4) mm along the jet,
    normal to it and across the span at 0.1 s, growing as sqrt(age); 250
    droplets of 0.2 mm per mist particle ((d / d_m)^3 / N for d = 1 cm)."""
    ages = np.arange(26) * 0.02
    g = np.random.default_rng(5).standard_normal((N, 3))
    front = np.sqrt(ages / 0.1)[:, None, None] * g * np.array([2.8e-3, 0.07e-3, 1.4e-3])
    return {"ages": ages, "front": front, "back": front, "front_vel": np.zeros_like(front),
            "back_vel": np.zeros_like(front), "d_m": 2e-4, "U_s": 2.7, "theta": 60.0, "x_fws": 0.2,
            "delta": 0.016, "u_star": 0.15, "weight": (D / 2e-4) ** 3 / N, "seed": 1, "format_version": 1,
            "turbulence": "ou"}


def test_the_mist_of_a_breaking_jet_is_one_mass_that_widens_downwards(stream_run, tmp_path):
    mod = _mass_module()
    np.savez(stream_run / "mist.npz", **sps_like_mist())
    assert len(list_frames(stream_run)) == FRAMES
    got = {}
    for name, opts in mod.MISTS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            got[name] = mod.mass_metrics(*mod.mist_images(stream_run, "last", SIZE, tmp_path, opts, name))
    new, old = got["default"], got["paper"]
    assert new["fraction"] > 0.02 and old["fraction"] > 0.02, got
    assert new["pieces"] <= 3 and new["largest"] >= 0.9 and mod.reads_as_mass(new), got   # measured 1, 1.00
    assert not mod.reads_as_mass(old), got        # the check fails on the paper's mist: 3 pieces, 0.54


def test_the_gallery_script_reports_both_mists_and_refuses_a_missing_run(stream_run, tmp_path, capsys):
    mod = _mass_module()
    np.savez(stream_run / "mist.npz", **sps_like_mist())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert mod.main([str(stream_run), "--quick", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out.splitlines()
    verdicts = [line.split()[-1] for line in out[1:]]
    assert [line.split()[0] for line in out[1:]] == ["paper", "default"] and verdicts == ["puffs", "mass"], out
    assert (tmp_path / "mist_mass.txt").read_text().splitlines() == out
    assert read_png(tmp_path / "mist_mass_default.png").shape == (mod.QUICK_SIZE[1], mod.QUICK_SIZE[0], 3)
    rc = mod.main([str(tmp_path / "none"), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "give a run folder" in err[0]
