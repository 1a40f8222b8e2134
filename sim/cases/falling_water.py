"""Falling water: a constant discharge over a standard (WES) overflow crest into a free fall.

The scene of Gotoh et al. (2003), in the vertical plane
(x horizontal toward the fall, y up, origin at the outflow level below the
crest apex):

* An upstream tank of length ``L`` (``tank_length``, rounded to a whole number
  of particles) between a vertical left wall and the vertical upstream face of
  the weir. Its bottom is a piston (``n_wall`` wall + ``n_dummy`` dummy
  layers, prescribed velocity ``(0, V)``) that rises at ``V = q / L``, so the
  tank delivers the unit discharge ``q`` (m^2/s). The piston starts
  ``tank_depth`` below the apex; the water starts at rest at ``level0 H_d``
  above the apex, filling the tank and the upstream quadrant of the crest up
  to the apex.
* The crest follows the U.S. Army Corps of Engineers Waterways Experiment
  Station (WES) standard overflow shape for a vertical upstream face, with
  ``x`` from the apex and ``Y`` measured DOWN from it:

  - downstream of the apex, ``x^1.85 = 2 H_d^0.85 Y`` for
    ``0 <= x <= crest_end H_d``;
  - upstream, the three tangent circular arcs of the WES upstream quadrant,
    radii ``0.5 H_d``, ``0.2 H_d`` and ``0.04 H_d``, from the apex to
    ``x = -0.175 H_d``, ``-0.276 H_d`` and the vertical upstream face at
    ``x = -0.2818 H_d`` (the tangency point ``Y = 0.136 H_d`` follows from the
    arcs; it is computed, not typed in);
  - below ``x = crest_end H_d`` the weir face drops vertically to the outflow
    level, so the water leaves the crest as a free nappe with air on both
    sides (front = upper surface, back = lower surface).

  The curves are approximated by straight wall segments (chords) no longer
  than ``seg_len d``; the chord error is ``l^2 kappa / 8`` (below ``d/10`` for
  the defaults, ``tests/test_falling_water.py`` measures it).
* Wall particles lie behind the crest face in layers at normal offsets
  ``(k + 1/2) d``, ``k = 0 .. n_wall + n_dummy - 1`` (the layout of
  :mod:`sim.cases.base`), each layer resampled at an arc-length spacing of
  about ``d`` with a particle on each of its sharp corners. The layers are the miter offsets of the face polyline, cut
  where they fold (inside the small upstream arcs and the corner at
  ``crest_end``): a point is kept only when its distance to the face equals its
  layer offset, i.e. the layers are level sets of the distance to the face.
* The ``domain`` box: fluid below the outflow level ``y = 0``, beyond the
  downstream edge ``x = x_out`` or left of the tank is removed and counted by
  the time loop.
* With ``pool = "basin"`` the nappe lands in a plunge pool instead (below).

Design head. The WES crest is designed for the head ``H_d`` at which its
discharge is ``q = C_d H_d^1.5``; ``C_d = 2.22 m^0.5/s`` is the design
discharge coefficient of a high WES overflow crest with a vertical upstream
face (4.03 ft^0.5/s; USACE Hydraulic Design Criteria sheets 111-3 and 122-1,
USBR *Design of Small Dams* fig. 9-23 give C = 4.0 to 4.1 ft^0.5/s at the
design head), so ``q = 0.05 m^2/s`` gives ``H_d = (q / C_d)^(2/3) = 0.0797 m``.

Why these dimensions (the paper gives only ``q``, ``d``, ``dt`` and the
particle counts): at ``d = 0.5 cm`` (preset ``paper``) a
tank 0.80 m long and 0.40 m deep below the apex holds 15,360 fluid particles,
close to the paper's 26,958 - 11,775 = 15,183; the piston then rises at
6.25 cm/s and can run for ``(tank_depth - 1.5 H_d) / V = 4.48 s`` before it
nears the crest. The paper's wall count (11,775 at d = 0.5 cm is 0.29 m^2 of
wall material) implies solid-filled wall blocks; here the walls have the 2 +
2 layers that the kernels (radius <= 4 d) can see, so the total count is
lower (``tests/test_falling_water.py`` states how much). The fall is 0.6 m
(apex to outflow level). Where the nappe breaks up in this 2D model is set
by the resolution, not by physics: the sheet (thickness ``q / U``) parts
where it has thinned to a few particle diameters. At ``d = 1 cm`` (preset
``quick``) the breakup point lies 0.33 m below the tank level, where ``q /
U_s = 2.0 d``; at ``d = 0.5 cm`` (preset ``paper``) the intact sheet ends
0.62 m below it, 14 cm above the outflow level, where ``q / U_s = 3.1 d``
(the removal at the outflow level may take part there); with a 1.2 m fall
at ``d = 1 cm`` the intact sheet ended at the same distance along the jet
as with 0.6 m. A 2D sheet has no capillary instability and the solver
sheds no particles by noise; the paper's breakup "right after the crest"
is not reproduced at its resolution. Overflow nappes of this discharge do break up, but further
down: Horeni's (1956) break-up length of overflow nappes, ``L_b ~ 6
q^0.32`` (SI, as quoted in the literature on free-falling jets), is 2.3 m
for ``q = 0.05 m^2/s``, four times this fall. Reynolds number ``q / nu =
5.0e4`` (the paper's 5.11e4 corresponds to ``nu = 0.978e-6``).

Measured, laminar (``--set Tu=0``; the turbulence model came later and its
figures follow below), preset ``quick`` (3 s, 6,091 steps, 50-53 s of wall time on 2
cores; ``tests/test_falling_water_run.py`` runs a coarser, shorter scene):
steady from 1.4 s; the discharge over the crest, counted from particles
crossing ``x = 0``, is 0.0499 m^2/s over [1.5, 3] s (-0.1 %; 0.0495-0.0501
in runs of the same preset with earlier solver settings); the head settles
at 0.089 +- 0.0015 m = 1.11 H_d, so the discharge coefficient of the crest
at d = 1 cm is q / H^1.5 = 1.89 m^0.5/s against the WES 2.22; fluid plus
removed particles stay at the initial 2,864; no fluid particle is faster
than 3.75 m/s (free fall from the tank level: 3.8 m/s); breakup point
(0.235, 0.337) m from 27 isolations in 12 events. The flow is chaotic at
the particle scale: three runs that differ only by rounding (solver
changes that sum the same terms in another order) gave 20, 13 and 27
isolations in events and breakup points (0.224, 0.349), (0.241, 0.316)
(the intact sheet's tip: 13 is under the 20 that the events need) and
(0.235, 0.337) m, within 3.4 cm (3.4 d) of each other, and the same
discharge within 0.2 %. Preset ``paper`` (3 s, 60,195 steps): 1,504 s of
wall time, 8.4 min per simulated second (9.2, 8.3 and 7.6 min for the
first, second and third second: 27.5, 24.8 and 22.6 ms a step as the tank
drains from 17.3k to 12.2k particles; 1,615 s, bit for bit the same run,
before the viscous term joined the classification pass); 0.0499 m^2/s over [1.5, 3] s (-0.2 %;
0.0514 with the Jacobi-preconditioned solver), head 0.085 +- 0.0024 m
(the long tank sloshes; steady from 2.65 s), 15,261 fluid = 10,183 left +
5,078 removed; 11 isolations in 5 events in [1.5, 3] s, so
``breakup.json`` comes from the intact sheet's tip (:mod:`sim.breakup`),
(0.306, 0.134) m, 13 cm above the outflow level.

Solver default changed for this scene: ``sigma = 0.0728 N/m`` (water at
20 C; the paper's eq. (1) has surface tension). The solver's collision
distance of 0.8 d (:class:`sim.config.SolverConfig`) was first chosen here:
in the thin nappe and the crest's free surface, particle pairs close to
0.5-0.6 d and the pressure equation then gives 6e4 to 1e5 Pa between them,
kicking particles to 5-10 m/s in one step (and the Courant bound then cuts
the step tenfold); with the collision model acting from 0.8 d no step of the
quick preset changed a particle's velocity by more than 2 m/s over 0.28 to
0.45 s (Koshizuka's 0.5 d: 4 m/s after five steps).

Turbulence of the approach flow (``Tu``). A laminar 2D solver carries no
turbulence, and the real overflow's turbulence is what breaks a nappe
early (Ervine and Falvey 1987: the breakup length of a free jet falls as
its issuance turbulence intensity rises). ``Tu`` is that intensity,
``u' / U_c`` per velocity component at the crest, ``U_c = (g q)^(1/3)``;
with ``Tu > 0`` the solver adds the sub-particle-scale eddy viscosity of
Gotoh, Shibahara and Sakai (2001) and a solenoidal synthetic-eddy forcing
with Ornstein-Uhlenbeck time correlation (:mod:`sim.kernels.turbulence`) in
the region of :meth:`Config.turbulence_forcing`: the top of the tank from
``2 H_d`` upstream of the weir face and ``1 H_d`` below the apex, over the
crest to its edge, where the nappe leaves with the fluctuations it carries.
A noise without a physical scale would not do: the forcing's intensity, its
integral length (``0.5 H_d``) and time (``L / U_c``) are those of the
approach flow. ``Tu = 0`` (and the ``paper_ko`` preset) is the laminar run,
the same to the last bit as before the model existed
(``tests/test_turbulence.py``). The default 1.5 % is the middle of the
0-3 % that Ervine, Falvey and Withers (1997) give for free overfalls; jets
from nozzles reach 8 % (Ervine and Falvey 1987). The published breakup
length of a rectangular jet with that intensity, ``L_b = B_i F_i^2 0.85 /
(Tu F_i^2)^0.82`` (Castillo, Carrillo and Blázquez 2015; ``B_i`` = the
critical depth 6.3 cm, ``F_i = 1``), is 1.7 m, three times this fall;
``gallery/breakup_vs_tu.py`` sets the runs beside it.

Measured, preset ``quick`` (3 s, ``gallery/breakup_vs_tu.py``, 9-12 min a
run on 2 cores under a load of 7-13), window [1.5, 3] s, Tu = 0, 0.5, 1.5,
3 and 8 %: isolations in events 21, 14, 14, 11 and 29; breakup point by
events at 0 and 8 % (x_fws 0.355 and 0.328 m), by the intact tip at 0.5-3 %
(0.435, 0.395, 0.428 m); discharge over the crest -0.4, -0.5, -0.4, +0.1,
-1.5 % of q; fluid plus removed exact in every run. The Castillo law gives
4.2, 1.7, 0.96 and 0.43 m for 0.5-8 %. At d = 1 cm the sheet parts by
resolution, 0.33-0.44 m along the jet, whatever Tu: the velocity over the
apex averaged over boxes of L x L already fluctuates by 6.4 % (x) and 7.4 %
(y) of U_c at Tu = 0 (particle-scale disorder and the tank's sloshing),
and the forcing adds in quadrature about Tu U_c (1.2 Tu at 3 %, 0.7-0.9 Tu
at 8 %), so the physical range 0-3 % is buried under the laminar model's
own fluctuations; only 8 % shows, with more events than the spread of the
laminar runs (13-27 in variants that differ by rounding). Preset
``paper`` at Tu = 1.5 %, stopped at 2.2 s (4,946 s of wall time under that
load): over [1.5, 2.2] s 2 isolations in 1 event, so the breakup point is
the intact tip, (0.314, 0.131) m (the laminar run's over [1.5, 3] s:
(0.306, 0.134) m), discharge +2.7 % (the long tank is not steady before
2.65 s), mass exact. The same state at 1.61 s resumed at Tu = 8 % to 2.18
s: over [1.8, 2.18] s 2 isolations in 1 event, tip (0.281, 0.208) m, 7 cm
higher than at 1.5 % over the same window, discharge +9.3 % against +11.9 %
at 1.5 % (the same sloshing). A defensible Tu does not break the 2D sheet
at d = 0.5 cm: a 2D sheet has no spanwise instability, and at Tu <= 3 %
the law itself puts the breakup 1-4 m down, beyond this 0.6 m fall. Cost, side by side from the
same state (``benchmarks/bench_turbulence.py``, alternating blocks of
steps; the load made single blocks differ by 0.6-1.6x): quick preset at
t = 2 s 1.13x the wall time per simulated second, the model's kernels 9-10
% of the forced steps; paper preset at t = 0.68 s (16.9k particles) 1.07x,
kernels 12 %.

The breakup point of ``breakup.json`` at ``Tu > 0`` comes from the
sub-particle nappe model (:mod:`sim.nappe`, ``nappe.json``; written at the
end of the run): the particles resolve the nappe's issuance at the crest
edge and its mean trajectory, and the published laws give the spread and
aeration of its faces, the end of its non-aerated core (the breakup length
of Castillo et al. 2015, measured from the crest edge) and the spray it
sheds, so that the breakup length follows Tu as the law does (``Tu^-0.82``)
instead of the particle-scale noise above. The particles' own estimate stays
in ``breakup.json`` (``resolved``); the measurements above and below are
that estimate's (before the nappe model, and before the estimator weighted
the events' mean and the intact tip continuously instead of switching at 20
isolations). The table of the model against Tu is in ``docs/nappe-model.md``.

Why the default Tu sheds no drops from the paper preset's nappe: turbulence
breaks a free surface into drops only where its kinetic energy beats the
surface's stabilising forces (Brocchini and Peregrine 2001); in a falling
sheet gravity does not hold the surface, so surface tension decides, through
the Weber number of the eddies ``We = rho q'^2 L / (2 sigma)`` (``q'^2 = 2
u'^2`` in the plane, ``L`` the integral length). With ``L = 0.5 H_d = 4
cm`` and ``u' = Tu U_c``: We = 0.08 at the default 1.5 %, 0.31 at 3 %, 2.2 at
8 %, and 1 at Tu = 5.4 %; smaller eddies carry less energy against a
stronger capillary pressure. So at approach-flow intensities measured on
overfalls (0-3 %) the nappe leaves the crest with a connected surface, as
Horeni's and Castillo et al.'s break-up lengths (1.7-2.3 m, beyond this
0.6 m fall) also say; a Tu that shed drops right below the crest would be
three to four times the measured values. Measured at the paper preset over
[1.5, 3] s (``gallery/breakup_vs_tu.py --preset paper``): at Tu = 0, 1.5 and
3 % the nappe sheds 12, 11 and 4 isolated particles (6, 5 and 2 events,
from the particle-scale roughness of its underside) and reaches the outflow
level whole; at 8 % (We = 2.2) 22 in 9 events, their mean 0.22 m along the
jet. The default's shedding is intermittent: the same run continued to
4.48 s sheds 21 in 9 events over [2.5, 4] s.

Discharge over the crest and the tank's storage (:func:`discharge_budget`):
the piston supplies exactly ``q``, so a window's crest discharge above or
below ``q`` is water the tank releases or stores while its level moves. The
paper preset's tank (0.8 m long) sloshes with a period near 1 s (its first
mode, ``2 L / sqrt(g L / pi)`` = 1.0 s in deep water) and settles over a
time ``L / (dq / dH) = 2 L H / (3 q)`` = 0.9 s, so the mean over [1.5, 3] s
carries a storage term of a few per cent that differs between runs that
differ only at the solver's tolerance (laminar: -0.2 % with one CG
preconditioner, +2.8 % with another). The crest's own behaviour is its rating ``q_crest / H^1.5``
at the mean head, which the run's summary prints beside the storage term.

Preset ``paper_ko``: the paper preset with the MPS of the paper's time
(Koshizuka and Oka 1996) and the paper's eq. (1): weight ``re / r - 1``,
the standard gradient with the minimum-pressure shift, the density-only PPE
source, walls as PPE unknowns, the collision model at 0.5 d, no pair
repulsion, no forcing (``Tu = 0``) but the SPS eddy viscosity that eq. (1)'s
``nu`` stands for (``sps = "on"``: Gotoh, Shibahara and Sakai 2001,
Smagorinsky constant ``sps_cs``), and Koshizuka and Oka's free surface for
the pressure: every particle with ``n* < beta n0`` is a Dirichlet particle
(``free_surface = "density"``), while the surface label on which the
surface tension acts and which the pictures draw keeps Gotoh et al.'s
asymmetry test, as the paper has it (one particle thick: 61 surface
particles at 0.02 s at d = 1 cm, against 345 when the asymmetry test is
dropped everywhere; ``tests/test_turbulence.py``). Koshizuka and Oka's set
for the pressure is what makes the scheme run: with the label as the
Dirichlet set (``free_surface = "label"``) the particles just under the
surface with a density deficit stay unknowns, the density-only source gives
them large negative pressures (clipped to 0) next to the hydrostatic ones,
and the water is thrown out within 0.02 s (speeds of tens of m/s).

Measured at the quick dimensions (d = 1 cm, ``--set preset=paper_ko --set
d=0.01 --set tank_length=0.5 --set tank_depth=0.5 --set dt_max=5e-4``, 3 s,
6,198 steps, 141 s at a load of 5): crest discharge 0.0497 m^2/s over [1.5,
3] s (-0.7 %), steady from 2.58 s; 43 isolations in 19 events in [1.5, 3]
s; breakup point (0.208, 0.385) m, 0.215 m below the apex (the upper third
of the 0.6 m fall), U_s = 2.38 m/s, 64.8 deg, x_fws = 0.339 m. With the
asymmetry test dropped for the labels too (the preset before, no eddy
viscosity): 85 isolations in 34 events, (0.235, 0.348) m, x_fws = 0.388 m;
at d = 0.5 cm, 3 s (60,195 steps, 2,960 s): 602 isolations in 225 events,
(0.207, 0.450) m, 0.15 m below the apex, x_fws = 0.318 m. This is the
paper's picture (its Fig. 4: the jet breaks right after the crest, the
film is limited to just below it): a nappe that sheds drops from its upper
part. What sheds them is the scheme's pressure noise at the free surface
(the tank's surface sheds isolated particles too, which a laminar overflow
does not), not a physical instability; the stabilised default keeps the
sheet whole over this fall, as Horeni's and Castillo et al.'s break-up
lengths (2.3 m and more at Tu < 3 %) say it should.

Plunge pool (``pool = "basin"``, presets ``quick_pool`` and ``paper_pool``).
The weir's downstream face goes on down to a floor ``pool_depth`` below the
outflow level; ``pool_length`` downstream of the face a sill rises
``sill_height`` above the floor with a crest ``sill_width`` long. The face,
the floor and the sill are one wall polyline with the crest's ``n_wall +
n_dummy`` layers (:func:`sim.polyline.face_layers`), so the corners hold particles as the
crest's do. The pool starts full to the sill's crest with water at rest; the
water that passes the sill's downstream edge is removed and counted (the
domain ends there, and reaches below the floor), so the pool drains over a
free overfall and its level settles near the sill's crest plus the critical
depth ``h_c = (q^2 / g)^(1/3)`` (6.3 cm for q = 0.05 m^2/s; the reference
level ``pool_level`` of ``run.toml``, :func:`pool_geometry`). The
parameters are checked at once: the sill must lie beyond where the nappe
meets the pool (:func:`nappe_landing_x`, free fall from the crest's edge)
by ``h_c + 2 d``, and the pool must stay below the crest's edge. The mist's
pool splash classes (:mod:`sim.mist.sources`) and the breakup point's
splash count (:mod:`sim.breakup`) take their band from ``pool_level``;
the log's ``pool_level`` is the measured level (:func:`pool_level`).
Measured, preset ``quick_pool`` (3 s, 3,764 fluid particles, 6,125 steps,
246 s of wall time at a load of 6-8): discharge over the crest 0.0495
m^2/s over [1.5, 3] s (-0.9 %); fluid plus removed 3,764 in every frame;
outflow over the sill 0.0481 m^2/s over [2, 3] s; pool level 0.065 +-
0.007 m above the sill's crest over [1.5, 3] s, 1.03 h_c (a still pool
over a broad crest would stand at 1.5 h_c; the plunging jet's wall jet
reaches the sill with its momentum, and a pool 0.6 m long does not calm
it); steady from 2.54 s; the breakup point is the intact sheet's tip
(0.266, 0.260) m (13 isolations in 5 events above the pool), and the
pool's 75 splash isolations (2 events) are counted apart (with the jet's,
they would make 22 isolations in 9 events, enough for the events' mean,
and move the point to (0.296, 0.285) m).

Diagnostics logged with each frame (:func:`make_diagnostics`): ``q_crest``,
the unit discharge through the vertical line ``x = 0`` over the apex,
estimated from the particles in the strip ``|x| < q_strip d / 2``: each
particle stands for the area ``d^2``, so ``int u dy = (1 / w) int int_strip
u dA ~ sum_strip u_i d^2 / w`` with ``w = q_strip d``; ``head``, the water
level above the apex in the middle half of the tank (the median height of
its surface particles plus ``d/2``); ``n_fluid``; ``steady``, whether the
head has settled and the outflow carries ``q`` over the last second
(:func:`steady_flags`; the run's summary says from when it holds to the
end, measured on the quick preset: from 1.4-1.5 s). The exact
time-mean discharge between frames, from particles crossing ``x = 0``, is
:func:`crest_discharge`.

References
----------
H. Gotoh, M. Hashimoto, H. Ikari and T. Sakai, Postprocessor of particle
method for visual expression of falling water, Proc. Hydraulic Eng. JSCE
(2003).
H. Gotoh, T. Shibahara and T. Sakai, Sub-particle-scale turbulence model for
the MPS method, Comput. Fluid Dyn. J. 9(4) (2001) 339-347.
D. A. Ervine and H. T. Falvey, Behaviour of turbulent water jets in the
atmosphere and in plunge pools, Proc. Instn Civ. Engrs 83(2) (1987) 295-314.
D. A. Ervine, H. T. Falvey and W. Withers, Pressure fluctuations on plunge
pool floors, J. Hydraul. Res. 35(2) (1997) 257-279.
L. G. Castillo, J. M. Carrillo and A. Blázquez, Plunge pool dynamic
pressures: a temporal analysis in the nappe flow case, J. Hydraul. Res.
53(1) (2015) 101-118.
I. Nezu and H. Nakagawa, Turbulence in open-channel flows, IAHR Monograph,
Balkema (1993).
M. Brocchini and D. H. Peregrine, The dynamics of strong turbulence at free
surfaces. Part 1. Description, J. Fluid Mech. 449 (2001) 225-254.
S. Koshizuka and Y. Oka, Moving-particle semi-implicit method for
fragmentation of incompressible fluid, Nucl. Sci. Eng. 123 (1996) 421-434.
U.S. Army Corps of Engineers, Hydraulic Design Criteria, sheets 111-2/1 to
111-3 (WES standard spillway shapes) and 122-1 (discharge coefficients).
U.S. Bureau of Reclamation, Design of Small Dams, 3rd ed. (1987), ch. 9.
F. M. Henderson, Open Channel Flow, Macmillan (1966), ch. 2 and 6 (critical
depth, specific energy, broad- and sharp-crested weirs, Rehbock's formula).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import SolverConfig, param
from ..errors import UserError
from ..polyline import face_layers, inside_polygon, segment_distance
from ..state import DUMMY, FLUID, ISOLATED, SURFACE, WALL
from .base import CaseSetup, assemble, lattice, spend_particles

#: default turbulence intensity of the flow over the crest: the middle of the 0-3 % that Ervine, Falvey and
#: Withers (1997) give for free overfalls (Ervine and Falvey 1987 measured 0.3-8 % on jets from nozzles)
TU_DEFAULT = 0.015

#: kinds of landing of the nappe (``Config.pool``)
POOL_KINDS = ("none", "basin")

#: WES upstream quadrant for a vertical upstream face: (radius, x at the arc's upstream end), in H_d
WES_ARCS = ((0.5, -0.175), (0.2, -0.276), (0.04, None))  # the last arc ends at the vertical tangent


@dataclass(frozen=True, kw_only=True)
class Config(SolverConfig):
    preset: str = param("quick", "", "parameter preset applied under TOML/--set values",
                        choices=("quick", "paper", "paper_ko", "quick_pool", "paper_pool", "custom"))
    q: float = param(0.05, "m^2/s", "unit-width discharge supplied by the piston", min=0.0, min_exclusive=True)
    C_d: float = param(2.22, "m^0.5/s", "WES design discharge coefficient, q = C_d H_d^1.5",
                       min=0.0, min_exclusive=True)
    H_d: float = param(0.0, "m", "design head of the crest (0: from q = C_d H_d^1.5)", min=0.0)
    tank_length: float = param(0.5, "m", "length of the upstream tank (piston width)",
                               min=0.0, min_exclusive=True)
    tank_depth: float = param(0.5, "m", "initial depth of the piston's top face below the apex",
                              min=0.0, min_exclusive=True)
    level0: float = param(1.0, "H_d", "initial water level above the apex", min=0.0)
    crest_end: float = param(1.0, "H_d", "length of the WES downstream curve before the vertical drop",
                             min=0.0, min_exclusive=True)
    fall_height: float = param(0.6, "m", "height of the apex above the outflow level",
                               min=0.0, min_exclusive=True)
    x_out: float = param(0.8, "m", "downstream edge of the domain, from the apex", min=0.0, min_exclusive=True)
    freeboard: float = param(3.0, "H_d", "height of the left tank wall above the apex", min=0.0,
                             min_exclusive=True)
    seg_len: float = param(1.0, "d", "longest straight wall segment of the crest polyline",
                           min=0.0, min_exclusive=True, max=4.0)
    n_wall: int = param(2, "", "wall particle layers (in the pressure equation)", min=1)
    n_dummy: int = param(2, "", "dummy particle layers behind them", min=0)
    q_strip: float = param(2.0, "d", "width of the strip over the apex that estimates q_crest",
                           min=0.0, min_exclusive=True)
    piston_margin: float = param(1.5, "H_d", "closest approach of the piston to the apex at t_end", min=0.0)
    breakup_t0: float = param(0.0, "s", "start of the averaging window of breakup.json (0: t_end / 2)", min=0.0)
    pool: str = param("none", "", "where the nappe lands: none (removed at the outflow level y = 0) or "
                      "basin (a plunge pool drained over a sill)", choices=POOL_KINDS)
    pool_depth: float = param(0.15, "m", "plunge pool: depth of its floor below the outflow level y = 0",
                              min=0.0, min_exclusive=True)
    pool_length: float = param(0.60, "m", "plunge pool: distance from the weir's downstream face to the sill",
                               min=0.0, min_exclusive=True)
    sill_height: float = param(0.15, "m", "plunge pool: height of the sill's crest above the pool floor",
                               min=0.0, min_exclusive=True)
    sill_width: float = param(0.06, "m", "plunge pool: length of the sill's crest along the flow; water "
                              "beyond its downstream edge is removed", min=0.0, min_exclusive=True)
    # solver defaults that suit this scene (the quick preset)
    d: float = param(0.01, "m", "particle diameter (lattice spacing l0)", min=0.0, min_exclusive=True)
    t_end: float = param(3.0, "s", "end time of the run", min=0.0, min_exclusive=True)
    output_dt: float = param(0.02, "s", "interval between snapshots", min=0.0, min_exclusive=True)
    dt_max: float = param(5e-4, "s", "largest time step", min=0.0, min_exclusive=True)
    sigma: float = param(0.0728, "N/m", "surface tension coefficient (0: not computed)", min=0.0)
    Tu: float = param(TU_DEFAULT, "", "turbulence intensity u'/U_c of the flow over the crest (0: laminar)",
                      min=0.0, max=0.5)
    tu_length: float = param(0.5, "H_d", "integral length of the approach-flow turbulence",
                             min=0.0, min_exclusive=True)
    tu_upstream: float = param(2.0, "H_d", "forcing region: from this far upstream of the weir face", min=0.0)
    tu_depth: float = param(1.0, "H_d", "forcing region: down to this depth below the apex",
                            min=0.0, min_exclusive=True)

    def turbulence_forcing(self) -> dict:
        """The approach flow's forcing region (:meth:`sim.config.SolverConfig.turbulence_forcing`).

        Reference velocity ``U_c = (g q)^(1/3)``, the mean velocity at the
        critical depth ``h_c = (q^2 / g)^(1/3)`` over the crest (0.79 m/s
        for q = 0.05 m^2/s): ``Tu`` is the intensity at the jet's issuance,
        as the free-jet literature defines it (Ervine and Falvey 1987).
        Integral length ``L = tu_length H_d`` (0.5 H_d, about half the flow
        depth over the crest: near the free surface of open-channel flow the
        streamwise integral scale is of the order of the depth, Nezu and
        Nakagawa 1993), integral time ``T = L / U_c`` (eddies swept past a
        fixed point, Taylor's hypothesis). Region: ``x > x_u - tu_upstream
        H_d`` and ``y > y_apex - tu_depth H_d`` with smoothstep ramps of
        width ``L``, up to the crest's edge ``x = crest_end H_d``, where the
        water leaves the wall; beyond it the nappe carries the fluctuations
        it got, and the SPS viscosity acts from the region's start on.
        """
        geo_hd = design_head(self)
        arcs, (x_u, _) = wes_upstream_arcs(geo_hd)
        U = (self.g * self.q) ** (1.0 / 3.0) if self.g > 0 else self.q / geo_hd
        L = self.tu_length * geo_hd
        x_a = x_u - self.tu_upstream * geo_hd
        y_b = self.fall_height - self.tu_depth * geo_hd
        x_cut = self.crest_end * geo_hd
        top = self.fall_height + 3.0 * geo_hd
        return {"U": U, "length": L, "time": L / U, "x_a": x_a, "y_b": y_b, "ramp": L, "x_cut": x_cut,
                "box": (x_a, x_cut + L, y_b, top), "x_sps": x_a}

    def __post_init__(self):
        super().__post_init__()
        hd = design_head(self)
        if hd < 3 * self.d:
            raise UserError(f"The design head H_d = {hd:.4g} m is under 3 particle diameters; "
                            f"lower d (now {self.d} m) or raise q.")
        if self.tank_length < 4 * self.d:
            raise UserError(f"tank_length = {self.tank_length} m is under 4 particle diameters; enlarge it.")
        if self.fall_height <= self.tank_depth + 2 * (self.n_wall + self.n_dummy) * self.d:
            raise UserError(f"fall_height = {self.fall_height} m must exceed tank_depth = {self.tank_depth} m "
                            f"plus the piston's layers, so that the tank lies above the outflow level; "
                            f"raise fall_height or lower tank_depth.")
        travel = self.q / self.tank_length * self.t_end
        room = self.tank_depth - self.piston_margin * hd
        if travel > room:
            raise UserError(f"The piston would rise {travel:.3g} m by t_end = {self.t_end} s, more than the "
                            f"{max(room, 0):.3g} m the tank allows; raise tank_depth or tank_length, "
                            f"or shorten t_end.")
        if self.breakup_t0 >= self.t_end:
            raise UserError(f"breakup_t0 = {self.breakup_t0} s must come before t_end = {self.t_end} s; "
                            f"lower it (0 takes the second half of the run).")
        if self.x_out <= self.crest_end * hd + 4 * self.d:
            raise UserError(f"x_out = {self.x_out} m must lie beyond the crest's edge; raise it.")
        if self.pool != "none":
            _check_pool(self, hd)


def _check_pool(cfg, hd: float) -> None:
    """The plunge pool's parameters: one sentence for each way they can fail (``Config.__post_init__``)."""
    d = cfg.d
    for name in ("pool_depth", "sill_height"):
        if getattr(cfg, name) < 2 * d:
            raise UserError(f"{name} = {getattr(cfg, name)} m is under 2 particle diameters "
                            f"(d = {d} m); raise it to at least {2 * d:g} m.")
    nl = cfg.n_wall + cfg.n_dummy
    if cfg.sill_width < nl * d - 1e-12:
        raise UserError(f"sill_width = {cfg.sill_width} m is thinner than the sill's {nl} wall layers "
                        f"({nl * d:g} m at d = {d} m); raise it to at least {nl * d:g} m.")
    y_edge = cfg.fall_height - float(wes_depth(cfg.crest_end * hd, hd))
    y_level = -cfg.pool_depth + cfg.sill_height + 1.5 * critical_depth(cfg.q, cfg.g)
    if y_level > y_edge - 4 * d:
        raise UserError(f"The pool's level (up to sill crest + 1.5 h_c = {y_level:.3g} m) would reach the "
                        f"crest's edge at y = {y_edge:.3g} m; lower sill_height or raise pool_depth.")
    x_land = nappe_landing_x(cfg, y_level - 0.5 * critical_depth(cfg.q, cfg.g))   # at the reference level
    x_sill = cfg.crest_end * hd + cfg.pool_length
    need = x_land + critical_depth(cfg.q, cfg.g) + 2 * d
    if x_sill < need:
        raise UserError(f"pool_length = {cfg.pool_length} m puts the sill at x = {x_sill:.3g} m, too close to "
                        f"where the nappe lands on the pool (x = {x_land:.3g} m in free fall from the crest's "
                        f"edge); raise pool_length to at least {need - cfg.crest_end * hd:.3g} m.")


#: preset values applied under explicit TOML / --set values (defaults < preset < TOML < --set)
PRESETS = {
    "quick": {"d": 0.01, "tank_length": 0.5, "tank_depth": 0.5, "fall_height": 0.6, "x_out": 0.8,
              "t_end": 3.0, "dt_max": 5e-4, "output_dt": 0.02},
    "custom": {},
    "paper": {"d": 0.005, "tank_length": 0.8, "tank_depth": 0.4, "fall_height": 0.6, "x_out": 0.8,
              "t_end": 3.0, "dt_max": 0.5e-4, "output_dt": 0.01},
    # the MPS of the paper's time (Koshizuka and Oka 1996): the singular weight re/r - 1, the standard
    # gradient with the minimum-pressure shift, the density-only source, walls in the PPE, Koshizuka's
    # collision distance, no pair repulsion, no forcing, the SPS eddy viscosity of the paper's eq. (1), and
    # Koshizuka and Oka's free surface for the pressure (every particle with n* < beta n0) while the surface
    # tension and the categories keep Gotoh et al.'s asymmetry label
    "paper_ko": {"d": 0.005, "tank_length": 0.8, "tank_depth": 0.4, "fall_height": 0.6, "x_out": 0.8,
                 "t_end": 3.0, "dt_max": 0.5e-4, "output_dt": 0.01,
                 "weight": "standard", "gradient": "standard", "ppe_source": "standard", "wall_pressure": "ppe",
                 "collision_dist": 0.5, "repulsion_dist": 0.0, "Tu": 0.0, "free_surface": "density", "sps": "on"},
    # the quick and paper scenes with the nappe landing in a plunge pool (module docstring)
    "quick_pool": {"d": 0.01, "tank_length": 0.5, "tank_depth": 0.5, "fall_height": 0.6, "x_out": 0.8,
                   "t_end": 3.0, "dt_max": 5e-4, "output_dt": 0.02,
                   "pool": "basin", "pool_depth": 0.15, "pool_length": 0.60, "sill_height": 0.15,
                   "sill_width": 0.06},
    "paper_pool": {"d": 0.005, "tank_length": 0.8, "tank_depth": 0.4, "fall_height": 0.6, "x_out": 0.8,
                   "t_end": 3.0, "dt_max": 0.5e-4, "output_dt": 0.01,
                   "pool": "basin", "pool_depth": 0.15, "pool_length": 0.60, "sill_height": 0.15,
                   "sill_width": 0.06},
}


def design_head(cfg) -> float:
    """``H_d`` (m): ``cfg.H_d`` when set, else from ``q = C_d H_d^1.5``."""
    return float(cfg.H_d) if cfg.H_d > 0 else float((cfg.q / cfg.C_d) ** (2.0 / 3.0))


def critical_depth(q: float, g: float) -> float:
    """Critical depth ``h_c = (q^2 / g)^(1/3)`` (m) of the unit discharge ``q`` (m^2/s)."""
    return float((q * q / g) ** (1.0 / 3.0))


def nappe_landing_x(cfg, y_level: float) -> float:
    """Where the nappe meets the level ``y_level`` (m), in free fall from the crest's edge.

    The water passes the apex at the critical velocity ``U_c = (g q)^(1/3)``
    and gains ``2 g Dy`` in ``U^2`` down the WES curve to its edge
    ``(x_e, y_e)``, where it leaves along the curve's tangent (the slope
    ``dY/dx = 1.85 x^0.85 / (2 H_d^0.85)``); the trajectory
    ``y = y_e - U sin(a) t - g t^2 / 2`` reaches ``y_level`` at ``t``, at
    ``x = x_e + U cos(a) t``. Friction-free and with the head at the design
    head, so a little short of the quick preset's nappe (its breakup point,
    0.22 m below the edge, lies 2.8 cm further out than this trajectory).
    """
    hd = design_head(cfg)
    x_e = cfg.crest_end * hd
    drop = float(wes_depth(x_e, hd))
    y_e = cfg.fall_height - drop
    U = np.sqrt((cfg.g * cfg.q) ** (2.0 / 3.0) + 2.0 * cfg.g * drop)
    a = np.arctan(1.85 * x_e ** 0.85 / (2.0 * hd ** 0.85))
    ux, uy = U * np.cos(a), U * np.sin(a)
    fall = max(y_e - y_level, 0.0)
    t = (-uy + np.sqrt(uy * uy + 2.0 * cfg.g * fall)) / cfg.g
    return float(x_e + ux * t)


# --------------------------------------------------------------------------- crest geometry
def wes_depth(x, H_d):
    """Depth ``Y`` (m, downward) of the WES downstream profile, ``x^1.85 = 2 H_d^0.85 Y``."""
    x = np.asarray(x, float)
    return np.maximum(x, 0.0) ** 1.85 / (2.0 * H_d ** 0.85)


def wes_upstream_arcs(H_d: float):
    """The three tangent arcs of the WES upstream quadrant, apex at the origin, y up.

    Returns a list of ``(centre (2,), radius, angle_start, angle_end)`` from the
    upstream face to the apex (angles in rad about the centre, decreasing:
    the path turns clockwise), and the point ``(x_u, y_u)`` where the last
    arc meets the vertical upstream face.
    """
    c = np.array([0.0, -0.5 * H_d])  # arc 1 centre: below the apex
    a_end = np.pi / 2  # the apex, straight above the centre
    arcs = []  # built from the apex upstream, reversed at the end
    p = c_old = None
    for k, (rad, x_end) in enumerate(WES_ARCS):
        r = rad * H_d
        if k > 0:
            # tangent continuation: the new centre lies on the line from the junction to the old centre
            u = (c_old - p) / np.linalg.norm(c_old - p)
            c = p + r * u
            a_end = float(np.arctan2(p[1] - c[1], p[0] - c[0]))
        # upstream end of this arc: at x = x_end H_d on its upper half, or the vertical tangent
        a_start = np.pi if x_end is None else float(np.arccos((x_end * H_d - c[0]) / r))
        p = c + r * np.array([np.cos(a_start), np.sin(a_start)])
        arcs.append((c.copy(), r, a_start, a_end))
        c_old = c.copy()
    arcs.reverse()
    return arcs, (float(p[0]), float(p[1]))


def _sample_arc(c, r, a0, a1, max_len):
    n = max(1, int(np.ceil(abs(a1 - a0) * r / max_len - 1e-9)))
    a = np.linspace(a0, a1, n + 1)
    return c + r * np.column_stack([np.cos(a), np.sin(a)])


def _sample_wes(H_d, x_end, max_len, y_apex):
    """Chord vertices of the WES downstream curve at (nearly) equal arc length <= max_len."""
    xs = np.linspace(0.0, x_end, 4001)
    ys = -wes_depth(xs, H_d)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(xs), np.diff(ys)))])
    n = max(1, int(np.ceil(s[-1] / max_len - 1e-9)))
    xv = np.interp(np.linspace(0.0, s[-1], n + 1), s, xs)
    xv[0], xv[-1] = 0.0, x_end
    return np.column_stack([xv, y_apex - wes_depth(xv, H_d)])


