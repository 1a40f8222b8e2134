"""From one particle snapshot to a backend-neutral :class:`mistviz.scenegraph.Scene`.

Layers (:data:`mistviz.scenegraph.LAYERS`), each made by its builder of
:data:`LAYER_BUILDERS` (``structure_layer``, ``surface_layer``, ...) from the
snapshot's :class:`LayerInputs`, and computed only when asked for:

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

The camera and the lights are :mod:`mistviz.camera`'s (:func:`mistviz.camera.view_camera`). The ``daylight``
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

from .camera import VIEWS
from .scenegraph import (CONCRETE, DAYLIGHT, LAYERS, MIST, WATER, WHITEWATER, Background, Camera, MeshLayer, Scene,
                    SphereLayer, VolumeLayer)


def _load(snap, d=None) -> dict[str, Any]:
    from .io import complete_snapshot, load_particles

    if isinstance(snap, (str, Path)):
        return load_particles(snap, d=d)
    if isinstance(snap, dict):
        return complete_snapshot(snap, d=d)
    raise UserError("The snapshot must be a file path or a dict of particle arrays.")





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
    layers : names from :data:`mistviz.scenegraph.LAYERS` (default: structure,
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


#: backgrounds of :func:`build_scene`
BACKGROUNDS = ("daylight", "checker")


class LayerInputs:
    """What the layer builders of one snapshot share, each part computed on first use.

    The snapshot's arrays and masks, the scene's :class:`SceneConfig`, the files given beside it
    (mist, walls, the run's nappe model, the clouds) and the parts that several layers use: the
    2D water bodies and their fragments (``outline``, ``slab``, ``beads``), the water laid out
    across the span with its void fraction and the nappe model's sheet (``surface``,
    ``whitewater``, and ``mist``, which leaves out the clouds off a sheet that is drawn). A part
    no asked-for layer touches is never computed. Builders record where their data came from
    with :meth:`note`.
    """

    def __init__(self, data, cfg: "SceneConfig", *, mist=None, walls=None, clouds=None, nappe=None):
        from .geometry import structure as gs

        self.data, self.cfg = data, cfg
        self.layers = cfg.layers
        self.mist, self.clouds, self.nappe_given = mist, clouds, nappe
        self.walls = gs.load_walls(walls)
        self.d = float(data["d"])
        self.depth = cfg.depth_factor * self.d
        self.pos, self.kind, self.label = data["pos"], data["kind"], data["label"]
        self.fluid = self.kind == FLUID
        self.water = self.fluid & ((self.label == BULK) | (self.label == SURFACE))
        self.surface = self.fluid & (self.label == SURFACE)
        self.iso = self.fluid & (self.label == ISOLATED)
        self.notes: list[tuple[str, str]] = []

    def note(self, layer: str, text: str) -> None:
        """Say where ``layer``'s data came from (``Scene.notes``)."""
        self.notes.append((layer, text))

    def computed(self, part: str) -> bool:
        """Whether the shared part ``part`` (a property of this class) has been computed."""
        return part in self.__dict__

    @functools.cached_property
    def pool(self) -> np.ndarray | None:
        """The plunge pool's wall points (:func:`mistviz.geometry.structure.pool_outline`)."""
        from .geometry.structure import pool_outline

        return pool_outline(self.walls)

    @functools.cached_property
    def nappe(self) -> dict | None:
        """The run's nappe model, read where the surface or the white water is drawn."""
        if self.nappe_given is None or not ("whitewater" in self.layers or "surface" in self.layers):
            return None
        from sim.io import read_nappe_json

        return self.nappe_given if isinstance(self.nappe_given, dict) else read_nappe_json(self.nappe_given)

    @functools.cached_property
    def fragment_params(self):
        from .geometry.fragments import FragmentParams

        return self.cfg.fragment_params or FragmentParams()

    @functools.cached_property
    def bead_params(self):
        from .geometry.beads import BeadParams

        return self.cfg.bead_params or BeadParams()

    @functools.cached_property
    def pieces(self) -> dict:
        """The 2D water bodies, whole and in fragments, and each fragment's members, pieces across
        the span, their transforms and centres (:mod:`mistviz.geometry.fragments`)."""
        from .geometry.fragments import inside, piece_spans, piece_transforms, split_fragments
        from .geometry.outline import body_area, fluid_outline

        fprm, bprm, d, pos, water = self.fragment_params, self.bead_params, self.d, self.pos, self.water
        bodies = []
        if "outline" in self.layers or "slab" in self.layers or fprm.rows > 0 or bprm.rule == "broken":
            bodies = fluid_outline(pos[water], d, self.cfg.outline_params)
        whole, frags = split_fragments(bodies, d, fprm)
        out = {"bodies": bodies, "whole": whole, "frags": frags, "members": [], "spans": [], "trans": [],
               "centres": [], "in_frag": np.zeros(len(pos), dtype=bool)}
        w_idx = np.flatnonzero(water)
        for b in frags:
            m = w_idx[inside(b, pos[water])]
            key = int(self.data["id"][m].min()) if len(m) else int(round(b[0][:, 0].mean() / d))
            out["members"].append(m)
            out["in_frag"][m] = True
            out["spans"].append(piece_spans(key, body_area(b), d, self.depth, fprm, self.cfg.seed))
            out["trans"].append(piece_transforms(key, fprm, self.cfg.seed))
            out["centres"].append(b[0].mean(axis=0))
        return out

    @functools.cached_property
    def broken(self) -> np.ndarray:
        """The surface particles where the surface is broken (:func:`mistviz.geometry.beads.broken_surface`)."""
        from .geometry.beads import broken_surface

        pc, pos, kind = self.pieces, self.pos, self.kind
        broken = np.zeros(len(pos), dtype=bool)
        if self.surface.any():
            s_idx = np.flatnonzero(self.surface)
            broken[s_idx] = broken_surface(pos[s_idx], pc["bodies"], pc["in_frag"][s_idx], self.d,
                                           replace(self.bead_params, rule="broken"), isolated_pos=pos[self.iso],
                                           wall_pos=pos[kind != FLUID])
        return broken

    @functools.cached_property
    def surface_params(self):
        from .geometry import surface as gsurf

        return self.cfg.surface_params or gsurf.SurfaceParams()

    @functools.cached_property
    def sheet(self) -> tuple[Any, Any]:
        """``(sheet_params, sheet_extent)`` of the nappe model's intact jet
        (:func:`mistviz.geometry.sheet.sheet_extent`); the extent None where there is no nappe
        model or the sheet is off."""
        from .geometry import sheet as gsheet
        from .geometry import structure as gs

        prm = self.cfg.sheet_params or gsheet.SheetParams()
        if self.nappe is None or not prm.enabled:
            return prm, None
        return prm, gsheet.sheet_extent(self.nappe, self.d, gs.ground_level(self.walls, []), prm)

    @functools.cached_property
    def nappe_extent(self):
        """The nappe model's extent whether or not its sheet is drawn: where the jet lands, for
        the white water's profiles."""
        prm, ext = self.sheet
        if ext is not None or self.nappe is None:
            return ext
        from .geometry import sheet as gsheet
        from .geometry import structure as gs

        return gsheet.sheet_extent(self.nappe, self.d, gs.ground_level(self.walls, []), prm)

    @functools.cached_property
    def spanned(self) -> dict:
        """The water laid out across the span (:func:`mistviz.geometry.surface.span_particles`),
        without the intact jet's particles where the model's sheet is drawn, and, with the
        ``whitewater`` layer, each 3D particle's void fraction."""
        from .geometry import surface as gsurf

        sprm, d, water = self.surface_params, self.d, self.water
        wpos, wvel, wid = self.pos[water], self.data["vel"][water], self.data["id"][water]
        w_label = self.label[water]
        c_imp = None
        if "whitewater" in self.layers:
            from .geometry import whitewater as gww

            # the air taken in where the jet plunges into the pool, from all the water's flow
            # (the jet's particles, left to the sheet below, included)
            c_imp = gww.impact_void_fraction(wpos, wvel, d, self.pool)
        shprm, ext = self.sheet
        if ext is not None:
            from .geometry import sheet as gsheet

            # the intact jet from the nappe model, down to its breakup length or its foot
            # (mistviz.geometry.sheet); its particles are left to the sheet
            keep = ~gsheet.jet_mask(wpos, self.nappe, d, ext, shprm)
            # a small piece against the intact jet (within the surface kernel's reach, ``join``)
            # is the jet's own water come loose at the resolution, as its mist clouds are: left
            # to the sheet too, not drawn as a row of drops beside it
            kpos = wpos[keep]
            kpc = gsurf.pieces(kpos, d)
            if len(kpc):
                small = (np.bincount(kpc)[kpc] < sprm.max_fragment) & (kpc != 0)
                off = gsurf.near_pieces(kpos, kpc, small, wpos[~keep], sprm.join * d)
                keep[np.flatnonzero(keep)[off]] = False
            wpos, wvel, wid, w_label = wpos[keep], wvel[keep], wid[keep], w_label[keep]
            c_imp = None if c_imp is None else c_imp[keep]
        out = {"wpos": wpos, "wvel": wvel, "c3": None}
        if "whitewater" in self.layers:
            from .geometry import whitewater as gww

            if self.nappe is not None:
                # the jet's profiles end where it lands in the pool; the pool's air is the impact's
                foot = self.nappe_extent
                c = gww.nappe_void_fraction(wpos, self.nappe, d, s_end=None if foot is None else foot.s_foot)
                self.note("whitewater", "void fraction from nappe.json")
            else:
                c = gww.void_fraction(wvel, w_label == SURFACE, gsurf.fragment_mask(wpos, d, sprm), d,
                                      sprm.turbulence())
                self.note("whitewater", "void fraction estimated: no nappe.json")
            if np.any(c_imp > 0):
                c = np.maximum(c, c_imp)
                self.note("whitewater", f"the plunge point's air on {int(np.count_nonzero(c_imp > 1e-3))} "
                                        f"pool particles")
            out["P"], out["c3"] = gsurf.span_particles(wpos, wvel, wid, d, self.depth, sprm, self.cfg.seed, values=c)
        else:
            out["P"] = gsurf.span_particles(wpos, wvel, wid, d, self.depth, sprm, self.cfg.seed)
        return out

    @functools.cached_property
    def structure(self) -> tuple[MeshLayer | None, list, float | None]:
        """The structure layer (None where it is not drawn or has nothing), its 2D bodies and the
        ground level (None: unknown)."""
        from .geometry import structure as gs

        draw, d, cfg = "structure" in self.layers, self.d, self.cfg
        if self.walls is not None:
            bodies = gs.wall_bodies(self.walls, float(self.data.get("t", 0.0)))
        elif draw:
            bodies = gs.particle_bodies(self.pos, self.kind, d)
        else:
            bodies = []
        ground = gs.ground_level(self.walls, bodies)
        if not draw or not bodies:
            return None, bodies, ground
        prm = cfg.structure_params or gs.StructureParams()
        if cfg.camera is None and cfg.view == "eye" and prm.side_walls is None:
            prm = replace(prm, side_walls=True)
        solids = gs.structure_solids(bodies, self.depth, d, ground_y=ground, water_xy=self.pos[self.water],
                                     params=prm)
        p, f, n = gs.structure_mesh(solids, crease=prm.crease)
        if not len(f):
            return None, bodies, ground
        return MeshLayer("structure", p, f, CONCRETE, n, prisms=tuple(solids)), bodies, ground


