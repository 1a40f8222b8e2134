"""Path-traced stills with Mitsuba 3: the physically based reference.

The same backend-neutral :class:`~mistviz.scenegraph.Scene` as the raster and
POV-Ray backends, drawn by a volumetric path tracer (Mitsuba's ``volpath``)
that solves the light transport the other two approximate:

* water (a material of ``ior > 1``): a smooth dielectric of that index
  (1.33), so that Fresnel reflection and total internal reflection come out
  of the optics, and inside it a homogeneous medium of the material's
  ``absorption`` (1/m), so that deep water takes its tint and a thin sheet
  stays clear. Smooth, not rough: a path tracer reaches the sun (a
  directional light) through a nearly smooth interface only by next-event
  estimation on its narrow lobe, which turns the sun's caustics into
  isolated white pixels (fireflies: 286 in a 320x180 still of a
  falling-water frame at 64 samples per pixel, none with the smooth
  surface). A smooth surface has no such paths, so the light the sun sends
  through the water onto what lies under it is left out (that is lit by
  the sky through the surface) and the sun's glints on the water are not
  drawn;
* the structure and the ground: Lambertian surfaces of their colours (the
  grass as the same tiling image the other backends use);
* the mist (and any other volume layer): a heterogeneous medium whose
  extinction is the layer's ``extinction * density`` (1/m), with the single
  scattering albedo of its material and the Henyey-Greenstein phase
  function of water drops (``g = 0.8``, as the other backends), scattered
  many times over (``max_depth``), not once;
* the white water (the ``whitewater`` volume, where water is drawn): the
  bubbles the water carries, so inside the water's dielectric, where a ray
  travels in the shape's interior medium only (a medium of its own there is
  left out): the water's interior is a heterogeneous medium of the white
  water's extinction plus the water's absorption, with the albedo of the
  bubbles over both (:func:`_aerated_water_medium`). Its part in the air
  (the splats beyond the mesh, spray) and the mist are one medium, the
  air's, in a null-walled box around them and the water, which is also the
  water's exterior (:func:`_air_medium`), so that a ray that leaves the
  water goes on in it. Inside the water no shadow ray reaches the sun (the
  smooth surface stops it): the white water there is lit by the sky and
  the lit scene through the surface;
* the daylight: an environment map of the background's sky gradient (which
  lights every surface and the mist from the whole sky, as the raster's and
  POV-Ray's shadowless fill lights stand in for) and the sun as a directional
  emitter.

Quality presets (:data:`QUALITY`) set the samples per pixel and the path
depth. The variant is ``llvm_ad_rgb`` where Debian's ``libllvm19`` (or
another LLVM of 16 or later that ``DRJIT_LIBLLVM_PATH`` names) is found,
else ``scalar_rgb``, slower, with a one-line notice (Dr.Jit crashes on the
LLVM 15 that Debian bookworm ships as its default). Nothing is written but
the image, by a temporary name renamed at the end: an interrupted render
leaves no image.

References
----------
W. Jakob, S. Speierer, N. Roussel, M. Nimier-David, D. Vicini, T. Zeltner,
B. Nicolet, M. Crespo, V. Leroy and Z. Zhang, Mitsuba 3 renderer (2022),
https://mitsuba-renderer.org.
L. G. Henyey and J. L. Greenstein, Diffuse radiation in the galaxy,
Astrophys. J. 93 (1941) 70-83.
"""

from __future__ import annotations

import glob
import importlib.util
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.errors import UserError

from ..scenegraph import Background, MeshLayer, Scene, VolumeLayer
from . import common as C

INSTALL_HINT = ("Mitsuba 3 is not installed; install it with: pip install 'falling-water[mitsuba]' "
                "(and, for its fast variant, sudo apt-get install libllvm19)")
