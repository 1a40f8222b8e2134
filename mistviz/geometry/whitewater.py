"""White water: the aerated layer of the falling water, as a scattering medium.

A falling jet turns white because it takes in air: turbulence roughens each
face, the roughness spreads into a layer of water and air whose thickness
grows along the jet, and once that layer has eaten through the core the jet
is a mass of drops and air (Ervine and Falvey 1987, "Behaviour of turbulent
water jets in the atmosphere and in plunge pools", Proc. ICE Part 2, 83,
295-314). Air bubbles and drops of millimetres scatter light without
colour, so the aerated water is white, and the more air the whiter.

The input is one number per water particle, its void fraction ``C`` (the
air in its own volume ``d^3``, counted as 2 mm bubbles). Where the run holds
the nappe model (``nappe.json``, :mod:`sim.nappe`) it comes from the model's
void-fraction profiles (:func:`nappe_void_fraction`, "From the nappe model"
below); only without one does :func:`void_fraction` estimate it from Ervine
and Falvey's spread (the scene's ``notes`` and the render command's
``layers:`` line say which):

* a surface particle of the intact sheet holds the mixing layer of its
  face, ``delta = spread * Tu * X`` thick (``spread`` = 0.38, ``X`` the
  distance along the jet, taken as the velocity head ``|u|^2 / 2g`` as in
  :mod:`mistviz.geometry.surface`), half air where it is thicker than a
  bubble (a thinner layer is a rough surface, not an aerated one; the onset
  of aeration needs the disturbance to exceed the bubble size):
  ``C = 0.5 max(delta - d_b, 0) / d``, at most 0.5;
* a particle of a fragment (the jet broken into drops and air) ``C_BROKEN``
  = 0.01: the drops themselves are the surface's
  (:mod:`mistviz.geometry.surface`), the air between them is clear, and the
  medium stands for the bubbles and the unresolved spray the broken water
  carries (a look parameter, not a measured one: at 0.1 the raster, which
  cannot keep a medium inside the water, drew the broken jet as a column
  of cotton, and POV-Ray, before its water was ``hollow`` and held the
  medium inside it, as a halo about each drop);
* a bulk particle none.

:func:`whitewater_points` lays the void fractions out across the span with
the surface's own 3D particles and makes each a point standing for the
bubbles of its air: ``C d^3 / (pi d_b^3 / 6)`` bubbles of ``d_b`` = 2 mm
(the bubble sizes of aerated spillway and jet flows, 1 to 3 mm: Chanson
1997, "Air bubble entrainment in free-surface turbulent shear flows"),
whose extinction cross-section is ``Q_ext pi d_b^2 / 4`` (``Q_ext`` = 2,
drops and bubbles much larger than the wavelength). A face whose mixing
layer is ``delta`` thick then has the optical depth ``1.5 (delta - d_b) /
d_b`` across it: none down to 0.35 m along a jet of Tu = 1.5 % (clear),
1 at 0.6 m (a white veil), and a broken jet a faint veil, 0.15 per
centimetre of its water. The points are splatted with a kernel of one
particle diameter (:data:`KERNEL`; cloud-in-cell drew the lattice as stripes).

From the nappe model (:func:`nappe_void_fraction`)
--------------------------------------------------
``nappe.json`` holds, at stations every ``d`` of arc length along the
time-mean nappe from the crest edge, the profile of the void fraction across
the jet: ``C = 0`` in the non-aerated core ``|n| < b_core / 2`` and ``C = (1 +
erf((|n| - y50) / w)) / 2`` outside it (Carrillo, Ortega, Castillo and Garcia
2021, "Air-water properties in rectangular free-falling jets", Water 13,
1593; the face spread of Ervine and Falvey 1987 sets its outer edge, the
breakup length of Castillo, Carrillo and Blazquez 2015, J. Hydraul. Res. 53,
101-118, where the core ends; :mod:`sim.nappe`). Each water particle of a
frame takes:

* *its station*: the nearest station point; a particle upstream of the
  first station (the crest, the tank) or farther across the jet than its
  outer edge ``B_g / 2 + xi`` and 3 d is not on the nappe (``C = 0``).
  Beyond the last station a particle takes the last one's profile; past the
  breakup length the stations have no core (``b_core = 0``), the jet a mass
  of drops and air whose every particle is aerated. Where the jet lands in a
  pool (``s_end``, the nappe's foot: :func:`mistviz.geometry.sheet.sheet_extent`)
  the profiles end: the model's stations follow the resolved flow on along
  the pool's surface, but that water is the pool's, not a free jet with two
  aerated faces, and the jet's profile there drew the pool's surface from
  the foot to the sill as an opaque white bank, whitest at the sill (the
  quick_pool run at t = 3 s: a vertical optical depth of 3.4 by the sill,
  1.1 by the foot). The pool's air is that taken in at the plunge point
  (:func:`impact_void_fraction`).
* *its depth from the face*: in each group of stations ``GROUP_D`` (3) d
  along the jet the frame's own sheet runs from its lower face (the least
  offset across the nappe, less ``d / 2``) to its upper face; a particle at
  depth ``n`` holds the slice ``[n - d/2, n + d/2]`` of it, as a share
  ``[f0, f1]`` of the whole. The share is mapped onto the model's water:
  the water ``W(u) = int_0^u (1 - C) dn`` from the centreline (both faces:
  ``2 W(inf)``, the model's ``B_g`` times its ``water_ratio``), so a
  particle stands for the same share of the model's water as of the frame's
  (the air goes with the water; the resolved sheet, 1 to 4 particles thick,
  is not the model's 1.4 to 3.9 cm, and a particle's position across it
  says only how deep in the water it lies).
* *its void fraction*: the bubbles of its slice per unit water, ``C_p =
  int_slice phi C (1 - C) dn / int_slice (1 - C) dn`` (at most 1), so that
  across the jet ``sum C_p d^3`` is the model's air. ``C (1 - C)`` is the
  interfacial area of the mixture over that of bubbles at ``C``: the
  bubble count rate of air-water flows follows ``F / F_max = 4 C (1 - C)``
  (Toombes and Chanson 2008, "Interfacial aeration and bubble count rate
  distributions in a supercritical flow past a backward-facing step", Int.
  J. Multiphase Flow 34, 427-436) and the interfacial area ``a = 4 F / V``
  (Chanson 1997), bubbles where the air is little, drops of the same size
  where the water is (the spray beyond the ``C = 0.9`` edge, which the
  outermost particle carries); ``C / (1 - C)``, the air per water, would
  make the spray region's nearly dry air an opaque wall. ``phi =
  max(a_top - d_b, 0) / a_top`` (:func:`onset`): the part of a face's
  aerated layer ``a_top`` thinner than one bubble is a rough surface (drawn
  by the surface), not a bubbly mixture (the onset of aeration needs the
  disturbance to exceed the bubble size, as in the estimate above).

A 3D copy of a particle across the span (:func:`mistviz.geometry.surface.span_particles`)
takes its particle's value: the disturbance moves a section of the sheet as
a whole (its correlation length, 8 d, is more than the sheet's thickness),
so a copy's depth from the face is its particle's; a drop of a fragment
takes the mean of its ligament's.

Where the jet plunges (:func:`impact_void_fraction`)
---------------------------------------------------
A jet that plunges into a pool drags air in at the plunge point: the
inducted air goes down with the jet's shear layer as a bubble plume under
the impact and rises again around it, so the pool is white about the plunge
point and clear away from it (Ervine and Falvey 1987; Chanson 1997). The
resolved pool has no air; where it is taken in follows from the particles'
own flow, as in Ihmsen, Akinci, Akinci and Teschner 2012 ("Unified spray,
foam and bubbles for particle-based fluids", The Visual Computer 28,
669-677), whose potentials for diffuse material are kept, on the water of
the pool only (the particles inside the plunge pool's walls' box, up to
``IMPACT_RISE`` d above their top):

* trapped air, ``I_ta = sum_j |v_ij| (1 - v^_ij . x^_ij) W(x_ij)`` over the
  neighbours within ``h = 2 d``, ``W = 1 - |x_ij| / h``: water running
  into other water (the jet's fast particles into the pool's slow ones,
  ``v^_ij . x^_ij < 0``) folds air in, water moving apart does not;
* kinetic energy per unit mass, ``E_k = |v|^2 / 2``: a slow pool that
  shears does not entrain;
* each clamped to [0, 1] by ``Phi(I, tau_min, tau_max) = (min(I, tau_max) -
  min(I, tau_min)) / (tau_max - tau_min)``, thresholds ``IMPACT_TA`` (1 to
  4 m/s) and ``IMPACT_EK`` (0.5 to 3 J/kg: 1 to 2.4 m/s). The jet lands at
  3.3 m/s; the quick_pool run's pool (t = 1.86 s) runs at 0.5 to 0.75 m/s
  in the mean away from the plunge point, its ``I_ta`` 0.6 m/s in the
  median and 1.5 m/s at the 90th percentile: below both lower thresholds,
  that water stays clear;

and the void fraction ``C = C_IMPACT Phi_ta Phi_k`` (Ihmsen's rate of
generation, ``Phi_k Phi_ta`` per step), averaged over the neighbours within
``IMPACT_SMOOTH`` (3) d with the weight ``W``: the bubbles of one frame
stand for those taken in over their rise time, which the flow of one moment
does not hold, so each particle's air is spread over its neighbourhood, the
size of a bubble plume's eddies. ``C_IMPACT`` = 0.1 is a look parameter,
not one measured on this run: the bubbly layer just under a plunge point
holds 0.2 to 0.5 of air (plunging-jet measurements, Chanson 1997), but a
frame's potentials, spread over 3 d, reach 0.3 of ``C_IMPACT`` at most (the
quick_pool run at t = 1.86 s) and the medium fills the whole span; at 0.3
the raster drew the pool as an opaque white bank across the channel. The
value joins the nappe model's (the larger of the two).

Across the jet the optical depth is then ``1.5 Q_ext / d_b 2 phi int_0^inf C
(1 - C) dn`` (:func:`nappe_optical_depth`): at the quick preset (Tu = 1.5 %,
Tu_i = 0.93 %, breakup at 2 m of fall, beyond its 0.56 m) none down to
0.17 m of fall (clear), 0.2 at 0.2 m, 1.1 at 0.37 m (a white veil) and 1.9
at 0.56 m, the foot of the jet, seen face on (obliquely, more); at Tu_i = 1
% the synthetic jet of ``tests/test_whitewater.py`` has 0.3, 0.9, 1.9 and
3.1 at 0.2, 0.3, 0.5 and 0.8 m.
"""

