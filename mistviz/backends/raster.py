"""Offscreen raster backend (VTK; OSMesa when installed, else EGL or default).

The image is drawn with VTK's own classes, with the settings a PyVista plotter
gives them (8-bit colours, its near-plane tolerance), so that it is the same
as :func:`mistviz.api.plotter`'s: importing PyVista's plotting module (and
matplotlib with it) would be most of the cost of a draft. The interactive
:func:`show` and that plotter are PyVista's, holding the same props.

What it draws, from a :class:`mistviz.scenegraph.Scene`:

- the sky as a screen gradient from ``sky_bottom`` to ``sky_top``, or with
  ``horizon`` a background texture of the rows of
  :func:`mistviz.backends.common.sky_rows` (linear in elevation, pale at the
  horizon, as POV-Ray's sky sphere);
- the ground (``y = ground_y``) and the backdrop (``z = backdrop_z``) as large
  planes with a repeating checker texture of square size ``checker``, or for
  ``ground_style = "grass"`` a tiling noise texture of the two ground
  colours (:func:`mistviz.backends.common.noise_texture`, the same image
  POV-Ray maps), one tile per ``4 grass_scale``;
- each mesh layer smooth-shaded with its own point normals; water (``ior > 1``)
  is translucent with a specular highlight. A raster cannot bend rays: the
  background behind the water shows through it tinted, not displaced. A
  material with ``grain`` (concrete) gets a noise texture of its colour,
  ``color * (1 + grain * noise)``, mapped on each face by the two world axes
  across its normal (a tile per ``GRAIN_TILE``). No shadows;
- sphere layers as glyph spheres with the same material;
- volume layers by ray casting the density grid with the opacity a path of
  length ``u`` through density ``rho`` has, ``alpha = 1 - exp(-extinction * rho * u)``
  per unit distance ``u`` (the grid spacing; ``extinction`` scaled by
  :func:`display_gain` so that blending display values gives what the
  ray tracer's blending of linear light gives), and the colour of a thick mist,
  :func:`mistviz.backends.common.mist_radiance` at the mist's centre (the
  multiply scattered daylight and the Henyey-Greenstein single scattering
  of the lights for the view and light directions there; emission-absorption,
  no shadows), as a display value.

Translucent actors are drawn in plain order: depth peeling would hide them
unless multisampling is off, and it adds nothing to a few layers. Output is
deterministic for a given scene and size (one thread of llvmpipe or OSMesa
rasterises the same triangles the same way every time).

Quality presets: ``draft`` renders at the output size and casts the mist's
rays every other pixel, sampled two grid cells apart (the mist's kernels are
at least two cells wide: at 1920x1080 the mist costs 0.35 CPU seconds
instead of 0.55 at one cell); ``final`` renders at twice
the size, averages 2x2 pixel blocks (supersampling antialiasing) and casts a
ray per pixel in half-cell steps.

The OpenGL window class is chosen before VTK's rendering modules load:
``vtkOSOpenGLRenderWindow`` (offscreen Mesa) when ``libOSMesa`` is installed,
otherwise VTK's default (EGL on a headless machine). Setting OSMesa without
the library crashes the process, so it is only set after the library is found.
"""

from __future__ import annotations

import ctypes.util
import os
import sys
from pathlib import Path

import numpy as np

from sim.errors import UserError

from ..scenegraph import Background, Material, Scene
from . import common as C

SUPERSAMPLE = {"draft": 1, "final": 2}
VOLUME_STEP = {"draft": 2.0, "final": 0.5}   # ray-casting step in grid cells
VOLUME_IMAGE_STEP = {"draft": 2, "final": 1}  # pixels between cast rays (interpolated)
SPHERE_RES = ((200, 20, 14), (2000, 12, 8), (None, 8, 6))  # (max count, theta, phi)
OPACITY_SAMPLES = 4097    # points of the opacity transfer function
DISPLAY_MATCH_OPACITY = 0.25  # opacity at which display blending matches linear blending
PLANE_RINGS = 24          # grid lines of the ground and backdrop on each side of the centre
GRAIN_TILE = 0.4          # m of surface per tile of the concrete grain texture
_WINDOW_ENV = "VTK_DEFAULT_OPENGL_WINDOW"


