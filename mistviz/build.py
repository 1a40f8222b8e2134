"""From one particle snapshot to a backend-neutral :class:`mistviz.scene.Scene`.

Layers (:data:`mistviz.scene.LAYERS`), each computed only when asked for:

``outline``  MeshLayer "outline": the outline polygons triangulated, flat at
             z = 0, normals +z, material WATER.
``slab``     MeshLayer "slab": every body extruded over
             ``-depth/2 <= z <= depth/2``, ``depth = depth_factor * d``; closed,
             outward point normals (smooth on the sides, flat on the caps),
             material WATER (ior 1.33). Where a body's surface is broken
             (the broken surface particles below) its section varies across
             the span: the surface there moves inward by up to 1.5 d along
             a profile across the span keyed by the particles' ids
             (:func:`mistviz.geometry.fragments.ragged_offsets`). Fragments
             (small bodies broken off the sheet) are extruded in short
             pieces, one per row across the slab, rounded off towards their
             ends and each shifted, scaled and turned in the plane by its
             own keyed amount, instead of logs
             over the whole depth; ``FragmentParams(rows=0, ragged=0)``
             draws every body as the paper did.
``surface``  MeshLayer "surface": the water's surface in 3D, reconstructed by
             splashsurf from the water particles laid out across the span
             (:mod:`mistviz.geometry.surface`): the sheet in layers ``d``
             apart, each moved across the flow by a disturbance field whose
             amplitude is Ervine and Falvey's turbulent spread of a jet's
             face (``Tu`` of the run's ``run.toml``, else 1.5 %), the
             fragments as rows of Rayleigh-Plateau drops; closed, smooth,
             outward point normals, material WATER. With the run's nappe
             model (``nappe``) the intact jet, from the crest edge to the
             model's breakup length or the jet's foot, is the model's sheet
             instead (:mod:`mistviz.geometry.sheet`; its particles and the
             mist clouds isolated off it are left out); ``Scene.notes``
             says which. The default look's water (``slab`` and ``beads``
             are the paper's).
``whitewater`` VolumeLayer "whitewater": the aerated water, a scattering
             medium around the surface's 3D particles weighted by their void
             fraction (:mod:`mistviz.geometry.whitewater`: Ervine and Falvey's
             mixing layer on each face of the sheet, half air; the broken
             jet half air), as a number density of 2 mm bubbles; white,
             thicker the farther the water has fallen. The default look's.
``beads``    SphereLayer "beads": ``bead_rows`` spheres of diameter ``d`` on
             the broken surface particles (label 1 and, by
             :func:`mistviz.geometry.beads.broken_surface`, in a fragment,
             near spray or where the outline curves tightly), material
             WATER; on a fragment, only within its pieces
             (``bead_rows * L / depth`` per piece of length ``L``, at least
             one). ``BeadParams(rule="all")``: on every surface particle, as
             the paper.
``mist``     VolumeLayer "mist": the SPS clouds of the isolated particles
             (label 2) in ``mist_rows`` = 9 rows, as a droplet number density
             (1/m^3) and weighted splat points (at most ``mist_points`` = 256
             per cloud and row), material MIST; built only when
             the snapshot has isolated particles. In a run
             (:func:`scene_for_run`) each row is a place of its own across the
             span and holds the clouds of the run's event stream a delay of
             its own earlier (:func:`stream_clouds`): the mist of many
             independent breakup events, not copies of one; a lone snapshot
             (or ``mist_delay = 0``, the paper look) puts every cloud in every
             row. A cloud whose particle lies inside the water (its row's
             water: :func:`mistviz.geometry.mist.under_water`, inside what
             the surface reconstruction encloses or, over the plunge pool,
             below its local free surface) is left out: mist is droplets
             in air, and the particles of the plunge point that the pool
             takes in keep their clouds through a brief rejoin
             (:func:`run_clouds`). Without a mist file the layer is left out and a warning
             names the command that writes one (``falling-water mist
             --from-run``); the Gaussian fallback of
             :mod:`mistviz.geometry.mist` is drawn only when asked for
             (``mist_fallback=True``): a cloud of no flow of its own, it
             read as one large white ball over any geometry scene.

A layer with nothing in it (no surface particles, no isolated ones) is left
out of ``Scene.meshes`` / ``spheres`` / ``volumes``; ``Scene.layers`` lists the
layers asked for. The same ``seed`` gives the same scene, array for array,
and a particle's beads and mist do not change from frame to frame except as
the particle moves and ages.

``structure`` MeshLayer "structure": the solid walls (from ``walls.json``,
             else from the wall and dummy particles) extruded across and
             beyond the slab, and a concrete apron at the ground level,
             material CONCRETE (:mod:`mistviz.geometry.structure`).

The camera looks from the +z side, 25 degrees to the +x side and 10 degrees
above, far enough that the box of its view (:func:`view_camera`: ``jet``, the
falling water from the crest to where it lands, by default; ``all``;
``pool``) fits a 30-degree vertical field of view at the image's aspect ratio.
A key light, a sun with soft shadows in POV-Ray, comes from the upper right
front (it lights the downstream face of a weir and the nappe's front), a
sky-blue fill light (0.45, no shadows: the sky's light) from the left. The ``daylight``
background is a sky and a grass field at the ground level (``ground_y`` of
``walls.json``: the outflow level of the falling water, the underside of a
tank; else the structure's lowest point, else one ``d`` below the lowest
particle); ``checker`` puts a checkered ground (squares of 10 d) there and a
checkered backdrop behind the slab, so that refraction shows.
"""

from __future__ import annotations

import dataclasses
import functools
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from sim.errors import UserError
from sim.state import BULK, FLUID, ISOLATED, SURFACE

from .scene import (CONCRETE, DAYLIGHT, LAYERS, MIST, WATER, WHITEWATER, Background, Camera, Light, MeshLayer, Scene,
                    SphereLayer, VolumeLayer)


def _load(snap, d=None) -> dict[str, Any]:
    from .io import complete_snapshot, load_particles

    if isinstance(snap, (str, Path)):
        return load_particles(snap, d=d)
    if isinstance(snap, dict):
        return complete_snapshot(snap, d=d)
    raise UserError("The snapshot must be a file path or a dict of particle arrays.")


def default_camera(lo, hi, *, view_angle: float = 30.0, azimuth: float = 25.0, elevation: float = 10.0,
                   aspect: float = 4.0 / 3.0) -> Camera:
    """A camera on the +z side that frames the box ``lo..hi`` (3-vectors, m).

    The box's extent seen from the view direction (azimuth about y from +z
    towards +x, elevation above the x-z plane) must fit the vertical field of
    view ``view_angle`` and the horizontal one at ``aspect``; 10 % margin.
    """
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    c = 0.5 * (lo + hi)
    hx, hy, hz = 0.5 * (hi - lo)
    az, el = np.radians(azimuth), np.radians(elevation)
    tv = np.tan(np.radians(view_angle) / 2)
    w = hx * np.cos(az) + hz * np.sin(az)
    h = hy * np.cos(el) + (hz * np.cos(az) + hx * np.sin(az)) * np.sin(el)
    dist = 1.1 * max(h / tv, w / (tv * aspect)) + hz
    direction = np.array([np.sin(az) * np.cos(el), np.sin(el), np.cos(az) * np.cos(el)])
    return Camera(position=tuple(float(v) for v in c + dist * direction),
                  focal_point=tuple(float(v) for v in c), view_up=(0.0, 1.0, 0.0), view_angle=view_angle)


