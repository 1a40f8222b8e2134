"""The time loop: step control, output schedule, removal, checkpoints, divergence stop.

The loop owns scheduling: it shortens the step so that it lands exactly on
every output time ``k * output_dt``, writes a frame there (``sim.io``), then a
checkpoint, so that a run killed at any moment resumes (``--resume``) from its
last checkpoint and reproduces the uninterrupted run step for step. The two
files are written from a copy of the state on an output thread of the
lowest priority while the steps go on (:class:`_OutputThread`), one output
at a time and in order; the run returns, or stops, once they are whole.

Each step: ``dt = step_toward(scheme.stable_dt(state), t_next_output - t)``
(the stable step, the rest when it fits, half the rest when two steps do, so
that no step is shorter than half the stable one), one MPS step, a
finiteness check (a NaN or infinity stops the run with a
:class:`~sim.errors.DivergenceError` naming the step, the time and the
field, after writing the last good state to ``last_good.npz``), then fluid
particles outside the case's ``domain`` are removed and counted.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import io
from .config import load_toml, parse_sets, build_config
from .errors import DivergenceError, Interrupted, UserError
from .state import FLUID, ParticleState



def step_toward(h: float, remaining: float) -> float:
    """The next step toward a target ``remaining`` seconds away, ``h`` the stable step.

    ``remaining`` when it fits in one step, half of it when it fits in two, else
    ``h``: the target is reached exactly and no step is shorter than ``h / 2``
    (a sliver of a step would make the semi-implicit pressure step stiff).
    """
    if remaining <= h:
        return remaining
    if remaining <= 2.0 * h:
        return 0.5 * remaining
    return h
LAST_GOOD = "last_good.npz"


@dataclass
class RunSummary:
    """What a run did: where, how far, how long."""

    out: Path
    frames: int
    steps: int
    t: float
    wall_s: float
    n_particles: int
    removed: int
    log: list = field(default_factory=list)
    notes: str = ""
    #: the steps of this call each bound of ``MPSScheme.stable_dt`` set ("dt_max", "courant", "viscous",
    #: "depth"), and "output": the steps shortened to land on an output time (counted there, not under a bound)
    bounds: dict = field(default_factory=dict)

    def __str__(self) -> str:
        text = (f"wrote {self.frames} frames to {self.out} (t = {self.t:.4g} s, {self.steps} steps, "
                f"{self.n_particles} particles, {self.removed} removed) in {self.wall_s:.1f} s")
        if self.bounds:
            text += "; steps set by " + ", ".join(f"{k} {v}" for k, v in sorted(self.bounds.items()))
        return text + (f"\n{self.notes}" if self.notes else "")


def resolve_case_config(mod, config_file=None, sets=None, base: dict | None = None):
    """Resolve a case's configuration: defaults < preset < base < TOML < ``--set``.

    ``base`` holds values from an earlier run's ``run.toml`` (for ``--resume``).
    A ``preset`` name (set anywhere) selects ``mod.PRESETS[name]``.
    """
    name = mod.__name__.rsplit(".", 1)[-1]
    raw: dict[str, Any] = dict(base or {})
    from_file = load_toml(config_file)
    # a run's own run.toml repeats the run: its case must match, its info_* facts are derived
    if "case" in from_file and from_file.pop("case") != name:
        raise UserError(f"Configuration file '{config_file}' is for another case than '{name}'; "
                        f"run that case, or remove its 'case' line.")
    raw.update({k: v for k, v in from_file.items() if not k.startswith("info_")})
    raw.update(parse_sets(sets))
    presets = getattr(mod, "PRESETS", {})
    preset = raw.get("preset")
    if preset is None and "preset" in mod.Config.__dataclass_fields__:
        preset = mod.Config.__dataclass_fields__["preset"].default
    if preset is not None and presets:
        if preset not in presets:
            raise UserError(f"Unknown preset '{preset}'; choose one of {', '.join(presets)}.")
        raw = {**presets[preset], **raw}
    if hasattr(mod, "file_defaults"):      # a case's own file (the scene's geometry) under the explicit values
        raw = {**mod.file_defaults(raw), **raw}
    return build_config(mod.Config, raw, context=f"case '{name}'", listing=f"falling-water params {name}")


def check_size(cfg) -> None:
    """Refuse, before anything is built or written, a run that would write more
    frames or take more steps than its limits (``max_frames``, ``max_steps``);
    the particle count is checked while the case is built
    (:func:`sim.cases.base.particle_budget`)."""
    frames = cfg.t_end / cfg.output_dt
    if frames > cfg.max_frames:
        raise UserError(f"t_end / output_dt = {frames:.3g} frames is more than max_frames = "
                        f"{cfg.max_frames}; use a larger output_dt, or raise max_frames.")
    steps = cfg.t_end / cfg.dt_max
    if steps > cfg.max_steps:
        raise UserError(f"t_end / dt_max = {steps:.3g} steps at the least is more than max_steps = "
                        f"{cfg.max_steps}; use a larger dt_max, or raise max_steps.")


def _first_bad_field(state: ParticleState) -> str | None:
    for name in ("pos", "vel", "p"):
        if not np.isfinite(getattr(state, name)).all():
            return name
    return None


def _remove_outside(state: ParticleState, domain, sink=None) -> ParticleState:
    xmin, xmax, ymin, ymax = domain
    x, y = state.pos[:, 0], state.pos[:, 1]
    out = (state.kind == FLUID) & ((x < xmin) | (x > xmax) | (y < ymin) | (y > ymax))
    if sink is not None:
        out |= sink(state)
    k = int(np.count_nonzero(out))
    if k == 0:
        return state
    new = state.subset(~out)
    new.removed = state.removed + k
    return new




def run(case: str, cfg, *, out: str | Path, resume: bool = False, progress: bool = True,
        max_steps: int | None = None, callback: Callable[[ParticleState], None] | None = None,
        vtu: bool = True, before_start: Callable[[], None] | None = None) -> RunSummary:
    """Run case ``case`` with configuration ``cfg`` and write a run folder.

    Parameters
    ----------
    case : registered case name (``sim.cases.CASES``).
    cfg : the case's resolved ``Config``.
    out : the run folder; must be empty of frames unless ``resume``.
    resume : continue from ``out/checkpoint.npz``.
    progress : show a progress bar over simulated time.
    max_steps : stop after this many steps (for quick checks).
    callback : called with the state after each step (tests, custom output).
    vtu : also write VTU frames and series.pvd.
    before_start : called once the case is built and the run folder checked,
        before the first frame (the command line compiles the kernels there,
        so that a bad input is refused at once, not after a minute).

    A case module may define ``finalize(out, cfg, summary) -> str``, called
    once when the run reaches ``t_end`` (the falling-water case writes its
    ``breakup.json`` there); its text is added to the summary. The case's
    walls (``CaseSetup.walls``) are written once as ``walls.json``
    (:func:`sim.io.write_walls`); a resumed run keeps the file it finds.

    Raises
    ------
    DivergenceError : NaN/inf in the state; ``out/last_good.npz`` then holds
        the state before the failing step and the frames written are kept.
    """
    from .cases import get_case
    from .cases.base import particle_budget
    from .mps import MPSScheme

    mod = get_case(case)
    check_size(cfg)
    with particle_budget(cfg.max_particles):
        setup = mod.build(cfg)
    out = io.prepare_run_dir(out, resume=resume)
    with io.run_folder_lock(out):    # one run at a time writes a folder
        out = io.prepare_run_dir(out, resume=resume)   # again: another run may have ended in it meanwhile
        if before_start is not None:
            before_start()
        from .version import stamp

        params = {"case": case, **cfg.to_dict(), **{f"info_toolkit_{k}": v for k, v in stamp().items()},
                  **{f"info_{k}": v for k, v in setup.info.items()
                                                     if isinstance(v, (int, float, str, bool))}}
        chash = io.config_hash(cfg.to_dict())
        writer, resumed, log = io.open_run(out, params, case=case, config_hash=chash, resume=resume,
                                           t_end=cfg.t_end, vtu=vtu)
        resume = resumed is not None
        state = resumed if resume else setup.state
        if resume and setup.history is not None:
            setup.history(log)
        if setup.walls and not (resume and (out / io.WALLS_FILE).is_file()):
            io.write_walls(out / io.WALLS_FILE, setup.walls, outflow_y=setup.domain[2])

        scheme = MPSScheme(cfg, state)     # classifies the state: the first frame is complete

        wall0 = time.perf_counter()
        out_dt = cfg.output_dt
        t_end = cfg.t_end
        steps_here = 0
        ppe_iters = 0
        stats = {"neighbours": 0.0, "explicit": 0.0, "assemble": 0.0, "solve": 0.0}
        bounds: dict[str, int] = {}

        def log_row(dt_last: float) -> dict:
            row = {"dt": dt_last, "wall_s": round(time.perf_counter() - wall0, 4),
                   "ppe_iters": ppe_iters, "steps_since_output": steps_since}
            if setup.diagnostics is not None:
                row.update(setup.diagnostics(state))
            return row

        steps_since = 0
        frames = writer.index      # frames written or handed to the output thread
        output = _OutputThread()

        def write_output(dt_last: float) -> None:
            """The frame and the checkpoint of the state, written on the output thread from a copy."""
            nonlocal frames
            frames += 1
            output.submit(_write_frame_and_checkpoint, writer, state.copy(), log_row(dt_last),
                          out / io.CHECKPOINT_FILE, frames, case, chash)

        if not resume:
            write_output(0.0)
        t_next = frames * out_dt if resume else out_dt

        bar = None
        if progress:
            from tqdm import tqdm
            # counts in whole microseconds (shown in s): float increments would overshoot the total
            bar = tqdm(total=_us(t_end), initial=_us(state.t), unit="s", unit_scale=1e-6,
                       desc=f"{case}", mininterval=0.5 if sys.stderr.isatty() else 30.0,
                       bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} s [{elapsed}<{remaining}]")
        dt = 0.0
        before = None
        t_checkpoint = state.t
        stop = _StopRequest()
        try:
            stop.install()
            while state.t < t_end - 1e-12 * max(1.0, t_end):
                if stop.signum:
                    raise Interrupted(stop.signum, state.t, t_checkpoint)
                if max_steps is not None and steps_here >= max_steps:
                    break
                t_target = min(t_next, t_end)
                h = scheme.stable_dt(state)
                dt = step_toward(h, t_target - state.t)
                which = scheme.bound if dt == h else "output"
                bounds[which] = bounds.get(which, 0) + 1
                if not dt > 0 or not np.isfinite(dt):
                    raise DivergenceError(state.step, state.t, f"the time step became {dt!r}")
                before = state.copy(into=before)     # the arrays of the last step's copy, when they fit
                try:
                    info = scheme.step(state, dt, stable=h)
                except DivergenceError:
                    io.write_snapshot(out / LAST_GOOD, before)
                    raise
                if callback is not None:
                    callback(state)
                bad = _first_bad_field(state)
                if bad is not None:
                    io.write_snapshot(out / LAST_GOOD, before)
                    raise DivergenceError(state.step, state.t,
                                          f"the particle {bad} field holds NaN or infinite values "
                                          f"(last good state kept in {out / LAST_GOOD})")
                state = _remove_outside(state, setup.domain, setup.sink)
                if setup.step_hook is not None:
                    state = setup.step_hook(state, before.t)
                steps_here += 1
                steps_since += 1
                ppe_iters = int(info.get("ppe_iters", 0))
                for k in stats:
                    stats[k] += float(info.get(k, 0.0))
                if abs(state.t - t_target) <= 1e-9 * max(1.0, t_target):
                    state.t = t_target  # land exactly on the output time
                    write_output(dt)
                    t_checkpoint = state.t     # on disk before the run ends or stops (output.close)
                    scheme.forget_neighbours()   # a resumed run starts from here with no lists either
                    steps_since = 0
                    t_next = frames * out_dt
                if bar is not None:
                    bar.update(_us(min(state.t, t_end)) - bar.n)   # redrawn at most every mininterval
        finally:
            try:
                output.close()          # the last frame and checkpoint are whole before the run returns or stops
            finally:
                stop.uninstall()
                if bar is not None:
                    bar.close()
        wall = time.perf_counter() - wall0
        summary = RunSummary(out=out, frames=writer.index, steps=state.step, t=state.t, wall_s=wall,
                             n_particles=state.N, removed=state.removed, log=io.read_log(out), bounds=bounds)
        finalize = getattr(mod, "finalize", None)
        if finalize is not None and state.t >= t_end - 1e-12 * max(1.0, t_end):
            summary.notes = finalize(out, cfg, summary) or ""
        return summary


def _write_frame_and_checkpoint(writer: io.RunWriter, state: ParticleState, row: dict, checkpoint: Path,
                                next_frame: int, case: str, chash: str) -> None:
    """The next frame of ``writer`` and then the checkpoint that continues after it (in that order: a
    run killed between the two resumes from the checkpoint before and writes the frame again)."""
    writer.write(state, row)
    io.write_checkpoint(checkpoint, state, next_frame=next_frame, case=case, config_hash=chash)


def _lowest_priority() -> None:
    """Give the calling thread the lowest scheduling priority (Linux: a thread's nice value is its own).

    The output thread then takes a core only where the kernels leave it idle
    (the serial CG, the Python between the kernels): at the same priority
    it took half a core from a worker of the parallel kernels, which then
    waited for it.
    """
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 19)
    except (AttributeError, OSError):      # not Linux, or not allowed: the same priority as the loop
        pass


class _OutputThread:
    """One thread that writes the frames and checkpoints while the time loop goes on stepping.

    Compressing a frame takes about 20 ms at 11k particles (zlib releases
    the interpreter lock, and so do the numba kernels), about an eighth of
    the steps between two outputs of the dam break: on a thread of its own
    it runs beside the serial parts of the steps. One job at a time, in
    order: ``submit`` first waits for the job before it, and raises what
    that job raised (a full disk, say); ``close`` waits for the last one.
    """

    def __init__(self):
        self._pool = None
        self._job = None

    def submit(self, fn, *args) -> None:
        self.wait()
        if self._pool is None:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="sim-output",
                                            initializer=_lowest_priority)
        self._job = self._pool.submit(fn, *args)

    def wait(self) -> None:
        job, self._job = self._job, None
        if job is not None:
            job.result()

    def close(self) -> None:
        try:
            self.wait()
        finally:
            if self._pool is not None:
                self._pool.shutdown(wait=True)
                self._pool = None


class _StopRequest:
    """SIGINT and SIGTERM set a flag that the time loop reads between steps.

    A signal that arrives inside a numba kernel would otherwise raise
    ``KeyboardInterrupt`` in the middle of it; this way the run stops at the
    next step boundary with its files whole. A second signal while the first
    is pending stops at once (the default action). Installed only in the
    main thread (signal handlers can only be set there).
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.signum = 0
        self._old = {}

    def _handler(self, signum, frame):
        if self.signum:          # asked twice: stop now
            self.uninstall()
            signal.raise_signal(signum)
            return
        self.signum = signum

    def install(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in self.SIGNALS:
            self._old[sig] = signal.signal(sig, self._handler)

    def uninstall(self) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old = {}


def _us(t: float) -> int:
    """A time in whole microseconds (the progress bar's counter)."""
    return int(round(t * 1e6))
