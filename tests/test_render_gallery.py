"""The rendering gallery scripts, run at their ``--quick`` size on a tiny run folder.

The run folder is the synthetic one of ``tests/test_render_cli.py`` (a block
of water with two mist-carrying drops, two frames). Each script must write its
images at the quick size, print what it wrote, and, without a run folder, say
in one sentence which command makes it and exit 2. The comparison script's
metrics are recomputed from the images it wrote (SSIM within 1e-9, the mean
difference within 1e-9 levels), for the two-way alias and for the three-way
comparison with the path tracer; without Mitsuba the three-way one runs
two-way and says so in one sentence.
"""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import numpy as np
import pytest

from mistviz.backends.common import read_png
from sim.io import write_snapshot

from test_render_cli import _state

ROOT = Path(__file__).resolve().parents[1]
needs_povray = pytest.mark.skipif(shutil.which("povray") is None, reason="POV-Ray is not installed "
                                  "(sudo apt-get install povray)")


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "gallery" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("run")
    for i, (t, shift) in enumerate(((0.0, 0.0), (0.1, 0.06), (0.2, 0.12))):
        write_snapshot(run / f"frame_{i:05d}.npz", _state(t, shift))
    return run


@pytest.mark.parametrize("name, command", [
    ("fig4_falling_water", "falling-water run falling_water --out runs/falling_water_quick"),
    ("compare_raster_povray", "falling-water run falling_water --out runs/falling_water_quick"),
    ("compare_backends", "falling-water run falling_water --out runs/falling_water_quick"),
    ("triptych_1080p", "falling-water demo --out gallery/out"),
    ("whitewater_backends", "falling-water run falling_water --out runs/falling_water_quick"),
    ("dam_break_stills", "falling-water run dam_break --out runs/dam_break"),
])
def test_missing_run_folder_names_the_command(name, command, tmp_path, capsys):
    rc = _load(name).main([str(tmp_path / "none"), "--quick", "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].endswith(f"make it with: {command}")
    assert not list(tmp_path.glob("*.png"))


@needs_povray
def test_fig4_writes_both_backends(run_dir, tmp_path, capsys):
    mod = _load("fig4_falling_water")
    assert mod.main([str(run_dir), "--quick", "--out", str(tmp_path)]) == 0
    assert "wrote" in capsys.readouterr().out
    r = read_png(tmp_path / "fig4_falling_water_raster.png").astype(float)
    p = read_png(tmp_path / "fig4_falling_water_povray.png").astype(float)
    assert r.shape == p.shape == (mod.QUICK_SIZE[1], mod.QUICK_SIZE[0], 3)
    # the same framing (background agrees), different water (refraction)
    assert np.corrcoef(r.mean(axis=2).ravel(), p.mean(axis=2).ravel())[0, 1] > 0.5
    assert np.abs(r - p).mean() > 1.0
    assert (tmp_path / "fig4_falling_water.png").stat().st_size > 1000


@needs_povray
def test_compare_metrics_match_the_images(run_dir, tmp_path, capsys):
    from skimage.metrics import structural_similarity

    mod = _load("compare_raster_povray")
    assert mod.main([str(run_dir), "--quick", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    r = read_png(tmp_path / "compare_raster.png").astype(float)
    p = read_png(tmp_path / "compare_povray.png").astype(float)
    ssim = structural_similarity(r, p, channel_axis=2, data_range=255.0)
    mad = np.abs(r - p).mean()
    m = mod.compare(r, p)
    assert m["ssim"] == pytest.approx(ssim, abs=1e-9) and m["mad"] == pytest.approx(mad, abs=1e-9)
    assert f"SSIM {ssim:.4f}" in out and f"{mad:.2f} levels" in out
    assert 0.0 < ssim < 1.0
    diff = read_png(tmp_path / "compare_difference.png").astype(float)
    assert np.abs(diff - np.clip(np.abs(r - p) * mod.DIFF_GAIN, 0, 255)).max() <= 1.0


def test_dam_break_stills_pick_frames_across_the_run(run_dir, tmp_path, capsys):
    mod = _load("dam_break_stills")
    assert mod.frame_indices(41) == [0, 13, 27, 40]
    assert mod.frame_indices(3) == [0, 1, 2]
    assert mod.main([str(run_dir), "--quick", "--out", str(tmp_path)]) == 0
    stills = sorted(tmp_path.glob("dam_break_raster_0*.png"))
    assert [p.name for p in stills] == [f"dam_break_raster_{i:05d}.png" for i in (0, 1, 2)]
    a, b = (read_png(p).astype(float) for p in (stills[0], stills[-1]))
    assert a.shape == (mod.QUICK_SIZE[1], mod.QUICK_SIZE[0], 3)
    assert np.abs(a - b).mean() > 0.5  # the water moved
    assert (tmp_path / "dam_break_stills_raster.png").is_file()


needs_mitsuba = pytest.mark.skipif(importlib.util.find_spec("mitsuba") is None,
                                   reason="Mitsuba 3 is not installed (pip install 'falling-water[mitsuba]')")


@pytest.mark.slow
@needs_povray
@needs_mitsuba
def test_compare_backends_three_ways(run_dir, tmp_path, capsys):
    import itertools
    import re

    mod = _load("compare_backends")
    assert mod.main([str(run_dir), "--size", "96", "54", "--mitsuba-spp", "8", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    img = {b: read_png(tmp_path / f"compare_{b}.png").astype(float) for b in ("raster", "povray", "mitsuba")}
    blocks = re.findall(r"^(\S+) vs (\S+):\nwhole image:\s+SSIM ([0-9.]+)\s+mean \|difference\| ([0-9.]+)", out, re.M)
    assert [(a, b) for a, b, *_ in blocks] == [("raster", "POV-Ray"), ("raster", "Mitsuba"), ("POV-Ray", "Mitsuba")]
    for (a, b), (_, _, ssim, mad) in zip(itertools.combinations(("raster", "povray", "mitsuba"), 2), blocks):
        m = mod.compare(img[a], img[b])
        assert float(ssim) == pytest.approx(m["ssim"], abs=1e-4) and float(mad) == pytest.approx(m["mad"], abs=0.01)
        assert 0.3 < m["ssim"] < 1.0          # the same scene and camera, not the same image
    assert (tmp_path / "compare_difference_raster_mitsuba.png").is_file()
    assert (tmp_path / "compare_backends.txt").read_text().count("background only:") == 3


def test_compare_backends_without_mitsuba_is_two_way(run_dir, tmp_path, capsys, monkeypatch):
    from mistviz.backends import mitsuba, povray

    monkeypatch.setattr(mitsuba, "unavailable_reason", lambda: mitsuba.INSTALL_HINT)
    monkeypatch.setattr(povray, "unavailable_reason", lambda: None)
    monkeypatch.setattr(povray, "render", _fake_povray)
    mod = _load("compare_backends")
    assert mod.main([str(run_dir), "--size", "48", "27", "--out", str(tmp_path)]) == 0
    out, err = capsys.readouterr()
    notes = [x for x in err.splitlines() if x.strip()]
    assert len(notes) == 1 and "without Mitsuba" in notes[0] and "pip install" in notes[0]
    assert "raster vs POV-Ray:" in out and "vs Mitsuba" not in out and not (tmp_path / "compare_mitsuba.png").exists()
    # asked for by name, a missing backend is an error of one sentence
    rc = mod.main([str(run_dir), "--size", "48", "27", "--backends", "raster", "mitsuba", "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "pip install 'falling-water[mitsuba]'" in err[0]


def _fake_povray(scene, out_png, *, width, height, **kw):
    """A stand-in for POV-Ray: the raster's image of the scene, a little darker."""
    from mistviz.backends import raster
    from mistviz.backends.common import save_png

    p = raster.render(scene, out_png, width=width, height=height, quality="draft")
    return save_png((read_png(p) * 0.9).astype(np.uint8), p)


def test_every_gallery_script_can_run_inside_the_docs_build():
    """sphinx-gallery runs each script as ``__main__`` without ``__file__``: a script that reads
    ``__file__`` bare ends in a NameError there, and one that calls ``sys.exit`` ends the whole
    documentation build (with status 0, silently, when the script succeeded). Every script
    ends through ``_common.exit_with`` and reads its own path with ``globals().get``; and every
    script that needs a run folder makes the coarse one with ``--quick`` when the default is
    missing (``_common.quick_run``), so that a fresh clone's ``make docs`` draws every still."""
    import re

    bad = {}
    for f in sorted((ROOT / "gallery").glob("*.py")):
        if f.name.startswith("_"):
            continue
        text = f.read_text()
        code = "\n".join(line.split("#")[0] for line in text.splitlines()).replace('globals().get("__file__"', "")
        why = []
        if re.search(r"\b__file__\b", code):
            why.append("reads __file__")
        if re.search(r"^\s*(sys\.exit\(|raise SystemExit\()", text, re.M):
            why.append("calls sys.exit")
        if "exit_with(" not in text:
            why.append("does not end through exit_with")
        if "common.run_folder(" in text and "quick_case=" not in text and "maker=" not in text:
            why.append("has no run for --quick")
        if why:
            bad[f.name] = why
    assert not bad, bad