def _lights(cam: Camera) -> tuple[Light, ...]:
    c = np.asarray(cam.focal_point)
    dist = float(np.linalg.norm(np.asarray(cam.position) - c))
    key = np.array([0.45, 0.8, 0.65])
    fill = np.array([-0.8, 0.3, 0.6])
    key, fill = key / np.linalg.norm(key), fill / np.linalg.norm(fill)
    return (Light(position=tuple(float(v) for v in c + dist * key), color=(1.0, 0.97, 0.92), intensity=1.0,
                  kind="directional", soft=SUN_SOFT),
            Light(position=tuple(float(v) for v in c + dist * fill), color=(0.85, 0.92, 1.0),
                  intensity=0.45, kind="directional", shadowless=True))


#: angular diameter (deg) of the key light: a sun whose shadows are soft in POV-Ray
SUN_SOFT = 3.0


def stage_background(lo, hi, ground_y: float, d: float) -> Background:
    """The checkered ground at ``ground_y`` (squares of 10 d) and the checkered
    backdrop a quarter of the box's larger side behind the box ``lo..hi``."""
    span = float(max(hi[0] - lo[0], hi[1] - lo[1]))
    return Background(ground_y=float(ground_y), checker=10.0 * d, backdrop_z=float(lo[2] - 0.25 * span))


def _layers(layers) -> tuple[str, ...]:
    if isinstance(layers, str):
        layers = (layers,)
    unknown = [x for x in layers if x not in LAYERS]
    if unknown:
        raise UserError(f"Unknown layer {unknown[0]!r}; choose from {', '.join(LAYERS)}.")
    return tuple(x for x in LAYERS if x in layers)


@dataclass(frozen=True, kw_only=True)
class SceneConfig:
    """How a snapshot becomes a scene: what is drawn, how, and from where.

    Frozen; vary it with :meth:`replace` (or :func:`dataclasses.replace`).
    The named looks (:data:`LOOKS`) are presets of it. What belongs to the
    data rather than to the look (the snapshot, its mist and walls files,
    its particle diameter) is given to :func:`build_scene` beside it.

    Attributes
    ----------
    layers : names from :data:`mistviz.scene.LAYERS` (default: structure,
        surface, whitewater, mist; the paper look: structure, slab, beads, mist).
    depth_factor : slab depth in particle diameters (the paper: 40).
    bead_rows : beads per surface particle across the depth.
    mist_rows : places across the depth where an isolated particle's line of
        water breaks up, each with its own cloud (the paper: 4 copies of one);
        9 = 40 / 4.5, the Rayleigh-Plateau spacing of 4.5 d
        (:mod:`mistviz.geometry.mist`, "Across the span").
    mist_delay : in a run (:func:`scene_for_run`), row ``k`` draws the clouds of
        the run's event stream ``tau_k`` earlier, ``tau_k`` a seeded permutation
        of ``k * mist_delay / mist_rows`` (:func:`stream_clouds`); 0: every row
        the same clouds, as the paper.
    seed : seed of the bead jitter and of the mist subsets.
    grid_spacing : mist grid spacing (m); None: at least d/2, at most 2^21 nodes.
    camera : a :class:`Camera`; None for the view's default.
    mist_points : most mist particles drawn per cloud and row.
    outline_params : :class:`mistviz.geometry.outline.OutlineParams`.
    fragment_params : :class:`mistviz.geometry.fragments.FragmentParams`
        (``rows = 0``: every body over the whole depth, as the paper;
        ``ragged = 0``: the broken end of the sheet the same across the span).
    bead_params : :class:`mistviz.geometry.beads.BeadParams` (``rule="all"``:
        beads on every surface particle, as the paper).
    view : the default camera's framing, from :data:`VIEWS` (when ``camera``
        is None; :func:`view_camera`).
    aspect : image width over height that the default camera frames for.
    background : "daylight" (sky, grass, the ground at the walls' ground
        level) or "checker" (checkered ground and backdrop, for refraction).
    structure_params : :class:`mistviz.geometry.structure.StructureParams`.
    surface_params : :class:`mistviz.geometry.surface.SurfaceParams`; None:
        the defaults with the run's ``Tu`` (:func:`scene_for_run`).
    sheet_params : :class:`mistviz.geometry.sheet.SheetParams`: with the run's nappe model, the
        intact jet drawn as the model's sheet down to its breakup length or foot
        (``SheetParams(enabled=False)``: the particles' surface all the way).
    mist_fallback : without a mist file, draw the Gaussian fallback clouds
        (:func:`mistviz.geometry.mist.fallback_clouds`) instead of leaving the
        mist out.
    mist_fraction : the share of the water an isolated particle stands for
        (``d^2`` times the depth) that its mist holds, over all its rows: the
        mist's optical depth follows its mass, not the number of rows. 0.05:
        the droplets of ``d_m`` = 0.2 mm are the fine tail of a broken jet,
        whose water stays mostly in drops of millimetres (drawn by the
        surface); a chosen value, to be set from a drop-size distribution.
        None: one particle's volume in every row (the paper, whose 4 rows
        drew 4 copies of one cloud; 9 rows then held 22 % of the water as
        0.2 mm droplets and drew the mist as cotton balls).
    """

    layers: tuple[str, ...] = ("structure", "surface", "whitewater", "mist")
    depth_factor: float = 40.0
    bead_rows: int = 8
    mist_rows: int = 9
    mist_delay: float = 0.5
    seed: int = 0
    grid_spacing: float | None = None
    camera: Camera | None = None
    mist_points: int = 256
    outline_params: Any = None
    fragment_params: Any = None
    bead_params: Any = None
    view: str = "jet"
    aspect: float = 4.0 / 3.0
    background: str = "daylight"
    structure_params: Any = None
    surface_params: Any = None
    mist_fallback: bool = False
    mist_fraction: float | None = 0.05
    sheet_params: Any = None

    def __post_init__(self):
        object.__setattr__(self, "layers", _layers(self.layers))
        if self.depth_factor <= 0 or self.bead_rows < 1 or self.mist_rows < 1 or self.mist_points < 1:
            raise UserError("depth_factor must be positive and bead_rows, mist_rows, mist_points at least 1.")
        if not (np.isfinite(self.mist_delay) and self.mist_delay >= 0):
            raise UserError(f"mist_delay must be 0 s or more, not {self.mist_delay}.")
        if self.view not in VIEWS:
            raise UserError(f"Unknown view {self.view!r}; choose from {', '.join(VIEWS)}.")
        if self.background not in BACKGROUNDS:
            raise UserError(f"Unknown background {self.background!r}; choose from {', '.join(BACKGROUNDS)}.")
        if not self.aspect > 0:
            raise UserError(f"The aspect ratio must be positive, not {self.aspect}.")

    def replace(self, **changes) -> "SceneConfig":
        """A copy with ``changes``; an unknown name is a :class:`UserError`."""
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - names)
        if unknown:
            raise UserError(f"Unknown scene option {unknown[0]!r}; choose from {', '.join(sorted(names))}.")
        return dataclasses.replace(self, **changes)


