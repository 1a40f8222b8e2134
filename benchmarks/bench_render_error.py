"""Image error against render time for every backend, against a path-traced reference.

Renders one frame of a run folder (the comparison's scene of
``gallery/compare_backends.py``: structure, surface and mist, the default
camera) with the raster's and POV-Ray's presets and with Mitsuba at a range
of samples per pixel, and scores each image against a Mitsuba render of
``REFERENCE_SPP`` samples of another seed (independent of the images it
scores): the root mean square difference in sRGB levels of 255 (over the
three channels), 1 - SSIM (scikit-image, RGB), and the mist's mean grey
level on the reference's mist region (pixels that a render without the mist
differs from by more than 8 levels) over the reference's. Each row gives
the wall time and the CPU time of the process and its children (POV-Ray is
a child; Mitsuba and the raster run in threads of this process), after one
tiny render per backend that starts it (OpenGL, POV-Ray's start-up, Mitsuba's
first compilation is still counted in its first row).

The raster and POV-Ray are biased approximations of the light transport
(single scattering and an ambient glow in the mist, no caustics, POV-Ray's
water without shadows): their error plateaus however long they take, while
Mitsuba's falls as one over the square root of the samples until the
reference's own noise (at ``REFERENCE_SPP``: about half that of the
``REFERENCE_SPP / 4`` row) is reached.

Writes ``benchmarks/out/render_error.txt`` (the table), ``.json`` and the
plot ``render_error.png`` (``--figure`` puts it elsewhere). The default
240x135 with a 1024-sample reference takes about 8 minutes on 2 shared cores, most
of it the reference; ``--quick``: 96x54, a 128-sample reference, a minute.

Usage: ``python benchmarks/bench_render_error.py RUN_DIR [--frame N|last] [--quick] [--size W H]
[--reference-spp N] [--figure PATH]``
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

OUT = ROOT / "benchmarks" / "out"
SIZE, QUICK_SIZE = (240, 135), (96, 54)
REFERENCE_SPP, QUICK_REFERENCE_SPP = 1024, 128
SPP = (4, 16, 64, 256)
QUICK_SPP = (4, 16)
LAYERS = ("structure", "surface", "mist")
MIST_LEVEL = 8.0      # grey levels: the reference's mist region, against a render without the mist
NOMIST_SPP = 64       # samples of the render without the mist that finds that region
MAKE_RUN = "falling-water demo --out gallery/out"


def cpu_s() -> float:
    r = [resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)]
    return sum(x.ru_utime + x.ru_stime for x in r)


def timed(fn):
    """``fn()``'s image (float RGB levels), its wall time and its CPU time (s)."""
    from mistviz.backends.common import read_png

    c, t = cpu_s(), time.perf_counter()
    path = fn()
    return read_png(path).astype(np.float64), time.perf_counter() - t, cpu_s() - c


