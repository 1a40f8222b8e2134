"""Run-folder writer AND reader: the contract between `sim` and `mistviz`.

Every file of a run folder is written and read here (the mist clouds'
``mist.npz`` by :mod:`sim.mist.io`, its own format), so that a picture needs
nothing of the solver: :mod:`mistviz` reads run folders only through this
module.

Run folder layout (file, what it holds, writer / reader)
---------------------------------------------------------
``frame_NNNNN.npz``  one snapshot per output time, numbered from 0 in time order
                     (format below); :func:`write_snapshot` / :func:`read_snapshot`,
                     :func:`list_frames`, :func:`frame_times`
``frame_NNNNN.vtu``  the same particles as a VTK unstructured grid of vertices;
                     :func:`write_vtu` / :func:`read_vtu` (which also reads other
                     solvers' VTU files of points)
``series.pvd``       the VTU files with their times (ParaView, ``pyvista.read``);
                     :func:`write_pvd`
``run.toml``         the resolved parameters of the run, flat ``NAME = VALUE``
                     lines (``info_*`` keys: what the case and the toolkit add);
                     :class:`RunWriter` / :func:`read_run_toml`
``log.jsonl``        one JSON line per output: t, step, dt, wall_s, n_particles,
                     n_fluid, removed, ppe_iters (plus case diagnostics);
                     :class:`RunWriter` / :func:`read_log`
``walls.json``       the case's solid walls as polylines (format below);
                     :func:`write_walls` / :func:`read_walls`
``breakup.json``     the breakup point of a falling jet (:mod:`sim.breakup`), an
                     object of :data:`BREAKUP_KEYS`: ``x``, ``y`` (m), ``U_s``
                     (m/s), ``theta`` (deg below the horizontal), ``x_fws`` (m),
                     ``t_window`` ([t0, t1] s), ``n_events``, ``n_births``,
                     ``method``, ``n_splash``, ``n_splash_events`` and
                     ``pool_level`` (a plunge pool's splashes, counted apart;
                     null without a pool), ``model`` (what gave ``x_fws``),
                     ``w_events`` and ``resolved`` (the particles' estimate
                     where the nappe model placed the point); :func:`write_breakup_json` /
                     :func:`read_breakup_json`
``nappe.json``       the sub-particle nappe model of a falling jet (:mod:`sim.nappe`:
                     spread, core, aeration, breakup length and spray per station
                     along the nappe; format below); :func:`write_nappe_json` /
                     :func:`read_nappe_json`
``checkpoint.npz``   the state to resume from; :func:`write_checkpoint` /
                     :func:`read_checkpoint`
``mist.npz``         the SPS mist clouds; :func:`sim.mist.io.write_mist` /
                     :func:`sim.mist.io.read_mist`

A reader takes a run folder as a :class:`RunFolder`: its frames, one of them
by number or ``"last"``, and each file above through its reader.

Snapshot format (``format_version = 1``), keys of the ``.npz``
----------------------------------------------------------------
=============  ==========  =======  ===========================================
key            dtype       shape    meaning (unit)
=============  ==========  =======  ===========================================
format_version int64       ()       1
t              float64     ()       simulated time (s)
step           int64       ()       time step count
d              float64     ()       particle diameter (m)
removed        int64       ()       fluid particles removed so far (left domain)
id             int64       (N,)     particle id, the same in every frame
pos            float64     (N, 2)   position (m), x horizontal, y up
vel            float64     (N, 2)   velocity (m/s)
p              float64     (N,)     pressure (Pa)
p_ppe          float64     (N,)     pressure solve before clipping (Pa): warm start
n              float64     (N,)     particle number density (dimensionless)
kind           int8        (N,)     0 fluid, 1 wall, 2 dummy
label          int8        (N,)     0 bulk, 1 surface, 2 isolated, -1 non-fluid
iso_age        float64     (N,)     time since isolation (s), 0 if not isolated
iso_t0         float64     (N,)     time the particle became isolated (s), NaN
iso_pos        float64     (N, 2)   place it became isolated (m), NaN
=============  ==========  =======  ===========================================

Walls file ``walls.json`` (``format_version = 1``), written once at the start of a run
----------------------------------------------------------------------------------------
The case's solid walls as 2D polylines, for pictures of the structure
(``mistviz.geometry.structure``); a JSON object:

==============  =============================================================
key             meaning (unit)
==============  =============================================================
format_version  1
units           "m"
ground_y        level of the ground for pictures (m): the outflow level where
                fluid is removed, or the walls' lowest point when that lies
                higher (a tank standing on the ground)
outflow_y       lower edge of the domain: fluid below it is removed (m)
walls           list of walls, each an object:
  name          what the wall is ("crest", "left wall", "piston", "tank")
  face          [[x, y], ...] the wall's fluid-side face as a polyline, in order
  solid         "right" or "left": the side of the face the solid lies on,
                looking along the polyline
  thickness     depth of the wall particle layers behind the face (m)
  polygon       [[x, y], ...] the solid body as a closed polygon
                (counter-clockwise, first point not repeated); it covers the
                wall particles and may reach beyond them where the structure
                goes on in a picture (a tank wall down to the ground)
  velocity      [vx, vy] (m/s): the wall at time t lies at its points plus
                velocity * t (a piston); [0, 0] for a fixed wall
==============  =============================================================

:func:`write_walls` and :func:`read_walls` are the writer and the reader;
:class:`Wall` is one wall.

Nappe file ``nappe.json`` (``format_version = 1``), written at the end of a falling-water run
----------------------------------------------------------------------------------------------
The sub-particle nappe model (:mod:`sim.nappe`, the laws there) over the
averaging window: the sources of the mist and of the white water in the
pictures. A JSON object; lengths in m, speeds in m/s, angles in degrees
below the horizontal; null where a value does not exist (no breakup at
``Tu = 0``):

==============  =============================================================
key             meaning (unit)
==============  =============================================================
format_version  1
model           the laws, in words
t_window        [t0, t1] averaging window (s)
d               particle diameter of the run (m)
issuance        the nappe leaving the crest edge: ``x``, ``y`` (the edge, m),
                ``V_i`` (mean speed), ``theta_i``, ``q_i`` (unit discharge,
                m^2/s), ``B_i`` (thickness q_i / V_i), ``F_i`` (Froude
                number), ``Tu`` (the run's intensity, relative to
                ``U_ref``, m/s, its critical velocity), ``Tu_i`` (the
                issuance intensity the laws take, Tu U_ref / V_i),
                ``Tu_resolved`` (rms velocity of the frames there over V_i),
                ``n_samples``
constants       the model's constants (:class:`sim.nappe.NappeConfig`) and
                ``C_edge`` (0.9, the void fraction of a face's outer edge)
breakup         ``L_b`` (fall from the edge to the core's end), ``x_fws``
                (its arc length along the nappe from the edge), ``x``, ``y``
                (the point), ``U`` (speed there), ``theta`` (direction),
                ``within_resolved`` (false: on the free-fall continuation
                beyond the resolved nappe), ``s_resolved`` (arc length of the
                resolved nappe), ``lands_whole`` (the point lies below the
                level ``y_land`` the nappe lands on, the pool's surface or the
                outflow level: the core outlasts the scene's fall) and
                ``landing`` (then ``x``, ``y``, ``s``, ``U``, ``h`` where the
                intact nappe meets that level, else null), ``Tu_star`` (Castillo et al.'s nappe
                parameter from q) and ``L_b_Tu_star`` (the length it gives)
spectrum        the shed drops and ligaments: ``distribution``, ``d95``,
                ``MMD``, ``SMD`` (m), ``s_ln`` (std of ln D in volume),
                ``v_mean`` (mean drop volume, m^3), ``eps`` (m^2/s^3),
                ``d95_hinze`` (Hinze's size before the bound d95 <= B_i);
                null at Tu = 0
stations        columns of equal length K, one entry per station along the
                nappe, every ``ds`` of arc length from the crest edge:
  s             arc length from the crest edge (m)
  x, y          the time-mean centreline (m)
  tx, ty        unit tangent (downstream); the normal to the upper (front)
                face is (-ty, tx), to the lower (back) face (ty, -tx)
  h             fall below the edge (m)
  V             speed sqrt(V_i^2 + 2 g h) (m/s)
  B_g           water thickness q_i / V (m)
  xi            outward spread of each face beyond B_g / 2 (m)
  b_core        non-aerated core thickness, centred on the centreline (m)
  a_top         aerated thickness of the upper face: core edge to outer
  a_bottom      edge (C = 0.9), and of the lower face (m)
  y50, w        void-fraction profile: at distance n from the centreline
                C = 0 for abs(n) < b_core / 2, else (1 + erf((abs(n) - y50)
                / w)) / 2 (m; w = 0: a sharp face at y50)
  y90           outer edge of each face, C = 0.9 (m from the centreline)
  water_ratio   water the profile holds over the water outside the core (1)
  q_spray       water flux beyond y90 of one face (m^2/s per unit span)
  spray_rate    d q_spray / ds, one face (m/s: m^3/s per m of span and m
                along the nappe)
  drop_rate     spray_rate over the mean drop volume (drops / (m^2 s))
==============  =============================================================

:func:`write_nappe_json` and :func:`read_nappe_json` are the writer and the
reader.

Every file is written to a temporary name in the same folder and renamed, so a
reader never sees a half-written file and a killed run leaves only whole ones.
"""

