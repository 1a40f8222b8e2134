"""The shared particle classifier and the isolation bookkeeping.

Exact tests (labels are integers): a flat free surface on a lattice tank is
one particle thick and no interior particle, including those against the
walls and the floor, is flagged; the same after the tank has settled under
the solver (0.5 s); in a block disordered by 0.1 d the interior asymmetry
stays under 0.65 of the threshold and the top row's above twice it (the
margins behind ``asym = 0.2``); a
lone particle and a pair are isolated, a 3 x 3 blob is not (edge surface,
centre bulk); water sliding on a wall with no water neighbour is isolated.
Isolation ages are compared with the times set, exactly.
"""

import subprocess
import sys

import numpy as np
import pytest

from sim.cases.base import assemble, lattice, tank_walls
from sim.classify import ClassifyParams, classify_particles, reference_density, update_isolation
from sim.config import SolverConfig
from sim.state import BULK, FLUID, ISOLATED, NONFLUID, SURFACE, ParticleState

D = 0.01


def _tank_labels(state, params=None):
    label, n = classify_particles(state.pos, state.kind, state.d, params)
    return label, n


@pytest.mark.parametrize("weight", ["standard", "wendland"])
def test_flat_surface_on_a_lattice_tank_is_one_particle_thick(weight):
    s = assemble(lattice(0, 0.2, 0, 0.15, D), [tank_walls(0, 0.2, 0, 0.25, D)], D)
    label, n = _tank_labels(s, ClassifyParams(weight=weight))
    f = s.kind == FLUID
    top = f & (np.abs(s.pos[:, 1] - 0.145) < 1e-9)
    assert np.all(label[top] == SURFACE)
    assert np.all(label[f & ~top] == BULK)          # also the columns and row touching the walls
    assert np.all(label[~f] == NONFLUID)
    n0 = reference_density(D, ClassifyParams(weight=weight))
    wall_side = f & (s.pos[:, 0] < D) & (s.pos[:, 1] < 0.1)
    np.testing.assert_allclose(n[wall_side], n0, rtol=1e-9)   # walls and dummies fill the neighbourhood


def test_settled_tank_keeps_a_one_particle_surface():
    from sim.mps import MPSScheme

    cfg = SolverConfig(d=D)
    s = assemble(lattice(0, 0.2, 0, 0.15, D), [tank_walls(0, 0.2, 0, 0.25, D)], D)
    scheme = MPSScheme(cfg, s)
    while s.t < 0.5:
        scheme.step(s, scheme.stable_dt(s))
    f = s.kind == FLUID
    label, _ = classify_particles(s.pos, s.kind, D, ClassifyParams.from_config(cfg))
    np.testing.assert_array_equal(label, s.label)    # the solver's labels are the shared classifier's
    surf = f & (label == SURFACE)
    assert surf.sum() == 20 and (f & (label == ISOLATED)).sum() == 0
    cols = np.round(s.pos[surf, 0] / D - 0.5).astype(int)
    assert sorted(cols) == list(range(20))           # one per column ...
    for c in range(20):                              # ... and it is the topmost of its column
        col = f & (np.round(s.pos[:, 0] / D - 0.5) == c)
        assert s.pos[surf & col, 1].max() == s.pos[col, 1].max()


def test_interior_asymmetry_of_a_disordered_block_is_well_below_the_threshold():
    from sim.kernels.neighbours import build_neighbours
    from sim.kernels.operators import density_asymmetry
    from sim.kernels.weights import weight_code

    rng = np.random.default_rng(5)
    pos = lattice(0, 0.3, 0, 0.3, D) + rng.uniform(-0.1, 0.1, (900, 2)) * D
    kind = np.zeros(len(pos), np.int8)
    start, idx = build_neighbours(pos, 2.1 * D)
    p = ClassifyParams()
    n, a, nf = density_asymmetry(pos, kind, start, idx, 2.1 * D, weight_code(p.weight), D, np.ones(len(pos), bool))
    inner = np.all(np.abs(pos - 0.15) < 0.15 - 3 * D, axis=1)
    edge = np.all(np.abs(pos - 0.15) < 0.15 - 0.5 * D, axis=1) & (pos[:, 1] > 0.3 - D)
    n0 = reference_density(D, p)
    assert a[inner].max() < 0.65 * p.asym            # measured 0.12
    assert n[inner].min() > 1.05 * p.beta_min * n0   # measured 0.88 n0: beta_min = 0.8 never flags the interior
    assert a[edge].min() > 2 * p.asym                # measured 0.43: the top row is clearly one-sided


