"""The air boundary layer along the jet: thickness, friction velocity, profiles.

Gotoh, Hashimoto, Ikari and Sakai (2003), eqs. (7)-(12), as stated below. Seen
from the jet surface, the still air streams past the jet like
a turbulent boundary layer past a smooth wall.

- Thickness (8): ``delta = 0.38 (U_s x_fws / nu_a)^(-1/5) x_fws``.
- Friction velocity (9): ``U_s / u* = (1/kappa) ln(u* delta / nu_a) + C_s``,
  solved by :func:`scipy.optimize.brentq` on a bracket that holds exactly one
  root (below).
- Mean air velocity in the still-air frame, along the jet (7):
  ``U(y) = U_s - u* u+(u* y / nu_a)`` for ``y < delta``, 0 beyond, with the
  two-layer law of the wall ``u+ = y+`` in the viscous sublayer
  ``y+ <= yp_c`` and the log law ``u+ = ln(y+)/kappa + C_s`` above it.
  ``yp_c`` is where the two meet (11.45 for kappa = 0.41, C_s = 5.5), so ``U``
  is continuous and decreasing, equal to ``U_s`` at the surface, never above
  it, and exactly 0 at ``delta`` (the log law is the one (9) uses).
  Reichardt's or Spalding's composite laws were not chosen because they do not
  reach the log law exactly, so ``U(delta)`` would not be 0 with the ``u*`` of (9).
- Intensities (10)-(12), Nezu (1977) with the depth replaced by ``delta``:
  ``(2.3, 1.27, 1.63) u* exp(-y/delta)`` for (u', v', w'), at every ``y``
  (the formula is not cut off at ``delta``).
- Lagrangian time scale of the air-velocity fluctuations seen by a droplet
  (not in the paper; used by the ``ou`` turbulence model):
  ``T_L = c_TL l(y) / u*`` with Escudier's (1966) mixing length
  ``l = min(kappa y, lam delta)``, ``lam = 0.09``, floored at one viscous
  length ``nu_a / u*``. In the log layer this is ``kappa y / u*``, the
  estimate ``T_L = 2 sigma_v^2 / (C0 eps)`` with ``eps = u*^3/(kappa y)``
  (Thomson 1987; Rodean 1996) for ``sigma_v = 1.27 u*`` and ``C0 = 3.2``.

Regimes
-------
``turbulent``  ``Re_delta = U_s delta / nu_a > yp_c^2``: (9) has exactly one
               root with ``u* delta / nu_a > yp_c`` (bracket
               ``[nu_a yp_c / delta, U_s]``) and (9) holds to round-off.
``viscous``    ``0 < Re_delta <= yp_c^2``: the whole layer is viscous
               sublayer; ``U_s = u* u+(u* delta/nu_a)`` then gives
               ``u* = sqrt(U_s nu_a / delta)`` and a linear profile. It meets
               the turbulent branch continuously at ``Re_delta = yp_c^2``.
``none``       ``U_s = 0`` or ``x_fws = 0``: no layer, still air
               (``delta = 0``, ``u* = 0``, no turbulence).

References
----------
Gotoh H., Hashimoto Y., Ikari H., Sakai T. (2003), Postprocessor of particle
method for visual expression of falling water (in Japanese).
Nezu I. (1977), Turbulence intensities in open-channel flows, Proc. JSCE 261.
Escudier M. P. (1966), The distribution of mixing length in turbulent flows
near walls, Imperial College TWF/TN/1.
Thomson D. J. (1987), J. Fluid Mech. 180, 529-556.
Rodean H. C. (1996), Stochastic Lagrangian models of turbulent diffusion,
Meteorol. Monogr. 26(48).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from ..errors import UserError
from ..kernels import mist as K

#: Outer mixing length over delta (Escudier 1966).
LAMBDA_MIX = 0.09


def sublayer_edge(kappa: float, C_s: float) -> float:
    """``y+`` where the viscous sublayer ``u+ = y+`` meets the log law.

    The larger root of ``y+ = ln(y+)/kappa + C_s`` (above ``1/kappa``, where
    ``y+ - ln(y+)/kappa`` increases); 11.45 for kappa = 0.41, C_s = 5.5.
    """
    f = lambda yp: yp - math.log(yp) / kappa - C_s  # noqa: E731
    lo = 1.0 / kappa
    if f(lo) >= 0.0:
        raise UserError(f"With kappa = {kappa} and C_s = {C_s} the log law never meets the viscous "
                        f"sublayer; use C_s > {(1.0 + math.log(kappa)) / kappa:.3g}.")
    hi = max(2.0 * lo, 2.0 * C_s + 10.0)
    while f(hi) <= 0.0:
        hi *= 2.0
    return brentq(f, lo, hi, xtol=1e-14, rtol=4 * np.finfo(float).eps)


def thickness(U_s: float, x_fws: float, nu_a: float) -> float:
    """Eq. (8): ``delta = 0.38 (U_s x_fws / nu_a)^(-1/5) x_fws`` (0 when U_s or x_fws is 0)."""
    if U_s <= 0.0 or x_fws <= 0.0:
        return 0.0
    return 0.38 * (U_s * x_fws / nu_a) ** (-0.2) * x_fws


def friction_velocity(U_s: float, delta: float, nu_a: float, kappa: float, C_s: float,
                      yp_c: float | None = None) -> tuple[float, str]:
    """Friction velocity ``u*`` from (9) and the regime (see the module docstring).

    Returns
    -------
    u_star : float (m/s)
    regime : ``"turbulent"``, ``"viscous"`` or ``"none"``
    """
    if U_s <= 0.0 or delta <= 0.0:
        return 0.0, "none"
    if yp_c is None:
        yp_c = sublayer_edge(kappa, C_s)
    re_delta = U_s * delta / nu_a
    if re_delta <= yp_c * yp_c:
        return math.sqrt(U_s * nu_a / delta), "viscous"

    def f(u):  # u (ln(u delta/nu)/kappa + C_s) - U_s, increasing on the bracket
        return u * (math.log(u * delta / nu_a) / kappa + C_s) - U_s

    lo, hi = nu_a * yp_c / delta, U_s
    u = brentq(f, lo, hi, xtol=1e-300, rtol=4 * np.finfo(float).eps, maxiter=200)
    return u, "turbulent"


@dataclass(frozen=True, kw_only=True)
class BoundaryLayer:
    """The air layer along the jet at the breakup point (SI units).

    Attributes
    ----------
    U_s : jet surface velocity (m/s). x_fws : distance from the crest (m).
    nu_a : air kinematic viscosity (m^2/s). kappa, C_s : log-law constants.
    delta : thickness (m). u_star : friction velocity (m/s).
    yp_c : sublayer edge in wall units. regime : see the module docstring.
    lam, c_TL : mixing length and Lagrangian time-scale constants.
    """

    U_s: float
    x_fws: float
    nu_a: float
    kappa: float
    C_s: float
    delta: float
    u_star: float
    yp_c: float
    regime: str
    lam: float = LAMBDA_MIX
    c_TL: float = 1.0

    @property
    def y_sublayer(self) -> float:
        """Height of the sublayer edge (m), ``yp_c nu_a / u*`` (0 without a layer)."""
        return self.yp_c * self.nu_a / self.u_star if self.u_star > 0 else 0.0

    def _args(self):
        return (self.U_s, self.u_star, self.delta, self.nu_a, self.kappa, self.C_s, self.yp_c,
                self.lam, self.c_TL)

    def sample(self, y) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(U, sigma, T_L)`` at heights ``y`` (m): U (M,) still-air frame, sigma (M, 3), T_L (M,)."""
        y = np.ascontiguousarray(np.atleast_1d(np.asarray(y, dtype=np.float64)))
        return K.sample_air(y, *self._args())

    def velocity(self, y) -> np.ndarray:
        """Mean air velocity ``U(y)`` along the jet, still-air frame (m/s)."""
        return self.sample(y)[0]

    def intensities(self, y) -> np.ndarray:
        """``(M, 3)`` r.m.s. fluctuations (u', v', w') of (10)-(12) (m/s)."""
        return self.sample(y)[1]

    def lagrangian_time(self, y) -> np.ndarray:
        """Lagrangian time scale ``T_L(y)`` (s) of the ``ou`` model."""
        return self.sample(y)[2]

    def residual_9(self) -> float:
        """Relative residual of (9), ``|U_s/u* - ln(u* delta/nu_a)/kappa - C_s| / (U_s/u*)``."""
        lhs = self.U_s / self.u_star
        rhs = math.log(self.u_star * self.delta / self.nu_a) / self.kappa + self.C_s
        return abs(lhs - rhs) / abs(lhs)


