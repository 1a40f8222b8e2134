"""The command line the gallery scripts share: standard options, the run folder, the output folder.

Every gallery script reads the same few things from its command line (a run
folder, a frame, ``--quick`` for the tiny size of the test suite and the
documentation build, ``--out``) and answers bad input the same way: one
sentence on standard error and exit status 2, never a traceback. They take
all of it from here, and add their own options to the parser :func:`parser`
gives them::

    ap = common.parser(__doc__, run_dir=RUN_DIR, frame="last", quick="tiny images", out=common.OUT)
    ap.add_argument("--backend", choices=("raster", "povray"), default="raster")
    return common.run(ap, argv, body)      # body(args) -> exit status; a UserError -> 2

The run folder is found (:func:`run_folder`), or refused in a sentence that
names the command making it, or made by the script where it knows how; the
output folder is made by :func:`sim.io.output_folder` (a real folder, never
a link).

The leading underscore keeps this module out of the gallery (``docs/conf.py``'s
``ignore_pattern``). A script finds it by putting its own folder on
``sys.path``; importing it puts the repository root there too, so that a
script runs from a clone without an installed package. Its paths come from
this file, not the script's ``__file__``, which sphinx-gallery does not set
when it runs a script for the documentation.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

#: the gallery's default output folder (the documentation build collects the images written here)
OUT = ROOT / "gallery" / "out"
#: the default run folder of the falling-water stills and the command that makes it
FALLING_WATER_RUN = ROOT / "runs" / "falling_water_quick"
MAKE_FALLING_WATER_RUN = "falling-water run falling_water --out runs/falling_water_quick"
#: ``--quick`` without a run folder: the coarse scenes of the test suite, a second or ten each, run
#: into ``OUT/quick_runs/CASE`` (:func:`quick_run`) so that a fresh clone's documentation build
#: draws every still
QUICK_RUNS = {
    "falling_water": ["preset=quick", "d=0.02", "tank_length=0.3", "tank_depth=0.3", "fall_height=0.55",
                      "level0=1.2", "dt_max=1e-3", "t_end=1.0", "output_dt=0.05", "breakup_t0=0.6"],
    "dam_break": ["d=0.02", "a=0.2", "t_end=0.4", "output_dt=0.05"],
}
_ABSENT = object()


def frame_number(text: str) -> str | int:
    """A ``--frame`` value: ``last`` or a frame number (negative counts from the end), as the
    toolkit's own commands take it."""
    from mistviz.cli import frame_arg

    return frame_arg(text)


def parser(doc: str | None, *, run_dir: Path | str | None = None, run_required: bool = False,
           frame: str | int | None = None, quick: str | None = None, out: Path | str | None | object = _ABSENT,
           out_help: str = "output folder") -> argparse.ArgumentParser:
    """The parser of a gallery script with the standard options it asks for.

    ``run_dir``: the positional run folder and its default (``run_required``: no default);
    ``frame``: ``--frame`` and its default (an int default takes frame numbers only, a
    ``"last"`` default ``last`` or a number); ``quick``: ``--quick`` and its help;
    ``out``: ``--out`` and its default (``None``: no default, the script picks), with the
    help ``out_help``. An option whose parameter is not given is left out. Values that
    are paths come as :class:`~pathlib.Path`. The description is the first line of ``doc`` (the title).
    """
    ap = argparse.ArgumentParser(description=(doc or "").split("\n")[0])
    if run_required:
        ap.add_argument("run_dir", type=Path, help="run folder")
    elif run_dir is not None:
        ap.add_argument("run_dir", nargs="?", type=Path, default=Path(run_dir),
                        help=f"run folder (default {run_dir})")
    if frame is not None:
        ap.add_argument("--frame", type=int if isinstance(frame, int) else frame_number, default=frame,
                        help="frame number (default: the last)" if frame in ("last", -1) else
                        f"frame number (default {frame})")
    if quick is not None:
        ap.add_argument("--quick", action="store_true", help=quick)
    if out is not _ABSENT:
        ap.add_argument("--out", type=Path, default=None if out is None else Path(out), help=out_help)
    return ap


