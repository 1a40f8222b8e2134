"""Tanks at rest stay at rest at the default solver settings, deep ones included.

Each test runs ``falling-water run hydrostatic`` through :func:`sim.simulation.run`
(default ``dt_max = 1e-3 s``, ``courant = 0.4``, output every 0.1 s) for 3 s
and checks every output:

- rms speed of the fluid ``sqrt(2 ke / (rho d^2 N))`` below 1 mm/s (at rest
  it stays at 0.02-0.3 mm/s; a tank that starts moving passes 1 cm/s, and
  3-5 cm/s by 3 s);
- ``p_err`` within 0.005 of ``d / (2 H)``, the offset that the free surface
  (``p = 0`` on the top row of centres, ``d / 2`` below the water's surface)
  gives to ``rho g (H - y)`` (measured: within 0.0004 of it at rest; a tank
  that has started moving is off by 0.05-0.27 at 3 s).

With the step bound before the depth bound of ``MPSScheme.stable_dt`` (``dt_max``
then sets every step), the tanks of 40 rows and more at d = 1 cm start to
move after 1.2-3 s (see the report of ``benchmarks/bench_tank_at_rest.py``).
The 60-row tank runs in the default tier, as the suite's background job
(``tests/background.py``: the same run through the command line, on one
thread, beside the other tests); the wider and deeper ones are marked ``slow``.
"""

import numpy as np
import pytest

from sim.cases import get_case
from sim.simulation import resolve_case_config, run

T_END = 3.0
V_RMS_MAX = 1e-3       # m/s
P_ERR_TOL = 0.005


def tank_sets(nx: int, ny: int, d: float) -> list[str]:
    """The ``--set`` items of a tank of ``nx`` x ``ny`` particles at spacing ``d``."""
    return [f"d={d}", f"W={nx * d}", f"H={ny * d}", f"t_end={T_END}", "output_dt=0.1"]


#: the tank of the default tier, run by the suite's background job (``tests/background.py``)
SUITE_TANK = (20, 60, 0.01)


def _run_tank(tmp_path, nx, ny, d):
    cfg = resolve_case_config(get_case("hydrostatic"), None, tank_sets(nx, ny, d))
    log = run("hydrostatic", cfg, out=tmp_path, progress=False, vtu=False).log
    return _measure(cfg, log, nx, ny, d)


def _measure(cfg, log, nx, ny, d):
    t = np.array([r["t"] for r in log])
    ke = np.array([r["ke"] for r in log])
    err = np.array([r["p_err"] for r in log])
    n_fluid = nx * ny
    v_rms = np.sqrt(2.0 * ke / (cfg.rho * d * d * n_fluid))
    return cfg, t, v_rms, err


def _check(cfg, t, v_rms, err):
    assert t[-1] == pytest.approx(T_END)
    worst = int(np.argmax(v_rms))
    assert v_rms[worst] < V_RMS_MAX, f"the tank moves: rms speed {v_rms[worst]:.3g} m/s at t = {t[worst]:.1f} s"
    offset = cfg.d / (2 * cfg.H)
    bad = int(np.argmax(np.abs(err[1:] - offset))) + 1
    assert abs(err[bad] - offset) < P_ERR_TOL, \
        f"p_err {err[bad]:.4f} at t = {t[bad]:.1f} s, {offset:.4f} expected from the free surface's offset"


@pytest.mark.slow
def test_shallow_coarse_tank_stays_at_rest(tmp_path):
    _check(*_run_tank(tmp_path, 40, 20, 0.02))


def test_tank_of_60_rows_stays_at_rest():
    # `falling-water run hydrostatic --set` tank_sets(*SUITE_TANK), started at collection
    import background

    from sim import io

    code, stdout, stderr, folder = background.wait("tank")
    assert code == 0, stdout[-2000:] + stderr[-2000:]
    cfg = resolve_case_config(get_case("hydrostatic"), None, tank_sets(*SUITE_TANK))
    _check(*_measure(cfg, io.read_log(folder / "run"), *SUITE_TANK))


@pytest.mark.slow
@pytest.mark.parametrize("nx, ny, d", [(40, 60, 0.01), (40, 80, 0.01), (80, 40, 0.01)])
def test_wide_and_deep_tank_stays_at_rest(tmp_path, nx, ny, d):
    _check(*_run_tank(tmp_path, nx, ny, d))


