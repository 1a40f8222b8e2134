"""Falling water: the particles of one frame coloured by label, with the breakup point.
====================================================================================

Left: the whole scene (tank, piston, crest, nappe) of a run folder's frame,
fluid particles coloured bulk / surface / isolated, wall and dummy particles
grey. Right: the crest and the nappe enlarged, with the isolation events of
the jet (downstream of the apex at x = 0) in the averaging window and the
breakup point (``sim.breakup``) when the run has them. Writes ``gallery/out/falling_water_labels.png``.

Usage: ``python gallery/falling_water_labels.py --run DIR [--frame K]`` plots
a run made by ``falling-water run falling_water --out DIR``; without
``--run`` it first runs the ``quick`` preset for ``T_RUN`` simulated seconds
(about 30 minutes on 2 busy cores, a few minutes on idle ones);
``--quick`` runs a coarse scene (d = 2 cm) for ``T_QUICK`` seconds instead
(about a minute).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(globals().get("__file__", "_common.py")).resolve().parent))
import _common as common  # noqa: E402  (this folder's; sphinx-gallery runs a script from it, without __file__)

OUT = common.OUT
PNG = "falling_water_labels.png"
T_RUN = 2.0                     # simulated seconds of the default run (quick preset)
T_QUICK = 0.3                   # simulated seconds of the --quick run
QUICK_SETS = ["preset=quick", "d=0.02", "tank_length=0.3", "tank_depth=0.35", "fall_height=0.55",
              "output_dt=0.02", "dt_max=1e-3"]
COLOURS = {0: "#1f5fbf", 1: "#40c0ff", 2: "#ff6a00"}   # bulk, surface, isolated
WALL_COLOUR = "#8c8c8c"
ZOOM = (-0.12, 0.5, 0.0, 0.75)     # x0, x1, y0, y1 of the right panel (m)


# %%
# The run
# -------
# A run folder given with ``--run`` is drawn as it is; without one, the script
# runs the scene itself (a run left by an earlier call is reused).

def make_run(out: Path, sets: list[str], t_end: float) -> Path:
    """Run the falling-water case into ``out`` (an existing run there is reused)."""
    from sim import io
    from sim.cases import get_case
    from sim.simulation import resolve_case_config, run

    if io.list_frames(out):
        return out
    cfg = resolve_case_config(get_case("falling_water"), None, sets + [f"t_end={t_end}"])
    t0 = time.perf_counter()
    s = run("falling_water", cfg, out=out, progress=True, vtu=False)
    print(f"ran {s.t:.3g} s of falling water ({s.n_particles} particles) in {time.perf_counter() - t0:.0f} s")
    return out


# %%
# The figure
# ----------
# The whole scene by label on the left; on the right the crest and the nappe,
# with the jet's isolation events in the averaging window and the breakup
# point where the run has them.

def plot(run_dir: Path, frame: int = -1, png: Path | None = None) -> dict:
    """Draw the frame; returns the label counts, the breakup result (or None) and the png path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sim import io
    from sim.breakup import compute_breakup, breakup_events
    from sim.errors import UserError

    frames = io.list_frames(run_dir)
    if not frames:
        raise UserError(f"'{run_dir}' holds no frames; run `falling-water run falling_water --out {run_dir}`.")
    snap = io.read_snapshot(frames[frame])
    pos, kind, label = snap["pos"], snap["kind"], snap["label"]
    d = snap["d"]
    fluid = kind == 0
    try:
        bk = compute_breakup(run_dir, method="auto")
        ev = breakup_events(run_dir)
        ev = ev[(ev[:, 0] >= bk["t_window"][0]) & (ev[:, 0] <= bk["t_window"][1]) & (ev[:, 1] > 0.0)
                & (ev[:, 2] > 3 * d)]  # the jet's events, off the outflow level y = 0
    except UserError:
        bk, ev = None, np.zeros((0, 4))

    fig, axes = plt.subplots(1, 2, figsize=(13, 6.5), gridspec_kw={"width_ratios": [1.25, 1]})
    for ax, zoom in zip(axes, (None, ZOOM)):
        ms = 72 * 0.8 * d * (4.0 if zoom is None else 9.0)  # marker size in points^2, about a particle
        ax.scatter(pos[~fluid, 0], pos[~fluid, 1], s=ms, c=WALL_COLOUR, lw=0, label="wall / dummy")
        for lab, name in ((0, "bulk"), (1, "surface"), (2, "isolated")):
            m = fluid & (label == lab)
            ax.scatter(pos[m, 0], pos[m, 1], s=ms, c=COLOURS[lab], lw=0, label=f"{name} ({m.sum()})")
        if zoom is not None:
            if len(ev):
                ax.scatter(ev[:, 1], ev[:, 2], s=10, marker="x", c="k", lw=0.6, alpha=0.4,
                           label=f"isolation events ({len(ev)})")
            if bk is not None:
                ax.plot(bk["x"], bk["y"], "r*", ms=9, mec="k",
                        label=f"breakup point: U_s {bk['U_s']:.2f} m/s, {bk['theta']:.0f} deg, "
                              f"x_fws {bk['x_fws']:.3f} m")
            ax.set_xlim(zoom[0], zoom[1])
            ax.set_ylim(zoom[2], zoom[3])
            ax.legend(loc="upper right", fontsize=7)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    axes[0].set_title(f"falling water, t = {snap['t']:.3f} s, d = {d * 100:.1f} cm")
    axes[1].set_title("crest and nappe")
    png = png or OUT / PNG
    common.out_folder(png.parent)
    from sim.io import atomic_path
    with atomic_path(png, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    counts = {name: int(np.count_nonzero(fluid & (label == lab)))
              for lab, name in ((0, "bulk"), (1, "surface"), (2, "isolated"))}
    return {"counts": counts, "breakup": bk, "png": png}


# %%
# The labels of one frame
# -----------------------
# The frame drawn and its label counts printed, with the breakup point.

def labels(args) -> int:
    """Plot frame ``args.frame`` of the run folder (given, or made) into ``args.out``."""
    t0 = time.perf_counter()
    if args.run is not None:
        run_dir = args.run
    elif args.quick:
        run_dir = common.run_folder(OUT / "falling_water_quick_run", maker=lambda p: make_run(p, QUICK_SETS, T_QUICK))
    else:
        run_dir = common.run_folder(OUT / "falling_water_run", maker=lambda p: make_run(p, ["preset=quick"], T_RUN))
    r = plot(run_dir, args.frame, args.out)
    print(f"wrote {r['png']} ({r['counts']}) in {time.perf_counter() - t0:.1f} s")
    if r["breakup"] is not None:
        print("breakup:", {k: (round(v, 4) if isinstance(v, float) else v) for k, v in r["breakup"].items()})
    return 0


# %%
# The command line
# ----------------
# ``--run DIR``, ``--frame K``, ``--quick``, ``--out PNG``.

def main(argv=None) -> int:
    ap = common.parser(__doc__, frame=-1, quick="run and plot a coarse, short scene", out=None,
                       out_help="png to write (default gallery/out/...)")
    ap.add_argument("--run", type=Path, help="run folder to plot")
    return common.run(ap, argv, labels)


if __name__ == "__main__":
    common.exit_with(main())
