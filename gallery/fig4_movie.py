"""The paper's Fig. 4 as movies: the last second of a falling-water run, raster and POV-Ray.
=========================================================================================

The frames of the last simulated second of a falling-water run folder, drawn
as in ``fig4_falling_water.py`` (the water extruded into a slab 40 particle
diameters deep, beads on the surface particles, the SPS mist of the isolated
particles from ``RUN_DIR/mist.npz``; the ``glassy`` look) and seen by one
camera for the whole movie (:mod:`mistviz.animate`: the default camera of the
union of the frames' boxes), so that only the water and the mist move:

``fig4_movie_raster.mp4``  every frame, raster ``final`` at 1280x720, at 25
                           frames a second (half speed for frames 0.02 s apart);
``fig4_movie_povray.mp4``  every other frame, POV-Ray ``draft`` at 1280x720, at
                           25 frames a second (real time for frames 0.02 s
                           apart: a 1 s movie).

The images stay in ``fig4_movie_<backend>_frames/`` beside each movie; a
stopped run resumes from them. On 2 shared cores, for the quick preset's
run (d = 1 cm): the raster movie 7.5 minutes (9 s a frame), the POV-Ray one
5 minutes (11 s a frame); ``--quick``: the last 3 frames of each at 64x36,
about 15 seconds (``fig4_movie_<backend>_quick.mp4``).

Make the run folder (and its mist) first::

    falling-water run falling_water --out runs/falling_water_quick
    falling-water mist --from-run runs/falling_water_quick --out runs/falling_water_quick

Usage: ``python gallery/fig4_movie.py [RUN_DIR] [--quick] [--out DIR] [--backend raster|povray]``
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(globals().get("__file__", "_common.py")).resolve().parent))
import _common as common  # noqa: E402  (this folder's; sphinx-gallery runs a script from it, without __file__)

RUN_DIR = common.FALLING_WATER_RUN
MAKE_RUN = common.MAKE_FALLING_WATER_RUN
OUT = common.OUT
SECONDS = 1.0                # the last SECONDS of simulated time
LAYERS = ("surface", "mist")
LOOK = "default"             # as fig4_falling_water.py
FPS = 25.0
#: backend -> (size, quality, every K-th frame of the window)
MOVIES = {"raster": ((1280, 720), "final", 1),
          "povray": ((1280, 720), "draft", 2)}
QUICK_SIZE, QUICK_QUALITY, QUICK_FRAMES = (64, 36), "draft", 3
POVRAY_TIMEOUT = 600.0       # s a frame


# %%
# Which frames
# ------------
# The frames of the run's last second, every frame for the raster movie and
# every other one for POV-Ray's, always ending on the last frame.

def movie_frames(run_dir: Path, quick: bool, every: int) -> list[int]:
    """Frame numbers of the last SECONDS of the run (every ``every``-th, ending on the
    last frame), or its last QUICK_FRAMES frames."""
    import numpy as np

    from mistviz.animate import frame_times

    t = frame_times(run_dir)
    n = len(t)
    if quick:
        return list(range(max(0, n - QUICK_FRAMES), n))
    first = int(np.flatnonzero(t >= t[-1] - SECONDS - 1e-9)[0])
    return list(range(n - 1, first - 1, -every))[::-1]


# %%
# The movies
# ----------
# Every backend is checked before any frame is drawn (a missing one is one
# sentence); then each movie is made by :func:`mistviz.animate.animate` with one
# camera for all its frames, reusing the images a stopped run left.

def run(args) -> int:
    """Make the movie of each backend asked for into ``args.out``."""
    from mistviz.animate import animate, frame_times
    from mistviz.backends import require
    from mistviz.build import look

    run_dir = common.run_folder(args.run_dir, make=MAKE_RUN,
                                quick_case="falling_water" if args.quick and args.run_dir == RUN_DIR else None)
    out = common.out_folder(args.out)
    backends = args.backend or list(MOVIES)
    for b in backends:
        require(b)                       # before any frame is drawn
    t = frame_times(run_dir)
    t0 = time.perf_counter()
    for b in backends:
        size, quality, every = MOVIES[b]
        if args.quick:
            size, quality = QUICK_SIZE, QUICK_QUALITY
        frames = movie_frames(run_dir, args.quick, every)
        movie = out / f"fig4_movie_{b}{'_quick' if args.quick else ''}.mp4"
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = animate(run_dir, movie, frames=frames, backend=b, width=size[0], height=size[1],
                          quality=quality, fps=FPS, options={"timeout_s": POVRAY_TIMEOUT},
                          progress=not args.quick, **{**look(LOOK), "layers": LAYERS})
        for msg in sorted({str(w.message) for w in caught}):
            print(f"warning: {msg}", file=sys.stderr)
        print(f"wrote {movie} ({res['frames']} frames, t = {t[frames[0]]:.3g}..{t[frames[-1]]:.3g} s, "
              f"{size[0]}x{size[1]} {b} {quality}, {FPS:g} fps = {res['frames'] / FPS:.2f} s; "
              f"{res['rendered']} rendered, {res['kept']} kept in {res['folder'].name}/) in "
              f"{res['wall_s']:.1f} s")
    print(f"total {time.perf_counter() - t0:.1f} s")
    return 0


# %%
# The command line
# ----------------
# ``RUN_DIR``, ``--quick``, ``--out``, ``--backend raster|povray`` (repeatable).

def main(argv=None) -> int:
    ap = common.parser(__doc__, run_dir=RUN_DIR, quick="the last 3 frames, tiny draft images", out=OUT)
    ap.add_argument("--backend", choices=tuple(MOVIES), action="append",
                    help="only this backend's movie (default: both)")
    return common.run(ap, argv, run)


if __name__ == "__main__":
    common.exit_with(main())