from __future__ import annotations

import numpy as np

G = 9.81
KERNEL = 1.0          #: splat kernel width (d); None: cloud-in-cell (striped: the lattice is 2 cells apart)
SPREAD = 0.38         #: Ervine and Falvey's spread of a face per distance along the jet, over Tu
C_BROKEN = 0.01       #: void fraction of the bubbles in the drops and ligaments of the broken jet
BUBBLE_D = 2e-3       #: m, the bubbles' (and drops') diameter
Q_EXT = 2.0           #: extinction efficiency of bubbles and drops much larger than the wavelength


def void_fraction(vel: np.ndarray, surface: np.ndarray, broken: np.ndarray, d: float, tu: float,
                  *, spread: float = SPREAD, bubble_d: float = BUBBLE_D) -> np.ndarray:
    """(N,) void fraction of each water particle (module docstring).

    Parameters
    ----------
    vel : (N, 2) velocities (m/s).  surface : (N,) bool, surface particles.
    broken : (N,) bool, particles of fragments (the broken jet).
    d : particle diameter (m).  tu : turbulence intensity of the flow.
    """
    vel = np.asarray(vel, dtype=np.float64).reshape(-1, 2)
    X = (vel[:, 0] ** 2 + vel[:, 1] ** 2) / (2.0 * G)
    delta = spread * float(tu) * X
    c = np.where(np.asarray(surface, bool), np.minimum(0.5 * np.maximum(delta - bubble_d, 0.0) / d, 0.5), 0.0)
    return np.where(np.asarray(broken, bool), C_BROKEN, c)


