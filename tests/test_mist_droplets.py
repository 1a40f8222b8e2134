"""Droplet motion, eqs. (14)-(15): terminal velocity, stiff steps, reflection, seeds, Fig. 3.

Tolerances (each test says which applies):
- terminal velocities: the exponential integrator is exact at the fixed point,
  so the simulated value matches the force balance (solved by brentq) to 1e-6
  relative; the paper's 0.706 m/s for a 0.2 mm drop to 1% (the number is rounded);
- ballistic bounces: exact wall hops conserve energy up to the bisection
  tolerance and round-off, 1e-7 relative;
- reproducibility: bitwise equality;
- Fig. 3 shape: factors of 3 (the measured ratios are above 10, see the test).
"""

import dataclasses
import math

import numba
import numpy as np
import pytest
from scipy.optimize import brentq

from sim.mist import model
from sim.mist.config import MistConfig

RHO, RHO_A, MU_A, G = 998.2, 1.204, 1.813e-5, 9.81


def terminal_velocity(d_m, rho=RHO, rho_a=RHO_A, mu_a=MU_A, g=G):
    """Force balance of (14)-(15) in still air, independent of the kernels."""
    nu = mu_a / rho_a

    def f(w):
        re = w * d_m / nu
        return 0.75 * rho_a / d_m * (24 / re) * (1 + 0.15 * re ** 0.687) * w * w - (rho - rho_a) * g

    return brentq(f, 1e-12, 100.0, xtol=1e-15, rtol=1e-14)


def one_droplet(**kw):
    cfg = MistConfig(n_mist=1, turbulence="none", n_ages=2, **kw)
    pos, vel, hits, _ = model.simulate_side(cfg, "front")
    return pos[:, 0], vel[:, 0], hits[0]


@pytest.mark.parametrize("dt", [1e-3, 2e-2, 0.2])
def test_terminal_velocity_drizzle(dt):
    """0.2 mm droplet in still air (U_s = 0, gravity along +x at theta = 90 deg):
    0.706 m/s within 1% (Stokes would give 1.20 m/s), and the force balance to 1e-6,
    also with steps up to three relaxation times (dt = 0.2 s)."""
    _, vel, _ = one_droplet(d_m=2e-4, U_s=0.0, theta=90.0, t_end=2.0, dt=dt)
    vt = vel[-1, 0]
    assert vt == pytest.approx(0.706, rel=0.01)
    assert vt == pytest.approx(terminal_velocity(2e-4), rel=1e-6)
    assert abs(vt - (RHO - RHO_A) * G * 4e-8 / (18 * MU_A)) > 0.4


def test_stiff_micrometre_droplet_terminal_velocity():
    """1 um droplet, dt = 1 ms (about 330 relaxation times): terminal velocity to 1e-6, no blow-up."""
    tau = RHO * 1e-12 / (18 * MU_A)
    assert 1e-3 / tau > 300
    pos, vel, _ = one_droplet(d_m=1e-6, U_s=0.0, theta=90.0, t_end=0.05, dt=1e-3)
    assert np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))
    assert vel[-1, 0] == pytest.approx(terminal_velocity(1e-6), rel=1e-6)
    assert abs(vel[-1, 1]) < 1e-12 and abs(vel[-1, 2]) < 1e-12


@pytest.mark.parametrize("turbulence", ["none", "ou", "paper"])
def test_stiff_micrometre_droplet_follows_the_air_stream(turbulence):
    """1 um droplet released with the jet velocity far outside the layer (y0 = 2 delta), dt = 1 ms:
    its velocity in the jet frame relaxes to the still air, -U_s, plus its settling velocity
    (along +x at theta = 90 deg) to 1e-6 relative; the position follows to 1e-5 m. With
    turbulence the residual fluctuations out there are bounded by the intensities."""
    cfg = MistConfig(d_m=1e-6, U_s=2.0, x_fws=0.1, theta=90.0, turbulence=turbulence, n_mist=50,
                     t_end=0.05, dt=1e-3, n_ages=2)
    bl = model.layer_of(cfg)
    cfg = dataclasses.replace(cfg, y0=2 * bl.delta / cfg.d_m)
    pos, vel, hits, _ = model.simulate_side(cfg, "front", bl=bl)
    assert np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))
    want = -2.0 + terminal_velocity(1e-6)
    if turbulence == "none":
        assert vel[-1, 0, 0] == pytest.approx(want, rel=1e-6)
        assert pos[-1, 0, 0] == pytest.approx(want * 0.05, abs=1e-5)
    else:
        sig = bl.intensities(pos[-1, :, 1])
        assert np.all(np.abs(vel[-1, :, 0] - want) < 6 * sig[:, 0] + 1e-9)
        assert abs(vel[-1, :, 0].mean() - want) < 0.05 * 2.0


def test_ballistic_bounces_conserve_energy():
    """Nearly drag-free droplet (rho_a = 1e-9, mu_a = 1e-20) dropped from 0.1 m onto the jet surface
    (theta = 0: gravity -g along y) with dt = 10 ms: the exact wall hop gives back the release
    height after each bounce period 2 sqrt(2 h/g), to 1e-7 relative (mirroring only the end of
    a step would gain about g dt^2 per bounce, 1e-3 here)."""
    h = 0.1
    cfg = MistConfig(d_m=2e-4, y0=h / 2e-4, U_s=0.0, theta=0.0, rho_a=1e-9, mu_a=1e-20,
                     turbulence="none", n_mist=1, t_end=1.0, dt=1e-2)
    period = 2 * math.sqrt(2 * h / G)
    ages = period * np.arange(0, 4)
    pos, vel, hits, _ = model.simulate_side(cfg, "front", ages=ages)
    assert hits[0] == 3
    np.testing.assert_allclose(pos[:, 0, 1], h, rtol=1e-7)
    assert np.all(np.abs(vel[:, 0, 1]) < 1e-7 * math.sqrt(2 * G * h))