#: where Debian and other distributions put an LLVM that Dr.Jit can use (16 or later)
LLVM_GLOBS = ("/usr/lib/x86_64-linux-gnu/libLLVM.so.1[6-9]*", "/usr/lib/aarch64-linux-gnu/libLLVM.so.1[6-9]*",
              "/usr/lib/llvm-1[6-9]/lib/libLLVM.so*", "/usr/lib/x86_64-linux-gnu/libLLVM-1[6-9].so",
              "/usr/lib/aarch64-linux-gnu/libLLVM-1[6-9].so", "/usr/lib64/libLLVM.so.1[6-9]*")
#: the sky map's linear radiance for a sky colour of 1 (the sky looks as the other backends draw
#: it), and the sun's irradiance for a light of intensity 1: pi times the other backends' diffuse
#: weight (0.65), so that a Lambertian face square to the sun gets their direct light; the sky then
#: adds what their ambient term stands for
SKY_RADIANCE = 1.0
SUN_IRRADIANCE = np.pi * C.GROUND_DIFFUSE
#: the ground and backdrop extend this many scene diagonals, as the raster's
GROUND_EXTENT = C.EXTENT_FACTOR
#: the most cells of the aerated water's grid (three channels each of extinction and albedo,
#: float32: 96 MB); a larger one is coarsened by a whole factor
AERATED_MAX_CELLS = 4_000_000
#: the most cells of the air's grid (the mist and the spray: one channel, float32, 32 MB)
AIR_MAX_CELLS = 8_000_000
#: the path depth from which Russian roulette may end a path (unbiased at any depth; Mitsuba's
#: default is 5). Measured on the quick_pool frame at t = 3 s with its white water (320x180,
#: 16 spp, two seeds each): from depth 24 a render takes 0.76 of the time from depth 64 for 1.18
#: times the variance between seeds (0.90 of the cost at equal noise), from depth 8 0.50 of the
#: time for 2.8 times the variance (1.4 times the cost); the means agree within 0.1 grey level
RR_DEPTH = 24
#: single-scattering albedo of the mist at most (water drops in visible light: 1 - 1e-5 or closer)
MAX_ALBEDO = 0.99999
OPTIONS = ("progress",)
KEEPS_SCENE_FOLDER = False


@dataclass(frozen=True)
class Quality:
    """Samples per pixel and the longest light path (bounces) of a preset."""

    spp: int
    max_depth: int


QUALITY = {
    # a thick mist scatters light hundreds of times before it leaves: paths cut short go dark, so a
    # path ends only by Russian roulette (unbiased; -1: no depth limit)
    "draft": Quality(spp=16, max_depth=-1),
    "final": Quality(spp=128, max_depth=-1),
}


def unavailable_reason() -> str | None:
    """None where Mitsuba 3 imports here, else the sentence that says how to install it."""
    return None if importlib.util.find_spec("mitsuba") is not None else INSTALL_HINT


def available() -> bool:
    return unavailable_reason() is None


def scene_folder(out_png: str | Path) -> Path:
    """Mitsuba renders in memory: no folder is kept beside the image."""
    return Path(out_png).with_name(Path(out_png).stem + "_mitsuba")


def find_llvm() -> str | None:
    """The LLVM library Dr.Jit's LLVM back end should load: ``DRJIT_LIBLLVM_PATH`` when set,
    else the newest LLVM 16-19 found in the usual places, else None."""
    if os.environ.get("DRJIT_LIBLLVM_PATH"):
        return os.environ["DRJIT_LIBLLVM_PATH"]
    found = sorted({p for g in LLVM_GLOBS for p in glob.glob(g) if os.path.isfile(p)})
    return found[-1] if found else None


_VARIANT: list[str] = []