def build_scene(snap, config: SceneConfig | None = None, *, mist=None, walls=None, d: float | None = None,
                clouds: dict | None = None, nappe=None, **options) -> Scene:
    """Build the scene of one snapshot (layers and defaults in the module docstring).

    Parameters
    ----------
    snap : a particle file (:func:`mistviz.io.load_particles`) or its dict.
    config : a :class:`SceneConfig` (a look of :data:`LOOKS`); None: the default.
    mist : path to ``mist.npz``, its dict, or None (Gaussian fallback).
    walls : the walls file (``walls.json`` path, or its :func:`sim.io.read_walls`
        dict) for the ``structure`` layer and the ground; None: the
        structure from the snapshot's wall and dummy particles.
    d : particle diameter for files that do not store it (else estimated).
    clouds : the particles that carry a mist cloud and their clouds' ages,
        ``{"id", "age", "weight", "birth", "pos"}`` (:func:`run_clouds`, which keeps
        a cloud through a brief rejoin); None: the isolated particles of the
        snapshot at their ``iso_age``.
    nappe : the nappe model of the run (``nappe.json`` path, a run folder holding one, or its
        :func:`sim.io.read_nappe_json` dict) for the ``whitewater`` layer's void fraction
        (:func:`mistviz.geometry.whitewater.nappe_void_fraction`); None: the estimate of
        :func:`mistviz.geometry.whitewater.void_fraction`, and ``Scene.notes`` says so.
    options : fields of :class:`SceneConfig` to change (``layers=...``,
        ``view="all"``, ...).

    Returns
    -------
    :class:`mistviz.scene.Scene`, lengths in metres, density in droplets/m^3.
    """
    cfg = (config or SceneConfig()).replace(**options) if options else (config or SceneConfig())
    (layers, depth_factor, bead_rows, mist_rows, seed, grid_spacing, camera, mist_points, outline_params,
     fragment_params, bead_params, view, aspect, background, structure_params) = (
        cfg.layers, cfg.depth_factor, cfg.bead_rows, cfg.mist_rows, cfg.seed, cfg.grid_spacing, cfg.camera,
        cfg.mist_points, cfg.outline_params, cfg.fragment_params, cfg.bead_params, cfg.view, cfg.aspect,
        cfg.background, cfg.structure_params)
    data = _load(snap, d=d)
    d = float(data["d"])
    depth = depth_factor * d
    pos, kind, label = data["pos"], data["kind"], data["label"]
    fluid = kind == FLUID
    water = fluid & ((label == BULK) | (label == SURFACE))
    surface = fluid & (label == SURFACE)
    iso = fluid & (label == ISOLATED)

    meshes, spheres, volumes = [], [], []
    notes: list[tuple[str, str]] = []
    nappe_data = None
    if nappe is not None and ("whitewater" in layers or "surface" in layers):
        from sim.io import read_nappe_json

        nappe_data = nappe if isinstance(nappe, dict) else read_nappe_json(nappe)
    box = [pos[fluid] if fluid.any() else pos]
    bodies, whole, frags, spans, members, trans, centres = [], [], [], [], [], [], []
    broken = np.zeros(len(pos), dtype=bool)
    in_frag = np.zeros(len(pos), dtype=bool)
    if "outline" in layers or "slab" in layers or "beads" in layers:
        from .geometry.beads import BeadParams, broken_surface
        from .geometry.fragments import (FragmentParams, inside, piece_spans, piece_transforms,
                                         split_fragments)
        from .geometry.outline import body_area, fluid_outline

        fprm = fragment_params or FragmentParams()
        bprm = bead_params or BeadParams()
        if "outline" in layers or "slab" in layers or fprm.rows > 0 or bprm.rule == "broken":
            bodies = fluid_outline(pos[water], d, outline_params)
        whole, frags = split_fragments(bodies, d, fprm)
        w_idx = np.flatnonzero(water)
        for b in frags:
            m = w_idx[inside(b, pos[water])]
            key = int(data["id"][m].min()) if len(m) else int(round(b[0][:, 0].mean() / d))
            members.append(m)
            in_frag[m] = True
            spans.append(piece_spans(key, body_area(b), d, depth, fprm, seed))
            trans.append(piece_transforms(key, fprm, seed))
            centres.append(b[0].mean(axis=0))
        if surface.any() and ("beads" in layers or ("slab" in layers and fprm.ragged > 0)):
            s_idx = np.flatnonzero(surface)
            broken[s_idx] = broken_surface(pos[s_idx], bodies, in_frag[s_idx], d, replace(bprm, rule="broken"),
                                           isolated_pos=pos[iso], wall_pos=pos[kind != FLUID])
    if bodies and "outline" in layers:
        from .geometry.slab import outline_mesh

        p, f, n = outline_mesh(bodies)
        meshes.append(MeshLayer("outline", p, f, WATER, n))
    if bodies and "slab" in layers:
        from .geometry.fragments import ragged_offsets, rotate_normals, transform_piece
        from .geometry.slab import extrude_body, extrude_body_ragged, extrude_body_tapered, merge_meshes

        parts = []
        rag = broken & ~in_frag
        for i, (ext, holes) in enumerate(whole):
            off = (ragged_offsets((ext, holes), pos[rag], data["id"][rag], d, depth, fprm, seed)
                   if fprm.ragged > 0 and rag.any() else None)
            try:
                if off is not None:
                    try:
                        parts.append(extrude_body_ragged(ext, holes, depth, off))
                        continue
                    except ValueError:
                        pass      # a moved cap VTK cannot triangulate: the plain extrusion
                parts.append(extrude_body(ext, holes, depth))
            except ValueError as exc:
                warnings.warn(f"water body {i} left out of the slab: {exc}", RuntimeWarning, stacklevel=2)
        for (ext, holes), sp, tr, c in zip(frags, spans, trans, centres):
            for (zc, L), t in zip(sp, tr):
                try:
                    p, fc, n = (extrude_body_tapered(ext, holes, L, end_scale=fprm.end_scale)
                                if fprm.end_scale < 1 else extrude_body(ext, holes, L))
                except ValueError:
                    continue      # a sliver VTK cannot triangulate
                p = p + np.array([0.0, 0.0, zc])
                p[:, :2] = transform_piece(p[:, :2], c, t, d)
                parts.append((p, fc, rotate_normals(n, t[3])))
        p, f, n = merge_meshes(parts)
        if len(f):
            meshes.append(MeshLayer("slab", p, f, WATER, n))
    sheet_ext = None
    if ("surface" in layers or "whitewater" in layers) and water.any():
        from .geometry import surface as gsurf

        sprm = cfg.surface_params or gsurf.SurfaceParams()
        wpos, wvel, wid = pos[water], data["vel"][water], data["id"][water]
        c_imp = None
        if "whitewater" in layers:
            from .geometry import whitewater as gww

            # the air taken in where the jet plunges into the pool, from all the water's flow
            # (the jet's particles, left to the sheet below, included)
            c_imp = gww.impact_void_fraction(wpos, wvel, d, pool_outline(walls))
        # the intact jet from the nappe model, down to its breakup length or its foot
        # (mistviz.geometry.sheet); its particles are left to the sheet
        shprm, shground = None, None
        if nappe_data is not None:
            from .geometry import sheet as gsheet
            from .geometry import structure as gs_

            shprm = cfg.sheet_params or gsheet.SheetParams()
            if shprm.enabled:
                shground = gs_.ground_level(gs_.load_walls(walls), [])
                sheet_ext = gsheet.sheet_extent(nappe_data, d, shground, shprm)
        if sheet_ext is not None:
            keep = ~gsheet.jet_mask(wpos, nappe_data, d, sheet_ext, shprm)
            # a small piece against the intact jet (within the surface kernel's reach, ``join``)
            # is the jet's own water come loose at the resolution, as its mist clouds are: left
            # to the sheet too, not drawn as a row of drops beside it
            kpos = wpos[keep]
            kpc = gsurf.pieces(kpos, d)
            if len(kpc):
                small = (np.bincount(kpc)[kpc] < sprm.max_fragment) & (kpc != 0)
                off = gsurf.near_pieces(kpos, kpc, small, wpos[~keep], sprm.join * d)
                keep[np.flatnonzero(keep)[off]] = False
            wpos, wvel, wid = wpos[keep], wvel[keep], wid[keep]
            c_imp = None if c_imp is None else c_imp[keep]
            w_label = label[water][keep]
            if "surface" in layers:
                notes.append(("surface", sheet_ext.note()))
        else:
            w_label = label[water]
            if "surface" in layers:
                notes.append(("surface", "particles only: no nappe.json" if nappe_data is None
                              else "particles only: the sheet is off"))
        if "whitewater" in layers:
            from .geometry import whitewater as gww

            if nappe_data is not None:
                # the jet's profiles end where it lands in the pool; the pool's air is the impact's
                foot = sheet_ext
                if foot is None:
                    from .geometry import sheet as gsheet
                    from .geometry import structure as gs_

                    foot = gsheet.sheet_extent(nappe_data, d, gs_.ground_level(gs_.load_walls(walls), []),
                                               cfg.sheet_params or gsheet.SheetParams())
                c = gww.nappe_void_fraction(wpos, nappe_data, d,
                                            s_end=None if foot is None else foot.s_foot)
                notes.append(("whitewater", "void fraction from nappe.json"))
            else:
                c = gww.void_fraction(wvel, w_label == SURFACE, gsurf.fragment_mask(wpos, d, sprm), d,
                                      sprm.turbulence())
                notes.append(("whitewater", "void fraction estimated: no nappe.json"))
            if np.any(c_imp > 0):
                c = np.maximum(c, c_imp)
                notes.append(("whitewater", f"the plunge point's air on {int(np.count_nonzero(c_imp > 1e-3))} "
                                            f"pool particles"))
            P, c3 = gsurf.span_particles(wpos, wvel, wid, d, depth, sprm, seed, values=c)
        else:
            P = gsurf.span_particles(wpos, wvel, wid, d, depth, sprm, seed)
        if "surface" in layers:
            p, f, n = gsurf.reconstruct(P, d, sprm)
            p, n = gsurf.churn_surface(p, f, n, wpos, wvel, d, sprm, seed)
            if sheet_ext is not None:
                sp, sf, sn = gsheet.sheet_mesh(nappe_data, d, depth, sheet_ext, shprm, sprm, seed)
                p, f, n = np.concatenate([p, sp]), np.concatenate([f, sf + len(p)]), np.concatenate([n, sn])
            if len(f):
                meshes.append(MeshLayer("surface", p, f, WATER, n))
        if "whitewater" in layers:
            from .geometry.mist import density_grid

            wp, wb = gww.whitewater_points(P, c3, d)
            if sheet_ext is not None:
                sp, sb = gsheet.sheet_whitewater(nappe_data, d, depth, sheet_ext, shprm, sprm, seed)
                wp, wb = np.concatenate([wp, sp]), np.concatenate([wb, sb])
            if len(wp):
                dens, origin, s = density_grid(wp, wb, spacing=grid_spacing, min_spacing=0.5 * d,
                                               sigma=None if gww.KERNEL is None else gww.KERNEL * d)
                volumes.append(VolumeLayer("whitewater", dens, origin, (s, s, s), WHITEWATER, points=wp,
                                           weights=wb, extinction=gww.extinction_cross_section()))
    for ext, _ in bodies:
        box.append(ext)
    if "beads" in layers and surface.any():
        from .geometry.beads import bead_centers
        from .geometry.fragments import transform_piece

        sel = surface if bprm.rule == "all" else broken
        main = sel & ~in_frag
        c = [bead_centers(pos[main], data["id"][main], d, depth, rows=bead_rows, seed=seed)]
        for m, sp, tr, cen in zip(members, spans, trans, centres):
            s_idx = m[sel[m]]
            for k, ((zc, L), t) in enumerate(zip(sp, tr)):
                nb = max(1, int(round(bead_rows * L / depth)))
                ids = data["id"][s_idx].astype(np.int64) * 64 + k
                cc = bead_centers(pos[s_idx], ids, d, L, rows=nb, seed=seed) + np.array([0.0, 0.0, zc])
                cc[:, :2] = transform_piece(cc[:, :2], cen, t, d)
                c.append(cc)
        c = np.concatenate(c)
        if len(c):
            spheres.append(SphereLayer("beads", c, 0.5 * d, WATER))
    c_row, c_water = None, None
    if clouds is not None:
        c_pos = np.asarray(clouds["pos"], dtype=np.float64).reshape(-1, 2)
        ok = np.isfinite(c_pos).all(axis=1)
        c_pos = c_pos[ok]
        c_id = np.asarray(clouds["id"], dtype=np.int64).reshape(-1)[ok]
        c_age = np.asarray(clouds["age"], dtype=np.float64).reshape(-1)[ok]
        c_w = np.asarray(clouds["weight"], dtype=np.float64).reshape(-1)[ok]
        c_birth = np.asarray(clouds["birth"], dtype=np.float64).reshape(-1, 2)[ok]
        if clouds.get("row") is not None:
            c_row = np.asarray(clouds["row"], dtype=np.int64).reshape(-1)[ok]
            c_water = clouds.get("water")
    else:
        c_pos, c_id = pos[iso], data["id"][iso]
        c_age = data["iso_age"][iso]
        c_w = None
        c_birth = data["iso_pos"][iso] if "iso_pos" in data else None
    if sheet_ext is not None and "mist" in layers and len(c_pos):
        # the clouds of particles isolated off the intact jet, or off the water flowing over the
        # crest into it, are the resolution's breakup, not the water's: the model's spray is the
        # sheet's white water (mistviz.geometry.sheet)
        where = c_pos if c_birth is None else np.where(np.isfinite(c_birth).all(axis=1)[:, None], c_birth, c_pos)
        on_jet = gsheet.jet_mask(where, nappe_data, d, sheet_ext, shprm) | gsheet.approach_mask(where, nappe_data)
        if on_jet.any():
            notes.append(("mist", f"{int(on_jet.sum())} of {len(c_pos)} clouds, isolated off the intact jet, "
                                  f"left out"))
            k = ~on_jet
            c_pos, c_id, c_age, c_birth = c_pos[k], c_id[k], c_age[k], None if c_birth is None else c_birth[k]
            c_w = None if c_w is None else c_w[k]
            c_row = None if c_row is None else c_row[k]
    if "mist" in layers and len(c_pos):
        # mist is droplets in air: a cloud whose particle is now inside the water (gone under the
        # pool's surface at the plunge point, back in a body of water) is not drawn; each row
        # against the water of its own moment (stream_clouds)
        from .geometry.mist import under_water

        pool = pool_outline(walls)
        pool_x = None if pool is None else (float(pool[:, 0].min()), float(pool[:, 0].max()))
        wet = np.zeros(len(c_pos), dtype=bool)
        if c_row is None:
            wet = under_water(c_pos, pos[water], d, pool_x)
        else:
            for k in np.unique(c_row):
                g = np.flatnonzero(c_row == k)
                wk = pos[water] if c_water is None or c_water[k] is None else c_water[k]
                wet[g] = under_water(c_pos[g], wk, d, pool_x)
        if wet.any():
            notes.append(("mist", f"{int(wet.sum())} of {len(c_pos)} clouds, under the water, left out"))
            k = ~wet
            c_pos, c_id, c_age, c_birth = c_pos[k], c_id[k], c_age[k], None if c_birth is None else c_birth[k]
            c_w = None if c_w is None else c_w[k]
            c_row = None if c_row is None else c_row[k]
    if "mist" in layers and len(c_pos) and mist is None and not cfg.mist_fallback:
        warnings.warn("No mist file given: the mist layer is left out; write one with 'falling-water mist "
                      "--out RUN --from-run RUN' (or ask for the Gaussian fallback, --mist-fallback).",
                      UserWarning, stacklevel=2)
    elif "mist" in layers and len(c_pos):
        from .geometry import mist as gm

        # one group of clouds per row of its own moment (stream_clouds), else one for all rows
        if c_row is None:
            groups = [(np.arange(len(c_pos)), None, pos[water])]
        else:
            if np.any((c_row < 0) | (c_row >= mist_rows)):
                raise UserError(f"The clouds name rows outside 0 to {mist_rows - 1}; build them with the "
                                f"scene's mist_rows.")
            groups = [(np.flatnonzero(c_row == k), k,
                       pos[water] if c_water is None or c_water[k] is None else c_water[k])
                      for k in np.unique(c_row)]
        parts = []
        if mist is None:
            warnings.warn("No mist file given: the mist of the isolated particles is the Gaussian "
                          "fallback (mistviz.geometry.mist); give mist.npz for the SPS clouds.",
                          UserWarning, stacklevel=2)
            for g, k, _ in groups:
                parts.append(gm.fallback_clouds(c_pos[g], c_age[g], c_id[g], d=d, depth=depth,
                                                rows=mist_rows, seed=seed, points_per_cloud=mist_points,
                                                cloud_weight=None if c_w is None else c_w[g],
                                                row=None if k is None else np.full(len(g), k)))
            d_m = gm.FALLBACK_D_M
        else:
            md = gm.load_mist(mist)
            vx = data["vel"][water, 0].sum() if water.any() else 0.0
            for g, k, wp in groups:
                parts.append(gm.place_clouds(c_pos[g], c_age[g], c_id[g], md, depth=depth,
                                             rows=mist_rows, seed=seed, points_per_cloud=mist_points,
                                             flow_sign=1.0 if vx >= 0 else -1.0, water_pos=wp,
                                             extent=(d, d), birth_pos=None if c_birth is None else c_birth[g],
                                             cloud_weight=None if c_w is None else c_w[g],
                                             row=None if k is None else np.full(len(g), k))[:2])
            d_m = md["d_m"]
        pts = np.concatenate([p for p, _ in parts])
        w = np.concatenate([x for _, x in parts])
        if cfg.mist_fraction is not None:
            # each row's cloud holds the droplets of one particle's volume d^3; the isolated
            # particle stands for the water of d^2 x depth: its mist, over all rows, a
            # mist_fraction of that, whatever the number of rows
            w = w * (cfg.mist_fraction * depth_factor / mist_rows)
        if len(pts):
            dens, origin, s = gm.density_grid(pts, w, spacing=grid_spacing, min_spacing=0.5 * d)
            volumes.append(VolumeLayer("mist", dens, origin, (s, s, s), MIST, points=pts, weights=w,
                                       extinction=gm.extinction_cross_section(d_m)))
            box.append(pts[:, :2])
    xy = np.concatenate([np.asarray(b, float).reshape(-1, 2) for b in box])
    lo = np.array([*(xy.min(axis=0) - d), -0.5 * depth])
    hi = np.array([*(xy.max(axis=0) + d), 0.5 * depth])
    for v in volumes:
        b = v.bounds
        lo, hi = np.minimum(lo, b[0::2]), np.maximum(hi, b[1::2])
    fluid_lo, fluid_hi = lo.copy(), hi.copy()
    s_layer, s_bodies, ground = _structure(data, walls, "structure" in layers, depth, d, pos[water],
                                           structure_params, side_walls=camera is None and view == "eye")
    if s_layer is not None:
        meshes.insert(0, s_layer)
    if ground is None:
        ground = float(pos[:, 1].min() - d)
    for ext, _ in s_bodies:
        lo[:2], hi[:2] = np.minimum(lo[:2], ext.min(axis=0)), np.maximum(hi[:2], ext.max(axis=0))
    if s_layer is not None:
        z = np.abs(s_layer.points[:, 2]).max()
        lo[2], hi[2] = min(lo[2], -z), max(hi[2], z)
    if camera is None:
        pool = pool_outline(walls) if view in ("pool", "eye") else None
        camera = view_camera(view, data, s_bodies, ground, fluid_lo, fluid_hi, lo, hi, aspect=aspect,
                             pool=pool)
    cam = camera
    bg = _background(background, ground, d, lo, hi)
    return Scene(camera=cam, meshes=tuple(meshes), spheres=tuple(spheres), volumes=tuple(volumes),
                 lights=_lights(cam), background=bg, bounds=tuple(float(v) for v in np.ravel([lo, hi], "F")),
                 d=d, t=float(data.get("t", 0.0)), layers=layers, notes=tuple(notes))


