"""Raster against ray-traced: the same scene from both backends, their difference and metrics.
===========================================================================================

Renders one frame of a run folder (or, with ``--test-scene``, the fixed
synthetic scene of :mod:`mistviz.backends.testscene`) with the raster and the
POV-Ray backend at the same size and camera, and shows them side by side with
the absolute difference (x4). Metrics: SSIM (scikit-image, on the RGB images)
and the mean absolute difference in grey levels of 255, for the whole image
and for the pixels the water changes (where refraction, which only the ray
tracer does, makes the two differ most). On the mist alone (renders of the
mist layer only, against the background-only renders; :func:`mist_metrics`),
on POV-Ray's mist region, the pixels where its mist-only render differs from
its background by more than ``MIST_LEVEL`` grey levels: the ratio of the two
backends' mean brightness there, the ratio of the brightness the mist adds
to each backend's background, and the overlap (intersection over union) of
the two backends' mist regions; the targets are a brightness ratio within
15 % of 1 and an IoU of at least 0.7.
They are printed and written to ``gallery/out/compare_raster_povray.txt``.

Takes about 15 s at 960x540 on 2 cores with the POV-Ray ``draft`` preset;
``--quick``: 160x90, a few seconds.

Usage: ``python gallery/compare_raster_povray.py [RUN_DIR] [--frame N|last]
[--test-scene] [--quick] [--quality draft|final] [--size W H]``
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# ---------------------------------------------------------------- constants
RUN_DIR = ROOT / "runs" / "falling_water_quick"
MAKE_RUN = "falling-water run falling_water --out runs/falling_water_quick"
OUT = ROOT / "gallery" / "out"
FRAME = "last"
LAYERS = ("structure", "surface", "mist")
SIZE, QUICK_SIZE = (960, 540), (160, 90)
QUALITY = "draft"
DIFF_GAIN = 4.0
WATER_LEVEL = 6  # grey levels: a pixel the water changes, against the background-only render
MIST_LEVEL = 8   # grey levels: a pixel the mist changes, against the background-only render


#: the look of the run's stills (mistviz.build.look), as the demo's stills
LOOK = "default"


def main(argv=None) -> int:
    from sim.errors import UserError

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run_dir", nargs="?", default=str(RUN_DIR))
    ap.add_argument("--frame", default=FRAME)
    ap.add_argument("--test-scene", action="store_true", help="use the fixed synthetic scene")
    ap.add_argument("--quick", action="store_true", help="tiny images")
    ap.add_argument("--out", default=str(OUT), help="output folder")
    ap.add_argument("--quality", choices=("draft", "final"), default=QUALITY,
                    help="preset of both backends (POV-Ray final lights the mist)")
    ap.add_argument("--size", type=int, nargs=2, metavar=("W", "H"), help="image size (default 960 540)")
    args = ap.parse_args(argv)
    try:
        return run(args)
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


def mist_metrics(raster, raster_nomist, povray, povray_nomist, level: float = MIST_LEVEL) -> dict:
    """Brightness and extent of the mist of the two backends on POV-Ray's mist region.

    ``raster`` and ``povray`` show the mist, ``*_nomist`` the same without it
    (here: the mist layer alone, and the background alone).
    ``ratio``: mean grey level (mean of RGB) of the raster image over that of
    POV-Ray, on POV-Ray's mist region; ``added_ratio``: the same for the
    brightness the mist adds to each backend's render without it; ``iou``:
    intersection over union of the two mist regions (:func:`mist_mask`);
    ``fraction``: the share of the image that POV-Ray's region covers.
    """
    import numpy as np

    grey = [np.asarray(x, dtype=np.float64).mean(axis=2) for x in (raster, raster_nomist, povray, povray_nomist)]
    mp = mist_mask(povray, povray_nomist, level)
    mr = mist_mask(raster, raster_nomist, level)
    union = (mp | mr).sum()
    out = {"fraction": float(mp.mean()), "iou": float((mp & mr).sum() / union) if union else float("nan")}
    if mp.any():
        out["ratio"] = float(grey[0][mp].mean() / max(grey[2][mp].mean(), 1e-9))
        added_p = (grey[2] - grey[3])[mp].mean()
        out["added_ratio"] = float((grey[0] - grey[1])[mp].mean() / added_p) if added_p > 0 else float("nan")
    else:
        out["ratio"] = out["added_ratio"] = float("nan")
    return out


def run(args) -> int:
    import numpy as np

    from mistviz.backends import render
    from mistviz.backends.common import read_png, save_png
    from mistviz.backends.testscene import fixed_scene
    from sim.errors import UserError
    from sim.io import list_frames, write_text_atomic

    if args.test_scene:
        scene, what = fixed_scene(), "fixed test scene"
    else:
        from mistviz.build import look, scene_for_run

        run_dir = Path(args.run_dir)
        if not run_dir.is_dir() or not list_frames(run_dir):
            raise UserError(f"Run folder '{run_dir}' is missing or empty; make it with: {MAKE_RUN}")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            frame = args.frame if args.frame == "last" else int(args.frame)
            scene = scene_for_run(run_dir, frame=frame, **{**look(LOOK), "layers": LAYERS})
        what = f"{run_dir.name} t = {scene.t:.3g} s"
    size = tuple(args.size) if args.size else (QUICK_SIZE if args.quick else SIZE)
    quality = args.quality
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    img, bg, mist_only, times = {}, {}, {}, {}
    has_mist = any(v.name in scene.layers for v in scene.volumes)
    for backend in ("raster", "povray"):
        t = time.perf_counter()
        p = render(scene, out / f"compare_{backend}.png", backend, width=size[0], height=size[1],
                   quality=quality)
        times[backend] = time.perf_counter() - t
        img[backend] = read_png(p)
        q = render(replace(scene, layers=()), out / f"compare_{backend}_background.png", backend,
                   width=size[0], height=size[1], quality=quality)
        bg[backend] = read_png(q).astype(np.float64)
        if has_mist:
            q = render(replace(scene, layers=("mist",)), out / f"compare_{backend}_mist.png", backend,
                       width=size[0], height=size[1], quality=quality)
            mist_only[backend] = read_png(q).astype(np.float64)
    water = (np.abs(img["povray"] - bg["povray"]).max(axis=2) > WATER_LEVEL) | \
            (np.abs(img["raster"] - bg["raster"]).max(axis=2) > WATER_LEVEL)
    m = compare(img["raster"], img["povray"], water)
    m_bg = compare(bg["raster"], bg["povray"])
    diff = np.clip(np.abs(img["raster"].astype(np.float64) - img["povray"]) * DIFF_GAIN, 0, 255)
    save_png(diff.astype(np.uint8), out / "compare_difference.png")
    lines = [f"raster vs POV-Ray ({what}, {size[0]}x{size[1]} {quality})",
             f"whole image:      SSIM {m['ssim']:.4f}   mean |difference| {m['mad']:.2f} levels",
             f"water and mist:   SSIM {m.get('ssim_water', float('nan')):.4f}   mean |difference| "
             f"{m.get('mad_water', float('nan')):.2f} levels ({100 * water.mean():.1f} % of the pixels)",
             f"background only:  SSIM {m_bg['ssim']:.4f}   mean |difference| {m_bg['mad']:.2f} levels",
             f"render time:      raster {times['raster']:.2f} s, POV-Ray {times['povray']:.2f} s"]
    if has_mist:
        mm = mist_metrics(mist_only["raster"], bg["raster"], mist_only["povray"], bg["povray"])
        ok = (abs(mm["ratio"] - 1.0) <= 0.15) and (mm["iou"] >= 0.7)
        lines.append(f"mist region:      brightness ratio raster/POV-Ray {mm['ratio']:.3f}, of the added "
                     f"brightness {mm['added_ratio']:.3f}; extent IoU {mm['iou']:.3f} "
                     f"({100 * mm['fraction']:.1f} % of the pixels; target ratio 1 +- 0.15, IoU >= 0.7: "
                     f"{'met' if ok else 'missed'})")
    text = "\n".join(lines) + "\n"
    write_text_atomic(out / "compare_raster_povray.txt", text)
    _panel(img, diff, lines, out / "compare_raster_povray.png")
    print(text + f"wrote {out / 'compare_raster_povray.png'} and .txt in "
          f"{time.perf_counter() - t0:.1f} s")
    return 0


def _panel(img, diff, lines, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sim.io import atomic_path

    h, w = img["raster"].shape[:2]
    fig, axes = plt.subplots(1, 3, figsize=(15, 15 * h / (3 * w) + 1.0))
    for ax, (title, im) in zip(axes, (("raster (PyVista)", img["raster"]),
                                      ("ray-traced (POV-Ray)", img["povray"]),
                                      (f"|difference| x {DIFF_GAIN:g}", diff.astype("uint8")))):
        ax.imshow(im)
        ax.set_title(title, fontsize=10)
        ax.axis("off")
    fig.suptitle("\n".join(lines[:3]), fontsize=8)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
