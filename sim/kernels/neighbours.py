"""Neighbour lists: all pairs closer than a cut-off, by a cell-linked list.

The list is compressed sparse row (CSR): the neighbours of particle ``i`` are
``idx[start[i]:start[i + 1]]``, every ``j != i`` with ``|r_j - r_i| <= r_cut``.
The pair relation is symmetric (the distance test is the same float
expression both ways), so ``j`` lists ``i`` whenever ``i`` lists ``j``.

Method: the particles are binned into square cells of side ``h >= r_cut``
(counting sort, positions copied in cell order for locality); each particle
scans the 3 x 3 cells around its own. In parallel: each row gets a room
as large as its candidates (the particles of those cells, counted from the
cell pointers), one pass fills the rooms with the neighbours and counts them,
and the rooms are packed after a prefix sum (one pass over the pairs
instead of a counting pass and a fill: 3.4-4.1 against 5.5-6.0 ms for the
15.6k particles of a paper-preset frame). Cells are
clamped to the bounding box, and the cell side is enlarged when the box would
need more than about ``4 N`` cells (a stray particle far away): both keep the
result exact and only cost time.

Symbols: ``N`` particles, ``M`` pairs (each counted in both rows).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .conf import JIT, JIT_PARALLEL
from .weights import weight


#: below this many active rows a list is built on one thread (a few hundred rows: the parallel
#: passes cost more to start than they save)
SERIAL_MAX_ROWS = 2000
#: above this many candidates a row on average, a list is counted first and filled in place instead of
#: filled into rooms of every candidate (a paper-preset frame: 47 a row at 2.35 d)
ROOMS_MAX_PER_ROW = 200


@njit(**JIT)
def _bin(pos, h, x0, y0, nx, ny):
    """Counting sort of the particles into cells: (cell of each, cell_start, order)."""
    N = pos.shape[0]
    cell = np.empty(N, np.int64)
    ncell = nx * ny
    count = np.zeros(ncell + 1, np.int64)
    for i in range(N):
        cx = int((pos[i, 0] - x0) / h)
        cy = int((pos[i, 1] - y0) / h)
        cx = min(max(cx, 0), nx - 1)
        cy = min(max(cy, 0), ny - 1)
        c = cx * ny + cy
        cell[i] = c
        count[c + 1] += 1
    for c in range(ncell):
        count[c + 1] += count[c]
    fill = count[:-1].copy()
    order = np.empty(N, np.int64)
    for i in range(N):
        c = cell[i]
        order[fill[c]] = i
        fill[c] += 1
    return cell, count, order


@njit(**JIT)
def _scan_row(i, pos, spos, order, cell, cell_start, ny, nx, r2, idx, k):
    """The neighbours of ``i`` in the 3 x 3 cells around it: written to ``idx[k:]`` (if ``idx`` is
    not empty) and counted; returns the count."""
    xi = pos[i, 0]
    yi = pos[i, 1]
    c = cell[i]
    cx = c // ny
    cy = c - cx * ny
    k0 = k
    write = idx.shape[0] > 0
    y0 = max(cy - 1, 0)
    y1 = min(cy + 2, ny)
    for ax in range(max(cx - 1, 0), min(cx + 2, nx)):
        for s in range(cell_start[ax * ny + y0], cell_start[ax * ny + y1]):    # a column's three cells
            dx = spos[s, 0] - xi
            dy = spos[s, 1] - yi
            j = order[s]
            if dx * dx + dy * dy <= r2 and j != i:
                if write:
                    idx[k] = j
                k += 1
    return k - k0


@njit(**JIT)
def _fill_row(i, pos, spos, order, cell, cell_start, ny, nx, r2, idx, k):
    """:func:`_scan_row` writing every candidate and advancing only past a neighbour: no branch to
    mispredict (a third of the candidates are neighbours, in no pattern; the branchy form took 3.5
    times as long). ``idx[k:]`` must have room for every candidate (:func:`_rooms`); returns the end
    of the row."""
    xi = pos[i, 0]
    yi = pos[i, 1]
    c = cell[i]
    cx = c // ny
    cy = c - cx * ny
    y0 = max(cy - 1, 0)
    y1 = min(cy + 2, ny)
    for ax in range(max(cx - 1, 0), min(cx + 2, nx)):
        # the three cells of a column are consecutive in the cell order: one run of candidates
        for s in range(cell_start[ax * ny + y0], cell_start[ax * ny + y1]):
            dx = spos[s, 0] - xi
            dy = spos[s, 1] - yi
            j = order[s]
            idx[k] = j
            if dx * dx + dy * dy <= r2 and j != i:
                k += 1
    return k


@njit(**JIT_PARALLEL)
def _rooms(cell, cell_start, ny, nx, active, cap):
    """``cap[i]``: the candidates of an active ``i`` (the particles of the 3 x 3 cells round it, itself
    included), 0 for the others: a row's room, which its neighbours never outgrow."""
    for i in prange(cell.shape[0]):
        if not active[i]:
            cap[i] = 0
            continue
        c = cell[i]
        cx = c // ny
        cy = c - cx * ny
        t = 0
        for ax in range(max(cx - 1, 0), min(cx + 2, nx)):     # a column's cells are consecutive
            t += cell_start[ax * ny + min(cy + 2, ny)] - cell_start[ax * ny + max(cy - 1, 0)]
        cap[i] = t