from __future__ import annotations

import errno
import functools
import hashlib
import json
import math
import os
import re
import tempfile
import xml.etree.ElementTree as ET
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import UserError
from .state import PER_PARTICLE, ParticleState

FORMAT_VERSION = 1
SCALARS = {"t": np.float64, "step": np.int64, "d": np.float64, "removed": np.int64}


def loads_json(text: str) -> Any:
    """``json.loads`` whose nesting beyond Python's recursion limit is a ``json.JSONDecodeError``
    (a file nested a few thousand deep would otherwise end the command in a ``RecursionError``),
    so that the caller's sentence for a damaged file names it."""
    try:
        return json.loads(text)
    except RecursionError:
        raise json.JSONDecodeError("nested too deeply", text[:0], 0) from None


def loads_toml(text: str) -> dict:
    """``tomllib.loads`` whose nesting beyond Python's recursion limit is a ``TOMLDecodeError``
    (as :func:`loads_json`)."""
    import tomllib

    try:
        return tomllib.loads(text)
    except RecursionError:
        raise tomllib.TOMLDecodeError("arrays or tables nested too deeply") from None


@contextmanager
def atomic_path(path: str | Path, suffix: str | None = None):
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    On an exception the temporary file is removed and ``path`` is untouched.
    """
    path = Path(path)
    suffix = suffix if suffix is not None else path.suffix
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".tmp" + suffix, dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write_text_atomic(path: str | Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def snapshot_dict(state: ParticleState) -> dict[str, np.ndarray]:
    out = {"format_version": np.int64(FORMAT_VERSION)}
    for k, dt in SCALARS.items():
        out[k] = dt(getattr(state, k))
    for name, (dtype, _) in PER_PARTICLE.items():
        out[name] = np.asarray(getattr(state, name), dtype=dtype)
    return out


#: zlib level of the frames: 1 writes a dam-break frame at d = 1.5 cm in 22 ms against the default 6's
#: 33 ms, 2 % larger (the float fields hardly compress at any level)
FRAME_ZLIB_LEVEL = 1


def _write_npz(fh, data: dict, compress: bool) -> None:
    """``data`` as an ``.npz`` (what ``np.savez_compressed`` writes, at :data:`FRAME_ZLIB_LEVEL`; stored
    uncompressed without ``compress``): ``np.load`` reads either."""
    import zipfile

    how = dict(compression=zipfile.ZIP_DEFLATED, compresslevel=FRAME_ZLIB_LEVEL) if compress else {}
    with zipfile.ZipFile(fh, "w", allowZip64=True, **how) as zf:
        for key, val in data.items():
            with zf.open(key + ".npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(val), allow_pickle=False)


def write_snapshot(path: str | Path, state: ParticleState, *, compress: bool = True, **extra: np.ndarray) -> None:
    """Write one snapshot ``.npz`` atomically (format in the module docstring).

    ``extra`` arrays are stored beside the standard keys (case diagnostics);
    ``compress=False`` stores the arrays as they are (the checkpoint, which
    the next output replaces: a tenth of the time, twice the bytes).
    """
    data = snapshot_dict(state)
    data.update({k: np.asarray(v) for k, v in extra.items()})
    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as fh:
            _write_npz(fh, data, compress)


def read_snapshot(path: str | Path, fields: tuple[str, ...] | None = None) -> dict[str, Any]:
    """Read a snapshot ``.npz`` into a dict of arrays (scalars as Python numbers).

    ``fields``: read only these arrays (those the file holds), besides ``pos`` and
    ``format_version``, which are always read and checked; None: all of them.

    Raises :class:`UserError` for a missing file, a file that is not a
    snapshot, or a newer ``format_version``.
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"Snapshot '{path}' does not exist; check the run folder and frame number.")
    want = None if fields is None else {"pos", "format_version", *fields}
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files if want is None or k in want}
    except Exception as exc:  # noqa: BLE001 - any read failure is a bad file
        raise UserError(f"'{path}' is not a readable snapshot ({exc}); re-run the simulation.") from None
    if "pos" not in data or "format_version" not in data:
        raise UserError(f"'{path}' is not a snapshot of this toolkit (no 'pos' or 'format_version').")
    if data["format_version"].dtype.kind not in "iu" or data["format_version"].shape != ():
        raise UserError(f"'{path}' has a bad 'format_version'; it is not a valid snapshot.")
    if int(data["format_version"]) > FORMAT_VERSION:
        raise UserError(f"'{path}' has format_version {int(data['format_version'])}, newer than "
                        f"this toolkit reads ({FORMAT_VERSION}); upgrade the toolkit.")
    for k in SCALARS:
        if k in data:
            v = data[k]
            if v.shape != () or v.dtype.kind not in "iuf" or not np.isfinite(v):
                raise UserError(f"'{path}' has a bad '{k}' (a {v.dtype} {v.shape}: {v!s:.40}); "
                                f"it is not a valid snapshot: re-run the simulation.")
            data[k] = v.item()
    if "d" in data and not data["d"] > 0:
        raise UserError(f"'{path}' has d = {data['d']}; it is not a valid snapshot: re-run the simulation.")
    _check_particle_arrays(path, data)
    data["format_version"] = int(data["format_version"])
    return data


#: the largest coordinate (m) a snapshot may hold: a kilometre scene is the most any case builds,
#: and 1e300 overflowed the neighbour search's squared distances into a traceback
MAX_COORDINATE = 1e6