#: the named views of :func:`view_camera`
VIEWS = ("jet", "all", "pool", "eye")
#: the eye view's camera height over the bank, as a share of the height of the falling water's
#: top (the water over the crest) above it: a person's eye, 1.6 m, by a weir 4.8 m high, this
#: scene's 0.6 m weir at a Froude scale of 1:8 (0.2 m); the lip of the weir is seen from below
EYE_HEIGHT = 1.0 / 3.0
#: the eye view stands this share of the fall (the falling water's top above the bank)
#: downstream of the pool's end (its sill), on the bank
EYE_BACK = 1.0
#: the eye view stands this share of the slab's depth to the +z side of the channel's middle
EYE_SIDE = 0.2
#: backgrounds of :func:`build_scene`
BACKGROUNDS = ("daylight", "checker")
#: the jet view frames the fluid faster than this fraction of the JET_PERCENTILE-th percentile
#: of the fluid speed (a high percentile: the nappe may be a few per cent of the water)
JET_SPEED_FRACTION = 0.25
JET_PERCENTILE = 99.0


def _structure(data, walls, draw: bool, depth: float, d: float, water_xy, params, side_walls: bool = False):
    """The structure layer (or None), its 2D bodies and the ground level (None: unknown)."""
    from .geometry import structure as gs

    wf = gs.load_walls(walls)
    if wf is not None:
        bodies = gs.wall_bodies(wf, float(data.get("t", 0.0)))
    elif draw:
        bodies = gs.particle_bodies(data["pos"], data["kind"], d)
    else:
        bodies = []
    ground = gs.ground_level(wf, bodies)
    if not draw or not bodies:
        return None, bodies, ground
    prm = params or gs.StructureParams()
    if side_walls and prm.side_walls is None:
        prm = replace(prm, side_walls=True)
    solids = gs.structure_solids(bodies, depth, d, ground_y=ground, water_xy=water_xy, params=prm)
    p, f, n = gs.structure_mesh(solids, crease=prm.crease)
    if not len(f):
        return None, bodies, ground
    return MeshLayer("structure", p, f, CONCRETE, n, prisms=tuple(solids)), bodies, ground


