"""Movies (``mistviz.animate``, ``falling-water animate``) and the backend protocol.

The run folder is a steady flow: a sheet three particles thick falling along
a parabola out of a block of water, its particles advancing half a particle
diameter a frame (the same shape in every frame), and one isolated drop flying
off to the upper right, which moves the box of each frame. Six frames, 0.02 s
apart, without a mist file (the Gaussian fallback).

Tolerances
----------
- Camera: every frame's scene has a Camera equal (==) to the first's; the
  stills of the same frames fitted one by one have 6 different cameras, so
  per-frame fitting fails the test.
- Steadiness: the mean absolute difference between consecutive frames
  (raster draft, grey levels 0-255, over pixels and channels) stays below
  4.0. On the quick falling-water run's steady frames (t = 2..3 s, 51
  frames, 320x180; ``benchmarks/bench_animation.py``) the movie's camera gives
  2.3 on average and 3.0 at most, a camera per frame 8.6 on average and 16 at
  most; here the movie gives at most 1.4 and a camera per frame at least 6.9.
- Resuming: a rerun renders 0 frames and writes the same mp4 bytes; a frame
  removed, or whose snapshot changed, is the only one rendered again; other
  options are refused (exit 2, one sentence naming them); a run stopped in
  its second frame leaves one whole frame, no movie and no temporary file.
- Mist: a particle's cloud is keyed by its id and age only (the same points
  whatever the other particles and their order); 0.02 s older it moves by
  less than a tenth of its spread, a cloud drawn anew (another seed) by more
  than half of it. A drop that rejoins the water for one frame keeps one
  cloud: its age grows by exactly 0.02 s a frame (1e-9 s), its droplets stay
  the same (1e-6) and its spread grows every frame; the snapshot's own ages
  lose the cloud in that frame and shrink it after. A cloud whose particle
  rejoins for good fades linearly over 0.1 s (exact to 1e-12).
"""

from __future__ import annotations

import importlib.util
import inspect
import shutil
import sys
import types
import warnings
from pathlib import Path

import numpy as np
import pytest

from mistviz import animate as A
from mistviz import backends
from mistviz.backends import raster
from mistviz.backends.common import read_png, save_png
from mistviz.cli import main
from sim.classify import classify_particles
from sim.errors import UserError
from sim.io import write_snapshot
from sim.state import FLUID, ISOLATED, WALL, ParticleState

ROOT = Path(__file__).resolve().parents[1]
D = 0.01
DT = 0.02
N_FRAMES = 6
W, H = 96, 54
MAD_BOUND = 4.0
needs_povray = pytest.mark.skipif(shutil.which("povray") is None, reason="POV-Ray is not installed "
                                  "(sudo apt-get install povray)")


def steady_state(t: float, vx: float = 0.0) -> ParticleState:
    """The steady sheet at time ``t`` (module docstring); ``vx`` only marks the file."""
    s = (np.arange(-2, 40) * D + 0.25 * t) % (42 * D) - 2 * D
    s = s[(s >= 0) & (s < 0.26)]
    sheet = [np.column_stack([s, 0.32 - 4 * s**2 + k * D]) for k in range(3)]
    gx, gy = np.meshgrid(np.arange(-15, 0) * D, np.arange(8) * D + 0.27)
    fluid = np.vstack(sheet + [np.column_stack([gx.ravel(), gy.ravel()])])
    drop = np.array([[0.1 + 2.0 * t, 0.35 + 1.0 * t]])
    wall = np.column_stack([np.arange(-20, 50) * D, np.zeros(70)])
    pos = np.vstack([fluid, drop, wall])
    kind = np.r_[np.full(len(fluid) + 1, FLUID), np.full(len(wall), WALL)].astype(np.int8)
    label, n = classify_particles(pos, kind, D)
    label[len(fluid)] = ISOLATED
    iso_age = np.zeros(len(pos))
    iso_age[len(fluid)] = 0.05 + t
    vel = np.zeros_like(pos)
    vel[len(fluid) + 1:, 0] = vx      # walls: not drawn, but part of the snapshot
    return ParticleState(pos=pos, vel=vel, kind=kind, d=D, label=label, n=n, iso_age=iso_age, t=t)


