"""The semi-implicit MPS scheme: composes the kernels of :mod:`sim.kernels` into a step.

One step (Koshizuka and Oka 1996), ``dt`` the step and ``D = 2``, each part
one method of :class:`MPSScheme`:

1. (:meth:`~MPSScheme._refresh_lists`, :class:`NeighbourLists`) neighbour
   list for ``re_lap d`` plus a skin, and its restriction to ``re_n d`` plus
   the skin (the list itself when ``re_n >= re_lap``), kept
   from earlier steps until a particle has moved half the skin from where
   the list was built: checked at ``r^n``, ``r*`` and ``r^{n+1}``, rebuilt
   where it fails (at ``r^{n+1}`` for the classification and the next
   step), renumbered when the time loop has removed particles
   (:meth:`MPSScheme.forget_neighbours`);
2. (:meth:`~MPSScheme._explicit`) explicit part: ``u* = u^n + dt (nu
   <lap u>^n + g [+ sigma kappa delta / rho])``, ``r* = r^n + dt u*`` (fluid); walls and dummies move with their prescribed
   ``vel``, which is never changed;
3. collision model (Koshizuka's, restitution ``restitution``, at ``collision_dist d``);
4. (:meth:`~MPSScheme._pressure_system`) ``n*`` at ``r*``; Dirichlet
   particles (``p = 0``): fluid labelled surface or isolated by the shared
   classifier at ``r*`` (:func:`sim.classify.classify_density`, the same
   pass); the source (:data:`sim.kernels.ppe.SOURCES`), its divergence and
   density error relaxed over the times ``div_tau`` and ``ppe_tau``
   (:meth:`~MPSScheme.relaxation`), not by a share per step;
5. (:meth:`~MPSScheme._solve`) PPE (:mod:`sim.kernels.ppe`) over the fluid
   (``mirror`` walls: ghost pressures ``p_i + rho g . r_ij``, a Neumann condition) or over fluid and
   walls (``ppe`` walls), dummies excluded, by CG warm-started from
   ``state.p_ppe`` (the last solve before clipping); negative pressures are
   set to 0. With ``mirror`` walls the source sees the walls in the frame that falls with gravity over the step
   (``r_w + g dt^2``, ``u_w + g dt``): the ghosts already carry the
   hydrostatic reaction;
6. (:meth:`~MPSScheme._correct`) ``u^{n+1} = u* - dt/rho <grad p>``,
   ``r^{n+1} = r* - dt^2/rho <grad p>`` (gradient model ``gradient``,
   :data:`sim.kernels.operators.GRADIENTS`), then the pair repulsion below
   ``repulsion_dist d`` (a spring of stiffness ``repulsion_stiffness``,
   :meth:`~MPSScheme.repulsion_share`);
7. (:meth:`~MPSScheme._classify_end`) classification at ``r^{n+1}`` (over the
   pairs at ``r*`` while they hold every pair within reach, else the lists) and the
   isolation bookkeeping, ``state.n``, ``state.p`` (walls: extrapolated from their fluid neighbours),
   ``state.label``, ``state.t += dt``, ``state.step += 1``.

Negative pressures are clipped to 0 after the solve (Koshizuka and Oka
1996): a negative pressure in MPS is almost always the free-surface deficit
of ``n`` rather than tension (measured: allowing them changed nothing in
the validation runs). The scheme keeps no per-particle arrays between
steps: everything lives in the state, so the time loop may remove particles
between steps. Kernels run on one thread below ``PARALLEL_MIN_PARTICLES``
particles (thread start-up costs more than it saves there), otherwise on
``cfg.threads`` (0: all).

Known limits (measured, see the report of ``tests/test_mps.py`` and
``benchmarks/bench_mps.py``): a tank started from a lattice stays at rest,
one started from positions disordered by 0.05 d or more slowly gains
kinetic energy (1e-6 to 1e-5 J/kg over 1.5 s at 0.05 d; 1e-2 at 0.1 d); the
dam-break front runs 10-20 % ahead of Martin and Moyce.

References
----------
S. Koshizuka and Y. Oka, Nucl. Sci. Eng. 123 (1996) 421-434.
M. Tanaka and T. Masunaga, J. Comput. Phys. 229 (2010) 4279-4290.
J. Baumgarte, Comput. Methods Appl. Mech. Eng. 1 (1972) 1-16.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass

import numba
import numpy as np

from .classify import ClassifyParams, classify_density, surface_test, update_isolation
from .config import SolverConfig
from .errors import DivergenceError, UserError
from .kernels import operators as ops
from .kernels.neighbours import (build_neighbours, ordered_subset, restrict_neighbours, restrict_with_weights,
                                 subset_neighbours)
from .kernels.operators import GRADIENTS
from .kernels.ppe import SOURCES, assemble_ppe, solve_ppe
from .kernels.weights import reference_values, weight_code
from .state import DUMMY, FLUID, ISOLATED, SURFACE, WALL, ParticleState

__all__ = ["MPSScheme", "NeighbourLists", "SolverConfig"]

DIM = 2
#: below this many particles the kernels run on one thread (thread start-up costs more than it saves,
#: and far more on a loaded machine). With the workers spinning between regions (sim.kernels.conf) two
#: threads gave dam-break steps 1.09x, 1.16x, 1.13x and 1.18x at 932, 1,552, 2,178 and 3,406 particles
#: (per-round medians of 20 interleaved rounds)
PARALLEL_MIN_PARTICLES = 1000
#: a CG solve that ends above this relative residual stops the run
PPE_FAIL_RESIDUAL = 1e-2
#: extra PPE passes on a fresh state (all pressures zero) so that the mirror wall pressures settle
FRESH_START_WALL_PASSES = 3
#: a mirror-wall ghost below -AIR_BAND rho g d (above the free surface) is air in the corrected gradient
AIR_BAND = 0.5
#: smallest skin of the neighbour lists (d); the lists of one step serve the next ones
#: until a particle has moved half of it
NEIGHBOUR_SKIN = 0.25
#: new lists get this much more skin than the step asks for, so that a step asking a hair more than the
#: last one (a jet slowing under gravity takes longer steps) keeps them
SKIN_HEADROOM = 1.5
#: the pairs at r* reach PAIRS_MARGIN_MOVES times the last step's farthest move from r* to r^{n+1}
#: farther than the kernels need, within [PAIRS_MARGIN_MIN, PAIRS_MARGIN_MAX] d, so that the
#: classification at r^{n+1} can loop over them (in the dam break that move is under 0.007 d in nine
#: steps of ten and under 0.066 d in every one; the margin adds 1-2 % of pairs to the kernels at r*)
PAIRS_MARGIN_MOVES = 4.0
PAIRS_MARGIN_MIN = 0.01
PAIRS_MARGIN_MAX = 0.1
#: fraction of the explicit-viscosity stability limit ``lambda / (2 D nu)`` used by stable_dt
VISCOUS_SAFETY = 0.5
#: the depth bound of stable_dt, ``dt sqrt(g (H + DEPTH_OFFSET d)) / d <= cfg.depth_courant`` (default
#: 0.16): a lattice tank at rest first moves, and then its kinetic energy grows tenfold in 0.2-0.3 s, above
#: 0.23 (measured by bisection over dt_max, benchmarks/bench_tank_at_rest.py: 40 columns of 20, 60 and 80
#: rows at d = 1 cm, 0.226-0.231; 40 x 60 at d = 2 cm at rest at 0.21, growing from 2.5 s at 0.25)
#: the measured limits of 20 to 80 rows follow ``1 / sqrt(H + 23 d)`` (a pure ``sqrt(d / g)`` bound does not
#: shrink with depth; a pure ``d / sqrt(g H)`` one overshoots it by sqrt(3) between 20 and 60 rows)
DEPTH_OFFSET = 23.0
#: the depth is twice the hydrostatic head of the median fluid pressure (exact for a rectangular tank at
#: rest): pairs thrown together (spikes of 1e4-1e5 Pa in a nappe) and the impact of a surge on a wall, which
#: put the 99 % quantile of a dam break at d = 2.5 mm at 2.3 times its column's height, leave it alone

_NONE2 = np.zeros((0, 2))


@contextmanager
def _clock(info: dict, key: str):
    """Add the seconds the block takes to ``info[key]``."""
    t = time.perf_counter()
    try:
        yield
    finally:
        info[key] = info.get(key, 0.0) + (time.perf_counter() - t)


@dataclass(frozen=True, kw_only=True)
class NeighbourLists:
    """The neighbour lists of a step, kept for the next steps while they hold.

    Attributes
    ----------
    wide : CSR ``(start, idx)`` of the pairs within ``max(re_n, re_lap) d +
        skin`` (rows of dummies empty): the Laplacian, the PPE matrix, the
        surface tension and the turbulence model loop over it.
    near : the pairs of ``wide`` within ``re_n d + skin``, in the order of
        ``wide`` (``wide`` itself when ``re_n >= re_lap``): the density, the
        source and the gradient loop over it.
    close : the pairs of ``near`` within ``max(collision_dist, repulsion_dist) d
        + skin``, in its order (``near`` itself when that reaches ``re_n``):
        the collisions and the repulsion loop over it while the lists hold
        (on a lattice 4 pairs a particle of the 12 within 2.1 d).
    pos : (N, 2) the positions they were built at (m).
    skin : how much farther than the radii they reach (m).
    ids : (N,) the ids of the particles they were built for.
    """

    wide: tuple
    near: tuple
    close: tuple
    pos: np.ndarray
    skin: float
    ids: np.ndarray

    @property
    def shared(self) -> bool:
        """True when ``near`` is ``wide`` (one radius)."""
        return self.near is self.wide

    def hold_at(self, pos: np.ndarray) -> bool:
        """True while no particle has moved more than half the skin from where the lists were built."""
        return 2.0 * ops.max_displacement(pos, self.pos, np.ones(len(pos), np.bool_)) <= self.skin

    def after_removal(self, ids: np.ndarray) -> "NeighbourLists | None":
        """The lists without the particles removed since (the time loop removes outflow), or None
        when ``ids`` is not an ordered subset of the lists' ids."""
        if len(ids) > len(self.ids):
            return None
        keep = ordered_subset(self.ids, ids)
        if len(keep) != len(self.ids):
            return None
        wide = subset_neighbours(self.wide[0], self.wide[1], keep)
        near = wide if self.shared else subset_neighbours(self.near[0], self.near[1], keep)
        close = near if self.close is self.near else subset_neighbours(self.close[0], self.close[1], keep)
        return NeighbourLists(wide=wide, near=near, close=close, pos=self.pos[keep], skin=self.skin,
                              ids=ids.copy())