def crest_face(H_d: float, d: float, *, crest_end: float, seg_len: float, y_apex: float,
               y_up_bottom: float, y_down_bottom: float) -> np.ndarray:
    """The wetted face of the weir as a polyline (K, 2), from upstream to downstream.

    Vertical upstream face from ``y_up_bottom`` to the upstream quadrant, the
    three WES arcs to the apex at ``(0, y_apex)``, the WES curve to
    ``x = crest_end H_d``, then the vertical downstream face to
    ``y_down_bottom``. The solid lies to the right of the direction of travel.
    Curved parts are chords no longer than ``seg_len d``.
    """
    max_len = seg_len * d
    arcs, (x_u, y_u) = wes_upstream_arcs(H_d)
    parts = [np.array([[x_u, y_up_bottom]])]
    for c, r, a0, a1 in arcs:
        parts.append(_sample_arc(c + [0.0, y_apex], r, a0, a1, max_len))
    x_end = crest_end * H_d
    parts.append(_sample_wes(H_d, x_end, max_len, y_apex))
    parts.append(np.array([[x_end, y_down_bottom]]))
    v = np.concatenate(parts)
    keep = np.concatenate([[True], np.hypot(*np.diff(v, axis=0).T) > 1e-12 * d])
    return v[keep]


# --------------------------------------------------------------------------- case
@dataclass(frozen=True)
class Geometry:
    """Derived dimensions of the scene (m), all in the case's coordinates."""

    H_d: float
    L: float          # effective tank length (whole particles)
    V: float          # piston speed q / L (m/s)
    x_u: float        # upstream face of the weir
    x_tank0: float    # inner face of the left tank wall
    y_apex: float
    y_piston0: float  # initial top face of the piston
    y_level0: float   # initial water level
    y_wall_top: float
    x_end: float      # downstream edge of the crest curve
    face: np.ndarray  # crest face polyline (down to the pool floor when there is a pool)
    pool: "PoolGeometry | None" = None


