"""What the toolkit may delete: only a run folder of its own files.

``falling-water demo --fresh`` used to delete whatever folder ``--run`` named
(a folder of photos included); :func:`sim.io.remove_run_folder` now refuses,
before deleting anything, a link, a file, and a folder that holds anything a
run does not write, in one sentence with exit code 2.
"""

from __future__ import annotations

import os

import pytest

from falling_water.cli import main
from sim.errors import UserError
from sim.io import remove_run_folder


def _run_folder(path):
    path.mkdir()
    for name in ("frame_00000.npz", "frame_00001.npz", "frame_00000.vtu", "series.pvd", "run.toml", "log.jsonl",
                 "walls.json", "checkpoint.npz", "breakup.json", "nappe.json", "mist.npz", ".log.abc.tmp.jsonl"):
        (path / name).write_bytes(b"x")
    return path


def test_a_run_folder_of_its_own_files_is_removed(tmp_path):
    run = _run_folder(tmp_path / "run")
    remove_run_folder(run)
    assert not run.exists()


@pytest.mark.parametrize("plant", ["photo", "subfolder", "link_inside", "link", "file"])
def test_anything_else_is_refused_and_left_as_it_was(tmp_path, plant):
    target = tmp_path / "run"
    if plant == "photo":
        _run_folder(target)
        (target / "holiday.jpg").write_bytes(b"jpeg")
    elif plant == "subfolder":
        _run_folder(target)
        (target / "keep").mkdir()
    elif plant == "link_inside":
        _run_folder(target)
        (tmp_path / "elsewhere.txt").write_text("mine")
        os.symlink(tmp_path / "elsewhere.txt", target / "frame_00002.npz")
    elif plant == "link":
        _run_folder(tmp_path / "real")
        os.symlink(tmp_path / "real", target)
    else:
        target.write_text("a file")
    before = sorted(str(p) for p in tmp_path.rglob("*"))
    with pytest.raises(UserError) as exc:
        remove_run_folder(target)
    assert str(exc.value).count("\n") == 0
    assert sorted(str(p) for p in tmp_path.rglob("*")) == before