# ------------------------------------------------- backend protocol (mistviz.backends)

OPTIONS: tuple[str, ...] = ()
KEEPS_SCENE_FOLDER = False
INSTALL_HINT = "PyVista is not installed; install it with: pip install pyvista"


def unavailable_reason() -> str | None:
    """None when PyVista and VTK can be imported (without importing them), else
    the install sentence."""
    import importlib.util

    ok = all(importlib.util.find_spec(m) is not None for m in ("pyvista", "vtkmodules"))
    return None if ok else INSTALL_HINT


def available() -> bool:
    return unavailable_reason() is None


def scene_folder(out_png: str | Path) -> None:
    """The raster backend leaves nothing beside its image."""
    return None


def osmesa_available() -> bool:
    """Whether the OSMesa library (Debian ``libosmesa6``) can be loaded."""
    return ctypes.util.find_library("OSMesa") is not None


def _setup_offscreen() -> None:
    """Pick the offscreen OpenGL window before ``vtkRenderingOpenGL2`` loads."""
    if "vtkmodules.vtkRenderingOpenGL2" in sys.modules or _WINDOW_ENV in os.environ:
        return
    if osmesa_available():
        os.environ[_WINDOW_ENV] = "vtkOSOpenGLRenderWindow"


def _vtk():
    """The VTK rendering modules, the offscreen window picked first (:func:`_setup_offscreen`).
    The raster draws with VTK alone: PyVista's plotting module (and the matplotlib it imports)
    is loaded only for :func:`_build`'s :class:`pyvista.Plotter`."""
    _setup_offscreen()
    import vtkmodules.vtkInteractionStyle  # noqa: F401 - registers the interactor styles
    import vtkmodules.vtkRenderingCore as rc
    import vtkmodules.vtkRenderingOpenGL2  # noqa: F401 - registers the OpenGL classes
    import vtkmodules.vtkRenderingVolumeOpenGL2  # noqa: F401 - registers the GPU volume mapper

    return rc


def _pv():
    _setup_offscreen()
    import pyvista as pv

    return pv


def _vtk_array(a: np.ndarray, name: str | None = None):
    from vtkmodules.util.numpy_support import numpy_to_vtk

    arr = numpy_to_vtk(np.ascontiguousarray(a), deep=True)
    if name:
        arr.SetName(name)
    return arr


def _polydata(points: np.ndarray, cells: np.ndarray | None = None, *, nverts: int = 3,
              normals: np.ndarray | None = None, tcoords: np.ndarray | None = None):
    """A ``vtkPolyData`` of (M, 3) points, (F, nverts) polygons (None: no cells), point
    normals and texture coordinates."""
    from vtkmodules.util.numpy_support import numpy_to_vtkIdTypeArray
    from vtkmodules.vtkCommonCore import vtkPoints
    from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkPolyData

    pd = vtkPolyData()
    pts = vtkPoints()
    pts.SetData(_vtk_array(np.asarray(points, dtype=np.float64).reshape(-1, 3)))
    pd.SetPoints(pts)
    if cells is not None:
        conn = np.ascontiguousarray(np.asarray(cells, dtype=np.int64).reshape(-1))
        offsets = np.arange(0, len(conn) + 1, nverts, dtype=np.int64)
        polys = vtkCellArray()
        polys.SetData(numpy_to_vtkIdTypeArray(offsets, deep=True), numpy_to_vtkIdTypeArray(conn, deep=True))
        pd.SetPolys(polys)
    if normals is not None:
        pd.GetPointData().SetNormals(_vtk_array(np.asarray(normals, dtype=np.float64), "Normals"))
    if tcoords is not None:
        pd.GetPointData().SetTCoords(_vtk_array(np.asarray(tcoords, dtype=np.float64), "Texture Coordinates"))
    return pd