@dataclass(frozen=True)
class PoolGeometry:
    """The plunge pool (m): floor, sill and the levels it settles to."""

    y_floor: float    # top face of the floor
    x_sill: float     # upstream face of the sill
    x_sill_end: float  # downstream edge of the sill's crest: water beyond it is removed
    y_sill: float     # the sill's crest
    h_c: float        # critical depth of q over the sill
    level: float      # reference level of the pool, y_sill + h_c (:func:`pool_geometry`)
    x_land: float     # where the nappe meets that level (:func:`nappe_landing_x`)
    face: np.ndarray  # floor and sill polyline, from the weir's foot to the sill's downstream edge


def geometry(cfg: Config) -> Geometry:
    """The derived dimensions and the crest face polyline of ``cfg``."""
    d = cfg.d
    H_d = design_head(cfg)
    nl = cfg.n_wall + cfg.n_dummy
    L = max(4, int(round(cfg.tank_length / d))) * d
    y_apex = cfg.fall_height
    y_p0 = y_apex - cfg.tank_depth
    arcs, (x_u, _) = wes_upstream_arcs(H_d)
    x_end = cfg.crest_end * H_d
    pool = pool_geometry(cfg, x_end) if cfg.pool != "none" else None
    face = crest_face(H_d, d, crest_end=cfg.crest_end, seg_len=cfg.seg_len, y_apex=y_apex,
                      y_up_bottom=y_p0 - nl * d, y_down_bottom=-nl * d if pool is None else pool.y_floor)
    return Geometry(H_d=H_d, L=L, V=cfg.q / L, x_u=x_u, x_tank0=x_u - L, y_apex=y_apex,
                    y_piston0=y_p0, y_level0=y_apex + cfg.level0 * H_d,
                    y_wall_top=y_apex + cfg.freeboard * H_d, x_end=x_end, face=face, pool=pool)


