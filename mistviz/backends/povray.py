"""POV-Ray backend: a self-contained scene folder, rendered by the ``povray`` program.

For an output ``out.png`` it writes the folder ``out_pov/`` holding

``scene.pov``  the scene (POV-Ray 3.7 scene language),
``<layer>.df3`` each volume's density grid (``mist.df3``, ``whitewater.df3``; only for a drawn volume),
``grass.png``  the ground's texture (only for a grass ground),
``scene.ini``  image size, antialiasing and the quality settings,

so that ``cd out_pov && povray scene.ini`` renders ``image.png`` there by
itself. The quality settings are ``Declare=`` lines of ``scene.ini``; edit them
there (a ``Declare=`` on POV-Ray's command line does not override the ini's).
:func:`render` runs exactly that, on copies of these files in a fresh private
folder (so nothing else that lies in the scene folder is read), and renames
the image onto ``out.png``.

Mapping of the scene
--------------------
- Coordinates: scene ``(x, y, z)`` -> POV ``<x, y, z>``. POV-Ray is
  left-handed; the camera is given a negative ``right`` vector, which makes
  it right-handed, so that the image is not mirrored against the raster one
  (``+x`` to the right for a camera on ``+z`` looking down ``-z``). The vertical
  field of view sets ``direction = z * 0.5 / tan(fov / 2)`` with ``up = y``.
- Water (``ior > 1``): a colourless filtering surface with Fresnel reflection
  (``reflection { 0, 1 fresnel on }``, ``conserve_energy``) and a highlight,
  around an ``interior { ior 1.33 }`` that absorbs (and a faint ``bumps``
  ripple of its surface normal, :data:`WATER_RIPPLE`): POV-Ray's exponential
  fade (``fade_power 1001``) attenuates by ``exp(-(1 - fade_color) * s /
  fade_distance)`` over a path ``s``, so ``fade_distance = 1 / max(a)`` and
  ``fade_color = 1 - a / max(a)`` give the absorption coefficient ``a`` (1/m)
  of :attr:`mistviz.scenegraph.Material.absorption`. The slab is a ``mesh2`` with
  its point normals; beads are spheres of the same material. In a scene
  with white water the water is ``hollow``: that medium (the bubbles the
  water carries) lies inside it, and POV-Ray leaves a container's medium out
  inside a solid that is not hollow, so the bubbles under the pool's surface
  (where the jet plunges) were missing, which the raster draws. Without
  white water (the paper's look) the water stays solid: the mist is
  droplets in the air.
- Mist: ``media`` in a hollow box over the grid (an invisible surface:
  ``rgbt 1`` with no ambient, diffuse or specular, so that POV-Ray shoots no
  shadow rays where a ray crosses it), the density read from
  ``mist.df3`` (normalised to its maximum ``rho_max``, 16-bit). The physical
  scale is in the coefficients, ``sigma_t = extinction * rho_max`` (1/m) at
  the densest cell: Henyey-Greenstein single scattering ``scattering { 5,
  albedo * color * sigma_t eccentricity MIST_G }`` of the lights (POV-Ray's
  phase factor is :func:`mistviz.backends.common.hg_phase`), absorption
  ``(1 - albedo) * sigma_t`` (none for water drops), and an emission
  ``mist_ambient * sigma_t`` for the daylight scattered many times (see
  :func:`mistviz.backends.common.mist_radiance`). Without ``Mist_Lighting``
  the lights do not interact with the medium and the emission is the whole
  thick-mist radiance of ``mist_radiance`` at the mist's centre, as the
  raster draws it. Sampling: ``method 3`` (adaptive), ``Mist_Intervals``
  intervals of ``Mist_Samples`` samples, ``aa_level Mist_AA_Level``.
- Background: a sky sphere whose gradient runs from ``sky_bottom`` at the
  bottom of the image (with ``horizon``: at the horizon) to ``sky_top`` at
  its top, and checkered planes for the
  ground and the backdrop so that refraction shows; for ``ground_style =
  "grass"`` the ground is an ``image_map`` of the raster's grass texture
  (:func:`mistviz.backends.common.grass_image`, written as ``grass.png``
  into the scene folder), tiled the same way.
- A mesh layer that carries ``prisms`` (the structure) is drawn as POV-Ray
  prisms, exact solids: rays slip between the triangles of a mesh along
  its edges and showed its dark inside as dotted lines.
- Concrete (a material with ``grain``): a ``granite`` pigment between
  ``color * (1 - grain)`` and ``color * (1 + grain)`` and a faint
  ``granite`` bump, matte.
- A light with ``soft > 0`` (the sun) is an ``area_light`` disc
  (``circular orient``, ``Sun_Samples`` squared samples, adaptive from the corners) of that
  angular diameter, placed ``SOFT_LIGHT_DISTANCE`` scene diagonals away in
  the light's direction: its shadows have soft edges (with ``Sun_Samples``
  1, as in the draft, a point light there: hard edges). The structure casts
  shadows; the water does not (``Water_Shadows``).
- Colours of the scene are display (sRGB) values, given as ``srgb``; POV-Ray
  shades in linear light (``assumed_gamma 1``) and writes sRGB PNGs.

Nothing of OpenGL is imported here.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import struct
import subprocess
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.errors import UserError

from ..scenegraph import Background, Material, MeshLayer, Scene, SphereLayer, VolumeLayer
from . import common as C

INSTALL_HINT = "POV-Ray is not installed; install it with: sudo apt-get install povray"
SOFT_LIGHT_DISTANCE = 50.0   # scene diagonals from the focal point to a soft (area) light
GRASS_IMAGE = "grass.png"    # the grass texture in the scene folder
DISPLAY_GAMMA = 2.2  # display fractions -> linear finish coefficients
#: the water's surface ripple: a ``bumps`` normal perturbation of this depth, its
#: noise scaled to these multiples of the particle diameter d in x, y and z. The
#: slab is its outline extruded along z, so without it every wave of the outline
#: is a straight ridge across the depth and the sky's reflection runs in straight
#: streaks across the sheet. Short across the span and long in the plane, the
#: noise tilts the normals mostly along z: the side walls' reflections vary
#: across the span (streaks along the flow, as a nappe shows them) while the flat
#: end caps, whose normals are z, hardly change. The reconstructed ``surface``
#: layer varies across the span by itself and has no ripple: on its curved
#: sheet the noise read as flutes along the flow.
WATER_RIPPLE = 0.12
WATER_RIPPLE_SCALE = (10.0, 10.0, 2.0)


@dataclass(frozen=True)
class Quality:
    """POV-Ray settings of one preset.

    Attributes
    ----------
    antialias : adaptive supersampling on or off (``+A``).
    aa_threshold : colour difference that triggers supersampling (``+A0.x``).
    aa_depth : supersampling recursion depth (``+R``), up to ``depth^2`` rays.
    media_intervals : intervals each ray through the mist is split into
        (``intervals``; adaptive sampling, ``method 3``, inside each).
    media_samples : samples in each interval (``samples``). Too few
        over-estimate the extinction of a peaked density (one interval of 10
        samples gives 14 % too much optical depth through a Gaussian blob)
        or step over a small cloud.
    media_aa_level : depth of the adaptive subdivision between two samples
        that differ (``aa_level``, up to ``2^level`` more samples there).
    max_trace_level : reflection/refraction depth before a ray stops.
    water_shadows : whether the water casts (filtered) shadows; shadow rays
        through thousands of beads and a large slab mesh cost about as much as
        the camera rays.
    mist_lighting : whether the lights scatter in the mist (Henyey-Greenstein
        single scattering, a light ray per light and media sample) and the
        mist casts shadows; without it the mist emits the radiance of
        :func:`mistviz.backends.common.mist_radiance` at its centre, as the
        raster one does.
    sun_samples : rows and columns of the area light of a soft light (the
        sun's soft shadows), sampled adaptively; 1: a point light (hard
        shadows, a shadow ray per light where an area light casts 4 or more).
    """

    antialias: bool
    aa_threshold: float
    aa_depth: int
    media_intervals: int
    media_samples: int
    max_trace_level: int
    water_shadows: bool = True
    mist_lighting: bool = True
    sun_samples: int = 5
    media_aa_level: int = 3

    def declares(self) -> dict[str, int | float]:
        """The values ``scene.pov`` reads (``Declare=`` lines of ``scene.ini``)."""
        return {"Max_Trace": self.max_trace_level, "Mist_Intervals": self.media_intervals,
                "Mist_Samples": self.media_samples, "Mist_AA_Level": self.media_aa_level,
                "Water_Shadows": int(self.water_shadows),
                "Mist_Lighting": int(self.mist_lighting), "Sun_Samples": self.sun_samples}


# Chosen from benchmarks/bench_povray_quality.py (falling-water frame, 240x135,
# error against a reference with antialiasing 0.1/3 and the lights scattered
# in the mist at 60 x 3 media samples; table in benchmarks/out/povray_quality.txt).
# Media samples far apart make the cores of the clouds too bright (an interval
# does not attenuate its own emission): 2 x 5 saturates them, 20 x 3 keeps
# them within a few per cent, 40 x 3 within one or two. Scattering the lights
# sample by sample gives the image of the emission of the lit colour to a grey
# level (the lights reach the mist unattenuated) for 4 to 6 times the time,
# beyond two minutes at 1920x1080, so neither preset does it; the shadows of
# the colourless water are faint but triple the cost on a dam break's splash.
# draft: no antialiasing, 10 media intervals, a point sun (hard shadows) and
# 4 trace levels, over the mist grid cut to what its DF3 keeps (crop_volume):
# at 1920x1080 on the falling-water frame 0.72 of the POV-Ray CPU time of
# 20 intervals, an area sun of 3 x 3 and 5 levels, and 10 intervals 0.85 of the
# CPU time of 14 (benchmarks/bench_render.py --against); the mist's clouds a
# little brighter at their cores and edges (raster/POV-Ray mist brightness 0.863
# at 10 intervals, 0.872 at 14, 0.883 at 20, gallery/compare_raster_povray.py),
# the shadows sharp. final: antialiasing 0.1 at depth 2 (depth 3 costs twice as
# much on splashing water, whose refraction triggers supersampling almost
# everywhere), 20 x 3, the sun's soft shadows. 20 media intervals instead of 40
# (with the white water inside the water every ray through the sheet is a media
# ray): at 480x270, against 40, a mean difference of 0.08, 0.11 and 0.09 grey
# levels (SSIM 0.9997, 0.9994, 0.9995) on the quick_pool, paper and stepped
# spillway frames, for 0.52, 0.70 and 0.56 of POV-Ray's CPU time; 14 intervals
# saved little more (0.68 and 0.55) at 0.14-0.20 levels, an antialiasing
# threshold of 0.2 0.94 of it at 0.23 levels and a 4 x 4 sun nothing
# measurable (user and system seconds of POV-Ray, which other work on the
# machine moves less than the wall). Trace levels: a ray that enters the thin
# nappe at a grazing angle is reflected inside it (total internal
# reflection) many times before it leaves, and a ray stopped by the level comes
# out black: on the quick_pool frame at t = 3 s seen without its white water
# (640x360), the draft at 4 levels left 1,236 black pixels along the nappe, at
# 16 two; the final at 10 levels 359, at 40 none, for about the same time
# (adc_bailout ends the rays that no longer add light).
QUALITY = {
    "draft": Quality(antialias=False, aa_threshold=0.3, aa_depth=2, media_intervals=10,
                     media_samples=3, max_trace_level=16, water_shadows=False,
                     mist_lighting=False, sun_samples=1, media_aa_level=3),
    "final": Quality(antialias=True, aa_threshold=0.1, aa_depth=2, media_intervals=20,
                     media_samples=3, max_trace_level=40, water_shadows=False,
                     mist_lighting=False, sun_samples=6, media_aa_level=3),
}


# ------------------------------------------------- backend protocol (mistviz.backends)

OPTIONS = ("timeout_s", "progress", "threads")
KEEPS_SCENE_FOLDER = True


def unavailable_reason() -> str | None:
    """None when the ``povray`` program is on the PATH, else the install sentence."""
    return None if shutil.which("povray") is not None else INSTALL_HINT


def available() -> bool:
    return unavailable_reason() is None


def povray_executable() -> str:
    """Path of the ``povray`` program; :class:`UserError` when it is missing."""
    exe = shutil.which("povray")
    if exe is None:
        raise UserError(INSTALL_HINT)
    return exe


def scene_folder(out_png: str | Path) -> Path:
    """The scene folder that belongs to an output image: ``out.png`` -> ``out_pov/``."""
    out = Path(out_png)
    return out.with_name(out.stem + "_pov")


# ---------------------------------------------------------------- formatting

def _f(x: float) -> str:
    return f"{float(x):.7g}"


def _v(v) -> str:
    return "<" + ", ".join(_f(x) for x in v) + ">"


def _srgb(c) -> str:
    return "srgb " + _v(c)


def _lin(x: float) -> float:
    """A display-space fraction as the linear coefficient that looks the same."""
    return float(x) ** DISPLAY_GAMMA


def _vectors(arr: np.ndarray, per_line: int = 4) -> str:
    rows = [_v(p) for p in np.asarray(arr, dtype=np.float64)]
    lines = [", ".join(rows[i:i + per_line]) for i in range(0, len(rows), per_line)]
    return ",\n    ".join(lines)


def _ivectors(arr: np.ndarray, per_line: int = 6) -> str:
    rows = ["<%d, %d, %d>" % tuple(int(i) for i in f) for f in np.asarray(arr)]
    lines = [", ".join(rows[i:i + per_line]) for i in range(0, len(rows), per_line)]
    return ",\n    ".join(lines)


# ---------------------------------------------------------------- pieces

def _camera(scene: Scene, width: int, height: int) -> str:
    cam = scene.camera
    aspect = width / height
    dlen = 0.5 / np.tan(np.radians(cam.view_angle) / 2.0)
    return (f"camera {{\n  perspective\n  location {_v(cam.position)}\n"
            f"  right -x * {_f(aspect)}\n  up y\n  direction z * {_f(dlen)}\n"
            f"  sky {_v(cam.view_up)}\n  look_at {_v(cam.focal_point)}\n}}\n")


def _lights(scene: Scene) -> str:
    cam = scene.camera
    if not scene.lights:
        return f"light_source {{ {_v(cam.position)} color rgb 1 }}\n"
    out = []
    for lt in scene.lights:
        if lt.kind not in ("point", "directional"):
            raise UserError(f"Unknown light kind '{lt.kind}'; use 'point' or 'directional'.")
        col = np.asarray(lt.color) * lt.intensity
        pos = np.asarray(lt.position, dtype=np.float64)
        extra = f" parallel point_at {_v(cam.focal_point)}" if lt.kind == "directional" else ""
        if lt.soft > 0:
            # a disc of the light's angular diameter, far away in its direction
            c = np.asarray(cam.focal_point, dtype=np.float64)
            ray = pos - c
            dist = SOFT_LIGHT_DISTANCE * C.scene_diagonal(scene)
            pos = c + ray / max(np.linalg.norm(ray), 1e-300) * dist if lt.kind == "directional" else pos
            size = 2.0 * np.linalg.norm(pos - c) * np.tan(np.radians(lt.soft) / 2.0)
            extra = (f"\n  #if (Sun_Samples > 1) area_light <{_f(size)}, 0, 0>, <0, 0, {_f(size)}>, "
                     f"Sun_Samples, Sun_Samples adaptive 0 circular orient #end")
        if lt.shadowless:
            extra += " shadowless"
        out.append(f"light_source {{ {_v(pos)} color rgb {_v(col)}{extra}\n"
                   f"  #if (!Mist_Lighting) media_interaction off #end }}")
    return "\n".join(out) + "\n"


def _checker_pigment(bg: Background, shift: str) -> str:
    if bg.checker <= 0.0:
        return f"pigment {{ {_srgb(bg.ground_color)} }}"
    return (f"pigment {{ checker {_srgb(bg.ground_color)}, {_srgb(bg.ground_color2)}\n"
            f"    scale {_f(bg.checker)} translate {shift} }}")


def _background(scene: Scene) -> str:
    bg = scene.background
    e0, e1 = C.sky_elevations(scene.camera)
    if bg.horizon:          # linear in elevation from the horizon to the top of the image
        e0 = 0.0 if e1 > 1e-6 else e1 - 1e-6
    span = max(e1 - e0, 1e-6)
    out = [f"sky_sphere {{\n  pigment {{\n    function {{ min(0.99999, max(0, (y - ({_f(e0)})) / "
           f"{_f(span)})) }}\n    color_map {{ [0 {_srgb(bg.sky_bottom)}] [1 {_srgb(bg.sky_top)}] }}\n"
           f"  }}\n}}\n"]
    amb = _lin(C.GROUND_AMBIENT)
    fin = f"finish {{ ambient {_f(amb)} diffuse {_f(1.0 - amb)} specular 0 }}"
    c = bg.checker
    # the planes lie in the middle of a checker cell along their normal, so that
    # the colour is (floor(a / c) + floor(b / c)) mod 2 on them, as in the raster
    if bg.ground_y is not None and bg.ground_style == "grass":
        # the raster's image (GRASS_IMAGE, written beside scene.pov): the x-y unit square of an
        # image_map turned onto x-z (image bottom at z = 0, top towards +z) and scaled to a tile
        tile = C.GRASS_TILE * bg.grass_scale
        out.append(f"plane {{ y, {_f(bg.ground_y)}\n"
                   f"  pigment {{ image_map {{ png \"{GRASS_IMAGE}\" gamma srgb interpolate 2 }}\n"
                   f"    rotate x * 90 scale {_f(tile)} }}\n  {fin}\n}}\n")
    elif bg.ground_y is not None:
        shift = _v((0.0, bg.ground_y - 0.5 * c, 0.0)) if c > 0 else "0"
        out.append(f"plane {{ y, {_f(bg.ground_y)}\n  {_checker_pigment(bg, shift)}\n  {fin}\n}}\n")
    if bg.backdrop_z is not None:
        shift = _v((0.0, 0.0, bg.backdrop_z - 0.5 * c)) if c > 0 else "0"
        out.append(f"plane {{ z, {_f(bg.backdrop_z)}\n  {_checker_pigment(bg, shift)}\n  {fin}\n}}\n")
    return "".join(out)


def _refracts(layer) -> bool:
    """Whether a layer is drawn as a refracting solid: an ``ior > 1`` material on a
    closed body. The ``outline`` layer is a flat preview sheet at z = 0, drawn as
    a plain translucent surface (a sheet of no thickness cannot refract)."""
    return layer.material.ior > 1.0 and layer.name != "outline"


def _material(name: str, mat: Material, refracting: bool = True, d: float | None = None) -> str:
    rough = 1.0 / max(float(mat.specular_power), 1.0)
    if refracting and mat.ior > 1.0:
        a = np.asarray(mat.absorption, dtype=np.float64)
        fade = ""
        if np.max(a) > 0.0:
            fd = 1.0 / float(np.max(a))
            fade = (f"\n    fade_power 1001 fade_distance {_f(fd)} "
                    f"fade_color rgb {_v(1.0 - a * fd)}")
        ripple = ""
        if d is not None and d > 0 and WATER_RIPPLE > 0:
            sc = np.asarray(WATER_RIPPLE_SCALE, dtype=np.float64) * float(d)
            ripple = f"    normal {{ bumps {_f(WATER_RIPPLE)} scale {_v(sc)} }}\n"
        return (f"#declare {name} = material {{\n"
                f"  texture {{\n    pigment {{ rgbf <1, 1, 1, 1> }}\n{ripple}"
                f"    finish {{ ambient 0 diffuse 0 specular {_f(mat.specular)} roughness {_f(rough)}\n"
                f"      reflection {{ 0, 1 fresnel on }} conserve_energy }}\n  }}\n"
                f"  interior {{ ior {_f(mat.ior)}{fade} }}\n}}\n")
    amb = _lin(C.SURFACE_AMBIENT)
    if mat.grain > 0:
        c = np.asarray(mat.color, dtype=np.float64)
        g = float(mat.grain)
        return (f"#declare {name} = material {{\n"
                f"  texture {{\n    pigment {{ granite color_map {{ [0 {_srgb(np.clip(c * (1 - g), 0, 1))}] "
                f"[1 {_srgb(np.clip(c * (1 + g), 0, 1))}] }} scale 0.3 }}\n"
                f"    normal {{ granite {_f(0.5 * g)} scale 0.05 }}\n"
                f"    finish {{ ambient {_f(amb)} diffuse {_f(0.85)} specular {_f(mat.specular)} "
                f"roughness {_f(rough)} }}\n  }}\n}}\n")
    return (f"#declare {name} = material {{\n"
            f"  texture {{\n    pigment {{ srgbt <{', '.join(_f(x) for x in mat.color)}, "
            f"{_f(1.0 - mat.opacity)}> }}\n"
            f"    finish {{ ambient {_f(amb)} diffuse {_f(0.85)} specular {_f(mat.specular)} "
            f"roughness {_f(rough)} }}\n  }}\n}}\n")


def _mesh(layer: MeshLayer, mat_name: str, hollow: bool = False) -> str:
    pts = np.asarray(layer.points, dtype=np.float64)
    faces = np.asarray(layer.faces, dtype=np.int64)
    parts = [f"// layer {layer.name}: {len(pts)} vertices, {len(faces)} triangles\n",
             f"mesh2 {{\n  vertex_vectors {{ {len(pts)},\n    {_vectors(pts)}\n  }}\n"]
    if layer.normals is not None:
        parts.append(f"  normal_vectors {{ {len(pts)},\n    {_vectors(layer.normals)}\n  }}\n")
    parts.append(f"  face_indices {{ {len(faces)},\n    {_ivectors(faces)}\n  }}\n")
    if _refracts(layer):
        parts.append("  inside_vector <0, 0, 1>\n")
    parts.append(f"  material {{ {mat_name} }}\n")
    if _refracts(layer):
        parts.append(("  hollow\n" if hollow else "") + "  #if (!Water_Shadows) no_shadow #end\n")
    parts.append("}\n")
    return "".join(parts)


def _prisms(layer: MeshLayer, mat_name: str) -> str:
    """A mesh layer's ``prisms`` as POV-Ray prisms: exact solids, no cracks between triangles.

    A ``prism`` sweeps points ``<u, v>`` of its x-z plane along y; the matrix
    swaps y and z, so ``<x, y>`` sweeps along z from ``z0`` to ``z1``. Holes are
    further closed rings (even-odd rule). The material is given in world space.
    """
    parts = [f"// layer {layer.name}: {len(layer.prisms)} prisms\nunion {{\n"]
    for ext, holes, z0, z1 in layer.prisms:
        rings = [np.asarray(r, dtype=np.float64) for r in [ext, *holes]]
        pts = np.concatenate([np.vstack([r, r[:1]]) for r in rings])
        body = ", ".join("<" + _f(x) + ", " + _f(y) + ">" for x, y in pts)
        parts.append(f"  prism {{ linear_sweep linear_spline {_f(z0)}, {_f(z1)}, {len(pts)},\n"
                     f"    {body}\n    matrix <1, 0, 0, 0, 0, 1, 0, 1, 0, 0, 0, 0> }}\n")
    parts.append(f"  material {{ {mat_name} }}\n}}\n")
    return "".join(parts)


def _spheres(layer: SphereLayer, mat_name: str, hollow: bool = False) -> str:
    centers = np.asarray(layer.centers, dtype=np.float64).reshape(-1, 3)
    r = _f(layer.radius)
    body = "\n".join(f"  sphere {{ {_v(c)}, {r} }}" for c in centers)
    wrap = "union" if len(centers) > 1 else "object"
    if len(centers) == 1:
        body = f"  sphere {{ {_v(centers[0])}, {r} }}"
    hol = "  hollow\n" if hollow and layer.material.ior > 1.0 else ""
    return (f"// layer {layer.name}: {len(centers)} spheres\n"
            f"{wrap} {{\n{body}\n  material {{ {mat_name} }}\n{hol}"
            f"  #if (!Water_Shadows) no_shadow #end\n}}\n")


def write_df3(path: str | Path, density: np.ndarray) -> float:
    """Write a density grid (nx, ny, nz) as a 16-bit DF3 file, normalised to its maximum.

    DF3: a big-endian header of three uint16 sizes (nx, ny, nz), then the voxels
    as big-endian unsigned integers, x varying fastest, then y, then z; POV-Ray
    maps the grid onto the unit cube and reads ``value / 65535``. Returns the
    maximum (the scale the values were divided by).
    """
    rho = np.asarray(density, dtype=np.float64)
    if rho.ndim != 3 or min(rho.shape) < 1 or max(rho.shape) > 65535:
        raise ValueError(f"a DF3 grid must be 3-D with sizes 1..65535, got shape {rho.shape}")
    rmax = float(rho.max()) if rho.size else 0.0
    scaled = np.zeros_like(rho) if rmax <= 0.0 else np.clip(rho / rmax, 0.0, 1.0)
    voxels = np.round(scaled * 65535.0).astype(">u2").transpose(2, 1, 0)  # z, y, x (x fastest)
    from sim.io import atomic_path

    with atomic_path(path, suffix=".df3") as tmp:
        with open(tmp, "wb") as fh:
            fh.write(struct.pack(">3H", *rho.shape))
            fh.write(np.ascontiguousarray(voxels).tobytes())
        C.publish_mode(tmp)
    return rmax


def read_df3(path: str | Path) -> np.ndarray:
    """Read a 16-bit DF3 file back as (nx, ny, nz) values in [0, 1]."""
    raw = Path(path).read_bytes()
    nx, ny, nz = struct.unpack(">3H", raw[:6])
    vox = np.frombuffer(raw[6:], dtype=">u2").reshape(nz, ny, nx).transpose(2, 1, 0)
    return vox.astype(np.float64) / 65535.0


def _water_extent(scene: Scene) -> tuple[np.ndarray, np.ndarray] | None:
    """Bounding box of the drawn refracting meshes and spheres, or None."""
    pts = [np.asarray(m.points, dtype=np.float64) for m in scene.meshes
           if C.enabled(scene, m.name) and _refracts(m) and len(m.points)]
    for sp in scene.spheres:
        c = np.asarray(sp.centers, dtype=np.float64).reshape(-1, 3)
        if C.enabled(scene, sp.name) and sp.material.ior > 1.0 and len(c):
            pts += [c - sp.radius, c + sp.radius]
    if not pts:
        return None
    allp = np.concatenate(pts)
    return allp.min(axis=0), allp.max(axis=0)


def _media(scene: Scene, layer: VolumeLayer, df3_name: str, rmax: float) -> str:
    """A scattering medium over the grid, the DF3's unit cube scaled onto it.

    The container box must not cut through the water: a ray inside the water
    that crosses a face of the box (whose interior has ``ior 1``) would be
    refracted and totally reflected there, and the water goes black. The box
    therefore spans the grid and all the refracting objects, with a margin;
    outside its unit cube the DF3 pattern is zero, so the medium stays where
    the grid is.

    With ``interpolate 1`` (trilinear) POV-Ray 3.7 places voxel ``j`` of ``m`` at
    ``j / m`` of the unit cube and interpolates the last voxel towards the first
    (it wraps). The DF3 therefore holds the grid padded with one empty cell on
    every side (``m = n + 2``, see :func:`write_scene`), and the cube spans
    ``origin - spacing`` to ``origin + (n + 1) * spacing``: cell ``i`` lands on
    ``origin + i * spacing`` and the density falls to zero one cell outside."""
    o = np.asarray(layer.origin, dtype=np.float64)
    s = np.asarray(layer.spacing, dtype=np.float64)
    n = np.asarray(layer.shape, dtype=np.float64)
    lo = o - s
    size = (n + 2.0) * s
    box_lo, box_hi = lo.copy(), lo + size
    water = _water_extent(scene)
    if water is not None:
        box_lo, box_hi = np.minimum(box_lo, water[0]), np.maximum(box_hi, water[1])
    margin = 0.01 * float(np.linalg.norm(box_hi - box_lo)) + 1e-6
    box_lo, box_hi = box_lo - margin, box_hi + margin
    mat = layer.material
    sigma_t = float(layer.extinction) * rmax                       # 1/m at the densest cell
    albedo = C.mist_albedo(mat)
    colour = C.srgb_to_linear(mat.color)
    emis_lit = C.mist_ambient(mat) * sigma_t
    emis_unlit = C.mist_radiance(scene, mat, C.mist_centre(layer)) * sigma_t
    media = (f"media {{\n"
             f"    method 3 intervals Mist_Intervals samples Mist_Samples aa_level Mist_AA_Level "
            f"aa_threshold 0.05\n"
            f"    scattering {{ 5, rgb {_v(albedo * colour * sigma_t)} eccentricity {_f(C.MIST_G)}\n"
            f"      extinction {_f(1.0)} }}\n"
            f"    absorption rgb {_v(sigma_t * (1.0 - albedo * colour))}\n"
            f"    #if (Mist_Lighting) emission rgb {_v(emis_lit)}\n"
            f"    #else emission rgb {_v(emis_unlit)} #end\n"
            f"    density {{ density_file df3 \"{df3_name}\" interpolate 1\n"
             f"      scale {_v(size)} translate {_v(lo)} }}\n  }}")
    return (f"// layer {layer.name}: {layer.shape} cells, peak extinction {_f(sigma_t)} 1/m\n"
            f"light_group {{\n{_mist_lights(scene)}"
            f"box {{ {_v(box_lo)}, {_v(box_hi)}\n  hollow\n"
            f"  pigment {{ rgbt 1 }} finish {{ ambient 0 diffuse 0 specular 0 }}\n"
            f"  interior {{ {media} }}\n  no_shadow\n}}\n  global_lights off\n}}\n")


def _mist_lights(scene: Scene) -> str:
    """The lights of the mist's ``light_group``: the scene's lights (a headlight at
    the camera if it has none), scattered in the medium only under
    ``Mist_Lighting``.

    The group's ``global_lights off`` keeps the scene's own lights out of the
    medium and these out of the rest of the scene; a media sample's light ray
    then costs an eighth of what the scene's lights cost (falling-water frame,
    240x135, 10 x 3 samples: 1.6 against 13.6 CPU seconds). The lights must
    cast shadows: POV-Ray's ``shadowless`` lights do not scatter in media.
    """
    cam = scene.camera
    out = []
    if not scene.lights:
        out.append(f"  light_source {{ {_v(cam.position)} color rgb 1\n"
                   f"    #if (!Mist_Lighting) media_interaction off #end }}\n")
    for lt in scene.lights:
        col = np.asarray(lt.color) * lt.intensity
        extra = f" parallel point_at {_v(cam.focal_point)}" if lt.kind == "directional" else ""
        out.append(f"  light_source {{ {_v(lt.position)} color rgb {_v(col)}{extra}\n"
                   f"    #if (!Mist_Lighting) media_interaction off #end }}\n")
    return "".join(out)


def scene_text(scene: Scene, width: int, height: int, df3: dict[str, float] | None = None) -> str:
    """The ``scene.pov`` text; ``df3`` maps each drawn volume's DF3 file name to its
    density maximum (written beside it by :func:`write_scene`)."""
    defaults = "".join(f"#ifndef ({k}) #declare {k} = {v}; #end\n"
                       for k, v in QUALITY["final"].declares().items())
    from sim.version import describe

    # a ray crosses the two faces of each mist container on top of the water's
    # surfaces; each crossing takes a trace level, and a ray out of levels is
    # black, so the water would darken where a mist box surrounds it
    boxes = f" + {2 * len(df3)}" if df3 else ""
    head = (f"// Written by mistviz.backends.povray of {describe()}; render with: povray scene.ini\n"
            "// The quality settings come from scene.ini (Declare=...); these are the defaults.\n"
            "#version 3.7;\n" + defaults +
            f"global_settings {{ assumed_gamma 1.0 max_trace_level Max_Trace{boxes} adc_bailout 1/255\n"
            "  ambient_light rgb 1 }\n\n")
    parts = [head, _camera(scene, width, height), _lights(scene), "\n", _background(scene)]
    # the white water's bubbles lie inside the water: a hollow water lets POV-Ray draw them there
    hollow = any(v.name == "whitewater" for v in scene.volumes if C.enabled(scene, v.name))
    k = 0
    for layer in scene.meshes:
        if C.enabled(scene, layer.name) and len(layer.faces):
            name = f"M_{layer.name}_{k}"
            shape = _prisms if layer.prisms and not _refracts(layer) else _mesh
            ripple_d = None if layer.name == "surface" else scene.d      # see WATER_RIPPLE
            body = _mesh(layer, name, hollow) if shape is _mesh else shape(layer, name)
            parts += ["\n", _material(name, layer.material, _refracts(layer), ripple_d), body]
            k += 1
    for layer in scene.spheres:
        if C.enabled(scene, layer.name) and len(np.asarray(layer.centers).reshape(-1, 3)):
            name = f"M_{layer.name}_{k}"
            parts += ["\n", _material(name, layer.material, d=scene.d), _spheres(layer, name, hollow)]
            k += 1
    for fname, (layer, rmax) in (df3 or {}).items():
        parts += ["\n", _media(scene, layer, fname, rmax)]
    return "".join(parts)


def ini_text(width: int, height: int, q: Quality) -> str:
    """The ``scene.ini`` text: image, antialiasing and the scene's quality declares."""
    lines = ["; Written by mistviz.backends.povray: povray scene.ini",
             "Input_File_Name=scene.pov", "Output_File_Name=image.png", "Output_File_Type=N",
             "Output_Alpha=off", "Bits_Per_Color=8", "File_Gamma=sRGB",
             f"Width={width}", f"Height={height}", "Display=off", "Pause_When_Done=off",
             "Verbose=on", "Jitter=off",
             f"Antialias={'on' if q.antialias else 'off'}",
             f"Antialias_Threshold={q.aa_threshold}", f"Antialias_Depth={q.aa_depth}",
             "Sampling_Method=1"]
    lines += [f"Declare={k}={v}" for k, v in q.declares().items()]
    return "\n".join(lines) + "\n"


