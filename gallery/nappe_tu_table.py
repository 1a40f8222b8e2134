"""Falling water: the nappe model's breakup length, aeration and spray against Tu, with the seeds' spread.
=======================================================================================================

For each turbulence intensity ``Tu`` and seed, a run of the falling-water
case (preset ``quick``: d = 1 cm, 0.6 m fall; here ``t_end`` 2 s and the
averaging window [1.4, 2] s, after the start-up surge) gives the nappe's
issuance at the crest edge and its time-mean centreline, and the
sub-particle nappe model (:mod:`sim.nappe`) the rest. The table prints, per
Tu, the mean over the seeds and, after ``+-``, the seeds' spread (largest
minus smallest):

* ``Tu_i``: the issuance intensity the laws take, the run's fluctuation
  ``Tu U_c`` over the speed ``V_i`` at the crest edge;
* ``V_i``, ``B_i``: the issuance read from the frames;
* ``L_b``: breakup length, the fall from the crest edge to the end of the
  non-aerated core (Castillo et al. 2015, with the run's Tu);
  ``x_fws``: the same point's distance along the nappe from the crest edge
  (beyond the resolved nappe it follows the free-fall parabola);
* ``Castillo``: the law's ``L_b`` from the seeds' mean issuance and ``Tu_i`` (the same
  definitions: issuance at the crest edge, ``F_i = V_i / sqrt(g B_i)``,
  ``L_b`` a fall), and ``L_b(Tu*)``: the law with Castillo et al.'s own
  nappe estimate ``Tu* = q^0.43 / IC`` in place of the run's Tu;
* ``law at h_c``: the law with the issuance at the critical section over
  the apex instead (``B_i = h_c = (q^2/g)^(1/3)``, ``F_i = 1``, the
  definition of ``gallery/breakup_vs_tu.py``), to show what the definition
  of the issuance is worth;
* ``a``, ``q_spray``: the aerated thickness of one face and the spray flux
  of both faces (m^2/s per unit span) at the reference fall ``H_REF``
  (0.4 m, within the resolved nappe of every run);
* ``particles``: the particles' own estimate of ``breakup.json``
  (:func:`sim.breakup.compute_breakup`, ``method="auto"``, along the
  centreline from the apex), which the law does not govern;
* ``head H``: the tank's mean level over the apex in the window
  (:func:`sim.cases.falling_water.discharge_budget`) and the crest's
  rating ``q / H^1.5`` with the piston's ``q`` (the USACE value for the WES
  crest at its design head is 2.18-2.22 m^0.5/s);
* ``free fall dx``: the resolved nappe's time-mean centreline after a fall
  of 0.3 m less the projectile's from the issuance (``V_i`` at ``theta_i``).

``--preset paper`` runs the paper's scene (d = 0.5 cm) instead. Run
folders are ``RUNS/tu_{Tu}_s{seed}`` (``RUNS/paper_tu_{Tu}_s{seed}`` for
the paper preset); missing ones are run with
``--run`` (one at a time, at lowered priority; 8-15 minutes each on 2 busy
cores), else left out. ``--quick`` runs (and reads) the coarse scene of
the test suite instead (d = 2 cm, 0.55 m fall, 1 s, window [0.6, 1] s) at
Tu 1.5 and 8 %, seed 0, under ``RUNS/quick``: the table's shape in seconds,
not its figures. Usage: ``python gallery/nappe_tu_table.py [--runs DIR]
[--preset quick|paper] [--tu 0.005,0.015,0.03,0.08] [--seeds 0,1] [--run]
[--quick]``.
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(globals().get("__file__", "_common.py")).resolve().parent))
import _common as common  # noqa: E402  (this folder's; sphinx-gallery runs a script from it, without __file__)

OUT = common.OUT / "nappe_runs"
TU_VALUES = (0.005, 0.015, 0.03, 0.08)
SEEDS = (0, 1)
PRESETS = ("quick", "paper")
H_REF = 0.4
#: the fall (m) at which the resolved nappe is held against free fall
H_FALL = 0.3


# %%
# The runs
# --------
# One run folder a value of Tu and a seed, named by both (and by the preset
# other than ``quick``); a missing one is run only when ``--run`` asks for it.

#: ``--quick``: the coarse falling water of the test suite, 1 s, and the values it runs
QUICK_SETS = [s for s in common.QUICK_RUNS["falling_water"] if not s.startswith("output_dt=")]
QUICK_TU = (0.015, 0.08)
QUICK_SEEDS = (0,)


def sets_of(preset: str, quick: bool = False) -> list[str]:
    """The ``--set`` values of a run of ``preset`` (``t_end`` 2 s, window from 1.4 s; ``quick``:
    :data:`QUICK_SETS`)."""
    return list(QUICK_SETS) if quick else [f"preset={preset}", "t_end=2.0", "breakup_t0=1.4"]


def run_folder(runs: Path, tu: float, seed: int, preset: str = "quick") -> Path:
    """The run folder of ``tu`` and ``seed`` under ``runs``."""
    return runs / f"{'' if preset == 'quick' else preset + '_'}tu_{tu:g}_s{seed}"


def run_one(folder: Path, tu: float, seed: int, preset: str = "quick", quick: bool = False) -> None:
    """Run the case at ``tu``, ``seed`` into ``folder`` at lowered priority (``quick``: :data:`QUICK_SETS`)."""
    from sim.cases import falling_water as fw
    from sim.simulation import resolve_case_config, run

    try:
        os.nice(10)
    except OSError:
        pass
    cfg = resolve_case_config(fw, None, sets_of(preset, quick) + [f"Tu={tu}", f"seed={seed}"])
    if folder.exists():
        import shutil
        shutil.rmtree(folder)
    run("falling_water", cfg, out=folder, progress=False, vtu=False)


# %%
# One row a run
# -------------
# The nappe model on the run's frames (:func:`sim.nappe.nappe_from_run`), the
# particles' own breakup point, the tank's head and the resolved nappe against
# free fall.

def free_fall_offset(st: dict, iss: dict, h: float, g: float = 9.81) -> float:
    """The time-mean centreline's x after a fall ``h`` below its start, less the projectile's from the
    issuance (speed ``V_i`` at ``theta_i`` below the horizontal, from the centreline's first station):
    the resolved nappe against free fall (air drag on a sheet of this speed is negligible)."""
    from sim.nappe import _ballistic

    th = math.radians(iss["theta_i"])
    _, end, _ = _ballistic((st["x"][0], st["y"][0]), (math.cos(th), -math.sin(th)), iss["V_i"], g, h)
    return float(np.interp(h, st["h"], st["x"]) - end[0])


def row_of(folder: Path) -> dict:
    """The numbers of one run (module docstring)."""
    from sim import io, nappe
    from sim.breakup import compute_breakup

    r = nappe.nappe_from_run(folder)
    st, b, i = r["stations"], r["breakup"], r["issuance"]
    at = {k: float(np.interp(H_REF, st["h"], st[k])) for k in ("a_top", "q_spray", "b_core", "B_g")}
    res = None
    bj = folder / io.BREAKUP_FILE
    if bj.is_file():
        res = (io.read_breakup_json(bj).get("resolved") or {}).get("x_fws")
    if res is None:
        res = compute_breakup(folder, tuple(r["t_window"]), method="auto")["x_fws"]
    from sim.cases.falling_water import discharge_budget

    try:
        budget = discharge_budget(folder, tuple(r["t_window"]))
    except KeyError:        # a run folder without the falling-water case's tank (no head to read)
        budget = {"head": math.nan, "q": math.nan}
    return {"head": budget["head"], "q": budget["q"], "fall_dx": free_fall_offset(st, i, H_FALL),
            "V_i": i["V_i"], "B_i": i["B_i"], "q_i": i["q_i"], "L_b": b["L_b"], "x_fws": b["x_fws"],
            "inside": b["within_resolved"], "Tu_star": b["Tu_star"], "a": at["a_top"],
            "q_spray": 2 * at["q_spray"], "b_core": at["b_core"], "particles": res, "Tu_resolved": i["Tu_resolved"],
            "Tu_i": i["Tu_i"]}


# %%
# The table
# ---------
# Per Tu the seeds' mean and spread of every column, with the law from the
# seeds' mean issuance.

def table(rows: dict, seeds_of: dict) -> str:
    """The markdown table of ``rows`` ({Tu: [row per seed]})."""
    from sim import nappe

    def ms(vals, fmt):
        v = np.array(vals, float)
        return f"{fmt.format(v.mean())} +- {fmt.format(np.ptp(v))}"

    out = ["| Tu | seeds | Tu_i | V_i (m/s) | B_i (m) | L_b (m of fall) | x_fws (m along) | Castillo L_b | "
           "L_b(Tu*) | law at h_c | a at 0.4 m (m) | q_spray at 0.4 m (m^2/s) | particles x_fws (m) | "
           "head H (m) | q / H^1.5 (m^0.5/s) | free fall dx at 0.3 m (mm) |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for tu in sorted(rows):
        rs = rows[tu]
        V = np.mean([r["V_i"] for r in rs])
        B = np.mean([r["B_i"] for r in rs])
        tu_i = np.mean([r["Tu_i"] for r in rs])
        law = nappe.breakup_length(tu_i, V, B)
        law_star = nappe.breakup_length(rs[0]["Tu_star"], V, B)
        q = np.mean([r["q_i"] for r in rs])
        h_c = (q * q / 9.81) ** (1.0 / 3.0)
        law_hc = nappe.breakup_length(tu, math.sqrt(9.81 * h_c), h_c)     # issuance at the critical section:
        # there the run's Tu is the intensity itself (u' over U_c, the speed there)
        out.append(f"| {tu * 100:g} % | {','.join(str(s) for s in seeds_of[tu])} | {tu_i * 100:.2f} % | {ms([r['V_i'] for r in rs], '{:.3f}')} | "
                   f"{ms([r['B_i'] for r in rs], '{:.4f}')} | {ms([r['L_b'] for r in rs], '{:.3f}')} | "
                   f"{ms([r['x_fws'] for r in rs], '{:.3f}')}{'' if all(r['inside'] for r in rs) else ' (a)'} | "
                   f"{law:.3f} | {law_star:.3f} | {law_hc:.3f} | {ms([r['a'] for r in rs], '{:.4f}')} | "
                   f"{ms([r['q_spray'] for r in rs], '{:.2e}')} | {ms([r['particles'] for r in rs], '{:.3f}')} | "
                   f"{ms([r['head'] for r in rs], '{:.4f}')} | {ms([r['q'] / r['head'] ** 1.5 for r in rs], '{:.3f}')} | "
                   f"{ms([1e3 * r['fall_dx'] for r in rs], '{:.1f}')} |")
    return "\n".join(out)


# %%
# The rows and the comparison
# ---------------------------
# Every finished run gives a row; the table is printed with, for the lowest and
# the highest Tu, the difference of their breakup points against the seeds'
# spread.

def tu_and_seeds(args) -> tuple[tuple[float, ...], tuple[int, ...]]:
    """The values of Tu and the seeds asked for (one sentence on bad ones)."""
    from sim.errors import UserError

    try:
        tus = (tuple(float(v) for v in args.tu.split(",")) if args.tu else
               QUICK_TU if args.quick else TU_VALUES)
        seeds = (tuple(int(v) for v in args.seeds.split(",")) if args.seeds else
                 QUICK_SEEDS if args.quick else SEEDS)
    except ValueError:
        raise UserError("--tu takes numbers and --seeds whole numbers, separated by commas.") from None
    if any(not 0 < t <= 0.5 for t in tus) or any(s < 0 for s in seeds):
        raise UserError("--tu values must lie in (0, 0.5] and seeds be 0 or more.")
    return tus, seeds


def tu_table(args) -> int:
    """Print the table of the runs under ``args.runs`` (running the missing ones with ``--run``)."""
    from sim.errors import UserError

    tus, seeds = tu_and_seeds(args)
    runs = Path(args.runs) / "quick" if args.quick else Path(args.runs)
    rows, seeds_of = {}, {}
    for tu in tus:
        for seed in seeds:
            f = run_folder(runs, tu, seed, args.preset)
            if not (f / "breakup.json").is_file():
                if not (args.run or args.quick):
                    continue
                run_one(f, tu, seed, args.preset, args.quick)
            rows.setdefault(tu, []).append(row_of(f))
            seeds_of.setdefault(tu, []).append(seed)
    if not rows:
        raise UserError(f"no finished run under '{runs}'; give --run to run them.")
    print(table(rows, seeds_of))
    print("(a): beyond the resolved nappe, on its free-fall continuation. Spread: largest minus smallest over "
          "the seeds.")
    lo, hi = rows.get(min(rows)), rows.get(max(rows))
    if lo is not hi and lo and hi:
        a = np.array([r["x_fws"] for r in lo])
        b = np.array([r["x_fws"] for r in hi])
        spread = max(np.ptp(a), np.ptp(b))
        head = (f"x_fws at Tu = {min(rows) * 100:g} % over {max(rows) * 100:g} %: {a.mean() / b.mean():.2f}x, "
                f"difference {a.mean() - b.mean():.3f} m")
        if min(len(a), len(b)) < 2:
            print(head + " (one seed: no spread to hold it against)")
        else:
            print(head + f" = {(a.mean() - b.mean()) / max(spread, 1e-12):.0f} times the seeds' spread "
                  f"({spread:.4f} m)")
    return 0


# %%
# The command line
# ----------------
# ``--runs DIR``, ``--tu``, ``--seeds``, ``--preset quick|paper``, ``--run``, ``--quick``.

def main(argv: list[str] | None = None) -> int:
    ap = common.parser(__doc__, quick="the coarse scene of the test suite, 1 s, Tu 1.5 and 8 %, seed 0 (run "
                                      "when missing)")
    ap.add_argument("--runs", default=str(OUT), help="folder of the run folders")
    ap.add_argument("--tu", help="comma-separated Tu values (default 0.005,0.015,0.03,0.08)")
    ap.add_argument("--seeds", help="comma-separated seeds (default 0,1)")
    ap.add_argument("--preset", default="quick", choices=PRESETS,
                    help="the case's preset: quick (d = 1 cm) or paper (d = 0.5 cm, 15-25 minutes a run)")
    ap.add_argument("--run", action="store_true", help="run the missing runs (8-15 minutes each)")
    return common.run(ap, argv, tu_table)


if __name__ == "__main__":
    common.exit_with(main())
