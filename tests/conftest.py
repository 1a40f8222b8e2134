"""Shared synthetic runs of the solver: the regression tier's cases and the fixtures over them.

The runs (:data:`REGRESSION_RUNS`, :func:`combinations`) are defined here once
and used three ways: ``tests/ref/make_refs.py`` stores their end states in
``tests/ref/*.npz``, ``tests/test_regression.py`` reruns them against those
files, and the session fixtures (``coarse_dam_break``, ``coarse_falling_water``)
hand their end states to the other test files, which then need not run their
own. Every run is coarse: the whole set takes a few seconds.
"""

from __future__ import annotations

import dataclasses
import itertools
import tempfile
from pathlib import Path

import numpy as np
import pytest

REF_DIR = Path(__file__).parent / "ref"

#: the falling-water scene at d = 2 cm (the geometry of the coarse runs of ``tests/test_turbulence.py``)
FALLING_WATER_COARSE = ["preset=quick", "d=0.02", "tank_length=0.3", "tank_depth=0.3", "fall_height=0.55",
                        "level0=1.2", "output_dt=0.005", "dt_max=1e-3", "t_end=0.3"]

#: the coarse plunge-pool run of ``tests/test_pool.py`` (d = 2 cm, 2.4 s, laminar), a background job of
#: the suite (``tests/background.py``)
POOL_SETS = ["preset=quick_pool", "d=0.02", "tank_length=0.4", "tank_depth=0.42", "fall_height=0.6",
             "level0=1.2", "dt_max=1e-3", "output_dt=0.02", "t_end=2.4", "breakup_t0=1.2", "Tu=0",
             "pool_length=0.45", "pool_depth=0.14", "sill_height=0.14", "sill_width=0.08"]

#: name -> (case, --set items, steps) of the runs through the time loop (:func:`sim.simulation.run`);
#: their end states are ``tests/ref/regression_<name>.npz``
REGRESSION_RUNS = {
    # a = 20 cm, d = 2 cm: 200 fluid particles, outputs every 10 ms (the loop shortens steps to land on them)
    "dam_break": ("dam_break", ["d=0.02", "a=0.2", "output_dt=0.01"], 20),
    # the default turbulence intensity (synthetic eddies, SPS viscosity) and surface tension
    "falling_water": ("falling_water", FALLING_WATER_COARSE, 30),
    "falling_water_tu0": ("falling_water", FALLING_WATER_COARSE + ["Tu=0"], 30),
    # d = 5 mm: 4,600 particles, above the scheme's PARALLEL_MIN_PARTICLES and the lists' SERIAL_MAX_ROWS,
    # so the kernels run on every thread and the lists are built by the parallel passes
    "dam_break_parallel": ("dam_break", ["d=0.005", "a=0.2", "output_dt=0.002"], 6),
}

#: the tiny case of the combinations: a dam break of 6 x 12 particles (d = 1 cm), 8 steps
COMBINATION_CASE = ("dam_break", ["d=0.01", "a=0.06"], 8)
COMBINATION_FILE = REF_DIR / "regression_combinations.npz"

#: the per-particle fields a regression reference keeps
FIELDS = ("pos", "vel", "p", "p_ppe", "n", "label", "kind", "id", "iso_age")


def choices(name: str) -> tuple[str, ...]:
    """The registered names of a solver option (``SolverConfig``'s ``choices``)."""
    from sim.config import SolverConfig

    return next(f for f in dataclasses.fields(SolverConfig) if f.name == name).metadata["choices"]


def combinations() -> list[dict[str, str]]:
    """Every PPE source x weight x gradient x wall pressure (default preconditioner), then every
    other preconditioner with the default physics."""
    from sim.config import SolverConfig

    out = [dict(zip(("ppe_source", "weight", "gradient", "wall_pressure"), c))
           for c in itertools.product(choices("ppe_source"), choices("weight"), choices("gradient"),
                                      choices("wall_pressure"))]
    default = SolverConfig().preconditioner
    out += [{"preconditioner": p} for p in choices("preconditioner") if p != default]
    return out


