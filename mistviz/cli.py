"""Command line of the picture side: ``falling-water COMMAND ...``.

Commands
--------
``render RUN_DIR --out IMAGE.png [--frame N|last] [--backend raster|povray]
[--width W --height H] [--layers structure outline slab surface whitewater beads mist] [--look default|paper|glassy] [--mist MIST.npz]
[--view jet|all|pool|eye | --camera CAMERA.toml] [--background daylight|checker]
[--quality draft|final] [--timeout S]``
    one still of one frame of a run folder (``mistviz.build.scene_for_run``);
    the POV-Ray backend also leaves its scene folder ``IMAGE_pov/`` beside it.
``animate RUN_DIR --out MOVIE.mp4 [--backend raster|povray] [--every K] [--fps F] ...``
    every frame (or every K-th) of a run folder as an H.264 movie, all seen by
    one camera (``mistviz.animate``); the frames are kept in ``MOVIE_frames/``,
    and a rerun renders only those missing (other options are refused).
``show RUN_DIR [--frame N|last] [--layers ...] [--mist MIST.npz]``
    an interactive raster window (needs a display).

``--layers`` with no names draws the background only. ``--view`` picks a
named framing (``mistviz.camera.view_camera``: ``jet``, the default, the
falling water from the crest to where it lands; ``all``, the whole scene;
``pool``, the plunge pool where the nappe lands, ``all`` without one;
``eye``, from the bank at the pool's end at eye height up the channel,
between side walls, at the falling water, the demo's);
``--camera`` reads the numbers of a camera from a TOML file
(``mistviz.camera.load_camera``: ``position``, ``focal_point``, ``view_up``,
``view_angle``). A movie keeps one camera for all its frames, that of the
run's last frame. Errors a user can cause
(missing run folder, frame out of range, unknown backend or layer, unwritable
output, missing POV-Ray) end with one sentence on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

from sim.errors import OneLineParser, UserError, run_command

from .backends import BACKENDS as BACKEND_NAMES  # light: no OpenGL, no POV-Ray
from .build import BACKGROUNDS, LOOKS
from .camera import VIEWS
from .scenegraph import LAYERS

QUALITY_NAMES = ("draft", "final")


_Parser = OneLineParser


def _size(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a whole number of pixels") from None
    if not 8 <= v <= 16384:
        raise argparse.ArgumentTypeError(f"{v} pixels is out of range (8 to 16384)")
    return v


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"{text} must be positive")
    return v


def frame_arg(text: str) -> str | int:
    """A ``--frame`` value: ``last`` or a frame number (negative counts from the end)."""
    if text == "last":
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"frame '{text}' is not a number or 'last'") from None


def _scene_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("run_dir", metavar="RUN_DIR", help="run folder (frame_NNNNN.npz files)")
    p.add_argument("--layers", nargs="*", choices=LAYERS, default=None,
                   metavar="LAYER", help=f"layers to draw, from {', '.join(LAYERS)} "
                   "(default: the look's, structure surface whitewater mist, or for --look paper and glassy "
                   "structure slab beads mist; none: background only)")
    p.add_argument("--mist", type=Path, metavar="MIST.npz",
                   help="mist cloud file (default: RUN_DIR/mist.npz when it exists)")
    p.add_argument("--mist-fallback", action="store_true",
                   help="without a mist file, draw the Gaussian fallback clouds (default: no mist)")
    p.add_argument("--look", choices=LOOKS, default="default",
                   help="default: the water's surface reconstructed in 3D (splashsurf), varying "
                   "across the span; paper: the paper's look, the outline extruded and beads on every "
                   "surface particle; glassy: the smoothed outline extruded, beads where it is broken "
                   "(mistviz.build.look)")


def _view_args(p: argparse.ArgumentParser) -> None:
    """What only a picture has: the camera and the background (export writes the scene
    itself, so it takes none of these)."""
    p.add_argument("--view", choices=VIEWS, default=None,
                   help="named camera: jet (default: crest to landing), all, pool (the plunge pool; all without one)")
    p.add_argument("--camera", type=Path, metavar="CAMERA.toml",
                   help="camera from a TOML file: position, focal_point, view_up, view_angle")
    p.add_argument("--background", choices=BACKGROUNDS, default="daylight",
                   help="daylight (sky and grass) or checker (checkered ground and backdrop)")


def _image_args(p: argparse.ArgumentParser) -> None:
    from .backends.common import DEFAULT_HEIGHT, DEFAULT_WIDTH

    p.add_argument("--backend", choices=BACKEND_NAMES, default="raster")
    p.add_argument("--width", type=_size, default=DEFAULT_WIDTH)
    p.add_argument("--height", type=_size, default=DEFAULT_HEIGHT)
    p.add_argument("--quality", choices=QUALITY_NAMES, default="draft")
    p.add_argument("--timeout", type=_positive, metavar="S",
                   help="POV-Ray: give up after S seconds a frame")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="falling-water", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)

    r = sub.add_parser("render", help="render one frame of a run folder")
    _scene_args(r)
    _view_args(r)
    r.add_argument("--frame", type=frame_arg, default="last", help="frame number or 'last'")
    r.add_argument("--out", type=Path, required=True, metavar="IMAGE.png")
    _image_args(r)

    a = sub.add_parser("animate", help="render every frame of a run folder into a movie")
    _scene_args(a)
    _view_args(a)
    a.add_argument("--out", type=Path, required=True, metavar="MOVIE.mp4")
    a.add_argument("--every", type=int, default=1, metavar="K", help="use every K-th frame")
    a.add_argument("--fps", type=_positive, default=25.0)
    a.add_argument("--workers", type=int, metavar="N",
                   help="render the frames on a Dask LocalCluster of N processes (needs the extra "
                        "falling-water[distributed])")
    a.add_argument("--scheduler", metavar="ADDRESS",
                   help="render the frames on the Dask cluster at ADDRESS (tcp://host:8786)")
    _image_args(a)

    e = sub.add_parser("export", help="write every frame's meshes (PLY, VTP), mist volume (VTI) and "
                                      "mist points, with one ParaView series (.pvd) per layer")
    _scene_args(e)
    e.add_argument("--out", type=Path, required=True, metavar="FOLDER")
    e.add_argument("--frame", type=frame_arg, action="append", metavar="N",
                   help="export only this frame (repeatable; 'last' for the last); default: every frame")
    e.add_argument("--quiet", action="store_true", help="no progress bar")

    s = sub.add_parser("show", help="interactive raster preview of one frame")
    _scene_args(s)
    _view_args(s)
    s.add_argument("--frame", type=frame_arg, default="last")
    return ap


def _check_run_dir(run_dir: str) -> Path:
    from sim.io import RunFolder

    path = Path(run_dir)
    RunFolder(path, missing=f"run the simulation first (falling-water run CASE --out {path})").require_frames()
    return path


def _scene_kw(args) -> dict:
    from .build import look, look_config

    kw = {**look(args.look), "layers": look_config(args.look).layers}
    if args.layers is not None:
        kw["layers"] = tuple(args.layers)
    if args.mist_fallback:
        kw["mist_fallback"] = True
    if args.mist is not None:
        if not args.mist.is_file():
            raise UserError(f"Mist file '{args.mist}' does not exist; write it with "
                            f"'falling-water mist --out DIR' or leave out --mist.")
        kw["mist"] = args.mist
    if hasattr(args, "view"):  # render, animate, show: a picture
        kw["background"] = args.background
        kw.update(_camera_kw(args))
    return kw


def _options(args, mod) -> dict:
    """The backend options of the command line that the backend ``mod`` takes."""
    from .backends import backend_options

    return backend_options(mod, timeout_s=args.timeout, progress=not args.quiet)


def _camera_kw(args) -> dict:
    """The camera options: a camera file, or the named view at the image's aspect ratio
    (a movie takes the view's camera of its last frame for every frame: cmd_animate)."""
    from .camera import load_camera

    if args.camera is not None:
        if args.view is not None:
            raise UserError("Give either --view or --camera, not both.")
        return {"camera": load_camera(args.camera)}
    view = args.view or "jet"
    width, height = getattr(args, "width", None), getattr(args, "height", None)
    out = {"view": view}
    if width and height:
        out["aspect"] = width / height
    return out


def cmd_render(args) -> int:
    from .backends import kept_scene_folder, render, require
    from .backends.common import RenderSettings, check_output
    from .build import scene_for_run

    t0 = time.perf_counter()
    run_dir = _check_run_dir(args.run_dir)
    out = check_output(args.out)
    settings = RenderSettings(args.width, args.height, args.quality)
    mod = require(args.backend)  # fail before the scene is built
    scene = scene_for_run(run_dir, frame=args.frame, **_scene_kw(args))
    t1 = time.perf_counter()
    render(scene, out, args.backend, **settings.kw(), **_options(args, mod))
    t2 = time.perf_counter()
    folder = kept_scene_folder(mod, out)
    extra = f", scene folder {folder}/" if folder is not None else ""
    drawn = scene.layer_summary()
    print(f"wrote {out} ({args.width}x{args.height}, {args.backend} {args.quality}, t = "
          f"{scene.t:.4g} s, layers: {drawn}{extra}) in {t2 - t0:.1f} s "
          f"(scene {t1 - t0:.1f} s, render {t2 - t1:.1f} s)")
    return 0


def cmd_animate(args) -> int:
    """A movie on one camera (``mistviz.animate``): the frames go to ``MOVIE_frames/``
    and those already there are kept, so a stopped movie resumes."""
    from sim.io import list_frames

    from .animate import animate
    from .backends import require
    from .backends.common import RenderSettings, check_output

    run_dir = _check_run_dir(args.run_dir)
    check_output(args.out, suffixes=(".mp4",))
    RenderSettings(args.width, args.height, args.quality)
    if args.every < 1:
        raise UserError(f"--every {args.every} must be at least 1.")
    if args.width % 2 or args.height % 2:
        raise UserError(f"A movie needs an even width and height, not {args.width}x{args.height}; "
                        f"change --width/--height.")
    mod = require(args.backend)
    kw = _scene_kw(args)
    kw.pop("aspect", None)          # the movie's own width / height
    frames = list(range(0, len(list_frames(run_dir)), args.every))
    opts = _options(args, mod)
    opts["progress"] = False  # one bar over the frames, not one for each
    from contextlib import nullcontext

    from sim import distributed

    on_dask = distributed.wanted(args.workers, args.scheduler)
    with (distributed.client(args.workers, args.scheduler, quiet=args.quiet) if on_dask
          else nullcontext()) as client:
        res = animate(run_dir, args.out, frames=frames, backend=args.backend, width=args.width,
                      height=args.height, quality=args.quality, fps=args.fps, options=opts,
                      progress=not args.quiet, client=client, reference=frames[-1] if frames else None,
                      **kw)
    print(f"wrote {res['out']} ({res['frames']} frames, {args.width}x{args.height}, {args.fps:g} fps, "
          f"{args.backend} {args.quality}; {res['rendered']} rendered, {res['kept']} kept in "
          f"{res['folder']}/) in {res['wall_s']:.1f} s")
    return 0


def cmd_export(args) -> int:
    from .export import export_run

    t0 = time.perf_counter()
    run_dir = _check_run_dir(args.run_dir)
    frames = None
    if args.frame:
        frames = [-1 if f == "last" else int(f) for f in args.frame]
    series = export_run(run_dir, args.out, frames, progress=not args.quiet, **_scene_kw(args))
    print(f"wrote {args.out}: {', '.join(sorted(series))} ({len(series)} ParaView series) in "
          f"{time.perf_counter() - t0:.1f} s")
    return 0


def cmd_show(args) -> int:
    from .backends import raster
    from .build import scene_for_run

    run_dir = _check_run_dir(args.run_dir)
    raster.show(scene_for_run(run_dir, frame=args.frame, **_scene_kw(args)))
    return 0


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    print(f"warning: {message}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    warnings.showwarning = _one_line_warning
    cmd = {"render": cmd_render, "animate": cmd_animate, "show": cmd_show, "export": cmd_export}[args.command]
    return run_command(cmd, args, interrupted="interrupted; no half-written image or movie is left.")