def boundary_layer(U_s: float, x_fws: float, nu_a: float, kappa: float = 0.41, C_s: float = 5.5,
                   lam: float = LAMBDA_MIX, c_TL: float = 1.0) -> BoundaryLayer:
    """Build the air layer of eqs. (8)-(9) at the breakup point.

    Parameters
    ----------
    U_s : jet surface velocity (m/s), >= 0.
    x_fws : distance along the jet from the crest (m), >= 0.
    nu_a : kinematic viscosity of the air (m^2/s), > 0.
    kappa, C_s : von Karman constant and smooth-wall log-law constant.
    lam, c_TL : Escudier's outer mixing length over delta, and the factor of T_L.
    """
    if not (nu_a > 0.0 and math.isfinite(nu_a)):
        raise UserError(f"The air viscosity must be positive, not nu_a = {nu_a}; check mu_a and rho_a.")
    if U_s < 0.0 or x_fws < 0.0:
        raise UserError(f"U_s and x_fws must be >= 0, not {U_s} and {x_fws}.")
    yp_c = sublayer_edge(kappa, C_s)
    delta = thickness(U_s, x_fws, nu_a)
    u_star, regime = friction_velocity(U_s, delta, nu_a, kappa, C_s, yp_c)
    return BoundaryLayer(U_s=float(U_s), x_fws=float(x_fws), nu_a=float(nu_a), kappa=float(kappa),
                         C_s=float(C_s), delta=float(delta), u_star=float(u_star), yp_c=float(yp_c),
                         regime=regime, lam=float(lam), c_TL=float(c_TL))
