"""Numba kernels of the sub-particle-scale (SPS) mist model.

Flat ``@njit`` functions on arrays; :mod:`sim.mist` composes them. The physics
is Gotoh, Hashimoto, Ikari and Sakai (2003), eqs. (7)-(15); the module
docstring of :mod:`sim.mist.model` states the equations as used (with the
choices made where the paper is ambiguous), the frame, the release and the
integrator in full.

Symbols
-------
``U_s``      jet surface velocity (m/s)
``u_star``   friction velocity of the air layer (m/s)
``delta``    air boundary-layer thickness, eq. (8) (m)
``nu_a``     kinematic viscosity of the air (m^2/s)
``kappa``    von Karman constant; ``C_s`` smooth-wall log-law constant
``yp_c``     edge of the viscous sublayer in wall units (where ``y+`` equals
             the log law)
``lam``      outer mixing length over ``delta`` (Escudier 1966)
``c_TL``     Lagrangian time scale over ``l / u_star``
``d_m``      droplet diameter (m); ``rho``, ``rho_a`` water and air density
``C_M``      added-mass coefficient
``xi``       standardised air-velocity fluctuation seen by a droplet, (N, 3)
``useen``    air velocity seen by a droplet, jet-surface frame, (N, 3)

Positions and velocities are in the frame that moves with the jet surface:
``x`` along the jet, ``y`` normal to the surface into the air, ``z`` spanwise.

Random numbers come from one splitmix64 stream per droplet (Steele, Lea and
Flood 2014), seeded from ``(seed, stream, index)``, with Marsaglia polar normals, so
a cloud depends only on the seed: not on the number of threads, nor on how
``prange`` splits the droplets.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .conf import JIT, JIT_PARALLEL

TURB_NONE = 0
TURB_PAPER = 1
TURB_OU = 2
#: ``ou`` without the well-mixed drift (:func:`well_mixed_mean`), for benchmarks only
TURB_OU_NO_DRIFT = 3

#: Nezu (1977) intensity coefficients of eqs. (10)-(12): u', v', w' over u*.
C_U = 2.3
C_V = 1.27
C_W = 1.63

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_S32 = np.uint64(32)
_ONE = np.uint64(1)
_TWO53 = 1.0 / 9007199254740992.0


# ---------------------------------------------------------------- random --
@njit(**JIT)
def _mix64(z):
    """splitmix64 finaliser (a bijection of uint64)."""
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


@njit(**JIT)
def seed_streams(seed, stream, n):
    """Initial splitmix64 states of ``n`` independent per-droplet streams.

    Parameters
    ----------
    seed : int >= 0, the user's seed.
    stream : int >= 0, which cloud (0 front, 1 back, others for tests).
    n : number of droplets.

    Returns
    -------
    state : uint64 (n,)
    """
    out = np.empty(n, dtype=np.uint64)
    base = _mix64(np.uint64(seed) * _GOLDEN + np.uint64(stream) + _ONE)
    for i in range(n):
        out[i] = _mix64(base ^ _mix64(np.uint64(i) + _GOLDEN))
    return out


@njit(**JIT)
def _uniform(state):
    """Advance a splitmix64 state; return (new state, uniform in (0, 1])."""
    state = state + _GOLDEN
    z = _mix64(state)
    return state, (float(z >> _S11) + 1.0) * _TWO53


@njit(**JIT)
def _normal_pair(state):
    """Two independent standard normals by Marsaglia's polar method (Marsaglia and Bray 1964)."""
    while True:
        state, u1 = _uniform(state)
        state, u2 = _uniform(state)
        a = 2.0 * u1 - 1.0
        b = 2.0 * u2 - 1.0
        s = a * a + b * b
        if 0.0 < s < 1.0:
            f = math.sqrt(-2.0 * math.log(s) / s)
            return state, a * f, b * f


@njit(**JIT)
def _normal3(state, spare):
    """Three standard normals; ``spare`` carries a left-over normal (NaN if none)."""
    if math.isnan(spare):
        state, a, b = _normal_pair(state)
        state, c, spare = _normal_pair(state)
    else:
        a = spare
        state, b, c = _normal_pair(state)
        spare = math.nan
    return state, spare, a, b, c


