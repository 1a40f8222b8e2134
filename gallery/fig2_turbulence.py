"""Fig. 2 of Gotoh et al. (2003): turbulence intensities of the air layer against y/delta.
=======================================================================================

Left: the three intensity profiles (10)-(12), ``sqrt(u'^2)/u* = 2.3 exp(-y/delta)``,
``1.27 exp(-y/delta)`` and ``1.63 exp(-y/delta)`` (lines), with the r.m.s.
of the fluctuations that the ``ou`` and ``paper`` models actually sample at
a few heights (markers). Right: the mean air velocity ``U/U_s`` (two-layer
law of the wall, equal to 1 at the surface and 0 at ``delta``) and the
Lagrangian time scale ``T_L`` of the ``ou`` model. Default layer: ``U_s =
2 m/s``, ``x_fws = 0.1 m``.

Writes ``gallery/out/fig2_turbulence.png`` and the plotted numbers in
``fig2_turbulence.npz``. Takes about 5 seconds (numba compilation included);
``--quick`` samples fewer droplets.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(globals().get("__file__", "_common.py")).resolve().parent))
import _common as common  # noqa: E402  (this folder's; sphinx-gallery runs a script from it, without __file__)

U_S = 2.0                 # jet surface velocity (m/s)
X_FWS = 0.1               # distance from the crest (m)
Y_OVER_DELTA = np.linspace(0.0, 1.2, 241)
SAMPLE_AT = (0.05, 0.2, 0.4, 0.6, 0.8, 1.0)   # y/delta of the sampled markers
N_SAMPLE = 20_000         # droplets per height
N_STEPS = 40              # steps per droplet (the last one is used)
DT = 1e-4                 # step (s)
QUICK_N_SAMPLE = 2_000
OUT = common.OUT


# %%
# The profiles and the samples
# ----------------------------
# The default layer's intensity profiles, mean velocity and Lagrangian time
# scale, and the r.m.s. of the fluctuations each turbulence model samples at a
# few heights, from ``N_SAMPLE`` droplets a height.

def compute(n_sample: int = N_SAMPLE) -> dict[str, np.ndarray]:
    """Profiles and sampled r.m.s. intensities of the default layer."""
    from sim.kernels import mist as K
    from sim.mist.boundary_layer import boundary_layer
    from sim.mist.config import MistConfig

    cfg = MistConfig(U_s=U_S, x_fws=X_FWS)
    bl = boundary_layer(cfg.U_s, cfg.x_fws, cfg.nu_a, cfg.kappa, cfg.C_s, cfg.lam, cfg.c_TL)
    y = Y_OVER_DELTA * bl.delta
    U, sig, TL = bl.sample(y)
    out = {"y_over_delta": Y_OVER_DELTA, "U_over_Us": U / bl.U_s, "sigma_over_ustar": sig / bl.u_star,
           "T_L": TL, "delta": np.float64(bl.delta), "u_star": np.float64(bl.u_star),
           "sample_y_over_delta": np.asarray(SAMPLE_AT)}
    ys = np.repeat(np.asarray(SAMPLE_AT) * bl.delta, n_sample)
    for name, mode in (("ou", K.TURB_OU), ("paper", K.TURB_PAPER)):
        state = K.seed_streams(7, mode, ys.size)
        xi = K.standard_normals(state, ys.size)
        inst, _ = K.fluctuation_series(mode, ys, xi, state, N_STEPS, DT, bl.u_star, bl.delta,
                                       bl.nu_a, bl.kappa, bl.lam, bl.c_TL)
        last = inst[-1].reshape(len(SAMPLE_AT), n_sample, 3)
        out[f"rms_{name}"] = np.sqrt((last ** 2).mean(axis=1)) / bl.u_star
    return out


# %%
# The figure
# ----------
# The profiles as lines and the samples as markers (left); the mean air
# velocity and ``T_L`` (right).

def plot(data: dict[str, np.ndarray], path: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 4.2))
    colors = ("C0", "C1", "C2")
    labels = ("u'", "v'", "w'")
    for i in range(3):
        ax.plot(data["sigma_over_ustar"][:, i], data["y_over_delta"], color=colors[i],
                label=rf"$\sqrt{{\overline{{{labels[i]}^2}}}}/u_*$ (eqs. 10-12)")
        ax.plot(data["rms_ou"][:, i], data["sample_y_over_delta"], "o", mfc="none", color=colors[i])
        ax.plot(data["rms_paper"][:, i], data["sample_y_over_delta"], "x", color=colors[i])
    ax.plot([], [], "ko", mfc="none", label="sampled, ou")
    ax.plot([], [], "kx", label="sampled, paper")
    ax.set_xlabel("turbulence intensity / $u_*$")
    ax.set_ylabel(r"$y/\delta$")
    ax.set_xlim(0, 2.5)
    ax.set_ylim(0, Y_OVER_DELTA[-1])
    ax.legend(fontsize=8)
    ax.set_title(f"air layer: delta = {1e3 * float(data['delta']):.2f} mm, "
                 f"u* = {float(data['u_star']):.3f} m/s", fontsize=9)
    ax2.plot(data["U_over_Us"], data["y_over_delta"], "k", label="$U/U_s$")
    ax2.set_xlabel("$U/U_s$")
    ax2.set_ylim(0, Y_OVER_DELTA[-1])
    ax3 = ax2.twiny()
    ax3.plot(1e3 * data["T_L"], data["y_over_delta"], "C3--", label="$T_L$")
    ax3.set_xlabel("$T_L$ (ms)", color="C3")
    ax2.set_title("mean air velocity (still-air frame) and $T_L$", fontsize=9)
    fig.tight_layout()
    from sim.io import atomic_path

    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)
    return path


# %%
# The numbers and the picture
# ---------------------------
# The plotted numbers go to ``fig2_turbulence.npz`` beside the picture.

def write(args) -> int:
    """Compute, then write the numbers and the figure into ``args.out``."""
    data = compute(QUICK_N_SAMPLE if args.quick else N_SAMPLE)
    from sim.io import atomic_path

    out = common.out_folder(args.out)
    with atomic_path(out / "fig2_turbulence.npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **data)
    png = plot(data, out / "fig2_turbulence.png")
    print(f"wrote {png} and {out / 'fig2_turbulence.npz'}")
    return 0


# %%
# The command line
# ----------------
# ``--quick`` and ``--out``.

def main(argv=None) -> int:
    ap = common.parser(__doc__, out=OUT, out_help="output folder (default gallery/out)",
                       quick="fewer sampled droplets")
    return common.run(ap, argv, write)


if __name__ == "__main__":
    common.exit_with(main())
