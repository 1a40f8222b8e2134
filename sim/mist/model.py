"""The sub-particle-scale (SPS) mist model: Lagrangian droplets in the air layer.

Gotoh, Hashimoto, Ikari and Sakai (2003), eqs. (7)-(15), as stated below (with the
choices made where the paper is ambiguous).
Each isolated MPS particle is the centre of a cloud of ``n_mist`` mist
particles (droplets of diameter ``d_m``); the cloud at age ``t`` is computed
once per side of the jet and looked up by every isolated particle's age.

Frame
-----
The paper's frame moves with the jet surface: origin at the release point on
the surface at the breakup point, ``x`` along the jet (direction of ``U_s``),
``y`` normal to the surface into the air, ``z`` spanwise. The jet is taken as
moving uniformly at ``U_s`` (the paper's quasi-steady treatment), so the frame
is inertial. In it the mean air velocity is ``U(y) - U_s`` along ``x`` with
``U(y)`` the still-air-frame profile of :mod:`sim.mist.boundary_layer`: 0 at
the surface and ``-U_s`` at and beyond ``delta``. A droplet released with the
jet velocity therefore starts at rest here and is slowed (pushed to ``-x``)
by the still air once it leaves the layer. Every position and velocity the
model reports is in this frame (``x + U_s t`` is the position relative to the
fixed breakup point in the still air).

Gravity in this frame, with the jet at ``theta`` below the horizontal:
``(g sin(theta), -g cos(theta), 0)`` on the front side (pulls mist back onto
the jet) and ``(g sin(theta), +g cos(theta), 0)`` on the back side.

Release
-------
``n_mist`` droplets per side at ``(0, y0 d_m, 0)`` (default ``y0 = 0.5``: a
droplet resting on the surface), at rest in the jet frame (the jet
velocity), with air fluctuations drawn from their stationary distribution.
Every mist particle stands for ``weight = (d/d_m)^3 / n_mist`` droplets: the
paper's cube ratio, 15,625 per MPS particle for ``d = 5 mm``,
``d_m = 0.2 mm``, so 31.25 with 500 mist particles.

Air fluctuations (``turbulence``)
---------------------------------
The air velocity seen by a droplet is ``U(y) - U_s + sigma_i(y) xi_i`` with
the intensities (10)-(12) and a standardised fluctuation ``xi``:

``paper``  a fresh standard normal every step, eq. (13) (simple Monte Carlo).
           Its correlation time is the step itself (white noise of variance
           ``sigma^2`` per step), so the turbulent spreading scales as
           ``dt^(1/2)`` and vanishes as ``dt -> 0``: the cloud tends to that of
           ``none`` (the ``du/dt`` term stays bounded, since it integrates to
           ``beta`` times the change of the air velocity seen).
``ou``     (default) an Ornstein-Uhlenbeck process per component, updated
           exactly, ``xi <- a xi + sqrt(1 - a^2) eta``, ``a = exp(-dt/T_L)``,
           with the Lagrangian time ``T_L(y) = c_TL l(y) / u*`` (mixing
           length ``l = min(kappa y, lam delta)``, Escudier 1966, floored at
           ``nu_a/u*``; see :mod:`sim.mist.boundary_layer`). ``xi`` has unit
           variance at every step, so the fluctuations have exactly the
           variances (10)-(12), and the result converges as ``dt -> 0``.
           The normal component carries the well-mixed drift of the
           inhomogeneous Langevin model (Thomson 1987; the paper has none):
           ``xi_v`` relaxes to ``T_L d(sigma_v)/dy`` instead of 0
           (:func:`sim.kernels.mist.well_mixed_mean`), so that tracers spread
           through the layer stay uniformly mixed where ``sigma(y)`` varies
           (without it they drain out of the air next to the jet, to 0.74 of
           uniform below ``0.2 delta`` within 0.1 s).
``none``   the mean air flow only.

Droplet motion and the integrator
---------------------------------
Eq. (14) with (15): ``(rho + C_M rho_a) du_p/dt = (3/4)(rho_a/d_m) C_D
|u - u_p| (u - u_p) + rho_a (1 + C_M) du/dt + (rho - rho_a) g``. The drag is a
rate ``k = 18 mu_a (1 + 0.15 Re^0.687) / (d_m^2 (rho + C_M rho_a))`` (Stokes at
Re -> 0, no division by Re). Each step holds ``k`` and the air velocity fixed
and integrates the resulting linear equation exactly (exponential
integrator): unconditionally stable and exact at the terminal-velocity fixed
point, so a 1 micrometre droplet (relaxation time 3 microseconds) is correct
with ``dt = 1 ms``. The air velocity of a step is the mean air flow at the
start of the step plus, for ``ou``, the intensities times the exact mean of
the OU process over the step, sampled jointly with its end value (so steps
longer than ``T_L`` do not hold one fluctuation for a whole step); for
``paper`` the fresh draw. The ``du/dt`` term is the material derivative of
the air velocity seen along the droplet's path, integrated over the step as
``beta (u(t + dt) - u(t))``, ``beta = rho_a (1 + C_M)/(rho + C_M rho_a)``.
Droplets reflect specularly at ``y = 0`` (no absorption by the water film):
the time of contact within the step is found on the exact drift, the normal
velocity is mirrored there and the droplet drifts on for the rest of the step,
so a bounce neither gains nor loses energy through the step. The scheme is
first order in ``dt`` (air velocity and drag rate held over a step); see
``benchmarks/bench_mist.py``.

The step is at most ``dt`` and is shortened so that the steps land exactly on
every output age.

References
----------
Gotoh H., Hashimoto Y., Ikari H., Sakai T. (2003), Postprocessor of particle
method for visual expression of falling water (in Japanese).
Wilson J. D., Flesch T. K. (1993), Flow boundaries in random-flight
dispersion models, J. Appl. Meteorol. 32, 1695-1707.
Thomson D. J. (1987), Criteria for the selection of stochastic models of
particle trajectories in turbulent flows, J. Fluid Mech. 180, 529-556.

Source classes
--------------
:func:`run_mist` runs the model once per source class of
:mod:`sim.mist.sources` (``sources=None``: one jet class with the
configuration's ``U_s``, ``theta``, ``x_fws``), each with its own random
streams (class ``c``: streams ``2c`` front, ``2c + 1`` back, so one class is
the single-source run). A ``pool`` class has no air layer (``U_s = 0``:
still air), the frame of the pool surface (``theta = 0``), droplets released
with the splash velocities of :func:`sim.mist.sources.splash_velocities`,
only a front side (``back`` repeats it), and droplets that touched the pool
are NaN from the next output age on (absorbed).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..config import to_toml
from .boundary_layer import BoundaryLayer, boundary_layer
from .config import MistConfig
from .io import MistClouds, source_arrays
from .sources import JET, POOL, Source, SourceMap, splash_velocities

_MODES = {"none": 0, "paper": 1, "ou": 2}
_STREAM = {"front": 0, "back": 1}


@dataclass
class CloudState:
    """Mutable state of one cloud during a run (all arrays (N, ...))."""

    pos: np.ndarray
    vel: np.ndarray
    xi: np.ndarray
    useen: np.ndarray
    rng: np.ndarray
    spare: np.ndarray
    hits: np.ndarray
    t: float = 0.0


def gravity(cfg: MistConfig, side: str) -> tuple[float, float]:
    """Gravity ``(g_x, g_y)`` in the jet frame of ``side`` (m/s^2)."""
    t = math.radians(cfg.theta)
    gy = -cfg.g * math.cos(t) if side == "front" else cfg.g * math.cos(t)
    return cfg.g * math.sin(t), gy


def layer_of(cfg: MistConfig) -> BoundaryLayer:
    """The air boundary layer for ``cfg``."""
    return boundary_layer(cfg.U_s, cfg.x_fws, cfg.nu_a, cfg.kappa, cfg.C_s, cfg.lam, cfg.c_TL)


def release(cfg: MistConfig, bl: BoundaryLayer, side: str, n: int | None = None,
            stream: int | None = None, vel0: np.ndarray | None = None) -> CloudState:
    """Release ``n`` droplets (default ``cfg.n_mist``) of ``side`` at the origin (module docstring),
    at rest in the jet frame or with the velocities ``vel0`` (n, 3)."""
    from ..kernels import mist as K

    n = cfg.n_mist if n is None else int(n)
    stream = _STREAM[side] if stream is None else int(stream)
    rng = K.seed_streams(cfg.seed, stream, n)
    pos = np.zeros((n, 3))
    pos[:, 1] = cfg.y0 * cfg.d_m
    xi = K.standard_normals(rng, n) if cfg.turbulence != "none" else np.zeros((n, 3))
    useen = np.empty((n, 3))
    K.init_air_seen(pos, xi, useen, bl.U_s, bl.u_star, bl.delta, bl.nu_a, bl.kappa, bl.C_s, bl.yp_c)
    vel = np.zeros((n, 3)) if vel0 is None else np.array(vel0, dtype=np.float64).reshape(n, 3)
    return CloudState(pos=pos, vel=vel, xi=xi, useen=useen, rng=rng,
                      spare=np.full(n, np.nan), hits=np.zeros(n, dtype=np.int64))


def n_steps_for(span: float, dt: float) -> int:
    """Number of equal steps of at most ``dt`` that cover ``span`` (0 for ``span <= 0``)."""
    if span <= 0.0:
        return 0
    return max(1, int(math.ceil(span / dt * (1.0 - 1e-12))))


def advance(cfg: MistConfig, bl: BoundaryLayer, side: str, cs: CloudState, t_to: float,
            dt: float | None = None) -> int:
    """Advance ``cs`` to time ``t_to`` in equal steps of at most ``dt``; return the step count."""
    from ..kernels import mist as K

    span = t_to - cs.t
    n_steps = n_steps_for(span, cfg.dt if dt is None else dt)
    if n_steps == 0:
        return 0
    h = span / n_steps
    gx, gy = gravity(cfg, side)
    K.advance_droplets(cs.pos, cs.vel, cs.xi, cs.useen, cs.rng, cs.spare, cs.hits, n_steps, h,
                       _MODES[cfg.turbulence], gx, gy, cfg.d_m, cfg.rho, cfg.rho_a, cfg.mu_a,
                       cfg.C_M, bl.U_s, bl.u_star, bl.delta, bl.kappa, bl.C_s, bl.yp_c, bl.lam,
                       bl.c_TL)
    cs.t = t_to
    return n_steps


def simulate_side(cfg: MistConfig, side: str, ages=None, bl: BoundaryLayer | None = None,
                  n: int | None = None, stream: int | None = None,
                  on_step: Callable[[int], None] | None = None, vel0: np.ndarray | None = None,
                  absorb: bool = False):
    """Positions and velocities ``(K, N, 3)`` of one side's cloud at ``ages`` (s).

    ``ages`` defaults to ``cfg.ages``; they must be >= 0 and increasing.
    ``vel0``: release velocities (default at rest). ``absorb``: a droplet
    that has touched ``y = 0`` is NaN from the next age on.
    Returns ``(pos, vel, hits, n_steps)``.
    """
    bl = layer_of(cfg) if bl is None else bl
    ages = cfg.ages if ages is None else np.asarray(ages, dtype=np.float64)
    cs = release(cfg, bl, side, n, stream, vel0)
    K_ = ages.shape[0]
    pos = np.empty((K_, cs.pos.shape[0], 3))
    vel = np.empty_like(pos)
    total = 0
    for k, age in enumerate(ages):
        steps = advance(cfg, bl, side, cs, float(age))
        total += steps
        pos[k] = cs.pos
        vel[k] = cs.vel
        if absorb:
            gone = cs.hits > 0
            pos[k, gone] = np.nan
            vel[k, gone] = np.nan
        if on_step is not None:
            on_step(steps)
    return pos, vel, cs.hits.copy(), total


def single_source(cfg: MistConfig) -> SourceMap:
    """One jet class with the configuration's ``U_s``, ``theta`` and ``x_fws``."""
    return SourceMap(sources=(Source(kind=JET, name="jet0", U_s=cfg.U_s, theta=cfg.theta,
                                     x_fws=cfg.x_fws),), jet_line=np.zeros((0, 2)))


