"""Falling water: breakup length of the nappe against the turbulence intensity Tu, beside published laws.
======================================================================================================

Runs the falling-water case at each ``Tu`` of ``TU_VALUES`` (the ``quick``
preset: 3 s at d = 1 cm, about a minute a run on idle cores, 5-6 minutes on
busy ones; ``--preset paper``: about 25 minutes a run on idle cores), reads
each run's ``breakup.json`` and plots its breakup length along the jet,
``x_fws``, against Tu with the laws. At ``Tu > 0`` that is the sub-particle
nappe model's (:mod:`sim.nappe`: the end of the non-aerated core, along the
nappe from the crest edge; ``gallery/nappe_tu_table.py`` tabulates it with
its seeds); at ``Tu = 0`` the particles' own (:mod:`sim.breakup`,
``method="auto"``: the events' mean and the intact sheet's tip weighted by
the count of isolations, from the crest apex). The laws:

* Castillo, Carrillo and Blázquez (2015), rectangular free-falling jets (the
  form of Ervine, Falvey and Withers 1997 for circular jets):
  ``L_b / (B_i F_i^2) = 0.85 / (Tu F_i^2)^0.82``;
* Horeni (1956), overflow nappes without measured turbulence (the smooth
  limit): ``L_b = 6 q^0.32`` (SI).

``B_i``, ``F_i``: thickness and Froude number of the jet where it issues,
taken at the critical section over the crest: ``B_i = h_c = (q^2 / g)^(1/3)``,
``V_i = (g q)^(1/3)``, ``F_i = V_i / sqrt(g B_i) = 1``. Writes
``gallery/out/breakup_vs_tu.png`` and ``breakup_vs_tu.json`` (one row per
Tu: ``Tu``, ``x_fws``, ``x``, ``y``, ``method``, ``n_births``,
``n_events``, ``q`` (discharge over the crest in the window), ``mass_ok``,
``wall_s``, ``law_castillo``); existing run folders under the output folder
are reused. ``--quick`` (the test suite's size): a coarse scene (d = 2 cm,
0.8 s) at two values, about half a minute.

Usage: ``python gallery/breakup_vs_tu.py [--preset quick|paper] [--tu 0,0.015,...] [--out DIR] [--quick]``.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(globals().get("__file__", "_common.py")).resolve().parent))
import _common as common  # noqa: E402  (this folder's; sphinx-gallery runs a script from it, without __file__)

OUT = common.OUT
PNG = "breakup_vs_tu.png"
TABLE = "breakup_vs_tu.json"
TU_VALUES = (0.0, 0.005, 0.015, 0.03, 0.08)
QUICK_TU = (0.0, 0.03)
QUICK_SETS = ["preset=quick", "d=0.02", "tank_length=0.3", "tank_depth=0.35", "fall_height=0.55", "level0=1.2",
              "output_dt=0.02", "dt_max=1e-3", "t_end=0.8", "breakup_t0=0.4"]
CASTILLO_K, CASTILLO_EXP = 0.85, 0.82      # Castillo et al. (2015), rectangular jets
HORENI_C, HORENI_EXP = 6.0, 0.32           # Horeni (1956), SI


# %%
# The laws
# --------
# The issuance at the critical section over the crest, Castillo et al.'s
# breakup length of a rectangular jet and Horeni's of a smooth overflow nappe.

def issuance(q: float, g: float = 9.81) -> tuple[float, float, float]:
    """``(B_i, V_i, F_i)`` at the critical section over the crest (module docstring)."""
    b = (q * q / g) ** (1.0 / 3.0)
    v = (g * q) ** (1.0 / 3.0)
    return b, v, v / math.sqrt(g * b)


def castillo_length(tu: float, q: float, g: float = 9.81) -> float:
    """Breakup length (m) of a rectangular jet, ``B_i F_i^2 K / (Tu F_i^2)^0.82``; infinite at Tu = 0."""
    if tu <= 0:
        return math.inf
    b, _, f = issuance(q, g)
    return b * f * f * CASTILLO_K / (tu * f * f) ** CASTILLO_EXP


def horeni_length(q: float) -> float:
    """Horeni's (1956) breakup length of an overflow nappe (m), ``6 q^0.32``."""
    return HORENI_C * q ** HORENI_EXP


# %%
# One run a value
# ---------------
# The falling-water case at one ``Tu`` (a run folder left by an earlier call is
# reused) and the row of the table: the breakup point, the crest discharge, the
# mass balance and the laws.