def _texture(img: np.ndarray, *, repeat: bool = True):
    """A ``vtkTexture`` of an (h, w, c) uint8 image, numpy row 0 at the top (t = 1);
    interpolated, without mipmaps (see :func:`_checker_texture`)."""
    from vtkmodules.vtkCommonDataModel import vtkImageData
    from vtkmodules.vtkRenderingCore import vtkTexture

    img = np.asarray(img, dtype=np.uint8)
    h, w, c = img.shape
    im = vtkImageData()
    im.SetDimensions(w, h, 1)
    im.GetPointData().SetScalars(_vtk_array(img[::-1].reshape(-1, c), "Image"))
    tex = vtkTexture()
    tex.SetInputData(im)
    tex.SetRepeat(repeat)
    tex.SetInterpolate(True)
    tex.SetMipmap(False)
    tex.SetColorModeToDirectScalars()
    return tex


def _rgb8(color) -> tuple[float, float, float]:
    """A colour on the 8-bit grid (as PyVista sets the colours of its actors and lights)."""
    return tuple(float(v) for v in np.round(np.asarray(color, dtype=np.float64)[:3] * 255.0) / 255.0)


def _actor(rc, pd, *, color=(1.0, 1.0, 1.0), opacity: float = 1.0, ambient: float = 0.0,
           diffuse: float = 1.0, specular: float = 0.0, specular_power: float = 100.0,
           phong: bool = False, texture=None):
    """A surface actor of ``pd`` in one colour (or ``texture``), lit, without scalars."""
    mapper = rc.vtkPolyDataMapper()
    mapper.SetInputData(pd)
    mapper.ScalarVisibilityOff()
    mapper.InterpolateScalarsBeforeMappingOn()
    actor = rc.vtkActor()
    actor.SetMapper(mapper)
    prop = actor.GetProperty()
    prop.SetColor(*_rgb8(color if texture is None else (1.0, 1.0, 1.0)))
    prop.SetOpacity(float(opacity))
    prop.SetAmbient(float(ambient))
    prop.SetDiffuse(float(diffuse))
    prop.SetSpecular(float(specular))
    prop.SetSpecularPower(float(specular_power))
    prop.SetPointSize(5.0)
    prop.LightingOn()
    if phong:
        prop.SetInterpolationToPhong()
    else:
        prop.SetInterpolationToFlat()
    if texture is not None:
        actor.SetTexture(texture)
    return actor


def _checker_texture(bg: Background):
    n = C.CHECKER_TEXELS
    i = np.arange(2 * n) // n
    # numpy row 0 is the top of the texture (t = 1): the square at s, t < 0.5 is
    # in the bottom-left corner of the array, and it takes the first colour
    second = (i[:, None] + i[None, :]) % 2 == 0
    img = np.empty((2 * n, 2 * n, 3), dtype=np.uint8)
    img[~second] = np.round(np.asarray(bg.ground_color) * 255)
    img[second] = np.round(np.asarray(bg.ground_color2) * 255)
    # no mipmaps (_texture): with them llvmpipe takes minutes (not 0.1 s) on a ground
    # seen at grazing angles whose texture coordinates reach a few hundred
    return _texture(img)