@njit(**JIT)
def standard_normals(state, n):
    """``(n, 3)`` standard normals from one stream per row (for tests)."""
    out = np.empty((n, 3))
    for i in range(n):
        s, sp, a, b, c = _normal3(state[i], math.nan)
        state[i] = s
        out[i, 0] = a
        out[i, 1] = b
        out[i, 2] = c
    return out


# ---------------------------------------------------------- boundary layer --
@njit(**JIT)
def law_of_the_wall(yp, kappa, C_s, yp_c):
    """Two-layer smooth-wall law ``u+(y+)``: ``y+`` below ``yp_c``, the log law above.

    ``u+ = y+`` for ``y+ <= yp_c`` (viscous sublayer) and
    ``u+ = ln(y+) / kappa + C_s`` above; ``yp_c`` is where the two meet
    (11.45 for kappa = 0.41, C_s = 5.5), so ``u+`` is continuous and increasing.
    """
    if yp <= yp_c:
        return yp
    return math.log(yp) / kappa + C_s


@njit(**JIT)
def air_speed(y, U_s, u_star, delta, nu_a, kappa, C_s, yp_c):
    """Mean air velocity along the jet in the still-air frame, eq. (7) as fixed.

    ``U(y) = U_s - u* u+(u* y / nu_a)`` for ``0 <= y < delta`` and 0 beyond;
    ``U(0) = U_s``. Clipped to ``[0, U_s]`` against round-off at ``delta``.
    """
    if y >= delta or u_star <= 0.0:
        return 0.0
    if y <= 0.0:
        return U_s
    u = U_s - u_star * law_of_the_wall(u_star * y / nu_a, kappa, C_s, yp_c)
    if u < 0.0:
        return 0.0
    if u > U_s:
        return U_s
    return u


@njit(**JIT)
def intensity_scale(y, u_star, delta):
    """``u* exp(-y/delta)``: eqs. (10)-(12) are C_U, C_V, C_W times this; 0 without a layer."""
    if delta <= 0.0 or u_star <= 0.0:
        return 0.0
    return u_star * math.exp(-y / delta)


@njit(**JIT)
def lagrangian_time(y, u_star, delta, nu_a, kappa, lam, c_TL):
    """Lagrangian integral time ``T_L = c_TL max(l, nu_a/u*) / u*``, ``l = min(kappa y, lam delta)``.

    ``l`` is the mixing length of Escudier (1966); the floor is one viscous
    length, so ``T_L >= c_TL nu_a / u*^2``. Returns +inf without a layer.
    """
    if u_star <= 0.0:
        return math.inf
    ell = min(kappa * y, lam * delta)
    ell = max(ell, nu_a / u_star)
    return c_TL * ell / u_star


@njit(**JIT)
def sample_air(y, U_s, u_star, delta, nu_a, kappa, C_s, yp_c, lam, c_TL):
    """Mean velocity U (still-air frame), the three intensities and T_L at heights ``y``.

    Returns
    -------
    U : (M,) ; sigma : (M, 3) ; T_L : (M,)
    """
    m = y.shape[0]
    U = np.empty(m)
    sig = np.empty((m, 3))
    TL = np.empty(m)
    for i in range(m):
        U[i] = air_speed(y[i], U_s, u_star, delta, nu_a, kappa, C_s, yp_c)
        s = intensity_scale(y[i], u_star, delta)
        sig[i, 0] = C_U * s
        sig[i, 1] = C_V * s
        sig[i, 2] = C_W * s
        TL[i] = lagrangian_time(y[i], u_star, delta, nu_a, kappa, lam, c_TL)
    return U, sig, TL


