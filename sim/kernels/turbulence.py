"""Sub-particle-scale turbulence: Smagorinsky eddy viscosity and a synthetic-eddy forcing.

Two parts, both numba, composed by :class:`sim.mps.MPSScheme` when the
turbulence intensity ``Tu`` of the configuration is above zero.

1. SPS eddy viscosity (Gotoh, Shibahara and Sakai 2001): the stress of the
   motions below the particle scale is closed by a Smagorinsky (1963) eddy
   viscosity ``nu_t = (C_s d)^2 |S|``, ``|S| = sqrt(2 S_ij S_ij)``, with
   the strain rate ``S`` of the particle velocities (MPS gradient,
   :func:`strain_rate`). The stress divergence is taken in the Laplacian
   form with the pair viscosity ``(nu_t,i + nu_t,j) / 2`` (Shao and Gotoh
   2005 use the same pairwise form in ISPH): ``a_i = 2 D / (lambda n0)
   sum_j nu_ij (u_j - u_i) w_ij`` (:func:`eddy_laplacian`), antisymmetric
   in the pair, so momentum is conserved and kinetic energy only drops.
   It dissipates: alone it can only damp fluctuations.

2. Fluctuations of the approach flow: a time-correlated, spatially
   correlated, solenoidal random velocity field ``u'(x, t)`` of standard
   deviation ``sigma = Tu U`` per component.

   * Space: a stream function on a square grid of spacing ``s`` (nodes
     ``g``), ``psi(x) = A sum_g psi_g K(x - x_g)``, ``K`` close to ``exp(-|x - x_g|^2 / (2 s^2))``, with
     ``u' = (d psi / dy, -d psi / dx)`` (divergence-free, so the pressure
     projection of the scheme keeps it). This is the digital-filter
     generator of Klein, Sadiki and Janicka (2003) with a Gaussian filter,
     applied to a stream function as in Kempf, Klein and Janicka (2005);
     each node is one synthetic eddy of Jarrin et al. (2006) with a fixed
     centre. The Gaussian is tapered to zero value and slope at ``3 s``
     (:func:`kernel_1d`), so the field is smooth where a point's set of
     nodes changes. With unit-variance node amplitudes the variance of
     either component is ``(A / s)^2 S0 S1``, the grid sums of the squared
     kernel and of its squared slope (:func:`kernel_sums`; for the untapered
     Gaussian ``S0 S1 = pi / 2``, and their ripple with the position is
     ``exp(-pi^2) = 5e-5`` for a grid spacing equal to ``s``), so ``A =
     sigma s / sqrt(S0 S1)``. The velocity correlation at a separation
     ``r`` across the component is the kernel's autocorrelation (close to
     ``exp(-r^2 / (4 s^2))``); its integral, the integral length ``L``, is
     1.43 s (:func:`integral_length_factor`; ``sqrt(pi) s`` untapered), so
     ``s = L / 1.43``.
   * Time: each node amplitude is an Ornstein-Uhlenbeck (Langevin) process
     of integral time ``T``, sampled on a clock of step ``T / CLOCK_PER_T``
     through its moving-average form ``psi_k = sqrt(1 - a^2) sum_m a^m
     xi_{k-m}``, ``a = exp(-dt_c / T)`` (Xie and Castro 2008 give the same
     exponential correlation to a digital filter), truncated after
     ``MEMORY_T`` integral times and renormalised; between ticks the
     amplitude is linearly interpolated and renormalised to unit variance.
     The field is then a pure function of the seed, the time and the
     position: reruns and resumed runs give the same bytes, and no state is
     kept between steps.
   * Random stream: one standard normal per (seed, tick, node) from a
     counter-based generator (SplitMix64 hashing, Steele, Lea and Flood
     2014; Box-Muller), so the stream belongs to the grid, not to the order
     in which particles are visited.

   How the particles receive it (:func:`forcing_increment`): over a step a
   fluid particle that is in the forcing region at its predicted position
   ``x' = x + dt u`` gets the increment ``chi(x') u'(x', t + dt) - chi(x)
   u'(x, t)`` of the field along its path, ``chi`` the region's smooth
   indicator. Summed over its steps the added velocity telescopes to
   ``chi u'`` at its current place and time: inside the region every
   particle carries exactly the prescribed fluctuation on top of the
   flow's own velocity, whatever its residence time; one that leaves
   through a ramped side gives it back; one that leaves through the
   downstream cut keeps the fluctuation of its last step inside and
   carries it into the nappe, where only the flow (and the SPS viscosity)
   acts on it. The forcing has zero mean, so the mean discharge is the
   flow's own.

Symbols: ``s`` the eddy size (m), ``T`` the integral time (s), ``sigma`` the
fluctuation per component (m/s), ``chi`` the region's indicator (0 to 1).

References
----------
H. Gotoh, T. Shibahara and T. Sakai, Sub-particle-scale turbulence model for
the MPS method - Lagrangian flow model for hydraulic engineering, Comput.
Fluid Dyn. J. 9(4) (2001) 339-347.
J. Smagorinsky, General circulation experiments with the primitive
equations, Mon. Weather Rev. 91 (1963) 99-164.
S. Shao and H. Gotoh, Turbulence particle models for tracking free
surfaces, J. Hydraul. Res. 43(3) (2005) 276-289.
M. Klein, A. Sadiki and J. Janicka, A digital filter based generation of
inflow data for spatially developing direct numerical or large eddy
simulations, J. Comput. Phys. 186 (2003) 652-665.
A. Kempf, M. Klein and J. Janicka, Efficient generation of initial- and
inflow-conditions for transient turbulent flows in arbitrary geometries,
Flow Turbul. Combust. 74 (2005) 67-84.
N. Jarrin, S. Benhamadouche, D. Laurence and R. Prosser, A synthetic-eddy
method for generating inflow conditions for large-eddy simulations, Int. J.
Heat Fluid Flow 27 (2006) 585-593.
Z.-T. Xie and I. P. Castro, Efficient generation of inflow conditions for
large eddy simulation of street-scale flows, Flow Turbul. Combust. 81
(2008) 449-470.
G. L. Steele, D. Lea and C. H. Flood, Fast splittable pseudorandom number
generators, OOPSLA (2014) 453-472.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .conf import JIT, JIT_PARALLEL
from .weights import weight

#: clock ticks of the amplitudes per integral time
CLOCK_PER_T = 4
#: integral times kept in the moving-average form of the OU process (weight of the tail: exp(-2 MEMORY_T))
MEMORY_T = 5.0
#: kernel support in eddy sizes (the untapered Gaussian there is exp(-4.5) of its peak)
SUPPORT = 3

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


# ---------------------------------------------------------------------------- random stream
@njit(**JIT)
def _splitmix(z):
    z = z + _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@njit(**JIT)
def normal_at(seed, tick, node):
    """A standard normal that depends only on ``(seed, tick, node)`` (SplitMix64 + Box-Muller)."""
    h = _splitmix(np.uint64(seed) * np.uint64(0x632BE59BD9B4E019) ^ np.uint64(tick & 0xFFFFFFFFFFFF)
                  * np.uint64(0x8CB92BA72F3D8DD7))
    h = _splitmix(h ^ np.uint64(node))
    h2 = _splitmix(h)
    u1 = ((h >> np.uint64(11)) + np.uint64(1)) * (1.0 / 9007199254740993.0)   # (0, 1]
    u2 = (h2 >> np.uint64(11)) * (1.0 / 9007199254740992.0)                    # [0, 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@njit(**JIT_PARALLEL)
def amplitudes(seed, tick, n_nodes, coef):
    """Unit-variance OU amplitudes of every node at clock ``tick``: ``sum_m coef[m] xi_{tick-m}``."""
    out = np.zeros(n_nodes)
    M = coef.shape[0]
    for g in prange(n_nodes):
        acc = 0.0
        for m in range(M):
            acc += coef[m] * normal_at(seed, tick - m + (1 << 40), g)
        out[g] = acc
    return out


def ou_coefficients(a: float, n: int) -> np.ndarray:
    """Moving-average weights ``a^m`` of an AR(1)/OU process, ``m < n``, scaled to unit variance."""
    c = a ** np.arange(n)
    return c / np.sqrt((c * c).sum())


# ---------------------------------------------------------------------------- the field
@njit(**JIT)
def kernel_1d(q):
    """The eddy shape along one axis: ``exp(-q^2 / 2) (1 - q^2 / 9)^2`` for ``|q| < 3``, else 0, and its slope.

    A Gaussian tapered to zero value and slope at ``|q| = SUPPORT``, so that
    the field and its velocity are continuous where a point's set of nodes
    changes.
    """
    if q <= -SUPPORT or q >= SUPPORT:
        return 0.0, 0.0
    g = math.exp(-0.5 * q * q)
    c = 1.0 - q * q / (SUPPORT * SUPPORT)
    return g * c * c, g * c * (-q * c - 4.0 * q / (SUPPORT * SUPPORT))


@njit(**JIT)
def field_at(x, y, psi, x0, y0, nx, ny, s, amp):
    """``u'`` at ``(x, y)`` from node amplitudes ``psi`` (row-major, ``nx`` by ``ny``) of the grid at ``x0, y0``.

    ``psi(x) = amp sum_g psi_g k(dx) k(dy)`` (``dx, dy`` in eddy sizes),
    ``u' = (d psi / dy, -d psi / dx)``.
    """
    fx = (x - x0) / s
    fy = (y - y0) / s
    ix = int(math.floor(fx))
    iy = int(math.floor(fy))
    ux = 0.0
    uy = 0.0
    b0 = iy - SUPPORT + 1
    ky = np.empty(2 * SUPPORT)
    dky = np.empty(2 * SUPPORT)
    for m in range(2 * SUPPORT):
        ky[m], dky[m] = kernel_1d(fy - (b0 + m))
    for a in range(ix - SUPPORT + 1, ix + SUPPORT + 1):
        if a < 0 or a >= nx:
            continue
        kx, dkx = kernel_1d(fx - a)
        if kx == 0.0 and dkx == 0.0:
            continue
        for m in range(2 * SUPPORT):
            b = b0 + m
            if b < 0 or b >= ny:
                continue
            p = psi[a * ny + b]
            ux += p * kx * dky[m]
            uy -= p * dkx * ky[m]
    return amp * ux / s, amp * uy / s


def integral_length_factor(n: int = 600) -> float:
    """``L / s``: the integral length of the ``u_x`` correlation across ``x``, in eddy sizes.

    The correlation at a separation ``r`` (in ``s``) is ``R(r) = int k(q) k(q + r) dq / int k^2 dq``
    (the continuous limit of the grid sum); ``L / s = int_0^inf R dr`` (``sqrt(pi)`` for the untapered
    Gaussian).
    """
    q = np.linspace(-SUPPORT, SUPPORT, n + 1)
    h = q[1] - q[0]
    k = np.array([kernel_1d(v)[0] for v in q])
    R = np.correlate(k, k, mode="full")[n:] / (k * k).sum()
    return float(h * (R.sum() - 0.5 * R[0]))


def kernel_sums(n: int = 64) -> tuple[float, float]:
    """Grid sums ``sum_a k(q - a)^2`` and ``sum_a k'(q - a)^2``, averaged over the offset ``q`` in [0, 1)."""
    q = (np.arange(n) + 0.5) / n
    s0 = s1 = 0.0
    for a in range(-SUPPORT - 1, SUPPORT + 2):
        for qi in q:
            k, dk = kernel_1d(qi - a)
            s0 += k * k
            s1 += dk * dk
    return s0 / n, s1 / n


