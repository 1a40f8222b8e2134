"""Dam break: the surge front against three measured fronts, at several resolutions.
=================================================================================

Runs the ``dam_break`` case (column ``a = 0.146 m``, height ``2a``, tank
``4a``) at particle diameters ``a/N`` for each ``N`` in ``RESOLUTIONS`` up to
``T = t sqrt(2g/a) = 3`` and judges the front ``Z = x/a`` (both measures of
``sim.cases.dam_break``: ``cluster``, the spray-free measure of the
comparison with PySPH, and ``edge``, the case's own) against the two Martin
and Moyce (1952) sets (a = 1.125 in and 2.25 in) and Koshizuka and Oka's
(1996) measured front, with the measures of ``sim.validation``: the raw mean
relative error over T in [0.5, 3], the least-squares shift ``T0`` of the
experiment's clock (positive: the computed front runs ahead), the error after
it and the front speed ``dZ/dT`` over T in [1.5, 3] beside the experiment's.
Writes a table (``gallery/out/dam_break_convergence.csv``) and a plot
(``dam_break_convergence.png``: Z(T) per resolution over the three sets, and
the errors of the cluster front before and after the shift against a/d,
with the wall time of each run).

Takes about 30 seconds on 2 idle cores at the default resolutions (65 s on a
loaded machine); ``--quick`` runs two coarse resolutions in 5-10 seconds. ``--a 1 --d 0.03`` runs the
geometry of PySPH's ``dam_break_2d`` example (a 1 m column) at d = 3 cm.
``--set NAME=VALUE`` (repeatable) changes a solver setting of every run,
as ``falling-water run --set`` does.

The output interval changes the step sequence (steps are shortened to land
on outputs), and the edge front, which follows any tip particle with one
neighbour, is sensitive to it: at a = 1 m, d = 3 cm its raw error against
the a = 1.125 in set is 12.7-15.6 % over output intervals of 0.009-0.0125 s,
where the cluster front's stays within 11.5-12.0 % and its error after the
shift within 1.6-2.2 %.
"""

from __future__ import annotations

import csv
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(globals().get("__file__", "_common.py")).resolve().parent))
import _common as common  # noqa: E402  (this folder's; sphinx-gallery runs a script from it, without __file__)

A = 0.146                    # column width (m)
RESOLUTIONS = (10, 15, 20, 30, 40)   # particles across the column width
QUICK_RESOLUTIONS = (8, 10)
T_MAX = 3.0                  # dimensionless end time
T_WINDOW = (0.5, 3.0)        # window of the error measures
SPEED_WINDOW = (1.5, 3.0)    # window of the front-speed fit
REFERENCES = ("martin_moyce_1", "martin_moyce_2", "koshizuka_oka")
JOINT = ("martin_moyce_1", "martin_moyce_2")   # one shift fitted to both Martin-Moyce sets
FRONTS = {"cluster": "Z_cluster", "edge": "Z"}   # front measure -> log key
OUTPUT_DT = 0.05             # output interval in T
OUT = common.OUT


# %%
# The error against the experiment
# --------------------------------
# The mean relative distance of a computed front to Martin and Moyce's table
# over the window of the measures.

def front_error(T: np.ndarray, Z: np.ndarray, window=T_WINDOW) -> float:
    """Mean relative error of Z(T) against the table of Martin and Moyce at its points in ``window``."""
    from sim.cases.dam_break import MARTIN_MOYCE

    Texp, Zexp = MARTIN_MOYCE[:, 0], MARTIN_MOYCE[:, 1]   # rows (T, Z)
    sel = (Texp >= window[0]) & (Texp <= window[1])
    Zsim = np.interp(Texp[sel], T, Z)
    return float(np.mean(np.abs(Zsim - Zexp[sel]) / Zexp[sel]))


# %%
# One resolution
# --------------
# The dam break at ``d = a / N`` to ``T = 3`` and both front measures judged
# against every measured set: raw error, the clock shift ``T0``, the error after
# it and the front speed.