def bubbles_per_point(c: np.ndarray, d: float, bubble_d: float = BUBBLE_D) -> np.ndarray:
    """Bubbles a point of void fraction ``c`` in a particle's volume ``d^3`` stands for."""
    return np.asarray(c, dtype=np.float64) * d ** 3 / (np.pi / 6.0 * bubble_d ** 3)


def extinction_cross_section(bubble_d: float = BUBBLE_D) -> float:
    """m^2 per bubble: ``Q_ext pi d_b^2 / 4``."""
    return Q_EXT * np.pi * bubble_d ** 2 / 4.0


def whitewater_points(points3: np.ndarray, c3: np.ndarray, d: float, *, bubble_d: float = BUBBLE_D,
                      min_c: float = 1e-3):
    """The points (P, 3) and bubble counts (P,) of the 3D particles whose void
    fraction is at least ``min_c``."""
    c3 = np.asarray(c3, dtype=np.float64).reshape(-1)
    keep = c3 >= min_c
    return np.asarray(points3, dtype=np.float64)[keep], bubbles_per_point(c3[keep], d, bubble_d)


# --------------------------------------------------------------------------- from the nappe model
#: stations grouped along the jet for the depth from the face, in particle diameters of arc length
GROUP_D = 3.0
#: points of each station's profile table across one face
PROFILE_POINTS = 400


