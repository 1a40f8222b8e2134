"""The turbulence model of the approach flow (:mod:`sim.kernels.turbulence`).

Tiers and tolerances:

* The synthetic-eddy field in a still 1 m box (2,000 points, 154 times over
  20 s, sigma = 0.1 m/s, L = 4 cm, T = 0.05 s): the standard deviation of
  each component is sigma within 3 % (measured 0.6 % and 0.4 %), the mean
  under 2 % of sigma; the time correlation at a lag T is within 0.30-0.45
  (exp(-1) = 0.37; measured 0.40: the linear interpolation between clock
  ticks smooths it a little); the integral of the correlation across the
  component over separations 0-3 s (eddy size s) is the integral length L
  within 10 %; the field is
  divergence-free (central differences at a step of s / 100: divergence
  under 1e-3 of the velocity gradient's size).
* The same seed, time and point give the same bytes; another seed gives a
  field whose correlation with the first is under 0.05.
* A still tank forced everywhere (the hydrostatic case, d = 2 cm, 0.5 s at
  Tu U = 0.05 m/s, L = 6 cm), velocities away from the walls and the
  surface: over the first 20 steps the particles carry the field (correlation
  above 0.97, measured 0.996; the rest under 0.3 Tu U, measured 0.07 and
  0.20 for the two components);
  over [0.2, 0.5] s their standard deviation is 1.0-1.6 Tu U (measured
  1.2-1.3, steady to 2 s): the scheme adds a velocity of its own, about
  1.1 Tu U, mostly the pair repulsion's answer to the strain of the
  imposed flow (next tier).
* The same tank over [0.2, 0.35] s at integral times of 0.03 and 0.48 s
  (a strain ``sigma T / s`` of 0.04 and 0.57 per integral time): at 0.03 s
  without the pair repulsion ``std(u) / std(u')`` is within 10 % of 1
  (measured 1.05 / 1.03) and the own part ``std(u - u')`` under 0.45 Tu U
  (0.31 / 0.29); with it above 1.12 (1.22 / 1.17) and 0.5 (0.70 / 0.61).
  At 0.48 s the own part's correlation with ``u'`` is below -0.45 with
  the repulsion (-0.61 / -0.62; the spread below the field's) and within
  0.25 of 0 without (0.06 / 0.13). Refinement to d = 0.5 cm changes these
  little (``docs/solver-convergence.md``, "Where the spread above 1 comes
  from"). ``slow``: at the test's T and L, ``std(u) / std(u') - 1`` falls
  at each halving of d from 2 to 0.5 cm, in u by at least a quarter
  (measured 0.27, 0.18, 0.10), in v by at least a tenth (0.29, 0.23,
  0.18), and the own part by at least 5 %.
* The same tank at fixed steps of 1e-3 and 2e-4 s over [0.15, 0.3] s (and,
  ``slow``, 1e-3 and 2.5e-4 s over [0.2, 0.5] s): the spreads within 10 % of
  each other and within 1.0-1.45 Tu U (measured 1.31 / 1.27 and 1.28 / 1.29;
  1.34 / 1.33 and 1.32 / 1.35; before the relaxations were written as
  rates, 1.52 / 1.51 at 2e-4 s and 1.66 / 1.79 at 2.5e-4 s). The five steps 1e-3 to 5e-5 s:
  ``benchmarks/bench_dt_convergence.py``.
* Falling water, coarse run (d = 2 cm, 0.3 s): with ``Tu = 0`` the final
  state equals ``tests/ref/falling_water_tu0.npz``, written by the solver
  before the turbulence model existed, to the last bit; with ``Tu > 0`` it
  differs, two runs with one seed are equal to the last bit, and another
  seed differs.
* Mass and discharge, and the gallery ``gallery/breakup_vs_tu.py --quick``
  (coarse runs of 0.8 s at Tu = 0 and 0.03, the scene of
  ``tests/test_falling_water_run.py``): fluid plus removed particles equal
  the initial count at every output (exact); the discharge over the crest in
  [0.4, 0.8] s is within 10 % of the run at Tu = 0 (measured +7 %: the
  window falls in the draining after the start-up surge, whose level swings
  the forcing shifts; the 2 % check against q is made on the steady state
  of the full presets); the table repeats each run's ``breakup.json`` and
  the laws' values to 1 mm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from sim.cases import falling_water as fw
from sim.cases import hydrostatic
from sim.errors import UserError
from sim.kernels.turbulence import SyntheticEddies
from sim.mps import MPSScheme
from sim.simulation import resolve_case_config, run
from sim.state import BULK, FLUID

REF = Path(__file__).parent / "ref" / "falling_water_tu0.npz"
COARSE = ["preset=quick", "d=0.02", "tank_length=0.3", "tank_depth=0.35", "fall_height=0.55", "level0=1.2",
          "output_dt=0.05", "dt_max=1e-3", "t_end=0.3", "breakup_t0=0.1"]


def _field():
    return SyntheticEddies(0.1, 0.04, 0.05, (0.0, 1.0, 0.0, 1.0), 3)


@pytest.mark.slow
def test_field_intensity_and_correlations_in_a_still_box():
    ed = _field()
    rng = np.random.default_rng(0)
    x, y = rng.uniform(0, 1, 2000), rng.uniform(0, 1, 2000)
    u = np.array([ed.sample(x, y, t) for t in np.arange(0.0, 20.0, 0.13)])
    sd = u.reshape(-1, 2).std(0)
    print(f"field std {sd} (sigma 0.1), mean {u.mean():.2e}")
    assert np.all(np.abs(sd / 0.1 - 1) < 0.03)
    assert abs(u.mean()) < 0.02 * 0.1
    # time correlation at a lag T
    ts = np.arange(0.0, 40.0, 0.005)
    ut = np.array([ed.sample(x[:200], y[:200], t)[:, 0] for t in ts])
    k = int(round(ed.T / 0.005))
    rho_t = (ut[k:] * ut[:-k]).mean() / (ut * ut).mean()
    # correlation of u_x across x: its integral over the separation is the integral length L
    xs, ys = rng.uniform(0.2, 0.8, 400), rng.uniform(0.2, 0.8, 400)
    times = np.arange(0, 20, 0.2)
    a = np.array([ed.sample(xs, ys, t)[:, 0] for t in times])
    seps = np.arange(0.0, 3.01, 0.25) * ed.s
    rho = []
    for r in seps:
        b = np.array([ed.sample(xs + r, ys, t)[:, 0] for t in times])
        rho.append((a * b).mean() / np.sqrt((a * a).mean() * (b * b).mean()))
    rho = np.array(rho)
    L = float(np.sum(0.5 * (rho[1:] + rho[:-1]) * np.diff(seps)))
    print(f"correlation at lag T {rho_t:.3f} (exp(-1) = 0.368); integral length {L:.4f} m (L = {ed.L})")
    assert 0.30 < rho_t < 0.45
    assert abs(L / ed.L - 1) < 0.10
    # divergence-free
    h = ed.s / 100
    t = 1.234
    dudx = (ed.sample(xs + h, ys, t)[:, 0] - ed.sample(xs - h, ys, t)[:, 0]) / (2 * h)
    dvdy = (ed.sample(xs, ys + h, t)[:, 1] - ed.sample(xs, ys - h, t)[:, 1]) / (2 * h)
    assert np.abs(dudx + dvdy).max() < 1e-3 * np.abs(dudx).max()


def test_field_is_a_function_of_seed_time_and_place():
    rng = np.random.default_rng(1)
    x, y = rng.uniform(0, 1, 500), rng.uniform(0, 1, 500)
    a = _field().sample(x, y, 0.777)
    b = _field().sample(x, y, 0.777)
    assert np.array_equal(a, b)
    other = SyntheticEddies(0.1, 0.04, 0.05, (0.0, 1.0, 0.0, 1.0), 4).sample(x, y, 0.777)
    assert abs(np.corrcoef(a[:, 0], other[:, 0])[0, 1]) < 0.05 * 3   # 500 points: 3 sigma of noise
    # the amplitudes of one time do not depend on the times asked before
    ed = _field()
    ed.sample(x, y, 5.0)
    assert np.array_equal(ed.sample(x, y, 0.777), a)


@dataclass(frozen=True, kw_only=True)
class _ForcedTank(hydrostatic.Config):
    """A still tank forced everywhere, U = 1 m/s (Tu is then the fluctuation in m/s)."""

    def turbulence_forcing(self):
        L = 0.06
        return {"U": 1.0, "length": L, "time": L / 0.5, "x_a": -1.0, "y_b": -1.0, "ramp": 0.01,
                "x_cut": 10.0, "box": (0.0, self.W, 0.0, self.H), "x_sps": -1.0}


def test_forced_still_tank_carries_the_intensity():
    cfg = _ForcedTank(d=0.02, H=0.4, W=0.6, Tu=0.05, dt_max=2e-3)
    setup = hydrostatic.build(cfg)
    state = setup.state
    scheme = MPSScheme(cfg, state)
    ed = scheme._eddies
    early, late = [], []
    while state.t < 0.5 - 1e-9:
        info = scheme.step(state, cfg.dt_max)
        f = (state.kind == FLUID) & (state.label == BULK)
        core = f & (state.pos[:, 0] > 0.1) & (state.pos[:, 0] < 0.5) & (state.pos[:, 1] > 0.08) \
            & (state.pos[:, 1] < 0.3)
        if state.step <= 20:
            early.append((state.vel[core], ed.sample(state.pos[core, 0], state.pos[core, 1], state.t)))
        elif state.t > 0.2:
            late.append(state.vel[core])
    u = np.concatenate([a for a, _ in early])
    target = np.concatenate([b for _, b in early])
    miss = (u - target).std(0) / 0.05
    corr = np.corrcoef(u[:, 0], target[:, 0])[0, 1]
    sd = np.concatenate(late).std(0) / 0.05
    print(f"forced tank: first 20 steps corr {corr:.3f}, std(u - u') {miss} Tu U; [0.2, 0.5] s std {sd} Tu U; "
          f"particles forced {info['forced']}")
    assert corr > 0.97 and np.all(miss < 0.3)
    assert np.all((sd > 1.0) & (sd < 1.6))


def _late_spread(dt: float, t0: float = 0.2, t_end: float = 0.5) -> np.ndarray:
    """std(u) / (Tu U) of the forced tank's core over [t0, t_end] s at the fixed step ``dt``, sampled every 2 ms."""
    cfg = _ForcedTank(d=0.02, H=0.4, W=0.6, Tu=0.05, dt_max=dt)
    state = hydrostatic.build(cfg).state
    scheme = MPSScheme(cfg, state)
    every = int(round(2e-3 / dt))
    late = []
    for k in range(1, int(round(t_end / dt)) + 1):
        scheme.step(state, dt)
        if k % every == 0 and state.t > t0:
            x, y = state.pos[:, 0], state.pos[:, 1]
            core = (state.kind == FLUID) & (state.label == BULK) & (x > 0.1) & (x < 0.5) & (y > 0.08) & (y < 0.3)
            late.append(state.vel[core])
    return np.concatenate(late).std(0) / 0.05


