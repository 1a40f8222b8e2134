"""Dam break against SPlisHSPlasH (DFSPH): steps, wall and CPU time and front error, side by side.

Runs the 2D dam break of a column 1 m wide and 2 m high against the left
wall of a 4 m tank for 1 s of simulated time at d = 0.015 m (8,778 fluid
particles), in this project (``sim.cases.dam_break`` with ``a = 1``, every
setting at its default unless ``--set`` changes it) and in SPlisHSPlasH 2.19
(Bender and Koschier's divergence-free SPH, the scene ``scene/db2d.json`` of
the installed peer: CFL 0.4, steps up to 5e-3 s, a volume map for the
walls), at each thread count of ``--threads`` (``NUMBA_NUM_THREADS`` for this
project, ``OMP_NUM_THREADS`` for the peer, each run in a process of its
own), ``--rounds`` rounds per thread count. A round runs both codes back to
back, this project first in even rounds and the peer first in odd ones (the
machine's speed drifts over minutes: only ratios of runs made in the same
minutes mean anything).

It prints, for every run, the steps, the wall and CPU time of the stepping
(this project: from the first step to the last frame written, after the
kernels are compiled; the peer: its ``summary.json``'s ``loop_s`` and
``loop_cpu_s``), the cost per step and the surge front's mean relative error
against the two Martin and Moyce (1952) sets over T in [0.5, 3], raw and
after the one time shift fitted to both, by :mod:`sim.validation` for both
codes (the front: the largest x of a fluid particle with at least 3 others
closer than 2 d, this project's ``Z_cluster``, and the rule of the peer's
``front.py``, whose own errors, a shift on a 0.01 grid in [0, 0.4], are
printed beside), then per thread count the median and the range of the
ratios of this project's wall time, steps and cost per step to the peer's.

The peer is the one that ``setup.sh DEST`` of its folder installs
(``pysplishsplash==2.19.0`` in ``DEST/venv``, with ``run.sh`` and
``front.py``): ``--splish DEST`` or ``$SPLISH_DIR`` names it. Without one
the script says so and runs nothing (exit status 2). Writes
``benchmarks/out/bench_splish.txt`` and ``.json``.

References: J. Bender and D. Koschier, Divergence-free smoothed particle
hydrodynamics, Proc. ACM SIGGRAPH/Eurographics SCA (2015) 147-155; Divergence-free
SPH for incompressible and viscous fluids, IEEE TVCG 23 (2017) 1193-1206.
J. C. Martin and W. J. Moyce, Phil. Trans. R. Soc. A 244 (1952) 312-324.

Usage: ``python benchmarks/bench_splish.py [--splish DEST] [--threads 1,2] [--rounds 3,2] [--set NAME=VALUE ...]``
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
A = 1.0             # column width (m)
D = 0.015           # particle spacing (m), the peer scene's (particleRadius 0.0075)
T_END = 1.0         # simulated time (s)
OUTPUT_DT = 0.02    # the peer scene's frame interval (s)
JOINT = ("martin_moyce_1", "martin_moyce_2")

#: run in a process of its own, so that NUMBA_NUM_THREADS is read at import: this project's dam break,
#: the kernels compiled first (from the on-disk cache when warm), then timed; prints JSON
OURS = r"""
import json, sys, time
from sim.cases import get_case
from sim.simulation import resolve_case_config, run
from sim.warmup import compile_kernels, kernels_cold
out, sets = sys.argv[1], json.loads(sys.argv[2])
if kernels_cold():
    compile_kernels()
cfg = resolve_case_config(get_case("dam_break"), None, sets)
w0, c0 = time.perf_counter(), time.process_time()
s = run("dam_break", cfg, out=out, progress=False, vtu=False)
wall, cpu = time.perf_counter() - w0, time.process_time() - c0
print(json.dumps({"steps": int(s.steps), "wall_s": wall, "cpu_s": cpu, "n_fluid": int(s.log[0]["n_fluid"]),
                  "n_particles": int(s.log[0]["n_particles"]), "T": [r["T"] for r in s.log],
                  "Z": [r["Z_cluster"] for r in s.log], "bounds": s.bounds}))