# ------------------------------------------------------------- fluctuation --
@njit(**JIT)
def ou_coefficients(eps):
    """Coefficients of the exact Ornstein-Uhlenbeck step, ``eps = dt / T_L >= 0``.

    For a unit-variance OU process ``xi`` with time scale ``T_L``, the value at
    the end of a step and its mean over the step, given the start value
    ``xi0``, are jointly Gaussian:

    ``xi1 = a xi0 + b eta1``,
    ``J = (1/dt) int xi dt = p xi0 + A eta1 + B eta2``,

    with ``m = 1 - a = 1 - exp(-eps)``, ``b = sqrt(1 - a^2)``, ``p = m/eps``,
    ``A = p sqrt(m/(2 - m))`` (from ``cov(xi1, J) = m^2/eps``) and
    ``B^2 = (2 eps - 2 m - m^2 - m^3/(2 - m)) / eps^2`` (from
    ``var(J) = (2 eps - 2 m - m^2)/eps^2``; Gillespie 1996, Phys. Rev. E 54,
    2084). ``B^2`` uses its series ``eps/6 - eps^3/60 + 17 eps^5/10080 -
    31 eps^7/181440`` below ``eps = 0.1``. ``eps = 0`` (frozen) gives
    ``(1, 0, 1, 0, 0)``.

    Returns
    -------
    a, b, p, A, B : floats
    """
    em = math.expm1(-eps)
    m = -em
    a = 1.0 + em
    b = math.sqrt(max(0.0, m * (2.0 - m)))
    if eps < 1e-8:
        p = 1.0 - 0.5 * eps
    else:
        p = m / eps
    A = p * math.sqrt(max(0.0, m / (2.0 - m)))
    if eps < 0.1:
        e2 = eps * eps
        B2 = eps * (1.0 / 6.0 - e2 * (1.0 / 60.0 - e2 * (17.0 / 10080.0 - e2 * 31.0 / 181440.0)))
    else:
        B2 = (2.0 * eps - 2.0 * m - m * m - m * m * m / (2.0 - m)) / (eps * eps)
    return a, b, p, A, math.sqrt(max(0.0, B2))


@njit(**JIT)
def _ou_step(x, a, b, p, A, B, state):
    """One exact OU step of one component: (new state, xi at the end, mean over the step)."""
    state, e1, e2 = _normal_pair(state)
    return state, a * x + b * e1, p * x + A * e1 + B * e2


@njit(**JIT)
def _ou_step_drift(x, mean, a, b, p, A, B, state):
    """:func:`_ou_step` of an OU process that relaxes to ``mean`` instead of 0."""
    state, e1, e2 = _normal_pair(state)
    return state, mean + a * (x - mean) + b * e1, mean + p * (x - mean) + A * e1 + B * e2


@njit(**JIT)
def well_mixed_mean(s, delta, TL):
    """Level ``T_L d(sigma_v)/dy`` to which the normal ``xi`` relaxes (well-mixed drift).

    ``s = u* exp(-y/delta)`` is the intensity scale at the height
    (:func:`intensity_scale`), ``TL`` the Lagrangian time there.

    Thomson (1987), "Criteria for the selection of stochastic models of
    particle trajectories in turbulent flows", J. Fluid Mech. 180, 529-556:
    in stationary Gaussian turbulence whose intensity ``sigma(y)`` varies
    with height the one-dimensional well-mixed model is
    ``du = -u/T_L dt + (1/2) d(sigma^2)/dy (1 + u^2/sigma^2) dt + sqrt(2 sigma^2/T_L) dW``.
    For the standardised ``xi = u / sigma`` (Ito's rule, ``dy = u dt``) the
    ``u^2`` terms cancel and it reads
    ``dxi = -(xi - T_L sigma')/T_L dt + sqrt(2/T_L) dW``: an OU process that
    relaxes to ``T_L sigma'``, ``sigma' = -C_V u* exp(-y/delta)/delta`` for
    eq. (11). Without it, tracers released uniformly drain out of the
    strongly turbulent air next to the jet (to 0.74 of uniform below
    ``0.2 delta`` after 0.1 s). The fluctuations along the jet and across it
    vary with ``y`` only and are uncorrelated with ``v'``: for them the
    correction on ``xi`` is zero. 0 without a layer (``s = 0``).
    """
    if s <= 0.0 or delta <= 0.0 or not TL < math.inf:
        return 0.0
    return -TL * C_V * s / delta