def test_forced_still_tank_spread_at_two_steps():
    """The spread over [0.15, 0.3] s at 1e-3 and 2e-4 s within 10 % (about 15 s).

    Measured 1.307 / 1.274 and 1.276 / 1.288; with the relaxations written as fractions per step
    (``benchmarks/bench_dt_convergence.py --per-step --dt 1e-3,2e-4 --t0 0.15 --t-end 0.3``) 1.322 /
    1.298 and 1.517 / 1.513, 15 % apart, and 1.99 / 2.03 at 1e-4 s.
    """
    coarse, fine = _late_spread(1e-3, 0.15, 0.3), _late_spread(2e-4, 0.15, 0.3)
    print(f"forced tank [0.15, 0.3] s: std(u) / (Tu U) {coarse} at 1e-3 s, {fine} at 2e-4 s")
    assert np.all(np.abs(fine / coarse - 1) < 0.10)
    assert np.all((coarse > 1.0) & (coarse < 1.45) & (fine > 1.0) & (fine < 1.45))


@pytest.mark.slow
def test_forced_still_tank_spread_does_not_depend_on_the_step():
    """The spread at 1e-3 and 2.5e-4 s within 10 % (the five steps 1e-3 to 5e-5 s, in
    ``benchmarks/bench_dt_convergence.py`` and ``docs/solver-convergence.md``, stay within 1.28-1.36).

    With the relaxations written as fractions per step it was 1.29 / 1.34 at 1e-3 s and 1.66 / 1.79
    at 2.5e-4 s (4.7 / 4.9 at 5e-5 s): the projection's own error, removed whole at every step, came
    back as a velocity kick of a size independent of the step (:meth:`sim.mps.MPSScheme.relaxation`).
    """
    coarse, fine = _late_spread(1e-3), _late_spread(2.5e-4)
    print(f"forced tank [0.2, 0.5] s: std(u) / (Tu U) {coarse} at 1e-3 s, {fine} at 2.5e-4 s")
    assert np.all(np.abs(fine / coarse - 1) < 0.10)
    assert np.all((coarse > 1.0) & (coarse < 1.45) & (fine > 1.0) & (fine < 1.45))