def structure_layer(li: LayerInputs) -> tuple:
    """The solid walls and the apron (module docstring, ``structure``)."""
    layer = li.structure[0]
    return () if layer is None else (layer,)


def outline_layer(li: LayerInputs) -> tuple:
    """The outline polygons, flat at z = 0 (module docstring, ``outline``)."""
    from .geometry.slab import outline_mesh

    bodies = li.pieces["bodies"]
    if not bodies:
        return ()
    p, f, n = outline_mesh(bodies)
    return (MeshLayer("outline", p, f, WATER, n),)


def slab_layer(li: LayerInputs) -> tuple:
    """Every body extruded across the span, fragments in pieces (module docstring, ``slab``)."""
    from .geometry.fragments import ragged_offsets, rotate_normals, transform_piece
    from .geometry.slab import extrude_body, extrude_body_ragged, extrude_body_tapered, merge_meshes

    pc, fprm, d, depth, seed = li.pieces, li.fragment_params, li.d, li.depth, li.cfg.seed
    if not pc["bodies"]:
        return ()
    parts = []
    rag = li.broken & ~pc["in_frag"] if fprm.ragged > 0 else None
    for i, (ext, holes) in enumerate(pc["whole"]):
        off = (ragged_offsets((ext, holes), li.pos[rag], li.data["id"][rag], d, depth, fprm, seed)
               if rag is not None and rag.any() else None)
        try:
            if off is not None:
                try:
                    parts.append(extrude_body_ragged(ext, holes, depth, off))
                    continue
                except ValueError:
                    pass      # a moved cap VTK cannot triangulate: the plain extrusion
            parts.append(extrude_body(ext, holes, depth))
        except ValueError as exc:
            warnings.warn(f"water body {i} left out of the slab: {exc}", RuntimeWarning, stacklevel=3)
    for (ext, holes), sp, tr, c in zip(pc["frags"], pc["spans"], pc["trans"], pc["centres"]):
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
    return (MeshLayer("slab", p, f, WATER, n),) if len(f) else ()


