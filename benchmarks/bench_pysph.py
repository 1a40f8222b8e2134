"""Dam break against PySPH: wall time and front error, side by side on one machine.

Runs the 2D dam break of PySPH's ``dam_break_2d`` example (a column 1 m wide
and 2 m high against the left wall of a 4 m tank) for 1 s of simulated time
at each particle spacing of ``--d``, in this project (``sim.cases.dam_break``
with ``a = 1``) and in PySPH (WCSPH, OpenMP on every core, a fixed time step:
the example's adaptive step, CFL 0.3, blows up near t = 0.94 s, as PySPH's
issue 384 reports), this project once before PySPH and once after at each
spacing (the machine's speed drifts over minutes: the ratio is given to the
slower of its two runs, and to the faster), and prints the
fluid particles, steps, wall time and the surge front's mean relative error
against the two Martin and Moyce (1952) sets over T in [0.5, 3], raw and
after the one time shift fitted to both (:mod:`sim.validation`). The front
is the same measure in both codes: the largest x of a fluid particle with at
least 3 others within 2 d (this project's ``Z_cluster``).

PySPH runs in the Python of an environment that has it (``--pysph-python``,
default ``$PYSPH_PYTHON``): ``pip install numpy cython mako compyle cyarray
setuptools wheel`` then ``pip install --no-build-isolation pysph`` (1.0b2;
the build takes several minutes). Without one the script says so and runs
nothing. PySPH's example hard-codes the particles' mass and smoothing length
for dx = 0.03 m; the script runs a copy with both taken from ``--dx``.

Machines here differ by up to 5x, so only the ratio of the two wall times,
measured in the same minutes, means anything. Writes
``benchmarks/out/bench_pysph.txt`` and ``.json``. Takes about 17 minutes on
2 cores at the default spacings (0.03 and 0.015 m), most of it PySPH's.

With ``--rounds N`` each spacing runs PySPH N times, each run followed by
one of this project (the first preceded by one too), and the median of
the N ratios is printed as well: single ratios here have spread from 4.7
to 6.3 with the same code of both.

Usage: ``python benchmarks/bench_pysph.py [--pysph-python PATH] [--d 0.03,0.015] [--rounds N]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

OUT = ROOT / "benchmarks" / "out"
A = 1.0             # column width (m), PySPH's example
T_END = 1.0         # simulated time (s)
SPACINGS = (0.03, 0.015)
OUTPUTS = 50        # PySPH output files over the run (its --pfreq is in steps)
JOINT = ("martin_moyce_1", "martin_moyce_2")

#: run in PySPH's Python: the example copy with mass and smoothing length from --dx
PATCH = r"""
import sys, pysph.examples.dam_break_2d as m
src = open(m.__file__).read()
new = src.replace("name='fluid', x=xf, y=yf, h=h, m=m, rho=ro)",
                  "name='fluid', x=xf, y=yf, h=self.h, m=self.dx**2*ro, rho=ro)")
new = new.replace("name='boundary', x=xt, y=yt, h=h, m=m,", "name='boundary', x=xt, y=yt, h=self.h, m=self.dx**2*ro,")
if new.count("m=self.dx**2*ro") != 2:
    sys.exit("the dam_break_2d example of this PySPH does not have the expected particle set-up")
open(sys.argv[1], "w").write(new)
"""

#: run in PySPH's Python: (t, cluster front, fluid count, steps, all particles) of every output file, as JSON
FRONT = r"""
import json, sys
import numpy as np
from pysph.solver.utils import get_files, load
out, dx = sys.argv[1], float(sys.argv[2])
rows = []
for fn in get_files(out):
    d = load(fn)
    f = d["arrays"]["fluid"]
    x, y = f.get("x"), f.get("y")
    xf = float("nan")
    for i in np.argsort(-x):
        if np.count_nonzero((x - x[i]) ** 2 + (y - y[i]) ** 2 < (2 * dx) ** 2) - 1 >= 3:
            xf = float(x[i])
            break
    n_all = sum(len(a.get("x")) for a in d["arrays"].values())
    rows.append((float(d["solver_data"]["t"]), xf, int(len(x)), int(d["solver_data"]["count"]), n_all))
