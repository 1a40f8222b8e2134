"""Cases from a geometry file (sim.cases.scene): the falling-water equivalence, every check
of the file in one sentence, an inflow's mass balance, sinks, the preview and the walls."""

from __future__ import annotations

import glob
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

import sim
from sim.cases import get_case
from sim.cases import scene as sc_mod
from sim.errors import UserError
from sim.simulation import resolve_case_config

SCENES = Path(sc_mod.__file__).resolve().parents[1] / "scenes"

CHANNEL = """
[domain]
box = [-0.1, 0.7, 0.0, 0.4]

[solver]
d = 0.01
t_end = 0.2
output_dt = 0.05

[[wall]]
name = "floor"
face = [[-0.05, 0.1], [0.65, 0.1]]

[[source]]
name = "inlet"
kind = "inflow"
segment = [[0.0, 0.1], [0.0, 0.2]]
velocity = 0.5
depth = 0.03

[[sink]]
name = "outflow"
kind = "line"
points = [[0.5, 0.05], [0.5, 0.3]]
"""


def _cfg(path, *sets):
    return resolve_case_config(get_case("scene"), None, [f"geometry={path}", *sets])


def _write(tmp_path, text, name="g.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


#: the shipped file's numbers against the ones this machine computes: the WES profile is
#: numpy's vectorised power and trigonometry, whose last place differs between CPUs (seen:
#: 0.0090741077365576 against 0.009074107736557601), so the file can match the case only to
#: rounding on a machine other than the one that wrote it
FILE_RTOL = 1e-12


def _numbers_match(a, b, where: str = "") -> None:
    """Two parsed TOML trees equal but for floats within FILE_RTOL of their size (1 m floor)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            _numbers_match(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _numbers_match(x, y, f"{where}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert abs(a - b) <= FILE_RTOL * max(1.0, abs(a)), f"{where}: {a!r} against {b!r}"
    else:
        assert a == b, f"{where}: {a!r} against {b!r}"


def test_the_shipped_falling_water_file_is_the_case_to_rounding_and_bit_for_bit_here(tmp_path):
    import tomllib

    shipped = SCENES / "falling_water_quick.toml"
    text = sc_mod.falling_water_geometry("quick")
    # the file follows the case: the same text but for the last place of a float
    _numbers_match(tomllib.loads(text), tomllib.loads(shipped.read_text()))
    assert [ln for ln in text.splitlines() if ln.startswith("#")] == \
        [ln for ln in shipped.read_text().splitlines() if ln.startswith("#")]
    fw = get_case("falling_water")
    a = fw.build(resolve_case_config(fw, None, ["preset=quick"]))
    b = sc_mod.build(_cfg(shipped))
    for k in ("kind", "id"):
        assert np.array_equal(getattr(a.state, k), getattr(b.state, k)), k
    for k in ("pos", "vel"):
        assert np.abs(getattr(a.state, k) - getattr(b.state, k)).max() <= FILE_RTOL, k
    assert a.state.N == 3846
    assert np.abs(np.subtract(a.domain, b.domain)).max() <= FILE_RTOL
    cfg_a = resolve_case_config(fw, None, ["preset=quick"])
    cfg_b = _cfg(shipped)
    _numbers_match(cfg_a.turbulence_forcing(), cfg_b.turbulence_forcing(), "turbulence")
    assert cfg_b.Tu == 0.015
    # bit for bit between two runs on one machine: the case against the file this machine
    # writes for it (repr round-trips every float)
    here = _write(tmp_path, text, "quick_here.toml")
    assert sc_mod.build(_cfg(here)).state.pos.tobytes() == a.state.pos.tobytes()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim.run("falling_water", tmp_path / "a", t_end=0.01, output_dt=0.005, progress=False)
        sim.run("scene", tmp_path / "b", geometry=str(here), t_end=0.01, output_dt=0.005, progress=False)
    za = np.load(sorted(glob.glob(str(tmp_path / "a" / "frame_*.npz")))[-1])
    zb = np.load(sorted(glob.glob(str(tmp_path / "b" / "frame_*.npz")))[-1])
    assert int(za["step"]) == int(zb["step"]) >= 20
    for k in ("pos", "vel", "p", "n", "kind", "label", "id"):
        assert np.array_equal(za[k], zb[k]), k


def test_an_inflow_supplies_whole_columns_and_mass_is_exact_in_every_row(tmp_path):
    g = _write(tmp_path, CHANNEL)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = sim.run("scene", tmp_path / "run", geometry=str(g), t_end=0.8, output_dt=0.05, progress=False)
    rows = [json.loads(line) for line in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    assert [r["n_fluid"] + r["removed"] for r in rows] == [r["supplied"] for r in rows]
    # column k enters at (k + 1/2) d / U: 3 rows a column, U = 0.5 m/s, d = 1 cm
    assert rows[-1]["supplied"] == 3 * int(np.floor(0.8 * 0.5 / 0.01 + 0.5)) == 120
    assert rows[-1]["removed"] > 0                                # the water reached the sink at x = 0.5
    z = np.load(sorted(glob.glob(str(tmp_path / "run" / "frame_*.npz")))[-1])
    fl = z["kind"] == 0
    assert (z["pos"][fl, 0] <= 0.5 + 0.02).all() and len(np.unique(z["id"])) == len(z["id"])
    assert s.removed == rows[-1]["removed"]


def test_a_resumed_inflow_run_supplies_the_same_particles(tmp_path):
    g = _write(tmp_path, CHANNEL)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim.run("scene", tmp_path / "full", geometry=str(g), t_end=0.3, output_dt=0.05, progress=False)
        from sim.simulation import run as run_case
        run_case("scene", _cfg(g, "t_end=0.3", "output_dt=0.05"), out=tmp_path / "part", progress=False,
                 max_steps=250)
        assert len(list((tmp_path / "part").glob("frame_*.npz"))) < 7
        sim.run("scene", tmp_path / "part", geometry=str(g), t_end=0.3, output_dt=0.05, progress=False,
                resume=True)
    a = np.load(tmp_path / "full" / "frame_00006.npz")
    b = np.load(tmp_path / "part" / "frame_00006.npz")
    for k in ("pos", "vel", "id"):
        assert np.array_equal(a[k], b[k]), k


@pytest.mark.parametrize("edit, message", [
    (("face = [[-0.05, 0.1], [0.65, 0.1]]", "face = [[-0.05, 0.1], [-0.04, 0.1]]"),
     "Wall 'floor' is 0.01 m long, shorter than 2 d"),
    (("face = [[-0.05, 0.1], [0.65, 0.1]]", "face = [[-0.05, 0.1], [0.6, 0.1], [0.6, 0.3], [0.3, 0.0]]"),
     "The face of wall 'floor' crosses itself"),
    (("face = [[-0.05, 0.1], [0.65, 0.1]]", "face = [[-0.05, 0.1], [0.6, 0.1], [0.6, 0.105], [0.0, 0.105]]"),
     "Wall 'floor' folds back to within one particle diameter"),
    (("[[source]]", '[[fluid]]\nname = "block"\npolygon = [[0.1, 0.05], [0.3, 0.05], [0.3, 0.2], [0.1, 0.2]]'
                    '\n\n[[source]]'),
     "Fluid region 'block' overlaps wall 'floor'"),
    (("[[source]]", '[[fluid]]\nname = "high"\npolygon = [[0.1, 0.2], [0.3, 0.2], [0.3, 0.5], [0.1, 0.5]]'
                    '\n\n[[source]]'),
     "Fluid region 'high' reaches outside the domain box"),
    (("box = [-0.1, 0.7, 0.0, 0.4]", "box = [-0.1, 0.7, 0.5, 0.9]"),
     "Wall 'floor' lies wholly outside the domain box"),
    (("depth = 0.03", "depth = 0.005"), "Inflow 'inlet' is 0.005 m deep, less than one particle"),
    (("depth = 0.03", "depth = 0.3"), "Inflow 'inlet' cannot supply a depth of 0.3 m through a segment 0.1 m long"),
    (("velocity = 0.5", "velocity = -1.0"), "The velocity of inflow 'inlet' must be > 0 m/s"),
    (("face = [[-0.05, 0.1], [0.65, 0.1]]", "face = [[-0.05, 0.1], [1e9, 0.1]]"),      # 1.46 TiB asked for
     "Wall 'floor' is 1e+09 m long: its 4 layers make 4e+11 particles"),
    (("velocity = 0.5", "velocity = 1e9"),                                              # frame 0, then a hang
     "The fastest speed of the scene (inflow 'inlet' at 1e+09 m/s) sets the step to 4e-12 s"),
    (("segment = [[0.0, 0.1], [0.0, 0.2]]", "segment = [[0.0, 0.35], [0.0, 0.45]]"),
     "Inflow 'inlet' lies outside the domain box"),
    (('[[sink]]\nname = "outflow"\nkind = "line"\npoints = [[0.5, 0.05], [0.5, 0.3]]', ""),
     "supplies water (inlet) but has no [[sink]] for it to leave by"),
    (('kind = "line"', 'kind = "hole"'), "'kind' of sink 'outflow' must be one of line, region"),
    (("[[wall]]", "[[wal]]"), "has an unknown entry 'wal'"),
    (('name = "floor"', 'name = "inlet"'), "The name 'inlet' is given to two elements"),
    (('name = "floor"', 'name = "floor"\nlayout = "lattice"\nface = [[0, 0]]'), "is not valid TOML"),
    (("box = [-0.1, 0.7, 0.0, 0.4]", "box = [0.7, -0.1, 0.0, 0.4]"), "must be [xmin, xmax, ymin, ymax]"),
])
def test_each_problem_of_a_geometry_file_is_one_sentence_naming_the_element(tmp_path, edit, message):
    old, new = edit
    assert old in CHANNEL
    g = _write(tmp_path, CHANNEL.replace(old, new, 1))
    with pytest.raises(UserError) as e:
        sc_mod.build(_cfg(g))
    text = str(e.value)
    assert message in text and text.count(". ") == 0 and "\n" not in text


def test_piston_checks(tmp_path):
    base = (SCENES / "stepped_spillway.toml").read_text()
    g = _write(tmp_path, base.replace("discharge = 0.04", "discharge = 0.4"))
    with pytest.raises(UserError, match="Source 'supply' cannot supply 0.4 m\\^2/s until t_end = 4 s"):
        sc_mod.build(_cfg(g))
    g = _write(tmp_path, base.replace('wall = "floor"', 'wall = "spillway"'))
    with pytest.raises(UserError, match="needs wall 'spillway' to be one horizontal segment"):
        sc_mod.build(_cfg(g))
    g = _write(tmp_path, base.replace('wall = "floor"', 'wall = "roof"'))
    with pytest.raises(UserError, match="moves wall 'roof', which the file does not define"):
        sc_mod.build(_cfg(g))
    with pytest.raises(UserError, match="needs a geometry file: give it with --geometry"):
        sc_mod.build(resolve_case_config(get_case("scene"), None, []))


def test_the_command_line_refuses_a_bad_file_in_one_sentence_and_writes_nothing(tmp_path, capsys):
    from sim.cli import main

    g = _write(tmp_path, CHANNEL.replace("depth = 0.03", "depth = 0.005"))
    rc = main(["run", "scene", "--geometry", str(g), "--out", str(tmp_path / "run"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "Inflow 'inlet' is 0.005 m deep" in err and "\n" not in err
    assert not (tmp_path / "run").exists()
    rc = main(["run", "dam_break", "--geometry", str(g), "--out", str(tmp_path / "run"), "--quiet"])
    assert rc == 2 and "--geometry is for the 'scene' case" in capsys.readouterr().err
    rc = main(["preview", "--geometry", str(g), "--out", str(tmp_path / "p.png")])
    assert rc == 2 and not (tmp_path / "p.png").exists()


def test_sinks_remove_beyond_a_line_and_inside_a_region():
    from sim.state import ParticleState

    sc = sc_mod.Scene(path="x", box=(0, 1, 0, 1), solver={},
                      sinks=[("l", "line", np.array([[0.5, 0.0], [0.5, 1.0]])),
                             ("r", "region", np.array([[0.0, 0.0], [0.2, 0.0], [0.2, 0.2], [0.0, 0.2]]))])
    pos = np.array([[0.6, 0.5], [0.4, 0.5], [0.1, 0.1], [0.6, 1.5], [0.7, 0.5]])
    st = ParticleState(pos=pos, vel=np.zeros_like(pos), kind=np.array([0, 0, 0, 0, 1]), d=0.01)
    assert sc_mod.make_sink(sc)(st).tolist() == [True, False, True, False, False]


def test_preview_draws_the_set_up_and_the_walls_reach_the_structure_layer(tmp_path):
    from PIL import Image

    from sim import io

    r = sc_mod.preview(SCENES / "stepped_spillway.toml", tmp_path / "set-up.png")
    # 3,496: the steps are on the water's lattice (layout auto), 3,499 as distance-level layers
    assert r["particles"] == 3496 and r["fluid"] == 2400 and 1e-4 < r["dt"] <= 5e-4
    im = np.asarray(Image.open(tmp_path / "set-up.png").convert("RGB")).astype(int)
    blue = (im[..., 2] > 150) & (im[..., 0] < 80)                  # the water's dots
    assert blue.mean() > 0.005
    with pytest.raises(UserError, match="The preview is a PNG"):
        sc_mod.preview(SCENES / "stepped_spillway.toml", tmp_path / "set-up.jpg")
    setup = sc_mod.build(_cfg(SCENES / "overfall_pool.toml"))
    io.write_walls(tmp_path / "walls.json", setup.walls, outflow_y=setup.domain[2])
    walls = io.read_walls(tmp_path / "walls.json")["walls"]
    assert [w.name for w in walls] == ["tank wall", "floor", "ledge and basin"]
    assert walls[1].velocity == (0.0, pytest.approx(0.1))          # the piston rises at q / width
    from sim.polyline import inside_polygon
    st = setup.state
    solid = st.kind != 0
    inside = np.zeros(st.N, bool)
    for w in walls:
        inside |= inside_polygon(st.pos, np.asarray(w.polygon))
    assert inside[solid].mean() > 0.97 and not inside[~solid].any()


def test_a_closed_wall_is_a_solid_the_water_goes_round(tmp_path):
    from sim.polyline import inside_polygon

    rock = ('[[wall]]\nname = "rock"\nclosed = true\nsolid = "left"\n'
            'face = [[0.2, 0.1], [0.3, 0.1], [0.3, 0.16], [0.2, 0.16]]\n\n'
            '[[fluid]]\nname = "pond"\npolygon = [[0.05, 0.1], [0.45, 0.1], [0.45, 0.25], [0.05, 0.25]]\n\n')
    g = _write(tmp_path, CHANNEL.replace("[[source]]", rock + "[[source]]", 1))
    st = sc_mod.build(_cfg(g)).state
    square = np.array([[0.2, 0.1], [0.3, 0.1], [0.3, 0.16], [0.2, 0.16]])
    fluid, solid = st.kind == 0, st.kind != 0
    assert not inside_polygon(st.pos[fluid], square).any()           # no water inside the rock
    inner = inside_polygon(st.pos, square) & solid                   # its layers lie inside it
    assert inner.sum() >= 0.8 * 0.1 * 0.06 / 0.01 ** 2                # its layers fill the 10 x 6 d rock
    # the water is filled round the rock: at its sides and on top
    near = fluid & (np.abs(st.pos[:, 1] - 0.13) < 0.01)
    assert (st.pos[near, 0] < 0.2).any() and (st.pos[near, 0] > 0.3).any()
    assert (fluid & (st.pos[:, 1] > 0.165) & (np.abs(st.pos[:, 0] - 0.25) < 0.02)).any()


def _crossing_by_every_pair(v, closed):
    v = np.vstack([v, v[:1]]) if closed else v
    n = len(v) - 1

    def orient(p, q, r):
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
    for i in range(n):
        for j in range(i + 2, n):
            if closed and i == 0 and j == n - 1:
                continue
            a, b, c, e = v[i], v[i + 1], v[j], v[j + 1]
            if orient(a, b, c) * orient(a, b, e) < 0 and orient(c, e, a) * orient(c, e, b) < 0:
                return True
    return False


def test_the_self_crossing_check_is_every_pairs_answer_and_takes_long_polylines():
    """The crossing check by a spatial index gives the answer of testing every pair of
    segments, on random polylines of very uneven segment lengths and on crossings exactly at
    a point where it cuts a long segment; a 20,000-point wall (20 minutes by every pair) is
    checked in the test's time."""
    from sim.cases.scene import _self_crossing

    rng = np.random.default_rng(7)
    answers = []
    for trial in range(300):
        n = int(rng.integers(3, 14))
        v = rng.random((n, 2)) * rng.choice([1e-3, 1.0, 1e3])
        if trial % 3 == 0:
            v[: n // 2] *= 0.01           # a cluster of short segments beside long ones
        for closed in (False, True):
            want = _crossing_by_every_pair(v, closed)
            assert _self_crossing(v, closed) == want, (trial, closed)
            answers.append(want)
    assert 0.2 < np.mean(answers) < 0.95
    # crossing at the middle of a long first segment, where a cut falls
    assert _self_crossing(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.1], [0.5, 0.1], [0.5, -0.5]]), False)
    s = np.linspace(0.0, 40.0 * np.pi, 20_000)
    spiral = np.column_stack([(1 + s) * np.cos(s), (1 + s) * np.sin(s)])
    assert not _self_crossing(spiral, False)
    assert _self_crossing(np.vstack([spiral, [[0.0, 0.0]]]), False)