def surface_layer(li: LayerInputs) -> tuple:
    """The water's surface reconstructed in 3D, the intact jet the model's sheet (module
    docstring, ``surface``)."""
    from .geometry import surface as gsurf

    if not li.water.any():
        return ()
    shprm, ext = li.sheet
    if ext is not None:
        li.note("surface", ext.note())
    else:
        li.note("surface", "particles only: no nappe.json" if li.nappe is None else "particles only: the sheet is off")
    sp = li.spanned
    sprm, d, seed = li.surface_params, li.d, li.cfg.seed
    p, f, n = gsurf.reconstruct(sp["P"], d, sprm)
    p, n = gsurf.churn_surface(p, f, n, sp["wpos"], sp["wvel"], d, sprm, seed)
    if ext is not None:
        from .geometry import sheet as gsheet

        qp, qf, qn = gsheet.sheet_mesh(li.nappe, d, li.depth, ext, shprm, sprm, seed)
        p, f, n = np.concatenate([p, qp]), np.concatenate([f, qf + len(p)]), np.concatenate([n, qn])
    return (MeshLayer("surface", p, f, WATER, n),) if len(f) else ()


def whitewater_layer(li: LayerInputs) -> tuple:
    """The aerated water as a scattering medium (module docstring, ``whitewater``)."""
    from .geometry import whitewater as gww
    from .geometry.mist import density_grid

    if not li.water.any():
        return ()
    sp, d = li.spanned, li.d
    wp, wb = gww.whitewater_points(sp["P"], sp["c3"], d)
    shprm, ext = li.sheet
    if ext is not None:
        from .geometry import sheet as gsheet

        qp, qb = gsheet.sheet_whitewater(li.nappe, d, li.depth, ext, shprm, li.surface_params, li.cfg.seed)
        wp, wb = np.concatenate([wp, qp]), np.concatenate([wb, qb])
    if not len(wp):
        return ()
    dens, origin, s = density_grid(wp, wb, spacing=li.cfg.grid_spacing, min_spacing=0.5 * d,
                                   sigma=None if gww.KERNEL is None else gww.KERNEL * d)
    return (VolumeLayer("whitewater", dens, origin, (s, s, s), WHITEWATER, points=wp, weights=wb,
                        extinction=gww.extinction_cross_section()),)


