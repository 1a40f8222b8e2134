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
* Without Mitsuba the backend says in one sentence how to install it.
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from mistviz.scene import MIST, Background, Camera, Scene, VolumeLayer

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


def test_a_still_is_a_real_picture_with_the_rasters_structure(tmp_path):
    from skimage.metrics import structural_similarity

    from mistviz.backends import render
    from mistviz.backends.common import read_png
    from mistviz.build import build_scene, look_config
    from sim.io import snapshot_dict

    from test_render_cli import _state

    cfg = look_config("default").replace(layers=("structure", "slab", "beads"), aspect=96 / 54)
    scene = build_scene(snapshot_dict(_state(0.0, 0.0)), cfg)
    grey = {}
    for backend in ("raster", "mitsuba"):
        path = render(scene, tmp_path / f"{backend}.png", backend, width=96, height=54, quality="draft")
        grey[backend] = read_png(path).astype(float) @ np.array([0.299, 0.587, 0.114])
    s = structural_similarity(grey["raster"], grey["mitsuba"], data_range=255.0)
    spots = fireflies(grey["mitsuba"])
    print(f"mitsuba grey std {grey['mitsuba'].std():.1f}, SSIM against the raster {s:.3f}, fireflies {spots}")
    assert grey["mitsuba"].std() > 20.0 and s > 0.5 and spots <= 2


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
