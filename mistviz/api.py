"""The Python API of the pictures: a scene, an image, a plotter, from a run or a snapshot.

>>> import mistviz
>>> img = mistviz.render("runs/fw", frame="last", out="fw.png")       # (H, W, 3) uint8
>>> scene = mistviz.scene("runs/fw", frame=-1, view="all")            # backend-neutral Scene
>>> pl = mistviz.plotter("runs/fw"); pl.show()                        # a pyvista.Plotter

``source`` is a run folder (``frame`` picks the snapshot: ``"last"`` or a
number, negative from the end), a snapshot file (``.npz``, ``.vtu``,
``.csv``: :func:`mistviz.io.load_particles`) or a dict of particle arrays.
Scene options are those of :func:`mistviz.build.build_scene` (``layers``,
``view``, ``camera``, ``background``, ``mist``, ...) plus ``look`` (a name of
:data:`mistviz.build.LOOKS`, whose settings the other options override).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def scene(source, frame="last", *, look: str = "default", **options: Any):
    """The :class:`mistviz.scenegraph.Scene` of one snapshot (module docstring)."""
    from .build import build_scene, look as look_kw, look_config, scene_for_run

    kw = {"layers": look_config(look).layers, **look_kw(look), **options}
    if isinstance(source, (str, Path)) and Path(source).is_dir():
        return scene_for_run(source, frame=frame, **kw)
    return build_scene(source, **kw)


def render(source, frame="last", *, backend: str = "raster", out=None, width: int | None = None,
           height: int | None = None, quality: str = "draft", look: str = "default", timeout_s: float | None = None,
           **options: Any) -> np.ndarray:
    """Render one snapshot; returns the image as an (height, width, 3) uint8 array.

    Parameters
    ----------
    source, frame : what to draw (module docstring).
    backend : "raster" (PyVista/VTK offscreen) or "povray".
    out : a ``.png`` path to write the image to as well (atomically; POV-Ray
        leaves its scene folder beside it); None writes nothing.
    width, height, quality : image size (pixels; None: the default 1280 x 720) and "draft" or
        "final" (:class:`mistviz.backends.common.RenderSettings`).
    look, options : scene options (module docstring); the camera's aspect
        ratio follows ``width / height`` unless ``aspect`` is given.
    timeout_s : POV-Ray's time limit (s).
    """
    import tempfile

    from .backends import get_backend
    from .backends.common import RenderSettings, check_output, read_png

    s = RenderSettings(width, height, quality)
    options.setdefault("aspect", s.aspect)
    mod = get_backend(backend)
    if out is not None:
        check_output(out)
    sc = scene(source, frame, look=look, **options)
    if backend == "raster" and out is None:
        return mod.render_array(sc, s.width, s.height, s.quality)
    extra = {"timeout_s": timeout_s} if backend == "povray" else {}
    if out is not None:
        mod.render(sc, out, **s.kw(), **extra)
        return read_png(out)
    with tempfile.TemporaryDirectory(prefix="mistviz-") as tmp:
        png = Path(tmp) / "image.png"
        mod.render(sc, png, **s.kw(), **extra)
        return read_png(png)



def plotter(source, frame="last", *, width: int | None = None, height: int | None = None, quality: str = "draft",
            off_screen: bool | None = None, look: str = "default", **options: Any):
    """A :class:`pyvista.Plotter` holding the scene, camera and lights of one snapshot.

    For notebooks and interactive use: ``plotter(run).show()`` opens a window
    (or the notebook's viewer), and the plotter may be changed before (add
    meshes, move the camera). ``off_screen`` defaults to pyvista's own setting.
    """
    from .backends import raster
    from .backends.common import RenderSettings

    s = RenderSettings(width, height, quality)
    options.setdefault("aspect", s.aspect)
    sc = scene(source, frame, look=look, **options)
    pv = raster._pv()
    if off_screen is None:
        off_screen = bool(pv.OFF_SCREEN)
    return raster._build(pv, sc, s.width, s.height, off_screen=off_screen, quality=s.quality)