def pool_geometry(cfg: Config, x_end: float) -> PoolGeometry:
    """The plunge pool of ``cfg``: its lengths rounded to whole particles (:class:`PoolGeometry`).

    The floor lies ``pool_depth`` below the outflow level, the sill's
    upstream face ``pool_length`` downstream of the weir's face, its crest
    ``sill_height`` above the floor and ``sill_width`` long. Over the sill the
    flow passes the critical depth ``h_c``. The pool's reference level
    ``level`` is the sill's crest plus ``h_c``: a still pool over a broad
    crest would stand at the specific energy of critical flow, ``1.5 h_c``
    (Bélanger's minimum of ``E = h + q^2 / (2 g h^2)``), over a sharp crest
    at ``1.38 h_c`` (Rehbock's ``C_d = 0.611 + 0.08 h / P`` with the sill's
    ``P = 0.15 m``), but here the plunging
    nappe's wall jet reaches the sill with its momentum and the water leaves
    lower: the quick_pool preset's measured level is 1.03 h_c above the
    crest (module docstring).
    """
    d = cfg.d
    whole = lambda v: max(1, int(round(v / d))) * d    # noqa: E731
    y_floor = -whole(cfg.pool_depth)
    x_sill = x_end + whole(cfg.pool_length)
    y_sill = y_floor + whole(cfg.sill_height)
    x_sill_end = x_sill + whole(cfg.sill_width)
    h_c = critical_depth(cfg.q, cfg.g)
    level = y_sill + h_c
    face = np.array([[x_end, y_floor], [x_sill, y_floor], [x_sill, y_sill], [x_sill_end, y_sill]])
    return PoolGeometry(y_floor=y_floor, x_sill=x_sill, x_sill_end=x_sill_end, y_sill=y_sill, h_c=h_c,
                        level=level, x_land=nappe_landing_x(cfg, level), face=face)


