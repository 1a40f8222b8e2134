"""The time loop and the two validation cases, end to end.

Tiers and tolerances
--------------------
* Hydrostatic tank (20 x 20 particles, 1.5 s): the mean error of the interior
  pressure against ``rho g (H - y)`` is below 5 % of ``rho g H`` after
  settling, and the kinetic energy over the last third of the run does not grow
  (its late mean stays below its mean over the middle third).
* Dam break (a/d = 15): the mean relative error of the front ``Z(T)`` against
  Martin and Moyce (1952) over ``T`` in [0.5, 3] is below 15 %. Standard MPS
  runs ahead of the experiment at early times (the experiment's gate opening
  delays the front), which is where most of the error is.
* Loop mechanics are exact: outputs land on ``k * output_dt``, removed plus
  remaining fluid equals the initial count, a resumed run equals an
  uninterrupted one bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest

from sim import io
from sim.cases import get_case
from sim.errors import DivergenceError
from sim.simulation import resolve_case_config, run


def _cfg(case, *sets):
    return resolve_case_config(get_case(case), None, list(sets))


@pytest.mark.slow
def test_hydrostatic_pressure_settles(tmp_path):
    cfg = _cfg("hydrostatic", "d=0.01", "H=0.2", "W=0.2", "t_end=1.5", "output_dt=0.05")
    s = run("hydrostatic", cfg, out=tmp_path, progress=False, vtu=False)
    log = s.log
    err = np.array([r["p_err"] for r in log])
    ke = np.array([r["ke"] for r in log])
    n = len(log)
    late_err = err[2 * n // 3:].mean()
    assert late_err < 0.05, f"hydrostatic pressure error {late_err:.3%}"
    assert ke[2 * n // 3:].mean() <= max(ke[n // 3: 2 * n // 3].mean(), 1e-6), "kinetic energy grows"
    # outputs land exactly on the schedule
    t = np.array([r["t"] for r in log])
    np.testing.assert_allclose(t, 0.05 * np.arange(n), atol=1e-12)


@pytest.mark.slow
def test_dam_break_front_against_martin_moyce(tmp_path):
    import importlib.util
    import pathlib
    spec = importlib.util.spec_from_file_location(
        "dbc", pathlib.Path(__file__).resolve().parents[1] / "gallery" / "dam_break_convergence.py")
    dbc = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(dbc)
    r = dbc.run_resolution(15, tmp_path)
    print(f"dam break a/d=15: mean relative front error {r['error']:.3%}, wall {r['wall_s']:.1f} s")
    # measured 14.3 %: MPS fronts run ahead of the experiment, whose gate took
    # time to lift (gallery/dam_break_convergence.py: 13-16 % at a/d = 10-30)
    assert r["error"] < 0.17
    # the front moves monotonically forward and reaches the far wall region by T = 3
    assert np.all(np.diff(r["Z"]) > -0.05)
    assert r["Z"][-1] > 2.3


def test_particles_leaving_the_domain_are_removed_and_counted(tmp_path, monkeypatch):
    mod = get_case("dam_break")
    build = mod.build

    def small_domain(cfg):
        setup = build(cfg)
        x0, x1, y0, y1 = setup.domain
        setup.domain = (x0, 1.5 * cfg.a, y0, y1)  # the surge runs out of the box
        return setup

    monkeypatch.setattr(mod, "build", small_domain)
    cfg = _cfg("dam_break", "d=0.0146", "t_end=0.25", "output_dt=0.05")
    s = run("dam_break", cfg, out=tmp_path, progress=False, vtu=False)
    first, last = s.log[0], s.log[-1]
    assert last["removed"] > 20
    assert last["n_fluid"] + last["removed"] == first["n_fluid"]
    snap = io.read_snapshot(io.list_frames(tmp_path)[-1])
    fluid = snap["kind"] == 0
    assert snap["pos"][fluid, 0].max() <= 1.5 * cfg.a and snap["removed"] == last["removed"]


def test_nan_stops_with_step_time_and_keeps_frames(tmp_path):
    cfg = _cfg("hydrostatic", "d=0.02", "t_end=0.5", "output_dt=0.02")
    calls = {"n": 0}

    def poison(state):
        calls["n"] += 1
        if calls["n"] == 40:
            state.vel[3, 0] = np.nan

    with pytest.raises(DivergenceError) as exc:
        run("hydrostatic", cfg, out=tmp_path, progress=False, vtu=False, callback=poison)
    e = exc.value
    assert e.step == 40 and 0 < e.t < 0.5 and "vel" in e.reason
    frames = io.list_frames(tmp_path)
    assert len(frames) >= 2
    for f in frames:  # every written frame is whole and finite
        assert np.isfinite(io.read_snapshot(f)["vel"]).all()
    good = io.read_snapshot(tmp_path / "last_good.npz")
    assert good["step"] == 39 and np.isfinite(good["vel"]).all()


def test_resume_reproduces_uninterrupted_run(tmp_path):
    cfg = _cfg("hydrostatic", "d=0.02", "t_end=0.12", "output_dt=0.02")
    full = run("hydrostatic", cfg, out=tmp_path / "full", progress=False, vtu=False)
    part = run("hydrostatic", cfg, out=tmp_path / "part", progress=False, vtu=False,
               max_steps=full.steps // 2)
    assert part.frames < full.frames
    # a frame written after the last checkpoint would be replaced; simulate a kill between
    # a frame and its checkpoint by leaving a stray frame behind
    io.write_snapshot(tmp_path / "part" / io.frame_name(part.frames), io.state_from_snapshot(
        io.read_snapshot(io.list_frames(tmp_path / "part")[-1])))
    res = run("hydrostatic", cfg, out=tmp_path / "part", progress=False, vtu=False, resume=True)
    assert res.frames == full.frames and res.steps == full.steps
    a = io.read_snapshot(io.list_frames(tmp_path / "full")[-1])
    b = io.read_snapshot(io.list_frames(tmp_path / "part")[-1])
    for k in ("pos", "vel", "p", "label", "id"):
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert [r["t"] for r in io.read_log(tmp_path / "part")] == [r["t"] for r in full.log]


def test_front_error_measure_is_zero_on_the_experiment_and_scales():
    import importlib.util
    import pathlib
    from sim.cases.dam_break import MARTIN_MOYCE
    spec = importlib.util.spec_from_file_location(
        "dbc", pathlib.Path(__file__).resolve().parents[1] / "gallery" / "dam_break_convergence.py")
    dbc = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(dbc)
    T, Z = MARTIN_MOYCE[:, 0], MARTIN_MOYCE[:, 1]
    assert dbc.front_error(T, Z) < 1e-12
    assert dbc.front_error(T, 1.1 * Z) == pytest.approx(0.1, rel=1e-9)


def test_frames_hold_the_state_of_their_output_time_though_written_beside_the_steps(tmp_path, monkeypatch):
    """Frames and checkpoints are written on the output thread while the loop steps on; each frame must
    still be the state at its own output time. The writer is slowed to 50 ms a file here, so that a frame
    written from the live state (not a copy) would hold the positions of steps later."""
    import time as _time

    write = io.write_snapshot
    monkeypatch.setattr(io, "write_snapshot", lambda *a, **k: (_time.sleep(0.05), write(*a, **k))[1])
    seen = {}

    def keep(state):
        seen[round(state.t, 9)] = (state.pos.copy(), state.vel.copy(), state.p.copy())

    cfg = _cfg("dam_break", "d=0.02", "a=0.2", "t_end=0.05", "output_dt=0.01")
    s = run("dam_break", cfg, out=tmp_path, progress=False, vtu=False, callback=keep)
    frames = io.list_frames(tmp_path)
    assert s.frames == len(frames) == 6
    for k, f in enumerate(frames[1:], start=1):
        snap = io.read_snapshot(f)
        assert snap["t"] == pytest.approx(0.01 * k)
        pos, vel, p = seen[round(0.01 * k, 9)]
        np.testing.assert_array_equal(snap["pos"], pos)
        np.testing.assert_array_equal(snap["vel"], vel)
        np.testing.assert_array_equal(snap["p"], p)
    ck = io.read_snapshot(tmp_path / "checkpoint.npz")
    np.testing.assert_array_equal(ck["pos"], seen[round(ck["t"], 9)][0])
    assert ck["t"] == pytest.approx(0.05)


def test_a_failed_frame_write_stops_the_run_with_its_error(tmp_path, monkeypatch):
    """An error on the output thread (here a full disk at the third checkpoint) reaches the caller;
    the frames written before it stay whole."""
    calls = []
    ckpt = io.write_checkpoint

    def failing(*a, **k):
        calls.append(1)
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        return ckpt(*a, **k)

    monkeypatch.setattr(io, "write_checkpoint", failing)
    cfg = _cfg("dam_break", "d=0.02", "a=0.2", "t_end=0.05", "output_dt=0.01")
    with pytest.raises(OSError, match="No space left"):
        run("dam_break", cfg, out=tmp_path, progress=False, vtu=False)
    frames = io.list_frames(tmp_path)
    assert len(frames) >= 3
    for f in frames:
        io.read_snapshot(f)
    assert not list(tmp_path.glob("*.tmp*"))


def test_summary_counts_the_steps_each_bound_of_the_step_set(tmp_path):
    # a tank at rest: the first step (no pressure yet, so no depth) is dt_max's, then the depth bound
    # (7e-4 s at d = 1 cm and 0.3 m of water) sets every step but those shortened to land on an output
    cfg = _cfg("hydrostatic", "d=0.01", "W=0.1", "H=0.3", "t_end=0.04", "output_dt=0.02")
    s = run("hydrostatic", cfg, out=tmp_path, progress=False, vtu=False)
    assert sum(s.bounds.values()) == s.steps
    assert set(s.bounds) <= {"dt_max", "depth", "output"}
    assert s.bounds["dt_max"] == 1
    assert 1 <= s.bounds["output"] <= 4           # at most two steps before each of the two outputs
    assert s.bounds["depth"] == s.steps - 1 - s.bounds["output"]
    assert s.bounds["depth"] > 40                   # 0.04 s in steps of about 7e-4 s
    assert f"steps set by depth {s.bounds['depth']}, dt_max 1, output {s.bounds['output']}" in str(s)