def _plane(axis: int, level: float, centre: np.ndarray, half: float, checker: float, near: float):
    """A square plane normal to ``axis`` at ``level`` with texture coordinates
    ``(a, b) / (2 checker)`` in world units, so that the checker square
    ``(floor(a / checker) + floor(b / checker))`` even takes the first colour.

    The plane is a grid whose cells grow geometrically from ``near`` beside
    ``centre`` to ``half`` at its edge: llvmpipe slows down by a factor of a
    thousand on single triangles tens of metres wide that the near plane clips.
    """
    a_ax, b_ax = {1: (0, 2), 2: (0, 1)}[axis]
    g = np.geomspace(near, half, PLANE_RINGS)
    steps = np.concatenate([-g[::-1], [0.0], g])
    A, B = np.meshgrid(centre[a_ax] + steps, centre[b_ax] + steps, indexing="ij")
    n = len(steps)
    pts = np.zeros((n * n, 3))
    pts[:, axis] = level
    pts[:, a_ax] = A.ravel()
    pts[:, b_ax] = B.ravel()
    k = np.arange(n * n).reshape(n, n)[:-1, :-1].ravel()
    quads = np.column_stack([k, k + n, k + n + 1, k + 1])
    normal = np.zeros(3)
    normal[axis] = 1.0
    tc = np.column_stack([pts[:, a_ax], pts[:, b_ax]]) / (2.0 * checker) if checker > 0.0 else None
    return _polydata(pts, quads, nverts=4, normals=np.tile(normal, (len(pts), 1)), tcoords=tc)


def _add_background(rc, ren, scene: Scene) -> list:
    """Set the sky on ``ren``; returns the actors of the ground and the backdrop."""
    bg = scene.background
    ren.SetBackground(*_rgb8(bg.sky_bottom))
    if bg.horizon:
        # the sky by elevation (pale at the horizon): a texture of one column, stretched over the view
        col = np.round(C.sky_rows(scene)[::-1] * 255).astype(np.uint8)      # numpy row 0 = top
        tex = _texture(np.ascontiguousarray(np.repeat(col[:, None, :], 2, axis=1)))
        ren.SetBackgroundTexture(tex)
        ren.SetTexturedBackground(True)
    else:
        ren.SetBackground2(*_rgb8(bg.sky_top))
        ren.SetGradientBackground(True)
    if bg.ground_y is None and bg.backdrop_z is None:
        return []
    diag = C.scene_diagonal(scene)
    centre = np.asarray(scene.camera.focal_point, dtype=np.float64)
    half = C.EXTENT_FACTOR * diag
    if bg.ground_style == "grass":
        tex = _texture(C.grass_image(bg))
        tile = 0.5 * C.GRASS_TILE * bg.grass_scale    # _plane maps 2 * tile metres onto a repeat
    else:
        tex = _checker_texture(bg) if bg.checker > 0.0 else None
        tile = bg.checker
    planes = []
    if bg.ground_y is not None:
        planes.append(_plane(1, bg.ground_y, centre, half, tile, 0.02 * diag))
    if bg.backdrop_z is not None:
        c = centre.copy()
        if bg.ground_y is not None:
            c[1] = bg.ground_y + half  # the wall stands on the ground
        planes.append(_plane(2, bg.backdrop_z, c, half, tile, 0.02 * diag))
    return [_actor(rc, pd, color=bg.ground_color, ambient=C.GROUND_AMBIENT, diffuse=C.GROUND_DIFFUSE,
                   texture=tex) for pd in planes]


def _material_kw(mat: Material) -> dict:
    refracting = mat.ior > 1.0
    return dict(color=mat.color, opacity=float(mat.opacity),
                ambient=C.SURFACE_AMBIENT, diffuse=0.55 if refracting else 0.85,
                specular=float(mat.specular), specular_power=float(mat.specular_power))


def _add_meshes(rc, scene: Scene) -> list:
    actors = []
    for layer in scene.meshes:
        if not C.enabled(scene, layer.name) or len(layer.faces) == 0:
            continue
        kw = _material_kw(layer.material)
        tc = None
        if layer.material.grain > 0 and layer.normals is not None:
            tc = _face_coordinates(layer.points, layer.normals) / GRAIN_TILE
            kw["texture"] = _grain_texture(layer.material)
        pd = _polydata(layer.points, layer.faces, normals=layer.normals, tcoords=tc)
        actors.append(_actor(rc, pd, phong=layer.normals is not None, **kw))
    return actors


