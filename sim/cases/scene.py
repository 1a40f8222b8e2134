"""A case from a geometry file: your own walls, water, sources and sinks, in one TOML file.

``falling-water run scene --geometry weir.toml --out RUN`` builds the scene
that the file describes, checks it before anything runs, and runs it like
any other case; ``falling-water preview --geometry weir.toml --out set-up.png``
draws it without running anything. The file, in metres with ``y`` up::

    [domain]
    box = [xmin, xmax, ymin, ymax]   # fluid that leaves it is removed and counted

    [solver]                         # any parameter of `falling-water params scene`,
    d = 0.01                         # in the names of --set; --set and --config win
    t_end = 3.0

    [[wall]]                         # a solid wall, as many as needed
    name = "weir"
    face = [[x, y], ...]             # the face the water touches (a polyline)
    solid = "right"                  # the solid's side, walking along the face
    closed = false                   # true: the face is a closed loop (a rock, a pier)
    layout = "auto"                  # "layers", "lattice" or "auto" (below)
    polygon = [[x, y], ...]          # optional: the solid body (default: the layers' band)
    velocity = [0.0, 0.0]            # optional: a moving wall (m/s)

    [[fluid]]                        # water at rest at the start, as many as needed
    name = "tank"
    polygon = [[x, y], ...]          # filled on the lattice of spacing d

    [[source]]
    name = "piston"
    kind = "piston"                  # the named wall rises and pushes the water
    wall = "floor"                   # a horizontal lattice wall, the water above it
    discharge = 0.05                 # m^2/s: it rises at discharge / its width

    [[source]]
    name = "inlet"
    kind = "inflow"                  # water enters through a segment
    segment = [[x0, y0], [x1, y1]]   # it enters on the right of the way x0 -> x1
    velocity = 1.0                   # m/s, normal to the segment
    depth = 0.05                     # m, measured from the segment's first point

    [[sink]]
    name = "outflow"
    kind = "line"                    # "line": removed beyond a segment (on its right)
    points = [[x0, y0], [x1, y1]]    # "region": removed inside a polygon

Walls. ``layout = "lattice"`` fills the block behind a straight, axis-aligned
face on the lattice (a tank wall, a floor, a piston), ``layers`` puts the
wall particles in layers at normal offsets ``(k + 1/2) d`` behind any
polyline (a curved crest, steps, a slope: the layout of the falling-water
crest, :func:`sim.polyline.face_layers`, reused here), and
``auto`` chooses ``lattice`` for a polyline of horizontal and vertical
segments with its corners on one lattice of spacing ``d`` (a U-shaped tank,
steps: the water's own lattice, the inside corners filled) and ``layers``
otherwise. Each wall has ``n_wall`` wall and ``n_dummy`` dummy
layers. The fluid regions are filled on the square lattice of spacing ``d``
anchored at each region's lower-left corner, without the points inside a
wall's solid or closer than ``d/2`` to a face, as the cases in code are.

Sources. A piston is a wall that moves up at ``q / w`` (``w`` its width),
as the falling-water tank's floor does. An inflow adds a column of
``round(depth / d)`` particles each time the water has moved ``d`` through
the segment (column ``k`` at ``t_k = (k + 1/2) d / U``), and holds the
velocity of the water within ``2 d`` of the segment at ``U`` along its
normal, a velocity inlet (Lastiwka, Basa and Quinlan 2009, the buffer zone
of SPH inflows). The number supplied by a time ``t`` follows from ``t``
alone, so a resumed run supplies the same particles, and mass is exact:
fluid + removed = initial + supplied, in every row of ``log.jsonl``.

Checked before any step, each in one sentence naming the element: a
polyline that crosses itself, is shorter than ``2 d`` or folds back closer
than ``d`` (the particles cannot hold it), water overlapping an open wall's
body (water may surround a closed wall, an obstacle: the lattice points
inside it are left out), elements outside the domain, a piston that would
run out of water or is not a horizontal lattice wall, an inflow shallower
than ``d`` or slower than 0, and a source with no sink (the water must
leave somewhere).

Measured (``tests/test_scene.py``): the shipped
``sim/scenes/falling_water_quick.toml`` gives the falling-water quick
preset's particles bit for bit, and 20 steps of both are equal to the bit.

References
----------
M. Lastiwka, M. Basa and N. J. Quinlan, Permeable and non-reflecting
boundary conditions in SPH, Int. J. Numer. Meth. Fluids 61 (2009) 709-724.
A. J. C. Crespo et al., DualSPHysics: open-source parallel CFD solver based
on SPH, Comput. Phys. Commun. 187 (2015) 204-216 (its XML case definition).
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import SolverConfig, param
from ..errors import UserError
from ..polyline import face_layers, inside_polygon, miter_offset, segment_distance
from ..state import DUMMY, FLUID, WALL
from .base import CaseSetup, assemble, lattice, spend_particles

GEOMETRY_FORMAT = 1
LAYOUTS = ("auto", "layers", "lattice")
SINK_KINDS = ("line", "region")
SOURCE_KINDS = ("piston", "inflow")
#: width of the inflow's buffer, where the water's velocity is held, in d
INFLOW_BUFFER = 2.0


@dataclass(frozen=True, kw_only=True)
class Config(SolverConfig):
    geometry: str = param("", "", "the geometry file (TOML) of the scene (also: --geometry FILE)")
    n_wall: int = param(2, "", "wall particle layers (in the pressure equation)", min=1)
    n_dummy: int = param(2, "", "dummy particle layers behind them", min=0)

    def turbulence_forcing(self):
        """The geometry file's ``[turbulence]`` region (``U``, ``length``, ``x_a``, ``y_b``,
        ``x_cut``, ``top``; :meth:`sim.cases.falling_water.Config.turbulence_forcing` defines
        them), or None without one."""
        if not self.geometry:
            return None
        tu = load_geometry(self.geometry).turbulence
        if tu is None:
            return None
        U, L = tu["U"], tu["length"]
        return {"U": U, "length": L, "time": L / U, "x_a": tu["x_a"], "y_b": tu["y_b"], "ramp": L,
                "x_cut": tu["x_cut"], "box": (tu["x_a"], tu["x_cut"] + L, tu["y_b"], tu["top"]),
                "x_sps": tu["x_a"]}


# --------------------------------------------------------------------------- the file
@dataclass
class WallSpec:
    name: str
    face: np.ndarray
    solid: str = "right"
    closed: bool = False
    layout: str = "auto"
    polygon: np.ndarray | None = None
    velocity: tuple[float, float] = (0.0, 0.0)


@dataclass
class SourceSpec:
    name: str
    kind: str
    wall: str = ""
    discharge: float = 0.0
    segment: np.ndarray | None = None
    velocity: float = 0.0
    depth: float = 0.0


@dataclass
class Scene:
    """A parsed geometry file (:func:`load_geometry`)."""

    path: str
    box: tuple[float, float, float, float]
    solver: dict
    walls: list[WallSpec] = field(default_factory=list)
    fluids: list[tuple[str, np.ndarray]] = field(default_factory=list)
    sources: list[SourceSpec] = field(default_factory=list)
    sinks: list[tuple[str, str, np.ndarray]] = field(default_factory=list)
    turbulence: dict | None = None
    sha256: str = ""


def _pts(raw, what: str, at_least: int) -> np.ndarray:
    try:
        a = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise UserError(f"{what} must be a list of [x, y] pairs of numbers.") from None
    if a.ndim != 2 or a.shape[1] != 2 or len(a) < at_least:
        raise UserError(f"{what} must be a list of at least {at_least} [x, y] pairs.")
    if not np.isfinite(a).all():
        raise UserError(f"{what} holds a value that is not a finite number.")
    return a


def _table(raw, key: str, where: str, kinds: type | tuple, default=None, required=False):
    if key not in raw:
        if required:
            raise UserError(f"{where} has no '{key}'; add it.")
        return default
    v = raw[key]
    if not isinstance(v, kinds) or isinstance(v, bool) and kinds in (float, (int, float)):
        raise UserError(f"'{key}' of {where} has the wrong type ({type(v).__name__}); see the format in "
                        f"`falling-water params scene`'s module docs (sim/cases/scene.py).")
    return v


def _name(raw, i: int, what: str) -> str:
    name = raw.get("name", f"{what} {i + 1}")
    if not isinstance(name, str) or not name:
        raise UserError(f"The name of {what} {i + 1} must be a non-empty string.")
    return name


_CACHE: dict = {}


def load_geometry(path) -> Scene:
    """Read and check a geometry file (module docstring); every problem is one sentence.
    Parsed once per path and content."""
    p = Path(path)
    try:
        key = (str(p.resolve()), p.stat().st_mtime_ns, p.stat().st_size)
    except OSError:
        key = None
    if key in _CACHE:
        return _CACHE[key]
    sc = _load_geometry(p, path)
    if key is not None:
        _CACHE.clear()
        _CACHE[key] = sc
    return sc


def _load_geometry(p: Path, path) -> Scene:
    if not p.is_file():
        raise UserError(f"The geometry file '{path}' does not exist; check the path.")
    data = p.read_bytes()
    try:
        from ..io import loads_toml

        raw = loads_toml(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise UserError(f"The geometry file '{path}' is not UTF-8 text; save it as UTF-8.") from None
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"The geometry file '{path}' is not valid TOML ({exc}); fix that line.") from None
    known = {"domain", "solver", "wall", "fluid", "source", "sink", "turbulence", "title", "format"}
    for k in raw:
        if k not in known:
            raise UserError(f"The geometry file '{path}' has an unknown entry '{k}'; the entries are "
                            f"{', '.join(sorted(known))}.")
    fmt = raw.get("format", GEOMETRY_FORMAT)
    if not isinstance(fmt, int) or isinstance(fmt, bool) or fmt != GEOMETRY_FORMAT:
        raise UserError(f"The geometry file '{path}' is of format {fmt}; this version reads format "
                        f"{GEOMETRY_FORMAT}.")
    dom = raw.get("domain")
    if not isinstance(dom, dict) or "box" not in dom:
        raise UserError(f"The geometry file '{path}' needs a [domain] table with box = [xmin, xmax, ymin, ymax].")
    try:
        box = np.asarray(dom["box"], dtype=float) if isinstance(dom["box"], list) else np.zeros(0)
    except (TypeError, ValueError):     # text or tables among the numbers
        box = np.zeros(0)
    if box.shape != (4,) or not np.isfinite(box).all() or not (box[0] < box[1] and box[2] < box[3]):
        raise UserError(f"The domain box of '{path}' must be [xmin, xmax, ymin, ymax] with xmin < xmax "
                        f"and ymin < ymax.")
    solver = raw.get("solver", {})
    if not isinstance(solver, dict) or any(isinstance(v, (dict, list)) for v in solver.values()):
        raise UserError(f"The [solver] table of '{path}' must hold NAME = value lines only.")
    if "geometry" in solver:
        raise UserError(f"The [solver] table of '{path}' cannot name another geometry file; remove 'geometry'.")
    sc = Scene(path=str(p.resolve()), box=tuple(float(b) for b in box), solver=dict(solver),
               sha256=hashlib.sha256(data).hexdigest())
    if "turbulence" in raw:
        tu = raw["turbulence"]
        keys = ("U", "length", "x_a", "y_b", "x_cut", "top")
        if not isinstance(tu, dict) or set(tu) != set(keys) or \
                not all(isinstance(tu[k], (int, float)) and not isinstance(tu[k], bool) for k in keys):
            raise UserError(f"The [turbulence] table of '{path}' must give the numbers {', '.join(keys)}.")
        if not (tu["U"] > 0 and tu["length"] > 0 and tu["x_a"] < tu["x_cut"] and tu["y_b"] < tu["top"]):
            raise UserError(f"The [turbulence] region of '{path}' needs U > 0, length > 0, x_a < x_cut and "
                            f"y_b < top.")
        sc.turbulence = {k: float(tu[k]) for k in keys}

    for i, w in enumerate(_list(raw, "wall", path)):
        name = _name(w, i, "wall")
        where = f"wall '{name}'"
        for k in w:
            if k not in ("name", "face", "solid", "closed", "layout", "polygon", "velocity"):
                raise UserError(f"{where} has an unknown entry '{k}'.")
        face = _pts(_table(w, "face", where, list, required=True), f"The face of {where}", 2)
        solid = _table(w, "solid", where, str, "right")
        if solid not in ("right", "left"):
            raise UserError(f"'solid' of {where} must be 'right' or 'left', not '{solid}'.")
        layout = _table(w, "layout", where, str, "auto")
        if layout not in LAYOUTS:
            raise UserError(f"'layout' of {where} must be one of {', '.join(LAYOUTS)}, not '{layout}'.")
        closed = bool(_table(w, "closed", where, bool, False))
        poly = w.get("polygon")
        poly = None if poly is None else _pts(poly, f"The polygon of {where}", 3)
        vel = _pts([_table(w, "velocity", where, list, [0.0, 0.0])], f"The velocity of {where}", 1)[0]
        sc.walls.append(WallSpec(name=name, face=face, solid=solid, closed=closed, layout=layout,
                                 polygon=poly, velocity=(float(vel[0]), float(vel[1]))))
    for i, f in enumerate(_list(raw, "fluid", path)):
        name = _name(f, i, "fluid region")
        for k in f:
            if k not in ("name", "polygon"):
                raise UserError(f"fluid region '{name}' has an unknown entry '{k}'.")
        sc.fluids.append((name, _pts(_table(f, "polygon", f"fluid region '{name}'", list, required=True),
                                     f"The polygon of fluid region '{name}'", 3)))
    for i, s in enumerate(_list(raw, "source", path)):
        name = _name(s, i, "source")
        where = f"source '{name}'"
        kind = _table(s, "kind", where, str, required=True)
        if kind not in SOURCE_KINDS:
            raise UserError(f"'kind' of {where} must be one of {', '.join(SOURCE_KINDS)}, not '{kind}'.")
        allowed = {"piston": ("name", "kind", "wall", "discharge"),
                   "inflow": ("name", "kind", "segment", "velocity", "depth")}[kind]
        for k in s:
            if k not in allowed:
                raise UserError(f"{where} ({kind}) has an unknown entry '{k}'; it takes {', '.join(allowed[2:])}.")
        if kind == "piston":
            sc.sources.append(SourceSpec(name=name, kind=kind, wall=_table(s, "wall", where, str, required=True),
                                         discharge=float(_table(s, "discharge", where, (int, float),
                                                                required=True))))
        else:
            seg = _pts(_table(s, "segment", where, list, required=True), f"The segment of {where}", 2)
            if len(seg) != 2:
                raise UserError(f"The segment of {where} must be two points [[x0, y0], [x1, y1]].")
            sc.sources.append(SourceSpec(name=name, kind=kind, segment=seg,
                                         velocity=float(_table(s, "velocity", where, (int, float), required=True)),
                                         depth=float(_table(s, "depth", where, (int, float), required=True))))
    for i, s in enumerate(_list(raw, "sink", path)):
        name = _name(s, i, "sink")
        where = f"sink '{name}'"
        kind = _table(s, "kind", where, str, required=True)
        if kind not in SINK_KINDS:
            raise UserError(f"'kind' of {where} must be one of {', '.join(SINK_KINDS)}, not '{kind}'.")
        for k in s:
            if k not in ("name", "kind", "points"):
                raise UserError(f"{where} has an unknown entry '{k}'.")
        pts = _pts(_table(s, "points", where, list, required=True), f"The points of {where}",
                   2 if kind == "line" else 3)
        if kind == "line" and len(pts) != 2:
            raise UserError(f"The points of line {where} must be two points [[x0, y0], [x1, y1]].")
        sc.sinks.append((name, kind, pts))
    names = [w.name for w in sc.walls] + [n for n, _ in sc.fluids] + [s.name for s in sc.sources] + \
        [n for n, _, _ in sc.sinks]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise UserError(f"The name '{dup[0]}' is given to two elements of '{path}'; name each one once.")
    if not sc.walls and not sc.fluids:
        raise UserError(f"The geometry file '{path}' has no [[wall]] and no [[fluid]]; add them.")
    return sc


def _list(raw, key, path) -> list:
    v = raw.get(key, [])
    if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
        raise UserError(f"'{key}' in '{path}' must be written as [[{key}]] tables.")
    return v


# --------------------------------------------------------------------------- geometry
def _closed_face(face: np.ndarray) -> np.ndarray:
    """A closed loop as an open polyline that starts and ends mid-way along its longest side
    (so that the offset layers have a miter join at every corner)."""
    ring = face[:-1] if np.allclose(face[0], face[-1]) else face
    seg = np.roll(ring, -1, axis=0) - ring
    k = int(np.argmax(np.hypot(seg[:, 0], seg[:, 1])))
    mid = ring[k] + 0.5 * seg[k]
    order = np.concatenate([ring[k + 1:], ring[:k + 1]])
    return np.vstack([mid, order, mid])


def _oriented(w: WallSpec) -> np.ndarray:
    """The face with the solid on its right (the layout functions' convention)."""
    face = _closed_face(w.face) if w.closed else w.face
    return face if w.solid == "right" else face[::-1].copy()


def _axis_segment(face: np.ndarray) -> str | None:
    if len(face) != 2:
        return None
    (x0, y0), (x1, y1) = face
    if x0 == x1 and y0 != y1:
        return "vertical"
    if y0 == y1 and x0 != x1:
        return "horizontal"
    return None


def _on_lattice(face: np.ndarray, d: float) -> bool:
    """Is ``face`` an open polyline of horizontal and vertical segments whose vertices lie on one
    lattice of spacing ``d`` (their coordinates differ from the first vertex's by whole multiples of
    ``d``)? Such a wall (a tank, a U, steps) can be built on the water's own lattice."""
    face = np.asarray(face, dtype=np.float64)
    if len(face) < 2:
        return False
    if _axis_segment(face) is not None:          # one straight segment: its block is on its own lattice
        return True
    seg = np.diff(face, axis=0)
    if not np.all((seg[:, 0] == 0) ^ (seg[:, 1] == 0)):
        return False
    rel = (face - face[0]) / d
    return bool(np.all(np.abs(rel - np.round(rel)) < 1e-6))


def _layout(w: WallSpec, d: float | None = None) -> str:
    if w.layout != "auto":
        return w.layout
    if w.closed:
        return "layers"
    if _axis_segment(w.face) is not None or (d is not None and _on_lattice(w.face, d)):
        return "lattice"
    return "layers"


def _lattice_polyline(face: np.ndarray, d: float, nl: int, n_wall: int):
    """Wall and dummy particles on the lattice behind an axis-aligned polyline on one lattice
    (:func:`_on_lattice`; solid on the right): the block behind each segment (:func:`_lattice_block`)
    and, where the face turns away from the solid (the inside corners of a tank), the ``nl`` by ``nl``
    square behind the corner, each particle once, its layer its lattice distance to the face (the
    largest of its two offsets in a corner square). The same particles as a tank of straight lattice
    walls: the distance-level layers of :func:`sim.polyline.face_layers` put a U's wall
    particles at spacings that drift off the water's lattice, and a tank of them did not stay at rest
    (12-29 mm/s within 3 s at d = 1 cm)."""
    face = np.asarray(face, dtype=np.float64)
    pts, lay = [], []
    for a, b in zip(face[:-1], face[1:]):
        pos, kind = _lattice_block(np.array([a, b]), d, nl, nl)       # all "wall": the layer is kept below
        t = (b - a) / np.hypot(*(b - a))
        nrm = np.array([t[1], -t[0]])                               # into the solid
        pts.append(pos)
        lay.append(np.floor(((pos - a) @ nrm) / d + 1e-9).astype(int))
    for a, v, b in zip(face[:-2], face[1:-1], face[2:]):
        t1 = (v - a) / np.hypot(*(v - a))
        t2 = (b - v) / np.hypot(*(b - v))
        if t1[0] * t2[1] - t1[1] * t2[0] <= 0:                       # a turn toward the solid: blocks overlap
            continue
        n1, n2 = np.array([t1[1], -t1[0]]), np.array([t2[1], -t2[0]])
        i, j = np.meshgrid(np.arange(nl), np.arange(nl), indexing="ij")
        i, j = i.ravel(), j.ravel()
        pts.append(v + ((i + 0.5) * d)[:, None] * n1 + ((j + 0.5) * d)[:, None] * n2)
        lay.append(np.maximum(i, j))
    pos = np.concatenate(pts)
    layer = np.concatenate(lay)
    key = np.round((pos - face[0]) / d - 0.5).astype(np.int64)
    order = np.lexsort((layer, key[:, 1], key[:, 0]))                 # per lattice site, its least layer first
    key, pos, layer = key[order], pos[order], layer[order]
    first = np.ones(len(key), dtype=bool)
    first[1:] = np.any(key[1:] != key[:-1], axis=1)
    pos, layer = pos[first], layer[first]
    return pos, np.where(layer < n_wall, WALL, DUMMY).astype(np.int8)


def _lattice_block(face: np.ndarray, d: float, nl: int, n_wall: int):
    """Wall and dummy particles filling the block ``nl d`` deep behind an axis-aligned face
    (solid on the right of ``face[0] -> face[1]``), layer by distance to the face."""
    (x0, y0), (x1, y1) = face
    t = nl * d
    if x0 == x1:                              # vertical: solid to the -x side when walking down
        lo, hi = min(y0, y1), max(y0, y1)
        if y1 < y0:                           # solid at x < x0
            pos = lattice(x0 - t, x0, lo, hi, d)
            layer = np.floor((x0 - pos[:, 0]) / d + 1e-9).astype(int)
        else:
            pos = lattice(x0, x0 + t, lo, hi, d)
            layer = np.floor((pos[:, 0] - x0) / d + 1e-9).astype(int)
    else:
        lo, hi = min(x0, x1), max(x0, x1)
        if x1 > x0:                           # walking +x: solid below
            pos = lattice(lo, hi, y0 - t, y0, d)
            layer = np.floor((y0 - pos[:, 1]) / d + 1e-9).astype(int)
        else:
            pos = lattice(lo, hi, y0, y0 + t, d)
            layer = np.floor((pos[:, 1] - y0) / d + 1e-9).astype(int)
    return pos, np.where(layer < n_wall, WALL, DUMMY).astype(np.int8)


def wall_particles(w: WallSpec, d: float, n_wall: int, n_dummy: int):
    """(pos, kind) of one wall's particles (module docstring: layouts)."""

    nl = n_wall + n_dummy
    face = _oriented(w)
    if _layout(w, d) == "lattice":
        if len(face) == 2:
            return _lattice_block(face, d, nl, n_wall)
        return _lattice_polyline(face, d, nl, n_wall)
    spend_particles(nl * np.linalg.norm(np.diff(face, axis=0), axis=1).sum() / d, d)
    layers = face_layers(face, d, nl)
    pos = np.concatenate(layers) if layers else np.zeros((0, 2))
    kind = np.concatenate([np.full(len(p), WALL if k < n_wall else DUMMY, np.int8)
                           for k, p in enumerate(layers)])
    return pos, kind


def solid_polygon(w: WallSpec, d: float, nl: int) -> np.ndarray:
    """The wall's solid body: its ``polygon``, the inside of a closed face, or the band of
    its layers (the face and its offset ``nl d`` into the solid)."""

    if w.polygon is not None:
        return w.polygon
    if w.closed:
        return w.face[:-1] if np.allclose(w.face[0], w.face[-1]) else w.face
    face = _oriented(w)
    return np.vstack([face, miter_offset(face, nl * d)[::-1]])


def _self_crossing(pts: np.ndarray, closed: bool) -> bool:
    """Whether two segments of the polyline (the loop, when ``closed``) cross properly.

    In O(n log n), not by trying every pair (4,000 points took 54 s that way): the
    segments are cut into pieces no longer than their mean length (at most 2 n pieces), two
    segments can cross only where pieces of theirs lie within that length of each other
    (midpoints in a k-d tree), and only those pairs are tested, on the whole segments (so a
    crossing on a cut is not missed). Touching ends do not count as a crossing."""
    from scipy.spatial import cKDTree

    v = np.asarray(pts, dtype=np.float64)
    if closed and not np.allclose(v[0], v[-1]):
        v = np.vstack([v, v[:1]])
    n = len(v) - 1
    if n < 3:
        return False
    a, b = v[:-1], v[1:]
    L = np.hypot(*(b - a).T)
    cap = max(float(L.sum()) / n, 1e-300)
    k = np.maximum(1, np.ceil(L / cap).astype(np.int64))          # pieces per segment
    seg = np.repeat(np.arange(n), k)
    first = np.repeat(np.cumsum(k) - k, k)
    f = (np.arange(len(seg)) - first + 0.5) / k[seg]               # piece midpoints along the segment
    mid = a[seg] + f[:, None] * (b - a)[seg]
    pairs = cKDTree(mid).query_pairs(cap * (1 + 1e-9) + 1e-300, output_type="ndarray")
    if len(pairs) == 0:
        return False
    i, j = np.sort(seg[pairs], axis=1).T
    keep = j >= i + 2
    if closed:
        keep &= ~((i == 0) & (j == n - 1))
    if not keep.any():
        return False
    ij = np.unique(np.column_stack([i[keep], j[keep]]), axis=0)
    p, q, c, e = a[ij[:, 0]], b[ij[:, 0]], a[ij[:, 1]], b[ij[:, 1]]

    def orient(u, w, r):
        return (w[:, 0] - u[:, 0]) * (r[:, 1] - u[:, 1]) - (w[:, 1] - u[:, 1]) * (r[:, 0] - u[:, 0])

    return bool(((orient(p, q, c) * orient(p, q, e) < 0) & (orient(c, e, p) * orient(c, e, q) < 0)).any())


def _folds(face: np.ndarray, d: float, closed: bool = False) -> bool:
    """Whether two parts of the polyline more than ``3 d`` apart along it (around it, for a
    closed loop) come closer than ``d``."""
    seg = np.diff(face, axis=0)
    L = np.hypot(seg[:, 0], seg[:, 1])
    s = np.concatenate([[0.0], np.cumsum(L)])
    n = max(2, int(np.ceil(s[-1] / (0.25 * d))) + 1)
    si = np.linspace(0.0, s[-1], n)
    p = np.column_stack([np.interp(si, s, face[:, 0]), np.interp(si, s, face[:, 1])])
    from scipy.spatial import cKDTree

    pairs = cKDTree(p).query_pairs(d * (1 - 1e-9), output_type="ndarray")   # closer than d
    if len(pairs) == 0:
        return False
    gap = np.abs(si[pairs[:, 0]] - si[pairs[:, 1]])
    if closed:
        gap = np.minimum(gap, s[-1] - gap)
    return bool((gap > 3 * d).any())


def _inside_box(pts, box, margin=0.0) -> bool:
    x0, x1, y0, y1 = box
    return bool(((pts[:, 0] >= x0 + margin) & (pts[:, 0] <= x1 - margin)
                 & (pts[:, 1] >= y0 + margin) & (pts[:, 1] <= y1 - margin)).all())


def check_scene(sc: Scene, cfg) -> None:
    """Every check of the module docstring, each a one-sentence :class:`UserError`."""

    d = cfg.d
    nl = cfg.n_wall + cfg.n_dummy
    box = sc.box
    for w in sc.walls:
        face = w.face
        length = float(np.hypot(*np.diff(face, axis=0).T).sum())
        if length < 2 * d:
            raise UserError(f"Wall '{w.name}' is {length:.3g} m long, shorter than 2 d = {2 * d:g} m; "
                            f"lengthen it or lower d.")
        if nl * length / d > cfg.max_particles:       # before any array along it is made
            raise UserError(f"Wall '{w.name}' is {length:.3g} m long: its {nl} layers make "
                            f"{nl * length / d:.3g} particles at d = {d:g} m, more than max_particles = "
                            f"{cfg.max_particles:.3g}; shorten it, use a larger d, or raise max_particles.")
        if _self_crossing(face, w.closed):
            raise UserError(f"The face of wall '{w.name}' crosses itself; reorder its points.")
        if _folds(_oriented(w), d, w.closed):
            raise UserError(f"Wall '{w.name}' folds back to within one particle diameter (d = {d:g} m) "
                            f"of itself, which its particles cannot hold; widen that part or lower d.")
        if w.layout == "lattice" and (w.closed or not _on_lattice(w.face, d)):
            raise UserError(f"Wall '{w.name}' has layout 'lattice', which needs horizontal and vertical "
                            f"segments with their corners on one lattice of spacing d = {d:g} m; use layout "
                            f"'layers'.")
        x0, x1, y0, y1 = box
        if face[:, 0].max() < x0 or face[:, 0].min() > x1 or face[:, 1].max() < y0 or face[:, 1].min() > y1:
            raise UserError(f"Wall '{w.name}' lies wholly outside the domain box {list(box)}; move it or "
                            f"enlarge the box.")
    for name, poly in sc.fluids:
        if _self_crossing(poly, True):
            raise UserError(f"The polygon of fluid region '{name}' crosses itself; reorder its points.")
        if not _inside_box(poly, box):
            raise UserError(f"Fluid region '{name}' reaches outside the domain box {list(box)}; move it or "
                            f"enlarge the box.")
        cand = _region_lattice(poly, d)
        for w in sc.walls:
            if w.closed:          # an obstacle in the water (a rock, a pier): the water is left out round it
                continue
            solid = solid_polygon(w, d, nl)
            inside = inside_polygon(cand, solid) if len(cand) else np.zeros(0, bool)
            if inside.any():
                raise UserError(f"Fluid region '{name}' overlaps wall '{w.name}' ({int(inside.sum())} lattice "
                                f"points inside its solid); keep the water on the face's open side.")
    walls = {w.name: w for w in sc.walls}
    for s in sc.sources:
        if s.kind == "piston":
            if s.wall not in walls:
                raise UserError(f"Source '{s.name}' moves wall '{s.wall}', which the file does not define; "
                                f"name one of its walls.")
            w = walls[s.wall]
            if _axis_segment(w.face) != "horizontal" or _layout(w) != "lattice" or w.closed:
                raise UserError(f"Source '{s.name}' needs wall '{s.wall}' to be one horizontal segment "
                                f"(a lattice wall) to rise as a piston.")
            if not s.discharge > 0:
                raise UserError(f"The discharge of source '{s.name}' must be > 0, not {s.discharge:g}.")
            (xa, ya), (xb, _) = w.face
            width = abs(xb - xa)
            rise = s.discharge / width * cfg.t_end
            top = _water_top(sc, min(xa, xb), max(xa, xb), ya)
            if top is None:
                raise UserError(f"Source '{s.name}' has no water above wall '{s.wall}'; put a fluid region on it.")
            if rise > top - ya - 2 * d:
                raise UserError(f"Source '{s.name}' cannot supply {s.discharge:g} m^2/s until t_end = "
                                f"{cfg.t_end:g} s: its piston would rise {rise:.3g} m, more than the "
                                f"{max(top - ya - 2 * d, 0):.3g} m of water above it; widen the piston, deepen "
                                f"the water or shorten t_end.")
        else:
            a, b = s.segment
            L = float(np.hypot(*(b - a)))
            if not s.velocity > 0:
                raise UserError(f"The velocity of inflow '{s.name}' must be > 0 m/s, not {s.velocity:g}.")
            if s.depth < d:
                raise UserError(f"Inflow '{s.name}' is {s.depth:g} m deep, less than one particle (d = {d:g} m); "
                                f"deepen it or lower d.")
            if s.depth > L + 1e-9 * L:
                raise UserError(f"Inflow '{s.name}' cannot supply a depth of {s.depth:g} m through a segment "
                                f"{L:.3g} m long; lengthen the segment or lower the depth.")
            if not _inside_box(s.segment, box):
                raise UserError(f"Inflow '{s.name}' lies outside the domain box {list(box)}; move it or "
                                f"enlarge the box.")
            t = (b - a) / L
            mid = a + t * 0.5 * s.depth
            ahead = _run_to_the_box_edge(mid, np.array([t[1], -t[0]]), sc)
            behind = _run_to_the_box_edge(mid, np.array([-t[1], t[0]]), sc)
            if ahead < max(4 * d, 0.25 * behind):
                raise UserError(f"Inflow '{s.name}' points out of the domain: its water enters on the right "
                                f"of {a.tolist()} -> {b.tolist()} and leaves the box {ahead:.3g} m on, with "
                                f"{behind:.3g} m of room behind it; swap the segment's two points.")
    for w in sc.walls:
        if w.polygon is not None and not w.closed and _body_on_the_open_side(w, d):
            raise UserError(f"The body polygon of wall '{w.name}' lies on its open side (solid = "
                            f"\"{w.solid}\" walking along its face); set solid = "
                            f"\"{'left' if w.solid == 'right' else 'right'}\" or move the polygon.")
    dt0 = expected_dt(cfg, sc)
    if cfg.t_end / dt0 > cfg.max_steps:
        fast = max(sc.sources, key=lambda x: x.velocity if x.kind == "inflow" else 0.0, default=None)
        why = (f"inflow '{fast.name}' at {fast.velocity:g} m/s" if fast is not None and fast.kind == "inflow"
               and fast.velocity >= math.sqrt(2 * abs(cfg.g) * (box[3] - box[2])) else
               f"a fall over the box's height of {box[3] - box[2]:.3g} m")
        raise UserError(f"The fastest speed of the scene ({why}) sets the step to {dt0:.3g} s, so t_end = "
                        f"{cfg.t_end:g} s takes {cfg.t_end / dt0:.3g} steps, more than max_steps = "
                        f"{cfg.max_steps:.3g}; slow it down, shorten t_end, or raise max_steps.")
    if sc.sources and not sc.sinks:
        raise UserError(f"The geometry file '{sc.path}' supplies water ({sc.sources[0].name}) but has no "
                        f"[[sink]] for it to leave by; add an outflow line or region.")
    for name, kind, pts in sc.sinks:
        x0, x1, y0, y1 = box
        if pts[:, 0].max() < x0 or pts[:, 0].min() > x1 or pts[:, 1].max() < y0 or pts[:, 1].min() > y1:
            raise UserError(f"Sink '{name}' lies wholly outside the domain box {list(box)}; move it or "
                            f"enlarge the box.")
        if kind == "region" and _self_crossing(pts, True):
            raise UserError(f"The polygon of sink '{name}' crosses itself; reorder its points.")
        if kind == "line" and not np.hypot(*(pts[1] - pts[0])) > 0:
            raise UserError(f"The line of sink '{name}' has no length; give two different points.")


def _run_to_the_box_edge(p: np.ndarray, n: np.ndarray, sc: Scene) -> float:
    """How far water leaving ``p`` along the unit vector ``n`` runs before it leaves the domain
    box (inf: a wall's face stops it first)."""
    x0, x1, y0, y1 = sc.box
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(n[0] > 0, (x1 - p[0]) / n[0], np.where(n[0] < 0, (x0 - p[0]) / n[0], np.inf))
        ty = np.where(n[1] > 0, (y1 - p[1]) / n[1], np.where(n[1] < 0, (y0 - p[1]) / n[1], np.inf))
    t_box = float(min(tx, ty))
    for w in sc.walls:
        f = _closed_face(w.face) if w.closed else w.face
        a, e = f[:-1], f[1:] - f[:-1]
        den = n[0] * e[:, 1] - n[1] * e[:, 0]
        ok = np.abs(den) > 1e-300
        with np.errstate(divide="ignore", invalid="ignore"):
            q = a - p
            t = (q[:, 0] * e[:, 1] - q[:, 1] * e[:, 0]) / den        # along the ray
            u = (q[:, 0] * n[1] - q[:, 1] * n[0]) / den               # along the wall's segment
        hit = ok & (t > 1e-12) & (u >= 0) & (u <= 1) & (t < t_box)
        if hit.any():
            return float("inf")
    return t_box


def _body_on_the_open_side(w: WallSpec, d: float) -> bool:
    """Whether a wall's ``polygon`` lies on the open side of its face: points half a particle
    off the middle of each segment, on the side ``solid`` names and on the other, fall outside
    and inside it (by the majority)."""

    face = _oriented(w)                            # solid on the right
    mid = 0.5 * (face[:-1] + face[1:])
    e = face[1:] - face[:-1]
    L = np.hypot(e[:, 0], e[:, 1])
    keep = L > 0
    right = np.column_stack([e[keep, 1], -e[keep, 0]]) / L[keep, None]
    solid = inside_polygon(mid[keep] + 0.5 * d * right, w.polygon)
    open_ = inside_polygon(mid[keep] - 0.5 * d * right, w.polygon)
    return bool(open_.sum() > solid.sum())


def _water_top(sc: Scene, xa: float, xb: float, y: float) -> float | None:
    """The lowest top of the fluid regions over ``[xa, xb]`` above ``y`` (None: no water there)."""
    tops = []
    for _, poly in sc.fluids:
        if poly[:, 0].max() > xa and poly[:, 0].min() < xb and poly[:, 1].max() > y:
            tops.append(float(poly[:, 1].max()))
    return min(tops) if tops else None


def _region_lattice(poly: np.ndarray, d: float) -> np.ndarray:
    """Lattice points of spacing ``d`` anchored at the region's lower-left corner, inside it."""

    cand = lattice(float(poly[:, 0].min()), float(poly[:, 0].max()), float(poly[:, 1].min()),
                   float(poly[:, 1].max()), d)
    return cand[inside_polygon(cand, poly)] if len(cand) else cand


# --------------------------------------------------------------------------- sources, sinks
@dataclass(frozen=True)
class Inflow:
    """A velocity inlet (module docstring): columns of particles entering through ``a -> b``."""

    a: np.ndarray
    tangent: np.ndarray
    normal: np.ndarray       # into the domain (right of a -> b)
    U: float
    n_rows: int
    d: float
    first_id: int            # id of the first particle it supplies

    def supplied(self, t: float) -> int:
        """Particles supplied by time ``t``: whole columns, column ``k`` at ``(k + 1/2) d / U``."""
        k = math.floor(t * self.U / self.d + 0.5 + 1e-9)
        return max(0, k) * self.n_rows

    def column(self, k: int, t: float) -> np.ndarray:
        s = (np.arange(self.n_rows) + 0.5) * self.d
        depth_in = self.U * t - k * self.d          # how far column k has moved past the segment
        return self.a + s[:, None] * self.tangent + depth_in * self.normal


def make_inflows(sc: Scene, d: float, first_id: int) -> list[Inflow]:
    out, offset = [], 0
    for s in sc.sources:
        if s.kind != "inflow":
            continue
        a, b = s.segment
        t = (b - a) / np.hypot(*(b - a))
        n = np.array([t[1], -t[0]])                 # right of a -> b, as a wall's solid side
        inf = Inflow(a=a, tangent=t, normal=n, U=s.velocity, n_rows=max(1, int(round(s.depth / d))), d=d,
                     first_id=first_id + offset)
        out.append(inf)
        offset += 10 ** 9 // max(1, len(sc.sources))      # id ranges that never meet
    return out


def make_step_hook(inflows: list[Inflow]):
    """``f(state, t_before) -> state`` after each step: supply the columns that fell due
    between ``t_before`` and ``state.t``, and hold the velocity in each inlet's buffer."""
    if not inflows:
        return None

    def hook(state, t_before: float):
        new_pos, new_ids = [], []
        for inf in inflows:
            for k in range(inf.supplied(t_before) // inf.n_rows, inf.supplied(state.t) // inf.n_rows):
                new_pos.append(inf.column(k, state.t))
                new_ids.append(inf.first_id + k * inf.n_rows + np.arange(inf.n_rows, dtype=np.int64))
        if new_pos:
            state = append_fluid(state, np.concatenate(new_pos), np.concatenate(new_ids))
        for inf in inflows:                             # the buffer: water within 2 d of the inlet
            rel = state.pos - inf.a
            s = rel @ inf.tangent
            h = rel @ inf.normal
            m = (state.kind == FLUID) & (h < INFLOW_BUFFER * inf.d) & (h > -inf.d) & (s > 0) & \
                (s < inf.n_rows * inf.d)
            state.vel[m] = inf.U * inf.normal
        return state

    return hook


def append_fluid(state, pos: np.ndarray, ids: np.ndarray):
    """``state`` with fluid particles at ``pos`` (ids ``ids``, at rest, bulk, not isolated) added
    after the ones it has."""
    from ..state import PER_PARTICLE, ParticleState

    add = ParticleState(pos=pos, vel=np.zeros_like(pos), kind=np.full(len(pos), FLUID, np.int8), d=state.d,
                        id=ids)
    kw = {name: np.concatenate([getattr(state, name), getattr(add, name)]) for name in PER_PARTICLE}
    return ParticleState(d=state.d, t=state.t, step=state.step, removed=state.removed,
                         extra=dict(state.extra), **kw)


def make_sink(sc: Scene):
    """``f(state) -> mask`` of the fluid particles the sinks remove (None without sinks)."""
    if not sc.sinks:
        return None

    def sink(state):
        fl = state.kind == FLUID
        out = np.zeros(state.N, bool)
        p = state.pos
        for _, kind, pts in sc.sinks:
            if kind == "line":
                a, b = pts
                t = b - a
                L2 = float(t @ t)
                rel = p - a
                s = rel @ t / L2
                side = rel[:, 0] * t[1] - rel[:, 1] * t[0]       # > 0: right of a -> b
                out |= (s >= 0) & (s <= 1) & (side > 0)
            else:
                out |= inside_polygon(p, pts)
        return out & fl

    return sink


# --------------------------------------------------------------------------- the case
def file_defaults(raw: dict) -> dict:
    """The geometry file's [solver] values, under the explicit ones (the time loop's layering:
    defaults < geometry file < base < TOML < --set); ``geometry`` becomes an absolute path."""
    g = raw.get("geometry")
    if not g:
        return {}
    path = Path(str(g)).expanduser()
    sc = load_geometry(path)
    out = dict(sc.solver)
    out["geometry"] = str(path.resolve())
    raw["geometry"] = str(path.resolve())
    return out


def scene_of(cfg) -> Scene:
    if not cfg.geometry:
        raise UserError("The scene case needs a geometry file: give it with --geometry FILE.toml "
                        "('falling-water examples' lists the shipped ones and copies them).")
    return load_geometry(cfg.geometry)


def wall_polylines(sc: Scene, cfg) -> list:
    from ..io import Wall

    nl = cfg.n_wall + cfg.n_dummy
    out = []
    for w in sc.walls:
        face = _oriented(w)
        out.append(Wall(name=w.name, face=face, solid="right", thickness=nl * cfg.d,
                        polygon=solid_polygon(w, cfg.d, nl), velocity=_wall_velocity(sc, w)))
    return out


def _wall_velocity(sc: Scene, w: WallSpec) -> tuple[float, float]:
    """A piston's wall rises at discharge / width (or at the velocity its wall gives, which
    must agree with that to 1e-9); other walls move at their own ``velocity``."""
    for s in sc.sources:
        if s.kind == "piston" and s.wall == w.name:
            (xa, _), (xb, _) = w.face
            V = s.discharge / abs(xb - xa)
            if w.velocity != (0.0, 0.0):
                if w.velocity[0] != 0.0 or abs(w.velocity[1] - V) > 1e-9 * V:
                    raise UserError(f"Wall '{w.name}' moves at {list(w.velocity)} m/s, but source '{s.name}' "
                                    f"needs it to rise at {V:.6g} m/s (discharge / width); give one of them.")
                return w.velocity
            return (0.0, V)
    return w.velocity


def build(cfg: Config) -> CaseSetup:
    """The scene of ``cfg.geometry`` (module docstring), checked before anything is built."""

    sc = scene_of(cfg)
    check_scene(sc, cfg)
    d = cfg.d
    nl = cfg.n_wall + cfg.n_dummy
    groups, faces, solids = [], [], []
    for w in sc.walls:
        pos, kind = wall_particles(w, d, cfg.n_wall, cfg.n_dummy)
        groups.append((pos, kind, _wall_velocity(sc, w)))
        faces.append(_oriented(w))
        solids.append(solid_polygon(w, d, nl))
    fluid = []
    for name, poly in sc.fluids:
        cand = _region_lattice(poly, d)
        ok = np.ones(len(cand), bool)
        for face, solid in zip(faces, solids):
            ok &= ~inside_polygon(cand, solid)
            ok &= segment_distance(cand, face) >= 0.5 * d * (1 - 1e-6)
        fluid.append(cand[ok])
    fluid = np.concatenate(fluid) if fluid else np.zeros((0, 2))
    state = assemble(fluid, [g for g in groups if len(g[0])], d)
    inflows = make_inflows(sc, d, first_id=int(state.N))
    n_fluid = int(len(fluid))
    info = {"geometry": sc.path, "geometry_sha256": sc.sha256, "n_fluid": n_fluid,
            "n_wall": int(np.count_nonzero(state.kind == WALL)),
            "n_dummy": int(np.count_nonzero(state.kind == DUMMY)), "n_total": int(state.N),
            "n_walls": len(sc.walls), "n_sources": len(sc.sources), "n_sinks": len(sc.sinks)}
    for s in sc.sources:
        info[f"source_{s.name}_discharge"] = float(s.discharge if s.kind == "piston" else s.velocity * s.depth)

    def diagnostics(st) -> dict:
        supplied = sum(inf.supplied(st.t) for inf in inflows)
        return {"n_fluid": int(np.count_nonzero(st.kind == FLUID)), "supplied": int(supplied)}

    setup = CaseSetup(state=state, domain=tuple(sc.box), diagnostics=diagnostics, info=info,
                      walls=wall_polylines(sc, cfg))
    setup.sink = make_sink(sc)
    setup.step_hook = make_step_hook(inflows)
    return setup


def expected_dt(cfg, sc: Scene) -> float:
    """The time step the run starts from: the velocity bound with the fastest speed the
    scene can reach (free fall over its height, or an inflow's speed), and the viscous bound."""
    g = abs(cfg.g)
    H = sc.box[3] - sc.box[2]
    u = max([math.sqrt(2 * g * H)] + [s.velocity for s in sc.sources if s.kind == "inflow"])
    dt = min(cfg.dt_max, cfg.courant * cfg.d / max(u, 1e-12))
    if cfg.nu > 0:
        dt = min(dt, 0.2 * cfg.d ** 2 / cfg.nu)
    return dt


def finalize(out, cfg: Config, summary) -> str:
    """At the end: mass balance and the outflow's discharge over the second half of the run."""
    rows = summary.log
    if not rows:
        return ""
    first, last = rows[0], rows[-1]
    lines = []
    n0 = first.get("n_fluid", 0)
    sup = last.get("supplied", 0)
    lines.append(f"mass: {last.get('n_fluid')} fluid + {last['removed']} removed = "
                 f"{last.get('n_fluid', 0) + last['removed']}; initial {n0} + supplied {sup} = {n0 + sup}")
    t = np.array([r["t"] for r in rows])
    rem = np.array([r["removed"] for r in rows], float)
    half = t >= 0.5 * t[-1]
    if half.sum() >= 2 and t[half][-1] > t[half][0]:
        q = (rem[half][-1] - rem[half][0]) * cfg.d ** 2 / (t[half][-1] - t[half][0])
        lines.append(f"outflow discharge over [{t[half][0]:.3g}, {t[half][-1]:.3g}] s: {q:.4f} m^2/s")
    return "\n".join(lines)


# --------------------------------------------------------------------------- preview
def preview(geometry, out_png, sets=None) -> dict:
    """Draw the scene of ``geometry`` (walls, water, sources, sinks, particle count and the
    expected time step) to ``out_png`` without running anything; returns the figures."""
    from ..io import atomic_path
    from ..simulation import resolve_case_config
    from . import get_case

    mod = get_case("scene")
    cfg = resolve_case_config(mod, None, [f"geometry={geometry}"] + list(sets or []))
    out_png = Path(out_png)
    if out_png.suffix.lower() != ".png":
        raise UserError(f"The preview is a PNG; name it '{out_png.with_suffix('.png').name}'.")
    if not out_png.parent.is_dir():
        raise UserError(f"The folder '{out_png.parent}' does not exist; create it first.")
    setup = build(cfg)
    sc = scene_of(cfg)
    dt = expected_dt(cfg, sc)
    st = setup.state
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x0, x1, y0, y1 = sc.box
    w = 10.0
    h = max(3.0, min(12.0, w * (y1 - y0) / (x1 - x0)))
    fig, ax = plt.subplots(figsize=(w, h), dpi=110)
    ax.add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ls="--", lw=0.8, color="0.5"))
    for wall in setup.walls:
        ax.fill(wall.polygon[:, 0], wall.polygon[:, 1], facecolor="0.75", edgecolor="0.45", hatch="///",
                lw=0, zorder=1)     # hatched: the solid side
        ax.plot(wall.face[:, 0], wall.face[:, 1], color="0.25", lw=1.2, zorder=2)
    ms = max(0.3, 200.0 * cfg.d / (x1 - x0))
    for k, colour, label in ((FLUID, "tab:blue", "water"), (WALL, "0.35", "wall"), (DUMMY, "0.6", "dummy")):
        m = st.kind == k
        ax.plot(st.pos[m, 0], st.pos[m, 1], ".", ms=ms, color=colour, label=f"{label} ({int(m.sum())})", zorder=3)
    for s in sc.sources:
        if s.kind == "inflow":
            a, b = s.segment
            ax.plot(*np.array([a, b]).T, color="tab:green", lw=3, zorder=4)
            t = (b - a) / np.hypot(*(b - a))
            m = a + t * 0.5 * s.depth
            n = np.array([t[1], -t[0]]) * max(4 * cfg.d, 0.05 * (x1 - x0))
            ax.annotate("", m + n, m, arrowprops={"arrowstyle": "->", "color": "tab:green", "lw": 2},
                        zorder=5)             # the way the water enters
            ax.annotate(f"{s.name}: {s.velocity:g} m/s, {s.depth:g} m", a, color="tab:green", fontsize=8)
        else:
            wall = next(x for x in sc.walls if x.name == s.wall)
            ax.plot(*wall.face.T, color="tab:green", lw=3, zorder=4)
            ax.annotate(f"{s.name}: piston, {s.discharge:g} m^2/s", wall.face[0], color="tab:green", fontsize=8,
                        xytext=(0, -12), textcoords="offset points")
    for name, kind, pts in sc.sinks:
        p = pts if kind == "line" else np.vstack([pts, pts[:1]])
        ax.plot(p[:, 0], p[:, 1], color="tab:red", lw=2.5, zorder=4)
        ax.annotate(name, p[0], color="tab:red", fontsize=8)
    n_fluid = int(np.count_nonzero(st.kind == FLUID))
    ax.set_title(f"{Path(sc.path).name}: {st.N} particles ({n_fluid} water), d = {cfg.d:g} m, "
                 f"expected dt = {dt:.3g} s", fontsize=10)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right", fontsize=8, markerscale=max(1.0, 4 / ms))
    fig.tight_layout()
    with atomic_path(out_png) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return {"out": out_png, "particles": int(st.N), "fluid": n_fluid, "dt": dt}