def pool_outline(walls) -> np.ndarray | None:
    """(P, 2) points of the plunge pool's walls (those of ``walls.json`` named ``pool ...``),
    or None when the walls name no pool."""
    from .geometry import structure as gs

    wf = gs.load_walls(walls)
    if wf is None:
        return None
    pts = [w.polygon for w in wf["walls"] if w.name.startswith("pool")]
    return np.concatenate(pts) if pts else None


#: the pool view reaches this fraction of the pool's length above its walls (the nappe coming down)
POOL_VIEW_RISE = 0.5


def view_camera(view: str, data, bodies, ground_y, fluid_lo, fluid_hi, lo, hi, *,
                aspect: float = 4.0 / 3.0, pool: np.ndarray | None = None) -> Camera:
    """The camera of a named view (:data:`VIEWS`), from the default direction of
    :func:`default_camera`.

    ``jet``: the falling water from where it speeds up to where it lands: the
    box of the fluid moving faster than ``JET_SPEED_FRACTION`` (1/4) of the
    ``JET_PERCENTILE``-th (99th) percentile of the fluid speed (the nappe and
    the water accelerating over the crest, not the slow water of the tank), with the structure inside
    that box's x-range, down to the ground; the whole fluid when fewer than
    ten particles are that fast (water at rest). ``all``: the fluid, the
    structure and the ground. ``pool``: where the water lands: the box of the
    plunge pool's walls (``pool``, from :func:`pool_outline`), up to
    ``POOL_VIEW_RISE`` (0.5) of its length above them, where the nappe comes
    down into it; the ``all`` view when the scene has no pool. ``eye``
    (:func:`eye_camera`): a person on the bank at the plunge pool's end
    (its sill; without a pool, half the fall beyond the falling water),
    ``EYE_BACK`` (0.45) of the fall farther downstream, at eye height
    (:func:`eye_height`: ``EYE_HEIGHT``, a third of the falling water's top
    above the bank, 1.6 m by a 4.8 m weir) and ``EYE_SIDE`` (0.2) of the
    span off the channel's middle, looking up the channel at the falling
    water (the fast fluid's box from the bank up, across the span) with the
    field of view that just holds it (:func:`fit_camera`); its structure
    has side walls instead of the back wall (:mod:`mistviz.geometry.structure`).
    """
    if view not in VIEWS:
        raise UserError(f"Unknown view {view!r}; choose from {', '.join(VIEWS)}.")
    lo, hi = np.array(lo, float), np.array(hi, float)
    if ground_y is not None:
        lo[1] = min(lo[1], ground_y)
    if view == "jet":
        fluid = data["kind"] == FLUID
        speed = np.hypot(*data["vel"][fluid].T) if fluid.any() else np.zeros(0)
        top = np.percentile(speed, JET_PERCENTILE) if len(speed) else 0.0
        fast = speed > JET_SPEED_FRACTION * top
        if np.count_nonzero(fast) >= 10 and top > 0:
            xy = data["pos"][fluid][fast]
            jlo, jhi = xy.min(axis=0) - data["d"], xy.max(axis=0) + data["d"]
            pts = [xy]
            for ext, _ in bodies:
                inx = (ext[:, 0] >= jlo[0]) & (ext[:, 0] <= jhi[0]) & (ext[:, 1] >= jlo[1] - 0.1 * (jhi[1] - jlo[1]))
                pts.append(ext[inx])
            xy = np.concatenate(pts)
            jlo, jhi = xy.min(axis=0) - data["d"], xy.max(axis=0) + data["d"]
            if ground_y is not None:
                jlo[1] = min(jlo[1], ground_y)
            lo = np.array([jlo[0], jlo[1], fluid_lo[2]])
            hi = np.array([jhi[0], jhi[1], fluid_hi[2]])
        else:
            lo = np.array([fluid_lo[0], min(fluid_lo[1], lo[1]), fluid_lo[2]])
            hi = np.array(fluid_hi)
    elif view == "eye":
        return eye_camera(data, bodies, ground_y, fluid_lo, fluid_hi, lo, aspect=aspect, pool=pool)
    elif view == "pool" and pool is not None and len(pool):
        plo, phi = pool.min(axis=0), pool.max(axis=0)
        top = phi[1] + POOL_VIEW_RISE * (phi[0] - plo[0])
        lo = np.array([plo[0] - data["d"], plo[1], fluid_lo[2]])
        hi = np.array([phi[0] + data["d"], top, fluid_hi[2]])
    return default_camera(lo, hi, aspect=aspect)