def _write_run(run: Path) -> Path:
    run.mkdir(exist_ok=True)
    for i in range(N_FRAMES):
        write_snapshot(run / f"frame_{i:05d}.npz", steady_state(DT * i))
    return run


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    return _write_run(tmp_path_factory.mktemp("steady"))


def _cli(argv, capsys):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            rc = main([str(a) for a in argv])
        except SystemExit as exc:
            rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


def _error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("warning:")]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


@pytest.fixture
def recorder(monkeypatch):
    """Records the camera of every scene rendered and counts the raster renders."""

    rec = types.SimpleNamespace(cameras=[], renders=0, fail_at=None)
    render = raster.render

    def counting_render(scene, *a, **kw):
        rec.cameras.append(scene.camera)
        rec.renders += 1
        if rec.fail_at is not None and rec.renders == rec.fail_at:
            raise KeyboardInterrupt
        return render(scene, *a, **kw)

    monkeypatch.setattr(raster, "render", counting_render)
    return rec


def _animate(run_dir, out, capsys, *extra):
    return _cli(["animate", run_dir, "--width", W, "--height", H, "--quiet", "--out", out, *extra],
                capsys)


# ------------------------------------------------------------------ one camera

@pytest.mark.slow
def test_every_frame_of_a_movie_has_the_same_camera(run_dir, tmp_path, recorder, capsys):
    rc, out, _ = _animate(run_dir, tmp_path / "m.mp4", capsys)
    assert rc == 0 and f"{N_FRAMES} frames" in out
    assert len(recorder.cameras) == N_FRAMES
    assert all(c == recorder.cameras[0] for c in recorder.cameras)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from mistviz.build import scene_for_run

        # the command line's movie camera: the default (jet) view of the last frame
        assert recorder.cameras[0] == scene_for_run(run_dir, frame="last", aspect=W / H).camera
        # the same frames fitted one by one: a camera each (what the test rules out)
        fitted = {scene_for_run(run_dir, frame=i).camera for i in range(N_FRAMES)}
    assert len(fitted) == N_FRAMES


def test_the_union_box_holds_every_frame_and_a_given_camera_wins(run_dir):
    from mistviz.build import scene_for_run
    from mistviz.scenegraph import Camera

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lo, hi, ground, d = A.animation_box(run_dir, range(N_FRAMES))
        for i in range(N_FRAMES):
            b = np.asarray(scene_for_run(run_dir, frame=i, layers=("slab", "beads")).bounds)
            assert np.all(b[0::2] >= lo - 1e-12) and np.all(b[1::2] <= hi + 1e-12)
        # the drop's last position padded by its fallback cloud (3 sigma) and d/2 is the
        # box's right edge
        t = DT * (N_FRAMES - 1)
        sigma = np.sqrt(2 * 5e-4 * (0.05 + t))
        assert hi[0] == pytest.approx(0.1 + 2.0 * t + 3 * sigma + D / 2, rel=1e-12)
        assert ground == pytest.approx(-D)
        mine = Camera(position=(0.0, 0.2, 2.0), focal_point=(0.0, 0.2, 0.0))
        assert A.animation_camera(run_dir, camera=mine) == mine
        ref = A.animation_camera(run_dir, reference=2)
        assert ref == scene_for_run(run_dir, frame=2).camera


def _frames(run_dir, scene_of):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return [raster.render_array(scene_of(i), W, H, "draft").astype(float) for i in range(N_FRAMES)]


def _consecutive_mad(imgs) -> np.ndarray:
    return np.array([np.abs(a - b).mean() for a, b in zip(imgs[:-1], imgs[1:])])


@pytest.mark.slow
def test_a_steady_flow_changes_little_from_frame_to_frame(run_dir):
    from mistviz.build import scene_for_run

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        stage = A.animation_stage(run_dir, range(N_FRAMES), aspect=W / H)
    movie = _consecutive_mad(_frames(run_dir, lambda i: A.frame_scene(run_dir, i, stage)))
    panning = _consecutive_mad(_frames(run_dir, lambda i: scene_for_run(run_dir, frame=i)))
    assert movie.max() < MAD_BOUND, movie
    assert panning.min() > MAD_BOUND, panning      # the old camera per frame fails the bound


# ------------------------------------------------------------------ resuming