def beads_layer(li: LayerInputs) -> tuple:
    """Spheres on the broken surface particles (module docstring, ``beads``)."""
    from .geometry.beads import bead_centers
    from .geometry.fragments import transform_piece

    if not li.surface.any():
        return ()
    pc, cfg, d, depth = li.pieces, li.cfg, li.d, li.depth
    ids = li.data["id"]
    sel = li.surface if li.bead_params.rule == "all" else li.broken
    main = sel & ~pc["in_frag"]
    c = [bead_centers(li.pos[main], ids[main], d, depth, rows=cfg.bead_rows, seed=cfg.seed)]
    for m, sp, tr, cen in zip(pc["members"], pc["spans"], pc["trans"], pc["centres"]):
        s_idx = m[sel[m]]
        for k, ((zc, L), t) in enumerate(zip(sp, tr)):
            nb = max(1, int(round(cfg.bead_rows * L / depth)))
            cc = bead_centers(li.pos[s_idx], ids[s_idx].astype(np.int64) * 64 + k, d, L, rows=nb,
                              seed=cfg.seed) + np.array([0.0, 0.0, zc])
            cc[:, :2] = transform_piece(cc[:, :2], cen, t, d)
            c.append(cc)
    c = np.concatenate(c)
    return (SphereLayer("beads", c, 0.5 * d, WATER),) if len(c) else ()