def run_one(out: Path, sets: list[str], tu: float) -> dict:
    """Run (or reuse) the case at ``tu`` in ``out``; the row of the table."""
    from sim import io
    from sim.cases import falling_water as fw
    from sim.simulation import resolve_case_config, run

    cfg = resolve_case_config(fw, None, sets + [f"Tu={tu}"])
    wall = float("nan")
    if not (out / "breakup.json").is_file():
        if out.exists():
            import shutil
            shutil.rmtree(out)
        t0 = time.perf_counter()
        s = run("falling_water", cfg, out=out, progress=False, vtu=False)
        wall = time.perf_counter() - t0
        print(f"Tu = {tu:g}: {s.t:.3g} s simulated in {wall:.0f} s", flush=True)
    r = json.loads((out / "breakup.json").read_text())
    log = io.read_log(out)
    n0 = log[0]["n_fluid"]
    if not np.isfinite(wall):
        wall = float(log[-1]["wall_s"])
    window = fw.averaging_window(cfg)
    q = fw.crest_discharge(out, window)["q"]
    return {"Tu": tu, "x_fws": r["x_fws"], "x": r["x"], "y": r["y"], "method": r["method"],
            "n_births": r["n_births"], "n_events": r["n_events"], "q": q, "q_target": cfg.q,
            "mass_ok": all(row["n_fluid"] + row["removed"] == n0 for row in log), "wall_s": wall,
            "law_castillo": castillo_length(tu, cfg.q, cfg.g), "law_horeni": horeni_length(cfg.q),
            "fall_height": cfg.fall_height}


# %%
# The figure
# ----------
# The breakup lengths against Tu on log axes, over the two laws and the fall
# height of the scene.

def plot(rows: list[dict], png: Path, title: str) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    q = rows[0]["q_target"]
    fig, ax = plt.subplots(figsize=(7, 4.6), dpi=110)
    tus = np.logspace(-3, math.log10(0.12), 200)
    ax.plot(tus * 100, [castillo_length(t, q) for t in tus], "k-", label="Castillo et al. 2015 (rectangular jets)")
    ax.axhline(horeni_length(q), color="k", ls="--", label=f"Horeni 1956, smooth ({horeni_length(q):.2f} m)")
    ax.axhline(rows[0]["fall_height"], color="0.5", ls=":", label="fall height of the scene")
    xs = [max(r["Tu"], 1e-3) * 100 for r in rows]
    style = {"nappe": ("D", "#2a9d3f", "nappe model: end of the core, from the crest edge"),
             "events": ("o", "#1f5fbf", "2D MPS: mean of isolation events (label: isolations)")}
    other = ("s", "#ff6a00", "2D MPS: events' mean and intact tip, weighted (label: isolations)")
    for r, x in zip(rows, xs):
        mk, col, _ = style.get(r["method"], other)
        ax.plot(x, r["x_fws"], mk, color=col, ms=8)
        ax.annotate(f"{r['n_births']}", (x, r["x_fws"]), textcoords="offset points", xytext=(6, 4), fontsize=8)
    for mk, col, lab in {style.get(r["method"], other) for r in rows}:
        ax.plot([], [], mk, color=col, label=lab)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("Tu (%)  [Tu = 0 drawn at 0.1 %]")
    ax.set_ylabel("breakup length along the jet (m)")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7.5, loc="upper right")
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    tmp = png.with_suffix(".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(png)
    return png


# %%
# The table and the figure
# ------------------------
# One run a value of Tu, under the output folder; the rows go to the JSON table
# and the figure, and a line each is printed.

def tu_values(args) -> tuple[float, ...]:
    """The values of Tu to run: ``--tu``, else those of the size asked for."""
    from sim.errors import UserError

    try:
        return tuple(float(v) for v in args.tu.split(",")) if args.tu else (QUICK_TU if args.quick else TU_VALUES)
    except ValueError:
        raise UserError(f"--tu must be numbers separated by commas, not '{args.tu}'.") from None


def breakup_table(args) -> int:
    """Run (or reuse) every value of Tu and write the table and the figure."""
    tus = tu_values(args)
    out = common.out_folder(args.out)
    tag = "coarse" if args.quick else args.preset
    sets = QUICK_SETS if args.quick else [f"preset={args.preset}"]
    t0 = time.perf_counter()
    rows = [run_one(out / f"runs_{tag}" / f"tu_{tu:g}", sets, tu) for tu in tus]
    stem = "breakup_vs_tu" + ("" if tag == "quick" else f"_{tag}")
    table = out / f"{stem}.json"
    table.write_text(json.dumps(rows, indent=1) + "\n")
    png = plot(rows, out / f"{stem}.png", f"Breakup length against Tu, falling water ({tag}, q = "
                                          f"{rows[0]['q_target']:g} m^2/s)")
    for r in rows:
        print(f"Tu = {r['Tu']:<6g} x_fws = {r['x_fws']:.3f} m ({r['method']}, {r['n_births']} isolations in "
              f"{r['n_events']} events), q = {r['q']:.4f} m^2/s ({r['q'] / r['q_target'] - 1:+.1%}), "
              f"mass {'exact' if r['mass_ok'] else 'NOT exact'}, {r['wall_s']:.0f} s; law (Castillo) "
              f"{r['law_castillo']:.2f} m")
    print(f"wrote {png} and {table} in {time.perf_counter() - t0:.0f} s")
    return 0


# %%
# The command line
# ----------------
# ``--preset quick|paper``, ``--tu``, ``--out``, ``--quick``.

def main(argv: list[str] | None = None) -> int:
    ap = common.parser(__doc__, quick="coarse scene, two values (test size)", out=OUT,
                       out_help="output folder (run folders go under it)")
    ap.add_argument("--preset", default="quick", choices=("quick", "paper"))
    ap.add_argument("--tu", help="comma-separated Tu values (default: TU_VALUES)")
    return common.run(ap, argv, breakup_table)


if __name__ == "__main__":
    common.exit_with(main())
