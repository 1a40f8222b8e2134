"""The mist as a lit, soft volume: phase function, splatting, and image checks.

Each check measures a number that a wrong mist gets wrong, and the image
checks are shown to fail on a wrong scene in the same test:

- Henyey-Greenstein factor: spherical mean 1 and mean cosine ``g`` to 1e-6
  (an isotropic factor has mean cosine 0).
- Splatting: the grid holds every droplet (1e-6 relative); no jump between
  neighbouring cells above 35 % of the peak (a Gaussian of two cells: 30 %;
  cloud-in-cell deposition of a
  compact cloud jumps by more than 50 %); a cloud four times as spread gets
  kernels 4 +- 0.8 times as wide and a density 1.8 times as wide or more.
- Droplet weight (both backends): the mist's mean added brightness rises by
  at least 3 grey levels with each tripling of the weight; with the density
  ignored (the same grid normalised to its maximum) it changes by under 1.
- Phase in the images (both backends; POV-Ray's final preset with the
  lights scattered in the medium sample by sample, ``Mist_Lighting``): a light 30 degrees off the line of sight behind the mist
  against one 150 degrees off: the ratio of the linear brightness the mist
  adds to the sky within 10 % of ``mist_radiance``'s (``(L - B)`` in both
  the thin and the thick limit, about 1.5); with ``g = 0`` the images give
  1.0 and miss it.
- Raster against POV-Ray (draft, and lit sample by sample) on the mist
  region: mean brightness ratio within
  15 % of 1 and extent IoU >= 0.7 (measured 0.92 and 0.79); a raster mist
  ten times too thin misses the ratio.

Images are 96x72 (the weight and match checks) and take a few seconds each.
"""

from __future__ import annotations

import importlib.util
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mistviz.backends import common as C
from mistviz.backends import render
from mistviz.backends.common import project, read_png, srgb_to_linear
from mistviz.geometry.mist import (density_grid, extinction_cross_section, load_mist, place_clouds,
                                   splat_widths)
from mistviz.scenegraph import MIST, Background, Camera, Light, Scene, VolumeLayer

from test_mistviz import synthetic_mist

ROOT = Path(__file__).resolve().parents[1]
W, H = 96, 72
needs_povray = pytest.mark.skipif(shutil.which("povray") is None, reason="POV-Ray is not installed "
                                  "(sudo apt-get install povray)")
BACKENDS = [pytest.param("raster", id="raster"), pytest.param("povray", id="povray", marks=needs_povray)]
#: the same, POV-Ray's in the slow tier (the raster's is its sibling in the suite)
SLOW_POVRAY = [pytest.param("raster", id="raster"),
               pytest.param("povray", id="povray", marks=[needs_povray, pytest.mark.slow])]
DARK = Background(sky_top=(0.12, 0.14, 0.2), sky_bottom=(0.16, 0.17, 0.2), ground_y=None, backdrop_z=None)
CAMERA = Camera(position=(0.0, 0.0, 0.9), focal_point=(0.0, 0.0, 0.0), view_angle=20.0)
KEY = (Light(position=(-1.0, 1.3, 1.2), intensity=1.0),)