@njit(**JIT)
def _chi(x, y, x_a, y_b, ramp):
    """Smooth indicator of the region ``x > x_a``, ``y > y_b`` (smoothstep ramps of width ``ramp``)."""
    qx = min(max((x - x_a) / ramp, 0.0), 1.0)
    qy = min(max((y - y_b) / ramp, 0.0), 1.0)
    return qx * qx * (3.0 - 2.0 * qx) * qy * qy * (3.0 - 2.0 * qy)


@njit(**JIT_PARALLEL)
def forcing_increment(pos, vel, kind, dt, psi0, psi1, x0, y0, nx, ny, s, amp0, amp1,
                      x_a, x_cut, y_b, ramp, fresh):
    """Velocity increments ``chi(x') u'(x', t + dt) - chi(x) u'(x, t)`` of the fluid rows (module docstring).

    ``psi0, amp0`` give the field at ``t``, ``psi1, amp1`` at ``t + dt``;
    ``x' = x + dt u``. Rows whose ``x'`` is at or beyond ``x_cut``, outside
    the region or not fluid get zero. ``fresh`` (the first step of a run
    from its initial state): nothing was added before, so the increment is
    ``chi(x') u'(x', t + dt)`` alone, the initial fluctuation. Returns
    ``(N, 2)`` and the number of rows forced.
    """
    N = pos.shape[0]
    out = np.zeros((N, 2))
    hit = np.zeros(N, np.int64)
    for i in prange(N):
        if kind[i] != 0:
            continue
        x = pos[i, 0]
        y = pos[i, 1]
        xp = x + dt * vel[i, 0]
        yp = y + dt * vel[i, 1]
        if xp >= x_cut:
            continue
        c1 = _chi(xp, yp, x_a, y_b, ramp)
        c0 = 0.0 if fresh else _chi(x, y, x_a, y_b, ramp)
        if c1 == 0.0 and c0 == 0.0:
            continue
        ux1 = uy1 = ux0 = uy0 = 0.0
        if c1 > 0.0:
            ux1, uy1 = field_at(xp, yp, psi1, x0, y0, nx, ny, s, amp1)
        if c0 > 0.0:
            ux0, uy0 = field_at(x, y, psi0, x0, y0, nx, ny, s, amp0)
        out[i, 0] = c1 * ux1 - c0 * ux0
        out[i, 1] = c1 * uy1 - c0 * uy0
        hit[i] = 1
    return out, int(hit.sum())