def _face_coordinates(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Texture coordinates (M, 2): the two world axes across each vertex's normal (m)."""
    p = np.asarray(points, dtype=np.float64)
    axis = np.argmax(np.abs(np.asarray(normals)), axis=1)
    a = np.where(axis == 0, p[:, 2], p[:, 0])
    b = np.where(axis == 1, p[:, 2], p[:, 1])
    return np.column_stack([a, b])


def _grain_texture(mat: Material):
    c = np.asarray(mat.color, dtype=np.float64)
    g = float(mat.grain)
    return _texture(C.noise_texture((c * (1 - g), c * (1 + g)), seed=2, scales=(6.0, 24.0, 90.0),
                                    weights=(0.35, 0.35, 0.3)))


def _sphere_res(count: int) -> tuple[int, int]:
    for limit, theta, phi in SPHERE_RES:
        if limit is None or count <= limit:
            return theta, phi
    return SPHERE_RES[-1][1:]


def _add_spheres(rc, scene: Scene) -> list:
    from vtkmodules.vtkFiltersCore import vtkGlyph3D
    from vtkmodules.vtkFiltersSources import vtkSphereSource

    actors = []
    for layer in scene.spheres:
        centers = np.asarray(layer.centers, dtype=np.float64).reshape(-1, 3)
        if not C.enabled(scene, layer.name) or len(centers) == 0:
            continue
        theta, phi = _sphere_res(len(centers))
        ball = vtkSphereSource()
        ball.SetRadius(float(layer.radius))
        ball.SetThetaResolution(theta)
        ball.SetPhiResolution(phi)
        ball.Update()
        glyph = vtkGlyph3D()
        glyph.SetSourceData(ball.GetOutput())
        glyph.SetInputData(_polydata(centers))
        glyph.SetScaleModeToDataScalingOff()
        glyph.OrientOff()
        glyph.Update()
        actors.append(_actor(rc, glyph.GetOutput(), phong=True, **_material_kw(layer.material)))
    return actors


def display_gain(radiance, background) -> float:
    """Factor on the optical depth with which blending in display values gives
    what blending in linear light gives, at half opacity.

    The ray tracer blends a mist of linear radiance ``L`` over a background
    ``B`` in linear light, ``L a + B (1 - a)``, ``a = 1 - exp(-tau)``; OpenGL
    blends display values, ``s(L) a' + s(B) (1 - a')``, ``s`` the sRGB curve
    (grey values, the mean of the channels). The raster takes
    ``a' = 1 - exp(-k tau)``, a uniform factor on the optical depth, which
    composes over the samples of a ray and keeps a thick mist at ``s(L)``,
    with ``k`` such that the two blends agree at ``a = 1/2``:
    ``k = log2((s(L) - s(B)) / (s(L) - s((L + B) / 2)))``. It is about 1.3
    for a white mist over the dark checker, and 0.45 for a black (purely
    absorbing) mist over a bright sky, whose transmittance is then close to
    ``T^(1/2.4)``, the display value of the linear one, at every ``T``.
    """
    L = float(np.mean(radiance))
    B = float(np.mean(background))
    sL, sB = float(C.linear_to_srgb(L)), float(C.linear_to_srgb(B))
    a = DISPLAY_MATCH_OPACITY
    sM = float(C.linear_to_srgb(a * L + (1.0 - a) * B))
    if abs(sL - sB) < 1e-3 or abs(sL - sM) < 1e-6:
        return 1.0
    return float(np.clip(np.log((sL - sM) / (sL - sB)) / np.log(1.0 - a), 0.1, 10.0))


def _add_volumes(rc, scene: Scene, quality: str) -> list:
    import vtkmodules.vtkRenderingVolumeOpenGL2 as vol_gl
    from vtkmodules.vtkCommonDataModel import vtkImageData, vtkPiecewiseFunction
    from vtkmodules.vtkRenderingCore import vtkColorTransferFunction

    volumes = []
    for layer in scene.volumes:
        rho = np.asarray(layer.density, dtype=np.float32)
        if not C.enabled(scene, layer.name) or rho.size == 0 or not np.any(rho > 0):
            continue
        layer = C.crop_volume(layer)
        rho = np.asarray(layer.density, dtype=np.float32)
        grid = vtkImageData()
        grid.SetDimensions(*rho.shape)
        grid.SetSpacing(*(float(v) for v in layer.spacing))
        grid.SetOrigin(*(float(v) for v in layer.origin))
        grid.GetPointData().SetScalars(_vtk_array(rho.ravel(order="F"), "density"))
        u = float(min(layer.spacing))
        rmax = float(rho.max())
        lin = C.mist_radiance(scene, layer.material, C.mist_centre(layer))
        col = C.linear_to_srgb(lin)
        otf = vtkPiecewiseFunction()
        # VTK interpolates alpha linearly between the points (in a table of at
        # most 16384 entries): fine steps keep the opacity right where a dense
        # mist saturates within the first few per cent of its density range
        k = display_gain(lin, C.mist_background(scene))
        r = np.linspace(0.0, rmax, OPACITY_SAMPLES)
        otf.FillFromDataPointer(len(r), np.ascontiguousarray(
            np.column_stack([r, 1.0 - np.exp(-k * layer.extinction * r * u)]).ravel()))
        ctf = vtkColorTransferFunction()
        ctf.AddRGBPoint(0.0, *col)
        ctf.AddRGBPoint(rmax, *col)
        prop = rc.vtkVolumeProperty()
        prop.SetScalarOpacity(otf)
        prop.SetColor(ctf)
        prop.SetScalarOpacityUnitDistance(u)
        prop.SetInterpolationTypeToLinear()
        prop.ShadeOff()
        mapper = vol_gl.vtkOpenGLGPUVolumeRayCastMapper()
        mapper.SetInputData(grid)
        mapper.SetSampleDistance(VOLUME_STEP[quality] * u)
        mapper.SetImageSampleDistance(VOLUME_IMAGE_STEP[quality])
        mapper.SetAutoAdjustSampleDistances(False)
        mapper.SetUseJittering(False)
        vol = rc.vtkVolume()
        vol.SetMapper(mapper)
        vol.SetProperty(prop)
        volumes.append(vol)
    return volumes


def _lights(rc, scene: Scene) -> list:
    cam = scene.camera
    if not scene.lights:
        light = rc.vtkLight()
        light.SetLightTypeToHeadlight()
        return [light]
    out = []
    for lt in scene.lights:
        if lt.kind not in ("point", "directional"):
            raise UserError(f"Unknown light kind '{lt.kind}'; use 'point' or 'directional'.")
        light = rc.vtkLight()
        light.SetLightTypeToSceneLight()
        light.SetPosition(*(float(v) for v in lt.position))
        light.SetFocalPoint(*(float(v) for v in cam.focal_point))
        rgb = _rgb8(lt.color)
        light.SetAmbientColor(*rgb)
        light.SetDiffuseColor(*rgb)
        light.SetSpecularColor(*rgb)
        light.SetIntensity(float(lt.intensity))
        light.SetPositional(lt.kind == "point")
        if lt.kind == "point":
            light.SetConeAngle(180.0)
        out.append(light)
    return out


def _populate(rc, ren, scene: Scene, quality: str) -> list:
    """Put the scene's sky, lights and camera on the renderer ``ren``; returns its props
    (the ground, meshes, spheres and volumes, in drawing order) for the caller to add."""
    props = _add_background(rc, ren, scene)
    props += _add_meshes(rc, scene) + _add_spheres(rc, scene) + _add_volumes(rc, scene, quality)
    ren.AutomaticLightCreationOff()
    for light in _lights(rc, scene):
        ren.AddLight(light)
    return props


def _set_camera(camera, scene: Scene) -> None:
    cam = scene.camera
    camera.SetPosition(*(float(v) for v in cam.position))
    camera.SetFocalPoint(*(float(v) for v in cam.focal_point))
    camera.SetViewUp(*(float(v) for v in cam.view_up))
    camera.SetViewAngle(float(cam.view_angle))


def _window(scene: Scene, width: int, height: int, quality: str = "final", *, off_screen: bool = True):
    """A VTK render window of ``width`` x ``height`` holding the scene; returns (window, renderer)."""
    rc = _vtk()
    ren = rc.vtkRenderer()
    ren.SetNearClippingPlaneTolerance(0.001)     # as a PyVista renderer: the same depth range
    for prop in _populate(rc, ren, scene, quality):
        ren.AddViewProp(prop)
    _set_camera(ren.GetActiveCamera(), scene)
    ren.ResetCameraClippingRange()
    rw = rc.vtkRenderWindow()
    rw.SetOffScreenRendering(bool(off_screen))
    rw.SetMultiSamples(0)
    rw.SetSize(int(width), int(height))
    rw.AddRenderer(ren)
    return rw, ren


def _build(pv, scene: Scene, width: int, height: int, *, off_screen: bool,
           quality: str = "final"):
    """A :class:`pyvista.Plotter` holding the props of :func:`_window` (for
    :func:`mistviz.api.plotter` and :func:`show`)."""
    pl = pv.Plotter(off_screen=off_screen, window_size=(width, height), lighting="none")
    pl.disable_anti_aliasing()
    rc = _vtk()      # after the plotter: an on-screen one keeps its own window class
    for prop in _populate(rc, pl.renderer, scene, quality):
        pl.add_actor(prop, reset_camera=False, render=False)
    cam = scene.camera
    pl.camera.position = cam.position
    pl.camera.focal_point = cam.focal_point
    pl.camera.up = cam.view_up
    pl.camera.view_angle = cam.view_angle
    pl.reset_camera_clipping_range()
    return pl


def _read_window(rw, width: int, height: int) -> np.ndarray:
    """The (height, width, 3) uint8 image of the rendered window ``rw`` (row 0 at the top)."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkRenderingCore import vtkWindowToImageFilter

    f = vtkWindowToImageFilter()
    f.SetInput(rw)
    f.FixBoundaryOn()
    f.ShouldRerenderOff()
    f.SetInputBufferTypeToRGB()
    f.ReadFrontBufferOn()
    f.Update()
    img = vtk_to_numpy(f.GetOutput().GetPointData().GetScalars())
    return np.ascontiguousarray(img.reshape(height, width, -1)[::-1, :, :3])


def render_array(scene: Scene, width: int = C.DEFAULT_WIDTH, height: int = C.DEFAULT_HEIGHT,
                 quality: str = "draft") -> np.ndarray:
    """Render ``scene`` offscreen; returns an (height, width, 3) uint8 image."""
    s_ = C.RenderSettings(width, height, quality)
    width, height = s_.width, s_.height
    s = SUPERSAMPLE[quality]
    rw, _ = _window(scene, width * s, height * s, quality)
    try:
        rw.Render()
        img = _read_window(rw, width * s, height * s)
    finally:
        rw.Finalize()
    if s > 1:
        img = img.reshape(height, s, width, s, 3).astype(np.float64).mean(axis=(1, 3))
        img = np.round(img).astype(np.uint8)
    return img


def render(scene: Scene, out_png: str | Path, *, width: int = C.DEFAULT_WIDTH, height: int = C.DEFAULT_HEIGHT,
           quality: str = "draft", **_ignored) -> Path:
    """Render ``scene`` to the PNG ``out_png`` (written atomically); returns its path."""
    out = C.check_output(out_png)
    return C.save_png(render_array(scene, width, height, quality), out)


def show(scene: Scene, *, width: int = C.DEFAULT_WIDTH, height: int = C.DEFAULT_HEIGHT) -> None:
    """Open an interactive window on ``scene`` (needs a display)."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise UserError("No display is available for an interactive preview; render to a PNG "
                        "with 'falling-water render' instead.")
    import pyvista as pv

    pl = _build(pv, scene, width, height, off_screen=False)
    pl.show()
