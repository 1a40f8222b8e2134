"""Snapshot format: write/read round trip, atomic writes, run folder files.

Tolerance: exact equality (the format stores float64 and int arrays as is).
"""

import json

import numpy as np
import pytest

from sim import io
from sim.errors import UserError
from sim.state import DUMMY, FLUID, ISOLATED, SURFACE, WALL, ParticleState


def _state(N=50, seed=1):
    rng = np.random.default_rng(seed)
    kind = rng.choice([FLUID, WALL, DUMMY], N).astype(np.int8)
    s = ParticleState(pos=rng.random((N, 2)), vel=rng.normal(size=(N, 2)), kind=kind, d=0.01,
                      t=0.125, step=17, removed=3)
    s.p[:] = rng.random(N) * 1e3
    s.n[:] = rng.random(N) * 6
    s.label[kind == FLUID] = rng.choice([0, SURFACE, ISOLATED], np.count_nonzero(kind == FLUID))
    iso = s.label == ISOLATED
    s.iso_age[iso] = 0.01
    s.iso_t0[iso] = 0.115
    s.iso_pos[iso] = s.pos[iso]
    s.id[:] = rng.permutation(N) + 1000
    return s


def test_round_trip_is_exact(tmp_path):
    s = _state()
    io.write_snapshot(tmp_path / "frame_00000.npz", s)
    data = io.read_snapshot(tmp_path / "frame_00000.npz")
    assert data["format_version"] == io.FORMAT_VERSION
    assert data["t"] == 0.125 and data["step"] == 17 and data["d"] == 0.01 and data["removed"] == 3
    back = io.state_from_snapshot(data)
    for name in ("pos", "vel", "p", "n", "kind", "label", "id", "iso_age", "iso_t0", "iso_pos"):
        a, b = getattr(s, name), getattr(back, name)
        assert a.dtype == b.dtype, name
        np.testing.assert_array_equal(a, b, err_msg=name)
    assert data["kind"].dtype == np.int8 and data["id"].dtype == np.int64


def test_a_copy_into_an_earlier_one_reuses_its_arrays_and_owns_its_values():
    from sim.state import PER_PARTICLE

    s = _state()
    first = s.copy()
    s.pos += 1.0
    s.t, s.step = 0.25, 18
    again = s.copy(into=first)
    assert again is first
    for name in PER_PARTICLE:
        np.testing.assert_array_equal(getattr(again, name), getattr(s, name), err_msg=name)
        assert not np.shares_memory(getattr(again, name), getattr(s, name)), name
    assert (again.t, again.step, again.removed) == (0.25, 18, 3)
    s.vel[:] = 0.0                   # the source changes after the copy: the copy keeps its values
    assert np.abs(again.vel).max() > 0
    fewer = s.subset(np.arange(s.N) < 10)
    other = fewer.copy(into=first)   # a different count: new arrays, the earlier copy untouched
    assert other is not first and other.N == 10 and first.N == s.N


def test_failed_write_leaves_no_file(tmp_path):
    target = tmp_path / "x.npz"
    with pytest.raises(RuntimeError):
        with io.atomic_path(target) as tmp:
            tmp.write_bytes(b"partial")
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_run_writer_files(tmp_path):
    s = _state()
    w = io.RunWriter(tmp_path, {"case": "x", "d": 0.01})
    for k in range(3):
        s.t = 0.1 * k
        s.step = 10 * k
        w.write(s, {"ppe_iters": 5 + k})
    frames = io.list_frames(tmp_path)
    assert [f.name for f in frames] == ["frame_00000.npz", "frame_00001.npz", "frame_00002.npz"]
    log = io.read_log(tmp_path)
    assert [r["step"] for r in log] == [0, 10, 20] and log[2]["ppe_iters"] == 7
    pvd = (tmp_path / "series.pvd").read_text()
    assert pvd.count("<DataSet") == 3 and 'timestep="0.2' in pvd
    import pyvista as pv
    m = pv.read(tmp_path / "frame_00002.vtu")
    assert m.n_points == s.N
    np.testing.assert_allclose(m.points[:, :2], s.pos)
    np.testing.assert_array_equal(m.point_data["kind"], s.kind)
    assert m.field_data["TimeValue"][0] == pytest.approx(0.2)
    import tomllib
    assert tomllib.loads((tmp_path / "run.toml").read_text())["d"] == 0.01