print(json.dumps(rows))
"""


def measures(T: np.ndarray, Z: np.ndarray) -> dict:
    """Raw and shifted errors (per cent) against both Martin and Moyce sets, and the shift."""
    from sim.validation import best_shift, front_error

    s = best_shift(T, Z, JOINT)
    return {"raw": [100 * front_error(T, Z, r) for r in JOINT], "shift": s,
            "shifted": [100 * front_error(T, Z, r, s) for r in JOINT]}


def run_ours(d: float, work: Path, tag: str = "") -> dict:
    """This project's dam break at spacing ``d`` (the case's defaults otherwise), in ``work/ours_D[tag]``."""
    from sim.simulation import resolve_case_config, run
    from sim.cases import get_case

    cfg = resolve_case_config(get_case("dam_break"), None,
                              [f"a={A}", f"d={d!r}", f"t_end={T_END}", "output_dt=0.01"])
    t0 = time.perf_counter()
    s = run("dam_break", cfg, out=work / f"ours_{d:g}{tag}", progress=False, vtu=False)
    wall = time.perf_counter() - t0
    T = np.array([r["T"] for r in s.log])
    Z = np.array([r["Z_cluster"] for r in s.log])
    return {"code": "this project", "d": d, "n_fluid": int(s.log[0]["n_fluid"]),
            "n_particles": int(s.log[0]["n_particles"]), "steps": int(s.steps),
            "wall_s": wall, **measures(T, Z)}


def run_pysph(py: str, d: float, work: Path, example: Path) -> dict:
    """PySPH's example at ``dx = d``, OpenMP, fixed step; ``OUTPUTS`` files over the run."""
    out = work / f"pysph_{d:g}"
    # the example's fixed step is 0.125 h / c0 with h = 1.3 dx and c0 = 10 sqrt(2 g 2a)
    dt = 0.125 * 1.3 * d / (10.0 * np.sqrt(2 * 9.81 * 2 * A))
    pfreq = max(1, int(round(T_END / dt / OUTPUTS)))
    cmd = [py, str(example), "--dx", repr(d), "--tf", repr(T_END), "--no-adaptive-timestep",
           "--pfreq", str(pfreq), "-d", str(out), "--openmp"]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, cwd=work)
    wall = time.perf_counter() - t0
    res = subprocess.run([py, "-c", FRONT, str(out), repr(d)], check=True, capture_output=True, text=True)
    rows = np.array(json.loads(res.stdout), dtype=np.float64)
    T = rows[:, 0] * np.sqrt(2 * 9.81 / A)
    Z = rows[:, 1] / A
    return {"code": "PySPH (WCSPH, OpenMP)", "d": d, "n_fluid": int(rows[0, 2]),
            "n_particles": int(rows[0, 4]), "steps": int(rows[-1, 3]),
            "wall_s": wall, **measures(T, Z)}


def line(r: dict) -> str:
    return (f"  {r['code']:22s} d = {r['d']:<6g} {r['n_particles']:6d} particles ({r['n_fluid']} fluid), "
            f"{r['steps']:6d} steps, "
            f"{r['wall_s']:7.1f} s; front error raw {r['raw'][0]:.1f} / {r['raw'][1]:.1f} %, "
            f"after T0 = {r['shift']:.2f}: {r['shifted'][0]:.1f} / {r['shifted'][1]:.1f} %")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--pysph-python", default=os.environ.get("PYSPH_PYTHON"),
                    help="a Python that imports pysph (default: $PYSPH_PYTHON)")
    ap.add_argument("--d", default=",".join(f"{d:g}" for d in SPACINGS), help="particle spacings (m), comma-separated")
    ap.add_argument("--rounds", type=int, default=1,
                    help="PySPH runs per spacing, each followed by a run of this project (default 1)")
    args = ap.parse_args(argv)
    if args.rounds < 1:
        print(f"error: --rounds must be at least 1, not {args.rounds}.", file=sys.stderr)
        return 2
    try:
        spacings = [float(v) for v in args.d.split(",")]
    except ValueError:
        print(f"error: --d must be spacings in metres separated by commas, not '{args.d}'.", file=sys.stderr)
        return 2
    py = args.pysph_python

    def has_pysph() -> bool:
        try:
            return subprocess.run([py, "-c", "import pysph"], capture_output=True).returncode == 0
        except OSError:
            return False

    if not py or not has_pysph():
        print("PySPH is not installed: give --pysph-python (or $PYSPH_PYTHON) a Python that imports pysph "
              "(module docstring: how to install it); nothing was run.")
        return 0
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-pysph-") as tmp:
        work = Path(tmp)
        example = work / "db2d.py"
        subprocess.run([py, "-c", PATCH, str(example)], check=True)
        for d in spacings:
            # this project before and after each PySPH run: the machine's speed drifts over minutes,
            # and the ratio to the slower of the two runs around it is the one to trust
            seq = [run_ours(d, work)]
            print(line(seq[0]), flush=True)
            ratios = []
            for k in range(args.rounds):
                seq += [run_pysph(py, d, work, example), run_ours(d, work, f"_after{k}")]
                for r in seq[-2:]:
                    print(line(r), flush=True)
                ours = [seq[-3]["wall_s"], seq[-1]["wall_s"]]
                ratios.append(seq[-2]["wall_s"] / max(ours))
                print(f"  d = {d:g}: PySPH's wall time / this project's = {ratios[-1]:.2f} "
                      f"(the slower run of this project; {seq[-2]['wall_s'] / min(ours):.2f} with the faster)",
                      flush=True)
            if args.rounds > 1:
                print(f"  d = {d:g}: over {args.rounds} PySPH runs, to the slower run around each: median "
                      f"{np.median(ratios):.2f}, from {min(ratios):.2f} to {max(ratios):.2f}", flush=True)
            rows += seq
    OUT.mkdir(parents=True, exist_ok=True)
    load = os.getloadavg()[0]
    text = [f"dam break, 1 m column, {T_END:g} s simulated, {os.cpu_count()} cores, load {load:.1f} at the end"]
    text += [line(r) for r in rows]
    (OUT / "bench_pysph.txt").write_text("\n".join(text) + "\n")
    (OUT / "bench_pysph.json").write_text(json.dumps(rows, indent=1) + "\n")
    print(f"wrote {OUT / 'bench_pysph.txt'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