@njit(**JIT_PARALLEL)
def sample_field(x, y, psi, x0, y0, nx, ny, s, amp):
    """``u'`` at the points ``(x, y)`` (for checks of the intensity and the correlation)."""
    n = x.shape[0]
    out = np.empty((n, 2))
    for i in prange(n):
        ux, uy = field_at(x[i], y[i], psi, x0, y0, nx, ny, s, amp)
        out[i, 0] = ux
        out[i, 1] = uy
    return out


# ---------------------------------------------------------------------------- SPS eddy viscosity
@njit(**JIT_PARALLEL)
def strain_rate(u, pos, start, idx, re, wk, coef, rows):
    """``|S| = sqrt(2 S_ij S_ij)`` of the rows set in ``rows`` (0 elsewhere).

    ``grad u_i = coef sum_j (u_j - u_i) (x) r_ij / r_ij^2 w_ij`` (MPS
    gradient, ``coef = D / n0``), fluid and wall neighbours alike.
    """
    N = pos.shape[0]
    out = np.zeros(N)
    out2 = re * re * (1.0 + 1e-9)     # beyond re with a margin over the square root's rounding
    rl = np.flatnonzero(rows)      # the set rows, as many to each thread (row split, sim.kernels.operators)
    for t in prange(rl.shape[0]):
        i = rl[t]
        gxx = gxy = gyx = gyy = 0.0
        xi = pos[i, 0]
        yi = pos[i, 1]
        for k in range(start[i], start[i + 1]):
            j = idx[k]
            dx = pos[j, 0] - xi
            dy = pos[j, 1] - yi
            r2 = dx * dx + dy * dy
            if r2 <= 0.0 or r2 > out2:
                continue
            r = math.sqrt(r2)
            if r <= re:
                w = weight(r, re, wk) / r2
                du = u[j, 0] - u[i, 0]
                dv = u[j, 1] - u[i, 1]
                gxx += du * dx * w
                gxy += du * dy * w
                gyx += dv * dx * w
                gyy += dv * dy * w
        gxx *= coef
        gxy *= coef
        gyx *= coef
        gyy *= coef
        sxy = 0.5 * (gxy + gyx)
        out[i] = math.sqrt(2.0 * (gxx * gxx + gyy * gyy + 2.0 * sxy * sxy))
    return out


