"""Resume and configuration guards: a refused command changes nothing in a run folder.

Each case below was a defect: a refused ``--resume`` that had already deleted
frames and rewritten run.toml, checkpoints of another run or with damaged
contents taken as they were, TOML tables dropped without a word, leftovers of
killed writes, a folder that could be neither resumed nor restarted, and
Ctrl-C inside a kernel ending in a wall of tracebacks.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sim import io
from sim.cli import main

RUN_ARGS = ["--set", "d=0.02", "--set", "t_end=0.05", "--set", "output_dt=0.01", "--quiet"]


def _folder_bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _err(capsys) -> str:
    return capsys.readouterr().err.strip()


def _one_sentence(err: str) -> bool:
    return err.count("\n") == 0 and "Traceback" not in err and err.startswith("error: ")


@pytest.fixture(scope="module")
def dam_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("db") / "run"
    assert main(["run", "dam_break", "--out", str(out), *RUN_ARGS]) == 0
    return out


@pytest.fixture
def run_copy(dam_run, tmp_path) -> Path:
    dst = tmp_path / "run"
    shutil.copytree(dam_run, dst)
    return dst


@pytest.mark.parametrize("sets, word", [
    (["--set", "d=0.025"], "'d' was 0.02"),
    (["--set", "a=0.1", "--set", "g=20"], "'g' was 9.81"),
    (["--set", "output_dt=0.02"], "'output_dt' was 0.01"),
])
def test_refused_resume_changes_nothing(run_copy, capsys, sets, word):
    before = _folder_bytes(run_copy)
    rc = main(["run", "dam_break", "--out", str(run_copy), "--resume", *sets, "--quiet"])
    err = _err(capsys)
    assert rc == 2 and word in err and _one_sentence(err), err
    assert _folder_bytes(run_copy) == before


def test_resume_may_extend_t_end(run_copy, capsys):
    rc = main(["run", "dam_break", "--out", str(run_copy), "--resume", "--set", "t_end=0.07", "--quiet"])
    assert rc == 0, _err(capsys)
    assert len(io.list_frames(run_copy)) == 8      # frames at 0, 0.01, ..., 0.07


def test_checkpoint_of_another_case_is_refused(run_copy, tmp_path, capsys):
    other = tmp_path / "hydro"
    assert main(["run", "hydrostatic", "--out", str(other), *RUN_ARGS]) == 0
    shutil.copy(other / "checkpoint.npz", run_copy / "checkpoint.npz")
    before = _folder_bytes(run_copy)
    rc = main(["run", "dam_break", "--out", str(run_copy), "--resume", "--quiet"])
    err = _err(capsys)
    assert rc == 2 and "case 'hydrostatic', not 'dam_break'" in err and _one_sentence(err)
    assert _folder_bytes(run_copy) == before


def test_checkpoint_of_other_parameters_is_refused(run_copy, tmp_path, capsys):
    other = tmp_path / "other"
    assert main(["run", "dam_break", "--out", str(other), *RUN_ARGS, "--set", "nu=2e-6"]) == 0
    shutil.copy(other / "checkpoint.npz", run_copy / "checkpoint.npz")
    before = _folder_bytes(run_copy)
    rc = main(["run", "dam_break", "--out", str(run_copy), "--resume", "--quiet"])
    err = _err(capsys)
    assert rc == 2 and "other parameters" in err and _one_sentence(err)
    assert _folder_bytes(run_copy) == before


def _damage(ck: Path, **change) -> None:
    with np.load(ck) as z:
        data = {k: z[k] for k in z.files}
    for k, v in change.items():
        if v is None:
            data.pop(k)
        else:
            data[k] = v
    with open(ck, "wb") as fh:
        np.savez_compressed(fh, **data)


@pytest.mark.parametrize("change, word", [
    ({"next_frame": None}, "has no 'next_frame'"),
    ({"next_frame": np.int64(100)}, "continues at frame 100"),
    ({"next_frame": np.int64(-3)}, "continues at frame -3"),
    ({"next_frame": np.int64(0)}, "continues at frame 0"),
    ({"next_frame": np.int64(3)}, "do not belong together"),
    ({"vel": np.zeros((5, 2))}, "'vel' is a float64 array of shape (5, 2), not ("),
    ({"d": np.str_("big")}, "bad 'd'"),
    ({"t": np.float64(np.inf)}, "bad 't'"),
    ({"checkpoint_version": np.int64(7)}, "version 7"),
])
def test_damaged_checkpoint_is_refused_and_changes_nothing(run_copy, capsys, change, word):
    _damage(run_copy / "checkpoint.npz", **change)
    before = _folder_bytes(run_copy)
    rc = main(["run", "dam_break", "--out", str(run_copy), "--resume", "--quiet"])
    err = _err(capsys)
    assert rc == 2 and word in err and _one_sentence(err), err
    assert _folder_bytes(run_copy) == before


def test_toml_tables_and_lists_are_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cfg = tmp_path / "c.toml"
    cfg.write_text("d = 0.02\n[t_end]\nv = 0.05\n")
    rc = main(["run", "hydrostatic", "--out", "X", "--config", str(cfg), "--quiet"])
    err = _err(capsys)
    assert rc == 2 and "has a table [t_end]" in err and _one_sentence(err)
    cfg.write_text("d = [0.02, 0.03]\n")
    rc = main(["run", "hydrostatic", "--out", "X", "--config", str(cfg), "--quiet"])
    err = _err(capsys)
    assert rc == 2 and "gives 'd' a list" in err and _one_sentence(err)
    cfg.write_bytes(b"d = 0.02\n# \xff\xfe\n")
    rc = main(["run", "hydrostatic", "--out", "X", "--config", str(cfg), "--quiet"])
    err = _err(capsys)
    assert rc == 2 and "not UTF-8" in err and _one_sentence(err)
    assert not (tmp_path / "X").exists()


def test_run_toml_repeats_the_run(dam_run, tmp_path, capsys):
    """``--config RUN/run.toml`` gives the same run, file for file."""
    again = tmp_path / "again"
    rc = main(["run", "dam_break", "--out", str(again), "--config", str(dam_run / "run.toml"), "--quiet"])
    assert rc == 0, _err(capsys)
    a, b = _folder_bytes(dam_run), _folder_bytes(again)
    assert sorted(a) == sorted(b)
    for name in a:
        if name != "log.jsonl":                       # its wall_s column is the clock's
            assert a[name] == b[name], name
    rc = main(["run", "hydrostatic", "--out", str(tmp_path / "h"), "--config", str(dam_run / "run.toml"),
               "--quiet"])
    err = _err(capsys)
    assert rc == 2 and "another case" in err and _one_sentence(err)


def test_resume_cleans_leftovers_and_out_must_be_named(run_copy, capsys, tmp_path, monkeypatch):
    stray = [run_copy / ".frame_00003.abcd.tmp.vtu", run_copy / ".checkpoint.x1y2.tmp.npz"]
    for s in stray:
        s.write_bytes(b"half")
    rc = main(["run", "dam_break", "--out", str(run_copy), "--resume", "--set", "t_end=0.06", "--quiet"])
    assert rc == 0, _err(capsys)
    assert not any(s.exists() for s in stray)
    monkeypatch.chdir(tmp_path)
    rc = main(["run", "dam_break", "--out", "", "--quiet"])
    err = _err(capsys)
    assert rc == 2 and "--out is empty" in err and _one_sentence(err)


def test_folder_without_checkpoint_resumes_from_the_start(dam_run, run_copy, capsys):
    (run_copy / "checkpoint.npz").unlink()
    for f in io.list_frames(run_copy)[2:]:
        f.unlink()
    rc = main(["run", "dam_break", "--out", str(run_copy), "--resume", "--quiet"])
    assert rc == 0, _err(capsys)
    fa, fb = io.list_frames(dam_run), io.list_frames(run_copy)
    assert len(fa) == len(fb) == 6
    np.testing.assert_array_equal(io.read_snapshot(fa[-1])["pos"], io.read_snapshot(fb[-1])["pos"])
    assert len(io.read_log(run_copy)) == 6


def test_frames_past_99999_are_listed_in_order(tmp_path):
    for i in (99998, 99999, 100000, 100001):
        (tmp_path / io.frame_name(i)).write_bytes(b"")
    (tmp_path / "frame_1.npz").write_bytes(b"")          # not a frame name
    names = [p.name for p in io.list_frames(tmp_path)]
    assert names == ["frame_99998.npz", "frame_99999.npz", "frame_100000.npz", "frame_100001.npz"]


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130),
                                       pytest.param(signal.SIGTERM, 143, marks=pytest.mark.slow)])
def test_signal_stops_at_a_step_with_one_line_and_resumes(tmp_path, sig, code):
    args = ["--set", "d=0.02", "--set", "t_end=0.4", "--set", "output_dt=0.02", "--quiet"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "sim", "run", "hydrostatic", "--out", str(out), *args],
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and len(io.list_frames(out)) < 4:
        time.sleep(0.02)
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == code, err
    lines = [x for x in err.strip().splitlines() if x.strip()]
    assert len(lines) == 1 and "Traceback" not in err and "--resume" in lines[0], err
    r = subprocess.run([sys.executable, "-m", "sim", "run", "hydrostatic", "--out", str(out), "--resume",
                        *args], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert len(io.list_frames(out)) == 21 and len(io.read_log(out)) == 21


@pytest.mark.parametrize("case, sets, word", [
    ("falling_water", ["d=1e-6"], "more than max_particles = 2e+06"),
    ("falling_water", ["d=1e-4"], "more than max_particles = 2e+06"),
    ("dam_break", ["d=1e-5"], "more than max_particles = 2e+06"),
    ("hydrostatic", ["d=1e-5"], "more than max_particles = 2e+06"),
    ("dam_break", ["output_dt=1e-9"], "more than max_frames = 100000"),
    ("dam_break", ["dt_max=1e-12"], "more than max_steps = 100000000"),
    ("dam_break", ["g=1e300"], "'g' must be <= 1000"),
    ("dam_break", ["d=0.02", "max_particles=100"], "more than max_particles = 100"),
])
def test_size_guards_refuse_before_anything_is_built(tmp_path, capsys, case, sets, word):
    out = tmp_path / "run"
    t0 = time.perf_counter()
    rc = main(["run", case, "--out", str(out), *[a for s in sets for a in ("--set", s)], "--quiet"])
    err = _err(capsys)
    assert rc == 2 and word in err and _one_sentence(err), err
    assert time.perf_counter() - t0 < 20          # refused, not attempted (d = 1e-4 once took 275 s)
    assert not out.exists()


def test_a_raised_limit_lets_the_run_through(tmp_path, capsys):
    rc = main(["run", "dam_break", "--out", str(tmp_path / "r"), "--set", "d=0.02", "--set", "t_end=0.01",
               "--set", "max_particles=1000", "--quiet"])
    assert rc == 0, _err(capsys)


def test_full_disk_is_one_sentence_and_resumes(tmp_path, capsys, monkeypatch):
    """A disk that fills while frame 3's VTU is written: one sentence, no VTU or pvd
    entry without its frame once resumed, and the resumed run equals a straight one."""
    import errno

    real = io.write_vtu
    calls = {"n": 0}

    def full(path, state):
        calls["n"] += 1
        if calls["n"] == 4:
            with open(path, "wb") as fh:                # a part written before the disk filled
                fh.write(b"<VTKFile")
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(path, state)

    out = tmp_path / "run"
    args = ["run", "dam_break", "--out", str(out), *RUN_ARGS]
    monkeypatch.setattr(io, "write_vtu", full)
    rc = main(args)
    err = _err(capsys)
    assert rc == 2 and "No space left on device" in err and "--resume" in err and _one_sentence(err), err
    monkeypatch.setattr(io, "write_vtu", real)
    assert main([*args[:4], "--resume", "--quiet"]) == 0
    straight = tmp_path / "straight"
    assert main(["run", "dam_break", "--out", str(straight), *RUN_ARGS]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in straight.iterdir())
    assert (out / "series.pvd").read_text() == (straight / "series.pvd").read_text()
    np.testing.assert_array_equal(io.read_snapshot(io.list_frames(out)[-1])["pos"],
                                  io.read_snapshot(io.list_frames(straight)[-1])["pos"])


def test_a_second_run_into_a_folder_being_written_is_refused(tmp_path, capsys):
    """Two runs started at once into one folder both wrote frames and log rows (22 rows for
    11 frames); while one holds the folder, the other is one sentence and writes nothing."""
    out = tmp_path / "run"
    out.mkdir()
    with io.run_folder_lock(out):           # the first run, still writing
        assert main(["run", "hydrostatic", "--out", str(out), *RUN_ARGS]) == 2
        err = _err(capsys)
        assert _one_sentence(err) and "Another run is writing" in err
        assert list(out.iterdir()) == []
    assert main(["run", "hydrostatic", "--out", str(out), *RUN_ARGS]) == 0    # let go: the run goes on
    assert len(io.list_frames(out)) == 6


def test_resume_after_the_geometry_file_changed_or_before_the_run_time_is_refused(tmp_path, capsys):
    geo = tmp_path / "g.toml"
    geo.write_text("""
[domain]
box = [-0.05, 0.45, 0.0, 0.4]

[[wall]]
name = "tank"
face = [[0.0, 0.3], [0.0, 0.0], [0.4, 0.0], [0.4, 0.3]]

[[fluid]]
name = "water"
polygon = [[0.0, 0.0], [0.4, 0.0], [0.4, 0.1], [0.0, 0.1]]
""")
    out = tmp_path / "run"
    args = ["run", "scene", "--geometry", str(geo), "--out", str(out), "--set", "d=0.02",
            "--set", "output_dt=0.01", "--quiet"]
    assert main([*args, "--set", "t_end=0.02"]) == 0
    before = _folder_bytes(out)
    assert main([*args, "--set", "t_end=0.01", "--resume"]) == 2       # the run is at 0.02 s
    err = _err(capsys)
    assert _one_sentence(err) and "has reached t = 0.02 s, past t_end = 0.01 s" in err
    geo.write_text(geo.read_text().replace("0.1], [0.0, 0.1]]", "0.12], [0.0, 0.12]]"))   # more water
    assert main([*args, "--set", "t_end=0.03", "--resume"]) == 2
    err = _err(capsys)
    assert _one_sentence(err) and "has changed since the run" in err
    assert _folder_bytes(out) == before
