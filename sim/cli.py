"""Command line of the simulation side: ``falling-water COMMAND ...``.

Commands
--------
``run CASE --out DIR [--config FILE.toml] [--set NAME=VALUE ...] [--resume]``
    run a case and write a run folder (format in :mod:`sim.io`).
``run scene --geometry FILE.toml --out DIR``
    run a case described by a geometry file (:mod:`sim.cases.scene`).
``preview --geometry FILE.toml --out SETUP.png``
    draw a geometry file's walls, water, sources and sinks without running it.
``params CASE``
    list every parameter of a case with its default and unit.
``mist --out DIR [--config FILE.toml] [--set NAME=VALUE ...] [--from-run DIR]``
    run the sub-particle-scale mist model and write ``DIR/mist.npz``.

Errors a user can cause end with one sentence on stderr and exit code 2; a run
that diverges ends with the step, the time and the reason and exit code 3.
"""

from __future__ import annotations

import argparse
import sys
import time

from .errors import OneLineParser, UserError, run_command


def _run_epilog() -> str:
    """What ``run --help`` ends with: the cases, the falling-water case's presets, the
    shipped geometry files and where each case's parameters are listed."""
    from .cases.falling_water import PRESETS
    from .cases.scene import shipped_scenes

    presets = ", ".join(k for k in PRESETS if k != "custom")
    files = ", ".join(p.name for p in shipped_scenes())
    return ("cases:\n"
            "  falling_water  water over a WES overflow crest (Gotoh et al. 2003)\n"
            f"                 presets (--set preset=NAME): {presets}\n"
            "  dam_break      a collapsing water column (Martin and Moyce 1952)\n"
            "  hydrostatic    a tank at rest\n"
            "  scene          a geometry file (--geometry FILE.toml); shipped files, listed and\n"
            f"                 copied by 'falling-water examples': {files}\n\n"
            "'falling-water params CASE' lists a case's parameters, their defaults and units.")