def combination_key(combo: dict[str, str]) -> str:
    return "__".join(f"{k}={v}" for k, v in sorted(combo.items()))


def run_loop(case: str, sets: list[str], steps: int, out: Path):
    """``steps`` steps of ``case`` through the time loop into ``out``; (end state, steps' dt)."""
    from sim.cases import get_case
    from sim.simulation import resolve_case_config, run

    cfg = resolve_case_config(get_case(case), sets=sets)
    seen = []
    times = [0.0]

    def keep(state):
        seen[:] = [state]
        times.append(state.t)

    run(case, cfg, out=out, progress=False, max_steps=steps, callback=keep, vtu=False)
    return seen[0], np.diff(times)


def run_scheme(case: str, sets: list[str], steps: int, **options):
    """``steps`` steps of the scheme alone (no time loop) on ``case`` with ``options`` set; (state, dts)."""
    from sim.cases import get_case
    from sim.mps import MPSScheme
    from sim.simulation import resolve_case_config

    mod = get_case(case)
    cfg = resolve_case_config(mod, sets=sets + [f"{k}={v}" for k, v in options.items()])
    state = mod.build(cfg).state
    scheme = MPSScheme(cfg, state)
    dts = [scheme.step(state, scheme.stable_dt(state))["dt"] for _ in range(steps)]
    return state, np.array(dts)


def state_arrays(state, dts, prefix: str = "", rows=None) -> dict[str, np.ndarray]:
    """The fields of :data:`FIELDS` (over ``rows``, default all), ``t``, ``step`` and ``dt`` under ``prefix``."""
    rows = slice(None) if rows is None else rows
    out = {prefix + f: np.asarray(getattr(state, f))[rows] for f in FIELDS}
    out[prefix + "t"] = np.float64(state.t)
    out[prefix + "step"] = np.int64(state.step)
    out[prefix + "dt"] = np.asarray(dts, np.float64)
    return out


def regression_run(name: str):
    """The end state and steps' dt of :data:`REGRESSION_RUNS` ``[name]`` (in a temporary run folder)."""
    case, sets, steps = REGRESSION_RUNS[name]
    with tempfile.TemporaryDirectory(prefix=f"regression-{name}-") as tmp:
        return run_loop(case, sets, steps, Path(tmp) / "run")


def combination_run(combo: dict[str, str]) -> dict[str, np.ndarray]:
    """The tiny dam break with ``combo`` set: the fluid rows' positions, velocities, pressures, densities
    and labels, the walls' pressures, ``t`` and the steps' ``dt``."""
    case, sets, steps = COMBINATION_CASE
    state, dts = run_scheme(case, sets, steps, **combo)
    fluid = state.kind == 0
    out = {f: getattr(state, f)[fluid] for f in ("pos", "vel", "p", "n", "label")}
    out["p_wall"] = state.p[state.kind == 1]
    out["t"] = np.float64(state.t)
    out["dt"] = dts
    return out


@pytest.fixture(scope="session")
def coarse_dam_break():
    """End state of the 20-step coarse dam break of :data:`REGRESSION_RUNS` (do not modify it)."""
    return regression_run("dam_break")


@pytest.fixture(scope="session")
def coarse_falling_water():
    """End state of the 30-step coarse falling water at the default Tu (do not modify it)."""
    return regression_run("falling_water")


# ----------------------------------------------------------- the long jobs beside the other tests
def pytest_collection_modifyitems(session, config, items):
    """Start the suite's long subprocess jobs of the selected tests (:mod:`background`) and run
    their tests last."""
    import background

    if not config.option.collectonly:
        background.start(items)


def pytest_sessionfinish(session, exitstatus):
    import background

    background.stop_all()