def test_an_inflow_given_the_wrong_way_round_and_a_body_on_the_open_side_are_refused(tmp_path):
    """An inflow's segment the wrong way round sent 96 of 120 particles out upstream and the run
    reported all well; a body polygon on the open side put the wall's layers in the water. Both
    are one sentence naming the element and the fix; the shipped files pass."""
    reversed_ = CHANNEL.replace("segment = [[0.0, 0.1], [0.0, 0.2]]", "segment = [[0.0, 0.2], [0.0, 0.1]]")
    reversed_ = reversed_.replace("depth = 0.03", "depth = 0.1")
    with pytest.raises(UserError, match=r"Inflow 'inlet' points out of the domain: .* 0.1 m on, with "
                                        r"0.7 m of room behind it; swap the segment's two points"):
        sc_mod.build(_cfg(_write(tmp_path, reversed_)))
    text = (SCENES / "overfall_pool.toml").read_text()
    flipped = text.replace('[0.76, 0.25], [0.76, 0.05]]\nsolid = "right"', '[0.76, 0.25], [0.76, 0.05]]\nsolid = "left"')
    assert flipped != text
    with pytest.raises(UserError, match="The body polygon of wall 'ledge and basin' lies on its open side"):
        sc_mod.build(_cfg(_write(tmp_path, flipped, "f.toml")))
    for path in sorted(SCENES.glob("*.toml")):
        sc_mod.check_scene(sc_mod.load_geometry(path), _cfg(path))


