"""The path-traced backend (``--backend mitsuba``, :mod:`mistviz.backends.mitsuba`).

Tiers and tolerances:

* A white furnace: a non-absorbing cloud of optical depth about 60 under a
  uniform grey sky (linear radiance 0.8, unclipped) and nothing else must
  look like the sky (energy conservation of multiple scattering): the mean
  over the cloud within 6 grey levels of the sky's (measured 2.7 at 64
  samples), the three channels within 2 of each other. Paths cut at 12
  bounces give 116 against 204 levels; a cloud with the mist material's
  colour as a tint per scattering event (albedo 0.93-0.96, as a first
  version had) comes out dark and blue.
* A small still of a synthetic run (a block of water on a floor, two drops)
  at 96x54: a real picture (grey standard deviation above 20) with the
  raster's structure (SSIM of the grey images above 0.5), and no fireflies
  (at most 2 pixels 60 grey levels above the median of their 3x3
  neighbourhood; a rough water surface, GGX alpha 1/60, gave 16).
* The sky map runs from the horizon's colour to the colour at the top of the
  image, linear in the sine of the elevation, as the other backends draw it.
* White water in the water (a ball of optical depth 24 in a block of water, a faint veil
  of it in the air before the block): the ball at least WHITE_GAIN grey levels brighter than
  the water alone (measured 48; the white water in a box of its own, as before, 1), and no
  black pixels.
* Without Mitsuba the backend says in one sentence how to install it.
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from mistviz.scenegraph import MIST, Background, Camera, Scene, VolumeLayer

#: the overlap of a backend's mist region with Mitsuba's, at least (measured: the raster 0.37,
#: POV-Ray 0.41; the path tracer's noise at 32 samples frays its region's edge), and the ratio of
#: their mean brightness there, within this of 1 (raster 0.91, POV-Ray 1.16)
MIST_IOU, MIST_TOLERANCE = 0.25, 0.25
#: a ball of white water in the water is this many grey levels brighter than the water alone, at
#: least (measured: see test_white_water_in_the_water_is_white)
WHITE_GAIN = 40.0

pytestmark = pytest.mark.skipif(importlib.util.find_spec("mitsuba") is None,
                                reason="Mitsuba 3 is not installed (pip install 'falling-water[mitsuba]')")


def _blob_scene(sky=(1.0, 1.0, 1.0)) -> Scene:
    nx, ny, nz = 30, 20, 20
    x, y, z = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    inside = ((x - 15) ** 2 + (y - 10) ** 2 + (z - 10) ** 2) < 64          # a ball of radius 8 cells
    rho = np.where(inside, 1.0e10, 0.0).astype(np.float32)                  # drops per m^3
    vol = VolumeLayer("mist", density=rho, origin=(0.0, 0.0, 0.0), spacing=(0.005, 0.005, 0.005),
                      material=MIST, extinction=7.5e-8)                     # 750 1/m: tau ~ 60 across
    cam = Camera(position=(0.075, 0.05, 0.6), focal_point=(0.075, 0.05, 0.05), view_angle=14)
    return Scene(camera=cam, volumes=(vol,), background=Background(sky_top=sky, sky_bottom=sky),
                 bounds=(0, 0.15, 0, 0.1, 0, 0.1), layers=("mist",))


def test_a_white_cloud_under_a_white_sky_is_the_sky(tmp_path):
    from mistviz.backends.common import read_png

    from mistviz.backends import mitsuba

    # 64 samples: at 16 the brightest pixels' estimates clip at 255 and pull the mean down (192)
    out = mitsuba.render(_blob_scene(sky=(0.8, 0.8, 0.8)), tmp_path / "furnace.png", width=48, height=32,
                         quality="draft", spp=64)
    img = read_png(out).astype(float)
    sky = img[0, 0]
    assert np.allclose(sky, 204, atol=1)                              # sRGB of linear 0.8
    mean = img[10:22, 18:30].mean(axis=(0, 1))                        # the ball covers the middle
    print(f"furnace: sky {sky}, cloud mean {mean}")
    assert np.abs(mean - sky).max() <= 6.0 and np.ptp(mean) <= 2.0


def _compare_module():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "gallery" / "compare_backends.py"
    spec = importlib.util.spec_from_file_location("compare_backends", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _iou(a, b) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def test_a_still_is_a_real_picture_with_the_rasters_structure(tmp_path):
    from dataclasses import replace

    from skimage.metrics import structural_similarity

    from mistviz.backends import render
    from mistviz.backends.common import read_png
    from mistviz.build import build_scene, look_config
    from sim.io import snapshot_dict

    from test_render_cli import _state

    cmp = _compare_module()
    cfg = look_config("default").replace(layers=("structure", "slab", "beads"), aspect=96 / 54)
    scene = build_scene(snapshot_dict(_state(0.0, 0.0)), cfg)
    img, dry = {}, {}
    for backend in ("raster", "mitsuba"):
        img[backend] = read_png(render(scene, tmp_path / f"{backend}.png", backend, width=96, height=54,
                                       quality="draft")).astype(float)
        dry[backend] = read_png(render(replace(scene, layers=("structure",)), tmp_path / f"{backend}_dry.png",
                                       backend, width=96, height=54, quality="draft")).astype(float)
    grey = {b: im @ np.array([0.299, 0.587, 0.114]) for b, im in img.items()}
    s = structural_similarity(grey["raster"], grey["mitsuba"], data_range=255.0)
    spots = fireflies(grey["mitsuba"])
    # the water's region: the pixels the water changes against the same still without it
    water = {b: np.abs(img[b] - dry[b]).max(axis=2) > cmp.WATER_LEVEL for b in img}
    iou = _iou(water["raster"], water["mitsuba"])
    print(f"mitsuba grey std {grey['mitsuba'].std():.1f}, SSIM against the raster {s:.3f}, fireflies {spots}, "
          f"water region IoU {iou:.3f} ({100 * water['mitsuba'].mean():.1f} % of the pixels)")
    assert grey["mitsuba"].std() > 20.0 and s > 0.5 and spots <= 2
    assert water["mitsuba"].mean() > 0.08 and iou >= 0.7
    # the wrong renderer, one that leaves the water out, draws no water region
    assert _iou(water["raster"], np.abs(dry["mitsuba"] - dry["mitsuba"]).max(axis=2) > cmp.WATER_LEVEL) < 0.1


def test_the_mist_is_where_and_as_bright_as_the_path_tracer_draws_it(tmp_path):
    """A sunlit cloud under a daylight sky (the sun behind it, where the mist shows in all
    three backends): each backend's mist region overlaps Mitsuba's and is as bright within
    MIST_TOLERANCE; Mitsuba without its mist, or with a tenth of its extinction, fails."""
    import shutil
    from dataclasses import replace

    from mistviz.backends import render
    from mistviz.backends.common import read_png
    from mistviz.scenegraph import Light

    from test_mist_render import mist_scene

    cmp = _compare_module()
    sun = (Light(position=(0.3, 0.5, -1.5), intensity=1.0, kind="directional"),)
    sky = Background(ground_y=None, backdrop_z=None)
    scene = mist_scene(30.0, background=sky, lights=sun)

    def draw(sc, backend, name):
        kw = {"spp": 32} if backend == "mitsuba" else {}
        return read_png(render(sc, tmp_path / f"{name}.png", backend, width=96, height=72, quality="draft",
                               **kw)).astype(float)

    backends = ["raster", "mitsuba"] + (["povray"] if shutil.which("povray") else [])
    img = {b: draw(scene, b, b) for b in backends}
    bg = {b: draw(replace(scene, layers=()), b, f"{b}_bg") for b in backends}
    thin = draw(mist_scene(30.0, background=sky, lights=sun, extinction_factor=0.1), "mitsuba", "thin")
    ok = lambda m: m["iou"] >= MIST_IOU and abs(m["ratio"] - 1.0) <= MIST_TOLERANCE   # noqa: E731
    for b in backends:
        if b == "mitsuba":
            continue
        m = cmp.mist_metrics(img[b], bg[b], img["mitsuba"], bg["mitsuba"])
        print(b, {k: round(v, 3) for k, v in m.items()})
        assert m["fraction"] > 0.08 and ok(m), (b, m)
        # the wrong path tracer: no mist, or a tenth of its optical depth
        for wrong in (bg["mitsuba"], thin):
            bad = cmp.mist_metrics(img[b], bg[b], wrong, bg["mitsuba"])
            print(b, "against a wrong Mitsuba", {k: round(v, 3) for k, v in bad.items()})
            assert not bad["fraction"] > 0.08 or not ok(bad), bad


def fireflies(grey, level: float = 60.0) -> int:
    """Pixels ``level`` grey levels or more above the median of their 3x3 neighbourhood."""
    from scipy.ndimage import median_filter

    return int((grey - median_filter(grey, 3) > level).sum())


def test_the_sky_map_runs_from_the_horizon_to_the_top_of_the_image():
    from mistviz.backends import common as C
    from mistviz.backends.mitsuba import sky_map

    scene = _blob_scene()
    scene = Scene(camera=scene.camera, background=Background(sky_top=(0.2, 0.4, 0.8), sky_bottom=(0.8, 0.9, 1.0),
                                                            horizon=True))
    m = sky_map(scene, rows=90)
    lo, hi = C.srgb_to_linear((0.8, 0.9, 1.0)), C.srgb_to_linear((0.2, 0.4, 0.8))
    assert np.allclose(m[0, 0], hi, atol=1e-6)                        # the zenith: above the image's top
    assert np.allclose(m[-1, 0], lo, atol=1e-6) and np.allclose(m[46, 0], lo, atol=1e-6)   # below the horizon
    e1 = C.sky_elevations(scene.camera)[1]                            # the image top's up component
    up = np.sin(np.radians(90 - (np.arange(90) + 0.5) * 2))            # each row's, zenith first
    t = np.clip(up / e1, 0.0, 1.0)[:, None]
    assert np.allclose(m[:, 0], lo + t * (hi - lo), atol=1e-6)        # linear in it, horizon to top
    assert 0 < ((t > 0) & (t < 1)).sum() < 10                         # a few rows of gradient: the image's
    assert m.shape == (90, 180, 3) and np.all(np.diff(m[:, 0, 2]) >= -1e-7)   # monotone down the map


def test_without_mitsuba_it_says_how_to_install_it(monkeypatch):
    from mistviz.backends import mitsuba as mb
    from mistviz.backends import require
    from sim.errors import UserError

    monkeypatch.setattr(mb.importlib.util, "find_spec", lambda name: None)
    with pytest.raises(UserError) as exc:
        require("mitsuba")
    assert "pip install 'falling-water[mitsuba]'" in str(exc.value) and str(exc.value).count(".") <= 3


def _aerated_scene(white: bool = True) -> Scene:
    """A long block of water (0.3 x 0.1 x 0.1 m) with a ball of white water (radius 3 cm,
    400 1/m: optical depth 24 across) near its far end and a faint veil of it in the air before
    the block, under a uniform grey sky, over a grey floor before a grey wall; the camera looks
    at the ball (the image's centre)."""
    from mistviz.scenegraph import WATER, WHITEWATER, MeshLayer

    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([0.3, 0.1, 0.1])
    corners = np.array([[lo[0] if i & 1 == 0 else hi[0], lo[1] if i & 2 == 0 else hi[1],
                         lo[2] if i & 4 == 0 else hi[2]] for i in range(8)])
    # two triangles a face, wound outward
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    faces = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    water = MeshLayer("surface", corners, faces, WATER)
    s, centre = 0.005, np.array([0.22, 0.05, 0.05])
    n = 24
    idx = np.stack(np.meshgrid(*(np.arange(n) for _ in range(3)), indexing="ij"), -1)
    origin = centre - s * (n - 1) / 2
    p = idx * s + origin
    r = np.sqrt(((p - centre) ** 2).sum(-1))
    rho = np.where(r < 0.03, 4.0e8, 0.0)                                  # bubbles per m^3
    # and a faint veil of spray before the water's front face (10 1/m, 1.5 cm): the white water's
    # grid then holds the surface the camera looks through, as a falling jet's does
    veil = (p[..., 2] > 0.105) & (p[..., 2] < 0.12) & (np.abs(p[..., 0] - centre[0]) < 0.04) & (p[..., 1] > 0.01)
    rho = np.where(veil, 1.0e7, rho).astype(np.float32)
    ww = VolumeLayer("whitewater", rho, tuple(origin), (s, s, s), WHITEWATER, extinction=1.0e-6)   # 400 1/m
    cam = Camera(position=(0.25, 0.2, 0.6), focal_point=tuple(centre), view_angle=12)
    bg = Background(sky_top=(0.8, 0.8, 0.8), sky_bottom=(0.8, 0.8, 0.8), ground_y=0.0, backdrop_z=-0.3,
                    ground_color=(0.5, 0.5, 0.5), ground_color2=(0.5, 0.5, 0.5))
    return Scene(camera=cam, meshes=(water,), volumes=(ww,), background=bg, bounds=(0, 0.3, 0, 0.1, 0, 0.1),
                 layers=("surface", "whitewater") if white else ("surface",))


def test_white_water_in_the_water_is_white(tmp_path):
    """The white water lies inside the water's dielectric, where a ray travels in the water's
    interior medium only: drawn there, the ball is bright (measured at 16 samples: 123.8 grey
    levels against 75.6 for the water alone, a gain of 48; the white water as a medium of its
    own in a null-walled box, as before: 1.0; in the water with its albedo interpolated
    apart from its extinction, an absorbing shell round the ball: -1.6); and no black pixels
    (the sky through the water far from the ball was black where the air's medium ended short
    of the water)."""
    from mistviz.backends import mitsuba
    from mistviz.backends.common import read_png

    grey = {}
    for white in (True, False):
        out = mitsuba.render(_aerated_scene(white), tmp_path / f"ww{int(white)}.png", width=96, height=54,
                             quality="draft", spp=16)
        img = read_png(out).astype(float)
        grey[white] = img @ np.array([0.299, 0.587, 0.114])
        assert int((img.max(axis=2) <= 8).sum()) == 0
    ball = (slice(21, 34), slice(42, 55))                                # the ball's middle, the image's
    gain = grey[True][ball].mean() - grey[False][ball].mean()
    print(f"white water: ball {grey[True][ball].mean():.1f} against the water alone {grey[False][ball].mean():.1f}")
    assert gain >= WHITE_GAIN
