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

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# ---------------------------------------------------------------- constants
RUN_DIR = ROOT / "runs" / "demo"
PICTURE = ROOT / "docs" / "falling_water.jpg"
RECORD = PICTURE.with_suffix(".json")
QUICK_OUT = ROOT / "gallery" / "out" / "readme_picture_quick.jpg"
SIZE, QUALITY, BACKEND = (960, 540), "final", "povray"
QUICK_SIZE, QUICK_QUALITY = (160, 90), "draft"
VIEW, LOOK = "jet", "default"
JPEG_QUALITY = 88


def main(argv=None) -> int:
    from sim.errors import UserError

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run_dir", nargs="?", default=str(RUN_DIR))
    ap.add_argument("--quick", action="store_true", help="a tiny draft into gallery/out/, docs/ untouched")
    args = ap.parse_args(argv)
    try:
        return make(Path(args.run_dir), quick=args.quick)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def make(run_dir: Path, *, quick: bool = False) -> int:
    import tempfile

    from PIL import Image

    from mistviz.backends import render
    from mistviz.build import look, look_config, scene_for_run
    from sim.errors import UserError
    from sim.io import list_frames, write_text_atomic

    if not list_frames(run_dir):
        raise UserError(f"'{run_dir}' holds no run; make it with 'falling-water demo --out gallery/out' "
                        f"(or 'make demo'), or name a run folder.")
    (w, h), quality = (QUICK_SIZE, QUICK_QUALITY) if quick else (SIZE, QUALITY)
    out = QUICK_OUT if quick else PICTURE
    scene = scene_for_run(run_dir, frame="last", view=VIEW, aspect=w / h, **look(LOOK),
                          layers=look_config(LOOK).layers)
    out.parent.mkdir(parents=True, exist_ok=True)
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


if __name__ == "__main__":
    sys.exit(main())