"""


def measures(T, Z) -> dict:
    """Raw and shifted errors (per cent) against both Martin and Moyce sets, and the shift (sim.validation)."""
    from sim.validation import best_shift, front_error

    T, Z = np.asarray(T, float), np.asarray(Z, float)
    s = best_shift(T, Z, JOINT)
    return {"raw": [100 * front_error(T, Z, r) for r in JOINT], "shift": s,
            "shifted": [100 * front_error(T, Z, r, s) for r in JOINT]}


def peer_front(dest: Path, run_dir: Path) -> dict:
    """The peer's ``front.py`` on a run folder: its T, Z and its own errors."""
    js = run_dir / "front.json"
    subprocess.run([str(dest / "venv" / "bin" / "python"), str(dest / "front.py"), str(run_dir), "--a", repr(A),
                    "--quiet", "--json", str(js)], check=True, capture_output=True)
    f = json.loads(js.read_text())
    c = f["cluster"]
    T = np.asarray(f["t"]) * np.sqrt(2 * 9.81 / A)
    return {"T": T.tolist(), "Z": f["Z"],
            "front_py": {"raw": [c["raw_mm1"], c["raw_mm2"]], "shift": c["shift"],
                         "shifted": [c["shift_mm1"], c["shift_mm2"]]}}


