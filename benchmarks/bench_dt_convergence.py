"""Convergence in the time step: the forced still tank's velocity spread at several steps.

The tank of ``tests/test_turbulence.py`` (the hydrostatic case, d = 2 cm,
H = 0.4 m, W = 0.6 m, forced everywhere by the synthetic eddies at Tu U =
0.05 m/s, L = 6 cm) is advanced at a fixed step ``dt`` for each step of
``--dt`` and the velocities of the bulk fluid away from the walls and the
surface are sampled every ``--every`` seconds over ``[--t0, --t-end]``.
Printed for each step: ``std(u) / (Tu U)`` of both components, and the
scheme's own part ``std(u - u') / (Tu U)`` (``u'`` the imposed field at
the particle), with the counts of collisions and repulsions per particle
and second. A converged scheme gives the same row at every step.

Usage::

    python benchmarks/bench_dt_convergence.py [--dt 1e-3,5e-4,2.5e-4,1e-4,5e-5] [--t-end 0.5]
        [--set NAME=VALUE ...]
    python benchmarks/bench_dt_convergence.py --d 0.02,0.01,0.005 --dt 1e-3,5e-4,2.5e-4 --t-end 0.35
        [--length 0.06 | --length-per-d 3] [--eddy-speed 0.5] [--where] [--target] [--set NAME=VALUE ...]

``--d 0.02,0.01,0.005`` gives instead one row per particle spacing (the
tank's size kept; ``--dt`` one step for all or one per spacing), at the
integral length ``--length`` (default 6 cm) or ``--length-per-d`` times
``d``, and the integral time ``L / --eddy-speed`` (default 0.5 m/s, so
0.12 s): with ``std(u')`` of the imposed field at the same particles and
times, the correlation of ``u'`` with the own part, and ``rest``, the
spread left after the own part's regression on ``u'`` (``std(u) ^ 2 = (1 +
beta) ^ 2 std(u') ^ 2 + rest ^ 2``). ``--where`` adds where the own part
lives (coherent over the core, over 5 cm cells, within them, in bands);
``--target`` runs the experiment of :func:`target_scheme` (the pressure
acting on ``u - u'`` only).

``--set`` overrides solver parameters (``div_tau=0``, ``ppe_tau=0.1``, ``repulsion_stiffness=0``, ...)
for every run. ``--per-step`` runs the scheme as it was with fractions per
step: the whole divergence removed at every step (``div_tau = 0``), the
density weight ``gamma = 0.01`` and the repulsion's share 0.2 of the deficit
at every step (``ppe_tau = dt / 0.01``, ``depth_tau = 0``, ``repulsion_stiffness = 0.2 /
dt^2``), which gives the table before the relaxations were written as rates.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np

# ---- constants --------------------------------------------------------------
DTS = "1e-3,5e-4,2.5e-4,1e-4,5e-5"
#: Tu U of the forced tank (m/s): U = 1 m/s
TU = 0.05


#: integral length of the forced tank (m)
LENGTH = 0.06


#: the speed ``L / T`` that sets the integral time ``T`` from the integral length (m/s)
EDDY_SPEED = 0.5


def forced_tank_config(length: float = LENGTH, eddy_speed: float = EDDY_SPEED, **over):
    """The forced still tank of ``tests/test_turbulence.py`` (U = 1 m/s, so Tu is the fluctuation in m/s).

    ``length``: the field's integral length ``L`` (m); its integral time is ``L / eddy_speed`` (``L / 0.5``
    in the test).
    """
    from sim.cases import hydrostatic

    @dataclass(frozen=True, kw_only=True)
    class ForcedTank(hydrostatic.Config):
        def turbulence_forcing(self):
            L = length
            return {"U": 1.0, "length": L, "time": L / eddy_speed, "x_a": -1.0, "y_b": -1.0, "ramp": 0.01,
                    "x_cut": 10.0, "box": (0.0, self.W, 0.0, self.H), "x_sps": -1.0}

    base = dict(d=0.02, H=0.4, W=0.6, Tu=TU)
    base.update(over)
    return ForcedTank(**base)


def target_scheme():
    """:class:`sim.mps.MPSScheme` with the imposed field as a target velocity (an experiment, ``--target``).

    The source of the pressure equation takes the divergence of the scheme's own part ``u* - u'``
    (``u'`` the field the forcing has put into the particle, ``chi(x') u'(x', t + dt)``), not of
    ``u*``: the pressure acts on the difference from the imposed field, so the discrete divergence
    of ``u'`` on the particles is not removed. Walls carry no ``u'`` and do not block it.
    """
    from sim.mps import MPSScheme
    from sim.state import FLUID

    class Target(MPSScheme):
        _carried = None

        def _turbulence(self, state, nb, u_star, r_star, dt):
            forced = super()._turbulence(state, nb, u_star, r_star, dt)
            ed = self._eddies
            fl = state.kind == FLUID
            xp = state.pos + dt * state.vel
            now = np.zeros((state.N, 2))
            before = np.zeros((state.N, 2))
            now[fl] = ed.sample(xp[fl, 0], xp[fl, 1], state.t + dt)
            if state.step > 0:
                before[fl] = ed.sample(state.pos[fl, 0], state.pos[fl, 1], state.t)
            self._carried = (now, before)
            return forced

        def _pressure_system(self, state, pairs, u_star, r_star, dt, h):
            now, before = self._carried
            vel = state.vel
            state.vel = vel - before
            try:
                return super()._pressure_system(state, pairs, u_star - now, r_star, dt, h)
            finally:
                state.vel = vel

    return Target


def spread(dt: float, t0: float = 0.2, t_end: float = 0.5, every: float = 2e-3, box=(0.1, 0.5, 0.08, 0.3),
           length: float = LENGTH, eddy_speed: float = EDDY_SPEED, target: bool = False, **over) -> dict:
    """Run the forced tank at the fixed step ``dt``; the spread of the core's velocities over ``[t0, t_end]``.

    Returns a dict with ``std`` (2,) ``std(u) / (Tu U)``, ``own`` (2,) ``std(u - u') / (Tu U)``,
    ``field`` (2,) ``std(u') / (Tu U)`` of the imposed field at the same particles and times,
    ``corr`` (2,) the correlation of ``u'`` with the own part ``u - u'``, ``beta`` (2,) the own
    part's regression on ``u'`` (``cov / var u'``) and ``rest`` (2,) the spread of what is left,
    ``std(u - (1 + beta) u') / (Tu U)``; ``collisions`` and ``repulsions`` (per fluid particle and
    second), ``steps``, ``n_fluid`` and ``n_core`` (the core's particles, averaged over the samples).
    """
    from sim.cases import hydrostatic
    from sim.mps import MPSScheme
    from sim.state import BULK, FLUID

    cfg = forced_tank_config(length, eddy_speed, dt_max=dt, **over)
    state = hydrostatic.build(cfg).state
    scheme = (target_scheme() if target else MPSScheme)(cfg, state)
    ed = scheme._eddies
    nsteps = int(round(t_end / dt))
    every_k = max(1, int(round(every / dt)))
    k0 = int(round(t0 / dt))
    us, fs, xs, ks = [], [], [], []
    coll = rep = iters = 0
    nfl = int(np.sum(state.kind == FLUID))
    for k in range(1, nsteps + 1):
        info = scheme.step(state, dt)
        coll += info["collisions"]
        rep += info.get("repulsions", 0)
        iters += info["ppe_iters"]
        if k > k0 and k % every_k == 0:
            f = (state.kind == FLUID) & (state.label == BULK)
            x, y = state.pos[:, 0], state.pos[:, 1]
            core = f & (x > box[0]) & (x < box[1]) & (y > box[2]) & (y < box[3])
            u = state.vel[core]
            us.append(u)
            fs.append(ed.sample(x[core], y[core], state.t))
            xs.append(state.pos[core])
            ks.append(np.full(int(core.sum()), len(us) - 1))
    span = nsteps * dt
    u, f = np.concatenate(us), np.concatenate(fs)
    own = u - f
    cov = ((own - own.mean(0)) * (f - f.mean(0))).mean(0)
    beta = cov / f.var(0)
    return {"std": u.std(0) / TU, "own": own.std(0) / TU, "field": f.std(0) / TU,
            "corr": cov / (own.std(0) * f.std(0)), "beta": beta, "rest": (u - (1 + beta) * f).std(0) / TU,
            "collisions": coll / (nfl * span), "repulsions": rep / (nfl * span), "steps": nsteps,
            "iters": iters / nsteps, "n_fluid": nfl, "n_core": len(u) / len(us),
            "samples": (np.concatenate(xs), np.concatenate(ks), u, f)}


def where_own(r: dict, box=(0.1, 0.5, 0.08, 0.3), cell: float = 0.05) -> dict:
    """Where the own part ``u - u'`` of a :func:`spread` result lives, over ``Tu U``.

    ``coherent``: the spread of the core's mean of it over the samples (a flow uniform over the
    core, such as a sloshing mode); ``cells``: of its means over cells of ``cell`` (m) at each
    sample; ``within``: of what is left inside the cells; ``bands_y`` / ``bands_x``: its spread in
    three bands of the core from the bottom up / from the left wall on.
    """
    pos, k, u, f = r["samples"]
    own = u - f
    n = k.max() + 1
    cnt = np.bincount(k, minlength=n)[:, None]
    mean = np.stack([np.bincount(k, own[:, c], n) for c in (0, 1)], 1) / cnt
    ix = np.floor((pos[:, 0] - box[0]) / cell).astype(int)
    iy = np.floor((pos[:, 1] - box[2]) / cell).astype(int)
    key = (k * 1000 + ix) * 1000 + iy
    _, inv, cc = np.unique(key, return_inverse=True, return_counts=True)
    cm = np.stack([np.bincount(inv, own[:, c]) for c in (0, 1)], 1) / cc[:, None]
    out = {"coherent": mean.std(0) / TU, "cells": cm[inv].std(0) / TU, "within": (own - cm[inv]).std(0) / TU}
    for name, col, lo, hi in (("bands_y", 1, box[2], box[3]), ("bands_x", 0, box[0], box[1])):
        b = np.minimum(((pos[:, col] - lo) / (hi - lo) * 3).astype(int), 2)
        out[name] = [own[b == j].std(0) / TU for j in range(3)]
    return out


def _resolution(args, over) -> int:
    """The rows over the spacings of ``--d`` (one step each, ``--dt`` matched to them or one for all)."""
    ds = [float(v) for v in args.d.split(",")]
    dts = [float(v) for v in args.dt.split(",")]
    if len(dts) == 1:
        dts = dts * len(ds)
    if len(dts) != len(ds):
        raise SystemExit("--dt: one step, or one per spacing of --d")
    print(f"forced still tank, 0.6 x 0.4 m, Tu U = {TU} m/s, window [{args.t0}, {args.t_end}] s"
          + f", T = L / {args.eddy_speed} m/s" + (f", {over}" if over else "")
          + (", pressure on u - u'" if args.target else ""))
    print(f"{'d (m)':>6} {'L (m)':>7} {'L/d':>5} {'dt (s)':>8} {'fluid':>6} {'core':>5} {'std u':>6} {'std v':>6} "
          f"{'uf u':>6} {'uf v':>6} {'own u':>6} {'own v':>6} {'corr u':>6} {'corr v':>6} {'rest u':>6} "
          f"{'rest v':>6} {'rep/p/s':>8} {'wall (s)':>8}")
    for d, dt in zip(ds, dts):
        L = args.length if args.length else args.length_per_d * d
        t = time.perf_counter()
        r = spread(dt, t0=args.t0, t_end=args.t_end, length=L, eddy_speed=args.eddy_speed, target=args.target, d=d,
                   **over)
        print(f"{d:6.4f} {L:7.4f} {L / d:5.1f} {dt:8.1e} {r['n_fluid']:6d} {r['n_core']:5.0f} "
              f"{r['std'][0]:6.3f} {r['std'][1]:6.3f} {r['field'][0]:6.3f} {r['field'][1]:6.3f} "
              f"{r['own'][0]:6.3f} {r['own'][1]:6.3f} {r['corr'][0]:6.3f} {r['corr'][1]:6.3f} "
              f"{r['rest'][0]:6.3f} {r['rest'][1]:6.3f} {r['repulsions']:8.1f} {time.perf_counter() - t:8.1f}",
              flush=True)
        if args.where:
            w = where_own(r)
            fmt = lambda a: f"{a[0]:.3f} / {a[1]:.3f}"
            print(f"    own part: coherent over the core {fmt(w['coherent'])}, over 5 cm cells {fmt(w['cells'])}, "
                  f"within them {fmt(w['within'])}; bottom / middle / top band "
                  + ", ".join(fmt(a) for a in w["bands_y"]) + "; left / middle / right "
                  + ", ".join(fmt(a) for a in w["bands_x"]), flush=True)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dt", default=DTS, help="comma-separated steps (s)")
    ap.add_argument("--t0", type=float, default=0.2)
    ap.add_argument("--t-end", type=float, default=0.5)
    ap.add_argument("--d", default=None,
                    help="comma-separated particle spacings (m): one row per spacing, the tank's size kept, with "
                         "the field's own spread, the correlation of the own part with it and the rest")
    ap.add_argument("--length", type=float, default=None,
                    help=f"with --d: the integral length L (m) at every spacing (default {LENGTH})")
    ap.add_argument("--length-per-d", type=float, default=None, help="with --d: L = this times d")
    ap.add_argument("--eddy-speed", type=float, default=EDDY_SPEED,
                    help=f"with --d: the integral time is L / this (m/s; default {EDDY_SPEED})")
    ap.add_argument("--where", action="store_true", help="with --d: where the own part lives (where_own)")
    ap.add_argument("--target", action="store_true",
                    help="with --d: the pressure acts on u - u' only (target_scheme, an experiment)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--per-step", action="store_true",
                    help="the fractions per step of the scheme before (gamma 0.01, repulsion 0.2, no divergence carry)")
    args = ap.parse_args(argv)

    from sim.config import SolverConfig, _coerce, parse_sets

    over = {k: _coerce(SolverConfig, k, v) for k, v in parse_sets(args.set).items()}
    if args.d is not None:
        if args.length is None and args.length_per_d is None:
            args.length = LENGTH
        return _resolution(args, over)
    print(f"forced still tank, d = 2 cm, Tu U = {TU} m/s, window [{args.t0}, {args.t_end}] s"
          + (f", {over}" if over else "") + (", fractions per step" if args.per_step else ""))
    print(f"{'dt (s)':>9} {'std u/TuU':>10} {'std v/TuU':>10} {'own u':>7} {'own v':>7} "
          f"{'coll/p/s':>9} {'rep/p/s':>9} {'CG/step':>8} {'wall (s)':>9}")
    rows = []
    for dt in (float(s) for s in args.dt.split(",")):
        t = time.perf_counter()
        step = {"div_tau": 0.0, "ppe_tau": dt / 0.01, "depth_tau": 0.0, "repulsion_stiffness": 0.2 / dt**2} if args.per_step else {}
        r = spread(dt, t0=args.t0, t_end=args.t_end, **{**step, **over})
        rows.append(r)
        print(f"{dt:9.2e} {r['std'][0]:10.3f} {r['std'][1]:10.3f} {r['own'][0]:7.3f} {r['own'][1]:7.3f} "
              f"{r['collisions']:9.2f} {r['repulsions']:9.2f} {r['iters']:8.1f} {time.perf_counter() - t:9.1f}", flush=True)
    s = np.array([r["std"] for r in rows])
    print(f"largest / smallest spread: u {s[:, 0].max() / s[:, 0].min():.3f}, v {s[:, 1].max() / s[:, 1].min():.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