def run(ap: argparse.ArgumentParser, argv: list[str] | None, body: Callable[[argparse.Namespace], int]) -> int:
    """Parse ``argv`` with ``ap`` and return ``body(args)``; a :class:`sim.errors.UserError`
    raised on the way is its one sentence on standard error and status 2."""
    from sim.errors import UserError

    try:
        args = ap.parse_args(argv)
    except SystemExit as exc:           # argparse's usage error (or --help)
        if exc.code and in_docs_build():
            raise RuntimeError(f"the command line {argv or sys.argv[1:]} was refused (status {exc.code})") from None
        raise
    try:
        return body(args)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def quick_run(case: str) -> Path:
    """The coarse run of ``case`` (:data:`QUICK_RUNS`) under ``OUT/quick_runs``, run first where
    it is missing or unfinished (its mist too, for a falling jet)."""
    from sim.cases import get_case
    from sim.io import output_folder, remove_run_folder, run_finished
    from sim.simulation import resolve_case_config, run

    folder = output_folder(OUT / "quick_runs", "quick runs folder") / case
    if not run_finished(folder):
        if folder.exists():
            remove_run_folder(folder)
        run(case, resolve_case_config(get_case(case), None, QUICK_RUNS[case]), out=folder, progress=False,
            vtu=False)
        if case == "falling_water":
            from sim.cli import main as sim_main

            if sim_main(["mist", "--out", str(folder), "--from-run", str(folder), "--set", "n_mist=40"]):
                raise RuntimeError(f"the mist of the quick run in {folder} failed (its message is above)")
    return folder


def run_folder(path: Path | str, *, make: str | None = None, otherwise: str | None = None,
               maker: Callable[[Path], Path] | None = None, quick_case: str | None = None) -> Path:
    """The run folder ``path`` when it holds frames.

    Otherwise the run is made with ``maker(path)`` where the script gives one (it returns the
    folder), or, with ``quick_case`` (a script run with ``--quick``), the coarse run of that case
    is taken (:func:`quick_run`), or the folder is refused in one sentence
    (:class:`sim.errors.UserError`) that names the command ``make`` that makes it, or says
    ``otherwise`` what to give instead.
    """
    from sim.errors import UserError
    from sim.io import list_frames

    path = Path(path)
    if path.is_dir() and list_frames(path):
        return path
    if maker is not None:
        return maker(path)
    if quick_case is not None:
        return quick_run(quick_case)
    remedy = f"make it with: {make}" if make else (otherwise or "give a run folder")
    raise UserError(f"Run folder '{path}' is missing or empty; {remedy}")


def out_folder(path: Path | str, what: str = "output folder") -> Path:
    """The output folder ``path``, made if missing (:func:`sim.io.output_folder`): a real folder,
    never a link, so that a link planted there does not carry the script's writes elsewhere."""
    from sim.io import output_folder

    return output_folder(path, what)


def in_docs_build() -> bool:
    """True while sphinx-gallery runs a script inside the documentation build: its ``__main__``
    is a module of sphinx-gallery's own, without a file."""
    main = sys.modules.get("__main__")
    return "sphinx_gallery" in sys.modules and main is not None and not hasattr(main, "__file__")


def exit_with(status: int) -> None:
    """End a script run from the command line with ``status``.

    A zero status just returns. Inside the documentation build a :class:`SystemExit` would end
    the whole build, so there a failed script raises :class:`RuntimeError` instead, which
    sphinx-gallery reports as that example's error before it goes on to the next one.
    """
    if status and in_docs_build():
        raise RuntimeError(f"the script ended with status {status} (its message is above)")
    if status:
        raise SystemExit(status)