def write_scene(scene: Scene, folder: str | Path, *, width: int = C.DEFAULT_WIDTH, height: int = C.DEFAULT_HEIGHT,
                quality: str = "draft", settings: Quality | None = None) -> Path:
    """Write ``scene.pov``, ``mist.df3`` (when a mist is drawn) and ``scene.ini`` into
    ``folder``; returns the path of ``scene.ini``. ``settings`` overrides the preset."""
    from sim.io import write_text_atomic

    s_ = C.RenderSettings(width, height, quality)
    width, height = s_.width, s_.height
    from sim.io import output_folder

    folder = output_folder(folder, "scene folder")
    df3: dict[str, tuple[VolumeLayer, float]] = {}
    drawn = [C.crop_volume(v) for v in scene.volumes
             if C.enabled(scene, v.name) and np.size(v.density) and np.any(np.asarray(v.density) > 0)]
    for i, layer in enumerate(drawn):
        fname = f"{layer.name}.df3" if layer.name.isidentifier() else f"volume_{i}.df3"
        if fname in df3:
            fname = f"{layer.name}_{i}.df3"
        padded = np.pad(np.asarray(layer.density, dtype=np.float64), 1)  # see _media
        df3[fname] = (layer, write_df3(folder / fname, padded))
    for stale in folder.glob("*.df3"):
        if stale.name not in df3:
            stale.unlink()
    if scene.background.ground_y is not None and scene.background.ground_style == "grass":
        C.save_png(C.grass_image(scene.background), folder / GRASS_IMAGE)
    else:
        (folder / GRASS_IMAGE).unlink(missing_ok=True)
    ini = ini_text(width, height, settings if settings is not None else QUALITY[quality])
    for name, text in (("scene.pov", scene_text(scene, width, height, df3)), ("scene.ini", ini)):
        write_text_atomic(folder / name, text)
        C.publish_mode(folder / name)
    return folder / "scene.ini"


