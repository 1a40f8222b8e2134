"""Regression tier: short runs of the solver against stored end states.

The runs are those of ``tests/conftest.py``; ``tests/ref/make_refs.py`` wrote
their references (``tests/ref/regression_*.npz``) with the solver before its
step was split into parts, and every change of the step since has kept them.

* Through the time loop (:func:`sim.simulation.run`, its output landing and
  the neighbour lists dropped at each checkpoint): a 20-step dam break
  (a = 20 cm, d = 2 cm, 592 particles), 30 steps of the coarse falling
  water (d = 2 cm, 626 particles) at the default Tu (synthetic eddies, SPS
  viscosity, surface tension) and at Tu = 0, and 6 steps of a dam break at
  d = 5 mm (4,672 particles: the kernels on every thread, the lists built
  by the parallel passes; its reference was written by the solver of the
  commit before the split, as the others).
* The scheme alone on a dam break of 6 x 12 particles, 8 steps, for every
  PPE source x weight x gradient x wall pressure (36) and every other
  preconditioner with the default physics (5): the combinations are read
  from the options' registered choices, so a new choice without a reference
  fails here until ``make_refs.py`` is rerun.

Tolerance: each float field within ``1e-12 max|ref|`` of the reference,
integer fields (kinds, ids, labels) and the step count exactly. A step that
keeps the order of every sum reproduces the references to the bit (every
change since they were written has, but the lists' skin headroom, which
reorders the sums of a row: two combinations with the density-only source
then moved by 1.05e-12 and 2.2e-12 and the combinations were written
again, as ``make_refs.py`` says). The tolerance sits at the rounding
level: reversing the order of every neighbour row (each sum reordered, no
formula changed) kept the three coarse runs and 36 combinations within it,
and moved the five others, those with the density-only source (whose
``rho / dt^2`` amplifies the rounding of ``n*``), by 1.2e-12 to 1.9e-12 of
their largest value; a change that reorders sums must be argued
rounding-only before its references are rewritten. A coefficient of one
kernel changed by 1e-9 (the Wendland weight's ``1 + 4 q`` to ``1 +
4.000000004 q``) failed 26 of the 45 checks then (before the d = 5 mm run was added): the three coarse runs (their
positions moved by 2e-11 m in the dam break and 8e-11 m in the falling
water, 25 and 100 times the tolerance) and every combination with the
Wendland weight (positions by 1.6e-12 to 1.3e-9 m against 1.2e-13 m); the
combinations with the standard weight, which the change does not touch,
passed.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import COMBINATION_FILE, REF_DIR, REGRESSION_RUNS, combination_key, combination_run, combinations
from conftest import regression_run, state_arrays

RTOL = 1e-12


def _compare(ref, got, what: str) -> None:
    """Every array of ``ref`` in ``got``: floats within RTOL max|ref|, the rest exactly."""
    for key in ref:
        a = np.asarray(ref[key])
        b = np.asarray(got[key])
        assert a.shape == b.shape, f"{what}: {key} has shape {b.shape}, the reference {a.shape}"
        if a.dtype.kind == "f":
            same_nan = np.isnan(a) == np.isnan(b)
            assert same_nan.all(), f"{what}: {key} has NaN where the reference has none, or the reverse"
            finite = ~np.isnan(a)
            scale = float(np.abs(a[finite]).max()) if finite.any() else 0.0
            err = float(np.abs(a[finite] - b[finite]).max()) if finite.any() else 0.0
            assert err <= RTOL * max(scale, 1e-300), (
                f"{what}: {key} differs from the reference by {err:.3g} (max |ref| {scale:.3g}, "
                f"tolerance {RTOL:g} of it)")
        else:
            assert np.array_equal(a, b), f"{what}: {key} differs from the reference"


@pytest.mark.parametrize("name", list(REGRESSION_RUNS))
def test_coarse_run_reproduces_its_reference(name, request):
    fixture = {"dam_break": "coarse_dam_break", "falling_water": "coarse_falling_water"}.get(name)
    state, dts = request.getfixturevalue(fixture) if fixture else regression_run(name)
    ref = np.load(REF_DIR / f"regression_{name}.npz")
    _compare(ref, state_arrays(state, dts), name)
    assert len(dts) == REGRESSION_RUNS[name][2]


def test_turbulence_makes_the_falling_water_references_differ():
    """The default Tu is not a no-op on the stored run (else the Tu = 0 reference would guard nothing more)."""
    a = np.load(REF_DIR / "regression_falling_water.npz")
    b = np.load(REF_DIR / "regression_falling_water_tu0.npz")
    diff = np.abs(a["vel"] - b["vel"]).max()
    print(f"max velocity difference between Tu = 0.015 and Tu = 0 after 30 steps: {diff:.3g} m/s")
    assert diff > 1e-3


_REF = np.load(COMBINATION_FILE) if COMBINATION_FILE.is_file() else {}


@pytest.mark.parametrize("combo", combinations(), ids=combination_key)
def test_every_option_combination_reproduces_its_reference(combo):
    key = combination_key(combo)
    ref = {k[len(key) + 2:]: _REF[k] for k in getattr(_REF, "files", ()) if k.startswith(key + "__")}
    assert ref, f"no reference for {key}: rerun tests/ref/make_refs.py combinations"
    _compare(ref, combination_run(combo), key)
