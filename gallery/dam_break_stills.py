"""Stills of a dam break: the water column collapsing, at four times.
==================================================================

Frames at 0, 1/3, 2/3 and all of a dam-break run folder, drawn as the
particle system (slab 40 d deep, beads on the surface particles, mist on the
isolated ones) and put in a strip with their times. The raster backend is
the default (about 2 s a frame at 800x600 on 2 cores; the POV-Ray draft,
``--backend povray``, about 4 s a frame); ``--quick``: 160x120, seconds.

Make the run folder first: ``falling-water run dam_break --out runs/dam_break``

Usage: ``python gallery/dam_break_stills.py [RUN_DIR] [--backend raster|povray] [--quick]``
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(globals().get("__file__", "_common.py")).resolve().parent))
import _common as common  # noqa: E402  (this folder's; sphinx-gallery runs a script from it, without __file__)

RUN_DIR = common.ROOT / "runs" / "dam_break"
MAKE_RUN = "falling-water run dam_break --out runs/dam_break"
OUT = common.OUT
FRACTIONS = (0.0, 1 / 3, 2 / 3, 1.0)   # of the run's frames
LAYERS = ("slab", "beads", "mist")
SIZE, QUICK_SIZE = (800, 600), (160, 120)
QUALITY = "draft"


# %%
# Which frames
# ------------
# Four frames spread evenly over the run, the first and the last among them
# (fewer when the run is shorter).

def frame_indices(n_frames: int, fractions=FRACTIONS) -> list[int]:
    """Frame numbers at the given fractions of a run of ``n_frames`` frames."""
    return sorted({min(n_frames - 1, round(f * (n_frames - 1))) for f in fractions})


# %%
# One still a frame
# -----------------
# Each frame becomes a scene of the particle system (the slab, the beads, the
# mist) and is drawn by the chosen backend; a missing or empty run folder is
# one sentence naming the command that makes it.

def stills(args) -> int:
    """Draw the stills of ``args.run_dir`` and the strip of them into ``args.out``."""
    from mistviz.backends import render
    from mistviz.backends.common import read_png
    from mistviz.build import scene_for_run
    from sim.io import list_frames

    run_dir = common.run_folder(args.run_dir, make=MAKE_RUN,
                                quick_case="dam_break" if args.quick and args.run_dir == RUN_DIR else None)
    frames = list_frames(run_dir)
    size = QUICK_SIZE if args.quick else SIZE
    out = common.out_folder(args.out)
    t0 = time.perf_counter()
    drawn = []
    for i in frame_indices(len(frames)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            scene = scene_for_run(run_dir, frame=i, layers=LAYERS)
        path = render(scene, out / f"dam_break_{args.backend}_{i:05d}.png", args.backend,
                      width=size[0], height=size[1], quality=QUALITY)
        drawn.append((scene.t, read_png(path)))
        print(f"  frame {i}: t = {scene.t:.3g} s -> {path.name}", flush=True)
    strip = out / f"dam_break_stills_{args.backend}.png"
    _strip(drawn, args.backend, strip)
    print(f"wrote {strip} ({len(drawn)} stills, {size[0]}x{size[1]} {args.backend}) in "
          f"{time.perf_counter() - t0:.1f} s")
    return 0


# %%
# The strip
# ---------
# The stills side by side, each titled with its time.

def _strip(drawn, backend: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sim.io import atomic_path

    h, w = drawn[0][1].shape[:2]
    n = len(drawn)
    fig, axes = plt.subplots(1, n, figsize=(4 * n, 4 * h / w + 0.5), squeeze=False)
    for ax, (t, img) in zip(axes[0], drawn):
        ax.imshow(img)
        ax.set_title(f"t = {t:.3g} s", fontsize=10)
        ax.axis("off")
    fig.suptitle(f"Dam break ({backend})", fontsize=11)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


# %%
# The command line
# ----------------
# ``RUN_DIR``, ``--backend raster|povray``, ``--quick``, ``--out``.

def main(argv=None) -> int:
    ap = common.parser(__doc__, run_dir=RUN_DIR, quick="tiny images", out=OUT)
    ap.add_argument("--backend", choices=("raster", "povray"), default="raster")
    return common.run(ap, argv, stills)


if __name__ == "__main__":
    common.exit_with(main())
