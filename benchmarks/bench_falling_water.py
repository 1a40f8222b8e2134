"""Falling water: wall time per simulated second for the ``quick`` and ``paper`` presets.

For each preset the script builds the scene, takes ``WARM_STEPS`` steps to
compile the kernels (not timed), then runs the time loop (``sim.simulation``,
frames written, no VTU) for ``T_SIM[preset]`` simulated seconds from t = 0 and
prints: particles, steps, the mean step, the wall time per step and the wall
time per simulated second. When the run is shorter than
the preset's ``t_end`` the figure per simulated second is EXTRAPOLATED from
the steps taken: ``wall / t`` uses the mean step of the start of the run,
while later, with the jet falling, the Courant bound may shorten the step
(the ``paper`` preset's ``dt_max = 5e-5 s`` binds throughout; the
``quick`` preset's 5e-4 s binds until a particle moves faster than 4 m/s).
The targets are 2 minutes (quick) and 10 minutes (paper) per simulated
second on 2 cores. The figure from the first 0.01 s is under that of a
whole run: the paper preset gives 7.3 min from its start (21.7 ms a step),
but a full 3 s run took 1,504 s, 8.4 min per simulated second (27.5 ms a
step over the first second, with the jet forming and 17k particles, 22.6 ms
over the last with 12k: the tank drains as the piston rises), so the
extrapolated figure is a lower bound.

Takes about 10 s with the kernels compiled (numba's cache), a minute more
without; ``--full`` runs both presets to their ``t_end`` (about 1 and 25
minutes on the idle machine).
Usage: ``python benchmarks/bench_falling_water.py [--quick] [--full]``.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

# ---- constants --------------------------------------------------------------
PRESETS = ("quick", "paper")
T_SIM = {"quick": 0.3, "paper": 0.01}          # simulated seconds timed per preset
T_SIM_QUICK = {"quick": 0.05, "paper": 0.002}
WARM_STEPS = 3
TARGET_MIN = {"quick": 2.0, "paper": 10.0}     # minutes of wall time per simulated second


def bench(preset: str, t_sim: float, workdir: Path) -> dict:
    from sim.cases import falling_water as fw
    from sim.mps import MPSScheme
    from sim.simulation import resolve_case_config, run

    cfg = resolve_case_config(fw, None, [f"preset={preset}"])
    full = t_sim >= cfg.t_end
    if not full:
        cfg = resolve_case_config(fw, None, [f"preset={preset}", f"t_end={t_sim}",
                                             f"output_dt={min(cfg.output_dt, t_sim)}"])
    # compile the kernels on a throw-away copy of the scene
    setup = fw.build(cfg)
    scheme = MPSScheme(cfg, setup.state)
    for _ in range(WARM_STEPS):
        scheme.step(setup.state, scheme.stable_dt(setup.state))
    t0 = time.perf_counter()
    summary = run("falling_water", cfg, out=workdir / preset, progress=False, vtu=False)
    wall = time.perf_counter() - t0
    log = summary.log
    dts = np.array([r["dt"] for r in log[1:]])
    return {"preset": preset, "particles": summary.n_particles, "steps": summary.steps, "t": summary.t,
            "wall": wall, "per_step_ms": 1e3 * wall / max(summary.steps, 1),
            "mean_dt": summary.t / max(summary.steps, 1), "min_dt": float(dts.min()) if len(dts) else float("nan"),
            "per_sim_s_min": wall / summary.t / 60.0, "full": full, "t_end": cfg.t_end if full else None}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="short runs (about a minute)")
    ap.add_argument("--full", action="store_true", help="run both presets to their t_end")
    ap.add_argument("--preset", choices=PRESETS, action="append", help="only this preset (repeatable)")
    args = ap.parse_args(argv)
    presets = args.preset or PRESETS
    print(f"falling water on {os.cpu_count()} cores (load average {os.getloadavg()[0]:.1f})")
    with tempfile.TemporaryDirectory() as tmp:
        for p in presets:
            t_sim = 1e9 if args.full else (T_SIM_QUICK if args.quick else T_SIM)[p]
            r = bench(p, t_sim, Path(tmp))
            how = "measured over the whole run" if r["full"] else \
                f"EXTRAPOLATED from the first {r['t']:.3g} s"
            print(f"{p:>6}: {r['particles']} particles, {r['steps']} steps in {r['wall']:.1f} s "
                  f"({r['per_step_ms']:.1f} ms/step, mean dt {r['mean_dt']:.2e} s, smallest output-interval "
                  f"dt {r['min_dt']:.2e} s)")
            print(f"        wall time per simulated second: {r['per_sim_s_min']:.1f} min ({how}); "
                  f"target {TARGET_MIN[p]:g} min")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