def source_config(cfg: MistConfig, src: Source) -> MistConfig:
    """The configuration of one class: its ``U_s``, ``theta``, ``x_fws`` (a pool: 0, 0, 0)."""
    if src.kind == POOL:
        return dataclasses.replace(cfg, U_s=0.0, theta=0.0, x_fws=0.0)
    return dataclasses.replace(cfg, U_s=src.U_s, theta=src.theta, x_fws=src.x_fws)


def run_mist(cfg: MistConfig, progress: bool = False, sources: SourceMap | None = None,
             main: int = 0) -> MistClouds:
    """Run the mist model on both sides of the jet for every source class; return the clouds.

    Parameters
    ----------
    cfg : the parameters (:class:`~sim.mist.config.MistConfig`).
    progress : show a progress bar (tqdm) over the steps.
    sources : the source classes (:mod:`sim.mist.sources`); None: one jet
        class from ``cfg`` (module docstring).
    main : the class whose clouds fill the format-1 keys (``front``, ``U_s``, ...).
    """
    smap = single_source(cfg) if sources is None else sources
    srcs = smap.sources
    ages = cfg.ages
    per_class = sum(n_steps_for(b - a, cfg.dt) for a, b in zip(ages[:-1], ages[1:]))
    bar = None
    if progress:
        from tqdm import tqdm
        n_sides = sum(1 if s.kind == POOL else 2 for s in srcs)
        bar = tqdm(total=n_sides * per_class, unit="step", desc="mist", leave=False)
    t0 = time.perf_counter()
    res = []
    steps = 0
    try:
        for c, src in enumerate(srcs):
            cc = source_config(cfg, src)
            bl = layer_of(cc)
            out = {}
            for j, side in enumerate(("front", "back")):
                if src.kind == POOL and side == "back":
                    out["back"] = out["front"]
                    continue
                vel0 = None
                if src.kind == POOL:
                    vel0 = splash_velocities(cfg.n_mist, src.U_i, cfg.seed, 2 * c, cfg.splash_f_lo,
                                             cfg.splash_f_hi, cfg.splash_alpha_lo, cfg.splash_alpha_hi)
                pos, vel, hits, n = simulate_side(cc, side, ages, bl, stream=2 * c + j,
                                                  on_step=bar.update if bar is not None else None,
                                                  vel0=vel0, absorb=src.kind == POOL)
                out[side] = (pos, vel, hits)
                steps += n
            res.append((cc, bl, out))
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    main = int(main)
    if not 0 <= main < len(srcs):
        raise ValueError(f"main must index one of the {len(srcs)} classes, not {main}")
    cm, blm, om = res[main]
    src_arrays = None
    if sources is not None:
        src_arrays = {"main": main, "source_kind": np.array([s.kind for s in srcs]),
                      "source_name": np.array([s.name for s in srcs]),
                      "jet_line": smap.jet_line, "apex_x": smap.apex_x,
                      "pool_level": smap.pool_level, "pool_band": smap.pool_band}
        for side in ("front", "back"):
            src_arrays[f"source_{side}"] = np.stack([o[side][0] for _, _, o in res])
            src_arrays[f"source_{side}_vel"] = np.stack([o[side][1] for _, _, o in res])
        vals = {"delta": [b.delta for _, b, _ in res], "u_star": [b.u_star for _, b, _ in res]}
        for k in ("U_s", "theta", "x_fws", "x", "y", "lo", "hi", "n_births", "U_i"):
            vals[k] = [getattr(s, k) for s in srcs]
        for k, v in vals.items():
            src_arrays[f"source_{k}"] = np.asarray(v, dtype=np.float64)
    clouds = MistClouds(
        ages=ages, front=om["front"][0], back=om["back"][0],
        front_vel=om["front"][1], back_vel=om["back"][1],
        front_hits=om["front"][2], back_hits=om["back"][2],
        d_m=cfg.d_m, U_s=cm.U_s, theta=cm.theta, x_fws=cm.x_fws, delta=blm.delta,
        u_star=blm.u_star, weight=cfg.weight, seed=cfg.seed, turbulence=cfg.turbulence,
        dt=cfg.dt, d=cfg.d, y0=cfg.y0 * cfg.d_m, config=to_toml(cfg.to_dict()),
        sources=src_arrays or {},
        info={"wall_s": wall, "steps": steps, "particle_steps": steps * cfg.n_mist,
              "regime": blm.regime, "y_sublayer": blm.y_sublayer, "n_sources": len(srcs)})
    if not clouds.sources:
        clouds = dataclasses.replace(clouds, sources=source_arrays(clouds))
    return clouds
