"""What a case hands to the time loop, and the particle geometry shared by cases.

Layout convention: the fluid lattice has spacing ``d`` with centres at
``d/2`` from a wall face; wall particles lie behind the face in ``n_wall``
layers (kind WALL, part of the pressure Poisson equation) and then
``n_dummy`` layers of kind DUMMY (number density only), all at spacing ``d``,
so that a fluid particle at the wall sees a full neighbourhood out to
``(n_wall + n_dummy) d``.
"""

from __future__ import annotations

import contextvars
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..errors import UserError
from ..state import DUMMY, FLUID, WALL, ParticleState


@dataclass
class CaseSetup:
    """The initial state of a case and what the time loop needs to know of it.

    Attributes
    ----------
    state : the initial particles (fluid, wall, dummy).
    domain : (xmin, xmax, ymin, ymax) in m; fluid particles that leave it are
        removed and counted in ``state.removed``.
    diagnostics : optional ``f(state) -> dict`` of case numbers added to each
        line of ``log.jsonl`` (e.g. the dam-break front position).
    info : geometry facts (dimensions, particle counts) written to run.toml.
    history : optional ``f(rows)``, called on ``--resume`` with the
        ``log.jsonl`` rows already written, for diagnostics that look back
        over earlier outputs (the falling-water steady state).
    walls : the solid walls as :class:`sim.io.Wall` polylines, written once
        into the run folder as ``walls.json`` (format in :mod:`sim.io`).
    sink : optional ``f(state) -> mask`` of fluid particles to remove and count
        besides those outside ``domain`` (outflow lines and regions).
    step_hook : optional ``f(state, t_before) -> state`` called after each step
        and the removal (an inflow supplying particles); a pure function of the
        state and the times, so a resumed run continues the same way.
    """

    state: ParticleState
    domain: tuple[float, float, float, float]
    diagnostics: Callable[[ParticleState], dict] | None = None
    info: dict = field(default_factory=dict)
    history: Callable[[list], None] | None = None
    walls: list = field(default_factory=list)
    sink: Callable | None = None
    step_hook: Callable | None = None


#: particles the lattices of the case being built may still make (None: no limit);
#: set by :func:`particle_budget` around a case's ``build``
_BUDGET: contextvars.ContextVar = contextvars.ContextVar("particle_budget", default=None)


@contextmanager
def particle_budget(limit: int):
    """Refuse, in one sentence, a case whose lattices would make more than ``limit``
    particles, before they are allocated (``--set d=1e-6`` would otherwise ask
    for hundreds of GB and end in a MemoryError)."""
    token = _BUDGET.set([int(limit), 0])
    try:
        yield
    finally:
        _BUDGET.reset(token)


def spend_particles(count: float, d: float) -> None:
    """Count ``count`` particles against the budget of :func:`particle_budget`
    before making them (one sentence when over it)."""
    budget = _BUDGET.get()
    if budget is None:
        return
    budget[1] += count
    if budget[1] > budget[0]:
        raise UserError(f"d = {d:g} m makes at least {budget[1]:.3g} particles, more than "
                        f"max_particles = {budget[0]:.3g}; use a larger d, or raise max_particles "
                        f"(about 1.3 GB of memory per million particles).")


def lattice(x0: float, x1: float, y0: float, y1: float, d: float) -> np.ndarray:
    """Centres of a square lattice of spacing ``d`` filling [x0, x1] x [y0, y1].

    The first centre is at (x0 + d/2, y0 + d/2); a centre is kept when its
    cell lies inside the rectangle (to 1e-9 d).
    """
    fx, fy = np.floor((x1 - x0) / d + 1e-9), np.floor((y1 - y0) / d + 1e-9)
    if fx <= 0 or fy <= 0:
        return np.zeros((0, 2))
    spend_particles(float(fx) * float(fy), d)
    return _grid(x0, y0, int(fx), int(fy), d)


def _grid(x0: float, y0: float, nx: int, ny: int, d: float) -> np.ndarray:
    xs = x0 + d * (np.arange(nx) + 0.5)
    ys = y0 + d * (np.arange(ny) + 0.5)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    return np.column_stack([X.ravel(), Y.ravel()])


def tank_walls(x0: float, x1: float, y0: float, y_top: float, d: float, *,
               n_wall: int = 2, n_dummy: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Wall and dummy particles of an open rectangular tank.

    The tank's inner faces are ``x = x0``, ``x = x1`` and ``y = y0``; the side
    walls rise to ``y_top``. Returns (pos (M, 2), kind (M,) int8).
    """
    nl = n_wall + n_dummy
    spend_particles(nl * ((x1 - x0) / d + 2 * (y_top - y0) / d + 2 * nl), d)   # the walls, not the inside
    nx = int(np.floor((x1 - x0) / d + 2 * nl + 1e-9))
    ny = int(np.floor((y_top - y0) / d + nl + 1e-9))
    outer = _grid(x0 - nl * d, y0 - nl * d, nx, ny, d) if nx > 0 and ny > 0 else np.zeros((0, 2))
    dx = np.maximum.reduce([x0 - outer[:, 0], outer[:, 0] - x1, np.zeros(len(outer))])
    dy = np.maximum(y0 - outer[:, 1], 0.0)
    layer = np.floor(np.maximum(dx, dy) / d + 1e-9).astype(int)  # 0 = touching the fluid
    solid = np.maximum(dx, dy) > 0
    pos, layer = outer[solid], layer[solid]
    kind = np.where(layer < n_wall, WALL, DUMMY).astype(np.int8)
    return pos, kind


def tank_wall(x0: float, x1: float, y0: float, y_top: float, thickness: float, name: str = "tank"):
    """The walls of :func:`tank_walls` as one :class:`sim.io.Wall`.

    The face runs down the left inner face ``x = x0``, along the floor
    ``y = y0`` and up the right inner face ``x = x1`` (solid on the right); the
    polygon is the U of the wall and dummy layers, ``thickness`` deep.
    """
    from ..io import Wall

    t = thickness
    face = [(x0, y_top), (x0, y0), (x1, y0), (x1, y_top)]
    poly = [(x0 - t, y_top), (x0 - t, y0 - t), (x1 + t, y0 - t), (x1 + t, y_top),
            (x1, y_top), (x1, y0), (x0, y0), (x0, y_top)]
    return Wall(name=name, face=face, solid="right", thickness=t, polygon=poly)


def assemble(fluid: np.ndarray, walls: list[tuple[np.ndarray, np.ndarray]], d: float,
             fluid_vel: np.ndarray | None = None) -> ParticleState:
    """A ParticleState of fluid particles followed by the given wall groups.

    ``walls`` is a list of (pos, kind) or (pos, kind, vel) tuples; ``vel`` is the
    prescribed velocity of that group (a piston), default zero.
    """
    pos = [np.asarray(fluid, float).reshape(-1, 2)]
    kind = [np.full(len(pos[0]), FLUID, np.int8)]
    vel = [np.zeros_like(pos[0]) if fluid_vel is None else np.broadcast_to(fluid_vel, pos[0].shape)]
    for group in walls:
        p, k = group[0], group[1]
        v = group[2] if len(group) > 2 else (0.0, 0.0)
        pos.append(np.asarray(p, float).reshape(-1, 2))
        kind.append(np.asarray(k, np.int8))
        vel.append(np.broadcast_to(np.asarray(v, float), pos[-1].shape))
    return ParticleState(pos=np.concatenate(pos), vel=np.concatenate(vel).copy(),
                         kind=np.concatenate(kind), d=d)