@pytest.mark.slow
def test_a_rerun_keeps_the_frames_and_writes_the_same_movie(tmp_path, recorder, capsys):
    run = _write_run(tmp_path / "run")
    (tmp_path / "out").mkdir()
    out = tmp_path / "out" / "m.mp4"
    folder = tmp_path / "out" / "m_frames"
    rc, msg, _ = _animate(run, out, capsys)
    assert rc == 0 and recorder.renders == N_FRAMES and f"{N_FRAMES} rendered, 0 kept" in msg
    first = out.read_bytes()
    pngs = {p.name: p.read_bytes() for p in folder.glob("frame_*.png")}
    assert len(pngs) == N_FRAMES

    rc, msg, _ = _animate(run, out, capsys)
    assert rc == 0 and recorder.renders == N_FRAMES and f"0 rendered, {N_FRAMES} kept" in msg
    assert out.read_bytes() == first

    (folder / "frame_00003.png").unlink()
    write_snapshot(run / "frame_00001.npz", steady_state(DT, vx=1.0))   # same box, new file
    rc, msg, _ = _animate(run, out, capsys)
    assert rc == 0 and recorder.renders == N_FRAMES + 2 and "2 rendered" in msg
    assert {p.name: p.read_bytes() for p in folder.glob("frame_*.png")} == pngs
    assert out.read_bytes() == first

    rc, _, err = _animate(run, out, capsys, "--quality", "final")
    assert rc == 2 and "rendered with other options (differing: quality)" in _error_line(err)
    rc, _, err = _cli(["animate", run, "--width", 64, "--height", H, "--quiet", "--out", out],
                      capsys)
    assert rc == 2 and "(differing: width)" in _error_line(err)
    assert recorder.renders == N_FRAMES + 2
    assert out.read_bytes() == first
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["m.mp4", "m_frames"]


@pytest.mark.slow
def test_a_stopped_movie_resumes_where_it_stopped(run_dir, tmp_path, recorder, capsys):
    recorder.fail_at = 2
    rc, _, err = _animate(run_dir, tmp_path / "m.mp4", capsys)
    assert rc == 130 and "interrupted" in err
    folder = tmp_path / "m_frames"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m_frames"]            # no movie
    assert sorted(p.name for p in folder.iterdir()) == ["frame_00000.png", "manifest.json"]
    recorder.fail_at = None
    rc, msg, _ = _animate(run_dir, tmp_path / "m.mp4", capsys)
    assert rc == 0 and f"{N_FRAMES - 1} rendered, 1 kept" in msg
    assert recorder.renders == 2 + N_FRAMES - 1
    import imageio.v2 as imageio

    assert len(imageio.mimread(tmp_path / "m.mp4")) == N_FRAMES


# ------------------------------------------------------------------ mist clouds

def _mist(n=300, seed=1):
    rng = np.random.default_rng(seed)
    ages = np.array([0.0, 0.1, 0.2, 0.3])
    step = rng.normal(size=(len(ages), n, 3)) * 0.01
    walk = np.cumsum(step, axis=0) * (ages[:, None, None] > 0)
    return {"ages": ages, "front": walk, "back": walk * np.array([1.0, -1.0, 1.0]),
            "theta": 60.0, "weight": 10.0, "d_m": 2e-4}


def test_a_mist_cloud_is_keyed_by_its_particle_and_grows_with_its_age():
    from mistviz.geometry.mist import place_clouds

    md = _mist()
    pos = np.array([[0.0, 0.0], [0.3, 0.1], [0.6, -0.2]])
    ids = np.array([7, 11, 42])
    kw = dict(depth=0.4, rows=2, points_per_cloud=64, extent=(D, D))

    def cloud(p, age, i, seed=0):
        pts, _, _ = place_clouds(p, age, i, md, seed=seed, **kw)
        return pts.reshape(len(p), 2, 64, 3)

    base = cloud(pos, np.array([0.12, 0.2, 0.25]), ids)
    alone = cloud(pos[1:2], np.array([0.2]), ids[1:2])
    shuffled = cloud(pos[::-1], np.array([0.25, 0.2, 0.12]), ids[::-1])
    assert np.array_equal(base[1], alone[0]) and np.array_equal(base[::-1], shuffled)
    spread = np.linalg.norm(base[1] - base[1].mean(axis=1, keepdims=True), axis=-1).mean()
    older = cloud(pos[1:2], np.array([0.2 + DT]), ids[1:2])[0]
    moved = np.linalg.norm(older - base[1], axis=-1).mean()
    redrawn = np.linalg.norm(cloud(pos[1:2], np.array([0.2]), ids[1:2], seed=5)[0] - base[1],
                             axis=-1).mean()
    assert moved < 0.2 * spread and redrawn > spread, (moved, spread, redrawn)