def run_resolution(n_across: float, workdir: Path, a: float = A, output_dt: float | None = None,
                   **sets) -> dict:
    """Run the dam break with d = a / n_across up to T_MAX; returns the fronts, wall time and measures.

    ``output_dt`` (s) defaults to ``OUTPUT_DT`` in T; the time loop shortens
    steps to land on outputs, so it also changes the step sequence.
    ``joint[front]`` is ``(T0, {ref: error after T0})`` for the one shift
    fitted to both sets of ``JOINT``. ``error`` is :func:`front_error` of the edge front; ``comparisons[front][ref]``
    is the :class:`sim.validation.FrontComparison` of each front measure
    against each reference of ``REFERENCES``.
    """
    from sim.cases import get_case
    from sim.cases.dam_break import time_scale
    from sim.simulation import resolve_case_config, run
    from sim.validation import best_shift, compare_front
    from sim.validation import front_error as shifted_error

    mod = get_case("dam_break")
    ts = time_scale(a, 9.81)
    d = a / n_across
    items = [f"a={a}", f"d={d!r}", f"t_end={T_MAX * ts!r}", f"output_dt={output_dt or OUTPUT_DT * ts!r}"]
    items += [f"{k}={v}" for k, v in sets.items()]
    cfg = resolve_case_config(mod, None, items)
    t0 = time.perf_counter()
    summary = run("dam_break", cfg, out=workdir / f"n{n_across:g}", progress=False, vtu=False)
    wall = time.perf_counter() - t0
    T = np.array([r["T"] for r in summary.log])
    fronts = {name: np.array([r[key] for r in summary.log]) for name, key in FRONTS.items()}
    comparisons = {name: {ref: compare_front(T, Z, ref, T_WINDOW, SPEED_WINDOW) for ref in REFERENCES}
                   for name, Z in fronts.items()}
    joint = {}
    for name, Z in fronts.items():
        s = best_shift(T, Z, JOINT, T_WINDOW)
        joint[name] = (s, {ref: shifted_error(T, Z, ref, s, T_WINDOW) for ref in JOINT})
    return {"n_across": n_across, "a": a, "d": d, "n_fluid": int(summary.log[0]["n_fluid"]),
            "steps": summary.steps, "wall_s": wall, "T": T, "Z": fronts["edge"],
            "Z_cluster": fronts["cluster"], "error": front_error(T, fronts["edge"]),
            "comparisons": comparisons, "joint": joint}


# %%
# Against the finest run
# ----------------------
# How far each resolution's front lies from the finest one's, the convergence
# seen without the experiment.

def distance_to_finest(rows: list[dict], key: str) -> list[float]:
    """Mean relative distance of each run's front ``key`` to the finest run's over T_WINDOW."""
    finest = rows[-1]
    sel = (finest["T"] >= T_WINDOW[0]) & (finest["T"] <= T_WINDOW[1])
    zf = finest[key][sel]
    return [float(np.mean(np.abs(np.interp(finest["T"][sel], r["T"], r[key]) - zf) / zf)) for r in rows]



def study(args) -> int:
    """Run the resolutions asked for and write the table and the figure into ``args.out``."""
    from sim.errors import UserError

    if any("=" not in item for item in args.set):
        raise UserError("--set takes NAME=VALUE, for example --set courant=0.2")
    sets = dict(item.split("=", 1) for item in args.set)
    if args.d:
        res = tuple(args.a / d for d in args.d)
    else:
        res = QUICK_RESOLUTIONS if args.quick else RESOLUTIONS
    out = common.out_folder(args.out)
    t_start = time.perf_counter()
    rows = []
    print(f"{'a/d':>5} {'front':>7}  {'reference':<20} {'raw %':>6} {'T0':>7} {'after %':>7} "
          f"{'dZ/dT':>6} {'exp':>6}")
    with tempfile.TemporaryDirectory() as tmp:
        for n in res:
            r = run_resolution(n, Path(tmp), a=args.a, output_dt=args.output_dt, **sets)
            rows.append(r)
            for front, comps in r["comparisons"].items():
                for ref, c in comps.items():
                    print(f"{n:5.1f} {front:>7}  {ref:<20} {100 * c.raw_error:6.1f} {c.shift:+7.3f} "
                          f"{100 * c.shifted_error:7.1f} {c.speed:6.3f} {c.reference_speed:6.3f}")
                s, errs = r["joint"][front]
                print(f"{'':5} {front:>7}  {'both Martin-Moyce':<20} {'':6} {s:+7.3f} " +
                      " / ".join(f"{100 * e:.1f}" for e in errs.values()))
            print(f"      fluid = {r['n_fluid']}, steps = {r['steps']}, wall = {r['wall_s']:.2f} s")
    self_err = {front: distance_to_finest(rows, key) for front, key in (("cluster", "Z_cluster"),
                                                                          ("edge", "Z"))}
    if len(rows) > 1:
        for front, e in self_err.items():
            print(f"distance of the {front} front to the finest (a/d = {rows[-1]['n_across']:g}): " +
                  ", ".join(f"a/d = {r['n_across']:g}: {100 * x:.1f} %" for r, x in zip(rows[:-1], e)))
    stem = "dam_break_convergence" + ("_quick" if args.quick else "") + (f"_a{args.a:g}" if args.a != A else "")
    csv_path, png_path = out / f"{stem}.csv", out / f"{stem}.png"
    tmp_csv = csv_path.with_suffix(".csv.tmp")
    with open(tmp_csv, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["a_m", "a_over_d", "d_m", "n_fluid", "steps", "wall_s", "front", "reference",
                    "raw_error", "shift_T0", "shifted_error", "speed", "reference_speed",
                    "distance_to_finest"])
        for i, r in enumerate(rows):
            for front, comps in r["comparisons"].items():
                for ref, c in comps.items():
                    w.writerow([r["a"], f"{r['n_across']:.4g}", f"{r['d']:.5g}", r["n_fluid"], r["steps"],
                                f"{r['wall_s']:.3f}", front, ref, f"{c.raw_error:.4f}", f"{c.shift:.4f}",
                                f"{c.shifted_error:.4f}", f"{c.speed:.4f}", f"{c.reference_speed:.4f}",
                                f"{self_err[front][i]:.4f}"])
                s, errs = r["joint"][front]
                for ref, e in errs.items():
                    c = comps[ref]
                    w.writerow([r["a"], f"{r['n_across']:.4g}", f"{r['d']:.5g}", r["n_fluid"], r["steps"],
                                f"{r['wall_s']:.3f}", front, f"{ref} (joint shift)", f"{c.raw_error:.4f}",
                                f"{s:.4f}", f"{e:.4f}", f"{c.speed:.4f}", f"{c.reference_speed:.4f}",
                                f"{self_err[front][i]:.4f}"])
    tmp_csv.replace(csv_path)
    plot(rows, png_path)
    print(f"wrote {csv_path} and {png_path} in {time.perf_counter() - t_start:.0f} s")
    return 0