def _compare_module():
    spec = importlib.util.spec_from_file_location("compare_raster_povray",
                                                  ROOT / "gallery" / "compare_raster_povray.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _clouds(weight: float):
    """Mist points of three isolated particles of the synthetic mist file."""
    mist = load_mist(synthetic_mist(N=300, weight=weight))
    pos = np.array([[-0.04, 0.02], [0.0, -0.01], [0.04, 0.015]])
    return place_clouds(pos, np.array([0.1, 0.2, 0.4]), np.array([1, 2, 3]), mist, depth=0.08, rows=2,
                        points_per_cloud=128, extent=(0.01, 0.01))[:2], mist


def mist_scene(weight: float = 30.0, *, background=DARK, lights=KEY, ignore_density=False,
               extinction_factor=1.0) -> Scene:
    """The clouds of :func:`_clouds` as the only layer. ``ignore_density``: the
    wrong scene whose grid does not depend on the droplet weight."""
    (pts, w), mist = _clouds(weight)
    dens, origin, s = density_grid(pts, w, min_spacing=2.5e-3)
    if ignore_density:
        dens = (dens / dens.max() * 1e9).astype(np.float32)
    vol = VolumeLayer("mist", dens, origin, (s, s, s), MIST, points=pts, weights=w,
                      extinction=extinction_factor * extinction_cross_section(mist["d_m"]))
    return Scene(camera=CAMERA, volumes=(vol,), lights=lights, background=background,
                 bounds=(-0.1, 0.1, -0.1, 0.1, -0.05, 0.05), d=0.01, layers=("mist",))


def _render(scene, backend, path, quality="draft", size=(W, H)):
    """``quality="lit"``: POV-Ray's final preset with the lights scattered in the
    medium sample by sample (``Mist_Lighting``); the raster's draft."""
    kw = {}
    if quality == "lit":
        quality = "final" if backend == "povray" else "draft"
        if backend == "povray":
            from mistviz.backends.povray import QUALITY

            kw["settings"] = replace(QUALITY["final"], mist_lighting=True)
    render(scene, path, backend, width=size[0], height=size[1], quality=quality, **kw)
    return read_png(path).astype(np.float64)


# ------------------------------------------------------------ phase function

def test_hg_factor_has_mean_one_and_mean_cosine_g():
    mu = np.linspace(-1.0, 1.0, 400001)
    for g in (0.0, 0.5, 0.8, 0.87):
        p = C.hg_phase(mu, g)
        assert 0.5 * np.trapezoid(p, mu) == pytest.approx(1.0, abs=1e-6)
        assert 0.5 * np.trapezoid(mu * p, mu) == pytest.approx(g, abs=1e-6)
    assert C.MIST_G == pytest.approx(0.8)
    assert C.hg_phase(1.0) / C.hg_phase(-1.0) == pytest.approx((1.8 / 0.2) ** 3, rel=1e-12)


# ------------------------------------------------------------ splatting

def _max_jump(dens):
    d = np.asarray(dens, dtype=np.float64)
    return max(np.abs(np.diff(d, axis=k)).max() for k in range(3)) / d.max()


def test_splat_holds_every_droplet_and_has_no_hard_edge():
    rng = np.random.default_rng(3)
    pts = 0.4e-3 * rng.standard_normal((400, 3))        # a young cloud well inside one cell
    w = np.full(len(pts), 25.0)
    soft, _, h = density_grid(pts, w, spacing=2e-3)
    assert float(soft.sum(dtype=np.float64)) * h**3 == pytest.approx(w.sum(), rel=1e-6)
    hard, _, h2 = density_grid(pts, w, spacing=2e-3, sigma=None)      # cloud-in-cell
    assert float(hard.sum(dtype=np.float64)) * h2**3 == pytest.approx(w.sum(), rel=1e-6)
    assert _max_jump(soft) <= 0.35            # a Gaussian of 2 cells: h / sigma * exp(-1/2) = 0.30
    assert _max_jump(hard) > 0.5                                      # the check fails on a hard dot


def _rms_radius(dens, origin, h):
    d = np.asarray(dens, dtype=np.float64)
    axes = np.meshgrid(*[origin[k] + h * np.arange(d.shape[k]) for k in range(3)], indexing="ij")
    tot = d.sum()
    c = [float((a * d).sum() / tot) for a in axes]
    return float(np.sqrt(sum(((a - ck) ** 2 * d).sum() for a, ck in zip(axes, c)) / tot))


def test_a_more_spread_cloud_gets_wider_kernels_and_a_wider_mass():
    rng = np.random.default_rng(4)
    g = rng.standard_normal((256, 3))
    young, old = 2e-3 * g, 8e-3 * g
    ratio = np.median(splat_widths(old)) / np.median(splat_widths(young))
    assert ratio == pytest.approx(4.0, abs=0.8)
    w = np.full(256, 50.0)
    r_young = _rms_radius(*density_grid(young, w, spacing=2e-3))
    r_old = _rms_radius(*density_grid(old, w, spacing=2e-3))
    assert r_old >= 1.8 * r_young           # measured 2.0 (the widest kernels are 6 cells)
    # kernels wider than the cloud itself: the splatted mass is wider than the points
    assert r_old > 1.2 * np.sqrt(3) * 8e-3


# ------------------------------------------------------------ images

def _mist_mask(scene, size=(W, H)):
    """Pixels within the projected bounds of the grid (where the mist can be)."""
    v = scene.volumes[0]
    b = np.asarray(v.bounds)
    corners = np.array([[x, y, z] for x in b[0:2] for y in b[2:4] for z in b[4:6]])
    uv, _ = project(scene.camera, corners, *size)
    yy, xx = np.mgrid[:size[1], :size[0]]
    return (xx >= uv[:, 0].min()) & (xx <= uv[:, 0].max()) & (yy >= uv[:, 1].min()) & (yy <= uv[:, 1].max())


@pytest.mark.parametrize("backend", SLOW_POVRAY)
def test_mist_brightens_with_the_droplet_weight_and_not_without_the_density(backend, tmp_path):
    weights = (10.0, 30.0, 90.0)
    bg = _render(replace(mist_scene(), layers=()), backend, tmp_path / "bg.png").mean(axis=2)
    mask = _mist_mask(mist_scene())

    def added(**kw):
        out = []
        for i, wt in enumerate(weights):
            img = _render(mist_scene(wt, **kw), backend, tmp_path / f"m{i}.png").mean(axis=2)
            out.append(float((img - bg)[mask].mean()))
        return np.array(out)

    right = added()
    wrong = added(ignore_density=True)
    assert np.diff(right).min() >= 3.0, right
    assert np.abs(np.diff(wrong)).max() < 1.0, wrong          # the check fails on this scene


def _phase_scenes():
    """A light 30 degrees off the line of sight behind the mist, and 150 degrees off
    in front of it; the camera looks down -z."""
    out = []
    for ang in (30.0, 150.0):
        a = np.radians(ang)
        to_light = np.array([0.0, np.sin(a), -np.cos(a)])       # cos(to_light, view) = cos(ang)
        lt = Light(position=tuple(3.0 * to_light), intensity=0.1)
        out.append(mist_scene(30.0, lights=(lt,)))
    return out


@pytest.mark.parametrize("backend", SLOW_POVRAY)
def test_lit_mist_follows_the_henyey_greenstein_lobe(backend, tmp_path, monkeypatch):
    quality = "lit"                                             # POV-Ray scatters the lights

    def ratio():
        scenes = _phase_scenes()
        bg = srgb_to_linear(_render(replace(scenes[0], layers=()), backend, tmp_path / "bg.png") / 255).mean(axis=2)
        added = [srgb_to_linear(_render(s, backend, tmp_path / f"p{i}.png", quality) / 255).mean(axis=2) - bg
                 for i, s in enumerate(scenes)]
        mask = _mist_mask(scenes[0])
        b = float(bg[mask].mean())
        expect = [float(np.mean(C.mist_radiance(s, MIST, C.mist_centre(s.volumes[0])))) - b for s in scenes]
        return float(added[0][mask].mean() / added[1][mask].mean()), expect[0] / expect[1]

    measured, expected = ratio()
    assert expected > 1.4
    assert measured == pytest.approx(expected, rel=0.10)
    monkeypatch.setattr(C, "MIST_G", 0.0)                      # the wrong (isotropic) medium
    iso, _ = ratio()
    assert iso == pytest.approx(1.0, abs=0.05) and abs(iso - expected) > 0.10 * expected


@needs_povray
@pytest.mark.parametrize("quality", ["draft", "lit"])
def test_raster_matches_povray_on_the_mist_region(quality, tmp_path):
    cmp = _compare_module()
    scene = mist_scene(30.0)
    bg = {b: _render(replace(scene, layers=()), b, tmp_path / f"{b}_bg.png") for b in ("raster", "povray")}
    pov = _render(scene, "povray", tmp_path / "pov.png", quality)
    ras = _render(scene, "raster", tmp_path / "ras.png")
    m = cmp.mist_metrics(ras, bg["raster"], pov, bg["povray"])
    assert m["fraction"] > 0.05
    assert m["ratio"] == pytest.approx(1.0, abs=0.15) and m["iou"] >= 0.7, m
    thin = _render(mist_scene(30.0, extinction_factor=0.1), "raster", tmp_path / "thin.png")
    bad = cmp.mist_metrics(thin, bg["raster"], pov, bg["povray"])
    assert abs(bad["ratio"] - 1.0) > 0.15 or bad["iou"] < 0.7, bad   # the check fails on this scene
