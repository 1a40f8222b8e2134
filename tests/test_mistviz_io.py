"""mistviz.io: this toolkit's snapshots (npz, VTU) and other solvers' files.

Round trips are exact (the same float64 arrays come back); the estimated
particle diameter of a lattice is its spacing to 1e-12 relative (the median
nearest-neighbour distance of a lattice is the spacing itself); labels that
a file lacks are the shared classifier's, compared label for label.
"""

from __future__ import annotations

import numpy as np
import pytest

from mistviz.io import load_particles
from sim.errors import UserError
from sim.io import write_snapshot, write_vtu
from sim.state import ParticleState

D = 0.004


def tank_state():
    """A 12 x 8 block of water on a 2-row wall, with one drop and an isolated particle."""
    i, j = np.meshgrid(np.arange(12), np.arange(8), indexing="ij")
    water = np.column_stack([i.ravel() * D, (j.ravel() + 1) * D])
    wi, wj = np.meshgrid(np.arange(-3, 15), np.arange(2), indexing="ij")
    wall = np.column_stack([wi.ravel() * D, -wj.ravel() * D])
    iso = np.array([[6 * D, 14 * D]])
    pos = np.concatenate([water, wall, iso])
    kind = np.r_[np.zeros(len(water)), np.ones(len(wall)), 0].astype(np.int8)
    rng = np.random.default_rng(1)
    vel = rng.standard_normal(pos.shape) * (kind == 0)[:, None]
    from sim.classify import classify_particles

    label, n = classify_particles(pos, kind, D)
    iso_age = np.where(label == 2, 0.25, 0.0)
    return ParticleState(pos=pos, vel=vel, kind=kind, d=D, label=label, n=n, iso_age=iso_age,
                         id=np.arange(len(pos)) + 7, t=1.5, step=30)


def test_classify_is_the_shared_classifier():
    import mistviz.classify
    import sim.classify

    assert mistviz.classify.classify is sim.classify.classify_particles


def test_npz_and_own_vtu_round_trip(tmp_path):
    st = tank_state()
    assert (st.label == 2).sum() == 1 and (st.label == 1).sum() > 10
    write_snapshot(tmp_path / "f.npz", st)
    write_vtu(tmp_path / "f.vtu", st)
    a = load_particles(tmp_path / "f.npz")
    b = load_particles(tmp_path / "f.vtu")
    for data in (a, b):
        assert np.array_equal(data["pos"], st.pos) and np.array_equal(data["vel"], st.vel)
        assert np.array_equal(data["kind"], st.kind) and np.array_equal(data["label"], st.label)
        assert np.array_equal(data["id"], st.id) and np.array_equal(data["iso_age"], st.iso_age)
        assert not data["labels_computed"]
    assert a["t"] == pytest.approx(1.5)                         # (the VTU carries no time)
    assert a["d"] == D
    assert b["d"] == pytest.approx(D, rel=1e-12)                # VTU has no d: estimated
    assert load_particles(tmp_path / "f.vtu", d=0.005)["d"] == 0.005


def test_other_solver_csv_gets_labels_from_the_shared_classifier(tmp_path):
    st = tank_state()
    z = np.zeros(st.N)
    fluid = (st.kind == 0).astype(int)
    table = np.column_stack([st.pos, z, st.vel, fluid])
    p = tmp_path / "other.csv"
    np.savetxt(p, table, delimiter=",", header="X,Y,Z,vx,vy,fluid", comments="")
    data = load_particles(p)
    assert data["labels_computed"]
    assert np.allclose(data["pos"], st.pos, rtol=0, atol=1e-15)
    assert np.allclose(data["vel"], st.vel, rtol=0, atol=1e-15)
    assert np.array_equal(data["kind"], np.where(fluid == 1, 0, 1))
    assert data["d"] == pytest.approx(D, rel=1e-12)
    assert np.array_equal(data["label"], st.label)                   # the same classifier, same labels
    assert np.array_equal(data["id"], np.arange(st.N)) and np.all(data["iso_age"] == 0)
    # whitespace-separated, ParaView names, wall flag, no velocity
    q = tmp_path / "pv.txt"
    np.savetxt(q, np.column_stack([st.pos, 1 - fluid]), header="Points:0 Points:1 is_wall", comments="")
    e = load_particles(q)
    assert np.array_equal(e["kind"], data["kind"]) and np.all(e["vel"] == 0)
    assert np.array_equal(e["label"], st.label)