def _cloud_inputs(li: LayerInputs) -> dict:
    """The mist's clouds: positions, ids, ages, weights, birth places, rows and the rows' water."""
    clouds, pos, iso = li.clouds, li.pos, li.iso
    if clouds is None:
        return {"pos": pos[iso], "id": li.data["id"][iso], "age": li.data["iso_age"][iso], "w": None,
                "birth": li.data["iso_pos"][iso] if "iso_pos" in li.data else None, "row": None, "water": None}
    c_pos = np.asarray(clouds["pos"], dtype=np.float64).reshape(-1, 2)
    ok = np.isfinite(c_pos).all(axis=1)
    has_rows = clouds.get("row") is not None
    return {"pos": c_pos[ok], "id": np.asarray(clouds["id"], dtype=np.int64).reshape(-1)[ok],
            "age": np.asarray(clouds["age"], dtype=np.float64).reshape(-1)[ok],
            "w": np.asarray(clouds["weight"], dtype=np.float64).reshape(-1)[ok],
            "birth": np.asarray(clouds["birth"], dtype=np.float64).reshape(-1, 2)[ok],
            "row": np.asarray(clouds["row"], dtype=np.int64).reshape(-1)[ok] if has_rows else None,
            "water": clouds.get("water") if has_rows else None}


def _keep_clouds(c: dict, keep: np.ndarray) -> None:
    for k in ("pos", "id", "age", "w", "birth", "row"):
        if c[k] is not None:
            c[k] = c[k][keep]