def _jet_box(data):
    """(lo, hi) 2D box of the fluid faster than ``JET_SPEED_FRACTION`` of the ``JET_PERCENTILE``-th
    percentile of its speed (the falling water), or None when fewer than ten particles are."""
    fluid = data["kind"] == FLUID
    speed = np.hypot(*data["vel"][fluid].T) if fluid.any() else np.zeros(0)
    top = np.percentile(speed, JET_PERCENTILE) if len(speed) else 0.0
    fast = speed > JET_SPEED_FRACTION * top
    if np.count_nonzero(fast) < 10 or not top > 0:
        return None
    xy = data["pos"][fluid][fast]
    return xy.min(axis=0) - data["d"], xy.max(axis=0) + data["d"]


def fit_camera(position, lo, hi, *, aspect: float, margin: float = 1.1, min_angle: float = 20.0,
               max_angle: float = 75.0) -> Camera:
    """A camera at ``position`` looking at the middle of the box ``lo..hi`` (3-vectors) with the
    smallest vertical field of view (``min_angle`` to ``max_angle`` deg) that holds the box's corners
    at ``aspect``, times ``margin``."""
    P = np.asarray(position, float)
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    c = 0.5 * (lo + hi)
    f = c - P
    f /= np.linalg.norm(f)
    r = np.cross(f, [0.0, 1.0, 0.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]) - P
    ahead = np.maximum(corners @ f, 1e-6)
    tv = np.max(np.abs(corners @ u) / ahead)
    th = np.max(np.abs(corners @ r) / ahead) / aspect
    angle = 2.0 * np.degrees(np.arctan(margin * max(tv, th)))
    return Camera(position=tuple(float(v) for v in P), focal_point=tuple(float(v) for v in c),
                  view_up=(0.0, 1.0, 0.0), view_angle=float(np.clip(angle, min_angle, max_angle)))


def fall_top(data, pool: np.ndarray | None = None) -> float:
    """The falling water's top (m): the highest water within 2 d of the plunge pool's back (the
    weir's face, where the nappe leaves the crest), else the top of the fast fluid
    (:func:`_jet_box`), else of all the fluid."""
    fluid = data["kind"] == FLUID
    pos, d = data["pos"][fluid], float(data["d"])
    if pool is not None and len(pool) and len(pos):
        x_face = float(np.min(pool[:, 0]))
        near = np.abs(pos[:, 0] - x_face) <= 2.0 * d
        if near.any():
            return float(pos[near, 1].max()) + 0.5 * d
    jb = _jet_box(data)
    if jb is not None:
        return float(jb[1][1])
    return float(pos[:, 1].max()) if len(pos) else float(data["pos"][:, 1].max())


def eye_height(data, ground_y, pool: np.ndarray | None = None) -> tuple[float, float]:
    """The bank's level and the eye view's camera height (m) above it: :data:`EYE_HEIGHT` of the
    falling water's top (:func:`fall_top`) above the bank: the plunge pool's rim (its walls' top,
    the sill's crest), else the ground (``ground_y``)."""
    if pool is not None and len(pool):
        bank = float(np.max(pool[:, 1]))
    else:
        bank = float(ground_y) if ground_y is not None else float(data["pos"][:, 1].min())
    return bank, EYE_HEIGHT * max(fall_top(data, pool) - bank, float(data["d"]))


def eye_camera(data, bodies, ground_y, fluid_lo, fluid_hi, lo, *, aspect: float,
               pool: np.ndarray | None = None) -> Camera:
    """The ``eye`` view: from the bank at the plunge pool's end, at eye height, up the channel at the
    falling water (:func:`view_camera`)."""
    d = float(data["d"])
    bank, h_eye = eye_height(data, ground_y, pool)
    top = fall_top(data, pool)
    fall = max(top - bank, d)
    jb = _jet_box(data)
    if jb is None:
        jlo, jhi = np.asarray(fluid_lo[:2], float), np.asarray(fluid_hi[:2], float)
    else:
        jlo, jhi = jb
    has_pool = pool is not None and len(pool)
    x_face = float(np.min(pool[:, 0])) if has_pool else float(jlo[0])
    x_end = float(np.max(pool[:, 0])) if has_pool else float(jhi[0]) + 0.5 * fall
    half = 0.5 * (float(fluid_hi[2]) - float(fluid_lo[2]))
    position = (x_end + EYE_BACK * fall, bank + h_eye, EYE_SIDE * 2.0 * half)
    # the fall: from the crest's lip down to the bank, from the face to where it lands
    box_lo = np.array([x_face - 3.0 * d, bank, -half])
    box_hi = np.array([max(min(float(jhi[0]), x_end - 0.1 * fall), x_face + 0.3 * fall), top + 3.0 * d, half])
    return fit_camera(position, box_lo, box_hi, aspect=aspect)