@njit(**JIT_PARALLEL)
def _fill(pos, spos, order, cell, cell_start, ny, nx, r2, active, room_start, room, cnt):
    """Rows of the active particles, each in its room of ``room`` (:func:`_rooms`); ``cnt`` their lengths."""
    for i in prange(pos.shape[0]):
        cnt[i] = 0
        if active[i]:
            a = room_start[i]
            cnt[i] = _fill_row(i, pos, spos, order, cell, cell_start, ny, nx, r2, room, a) - a


@njit(**JIT)
def _count_fill_serial(pos, spos, order, cell, cell_start, ny, nx, r2, rows):
    """Both passes on one thread over the listed ``rows`` (few active rows: waking threads costs more)."""
    N = pos.shape[0]
    cnt = np.zeros(N, np.int64)
    none = np.zeros(0, np.int64)
    for i in rows:
        cnt[i] = _scan_row(i, pos, spos, order, cell, cell_start, ny, nx, r2, none, 0)
    start = np.zeros(N + 1, np.int64)
    for i in range(N):
        start[i + 1] = start[i] + cnt[i]
    idx = np.empty(start[N], np.int64)
    for i in rows:
        _scan_row(i, pos, spos, order, cell, cell_start, ny, nx, r2, idx, start[i])
    return start, idx


@njit(**JIT)
def _gather_pos(pos, order):
    """``pos[order]`` (serial: 0.03 ms for the paper preset, less than a parallel region's start)."""
    N = order.shape[0]
    out = np.empty((N, 2))
    for s in range(N):
        out[s, 0] = pos[order[s], 0]
        out[s, 1] = pos[order[s], 1]
    return out


@njit(**JIT)
def _bbox(pos):
    """``(xmin, ymin, xmax, ymax, finite)`` in one pass (numpy's ``min(axis=0)`` on (N, 2) is slow)."""
    x0 = np.inf
    y0 = np.inf
    x1 = -np.inf
    y1 = -np.inf
    ok = True
    for i in range(pos.shape[0]):
        x = pos[i, 0]
        y = pos[i, 1]
        if not (np.isfinite(x) and np.isfinite(y)):
            ok = False
        x0 = min(x0, x)
        y0 = min(y0, y)
        x1 = max(x1, x)
        y1 = max(y1, y)
    return x0, y0, x1, y1, ok


def _grid(pos: np.ndarray, r_cut: float, box=None):
    N = len(pos)
    x0, y0, x1, y1, _ = _bbox(pos) if box is None else box
    lo = np.array([x0, y0])
    hi = np.array([x1, y1])
    h = float(r_cut)
    ext = np.maximum(hi - lo, 0.0)
    nx = int(ext[0] / h) + 1
    ny = int(ext[1] / h) + 1
    limit = 4 * N + 64
    if nx * ny > limit:
        h *= float(np.sqrt(nx * ny / limit)) * 1.001
        nx = int(ext[0] / h) + 1
        ny = int(ext[1] / h) + 1
    return h, float(lo[0]), float(lo[1]), nx, ny


def cell_grid(pos: np.ndarray, r_cut: float) -> tuple:
    """The binning of :func:`build_neighbours`: ``(spos, order, cell, cell_start, ny, nx, r2)``.

    ``pos`` (N >= 1, C-contiguous float64) sorted into square cells of side at
    least ``r_cut``: ``order`` the particles cell by cell, ``spos =
    pos[order]``, ``cell`` the cell of each particle (``cx ny + cy``),
    ``cell_start`` the CSR of the cells, ``r2 = r_cut^2``. A kernel that scans
    the 3 x 3 cells around a particle as :func:`_scan_row` does meets its
    neighbours in the order of its row of the list.
    """
    box = _bbox(pos)
    if not box[4]:
        raise ValueError("particle positions contain NaN or infinity")
    h, x0, y0, nx, ny = _grid(pos, r_cut, box)
    cell, cell_start, order = _bin(pos, h, x0, y0, nx, ny)
    return _gather_pos(pos, order), order, cell, cell_start, ny, nx, float(r_cut) ** 2