_PROGRESS = re.compile(rb"Rendered (\d+) of (\d+) pixels")


def _die_with_parent() -> None:
    """In the child before exec: get SIGKILL when the Python process dies (Linux
    ``prctl(PR_SET_PDEATHSIG)``), so that a killed render leaves no POV-Ray."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, 9)   # PR_SET_PDEATHSIG, SIGKILL
    except (OSError, AttributeError):
        pass


def _kill_group(proc: subprocess.Popen) -> None:
    """End POV-Ray and everything it started (its own process group)."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        pass


class _TermAsInterrupt:
    """While POV-Ray runs, SIGTERM raises ``KeyboardInterrupt`` in the main thread
    (Python's default for it is to die at once, skipping the clean-up)."""

    def __enter__(self):
        self.old = None
        if threading.current_thread() is threading.main_thread():
            self.old = signal.signal(signal.SIGTERM, self._raise)
        return self

    @staticmethod
    def _raise(signum, frame):
        raise KeyboardInterrupt

    def __exit__(self, *exc):
        if self.old is not None:
            signal.signal(signal.SIGTERM, self.old)
        return False


#: what a render's private folder holds besides the scene files: POV-Ray's
#: user-level configuration with the I/O restriction (reading and writing only
#: inside the folder) and an ini of its own, so that no povray.ini of the
#: scene folder, the current folder or the home folder is read
_CONF = """[File I/O Security]
restricted

[Shellout Security]
forbidden-shellouts

[Permitted Paths]
read = /usr/share/povray-3.7
read+write = {folder}
"""