def _own_part(T: float, d: float = 0.02, dt: float = 1e-3, **over) -> dict:
    """The forced tank (L = 6 cm) at the spacing ``d`` and the fixed step ``dt`` with the integral time ``T``,
    over [0.2, 0.35] s: ``std(u)``, ``std(u')`` (the imposed field at the same particles and times) and
    ``std(u - u')`` over Tu U, and the correlation of ``u'`` with ``u - u'``
    (``benchmarks/bench_dt_convergence.py --d D --dt DT --t-end 0.35 --eddy-speed 0.06/T``)."""

    @dataclass(frozen=True, kw_only=True)
    class Tank(_ForcedTank):
        def turbulence_forcing(self):
            return {**super().turbulence_forcing(), "time": T}

    cfg = Tank(d=d, H=0.4, W=0.6, Tu=0.05, dt_max=dt, **over)
    state = hydrostatic.build(cfg).state
    scheme = MPSScheme(cfg, state)
    us, fs = [], []
    every, k0 = int(round(2e-3 / dt)), int(round(0.2 / dt))
    for k in range(1, int(round(0.35 / dt)) + 1):
        scheme.step(state, dt)
        if k % every == 0 and k > k0:
            x, y = state.pos[:, 0], state.pos[:, 1]
            core = (state.kind == FLUID) & (state.label == BULK) & (x > 0.1) & (x < 0.5) & (y > 0.08) & (y < 0.3)
            us.append(state.vel[core])
            fs.append(scheme._eddies.sample(x[core], y[core], state.t))
    u, f = np.concatenate(us), np.concatenate(fs)
    own = u - f
    corr = np.array([np.corrcoef(own[:, c], f[:, c])[0, 1] for c in (0, 1)])
    return {"std": u.std(0) / 0.05, "field": f.std(0) / 0.05, "own": own.std(0) / 0.05, "corr": corr}