def variant() -> str:
    """Load Mitsuba in its fastest working variant here and return its name: ``llvm_ad_rgb``
    with the LLVM of :func:`find_llvm`, else ``scalar_rgb`` (a notice says so, once)."""
    if _VARIANT:
        return _VARIANT[0]
    if unavailable_reason() is not None:
        raise UserError(INSTALL_HINT)
    llvm = find_llvm()
    if llvm is not None:
        os.environ["DRJIT_LIBLLVM_PATH"] = llvm
    import mitsuba as mi

    name = "scalar_rgb"
    if llvm is not None and "llvm_ad_rgb" in mi.variants():
        try:
            mi.set_variant("llvm_ad_rgb")
            name = "llvm_ad_rgb"
        except Exception:       # noqa: BLE001  (Dr.Jit could not use that LLVM)
            name = "scalar_rgb"
    if name == "scalar_rgb":
        mi.set_variant("scalar_rgb")
        print("note: Mitsuba runs its scalar variant (no LLVM 16-19 found; sudo apt-get install "
              "libllvm19 makes it several times faster)", file=sys.stderr)
    _VARIANT.append(name)
    return name


def _lin(c) -> list[float]:
    return [float(x) for x in C.srgb_to_linear(c)]


def _rgb(c) -> dict:
    return {"type": "rgb", "value": [float(x) for x in c]}


def _water_bsdf(mat) -> dict:
    return {"type": "dielectric", "int_ior": float(mat.ior), "ext_ior": 1.0}


def _water_medium(mat) -> dict | None:
    a = np.asarray(mat.absorption, dtype=np.float64)
    if a.max() <= 0.0:
        return None
    return {"type": "homogeneous", "albedo": _rgb((0.0, 0.0, 0.0)), "sigma_t": _rgb(a), "scale": 1.0}