@pytest.mark.parametrize("turbulence", ["ou", "paper"])
def test_reflection_keeps_droplets_in_the_air(turbulence):
    """Front side (gravity toward the jet): every droplet at y >= 0 at every age, the count
    conserved, and the wall really hit (mean hits per droplet > 1)."""
    cfg = MistConfig(n_mist=300, t_end=0.2, n_ages=11, dt=5e-4, turbulence=turbulence)
    pos, vel, hits, _ = model.simulate_side(cfg, "front")
    assert pos.shape == (11, 300, 3)
    assert np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))
    assert pos[..., 1].min() >= 0.0
    assert hits.mean() > 1.0


def test_seeds_reproduce_and_thread_count_does_not_matter():
    """Identical seeds: bitwise identical clouds (also with 1 thread); other seed: different."""
    cfg = MistConfig(n_mist=64, t_end=0.05, n_ages=3, dt=5e-4)
    a = model.run_mist(cfg)
    b = model.run_mist(cfg)
    n = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        c = model.run_mist(cfg)
    finally:
        numba.set_num_threads(n)
    d = model.run_mist(dataclasses.replace(cfg, seed=1))
    for side in ("front", "back"):
        assert np.array_equal(a.positions(side), b.positions(side))
        assert np.array_equal(a.positions(side), c.positions(side))
        assert np.array_equal(a.velocities(side), c.velocities(side))
        assert not np.allclose(a.positions(side)[-1], d.positions(side)[-1], rtol=0, atol=1e-9)


def test_front_cloud_is_a_thin_film_back_cloud_is_compact():
    """The paper's Fig. 3 with the defaults (d_m = 0.2 mm, U_s = 2 m/s, theta = 60 deg,
    x_fws = 0.1 m, 500 mist particles, ou, dt = 1e-4 s) at ages 0.1 and 0.2 s: the front
    cloud is thinner across the jet (std y front < std y back / 3) and more stretched along it
    (std x / std y front > 3 times that of the back). Measured: ratios above 10 at both ages."""
    cfg = MistConfig(t_end=0.2, n_ages=3)
    clouds = model.run_mist(cfg)
    for k in (1, 2):
        sf = clouds.front[k].std(axis=0)
        sb = clouds.back[k].std(axis=0)
        assert sf[1] < sb[1] / 3
        assert sf[0] / sf[1] > 3 * sb[0] / sb[1]
    # the back cloud leaves the layer and is slowed by the still air (moves to -x)
    assert clouds.back[2, :, 0].mean() < -0.05 and clouds.back[2, :, 1].mean() > clouds.delta


def test_ou_converges_paper_does_not():
    """Back-side cloud std at dt = 2 ms against dt = 0.25 ms (4000 droplets, age 0.1 s):
    ou agrees within 6% (sampling noise of the ratio about 1.6%; measured deviations 0.1-4.3%
    over seeds 5-7), paper differs by more than 50% (measured: a factor 2.8; its spreading
    depends on the step)."""
    base = MistConfig(n_mist=4000, t_end=0.1, n_ages=2, seed=5)
    ratio = {}
    for mode in ("ou", "paper"):
        s = [model.simulate_side(dataclasses.replace(base, turbulence=mode, dt=dt), "back")[0][-1]
             .std(axis=0) for dt in (2e-3, 2.5e-4)]
        ratio[mode] = s[0][:2] / s[1][:2]
    assert np.all(np.abs(ratio["ou"] - 1) < 0.06), ratio
    assert np.all(np.abs(ratio["paper"] - 1) > 0.5), ratio


@pytest.mark.parametrize("U_s,x_fws", [(0.0, 0.1), (2.0, 0.0), (0.0, 0.0)])
def test_degenerate_inputs_give_finite_clouds(U_s, x_fws):
    """U_s = 0 or x_fws = 0: no layer, finite clouds; droplets released with the jet in still
    air are slowed toward -U_s (jet frame) plus settling, back side falls away (y grows)."""
    cfg = MistConfig(U_s=U_s, x_fws=x_fws, n_mist=20, t_end=0.5, n_ages=3, dt=1e-3)
    c = model.run_mist(cfg)
    assert c.delta == 0.0 and c.u_star == 0.0
    for side in ("front", "back"):
        assert np.all(np.isfinite(c.positions(side))) and np.all(np.isfinite(c.velocities(side)))
        assert c.positions(side)[..., 1].min() >= 0.0
    vt = terminal_velocity(2e-4)
    # back side at theta = 60: settles along (sin, cos) at vt relative to the still air
    v = c.back_vel[-1].mean(axis=0)
    assert v[0] == pytest.approx(-U_s + vt * math.sin(math.radians(60)), abs=0.02)
    assert v[1] == pytest.approx(vt * math.cos(math.radians(60)), abs=0.02)