def _private_folder(folder: Path, parent: Path) -> Path:
    """A fresh folder (mode 0700) beside the output with only the scene files of
    ``folder`` (``scene.pov``, ``scene.ini``, ``mist*.df3``, ``grass.png``) and the
    configuration above; POV-Ray runs there, never in a folder someone else
    may have written into (it reads ``povray.ini`` and includes from its
    working folder)."""
    import tempfile

    _clean_stale(parent)
    work = Path(tempfile.mkdtemp(prefix=f".pov-{os.getpid()}@{_host()}@", dir=parent))
    files = [folder / "scene.pov", folder / "scene.ini", *sorted(folder.glob("*.df3"))]
    if (folder / GRASS_IMAGE).is_file():
        files.append(folder / GRASS_IMAGE)
    for f in files:
        shutil.copyfile(f, work / f.name)
    conf = work / ".povray" / "3.7"
    conf.mkdir(parents=True)
    (conf / "povray.conf").write_text(_CONF.format(folder=work))
    (work / "povray.ini").write_text("Library_Path=/usr/share/povray-3.7/include\n")
    return work


def _host() -> str:
    import socket

    return re.sub(r"[^A-Za-z0-9.-]", "_", socket.gethostname()) or "host"


def _clean_stale(parent: Path) -> None:
    """Remove private folders left by renders of this host whose process no longer
    exists (a folder shared by several hosts, as Dask workers on a cluster may share
    one, keeps the other hosts' folders: their processes cannot be seen from here)."""
    host = _host()
    for d in parent.glob(".pov-*@*@*"):
        m = re.fullmatch(r"\.pov-(\d+)@(.+)@.*", d.name)
        if m is None or m.group(2) != host:
            continue
        pid = int(m.group(1))
        if pid != os.getpid() and not Path(f"/proc/{pid}").exists():
            shutil.rmtree(d, ignore_errors=True)


