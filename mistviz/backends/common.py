"""What both backends share, with nothing of OpenGL or POV-Ray in it.

The camera model (a pinhole with a vertical field of view, as VTK's), the
projection of scene points to pixels used by the image checks, the checks on
an output path, the atomic PNG writer, and the few appearance constants that
the two backends must agree on so that their images can be compared.

Symbols
-------
``w, h``   image width and height (pixels)
``fov``    vertical field of view (deg), :attr:`mistviz.scenegraph.Camera.view_angle`
``f_px``   focal length in pixels, ``(h / 2) / tan(fov / 2)``
"""

from __future__ import annotations

import os
from pathlib import Path

from dataclasses import dataclass

import numpy as np

from sim.errors import UserError
from sim.io import atomic_path

from ..scenegraph import Camera, Scene, VolumeLayer

QUALITIES = ("draft", "final")
#: the one default image size (pixels) of the commands, the API and every backend
DEFAULT_WIDTH, DEFAULT_HEIGHT = 1280, 720

# Appearance the two backends share (display values in [0, 1]).
GROUND_AMBIENT = 0.35   # the ground and backdrop: ambient + diffuse, no highlight
GROUND_DIFFUSE = 0.65
SURFACE_AMBIENT = 0.15  # opaque or translucent surfaces that do not refract
MIST_G = 0.8            # Henyey-Greenstein asymmetry of water drops (see mist_radiance)
MIST_AMBIENT = 0.55     # linear radiance of a thick mist in daylight, multiple scattering
EXTENT_FACTOR = 60.0    # ground and backdrop size in scene diagonals (raster only)
CHECKER_TEXELS = 32     # texels per checker square in the raster texture
NOISE_TEXELS = 256      # side of the tiling noise textures (grass, concrete grain)
GRASS_TILE = 4.0        # grass texture repeats every GRASS_TILE * grass_scale metres


def noise_texture(colors, seed: int, *, size: int = NOISE_TEXELS, scales=(4.0, 12.0, 40.0),
                  weights=(0.5, 0.3, 0.2)) -> np.ndarray:
    """A tiling (periodic) noise image (size, size, 3) uint8 between two colours.

    White noise low-passed in Fourier space by Gaussians of ``size / scale``
    texels for each of ``scales`` (blobs about that many to a tile), summed
    with ``weights``, normalised to [0, 1] and used to mix ``colors[0]`` into
    ``colors[1]``. Periodic, so a repeated tile shows no seam; the same seed
    gives the same image.
    """
    rng = np.random.default_rng(seed)
    k = np.fft.fftfreq(size)
    k2 = k[:, None] ** 2 + k[None, :] ** 2
    field = np.zeros((size, size))
    for sc, w in zip(scales, weights):
        spec = np.fft.fft2(rng.standard_normal((size, size))) * np.exp(-k2 * (np.pi * size / sc) ** 2 / 2)
        f = np.real(np.fft.ifft2(spec))
        field += w * f / max(f.std(), 1e-12)
    t = np.clip(0.5 + field / (4.0 * max(field.std(), 1e-12)), 0.0, 1.0)[..., None]
    c0, c1 = np.asarray(colors[0], float), np.asarray(colors[1], float)
    return np.round(np.clip(c0 + t * (c1 - c0), 0.0, 1.0) * 255).astype(np.uint8)


def grass_image(bg) -> np.ndarray:
    """The grass texture of a background: one tile of ``GRASS_TILE * grass_scale`` metres,
    the same image in both backends (numpy row 0 is the tile's far edge, +z)."""
    return noise_texture((bg.ground_color, bg.ground_color2), seed=1)


