"""The ``falling-water`` command: every command of the toolkit under one name.

``falling-water COMMAND --help`` shows a command's arguments; :data:`HELP`
is the one-line description of each, which ``falling-water --help`` prints.
The names are the verbs a user of the pipeline says, in the order the
pipeline runs; ``python -m sim`` and ``python -m mistviz`` are the same
commands under their packages' names.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

SIM = ("run", "params", "preview", "mist", "sweep", "sweep-plot")
VIZ = ("render", "animate", "show", "export")
COMMANDS = SIM + ("breakup", "nappe") + VIZ + ("demo", "examples", "warmup")

#: what each command does, in one line (``falling-water --help``)
HELP = {
    "run": "run a case (falling_water, dam_break, hydrostatic, scene) into a run folder",
    "params": "list a case's parameters with their defaults, units and ranges",
    "preview": "draw a geometry file's walls, water, sources and sinks, without running it",
    "mist": "compute the sub-particle-scale mist clouds of a run",
    "sweep": "run a grid of parameters, one run folder a point, serially or on Dask",
    "sweep-plot": "draw a column of a sweep's summary against a parameter",
    "breakup": "find the breakup point of a falling jet again (breakup.json)",
    "nappe": "the sub-particle nappe model of a run: spread, core, air, drops (nappe.json)",
    "render": "draw a still of a run frame (raster or POV-Ray)",
    "animate": "draw a movie of a run from one camera, resumable",
    "show": "open an interactive window on a run frame (needs a display)",
    "export": "write a frame's meshes, mist volume and a ParaView series",
    "demo": "run the default scene and draw its stills, into --out DIR",
    "examples": "list the shipped geometry files, or copy them with --copy DIR",
    "warmup": "compile the numba kernels once (about a minute)",
}


def _usage() -> str:
    width = max(map(len, COMMANDS))
    rows = "\n".join(f"  {c:<{width}}  {HELP[c]}" for c in COMMANDS)
    return (f"usage: falling-water [--version] COMMAND ...\n\n"
            f"Physically based pictures of falling water: an MPS simulation, its mist, its stills.\n\n"
            f"commands:\n{rows}\n\n'falling-water COMMAND --help' shows a command's arguments.")


def examples(argv) -> int:
    """List the geometry files that ship with the toolkit, or copy them into a folder."""
    from sim.errors import OneLineParser, UserError
    from sim.cases.scene import shipped_scenes

    ap = OneLineParser(prog="falling-water examples", description=examples.__doc__)
    ap.add_argument("--copy", metavar="DIR", help="copy every shipped geometry file into DIR (made if missing)")
    args = ap.parse_args(argv)
    scenes = shipped_scenes()
    if args.copy is None:
        width = max(len(p.name) for p in scenes)
        for p in scenes:
            print(f"{p.name:<{width}}  {_title(p)}")
        print(f"\n{len(scenes)} files in {scenes[0].parent}; 'falling-water examples --copy DIR' copies them;\n"
              f"run one with 'falling-water run scene --geometry DIR/NAME.toml --out RUN'.")
        return 0
    dest = Path(args.copy)
    if dest.is_symlink() or (dest.exists() and not dest.is_dir()):
        raise UserError(f"--copy {dest} is not a folder (or is a link); name a folder to copy the examples into.")
    clash = [p.name for p in scenes if (dest / p.name).exists() or (dest / p.name).is_symlink()]
    if clash:
        raise UserError(f"{dest} already holds {', '.join(clash)}; copy into an empty folder or remove them first.")
    from sim.io import write_text_atomic

    dest.mkdir(parents=True, exist_ok=True)
    for p in scenes:
        write_text_atomic(dest / p.name, p.read_text(encoding="utf-8"))
    print(f"copied {len(scenes)} geometry files into {dest}")
    return 0


def _title(path: Path) -> str:
    """The ``title`` of a geometry file, or ''."""
    import tomllib

    return str(tomllib.loads(path.read_text(encoding="utf-8")).get("title", ""))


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
        print(_usage())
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
    if cmd == "nappe":
        from sim.nappe import main as nappe_main

        return nappe_main(rest)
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
    if cmd == "examples":
        return examples(rest)
    if cmd == "demo":
        from mistviz.demo import main as demo_main

        return demo_main(rest)
    from sim.errors import UserError

    raise UserError(f"Unknown command '{cmd}'; choose one of {', '.join(COMMANDS)}.")
