"""Does the mist read as one mass that grows down the jet? The paper's mist against the default.
=============================================================================================

Gotoh et al. (2003), Fig. 4: "after breakup a mass of mist covers the water
sheet; white, cloud-like masses grow as the jet falls". Renders one frame of
a run folder's mist layer alone and the background alone (raster, draft, the
camera of the frame's full still) twice: with the paper's mist (four copies
of each isolated particle's cloud across the span, ``mist_rows=4,
mist_delay=0``) and with the default (a breakup event per row, each row the
run's event stream a delay of its own earlier; :mod:`mistviz.geometry.mist`,
"Across the span"), and measures on each mist region (:func:`mass_metrics`;
the pixels the mist changes by more than ``MIST_LEVEL`` grey levels):

``pieces``   connected regions (8-neighbours) of at least ``MIN_PIECE`` of the
             region's area: one mass is 1 to 3, a field of puffs many;
``largest``  the share of the region in its largest piece;
``growth``   the mean width (pixels per image row) of the lowest third of the
             region's height over that of the highest third, the breakup
             being at its top: above 1 the mass widens as the jet falls.

The targets (:func:`reads_as_mass`): ``pieces <= 3`` and ``largest >= 0.9``;
``growth`` is reported, not a target (the paper's mist widens downwards too
in some frames of the quick preset: 1.25, 1.91, 4.41 at frames 150, 100 and
125, the default 2.26, 1.45, 2.36). Prints both and writes the images and
``gallery/out/mist_mass.txt``. About 30 s at 480x270 on 2 cores; ``--quick``:
192x108.

Usage: ``python gallery/mist_mass.py RUN_DIR [--frame N|last] [--quick] [--size W H]``
"""

from __future__ import annotations

import sys
import warnings
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(globals().get("__file__", "_common.py")).resolve().parent))
import _common as common  # noqa: E402  (this folder's; sphinx-gallery runs a script from it, without __file__)

OUT = common.OUT
FRAME = "last"
SIZE, QUICK_SIZE = (480, 270), (192, 108)
MIST_LEVEL = 8        # grey levels: a pixel the mist changes, against the background-only render
MIN_PIECE = 0.01      # a connected piece smaller than this share of the region is left uncounted
TARGETS = {"pieces": 3, "largest": 0.9}
#: the two mists compared: (name, scene options)
MISTS = (("paper", {"mist_rows": 4, "mist_delay": 0.0}), ("default", {}))
NO_RUN = "give a run folder of frame_NNNNN.npz files."


# %%
# The measures
# ------------
# The mist region is the pixels the mist changes by more than ``MIST_LEVEL``
# grey levels; its pieces, its largest piece's share and its growth downwards
# say whether it reads as one mass.

def mass_metrics(with_mist, without, level: float = MIST_LEVEL) -> dict:
    """``pieces``, ``largest``, ``growth`` and ``fraction`` (the region's share of
    the image) of the mist region (module docstring) of two (h, w, 3) images."""
    import numpy as np
    from scipy import ndimage

    d = np.asarray(with_mist, dtype=np.float64).mean(axis=2) - np.asarray(without, dtype=np.float64).mean(axis=2)
    mask = np.abs(d) > level
    area = int(mask.sum())
    if area == 0:
        return {"pieces": 0, "largest": 0.0, "growth": float("nan"), "fraction": 0.0}
    lab, n = ndimage.label(mask, structure=np.ones((3, 3), dtype=bool))
    sizes = np.bincount(lab.ravel())[1:]
    rows = np.flatnonzero(mask.any(axis=1))
    top, bottom = rows[0], rows[-1] + 1
    third = max((bottom - top) // 3, 1)
    width = mask.sum(axis=1).astype(np.float64)
    upper = width[top:top + third].mean()
    lower = width[bottom - third:bottom].mean()
    return {"pieces": int(np.count_nonzero(sizes >= MIN_PIECE * area)), "largest": float(sizes.max() / area),
            "growth": float(lower / max(upper, 1e-9)), "fraction": area / mask.size}


def reads_as_mass(m: dict) -> bool:
    """True where ``m`` (:func:`mass_metrics`) meets every target of :data:`TARGETS`."""
    return m["pieces"] <= TARGETS["pieces"] and m["largest"] >= TARGETS["largest"]


# %%
# The images
# ----------
# The mist layer alone and the background alone, raster draft, both on the
# camera of the frame's full still.

def mist_images(run_dir, frame, size, out: Path, options: dict, name: str):
    """(mist-only, background-only) raster images of one frame, on the camera of its full still."""
    from mistviz.backends import render
    from mistviz.backends.common import read_png
    from mistviz.build import scene_for_run

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        full = scene_for_run(run_dir, frame=frame, aspect=size[0] / size[1], **options)
        mist = scene_for_run(run_dir, frame=frame, camera=full.camera, layers=("mist",), **options)
    a = render(mist, out / f"mist_mass_{name}.png", "raster", width=size[0], height=size[1], quality="draft")
    b = render(replace(mist, layers=()), out / f"mist_mass_{name}_background.png", "raster",
               width=size[0], height=size[1], quality="draft")
    return read_png(a), read_png(b)


# %%
# Both mists
# ----------
# The paper's mist and the default, measured and judged; the lines are printed
# and written to ``mist_mass.txt``.

def measure(args) -> int:
    """Render and measure both mists of :data:`MISTS` on one frame of ``args.run_dir``."""
    from sim.io import write_text_atomic

    run_dir = common.run_folder(args.run_dir, otherwise=NO_RUN, quick_case="falling_water" if args.quick and
                                args.run_dir == common.FALLING_WATER_RUN else None)
    frame = args.frame
    size = tuple(args.size) if args.size else (QUICK_SIZE if args.quick else SIZE)
    out = common.out_folder(args.out)
    lines = [f"mist as a mass ({run_dir.name}, frame {frame}, {size[0]}x{size[1]} raster draft); targets: "
             f"pieces <= {TARGETS['pieces']}, largest >= {TARGETS['largest']}"]
    for name, opts in MISTS:
        m = mass_metrics(*mist_images(run_dir, frame, size, out, opts, name))
        lines.append(f"{name:8s} pieces {m['pieces']:3d}   largest {m['largest']:.2f}   growth "
                     f"{m['growth']:.2f}   region {100 * m['fraction']:.1f} % of the image   "
                     f"{'mass' if reads_as_mass(m) else 'puffs'}")
    text = "\n".join(lines) + "\n"
    print(text, end="")
    write_text_atomic(out / "mist_mass.txt", text)
    return 0


# %%
# The command line
# ----------------
# ``RUN_DIR`` (required), ``--frame N|last``, ``--quick``, ``--size W H``, ``--out``.

def main(argv=None) -> int:
    ap = common.parser(__doc__, run_dir=common.FALLING_WATER_RUN, frame=FRAME, quick="tiny images", out=OUT)
    ap.add_argument("--size", type=int, nargs=2, metavar=("W", "H"), help="image size (default 480 270)")
    return common.run(ap, argv, measure)


if __name__ == "__main__":
    common.exit_with(main())
