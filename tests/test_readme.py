"""The README names only files that exist: every path under a folder of the repository
(``sim/io.py``, ``gallery/fig4_falling_water.py``, ``benchmarks/...``, ``docs/...``), in
inline code, in code blocks or as a picture, is a file or folder of this tree, every
``python -m MODULE`` it shows is a module of it, and every dotted name of the toolkit in
inline code (``sim.errors.run_command``, ``mistviz.build.build_scene``) can be looked up."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
#: the folders of the repository a path in the README may start with
FOLDERS = ("sim", "mistviz", "falling_water", "gallery", "benchmarks", "tests", "docs", ".ci")
_PATH = re.compile(r"(?<![\w./-])((?:%s)/[\w./-]*)" % "|".join(re.escape(f) for f in FOLDERS))
_MODULE = re.compile(r"python -m ([\w.]+)")
_DOTTED = re.compile(r"`((?:sim|mistviz|falling_water)(?:\.[A-Za-z_]\w*)+)")


def generated_folders() -> list[str]:
    """The folders .gitignore names (``gallery/out/``, ...): output, absent from a clone."""
    lines = (ROOT / ".gitignore").read_text().splitlines()
    return [x.strip().rstrip("/") for x in lines if x.strip().endswith("/") and "/" in x.strip()[:-1]]


def readme_paths(text: str) -> list[str]:
    out = []
    for m in _PATH.finditer(text):
        p = m.group(1).rstrip(".,;:")
        if p.endswith("/..."):
            p = p[:-4]
        out.append(p)
    return out


def test_every_path_the_readme_names_exists():
    text = README.read_text(encoding="utf-8")
    skip = generated_folders()
    paths = [p for p in readme_paths(text) if not any(p == s or p.startswith(s + "/") for s in skip)]
    assert len(paths) >= 20, paths                 # the README does name the files it documents
    missing = sorted({p for p in paths if not (ROOT / p).exists()})
    assert missing == [], f"README.md names files that do not exist: {missing}"


def test_every_module_the_readme_runs_exists():
    mods = set(_MODULE.findall(README.read_text(encoding="utf-8")))
    assert {"sim", "mistviz"} <= mods
    missing = sorted(m for m in mods if not ((ROOT / m.replace(".", "/")).with_suffix(".py").is_file()
                                             or (ROOT / m.replace(".", "/") / "__main__.py").is_file()))
    assert missing == [], f"README.md runs modules that do not exist: {missing}"


def resolve(name: str):
    """The object a dotted name of the toolkit names: its longest importable module prefix,
    then attributes; AttributeError or ImportError when it names nothing."""
    import importlib

    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ModuleNotFoundError:
            continue
        for attr in parts[k:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(name)


def test_every_dotted_name_the_readme_gives_exists():
    names = sorted(set(_DOTTED.findall(README.read_text(encoding="utf-8"))))
    assert len(names) >= 5, names
    bad = []
    for n in names:
        try:
            resolve(n)
        except (ImportError, AttributeError):
            bad.append(n)
    assert bad == [], f"README.md names what does not exist: {bad}"
    try:
        resolve("sim.io.read_no_such_file")
    except AttributeError:
        pass
    else:
        raise AssertionError("a missing function was not caught")


def test_the_path_finder_catches_a_missing_file():
    """The check itself: a renamed script in a command line or in inline code is found."""
    text = "run `python gallery/no_such_figure.py` and see `sim/io.py`, `runs/q` and gallery/out/x.png"
    found = readme_paths(text)
    assert found == ["gallery/no_such_figure.py", "sim/io.py", "gallery/out/x.png"]
    assert not (ROOT / found[0]).exists() and (ROOT / found[1]).is_file()
    assert "gallery/out" in generated_folders()


def test_the_readme_picture_is_the_scripts_and_shows_the_default_look():
    """docs/falling_water.jpg is made by gallery/readme_picture.py: its size and the record
    beside it (backend, quality, view, look, the layers drawn) are the script's, and the layers
    are those of the default look now. A picture left behind by a change of the look, the
    size or the camera fails here until the script is run again."""
    import importlib.util
    import json

    from PIL import Image

    from mistviz.build import look_config

    spec = importlib.util.spec_from_file_location("readme_picture", ROOT / "gallery" / "readme_picture.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    assert script.PICTURE.relative_to(ROOT).as_posix() in README.read_text(encoding="utf-8")
    record = json.loads(script.RECORD.read_text())
    assert Image.open(script.PICTURE).size == (record["width"], record["height"]) == script.SIZE
    assert (record["backend"], record["quality"], record["view"], record["look"]) == \
        (script.BACKEND, script.QUALITY, script.VIEW, script.LOOK)
    drawn = [part.split(" (")[0].strip() for part in re.split(r",\s*(?![^()]*\))", record["layers"])]
    assert drawn == list(look_config(script.LOOK).layers), (drawn, record["layers"])
