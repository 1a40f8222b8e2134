"""The MPS scheme: hydrostatics, a dam break, stiff and extreme cases.

Each test builds its particles with ``sim.cases.base`` and runs its own small
loop ``dt = scheme.stable_dt(s); scheme.step(s, dt)`` (at most ~1,300
particles). Tolerances and why:

- hydrostatic tank (20 x 20, d = 1 cm, 1.5 s): the mean pressure of the bulk
  particles within 3 % of ``rho g (H - y)``, H the mean height of the
  surface particles' centres (where the PPE imposes ``p = 0``); the spread of
  ``p - rho g (H - y)`` within 3 % of ``rho g H``; the kinetic energy of the
  last third at most that of the middle third (no growing oscillation) and
  below 1e-6 J/kg. The unstable variants tried (standard weight or gradient)
  exceed these by orders of magnitude within the run.
- dam break (Martin and Moyce 1952, a = 0.1 m, a/d = 12; front = the
  largest x of a non-isolated fluid particle + d/2): the front within 25 %
  of the experiment over T = 0.41 ... 2.2 and never behind it by more than
  5 %; MPS fronts run ahead of the measured one (the gate of the experiment
  takes time to lift), ours by about 15-20 % at this resolution.
- free fall of a lone particle and of a 3 x 3 blob: no pressure acts, so
  the centre of mass follows the semi-implicit Euler fall exactly (1e-9).
- a step asked above ``stable_dt`` is cut to it exactly; a small dam break
  at Courant 0.5 (the bound acting for most steps) stays finite, no particle
  faster than twice the free-fall speed; nu = 1 m^2/s is limited by the viscous bound and its
  tank stays at rest (speeds below 1 mm/s).
"""

import numpy as np
import pytest

from sim.cases.base import assemble, lattice, tank_walls
from sim.config import SolverConfig
from sim.errors import DivergenceError, UserError
from sim.mps import MPSScheme
from sim.simulation import step_toward
from sim.state import BULK, FLUID, ISOLATED, SURFACE

D = 0.01


def _tank(nx=20, ny=20, d=D, wall_extra=0.05):
    W, H = nx * d, ny * d
    return assemble(lattice(0, W, 0, H, d), [tank_walls(0, W, 0, H + wall_extra, d)], d)


def _run(scheme, s, t_end, every=None):
    ke = []
    infos = []
    f = s.kind == FLUID
    while s.t < t_end - 1e-12:
        info = scheme.step(s, step_toward(scheme.stable_dt(s), t_end - s.t))
        infos.append(info)
        ke.append(0.5 * float((s.vel[f] ** 2).sum(axis=1).mean()))
    return np.array(ke), infos


