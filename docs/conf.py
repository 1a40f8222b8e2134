"""Sphinx configuration of the falling-water documentation (``make docs``).

The pages are reStructuredText and the Markdown files of this folder (MyST);
the API reference comes from the packages' numpydoc docstrings; the gallery
is the scripts of ``gallery/`` through sphinx-gallery. ``make docs`` runs
every gallery script at its ``--quick`` size (tiny runs, a few seconds each);
``-D plot_gallery=0`` builds the pages without running them (the test suite
does that, ``tests/test_docs.py``). Nothing here reaches the network.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim.version import VERSION  # noqa: E402

project = "falling-water"
author = "The falling-water authors"
copyright = f"2026, {author}"
version = release = VERSION

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "auto_examples/*.ipynb", "**.ipynb_checkpoints"]
html_theme = "alabaster"
html_title = "falling-water"
html_static_path: list[str] = []
templates_path: list[str] = []

autosummary_generate = True
autodoc_default_options = {"members": True, "undoc-members": False}
autodoc_mock_imports: list[str] = []
numpydoc_show_class_members = False
numpydoc_validation_checks: set[str] = set()
numpydoc_xref_param_type = False
myst_heading_anchors = 3
# the reST of docstrings written for the terminal as much as for the page: keep going
suppress_warnings = ["myst.header", "myst.xref_missing", "autosummary", "docutils"]
nitpicky = False


def _new_pngs(block, block_vars, gallery_conf):
    """sphinx-gallery image scraper: the PNG files a gallery script wrote under
    ``gallery/out/`` while its block ran, in the order they were written."""
    import shutil

    from sphinx_gallery.scrapers import figure_rst

    out = ROOT / "gallery" / "out"
    since = block_vars.setdefault("_fw_since", time.time() - 1.0)
    found = sorted((p for p in out.rglob("*.png") if p.stat().st_mtime >= since),
                   key=lambda p: p.stat().st_mtime) if out.is_dir() else []
    block_vars["_fw_since"] = time.time()
    paths = []
    for src, dst in zip(found, block_vars["image_path_iterator"]):
        shutil.copyfile(src, dst)
        paths.append(dst)
    return figure_rst(paths, gallery_conf["src_dir"])


def _quick_argv(gallery_conf, script_vars):
    """Every gallery script runs at its ``--quick`` size in the docs build."""
    return ["--quick"]


sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "gallery"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"\.py$",
    "ignore_pattern": r"(__init__\.py|(^|[/\\])_[^/\\]*\.py)$",   # helpers start with _ (matched on the bare name)
    "reset_argv": _quick_argv,
    "image_scrapers": (_new_pngs, "matplotlib"),
    "download_all_examples": False,
    "remove_config_comments": True,
    "abort_on_example_error": False,
    "only_warn_on_example_error": True,
    "show_memory": False,
    "min_reported_time": 1e9,
}
