"""White water in the three backends: how much of the nappe and the pool each draws white.
=========================================================================================

The last frame of a run folder (the default look: structure, surface,
white water, mist) drawn by the raster, POV-Ray (``draft``) and Mitsuba
(``MITSUBA_SPP`` samples per pixel), and by the raster and Mitsuba again
without the white water, side by side in
``gallery/out/whitewater_backends.png``. For each image it prints and writes
to ``gallery/out/whitewater_backends.txt``:

* the share of near-white pixels (every channel at least ``WHITE_LEVEL`` of
  255, the channels within ``WHITE_SPREAD`` of each other) on the water
  region (the pixels where the raster's water and white water change its
  image against the structure alone, by more than ``WATER_LEVEL`` grey
  levels) and on the white water's own footprint (the pixels where its
  optical depth along the view, marched through its grid, passes 1);
* the mean grey level on both;
* the black pixels (every channel at most ``BLACK_LEVEL``; Mitsuba's NaN
  samples come out black) and the fireflies (60 grey levels or more over the
  median of their 3x3 neighbourhood).

About 2 minutes at 320x180 on two shared cores, most of it Mitsuba;
``--quick``: 96x54 and 8 samples. A backend that is not installed is left
out with one sentence.

Usage: ``python gallery/whitewater_backends.py [RUN_DIR] [--frame N|last] [--quick] [--out DIR]
[--size W H] [--mitsuba-spp N]``
"""

from __future__ import annotations

import sys
import time
import warnings
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(globals().get("__file__", "_common.py")).resolve().parent))
import _common as common  # noqa: E402  (this folder's; sphinx-gallery runs a script from it, without __file__)

# ---------------------------------------------------------------- constants
RUN_DIR = common.FALLING_WATER_RUN
MAKE_RUN = common.MAKE_FALLING_WATER_RUN
OUT = common.OUT
SIZE, QUICK_SIZE = (320, 180), (96, 54)
MITSUBA_SPP, QUICK_SPP = 32, 8
LOOK = "default"
WHITE_LEVEL, WHITE_SPREAD = 180, 40
WATER_LEVEL = 8
BLACK_LEVEL = 8
#: (name, backend, drawn with the white water)
IMAGES = (("raster", "raster", True), ("raster, no white water", "raster", False),
          ("POV-Ray draft", "povray", True),
          ("Mitsuba", "mitsuba", True), ("Mitsuba, no white water", "mitsuba", False))


# %%
# The white water's footprint
# ---------------------------
# Its optical depth along each pixel's view ray through the grid (trilinear,
# steps of half a cell), where it passes 1 the white water should show.

def optical_depth(scene, width: int, height: int):
    import numpy as np
    from scipy.ndimage import map_coordinates

    layers = [v for v in scene.volumes if v.name == "whitewater"]
    tau = np.zeros((height, width))
    if not layers:
        return tau
    ww = layers[0]
    sig = np.asarray(ww.density, dtype=np.float64) * ww.extinction
    cam = scene.camera
    pos, fp, up = (np.asarray(v, dtype=np.float64) for v in (cam.position, cam.focal_point, cam.view_up))
    f = (fp - pos) / np.linalg.norm(fp - pos)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    th = np.tan(np.radians(cam.view_angle / 2))
    ys, xs = np.mgrid[0:height, 0:width]
    d = (f + ((2 * (xs + 0.5) / width - 1) * th * width / height)[..., None] * r
         + ((1 - 2 * (ys + 0.5) / height) * th)[..., None] * u)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    o, s = np.asarray(ww.origin, dtype=np.float64), np.asarray(ww.spacing, dtype=np.float64)
    corners = o + np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)]) * (np.asarray(ww.shape) - 1) * s
    dist = np.linalg.norm(corners - pos, axis=1)
    step = 0.5 * float(s.min())
    for t in np.arange(dist.min(), dist.max() + step, step):
        idx = ((pos + t * d - o) / s).reshape(-1, 3).T
        tau += map_coordinates(sig, idx, order=1, mode="constant", cval=0.0).reshape(height, width) * step
    return tau