@njit(**JIT)
def fluctuation_series(mode, y, xi, state, n_steps, dt, u_star, delta, nu_a, kappa, lam, c_TL,
                       drift=False):
    """Air-velocity fluctuations seen at fixed heights over ``n_steps`` steps (for tests).

    Runs the fluctuation updates of :func:`advance_droplets` with the
    droplets held at heights ``y``: ``paper`` a fresh normal per step,
    ``ou`` the exact OU step of :func:`ou_coefficients`, with the well-mixed
    drift of the normal component (:func:`well_mixed_mean`) when ``drift``
    (a droplet held in place then sees a mean ``v'``). Returns
    ``(inst, mean)``, each ``(n_steps, M, 3)`` in m/s: the fluctuation at the
    end of each step and its mean over the step (``paper``: the value drawn
    for the step). ``xi`` and ``state`` are advanced in place.
    """
    m = y.shape[0]
    out = np.empty((n_steps, m, 3))
    outj = np.empty((n_steps, m, 3))
    for i in range(m):
        s = intensity_scale(y[i], u_star, delta)
        TL = lagrangian_time(y[i], u_star, delta, nu_a, kappa, lam, c_TL)
        a, b, p, A, B = ou_coefficients(dt / TL)
        mv = well_mixed_mean(s, delta, TL) if drift else 0.0
        st = state[i]
        sp = math.nan
        x0, x1, x2 = xi[i, 0], xi[i, 1], xi[i, 2]
        for n in range(n_steps):
            if mode == TURB_OU:
                st, x0, j0 = _ou_step(x0, a, b, p, A, B, st)
                st, x1, j1 = _ou_step_drift(x1, mv, a, b, p, A, B, st)
                st, x2, j2 = _ou_step(x2, a, b, p, A, B, st)
            elif mode == TURB_PAPER:
                j0, j1, j2 = x0, x1, x2
                st, sp, x0, x1, x2 = _normal3(st, sp)
            else:
                x0 = x1 = x2 = j0 = j1 = j2 = 0.0
            out[n, i, 0], out[n, i, 1], out[n, i, 2] = _seen(0.0, s, x0, x1, x2)
            outj[n, i, 0], outj[n, i, 1], outj[n, i, 2] = _seen(0.0, s, j0, j1, j2)
        xi[i, 0], xi[i, 1], xi[i, 2] = x0, x1, x2
        state[i] = st
    return out, outj


# --------------------------------------------------------------- droplets --
@njit(**JIT)
def drag_rate(w, d_m, nu_a, k_stokes):
    """Drag rate ``k`` (1/s) of eqs. (14)-(15) at relative speed ``w``.

    ``(3/4)(rho_a/d_m) C_D |w| / (rho + C_M rho_a)`` with
    ``C_D = 24/Re (1 + 0.15 Re^0.687)`` is ``k_stokes (1 + 0.15 Re^0.687)``,
    ``k_stokes = 18 mu_a / (d_m^2 (rho + C_M rho_a))``: no division by Re, and
    Stokes drag at Re -> 0.
    """
    re = w * d_m / nu_a
    return k_stokes * (1.0 + 0.15 * re ** 0.687)


@njit(**JIT)
def _exp_factors(z):
    """``(exp(-z), (1 - exp(-z))/z, (z - 1 + exp(-z))/z^2)`` for ``z >= 0``, from one expm1.

    Series below ``z = 1e-2`` (truncation below 1e-14), so that ``z -> 0``
    (no drag) gives ``(1, 1, 1/2)`` without division by zero.
    """
    if z < 1e-2:
        f1 = 1.0 - z * (0.5 - z * (1.0 / 6.0 - z * (1.0 / 24.0 - z * (1.0 / 120.0 - z / 720.0))))
        f2 = 0.5 - z * (1.0 / 6.0 - z * (1.0 / 24.0 - z * (1.0 / 120.0 - z * (1.0 / 720.0 - z / 5040.0))))
        return 1.0 - z * f1, f1, f2
    em = math.expm1(-z)
    return 1.0 + em, -em / z, (z + em) / (z * z)


@njit(**JIT)
def _air_mean(y, U_s, u_star, delta, nu_a, kappa, C_s, yp_c):
    """Mean air velocity along x in the jet-surface frame, ``U(y) - U_s``, and ``u* exp(-y/delta)``."""
    return (air_speed(y, U_s, u_star, delta, nu_a, kappa, C_s, yp_c) - U_s,
            intensity_scale(y, u_star, delta))


@njit(**JIT)
def _seen(um, s, x0, x1, x2):
    """Air velocity seen: mean ``um`` along x plus the intensities (10)-(12) times ``xi``."""
    return um + C_U * s * x0, C_V * s * x1, C_W * s * x2


@njit(**JIT_PARALLEL)
def init_air_seen(pos, xi, useen, U_s, u_star, delta, nu_a, kappa, C_s, yp_c):
    """Fill ``useen`` (N, 3) from positions and standardised fluctuations."""
    for i in prange(pos.shape[0]):
        um, s = _air_mean(pos[i, 1], U_s, u_star, delta, nu_a, kappa, C_s, yp_c)
        a, b, c = _seen(um, s, xi[i, 0], xi[i, 1], xi[i, 2])
        useen[i, 0] = a
        useen[i, 1] = b
        useen[i, 2] = c