# ------------------------------------------------------------------ backend protocol

@pytest.mark.parametrize("name", backends.BACKENDS)
def test_every_backend_offers_the_protocol(name):
    mod = backends.get_backend(name)
    assert all(hasattr(mod, attr) for attr in backends.PROTOCOL)
    assert mod.available() == (mod.unavailable_reason() is None)
    assert set(inspect.signature(mod.render).parameters) >= {"scene", "out_png", "width", "height",
                                                             "quality", *mod.OPTIONS}
    folder = backends.kept_scene_folder(mod, "x/out.png")
    assert (folder is not None) == mod.KEEPS_SCENE_FOLDER
    assert raster.available() and raster.OPTIONS == () and not raster.KEEPS_SCENE_FOLDER


def test_a_missing_povray_is_the_protocols_sentence(monkeypatch, tmp_path):
    from mistviz.backends import povray

    monkeypatch.setenv("PATH", str(tmp_path))
    assert not povray.available()
    with pytest.raises(UserError) as exc:
        backends.require("povray")
    assert str(exc.value) == "POV-Ray is not installed; install it with: sudo apt-get install povray"


@pytest.fixture
def fake_backend(monkeypatch):
    """A backend named ``fake`` that keeps a scene folder and takes ``progress`` only."""
    mod = types.ModuleType("mistviz.backends.fake")
    mod.OPTIONS = ("progress",)
    mod.KEEPS_SCENE_FOLDER = True
    mod.reason = None
    mod.calls = []
    mod.unavailable_reason = lambda: mod.reason
    mod.available = lambda: mod.reason is None
    mod.scene_folder = lambda out: Path(out).with_name(Path(out).stem + "_fake")

    def render(scene, out_png, *, width, height, quality, progress=False):
        mod.calls.append({"progress": progress, "t": scene.t})
        mod.scene_folder(out_png).mkdir(exist_ok=True)
        (mod.scene_folder(out_png) / "scene.txt").write_text(repr(scene.camera))
        return save_png(np.full((height, width, 3), 40 + 20 * len(mod.calls), np.uint8), out_png)

    mod.render = render
    monkeypatch.setitem(sys.modules, "mistviz.backends.fake", mod)
    monkeypatch.setattr(backends, "BACKENDS", (*backends.BACKENDS, "fake"))
    import mistviz.cli as cli

    monkeypatch.setattr(cli, "BACKEND_NAMES", backends.BACKENDS)
    return mod


def test_the_command_line_asks_the_protocol_not_the_name(run_dir, tmp_path, fake_backend, capsys):
    import mistviz.cli as cli

    assert '"povray"' not in inspect.getsource(cli) and "'povray'" not in inspect.getsource(cli)
    rc, out, _ = _cli(["render", run_dir, "--backend", "fake", "--width", W, "--height", H,
                       "--timeout", 5, "--out", tmp_path / "s.png"], capsys)
    assert rc == 0 and f"scene folder {tmp_path / 's_fake'}/" in out
    assert fake_backend.calls == [{"progress": True, "t": pytest.approx(DT * (N_FRAMES - 1))}]
    rc, out, _ = _cli(["animate", run_dir, "--backend", "fake", "--width", W, "--height", H,
                       "--quiet", "--out", tmp_path / "m.mp4"], capsys)
    assert rc == 0 and len(fake_backend.calls) == 1 + N_FRAMES
    assert all(c["progress"] is False for c in fake_backend.calls[1:])
    assert sorted(p.name for p in (tmp_path / "m_frames").iterdir()) == [
        *(f"frame_{i:05d}.png" for i in range(N_FRAMES)), "manifest.json"]   # scene folders removed
    fake_backend.reason = "Fake is not installed; install it with: true."
    rc, _, err = _cli(["render", run_dir, "--backend", "fake", "--out", tmp_path / "t.png"], capsys)
    assert rc == 2 and _error_line(err) == "error: Fake is not installed; install it with: true."
    assert not (tmp_path / "t.png").exists()


