"""The solid structure: the case's walls as concrete bodies across the slab.

Where the walls come from
-------------------------
1. The run folder's ``walls.json`` (:func:`sim.io.read_walls`): each wall's
   solid polygon as the case drew it, moved to the snapshot's time (a piston
   rises at its ``velocity``; a rising wall is drawn down to the ground,
   :func:`wall_bodies`).
2. Without that file (a VTU or CSV of another solver, or a run of an older
   version): the wall and dummy particles (kind 1 and 2) themselves. Their
   coverage outline (:func:`mistviz.geometry.outline.fluid_outline` applied
   to them) lies half a particle diameter outside the outermost centres,
   which is where the wall's face is: the same rule that puts the water's
   edge ``d/2`` outside its particles puts the two faces together.

Extrusion
---------
:func:`structure_solids` gives the structure as extruded polygons (for
ray tracers that draw them as exact prisms), :func:`structure_mesh` as one
triangle mesh. Every polygon is extruded over ``|z| <= depth/2 + margin * depth``: the
structure is wider than the water slab on both sides, so the water runs in a
channel instead of floating. Sides are flat with sharp corners where the
outline turns by more than ``crease`` degrees (30 by default: the chords of
the crest curve turn by a few degrees and stay smooth, the corners of a wall
stay square).

Back wall
---------
The channel is closed behind the water by a wall whose outline is the convex
hull of the structure's polygons (the wing wall of a weir slopes from the
tank's wall down to the crest; a tank's is its rectangle), from the back of
the structure to half a particle diameter behind the water slab
(``back_wall``): the water of a tank is seen against concrete, as
in a flume with a glass front, not as a glass box in the landscape. The
front side stays open.

Apron
-----
With a ground level (``ground_y``: the outflow level of ``walls.json``, or
the structure's lowest point), a concrete slab ``apron_thickness`` thick is
laid with its top ``apron_rise`` above the ground, from under the structure
to beyond the farthest water, ``apron_width`` times the slab depth across
(wider than the structure): the water lands on concrete, the grass lies
around it.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.state import DUMMY, WALL


@dataclass(frozen=True, kw_only=True)
class StructureParams:
    """Parameters of the structure layer.

    Attributes
    ----------
    margin : how far the structure reaches beyond the water slab on each side,
        as a fraction of the slab depth (default 0.2).
    crease : sides turning by more than this (deg) get a sharp edge (30).
    apron : lay a concrete apron at the ground level (default true).
    apron_width : width of the apron across the slab, in slab depths (2.2).
    apron_rise : height of the apron's top above the ground (d), 0.5.
    apron_thickness : thickness of the apron (d), 3.
    apron_overhang : how far the apron reaches beyond the structure and the
        water along x, as a fraction of their extent (0.15).
    back_wall : close the channel behind the water (default true).
    """

    margin: float = 0.2
    crease: float = 30.0
    apron: bool = True
    apron_width: float = 2.2
    apron_rise: float = 0.5
    apron_thickness: float = 3.0
    apron_overhang: float = 0.15
    back_wall: bool = True

    def __post_init__(self):
        if self.margin < 0 or self.apron_width <= 0 or self.apron_thickness <= 0 or self.apron_overhang < 0:
            raise ValueError("StructureParams margin and apron_overhang must be >= 0, apron_width and "
                             "apron_thickness positive")


def load_walls(walls) -> dict | None:
    """``walls.json`` as read by :func:`sim.io.read_walls`, from a path, a run
    folder or the dict itself; None stays None."""
    from sim.io import read_walls

    if walls is None or isinstance(walls, dict):
        return walls
    return read_walls(Path(walls))


def wall_bodies(walls: dict, t: float = 0.0) -> list:
    """The walls' polygons at time ``t`` as bodies ``(exterior, [])`` (counter-clockwise).

    A wall that rises (a piston, ``velocity`` with an upward part) is drawn
    from its face down to the ground (``ground_y``) when the ground lies
    below it: the room it rises from is part of the structure, not a hollow
    open to the viewer under the tank.
    """
    ground = walls.get("ground_y")
    bodies = []
    for w in walls["walls"]:
        poly = np.array(w.at(t).polygon, dtype=np.float64)
        if ground is not None and w.velocity[1] > 0:
            low = poly[:, 1] <= poly[:, 1].min() + 1e-12
            poly[low, 1] = np.minimum(poly[low, 1], float(ground))
        bodies.append((poly, []))
    return bodies


def particle_bodies(pos: np.ndarray, kind: np.ndarray, d: float) -> list:
    """The coverage outline of the wall and dummy particles as bodies (see module docstring)."""
    from .outline import OutlineParams, fluid_outline

    solid = (kind == WALL) | (kind == DUMMY)
    if np.count_nonzero(solid) < 2:
        return []
    return fluid_outline(pos[solid], d, OutlineParams(simplify=0.05))


def ground_level(walls: dict | None, bodies: list) -> float | None:
    """The ground's height: ``ground_y`` of the walls file, else the structure's lowest point."""
    if walls is not None and walls.get("ground_y") is not None:
        return float(walls["ground_y"])
    if not bodies:
        return None
    return float(min(ext[:, 1].min() for ext, _ in bodies))


def apron_body(bodies: list, water_xy: np.ndarray | None, ground_y: float, d: float,
               params: StructureParams) -> tuple[np.ndarray, list]:
    """The apron's rectangle (see module docstring) as a body."""
    xs = [ext[:, 0] for ext, _ in bodies]
    if water_xy is not None and len(water_xy):
        xs.append(np.asarray(water_xy)[:, 0])
    x = np.concatenate(xs)
    x0, x1 = float(x.min()), float(x.max())
    pad = params.apron_overhang * max(x1 - x0, 10 * d)
    y1 = ground_y + params.apron_rise * d
    y0 = ground_y - params.apron_thickness * d
    ring = np.array([[x0 - pad, y0], [x1 + pad, y0], [x1 + pad, y1], [x0 - pad, y1]])
    return ring, []