@dataclass(frozen=True, kw_only=True)
class PairsAtStar:
    """The pairs of the lists within the kernels' radii at ``r*`` (:meth:`MPSScheme._pairs_at`).

    Attributes
    ----------
    start, idx : the CSR of the pairs, in the order of the lists' ``wide``.
    dist : each pair's distance at ``r*`` (m).  w : its solver weight at ``re_n``.
    reach : the distance at ``r*`` within which every pair is listed (m).
    """

    start: np.ndarray
    idx: np.ndarray
    dist: np.ndarray
    w: np.ndarray
    reach: float

    def hold_within(self, radius: float, moved: float) -> bool:
        """True when every pair within ``radius`` (and a rounding margin) at positions no particle has
        left ``r*`` by more than ``moved`` is among these pairs (a sub-list of the lists' ``wide`` in
        its order: a kernel sums the same pairs in the same order over them)."""
        return 2.0 * moved <= self.reach - radius * (1.0 + 1e-9)


@dataclass(frozen=True, kw_only=True)
class PressureSystem:
    """The pressure equation of a step before its matrix (:meth:`MPSScheme._pressure_system`).

    Attributes
    ----------
    unknown : (N,) bool, the particles solved for.  rhs : (N,) the source
        term scaled as the matrix, ``-(lambda n0 / 2D) S``.  shift : the
        compressibility term on the diagonal.  mirror : mirror walls.
    g : gravity vector (m/s^2).
    p_dirichlet : the Dirichlet particles' pressures, or None (all 0).
    rate : the compressibility term acts on ``p - p^n`` (every source but
        ``standard``, which keeps Ikeda et al.'s ``alpha p / dt^2``: the
        scheme of the paper's time, whose variant without its own free
        surface in ``tests/test_turbulence.py`` would otherwise run away to
        1e4 m/s at steps of 1e-7 s instead of blowing up within its 0.015 s).
    """

    unknown: np.ndarray
    rhs: np.ndarray
    shift: float
    mirror: bool
    g: tuple
    rate: bool = True
    #: (N,) the Dirichlet particles' pressures (the Young-Laplace jump ``sigma kappa``, ``st_model =
    #: "pressure"``; zero on the unknowns), or None where they are all 0
    p_dirichlet: np.ndarray | None = None