def _parser() -> argparse.ArgumentParser:
    ap = OneLineParser(prog="falling-water", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="command", required=True)

    from .cases import CASES

    names = ", ".join(sorted(CASES))
    r = sub.add_parser("run", help="run a case", epilog=_run_epilog(),
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    r.add_argument("case", help=f"the case: {names}")
    r.add_argument("--out", required=True, help="run folder to write")
    r.add_argument("--config", help="TOML file of parameters")
    r.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override one parameter (repeatable)")
    r.add_argument("--geometry", metavar="FILE.toml",
                   help="the geometry file of the 'scene' case (the same as --set geometry=FILE)")
    r.add_argument("--resume", action="store_true",
                   help="continue the run in --out from its last checkpoint")
    r.add_argument("--quiet", action="store_true", help="no progress bar")

    v = sub.add_parser("preview", help="draw a geometry file's set-up to a PNG, without running it")
    v.add_argument("--geometry", required=True, metavar="FILE.toml", help="the geometry file")
    v.add_argument("--out", required=True, help="the image (PNG)")
    v.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override one parameter (repeatable)")

    p = sub.add_parser("params", help="list the parameters of a case (or of 'mist')")
    p.add_argument("case", help=f"the case ({names}) or mist")
    p.add_argument("--toml", action="store_true", help="print a commented TOML file of every parameter")

    m = sub.add_parser("mist", help="run the sub-particle-scale mist model")
    m.add_argument("--out", required=True, help="folder to write mist.npz into")
    m.add_argument("--config", help="TOML file of parameters")
    m.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    m.add_argument("--from-run", help="take U_s, theta and x_fws from a run's breakup.json")
    m.add_argument("--quiet", action="store_true", help="no progress bar")
    w = sub.add_parser("sweep", help="run a grid of parameters, one run folder a point (sim.sweep)")
    w.add_argument("case", help=f"the case: {names}")
    w.add_argument("--out", required=True, help="folder of the sweep (one folder a point, sweep.csv)")
    w.add_argument("--grid", action="append", default=[], metavar="NAME=V1,V2,...",
                   help="values of one parameter (repeatable: the points are their product)")
    w.add_argument("--grid-file", help="TOML file with a [grid] table of lists and a [set] table")
    w.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a parameter fixed for every point (repeatable)")
    w.add_argument("--mist", action="store_true", help="also the mist clouds of each point (sim mist --from-run)")
    w.add_argument("--workers", type=int, metavar="N", help="run the points on a Dask LocalCluster of N processes")
    w.add_argument("--scheduler", metavar="ADDRESS", help="run the points on the Dask cluster at ADDRESS")
    w.add_argument("--quiet", action="store_true", help="no progress bar")

    pl = sub.add_parser("sweep-plot", help="draw a column of sweep.csv against a parameter")
    pl.add_argument("csv", help="the sweep.csv")
    pl.add_argument("--x", required=True, help="the parameter on the horizontal axis")
    pl.add_argument("--y", required=True, help="the column on the vertical axis")
    pl.add_argument("--out", required=True, help="the image (PNG)")
    return ap


def _sweep(args) -> int:
    from contextlib import nullcontext

    from . import distributed, sweep
    from .config import parse_sets

    grid, sets = ({}, {}) if args.grid_file is None else sweep.load_grid_file(args.grid_file)
    grid.update(sweep.parse_grid(args.grid))
    sets.update(parse_sets(args.set))
    if not grid:
        raise UserError("A sweep needs at least one --grid NAME=V1,V2,... (or a --grid-file).")
    on_dask = distributed.wanted(args.workers, args.scheduler)
    t0 = time.perf_counter()
    with (distributed.client(args.workers, args.scheduler, quiet=args.quiet) if on_dask
          else nullcontext()) as client:
        path = sweep.sweep(args.case, args.out, grid, sets, client=client, mist=args.mist,
                           progress=not args.quiet)
    n = len(sweep.points(grid))
    print(f"wrote {path} ({n} points) in {time.perf_counter() - t0:.1f} s")
    return 0


def run_case_cli(args) -> int:
    """``falling-water run CASE --out DIR ...``"""
    from pathlib import Path

    from . import io
    from .cases import get_case
    from .errors import Interrupted
    from .simulation import resolve_case_config, run

    mod = get_case(args.case)
    if not str(args.out).strip():
        raise UserError("--out is empty; name the run folder, for example --out runs/fw.")
    out = Path(args.out)
    base = None
    if args.resume:
        if not (out / io.RUN_TOML).is_file():
            raise UserError(f"'{out}' holds no run to resume (no run.toml); start a new run without --resume.")
        prev = io.read_run_toml(out)
        if prev.get("case") != args.case:
            raise UserError(f"'{out}' holds a run of case '{prev.get('case')}', not '{args.case}'.")
        base = {k: v for k, v in prev.items() if k in mod.Config.names()}
    cfg = resolve_case_config(mod, args.config, args.set, base=base)
    if args.resume:
        old = resolve_case_config(mod, base=base).to_dict()
        for k, v in cfg.to_dict().items():
            if k not in io.RESUMABLE and old[k] != v:
                raise UserError(f"--resume continues the run as it was, so only {', '.join(io.RESUMABLE)} "
                                f"may change; '{k}' was {old[k]!r} in '{out}', not {v!r}: start a new "
                                f"run in another folder to change it.")
    def warm_up():
        from .warmup import MESSAGE, compile_kernels, kernels_cold

        if kernels_cold():      # compile first, on tiny problems, so the bar's time left is the run's
            print(MESSAGE, file=sys.stderr, flush=True)
            compile_kernels()

    try:
        summary = run(args.case, cfg, out=out, resume=args.resume, progress=not args.quiet, before_start=warm_up)
    except OSError as exc:
        what = exc.strerror or str(exc)
        raise UserError(f"Writing the run failed ({what}{': ' + str(exc.filename) if exc.filename else ''}); "
                        f"the frames before it are whole: free space or fix the folder, then continue "
                        f"with --resume.") from None
    except Interrupted as exc:
        print(f"stopped at t = {exc.t:.6g} s by signal {exc.signum}; continue from the last "
              f"checkpoint (t = {exc.t_resume:.6g} s) with: falling-water run {args.case} --out {out} --resume",
              file=sys.stderr)
        return 128 + exc.signum
    print(summary)
    return 0


def _dispatch(args) -> int:
    if args.command == "run":
        if args.geometry is not None:
            if args.case != "scene":
                raise UserError(f"--geometry is for the 'scene' case, not '{args.case}'; run "
                                f"`falling-water run scene --geometry FILE.toml --out DIR`.")
            args.set = [f"geometry={args.geometry}"] + list(args.set)
        return run_case_cli(args)
    if args.command == "preview":
        from .cases.scene import preview
        r = preview(args.geometry, args.out, args.set)
        print(f"wrote {r['out']}: {r['particles']} particles ({r['fluid']} water), "
              f"expected dt {r['dt']:.3g} s")
        return 0
    if args.command == "params":
        from .cases import params_text
        print(params_text(args.case, toml=args.toml), end="" if args.toml else "\n")
        return 0
    if args.command == "sweep":
        return _sweep(args)
    if args.command == "sweep-plot":
        from .sweep import plot
        print(f"wrote {plot(args.csv, args.x, args.y, args.out)}")
        return 0
    from .mist.cli import run_mist_cli
    return run_mist_cli(args)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    return run_command(_dispatch, args, interrupted="interrupted; the snapshots written so far are kept.",
                       diverged_suffix="; the snapshots written before it are kept.")
