"""``falling-water mist --out DIR [--config F.toml] [--set NAME=VALUE ...] [--from-run RUN]``.

Parameters come from, in order (later wins): the defaults of
:class:`~sim.mist.config.MistConfig`, the TOML file, the run's
``breakup.json`` (``U_s``, ``theta``, ``x_fws``; written from the run's own
isolations first where the run has frames but no such file, as a geometry
scene's run: :func:`ensure_breakup`) and particle diameter ``d``
(``run.toml``, else its first snapshot), then ``--set`` items.

With ``--from-run`` on a run with snapshots, the clouds come from the source
classes of the run's births (:mod:`sim.mist.sources`: ``n_sources`` classes
along the jet, each with the ``U_s``, ``theta``, ``x_fws`` of its own births,
and a pool splash class where the run has a plunge pool); the class of the
breakup point fills the single-cloud keys. With ``--set sources=nappe`` the
classes are those of the run's nappe model instead (``nappe.json``: equal
shares of the spray the nappe sheds, :func:`sim.mist.sources.sources_from_nappe`).
Without snapshots (or without ``--from-run``) there is one class, from the
parameters above.
Writes ``DIR/mist.npz`` (format in :mod:`sim.mist.io`).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from ..config import build_config, load_toml, parse_sets
from ..errors import UserError
from .config import MistConfig

BREAKUP_KEYS = ("U_s", "theta", "x_fws")


def read_breakup(run_dir: str | Path) -> dict[str, float]:
    """``U_s``, ``theta``, ``x_fws`` from ``RUN_DIR/breakup.json`` (:func:`sim.io.read_breakup_json`)."""
    from .. import io as sim_io

    data = sim_io.read_breakup_json(run_dir, numbers=BREAKUP_KEYS)
    return {k: data[k] for k in BREAKUP_KEYS}


def read_run_d(run_dir: str | Path) -> float | None:
    """The particle diameter ``d`` (m) of a run: ``run.toml``, else its first snapshot; None if neither."""
    run_dir = Path(run_dir)
    from .. import io as sim_io

    v = sim_io.read_run_toml(run_dir, missing_ok=True).get("d")
    if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0:
        return float(v)

    frames = sim_io.list_frames(run_dir)
    if frames:
        v = float(sim_io.read_snapshot(frames[0])["d"])
        if math.isfinite(v) and v > 0:
            return v
    return None


def ensure_breakup(run_dir: str | Path) -> bool:
    """Write ``RUN_DIR/breakup.json`` from the run's own isolations where it is missing
    (a run of a geometry scene, whose case writes none; :func:`sim.breakup.write_breakup`
    with ``method="auto"``, as ``falling-water breakup RUN_DIR`` does: the mean of the
    isolation events, else the intact sheet's mean tip); True when it was written. A run
    without frames, or whose jet has no isolation to place a breakup point by, keeps
    the reader's error."""
    from .. import io as sim_io

    run_dir = Path(run_dir)
    if (run_dir / sim_io.BREAKUP_FILE).is_file() or len(sim_io.list_frames(run_dir)) < 2:
        return False
    from .. import breakup

    try:
        breakup.write_breakup(run_dir, method="auto")
    except (UserError, ValueError):
        return False
    return True


def config_from_args(args) -> MistConfig:
    """Resolve the :class:`MistConfig` of a parsed ``mist`` command line."""
    raw = load_toml(getattr(args, "config", None))
    sets = parse_sets(getattr(args, "set", None))
    if getattr(args, "from_run", None):
        # the options are checked before the run folder gets its breakup.json: a refused command
        # leaves the folder as it was
        d = read_run_d(args.from_run)
        build_config(MistConfig, {**raw, **({"d": d} if d is not None else {}), **sets}, context="the mist model",
                     listing="falling-water params mist")
        if ensure_breakup(args.from_run) and not getattr(args, "quiet", False):
            print(f"wrote {Path(args.from_run) / 'breakup.json'} (the run's breakup point, from its isolations)")
        raw.update(read_breakup(args.from_run))
        d = read_run_d(args.from_run)
        if d is not None:
            raw["d"] = d
    raw.update(sets)
    return build_config(MistConfig, raw, context="the mist model", listing="falling-water params mist")


def sources_from_args(args, cfg: MistConfig):
    """``(SourceMap or None, main)`` of a parsed command line: the run's source classes with
    ``--from-run`` on a run with snapshots, and the index of the breakup point's class."""
    run = getattr(args, "from_run", None)
    if not run:
        return None, 0
    from .io import cloud_class
    from .sources import JET, Source, sources_from_run

    if cfg.sources == "nappe":
        from .. import io as sim_io
        from .sources import nappe_main, sources_from_nappe

        nap = sim_io.read_nappe_json(run)
        smap = sources_from_nappe(nap, n_sources=cfg.n_sources)
        return smap, nappe_main(smap, nap)
    fallback = Source(kind=JET, name="jet0", U_s=cfg.U_s, theta=cfg.theta, x_fws=cfg.x_fws)
    smap = sources_from_run(run, n_sources=cfg.n_sources, pool_band_d=cfg.pool_band, fallback=fallback)
    if smap is None:
        return None, 0
    from .. import io as sim_io

    bj = sim_io.read_breakup_json(run, numbers=BREAKUP_KEYS)
    src = _source_keys(smap)
    main = 0
    if all(isinstance(bj.get(k), (int, float)) for k in ("x", "y")):
        main = int(cloud_class(src, [[bj["x"], bj["y"]]])[0])
    return smap, main


def _source_keys(smap) -> dict:
    """The keys of :func:`sim.mist.io.cloud_class` of a :class:`~sim.mist.sources.SourceMap`."""
    import numpy as np

    s = smap.sources
    return {"source_kind": np.array([c.kind for c in s]), "source_lo": np.array([c.lo for c in s]),
            "source_x": np.array([c.x for c in s]), "jet_line": smap.jet_line,
            "pool_level": smap.pool_level, "pool_band": smap.pool_band, "apex_x": smap.apex_x}


def run_mist_cli(args) -> int:
    """Entry point of ``falling-water mist``; returns the exit code."""
    cfg = config_from_args(args)
    from ..io import atomic_path, output_folder

    out = output_folder(args.out, "mist's output folder")

    for stale in out.glob(".mist.*.tmp.npz"):   # left by a killed earlier write
        stale.unlink(missing_ok=True)
    try:                                   # writable? find out before the computation, not after
        with atomic_path(out / ".mist-probe", suffix=""):
            pass
        (out / ".mist-probe").unlink()
    except OSError as exc:
        raise UserError(f"Cannot write into '{out}' ({exc.strerror}); choose another --out.") from None
    from .io import write_mist
    from .model import run_mist

    quiet = bool(getattr(args, "quiet", False))
    t0 = time.perf_counter()
    sources, main = sources_from_args(args, cfg)
    clouds = run_mist(cfg, progress=not quiet, sources=sources, main=main)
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
        if clouds.n_sources > 1 or sources is not None:
            src = clouds.sources
            for c in range(clouds.n_sources):
                tag = " (breakup point)" if c == int(src["main"]) else ""
                head = f"  {src['source_name'][c]}: {int(src['source_n_births'][c])} births, "
                if str(src["source_kind"][c]) == "pool":
                    # a splash class: its source is the jet's impact speed, not a sheet's surface
                    print(head + f"impact speed U_i = {src['source_U_i'][c]:.3g} m/s at x = "
                          f"{src['source_x'][c]:.3g} m")
                    continue
                print(head + f"U_s = {src['source_U_s'][c]:.3g} m/s, theta = {src['source_theta'][c]:.1f} deg, "
                      f"x_fws = {src['source_x_fws'][c]:.3g} m, delta = {src['source_delta'][c]:.3g} m"
                      f"{tag}")
    return 0
