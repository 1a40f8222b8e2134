"""Dam break: surge-front error against wall time at several resolutions.

Runs the ``dam_break`` case (column ``a = 0.146 m``, height ``2a``, tank
``4a``) at particle diameters ``a/N`` for each ``N`` in ``RESOLUTIONS`` up to
``T = t sqrt(2g/a) = 3``, compares the front ``Z = x/a`` with Martin and Moyce
(1952) and writes a table (``gallery/out/dam_break_convergence.csv``) and a
plot (``dam_break_convergence.png``: Z(T) per resolution and the mean
relative error over T in [0.5, 3] against wall time, both against the
experiment and against the finest resolution, the numerical part of it).

Takes about 30 seconds on 2 cores at the default resolutions; ``--quick``
runs two coarse resolutions in about 20 seconds.
"""

from __future__ import annotations

import argparse
import csv
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# ---- constants --------------------------------------------------------------
A = 0.146                    # column width (m)
RESOLUTIONS = (10, 15, 20, 30, 40)   # particles across the column width
QUICK_RESOLUTIONS = (8, 10)
T_MAX = 3.0                  # dimensionless end time
T_WINDOW = (0.5, 3.0)        # window of the error measure
OUT = Path(__file__).resolve().parent / "out"


def front_error(T: np.ndarray, Z: np.ndarray, window=T_WINDOW) -> float:
    """Mean relative error of Z(T) against Martin and Moyce over ``window``."""
    from sim.cases.dam_break import MARTIN_MOYCE

    Texp, Zexp = MARTIN_MOYCE[:, 0], MARTIN_MOYCE[:, 1]   # rows (T, Z)
    sel = (Texp >= window[0]) & (Texp <= window[1])
    Zsim = np.interp(Texp[sel], T, Z)
    return float(np.mean(np.abs(Zsim - Zexp[sel]) / Zexp[sel]))


def run_resolution(n_across: int, workdir: Path, **sets) -> dict:
    """Run the dam break with d = A / n_across; returns T, Z, wall time, error."""
    from sim.cases import get_case
    from sim.cases.dam_break import time_scale
    from sim.simulation import resolve_case_config, run

    mod = get_case("dam_break")
    ts = time_scale(A, 9.81)
    d = A / n_across
    items = [f"a={A}", f"d={d}", f"t_end={T_MAX * ts}", f"output_dt={0.05 * ts}"]
    items += [f"{k}={v}" for k, v in sets.items()]
    cfg = resolve_case_config(mod, None, items)
    t0 = time.perf_counter()
    summary = run("dam_break", cfg, out=workdir / f"n{n_across}", progress=False, vtu=False)
    wall = time.perf_counter() - t0
    T = np.array([r["T"] for r in summary.log])
    Z = np.array([r["Z"] for r in summary.log])
    n_fluid = int(summary.log[0]["n_fluid"])
    return {"n_across": n_across, "d": d, "n_fluid": n_fluid, "steps": summary.steps,
            "wall_s": wall, "error": front_error(T, Z), "T": T, "Z": Z}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="two coarse resolutions only")
    args = ap.parse_args(argv)
    res = QUICK_RESOLUTIONS if args.quick else RESOLUTIONS
    OUT.mkdir(parents=True, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in res:
            r = run_resolution(n, Path(tmp))
            rows.append(r)
            print(f"a/d = {n:3d}  fluid = {r['n_fluid']:5d}  steps = {r['steps']:5d}  "
                  f"wall = {r['wall_s']:7.2f} s  mean |dZ|/Z = {100 * r['error']:.1f} %")
    # numerical error: distance to the finest resolution's front over the same window
    finest = rows[-1]
    sel = (finest["T"] >= T_WINDOW[0]) & (finest["T"] <= T_WINDOW[1])
    for r in rows:
        z = np.interp(finest["T"][sel], r["T"], r["Z"])
        r["self_error"] = float(np.mean(np.abs(z - finest["Z"][sel]) / finest["Z"][sel]))
    print("distance to the finest front (a/d = %d): " % finest["n_across"] +
          ", ".join(f"a/d = {r['n_across']}: {100 * r['self_error']:.1f} %" for r in rows[:-1]))
    stem = "dam_break_convergence" + ("_quick" if args.quick else "")
    with open(OUT / f"{stem}.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["a_over_d", "d_m", "n_fluid", "steps", "wall_s", "mean_rel_front_error",
                    "mean_rel_distance_to_finest"])
        for r in rows:
            w.writerow([r["n_across"], f"{r['d']:.5g}", r["n_fluid"], r["steps"],
                        f"{r['wall_s']:.3f}", f"{r['error']:.4f}", f"{r['self_error']:.4f}"])
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from sim.cases.dam_break import MARTIN_MOYCE

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    ax1.plot(MARTIN_MOYCE[:, 0], MARTIN_MOYCE[:, 1], "ko", label="Martin & Moyce 1952")
    for r in rows:
        ax1.plot(r["T"], r["Z"], label=f"a/d = {r['n_across']}")
    ax1.set_xlabel("T = t sqrt(2g/a)")
    ax1.set_ylabel("Z = x/a")
    ax1.set_xlim(0, T_MAX)
    ax1.legend()
    ax2.semilogx([r["wall_s"] for r in rows], [100 * r["error"] for r in rows], "o-",
                 label="against Martin & Moyce")
    ax2.semilogx([r["wall_s"] for r in rows[:-1]], [100 * r["self_error"] for r in rows[:-1]], "s--",
                 label=f"against a/d = {finest['n_across']}")
    ax2.legend()
    for r in rows:
        ax2.annotate(f"a/d={r['n_across']}", (r["wall_s"], 100 * r["error"]))
    ax2.set_xlabel("wall time (s)")
    ax2.set_ylabel("mean relative front error over T in [0.5, 3] (%)")
    fig.tight_layout()
    fig.savefig(OUT / f"{stem}.png", dpi=100)
    print(f"wrote {OUT / (stem + '.csv')} and {OUT / (stem + '.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