def test_forced_tank_carries_a_fast_field_without_the_repulsion():
    """With the integral time a quarter of the test's (0.03 s: a strain ``sigma T / s`` of 0.04 per
    integral time, ``s = L / 1.43``) and the pair repulsion off, the core carries the imposed field:
    ``std(u) / std(u')`` 1.05 / 1.03 (measured), the own part 0.31 / 0.29 Tu U; with the repulsion 1.22
    / 1.17 and 0.70 / 0.61 (``docs/solver-convergence.md``, "Where the spread above 1 comes from").
    About 5 s."""
    off = _own_part(0.03, repulsion_stiffness=0.0)
    on = _own_part(0.03)
    print(f"T = 0.03 s: without the repulsion std(u) / std(u') {off['std'] / off['field']}, own {off['own']}; "
          f"with it {on['std'] / on['field']}, own {on['own']}")
    assert np.all(np.abs(off["std"] / off["field"] - 1) < 0.10) and np.all(off["own"] < 0.45)
    assert np.all(on["std"] / on["field"] > 1.12) and np.all(on["own"] > 0.5)


def test_forced_tank_repulsion_resists_a_slow_field():
    """With the integral time four times the test's (0.48 s, a strain of 0.57 per integral time, beyond
    the 0.1 that brings lattice neighbours within the repulsion's 0.9 d) the own part opposes the
    field: its correlation with ``u'`` is -0.61 / -0.62 (measured) and the spread 0.80 / 0.76 Tu U, under
    the field's 0.93 / 0.91; without the repulsion the correlation is 0.06 / 0.13. About 4 s."""
    on = _own_part(0.48)
    off = _own_part(0.48, repulsion_stiffness=0.0)
    print(f"T = 0.48 s: corr(u', u - u') {on['corr']} with the repulsion, {off['corr']} without; "
          f"std(u) {on['std']}, std(u') {on['field']}")
    assert np.all(on["corr"] < -0.45) and np.all(on["std"] < on["field"])
    assert np.all(np.abs(off["corr"]) < 0.25)