def _background(name: str, ground_y: float, d: float, lo, hi) -> Background:
    if name not in BACKGROUNDS:
        raise UserError(f"Unknown background {name!r}; choose from {', '.join(BACKGROUNDS)}.")
    if name == "checker":
        return stage_background(lo, hi, ground_y, d)
    return Background(ground_y=ground_y, **DAYLIGHT)


def load_camera(path) -> Camera:
    """A camera from a TOML file of numbers.

    Keys: ``position`` and ``focal_point`` ([x, y, z] in m, required),
    ``view_up`` ([x, y, z], default [0, 1, 0]) and ``view_angle`` (vertical
    field of view in degrees, 1 to 170, default 30). Anything else, a
    missing key or a bad value is a :class:`UserError` naming it.
    """
    import tomllib

    path = Path(path)
    if not path.is_file():
        raise UserError(f"Camera file '{path}' does not exist; check the path.")
    try:
        from sim.io import loads_toml

        raw = loads_toml(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise UserError(f"Camera file '{path}' is not valid TOML ({exc}); fix it.") from None
    keys = ("position", "focal_point", "view_up", "view_angle")
    unknown = [k for k in raw if k not in keys]
    if unknown:
        raise UserError(f"Camera file '{path}' has an unknown key '{unknown[0]}'; use {', '.join(keys)}.")

    def vec(name, default=None):
        if name not in raw:
            if default is None:
                raise UserError(f"Camera file '{path}' has no '{name}'; give it as [x, y, z] in metres.")
            return default
        v = raw[name]
        if (not isinstance(v, list) or len(v) != 3
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
                or not np.all(np.isfinite(v))):
            raise UserError(f"Camera file '{path}': '{name}' must be three finite numbers [x, y, z].")
        return tuple(float(x) for x in v)

    angle = raw.get("view_angle", 30.0)
    if not isinstance(angle, (int, float)) or isinstance(angle, bool) or not 1.0 <= float(angle) <= 170.0:
        raise UserError(f"Camera file '{path}': 'view_angle' must be a number of degrees from 1 to 170.")
    cam = Camera(position=vec("position"), focal_point=vec("focal_point"), view_up=vec("view_up", (0.0, 1.0, 0.0)),
                 view_angle=float(angle))
    from .backends.common import camera_frame

    try:
        camera_frame(cam)
    except UserError as exc:
        raise UserError(f"Camera file '{path}': {exc}") from None
    return cam


def _paper_look() -> SceneConfig:
    from .geometry.beads import BeadParams
    from .geometry.fragments import FragmentParams
    from .geometry.outline import OutlineParams

    return SceneConfig(layers=("structure", "slab", "beads", "mist"), mist_fraction=None,
                       outline_params=OutlineParams(method="coverage", smooth=0.0, simplify=0.02),
                       fragment_params=FragmentParams(rows=0, ragged=0.0), bead_params=BeadParams(rule="all"),
                       bead_rows=8, mist_rows=4, mist_delay=0.0)


#: the named looks, presets of :class:`SceneConfig` (:func:`look_config`):
#: ``default``: the water's surface reconstructed in 3D (the ``surface``
#: layer, :mod:`mistviz.geometry.surface`): a sheet that varies across the
#: span with the turbulent spread of its faces, drops where it has broken.
#: ``glassy``: the extruded slab, smoothed: the anisotropic outline
#: (:mod:`mistviz.geometry.outline`), beads only where the surface is
#: broken (:func:`mistviz.geometry.beads.broken_surface`), fragments in
#: pieces that differ across the span and a broken sheet end that varies
#: across it (:mod:`mistviz.geometry.fragments`).
#: ``paper``: the look of Gotoh et al. (2003): an outline that follows the
#: particles (isotropic 0.6 d kernel, no smoothing), every body extruded
#: over the whole depth, 8 rows of beads on every surface particle, the
#: mist of each isolated particle in 4 rows, copies of one cloud.
LOOKS = ("default", "paper", "glassy")


@functools.cache
def look_config(name: str) -> SceneConfig:
    """The :class:`SceneConfig` of the look ``name`` (:data:`LOOKS`)."""
    if name not in LOOKS:
        raise UserError(f"Unknown look {name!r}; choose from {', '.join(LOOKS)}.")
    if name == "paper":
        return _paper_look()
    if name == "glassy":
        return SceneConfig(layers=("structure", "slab", "beads", "mist"), mist_fraction=None)
    return SceneConfig()


def look(name: str) -> dict:
    """The fields other than ``layers`` in which the look ``name`` differs from the
    default :class:`SceneConfig`, as keyword arguments of :func:`build_scene`
    (the layers a look draws by default: ``look_config(name).layers``, so that
    ``build_scene(snap, layers=..., **look(name))`` picks its own layers)."""
    cfg, base = look_config(name), SceneConfig()
    return {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)
            if f.name != "layers" and getattr(cfg, f.name) != getattr(base, f.name)}


def scene_for_run(run_dir, frame="last", **kw) -> Scene:
    """The scene of one frame of a run folder.

    Parameters
    ----------
    run_dir : a run folder (``frame_NNNNN.npz`` files, see :mod:`sim.io`).
    frame : ``"last"`` or a frame index (negative counts from the end).
    **kw : passed to :func:`build_scene`; ``mist`` defaults to
        ``run_dir/mist.npz``, ``walls`` to ``run_dir/walls.json`` and
        ``nappe`` to ``run_dir/nappe.json`` when those files exist.
    """
    from sim.io import list_frames

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise UserError(f"Run folder '{run_dir}' does not exist; check the path.")
    frames = list_frames(run_dir)
    if not frames:
        raise UserError(f"Run folder '{run_dir}' holds no frames; run the simulation first.")
    if frame == "last":
        i = len(frames) - 1
    else:
        try:
            i = int(frame)
        except (TypeError, ValueError):
            raise UserError(f"Frame {frame!r} is not 'last' or a frame number.") from None
        if not -len(frames) <= i < len(frames):
            raise UserError(f"Frame {i} is out of range: the run has frames 0 to {len(frames) - 1}.")
        i %= len(frames)
    if "mist" not in kw:
        m = run_dir / "mist.npz"
        kw["mist"] = m if m.is_file() else None
    if "nappe" not in kw:
        from sim.io import NAPPE_FILE

        n = run_dir / NAPPE_FILE
        kw["nappe"] = n if n.is_file() else None
    if "walls" not in kw:
        from sim.io import WALLS_FILE

        w = run_dir / WALLS_FILE
        kw["walls"] = w if w.is_file() else None
    if "clouds" not in kw:
        cfg = kw.get("config") or SceneConfig()
        opts = {k: v for k, v in kw.items() if k in {f.name for f in dataclasses.fields(SceneConfig)}}
        cfg = cfg.replace(**opts) if opts else cfg
        kw["clouds"] = stream_clouds(frames, i, rows=cfg.mist_rows, delay=cfg.mist_delay, seed=cfg.seed)
    if kw.get("surface_params") is None and (kw.get("config") is None or kw["config"].surface_params is None):
        tu = run_turbulence(run_dir)
        if tu is not None:
            from .geometry.surface import SurfaceParams

            kw["surface_params"] = SurfaceParams(tu=tu)
    return build_scene(frames[i], **kw)