def _check_particle_arrays(path: Path, data: dict) -> None:
    """Every per-particle array of a snapshot has the documented kind, shape and length
    (:data:`sim.state.PER_PARTICLE`), finite positions and velocities, positions within
    :data:`MAX_COORDINATE`. One sentence naming the array, before anything uses it."""
    pos = data["pos"]
    if pos.ndim != 2 or pos.shape[1:] != (2,) or pos.dtype.kind != "f":
        raise UserError(f"'{path}': 'pos' is a {pos.dtype} array of shape {pos.shape}, not (N, 2) floats; "
                        f"it is not a valid snapshot: re-run the simulation.")
    n = len(pos)
    for name, (dtype, shape) in PER_PARTICLE.items():
        if name not in data:
            continue
        a = data[name]
        kind_ok = a.dtype.kind in ("f" if np.dtype(dtype).kind == "f" else "iu")
        if not kind_ok or a.shape != (n, *shape):
            want = "floats" if np.dtype(dtype).kind == "f" else "integers"
            raise UserError(f"'{path}': '{name}' is a {a.dtype} array of shape {a.shape}, not {(n, *shape)} "
                            f"{want}; it is not a valid snapshot: re-run the simulation.")
        if name in ("pos", "vel") and not np.isfinite(a).all():     # iso_t0, iso_pos: NaN = never isolated
            raise UserError(f"'{path}': '{name}' holds NaN or infinite values; it is not a valid snapshot "
                            f"(a run that diverged keeps its last good state in last_good.npz).")
    if n and np.abs(pos).max() > MAX_COORDINATE:
        raise UserError(f"'{path}': a position lies {np.abs(pos).max():.3g} m from the origin, beyond "
                        f"{MAX_COORDINATE:g} m; it is not a valid snapshot: re-run the simulation.")


def require_fields(path: str | Path, data: dict, names: tuple[str, ...], what: str) -> None:
    """One sentence when the snapshot ``data`` read from ``path`` lacks a field that ``what``
    (a command) needs, naming the fields (a foreign or minimal snapshot)."""
    missing = [k for k in names if k not in data]
    if missing:
        raise UserError(f"'{path}' has no {', '.join(repr(k) for k in missing)}, which {what} needs; "
                        f"give a frame written by 'falling-water run'.")


CHECKPOINT_VERSION = 2
CHECKPOINT_FILE = "checkpoint.npz"
#: parameters a resumed run may change: the end time and the size limits;
#: everything else fixes the result
RESUMABLE = ("t_end", "max_particles", "max_frames", "max_steps")


