"""Isolation events and the breakup point of a falling jet, from a run's snapshots.

Definitions (SPEC.md section 1, after Gotoh et al. 2003):

* Newly isolated particles of output interval ``(t_{k-1}, t_k]``: fluid
  particles of frame ``k`` labelled ISOLATED whose isolation time ``iso_t0``
  lies in the interval; their place is ``iso_pos`` (where they became
  isolated). For snapshots without the bookkeeping (``iso_t0`` NaN), a
  particle isolated in frame ``k`` but not in frame ``k - 1`` (matched by
  ``id``) counts, at its frame-``k`` position and time ``t_k``.
* An isolation EVENT: two or more newly isolated particles of the same
  interval within ``2.1 d`` of each other (a connected group of such pairs);
  its place and time are the means over the group.
* The BREAKUP POINT ``(x, y)``: the mean place of the events downstream of
  the crest apex (``x > x_apex``; splashes on the tank's surface are not part
  of the jet) whose time lies in the averaging window ``[t0, t1]`` (default:
  the second half of the run, after the start-up surge).
* Events within ``edge_d`` (3) particle diameters of the outflow edges of
  the domain (``info_y_outflow``, ``info_x_outflow`` in ``run.toml``) are
  left out: a clump that straddles the outflow level loses its lower part to
  the removal, and what is left of it reads as newly isolated.
* ``method="intact"``, the end of the intact sheet: in every frame of the
  window, the fluid particles that are not isolated are linked within
  ``2.1 d`` (the neighbourhood of the classifier); the largest connected
  body is the reservoir with the sheet still attached, and its lowest
  particle downstream of the apex is the tip of the intact sheet; the
  breakup point is the mean tip. It needs no isolation event, so it holds
  where the nappe is a few particles thick and sheds too few isolated pairs
  for the paper's mean (the quick preset, d = 1 cm, second half of a 3 s
  run: 2 events, 5 before those at the outflow edge were left out, and the
  mean of those 5 moved by 18 cm between the halves of the window, while the
  mean tip moves by 4 cm). ``method="auto"`` takes the events when the window holds
  at least ``MIN_EVENTS`` of them, else the intact sheet.
* ``U_s``: the mean speed of the SURFACE particles within ``radius`` (default
  ``5 d``, enlarged up to 4 times if no surface particle is that close) of the
  breakup point, over the frames in the window.
* ``theta``: the direction of their mean velocity, in degrees below the
  horizontal (``atan2(-v_y, v_x)``).
* ``x_fws``: the distance from the crest apex to the breakup point along the
  time-mean centreline of the nappe. In every frame of the window the fluid
  (bulk and surface) downstream of the apex is cut into vertical strips of
  width ``d``; in each strip the particles are split where ``y`` jumps by more
  than ``2 d`` and the largest group is the jet; its mid-height is the
  centreline. The strip means over the frames form a polyline that starts at
  the apex ``x``; ``x_fws`` is its arc length up to the point nearest the
  breakup point. (A free nappe moves downstream everywhere, so its centreline
  is a graph over ``x`` until it breaks; with ``along="front"`` the upper
  edge of the jet is used instead.)

The apex comes from the run's ``run.toml`` (``info_apex_x``,
``info_apex_y``, written by the falling-water case) or, failing that, from the
highest wall particle within ``d`` of ``x = 0``.

``breakup.json`` (read by the mist model): ``{"x": m, "y": m, "U_s": m/s,
"theta": deg below horizontal, "x_fws": m, "t_window": [t0, t1], "n_events":
int}`` (``n_events``: the events in the window, whichever method placed the
point). Command line: ``python -m sim.breakup RUN_DIR [--t0 T0] [--t1 T1]
[--method events|intact|auto]`` (default ``auto``).

References
----------
H. Gotoh, M. Hashimoto, H. Ikari and T. Sakai, Postprocessor of particle
method for visual expression of falling water (2003), sec. 2(2).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from . import io
from .errors import UserError
from .state import BULK, FLUID, ISOLATED, SURFACE, WALL

#: pair distance of an isolation event, in d (the search circle r = 2.1 d of the paper)
EVENT_RADIUS = 2.1
KEYS = ("x", "y", "U_s", "theta", "x_fws", "t_window", "n_events")
#: fewest events in the window for ``method="auto"`` to use them
MIN_EVENTS = 10
METHODS = ("events", "intact", "auto")


def _groups(points: np.ndarray, r: float) -> list[np.ndarray]:
    """Index arrays of the connected groups (>= 2 members) of points linked within ``r``."""
    if len(points) < 2:
        return []
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pairs = cKDTree(points).query_pairs(r, output_type="ndarray")
    if len(pairs) == 0:
        return []
    n = len(points)
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    ncomp, lab = connected_components(g, directed=False)
    sizes = np.bincount(lab, minlength=ncomp)
    return [np.flatnonzero(lab == c) for c in np.flatnonzero(sizes >= 2)]


def _newly_isolated(prev: dict, cur: dict) -> tuple[np.ndarray, np.ndarray]:
    """(places (M, 2), times (M,)) of the particles that became isolated in ``(t_prev, t_cur]``."""
    t0, t1 = prev["t"], cur["t"]
    tol = 1e-9 * max(1.0, abs(t1))
    iso = (cur["kind"] == FLUID) & (cur["label"] == ISOLATED)
    t_iso = cur["iso_t0"]
    known = iso & np.isfinite(t_iso)
    new = known & (t_iso > t0 + tol) & (t_iso <= t1 + tol)
    places = [cur["iso_pos"][new]]
    times = [t_iso[new]]
    unknown = iso & ~np.isfinite(t_iso)
    if unknown.any():
        was = set(prev["id"][(prev["kind"] == FLUID) & (prev["label"] == ISOLATED)].tolist())
        fresh = unknown & ~np.isin(cur["id"], list(was))
        places.append(cur["pos"][fresh])
        times.append(np.full(int(fresh.sum()), float(t1)))
    return np.concatenate(places), np.concatenate(times)


def _frames(run_dir) -> list[dict]:
    frames = io.list_frames(run_dir)
    if len(frames) < 2:
        raise UserError(f"'{run_dir}' holds fewer than two frames; the breakup point needs a run "
                        f"with several outputs.")
    keep = ("t", "d", "id", "pos", "vel", "kind", "label", "iso_t0", "iso_pos")
    return [{k: v for k, v in io.read_snapshot(f).items() if k in keep} for f in frames]


def events_from_frames(frames: list[dict], radius_d: float = EVENT_RADIUS) -> np.ndarray:
    """Isolation events of a sequence of snapshots: (E, 4) array of ``t, x, y, size``."""
    rows = []
    for prev, cur in zip(frames[:-1], frames[1:]):
        places, times = _newly_isolated(prev, cur)
        for g in _groups(places, radius_d * cur["d"]):
            rows.append((times[g].mean(), *places[g].mean(0), len(g)))
    return np.array(rows, float).reshape(-1, 4)


def breakup_events(run_dir: str | Path, radius_d: float = EVENT_RADIUS) -> np.ndarray:
    """Isolation events of a run folder: (E, 4) array of ``t`` (s), ``x``, ``y`` (m), group size."""
    return events_from_frames(_frames(run_dir), radius_d)


def _run_info(run_dir: Path) -> dict:
    toml = Path(run_dir) / "run.toml"
    if not toml.is_file():
        return {}
    from .config import load_toml
    return load_toml(toml)


def _apex(run_dir: Path, frames: list[dict]) -> tuple[float, float]:
    p = _run_info(run_dir)
    if "info_apex_x" in p and "info_apex_y" in p:
        return float(p["info_apex_x"]), float(p["info_apex_y"])
    f0 = frames[0]
    d = f0["d"]
    near = (f0["kind"] == WALL) & (np.abs(f0["pos"][:, 0]) <= d)
    if not near.any():
        raise UserError(f"'{run_dir}' names no crest apex (no info_apex_x/info_apex_y in run.toml and "
                        f"no wall near x = 0); pass apex=(x, y).")
    top = f0["pos"][near, 1].max()
    return 0.0, float(top + 0.5 * d)


def _jet_profile(frame: dict, x0: float, x1: float, along: str) -> tuple[np.ndarray, np.ndarray]:
    """Per strip of width d from ``x0`` to ``x1``: strip index and the jet's centre (or top) y."""
    d = frame["d"]
    body = (frame["kind"] == FLUID) & ((frame["label"] == BULK) | (frame["label"] == SURFACE))
    x, y = frame["pos"][body, 0], frame["pos"][body, 1]
    sel = (x >= x0) & (x < x1)
    if not sel.any():
        return np.zeros(0, int), np.zeros(0)
    k = np.floor((x[sel] - x0) / d).astype(int)
    y = y[sel]
    order = np.lexsort((y, k))
    k, y = k[order], y[order]
    # split each strip where y jumps by more than 2 d; keep the largest group of each strip
    brk = np.concatenate([[True], (np.diff(k) != 0) | (np.diff(y) > 2 * d)])
    gid = np.cumsum(brk) - 1
    size = np.bincount(gid)
    g_strip = k[brk]
    g_lo = y[brk]
    g_hi = np.maximum.reduceat(y, np.flatnonzero(brk))
    order = np.lexsort((size, g_strip))  # by strip, then by size: the last of each strip is its largest
    last = np.concatenate([g_strip[order][1:] != g_strip[order][:-1], [True]])
    gs = order[last]
    strips = g_strip[gs]
    val = g_hi[gs] if along == "front" else 0.5 * (g_lo[gs] + g_hi[gs])
    return strips, val


