"""One frame three ways at 1920x1080: raster, POV-Ray final, Mitsuba.
=====================================================================

The last frame of a run folder (the default look's scene: structure,
surface, white water and mist, the default camera) drawn by the three backends at full HD, side
by side with their names, in ``gallery/out/triptych_1080p.png`` (each panel
also alone as ``triptych_<backend>.png``). The raster at ``final``, POV-Ray
at ``final``, and Mitsuba at ``MITSUBA_SPP`` samples per pixel: the count
that keeps a path-traced still of this frame under ten minutes on two cores
(docs/rendering.md, "The path-traced reference"). Each render's wall time
is printed and written to ``gallery/out/triptych_1080p.txt``. Without
Mitsuba the triptych has two panels and one sentence says why.

``--quick``: 160x90 panels (the docs build runs it so).

Usage: ``python gallery/triptych_1080p.py [RUN_DIR] [--frame N|last] [--quick] [--out DIR]``
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(globals().get("__file__", "_common.py")).resolve().parent))
import _common as common  # noqa: E402  (this folder's; sphinx-gallery runs a script from it, without __file__)

# ---------------------------------------------------------------- constants
RUN_DIR = common.ROOT / "runs" / "demo"
MAKE_RUN = "falling-water demo --out gallery/out"
OUT = common.OUT
SIZE, QUICK_SIZE = (1920, 1080), (160, 90)
#: the layers drawn: the default look's (structure, surface, white water, mist)
LAYERS = None
LOOK = "default"
#: (backend, quality, samples per pixel or None for the preset's, panel title)
PANELS = (("raster", "final", None, "raster (PyVista), final"),
          ("povray", "final", None, "POV-Ray, final"),
          ("mitsuba", "draft", 16, "Mitsuba 3 path traced, 16 spp"))
MITSUBA_SPP = PANELS[2][2]
GAP = 8


# %%
# The scene and the three renders
# -------------------------------
# One scene of the frame (the default look), drawn by each backend that is
# installed at the same size and camera; the panels are labelled and put side
# by side.

def make(args) -> int:
    import numpy as np

    from mistviz.backends import get_backend, render
    from mistviz.backends.common import read_png, save_png
    from mistviz.build import look, scene_for_run
    from sim.io import write_text_atomic

    run_dir = common.run_folder(args.run_dir, make=MAKE_RUN,
                                quick_case="falling_water" if args.quick and args.run_dir == RUN_DIR else None)
    frame = args.frame
    w, h = QUICK_SIZE if args.quick else SIZE
    out = common.out_folder(args.out)
    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene = scene_for_run(run_dir, frame=frame, aspect=w / h, **{**look(LOOK), **({"layers": LAYERS} if LAYERS else {})})
    lines = [f"{run_dir.name} t = {scene.t:.3g} s, {w}x{h}; scene {time.perf_counter() - t:.1f} s"]
    panels = []
    for backend, quality, spp, title in PANELS:
        reason = get_backend(backend).unavailable_reason()
        if reason is not None:
            lines.append(f"{backend}: left out. {reason}")
            continue
        kw = {"spp": spp} if spp else {}
        t = time.perf_counter()
        p = render(scene, out / f"triptych_{backend}.png", backend, width=w, height=h, quality=quality, **kw)
        lines.append(f"{title}: {time.perf_counter() - t:.1f} s")
        print(lines[-1], flush=True)
        panels.append((title, read_png(p)))
    strip = np.full((h, len(panels) * w + (len(panels) - 1) * GAP, 3), 255, dtype=np.uint8)
    for k, (title, img) in enumerate(panels):
        strip[:, k * (w + GAP):k * (w + GAP) + w] = _label(img, title)
    save_png(strip, out / "triptych_1080p.png")
    text = "\n".join(lines) + "\n"
    write_text_atomic(out / "triptych_1080p.txt", text)
    print(text + f"wrote {out / 'triptych_1080p.png'} and .txt")
    return 0


def _label(img, title: str):
    """The panel with its title in white on a dark band at the top left."""
    import numpy as np
    from PIL import Image, ImageDraw, ImageFont

    im = Image.fromarray(np.asarray(img, dtype=np.uint8))
    size = max(10, im.height // 30)
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:           # Pillow before 10.1 has one bitmap size
        font = ImageFont.load_default()
    draw = ImageDraw.Draw(im)
    x0, y0, x1, y1 = draw.textbbox((size // 2, size // 2), title, font=font)
    draw.rectangle((x0 - 4, y0 - 3, x1 + 4, y1 + 3), fill=(20, 20, 20))
    draw.text((size // 2, size // 2), title, fill=(255, 255, 255), font=font)
    return np.asarray(im)


# %%
# The command line
# ----------------
# ``RUN_DIR``, ``--frame``, ``--quick``, ``--out``.

def main(argv=None) -> int:
    ap = common.parser(__doc__, run_dir=RUN_DIR, frame="last", quick="160x90 panels", out=OUT)
    return common.run(ap, argv, make)


if __name__ == "__main__":
    common.exit_with(main())