def build_neighbours(pos: np.ndarray, r_cut: float, active: np.ndarray | None = None):
    """CSR list of every pair closer than ``r_cut`` (cell-linked list).

    Parameters
    ----------
    pos : (N, 2) float64, particle positions (m).
    r_cut : cut-off radius (m); pairs with ``|r_j - r_i| <= r_cut`` are listed.
    active : optional (N,) bool; rows of inactive particles are left empty
        (they still appear as neighbours ``j`` of active rows). Default: all.

    Returns
    -------
    start : (N + 1,) int64, row pointers.
    idx : (M,) int64, neighbour indices; ``j != i`` always.

    Notes
    -----
    Exact for any input (no missed pair): the cell side is at least
    ``r_cut`` and clamping the cell coordinates to the bounding box keeps any
    two particles within ``r_cut`` in the same or adjacent cells. Cost
    ``O(N + M)``.
    """
    pos = np.ascontiguousarray(pos, dtype=np.float64).reshape(-1, 2)
    N = len(pos)
    if not np.isfinite(r_cut) or r_cut <= 0:
        raise ValueError(f"r_cut must be a positive number, not {r_cut}")
    if N == 0:
        return np.zeros(1, np.int64), np.zeros(0, np.int64)
    if active is None:
        active = np.ones(N, np.bool_)
    else:
        active = np.ascontiguousarray(active, dtype=np.bool_).reshape(N)
    spos, order, cell, cell_start, ny, nx, r2 = cell_grid(pos, r_cut)
    n_active = int(np.count_nonzero(active))
    if n_active < SERIAL_MAX_ROWS:
        return _count_fill_serial(pos, spos, order, cell, cell_start, ny, nx, r2, np.flatnonzero(active))
    cnt = np.empty(N, np.int64)
    _rooms(cell, cell_start, ny, nx, active, cnt)
    room_start = np.zeros(N + 1, np.int64)
    np.cumsum(cnt, out=room_start[1:])
    if room_start[-1] > ROOMS_MAX_PER_ROW * N:
        # crowded cells (enlarged for a stray particle far away): the rooms would take far more
        # memory than the list, so the rows are counted first and filled in place
        return _count_fill_serial(pos, spos, order, cell, cell_start, ny, nx, r2, np.flatnonzero(active))
    room = np.empty(room_start[-1], np.int64)
    _fill(pos, spos, order, cell, cell_start, ny, nx, r2, active, room_start, room, cnt)
    start = np.zeros(N + 1, np.int64)
    np.cumsum(cnt, out=start[1:])
    idx = np.empty(start[-1], np.int64)
    _compact(room_start, room, start, idx)
    return start, idx


@njit(**JIT_PARALLEL)
def _sub_fill(pos, start, idx, r2, room, cnt):
    """Rows of :func:`restrict_neighbours`, each kept in the room of its row of ``idx`` in ``room``
    (``cnt`` the pairs kept): every pair is written and the place advances past the kept ones only
    (as :func:`_fill_row`); a row never outgrows its room, so no counting pass comes first."""
    N = start.shape[0] - 1
    for i in prange(N):
        k = start[i]
        for s in range(start[i], start[i + 1]):
            j = idx[s]
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            room[k] = j
            if dx * dx + dy * dy <= r2:
                k += 1
        cnt[i] = k - start[i]


@njit(**JIT_PARALLEL)
def _compact(room_start, room, sub_start, sub_idx):
    """The first ``sub_start[i + 1] - sub_start[i]`` entries of each row's room, packed (CSR)."""
    for i in prange(sub_start.shape[0] - 1):
        a = room_start[i]
        b = sub_start[i]
        for k in range(sub_start[i + 1] - b):
            sub_idx[b + k] = room[a + k]


def restrict_neighbours(pos: np.ndarray, start: np.ndarray, idx: np.ndarray, r_cut: float):
    """The sub-list of an existing CSR list with ``|r_j - r_i| <= r_cut``.

    Cheaper than a new cell search when a list for a larger radius exists
    (for example the Laplacian list restricted to the gradient radius). Exact
    provided the existing list was built at a radius ``>= r_cut`` for the same
    ``pos``. Each row keeps the order of the existing list, so a sum over the
    pairs within ``r_cut`` is the same over either.
    """
    room, sub_start = _restricted_rooms(pos, start, idx, r_cut)
    sub_idx = np.empty(sub_start[-1], np.int64)
    _compact(start, room, sub_start, sub_idx)
    return sub_start, sub_idx


def _restricted_rooms(pos, start, idx, r_cut):
    """The rows of the restriction in the rooms of ``idx`` (:func:`_sub_fill`) and their CSR pointers."""
    N = len(start) - 1
    cnt = np.empty(N, np.int64)
    room = np.empty(len(idx), np.int64)
    _sub_fill(pos, start, idx, float(r_cut) ** 2, room, cnt)
    sub_start = np.zeros(N + 1, np.int64)
    np.cumsum(cnt, out=sub_start[1:])
    return room, sub_start