def structure_solids(bodies: list, depth: float, d: float, *, ground_y: float | None = None,
                     water_xy: np.ndarray | None = None, params: StructureParams | None = None) -> list:
    """The structure as extruded polygons ``(exterior, holes, z0, z1)`` (module docstring).

    Parameters
    ----------
    bodies : ``(exterior, holes)`` polygons of the solid (:func:`wall_bodies`,
        :func:`particle_bodies`).
    depth : the water slab's depth (m).
    d : particle diameter (m).
    ground_y : the ground level for the apron (None: no apron).
    water_xy : (N, 2) the water's positions, which the apron must reach under.
    """
    prm = params or StructureParams()
    half = 0.5 * depth * (1.0 + 2.0 * prm.margin)
    solids = [(np.asarray(ext, dtype=np.float64), [np.asarray(h, dtype=np.float64) for h in holes], -half, half)
              for ext, holes in bodies]
    if prm.back_wall and bodies and prm.margin > 0:
        from scipy.spatial import ConvexHull

        xy = np.concatenate([ext for ext, _ in bodies])
        ring = xy[ConvexHull(xy).vertices]          # counter-clockwise
        z_front = -0.5 * depth - 0.5 * d
        if z_front > -half:
            solids.append((ring, [], -half, z_front))
    if prm.apron and ground_y is not None and bodies:
        ext, holes = apron_body(bodies, water_xy, ground_y, d, prm)
        w = 0.5 * depth * prm.apron_width
        solids.append((ext, holes, -w, w))
    return solids


def structure_mesh(solids: list, *, crease: float = 30.0):
    """The closed triangle mesh of :func:`structure_solids`.

    Sides are flat with sharp edges where the outline turns by more than
    ``crease`` degrees (:func:`mistviz.geometry.slab.extrude_body`).

    Returns
    -------
    points (M, 3), faces (F, 3) int64, normals (M, 3).
    """
    from .slab import extrude_body, merge_meshes

    parts = []
    for i, (ext, holes, z0, z1) in enumerate(solids):
        try:
            p, f, n = extrude_body(ext, holes, z1 - z0, crease=crease)
        except ValueError as exc:
            warnings.warn(f"wall body {i} left out of the structure: {exc}", RuntimeWarning, stacklevel=2)
            continue
        p[:, 2] += 0.5 * (z0 + z1)
        parts.append((p, f, n))
    return merge_meshes(parts)
