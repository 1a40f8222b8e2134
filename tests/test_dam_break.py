"""Dam-break validation measures (``sim.validation``) and the convergence study at its quick size.

Tiers and tolerances
--------------------
* Shift fit, exact: a front that is a reference moved by a known ``T0`` (in
  either direction) gives ``T0`` back within 1e-6, with the error after the
  shift below 1e-9; the sign is fixed (a front that runs ahead gives a
  positive ``T0``; undoing it the other way leaves a large error).
* Front speed of a straight line to 1e-12; the slopes of the three measured
  fronts over T in [1.5, 3] pinned to 1e-3 (a regression of the stored data).
* Front measures on a built state: the cluster front ignores spray.
* Quick study (a/d = 8 and 10, a = 0.146 m, T up to 3): after the best
  shift the cluster front is within 3 % of both Martin-Moyce sets (measured
  0.9-1.8 %) and within 10 % of Koshizuka-Oka's (measured 6.5-6.9 %); the
  shift lies in [0.1, 0.35] (measured 0.13-0.23) and the raw error is over
  three times the error after the shift.
"""

from __future__ import annotations

import csv
import importlib.util
import pathlib

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
import pytest

from sim import validation as V
from sim.cases.base import assemble, lattice

ROOT = pathlib.Path(__file__).resolve().parents[1]
MEASURED = ("martin_moyce_1", "martin_moyce_2", "koshizuka_oka")


def _moved(ref, T0, t_max=3.5):
    """The reference's curve read ``T0`` earlier: Z(T) = Z_ref(T + T0), exact between its points."""
    r = V.get_reference(ref)
    T = np.union1d(np.linspace(0.0, t_max, 71), r.T - T0)
    T = T[(T >= 0.0) & (T <= t_max)]
    return T, np.interp(T + T0, r.T, r.Z)


@pytest.mark.parametrize("ref", list(V.REFERENCES))
@pytest.mark.parametrize("T0", [0.23, -0.17, 0.0, 0.41])
def test_best_shift_recovers_a_known_shift(ref, T0):
    T, Z = _moved(ref, T0)
    s = V.best_shift(T, Z, ref)
    assert s == pytest.approx(T0, abs=1e-6)
    assert V.front_error(T, Z, ref, s) < 1e-9
    if T0 != 0.0:
        assert V.front_error(T, Z, ref) > 0.02


@pytest.mark.parametrize("ref", MEASURED)
def test_shift_sign_a_front_ahead_of_the_experiment_gives_a_positive_shift(ref):
    T, Z = _moved(ref, 0.23)
    r = V.get_reference(ref)
    G = V.comparison_grid(r)
    assert np.all(np.interp(G, T, Z) > np.interp(G, r.T, r.Z))   # runs ahead
    c = V.compare_front(T, Z, ref)
    assert c.shift == pytest.approx(0.23, abs=1e-6)
    assert c.shifted_error < 1e-9 < 0.05 < V.front_error(T, Z, ref, -0.23)
    assert c.raw_error > 0.05


def test_joint_shift_of_two_copies_is_the_single_shift_and_lies_between_two_sets():
    T, Z = _moved("martin_moyce_1", 0.2)
    assert V.best_shift(T, Z, ["martin_moyce_1", "martin_moyce_1"]) == pytest.approx(0.2, abs=1e-6)
    s1, s2 = V.best_shift(T, Z, "martin_moyce_1"), V.best_shift(T, Z, "martin_moyce_2")
    s12 = V.best_shift(T, Z, ["martin_moyce_1", "martin_moyce_2"])
    assert min(s1, s2) < s12 < max(s1, s2)


def test_error_measure_is_zero_on_the_experiment_and_scales():
    for ref in V.REFERENCES:
        r = V.get_reference(ref)
        assert V.front_error(r.T, r.Z, ref) < 1e-14
        assert V.front_error(r.T, 1.1 * r.Z, ref) == pytest.approx(0.1, rel=1e-12)


def test_a_run_too_short_for_the_window_is_refused():
    T, Z = _moved("martin_moyce_table", 0.0, t_max=2.0)
    with pytest.raises(ValueError, match="run longer"):
        V.front_error(T, Z, "martin_moyce_table")


def test_front_speed_of_a_line_and_of_the_measured_fronts():
    T = np.linspace(0, 3.5, 50)
    assert V.front_speed(T, 1.3 * T + 0.2) == pytest.approx(1.3, abs=1e-12)
    speeds = {ref: V.front_speed(V.get_reference(ref).T, V.get_reference(ref).Z) for ref in MEASURED}
    assert speeds == pytest.approx({"martin_moyce_1": 1.3557, "martin_moyce_2": 1.2526,
                                    "koshizuka_oka": 1.0152}, abs=1e-3)


