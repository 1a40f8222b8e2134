"""The documentation site (``make docs``): a quick build and a look at it in a real browser.

The build is Sphinx with sphinx-gallery, the gallery scripts not run
(``-D plot_gallery=0``: their pages, code and placeholders only; ``make docs``
runs them). Checked: the build succeeds offline; the index links the manual,
the geometry file format, the run folder, the gallery, the API reference and
the measured pages; every gallery script has a page titled by its docstring's
title; the API reference documents the run folder's reader. Then Debian's
headless Chromium opens the index and the gallery's index and one example
page side by side in one harness page, and every image on them must have
loaded (a natural width above 0). The build is the suite's background job
(``tests/background.py``), started at collection.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

pytest.importorskip("sphinx_gallery", reason="the docs extra is not installed (pip install '.[docs]')")


@pytest.fixture(scope="module")
def site() -> Path:
    """The site built by the suite's background job (``tests/background.py``: the same command,
    started at collection)."""
    import background

    code, _, err, out = background.wait("docs")
    assert code == 0, err[-3000:]
    return out / "html"


def _title(html: str) -> str:
    """A page's title as plain text (Sphinx writes typographic quotes)."""
    import html as h

    return h.unescape(re.search(r"<title>(.*?)</title>", html, re.S).group(1)).replace("\u2019", "'")


def test_the_site_links_every_part_and_each_gallery_script_has_a_page(site):
    index = (site / "index.html").read_text(encoding="utf-8")
    for page in ("manual.html", "geometry_format.html", "run_folder.html", "auto_examples/index.html",
                 "api/index.html", "validation.html", "performance.html", "changelog.html"):
        assert f'href="{page}' in index, page
        assert (site / page).is_file(), page
    scripts = sorted(p.stem for p in (ROOT / "gallery").glob("*.py") if not p.name.startswith("_"))
    assert len(scripts) >= 10
    for name in scripts:
        page = site / "auto_examples" / f"{name}.html"
        doc = (ROOT / "gallery" / f"{name}.py").read_text(encoding="utf-8").split('"""')[1]
        title = doc.strip().splitlines()[0]
        assert set(doc.strip().splitlines()[1]) == {"="}, f"{name}: the docstring opens with a title"
        assert title.rstrip(".")[:40] in _title(page.read_text(encoding="utf-8")), name
    api = (site / "api" / "generated" / "sim.io.html").read_text(encoding="utf-8")
    assert "read_snapshot" in api and "write_snapshot" in api
    fmt = re.sub(r"<[^>]+>", "", (site / "geometry_format.html").read_text(encoding="utf-8"))
    assert "[[wall]]" in fmt and "[[source]]" in fmt and "discharge" in fmt   # the format's docstring


HARNESS = """<!doctype html><html><body>
<script>
const pages = {pages};
const result = {{}};
pages.forEach(src => {{
  const f = document.createElement('iframe');
  f.style = 'width:1400px;height:30000px';
  f.onload = () => {{
    const imgs = [...f.contentDocument.images];
    imgs.forEach(i => i.loading = 'eager');
    const t0 = Date.now();
    const done = () => {{
      if (!imgs.every(i => i.complete) && Date.now() - t0 < 8000) return setTimeout(done, 50);
      result[src] = {{title: f.contentDocument.title, n: imgs.length,
        bad: imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.getAttribute('src'))}};
      if (Object.keys(result).length === pages.length)
        document.body.setAttribute('data-result', JSON.stringify(result));
    }};
    done();
  }};
  f.src = src;
  document.body.appendChild(f);
}});
</script></body></html>"""

PAGES = [("index.html", 1), ("auto_examples/index.html", 10), ("auto_examples/fig4_falling_water.html", 0)]


@pytest.fixture(scope="module")
def seen(site) -> dict:
    """What the browser saw on each page of :data:`PAGES` (one browser, the pages side by side):
    its title, its image count and the images that did not load."""
    harness = site / "_harness.html"
    harness.write_text(HARNESS.format(pages=json.dumps([p for p, _ in PAGES])), encoding="utf-8")
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={site.parent / 'chromium-profile'}", "--allow-file-access-from-files",
           "--virtual-time-budget=15000", "--dump-dom", harness.as_uri()]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    m = re.search(r"data-result=\"(.*?)\"", res.stdout)
    assert m, f"no result from the browser: {res.stderr[-1500:]}"
    return json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (sudo apt-get install chromium)")
@pytest.mark.parametrize("page, at_least", PAGES)
def test_every_image_loads_in_a_real_browser(seen, page, at_least):
    got = seen[page]
    assert got["n"] >= at_least, got
    assert got["bad"] == [], f"images that did not load on {page}: {got['bad']}"
    assert "falling-water" in got["title"] or "Fig. 4" in got["title"]
