"""Particle state: one array per field, with the kind and label codes.

Kind codes (``kind``, int8): ``FLUID = 0``, ``WALL = 1`` (walls that take part
in the pressure Poisson equation), ``DUMMY = 2`` (behind the walls; they count
in the number density only). Wall and dummy particles move with their own
prescribed velocity ``vel`` (zero for fixed walls; a piston such as the rising
tank bottom of the falling-water case has a constant non-zero one).

Label codes (``label``, int8): ``BULK = 0``, ``SURFACE = 1``, ``ISOLATED = 2``
for fluid particles and ``NONFLUID = -1`` for walls and dummies.

Isolation bookkeeping: ``iso_age`` (s) is the time since a particle became
isolated (0 when it is not); ``iso_t0`` (s) and ``iso_pos`` (m) are the time
and place where it became isolated (NaN when it is not isolated).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

FLUID, WALL, DUMMY = 0, 1, 2
BULK, SURFACE, ISOLATED, NONFLUID = 0, 1, 2, -1
KIND_NAMES = {FLUID: "fluid", WALL: "wall", DUMMY: "dummy"}
LABEL_NAMES = {BULK: "bulk", SURFACE: "surface", ISOLATED: "isolated", NONFLUID: "nonfluid"}

#: per-particle arrays, in snapshot order, with their dtype and trailing shape
PER_PARTICLE = {
    "id": (np.int64, ()),
    "pos": (np.float64, (2,)),
    "vel": (np.float64, (2,)),
    "p": (np.float64, ()),
    "p_ppe": (np.float64, ()),
    "n": (np.float64, ()),
    "kind": (np.int8, ()),
    "label": (np.int8, ()),
    "iso_age": (np.float64, ()),
    "iso_t0": (np.float64, ()),
    "iso_pos": (np.float64, (2,)),
}


@dataclass
class ParticleState:
    """All particles of a 2D run (fluid, wall and dummy) at one time.

    Attributes
    ----------
    pos, vel : (N, 2) float64, m and m/s.
    p : (N,) float64, Pa.  n : (N,) float64, particle number density.
    p_ppe : (N,) float64, Pa: the last pressure solve before negative values
        were clipped (the warm start of the next solve); ``p`` elsewhere.
    kind, label : (N,) int8 codes (module docstring).
    id : (N,) int64, stable over the run.
    iso_age, iso_t0 : (N,) float64 s;  iso_pos : (N, 2) float64 m.
    t : simulated time (s);  step : step count;  d : particle diameter (m).
    removed : number of fluid particles removed so far (left the domain).
    """

    pos: np.ndarray
    vel: np.ndarray
    kind: np.ndarray
    d: float
    p: np.ndarray = None
    p_ppe: np.ndarray = None
    n: np.ndarray = None
    label: np.ndarray = None
    id: np.ndarray = None
    iso_age: np.ndarray = None
    iso_t0: np.ndarray = None
    iso_pos: np.ndarray = None
    t: float = 0.0
    step: int = 0
    removed: int = 0
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        self.pos = np.ascontiguousarray(self.pos, dtype=np.float64).reshape(-1, 2)
        N = len(self.pos)
        self.vel = np.ascontiguousarray(self.vel, dtype=np.float64).reshape(N, 2)
        self.kind = np.ascontiguousarray(self.kind, dtype=np.int8).reshape(N)
        if self.p is None:
            self.p = np.zeros(N)
        if self.p_ppe is None:
            self.p_ppe = np.array(self.p, dtype=np.float64, copy=True)
        if self.n is None:
            self.n = np.zeros(N)
        if self.label is None:
            self.label = np.where(self.kind == FLUID, BULK, NONFLUID).astype(np.int8)
        if self.id is None:
            self.id = np.arange(N, dtype=np.int64)
        if self.iso_age is None:
            self.iso_age = np.zeros(N)
        if self.iso_t0 is None:
            self.iso_t0 = np.full(N, np.nan)
        if self.iso_pos is None:
            self.iso_pos = np.full((N, 2), np.nan)
        for name, (dtype, shape) in PER_PARTICLE.items():
            arr = np.ascontiguousarray(getattr(self, name), dtype=dtype)
            if arr.shape != (N, *shape):
                raise ValueError(f"field {name} has shape {arr.shape}, expected {(N, *shape)}")
            setattr(self, name, arr)

    @property
    def N(self) -> int:
        return len(self.pos)

    @property
    def n_fluid(self) -> int:
        return int(np.count_nonzero(self.kind == FLUID))

    def subset(self, keep: np.ndarray) -> "ParticleState":
        """A new state with only the particles where ``keep`` is true."""
        kw = {name: getattr(self, name)[keep] for name in PER_PARTICLE}
        return ParticleState(d=self.d, t=self.t, step=self.step, removed=self.removed,
                             extra=dict(self.extra), **kw)

    def copy(self, into: "ParticleState | None" = None) -> "ParticleState":
        """A copy of the state; written into the arrays of ``into`` when it holds as many particles.

        Reusing the arrays of an earlier copy skips the allocations: a
        15.6k-particle state copies in 0.13 ms into them against 0.7-1.6 ms
        into new ones (arrays of 250 kB come from fresh pages each time).
        """
        if into is None or into is self or into.N != self.N:
            kw = {name: getattr(self, name).copy() for name in PER_PARTICLE}
            return ParticleState(d=self.d, t=self.t, step=self.step, removed=self.removed,
                                 extra=dict(self.extra), **kw)
        for name in PER_PARTICLE:
            np.copyto(getattr(into, name), getattr(self, name))
        into.d, into.t, into.step, into.removed, into.extra = self.d, self.t, self.step, self.removed, dict(self.extra)
        return into

    def is_finite(self) -> bool:
        return bool(np.isfinite(self.pos).all() and np.isfinite(self.vel).all()
                    and np.isfinite(self.p).all())