def mist_layer(li: LayerInputs) -> tuple:
    """The SPS clouds of the isolated particles (module docstring, ``mist``)."""
    cfg, d, water_pos = li.cfg, li.d, li.pos[li.water]
    c = _cloud_inputs(li)
    # the sheet is known only where the surface or the white water draws it
    ext = li.sheet[1] if li.computed("sheet") else None
    if ext is not None and len(c["pos"]):
        from .geometry import sheet as gsheet

        # the clouds of particles isolated off the intact jet, or off the water flowing over the
        # crest into it, are the resolution's breakup, not the water's: the model's spray is the
        # sheet's white water (mistviz.geometry.sheet)
        b = c["birth"]
        where = c["pos"] if b is None else np.where(np.isfinite(b).all(axis=1)[:, None], b, c["pos"])
        on_jet = gsheet.jet_mask(where, li.nappe, d, ext, li.sheet[0]) | gsheet.approach_mask(where, li.nappe)
        if on_jet.any():
            li.note("mist", f"{int(on_jet.sum())} of {len(c['pos'])} clouds, isolated off the intact jet, left out")
            _keep_clouds(c, ~on_jet)
    if not len(c["pos"]):
        return ()
    from .geometry import mist as gm

    # mist is droplets in air: a cloud whose particle is now inside the water (gone under the
    # pool's surface at the plunge point, back in a body of water) is not drawn; each row
    # against the water of its own moment (stream_clouds)
    pool_x = None if li.pool is None else (float(li.pool[:, 0].min()), float(li.pool[:, 0].max()))

    def row_water(k):
        return water_pos if c["water"] is None or c["water"][k] is None else c["water"][k]

    wet = np.zeros(len(c["pos"]), dtype=bool)
    if c["row"] is None:
        wet = gm.under_water(c["pos"], water_pos, d, pool_x)
    else:
        for k in np.unique(c["row"]):
            g = np.flatnonzero(c["row"] == k)
            wet[g] = gm.under_water(c["pos"][g], row_water(k), d, pool_x)
    if wet.any():
        li.note("mist", f"{int(wet.sum())} of {len(c['pos'])} clouds, under the water, left out")
        _keep_clouds(c, ~wet)
    if not len(c["pos"]):
        return ()
    if li.mist is None and not cfg.mist_fallback:
        warnings.warn("No mist file given: the mist layer is left out; write one with 'falling-water mist "
                      "--out RUN --from-run RUN' (or ask for the Gaussian fallback, --mist-fallback).",
                      UserWarning, stacklevel=3)
        return ()
    # one group of clouds per row of its own moment (stream_clouds), else one for all rows
    if c["row"] is None:
        groups = [(np.arange(len(c["pos"])), None, water_pos)]
    else:
        if np.any((c["row"] < 0) | (c["row"] >= cfg.mist_rows)):
            raise UserError(f"The clouds name rows outside 0 to {cfg.mist_rows - 1}; build them with the "
                            f"scene's mist_rows.")
        groups = [(np.flatnonzero(c["row"] == k), k, row_water(k)) for k in np.unique(c["row"])]

    def sub(key, g):
        return None if c[key] is None else c[key][g]

    parts = []
    common = dict(depth=li.depth, rows=cfg.mist_rows, seed=cfg.seed, points_per_cloud=cfg.mist_points)
    if li.mist is None:
        warnings.warn("No mist file given: the mist of the isolated particles is the Gaussian "
                      "fallback (mistviz.geometry.mist); give mist.npz for the SPS clouds.",
                      UserWarning, stacklevel=3)
        for g, k, _ in groups:
            parts.append(gm.fallback_clouds(c["pos"][g], c["age"][g], c["id"][g], d=d, cloud_weight=sub("w", g),
                                            row=None if k is None else np.full(len(g), k), **common))
        d_m = gm.FALLBACK_D_M
    else:
        md = gm.load_mist(li.mist)
        vx = li.data["vel"][li.water, 0].sum() if li.water.any() else 0.0
        for g, k, wp in groups:
            parts.append(gm.place_clouds(c["pos"][g], c["age"][g], c["id"][g], md, flow_sign=1.0 if vx >= 0 else -1.0,
                                         water_pos=wp, extent=(d, d), birth_pos=sub("birth", g),
                                         cloud_weight=sub("w", g), row=None if k is None else np.full(len(g), k),
                                         **common)[:2])
        d_m = md["d_m"]
    pts = np.concatenate([p for p, _ in parts])
    w = np.concatenate([x for _, x in parts])
    if cfg.mist_fraction is not None:
        # each row's cloud holds the droplets of one particle's volume d^3; the isolated
        # particle stands for the water of d^2 x depth: its mist, over all rows, a
        # mist_fraction of that, whatever the number of rows
        w = w * (cfg.mist_fraction * cfg.depth_factor / cfg.mist_rows)
    if not len(pts):
        return ()
    dens, origin, s = gm.density_grid(pts, w, spacing=cfg.grid_spacing, min_spacing=0.5 * d)
    return (VolumeLayer("mist", dens, origin, (s, s, s), MIST, points=pts, weights=w,
                        extinction=gm.extinction_cross_section(d_m)),)


#: the builder of each layer of :data:`mistviz.scenegraph.LAYERS`, in the order they are built: a
#: function of the :class:`LayerInputs` that returns the layer's MeshLayer, SphereLayer or
#: VolumeLayer (none where it has nothing to draw)
LAYER_BUILDERS = {"structure": structure_layer, "outline": outline_layer, "slab": slab_layer,
                  "surface": surface_layer, "whitewater": whitewater_layer, "beads": beads_layer,
                  "mist": mist_layer}