@pytest.mark.slow
def test_forced_tank_spread_tends_to_the_fields_with_resolution():
    """At L = 6 cm and T = 0.12 s, d = 2, 1 and 0.5 cm (L / d = 3, 6, 12; steps 1e-3, 5e-4, 2.5e-4 s):
    ``std(u) / std(u') - 1`` falls at each halving of d, in u by at least a quarter (measured 0.266,
    0.177, 0.100; 0.035 at d = 0.25 cm, ``docs/solver-convergence.md``), in v (0.291, 0.233, 0.183) by at
    least a tenth; the own part ``std(u - u')`` falls with it (1.18 / 1.05, 0.92 / 0.88, 0.77 / 0.76 Tu U).
    About 80 s."""
    rows = [_own_part(0.12, d, dt) for d, dt in ((0.02, 1e-3), (0.01, 5e-4), (0.005, 2.5e-4))]
    excess = np.array([r["std"] / r["field"] - 1 for r in rows])
    own = np.array([r["own"] for r in rows])
    print(f"std(u) / std(u') - 1 at d = 2, 1, 0.5 cm: {excess.tolist()}; own part {own.tolist()}")
    assert np.all(excess[1:, 0] < excess[:-1, 0] * 0.75) and np.all(excess[1:, 1] < excess[:-1, 1] * 0.9)
    assert excess[-1, 0] < 0.15 and np.all(excess > 0)
    assert np.all(own[1:] < own[:-1] * 0.95)


def test_tu_without_a_forcing_region_is_refused(tmp_path):
    with pytest.raises(UserError, match="Tu=0"):
        hydrostatic.Config(d=0.02, Tu=0.02)
    from sim.cli import main
    assert main(["run", "dam_break", "--out", str(tmp_path / "r"), "--set", "Tu=0.02", "--quiet"]) == 2
    assert not (tmp_path / "r").exists()


def _coarse(tmp, sets):
    cfg = resolve_case_config(fw, None, COARSE + sets)
    last = {}
    run("falling_water", cfg, out=tmp, progress=False, vtu=False, callback=lambda s: last.update(s=s))
    return last["s"]


def test_tu0_reproduces_the_laminar_reference(tmp_path):
    # the reference was written by the code before the turbulence model and before the
    # depth bound of the time step; with that bound off, Tu = 0 is that code to the bit up to
    # the neighbour lists' skin headroom (sim.mps.SKIN_HEADROOM), which sums each row's pairs
    # in another order: after these 301 steps positions, velocities and pressures then differ
    # by 1.1e-12, 2.3e-11 and 9.3e-12 of their largest values (rounding grown over the run)
    s = _coarse(tmp_path / "a", ["Tu=0", "depth_courant=0"])
    ref = np.load(REF)
    assert s.step == int(ref["step"])
    for k in ("id", "label"):
        assert np.array_equal(getattr(s, k), ref[k]), k
    for k in ("pos", "vel", "p"):
        a, b = getattr(s, k), ref[k]
        same = np.isnan(b)
        assert np.array_equal(np.isnan(a), same), k
        assert np.abs(a[~same] - b[~same]).max() <= 1e-9 * np.abs(b[~same]).max(), k


def test_forcing_is_reproducible_per_seed(tmp_path):
    a = _coarse(tmp_path / "a", ["Tu=0.03", "seed=5"])
    b = _coarse(tmp_path / "b", ["Tu=0.03", "seed=5"])
    c = _coarse(tmp_path / "c", ["Tu=0.03", "seed=6"])
    ref = np.load(REF)
    assert np.array_equal(a.pos, b.pos) and np.array_equal(a.vel, b.vel)
    assert len(c.pos) != len(a.pos) or not np.array_equal(a.pos, c.pos)
    assert len(a.pos) != len(ref["pos"]) or np.abs(a.pos - ref["pos"]).max() > 1e-3