def solid_polygon(geo: Geometry, d: float, n_layers: int) -> np.ndarray:
    """The weir body as a closed polygon (the face closed below its lowest point)."""
    face = geo.face
    y_low = min(face[0, 1], face[-1, 1]) - n_layers * d
    return np.vstack([face, [[face[-1, 0], y_low], [face[0, 0], y_low]]])


def crest_discharge(run_dir: str | Path, t_window=None, x_line: float = 0.0) -> dict:
    """Time-mean unit discharge through the vertical line ``x = x_line`` from the frames.

    Between consecutive frames, every fluid particle (matched by ``id``) that
    went from ``x < x_line`` to ``x >= x_line`` adds ``d^2``, one that went
    back subtracts it; the net area over the elapsed time is the discharge
    (m^2/s). Exact for the particles' motion as sampled by the frames.

    Returns ``{"q": mean over the window, "t": (K,), "q_t": (K,) per interval}``.
    """
    from .. import io

    frames = io.list_frames(run_dir)
    if len(frames) < 2:
        raise UserError(f"'{run_dir}' holds fewer than two frames; run the case longer.")
    ts, qs = [], []
    prev = io.read_snapshot(frames[0])
    for f in frames[1:]:
        cur = io.read_snapshot(f)
        fp, fc = prev["kind"] == FLUID, cur["kind"] == FLUID
        ids, ip, ic = np.intersect1d(prev["id"][fp], cur["id"][fc], return_indices=True)
        x0 = prev["pos"][fp][ip, 0]
        x1 = cur["pos"][fc][ic, 0]
        net = np.count_nonzero((x0 < x_line) & (x1 >= x_line)) - np.count_nonzero((x0 >= x_line) & (x1 < x_line))
        dt = cur["t"] - prev["t"]
        ts.append(0.5 * (cur["t"] + prev["t"]))
        qs.append(net * cur["d"] ** 2 / dt if dt > 0 else np.nan)
        prev = cur
    ts, qs = np.array(ts), np.array(qs)
    if t_window is None:
        t_window = (ts[-1] / 2, ts[-1] + 1.0)
    sel = (ts >= t_window[0]) & (ts <= t_window[1])
    return {"q": float(np.nanmean(qs[sel])) if sel.any() else float("nan"), "t": ts, "q_t": qs}