def run_ours(threads: int, work: Path, tag: str, sets: list[str]) -> dict:
    out = work / f"ours_{tag}"
    env = {**os.environ, "NUMBA_NUM_THREADS": str(threads), "OMP_NUM_THREADS": str(threads),
           "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    allsets = [f"a={A}", f"d={D!r}", f"t_end={T_END}", f"output_dt={OUTPUT_DT}", "threads=0", *sets]
    res = subprocess.run([sys.executable, "-c", OURS, str(out), json.dumps(allsets)], check=True,
                         capture_output=True, text=True, env=env, cwd=ROOT)
    r = json.loads(res.stdout.strip().splitlines()[-1])
    return {"code": "this project (MPS)", "threads": threads, **r, **measures(r["T"], r["Z"])}


def run_peer(dest: Path, threads: int, work: Path, tag: str) -> dict:
    out = work / f"splish_{tag}"
    env = {**os.environ, "OMP_NUM_THREADS": str(threads)}
    subprocess.run([str(dest / "run.sh"), str(out), "--t-end", repr(T_END), "--output-dt", repr(OUTPUT_DT)],
                   check=True, capture_output=True, env=env)
    s = json.loads((out / "summary.json").read_text())
    f = peer_front(dest, out)
    return {"code": "SPlisHSPlasH (DFSPH)", "threads": threads, "steps": int(s["steps"]), "wall_s": s["loop_s"],
            "cpu_s": s["loop_cpu_s"], "n_fluid": int(s["particles"]), "n_particles": int(s["particles"]),
            "T": f["T"], "Z": f["Z"], "front_py": f["front_py"], **measures(f["T"], f["Z"])}


def line(r: dict) -> str:
    text = (f"  {r['code']:21s} {r['threads']} thr {r['steps']:5d} steps  wall {r['wall_s']:6.1f} s  "
            f"CPU {r['cpu_s']:6.1f} s  {1e3 * r['wall_s'] / r['steps']:5.2f} ms/step  front raw "
            f"{r['raw'][0]:4.1f} / {r['raw'][1]:4.1f} %, after dT = {r['shift']:.2f}: "
            f"{r['shifted'][0]:.1f} / {r['shifted'][1]:.1f} %")
    if "bounds" in r:
        text += "  steps set by " + ", ".join(f"{k} {v}" for k, v in sorted(r["bounds"].items()))
    if "front_py" in r:
        fp = r["front_py"]
        text += f"  (front.py: dT = {fp['shift']:.2f}, {fp['shifted'][0]:.1f} / {fp['shifted'][1]:.1f} %)"
    return text


def spread(v) -> str:
    return f"median {np.median(v):.2f}, from {min(v):.2f} to {max(v):.2f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--splish", default=os.environ.get("SPLISH_DIR"),
                    help="the folder setup.sh installed the peer into (default: $SPLISH_DIR)")
    ap.add_argument("--threads", default="1,2", help="thread counts, comma-separated (default 1,2)")
    ap.add_argument("--rounds", default="3", help="rounds per thread count: one number, or one per thread count")
    ap.add_argument("--set", action="append", default=[], help="NAME=VALUE for this project's run (repeatable)")
    args = ap.parse_args(argv)
    try:
        threads = [int(v) for v in args.threads.split(",")]
        rounds = [int(v) for v in args.rounds.split(",")]
    except ValueError:
        print("error: --threads and --rounds take whole numbers separated by commas.", file=sys.stderr)
        return 2
    if len(rounds) == 1:
        rounds = rounds * len(threads)
    if len(rounds) != len(threads) or min(rounds) < 1 or min(threads) < 1:
        print("error: give --rounds one positive number, or one for each thread count.", file=sys.stderr)
        return 2
    dest = Path(args.splish) if args.splish else None
    if dest is None or not (dest / "run.sh").is_file() or not (dest / "venv" / "bin" / "python").is_file():
        print("SPlisHSPlasH is not installed: give --splish (or $SPLISH_DIR) the folder its setup.sh DEST "
              "installed it into; nothing was run.")
        return 2
    rows, summary = [], []
    with tempfile.TemporaryDirectory(prefix="bench-splish-") as tmp:
        work = Path(tmp)
        for th, n in zip(threads, rounds):
            ratios = {"wall": [], "steps": [], "per_step": [], "cpu": []}
            for k in range(n):
                order = ("ours", "peer") if k % 2 == 0 else ("peer", "ours")
                got = {}
                for who in order:
                    tag = f"{th}_{k}"
                    got[who] = run_ours(th, work, tag, args.set) if who == "ours" else run_peer(dest, th, work, tag)
                    print(line(got[who]), flush=True)
                    rows.append(got[who])
                o, p = got["ours"], got["peer"]
                ratios["wall"].append(o["wall_s"] / p["wall_s"])
                ratios["cpu"].append(o["cpu_s"] / p["cpu_s"])
                ratios["steps"].append(o["steps"] / p["steps"])
                ratios["per_step"].append((o["wall_s"] / o["steps"]) / (p["wall_s"] / p["steps"]))
            text = (f"  {th} thread{'s' if th > 1 else ''}, {n} round{'s' if n > 1 else ''}, this project / "
                    f"SPlisHSPlasH: wall {spread(ratios['wall'])}; CPU {spread(ratios['cpu'])}; steps "
                    f"{spread(ratios['steps'])}; wall per step {spread(ratios['per_step'])}")
            print(text, flush=True)
            summary.append({"threads": th, "rounds": n, "ratios": ratios, "text": text})
    OUT.mkdir(parents=True, exist_ok=True)
    load = os.getloadavg()
    head = [f"dam break, a = {A:g} m, d = {D:g} m, {T_END:g} s simulated, {os.cpu_count()} cores, load "
            f"{load[0]:.1f} / {load[1]:.1f} (1 / 5 min) at the end" + (f"; this project with {' '.join(args.set)}"
                                                                      if args.set else "")]
    text = head + [line(r) for r in rows] + [s["text"] for s in summary]
    (OUT / "bench_splish.txt").write_text("\n".join(text) + "\n")
    (OUT / "bench_splish.json").write_text(json.dumps({"runs": rows, "summary": summary, "sets": args.set},
                                                      indent=1) + "\n")
    print("\n".join(text[:1] + text[-len(summary):]))
    print(f"wrote {OUT / 'bench_splish.txt'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