def test_stored_points_are_the_digitised_sets():
    mm1, mm2, ko = (V.get_reference(r).points for r in MEASURED)
    assert mm1.shape == (10, 2) and mm2.shape == (15, 2) and ko.shape == (9, 2)
    assert tuple(mm1[0]) == (0.849, 1.245) and tuple(mm2[-1]) == (9.237, 13.970)
    assert tuple(ko[4]) == (1.537, 1.892)
    for r in V.REFERENCES.values():
        assert np.all(np.diff(r.T) > 0) and np.all(np.diff(r.Z) > 0)
    from sim.errors import UserError
    with pytest.raises(UserError, match="choose one of"):
        V.get_reference("martin_moyce_3")


def test_cluster_front_ignores_spray_and_edge_front_adds_half_a_particle():
    from sim.cases.dam_break import front_position, front_position_cluster
    from sim.state import BULK, ISOLATED

    d = 0.01
    block = lattice(0.0, 0.1, 0.0, 0.05, d)            # x up to 0.095
    pair = np.array([[0.15, 0.005], [0.16, 0.005]])   # one neighbour each: spray
    lone = np.array([[0.3, 0.005]])
    s = assemble(np.vstack([block, pair, lone]), [], d)
    s.label[:] = BULK
    s.label[-1] = ISOLATED
    assert front_position_cluster(s) == pytest.approx(0.095)
    # the edge front counts the pair (not isolated) and adds d/2
    assert front_position(s, 0.1) == pytest.approx(0.165)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 300), st.floats(0.5, 3.0), st.integers(1, 4))
def test_cluster_front_is_that_of_counting_every_particles_neighbours(seed, n, spread, min_neighbours):
    """The front's search from the right gives the particle a k-d tree count over the whole cloud gives."""
    from scipy.spatial import cKDTree

    from sim.cases.dam_break import front_position_cluster

    d = 0.01
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, spread * d * np.sqrt(n), (n, 2))
    s = assemble(pos, [], d)
    r = 2.0 * d * (1.0 - 1e-12)
    counts = cKDTree(s.pos).query_ball_point(s.pos, r, return_length=True) - 1
    ok = counts >= min_neighbours
    want = float(s.pos[ok, 0].max()) if ok.any() else float("nan")
    got = front_position_cluster(s, min_neighbours)
    assert got == want or (np.isnan(got) and np.isnan(want))


def _load_gallery():
    spec = importlib.util.spec_from_file_location("dbc", ROOT / "gallery" / "dam_break_convergence.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_quick_study_front_after_the_shift(tmp_path, capsys):
    dbc = _load_gallery()
    assert dbc.main(["--quick", "--out", str(tmp_path)]) == 0
    print(capsys.readouterr().out)
    with open(tmp_path / "dam_break_convergence_quick.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 * 2 * (3 + 2)
    got = {(r["a_over_d"], r["front"], r["reference"]): r for r in rows}
    for n in ("8", "10"):
        for ref, bound in (("martin_moyce_1", 0.03), ("martin_moyce_2", 0.03), ("koshizuka_oka", 0.10)):
            r = got[(n, "cluster", ref)]
            raw, shift, after = float(r["raw_error"]), float(r["shift_T0"]), float(r["shifted_error"])
            assert after < bound, (n, ref, after)
            assert 0.1 < shift < 0.35, (n, ref, shift)
            if ref != "koshizuka_oka":
                assert raw > 3 * after, (n, ref, raw, after)
    png = tmp_path / "dam_break_convergence_quick.png"
    from PIL import Image
    im = np.asarray(Image.open(png).convert("L"), float)
    assert im.shape[1] > 800 and im.std() > 10   # a drawn figure, not a blank page


def test_splish_benchmark_without_the_peer_says_so_and_runs_nothing(tmp_path, capsys, monkeypatch):
    spec = importlib.util.spec_from_file_location("bench_splish", ROOT / "benchmarks" / "bench_splish.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    monkeypatch.delenv("SPLISH_DIR", raising=False)
    monkeypatch.setattr(mod, "OUT", tmp_path / "out")
    assert mod.main(["--splish", str(tmp_path / "nowhere")]) == 2
    assert mod.main([]) == 2
    text = capsys.readouterr().out.strip().splitlines()
    assert len(text) == 2 and all(t.startswith("SPlisHSPlasH is not installed") for t in text)
    assert not (tmp_path / "out").exists()