def run_turbulence(run_dir) -> float | None:
    """The turbulence intensity ``Tu`` of a run (its ``run.toml``), or None when the
    file or the value is missing or not a number from 0 to 1."""
    from sim.errors import UserError
    from sim.io import read_run_toml

    try:
        tu = read_run_toml(run_dir, missing_ok=True).get("Tu")
    except UserError:
        return None
    if isinstance(tu, (int, float)) and not isinstance(tu, bool) and 0.0 <= float(tu) <= 1.0:
        return float(tu)
    return None


#: the snapshot arrays :func:`_isolation` reads (the run's other fields are not decompressed)
_ISOLATION_FIELDS = ("t", "id", "kind", "label", "iso_age", "iso_pos", "vel")


@functools.lru_cache(maxsize=512)
def _isolation(path: str, mtime_ns: int):
    """(t, id, isolated, iso_age, iso_pos, pos, vel, water) of one snapshot file, cached
    per file version; ``water``: the places of its bulk and surface particles."""
    from sim.io import read_snapshot

    z = read_snapshot(path, fields=_ISOLATION_FIELDS)
    fl, lab = np.asarray(z["kind"]) == FLUID, np.asarray(z["label"])
    iso = fl & (lab == ISOLATED)
    n = len(z["id"])
    ip = np.asarray(z["iso_pos"], dtype=np.float64).reshape(n, 2) if "iso_pos" in z else np.full((n, 2), np.nan)
    pos = np.asarray(z["pos"], dtype=np.float64).reshape(n, 2)
    vel = np.asarray(z["vel"], dtype=np.float64).reshape(n, 2) if "vel" in z else np.zeros((n, 2))
    return (float(z["t"]), np.asarray(z["id"], dtype=np.int64), iso,
            np.asarray(z["iso_age"], dtype=np.float64), ip, pos, vel, pos[fl & ((lab == BULK) | (lab == SURFACE))])


def _frame_isolation(frame: Path):
    """:func:`_isolation` of one snapshot file, keyed by its path and modification time."""
    return _isolation(str(frame), frame.stat().st_mtime_ns)


def run_clouds(frames, i: int, *, gap: float | None = None, fade: float | None = None) -> dict | None:
    """The mist clouds of frame ``i`` of a run, kept through brief rejoins.

    :func:`mistviz.geometry.mist.cloud_tracks` over the run's snapshots
    (``frames``, paths in time order) around frame ``i``: those up to ``gap``
    after it, and before it as far back as a track reaches (half a second
    first, twice as far while a track runs back to the first frame read).
    Returns the ``clouds`` of :func:`build_scene` (``birth``: the isolation
    place at each cloud's last isolated sighting; ``pos``: the particle's place
    in frame ``i``, or, for one that has left the run (an outflow removes it),
    its place at that sighting, where its cloud fades), or None when the snapshots
    lack the isolation fields (``label``, ``iso_age``, ``t``).
    """
    from .geometry.mist import FADE_TIME, REJOIN_GAP, cloud_tracks

    gap = REJOIN_GAP if gap is None else float(gap)
    fade = FADE_TIME if fade is None else float(fade)
    frames = [Path(f) for f in frames]

    def info(j):
        return _frame_isolation(frames[j])

    try:
        t_i = info(i)[0]
        j1 = i
        while j1 + 1 < len(frames) and info(j1 + 1)[0] <= t_i + gap + 1e-9:
            j1 += 1
        back = 0.5
        while True:
            j0 = i
            while j0 > 0 and info(j0 - 1)[0] >= t_i - back - max(gap, fade):
                j0 -= 1
            rows = [info(j) for j in range(j0, j1 + 1)]
            cid, age, weight, last, reached = cloud_tracks(
                [r[0] for r in rows], [r[1] for r in rows], [r[2] for r in rows], [r[3] for r in rows],
                i - j0, gap=gap, fade=fade)
            if not reached or j0 == 0:
                break
            back *= 2.0
    except (KeyError, ValueError, OSError, UserError):
        return None
    birth = np.full((len(cid), 2), np.nan)
    where = np.full((len(cid), 2), np.nan)
    for j in np.unique(last):
        ids, ip, pos = rows[j][1], rows[j][4], rows[j][5]
        sel = last == j
        order = np.argsort(ids, kind="stable")
        at = order[np.clip(np.searchsorted(ids[order], cid[sel]), 0, len(ids) - 1)]
        birth[sel] = ip[at]
        where[sel] = pos[at]
    ids, pos = rows[i - j0][1], rows[i - j0][5]
    if len(ids) and len(cid):
        order = np.argsort(ids, kind="stable")
        at = order[np.clip(np.searchsorted(ids[order], cid), 0, len(ids) - 1)]
        here = ids[at] == cid
        where[here] = pos[at[here]]
    return {"id": cid, "age": age, "weight": weight, "birth": birth, "pos": where}


def stream_clouds(frames, i: int, *, rows: int, delay: float, seed: int = 0, gap: float | None = None,
                  fade: float | None = None) -> dict | None:
    """The mist clouds of frame ``i`` of a run across the span: row ``k`` holds the
    clouds of the run's event stream ``tau_k`` earlier
    (:func:`mistviz.geometry.mist.row_delays`; :mod:`mistviz.geometry.mist`, "Across
    the span").

    Row ``k`` takes :func:`run_clouds` of the frame whose time is nearest
    ``t_i - tau_k`` (none when that lies more than half a frame before the
    run's first frame), with the places of that frame's water for the side
    of each cloud. In a movie each row then runs as the run does, one frame
    behind another by a fixed number of frames, so no row blinks where
    :func:`run_clouds` does not. ``delay = 0``: :func:`run_clouds` of frame
    ``i`` in every row (no ``row`` key), as the paper.

    Returns the ``clouds`` of :func:`build_scene` with ``row`` (C,) and
    ``water`` (a (W, 2) array per row, None for a row without clouds), or None
    when the snapshots lack the isolation fields.
    """
    from .geometry.mist import row_delays

    if delay == 0:
        return run_clouds(frames, i, gap=gap, fade=fade)
    frames = [Path(f) for f in frames]

    def info(j):
        return _frame_isolation(frames[j])

    try:
        t_i = info(i)[0]
        t_first = info(0)[0]
        spacing = info(1)[0] - t_first if len(frames) > 1 else 0.0
    except (KeyError, ValueError, OSError):
        return None
    taus = row_delays(rows, delay, seed)
    out = {k: [] for k in ("id", "age", "weight", "birth", "pos", "row")}
    water = [None] * rows
    done: dict[int, dict | None] = {}
    for k, tau in enumerate(taus):
        target = t_i - tau
        j = i
        while j > 0 and info(j - 1)[0] >= target - 0.5 * (info(j)[0] - info(j - 1)[0]):
            j -= 1
        if target < t_first - 0.5 * spacing - 1e-9:
            continue                                   # before the run began: no mist there yet
        if j not in done:
            done[j] = run_clouds(frames, j, gap=gap, fade=fade)
        c = done[j]
        if c is None:
            return None
        for key in ("id", "age", "weight", "birth", "pos"):
            out[key].append(np.asarray(c[key]))
        out["row"].append(np.full(len(c["id"]), k, dtype=np.int64))
        water[k] = info(j)[7]
    if not out["id"]:
        return {"id": np.zeros(0, np.int64), "age": np.zeros(0), "weight": np.zeros(0),
                "birth": np.zeros((0, 2)), "pos": np.zeros((0, 2)), "row": np.zeros(0, np.int64),
                "water": water}
    res = {key: np.concatenate(v) for key, v in out.items()}
    res["water"] = water
    return res