U_TANK = """
[domain]
box = [-0.2, 0.4, -0.2, 0.6]

[solver]
d = 0.02

[[wall]]
name = "tank"
face = [[0.0, 0.4], [0.0, 0.0], [0.2, 0.0], [0.2, 0.4]]
solid = "right"
LAYOUT

[[fluid]]
name = "water"
polygon = [[0.0, 0.0], [0.2, 0.0], [0.2, 0.2], [0.0, 0.2]]
"""


def test_a_u_shaped_tank_from_a_file_stays_at_rest(tmp_path):
    """One U-shaped wall (three sides in one polyline): ``auto`` now lays it on the water's own
    lattice with its inside corners filled (``layout = "lattice"``), and the tank stays at rest: at
    most 0.9 mm/s over 3 s at d = 2 cm (1.3 mm/s at 1 cm). The distance-level layers that ``auto``
    chose before drift off the lattice along the sides, and the same tank moved at 11-44 mm/s (13-28
    mm/s at 1 cm). A U whose corners are off the lattice still takes the layers, and ``lattice`` is
    refused for it in one sentence."""
    from sim import io

    g = tmp_path / "u.toml"
    g.write_text(U_TANK.replace("LAYOUT", 'layout = "auto"'))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim.run("scene", tmp_path / "run", geometry=str(g), t_end=1.0, output_dt=0.25, progress=False)
    vmax = 0.0
    for f in io.list_frames(tmp_path / "run"):
        s = io.read_snapshot(f)
        vmax = max(vmax, float(np.linalg.norm(s["vel"][s["kind"] == 0], axis=1).max()))
    assert vmax < 0.003, vmax
    off = tmp_path / "off.toml"
    off.write_text(U_TANK.replace("LAYOUT", 'layout = "lattice"').replace("[0.2, 0.0], [0.2, 0.4]",
                                                                          "[0.205, 0.0], [0.205, 0.4]"))
    with pytest.raises(UserError, match="corners on one lattice"):
        sim.run("scene", tmp_path / "off", geometry=str(off), t_end=0.01, progress=False)
