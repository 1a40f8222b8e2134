"""Raster, ray-traced and path-traced: the same scene from each backend, their differences and metrics.
====================================================================================================

Renders one frame of a run folder (or, with ``--test-scene``, the fixed
synthetic scene of :mod:`mistviz.backends.testscene`) with the raster, the
POV-Ray and the Mitsuba backend at the same size and camera, and shows them
side by side with the absolute differences (x4). Mitsuba's volumetric path
tracer is the physically based reference; where it is not installed the
comparison runs with the other two and one sentence says so.

Metrics, for each pair of backends: SSIM (scikit-image, on the RGB images)
and the mean absolute difference in grey levels of 255, for the whole
image, for the pixels the water and mist change (against each backend's
background-only render: where refraction, which only the ray tracers do,
makes them differ most) and for the background alone. On the mist alone
(renders of the mist layer only, against the background-only renders;
:func:`mist_metrics`), on the reference's mist region (Mitsuba's, else
POV-Ray's: the pixels where its mist-only render differs from its
background by more than ``MIST_LEVEL`` grey levels): each backend's mean
brightness there, its ratio to the reference's, the ratio of the brightness
the mist adds to each backend's background, and the overlap (intersection
over union) of the mist regions. For the raster against POV-Ray the targets
are a brightness ratio within 15 % of 1 and an IoU of at least 0.7.
They are printed and written to ``gallery/out/compare_backends.txt``
(``compare_raster_povray.txt`` by the two-way alias
``gallery/compare_raster_povray.py``).

Takes about 3.5 minutes at 960x540 on 2 shared cores with the ``draft`` presets (most
of it Mitsuba; about 15 s without it); ``--quick``: 160x90.

Usage: ``python gallery/compare_backends.py [RUN_DIR] [--frame N|last]
[--test-scene] [--quick] [--quality draft|final] [--size W H]
[--backends raster povray mitsuba] [--mitsuba-spp N]``
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from dataclasses import replace
from itertools import combinations
from pathlib import Path

ROOT = Path(globals().get("__file__", "compare_backends.py")).resolve().parents[1]  # sphinx-gallery sets no __file__
sys.path.insert(0, str(ROOT))

# ---------------------------------------------------------------- constants
RUN_DIR = ROOT / "runs" / "falling_water_quick"
MAKE_RUN = "falling-water run falling_water --out runs/falling_water_quick"
OUT = ROOT / "gallery" / "out"
FRAME = "last"
LAYERS = ("structure", "surface", "mist")
SIZE, QUICK_SIZE = (960, 540), (160, 90)
QUALITY = "draft"
BACKENDS = ("raster", "povray", "mitsuba")
NAMES = {"raster": "raster", "povray": "POV-Ray", "mitsuba": "Mitsuba"}
TITLES = {"raster": "raster (PyVista)", "povray": "ray-traced (POV-Ray)", "mitsuba": "path-traced (Mitsuba 3)"}
DIFF_GAIN = 4.0
WATER_LEVEL = 6  # grey levels: a pixel the water changes, against the background-only render
MIST_LEVEL = 8   # grey levels: a pixel the mist changes, against the background-only render
STEM = "compare_backends"


#: the look of the run's stills (mistviz.build.look), as the demo's stills
LOOK = "default"


def main(argv=None, *, stem: str = STEM, backends=BACKENDS) -> int:
    """The command line; ``stem`` names the text and panel files, ``backends`` are the default ones."""
    from sim.errors import UserError

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run_dir", nargs="?", default=str(RUN_DIR))
    ap.add_argument("--frame", default=FRAME)
    ap.add_argument("--test-scene", action="store_true", help="use the fixed synthetic scene")
    ap.add_argument("--quick", action="store_true", help="tiny images")
    ap.add_argument("--out", default=str(OUT), help="output folder")
    ap.add_argument("--quality", choices=("draft", "final"), default=QUALITY,
                    help="preset of every backend (POV-Ray final lights the mist)")
    ap.add_argument("--size", type=int, nargs=2, metavar=("W", "H"), help="image size (default 960 540)")
    ap.add_argument("--backends", nargs="+", choices=BACKENDS, default=None,
                    help=f"backends to compare (default: {' '.join(backends)}, those installed)")
    ap.add_argument("--mitsuba-spp", type=int, default=None,
                    help="Mitsuba's samples per pixel (default: its preset's)")
    args = ap.parse_args(argv)
    try:
        return run(args, stem=stem, default_backends=backends)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def compare(a, b, mask=None) -> dict:
    """SSIM and mean absolute difference (levels) of two (h, w, 3) uint8 images."""
    import numpy as np
    from skimage.metrics import structural_similarity

    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    ssim, smap = structural_similarity(a, b, channel_axis=2, data_range=255.0, full=True)
    d = np.abs(a - b)
    out = {"ssim": float(ssim), "mad": float(d.mean())}
    if mask is not None and mask.any():
        out["ssim_water"] = float(smap.mean(axis=2)[mask].mean())
        out["mad_water"] = float(d.mean(axis=2)[mask].mean())
    return out


def mist_mask(with_mist, without, level: float = MIST_LEVEL):
    """Pixels where the mean of the RGB channels changes by more than ``level``
    grey levels when the mist is drawn."""
    import numpy as np

    d = np.asarray(with_mist, dtype=np.float64).mean(axis=2) - np.asarray(without, dtype=np.float64).mean(axis=2)
    return np.abs(d) > level


def mist_metrics(image, image_nomist, reference, reference_nomist, level: float = MIST_LEVEL) -> dict:
    """Brightness and extent of the mist of a backend's image against a reference, on the
    reference's mist region.

    ``image`` and ``reference`` show the mist, ``*_nomist`` the same without it
    (here: the mist layer alone, and the background alone).
    ``ratio``: mean grey level (mean of RGB) of ``image`` over that of the
    reference, on the reference's mist region; ``added_ratio``: the same for
    the brightness the mist adds to each render without it; ``iou``:
    intersection over union of the two mist regions (:func:`mist_mask`);
    ``fraction``: the share of the image that the reference's region covers;
    ``grey`` and ``grey_reference``: the two mean grey levels there.
    """
    import numpy as np

    grey = [np.asarray(x, dtype=np.float64).mean(axis=2) for x in (image, image_nomist, reference, reference_nomist)]
    mp = mist_mask(reference, reference_nomist, level)
    mr = mist_mask(image, image_nomist, level)
    union = (mp | mr).sum()
    out = {"fraction": float(mp.mean()), "iou": float((mp & mr).sum() / union) if union else float("nan")}
    if mp.any():
        out["grey"], out["grey_reference"] = float(grey[0][mp].mean()), float(grey[2][mp].mean())
        out["ratio"] = float(out["grey"] / max(out["grey_reference"], 1e-9))
        added_p = (grey[2] - grey[3])[mp].mean()
        out["added_ratio"] = float((grey[0] - grey[1])[mp].mean() / added_p) if added_p > 0 else float("nan")
    else:
        out["ratio"] = out["added_ratio"] = out["grey"] = out["grey_reference"] = float("nan")
    return out


def pick_backends(asked, default) -> tuple[list[str], list[str]]:
    """The backends to compare and the notes on those left out: asked ones must render here
    (else :class:`UserError`); of the default ones, those that cannot are left out with a note."""
    from mistviz.backends import get_backend
    from sim.errors import UserError

    names = list(dict.fromkeys(asked or default))
    notes, use = [], []
    for name in names:
        reason = get_backend(name).unavailable_reason()
        if reason is None:
            use.append(name)
        elif asked:
            raise UserError(reason)
        else:
            notes.append(f"the comparison runs without {NAMES[name]}: {reason}")
    if len(use) < 2:
        raise UserError(f"A comparison needs two backends and only {', '.join(use) or 'none'} can render "
                        f"here; {' '.join(notes) or 'name two with --backends.'}")
    return use, notes


def run(args, *, stem: str = STEM, default_backends=BACKENDS) -> int:
    import numpy as np

    from mistviz.backends import render
    from mistviz.backends.common import read_png, save_png
    from mistviz.backends.testscene import fixed_scene
    from sim.errors import UserError
    from sim.io import list_frames, write_text_atomic

    if args.mitsuba_spp is not None and args.mitsuba_spp < 1:
        raise UserError(f"--mitsuba-spp {args.mitsuba_spp} cannot make an image; give 1 or more samples.")
    if args.test_scene:
        scene, what = fixed_scene(), "fixed test scene"
    else:
        from mistviz.build import look, scene_for_run

        run_dir = Path(args.run_dir)
        if not run_dir.is_dir() or not list_frames(run_dir):
            if not (args.quick and run_dir == RUN_DIR):
                raise UserError(f"Run folder '{run_dir}' is missing or empty; make it with: {MAKE_RUN}")
            sys.path.insert(0, str(ROOT / "gallery"))
            import _common      # the coarse run of --quick

            run_dir = _common.quick_run("falling_water")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            frame = args.frame if args.frame == "last" else int(args.frame)
            scene = scene_for_run(run_dir, frame=frame, **{**look(LOOK), "layers": LAYERS})
        what = f"{run_dir.name} t = {scene.t:.3g} s"
    backends, notes = pick_backends(args.backends, default_backends)
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    size = tuple(args.size) if args.size else (QUICK_SIZE if args.quick else SIZE)
    quality = args.quality
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    img, bg, mist_only, times = {}, {}, {}, {}
    has_mist = any(v.name in scene.layers for v in scene.volumes)

    def draw(sc, name, backend):
        kw = {"spp": args.mitsuba_spp} if backend == "mitsuba" and args.mitsuba_spp else {}
        return read_png(render(sc, out / name, backend, width=size[0], height=size[1], quality=quality, **kw))

    for backend in backends:
        t = time.perf_counter()
        img[backend] = draw(scene, f"compare_{backend}.png", backend)
        times[backend] = time.perf_counter() - t
        bg[backend] = draw(replace(scene, layers=()), f"compare_{backend}_background.png", backend).astype(np.float64)
        if has_mist:
            mist_only[backend] = draw(replace(scene, layers=("mist",)), f"compare_{backend}_mist.png",
                                      backend).astype(np.float64)
    water = np.zeros(img[backends[0]].shape[:2], dtype=bool)
    for backend in backends:
        water |= np.abs(img[backend] - bg[backend]).max(axis=2) > WATER_LEVEL
    extra = f"; Mitsuba {args.mitsuba_spp} spp" if "mitsuba" in backends and args.mitsuba_spp else ""
    lines = [f"{' vs '.join(NAMES[b] for b in backends)} ({what}, {size[0]}x{size[1]} {quality}{extra})"]
    lines += [f"not compared: {n}" for n in notes]
    diffs = {}
    for a, b in combinations(backends, 2):
        m = compare(img[a], img[b], water)
        m_bg = compare(bg[a], bg[b])
        diffs[a, b] = np.clip(np.abs(img[a].astype(np.float64) - img[b]) * DIFF_GAIN, 0, 255).astype(np.uint8)
        name = "compare_difference.png" if (a, b) == ("raster", "povray") else f"compare_difference_{a}_{b}.png"
        save_png(diffs[a, b], out / name)
        lines += [f"{NAMES[a]} vs {NAMES[b]}:",
                  f"whole image:      SSIM {m['ssim']:.4f}   mean |difference| {m['mad']:.2f} levels",
                  f"water and mist:   SSIM {m.get('ssim_water', float('nan')):.4f}   mean |difference| "
                  f"{m.get('mad_water', float('nan')):.2f} levels ({100 * water.mean():.1f} % of the pixels)",
                  f"background only:  SSIM {m_bg['ssim']:.4f}   mean |difference| {m_bg['mad']:.2f} levels"]
    lines.append("render time:      " + ", ".join(f"{NAMES[b]} {times[b]:.2f} s" for b in backends))
    if has_mist:
        ref = "mitsuba" if "mitsuba" in backends else ("povray" if "povray" in backends else backends[-1])
        for b in backends:
            if b == ref:
                continue
            mm = mist_metrics(mist_only[b], bg[b], mist_only[ref], bg[ref])
            line = (f"mist region:      brightness ratio {NAMES[b]}/{NAMES[ref]} {mm['ratio']:.3f} (mean grey "
                    f"{mm['grey']:.1f} against {mm['grey_reference']:.1f}), of the added brightness "
                    f"{mm['added_ratio']:.3f}; extent IoU {mm['iou']:.3f} ({100 * mm['fraction']:.1f} % of "
                    f"the pixels, {NAMES[ref]}'s region)")
            if (b, ref) == ("raster", "povray"):
                ok = (abs(mm["ratio"] - 1.0) <= 0.15) and (mm["iou"] >= 0.7)
                line += f"; target ratio 1 +- 0.15, IoU >= 0.7: {'met' if ok else 'missed'}"
            lines.append(line)
        if ref == "mitsuba" and {"raster", "povray"} <= set(backends):
            mm = mist_metrics(mist_only["raster"], bg["raster"], mist_only["povray"], bg["povray"])
            ok = (abs(mm["ratio"] - 1.0) <= 0.15) and (mm["iou"] >= 0.7)
            lines.append(f"mist region:      brightness ratio raster/POV-Ray {mm['ratio']:.3f}, of the added "
                         f"brightness {mm['added_ratio']:.3f}; extent IoU {mm['iou']:.3f} "
                         f"({100 * mm['fraction']:.1f} % of the pixels, POV-Ray's region; target ratio 1 +- "
                         f"0.15, IoU >= 0.7: {'met' if ok else 'missed'})")
    text = "\n".join(lines) + "\n"
    write_text_atomic(out / f"{stem}.txt", text)
    _panel(backends, img, diffs, lines, out / f"{stem}.png")
    print(text + f"wrote {out / (stem + '.png')} and .txt in {time.perf_counter() - t0:.1f} s")
    return 0


def _panel(backends, img, diffs, lines, path: Path) -> None:
    """The images in a row, and under them the differences of each pair (one row of
    three for two backends: both images and their difference)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sim.io import atomic_path

    tiles = [(TITLES[b], img[b]) for b in backends]
    tiles += [(f"|{NAMES[a]} - {NAMES[b]}| x {DIFF_GAIN:g}", d) for (a, b), d in diffs.items()]
    cols = 3
    rows = -(-len(tiles) // cols)
    h, w = img[backends[0]].shape[:2]
    fig, axes = plt.subplots(rows, cols, figsize=(15, rows * 15 * h / (3 * w) + 1.0), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (title, im) in zip(axes.ravel(), tiles):
        ax.imshow(im)
        ax.set_title(title, fontsize=10)
    fig.suptitle("\n".join(lines[:5]), fontsize=8)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    # sphinx-gallery runs a script as __main__: a SystemExit there would end the whole build
    sys.path.insert(0, str(Path(globals().get("__file__", "compare_backends.py")).resolve().parent))
    import _common

    _common.exit_with(main())
