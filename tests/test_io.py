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