def run_povray(folder: str | Path, output_name: str = "image.png", *, timeout_s: float | None = None,
               progress: bool = False, threads: int | None = None, home: str | Path | None = None) -> dict:
    """Run ``povray scene.ini +O<output_name>`` in ``folder``; returns timings.

    POV-Ray runs in its own process group (``start_new_session``) and dies with
    this process (``PR_SET_PDEATHSIG``); on every way out of this function
    (done, failed, timed out, interrupted) the whole group is ended. With
    ``home``, ``HOME`` and ``POVINI`` point into that folder (see
    :func:`_private_folder`).

    Raises :class:`UserError` when POV-Ray is missing or runs past ``timeout_s``,
    and :class:`RuntimeError` with the end of its messages when it fails.
    """
    exe = povray_executable()
    folder = Path(folder)
    cmd = [exe, "scene.ini", f"+O{output_name}"]
    if threads:
        cmd.append(f"+WT{int(threads)}")
    env = {**os.environ, "POV_NO_DISPLAY": "1"}
    if home is not None:
        env.update(HOME=str(home), POVINI=str(Path(home) / "povray.ini"))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=100, unit="%", desc="POV-Ray", leave=False)
    t0 = time.perf_counter()
    chunks: list[bytes] = []
    with _TermAsInterrupt():
        proc = subprocess.Popen(cmd, cwd=folder, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, env=env, start_new_session=True,
                                preexec_fn=_die_with_parent)

        def pump() -> None:
            done = 0
            for chunk in iter(lambda: proc.stderr.read1(4096), b""):
                chunks.append(chunk)
                if bar is not None:
                    hits = _PROGRESS.findall(chunk)
                    if hits:
                        a, b = (int(x) for x in hits[-1])
                        pct = int(100 * a / max(b, 1))
                        if pct > done:
                            bar.update(pct - done)
                            done = pct

        reader = threading.Thread(target=pump, daemon=True)
        reader.start()
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise UserError(f"POV-Ray did not finish within {timeout_s:g} s; use --quality draft, a "
                            f"smaller image or a longer timeout.") from None
        finally:
            _kill_group(proc)
            reader.join(timeout=5)
            proc.stdout.close()
            proc.stderr.close()
            if bar is not None:
                bar.close()
    wall = time.perf_counter() - t0
    log = b"".join(chunks).decode(errors="replace")
    if proc.returncode != 0 or not (folder / output_name).is_file():
        tail = "\n".join(line for line in log.replace("\r", "\n").splitlines()[-15:] if line.strip())
        raise RuntimeError(f"POV-Ray failed (exit {proc.returncode}) in {folder}:\n{tail}")
    return {"wall_s": wall, "log": log}


def render(scene: Scene, out_png: str | Path, *, width: int = C.DEFAULT_WIDTH, height: int = C.DEFAULT_HEIGHT,
           quality: str = "draft", timeout_s: float | None = None, progress: bool = False,
           settings: Quality | None = None, threads: int | None = None) -> Path:
    """Write the scene folder beside ``out_png`` and ray-trace it into ``out_png``.

    POV-Ray does not run in the scene folder (which a user keeps and may
    reuse, and where a planted ``povray.ini`` or include file would be read)
    but in a fresh private folder beside the output holding copies of the
    files this function wrote (:func:`_private_folder`); the image is
    renamed from there onto ``out_png``, so a failed or interrupted render
    leaves no half image, and the folder is removed on every way out (one
    left by a killed process is removed by the next render beside it).
    """
    C.RenderSettings(width, height, quality)
    out = C.check_output(out_png)
    povray_executable()
    folder = scene_folder(out)
    write_scene(scene, folder, width=width, height=height, quality=quality, settings=settings)
    parent = out.parent if str(out.parent) else Path(".")
    work = _private_folder(folder, parent)
    try:
        run_povray(work, "image.png", timeout_s=timeout_s, progress=progress, threads=threads, home=work)
        os.replace(work / "image.png", out)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return out