def _gallery():
    import importlib.util

    spec = importlib.util.spec_from_file_location("breakup_vs_tu", Path(__file__).resolve().parents[1] / "gallery"
                                                  / "breakup_vs_tu.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_mass_discharge_and_the_breakup_gallery(tmp_path):
    import json

    gal = _gallery()
    assert gal.main(["--quick", "--out", str(tmp_path)]) == 0
    rows = json.loads((tmp_path / "breakup_vs_tu_coarse.json").read_text())
    assert [r["Tu"] for r in rows] == [0.0, 0.03]
    by = {r["Tu"]: r for r in rows}
    print(f"coarse discharge [0.4, 0.8] s: Tu=0 {by[0.0]['q']:.4f}, Tu=0.03 {by[0.03]['q']:.4f} m^2/s")
    assert all(r["mass_ok"] for r in rows)
    assert abs(by[0.03]["q"] / by[0.0]["q"] - 1) < 0.10
    for r in rows:
        bj = json.loads((tmp_path / "runs_coarse" / f"tu_{r['Tu']:g}" / "breakup.json").read_text())
        assert r["x_fws"] == bj["x_fws"] and r["n_births"] == bj["n_births"]
    # the laws: h_c = (q^2/g)^(1/3) = 0.06341 m, F_i = 1; 0.06341 * 0.85 / 0.03^0.82 = 0.9557 m; 6 * 0.05^0.32 = 2.3006 m
    assert by[0.03]["law_castillo"] == pytest.approx(0.9557, abs=1e-3)
    assert by[0.0]["law_castillo"] == math.inf
    assert by[0.0]["law_horeni"] == pytest.approx(2.3006, abs=1e-3)
    assert (tmp_path / "breakup_vs_tu_coarse.png").stat().st_size > 10_000
    assert gal.main(["--quick", "--tu", "a,b", "--out", str(tmp_path)]) == 2


def test_paper_ko_preset_is_the_scheme_of_the_paper_time():
    cfg = resolve_case_config(fw, None, ["preset=paper_ko"])
    assert (cfg.weight, cfg.gradient, cfg.ppe_source, cfg.wall_pressure) == ("standard", "standard", "standard", "ppe")
    assert (cfg.collision_dist, cfg.repulsion_dist, cfg.Tu, cfg.d, cfg.dt_max) == (0.5, 0.0, 0.0, 0.005, 5e-5)
    # the paper's eq. (1) with its eddy viscosity; Koshizuka and Oka's free surface for the pressure only
    assert (cfg.sps, cfg.free_surface, cfg.asym, cfg.beta) == ("on", "density", 0.2, 0.97)
    paper = resolve_case_config(fw, None, ["preset=paper"])
    assert paper.Tu == fw.TU_DEFAULT and paper.weight == "wendland"


def _ko_run(tmp_path, name, t_end, *sets):
    import warnings

    import numpy as np

    from sim.simulation import run

    cfg = resolve_case_config(fw, None, ["preset=paper_ko", "d=0.01", "tank_length=0.5", "tank_depth=0.5",
                                         "dt_max=5e-4", f"t_end={t_end}", f"output_dt={t_end}", *sets])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = run("falling_water", cfg, out=tmp_path / name, progress=False, vtu=False)
    z = np.load(tmp_path / name / "frame_00001.npz")
    fluid = z["kind"] == 0
    return s, float(np.linalg.norm(z["vel"][fluid], axis=1).max())


@pytest.mark.slow
def test_paper_ko_runs_with_koshizuka_and_okas_free_surface_and_blows_up_without_it(tmp_path):
    """The scheme of the paper's time needs its own free-surface test (every particle with
    n* < beta n0 is a Dirichlet particle): with the asymmetry test of today's classifier the
    density-only source throws the water out within 0.02 s (speeds of tens of m/s); with
    Koshizuka and Oka's test the start is the physical one: by 0.25 s the water over the crest
    has fallen freely for at most 0.25 s from the crest speed sqrt(2 g h) (h ~ 1.5 H_d), so
    it is slower than 0.25 g + 1.5 = 4 m/s (measured: 2.4 m/s), and none has left."""
    s, vmax = _ko_run(tmp_path, "ko", 0.25)
    assert s.removed == 0 and vmax < 4.0
    s, vmax = _ko_run(tmp_path, "asym", 0.015, "free_surface=label")
    assert vmax > 10.0


def test_paper_ko_takes_the_density_surface_for_the_pressure_and_the_label_for_the_rest(tmp_path):
    """``free_surface = "density"`` makes every particle with ``n* < beta n0`` a Dirichlet particle of
    the pressure (Koshizuka and Oka 1996) while the surface label, on which the surface tension acts and
    which the pictures draw, keeps Gotoh et al.'s asymmetry test: one particle thick. At 0.02 s (d = 1
    cm, 2,864 fluid particles) the label marks 61 particles, against 345 when the asymmetry test is
    dropped for everything (``asym = 0``, ``beta_min = beta``: the surface several particles thick that
    the paper's Gotoh et al. test exists to thin), and the start is as calm (1.2 m/s at most either way)."""
    import numpy as np

    counts = {}
    for name, sets in (("ko", ()), ("thick", ("asym=0", "beta_min=0.97"))):
        s, vmax = _ko_run(tmp_path, name, 0.02, *sets)
        z = np.load(tmp_path / name / "frame_00001.npz")
        fluid = z["kind"] == 0
        counts[name] = int((z["label"][fluid] == 1).sum())
        assert s.removed == 0 and vmax < 2.0
    assert counts["ko"] < 0.3 * counts["thick"] and counts["ko"] > 20