@njit(**JIT_PARALLEL)
def eddy_laplacian(u, pos, start, idx, re, wk, coef, nut, rows):
    """``coef sum_j (nut_i + nut_j) / 2 (u_j - u_i) w_ij`` for the rows set in ``rows``.

    With ``coef = 2 D / (lambda n0)``: the SPS stress divergence in the
    Laplacian form (module docstring); ``nut`` is zero for walls.
    """
    N = pos.shape[0]
    out = np.zeros((N, 2))
    out2 = re * re * (1.0 + 1e-9)     # beyond re with a margin over the square root's rounding
    rl = np.flatnonzero(rows)      # the set rows, as many to each thread (row split, sim.kernels.operators)
    for t in prange(rl.shape[0]):
        i = rl[t]
        ax = 0.0
        ay = 0.0
        xi = pos[i, 0]
        yi = pos[i, 1]
        for k in range(start[i], start[i + 1]):
            j = idx[k]
            dx = pos[j, 0] - xi
            dy = pos[j, 1] - yi
            r2 = dx * dx + dy * dy
            if r2 > out2:
                continue
            r = math.sqrt(r2)
            if r <= re:
                w = weight(r, re, wk) * 0.5 * (nut[i] + nut[j])
                ax += (u[j, 0] - u[i, 0]) * w
                ay += (u[j, 1] - u[i, 1]) * w
        out[i, 0] = coef * ax
        out[i, 1] = coef * ay
    return out