@dataclass(frozen=True)
class RenderSettings:
    """The image a backend makes: its size (pixels) and quality (:data:`QUALITIES`), checked
    when made: a bad value is a :class:`UserError` naming it, before any scene is built. A width
    or height of None is the default's."""

    width: int | None = DEFAULT_WIDTH
    height: int | None = DEFAULT_HEIGHT
    quality: str = "draft"

    def __post_init__(self):
        check_quality(self.quality)
        w, h = check_size(DEFAULT_WIDTH if self.width is None else self.width,
                          DEFAULT_HEIGHT if self.height is None else self.height)
        object.__setattr__(self, "width", w)
        object.__setattr__(self, "height", h)

    @property
    def aspect(self) -> float:
        """Width over height, the aspect ratio the scene's default camera frames for."""
        return self.width / self.height

    def kw(self) -> dict:
        """``width``, ``height`` and ``quality`` as the keywords of a backend's ``render``."""
        return {"width": self.width, "height": self.height, "quality": self.quality}


def check_quality(quality: str) -> str:
    if not isinstance(quality, str) or quality not in QUALITIES:
        raise UserError(f"Unknown quality '{quality}'; choose one of {', '.join(QUALITIES)}.")
    return quality


def check_size(width: int, height: int) -> tuple[int, int]:
    w, h = int(width), int(height)
    if not (8 <= w <= 16384 and 8 <= h <= 16384):
        raise UserError(f"Image size {width}x{height} is out of range; give a width and height "
                        f"between 8 and 16384 pixels.")
    return w, h


def check_output(path: str | Path, suffixes: tuple[str, ...] = (".png",)) -> Path:
    """Check that ``path`` has a wanted suffix and that its folder is writable.

    Raises :class:`UserError` naming the problem; returns the path.
    """
    path = Path(path)
    if path.suffix.lower() not in suffixes:
        raise UserError(f"Output '{path}' must end in {' or '.join(suffixes)}; rename it.")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise UserError(f"The folder '{parent}' of the output '{path}' does not exist; create it "
                        f"or choose another output.")
    if path.is_dir():
        raise UserError(f"Output '{path}' is a folder; give an image file name.")
    if not os.access(parent, os.W_OK | os.X_OK) or not _can_create_in(parent):
        raise UserError(f"The folder '{parent}' is not writable; choose another output.")
    return path


def _can_create_in(folder: Path) -> bool:
    """Whether a file can really be made in ``folder`` (``os.access`` says yes
    for root on read-only mounts and in /proc)."""
    import tempfile

    try:
        fd, tmp = tempfile.mkstemp(prefix=".probe-", dir=folder)
    except OSError:
        return False
    os.close(fd)
    os.unlink(tmp)
    return True


#: zlib level of the PNGs written: at 1920x1080, level 3 takes 0.25 s and 14 % more
#: bytes than the default 6 (0.73 s), which was half of a warm raster draft's time
PNG_COMPRESS_LEVEL = 3


def save_png(img: np.ndarray, path: str | Path) -> Path:
    """Write an (h, w, 3) uint8 image as PNG atomically (temporary name, rename)."""
    from PIL import Image

    path = Path(path)
    with atomic_path(path, suffix=".png") as tmp:
        Image.fromarray(np.ascontiguousarray(img, dtype=np.uint8)).save(
            tmp, format="PNG", compress_level=PNG_COMPRESS_LEVEL)
        publish_mode(tmp)
    return path


def publish_mode(path: str | Path) -> None:
    """Give a file made by ``mkstemp`` (mode 0600) the mode a new file gets (umask)."""
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(path, 0o666 & ~mask)


def read_png(path: str | Path) -> np.ndarray:
    """Read a PNG as an (h, w, 3) uint8 array."""
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