def _aerated_water_medium(mi, mat, layer: VolumeLayer, lo, hi) -> object | None:
    """The water's interior as a heterogeneous medium that holds the white water: extinction
    ``sigma_t = extinction * density + absorption`` (1/m, per channel) and single-scattering
    albedo ``albedo_ww * extinction * density / sigma_t`` (the bubbles scatter, the water
    absorbs), on a grid that covers the water's bounding box ``lo``-``hi`` (m) and the white
    water's (cut to the cells that hold anything, :func:`C.crop_volume`), at the white water's
    spacing (coarser by a whole factor where that grid would pass :data:`AERATED_MAX_CELLS`);
    None where the layer holds nothing.

    A ray inside a dielectric shape travels in that shape's interior medium only: the white
    water as a medium of its own (a null-walled box, as the mist) is left out wherever it lies
    in the water, which is where it is. Inside the water no shadow ray reaches a light (the
    smooth dielectric stops it), so the medium casts none (``sample_emitters`` off): the white
    water is lit by what its scattered paths find through the surface, the sky and the lit
    scene, not the sun directly."""
    layer = C.crop_volume(layer)
    sigma = np.asarray(layer.density, dtype=np.float64) * float(layer.extinction)
    if not sigma.size or not float(sigma.max()) > 0.0:
        return None
    o = np.asarray(layer.origin, dtype=np.float64)
    s = np.asarray(layer.spacing, dtype=np.float64)
    n = np.asarray(sigma.shape)
    # cell i of the white water's grid is centred at o + i s; the grid's first and last cells one
    # cell beyond the water's box and the white water's grid, both (clamped beyond that)
    i0 = np.minimum(np.floor((np.asarray(lo, dtype=np.float64) - o) / s).astype(int) - 1, 0)
    i1 = np.maximum(np.ceil((np.asarray(hi, dtype=np.float64) - o) / s).astype(int) + 2, n)
    big = np.zeros(tuple(i1 - i0))
    big[tuple(slice(-a, -a + m) for a, m in zip(i0, n))] = sigma
    k = 1
    while big.size / k ** 3 > AERATED_MAX_CELLS:
        k += 1
    if k > 1:                                   # block means of k^3 cells (extinction kept on average)
        pad = [(0, (-m) % k) for m in big.shape]
        big = np.pad(big, pad)
        big = big.reshape(big.shape[0] // k, k, big.shape[1] // k, k, big.shape[2] // k, k).mean(axis=(1, 3, 5))
    cs = s * k                                  # the grid's cells, centred at o + i0 s + (j + (k - 1)/2) s k
    corner = o + i0 * s - 0.5 * s               # the low corner of the first cell
    size = np.asarray(big.shape) * cs
    a = np.maximum(np.asarray(mat.absorption, dtype=np.float64), 0.0)
    alb_ww = np.clip(C.mist_albedo(layer.material), 0.0, MAX_ALBEDO)
    sigma_t = big[..., None] + a                                            # (nx, ny, nz, 3)
    # the albedo of the densest neighbour: Mitsuba interpolates sigma_t and the albedo each
    # trilinearly and scatters with their product, so that between a cell of white water and one
    # of clear water (albedo 0) a ray met an absorbing shell half a cell thick, as dense as the
    # white water, around every blob (a ball of optical depth 24 in the water came out as dark
    # as the water); the albedo of the densest of the 27 cells around makes that shell white
    # water, and errs at most by the water's absorption (1/m) in the clear cells next to it
    from scipy.ndimage import maximum_filter

    dense = maximum_filter(big, size=3, mode="nearest")[..., None]
    albedo = np.divide(dense * alb_ww, dense + a, out=np.zeros_like(sigma_t), where=(dense + a) > 0.0)
    T = mi.ScalarTransform4f
    to_world = T().translate(corner.tolist()).scale(size.tolist())

    def grid(v):
        return {"type": "gridvolume", "grid": mi.VolumeGrid(np.ascontiguousarray(
                    np.transpose(v, (2, 1, 0, 3)), dtype=np.float32)),
                "filter_type": "trilinear", "wrap_mode": "clamp", "to_world": to_world}

    return mi.load_dict({"type": "heterogeneous", "sigma_t": grid(sigma_t), "albedo": grid(albedo),
                         "scale": 1.0, "sample_emitters": False,
                         "phase": {"type": "hg", "g": float(C.MIST_G)}})


def _surface_bsdf(mat) -> dict:
    return {"type": "diffuse", "reflectance": _rgb(_lin(mat.color))}


def _mesh(mi, layer: MeshLayer, bsdf, interior=None, exterior=None):
    """A Mitsuba mesh of the layer's triangles (and point normals, where it has them), with the
    media inside and outside it (None: none, vacuum)."""
    pts = np.ascontiguousarray(layer.points, dtype=np.float32)
    faces = np.ascontiguousarray(layer.faces, dtype=np.uint32)
    props = mi.Properties()
    props["bsdf"] = bsdf
    if interior is not None:
        props["interior"] = interior
    if exterior is not None:
        props["exterior"] = exterior
    normals = layer.normals is not None and len(layer.normals) == len(pts)
    mesh = mi.Mesh(layer.name, len(pts), len(faces), props, has_vertex_normals=bool(normals))
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(pts.ravel())
    params["faces"] = mi.UInt(faces.ravel())
    if normals:
        params["vertex_normals"] = mi.Float(np.ascontiguousarray(layer.normals, dtype=np.float32).ravel())
    params.update()
    return mesh


def _volume(mi, layer: VolumeLayer) -> dict:
    """The layer as a heterogeneous medium in a null-walled box (a cube shape's dict).

    The grid is cut to the cells that hold anything (:func:`C.crop_volume`),
    padded with one empty cell on every side and clamped beyond it, so the
    medium is zero outside the grid. Delta tracking steps through the whole
    box at the mean free path of its densest cell, so the box is kept to the
    grid; where a water surface lies inside it, a ray that leaves the water
    there travels in clear air until it leaves the box (the mist between the
    water and the box's wall is missed)."""
    layer = C.crop_volume(layer)
    rho = np.asarray(layer.density, dtype=np.float32)
    sigma = np.pad(rho * np.float32(layer.extinction), 1)          # 1/m, (nx+2, ny+2, nz+2)
    o = np.asarray(layer.origin, dtype=np.float64)
    s = np.asarray(layer.spacing, dtype=np.float64)
    n = np.asarray(layer.shape, dtype=np.float64)
    # Mitsuba centres voxel i of m at (i + 1/2) / m of the unit cube; padded voxel i is cell i - 1,
    # centred at origin + (i - 1) s
    lo = o - 1.5 * s
    size = (n + 2.0) * s
    T = mi.ScalarTransform4f
    grid = mi.VolumeGrid(np.ascontiguousarray(np.transpose(sigma, (2, 1, 0))[..., None]))
    # water drops absorb next to nothing in the visible: a thick cloud's light has scattered hundreds
    # of times, so an albedo below 1 (or a tint per event) compounds into a dark, coloured cloud
    albedo = np.clip(C.mist_albedo(layer.material), 0.0, MAX_ALBEDO)
    medium = mi.load_dict({
        "type": "heterogeneous",
        "sigma_t": {"type": "gridvolume", "grid": grid, "filter_type": "trilinear", "wrap_mode": "clamp",
                    "to_world": T().translate(lo.tolist()).scale(size.tolist())},
        "albedo": _rgb(albedo),
        "scale": 1.0,
        "phase": {"type": "hg", "g": float(C.MIST_G)},
    })
    centre, half = lo + size / 2.0, size / 2.0
    return {"type": "cube", "to_world": T().translate(centre.tolist()).scale(half.tolist()),
            "bsdf": {"type": "null"}, "interior": medium}


def _air_medium(mi, layers, lo, hi) -> tuple:
    """The volume layers (the mist and the white water's part in the air) as one heterogeneous
    medium, the air's, and the null-walled box that holds it (a cube shape's dict, its
    ``bounds`` (2, 3) added): extinction the sum of the layers' (each resampled trilinearly
    onto one grid, at the finest spacing, coarser by a factor where it would pass
    :data:`AIR_MAX_CELLS`), albedo the extinction-weighted mean of theirs, the phase function
    of water drops.

    The grid and the box are the same, over the layers and the box ``lo``-``hi`` (m; the
    water's) with a margin of a few cells, so that a ray that leaves the water (into this
    medium, the water's exterior) is inside both. Mitsuba weighs a ray in a heterogeneous
    medium outside the medium's grid by ``exp(-majorant * d)`` over ``exp(-majorant * d)``
    for the distance ``d`` it still had to the grid, which over- or underflows (NaN, or 0) in
    single precision beyond ``88 / majorant`` (0.8 m at 114 1/m); and a ray that escapes the
    scene inside a medium is dropped (an infinite path transmits nothing). Both drew black
    pixels: the sky seen through the water, speckles on the ground and the concrete."""
    from scipy.ndimage import map_coordinates

    layers = [C.crop_volume(lay) for lay in layers]
    cs = float(min(min(lay.spacing) for lay in layers))
    glo = np.min([np.asarray(lay.origin, float) - np.asarray(lay.spacing, float) for lay in layers]
                 + [np.asarray(lo, float)], axis=0) - 3.0 * cs
    ghi = np.max([np.asarray(lay.origin, float) + np.asarray(lay.shape) * np.asarray(lay.spacing, float)
                  for lay in layers] + [np.asarray(hi, float)], axis=0) + 3.0 * cs
    while np.prod(np.ceil((ghi - glo) / cs)) > AIR_MAX_CELLS:
        cs *= 1.25
    shape = np.ceil((ghi - glo) / cs).astype(int)
    axes = [glo[a] + (np.arange(shape[a]) + 0.5) * cs for a in range(3)]
    sigma = np.zeros(tuple(shape))
    scat = np.zeros(tuple(shape) + (3,))
    for lay in layers:
        o, sp = np.asarray(lay.origin, float), np.asarray(lay.spacing, float)
        idx = [(axes[a] - o[a]) / sp[a] for a in range(3)]
        # only the part of the grid over the layer's own box is resampled
        keep = [np.flatnonzero((x > -1.0) & (x < lay.shape[a])) for a, x in enumerate(idx)]
        if not all(len(k) for k in keep):
            continue
        sub = tuple(slice(k[0], k[-1] + 1) for k in keep)
        pts = np.meshgrid(*[idx[a][sub[a]] for a in range(3)], indexing="ij")
        sl = np.maximum(map_coordinates(np.asarray(lay.density, np.float64) * float(lay.extinction), pts,
                                        order=1, mode="constant", cval=0.0), 0.0)
        sigma[sub] += sl
        scat[sub] += sl[..., None] * np.clip(C.mist_albedo(lay.material), 0.0, MAX_ALBEDO)
    albs = {tuple(np.clip(C.mist_albedo(lay.material), 0.0, MAX_ALBEDO)) for lay in layers}
    T = mi.ScalarTransform4f
    size = shape * cs
    to_world = T().translate(glo.tolist()).scale(size.tolist())

    def grid(v):
        return {"type": "gridvolume", "grid": mi.VolumeGrid(np.ascontiguousarray(np.transpose(v, (2, 1, 0, 3)),
                                                                               dtype=np.float32)),
                "filter_type": "trilinear", "wrap_mode": "clamp", "to_world": to_world}

    if len(albs) == 1:
        albedo = _rgb(next(iter(albs)))
    else:                       # the densest neighbour's (see _aerated_water_medium)
        from scipy.ndimage import maximum_filter

        dense = maximum_filter(sigma, size=3, mode="nearest")[..., None]
        scat = np.stack([maximum_filter(scat[..., c], size=3, mode="nearest") for c in range(3)], axis=-1)
        albedo = grid(np.divide(scat, dense, out=np.full_like(scat, MAX_ALBEDO), where=dense > 0.0))
    medium = mi.load_dict({"type": "heterogeneous", "sigma_t": grid(sigma[..., None]), "albedo": albedo,
                           "scale": 1.0, "phase": {"type": "hg", "g": float(C.MIST_G)}})
    centre, half = glo + size / 2.0, size / 2.0
    return medium, {"type": "cube", "to_world": T().translate(centre.tolist()).scale(half.tolist()),
                    "bsdf": {"type": "null"}, "interior": medium, "bounds": np.array([glo, glo + size])}


def _inside(bounds, p) -> bool:
    p = np.asarray(p, dtype=np.float64)
    return bool(np.all(p > bounds[0]) and np.all(p < bounds[1]))


def sky_map(scene: Scene, rows: int = 128) -> np.ndarray:
    """The environment map (rows, 2 rows, 3) float32 of the background's sky: linear radiance
    by elevation (row 0 the zenith, the last row the nadir), from ``sky_bottom`` at the
    horizon (or the bottom of the image) to ``sky_top`` at the top of the image and above,
    as the other backends draw it; below the horizon the horizon's colour."""
    bg: Background = scene.background
    e0, e1 = C.sky_elevations(scene.camera)
    if bg.horizon:
        e0 = 0.0 if e1 > 1e-6 else e1 - 1e-6
    up = np.sin(np.radians(90.0 - (np.arange(rows) + 0.5) * 180.0 / rows))      # zenith first
    t = np.clip((up - e0) / max(e1 - e0, 1e-6), 0.0, 1.0)[:, None]      # e0, e1: the same up components
    lo, hi = C.srgb_to_linear(bg.sky_bottom), C.srgb_to_linear(bg.sky_top)
    col = (lo + t * (hi - lo)) * SKY_RADIANCE
    return np.ascontiguousarray(np.repeat(col[:, None, :], 2 * rows, axis=1), dtype=np.float32)


def _ground(mi, scene: Scene) -> dict:
    """The ground plane and the backdrop as Lambertian rectangles with the background's pattern."""
    bg = scene.background
    out = {}
    T = mi.ScalarTransform4f
    ext = GROUND_EXTENT * C.scene_diagonal(scene)
    fp = np.asarray(scene.camera.focal_point, dtype=np.float64)

    def texture(u_size: float) -> dict:
        if bg.ground_style == "grass":
            # a float bitmap is taken as linear: the sRGB image converted here
            img = C.srgb_to_linear(C.grass_image(bg).astype(np.float64) / 255.0).astype(np.float32)
            tile = C.GRASS_TILE * bg.grass_scale
            return {"type": "bitmap", "bitmap": mi.Bitmap(np.ascontiguousarray(img)), "raw": True,
                    "to_uv": mi.ScalarTransform4f().scale([u_size / tile, u_size / tile, 1.0])}
        if bg.checker > 0:
            return {"type": "checkerboard", "color0": _rgb(_lin(bg.ground_color)),
                    "color1": _rgb(_lin(bg.ground_color2)),
                    "to_uv": mi.ScalarTransform4f().scale([u_size / (2 * bg.checker), u_size / (2 * bg.checker), 1.0])}
        return _rgb(_lin(bg.ground_color))

    if bg.ground_y is not None:
        out["ground"] = {"type": "rectangle",
                         "to_world": T().translate([fp[0], bg.ground_y, fp[2]]).rotate([1, 0, 0], -90).scale(ext),
                         "bsdf": {"type": "diffuse", "reflectance": texture(2 * ext)}}
    if bg.backdrop_z is not None:
        out["backdrop"] = {"type": "rectangle", "to_world": T().translate([fp[0], fp[1], bg.backdrop_z]).scale(ext),
                           "bsdf": {"type": "diffuse", "reflectance": texture(2 * ext)}}
    return out


def scene_dict(scene: Scene, width: int, height: int, quality: str = "draft", spp: int | None = None) -> dict:
    """The Mitsuba scene (a dict for ``mitsuba.load_dict``) of ``scene`` at that size
    (``spp``: samples per pixel, else the preset's)."""
    variant()
    import mitsuba as mi

    q = QUALITY[C.check_quality(quality)]
    spp = int(spp or q.spp)
    cam = scene.camera
    T = mi.ScalarTransform4f
    d: dict = {
        "type": "scene",
        "integrator": {"type": "volpath", "max_depth": q.max_depth, "rr_depth": RR_DEPTH},
        "sensor": {"type": "perspective", "fov": float(cam.view_angle), "fov_axis": "y",
                   "near_clip": 1e-3, "far_clip": 1e4,
                   "to_world": T().look_at(origin=list(map(float, cam.position)),
                                           target=list(map(float, cam.focal_point)),
                                           up=list(map(float, cam.view_up))),
                   "film": {"type": "hdrfilm", "width": int(width), "height": int(height),
                            "rfilter": {"type": "gaussian"}, "pixel_format": "rgb"},
                   "sampler": {"type": "independent", "sample_count": spp}},
        "sky": {"type": "envmap", "bitmap": mi.Bitmap(sky_map(scene)), "scale": 1.0},
    }
    for k, lt in enumerate(scene.lights):
        if lt.shadowless:               # a fill standing for the sky's light: the sky map is that light
            continue
        col = np.asarray(lt.color, dtype=np.float64) * lt.intensity
        if lt.kind == "directional":
            direction = np.asarray(cam.focal_point, float) - np.asarray(lt.position, float)
            d[f"light{k}"] = {"type": "directional", "direction": direction.tolist(),
                              "irradiance": _rgb(col * SUN_IRRADIANCE)}
        elif lt.kind == "point":
            r2 = float(np.sum((np.asarray(lt.position, float) - np.asarray(cam.focal_point, float)) ** 2))
            d[f"light{k}"] = {"type": "point", "position": list(map(float, lt.position)),
                              "intensity": _rgb(col * SUN_IRRADIANCE * r2)}
        else:
            raise UserError(f"Unknown light kind '{lt.kind}'; use 'point' or 'directional'.")
    waters = [m for m in scene.meshes if C.enabled(scene, m.name) and len(m.faces) and m.material.ior > 1.0
              and m.name != "outline"]
    volumes = [lay for lay in scene.volumes if C.enabled(scene, lay.name)
               and float(np.max(lay.density, initial=0.0)) * float(lay.extinction) > 0.0]
    white = [lay for lay in volumes if lay.name == "whitewater"]
    aerated = air = None
    if waters and white:
        # the white water in the water: the water's own interior (_aerated_water_medium); in the
        # air (the spray over the surface, the splats beyond the mesh) with the mist one medium
        # (_air_medium), the water's exterior, so that a ray that leaves the water goes on in it
        pts = np.concatenate([np.asarray(m.points, dtype=np.float64) for m in waters])
        wlo, whi = pts.min(axis=0), pts.max(axis=0)
        aerated = _aerated_water_medium(mi, waters[0].material, white[0], wlo, whi)
        air, d["air"] = _air_medium(mi, volumes, wlo, whi)
        if _inside(d["air"]["bounds"], cam.position):
            d["sensor"]["medium"] = air
        del d["air"]["bounds"]
    else:
        for v, layer in enumerate(volumes):
            d[f"volume{v}_{layer.name}"] = _volume(mi, layer)
    for m in scene.meshes:
        if not C.enabled(scene, m.name) or not len(m.faces):
            continue
        if m.material.ior > 1.0 and m.name != "outline":
            water = _water_medium(m.material)
            interior = aerated if aerated is not None else (mi.load_dict(water) if water else None)
            d[f"mesh_{m.name}"] = _mesh(mi, m, mi.load_dict(_water_bsdf(m.material)), interior=interior,
                                        exterior=air)
        else:
            d[f"mesh_{m.name}"] = _mesh(mi, m, mi.load_dict(_surface_bsdf(m.material)))
    for sp in scene.spheres:
        if not C.enabled(scene, sp.name):
            continue
        centres = np.asarray(sp.centers, dtype=np.float64).reshape(-1, 3)
        refr = sp.material.ior > 1.0
        bsdf = _water_bsdf(sp.material) if refr else _surface_bsdf(sp.material)
        water = _water_medium(sp.material) if refr else None
        for i, c in enumerate(centres):
            s = {"type": "sphere", "center": c.tolist(), "radius": float(sp.radius), "bsdf": bsdf}
            if water:
                s["interior"] = water
            d[f"sphere_{sp.name}_{i}"] = s
    d.update(_ground(mi, scene))
    return d


def render(scene: Scene, out_png: str | Path, *, width: int = C.DEFAULT_WIDTH, height: int = C.DEFAULT_HEIGHT,
           quality: str = "draft", progress: bool = False, spp: int | None = None, seed: int = 0) -> Path:
    """Path-trace ``scene`` into ``out_png`` (written by a temporary name and renamed).

    ``spp`` overrides the preset's samples per pixel and ``seed`` picks the
    random sequence (the error-against-time study of the backends uses
    both: a reference of another seed is independent of the image it
    scores)."""
    s_ = C.RenderSettings(width, height, quality)
    width, height = s_.width, s_.height
    out = C.check_output(out_png)
    variant()
    import mitsuba as mi

    spp = int(spp or QUALITY[quality].spp)
    if spp < 1:
        raise UserError(f"{spp} samples per pixel cannot make an image; give 1 or more.")
    loaded = mi.load_dict(scene_dict(scene, width, height, quality, spp))
    img = mi.render(loaded, spp=spp, seed=int(seed))
    rgb = np.asarray(mi.Bitmap(img).convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.Float32, srgb_gamma=True))
    rgb8 = np.round(np.clip(np.nan_to_num(rgb[..., :3], nan=0.0), 0.0, 1.0) * 255.0).astype(np.uint8)
    return C.save_png(rgb8, out)