@njit(**JIT)
def add_turbulence(u_star, r_star, kind, a_sps, du, dt):
    """``u* += dt a_sps + du``, ``r* += dt (dt a_sps + du)`` on fluid rows (in place); empty arrays skip a part."""
    N = u_star.shape[0]
    has_a = a_sps.shape[0] == N
    has_du = du.shape[0] == N
    for i in range(N):
        if kind[i] != 0:
            continue
        ex = 0.0
        ey = 0.0
        if has_a:
            ex += dt * a_sps[i, 0]
            ey += dt * a_sps[i, 1]
        if has_du:
            ex += du[i, 0]
            ey += du[i, 1]
        u_star[i, 0] += ex
        u_star[i, 1] += ey
        r_star[i, 0] += dt * ex
        r_star[i, 1] += dt * ey


# ---------------------------------------------------------------------------- the forcing object
class SyntheticEddies:
    """The random field ``u'(x, t)`` of one region (module docstring), with the amplitudes of two ticks kept.

    Parameters
    ----------
    sigma : standard deviation of each component (m/s), ``Tu U``.
    length : integral length ``L`` (m); the eddy size ``s`` follows (:func:`integral_length_factor`).
    time : integral time ``T`` (s).
    box : ``(xmin, xmax, ymin, ymax)`` (m) that the field must cover; the grid
        extends ``SUPPORT s`` beyond it.
    seed : seed of the random stream.
    """

    def __init__(self, sigma: float, length: float, time: float, box, seed: int):
        self.sigma = float(sigma)
        self.L = float(length)
        self.s = self.L / integral_length_factor()
        self.T = float(time)
        self.seed = int(seed)
        s = self.s
        xmin, xmax, ymin, ymax = box
        self.x0 = xmin - SUPPORT * s
        self.y0 = ymin - SUPPORT * s
        self.nx = int(math.ceil((xmax - xmin) / s)) + 2 * SUPPORT + 1
        self.ny = int(math.ceil((ymax - ymin) / s)) + 2 * SUPPORT + 1
        self.dtc = self.T / CLOCK_PER_T
        self.a = math.exp(-self.dtc / self.T)
        self.coef = ou_coefficients(self.a, int(math.ceil(MEMORY_T * CLOCK_PER_T)) + 1)
        # effective correlation of consecutive ticks of the truncated sum
        c = self.coef
        self.rho1 = float((c[1:] * c[:-1]).sum())
        # variance of either component with unit node amplitudes: (amp / s)^2 S0 S1
        s0, s1 = kernel_sums()
        self.amp = self.sigma * s / math.sqrt(s0 * s1)
        self._ticks = {}

    @property
    def n_nodes(self) -> int:
        return self.nx * self.ny

    def _tick(self, k: int) -> np.ndarray:
        got = self._ticks.get(k)
        if got is None:
            got = amplitudes(self.seed, k, self.n_nodes, self.coef)
            if len(self._ticks) > 4:
                self._ticks.clear()
            self._ticks[k] = got
        return got

    def amplitudes_at(self, t: float) -> tuple[np.ndarray, float]:
        """Node amplitudes at time ``t`` (linear between ticks) and the field's scale ``A`` (renormalised)."""
        f = t / self.dtc
        k = int(math.floor(f))
        th = f - k
        p0 = self._tick(k)
        if th <= 0.0:
            return p0, self.amp
        p1 = self._tick(k + 1)
        var = (1 - th) ** 2 + th ** 2 + 2 * th * (1 - th) * self.rho1
        return (1 - th) * p0 + th * p1, self.amp / math.sqrt(var)

    def sample(self, x, y, t: float) -> np.ndarray:
        """``u'`` (n, 2) at the points ``x, y`` and time ``t``."""
        psi, amp = self.amplitudes_at(t)
        return sample_field(np.ascontiguousarray(x, float), np.ascontiguousarray(y, float), psi, self.x0, self.y0,
                            self.nx, self.ny, self.s, amp)