def camera_frame(cam: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Position and the orthonormal right, up and forward axes of a camera.

    ``forward = normalize(focal_point - position)``, ``right = normalize(forward x
    view_up)``, ``up = right x forward`` (right-handed, as VTK orthogonalises).
    """
    pos = np.asarray(cam.position, dtype=np.float64)
    fwd = np.asarray(cam.focal_point, dtype=np.float64) - pos
    norm = np.linalg.norm(fwd)
    if norm == 0.0:
        raise UserError("The camera position equals its focal point; move the camera.")
    fwd /= norm
    right = np.cross(fwd, np.asarray(cam.view_up, dtype=np.float64))
    rn = np.linalg.norm(right)
    if rn < 1e-12:
        raise UserError("The camera view_up is parallel to the view direction; choose another view_up.")
    right /= rn
    up = np.cross(right, fwd)
    return pos, right, up, fwd


def project(cam: Camera, points: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates of world points seen by a pinhole camera.

    ``col = w/2 + f_px * (v . right) / (v . fwd)``,
    ``row = h/2 - f_px * (v . up) / (v . fwd)`` with ``v = p - position`` and
    ``f_px = (h/2) / tan(fov/2)``; pixel (row, col) = (0, 0) is the top-left
    corner of the image. Returns ``(cols_rows (N, 2), depth (N,))``.
    """
    pos, right, up, fwd = camera_frame(cam)
    v = np.atleast_2d(np.asarray(points, dtype=np.float64)) - pos
    depth = v @ fwd
    f_px = 0.5 * height / np.tan(np.radians(cam.view_angle) / 2.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        col = 0.5 * width + f_px * (v @ right) / depth
        row = 0.5 * height - f_px * (v @ up) / depth
    return np.column_stack([col, row]), depth


def sky_elevations(cam: Camera) -> tuple[float, float]:
    """World-up components of the view directions at the bottom and top centre
    of the image, so that a sky gradient in direction space (POV-Ray) runs from
    the bottom of the image to its top as a screen gradient (VTK) does."""
    _, _, up, fwd = camera_frame(cam)
    t = np.tan(np.radians(cam.view_angle) / 2.0)
    lo = fwd - t * up
    hi = fwd + t * up
    return float(lo[1] / np.linalg.norm(lo)), float(hi[1] / np.linalg.norm(hi))


def sky_rows(scene: Scene, rows: int = 256) -> np.ndarray:
    """Sky colour (rows, 3) from the bottom row of the image to the top one.

    Without ``Background.horizon`` a linear screen gradient from
    ``sky_bottom`` to ``sky_top``; with it, linear in the elevation ``e`` of
    the view direction through the image's centre column, ``sky_bottom`` at
    the horizon (``e <= 0``) to ``sky_top`` at the top of the image (``e =
    e1``), as the ray tracer's sky sphere is.
    """
    bg = scene.background
    lo, hi = np.asarray(bg.sky_bottom, dtype=np.float64), np.asarray(bg.sky_top, dtype=np.float64)
    f = (np.arange(rows) + 0.5) / rows
    if not bg.horizon:
        return lo + f[:, None] * (hi - lo)
    _, _, up, fwd = camera_frame(scene.camera)
    t = np.tan(np.radians(scene.camera.view_angle) / 2.0)
    dirs = fwd[None, :] + ((2.0 * f - 1.0) * t)[:, None] * up[None, :]
    e = dirs[:, 1] / np.linalg.norm(dirs, axis=1)
    e1 = max(sky_elevations(scene.camera)[1], 1e-6)
    return lo + np.clip(e / e1, 0.0, 1.0)[:, None] * (hi - lo)


def enabled(scene: Scene, name: str) -> bool:
    """Whether the layer ``name`` is drawn (it is listed in ``scene.layers``)."""
    return name in scene.layers


def scene_diagonal(scene: Scene) -> float:
    b = np.asarray(scene.bounds, dtype=np.float64)
    cam = np.asarray(scene.camera.position) - np.asarray(scene.camera.focal_point)
    return float(max(np.linalg.norm(b[1::2] - b[0::2]), np.linalg.norm(cam), 1e-6))


def light_total(scene: Scene) -> np.ndarray:
    """Sum of the lights' ``intensity * color`` (RGB); a headlight of 1 if none."""
    if not scene.lights:
        return np.ones(3)
    return np.sum([np.asarray(lt.color) * lt.intensity for lt in scene.lights], axis=0)


def srgb_to_linear(c) -> np.ndarray:
    """Display (sRGB) values in [0, 1] as linear light (IEC 61966-2-1)."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(c) -> np.ndarray:
    """Linear light in [0, 1] as display (sRGB) values (IEC 61966-2-1)."""
    c = np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1.0 / 2.4) - 0.055)


def hg_phase(cos_theta, g: float | None = None):
    """Henyey-Greenstein phase function times ``4 pi`` (spherical mean one).

    ``P(theta) = (1 - g^2) / (1 + g^2 - 2 g cos(theta))^(3/2)``, ``theta`` the
    angle between the light's direction of travel and the scattered ray; 1 for
    ``g = 0`` (isotropic). It is POV-Ray's ``scattering { 5, ... eccentricity g }``
    normalisation, so both backends scatter the same amount.

    References
    ----------
    Henyey, L. G. and Greenstein, J. L. (1941). Diffuse radiation in the galaxy.
    Astrophysical Journal 93, 70-83.
    """
    g = MIST_G if g is None else float(g)
    c = np.clip(np.asarray(cos_theta, dtype=np.float64), -1.0, 1.0)
    return (1.0 - g * g) / (1.0 + g * g - 2.0 * g * c) ** 1.5


def light_directions(scene: Scene, at) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(unit vector from ``at`` towards the light, linear RGB irradiance)`` of every
    light; a headlight of 1 at the camera when the scene has none."""
    at = np.asarray(at, dtype=np.float64)
    cam = scene.camera
    lights = scene.lights or ()
    out = []
    if not lights:
        v = np.asarray(cam.position, dtype=np.float64) - at
        return [(v / max(np.linalg.norm(v), 1e-12), np.ones(3))]
    for lt in lights:
        if lt.kind == "directional":
            v = np.asarray(lt.position, dtype=np.float64) - np.asarray(cam.focal_point, dtype=np.float64)
        else:
            v = np.asarray(lt.position, dtype=np.float64) - at
        out.append((v / max(np.linalg.norm(v), 1e-12), np.asarray(lt.color, dtype=np.float64) * lt.intensity))
    return out


def mist_centre(layer) -> np.ndarray:
    """Density-weighted centre of a volume layer (m), the grid centre if it is empty."""
    rho = np.asarray(layer.density, dtype=np.float64)
    o, s = np.asarray(layer.origin, dtype=np.float64), np.asarray(layer.spacing, dtype=np.float64)
    tot = rho.sum()
    if not tot > 0:
        return o + 0.5 * (np.asarray(rho.shape) - 1) * s
    idx = [np.arange(n) for n in rho.shape]
    c = [float((rho.sum(axis=tuple(a for a in range(3) if a != k)) * idx[k]).sum() / tot) for k in range(3)]
    return o + np.asarray(c) * s


def mist_albedo(material) -> np.ndarray:
    """Single-scattering albedo (RGB) of a mist material: its ``scattering``, in [0, 1]."""
    return np.clip(np.asarray(material.scattering, dtype=np.float64), 0.0, 1.0)


def mist_ambient(material) -> np.ndarray:
    """Linear radiance a thick mist of this material sends out by multiple
    scattering of the daylight, ``MIST_AMBIENT * albedo * color`` (see
    :func:`mist_radiance`)."""
    return MIST_AMBIENT * mist_albedo(material) * srgb_to_linear(material.color)


def mist_direct(scene: Scene, material, at, g: float | None = None) -> np.ndarray:
    """Linear radiance a thick mist at ``at`` sends to the camera by single
    scattering of the lights: ``albedo * color * sum_i E_i P(theta_i)``, with
    ``cos(theta_i)`` the cosine between the direction from ``at`` to light ``i``
    and the direction from the camera to ``at`` (:func:`hg_phase`)."""
    at = np.asarray(at, dtype=np.float64)
    view = at - np.asarray(scene.camera.position, dtype=np.float64)
    view /= max(np.linalg.norm(view), 1e-12)
    tot = np.zeros(3)
    for to_light, e in light_directions(scene, at):
        tot += e * hg_phase(float(to_light @ view), g)
    return mist_albedo(material) * srgb_to_linear(material.color) * tot


def mist_radiance(scene: Scene, material, at, g: float | None = None) -> np.ndarray:
    """Linear radiance of a thick mist seen by the camera at ``at``: the sum of
    :func:`mist_ambient` and :func:`mist_direct`.

    Notes
    -----
    A mist of droplets of ``d_m`` = 0.2 mm (size parameter ``pi d_m / lambda``
    about 1000) scatters without absorbing, strongly forwards: its asymmetry
    ``g = <cos theta>`` is 0.8 to 0.87 in the visible (Hansen and Travis
    1974, for water clouds of drops of a few to tens of microns, rising
    slowly towards 0.88 for larger drops), modelled with the Henyey-Greenstein
    phase function of that ``g`` (Henyey and Greenstein 1941). Along a ray
    the radiance obeys ``dL/ds = -sigma_t L + j``, ``sigma_t = extinction *
    density`` (:class:`mistviz.scenegraph.VolumeLayer`), with the source
    ``j = sigma_t * albedo * (MIST_AMBIENT * color + color * sum_i E_i P(theta_i))``:
    single scattering of each light ``i`` of irradiance ``E_i`` (the light's
    colour times its intensity, in POV-Ray's units, in which an isotropic
    thick medium returns the light's colour), and a term for the daylight
    that the sky sends from every direction and that the drops scatter many
    times, which no backend traces: a thick cloud is white whatever the
    phase function. ``L`` tends to ``j / sigma_t``, this function's value, in
    a thick mist, and to ``j s`` through a thin one. The lights reach the
    mist unattenuated in both backends (no self-shadowing).

    References
    ----------
    Hansen, J. E. and Travis, L. D. (1974). Light scattering in planetary
    atmospheres. Space Science Reviews 16, 527-610.
    Henyey, L. G. and Greenstein, J. L. (1941). Diffuse radiation in the
    galaxy. Astrophysical Journal 93, 70-83.
    """
    return mist_ambient(material) + mist_direct(scene, material, at, g)


def mist_background(scene: Scene) -> float:
    """Linear grey of what a mist is usually seen against: the mean of the two
    checker colours when there is a ground or a backdrop, else of the sky."""
    bg = scene.background
    if bg.ground_y is not None or bg.backdrop_z is not None:
        c = 0.5 * (np.asarray(bg.ground_color) + np.asarray(bg.ground_color2))
    else:
        c = 0.5 * (np.asarray(bg.sky_bottom) + np.asarray(bg.sky_top))
    return float(np.mean(srgb_to_linear(c)))


def crop_volume(layer: VolumeLayer) -> VolumeLayer:
    """``layer`` with its grid cut to the cells a 16-bit DF3 keeps above zero
    (density over ``0.5 / 65535`` of the maximum); the same layer if none is cut.

    The mist grid is padded for its widest splat kernel on every side
    (:func:`mistviz.geometry.mist.density_grid`), so much of its border holds
    next to nothing: on the falling-water frame a tenth of a metre on each side
    across the span. Both backends draw the cut grid: POV-Ray writes the same
    DF3 values (:func:`mistviz.backends.povray.write_df3`) into a smaller
    container, whose ray segments are split into the same number of media
    intervals, each shorter (an interval does not attenuate its own emission);
    the raster casts its rays through a smaller box (what it leaves out has an
    opacity under 1e-5 a cell)."""
    rho = np.asarray(layer.density, dtype=np.float64)
    peak = rho.max() if rho.size else 0.0
    if not peak > 0.0:
        return layer
    keep = np.round(rho / peak * 65535.0) > 0
    kept = [np.flatnonzero(keep.any(axis=tuple(a for a in range(3) if a != ax))) for ax in range(3)]
    lo, hi = [int(k[0]) for k in kept], [int(k[-1]) + 1 for k in kept]
    if lo == [0, 0, 0] and hi == list(rho.shape):
        return layer
    from dataclasses import replace

    o = np.asarray(layer.origin, dtype=np.float64) + np.asarray(lo) * np.asarray(layer.spacing, dtype=np.float64)
    return replace(layer, density=np.asarray(layer.density)[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]],
                   origin=tuple(float(v) for v in o))
