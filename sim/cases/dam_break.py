"""Dam break: a water column of width ``a`` and height ``2a`` collapses in a tank ``4a`` long.

The set-up of Martin and Moyce (1952) and Koshizuka and Oka (1996). The
column stands against the left wall at ``x = 0``; the tank floor is ``y = 0``.
The leading edge (the surge front) is measured two ways, both logged with
each output:

* ``Z`` (:func:`front_position`): the largest ``x`` of a fluid particle within
  ``2 d`` of the floor that is not isolated, plus ``d/2`` (the edge of that
  particle);
* ``Z_cluster`` (:func:`front_position_cluster`): the largest ``x`` of a fluid
  particle with at least 3 other fluid particles closer than ``2 d``, at any
  height and without the half particle: the measure of the side-by-side
  comparison with PySPH's ``dam_break_2d`` example, which sheds spray.

In dimensionless form ``Z = x_front / a`` and ``T = t sqrt(2 g / a)``,
compared with the experiments in :mod:`sim.validation` (the two Martin and
Moyce sets, Koshizuka and Oka's measured front) and :data:`MARTIN_MOYCE`.

References
----------
Martin, J. C. and Moyce, W. J. (1952) An experimental study of the collapse
of liquid columns on a rigid horizontal plane. Phil. Trans. R. Soc. A 244.
Koshizuka, S. and Oka, Y. (1996) Moving-particle semi-implicit method for
fragmentation of incompressible fluid. Nucl. Sci. Eng. 123, 421-434.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import SolverConfig, param
from ..errors import UserError
from ..state import FLUID, ISOLATED
from ..validation import REFERENCES
from .base import CaseSetup, assemble, lattice, tank_wall, tank_walls

#: Martin and Moyce (1952), column height 2a: rows (T = t sqrt(2g/a), Z = x/a);
#: the table of the specification (``sim.validation.REFERENCES["martin_moyce_table"]``)
MARTIN_MOYCE = REFERENCES["martin_moyce_table"].points


@dataclass(frozen=True, kw_only=True)
class Config(SolverConfig):
    a: float = param(0.146, "m", "width of the water column (height 2a, tank 4a)", min=0.0, min_exclusive=True)
    d: float = param(0.0073, "m", "particle diameter (lattice spacing l0)", min=0.0, min_exclusive=True)
    t_end: float = param(0.4, "s", "end time of the run", min=0.0, min_exclusive=True)
    output_dt: float = param(0.01, "s", "interval between snapshots", min=0.0, min_exclusive=True)

    def __post_init__(self):
        super().__post_init__()
        if self.g <= 0:
            raise UserError(f"The dam break needs gravity (g > 0, not {self.g}): the column falls under it "
                            f"and its time scale is sqrt(a / 2g); set g with --set g=9.81.")
        if self.a < 4 * self.d:
            raise UserError(f"The column width a = {self.a} m must be at least 4 particle diameters; "
                            f"lower d (now {self.d} m) or enlarge a.")


def front_position(state, a: float) -> float:
    """The surge front ``x_front`` (m), as defined in the module docstring."""
    d = state.d
    f = (state.kind == FLUID) & (state.label != ISOLATED) & (state.pos[:, 1] < 2 * d)
    if not f.any():
        return float("nan")
    return float(state.pos[f, 0].max() + 0.5 * d)


def front_position_cluster(state, min_neighbours: int = 3, radius: float = 2.0) -> float:
    """The front (m) as the largest ``x`` of a fluid particle with at least
    ``min_neighbours`` other fluid particles closer than ``radius * d``."""
    from ..kernels.neighbours import rightmost_clustered

    f = state.kind == FLUID
    pos = np.ascontiguousarray(state.pos[f], dtype=np.float64)
    if len(pos) <= min_neighbours:
        return float("nan")
    r = radius * state.d * (1.0 - 1e-12)  # strictly closer than radius * d
    i = rightmost_clustered(pos, r * r, int(min_neighbours))
    return float(pos[i, 0]) if i >= 0 else float("nan")


def time_scale(a: float, g: float) -> float:
    """``sqrt(a / (2 g))``: T = t / time_scale."""
    return float(np.sqrt(a / (2.0 * g)))


def build(cfg: Config) -> CaseSetup:
    d, a = cfg.d, cfg.a
    fluid = lattice(0.0, a, 0.0, 2 * a, d)
    walls = tank_walls(0.0, 4 * a, 0.0, 2.5 * a, d)
    state = assemble(fluid, [walls], d)
    nl = 4 * d
    ts = time_scale(a, cfg.g)

    def diagnostics(s) -> dict:
        xf = front_position(s, a)
        return {"front_x": xf, "Z": xf / a, "Z_cluster": front_position_cluster(s) / a, "T": s.t / ts}

    return CaseSetup(state=state, domain=(-nl - d, 4 * a + nl + d, -nl - d, 4 * a),
                     diagnostics=diagnostics, walls=[tank_wall(0.0, 4 * a, 0.0, 2.5 * a, nl)],
                     info={"n_fluid": len(fluid), "n_wall_dummy": len(walls[0])})
