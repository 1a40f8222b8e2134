"""Air boundary layer along the jet: eqs. (8)-(12) of Gotoh et al. (2003), as
sim.mist.boundary_layer states them.

Tolerances: the closed forms (U(0), U at and beyond delta, the intensities,
the viscous-sublayer slope) are exact up to round-off, checked to 1e-12
relative; the friction velocity satisfies (9) to 1e-10 relative (brentq to
machine precision); monotonicity is checked on a 20,001-point grid with
zero tolerance; the continuity checks allow the profile slope times the
probe offset.
"""

import math

import numpy as np
import pytest

from sim.errors import UserError
from sim.mist.boundary_layer import boundary_layer, friction_velocity, sublayer_edge, thickness

NU_A = 1.813e-5 / 1.204
CASES = [(2.0, 0.1), (5.0, 0.3), (10.0, 1.0), (1.0, 0.05), (0.6, 0.05)]


@pytest.mark.parametrize("U_s,x_fws", CASES)
def test_profile_ends_and_friction_velocity(U_s, x_fws):
    """U(0) = U_s, U(delta) = 0 and beyond, (9) holds to 1e-10, delta is (8)."""
    bl = boundary_layer(U_s, x_fws, NU_A)
    assert bl.regime == "turbulent"
    assert bl.delta == pytest.approx(0.38 * (U_s * x_fws / NU_A) ** -0.2 * x_fws, rel=1e-14)
    assert bl.residual_9() < 1e-10
    U = bl.velocity([0.0, bl.delta, 1.5 * bl.delta, 10 * bl.delta])
    assert U[0] == U_s
    assert np.all(U[1:] == 0.0)
    # just below delta the log law is within one ulp-scale of zero
    assert abs(bl.velocity(bl.delta * (1 - 1e-12))[0]) < 1e-9 * U_s


@pytest.mark.parametrize("U_s,x_fws", CASES)
def test_profile_monotone_bounded_continuous(U_s, x_fws):
    """Non-increasing, within [0, U_s]; linear sublayer slope u*^2/nu_a; continuous at its edge."""
    bl = boundary_layer(U_s, x_fws, NU_A)
    y = np.linspace(0.0, 1.2 * bl.delta, 20001)
    U = bl.velocity(y)
    assert np.all(np.diff(U) <= 0.0)
    assert U.max() <= U_s and U.min() >= 0.0
    ys = 0.5 * bl.y_sublayer
    assert (U_s - bl.velocity(ys)[0]) / ys == pytest.approx(bl.u_star ** 2 / NU_A, rel=1e-12)
    yc, eps = bl.y_sublayer, 1e-9 * bl.y_sublayer
    jump = abs(bl.velocity(yc - eps)[0] - bl.velocity(yc + eps)[0])
    assert jump <= 2 * eps * bl.u_star ** 2 / NU_A * 1.0001


def test_sublayer_edge_and_reference_friction_velocity():
    """yp_c solves y+ = ln(y+)/kappa + C_s (11.4453 for 0.41, 5.5); u* of the default layer."""
    yc = sublayer_edge(0.41, 5.5)
    assert yc == pytest.approx(math.log(yc) / 0.41 + 5.5, rel=1e-14)
    assert yc == pytest.approx(11.4453, abs=1e-4)
    bl = boundary_layer(2.0, 0.1, NU_A)
    # independent check of (9) by bisection in plain Python
    lo, hi = 1e-3, 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        f = mid * (math.log(mid * bl.delta / NU_A) / 0.41 + 5.5) - 2.0
        lo, hi = (mid, hi) if f < 0 else (lo, mid)
    assert bl.u_star == pytest.approx(lo, rel=1e-12)


def test_intensities_eqs_10_12():
    """sigma = (2.3, 1.27, 1.63) u* exp(-y/delta) exactly, also beyond delta."""
    bl = boundary_layer(2.0, 0.1, NU_A)
    y = np.array([0.0, 0.3, 1.0, 2.0]) * bl.delta
    sig = bl.intensities(y)
    want = np.outer(np.exp(-y / bl.delta), [2.3, 1.27, 1.63]) * bl.u_star
    np.testing.assert_allclose(sig, want, rtol=1e-14, atol=0)


def test_lagrangian_time_scale():
    """T_L = c_TL min(kappa y, lam delta)/u*, floored at nu_a/u*^2."""
    bl = boundary_layer(2.0, 0.1, NU_A)
    us = bl.u_star
    y = np.array([0.0, 0.1, 0.15, 0.5, 3.0]) * bl.delta
    TL = bl.lagrangian_time(y)
    ell = np.maximum(np.minimum(0.41 * y, 0.09 * bl.delta), NU_A / us)
    np.testing.assert_allclose(TL, ell / us, rtol=1e-14)
    assert TL[0] == pytest.approx(NU_A / us ** 2, rel=1e-14)


def test_viscous_regime_meets_turbulent_branch():
    """Below Re_delta = yp_c^2 the layer is all sublayer (u* = sqrt(U_s nu/delta), linear U);
    u* is continuous across the switch (1e-6 relative for a 1e-8 step in Re)."""
    yc = sublayer_edge(0.41, 5.5)
    delta = 1e-3
    U_edge = yc * yc * NU_A / delta
    u_lo, r_lo = friction_velocity(U_edge * (1 - 1e-8), delta, NU_A, 0.41, 5.5)
    u_hi, r_hi = friction_velocity(U_edge * (1 + 1e-8), delta, NU_A, 0.41, 5.5)
    assert (r_lo, r_hi) == ("viscous", "turbulent")
    assert u_hi == pytest.approx(u_lo, rel=1e-6)
    bl = boundary_layer(0.02, 0.005, NU_A)
    assert bl.regime == "viscous"
    y = np.linspace(0, bl.delta, 11)
    np.testing.assert_allclose(bl.velocity(y), 0.02 * (1 - y / bl.delta), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("U_s,x_fws", [(0.0, 0.1), (2.0, 0.0), (0.0, 0.0), (2.0, 1e-12), (1e-12, 0.1)])
def test_degenerate_layers_are_finite(U_s, x_fws):
    """U_s = 0 or x_fws = 0: still air, no turbulence (delta = u* = 0); tiny values: finite."""
    bl = boundary_layer(U_s, x_fws, NU_A)
    U, sig, TL = bl.sample(np.array([0.0, 1e-6, 1e-3, 1.0]))
    assert np.all(np.isfinite(U)) and np.all(np.isfinite(sig))
    assert np.all(U >= 0) and np.all(U <= U_s)
    assert math.isfinite(bl.delta) and math.isfinite(bl.u_star)
    if U_s == 0.0 or x_fws == 0.0:
        assert bl.regime == "none" and bl.delta == 0.0 and bl.u_star == 0.0
        assert np.all(sig == 0.0) and np.all(U[1:] == 0.0)
        assert thickness(U_s, x_fws, NU_A) == 0.0


def test_bad_log_law_constants():
    """A C_s for which the log law never meets the sublayer is a UserError naming the fix."""
    with pytest.raises(UserError, match="C_s"):
        boundary_layer(2.0, 0.1, NU_A, C_s=0.1)
