"""The paper's Fig. 4: the falling-water picture, from both backends.
==================================================================

One frame of a falling-water run folder drawn as the particle system of
Gotoh et al. (2003), outdoors: the weir, tank and apron in concrete (the
run's ``walls.json``), the water body extruded into a slab 40 particle
diameters deep with index of refraction 1.33 (smooth where the water is
smooth), water beads where the surface is broken, and the sub-particle-scale
mist of the isolated particles as lit volumetric clouds (from
``RUN_DIR/mist.npz`` when it exists, else the Gaussian fallback). The raster
(PyVista) and the ray-traced (POV-Ray) images are written, and a montage of
both beside the four points of the paper's description of its Fig. 4, to
compare them with.

Takes a few minutes at 1920x1080 on 2 cores (raster a few seconds, POV-Ray
``final`` the rest); ``--quick``: 160x90, draft, a few seconds.

Make the run folder (and its mist) first::

    falling-water run falling_water --out runs/falling_water_quick
    falling-water mist --from-run runs/falling_water_quick --out runs/falling_water_quick

Usage: ``python gallery/fig4_falling_water.py [RUN_DIR] [--frame N|last] [--quick]``
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(globals().get("__file__", "_common.py")).resolve().parent))
import _common as common  # noqa: E402  (this folder's; sphinx-gallery runs a script from it, without __file__)

RUN_DIR = common.FALLING_WATER_RUN
MAKE_RUN = common.MAKE_FALLING_WATER_RUN
OUT = common.OUT
FRAME = "last"
LAYERS = ("structure", "surface", "mist")
SIZE, QUALITY = (1920, 1080), "final"
QUICK_SIZE, QUICK_QUALITY = (160, 90), "draft"
BACKENDS = ("raster", "povray")
#: the look of the still (mistviz.build.look_config)
LOOK = "default"
#: the paper's description of its Fig. 4 (Gotoh et al. 2003), point by point
FIG4_POINTS = ("1. the jet breakup is clear",
               "2. above the breakup point the water is smooth,\n    with small surface waves",
               "3. after breakup a mass of mist covers the water sheet",
               "4. white, cloud-like masses grow as the jet falls")


# %%
# The scene and both renders
# --------------------------
# One scene of the frame in the default look (a missing or empty run folder is
# one sentence naming the command that makes it), drawn by the raster backend
# and by POV-Ray at the same size and from the same camera.

def run(args) -> int:
    """Draw the frame by both backends and the montage of them into ``args.out``."""
    import numpy as np

    from mistviz.backends import render
    from mistviz.backends.common import read_png
    from mistviz.build import look_config, scene_for_run

    run_dir = common.run_folder(args.run_dir, make=MAKE_RUN,
                                quick_case="falling_water" if args.quick and args.run_dir == RUN_DIR else None)
    size, quality = (QUICK_SIZE, QUICK_QUALITY) if args.quick else (SIZE, QUALITY)
    frame = args.frame
    out = common.out_folder(args.out)
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cfg = look_config(LOOK).replace(layers=LAYERS, view=args.view, aspect=size[0] / size[1])
        scene = scene_for_run(run_dir, frame=frame, config=cfg)
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    images, times = {}, {}
    for backend in BACKENDS:
        path = out / f"fig4_falling_water_{backend}.png"
        t = time.perf_counter()
        render(scene, path, backend, width=size[0], height=size[1], quality=quality,
               **({"progress": not args.quick} if backend == "povray" else {}))
        times[backend] = time.perf_counter() - t
        images[backend] = read_png(path)
    panel = out / "fig4_falling_water.png"
    _panel(images, times, scene, quality, panel)
    print(f"wrote {panel} and fig4_falling_water_{{raster,povray}}.png in {out} "
          f"(t = {scene.t:.3g} s, {size[0]}x{size[1]} {quality}; raster {times['raster']:.1f} s, "
          f"POV-Ray {times['povray']:.1f} s, total {time.perf_counter() - t0:.1f} s)")
    assert all(np.asarray(im).shape[:2] == (size[1], size[0]) for im in images.values())
    return 0


# %%
# The montage
# -----------
# Both images, each titled with its backend and render time, beside the four
# points of the paper's description of its Fig. 4.

def _panel(images, times, scene, quality, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h, w = next(iter(images.values())).shape[:2]
    fig = plt.figure(figsize=(16, 16 * (2 * h) / (w * 1.35) + 0.8))
    grid = fig.add_gridspec(2, 2, width_ratios=(1.0, 0.35))
    titles = {"raster": "raster (PyVista/VTK)", "povray": "POV-Ray: refraction n = 1.33, Fresnel, HG mist"}
    for row, (name, img) in enumerate(images.items()):
        ax = fig.add_subplot(grid[row, 0])
        ax.imshow(img)
        ax.set_title(f"{titles[name]} ({times[name]:.1f} s)", fontsize=10)
        ax.axis("off")
    ax = fig.add_subplot(grid[:, 1])
    ax.axis("off")
    ax.text(0.0, 0.95, "The paper's Fig. 4\n(Gotoh et al. 2003):\n\n" + "\n\n".join(FIG4_POINTS),
            va="top", ha="left", fontsize=11, transform=ax.transAxes, wrap=True)
    fig.suptitle(f"Falling water at t = {scene.t:.3g} s ({quality}, {w}x{h})", fontsize=12)
    fig.tight_layout()
    from sim.io import atomic_path

    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


# %%
# The command line
# ----------------
# ``RUN_DIR``, ``--frame N|last``, ``--quick``, ``--out``, ``--view jet|all|pool``.

def main(argv=None) -> int:
    ap = common.parser(__doc__, run_dir=RUN_DIR, frame=FRAME, quick="tiny draft images", out=OUT)
    ap.add_argument("--view", choices=("jet", "all", "pool"), default="jet",
                    help="jet: the nappe from the crest down to where it lands (as the paper's figure); "
                         "all: the whole structure")
    return common.run(ap, argv, run)


if __name__ == "__main__":
    common.exit_with(main())