def interfacial_air(c) -> np.ndarray:
    """``C (1 - C)``: the interfacial area of an air-water mixture of void fraction ``C`` over that of
    bubbles of the same size at ``C`` (``a = 6 C (1 - C) / d_b``, the parabolic law of the bubble
    count rate ``F / F_max = 4 C (1 - C)`` with ``a = 4 F / V``: Toombes and Chanson 2008, Chanson
    1997): bubbles where ``C`` is small, drops of the same size where it is near 1."""
    c = np.asarray(c, dtype=np.float64)
    return c * (1.0 - c)


def onset(a, bubble_d: float = BUBBLE_D) -> np.ndarray:
    """The share ``max(a - d_b, 0) / a`` of an aerated layer ``a`` (m) thick that holds bubbles: the
    part of the layer thinner than one bubble is a rough surface (drawn by the surface), not a
    bubbly mixture (the onset of aeration needs the disturbance to exceed the bubble size)."""
    a = np.asarray(a, dtype=np.float64)
    return np.where(a > bubble_d, (a - bubble_d) / np.maximum(a, 1e-300), 0.0)


def _profile_tables(st: dict, k: int, n_pts: int = PROFILE_POINTS, bubble_d: float = BUBBLE_D):
    """``(W, I)`` of station ``k`` on a grid of the distance ``u`` from the centreline out to where
    ``C`` = 1: the water ``W(u) = int_0^u (1 - C)`` and the interfacial air ``I(u) = phi int_0^u C (1 -
    C)`` of one face (m), ``C`` the model's profile (:func:`sim.nappe.void_fraction`), ``phi`` the
    :func:`onset` share of its aerated layer ``a_top``."""
    from sim.nappe import void_fraction as nappe_c

    b_core, y50, w, B_g = (float(st[key][k]) for key in ("b_core", "y50", "w", "B_g"))
    if not (w > 0.0 and np.isfinite(w)):
        half = 0.5 * B_g if np.isfinite(B_g) else 0.0
        return np.array([0.0, half]), np.array([0.0, 0.0])
    u = np.linspace(0.0, max(y50 + 6.0 * w, 0.5 * b_core), n_pts)
    c = nappe_c(u, b_core, y50, w)
    du = np.diff(u)
    mid = 0.5 * (c[1:] + c[:-1])
    W = np.concatenate([[0.0], np.cumsum((1.0 - mid) * du)])
    i_mid = 0.5 * (interfacial_air(c[1:]) + interfacial_air(c[:-1]))
    I = np.concatenate([[0.0], np.cumsum(i_mid * du)]) * float(onset(st["a_top"][k], bubble_d))
    return W, I


def nappe_stations(nappe: dict) -> dict:
    """The station table of a ``nappe.json`` object (:func:`sim.io.read_nappe_json`) as float arrays,
    with the rows whose position or profile is not finite left out."""
    st = {k: np.asarray(v, dtype=np.float64).reshape(-1) for k, v in nappe["stations"].items()}
    ok = np.ones(len(st["s"]), dtype=bool)
    for k in ("x", "y", "tx", "ty", "s", "h", "B_g", "b_core", "y50", "w"):
        ok &= np.isfinite(st[k])
    return {k: v[ok] for k, v in st.items()}