def test_lone_pair_and_blob():
    p = ClassifyParams()
    lone = np.array([[0.0, 0.0]])
    pair = np.array([[1.0, 1.0], [1.0 + D, 1.0]])
    blob = lattice(0, 3 * D, 0, 3 * D, D) + [2.0, 2.0]
    pos = np.vstack([lone, pair, blob])
    kind = np.zeros(len(pos), np.int8)
    label, _ = classify_particles(pos, kind, D, p)
    assert label[0] == ISOLATED and np.all(label[1:3] == ISOLATED)
    b = label[3:].reshape(3, 3)
    assert b[1, 1] == BULK
    assert np.all(np.delete(b.ravel(), 4) == SURFACE)


def test_water_on_a_wall_without_water_neighbours_is_isolated():
    wall = lattice(0, 0.1, -0.04, 0, D)
    pos = np.vstack([[[0.05, 0.005]], wall])
    kind = np.r_[FLUID, np.full(len(wall), 1)].astype(np.int8)
    label, n = classify_particles(pos, kind, D)
    assert label[0] == ISOLATED and n[0] > 0


def test_update_isolation_ages_and_resets():
    pos = np.array([[0.0, 0.0], [1.0, 0.0]])
    s = ParticleState(pos=pos.copy(), vel=np.zeros((2, 2)), kind=np.zeros(2, np.int8), d=D)
    s.t = 0.1
    update_isolation(s, np.array([ISOLATED, BULK], np.int8))
    assert s.iso_t0[0] == 0.1 and s.iso_age[0] == 0.0 and np.isnan(s.iso_t0[1])
    np.testing.assert_array_equal(s.iso_pos[0], pos[0])
    s.pos[0] = [5.0, 5.0]
    s.t = 0.35
    update_isolation(s, np.array([ISOLATED, BULK], np.int8))
    assert s.iso_age[0] == pytest.approx(0.25) and s.iso_t0[0] == 0.1
    np.testing.assert_array_equal(s.iso_pos[0], pos[0])          # the birth place stays
    s.t = 0.4
    update_isolation(s, np.array([SURFACE, ISOLATED], np.int8))   # 0 rejoins, 1 breaks away
    assert s.iso_age[0] == 0 and np.isnan(s.iso_t0[0]) and np.isnan(s.iso_pos[0]).all()
    assert s.iso_t0[1] == 0.4 and s.iso_age[1] == 0
    np.testing.assert_array_equal(s.label, [SURFACE, ISOLATED])


def test_params_from_config_and_a_cheap_import():
    cfg = SolverConfig(beta=0.95, asym=0.3, iso_neighbours=2)
    p = ClassifyParams.from_config(cfg)
    assert (p.re_n, p.beta, p.asym, p.iso_neighbours, p.weight) == (2.1, 0.95, 0.3, 2, "standard")
    code = "import sys, sim.classify; print('numba' in sys.modules, 'scipy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]


def test_the_shared_classifier_gives_the_labels_the_solver_ended_its_step_with(coarse_dam_break):
    """The end state of the coarse dam break (tests/conftest.py): ``classify_particles`` on its positions
    gives the labels the scheme set at the end of its last step, and the same densities within 1e-12 (the
    scheme's list holds its pairs in another order) for every particle but the dummies (rows it skips)."""
    state, _ = coarse_dam_break
    label, n = classify_particles(state.pos, state.kind, state.d, ClassifyParams.from_config(SolverConfig()))
    rows = state.kind != 2
    assert np.array_equal(label, state.label)
    assert np.abs(n[rows] - state.n[rows]).max() <= 1e-12 * n.max()
    assert np.count_nonzero(label == SURFACE) > 20 and np.count_nonzero(label == BULK) > 100