assert tuple(LAYER_BUILDERS) == LAYERS


def build_scene(snap, config: SceneConfig | None = None, *, mist=None, walls=None, d: float | None = None,
                clouds: dict | None = None, nappe=None, **options) -> Scene:
    """Build the scene of one snapshot (layers and defaults in the module docstring).

    Each layer asked for is made by its builder of :data:`LAYER_BUILDERS` from the
    snapshot's :class:`LayerInputs`; then the scene's box, the camera and the background.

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
    :class:`mistviz.scenegraph.Scene`, lengths in metres, density in droplets/m^3.
    """
    cfg = (config or SceneConfig()).replace(**options) if options else (config or SceneConfig())
    li = LayerInputs(_load(snap, d=d), cfg, mist=mist, walls=walls, clouds=clouds, nappe=nappe)
    meshes, spheres, volumes = [], [], []
    for name in cfg.layers:
        for layer in LAYER_BUILDERS[name](li):
            {MeshLayer: meshes, SphereLayer: spheres, VolumeLayer: volumes}[type(layer)].append(layer)
    return _stage(li, meshes, spheres, volumes)


def _stage(li: LayerInputs, meshes, spheres, volumes) -> Scene:
    """The scene of the layers: its box (the water, its bodies, the volumes and the structure),
    the camera of the view and the background."""
    from .camera import scene_lights, view_camera

    cfg, d, data, pos = li.cfg, li.d, li.data, li.pos
    box = [pos[li.fluid] if li.fluid.any() else pos]
    if li.computed("pieces"):
        box += [ext for ext, _ in li.pieces["bodies"]]
    box += [v.points[:, :2] for v in volumes if v.name == "mist"]
    xy = np.concatenate([np.asarray(b, float).reshape(-1, 2) for b in box])
    lo = np.array([*(xy.min(axis=0) - d), -0.5 * li.depth])
    hi = np.array([*(xy.max(axis=0) + d), 0.5 * li.depth])
    for v in volumes:
        b = v.bounds
        lo, hi = np.minimum(lo, b[0::2]), np.maximum(hi, b[1::2])
    fluid_lo, fluid_hi = lo.copy(), hi.copy()
    s_layer, s_bodies, ground = li.structure
    if ground is None:
        ground = float(pos[:, 1].min() - d)
    for ext, _ in s_bodies:
        lo[:2], hi[:2] = np.minimum(lo[:2], ext.min(axis=0)), np.maximum(hi[:2], ext.max(axis=0))
    if s_layer is not None:
        z = np.abs(s_layer.points[:, 2]).max()
        lo[2], hi[2] = min(lo[2], -z), max(hi[2], z)
    cam = cfg.camera
    if cam is None:
        cam = view_camera(cfg.view, data, s_bodies, ground, fluid_lo, fluid_hi, lo, hi, aspect=cfg.aspect,
                          pool=li.pool if cfg.view in ("pool", "eye") else None)
    return Scene(camera=cam, meshes=tuple(meshes), spheres=tuple(spheres), volumes=tuple(volumes),
                 lights=scene_lights(cam), background=_background(cfg.background, ground, d, lo, hi),
                 bounds=tuple(float(v) for v in np.ravel([lo, hi], "F")),
                 d=d, t=float(data.get("t", 0.0)), layers=cfg.layers, notes=tuple(li.notes))


def _background(name: str, ground_y: float, d: float, lo, hi) -> Background:
    if name not in BACKGROUNDS:
        raise UserError(f"Unknown background {name!r}; choose from {', '.join(BACKGROUNDS)}.")
    if name == "checker":
        return stage_background(lo, hi, ground_y, d)
    return Background(ground_y=ground_y, **DAYLIGHT)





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
    from sim.io import MIST_FILE, NAPPE_FILE, WALLS_FILE, RunFolder

    run = RunFolder(run_dir)
    frames = run.require_frames()
    i = run.index(frame)
    for key, name in (("mist", MIST_FILE), ("nappe", NAPPE_FILE), ("walls", WALLS_FILE)):
        if key not in kw:
            kw[key] = run.file(name)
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