# %%
# The figure
# ----------
# Left: the cluster front of every resolution over the three measured sets.
# Right: the cluster front's errors before and after the shift against a/d,
# with the wall time of each run.

def plot(rows: list[dict], png_path: Path) -> None:
    """Draw the fronts and the errors of ``rows`` into ``png_path``."""
    from sim.validation import REFERENCES as REFS

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for ref, m in zip(REFERENCES, "osD"):
        R = REFS[ref]
        ax1.plot(R.T, R.Z, m, color="k", mfc="none" if m != "o" else "k", label=R.label)
    for r in rows:
        ax1.plot(r["T"], r["Z_cluster"], label=f"a/d = {r['n_across']:g} (cluster front)")
    ax1.set_xlabel("T = t sqrt(2g/a)")
    ax1.set_ylabel("Z = x/a")
    ax1.set_xlim(0, T_MAX + 0.1)
    ax1.set_ylim(0.8, 4.3)
    ax1.legend(fontsize=7, loc="lower right")
    ax1.axhline(4.0, color="0.5", ls=":", lw=1)
    ax1.annotate("far wall, x = 4a", (0.1, 4.03), fontsize=7, color="0.4")
    ns = [r["n_across"] for r in rows]
    for ref, color in zip(REFERENCES, ("C0", "C1", "C2")):
        c = [r["comparisons"]["cluster"][ref] for r in rows]
        ax2.plot(ns, [100 * x.raw_error for x in c], "o-", color=color, label=f"{ref}, raw")
        ax2.plot(ns, [100 * x.shifted_error for x in c], "s--", color=color,
                 label=f"{ref}, after T0 = {c[-1].shift:.2f}")
    for r in rows:
        ax2.annotate(f"{r['wall_s']:.1f} s", (r["n_across"], 0.3), fontsize=7, ha="center")
    ax2.set_xlabel("particles across the column a/d (wall time of each run below)")
    ax2.set_ylabel("mean relative front error (%)")
    ax2.set_title("cluster front against each set, T in [0.5, 3]", fontsize=9)
    ax2.set_ylim(bottom=0)
    ax2.legend(fontsize=7)
    fig.tight_layout()
    tmp_png = png_path.with_name(png_path.stem + ".tmp.png")
    fig.savefig(tmp_png, dpi=100)
    plt.close(fig)
    tmp_png.replace(png_path)


# %%
# The command line
# ----------------
# ``--quick``, ``--a``, ``--d``, ``--output-dt``, ``--out``.

def main(argv=None) -> int:
    ap = common.parser(__doc__, quick="two coarse resolutions only", out=OUT,
                       out_help="folder of the table and the plot")
    ap.add_argument("--a", type=float, default=A, help=f"column width in m (default {A})")
    ap.add_argument("--d", type=float, nargs="+", help="particle diameters in m instead of a/N")
    ap.add_argument("--output-dt", type=float, help=f"output interval in s (default {OUTPUT_DT} in T)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="a solver setting for every run (repeatable), as falling-water run --set")
    return common.run(ap, argv, study)


if __name__ == "__main__":
    common.exit_with(main())