def discharge_budget(run_dir: str | Path, t_window) -> dict:
    """Where the crest's discharge over a window comes from: the piston's ``q`` and the tank's storage.

    The water upstream of the apex line ``x = 0`` changes only by what
    crosses it, so over the window ``[t0, t1]`` (the first and last frames in
    it) the crest passes ``q_crest = -(N_up(t1) - N_up(t0)) d^2 / (t1 - t0)``,
    ``N_up`` the fluid particles with ``x < 0`` (the same figure as
    :func:`crest_discharge`'s crossings, counted another way). The piston
    adds ``q`` under the water, so the tank's mean level changes by
    ``dlevel = (q - q_crest) (t1 - t0) / L`` (``L`` the tank's length): a
    window mean of ``q_crest`` above ``q`` is water the tank releases while
    its level falls, not water the crest makes. What the crest itself does
    is its rating, ``C = q_crest / H^1.5`` with ``H`` the mean head of the
    log (the middle half of the tank) over the window: a model that changed
    the crest's discharge at a given head would change ``C``.

    Returns ``{"t0", "t1", "q", "q_crest", "storage" (q_crest - q, m^2/s),
    "dlevel" (m), "head" (mean, m), "head_std" (m), "rating" (m^0.5/s)}``.
    """
    from .. import io

    run_dir = Path(run_dir)
    params = io.read_run_toml(run_dir / "run.toml")
    q, L = float(params["q"]), float(params["info_tank_length"])
    x_line = float(params.get("info_apex_x", 0.0))
    t0, t1 = (float(v) for v in t_window)
    # the log holds each frame's time: only the window's first and last snapshots are read
    rows = [r for r in io.read_log(run_dir) if t0 - 1e-9 <= r["t"] <= t1 + 1e-9]
    if len(rows) < 2:
        raise UserError(f"'{run_dir}' holds fewer than two frames in [{t0:g}, {t1:g}] s; "
                        f"choose a window inside the run.")
    first, last = (io.read_snapshot(run_dir / io.frame_name(int(r["frame"]))) for r in (rows[0], rows[-1]))

    def upstream(s) -> int:
        return int(np.count_nonzero((s["kind"] == FLUID) & (s["pos"][:, 0] < x_line)))

    dt = float(last["t"] - first["t"])
    q_crest = -(upstream(last) - upstream(first)) * float(first["d"]) ** 2 / dt
    head = np.array([r.get("head", np.nan) for r in rows], float)
    head = head[np.isfinite(head)]
    h = float(head.mean()) if len(head) else float("nan")
    return {"t0": float(first["t"]), "t1": float(last["t"]), "q": q, "q_crest": q_crest,
            "storage": q_crest - q, "dlevel": (q - q_crest) * dt / L, "head": h,
            "head_std": float(head.std()) if len(head) else float("nan"),
            "rating": q_crest / h ** 1.5 if h > 0 else float("nan")}


#: steady state: the window (s) over which the head and the outflow are judged
STEADY_WINDOW = 1.0
#: steady state: largest change of the mean head between the two halves of the window. The tank
#: sloshes: in two quick-preset runs that differ only by rounding (after the solver's CG moved
#: into numba) the half-window means of the settled flow (t >= 1.6 s) differ by up to 2.0 %, so
#: 2 % flagged one of them steady only from 2.92 s; the filling transient gives 2-6 %
STEADY_HEAD_TOL = 0.03
#: steady state: largest relative difference of the outflow over the window from q
STEADY_OUTFLOW_TOL = 0.10


def _steady_at(t, head, removed, k: int, d: float, q: float, window: float) -> bool:
    """Is the flow steady over the ``window`` seconds up to output ``k`` (:func:`steady_flags`)?"""
    t0 = t[k] - window
    if t0 < t[0] - 1e-9:
        return False
    sel = (t >= t0 - 1e-9) & (t <= t[k] + 1e-9)
    tm = t0 + 0.5 * window
    h1, h2 = head[sel & (t < tm)], head[sel & (t >= tm)]
    if len(h1) == 0 or len(h2) == 0 or not (np.isfinite(h1).all() and np.isfinite(h2).all()):
        return False
    hm = 0.5 * (h1.mean() + h2.mean())
    k0 = int(np.argmax(sel))
    outflow = (removed[k] - removed[k0]) * d * d / (t[k] - t[k0])
    return bool(abs(h2.mean() - h1.mean()) <= STEADY_HEAD_TOL * hm
                and abs(outflow - q) <= STEADY_OUTFLOW_TOL * q)


def steady_flags(t, head, removed, d: float, q: float, window: float = STEADY_WINDOW) -> np.ndarray:
    """Per output: is the flow steady over the ``window`` seconds up to it?

    Steady means (a) the mean head over the second half of the window
    differs from that over the first half by at most ``STEADY_HEAD_TOL`` of
    it (the tank no longer fills or drains: the crest passes the piston's
    ``q``), and (b) the outflow, the particles removed at the outflow level
    over the window times their area ``d^2`` per second, is within
    ``STEADY_OUTFLOW_TOL`` of ``q`` (the nappe reaches the outflow and
    carries away what comes over the crest). Outputs less than a window
    after the start are not steady.
    """
    t, head, removed = (np.asarray(a, float) for a in (t, head, removed))
    return np.array([_steady_at(t, head, removed, k, d, q, window) for k in range(len(t))], bool)


def steady_since(t, flags) -> float:
    """The first output time from which every later output is steady (NaN if none)."""
    flags = np.asarray(flags, bool)
    if not len(flags) or not flags[-1]:
        return float("nan")
    k = len(flags) - 1
    while k > 0 and flags[k - 1]:
        k -= 1
    return float(np.asarray(t, float)[k])