class MPSScheme:
    """Standard semi-implicit MPS with the options of :class:`SolverConfig`.

    Parameters
    ----------
    cfg : the solver parameters.
    state : the initial state; its ``n`` and ``label`` are computed here (and
        the isolation bookkeeping started) so that the first snapshot is
        complete.

    Attributes
    ----------
    n0, lam : reference number density and ``lambda`` (m^2) of the paper's
        weight (5) at ``re_n``: what ``state.n`` (the classifier's density) is
        compared with, and what the surface-tension kernel gets.
    n0_k, lam_k : the same for the solver's weight ``cfg.weight`` at ``re_n``
        (gradient, divergence and the density term of the PPE source).
    n0_lap, lam_lap : the solver's weight at ``re_lap`` (the Laplacian).
    """

    def __init__(self, cfg: SolverConfig, state: ParticleState):
        self.cfg = cfg
        if abs(state.d - cfg.d) > 1e-12 * cfg.d:
            raise UserError(f"The state's particle diameter {state.d} differs from the configured d = {cfg.d}; "
                            f"build the case with the same d.")
        self.wk = weight_code(cfg.weight)
        self.classify_params = ClassifyParams.from_config(cfg)
        self.cls_wk = weight_code(self.classify_params.weight)
        self.n0, self.lam = reference_values(cfg.d, cfg.re_n, self.cls_wk)
        self.n0_k, self.lam_k = reference_values(cfg.d, cfg.re_n, self.wk)
        self.n0_lap, self.lam_lap = reference_values(cfg.d, cfg.re_lap, self.wk)
        self._source = SOURCES[cfg.ppe_source]
        self._gradient = GRADIENTS[cfg.gradient]
        self._re_max = max(cfg.re_n, cfg.re_lap) * cfg.d
        #: the reach of the collisions and the repulsion (0: neither)
        self._re_close = max(cfg.collision_dist if cfg.collision else 0.0, cfg.repulsion_dist) * cfg.d
        self._lists: NeighbourLists | None = None
        self._lap_cache = None
        #: the bound that set the last :meth:`stable_dt`: "dt_max", "courant", "viscous" or "depth"
        self.bound = "dt_max"
        #: the farthest a particle moved from r* to r^{n+1} in the last step (m; :meth:`_pairs_margin`)
        self._moved = 0.0
        #: ``2 D / (lambda n0)`` of the Laplacian
        self._lap_coef = 2.0 * DIM / (self.lam_lap * self.n0_lap)
        self._turb = None
        #: the surface curvature of the last explicit part (1/m; ``st_model = "pressure"``), or None
        self._kappa = None
        #: where the SPS eddy viscosity acts without the forcing (``sps = "on"`` at ``Tu = 0``): fluid with x above
        #: this (m), or None
        self._sps_x = None
        if cfg.Tu == 0 and cfg.sps == "on" and cfg.sps_cs > 0:
            spec = cfg.turbulence_forcing()
            self._sps_x = -np.inf if spec is None else float(spec["x_sps"])
        if cfg.Tu > 0:
            spec = cfg.turbulence_forcing()
            if spec is None:
                raise UserError(f"This case has no approach flow to carry a turbulence intensity (Tu = {cfg.Tu}); "
                                f"run it with --set Tu=0.")
            from .kernels.turbulence import SyntheticEddies
            self._turb = spec
            self._eddies = SyntheticEddies(cfg.Tu * spec["U"], spec["length"], spec["time"], spec["box"], cfg.seed)
        if state.N:
            self._classify_end(state, None)

    # ------------------------------------------------------------------ time step
    def stable_dt(self, state: ParticleState) -> float:
        """The largest safe step: the least of ``dt_max``, the Courant, viscous and depth bounds.

        - Courant: ``courant d / max|u|``, ``max|u|`` over fluid particles;
        - viscous: ``0.5 lambda_lap / (2 D nu)``, which keeps the explicit
          Laplacian (3) monotone (``dt nu 2D / lambda <= 1`` is its
          diagonal-dominance limit; half of it is used);
        - depth: ``depth_courant d / sqrt(g (H + DEPTH_OFFSET d))``, ``H =
          2 median(p) / (rho g)`` over the fluid particles (0 before the
          first solve).

        Notes
        -----
        The depth bound is empirical. A lattice tank at rest under this
        scheme (corrected gradient, mirror walls, the mixed source of Tanaka
        and Masunaga 2010 with ``gamma = h / ppe_tau = 0.01`` at 1e-3 s) stays
        at rest for ``dt sqrt(g (H + 23 d)) / d`` below 0.23 and starts to
        move after 1-3 s above it, its kinetic energy then growing tenfold
        in 0.2-0.3 s; the limit was measured by bisection over ``dt_max`` on
        tanks of 20 to 80 rows at d = 1 cm and checked at d = 2 cm
        (``benchmarks/bench_tank_at_rest.py``) and is used with a safety
        factor of 0.7. It has the form of a Courant condition on the
        shallow-water wave speed ``sqrt(g H)`` (the speed of the pressure
        signal of a disturbance at depth; cf. the sound-speed condition
        ``c ~ 10 sqrt(g H)`` of weakly compressible SPH, Monaghan 1994),
        with an offset of 23 d that the measurements need; no published
        bound for the semi-implicit MPS was found that gives the constant.
        The Courant bound of the MPS literature (``courant <= 0.2``,
        Koshizuka and Oka 1996; Gotoh and Khayyer 2016) vanishes at rest; the
        default 0.4 is divergence-free SPH's (Bender and Koschier 2017),
        with which the dam break's front is the one of 0.2
        (``docs/solver-convergence.md``).

        References
        ----------
        J. J. Monaghan, Simulating free surface flows with SPH, J. Comput.
        Phys. 110 (1994) 399-406.
        M. Tanaka and T. Masunaga, Stabilization and smoothing of pressure in
        MPS method by Quasi-Compressibility, J. Comput. Phys. 229 (2010)
        4279-4290.
        H. Gotoh and A. Khayyer, Current achievements and future perspectives
        for projection-based particle methods with applications in ocean
        engineering, J. Ocean Eng. Mar. Energy 2 (2016) 251-278.
        J. Bender and D. Koschier, Divergence-free SPH for incompressible and
        viscous fluids, IEEE Trans. Vis. Comput. Graph. 23 (2017) 1193-1206.
        """
        cfg = self.cfg
        dt, bound = cfg.dt_max, "dt_max"
        vmax = float(ops.max_speed(state.vel, state.kind, FLUID))     # 0 without fluid
        candidates = []
        if vmax > 0 and np.isfinite(vmax):
            candidates.append((cfg.courant * cfg.d / vmax, "courant"))
        if cfg.nu > 0:
            candidates.append((VISCOUS_SAFETY * self.lam_lap / (2 * DIM * cfg.nu), "viscous"))
        if cfg.g > 0 and cfg.depth_courant > 0:
            candidates.append((self.depth_dt(state), "depth"))
        for h_bound, name in candidates:          # the first of equal bounds keeps the step
            if h_bound < dt:
                dt, bound = h_bound, name
        self.bound = bound      # the time loop counts the steps each bound sets (RunSummary.bounds)
        return float(dt)

    def depth_time(self, state: ParticleState) -> float:
        """``d / sqrt(g (H + DEPTH_OFFSET d))`` (s; ``inf`` without gravity), ``H = 2 median(p) / (rho g)``.

        The time a signal at the shallow-water speed of the depth takes to
        cross a particle: the depth bound of the step (:meth:`depth_dt`) and
        the density relaxation (:meth:`density_tau`) are multiples of it.
        """
        cfg = self.cfg
        if not cfg.g > 0:
            return float("inf")
        head = 0.0
        pm = float(ops.median_of_kind(state.p, state.kind, FLUID))     # NaN without fluid
        if np.isfinite(pm) and pm > 0:
            head = 2.0 * pm / (cfg.rho * cfg.g)
        return cfg.d / float(np.sqrt(cfg.g * (head + DEPTH_OFFSET * cfg.d)))

    def depth_dt(self, state: ParticleState) -> float:
        """The depth bound of :meth:`stable_dt` (s): ``depth_courant d / sqrt(g (H + DEPTH_OFFSET d))``."""
        return self.cfg.depth_courant * self.depth_time(state)

    def density_tau(self, state: ParticleState, h: float | None = None) -> float:
        """The relaxation time of the density error (s): ``min(ppe_tau, depth_tau d / sqrt(g (H + 23 d)))``.

        A lattice tank at rest under the relaxations as rates starts to move
        when the density error relaxes more slowly than a rate that follows
        the depth: with ``div_tau = 1e-3`` s, 20 x 60 particles at d = 1 cm
        (``d / sqrt(g (H + 23 d)) = 3.5e-3`` s) moved from 0.7 s with a
        relaxation time of 0.1 s and of 0.07 s and stayed at rest with 0.05
        s; 20 x 80 (3.1e-3 s) moved with 0.065 s and stayed at rest with
        0.045 s (``benchmarks/bench_tank_at_rest.py``, 2.1 s): the limit is
        16-17 of these times, and ``depth_tau = 12`` is 0.7 of it, as the
        step's depth bound keeps 0.7 of its own limit. The bound that the
        fractions per step of the scheme before put on the step itself
        (``gamma = 0.01`` at every step, so a relaxation time of ``dt /
        0.01``) was this one: a longer step relaxed the density error more
        slowly. With the relaxation time from the depth, the same tank stays
        at rest to 2.1 s at fixed steps of 7.2e-4 s and 1e-3 s, 1.3 and 1.8
        times its depth bound of 5.6e-4 s (``docs/solver-convergence.md``).

        ``h``: the stable step. With ``depth_tau_step > 0`` a step above
        ``depth_tau_step`` depth times shortens the cap to ``depth_tau
        depth_tau_step t_d^2 / h``: at twice the depth bound (``depth_courant
        = 0.32``, ``depth_tau_step = 0.16``) the 20 x 60 tank, which moves
        from 2.5 s with the cap alone, stays at rest over 3 s, as do the
        tanks of 40 x 60, 40 x 80, 80 x 40 (d = 1 cm) and 40 x 20 (d = 2 cm).
        """
        cfg = self.cfg
        if cfg.depth_tau > 0:
            t_d = self.depth_time(state)
            cap = cfg.depth_tau * t_d
            if cfg.depth_tau_step > 0 and h is not None and h > cfg.depth_tau_step * t_d:
                # steps longer than depth_tau_step t_d relax over depth_tau depth_tau_step t_d^2 / h: the
                # density term's weight gamma = h / tau then grows as h^2, a stiffness per unit time
                cap *= cfg.depth_tau_step * t_d / h
            return float(min(cfg.ppe_tau, cap))
        return float(cfg.ppe_tau)

    # ------------------------------------------------------------------ the step
    def step(self, state: ParticleState, dt: float, *, stable: float | None = None) -> dict:
        """Advance ``state`` in place by one step of at most ``dt``.

        A ``dt`` above :meth:`stable_dt` is reduced to it; the step taken is
        ``info["dt"]``. ``stable``: :meth:`stable_dt` of this very state, when
        the caller has just computed it (the time loop), so that it is not
        computed again.

        Returns
        -------
        info : dict with ``dt`` (s), ``ppe_iters`` (CG iterations, summed
            over the passes), ``ppe_converged``, ``ppe_residual``,
            ``ppe_unknowns``, ``collisions``, ``repulsions``, ``rebuilds``,
            ``threads``, ``forced`` (particles given the synthetic-eddy
            increment, with ``Tu > 0``) and the timings (s) ``neighbours``,
            ``explicit`` (with ``turbulence``, its SPS and forcing part),
            ``assemble``, ``solve``, ``correct`` (gradient, update and
            classification), ``classify`` (part of ``correct``), ``total``.

        Raises
        ------
        DivergenceError : NaN or infinity in the state, before or after the
            step, or a PPE solve that failed badly.
        """
        threads = self._threads(state.N)
        before = numba.get_num_threads()
        if threads != before:
            numba.set_num_threads(threads)
        try:
            info = self._step(state, dt, stable)
        finally:
            if threads != before:
                numba.set_num_threads(before)
        info["threads"] = threads
        return info

    def _threads(self, N: int) -> int:
        """Kernel threads for ``N`` particles: 1 below PARALLEL_MIN_PARTICLES, else cfg.threads (0: all)."""
        most = numba.config.NUMBA_NUM_THREADS
        if N < PARALLEL_MIN_PARTICLES:
            return 1
        return most if self.cfg.threads <= 0 else min(self.cfg.threads, most)

    def _step(self, state: ParticleState, dt: float, stable: float | None = None) -> dict:
        """One step of at most ``dt`` on the current thread count (:meth:`step`): the parts 1-7 in turn."""
        t_begin = time.perf_counter()
        if not state.is_finite():
            raise DivergenceError(state.step, state.t, "the particle state holds NaN or infinite values")
        h = self.stable_dt(state) if stable is None else float(stable)
        dt = float(min(dt, h))
        if not dt > 0:
            raise DivergenceError(state.step, state.t, f"the time step {dt} is not positive")
        info = {"dt": dt, "rebuilds": 0, "neighbours": 0.0, "assemble": 0.0, "solve": 0.0, "ppe_iters": 0}
        with _clock(info, "neighbours"):
            lists = self._refresh_lists(self._kept_lists(state.id), state.pos, state, info,
                                        skin=self._skin(state, dt))
        with _clock(info, "explicit"):
            u_star, r_star = self._explicit(state, lists, dt, info)
        with _clock(info, "neighbours"):
            lists = self._refresh_lists(lists, r_star, state, info)
            pairs = self._pairs_at(r_star, lists, dt)
        with _clock(info, "assemble"):
            system = self._pressure_system(state, pairs, u_star, r_star, dt, h)
        p, p_solved, urows = self._solve(state, pairs, system, r_star, info)
        with _clock(info, "correct"):
            self._correct(state, lists, pairs, system, p, p_solved, urows, u_star, r_star, dt, info)
        with _clock(info, "classify"):
            kept = self._refresh_lists(lists, state.pos, state, info)
            self._lists = kept
            # every pair within max(re_n, re_lap) at r^{n+1} is among the pairs at r* while no particle has
            # moved half their margin since r* (a sub-list of the lists' wide in its order: the same sums)
            self._moved = float(ops.max_displacement(state.pos, r_star, np.ones(state.N, np.bool_)))
            at_star = kept is lists and pairs.hold_within(self._re_max, self._moved)
            self._classify_end(state, (pairs.start, pairs.idx) if at_star else kept.near,
                               with_laplacian=self.cfg.nu > 0 and kept.shared)
        info["correct"] += info["classify"]
        if not state.is_finite():
            raise DivergenceError(state.step, state.t, "NaN or infinite values appeared during the step")
        info["total"] = time.perf_counter() - t_begin
        return info

    # ------------------------------------------------------------------ 1. neighbour lists
    def _skin(self, state: ParticleState, dt: float) -> float:
        """The skin (m) the lists of a step of ``dt`` need: ``NEIGHBOUR_SKIN d``, or three times the farthest
        a particle may move over the step (its speed plus what gravity adds)."""
        vmax = float(ops.max_speed(state.vel, state.kind, -1))
        reach = dt * (vmax + self.cfg.g * dt)
        return max(NEIGHBOUR_SKIN * self.cfg.d, 3.0 * reach)

    def _kept_lists(self, ids: np.ndarray) -> NeighbourLists | None:
        """The lists of the last step for the particles ``ids`` (renumbered when some were removed), or None."""
        lists, self._lists = self._lists, None
        if lists is not None and len(lists.ids) != len(ids):
            lists = lists.after_removal(ids)
        if lists is None or not np.array_equal(lists.ids, ids):
            return None
        return lists

    def _refresh_lists(self, lists: NeighbourLists | None, pos: np.ndarray, state: ParticleState, info: dict,
                       skin: float | None = None) -> NeighbourLists:
        """``lists`` while they hold at ``pos`` (and have at least ``skin``), else new lists built at ``pos``.

        The new lists get ``SKIN_HEADROOM`` times ``skin`` (default: the skin of ``lists``), so that
        the next steps, which ask about as much, keep them; a rebuild is counted in ``info["rebuilds"]``.
        """
        if lists is not None and (skin is None or lists.skin >= skin) and lists.hold_at(pos):
            return lists
        skin = lists.skin if skin is None else SKIN_HEADROOM * skin
        wide = build_neighbours(pos, self._re_max + skin, state.kind != DUMMY)
        re_n = self.cfg.re_n * self.cfg.d
        near = wide if re_n >= self._re_max else restrict_neighbours(pos, wide[0], wide[1], re_n + skin)
        close = near
        if 0 < self._re_close < re_n:
            close = restrict_neighbours(pos, near[0], near[1], self._re_close + skin)
        info["rebuilds"] += 1
        return NeighbourLists(wide=wide, near=near, close=close, pos=pos.copy(), skin=skin, ids=state.id.copy())

    def _pairs_at(self, r_star: np.ndarray, lists: NeighbourLists, dt: float) -> PairsAtStar:
        """The pairs of ``lists.wide`` within ``max(re_n, re_lap) d`` at ``r*``, in its order, with their
        distances and solver weights at ``re_n``, which the matrix and the gradient take instead of
        computing their own (the same bits).

        The kernels at ``r*`` (density and source, matrix, wall pressure,
        gradient) loop over these instead of the lists with their skin, whose
        outer ring (on a lattice the 8 pairs at sqrt(5) d of 20 within 2.35 d;
        in the paper-preset flow 267k pairs against 210k) adds nothing to any
        sum: their sums are the same to the bit, over fewer pairs and with a
        branch that rarely mispredicts. The radius reaches ``g dt^2`` (and a rounding margin)
        farther, for the walls of the falling frame (:meth:`_pressure_system`).
        """
        reach = self._re_max * (1.0 + 1e-9) + self.cfg.g * dt * dt + self._pairs_margin()
        start, idx, dist, w = restrict_with_weights(r_star, lists.wide[0], lists.wide[1], reach,
                                                    self.cfg.re_n * self.cfg.d, self.wk)
        return PairsAtStar(start=start, idx=idx, dist=dist, w=w, reach=reach)

    def _pairs_margin(self) -> float:
        """How much farther than the kernels at ``r*`` need the pairs at ``r*`` reach (m): twice what
        the particles may move from ``r*`` to ``r^{n+1}`` (PAIRS_MARGIN_MOVES times the last step's
        farthest move, within PAIRS_MARGIN_MIN and PAIRS_MARGIN_MAX d), so that the classification at
        ``r^{n+1}`` can loop over them instead of the lists (:meth:`_step`)."""
        d = self.cfg.d
        return min(max(PAIRS_MARGIN_MOVES * self._moved, PAIRS_MARGIN_MIN * d), PAIRS_MARGIN_MAX * d)

    # ------------------------------------------------------------------ 2-3. explicit part and collisions
    def _explicit(self, state: ParticleState, lists: NeighbourLists, dt: float, info: dict):
        """``u*`` and ``r*`` of the fluid: viscosity, gravity, surface tension, turbulence, then collisions."""
        cfg = self.cfg
        pos0, vel0, kind = state.pos, state.vel, state.kind
        wide, near = lists.wide, lists.near
        lap = st = _NONE2
        if cfg.nu > 0:
            kept = self._lap_cache
            if kept is not None and kept[0] is pos0 and kept[1] is vel0:
                lap = kept[2]     # computed with the classification that ended the last step
            else:
                lap = ops.laplacian_vector(vel0, pos0, wide[0], wide[1], cfg.re_lap * cfg.d, self.wk,
                                           self._lap_coef, kind == FLUID)
        if cfg.sigma > 0:
            st = self._surface_tension(state, wide)
            if cfg.st_model == "pressure":
                # the Young-Laplace jump goes to the pressure's Dirichlet values (_pressure_system), not a force
                st, self._kappa = _NONE2, self._smooth_on_surface(state, wide, st[1])
        u_star, r_star = ops.explicit_update(vel0, pos0, kind, lap, float(cfg.nu), st, -cfg.g, dt)
        if self._turb is not None:
            with _clock(info, "turbulence"):
                info["forced"] = self._turbulence(state, wide, u_star, r_star, dt)
        elif self._sps_x is not None:
            from .kernels import turbulence as tk

            with _clock(info, "turbulence"):
                tk.add_turbulence(u_star, r_star, kind, self._sps_accel(state, wide, self._sps_x), _NONE2, dt)
        info["collisions"] = 0
        if cfg.collision:
            # every pair within reach at r* is in lists.close while the lists hold there (the sub-list of near
            # in its order: the same sums)
            pairs = lists.close if lists.hold_at(r_star) else near
            r_star, u_star, hits = ops.collision(r_star, u_star, kind, pairs[0], pairs[1],
                                                 cfg.collision_dist * cfg.d, cfg.restitution, dt, kind == FLUID)
            info["collisions"] = int(hits)
        return u_star, r_star

    # ------------------------------------------------------------------ rates of the stabilisers
    def relaxation(self, dt: float, h: float, tau: float | None = None) -> tuple[float, float]:
        """``(carry, gamma)`` of a step ``dt`` (stable step ``h``): the PPE's two relaxations as rates.

        ``tau``: the relaxation time of the density error (default
        ``ppe_tau``; the step passes :meth:`density_tau`).

        The pressure equation enforces two constraints, a velocity field
        without divergence and the reference density. Each is relaxed
        over a time, not by a fraction per step (the constraint
        stabilisation of Baumgarte 1972, here of first order each):

        - ``carry = max(0, 1 - dt / div_tau)`` (0 when ``div_tau = 0``): the
          share of the divergence the last step left (its velocity's
          divergence at ``r*``, the error of the discrete projection and
          the repulsion's kick) that this step keeps. The source takes the
          divergence of ``u* - carry u^n``: a step at or above ``div_tau``
          removes the whole divergence (Tanaka and Masunaga's source); a
          shorter one removes the share ``dt / div_tau``, so that the
          projection's error, removed whole, does not come back as a
          velocity kick of a size independent of the step at every step.
        - ``gamma = min(1, h / tau) (1 - carry)``: the density term's
          weight. ``h / tau`` makes the divergence it asks for,
          ``(n* - n0) / (n0 tau)``, independent of the step; the factor
          ``1 - carry`` lets that target in at the rate the divergence is
          relaxed, without which the correction's kick, no longer removed by
          the next step, would add up over the steps like a force growing as
          ``1 / dt``.

        At steps of at least ``div_tau`` (1e-3 s by default) this is the
        scheme with ``gamma = h / ppe_tau`` (0.01 at 1e-3 s); the forced
        still tank of ``tests/test_turbulence.py`` then gives the same
        velocity spread from 1e-3 to 5e-5 s (``docs/solver-convergence.md``).
        """
        cfg = self.cfg
        carry = max(0.0, 1.0 - dt / cfg.div_tau) if cfg.div_tau > 0 else 0.0
        tau = cfg.ppe_tau if tau is None else tau
        return carry, min(1.0, h / tau) * (1.0 - carry)

    def repulsion_share(self, dt: float) -> float:
        """The share of the spacing deficit the pair repulsion restores in a step of ``dt``:
        ``min(1, repulsion_stiffness dt^2)``.

        The kick ``share (dist - r) / dt`` stays in the velocity, so the
        repulsion is a spring of stiffness ``repulsion_stiffness`` (1/s^2, an
        acceleration per metre of deficit): the same force at every step,
        where a fixed share per step is a spring that stiffens as ``1 /
        dt^2``. 2e5 1/s^2 is the 0.2 per step of 1e-3 s chosen against the
        dam break.
        """
        return min(1.0, self.cfg.repulsion_stiffness * dt * dt)

    # ------------------------------------------------------------------ 4. the pressure system
    def _pressure_system(self, state: ParticleState, pairs: PairsAtStar, u_star, r_star, dt: float,
                         h: float) -> PressureSystem:
        """``n*``, the Dirichlet set and the source at ``r*`` (the matrix follows in :meth:`_solve`).

        ``pairs``: the pairs at ``r*`` (:meth:`_pairs_at`).

        The density term of the source relaxes the density error over the
        stable step ``h``, whatever step is taken: at rest its share of the
        pressure is then the same for every ``dt`` (a shorter step that lands
        on an output time does not upset the hydrostatic balance), and a
        sliver of a step does not correct the whole error at once (which
        would give the particles a velocity ~ density error * d / dt). Its
        weight and the share of the last step's divergence left for later
        steps come from :meth:`relaxation`.
        """
        cfg = self.cfg
        kind = state.kind
        near = (pairs.start, pairs.idx)
        mirror = cfg.wall_pressure == "mirror"
        if mirror:
            # walls seen from the frame that falls with gravity over the step: the
            # hydrostatic part of the wall reaction comes from the ghost pressures
            r_src, u_src = ops.falling_frame(r_star, u_star, kind, -cfg.g, dt)
        else:
            r_src, u_src = r_star, u_star
        # the classifier's density, the solver's (when its weight differs) and the
        # divergence sum of the mixed source, in one pass
        same_weight = self.wk == self.cls_wk
        with_div = cfg.ppe_source == "mixed"
        # the pairs' distances and solver weights at r*, where r_src is r* (the fluid, or every particle
        # without the falling frame)
        same = kind == FLUID if mirror else np.ones(state.N, np.bool_)
        carry, gamma = self.relaxation(dt, h, self.density_tau(state, h))
        # the divergence of u* less the share of the last step's velocity kept for later steps (at r*)
        u_div = u_src if carry == 0.0 else u_src - carry * state.vel
        dens = classify_density(r_src, kind, near[0], near[1], cfg.d, self.n0, self.classify_params,
                                kind != DUMMY, wk2=-1 if same_weight else self.wk,
                                vel=u_div if with_div else None, pair_weights=(pairs.dist, pairs.w, same))
        n_star = dens.n if same_weight else dens.n2
        if cfg.free_surface == "density":
            # Koshizuka and Oka (1996): every particle with n* < beta n0 is a Dirichlet particle, whatever its
            # neighbourhood's asymmetry (the labels, which the surface tension and the categories use, keep it)
            open_face = dens.n < cfg.beta * self.n0
            unknown = (kind == FLUID) & ~open_face & (dens.label != ISOLATED)
        else:
            open_face = surface_test(dens.n, dens.asym, self.n0, self.classify_params)
            unknown = (kind == FLUID) & (dens.label != SURFACE) & (dens.label != ISOLATED)
        if not mirror:      # walls are unknowns too, but those facing air
            unknown = unknown | ((kind == WALL) & ~open_face)
        src = self._source(n_star=n_star, n0=self.n0_k, rho=cfg.rho, dt=dt, dt_density=h, gamma=gamma,
                           vel=u_div, pos=r_src, start=near[0], idx=near[1], re=cfg.re_n * cfg.d, wk=self.wk,
                           rows=unknown, div_sum=dens.div if with_div else None)
        scale = self.lam_lap * self.n0_lap / (2.0 * DIM)
        rhs = -scale * src
        p_dir = None
        if cfg.sigma > 0 and cfg.st_model == "pressure" and self._kappa is not None:
            # Young-Laplace: the surface particles' pressure is sigma kappa (the curvature of r^n), and the
            # unknowns' rows carry sum_j w_ij p_j over those Dirichlet neighbours (the matrix's diagonal counts
            # them already)
            p_dir = np.where((kind == FLUID) & ~unknown & (dens.label == SURFACE), cfg.sigma * self._kappa, 0.0)
            field = np.zeros((state.N, 2))
            field[:, 0] = p_dir
            rhs = rhs + ops.laplacian_vector(field, r_star, near[0], near[1], cfg.re_lap * cfg.d, self.wk, 1.0,
                                             unknown)[:, 0]
        return PressureSystem(unknown=unknown, rhs=rhs, shift=scale * cfg.rho * cfg.ppe_alpha / h**2,
                              mirror=mirror, g=(0.0, -cfg.g), rate=cfg.ppe_source != "standard", p_dirichlet=p_dir)

    # ------------------------------------------------------------------ 5. the solve
    def _solve(self, state: ParticleState, pairs: PairsAtStar, system: PressureSystem, r_star, info: dict):
        """The matrix and the CG solve; returns ``p`` (clipped), the unknowns' solution and their rows.

        With mirror walls the wall pressures of the previous step enter the
        PPE as known values; a fresh state (all pressures zero) gets
        FRESH_START_WALL_PASSES more passes so that they settle at once.
        """
        cfg = self.cfg
        kind = state.kind
        p_known = state.p
        passes = 1
        if system.mirror and not ops.any_nonzero_of_kind(state.p, kind, FLUID):
            passes = 1 + FRESH_START_WALL_PASSES
        for k_pass in range(passes):
            with _clock(info, "assemble"):
                A, urows, diag, ghost = assemble_ppe(r_star, kind, system.unknown, pairs.start, pairs.idx,
                                                     cfg.re_lap * cfg.d, self.wk, system.shift, mirror=system.mirror,
                                                     rho=cfg.rho, g=system.g, p_old=p_known, dist=pairs.dist,
                                                     wts=pairs.w if cfg.re_lap == cfg.re_n else None)
                b = system.rhs[urows] + ghost
                if system.rate:
                    # the compressibility term acts on the change of pressure over the step, alpha (p - p^n) /
                    # dt^2 (p^n: the last solve), not on the pressure itself, which would pull it toward 0 by a
                    # share per step that grows as 1 / dt^2 (at dt = 1.45e-5 s a tank at rest held 10 % of its
                    # hydrostatic pressure after its first step and fell)
                    b = b + system.shift * state.p_ppe[urows]
            with _clock(info, "solve"):
                # warm start: the previous solve before clipping (a clipped start puts the
                # residual of the few strongly negative rows back: 0.9 of |b| against 0.02)
                x0 = (state.p_ppe if k_pass == 0 else p_known)[urows] if cfg.warm_start else np.zeros(len(urows))
                # the unknowns' positions by np.take: numpy's r_star[urows] on an (N, 2) array took 115 against 9 us
                res = solve_ppe(A, diag, b, x0, tol=cfg.ppe_tol, maxiter=cfg.ppe_maxiter,
                                preconditioner=cfg.preconditioner, pos=np.take(r_star, urows, axis=0), d=cfg.d)
                info["ppe_iters"] += res.iters
                if not np.isfinite(res.residual) or res.residual > PPE_FAIL_RESIDUAL:
                    raise DivergenceError(state.step, state.t,
                                          f"the pressure solve failed (relative residual {res.residual:.3g} after "
                                          f"{res.iters} iterations)")
                p = np.zeros(state.N) if system.p_dirichlet is None else system.p_dirichlet.copy()
                p[urows] = res.x
                if cfg.clip_negative_pressure:
                    np.maximum(p, 0.0, out=p)
                p_known = p
        info.update(ppe_converged=res.converged, ppe_residual=res.residual, ppe_unknowns=len(urows))
        return p, res.x, urows

    # ------------------------------------------------------------------ 6. the correction
    def _correct(self, state: ParticleState, lists: NeighbourLists, pairs: PairsAtStar, system: PressureSystem, p,
                 p_solved, urows, u_star, r_star, dt: float, info: dict) -> None:
        """Gradient, ``u^{n+1}``, ``r^{n+1}``, pair repulsion; writes them, ``p``, ``p_ppe``, ``t``, ``step``.

        The wall pressure and the gradient loop over ``pairs`` (at ``r*``, :meth:`_pairs_at`), and
        so does the repulsion at ``r^{n+1}`` where no particle has moved far from ``r*`` (else over
        ``lists.near``).
        """
        cfg = self.cfg
        kind = state.kind
        near = (pairs.start, pairs.idx)
        fluid = kind == FLUID
        re_n = cfg.re_n * cfg.d
        if system.mirror:
            # wall pressures extrapolated from their fluid neighbours: the standard and CMPS
            # gradients use them, the corrected gradient uses its own ghosts; also the output
            p = ops.wall_pressure(p, r_star, kind, near[0], near[1], re_n, self.wk, cfg.rho, system.g[0],
                                  system.g[1], kind == WALL)
        grad = self._gradient(p=p, pos=r_star, kind=kind, start=near[0], idx=near[1], re=re_n, wk=self.wk,
                              n0=self.n0_k, rows=fluid, mirror=system.mirror, rho=cfg.rho, g=system.g,
                              band=AIR_BAND * cfg.rho * cfg.g * cfg.d, dist=pairs.dist, wts=pairs.w)
        # fluid: u* - dt/rho grad p; walls and dummies: their prescribed motion
        vel1, pos1 = ops.pressure_update(u_star, r_star, grad, state.vel, state.pos, kind, -(dt / cfg.rho), dt)
        if cfg.repulsion_dist > 0:     # fluid rows only: the walls keep their motion
            reach = cfg.repulsion_dist * cfg.d
            # every pair within reach at r^{n+1} is in lists.close while the lists hold there, and in the
            # pairs at r* while no particle has moved half their margin since r*: sub-lists of lists.near
            # in its order, so the same sums over fewer pairs
            if lists.hold_at(pos1):
                rep = lists.close
            else:
                moved = ops.max_displacement(pos1, r_star, np.ones(state.N, np.bool_))
                rep = near if pairs.hold_within(reach, moved) else lists.near
            pos1, vel1, hits = ops.pair_repulsion(pos1, vel1, kind, rep[0], rep[1], reach, self.repulsion_share(dt),
                                                  dt, fluid, True)
            info["repulsions"] = int(hits)
        state.pos = pos1
        state.vel = vel1
        state.p = p
        p_ppe = p.copy()
        p_ppe[urows] = p_solved
        state.p_ppe = p_ppe
        state.t += dt
        state.step += 1

    def forget_neighbours(self) -> None:
        """Drop the neighbour lists kept from the last step (the next step builds its own).

        The time loop calls it after every checkpoint, so that a run resumed
        from a checkpoint builds its lists at the same steps, and sums its
        neighbours in the same order, as the uninterrupted run.
        """
        self._lists = None
        self._lap_cache = None

    # ------------------------------------------------------------------ 7. end-of-step classification
    def _classify_end(self, state, near, with_laplacian=False):
        """Labels, density and isolation bookkeeping at the state's positions.

        ``near``: a list holding the pairs within ``re_n`` (built here when
        None). ``with_laplacian`` (``near`` then holds the pairs within
        ``re_lap``): the viscous Laplacian of the state's velocities comes
        from the same pass and is kept for the next step, which uses it
        while the state's ``pos`` and ``vel`` are still the arrays left here
        (the time loop replaces them when it removes particles, and never
        edits them).
        """
        cfg = self.cfg
        active = state.kind != DUMMY
        self._lap_cache = None
        if near is None:
            near = build_neighbours(state.pos, cfg.re_n * cfg.d, active)
        laplacian = None
        if with_laplacian:
            laplacian = (state.vel, cfg.re_lap * cfg.d, self.wk, self._lap_coef, state.kind == FLUID)
        dens = classify_density(state.pos, state.kind, near[0], near[1], cfg.d, self.n0, self.classify_params,
                                active, laplacian=laplacian)
        if with_laplacian:
            self._lap_cache = (state.pos, state.vel, dens.lap)
        state.n = dens.n
        update_isolation(state, dens.label)

    def _turbulence(self, state, nb, u_star, r_star, dt) -> int:
        """Add the SPS viscous term and the synthetic-eddy increment to ``u*``, ``r*`` (in place).

        The SPS eddy viscosity ``(sps_cs d)^2 |S|`` of the velocities at
        ``r^n`` acts on the fluid downstream of ``x_sps``; the forcing
        increment over the step is :func:`sim.kernels.turbulence.forcing_increment`
        (the first step of a run, ``state.step == 0``, gives the particles in
        the region the field itself: their initial fluctuation).
        Returns the number of particles forced.
        """
        from .kernels import turbulence as tk

        cfg, spec, ed = self.cfg, self._turb, self._eddies
        pos0, vel0, kind = state.pos, state.vel, state.kind
        a_sps = self._sps_accel(state, nb, spec["x_sps"]) if cfg.sps_cs > 0 else np.zeros((0, 2))
        psi0, amp0 = ed.amplitudes_at(state.t)
        psi1, amp1 = ed.amplitudes_at(state.t + dt)
        du, forced = tk.forcing_increment(pos0, vel0, kind, dt, psi0, psi1, ed.x0, ed.y0, ed.nx, ed.ny, ed.s,
                                          amp0, amp1, spec["x_a"], spec["x_cut"], spec["y_b"], spec["ramp"],
                                          state.step == 0)
        tk.add_turbulence(u_star, r_star, kind, a_sps, du, dt)
        return int(forced)

    def _smooth_on_surface(self, state, nb, kappa):
        """``kappa`` averaged over each surface particle's surface neighbours within ``re_n`` (itself
        included, weight ``w``): the curvature's particle-scale noise, which the Young-Laplace pressure
        would turn into spurious currents, averaged over about 4 surface particles."""
        import scipy.sparse as sp

        if self.cfg.st_smooth <= 0:
            return kappa
        surf = (state.kind == FLUID) & (state.label == SURFACE) & (kappa != 0)
        start, idx = nb
        rows = np.repeat(np.arange(state.N), np.diff(start))
        r = np.hypot(*(state.pos[idx] - state.pos[rows]).T)
        re = self.cfg.st_smooth * self.cfg.d
        keep = surf[rows] & surf[idx] & (r < re)
        w = np.where(keep, 1.0 - r / re, 0.0)
        W = sp.csr_matrix((w, (rows, idx)), shape=(state.N, state.N)) + sp.diags(surf.astype(float))
        tot = np.asarray(W.sum(axis=1)).ravel()
        out = np.where(tot > 0, W @ kappa / np.where(tot > 0, tot, 1.0), 0.0)
        return np.where(surf, out, 0.0)

    def _sps_accel(self, state, nb, x_sps: float):
        """The SPS eddy viscosity's acceleration ``div(nu_t grad u)``, ``nu_t = (sps_cs d)^2 |S|``, on the fluid
        with ``x > x_sps`` (Gotoh, Shibahara and Sakai 2001), from the velocities at ``r^n``."""
        from .kernels import turbulence as tk

        cfg = self.cfg
        pos0, vel0, kind = state.pos, state.vel, state.kind
        rows = (kind == FLUID) & (pos0[:, 0] > x_sps)
        re_lap = cfg.re_lap * cfg.d
        s_abs = tk.strain_rate(vel0, pos0, nb[0], nb[1], re_lap, self.wk, DIM / self.n0_lap, rows)
        nut = (cfg.sps_cs * cfg.d) ** 2 * s_abs
        return tk.eddy_laplacian(vel0, pos0, nb[0], nb[1], re_lap, self.wk, self._lap_coef, nut, rows)

    def _surface_tension(self, state, nb):
        try:
            from .kernels.surface_tension import surface_tension_accel
        except ImportError:
            raise UserError("Surface tension (sigma > 0) needs sim.kernels.surface_tension, which is not "
                            "available in this version; run with --set sigma=0.") from None
        cfg = self.cfg
        return surface_tension_accel(state.pos, state.kind, state.label, state.n, nb[0], nb[1],
                                     cfg.re_n * cfg.d, self.n0, cfg.d, cfg.sigma, cfg.rho,
                                     curvature=cfg.st_curvature, return_kappa=cfg.st_model == "pressure")
