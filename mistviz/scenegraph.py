"""The scene graph: meshes, spheres, volumes, materials, camera, lights.

What :func:`mistviz.scene` (the API) returns and every backend draws.

Coordinates (m): ``x`` horizontal as in the simulation, ``y`` up as in the
simulation, ``z`` across the pseudo-3D slab (the slab spans
``-depth/2 <= z <= depth/2``). The backends (``mistviz.backends``) only read
these dataclasses; they never build geometry. Nothing here imports OpenGL.

Layers are named: ``structure`` (the solid walls, concrete, wider than the
slab), ``outline`` (the 2D polygons, as a flat mesh at z = 0 for previews),
``slab`` (the extruded water body of the paper), ``surface`` (the water's
surface reconstructed in 3D, :mod:`mistviz.geometry.surface`), ``whitewater``
(the aerated water as a scattering medium, :mod:`mistviz.geometry.whitewater`), ``beads``
(spheres on surface particles), ``mist`` (the volumetric mist).
:data:`LAYERS` lists them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

LAYERS = ("structure", "outline", "slab", "surface", "whitewater", "beads", "mist")


@dataclass(frozen=True)
class Material:
    """Surface or medium appearance.

    Attributes
    ----------
    name : "water", "mist", "ground", ...
    color : base RGB in [0, 1].
    opacity : raster opacity in [0, 1] (1 opaque).
    ior : index of refraction (1.33 for water; 1.0 for no refraction).
    specular, specular_power : raster highlight strength and exponent.
    reflection : fraction reflected at normal incidence for ray tracers that
        use Fresnel reflection (about 0.02 for water).
    absorption : RGB absorption coefficient of the medium (1/m); the colour a
        thick body of water takes.
    scattering : RGB scattering coefficient per unit density (volumes only).
    grain : relative amplitude of a fine procedural colour and bump noise
        (0: a plain surface; about 0.1 for concrete).
    """

    name: str
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    opacity: float = 1.0
    ior: float = 1.0
    specular: float = 0.0
    specular_power: float = 30.0
    reflection: float = 0.0
    absorption: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scattering: tuple[float, float, float] = (0.0, 0.0, 0.0)
    grain: float = 0.0


WATER = Material(name="water", color=(0.55, 0.75, 0.95), opacity=0.45, ior=1.33,
                 specular=0.8, specular_power=60.0, reflection=0.02,
                 absorption=(0.45, 0.09, 0.06))
MIST = Material(name="mist", color=(0.97, 0.98, 1.0), opacity=1.0, ior=1.0,
                scattering=(1.0, 1.0, 1.0))
#: aerated water: bubbles and drops of millimetres scatter without colour
#: (:mod:`mistviz.geometry.whitewater`)
WHITEWATER = Material(name="whitewater", color=(1.0, 1.0, 1.0), opacity=1.0, ior=1.0,
                      scattering=(1.0, 1.0, 1.0))
#: cast concrete: grey, slightly warm, matte, with a fine grain
CONCRETE = Material(name="concrete", color=(0.66, 0.64, 0.60), opacity=1.0, ior=1.0,
                    specular=0.04, specular_power=8.0, grain=0.10)


@dataclass(frozen=True)
class MeshLayer:
    """A triangle mesh: ``points`` (M, 3), ``faces`` (K, 3) int, ``normals`` (M, 3)
    point normals (unit, outward) or None.

    ``prisms``: the same solid as polygons extruded along z, ``(exterior (K, 2),
    holes, z0, z1)`` each, or None; a ray tracer draws these exactly (a
    triangle mesh seen along its edges lets a ray slip between two triangles)."""

    name: str
    points: np.ndarray
    faces: np.ndarray
    material: Material
    normals: np.ndarray | None = None
    prisms: tuple | None = None


@dataclass(frozen=True)
class SphereLayer:
    """Spheres: ``centers`` (K, 3) and one ``radius`` (m) for all."""

    name: str
    centers: np.ndarray
    radius: float
    material: Material


@dataclass(frozen=True)
class VolumeLayer:
    """A density grid and, for fast previews, weighted splat points.

    ``density`` (nx, ny, nz) float32 is the number of real droplets per cubic
    metre in each cell, the cell (i, j, k) centred at
    ``origin + (i, j, k) * spacing``. ``points`` (P, 3) and ``weights`` (P,)
    are the mist particles themselves, each standing for ``weights`` real
    droplets. ``extinction`` (m^2) converts droplet number density into an
    extinction coefficient (1/m): ``sigma_t = extinction * density``
    (geometric cross-section times the extinction efficiency, about 2).
    """

    name: str
    density: np.ndarray
    origin: tuple[float, float, float]
    spacing: tuple[float, float, float]
    material: Material
    points: np.ndarray | None = None
    weights: np.ndarray | None = None
    extinction: float = 0.0

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(self.density.shape)

    @property
    def bounds(self) -> tuple[float, float, float, float, float, float]:
        o, s, n = np.asarray(self.origin), np.asarray(self.spacing), np.asarray(self.shape)
        hi = o + (n - 1) * s
        return (o[0], hi[0], o[1], hi[1], o[2], hi[2])


@dataclass(frozen=True)
class Camera:
    """A perspective camera; ``view_angle`` is the vertical field of view (deg)."""

    position: tuple[float, float, float]
    focal_point: tuple[float, float, float]
    view_up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    view_angle: float = 30.0


@dataclass(frozen=True)
class Light:
    """A light; ``kind`` is "point" (at ``position``) or "directional"
    (from ``position`` towards the focal point). ``soft`` is the angular
    diameter (deg) of the source as seen from the scene: 0 for sharp
    shadows, a few degrees for a sun with soft shadows (ray tracers only).
    ``shadowless``: the light casts no shadows (a fill that stands for the
    sky's light, which reaches into shadows)."""

    position: tuple[float, float, float]
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    kind: str = "directional"
    soft: float = 0.0
    shadowless: bool = False


@dataclass(frozen=True)
class Background:
    """Sky gradient and a ground plane at height ``ground_y`` (m).

    ``ground_style`` "checker": a checker of square size ``checker`` (m; 0 for
    plain) in ``ground_color`` and ``ground_color2``, so that refraction
    shows; "grass": a mottled field of the two colours, patches about
    ``grass_scale`` (m) across. ``backdrop_z``: a vertical wall of the ground's
    pattern behind the slab (None: open sky). ``horizon``: the sky runs from
    ``sky_bottom`` at the horizon to ``sky_top`` at the top of the image
    (daylight: a pale horizon); else from the bottom of the image to its top."""

    sky_top: tuple[float, float, float] = (0.35, 0.55, 0.85)
    sky_bottom: tuple[float, float, float] = (0.85, 0.9, 0.95)
    ground_y: float | None = None
    ground_color: tuple[float, float, float] = (0.45, 0.42, 0.38)
    ground_color2: tuple[float, float, float] = (0.3, 0.28, 0.25)
    checker: float = 0.0
    backdrop_z: float | None = None  # a vertical checkered wall behind the slab
    ground_style: str = "checker"
    grass_scale: float = 0.25
    horizon: bool = False

    def __post_init__(self):
        if self.ground_style not in GROUND_STYLES:
            from sim.errors import UserError

            raise UserError(f"Unknown ground style {self.ground_style!r}; choose from "
                            f"{', '.join(GROUND_STYLES)}.")


GROUND_STYLES = ("checker", "grass")
#: an outdoor look: a daylight sky and a grass field
DAYLIGHT = dict(sky_top=(0.25, 0.45, 0.78), sky_bottom=(0.78, 0.86, 0.95),
                ground_color=(0.30, 0.40, 0.17), ground_color2=(0.45, 0.48, 0.26),
                ground_style="grass", horizon=True)


@dataclass(frozen=True)
class Scene:
    """Everything a backend needs to draw one still."""

    camera: Camera
    meshes: tuple[MeshLayer, ...] = ()
    spheres: tuple[SphereLayer, ...] = ()
    volumes: tuple[VolumeLayer, ...] = ()
    lights: tuple[Light, ...] = ()
    background: Background = field(default_factory=Background)
    bounds: tuple[float, float, float, float, float, float] = (0, 1, 0, 1, -0.1, 0.1)
    d: float = 0.01
    t: float = 0.0
    layers: tuple[str, ...] = LAYERS
    #: (layer, note) pairs: where a layer's data came from (the whitewater's void fraction: the
    #: run's nappe model, or the estimate without one)
    notes: tuple[tuple[str, str], ...] = ()

    def layer_names(self) -> list[str]:
        return [m.name for m in self.meshes] + [s.name for s in self.spheres] + [v.name for v in self.volumes]

    def layer_summary(self) -> str:
        """The drawn layers, each with its notes in brackets (``"surface, whitewater (void fraction
        from nappe.json)"``); "background only" when none is drawn."""
        notes: dict[str, list[str]] = {}
        for name, note in self.notes:      # a layer may carry several (the sheet's air and the plunge's)
            notes.setdefault(name, []).append(note)
        return ", ".join(f"{n} ({'; '.join(notes[n])})" if n in notes else n
                         for n in self.layer_names()) or "background only"