def main(argv=None) -> int:
    from sim.errors import UserError

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run_dir", help="run folder (frame_NNNNN.npz files)")
    ap.add_argument("--frame", default="last")
    ap.add_argument("--quick", action="store_true", help="96x54, a 128-sample reference")
    ap.add_argument("--size", type=int, nargs=2, metavar=("W", "H"))
    ap.add_argument("--reference-spp", type=int, default=None)
    ap.add_argument("--figure", default=str(OUT / "render_error.png"), help="where the plot goes")
    args = ap.parse_args(argv)
    try:
        return run(args)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def run(args) -> int:
    from skimage.metrics import structural_similarity

    from mistviz.backends import povray, raster, require
    from mistviz.build import look, scene_for_run
    from sim.errors import UserError
    from sim.io import list_frames, write_text_atomic

    run_dir = Path(args.run_dir)
    if not run_dir.is_dir() or not list_frames(run_dir):
        raise UserError(f"Run folder '{run_dir}' is missing or empty; make it with: {MAKE_RUN}")
    mitsuba = require("mitsuba")
    require("povray")
    size = tuple(args.size) if args.size else (QUICK_SIZE if args.quick else SIZE)
    ref_spp = args.reference_spp or (QUICK_REFERENCE_SPP if args.quick else REFERENCE_SPP)
    spps = [s for s in (QUICK_SPP if args.quick else SPP) if s < ref_spp]
    if ref_spp < 2 or min(size) < 8:
        raise UserError(f"A reference of {ref_spp} samples at {size[0]}x{size[1]} scores nothing; "
                        "give --reference-spp 2 or more and a size of 8 pixels or more.")
    frame = args.frame if args.frame == "last" else int(args.frame)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene = scene_for_run(run_dir, frame=frame, aspect=size[0] / size[1],
                              **{**look("default"), "layers": LAYERS})
    what = f"{run_dir.name} t = {scene.t:.3g} s"
    OUT.mkdir(parents=True, exist_ok=True)
    work = OUT / "render_error"
    work.mkdir(exist_ok=True)
    w, h = size

    def mts(sc, spp, seed, name):
        return lambda: mitsuba.render(sc, work / name, width=w, height=h, spp=spp, seed=seed)

    # start every backend once (OpenGL, POV-Ray, Dr.Jit) on a tiny image
    raster.render(scene, work / "start.png", width=16, height=9)
    povray.render(scene, work / "start.png", width=16, height=9, quality="draft")
    mitsuba.render(scene, work / "start.png", width=16, height=9, spp=1)
    print(f"scene: {what}; {w}x{h}; reference: Mitsuba {ref_spp} spp", flush=True)
    ref, t_ref, c_ref = timed(mts(scene, ref_spp, 1, "reference.png"))
    print(f"reference: {t_ref:.1f} s wall, {c_ref:.1f} s CPU", flush=True)
    nomist, _, _ = timed(mts(replace(scene, layers=tuple(x for x in scene.layers if x != "mist")),
                             min(NOMIST_SPP, ref_spp), 2, "nomist.png"))
    mist = np.abs(ref.mean(axis=2) - nomist.mean(axis=2)) > MIST_LEVEL
    mist = mist if mist.any() else None

    def score(label, img, t, cpu):
        return {"label": label, "wall_s": t, "cpu_s": cpu,
                "rmse": float(np.sqrt(np.mean((img - ref) ** 2))),
                "dssim": float(1.0 - structural_similarity(img, ref, channel_axis=2, data_range=255.0)),
                "mist_ratio": (float(img.mean(axis=2)[mist].mean() / ref.mean(axis=2)[mist].mean())
                               if mist is not None else float("nan"))}

    head = f"{'backend and quality':26s} {'wall s':>8s} {'CPU s':>8s} {'RMSE':>7s} {'1-SSIM':>7s} {'mist':>6s}"

    def line(r):
        return (f"{r['label']:26s} {r['wall_s']:8.2f} {r['cpu_s']:8.2f} {r['rmse']:7.2f} {r['dssim']:7.4f} "
                f"{r['mist_ratio']:6.3f}")

    print(head)
    rows = []
    jobs = [(f"raster {q}", lambda q=q: raster.render(scene, work / f"raster_{q}.png", width=w, height=h, quality=q))
            for q in ("draft", "final")]
    jobs += [(f"POV-Ray {q}", lambda q=q: povray.render(scene, work / f"povray_{q}.png", width=w, height=h,
                                                        quality=q)) for q in ("draft", "final")]
    jobs += [(f"Mitsuba {s} spp", mts(scene, s, 0, f"mitsuba_{s}.png")) for s in spps]
    for label, fn in jobs:
        rows.append(score(label, *timed(fn)))
        print(line(rows[-1]), flush=True)
    lines = [f"Image error against a Mitsuba reference ({what}, {w}x{h}, reference {ref_spp} spp of another "
             f"seed: {t_ref:.0f} s wall, {c_ref:.0f} s CPU); RMSE in sRGB levels of 255; 'mist': mean grey on "
             f"the reference's mist region ({100 * (mist.mean() if mist is not None else 0):.1f} % of the "
             f"pixels) over the reference's", head] + [line(r) for r in rows]
    text = "\n".join(lines) + "\n"
    print(text)
    write_text_atomic(OUT / "render_error.txt", text)
    write_text_atomic(OUT / "render_error.json", json.dumps(
        {"scene": what, "size": size, "reference_spp": ref_spp, "reference_wall_s": t_ref, "rows": rows},
        indent=1) + "\n")
    _plot(rows, Path(args.figure), f"{what}, {w}x{h}, against Mitsuba {ref_spp} spp")
    print(f"wrote {OUT / 'render_error.txt'}, .json and {args.figure}")
    return 0


def _plot(rows, path: Path, what: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sim.io import atomic_path

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    for ax, key, name in ((axes[0], "rmse", "RMSE (sRGB levels of 255)"), (axes[1], "dssim", "1 - SSIM")):
        for backend, colour, marker in (("raster", "C0", "s"), ("POV-Ray", "C1", "o"), ("Mitsuba", "C3", "^")):
            rs = [r for r in rows if r["label"].startswith(backend)]
            ax.plot([r["wall_s"] for r in rs], [r[key] for r in rs], marker=marker, color=colour, label=backend,
                    ls="-" if backend == "Mitsuba" else ":")
            for r in rs:
                ax.annotate(r["label"].split(" ", 1)[1], (r["wall_s"], r[key]), fontsize=6, xytext=(3, 2),
                            textcoords="offset points")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time (s, 2 shared cores)")
        ax.set_ylabel(name)
        ax.grid(True, which="both", lw=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"Error against time: {what}", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=90)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