@njit(**JIT)
def _drift_f(p, v, c, ag, tau, e, f1, f2):
    """:func:`_drift` with the factors ``_exp_factors(k tau)`` given."""
    w = c - v
    return p + c * tau - w * tau * f1 + ag * tau * tau * f2, c - w * e + ag * tau * f1


@njit(**JIT)
def _drift(p, v, c, ag, k, tau):
    """Exact position and velocity after ``tau`` for ``dv/dt = k (c - v) + ag`` (one component)."""
    e, f1, f2 = _exp_factors(k * tau)
    return _drift_f(p, v, c, ag, tau, e, f1, f2)


@njit(**JIT)
def _wall_time(py, vy, cy, ag_y, k, h):
    """First time in ``(0, h]`` at which the drift of :func:`_drift` reaches ``y = 0``.

    Called when ``y(0) = py >= 0`` and ``y(h) < 0``; bisection to ``h 2^-52``.
    """
    lo = 0.0
    hi = h
    for _ in range(52):
        mid = 0.5 * (lo + hi)
        y, _v = _drift(py, vy, cy, ag_y, k, mid)
        if y < 0.0:
            hi = mid
        else:
            lo = mid
    return hi


@njit(**JIT_PARALLEL)
def advance_droplets(pos, vel, xi, useen, state, spare, hits, n_steps, dt, mode,
                     g_x, g_y, d_m, rho, rho_a, mu_a, C_M,
                     U_s, u_star, delta, kappa, C_s, yp_c, lam, c_TL):
    """Advance every droplet by ``n_steps`` steps of ``dt`` (all arrays in place).

    Parameters
    ----------
    pos, vel : (N, 3) position (m) and velocity (m/s), jet-surface frame.
    xi : (N, 3) standardised fluctuation; useen : (N, 3) air velocity seen.
    state : uint64 (N,) random streams; spare : (N,) cached normal (NaN none).
    hits : int64 (N,) count of reflections at the jet surface.
    n_steps, dt : number and length (s) of the steps.
    mode : TURB_NONE, TURB_PAPER or TURB_OU (TURB_OU_NO_DRIFT: without the
        well-mixed drift, for benchmarks).
    g_x, g_y : gravity along x and y (m/s^2) in the jet frame.
    d_m, rho, rho_a, mu_a, C_M : droplet and air properties (SI).
    U_s, u_star, delta, kappa, C_s, yp_c, lam, c_TL : the air layer.

    Notes
    -----
    Eq. (14) divided by ``(rho + C_M rho_a)`` reads
    ``du_p/dt = k (u - u_p) + a_g + beta du/dt`` with the drag rate ``k`` of
    :func:`drag_rate`, ``a_g = (rho - rho_a) g / (rho + C_M rho_a)`` and
    ``beta = rho_a (1 + C_M) / (rho + C_M rho_a)``.

    Each step holds the air velocity ``u`` and ``k`` (taken at the relative
    velocity ``u - u_p``) fixed at step values and integrates exactly
    (exponential integrator): with ``z = k dt``, ``e = exp(-z)``,

    ``u_p' = e u_p + (1 - e) u + a_g dt phi1(z)``,
    ``x' = x + u dt + (u_p - u) dt phi1(z) + a_g dt^2 phi2(z)``,

    ``phi1 = (1 - e)/z``, ``phi2 = (z - 1 + e)/z^2`` (:func:`_exp_factors`):
    stable and exact at the fixed point for any ``dt / tau_p``. ``u`` is the
    mean air velocity at the start of the step plus, for ``ou``, the
    intensities times the exact mean of the OU process over the step (sampled
    jointly with its end value, :func:`ou_coefficients`), so that a step
    longer than ``T_L`` does not hold one fluctuation for the whole step; for
    ``paper``, the fresh draw of the step.

    A droplet that reaches ``y = 0`` within a step is stopped there (the
    time found by bisection on the exact drift), reflected specularly (normal
    velocity, and the normal components of ``xi`` and of the air velocity
    seen, mirrored: perfect reflection, Wilson and Flesch 1993) and drifts on
    for the rest of the step. Mirroring only the end-of-step position instead
    would let gravity act below the wall and pump energy into every bounce
    (an error of order ``g dt`` in the bounce speed). Then the air velocity
    seen is sampled at the new position and the ``du/dt`` term is integrated as
    ``beta * (u_new - u_old)``, the change of the air velocity seen by the
    droplet over the step (its material derivative along the path,
    integrated over the step).
    """
    nu_a = mu_a / rho_a
    denom = rho + C_M * rho_a
    k_st = 18.0 * mu_a / (d_m * d_m * denom)
    ag_x = (rho - rho_a) * g_x / denom
    ag_y = (rho - rho_a) * g_y / denom
    beta = rho_a * (1.0 + C_M) / denom
    for i in prange(pos.shape[0]):
        px, py, pz = pos[i, 0], pos[i, 1], pos[i, 2]
        vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
        x0, x1, x2 = xi[i, 0], xi[i, 1], xi[i, 2]
        ux, uy, uz = useen[i, 0], useen[i, 1], useen[i, 2]
        st = state[i]
        sp = spare[i]
        nh = hits[i]
        TL_prev = -1.0
        a = b = p = A = B = 0.0
        # mean air velocity (jet frame) and intensity scale at the current height
        um, s = _air_mean(py, U_s, u_star, delta, nu_a, kappa, C_s, yp_c)
        for n in range(n_steps):
            if mode == TURB_OU or mode == TURB_OU_NO_DRIFT:
                TL = lagrangian_time(py, u_star, delta, nu_a, kappa, lam, c_TL)
                if TL != TL_prev:     # T_L is constant at the floor and in the outer layer
                    a, b, p, A, B = ou_coefficients(dt / TL)
                    TL_prev = TL
                st, x0, j0 = _ou_step(x0, a, b, p, A, B, st)
                mv = well_mixed_mean(s, delta, TL) if mode == TURB_OU else 0.0
                st, x1, j1 = _ou_step_drift(x1, mv, a, b, p, A, B, st)
                st, x2, j2 = _ou_step(x2, a, b, p, A, B, st)
                cx, cy, cz = _seen(um, s, j0, j1, j2)
            else:
                cx, cy, cz = ux, uy, uz
            wx = cx - vx
            wy = cy - vy
            wz = cz - vz
            k = drag_rate(math.sqrt(wx * wx + wy * wy + wz * wz), d_m, nu_a, k_st)
            # exact drift over the step; a droplet that reaches y = 0 is
            # stopped there, reflected, and drifts on for the rest of the step
            rem = dt
            for _hop in range(16):
                e, f1, f2 = _exp_factors(k * rem)
                qy, wvy = _drift_f(py, vy, cy, ag_y, rem, e, f1, f2)
                if qy >= 0.0 or _hop == 15:
                    px, vx = _drift_f(px, vx, cx, ag_x, rem, e, f1, f2)
                    pz, vz = _drift_f(pz, vz, cz, 0.0, rem, e, f1, f2)
                    py, vy = qy, wvy
                    if py < 0.0:      # more than 15 hops in one step: mirror
                        py = -py
                        vy = -vy
                    break
                tau = _wall_time(py, vy, cy, ag_y, k, rem)
                e, f1, f2 = _exp_factors(k * tau)
                px, vx = _drift_f(px, vx, cx, ag_x, tau, e, f1, f2)
                pz, vz = _drift_f(pz, vz, cz, 0.0, tau, e, f1, f2)
                _q, vy = _drift_f(py, vy, cy, ag_y, tau, e, f1, f2)
                py = 0.0
                vy = -vy
                cy = -cy
                x1 = -x1
                uy = -uy
                nh += 1
                rem -= tau
                if rem <= 0.0:
                    break
            if mode == TURB_PAPER:
                st, sp, x0, x1, x2 = _normal3(st, sp)
            um, s = _air_mean(py, U_s, u_star, delta, nu_a, kappa, C_s, yp_c)
            nx, ny, nz = _seen(um, s, x0, x1, x2)
            vx += beta * (nx - ux)
            vy += beta * (ny - uy)
            vz += beta * (nz - uz)
            ux, uy, uz = nx, ny, nz
        pos[i, 0], pos[i, 1], pos[i, 2] = px, py, pz
        vel[i, 0], vel[i, 1], vel[i, 2] = vx, vy, vz
        xi[i, 0], xi[i, 1], xi[i, 2] = x0, x1, x2
        useen[i, 0], useen[i, 1], useen[i, 2] = ux, uy, uz
        state[i] = st
        spare[i] = sp
        hits[i] = nh
