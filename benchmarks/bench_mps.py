"""Speed of the MPS step: particle-steps per second, by part and by size.

A dam break (column a x 2a in a 4a tank, a/d particles across) at about 5k,
20k and 80k fluid particles is advanced ``WARMUP`` steps (the surge starts),
then ``STEPS`` steps are timed. Printed per size: particle-steps per second
of the whole step (all particles, walls and dummies included) and of its
parts (neighbours, explicit, PPE assembly, PPE solve, correction with the
classification), cost per particle-step, and CG iterations. At the middle
size it also compares PPE iteration counts with and without warm start, for
each preconditioner, and for re_lap = 2.1 and 4.0.

Usage: ``python benchmarks/bench_mps.py [--quick] [--threads N] [--repeat R]``
(``--quick``: 2k and 5k particles, a few steps; takes about 20 s). The full
run takes several minutes on 2 cores. Timings are noisy on a shared machine:
each figure is the best of ``--repeat`` timed blocks.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

# ---- constants --------------------------------------------------------------
SIZES = (50, 100, 200)           # a/d: 5,000, 20,000 and 80,000 fluid particles
QUICK_SIZES = (32, 50)
A = 0.2                          # column width (m)
WARMUP = 20
STEPS = 10
PARTS = ("neighbours", "explicit", "assemble", "solve", "correct", "total")


def dam_break(n_across: int, cfg_kw=None):
    from sim.cases.base import assemble, lattice, tank_walls
    from sim.config import SolverConfig

    d = A / n_across
    cfg = SolverConfig(d=d, **(cfg_kw or {}))
    s = assemble(lattice(0, A, 0, 2 * A, d), [tank_walls(0, 4 * A, 0, 2.5 * A, d)], d)
    return cfg, s


def timed(n_across: int, steps: int, warmup: int, repeat: int, cfg_kw=None):
    from sim.mps import MPSScheme

    cfg, s = dam_break(n_across, cfg_kw)
    scheme = MPSScheme(cfg, s)
    for _ in range(warmup):
        scheme.step(s, scheme.stable_dt(s))
    best = None
    iters = []
    for _ in range(repeat):
        acc = dict.fromkeys(PARTS, 0.0)
        for _ in range(steps):
            info = scheme.step(s, scheme.stable_dt(s))
            iters.append(info["ppe_iters"])
            for k in PARTS:
                acc[k] += info[k]
        if best is None or acc["total"] < best["total"]:
            best = acc
    return s, {k: v / steps for k, v in best.items()}, float(np.mean(iters)), info["threads"]


def ppe_iterations(n_across: int, cfg_kw: dict, warmup: int, steps: int) -> float:
    from sim.mps import MPSScheme

    cfg, s = dam_break(n_across, cfg_kw)
    scheme = MPSScheme(cfg, s)
    its = []
    for k in range(warmup + steps):
        info = scheme.step(s, scheme.stable_dt(s))
        if k >= warmup:
            its.append((info["ppe_iters"], info["solve"]))
    its = np.array(its)
    return its[:, 0].mean(), its[:, 1].mean()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--threads", type=int, default=0, help="kernel threads (0: all)")
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args(argv)
    sizes = QUICK_SIZES if args.quick else SIZES
    steps = 3 if args.quick else STEPS
    warmup = 5 if args.quick else WARMUP
    kw = {"threads": args.threads}

    print(f"MPS step, dam break, {steps} timed steps after {warmup} (best of {args.repeat})")
    print(f"{'N all':>8} {'N fluid':>8} {'thr':>3} {'iters':>6} " +
          " ".join(f"{k + ' Mps/s':>14}" for k in PARTS) + f" {'us/particle-step':>17}")
    for n in sizes:
        s, t, it, thr = timed(n, steps, warmup, args.repeat, kw)
        N = s.N
        rates = " ".join(f"{N / t[k] / 1e6 if t[k] > 0 else float('inf'):14.3f}" for k in PARTS)
        print(f"{N:8d} {s.n_fluid:8d} {thr:3d} {it:6.1f} {rates} {t['total'] / N * 1e6:17.3f}")

    n = sizes[-1] if args.quick else sizes[1]
    print(f"\nPPE at a/d = {n} (CG iterations per step, solve time per step)")
    variants = [("warm start", {}), ("cold start", {"warm_start": False})]
    for pc in ("auto", "twolevel", "none", "jacobi", "ilu", "amg"):
        variants.append((f"preconditioner {pc}", {"preconditioner": pc}))
    variants += [("re_lap 2.1", {"re_lap": 2.1}), ("re_lap 4.0", {"re_lap": 4.0}),
                 ("ppe_tol 1e-6", {"ppe_tol": 1e-6})]
    for name, v in variants:
        it, ts = ppe_iterations(n, {**kw, **v}, warmup, steps)
        print(f"  {name:24s} {it:7.1f} iterations  {ts * 1e3:8.1f} ms")


if __name__ == "__main__":
    main()