def make_diagnostics(geo: Geometry, d: float, q_strip: float, q: float):
    """``f(state) -> dict`` of ``q_crest`` (m^2/s), ``head`` (m), ``n_fluid`` and ``steady``.

    Returns ``(diagnostics, history)``: ``history(rows)`` seeds the look-back
    of ``steady`` (:func:`steady_flags`) with the rows of a resumed run.
    """
    w = q_strip * d
    xa = 0.25 * geo.L + geo.x_tank0
    xb = 0.75 * geo.L + geo.x_tank0
    seen = {"t": [], "head": [], "removed": []}

    def diagnostics(state) -> dict:
        fl = state.kind == FLUID
        x, y = state.pos[:, 0], state.pos[:, 1]
        strip = fl & (np.abs(x) < 0.5 * w) & (y > geo.y_apex - d)
        q_crest = float(state.vel[strip, 0].sum() * d * d / w)
        top = fl & (x > xa) & (x < xb) & (state.label == SURFACE)
        head = float(np.median(y[top]) + 0.5 * d - geo.y_apex) if top.any() else float("nan")
        seen["t"].append(float(state.t))
        seen["head"].append(head)
        seen["removed"].append(int(state.removed))
        t, h, rem = (np.asarray(seen[k], float) for k in ("t", "head", "removed"))
        steady = _steady_at(t, h, rem, len(t) - 1, d, q, STEADY_WINDOW)
        row = {"q_crest": q_crest, "head": head, "n_fluid": int(np.count_nonzero(fl)), "steady": steady}
        if geo.pool is not None:
            row["pool_level"] = pool_level(state, geo.pool)
        return row

    def history(rows) -> None:
        for r in rows:
            seen["t"].append(float(r["t"]))
            seen["head"].append(float(r.get("head", float("nan"))))
            seen["removed"].append(int(r.get("removed", 0)))

    return diagnostics, history


def pool_level(state, pool: PoolGeometry) -> float:
    """The measured level of the plunge pool (m).

    Between ``h_c`` downstream of the nappe's landing and ``h_c / 2`` upstream
    of the sill (the pool beyond the plunge, before the drawdown over the
    sill), the water is cut into columns of width ``d``; the top of a column
    is its highest fluid particle that is not isolated, plus ``d / 2``; the
    level is the median top (the surface particles of the pockets that the
    plunge drags under would pull a median of all surface particles down).
    NaN when no water is there.
    """
    d = state.d
    x, y = state.pos[:, 0], state.pos[:, 1]
    x0, x1 = pool.x_land + pool.h_c, pool.x_sill - 0.5 * pool.h_c
    sel = (state.kind == FLUID) & (state.label != ISOLATED) & (x > x0) & (x < x1) & (y > pool.y_floor)
    if not sel.any():
        return float("nan")
    col = np.floor((x[sel] - x0) / d).astype(np.int64)
    top = np.full(int(col.max()) + 1, -np.inf)
    np.maximum.at(top, col, y[sel])
    return float(np.median(top[np.isfinite(top)]) + 0.5 * d)


#: the head over a short crest of H/L about 1.5 (a sill whose crest is short against the head: the
#: quick_pool sill's 0.06 m under a head near 0.09 m), in critical depths: 1.44-1.45 h_c, from the
#: rectangular-profile weir's discharge coefficient C_d = 1.05 at H/L = 1.5 in q = C_d (2/3)^1.5 sqrt(g)
#: H^1.5 (Bos 1989, Discharge Measurement Structures, ILRI Publ. 20) and the broad-crested weir with a
#: vertical face of Hulsing 1967 (USGS TWRI 3-A5, fig. 7): H / h_c = 1.5 C_d^(-2/3)
SHORT_CREST_HEAD_HC = 1.44


def sill_head(run_dir: str | Path, t_window, offset_hc: float = 0.5) -> dict:
    """The energy head over the plunge pool's sill, the weir's ``H`` (m and in ``h_c``), over a window.

    At ``x = x_sill - offset_hc h_c`` (the approach to the sill), from each frame's fluid particles in a
    strip ``2 d`` wide: the total head ``e = p / (rho g) + y + |u|^2 / (2 g)`` of each, weighted by its
    flux ``u_x`` over the window's frames (the energy flux over the discharge), less the sill's crest. The still level is not the
    weir's head here: the plunging jet's wall jet reaches the sill with its speed, so the water's surface
    between the plunge and the sill stands lower than over a calm approach while its energy head is the
    one the sill's rating needs (:data:`SHORT_CREST_HEAD_HC`).

    Returns ``{"x", "head" (m), "head_hc", "level_hc" (the strip's top over the crest, in h_c),
    "frames"}``.
    """
    from .. import io

    run_dir = Path(run_dir)
    params = io.read_run_toml(run_dir / "run.toml")
    need = ("info_pool_sill_x", "info_pool_sill_y", "info_pool_h_c", "info_pool_floor", "rho", "g")
    if any(k not in params for k in need):
        raise UserError(f"'{run_dir}' is not a falling_water run with a plunge pool; run it with --set pool=basin.")
    x_sill, y_sill, h_c, y_floor = (float(params[k]) for k in need[:4])
    rho, g = float(params["rho"]), float(params["g"])
    x = x_sill - offset_hc * h_c
    t0, t1 = (float(v) for v in t_window)
    rows = [r for r in io.read_log(run_dir) if t0 - 1e-9 <= r["t"] <= t1 + 1e-9]
    ef, ff, levels = 0.0, 0.0, []
    for r in rows:
        snap = io.read_snapshot(run_dir / io.frame_name(int(r["frame"])), fields=("pos", "vel", "p", "kind", "label", "d"))
        d = float(snap["d"])
        px, py = snap["pos"][:, 0], snap["pos"][:, 1]
        sel = ((snap["kind"] == FLUID) & (snap["label"] != ISOLATED) & (np.abs(px - x) < d) & (py > y_floor))
        u = snap["vel"][sel]
        flux = u[:, 0]
        if sel.sum() < 3 or flux.sum() <= 0:
            continue
        e = snap["p"][sel] / (rho * g) + py[sel] + (u ** 2).sum(axis=1) / (2.0 * g)
        ef += float((e * flux).sum())
        ff += float(flux.sum())
        levels.append(float(py[sel].max() + 0.5 * d) - y_sill)
    if not levels:
        raise UserError(f"No water crosses x = {x:.3g} m toward the sill in [{t0:g}, {t1:g}] s; choose a window "
                        f"after the pool has filled.")
    head = ef / ff - y_sill      # the window's energy flux over its discharge
    return {"x": x, "head": head, "head_hc": head / h_c, "level_hc": float(np.mean(levels)) / h_c,
            "frames": len(levels)}


def wall_polylines(cfg: Config) -> list:
    """The solid walls of the scene as :class:`sim.io.Wall` polylines (``walls.json``).

    ``crest``: the weir's wetted face (:func:`crest_face`, solid on the right)
    and its body :func:`solid_polygon`; ``left wall``: the inner face of the
    tank's left wall, its body ``n_wall + n_dummy`` layers thick, drawn down to
    the weir's base so that it stands on the ground; ``piston``: the tank
    bottom's top face, moving up at ``V``.
    """
    from ..io import Wall

    d = cfg.d
    nl = cfg.n_wall + cfg.n_dummy
    t = nl * d
    geo = geometry(cfg)
    crest = solid_polygon(geo, d, nl)
    y_base = float(crest[:, 1].min())
    y_p0 = geo.y_piston0
    x0, xu = geo.x_tank0, geo.x_u
    walls = [
        Wall(name="crest", face=geo.face, solid="right", thickness=t, polygon=crest),
        Wall(name="left wall", face=[(x0, geo.y_wall_top), (x0, y_p0 - t)], solid="right", thickness=t,
             polygon=[(x0 - t, y_base), (x0, y_base), (x0, geo.y_wall_top), (x0 - t, geo.y_wall_top)]),
        Wall(name="piston", face=[(x0, y_p0), (xu, y_p0)], solid="right", thickness=t,
             polygon=[(x0, y_p0 - t), (xu, y_p0 - t), (xu, y_p0), (x0, y_p0)], velocity=(0.0, geo.V)),
    ]
    pool = geo.pool
    if pool is not None:
        # the back of the pool is the weir's downstream face, part of "crest" down to the floor
        xe, yf, xs, xse, ys = geo.x_end, pool.y_floor, pool.x_sill, pool.x_sill_end, pool.y_sill
        walls += [
            Wall(name="pool floor", face=[(xe, yf), (xs, yf)], solid="right", thickness=t,
                 polygon=[(xe, yf - t), (xs, yf - t), (xs, yf), (xe, yf)]),
            Wall(name="pool sill", face=[(xs, yf), (xs, ys), (xse, ys)], solid="right", thickness=t,
                 polygon=[(xs, yf - t), (xse, yf - t), (xse, ys), (xs, ys)]),
        ]
    return walls