def nappe_void_fraction(pos: np.ndarray, nappe: dict, d: float, *, group_d: float = GROUP_D,
                        bubble_d: float = BUBBLE_D, with_station: bool = False, s_end: float | None = None):
    """(N,) the bubble-equivalent void fraction of each water particle ``pos`` (N, 2) from the nappe
    model's void-fraction profiles (module docstring, "From the nappe model").

    ``with_station``: also the (N,) station index of each particle (-1: not on the nappe).
    ``s_end``: the arc length where the jet lands in a pool (its foot); water beyond it is not
    on the nappe. None: the profiles run to the last station.
    """
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    n = len(pos)
    out = np.zeros(n)
    k_of = np.full(n, -1, dtype=np.int64)
    st = nappe_stations(nappe)
    K = len(st["s"])
    if n == 0 or K == 0:
        return (out, k_of) if with_station else out
    from scipy.spatial import cKDTree

    X = np.column_stack([st["x"], st["y"]])
    t = np.column_stack([st["tx"], st["ty"]])
    t /= np.maximum(np.hypot(t[:, 0], t[:, 1]), 1e-300)[:, None]
    nrm = np.column_stack([-t[:, 1], t[:, 0]])
    _, k = cKDTree(X).query(pos)
    rel = pos - X[k]
    along = (rel * t[k]).sum(1)
    across = (rel * nrm[k]).sum(1)
    # on the nappe: not upstream of its first station (the crest, the tank), and within the jet's
    # reach across it (the outer edges y90 and a few particles for the resolved sheet's wander)
    reach = 0.5 * st["B_g"][k] + np.maximum(st["xi"][k], 0.0) + 3.0 * d
    on = ~((k == 0) & (along < 0.0)) & (np.abs(across) <= reach)
    if s_end is not None:
        on &= st["s"][k] + along <= float(s_end)
    ds = float(np.median(np.diff(st["s"]))) if K > 1 else d
    G = max(1, int(round(group_d * d / max(ds, 1e-12))))
    tables = [_profile_tables(st, j, bubble_d=bubble_d) for j in range(K)]
    grp = k // G
    idx = np.flatnonzero(on)
    # the depth from the face: within each group of stations the frame's own sheet runs from its
    # lower face (the least offset across, less d/2) to its upper face; a particle holds the slice
    # of the group's water from its depth - d/2 to its depth + d/2, as a share of the whole
    order = idx
    g_on = grp[idx]
    ug, gi = np.unique(g_on, return_inverse=True)
    lo = np.full(len(ug), np.inf)
    hi = np.full(len(ug), -np.inf)
    np.minimum.at(lo, gi, across[idx])
    np.maximum.at(hi, gi, across[idx])
    lo, hi = lo[gi] - 0.5 * d, hi[gi] + 0.5 * d
    f0 = np.clip((across[idx] - 0.5 * d - lo) / (hi - lo), 0.0, 1.0)
    f1 = np.clip((across[idx] + 0.5 * d - lo) / (hi - lo), 0.0, 1.0)
    for j in np.unique(k[order]):
        sel = k[order] == j
        W, I = tables[j]
        Wt = float(W[-1])
        if Wt <= 0.0:
            continue
        w0, w1 = (2.0 * f0[sel] - 1.0) * Wt, (2.0 * f1[sel] - 1.0) * Wt

        def J(w):
            return np.sign(w) * np.interp(np.abs(w), W, I)

        out[order[sel]] = np.clip((J(w1) - J(w0)) / np.maximum(w1 - w0, 1e-300), 0.0, 1.0)
    k_of[on] = k[on]
    return (out, k_of) if with_station else out


def nappe_optical_depth(nappe: dict, bubble_d: float = BUBBLE_D) -> np.ndarray:
    """(K,) the optical depth across the whole jet at each station, normal to it, of the model's
    void fraction drawn as this module draws it: ``1.5 Q_ext / d_b * 2 phi int_0^inf C (1 - C) dn``
    (``phi``: :func:`onset`)."""
    st = nappe_stations(nappe)
    I = np.array([_profile_tables(st, j, bubble_d=bubble_d)[1][-1] for j in range(len(st["s"]))])
    return 1.5 * Q_EXT / bubble_d * 2.0 * I


