"""Cost model of the MPS step: each kernel's bytes, flops and measured time against the memory bandwidth.

Takes one step from a run's last frame (the paper preset, see
``benchmarks/bench_step.py``) with every numba kernel of ``sim.kernels``
wrapped so that its arguments are kept, then times each call again on its
own (best of ``--repeat``, on the step's thread count) and prints, per
kernel: the rows and pairs it loops over, the bytes it streams (each array
read or written once: row pointers, neighbour indices, per-row inputs and
outputs; the gathers of ``pos``, ``vel``, ``p`` at the neighbours come from
the caches, the arrays being 0.1-0.3 MB against the 16 MB L3, and are
counted apart), its floating-point operations (a division or square root
counted as one), the time the streamed bytes take at the machine's memory
bandwidth (a numpy copy of a 512 MB array, read plus write) and the ratio
of the measured time to it. A ratio near 1 is a kernel at the bandwidth
limit; every kernel of the step is far above it (it is bound by the
latency of its gathers, its branches and its divisions, not by memory).

Usage: ``python benchmarks/bench_cost_model.py RUN [--repeat 15]`` (about 30 s).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import time
from pathlib import Path

import numpy as np

# ---- constants --------------------------------------------------------------
COPY_BYTES = 512 * 2**20
MODULES = ("sim.kernels.operators", "sim.kernels.ppe", "sim.kernels.neighbours", "sim.kernels.turbulence",
           "sim.kernels.surface_tension")


def bandwidth(repeat: int = 5) -> float:
    """Bytes per second of ``np.copyto`` between two 512 MB arrays (read + write counted)."""
    a = np.ones(COPY_BYTES // 8)
    b = np.empty_like(a)
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        np.copyto(b, a)
        best = min(best, time.perf_counter() - t)
    return 2 * a.nbytes / best


def _row_pairs(start, rows=None):
    n = np.diff(start)
    return (int(len(n)) if rows is None else int(np.count_nonzero(rows)),
            int(n.sum() if rows is None else n[np.asarray(rows, bool)].sum()))


def _candidates(cell, cell_start, ny, nx, active):
    occ = np.diff(cell_start)[: nx * ny].reshape(nx, ny)
    pad = np.pad(occ, 1)
    box = sum(pad[1 + a: 1 + a + nx, 1 + b: 1 + b + ny] for a in (-1, 0, 1) for b in (-1, 0, 1))
    return int(box.ravel()[cell[np.asarray(active, bool)]].sum())


def model(name: str, a: tuple, out) -> tuple[int, int, float, float, float] | None:
    """(rows, pairs, streamed bytes, gathered bytes, flops) of one call, or None for a kernel not modelled."""
    if name == "density_pass":
        pos, kind, start, idx, re, wk, wk2, l0, rows, vel, u, re_lap, wk_lap, coef, lap_rows = a[:15]
        given = len(a) > 15 and a[15] is not None     # the pairs' distances and weights handed in
        with_div, with_lap = len(vel) == len(pos), len(u) == len(pos)
        m, p = _row_pairs(start, rows | (lap_rows if with_lap else False))
        row_b = 8 + 1 + 16 + 5 * 8 + (16 if with_div else 0) + (32 if with_lap else 0)
        # a handed pair skips its square root and its second weight (8 flop)
        flops = 14 + (0 if given else 8 if wk2 >= 0 else 0) + (9 if with_div else 0) + (7 if with_lap else 0)
        return (m, p, row_b * len(pos) + (24 if given else 8) * p, (17 + 16 * with_div + 16 * with_lap) * p,
                flops * p)
    if name == "_rooms":
        cell, cell_start, ny, nx, active = a[:5]
        m = int(np.count_nonzero(active))
        return m, 0, 8 * 2 * len(cell) + 8 * 6 * m, 0, 6 * m
    if name == "_fill":
        pos, spos, order, cell, cell_start, ny, nx, r2, active, room_start, room = a[:11]
        cand = _candidates(cell, cell_start, ny, nx, active)
        return int(np.count_nonzero(active)), cand, 8 * 4 * len(pos) + 8 * cand, 24 * cand, 6 * cand
    if name == "_sub_fill":
        pos, start, idx = a[:3]
        m, p = _row_pairs(start)
        return m, p, 24 * len(pos) + 16 * p, 16 * p, 5 * p
    if name == "_compact_weights":
        pos, room_start, room, sub_start, sub_idx = a[:5]
        n_rows, p = len(sub_start) - 1, len(sub_idx)
        return n_rows, p, 24 * n_rows + 32 * p, 16 * p, 14 * p
    if name in ("_compact", "_compact_rows"):
        out_idx = a[3] if name == "_compact" else a[4]
        n_rows = len(a[2]) - 1 if name == "_compact" else len(a[3]) - 1
        per = 16 if name == "_compact" else 8 + out_idx.itemsize + 16
        return n_rows, len(out_idx), 24 * n_rows + per * len(out_idx), 0, 0
    if name == "_row_fill":
        pos, kind, unk, urows, start, idx = a[:6]
        rows = np.zeros(len(pos), bool)
        rows[urows] = True
        m, p = _row_pairs(start, rows)
        given = len(a) > 20 and a[20] is not None     # distances (and weights) handed in: no square root
        return m, p, 8 * 4 * m + (24 if given else 8) * p + 16 * (p + m), 25 * p, (5 if given else 14) * p
    if name in ("corrected_gradient", "wall_pressure", "laplacian_vector", "strain_rate", "eddy_laplacian",
                "collision", "pair_repulsion"):
        given = name == "corrected_gradient" and len(a) > 13 and a[13] is not None
        if name == "corrected_gradient":      # 9 flop fewer with the distances and weights handed in
            start, idx, rows, g, fl = a[3], a[4], a[7], 25, 23 if given else 32
        elif name == "wall_pressure":
            start, idx, rows, g, fl = a[3], a[4], a[10], 25, 14
        elif name == "laplacian_vector":
            start, idx, rows, g, fl = a[2], a[3], a[7], 32, 14
        elif name == "strain_rate":
            start, idx, rows, g, fl = a[2], a[3], a[7], 32, 22
        elif name == "eddy_laplacian":
            start, idx, rows, g, fl = a[2], a[3], a[8], 40, 17
        else:
            start, idx, rows, g, fl = a[3], a[4], a[8], 33, 6
        m, p = _row_pairs(start, rows)
        per_pair = 24 if name == "corrected_gradient" and given else 8
        return m, p, (8 + 1 + 16 + 16) * (len(start) - 1) + per_pair * p, g * p, fl * p
    if name == "_pcg_two_level":
        indptr, indices, data, diag, b, x0, lab, L, bw = a[:9]
        iters = int(out[1]) + 1
        M, nnz, nc = len(b), len(data), L.shape[0]
        per_it_b = 12 * nnz + 8 * (M + 1) + 8 * 12 * M
        per_it_f = 2 * nnz + 14 * M + 4 * nc * (int(bw) + 1)
        return M, nnz, iters * per_it_b, iters * 8 * nnz, iters * per_it_f
    if name == "_coarse_band":
        indptr, indices, data = a[:3]
        return len(indptr) - 1, len(data), 2 * 20 * len(data), 16 * len(data), 2 * len(data)
    return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--repeat", type=int, default=15)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import numba
    from numba.core.registry import CPUDispatcher

    import bench_step
    from sim.mps import MPSScheme

    state0, cfg, frame = bench_step._load(args.run.resolve())
    bench_step._block(state0, cfg, 3)
    bw = bandwidth()
    calls = []
    mods = [importlib.import_module(m) for m in MODULES]
    originals = {}
    for mod in mods:
        for name in dir(mod):
            f = getattr(mod, name)
            if isinstance(f, CPUDispatcher) and name not in originals:
                def wrapped(*a, _f=f, _n=name, **k):
                    out = _f(*a, **k)
                    calls.append((_n, _f, a, out))
                    return out
                originals[name] = (f, wrapped)
    for mod in mods:        # the wrapped names wherever a kernel module imported them
        for name, (f, wrapped) in originals.items():
            if getattr(mod, name, None) is f:
                setattr(mod, name, wrapped)
    state = state0.copy()
    scheme = MPSScheme(cfg, state)
    for _ in range(2):
        scheme.step(state, scheme.stable_dt(state))
    calls.clear()
    scheme.forget_neighbours()      # this step builds its lists (counted once; a run rebuilds every 2-3 steps)
    info = scheme.step(state, scheme.stable_dt(state))
    threads = info["threads"]
    numba.set_num_threads(threads)
    N = state.N
    print(f"{frame} of {args.run}: {N} particles, {threads} threads, load {os.getloadavg()[0]:.2f}; "
          f"memory bandwidth (numpy copy of 512 MB) {bw / 1e9:.1f} GB/s")
    head = (f"{'kernel':<22}{'rows':>7}{'pairs':>9}{'MB':>7}{'gath MB':>8}{'Mflop':>7}"
            f"{'B/part':>8}{'flop/part':>10}{'ms':>8}{'ms @BW':>8}{'x BW':>7}{'GF/s':>6}")
    print(head)
    print("-" * len(head))
    total_ms = 0.0
    seen = {}
    for name, f, a, out in calls:
        best = np.inf
        for _ in range(args.repeat):
            aa = [x.copy() if isinstance(x, np.ndarray) else x for x in a]
            t = time.perf_counter()
            f(*aa)
            best = min(best, time.perf_counter() - t)
        total_ms += best * 1e3
        m = model(name, a, out)
        seen[name] = seen.get(name, 0) + 1
        label = name if seen[name] == 1 else f"{name} ({seen[name]})"
        if m is None:
            if best * 1e3 >= 0.05:
                print(f"{label:<22}{'':>38}{'':>18}{best * 1e3:8.2f}")
            continue
        rows, pairs, sb, gb, fl = m
        at_bw = sb / bw * 1e3
        print(f"{label:<22}{rows:7d}{pairs:9d}{sb / 1e6:7.2f}{gb / 1e6:8.2f}{fl / 1e6:7.2f}"
              f"{sb / N:8.0f}{fl / N:10.0f}{best * 1e3:8.2f}{at_bw:8.3f}{best * 1e3 / at_bw:7.0f}"
              f"{fl / best / 1e9:6.2f}")
    print(f"sum of the kernels {total_ms:.1f} ms; the step took {info['total'] * 1e3:.1f} ms "
          f"(B/part, flop/part: per particle of the state and step)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
