"""The paper's Fig. 4: the falling-water picture, from both backends.

One frame of a falling-water run folder drawn as the particle system of
Gotoh et al. (2003): the water body extruded into a slab 40 particle
diameters deep with index of refraction 1.33, water beads on the surface
particles, and the sub-particle-scale mist of the isolated particles (from
``RUN_DIR/mist.npz`` when it exists, else the Gaussian fallback). The raster
(PyVista, translucent water) and the ray-traced (POV-Ray, refracting water,
scattering mist) images are written side by side.

Takes about 1 minute at 1280x720 on 2 cores (raster about 2 s, POV-Ray
``final`` the rest); ``--quick``: 160x90, draft, a few seconds.

Make the run folder (and its mist) first::

    python -m sim run falling_water --out runs/falling_water_quick
    python -m sim mist --from-run runs/falling_water_quick --out runs/falling_water_quick

Usage: ``python gallery/fig4_falling_water.py [RUN_DIR] [--frame N|last] [--quick]``
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# ---------------------------------------------------------------- constants
RUN_DIR = ROOT / "runs" / "falling_water_quick"
MAKE_RUN = "python -m sim run falling_water --out runs/falling_water_quick"
OUT = ROOT / "gallery" / "out"
FRAME = "last"
LAYERS = ("slab", "beads", "mist")
SIZE, QUALITY = (1280, 720), "final"
QUICK_SIZE, QUICK_QUALITY = (160, 90), "draft"
BACKENDS = ("raster", "povray")
JET_UPSTREAM = 0.15          # m of the tank shown upstream of the crest apex (view "jet")
JET_ABOVE = 0.1              # m shown above the apex
#: the look of the still (mistviz.build.look): "glassy", a smoothed outline
#: (kernel 1.0 d, 1.5 d moving average: the particle-scale jags of the sheet,
#: each extruded 40 d deep, otherwise rib the refracting slab) and 2 bead rows
LOOK = "glassy"


def main(argv=None) -> int:
    from sim.errors import UserError

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run_dir", nargs="?", default=str(RUN_DIR))
    ap.add_argument("--frame", default=FRAME)
    ap.add_argument("--quick", action="store_true", help="tiny draft images")
    ap.add_argument("--out", default=str(OUT), help="output folder")
    ap.add_argument("--view", choices=("jet", "all"), default="jet",
                    help="jet: the nappe from the crest down (as the paper's figure); all: every particle")
    args = ap.parse_args(argv)
    try:
        return run(args)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def run(args) -> int:
    import numpy as np

    from mistviz.backends import render
    from mistviz.backends.common import read_png
    from mistviz.build import look, scene_for_run
    from sim.errors import UserError
    from sim.io import list_frames

    run_dir = Path(args.run_dir)
    if not run_dir.is_dir() or not list_frames(run_dir):
        raise UserError(f"Run folder '{run_dir}' is missing or empty; make it with: {MAKE_RUN}")
    size, quality = (QUICK_SIZE, QUICK_QUALITY) if args.quick else (SIZE, QUALITY)
    frame = args.frame if args.frame == "last" else int(args.frame)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        camera = _jet_camera(run_dir, frame, size) if args.view == "jet" else None
        scene = scene_for_run(run_dir, frame=frame, layers=LAYERS, camera=camera, **look(LOOK))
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


def _jet_camera(run_dir: Path, frame, size):
    """A camera framing the nappe: from JET_UPSTREAM before the crest apex to the
    farthest water downstream, from the lowest water to JET_ABOVE over the apex."""
    import numpy as np

    from mistviz.build import default_camera
    from sim.config import load_toml
    from sim.io import list_frames, read_snapshot

    toml = run_dir / "run.toml"
    info = load_toml(toml) if toml.is_file() else {}
    if "info_apex_x" not in info:
        return None                      # not a falling-water run: the default framing
    frames = list_frames(run_dir)
    snap = read_snapshot(frames[-1] if frame == "last" else frames[int(frame)])
    xa, ya = float(info.get("info_apex_x", 0.0)), float(info.get("info_apex_y", 0.0))
    fl = snap["kind"] == 0
    pos = snap["pos"][fl & (snap["pos"][:, 0] > xa - JET_UPSTREAM)]
    if not len(pos):
        return None
    half = 0.5 * 40 * float(snap["d"])
    lo = (xa - JET_UPSTREAM, float(pos[:, 1].min()), -half)
    hi = (float(pos[:, 0].max()) + 0.02, ya + JET_ABOVE, half)
    return default_camera(lo, hi, aspect=size[0] / size[1])


def _panel(images, times, scene, quality, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h, w = next(iter(images.values())).shape[:2]
    fig, axes = plt.subplots(1, 2, figsize=(12, 12 * h / (2 * w) + 0.6))
    titles = {"raster": "raster (PyVista): translucent water, volume mist",
              "povray": "POV-Ray: refraction n = 1.33, Fresnel, scattering mist"}
    for ax, (name, img) in zip(axes, images.items()):
        ax.imshow(img)
        ax.set_title(f"{titles[name]} ({times[name]:.1f} s)", fontsize=9)
        ax.axis("off")
    fig.suptitle(f"Falling water at t = {scene.t:.3g} s ({quality})", fontsize=11)
    fig.tight_layout()
    from sim.io import atomic_path

    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
