"""Reading particle snapshots for the picture: this toolkit's own and others'.

:func:`load_particles` returns a dict with the snapshot keys of :mod:`sim.io`
(``pos``, ``vel``, ``kind``, ``label``, ``id``, ``iso_age``, ``d``, ``t``, ...)
from any of

* ``.npz`` -- this toolkit's snapshot (:func:`sim.io.read_snapshot`);
* ``.vtu`` -- this toolkit's VTU (point data ``id``, ``velocity``, ``p``,
  ``n``, ``kind``, ``label``, ``iso_age``) or another solver's VTU of points
  (:func:`sim.io.read_vtu`);
* ``.csv`` (or ``.txt``) -- a table with a header line, comma separated (or
  separated by white space when the header has no comma).

Accepted columns / point-data names (case does not matter)
-----------------------------------------------------------
=================  ==========================================================
field              CSV columns; VTU point data
=================  ==========================================================
position (m)       ``x``, ``y`` (``z`` ignored); ``Points:0``, ``Points:1``
                   (ParaView export); in a VTU the points themselves
velocity (m/s)     ``vx``, ``vy`` | ``u``, ``v`` | ``vel_x``, ``vel_y`` |
                   ``velocity_x``, ``velocity_y`` | ``velocity:0``,
                   ``velocity:1``; VTU vectors ``velocity``, ``vel``, ``v``, ``U``
fluid/wall flag    ``kind`` or ``type`` (this toolkit's codes: 0 fluid, 1 wall,
                   2 dummy) | ``fluid`` or ``is_fluid`` (non-zero: fluid, zero:
                   wall) | ``wall`` or ``is_wall`` (non-zero: wall)
label              ``label`` (0 bulk, 1 surface, 2 isolated, -1 non-fluid)
others             ``id``, ``iso_age`` (s), ``p`` (Pa), ``n``
=================  ==========================================================

Missing fields: no velocity -> zeros; no flag -> every particle is fluid; no
``id`` -> ``0..N-1`` in file order; no ``iso_age`` -> 0; no ``d`` (VTU, CSV)
-> the ``d`` argument, else the median nearest-neighbour distance of the
particles (:func:`estimate_d`); no labels -> :func:`mistviz.classify.classify`
(the solver's own classifier, ``sim.classify.classify_particles``).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np

from sim.errors import UserError
from sim.io import FLAG_NAMES, kind_from_flag
from sim.state import BULK, FLUID, ISOLATED, NONFLUID

_VEL_COLS = (("vx", "vy"), ("u", "v"), ("vel_x", "vel_y"), ("velocity_x", "velocity_y"),
             ("velocity:0", "velocity:1"), ("vel:0", "vel:1"))
_POS_COLS = (("x", "y"), ("points:0", "points:1"), ("pos_x", "pos_y"))


def estimate_d(pos: np.ndarray) -> float:
    """Particle diameter as the median nearest-neighbour distance (m)."""
    from scipy.spatial import cKDTree

    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    if len(pos) < 2:
        raise UserError("Cannot estimate the particle diameter from fewer than two particles; pass d.")
    dist, _ = cKDTree(pos).query(pos, k=2)
    d = float(np.median(dist[:, 1]))
    if not d > 0:
        raise UserError("The particles sit on top of each other, so d cannot be estimated; pass d.")
    return d


def _read_csv(path: Path) -> dict[str, Any]:
    try:
        with open(path, newline="") as fh:
            header = fh.readline()
            if "," in header:
                names = next(csv.reader([header]))
                delim = ","
            else:
                names = header.split()
                delim = None
            table = np.loadtxt(fh, delimiter=delim, ndmin=2, dtype=np.float64)
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise UserError(f"'{path}' is not a numeric CSV table with a header line ({exc}); "
                        f"check the file.") from None
    names = [n.strip().strip('"').lower() for n in names]
    if table.size == 0:
        raise UserError(f"'{path}' holds no particles; check the file.")
    if table.shape[1] != len(names):
        raise UserError(f"'{path}' has {len(names)} header names but {table.shape[1]} columns; fix the header.")
    cols = {n: table[:, i] for i, n in enumerate(names)}
    out: dict[str, Any] = {}
    for a, b in _POS_COLS:
        if a in cols and b in cols:
            out["pos"] = np.column_stack([cols[a], cols[b]])
            break
    else:
        raise UserError(f"'{path}' has no position columns (x, y); name them x and y.")
    for a, b in _VEL_COLS:
        if a in cols and b in cols:
            out["vel"] = np.column_stack([cols[a], cols[b]])
            break
    for name in FLAG_NAMES:
        if name in cols:
            out["kind"] = kind_from_flag(name, cols[name], path)
            break
    for name in ("id", "label", "iso_age", "p", "n", "d", "t"):
        if name in cols:
            out[name] = cols[name] if name not in ("d", "t") else float(cols[name][0])
    return out


def complete_snapshot(data: dict[str, Any], *, d: float | None = None, source: str = "the snapshot"
                      ) -> dict[str, Any]:
    """Fill the snapshot keys a renderer needs into a copy of ``data``.

    ``pos`` is required; the rest is filled as listed in the module docstring.
    Labels are computed (with ``n``) when ``label`` is absent or marks a
    fluid particle as non-fluid.
    """
    if "pos" not in data:
        raise UserError(f"{source} has no particle positions ('pos'); check the file.")
    out = dict(data)
    pos = np.ascontiguousarray(np.asarray(data["pos"], dtype=np.float64))
    if pos.ndim != 2 or pos.shape[1] < 2 or len(pos) == 0:
        raise UserError(f"{source} must hold positions of shape (N, 2); check the file.")
    pos = np.ascontiguousarray(pos[:, :2])
    if not np.isfinite(pos).all():
        raise UserError(f"{source} has non-finite particle positions; check the file.")
    N = len(pos)
    out["pos"] = pos

    def arr(name, dtype, default):
        v = data.get(name)
        if v is None:
            return default
        v = np.asarray(v, dtype=dtype)
        if v.shape[0] != N:
            raise UserError(f"{source}: '{name}' has {v.shape[0]} rows for {N} particles; check the file.")
        return v

    out["vel"] = arr("vel", np.float64, np.zeros((N, 2))).reshape(N, -1)[:, :2]
    out["kind"] = arr("kind", np.int8, np.full(N, FLUID, dtype=np.int8)).reshape(N)
    out["id"] = arr("id", np.int64, np.arange(N, dtype=np.int64)).reshape(N)
    out["iso_age"] = np.nan_to_num(arr("iso_age", np.float64, np.zeros(N)).reshape(N), nan=0.0)
    out["p"] = arr("p", np.float64, np.zeros(N)).reshape(N)
    out["t"] = float(data.get("t", 0.0))
    if data.get("d") is not None and d is None:
        d = float(data["d"])
    out["d"] = float(d) if d is not None else estimate_d(pos[out["kind"] == FLUID] if
                                                          np.count_nonzero(out["kind"] == FLUID) > 1 else pos)
    if not out["d"] > 0:
        raise UserError(f"{source}: the particle diameter d must be positive; pass d.")
    label = data.get("label")
    fluid = out["kind"] == FLUID
    if label is not None:
        label = np.asarray(label, dtype=np.int8).reshape(-1)
    if (label is None or len(label) != N or np.any(label[fluid] < BULK) or np.any(label[fluid] > ISOLATED)):
        from .classify import classify

        label, n = classify(pos, out["kind"], out["d"])
        out["label"] = np.asarray(label, dtype=np.int8)
        out["n"] = np.asarray(n, dtype=np.float64)
        out["labels_computed"] = True
    else:
        out["label"] = np.where(fluid, label, NONFLUID).astype(np.int8)
        out["n"] = arr("n", np.float64, np.zeros(N)).reshape(N)
        out["labels_computed"] = False
    return out


def load_particles(path: str | Path, *, d: float | None = None) -> dict[str, Any]:
    """Read one snapshot of particles for rendering.

    Parameters
    ----------
    path : ``.npz`` (this toolkit), ``.vtu`` or ``.csv`` (module docstring).
    d : particle diameter (m) for files that do not store it; None estimates
        it from the median nearest-neighbour distance.

    Returns
    -------
    dict with ``pos`` (N, 2), ``vel`` (N, 2), ``kind``, ``label``, ``id``,
    ``iso_age``, ``p``, ``n``, ``d``, ``t`` and any other stored keys;
    ``labels_computed`` tells whether the labels came from the classifier.

    Raises
    ------
    UserError for a missing, unreadable or incomplete file.
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"Particle file '{path}' does not exist; check the path.")
    ext = path.suffix.lower()
    if ext == ".npz":
        from sim.io import read_snapshot

        data = read_snapshot(path)
    elif ext == ".vtu":
        from sim.io import read_vtu

        data = read_vtu(path)
    elif ext in (".csv", ".txt"):
        data = _read_csv(path)
    else:
        raise UserError(f"'{path}' is not a particle file this toolkit reads; give a .npz, .vtu or .csv file.")
    return complete_snapshot(data, d=d, source=f"'{path}'")