def intact_tip(frame: dict, x_apex: float) -> np.ndarray | None:
    """Lowest particle downstream of ``x_apex`` of the largest connected water body, or None."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    body = (frame["kind"] == FLUID) & (frame["label"] != ISOLATED)
    P = frame["pos"][body]
    if len(P) == 0:
        return None
    pairs = cKDTree(P).query_pairs(EVENT_RADIUS * frame["d"], output_type="ndarray")
    n = len(P)
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    main = lab == np.bincount(lab).argmax()
    jet = main & (P[:, 0] > x_apex)
    if not jet.any():
        return None
    return P[jet][np.argmin(P[jet, 1])]


def _arc_to_nearest(poly: np.ndarray, p: np.ndarray) -> float:
    """Arc length along ``poly`` (K, 2) from its start to its point nearest ``p``."""
    a, b = poly[:-1], poly[1:]
    ab = b - a
    L = np.hypot(ab[:, 0], ab[:, 1])
    t = np.clip(((p - a) * ab).sum(1) / np.maximum(L * L, 1e-300), 0.0, 1.0)
    dist = np.hypot(*(a + t[:, None] * ab - p).T)
    i = int(np.argmin(dist))
    return float(L[:i].sum() + t[i] * L[i])


def breakup_from_frames(frames: list[dict], apex: tuple[float, float], t_window=None, *,
                        radius_d: float = 5.0, along: str = "centre", method: str = "events",
                        edges: tuple[float, float] | None = None, edge_d: float = 3.0) -> dict:
    """The breakup point of a sequence of snapshots (module docstring); keys :data:`KEYS`.

    ``edges`` is ``(y_outflow, x_outflow)`` of the domain, or None.
    """
    if along not in ("centre", "front"):
        raise ValueError(f"along must be 'centre' or 'front', not {along!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, not {method!r}")
    times = np.array([f["t"] for f in frames])
    d = frames[0]["d"]
    if t_window is None:
        t_window = (0.5 * times[-1], float(times[-1]))
    t0, t1 = float(t_window[0]), float(t_window[1])
    if not t1 > t0:
        raise UserError(f"The averaging window [{t0}, {t1}] is empty; give t1 > t0.")
    ev = events_from_frames(frames)
    keep = (ev[:, 0] >= t0) & (ev[:, 0] <= t1) & (ev[:, 1] > apex[0])
    if edges is not None:
        keep &= (ev[:, 2] > edges[0] + edge_d * d) & (ev[:, 1] < edges[1] - edge_d * d)
    inwin = ev[keep]
    win = [f for f in frames if t0 <= f["t"] <= t1]
    if not win:
        raise UserError(f"No frame lies in the averaging window [{t0:.4g}, {t1:.4g}] s; widen it.")
    use_events = method == "events" or (method == "auto" and len(inwin) >= MIN_EVENTS)
    if use_events:
        if len(inwin) == 0:
            raise UserError(f"No isolation events downstream of the crest between t = {t0:.4g} and "
                            f"{t1:.4g} s (of {len(ev)} in the run); run the case longer, widen the "
                            f"averaging window or use method='intact'.")
        xb, yb = inwin[:, 1].mean(), inwin[:, 2].mean()
    else:
        tips = [intact_tip(f, apex[0]) for f in win]
        tips = np.array([p for p in tips if p is not None]).reshape(-1, 2)
        if len(tips) == 0:
            raise UserError(f"No water downstream of the crest in [{t0:.4g}, {t1:.4g}] s; run the case longer.")
        xb, yb = tips.mean(0)
    # surface velocity near the breakup point
    vel = []
    for grow in (1, 2, 3, 4):
        r = radius_d * grow * d
        vel = [f["vel"][(f["kind"] == FLUID) & (f["label"] == SURFACE)
                        & (np.hypot(f["pos"][:, 0] - xb, f["pos"][:, 1] - yb) <= r)] for f in win]
        vel = np.concatenate(vel)
        if len(vel):
            break
    if len(vel) == 0:
        raise UserError(f"No surface particle within {4 * radius_d:g} d of the breakup point "
                        f"({xb:.3g}, {yb:.3g}) m; the jet is not resolved there.")
    U_s = float(np.hypot(vel[:, 0], vel[:, 1]).mean())
    vm = vel.mean(0)
    theta = float(np.degrees(np.arctan2(-vm[1], vm[0])))

    # distance along the nappe from the apex
    xa, ya = apex
    if xb <= xa:
        x_fws = float(np.hypot(xb - xa, yb - ya))
    else:
        x1 = xb + 2 * d
        nstrip = int(np.ceil((x1 - xa) / d))
        acc = np.zeros(nstrip)
        cnt = np.zeros(nstrip)
        for f in win:
            k, v = _jet_profile(f, xa, x1, along)
            inside = k < nstrip
            acc[k[inside]] += v[inside]
            cnt[k[inside]] += 1
        ok = cnt > 0
        if ok.sum() < 2:
            x_fws = float(np.hypot(xb - xa, yb - ya))
        else:
            xs = xa + (np.flatnonzero(ok) + 0.5) * d
            ys = acc[ok] / cnt[ok]
            # start at the apex x, the centre extrapolated linearly from the first two strips
            y_start = ys[0] - (ys[1] - ys[0]) * (xs[0] - xa) / (xs[1] - xs[0])
            poly = np.vstack([[xa, y_start], np.column_stack([xs, ys])])
            x_fws = _arc_to_nearest(poly, np.array([xb, yb]))
    return {"x": float(xb), "y": float(yb), "U_s": U_s, "theta": theta, "x_fws": x_fws,
            "t_window": [t0, t1], "n_events": int(len(inwin))}


def compute_breakup(run_dir: str | Path, t_window=None, *, apex=None, radius_d: float = 5.0,
                    along: str = "centre", method: str = "events", edge_d: float = 3.0) -> dict:
    """Breakup point, ``U_s``, ``theta`` and ``x_fws`` of a run folder (module docstring).

    Parameters
    ----------
    run_dir : a run folder (``sim.io``).
    t_window : ``(t0, t1)`` averaging window (s); default the second half of the run.
    apex : ``(x, y)`` of the crest apex (m); default from ``run.toml``.
    radius_d : search radius for the surface velocity, in d.
    along : ``"centre"`` (nappe centreline) or ``"front"`` (its upper edge) for ``x_fws``.
    method : ``"events"`` (the paper's mean of isolation events), ``"intact"``
        (the mean tip of the intact sheet) or ``"auto"``.
    edge_d : events this close (in d) to the outflow edges named in ``run.toml`` are left out.

    Returns
    -------
    dict with exactly the keys of ``breakup.json`` (:data:`KEYS`).
    """
    frames = _frames(run_dir)
    if apex is None:
        apex = _apex(Path(run_dir), frames)
    info = _run_info(Path(run_dir))
    edges = None
    if "info_y_outflow" in info and "info_x_outflow" in info:
        edges = (float(info["info_y_outflow"]), float(info["info_x_outflow"]))
    return breakup_from_frames(frames, apex, t_window, radius_d=radius_d, along=along, method=method,
                               edges=edges, edge_d=edge_d)


def write_breakup(run_dir: str | Path, t_window=None, **kw) -> Path:
    """Compute the breakup point and write ``run_dir/breakup.json`` atomically; returns its path."""
    result = compute_breakup(run_dir, t_window, **kw)
    path = Path(run_dir) / "breakup.json"
    io.write_text_atomic(path, json.dumps({k: result[k] for k in KEYS}, indent=2) + "\n")
    return path


def main(argv: list[str] | None = None) -> int:
    """``python -m sim.breakup RUN_DIR [--t0 T0] [--t1 T1] [--method M]``: write ``RUN_DIR/breakup.json``."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m sim.breakup", description=main.__doc__)
    ap.add_argument("run_dir")
    ap.add_argument("--t0", type=float, help="start of the averaging window (s)")
    ap.add_argument("--t1", type=float, help="end of the averaging window (s)")
    ap.add_argument("--method", choices=METHODS, default="auto",
                    help="events (the paper's), intact (end of the intact sheet) or auto (default)")
    args = ap.parse_args(argv)
    try:
        win = None
        if args.t0 is not None or args.t1 is not None:
            frames = io.list_frames(args.run_dir)
            t_last = io.read_snapshot(frames[-1])["t"] if frames else 0.0
            win = (args.t0 if args.t0 is not None else 0.5 * t_last,
                   args.t1 if args.t1 is not None else t_last)
        path = write_breakup(args.run_dir, win, method=args.method)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    r = json.loads(path.read_text())
    by_events = args.method == "events" or (args.method == "auto" and r["n_events"] >= MIN_EVENTS)
    how = (f"{r['n_events']} events" if by_events else
           f"the intact sheet's mean tip ({r['n_events']} events)")
    print(f"breakup point ({r['x']:.4f}, {r['y']:.4f}) m from {how} in "
          f"[{r['t_window'][0]:.3g}, {r['t_window'][1]:.3g}] s: U_s = {r['U_s']:.3f} m/s, "
          f"theta = {r['theta']:.1f} deg, x_fws = {r['x_fws']:.4f} m -> {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