# --------------------------------------------------------------------------- where the jet plunges
C_IMPACT = 0.1                 #: void fraction of the bubbly layer just under a plunge point
IMPACT_TA = (1.0, 4.0)         #: m/s, trapped-air thresholds (Ihmsen et al. 2012's tau_ta)
IMPACT_EK = (0.5, 3.0)        #: J/kg, kinetic-energy thresholds (tau_k)
IMPACT_H = 2.0                 #: d, the potentials' neighbourhood
IMPACT_SMOOTH = 3.0            #: d, the neighbourhood the air of one frame is spread over
IMPACT_RISE = 10.0             #: d, the pool's water reaches this far above its walls' top


def clamp(i, tau_min: float, tau_max: float) -> np.ndarray:
    """Ihmsen et al.'s ``Phi(I, tau_min, tau_max)``: 0 below ``tau_min``, 1 above ``tau_max``, linear
    between."""
    i = np.asarray(i, dtype=np.float64)
    return (np.minimum(i, tau_max) - np.minimum(i, tau_min)) / (tau_max - tau_min)


def trapped_air(pos: np.ndarray, vel: np.ndarray, d: float, h: float = IMPACT_H) -> np.ndarray:
    """(N,) Ihmsen et al. 2012's trapped-air potential ``sum_j |v_ij| (1 - v^_ij . x^_ij) W(x_ij)``
    (m/s; module docstring, "Where the jet plunges"), neighbours within ``h`` d."""
    from scipy.spatial import cKDTree

    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    vel = np.asarray(vel, dtype=np.float64).reshape(-1, 2)
    out = np.zeros(len(pos))
    if len(pos) < 2:
        return out
    r = h * d
    pairs = cKDTree(pos).query_pairs(r, output_type="ndarray")
    if not len(pairs):
        return out
    i, j = pairs[:, 0], pairs[:, 1]
    x = pos[i] - pos[j]
    v = vel[i] - vel[j]
    dist = np.hypot(x[:, 0], x[:, 1])
    speed = np.hypot(v[:, 0], v[:, 1])
    cos = (x * v).sum(1) / np.maximum(dist * speed, 1e-300)
    term = speed * (1.0 - cos) * np.maximum(1.0 - dist / r, 0.0)
    np.add.at(out, i, term)
    np.add.at(out, j, term)               # symmetric: v_ji . x_ji = v_ij . x_ij
    return out


def impact_void_fraction(pos: np.ndarray, vel: np.ndarray, d: float, pool: np.ndarray | None, *,
                         c_max: float = C_IMPACT, ta=IMPACT_TA, ek=IMPACT_EK,
                         smooth: float = IMPACT_SMOOTH, rise: float = IMPACT_RISE) -> np.ndarray:
    """(N,) the void fraction of the water ``pos``/``vel`` (N, 2) where the jet plunges into the pool
    (module docstring, "Where the jet plunges"); ``pool``: (P, 2) points of the pool's walls
    (:func:`mistviz.geometry.structure.pool_outline`), None: no pool, all zero."""
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    vel = np.asarray(vel, dtype=np.float64).reshape(-1, 2)
    out = np.zeros(len(pos))
    if pool is None or not len(pool) or not len(pos):
        return out
    plo, phi = np.min(pool, axis=0), np.max(pool, axis=0)
    inpool = ((pos[:, 0] >= plo[0]) & (pos[:, 0] <= phi[0]) & (pos[:, 1] >= plo[1])
              & (pos[:, 1] <= phi[1] + rise * d))
    idx = np.flatnonzero(inpool)
    if len(idx) < 2:
        return out
    p, v = pos[idx], vel[idx]
    g = clamp(trapped_air(p, v, d), *ta) * clamp(0.5 * (v[:, 0] ** 2 + v[:, 1] ** 2), *ek)
    from scipy.spatial import cKDTree

    r = smooth * d
    pairs = cKDTree(p).query_pairs(r, output_type="ndarray")
    num, den = g.copy(), np.ones(len(p))
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        w = np.maximum(1.0 - np.hypot(*(p[i] - p[j]).T) / r, 0.0)
        np.add.at(num, i, w * g[j])
        np.add.at(num, j, w * g[i])
        np.add.at(den, i, w)
        np.add.at(den, j, w)
    out[idx] = c_max * num / den
    return out
