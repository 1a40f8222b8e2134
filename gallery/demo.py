"""The main job on the built-in default scene: falling water over a WES crest.

What it does, each step a command a user can also type:

1. ``python -m sim run falling_water --out runs/demo --set preset=quick``
   (MPS, d = 1 cm; the run writes ``breakup.json`` when it ends);
2. ``python -m sim mist --out runs/demo --from-run runs/demo`` (the SPS mist
   clouds at the breakup point of this run);
3. ``python -m mistviz render runs/demo --backend raster ...`` and
   ``--backend povray --quality draft`` (the paper's Fig. 4, 1280 x 720);
4. ``gallery/compare_raster_povray.py runs/demo`` (side by side, difference, SSIM).

Stills go to ``gallery/out/``. Takes a few minutes on 2 cores (the
simulation is most of it). A finished run in ``runs/demo`` is reused, an
interrupted one is resumed; ``--fresh`` starts over. ``--quick`` makes a tiny
run in well under a minute (used by the test suite).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from pathlib import Path

# ---- constants --------------------------------------------------------------
ROOT = Path(__file__).resolve().parents[1]
RUN = ROOT / "runs" / "demo"
OUT = ROOT / "gallery" / "out"
WIDTH, HEIGHT = 1280, 720
QUICK_SETS = ["t_end=0.3", "output_dt=0.05"]


def _run(cmd: list[str]) -> None:
    print("$ " + " ".join(str(c) for c in cmd), flush=True)
    r = subprocess.run([str(c) for c in cmd], cwd=ROOT)
    if r.returncode != 0:
        raise SystemExit(r.returncode)


def _finished(run: Path) -> bool:
    import tomllib

    from sim import io

    toml = run / "run.toml"
    if not toml.is_file() or not io.list_frames(run):
        return False
    t_end = tomllib.loads(toml.read_text())["t_end"]
    log = io.read_log(run)
    return bool(log) and log[-1]["t"] >= t_end - 1e-9 and (run / "breakup.json").is_file()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a tiny run (seconds), small stills")
    ap.add_argument("--fresh", action="store_true", help="discard an earlier demo run")
    ap.add_argument("--run", type=Path, default=RUN, help="run folder (default runs/demo)")
    ap.add_argument("--out", type=Path, default=OUT, help="folder of the stills")
    args = ap.parse_args(argv)
    py = sys.executable
    run, out = args.run, args.out
    out.mkdir(parents=True, exist_ok=True)
    w, h = (320, 180) if args.quick else (WIDTH, HEIGHT)
    t0 = time.perf_counter()

    if args.fresh and run.exists():
        shutil.rmtree(run)
    sets = ["--set", "preset=quick"] + [x for s in (QUICK_SETS if args.quick else []) for x in ("--set", s)]
    if not _finished(run):
        if (run / "checkpoint.npz").is_file():
            _run([py, "-m", "sim", "run", "falling_water", "--out", run, "--resume", *sets])
        else:
            _run([py, "-m", "sim", "run", "falling_water", "--out", run, *sets])
    mist_sets = ["--set", "n_mist=100"] if args.quick else []
    _run([py, "-m", "sim", "mist", "--out", run, "--from-run", run, *mist_sets])

    tag = "_quick" if args.quick else ""
    raster = out / f"falling_water_raster{tag}.png"
    pov = out / f"falling_water_povray{tag}.png"
    common = ["--frame", "last", "--width", str(w), "--height", str(h), "--look", "glassy"]
    _run([py, "-m", "mistviz", "render", run, "--backend", "raster", "--out", raster, *common])
    _run([py, "-m", "mistviz", "render", run, "--backend", "povray", "--quality", "draft",
          "--out", pov, *common])
    cmp_args = ["--quick"] if args.quick else []
    _run([py, ROOT / "gallery" / "compare_raster_povray.py", run, "--out", out, *cmp_args])
    print(f"\nDemo done in {time.perf_counter() - t0:.0f} s. Stills:")
    for p in (raster, pov):
        print(f"  {p}")
    print(f"  {out}/compare_* (raster vs POV-Ray, difference image, SSIM and mean difference)")
    print(f"Run folder (snapshots, series.pvd for ParaView, breakup.json, mist.npz): {run}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