def measures(img, region, footprint) -> dict:
    import numpy as np
    from scipy.ndimage import median_filter

    img = np.asarray(img, dtype=np.float64)
    grey = img @ np.array([0.299, 0.587, 0.114])
    white = (img.min(axis=2) >= WHITE_LEVEL) & (np.ptp(img, axis=2) <= WHITE_SPREAD)
    share = lambda m: 100.0 * float(white[m].mean()) if m.any() else float("nan")     # noqa: E731
    return {"white_region": share(region), "white_footprint": share(footprint),
            "grey_region": float(grey[region].mean()) if region.any() else float("nan"),
            "grey_footprint": float(grey[footprint].mean()) if footprint.any() else float("nan"),
            "black": int((img.max(axis=2) <= BLACK_LEVEL).sum()),
            "fireflies": int((grey - median_filter(grey, 3) > 60).sum())}


# %%
# The renders and the table
# -------------------------

def make(args) -> int:
    import numpy as np

    from mistviz.backends import get_backend, render
    from mistviz.backends.common import read_png, save_png
    from mistviz.build import look, scene_for_run
    from sim.io import write_text_atomic

    run_dir = common.run_folder(args.run_dir, make=MAKE_RUN,
                                quick_case="falling_water" if args.quick and args.run_dir == RUN_DIR else None)
    w, h = tuple(args.size) if args.size else (QUICK_SIZE if args.quick else SIZE)
    spp = args.mitsuba_spp or (QUICK_SPP if args.quick else MITSUBA_SPP)
    out = common.out_folder(args.out)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene = scene_for_run(run_dir, frame=args.frame, aspect=w / h, **look(LOOK))
    lines = [f"{run_dir.name} t = {scene.t:.3g} s, {w}x{h}, Mitsuba {spp} spp; layers {', '.join(scene.layers)}"]
    dry = read_png(render(replace(scene, layers=("structure",)), out / "whitewater_raster_dry.png", "raster",
                          width=w, height=h, quality="draft")).astype(float)
    tau = optical_depth(scene, w, h)
    footprint = tau > 1.0
    images, region = [], None
    for name, backend, white in IMAGES:
        reason = get_backend(backend).unavailable_reason()
        if reason is not None:
            lines.append(f"{name}: left out. {reason}")
            continue
        sc = scene if white else replace(scene, layers=tuple(x for x in scene.layers if x != "whitewater"))
        kw = {"spp": spp} if backend == "mitsuba" else {}
        t = time.perf_counter()
        stem = "whitewater_" + name.split(",")[0].split(" ")[0].lower() + ("" if white else "_none")
        img = read_png(render(sc, out / f"{stem}.png", backend, width=w, height=h, quality="draft", **kw))
        took = time.perf_counter() - t
        if region is None:          # the raster's, drawn first
            region = np.abs(img.astype(float) - dry).max(axis=2) > WATER_LEVEL
            lines.append(f"water region {100 * region.mean():.1f} % of the pixels, white water's footprint "
                         f"(optical depth along the view over 1) {100 * footprint.mean():.1f} %")
            lines.append("image: near-white % on the region / on the footprint; mean grey on the region / "
                         "on the footprint; black pixels; fireflies; render s")
        m = measures(img, region, footprint)
        lines.append(f"{name}: {m['white_region']:.1f} / {m['white_footprint']:.1f}; {m['grey_region']:.1f} / "
                     f"{m['grey_footprint']:.1f}; {m['black']}; {m['fireflies']}; {took:.1f}")
        print(lines[-1], flush=True)
        images.append(img)
    gap = 4
    strip = np.full((h, len(images) * (w + gap) - gap, 3), 255, dtype=np.uint8)
    for k, img in enumerate(images):
        strip[:, k * (w + gap):k * (w + gap) + w] = img
    save_png(strip, out / "whitewater_backends.png")
    text = "\n".join(lines) + "\n"
    write_text_atomic(out / "whitewater_backends.txt", text)
    print(text + f"wrote {out / 'whitewater_backends.png'} and .txt")
    return 0


# %%
# The command line
# ----------------
# ``RUN_DIR``, ``--frame``, ``--quick``, ``--out``, ``--size``, ``--mitsuba-spp``.

def main(argv=None) -> int:
    ap = common.parser(__doc__, run_dir=RUN_DIR, frame="last", quick="96x54, 8 samples", out=OUT)
    ap.add_argument("--size", type=int, nargs=2, metavar=("W", "H"), help="image size (default 320 180)")
    ap.add_argument("--mitsuba-spp", type=int, default=None,
                    help=f"Mitsuba's samples per pixel (default {MITSUBA_SPP})")
    return common.run(ap, argv, make)


if __name__ == "__main__":
    common.exit_with(main())