def test_other_solver_vtu_with_points_and_velocity_only(tmp_path):
    import meshio

    st = tank_state()
    pts = np.column_stack([st.pos, np.zeros(st.N)])
    vel = np.column_stack([st.vel, np.zeros(st.N)])
    p = tmp_path / "other.vtu"
    meshio.write(str(p), meshio.Mesh(pts, [("vertex", np.arange(st.N).reshape(-1, 1))],
                                     point_data={"Velocity": vel}))
    data = load_particles(p, d=D)
    assert np.array_equal(data["vel"], st.vel) and np.all(data["kind"] == 0)
    from sim.classify import classify_particles

    assert np.array_equal(data["label"], classify_particles(st.pos, np.zeros(st.N), D)[0])


def test_bad_files_raise_one_sentence_user_errors(tmp_path):
    cases = {}
    cases["missing"] = tmp_path / "nope.npz"
    (tmp_path / "a.xyz").write_text("1 2 3\n")
    cases["extension"] = tmp_path / "a.xyz"
    (tmp_path / "b.csv").write_text("x,y\n1,2\nfoo,bar\n")
    cases["garbage"] = tmp_path / "b.csv"
    (tmp_path / "c.csv").write_text("a,b\n1,2\n3,4\n")
    cases["no x, y"] = tmp_path / "c.csv"
    (tmp_path / "d.npz").write_bytes(b"not a zip file")
    cases["npz"] = tmp_path / "d.npz"
    (tmp_path / "e.vtu").write_text("<VTKFile>broken")
    cases["vtu"] = tmp_path / "e.vtu"
    (tmp_path / "f.csv").write_text("x,y,kind\n0,0,0\n1,0,7\n")
    cases["kind code"] = tmp_path / "f.csv"
    (tmp_path / "g.csv").write_text("x,y\n0,0\n")
    cases["one particle, no d"] = tmp_path / "g.csv"
    for why, path in cases.items():
        with pytest.raises(UserError) as err:
            load_particles(path)
        msg = str(err.value)
        assert msg.endswith(".") and "\n" not in msg and str(path.name) in msg or why == "one particle, no d", why


def test_mistviz_reads_run_folders_only_through_sim_io():
    """No module of mistviz opens a run folder's files itself: every np.load, json.loads,
    tomllib and meshio.read in mistviz is one of the few that read the pictures' own files
    (a camera file, a movie's manifest, another solver's CSV, the mist file when sim.mist is
    absent), and none names a run-folder file; sim.io is where those are read."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "mistviz"
    readers = re.compile(r"np\.load\(|np\.loadtxt\(|json\.loads?\(|tomllib\.loads?\(|loads_toml\(|loads_json\(|"
                         r"meshio\.read\(")
    names = re.compile(r"[\"'](run\.toml|log\.jsonl|breakup\.json|walls\.json|checkpoint\.npz)[\"']")
    allowed = {("camera.py", "loads_toml("),                # --camera CAMERA.toml
               ("animate.py", "json.loads("),               # the movie's frames manifest
               ("io.py", "np.loadtxt("),                    # another solver's CSV table
               ("geometry/mist.py", "np.load(")}            # a mist file without sim.mist
    found, named = set(), []
    for f in sorted(root.rglob("*.py")):
        rel = f.relative_to(root).as_posix()
        text = f.read_text()
        found |= {(rel, m.group(0)) for m in readers.finditer(text)}
        named += [(rel, m.group(1)) for m in names.finditer(text)]   # a path built by hand
    assert found <= allowed, sorted(found - allowed)
    assert found >= {("camera.py", "loads_toml(")}         # the search does see a reader
    assert named == [], named
    assert names.search('run_dir / "breakup.json"')          # ... would be seen