# ------------------------------------------------------------------ gallery

def _gallery(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "gallery" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_fig4_movie_without_a_run_folder_names_the_command(tmp_path, capsys):
    rc = _gallery("fig4_movie").main([str(tmp_path / "none"), "--quick", "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert err[0].endswith("make it with: falling-water run falling_water --out runs/falling_water_quick")
    assert not list(tmp_path.glob("*.mp4"))


@needs_povray
@pytest.mark.slow
def test_fig4_movie_writes_both_movies(run_dir, tmp_path, capsys):
    import imageio.v2 as imageio

    mod = _gallery("fig4_movie")
    assert mod.main([str(run_dir), "--quick", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    for backend in ("raster", "povray"):
        movie = tmp_path / f"fig4_movie_{backend}_quick.mp4"
        assert movie.name in out
        frames = imageio.mimread(movie)
        assert len(frames) == mod.QUICK_FRAMES
        assert frames[0].shape == (mod.QUICK_SIZE[1], mod.QUICK_SIZE[0], 3)
        assert np.std(frames[-1]) > 5.0      # a picture, not a blank frame


# ------------------------------------------------------------------ clouds through brief rejoins

REJOIN_FRAMES = 8
DROP_ISOLATED = {1: 0.015, 2: 0.015, 4: 0.075, 5: 0.075, 6: 0.075, 7: 0.075}   # frame: isolation time


def _rejoin_run(run: Path) -> Path:
    """The steady run whose drop isolates at 0.015 s, rejoins the water in frame 3
    (one frame, 0.06 s) and isolates again at 0.075 s, as the solver's ages say:
    its ``iso_age`` restarts at frame 4."""
    run.mkdir(exist_ok=True)
    for i in range(REJOIN_FRAMES):
        s = steady_state(DT * i)
        k = int(np.flatnonzero(s.label == ISOLATED)[0])
        s.id[k] = 10_000            # the drop's id in every frame (the sheet's count varies)
        if i in DROP_ISOLATED:
            s.iso_age[k] = DT * i - DROP_ISOLATED[i]
        else:
            s.label[k] = 1          # on the water's surface for this frame
            s.iso_age[k] = 0.0
        write_snapshot(run / f"frame_{i:05d}.npz", s)
    return run


def _drop_cloud(scene):
    """(droplets, rms radius) of the mist of a scene (0, 0 without a mist layer)."""
    if not scene.volumes:
        return 0.0, 0.0
    v = scene.volumes[0]
    rho = np.asarray(v.density, dtype=np.float64)
    h = v.spacing[0]
    g = np.stack(np.meshgrid(*[v.origin[a] + h * np.arange(rho.shape[a]) for a in range(3)], indexing="ij"), -1)
    c = (rho[..., None] * g).sum(axis=(0, 1, 2)) / rho.sum()
    r2 = (rho * ((g[..., :2] - c[:2]) ** 2).sum(-1)).sum() / rho.sum()
    return float(rho.sum() * h**3), float(np.sqrt(r2))


def test_a_cloud_lives_on_through_a_brief_rejoin(tmp_path):
    """Frames 1-7: with the run's tracks (``run_clouds``) the drop has one cloud whose
    age grows by DT a frame from 0.005 s (through the rejoin of frame 3, at full
    weight), and its drawn mist holds the same droplets in every frame and
    spreads wider each frame; with the snapshot's ages the cloud is gone in
    frame 3 and restarts at 0.005 s in frame 4 (its spread shrinks), which the
    same checks reject."""
    from mistviz.build import run_clouds, scene_for_run
    from sim.io import list_frames

    run = _rejoin_run(tmp_path / "rejoin")
    frames = list_frames(run)
    ages, drawn, old = [], [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i in range(1, REJOIN_FRAMES):
            c = run_clouds(frames, i)
            assert len(c["id"]) == 1 and c["weight"][0] == 1.0, (i, c)
            ages.append(float(c["age"][0]))
            drawn.append(_drop_cloud(scene_for_run(run, frame=i, layers=("mist",), mist_delay=0.0,
                                                   mist_fallback=True)))
            old.append(_drop_cloud(scene_for_run(run, frame=i, layers=("mist",), clouds=None,
                                                 mist_fallback=True)))
    assert np.allclose(ages, 0.005 + DT * np.arange(REJOIN_FRAMES - 1), atol=1e-9), ages
    n, r = np.array(drawn).T
    assert np.allclose(n, n[0], rtol=1e-6) and np.all(np.diff(r) > 0), drawn
    n_old, r_old = np.array(old).T
    assert n_old[2] == 0.0 and r_old[3] < r_old[1], old


def test_a_cloud_that_rejoins_for_good_fades_out():
    """cloud_tracks: a particle isolated in frames 0-2 and then back in the water
    keeps its cloud, its weight falling linearly to 0 over FADE_TIME after its last
    isolated frame (1 - DT / FADE_TIME one frame later), its age still growing;
    a rejoin longer than REJOIN_GAP starts a new track (the age restarts)."""
    from mistviz.geometry.mist import FADE_TIME, REJOIN_GAP, cloud_tracks

    times = DT * np.arange(12)
    ids = [np.array([5])] * 12
    iso = [np.array([j <= 2 or j >= 10]) for j in range(12)]
    age = [np.array([times[j] if j <= 2 else (times[j] - times[10] if j >= 10 else 0.0)]) for j in range(12)]
    w = []
    for k in range(3, 12):
        cid, a, wt, last, _ = cloud_tracks(times, ids, iso, age, k)
        w.append(float(wt[0]) if len(cid) else 0.0)
        if len(cid) and k < 10:
            assert last[0] == 2 and abs(a[0] - times[k]) < 1e-12
    expect = np.clip(1.0 - (times[3:12] - times[2]) / FADE_TIME, 0.0, None)
    expect[-2:] = 1.0                               # isolated again: a new cloud
    assert np.allclose(w, expect), (w, expect)
    assert times[10] - times[2] > REJOIN_GAP
    assert abs(cloud_tracks(times, ids, iso, age, 11)[1][0] - DT) < 1e-12


def test_each_row_of_the_mist_replays_the_run_a_fixed_number_of_frames_behind(tmp_path):
    """stream_clouds: row k of frame i holds exactly run_clouds of frame i - n_k,
    n_k = tau_k / DT (row_delays), and of frame i + 1 those of frame i + 1 - n_k,
    so each row runs as smoothly as the run; rows that would reach back before
    the first frame are empty. A row with a wrong delay (all rows the same moment,
    the paper's copies) breaks the first check."""
    from mistviz.build import run_clouds, stream_clouds
    from mistviz.geometry.mist import row_delays
    from sim.io import list_frames

    run = tmp_path / "long"
    run.mkdir()
    F = 30
    for i in range(F):
        s = steady_state(DT * i)
        k = int(np.flatnonzero(s.label == ISOLATED)[0])
        s.id[k] = 20_000 + i // 4          # a new drop every 4 frames, 4 frames old at most
        s.iso_age[k] = DT * (i % 4) + 0.005
        write_snapshot(run / f"frame_{i:05d}.npz", s)
    frames = list_frames(run)
    taus = row_delays(9, 0.5)
    lag = np.rint(taus / DT).astype(int)

    def rows_of(c, rows):
        return [sorted(zip(c["id"][c["row"] == r].tolist(), np.round(c["age"][c["row"] == r], 9).tolist()))
                for r in range(rows)]

    def want(i):
        return [sorted(zip(run_clouds(frames, i - n)["id"].tolist(),
                           np.round(run_clouds(frames, i - n)["age"], 9).tolist())) if i - n >= 0 else []
                for n in lag]

    for i in (12, 13, 29):
        got = rows_of(stream_clouds(frames, i, rows=9, delay=0.5), 9)
        assert got == want(i), (i, got, want(i))
        assert sum(len(g) > 0 for g in got) == int(np.count_nonzero(lag <= i))
    copies = run_clouds(frames, 29)
    same = [sorted(zip(copies["id"].tolist(), np.round(copies["age"], 9).tolist()))] * 9
    assert same != want(29)                                  # the check fails on the paper's copies
    assert len({tuple(w) for w in want(29)}) >= 5            # the rows hold different events
