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


def forced_tank_config(**over):
    """The forced still tank of ``tests/test_turbulence.py`` (U = 1 m/s, so Tu is the fluctuation in m/s)."""
    from sim.cases import hydrostatic

    @dataclass(frozen=True, kw_only=True)
    class ForcedTank(hydrostatic.Config):
        def turbulence_forcing(self):
            L = 0.06
            return {"U": 1.0, "length": L, "time": L / 0.5, "x_a": -1.0, "y_b": -1.0, "ramp": 0.01,
                    "x_cut": 10.0, "box": (0.0, self.W, 0.0, self.H), "x_sps": -1.0}

    base = dict(d=0.02, H=0.4, W=0.6, Tu=TU)
    base.update(over)
    return ForcedTank(**base)


def spread(dt: float, t0: float = 0.2, t_end: float = 0.5, every: float = 2e-3, box=(0.1, 0.5, 0.08, 0.3),
           **over) -> dict:
    """Run the forced tank at the fixed step ``dt``; the spread of the core's velocities over ``[t0, t_end]``.

    Returns a dict with ``std`` (2,) ``std(u) / (Tu U)``, ``own`` (2,) ``std(u - u') / (Tu U)``,
    ``collisions`` and ``repulsions`` (per fluid particle and second) and ``steps``.
    """
    from sim.cases import hydrostatic
    from sim.mps import MPSScheme
    from sim.state import BULK, FLUID

    cfg = forced_tank_config(dt_max=dt, **over)
    state = hydrostatic.build(cfg).state
    scheme = MPSScheme(cfg, state)
    ed = scheme._eddies
    nsteps = int(round(t_end / dt))
    every_k = max(1, int(round(every / dt)))
    k0 = int(round(t0 / dt))
    us, own = [], []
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
            own.append(u - ed.sample(x[core], y[core], state.t))
    span = nsteps * dt
    return {"std": np.concatenate(us).std(0) / TU, "own": np.concatenate(own).std(0) / TU,
            "collisions": coll / (nfl * span), "repulsions": rep / (nfl * span), "steps": nsteps,
            "iters": iters / nsteps}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dt", default=DTS, help="comma-separated steps (s)")
    ap.add_argument("--t0", type=float, default=0.2)
    ap.add_argument("--t-end", type=float, default=0.5)
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--per-step", action="store_true",
                    help="the fractions per step of the scheme before (gamma 0.01, repulsion 0.2, no divergence carry)")
    args = ap.parse_args(argv)

    from sim.config import SolverConfig, _coerce, parse_sets

    over = {k: _coerce(SolverConfig, k, v) for k, v in parse_sets(args.set).items()}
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