def test_demo_fresh_refuses_a_folder_of_photos_and_writes_nothing(tmp_path, capsys):
    photos = tmp_path / "photos"
    photos.mkdir()
    (photos / "a.jpg").write_bytes(b"jpeg")
    out = tmp_path / "out"
    assert main(["demo", "--out", str(out), "--run", str(photos), "--fresh", "--quick"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "a.jpg" in err
    assert (photos / "a.jpg").read_bytes() == b"jpeg" and not out.exists()


def test_a_log_planted_as_a_link_is_replaced_not_written_through(tmp_path):
    import warnings

    import sim
    from sim.io import read_log

    outside = tmp_path / "outside.txt"
    outside.write_text("precious\n")
    run = tmp_path / "run"
    run.mkdir()
    os.symlink(outside, run / "log.jsonl")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim.run("hydrostatic", run, d=0.05, W=0.3, H=0.3, t_end=0.004, output_dt=0.002, progress=False)
    assert outside.read_text() == "precious\n"
    assert not (run / "log.jsonl").is_symlink() and len(read_log(run)) == 3


def test_a_torn_last_log_line_is_dropped_with_a_warning_and_damage_elsewhere_refused(tmp_path):
    from sim.io import read_log

    (tmp_path / "log.jsonl").write_text('{"frame": 0, "t": 0.0}\n{"frame": 1, "t": 0.1}\n{"frame": 2, "t"')
    with pytest.warns(UserWarning, match="torn line"):
        rows = read_log(tmp_path)
    assert [r["frame"] for r in rows] == [0, 1]
    (tmp_path / "log.jsonl").write_text('{"frame": 0, "t": 0.0}\n{"frame": 1, "t"\n{"frame": 2, "t": 0.2}\n')
    with pytest.raises(UserError):
        read_log(tmp_path)


def test_export_of_a_frame_past_the_end_is_refused_not_wrapped(tmp_path, capsys):
    import warnings

    import sim
    from mistviz.cli import main as viz_main

    run = tmp_path / "run"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim.run("hydrostatic", run, d=0.05, W=0.3, H=0.3, t_end=0.004, output_dt=0.002, progress=False)
    out = tmp_path / "exp"
    assert viz_main(["export", str(run), "--out", str(out), "--frame", "99", "--quiet"]) == 2    # 3 frames
    err = capsys.readouterr().err.strip()
    assert "Frame 99 is out of range" in err and err.count("\n") == 0 and not out.exists()


@pytest.mark.parametrize("fps", ["1e-9", "inf", "1e6"])
def test_a_movie_frame_rate_out_of_range_is_one_sentence_and_no_movie(tmp_path, capsys, fps):
    import warnings

    import sim
    from mistviz.cli import main as viz_main

    run = tmp_path / "run"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim.run("hydrostatic", run, d=0.05, W=0.3, H=0.3, t_end=0.004, output_dt=0.002, progress=False)
    movie = tmp_path / "m.mp4"
    rc = viz_main(["animate", str(run), "--out", str(movie), "--fps", fps, "--width", "64", "--height", "36",
                   "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.count("\n") == 0 and not movie.exists()
    assert not list(tmp_path.glob("m_frames*"))


def _frame_edit(fn):
    def edit(run):
        import numpy as np
        p = run / "frame_00002.npz"
        z = dict(np.load(p))
        fn(z)
        np.savez(p, **z)
    return edit


def _walls_edit(fn):
    def edit(run):
        import json
        p = run / "walls.json"
        d = json.loads(p.read_text())
        fn(d)
        p.write_text(json.dumps(d))
    return edit


def _put(key, value):
    return lambda z: z.__setitem__(key, value(z) if callable(value) else value)


def _wall0(key, value):
    return lambda d: d["walls"][0].__setitem__(key, value)


#: damaged contents of a run folder's files (not damaged bytes: tests/test_fuzz.py has those),
#: each of which ended in a traceback from render, export or breakup
CONTENTS = {
    "pos of integers": _frame_edit(_put("pos", lambda z: z["pos"].astype("int32"))),
    "pos of 3 columns": _frame_edit(_put("pos", lambda z: __import__("numpy").zeros((len(z["pos"]), 3)))),
    "pos flattened": _frame_edit(_put("pos", lambda z: z["pos"].ravel())),
    "a NaN position": _frame_edit(lambda z: z["pos"].__setitem__((0, 0), float("nan"))),
    "a position of 1e300 m": _frame_edit(lambda z: z["pos"].__setitem__((0, 0), 1e300)),
    "vel shorter than pos": _frame_edit(_put("vel", lambda z: z["vel"][:-3])),
    "kind of floats": _frame_edit(_put("kind", lambda z: z["kind"].astype(float) + 0.5)),
    "label of strings": _frame_edit(_put("label", lambda z: __import__("numpy").array(["a"] * len(z["pos"])))),
    "no label": _frame_edit(lambda z: z.pop("label")),
    "no vel": _frame_edit(lambda z: z.pop("vel")),
    "no kind": _frame_edit(lambda z: z.pop("kind")),
    "wall thickness a string": _walls_edit(_wall0("thickness", "abc")),
    "wall velocity a string": _walls_edit(_wall0("velocity", "x")),
    "wall face of strings": _walls_edit(_wall0("face", [["a", "b"], [1, 2]])),
    "wall face of 1e300 m": _walls_edit(_wall0("face", [[0, 0], [1e300, 0]])),
    "wall name a list": _walls_edit(_wall0("name", [1, 2])),
}


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    import warnings

    import sim

    out = tmp_path_factory.mktemp("contents") / "run"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim.run("dam_break", out, d=0.03, t_end=0.02, output_dt=0.01, progress=False)
    return out


@pytest.mark.parametrize("damage", sorted(CONTENTS))
def test_damaged_contents_of_a_run_folder_are_one_sentence_not_a_traceback(small_run, tmp_path, capsys, damage):
    """The files of a run folder are checked against their documented format (kinds, shapes,
    lengths, finite and bounded values) before use: every command that reads the damaged frame
    or walls file either succeeds or refuses in one sentence (exit 2), writing nothing."""
    import shutil

    run = tmp_path / "run"
    shutil.copytree(small_run, run)
    CONTENTS[damage](run)
    for argv in (["render", str(run), "--out", str(tmp_path / "x.png"), "--width", "64", "--height", "48",
                  "--quiet"], ["breakup", str(run)],
                 ["export", str(run), "--out", str(tmp_path / "exp"), "--frame", "2", "--quiet"]):
        rc = main(argv)
        err = capsys.readouterr().err.strip()
        assert rc in (0, 2), (argv[0], rc, err)
        if rc == 2:
            assert err.count("\n") == 0 and err.startswith("error: ") and "Traceback" not in err, err
            assert not (tmp_path / "x.png").exists() or argv[0] != "render"


def _victim(tmp_path):
    v = tmp_path / "victim"
    v.mkdir()
    (v / "keep.df3").write_bytes(b"not the toolkit's")
    (v / "photo.png").write_bytes(b"a photo")
    return v, sorted((p.name, p.read_bytes()) for p in v.iterdir())


@pytest.mark.parametrize("where", ["render", "animate", "export", "export_frame", "run", "mist"])
def test_a_link_planted_where_the_toolkit_makes_a_folder_is_refused_and_its_target_untouched(
        small_run, tmp_path, capsys, where):
    """Family 1: a link where the POV-Ray scene folder, a movie's frames folder, an export (or one of
    its frame folders), a run folder or the mist's output folder goes used to carry the writes (and
    the deletes of stale ``*.df3`` files) into the folder it points to; now one sentence, exit 2, and
    the target as it was (:func:`sim.io.output_folder`)."""
    victim, before = _victim(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    run = str(small_run)
    size = ["--width", "64", "--height", "36"]
    link, argv = {
        "render": (out / "x_pov", ["render", run, "--backend", "povray", "--out", str(out / "x.png"), *size,
                                   "--quiet"]),
        "animate": (out / "m_frames", ["animate", run, "--backend", "povray", "--out", str(out / "m.mp4"), *size,
                                       "--quiet"]),
        "export": (out / "exp", ["export", run, "--out", str(out / "exp"), "--quiet"]),
        "export_frame": (out / "exp" / "frame_00002", ["export", run, "--out", str(out / "exp"), "--frame", "last",
                                                       "--quiet"]),
        "run": (out / "run", ["run", "dam_break", "--out", str(out / "run"), "--set", "d=0.03", "--set",
                              "t_end=0.004"]),
        "mist": (out / "mist", ["mist", "--out", str(out / "mist"), "--set", "n_mist=10", "--quiet"]),
    }[where]
    link.parent.mkdir(parents=True, exist_ok=True)
    os.symlink(victim, link)
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert "is a link" in err and err.count("\n") == 0, err
    assert sorted((p.name, p.read_bytes()) for p in victim.iterdir()) == before


def _tree(folder):
    return sorted((str(p.relative_to(folder)), p.is_dir() or p.read_bytes()) for p in folder.rglob("*"))


DEEP_TOML = "a = " + "[" * 5000 + "]" * 5000 + "\n"


@pytest.mark.parametrize("what", ["config", "camera", "geometry", "walls"])
def test_a_file_nested_thousands_deep_is_one_sentence_naming_it(small_run, tmp_path, capsys, what):
    """TOML and JSON nested beyond Python's recursion limit used to end the command in a
    RecursionError (exit 1, no file named)."""
    import shutil

    deep = tmp_path / "deep.toml"
    deep.write_text(DEEP_TOML)
    run = tmp_path / "run"
    shutil.copytree(small_run, run)
    if what == "walls":
        (run / "walls.json").write_text('{"walls": ' + "[" * 5000 + "]" * 5000 + "}")
        named = run / "walls.json"
    else:
        named = deep
    argv = {"config": ["run", "dam_break", "--out", str(tmp_path / "r"), "--config", str(deep)],
            "camera": ["render", str(run), "--out", str(tmp_path / "x.png"), "--camera", str(deep)],
            "geometry": ["run", "scene", "--geometry", str(deep), "--out", str(tmp_path / "g")],
            "walls": ["render", str(run), "--out", str(tmp_path / "x.png"), "--width", "64", "--height", "36",
                      "--quiet"]}[what]
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert err.count("\n") == 0 and str(named) in err and "nested too deeply" in err, err
    assert not (tmp_path / "x.png").exists() and not (tmp_path / "r").exists()


def test_a_resume_that_finds_a_folder_where_its_checkpoint_goes_changes_nothing(small_run, tmp_path, capsys):
    """A folder named checkpoint.npz made the resume take the run for one killed before its first
    checkpoint: it deleted the frames and the log, started over, and then failed."""
    import shutil

    run = tmp_path / "run"
    shutil.copytree(small_run, run)
    (run / "checkpoint.npz").unlink()
    (run / "checkpoint.npz").mkdir()
    before = _tree(run)
    rc = main(["run", "dam_break", "--out", str(run), "--resume", "--set", "d=0.03", "--set", "t_end=0.03",
               "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.count("\n") == 0 and "checkpoint.npz' is a folder" in err, err
    assert _tree(run) == before


def test_mist_from_a_run_checks_its_options_before_it_writes_the_runs_breakup_point(small_run, tmp_path, capsys):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(small_run, run)
    (run / "breakup.json").unlink(missing_ok=True)
    before = _tree(run)
    rc = main(["mist", "--out", str(tmp_path / "m"), "--from-run", str(run), "--set", "n_mist=nan"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "n_mist" in err, err
    assert _tree(run) == before


def test_a_grid_of_more_points_than_a_sweep_takes_is_refused_before_its_list_is_built(tmp_path, capsys):
    """Six grids of 40 values (4.1e9 points) used to hang while the list of points was built."""
    from sim import sweep

    grids = [f"{k}=" + ",".join(str(1 + i) for i in range(40)) for k in ("d", "a", "t_end", "nu", "rho", "g")]
    argv = ["sweep", "dam_break", "--out", str(tmp_path / "sw")] + [x for g in grids for x in ("--grid", g)]
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "4,096,000,000 points" in err and f"{sweep.MAX_POINTS:,}" in err, err
    assert not (tmp_path / "sw").exists()
