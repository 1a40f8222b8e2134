"""The scenes that ship as geometry files
=======================================

A preview of each set-up and, for the run folders given, stills from both
backends.

Usage::

    python gallery/geometry_scenes.py [RUN ...] [--out gallery/out/scenes] [--width 1280 --height 720] [--quick]

Writes ``OUT/preview_NAME.png`` for every file in ``sim/scenes/`` (the walls, the
water, the sources and sinks, the particle count and the expected time step; no
run), and for each RUN its last frame as ``OUT/RUN_raster.png`` and
``OUT/RUN_povray.png`` (draft), with the structure read from the run's walls.json.
``--quick`` draws the stills at 320x180 (the previews are the same).
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(globals().get("__file__", "_common.py")).resolve().parent))
import _common as common  # noqa: E402  (this folder's; sphinx-gallery runs a script from it, without __file__)

from sim.cases.scene import preview  # noqa: E402

SCENES = common.ROOT / "sim" / "scenes"


# %%
# The previews
# ------------
# Every geometry file of ``sim/scenes/`` drawn as its set-up, without a run;
# then, for each run folder given, its last frame from both backends.

def scenes(args) -> int:
    """Write the previews, and the stills of the runs of ``args.runs``, into ``args.out``."""
    out = common.out_folder(args.out)
    width, height = (320, 180) if args.quick else (args.width, args.height)
    for f in sorted(SCENES.glob("*.toml")):
        r = preview(f, out / f"preview_{f.stem}.png")
        print(f"{r['out']}: {r['particles']} particles ({r['fluid']} water), expected dt {r['dt']:.3g} s")
    if args.runs:
        import mistviz

        warnings.simplefilter("ignore")
        for run in args.runs:
            name = Path(run).name
            for backend in ("raster", "povray"):
                png = out / f"{name}_{backend}.png"
                mistviz.render(run, backend=backend, out=png, width=width, height=height, view="all")
                print(png)
    return 0


# %%
# The command line
# ----------------
# ``RUN ...``, ``--out``, ``--width``, ``--height``, ``--quick``.

def main(argv=None) -> int:
    ap = common.parser(__doc__, out=common.OUT / "scenes", out_help="output folder",
                       quick="the runs' stills at 320x180")
    ap.add_argument("runs", nargs="*", help="run folders of the scene case to draw")
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=720)
    return common.run(ap, argv, scenes)


if __name__ == "__main__":
    common.exit_with(main())
