"""The README's picture, from the current code.
==============================================

The last frame of the demo's run (``falling-water demo``, or ``runs/demo``
of ``make demo``) ray-traced with POV-Ray at ``final`` quality in the default
look, written to ``docs/falling_water.jpg`` with a record of what it shows,
``docs/falling_water.json`` (size, backend, quality, view, look and the
scene's ``layers:`` line). ``tests/test_readme.py`` holds the committed
picture and record to this script's constants and to the default look's
layers, so a picture that has drifted from the code fails the suite until it
is made again with this script.

``--quick`` draws a 160x90 draft into ``gallery/out/`` and leaves ``docs/``
as it is (the docs build runs it so).

Usage: ``python gallery/readme_picture.py [RUN_DIR] [--quick]``
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(globals().get("__file__", "_common.py")).resolve().parent))
import _common as common  # noqa: E402  (this folder's; sphinx-gallery runs a script from it, without __file__)

ROOT = common.ROOT
RUN_DIR = ROOT / "runs" / "demo"
NO_RUN = "make it with 'falling-water demo --out gallery/out' (or 'make demo'), or name a run folder."
PICTURE = ROOT / "docs" / "falling_water.jpg"
RECORD = PICTURE.with_suffix(".json")
QUICK_OUT = common.OUT / "readme_picture_quick.jpg"
SIZE, QUALITY, BACKEND = (960, 540), "final", "povray"
QUICK_SIZE, QUICK_QUALITY = (160, 90), "draft"
VIEW, LOOK = "jet", "default"
JPEG_QUALITY = 88


# %%
# The picture and its record
# --------------------------
# The last frame in the default look, ray-traced by POV-Ray and saved as a
# JPEG; the record beside it says what the picture shows, so that the suite can
# tell when the code has moved on from it.

def make(run_dir: Path, *, quick: bool = False) -> int:
    """Ray-trace the last frame of ``run_dir`` into :data:`PICTURE` and its record (``quick``: a
    draft into :data:`QUICK_OUT`, no record)."""
    import tempfile

    from PIL import Image

    from mistviz.backends import render
    from mistviz.build import look, look_config, scene_for_run
    from sim.io import write_text_atomic

    run_dir = common.run_folder(run_dir, otherwise=NO_RUN,
                                quick_case="falling_water" if quick and run_dir == RUN_DIR else None)
    (w, h), quality = (QUICK_SIZE, QUICK_QUALITY) if quick else (SIZE, QUALITY)
    out = QUICK_OUT if quick else PICTURE
    scene = scene_for_run(run_dir, frame="last", view=VIEW, aspect=w / h, **look(LOOK),
                          layers=look_config(LOOK).layers)
    common.out_folder(out.parent)
    with tempfile.TemporaryDirectory(prefix="readme-picture-") as tmp:
        png = Path(tmp) / "picture.png"
        render(scene, png, BACKEND, width=w, height=h, quality=quality, progress=False)
        tmp_jpg = out.with_name(f".{out.name}.tmp.jpg")
        Image.open(png).convert("RGB").save(tmp_jpg, "JPEG", quality=JPEG_QUALITY, optimize=True)
        tmp_jpg.replace(out)
    record = {"width": w, "height": h, "backend": BACKEND, "quality": quality, "view": VIEW, "look": LOOK,
              "layers": scene.layer_summary(), "t": round(float(scene.t), 6)}
    if not quick:
        write_text_atomic(RECORD, json.dumps(record, indent=2) + "\n")
    print(f"wrote {out} ({w}x{h}, {BACKEND} {quality}): layers: {record['layers']}")
    return 0


# %%
# The command line
# ----------------
# ``RUN_DIR`` and ``--quick``.

def main(argv=None) -> int:
    ap = common.parser(__doc__, run_dir=RUN_DIR, quick="a tiny draft into gallery/out/, docs/ untouched")
    return common.run(ap, argv, lambda args: make(args.run_dir, quick=args.quick))


if __name__ == "__main__":
    common.exit_with(main())
