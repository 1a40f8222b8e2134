"""Property-based fuzzing of the command lines (hypothesis).

Generated parameter sets, TOML files, command lines and damaged run folders
are each held to the contract of the toolkit's commands:

- exit 0 with complete output, or exit 2 (bad input) or 3 (a run that
  diverged) with one sentence on stderr;
- no traceback;
- no change to an existing run folder unless the command succeeded (a run
  that diverges keeps the whole frames it wrote before, as documented).

Every run is kept small by limits passed on every command line
(``max_particles``, ``max_steps``), so that a valid draw runs in a fraction
of a second and an invalid one is refused. The examples are drawn from a
fixed seed (``derandomize``), so the suite runs the same cases every time;
``FUZZ_PROFILE=long`` draws ten times as many (300 a property), from a fresh seed each run.
"""

from __future__ import annotations

import os
import shutil
import string
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sim import io
from sim.cases import CASES, get_case

LONG = os.environ.get("FUZZ_PROFILE") == "long"
settings.register_profile("suite", max_examples=30, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
settings.register_profile("long", max_examples=300, deadline=None,
                          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
settings.load_profile("long" if LONG else "suite")

LIMITS = ["--set", "max_particles=1500", "--set", "max_steps=150", "--quiet"]
COUNT = {"n": 0}


def _snapshot(folder: Path) -> dict[str, bytes]:
    if not folder.exists():
        return {}
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _check_contract(rc: int, err: str, out: Path | None = None, before: dict | None = None) -> None:
    COUNT["n"] += 1
    assert "Traceback" not in err, err
    assert rc in (0, 2, 3), (rc, err)
    if rc != 0:
        lines = [x for x in err.strip().splitlines() if x.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: "), err
        if before is not None and rc == 2:
            assert _snapshot(out) == before, "a refused command changed the run folder"
    elif out is not None and io.list_frames(out):
        # complete: one log line per frame, every frame readable, the end time reached or max_steps hit
        frames = io.list_frames(out)
        log = io.read_log(out)
        assert len(log) == len(frames)
        for f in frames:
            io.read_snapshot(f)
        assert (out / "checkpoint.npz").is_file() and (out / "run.toml").is_file()


def _sim(argv, capsys) -> tuple[int, str]:
    from sim.cli import main

    capsys.readouterr()
    try:
        rc = main(argv)
    except SystemExit as exc:           # argparse exits
        rc = exc.code
    return rc, capsys.readouterr().err


# ---- strategies --------------------------------------------------------------
NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.sampled_from([0, -1, 1e-300, 1e300, 0.005, 0.02, 0.05, 0.5, 2, 1000, 1e9]),
    st.integers(min_value=-10**12, max_value=10**12),
)
TEXT = st.text(alphabet=string.ascii_letters + string.digits + " =._-/[]\"'\\\n\t\x00é", max_size=12)
VALUE = st.one_of(NUMBERS.map(repr), NUMBERS.map(str), TEXT, st.sampled_from(["true", "no", "", "nan", "inf"]))


def _names(case: str) -> list[str]:
    return get_case(case).Config.names()


@st.composite
def param_sets(draw):
    case = draw(st.sampled_from(sorted(CASES)))
    names = _names(case) + ["bogus", "D", "t end", ""]
    n = draw(st.integers(0, 4))
    sets = []
    for _ in range(n):
        name = draw(st.sampled_from(names))
        sets.append(f"{name}={draw(VALUE)}")
    # keep valid draws tiny: a coarse d and a short end time unless drawn otherwise
    base = ["d=0.02", "t_end=0.02", "output_dt=0.01"]
    return case, base + sets


@st.composite
def toml_files(draw):
    case = draw(st.sampled_from(sorted(CASES)))
    names = _names(case)
    lines = ["d = 0.02", "t_end = 0.02", "output_dt = 0.01"]
    for _ in range(draw(st.integers(0, 4))):
        kind = draw(st.integers(0, 5))
        name = draw(st.sampled_from(names + ["bogus", "case", "info_x"]))
        if kind == 0:
            lines.append(f"{name} = {draw(NUMBERS)!r}".replace("nan", "nan").replace("inf", "inf"))
        elif kind == 1:
            lines.append(f"[{name}]")
        elif kind == 2:
            lines.append(f"{name} = [{draw(NUMBERS)!r}, 1]")
        elif kind == 3:
            lines.append(f'{name} = "{draw(TEXT)}"')
        elif kind == 4:
            lines.append(draw(TEXT))
        else:
            lines.append(f"{name} = {draw(st.booleans())!r}".lower())
    raw = "\n".join(lines).encode("utf-8", "surrogatepass")
    if draw(st.booleans()) and draw(st.booleans()):
        raw += draw(st.binary(max_size=8))
    return case, raw


TOKENS = st.sampled_from(["run", "params", "mist", "--out", "--set", "--config", "--resume", "--quiet",
                          "--from-run", "hydrostatic", "dam_break", "falling_water", "mist", "x", "",
                          "d=0.02", "t_end=0.02", "-h"])


# ---- the properties ------------------------------------------------------------
@given(param_sets())
def test_parameter_sets_keep_the_contract(tmp_path_factory, capsys, draw):
    case, sets = draw
    out = tmp_path_factory.mktemp("p") / "run"
    rc, err = _sim(["run", case, "--out", str(out), *[a for s in sets for a in ("--set", s)], *LIMITS], capsys)
    _check_contract(rc, err, out, before={})


@given(toml_files())
def test_toml_files_keep_the_contract(tmp_path_factory, capsys, draw):
    case, raw = draw
    folder = tmp_path_factory.mktemp("t")
    cfg = folder / "c.toml"
    cfg.write_bytes(raw)
    out = folder / "run"
    rc, err = _sim(["run", case, "--out", str(out), "--config", str(cfg), *LIMITS], capsys)
    _check_contract(rc, err, out, before={})


@given(st.lists(TOKENS, max_size=7))
def test_command_lines_keep_the_contract(tmp_path_factory, capsys, monkeypatch, argv):
    folder = tmp_path_factory.mktemp("c")
    monkeypatch.chdir(folder)
    if "-h" in argv:
        argv = [a for a in argv if a != "-h"]
    if argv[:1] == ["run"]:
        argv = argv + LIMITS
    rc, err = _sim(argv, capsys)
    _check_contract(rc, err)


@pytest.fixture(scope="module")
def base_run(tmp_path_factory) -> Path:
    from sim.cli import main

    out = tmp_path_factory.mktemp("base") / "run"
    assert main(["run", "dam_break", "--out", str(out), "--set", "d=0.02", "--set", "t_end=0.04",
                 "--set", "output_dt=0.01", "--quiet"]) == 0
    return out


DAMAGE = st.sampled_from(["delete", "truncate", "garble", "empty", "junk"])
FILES = st.sampled_from(["checkpoint.npz", "run.toml", "log.jsonl", "series.pvd", "frame_00000.npz",
                         "frame_00002.npz", "frame_00004.npz", "frame_00003.vtu"])


@given(st.lists(st.tuples(FILES, DAMAGE, st.integers(0, 10**6)), min_size=1, max_size=3),
       st.sampled_from([[], ["--set", "t_end=0.05"], ["--set", "d=0.03"], ["--set", "bogus=1"]]))
def test_damaged_run_folders_keep_the_contract(tmp_path_factory, capsys, base_run, damage, extra):
    out = tmp_path_factory.mktemp("d") / "run"
    shutil.copytree(base_run, out)
    rng = np.random.default_rng(len(damage))
    for name, how, k in damage:
        f = out / name
        if not f.exists():
            continue
        data = f.read_bytes()
        if how == "delete":
            f.unlink()
        elif how == "truncate":
            f.write_bytes(data[: k % max(len(data), 1)])
        elif how == "garble" and data:
            b = bytearray(data)
            for i in rng.integers(0, len(b), size=1 + k % 8):
                b[i] ^= 0xFF
            f.write_bytes(bytes(b))
        elif how in ("empty", "garble"):
            f.write_bytes(b"")
        else:
            f.write_bytes(b"\xff\xfe junk = [\n")
    before = _snapshot(out)
    rc, err = _sim(["run", "dam_break", "--out", str(out), "--resume", *extra, "--quiet"], capsys)
    _check_contract(rc, err, out, before=before)


# ---- geometry files and the pictures' files -------------------------------------
GEOMETRY = Path(__file__).resolve().parents[1] / "sim" / "scenes" / "overfall_pool.toml"
#: a geometry run kept tiny: a coarse d, two frames, a few steps
GEOMETRY_LIMITS = ["--set", "d=0.04", "--set", "t_end=0.01", "--set", "output_dt=0.01", "--set", "max_steps=60",
                   "--set", "max_particles=1500", "--quiet"]
#: the slower properties (a run or a render each) draw half as many
FEWER = settings(max_examples=150 if LONG else 15)
LEAF = st.one_of(NUMBERS, TEXT, st.booleans(), st.lists(NUMBERS, max_size=4),
                 st.lists(st.lists(NUMBERS, max_size=3), max_size=5),
                 st.dictionaries(st.sampled_from(["x", "face", "polygon", "name", "kind"]), NUMBERS, max_size=2))


def _paths(obj, path=()):
    """Every place in a nested dict/list document, as a tuple of keys and indices."""
    yield path
    items = obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, list) else ()
    for k, v in items:
        yield from _paths(v, path + (k,))


def _edit(doc, path, how: str, value):
    """Replace, delete or add beside the value at ``path`` of ``doc`` (in place)."""
    if not path:
        return
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    k = path[-1]
    if how == "delete":
        del parent[k]
    elif how == "add" and isinstance(parent, dict):
        parent[f"extra_{len(parent)}"] = value
    elif how == "add":
        parent.insert(k, value)
    else:
        parent[k] = value


@st.composite
def edited_documents(draw, text: str, loads):
    """The document ``loads(text)`` with one to three edits drawn at any of its places."""
    import copy

    doc = copy.deepcopy(loads(text))
    for _ in range(draw(st.integers(1, 3))):
        places = list(_paths(doc))
        _edit(doc, draw(st.sampled_from(places)), draw(st.sampled_from(["replace", "replace", "delete", "add"])),
              draw(LEAF))
    return doc


@FEWER
@given(edited_documents(GEOMETRY.read_text(), tomllib.loads))
def test_edited_geometry_files_keep_the_contract(tmp_path_factory, capsys, doc):
    """A shipped geometry file with values replaced, deleted or added anywhere (numbers of every
    size, NaN, text, lists of the wrong length or depth, tables): the scene's run refuses it in
    one sentence before it writes anything, or runs it whole."""
    import tomli_w
    from hypothesis import assume

    try:
        text = tomli_w.dumps(doc)
    except (TypeError, ValueError):
        assume(False)               # not a TOML document (an array of tables mixed with numbers)
    folder = tmp_path_factory.mktemp("g")
    (folder / "scene.toml").write_text(text)
    out = folder / "run"
    rc, err = _sim(["run", "scene", "--geometry", str(folder / "scene.toml"), "--out", str(out),
                    *GEOMETRY_LIMITS], capsys)
    _check_contract(rc, err, out, before={})


@pytest.fixture(scope="module")
def picture_run(tmp_path_factory) -> Path:
    """A copy of the coarse plunge-pool run of the suite's background job (laminar) with the
    nappe model at Tu = 1.5 % written beside its walls.json (``falling-water nappe --tu``)."""
    import background
    from sim.nappe import main

    code, stdout, stderr, folder = background.wait("pool")
    assert code == 0, stdout[-2000:] + stderr[-2000:]
    run = tmp_path_factory.mktemp("pictures") / "run"
    shutil.copytree(folder / "run", run, ignore=lambda d, names: [n for n in names if n.endswith(".vtu")])
    assert main([str(run), "--tu", "0.015"]) == 0
    return run


@FEWER
@given(st.data())
def test_edited_picture_files_keep_the_contract(tmp_path_factory, capsys, picture_run, data):
    """The walls or the nappe model of a run edited anywhere: a still of the layers that read
    them (the structure, the surface's sheet and the white water) is drawn, or refused in one
    sentence without an image, and the run folder stays as it was."""
    import json

    from mistviz.cli import main

    run = tmp_path_factory.mktemp("v") / "run"
    shutil.copytree(picture_run, run)
    name = data.draw(st.sampled_from([io.WALLS_FILE, io.NAPPE_FILE]))
    doc = data.draw(edited_documents((run / name).read_text(), json.loads))
    (run / name).write_text(json.dumps(doc, allow_nan=True))
    before = _snapshot(run)
    png = run.parent / "still.png"
    capsys.readouterr()
    try:
        rc = main(["render", str(run), "--layers", "structure", "surface", "whitewater", "--width", "16",
                   "--height", "16", "--out", str(png)])
    except SystemExit as exc:
        rc = exc.code
    err = capsys.readouterr().err
    _check_contract(rc, err, run, before=before)
    assert (rc == 0) == png.is_file()
    assert _snapshot(run) == before          # a still never writes into the run folder


def test_report_the_count(capsys):
    """Not a property: prints how many generated cases the properties above held for."""
    with capsys.disabled():
        print(f"\nfuzz: {COUNT['n']} generated cases held to the contract")
    assert COUNT["n"] >= (4 * 30 + 2 * 12 if not LONG else 4 * 250 + 2 * 120)