@njit(**JIT_PARALLEL)
def _compact_weights(pos, room_start, room, sub_start, sub_idx, dist, w, re, wk):
    """:func:`_compact`, with the distance and the weight ``weight(r, re, wk)`` of each kept pair (its
    squared distance found again from the positions: cheaper than keeping it for every candidate)."""
    for i in prange(sub_start.shape[0] - 1):
        a = room_start[i]
        b = sub_start[i]
        for k in range(sub_start[i + 1] - b):
            j = room[a + k]
            sub_idx[b + k] = j
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            r = np.sqrt(dx * dx + dy * dy)
            dist[b + k] = r
            w[b + k] = weight(r, re, wk)


def restrict_with_weights(pos: np.ndarray, start: np.ndarray, idx: np.ndarray, r_cut: float, re: float,
                          wk: int):
    """:func:`restrict_neighbours` with each kept pair's distance and weight (radius ``re``, code ``wk``).

    Returns ``(sub_start, sub_idx, dist, w)``. The distance is
    ``sqrt(dx * dx + dy * dy)`` with ``dx = x_j - x_i``, as every kernel of
    :mod:`sim.kernels.operators` and :mod:`sim.kernels.ppe` computes it, so a
    kernel handed them gets the same bits as one that computes its own (the
    pressure gradient at the dam break's t = 0.8 s frame 1.67x as fast with
    them: its square root and weight are a third of its work).
    """
    room, sub_start = _restricted_rooms(pos, start, idx, r_cut)
    M = int(sub_start[-1])
    sub_idx = np.empty(M, np.int64)
    dist = np.empty(M)
    w = np.empty(M)
    _compact_weights(pos, start, room, sub_start, sub_idx, dist, w, float(re), int(wk))
    return sub_start, sub_idx, dist, w


@njit(**JIT)
def ordered_subset(old, new):
    """Mask ``keep`` over ``old`` with ``old[keep] == new``, or an empty mask when ``new`` is not such a subset.

    ``old`` and ``new`` are particle ids (unique); ``new`` must keep the order
    of ``old`` (what removing particles from a state does).
    """
    keep = np.zeros(old.shape[0], np.bool_)
    j = 0
    for i in range(new.shape[0]):
        while j < old.shape[0] and old[j] != new[i]:
            j += 1
        if j == old.shape[0]:
            return np.zeros(0, np.bool_)
        keep[j] = True
        j += 1
    return keep


@njit(**JIT)
def subset_neighbours(start, idx, keep):
    """The CSR list of the particles with ``keep`` set, renumbered, pairs with a dropped particle left out.

    The order of each row is kept, so sums over the new list are those over
    the old one without the dropped particles.
    """
    N = keep.shape[0]
    new_index = np.full(N, -1, np.int64)
    M = 0
    for i in range(N):
        if keep[i]:
            new_index[i] = M
            M += 1
    new_start = np.zeros(M + 1, np.int64)
    new_idx = np.empty(idx.shape[0], np.int64)
    k = 0
    for i in range(N):
        if not keep[i]:
            continue
        for s in range(start[i], start[i + 1]):
            j = new_index[idx[s]]
            if j >= 0:
                new_idx[k] = j
                k += 1
        new_start[new_index[i] + 1] = k
    return new_start, new_idx[:k].copy()


@njit(**JIT)
def rightmost_clustered(pos, r2, min_neighbours):
    """The particle of largest ``x`` with at least ``min_neighbours`` others within ``sqrt(r2)``, or -1.

    The particles in decreasing ``x``, each tested against those within
    ``sqrt(r2)`` of it in ``x`` (found by bisection in the sorted ``x``) until
    one passes: the answer of counting every particle's neighbours (a
    k-d tree over the cloud) at the cost of the sort and the few tested,
    where the front of a dam break has at most a handful of spray drops
    ahead of it.
    """
    N = pos.shape[0]
    order = np.argsort(pos[:, 0])
    xs = np.empty(N)
    for s in range(N):
        xs[s] = pos[order[s], 0]
    reach = np.sqrt(r2) * (1.0 + 1e-9)      # a window in x that holds every neighbour, rounding included
    for q in range(N - 1, -1, -1):
        i = order[q]
        lo = np.searchsorted(xs, xs[q] - reach)
        hi = np.searchsorted(xs, xs[q] + reach, side="right")
        c = 0
        for s in range(lo, hi):
            j = order[s]
            if j != i:
                dx = pos[j, 0] - pos[i, 0]
                dy = pos[j, 1] - pos[i, 1]
                if dx * dx + dy * dy <= r2:
                    c += 1
                    if c >= min_neighbours:
                        return i
    return -1
