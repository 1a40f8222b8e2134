"""Image checks of the render backends on a fixed synthetic scene.

Every check renders small images (160x120, references 240x180) of
:func:`mistviz.backends.testscene.fixed_scene` with the ``draft`` preset and
measures something a wrong renderer would get wrong. Tolerances, and why they
hold on other machines:

- Reference images (``tests/ref/<backend>_full.png``): mean absolute difference
  <= 1.0 grey level (of 255) and at most 0.3 % of the pixels off by more than
  32 levels. Another Mesa/llvmpipe (or a GPU through EGL) rasterises edges
  and picks mipmap levels slightly differently, and another POV-Ray 3.7 build
  rounds differently; both change a few edge pixels a lot and the rest by a
  level or so. Leaving out the slab or the mist, or mirroring the image, moves
  the mean by 1.8 to 22 levels and 2 to 52 % of the pixels.
  ``MISTVIZ_UPDATE_REFS=1`` rewrites the references; a failure writes the
  actual, reference and difference images under ``tests/out/``.
- Geometry: the pixels the slab changes against a background-only render
  cover the projected slab box (intersection over union >= 0.93 raster,
  >= 0.88 POV-Ray, whose slab also casts a faint shadow; measured 0.96/0.92).
- Refraction: behind the slab, a least-squares fit ``image = a * background + b``
  leaves < 5 % of the variance unexplained in the raster (a tint, measured
  0.3 %) and > 40 % in POV-Ray (the checker is displaced, measured 87 %).
- Mist: it brightens the disc of its projected ``sigma`` by >= 40 levels,
  leaves the image beyond ``4 sigma`` unchanged (mean <= 1 level), its centroid
  lies within 1 px of the projected centre, and a purely absorbing mist
  transmits ``exp(-extinction * integral of density)`` of the linear light
  along each pixel's ray within 0.03 (8-bit sky, ray-marching steps of half
  a cell).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mistviz.backends import get_backend, render
from mistviz.backends.common import camera_frame, project, read_png, save_png
from mistviz.backends.testscene import (BEAD_RADIUS, MIST_CENTER, MIST_SIGMA, SLAB_HI, SLAB_LO,
                                        background_only, fixed_scene)
from mistviz.scenegraph import Background, Material
from sim.errors import UserError

HERE = Path(__file__).parent
REF = HERE / "ref"
OUT = HERE / "out"
UPDATE = os.environ.get("MISTVIZ_UPDATE_REFS") == "1"
W, H = 160, 120           # size of the checks
RW, RH = 240, 180         # size of the reference images
REF_MEAN, REF_FRAC, REF_LEVEL = 1.0, 0.003, 32
HAS_POVRAY = shutil.which("povray") is not None
needs_povray = pytest.mark.skipif(not HAS_POVRAY, reason="POV-Ray is not installed "
                                  "(sudo apt-get install povray)")
BACKENDS = [pytest.param("raster", id="raster"),
            pytest.param("povray", id="povray", marks=needs_povray)]
SKY_ONLY = Background(ground_y=None, backdrop_z=None)


def _scenes():
    full = fixed_scene()
    absorbing = replace(full.volumes[0], material=Material(name="mist", color=(0, 0, 0)))
    absorb = replace(fixed_scene(("mist",), background=SKY_ONLY), volumes=(absorbing,))
    return {
        "full": full,
        "bg": background_only(full),
        "slab": fixed_scene(("slab",)),
        "beads": fixed_scene(("beads",)),
        "mist": fixed_scene(("mist",)),
        "empty": replace(full, layers=()),
        "absorb": absorb,
        "sky": background_only(absorb),
    }


SCENES = _scenes()


@pytest.fixture(scope="module")
def img(tmp_path_factory):
    """``img(backend, key, size)``: a cached draft render as float (h, w, 3)."""
    root = tmp_path_factory.mktemp("renders")
    cache: dict = {}

    def get(backend: str, key: str, size=(W, H)):
        k = (backend, key, size)
        if k not in cache:
            p = root / f"{backend}_{key}_{size[0]}x{size[1]}.png"
            render(SCENES[key], p, backend, width=size[0], height=size[1], quality="draft")
            cache[k] = read_png(p).astype(np.float64)
        return cache[k]

    return get


def _polygon_mask(points3, size=(W, H)) -> np.ndarray:
    from scipy.spatial import ConvexHull
    from skimage.draw import polygon

    uv, _ = project(SCENES["full"].camera, np.asarray(points3), *size)
    hull = uv[ConvexHull(uv).vertices]
    mask = np.zeros((size[1], size[0]), dtype=bool)
    rr, cc = polygon(hull[:, 1], hull[:, 0], mask.shape)
    mask[rr, cc] = True
    return mask


def _box_corners(lo, hi, z=None):
    zs = (lo[2], hi[2]) if z is None else (z,)
    return np.array([[x, y, zz] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for zz in zs])


def _srgb_to_linear(c):
    c = np.asarray(c) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _write_failure(name: str, actual: np.ndarray, ref: np.ndarray) -> None:
    OUT.mkdir(exist_ok=True)
    save_png(actual.astype(np.uint8), OUT / f"{name}_actual.png")
    save_png(ref.astype(np.uint8), OUT / f"{name}_ref.png")
    diff = np.clip(np.abs(actual - ref) * 4, 0, 255).astype(np.uint8)
    save_png(diff, OUT / f"{name}_diff.png")


# ------------------------------------------------------------ references

@pytest.mark.parametrize("backend", BACKENDS)
def test_matches_reference_image(backend, img):
    actual = img(backend, "full", (RW, RH))
    ref_path = REF / f"{backend}_full.png"
    if UPDATE or not ref_path.is_file():
        if not UPDATE:
            pytest.fail(f"{ref_path} is missing; regenerate with MISTVIZ_UPDATE_REFS=1")
        REF.mkdir(exist_ok=True)
        save_png(actual.astype(np.uint8), ref_path)
        pytest.skip(f"reference {ref_path.name} rewritten")
    ref = read_png(ref_path).astype(np.float64)
    diff = np.abs(actual - ref)
    mean, frac = diff.mean(), (diff.max(axis=2) > REF_LEVEL).mean()
    if mean > REF_MEAN or frac > REF_FRAC:
        _write_failure(f"{backend}_full", actual, ref)
    assert mean <= REF_MEAN, f"mean difference {mean:.2f} levels (images in tests/out/)"
    assert frac <= REF_FRAC, f"{100 * frac:.2f} % of pixels off by > {REF_LEVEL} levels"


@pytest.mark.parametrize("backend", BACKENDS)
def test_render_is_deterministic(backend, img, tmp_path):
    first = img(backend, "full")
    p = tmp_path / "again.png"
    render(SCENES["full"], p, backend, width=W, height=H, quality="draft")
    assert np.array_equal(read_png(p).astype(np.float64), first)


@pytest.mark.parametrize("backend", BACKENDS)
def test_empty_layer_list_renders_the_background_only(backend, img):
    empty, bg, full = img(backend, "empty"), img(backend, "bg"), img(backend, "full")
    assert np.abs(empty - bg).mean() <= 0.5 and np.abs(empty - bg).max() <= 2
    assert np.abs(full - bg).mean() > 2.0  # the full scene does draw something


# ------------------------------------------------------------ geometry

@pytest.mark.parametrize("backend", BACKENDS)
def test_water_is_where_the_slab_projects(backend, img):
    from scipy import ndimage

    changed = np.abs(img(backend, "slab") - img(backend, "bg")).max(axis=2) > 4
    changed = ndimage.binary_fill_holes(changed)
    box = _polygon_mask(_box_corners(SLAB_LO, SLAB_HI))
    iou = (changed & box).sum() / (changed | box).sum()
    assert iou >= {"raster": 0.93, "povray": 0.88}[backend], f"IoU {iou:.3f}"


@pytest.mark.parametrize("backend", BACKENDS)
def test_beads_show_at_their_centres(backend, img):
    """Every bead changes the image inside its projected disc; far from all of them
    (beyond 4 radii) the image is the background."""
    scene = SCENES["beads"]
    uv, depth = project(scene.camera, scene.spheres[0].centers, W, H)
    d = np.abs(img(backend, "beads") - img(backend, "bg")).max(axis=2)
    f_px = 0.5 * H / np.tan(np.radians(scene.camera.view_angle) / 2)
    yy, xx = np.mgrid[:H, :W]
    near = np.zeros((H, W), dtype=bool)
    seen = []
    for (c, r), z in zip(uv, depth):
        dist = np.hypot(xx + 0.5 - c, yy + 0.5 - r)
        seen.append(d[dist < max(BEAD_RADIUS * f_px / z, 1.0)].max() > 8)
        near |= dist < 4 * BEAD_RADIUS * f_px / z + 2
    assert np.mean(seen) >= 0.9
    assert d[~near].mean() <= 1.0


@pytest.mark.parametrize("backend", BACKENDS)
def test_refraction_displaces_the_background_only_when_ray_traced(backend, img):
    from scipy import ndimage

    lo, hi = np.asarray(SLAB_LO), np.asarray(SLAB_HI)
    inner = _polygon_mask(_box_corners(lo, hi, z=hi[2])) & _polygon_mask(_box_corners(lo, hi, z=lo[2]))
    inner = ndimage.binary_erosion(inner, iterations=2)
    assert inner.sum() > 400
    bg, slab = img(backend, "bg"), img(backend, "slab")
    unexplained = []
    for c in range(3):
        x, y = bg[..., c][inner], slab[..., c][inner]
        A = np.column_stack([x, np.ones_like(x)])
        coef, *_ = np.linalg.lstsq(A, y, rcond=None)
        unexplained.append((y - A @ coef).var() / y.var())
    u = float(np.mean(unexplained))
    if backend == "raster":
        assert u < 0.05, f"raster water is not a plain tint ({u:.3f} unexplained)"
    else:
        assert u > 0.40, f"POV-Ray water does not displace the checker ({u:.3f} unexplained)"


# ------------------------------------------------------------ mist

def _mist_geometry(size=(W, H)):
    cam = SCENES["mist"].camera
    (cx, cy), = project(cam, [MIST_CENTER], *size)[0]
    (ex, ey), = project(cam, [np.asarray(MIST_CENTER) + [MIST_SIGMA, 0, 0]], *size)[0]
    yy, xx = np.mgrid[:size[1], :size[0]]
    return cx, cy, np.hypot(ex - cx, ey - cy), np.hypot(xx + 0.5 - cx, yy + 0.5 - cy), xx, yy


@pytest.mark.parametrize("backend", BACKENDS)
def test_mist_brightens_the_region_around_the_volume(backend, img):
    cx, cy, sig, r, xx, yy = _mist_geometry()
    d = img(backend, "mist").mean(axis=2) - img(backend, "bg").mean(axis=2)
    assert d[r < sig].mean() >= 40.0
    assert np.abs(d[r > 4 * sig]).mean() <= 1.0
    w = np.clip(d, 0, None) * (r < 3 * sig)
    centroid = np.array([(w * (xx + 0.5)).sum(), (w * (yy + 0.5)).sum()]) / w.sum()
    assert np.hypot(*(centroid - [cx, cy])) <= 1.0


def _expected_transmittance(rows, cols):
    """exp(-extinction * line integral of the trilinear density) along pixel rays."""
    from scipy.interpolate import RegularGridInterpolator

    scene = SCENES["absorb"]
    vol = scene.volumes[0]
    axes = [vol.origin[k] + vol.spacing[k] * np.arange(vol.shape[k]) for k in range(3)]
    interp = RegularGridInterpolator(axes, vol.density.astype(np.float64), bounds_error=False,
                                     fill_value=0.0)
    pos, right, up, fwd = camera_frame(scene.camera)
    f_px = 0.5 * H / np.tan(np.radians(scene.camera.view_angle) / 2)
    dist = np.linalg.norm(np.asarray(MIST_CENTER) - pos)
    t = np.linspace(dist - 5 * MIST_SIGMA, dist + 5 * MIST_SIGMA, 4001)
    out = []
    for r, c in zip(rows, cols):
        ray = fwd + ((c + 0.5 - W / 2) * right - (r + 0.5 - H / 2) * up) / f_px
        ray /= np.linalg.norm(ray)
        tau = vol.extinction * np.trapezoid(interp(pos + t[:, None] * ray), t)
        out.append(np.exp(-tau))
    return np.array(out)


@pytest.mark.parametrize("backend", BACKENDS)
def test_absorbing_mist_transmits_the_physical_fraction(backend, img):
    cx, cy, sig, *_ = _mist_geometry()
    rows, cols = np.meshgrid(np.arange(int(cy) - 2, int(cy) + 3, 2),
                             np.arange(int(cx) - 2, int(cx) + 3, 2), indexing="ij")
    rows, cols = rows.ravel(), cols.ravel()
    sky, seen = img(backend, "sky")[rows, cols], img(backend, "absorb")[rows, cols]
    # both attenuate linear light (the raster blends display values with an
    # optical depth scaled to give the linear blend: raster.display_gain)
    sky, seen = _srgb_to_linear(sky), _srgb_to_linear(seen)
    measured = (seen / sky).mean(axis=1)
    expected = _expected_transmittance(rows, cols)
    assert expected.min() < 0.4  # the test scene is optically thick enough to tell
    assert np.abs(measured - expected).max() <= 0.03, (measured, expected)


# ------------------------------------------------------------ both backends

@needs_povray
def test_backends_agree_on_the_background(img):
    a, b = img("raster", "bg").mean(axis=2), img("povray", "bg").mean(axis=2)
    corr = np.corrcoef(a.ravel(), b.ravel())[0, 1]
    assert corr > 0.9, f"checker phase or orientation differs (correlation {corr:.3f})"
    assert np.abs(a - b).mean() < 10.0


# ------------------------------------------------------------ POV-Ray scene folder

@needs_povray
def test_povray_scene_folder_renders_by_itself(tmp_path, img):
    out = tmp_path / "out.png"
    render(SCENES["full"], out, "povray", width=W, height=H, quality="draft")
    folder = tmp_path / "out_pov"
    assert sorted(p.name for p in folder.iterdir()) == ["mist.df3", "scene.ini", "scene.pov"]
    moved = shutil.copytree(folder, tmp_path / "elsewhere")
    subprocess.run(["povray", "scene.ini"], cwd=moved, check=True, capture_output=True, timeout=120)
    assert np.array_equal(read_png(moved / "image.png"), read_png(out))
    assert np.array_equal(read_png(out).astype(np.float64), img("povray", "full"))


def test_df3_header_order_and_values(tmp_path):
    from mistviz.backends.povray import read_df3, write_df3

    rng = np.random.default_rng(1)
    rho = rng.random((3, 4, 5)) * 7.0
    rmax = write_df3(tmp_path / "a.df3", rho)
    raw = (tmp_path / "a.df3").read_bytes()
    assert raw[:6] == b"\x00\x03\x00\x04\x00\x05" and len(raw) == 6 + 2 * rho.size
    assert rmax == pytest.approx(rho.max())
    # x varies fastest: voxel (1, 0, 0) is the second value, (0, 1, 0) the fourth
    v = np.frombuffer(raw[6:], dtype=">u2")
    assert v[1] == round(rho[1, 0, 0] / rmax * 65535) and v[3] == round(rho[0, 1, 0] / rmax * 65535)
    assert np.abs(read_df3(tmp_path / "a.df3") - rho / rmax).max() <= 0.5 / 65535 + 1e-12


def test_the_povray_mist_grid_is_cut_to_what_its_df3_keeps(tmp_path):
    """The DF3 of the cropped grid holds every voxel that the whole grid's DF3
    holds above zero, at the same place; the zeros around it are gone (a
    crop that dropped a kept voxel or shifted the origin by a cell fails)."""
    from mistviz.backends.common import crop_volume
    from mistviz.backends.povray import read_df3, write_df3
    from mistviz.scenegraph import MIST, VolumeLayer

    rho = np.zeros((20, 30, 40))
    rho[5:9, 10:21, 7:33] = 1.0 + np.arange(26)[None, None, :]
    rho[4, 15, 20] = rho.max() * 0.6 / 65535          # rounds to one quantum: kept
    rho[12, 15, 20] = rho.max() * 0.4 / 65535         # rounds to zero: cut
    layer = VolumeLayer("mist", rho.astype(np.float32), (1.0, 2.0, 3.0), (0.5, 0.5, 0.5), MIST)
    cut = crop_volume(layer)
    assert cut.shape == (5, 11, 26)
    assert cut.origin == pytest.approx((1.0 + 4 * 0.5, 2.0 + 10 * 0.5, 3.0 + 7 * 0.5))
    write_df3(tmp_path / "whole.df3", layer.density)
    write_df3(tmp_path / "cut.df3", cut.density)
    whole, part = read_df3(tmp_path / "whole.df3"), read_df3(tmp_path / "cut.df3")
    assert np.array_equal(whole[4:9, 10:21, 7:33], part)
    assert whole.sum() == pytest.approx(part.sum(), rel=1e-12)
    assert crop_volume(cut) is cut


def test_missing_povray_is_one_clear_error(tmp_path, monkeypatch):
    from mistviz.backends import povray

    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(UserError) as err:
        povray.render(SCENES["full"], tmp_path / "x.png", width=W, height=H)
    assert str(err.value) == "POV-Ray is not installed; install it with: sudo apt-get install povray"
    assert not (tmp_path / "x.png").exists()


@needs_povray
def test_povray_timeout_leaves_no_image(tmp_path):
    out = tmp_path / "slow.png"
    with pytest.raises(UserError, match="did not finish within"):
        render(SCENES["full"], out, "povray", width=640, height=480, quality="final", timeout_s=0.05)
    assert not out.exists()
    assert [p.name for p in (tmp_path / "slow_pov").iterdir() if p.suffix == ".png"] == []


def test_unknown_backend_and_bad_output_are_user_errors(tmp_path):
    with pytest.raises(UserError, match="Unknown backend 'opengl'"):
        get_backend("opengl")
    with pytest.raises(UserError, match="does not exist"):
        render(SCENES["bg"], tmp_path / "no" / "x.png", "raster", width=W, height=H)
    with pytest.raises(UserError, match="must end in .png"):
        render(SCENES["bg"], tmp_path / "x.jpg", "raster", width=W, height=H)
    with pytest.raises(UserError, match="Unknown quality"):
        render(SCENES["bg"], tmp_path / "x.png", "raster", width=W, height=H, quality="best")


_PROBE = """
import sys
from mistviz.backends import render
from mistviz.backends.testscene import fixed_scene
render(fixed_scene(("slab",)), sys.argv[2], sys.argv[1], width=64, height=48)
gl = [m for m in sys.modules if m.startswith(("pyvista", "vtkmodules.vtkRendering"))]
print(len(gl), int("mistviz.backends.povray" in sys.modules))
"""


@pytest.mark.parametrize("backend", BACKENDS)
def test_each_backend_loads_only_what_it_needs(backend, tmp_path):
    res = subprocess.run([sys.executable, "-c", _PROBE, backend, str(tmp_path / "p.png")],
                         capture_output=True, text=True, timeout=120, check=True)
    n_gl, pov = (int(x) for x in res.stdout.split()[-2:])
    if backend == "raster":
        assert n_gl > 0 and pov == 0
    else:
        assert n_gl == 0 and pov == 1
