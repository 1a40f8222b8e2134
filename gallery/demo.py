"""The main job on the built-in default scene: falling water over a WES crest.
===========================================================================

What it does: ``falling-water demo`` (:mod:`mistviz.demo`, steps 1-3, each a
command a user can also type), then the comparison of the two backends
(step 4, a gallery script):

1. ``falling-water run falling_water --out runs/demo --set preset=quick``
   (MPS, d = 1 cm; the run writes ``breakup.json`` when it ends);
2. ``falling-water mist --out runs/demo --from-run runs/demo`` (the SPS mist
   clouds at the breakup point of this run);
3. ``falling-water render runs/demo --backend raster ...`` and
   ``--backend povray --quality draft`` (the paper's Fig. 4, 1280 x 720);
4. ``gallery/compare_raster_povray.py runs/demo`` (side by side, difference, SSIM; ``compare_backends.py`` adds the path tracer).

Stills go to ``gallery/out/``. Takes a few minutes on 2 cores (the
simulation is most of it). A finished run in ``runs/demo`` is reused, an
interrupted one is resumed; ``--fresh`` starts over. ``--quick`` makes a tiny
run in well under a minute (used by the test suite).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

# ---- constants --------------------------------------------------------------
ROOT = Path(globals().get("__file__", "demo.py")).resolve().parents[1]  # sphinx-gallery sets no __file__
RUN = ROOT / "runs" / "demo"
OUT = ROOT / "gallery" / "out"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a tiny run (seconds), small stills")
    ap.add_argument("--fresh", action="store_true", help="discard an earlier demo run")
    ap.add_argument("--run", type=Path, default=RUN, help="run folder (default runs/demo)")
    ap.add_argument("--out", type=Path, default=OUT, help="folder of the stills")
    args = ap.parse_args(argv)
    from mistviz.demo import demo

    t0 = time.perf_counter()
    stills = demo(args.out, run=args.run, quick=args.quick, fresh=args.fresh)
    cmp_args = ["--quick"] if args.quick else []
    cmd = [sys.executable, ROOT / "gallery" / "compare_raster_povray.py", args.run, "--out", args.out, *cmp_args]
    print("$ " + " ".join(str(c) for c in cmd), flush=True)
    if subprocess.run([str(c) for c in cmd], cwd=ROOT).returncode != 0:
        return 1
    print(f"\nDemo done in {time.perf_counter() - t0:.0f} s. Stills:")
    for p in stills:
        print(f"  {p}")
    print(f"  {args.out}/compare_* (raster vs POV-Ray, difference image, SSIM and mean difference)")
    return 0


if __name__ == "__main__":
    # sphinx-gallery runs a script as __main__: a SystemExit there would end the whole build
    sys.path.insert(0, str(Path(globals().get("__file__", "demo.py")).resolve().parent))
    import _common

    _common.exit_with(main())
