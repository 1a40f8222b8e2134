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
The channel is closed behind the water (``back_wall``) where the structure
holds water, from the back of the structure to half a particle diameter
behind the water slab; the front side stays open, as in a flume with a
glass front. The wall's outline follows from the structure's skyline
``top(x)``, the highest solid point over each column ``x`` (columns ``d/4``
wide, :func:`basins`):

1. Basins. A column holds water up to ``level(x) = min(max top left of x,
   max top right of x)`` (the rim it would spill over); where that lies more
   than ``d/2`` above ``top(x)``, the column is in a basin, and a run of such
   columns is one basin (a weir's tank, a plunge pool). Its rims are the
   runs of columns beside it that climb, away from it, to the walls' tops.
2. Height. Over a basin the wall reaches up to its spill level, or
   ``back_wall_rise`` particle diameters above its water where that stands
   higher (the median over the basin of the top of the water standing on
   its floor, so that a jet falling through it does not count; the water
   over a weir's crest stands above the crest).
3. Outline. Each basin's wall is the convex hull of its columns and its
   two rims, from their lowest solid points up: up to the rim's top where
   no water falls in over that rim (an outer wall: the wing wall of a
   weir slopes from the tank's wall down to the crest, a tank's back is
   its whole rectangle), up to the basin's height only where it does (the
   rim is the spill rim of the basin beyond it: the crest or ledge from
   which the nappe falls into a plunge pool).

So the water of a tank or a pool is seen against concrete, and the nappe
falls in the open between them, against the landscape: a plunge pool's
wall stops a little above its water instead of a plane from the crest down
to the sill. The convex hull of all the walls, the earlier rule, put that
plane behind the jet. Columns without any solid (a gap between two
structures) hold no water here, and a structure without basins (a lone
step) has no back wall: its own polygons reach across the slab.

Side walls
----------
With ``side_walls`` (the ``eye`` view's structure, :func:`mistviz.camera.view_camera`) the
channel is closed on both sides instead: two walls across the span ends, their inner
faces ``side_wall_inset`` d inside the slab's ends (``|z| = depth/2``, where the
water's surface and the nappe's sheet end, so the sheet's span ends run into
concrete instead of showing a cut edge), their outer faces at the structure's
``depth/2 + margin * depth``. Their outline (:func:`side_wall_ring`) is the convex
hull of the structure and of the water lifted by ``side_wall_rise`` d: training walls
from the tank past the weir and along the plunge pool to its sill, a little above the
water everywhere, sloping down from the tank to the pool's end as a weir's wing walls
do. The back wall is left out (the side wall behind the water is its own).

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
    back_wall : close the channel behind the water where it is held (default
        true; module docstring).
    back_wall_rise : how far the back wall reaches above a basin's water (d), 2.
    side_walls : close the channel on both sides (module docstring, "Side
        walls"); None (default): only for the ``eye`` view, else the back
        wall only, open to a camera on the +z side.
    side_wall_rise : how far the side walls reach above the water (d), 3.
    side_wall_inset : how far the side walls' inner faces lie inside the slab's
        ends (d), 0.5.
    """

    margin: float = 0.2
    crease: float = 30.0
    apron: bool = True
    apron_width: float = 2.2
    apron_rise: float = 0.5
    apron_thickness: float = 3.0
    apron_overhang: float = 0.15
    back_wall: bool = True
    back_wall_rise: float = 2.0
    side_walls: bool | None = None
    side_wall_rise: float = 3.0
    side_wall_inset: float = 0.5

    def __post_init__(self):
        if self.back_wall_rise < 0:
            raise ValueError("StructureParams back_wall_rise must be >= 0")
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


def pool_outline(walls) -> np.ndarray | None:
    """(P, 2) points of the plunge pool's walls (those of ``walls.json`` named ``pool ...``),
    or None when the walls name no pool."""
    wf = load_walls(walls)
    if wf is None:
        return None
    pts = [w.polygon for w in wf["walls"] if w.name.startswith("pool")]
    return np.concatenate(pts) if pts else None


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


def skyline(bodies: list, d: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The structure's columns: edges (n + 1,), and the highest and lowest solid
    point over each column (n,), -inf and +inf where no polygon covers it.

    Columns are about ``d/4`` wide between the structure's ends; a column's
    values are those of the vertical line through its centre (the exterior
    rings' edges that it crosses)."""
    rings = [np.asarray(ext, dtype=np.float64) for ext, _ in bodies]
    allx = np.concatenate([r[:, 0] for r in rings])
    x0, x1 = float(allx.min()), float(allx.max())
    n = max(int(np.ceil((x1 - x0) / (0.25 * d))), 1)
    edges = np.linspace(x0, x1, n + 1)
    xc = 0.5 * (edges[:-1] + edges[1:])
    top = np.full(n, -np.inf)
    bot = np.full(n, np.inf)
    for r in rings:
        a, b = r, np.roll(r, -1, axis=0)
        lo, hi = np.minimum(a[:, 0], b[:, 0]), np.maximum(a[:, 0], b[:, 0])
        cross = (xc[None, :] >= lo[:, None]) & (xc[None, :] < hi[:, None])   # (edges, columns)
        dx = np.where(hi > lo, b[:, 0] - a[:, 0], 1.0)
        y = a[:, 1, None] + (xc[None, :] - a[:, 0, None]) * ((b[:, 1] - a[:, 1]) / dx)[:, None]
        top = np.maximum(top, np.where(cross, y, -np.inf).max(axis=0))
        bot = np.minimum(bot, np.where(cross, y, np.inf).min(axis=0))
    return edges, top, bot


def basins(top: np.ndarray, d: float) -> list[tuple[int, int, float]]:
    """Runs of columns that hold water (module docstring): ``(first, last, level)``
    in column indices, with the level the water would spill at."""
    has = np.isfinite(top)
    t = np.where(has, top, -np.inf)
    level = np.minimum(np.maximum.accumulate(t), np.maximum.accumulate(t[::-1])[::-1])
    held = has & (level - t > 0.5 * d)
    out = []
    i, n = 0, len(t)
    while i < n:
        if not held[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and held[j + 1]:
            j += 1
        out.append((i, j, float(level[i:j + 1].max())))
        i = j + 1
    return out


def _rim(top: np.ndarray, start: int, step: int, level: float, tol: float) -> int:
    """The last column of the rim beside a basin: from ``start`` away from it (``step``
    -1 or +1) while the skyline stays within ``tol`` of the spill ``level`` or above
    and does not fall by more than ``tol`` from one column to the next."""
    j = start
    while (0 <= j + step < len(top) and top[j + step] >= level - tol
           and top[j + step] >= top[j] - tol):
        j += step
    return j


def water_level(water_xy: np.ndarray | None, x0: float, x1: float, floor, d: float) -> float | None:
    """Median over the columns (``d`` wide) of ``[x0, x1]`` of the top of the water
    standing on the floor (``floor(x)``: the basin's skyline), or None without water.

    In each column the water counts from its lowest particle, within ``2 d`` of the
    floor, up while the particles are at most ``2 d`` apart: the pool under a
    plunging jet, not the jet above it."""
    if water_xy is None or not len(water_xy):
        return None
    w = np.asarray(water_xy, dtype=np.float64)
    w = w[(w[:, 0] >= x0) & (w[:, 0] <= x1)]
    if not len(w):
        return None
    nb = max(int(np.ceil((x1 - x0) / d)), 1)
    col = np.minimum(((w[:, 0] - x0) / (x1 - x0 + 1e-300) * nb).astype(np.int64), nb - 1)
    tops = []
    for k in np.unique(col):
        y = np.sort(w[col == k, 1])
        f = floor(x0 + (k + 0.5) * (x1 - x0) / nb)
        if y[0] > f + 2.0 * d:
            continue
        gaps = np.flatnonzero(np.diff(y) > 2.0 * d)
        tops.append((y[gaps[0]] if len(gaps) else y[-1]) + 0.5 * d)
    return float(np.median(tops)) if tops else None


def back_wall_rings(bodies: list, d: float, water_xy: np.ndarray | None = None, *,
                    rise: float = 2.0) -> list[np.ndarray]:
    """The back wall's outlines, one counter-clockwise ring per basin (module docstring).

    Parameters
    ----------
    bodies : ``(exterior, holes)`` polygons of the structure.
    d : particle diameter (m).
    water_xy : (N, 2) the water's positions (None: the basins' spill levels).
    rise : how far the wall reaches above a basin's water (d).
    """
    from scipy.spatial import ConvexHull

    if not bodies:
        return []
    edges, top, bot = skyline(bodies, d)
    tol = 0.5 * d
    found = basins(top, d)
    xc = 0.5 * (edges[:-1] + edges[1:])
    rings = []
    for k, (i0, i1, spill) in enumerate(found):
        def floor(x, i0=i0, i1=i1):
            return float(np.interp(x, xc[i0:i1 + 1], top[i0:i1 + 1]))

        wl = water_level(water_xy, edges[i0], edges[i1 + 1], floor, d)
        cap = spill if wl is None else max(spill, wl + rise * d)
        jl, jr = _rim(top, i0 - 1, -1, spill, tol), _rim(top, i1 + 1, +1, spill, tol)
        upper = np.full(jr - jl + 1, cap)
        for lo, hi, other in ((jl, i0, k - 1), (i1 + 1, jr + 1, k + 1)):
            rim_top = float(top[lo:hi].max())
            # water falls in over this rim when the basin beyond it spills there
            fed = 0 <= other < len(found) and found[other][2] >= rim_top - tol
            upper[lo - jl:hi - jl] = np.minimum(top[lo:hi], cap) if fed else top[lo:hi]
        lower = bot[jl:jr + 1]
        xs = np.concatenate([edges[jl:jr + 1], edges[jl + 1:jr + 2]])
        pts = np.concatenate([np.column_stack([xs, np.tile(upper, 2)]),
                              np.column_stack([xs, np.tile(lower, 2)])])
        pts = pts[np.isfinite(pts).all(axis=1)]
        try:
            rings.append(pts[ConvexHull(pts).vertices])          # counter-clockwise
        except Exception:                                        # degenerate (a line)
            continue
    return rings


def side_wall_ring(bodies: list, d: float, water_xy: np.ndarray | None = None, *,
                   rise: float = 3.0) -> np.ndarray | None:
    """The side walls' outline (module docstring, "Side walls"): the counter-clockwise convex
    hull of the structure's polygons and of the water ``water_xy`` lifted by ``rise`` d; None
    without a structure."""
    from scipy.spatial import ConvexHull

    pts = [np.asarray(ext, dtype=np.float64) for ext, _ in bodies]
    if not pts:
        return None
    if water_xy is not None and len(water_xy):
        w = np.asarray(water_xy, dtype=np.float64).reshape(-1, 2)
        pts.append(w + [0.0, rise * d])
    pts = np.concatenate(pts)
    try:
        return pts[ConvexHull(pts).vertices]                     # counter-clockwise
    except Exception:                                            # degenerate (a line)
        return None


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
    z_front = -0.5 * depth - 0.5 * d
    inner = 0.5 * depth - prm.side_wall_inset * d
    if prm.side_walls and bodies and 0.0 < inner < half:
        ring = side_wall_ring(bodies, d, water_xy, rise=prm.side_wall_rise)
        if ring is not None:
            solids += [(ring, [], -half, -inner), (ring, [], inner, half)]
    elif prm.back_wall and bodies and prm.margin > 0 and z_front > -half:
        for ring in back_wall_rings(bodies, d, water_xy, rise=prm.back_wall_rise):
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
