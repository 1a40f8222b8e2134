"""Fig. 3 of Gotoh et al. (2003): front- and back-side mist clouds at several ages.
================================================================================

Runs the mist model with its defaults (drizzle droplets ``d_m = 0.2 mm``,
``U_s = 2 m/s``, jet at 60 degrees, ``x_fws = 0.1 m``, 500 mist particles,
``ou`` turbulence) and plots each side's cloud at the ages in ``AGES`` in the
jet frame that moves with the surface (``x`` along the jet, ``y`` away from
the surface; the back side is drawn below the jet, ``-y``), with the source
(the release point) marked. Front-side mist falls back onto the jet and is
drawn out into a thin film along it; back-side mist leaves the layer and
stays compact around its centre of mass, as in the paper.

Writes ``gallery/out/fig3_mist_clouds.png`` and the plotted numbers (the
clouds' standard deviations per age) in ``fig3_mist_clouds.npz``. Takes about
5 seconds (numba compilation included); ``--quick`` runs 100 mist particles
to 0.1 s.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(globals().get("__file__", "_common.py")).resolve().parent))
import _common as common  # noqa: E402  (this folder's; sphinx-gallery runs a script from it, without __file__)

AGES = (0.05, 0.1, 0.2, 0.3, 0.5)      # s
QUICK_AGES = (0.025, 0.05, 0.1)
N_MIST = 500
QUICK_N_MIST = 100
DT = 1e-4                              # s
OUT = common.OUT


# %%
# The clouds
# ----------
# Both sides' mist particles from the source, kept at each age of ``AGES``,
# with their means and standard deviations.

def compute(ages, n_mist: int) -> dict[str, np.ndarray]:
    """Clouds of both sides at ``ages`` and their standard deviations."""
    from sim.mist.config import MistConfig
    from sim.mist.model import simulate_side, layer_of

    cfg = MistConfig(n_mist=n_mist, dt=DT, t_end=max(ages))
    bl = layer_of(cfg)
    t = np.concatenate([[0.0], np.asarray(ages, dtype=float)])
    out: dict[str, np.ndarray] = {"ages": np.asarray(ages, dtype=float), "delta": np.float64(bl.delta)}
    for side in ("front", "back"):
        pos, _, _, _ = simulate_side(cfg, side, ages=t, bl=bl)
        out[side] = pos[1:]
        out[f"{side}_std"] = pos[1:].std(axis=1)           # (K, 3)
        out[f"{side}_mean"] = pos[1:].mean(axis=1)
    return out


# %%
# The figure
# ----------
# Each side's clouds at every age in the jet frame, the back side below the
# jet, the source marked.

def plot(data: dict[str, np.ndarray], path: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sim.io import atomic_path

    from matplotlib.lines import Line2D

    fig, axes = plt.subplots(2, 1, figsize=(9, 6.5))
    cmap = plt.get_cmap("viridis")
    ages = data["ages"]
    for ax, side, sign in zip(axes, ("front", "back"), (1.0, -1.0)):
        handles = []
        for k, age in enumerate(ages):
            p = data[side][k]
            c = cmap(k / max(len(ages) - 1, 1))
            ax.scatter(1e3 * p[:, 0], sign * 1e3 * p[:, 1], s=2, color=c)
            handles.append(Line2D([], [], ls="", marker="o", color=c, label=f"{1e3 * age:.0f} ms"))
        ax.plot([0], [0], "r*", ms=12)
        handles.append(Line2D([], [], ls="", marker="*", color="r", ms=10, label="source"))
        ax.axhline(0.0, color="0.4", lw=1)
        ax.set_xlabel("x along the jet, relative to the moving surface (mm)")
        ax.set_ylabel(("" if sign > 0 else "-") + "y from the jet surface (mm)")
        s = data[f"{side}_std"][-1]
        ax.set_title(f"{side} side: at {1e3 * ages[-1]:.0f} ms std x = {1e3 * s[0]:.2f} mm, "
                     f"std y = {1e3 * s[1]:.3f} mm", fontsize=9)
        ax.legend(handles=handles, fontsize=7, ncol=2)
    fig.suptitle("mist clouds of the front and back sides (jet frame, axes not to scale)", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)
    return path


# %%
# The numbers and the picture
# ---------------------------
# The plotted numbers go to ``fig3_mist_clouds.npz`` beside the picture.

def write(args) -> int:
    """Compute, then write the numbers and the figure into ``args.out``."""
    data = compute(QUICK_AGES if args.quick else AGES, QUICK_N_MIST if args.quick else N_MIST)
    from sim.io import atomic_path

    out = common.out_folder(args.out)
    with atomic_path(out / "fig3_mist_clouds.npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **data)
    png = plot(data, out / "fig3_mist_clouds.png")
    print(f"wrote {png} and {out / 'fig3_mist_clouds.npz'}")
    return 0


# %%
# The command line
# ----------------
# ``--quick`` and ``--out``.

def main(argv=None) -> int:
    ap = common.parser(__doc__, out=OUT, out_help="output folder (default gallery/out)",
                       quick="100 mist particles to 0.1 s")
    return common.run(ap, argv, write)


if __name__ == "__main__":
    common.exit_with(main())
