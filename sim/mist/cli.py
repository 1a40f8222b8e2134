"""``python -m sim mist --out DIR [--config F.toml] [--set NAME=VALUE ...] [--from-run RUN]``.

Parameters come from, in order (later wins): the defaults of
:class:`~sim.mist.config.MistConfig`, the TOML file, the run's
``breakup.json`` (``U_s``, ``theta``, ``x_fws``), then ``--set`` items.
Writes ``DIR/mist.npz`` (format in :mod:`sim.mist.io`).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

from ..config import build_config, load_toml, parse_sets
from ..errors import UserError
from .config import MistConfig

BREAKUP_KEYS = ("U_s", "theta", "x_fws")


def read_breakup(run_dir: str | Path) -> dict[str, float]:
    """``U_s``, ``theta``, ``x_fws`` from ``RUN_DIR/breakup.json``."""
    run_dir = Path(run_dir)
    path = run_dir / "breakup.json"
    if not path.is_file():
        raise UserError(f"'{path}' does not exist; run the falling_water case first "
                        f"(python -m sim run falling_water --out {run_dir}).")
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise UserError(f"'{path}' is not valid JSON ({exc}); run the falling_water case again.") from None
    if not isinstance(data, dict):
        raise UserError(f"'{path}' is not a JSON object; run the falling_water case again.")
    missing = [k for k in BREAKUP_KEYS if k not in data]
    if missing:
        raise UserError(f"'{path}' lacks {', '.join(missing)}; run the falling_water case again.")
    out = {}
    for k in BREAKUP_KEYS:
        v = data[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise UserError(f"'{path}' has {k} = {v!r}, not a finite number; "
                            f"run the falling_water case again or give --set {k}=VALUE.")
        out[k] = float(v)
    return out


def config_from_args(args) -> MistConfig:
    """Resolve the :class:`MistConfig` of a parsed ``mist`` command line."""
    raw = load_toml(getattr(args, "config", None))
    if getattr(args, "from_run", None):
        raw.update(read_breakup(args.from_run))
    raw.update(parse_sets(getattr(args, "set", None)))
    return build_config(MistConfig, raw, context="the mist model")


def run_mist_cli(args) -> int:
    """Entry point of ``python -m sim mist``; returns the exit code."""
    cfg = config_from_args(args)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"'{out}' exists and is not a folder; give --out a folder.")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"Cannot create the folder '{out}' ({exc.strerror}); choose another --out.") from None
    from .io import write_mist
    from .model import run_mist

    quiet = bool(getattr(args, "quiet", False))
    t0 = time.perf_counter()
    clouds = run_mist(cfg, progress=not quiet)
    try:
        path = write_mist(out / "mist.npz", clouds)
    except OSError as exc:
        raise UserError(f"Cannot write '{out / 'mist.npz'}' ({exc.strerror}); choose another --out.") from None
    wall = time.perf_counter() - t0
    if not quiet:
        info = clouds.info
        rate = info["particle_steps"] / max(info["wall_s"], 1e-12)
        print(f"wrote {path}: {len(clouds.ages)} ages to {cfg.t_end:g} s, "
              f"{cfg.n_mist} mist particles per side, turbulence '{cfg.turbulence}', "
              f"delta = {clouds.delta:.4g} m, u* = {clouds.u_star:.4g} m/s ({info['regime']}), "
              f"weight {clouds.weight:.4g}; {wall:.2f} s wall ({rate:.3g} particle-steps/s)")
    return 0