def config_hash(params: dict[str, Any]) -> str:
    """SHA-256 (hex) of the resolved parameters that fix a run's result.

    Every parameter but those in :data:`RESUMABLE`, as canonical JSON (sorted
    names, floats by ``repr``), so the same configuration always gives the
    same hash.
    """
    keep = {k: v for k, v in params.items() if k not in RESUMABLE}
    text = json.dumps(keep, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def write_checkpoint(path: str | Path, state: ParticleState, *, next_frame: int, case: str,
                     config_hash: str) -> None:
    """Write a checkpoint: a snapshot plus what a resume needs and checks.

    Extra keys beside the snapshot's: ``checkpoint_version`` (int64, 2),
    ``next_frame`` (int64, the number of the next frame to write), ``case``
    (str) and ``config_hash`` (str, :func:`config_hash` of the run's
    parameters).
    """
    write_snapshot(path, state, compress=False, next_frame=np.int64(next_frame), case=np.str_(case),
                   config_hash=np.str_(config_hash),
                   checkpoint_version=np.int64(CHECKPOINT_VERSION))


def read_checkpoint(path: str | Path, *, case: str, config_hash: str, n_frames: int,
                    frame_times: list[float] | None = None) -> tuple[ParticleState, int]:
    """Read and check a checkpoint before a resume changes anything.

    Parameters
    ----------
    path : the checkpoint file.
    case, config_hash : what the run folder's ``run.toml`` says; a checkpoint
        of another case or other parameters is refused.
    n_frames : the number of frames in the folder: the checkpoint's
        ``next_frame`` must lie in ``1..n_frames`` (frames from it on are
        replaced by the resume).
    frame_times : the times of those frames (``log.jsonl``); when given, the
        checkpoint's time must be the time of frame ``next_frame - 1``.

    Returns
    -------
    (state, next_frame). Raises :class:`UserError` (one sentence) for a
    checkpoint that is damaged, of another version, another case or other
    parameters, or that does not fit the frames.
    """
    path = Path(path)
    data = read_snapshot(path)
    fix = "start a new run in an empty folder"
    for key in ("checkpoint_version", "next_frame", "case", "config_hash"):
        if key not in data:
            raise UserError(f"Checkpoint '{path}' has no '{key}' (damaged, or written by an older "
                            f"version); it cannot be resumed: {fix}.")
    try:
        version = int(data["checkpoint_version"])
        next_frame = int(data["next_frame"])
        ck_case, ck_hash = str(data["case"]), str(data["config_hash"])
        d, t = float(data["d"]), float(data["t"])
    except (TypeError, ValueError):
        raise UserError(f"Checkpoint '{path}' holds a value of the wrong type; it is damaged: {fix}.") from None
    if version != CHECKPOINT_VERSION:
        raise UserError(f"Checkpoint '{path}' has version {version}, this toolkit resumes version "
                        f"{CHECKPOINT_VERSION}; finish it with the version that wrote it, or {fix}.")
    if ck_case != case:
        raise UserError(f"Checkpoint '{path}' belongs to a run of case '{ck_case}', not '{case}'; {fix}.")
    if ck_hash != config_hash:
        raise UserError(f"Checkpoint '{path}' was written with other parameters than the folder's "
                        f"run.toml, so it belongs to another run; {fix}.")
    if not 1 <= next_frame <= n_frames:
        raise UserError(f"Checkpoint '{path}' continues at frame {next_frame}, but the folder holds "
                        f"frames 0 to {n_frames - 1}; it does not belong to these frames: {fix}.")
    if not (math.isfinite(d) and d > 0 and math.isfinite(t) and t >= 0):
        raise UserError(f"Checkpoint '{path}' has d = {d} and t = {t}; it is damaged: {fix}.")
    if frame_times is not None and len(frame_times) >= next_frame:
        try:
            t_frame = float(frame_times[next_frame - 1])
        except (TypeError, ValueError):
            t_frame = float("nan")
        if not abs(t_frame - t) <= 1e-9 * max(1.0, abs(t)):
            raise UserError(f"Checkpoint '{path}' is at t = {t:.6g} s but frame {next_frame - 1} at "
                            f"t = {t_frame:.6g} s; they do not belong together: {fix}.")
    try:
        state = state_from_snapshot(data)
    except (TypeError, ValueError) as exc:
        raise UserError(f"Checkpoint '{path}' has a malformed array ({exc}); it is damaged: {fix}.") from None
    for name in ("pos", "vel", "p"):
        if not np.isfinite(getattr(state, name)).all():
            raise UserError(f"Checkpoint '{path}' holds NaN or infinite values in '{name}'; "
                            f"it is damaged: {fix}.")
    return state, next_frame


def state_from_snapshot(data: dict[str, Any]) -> ParticleState:
    """Rebuild a :class:`ParticleState` from :func:`read_snapshot` output."""
    kw = {name: data[name] for name in PER_PARTICLE if name in data}
    return ParticleState(d=float(data["d"]), t=float(data.get("t", 0.0)),
                         step=int(data.get("step", 0)), removed=int(data.get("removed", 0)), **kw)


def write_vtu(path: str | Path, state: ParticleState) -> None:
    """Write the particles as a VTU of vertex cells (z = 0) with all fields.

    The simulated time is stored as the field data array ``TimeValue``.
    """
    import pyvista as pv

    N = state.N
    pts = np.zeros((N, 3))
    pts[:, :2] = state.pos
    vel3 = np.zeros((N, 3))
    vel3[:, :2] = state.vel
    grid = pv.UnstructuredGrid({pv.CellType.VERTEX: np.arange(N, dtype=np.int64).reshape(-1, 1)}, pts)
    grid.point_data["id"] = state.id.astype(np.int64)
    grid.point_data["velocity"] = vel3
    grid.point_data["p"] = state.p
    grid.point_data["n"] = state.n
    grid.point_data["kind"] = state.kind.astype(np.int32)
    grid.point_data["label"] = state.label.astype(np.int32)
    grid.point_data["iso_age"] = state.iso_age
    grid.field_data["TimeValue"] = np.array([state.t])
    with atomic_path(path, suffix=".vtu") as tmp:
        grid.save(str(tmp), binary=True)


def write_pvd(path: str | Path, entries: list[tuple[float, str]]) -> None:
    """Write a ParaView collection listing ``(time, file)`` entries."""
    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    coll = ET.SubElement(root, "Collection")
    for t, fname in entries:
        ET.SubElement(coll, "DataSet", timestep=repr(float(t)), group="", part="0", file=fname)
    ET.indent(root)
    write_text_atomic(path, ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n")


#: point-data names of a fluid/wall flag in a particle file, in the order they are looked for
FLAG_NAMES = ("kind", "type", "fluid", "is_fluid", "wall", "is_wall")
#: point-data vectors taken as the velocity of a VTU, in the order they are looked for
VTU_VELOCITY = ("velocity", "vel", "v", "u")


def kind_from_flag(name: str, values: np.ndarray, path: str | Path) -> np.ndarray:
    """Kind codes (0 fluid, 1 wall, 2 dummy) from a flag column ``name`` of :data:`FLAG_NAMES`:
    ``kind``/``type`` hold the codes, ``fluid``/``is_fluid`` are non-zero for fluid,
    ``wall``/``is_wall`` non-zero for walls."""
    from .state import FLUID, WALL

    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if name in ("kind", "type"):
        k = np.rint(v).astype(np.int64)
        if not np.isin(k, (0, 1, 2)).all():
            raise UserError(f"Column '{name}' of '{path}' must hold 0 (fluid), 1 (wall) or 2 (dummy); "
                            f"use 'fluid' (1/0) or 'wall' (1/0) for other codes.")
        return k.astype(np.int8)
    if name in ("fluid", "is_fluid"):
        return np.where(v != 0, FLUID, WALL).astype(np.int8)
    return np.where(v != 0, WALL, FLUID).astype(np.int8)  # wall / is_wall


def read_vtu(path: str | Path) -> dict[str, Any]:
    """Read a VTU of particles: :func:`write_vtu`'s, or another solver's VTU of points.

    Returns the snapshot keys the file holds: ``pos`` (the points' x, y),
    ``vel`` (the first 2D-or-more point-data vector of :data:`VTU_VELOCITY`,
    names in any case), ``kind`` (from a flag of :data:`FLAG_NAMES`,
    :func:`kind_from_flag`), ``id``, ``label``, ``iso_age``, ``p``, ``n`` (point
    data of those names) and ``t`` (field data ``TimeValue``). A VTU stores no
    ``d``. Raises :class:`UserError` for a file that cannot be read or holds no
    points.
    """
    import meshio

    path = Path(path)
    try:
        mesh = meshio.read(str(path))
    except (Exception, SystemExit) as exc:  # noqa: BLE001 - meshio exits on some broken files
        raise UserError(f"'{path}' is not a readable VTU file ({exc or type(exc).__name__}); "
                        f"check the file.") from None
    pts = np.asarray(mesh.points, dtype=np.float64)
    if pts.ndim != 2 or len(pts) == 0:
        raise UserError(f"'{path}' holds no points; check the file.")
    pdata = {k.lower(): np.asarray(v) for k, v in mesh.point_data.items()}
    out: dict[str, Any] = {"pos": pts[:, :2].copy()}
    for name in VTU_VELOCITY:
        if name in pdata and pdata[name].ndim == 2 and pdata[name].shape[1] >= 2:
            out["vel"] = pdata[name][:, :2].astype(np.float64)
            break
    for name in FLAG_NAMES:
        if name in pdata:
            out["kind"] = kind_from_flag(name, pdata[name], path)
            break
    for name in ("id", "label", "iso_age", "p", "n"):
        if name in pdata and pdata[name].ndim == 1:
            out[name] = pdata[name]
    tv = mesh.field_data.get("TimeValue") if mesh.field_data else None
    if tv is not None and np.size(tv):
        out["t"] = float(np.asarray(tv).reshape(-1)[0])
    return out


def frame_name(index: int, ext: str = "npz") -> str:
    return f"frame_{index:05d}.{ext}"


_FRAME_RE = re.compile(r"frame_(\d{5,})\.npz")


def list_frames(run_dir: str | Path) -> list[Path]:
    """The snapshot files of a run folder in frame order.

    Frame numbers have at least five digits (``frame_00000.npz``; from
    100000 on, six and more), ordered by their number.
    """
    found = []
    for p in Path(run_dir).glob("frame_*.npz"):
        m = _FRAME_RE.fullmatch(p.name)
        if m:
            found.append((int(m.group(1)), p))
    return [p for _, p in sorted(found)]


def frame_times(frames: list[Path], *, check: bool = True) -> list[float]:
    """The time of each frame file; every array is read, so that a damaged frame
    (a bad checksum too) is a :class:`UserError` naming it. With ``check=False``
    only ``t`` is read (NaN for a frame without it), as a picture needs."""
    times = []
    for f in frames:
        if not check:
            with np.load(f, allow_pickle=False) as z:
                times.append(float(z["t"]) if "t" in z.files else math.nan)
            continue
        try:
            with np.load(f, allow_pickle=False) as z:
                for k in z.files:
                    z[k]
                t = float(z["t"])
            if not math.isfinite(t):
                raise ValueError("t is not finite")
        except Exception as exc:  # noqa: BLE001 - any read failure is a damaged frame
            raise UserError(f"Frame '{f}' is damaged ({type(exc).__name__}); the run cannot be continued "
                            f"past it: start a new run in an empty folder.") from None
        times.append(t)
    return times


def run_finished(folder: str | Path) -> bool:
    """Whether the run in ``folder`` reached its end time (``run.toml``'s ``t_end``
    in ``log.jsonl``) with its checkpoint written, and, for the falling-water
    case, wrote its ``breakup.json``."""
    folder = Path(folder)
    if not (folder / RUN_TOML).is_file() or not (folder / CHECKPOINT_FILE).is_file():
        return False
    params = read_run_toml(folder)
    t_end = params["t_end"]
    log = read_log(folder)
    done = bool(log) and log[-1]["t"] >= t_end - 1e-9 * max(1.0, t_end)
    return done and (params.get("case") != "falling_water" or (folder / BREAKUP_FILE).is_file())


RUN_TOML = "run.toml"


def read_run_toml(path: str | Path, *, missing_ok: bool = False) -> dict[str, Any]:
    """The parameters of a run: ``run.toml`` (a file, or a run folder holding one), as written
    by :class:`RunWriter` (flat ``NAME = VALUE`` lines, :func:`sim.config.to_toml`).

    ``missing_ok``: {} for a missing file instead of a :class:`UserError`. A file
    that is not UTF-8 TOML is a :class:`UserError`.
    """
    import tomllib

    path = Path(path)
    if path.is_dir() or path.suffix != ".toml":
        path = path / RUN_TOML
    if not path.is_file():
        if missing_ok:
            return {}
        raise UserError(f"'{path}' does not exist; it is written when a run starts (falling-water run).")
    try:
        return loads_toml(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise UserError(f"'{path}' is not a readable TOML file ({exc}); run the case again "
                        f"into an empty folder.") from None


BREAKUP_FILE = "breakup.json"
#: the keys of ``breakup.json``, in the order they are written
BREAKUP_KEYS = ("x", "y", "U_s", "theta", "x_fws", "t_window", "n_events", "n_births", "method", "n_splash",
                "n_splash_events", "pool_level", "model", "w_events", "resolved")
#: the keys a result may leave out (a case without a plunge pool), with what is written for them
BREAKUP_DEFAULTS = {"n_splash": 0, "n_splash_events": 0, "pool_level": None, "model": None, "w_events": None,
                    "resolved": None}
#: the keys a reader needs as finite numbers (the mist model's U_s, theta, x_fws; the point)
BREAKUP_NUMBERS = ("x", "y", "U_s", "theta", "x_fws")


def write_breakup_json(run_dir: str | Path, result: dict[str, Any]) -> Path:
    """Write ``run_dir/breakup.json`` atomically from a :func:`sim.breakup.compute_breakup`
    result (its :data:`BREAKUP_KEYS`); returns the path."""
    path = Path(run_dir) / BREAKUP_FILE
    out = {k: result.get(k, BREAKUP_DEFAULTS[k]) if k in BREAKUP_DEFAULTS else result[k] for k in BREAKUP_KEYS}
    write_text_atomic(path, json.dumps(_plain(out), indent=2) + "\n")
    return path


def read_breakup_json(path: str | Path, *, numbers: tuple[str, ...] = BREAKUP_NUMBERS) -> dict[str, Any]:
    """Read ``breakup.json`` (a file, or a run folder holding one).

    Returns the stored object; each key of ``numbers`` must be there as a
    finite number, and ``t_window``, where present, is a list of two numbers
    (else it is left out). Raises :class:`UserError`, naming the fix, for a
    missing file, one that is not a JSON object, or a missing or bad number.
    """
    path = Path(path)
    run_dir = path if path.is_dir() or path.suffix != ".json" else path.parent
    if path.is_dir() or path.suffix != ".json":
        path = path / BREAKUP_FILE
    if not path.is_file():
        raise UserError(f"'{path}' does not exist; run the falling_water case first "
                        f"(falling-water run falling_water --out {run_dir}).")
    try:
        data = loads_json(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UserError(f"'{path}' is not valid JSON ({exc}); run the falling_water case again.") from None
    if not isinstance(data, dict):
        raise UserError(f"'{path}' is not a JSON object; run the falling_water case again.")
    missing = [k for k in numbers if k not in data]
    if missing:
        raise UserError(f"'{path}' lacks {', '.join(missing)}; run the falling_water case again.")
    for k in numbers:
        v = data[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise UserError(f"'{path}' has {k} = {v!r}, not a finite number; run the falling_water "
                            f"case again (falling-water breakup {run_dir} writes the file anew).")
        data[k] = float(v)
    tw = data.get("t_window")
    if tw is not None and not (isinstance(tw, list) and len(tw) == 2
                               and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in tw)):
        del data["t_window"]
    return data


NAPPE_FILE = "nappe.json"
NAPPE_FORMAT_VERSION = 1
#: the top-level keys of ``nappe.json``, in the order they are written
NAPPE_KEYS = ("format_version", "model", "t_window", "d", "issuance", "constants", "breakup", "spectrum",
              "stations")
#: the station columns of ``nappe.json`` (the module docstring's table)
NAPPE_STATION_KEYS = ("s", "x", "y", "tx", "ty", "h", "V", "B_g", "xi", "b_core", "a_top", "a_bottom", "y50",
                      "w", "y90", "water_ratio", "q_spray", "spray_rate", "drop_rate")


def _plain(v):
    """JSON-ready: numpy scalars and arrays to Python, non-finite floats to null."""
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, np.ndarray):
        return [_plain(x) for x in v.tolist()]
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def write_nappe_json(run_dir: str | Path, nappe: dict[str, Any]) -> Path:
    """Write ``run_dir/nappe.json`` atomically from a :func:`sim.nappe.nappe_from_frames` result
    (the format of the module docstring); returns the path."""
    path = Path(run_dir) / NAPPE_FILE
    out = {k: nappe[k] for k in NAPPE_KEYS}
    out["stations"] = {k: nappe["stations"][k] for k in NAPPE_STATION_KEYS}
    write_text_atomic(path, json.dumps(_plain(out), indent=1) + "\n")
    return path


def read_nappe_json(path: str | Path) -> dict[str, Any]:
    """Read ``nappe.json`` (a file, or a run folder holding one): the stored object with the station
    columns as float64 arrays (null read as NaN).

    Raises :class:`UserError`, naming the fix, for a missing or unreadable file, another format
    version, a missing key or station columns of unequal length.
    """
    path = Path(path)
    if path.is_dir() or path.suffix != ".json":
        path = path / NAPPE_FILE
    fix = f"write it anew (falling-water nappe {path.parent})"
    if not path.is_file():
        raise UserError(f"'{path}' does not exist; {fix}.")
    try:
        data = loads_json(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UserError(f"'{path}' is not valid JSON ({exc}); {fix}.") from None
    if not isinstance(data, dict) or data.get("format_version") != NAPPE_FORMAT_VERSION:
        raise UserError(f"'{path}' is not a nappe.json of format {NAPPE_FORMAT_VERSION}; {fix}.")
    missing = [k for k in NAPPE_KEYS if k not in data]
    st = data.get("stations")
    if not missing and isinstance(st, dict):
        missing = [f"stations.{k}" for k in NAPPE_STATION_KEYS if k not in st]
    elif not missing:
        missing = ["stations"]
    if missing:
        raise UserError(f"'{path}' lacks {', '.join(missing)}; {fix}.")
    try:
        cols = {k: np.array([np.nan if v is None else v for v in st[k]], dtype=np.float64)
                for k in NAPPE_STATION_KEYS}
    except (TypeError, ValueError):
        raise UserError(f"'{path}' has a station column that is not a list of numbers; {fix}.") from None
    if len({len(c) for c in cols.values()}) != 1 or any(c.ndim != 1 for c in cols.values()):
        raise UserError(f"'{path}' has station columns of unequal length; {fix}.")
    data["stations"] = cols
    return data


def clean_temporaries(folder: str | Path) -> list[Path]:
    """Remove the hidden temporary files that :func:`atomic_path` leaves when a
    process is killed between writing and renaming (``.NAME.XXXX.tmp.EXT``).

    Returns the paths removed. Only call it on a folder that no other process
    is writing.
    """
    gone = []
    for p in Path(folder).glob(".*.tmp.*"):
        if p.is_file() and ".tmp." in p.name:
            try:
                p.unlink()
                gone.append(p)
            except OSError:
                pass
    return gone


#: the names of what a run and the commands after it write into a run folder (the temporaries of
#: :func:`atomic_path` included): what :func:`remove_run_folder` may delete, and nothing else
RUN_FOLDER_FILES = ("frame_*.npz", "frame_*.vtu", "series.pvd", "run.toml", "log.jsonl", "walls.json",
                    CHECKPOINT_FILE, "breakup.json", "nappe.json", "mist.npz", "last_good.npz", ".*.tmp.*")


def remove_run_folder(folder: str | Path) -> None:
    """Delete a run folder that the toolkit wrote, and nothing else.

    Checked before anything is deleted, each a :class:`UserError` (one
    sentence): the folder is a link, is not a folder, or holds anything but
    the files of :data:`RUN_FOLDER_FILES` (a sub-folder, a file of another
    name): a folder of photos given by mistake is left as it was.
    """
    import fnmatch

    folder = Path(folder)
    if folder.is_symlink():
        raise UserError(f"'{folder}' is a link, not a run folder; remove the link yourself or give the run "
                        f"folder itself.")
    if not folder.is_dir():
        raise UserError(f"'{folder}' is not a folder; give a run folder.")
    foreign = [p.name for p in folder.iterdir()
               if p.is_symlink() or not p.is_file() or not any(fnmatch.fnmatch(p.name, pat) for pat in RUN_FOLDER_FILES)]
    if foreign:
        raise UserError(f"'{folder}' holds {', '.join(sorted(foreign)[:3])}{' ...' if len(foreign) > 3 else ''}, "
                        f"which no run writes, so it is not deleted; remove it yourself or choose another "
                        f"--run folder.")
    for p in folder.iterdir():
        p.unlink()
    folder.rmdir()


def read_log(run_dir: str | Path) -> list[dict[str, Any]]:
    """The rows of ``log.jsonl`` (none when the file is missing); a damaged
    file is a :class:`UserError`.

    A last line without its newline that does not parse is the half of a row
    that a full disk or a kill cut off while it was appended: it is dropped
    with a warning (the frame it belonged to is then written again by a
    resume); damage anywhere else is refused."""
    p = Path(run_dir) / "log.jsonl"
    if p.is_symlink():
        raise UserError(f"'{p}' is a link; a run folder's log must be its own file: start a new run in an "
                        f"empty folder.")
    if not p.is_file():
        return []
    try:
        text = p.read_text(encoding="utf-8")
        lines = text.splitlines()
        if lines and not text.endswith("\n"):
            try:
                loads_json(lines[-1])
            except json.JSONDecodeError:
                import warnings

                warnings.warn(f"'{p}' ends in a torn line (a write cut off); it is left out.", stacklevel=2)
                lines = lines[:-1]
        rows = [loads_json(line) for line in lines if line.strip()]
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UserError(f"'{p}' is damaged ({type(exc).__name__}); the run cannot be continued from it: "
                        f"start a new run in an empty folder.") from None
    if not all(isinstance(r, dict) for r in rows):
        raise UserError(f"'{p}' is damaged (a line is not a record); start a new run in an empty folder.")
    return rows


@contextmanager
def run_folder_lock(out: str | Path):
    """Hold an exclusive lock on the run folder ``out`` while a run writes it.

    Two runs started into one folder would both write frames and log rows (22
    rows for 11 frames); the second is refused in one sentence instead. The
    lock is ``flock`` on the folder itself (no lock file to go stale), so a
    run killed in any way lets go of it with its process, as git's and
    SQLite's locks do. Where ``fcntl`` does not exist (not POSIX) runs are
    not locked.
    """
    try:
        import fcntl
    except ImportError:     # pragma: no cover - not POSIX
        yield
        return
    fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise UserError(f"Another run is writing '{out}' now; wait for it to end, or give this run "
                            f"another --out folder.") from None
        yield
    finally:
        os.close(fd)


def output_folder(path: str | Path, what: str = "output folder", *, parents: bool = True) -> Path:
    """Make (or check) a folder the toolkit writes into and return it: a real folder, never a link.

    Every writer that owns a folder (a run, a POV-Ray scene folder, a movie's frames, an export, a
    sweep, the mist's output, the demo) takes it from here, so that a link planted where the folder
    should be never carries its writes (and the deletes of its stale files) somewhere else; the
    folders above it may be links (an output tree on another disk). Files inside are written by
    temporary name and rename (:func:`atomic_path`), which replaces a planted link to a file rather
    than writing through it. A link, a file in the way or a folder that cannot be made is one
    sentence (:class:`UserError`).
    """
    path = Path(path)
    if path.is_symlink():
        raise UserError(f"The {what} '{path}' is a link; the toolkit writes only into a folder of its own: "
                        f"remove the link or choose another output.")
    if path.exists() and not path.is_dir():
        raise UserError(f"The {what} '{path}' is a file, not a folder; move it or choose another output.")
    try:
        path.mkdir(parents=parents, exist_ok=True)
    except OSError as exc:
        raise UserError(f"Cannot create the {what} '{path}' ({exc.strerror}); choose a writable output.") from None
    if path.is_symlink():       # made a link between the check and the mkdir
        raise UserError(f"The {what} '{path}' is a link; the toolkit writes only into a folder of its own: "
                        f"remove the link or choose another output.")
    return path


def prepare_run_dir(out: str | Path, *, resume: bool = False) -> Path:
    """Create (or check) a run folder that can be written to.

    A folder that already holds frames is refused unless ``resume`` is true,
    so that a new run never overwrites another run's snapshots.
    """
    out = output_folder(out, "run folder")
    if not os.access(out, os.W_OK | os.X_OK):
        raise UserError(f"The output folder '{out}' is not writable; choose another --out folder.")
    if not resume and list_frames(out):
        raise UserError(f"The output folder '{out}' already holds a run; choose an empty --out "
                        f"folder, or continue it with --resume.")
    for name in RUN_FILES:
        p = out / name
        if not p.is_symlink() and p.exists() and not p.is_file():    # a link is replaced, not written through
            what = "a folder" if p.is_dir() else "not a plain file"
            raise UserError(f"'{p}' is {what}, where a run writes its own {name}; move it away, or start "
                            f"the run in an empty folder.")
    return out


#: the files of its own a run writes into its folder (beside the frames): where one exists as a folder
#: (or a device, a pipe), the run is refused before it changes anything
RUN_FILES = ("checkpoint.npz", "log.jsonl", "run.toml", "series.pvd", "walls.json", "breakup.json",
             "nappe.json", "last_good.npz")


class RunWriter:
    """Writes a run folder: frames (npz + vtu), series.pvd, log.jsonl, run.toml.

    Parameters
    ----------
    out : the run folder (see :func:`prepare_run_dir`).
    params : resolved parameters, written once as ``run.toml``.
    vtu : also write a VTU per frame (default true).
    start_index : first frame number (for resume: the number of frames kept).
    kept_times : the times of those kept frames, when the caller has read them
        already (:func:`frame_times`); else they are read here.
    """

    def __init__(self, out: str | Path, params: dict[str, Any] | None = None, *,
                 vtu: bool = True, start_index: int = 0, kept_times: list[float] | None = None):
        from .config import to_toml

        self.out = Path(out)
        self.vtu = vtu
        self.index = start_index
        self.entries: list[tuple[float, str]] = []
        if start_index:
            # keep the pvd entries of the frames that survive
            kept = list_frames(self.out)[:start_index]
            times = frame_times(kept) if kept_times is None else kept_times
            self.entries = [(t, f.with_suffix(".vtu").name) for t, f in zip(times, kept)]
        # the rows of the kept frames only: a new run's folder may hold a stale log (or a link planted
        # as one, which the rename replaces without writing where it points)
        self._truncate_log(start_index)
        if params is not None:
            write_text_atomic(self.out / "run.toml", to_toml(params))

    def _truncate_log(self, keep: int) -> None:
        rows = read_log(self.out)[:keep] if keep else []
        write_text_atomic(self.out / "log.jsonl", "".join(json.dumps(r) + "\n" for r in rows))

    def write(self, state: ParticleState, log: dict[str, Any] | None = None,
              **extra: np.ndarray) -> Path:
        """Write the next frame and its log line; returns the npz path."""
        npz = self.out / frame_name(self.index, "npz")
        write_snapshot(npz, state, **extra)    # the frame itself first: a VTU never stands alone
        if self.vtu:
            vtu = self.out / frame_name(self.index, "vtu")
            write_vtu(vtu, state)
            self.entries.append((state.t, vtu.name))
            write_pvd(self.out / "series.pvd", self.entries)
        row = {"frame": self.index, "t": state.t, "step": state.step,
               "n_particles": state.N, "n_fluid": state.n_fluid, "removed": state.removed}
        row.update(log or {})
        line = (json.dumps(_jsonable(row)) + "\n").encode("utf-8")
        try:        # never through a link planted as the log (the one file appended, not renamed)
            fd = os.open(self.out / "log.jsonl", os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW, 0o666)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise UserError(f"'{self.out / 'log.jsonl'}' is a link; a run writes its log only into its own "
                                f"folder: remove the link or choose another --out.") from None
            raise
        with os.fdopen(fd, "wb") as fh:
            fh.write(line)
        self.index += 1
        return npz


def open_run(out: str | Path, params: dict[str, Any], *, case: str, config_hash: str, resume: bool,
             t_end: float, vtu: bool = True) -> tuple[RunWriter, ParticleState | None, list[dict[str, Any]]]:
    """The writer of the run folder ``out`` (made ready by :func:`prepare_run_dir`), and where a
    resume continues: ``(writer, state, log)``, ``state`` None for a new run.

    A resume of a run killed before its first checkpoint starts over (its frames and log are
    removed: they are this run's own). Otherwise everything is checked before anything is changed
    (:func:`read_checkpoint` against the configuration and the log, the kept frames whole, the
    geometry file unchanged since the run began, ``t_end`` not before the time reached); then the
    frames past the checkpoint and stray temporaries are removed, and ``log`` holds the rows of the
    frames kept.
    """
    out = Path(out)
    ck = out / CHECKPOINT_FILE
    if resume and not ck.is_file():
        resume = False      # killed before its first checkpoint: start over, the same run
        for f in list_frames(out):
            f.unlink()
            f.with_suffix(".vtu").unlink(missing_ok=True)
        for name in ("series.pvd", "log.jsonl"):
            (out / name).unlink(missing_ok=True)
    if not resume:
        clean_temporaries(out)
        return RunWriter(out, params, vtu=vtu), None, []
    # check everything before changing anything
    run = RunFolder(out)
    log = run.log()
    state, next_frame = read_checkpoint(ck, case=case, config_hash=config_hash, n_frames=len(run),
                                        frame_times=[r.get("t") for r in log])
    kept_times = frame_times(run.frames[:next_frame])    # the frames kept must be whole
    _check_resumable(run, params, state.t, t_end)
    if len(log) < next_frame:
        raise UserError(f"'{out}/log.jsonl' has {len(log)} rows for the {next_frame} frames the "
                        f"checkpoint continues from, so it is damaged; start a new run in an empty folder.")
    clean_temporaries(out)
    for f in run.frames[next_frame:]:
        f.unlink()
    for f in out.glob("frame_*.vtu"):        # also a VTU whose frame was never written
        if f.stem[6:].isdigit() and int(f.stem[6:]) >= next_frame:
            f.unlink()
    return RunWriter(out, params, vtu=vtu, start_index=next_frame, kept_times=kept_times), state, log[:next_frame]


def _check_resumable(run: "RunFolder", params: dict, t: float, t_end: float) -> None:
    """Refuse a resume that would not continue the run as it was: the geometry file edited
    since the run began (its sha256 in ``run.toml``; the new particles would break the mass
    balance), or a ``t_end`` before the time the run has reached (the summary and run.toml
    would then describe a run that never stopped there)."""
    prev = run.params()
    key = "info_geometry_sha256"
    if prev.get(key) and params.get(key) and prev[key] != params[key]:
        raise UserError(f"The geometry file {params.get('info_geometry', '')} has changed since the run in "
                        f"'{run.path}' began (sha256 {str(prev[key])[:12]}... then, {str(params[key])[:12]}... "
                        f"now); resume with the file as it was, or start a new run in another folder.")
    if t_end < t - 1e-12 * max(1.0, t):
        raise UserError(f"The run in '{run.path}' has reached t = {t:.6g} s, past t_end = {t_end:g} s; give "
                        f"--set t_end above {t:.6g} to continue it, or leave it as it is.")


def _jsonable(row: dict[str, Any]) -> dict[str, Any]:
    out = {}
    for k, v in row.items():
        if isinstance(v, np.generic):
            v = v.item()
        out[k] = v
    return out


# ---------------------------------------------------------------- walls file
WALLS_FILE = "walls.json"
WALLS_FORMAT_VERSION = 1


def _points(value, what: str, min_len: int) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise UserError(f"{what} must be a list of [x, y] pairs of numbers.") from None
    if a.ndim != 2 or a.shape[1] != 2 or len(a) < min_len or not np.isfinite(a).all():
        raise UserError(f"{what} must be at least {min_len} finite [x, y] pairs.")
    return a


def _ring_area(ring: np.ndarray) -> float:
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


@dataclass(frozen=True)
class Wall:
    """One solid wall of a case (the ``walls`` entries of ``walls.json``).

    Attributes
    ----------
    name : what the wall is.
    face : (K, 2) the fluid-side face polyline (m).
    solid : "right" or "left", the side of ``face`` the solid lies on.
    thickness : depth of the wall particle layers behind the face (m).
    polygon : (P, 2) the solid body, closed, stored counter-clockwise.
    velocity : (vx, vy) of a moving wall (m/s); its position at time ``t`` is
        its points plus ``velocity * t``.
    """

    name: str
    face: np.ndarray
    solid: str
    thickness: float
    polygon: np.ndarray
    velocity: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self):
        face = _points(self.face, f"The face of wall '{self.name}'", 2)
        poly = _points(self.polygon, f"The polygon of wall '{self.name}'", 3)
        if np.allclose(poly[0], poly[-1]):
            poly = poly[:-1]
        area = _ring_area(poly) if len(poly) >= 3 else 0.0
        if not abs(area) > 0:
            raise UserError(f"The polygon of wall '{self.name}' encloses no area; check its points.")
        if area < 0:
            poly = poly[::-1].copy()
        if self.solid not in ("right", "left"):
            raise UserError(f"Wall '{self.name}': solid must be 'right' or 'left', not {self.solid!r}.")
        vel = tuple(float(v) for v in np.asarray(self.velocity, dtype=np.float64).reshape(-1))
        if len(vel) != 2 or not all(np.isfinite(vel)):
            raise UserError(f"Wall '{self.name}': velocity must be two finite numbers [vx, vy].")
        if not (np.isfinite(self.thickness) and self.thickness >= 0):
            raise UserError(f"Wall '{self.name}': thickness must be a non-negative number of metres.")
        object.__setattr__(self, "face", face)
        object.__setattr__(self, "polygon", poly)
        object.__setattr__(self, "velocity", vel)
        object.__setattr__(self, "thickness", float(self.thickness))

    def at(self, t: float) -> "Wall":
        """The wall at time ``t`` (s): moved by ``velocity * t``."""
        shift = np.asarray(self.velocity) * float(t)
        if not shift.any():
            return self
        return Wall(self.name, self.face + shift, self.solid, self.thickness, self.polygon + shift,
                    self.velocity)

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "face": self.face.tolist(), "solid": self.solid,
                "thickness": self.thickness, "polygon": self.polygon.tolist(),
                "velocity": list(self.velocity)}


def ground_level(walls: list[Wall], outflow_y: float | None) -> float | None:
    """``ground_y`` of the walls file: the outflow level, or the walls' lowest point when higher."""
    low = min((float(w.polygon[:, 1].min()) for w in walls), default=None)
    if outflow_y is None:
        return low
    if low is None:
        return float(outflow_y)
    return max(float(outflow_y), low)


def write_walls(path: str | Path, walls: list[Wall], *, outflow_y: float | None = None) -> Path:
    """Write ``walls.json`` atomically (format in the module docstring); returns its path.

    ``path`` is the file or a run folder (then ``path / WALLS_FILE``).
    """
    path = Path(path)
    if path.is_dir():
        path = path / WALLS_FILE
    data = {"format_version": WALLS_FORMAT_VERSION, "units": "m",
            "ground_y": ground_level(walls, outflow_y),
            "outflow_y": None if outflow_y is None else float(outflow_y),
            "walls": [w.to_json() for w in walls]}
    write_text_atomic(path, json.dumps(data, indent=1) + "\n")
    return path


def read_walls(path: str | Path) -> dict[str, Any]:
    """Read ``walls.json`` (a file or a run folder holding one).

    Returns ``{"format_version", "ground_y", "outflow_y", "walls": [Wall, ...]}``.
    Raises :class:`UserError` for a missing or malformed file or a newer
    ``format_version``.
    """
    path = Path(path)
    if path.is_dir():
        path = path / WALLS_FILE
    if not path.is_file():
        raise UserError(f"Walls file '{path}' does not exist; re-run the simulation to write it.")
    try:
        data = loads_json(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise UserError(f"'{path}' is not a readable walls file ({exc}); re-run the simulation.") from None
    if not isinstance(data, dict) or "walls" not in data or "format_version" not in data:
        raise UserError(f"'{path}' is not a walls file of this toolkit (no 'walls' or 'format_version').")
    version = data["format_version"]
    if not isinstance(version, int) or version < 1:
        raise UserError(f"'{path}' has a bad format_version {version!r}; re-run the simulation.")
    if version > WALLS_FORMAT_VERSION:
        raise UserError(f"'{path}' has format_version {version}, newer than this toolkit reads "
                        f"({WALLS_FORMAT_VERSION}); upgrade the toolkit.")
    if not isinstance(data["walls"], list):
        raise UserError(f"'{path}': 'walls' must be a list of walls.")
    walls = []
    for i, w in enumerate(data["walls"]):
        if not isinstance(w, dict) or not {"face", "polygon"} <= set(w):
            raise UserError(f"'{path}': wall {i} has no 'face' or 'polygon'; re-run the simulation.")
        name = w.get("name", f"wall {i}")
        if not isinstance(name, str):
            raise UserError(f"'{path}': the name of wall {i} must be a string; re-run the simulation.")
        thick, vel = w.get("thickness", 0.0), w.get("velocity", (0.0, 0.0))
        if isinstance(thick, bool) or not isinstance(thick, (int, float)):
            raise UserError(f"'{path}': wall '{name}' has thickness {thick!r}, not a number of metres; "
                            f"re-run the simulation.")
        if not (isinstance(vel, (list, tuple)) and len(vel) == 2
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vel)):
            raise UserError(f"'{path}': wall '{name}' has velocity {vel!r}, not two numbers [vx, vy]; "
                            f"re-run the simulation.")
        wall = Wall(name=name, face=w["face"], solid=w.get("solid", "right"), thickness=float(thick),
                    polygon=w["polygon"], velocity=vel)
        if max(np.abs(wall.face).max(), np.abs(wall.polygon).max()) > MAX_COORDINATE:
            raise UserError(f"'{path}': wall '{name}' reaches beyond {MAX_COORDINATE:g} m from the origin; "
                            f"re-run the simulation.")
        walls.append(wall)

    def level(key):
        v = data.get(key)
        if v is None:
            return None
        try:
            v = float(v)
        except (TypeError, ValueError):
            raise UserError(f"'{path}': '{key}' must be a number of metres.") from None
        if not np.isfinite(v):
            raise UserError(f"'{path}': '{key}' must be finite.")
        return v

    return {"format_version": version, "ground_y": level("ground_y"), "outflow_y": level("outflow_y"),
            "walls": walls}


class RunFolder:
    """One run folder as its readers see it: its frames in order, a frame by number or
    ``"last"``, and the files beside them, each read by this module's one reader of its format.

    ``RunFolder(path)`` refuses a path that is not a folder (:class:`UserError`; ``missing``
    says what to do instead of "check the path"). The frames are listed once, when first
    asked for. Writing is :class:`RunWriter`'s (with :func:`prepare_run_dir`); a run folder
    has one owner of each of its files.
    """

    def __init__(self, path: str | Path, *, missing: str = "check the path"):
        self.path = Path(path)
        if not self.path.is_dir():
            raise UserError(f"Run folder '{self.path}' does not exist; {missing}.")

    def __repr__(self) -> str:
        return f"RunFolder({str(self.path)!r})"

    @functools.cached_property
    def frames(self) -> list[Path]:
        """The snapshot files in frame order (:func:`list_frames`); none is an empty list."""
        return list_frames(self.path)

    def require_frames(self) -> list[Path]:
        """:attr:`frames`, or the one sentence that the folder holds none."""
        if not self.frames:
            raise UserError(f"Run folder '{self.path}' holds no frames; run the simulation first.")
        return self.frames

    def __len__(self) -> int:
        return len(self.frames)

    def index(self, frame: int | str = "last") -> int:
        """The frame number of ``frame``: ``"last"`` or a number (a negative one counts from the
        end), refused in one sentence when the run has no such frame."""
        n = len(self.require_frames())
        if frame == "last":
            return n - 1
        try:
            i = int(frame)
        except (TypeError, ValueError):
            raise UserError(f"Frame {frame!r} is not 'last' or a frame number.") from None
        if not -n <= i < n:
            raise UserError(f"Frame {i} is out of range: the run has frames 0 to {n - 1}.")
        return i % n

    def indices(self, frames=None, *, negative: bool = True) -> list[int]:
        """The frame numbers of ``frames`` (None: every frame), each checked as :meth:`index`
        checks one; ``negative=False`` refuses numbers below 0."""
        n = len(self.require_frames())
        if frames is None:
            return list(range(n))
        out = []
        for f in frames:
            if not negative and f != "last" and isinstance(f, (int, np.integer)) and f < 0:
                raise UserError(f"Frame {int(f)} is out of range: the run has frames 0 to {n - 1}.")
            out.append(self.index(f))
        return out

    def frame(self, frame: int | str = "last") -> Path:
        """The snapshot file of ``frame`` (:meth:`index`)."""
        return self.frames[self.index(frame)]

    def read(self, frame: int | str = "last", fields: tuple[str, ...] | None = None) -> dict[str, Any]:
        """The snapshot of ``frame`` (:func:`read_snapshot`)."""
        return read_snapshot(self.frame(frame), fields)

    def times(self, *, check: bool = True) -> list[float]:
        """The time of every frame (:func:`frame_times`)."""
        return frame_times(self.frames, check=check)

    def file(self, name: str) -> Path | None:
        """``path / name`` where that file exists, else None (``name``: :data:`WALLS_FILE`,
        :data:`NAPPE_FILE`, :data:`BREAKUP_FILE`, :data:`MIST_FILE`, ...)."""
        p = self.path / name
        return p if p.is_file() else None

    def params(self, *, missing_ok: bool = True) -> dict[str, Any]:
        """``run.toml`` (:func:`read_run_toml`; empty where missing with ``missing_ok``)."""
        return read_run_toml(self.path, missing_ok=missing_ok)

    def log(self) -> list[dict[str, Any]]:
        """The rows of ``log.jsonl`` (:func:`read_log`)."""
        return read_log(self.path)

    def walls(self) -> dict[str, Any] | None:
        """``walls.json`` (:func:`read_walls`), None where the run wrote none."""
        p = self.file(WALLS_FILE)
        return None if p is None else read_walls(p)

    def nappe(self) -> dict[str, Any] | None:
        """``nappe.json`` (:func:`read_nappe_json`), None where missing."""
        p = self.file(NAPPE_FILE)
        return None if p is None else read_nappe_json(p)

    def breakup(self, **kw) -> dict[str, Any] | None:
        """``breakup.json`` (:func:`read_breakup_json`), None where missing."""
        p = self.file(BREAKUP_FILE)
        return None if p is None else read_breakup_json(p, **kw)

    def finished(self) -> bool:
        """Whether the run reached its end (:func:`run_finished`)."""
        return run_finished(self.path)


#: the mist clouds' file of a run folder (:mod:`sim.mist.io`'s format)
MIST_FILE = "mist.npz"