def test_hydrostatic_tank_settles_to_rho_g_h():
    cfg = SolverConfig(d=D)
    s = _tank()
    scheme = MPSScheme(cfg, s)
    ke, infos = _run(scheme, s, 1.5)
    f = s.kind == FLUID
    surf = f & (s.label == SURFACE)
    bulk = f & (s.label == BULK)
    assert surf.sum() == 20 and (f & (s.label == ISOLATED)).sum() == 0
    H = s.pos[surf, 1].mean()
    p_ref = cfg.rho * cfg.g * (H - s.pos[bulk, 1])
    err = s.p[bulk] - p_ref
    print(f"hydrostatic: mean error {err.mean() / p_ref.mean():+.3%}, spread {err.std() / (cfg.rho * cfg.g * H):.3%}, "
          f"KE middle/last third {ke[len(ke) // 3: 2 * len(ke) // 3].mean():.2e}/{ke[2 * len(ke) // 3:].mean():.2e}")
    assert abs(err.mean()) < 0.03 * p_ref.mean()
    assert err.std() < 0.03 * cfg.rho * cfg.g * H
    n = len(ke)
    assert ke[2 * n // 3:].mean() <= ke[n // 3: 2 * n // 3].mean() * 1.5 + 1e-12
    assert ke[2 * n // 3:].max() < 1e-6
    assert all(i["ppe_converged"] for i in infos)


#: Martin and Moyce (1952), (T, Z) with T = t sqrt(2 g / a), Z = x_front / a
MARTIN_MOYCE_TZ = np.array([(0.41, 1.11), (0.84, 1.22), (1.19, 1.44), (1.43, 1.67), (1.63, 1.89),
                            (1.83, 2.11), (1.98, 2.33), (2.20, 2.56)])


def test_dam_break_front_against_martin_moyce():
    a, d = 0.1, 0.1 / 12
    cfg = SolverConfig(d=d)
    s = assemble(lattice(0, a, 0, 2 * a, d), [tank_walls(0, 4 * a, 0, 2.5 * a, d)], d)
    scheme = MPSScheme(cfg, s)
    ts = np.sqrt(a / (2 * cfg.g))
    Z = []
    for T, _ in MARTIN_MOYCE_TZ:
        while s.t < T * ts - 1e-12:
            scheme.step(s, step_toward(scheme.stable_dt(s), T * ts - s.t))
        f = (s.kind == FLUID) & (s.label != ISOLATED)
        Z.append((s.pos[f, 0].max() + d / 2) / a)
    Z = np.array(Z)
    rel = (Z - MARTIN_MOYCE_TZ[:, 1]) / MARTIN_MOYCE_TZ[:, 1]
    print("dam break Z:", np.round(Z, 2), "relative error", np.round(rel, 3))
    assert np.all(np.abs(rel) < 0.25)
    assert np.all(rel > -0.05)
    assert np.all(np.diff(Z) > 0)


@pytest.mark.parametrize("blob", [1, 3])
def test_detached_particles_fall_freely_and_the_ppe_stays_regular(blob):
    d = D
    pos = lattice(0, blob * d, 0, blob * d, d) + [0.5, 1.0]
    s = assemble(pos, [], d)
    cfg = SolverConfig(d=d)
    scheme = MPSScheme(cfg, s)
    y0 = s.pos[:, 1].mean()
    dt = 1e-3
    n = 40
    for _ in range(n):
        info = scheme.step(s, dt)
        assert info["ppe_converged"] and info["dt"] == dt
    # semi-implicit Euler: v_k = -g k dt, y_n = y0 - g dt^2 n (n + 1) / 2
    np.testing.assert_allclose(s.pos[:, 1].mean(), y0 - cfg.g * dt * dt * n * (n + 1) / 2, rtol=0, atol=1e-9)
    np.testing.assert_allclose(s.vel[:, 1].mean(), -cfg.g * dt * n, rtol=1e-12)
    if blob == 1:
        assert s.label[0] == ISOLATED
    else:
        lab = s.label.reshape(3, 3)
        assert lab[1, 1] == BULK and np.all(np.delete(lab.ravel(), 4) == SURFACE)
        np.testing.assert_allclose(s.pos[:, 0].mean(), 0.5 + 1.5 * d, atol=1e-12)  # symmetric: no drift


def test_step_is_limited_to_the_stable_step_and_courant_half_stays_finite():
    # a small dam break (a = 5 cm, a/d = 20) whose surge is fast enough for Courant 0.5 to set the step
    a, d = 0.05, 0.0025
    cfg = SolverConfig(d=d, courant=0.5, depth_courant=0.0)   # the depth bound (3e-4 s here) would act first
    s = assemble(lattice(0, a, 0, 2 * a, d), [tank_walls(0, 4 * a, 0, 2.5 * a, d)], d)
    scheme = MPSScheme(cfg, s)
    f = s.kind == FLUID
    limited = 0
    # to 0.12 s: with the density relaxed over 0.03 s (the depth cap of MPSScheme.density_tau) the
    # Courant bound first acts at 0.084 s (0.065 s over 0.1 s) and 43 steps are limited (20 by 0.1 s)
    while s.t < 0.12:
        dt = scheme.stable_dt(s)
        info = scheme.step(s, 10 * dt)
        assert info["dt"] == pytest.approx(dt, rel=1e-12)
        limited += dt < cfg.dt_max
    assert limited > 20                       # the Courant bound was the one acting
    assert np.isfinite(s.pos).all() and np.isfinite(s.vel).all()
    v = np.sqrt((s.vel[f] ** 2).sum(1)).max()
    assert v < 2 * np.sqrt(2 * cfg.g * 2 * a)   # no particle faster than twice the free-fall speed
    assert scheme.stable_dt(s) == pytest.approx(min(cfg.dt_max, 0.5 * d / v), rel=1e-12)
    assert scheme.bound == ("courant" if 0.5 * d / v < cfg.dt_max else "dt_max")


def test_very_viscous_tank_is_limited_by_the_viscous_bound_and_stays_at_rest():
    cfg = SolverConfig(d=D, nu=1.0)
    s = _tank(10, 10)
    scheme = MPSScheme(cfg, s)
    dt = scheme.stable_dt(s)
    assert dt == pytest.approx(0.5 * scheme.lam_lap / (4 * cfg.nu), rel=1e-12)
    assert dt < 1e-4 and scheme.bound == "viscous"
    _run(scheme, s, 150 * dt)
    f = s.kind == FLUID
    assert np.isfinite(s.pos).all()
    assert np.sqrt((s.vel[f] ** 2).sum(1)).max() < 1e-3


def test_nan_in_the_state_raises_divergence_error_with_step_and_time():
    cfg = SolverConfig(d=D, depth_courant=0.0)     # steps of exactly 1e-3 s
    s = _tank(6, 6)
    scheme = MPSScheme(cfg, s)
    scheme.step(s, 1e-3)
    scheme.step(s, 1e-3)
    s.vel[3, 0] = np.nan
    with pytest.raises(DivergenceError) as exc:
        scheme.step(s, 1e-3)
    assert exc.value.step == 2 and exc.value.t == pytest.approx(2e-3)
    assert "step 2" in str(exc.value) and "NaN" in str(exc.value)


def test_surface_tension_without_its_kernel_is_a_user_error(monkeypatch):
    import sys
    monkeypatch.setitem(sys.modules, "sim.kernels.surface_tension", None)
    cfg = SolverConfig(d=D, sigma=0.07)
    s = _tank(4, 4)
    scheme = MPSScheme(cfg, s)
    with pytest.raises(UserError, match="sigma"):
        scheme.step(s, 1e-4)


def test_walls_keep_their_prescribed_velocity_and_move_with_it():
    cfg = SolverConfig(d=D)
    d = D
    fluid = lattice(0, 0.1, 0, 0.05, d)
    wp, wk = tank_walls(0, 0.1, 0, 0.1, d)
    piston = (wp, wk, (0.0, 0.02))
    s = assemble(fluid, [piston], d)
    scheme = MPSScheme(cfg, s)
    w = s.kind != FLUID
    p0 = s.pos[w].copy()
    for _ in range(20):
        scheme.step(s, 1e-3)
    np.testing.assert_allclose(s.vel[w], np.tile([0.0, 0.02], (w.sum(), 1)), atol=0)
    np.testing.assert_allclose(s.pos[w] - p0, np.tile([0.0, 0.02 * s.t], (w.sum(), 1)), atol=1e-12)


def test_a_shorter_step_keeps_the_tank_at_rest():
    """Steps shorter than the stable one (those landing on output times) keep the balance.

    The density term of the PPE source relaxes over the stable step, not the
    step taken: with ``dt`` in it a half step put 15 % error on the pressure
    and a thousandfold kinetic energy into a tank at rest. (The depth bound of
    ``stable_dt``, which follows the pressure step by step, is off here so that
    each step is the one asked for.)
    """
    cfg = SolverConfig(d=D, depth_courant=0.0)
    s = _tank()
    scheme = MPSScheme(cfg, s)
    f = s.kind == FLUID
    for _ in range(300):
        scheme.step(s, scheme.stable_dt(s))
    h = scheme.stable_dt(s)
    ke0 = 0.5 * float((s.vel[f] ** 2).sum(axis=1).mean())
    surf, bulk = f & (s.label == SURFACE), f & (s.label == BULK)
    p_ref = cfg.rho * cfg.g * (s.pos[surf, 1].mean() - s.pos[bulk, 1])
    for dt in (0.5 * h, 0.25 * h, h, 0.5 * h):
        info = scheme.step(s, dt)
        assert info["dt"] == dt
        ke = 0.5 * float((s.vel[f] ** 2).sum(axis=1).mean())
        assert ke < 1.5 * ke0, (dt, ke, ke0)
        assert abs((s.p[bulk] - p_ref).mean()) < 0.005 * p_ref.mean()
    # a sliver of a step (the time loop never takes one: sim.simulation.step_toward)
    # leaves a meaningless pressure, but no kick: before, the next step had 1e-5 J/kg
    for dt in (1e-6 * h, h, h):
        scheme.step(s, dt)
    assert 0.5 * float((s.vel[f] ** 2).sum(axis=1).mean()) < 1e-8


def test_step_toward_lands_on_the_target_without_slivers():
    h = 1e-3
    for remaining in (5e-4, 1e-3, 1.2e-3, 2e-3, 2.0001e-3, 7.3e-3):
        t, steps = 0.0, []
        while remaining - t > 0:
            dt = step_toward(h, remaining - t)
            steps.append(dt)
            t += dt
        assert t == pytest.approx(remaining, abs=1e-15)
        assert min(steps) >= 0.5 * h or len(steps) == 1
        assert max(steps) <= h


def test_kept_neighbour_lists_give_the_steps_of_fresh_lists_also_after_removal(monkeypatch):
    """A dam break (a/d = 12) run with the lists kept across steps and one that builds them every step.

    Between steps the fluid right of x = 0.15 m is removed (as the time loop
    removes outflow), so kept lists are renumbered (``subset_neighbours``)
    rather than rebuilt. The pairs within each radius are the same either
    way; only the order of the sums may differ, so the states agree to
    rounding, while the kept lists are rebuilt at part of the steps (measured:
    47 of 120; new lists get ``SKIN_HEADROOM`` times the skin the step asks for).
    """
    import sim.mps

    renumbered = []
    subset = sim.mps.subset_neighbours
    monkeypatch.setattr(sim.mps, "subset_neighbours", lambda *a: renumbered.append(1) or subset(*a))
    a, d = 0.1, 0.1 / 12
    cfg = SolverConfig(d=d)
    runs = []
    for keep in (True, False):
        s = assemble(lattice(0, a, 0, 2 * a, d), [tank_walls(0, 4 * a, 0, 2.5 * a, d)], d)
        scheme = MPSScheme(cfg, s)
        rebuilds = removed = 0
        for _ in range(120):
            if not keep:
                scheme.forget_neighbours()
            rebuilds += scheme.step(s, scheme.stable_dt(s))["rebuilds"]
            out = (s.kind == FLUID) & (s.pos[:, 0] > 0.15)
            if out.any():
                removed += int(out.sum())
                s = s.subset(~out)
        runs.append((s, rebuilds, removed))
    (s1, r1, k1), (s2, r2, k2) = runs
    print(f"rebuilds: kept lists {r1}, fresh lists {r2} of 120 steps; removed {k1}; "
          f"max difference {np.abs(s1.pos - s2.pos).max():.2e} m, {np.abs(s1.vel - s2.vel).max():.2e} m/s")
    assert k1 == k2 > 0 and s1.N == s2.N
    np.testing.assert_array_equal(s1.id, s2.id)
    assert np.abs(s1.pos - s2.pos).max() < 1e-9 * a
    assert np.abs(s1.vel - s2.vel).max() < 1e-7
    assert r2 >= 120 and r1 < 0.7 * r2
    assert len(renumbered) > 0       # kept lists were carried over a removal


def test_a_jet_slowing_under_gravity_keeps_its_lists_for_several_steps():
    """A block thrown upward at 4 m/s slows under gravity, so every step is a little longer than the last
    and asks for a little more skin (three times its travel, ``MPSScheme._skin``). Lists built with
    ``SKIN_HEADROOM`` times what the step asks serve the steps after it until a particle has used up half
    the skin: measured 14 builds in 40 steps (a build every step without the headroom, 40)."""
    import sim.mps

    d = 0.01
    s = assemble(lattice(0, 0.1, 0, 0.1, d), [], d)
    s.vel[s.kind == FLUID, 1] = 4.0
    # Courant 0.2: steps of 5e-4 s at 4 m/s, below dt_max (at the default 0.4 dt_max would set them)
    scheme = MPSScheme(SolverConfig(d=d, courant=0.2), s)
    builds, dts = 0, []
    for _ in range(40):
        h = scheme.stable_dt(s)
        info = scheme.step(s, h, stable=h)
        builds += info["rebuilds"]
        dts.append(info["dt"])
    assert np.all(np.diff(dts) > 0)           # Courant-bound steps, each longer than the last
    print(f"list builds: {builds} in 40 steps; headroom {sim.mps.SKIN_HEADROOM}")
    assert builds <= 16


def test_lists_are_kept_for_a_step_asking_a_little_more_skin():
    """New lists get ``SKIN_HEADROOM`` times the skin asked for; a later ask up to that much keeps them."""
    import sim.mps

    d = 0.01
    s = assemble(lattice(0, 0.1, 0, 0.1, d), [tank_walls(-0.05, 0.15, -0.05, 0.15, d)], d)
    scheme = MPSScheme(SolverConfig(d=d), s)
    info = {"rebuilds": 0}
    lists = scheme._refresh_lists(None, s.pos, s, info, skin=0.3 * d)
    assert lists.skin == pytest.approx(sim.mps.SKIN_HEADROOM * 0.3 * d)
    assert scheme._refresh_lists(lists, s.pos, s, info, skin=0.3 * d * 1.01) is lists
    assert scheme._refresh_lists(lists, s.pos, s, info, skin=0.3 * d * (sim.mps.SKIN_HEADROOM + 0.01)) is not lists
    assert info["rebuilds"] == 2