# --------------------------------------------------------------------------- examples
def falling_water_geometry(preset: str = "quick") -> str:
    """The geometry file of the falling-water case's ``preset`` (TOML text): the same walls,
    water, piston and domain, so that ``run scene`` with it makes the same particles
    (``sim/scenes/falling_water_quick.toml`` is this text for ``quick``)."""
    from ..simulation import resolve_case_config
    from . import falling_water as fw

    cfg = resolve_case_config(fw, None, [f"preset={preset}"])
    d, nl = cfg.d, cfg.n_wall + cfg.n_dummy
    geo = fw.geometry(cfg)
    walls = fw.wall_polylines(cfg)
    face = geo.face
    up = face[1:][face[1:, 0] <= 1e-9 * d]         # the upstream face and the arcs up to the apex
    fluid = [[geo.x_tank0, geo.y_level0], [geo.x_tank0, geo.y_piston0], [geo.x_u, geo.y_piston0],
             *up.tolist(), [float(up[-1, 0]), geo.y_level0]]
    crest = fw.solid_polygon(geo, d, nl)
    box = [geo.x_tank0 - (nl + 2) * d, cfg.x_out, 0.0, geo.y_wall_top + 0.2]
    solver = {k: getattr(cfg, k) for k in ("d", "t_end", "output_dt", "dt_max", "sigma", "Tu")}
    def pts(a) -> str:
        return "[\n" + "".join(f"    [{float(x)!r}, {float(y)!r}],\n" for x, y in a) + "]"

    parts = [f'title = "the falling-water case\'s {preset} preset: a WES crest, a tank with a rising floor"',
             f"format = {GEOMETRY_FORMAT}", "", "[domain]", f"box = [{', '.join(repr(float(b)) for b in box)}]",
             "", "[solver]"]
    parts += [f"{k} = {v!r}" for k, v in solver.items()]
    tf = cfg.turbulence_forcing()
    parts += ["", "[turbulence]"] + [f"{k} = {float(v)!r}" for k, v in
                                     (("U", tf["U"]), ("length", tf["length"]), ("x_a", tf["x_a"]),
                                      ("y_b", tf["y_b"]), ("x_cut", tf["x_cut"]), ("top", tf["box"][3]))]
    for name, wface, layout, poly in (("crest", face, "layers", crest), ("left wall", walls[1].face, "lattice", None),
                                      ("piston", walls[2].face, "lattice", None)):
        parts += ["", "[[wall]]", f'name = "{name}"', 'solid = "right"', f'layout = "{layout}"',
                  f"face = {pts(wface)}"]
        if poly is not None:
            parts.append(f"polygon = {pts(poly)}")
        if name == "piston":
            parts.append(f"velocity = [0.0, {float(geo.V)!r}]")
    parts += ["", "[[fluid]]", 'name = "tank"', f"polygon = {pts(fluid)}",
              "", "[[source]]", 'name = "supply"', 'kind = "piston"', 'wall = "piston"', f"discharge = {cfg.q!r}",
              "", "[[sink]]", 'name = "outflow"', 'kind = "line"',
              f"points = {pts([[box[0], 0.0], [box[1], 0.0]])}", ""]
    head = (f"# Geometry file of the falling-water case's '{preset}' preset: `falling-water run scene\n"
            f"# --geometry THIS --out RUN` makes the particles of `falling-water run falling_water`.\n"
            f"# Written by sim.cases.scene.falling_water_geometry('{preset}'); metres, y up.\n")
    return head + "\n".join(parts)


def shipped_scenes() -> list[Path]:
    """The geometry files that ship with the toolkit (``sim/scenes/*.toml``), by name: where
    ``falling-water examples`` lists and copies them from, in a clone or a pip install."""
    from importlib.resources import files

    return sorted(Path(str(files("sim") / "scenes")).glob("*.toml"))