def test_reader_rejects_bad_files(tmp_path):
    with pytest.raises(UserError, match="does not exist"):
        io.read_snapshot(tmp_path / "none.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(UserError, match="not a readable snapshot"):
        io.read_snapshot(tmp_path / "junk.npz")
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(UserError, match="not a snapshot"):
        io.read_snapshot(tmp_path / "other.npz")


def test_every_run_folder_file_reads_back_what_was_written(tmp_path):
    """run.toml, log.jsonl, breakup.json, the VTU and the frame times: each reader of
    sim.io gives back what its writer wrote (exact: the numbers are stored as written)."""
    s = _state()
    params = {"case": "falling_water", "d": 0.01, "t_end": 0.2, "info_apex_x": 0.0, "info_apex_y": 0.6}
    w = io.RunWriter(tmp_path, params)
    for k in range(3):
        s.t = 0.1 * k
        w.write(s)
    toml = io.read_run_toml(tmp_path)
    assert {k: toml[k] for k in params} == params
    assert io.read_run_toml(tmp_path / "run.toml") == toml
    assert io.frame_times(io.list_frames(tmp_path)) == [0.0, 0.1, 0.2]
    assert io.frame_times(io.list_frames(tmp_path), check=False) == [0.0, 0.1, 0.2]
    vtu = io.read_vtu(tmp_path / "frame_00002.vtu")
    np.testing.assert_array_equal(vtu["pos"], s.pos)
    np.testing.assert_array_equal(vtu["vel"], s.vel)
    np.testing.assert_array_equal(vtu["kind"], s.kind)
    np.testing.assert_array_equal(vtu["id"], s.id)
    assert vtu["t"] == 0.2
    result = {"x": np.float64(0.31), "y": 0.12, "U_s": 2.5, "theta": 71.0, "x_fws": np.float64(0.42),
              "t_window": [1.5, 3.0], "n_events": np.int64(4), "n_births": 8, "method": "events",
              "n_splash": 0, "n_splash_events": 0, "pool_level": None, "model": "particles", "w_events": None,
              "resolved": {"x": 0.3, "x_fws": np.float64(0.4)}, "extra": "not written"}
    path = io.write_breakup_json(tmp_path, result)
    assert path == tmp_path / io.BREAKUP_FILE
    back = io.read_breakup_json(tmp_path)
    assert list(back) == list(io.BREAKUP_KEYS)
    assert back == {k: (v.item() if isinstance(v, np.generic) else v) for k, v in result.items()
                    if k in io.BREAKUP_KEYS and k != "resolved"} | {"resolved": {"x": 0.3, "x_fws": 0.4}}
    assert io.read_breakup_json(path) == back
    assert io.run_finished(tmp_path) is False                  # no checkpoint


def test_readers_of_run_toml_and_breakup_json_refuse_bad_files(tmp_path):
    assert io.read_run_toml(tmp_path, missing_ok=True) == {}
    with pytest.raises(UserError, match="does not exist"):
        io.read_run_toml(tmp_path)
    (tmp_path / "run.toml").write_text("d = = 1\n")
    with pytest.raises(UserError, match="not a readable TOML"):
        io.read_run_toml(tmp_path)
    with pytest.raises(UserError, match="does not exist"):
        io.read_breakup_json(tmp_path)
    ok = {"x": 0.3, "y": 0.1, "U_s": 1.7, "theta": 70.0, "x_fws": 0.12}
    for data, word in (("{", "not valid JSON"), ("[1, 2]", "not a JSON object"),
                       ({k: v for k, v in ok.items() if k != "x_fws"}, "lacks x_fws"),
                       ({**ok, "U_s": "fast"}, "U_s = 'fast'"), ({**ok, "theta": True}, "theta = True"),
                       ({**ok, "y": float("nan")}, "y = nan")):
        (tmp_path / "breakup.json").write_text(data if isinstance(data, str) else json.dumps(data))
        with pytest.raises(UserError, match=word):
            io.read_breakup_json(tmp_path)
    # only the numbers asked for are needed; a bad t_window is left out
    (tmp_path / "breakup.json").write_text(json.dumps({"U_s": 1, "theta": 60, "x_fws": 0.1, "t_window": [1]}))
    got = io.read_breakup_json(tmp_path, numbers=("U_s", "theta", "x_fws"))
    assert got == {"U_s": 1.0, "theta": 60.0, "x_fws": 0.1}


def test_run_folder_reads_frames_by_number_and_its_files(tmp_path):
    """RunFolder: the frames in order, one by number, "last" or from the end, each refusal one
    sentence, and the files beside them through their readers (None where missing)."""
    with pytest.raises(UserError, match="does not exist; check the path"):
        io.RunFolder(tmp_path / "nothing")
    with pytest.raises(UserError, match="does not exist; run it first"):
        io.RunFolder(tmp_path / "nothing", missing="run it first")
    run = io.RunFolder(tmp_path)
    with pytest.raises(UserError, match="holds no frames"):
        run.index("last")
    s = _state()
    w = io.RunWriter(tmp_path, {"case": "x", "d": 0.01, "t_end": 0.2})
    for k in range(3):
        s.t = 0.1 * k
        w.write(s, {})
    run = io.RunFolder(tmp_path)
    assert len(run) == 3 and run.frame("last").name == "frame_00002.npz"
    assert [run.index(f) for f in ("last", 0, -1, -3, "1")] == [2, 0, 2, 0, 1]
    assert run.indices() == [0, 1, 2] and run.indices([-1, 0]) == [2, 0]
    for bad, msg in ((3, "Frame 3 is out of range: the run has frames 0 to 2"), (-4, "Frame -4 is out"),
                     ("first", "is not 'last' or a frame number")):
        with pytest.raises(UserError, match=msg):
            run.index(bad)
    with pytest.raises(UserError, match="Frame -1 is out of range"):
        run.indices([-1], negative=False)
    assert run.read(1)["t"] == pytest.approx(0.1)
    assert run.times() == pytest.approx([0.0, 0.1, 0.2])
    assert run.params()["d"] == 0.01 and len(run.log()) == 3
    assert run.walls() is None and run.nappe() is None and run.breakup() is None
    assert run.file(io.WALLS_FILE) is None and run.file(io.RUN_TOML) == tmp_path / io.RUN_TOML
    assert not run.finished()       # no checkpoint written