def build(cfg: Config) -> CaseSetup:
    """The falling-water scene of ``cfg`` (module docstring)."""
    d = cfg.d
    nl = cfg.n_wall + cfg.n_dummy
    geo = geometry(cfg)

    # the lattice of the water first: it refuses a d too small before anything costly is built
    cand = lattice(geo.x_tank0, 0.0, geo.y_piston0, geo.y_level0, d)

    # crest: wall and dummy layers behind the face
    # with a pool, one polyline from the tank down the weir, along the floor and over the sill, whose
    # last column stands d/2 inside the sill's downstream face (a wall's face lies d/2 off its particles)
    face = geo.face
    if geo.pool is not None:
        face = np.vstack([geo.face, geo.pool.face[1:] - [[0.0, 0.0], [0.0, 0.0], [0.5 * d, 0.0]]])
    spend_particles(nl * np.linalg.norm(np.diff(face, axis=0), axis=1).sum() / d, d)
    layers = face_layers(face, d, nl)
    crest_pos = np.concatenate(layers)
    crest_kind = np.concatenate([np.full(len(p), WALL if k < cfg.n_wall else DUMMY, np.int8)
                                 for k, p in enumerate(layers)])

    # left tank wall: nl columns left of x_tank0, from below the piston to the wall top
    left = lattice(geo.x_tank0 - nl * d, geo.x_tank0, geo.y_piston0 - nl * d, geo.y_wall_top, d)
    left_layer = np.floor((geo.x_tank0 - left[:, 0]) / d + 1e-9).astype(int)
    left_kind = np.where(left_layer < cfg.n_wall, WALL, DUMMY).astype(np.int8)

    # piston: nl rows under the tank, moving up at V
    piston = lattice(geo.x_tank0, geo.x_u, geo.y_piston0 - nl * d, geo.y_piston0, d)
    p_layer = np.floor((geo.y_piston0 - piston[:, 1]) / d + 1e-9).astype(int)
    piston_kind = np.where(p_layer < cfg.n_wall, WALL, DUMMY).astype(np.int8)

    # water at rest: the tank and the upstream quadrant up to the apex, below the initial level
    solid = solid_polygon(geo, d, nl)
    ok = (~inside_polygon(cand, solid)) & (segment_distance(cand, geo.face) >= 0.5 * d * (1 - 1e-6))
    fluid = cand[ok]
    pool = geo.pool
    if pool is not None:
        # the pool full to the sill's crest, at rest
        fluid = np.vstack([fluid, lattice(geo.x_end, pool.x_sill, pool.y_floor, pool.y_sill, d)])

    state = assemble(fluid, [(crest_pos, crest_kind), (left, left_kind),
                             (piston, piston_kind, (0.0, geo.V))], d)
    if pool is None:
        domain = (geo.x_tank0 - (nl + 2) * d, cfg.x_out, 0.0, geo.y_wall_top + 0.2)
    else:
        # the pool drains over the sill: water beyond the sill's downstream edge is removed
        domain = (geo.x_tank0 - (nl + 2) * d, pool.x_sill_end, pool.y_floor - (nl + 2) * d,
                  geo.y_wall_top + 0.2)
    n_wall = int(np.count_nonzero(state.kind == WALL))
    n_dummy = int(np.count_nonzero(state.kind == DUMMY))
    info = {
        "H_d": geo.H_d, "tank_length": geo.L, "piston_speed": geo.V, "apex_x": 0.0, "apex_y": geo.y_apex,
        "x_upstream_face": geo.x_u, "x_crest_edge": geo.x_end,
        "y_outflow": domain[2], "x_outflow": domain[1],
        "y_crest_edge": float(geo.y_apex - wes_depth(geo.x_end, geo.H_d)),
        "y_piston0": geo.y_piston0, "y_level0": geo.y_level0, "crest_vertices": int(len(geo.face)),
        "n_fluid": int(len(fluid)), "n_wall": n_wall, "n_dummy": n_dummy,
        "n_piston": int(len(piston)), "n_total": int(state.N),
        "reynolds": cfg.q / cfg.nu if cfg.nu > 0 else float("inf"),
    }
    if pool is not None:
        info.update({"pool_level": pool.level, "pool_floor": pool.y_floor, "pool_sill_x": pool.x_sill,
                     "pool_sill_y": pool.y_sill, "pool_sill_end": pool.x_sill_end, "pool_h_c": pool.h_c,
                     "pool_landing_x": pool.x_land})
    diagnostics, history = make_diagnostics(geo, d, cfg.q_strip, cfg.q)
    return CaseSetup(state=state, domain=domain, diagnostics=diagnostics, history=history,
                     info=info, walls=wall_polylines(cfg))


def averaging_window(cfg: Config) -> tuple[float, float]:
    """The averaging window ``[t0, t_end]`` of the breakup point and the crest discharge."""
    t0 = cfg.breakup_t0 if cfg.breakup_t0 > 0 else 0.5 * cfg.t_end
    return float(t0), float(cfg.t_end)


def finalize(out, cfg: Config, summary) -> str:
    """At the end of a run: write ``breakup.json`` and report the discharge over the crest.

    Called by the time loop (:func:`sim.simulation.run`) when the run reaches
    ``t_end``; returns lines for the run summary. With ``Tu > 0`` the
    sub-particle nappe model (:mod:`sim.nappe`) writes ``nappe.json`` and
    places the breakup point of ``breakup.json`` (the end of the non-aerated
    core, along the nappe from the crest edge); the particles' own estimate,
    :func:`sim.breakup.compute_breakup` with ``method="auto"`` (the events'
    mean and the intact sheet's tip, weighted continuously by the count of
    isolations), is kept beside it, and is the point itself at ``Tu = 0``.
    A run with no water downstream of the crest in the window writes no
    ``breakup.json`` and says so.
    """
    from ..breakup import how_placed, write_breakup

    window = averaging_window(cfg)
    lines = []
    rows = summary.log
    if rows and "steady" in rows[-1]:
        t = [r["t"] for r in rows]
        since = steady_since(t, [bool(r.get("steady")) for r in rows])
        if np.isfinite(since):
            lines.append(f"steady from t = {since:.3g} s (head within {STEADY_HEAD_TOL:.0%} and outflow within "
                         f"{STEADY_OUTFLOW_TOL:.0%} of q over every {STEADY_WINDOW:g} s window after it)")
        else:
            lines.append(f"not steady at t = {t[-1]:.3g} s (the head or the outflow still changes over "
                         f"{STEADY_WINDOW:g} s); run longer")
        if np.isfinite(since) and since > window[0] + 0.1 * (window[1] - window[0]):
            lines.append(f"note: the averaging window starts at {window[0]:.3g} s, before the steady state; "
                         f"set breakup_t0 to {since:.3g} or later")
    if rows and "pool_level" in rows[-1]:
        t = np.array([r["t"] for r in rows])
        lv = np.array([r["pool_level"] for r in rows], float)
        sel = (t >= window[0]) & (t <= window[1]) & np.isfinite(lv)
        pool = geometry(cfg).pool
        if sel.any():
            lines.append(f"pool level in [{window[0]:.3g}, {window[1]:.3g}] s: {lv[sel].mean():.4f} +- "
                         f"{lv[sel].std():.4f} m, {(lv[sel].mean() - pool.y_sill) / pool.h_c:.2f} h_c above the "
                         f"sill's crest at {pool.y_sill:.3f} m (h_c = {pool.h_c:.4f} m; a still pool over a broad "
                         f"crest: 1.5 h_c)")
    try:
        qd = crest_discharge(out, window)["q"]
        lines.append(f"discharge over the crest in [{window[0]:.3g}, {window[1]:.3g}] s: {qd:.4f} m^2/s "
                     f"(q = {cfg.q:g}, {qd / cfg.q - 1:+.1%})")
        b = discharge_budget(out, window)
        lines.append(f"of it the tank's storage: {b['storage'] / cfg.q:+.1%} of q (its mean level "
                     f"{'fell' if b['dlevel'] < 0 else 'rose'} {abs(b['dlevel']) * 1e3:.1f} mm); the crest's rating "
                     f"q_crest / H^1.5 = {b['rating']:.3f} m^0.5/s at the mean head H = {b['head']:.4f} m")
    except UserError as exc:
        lines.append(f"no discharge estimate: {exc}")
    nappe = None
    if cfg.Tu > 0:
        try:
            from ..io import write_nappe_json
            from ..nappe import nappe_from_run

            nappe = nappe_from_run(out, window)
            npath = write_nappe_json(out, nappe)
            b = nappe["breakup"]
            lines.append(f"nappe model: issuance V_i = {nappe['issuance']['V_i']:.3f} m/s, B_i = "
                         f"{nappe['issuance']['B_i']:.4f} m at the crest edge; breakup length L_b = {b['L_b']:.3f} m "
                         f"of fall, {b['x_fws']:.3f} m along the nappe "
                         f"({'within' if b['within_resolved'] else 'beyond'} the resolved {b['s_resolved']:.3f} m"
                         f"{'; the core outlasts the fall: the nappe lands whole' if b.get('lands_whole') else ''}"
                         f") "
                         f"at Tu = {cfg.Tu:g} -> {npath}")
        except UserError as exc:
            lines.append(f"no nappe.json: {exc}")
    try:
        path = write_breakup(out, window, method="auto", nappe=nappe)
        from ..io import read_breakup_json
        r = read_breakup_json(path)
        lines.append(f"breakup point ({r['x']:.3f}, {r['y']:.3f}) m from {how_placed(r)}: "
                     f"U_s = {r['U_s']:.3f} m/s, theta = {r['theta']:.1f} deg, x_fws = {r['x_fws']:.3f} m "
                     f"-> {path}")
    except UserError as exc:
        lines.append(f"no breakup.json: {exc}")
    return "\n".join(lines)
