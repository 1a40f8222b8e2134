"""Parameter sweeps: one run folder per point of a grid, serially or on Dask.

``falling-water sweep CASE --out DIR --grid Tu=0,0.02,0.05 --grid q=0.03,0.05
[--grid-file GRID.toml] [--set NAME=VALUE ...] [--mist] [--workers N |
--scheduler ADDRESS]`` runs the Cartesian product of the grids (in the
order given), each point in ``DIR/<name>/`` named by its parameters
(``Tu=0.02,q=0.05``), and writes ``DIR/sweep.csv``, one row per point.

- A finished point (its end time reached, and for the falling-water case its
  ``breakup.json`` written) is skipped; an unfinished one resumes from its
  checkpoint; so a stopped sweep continues where it was. A point folder
  that holds a run of other settings (a sweep run again with another
  ``--set``) is refused before anything runs.
- ``--mist`` runs ``falling-water mist --from-run`` on each point after it,
  as a dependent task.
- The grid file is TOML: a ``[grid]`` table of lists (``Tu = [0, 0.02]``) and
  an optional ``[set]`` table of fixed parameters; ``--grid`` and ``--set``
  items add to it and win.

Columns of ``sweep.csv``: the grid parameters, ``folder`` (the point's
folder in the sweep's), ``wall_s`` (the
run's own wall time, summed over resumes), ``t``, ``n_fluid0`` (fluid at
the start), ``n_fluid`` and ``removed`` (at the end), ``mass_ok`` (the two
add up), and for the falling-water case ``q`` (the crest discharge over
the averaging window), ``breakup_x``, ``breakup_y``, ``breakup_method``,
``U_s``, ``theta``, ``x_fws``. ``falling-water sweep-plot DIR/sweep.csv --x
NAME --y COLUMN --out PLOT.png`` draws one column against one parameter
(one line per value of the other parameters).
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import re
import time
import tomllib
from pathlib import Path
from typing import Any

from .errors import UserError

POINT_FILE = "sweep_point.json"


def parse_grid(items) -> dict[str, list[str]]:
    """``["Tu=0,0.02", "q=0.05"]`` -> ``{"Tu": ["0", "0.02"], "q": ["0.05"]}``."""
    grid: dict[str, list[str]] = {}
    for item in items or ():
        if "=" not in item:
            raise UserError(f"'--grid {item}' is not NAME=V1,V2,...; write for example --grid Tu=0,0.02.")
        name, values = item.split("=", 1)
        vals = [v.strip() for v in values.split(",") if v.strip()]
        if not name.strip() or not vals:
            raise UserError(f"'--grid {item}' needs a name and at least one value.")
        grid[name.strip()] = vals
    return grid


def load_grid_file(path) -> tuple[dict[str, list[str]], dict[str, str]]:
    """The ``[grid]`` and ``[set]`` tables of a grid file (module docstring)."""
    p = Path(path)
    if not p.is_file():
        raise UserError(f"Grid file '{p}' does not exist; check the path given to --grid-file.")
    try:
        from .io import loads_toml

        data = loads_toml(p.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise UserError(f"Grid file '{p}' is not valid TOML ({exc}); fix it.") from None
    extra = sorted(set(data) - {"grid", "set"})
    if extra:
        raise UserError(f"Grid file '{p}' has '{extra[0]}'; it holds only a [grid] and a [set] table.")
    grid, sets = {}, {}
    for k, v in data.get("grid", {}).items():
        vals = v if isinstance(v, list) else [v]
        if not vals or any(isinstance(x, (dict, list)) for x in vals):
            raise UserError(f"Grid file '{p}': grid '{k}' must be a list of values.")
        grid[k] = [_text(x) for x in vals]
    for k, v in data.get("set", {}).items():
        if isinstance(v, (dict, list)):
            raise UserError(f"Grid file '{p}': set '{k}' must be one value.")
        sets[k] = _text(v)
    return grid, sets


def _text(v) -> str:
    return ("true" if v else "false") if isinstance(v, bool) else str(v)


#: the most points a sweep takes (each is a run folder): a larger product is refused before its list
#: is built
MAX_POINTS = 10_000


def points(grid: dict[str, list[str]]) -> list[dict[str, str]]:
    """The Cartesian product of the grid, the first parameter varying slowest (at most
    :data:`MAX_POINTS`, else a :class:`UserError`)."""
    names = list(grid)
    n = math.prod(len(grid[k]) for k in names)
    if n > MAX_POINTS:
        sizes = " x ".join(f"{len(grid[k])} {k}" for k in names)
        raise UserError(f"The grid makes {n:,} points ({sizes}), more than the {MAX_POINTS:,} a sweep takes; "
                        f"give fewer values, or split it into several sweeps.")
    return [dict(zip(names, combo)) for combo in itertools.product(*(grid[n] for n in names))]


def point_name(point: dict[str, str]) -> str:
    """The folder name of a point: ``Tu=0.02,q=0.05`` (characters other than
    letters, digits, ``._-+`` replaced by ``_``)."""
    return ",".join(f"{k}={re.sub(r'[^A-Za-z0-9._+-]', '_', v)}" for k, v in point.items()) or "base"


def _check_reuse(folder: Path, case: str, mod, cfg) -> None:
    """Refuse a point folder that holds a run of other settings: a sweep run again with another
    ``--set`` (or grid file) would report that run as its own point, finished or resumed. Every
    parameter of the run's ``run.toml`` must equal the point's (``t_end`` and the budgets too: a
    finished run is judged by its own end time)."""
    from .config import load_toml
    from .simulation import resolve_case_config

    toml = folder / "run.toml"
    if not toml.is_file():
        return
    prev = load_toml(toml)
    if prev.get("case") not in (None, case):
        raise UserError(f"The sweep's folder '{folder}' holds a run of case '{prev.get('case')}', not '{case}'; "
                        f"give the sweep another --out.")
    base = {k: v for k, v in prev.items() if k in mod.Config.names()}
    old = resolve_case_config(mod, base=base).to_dict()
    for k, v in cfg.to_dict().items():
        if old.get(k) != v:
            raise UserError(f"The sweep's folder '{folder}' holds a run with {k} = {old.get(k)!r}, where this "
                            f"sweep's point asks {v!r}; give the sweep another --out, or run it with the settings "
                            f"it had.")


def run_point(case: str, folder: str, point: dict[str, str], sets: dict[str, str]) -> dict[str, Any]:
    """Run (or resume, or skip when finished) one point; the task of one point.

    Returns its row of ``sweep.csv``.
    """
    from .cases import get_case
    from .simulation import resolve_case_config, run

    folder = Path(folder)
    point_file = folder / POINT_FILE
    prev = json.loads(point_file.read_text()) if point_file.is_file() else {"wall_s": 0.0}
    from .io import run_finished

    if not run_finished(folder):
        mod = get_case(case)
        cfg = resolve_case_config(mod, sets=[f"{k}={v}" for k, v in {**sets, **point}.items()])
        resume = (folder / "checkpoint.npz").is_file()
        t0 = time.perf_counter()
        run(case, cfg, out=folder, resume=resume, progress=False)
        prev["wall_s"] = float(prev["wall_s"]) + time.perf_counter() - t0
        from .io import write_text_atomic

        write_text_atomic(point_file, json.dumps(prev) + "\n")
    return summary_row(case, folder, point, float(prev["wall_s"]))


def mist_point(row: dict[str, Any], folder: str) -> dict[str, Any]:
    """``falling-water mist --from-run`` on a finished point (a dependent task)."""
    from types import SimpleNamespace

    from .mist.cli import run_mist_cli

    run_mist_cli(SimpleNamespace(out=folder, from_run=folder, config=None, set=[], quiet=True))
    return {**row, "mist": f"{Path(folder).name}/mist.npz"}


def summary_row(case: str, folder: Path, point: dict[str, str], wall_s: float) -> dict[str, Any]:
    """One row of ``sweep.csv`` (module docstring)."""
    from . import io

    log = io.read_log(folder)
    row: dict[str, Any] = {**point, "folder": folder.name, "wall_s": round(wall_s, 3), "t": log[-1]["t"],
                           "n_fluid0": log[0]["n_fluid"], "n_fluid": log[-1]["n_fluid"],
                           "removed": log[-1]["removed"]}
    row["mass_ok"] = row["n_fluid"] + row["removed"] == row["n_fluid0"]
    bj = folder / io.BREAKUP_FILE
    if case == "falling_water" and bj.is_file():
        from .cases.falling_water import crest_discharge

        b = io.read_breakup_json(bj)
        row["q"] = crest_discharge(folder, tuple(b["t_window"]))["q"]
        row.update({"breakup_x": b["x"], "breakup_y": b["y"], "breakup_method": b.get("method", ""),
                    "U_s": b["U_s"], "theta": b["theta"], "x_fws": b["x_fws"]})
    return row


def sweep(case: str, out, grid: dict[str, list[str]], sets: dict[str, str] | None = None, *,
          client=None, mist: bool = False, progress: bool = True) -> Path:
    """Run every point of ``grid`` under ``out`` and write ``out/sweep.csv``; returns its path.

    With a Dask ``client`` each point is a task (and its mist a task that
    depends on it); rows come back in grid order whatever order they finish in.
    """
    from .cases import get_case
    from .io import atomic_path
    from .simulation import resolve_case_config

    sets = dict(sets or {})
    mod = get_case(case)
    pts = points(grid)
    cfgs = [resolve_case_config(mod, sets=[f"{k}={v}" for k, v in {**sets, **p}.items()])
            for p in pts]                # check every point before running any
    for p, cfg in zip(pts, cfgs):        # and that a point's folder holds this point's run, if any
        _check_reuse(Path(out) / point_name(p), case, mod, cfg)
    from .io import output_folder

    out = output_folder(out, "sweep folder")
    folders = [str(out / point_name(p)) for p in pts]
    from tqdm import tqdm

    with tqdm(total=len(pts), desc="points", unit="point", disable=not progress) as bar:
        if client is None:
            rows = []
            for p, f in zip(pts, folders):
                row = run_point(case, f, p, sets)
                rows.append(mist_point(row, f) if mist else row)
                bar.update(1)
        else:
            from dask.distributed import as_completed

            futs = [client.submit(run_point, case, f, p, sets, pure=False, key=f"point-{point_name(p)}")
                    for p, f in zip(pts, folders)]
            if mist:
                futs = [client.submit(mist_point, fu, f, pure=False, key=f"mist-{point_name(p)}")
                        for fu, p, f in zip(futs, pts, folders)]
            for _ in as_completed(futs):
                bar.update(1)
            rows = [fu.result() for fu in futs]
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    path = out / "sweep.csv"
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=cols)
            w.writeheader()
            w.writerows(rows)
    return path


def plot(csv_path, x: str, y: str, out) -> Path:
    """Draw column ``y`` against parameter ``x`` of a ``sweep.csv``, one line per value
    of the other parameters; returns the image path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    csv_path = Path(csv_path)
    if not csv_path.is_file():
        raise UserError(f"'{csv_path}' does not exist; run the sweep first.")
    with open(csv_path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows or x not in rows[0] or y not in rows[0]:
        cols = ", ".join(rows[0]) if rows else "none"
        raise UserError(f"'{csv_path}' has no column '{x if not rows or x not in rows[0] else y}'; "
                        f"its columns are {cols}.")
    fixed = [k for k in rows[0] if k not in (x, y, "folder") and k in _param_columns(rows)]
    groups: dict[tuple, list] = {}
    for r in rows:
        groups.setdefault(tuple((k, r[k]) for k in fixed), []).append(r)
    fig, ax = plt.subplots(figsize=(6, 4))
    for key, rs in groups.items():
        try:
            xs = [float(r[x]) for r in rs]
            ys = [float(r[y]) for r in rs]
        except ValueError:
            raise UserError(f"Column '{x}' or '{y}' of '{csv_path}' is not numeric; choose numeric columns.") from None
        order = sorted(range(len(xs)), key=xs.__getitem__)
        ax.plot([xs[i] for i in order], [ys[i] for i in order], "o-",
                label=", ".join(f"{k}={v}" for k, v in key) or None)
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    if fixed:
        ax.legend(fontsize=8)
    fig.tight_layout()
    out = Path(out)
    from .io import atomic_path

    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=120, format=out.suffix.lstrip(".") or "png")
    plt.close(fig)
    return out


def _param_columns(rows) -> list[str]:
    """The grid parameters: the columns before ``folder``."""
    cols = list(rows[0])
    return cols[:cols.index("folder")] if "folder" in cols else []