def test_depth_bound_follows_the_hydrostatic_head():
    # the bound reads the depth from the pressures: at rest it equals depth_courant d / sqrt(g (H + 23 d))
    from sim.cases.base import assemble, lattice, tank_walls
    from sim.config import SolverConfig
    from sim.mps import DEPTH_OFFSET, MPSScheme
    from sim.state import FLUID

    d = 0.01
    cfg = SolverConfig(d=d)
    s = assemble(lattice(0, 0.2, 0, 0.6, d), [tank_walls(0, 0.2, 0, 0.65, d)], d)
    scheme = MPSScheme(cfg, s)
    # before the first solve (no pressure) the depth is 0: the bound is above dt_max at d = 1 cm
    assert scheme.depth_dt(s) == pytest.approx(cfg.depth_courant * d / np.sqrt(cfg.g * DEPTH_OFFSET * d))
    assert scheme.stable_dt(s) == cfg.dt_max and scheme.bound == "dt_max"
    f = s.kind == FLUID
    s.p[f] = cfg.rho * cfg.g * (0.6 - s.pos[f, 1])
    s.p[np.flatnonzero(f)[:30]] = 1e6         # spikes on 30 of 1200 particles do not shorten the step
    h = scheme.stable_dt(s)
    head = 0.6                                # twice the median of rho g (H - y)
    assert h == pytest.approx(cfg.depth_courant * d / np.sqrt(cfg.g * (head + DEPTH_OFFSET * d)), rel=0.03)
    assert h < cfg.dt_max and h == scheme.depth_dt(s) and scheme.bound == "depth"


def test_depth_tau_step_shortens_the_relaxation_only_above_its_step():
    # depth_tau_step = 0.16: steps up to 0.16 d / sqrt(g (H + 23 d)) keep depth_tau's cap; a step twice
    # as long relaxes over half of it (gamma = h / tau four times the weight); off (0) the cap ignores h
    from sim.cases.base import assemble, lattice, tank_walls
    from sim.config import SolverConfig
    from sim.mps import MPSScheme
    from sim.state import FLUID

    d = 0.01
    s = assemble(lattice(0, 0.2, 0, 0.6, d), [tank_walls(0, 0.2, 0, 0.65, d)], d)
    f = s.kind == FLUID
    s.p[f] = 1000.0 * 9.81 * (0.6 - s.pos[f, 1])
    on = MPSScheme(SolverConfig(d=d, depth_tau_step=0.16), s)
    off = MPSScheme(SolverConfig(d=d), s)
    t_d = on.depth_time(s)
    cap = 12.0 * t_d
    assert cap < 0.1                                     # the depth cap, not ppe_tau, sets tau here
    for h in (0.05 * t_d, 0.16 * t_d):
        assert on.density_tau(s, h) == pytest.approx(cap, rel=1e-12)
    assert on.density_tau(s, 0.32 * t_d) == pytest.approx(0.5 * cap, rel=1e-12)
    assert on.density_tau(s, 0.64 * t_d) == pytest.approx(0.25 * cap, rel=1e-12)
    for h in (0.16 * t_d, 0.64 * t_d, None):
        assert off.density_tau(s, h) == pytest.approx(cap, rel=1e-12)


@pytest.mark.slow
def test_tank_stays_at_rest_at_twice_the_depth_bound_with_depth_tau_step(tmp_path):
    # depth_courant = 0.32 alone: the 20 x 60 tank's kinetic energy grows from 2.5 s (3.0e-6 J/m at 3 s);
    # with depth_tau_step = 0.16 it stays near 5e-7 J/m (docs/solver-convergence.md, "The step size")
    nx, ny, d = 20, 60, 0.01
    cfg = resolve_case_config(get_case("hydrostatic"), None,
                              [f"d={d}", f"W={nx * d}", f"H={ny * d}", f"t_end={T_END}", "output_dt=0.1",
                               "depth_courant=0.32", "dt_max=2e-3", "depth_tau_step=0.16"])
    s = run("hydrostatic", cfg, out=tmp_path, progress=False, vtu=False)
    assert s.bounds["depth"] > 0.95 * s.steps
    t = np.array([r["t"] for r in s.log])
    ke = np.array([r["ke"] for r in s.log])
    v_rms = np.sqrt(2.0 * ke / (cfg.rho * d * d * nx * ny))
    _check(cfg, t, v_rms, np.array([r["p_err"] for r in s.log]))
    late = ke[t > 2.0]
    assert late.max() < 2 * ke[(t > 0.9) & (t < 2.0)].max(), "the kinetic energy grows after 2 s"
