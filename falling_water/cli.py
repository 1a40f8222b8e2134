"""``falling-water COMMAND ...``: every command of the toolkit under one name.

=========  ==================================================================
command    what it does
=========  ==================================================================
run        run a case and write a run folder (``python -m sim run``)
params     list a case's parameters (``python -m sim params``)
preview    draw a geometry file's set-up, without running it (``python -m sim preview``)
mist       the SPS mist clouds of a run (``python -m sim mist``)
sweep      a grid of runs, serially or on Dask (``python -m sim sweep``)
sweep-plot a column of a sweep's summary against a parameter
breakup    the breakup point of a run again (``python -m sim.breakup``)
render     a still of a run (``python -m mistviz render``)
animate    a movie of a run (``python -m mistviz animate``)
show       an interactive window (``python -m mistviz show``)
export     meshes, mist volume and ParaView series (``python -m mistviz export``)
demo       the default scene from start to stills, into ``--out DIR``
warmup     compile the numba kernels once (about a minute), so that no
           later command waits on them
=========  ==================================================================

The names are the verbs a user of the pipeline says, in the order the
pipeline runs; the sub-commands take the same arguments as the commands in
brackets, whose ``--help`` they show.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

SIM = ("run", "params", "preview", "mist", "sweep", "sweep-plot")
VIZ = ("render", "animate", "show", "export")
COMMANDS = SIM + ("breakup",) + VIZ + ("demo", "warmup")


def _usage() -> str:
    return (f"usage: falling-water [--version] COMMAND ...\n\ncommands: {', '.join(COMMANDS)}\n"
            f"'falling-water COMMAND --help' shows a command's arguments.")


def warmup(argv) -> int:
    """Compile the solver's, the mist model's and the pictures' kernels."""
    from sim.errors import OneLineParser

    OneLineParser(prog="falling-water warmup", description=warmup.__doc__).parse_args(argv)
    import tempfile
    import warnings

    from sim.warmup import compile_kernels

    t0 = time.perf_counter()
    print("compiling the kernels of the solver, the mist model and the pictures (about a minute, once)",
          flush=True)
    compile_kernels()
    with tempfile.TemporaryDirectory(prefix="fw-warmup-") as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from sim.cases import get_case
        from sim.simulation import resolve_case_config, run

        from mistviz.build import scene_for_run

        cfg = resolve_case_config(get_case("dam_break"), sets=["d=0.03", "a=0.2", "t_end=0.002",
                                                               "output_dt=0.001"])
        run("dam_break", cfg, out=Path(tmp) / "r", progress=False, vtu=False)
        scene_for_run(Path(tmp) / "r")
        _warm_broken_water(Path(tmp) / "r")
    print(f"done in {time.perf_counter() - t0:.0f} s; later runs start at once")
    return 0


def console() -> int:
    """The ``falling-water`` console script: :func:`main` on ``sys.argv``, and a quick exit
    (:func:`sim.errors.process_exit_code`)."""
    from sim.errors import process_exit_code

    return process_exit_code(main())


def _warm_broken_water(run_dir) -> None:
    """Build the scene of a run's last frame with broken water added: a drop of four
    particles and three isolated ones above it, and mist clouds, so that the kernels of
    the fragments, the beads and the mist volume are compiled too."""
    import numpy as np

    from mistviz.build import build_scene
    from sim.io import list_frames, read_snapshot
    from sim.mist import MistConfig, run_mist, write_mist
    from sim.state import FLUID

    snap = read_snapshot(list_frames(run_dir)[-1])
    d = float(snap["d"])
    top = snap["pos"][snap["kind"] == FLUID].max(axis=0)
    extra = np.array([[0.0, 6.0], [1.0, 6.0], [0.0, 7.0], [1.0, 7.0], [-4.0, 12.0], [3.0, 14.0], [6.0, 11.0]])
    add = top + d * extra
    n = len(add)
    data = {"pos": np.vstack([snap["pos"], add]), "vel": np.vstack([snap["vel"], np.zeros((n, 2))]),
            "kind": np.r_[snap["kind"], np.full(n, FLUID)], "d": d, "t": float(snap["t"])}
    mist = write_mist(Path(run_dir) / "mist.npz",
                      run_mist(MistConfig(n_mist=20, t_end=0.002, n_ages=2, d=d), progress=False))
    build_scene(data, mist=mist)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__.split("\n\n")[0] + "\n\n" + _usage())
        return 0 if argv else 2
    if argv[0] == "--version":
        from sim.version import describe

        print(describe())
        return 0
    cmd, rest = argv[0], argv[1:]
    if cmd in SIM:
        from sim.cli import main as sim_main

        return sim_main([cmd, *rest])
    if cmd == "breakup":
        from sim.breakup import main as breakup_main

        return breakup_main(rest)
    if cmd in VIZ:
        from mistviz.cli import main as viz_main

        return viz_main([cmd, *rest])
    from sim.errors import run_command

    return run_command(_own_command, cmd, rest)


def _own_command(cmd: str, rest: list[str]) -> int:
    """``demo`` and ``warmup``, the commands of this package (the others have their own
    command lines, each of which ends in :func:`sim.errors.run_command` too)."""
    if cmd == "warmup":
        return warmup(rest)
    if cmd == "demo":
        from mistviz.demo import main as demo_main

        return demo_main(rest)
    from sim.errors import UserError

    raise UserError(f"Unknown command '{cmd}'; choose one of {', '.join(COMMANDS)}.")
